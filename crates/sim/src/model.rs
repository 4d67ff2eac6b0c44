//! The immutable robot model and its kinematics.
//!
//! A [`RobotModel`] is built once from a URDF ([`crate::urdf`]) and never changes: bodies
//! (URDF links merged across fixed joints), the movable joints between them, named frames for
//! every URDF link, and the generalized coordinates `q` (one per actuated joint; mimic joints
//! follow their leader). The simulation state lives elsewhere ([`crate::arm::ArmSim`]).
//!
//! Kinematics here are plain nalgebra, independent of Rapier, and checked against Rapier's
//! multibody in the tests:
//!
//! ```text
//!   X_b(q) = X_parent(q) · origin_j · M_j(q_j),   M_j = Rot(axis_j, q_j) or Trans(axis_j·q_j)
//!   J_p(q) = [ a_j × (p − o_j)  (revolute) | a_j (prismatic) ]   rows 0..3, linear velocity
//!            [ a_j              (revolute) | 0   (prismatic) ]   rows 3..6, angular velocity
//! ```
//!
//! in the world frame, summed over the joints between the root and the point, each weighted by
//! `∂q_j/∂q_dof` (1 for the joint's own coordinate, the multiplier for a mimic follower).

use std::path::PathBuf;

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Matrix6xX, Point3, Translation3, Unit, UnitQuaternion,
    Vector3,
};

/// Geometry of a visual or collision element, in SI units.
#[derive(Debug, Clone, PartialEq)]
pub enum Geometry {
    /// A box with full edge lengths `size` \[m\], centred on its frame.
    Box {
        /// Edge lengths along x, y, z \[m\].
        size: Vector3<f64>,
    },
    /// A cylinder along its frame's z axis, centred on its frame.
    Cylinder {
        /// Radius \[m\].
        radius: f64,
        /// Length along z \[m\].
        length: f64,
    },
    /// A sphere centred on its frame.
    Sphere {
        /// Radius \[m\].
        radius: f64,
    },
    /// A triangle mesh loaded from a file, already scaled.
    Mesh {
        /// The reference as written in the URDF (e.g. `package://arm/meshes/link1.stl`).
        reference: String,
        /// The file it resolved to.
        path: PathBuf,
        /// The URDF scale applied to the vertices.
        scale: Vector3<f64>,
        /// Vertices in the element's frame \[m\].
        vertices: Vec<Point3<f64>>,
        /// Triangles (indices into `vertices`).
        triangles: Vec<[u32; 3]>,
    },
}

/// A visual or collision element attached to a body.
#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    /// The URDF link it came from.
    pub link: String,
    /// Pose of the element in the body frame.
    pub pose: Isometry3<f64>,
    /// The geometry.
    pub geometry: Geometry,
    /// RGBA colour from the URDF material, if any.
    pub rgba: Option<[f64; 4]>,
}

/// A rigid body: one URDF link plus every link attached to it by fixed (or locked) joints.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// Name of the URDF link whose frame is the body frame.
    pub name: String,
    /// All URDF links merged into this body, the body's own first.
    pub links: Vec<String>,
    /// Mass \[kg\].
    pub mass: f64,
    /// Centre of mass in the body frame \[m\].
    pub com: Vector3<f64>,
    /// Inertia tensor about the centre of mass, in body-frame axes \[kg·m²\].
    pub inertia: Matrix3<f64>,
    /// Visual elements.
    pub visuals: Vec<Shape>,
    /// Collision elements.
    pub collisions: Vec<Shape>,
    /// The joint connecting this body to its parent (`None` for the root).
    pub parent_joint: Option<usize>,
}

/// What a movable joint does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, with limits.
    Revolute,
    /// Rotation about the axis, unlimited.
    Continuous,
    /// Translation along the axis.
    Prismatic,
}

/// How a joint's coordinate is set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointRole {
    /// The joint has its own generalized coordinate `q[dof]` and a motor.
    Actuated {
        /// Index in `q`.
        dof: usize,
    },
    /// `q_joint = multiplier·q_leader + offset` (URDF `<mimic>`), enforced by a constraint.
    Mimic {
        /// Index of the leader joint in [`RobotModel::joints`].
        leader: usize,
        /// Multiplier.
        multiplier: f64,
        /// Offset \[rad or m\].
        offset: f64,
    },
}

