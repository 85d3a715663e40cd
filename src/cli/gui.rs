//! `hipso gui` (also the default with no subcommand) and `hipso render`.

use super::output::{emit, outln};
use super::{CliError, CliResult, load_config, parse_seed};
use crate::app::View;
use clap::Args;

#[derive(Args, Debug, Clone, Default)]
pub struct GuiArgs {
    /// Configuration file (TOML); keys not set come from the embedded paper default.
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
}

pub fn run_gui(args: &GuiArgs) -> CliResult<()> {
    let cfg = load_config(&args.config)?;
    crate::app::window::run(cfg).map_err(CliError::App)
}

fn parse_view(s: &str) -> Result<View, String> {
    View::parse(s).ok_or_else(|| {
        format!(
            "'{}' is not one of animation, swarm, robustness, bode, convergence, comparison, all",
            crate::core::config::limits::short_text(s)
        )
    })
}

/// `--out`: a directory name, not empty (an empty one would mean the working directory).
fn parse_out_dir(s: &str) -> Result<String, String> {
    if s.trim().is_empty() {
        Err("must name a directory".to_string())
    } else {
        Ok(s.to_string())
    }
}

fn parse_size(s: &str) -> Result<[u32; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{s}' is not WxH"))?;
    let w: u32 = w.parse().map_err(|_| format!("bad width in '{s}'"))?;
    let h: u32 = h.parse().map_err(|_| format!("bad height in '{s}'"))?;
    if !(64..=8192).contains(&w) || !(64..=8192).contains(&h) {
        return Err(format!("{s}: width and height must lie in 64..8192"));
    }
    Ok([w, h])
}

#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    /// animation, swarm, robustness, bode, convergence, comparison or all.
    #[arg(long, value_parser = parse_view)]
    pub view: View,
    /// Frames to render (animation time steps, or PSO iterations for swarm).
    #[arg(long, default_value_t = 1, value_parser = super::parse_frames, allow_negative_numbers = true)]
    pub frames: u64,
    #[arg(long, default_value = "1280x800", value_parser = parse_size)]
    pub size: [u32; 2],
    /// PSO and Monte Carlo seed.
    #[arg(long, value_parser = parse_seed, allow_negative_numbers = true)]
    pub seed: Option<u64>,
    /// Output directory for the PNG files.
    #[arg(long, value_name = "DIR", value_parser = parse_out_dir)]
    pub out: String,
}

pub fn run_render(args: &RenderArgs) -> CliResult<()> {
    let mut cfg = load_config(&args.config)?;
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    let report = crate::app::headless::render_to_dir(
        cfg,
        args.view,
        args.frames as usize,
        args.size,
        std::path::Path::new(&args.out),
    )
    .map_err(CliError::App)?;
    let mut o = String::new();
    outln!(o, "adapter: {}", report.adapter);
    outln!(
        o,
        "rendered {} frame(s) of {}x{} in {:.1} ms per frame",
        report.files.len(),
        args.size[0],
        args.size[1],
        report.ms_per_frame
    );
    for f in &report.files {
        outln!(o, "  {}", f.display());
    }
    emit(&o)
}
