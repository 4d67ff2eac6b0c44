//! The bundled arm: kinematics against hand computation, finite differences and Rapier;
//! physics against closed-form statics; the inner loop in free space.

use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;

use forcetrack::control::reference::MotionProfile;
use forcetrack::sim::ik::{Chain, IkOptions, InnerLoop, solve};
use forcetrack::sim::model::{manipulability, orientation_error};
use forcetrack::sim::nalgebra::{
    DVector, Isometry3, Point3, Translation3, UnitQuaternion, Vector3,
};
use forcetrack::sim::robots::{SRS7_TOOL_FRAME, srs7, srs7_tool};
use forcetrack::sim::urdf::MimicPolicy;
use forcetrack::sim::{ArmOptions, ArmSim, LoaderOptions, MotorSolver, RobotModel};

use crate::assert_close;

/// Shoulder height, upper arm, forearm, wrist centre → tool tip [m] of srs7.
const H: f64 = 0.30;
const L1: f64 = 0.40;
const L2: f64 = 0.39;
const L3: f64 = 0.07 + 0.035 + 0.10;

fn arm() -> Arc<RobotModel> {
    Arc::new(srs7(&LoaderOptions::default()).expect("bundled arm loads"))
}

/// Deterministic pseudo-random configurations inside the limits (xorshift).
fn configurations(model: &RobotModel, n: usize) -> Vec<Vec<f64>> {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            model
                .dof_limits()
                .iter()
                .map(|&(lo, hi)| lo + 0.1 + (hi - lo - 0.2) * next())
                .collect()
        })
        .collect()
}

#[test]
fn bundled_arm_is_the_papers_robot() {
    let m = arm();
    assert_eq!(m.ndofs(), 7);
    assert_close(
        m.moving_mass(),
        13.5,
        1e-12,
        "arm mass [kg] (paper: approx. 13.5 kg)",
    );
    // Reach from the shoulder centre to the flange: 0.86 m (paper).
    let flange = m
        .body_frame("flange", Isometry3::identity())
        .expect("flange frame");
    let sensor = m
        .body_frame("ft_sensor", Isometry3::identity())
        .expect("sensor frame");
    let up = m.frame_pose(&[0.0; 7], &sensor);
    assert_close(
        up.translation.z - H,
        0.86,
        1e-12,
        "shoulder to flange at full stretch",
    );
    assert!(m.frame_pose(&[0.0; 7], &flange).translation.z < up.translation.z);
    assert!(m.warnings.is_empty(), "{:?}", m.warnings);
}

