//! Plants written in the configuration: the typed hydraulic pendulum against the built-in one,
//! the parser's errors, enclosures of the expressions at random points, and a counterexample
//! when a typed plant's box is widened past its stable range.

use hipso::core::analysis::metrics::StepMetrics;
use hipso::core::config::Config;
use hipso::core::error::HipsoError;
use hipso::core::model::coords::Params;
use hipso::core::model::problem::{Problem, rng};
use hipso::core::model::tracking::PAPER_GAINS;
use hipso::core::numerics::expr::Expr;
use hipso::core::numerics::interval::{Affine, Interval};
use hipso::core::sim::{SimSettings, simulate};
use hipso::core::verify::certify::{CertifySettings, Verdict, certify};
use rand::RngExt;

fn typed_hydraulic() -> Problem {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/plants/hydraulic-pendulum.toml"
    );
    Problem::new(Config::from_file(path).expect("typed hydraulic pendulum")).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

#[test]
fn typed_hydraulic_pendulum_agrees_with_the_built_in_one() {
    let built = Problem::new(Config::paper()).unwrap();
    let typed = typed_hydraulic();
    assert_eq!(built.qbox.dim(), typed.qbox.dim());
    assert_eq!(built.gains_dim(), typed.gains_dim());
    let f = PAPER_GAINS;
    // The linear models at every grid point and some random points of Q, bit for bit: the
    // file writes each entry in the built-in plant's order of operations.
    let mut qs = built.grid();
    qs.extend(built.random_points(20, 5, 99));
    for q in &qs {
        let (a, b) = (
            built.plant.linearize(&built.qbox.point(q)),
            typed.plant.linearize(&typed.qbox.point(q)),
        );
        for (x, y) in
            a.a.iter()
                .chain(&a.b)
                .chain(&a.c)
                .zip(b.a.iter().chain(&b.b).chain(&b.c))
        {
            assert_eq!(x.to_bits(), y.to_bits(), "{x} vs {y} at {q:?}");
        }
    }
    // Nominal poles, the exact ISE and the step metrics.
    let qn = built.qbox.nominal_q();
    let (pb, pt) = (built.qbox.point(&qn), typed.qbox.point(&qn));
    let poles = |p: &Problem, x: &Params| {
        let mut v = p.closed_loop(x, &f).unwrap().poles();
        v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        v
    };
    for (x, y) in poles(&built, &pb).iter().zip(poles(&typed, &pt)) {
        assert!(rel(x.0, y.0) <= 1e-9 && (x.1 - y.1).abs() <= 1e-9 * x.0.hypot(x.1));
    }
    let (ib, it) = (built.cost_at(&qn).ise(&f), typed.cost_at(&qn).ise(&f));
    assert!(rel(ib, it) <= 1e-9, "ISE {ib} vs {it}");
    let mc = &built.config.montecarlo;
    let sim = SimSettings {
        horizon: mc.horizon,
        dt: mc.dt,
        initial_angle_rad: 0.0,
        nonlinear: false,
        plant_limits: true,
    };
    let metrics = |p: &Problem, x: &Params, s: &SimSettings| {
        let t = simulate(p, x, &p.tracking_controller(&f).unwrap(), s).unwrap();
        assert!(!t.diverged);
        StepMetrics::from_trajectory(&t, mc.settling_band).unwrap()
    };
    let (mb, mt) = (metrics(&built, &pb, &sim), metrics(&typed, &pt, &sim));
    for (x, y) in [
        (mb.time_to_peak, mt.time_to_peak),
        (mb.rise_time, mt.rise_time),
        (mb.settling_time, mt.settling_time),
        (mb.steady_state_error, mt.steady_state_error),
        (mb.ise, mt.ise),
    ] {
        assert!(rel(x, y) <= 1e-9, "{x} vs {y}");
    }
    // The nonlinear models: the same right-hand side, and the same step metrics to the
    // accuracy of RK4 on two roundings of one formula.
    let (nb, nt) = (
        built.plant.nonlinear().unwrap(),
        typed.plant.nonlinear().unwrap(),
    );
    assert_eq!(nb.dim(), nt.dim());
    let mut r = rng(3, 7, 0);
    for _ in 0..200 {
        let s: Vec<f64> = (0..5)
            .map(|k| (2.0 * r.random::<f64>() - 1.0) * [1.0, 2.0, 4.0, 5.0, 1e6][k])
            .collect();
        let u = (2.0 * r.random::<f64>() - 1.0) * 1e-3;
        let (mut db, mut dt) = ([0.0; 5], [0.0; 5]);
        nb.rhs(pb.as_slice(), &s, u, &mut db);
        nt.rhs(pt.as_slice(), &s, u, &mut dt);
        for k in 0..5 {
            assert!(
                (db[k] - dt[k]).abs() <= 1e-12 * (1.0 + db[k].abs()),
                "ds{k}: {} vs {}",
                db[k],
                dt[k]
            );
        }
        let (mut vb, mut vt) = ([0.0; 5], [0.0; 5]);
        nb.signal_values(&s, &mut vb);
        nt.signal_values(&s, &mut vt);
        assert_eq!(vb, vt);
    }
    let nl = SimSettings {
        horizon: 10.0,
        nonlinear: true,
        ..sim
    };
    let (mb, mt) = (metrics(&built, &pb, &nl), metrics(&typed, &pt, &nl));
    assert!(rel(mb.time_to_peak, mt.time_to_peak) <= 1e-6);
    assert!(rel(mb.ise, mt.ise) <= 1e-6);
    // The certificate gives the same verdict.
    let s = CertifySettings::default();
    let (cb, ct) = (
        certify(&built, &f, &s, None).unwrap(),
        certify(&typed, &f, &s, None).unwrap(),
    );
    assert_eq!(cb.verdict, Verdict::Certified);
    assert_eq!(ct.verdict, cb.verdict);
}

