//! The interactive application: state, the worker pool, the egui layout and the window.
//! One app struct holds the state; `ui` draws it (the same code in the window, headless and in
//! the kittest snapshot); all computation goes to the worker pool.

pub mod headless;
pub mod panels;
pub mod ui;
pub mod window;
pub mod worker;

use crate::core::analysis::explore::{Plane, RobustnessSnapshot};
use crate::core::analysis::montecarlo::MonteCarloSettings;
use crate::core::analysis::sim::{SimSettings, Trajectory};
use crate::core::config::{Config, Sampling};
use crate::core::design::modes::{Design, Mode};
use crate::core::design::pso::IterationRecord;
use crate::core::design::regions::RegionContext;
use crate::core::model::problem::Problem;
use crate::core::model::tracking::{PAPER_GAINS, Realization, convert_gains};
use crate::render::Heatmap;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use worker::{Job, Reply, Worker};

/// A saved design: the gains and the realization they are in.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignFile {
    pub gains: Vec<f64>,
    pub realization: Realization,
    #[serde(default)]
    pub source: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    Animation,
    Swarm,
    Robustness,
    Convergence,
    Comparison,
    All,
}

impl View {
    pub const ALL: [View; 6] = [
        View::Animation,
        View::Swarm,
        View::Robustness,
        View::Convergence,
        View::Comparison,
        View::All,
    ];
    pub fn name(&self) -> &'static str {
        match self {
            View::Animation => "animation",
            View::Swarm => "swarm",
            View::Robustness => "robustness",
            View::Convergence => "convergence",
            View::Comparison => "comparison",
            View::All => "all",
        }
    }
    pub fn parse(s: &str) -> Option<View> {
        View::ALL.iter().copied().find(|v| v.name() == s)
    }
}

/// How the app runs its jobs: on the pool (window) or synchronously (headless, tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Execution {
    Background,
    Blocking,
}

pub struct AnimationState {
    pub trajectory: Option<Arc<Trajectory>>,
    pub playing: bool,
    pub time: f64,
    pub speed: f64,
    pub initial_angle_deg: f64,
    pub nonlinear: bool,
    pub ghosts: bool,
    pub version: u64,
}

pub struct SwarmState {
    pub history: Vec<IterationRecord>,
    pub iteration: usize,
    pub playing: bool,
    pub axes: (usize, usize),
    pub heatmap: Option<Arc<Heatmap>>,
    /// What the current heat map was computed for: (axes, iteration, q version).
    pub heat_key: Option<((usize, usize), usize, u64)>,
    pub heat_version: u64,
    pub heat_ms: f64,
    pub resolution: usize,
    /// Certified stability map of the same plane, refined while it computes.
    pub map: Option<Arc<crate::core::analysis::stability_map::StabilityMap>>,
    pub show_map: bool,
    pub map_key: Option<((usize, usize), usize)>,
    pub map_version: u64,
    pub map_cancel: Arc<AtomicBool>,
}

pub struct RobustnessState {
    pub snapshot: Option<Arc<RobustnessSnapshot>>,
    pub draws: usize,
    pub variation: f64,
    pub signal: usize,
    pub pole_zoom: f64,
    pub version: u64,
    pub compute_ms: f64,
}

pub struct ComparisonState {
    pub runs: Option<
        Arc<
            Vec<(
                crate::core::analysis::compare::ControllerKind,
                crate::core::analysis::compare::ControllerRun,
            )>,
        >,
    >,
    pub table: Option<Arc<crate::core::analysis::compare::VariationTable>>,
    pub variation: f64,
    pub version: u64,
    pub key: Option<(u64, usize)>,
    pub table_running: bool,
}

pub struct HipsoApp {
    /// The configuration lives in `problem.config`, its one copy.
    pub problem: Arc<Problem>,
    pub view: View,
    /// Gains in the configured realization driving the animation and robustness views.
    pub gains: Vec<f64>,
    pub gains_source: String,
    /// Slider values, box coordinates.
    pub q: Vec<f64>,
    pub q_version: u64,
    pub regions: Option<Arc<RegionContext>>,
    pub bounds: Vec<[f64; 2]>,
    pub robust: Option<Arc<Design>>,
    pub paper: Option<Arc<Design>>,
    pub animation: AnimationState,
    pub swarm: SwarmState,
    pub robustness: RobustnessState,
    pub comparison: ComparisonState,
    pub messages: Vec<String>,
    pub frame_ms: f64,
    pub adapter: String,
    pub file_path: String,
    pub add_param: usize,
    pub cancel: Arc<AtomicBool>,
    pub screenshot_requested: Option<String>,
    /// Show measured timings (off in headless renders, whose pixels must not vary).
    pub show_timings: bool,
    execution: Execution,
    worker: Worker,
    in_flight: InFlight,
}

