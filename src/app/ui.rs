//! The egui layout: controls, tables and labels around the wgpu panels. It reads the app's
//! state, draws, and turns user input into requests to the worker; it does no math.

use super::panels::{self, animation_scene, poles_scene, swarm_scene, traces_scene};
use super::{HipsoApp, View};
use crate::core::design::modes::Mode;
use crate::render::Scene;
use crate::render::bridge::panel_shape;
use egui::{Color32, RichText, Ui};
use std::sync::Arc;

const PANEL_ANIMATION: u64 = 1;
const PANEL_SWARM: u64 = 2;
const PANEL_TRACES: u64 = 3;
const PANEL_POLES: u64 = 4;
const PANEL_COMPARE: u64 = 5;
const PANEL_HISTORY: u64 = 6;
const PANEL_CASES: u64 = 7;
const PANEL_AVERAGES: u64 = 8;

/// The whole window's contents.
pub fn app_ui(app: &mut HipsoApp, ui: &mut Ui) {
    keyboard(app, ui);
    egui::Panel::top("top").show(ui, |ui| top_bar(app, ui));
    egui::Panel::bottom("status").show(ui, |ui| status_bar(app, ui));
    egui::Panel::left("controls")
        .default_size(260.0)
        .show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| controls(app, ui));
        });
    egui::CentralPanel::default_margins().show(ui, |ui| match app.view {
        View::Animation => animation_view(app, ui),
        View::Swarm => swarm_view(app, ui),
        View::Robustness => robustness_view(app, ui),
        View::Convergence => convergence_view(app, ui),
        View::Comparison => comparison_view(app, ui),
        View::All => {
            // A 2×2 grid of the four views, each in its own clipped child ui.
            let full = ui.available_rect_before_wrap();
            let w = 0.5 * full.width();
            let h = 0.5 * full.height();
            let views: [fn(&mut HipsoApp, &mut Ui); 4] = [
                animation_view,
                swarm_view,
                robustness_view,
                convergence_view,
            ];
            for (k, view) in views.iter().enumerate() {
                let min = full.min + egui::vec2((k % 2) as f32 * w, (k / 2) as f32 * h);
                let rect = egui::Rect::from_min_size(min, egui::vec2(w - 6.0, h - 6.0));
                ui.scope_builder(egui::UiBuilder::new().max_rect(rect), |ui| {
                    ui.set_clip_rect(rect);
                    view(app, ui);
                });
            }
            ui.allocate_rect(full, egui::Sense::hover());
        }
    });
}

fn keyboard(app: &mut HipsoApp, ui: &mut Ui) {
    let (space, right, left, r, save, shot) = ui.input(|i| {
        (
            i.key_pressed(egui::Key::Space),
            i.key_pressed(egui::Key::ArrowRight),
            i.key_pressed(egui::Key::ArrowLeft),
            i.key_pressed(egui::Key::R) && !i.modifiers.command,
            i.key_pressed(egui::Key::S) && i.modifiers.command,
            i.key_pressed(egui::Key::F12),
        )
    });
    if shot {
        app.request_screenshot();
    }
    if ui.ctx().egui_wants_keyboard_input() {
        return;
    }
    if space {
        app.animation.playing = !app.animation.playing;
        app.swarm.playing = !app.swarm.playing && app.view == View::Swarm;
    }
    if right {
        app.step_swarm(1);
    }
    if left {
        app.step_swarm(-1);
    }
    if r {
        app.animation.time = 0.0;
        app.swarm.iteration = 0;
        app.request_heatmap();
    }
    if save {
        let path = app.file_path.clone();
        let msg = app
            .save_design(&design_path(&path))
            .and_then(|()| app.save_config(&path));
        app.messages.push(
            msg.map(|()| format!("saved {path} and its design"))
                .unwrap_or_else(|e| e),
        );
    }
}

