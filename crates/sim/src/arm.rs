//! The arm in Rapier: a reduced-coordinate multibody with motor-driven joints.
//!
//! [`ArmSim`] owns the mutable physics state of one [`RobotModel`]: a Rapier world with the
//! root body fixed at the model's base pose and one dynamic body per moving model body, joined
//! by multibody joints. Every actuated joint has a position motor,
//!
//! ```text
//!   τ_i = k_i·(q_target,i − q_i) + d_i·(q̇_target,i − q̇_i),   |τ_i| ≤ effort limit
//! ```
//!
//! with `k_i` in N·m/rad (N/m for prismatic joints) and `d_i` in N·m·s/rad. Over a step `h`
//! the law is backward Euler, `τ = k·(q* + h·q̇* − q_{n+1}) + d·(q̇* − q̇_{n+1})`, and
//! [`ArmOptions::motors`] chooses how it is solved (see [`MotorSolver`]): by default exactly,
//! as an implicit joint spring-damper inside the multibody's own factorization, with the
//! constraint solver's `ForceBased` motor row taking over a joint whose torque nears its
//! effort limit. Mimic joints are held to their leader by a holonomic coupling. Rapier's
//! hidden default joint damping is set to zero, bodies never sleep, and the links do not
//! collide with each other.
//!
//! Gravity compensation applies, every step, the force `−m_i·g` at each moving body's centre
//! of mass. Its generalized force is `Σ_i J_v,iᵀ·(−m_i·g) = τ_g`, exactly the holding torque of
//! [`RobotModel::gravity_torque`] at the current configuration: it acts as joint torques would,
//! and it does not consume the motors' effort limits.

use std::sync::Arc;

use nalgebra::{DVector, Isometry3, Matrix3, UnitQuaternion, Vector3};
use rapier3d_f64::dynamics::{
    GenericJointBuilder, JointAxesMask, JointAxis, MassProperties, MotorModel,
    MultibodyDofCoupling, MultibodyJointHandle, RigidBodyBuilder, RigidBodyHandle,
};
use rapier3d_f64::math::Matrix;
use rapier3d_f64::pipeline::PhysicsWorld;

use crate::convert::{from_pose, from_vec, to_pose, to_vec};
use crate::error::{Result, invalid};
use crate::model::{JointKind, JointRole, RobotModel, STANDARD_GRAVITY};

/// Options of the physical arm; each default is stated on its field.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmOptions {
    /// Physics time step \[s\]. Default: 1e-3 (1 kHz).
    pub timestep: f64,
    /// Gravity \[m/s²\]. Default: (0, 0, −9.81).
    pub gravity: Vector3<f64>,
    /// Motor stiffness `k` of every actuated joint \[N·m/rad or N/m\]. Default: 1e5.
    pub motor_stiffness: f64,
    /// Motor damping `d` \[N·m·s/rad or N·s/m\]; `None` (the default) gives each joint the
    /// critical damping `2·√(k·M_ii(q0))` of its own inertia at the initial configuration.
    pub motor_damping: Option<f64>,
    /// Apply gravity compensation every step. Default: true.
    pub gravity_compensation: bool,
    /// Enforce the URDF position limits in the solver. Default: true.
    pub joint_limits: bool,
    /// Give each body colliders from its URDF `<collision>` elements (boxes, cylinders, spheres;
    /// meshes as their convex hulls), massless (density 0). Default: false — only the tool's
    /// contact matters to the force loop, and links brushing the wall would add rigid contacts
    /// the paper's model does not have.
    pub link_colliders: bool,
    /// Collisions between non-adjacent links of the arm (adjacent links never collide).
    /// Default: false.
    pub self_collisions: bool,
    /// Rapier's inner PGS iterations per solver iteration. Default: 8. They solve the rows of
    /// the constraint solver (joint limits, mimic couplings, contacts of link colliders, and
    /// the motors as rows: [`MotorSolver::Pgs`], or a joint near its effort cap); a step with
    /// no row runs none. Rows of a chain are coupled through the mass matrix: with the motors
    /// as rows, Rapier's default (1) left the static deflection under gravity 2 % off
    /// `K⁻¹·τ_g` on the srs7 arm, and 8 bring it to 1e-11 rad.
    pub pgs_iterations: usize,
    /// Rapier's solver substeps per physics step (`num_solver_iterations`): each rebuilds
    /// the multibody's mass matrix and its factorization. Default: 4 (Rapier's).
    pub substeps: usize,
    /// How the motor law is solved. Default: [`MotorSolver::Implicit`].
    pub motors: MotorSolver,
    /// How the multibody's velocity-product forces (Coriolis, centrifugal, gyroscopic) are
    /// integrated. Default: [`Coriolis::Explicit`].
    pub coriolis: Coriolis,
}

/// How the velocity-product forces `C(q, q̇)·q̇` of the arm's dynamics enter a step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Coriolis {
    /// Evaluated at the step's start velocity, `q̇_n`: the step solves with the one
    /// factorization of `M + h·D + h²·K` that the constraints use. The difference from
    /// [`Coriolis::SemiImplicit`] per step is `h²·C·q̈` (with `C` their derivative in `q̇`),
    /// negligible where `h·|q̇|` ≪ 1 rad: the bundled scenarios reach `|q̇|` = 5.4 rad/s
    /// (`h·|q̇|` = 5e-3 rad, on the approach), and their paper metrics agree with
    /// semi-implicit ones to 4–6 significant digits, at a quarter less work per step.
    #[default]
    Explicit,
    /// Rapier's own: `C` is added to the step's mass matrix, `(M + h·D + h·C)·Δq̇ = …`, which
    /// stays stable at high joint rates, at the cost of a second mass matrix, its
    /// factorization and `C`'s per-link products every step.
    SemiImplicit,
}

