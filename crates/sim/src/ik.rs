//! Damped-least-squares inverse kinematics and the inner position loop.
//!
//! Both work on the controlled chain of a tool frame (the generalized coordinates that move
//! it) and on the *commanded* configuration: the inner loop is the paper's position loop
//! (Fig. 1/Fig. 3) turning the compliant tool pose `X_c` into joint motor targets, and the
//! motors make the physical arm follow.
//!
//! One differential step, with `J` the 6×m chain Jacobian of the tool frame and `e` the
//! 6-vector pose error `[p_c − p; log(R_c·Rᵀ)]`:
//!
//! ```text
//!   J⁺_λ = Jᵀ·(J·Jᵀ + λ²·I)⁻¹,   λ² = λ0²·(1 − (w/w0)²) for w < w0, else 0 (w: manipulability)
//!   Δq   = J⁺_λ·e + (I − J⁺_λ·J)·k_n·(q_posture − q)
//! ```
//!
//! and each joint is clamped to its limits (minus a margin). The damping vanishes away from
//! singularities, so steps are exact Gauss-Newton steps there.

use nalgebra::{Isometry3, Matrix6, Matrix6xX, Point3, Vector6};

use crate::error::{Result, SimError, invalid};
use crate::model::{BodyFrame, KinematicsScratch, RobotModel, pose_error};

/// Options of the IK; each default is stated on its field.
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    /// Maximum damping `λ0` of the damped least squares \[m\]. Default: 0.05.
    pub max_damping: f64,
    /// Manipulability below which damping sets in, `w0` \[m³\]. Default: 1e-4.
    pub manipulability_threshold: f64,
    /// Null-space posture gain `k_n` per step (0..1). Default: 0.02.
    pub posture_gain: f64,
    /// The posture (all generalized coordinates) the redundancy is pulled towards; `None`
    /// (default): the seed of [`solve`], the initial configuration of [`InnerLoop`].
    pub posture: Option<Vec<f64>>,
    /// Distance kept from each joint limit \[rad or m\]. Default: 0.01.
    pub limit_margin: f64,
    /// Solver: maximum iterations. Default: 500.
    pub max_iterations: usize,
    /// Solver: position tolerance \[m\]. Default: 1e-10.
    pub position_tolerance: f64,
    /// Solver: orientation tolerance \[rad\]. Default: 1e-9.
    pub orientation_tolerance: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            max_damping: 0.05,
            manipulability_threshold: 1e-4,
            posture_gain: 0.02,
            posture: None,
            limit_margin: 0.01,
            max_iterations: 500,
            position_tolerance: 1e-10,
            orientation_tolerance: 1e-9,
        }
    }
}

/// The kinematic problem: a model, a tool frame and the chain that moves it.
#[derive(Debug, Clone)]
pub struct Chain {
    /// The tool frame.
    pub tool: BodyFrame,
    /// Generalized coordinates moved by the IK (the chain to the tool), in `q` order.
    pub dofs: Vec<usize>,
    limits: Vec<(f64, f64)>,
    posture: Vec<f64>,
    scratch: StepScratch,
}

/// The buffers of one [`Chain::step`], sized for the chain: a step allocates nothing.
#[derive(Debug, Clone, Default)]
struct StepScratch {
    kinematics: KinematicsScratch,
    /// The tool frame's 6×n Jacobian over all generalized coordinates.
    full: Matrix6xX<f64>,
    /// Its chain columns, 6×m.
    jac: Matrix6xX<f64>,
    /// `(J·Jᵀ + λ²·I)⁻ᵀ·J`, the transpose of the damped pseudo-inverse `J⁺_λ`, 6×m.
    pinv_t: Matrix6xX<f64>,
    /// The step `Δq` and the posture pull, m each.
    dq: Vec<f64>,
    pull: Vec<f64>,
}

impl StepScratch {
    fn new(ndofs: usize, m: usize) -> Self {
        Self {
            kinematics: KinematicsScratch::default(),
            full: Matrix6xX::zeros(ndofs),
            jac: Matrix6xX::zeros(m),
            pinv_t: Matrix6xX::zeros(m),
            dq: vec![0.0; m],
            pull: vec![0.0; m],
        }
    }
}

