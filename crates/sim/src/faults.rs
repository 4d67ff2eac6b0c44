//! Injected faults: what goes wrong with the F/T sensor, a motor or the wall, and when.
//!
//! A scenario lists them under `[[faults]]`, each with a `kind`, a `start` \[s\] and a
//! `duration` \[s\] (the fault acts on `start ≤ t < start + duration`):
//!
//! ```toml
//! [[faults]]
//! kind = "sensor-dropout"      # no new reading: the last valid one is held (see below)
//! start = 3.0
//! duration = 0.05
//! [[faults]]
//! kind = "sensor-nan"          # the reading is NaN ("sensor-infinite": +∞)
//! [[faults]]
//! kind = "sensor-stuck"        # the reading freezes at its value at `start`
//! [[faults]]
//! kind = "sensor-bias"         # a force bias step, world frame [N]
//! bias = [-2.0, 0.0, 0.0]
//! [[faults]]
//! kind = "sensor-saturation"   # each force component clamped to ±limit [N]
//! limit = 40.0
//! [[faults]]
//! kind = "weak-motor"          # the joint's motor torque capped lower [N·m or N]
//! joint = "elbow"
//! max_torque = 20.0
//! [[faults]]
//! kind = "wall-retreat"        # the wall moves away along into_wall by `distance` [m],
//! distance = 0.01              # then comes back at start + duration
//! ```
//!
//! The controller never consumes a non-finite or missing reading: the runner holds the last
//! valid reading for up to `watchdog.hold_bad_readings_for` seconds (default 0.05), then stops
//! the run cleanly (`complete = false`, the reason names the fault). With 0 the first bad
//! reading stops it.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// One injected fault.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fault {
    /// What goes wrong.
    pub kind: FaultKind,
    /// When it starts \[s\].
    pub start: f64,
    /// How long it lasts \[s\].
    pub duration: f64,
}

/// A `[[faults]]` entry as written: the kind's name and every parameter any kind takes;
/// [`FaultSpec::resolve`] checks that exactly the kind's own are given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// `sensor-dropout`, `sensor-nan`, `sensor-infinite`, `sensor-stuck`, `sensor-bias`,
    /// `sensor-saturation`, `weak-motor` or `wall-retreat`.
    pub kind: String,
    /// When it starts \[s\].
    pub start: f64,
    /// How long it lasts \[s\].
    pub duration: f64,
    /// `sensor-bias`: the bias \[N, world\].
    pub bias: Option<[f64; 3]>,
    /// `sensor-saturation`: the limit \[N\].
    pub limit: Option<f64>,
    /// `weak-motor`: the joint.
    pub joint: Option<String>,
    /// `weak-motor`: the cap \[N·m or N\].
    pub max_torque: Option<f64>,
    /// `wall-retreat`: how far \[m\].
    pub distance: Option<f64>,
}

impl FaultSpec {
    /// The fault, or the offending key and what is wrong.
    pub fn resolve(&self) -> Result<Fault, (&'static str, String)> {
        let given = [
            ("bias", self.bias.is_some()),
            ("limit", self.limit.is_some()),
            ("joint", self.joint.is_some()),
            ("max_torque", self.max_torque.is_some()),
            ("distance", self.distance.is_some()),
        ];
        let need = |keys: &[&'static str]| -> Result<(), (&'static str, String)> {
            for (k, set) in given {
                if set && !keys.contains(&k) {
                    return Err((k, format!("does not apply to kind '{}'", self.kind)));
                }
                if !set && keys.contains(&k) {
                    return Err((k, format!("is required by kind '{}'", self.kind)));
                }
            }
            Ok(())
        };
        let kind = match self.kind.as_str() {
            "sensor-dropout" => need(&[]).map(|_| FaultKind::SensorDropout),
            "sensor-nan" => need(&[]).map(|_| FaultKind::SensorNan),
            "sensor-infinite" => need(&[]).map(|_| FaultKind::SensorInfinite),
            "sensor-stuck" => need(&[]).map(|_| FaultKind::SensorStuck),
            "sensor-bias" => need(&["bias"]).map(|_| FaultKind::SensorBias {
                bias: self.bias.unwrap_or_default(),
            }),
            "sensor-saturation" => need(&["limit"]).map(|_| FaultKind::SensorSaturation {
                limit: self.limit.unwrap_or_default(),
            }),
            "weak-motor" => need(&["joint", "max_torque"]).map(|_| FaultKind::WeakMotor {
                joint: self.joint.clone().unwrap_or_default(),
                max_torque: self.max_torque.unwrap_or_default(),
            }),
            "wall-retreat" => need(&["distance"]).map(|_| FaultKind::WallRetreat {
                distance: self.distance.unwrap_or_default(),
            }),
            other => Err((
                "kind",
                format!(
                    "unknown fault '{other}' (known: sensor-dropout, sensor-nan, sensor-infinite, sensor-stuck, sensor-bias, sensor-saturation, weak-motor, wall-retreat)"
                ),
            )),
        }?;
        let fault = Fault {
            kind,
            start: self.start,
            duration: self.duration,
        };
        fault.validate()?;
        Ok(fault)
    }
}

