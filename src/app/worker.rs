//! The worker pool: jobs run on rayon threads and stream their results back over a channel,
//! then wake the UI. The UI thread never computes and never blocks; headless rendering runs
//! the very same jobs synchronously, so its frames are deterministic.

use crate::core::analysis::compare::{
    ControllerKind, ControllerRun, VariationTable, design_all, responses_at, run_variation,
};
use crate::core::analysis::explore::{Plane, RobustnessSnapshot, cost_surface, robustness_about};
use crate::core::analysis::montecarlo::MonteCarloSettings;
use crate::core::analysis::sim::{SimSettings, Trajectory, simulate};
use crate::core::analysis::stability_map::{MapSpec, StabilityMap, stability_map};
use crate::core::design::modes::{Design, Hooks, Mode, design};
use crate::core::design::pso::{ChannelObserver, IterationRecord};
use crate::core::design::regions::{RegionContext, design_bounds};
use crate::core::design::seeded::uses_algorithm1;
use crate::core::model::problem::Problem;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc::{Receiver, Sender, channel, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::Instant;

pub enum Job {
    /// The robust-mode PSO (streamed iteration by iteration) then the paper pipeline.
    Design {
        problem: Arc<Problem>,
        cancel: Arc<AtomicBool>,
    },
    Heatmap {
        problem: Arc<Problem>,
        ctx: Arc<RegionContext>,
        q: Vec<f64>,
        plane: Plane,
        version: u64,
    },
    Robustness {
        problem: Arc<Problem>,
        gains: Vec<f64>,
        center: Vec<f64>,
        settings: MonteCarloSettings,
        version: u64,
    },
    Animation {
        problem: Arc<Problem>,
        gains: Vec<f64>,
        q: Vec<f64>,
        settings: SimSettings,
        version: u64,
    },
    /// The five controllers of the comparison study, designed at nominal, simulated at q.
    Compare {
        problem: Arc<Problem>,
        gains: Vec<f64>,
        q: Vec<f64>,
        settings: SimSettings,
        version: u64,
    },
    /// The certified stability map of a plane of the box, coarse to fine.
    StabilityMap {
        problem: Arc<Problem>,
        spec: MapSpec,
        version: u64,
        cancel: Arc<AtomicBool>,
    },
    /// The comparison table (Tables 2–4 layout) for one variation.
    CompareTable {
        problem: Arc<Problem>,
        gains: Vec<f64>,
        settings: MonteCarloSettings,
    },
}

pub enum Reply {
    /// Stability regions and bounds, ready before the PSO starts.
    Regions {
        ctx: Arc<RegionContext>,
        bounds: Vec<[f64; 2]>,
    },
    Iteration(Box<IterationRecord>),
    RobustDesign(Box<Design>),
    PaperDesign(Box<Design>),
    Heatmap {
        version: u64,
        plane: Plane,
        values: Vec<f64>,
        elapsed_s: f64,
    },
    Robustness {
        version: u64,
        snapshot: Box<RobustnessSnapshot>,
    },
    Animation {
        version: u64,
        trajectory: Box<Trajectory>,
    },
    Compare {
        version: u64,
        runs: Vec<(ControllerKind, ControllerRun)>,
    },
    CompareTable(Box<VariationTable>),
    StabilityMap {
        version: u64,
        map: Box<StabilityMap>,
    },
    Failed {
        what: &'static str,
        message: String,
    },
}

/// Run one job, handing each result to `send` as it is ready.
pub fn run_job(job: Job, send: &(dyn Fn(Reply) + Sync)) {
    match job {
        Job::Design { problem, cancel } => {
            // Algorithm 1's regions, where the design runs on them (a seeded box of gains has
            // no ε plane for the cost surface).
            if uses_algorithm1(&problem) {
                let checks = problem.check_set();
                let ctx = match RegionContext::new(&problem, &checks) {
                    Ok(c) => Arc::new(c),
                    Err(e) => {
                        return send(Reply::Failed {
                            what: "design",
                            message: e.to_string(),
                        });
                    }
                };
                match design_bounds(&problem, &ctx) {
                    Ok((bounds, _)) => send(Reply::Regions {
                        ctx: ctx.clone(),
                        bounds,
                    }),
                    Err(e) => {
                        return send(Reply::Failed {
                            what: "design",
                            message: e.to_string(),
                        });
                    }
                }
            }
            // Stream the swarm through a bounded channel drained here, so no record is lost
            // and the solver never blocks on the UI.
            let (tx, rx) = sync_channel::<IterationRecord>(4096);
            let robust = std::thread::scope(|scope| {
                scope.spawn(|| {
                    for rec in rx {
                        send(Reply::Iteration(Box::new(rec)));
                    }
                });
                let mut obs = ChannelObserver(tx);
                let hooks = Hooks {
                    cancel: Some(&cancel),
                    observer: Some(&mut obs),
                    ..Hooks::default()
                };
                design(&problem, Mode::Robust, hooks)
                // `obs` (the sender) drops here, which ends the forwarding loop.
            });
            match robust {
                Ok(d) => send(Reply::RobustDesign(Box::new(d))),
                Err(e) => send(Reply::Failed {
                    what: "robust design",
                    message: e.to_string(),
                }),
            }
            let hooks = Hooks {
                cancel: Some(&cancel),
                ..Hooks::default()
            };
            match design(&problem, Mode::Paper, hooks) {
                Ok(d) => send(Reply::PaperDesign(Box::new(d))),
                Err(e) => send(Reply::Failed {
                    what: "paper design",
                    message: e.to_string(),
                }),
            }
        }
        Job::Heatmap {
            problem,
            ctx,
            q,
            plane,
            version,
        } => {
            let start = Instant::now();
            let values = cost_surface(&problem, &ctx, &q, &plane);
            send(Reply::Heatmap {
                version,
                plane,
                values,
                elapsed_s: start.elapsed().as_secs_f64(),
            });
        }
        Job::Robustness {
            problem,
            gains,
            center,
            settings,
            version,
        } => match robustness_about(&problem, &gains, &center, &settings) {
            Ok(s) => send(Reply::Robustness {
                version,
                snapshot: Box::new(s),
            }),
            Err(e) => send(Reply::Failed {
                what: "robustness",
                message: e.to_string(),
            }),
        },
        Job::Compare {
            problem,
            gains,
            q,
            settings,
            version,
        } => {
            let runs = design_all(&problem, &problem.config.compare, &gains)
                .and_then(|c| responses_at(&problem, &c, &q, &settings));
            match runs {
                Ok(runs) => send(Reply::Compare { version, runs }),
                Err(e) => send(Reply::Failed {
                    what: "comparison",
                    message: e.to_string(),
                }),
            }
        }
        Job::StabilityMap {
            problem,
            spec,
            version,
            cancel,
        } => {
            let mut update = |m: &StabilityMap| {
                send(Reply::StabilityMap {
                    version,
                    map: Box::new(m.clone()),
                })
            };
            // A cancelled map was superseded by a newer request: nothing to report.
            match stability_map(&problem, &spec, Some(&cancel), &mut update) {
                Ok(m) => send(Reply::StabilityMap {
                    version,
                    map: Box::new(m),
                }),
                Err(crate::core::error::HipsoError::Cancelled) => {}
                Err(e) => send(Reply::Failed {
                    what: "stability map",
                    message: e.to_string(),
                }),
            }
        }
        Job::CompareTable {
            problem,
            gains,
            settings,
        } => {
            let table = design_all(&problem, &problem.config.compare, &gains)
                .and_then(|c| run_variation(&problem, &c, &settings, None));
            match table {
                Ok(t) => send(Reply::CompareTable(Box::new(t))),
                Err(e) => send(Reply::Failed {
                    what: "comparison table",
                    message: e.to_string(),
                }),
            }
        }
        Job::Animation {
            problem,
            gains,
            q,
            settings,
            version,
        } => match simulate(&problem, &problem.qbox.point(&q), &gains, &settings) {
            Ok(t) => send(Reply::Animation {
                version,
                trajectory: Box::new(t),
            }),
            Err(e) => send(Reply::Failed {
                what: "animation",
                message: e.to_string(),
            }),
        },
    }
}

type Waker = Arc<dyn Fn() + Send + Sync>;

/// Background execution on the rayon pool.
pub struct Worker {
    tx: Sender<Reply>,
    rx: Receiver<Reply>,
    waker: Arc<Mutex<Option<Waker>>>,
}

impl Default for Worker {
    fn default() -> Self {
        let (tx, rx) = channel();
        Worker {
            tx,
            rx,
            waker: Arc::new(Mutex::new(None)),
        }
    }
}

impl Worker {
    /// Called after each reply is sent (the window passes winit's `request_redraw`).
    pub fn set_waker(&self, w: Waker) {
        if let Ok(mut g) = self.waker.lock() {
            *g = Some(w);
        }
    }

    pub fn submit(&self, job: Job) {
        let tx = Mutex::new(self.tx.clone());
        let waker = self.waker.lock().ok().and_then(|g| g.clone());
        rayon::spawn(move || {
            let send = |r: Reply| {
                if let Ok(tx) = tx.lock() {
                    let _ = tx.send(r);
                }
                if let Some(w) = &waker {
                    w();
                }
            };
            run_job(job, &send);
        });
    }

    /// Replies that have arrived, without blocking.
    pub fn poll(&self) -> Vec<Reply> {
        self.rx.try_iter().collect()
    }
}

/// Run a job on this thread and collect its replies (headless and tests).
pub fn run_blocking(job: Job) -> Vec<Reply> {
    let out = Mutex::new(Vec::new());
    run_job(job, &|r| {
        if let Ok(mut v) = out.lock() {
            v.push(r);
        }
    });
    out.into_inner().unwrap_or_default()
}
