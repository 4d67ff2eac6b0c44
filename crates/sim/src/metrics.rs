//! Figures of merit of a run, computed once here for the CLI, the reports and the tests.
//!
//! Phases: the first hold `[0, motion.start)`, the motion `[motion.start, motion.end]`, the
//! final hold. All forces in N, times in s, lengths in m; `None` where not applicable.

use forcetrack_control::{AxisMode, Realization};
use serde::{Deserialize, Serialize};

use crate::arm::JointEffort;
use crate::runner::{Row, RunLog, RunStats};
use crate::scenario::LoadedScenario;

/// Band \[N\] within which the force counts as settled / recovered.
pub const SETTLED_BAND_N: f64 = 0.01;

/// How long \[s\] the force must stay within [`SETTLED_BAND_N`] of `f_d` after a stiffness
/// step to count as back (a later, unrelated disturbance, e.g. the next corner of a burr,
/// does not undo a recovery).
pub const RECOVERY_HOLD_S: f64 = 0.1;

/// A steady window counts as settled when the means of its two halves differ by at most this
/// \[N\] (the paper's `e_ss` is 5e-5 N: a drift of 1e-6 N across the window is resolved).
pub const SETTLED_DRIFT_N: f64 = 1e-6;

/// Length \[s\] of the steady windows (the end of the first hold, the end of the run).
pub const STEADY_WINDOW_S: f64 = 0.5;

/// The metrics of `summary.json` (read back from it, or from `compare.json`'s entries, by
/// `Deserialize`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Scenario name.
    pub scenario: String,
    /// Whether the run reached its duration.
    pub complete: bool,
    /// Why it stopped early.
    pub stop_reason: Option<String>,
    /// Mean `e_f` over the last 0.5 s of the first hold.
    pub steady_force_error_n: Option<f64>,
    /// Whether that window has settled (its halves' means within [`SETTLED_DRIFT_N`]): on a
    /// stiff wall or with a slow gain set the first hold may be too short.
    pub steady_window_settled: Option<bool>,
    /// Mean `e_f` over the last 0.5 s of the run, when that lies in the final hold.
    pub final_steady_force_error_n: Option<f64>,
    /// Whether the final window has settled.
    pub final_window_settled: Option<bool>,
    /// RMS of `e_f` during the motion.
    pub rms_force_error_motion_n: Option<f64>,
    /// Largest `|e_f|` during the motion.
    pub max_force_error_motion_n: Option<f64>,
    /// Largest measured force.
    pub peak_force_n: f64,
    /// `peak − f_d`, when the peak exceeds `f_d`.
    pub overshoot_n: Option<f64>,
    /// From first contact until `|e_f − e_f,steady| ≤ 0.01 N` for the rest of the first hold.
    pub settling_time_s: Option<f64>,
    /// From the (first) stiffness step until `|e_f| ≤ 0.01 N` and stays so for
    /// [`RECOVERY_HOLD_S`] (or to the end of the phase the step falls in).
    pub recovery_time_after_stiffness_step_s: Option<f64>,
    /// Largest `|y − y_d|` on the motion axis during the motion.
    pub max_motion_tracking_error_m: Option<f64>,
    /// Time without contact after first contact.
    pub contact_lost_s: f64,
    /// Time without contact during the motion.
    pub contact_lost_motion_s: f64,
    /// Steady error the law predicts, `f_d/(1 + k0·k_f)` (eq. 13); for pure impedance
    /// `f_d − k·k_e/(k + k_e)·(x_d − x_e)` (eq. 5) with the initial `k_e`.
    pub predicted_steady_error_n: f64,
    /// The equivalent-damping realization's force lag on the wall's slopes at the nominal
    /// peak speed, `b_eff·s·v/(1 + k0·k_f)` (DESIGN §1), for a parametric wall with a feature.
    pub slope_error_prediction_n: Option<f64>,
    /// Mean adapted stiffness over the steady window.
    pub adapted_stiffness_steady_n_per_m: Option<f64>,
    /// Physics steps taken.
    pub physics_steps: usize,
    /// Wall-clock time of the run.
    pub wall_time_s: f64,
    /// Each joint's peak motor torque against its URDF effort limit, and the time it spent
    /// saturated ([`crate::arm::EffortMonitor`]).
    pub joint_efforts: Vec<JointEffort>,
    /// The joints whose motor saturated (asked for more than the effort limit) at any time.
    pub saturated_joints: Vec<String>,
    /// The contact in the surface's own frame during the motion, graded with the wall's
    /// geometry (for every task frame: the fixed frame's too).
    pub surface: SurfaceMetrics,
}

