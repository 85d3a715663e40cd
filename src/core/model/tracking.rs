//! The reference generator, the tracking controller and the closed loop (Section 3,
//! eqs. 2–12), for any reference order r.
//!
//! Two realizations of the controller are supported (NOTES.md, "Reference and controller"):
//! - `Augmented` (eqs. 6–12): u = f x̃ with x̃ = [ε, ε', …, ε^(r−1), z], z = D(d/dt) x. In
//!   transfer-function form this is u = f_x·x + (f_1 + f_2 s + … + f_r s^(r−1))/D(s) · ε.
//! - `Printed` (eqs. 3–5 as printed, the paper's gains): x_c' = A_c x_c + b_c ε,
//!   b_c = [f_r, …, f_1]ᵀ, A_c the observer companion of D, υ = c_c x_c with c_c = [0,…,0,1].
//!
//! Both give a controller N(s)/D(s) whose numerator is linear in the first r gains, so the
//! closed-loop characteristic polynomial is affine in f in either (eq. 12), and the gains
//! convert by an r×r linear map.
//!
//! Every part is a [`StateSpace`]: the reference generator ([`ReferenceGenerator::model`]), the
//! controller ([`tracking_controller`], input w = [x; ε]), the loop of plant and controller
//! ([`closed_loop`], driven by y_r) and that loop driven by the reference generator
//! ([`StateSpace::driven_by`]).

use crate::core::error::{HipsoError, Result};
use crate::core::model::state_space::{Label, StateSpace};
use crate::core::numerics::expr::Scalar;
use crate::core::numerics::linalg::SmallMat;
use crate::core::numerics::poly;

/// y_r from x_r' = A_r x_r (eq. 2), A_r the companion form of D(s) = s^r + d1 s^(r−1) + … + dr.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceGenerator {
    pub d: Vec<f64>,
    pub x0: Vec<f64>,
}

impl ReferenceGenerator {
    pub fn order(&self) -> usize {
        self.d.len()
    }
    /// D(s) = s^r + d1 s^(r−1) + … + dr.
    pub fn denominator(&self) -> Vec<f64> {
        let mut p = vec![1.0];
        p.extend_from_slice(&self.d);
        p
    }
    /// A_r: the controllable companion form with last row [−dr, …, −d1].
    pub fn matrix(&self) -> SmallMat {
        let r = self.order();
        let mut m = SmallMat::zeros(r);
        for i in 0..r.saturating_sub(1) {
            m.set(i, i + 1, 1.0);
        }
        for j in 0..r {
            m.set(r - 1, j, -self.d[r - 1 - j]);
        }
        m
    }
    /// True when x_r(0) = 0: y_r ≡ 0, no step to track (a disturbance-rejection task).
    pub fn is_at_rest(&self) -> bool {
        self.x0.iter().all(|&x| x == 0.0)
    }
    /// N_r(s) with Y_r(s) = N_r(s)/D(s) for y_r = c_r x_r, c_r = [1, 0, …, 0].
    pub fn numerator(&self) -> Vec<f64> {
        let r = self.order();
        let mut c = vec![0.0; r];
        c[0] = 1.0;
        numerator(&self.matrix(), &self.denominator(), &self.x0, &c)
    }
    /// Eq. 2 as a system with no input: x_r' = A_r x_r, y_r = c_r x_r.
    pub fn model(&self) -> StateSpace {
        let r = self.order();
        let a = self.matrix();
        let mut c = vec![0.0; r];
        c[0] = 1.0;
        StateSpace::new(r, 0, 1, flat(&a), Vec::new(), c, Vec::new()).with_labels(
            Label::numbered("x_r", r, ""),
            Vec::new(),
            vec![Label::new("y_r", "")],
        )
    }