#[derive(Default)]
struct InFlight {
    robustness: bool,
    heatmap: bool,
    animation: bool,
    robustness_dirty: bool,
    heatmap_dirty: bool,
    animation_dirty: bool,
}

impl HipsoApp {
    pub fn new(config: Config, execution: Execution) -> crate::core::error::Result<Self> {
        let problem = Arc::new(Problem::new(config)?);
        let gains = paper_gains_for(&problem).unwrap_or_default();
        let gains_source = if gains.is_empty() {
            "none yet: waiting for the design".into()
        } else if crate::core::model::typed::is_typed(&problem.config) {
            "the plant file's gains".into()
        } else {
            "the paper's gains".into()
        };
        let q = problem.qbox.nominal_q();
        let mc = problem.config.montecarlo.clone();
        let mut app = HipsoApp {
            view: View::All,
            gains,
            gains_source,
            q,
            q_version: 0,
            regions: None,
            bounds: Vec::new(),
            robust: None,
            paper: None,
            animation: AnimationState {
                trajectory: None,
                playing: true,
                time: 0.0,
                speed: 1.0,
                initial_angle_deg: mc.initial_angle_deg,
                nonlinear: problem.plant.nonlinear().is_some(),
                ghosts: true,
                version: 0,
            },
            swarm: SwarmState {
                history: Vec::new(),
                iteration: 0,
                playing: false,
                axes: (1, 2),
                heatmap: None,
                heat_key: None,
                heat_version: 0,
                heat_ms: 0.0,
                resolution: 128,
                map: None,
                show_map: true,
                map_key: None,
                map_version: 0,
                map_cancel: Arc::new(AtomicBool::new(false)),
            },
            robustness: RobustnessState {
                snapshot: None,
                draws: 100,
                variation: {
                    // The middle of the configured variations (20 % of the paper's 5, 20, 100).
                    let v = &problem.config.compare.variations;
                    v[v.len() / 2]
                },
                signal: 0,
                pole_zoom: 5.0,
                version: 0,
                compute_ms: 0.0,
            },
            comparison: ComparisonState {
                runs: None,
                table: None,
                variation: 20.0,
                version: 0,
                key: None,
                table_running: false,
            },
            messages: Vec::new(),
            frame_ms: 0.0,
            adapter: String::new(),
            file_path: "hipso.toml".into(),
            add_param: 0,
            cancel: Arc::new(AtomicBool::new(false)),
            screenshot_requested: None,
            show_timings: execution == Execution::Background,
            execution,
            worker: Worker::default(),
            in_flight: InFlight::default(),
            problem,
        };
        app.start_design();
        app.request_robustness();
        app.request_animation();
        Ok(app)
    }

    pub fn set_waker(&self, w: Arc<dyn Fn() + Send + Sync>) {
        self.worker.set_waker(w);
    }

    fn submit(&mut self, job: Job) {
        match self.execution {
            Execution::Background => self.worker.submit(job),
            Execution::Blocking => {
                for r in worker::run_blocking(job) {
                    self.handle(r);
                }
            }
        }
    }

    /// Apply every reply that has arrived (called once per frame).
    pub fn poll(&mut self) {
        for r in self.worker.poll() {
            self.handle(r);
        }
    }

    pub fn start_design(&mut self) {
        self.cancel
            .store(true, std::sync::atomic::Ordering::Relaxed);
        self.cancel = Arc::new(AtomicBool::new(false));
        self.swarm.history.clear();
        self.swarm.iteration = 0;
        self.swarm.heat_key = None;
        self.robust = None;
        self.paper = None;
        let job = Job::Design {
            problem: self.problem.clone(),
            cancel: self.cancel.clone(),
        };
        self.submit(job);
    }

    pub fn mc_settings(&self) -> MonteCarloSettings {
        let mut s = MonteCarloSettings::from_config(&self.problem.config);
        s.runs = self.robustness.draws.max(1);
        s.variation = self.robustness.variation;
        s.sampling = Sampling::Percent;
        // The interactive view trades sample density for speed: 50 Hz output over 20 s.
        s.horizon = 20.0;
        s.dt = 0.02;
        s.nonlinear = false;
        s
    }

