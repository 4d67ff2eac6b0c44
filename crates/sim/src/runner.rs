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

use forcetrack_control::reference::MotionProfile;
use forcetrack_control::{AxisCommand, AxisMeasurement, ImpedanceController, TargetImpedance};
use nalgebra::{Isometry3, Translation3, Vector3, Vector6};
use serde::Serialize;

use crate::arm::{ArmOptions, ArmSim, EffortMonitor, JointEffort};
use crate::contact::{ContactSample, ToolContact};
use crate::error::{Result, SimError};
use crate::faults::{Fault, FaultKind, Reading, SensorFaults, wall_retreat};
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

/// Wall-clock time per physics step of each stage \[µs\], the mean over the steps timed
/// (one in [`BREAKDOWN_EVERY`]).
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
/// written in shortest round-trip form (see [`push_number`]).
pub fn write_csv_row(out: &mut String, r: &Row) {
    let mut first = true;
    let mut field = |out: &mut String, v: f64| {
        if !first {
            out.push(',');
        }
        first = false;
        push_number(out, v);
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
        push_number(out, k);
    }
    for &v in &r.offset {
        out.push(',');
        push_number(out, v);
    }
    for &v in [r.depth, r.wall_stiffness]
        .iter()
        .chain(&r.q)
        .chain(&r.q_target)
    {
        out.push(',');
        push_number(out, v);
    }
    out.push('\n');
}