/// How the joint motors' backward-Euler spring-damper law
/// `τ = k·(q* + h·q̇* − q_{n+1}) + d·(q̇* − q̇_{n+1})`, `|τ| ≤ τ_max`, is solved each step.
///
/// Both solve the same law; they differ in how exactly and at what cost. With several solver
/// substeps per step, `h` is the substep, for both.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotorSolver {
    /// Exactly, in the multibody's own linear solve: each joint whose predicted torque is
    /// within [`IMPLICIT_MOTOR_CAP_FRACTION`] of its effort cap gets Rapier's implicit joint
    /// spring, stiffness `k` at rest position `q* + h·q̇* + (d/k)·q̇*`, and the joint damping
    /// `d`. Rapier integrates the spring at `q_{n+1} = q_n + h·q̇_{n+1}` and the damping at
    /// `q̇_{n+1}` (their `h²·k + h·d` on the mass matrix's diagonal), which is the law above
    /// term by term. A joint whose predicted torque, `k·(q* + h·q̇* − q_n − h·q̇_n) + d·(q̇* −
    /// q̇_n)`, is beyond that fraction of its cap is solved by [`MotorSolver::Pgs`]'s row
    /// that step, which clamps it at the cap. Cheaper than the rows (no solver row, no
    /// iteration) and converged where 8 PGS iterations are not quite.
    #[default]
    Implicit,
    /// Rapier's `ForceBased` motor: a soft velocity row per joint in the constraint solver,
    /// `q̇ → q̇* + k/(k·h + d)·(q* − q_n)` with compliance `1/(k·h² + d·h)` and its impulse
    /// clamped at `h·τ_max`, solved by projected Gauss–Seidel (`pgs_iterations`), coupled
    /// through the mass matrix.
    Pgs,
}

/// The fraction of a joint's effort cap above which [`MotorSolver::Implicit`] hands the
/// joint to the clamping row for the step: the torque is predicted from the step's start
/// (`q̇_n` for `q̇_{n+1}`), so the margin covers what it can change within one step.
pub const IMPLICIT_MOTOR_CAP_FRACTION: f64 = 0.5;

impl Default for ArmOptions {
    fn default() -> Self {
        Self {
            timestep: 1e-3,
            gravity: STANDARD_GRAVITY,
            motor_stiffness: 1e5,
            motor_damping: None,
            gravity_compensation: true,
            joint_limits: true,
            link_colliders: false,
            self_collisions: false,
            pgs_iterations: 8,
            substeps: 4,
            motors: MotorSolver::default(),
            coriolis: Coriolis::default(),
        }
    }
}

/// Where a model joint lives in the multibody.
#[derive(Debug, Clone, Copy)]
struct JointSlot {
    /// Multibody link id of the joint's child body.
    link: usize,
    /// Index of the joint's coordinate in the multibody's generalized vectors.
    assembly: usize,
    /// Rapier axis and its index in the joint's spatial coordinates.
    axis: JointAxis,
    coord: usize,
}

/// A wrench applied to a body for the next step: a force at a world point, and a torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AppliedWrench {
    /// Body index.
    pub body: usize,
    /// Force \[N\], world frame.
    pub force: Vector3<f64>,
    /// Point of application \[m\], world frame.
    pub point: Vector3<f64>,
    /// Pure torque \[N·m\], world frame.
    pub torque: Vector3<f64>,
}

/// The arm's physical state: a Rapier world holding the multibody.
pub struct ArmSim {
    model: Arc<RobotModel>,
    /// The Rapier world (public for advanced use: adding walls, colliders, queries).
    pub world: PhysicsWorld,
    body_handles: Vec<RigidBodyHandle>,
    slots: Vec<JointSlot>,
    handle: MultibodyJointHandle,
    stiffness: Vec<f64>,
    damping: Vec<f64>,
    options: ArmOptions,
    wrenches: Vec<AppliedWrench>,
    /// Bodies that carried a queued wrench in the last step (their forces are reset in the
    /// next one), and those that carry one in this step.
    wrenched: Vec<bool>,
    wrenched_now: Vec<bool>,
    time: f64,
}

/// A copy of the arm's whole state: the Rapier sets (bodies, colliders, joints, islands, the
/// broad and narrow phases with their contact manifolds) cloned, the pipelines' workspaces
/// (which hold no state a step reads) fresh, configured as `ArmSim::world` does. A clone
/// steps on bit for bit as the original would (the Python `Sim.state()` rests on this).
impl Clone for ArmSim {
    fn clone(&self) -> Self {
        let w = &self.world;
        let mut world = PhysicsWorld {
            gravity: w.gravity,
            integration_parameters: w.integration_parameters,
            islands: w.islands.clone(),
            broad_phase: w.broad_phase.clone(),
            narrow_phase: w.narrow_phase.clone(),
            bodies: w.bodies.clone(),
            colliders: w.colliders.clone(),
            impulse_joints: w.impulse_joints.clone(),
            multibody_joints: w.multibody_joints.clone(),
            soft_bodies: w.soft_bodies.clone(),
            ..PhysicsWorld::new()
        };
        world.physics_pipeline.counters.disable();
        Self {
            model: Arc::clone(&self.model),
            world,
            body_handles: self.body_handles.clone(),
            slots: self.slots.clone(),
            handle: self.handle,
            stiffness: self.stiffness.clone(),
            damping: self.damping.clone(),
            options: self.options.clone(),
            wrenches: self.wrenches.clone(),
            wrenched: self.wrenched.clone(),
            wrenched_now: self.wrenched_now.clone(),
            time: self.time,
        }
    }
}

