//! Scenes for the wgpu panels, built from the app's state: mapping data to drawing coordinates
//! and colours, nothing more. (The numbers themselves come from the core, on the worker.)

use super::HipsoApp;
use crate::core::analysis::explore::Plane;
use crate::render::scene::Rgba;
use crate::render::{Heatmap, Prim, Scene};
use glam::Vec2;

pub const BG: Rgba = [0.10, 0.10, 0.12, 1.0];
pub const GRID: Rgba = [0.25, 0.25, 0.28, 1.0];
pub const FG: Rgba = [0.85, 0.85, 0.88, 1.0];
pub const ACCENT: Rgba = [1.0, 0.55, 0.1, 1.0];
pub const TRACE: Rgba = [0.35, 0.65, 1.0, 0.25];
pub const BAD: Rgba = [0.95, 0.25, 0.25, 0.9];

/// The cost surface as texture values: log10 of the ISE mapped to [0, 1]; −1 where unstable.
pub fn heatmap_from_costs(plane: &Plane, costs: &[f64], version: u64) -> Heatmap {
    let logs: Vec<f64> = costs
        .iter()
        .map(|c| {
            if c.is_finite() && *c > 0.0 {
                c.log10()
            } else {
                f64::NAN
            }
        })
        .collect();
    // Scale from the minimum to the 90th percentile: costs blow up near the stability
    // boundary, and a full-range scale would flatten the interesting basin.
    let mut finite: Vec<f64> = logs.iter().copied().filter(|v| v.is_finite()).collect();
    finite.sort_by(f64::total_cmp);
    let lo = finite.first().copied().unwrap_or(0.0);
    let hi = finite.get(finite.len() * 9 / 10).copied().unwrap_or(lo);
    let span = if hi > lo { hi - lo } else { 1.0 };
    let values = logs
        .iter()
        .map(|&v| {
            if v.is_finite() {
                ((v - lo) / span).min(1.0) as f32
            } else {
                -1.0
            }
        })
        .collect();
    Heatmap {
        width: plane.resolution.0 as u32,
        height: plane.resolution.1 as u32,
        values,
        extent: [
            plane.ranges[0][0] as f32,
            plane.ranges[0][1] as f32,
            plane.ranges[1][0] as f32,
            plane.ranges[1][1] as f32,
        ],
        version,
    }
}

fn sample(t: &[f64], v: &[f64], time: f64) -> f64 {
    if t.is_empty() || v.is_empty() {
        return 0.0;
    }
    let i = t
        .partition_point(|&x| x <= time)
        .saturating_sub(1)
        .min(v.len() - 1);
    v[i]
}

fn pressure_color(p: f64, scale: f64) -> Rgba {
    let x = (p / scale).clamp(-1.0, 1.0) as f32;
    if x >= 0.0 {
        [0.35 + 0.6 * x, 0.3 - 0.15 * x, 0.3 - 0.2 * x, 1.0]
    } else {
        [0.3 + 0.1 * x, 0.3 - 0.05 * x, 0.35 - 0.6 * x, 1.0]
    }
}