/// The kinds of fault.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum FaultKind {
    /// The sensor delivers no new reading.
    SensorDropout,
    /// The reading is NaN.
    SensorNan,
    /// The reading is +∞.
    SensorInfinite,
    /// The reading freezes at its value when the fault starts.
    SensorStuck,
    /// A force bias step \[N, world frame\].
    SensorBias {
        /// The bias added to the measured force.
        bias: [f64; 3],
    },
    /// Each force component clamped to `±limit` \[N\].
    SensorSaturation {
        /// The saturation limit.
        limit: f64,
    },
    /// A joint's motor torque (force, for a prismatic joint) capped at `max_torque`.
    WeakMotor {
        /// The joint, by its URDF name.
        joint: String,
        /// The cap \[N·m or N\], ≥ 0.
        max_torque: f64,
    },
    /// The wall moves away along `into_wall` by `distance` \[m\] and comes back.
    WallRetreat {
        /// How far \[m\], ≥ 0.
        distance: f64,
    },
}

impl Fault {
    /// Whether the fault acts at `t`.
    pub fn active(&self, t: f64) -> bool {
        t >= self.start && t < self.start + self.duration
    }

    /// Checks the values; `Err` names the offending key.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let finite_nn = |name: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err((name, format!("must be finite and >= 0, got {v}")))
            }
        };
        finite_nn("start", self.start)?;
        finite_nn("duration", self.duration)?;
        match &self.kind {
            FaultKind::SensorBias { bias } if !bias.iter().all(|b| b.is_finite()) => {
                return Err(("bias", format!("must be finite, got {bias:?}")));
            }
            FaultKind::SensorSaturation { limit } => finite_nn("limit", *limit)?,
            FaultKind::WeakMotor { max_torque, .. } => finite_nn("max_torque", *max_torque)?,
            FaultKind::WallRetreat { distance } => finite_nn("distance", *distance)?,
            _ => {}
        }
        Ok(())
    }
}

/// What the sensor faults leave of a force reading at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reading {
    /// A reading (possibly biased, clamped or frozen; possibly non-finite).
    Value(Vector3<f64>),
    /// No new reading this step.
    Missing,
}

/// The sensor faults of a run, with the state a stuck reading needs.
#[derive(Debug, Clone, Default)]
pub struct SensorFaults {
    faults: Vec<Fault>,
    stuck: Vec<Option<Vector3<f64>>>,
}

impl SensorFaults {
    /// The sensor faults among `faults`.
    pub fn new(faults: &[Fault]) -> Self {
        let faults: Vec<Fault> = faults
            .iter()
            .filter(|f| {
                !matches!(
                    f.kind,
                    FaultKind::WeakMotor { .. } | FaultKind::WallRetreat { .. }
                )
            })
            .cloned()
            .collect();
        Self {
            stuck: vec![None; faults.len()],
            faults,
        }
    }

    /// Applies the faults active at `t` to the measured force `f`, in the order listed.
    pub fn apply(&mut self, t: f64, f: Vector3<f64>) -> Reading {
        let mut f = f;
        for (fault, stuck) in self.faults.iter().zip(self.stuck.iter_mut()) {
            if !fault.active(t) {
                *stuck = None;
                continue;
            }
            match &fault.kind {
                FaultKind::SensorDropout => return Reading::Missing,
                FaultKind::SensorNan => f = Vector3::repeat(f64::NAN),
                FaultKind::SensorInfinite => f = Vector3::repeat(f64::INFINITY),
                FaultKind::SensorStuck => f = *stuck.get_or_insert(f),
                FaultKind::SensorBias { bias } => f += Vector3::from(*bias),
                FaultKind::SensorSaturation { limit } => f = f.map(|v| v.clamp(-limit, *limit)),
                FaultKind::WeakMotor { .. } | FaultKind::WallRetreat { .. } => {}
            }
        }
        Reading::Value(f)
    }
}