fn top_bar(app: &mut HipsoApp, ui: &mut Ui) {
    ui.horizontal(|ui| {
        ui.label(RichText::new("hipso").strong());
        ui.separator();
        for v in View::ALL {
            ui.selectable_value(&mut app.view, v, v.name());
        }
        ui.separator();
        let label = ui.label("file:");
        ui.add(egui::TextEdit::singleline(&mut app.file_path).desired_width(140.0))
            .labelled_by(label.id);
        if ui.button("load").clicked() {
            let path = app.file_path.clone();
            let msg = app.load_file(&path).unwrap_or_else(|e| e);
            app.messages.push(msg);
        }
        if ui.button("save config").clicked() {
            let path = app.file_path.clone();
            let msg = app
                .save_config(&path)
                .map(|()| format!("configuration saved to {path}"))
                .unwrap_or_else(|e| e);
            app.messages.push(msg);
        }
        if ui.button("save design").clicked() {
            let path = design_path(&app.file_path);
            let msg = app
                .save_design(&path)
                .map(|()| format!("design saved to {path}"))
                .unwrap_or_else(|e| e);
            app.messages.push(msg);
        }
        if ui.button("export traces (CSV)").clicked() {
            let path = csv_path(&app.file_path);
            let msg = match app.export_traces(&path) {
                Ok(()) => format!("traces written to {path}"),
                Err(e) => e,
            };
            app.messages.push(msg);
        }
        if ui.button("screenshot (PNG)").clicked() {
            app.request_screenshot();
        }
    });
}

fn design_path(p: &str) -> String {
    match p.rsplit_once('.') {
        Some((stem, _)) => format!("{stem}-design.toml"),
        None => format!("{p}-design.toml"),
    }
}

fn csv_path(p: &str) -> String {
    match p.rsplit_once('.') {
        Some((stem, _)) => format!("{stem}-traces.csv"),
        None => format!("{p}-traces.csv"),
    }
}

fn status_bar(app: &mut HipsoApp, ui: &mut Ui) {
    ui.horizontal(|ui| {
        if app.show_timings {
            ui.label(format!("frame {:.1} ms", app.frame_ms));
            ui.separator();
            let budget = if app.robustness.compute_ms <= 1000.0 / 60.0 {
                "fits a 60 fps frame"
            } else {
                "over one 60 fps frame"
            };
            ui.label(format!(
                "{} draws computed in {:.1} ms ({budget})",
                app.robustness.draws, app.robustness.compute_ms
            ));
            ui.separator();
            ui.label(format!("heat map {:.1} ms", app.swarm.heat_ms));
        } else {
            ui.label(format!(
                "{} draws; timings hidden in headless renders",
                app.robustness.draws
            ));
        }
        ui.separator();
        ui.label(&app.adapter);
        if let Some(m) = app.messages.last() {
            ui.separator();
            ui.label(RichText::new(m).color(Color32::LIGHT_YELLOW));
        }
    });
}

/// Slider range for one uncertain parameter: past Q on both sides, log when Q spans a decade.
fn slider_range(lo: f64, hi: f64) -> (f64, f64, bool) {
    if lo > 0.0 && hi / lo >= 10.0 {
        (lo / 3.0, hi * 3.0, true)
    } else {
        let w = hi - lo;
        (
            (lo - 0.5 * w).max(if lo > 0.0 { lo * 0.1 } else { 0.0 }),
            hi + 0.5 * w,
            false,
        )
    }
}

