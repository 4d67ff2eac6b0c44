//! The closed loop of one scenario: observe → control → inner loop → physics, with a
//! divergence watchdog, a time-series log and the figures of merit.
//!
//! Each physics step `k` (time `t = k·dt`):
//! 1. **observe**: the compliant contact at the current state, the F/T sensor reading, the
//!    force along each task axis `f_i = −F·e_i` (compressive positive on the constrained
//!    axis);
//! 2. **control**, at every control tick (`control_period`, a multiple of `dt`): one update of
//!    each axis controller; its outputs `x_dc` are held until the next tick (zero-order hold);
//! 3. **inner loop**: the compliant tip target `X_c(t+dt) = X_d(t+dt) − Σ x_dc,i(t+dt)·e_i`
//!    (the desired trajectory runs continuously; the controller's command, its state at the
//!    end of the period and its rate, is held as a first-order hold,
//!    `x_dc(t) = x_dc,k+1 + ẋ_dc,k+1·(t − t_k+1)`, which is the filter's own trajectory over
//!    the period for the force axis, whose filter rate settles within microseconds: a
//!    staircase target instead makes the arm ripple at the control rate), the ball centre one
//!    radius behind it, the orientation held; one IK step gives the motor targets;
//! 4. **physics**: the contact force is applied to the tool body and Rapier steps.
//!
//! The watchdog stops the run, keeping the log, on a non-finite state, a contact force above
//! `watchdog.max_force`, a filter offset above `watchdog.max_offset` (a diverging
//! controller), a joint outside its limits, or a penetration deeper than `watchdog.max_depth`
//! (default: the ball's diameter, the whole ball inside the wall). The ball centre may cross
//! the surface during an impact: the contact's signed distance handles that continuously.

use std::time::Instant;

use forcetrack_control::{AxisCommand, AxisMeasurement, ImpedanceController};
use nalgebra::{Isometry3, Translation3, Vector3, Vector6};
use serde::Serialize;

use crate::arm::{ArmOptions, ArmSim, EffortMonitor, JointEffort};
use crate::contact::ToolContact;
use crate::error::{Result, SimError};
use crate::faults::{FaultKind, Reading, SensorFaults, wall_retreat};
use crate::ik::{Chain, IkOptions, InnerLoop};
use crate::scenario::LoadedScenario;
use crate::sensor::{FtSensor, wrench_about};

/// One logged physics step. Positions are world coordinates along the task axes: `x` along
/// `into_wall` (the paper's x), `y` along the motion (the paper's y), `z` across.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Time \[s\].
    pub t: f64,
    /// Desired tip position `X_d` on (x, y, z) \[m\].
    pub desired: [f64; 3],
    /// Compliant tip target `X_c` \[m\].
    pub compliant: [f64; 3],
    /// Actual tip position (ball surface point along x) \[m\].
    pub actual: [f64; 3],
    /// Desired force `f_d` \[N\].
    pub desired_force: f64,
    /// Measured force along x \[N\] (compressive positive).
    pub force: f64,
    /// `e_f = f_d − f` \[N\].
    pub force_error: f64,
    /// Adapted target stiffness `k(t)` \[N/m\], when defined.
    pub stiffness: Option<f64>,
    /// Filter offsets `x_dc` on (x, y, z) \[m\] (held values).
    pub offset: [f64; 3],
    /// Penetration depth \[m\].
    pub depth: f64,
    /// Environment stiffness `k_e(t)` \[N/m\].
    pub wall_stiffness: f64,
    /// Joint positions \[rad\].
    pub q: Vec<f64>,
    /// Joint motor targets \[rad\].
    pub q_target: Vec<f64>,
}

/// How a run ended, without its rows (what a streaming run returns).
#[derive(Debug, Clone)]
pub struct RunStats {
    /// Joint names, for the CSV header.
    pub joints: Vec<String>,
    /// Whether the run reached its duration.
    pub complete: bool,
    /// Why it stopped early.
    pub stop_reason: Option<String>,
    /// Physics steps taken (rows produced).
    pub physics_steps: usize,
    /// Time of the last row \[s\] (0 without rows).
    pub last_time: f64,
    /// Wall-clock time \[s\].
    pub wall_time_s: f64,
    /// Wall-clock split per step \[µs\]: contact, control, inner loop, physics.
    pub breakdown_us: Breakdown,
    /// Each joint's motor torque against its effort limit ([`EffortMonitor`]).
    pub efforts: Vec<JointEffort>,
}

