//! The control stage: at every control tick, the controller's measurements are built from
//! the observation ([`measurements`]) and the controller updated ([`tick`]); its command is
//! held between ticks as a first-order hold ([`HeldCommand`]), or replaced by a caller's
//! offsets ([`HeldCommand::set_override`]). The latencies are delay lines of control ticks
//! ([`DelayLine`]): the reading the controller sees at tick k is the one taken at tick k−N
//! (`[sensor] latency`), and the command it computes there is in force from tick k+M
//! (`[robot] command_latency`), its first-order hold shifted by M periods.

use std::collections::VecDeque;

use forcetrack_control::error::ControlError;
use forcetrack_control::{AxisCommand, AxisMeasurement, ImpedanceController};
use nalgebra::Vector3;

/// The command in force: the controller's last output `(x_dc, ẋ_dc)` on the three task axes,
/// and the time `tick_end` \[s\] it is the state at (the end of its control period).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HeldCommand {
    /// The command on (x, y, z).
    pub command: [AxisCommand; 3],
    /// The time at which `command`'s offsets hold \[s\].
    pub tick_end: f64,
}

impl HeldCommand {
    /// The offsets `x_dc(τ)` in force at `tau` \[s\], the first-order hold of the command:
    /// `x_dc(τ) = x_dc,k+1 + ẋ_dc,k+1·(τ − t_k+1)` \[m\].
    pub fn held(&self, tau: f64) -> [f64; 3] {
        self.command
            .map(|c| c.offset + c.offset_rate * (tau - self.tick_end))
    }

    /// A caller's offsets `offset` \[m\] from `t` \[s\] on, held constant (zero rate, no
    /// stiffness); the force axis's error `force_error` \[N\] kept for the log.
    pub fn set_override(&mut self, offset: [f64; 3], force_error: f64, t: f64) {
        self.command = offset.map(|offset| AxisCommand {
            offset,
            ..AxisCommand::default()
        });
        self.command[0].force_error = force_error;
        self.tick_end = t;
    }
}

/// A delay of `n` control ticks: the value passed in at tick k comes out at tick k+n. Until
/// `n` values have gone in, the first one comes out (the line starts filled with it). No
/// allocation after [`new`](Self::new); `n = 0` passes every value straight through.
#[derive(Debug, Clone, PartialEq)]
pub struct DelayLine<T> {
    line: VecDeque<T>,
    n: usize,
}

impl<T: Clone> DelayLine<T> {
    /// An empty line of `n` ticks.
    pub fn new(n: usize) -> Self {
        Self {
            line: VecDeque::with_capacity(n + 1),
            n,
        }
    }

    /// The tick's `value` in; out, the one passed in `n` ticks earlier.
    pub fn pass(&mut self, value: T) -> T {
        if self.n == 0 {
            return value;
        }
        if self.line.is_empty() {
            self.fill(&value);
        }
        // The line holds n ≥ 1 values here: the fallback is never taken.
        let out = self.line.pop_front().unwrap_or_else(|| value.clone());
        self.line.push_back(value);
        out
    }

    /// Every value in the line replaced by `value` (what the next `n` ticks give out).
    pub fn fill(&mut self, value: &T) {
        self.line.clear();
        self.line.extend(std::iter::repeat_n(value.clone(), self.n));
    }
}

/// What the controller's measurements are built from, at a tick at `t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasurementInputs {
    /// The task axes `e_x` (into the wall), `e_y` (the motion), `e_z` (unit, world).
    pub axes: [Vector3<f64>; 3],
    /// The sensed force the controller sees \[N, world\].
    pub force_world: Vector3<f64>,
    /// `f_i = −F·e_i` on the task axes \[N\].
    pub forces: [f64; 3],
    /// The desired force `f_d` \[N\].
    pub desired_force: f64,
    /// The desired tip position `X_d(t)` \[m, world\].
    pub desired: Vector3<f64>,
    /// The ball centre (the arm's state, joint encoders through forward kinematics) \[m,
    /// world\].
    pub centre: Vector3<f64>,
    /// The ball's radius \[m\].
    pub radius: f64,
    /// The desired motion's speed along `e_y` at `t` \[m/s\].
    pub motion_speed: f64,
    /// The held command's offset rates `ẋ_dc` on the task axes \[m/s\].
    pub offset_rates: [f64; 3],
}

/// The controller's measurements on the three task axes. The force axis also carries what
/// the wall estimators read: the tip position along it `(c + r·e_x)·e_x` (the arm's state),
/// and, across it, the sensed force `F_t = F − (F·e_x)·e_x` and the commanded tool velocity
/// `v_t = v − (v·e_x)·e_x` with `v = e_y·(v_y − ẋ_dc,y) − e_z·ẋ_dc,z`: the desired motion's
/// less the motion axes' filter rates (the arm's instantaneous velocity carries the joints'
/// vibration at the control rate, which a 2 ms sample aliases into a bias). The tangential
/// power is `F_t·v_t`, the speed `|v_t|`, the force `|F_t|`. The motion axes get their force
/// only.
pub fn measurements(m: &MeasurementInputs) -> [AxisMeasurement; 3] {
    let [ex, ey, ez] = m.axes;
    let f_world = m.force_world;
    let v = ey * (m.motion_speed - m.offset_rates[1]) - ez * m.offset_rates[2];
    let v_t = v - ex * v.dot(&ex);
    let f_t = f_world - ex * f_world.dot(&ex);
    [
        AxisMeasurement {
            force: m.forces[0],
            desired_force: m.desired_force,
            desired_position: m.desired.dot(&ex),
            position: (m.centre + ex * m.radius).dot(&ex),
            tangential_power: f_t.dot(&v_t),
            tangential_speed: v_t.norm(),
            tangential_force: f_t.norm(),
        },
        AxisMeasurement {
            force: m.forces[1],
            ..AxisMeasurement::default()
        },
        AxisMeasurement {
            force: m.forces[2],
            ..AxisMeasurement::default()
        },
    ]
}

