//! The environment stiffness in time, `k_e(t)`: constant, steps and linear ramps. One type
//! for the contact model of the simulation (which reads [`StiffnessProfile::at`] every step)
//! and for the 1-D reference model ([`crate::reference`], steps only); in scenario files it is
//! `wall.stiffness = { initial = 2e4, changes = [{ time = 5.0, value = 1e4, ramp = 0.0 }] }`.

use serde::{Deserialize, Serialize};

use crate::error::{ControlError, Result};

/// A change of the environment stiffness: from `time`, ramping linearly over `ramp` seconds
/// (0: a step) to `value`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StiffnessChange {
    /// Start of the change \[s\].
    pub time: f64,
    /// The stiffness reached \[N/m\].
    pub value: f64,
    /// Duration of the linear ramp \[s\]; 0 (the default) for a step.
    #[serde(default)]
    pub ramp: f64,
}

/// The environment stiffness in time, `k_e(t)`: constant, steps and ramps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StiffnessProfile {
    /// Stiffness before the first change \[N/m\].
    pub initial: f64,
    /// Changes, in time order, not overlapping.
    #[serde(default)]
    pub changes: Vec<StiffnessChange>,
}

impl StiffnessProfile {
    /// A constant stiffness.
    pub fn constant(value: f64) -> Self {
        Self {
            initial: value,
            changes: Vec::new(),
        }
    }

    /// Checks values (finite, > 0), times (finite, increasing) and ramps (≥ 0, not overlapping
    /// the next change); the error names the offending change.
    pub fn validate(&self) -> Result<()> {
        if !(self.initial.is_finite() && self.initial > 0.0) {
            return Err(ControlError::Profile(format!(
                "initial stiffness {} must be finite and > 0",
                self.initial
            )));
        }
        let mut free_from = f64::NEG_INFINITY;
        for (i, c) in self.changes.iter().enumerate() {
            if !(c.value.is_finite() && c.value > 0.0) {
                return Err(ControlError::Profile(format!(
                    "change {}: value {} must be finite and > 0",
                    i + 1,
                    c.value
                )));
            }
            if !(c.ramp.is_finite() && c.ramp >= 0.0 && c.time.is_finite()) {
                return Err(ControlError::Profile(format!(
                    "change {}: time and ramp must be finite, ramp >= 0",
                    i + 1
                )));
            }
            if c.time < free_from {
                return Err(ControlError::Profile(format!(
                    "change {} starts at {} s, before the previous one ends",
                    i + 1,
                    c.time
                )));
            }
            free_from = c.time + c.ramp;
        }
        Ok(())
    }

    /// `k_e(t)`; a step takes effect at its own time.
    pub fn at(&self, t: f64) -> f64 {
        let mut value = self.initial;
        for c in &self.changes {
            if t < c.time {
                break;
            }
            if c.ramp > 0.0 && t < c.time + c.ramp {
                return value + (c.value - value) * (t - c.time) / c.ramp;
            }
            value = c.value;
        }
        value
    }

    /// The times at which the stiffness starts changing.
    pub fn change_times(&self) -> Vec<f64> {
        self.changes.iter().map(|c| c.time).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stiffness_profiles_steps_and_ramps() {
        let p = StiffnessProfile {
            initial: 2e4,
            changes: vec![
                StiffnessChange {
                    time: 5.0,
                    value: 1e4,
                    ramp: 0.0,
                },
                StiffnessChange {
                    time: 6.0,
                    value: 3e4,
                    ramp: 2.0,
                },
            ],
        };
        p.validate().expect("valid");
        assert_eq!(p.at(4.999).to_bits(), 2e4_f64.to_bits());
        assert_eq!(
            p.at(5.0).to_bits(),
            1e4_f64.to_bits(),
            "a step takes effect at its own time"
        );
        assert!((p.at(7.0) - 2e4).abs() <= 1e-9, "half-way up the ramp");
        assert_eq!(p.at(9.0).to_bits(), 3e4_f64.to_bits());
        let bad = StiffnessProfile {
            initial: 1e4,
            changes: vec![StiffnessChange {
                time: 1.0,
                value: -5.0,
                ramp: 0.0,
            }],
        };
        assert!(
            bad.validate()
                .expect_err("negative")
                .to_string()
                .contains("change 1")
        );
    }
}