fn controls(app: &mut HipsoApp, ui: &mut Ui) {
    ui.heading("uncertainty q");
    let mut changed = false;
    let params = app.problem.qbox.params.clone();
    for (k, u) in params.iter().enumerate() {
        let (a, b, log) = slider_range(u.lo, u.hi);
        ui.label(format!("{} (Q: {:.3e} .. {:.3e})", u.name, u.lo, u.hi));
        let r = ui.add(
            egui::Slider::new(&mut app.q[k], a..=b)
                .logarithmic(log)
                .text(u.name.as_str())
                .custom_formatter(|v, _| format!("{v:.4e}")),
        );
        changed |= r.changed();
        range_bar(ui, a, b, u.lo, u.hi, app.q[k], log);
    }
    if ui.button("back to nominal").clicked() {
        app.q = app.problem.qbox.nominal_q();
        changed = true;
    }
    if changed {
        app.q_changed();
    }
    ui.separator();
    ui.label("draws about q:");
    let mut rchanged = false;
    rchanged |= ui
        .add(egui::Slider::new(&mut app.robustness.variation, 0.0..=100.0).text("± %"))
        .changed();
    rchanged |= ui
        .add(egui::Slider::new(&mut app.robustness.draws, 1..=500).text("N"))
        .changed();
    if rchanged {
        app.request_robustness();
    }
    ui.separator();
    // Make another plant parameter uncertain (±20 % about its nominal value).
    let certain: Vec<String> = app
        .problem
        .plant
        .parameters()
        .iter()
        .filter(|s| !app.problem.qbox.params.iter().any(|u| u.name == s.name))
        .map(|s| s.name.to_string())
        .collect();
    if !certain.is_empty() {
        app.add_param = app.add_param.min(certain.len() - 1);
        ui.horizontal(|ui| {
            egui::ComboBox::new("add_param", "parameter")
                .selected_text(certain[app.add_param].as_str())
                .show_ui(ui, |ui| {
                    for (i, n) in certain.iter().enumerate() {
                        ui.selectable_value(&mut app.add_param, i, n.as_str());
                    }
                });
            if ui.button("make uncertain ±20 %").clicked() {
                let name = certain[app.add_param].as_str();
                let mut cfg = app.problem.config.clone();
                if let Some(i) = app.problem.plant.parameter_index(name) {
                    let nom = app.problem.qbox.nominal[i];
                    cfg.uncertainty
                        .insert(name.to_string(), vec![0.8 * nom, 1.2 * nom]);
                    if let Err(e) = app.set_config(cfg) {
                        app.messages.push(e.to_string());
                    }
                }
            }
        });
    }
    ui.separator();
    ui.heading("design");
    ui.label(format!("in use: {}", app.gains_source));
    for (i, g) in app.gains.iter().enumerate() {
        ui.monospace(format!("f{} = {:+.5e}", i + 1, g));
    }
    ui.horizontal(|ui| {
        if ui.button("redesign").clicked() {
            app.start_design();
        }
        if ui.button("cancel").clicked() {
            app.cancel.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    });
    ui.horizontal(|ui| {
        if ui
            .add_enabled(app.robust.is_some(), egui::Button::new("use robust"))
            .clicked()
        {
            app.use_design(Mode::Robust);
        }
        if ui
            .add_enabled(app.paper.is_some(), egui::Button::new("use paper"))
            .clicked()
        {
            app.use_design(Mode::Paper);
        }
    });
    let ms = |d: &crate::core::design::modes::Design| {
        if app.show_timings {
            format!(", {:.0} ms", d.elapsed_s * 1e3)
        } else {
            String::new()
        }
    };
    if let Some(d) = &app.paper {
        ui.label(format!(
            "paper mode: mean ISE {:.5e}, {} evaluations{}",
            d.mean_ise,
            d.evaluations,
            ms(d)
        ));
    }
    if let Some(d) = &app.robust {
        ui.label(format!("robust mode: mean ISE {:.5e}{}", d.mean_ise, ms(d)));
    }
}

/// A bar under a slider: its range, Q highlighted, and the current value.
fn range_bar(ui: &mut Ui, a: f64, b: f64, lo: f64, hi: f64, v: f64, log: bool) {
    let (rect, _) = ui.allocate_exact_size(
        egui::vec2(ui.available_width().min(220.0), 6.0),
        egui::Sense::hover(),
    );
    let map = |x: f64| {
        let f = if log {
            (x.ln() - a.ln()) / (b.ln() - a.ln())
        } else {
            (x - a) / (b - a)
        };
        rect.left() + rect.width() * f.clamp(0.0, 1.0) as f32
    };
    let p = ui.painter();
    p.rect_filled(rect, 2.0, Color32::from_gray(50));
    let q = egui::Rect::from_x_y_ranges(map(lo)..=map(hi), rect.y_range());
    p.rect_filled(q, 2.0, Color32::from_rgb(60, 120, 80));
    let x = map(v);
    p.line_segment(
        [
            egui::pos2(x, rect.top() - 2.0),
            egui::pos2(x, rect.bottom() + 2.0),
        ],
        egui::Stroke::new(2.0, Color32::WHITE),
    );
}

/// Allocate a panel of `size`, draw `scene` in it with our pipelines, and label its corners.
fn panel(
    ui: &mut Ui,
    id: u64,
    scene: Scene,
    size: egui::Vec2,
    labels: [String; 4],
) -> egui::Response {
    let (rect, resp) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
    ui.painter().add(panel_shape(rect, id, Arc::new(scene)));
    let font = egui::FontId::monospace(10.0);
    let col = Color32::from_gray(190);
    let p = ui.painter();
    p.text(
        rect.left_bottom() + egui::vec2(3.0, -3.0),
        egui::Align2::LEFT_BOTTOM,
        &labels[0],
        font.clone(),
        col,
    );
    p.text(
        rect.right_bottom() + egui::vec2(-3.0, -3.0),
        egui::Align2::RIGHT_BOTTOM,
        &labels[1],
        font.clone(),
        col,
    );
    p.text(
        rect.left_top() + egui::vec2(3.0, 3.0),
        egui::Align2::LEFT_TOP,
        &labels[2],
        font.clone(),
        col,
    );
    p.text(
        rect.right_top() + egui::vec2(-3.0, 3.0),
        egui::Align2::RIGHT_TOP,
        &labels[3],
        font,
        col,
    );
    resp
}

fn panel_size(ui: &Ui, reserve_y: f32) -> egui::Vec2 {
    let a = ui.available_size();
    egui::vec2(a.x.max(50.0), (a.y - reserve_y).max(50.0))
}

fn animation_view(app: &mut HipsoApp, ui: &mut Ui) {
    ui.label(RichText::new("cart-pendulum (animation)").strong());
    ui.horizontal_wrapped(|ui| {
        if ui
            .button(if app.animation.playing {
                "pause"
            } else {
                "play"
            })
            .clicked()
        {
            app.animation.playing = !app.animation.playing;
        }
        if ui.button("restart").clicked() {
            app.animation.time = 0.0;
        }
        let end = app
            .animation
            .trajectory
            .as_ref()
            .and_then(|t| t.t.last().copied())
            .unwrap_or(20.0);
        ui.add(
            egui::Slider::new(&mut app.animation.time, 0.0..=end)
                .text("t [s]")
                .fixed_decimals(2),
        );
        ui.add(egui::Slider::new(&mut app.animation.speed, 0.1..=4.0).text("speed"));
        let mut again = ui
            .add(
                egui::Slider::new(&mut app.animation.initial_angle_deg, -15.0..=15.0)
                    .text("φ0 [°]"),
            )
            .changed();
        again |= ui
            .checkbox(&mut app.animation.nonlinear, "nonlinear")
            .changed();
        ui.checkbox(&mut app.animation.ghosts, "ghosts");
        if again {
            app.request_animation();
        }
    });
    let size = panel_size(ui, 4.0);
    let (scene, r) = animation_scene(app, size.y / size.x);
    let status = if r.diverged {
        "DIVERGED".to_string()
    } else {
        String::new()
    };
    panel(
        ui,
        PANEL_ANIMATION,
        scene,
        size,
        [
            format!("t = {:.2} s  x = {:+.3} m", r.time, r.x),
            format!("P_L = {:+.3e} Pa (scale ±{:.2e})", r.pl, r.pmax),
            format!("φ = {:+.4} rad", r.phi),
            status,
        ],
    );
}

fn swarm_view(app: &mut HipsoApp, ui: &mut Ui) {
    ui.label(RichText::new("swarm over the cost surface (robust-mode PSO)").strong());
    let n = app.swarm.history.len();
    let dims = app.bounds.len();
    ui.horizontal_wrapped(|ui| {
        if ui
            .button(if app.swarm.playing { "pause" } else { "run" })
            .clicked()
        {
            app.swarm.playing = !app.swarm.playing;
        }
        if ui.button("< step back").clicked() {
            app.step_swarm(-1);
        }
        if ui.button("step >").clicked() {
            app.step_swarm(1);
        }
        let mut it = app.swarm.iteration;
        if n > 0
            && ui
                .add(egui::Slider::new(&mut it, 0..=n - 1).text("iteration"))
                .changed()
        {
            app.swarm.iteration = it;
            app.request_heatmap();
        }
        let mut axes = app.swarm.axes;
        for (label, axis) in [("x", &mut axes.0), ("y", &mut axes.1)] {
            egui::ComboBox::new(label, "axis")
                .selected_text(format!("{label}: ε{}", *axis + 1))
                .show_ui(ui, |ui| {
                    for k in 0..dims {
                        ui.selectable_value(axis, k, format!("ε{}", k + 1));
                    }
                });
        }
        if ui
            .checkbox(&mut app.swarm.show_map, "certified map")
            .changed()
        {
            app.swarm.map_key = None;
            app.request_stability_map();
        }
        if axes != app.swarm.axes && axes.0 != axes.1 {
            app.swarm.axes = axes;
            app.request_heatmap();
        }
    });
    let size = panel_size(ui, 4.0);
    match swarm_scene(app) {
        Some(scene) => {
            let (ax, ay) = app.swarm.axes;
            let b = |i: usize| app.bounds.get(i).copied().unwrap_or([0.0, 0.0]);
            let best = app
                .swarm
                .history
                .get(app.swarm.iteration)
                .map_or(f64::NAN, |r| r.global_best_cost);
            panel(
                ui,
                PANEL_SWARM,
                scene,
                size,
                [
                    format!("ε{} ∈ [{:.2e}, {:.2e}]", ax + 1, b(ax)[0], b(ax)[1]),
                    format!(
                        "it {}/{}  best {:.5e}",
                        app.swarm.iteration,
                        n.saturating_sub(1),
                        best
                    ),
                    format!("ε{} ∈ [{:.2e}, {:.2e}]", ay + 1, b(ay)[0], b(ay)[1]),
                    "hatch: unstable at q; tint: certified map".to_string(),
                ],
            );
        }
        None => {
            ui.label("waiting for the design…");
        }
    }
}

fn robustness_view(app: &mut HipsoApp, ui: &mut Ui) {
    ui.label(RichText::new("robustness (Monte Carlo about the sliders' q)").strong());
    let names: Vec<String> = app
        .problem
        .plant
        .signals()
        .iter()
        .map(|s| s.name.to_string())
        .collect();
    ui.horizontal_wrapped(|ui| {
        egui::ComboBox::new("signal", "signal")
            .selected_text(names.get(app.robustness.signal).map_or("?", String::as_str))
            .show_ui(ui, |ui| {
                for (i, n) in names.iter().enumerate() {
                    ui.selectable_value(&mut app.robustness.signal, i, n.as_str());
                }
            });
        ui.add(
            egui::Slider::new(&mut app.robustness.pole_zoom, 0.5..=20000.0)
                .logarithmic(true)
                .text("pole zoom"),
        );
    });
    let avail = ui.available_size();
    let table_h = 70.0;
    let w = avail.x.max(100.0);
    let h = (avail.y - table_h).max(60.0);
    ui.horizontal(|ui| {
        let size = egui::vec2(w * 0.6 - 4.0, h);
        match traces_scene(app) {
            Some((scene, yr, name)) => {
                panel(
                    ui,
                    PANEL_TRACES,
                    scene,
                    size,
                    [
                        "0 s".into(),
                        name.clone(),
                        format!("{:.3e}", yr[1]),
                        format!("min {:.3e}", yr[0]),
                    ],
                );
            }
            None => {
                ui.allocate_ui(size, |ui| ui.label("computing draws…"));
            }
        }
        let size = egui::vec2(w * 0.4 - 4.0, h);
        match poles_scene(app, size.y / size.x) {
            Some(scene) => {
                let worst = app
                    .robustness
                    .snapshot
                    .as_ref()
                    .map_or(f64::NAN, |s| s.max_real_part);
                let z = app.robustness.pole_zoom;
                panel(
                    ui,
                    PANEL_POLES,
                    scene,
                    size,
                    [
                        format!("Re −{z:.3}"),
                        format!("worst Re {worst:+.4}"),
                        "s-plane".into(),
                        String::new(),
                    ],
                );
            }
            None => {
                ui.allocate_ui(size, |ui| ui.label("…"));
            }
        }
    });
    if let Some(s) = &app.robustness.snapshot {
        let a = &s.report.average;
        egui::Grid::new("metrics").striped(true).show(ui, |ui| {
            for h in [
                "draws",
                "unstable",
                "steady-state err",
                "time to peak",
                "settling",
                "rise (10-90%)",
                "ISE",
            ] {
                ui.label(RichText::new(h).strong());
            }
            ui.end_row();
            ui.label(format!("{}", s.report.runs.len()));
            ui.label(format!("{}", s.report.unstable_runs));
            ui.label(format!(
                "{:.2e} {}",
                a.steady_state_error,
                app.problem.output_unit()
            ));
            ui.label(format!("{:.4} s", a.time_to_peak));
            ui.label(format!("{:.3} s", a.settling_time));
            ui.label(format!("{:.4} s", a.rise_time));
            ui.label(format!("{:.4e}", a.ise));
            ui.end_row();
        });
    }
}

fn convergence_view(app: &mut HipsoApp, ui: &mut Ui) {
    ui.label(RichText::new("convergence").strong());
    let avail = ui.available_size();
    let h = (avail.y / 3.0 - 18.0).max(30.0);
    let size = egui::vec2(avail.x.max(50.0), h);
    ui.label("robust PSO: best (orange) and mean (blue) cost per iteration");
    if let Some((scene, yr, n)) = panels::history_scene(app) {
        panel(
            ui,
            PANEL_HISTORY,
            scene,
            size,
            [
                "0".into(),
                format!("iteration {n}"),
                format!("{:.4e}", yr[1]),
                format!("{:.4e}", yr[0]),
            ],
        );
    } else {
        ui.allocate_ui(size, |ui| ui.label("PSO running…"));
    }
    let Some(d) = app.paper.clone() else {
        ui.label("paper-mode design running…");
        return;
    };
    ui.label("paper mode: best cost of each grid case (Figs. 3, 6)");
    let (scene, yr) = panels::bars_scene(&d.case_best_costs, None);
    panel(
        ui,
        PANEL_CASES,
        scene,
        size,
        [
            "case 0".into(),
            format!("case {}", d.case_best_costs.len().saturating_sub(1)),
            format!("{:.4e}", yr[1]),
            format!("{:.4e}", yr[0]),
        ],
    );
    ui.label(
        "average over all cases of each case's best gains (Figs. 4, 7); the chosen one in orange",
    );
    let (scene, yr) = panels::bars_scene(&d.candidate_mean_costs, d.chosen_case);
    panel(
        ui,
        PANEL_AVERAGES,
        scene,
        size,
        [
            "case 0".into(),
            format!(
                "chosen: case {}",
                d.chosen_case.map_or("-".into(), |c| c.to_string())
            ),
            format!("{:.4e}", yr[1]),
            format!("{:.4e}", yr[0]),
        ],
    );
}

fn comparison_view(app: &mut HipsoApp, ui: &mut Ui) {
    app.request_comparison();
    ui.label(
        RichText::new("comparison: five controllers at the sliders' q (linear plant)").strong(),
    );
    ui.horizontal_wrapped(|ui| {
        ui.label("table at variation:");
        let variations = app.problem.config.compare.variations.clone();
        for v in variations {
            ui.selectable_value(&mut app.comparison.variation, v, format!("{v} %"));
        }
        let label = if app.comparison.table_running {
            "computing…".to_string()
        } else {
            format!(
                "compute table ({} draws)",
                app.problem.config.montecarlo.runs
            )
        };
        if ui
            .add_enabled(!app.comparison.table_running, egui::Button::new(label))
            .clicked()
        {
            app.request_comparison_table();
        }
    });
    let avail = ui.available_size();
    let size = egui::vec2(avail.x.max(100.0), (avail.y - 150.0).max(60.0));
    match panels::comparison_scene(app) {
        Some((scene, yr)) => {
            panel(
                ui,
                PANEL_COMPARE,
                scene,
                size,
                [
                    "0 s".into(),
                    "phi against y_r (orange)".into(),
                    format!("{:.3e}", yr[1]),
                    format!("min {:.3e}", yr[0]),
                ],
            );
        }
        None => {
            ui.allocate_ui(size, |ui| ui.label("designing the five controllers…"));
        }
    }
    ui.horizontal_wrapped(|ui| {
        for (k, c) in panels::COMPARE_COLORS.iter().enumerate() {
            let name = crate::core::analysis::compare::ControllerKind::ALL
                .get(k)
                .map_or("?", |c| c.id());
            let col = Color32::from_rgb(
                (c[0] * 255.0) as u8,
                (c[1] * 255.0) as u8,
                (c[2] * 255.0) as u8,
            );
            ui.label(RichText::new(format!("— {name}")).color(col));
        }
    });
    if let Some(t) = &app.comparison.table {
        ui.label(format!(
            "Tables 2–4 layout: {} % variation, {} draws",
            t.variation, t.runs
        ));
        egui::Grid::new("compare-table")
            .striped(true)
            .show(ui, |ui| {
                for h in [
                    "controller",
                    "SS error",
                    "time to peak",
                    "settling",
                    "rise",
                    "unstable",
                    "mean ISE",
                ] {
                    ui.label(RichText::new(h).strong());
                }
                ui.end_row();
                for r in &t.rows {
                    ui.label(r.controller.id());
                    let a = &r.average;
                    ui.label(format!("{:.2e}", a.steady_state_error));
                    ui.label(format!("{:.4}", a.time_to_peak));
                    ui.label(format!("{:.3}", a.settling_time));
                    ui.label(format!("{:.4}", a.rise_time));
                    ui.label(if r.robust() {
                        "0".to_string()
                    } else {
                        format!("not robust ({} of {})", r.unstable_runs, r.runs)
                    });
                    ui.label(format!("{:.4e}", a.ise));
                    ui.end_row();
                }
            });
    }
}