    /// A_c of the printed realization: the observer companion form of D, first column
    /// [−d1, …, −dr], superdiagonal ones.
    fn observer_matrix(&self) -> SmallMat {
        let r = self.order();
        let mut ac = SmallMat::zeros(r);
        for i in 0..r {
            ac.set(i, 0, -self.d[i]);
            if i + 1 < r {
                ac.set(i, i + 1, 1.0);
            }
        }
        ac
    }

    /// y_r(t) = c_r e^{A_r t} x_r(0).
    pub fn value(&self, t: f64) -> f64 {
        let e = crate::core::numerics::linalg::expm_balanced(&self.matrix(), t);
        match e {
            Some(e) => (0..self.order()).map(|j| e.get(0, j) * self.x0[j]).sum(),
            None => f64::NAN,
        }
    }
}

/// Numerator of c (sI − A)^{-1} v, i.e. c adj(sI − A) v, from the Faddeev–LeVerrier recursion
/// adj(sI − A) = Σ_k s^{n−1−k} B_k, B_0 = I, B_k = A B_{k−1} + a_k I. Returns n coefficients
/// (degree ≤ n−1), highest first. `charpoly` is det(sI − A) with n+1 coefficients.
pub fn numerator(a: &SmallMat, charpoly: &[f64], v: &[f64], c: &[f64]) -> Vec<f64> {
    let n = a.n;
    let mut out = vec![0.0; n];
    let mut w = v.to_vec();
    let mut tmp = vec![0.0; n];
    for (k, o) in out.iter_mut().enumerate() {
        if k > 0 {
            a.mul_vec(&w, &mut tmp);
            for i in 0..n {
                w[i] = tmp[i] + charpoly[k] * v[i];
            }
        }
        *o = c.iter().zip(w.iter()).map(|(x, y)| x * y).sum();
    }
    out
}

pub use crate::core::model::plant::PAPER_GAINS;

pub use crate::core::config::Realization;

/// The r×r map from printed-realization gains (f_1..f_r) to augmented gains: row k holds the
/// coefficient of s^k of N(s) = c_c adj(sI − A_c) b_c for each printed gain.
pub fn printed_to_augmented_map(reference: &ReferenceGenerator) -> Vec<f64> {
    let r = reference.order();
    let dpoly = reference.denominator();
    let ac = reference.observer_matrix();
    let mut cc = vec![0.0; r];
    cc[r - 1] = 1.0;
    let mut m = vec![0.0; r * r];
    for j in 0..r {
        // Printed gain f_{j+1} sits at b_c[r − 1 − j].
        let mut bc = vec![0.0; r];
        bc[r - 1 - j] = 1.0;
        let num = numerator(&ac, &dpoly, &bc, &cc); // highest power first, r coefficients
        for k in 0..r {
            // augmented gain k (0-based) multiplies s^k
            m[k * r + j] = num[r - 1 - k];
        }
    }
    m
}

/// Gains (length r + n) converted between realizations.
pub fn convert_gains(
    f: &[f64],
    from: Realization,
    to: Realization,
    reference: &ReferenceGenerator,
) -> Result<Vec<f64>> {
    if from == to {
        return Ok(f.to_vec());
    }
    let r = reference.order();
    if f.len() < r {
        return Err(HipsoError::invalid(
            "gains",
            format!("{} values; the controller alone has r = {r}", f.len()),
        ));
    }
    let m = printed_to_augmented_map(reference);
    let mut out = f.to_vec();
    match (from, to) {
        (Realization::Printed, Realization::Augmented) => {
            for k in 0..r {
                out[k] = (0..r).map(|j| m[k * r + j] * f[j]).sum();
            }
        }
        (Realization::Augmented, Realization::Printed) => {
            let mut mm = SmallMat::zeros(r);
            let mut rhs = SmallMat::zeros(r);
            for k in 0..r {
                for j in 0..r {
                    mm.set(k, j, m[k * r + j]);
                }
                rhs.set(k, 0, f[k]);
            }
            let x = crate::core::numerics::linalg::solve(&mm, &rhs).ok_or_else(|| {
                HipsoError::invalid(
                    "reference.d",
                    "the printed realization is singular for this reference (d_r = 0)",
                )
            })?;
            for k in 0..r {
                out[k] = x.get(k, 0);
            }
        }
        _ => unreachable!(),
    }
    Ok(out)
}

