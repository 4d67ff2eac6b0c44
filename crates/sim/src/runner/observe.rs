//! The observe stage: at the step's time `t`, the compliant contact at the current state
//! (the wall's stiffness `k_e(t)` and its retreat fault applied), the weak-motor faults
//! switched, the F/T sensor's reading of the contact wrench, the sensor faults, and the last
//! valid reading held over bad ones ([`ReadingHold`]). Out: a [`Sensed`].
//!
//! The sensed force along each task axis is `f_i = −F·e_i` (compressive positive on the
//! constrained axis), `F` the world-frame force the controller sees.

use nalgebra::{Vector3, Vector6};

use super::state::WrenchColumns;
use super::watchdog::{BadReading, StopReason};
use super::wrench::WrenchPath;
use crate::arm::ArmSim;
use crate::contact::{ContactSample, ToolContact};
use crate::error::Result;
use crate::faults::{Fault, Reading, SensorFaults, wall_retreat};
use crate::scenario::LoadedScenario;
use crate::sensor::{FtSensor, wrench_about};

/// What the observe stage hands the control tick, the log and the watchdog.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensed {
    /// The environment stiffness `k_e(t)` the contact was evaluated with \[N/m\].
    pub wall_stiffness: f64,
    /// The force the controller sees \[N, world\]: the sensor's reading after its faults,
    /// or the last valid one held over a bad one (zero before any).
    pub force_world: Vector3<f64>,
    /// `f_i = −F·e_i` on the task axes \[N\].
    pub forces: [f64; 3],
    /// The true contact force on the tool \[N, world\].
    pub contact_force: Vector3<f64>,
    /// The ball centre \[m, world\].
    pub centre: Vector3<f64>,
    /// The deepest penetration \[m\].
    pub depth: f64,
    /// The sensor's reading before its faults: world axes, then sensor axes \[N, N·m\].
    pub wrench: [[f64; 6]; 2],
    /// The raw, compensated and true wrenches in the `[sensor] frame`.
    pub columns: WrenchColumns,
    /// The deepest contact's surface point \[m, world\] and the true normal there (unit, out
    /// of the wall); `None` out of contact.
    pub geometry: Option<(Vector3<f64>, Vector3<f64>)>,
    /// A bad reading held for longer than `watchdog.hold_bad_readings_for`: the run stops
    /// after this step's log.
    pub bad: Option<StopReason>,
}

/// The last valid F/T reading, held over missing or non-finite ones (zero-order hold), and
/// how long the readings have been bad.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReadingHold {
    last_good: Vector3<f64>,
    stale: f64,
}

impl ReadingHold {
    /// Passes one step's reading (after the sensor faults) at time `t` \[s\], step `dt`
    /// \[s\]: a finite value goes through and is remembered (the bad time reset); a missing
    /// or non-finite one is replaced by the last valid one and `dt` added to the bad time.
    /// Returns the force the controller sees and, once the bad time exceeds `limit` \[s\]
    /// (by more than 1e-12 s, the rounding of summed steps), the stop.
    pub fn pass(
        &mut self,
        reading: Reading,
        t: f64,
        dt: f64,
        limit: f64,
    ) -> (Vector3<f64>, Option<StopReason>) {
        match reading {
            Reading::Value(f) if f.iter().all(|v| v.is_finite()) => {
                self.last_good = f;
                self.stale = 0.0;
                (f, None)
            }
            bad => {
                self.stale += dt;
                let stop = (self.stale > limit + 1e-12).then_some(StopReason::BadReading {
                    reading: if matches!(bad, Reading::Missing) {
                        BadReading::Missing
                    } else {
                        BadReading::NonFinite
                    },
                    held_for: self.stale,
                    limit,
                    t,
                });
                (self.last_good, stop)
            }
        }
    }
}

/// A weak-motor fault: while it is active, the joint's motor is capped at `cap` \[N·m\]
/// instead of its URDF `effort`.
#[derive(Debug, Clone)]
pub(super) struct WeakMotor {
    pub(super) fault: Fault,
    pub(super) dof: usize,
    pub(super) cap: f64,
    pub(super) effort: f64,
    pub(super) on: bool,
}

/// The observe stage's parts: the contact model, the sensor, its faults and hold, the
/// weak motors, and the contact sample (a buffer reused every step).
#[derive(Clone)]
pub(super) struct Observer {
    pub(super) contact: ToolContact,
    pub(super) sensor: FtSensor,
    pub(super) sensor_faults: SensorFaults,
    pub(super) hold: ReadingHold,
    pub(super) weak: Vec<WeakMotor>,
    pub(super) sample: ContactSample,
    pub(super) wrench: WrenchPath,
}