/// The figures of merit in the surface's frame, over the motion window, from the log's surface
/// columns ([`crate::runner::SurfaceColumns`]): the true normal force `N = F·n` against `f_d`,
/// the friction, the estimated normal against the true one, the tool's tilt, the path
/// deviation. `None` where no row of the window defines the quantity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct SurfaceMetrics {
    /// The task frame: `fixed` or `surface`.
    pub frame: String,
    /// Largest `|f_d − N|` (a row out of contact counts `N = 0`).
    pub max_normal_force_error_motion_n: Option<f64>,
    /// RMS of `f_d − N`.
    pub rms_normal_force_error_motion_n: Option<f64>,
    /// Largest tangential (friction) force.
    pub max_tangential_force_motion_n: Option<f64>,
    /// RMS angle between the normal pressed along and the true one \[deg\].
    pub rms_normal_angle_error_motion_deg: Option<f64>,
    /// Largest such angle \[deg\].
    pub max_normal_angle_error_motion_deg: Option<f64>,
    /// RMS tilt of the tool axis from the true normal \[deg\].
    pub rms_tilt_motion_deg: Option<f64>,
    /// Largest tilt \[deg\].
    pub max_tilt_motion_deg: Option<f64>,
    /// RMS distance of the contact point from the path, in the tangent plane \[m\].
    pub rms_path_deviation_motion_m: Option<f64>,
    /// Largest such distance \[m\].
    pub max_path_deviation_motion_m: Option<f64>,
}

/// Sums of squares, counts and maxima of the surface metrics.
#[derive(Debug, Clone, Copy, Default)]
struct SurfaceSums {
    normal: Stat,
    tangential: Stat,
    angle: Stat,
    tilt: Stat,
    deviation: Stat,
}

/// The RMS and the largest magnitude of a quantity, kept on line (NaN values skipped).
#[derive(Debug, Clone, Copy, Default)]
struct Stat {
    sq: f64,
    n: usize,
    max: f64,
}

impl Stat {
    fn push(&mut self, v: f64) {
        if v.is_finite() {
            self.sq += v * v;
            self.n += 1;
            self.max = self.max.max(v.abs());
        }
    }

    fn rms(&self) -> Option<f64> {
        (self.n > 0).then(|| (self.sq / self.n as f64).sqrt())
    }

    fn max(&self) -> Option<f64> {
        (self.n > 0).then_some(self.max)
    }
}

impl SurfaceSums {
    fn push(&mut self, r: &Row) {
        let c = &r.surface;
        self.normal.push(r.desired_force - c.normal_force);
        self.tangential.push(c.tangential_force);
        self.angle.push(c.normal_error_deg);
        self.tilt.push(c.tilt_deg);
        self.deviation.push(c.path_deviation);
    }

