//! The exact cost and the loop polynomials against independent computations: eigenvalues of
//! the assembled closed-loop matrix, the paper's definition of W* (eq. 13), and a fine
//! simulation of the closed loop.

use hipso::core::config::Config;
use hipso::core::model::problem::Problem;
use hipso::core::model::state_space::StateSpace;
use hipso::core::model::tracking::{
    LoopPolys, Realization, closed_loop, initial_state, tracking_controller,
};
use hipso::core::numerics::linalg::{SmallMat, char_poly, expm_balanced};
use hipso::core::numerics::poly;

const PAPER_GAINS: [f64; 6] = [0.0, 192.023, 20.6716, -23.60723, -12.2377, -2.3109e-6];

fn problem() -> Problem {
    Problem::new(Config::paper()).unwrap()
}

/// ∫₀^t0 ε² by exact propagation over a graded grid with 5-point Gauss–Legendre per step.
fn ise_by_quadrature(system: &StateSpace, x0: &[f64], t0: f64) -> f64 {
    let gl_x = [
        -0.906_179_845_938_664,
        -0.538_469_310_105_683,
        0.0,
        0.538_469_310_105_683,
        0.906_179_845_938_664,
    ];
    let gl_w = [
        0.236_926_885_056_189,
        0.478_628_670_499_366,
        0.568_888_888_888_889,
        0.478_628_670_499_366,
        0.236_926_885_056_189,
    ];
    let a = system.a_small();
    let eps = system.c_row(1);
    let n = a.n;
    let mut x = x0.to_vec();
    let mut t = 0.0;
    let mut total = 0.0;
    let schedule = [(0.01, 1e-5), (0.1, 1e-4), (1.0, 1e-3), (t0, 5e-3)];
    let mut tmp = vec![0.0; n];
    for &(until, h) in &schedule {
        let steps = ((until - t) / h).round() as usize;
        if steps == 0 {
            continue;
        }
        let h = (until - t) / steps as f64;
        let phi = expm_balanced(&a, h).unwrap();
        let nodes: Vec<SmallMat> = gl_x
            .iter()
            .map(|&xi| expm_balanced(&a, 0.5 * h * (xi + 1.0)).unwrap())
            .collect();
        for _ in 0..steps {
            let mut s = 0.0;
            for (k, m) in nodes.iter().enumerate() {
                m.mul_vec(&x, &mut tmp);
                let e: f64 = eps.iter().zip(&tmp).map(|(a, b)| a * b).sum();
                s += gl_w[k] * e * e;
            }
            total += 0.5 * h * s;
            phi.mul_vec(&x, &mut tmp);
            x.copy_from_slice(&tmp);
        }
        t = until;
    }
    total
}

#[test]
fn closed_loop_polynomial_roots_match_eigenvalues_on_the_grid() {
    let p = problem();
    for q in p.grid() {
        let polys = p.polys_at(&q);
        let a = polys.char_poly(&PAPER_GAINS);
        let cl = p.closed_loop(&p.qbox.point(&q), &PAPER_GAINS).unwrap();
        let mut eig = cl.poles();
        let mut roots = poly::roots(&a);
        eig.sort_by(|x, y| x.0.total_cmp(&y.0));
        roots.sort_by(|x, y| x.0.total_cmp(&y.0));
        assert_eq!(eig.len(), roots.len());
        for (e, r) in eig.iter().zip(&roots) {
            let scale = (e.0.hypot(e.1)).max(1.0);
            assert!(
                (e.0 - r.0).abs() < 1e-6 * scale && (e.1.abs() - r.1.abs()).abs() < 1e-6 * scale,
                "q={q:?}: eig {e:?} vs root {r:?}"
            );
        }
        // The paper's design is stable at every grid point.
        assert!(eig.iter().all(|e| e.0 < 0.0), "unstable at {q:?}: {eig:?}");
    }
}

#[test]
fn w_star_matches_the_papers_definition() {
    // α_i^j(q) = α_i(q, e_j) − α_i(q, 0) with α from det(sI − A_cl) of the assembled loop
    // (eq. 13); our W* is built from transfer-function numerators instead.
    let p = problem();
    let q = p.qbox.nominal_q();
    let point = p.qbox.point(&q);
    let model = p.plant.linearize(&point);
    for realization in [Realization::Augmented, Realization::Printed] {
        let polys = LoopPolys::new(&model, &p.reference, realization);
        let nn = polys.degree;
        let alpha = |f: &[f64]| -> Vec<f64> {
            let fa = hipso::core::model::tracking::convert_gains(
                f,
                realization,
                Realization::Augmented,
                &p.reference,
            )
            .unwrap();
            let controller = tracking_controller(&p.reference, Realization::Augmented, &fa);
            let cl = closed_loop(&model, &controller).unwrap();
            assert_eq!(cl.n_states, nn);
            char_poly(&cl.a_small())
        };
        let a0 = alpha(&vec![0.0; nn]);
        for row in 0..=nn {
            assert!((polys.w_star(row, 0) - a0[row]).abs() <= 1e-9 * a0[row].abs().max(1.0));
        }
        for j in 0..nn {
            // A unit step in f_j is a huge perturbation for the P_L gain; use a step sized to
            // the paper's gain so the difference is well conditioned, then divide.
            let h = PAPER_GAINS[j].abs().max(1e-6);
            let mut f = vec![0.0; nn];
            f[j] = h;
            let aj = alpha(&f);
            for row in 0..=nn {
                let want = (aj[row] - a0[row]) / h;
                let got = polys.w_star(row, j + 1);
                let scale = a0[row].abs() / h + want.abs() + 1e-12;
                assert!(
                    (got - want).abs() <= 1e-7 * scale,
                    "{realization:?} W*[{row}][{}]: {got} vs {want}",
                    j + 1
                );
            }
        }
    }
}

#[test]
fn exact_ise_matches_fine_simulation_on_the_papers_design() {
    let p = problem();
    for q in [
        p.qbox.nominal_q().into_vec(),
        p.grid()[0].clone(),
        p.grid()[80].clone(),
    ] {
        let cost = p.cost_at(&q);
        let exact = cost.ise(&PAPER_GAINS);
        let cl = p.closed_loop(&p.qbox.point(&q), &PAPER_GAINS).unwrap();
        let system = cl.driven_by(&p.reference.model());
        let x0 = initial_state(&system, &[0.0; 4], &p.reference);
        let sim = ise_by_quadrature(&system, &x0, p.t0());
        let rel = (exact - sim).abs() / sim;
        assert!(
            rel < 1e-8,
            "q={q:?}: exact {exact:e} vs simulated {sim:e} (rel {rel:e})"
        );
        // And the infinite-horizon value differs from it by the (small, positive) tail.
        let inf = hipso::core::design::cost::IseCost::new(cost.polys.clone(), f64::INFINITY)
            .ise(&PAPER_GAINS);
        assert!(inf >= exact);
        eprintln!(
            "q={q:?}: ISE[0,20] = {exact:.12e}, sim {sim:.12e}, tail {:.3e}",
            (inf - exact) / inf
        );
    }
}
