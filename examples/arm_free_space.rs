//! Purpose: load the bundled 7-DoF arm, hold it against gravity, and move the tool 0.4 m up a
//! vertical line in free space through the inner position loop, printing the tracking error.
//!
//! Steps:
//! 1. Load `srs7` from its URDF and find the tool-tip frame.
//! 2. Solve the initial joint configuration for the first tool pose (tip at (0.75, 0, 0.3) m,
//!    tool axis along +x, as when pressing on a wall whose normal is x).
//! 3. Build the Rapier multibody at that configuration (position motors k = 1e5 N·m/rad,
//!    critical damping, gravity compensation) and hold it for 0.5 s.
//! 4. Move 0.4 m up in 8 s (minimum jerk) with the damped-least-squares inner loop at 1 kHz,
//!    then hold 0.5 s; print the worst position and orientation error of the physical tool.
//!
//! Run: `cargo run --release --example arm_free_space`

use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;

use forcetrack::control::reference::MotionProfile;
use forcetrack::sim::ik::{Chain, IkOptions, InnerLoop, solve};
use forcetrack::sim::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use forcetrack::sim::robots::{srs7, srs7_tool};
use forcetrack::sim::{ArmOptions, ArmSim, LoaderOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // 1. The model.
    let model = Arc::new(srs7(&LoaderOptions::default())?);
    let tool = srs7_tool(&model).ok_or("no tool_tip frame")?;
    let pose_at = |z: f64| {
        Isometry3::from_parts(
            Translation3::new(0.75, 0.0, z),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2),
        )
    };
    // 2. The initial configuration from a tool pose.
    let ik = IkOptions::default();
    let chain = Chain::new(&model, tool, &ik)?;
    let q0 = solve(
        &model,
        &chain,
        &pose_at(0.3),
        &[0.0, 0.3, 0.0, 1.4, 0.0, 1.0, 0.0],
        &ik,
    )?;
    println!("initial configuration [rad]: {q0:.4?}");
    // 3. The physical arm.
    let mut arm = ArmSim::new(model.clone(), &q0, ArmOptions::default())?;
    let mut inner = InnerLoop::new(chain, ik, &q0)?;
    let motion = MotionProfile {
        start: 0.5,
        duration: 8.0,
        distance: 0.4,
        strokes: 1,
    };
    let dt = arm.options().timestep;
    // 4. Track the line.
    let (mut worst_p, mut worst_r, mut worst_t) = (0.0f64, 0.0f64, 0.0);
    let steps = ((motion.end() + 0.5) / dt).round() as usize;
    let wall = std::time::Instant::now();
    for k in 0..steps {
        let t = (k + 1) as f64 * dt;
        let target = pose_at(0.3 + motion.position(t));
        let cmd = inner.update(&model, &target, dt);
        arm.set_targets(&cmd.positions, &cmd.velocities)?;
        arm.step();
        let x = model.frame_pose(arm.positions().as_slice(), &tool);
        let ep = (x.translation.vector - target.translation.vector).norm();
        if ep > worst_p {
            (worst_p, worst_t) = (ep, t);
        }
        worst_r = worst_r.max(x.rotation.angle_to(&target.rotation));
    }
    println!(
        "{steps} physics steps in {:.2} s; worst tool position error {:.3e} m (t = {worst_t:.3} s), orientation error {:.3e} rad",
        wall.elapsed().as_secs_f64(),
        worst_p,
        worst_r
    );
    Ok(())
}
