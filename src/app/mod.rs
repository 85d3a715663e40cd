//! The interactive application: state, the worker pool, the egui layout and the window.
//! One app struct holds the state; `ui` draws it (the same code in the window, headless and in
//! the kittest snapshot) and returns what the user asked for as [`Command`]s, which
//! [`HipsoApp::apply`] carries out; all computation goes to the worker.

pub mod chart;
pub mod format;
pub mod headless;
pub mod jobs;
pub mod panels;
pub mod scenarios;
pub mod ui;
pub mod window;
pub mod worker;

use crate::core::analysis::compare::{ControllerKind, ControllerRun, VariationTable};
use crate::core::analysis::explore::{
    BodeSnapshot, Plane, RobustnessSnapshot, StandardControllers, check_point,
};
use crate::core::analysis::montecarlo::MonteCarloSettings;
use crate::core::analysis::stability_map::{MapSpace, MapSpec, StabilityMap};
use crate::core::config::{Config, Sampling};
use crate::core::design::modes::{Design, Mode};
use crate::core::design::pso::IterationRecord;
use crate::core::design::regions::{CertifiedBox, RegionContext};
use crate::core::model::problem::Problem;
use crate::core::model::tracking::{PAPER_GAINS, Realization, convert_gains};
use crate::core::sim::{SimSettings, Trajectory};
use jobs::{Policy, Progress, Slot, Stale, Status};
use std::sync::Arc;
use worker::{AnimationRun, Body, Job, JobKind, Reply, Work, Worker};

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
    Bode,
    Convergence,
    Comparison,
    All,
}

impl View {
    pub const ALL: [View; 7] = [
        View::Animation,
        View::Swarm,
        View::Robustness,
        View::Bode,
        View::Convergence,
        View::Comparison,
        View::All,
    ];
    pub fn name(&self) -> &'static str {
        match self {
            View::Animation => "animation",
            View::Swarm => "swarm",
            View::Robustness => "robustness",
            View::Bode => "bode",
            View::Convergence => "convergence",
            View::Comparison => "comparison",
            View::All => "all",
        }
    }
    pub fn parse(s: &str) -> Option<View> {
        View::ALL.iter().copied().find(|v| v.name() == s)
    }
    /// One line for the view's tooltip.
    pub fn describe(&self) -> &'static str {
        match self {
            View::Animation => {
                "the plant simulated at the sliders' q: the cart, pendulum and cylinder, or the signals of a plant with no drawing"
            }
            View::Swarm => "the robust-mode PSO over the cost surface, with the certified map",
            View::Robustness => "Monte Carlo draws about q: responses, poles and metrics",
            View::Bode => {
                "the loop broken at the plant input: magnitude and phase with the draws' band, and its margins"
            }
            View::Convergence => "cost per iteration and the paper-mode figures 3, 4, 6, 7",
            View::Comparison => "the proposed controller against PI, MPC, H-infinity and LMI",
            View::All => "the first four views together",
        }
    }
    /// Whether this view shows the swarm's plane (its heat map and certified map).
    fn shows_swarm(&self) -> bool {
        matches!(self, View::Swarm | View::All)
    }
}

/// How the app runs its jobs: on the pools (window) or synchronously (headless, tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Execution {
    Background,
    Blocking,
}

/// What the robustness traces show.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TraceDisplay {
    /// Each draw, the min–max envelope and the nominal response.
    Responses,
    /// Each draw's deviation from the nominal response, with its envelope.
    Deviation,
}

/// Everything the user can ask for. Views return these; [`HipsoApp::apply`] carries them out,
/// checks typed values, and says in the status bar what it refused and why.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    SetView(View),
    /// A value typed or dragged for uncertain parameter `index` (box order).
    SetQ {
        index: usize,
        value: f64,
    },
    Nominal,
    SetVariation(f64),
    SetDraws(f64),
    /// Make a certain plant parameter uncertain, ±20 % about its nominal value.
    MakeUncertain(String),
    LoadScenario(usize),
    UsePaperGains,
    UseDesign(Mode),
    Redesign,
    CancelDesign,
    TogglePlay,
    SetPlaying(bool),
    SetLooping(bool),
    Restart,
    SetTime(f64),
    SetSpeed(f64),
    SetInitialAngle(f64),
    /// y(0) in the output's unit, for a plant with no drawing.
    SetInitialOutput(f64),
    /// The signal the animation view plots for a plant with no drawing.
    SetAnimationSignal(usize),
    SetNonlinear(bool),
    SetGhosts(bool),
    SwarmPlaying(bool),
    StepSwarm(i64),
    SetIteration(usize),
    /// The iteration as typed or dragged: refused with a message unless it is one of the
    /// recorded iterations.
    SetIterationTyped(f64),
    SetAxes(usize, usize),
    ShowMap(bool),
    /// Grow and draw the certified box of gains about the gains in use.
    ShowCertifiedBox(bool),
    SetSignal(usize),
    SetPoleZoom(f64),
    SetTraceDisplay(TraceDisplay),
    SetCompareVariation(f64),
    ComputeTable,
    CancelTable,
    SetFilePath(String),
    Load,
    SaveConfig,
    SaveDesign,
    /// Ctrl+S: the configuration and the design.
    SaveBoth,
    ExportTraces,
    Screenshot,
    /// R: the animation and the swarm back to their start.
    Reset,
    ToggleHelp,
    ShowHelp(bool),
    ShowMessages(bool),
    /// A line for the status bar (what a view did that has no other visible effect).
    Say(String),
    ToggleControls,
}

/// The design job's results, streamed as they come.
pub struct DesignState {
    pub job: Slot<()>,
    pub regions: Option<Arc<RegionContext>>,
    /// The box the PSO searches, in `space`: Algorithm 1's ε, or the gains of a seeded box.
    pub bounds: Vec<[f64; 2]>,
    pub space: MapSpace,
    pub robust: Option<Arc<Design>>,
    /// Why the robust-mode design failed (the paper pipeline still runs).
    pub robust_error: Option<String>,
    pub paper: Option<Arc<Design>>,
    /// The designs a redesign of the same configuration replaced, given back if it is
    /// cancelled (robust, paper).
    replaced: Option<ModeDesigns>,
}

/// The robust-mode and paper-mode designs, either possibly absent.
type ModeDesigns = (Option<Arc<Design>>, Option<Arc<Design>>);

pub struct AnimationState {
    pub job: Slot<AnimationRun>,
    pub playing: bool,
    /// Start again at the end of the horizon instead of stopping there.
    pub looping: bool,
    pub time: f64,
    pub speed: f64,
    pub initial_angle_deg: f64,
    pub nonlinear: bool,
    pub ghosts: bool,
    /// The signal plotted where the plant has no drawing ([`HipsoApp::has_drawing`]).
    pub signal: usize,
}

