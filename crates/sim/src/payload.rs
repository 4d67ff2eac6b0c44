//! The payload beyond the F/T sensor (the tool), the wrench it exerts on the sensor, and
//! its least-squares identification from static poses.
//!
//! **What the sensor carries.** The links of the sensor link's subtree on the sensor's body,
//! the sensor link itself included: the wrench the sensor measures is the one transmitted
//! through the sensor link's parent joint (Gazebo's convention for a joint's F/T sensor). On
//! the srs7: `ft_sensor` (0.25 kg at 17.5 mm) and `tool` (0.25 kg at 80 mm from the sensor
//! origin), 0.5 kg at 48.75 mm.
//!
//! **The wrench it exerts** (Newton–Euler for the payload, world axes, about the sensor
//! origin `o`; `c` its centre of mass, `I` its inertia about `c`, `g` gravity, `ω, α` the
//! body's angular velocity and acceleration, `a_c` the acceleration of `c`):
//!
//! ```text
//!   F = m·(g − a_c)
//!   τ = (c − o) × F − (I·α + ω × I·ω)
//! ```
//!
//! added to the environment's wrench on the tool. At rest it is the weight moment-armed to
//! the sensor, `F = m·g`, `τ = (c − o) × m·g`.
//!
//! **Identification** ([`identify`]): at each of N static poses the sensor axes see gravity
//! as `g_s = Rᵀ·g` and the mean reading obeys the model linear in `θ = (m, m·c, b_F, b_τ)`:
//!
//! ```text
//!   F = m·g_s + b_F,     τ = (m·c) × g_s + b_τ = −[g_s]× (m·c) + b_τ
//! ```
//!
//! The force and torque rows decouple; each is solved by least squares (SVD). Three poses
//! with independent gravity directions make it well posed.

use nalgebra::{DMatrix, DVector, Isometry3, Matrix3, UnitQuaternion, Vector3, Vector6};

use crate::error::{Result, invalid};
use crate::model::{BodyFrame, RigidMotion, RobotModel};
use crate::rng::SplitMix64;
use crate::sensor::FtSensor;

/// A rigid payload in the sensor frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Payload {
    /// Mass \[kg\].
    pub mass: f64,
    /// Centre of mass in the sensor frame \[m\].
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, sensor axes \[kg·m²\].
    pub inertia: Matrix3<f64>,
}