impl std::fmt::Debug for ArmSim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ArmSim")
            .field("robot", &self.model.name)
            .field("time", &self.time)
            .field("positions", &self.positions().as_slice())
            .finish()
    }
}

fn to_mat(m: &Matrix3<f64>) -> Matrix {
    Matrix::from_cols(
        to_vec(&m.column(0).into_owned()),
        to_vec(&m.column(1).into_owned()),
        to_vec(&m.column(2).into_owned()),
    )
}

/// A massless Rapier collider for a URDF collision element (meshes as convex hulls); `None`
/// for a degenerate mesh whose hull cannot be built.
fn collider_for(shape: &crate::model::Shape) -> Option<rapier3d_f64::geometry::Collider> {
    use crate::model::Geometry;
    use rapier3d_f64::geometry::ColliderBuilder;
    let (builder, pose) = match &shape.geometry {
        Geometry::Box { size } => (
            ColliderBuilder::cuboid(size.x / 2.0, size.y / 2.0, size.z / 2.0),
            shape.pose,
        ),
        // Rapier's cylinders run along y, URDF's along z.
        Geometry::Cylinder { radius, length } => (
            ColliderBuilder::cylinder(length / 2.0, *radius),
            shape.pose
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        ),
        Geometry::Sphere { radius } => (ColliderBuilder::ball(*radius), shape.pose),
        Geometry::Mesh { vertices, .. } => {
            let points: Vec<_> = vertices.iter().map(|v| to_vec(&v.coords)).collect();
            (ColliderBuilder::convex_hull(&points)?, shape.pose)
        }
    };
    Some(builder.position(to_pose(&pose)).density(0.0).build())
}

impl ArmSim {
    /// Builds the arm at generalized coordinates `q0`, at rest, motors targeting `q0`.
    pub fn new(model: Arc<RobotModel>, q0: &[f64], options: ArmOptions) -> Result<Self> {
        let n = model.ndofs();
        let values = Self::checked_values(&model, q0, &options)?;
        let mut world = Self::world(&options)?;
        let body_handles = Self::insert_bodies(&mut world, &model);
        let k = options.motor_stiffness;
        let handle = Self::insert_joints(&mut world, &model, &body_handles, &options)?;
        if options.link_colliders {
            for (i, body) in model.bodies.iter().enumerate() {
                for shape in &body.collisions {
                    if let Some(c) = collider_for(shape) {
                        world.insert_collider(c, Some(body_handles[i]));
                    }
                }
            }
        }

        let mut sim = Self {
            slots: Vec::new(),
            stiffness: vec![k; n],
            damping: vec![0.0; n],
            model: model.clone(),
            world,
            body_handles,
            handle,
            options,
            wrenches: Vec::new(),
            wrenched: vec![false; model.bodies.len()],
            wrenched_now: vec![false; model.bodies.len()],
            time: 0.0,
        };
        sim.finish_setup(&values)?;
        let damping = match sim.options.motor_damping {
            Some(d) => vec![d; n],
            None => {
                let m = model.mass_matrix(q0);
                (0..n).map(|i| 2.0 * (k * m[(i, i)]).sqrt()).collect()
            }
        };
        sim.damping = damping;
        sim.set_targets(q0, &vec![0.0; n])?;
        for i in 1..model.bodies.len() {
            sim.reset_body_forces(i);
        }
        Ok(sim)
    }

    /// The joint values of `q0` after checking `q0` and the options.
    fn checked_values(model: &RobotModel, q0: &[f64], options: &ArmOptions) -> Result<Vec<f64>> {
        let n = model.ndofs();
        if q0.len() != n {
            return Err(invalid(
                "q0",
                format!(
                    "has {} entries, the robot has {n} generalized coordinates",
                    q0.len()
                ),
            ));
        }
        if let Some((i, _)) = q0.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(invalid(
                "q0",
                format!("entry {i} ({}) is not finite", model.dof_names()[i]),
            ));
        }
        if !(options.timestep.is_finite() && options.timestep > 0.0) {
            return Err(invalid("timestep", "must be finite and > 0"));
        }
        if !(options.motor_stiffness.is_finite() && options.motor_stiffness > 0.0) {
            return Err(invalid("motor_stiffness", "must be finite and > 0"));
        }
        if let Some(d) = options.motor_damping
            && !(d.is_finite() && d >= 0.0)
        {
            return Err(invalid("motor_damping", "must be finite and >= 0"));
        }
        if !options.gravity.iter().all(|g| g.is_finite()) {
            return Err(invalid("gravity", "must be finite"));
        }
        let values = model.joint_values(q0);
        for (j, joint) in model.joints.iter().enumerate() {
            if options.joint_limits && !joint.within_limits(values[j]) {
                return Err(invalid(
                    "q0",
                    format!(
                        "joint '{}' at {} is outside its limits [{}, {}]",
                        joint.name, values[j], joint.lower, joint.upper
                    ),
                ));
            }
        }