/// The tracking controller (eqs. 3–5) for gains `f` (length r + n) written in `realization`,
/// exactly as given: input w = [x; ε], output u = f_x·x + c_c x_c, state x_c (r), at rest at
/// t = 0. The gains may be numbers or enclosures (the certificate's box of gains); `f` has at
/// least r entries.
/// - `Printed`: x_c' = A_c x_c + b_c ε, A_c the observer companion of D,
///   b_c = [f_r, …, f_1]ᵀ, c_c = e_r.
/// - `Augmented`: x_c' = A_D x_c + e_r ε, A_D the controllable companion of D, c_c = f_e.
pub fn tracking_controller<T: Scalar>(
    reference: &ReferenceGenerator,
    realization: Realization,
    f: &[T],
) -> StateSpace<T> {
    let r = reference.order();
    let n = f.len() - r;
    let (fe, fx) = f.split_at(r);
    let w = n + 1;
    let (zero, one) = (T::from_f64(0.0), T::from_f64(1.0));
    let mut b = vec![zero; r * w];
    let mut c = vec![zero; r];
    let ac = match realization {
        Realization::Printed => {
            for j in 0..r {
                b[(r - 1 - j) * w + n] = fe[j];
            }
            c[r - 1] = one;
            reference.observer_matrix()
        }
        Realization::Augmented => {
            b[(r - 1) * w + n] = one;
            c.copy_from_slice(fe);
            reference.matrix()
        }
    };
    let a = flat(&ac).into_iter().map(T::from_f64).collect();
    let mut d = fx.to_vec();
    d.push(zero);
    StateSpace::new(r, w, 1, a, b, c, d).with_labels(
        Label::numbered("x_c", r, ""),
        controller_inputs(n),
        vec![Label::new("u", "")],
    )
}

/// Labels of a controller's input w = [x (n); ε].
pub fn controller_inputs(n: usize) -> Vec<Label> {
    let mut w = Label::numbered("x", n, "");
    w.push(Label::new("error", ""));
    w
}

/// How [`wire`] connects plant and controller: where ε comes from (c x, plus `eps_input`
/// times the loop's one input v) and what drives the plant (the controller's u, or v).
struct Wiring {
    eps_from_plant: bool,
    eps_input: f64,
    plant_driven_by_input: bool,
}

/// The state [x (n); x_k (m)] of plant and controller wired as `wiring` says: A and b over
/// that state and the loop's input v, and the controller's output u as a row over the state
/// and a coefficient of v.
struct Wired {
    a: Vec<f64>,
    b: Vec<f64>,
    u: Vec<f64>,
    u_input: f64,
}