impl Payload {
    /// No payload.
    pub const NONE: Payload = Payload {
        mass: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        inertia: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// The two bodies as one about their common centre of mass (parallel-axis theorem:
    /// `I = Σ I_k + m_k·(|d_k|²·1 − d_k·d_kᵀ)`, `d_k = c_k − c`). A negative mass subtracts
    /// a body that is part of the other.
    pub fn combined(&self, other: &Payload) -> Payload {
        let mass = self.mass + other.mass;
        if mass == 0.0 {
            return Payload::NONE;
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shift = |p: &Payload| {
            let d = p.com - com;
            p.inertia + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * p.mass
        };
        Payload {
            mass,
            com,
            inertia: shift(self) + shift(other),
        }
    }

    /// The same payload expressed in a frame in which the current frame has pose `t`.
    pub fn transformed(&self, t: &Isometry3<f64>) -> Payload {
        let r = t.rotation.to_rotation_matrix();
        Payload {
            mass: self.mass,
            com: (t * nalgebra::Point3::from(self.com)).coords,
            inertia: r.matrix() * self.inertia * r.matrix().transpose(),
        }
    }

    /// The links `model` carries beyond its link `sensor_link` (see the module's doc), in
    /// the sensor frame. Fails where a link beyond the sensor moves on its own joint (its
    /// wrench would need its own motion).
    pub fn beyond(model: &RobotModel, sensor_link: &str) -> Result<Payload> {
        let sensor = model
            .frame(sensor_link)
            .ok_or_else(|| invalid("tool.sensor_link", format!("no link '{sensor_link}'")))?;
        let to_sensor = sensor.pose.inverse();
        let mut total = Payload::NONE;
        for f in &model.frames {
            if !descends_from(model, &f.name, sensor_link) {
                continue;
            }
            if f.body != sensor.body {
                return Err(invalid(
                    "tool.payload",
                    format!(
                        "link '{}' beyond the sensor moves on its own joint: give the payload as [tool] mass / com / inertia",
                        f.name
                    ),
                ));
            }
            let link = Payload {
                mass: f.mass,
                com: f.com,
                inertia: f.inertia,
            };
            total = total.combined(&link.transformed(&to_sensor));
        }
        Ok(total)
    }

    /// The wrench the payload exerts on the sensor, world axes, about the sensor origin (the
    /// module's equations), with the sensor at `sensor_pose`, its body moving as `motion`,
    /// gravity `g` \[m/s²\].
    pub fn wrench(
        &self,
        sensor_pose: &Isometry3<f64>,
        motion: &RigidMotion,
        g: &Vector3<f64>,
    ) -> Vector6<f64> {
        let rot = sensor_pose.rotation.to_rotation_matrix();
        let r = rot * self.com;
        let c = sensor_pose.translation.vector + r;
        let f = (g - motion.accel_at(&c)) * self.mass;
        let inertia = rot.matrix() * self.inertia * rot.matrix().transpose();
        let (w, a) = (motion.omega, motion.alpha);
        let tau = r.cross(&f) - (inertia * a + w.cross(&(inertia * w)));
        Vector6::new(f.x, f.y, f.z, tau.x, tau.y, tau.z)
    }

    /// Its gravity wrench in sensor axes about the sensor origin, the sensor's orientation
    /// `rotation`: `F = m·Rᵀg`, `τ = c × F`.
    pub fn gravity_wrench(&self, rotation: &UnitQuaternion<f64>, g: &Vector3<f64>) -> Vector6<f64> {
        let f = (rotation.inverse() * g) * self.mass;
        let tau = self.com.cross(&f);
        Vector6::new(f.x, f.y, f.z, tau.x, tau.y, tau.z)
    }
}

/// Whether `link` is `ancestor` or lies beyond it in `model`'s link tree.
fn descends_from(model: &RobotModel, link: &str, ancestor: &str) -> bool {
    let mut name = Some(link);
    while let Some(n) = name {
        if n == ancestor {
            return true;
        }
        name = model.frame(n).and_then(|f| f.parent.as_deref());
    }
    false
}

/// An identified payload and sensor bias.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Identification {
    /// Mass \[kg\].
    pub mass: f64,
    /// Centre of mass in the sensor frame \[m\].
    pub com: Vector3<f64>,
    /// Sensor bias `[b_F; b_τ]`, sensor axes \[N, N·m\].
    pub bias: Vector6<f64>,
    /// RMS over the poses of the force residual `|F̄ − m̂·g_s − b̂_F|` \[N\].
    pub residual_force: f64,
    /// RMS over the poses of the torque residual \[N·m\].
    pub residual_torque: f64,
    /// Poses used.
    pub poses: usize,
}

impl Identification {
    /// The payload the compensation subtracts: the identified mass (and so first moment)
    /// scaled by `1 + payload_error`, at the identified centre of mass, with no rotational
    /// inertia (static poses do not identify it).
    pub fn payload(&self, payload_error: f64) -> Payload {
        Payload {
            mass: self.mass * (1.0 + payload_error),
            com: self.com,
            inertia: Matrix3::zeros(),
        }
    }