/// Appends `v` in the shortest form that parses back to the same `f64`: plain decimals
/// (`0.42`, `50`, `-0.0000086`), scientific notation for very small or large magnitudes
/// (`8.852837377670027e-36`), `NaN`, `inf`, `-inf`. (std's `Display` writes the same digits
/// but spells a tiny number out in full, 36 zeros for that one, and is several times slower:
/// the CSV's formatting was a tenth of `reproduce`.)
pub fn push_number(out: &mut String, v: f64) {
    let mut buffer = zmij::Buffer::new();
    let s = buffer.format(v);
    // Whole numbers as `Display` writes them: `50`, not `50.0`.
    out.push_str(s.strip_suffix(".0").unwrap_or(s));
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
/// steps. A loop over a [`Stepper`].
pub fn run_streaming(
    loaded: &LoadedScenario,
    progress: &mut dyn FnMut(f64),
    sink: &mut dyn FnMut(&Observation<'_>) -> Result<()>,
) -> Result<RunStats> {
    let mut stepper = Stepper::new(loaded)?;
    let steps = stepper.total_steps();
    let report_every = (steps / 100).max(1);
    for k in 0..steps {
        if stepper.step_physics_observed(None, sink)? != StepOutcome::Running {
            break;
        }
        if k % report_every == 0 {
            progress(k as f64 / steps as f64);
        }
    }
    progress(1.0);
    Ok(stepper.stats())
}

/// What one physics step ended with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepOutcome {
    /// The step ran whole (observe, control, log, inner loop, physics); the run goes on.
    Running,
    /// The step ran whole and the run reached its duration.
    Complete,
    /// The step was logged and the run stopped there (the watchdog, a controller error, a
    /// bad reading held too long, or an interrupting sink): see [`Stepper::stop_reason`].
    /// The physics did not advance.
    Stopped,
}

/// Why a step could not be taken: the run has already ended.
fn ended(stepper: &Stepper) -> SimError {
    crate::error::invalid(
        "step",
        match stepper.stop_reason() {
            Some(why) => format!("the run has stopped ({why}); start a new one"),
            None if stepper.failed => "the run failed at an earlier step; start a new one".into(),
            None => format!(
                "the run is complete ({} steps, {} s); start a new one",
                stepper.steps, stepper.loaded.scenario.duration
            ),
        },
    )
}

/// The closed loop of one scenario, one physics step at a time: what [`run_streaming`] loops
/// over, and what a caller drives itself (the Python bindings, a learning environment, an
/// own controller through [`Stepper::step_physics`]'s offset override).
///
/// Each physics step is the module's four stages; a control tick falls on every
/// `control_period/physics_dt`-th step (the first at `t = 0`). The watchdog applies whatever
/// drives the offsets. A step is allocation-free beyond what the contact, the arm and the
/// inner loop allocate themselves (the same as [`run_streaming`]'s).
pub struct Stepper {
    loaded: LoadedScenario,
    arm: ArmSim,
    contact: ToolContact,
    sensor: FtSensor,
    controller: ImpedanceController,
    inner: InnerLoop,
    sensor_faults: SensorFaults,
    /// The weak-motor faults: the fault, its dof, the cap, the URDF effort, whether it is on.
    weak: Vec<(Fault, usize, f64, f64, bool)>,
    motion: MotionProfile,
    axes: [Vector3<f64>; 3],
    start: Vector3<f64>,
    limits: Vec<(f64, f64)>,
    per_tick: usize,
    steps: usize,
    /// The next step's index (steps taken whole).
    k: usize,
    last_good: Vector3<f64>,
    stale: f64,
    command: [AxisCommand; 3],
    tick_end: f64,
    q_target: Vec<f64>,
    /// This step's contact sample and joint positions (reused buffers).
    sample: ContactSample,
    q_now: Vec<f64>,
    row: Row,
    forces: [f64; 3],
    contact_force: Vector3<f64>,
    /// Why the run stopped, as found (the stability check's prediction not yet added).
    stop: Option<String>,
    /// The stop reason reported: `stop` with the prediction, or `interrupted`.
    stop_reason: Option<String>,
    /// A step returned an error: no further step.
    failed: bool,
    produced: usize,
    last_time: f64,
    bd: Breakdown,
    /// Steps whose stages were timed into `bd` (one in [`BREAKDOWN_EVERY`]).
    bd_samples: usize,
    efforts: EffortMonitor,
    clock: Instant,
}

/// The stage split of [`Breakdown`] is timed on one physics step in this many (five clock
/// reads a step, ~0.1 µs, would be a few per cent of the step they measure), at an offset
/// that cycles through the run so that every phase of a slower stage is sampled.
pub const BREAKDOWN_EVERY: usize = 8;

impl Stepper {
    /// The scenario's loop at `t = 0`, the arm at its initial configuration and the
    /// controller at rest. The sensor noise is seeded as in a run (`sensor.seed`, or the
    /// scenario's `seed` when that is 0).
    pub fn new(loaded: &LoadedScenario) -> Result<Self> {
        Self::build(loaded, None)
    }

    /// [`new`](Self::new) with the sensor noise seeded by `seed` instead of the scenario's:
    /// the same seed gives the same run, bit for bit.
    pub fn with_sensor_seed(loaded: &LoadedScenario, seed: u64) -> Result<Self> {
        Self::build(loaded, Some(seed))
    }

    fn build(loaded: &LoadedScenario, seed: Option<u64>) -> Result<Self> {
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
                motors: s.physics.motors,
                coriolis: s.physics.coriolis,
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
        let sensor = FtSensor::new(crate::sensor::SensorOptions {
            seed: seed.unwrap_or(if s.sensor.seed == 0 {
                s.seed
            } else {
                s.sensor.seed
            }),
            ..s.sensor
        })?;
        let controller = ImpedanceController::new([
            s.controller.force_axis(),
            s.controller.motion_axis(),
            s.controller.motion_axis(),
        ])?;
        let ik = IkOptions::default();
        let chain = Chain::new(&model, loaded.tool, &ik)?;
        let inner = InnerLoop::new(chain, ik, &loaded.q0)?;
        // Injected faults: the sensor's, the weak motors (dof, cap, URDF effort, cap in
        // force), the wall's retreat.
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
        let axes = loaded.axes.map(|a| a.into_inner());
        let start = Vector3::from(s.task.start);
        let efforts = EffortMonitor::new(&arm);
        let mut stepper = Self {
            arm,
            contact,
            sensor,
            controller,
            inner,
            sensor_faults: SensorFaults::new(&loaded.faults),
            weak,
            motion: s.task.motion.profile(),
            axes,
            start,
            limits: model.dof_limits(),
            per_tick: (s.control_period / dt).round() as usize,
            steps: (s.duration / dt).round() as usize,
            k: 0,
            last_good: Vector3::zeros(),
            stale: 0.0,
            command: [AxisCommand::default(); 3],
            tick_end: 0.0,
            q_target: loaded.q0.clone(),
            sample: ContactSample::default(),
            q_now: loaded.q0.clone(),
            row: Row {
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
            },
            forces: [0.0; 3],
            contact_force: Vector3::zeros(),
            stop: None,
            stop_reason: None,
            failed: false,
            produced: 0,
            last_time: 0.0,
            bd: Breakdown::default(),
            bd_samples: 0,
            efforts,
            clock: Instant::now(),
            loaded: loaded.clone(),
        };
        stepper.preview_row();
        stepper.clock = Instant::now();
        Ok(stepper)
    }

    /// The row before the first step: the initial pose at `t = 0`, no force, the offsets at
    /// rest (every field is overwritten by the first step).
    fn preview_row(&mut self) {
        let [ex, ey, ez] = self.axes;
        let coords = |v: &Vector3<f64>| [v.dot(&ex), v.dot(&ey), v.dot(&ez)];
        // The ball centre by forward kinematics of q0 (the arm's body poses are Rapier's
        // only after a step).
        let centre = self
            .loaded
            .model
            .body_poses(&self.loaded.q0)
            .get(self.loaded.tool.body)
            .map_or(self.start, |p| {
                (p * self.loaded.tool.pose).translation.vector
            });
        let tip = centre + ex * self.loaded.scenario.tool.radius;
        let xd = self.desired(0.0);
        self.row.desired = coords(&xd);
        self.row.compliant = coords(&xd);
        self.row.actual = coords(&tip);
        self.row.force_error = self.loaded.scenario.task.desired_force;
        self.row.wall_stiffness = self.loaded.stiffness.at(0.0);
        self.row.q.clear();
        self.row.q.extend_from_slice(&self.loaded.q0);
        self.row.q_target.clear();
        self.row.q_target.extend_from_slice(&self.loaded.q0);
    }

    /// The desired tip position `X_d(t)` \[m, world\].
    fn desired(&self, t: f64) -> Vector3<f64> {
        self.loaded.desired_tip(t)
    }

    /// The offsets `x_dc` in force at time `tau`: the first-order hold of the command.
    fn held(&self, tau: f64) -> [f64; 3] {
        self.command
            .map(|c| c.offset + c.offset_rate * (tau - self.tick_end))
    }

    /// The compliant tip target `X_c(τ) = X_d(τ) − Σ x_dc,i(τ)·e_i` \[m, world\].
    fn compliant(&self, tau: f64) -> Vector3<f64> {
        let o = self.held(tau);
        let [ex, ey, ez] = self.axes;
        self.desired(tau) - ex * o[0] - ey * o[1] - ez * o[2]
    }

    /// One physics step (see [`step_physics_observed`](Self::step_physics_observed)),
    /// observed by no one.
    pub fn step_physics(&mut self, offset_override: Option<[f64; 3]>) -> Result<StepOutcome> {
        self.step_physics_observed(offset_override, &mut |_| Ok(()))
    }

    /// One physics step at `t = k·dt`: observe, control (at a tick), log the row, hand it to
    /// `sink`, the watchdog, and (unless it stopped) the inner loop and the physics, to
    /// `(k+1)·dt`.
    ///
    /// `offset_override`, the offsets `x_dc` on the three task axes \[m\], replaces the
    /// built-in controller's command from this step until the next one that has no override
    /// and falls on a tick: held constant (zero rate), the target stiffness `k(t)` undefined.
    /// The built-in controller is then *not* updated: it is frozen at its last state and
    /// takes over from there at the first tick without an override. The watchdog applies
    /// the same (`watchdog.max_offset` on the override too).
    ///
    /// `sink` sees the row with the arm before this step's physics; its error stops the run
    /// (see [`run_streaming`]). Fails once the run has ended (then and after any error).
    pub fn step_physics_observed(
        &mut self,
        offset_override: Option<[f64; 3]>,
        sink: &mut dyn FnMut(&Observation<'_>) -> Result<()>,
    ) -> Result<StepOutcome> {
        if self.done() {
            return Err(ended(self));
        }
        let r = self.step_inner(offset_override, sink);
        if r.is_err() {
            self.failed = true;
        }
        r
    }

    fn step_inner(
        &mut self,
        offset_override: Option<[f64; 3]>,
        sink: &mut dyn FnMut(&Observation<'_>) -> Result<()>,
    ) -> Result<StepOutcome> {
        let loaded = &self.loaded;
        let s = &loaded.scenario;
        let dt = s.physics_dt;
        let k = self.k;
        let [ex, ey, ez] = self.axes;
        let r = s.tool.radius;
        let coords = |v: &Vector3<f64>| [v.dot(&ex), v.dot(&ey), v.dot(&ez)];
        let t = k as f64 * dt;
        // 1. Observe.
        // One step in each run of BREAKDOWN_EVERY, at an offset that cycles through them all,
        // so that stages running at a fraction of the rate (the controller) are timed fairly.
        let timed = k % BREAKDOWN_EVERY == (k / BREAKDOWN_EVERY) % BREAKDOWN_EVERY;
        let now = || timed.then(Instant::now);
        let t0 = now();
        let k_e = loaded.stiffness.at(t);
        let shift = ex * wall_retreat(&loaded.faults, t);
        self.contact
            .evaluate_shifted_into(&mut self.arm, &[k_e], &shift, &mut self.sample);
        let sample = &self.sample;
        for (fault, dof, cap, effort, on) in self.weak.iter_mut() {
            let active = fault.active(t);
            if active != *on {
                self.arm
                    .set_motor_max_force(*dof, if active { *cap } else { *effort })?;
                *on = active;
            }
        }
        let sensor_pose = self.arm.body_pose(loaded.sensor_frame.body) * loaded.sensor_frame.pose;
        let origin = sensor_pose.translation.vector;
        let wrench = sample.contacts.iter().fold(Vector6::zeros(), |w, c| {
            w + wrench_about(&origin, &c.force, &c.contact.point.coords)
        });
        let reading = self.sensor.measure(t, dt, &wrench, &sensor_pose);
        let measured = Vector3::new(reading.world[0], reading.world[1], reading.world[2]);
        // The controller never sees a missing or non-finite reading: the last valid one is
        // held for up to watchdog.hold_bad_readings_for, then the run stops.
        let hold_bad = s.watchdog.hold_bad_readings_for;
        let f_world = match self.sensor_faults.apply(t, measured) {
            Reading::Value(f) if f.iter().all(|v| v.is_finite()) => {
                self.last_good = f;
                self.stale = 0.0;
                f
            }
            bad => {
                self.stale += dt;
                if self.stale > hold_bad + 1e-12 && self.stop.is_none() {
                    self.stop = Some(format!(
                        "F/T reading {} for more than watchdog.hold_bad_readings_for = {hold_bad} s at t = {t:.4} s",
                        if matches!(bad, Reading::Missing) {
                            "missing"
                        } else {
                            "non-finite"
                        }
                    ));
                }
                self.last_good
            }
        };
        let forces = [-f_world.dot(&ex), -f_world.dot(&ey), -f_world.dot(&ez)];
        let t1 = now();
        let xd = self.desired(t);
        // 2. Control at the ticks (or the caller's offsets).
        if let Some(o) = offset_override {
            self.command = o.map(|offset| AxisCommand {
                offset,
                ..AxisCommand::default()
            });
            self.command[0].force_error = s.task.desired_force - forces[0];
            self.tick_end = t;
        } else if k.is_multiple_of(self.per_tick) {
            // What the wall estimators read: the tip position along the axis (the arm's
            // state, i.e. joint encoders through forward kinematics), the sensed force across
            // the axis, and the commanded tool velocity across it: the desired motion's less
            // the motion axes' filter rates (the arm's instantaneous velocity carries the
            // joints' vibration at the control rate, which a 2 ms sample aliases into a bias).
            let command = &self.command;
            let v = ey * (self.motion.velocity(t) - command[1].offset_rate)
                - ez * command[2].offset_rate;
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
            match self.controller.update(&m, s.control_period) {
                Ok(c) => {
                    self.command = c;
                    self.tick_end = t + s.control_period;
                }
                Err(e) => {
                    self.stop = Some(format!("controller stopped at t = {t:.4} s: {e}"));
                }
            }
        }
        let t2 = now();
        // Log the observation at t with the command in force.
        self.arm.positions_into(&mut self.q_now);
        let q = &self.q_now;
        let centre = sample.center.coords;
        let tip = centre + ex * r;
        let offset = self.held(t);
        let xc = self.compliant(t);
        let row = &mut self.row;
        row.t = t;
        row.desired = coords(&xd);
        row.compliant = coords(&xc);
        row.actual = coords(&tip);
        row.force = forces[0];
        row.force_error = s.task.desired_force - forces[0];
        row.stiffness = self.command[0].stiffness;
        row.offset = offset;
        row.depth = sample.depth();
        row.wall_stiffness = k_e;
        row.q.clear();
        row.q.extend(q.iter().copied());
        row.q_target.clear();
        row.q_target.extend_from_slice(&self.q_target);
        self.forces = forces;
        self.contact_force = sample.force;
        let observed = sink(&Observation {
            row: &self.row,
            force: sample.force,
            arm: &self.arm,
        });
        self.produced += 1;
        self.last_time = t;
        match observed {
            Ok(()) => {}
            Err(SimError::Interrupted) => {
                self.stop_reason = Some("interrupted".to_string());
                return Ok(StepOutcome::Stopped);
            }
            Err(e) => return Err(e),
        }
        // Watchdog.
        if self.stop.is_none() {
            let force = sample.force.norm();
            let max_depth = s.watchdog.max_depth;
            let limits = &self.limits;
            if !q.iter().all(|v| v.is_finite())
                || !force.is_finite()
                || !offset.iter().all(|v| v.is_finite())
            {
                self.stop = Some(format!("non-finite state at t = {t:.4} s"));
            } else if force > s.watchdog.max_force {
                self.stop = Some(format!(
                    "contact force {force:.1} N above watchdog.max_force = {} N at t = {t:.4} s",
                    s.watchdog.max_force
                ));
            } else if let Some(o) = offset.iter().find(|o| o.abs() > s.watchdog.max_offset) {
                self.stop = Some(format!(
                    "controller diverged: |x_dc| = {:.3e} m above watchdog.max_offset = {} m at t = {t:.4} s",
                    o.abs(),
                    s.watchdog.max_offset
                ));
            } else if sample.depth() > max_depth {
                self.stop = Some(format!(
                    "tool through the wall: penetration {:.4} m beyond watchdog.max_depth = {max_depth} m at t = {t:.4} s",
                    sample.depth()
                ));
            } else if let Some(i) =
                (0..q.len()).find(|&i| q[i] < limits[i].0 - 1e-3 || q[i] > limits[i].1 + 1e-3)
            {
                self.stop = Some(format!(
                    "joint '{}' at {:.4} rad beyond its limits at t = {t:.4} s",
                    loaded.model.dof_names()[i],
                    q[i]
                ));
            }
        }
        if let Some(m) = &self.stop {
            // What the stability check predicted, for the stop's message (computed only
            // now: the check costs a k_e scan).
            let prediction = match loaded.stability() {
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
            self.stop_reason = Some(format!("{m}; {prediction}"));
            return Ok(StepOutcome::Stopped);
        }
        // 3. Inner loop towards X_c(t + dt).
        let xc_next = self.compliant(t + dt);
        let target =
            Isometry3::from_parts(Translation3::from(xc_next - ex * r), loaded.orientation);
        let cmd = self.inner.update(&loaded.model, &target, dt);
        self.arm.set_targets(&cmd.positions, &cmd.velocities)?;
        let t3 = now();
        // 4. Physics.
        self.contact.apply(&mut self.arm, sample);
        self.arm.step();
        let t4 = now();
        self.efforts
            .record(&self.arm, &cmd.positions, &cmd.velocities);
        self.q_target.copy_from_slice(&cmd.positions);
        if let (Some(t0), Some(t1), Some(t2), Some(t3), Some(t4)) = (t0, t1, t2, t3, t4) {
            self.bd.contact += (t1 - t0).as_secs_f64();
            self.bd.control += (t2 - t1).as_secs_f64();
            self.bd.inner_loop += (t3 - t2).as_secs_f64();
            self.bd.physics += (t4 - t3).as_secs_f64();
            self.bd_samples += 1;
        }
        self.k += 1;
        Ok(if self.k >= self.steps {
            StepOutcome::Complete
        } else {
            StepOutcome::Running
        })
    }

    /// One control period: physics steps up to the next control tick (`control_period /
    /// physics_dt` of them from a tick), each with `offset_override` (see
    /// [`step_physics`](Self::step_physics)), or fewer where the run ends.
    pub fn step_period(&mut self, offset_override: Option<[f64; 3]>) -> Result<StepOutcome> {
        loop {
            let outcome = self.step_physics(offset_override)?;
            if outcome != StepOutcome::Running || self.k.is_multiple_of(self.per_tick) {
                return Ok(outcome);
            }
        }
    }

    /// Replaces the target impedance of the force axis, stiffness `k0` \[N/m\] and damping `b`
    /// \[N·s/m\] (the mass kept), from the next control tick on: a per-period schedule (see
    /// [`forcetrack_control::AxisController::set_impedance`]). Fails on invalid values or a
    /// peer law.
    pub fn set_force_impedance(&mut self, stiffness: f64, damping: f64) -> Result<()> {
        let current = self.controller.axes()[0].config().impedance;
        self.controller.set_impedance(
            0,
            TargetImpedance {
                stiffness,
                damping,
                ..current
            },
        )?;
        Ok(())
    }

    /// The force axis's target impedance in force `(m, b, k0)`.
    pub fn force_impedance(&self) -> TargetImpedance {
        self.controller.axes()[0].config().impedance
    }

    /// The scenario this loop runs.
    pub fn scenario(&self) -> &LoadedScenario {
        &self.loaded
    }

    /// The built-in controller.
    pub fn controller(&self) -> &ImpedanceController {
        &self.controller
    }

    /// The physical arm (after the last step's physics).
    pub fn arm(&self) -> &ArmSim {
        &self.arm
    }

    /// The simulated time reached \[s\]: `k·dt` after `k` whole steps, the time of the next
    /// step's observation.
    pub fn time(&self) -> f64 {
        self.k as f64 * self.loaded.scenario.physics_dt
    }

    /// Whole steps taken (the physics advanced `steps_taken()·dt`).
    pub fn steps_taken(&self) -> usize {
        self.k
    }

    /// The scenario's number of physics steps, `duration/physics_dt`.
    pub fn total_steps(&self) -> usize {
        self.steps
    }

    /// Physics steps per control period.
    pub fn steps_per_period(&self) -> usize {
        self.per_tick
    }

    /// The last logged row (the observation at the start of the last step, at
    /// [`Row::t`]); before the first step, the initial pose at `t = 0` with no force.
    pub fn row(&self) -> &Row {
        &self.row
    }

    /// Whether the run has ended: complete, stopped, or failed.
    pub fn done(&self) -> bool {
        self.failed || self.stop_reason.is_some() || self.k >= self.steps
    }

    /// Whether the run reached its duration without a stop.
    pub fn complete(&self) -> bool {
        self.stop_reason.is_none() && !self.failed && self.produced == self.steps
    }

    /// Why the run stopped, as in a run's summary (the watchdog's message with the stability
    /// check's prediction, or `interrupted`); `None` while running or when complete.
    pub fn stop_reason(&self) -> Option<&str> {
        self.stop_reason.as_deref()
    }

    /// The sensed force along each task axis at the last row, `f_i = −F·e_i` \[N\]
    /// (compressive positive on the constrained axis; the held reading on a bad one).
    pub fn forces(&self) -> [f64; 3] {
        self.forces
    }

    /// The true contact force on the tool at the last row \[N, world\].
    pub fn contact_force(&self) -> Vector3<f64> {
        self.contact_force
    }

    /// The offsets `x_dc` on the task axes at the last row \[m\].
    pub fn offsets(&self) -> [f64; 3] {
        self.row.offset
    }

    /// The adapted target stiffness `k(t)` at the last row \[N/m\], where defined.
    pub fn stiffness(&self) -> Option<f64> {
        self.row.stiffness
    }

    /// The tool tip's position on the task axes at the last row \[m\].
    pub fn tool_position(&self) -> [f64; 3] {
        self.row.actual
    }

    /// The desired tip position on the task axes at the last row \[m\].
    pub fn desired_position(&self) -> [f64; 3] {
        self.row.desired
    }

    /// The joint positions at the last row \[rad\].
    pub fn joint_positions(&self) -> &[f64] {
        &self.row.q
    }

    /// The joint names, in the order of [`joint_positions`](Self::joint_positions).
    pub fn joint_names(&self) -> Vec<String> {
        self.loaded
            .model
            .dof_names()
            .into_iter()
            .map(str::to_string)
            .collect()
    }

    /// How the run has gone so far, as [`run_streaming`] returns it at its end.
    pub fn stats(&self) -> RunStats {
        let n = self.bd_samples.max(1) as f64 / 1e6;
        let bd = &self.bd;
        RunStats {
            complete: self.complete(),
            stop_reason: self.stop_reason.clone(),
            physics_steps: self.produced,
            last_time: self.last_time,
            wall_time_s: self.clock.elapsed().as_secs_f64(),
            breakdown_us: Breakdown {
                contact: bd.contact / n,
                control: bd.control / n,
                inner_loop: bd.inner_loop / n,
                physics: bd.physics / n,
            },
            joints: self.joint_names(),
            efforts: self.efforts.report(),
        }
    }
}