/// A finished (or stopped) run held in memory.
#[derive(Debug, Clone)]
pub struct RunLog {
    /// The rows, one per physics step.
    pub rows: Vec<Row>,
    /// Joint names, for the CSV header.
    pub joints: Vec<String>,
    /// Whether the run reached its duration.
    pub complete: bool,
    /// Why it stopped early.
    pub stop_reason: Option<String>,
    /// Physics steps taken.
    pub physics_steps: usize,
    /// Wall-clock time \[s\].
    pub wall_time_s: f64,
    /// Wall-clock split per step \[µs\]: contact, control, inner loop, physics.
    pub breakdown_us: Breakdown,
    /// Each joint's motor torque against its effort limit ([`EffortMonitor`]).
    pub efforts: Vec<JointEffort>,
}

/// Wall-clock time per physics step of each stage \[µs\].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Breakdown {
    /// Contact (narrow phase and the exact geometry) and the sensor.
    pub contact: f64,
    /// The controller.
    pub control: f64,
    /// The inner loop (IK).
    pub inner_loop: f64,
    /// The Rapier step.
    pub physics: f64,
}

impl RunLog {
    /// The CSV text: [`csv_header`], then [`write_csv_row`] for every row. The same run gives
    /// the same bytes.
    pub fn to_csv(&self) -> String {
        let mut s = csv_header(&self.joints);
        for r in &self.rows {
            write_csv_row(&mut s, r);
        }
        s
    }

    /// The run's outcome without its rows.
    pub fn stats(&self) -> RunStats {
        RunStats {
            joints: self.joints.clone(),
            complete: self.complete,
            stop_reason: self.stop_reason.clone(),
            physics_steps: self.physics_steps,
            last_time: self.rows.last().map_or(0.0, |r| r.t),
            wall_time_s: self.wall_time_s,
            breakdown_us: self.breakdown_us,
            efforts: self.efforts.clone(),
        }
    }
}

/// The CSV header line (with its newline). Columns: `t_s, x_d_m, y_d_m, z_d_m, x_c_m, y_c_m,
/// z_c_m, x_m, y_m, z_m, f_d_n, f_n, e_f_n, k_n_per_m, x_dc_m, y_dc_m, z_dc_m, depth_m,
/// k_e_n_per_m`, then `q_<joint>_rad` and `q_target_<joint>_rad` for every joint.
pub fn csv_header(joints: &[String]) -> String {
    let mut s = String::from(
        "t_s,x_d_m,y_d_m,z_d_m,x_c_m,y_c_m,z_c_m,x_m,y_m,z_m,f_d_n,f_n,e_f_n,k_n_per_m,x_dc_m,y_dc_m,z_dc_m,depth_m,k_e_n_per_m",
    );
    for j in joints {
        s += &format!(",q_{j}_rad");
    }
    for j in joints {
        s += &format!(",q_target_{j}_rad");
    }
    s.push('\n');
    s
}

/// Appends one CSV line for `r` to `out`. `k_n_per_m` is empty where undefined. Numbers are
/// written in shortest round-trip form.
pub fn write_csv_row(out: &mut String, r: &Row) {
    use std::fmt::Write;
    let mut first = true;
    let mut field = |out: &mut String, v: f64| {
        if !first {
            out.push(',');
        }
        first = false;
        let _ = write!(out, "{v}");
    };
    field(out, r.t);
    for &v in r.desired.iter().chain(&r.compliant).chain(&r.actual) {
        field(out, v);
    }
    field(out, r.desired_force);
    field(out, r.force);
    field(out, r.force_error);
    out.push(',');
    if let Some(k) = r.stiffness {
        let _ = write!(out, "{k}");
    }
    for &v in &r.offset {
        out.push(',');
        let _ = write!(out, "{v}");
    }
    for &v in [r.depth, r.wall_stiffness]
        .iter()
        .chain(&r.q)
        .chain(&r.q_target)
    {
        out.push(',');
        let _ = write!(out, "{v}");
    }
    out.push('\n');
}

/// What an observer sees after each logged step: the row just logged, the contact force on
/// the tool, and the arm (read-only) for poses. Observing never changes the run.
pub struct Observation<'a> {
    /// The logged row.
    pub row: &'a Row,
    /// Contact force on the tool \[N, world\].
    pub force: Vector3<f64>,
    /// The physical arm, before this step's physics.
    pub arm: &'a ArmSim,
}

/// Runs the scenario. `progress` is called with the fraction done (0..1) now and then.
pub fn run(loaded: &LoadedScenario, progress: &mut dyn FnMut(f64)) -> Result<RunLog> {
    run_observed(loaded, progress, &mut |_| {})
}