fn wire(plant: &StateSpace, controller: &StateSpace, wiring: Wiring) -> Result<Wired> {
    let n = plant.n_states;
    let m = controller.n_states;
    if plant.n_inputs != 1 || plant.n_outputs != 1 || plant.d[0] != 0.0 {
        return Err(HipsoError::invalid(
            "plant",
            "the loop needs one input, one output and no feedthrough",
        ));
    }
    if controller.n_inputs != n + 1 || controller.n_outputs != 1 {
        return Err(HipsoError::invalid(
            "controller",
            format!(
                "takes {} inputs and gives {} outputs; the plant of order {n} needs n + 1 and 1",
                controller.n_inputs, controller.n_outputs
            ),
        ));
    }
    let dim = n + m;
    // w = W [x; x_k] + w_v v: x itself, then ε.
    let c = &plant.c;
    let w_row = |k: usize, j: usize| -> f64 {
        if k < n {
            if j == k { 1.0 } else { 0.0 }
        } else if wiring.eps_from_plant && j < n {
            c[j]
        } else {
            0.0
        }
    };
    let w_v = |k: usize| if k < n { 0.0 } else { wiring.eps_input };
    // u = C_k x_k + D_k w, as a row over [x; x_k] and a coefficient of v.
    let mut u = vec![0.0; dim];
    for (j, uj) in u.iter_mut().enumerate() {
        let mut v = 0.0;
        for k in 0..=n {
            v += controller.d(0, k) * w_row(k, j);
        }
        if j >= n {
            v += controller.c(0, j - n);
        }
        *uj = v;
    }
    let mut u_input = 0.0;
    for k in 0..=n {
        u_input += controller.d(0, k) * w_v(k);
    }
    let mut a = vec![0.0; dim * dim];
    let mut b = vec![0.0; dim];
    for i in 0..n {
        for j in 0..n {
            a[i * dim + j] = plant.a(i, j);
        }
        if wiring.plant_driven_by_input {
            b[i] = plant.b[i];
        } else {
            for j in 0..dim {
                a[i * dim + j] += plant.b[i] * u[j];
            }
            b[i] += plant.b[i] * u_input;
        }
    }
    for i in 0..m {
        for j in 0..m {
            a[(n + i) * dim + n + j] += controller.a(i, j);
        }
        for j in 0..dim {
            let mut v = 0.0;
            for k in 0..=n {
                v += controller.b(i, k) * w_row(k, j);
            }
            a[(n + i) * dim + j] += v;
        }
        let mut v = 0.0;
        for k in 0..=n {
            v += controller.b(i, k) * w_v(k);
        }
        b[n + i] += v;
    }
    Ok(Wired { a, b, u, u_input })
}

/// The loop of `plant` (one input u, one output y, D = 0) and a `controller` with input
/// w = [x; ε], ε = y − y_r, and output u: state [x (n); x_k (m)], input y_r, outputs [ε; u].
/// Its poles are the closed-loop poles; driven by the reference generator
/// ([`StateSpace::driven_by`]) it is the whole tracking loop, state [x, x_k, x_r].
pub fn closed_loop(plant: &StateSpace, controller: &StateSpace) -> Result<StateSpace> {
    let wiring = Wiring {
        eps_from_plant: true,
        eps_input: -1.0,
        plant_driven_by_input: false,
    };
    let Wired { a, b, u, u_input } = wire(plant, controller, wiring)?;
    let (n, dim) = (plant.n_states, b.len());
    let mut cm = vec![0.0; 2 * dim];
    cm[..n].copy_from_slice(&plant.c);
    cm[dim..].copy_from_slice(&u);
    let states = Label::concat(&plant.states, &controller.states);
    Ok(
        StateSpace::new(dim, 1, 2, a, b, cm, vec![-1.0, u_input]).with_labels(
            states,
            vec![Label::new("y_r", "")],
            vec![Label::new("error", ""), Label::new("u", "")],
        ),
    )
}

/// Where a loop is broken to read its margins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum LoopBreak {
    /// At the plant input u (the spool displacement x_v).
    #[default]
    Input,
    /// At the plant output y (φ), with the state feedback closed.
    Output,
}

impl LoopBreak {
    pub fn as_str(&self) -> &'static str {
        match self {
            LoopBreak::Input => "input",
            LoopBreak::Output => "output",
        }
    }
}

