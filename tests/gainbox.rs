//! Certified boxes of controller parameters: every point of a proven box is stable for every
//! q in Q (checked by dense sampling and eigenvalues), an oversized box is refused with a
//! counterexample, and `design.bounds = "certified"` designs inside the proven box.

mod support;

use hipso::core::config::{BoundsSpec, Config, NamedBounds};
use hipso::core::design::modes::{Hooks, Mode, design};
use hipso::core::design::regions::{
    Coordinates, PAPER_BOX, RegionContext, certified_box, paper_gains,
};
use hipso::core::model::problem::Problem;
use hipso::core::numerics::linalg::spectral_abscissa;
use hipso::core::verify::certify::{Certifier, CertifySettings, Verdict};
use hipso::core::verify::gainbox::{GainMap, GrowthSettings, grow_box, scaled_box};
use rand::{RngExt, SeedableRng};

fn paper() -> Problem {
    Problem::new(Config::paper()).unwrap()
}

/// Largest closed-loop real part by eigenvalues (independent of the certificate's
/// polynomials).
fn max_re(p: &Problem, f: &[f64], q: &[f64]) -> f64 {
    spectral_abscissa(&p.closed_loop(&p.qbox.point(q), f).unwrap().poles())
}

fn quick() -> GrowthSettings {
    GrowthSettings {
        max_boxes: 4000,
        resolution: 1.3,
        ..GrowthSettings::default()
    }
}

#[test]
fn eps_map_matches_algorithm1_and_inverts() {
    let p = paper();
    let checks = p.check_set();
    let ctx = RegionContext::new(&p, &checks).unwrap();
    let map = ctx.aug.gain_map(&ctx.transform);
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for _ in 0..50 {
        let eps: Vec<f64> = PAPER_BOX
            .iter()
            .map(|b| b[0] + (b[1] - b[0]) * (0.01 + 0.99 * r.random::<f64>()))
            .collect();
        let a = ctx.aug.gains(&ctx.transform, &eps).unwrap();
        let b = map.gains(&eps).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-12 * x.abs().max(1.0), "{a:?} vs {b:?}");
        }
        let back = ctx.aug.eps_of(&ctx.transform, &a).unwrap();
        for (x, y) in back.iter().zip(&eps) {
            assert!((x - y).abs() <= 1e-9 * y.abs(), "{back:?} vs {eps:?}");
        }
    }
    // The paper's gains have ε coordinates, inside the printed Section 4.4 box.
    let seed = ctx
        .aug
        .eps_of(&ctx.transform, &paper_gains(&p).unwrap())
        .unwrap();
    assert!(seed.iter().all(|&e| e > 0.0), "{seed:?}");
}

#[test]
fn proven_box_has_no_unstable_point() {
    let p = paper();
    let checks = p.check_set();
    let ctx = RegionContext::new(&p, &checks).unwrap();
    let cb = certified_box(&p, &ctx, &paper_gains(&p).unwrap(), None, &quick()).unwrap();
    assert_eq!(cb.coordinates, Coordinates::Eps);
    assert!(cb.is_certified(), "{:?}", cb.grown.probes);
    assert!(cb.grown.scale > 0.1, "{}", cb.grown.scale);
    let map = ctx.aug.gain_map(&ctx.transform);
    let bounds = &cb.grown.bounds;
    // Dense sampling of gains × Q, plus every corner of the box at every corner of Q.
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let corner = |mask: usize, b: &[[f64; 2]]| -> Vec<f64> {
        b.iter()
            .enumerate()
            .map(|(k, iv)| iv[(mask >> k) & 1])
            .collect()
    };
    let qb: Vec<[f64; 2]> = p.qbox.params.iter().map(|u| [u.lo, u.hi]).collect();
    let mut points: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
    for i in 0..1 << bounds.len() {
        for j in 0..1 << qb.len() {
            points.push((corner(i, bounds), corner(j, &qb)));
        }
    }
    for _ in 0..3000 {
        let u = |b: &[[f64; 2]], r: &mut rand_chacha::ChaCha8Rng| -> Vec<f64> {
            b.iter()
                .map(|iv| iv[0] + (iv[1] - iv[0]) * r.random::<f64>())
                .collect()
        };
        let z = u(bounds, &mut r);
        let q = u(&qb, &mut r);
        points.push((z, q));
    }
    let mut worst = f64::NEG_INFINITY;
    for (z, q) in &points {
        let f = map.gains(z).unwrap();
        let m = max_re(&p, &f, q);
        assert!(
            m < 0.0,
            "unstable inside the proven box: eps {z:?}, q {q:?}, Re {m}"
        );
        worst = worst.max(m);
    }
    assert!(worst < 0.0);
}