/// A movable joint between two bodies.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// Revolute, continuous or prismatic.
    pub kind: JointKind,
    /// Parent body index.
    pub parent: usize,
    /// Child body index.
    pub child: usize,
    /// Pose of the joint frame (= the child body frame at q = 0) in the parent body frame.
    pub origin: Isometry3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower position limit \[rad or m\] (−∞ for continuous joints).
    pub lower: f64,
    /// Upper position limit \[rad or m\] (+∞ for continuous joints).
    pub upper: f64,
    /// Velocity limit \[rad/s or m/s\] (+∞ when the URDF gives none).
    pub velocity_limit: f64,
    /// Effort limit \[N·m or N\] (+∞ when the URDF gives none or 0).
    pub effort_limit: f64,
    /// Actuated or mimic.
    pub role: JointRole,
}

impl Joint {
    /// The child body pose relative to the joint frame for joint value `value`.
    pub fn motion(&self, value: f64) -> Isometry3<f64> {
        joint_motion(self.kind, &self.axis, value)
    }

    /// Whether `value` lies within the limits (always for continuous joints).
    pub fn within_limits(&self, value: f64) -> bool {
        value >= self.lower && value <= self.upper
    }
}

/// The motion of a joint of `kind` about (or along) `axis` by `value` \[rad or m\].
pub fn joint_motion(kind: JointKind, axis: &Unit<Vector3<f64>>, value: f64) -> Isometry3<f64> {
    match kind {
        JointKind::Revolute | JointKind::Continuous => Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(axis, value),
        ),
        JointKind::Prismatic => Isometry3::from_parts(
            Translation3::from(axis.into_inner() * value),
            UnitQuaternion::identity(),
        ),
    }
}

/// A named frame: a URDF link's frame on the body it was merged into.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// URDF link name.
    pub name: String,
    /// Body index.
    pub body: usize,
    /// Pose of the frame in the body frame.
    pub pose: Isometry3<f64>,
    /// The URDF parent link (`None` for the root link).
    pub parent: Option<String>,
    /// The link's own `<inertial>` mass \[kg\] (0 without one).
    pub mass: f64,
    /// Its centre of mass in the body frame \[m\].
    pub com: Vector3<f64>,
    /// Its inertia about its centre of mass, in body-frame axes \[kg·m²\].
    pub inertia: Matrix3<f64>,
}

/// A point (and orientation) rigidly attached to a body: the tool centre point, the F/T sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyFrame {
    /// Body index.
    pub body: usize,
    /// Pose in the body frame.
    pub pose: Isometry3<f64>,
}

/// The immutable robot model.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotModel {
    /// `<robot name>`.
    pub name: String,
    /// The URDF it was loaded from (`<string>` for in-memory input).
    pub source: PathBuf,
    /// World pose of the root body.
    pub base_pose: Isometry3<f64>,
    /// Bodies; index 0 is the root, fixed to the world; parents come before children.
    pub bodies: Vec<Body>,
    /// Movable joints, parents before children.
    pub joints: Vec<Joint>,
    /// Every URDF link's frame.
    pub frames: Vec<Frame>,
    /// For each generalized coordinate, its joint index.
    pub dof_joints: Vec<usize>,
    /// Non-fatal findings of the loader (mimic joints locked, effort limits missing, …).
    pub warnings: Vec<String>,
}

/// Gravity used when none is given \[m/s²\].
pub const STANDARD_GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

impl RobotModel {
    /// Number of generalized coordinates.
    pub fn ndofs(&self) -> usize {
        self.dof_joints.len()
    }

    /// Names of the generalized coordinates' joints.
    pub fn dof_names(&self) -> Vec<&str> {
        self.dof_joints
            .iter()
            .map(|&j| self.joints[j].name.as_str())
            .collect()
    }

    /// The joint with this URDF name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The frame with this URDF link name.
    pub fn frame(&self, name: &str) -> Option<&Frame> {
        self.frames.iter().find(|f| f.name == name)
    }