    /// The wrench the gravity compensation subtracts at sensor orientation `rotation`
    /// (sensor axes): [`payload`](Self::payload)'s gravity wrench plus the bias.
    pub fn wrench(
        &self,
        rotation: &UnitQuaternion<f64>,
        g: &Vector3<f64>,
        payload_error: f64,
    ) -> Vector6<f64> {
        self.payload(payload_error).gravity_wrench(rotation, g) + self.bias
    }
}

/// Least-squares solution of `a·x = b`; fails when `a` is rank deficient (relative singular
/// value below 1e-9).
fn least_squares(a: DMatrix<f64>, b: DVector<f64>) -> Result<DVector<f64>> {
    let svd = a.svd(true, true);
    let s = &svd.singular_values;
    let (hi, lo) = (s.max(), s.min());
    if lo.is_nan() || lo <= 1e-9 * hi {
        return Err(invalid(
            "sensor.identification_poses",
            "the poses do not turn gravity through three independent directions in the sensor frame: the payload is not identifiable",
        ));
    }
    svd.solve(&b, 0.0)
        .map_err(|m| invalid("sensor.identification_poses", m.to_string()))
}

/// Identifies mass, centre of mass and bias from `samples`: per pose, gravity in sensor axes
/// `g_s` and the mean reading `[F̄; τ̄]` (the module's linear model).
pub fn identify(samples: &[(Vector3<f64>, Vector6<f64>)]) -> Result<Identification> {
    let n = samples.len();
    let (mut af, mut bf) = (DMatrix::zeros(3 * n, 4), DVector::zeros(3 * n));
    let (mut at, mut bt) = (DMatrix::zeros(3 * n, 6), DVector::zeros(3 * n));
    for (k, (gs, w)) in samples.iter().enumerate() {
        let skew = gs.cross_matrix();
        for i in 0..3 {
            let row = 3 * k + i;
            af[(row, 0)] = gs[i];
            af[(row, 1 + i)] = 1.0;
            bf[row] = w[i];
            for j in 0..3 {
                at[(row, j)] = -skew[(i, j)];
            }
            at[(row, 3 + i)] = 1.0;
            bt[row] = w[3 + i];
        }
    }
    let xf = least_squares(af.clone(), bf.clone())?;
    let xt = least_squares(at.clone(), bt.clone())?;
    let rms = |a: DMatrix<f64>, x: &DVector<f64>, b: DVector<f64>| {
        ((a * x - b).norm_squared() / n as f64).sqrt()
    };
    let mass = xf[0];
    let first_moment = Vector3::new(xt[0], xt[1], xt[2]);
    Ok(Identification {
        mass,
        com: if mass.abs() > 1e-9 {
            first_moment / mass
        } else {
            Vector3::zeros()
        },
        bias: Vector6::new(xf[1], xf[2], xf[3], xt[3], xt[4], xt[5]),
        residual_force: rms(af, &xf, bf),
        residual_torque: rms(at, &xt, bt),
        poses: n,
    })
}

/// The cell the identification runs on: the arm at its start, the sensor frame, the true
/// payload, gravity, and the reading period.
#[derive(Debug, Clone, Copy)]
pub struct Cell<'a> {
    /// The robot model.
    pub model: &'a RobotModel,
    /// The start configuration the poses are drawn around.
    pub q0: &'a [f64],
    /// The F/T sensor's frame.
    pub sensor_frame: BodyFrame,
    /// The true payload.
    pub payload: Payload,
    /// Gravity \[m/s²\].
    pub gravity: Vector3<f64>,
    /// Time between two readings \[s\].
    pub reading_period: f64,
}

/// Time the arm takes to move to a pose and settle before its readings \[s\]: the drift
/// runs on through it.
pub const SETTLE_TIME: f64 = 1.0;

/// The seed stream of the identification's poses (the sensor's seed moved by a constant).
const POSE_STREAM: u64 = 0x6a09_e667_f3bc_c909;

/// Wrist joints varied for the poses: the last three of the sensor's chain.
const WRIST_DOFS: usize = 3;

/// Half-range of the wrist joints' offsets from the start \[rad\].
const WRIST_RANGE: f64 = 1.5;

