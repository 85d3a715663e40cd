//! The command-line front: argument parsing (clap), one-line errors, exit codes.
//! Results go to stdout (text or `--json`), progress bars to stderr.
//!
//! Exit codes: 0 success; 1 the computation's own failure (a design that cannot be
//! stabilised, a numerical failure); 2 bad input (flags, configuration, files).

mod certify;
mod compare;
mod design;
mod evaluate;
#[cfg(feature = "gui")]
mod gui;
mod montecarlo;
mod output;
mod regions;
mod worstcase;

use crate::core::config::{Config, Sampling};
use crate::core::error::HipsoError;
use crate::core::model::problem::Problem;
use crate::core::model::tracking::{Realization, convert_gains};
use clap::{Args, Parser, Subcommand, ValueEnum};
use std::process::ExitCode;

pub use crate::core::model::tracking::PAPER_GAINS;

#[derive(Parser, Debug)]
#[command(
    name = "hipso",
    version,
    about = "PSO-based robust tracking control of uncertain SISO systems (hydraulic inverted pendulum)",
    long_about = None
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Design the controller: stability regions (Algorithm 1), PSO (Algorithm 2), verification.
    Design(design::DesignArgs),
    /// Robustness and nominal step metrics of given gains.
    Evaluate(evaluate::EvaluateArgs),
    /// Monte Carlo validation over the uncertainty box.
    Montecarlo(montecarlo::MonteCarloArgs),
    /// The comparison study of Section 6 (Tables 2-4): proposed, PI, MPC, H-infinity, LMI.
    Compare(compare::CompareArgs),
    /// Algorithm 1's stability intervals and the measured robustly stable fraction of the box.
    Regions(regions::RegionsArgs),
    /// Prove robust stability over the whole box Q, or find a point of Q where it fails.
    Certify(certify::CertifyArgs),
    /// Search Q for the worst case (largest pole real part, or ISE) of given gains.
    Worstcase(worstcase::WorstcaseArgs),
    /// Open the interactive window (the default with no subcommand).
    #[cfg(feature = "gui")]
    Gui(gui::GuiArgs),
    /// Render the window's views off-screen to PNG (no display needed).
    #[cfg(feature = "gui")]
    Render(gui::RenderArgs),
}

/// Options every command takes.
#[derive(Args, Debug, Clone)]
pub struct Common {
    /// Configuration file (TOML); keys not set come from the embedded paper default.
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    /// Machine-readable output on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum SamplingArg {
    Paper,
    Percent,
    Uniform,
}

impl From<SamplingArg> for Sampling {
    fn from(s: SamplingArg) -> Self {
        match s {
            SamplingArg::Paper => Sampling::Paper,
            SamplingArg::Percent => Sampling::Percent,
            SamplingArg::Uniform => Sampling::Uniform,
        }
    }
}

/// Errors of the front end: the library's, or an output failure.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error(transparent)]
    Core(#[from] HipsoError),
    #[cfg(feature = "gui")]
    #[error(transparent)]
    App(#[from] crate::app::headless::AppError),
    #[error(
        "this build has no window (built without the `gui` feature); run `hipso design` or `hipso --help`"
    )]
    NoGui,
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

impl CliError {
    fn exit_code(&self) -> u8 {
        match self {
            CliError::Core(e) if e.is_bad_input() => 2,
            CliError::Write { .. } => 2,
            #[cfg(feature = "gui")]
            CliError::App(crate::app::headless::AppError::Core(e)) if e.is_bad_input() => 2,
            #[cfg(feature = "gui")]
            CliError::App(crate::app::headless::AppError::Render(
                crate::render::RenderError::Write { .. },
            )) => 2,
            #[cfg(feature = "gui")]
            CliError::App(_) => 1,
            CliError::NoGui => 2,
            CliError::Core(_) => 1,
        }
    }
}

pub type CliResult<T> = std::result::Result<T, CliError>;

/// Parse and run; the binary's whole `main`.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                let _ = e.print();
                return ExitCode::SUCCESS;
            }
            // One line: clap's first line names the flag and the problem.
            let text = e.render().to_string();
            let first = text.lines().next().unwrap_or("error: bad arguments");
            eprintln!("hipso: {}", first.trim_start_matches("error: "));
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        #[cfg(feature = "gui")]
        None => gui::run_gui(&gui::GuiArgs::default()),
        #[cfg(not(feature = "gui"))]
        None => Err(CliError::NoGui),
        #[cfg(feature = "gui")]
        Some(Command::Gui(a)) => gui::run_gui(&a),
        #[cfg(feature = "gui")]
        Some(Command::Render(a)) => gui::run_render(&a),
        Some(Command::Design(a)) => design::run(&a),
        Some(Command::Evaluate(a)) => evaluate::run(&a),
        Some(Command::Montecarlo(a)) => montecarlo::run(&a),
        Some(Command::Compare(a)) => compare::run(&a),
        Some(Command::Regions(a)) => regions::run(&a),
        Some(Command::Certify(a)) => certify::run(&a),
        Some(Command::Worstcase(a)) => worstcase::run(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hipso: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

pub fn load_config(path: &Option<String>) -> CliResult<Config> {
    Ok(match path {
        Some(p) => Config::from_file(p)?,
        None => Config::paper(),
    })
}

/// The value of `--gains`: a newtype, so clap takes one comma-separated argument.
#[derive(Debug, Clone)]
pub struct Gains(pub Vec<f64>);

/// `--gains` parsed as comma-separated finite numbers.
pub fn parse_gains(s: &str) -> Result<Gains, String> {
    s.split(',')
        .map(|t| {
            let t = t.trim();
            let v: f64 = t.parse().map_err(|_| format!("'{t}' is not a number"))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("'{t}' is not finite"))
            }
        })
        .collect::<Result<Vec<f64>, String>>()
        .map(Gains)
}

/// A non-negative finite number (percentages).
pub fn parse_non_negative(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("'{s}' is not a number"))?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{s} must be a non-negative number"))
    }
}

/// Gains from `--gains` (in the configured realization) or, if omitted, the plant's own
/// (the paper's printed gains for its plant; `plant.gains` for a typed one) converted to that
/// realization. Checked against the number of controller parameters.
pub fn gains_or_paper(problem: &Problem, gains: &Option<Gains>) -> CliResult<Vec<f64>> {
    let n = problem.gains_dim();
    let f = match gains {
        Some(g) => g.0.clone(),
        None => {
            let Some(own) = problem
                .plant
                .default_gains(problem.reference.order())
                .filter(|g| g.len() == n)
            else {
                return Err(HipsoError::invalid(
                    "--gains",
                    format!("required for this configuration ({n} values)"),
                )
                .into());
            };
            convert_gains(
                &own,
                Realization::Printed,
                problem.realization(),
                &problem.reference,
            )?
        }
    };
    problem.check_gains(&f).map_err(|e| match e {
        HipsoError::Invalid { reason, .. } => HipsoError::invalid("--gains", reason),
        e => e,
    })?;
    Ok(f)
}

/// Progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{msg:>12} [{bar:40}] {pos}/{len} {elapsed_precise}",
    ) {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}
