//! The closed loop of one scenario: observe → control → inner loop → physics, with a log row,
//! a watchdog and the figures of merit. Each stage is a function of its own, in its file:
//!
//! ```text
//!   arm, wall, sensor ──▶ observe (observe.rs) ──▶ Sensed ─────────────┐
//!        ▲                 contact sample, F/T reading, sensor faults, │
//!        │                 held reading (ReadingHold)                  ▼
//!        │             control tick (control.rs) ◀── measurements(MeasurementInputs)
//!        │                 controller.update → HeldCommand (first-order hold)
//!        │                                                             │
//!        │             state + log (state.rs, log.rs): LoopState ──▶ Row ──▶ sink
//!        │                                                             │
//!        │             watchdog (watchdog.rs): LoopState ──▶ Option<StopReason>
//!        │                                                             │ running
//!        │             inner loop (inner.rs): X_c(t+dt) ──▶ IK ──▶ motor targets
//!        │                                                             │
//!        └──────────── physics (physics.rs): contact force on the tool, Rapier step
//! ```
//!
//! Each physics step `k` (time `t = k·dt`), [`Stepper::step_physics_observed`]:
//! 1. **observe** ([`observe`]): the compliant contact at the current state, the F/T sensor
//!    reading, its faults, the last valid reading held over bad ones; the force along each
//!    task axis `f_i = −F·e_i` (compressive positive on the constrained axis). Out: a
//!    [`Sensed`];
//! 2. **control** ([`control`]), at every control tick (`control_period`, a multiple of
//!    `dt`): the controller's measurements built from the observation
//!    ([`control::measurements`]) and one update of each axis controller; its outputs `x_dc`
//!    are held until the next tick ([`HeldCommand`]). With `[sensor] latency = N` the tick
//!    sees the reading taken N ticks earlier, with `[robot] command_latency = M` the command
//!    is in force M ticks after it was computed ([`control::DelayLine`]); the log keeps the
//!    reading of its own step and the command in force;
//! 3. **log** ([`state`], [`log`]): the step's [`LoopState`] (what the accessors read), the
//!    [`Row`] written from it and handed to the sink;
//! 4. **watchdog** ([`watchdog`]): the state against the scenario's limits, a typed
//!    [`StopReason`] (worded by [`Stepper::stop_reason`], outside the loop);
//! 5. **inner loop** ([`inner`]): the compliant tip target `X_c(t+dt) = X_d(t+dt) −
//!    Σ x_dc,i(t+dt)·e_i` (the desired trajectory runs continuously; the controller's command,
//!    its state at the end of the period and its rate, is held as a first-order hold,
//!    `x_dc(t) = x_dc,k+1 + ẋ_dc,k+1·(t − t_k+1)`, which is the filter's own trajectory over
//!    the period for the force axis, whose filter rate settles within microseconds: a
//!    staircase target instead makes the arm ripple at the control rate), the ball centre one
//!    radius behind it, the orientation held; one IK step gives the motor targets;
//! 6. **physics** (`physics.rs`): the contact force is applied to the tool body and Rapier
//!    steps.
//!
//! In the surface frame (`[task] frame = "surface"`, [`surface`]) the task axes turn: at each
//! control tick, before the controller reads the forces, the normal is estimated from the
//! sensed force and the ball centre's motion and the path tracker gives the frame and the
//! velocity; the inner loop tracks the ball centre's target integrated from that velocity and
//! the force axis's offset along the normal (the motion axes' offsets are not applied), with
//! the tool's orientation turned toward the normal where it follows it. The log's task-axis
//! columns stay on the scenario's fixed axes; the surface columns carry the rest.
//!
//! The watchdog stops the run, keeping the log, on a non-finite state, a contact force above
//! `watchdog.max_force`, a filter offset above `watchdog.max_offset` (a diverging
//! controller, or a limit reached by a steady drift with the force error bounded: see
//! [`watchdog::OffsetTrend`]), a joint outside its limits, or a penetration deeper than
//! `watchdog.max_depth` (default: the ball's diameter, the whole ball inside the wall). The
//! ball centre may cross the surface during an impact: the contact's signed distance handles
//! that continuously.

use std::sync::OnceLock;
use std::time::Instant;

