//! The observe stage's wrench path: the payload's wrench added to the environment's (what a
//! real wrist sensor feels), the compensation the controller applies to the reading, and the
//! wrenches expressed in the `[sensor] frame`.
//!
//! **The payload's motion.** The body's angular velocity, angular acceleration and
//! acceleration come from the forward recursion of rigid-body kinematics
//! ([`RobotModel::body_motions_into`]) at the step's state (Rapier's body poses and joint
//! velocities `q̇(t)`), with the joint accelerations the backward difference
//! `q̈ = (q̇(t) − q̇(t − dt))/dt`. Rapier integrates the multibody semi-implicitly
//! (`q̇ ← q̇ + dt·q̈`, then `q ← q + dt·q̇`), so this difference is exactly the acceleration it
//! applied over the last step; the velocity products (centripetal, Coriolis, gyroscopic) are
//! evaluated exactly from `q̇(t)`. A constant joint rate thus gives the closed form to
//! round-off; a changing one is the step's mean acceleration, `O(dt)` from the instant's.
//! Before the first step `q̇(t − dt)` is the start's (at rest).

use nalgebra::{Isometry3, Rotation3, Vector3, Vector6};

use super::state::WrenchColumns;
use crate::arm::ArmSim;
use crate::error::Result;
use crate::model::{RigidMotion, RobotModel};
use crate::payload::{Cell, Identification, Payload, identify_on_cell};
use crate::scenario::LoadedScenario;
use crate::sensor::{Compensation, FtSensor, Reading, WrenchFrame};

/// The wrench path's state: the payload, the compensation (with the identified payload), the
/// frame, and the buffers of the motion (reused every step).
#[derive(Clone)]
pub(super) struct WrenchPath {
    payload: Option<Payload>,
    compensation: Compensation,
    identified: Option<Identification>,
    payload_error: f64,
    inertial: bool,
    bias: Vector6<f64>,
    frame: WrenchFrame,
    gravity: Vector3<f64>,
    poses: Vec<Isometry3<f64>>,
    qd: Vec<f64>,
    qd_prev: Vec<f64>,
    qdd: Vec<f64>,
    motions: Vec<RigidMotion>,
    /// The payload's wrench this step (world axes, about the sensor origin).
    payload_wrench: Vector6<f64>,
    /// The sensor body's motion this step.
    sensor_motion: RigidMotion,
}

/// The sensor of a run (`seed`: the scenario's, or a sweep's) and, for
/// `compensation = "identified"`, the payload identified on it before the task
/// ([`identify_on_cell`]; the sensor's noise and drift run on from there).
pub fn run_sensor(
    loaded: &LoadedScenario,
    seed: Option<u64>,
) -> Result<(FtSensor, Option<Identification>)> {
    let s = &loaded.scenario;
    let seed = seed.unwrap_or(if s.sensor.seed == 0 {
        s.seed
    } else {
        s.sensor.seed
    });
    let mut sensor = FtSensor::new(crate::sensor::SensorOptions { seed, ..s.sensor })?;
    if s.sensor.compensation != Compensation::Identified {
        return Ok((sensor, None));
    }
    let cell = Cell {
        model: &loaded.model,
        q0: &loaded.q0,
        sensor_frame: loaded.sensor_frame,
        payload: loaded.payload.unwrap_or(Payload::NONE),
        gravity: crate::ArmOptions::default().gravity,
        reading_period: s.sensor.rate_hz.map_or(s.physics_dt, |r| 1.0 / r),
    };
    let id = identify_on_cell(&cell, &mut sensor, seed)?;
    Ok((sensor, Some(id)))
}

/// A wrench `w` (world axes, about the sensor origin `o`) in `frame`: sensor axes about `o`,
/// tool axes about the tool point `p` (`τ_p = τ_o − (p − o) × F`), or world axes about `o`.
pub fn express(
    frame: WrenchFrame,
    w: &Vector6<f64>,
    sensor: &Isometry3<f64>,
    tool: &Isometry3<f64>,
) -> Vector6<f64> {
    let (f, t) = (
        w.fixed_rows::<3>(0).into_owned(),
        w.fixed_rows::<3>(3).into_owned(),
    );
    let (r, t): (Rotation3<f64>, Vector3<f64>) = match frame {
        WrenchFrame::World => return *w,
        WrenchFrame::Sensor => (sensor.rotation.to_rotation_matrix(), t),
        WrenchFrame::Tool => {
            let arm = tool.translation.vector - sensor.translation.vector;
            (tool.rotation.to_rotation_matrix(), t - arm.cross(&f))
        }
    };
    let (f, t) = (r.inverse() * f, r.inverse() * t);
    Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z)
}