/// The cart, pendulum and cylinder at the current animation time. `aspect` = height/width.
pub fn animation_scene(app: &HipsoApp, aspect: f32) -> (Scene, AnimationReadout) {
    let a = &app.animation;
    let mut readout = AnimationReadout::default();
    let (xc, phi, pl, pscale) = match &a.trajectory {
        Some(t) => {
            let time = a.time;
            let x = t
                .signal("cart_position")
                .map_or(0.0, |v| sample(&t.t, v, time));
            let phi = t.signal("phi").map_or(0.0, |v| sample(&t.t, v, time));
            let pl = t.signal("P_L").map_or(0.0, |v| sample(&t.t, v, time));
            let pmax = t
                .signal("P_L")
                .map_or(1.0, |v| v.iter().fold(0.0f64, |m, x| m.max(x.abs())));
            readout = AnimationReadout {
                time,
                phi,
                pl,
                x,
                pmax,
                diverged: t.diverged,
            };
            (x, phi, pl, pmax.max(1.0))
        }
        None => (0.0, 0.0, 0.0, 1.0),
    };
    let width = 2.6f32;
    let height = width * aspect.max(0.1);
    let cx = xc as f32;
    let view = [
        cx - 0.5 * width,
        cx + 0.5 * width,
        -0.25 * height,
        0.75 * height,
    ];
    let mut s = Scene::new(view);
    s.push(Prim::rect([view[0], view[2]], [view[1], view[3]], BG));
    // Ground and rail ticks every 0.25 m, so the motion reads against them.
    s.push(Prim::rect(
        [view[0], view[2]],
        [view[1], -0.02],
        [0.16, 0.16, 0.18, 1.0],
    ));
    s.push(Prim::segment([view[0], -0.02], [view[1], -0.02], 2.0, GRID));
    let first = (view[0] / 0.25).floor() as i64;
    for k in first..first + 14 {
        let x = k as f32 * 0.25;
        s.push(Prim::segment([x, -0.02], [x, -0.06], 1.0, GRID));
    }
    // Ghosts: the Monte Carlo draws' pendulums at the same time, on our cart.
    let pivot = Vec2::new(cx, 0.12);
    let rod = 0.6f32;
    // The rod's direction at angle φ from upright: φ > 0 leans to −x (the cart accelerating
    // right tips it back).
    let rod_tip = |phi: f32| pivot + rod * Vec2::new(-phi.sin(), phi.cos());
    if a.ghosts
        && let Some(snap) = &app.robustness.snapshot
    {
        for run in &snap.report.runs {
            if let Some(t) = &run.trajectory
                && let Some(v) = t.signal("phi")
            {
                let tip = rod_tip(sample(&t.t, v, a.time) as f32);
                s.push(Prim::segment(
                    pivot.to_array(),
                    tip.to_array(),
                    2.0,
                    [0.6, 0.7, 0.9, 0.10],
                ));
            }
        }
    }
    // Cylinder on the cart's left: two chambers coloured by pressure, with a level bar each.
    let (c0, c1, y0, y1) = (cx - 0.75, cx - 0.2, 0.03, 0.11);
    let piston = 0.5 * (c0 + c1);
    let pa = 0.5 * pl;
    let pb = -0.5 * pl;
    s.push(Prim::rect(
        [c0, y0],
        [piston - 0.01, y1],
        pressure_color(pa, 0.5 * pscale),
    ));
    s.push(Prim::rect(
        [piston + 0.01, y0],
        [c1, y1],
        pressure_color(pb, 0.5 * pscale),
    ));
    for (lo, hi, p) in [(c0, piston - 0.01, pa), (piston + 0.01, c1, pb)] {
        let level = (p.abs() / (0.5 * pscale)).clamp(0.0, 1.0) as f32;
        s.push(Prim::rect(
            [lo + 0.01, y0],
            [lo + 0.025, y0 + level * (y1 - y0)],
            FG,
        ));
        let _ = hi;
    }
    s.outline([c0, y0], [c1, y1], 2.0, FG);
    s.push(Prim::rect(
        [piston - 0.01, y0 - 0.005],
        [piston + 0.01, y1 + 0.005],
        [0.7, 0.7, 0.72, 1.0],
    ));
    s.push(Prim::segment(
        [piston, 0.07],
        [cx - 0.15, 0.07],
        4.0,
        [0.7, 0.7, 0.72, 1.0],
    ));
    // Cart with wheels.
    s.push(Prim::rect(
        [cx - 0.15, 0.02],
        [cx + 0.15, 0.12],
        [0.3, 0.45, 0.6, 1.0],
    ));
    s.push(Prim::disc([cx - 0.09, 0.015], 5.0, FG));
    s.push(Prim::disc([cx + 0.09, 0.015], 5.0, FG));
    // Pendulum.
    let tip = rod_tip(phi as f32).to_array();
    s.push(Prim::segment(pivot.to_array(), tip, 5.0, ACCENT));
    s.push(Prim::disc(tip, 9.0, ACCENT));
    s.push(Prim::disc(pivot.to_array(), 4.0, FG));
    // Pressure gauge at the right edge: −P..+P with the current level.
    let gx = view[1] - 0.08;
    let (g0, g1) = (0.05f32, 0.45f32);
    for k in 0..20 {
        let f0 = k as f32 / 20.0;
        let f1 = (k + 1) as f32 / 20.0;
        let pv = (2.0 * (f0 as f64 + 0.025) - 1.0) * pscale;
        s.push(Prim::rect(
            [gx - 0.02, g0 + f0 * (g1 - g0)],
            [gx + 0.02, g0 + f1 * (g1 - g0)],
            pressure_color(pv, pscale),
        ));
    }
    let level = g0 + (0.5 + 0.5 * (pl / pscale).clamp(-1.0, 1.0) as f32) * (g1 - g0);
    s.push(Prim::segment(
        [gx - 0.035, level],
        [gx + 0.035, level],
        3.0,
        FG,
    ));
    (s, readout)
}

