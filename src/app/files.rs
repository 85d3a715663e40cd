//! Files: the design file's format, the paths beside the file field's, the reads, the writes
//! (whole or not at all) and the traces' CSV. A file is read (bounded) and parsed on the
//! worker ([`super::worker::Work::Load`], [`read_design_or_config`]), which replies with what
//! it holds, and the app puts that in use; every write is a job on the worker
//! ([`super::worker::Work::Save`]), which encodes (TOML, CSV, PNG) and writes, and replies with
//! the message to say.

use super::jobs::JobKind;
use super::worker::{LoadFrom, Loaded, SaveContent, Work};
use super::{AfterConfig, HipsoApp};
use crate::core::analysis::explore::RobustnessSnapshot;
use crate::core::config::Config;
use crate::core::model::plant::Signal;
use crate::core::model::problem::Problem;
use crate::core::model::tracking::{Realization, convert_gains};

/// A saved design: the gains and the realization they are in.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignFile {
    pub gains: Vec<f64>,
    pub realization: Realization,
    #[serde(default)]
    pub source: String,
}

impl HipsoApp {
    /// Write files on the worker, in order, stopping at the first that fails; `done` is said
    /// when all are written, `failed` is put before the reason otherwise.
    fn save(&mut self, files: Vec<(String, SaveContent)>, done: String, failed: &'static str) {
        let Some(t) = self.slots[JobKind::Save].request() else {
            return;
        };
        self.submit(
            JobKind::Save,
            t,
            Work::Save {
                files,
                done,
                failed,
            },
        );
    }

    fn config_content(&self) -> SaveContent {
        SaveContent::Config(Box::new(self.problem.config.clone()))
    }

    fn design_content(&self) -> SaveContent {
        SaveContent::Design(DesignFile {
            gains: self.gains.clone(),
            realization: self.problem.realization(),
            source: self.gains_source.clone(),
        })
    }

    /// Write the configuration to `path` (encoded and written on the worker, which says
    /// when it is written or why not).
    pub fn save_config(&mut self, path: &str) {
        let c = self.config_content();
        self.save(
            vec![(path.into(), c)],
            format!("configuration saved to {path}"),
            "",
        );
    }

    /// The gains in use as a small TOML file that [`HipsoApp::load_file`] reads back
    /// (encoded and written on the worker).
    pub fn save_design(&mut self, path: &str) {
        let d = self.design_content();
        self.save(
            vec![(path.into(), d)],
            format!("design saved to {path}"),
            "",
        );
    }

    /// The configuration to `path` and the design beside it (Ctrl+S).
    pub(super) fn save_both(&mut self, path: &str) {
        let design = design_path(path);
        let files = vec![
            (path.to_string(), self.config_content()),
            (design.clone(), self.design_content()),
        ];
        self.save(files, format!("saved {path} and {design}"), "");
    }

    /// Every draw's trajectory as CSV at `path` (built and written on the worker).
    pub fn export_traces(&mut self, path: &str) -> Result<(), String> {
        let Some(s) = self.result(super::jobs::of::ROBUSTNESS).cloned() else {
            return Err("no traces yet".into());
        };
        let content = SaveContent::Traces {
            snapshot: s,
            signals: self.problem.plant.signals().to_vec(),
        };
        self.save(
            vec![(path.into(), content)],
            format!("traces written to {path}"),
            "",
        );
        Ok(())
    }

    /// Encode a rendered frame as PNG and write it (on the worker), saying so.
    pub fn save_screenshot(&mut self, img: image::RgbaImage, path: &str) {
        self.save(
            vec![(path.into(), SaveContent::Png(Box::new(img)))],
            format!("screenshot saved to {path}"),
            "screenshot failed: ",
        );
    }

    /// Ask for a screenshot of the next frame, saved beside the file field's path
    /// (`<stem>-screenshot.png`, `hipso-screenshot.png` when the field is empty).
    pub fn request_screenshot(&mut self) {
        self.screenshot_requested = Some(screenshot_path(&self.file_path));
    }

    /// Load a design file (gains) or, failing that, a configuration: read and parsed on the
    /// worker ([`Work::Load`]), applied when it replies (`HipsoApp::loaded`); a
    /// configuration's problem is then built on the worker too, which says when it is in use.
    /// Every outcome is said (at once when jobs run blocking).
    pub fn load_file(&mut self, path: &str) {
        if path.trim().is_empty() {
            self.say("cannot load: the file field is empty");
            return;
        }
        self.request_load(LoadFrom::File(path.to_string()));
    }

    /// What a [`Work::Load`] found, put in use as a load on the UI thread did: a design's
    /// gains, a file's configuration or a scenario's (their problem built next), or the
    /// reason it failed.
    pub(super) fn loaded(&mut self, from: LoadFrom, loaded: Result<Loaded, String>) {
        let then = match from {
            LoadFrom::File(path) => AfterConfig::File(path),
            LoadFrom::Scenario(i) => AfterConfig::Scenario(i),
        };
        match (loaded, then) {
            (Ok(Loaded::Design { gains, source }), AfterConfig::File(path)) => {
                // The gains were converted and checked for the problem of the request.
                if self.slots[JobKind::Load].key() != Some(&[self.config_version][..]) {
                    self.say(format!(
                        "the design in {path} not loaded: the configuration changed while it was read; load it again"
                    ));
                    return;
                }
                self.set_gains(gains, format!("{path} ({source})"));
                self.say(format!("loaded the design in {path}"));
            }
            (Ok(Loaded::Design { .. }), _) => {}
            (Ok(Loaded::Config(c)), then) => self.set_config_then(*c, then),
            (Err(e), then) => self.config_refused(e, then),
        }
    }
}