impl AnimationState {
    /// The initial output of the simulation, y(0) = φ0 in radians: the output's own unit for
    /// a plant with no drawing (the configuration's `initial_angle_deg`, read the same way).
    pub fn initial_output(&self) -> f64 {
        self.initial_angle_deg.to_radians()
    }
    pub fn trajectory(&self) -> Option<&Trajectory> {
        self.job.result().map(|r| &r.trajectory)
    }
    /// The last sample time (0 with no trajectory).
    pub fn end(&self) -> f64 {
        self.trajectory()
            .and_then(|t| t.t.last().copied())
            .unwrap_or(0.0)
    }
}

/// What a heat map was computed for: (axes, iteration, q version, config version).
type HeatKey = ((usize, usize), usize, u64, u64);
/// What a certified map was computed for: (axes, iteration, config version).
type MapKey = ((usize, usize), usize, u64);

pub struct SwarmState {
    pub history: Vec<IterationRecord>,
    pub iteration: usize,
    pub playing: bool,
    pub axes: (usize, usize),
    pub heat: Slot<panels::HeatData>,
    pub heat_key: Option<HeatKey>,
    pub heat_ms: f64,
    pub resolution: usize,
    /// Certified stability map of the same plane, refined while it computes.
    pub map: Slot<StabilityMap>,
    pub show_map: bool,
    pub map_key: Option<MapKey>,
    /// The box of ε proven robustly stable about the gains in use (`design::regions::certified_box`).
    pub cert: Slot<CertifiedBox>,
    pub show_cert: bool,
    /// (config, gains) versions the box was asked for.
    pub cert_key: Option<(u64, u64)>,
}

/// What a Bode plot was computed for: (config, q, gains) versions, draws and variation.
type BodeKey = (u64, u64, u64, usize, u64);

pub struct BodeState {
    pub job: Slot<BodeSnapshot>,
    pub key: Option<BodeKey>,
    pub compute_ms: f64,
}

pub struct RobustnessState {
    pub job: Slot<RobustnessSnapshot>,
    pub draws: usize,
    pub variation: f64,
    pub signal: usize,
    pub pole_zoom: f64,
    pub display: TraceDisplay,
    pub compute_ms: f64,
}

impl RobustnessState {
    pub fn snapshot(&self) -> Option<&Arc<RobustnessSnapshot>> {
        self.job.result()
    }
}

pub struct ComparisonState {
    /// The four standard designs, once per configuration, and once per gains where their
    /// Bryson scales are sized from the proposed design's response (`controllers_for`).
    pub controllers: Slot<StandardControllers>,
    pub controllers_for: Option<(u64, Option<u64>)>,
    pub runs: Slot<Vec<(ControllerKind, ControllerRun)>>,
    /// (config, q, gains) versions the responses were asked for.
    pub runs_key: Option<(u64, u64, u64)>,
    pub table: Slot<VariationTable>,
    /// (config, gains) versions and variation of the last table asked for.
    pub table_key: Option<(u64, u64, u64)>,
    /// The user asked for a table that waits for the designs.
    pub table_wanted: bool,
    pub variation: f64,
}

/// The range of one uncertain parameter's slider (widened when a typed value lies outside).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SliderRange {
    pub lo: f64,
    pub hi: f64,
    pub log: bool,
}

impl SliderRange {
    /// Past Q on both sides, log when Q spans a decade.
    pub fn around(lo: f64, hi: f64) -> Self {
        if lo > 0.0 && hi / lo >= 10.0 {
            SliderRange {
                lo: lo / 3.0,
                hi: hi * 3.0,
                log: true,
            }
        } else {
            let w = if hi > lo {
                hi - lo
            } else {
                lo.abs().max(1e-12)
            };
            SliderRange {
                lo: (lo - 0.5 * w).max(if lo > 0.0 { lo * 0.1 } else { 0.0 }),
                hi: hi + 0.5 * w,
                log: false,
            }
        }
    }

    /// Stretch to include `v` (with a little room on its side).
    pub fn include(&mut self, v: f64) {
        if v < self.lo {
            self.lo = if self.log {
                v / 1.5
            } else if v > 0.0 && self.lo > 0.0 {
                // A positive range stays positive: its room below v is at most v / 2.
                (v - 0.1 * (self.hi - v)).max(0.5 * v)
            } else {
                v - 0.1 * (self.hi - v)
            };
        } else if v > self.hi {
            self.hi = if self.log {
                v * 1.5
            } else {
                v + 0.1 * (v - self.lo)
            };
        }
    }
}

/// Window state that is not the model's: overlays and the side panel.
#[derive(Debug, Clone, Default)]
pub struct Overlays {
    pub help: bool,
    pub messages: bool,
    pub hide_controls: bool,
}

/// The bound on |φ0| in degrees (and on |y(0)| in radians' worth of the output's unit).
const MAX_INITIAL_OUTPUT_DEG: f64 = 90.0;

/// The largest N of the robustness draws (every trajectory is kept for plotting).
pub const MAX_DRAWS: usize = 2000;

pub struct HipsoApp {
    /// The configuration lives in `problem.config`, its one copy.
    pub problem: Arc<Problem>,
    /// Bumped by every new configuration.
    pub config_version: u64,
    pub view: View,
    /// Gains in the configured realization driving the animation and robustness views.
    pub gains: Vec<f64>,
    pub gains_source: String,
    pub gains_version: u64,
    /// Slider values, box coordinates.
    pub q: Vec<f64>,
    pub q_version: u64,
    pub sliders: Vec<SliderRange>,
    pub design: DesignState,
    pub animation: AnimationState,
    pub swarm: SwarmState,
    pub robustness: RobustnessState,
    pub bode: BodeState,
    pub comparison: ComparisonState,
    /// What the app said, oldest first (the status bar shows the last).
    pub messages: Vec<String>,
    pub frame_ms: f64,
    pub adapter: String,
    pub file_path: String,
    /// The scenario last loaded (None: the configuration given at start, or a file).
    pub scenario: Option<usize>,
    pub overlays: Overlays,
    pub screenshot_requested: Option<String>,
    /// Show measured timings (off in headless renders, whose pixels must not vary).
    pub show_timings: bool,
    execution: Execution,
    worker: Worker,
}

/// Why a given controller's app runs no design.
const GIVEN_NOTHING_TO_DESIGN: &str = "nothing to design: the controller is given (controller.structure = \"given\"), and its loop is analysed as it is";

