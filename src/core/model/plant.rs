//! Plant models behind one small trait, so a second SISO plant can be added without touching
//! the design code: the design engine only ever asks for the linear model (A(q), b(q), c(q), a
//! [`StateSpace`] with one input and one output) at a full parameter vector, and the simulator
//! for the nonlinear right-hand side. The
//! built-in plant is the paper's ([`HydraulicPendulum`]); any other is written in the
//! configuration ([`crate::core::model::typed::TypedPlant`]).

use crate::core::model::coords::Params;
use crate::core::model::state_space::{Label, StateSpace};
use crate::core::numerics::interval::Affine;
use std::borrow::Cow;

/// What a parameter may be: the configuration is checked against this.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Domain {
    /// Strictly positive (masses, lengths, areas, volumes, gains).
    Positive,
    /// Zero or positive (friction, leakage).
    NonNegative,
    /// Any finite number.
    Real,
}

/// A parameter's name, unit, domain and description: static for a built-in plant, owned by a
/// plant read from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamSpec {
    pub name: Cow<'static, str>,
    pub unit: Cow<'static, str>,
    pub domain: Domain,
    pub description: Cow<'static, str>,
}

/// The linear model in descriptor form E x' = F x + g u, y = c x, with entries in affine
/// arithmetic: an enclosure over a box of parameters, for the robust-stability certificate
/// ([`crate::core::verify::certify`]). E is invertible on the box, and A = E⁻¹F, b = E⁻¹g is the model
/// of [`Plant::linearize`].
///
/// Why a descriptor form: mechanical models are M(q) x'' = forces, so A = M⁻¹(…) carries the
/// mass matrix's inverse in every entry, and products of entries then cancel exactly (for the
/// pendulum, a1 a6 − a3 a4 ≡ 0) in a way no enclosure can reproduce. E and F hold the physical
/// coefficients themselves, polynomial in the parameters, and det(sE − F) = det E · det(sI − A)
/// differs from the characteristic polynomial only by the positive factor det E.
#[derive(Debug, Clone)]
pub struct DescriptorModel {
    pub n: usize,
    /// n×n, row-major.
    pub e: Vec<Affine>,
    /// n×n, row-major.
    pub f: Vec<Affine>,
    pub g: Vec<Affine>,
    pub c: Vec<Affine>,
}

/// A signal the simulator records for plots and metrics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SignalSource {
    /// A component of the linear state.
    State(usize),
    /// The time integral of a component of the linear state (e.g. cart position from velocity).
    Integral(usize),
    /// The plant output y = c x.
    Output,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Signal {
    pub name: Cow<'static, str>,
    pub unit: Cow<'static, str>,
    pub source: SignalSource,
}

/// A bound |x_i| ≤ max on one component of the linear state beyond which the model no longer
/// describes the plant (a pendulum that has fallen over): a simulation that leaves it stops
/// and counts as diverged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateBound {
    pub index: usize,
    pub max: f64,
}

/// The time course of a disturbance w (`plant.disturbance.signal`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DisturbanceSignal {
    /// w = magnitude · δ(t): the plant state jumps by magnitude · column at t = 0.
    Impulse,
    /// w = magnitude for t ≥ 0.
    Step,
}

impl DisturbanceSignal {
    pub fn as_str(&self) -> &'static str {
        match self {
            DisturbanceSignal::Impulse => "impulse",
            DisturbanceSignal::Step => "step",
        }
    }
}

/// A disturbance input of the linear plant, x' = A x + b u + d w, at one parameter point.
#[derive(Debug, Clone, PartialEq)]
pub struct Disturbance {
    /// d, one entry per linear state (E⁻¹ times the file's column for a descriptor plant).
    pub column: Vec<f64>,
    pub signal: DisturbanceSignal,
    pub magnitude: f64,
    /// The band |y| ≤ band the response must settle into (output units).
    pub band: f64,
}

/// Physical limits the simulations apply.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Limits {
    /// Saturation of the controller's output: the plant receives u clamped to [lo, hi].
    pub input: Option<[f64; 2]>,
    /// Where the model stops holding.
    pub state: Option<StateBound>,
}