#[test]
fn forward_kinematics_matches_hand_computed_poses() {
    let m = arm();
    let tool = srs7_tool(&m).expect("tool frame");
    let tip = |q: &[f64]| m.frame_pose(q, &tool);
    // Tolerance 1e-12 m: a few ulps of lengths of ~1 m.
    let check = |q: [f64; 7], p: [f64; 3], r: UnitQuaternion<f64>, what: &str| {
        let x = tip(&q);
        for (i, pi) in p.iter().enumerate() {
            assert_close(
                x.translation.vector[i],
                *pi,
                1e-12,
                &format!("{what}: tip[{i}]"),
            );
        }
        assert!(
            x.rotation.angle_to(&r) < 1e-12,
            "{what}: orientation off by {}",
            x.rotation.angle_to(&r)
        );
    };
    let ry = |a: f64| UnitQuaternion::from_axis_angle(&Vector3::y_axis(), a);
    let rz = |a: f64| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a);
    check(
        [0.0; 7],
        [0.0, 0.0, H + L1 + L2 + L3],
        UnitQuaternion::identity(),
        "straight up",
    );
    check(
        [0.0, FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0],
        [L1 + L2 + L3, 0.0, H],
        ry(FRAC_PI_2),
        "shoulder pitched 90°",
    );
    check(
        [0.0, 0.0, 0.0, FRAC_PI_2, 0.0, 0.0, 0.0],
        [L2 + L3, 0.0, H + L1],
        ry(FRAC_PI_2),
        "elbow 90°",
    );
    check(
        [FRAC_PI_2, FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, L1 + L2 + L3, H],
        rz(FRAC_PI_2) * ry(FRAC_PI_2),
        "yaw and pitch 90°",
    );
    // A planar configuration: pitches θ2, θ4, θ6 add up in the x-z plane; the flange roll
    // spins the tool about its own axis and leaves the tip in place.
    let (a, b, c, roll) = (0.3, 0.9, -0.6, 1.1);
    check(
        [0.0, a, 0.0, b, 0.0, c, roll],
        [
            L1 * a.sin() + L2 * (a + b).sin() + L3 * (a + b + c).sin(),
            0.0,
            H + L1 * a.cos() + L2 * (a + b).cos() + L3 * (a + b + c).cos(),
        ],
        ry(a + b + c) * rz(roll),
        "planar",
    );
    // Rolling the upper arm by π mirrors the elbow: the same tip as bending it the other way.
    let mirrored = tip(&[0.0, 0.2, std::f64::consts::PI, 0.7, 0.0, 0.0, 0.0]);
    let bent_back = tip(&[0.0, 0.2, 0.0, -0.7, 0.0, 0.0, 0.0]);
    assert!((mirrored.translation.vector - bent_back.translation.vector).norm() < 1e-12);
}

#[test]
fn tool_jacobian_matches_central_finite_differences() {
    let m = arm();
    let tool = srs7_tool(&m).expect("tool frame");
    // h = 1e-6: truncation O(h²)·|∂³FK| ≈ 1e-12, round-off ε/h ≈ 1e-10; the 1e-7 holds
    // with margin.
    let h = 1e-6;
    for q in configurations(&m, 20) {
        let (_, jac) = m.frame_jacobian(&q, &tool);
        for d in 0..m.ndofs() {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[d] += h;
            qm[d] -= h;
            let (xp, xm) = (m.frame_pose(&qp, &tool), m.frame_pose(&qm, &tool));
            let v = (xp.translation.vector - xm.translation.vector) / (2.0 * h);
            let w = orientation_error(&xp.rotation, &xm.rotation) / (2.0 * h);
            for r in 0..3 {
                assert_close(jac[(r, d)], v[r], 1e-7, &format!("linear J[{r},{d}]"));
                assert_close(jac[(r + 3, d)], w[r], 1e-7, &format!("angular J[{r},{d}]"));
            }
        }
    }
}