#[test]
fn typed_hydraulic_pendulum_designs_like_the_built_in_one() {
    use hipso::core::design::modes::{Hooks, Mode, design};
    let built = Problem::new(Config::paper()).unwrap();
    let typed = typed_hydraulic();
    let db = design(&built, Mode::Robust, Hooks::default()).unwrap();
    let dt = design(&typed, Mode::Robust, Hooks::default()).unwrap();
    assert!(dt.seeded.is_none() && dt.regions.is_none());
    assert!(
        rel(db.mean_ise, dt.mean_ise) <= 1e-9,
        "{} vs {}",
        db.mean_ise,
        dt.mean_ise
    );
    for (x, y) in db.gains.iter().zip(&dt.gains) {
        assert!(rel(*x, *y) <= 1e-9, "{x} vs {y}");
    }
}

fn typed(text: &str) -> Result<Problem, HipsoError> {
    Problem::new(Config::from_toml_str(text, "test")?)
}

const SPRING: &str = r#"
[plant]
model = "state-space"
A = [[0, 1], ["-k/m", "-c/m"]]
B = [0, "1/m"]
C = [1, 0]
[plant.parameters]
k = 2.0
m = 1.0
c = 0.5
[uncertainty]
k = [1.0, 3.0]
[reference]
d = [0.0]
x0 = [1.0]
"#;

fn invalid(text: &str) -> (String, String) {
    match typed(text) {
        Err(HipsoError::Invalid { field, reason }) => (field, reason),
        Err(e) => panic!("expected an invalid value, got {e}"),
        Ok(_) => panic!("expected an error"),
    }
}

#[test]
fn a_typed_plant_reads_and_replaces_the_default_plant() {
    let p = typed(SPRING).unwrap();
    assert_eq!(p.plant.order(), 2);
    assert_eq!(p.qbox.names(), vec!["k"]);
    assert!(p.config.nominal.is_empty());
    let m = p.plant.linearize(&p.qbox.nominal);
    assert_eq!(m.a, vec![0.0, 1.0, -2.0, -0.5]);
    assert_eq!(m.b, vec![0.0, 1.0]);
    // [nominal] overrides [plant.parameters].
    let p = typed(&format!("{SPRING}\n[nominal]\nm = 2.0\n")).unwrap();
    assert_eq!(
        p.plant.linearize(&p.qbox.nominal).a,
        vec![0.0, 1.0, -1.0, -0.25]
    );
}