/// One control tick at `t` \[s\]: the controller updated with `measurements` over `period`
/// \[s\]; its command, the state at `t + period`, held from now on. On an error the command
/// in force stays.
///
/// With a command latency the command computed now goes into `line` and the one computed
/// M ticks ago comes out, re-timed to this period (`tick_end = t + period`): the hold is the
/// undelayed one shifted by M periods.
pub fn tick(
    controller: &mut ImpedanceController,
    (held, line): (&mut HeldCommand, &mut DelayLine<[AxisCommand; 3]>),
    measurements: &[AxisMeasurement; 3],
    t: f64,
    period: f64,
) -> Result<(), ControlError> {
    held.command = line.pass(controller.update(measurements, period)?);
    held.tick_end = t + period;
    Ok(())
}

#[cfg(test)]
// Exact comparisons: the values compared are copied through, not computed.
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;

    fn axes() -> [Vector3<f64>; 3] {
        [Vector3::x(), Vector3::y(), Vector3::z()]
    }

    #[test]
    fn the_hold_is_first_order_from_the_tick_end() {
        let axis = |offset, offset_rate| AxisCommand {
            offset,
            offset_rate,
            ..AxisCommand::default()
        };
        let held = HeldCommand {
            command: [axis(0.01, -0.5), axis(0.002, 0.0), axis(0.0, 0.0)],
            tick_end: 1.0,
        };
        let at = held.held(1.004);
        assert!((at[0] - (0.01 - 0.5 * 0.004)).abs() < 1e-15);
        assert_eq!(at[1], 0.002);
        assert_eq!(at[2], 0.0);
        assert_eq!(held.held(1.0), [0.01, 0.002, 0.0]);
    }

    #[test]
    fn an_override_is_held_constant_without_stiffness() {
        let mut held = HeldCommand {
            command: [AxisCommand {
                offset_rate: 3.0,
                stiffness: Some(100.0),
                ..AxisCommand::default()
            }; 3],
            tick_end: 0.0,
        };
        held.set_override([0.1, 0.2, 0.3], 1.5, 2.0);
        assert_eq!(held.held(7.0), [0.1, 0.2, 0.3]);
        assert_eq!(held.command[0].force_error, 1.5);
        assert_eq!(held.command[0].stiffness, None);
        assert_eq!(held.tick_end, 2.0);
    }

    #[test]
    fn the_tangential_power_and_speed_of_a_known_motion_and_force() {
        // Motion 0.1 m/s along y less the y filter rate 0.02, z rate 0.03: v = (0, 0.08,
        // −0.03). Force (−10, 2, 1) N: across x, F_t = (0, 2, 1).
        let m = measurements(&MeasurementInputs {
            axes: axes(),
            force_world: Vector3::new(-10.0, 2.0, 1.0),
            forces: [10.0, -2.0, -1.0],
            desired_force: 12.0,
            desired: Vector3::new(0.4, 0.1, 0.5),
            centre: Vector3::new(0.39, 0.1, 0.5),
            radius: 0.02,
            motion_speed: 0.1,
            offset_rates: [5.0, 0.02, 0.03],
        });
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(m[0].tangential_power, 2.0 * 0.08 - 0.03));
        assert!(close(
            m[0].tangential_speed,
            (0.08_f64.powi(2) + 0.03_f64.powi(2)).sqrt()
        ));
        assert!(close(m[0].tangential_force, 5.0_f64.sqrt()));
        assert!(close(m[0].position, 0.41));
        assert_eq!(m[0].desired_position, 0.4);
        assert_eq!((m[0].force, m[0].desired_force), (10.0, 12.0));
        assert_eq!(m[1].force, -2.0);
        assert_eq!(m[2].force, -1.0);
        assert_eq!(m[1].tangential_speed, 0.0);
    }

    #[test]
    fn the_force_axis_rate_does_not_enter_the_tangential_velocity() {
        let base = MeasurementInputs {
            axes: axes(),
            force_world: Vector3::new(0.0, 1.0, 0.0),
            forces: [0.0, -1.0, 0.0],
            desired_force: 0.0,
            desired: Vector3::zeros(),
            centre: Vector3::zeros(),
            radius: 0.0,
            motion_speed: 0.2,
            offset_rates: [0.0; 3],
        };
        let a = measurements(&base);
        let b = measurements(&MeasurementInputs {
            offset_rates: [9.0, 0.0, 0.0],
            ..base
        });
        assert_eq!(a, b);
        assert!((a[0].tangential_power - 0.2).abs() < 1e-15);
    }
}