impl Observer {
    /// The observation at `t` \[s\] (step `dt`) of `arm` in `loaded`'s world, the task axes
    /// `axes`. Fails where a weak motor's cap cannot be set.
    pub(super) fn observe(
        &mut self,
        arm: &mut ArmSim,
        loaded: &LoadedScenario,
        axes: &[Vector3<f64>; 3],
        t: f64,
        dt: f64,
    ) -> Result<Sensed> {
        let [ex, ey, ez] = *axes;
        let k_e = loaded.stiffness.at(t);
        // The wall retreats along the scenario's into_wall, whatever the task frame.
        let shift = loaded.axes[0].into_inner() * wall_retreat(&loaded.faults, t);
        self.contact
            .evaluate_shifted_into(arm, &[k_e], &shift, &mut self.sample);
        for w in self.weak.iter_mut() {
            let active = w.fault.active(t);
            if active != w.on {
                arm.set_motor_max_force(w.dof, if active { w.cap } else { w.effort })?;
                w.on = active;
            }
        }
        let sample = &self.sample;
        let sensor_pose = arm.body_pose(loaded.sensor_frame.body) * loaded.sensor_frame.pose;
        let origin = sensor_pose.translation.vector;
        let wrench = sample.contacts.iter().fold(Vector6::zeros(), |w, c| {
            w + wrench_about(&origin, &c.force, &c.contact.point.coords)
        });
        // A real wrist sensor also feels the payload's weight and inertia (opt-in).
        let body = loaded.sensor_frame.body;
        let felt = match self
            .wrench
            .payload_wrench(arm, &loaded.model, body, &sensor_pose, dt)
        {
            Some(p) => wrench + p,
            None => wrench,
        };
        let reading = self.sensor.measure(t, dt, &felt, &sensor_pose);
        let tool_pose = arm.body_pose(loaded.tool.body) * loaded.tool.pose;
        let (measured, columns) =
            self.wrench
                .compensate(&reading, &wrench, &sensor_pose, &tool_pose);
        // The controller never sees a missing or non-finite reading: the last valid one is
        // held for up to watchdog.hold_bad_readings_for, then the run stops.
        let hold_bad = loaded.scenario.watchdog.hold_bad_readings_for;
        let (f_world, bad) = self
            .hold
            .pass(self.sensor_faults.apply(t, measured), t, dt, hold_bad);
        Ok(Sensed {
            wall_stiffness: k_e,
            force_world: f_world,
            forces: [-f_world.dot(&ex), -f_world.dot(&ey), -f_world.dot(&ez)],
            contact_force: sample.force,
            centre: sample.center.coords,
            depth: sample.depth(),
            wrench: [reading.world.into(), reading.sensor.into()],
            columns,
            geometry: sample
                .contacts
                .iter()
                .max_by(|a, b| a.contact.depth.total_cmp(&b.contact.depth))
                .map(|c| {
                    (
                        c.contact.surface_point.coords,
                        c.contact.normal.into_inner(),
                    )
                }),
            bad,
        })
    }

    /// The physics stage's contact: queues this step's contact forces on the tool body.
    pub(super) fn apply_contact(&self, arm: &mut ArmSim) {
        self.contact.apply(arm, &self.sample);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_reading_is_replaced_by_the_last_valid_one_then_stops() {
        let mut hold = ReadingHold::default();
        let dt = 0.001;
        // Zero before any valid reading.
        let (f, stop) = hold.pass(Reading::Missing, 0.0, dt, 0.0025);
        assert_eq!((f, stop), (Vector3::zeros(), None));
        let good = Vector3::new(1.0, -2.0, 3.0);
        assert_eq!(
            hold.pass(Reading::Value(good), 0.001, dt, 0.0025),
            (good, None)
        );
        let nan = Vector3::new(f64::NAN, 0.0, 0.0);
        assert_eq!(
            hold.pass(Reading::Value(nan), 0.002, dt, 0.0025),
            (good, None)
        );
        assert_eq!(hold.pass(Reading::Missing, 0.003, dt, 0.0025), (good, None));
        // The third bad step in a row is 3 ms > 2.5 ms.
        let (f, stop) = hold.pass(Reading::Missing, 0.004, dt, 0.0025);
        assert_eq!(f, good);
        let Some(StopReason::BadReading {
            reading: BadReading::Missing,
            held_for,
            limit,
            t,
        }) = stop
        else {
            panic!("{stop:?}");
        };
        assert!((held_for - 0.003).abs() < 1e-15);
        assert_eq!((limit, t), (0.0025, 0.004));
        // A valid reading resets the bad time.
        let fresh = Vector3::new(0.5, 0.0, 0.0);
        assert_eq!(
            hold.pass(Reading::Value(fresh), 0.005, dt, 0.0025),
            (fresh, None)
        );
        assert_eq!(
            hold.pass(Reading::Missing, 0.006, dt, 0.0025),
            (fresh, None)
        );
    }

    #[test]
    fn a_zero_hold_stops_at_the_first_bad_reading_and_names_it() {
        let mut hold = ReadingHold::default();
        let inf = Vector3::new(0.0, f64::INFINITY, 0.0);
        let (_, stop) = hold.pass(Reading::Value(inf), 0.0, 0.001, 0.0);
        assert!(matches!(
            stop,
            Some(StopReason::BadReading {
                reading: BadReading::NonFinite,
                ..
            })
        ));
    }
}