#[test]
fn model_kinematics_and_mass_matrix_agree_with_rapier() {
    let m = arm();
    for q in configurations(&m, 8) {
        let mut sim = ArmSim::new(m.clone(), &q, ArmOptions::default()).expect("builds");
        let poses = m.body_poses(&q);
        let jacs = m.com_jacobians(&q);
        for b in 1..m.bodies.len() {
            // Poses: round-off of ~1 m lengths.
            let dp = (poses[b].translation.vector - sim.body_pose(b).translation.vector).norm();
            assert!(dp < 1e-12, "body {b} position differs by {dp:e} m");
            assert!(poses[b].rotation.angle_to(&sim.body_pose(b).rotation) < 1e-12);
            // Rapier's body Jacobian is that of the body frame origin o; shifted to the centre
            // of mass c (v_c = v_o + ω × (c − o)) it is the model's COM Jacobian.
            let rapier = sim.rapier_body_jacobian(b);
            let origin = Point3::from(poses[b].translation.vector);
            let dj = (&m.point_jacobian(&poses, b, &origin) - &rapier)
                .abs()
                .max();
            assert!(dj < 1e-12, "body {b} origin Jacobian differs by {dj:e}");
            let c = poses[b] * Point3::from(m.bodies[b].com);
            assert!(
                (c.coords - sim.body_com(b)).norm() < 1e-12,
                "body {b} COM differs"
            );
            let mut shifted = rapier.clone();
            for d in 0..m.ndofs() {
                let w = Vector3::new(rapier[(3, d)], rapier[(4, d)], rapier[(5, d)]);
                let v = w.cross(&(c - origin));
                for r in 0..3 {
                    shifted[(r, d)] += v[r];
                }
            }
            let dj = (&jacs[b] - shifted).abs().max();
            assert!(dj < 1e-12, "body {b} COM Jacobian differs by {dj:e}");
        }
        // The mass matrix Σ Jᵀ M J is symmetric positive definite …
        let mass = m.mass_matrix(&q);
        assert!((&mass - mass.transpose()).abs().max() < 1e-14);
        let chol = mass.clone().cholesky().expect("positive definite");
        // … and its inverse is Rapier's (solved with Rapier's own LU), to 1e-9 relative.
        let inv = chol.inverse();
        let rapier = sim.rapier_inverse_mass_matrix();
        let scale = inv.abs().max();
        let diff = (&inv - &rapier).abs().max();
        assert!(
            diff <= 1e-9 * scale,
            "M⁻¹ differs from Rapier's by {diff:e} (scale {scale:e})"
        );
        // Manipulability is positive away from singularities.
        let tool = srs7_tool(&m).expect("tool");
        assert!(manipulability(&m.frame_jacobian(&q, &tool).1) > 0.0);
    }
    // … and vanishes at the stretched-out singularity.
    let tool = srs7_tool(&m).expect("tool");
    assert!(manipulability(&m.frame_jacobian(&[0.0; 7], &tool).1) < 1e-12);
}

/// A published arm from `tests/fixtures/robots`, its kinematic and inertial elements only:
/// the `<visual>` and `<collision>` elements are cut from the text (their meshes are not in
/// the fixture) before it is loaded.
fn published(path: &str, options: &LoaderOptions) -> Arc<RobotModel> {
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/robots")
        .join(path);
    let mut text = std::fs::read_to_string(&file).expect("fixture");
    for tag in ["visual", "collision"] {
        let (open, close) = (format!("<{tag}"), format!("</{tag}>"));
        while let Some(start) = text.find(&open) {
            let end = start + text[start..].find(&close).expect("closed") + close.len();
            text.replace_range(start..end, "");
        }
    }
    let model = forcetrack::sim::urdf::load_str(&text, &file, options);
    Arc::new(model.expect("published URDF loads"))
}

#[test]
fn rapier_mass_matrix_is_the_models_on_three_published_arms() {
    // Rapier's multibody builds M by the composite-rigid-body algorithm (vendored patch 15);
    // the model's `mass_matrix` is Σ J_vᵀ·m·J_v + J_ωᵀ·I_world·J_ω from its own kinematics.
    // Both sum the same products in other orders: 1e-12 of the largest entry leaves room for
    // ~1e4 roundings of 1e-16 (measured: a few 1e-15).
    // The Panda's fingers are held half open: Rapier keeps a mimic follower as a dof of its
    // own, coupled by a constraint, where the model folds it into its leader's column, so
    // their matrices agree on the arm, not on the finger rows.
    let hand = LoaderOptions {
        locked_joints: vec![("panda_finger_joint1".into(), 0.02)],
        mimic: MimicPolicy::Lock,
        ..LoaderOptions::default()
    };
    let arms = [
        ("srs7", arm()),
        (
            "iiwa",
            published("kuka_iiwa/model.urdf", &LoaderOptions::default()),
        ),
        ("panda", published("franka_panda/panda.urdf", &hand)),
    ];
    for (name, m) in arms {
        assert_eq!(m.ndofs(), 7, "{name}");
        let mut worst: f64 = 0.0;
        for q in configurations(&m, 20) {
            let mut sim = ArmSim::new(m.clone(), &q, ArmOptions::default()).expect("builds");
            let rapier = sim.rapier_mass_matrix();
            let model = m.mass_matrix(&q);
            let scale = model.abs().max();
            assert!(scale > 1e-3, "{name}: the arm has inertia");
            let rel = (&rapier - &model).abs().max() / scale;
            assert!(
                rel <= 1e-12,
                "{name} at {q:?}: M differs from the model's by {rel:e} of its largest entry"
            );
            assert_eq!(rapier, rapier.transpose(), "{name}: exactly symmetric");
            worst = worst.max(rel);
        }
        eprintln!("{name}: M within {worst:e} (relative) of the model's J^T M J");
    }
}