#[test]
fn oversized_box_is_refused_with_a_counterexample() {
    // The printed Section 4.3 box (ε5 kept off 0, where ε maps to no gains): most of it is
    // robustly stable somewhere, not everywhere.
    let p = paper();
    let checks = p.check_set();
    let ctx = RegionContext::new(&p, &checks).unwrap();
    let map = ctx.aug.gain_map(&ctx.transform);
    let mut b = PAPER_BOX.to_vec();
    b[4][0] = 1e-3;
    let certifier = Certifier::new(&p).unwrap();
    let c = certifier
        .certify_gain_box(&map, &b, &CertifySettings { max_boxes: 2000 }, None)
        .unwrap();
    assert_eq!(c.verdict, Verdict::Unstable, "{c:?}");
    let x = c.counterexample.unwrap();
    assert!(x.z.iter().zip(&b).all(|(z, iv)| iv[0] <= *z && *z <= iv[1]));
    assert!(max_re(&p, &x.gains, &x.q) >= 0.0);
    assert!(x.max_real_part >= 0.0);
    // Twice the proven scale about the paper's design is refused too, or at least not proven.
    let seed = ctx
        .aug
        .eps_of(&ctx.transform, &paper_gains(&p).unwrap())
        .unwrap();
    let big = scaled_box(&seed, 0.99);
    let c = certifier
        .certify_gain_box(&map, &big, &CertifySettings { max_boxes: 2000 }, None)
        .unwrap();
    assert_ne!(c.verdict, Verdict::Certified);
    // A box where the gains' common factor ε5 reaches 0 is rejected as input.
    let mut zero = PAPER_BOX.to_vec();
    zero[4][0] = 0.0;
    assert!(
        certifier
            .certify_gain_box(&map, &zero, &CertifySettings::default(), None)
            .is_err()
    );
}

#[test]
fn gain_coordinates_and_an_unstable_seed() {
    let p = paper();
    let certifier = Certifier::new(&p).unwrap();
    let f = paper_gains(&p).unwrap();
    let map = GainMap::identity(f.len());
    let g = grow_box(&certifier, &map, &f, &quick(), None).unwrap();
    assert_eq!(g.certificate.verdict, Verdict::Certified);
    assert!(g.scale > 0.0);
    // f1 = 0 stays fixed; every other gain gets a proper interval.
    assert_eq!(g.bounds[0], [0.0, 0.0]);
    assert!(g.bounds[1..].iter().all(|b| b[0] < b[1]));
    // Gains unstable somewhere in Q cannot seed a box.
    let mut bad = f.clone();
    bad[5] = 1e-6;
    assert!(grow_box(&certifier, &map, &bad, &quick(), None).is_err());
}

#[test]
fn design_inside_the_certified_box() {
    let mut cfg = Config::paper();
    cfg.design.bounds = BoundsSpec::Named(NamedBounds::Certified);
    cfg.pso.iterations = 10;
    let p = Problem::new(cfg).unwrap();
    let d = design(&p, Mode::Robust, Hooks::default()).unwrap();
    let cb = d.regions.as_ref().unwrap().certified.as_ref().unwrap();
    assert!(cb.is_certified());
    assert_eq!(d.bounds, cb.grown.bounds);
    assert!(
        d.eps
            .iter()
            .zip(&d.bounds)
            .all(|(e, b)| b[0] <= *e && *e <= b[1])
    );
    assert!(d.verification.robust_stable);
}

#[test]
fn cli_regions_certified_json_keys() {
    let v = support::hipso_json(&["regions", "--certified", "--json", "--max-boxes", "3000"]);
    assert_eq!(v["coordinates"], "eps");
    assert_eq!(v["box"].as_array().unwrap().len(), 5);
    let verdict = v["verdict"].as_str().unwrap();
    assert!(verdict == "certified" || verdict == "partial");
    if verdict == "partial" {
        assert!(v["proven_fraction"].is_number());
    }
    assert!(v["boxes"].is_number() && v["elapsed_s"].is_number());
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_hipso"))
        .args([
            "regions",
            "--certified",
            "--json",
            "--coordinates",
            "gains",
            "--max-boxes",
            "2000",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["coordinates"], "gains");
    assert_eq!(v["box"].as_array().unwrap().len(), 6);
}