/// How far the wall has retreated at `t` \[m\]: the sum of the active retreats.
pub fn wall_retreat(faults: &[Fault], t: f64) -> f64 {
    faults
        .iter()
        .filter(|f| f.active(t))
        .map(|f| match f.kind {
            FaultKind::WallRetreat { distance } => distance,
            _ => 0.0,
        })
        .sum()
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact: the retreats are sums of the same literals
mod tests {
    use super::*;

    fn fault(kind: FaultKind, start: f64, duration: f64) -> Fault {
        Fault {
            kind,
            start,
            duration,
        }
    }

    #[test]
    fn a_fault_acts_on_its_half_open_window() {
        let f = fault(FaultKind::SensorDropout, 1.0, 0.5);
        assert!(!f.active(0.999));
        assert!(f.active(1.0));
        assert!(f.active(1.499));
        assert!(!f.active(1.5));
    }

    #[test]
    fn sensor_faults_apply_in_order_and_stuck_freezes_at_onset() {
        let mut faults = SensorFaults::new(&[
            fault(FaultKind::SensorStuck, 1.0, 1.0),
            fault(
                FaultKind::SensorBias {
                    bias: [1.0, 0.0, 0.0],
                },
                0.0,
                10.0,
            ),
            fault(FaultKind::SensorSaturation { limit: 3.0 }, 0.0, 10.0),
            // Not sensor faults: ignored here.
            fault(FaultKind::WallRetreat { distance: 0.1 }, 0.0, 10.0),
        ]);
        let f = |x: f64| Vector3::new(x, -5.0, 0.5);
        // Bias, then saturation at ±3.
        assert_eq!(
            faults.apply(0.0, f(0.5)),
            Reading::Value(Vector3::new(1.5, -3.0, 0.5))
        );
        // Stuck from t = 1 at the raw value then, before the bias and clamp.
        assert_eq!(
            faults.apply(1.0, f(1.0)),
            Reading::Value(Vector3::new(2.0, -3.0, 0.5))
        );
        assert_eq!(
            faults.apply(1.5, f(9.0)),
            Reading::Value(Vector3::new(2.0, -3.0, 0.5))
        );
        // Released: live again.
        assert_eq!(
            faults.apply(2.0, f(0.0)),
            Reading::Value(Vector3::new(1.0, -3.0, 0.5))
        );
    }

    #[test]
    fn dropout_and_non_finite_readings() {
        let mut faults = SensorFaults::new(&[
            fault(FaultKind::SensorDropout, 0.0, 1.0),
            fault(FaultKind::SensorNan, 1.0, 1.0),
        ]);
        assert_eq!(faults.apply(0.5, Vector3::zeros()), Reading::Missing);
        match faults.apply(1.5, Vector3::zeros()) {
            Reading::Value(v) => assert!(v.iter().all(|c| c.is_nan())),
            Reading::Missing => panic!("a NaN fault gives a reading"),
        }
    }

    #[test]
    fn wall_retreats_add_up_while_active() {
        let faults = [
            fault(FaultKind::WallRetreat { distance: 0.01 }, 1.0, 2.0),
            fault(FaultKind::WallRetreat { distance: 0.02 }, 2.0, 2.0),
            fault(FaultKind::SensorDropout, 0.0, 10.0),
        ];
        assert_eq!(wall_retreat(&faults, 0.5), 0.0);
        assert_eq!(wall_retreat(&faults, 1.5), 0.01);
        assert_eq!(wall_retreat(&faults, 2.5), 0.01 + 0.02);
        assert_eq!(wall_retreat(&faults, 3.5), 0.02);
    }

    #[test]
    fn validate_names_the_bad_key() {
        let bad = fault(FaultKind::SensorSaturation { limit: -1.0 }, 0.0, 1.0);
        assert_eq!(bad.validate().expect_err("must fail").0, "limit");
        let bad = fault(FaultKind::SensorDropout, f64::NAN, 1.0);
        assert_eq!(bad.validate().expect_err("must fail").0, "start");
    }
}