#[test]
fn parser_errors_name_the_key_and_the_column() {
    let (field, reason) = invalid(&SPRING.replace("\"-k/m\"", "\"-k/mm\""));
    assert_eq!(field, "plant.A[1][0]");
    assert!(
        reason.contains("column 4") && reason.contains("unknown symbol `mm`"),
        "{reason}"
    );
    assert!(reason.contains("k, m, c"), "{reason}");
    let (field, reason) = invalid(&SPRING.replace("\"-c/m\"", "\"-c/(m\""));
    assert_eq!(field, "plant.A[1][1]");
    assert!(
        reason.contains("column 6") && reason.contains("`)`"),
        "{reason}"
    );
    let (field, reason) = invalid(&SPRING.replace("\"1/m\"", "\"1/*m\""));
    assert_eq!(field, "plant.B[1]");
    assert!(reason.contains("column 3"), "{reason}");
    let (field, reason) = invalid(&SPRING.replace("[0, 1], ", "[0, 1, 2], "));
    assert_eq!(field, "plant.A[0]");
    assert!(
        reason.contains("3 entries") && reason.contains("2x2"),
        "{reason}"
    );
    let (field, reason) = invalid(&SPRING.replace("C = [1, 0]", "C = [1, 0, 0]"));
    assert_eq!(field, "plant.C");
    assert!(reason.contains("3 entries"), "{reason}");
    let (field, reason) = invalid(
        &SPRING
            .replace("c = 0.5", "c = 0.5\nz = 0.0")
            .replace("\"1/m\"", "\"1/z\""),
    );
    assert_eq!(field, "plant.B[1]");
    assert!(
        reason.contains("inf") && reason.contains("nominal"),
        "{reason}"
    );
    let (field, reason) = invalid(&SPRING.replace("\"-k/m\"", "\"k^x\""));
    assert_eq!(field, "plant.A[1][0]");
    assert!(
        reason.contains("column 3") && reason.contains("unknown symbol `x`"),
        "{reason}"
    );
    let (field, _) = invalid(&SPRING.replace("\"-k/m\"", "\"k^m\""));
    assert_eq!(field, "plant.A[1][0]");
    let (field, _) = invalid(&SPRING.replace("\"-k/m\"", "true"));
    assert_eq!(field, "plant.A[1][0]");
    let (field, _) = invalid(&SPRING.replace("k = [1.0, 3.0]", "kk = [1.0, 3.0]"));
    assert_eq!(field, "uncertainty.kk");
    let (field, _) =
        invalid(&SPRING.replace("model = \"state-space\"", "model = \"state-space\"\nAA = 1"));
    assert_eq!(field, "plant.AA");
    // Exit code 2 from the command line, with the field in the message.
    let dir = std::env::temp_dir().join(format!("hipso-typed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(&path, SPRING.replace("\"-k/m\"", "\"-k/mm\"")).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_hipso"))
        .args(["evaluate", "--gains", "-1,-2,-3", "--config"])
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("plant.A[1][0]") && err.contains("column 4"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A random expression over a, b, c of depth at most `depth`.
fn random_expr(r: &mut rand_chacha::ChaCha8Rng, depth: usize) -> String {
    let leaf = |r: &mut rand_chacha::ChaCha8Rng| match (r.random::<f64>() * 5.0) as usize {
        0 => "a".to_string(),
        1 => "b".to_string(),
        2 => "c".to_string(),
        3 => format!("{:.3}", 4.0 * r.random::<f64>() - 2.0),
        _ => format!("{:.2e}", 10f64.powf(6.0 * r.random::<f64>() - 3.0)),
    };
    if depth == 0 || r.random::<f64>() < 0.2 {
        return leaf(r);
    }
    let x = random_expr(r, depth - 1);
    match (r.random::<f64>() * 10.0) as usize {
        0 => format!("({x}) + ({})", random_expr(r, depth - 1)),
        1 => format!("({x}) - ({})", random_expr(r, depth - 1)),
        2 | 3 => format!("({x}) * ({})", random_expr(r, depth - 1)),
        4 => format!("({x}) / ({})", random_expr(r, depth - 1)),
        5 => format!("({x})^{}", (r.random::<f64>() * 7.0) as i32 - 2),
        6 => format!("sqrt({x})"),
        7 => format!("exp(({x})/4)"),
        8 => format!("sin({x})"),
        _ => format!("-cos({x})"),
    }
}

#[test]
fn interval_and_affine_evaluation_enclose_float_evaluation() {
    let names = ["a", "b", "c"];
    let mut r = rng(2025, 10, 0);
    let (mut checked, mut bounded) = (0, 0);
    for _ in 0..400 {
        let text = random_expr(&mut r, 4);
        let e = Expr::parse(&text, &|n| names.iter().position(|s| *s == n), &|| {
            names.iter().map(|s| s.to_string()).collect()
        })
        .unwrap_or_else(|err| panic!("{text}: {err}"));
        let mut lo = [0.0; 3];
        let mut hi = [0.0; 3];
        for k in 0..3 {
            let c = 4.0 * r.random::<f64>() - 2.0;
            let w = 10f64.powf(-4.0 * r.random::<f64>());
            lo[k] = c - w;
            hi[k] = c + w;
        }
        let iv: Vec<Interval> = (0..3).map(|k| Interval::new(lo[k], hi[k])).collect();
        let af: Vec<Affine> = (0..3)
            .map(|k| Affine::symbol(k, lo[k], hi[k]).unwrap())
            .collect();
        let ri = e.eval(&iv);
        let ra = e.eval(&af).range();
        if ri.is_bounded() {
            bounded += 1;
        }
        for _ in 0..20 {
            let p: Vec<f64> = (0..3)
                .map(|k| lo[k] + (hi[k] - lo[k]) * r.random::<f64>())
                .collect();
            let v = e.eval_f64(&p);
            if !v.is_finite() {
                continue;
            }
            checked += 1;
            assert!(ri.contains(v), "{text} at {p:?}: {v} not in {ri:?}");
            // The affine form encloses the exact value; the float one differs from it by
            // the rounding of the float evaluation.
            let slack = 1e-12 * v.abs().max(f64::MIN_POSITIVE);
            assert!(
                ra.lo() - slack <= v && v <= ra.hi() + slack,
                "{text} at {p:?}: {v} not in {ra:?}"
            );
        }
    }
    assert!(
        checked > 3000 && bounded > 200,
        "{checked} points, {bounded} bounded"
    );
}

#[test]
fn certify_finds_the_counterexample_past_a_typed_plants_stable_range() {
    // x' = a x + u, y = x, step reference; with augmented gains f = [−1, −2] the loop's
    // polynomial is s² + (2 − a) s + 1: Hurwitz exactly for a < 2.
    let text = |lo: f64, hi: f64| {
        format!(
            r#"
[plant]
model = "state-space"
A = [["a"]]
B = [1]
C = [1]
[plant.parameters]
a = 0.5
[uncertainty]
a = [{lo}, {hi}]
[reference]
d = [0.0]
x0 = [1.0]
[controller]
realization = "augmented"
"#
        )
    };
    let f = [-1.0, -2.0];
    let s = CertifySettings::default();
    let ok = typed(&text(-1.0, 1.5)).unwrap();
    assert_eq!(
        certify(&ok, &f, &s, None).unwrap().verdict,
        Verdict::Certified
    );
    let wide = typed(&text(-1.0, 3.0)).unwrap();
    let c = certify(&wide, &f, &s, None).unwrap();
    assert_eq!(c.verdict, Verdict::Unstable, "{c:?}");
    let cex = c.counterexample.unwrap();
    assert!(cex.q[0] >= 2.0, "{:?}", cex.q);
    assert!(cex.max_real_part >= 0.0);
    // Confirmed independently: the eigenvalues of the loop at q.
    let p = wide.qbox.point(&cex.q);
    let poles = wide.closed_loop(&p, &f).unwrap().poles();
    assert!(poles.iter().any(|z| z.0 >= 0.0), "{poles:?}");
}

#[test]
fn a_transfer_function_is_realised_in_either_canonical_form() {
    // G(s) = (b1 s + b0) / (a0 s^3 + a1 s^2 + a2 s + a3).
    let text = |form: &str| {
        format!(
            r#"
[plant]
model = "transfer-function"
num = ["b1", "b0"]
den = ["a0", "a1", "a2", "a3"]
form = "{form}"
[plant.parameters]
b1 = 2.0
b0 = 3.0
a0 = 0.5
a1 = 1.5
a2 = 2.5
a3 = 1.0
[uncertainty]
a2 = [2.0, 3.0]
[reference]
d = [0.0]
x0 = [1.0]
"#
        )
    };
    for form in ["controllable", "observable"] {
        let p = typed(&text(form)).unwrap();
        let m = p.plant.linearize(&p.qbox.nominal);
        assert_eq!(m.n_states, 3);
        // c (sI − A)⁻¹ b at a few real s against num(s)/den(s).
        for s in [0.3, 1.7, -4.0] {
            let a = nalgebra::DMatrix::from_row_slice(3, 3, &m.a);
            let si = nalgebra::DMatrix::identity(3, 3) * s - a;
            let x = si.try_inverse().unwrap() * nalgebra::DVector::from_vec(m.b.clone());
            let g: f64 = m.c.iter().zip(x.iter()).map(|(c, v)| c * v).sum();
            let exact = (2.0 * s + 3.0) / (0.5 * s * s * s + 1.5 * s * s + 2.5 * s + 1.0);
            assert!(
                (g - exact).abs() <= 1e-12 * exact.abs(),
                "{form}: {g} vs {exact}"
            );
        }
        // The descriptor form keeps den[0] in E.
        let pa: Vec<Affine> = p
            .qbox
            .nominal
            .iter()
            .map(|&v| Affine::constant(v))
            .collect();
        let d = p.plant.descriptor_affine(&pa).unwrap();
        assert!(d.e.iter().any(|x| x.range().contains(0.5)));
    }
    let (field, _) =
        invalid(&text("controllable").replace("num = [\"b1\", \"b0\"]", "num = [1, 2, 3, 4]"));
    assert_eq!(field, "plant.num");
    let (field, _) = invalid(&text("diagonal"));
    assert_eq!(field, "plant.form");
}

#[test]
fn the_simulations_apply_the_input_saturation_and_the_state_bound() {
    // A double integrator with |u| ≤ 0.2, tracking a unit step.
    let text = r#"
[plant]
model = "state-space"
A = [[0, 1], [0, 0]]
B = [0, 1]
C = [1, 0]
[plant.parameters]
m = 1.0
[plant.limits]
input = 0.2
state = { row = 1, max = 10.0 }
[reference]
d = [0.0]
x0 = [1.0]
[controller]
realization = "augmented"
"#;
    let p = typed(text).unwrap();
    // Augmented gains: u = f1 x_c + f2 x + f3 v (poles at −1, −1, −1: s³ + 3s² + 3s + 1).
    let f = [-1.0, -3.0, -3.0];
    let sim = SimSettings {
        horizon: 30.0,
        dt: 0.01,
        initial_angle_rad: 0.0,
        nonlinear: false,
        plant_limits: true,
    };
    let t = simulate(
        &p,
        &p.qbox.nominal,
        &p.tracking_controller(&f).unwrap(),
        &sim,
    )
    .unwrap();
    assert!(!t.diverged);
    let peak = t.u.iter().fold(0.0f64, |a, u| a.max(u.abs()));
    assert!(peak <= 0.2 + 1e-12 && peak > 0.19, "peak |u| {peak}");
    assert!(t.error.last().unwrap().abs() < 1e-3);
    // The unsaturated loop needs more than 0.2, so saturation changed the run.
    let free = typed(&text.replace("input = 0.2\n", "")).unwrap();
    let tf = simulate(
        &free,
        &free.qbox.nominal,
        &free.tracking_controller(&f).unwrap(),
        &sim,
    )
    .unwrap();
    assert!(tf.u.iter().fold(0.0f64, |a, u| a.max(u.abs())) > 0.2);
    // A state bound the run leaves stops it.
    let tight = typed(&text.replace("max = 10.0", "max = 0.1")).unwrap();
    assert!(
        simulate(
            &tight,
            &tight.qbox.nominal,
            &tight.tracking_controller(&f).unwrap(),
            &sim
        )
        .unwrap()
        .diverged
    );
}
