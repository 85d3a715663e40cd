//! Limits on the work a configuration or a flag may ask for, checked before anything is
//! allocated or computed. Each keeps one command within a few GB of memory and within minutes
//! on two cores; the README lists them with the reasons.

use crate::core::error::{HipsoError, Result};

/// Largest configuration file read, in bytes.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// Samples of one simulated response (horizon / dt + 1): about 72 bytes each, so at most
/// about 150 MB per trajectory.
pub const MAX_SIM_SAMPLES: f64 = 2e6;
/// Samples over all the runs of a Monte Carlo study or a comparison (runs × samples): a few
/// minutes of linear propagation.
pub const MAX_TOTAL_SAMPLES: f64 = 2e9;
/// Monte Carlo draws (each keeps its result, and `--json` lists every one).
pub const MAX_RUNS: usize = 100_000;
/// Points of the grid over Q (grid_levels ^ uncertain parameters): the paper mode runs one PSO
/// per point and then a grid × grid cross-evaluation.
pub const MAX_GRID_POINTS: usize = 10_000;
/// Random points of Q added to the grid (`design.samples`), each with its loop polynomials.
pub const MAX_SAMPLES: usize = 100_000;
/// Points of a stability box sampled by `regions` (`design.box_samples`).
pub const MAX_BOX_SAMPLES: usize = 1_000_000;
/// PSO particles and iterations, each.
pub const MAX_PSO_SIZE: usize = 100_000;
/// PSO particles × iterations (the app keeps every iteration's swarm).
pub const MAX_PSO_EVALUATIONS: usize = 10_000_000;
/// Exact ISE evaluations of one design (about 2 µs each): a few minutes on two cores.
pub const MAX_DESIGN_EVALUATIONS: f64 = 2e8;
/// Sub-boxes one certificate may examine.
pub const MAX_CERTIFY_BOXES: u64 = 10_000_000;
/// RK4 steps of one simulation (nonlinear, or linear with a saturated input), in the command
/// line and the app alike: a stiff loop needs a step of 0.5/ρ, and 5e7 steps take seconds to
/// tens of seconds (the paper's plant takes about 2e6 over 30 s at its stiffest corner).
pub const MAX_RK4_STEPS: f64 = 5e7;
/// Compass-search evaluations per figure of `margins --polish`.
pub const MAX_POLISH: usize = 100_000;
/// Frames of one `render` (`--frames`).
pub const MAX_FRAMES: usize = 9_999;
/// Variations of one comparison study.
pub const MAX_VARIATIONS: usize = 100;
/// Largest variation [%]: beyond it the draws leave any physical range.
pub const MAX_VARIATION: f64 = 10_000.0;
/// |initial angle| [deg]: the pendulum starts above the horizontal.
pub const MAX_INITIAL_ANGLE_DEG: f64 = 90.0;

/// Error unless `asked <= limit`, with a message that gives both.
pub fn check_count(field: &str, what: &str, asked: f64, limit: f64) -> Result<()> {
    if asked <= limit {
        Ok(())
    } else {
        Err(HipsoError::invalid(
            field,
            format!(
                "asks for {} {what}, the limit is {} (see the README, \"Limits\")",
                short_num(asked),
                short_num(limit)
            ),
        ))
    }
}

/// Samples of a response over `horizon` at step `dt` (infinite when it does not fit a float).
pub fn sim_samples(horizon: f64, dt: f64) -> f64 {
    let n = horizon / dt + 1.0;
    if n.is_finite() {
        n.floor()
    } else {
        f64::INFINITY
    }
}

/// A number for a message: plain when short, in scientific notation otherwise, so that 1e308
/// does not print 309 digits.
pub fn short_num(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || (1e-4..1e9).contains(&a) {
        let s = format!("{x}");
        if s.len() <= 16 { s } else { format!("{x:.6e}") }
    } else if !x.is_finite() {
        format!("{x}")
    } else {
        let s = format!("{x:e}");
        if s.len() <= 16 { s } else { format!("{x:.6e}") }
    }
}

/// Text from the input, cut to about 60 characters for a message.
pub fn short_text(s: &str) -> String {
    const MAX: usize = 60;
    let one: String = s
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    if one.chars().count() <= MAX {
        one
    } else {
        let cut: String = one.chars().take(MAX - 1).collect();
        format!("{cut}… ({} characters)", s.chars().count())
    }
}

/// Names for a message (`a, b, c`): each cut to about 30 characters, and the list to about
/// 200, the rest counted ("… and 12 more"), so that a hostile name never floods a message.
pub fn short_list<S: AsRef<str>>(items: &[S]) -> String {
    const ITEM: usize = 30;
    const TOTAL: usize = 200;
    let mut out = String::new();
    for (i, item) in items.iter().enumerate() {
        let one: String = item
            .as_ref()
            .chars()
            .map(|c| if c.is_control() { ' ' } else { c })
            .collect();
        let one = if one.chars().count() <= ITEM {
            one
        } else {
            let cut: String = one.chars().take(ITEM - 1).collect();
            format!("{cut}…")
        };
        if i > 0 && out.chars().count() + one.chars().count() + 2 > TOTAL {
            out.push_str(&format!(", … and {} more", items.len() - i));
            break;
        }
        if i > 0 {
            out.push_str(", ");
        }
        out.push_str(&one);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_are_short() {
        assert_eq!(short_list(&["a", "b"]), "a, b");
        let long = vec!["y".repeat(5000); 3];
        assert!(short_list(&long).chars().count() < 120);
        let many: Vec<String> = (0..1000).map(|i| format!("name{i}")).collect();
        let s = short_list(&many);
        assert!(s.chars().count() < 230 && s.ends_with("more"), "{s}");
        assert_eq!(short_list(&["a\nb"]), "a b");
    }

    #[test]
    fn numbers_and_text_are_short() {
        assert_eq!(short_num(1e308), "1e308");
        assert_eq!(short_num(0.02), "0.02");
        assert_eq!(short_num(-0.0), "-0");
        assert!(short_num(1.0 / 3.0).len() <= 16);
        assert!(short_text(&"x".repeat(10_000_000)).len() < 100);
        assert_eq!(short_text("a\nb"), "a b");
    }
}