/// Read a design file or, failing that, a configuration at `path` (bounded like `--config`),
/// a design's gains converted to `problem`'s realization and checked (on the worker).
pub fn read_design_or_config(path: &str, problem: &Problem) -> Result<Loaded, String> {
    // Bounded like `--config`: /dev/zero or a huge file must not fill the memory.
    use std::io::Read;
    let limit = crate::core::config::limits::MAX_CONFIG_BYTES;
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(limit + 1).read_to_end(&mut bytes))
        .map_err(|e| format!("cannot read {path}: {e}"))?;
    if bytes.len() as u64 > limit {
        return Err(format!(
            "cannot read {path}: larger than the limit of {limit} bytes"
        ));
    }
    let text =
        String::from_utf8(bytes).map_err(|e| format!("cannot read {path}: not UTF-8 ({e})"))?;
    if let Ok(d) = toml::from_str::<DesignFile>(&text) {
        let gains = convert_gains(
            &d.gains,
            d.realization,
            problem.realization(),
            &problem.reference,
        )
        .map_err(|e| e.to_string())?;
        problem
            .check_gains(&gains)
            .map_err(|e| format!("{path}: {e}"))?;
        return Ok(Loaded::Design {
            gains,
            source: d.source,
        });
    }
    let cfg = Config::from_toml_str(&text, path).map_err(|e| e.to_string())?;
    Ok(Loaded::Config(Box::new(cfg)))
}

/// `<stem>-design.toml` beside the file field's path.
pub fn design_path(p: &str) -> String {
    match p.rsplit_once('.') {
        Some((stem, _)) => format!("{stem}-design.toml"),
        None => format!("{p}-design.toml"),
    }
}

/// `<stem>-traces.csv` beside the file field's path.
pub fn csv_path(p: &str) -> String {
    match p.rsplit_once('.') {
        Some((stem, _)) => format!("{stem}-traces.csv"),
        None => format!("{p}-traces.csv"),
    }
}

/// `<stem>-screenshot.png` for the file field's path (its directory kept), or
/// `hipso-screenshot.png` in the working directory when the field is empty.
pub fn screenshot_path(file_field: &str) -> String {
    let p = std::path::Path::new(file_field.trim());
    match p.file_stem().and_then(|s| s.to_str()) {
        Some(stem) if !stem.is_empty() => p
            .with_file_name(format!("{stem}-screenshot.png"))
            .to_string_lossy()
            .into_owned(),
        _ => "hipso-screenshot.png".into(),
    }
}

/// Every draw's trajectory, one row per sample; each row carries its run's q, so that a run
/// can be rebuilt from the file alone.
pub fn traces_csv(s: &RobustnessSnapshot, signals: &[Signal]) -> String {
    use crate::core::analysis::montecarlo::with_unit;
    let mut out = String::from("run");
    let r = &s.report;
    for (i, name) in r.parameter_names.iter().enumerate() {
        out.push(',');
        out.push_str(&with_unit(name, r.parameter_units.get(i).map_or("", |u| u)));
    }
    out.push_str(",stable,diverged,");
    out.push_str(&with_unit("t", "s"));
    for n in signals {
        out.push(',');
        out.push_str(&with_unit(&n.name, &n.unit));
    }
    out.push(',');
    out.push_str(&with_unit("y_ref", &r.output_unit));
    out.push('\n');
    for (k, run) in s.report.runs.iter().enumerate() {
        if let Some(t) = &run.trajectory {
            let q: String = run.q.iter().map(|v| format!(",{v}")).collect();
            for i in 0..t.t.len() {
                out.push_str(&format!(
                    "{k}{q},{},{},{}",
                    run.stable, run.diverged, t.t[i]
                ));
                for sig in &t.signals {
                    out.push_str(&format!(",{}", sig.get(i).copied().unwrap_or(f64::NAN)));
                }
                out.push_str(&format!(
                    ",{}\n",
                    t.y_ref.get(i).copied().unwrap_or(f64::NAN)
                ));
            }
        }
    }
    out
}

/// Encode a PNG in memory, then write it whole or not at all.
pub fn save_png(path: &std::path::Path, img: &image::RgbaImage) -> Result<(), String> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| e.to_string())?;
    crate::core::files::write_atomic(path, &bytes).map_err(|e| e.to_string())
}

/// Write a file whole or not at all ([`crate::core::files::write_atomic`]).
pub fn save_file(path: &str, bytes: &[u8]) -> Result<(), String> {
    crate::core::files::write_atomic(std::path::Path::new(path), bytes)
        .map_err(|e| format!("cannot write {path}: {e}"))
}