/// [`run`], calling `observer` after every logged step (e.g. to render frames).
pub fn run_observed(
    loaded: &LoadedScenario,
    progress: &mut dyn FnMut(f64),
    observer: &mut dyn FnMut(&Observation<'_>),
) -> Result<RunLog> {
    let steps = (loaded.scenario.duration / loaded.scenario.physics_dt).round() as usize;
    let mut rows = Vec::with_capacity(steps);
    let stats = run_streaming(loaded, progress, &mut |o| {
        observer(o);
        rows.push(o.row.clone());
        Ok(())
    })?;
    Ok(RunLog {
        rows,
        joints: stats.joints,
        complete: stats.complete,
        stop_reason: stats.stop_reason,
        physics_steps: stats.physics_steps,
        wall_time_s: stats.wall_time_s,
        breakdown_us: stats.breakdown_us,
        efforts: stats.efforts,
    })
}

/// The run, handing each step's row to `sink` as it is produced instead of keeping it: the
/// memory of a run does not grow with its length. A sink that fails (e.g. a full disk) stops
/// the run with its error; one that returns [`SimError::Interrupted`] (after taking the row)
/// ends it cleanly, `complete = false`, stop reason `interrupted`. The row is reused between
/// steps.
pub fn run_streaming(
    loaded: &LoadedScenario,
    progress: &mut dyn FnMut(f64),
    sink: &mut dyn FnMut(&Observation<'_>) -> Result<()>,
) -> Result<RunStats> {
    let s = &loaded.scenario;
    let model = loaded.model.clone();
    let dt = s.physics_dt;
    let mut arm = ArmSim::new(
        model.clone(),
        &loaded.q0,
        ArmOptions {
            timestep: dt,
            motor_stiffness: s.robot.motor_stiffness,
            motor_damping: s.robot.motor_damping,
            substeps: s.physics.substeps,
            pgs_iterations: s.physics.pgs_iterations,
            ..ArmOptions::default()
        },
    )?;
    let contact = ToolContact::new(
        &mut arm,
        loaded.tool,
        s.tool.radius,
        vec![loaded.wall.clone()],
        s.contact,
    )?;
    // The scenario's seed drives the sensor noise unless the sensor section sets its own.
    let mut sensor = FtSensor::new(crate::sensor::SensorOptions {
        seed: if s.sensor.seed == 0 {
            s.seed
        } else {
            s.sensor.seed
        },
        ..s.sensor
    })?;
    let mut controller = ImpedanceController::new([
        s.controller.force_axis(),
        s.controller.motion_axis(),
        s.controller.motion_axis(),
    ])?;
    let ik = IkOptions::default();
    let chain = Chain::new(&model, loaded.tool, &ik)?;
    let mut inner = InnerLoop::new(chain, ik, &loaded.q0)?;
    let [ex, ey, ez] = loaded.axes.map(|a| a.into_inner());
    let r = s.tool.radius;
    let start = Vector3::from(s.task.start);
    let motion = s.task.motion.profile();
    let desired = |t: f64| -> Vector3<f64> {
        start + ex * (s.task.desired_position - start.dot(&ex)) + ey * motion.position(t)
    };
    let per_tick = (s.control_period / dt).round() as usize;
    let steps = (s.duration / dt).round() as usize;
    let coords = |v: &Vector3<f64>| [v.dot(&ex), v.dot(&ey), v.dot(&ez)];
    let limits = model.dof_limits();
    let max_depth = s.watchdog.max_depth;
    // What the stability check predicted, for a stop's message: computed only if the run
    // stops (the check costs a k_e scan).
    let prediction = || match loaded.stability() {
        Ok(rep) => format!(
            "the stability check predicted {} (spectral radius {:.4} at k_e = {} N/m)",
            if loaded.predicted_stable(&rep) {
                "a stable loop"
            } else {
                "instability"
            },
            rep.spectral_radius,
            rep.wall_stiffness
        ),
        Err(e) => format!("the stability check failed: {e}"),
    };

    let mut row = Row {
        t: 0.0,
        desired: [0.0; 3],
        compliant: [0.0; 3],
        actual: [0.0; 3],
        desired_force: s.task.desired_force,
        force: 0.0,
        force_error: 0.0,
        stiffness: None,
        offset: [0.0; 3],
        depth: 0.0,
        wall_stiffness: 0.0,
        q: Vec::with_capacity(model.ndofs()),
        q_target: Vec::with_capacity(model.ndofs()),
    };
    // Injected faults: the sensor's, the weak motors (dof, cap, URDF effort, cap in force),
    // the wall's retreat.
    let mut sensor_faults = SensorFaults::new(&loaded.faults);
    let mut weak = Vec::new();
    for f in &loaded.faults {
        if let FaultKind::WeakMotor { joint, max_torque } = &f.kind {
            let dof = model
                .joint_index(joint)
                .and_then(|j| model.dof_joints.iter().position(|&d| d == j))
                .ok_or_else(|| {
                    crate::error::invalid(
                        "faults",
                        format!("weak-motor joint '{joint}' is not a moving joint of the arm"),
                    )
                })?;
            let effort = model.joints[model.dof_joints[dof]].effort_limit;
            weak.push((f.clone(), dof, *max_torque, effort, false));
        }
    }
    let hold_bad = s.watchdog.hold_bad_readings_for;
    let mut last_good = Vector3::zeros();
    let mut stale = 0.0;
    let mut produced = 0usize;
    let mut interrupted = false;
    let mut last_time = 0.0;
    let mut command = [AxisCommand::default(); 3];
    let mut tick_end = 0.0;
    let mut q_target = loaded.q0.clone();
    let mut stop_reason = None;
    let mut bd = Breakdown::default();
    let mut efforts = EffortMonitor::new(&arm);
    let clock = Instant::now();
    let report_every = (steps / 100).max(1);
    for k in 0..steps {
        let t = k as f64 * dt;
        // 1. Observe.
        let t0 = Instant::now();
        let k_e = loaded.stiffness.at(t);
        let shift = ex * wall_retreat(&loaded.faults, t);
        let sample = contact.evaluate_shifted(&mut arm, &[k_e], &shift);
        for (fault, dof, cap, effort, on) in weak.iter_mut() {
            let active = fault.active(t);
            if active != *on {
                arm.set_motor_max_force(*dof, if active { *cap } else { *effort })?;
                *on = active;
            }
        }
        let sensor_pose = arm.body_pose(loaded.sensor_frame.body) * loaded.sensor_frame.pose;
        let origin = sensor_pose.translation.vector;
        let wrench = sample.contacts.iter().fold(Vector6::zeros(), |w, c| {
            w + wrench_about(&origin, &c.force, &c.contact.point.coords)
        });
        let reading = sensor.measure(t, dt, &wrench, &sensor_pose);
        let measured = Vector3::new(reading.world[0], reading.world[1], reading.world[2]);
        // The controller never sees a missing or non-finite reading: the last valid one is
        // held for up to watchdog.hold_bad_readings_for, then the run stops.
        let f_world = match sensor_faults.apply(t, measured) {
            Reading::Value(f) if f.iter().all(|v| v.is_finite()) => {
                last_good = f;
                stale = 0.0;
                f
            }
            bad => {
                stale += dt;
                if stale > hold_bad + 1e-12 && stop_reason.is_none() {
                    stop_reason = Some(format!(
                        "F/T reading {} for more than watchdog.hold_bad_readings_for = {hold_bad} s at t = {t:.4} s",
                        if matches!(bad, Reading::Missing) {
                            "missing"
                        } else {
                            "non-finite"
                        }
                    ));
                }
                last_good
            }
        };
        let forces = [-f_world.dot(&ex), -f_world.dot(&ey), -f_world.dot(&ez)];
        let t1 = Instant::now();
        let xd = desired(t);
        // 2. Control at the ticks.
        if k % per_tick == 0 {
            // What the wall estimators read: the tip position along the axis (the arm's
            // state, i.e. joint encoders through forward kinematics), the sensed force across
            // the axis, and the commanded tool velocity across it: the desired motion's less
            // the motion axes' filter rates (the arm's instantaneous velocity carries the
            // joints' vibration at the control rate, which a 2 ms sample aliases into a bias).
            let v =
                ey * (motion.velocity(t) - command[1].offset_rate) - ez * command[2].offset_rate;
            let v_t = v - ex * v.dot(&ex);
            let f_t = f_world - ex * f_world.dot(&ex);
            let m = [
                AxisMeasurement {
                    force: forces[0],
                    desired_force: s.task.desired_force,
                    desired_position: xd.dot(&ex),
                    position: (sample.center.coords + ex * r).dot(&ex),
                    tangential_power: f_t.dot(&v_t),
                    tangential_speed: v_t.norm(),
                    tangential_force: f_t.norm(),
                },
                AxisMeasurement {
                    force: forces[1],
                    ..AxisMeasurement::default()
                },
                AxisMeasurement {
                    force: forces[2],
                    ..AxisMeasurement::default()
                },
            ];
            match controller.update(&m, s.control_period) {
                Ok(c) => {
                    command = c;
                    tick_end = t + s.control_period;
                }
                Err(e) => {
                    stop_reason = Some(format!("controller stopped at t = {t:.4} s: {e}"));
                }
            }
        }
        let t2 = Instant::now();
        // Log the observation at t with the command in force.
        let q = arm.positions();
        let centre = sample.center.coords;
        let tip = centre + ex * r;
        // The command in force at time τ: the first-order hold of step 3.
        let held = |tau: f64| command.map(|c| c.offset + c.offset_rate * (tau - tick_end));
        let compliant = |tau: f64| {
            let o = held(tau);
            desired(tau) - ex * o[0] - ey * o[1] - ez * o[2]
        };
        let offset = held(t);
        let xc = compliant(t);
        row.t = t;
        row.desired = coords(&xd);
        row.compliant = coords(&xc);
        row.actual = coords(&tip);
        row.force = forces[0];
        row.force_error = s.task.desired_force - forces[0];
        row.stiffness = command[0].stiffness;
        row.offset = offset;
        row.depth = sample.depth();
        row.wall_stiffness = k_e;
        row.q.clear();
        row.q.extend(q.iter().copied());
        row.q_target.clear();
        row.q_target.extend_from_slice(&q_target);
        match sink(&Observation {
            row: &row,
            force: sample.force,
            arm: &arm,
        }) {
            Ok(()) => {}
            Err(SimError::Interrupted) => {
                produced += 1;
                last_time = t;
                interrupted = true;
                break;
            }
            Err(e) => return Err(e),
        }
        produced += 1;
        last_time = t;
        // Watchdog.
        if stop_reason.is_none() {
            let force = sample.force.norm();
            if !q.iter().all(|v| v.is_finite())
                || !force.is_finite()
                || !offset.iter().all(|v| v.is_finite())
            {
                stop_reason = Some(format!("non-finite state at t = {t:.4} s"));
            } else if force > s.watchdog.max_force {
                stop_reason = Some(format!(
                    "contact force {force:.1} N above watchdog.max_force = {} N at t = {t:.4} s",
                    s.watchdog.max_force
                ));
            } else if let Some(o) = offset.iter().find(|o| o.abs() > s.watchdog.max_offset) {
                stop_reason = Some(format!(
                    "controller diverged: |x_dc| = {:.3e} m above watchdog.max_offset = {} m at t = {t:.4} s",
                    o.abs(),
                    s.watchdog.max_offset
                ));
            } else if sample.depth() > max_depth {
                stop_reason = Some(format!(
                    "tool through the wall: penetration {:.4} m beyond watchdog.max_depth = {max_depth} m at t = {t:.4} s",
                    sample.depth()
                ));
            } else if let Some(i) =
                (0..q.len()).find(|&i| q[i] < limits[i].0 - 1e-3 || q[i] > limits[i].1 + 1e-3)
            {
                stop_reason = Some(format!(
                    "joint '{}' at {:.4} rad beyond its limits at t = {t:.4} s",
                    model.dof_names()[i],
                    q[i]
                ));
            }
        }
        if stop_reason.is_some() {
            break;
        }
        // 3. Inner loop towards X_c(t + dt).
        let xc_next = compliant(t + dt);
        let target =
            Isometry3::from_parts(Translation3::from(xc_next - ex * r), loaded.orientation);
        let cmd = inner.update(&model, &target, dt);
        arm.set_targets(&cmd.positions, &cmd.velocities)?;
        let t3 = Instant::now();
        // 4. Physics.
        contact.apply(&mut arm, &sample);
        arm.step();
        let t4 = Instant::now();
        efforts.record(&arm, &cmd.positions, &cmd.velocities);
        q_target = cmd.positions;
        bd.contact += (t1 - t0).as_secs_f64();
        bd.control += (t2 - t1).as_secs_f64();
        bd.inner_loop += (t3 - t2).as_secs_f64();
        bd.physics += (t4 - t3).as_secs_f64();
        if k % report_every == 0 {
            progress(k as f64 / steps as f64);
        }
    }
    progress(1.0);
    let stop_reason = if interrupted {
        Some("interrupted".to_string())
    } else {
        stop_reason.map(|m| format!("{m}; {}", prediction()))
    };
    let n = produced.max(1) as f64 / 1e6;
    Ok(RunStats {
        complete: stop_reason.is_none() && produced == steps,
        stop_reason,
        physics_steps: produced,
        last_time,
        wall_time_s: clock.elapsed().as_secs_f64(),
        breakdown_us: Breakdown {
            contact: bd.contact / n,
            control: bd.control / n,
            inner_loop: bd.inner_loop / n,
            physics: bd.physics / n,
        },
        joints: model.dof_names().into_iter().map(str::to_string).collect(),
        efforts: efforts.report(),
    })
}