impl Chain {
    /// The chain of `tool` on `model`, with the posture from `options`.
    pub fn new(model: &RobotModel, tool: BodyFrame, options: &IkOptions) -> Result<Self> {
        let dofs = model.chain_dofs(tool.body);
        if dofs.is_empty() {
            return Err(invalid("tool", "no movable joint moves the tool frame"));
        }
        let all = model.dof_limits();
        let limits: Vec<(f64, f64)> = dofs.iter().map(|&d| all[d]).collect();
        let scratch = StepScratch::new(model.ndofs(), dofs.len());
        let mut chain = Self {
            tool,
            dofs,
            limits,
            posture: Vec::new(),
            scratch,
        };
        match &options.posture {
            Some(p) => chain.set_posture(p)?,
            None => chain.posture = chain.limits.iter().map(|_| 0.0).collect(),
        }
        Ok(chain)
    }

    /// Sets the null-space posture from a full configuration.
    pub fn set_posture(&mut self, q: &[f64]) -> Result<()> {
        let needed = self.dofs.iter().max().map_or(0, |m| m + 1);
        if q.len() < needed {
            return Err(invalid(
                "posture",
                format!("has {} entries, needs {needed}", q.len()),
            ));
        }
        self.posture = self.dofs.iter().map(|&d| q[d]).collect();
        Ok(())
    }
    /// Tool pose and the 6×m chain Jacobian at `q` (full generalized coordinates).
    pub fn pose_and_jacobian(
        &self,
        model: &RobotModel,
        q: &[f64],
    ) -> (Isometry3<f64>, Matrix6xX<f64>) {
        let mut scratch = StepScratch::new(model.ndofs(), self.dofs.len());
        let pose = self.pose_and_jacobian_with(model, q, &mut scratch);
        (pose, scratch.jac)
    }

    /// The tool pose; its chain Jacobian into `scratch.jac` (no allocation).
    fn pose_and_jacobian_with(
        &self,
        model: &RobotModel,
        q: &[f64],
        scratch: &mut StepScratch,
    ) -> Isometry3<f64> {
        // Sized at construction; resized only if the model or the chain's dofs changed since.
        let m = self.dofs.len();
        if scratch.full.ncols() != model.ndofs() {
            scratch.full = Matrix6xX::zeros(model.ndofs());
        }
        if scratch.jac.ncols() != m || scratch.dq.len() != m {
            let kinematics = std::mem::take(&mut scratch.kinematics);
            *scratch = StepScratch {
                kinematics,
                full: std::mem::take(&mut scratch.full),
                ..StepScratch::new(0, m)
            };
        }
        let pose =
            model.body_poses_with(q, &mut scratch.kinematics)[self.tool.body] * self.tool.pose;
        scratch.full.fill(0.0);
        model.add_point_jacobian_in(
            scratch.kinematics.joint_frames(),
            self.tool.body,
            &Point3::from(pose.translation.vector),
            &mut scratch.full,
        );
        // The chain's columns, in chain order (column-major: one 6-entry block per column).
        let full = scratch.full.as_slice();
        for (dst, &d) in scratch
            .jac
            .as_mut_slice()
            .chunks_exact_mut(6)
            .zip(&self.dofs)
        {
            dst.copy_from_slice(&full[6 * d..6 * d + 6]);
        }
        pose
    }

    /// One damped-least-squares step towards `target` from `q`, in place; returns the pose
    /// error before the step. Allocates nothing (the chain holds its buffers).
    pub fn step(
        &mut self,
        model: &RobotModel,
        q: &mut [f64],
        target: &Isometry3<f64>,
        options: &IkOptions,
    ) -> Vector6<f64> {
        // Taken out for the step (an empty scratch holds no heap memory) and put back.
        let mut scratch = std::mem::take(&mut self.scratch);
        let e = self.step_with(model, q, target, options, &mut scratch);
        self.scratch = scratch;
        e
    }