    pub fn request_robustness(&mut self) {
        if self.in_flight.robustness {
            self.in_flight.robustness_dirty = true;
            return;
        }
        self.in_flight.robustness = self.execution == Execution::Background;
        self.robustness.version += 1;
        let job = Job::Robustness {
            problem: self.problem.clone(),
            gains: self.gains.clone(),
            center: self.q.clone(),
            settings: self.mc_settings(),
            version: self.robustness.version,
        };
        self.submit(job);
    }

    pub fn request_animation(&mut self) {
        if self.in_flight.animation {
            self.in_flight.animation_dirty = true;
            return;
        }
        self.in_flight.animation = self.execution == Execution::Background;
        self.animation.version += 1;
        let settings = SimSettings {
            horizon: 20.0,
            dt: 1.0 / 60.0,
            initial_angle_rad: self.animation.initial_angle_deg.to_radians(),
            nonlinear: self.animation.nonlinear,
        };
        let job = Job::Animation {
            problem: self.problem.clone(),
            gains: self.gains.clone(),
            q: self.q.clone(),
            settings,
            version: self.animation.version,
        };
        self.submit(job);
    }

    /// The five controllers' responses at the sliders' q, if not already computed for it.
    pub fn request_comparison(&mut self) {
        let key = (
            self.q_version,
            self.gains.len() + self.animation.version as usize,
        );
        if self.comparison.key == Some(key) {
            return;
        }
        self.comparison.key = Some(key);
        self.comparison.version += 1;
        let settings = SimSettings {
            horizon: 20.0,
            dt: 0.01,
            initial_angle_rad: 0.0,
            nonlinear: false,
        };
        let job = Job::Compare {
            problem: self.problem.clone(),
            gains: self.gains.clone(),
            q: self.q.clone(),
            settings,
            version: self.comparison.version,
        };
        self.submit(job);
    }

    /// The comparison table for the chosen variation (`[montecarlo]`'s draws and sampling).
    pub fn request_comparison_table(&mut self) {
        if self.comparison.table_running {
            return;
        }
        self.comparison.table_running = self.execution == Execution::Background;
        let mut settings = MonteCarloSettings::from_config(&self.problem.config);
        settings.variation = self.comparison.variation;
        let job = Job::CompareTable {
            problem: self.problem.clone(),
            gains: self.gains.clone(),
            settings,
        };
        self.submit(job);
    }

    /// Certify the cells of the swarm's plane over Q (coarse to fine, on the pool).
    pub fn request_stability_map(&mut self) {
        if !self.swarm.show_map {
            return;
        }
        let Some(rec) = self.swarm.history.get(self.swarm.iteration) else {
            return;
        };
        let key = (self.swarm.axes, self.swarm.iteration);
        if self.swarm.map_key == Some(key) {
            return;
        }
        let (ax, ay) = self.swarm.axes;
        if ax >= self.bounds.len() || ay >= self.bounds.len() {
            return;
        }
        self.swarm.map_key = Some(key);
        self.swarm
            .map_cancel
            .store(true, std::sync::atomic::Ordering::Relaxed);
        self.swarm.map_cancel = Arc::new(AtomicBool::new(false));
        self.swarm.map_version += 1;
        let spec = crate::core::analysis::stability_map::MapSpec {
            space: crate::core::analysis::stability_map::MapSpace::Eps,
            axes: [ax, ay],
            ranges: [self.bounds[ax], self.bounds[ay]],
            base: rec.global_best.clone(),
            resolution: [24, 24],
            max_boxes: 300,
        };
        let job = Job::StabilityMap {
            problem: self.problem.clone(),
            spec,
            version: self.swarm.map_version,
            cancel: self.swarm.map_cancel.clone(),
        };
        self.submit(job);
    }

    /// Recompute the cost surface if the plane, the iteration or q changed.
    pub fn request_heatmap(&mut self) {
        self.request_stability_map();
        let Some(ctx) = self.regions.clone() else {
            return;
        };
        let Some(rec) = self.swarm.history.get(self.swarm.iteration) else {
            return;
        };
        let key = (self.swarm.axes, self.swarm.iteration, self.q_version);
        if self.swarm.heat_key == Some(key) {
            return;
        }
        if self.in_flight.heatmap {
            self.in_flight.heatmap_dirty = true;
            return;
        }
        let (ax, ay) = self.swarm.axes;
        if ax >= self.bounds.len() || ay >= self.bounds.len() {
            return;
        }
        self.in_flight.heatmap = self.execution == Execution::Background;
        self.swarm.heat_key = Some(key);
        self.swarm.heat_version += 1;
        let n = self.swarm.resolution;
        let plane = Plane {
            axes: (ax, ay),
            ranges: [self.bounds[ax], self.bounds[ay]],
            base: rec.global_best.clone(),
            resolution: (n, n),
        };
        let job = Job::Heatmap {
            problem: self.problem.clone(),
            ctx,
            q: self.q.clone(),
            plane,
            version: self.swarm.heat_version,
        };
        self.submit(job);
    }