/// The loop of [`closed_loop`] broken at `at`, with y_r = 0, as the open-loop transfer L
/// that unity negative feedback closes: state [x (n); x_k (m)], one input, output −(the
/// signal at the break).
/// - `Input`: the plant is driven by the input u_in, the controller sees [x; c x] and L's
///   output is −u (L = −K P at the plant input).
/// - `Output`: the controller sees [x; y_in], so the state feedback stays closed, the plant is
///   driven by its u, and L's output is −c x.
pub fn broken_loop(
    plant: &StateSpace,
    controller: &StateSpace,
    at: LoopBreak,
) -> Result<StateSpace> {
    let wiring = match at {
        LoopBreak::Input => Wiring {
            eps_from_plant: true,
            eps_input: 0.0,
            plant_driven_by_input: true,
        },
        LoopBreak::Output => Wiring {
            eps_from_plant: false,
            eps_input: 1.0,
            plant_driven_by_input: false,
        },
    };
    let Wired { a, b, u, u_input } = wire(plant, controller, wiring)?;
    let (n, dim) = (plant.n_states, b.len());
    let (out, d) = match at {
        LoopBreak::Input => (u.iter().map(|v| -v).collect(), -u_input),
        LoopBreak::Output => {
            let mut row = vec![0.0; dim];
            for (r, c) in row.iter_mut().zip(&plant.c).take(n) {
                *r = -c;
            }
            (row, 0.0)
        }
    };
    let states = Label::concat(&plant.states, &controller.states);
    Ok(StateSpace::new(dim, 1, 1, a, b, out, vec![d]).with_labels(
        states,
        vec![Label::new("loop input", "")],
        vec![Label::new("loop output", "")],
    ))
}

/// Initial state of a tracking loop driven by `reference` (state [x (n), x_k, x_r (r)]): the
/// plant at `x0`, the controller at rest, the reference at its x_r(0).
pub fn initial_state(system: &StateSpace, x0: &[f64], reference: &ReferenceGenerator) -> Vec<f64> {
    let dim = system.n_states;
    let mut s = vec![0.0; dim];
    s[..x0.len()].copy_from_slice(x0);
    s[dim - reference.order()..].copy_from_slice(&reference.x0);
    s
}

fn flat(m: &SmallMat) -> Vec<f64> {
    let n = m.n;
    (0..n * n).map(|k| m.get(k / n, k % n)).collect()
}

/// Per-q polynomial data of the loop: the paper's W*(q) (eq. 12) and the matching numerator of
/// the tracking error E(s) = B(s)/A(s), both affine in the gains f of a chosen realization:
/// A(s) = W*(q) [1; f], B(s) = W_B(q) [1; f].
///
/// With a(s) = det(sI − A(q)), n_i(s) = e_iᵀ adj(sI − A) b and n_y = c adj(sI − A) b:
/// A(s) = D a − Σ_i f_{x,i} D n_i − N(s) n_y, N(s) = Σ_k f_k s^{k−1} (augmented), and with the
/// plant and controller at rest, E(s) = −N_r(s) (a − Σ_i f_{x,i} n_i) — the D(s) cancels: the
/// internal model. Row i of W* is the coefficient of s^(N−i), N = n + r.
///
/// A fixed controller (a given one, [`LoopPolys::of_controller`]) has no gains: W* and W_B are
/// then single columns, A(s) the loop's polynomial and E(s) = B(s)/(A(s)·R(s)), R(s) the
/// factor of the reference's denominator that the controller does not cancel
/// (`ise_denominator`; 1 for the tracking controller, whose internal model cancels it).
#[derive(Debug, Clone)]
pub struct LoopPolys {
    /// N: degree of the closed-loop polynomial (n + r for the tracking controller).
    pub degree: usize,
    /// Number of gains the columns after the first multiply (N for the tracking controller,
    /// 0 for a fixed one).
    pub gains: usize,
    /// (N+1) × (gains+1), row-major.
    pub w: Vec<f64>,
    /// (N + deg R) × (gains+1), row-major.
    pub wb: Vec<f64>,
    /// R(s), highest power first: the error's denominator is A(s)·R(s).
    pub ise_denominator: Vec<f64>,
}