    fn metrics(&self, frame: &str) -> SurfaceMetrics {
        SurfaceMetrics {
            frame: frame.to_string(),
            max_normal_force_error_motion_n: self.normal.max(),
            rms_normal_force_error_motion_n: self.normal.rms(),
            max_tangential_force_motion_n: self.tangential.max(),
            rms_normal_angle_error_motion_deg: self.angle.rms(),
            max_normal_angle_error_motion_deg: self.angle.max(),
            rms_tilt_motion_deg: self.tilt.rms(),
            max_tilt_motion_deg: self.tilt.max(),
            rms_path_deviation_motion_m: self.deviation.rms(),
            max_path_deviation_motion_m: self.deviation.max(),
        }
    }
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// Computes the metrics of `log`, a run of `loaded` held in memory (the same numbers as
/// [`MetricsBuilder`] fed the rows as they come).
pub fn compute(loaded: &LoadedScenario, log: &RunLog) -> Metrics {
    let mut b = MetricsBuilder::new(loaded);
    for r in &log.rows {
        b.push(r);
    }
    b.finish(&log.stats)
}

/// The metrics computed on line, one row at a time, in memory bounded by the scenario's
/// phases, not by the run's length: what is kept are running sums and extrema, and the
/// force errors of the first hold (for the settling time, which is measured against the
/// hold's final value) and of the two 0.5 s steady windows.
#[derive(Debug, Clone)]
pub struct MetricsBuilder {
    name: String,
    desired_force: f64,
    dt: f64,
    m0: f64,
    m1: f64,
    duration: f64,
    step_time: Option<f64>,
    step_phase_end: f64,
    predicted_steady_error_n: f64,
    slope_error_prediction_n: Option<f64>,
    // Running state.
    hold_errors: Vec<f64>,
    hold_stiffness: (f64, usize),
    first_hold: Vec<(f64, f64)>,
    final_errors: Vec<f64>,
    motion_sq: f64,
    motion_n: usize,
    motion_max: f64,
    motion_track: f64,
    motion_lost: usize,
    peak: f64,
    first_contact: Option<f64>,
    lost_after_contact: usize,
    recovery_since: Option<f64>,
    recovery: Option<f64>,
    last_t: Option<f64>,
    surface_frame: bool,
    surface: SurfaceSums,
}

impl MetricsBuilder {
    /// Ready for the rows of a run of `loaded`.
    pub fn new(loaded: &LoadedScenario) -> Self {
        let s = &loaded.scenario;
        let m = &s.task.motion;
        let (m0, m1) = loaded.motion_window();
        let axis = s.controller.force_axis();
        let x_e = loaded.wall_position();
        let predicted_steady_error_n = match axis.mode {
            // Zero on any linear wall (Jung); zero with exact estimates (Seraji).
            AxisMode::JungHsiaBonitz { .. } | AxisMode::SerajiColbaugh { .. } => 0.0,
            AxisMode::ForceTracking { gains, .. } => {
                gains.steady_error(axis.impedance.stiffness, s.task.desired_force)
            }
            AxisMode::Impedance => {
                s.task.desired_force
                    - axis
                        .impedance
                        .steady_force(loaded.stiffness.initial, s.task.desired_position - x_e)
            }
        };
        let slope_error_prediction_n = match (axis.mode, loaded.wall.parametric) {
            (
                AxisMode::ForceTracking {
                    gains,
                    realization: Realization::EquivalentDamping { nominal_stiffness },
                },
                Some((_, Some(f))),
            ) => {
                let v = 1.875 * m.distance.abs() / m.duration;
                Some(gains.slope_lag(
                    axis.impedance.damping,
                    axis.impedance.stiffness,
                    nominal_stiffness,
                    2.0 * f.depth / f.base_width * v,
                ))
            }
            _ => None,
        };
        let step_time = loaded.stiffness.change_times().first().copied();
        // The end of the phase the (first) stiffness step falls in.
        let step_phase_end = match step_time {
            Some(ts) if ts < m0 => m0,
            Some(ts) if ts <= m1 => m1,
            _ => s.duration,
        };
        Self {
            name: s.name.clone(),
            desired_force: s.task.desired_force,
            dt: s.physics_dt,
            m0,
            m1,
            duration: s.duration,
            step_time,
            step_phase_end,
            predicted_steady_error_n,
            slope_error_prediction_n,
            hold_errors: Vec::new(),
            hold_stiffness: (0.0, 0),
            first_hold: Vec::new(),
            final_errors: Vec::new(),
            motion_sq: 0.0,
            motion_n: 0,
            motion_max: 0.0,
            motion_track: 0.0,
            motion_lost: 0,
            peak: 0.0,
            first_contact: None,
            lost_after_contact: 0,
            recovery_since: None,
            recovery: None,
            last_t: None,
            surface_frame: loaded.surface_path().is_some(),
            surface: SurfaceSums::default(),
        }
    }

    /// Takes one row (rows in time order).
    pub fn push(&mut self, r: &Row) {
        let (m0, m1) = (self.m0, self.m1);
        let t = r.t;
        if t >= m0 - STEADY_WINDOW_S && t < m0 {
            self.hold_errors.push(r.force_error);
            if let Some(k) = r.stiffness {
                self.hold_stiffness.0 += k;
                self.hold_stiffness.1 += 1;
            }
        }
        if t >= self.duration - STEADY_WINDOW_S && t < self.duration + 1.0 {
            self.final_errors.push(r.force_error);
        }
        if t >= m0 && t <= m1 {
            self.motion_sq += r.force_error * r.force_error;
            self.motion_n += 1;
            self.motion_max = self.motion_max.max(r.force_error.abs());
            self.motion_track = self.motion_track.max((r.actual[1] - r.desired[1]).abs());
            self.surface.push(r);
            if r.depth <= 0.0 {
                self.motion_lost += 1;
            }
        }
        self.peak = self.peak.max(r.force);
        if self.first_contact.is_none() && r.depth > 0.0 {
            self.first_contact = Some(t);
        }
        if let Some(tc) = self.first_contact {
            if r.depth <= 0.0 {
                self.lost_after_contact += 1;
            }
            if t >= tc && t < m0 {
                self.first_hold.push((t, r.force_error));
            }
        }
        // The first instant after the step from which the force stays in the band for
        // RECOVERY_HOLD_S, or to the end of the phase.
        if let Some(ts) = self.step_time
            && self.recovery.is_none()
            && t >= ts
            && t <= self.step_phase_end
        {
            if r.force_error.abs() > SETTLED_BAND_N {
                self.recovery_since = None;
            } else {
                let t0 = *self.recovery_since.get_or_insert(t);
                if t - t0 >= RECOVERY_HOLD_S {
                    self.recovery = Some(t0 - ts);
                }
            }
        }
        self.last_t = Some(t);
    }