#[test]
fn gravity_compensation_holds_the_arm() {
    let m = arm();
    let q0 = [0.4, 0.7, -0.3, 1.2, 0.5, -0.8, 0.3];
    let mut sim = ArmSim::new(m.clone(), &q0, ArmOptions::default()).expect("builds");
    let mut worst: f64 = 0.0;
    for _ in 0..2000 {
        sim.step();
        let q = sim.positions();
        worst = worst.max((q - DVector::from_column_slice(&q0)).abs().max());
    }
    // The bound: 1e-6 rad after 2 s at rest (k = 1e5 N·m/rad, critical damping).
    assert!(worst < 1e-6, "joint drift {worst:e} rad");
}

#[test]
fn without_compensation_the_joints_sag_by_the_gravity_torque_over_the_stiffness() {
    // Statics: the motors hold k·(q0 − q) = τ_g(q). The model's τ_g = −Σ J_v,iᵀ·m_i·g must be
    // what Rapier's gravity produces: solve the statics with the model, compare with the
    // settled physics.
    let m = arm();
    let q0 = [0.4, 0.7, -0.3, 1.2, 0.5, -0.8, 0.3];
    let k = 1e5;
    let options = ArmOptions {
        gravity_compensation: false,
        motor_stiffness: k,
        ..ArmOptions::default()
    };
    let mut sim = ArmSim::new(m.clone(), &q0, options).expect("builds");
    for _ in 0..3000 {
        sim.step();
    }
    let mut q = q0.to_vec();
    for _ in 0..50 {
        let tau = m.gravity_torque(&q, &Vector3::new(0.0, 0.0, -9.81));
        q = q0.iter().zip(tau.iter()).map(|(a, t)| a - t / k).collect();
    }
    let sag = DVector::from_column_slice(&q) - DVector::from_column_slice(&q0);
    assert!(sag.abs().max() > 1e-4, "gravity must show: sag {sag}");
    let physics = sim.positions() - DVector::from_column_slice(&q0);
    for i in 0..7 {
        // 1e-8 rad: the settled transient (critically damped, 3 s) and the solver's
        // tolerance, against sags of ~5e-4 rad.
        assert_close(physics[i], sag[i], 1e-8, &format!("sag of joint {i}"));
    }
}

/// The effort monitor's motor law against statics: without gravity compensation the settled
/// motors hold exactly the gravity torque, `τ = k·(q* − q) = τ_g(q)` (the implicit law's
/// velocity terms vanish at rest); with a joint's effort limit below its gravity torque the
/// monitor reports saturation over the whole hold.
#[test]
fn effort_monitor_reads_the_gravity_torque_at_rest() {
    use forcetrack::sim::arm::EffortMonitor;
    let m = arm();
    let q0 = [0.4, 0.7, -0.3, 1.2, 0.5, -0.8, 0.3];
    let options = ArmOptions {
        gravity_compensation: false,
        motor_stiffness: 1e5,
        ..ArmOptions::default()
    };
    let mut sim = ArmSim::new(m.clone(), &q0, options).expect("builds");
    for _ in 0..3000 {
        sim.step();
    }
    let mut monitor = EffortMonitor::new(&sim);
    for _ in 0..100 {
        sim.step();
        monitor.record(&sim, &q0, &[0.0; 7]);
    }
    let tau_g = m.gravity_torque(sim.positions().as_slice(), &Vector3::new(0.0, 0.0, -9.81));
    let report = monitor.report();
    assert_eq!(monitor.steps(), 100);
    for (i, e) in report.iter().enumerate() {
        // 1e-3 N·m: the settled transient (a 1e-8 rad residual at k = 1e5), against gravity
        // torques of up to tens of N·m.
        assert_close(
            e.peak_motor_torque,
            tau_g[i].abs(),
            1e-3,
            &format!("joint {i}"),
        );
        let saturated = tau_g[i].abs() > e.effort_limit;
        assert_eq!(e.saturated(), saturated, "{e:?}");
    }
    assert!(
        tau_g.abs().max() > 1.0,
        "gravity must load the joints: {tau_g}"
    );
}