    fn step_with(
        &self,
        model: &RobotModel,
        q: &mut [f64],
        target: &Isometry3<f64>,
        options: &IkOptions,
        s: &mut StepScratch,
    ) -> Vector6<f64> {
        let pose = self.pose_and_jacobian_with(model, q, s);
        let e = pose_error(target, &pose);
        let m = self.dofs.len();
        let jac = &s.jac;
        // J·Jᵀ, one triangle summed over the columns in order, then mirrored (the same sums).
        let mut jjt = Matrix6::<f64>::zeros();
        for col in jac.as_slice().chunks_exact(6).take(m) {
            for k in 0..6 {
                for r in k..6 {
                    jjt[(r, k)] += col[r] * col[k];
                }
            }
        }
        for k in 0..6 {
            for r in k + 1..6 {
                jjt[(k, r)] = jjt[(r, k)];
            }
        }
        // J·Jᵀ is symmetric positive semi-definite: one Cholesky factor gives both the
        // manipulability w = √det(J·Jᵀ) = Π L_ii and, where no damping is needed, the solve.
        let plain = jjt.cholesky();
        let w = plain.as_ref().map_or(0.0, |c| {
            c.l_dirty().diagonal().iter().product::<f64>().abs()
        });
        let w0 = options.manipulability_threshold;
        let lambda2 = if w < w0 {
            options.max_damping.powi(2) * (1.0 - (w / w0).powi(2))
        } else {
            0.0
        };
        let factor = match plain {
            Some(c) if lambda2 == 0.0 => Some(c),
            _ => (jjt + Matrix6::identity() * lambda2).cholesky(),
        };
        let Some(factor) = factor else {
            return e;
        };
        // J⁺_λ = Jᵀ·(J·Jᵀ + λ²·I)⁻¹, kept transposed: pinv_t = (J·Jᵀ + λ²·I)⁻¹·J.
        s.pinv_t.copy_from(jac);
        factor.solve_mut(&mut s.pinv_t);
        // Δq = J⁺_λ·e + (I − J⁺_λ·J)·pull, the projector applied as pull − J⁺_λ·(J·pull).
        for c in 0..m {
            s.dq[c] = (0..6).map(|k| s.pinv_t[(k, c)] * e[k]).sum();
        }
        if options.posture_gain > 0.0 {
            for (c, (&d, &p)) in self.dofs.iter().zip(&self.posture).enumerate() {
                s.pull[c] = options.posture_gain * (p - q[d]);
            }
            let mut jp = Vector6::zeros();
            for c in 0..m {
                jp += jac.column(c) * s.pull[c];
            }
            for c in 0..m {
                let back: f64 = (0..6).map(|k| s.pinv_t[(k, c)] * jp[k]).sum();
                s.dq[c] += s.pull[c] - back;
            }
        }
        // Keep every joint inside its limits minus the margin (a joint at its limit stops
        // there; the others go on, and the next step re-plans around it).
        for (c, &d) in self.dofs.iter().enumerate() {
            let (lo, hi) = self.limits[c];
            let (lo, hi) = (lo + options.limit_margin, hi - options.limit_margin);
            let next = q[d] + s.dq[c];
            q[d] = if next > hi {
                hi.max(q[d].min(next))
            } else if next < lo {
                lo.min(q[d].max(next))
            } else {
                next
            };
        }
        e
    }
}

/// Solves for a configuration putting the tool at `target`, starting from `seed`.
///
/// Iterates [`Chain::step`] until the position error is below `position_tolerance` and the
/// orientation error below `orientation_tolerance`, with the posture task off in the last
/// iterations so that it cannot hold the solution off target. Fails with
/// [`SimError::Unreachable`] (naming the residual) if the target is out of reach or the
/// limits forbid it.
pub fn solve(
    model: &RobotModel,
    chain: &Chain,
    target: &Isometry3<f64>,
    seed: &[f64],
    options: &IkOptions,
) -> Result<Vec<f64>> {
    if seed.len() != model.ndofs() {
        return Err(invalid(
            "seed",
            format!(
                "has {} entries, the robot has {}",
                seed.len(),
                model.ndofs()
            ),
        ));
    }
    if !(target.translation.vector.iter().all(|v| v.is_finite())
        && target.rotation.coords.iter().all(|v| v.is_finite()))
    {
        return Err(invalid("target", "is not finite"));
    }
    let (q, dp, dr) = descend(model, chain, target, seed, options)?;
    if dp <= options.position_tolerance && dr <= options.orientation_tolerance {
        return Ok(q);
    }
    Err(SimError::Unreachable {
        message: format!(
            "tool target at [{:.4}, {:.4}, {:.4}] m: best residual {dp:.3e} m, {dr:.3e} rad after {} iterations (out of reach or beyond the joint limits)",
            target.translation.x,
            target.translation.y,
            target.translation.z,
            options.max_iterations
        ),
    })
}