    fn handle(&mut self, r: Reply) {
        match r {
            Reply::Regions { ctx, bounds } => {
                self.regions = Some(ctx);
                self.bounds = bounds;
            }
            Reply::Iteration(rec) => self.swarm.history.push(*rec),
            Reply::RobustDesign(d) => {
                self.robust = Some(Arc::from(d));
                self.swarm.iteration = self.swarm.history.len().saturating_sub(1);
                self.request_heatmap();
                // A plant with no gains of its own uses its first design.
                if self.gains.is_empty() {
                    self.use_design(Mode::Robust);
                }
            }
            Reply::PaperDesign(d) => {
                self.paper = Some(Arc::from(d));
            }
            Reply::Heatmap {
                version,
                plane,
                values,
                elapsed_s,
            } => {
                self.in_flight.heatmap = false;
                if version == self.swarm.heat_version {
                    self.swarm.heat_ms = elapsed_s * 1e3;
                    self.swarm.heatmap = Some(Arc::new(panels::heatmap_from_costs(
                        &plane, &values, version,
                    )));
                }
                if std::mem::take(&mut self.in_flight.heatmap_dirty) {
                    self.request_heatmap();
                }
            }
            Reply::Robustness { version, snapshot } => {
                self.in_flight.robustness = false;
                if version == self.robustness.version {
                    self.robustness.compute_ms = snapshot.elapsed_s * 1e3;
                    self.robustness.snapshot = Some(Arc::from(snapshot));
                }
                if std::mem::take(&mut self.in_flight.robustness_dirty) {
                    self.request_robustness();
                }
            }
            Reply::Animation {
                version,
                trajectory,
            } => {
                self.in_flight.animation = false;
                if version == self.animation.version {
                    self.animation.trajectory = Some(Arc::from(trajectory));
                }
                if std::mem::take(&mut self.in_flight.animation_dirty) {
                    self.request_animation();
                }
            }
            Reply::Compare { version, runs } => {
                if version == self.comparison.version {
                    self.comparison.runs = Some(Arc::new(runs));
                }
            }
            Reply::StabilityMap { version, map } => {
                if version == self.swarm.map_version {
                    self.swarm.map = Some(Arc::from(map));
                }
            }
            Reply::CompareTable(t) => {
                self.comparison.table_running = false;
                self.comparison.table = Some(Arc::from(t));
            }
            Reply::Failed { what, message } => {
                self.in_flight = InFlight::default();
                self.messages.push(format!("{what}: {message}"));
                if self.messages.len() > 5 {
                    self.messages.remove(0);
                }
            }
        }
    }

    /// The sliders moved: every view that depends on q is refreshed.
    pub fn q_changed(&mut self) {
        self.q_version += 1;
        self.request_robustness();
        self.request_animation();
        self.request_heatmap();
    }

    /// Swap in another configuration (loaded, or with one more uncertain parameter).
    pub fn set_config(&mut self, config: Config) -> crate::core::error::Result<()> {
        let problem = Arc::new(Problem::new(config)?);
        self.q = problem.qbox.nominal_q();
        if self.gains.len() != problem.gains_dim() {
            // The gains in use do not fit the new loop: fall back to the paper's where they
            // fit, and otherwise wait for the design rather than run an arbitrary loop.
            match paper_gains_for(&problem) {
                Some(f) => {
                    self.gains = f;
                    self.gains_source = "the paper's printed gains".into();
                }
                None => {
                    self.gains.clear();
                    self.gains_source = "none yet: waiting for the design".into();
                }
            }
        }
        self.problem = problem;
        self.regions = None;
        self.start_design();
        self.q_changed();
        Ok(())
    }

    /// Use the designed gains of one mode in the views.
    pub fn use_design(&mut self, mode: Mode) {
        let d = match mode {
            Mode::Robust => self.robust.clone(),
            Mode::Paper => self.paper.clone(),
        };
        if let Some(d) = d {
            self.gains = d.gains.clone();
            self.gains_source = format!("the {}-mode design", mode.as_str());
            self.request_robustness();
            self.request_animation();
        }
    }