impl Limits {
    /// u clamped to the input range (unchanged without one).
    #[inline]
    pub fn saturate(&self, u: f64) -> f64 {
        match self.input {
            Some([lo, hi]) => u.clamp(lo, hi),
            None => u,
        }
    }

    /// True when the linear state `x` lies outside the state bound.
    #[inline]
    pub fn out_of_bounds(&self, x: &[f64]) -> bool {
        self.state
            .is_some_and(|b| x.get(b.index).is_some_and(|v| v.abs() > b.max))
    }
}

/// A SISO plant with uncertain parameters.
pub trait Plant: Send + Sync {
    fn name(&self) -> &str;
    /// Every parameter, in canonical order; a parameter vector `p` follows this order.
    fn parameters(&self) -> &[ParamSpec];
    /// Order n of the linear model.
    fn order(&self) -> usize;
    /// The linear model about the operating point at parameters `p`: one input u, one output
    /// y, D = 0, states labelled.
    fn linearize(&self, p: &Params) -> StateSpace;
    /// The linear model of [`Plant::linearize`] in descriptor form, over a box of parameters
    /// given as affine forms (a noise symbol for each uncertain parameter, constants otherwise):
    /// every entry encloses the exact entry at every parameter vector of the box. `None` when
    /// the plant has no such evaluation; certification needs one.
    fn descriptor_affine(&self, p: &[Affine]) -> Option<DescriptorModel> {
        let _ = p;
        None
    }
    /// Why the linear model is singular at `p`, where the plant can tell (a descriptor E that
    /// is not invertible, a transfer function whose leading denominator coefficient is 0):
    /// the reason an overflow message gives. None otherwise.
    fn singularity(&self, p: &Params) -> Option<String> {
        let _ = p;
        None
    }
    /// Signals recorded by simulations, in terms of the linear state.
    fn signals(&self) -> &[Signal];
    /// The nonlinear model, if the plant has one.
    fn nonlinear(&self) -> Option<&dyn NonlinearPlant> {
        None
    }
    fn parameter_index(&self, name: &str) -> Option<usize> {
        self.parameters().iter().position(|s| s.name == name)
    }
    /// Input saturation and the state bound the simulations apply.
    fn limits(&self) -> Limits {
        Limits::default()
    }
    /// The states a sensor measures (`plant.measured`), by index; None: the whole state.
    fn measured(&self) -> Option<&[usize]> {
        None
    }
    /// The disturbance of `[plant.disturbance]` at parameters `p`, if the plant has one.
    fn disturbance(&self, p: &Params) -> Option<Disturbance> {
        let _ = p;
        None
    }
    /// The plant's own T of Algorithm 1 for a reference of order `r`, (n + r + 1)² row-major
    /// with [1; f] = T [1; g], at the parameters `p` (`design.transform = "paper"`); `None`
    /// when it has none for that order.
    fn design_transform(&self, p: &Params, r: usize) -> Option<Vec<f64>> {
        let _ = (p, r);
        None
    }
    /// Gains to evaluate when none are given (printed realization, for a reference of order
    /// `r`): a published design of this plant.
    fn default_gains(&self, r: usize) -> Option<Vec<f64>> {
        let _ = r;
        None
    }
}

/// The paper's final gains (Section 5), in the printed realization for its reference (r = 2),
/// signs resolved as in docs/conventions.md.
pub const PAPER_GAINS: [f64; 6] = [0.0, 192.023, 20.6716, -23.60723, -12.2377, -2.3109e-6];

/// Full nonlinear dynamics, with a map to and from the linear model's deviation state.
pub trait NonlinearPlant: Send + Sync {
    /// Dimension of the full state.
    fn dim(&self) -> usize;
    fn rhs(&self, p: &[f64], s: &[f64], u: f64, ds: &mut [f64]);
    /// Deviation state of the linear model (what the controller measures).
    fn to_linear(&self, s: &[f64], x: &mut [f64]);
    /// Full state at the operating point displaced by the linear deviation `x`.
    fn lift_linear(&self, x: &[f64], s: &mut [f64]);
    /// Values of [`Plant::signals`] from the full state.
    fn signal_values(&self, s: &[f64], out: &mut [f64]);
    /// The components of `rhs` that may be nonlinear in (s, u); the others must be affine.
    /// None (the default): any of them. The exponential integrator
    /// ([`crate::core::numerics::etd::Etdrk4`]) needs its remainder only in these rows.
    fn nonlinear_rows(&self) -> Option<&'static [usize]> {
        None
    }
}