use forcetrack_control::reference::MotionProfile;
use forcetrack_control::{AxisCommand, ImpedanceController, TargetImpedance};
use nalgebra::Vector3;
use serde::Serialize;

use crate::arm::{ArmOptions, ArmSim, EffortMonitor, JointEffort};
use crate::contact::{ContactSample, ToolContact};
use crate::error::{Result, SimError};
use crate::faults::{FaultKind, SensorFaults};
use crate::ik::{Chain, IkOptions, InnerLoop};
use crate::scenario::LoadedScenario;

pub mod control;
pub mod inner;
pub mod log;
pub mod observe;
mod physics;
pub mod state;
pub mod surface;
pub mod watchdog;
pub mod wrench;

pub use control::HeldCommand;
pub use log::{Row, column_names, csv_header, push_number, row_values, write_csv_row};
pub use observe::Sensed;
pub use state::{LoopState, SurfaceColumns, WrenchColumns};
pub use surface::SurfaceLoop;
pub use watchdog::{BadReading, StopReason};
pub use wrench::{express, run_sensor};

use observe::{Observer, ReadingHold, WeakMotor};
use watchdog::{Checked, Watchdog};
use wrench::WrenchPath;

/// How a run ended, without its rows (what a streaming run returns).
#[derive(Debug, Clone, Default)]
pub struct RunStats {
    /// Joint names, for the CSV header.
    pub joints: Vec<String>,
    /// Whether the run reached its duration.
    pub complete: bool,
    /// Why it stopped early, worded (the stability check's prediction appended): see
    /// [`Stepper::stop_reason`].
    pub stop_reason: Option<String>,
    /// Why it stopped early, typed: see [`Stepper::stop`].
    pub stop: Option<StopReason>,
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

/// A finished (or stopped) run held in memory: its rows and how it ended.
#[derive(Debug, Clone)]
pub struct RunLog {
    /// The rows, one per physics step.
    pub rows: Vec<Row>,
    /// How the run ended.
    pub stats: RunStats,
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
        let mut s = csv_header(&self.stats.joints);
        for r in &self.rows {
            write_csv_row(&mut s, r);
        }
        s
    }
}

/// What an observer sees after each logged step: the row just logged, the contact force on
/// the tool, the arm (read-only) for poses and velocities, and the motors' torques.
/// Observing never changes the run.
pub struct Observation<'a> {
    /// The logged row.
    pub row: &'a Row,
    /// Contact force on the tool \[N, world\].
    pub force: Vector3<f64>,
    /// The physical arm, before this step's physics.
    pub arm: &'a ArmSim,
    /// Each joint's motor-law torque over the step that ended at the row's time (the one
    /// that brought the arm there; 0 at `t = 0`) \[N·m or N\]
    /// ([`EffortMonitor::last_torques`]).
    pub motor_torques: &'a [f64],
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
    Ok(RunLog { rows, stats })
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
    /// bad reading held too long, or an interrupting sink): see [`Stepper::stop`] and
    /// [`Stepper::stop_reason`].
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
/// Each physics step is the module's stages in order; a control tick falls on every
/// `control_period/physics_dt`-th step (the first at `t = 0`). The watchdog applies whatever
/// drives the offsets. A step is allocation-free beyond what the contact, the arm and the
/// inner loop allocate themselves (the same as [`run_streaming`]'s).
///
/// A clone is the loop's whole state at that step (the arm's Rapier world included, see
/// [`ArmSim`]'s `Clone`): stepped on, it gives the rows the original would, bit for bit. So a
/// stepper built once at `t = 0` and cloned is a fresh run without the build (the Python
/// `Model`/`Sim` split), and a clone taken mid-run is an exact save point.
#[derive(Clone)]
pub struct Stepper {
    loaded: LoadedScenario,
    arm: ArmSim,
    /// The observe stage's contact, sensor, faults and held reading.
    observer: Observer,
    controller: ImpedanceController,
    /// The controller's command in force (or a caller's override).
    held: HeldCommand,
    /// The latencies: the readings of the last `sensor.latency` ticks, the commands of the
    /// last `robot.command_latency`.
    readings: control::DelayLine<Vector3<f64>>,
    /// The ball centres the controller pairs with the readings (`sensor.timestamped`: delayed
    /// with them).
    centres: control::DelayLine<Vector3<f64>>,
    commands: control::DelayLine<[AxisCommand; 3]>,
    inner: InnerLoop,
    watchdog: Watchdog,
    motion: MotionProfile,
    /// The scenario's axes (the fixed frame's; the log's coordinates in every frame).
    axes: [Vector3<f64>; 3],
    /// The surface frame's part of the loop (`None` for the fixed frame).
    surface: Option<SurfaceLoop>,
    /// The tool's axis in its own frame (the one along `into_wall` at the start).
    tool_axis: Vector3<f64>,
    start: Vector3<f64>,
    per_tick: usize,
    steps: usize,
    /// The next step's index (steps taken whole).
    k: usize,
    /// The motor targets in force (the last inner-loop output) \[rad\].
    q_target: Vec<f64>,
    /// What the last step computed (what the accessors read).
    state: LoopState,
    /// The last logged row, written from `state` (what the sink reads).
    row: Row,
    /// Why the run stopped.
    stop: Option<StopReason>,
    /// `stop` worded, with the stability check's prediction: computed once, when first asked.
    stop_text: OnceLock<String>,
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