        Ok(values)
    }

    /// An empty Rapier world stepped as the options say.
    fn world(options: &ArmOptions) -> Result<PhysicsWorld> {
        let mut world = PhysicsWorld::new();
        world.gravity = to_vec(&options.gravity);
        world.integration_parameters.dt = options.timestep;
        if options.pgs_iterations == 0 {
            return Err(invalid("pgs_iterations", "must be >= 1"));
        }
        world.integration_parameters.num_internal_pgs_iterations = options.pgs_iterations;
        if options.substeps == 0 {
            return Err(invalid("substeps", "must be >= 1"));
        }
        world.integration_parameters.num_solver_iterations = options.substeps;
        // Rapier's step statistics (constraint and contact counts, summed every step) are not
        // read by forcetrack; they cost ~2 % of a step.
        world.physics_pipeline.counters.disable();

        Ok(world)
    }

    /// One Rapier body per model body (the root fixed), at the zero configuration.
    fn insert_bodies(world: &mut PhysicsWorld, model: &RobotModel) -> Vec<RigidBodyHandle> {
        let n = model.ndofs();
        let poses0 = model.body_poses(&vec![0.0; n]);
        let mut body_handles = Vec::with_capacity(model.bodies.len());
        for (i, body) in model.bodies.iter().enumerate() {
            let builder = if i == 0 {
                RigidBodyBuilder::fixed()
            } else {
                RigidBodyBuilder::dynamic()
                    .additional_mass_properties(MassProperties::with_inertia_matrix(
                        to_vec(&body.com),
                        body.mass,
                        to_mat(&body.inertia),
                    ))
                    .linear_damping(0.0)
                    .angular_damping(0.0)
            };
            body_handles
                .push(world.insert_body(builder.pose(to_pose(&poses0[i])).can_sleep(false)));
        }

        body_handles
    }

    /// The multibody joints with their limits and position motors (stiffness
    /// `motor_stiffness`, capped at the URDF effort); the multibody's first joint.
    fn insert_joints(
        world: &mut PhysicsWorld,
        model: &RobotModel,
        body_handles: &[RigidBodyHandle],
        options: &ArmOptions,
    ) -> Result<MultibodyJointHandle> {
        let k = options.motor_stiffness;
        let mut first = None;
        for joint in &model.joints {
            // Rapier's joint frames put the free axis on their x axis: rotate x onto the URDF
            // axis in both frames, so that X_child = X_parent·origin·M(q).
            let ra =
                UnitQuaternion::rotation_between(&Vector3::x(), &joint.axis).unwrap_or_else(|| {
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
                });
            let frame1 = joint.origin * Isometry3::from_parts(Default::default(), ra);
            let frame2 = Isometry3::from_parts(Default::default(), ra);
            let (mask, axis) = match joint.kind {
                JointKind::Revolute | JointKind::Continuous => {
                    (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX)
                }
                JointKind::Prismatic => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX),
            };
            let mut b = GenericJointBuilder::new(mask)
                .local_frame1(to_pose(&frame1))
                .local_frame2(to_pose(&frame2))
                .contacts_enabled(false);
            if options.joint_limits && joint.lower.is_finite() && joint.upper.is_finite() {
                b = b.limits(axis, [joint.lower, joint.upper]);
            }
            if let JointRole::Actuated { .. } = joint.role {
                b = b
                    .motor_model(axis, MotorModel::ForceBased)
                    .set_motor(axis, 0.0, 0.0, k, 0.0);
                if joint.effort_limit.is_finite() {
                    b = b.motor_max_force(axis, joint.effort_limit);
                }
            }
            let h = world
                .multibody_joints
                .insert(
                    body_handles[joint.parent],
                    body_handles[joint.child],
                    b.build(),
                    true,
                )
                .ok_or_else(|| {
                    invalid(
                        "robot",
                        format!("Rapier refused joint '{}' (a loop?)", joint.name),
                    )
                })?;
            first.get_or_insert(h);
        }
        let handle = first
            .ok_or_else(|| invalid("robot", format!("'{}' has no movable joint", model.name)))?;

        Ok(handle)
    }

    /// Resolves the multibody layout, zeroes the hidden damping, adds mimic couplings and
    /// puts the joints at `values`.
    fn finish_setup(&mut self, values: &[f64]) -> Result<()> {
        let (mb, _) = self
            .world
            .multibody_joints
            .get_mut(self.handle)
            .ok_or_else(|| invalid("robot", "multibody missing"))?;
        // Before the first step the root is still a free joint: resolve it now.
        mb.forward_kinematics(&self.world.bodies, true);
        mb.damping_mut().fill(0.0);
        mb.set_self_contacts_enabled(self.options.self_collisions);
        mb.set_implicit_coriolis(self.options.coriolis == Coriolis::SemiImplicit);
        let mut slots = Vec::with_capacity(self.model.joints.len());
        for joint in &self.model.joints {
            let link_id = self
                .world
                .multibody_joints
                .rigid_body_link(self.body_handles[joint.child])
                .ok_or_else(|| {
                    invalid(
                        "robot",
                        format!("joint '{}' is not in the multibody", joint.name),
                    )
                })?
                .id;
            let (mb, _) = self
                .world
                .multibody_joints
                .get_mut(self.handle)
                .ok_or_else(|| invalid("robot", "multibody missing"))?;
            let link = mb
                .link(link_id)
                .ok_or_else(|| invalid("robot", "link missing"))?;
            let (axis, coord) = match joint.kind {
                JointKind::Prismatic => (JointAxis::LinX, 0),
                _ => (JointAxis::AngX, 3),
            };
            slots.push(JointSlot {
                link: link_id,
                assembly: link.assembly_id(),
                axis,
                coord,
            });
        }
        let (mb, _) = self
            .world
            .multibody_joints
            .get_mut(self.handle)
            .ok_or_else(|| invalid("robot", "multibody missing"))?;
        for (j, joint) in self.model.joints.iter().enumerate() {
            if let JointRole::Mimic {
                leader,
                multiplier,
                offset,
            } = joint.role
            {
                mb.add_dof_coupling(MultibodyDofCoupling {
                    link1: slots[leader].link,
                    dof1: 0,
                    axis1: slots[leader].coord,
                    link2: slots[j].link,
                    dof2: 0,
                    axis2: slots[j].coord,
                    coeff: multiplier,
                    offset,
                });
            }
        }
        let mut disp = vec![0.0; mb.ndofs()];
        for (slot, v) in slots.iter().zip(values) {
            disp[slot.assembly] = *v;
        }
        mb.apply_displacements(&disp);
        mb.forward_kinematics(&self.world.bodies, false);
        mb.update_rigid_bodies(&mut self.world.bodies, false);
        // Rapier derives the bodies' effective masses during its first step; do it now so that
        // the multibody's mass matrix is right before any step (queries, the first solve).
        for &h in &self.body_handles {
            let colliders = &self.world.colliders;
            self.world.bodies[h].recompute_mass_properties_from_colliders(colliders);
        }
        self.slots = slots;
        Ok(())
    }

    /// The robot model.
    pub fn model(&self) -> &Arc<RobotModel> {
        &self.model
    }

    /// The options it was built with.
    pub fn options(&self) -> &ArmOptions {
        &self.options
    }

    /// Simulated time \[s\].
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Rapier handle of a model body.
    pub fn body_handle(&self, body: usize) -> RigidBodyHandle {
        self.body_handles[body]
    }

    /// Motor stiffness and damping of each generalized coordinate.
    pub fn motor_gains(&self) -> (&[f64], &[f64]) {
        (&self.stiffness, &self.damping)
    }

    fn multibody(&self) -> &rapier3d_f64::dynamics::Multibody {
        // The handle was checked at construction and the multibody is never removed.
        match self.world.multibody_joints.get(self.handle) {
            Some((mb, _)) => mb,
            None => unreachable!("the arm's multibody exists for the life of ArmSim"),
        }
    }

    fn multibody_mut(&mut self) -> &mut rapier3d_f64::dynamics::Multibody {
        match self.world.multibody_joints.get_mut(self.handle) {
            Some((mb, _)) => mb,
            None => unreachable!("the arm's multibody exists for the life of ArmSim"),
        }
    }

    /// Current generalized coordinates `q`.
    pub fn positions(&self) -> DVector<f64> {
        let mut q = DVector::zeros(self.model.ndofs());
        self.positions_into(q.as_mut_slice());
        q
    }

    /// Current value of every model joint (mimic followers included).
    pub fn joint_values(&self) -> Vec<f64> {
        let mb = self.multibody();
        self.slots
            .iter()
            .map(|s| {
                mb.link(s.link)
                    .map_or(f64::NAN, |l| l.joint().coords()[s.coord])
            })
            .collect()
    }

    /// Current generalized velocities `q̇`.
    pub fn velocities(&self) -> DVector<f64> {
        let mut v = DVector::zeros(self.model.ndofs());
        self.velocities_into(v.as_mut_slice());
        v
    }

    /// World pose of a model body, as Rapier has it.
    pub fn body_pose(&self, body: usize) -> Isometry3<f64> {
        from_pose(self.world.bodies[self.body_handles[body]].position())
    }

    /// Caps the motor force (torque) of generalized coordinate `dof` at `max` \[N·m or N\]
    /// (`f64::INFINITY`: no cap), e.g. a weak-motor fault; the URDF effort limit is the cap a
    /// new arm starts with.
    pub fn set_motor_max_force(&mut self, dof: usize, max: f64) -> Result<()> {
        let Some(&j) = self.model.dof_joints.get(dof) else {
            return Err(invalid("dof", format!("no generalized coordinate {dof}")));
        };
        if max.is_nan() || max < 0.0 {
            return Err(invalid(
                "max motor force",
                format!("must be >= 0, got {max}"),
            ));
        }
        let s = self.slots[j];
        if let Some(link) = self.multibody_mut().link_mut(s.link) {
            link.joint.data.set_motor_max_force(s.axis, max);
        }
        Ok(())
    }

    /// Sets every motor's target position and velocity.
    pub fn set_targets(&mut self, q: &[f64], qd: &[f64]) -> Result<()> {
        let n = self.model.ndofs();
        if q.len() != n || qd.len() != n {
            return Err(invalid(
                "motor targets",
                format!("need {n} positions and velocities"),
            ));
        }
        if !q.iter().chain(qd).all(|v| v.is_finite()) {
            return Err(invalid("motor targets", "must be finite"));
        }
        // Borrow the fields apart (no per-step buffer): the multibody mutably, the layout and
        // the gains shared.
        let Some((mb, _)) = self.world.multibody_joints.get_mut(self.handle) else {
            return Err(invalid("arm", "the multibody is gone"));
        };
        for (dof, &j) in self.model.dof_joints.iter().enumerate() {
            let s = self.slots[j];
            if let Some(link) = mb.link_mut(s.link) {
                link.joint.data.set_motor(
                    s.axis,
                    q[dof],
                    qd[dof],
                    self.stiffness[dof],
                    self.damping[dof],
                );
            }
        }
        Ok(())
    }

    /// Adds a wrench to apply during the next step only.
    pub fn apply_wrench(&mut self, wrench: AppliedWrench) {
        self.wrenches.push(wrench);
    }

    /// Advances one physics step: applies gravity compensation and the queued wrenches, steps
    /// Rapier, and clears the wrenches.
    pub fn step(&mut self) {
        // Rapier's user forces persist between steps: each moving body holds its gravity
        // compensation from the last reset, and only the bodies that carried a wrench in the
        // last step or carry one in this one are reset (touching a body marks it modified,
        // which Rapier then processes).
        self.wrenched_now.fill(false);
        for w in &self.wrenches {
            if let Some(flag) = self.wrenched_now.get_mut(w.body) {
                *flag = true;
            }
        }
        for i in 1..self.model.bodies.len() {
            if self.wrenched[i] || self.wrenched_now[i] {
                self.reset_body_forces(i);
            }
        }
        std::mem::swap(&mut self.wrenched, &mut self.wrenched_now);
        for w in self.wrenches.drain(..) {
            let rb = &mut self.world.bodies[self.body_handles[w.body]];
            rb.add_force_at_point(to_vec(&w.force), to_vec(&w.point), false);
            rb.add_torque(to_vec(&w.torque), false);
        }
        if self.options.motors == MotorSolver::Implicit {
            self.place_implicit_motors();
        }
        self.world.step();
        self.time += self.options.timestep;
    }

    /// Sets a moving body's force to its gravity compensation alone (`−m·g` at its centre of
    /// mass, if enabled) and its torque to zero.
    fn reset_body_forces(&mut self, body: usize) {
        let g = self.options.gravity;
        let rb = &mut self.world.bodies[self.body_handles[body]];
        rb.reset_forces(false);
        rb.reset_torques(false);
        if self.options.gravity_compensation {
            rb.add_force(to_vec(&(-g * self.model.bodies[body].mass)), false);
        }
    }

    /// [`MotorSolver::Implicit`]: gives each actuated joint, for the coming step, either the
    /// implicit spring-damper equal to its motor law or (near its effort cap) the motor row.
    /// The motor's targets, gains and cap stay where [`Self::set_targets`] and
    /// [`Self::set_motor_max_force`] keep them, in the joint's motor.
    fn place_implicit_motors(&mut self) {
        // The law holds over each solver substep, as the row's does.
        let h = self.options.timestep / self.options.substeps.max(1) as f64;
        let Some((mb, _)) = self.world.multibody_joints.get_mut(self.handle) else {
            return;
        };
        for &j in &self.model.dof_joints {
            let s = self.slots[j];
            let v = mb.generalized_velocity()[s.assembly];
            let Some(link) = mb.link_mut(s.link) else {
                continue;
            };
            let q = link.joint.coords()[s.coord];
            let data = &mut link.joint.data;
            let m = data.motors[s.axis as usize];
            let (k, d) = (m.stiffness, m.damping);
            // The row clamps q̇* so as not to cross a limit within the step: so does the spring.
            let mut qd = m.target_vel;
            if data.limit_axes.contains(s.axis.into()) {
                let l = data.limits[s.axis as usize];
                // max/min, not clamp: no panic on a NaN coordinate (the watchdog reports it).
                qd = qd.max((l.min - q) / h).min((l.max - q) / h);
            }
            let tau = k * (m.target_pos + h * qd - q - h * v) + d * (qd - v);
            let exact = k > 0.0 && tau.abs() <= IMPLICIT_MOTOR_CAP_FRACTION * m.max_force;
            if exact {
                data.motor_axes.remove(s.axis.into());
                link.joint
                    .set_spring(s.coord, k, m.target_pos + h * qd + d / k * qd);
            } else {
                data.motor_axes.insert(s.axis.into());
                link.joint.set_spring(s.coord, 0.0, 0.0);
            }
            mb.damping_mut()[s.assembly] = if exact { d } else { 0.0 };
        }
    }

    /// Rapier's own 6×ndofs body Jacobian (rows linear, angular; columns in `q` order), for
    /// cross-checking the model's kinematics. Measured on rapier3d-f64 0.36.1: it is the
    /// Jacobian of the link's joint anchor (here the body frame origin), not of its centre of
    /// mass; shift it with `J_lin − [c − o]×·J_ω` for the COM.
    pub fn rapier_body_jacobian(&self, body: usize) -> nalgebra::Matrix6xX<f64> {
        let mb = self.multibody();
        let mut out = nalgebra::Matrix6xX::zeros(self.model.ndofs());
        let Some(link) = self
            .world
            .multibody_joints
            .rigid_body_link(self.body_handles[body])
        else {
            return out;
        };
        let jac = mb.body_jacobian(link.id);
        for (dof, &j) in self.model.dof_joints.iter().enumerate() {
            out.set_column(dof, &jac.column(self.slots[j].assembly));
        }
        out
    }

    /// Index of each generalized coordinate in the multibody's generalized vectors.
    fn dof_assemblies(&self) -> Vec<usize> {
        self.model
            .dof_joints
            .iter()
            .map(|&j| self.slots[j].assembly)
            .collect()
    }

    /// Rapier's `diag(M⁻¹)` (its LU factor of the joint-space mass matrix) in `q` order, at the
    /// current configuration.
    pub fn rapier_inverse_inertia_diagonal(&mut self) -> DVector<f64> {
        let slots = self.dof_assemblies();
        let n = self.model.ndofs();
        let bodies = &self.world.bodies;
        let Some((mb, _)) = self.world.multibody_joints.get_mut(self.handle) else {
            return DVector::from_element(n, f64::NAN);
        };
        let d = mb.dof_inverse_inertia(bodies);
        DVector::from_iterator(n, slots.iter().map(|&a| d[a]))
    }

    /// Rapier's joint-space mass matrix `M` (the multibody's composite-rigid-body assembly,
    /// at the current configuration with no damping or spring terms: `h = 0`), rows and
    /// columns in `q` order. The arm has no kinematic dof, so Rapier's order is the assembly's.
    pub fn rapier_mass_matrix(&mut self) -> nalgebra::DMatrix<f64> {
        let _ = self.rapier_inverse_inertia_diagonal();
        let slots = self.dof_assemblies();
        let n = self.model.ndofs();
        let m = self.multibody().augmented_mass();
        nalgebra::DMatrix::from_fn(n, n, |r, c| m[(slots[r], slots[c])])
    }

    /// Rapier's inverse joint-space mass matrix `M⁻¹` (solved with its LU factor, assembled at
    /// the current configuration with no damping terms), rows and columns in `q` order.
    pub fn rapier_inverse_mass_matrix(&mut self) -> nalgebra::DMatrix<f64> {
        // Refreshes the factorization at dt = 0 (M without dt·damping terms).
        let _ = self.rapier_inverse_inertia_diagonal();
        let n = self.model.ndofs();
        let slots = self.dof_assemblies();
        let mb = self.multibody();
        let total = mb.ndofs();
        let lu = mb.inv_augmented_mass();
        let mut out = nalgebra::DMatrix::from_element(n, n, f64::NAN);
        for (c, &a) in slots.iter().enumerate() {
            let mut e = DVector::zeros(total);
            e[a] = 1.0;
            if lu.solve_mut(&mut e) {
                for (r, &b) in slots.iter().enumerate() {
                    out[(r, c)] = e[b];
                }
            }
        }
        out
    }

    /// World position of a body's centre of mass, as Rapier has it.
    pub fn body_com(&self, body: usize) -> Vector3<f64> {
        let rb = &self.world.bodies[self.body_handles[body]];
        from_vec(rb.center_of_mass())
    }
}