    /// A point attached to a URDF link, at `offset` in the link's frame.
    pub fn body_frame(&self, link: &str, offset: Isometry3<f64>) -> Option<BodyFrame> {
        self.frame(link).map(|f| BodyFrame {
            body: f.body,
            pose: f.pose * offset,
        })
    }

    /// Total mass of the moving bodies (every body but the root) \[kg\].
    pub fn moving_mass(&self) -> f64 {
        self.bodies.iter().skip(1).map(|b| b.mass).sum()
    }

    /// Value of every joint for generalized coordinates `q` (mimic joints from their leader).
    ///
    /// # Panics
    /// If `q.len() != self.ndofs()`.
    pub fn joint_values(&self, q: &[f64]) -> Vec<f64> {
        let mut values = Vec::new();
        self.joint_values_into(q, &mut values);
        values
    }

    /// [`joint_values`](Self::joint_values) into `values` (resized; no allocation once it has
    /// the capacity).
    ///
    /// # Panics
    /// If `q.len() != self.ndofs()`.
    pub fn joint_values_into(&self, q: &[f64], values: &mut Vec<f64>) {
        assert_eq!(q.len(), self.ndofs(), "q has the wrong length");
        values.clear();
        values.resize(self.joints.len(), 0.0);
        for (i, j) in self.joints.iter().enumerate() {
            if let JointRole::Actuated { dof } = j.role {
                values[i] = q[dof];
            }
        }
        for (i, j) in self.joints.iter().enumerate() {
            if let JointRole::Mimic {
                leader,
                multiplier,
                offset,
            } = j.role
            {
                values[i] = multiplier * values[leader] + offset;
            }
        }
    }

    /// `∂q_joint/∂q_dof` for every joint: the generalized coordinate the joint follows and the
    /// factor.
    fn joint_dof(&self, joint: usize) -> (usize, f64) {
        match self.joints[joint].role {
            JointRole::Actuated { dof } => (dof, 1.0),
            JointRole::Mimic {
                leader, multiplier, ..
            } => match self.joints[leader].role {
                JointRole::Actuated { dof } => (dof, multiplier),
                // The loader never chains mimics (it resolves them to the actuated leader).
                JointRole::Mimic { .. } => (usize::MAX, 0.0),
            },
        }
    }

    /// World poses of all bodies at `q`.
    pub fn body_poses(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        let mut scratch = KinematicsScratch::default();
        self.body_poses_with(q, &mut scratch);
        scratch.poses
    }