    /// Reseeds the sensor noise of a stepper at `t = 0` (no step taken): the loop then equals
    /// [`with_sensor_seed`](Self::with_sensor_seed)`(loaded, seed)`'s, without rebuilding it.
    /// Fails after a step, and with an identified payload (`sensor.compensation =
    /// "identified"`: the identification runs on the seeded sensor, so only a rebuild gives
    /// that run).
    pub fn reseed_sensor(&mut self, seed: u64) -> Result<()> {
        if self.produced > 0 {
            return Err(crate::error::invalid(
                "sensor.seed",
                "the sensor is reseeded only before the first step",
            ));
        }
        let s = &self.loaded.scenario;
        if s.sensor.compensation == crate::sensor::Compensation::Identified {
            return Err(crate::error::invalid(
                "sensor.seed",
                "an identified payload is identified on the seeded sensor: build a new stepper",
            ));
        }
        self.observer.sensor =
            crate::sensor::FtSensor::new(crate::sensor::SensorOptions { seed, ..s.sensor })?;
        Ok(())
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
            vec![std::sync::Arc::clone(&loaded.wall)],
            s.contact,
        )?;
        // The scenario's seed drives the sensor noise unless the sensor section sets its own;
        // an identified payload is identified on that sensor before the task.
        let (sensor, identified) = wrench::run_sensor(loaded, seed)?;
        let wrench = WrenchPath::new(loaded, &arm, identified);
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
                weak.push(WeakMotor {
                    fault: f.clone(),
                    dof,
                    cap: *max_torque,
                    effort,
                    on: false,
                });
            }
        }
        let axes = loaded.axes.map(|a| a.into_inner());
        let start = Vector3::from(s.task.start);
        let efforts = EffortMonitor::new(&arm);
        let mut stepper = Self {
            arm,
            observer: Observer {
                contact,
                sensor,
                sensor_faults: SensorFaults::new(&loaded.faults),
                hold: ReadingHold::default(),
                weak,
                sample: ContactSample::default(),
                wrench,
            },
            controller,
            held: HeldCommand::default(),
            readings: control::DelayLine::new(s.sensor.latency),
            centres: control::DelayLine::new(if s.sensor.timestamped {
                s.sensor.latency
            } else {
                0
            }),
            commands: control::DelayLine::new(s.robot.command_latency),
            inner,
            watchdog: Watchdog::new(s.watchdog, s.task.desired_force, model.dof_limits()),
            motion: s.task.motion.profile(),
            axes,
            surface: SurfaceLoop::new(loaded)?,
            tool_axis: loaded.orientation.inverse() * axes[0],
            start,
            per_tick: (s.control_period / dt).round() as usize,
            steps: (s.duration / dt).round() as usize,
            k: 0,
            q_target: loaded.q0.clone(),
            state: LoopState {
                t: 0.0,
                desired: [0.0; 3],
                compliant: [0.0; 3],
                actual: [0.0; 3],
                forces: [0.0; 3],
                force_error: 0.0,
                stiffness: None,
                offset: [0.0; 3],
                depth: 0.0,
                wall_stiffness: 0.0,
                contact_force: Vector3::zeros(),
                q: loaded.q0.clone(),
                surface: SurfaceColumns::default(),
                wrench: WrenchColumns::default(),
            },
            row: Row::new(model.ndofs(), s.task.desired_force),
            stop: None,
            stop_text: OnceLock::new(),
            failed: false,
            produced: 0,
            last_time: 0.0,
            bd: Breakdown::default(),
            bd_samples: 0,
            efforts,
            clock: Instant::now(),
            loaded: loaded.clone(),
        };
        stepper.preview();
        stepper.clock = Instant::now();
        Ok(stepper)
    }

    /// The state and row before the first step: the initial pose at `t = 0`, no force, the
    /// offsets at rest (every field is overwritten by the first step).
    fn preview(&mut self) {
        let coords = self.coords();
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
        let tip = centre + self.axes[0] * self.loaded.scenario.tool.radius;
        let xd = self.loaded.desired_tip(0.0);
        let state = &mut self.state;
        state.desired = coords(&xd);
        state.compliant = coords(&xd);
        state.actual = coords(&tip);
        state.force_error = self.loaded.scenario.task.desired_force;
        state.wall_stiffness = self.loaded.stiffness.at(0.0);
        state.q.clear();
        state.q.extend_from_slice(&self.loaded.q0);
        self.row.write_from(&self.state, &self.q_target);
    }

    /// World vectors → their coordinates on the task axes.
    fn coords(&self) -> impl Fn(&Vector3<f64>) -> [f64; 3] + use<> {
        let [ex, ey, ez] = self.axes;
        move |v: &Vector3<f64>| [v.dot(&ex), v.dot(&ey), v.dot(&ez)]
    }

    /// The compliant tip target `X_c(τ) = X_d(τ) − Σ x_dc,i(τ)·e_i` \[m, world\], the
    /// offsets held at `tau`.
    fn compliant(&self, tau: f64) -> Vector3<f64> {
        if let Some(surface) = &self.surface {
            // The surface frame's target is integrated step by step: the ball centre's, at
            // the step's time, one radius behind the tip along the normal.
            return surface.target() + surface.axes()[0] * self.loaded.scenario.tool.radius;
        }
        inner::compliant(
            self.loaded.desired_tip(tau),
            &self.axes,
            self.held.held(tau),
        )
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

    /// The stages of one step in order; a stop found by observe, the control tick or the
    /// watchdog ends the step after the log.
    fn step_inner(
        &mut self,
        offset_override: Option<[f64; 3]>,
        sink: &mut dyn FnMut(&Observation<'_>) -> Result<()>,
    ) -> Result<StepOutcome> {
        let dt = self.loaded.scenario.physics_dt;
        let k = self.k;
        let t = k as f64 * dt;
        // One step in each run of BREAKDOWN_EVERY, at an offset that cycles through them all,
        // so that stages running at a fraction of the rate (the controller) are timed fairly.
        let timed = k % BREAKDOWN_EVERY == (k / BREAKDOWN_EVERY) % BREAKDOWN_EVERY;
        let now = || timed.then(Instant::now);
        let t0 = now();
        // 1. Observe.
        let axes = self.task_axes();
        let mut sensed = self
            .observer
            .observe(&mut self.arm, &self.loaded, &axes, t, dt)?;
        let tick = self.k.is_multiple_of(self.per_tick);
        // The reading the controller sees: the one taken `sensor.latency` ticks ago.
        let (seen, seen_centre) = if tick {
            (
                self.readings.pass(sensed.force_world),
                self.centres.pass(sensed.centre),
            )
        } else {
            (sensed.force_world, sensed.centre)
        };
        if let Some(surface) = self.surface.as_mut()
            && tick
        {
            // The frame turns at the tick, before the controller reads the forces along it.
            let period = self.loaded.scenario.control_period;
            surface.tick(&seen, &seen_centre, t, period)?;
            let [ex, ey, ez] = *surface.axes();
            let f = sensed.force_world;
            sensed.forces = [-f.dot(&ex), -f.dot(&ey), -f.dot(&ez)];
        }
        let seen = Seen {
            forces: if seen == sensed.force_world {
                sensed.forces
            } else {
                self.task_axes().map(|e| -seen.dot(&e))
            },
            force_world: seen,
            centre: seen_centre,
        };
        let t1 = now();
        // 2. Control at the ticks (or the caller's offsets).
        let xd = self.loaded.desired_tip(t);
        let mut stop = sensed.bad.take();
        if let Some(e) = self.control(offset_override, (&sensed, &seen), &xd, t) {
            stop = Some(e);
        }
        let t2 = now();
        // 3. The state at t with the command in force, and its log row.
        self.record_state(t, &sensed, &xd);
        self.row.write_from(&self.state, &self.q_target);
        let observed = sink(&Observation {
            row: &self.row,
            force: sensed.contact_force,
            arm: &self.arm,
            motor_torques: self.efforts.last_torques(),
        });
        self.produced += 1;
        self.last_time = t;
        match observed {
            Ok(()) => {}
            Err(SimError::Interrupted) => {
                self.stop = Some(StopReason::Interrupted);
                return Ok(StepOutcome::Stopped);
            }
            Err(e) => return Err(e),
        }
        // 4. Watchdog.
        if k.is_multiple_of(self.per_tick) {
            self.watchdog
                .record_tick(self.state.offset, self.state.force_error);
        }
        if stop.is_none() {
            let checked = Checked {
                t,
                q: &self.state.q,
                force: sensed.contact_force.norm(),
                offset: self.state.offset,
                depth: sensed.depth,
            };
            let names = || self.loaded.model.dof_names();
            stop = self.watchdog.check(&checked, |i| {
                names().get(i).map_or_else(String::new, |n| n.to_string())
            });
        }
        if stop.is_some() {
            self.stop = stop;
            return Ok(StepOutcome::Stopped);
        }
        // 5. Inner loop towards X_c(t + dt).
        if let Some(surface) = self.surface.as_mut() {
            surface.advance(self.held.held(t + dt), dt);
        }
        let target = inner::InnerTarget {
            tip: self.compliant(t + dt),
            into_wall: self.task_axes()[0],
            radius: self.loaded.scenario.tool.radius,
            orientation: self
                .surface
                .as_ref()
                .map_or(self.loaded.orientation, SurfaceLoop::orientation),
        };
        let cmd = inner::inner_loop(
            &mut self.inner,
            &self.loaded.model,
            &mut self.arm,
            &target,
            dt,
        )?;
        let t3 = now();
        // 6. Physics; the motor targets become the ones in force.
        physics::physics(&self.observer, &mut self.arm);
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

    /// The control stage of the step at `t` (desired tip `xd`): a caller's override held
    /// (in force at once, and for the command latency's ticks after it ends), or at a tick
    /// the controller updated with the measurements built from `sensed`, the force being
    /// the reading it `seen` (the latency's). Returns the stop of a controller that refused
    /// its measurements.
    fn control(
        &mut self,
        offset_override: Option<[f64; 3]>,
        (sensed, seen): (&Sensed, &Seen),
        xd: &Vector3<f64>,
        t: f64,
    ) -> Option<StopReason> {
        let s = &self.loaded.scenario;
        if let Some(o) = offset_override {
            self.held
                .set_override(o, s.task.desired_force - sensed.forces[0], t);
            self.commands.fill(&self.held.command);
            None
        } else if self.k.is_multiple_of(self.per_tick) {
            let mut m = control::measurements(&control::MeasurementInputs {
                axes: self.task_axes(),
                // In the surface frame the friction the normal estimate measured is removed
                // from the force the law's wall observers read across the axis: they would
                // otherwise take it for a tilt and its power for a wall rate, `−μ·v`, which
                // their slow correction cancels at a steady speed but not as the speed changes
                // (a burr's edge).
                force_world: match self.surface.as_ref() {
                    Some(surface) => seen.force_world + surface.friction_removed(),
                    None => seen.force_world,
                },
                forces: seen.forces,
                desired_force: s.task.desired_force,
                desired: *xd,
                centre: seen.centre,
                radius: s.tool.radius,
                motion_speed: self
                    .surface
                    .as_ref()
                    .map_or_else(|| self.motion.velocity(t), SurfaceLoop::tangential_speed),
                // The surface frame does not apply the motion axes' offsets: their rates are
                // no motion of the tool.
                offset_rates: match self.surface {
                    Some(_) => [self.held.command[0].offset_rate, 0.0, 0.0],
                    None => self.held.command.map(|c| c.offset_rate),
                },
            });
            if let Some(surface) = &self.surface {
                // The normal coordinate of the frame that slides with the surface.
                let x_d = s.task.desired_position;
                m[0].desired_position = x_d;
                m[0].position = surface.position(x_d, &seen.centre);
            }
            control::tick(
                &mut self.controller,
                (&mut self.held, &mut self.commands),
                &m,
                t,
                s.control_period,
            )
            .err()
            .map(|error| StopReason::ControllerError { t, error })
        } else {
            None
        }
    }

    /// The state at `t`: the arm's joints, the tip, the desired and compliant targets
    /// (`xd` = `X_d(t)`), the sensed forces and the offsets in force.
    fn record_state(&mut self, t: f64, sensed: &Sensed, xd: &Vector3<f64>) {
        let coords = self.coords();
        let radius = self.loaded.scenario.tool.radius;
        let e0 = self.task_axes()[0];
        let tip = sensed.centre + e0 * radius;
        let offset = self.held.held(t);
        let xc = self.compliant(t);
        // The surface frame's desired tip: the compliant one plus the offset along the normal.
        let desired = match &self.surface {
            Some(surface) => xc + e0 * surface.embodied()[0],
            None => *xd,
        };
        self.state.surface = self.surface_columns(sensed);
        self.state.wrench = sensed.columns;
        self.arm.positions_into(&mut self.state.q);
        let state = &mut self.state;
        state.t = t;
        state.desired = coords(&desired);
        state.compliant = coords(&xc);
        state.actual = coords(&tip);
        state.forces = sensed.forces;
        state.force_error = self.loaded.scenario.task.desired_force - sensed.forces[0];
        state.stiffness = self.held.command[0].stiffness;
        state.offset = offset;
        state.depth = sensed.depth;
        state.wall_stiffness = sensed.wall_stiffness;
        state.contact_force = sensed.contact_force;
    }

    /// The task axes in force: the scenario's, or the surface frame's (turning with the
    /// estimated normal).
    fn task_axes(&self) -> [Vector3<f64>; 3] {
        self.surface.as_ref().map_or(self.axes, |s| *s.axes())
    }

    /// The surface columns of the step: the sensed wrench, the true normal and tangential
    /// force, the geometry against the estimate, the tool's tilt, the path deviation.
    fn surface_columns(&self, sensed: &Sensed) -> SurfaceColumns {
        let estimated = -self.task_axes()[0];
        let mut c = SurfaceColumns {
            wrench_world: sensed.wrench[0],
            wrench_sensor: sensed.wrench[1],
            estimated_normal: estimated.into(),
            normal_error_deg: f64::NAN,
            tilt_deg: f64::NAN,
            path_deviation: f64::NAN,
            ..SurfaceColumns::default()
        };
        let Some((point, n)) = sensed.geometry else {
            c.contact_point = [f64::NAN; 3];
            return c;
        };
        let f = sensed.contact_force;
        c.normal_force = f.dot(&n);
        c.tangential_force = (f - n * c.normal_force).norm();
        c.contact_point = point.into();
        c.true_normal = n.into();
        c.in_contact = true;
        c.normal_error_deg = angle_deg(&estimated, &n);
        let tool = self.arm.body_pose(self.loaded.tool.body) * self.loaded.tool.pose;
        c.tilt_deg = angle_deg(&(tool.rotation * self.tool_axis), &-n);
        if let Some(surface) = &self.surface
            && let Some(cmd) = surface.command()
            && cmd.segment < surface.path_segments()
            && let Some((w, b)) = cmd.plane
        {
            // Distance from the section plane, measured in the tangent plane.
            let across = (1.0 - b.dot(&n).powi(2)).max(1e-12).sqrt();
            c.path_deviation = (point - w).dot(&b).abs() / across;
        }
        c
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
        self.failed || self.stop.is_some() || self.k >= self.steps
    }

    /// Whether the run reached its duration without a stop.
    pub fn complete(&self) -> bool {
        self.stop.is_none() && !self.failed && self.produced == self.steps
    }

    /// Why the run stopped, typed; `None` while running or when complete.
    pub fn stop(&self) -> Option<&StopReason> {
        self.stop.as_ref()
    }

    /// Why the run stopped, as in a run's summary: the stop's wording with the stability
    /// check's prediction appended (see [`word_stop`]), or `interrupted`; `None` while
    /// running or when complete. The prediction costs a `k_e` scan: computed at the first
    /// call, then kept.
    pub fn stop_reason(&self) -> Option<&str> {
        let stop = self.stop.as_ref()?;
        Some(self.stop_text.get_or_init(|| word_stop(&self.loaded, stop)))
    }

    /// What the last step computed (before the first, the initial pose at `t = 0`).
    pub fn state(&self) -> &LoopState {
        &self.state
    }

    /// The sensed force along each task axis at the last row, `f_i = −F·e_i` \[N\]
    /// (compressive positive on the constrained axis; the held reading on a bad one).
    pub fn forces(&self) -> [f64; 3] {
        self.state.forces
    }

    /// The true contact force on the tool at the last row \[N, world\].
    pub fn contact_force(&self) -> Vector3<f64> {
        self.state.contact_force
    }

    /// The offsets `x_dc` on the task axes at the last row \[m\].
    pub fn offsets(&self) -> [f64; 3] {
        self.state.offset
    }

    /// The adapted target stiffness `k(t)` at the last row \[N/m\], where defined.
    pub fn stiffness(&self) -> Option<f64> {
        self.state.stiffness
    }

    /// The tool tip's position on the task axes at the last row \[m\].
    pub fn tool_position(&self) -> [f64; 3] {
        self.state.actual
    }

    /// The desired tip position on the task axes at the last row \[m\].
    pub fn desired_position(&self) -> [f64; 3] {
        self.state.desired
    }

    /// The joint positions at the last row \[rad\].
    pub fn joint_positions(&self) -> &[f64] {
        &self.state.q
    }

    /// The joint names, in the order of [`joint_positions`](Self::joint_positions).
    pub fn joint_names(&self) -> Vec<String> {
        self.loaded.joint_names()
    }

    /// How the run has gone so far, as [`run_streaming`] returns it at its end.
    pub fn stats(&self) -> RunStats {
        let n = self.bd_samples.max(1) as f64 / 1e6;
        let bd = &self.bd;
        RunStats {
            complete: self.complete(),
            stop_reason: self.stop_reason().map(str::to_string),
            stop: self.stop.clone(),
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

/// The reading the control tick sees (after the sensor latency): world force, and along
/// the task axes `f_i = −F·e_i` \[N\].
struct Seen {
    force_world: Vector3<f64>,
    forces: [f64; 3],
    /// The ball centre paired with the reading (`sensor.timestamped`: of its time).
    centre: Vector3<f64>,
}

/// The angle between two vectors \[deg\] (`atan2` of the cross and dot products: accurate at
/// small angles, where `acos` of the dot product loses half the digits).
fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b)).to_degrees()
}

/// `stop` worded as a run's summary says it: its `Display`, then (for every stop but
/// [`StopReason::Interrupted`]) `; ` and what `loaded`'s stability check predicted: `the
/// stability check predicted a stable loop|instability (spectral radius ρ at k_e = … N/m)`,
/// or that the check failed.
pub fn word_stop(loaded: &LoadedScenario, stop: &StopReason) -> String {
    if !stop.wants_prediction() {
        return stop.to_string();
    }
    let prediction = match loaded.stability() {
        Ok(rep) => format!(
            "the stability check predicted {} (spectral radius {:.4} at k_e = {} N/m{})",
            if loaded.predicted_stable(&rep) {
                "a stable loop"
            } else {
                "instability"
            },
            rep.spectral_radius,
            rep.wall_stiffness,
            loaded
                .latency_text()
                .map_or_else(String::new, |l| format!(", {l}"))
        ),
        Err(e) => format!("the stability check failed: {e}"),
    };
    format!("{stop}; {prediction}")
}
