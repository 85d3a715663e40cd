//! Scenarios: partial configurations built into the binary (`assets/scenarios/*.toml`), laid
//! over the paper's as any user file is. Each shows something about robustness: the paper's
//! own box, a pendulum whose geometry is uncertain too, and an actuator far outside the
//! paper's range.

use crate::core::config::Config;
use crate::core::error::Result;

pub struct Scenario {
    pub id: &'static str,
    pub title: &'static str,
    /// One line for the dropdown's tooltip.
    pub summary: &'static str,
    pub toml: &'static str,
}

pub const SCENARIOS: [Scenario; 3] = [
    Scenario {
        id: "paper",
        title: "the paper's Q",
        summary: "Kq, Cleak, Kc and beta uncertain as in Section 6; the paper's gains are robust here",
        toml: include_str!("../../assets/scenarios/paper.toml"),
    },
    Scenario {
        id: "pendulum-uncertain",
        title: "pendulum geometry and mass uncertain",
        summary: "L and m2 uncertain too: the paper's gains lose robust stability",
        toml: include_str!("../../assets/scenarios/pendulum-uncertain.toml"),
    },
    Scenario {
        id: "actuator-far",
        title: "actuator far outside the paper's range",
        summary: "a soft, leaky servo valve: the paper's gains are unstable in part of Q",
        toml: include_str!("../../assets/scenarios/actuator-far.toml"),
    },
];

impl Scenario {
    /// The paper's configuration with this scenario laid over it.
    pub fn config(&self) -> Result<Config> {
        Config::from_toml_str(self.toml, &format!("scenario {}", self.id))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_scenario_is_a_valid_configuration() {
        for s in &SCENARIOS {
            let c = s.config().unwrap_or_else(|e| panic!("{}: {e}", s.id));
            assert!(!c.uncertainty.is_empty(), "{}", s.id);
        }
        let paper = SCENARIOS[0].config().expect("paper");
        assert_eq!(paper.uncertainty, Config::paper().uncertainty);
    }
}