    /// [`body_poses`](Self::body_poses) into `scratch` (no allocation once it is sized):
    /// returns the poses, body order.
    pub fn body_poses_with<'a>(
        &self,
        q: &[f64],
        scratch: &'a mut KinematicsScratch,
    ) -> &'a [Isometry3<f64>] {
        self.joint_values_into(q, &mut scratch.values);
        let KinematicsScratch {
            values,
            poses,
            frames,
            ..
        } = scratch;
        poses.clear();
        poses.resize(self.bodies.len(), self.base_pose);
        frames.clear();
        frames.resize(self.joints.len(), Isometry3::identity());
        for (i, body) in self.bodies.iter().enumerate().skip(1) {
            if let Some(j) = body.parent_joint {
                let joint = &self.joints[j];
                // The joint frame in the world (its axis is fixed in it), kept for the
                // Jacobians; a revolute motion adds a rotation only.
                let frame = poses[joint.parent] * joint.origin;
                frames[j] = frame;
                poses[i] = match joint.kind {
                    JointKind::Revolute | JointKind::Continuous => Isometry3::from_parts(
                        frame.translation,
                        frame.rotation * UnitQuaternion::from_axis_angle(&joint.axis, values[j]),
                    ),
                    JointKind::Prismatic => frame * joint.motion(values[j]),
                };
            }
        }
        poses
    }

    /// World pose of a body-attached frame at `q`.
    pub fn frame_pose(&self, q: &[f64], frame: &BodyFrame) -> Isometry3<f64> {
        self.body_poses(q)[frame.body] * frame.pose
    }

    /// Joints between the root and `body`, root first.
    pub fn chain_joints(&self, body: usize) -> Vec<usize> {
        let mut out = Vec::new();
        let mut b = body;
        while let Some(j) = self.bodies[b].parent_joint {
            out.push(j);
            b = self.joints[j].parent;
        }
        out.reverse();
        out
    }

    /// Generalized coordinates that move `body` (the controlled chain to it), in `q` order.
    pub fn chain_dofs(&self, body: usize) -> Vec<usize> {
        let mut dofs: Vec<usize> = self
            .chain_joints(body)
            .into_iter()
            .map(|j| self.joint_dof(j).0)
            .filter(|&d| d != usize::MAX)
            .collect();
        dofs.sort_unstable();
        dofs.dedup();
        dofs
    }

    /// The 6×n Jacobian (rows: linear velocity, angular velocity; world frame) of a point
    /// `point` \[world\] rigidly attached to `body`, given the body poses (from
    /// [`RobotModel::body_poses`]).
    pub fn point_jacobian(
        &self,
        poses: &[Isometry3<f64>],
        body: usize,
        point: &Point3<f64>,
    ) -> Matrix6xX<f64> {
        let mut jac = Matrix6xX::zeros(self.ndofs());
        self.add_point_jacobian(poses, body, point, &mut jac);
        jac
    }

    /// Adds the 6×n Jacobian of a point fixed to `body` (see
    /// [`point_jacobian`](Self::point_jacobian)) to `jac`, which must have `ndofs` columns
    /// (no allocation). The joints are visited from `body` towards the root.
    pub fn add_point_jacobian(
        &self,
        poses: &[Isometry3<f64>],
        body: usize,
        point: &Point3<f64>,
        jac: &mut Matrix6xX<f64>,
    ) {
        self.add_point_jacobian_from(
            |j| poses[self.joints[j].parent] * self.joints[j].origin,
            body,
            point,
            jac,
        );
    }

    /// [`add_point_jacobian`](Self::add_point_jacobian) from the joint frames of
    /// [`KinematicsScratch::joint_frames`] (the same frames, not recomposed).
    pub fn add_point_jacobian_in(
        &self,
        frames: &[Isometry3<f64>],
        body: usize,
        point: &Point3<f64>,
        jac: &mut Matrix6xX<f64>,
    ) {
        self.add_point_jacobian_from(|j| frames[j], body, point, jac);
    }

    fn add_point_jacobian_from(
        &self,
        frame_of: impl Fn(usize) -> Isometry3<f64>,
        body: usize,
        point: &Point3<f64>,
        jac: &mut Matrix6xX<f64>,
    ) {
        let mut b = body;
        while let Some(j) = self.bodies[b].parent_joint {
            b = self.joints[j].parent;
            let joint = &self.joints[j];
            let (dof, factor) = self.joint_dof(j);
            if dof == usize::MAX {
                continue;
            }
            // Joint frame in the world: the parent's pose times the origin (the axis is fixed
            // in it whatever the joint's own value).
            let frame = frame_of(j);
            let axis = frame.rotation * joint.axis.into_inner();
            let (lin, ang) = match joint.kind {
                JointKind::Revolute | JointKind::Continuous => {
                    (axis.cross(&(point.coords - frame.translation.vector)), axis)
                }
                JointKind::Prismatic => (axis, Vector3::zeros()),
            };
            for r in 0..3 {
                jac[(r, dof)] += factor * lin[r];
                jac[(r + 3, dof)] += factor * ang[r];
            }
        }
    }

    /// Pose and 6×n Jacobian of a body-attached frame at `q`.
    pub fn frame_jacobian(&self, q: &[f64], frame: &BodyFrame) -> (Isometry3<f64>, Matrix6xX<f64>) {
        let poses = self.body_poses(q);
        let pose = poses[frame.body] * frame.pose;
        let jac = self.point_jacobian(&poses, frame.body, &Point3::from(pose.translation.vector));
        (pose, jac)
    }

    /// Jacobians of every body's centre of mass at `q` (index 0, the root, is zero).
    pub fn com_jacobians(&self, q: &[f64]) -> Vec<Matrix6xX<f64>> {
        let poses = self.body_poses(q);
        self.bodies
            .iter()
            .enumerate()
            .map(|(i, b)| self.point_jacobian(&poses, i, &(poses[i] * Point3::from(b.com))))
            .collect()
    }

    /// Joint-space mass matrix `M(q) = Σ_i J_v,iᵀ·m_i·J_v,i + J_ω,iᵀ·R_i·I_i·R_iᵀ·J_ω,i`.
    pub fn mass_matrix(&self, q: &[f64]) -> DMatrix<f64> {
        let poses = self.body_poses(q);
        let jacs = self.com_jacobians(q);
        let n = self.ndofs();
        let mut m = DMatrix::zeros(n, n);
        for (i, (body, jac)) in self.bodies.iter().zip(&jacs).enumerate().skip(1) {
            let jv = jac.fixed_rows::<3>(0);
            let jw = jac.fixed_rows::<3>(3);
            let r = poses[i].rotation.to_rotation_matrix();
            let inertia_world = r.matrix() * body.inertia * r.matrix().transpose();
            m += jv.transpose() * jv * body.mass + jw.transpose() * inertia_world * jw;
        }
        m
    }

    /// The joint torques that hold the arm against gravity `g` at `q`:
    /// `τ_g = −Σ_i J_v,iᵀ·m_i·g` (applying `τ_g` at the joints cancels gravity exactly).
    pub fn gravity_torque(&self, q: &[f64], gravity: &Vector3<f64>) -> DVector<f64> {
        let mut tau = DVector::zeros(self.ndofs());
        self.gravity_torque_with(q, gravity, &mut KinematicsScratch::default(), &mut tau);
        tau
    }

    /// [`gravity_torque`](Self::gravity_torque) into `tau` (resized to `ndofs` entries if it
    /// has another length) with the buffers of `scratch` (no allocation once it is sized).
    pub fn gravity_torque_with(
        &self,
        q: &[f64],
        gravity: &Vector3<f64>,
        scratch: &mut KinematicsScratch,
        tau: &mut DVector<f64>,
    ) {
        self.body_poses_with(q, scratch);
        let KinematicsScratch {
            poses,
            frames,
            jacobian,
            ..
        } = scratch;
        if jacobian.ncols() != self.ndofs() {
            *jacobian = Matrix6xX::zeros(self.ndofs());
        }
        if tau.len() != self.ndofs() {
            *tau = DVector::zeros(self.ndofs());
        }
        tau.fill(0.0);
        for (i, body) in self.bodies.iter().enumerate().skip(1) {
            jacobian.fill(0.0);
            let com = poses[i] * Point3::from(body.com);
            self.add_point_jacobian_in(frames, i, &com, jacobian);
            let w = gravity * body.mass;
            for (d, t) in tau.iter_mut().enumerate() {
                *t -= jacobian[(0, d)] * w.x + jacobian[(1, d)] * w.y + jacobian[(2, d)] * w.z;
            }
        }
    }

    /// Limits of every generalized coordinate, `(lower, upper)`.
    pub fn dof_limits(&self) -> Vec<(f64, f64)> {
        self.dof_joints
            .iter()
            .map(|&j| (self.joints[j].lower, self.joints[j].upper))
            .collect()
    }
}