/// The hydraulic actuator driving a cart with an inverted pendulum (Section 4, eqs. 17–23).
#[derive(Debug, Clone, Copy, Default)]
pub struct HydraulicPendulum;

pub mod idx {
    pub const M1: usize = 0;
    pub const M2: usize = 1;
    pub const I2: usize = 2;
    pub const L: usize = 3;
    pub const G: usize = 4;
    pub const B: usize = 5;
    pub const AP: usize = 6;
    pub const VT: usize = 7;
    pub const KQ: usize = 8;
    pub const CLEAK: usize = 9;
    pub const KC: usize = 10;
    pub const BETA: usize = 11;
}

const HYDRAULIC_PARAMS: [ParamSpec; 12] = [
    ParamSpec {
        name: Cow::Borrowed("m1"),
        unit: Cow::Borrowed("kg"),
        domain: Domain::Positive,
        description: Cow::Borrowed("cart mass"),
    },
    ParamSpec {
        name: Cow::Borrowed("m2"),
        unit: Cow::Borrowed("kg"),
        domain: Domain::Positive,
        description: Cow::Borrowed("pendulum mass"),
    },
    ParamSpec {
        name: Cow::Borrowed("I2"),
        unit: Cow::Borrowed("kg m^2"),
        domain: Domain::Positive,
        description: Cow::Borrowed("pendulum inertia"),
    },
    ParamSpec {
        name: Cow::Borrowed("L"),
        unit: Cow::Borrowed("m"),
        domain: Domain::Positive,
        description: Cow::Borrowed("pendulum centre-of-mass distance"),
    },
    ParamSpec {
        name: Cow::Borrowed("g"),
        unit: Cow::Borrowed("m/s^2"),
        domain: Domain::Positive,
        description: Cow::Borrowed("gravity"),
    },
    ParamSpec {
        name: Cow::Borrowed("b"),
        unit: Cow::Borrowed("N s/m"),
        domain: Domain::NonNegative,
        description: Cow::Borrowed("viscous friction"),
    },
    ParamSpec {
        name: Cow::Borrowed("Ap"),
        unit: Cow::Borrowed("m^2"),
        domain: Domain::Positive,
        description: Cow::Borrowed("piston area"),
    },
    ParamSpec {
        name: Cow::Borrowed("Vt"),
        unit: Cow::Borrowed("m^3"),
        domain: Domain::Positive,
        description: Cow::Borrowed("total fluid volume"),
    },
    ParamSpec {
        name: Cow::Borrowed("Kq"),
        unit: Cow::Borrowed("m^2/s"),
        domain: Domain::Positive,
        description: Cow::Borrowed("valve flow gain"),
    },
    ParamSpec {
        name: Cow::Borrowed("Cleak"),
        unit: Cow::Borrowed("m^5/(N s)"),
        domain: Domain::NonNegative,
        description: Cow::Borrowed("leakage coefficient"),
    },
    ParamSpec {
        name: Cow::Borrowed("Kc"),
        unit: Cow::Borrowed("m^5/(N s)"),
        domain: Domain::NonNegative,
        description: Cow::Borrowed("flow-pressure coefficient"),
    },
    ParamSpec {
        name: Cow::Borrowed("beta"),
        unit: Cow::Borrowed("Pa"),
        domain: Domain::Positive,
        description: Cow::Borrowed("bulk modulus"),
    },
];

const HYDRAULIC_SIGNALS: [Signal; 5] = [
    Signal {
        name: Cow::Borrowed("phi"),
        unit: Cow::Borrowed("rad"),
        source: SignalSource::State(1),
    },
    Signal {
        name: Cow::Borrowed("phi_dot"),
        unit: Cow::Borrowed("rad/s"),
        source: SignalSource::State(2),
    },
    Signal {
        name: Cow::Borrowed("cart_position"),
        unit: Cow::Borrowed("m"),
        source: SignalSource::Integral(0),
    },
    Signal {
        name: Cow::Borrowed("cart_velocity"),
        unit: Cow::Borrowed("m/s"),
        source: SignalSource::State(0),
    },
    Signal {
        name: Cow::Borrowed("P_L"),
        unit: Cow::Borrowed("Pa"),
        source: SignalSource::State(3),
    },
];