impl LoopPolys {
    pub fn new(
        model: &StateSpace,
        reference: &ReferenceGenerator,
        realization: Realization,
    ) -> Self {
        let n = model.n_states;
        let r = reference.order();
        let big_n = n + r;
        let mut am = SmallMat::zeros(n);
        for i in 0..n {
            for j in 0..n {
                am.set(i, j, model.a(i, j));
            }
        }
        let a_poly = crate::core::numerics::linalg::char_poly(&am);
        let mut ni: Vec<Vec<f64>> = Vec::with_capacity(n);
        // n_i via the balanced matrix: adj is similarity-covariant, so compute in balanced
        // coordinates and scale back, which keeps the recursion's terms of one size.
        let mut bal = am;
        let dscale = crate::core::numerics::linalg::balance(&mut bal);
        let bb: Vec<f64> = (0..n).map(|i| model.b[i] / dscale[i]).collect();
        for i in 0..n {
            let mut e = vec![0.0; n];
            e[i] = 1.0;
            let mut num = numerator(&bal, &a_poly, &bb, &e);
            num.iter_mut().for_each(|c| *c *= dscale[i]);
            ni.push(num);
        }
        let mut ny = vec![0.0; n];
        for i in 0..n {
            for k in 0..n {
                ny[k] += model.c[i] * ni[i][k];
            }
        }
        let dpoly = reference.denominator();
        let nr = reference.numerator();
        let cols = big_n + 1;
        let mut w = vec![0.0; cols * cols];
        let mut wb = vec![0.0; big_n * cols];
        let set_col = |m: &mut Vec<f64>, rows: usize, col: usize, p: &[f64]| {
            let p = poly::pad(p, rows);
            for (row, v) in p.iter().enumerate() {
                m[row * cols + col] = *v;
            }
        };
        set_col(&mut w, cols, 0, &poly::mul(&dpoly, &a_poly));
        for k in 1..=r {
            // −s^{k−1} n_y
            let mut p: Vec<f64> = ny.iter().map(|c| -c).collect();
            p.extend(std::iter::repeat_n(0.0, k - 1));
            set_col(&mut w, cols, k, &p);
        }
        for i in 0..n {
            let p: Vec<f64> = poly::mul(&dpoly, &ni[i]).iter().map(|c| -c).collect();
            set_col(&mut w, cols, r + 1 + i, &p);
        }
        let b0: Vec<f64> = poly::mul(&nr, &a_poly).iter().map(|c| -c).collect();
        set_col(&mut wb, big_n, 0, &trim_leading(&b0, big_n));
        for i in 0..n {
            set_col(
                &mut wb,
                big_n,
                r + 1 + i,
                &trim_leading(&poly::mul(&nr, &ni[i]), big_n),
            );
        }
        let mut lp = LoopPolys {
            degree: big_n,
            gains: big_n,
            w,
            wb,
            ise_denominator: vec![1.0],
        };
        if realization == Realization::Printed {
            lp.fold_realization(&printed_to_augmented_map(reference), r);
        }
        lp
    }

    /// The loop of `plant` and the fixed `controller` (input w = [x; ε], any order m) tracking
    /// `reference`: A(s) = det(sI − A_cl) of [`closed_loop`], degree n + m, and the error
    /// E(s) = S(s) Y_r(s), S = num_S/A the transfer from y_r to ε and Y_r = N_r/D. Where D
    /// divides num_S (the controller holds the reference's internal model; the remainder is
    /// below 1e-9 of num_S), E = (num_S/D)·N_r / A; otherwise R = D. None when the loop cannot
    /// be built.
    pub fn of_controller(
        plant: &StateSpace,
        controller: &StateSpace,
        reference: &ReferenceGenerator,
    ) -> Option<Self> {
        let cl = closed_loop(plant, controller).ok()?;
        let dim = cl.n_states;
        // num_S = c adj(sI − A) b + d a(s), padded to degree N.
        let (adj, a_poly) = error_numerator(&cl, &cl.b);
        let mut num_s = poly::pad(&adj, dim + 1);
        for (x, a) in num_s.iter_mut().zip(&a_poly) {
            *x += cl.d[0] * a;
        }
        let dpoly = reference.denominator();
        let nr = reference.numerator();
        let (quotient, remainder) = poly::divide(&num_s, &dpoly);
        let scale = num_s.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let cancels = remainder.iter().all(|x| x.abs() <= 1e-9 * scale);
        let (b_poly, r_poly) = if cancels {
            (poly::mul(&quotient, &nr), vec![1.0])
        } else {
            (poly::mul(&num_s, &nr), dpoly)
        };
        let len = dim + r_poly.len() - 1;
        Some(LoopPolys {
            degree: dim,
            gains: 0,
            w: a_poly,
            wb: poly::pad(&trim_leading(&b_poly, len), len),
            ise_denominator: r_poly,
        })
    }