/// Yoshikawa's manipulability `√det(J·Jᵀ)` of a Jacobian (0 at a singularity).
pub fn manipulability(jacobian: &Matrix6xX<f64>) -> f64 {
    (jacobian * jacobian.transpose())
        .determinant()
        .max(0.0)
        .sqrt()
}

/// Orientation error `log(R_target·R⁻¹)` as a rotation vector \[rad\] in the world frame, taken
/// the short way round (the error quaternion is flipped when its scalar part is negative).
pub fn orientation_error(
    target: &UnitQuaternion<f64>,
    current: &UnitQuaternion<f64>,
) -> Vector3<f64> {
    let mut e = target * current.inverse();
    if e.w < 0.0 {
        e = UnitQuaternion::new_unchecked(-e.into_inner());
    }
    e.scaled_axis()
}

/// A rigid body's motion at an instant (world axes): the angular velocity `ω` and
/// acceleration `α`, and the velocity and acceleration of the body frame's origin `o`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RigidMotion {
    /// The origin `o` \[m\].
    pub origin: Vector3<f64>,
    /// `ω` \[rad/s\].
    pub omega: Vector3<f64>,
    /// `α = ω̇` \[rad/s²\].
    pub alpha: Vector3<f64>,
    /// `v_o` \[m/s\].
    pub velocity: Vector3<f64>,
    /// `a_o` \[m/s²\].
    pub accel: Vector3<f64>,
}