static HYDRAULIC_STATES: [Label; 4] = [
    Label::new("cart_velocity", "m/s"),
    Label::new("phi", "rad"),
    Label::new("phi_dot", "rad/s"),
    Label::new("P_L", "Pa"),
];
static HYDRAULIC_INPUT: [Label; 1] = [Label::new("x_v", "m")];
static HYDRAULIC_OUTPUT: [Label; 1] = [Label::new("phi", "rad")];

impl Plant for HydraulicPendulum {
    fn name(&self) -> &str {
        "hydraulic-pendulum"
    }
    fn parameters(&self) -> &[ParamSpec] {
        &HYDRAULIC_PARAMS
    }
    fn order(&self) -> usize {
        4
    }
    /// Eq. 23 with the state x = [x1', φ, φ', P_L], u = x_v, y = φ.
    fn linearize(&self, p: &Params) -> StateSpace {
        use idx::*;
        let (m1, m2, i2, l, g, b) = (p[M1], p[M2], p[I2], p[L], p[G], p[B]);
        let (ap, vt, kq, cleak, kc, beta) = (p[AP], p[VT], p[KQ], p[CLEAK], p[KC], p[BETA]);
        let j = i2 + l * l * m2;
        let d = m1 * j + i2 * m2;
        let a1 = -b * j / d;
        let a2 = g * l * l * m2 * m2 / d;
        let a3 = ap * j / d;
        let a4 = -b * l * m2 / d;
        let a5 = g * l * m2 * (m1 + m2) / d;
        let a6 = l * m2 * ap / d;
        let a7 = -4.0 * ap * beta / vt;
        let a8 = -4.0 * (cleak + kc) * beta / vt;
        let b1 = 4.0 * kq * beta / vt;
        StateSpace {
            n_states: 4,
            n_inputs: 1,
            n_outputs: 1,
            a: vec![
                a1, a2, 0.0, a3, //
                0.0, 0.0, 1.0, 0.0, //
                a4, a5, 0.0, a6, //
                a7, 0.0, 0.0, a8,
            ],
            b: vec![0.0, 0.0, 0.0, b1],
            c: vec![0.0, 1.0, 0.0, 0.0],
            d: vec![0.0],
            states: Cow::Borrowed(&HYDRAULIC_STATES),
            inputs: Cow::Borrowed(&HYDRAULIC_INPUT),
            outputs: Cow::Borrowed(&HYDRAULIC_OUTPUT),
        }
    }
    /// Eqs. 17–19 linearized about upright, before solving for the accelerations:
    /// (m1 + m2) x1'' − m2 L φ'' = −b x1' + Ap P_L, J φ'' − m2 L x1'' = m2 L g φ
    /// (J = I2 + m2 L²), φ' = ω, and Vt P_L' = 4β (−Ap x1' − (Cleak + Kc) P_L + Kq x_v).
    /// Inverting E gives eq. 23 (checked by a test); det E = D · Vt > 0.
    fn descriptor_affine(&self, p: &[Affine]) -> Option<DescriptorModel> {
        use idx::*;
        if p.len() != HYDRAULIC_PARAMS.len() {
            return None;
        }
        let (m1, m2, i2, l, g, b) = (p[M1], p[M2], p[I2], p[L], p[G], p[B]);
        let (ap, vt, kq, cleak, kc, beta) = (p[AP], p[VT], p[KQ], p[CLEAK], p[KC], p[BETA]);
        let z = Affine::constant(0.0);
        let one = Affine::constant(1.0);
        let m2l = m2 * l;
        let j = i2 + m2 * l.sqr();
        let four_beta = beta * 4.0;
        Some(DescriptorModel {
            n: 4,
            e: vec![
                m1 + m2,
                z,
                -m2l,
                z, //
                z,
                one,
                z,
                z, //
                -m2l,
                z,
                j,
                z, //
                z,
                z,
                z,
                vt,
            ],
            f: vec![
                -b,
                z,
                z,
                ap, //
                z,
                z,
                one,
                z, //
                z,
                m2l * g,
                z,
                z, //
                -(four_beta * ap),
                z,
                z,
                -(four_beta * (cleak + kc)),
            ],
            g: vec![z, z, z, four_beta * kq],
            c: vec![z, one, z, z],
        })
    }
    fn signals(&self) -> &[Signal] {
        &HYDRAULIC_SIGNALS
    }
    fn nonlinear(&self) -> Option<&dyn NonlinearPlant> {
        Some(self)
    }
    /// The pendulum has fallen over when |φ| > π/2.
    fn limits(&self) -> Limits {
        Limits {
            input: None,
            state: Some(StateBound {
                index: 1,
                max: std::f64::consts::FRAC_PI_2,
            }),
        }
    }
    /// Section 4.2's T (docs/conventions.md), for r = 2 only: f1 = g6, f2 = G(g5 − g4),
    /// f3 = H g5, f4 = −g3, f5 = −(g2 + g5), f6 = −g1, with G = g L m2/(I2 + L² m2) and
    /// H = L m2/(I2 + L² m2).
    fn design_transform(&self, p: &Params, r: usize) -> Option<Vec<f64>> {
        if r != 2 || p.len() != HYDRAULIC_PARAMS.len() {
            return None;
        }
        let j = p[idx::I2] + p[idx::L] * p[idx::L] * p[idx::M2];
        let h = p[idx::L] * p[idx::M2] / j;
        let g = p[idx::G] * h;
        let mut t = vec![0.0; 49];
        let mut set = |r: usize, c: usize, v: f64| t[r * 7 + c] = v;
        set(0, 0, 1.0);
        set(1, 6, 1.0);
        set(2, 5, g);
        set(2, 4, -g);
        set(3, 5, h);
        set(4, 3, -1.0);
        set(5, 2, -1.0);
        set(5, 5, -1.0);
        set(6, 1, -1.0);
        Some(t)
    }
    fn default_gains(&self, r: usize) -> Option<Vec<f64>> {
        (r == 2).then(|| PAPER_GAINS.to_vec())
    }
}