/// A sensor-axes wrench `w` in world axes (the same point).
fn to_world(w: &Vector6<f64>, r: &Rotation3<f64>) -> Vector6<f64> {
    let f = r * w.fixed_rows::<3>(0);
    let t = r * w.fixed_rows::<3>(3);
    Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z)
}

impl WrenchPath {
    /// The path of `loaded`'s run on `arm`, with the identification `identified`.
    pub(super) fn new(
        loaded: &LoadedScenario,
        arm: &ArmSim,
        identified: Option<Identification>,
    ) -> Self {
        let n = loaded.model.ndofs();
        let sensor = &loaded.scenario.sensor;
        let mut qd_prev = vec![0.0; n];
        arm.velocities_into(&mut qd_prev);
        Self {
            payload: loaded.payload,
            compensation: sensor.compensation,
            identified,
            payload_error: sensor.payload_error,
            inertial: sensor.inertial_compensation && identified.is_some(),
            bias: Vector6::from(sensor.bias),
            frame: sensor.frame,
            gravity: arm.options().gravity,
            poses: Vec::with_capacity(loaded.model.bodies.len()),
            qd: vec![0.0; n],
            qd_prev,
            qdd: vec![0.0; n],
            motions: Vec::with_capacity(loaded.model.bodies.len()),
            payload_wrench: Vector6::zeros(),
            sensor_motion: RigidMotion::default(),
        }
    }

    /// The payload's wrench on the sensor at `sensor_pose` this step (world axes, about the
    /// sensor origin; zero without a payload), from the arm's motion over the step `dt`.
    pub(super) fn payload_wrench(
        &mut self,
        arm: &ArmSim,
        model: &RobotModel,
        sensor_body: usize,
        sensor_pose: &Isometry3<f64>,
        dt: f64,
    ) -> Option<Vector6<f64>> {
        if self.payload.is_none() && !self.inertial {
            return None;
        }
        self.poses.clear();
        self.poses
            .extend((0..model.bodies.len()).map(|b| arm.body_pose(b)));
        arm.velocities_into(&mut self.qd);
        for ((a, v), v0) in self.qdd.iter_mut().zip(&self.qd).zip(&self.qd_prev) {
            *a = (v - v0) / dt;
        }
        self.qd_prev.copy_from_slice(&self.qd);
        model.body_motions_into(&self.poses, &self.qd, &self.qdd, &mut self.motions);
        self.sensor_motion = self.motions[sensor_body];
        let payload = self.payload?;
        self.payload_wrench = payload.wrench(sensor_pose, &self.sensor_motion, &self.gravity);
        Some(self.payload_wrench)
    }

    /// The controller's force \[N, world\] from `reading` and the log's wrench columns: the
    /// raw reading, the compensated one (the compensation's estimate of the payload and bias
    /// removed) and the true contact wrench `contact` (world axes, about the sensor origin),
    /// in the frame. Without compensation the force is the reading's world force, unchanged.
    pub(super) fn compensate(
        &self,
        reading: &Reading,
        contact: &Vector6<f64>,
        sensor: &Isometry3<f64>,
        tool: &Isometry3<f64>,
    ) -> (Vector3<f64>, WrenchColumns) {
        let r = sensor.rotation.to_rotation_matrix();
        let removed = match (self.compensation, &self.identified) {
            (Compensation::None, _) => None,
            (Compensation::Ideal, _) => {
                let p = self.payload_wrench * (1.0 + self.payload_error);
                Some(to_world(&self.bias, &r) + p)
            }
            (Compensation::Identified, Some(id)) if self.inertial => {
                let p = id.payload(self.payload_error);
                Some(p.wrench(sensor, &self.sensor_motion, &self.gravity) + to_world(&id.bias, &r))
            }
            (Compensation::Identified, Some(id)) => {
                let w = id.wrench(&sensor.rotation, &self.gravity, self.payload_error);
                Some(to_world(&w, &r))
            }
            (Compensation::Identified, None) => None,
        };
        let compensated = removed.map_or(reading.world, |w| reading.world - w);
        let force = Vector3::new(compensated[0], compensated[1], compensated[2]);
        let columns = WrenchColumns {
            raw: express(self.frame, &reading.world, sensor, tool).into(),
            compensated: express(self.frame, &compensated, sensor, tool).into(),
            truth: express(self.frame, contact, sensor, tool).into(),
        };
        (force, columns)
    }
}