impl RigidMotion {
    /// The acceleration of the body's point `p` \[m, world\]:
    /// `a_p = a_o + α × r + ω × (ω × r)`, `r = p − o`.
    pub fn accel_at(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let r = p - self.origin;
        self.accel + self.alpha.cross(&r) + self.omega.cross(&self.omega.cross(&r))
    }
}

impl RobotModel {
    /// Every body's motion (body order; the root at rest) from the body poses `poses` (from
    /// [`body_poses_with`](Self::body_poses_with)), the generalized velocities `qd` and
    /// accelerations `qdd`, by the forward recursion of rigid-body kinematics (exact given
    /// them). With `s` the joint axis (world), `q̇, q̈` the joint's rates, `r = o_i − o_p`:
    ///
    /// - revolute: `ω_i = ω_p + s·q̇`, `α_i = α_p + s·q̈ + ω_p × s·q̇`, `v_i = v_p + ω_p × r`,
    ///   `a_i = a_p + α_p × r + ω_p × (ω_p × r)` (the joint's origin is fixed on the parent);
    /// - prismatic: `ω_i = ω_p`, `α_i = α_p`, `v_i = v_p + ω_p × r + s·q̇`,
    ///   `a_i = a_p + α_p × r + ω_p × (ω_p × r) + 2·ω_p × s·q̇ + s·q̈`.
    ///
    /// # Panics
    /// If `poses`, `qd` or `qdd` has the wrong length.
    pub fn body_motions_into(
        &self,
        poses: &[Isometry3<f64>],
        qd: &[f64],
        qdd: &[f64],
        out: &mut Vec<RigidMotion>,
    ) {
        assert_eq!(poses.len(), self.bodies.len(), "poses has the wrong length");
        assert!(qd.len() == self.ndofs() && qdd.len() == self.ndofs());
        out.clear();
        out.push(RigidMotion {
            origin: poses[0].translation.vector,
            ..RigidMotion::default()
        });
        for (i, body) in self.bodies.iter().enumerate().skip(1) {
            let origin = poses[i].translation.vector;
            let Some(j) = body.parent_joint else {
                out.push(RigidMotion {
                    origin,
                    ..RigidMotion::default()
                });
                continue;
            };
            let joint = &self.joints[j];
            let p = out[joint.parent];
            let (dof, factor) = self.joint_dof(j);
            let (rate, rate_dot) = if dof == usize::MAX {
                (0.0, 0.0)
            } else {
                (factor * qd[dof], factor * qdd[dof])
            };
            let s = (poses[joint.parent] * joint.origin).rotation * joint.axis.into_inner();
            let r = origin - p.origin;
            let mut m = RigidMotion {
                origin,
                omega: p.omega,
                alpha: p.alpha,
                velocity: p.velocity + p.omega.cross(&r),
                accel: p.accel_at(&origin),
            };
            match joint.kind {
                JointKind::Revolute | JointKind::Continuous => {
                    m.omega += s * rate;
                    m.alpha += s * rate_dot + p.omega.cross(&(s * rate));
                }
                JointKind::Prismatic => {
                    m.velocity += s * rate;
                    m.accel += p.omega.cross(&(s * rate)) * 2.0 + s * rate_dot;
                }
            }
            out.push(m);
        }
    }
}

/// Reusable buffers of the kinematics: joint values, body poses and one 6×n Jacobian (see
/// [`RobotModel::body_poses_with`]). Sized on first use; no allocation after that.
#[derive(Debug, Clone, Default)]
pub struct KinematicsScratch {
    values: Vec<f64>,
    poses: Vec<Isometry3<f64>>,
    /// Each joint's frame in the world, `pose(parent)·origin`, as of the last poses.
    frames: Vec<Isometry3<f64>>,
    jacobian: Matrix6xX<f64>,
}