/// The damped least-squares descent of [`solve`] from `seed`, without its verdict: the
/// configuration reached (inside the joint limits, less their margin) and its position \[m\]
/// and orientation \[rad\] residuals.
pub fn descend(
    model: &RobotModel,
    chain: &Chain,
    target: &Isometry3<f64>,
    seed: &[f64],
    options: &IkOptions,
) -> Result<(Vec<f64>, f64, f64)> {
    let mut chain = chain.clone();
    if options.posture.is_none() {
        chain.set_posture(seed)?;
    }
    let mut q = seed.to_vec();
    let half = options.max_iterations / 2;
    for it in 0..options.max_iterations {
        let opts = if it < half {
            options.clone()
        } else {
            IkOptions {
                posture_gain: 0.0,
                ..options.clone()
            }
        };
        let last = chain.step(model, &mut q, target, &opts);
        let (dp, dr) = (
            last.fixed_rows::<3>(0).norm(),
            last.fixed_rows::<3>(3).norm(),
        );
        if dp <= options.position_tolerance
            && dr <= options.orientation_tolerance
            && it >= half.min(10)
        {
            return Ok((q, dp, dr));
        }
    }
    let (pose, _) = chain.pose_and_jacobian(model, &q);
    let e = pose_error(target, &pose);
    let (dp, dr) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
    Ok((q, dp, dr))
}

/// Which seed [`solve_with_retries`] started from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeedUsed {
    /// The seed given.
    Given,
    /// The `n`-th (from 1) of the deterministic quasi-random seeds.
    Retry(usize),
}

/// [`solve`] from `seed`, then, if that does not reach `target`, from `retries`
/// deterministic quasi-random seeds inside the joint limits (a Halton sequence, one prime
/// base per joint; unlimited joints over [−π, π]), keeping the best residual. Returns the
/// configuration and the seed that reached the target; the error says how close the best
/// got and whether position or orientation is the problem.
pub fn solve_with_retries(
    model: &RobotModel,
    chain: &Chain,
    target: &Isometry3<f64>,
    seed: &[f64],
    options: &IkOptions,
    retries: usize,
) -> Result<(Vec<f64>, SeedUsed)> {
    match solve(model, chain, target, seed, options) {
        Ok(q) => return Ok((q, SeedUsed::Given)),
        Err(SimError::Unreachable { .. }) => {}
        Err(e) => return Err(e),
    }
    // Beyond the arm's reach no seed helps: the tool point stays within the sum of the link
    // lengths past the first joint (plus the prismatic strokes and the tool offset).
    let joints = model.chain_joints(chain.tool.body);
    if let Some(&first) = joints.first() {
        let poses = model.body_poses(seed);
        let j0 = &model.joints[first];
        let base = (poses[j0.parent] * j0.origin).translation.vector;
        let reach: f64 = joints[1..]
            .iter()
            .map(|&j| model.joints[j].origin.translation.vector.norm())
            .chain(joints.iter().map(|&j| match model.joints[j].kind {
                crate::model::JointKind::Prismatic => {
                    model.joints[j].lower.abs().max(model.joints[j].upper.abs())
                }
                _ => 0.0,
            }))
            .sum::<f64>()
            + chain.tool.pose.translation.vector.norm();
        let distance = (target.translation.vector - base).norm();
        if distance.is_finite() && reach.is_finite() && distance > reach * (1.0 + 1e-9) + 1e-9 {
            return Err(SimError::Unreachable {
                message: format!(
                    "tool target at [{:.4}, {:.4}, {:.4}] m is {distance:.4} m from the arm's first joint, beyond its reach of {reach:.4} m: the position is off (move the start or the robot's base)",
                    target.translation.x, target.translation.y, target.translation.z
                ),
            });
        }
    }
    const PRIMES: [u32; 16] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];
    let halton = |mut i: u32, base: u32| {
        let (mut f, mut r) = (1.0, 0.0);
        while i > 0 {
            f /= f64::from(base);
            r += f * f64::from(i % base);
            i /= base;
        }
        r
    };
    let limits = model.dof_limits();
    let (_, d0p, d0r) = descend(model, chain, target, seed, options)?;
    let mut best = (d0p, d0r, 0usize);
    for n in 1..=retries {
        let candidate: Vec<f64> = limits
            .iter()
            .enumerate()
            .map(|(j, &(lo, hi))| {
                let (lo, hi) = if lo.is_finite() && hi.is_finite() {
                    (lo, hi)
                } else {
                    (-std::f64::consts::PI, std::f64::consts::PI)
                };
                // Kept 2 % inside the limits: a seed on a limit stalls the descent there.
                let u = halton(n as u32, PRIMES[j % PRIMES.len()]);
                lo + (hi - lo) * (0.02 + 0.96 * u)
            })
            .collect();
        // Screened with a fifth of the iterations; a seed that comes close is polished with
        // the full descent (this keeps a hopeless target's cost near 7 full descents).
        let screen = IkOptions {
            max_iterations: (options.max_iterations / 5).max(1),
            ..options.clone()
        };
        let (mut q, mut dp, mut dr) = descend(model, chain, target, &candidate, &screen)?;
        if dp < 1e-3 && dr < 1e-2 {
            (q, dp, dr) = descend(model, chain, target, &q, options)?;
        }
        if dp <= options.position_tolerance && dr <= options.orientation_tolerance {
            return Ok((q, SeedUsed::Retry(n)));
        }
        let score = dp / options.position_tolerance + dr / options.orientation_tolerance;
        if score < best.0 / options.position_tolerance + best.1 / options.orientation_tolerance {
            best = (dp, dr, n);
        }
    }
    let (dp, dr, n) = best;
    let problem = match (
        dp > options.position_tolerance,
        dr > options.orientation_tolerance,
    ) {
        (true, true) => "both the position and the orientation are off",
        (true, false) => "the position is off (the orientation was reached)",
        _ => "the orientation is off (the position was reached)",
    };
    Err(SimError::Unreachable {
        message: format!(
            "tool target at [{:.4}, {:.4}, {:.4}] m not reached from the seed nor from {retries} quasi-random seeds inside the joint limits: the best ({}) got within {dp:.3e} m and {dr:.3e} rad (tolerances {:.0e} m, {:.0e} rad): {problem}",
            target.translation.x,
            target.translation.y,
            target.translation.z,
            if n == 0 {
                "the given seed".to_string()
            } else {
                format!("retry seed {n}")
            },
            options.position_tolerance,
            options.orientation_tolerance
        ),
    })
}