impl ArmSim {
    /// Writes the current generalized coordinates into `out` (no allocation).
    pub fn positions_into(&self, out: &mut [f64]) {
        let mb = self.multibody();
        for (o, &j) in out.iter_mut().zip(&self.model.dof_joints) {
            let s = self.slots[j];
            *o = mb
                .link(s.link)
                .map_or(f64::NAN, |l| l.joint().coords()[s.coord]);
        }
    }

    /// Writes the current generalized velocities into `out` (no allocation).
    pub fn velocities_into(&self, out: &mut [f64]) {
        let v = self.multibody().generalized_velocity();
        for (o, &j) in out.iter_mut().zip(&self.model.dof_joints) {
            *o = v[self.slots[j].assembly];
        }
    }
}

/// Each joint's motor torque against its URDF effort limit over a run.
///
/// Rapier reports no motor impulse for multibody joints, so the torque is computed from the
/// motor law it solves. Its force-based motor is a soft velocity constraint, `q̇ → q̇* +
/// k/(k·h + d)·(q* − q_n)` with compliance `1/(k·h² + d·h)` over a step `h`, whose impulse
/// over the step is the implicit spring-damper with the target carried along by its
/// velocity, `τ = k·(q* + h·q̇* − q_{n+1}) + d·(q̇* − q̇_{n+1})`: evaluated here after each
/// step, with that step's targets, it is the torque the motor asked for. Rapier clamps the motor at the URDF
/// effort (the motor's `max_force`), so a demand above it is time spent saturated. Gravity
/// is compensated outside the motors (an external force on each body, the paper's ideal
/// compensation); a real drive carries it too, so the monitor also keeps the peak of
/// `|τ + τ_g(q)|`, with `τ_g` the model's gravity torque, sampled every
/// [`EffortMonitor::GRAVITY_EVERY`] steps.
#[derive(Debug, Clone)]
pub struct EffortMonitor {
    names: Vec<String>,
    limits: Vec<f64>,
    stiffness: Vec<f64>,
    damping: Vec<f64>,
    gravity: Option<Vector3<f64>>,
    dt: f64,
    q: Vec<f64>,
    qd: Vec<f64>,
    peak: Vec<f64>,
    peak_with_gravity: Vec<f64>,
    saturated_steps: Vec<usize>,
    longest: Vec<usize>,
    current: Vec<usize>,
    first: Vec<Option<usize>>,
    last: Vec<Option<usize>>,
    /// The motor-law torque of the last recorded step (0 before the first).
    torque: Vec<f64>,
    steps: usize,
    /// The sampled gravity torque and the buffers that compute it (no allocation per step).
    tau_g: nalgebra::DVector<f64>,
    kinematics: crate::model::KinematicsScratch,
}