    /// Use the paper's printed gains (Section 5), where the loop has their size.
    pub fn use_paper_gains(&mut self) {
        if let Some(f) = paper_gains_for(&self.problem) {
            self.gains = f;
            self.gains_source = "the paper's printed gains".into();
            self.request_robustness();
            self.request_animation();
        } else {
            self.messages.push(format!(
                "the paper's gains have {} entries; this loop needs {}",
                PAPER_GAINS.len(),
                self.problem.gains_dim()
            ));
        }
    }

    /// Advance the animation and the swarm playback by `dt` seconds of wall time.
    pub fn advance(&mut self, dt: f64) {
        if self.animation.playing {
            let end = self
                .animation
                .trajectory
                .as_ref()
                .and_then(|t| t.t.last().copied())
                .unwrap_or(0.0);
            self.animation.time += dt * self.animation.speed;
            if self.animation.time > end {
                self.animation.time = 0.0;
            }
        }
    }

    pub fn step_swarm(&mut self, delta: i64) {
        let n = self.swarm.history.len();
        if n == 0 {
            return;
        }
        let i = (self.swarm.iteration as i64 + delta).clamp(0, n as i64 - 1) as usize;
        if i != self.swarm.iteration {
            self.swarm.iteration = i;
            self.request_heatmap();
        }
    }

    pub fn save_config(&self, path: &str) -> Result<(), String> {
        let text = self.problem.config.to_toml().map_err(|e| e.to_string())?;
        save_file(path, text.as_bytes())
    }

    /// The gains in use as a small TOML file that [`HipsoApp::load_file`] reads back.
    pub fn save_design(&self, path: &str) -> Result<(), String> {
        let file = DesignFile {
            gains: self.gains.clone(),
            realization: self.problem.realization(),
            source: self.gains_source.clone(),
        };
        let text = toml::to_string_pretty(&file).map_err(|e| e.to_string())?;
        save_file(path, text.as_bytes())
    }

    /// Load a design file (gains) or, failing that, a configuration.
    pub fn load_file(&mut self, path: &str) -> Result<String, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {path}: {e}"))?;
        if let Ok(d) = toml::from_str::<DesignFile>(&text) {
            let f = convert_gains(
                &d.gains,
                d.realization,
                self.problem.realization(),
                &self.problem.reference,
            )
            .map_err(|e| e.to_string())?;
            self.problem
                .check_gains(&f)
                .map_err(|e| format!("{path}: {e}"))?;
            self.gains = f;
            self.gains_source = format!("{path} ({})", d.source);
            self.request_robustness();
            self.request_animation();
            return Ok(format!("loaded the design in {path}"));
        }
        let cfg = Config::from_toml_str(&text, path).map_err(|e| e.to_string())?;
        self.set_config(cfg).map_err(|e| e.to_string())?;
        Ok(format!("loaded the configuration in {path}"))
    }

    /// Ask for a screenshot of the next frame, saved beside the file field's path
    /// (`<stem>-screenshot.png`, `hipso-screenshot.png` when the field is empty).
    pub fn request_screenshot(&mut self) {
        self.screenshot_requested = Some(screenshot_path(&self.file_path));
    }

    /// Write a rendered frame as PNG.
    /// The PNG written whole or not at all ([`save_png`]).
    pub fn save_png(&self, img: &image::RgbaImage, path: &str) -> Result<(), String> {
        save_png(std::path::Path::new(path), img).map_err(|e| format!("cannot write {path}: {e}"))
    }

    pub fn export_traces(&self, path: &str) -> Result<(), String> {
        let Some(s) = &self.robustness.snapshot else {
            return Err("no traces yet".into());
        };
        let mut out = String::from("run,t");
        let names = self.problem.plant.signals();
        for n in names {
            out.push(',');
            out.push_str(&n.name);
        }
        out.push_str(",y_ref\n");
        for (k, run) in s.report.runs.iter().enumerate() {
            if let Some(t) = &run.trajectory {
                for i in 0..t.t.len() {
                    out.push_str(&format!("{k},{}", t.t[i]));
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
        save_file(path, out.as_bytes())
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

/// The plant's own gains (the paper's printed gains for its plant) in the problem's
/// realization, when the loop has their size.
fn paper_gains_for(problem: &Problem) -> Option<Vec<f64>> {
    let own = problem
        .plant
        .default_gains(problem.reference.order())
        .filter(|g| g.len() == problem.gains_dim())?;
    convert_gains(
        &own,
        Realization::Printed,
        problem.realization(),
        &problem.reference,
    )
    .ok()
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