/// The inner position loop: each physics step, one IK step from the commanded configuration
/// towards the (held) compliant tool pose; the commanded configuration and its rate become
/// the joint motor targets.
#[derive(Debug, Clone)]
pub struct InnerLoop {
    chain: Chain,
    options: IkOptions,
    command: Vec<f64>,
    /// The command before the step (reused: no allocation per step).
    before: Vec<f64>,
    /// The last step's targets (reused).
    targets: MotorTargets,
}

/// Joint motor targets for one physics step.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorTargets {
    /// Target positions (all generalized coordinates).
    pub positions: Vec<f64>,
    /// Target velocities (velocity feed-forward).
    pub velocities: Vec<f64>,
    /// Pose error of the commanded configuration before this step.
    pub error: Vector6<f64>,
}

impl InnerLoop {
    /// Starts commanding `q0` (also the null-space posture unless `options.posture` is set).
    pub fn new(mut chain: Chain, options: IkOptions, q0: &[f64]) -> Result<Self> {
        if options.posture.is_none() {
            chain.set_posture(q0)?;
        }
        Ok(Self {
            chain,
            options,
            command: q0.to_vec(),
            before: q0.to_vec(),
            targets: MotorTargets {
                positions: q0.to_vec(),
                velocities: vec![0.0; q0.len()],
                error: Vector6::zeros(),
            },
        })
    }

    /// The chain.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The commanded configuration.
    pub fn command(&self) -> &[f64] {
        &self.command
    }

    /// One physics step of length `dt` towards `target`: returns the motor targets (held
    /// in the loop until the next step). The step is scaled down, direction kept, so that no
    /// joint exceeds its URDF velocity limit.
    pub fn update(
        &mut self,
        model: &RobotModel,
        target: &Isometry3<f64>,
        dt: f64,
    ) -> &MotorTargets {
        self.before.copy_from_slice(&self.command);
        let before = &self.before;
        let error = self
            .chain
            .step(model, &mut self.command, target, &self.options);
        let excess = self
            .chain
            .dofs
            .iter()
            .map(|&d| {
                let limit = model.joints[model.dof_joints[d]].velocity_limit;
                (self.command[d] - before[d]).abs() / (limit * dt)
            })
            .fold(0.0, f64::max);
        if excess > 1.0 {
            for &d in &self.chain.dofs {
                self.command[d] = before[d] + (self.command[d] - before[d]) / excess;
            }
        }
        let t = &mut self.targets;
        for ((v, a), b) in t.velocities.iter_mut().zip(&self.command).zip(before) {
            *v = (a - b) / dt;
        }
        t.positions.copy_from_slice(&self.command);
        t.error = error;
        &self.targets
    }
}