    /// The error's (B, A) of the response to a disturbance w entering the plant through
    /// `column` (reference at rest, so ε = y): E(s) = c_cl adj(sI − A_cl) g / A(s) for an
    /// impulse (g = [column; 0]), the same over s for a step, where the controller's integral
    /// action makes the numerator vanish at s = 0 (otherwise the error does not vanish and
    /// None is returned, as for a loop that cannot be built). A(s) is the loop's polynomial.
    pub fn disturbance_error(
        plant: &StateSpace,
        controller: &StateSpace,
        column: &[f64],
        step: bool,
    ) -> Option<(Vec<f64>, Vec<f64>)> {
        let cl = closed_loop(plant, controller).ok()?;
        let mut g = vec![0.0; cl.n_states];
        g[..plant.n_states].copy_from_slice(column);
        let (num, a_poly) = error_numerator(&cl, &g);
        if !step {
            return Some((num, a_poly));
        }
        let scale = num.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let last = *num.last()?;
        if last.abs() > 1e-9 * scale {
            return None;
        }
        let mut b = vec![0.0];
        b.extend_from_slice(&num[..num.len() - 1]);
        Some((b, a_poly))
    }

    /// The polynomials of a loop that is not Hurwitz (A(s) = s^N): what a loop that cannot be
    /// built is judged as.
    pub fn unstable(degree: usize) -> Self {
        let mut w = vec![0.0; degree + 1];
        w[0] = 1.0;
        LoopPolys {
            degree,
            gains: 0,
            w,
            wb: vec![0.0; degree],
            ise_denominator: vec![1.0],
        }
    }

    /// Re-express the columns for gains of another realization: W ← W · blockdiag(1, M, I).
    fn fold_realization(&mut self, m: &[f64], r: usize) {
        let cols = self.gains + 1;
        for mat in [&mut self.w, &mut self.wb] {
            let rows = mat.len() / cols;
            for row in 0..rows {
                let old: Vec<f64> = (0..r).map(|k| mat[row * cols + 1 + k]).collect();
                for j in 0..r {
                    mat[row * cols + 1 + j] = (0..r).map(|k| old[k] * m[k * r + j]).sum();
                }
            }
        }
    }

    /// A(s) = W* [1; f] into `out` (N+1 coefficients).
    #[inline]
    pub fn char_poly_into(&self, f: &[f64], out: &mut [f64]) {
        affine(&self.w, self.gains + 1, f, out);
    }
    /// B(s) = W_B [1; f] into `out` (N + deg R coefficients).
    #[inline]
    pub fn err_numerator_into(&self, f: &[f64], out: &mut [f64]) {
        affine(&self.wb, self.gains + 1, f, out);
    }
    pub fn char_poly(&self, f: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.degree + 1];
        self.char_poly_into(f, &mut out);
        out
    }
    pub fn err_numerator(&self, f: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.err_len()];
        self.err_numerator_into(f, &mut out);
        out
    }
    /// The number of coefficients of B(s): N + deg R.
    pub fn err_len(&self) -> usize {
        self.degree + self.ise_denominator.len() - 1
    }
    /// Element (row, col) of W*(q).
    pub fn w_star(&self, row: usize, col: usize) -> f64 {
        self.w[row * (self.gains + 1) + col]
    }
}