/// The elbow's trajectory over `steps` after its target moves by `delta` [rad] from `q0`,
/// with its effort capped at `cap` [N·m] and the other joints held.
fn elbow_step(
    m: &Arc<RobotModel>,
    q0: &[f64; 7],
    options: ArmOptions,
    delta: f64,
    cap: f64,
    steps: usize,
) -> Vec<f64> {
    let mut sim = ArmSim::new(m.clone(), q0, options).expect("builds");
    sim.set_motor_max_force(3, cap).expect("cap");
    let mut target = q0.to_vec();
    target[3] += delta;
    sim.set_targets(&target, &[0.0; 7]).expect("targets");
    (0..steps)
        .map(|_| {
            sim.step();
            sim.positions()[3]
        })
        .collect()
}

/// The implicit motors and the effort cap: a joint whose predicted torque passes half its
/// cap is handed to the clamping row for the step. A 0.2 rad step of the elbow capped at
/// 1 N·m: the uncapped motor is there within tens of ms; capped, the elbow moves under its
/// constant cap torque, `Δq ≈ τ_max·t²/(2·M_33)` with the other joints held by their stiff
/// motors, as with Rapier's motor rows (which clamp every step).
#[test]
fn implicit_motors_clamp_at_the_effort_cap_as_the_rows_do() {
    let m = arm();
    let q0 = [0.4, 0.7, -0.3, 1.2, 0.5, -0.8, 0.3];
    let with = |motors| ArmOptions {
        motors,
        substeps: 1,
        ..ArmOptions::default()
    };
    let cap = 1.0;
    let implicit = elbow_step(&m, &q0, with(MotorSolver::Implicit), 0.2, cap, 100);
    let rows = elbow_step(&m, &q0, with(MotorSolver::Pgs), 0.2, cap, 100);
    let free = elbow_step(
        &m,
        &q0,
        with(MotorSolver::Implicit),
        0.2,
        f64::INFINITY,
        100,
    );
    assert!(
        (free[99] - q0[3] - 0.2).abs() < 1e-3,
        "uncapped: the elbow reaches its target, got {}",
        free[99] - q0[3]
    );
    let m33 = m.mass_matrix(&q0)[(3, 3)];
    let dt = ArmOptions::default().timestep;
    for k in [49, 99] {
        // Semi-implicit Euler under a constant acceleration a: Δq_n = a·h²·n(n+1)/2.
        let n = (k + 1) as f64;
        let closed = cap / m33 * dt * dt * n * (n + 1.0) / 2.0;
        let (a, b) = (implicit[k] - q0[3], rows[k] - q0[3]);
        // 1.5 %: in the first ~20 ms the other joints' springs have not yet locked them, and
        // the elbow sees the free arm's smaller inertia 1/(M⁻¹)_33 (half M_33); measured
        // 0.8 % at 50 ms, 0.2 % at 100 ms. The two solvers of the clamp agree to 1e-4 of the
        // motion (measured 1e-6: the rows' 8 PGS iterations are not quite converged).
        assert!(
            (a - closed).abs() <= 0.015 * closed,
            "step {n}: implicit {a} rad, closed form {closed} rad"
        );
        assert!(
            (a - b).abs() <= 1e-4 * closed,
            "step {n}: implicit {a} vs rows {b}"
        );
    }
}