/// One joint's record from an [`EffortMonitor`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JointEffort {
    /// The joint (generalized coordinate) name.
    pub joint: String,
    /// URDF `<limit effort>` \[N·m or N\] (infinite when the URDF gives none).
    pub effort_limit: f64,
    /// Largest motor-law torque \[N·m or N\].
    pub peak_motor_torque: f64,
    /// Largest `|τ + τ_g|` (motor plus the gravity the model compensates) \[N·m or N\].
    pub peak_with_gravity: f64,
    /// Time the motor law asked for more than the effort limit \[s\] (Rapier clamped it).
    pub saturated_s: f64,
    /// The longest single stretch of saturation \[s\].
    pub longest_saturation_s: f64,
    /// End time of the first and of the last saturated step \[s\].
    pub saturated_between_s: Option<[f64; 2]>,
}

impl JointEffort {
    /// Whether the motor saturated at all.
    pub fn saturated(&self) -> bool {
        self.saturated_s > 0.0
    }
}

impl EffortMonitor {
    /// Steps between two samples of the gravity torque (it changes with the configuration
    /// only, slowly; a sample costs a forward kinematics and a Jacobian per body).
    pub const GRAVITY_EVERY: usize = 50;

    /// A monitor for `arm`'s motors, with its gains and the URDF effort limits.
    pub fn new(arm: &ArmSim) -> Self {
        let model = arm.model();
        let n = model.ndofs();
        let (k, d) = arm.motor_gains();
        Self {
            names: model.dof_names().into_iter().map(str::to_string).collect(),
            limits: model
                .dof_joints
                .iter()
                .map(|&j| model.joints[j].effort_limit)
                .collect(),
            stiffness: k.to_vec(),
            damping: d.to_vec(),
            gravity: arm
                .options()
                .gravity_compensation
                .then_some(arm.options().gravity),
            dt: arm.options().timestep,
            q: vec![0.0; n],
            qd: vec![0.0; n],
            peak: vec![0.0; n],
            peak_with_gravity: vec![0.0; n],
            saturated_steps: vec![0; n],
            longest: vec![0; n],
            current: vec![0; n],
            first: vec![None; n],
            last: vec![None; n],
            torque: vec![0.0; n],
            steps: 0,
            tau_g: nalgebra::DVector::zeros(n),
            kinematics: crate::model::KinematicsScratch::default(),
        }
    }