#[derive(Debug, Clone, Copy, Default)]
pub struct AnimationReadout {
    pub time: f64,
    pub phi: f64,
    pub pl: f64,
    pub x: f64,
    pub pmax: f64,
    pub diverged: bool,
}

/// Particles over the cost surface in the plane of two ε axes.
pub fn swarm_scene(app: &HipsoApp) -> Option<Scene> {
    let (ax, ay) = app.swarm.axes;
    let bx = *app.bounds.get(ax)?;
    let by = *app.bounds.get(ay)?;
    let mx = 0.05 * (bx[1] - bx[0]).max(1e-30);
    let my = 0.05 * (by[1] - by[0]).max(1e-30);
    let view = [
        (bx[0] - mx) as f32,
        (bx[1] + mx) as f32,
        (by[0] - my) as f32,
        (by[1] + my) as f32,
    ];
    // No background rectangle here: primitives draw over the heat map.
    let mut s = Scene::new(view);
    s.heatmap = app.swarm.heatmap.clone();
    s.outline(
        [bx[0] as f32, by[0] as f32],
        [bx[1] as f32, by[1] as f32],
        2.0,
        FG,
    );
    if let Some(rec) = app.swarm.history.get(app.swarm.iteration) {
        for (x, v) in rec.positions.iter().zip(&rec.velocities) {
            let p = [x[ax] as f32, x[ay] as f32];
            let q = [(x[ax] + v[ax]) as f32, (x[ay] + v[ay]) as f32];
            s.push(Prim::segment(p, q, 1.5, [1.0, 0.9, 0.3, 0.9]));
        }
        for b in &rec.best_positions {
            s.push(Prim::ring(
                [b[ax] as f32, b[ay] as f32],
                4.0,
                [0.8, 0.8, 0.8, 0.9],
            ));
        }
        for (x, c) in rec.positions.iter().zip(&rec.costs) {
            let color = if c.is_finite() {
                [1.0, 1.0, 1.0, 1.0]
            } else {
                BAD
            };
            s.push(Prim::disc([x[ax] as f32, x[ay] as f32], 4.0, color));
        }
        // The certified map over Q, as tints: green certified stable, red proven unstable
        // somewhere in Q, grey undecided.
        if app.swarm.show_map
            && let Some(m) = &app.swarm.map
        {
            use crate::core::analysis::stability_map::CellClass;
            let (wx, wy) = ((bx[1] - bx[0]) / m.nx as f64, (by[1] - by[0]) / m.ny as f64);
            for j in 0..m.ny {
                for i in 0..m.nx {
                    let color = match m.cell(i, j).class {
                        CellClass::Stable => [0.2, 0.9, 0.3, 0.10],
                        CellClass::Unstable => [1.0, 0.15, 0.15, 0.30],
                        CellClass::Undecided => [0.7, 0.7, 0.7, 0.35],
                        CellClass::Invalid => continue,
                    };
                    let a = [
                        (bx[0] + i as f64 * wx) as f32,
                        (by[0] + j as f64 * wy) as f32,
                    ];
                    let b = [
                        (bx[0] + (i + 1) as f64 * wx) as f32,
                        (by[0] + (j + 1) as f64 * wy) as f32,
                    ];
                    s.push(Prim::rect(a, b, color));
                }
            }
        }
        let g = [rec.global_best[ax] as f32, rec.global_best[ay] as f32];
        s.push(Prim::ring(g, 9.0, [1.0, 0.2, 0.2, 1.0]));
        s.push(Prim::disc(g, 3.0, [1.0, 0.2, 0.2, 1.0]));
    }
    Some(s)
}