/// Where the controller in use came from, before any design: the given controller, the
/// plant's own gains, or none yet.
fn initial_source(problem: &Problem, gains: &[f64]) -> String {
    if let Some(g) = &problem.given {
        format!("the {}", crate::core::model::given::describe(g))
    } else if gains.is_empty() {
        "none yet: waiting for the design".into()
    } else if crate::core::model::typed::is_typed(&problem.config) {
        "the plant file's gains".into()
    } else {
        "the paper's printed gains".into()
    }
}

/// Messages kept for the message log.
const MESSAGES_KEPT: usize = 50;

impl HipsoApp {
    pub fn new(config: Config, execution: Execution) -> crate::core::error::Result<Self> {
        let problem = Arc::new(Problem::new(config)?);
        let gains = paper_gains_for(&problem).unwrap_or_default();
        let gains_source = initial_source(&problem, &gains);
        let q = problem.qbox.nominal_q().into_vec();
        let sliders = problem
            .qbox
            .params
            .iter()
            .map(|u| SliderRange::around(u.lo, u.hi))
            .collect();
        let mc = problem.config.montecarlo.clone();
        let variation = {
            // The middle of the configured variations (20 % of the paper's 5, 20, 100).
            let v = &problem.config.compare.variations;
            v[v.len() / 2]
        };
        let mut app = HipsoApp {
            view: View::All,
            config_version: 0,
            gains_source,
            gains,
            gains_version: 0,
            q,
            q_version: 0,
            sliders,
            design: DesignState {
                job: Slot::new(Policy::Supersede),
                regions: None,
                bounds: Vec::new(),
                space: MapSpace::Eps,
                robust: None,
                robust_error: None,
                paper: None,
                replaced: None,
            },
            animation: AnimationState {
                job: Slot::new(Policy::Coalesce),
                playing: true,
                looping: false,
                time: 0.0,
                speed: 1.0,
                initial_angle_deg: mc.initial_angle_deg,
                nonlinear: problem.plant.nonlinear().is_some(),
                ghosts: true,
                signal: 0,
            },
            swarm: SwarmState {
                history: Vec::new(),
                iteration: 0,
                playing: false,
                axes: (1, 2),
                heat: Slot::new(Policy::Coalesce),
                heat_key: None,
                heat_ms: 0.0,
                resolution: 128,
                map: Slot::new(Policy::Supersede),
                show_map: true,
                map_key: None,
                cert: Slot::new(Policy::Supersede),
                show_cert: false,
                cert_key: None,
            },
            bode: BodeState {
                job: Slot::new(Policy::Supersede),
                key: None,
                compute_ms: 0.0,
            },
            robustness: RobustnessState {
                job: Slot::new(Policy::Supersede),
                draws: 100,
                variation,
                signal: 0,
                pole_zoom: 5.0,
                display: TraceDisplay::Responses,
                compute_ms: 0.0,
            },
            comparison: ComparisonState {
                controllers: Slot::new(Policy::Coalesce),
                controllers_for: None,
                runs: Slot::new(Policy::Coalesce),
                runs_key: None,
                table: Slot::new(Policy::Supersede),
                table_key: None,
                table_wanted: false,
                variation,
            },
            messages: Vec::new(),
            frame_ms: 0.0,
            adapter: String::new(),
            file_path: "hipso.toml".into(),
            scenario: None,
            overlays: Overlays::default(),
            screenshot_requested: None,
            show_timings: execution == Execution::Background,
            execution,
            worker: Worker::default(),
            problem,
        };
        app.start_design();
        app.request_robustness();
        app.request_animation();
        app.ensure_visible();
        Ok(app)
    }

    pub fn set_waker(&self, w: Arc<dyn Fn() + Send + Sync>) {
        self.worker.set_waker(w);
    }

    pub fn say(&mut self, message: impl Into<String>) {
        self.messages.push(message.into());
        if self.messages.len() > MESSAGES_KEPT {
            self.messages.remove(0);
        }
    }