/// The payload identification as on a real cell: N static poses (the start with the last
/// three wrist joints offset uniformly within ±1.5 rad, inside their limits, drawn from
/// `seed`), at each `SETTLE_TIME` to get there, then M readings of `sensor` at rest averaged
/// (N, M: the sensor's `identification_poses` and `identification_readings`). The readings
/// are taken before the task, ending one reading period before t = 0, so the sensor's drift
/// and noise run on into the task. The arm's transfer motion is not simulated: at each pose
/// the payload is at rest and the sensor sees its weight only.
pub fn identify_on_cell(cell: &Cell, sensor: &mut FtSensor, seed: u64) -> Result<Identification> {
    let (poses, readings) = {
        let o = sensor.options();
        (o.identification_poses, o.identification_readings)
    };
    let model = cell.model;
    let chain = model.chain_dofs(cell.sensor_frame.body);
    let limits = model.dof_limits();
    let wrist = &chain[chain.len().saturating_sub(WRIST_DOFS)..];
    let mut rng = SplitMix64::new(seed ^ POSE_STREAM);
    let per_pose = SETTLE_TIME + readings as f64 * cell.reading_period;
    let mut samples = Vec::with_capacity(poses);
    for i in 0..poses {
        let mut q = cell.q0.to_vec();
        for &d in wrist {
            let (lo, hi) = limits[d];
            q[d] = (q[d] + WRIST_RANGE * (2.0 * rng.unit() - 1.0)).clamp(lo, hi);
        }
        let rotation = model.frame_pose(&q, &cell.sensor_frame).rotation;
        let truth = cell.payload.gravity_wrench(&rotation, &cell.gravity);
        let start = SETTLE_TIME - (poses - i) as f64 * per_pose;
        let mut sum = Vector6::zeros();
        for k in 0..readings {
            sum += sensor.read_static(start + k as f64 * cell.reading_period, &truth);
        }
        samples.push((rotation.inverse() * cell.gravity, sum / readings as f64));
    }
    identify(&samples)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{KinematicsScratch, STANDARD_GRAVITY};
    use crate::sensor::SensorOptions;

    fn srs7() -> RobotModel {
        crate::robots::srs7(&crate::LoaderOptions::default()).expect("valid")
    }

    fn random_q(model: &RobotModel, rng: &mut SplitMix64) -> Vec<f64> {
        model
            .dof_limits()
            .iter()
            .map(|&(lo, hi)| {
                let (lo, hi) = (lo.max(-2.0), hi.min(2.0));
                lo + (hi - lo) * rng.unit()
            })
            .collect()
    }

    /// The sensor frame, the body motions at `q` with rates `qd` (`q̈ = 0`).
    fn motion(model: &RobotModel, q: &[f64], qd: &[f64]) -> (Isometry3<f64>, RigidMotion) {
        let sensor = model
            .body_frame("ft_sensor", Isometry3::identity())
            .expect("valid");
        let mut scratch = KinematicsScratch::default();
        let poses = model.body_poses_with(q, &mut scratch).to_vec();
        let mut out = Vec::new();
        model.body_motions_into(&poses, qd, &vec![0.0; qd.len()], &mut out);
        (poses[sensor.body] * sensor.pose, out[sensor.body])
    }

    /// The srs7's URDF numbers: ft_sensor 0.25 kg at 17.5 mm, tool 0.25 kg at 35 + 45 mm,
    /// both on the sensor's z axis.
    fn urdf_com() -> (f64, Vector3<f64>) {
        (
            0.5,
            Vector3::new(0.0, 0.0, (0.25 * 0.0175 + 0.25 * 0.08) / 0.5),
        )
    }

    #[test]
    fn the_srs7_payload_is_the_sensor_and_the_tool() {
        let p = Payload::beyond(&srs7(), "ft_sensor").expect("valid");
        let (m, c) = urdf_com();
        assert!(
            (p.mass - m).abs() < 1e-15 && (p.com - c).norm() < 1e-15,
            "{p:?}"
        );
    }

    /// At rest, at 20 random poses: `F = m·g`, `τ = (R·c) × m·g` from the URDF's numbers,
    /// within 1e-9 of `m·g` and of `m·g·|c|` (round-off of the pose chain is ~1e-15).
    #[test]
    fn at_rest_the_reading_is_the_weight_moment_armed_to_the_sensor() {
        let model = srs7();
        let p = Payload::beyond(&model, "ft_sensor").expect("valid");
        let (m, c) = urdf_com();
        let g = STANDARD_GRAVITY;
        let mut rng = SplitMix64::new(5);
        for _ in 0..20 {
            let q = random_q(&model, &mut rng);
            let (pose, mo) = motion(&model, &q, &vec![0.0; q.len()]);
            let w = p.wrench(&pose, &mo, &g);
            let f = g * m;
            let tau = (pose.rotation * c).cross(&f);
            let scale_t = m * g.norm() * c.norm();
            assert!((w.fixed_rows::<3>(0) - f).norm() < 1e-9 * f.norm(), "{w}");
            assert!(
                (w.fixed_rows::<3>(3) - tau).norm() < 1e-9 * scale_t,
                "{w} {tau}"
            );
        }
    }

    /// One joint turning at a constant rate ω (the others at rest, `q̈ = 0`): the payload
    /// turns about that joint's fixed axis `s` through `p`, so `a_c = −ω²·r_⊥`
    /// (`r_⊥` the COM's offset from the axis, across it) and the gyroscopic torque is
    /// `ω s × I_w·ω s`. Within 1e-6 of the closed form's inertial part.
    #[test]
    fn a_constant_rotation_rate_gives_the_centripetal_and_gyroscopic_wrench() {
        let model = srs7();
        let p = Payload {
            mass: 1.2,
            com: Vector3::new(0.04, 0.0, 0.05),
            inertia: Matrix3::new(4e-3, 1e-4, 0.0, 1e-4, 3e-3, 2e-4, 0.0, 2e-4, 2e-3),
        };
        let g = STANDARD_GRAVITY;
        let mut rng = SplitMix64::new(11);
        for dof in [0usize, 3, 5] {
            let q = random_q(&model, &mut rng);
            let rate = 2.5;
            let mut qd = vec![0.0; q.len()];
            qd[dof] = rate;
            let (pose, mo) = motion(&model, &q, &qd);
            // The joint's axis and point in the world, from the kinematics at rest.
            let joint = &model.joints[model.dof_joints[dof]];
            let frame = model.body_poses(&q)[joint.parent] * joint.origin;
            let s = frame.rotation * joint.axis.into_inner();
            let rot = pose.rotation.to_rotation_matrix();
            let c = pose.translation.vector + rot * p.com;
            let d = c - frame.translation.vector;
            let r_perp = d - s * s.dot(&d);
            let accel = -r_perp * rate * rate;
            let f = (g - accel) * p.mass;
            let iw = rot.matrix() * p.inertia * rot.matrix().transpose();
            let w = s * rate;
            let tau = (rot * p.com).cross(&f) - w.cross(&(iw * w));
            let got = p.wrench(&pose, &mo, &g);
            // Relative to the inertial part (not the weight, which would hide an error).
            let fi = accel * p.mass;
            let ti = (rot * p.com).cross(&fi) + w.cross(&(iw * w));
            assert!(
                fi.norm() > 0.1,
                "the test needs a real centripetal force: {fi}"
            );
            assert!(
                (got.fixed_rows::<3>(0) - f).norm() < 1e-6 * fi.norm(),
                "dof {dof}"
            );
            assert!(
                (got.fixed_rows::<3>(3) - tau).norm() < 1e-6 * ti.norm(),
                "dof {dof}"
            );
        }
    }

    /// Without noise the least squares recover mass, COM and bias to round-off.
    #[test]
    fn identification_is_exact_without_noise() {
        let truth = Payload {
            mass: 1.2,
            com: Vector3::new(0.0, 0.04, 0.05),
            inertia: Matrix3::zeros(),
        };
        let bias = Vector6::new(0.3, -0.2, 0.5, 0.01, -0.02, 0.005);
        let g = STANDARD_GRAVITY;
        let mut rng = SplitMix64::new(2);
        let samples: Vec<_> = (0..6)
            .map(|_| {
                let r = UnitQuaternion::from_euler_angles(
                    3.0 * rng.unit(),
                    3.0 * rng.unit(),
                    3.0 * rng.unit(),
                );
                (r.inverse() * g, truth.gravity_wrench(&r, &g) + bias)
            })
            .collect();
        let id = identify(&samples).expect("valid");
        assert!((id.mass - 1.2).abs() < 1e-12, "{id:?}");
        assert!((id.com - truth.com).norm() < 1e-12 && (id.bias - bias).norm() < 1e-12);
        assert!(id.residual_force < 1e-12 && id.residual_torque < 1e-12);
        // One gravity direction only: refused, naming the key.
        let e = identify(&vec![samples[0]; 6])
            .expect_err("refused")
            .to_string();
        assert!(e.contains("identification_poses"), "{e}");
    }

    /// The cell's identification of a 1.2 kg tool (4 cm COM offset) through a sensor with
    /// 0.05 N / 0.002 N·m noise, a bias and 200 readings at each of 10 poses; checked at 10
    /// other random poses at rest: the compensated reading's force error ≤ 0.02 N. (The mean
    /// of 200 readings has 0.0035 N noise per axis; the fit's error a few times less.)
    #[test]
    fn the_identified_payload_leaves_under_0_02_n_at_rest() {
        let model = srs7();
        let sensor_frame = model
            .body_frame("ft_sensor", Isometry3::identity())
            .expect("valid");
        let truth = Payload {
            mass: 1.2,
            com: Vector3::new(0.04, 0.0, 0.045),
            inertia: Matrix3::identity() * 2e-3,
        };
        let bias = [0.4, -0.3, 0.8, 0.02, -0.01, 0.005];
        let mut sensor = FtSensor::new(SensorOptions {
            noise_std: [0.05, 0.002],
            bias,
            seed: 9,
            ..SensorOptions::default()
        })
        .expect("valid");
        let q0 = crate::scenario::SRS7_SEED;
        let cell = Cell {
            model: &model,
            q0: &q0,
            sensor_frame,
            payload: truth,
            gravity: STANDARD_GRAVITY,
            reading_period: 1e-3,
        };
        let id = identify_on_cell(&cell, &mut sensor, 9).expect("valid");
        assert!(id.residual_force < 0.02, "{id:?}");
        assert!((id.mass - 1.2).abs() < 0.01, "{id:?}");
        let mut rng = SplitMix64::new(77);
        for _ in 0..10 {
            let q = random_q(&model, &mut rng);
            let r = model.frame_pose(&q, &sensor_frame).rotation;
            let at_rest = truth.gravity_wrench(&r, &STANDARD_GRAVITY) + Vector6::from(bias);
            let left = at_rest - id.wrench(&r, &STANDARD_GRAVITY, 0.0);
            let f = left.fixed_rows::<3>(0).norm();
            assert!(f <= 0.02, "force left at rest {f} N ({id:?})");
        }
    }
}