/// Monte Carlo traces of one signal against the reference. Returns the scene and its y range.
pub fn traces_scene(app: &HipsoApp) -> Option<(Scene, [f64; 2], String)> {
    let snap = app.robustness.snapshot.as_ref()?;
    let sig = app.robustness.signal;
    let name = app
        .problem
        .plant
        .signals()
        .get(sig)
        .map_or("?", |s| s.name.as_ref())
        .to_string();
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    let mut tmax: f64 = 1.0;
    for run in &snap.report.runs {
        if let Some(t) = &run.trajectory
            && let Some(v) = t.signals.get(sig)
        {
            for &x in v.iter().filter(|x| x.is_finite()) {
                lo = lo.min(x);
                hi = hi.max(x);
            }
            tmax = tmax.max(t.t.last().copied().unwrap_or(1.0));
            if sig == 0 {
                for &x in &t.y_ref {
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
            }
        }
    }
    if !lo.is_finite() || !hi.is_finite() {
        return None;
    }
    let pad = 0.05 * (hi - lo).max(1e-12);
    let (lo, hi) = (lo - pad, hi + pad);
    let view = [0.0, tmax as f32, lo as f32, hi as f32];
    let mut s = Scene::new(view);
    s.push(Prim::rect([view[0], view[2]], [view[1], view[3]], BG));
    s.push(Prim::segment([0.0, 0.0], [tmax as f32, 0.0], 1.0, GRID));
    let mut reference = None;
    for run in &snap.report.runs {
        let Some(t) = &run.trajectory else { continue };
        let Some(v) = t.signals.get(sig) else {
            continue;
        };
        // At most ~500 vertices per trace: more than a panel has pixels across.
        let step = (t.t.len() / 500).max(1);
        let pts: Vec<[f32; 2]> =
            t.t.iter()
                .zip(v)
                .step_by(step)
                .map(|(a, b)| [*a as f32, *b as f32])
                .collect();
        s.polyline(&pts, 1.0, if run.stable { TRACE } else { BAD });
        if reference.is_none() && sig == 0 {
            reference = Some(
                t.t.iter()
                    .zip(&t.y_ref)
                    .map(|(a, b)| [*a as f32, *b as f32])
                    .collect::<Vec<_>>(),
            );
        }
    }
    if let Some(r) = reference {
        s.polyline(&r, 2.5, ACCENT);
    }
    Some((s, [lo, hi], name))
}

/// Closed-loop poles of every draw on the s-plane, zoomed on [−zoom, zoom/5] × ±zoom·aspect.
pub fn poles_scene(app: &HipsoApp, aspect: f32) -> Option<Scene> {
    let snap = app.robustness.snapshot.as_ref()?;
    let z = app.robustness.pole_zoom.max(1e-3) as f32;
    let h = z * 1.2 * aspect.max(0.1) * 0.5;
    let view = [-z, 0.2 * z, -h, h];
    let mut s = Scene::new(view);
    s.push(Prim::rect([view[0], view[2]], [view[1], view[3]], BG));
    s.push(Prim::segment([view[0], 0.0], [view[1], 0.0], 1.0, GRID));
    s.push(Prim::segment([0.0, view[2]], [0.0, view[3]], 1.5, FG));
    let worst = snap.max_real_part as f32;
    if worst.is_finite() && worst > view[0] {
        s.push(Prim::segment(
            [worst, view[2]],
            [worst, view[3]],
            1.0,
            ACCENT,
        ));
    }
    for (poles, run) in snap.poles.iter().zip(&snap.report.runs) {
        for &(re, im) in poles {
            let color = if run.stable {
                [0.5, 0.8, 1.0, 0.6]
            } else {
                BAD
            };
            s.push(Prim::disc([re as f32, im as f32], 2.5, color));
        }
    }
    Some(s)
}

/// One colour per controller of the comparison, in `ControllerKind::ALL` order.
pub const COMPARE_COLORS: [Rgba; 5] = [
    [1.0, 1.0, 1.0, 1.0],
    [0.4, 0.8, 0.4, 1.0],
    [0.9, 0.4, 0.9, 1.0],
    [0.3, 0.7, 1.0, 1.0],
    [1.0, 0.85, 0.3, 1.0],
];

/// The five controllers' φ responses at the sliders' q, with the reference.
pub fn comparison_scene(app: &HipsoApp) -> Option<(Scene, [f64; 2])> {
    let runs = app.comparison.runs.as_ref()?;
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    let mut tmax: f64 = 1.0;
    for (_, r) in runs.iter() {
        let t = &r.trajectory;
        if let Some(v) = t.signals.first() {
            for &x in v.iter().chain(t.y_ref.iter()).filter(|x| x.is_finite()) {
                lo = lo.min(x);
                hi = hi.max(x);
            }
        }
        tmax = tmax.max(t.t.last().copied().unwrap_or(1.0));
    }
    if !lo.is_finite() {
        return None;
    }
    let pad = 0.05 * (hi - lo).max(1e-12);
    let (lo, hi) = (lo - pad, hi + pad);
    let view = [0.0, tmax as f32, lo as f32, hi as f32];
    let mut s = Scene::new(view);
    s.push(Prim::rect([view[0], view[2]], [view[1], view[3]], BG));
    s.push(Prim::segment([0.0, 0.0], [tmax as f32, 0.0], 1.0, GRID));
    if let Some((_, r)) = runs.first() {
        let t = &r.trajectory;
        let pts: Vec<[f32; 2]> =
            t.t.iter()
                .zip(&t.y_ref)
                .map(|(a, b)| [*a as f32, *b as f32])
                .collect();
        s.polyline(&pts, 2.5, ACCENT);
    }
    for (kind, r) in runs.iter() {
        let k = crate::core::analysis::compare::ControllerKind::ALL
            .iter()
            .position(|c| c == kind)
            .unwrap_or(0);
        let t = &r.trajectory;
        if let Some(v) = t.signals.first() {
            let pts: Vec<[f32; 2]> =
                t.t.iter()
                    .zip(v)
                    .map(|(a, b)| [*a as f32, *b as f32])
                    .collect();
            s.polyline(&pts, 1.5, COMPARE_COLORS[k % COMPARE_COLORS.len()]);
        }
    }
    Some((s, [lo, hi]))
}

/// Best and mean cost per PSO iteration. Returns the scene, its y range and the last iteration.
pub fn history_scene(app: &HipsoApp) -> Option<(Scene, [f64; 2], usize)> {
    let h = &app.swarm.history;
    if h.is_empty() {
        return None;
    }
    let best: Vec<[f64; 2]> = h
        .iter()
        .map(|r| [r.iteration as f64, r.global_best_cost])
        .filter(|p| p[1].is_finite())
        .collect();
    let mean: Vec<[f64; 2]> = h
        .iter()
        .map(|r| [r.iteration as f64, r.mean_cost()])
        .filter(|p| p[1].is_finite())
        .collect();
    let ys = best.iter().chain(&mean).map(|p| p[1]);
    let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
        (a.min(y), b.max(y))
    });
    if !lo.is_finite() {
        return None;
    }
    let pad = 0.05 * (hi - lo).max(1e-12);
    let n = h.len() - 1;
    let view = [
        -0.5,
        n.max(1) as f32 + 0.5,
        (lo - pad) as f32,
        (hi + pad) as f32,
    ];
    let mut s = Scene::new(view);
    s.push(Prim::rect([view[0], view[2]], [view[1], view[3]], BG));
    let to32 = |v: &[[f64; 2]]| {
        v.iter()
            .map(|p| [p[0] as f32, p[1] as f32])
            .collect::<Vec<_>>()
    };
    s.polyline(&to32(&mean), 1.5, [0.35, 0.65, 1.0, 1.0]);
    s.polyline(&to32(&best), 2.0, ACCENT);
    let it = app.swarm.iteration as f32;
    s.push(Prim::segment([it, view[2]], [it, view[3]], 1.0, GRID));
    Some((s, [lo - pad, hi + pad], n))
}

/// One bar per value (non-finite values drawn as short red stubs), `highlight` in orange.
pub fn bars_scene(values: &[f64], highlight: Option<usize>) -> (Scene, [f64; 2]) {
    let finite = values.iter().copied().filter(|v| v.is_finite());
    let hi = finite.fold(0.0f64, f64::max).max(1e-300) * 1.05;
    let view = [-0.5, values.len().max(1) as f32 - 0.5, 0.0, hi as f32];
    let mut s = Scene::new(view);
    s.push(Prim::rect([view[0], view[2]], [view[1], view[3]], BG));
    for (i, v) in values.iter().enumerate() {
        let x = i as f32;
        if v.is_finite() {
            let color = if Some(i) == highlight {
                ACCENT
            } else {
                [0.3, 0.5, 0.8, 1.0]
            };
            s.push(Prim::rect([x - 0.35, 0.0], [x + 0.35, *v as f32], color));
        } else {
            s.push(Prim::rect(
                [x - 0.35, 0.0],
                [x + 0.35, 0.05 * hi as f32],
                BAD,
            ));
        }
    }
    (s, [0.0, hi])
}