impl KinematicsScratch {
    /// The joint frames in the world (`pose(parent)·origin`, joint order) of the last
    /// [`RobotModel::body_poses_with`] into this scratch.
    pub fn joint_frames(&self) -> &[Isometry3<f64>] {
        &self.frames
    }
}

/// The 6-vector pose error `[p_target − p; log(R_target·R⁻¹)]`.
pub fn pose_error(target: &Isometry3<f64>, current: &Isometry3<f64>) -> nalgebra::Vector6<f64> {
    let dp = target.translation.vector - current.translation.vector;
    let dr = orientation_error(&target.rotation, &current.rotation);
    nalgebra::Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact where the arithmetic is exact (a zero determinant, a translation by a product)
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn z() -> Unit<Vector3<f64>> {
        Vector3::z_axis()
    }

    #[test]
    fn revolute_motion_is_a_rotation_about_the_axis() {
        // Rotating e_x by θ about z gives (cos θ, sin θ, 0); the origin does not move.
        let theta = 0.7;
        let m = joint_motion(JointKind::Revolute, &z(), theta);
        let p = m * Point3::new(1.0, 0.0, 0.0);
        assert_relative_eq!(
            p.coords,
            Vector3::new(theta.cos(), theta.sin(), 0.0),
            epsilon = 1e-15
        );
        assert_relative_eq!(m.translation.vector.norm(), 0.0);
        // Continuous joints move the same way.
        assert_eq!(m, joint_motion(JointKind::Continuous, &z(), theta));
    }

    #[test]
    fn prismatic_motion_is_a_translation_along_the_axis() {
        let m = joint_motion(JointKind::Prismatic, &z(), 0.25);
        assert_eq!(m.translation.vector, Vector3::new(0.0, 0.0, 0.25));
        assert_eq!(m.rotation, UnitQuaternion::identity());
    }

    #[test]
    fn orientation_error_is_the_rotation_vector_the_short_way() {
        // A rotation of 0.3 rad about x, from either sign of the quaternion.
        let axis = Vector3::x_axis();
        let target = UnitQuaternion::from_axis_angle(&axis, 0.3);
        let current = UnitQuaternion::identity();
        assert_relative_eq!(
            orientation_error(&target, &current),
            Vector3::new(0.3, 0.0, 0.0),
            epsilon = 1e-15
        );
        let flipped = UnitQuaternion::new_unchecked(-target.into_inner());
        assert_relative_eq!(
            orientation_error(&flipped, &current),
            Vector3::new(0.3, 0.0, 0.0),
            epsilon = 1e-15
        );
        // 350° one way is 10° the other.
        let far = UnitQuaternion::from_axis_angle(&axis, 350f64.to_radians());
        assert_relative_eq!(
            orientation_error(&far, &current).x,
            -10f64.to_radians(),
            epsilon = 1e-12
        );
        // Antisymmetric in its arguments.
        assert_relative_eq!(
            orientation_error(&current, &target),
            -orientation_error(&target, &current),
            epsilon = 1e-15
        );
    }

    #[test]
    fn pose_error_stacks_translation_and_rotation() {
        let target = Isometry3::from_parts(
            Translation3::new(1.0, 2.0, 3.0),
            UnitQuaternion::from_axis_angle(&z(), 0.2),
        );
        let e = pose_error(&target, &Isometry3::identity());
        assert_relative_eq!(
            e,
            nalgebra::Vector6::new(1.0, 2.0, 3.0, 0.0, 0.0, 0.2),
            epsilon = 1e-15
        );
    }

    #[test]
    fn manipulability_is_sqrt_det_of_jjt() {
        // J = [I₆ scaled by s] (six independent columns): √det(s²·I) = s⁶.
        let s = 0.5;
        let j = Matrix6xX::from_fn(6, |r, c| if r == c { s } else { 0.0 });
        assert_relative_eq!(manipulability(&j), s.powi(6), epsilon = 1e-15);
        // Five columns cannot span six directions: singular.
        let j5 = Matrix6xX::from_fn(5, |r, c| if r == c { 1.0 } else { 0.0 });
        assert_eq!(manipulability(&j5), 0.0);
    }
}