    fn submit(&mut self, kind: JobKind, ticket: jobs::Ticket, work: Work) {
        let job = Job {
            kind,
            version: ticket.version,
            cancel: ticket.cancel,
            work,
        };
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

    /// Some job runs or waits.
    pub fn busy(&self) -> bool {
        self.design.job.busy()
            || self.animation.job.busy()
            || self.swarm.heat.busy()
            || self.swarm.map.busy()
            || self.robustness.job.busy()
            || self.bode.job.busy()
            || self.swarm.cert.busy()
            || self.comparison.controllers.busy()
            || self.comparison.runs.busy()
            || self.comparison.table.busy()
    }

    /// Whether the next frame must follow at once: only playback needs continuous frames; jobs
    /// wake the window when they reply.
    pub fn wants_frames(&self) -> bool {
        (self.animation.playing && self.animation.trajectory().is_some())
            || (self.swarm.playing && !self.swarm.history.is_empty())
    }

    // ----- requests -------------------------------------------------------------------------

    /// True when the loop has a controller to run: gains in use, or the given controller.
    pub fn has_controller(&self) -> bool {
        !self.gains.is_empty() || self.problem.given.is_some()
    }

    pub fn start_design(&mut self) {
        if self.problem.given.is_some() {
            self.design.job.block(GIVEN_NOTHING_TO_DESIGN);
            return;
        }
        let Some(t) = self.design.job.request() else {
            return;
        };
        if self.gains_source.ends_with("-mode PSO design") {
            // The gains in use stay, but the design they came from is being replaced.
            self.gains_source.push_str(" of an earlier run");
        }
        self.swarm.history.clear();
        self.swarm.iteration = 0;
        self.swarm.heat_key = None;
        self.swarm.map_key = None;
        self.design.replaced = None;
        self.design.robust = None;
        self.design.robust_error = None;
        self.design.paper = None;
        let work = Work::Design {
            problem: self.problem.clone(),
        };
        self.submit(JobKind::Design, t, work);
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

    /// Why a job that needs gains cannot run.
    fn no_gains_reason(&self) -> String {
        match self.design.job.stale() {
            Some(s) => format!("no gains for this loop: the design {}", s.reason()),
            None => "no gains for this loop yet: waiting for the design".into(),
        }
    }

    pub fn request_robustness(&mut self) {
        if !self.has_controller() {
            let why = self.no_gains_reason();
            self.robustness.job.block(why);
            return;
        }
        let Some(t) = self.robustness.job.request() else {
            return;
        };
        let work = Work::Robustness {
            problem: self.problem.clone(),
            gains: self.gains.clone(),
            center: self.q.clone(),
            settings: self.mc_settings(),
        };
        self.submit(JobKind::Robustness, t, work);
    }

    fn animation_settings(&self) -> SimSettings {
        SimSettings {
            horizon: 20.0,
            dt: 1.0 / 60.0,
            initial_angle_rad: self.animation.initial_angle_deg.to_radians(),
            nonlinear: self.animation.nonlinear,
            plant_limits: true,
        }
    }

    pub fn request_animation(&mut self) {
        if !self.has_controller() {
            let why = self.no_gains_reason();
            self.animation.job.block(why);
            return;
        }
        let Some(t) = self.animation.job.request() else {
            return;
        };
        let mut settings = self.animation_settings();
        let ghosts = self.animation.ghosts.then(|| self.mc_settings());
        if ghosts.is_some() {
            // The ghosts share the animation's sample times (every 1/30 s is plenty for them).
            settings.dt = 1.0 / 60.0;
        }
        let work = Work::Animation {
            problem: self.problem.clone(),
            gains: self.gains.clone(),
            q: self.q.clone(),
            settings,
            ghosts,
        };
        self.submit(JobKind::Animation, t, work);
    }

    /// The four standard designs of the comparison, once per configuration. Returns them when
    /// ready; otherwise asks for them (once) and returns None.
    fn standard_controllers(&mut self) -> Option<Arc<StandardControllers>> {
        // For a typed plant the scales come from the gains in use: the designs are theirs.
        let key = (
            self.config_version,
            self.problem
                .config
                .compare
                .sized_from_gains()
                .then_some(self.gains_version),
        );
        if self.problem.given.is_some() || self.problem.observer.is_some() {
            self.comparison.controllers.block(if self.problem.given.is_some() {
                "not for a given controller: the study designs four full-state controllers beside the paper's own design"
            } else {
                "not for an observer-based controller: the study compares full-state designs"
            });
            return None;
        }
        let c = &mut self.comparison;
        if c.controllers_for == Some(key) {
            return c.controllers.result().cloned();
        }
        if self.gains.is_empty() {
            let why = self.no_gains_reason();
            self.comparison.controllers.block(why);
            return None;
        }
        c.controllers_for = Some(key);
        c.controllers.clear();
        if let Some(t) = c.controllers.request() {
            let work = Work::Controllers {
                problem: self.problem.clone(),
                gains: self.gains.clone(),
            };
            self.submit(JobKind::Controllers, t, work);
        }
        self.comparison.controllers.result().cloned()
    }

    /// The five controllers' responses at the sliders' q, if not already asked for.
    pub fn request_comparison(&mut self) {
        let key = (self.config_version, self.q_version, self.gains_version);
        if self.comparison.runs_key == Some(key) {
            return;
        }
        let Some(set) = self.standard_controllers() else {
            return;
        };
        let Some(t) = self.comparison.runs.request() else {
            return;
        };
        self.comparison.runs_key = Some(key);
        let settings = SimSettings {
            horizon: 20.0,
            dt: 0.01,
            initial_angle_rad: 0.0,
            nonlinear: false,
            plant_limits: true,
        };
        let work = Work::Compare {
            problem: self.problem.clone(),
            set,
            gains: self.gains.clone(),
            q: self.q.clone(),
            settings,
        };
        self.submit(JobKind::Compare, t, work);
    }

    /// The comparison table for the chosen variation (`[montecarlo]`'s draws and sampling).
    pub fn request_comparison_table(&mut self) {
        self.comparison.table_wanted = true;
        let Some(set) = self.standard_controllers() else {
            return;
        };
        self.comparison.table_wanted = false;
        let Some(t) = self.comparison.table.request() else {
            return;
        };
        self.comparison.table_key = Some((
            self.config_version,
            self.gains_version,
            self.comparison.variation.to_bits(),
        ));
        let mut settings = MonteCarloSettings::from_config(&self.problem.config);
        settings.variation = self.comparison.variation;
        let work = Work::CompareTable {
            problem: self.problem.clone(),
            set,
            gains: self.gains.clone(),
            settings,
        };
        self.submit(JobKind::CompareTable, t, work);
    }

    /// Whether the table shown was computed for the gains, configuration and variation of now.
    pub fn table_is_for_now(&self) -> bool {
        self.comparison.table_key
            == Some((
                self.config_version,
                self.gains_version,
                self.comparison.variation.to_bits(),
            ))
    }

    /// Certify the cells of the swarm's plane over Q (coarse to fine, on the heavy pool).
    /// True when the certified stability map applies: the state feedback, whose gains enter
    /// the loop polynomial affinely.
    pub fn has_stability_map(&self) -> bool {
        self.problem.is_state_feedback()
    }

    pub fn request_stability_map(&mut self) {
        if !self.swarm.show_map || !self.has_stability_map() {
            return;
        }
        let Some(rec) = self.swarm.history.get(self.swarm.iteration) else {
            return;
        };
        let key = (self.swarm.axes, self.swarm.iteration, self.config_version);
        if self.swarm.map_key == Some(key) {
            return;
        }
        let (ax, ay) = self.swarm.axes;
        let b = &self.design.bounds;
        if ax >= b.len() || ay >= b.len() {
            return;
        }
        let spec = MapSpec {
            space: self.design.space,
            axes: [ax, ay],
            ranges: [b[ax], b[ay]],
            base: rec.global_best.clone(),
            resolution: [24, 24],
            max_boxes: 300,
        };
        let Some(t) = self.swarm.map.request() else {
            return;
        };
        self.swarm.map_key = Some(key);
        let work = Work::StabilityMap {
            problem: self.problem.clone(),
            spec,
        };
        self.submit(JobKind::StabilityMap, t, work);
    }

    /// Recompute the cost surface if the plane, the iteration or q changed.
    pub fn request_heatmap(&mut self) {
        self.request_stability_map();
        let ctx = match self.design.space {
            MapSpace::Eps => match self.design.regions.clone() {
                Some(c) => Some(c),
                None => return,
            },
            MapSpace::Gains => None,
        };
        let Some(rec) = self.swarm.history.get(self.swarm.iteration) else {
            return;
        };
        let key = (
            self.swarm.axes,
            self.swarm.iteration,
            self.q_version,
            self.config_version,
        );
        if self.swarm.heat_key == Some(key) {
            return;
        }
        let (ax, ay) = self.swarm.axes;
        let b = &self.design.bounds;
        if ax >= b.len() || ay >= b.len() {
            return;
        }
        let n = self.swarm.resolution;
        let plane = Plane {
            axes: (ax, ay),
            ranges: [b[ax], b[ay]],
            base: rec.global_best.clone(),
            resolution: (n, n),
        };
        let Some(t) = self.swarm.heat.request() else {
            return;
        };
        self.swarm.heat_key = Some(key);
        let work = Work::Heatmap {
            problem: self.problem.clone(),
            ctx,
            q: self.q.clone(),
            plane,
        };
        self.submit(JobKind::Heatmap, t, work);
    }

    /// The Bode plot at the sliders' q with the robustness view's draws, if not already
    /// asked for.
    pub fn request_bode(&mut self) {
        if !self.has_controller() {
            let why = self.no_gains_reason();
            self.bode.job.block(why);
            return;
        }
        let key = (
            self.config_version,
            self.q_version,
            self.gains_version,
            self.robustness.draws,
            self.robustness.variation.to_bits(),
        );
        if self.bode.key == Some(key) {
            return;
        }
        let Some(t) = self.bode.job.request() else {
            return;
        };
        self.bode.key = Some(key);
        let work = Work::Bode {
            problem: self.problem.clone(),
            gains: self.gains.clone(),
            center: self.q.clone(),
            settings: self.mc_settings(),
        };
        self.submit(JobKind::Bode, t, work);
    }

    /// Whether the plant has a drawing of its own (the cart, pendulum and cylinder, drawn from
    /// the signals `cart_position`, `phi` and `P_L`); otherwise the animation view plots the
    /// simulation's signals.
    pub fn has_drawing(&self) -> bool {
        let signals = self.problem.plant.signals();
        ["cart_position", "phi", "P_L"]
            .iter()
            .all(|n| signals.iter().any(|s| s.name == *n))
    }

    /// The name of coordinate `k` of the swarm's plane: ε of Algorithm 1, or a gain.
    pub fn axis_name(&self, k: usize) -> String {
        match self.design.space {
            MapSpace::Eps => format!("ε{}", k + 1),
            MapSpace::Gains => format!("f{}", k + 1),
        }
    }

    /// Whether the design searches Algorithm 1's ε box (else there is no ε box to certify).
    pub fn uses_algorithm1(&self) -> bool {
        crate::core::design::seeded::uses_algorithm1(&self.problem)
    }

    /// Grow the certified box about the gains in use, once per configuration and gains.
    pub fn request_certified_box(&mut self) {
        if !self.swarm.show_cert || !self.uses_algorithm1() {
            return;
        }
        let key = (self.config_version, self.gains_version);
        if self.swarm.cert_key == Some(key) {
            return;
        }
        if !self.has_controller() {
            let why = self.no_gains_reason();
            self.swarm.cert.block(why);
            return;
        }
        // Algorithm 1's regions come with the design's first reply.
        let Some(ctx) = self.design.regions.clone() else {
            return;
        };
        let Some(t) = self.swarm.cert.request() else {
            return;
        };
        self.swarm.cert_key = Some(key);
        let work = Work::CertifiedBox {
            problem: self.problem.clone(),
            ctx,
            seed: self.gains.clone(),
        };
        self.submit(JobKind::CertifiedBox, t, work);
    }

    /// Ask for what the visible views show and do not have yet.
    fn ensure_visible(&mut self) {
        if self.view.shows_swarm() {
            self.request_heatmap();
            self.request_certified_box();
        }
        if self.view == View::Bode {
            self.request_bode();
        }
        if self.view == View::Comparison {
            self.request_comparison();
        }
        if self.comparison.table_wanted {
            self.request_comparison_table();
        }
    }

    /// Send the request a slot kept waiting.
    fn resend(&mut self, kind: JobKind) {
        match kind {
            JobKind::Design => self.start_design(),
            JobKind::Heatmap => {
                self.swarm.heat_key = None;
                self.request_heatmap();
            }
            JobKind::StabilityMap => {
                self.swarm.map_key = None;
                self.request_stability_map();
            }
            JobKind::Robustness => self.request_robustness(),
            JobKind::Animation => self.request_animation(),
            JobKind::Controllers => {
                self.comparison.controllers_for = None;
                self.standard_controllers();
            }
            JobKind::Compare => {
                self.comparison.runs_key = None;
                self.request_comparison();
            }
            JobKind::CompareTable => self.request_comparison_table(),
            JobKind::Bode => {
                self.bode.key = None;
                self.request_bode();
            }
            JobKind::CertifiedBox => {
                self.swarm.cert_key = None;
                self.request_certified_box();
            }
        }
    }

    fn slot(&mut self, kind: JobKind) -> &mut dyn jobs::SlotControl {
        match kind {
            JobKind::Design => &mut self.design.job,
            JobKind::Heatmap => &mut self.swarm.heat,
            JobKind::StabilityMap => &mut self.swarm.map,
            JobKind::Robustness => &mut self.robustness.job,
            JobKind::Animation => &mut self.animation.job,
            JobKind::Controllers => &mut self.comparison.controllers,
            JobKind::Compare => &mut self.comparison.runs,
            JobKind::CompareTable => &mut self.comparison.table,
            JobKind::Bode => &mut self.bode.job,
            JobKind::CertifiedBox => &mut self.swarm.cert,
        }
    }

    /// The status of the job feeding a panel, for its stale mark.
    pub fn status(&self, kind: JobKind) -> Status {
        match kind {
            JobKind::Design => self.design.job.status(),
            JobKind::Heatmap => self.swarm.heat.status(),
            JobKind::StabilityMap => self.swarm.map.status(),
            JobKind::Robustness => self.robustness.job.status(),
            JobKind::Animation => self.animation.job.status(),
            JobKind::Controllers => self.comparison.controllers.status(),
            JobKind::Compare => self.comparison.runs.status(),
            JobKind::CompareTable => self.comparison.table.status(),
            JobKind::Bode => self.bode.job.status(),
            JobKind::CertifiedBox => self.swarm.cert.status(),
        }
    }

    fn handle(&mut self, r: Reply) {
        let Reply {
            kind,
            version,
            body,
        } = r;
        let last = body.is_final();
        let latest = version == self.slot(kind).version();
        match body {
            Body::Failed(reason) => {
                if latest {
                    self.say(format!("{} failed: {reason}", kind.name()));
                }
                self.slot(kind).fail(version, reason);
            }
            Body::Cancelled => self.slot(kind).cancelled(version, "by the user".into()),
            Body::Progress { done, total, what } => self.slot(kind).progress(
                version,
                Progress {
                    done,
                    total,
                    what: what.into(),
                },
            ),
            Body::Regions { ctx, bounds } if latest => {
                self.design.regions = Some(ctx);
                self.design.bounds = bounds;
            }
            Body::Iteration(rec) if latest => self.swarm.history.push(*rec),
            Body::RobustDesign(d) if latest => match d {
                Ok(d) => {
                    if d.seeded.is_some() && self.design.bounds.is_empty() {
                        // A seeded search: the swarm's plane is one of gains.
                        self.design.bounds = d.bounds.clone();
                        self.design.space = MapSpace::Gains;
                        let n = self.design.bounds.len();
                        if n >= 2 && (self.swarm.axes.0 >= n || self.swarm.axes.1 >= n) {
                            self.swarm.axes = (0, 1);
                        }
                    }
                    self.design.robust = Some(Arc::from(d));
                    self.swarm.iteration = self.swarm.history.len().saturating_sub(1);
                    if self.gains.is_empty() {
                        self.use_design(Mode::Robust);
                    }
                }
                Err(e) => {
                    self.say(format!("robust-mode design failed: {e}"));
                    self.design.robust_error = Some(e);
                }
            },
            Body::PaperDesign(d) => {
                if latest {
                    self.design.paper = Some(Arc::from(d));
                }
                self.design.job.offer(version, ());
            }
            Body::Heatmap {
                plane,
                values,
                elapsed_s,
            } => {
                let h = panels::HeatData {
                    heatmap: Arc::new(panels::heatmap_from_costs(&plane, &values, version)),
                    plane,
                    costs: values,
                };
                if self.swarm.heat.offer(version, h) {
                    self.swarm.heat_ms = elapsed_s * 1e3;
                }
            }
            Body::StabilityMap { map, .. } => {
                self.swarm.map.offer(version, *map);
            }
            Body::Robustness(s) => {
                let ms = s.elapsed_s * 1e3;
                if self.robustness.job.offer(version, *s) {
                    self.robustness.compute_ms = ms;
                }
            }
            Body::Animation(a) => {
                self.animation.job.offer(version, *a);
                let end = self.animation.end();
                self.animation.time = self.animation.time.min(end);
            }
            Body::Controllers(c) => {
                for (kind, why) in &c.missing {
                    self.say(format!(
                        "comparison: no {} design for this plant ({why}); it is left out",
                        kind.title()
                    ));
                }
                self.comparison.controllers.offer(version, *c);
            }
            Body::Compare(runs) => {
                self.comparison.runs.offer(version, runs);
            }
            Body::CompareTable(t) => {
                self.comparison.table.offer(version, *t);
            }
            Body::Bode(b) => {
                let ms = b.elapsed_s * 1e3;
                if self.bode.job.offer(version, *b) {
                    self.bode.compute_ms = ms;
                }
            }
            Body::CertifiedBox(b) => {
                self.swarm.cert.offer(version, *b);
            }
            // Parts of a superseded design.
            Body::Regions { .. } | Body::Iteration(_) | Body::RobustDesign(_) => {}
        }
        if last && self.slot(kind).finish(version) {
            self.resend(kind);
        }
        if last && kind == JobKind::Design && !self.has_controller() {
            // Nothing to run the loop with: say so in the panels that need gains.
            self.request_robustness();
            self.request_animation();
        }
        self.ensure_visible();
    }

    // ----- commands -------------------------------------------------------------------------

    /// Carry out what the views asked for.
    pub fn apply_all(&mut self, commands: Vec<Command>) {
        for c in commands {
            self.apply(c);
        }
    }

    pub fn apply(&mut self, c: Command) {
        match c {
            Command::SetView(v) => self.view = v,
            Command::SetQ { index, value } => self.set_q(index, value),
            Command::Nominal => {
                self.q = self.problem.qbox.nominal_q().into_vec();
                self.q_changed();
            }
            Command::SetVariation(v) => {
                let max = crate::core::config::limits::MAX_VARIATION;
                if v.is_finite() && (0.0..=max).contains(&v) {
                    self.robustness.variation = v;
                    self.request_robustness();
                    self.request_animation();
                } else {
                    // Beyond the limit the draws would fail later, in the job.
                    self.refuse(
                        "± %",
                        v,
                        &format!("must be a percentage from 0 to {}", format::number(max)),
                    );
                }
            }
            Command::SetDraws(n) => {
                if n.is_finite() && n >= 1.0 && n <= MAX_DRAWS as f64 {
                    self.robustness.draws = n.round() as usize;
                    self.request_robustness();
                    self.request_animation();
                } else {
                    self.refuse(
                        "N",
                        n,
                        &format!("must be a whole number from 1 to {MAX_DRAWS}"),
                    );
                }
            }
            Command::MakeUncertain(name) => self.make_uncertain(&name),
            Command::LoadScenario(i) => self.load_scenario(i),
            Command::UsePaperGains => self.use_paper_gains(),
            Command::UseDesign(m) => self.use_design(m),
            Command::Redesign => {
                // The same configuration: its designs stay usable if this run is cancelled.
                let replaced = (self.design.robust.clone(), self.design.paper.clone());
                self.start_design();
                self.design.replaced = Some(replaced);
            }
            Command::CancelDesign => {
                if self.design.job.busy() {
                    self.design.job.cancel();
                    if let Some((robust, paper)) = self.design.replaced.take() {
                        if self.design.robust.is_none() {
                            self.design.robust = robust;
                        }
                        if self.design.paper.is_none() {
                            self.design.paper = paper;
                        }
                    }
                    self.say("design cancelled; the earlier designs stay usable");
                }
            }
            Command::TogglePlay => self.set_playing(!self.animation.playing),
            Command::SetPlaying(p) => self.set_playing(p),
            Command::SetLooping(l) => self.animation.looping = l,
            Command::Restart => {
                self.animation.time = 0.0;
                self.animation.playing = true;
            }
            Command::SetTime(t) => {
                let end = self.animation.end();
                if t.is_finite() && (0.0..=end).contains(&t) {
                    self.animation.time = t;
                } else {
                    self.refuse("t", t, &format!("must lie in the horizon, 0 to {end} s"));
                }
            }
            Command::SetSpeed(v) => {
                if v.is_finite() && v > 0.0 && v <= 100.0 {
                    self.animation.speed = v;
                } else {
                    self.refuse("speed", v, "must lie in (0, 100]");
                }
            }
            Command::SetInitialAngle(deg) => {
                if deg.is_finite() && deg.abs() < MAX_INITIAL_OUTPUT_DEG {
                    self.animation.initial_angle_deg = deg;
                    self.animation.time = 0.0;
                    self.request_animation();
                } else {
                    self.refuse("φ0", deg, "must lie strictly between −90° and 90°");
                }
            }
            Command::SetInitialOutput(y0) => {
                let max = MAX_INITIAL_OUTPUT_DEG.to_radians();
                if y0.is_finite() && y0.abs() < max {
                    self.animation.initial_angle_deg = y0.to_degrees();
                    self.animation.time = 0.0;
                    self.request_animation();
                } else {
                    self.refuse(
                        "y(0)",
                        y0,
                        &format!(
                            "must lie strictly between −{0} and {0}",
                            format::number(max)
                        ),
                    );
                }
            }
            Command::SetAnimationSignal(k) => {
                if k < self.problem.plant.signals().len() {
                    self.animation.signal = k;
                }
            }
            Command::SetNonlinear(n) => {
                self.animation.nonlinear = n;
                self.request_animation();
            }
            Command::SetGhosts(g) => {
                self.animation.ghosts = g;
                self.request_animation();
            }
            Command::SwarmPlaying(p) => {
                if p && self.swarm.iteration + 1 >= self.swarm.history.len() {
                    self.swarm.iteration = 0;
                }
                self.swarm.playing = p;
            }
            Command::StepSwarm(d) => self.step_swarm(d),
            Command::SetIteration(i) => {
                if i < self.swarm.history.len() {
                    self.swarm.iteration = i;
                    self.request_heatmap();
                }
            }
            Command::Say(m) => self.say(m),
            Command::SetIterationTyped(v) => {
                let n = self.swarm.history.len();
                let k = v.round();
                if v.is_finite() && k >= 0.0 && (k as usize) < n {
                    self.apply(Command::SetIteration(k as usize));
                } else {
                    self.refuse(
                        "iteration",
                        v,
                        &format!("the recorded iterations are 0 to {}", n.saturating_sub(1)),
                    );
                }
            }
            Command::SetAxes(x, y) => {
                if x != y && x < self.design.bounds.len() && y < self.design.bounds.len() {
                    self.swarm.axes = (x, y);
                    self.request_heatmap();
                } else {
                    self.say("the two axes of the swarm's plane must differ");
                }
            }
            Command::ShowCertifiedBox(s) => {
                self.swarm.show_cert = s;
                if !s {
                    self.swarm.cert.cancel();
                }
                self.swarm.cert_key = None;
                self.request_certified_box();
            }
            Command::ShowMap(s) => {
                self.swarm.show_map = s;
                if !s {
                    self.swarm.map.cancel();
                }
                self.swarm.map_key = None;
                self.request_stability_map();
            }
            Command::SetSignal(s) => {
                if s < self.problem.plant.signals().len() {
                    self.robustness.signal = s;
                }
            }
            Command::SetPoleZoom(z) => {
                if z.is_finite() && z > 0.0 {
                    self.robustness.pole_zoom = z;
                } else {
                    self.refuse("pole zoom", z, "must be a positive number");
                }
            }
            Command::SetTraceDisplay(d) => self.robustness.display = d,
            Command::SetCompareVariation(v) => self.comparison.variation = v,
            Command::ComputeTable => self.request_comparison_table(),
            Command::CancelTable => {
                self.comparison.table_wanted = false;
                self.comparison.table.cancel();
            }
            Command::SetFilePath(p) => self.file_path = p,
            Command::Load => {
                let path = self.file_path.clone();
                let msg = self.load_file(&path).unwrap_or_else(|e| e);
                self.say(msg);
            }
            Command::SaveConfig => {
                let path = self.file_path.clone();
                let msg = self
                    .save_config(&path)
                    .map(|()| format!("configuration saved to {path}"))
                    .unwrap_or_else(|e| e);
                self.say(msg);
            }
            Command::SaveDesign => {
                let path = design_path(&self.file_path);
                let msg = self
                    .save_design(&path)
                    .map(|()| format!("design saved to {path}"))
                    .unwrap_or_else(|e| e);
                self.say(msg);
            }
            Command::SaveBoth => {
                let path = self.file_path.clone();
                let design = design_path(&path);
                let msg = self
                    .save_config(&path)
                    .and_then(|()| self.save_design(&design))
                    .map(|()| format!("saved {path} and {design}"))
                    .unwrap_or_else(|e| e);
                self.say(msg);
            }
            Command::ExportTraces => {
                let path = csv_path(&self.file_path);
                let msg = match self.export_traces(&path) {
                    Ok(()) => format!("traces written to {path}"),
                    Err(e) => e,
                };
                self.say(msg);
            }
            Command::Screenshot => self.request_screenshot(),
            Command::Reset => {
                self.animation.time = 0.0;
                self.swarm.iteration = 0;
                self.request_heatmap();
            }
            Command::ToggleHelp => self.overlays.help = !self.overlays.help,
            Command::ShowHelp(s) => self.overlays.help = s,
            Command::ShowMessages(s) => self.overlays.messages = s,
            Command::ToggleControls => self.overlays.hide_controls = !self.overlays.hide_controls,
        }
        self.ensure_visible();
    }

    fn refuse(&mut self, what: &str, value: f64, why: &str) {
        self.say(format!("{what} = {} refused: {why}", format::number(value)));
    }

    fn set_playing(&mut self, p: bool) {
        if p && self.animation.time >= self.animation.end() {
            self.animation.time = 0.0;
        }
        self.animation.playing = p;
    }

    /// A value for slider `index`: taken when the model accepts it (the slider widens to
    /// show it), refused with the reason otherwise; never clamped.
    fn set_q(&mut self, index: usize, value: f64) {
        let Some(u) = self.problem.qbox.params.get(index) else {
            return;
        };
        let name = u.name.clone();
        let mut q = self.q.clone();
        q[index] = value;
        match check_point(&self.problem, &q, &self.gains, &self.animation_settings()) {
            Ok(()) => {
                let widened = self.sliders.get_mut(index).and_then(|s| {
                    (value < s.lo || value > s.hi).then(|| {
                        s.include(value);
                        (s.lo, s.hi)
                    })
                });
                if let Some((lo, hi)) = widened {
                    self.say(format!(
                        "{name} = {} is outside the slider; the slider now spans {} to {}",
                        format::number(value),
                        format::number(lo),
                        format::number(hi)
                    ));
                }
                self.q = q;
                self.q_changed();
            }
            Err(e) => {
                let kept = format::number(self.q[index]);
                self.say(format!(
                    "{name} = {} refused ({e}); kept {kept}",
                    format::number(value)
                ));
            }
        }
    }

    /// Lay scenario `i` over the paper's configuration and show the paper's printed gains on
    /// it (where they fit): how the paper's design fares there.
    fn load_scenario(&mut self, i: usize) {
        let Some(sc) = scenarios::SCENARIOS.get(i) else {
            return;
        };
        let loaded = sc
            .config()
            .and_then(|c| self.set_config(c))
            .map_err(|e| e.to_string());
        match loaded {
            Ok(()) => {
                self.scenario = Some(i);
                if let Some(f) = paper_gains_for(&self.problem) {
                    self.gains = f;
                    self.gains_source = "the paper's printed gains".into();
                    self.gains_changed();
                }
                self.say(format!("scenario: {} ({})", sc.title, sc.summary));
            }
            Err(e) => self.say(format!("scenario {} not loaded: {e}", sc.id)),
        }
    }

    fn make_uncertain(&mut self, name: &str) {
        let Some(i) = self.problem.plant.parameter_index(name) else {
            return;
        };
        let nom = self.problem.qbox.nominal[i];
        let mut cfg = self.problem.config.clone();
        cfg.uncertainty
            .insert(name.to_string(), vec![0.8 * nom, 1.2 * nom]);
        // The sliders stay where they are; the new one starts at its nominal value.
        let before: Vec<(String, f64)> = self
            .problem
            .qbox
            .names()
            .iter()
            .map(|n| n.to_string())
            .zip(self.q.iter().copied())
            .collect();
        match self.set_config(cfg) {
            Ok(()) => {
                let mut moved = false;
                for (k, u) in self.problem.qbox.params.iter().enumerate() {
                    if let Some((_, v)) = before.iter().find(|(n, _)| *n == u.name) {
                        moved |= self.q[k] != *v;
                        self.q[k] = *v;
                    }
                }
                if moved {
                    self.q_changed();
                }
                self.say(format!(
                    "{name} is now uncertain, ±20 % about {}; the other sliders kept their values",
                    format::number(nom)
                ))
            }
            Err(e) => self.say(e.to_string()),
        }
    }

    /// The sliders moved: every view that depends on q is refreshed.
    pub fn q_changed(&mut self) {
        self.q_version += 1;
        self.request_robustness();
        self.request_animation();
        self.ensure_visible();
    }

    fn gains_changed(&mut self) {
        self.gains_version += 1;
        self.request_robustness();
        self.request_animation();
        self.ensure_visible();
    }

    /// Swap in another configuration (loaded, or with one more uncertain parameter).
    pub fn set_config(&mut self, config: Config) -> crate::core::error::Result<()> {
        let problem = Arc::new(Problem::new(config)?);
        self.q = problem.qbox.nominal_q().into_vec();
        self.sliders = problem
            .qbox
            .params
            .iter()
            .map(|u| SliderRange::around(u.lo, u.hi))
            .collect();
        if problem.given.is_some() {
            self.gains.clear();
            self.gains_source = initial_source(&problem, &[]);
        } else if self.gains.len() != problem.gains_dim() || self.problem.given.is_some() {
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
        self.animation.signal = 0;
        self.robustness.signal = 0;
        self.config_version += 1;
        self.gains_version += 1;
        self.design.regions = None;
        self.design.bounds.clear();
        self.design.space = MapSpace::Eps;
        // What was computed for the old configuration no longer applies.
        self.swarm.heat.clear();
        self.swarm.map.clear();
        self.robustness.job.clear();
        self.bode.job.clear();
        self.swarm.cert.clear();
        self.animation.job.clear();
        self.comparison.runs.clear();
        self.comparison.table.clear();
        self.swarm.playing = false;
        self.start_design();
        self.q_changed();
        Ok(())
    }

    /// Use the designed gains of one mode in the views.
    pub fn use_design(&mut self, mode: Mode) {
        let d = match mode {
            Mode::Robust => self.design.robust.clone(),
            Mode::Paper => self.design.paper.clone(),
        };
        match d {
            Some(d) => {
                self.gains = d.gains.clone();
                self.gains_source = format!("the {}-mode PSO design", mode.as_str());
                self.gains_changed();
            }
            None => self.say(format!(
                "no {}-mode design yet (it is computing, or it failed)",
                mode.as_str()
            )),
        }
    }

    /// Whether the plant has printed gains of the loop's size (the paper's, for its plant).
    pub fn has_paper_gains(&self) -> bool {
        paper_gains_for(&self.problem).is_some()
    }

    /// Use the paper's printed gains (Section 5), where the loop has their size.
    pub fn use_paper_gains(&mut self) {
        if let Some(f) = paper_gains_for(&self.problem) {
            self.gains = f;
            self.gains_source = "the paper's printed gains".into();
            self.gains_changed();
        } else {
            self.say(format!(
                "the paper's gains have {} entries; this loop needs {}",
                PAPER_GAINS.len(),
                self.problem.gains_dim()
            ));
        }
    }

    /// Advance the animation and the swarm playback by `dt` seconds of wall time. The
    /// animation stops at the end of its horizon unless it loops.
    pub fn advance(&mut self, dt: f64) {
        if self.animation.playing && self.animation.trajectory().is_some() {
            let end = self.animation.end();
            self.animation.time += dt * self.animation.speed;
            if self.animation.time >= end {
                if self.animation.looping && end > 0.0 {
                    self.animation.time %= end;
                } else {
                    self.animation.time = end;
                    self.animation.playing = false;
                }
            }
        }
        if self.swarm.playing {
            if self.swarm.iteration + 1 >= self.swarm.history.len() {
                self.swarm.playing = false;
            } else {
                self.step_swarm(1);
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
        if path.trim().is_empty() {
            return Err("cannot load: the file field is empty".into());
        }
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
            self.gains_changed();
            return Ok(format!("loaded the design in {path}"));
        }
        let cfg = Config::from_toml_str(&text, path).map_err(|e| e.to_string())?;
        self.set_config(cfg).map_err(|e| e.to_string())?;
        self.scenario = None;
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
        let Some(s) = self.robustness.snapshot() else {
            return Err("no traces yet".into());
        };
        use crate::core::analysis::montecarlo::with_unit;
        // Each row carries its run's q, so that a run can be rebuilt from the file alone.
        let mut out = String::from("run");
        let r = &s.report;
        for (i, name) in r.parameter_names.iter().enumerate() {
            out.push(',');
            out.push_str(&with_unit(name, r.parameter_units.get(i).map_or("", |u| u)));
        }
        out.push_str(",stable,diverged,");
        out.push_str(&with_unit("t", "s"));
        let names = self.problem.plant.signals();
        for n in names {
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
        save_file(path, out.as_bytes())
    }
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

impl Stale {
    /// One line for a panel's stale mark.
    pub fn mark(&self) -> String {
        format!("stale: {}", self.reason())
    }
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