/// The joint limits hold with the implicit motors (their rows are latched once per step,
/// only where a limit is violated): a target 0.35 rad past the elbow's upper limit, at the
/// URDF effort, leaves the elbow at the limit, as with Rapier's motor rows; without limits
/// it goes on to the target.
#[test]
fn joint_limits_hold_against_a_target_past_them() {
    let m = arm();
    let (_, upper) = m.dof_limits()[3];
    let effort = m.joints[m.dof_joints[3]].effort_limit;
    let q0 = [0.4, 0.7, -0.3, upper - 0.05, 0.5, -0.8, 0.3];
    let with = |motors, joint_limits| ArmOptions {
        motors,
        joint_limits,
        substeps: 1,
        ..ArmOptions::default()
    };
    for motors in [MotorSolver::Implicit, MotorSolver::Pgs] {
        let q = elbow_step(&m, &q0, with(motors, true), 0.35, effort, 1000);
        let peak = q.iter().copied().fold(f64::MIN, f64::max);
        // 5 mrad: the limit row is soft (Rapier's default joint softness) and starts a step
        // after the crossing, against the elbow's effort pushing into it (measured 2.1 mrad);
        // the target is 350 mrad past the limit.
        assert!(
            peak <= upper + 5e-3,
            "{motors:?}: elbow peaked at {peak}, limit {upper}"
        );
        assert!(
            (q[999] - upper).abs() <= 1e-6,
            "{motors:?}: elbow held at {}, limit {upper}",
            q[999]
        );
        let free = elbow_step(&m, &q0, with(motors, false), 0.35, effort, 1000);
        assert!(
            free[999] > upper + 0.1,
            "{motors:?}: without limits the elbow passes the limit, got {}",
            free[999]
        );
    }
}

/// Start of the free-space line: tool tip at (0.75, 0, 0.3), pointing along +x (the paper's
/// orientation perpendicular to a wall whose normal is x).
fn line_pose(z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.75, 0.0, z),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2),
    )
}

/// The arm, its tool frame, IK options and chain, and the configuration with the tool at the
/// start of the free-space line.
fn at_line_start() -> (
    Arc<RobotModel>,
    forcetrack::sim::BodyFrame,
    IkOptions,
    Chain,
    Vec<f64>,
) {
    let m = arm();
    let tool = srs7_tool(&m).expect("tool");
    let ik = IkOptions::default();
    let chain = Chain::new(&m, tool, &ik).expect("chain");
    let q0 = solve(
        &m,
        &chain,
        &line_pose(0.3),
        &[0.0, 0.3, 0.0, 1.4, 0.0, 1.0, 0.0],
        &ik,
    )
    .expect("start pose");
    (m, tool, ik, chain, q0)
}

#[test]
fn initial_configuration_is_solved_from_a_tool_pose() {
    let m = arm();
    let tool = srs7_tool(&m).expect("tool");
    let chain = Chain::new(&m, tool, &IkOptions::default()).expect("chain");
    let seed = [0.0, 0.3, 0.0, 1.4, 0.0, 1.0, 0.0];
    let q = solve(&m, &chain, &line_pose(0.3), &seed, &IkOptions::default()).expect("reachable");
    let x = m.frame_pose(&q, &tool);
    assert!((x.translation.vector - line_pose(0.3).translation.vector).norm() < 1e-10);
    assert!(x.rotation.angle_to(&line_pose(0.3).rotation) < 1e-9);
    for (v, (lo, hi)) in q.iter().zip(m.dof_limits()) {
        assert!(*v >= lo && *v <= hi);
    }
    // Out of reach: a clear error, not a panic.
    let far = Isometry3::translation(2.0, 0.0, 0.3);
    let err = solve(&m, &chain, &far, &seed, &IkOptions::default()).expect_err("unreachable");
    assert!(err.to_string().contains("unreachable"), "{err}");
}