    /// Records the step just taken: `arm` after the step, the motor targets it stepped with.
    pub fn record(&mut self, arm: &ArmSim, q_target: &[f64], qd_target: &[f64]) {
        arm.positions_into(&mut self.q);
        arm.velocities_into(&mut self.qd);
        let tau_g = match self.gravity {
            Some(g) if self.steps.is_multiple_of(Self::GRAVITY_EVERY) => {
                arm.model()
                    .gravity_torque_with(&self.q, &g, &mut self.kinematics, &mut self.tau_g);
                Some(&self.tau_g)
            }
            _ => None,
        };
        for i in 0..self.q.len() {
            let tau = self.stiffness[i] * (q_target[i] + self.dt * qd_target[i] - self.q[i])
                + self.damping[i] * (qd_target[i] - self.qd[i]);
            self.torque[i] = tau;
            let a = tau.abs();
            if a.is_finite() {
                self.peak[i] = self.peak[i].max(a);
            }
            if let Some(tg) = &tau_g {
                let total = (tau + tg[i]).abs();
                if total.is_finite() {
                    self.peak_with_gravity[i] = self.peak_with_gravity[i].max(total);
                }
            }
            if a > self.limits[i] {
                self.saturated_steps[i] += 1;
                self.current[i] += 1;
                self.longest[i] = self.longest[i].max(self.current[i]);
                self.first[i].get_or_insert(self.steps);
                self.last[i] = Some(self.steps);
            } else {
                self.current[i] = 0;
            }
        }
        self.steps += 1;
    }

    /// Each joint's motor-law torque over the last recorded step \[N·m or N\] (what the
    /// motor asked for, before Rapier's clamp at the effort limit; 0 before the first step).
    pub fn last_torques(&self) -> &[f64] {
        &self.torque
    }

    /// Steps recorded.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Each joint's record so far.
    pub fn report(&self) -> Vec<JointEffort> {
        (0..self.names.len())
            .map(|i| JointEffort {
                joint: self.names[i].clone(),
                effort_limit: self.limits[i],
                peak_motor_torque: self.peak[i],
                peak_with_gravity: self.peak_with_gravity[i],
                saturated_s: self.saturated_steps[i] as f64 * self.dt,
                longest_saturation_s: self.longest[i] as f64 * self.dt,
                saturated_between_s: self.first[i]
                    .zip(self.last[i])
                    .map(|(a, b)| [(a + 1) as f64 * self.dt, (b + 1) as f64 * self.dt]),
            })
            .collect()
    }
}