    /// The metrics, given how the run ended.
    pub fn finish(&self, stats: &RunStats) -> Metrics {
        let dt = self.dt;
        let reached_hold = self.last_t.is_some_and(|t| t >= self.m0 - dt);
        let window = |w: &[f64]| -> (Option<f64>, Option<bool>) {
            if w.len() < 2 {
                return (None, None);
            }
            let half = w.len() / 2;
            let (a, b) = (
                mean(w[..half].iter().copied()),
                mean(w[half..].iter().copied()),
            );
            let settled = a.zip(b).map(|(a, b)| (a - b).abs() <= SETTLED_DRIFT_N);
            (mean(w.iter().copied()), settled)
        };
        let (steady_force_error_n, steady_window_settled) = if reached_hold {
            (
                mean(self.hold_errors.iter().copied()),
                window(&self.hold_errors).1,
            )
        } else {
            (None, None)
        };
        let adapted_stiffness_steady_n_per_m = (reached_hold && self.hold_stiffness.1 > 0)
            .then(|| self.hold_stiffness.0 / self.hold_stiffness.1 as f64);
        let (final_steady_force_error_n, final_window_settled) =
            if stats.complete && self.duration - STEADY_WINDOW_S >= self.m1 {
                window(&self.final_errors)
            } else {
                (None, None)
            };
        let (rms, max, track) = if self.motion_n == 0 {
            (None, None, None)
        } else {
            (
                Some((self.motion_sq / self.motion_n as f64).sqrt()),
                Some(self.motion_max),
                // The surface frame's motion is not along the scenario's axis: its path
                // deviation is in `surface`.
                (!self.surface_frame).then_some(self.motion_track),
            )
        };
        let settling_time_s = match (self.first_contact, steady_force_error_n) {
            (Some(tc), Some(ess)) => {
                let last_out = self
                    .first_hold
                    .iter()
                    .filter(|(_, e)| (e - ess).abs() > SETTLED_BAND_N)
                    .map(|&(t, _)| t)
                    .fold(tc, f64::max);
                Some(last_out - tc)
            }
            _ => None,
        };
        let recovery_time_after_stiffness_step_s = match self.step_time {
            Some(ts)
                if self
                    .last_t
                    .is_some_and(|t| t >= self.step_phase_end - 2.0 * dt) =>
            {
                self.recovery.or(self.recovery_since.map(|t0| t0 - ts))
            }
            _ => None,
        };
        Metrics {
            scenario: self.name.clone(),
            complete: stats.complete,
            stop_reason: stats.stop_reason.clone(),
            steady_force_error_n,
            steady_window_settled,
            final_steady_force_error_n,
            final_window_settled,
            rms_force_error_motion_n: rms,
            max_force_error_motion_n: max,
            peak_force_n: self.peak,
            overshoot_n: (self.peak > self.desired_force).then_some(self.peak - self.desired_force),
            settling_time_s,
            recovery_time_after_stiffness_step_s,
            max_motion_tracking_error_m: track,
            contact_lost_s: self
                .first_contact
                .map_or(0.0, |_| self.lost_after_contact as f64 * dt),
            contact_lost_motion_s: self.motion_lost as f64 * dt,
            predicted_steady_error_n: self.predicted_steady_error_n,
            slope_error_prediction_n: self.slope_error_prediction_n,
            adapted_stiffness_steady_n_per_m,
            physics_steps: stats.physics_steps,
            wall_time_s: stats.wall_time_s,
            joint_efforts: stats.efforts.clone(),
            saturated_joints: stats
                .efforts
                .iter()
                .filter(|e| e.saturated())
                .map(|e| e.joint.clone())
                .collect(),
            surface: self.surface.metrics(if self.surface_frame {
                "surface"
            } else {
                "fixed"
            }),
        }
    }
}