#[test]
fn free_space_tracking_of_a_vertical_line() {
    // 0.4 m up at the paper's timing (minimum jerk over 8 s: mean 0.05 m/s, peak 0.094 m/s),
    // 1 kHz physics, motors k = 1e5 N·m/rad with critical damping, velocity feed-forward.
    // Bounds from the issue: 0.1 mm and 1 mrad throughout.
    let (m, tool, ik, chain, q0) = at_line_start();
    let mut sim = ArmSim::new(m.clone(), &q0, ArmOptions::default()).expect("builds");
    let mut inner = InnerLoop::new(chain, ik, &q0).expect("inner loop");
    let motion = MotionProfile {
        start: 0.5,
        duration: 8.0,
        distance: 0.4,
        strokes: 1,
    };
    let dt = sim.options().timestep;
    let (mut worst_p, mut worst_r): (f64, f64) = (0.0, 0.0);
    for k in 0..9000 {
        let t_next = (k + 1) as f64 * dt;
        let target = line_pose(0.3 + motion.position(t_next));
        let cmd = inner.update(&m, &target, dt);
        sim.set_targets(&cmd.positions, &cmd.velocities)
            .expect("finite targets");
        sim.step();
        let x = m.frame_pose(sim.positions().as_slice(), &tool);
        worst_p = worst_p.max((x.translation.vector - target.translation.vector).norm());
        worst_r = worst_r.max(x.rotation.angle_to(&target.rotation));
    }
    assert!(worst_p < 1e-4, "position error {worst_p:e} m");
    assert!(worst_r < 1e-3, "orientation error {worst_r:e} rad");
    let _ = SRS7_TOOL_FRAME;
}

#[test]
fn link_colliders_are_massless_and_adjacent_links_do_not_collide() {
    let m = arm();
    let q0 = [0.4, 0.7, -0.3, 1.2, 0.5, -0.8, 0.3];
    let options = ArmOptions {
        link_colliders: true,
        ..ArmOptions::default()
    };
    let mut sim = ArmSim::new(m.clone(), &q0, options).expect("builds");
    let expected: usize = m.bodies.iter().map(|b| b.collisions.len()).sum();
    assert!(expected >= 4);
    assert_eq!(sim.world.colliders.len(), expected);
    // Massless: Rapier's mass matrix is still the model's.
    let inv = sim.rapier_inverse_mass_matrix();
    let model_inv = m.mass_matrix(&q0).try_inverse().expect("invertible");
    assert!((&inv - &model_inv).abs().max() <= 1e-9 * model_inv.abs().max());
    // Touching neighbours (the shoulder housing and the upper arm overlap at the joint) push
    // nothing: the arm holds as without colliders.
    for _ in 0..1000 {
        sim.step();
    }
    let drift = (sim.positions() - DVector::from_column_slice(&q0))
        .abs()
        .max();
    assert!(drift < 1e-6, "drift {drift:e} rad with link colliders");
}

#[test]
fn inner_loop_respects_joint_velocity_limits() {
    // A target 0.5 m away in one step: the commanded joint rates stay within the URDF limits.
    let (m, _, ik, chain, q0) = at_line_start();
    let mut inner = InnerLoop::new(chain, ik, &q0).expect("inner loop");
    let far = line_pose(0.8);
    for _ in 0..100 {
        let cmd = inner.update(&m, &far, 1e-3);
        for (d, v) in cmd.velocities.iter().enumerate() {
            let limit = m.joints[m.dof_joints[d]].velocity_limit;
            assert!(
                v.abs() <= limit * (1.0 + 1e-12),
                "joint {d}: {v} rad/s > {limit}"
            );
        }
    }
}