/// c_ε adj(sI − A) v and det(sI − A) of the loop `cl` ([`closed_loop`]: its first output
/// is ε).
///
/// The numerator is det(sI − A + v c) − det(sI − A) (the matrix determinant lemma), both
/// characteristic polynomials by the backward-stable Hessenberg route of
/// [`crate::core::numerics::linalg::char_poly`]: its error is a polynomial of the size of
/// rounding in A(s)'s own coefficients, which changes B/A by about 1e-15. The
/// Faddeev–LeVerrier recursion of [`numerator`] instead grows like A^k v and cancels: on an
/// observer-based loop of degree 12 with poles from 0.1 to 1e4 rad/s it lost every digit of
/// the low coefficients (an ISE of 6e16 for a true 0.18).
fn error_numerator(cl: &StateSpace, v: &[f64]) -> (Vec<f64>, Vec<f64>) {
    use crate::core::numerics::linalg::char_poly;
    let dim = cl.n_states;
    let am = cl.a_small();
    let a_poly = char_poly(&am);
    let mut shifted = am;
    for i in 0..dim {
        for j in 0..dim {
            shifted.set(i, j, am.get(i, j) - v[i] * cl.c(0, j));
        }
    }
    let b_poly = char_poly(&shifted);
    // Degree ≤ n − 1: the leading s^n cancels exactly.
    let num = (1..=dim).map(|k| b_poly[k] - a_poly[k]).collect();
    (num, a_poly)
}

fn trim_leading(p: &[f64], len: usize) -> Vec<f64> {
    if p.len() <= len {
        return p.to_vec();
    }
    // Leading coefficients beyond the degree bound are structurally zero.
    p[p.len() - len..].to_vec()
}

#[inline]
fn affine(m: &[f64], cols: usize, f: &[f64], out: &mut [f64]) {
    for (row, o) in out.iter_mut().enumerate() {
        let r = &m[row * cols..(row + 1) * cols];
        let mut s = r[0];
        for (c, fj) in r[1..].iter().zip(f.iter()) {
            s += c * fj;
        }
        *o = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::config::Config;
    use crate::core::model::problem::Problem;

    fn sorted(mut p: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
        p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        p
    }

    #[test]
    fn a_broken_loop_closed_by_unity_feedback_is_the_closed_loop() {
        // Closing the broken loop by v = −y (D = 0) gives A − b c, whose poles are those of
        // `closed_loop`, in both realizations and at both breaks.
        let p = Problem::new(Config::paper()).unwrap();
        let model = p.plant.linearize(&p.qbox.nominal);
        for realization in [Realization::Printed, Realization::Augmented] {
            let f = match realization {
                Realization::Printed => PAPER_GAINS.to_vec(),
                Realization::Augmented => p.to_augmented(&PAPER_GAINS).unwrap(),
            };
            let k = tracking_controller(&p.reference, realization, &f);
            let want = sorted(closed_loop(&model, &k).unwrap().poles());
            for at in [LoopBreak::Input, LoopBreak::Output] {
                let l = broken_loop(&model, &k, at).unwrap();
                let dim = l.n_states;
                let a: Vec<f64> = (0..dim * dim)
                    .map(|ij| l.a[ij] - l.b[ij / dim] * l.c[ij % dim])
                    .collect();
                let closed = StateSpace::new(dim, 1, 1, a, l.b.clone(), l.c.clone(), l.d.clone());
                let got = sorted(closed.poles());
                for (g, w) in got.iter().zip(&want) {
                    let tol = 1e-7 * w.0.hypot(w.1).max(1.0);
                    assert!(
                        (g.0 - w.0).abs() < tol && (g.1 - w.1).abs() < tol,
                        "{realization:?} {at:?}: {got:?} vs {want:?}"
                    );
                }
            }
        }
    }
}