impl NonlinearPlant for HydraulicPendulum {
    /// s = [x1, x1', θ, θ', P_L], θ measured from hanging (θ = π is upright).
    fn dim(&self) -> usize {
        5
    }
    /// Eqs. 17–19, solved for (x1'', θ'') from the 2×2 mass matrix.
    fn rhs(&self, p: &[f64], s: &[f64], u: f64, ds: &mut [f64]) {
        use idx::*;
        let (m1, m2, i2, l, g, b) = (p[M1], p[M2], p[I2], p[L], p[G], p[B]);
        let (ap, vt, kq, cleak, kc, beta) = (p[AP], p[VT], p[KQ], p[CLEAK], p[KC], p[BETA]);
        let (v, th, om, pl) = (s[1], s[2], s[3], s[4]);
        let (st, ct) = crate::core::numerics::trig::sin_cos(th);
        // [m1+m2, m2 L cosθ; m2 L cosθ, I2 + m2 L²] [x1''; θ''] = [Ap P_L − b x1' + m2 L θ'² sinθ; −m2 L g sinθ]
        let m11 = m1 + m2;
        let m12 = m2 * l * ct;
        let m22 = i2 + m2 * l * l;
        let r1 = ap * pl - b * v + m2 * l * om * om * st;
        let r2 = -m2 * l * g * st;
        let det = m11 * m22 - m12 * m12;
        ds[0] = v;
        ds[1] = (m22 * r1 - m12 * r2) / det;
        ds[2] = om;
        ds[3] = (m11 * r2 - m12 * r1) / det;
        ds[4] = 4.0 * beta / vt * (-ap * v - (cleak + kc) * pl + kq * u);
    }
    fn to_linear(&self, s: &[f64], x: &mut [f64]) {
        x[0] = s[1];
        x[1] = s[2] - std::f64::consts::PI;
        x[2] = s[3];
        x[3] = s[4];
    }
    fn lift_linear(&self, x: &[f64], s: &mut [f64]) {
        s[0] = 0.0;
        s[1] = x[0];
        s[2] = std::f64::consts::PI + x[1];
        s[3] = x[2];
        s[4] = x[3];
    }
    /// Only the accelerations (eq. 17's mass matrix and the θ terms) are nonlinear: x' = v,
    /// θ' = ω and the pressure equation are affine in the state and the spool input.
    fn nonlinear_rows(&self) -> Option<&'static [usize]> {
        Some(&[1, 3])
    }
    fn signal_values(&self, s: &[f64], out: &mut [f64]) {
        out[0] = s[2] - std::f64::consts::PI;
        out[1] = s[3];
        out[2] = s[0];
        out[3] = s[1];
        out[4] = s[4];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_p() -> Vec<f64> {
        vec![
            1.5, 0.2, 0.006, 0.3, 9.81, 65.0, 6.33e-4, 0.468, 1.02, 0.0, 1.65e-11, 689e6,
        ]
    }

    #[test]
    fn descriptor_form_inverts_to_eq_23() {
        // E⁻¹F and E⁻¹g at degenerate boxes equal A and b of `linearize`.
        let plant = HydraulicPendulum;
        let mut p = paper_p();
        for (l, m2, kq) in [(0.3, 0.2, 1.02), (0.17, 0.45, 1.6), (0.55, 0.1, 1.3)] {
            p[idx::L] = l;
            p[idx::M2] = m2;
            p[idx::KQ] = kq;
            let pa: Vec<Affine> = p.iter().map(|&x| Affine::constant(x)).collect();
            let d = plant.descriptor_affine(&pa).unwrap();
            let mid = |v: &[Affine]| v.iter().map(|x| x.range().mid()).collect::<Vec<_>>();
            let e = nalgebra::DMatrix::from_row_slice(4, 4, &mid(&d.e));
            let f = nalgebra::DMatrix::from_row_slice(4, 4, &mid(&d.f));
            let g = nalgebra::DVector::from_vec(mid(&d.g));
            let einv = e.try_inverse().unwrap();
            let a = &einv * f;
            let b = &einv * g;
            let lin = plant.linearize(&Params::new(p.clone()));
            for i in 0..4 {
                for k in 0..4 {
                    let x = lin.a(i, k);
                    assert!(
                        (a[(i, k)] - x).abs() <= 1e-12 * (1.0 + x.abs()),
                        "A[{i}{k}]"
                    );
                }
                assert!((b[i] - lin.b[i]).abs() <= 1e-12 * (1.0 + lin.b[i].abs()));
            }
        }
    }

    #[test]
    fn nonlinear_jacobian_matches_linear_model() {
        // Finite-difference Jacobian of the nonlinear model at upright equals A, b of eq. 23.
        let plant = HydraulicPendulum;
        let p = paper_p();
        let lin = plant.linearize(&Params::new(p.clone()));
        let nl = plant.nonlinear().unwrap();
        let mut s0 = [0.0; 5];
        nl.lift_linear(&[0.0; 4], &mut s0);
        for j in 0..5 {
            let mut sp = s0;
            let mut sm = s0;
            let h = 1e-6 * (1.0 + s0[j].abs()) * if j == 4 { 1e6 } else { 1.0 };
            sp[j] += h;
            sm[j] -= h;
            let (mut fp, mut fm) = ([0.0; 5], [0.0; 5]);
            nl.rhs(&p, &sp, 0.0, &mut fp);
            nl.rhs(&p, &sm, 0.0, &mut fm);
            // Linear state x = [x1', φ, φ', P_L] = s[1..5]; x1 itself does not enter.
            if j == 0 {
                for f in fp.iter().zip(fm.iter()).skip(1) {
                    assert!((f.0 - f.1).abs() < 1e-9);
                }
                continue;
            }
            for i in 1..5 {
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                let exact = lin.a(i - 1, j - 1);
                assert!(
                    (fd - exact).abs() <= 1e-5 * (1.0 + exact.abs()),
                    "d f{i}/d s{j}: {fd} vs {exact}"
                );
            }
        }
    }
}
