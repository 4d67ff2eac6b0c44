//! Figures of merit of a run, computed once here for the CLI, the reports and the tests.
//!
//! Phases: the first hold `[0, motion.start)`, the motion `[motion.start, motion.end]`, the
//! final hold. All forces in N, times in s, lengths in m; `None` where not applicable.

use forcetrack_control::{AxisMode, Realization};
use serde::Serialize;

use crate::runner::{Row, RunLog};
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

/// The metrics of `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// Computes the metrics of `log`, a run of `loaded`.
pub fn compute(loaded: &LoadedScenario, log: &RunLog) -> Metrics {
    let s = &loaded.scenario;
    let m = &s.task.motion;
    let (m0, m1) = (m.start, m.start + m.duration);
    let rows = &log.rows;
    let hold: Vec<_> = rows
        .iter()
        .filter(|r| r.t >= m0 - 0.5 && r.t < m0)
        .collect();
    let reached_hold = rows.last().is_some_and(|r| r.t >= m0 - log_dt(log));
    let steady_force_error_n = if reached_hold {
        mean(hold.iter().map(|r| r.force_error))
    } else {
        None
    };
    let adapted_stiffness_steady_n_per_m = if reached_hold {
        mean(hold.iter().filter_map(|r| r.stiffness))
    } else {
        None
    };
    let motion: Vec<_> = rows.iter().filter(|r| r.t >= m0 && r.t <= m1).collect();
    let (rms, max) = if motion.is_empty() {
        (None, None)
    } else {
        let sq = motion
            .iter()
            .map(|r| r.force_error * r.force_error)
            .sum::<f64>()
            / motion.len() as f64;
        (
            Some(sq.sqrt()),
            Some(
                motion
                    .iter()
                    .map(|r| r.force_error.abs())
                    .fold(0.0, f64::max),
            ),
        )
    };
    let max_motion_tracking_error_m = (!motion.is_empty()).then(|| {
        motion
            .iter()
            .map(|r| (r.actual[1] - r.desired[1]).abs())
            .fold(0.0, f64::max)
    });
    let peak_force_n = rows.iter().map(|r| r.force).fold(0.0, f64::max);
    let overshoot_n =
        (peak_force_n > s.task.desired_force).then_some(peak_force_n - s.task.desired_force);
    let first_contact = rows.iter().position(|r| r.depth > 0.0);
    let contact_lost_s = first_contact.map_or(0.0, |i| {
        rows[i..].iter().filter(|r| r.depth <= 0.0).count() as f64 * log_dt(log)
    });
    let contact_lost_motion_s =
        motion.iter().filter(|r| r.depth <= 0.0).count() as f64 * log_dt(log);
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
    let settling_time_s = match (first_contact, steady_force_error_n) {
        (Some(i), Some(ess)) => {
            let t_contact = rows[i].t;
            let last_out = rows
                .iter()
                .filter(|r| {
                    r.t >= t_contact && r.t < m0 && (r.force_error - ess).abs() > SETTLED_BAND_N
                })
                .map(|r| r.t)
                .fold(t_contact, f64::max);
            Some(last_out - t_contact)
        }
        _ => None,
    };
    let window = |from: f64, to: f64| -> (Option<f64>, Option<bool>) {
        let w: Vec<&Row> = rows.iter().filter(|r| r.t >= from && r.t < to).collect();
        if w.len() < 2 {
            return (None, None);
        }
        let half = w.len() / 2;
        let (a, b) = (
            mean(w[..half].iter().map(|r| r.force_error)),
            mean(w[half..].iter().map(|r| r.force_error)),
        );
        let settled = a.zip(b).map(|(a, b)| (a - b).abs() <= SETTLED_DRIFT_N);
        (mean(w.iter().map(|r| r.force_error)), settled)
    };
    let steady_window_settled = if reached_hold {
        window(m0 - STEADY_WINDOW_S, m0).1
    } else {
        None
    };
    let (final_steady_force_error_n, final_window_settled) =
        if log.complete && s.duration - STEADY_WINDOW_S >= m1 {
            window(s.duration - STEADY_WINDOW_S, s.duration + 1.0)
        } else {
            (None, None)
        };
    let recovery_time_after_stiffness_step_s =
        loaded.stiffness.change_times().first().and_then(|&ts| {
            // The end of the phase the step falls in.
            let end = if ts < m0 {
                m0
            } else if ts <= m1 {
                m1
            } else {
                s.duration
            };
            if rows.last().is_none_or(|r| r.t < end - 2.0 * log_dt(log)) {
                return None;
            }
            // The first instant after the step from which the force stays in the band for
            // RECOVERY_HOLD_S, or to the end of the phase.
            let phase: Vec<&Row> = rows.iter().filter(|r| r.t >= ts && r.t <= end).collect();
            let mut since: Option<f64> = None;
            for r in &phase {
                if r.force_error.abs() > SETTLED_BAND_N {
                    since = None;
                } else {
                    let t0 = *since.get_or_insert(r.t);
                    if r.t - t0 >= RECOVERY_HOLD_S {
                        return Some(t0 - ts);
                    }
                }
            }
            since.map(|t0| t0 - ts)
        });
    Metrics {
        scenario: s.name.clone(),
        complete: log.complete,
        stop_reason: log.stop_reason.clone(),
        steady_force_error_n,
        steady_window_settled,
        final_steady_force_error_n,
        final_window_settled,
        rms_force_error_motion_n: rms,
        max_force_error_motion_n: max,
        peak_force_n,
        overshoot_n,
        settling_time_s,
        recovery_time_after_stiffness_step_s,
        max_motion_tracking_error_m,
        contact_lost_s,
        contact_lost_motion_s,
        predicted_steady_error_n,
        slope_error_prediction_n,
        adapted_stiffness_steady_n_per_m,
        physics_steps: log.physics_steps,
        wall_time_s: log.wall_time_s,
    }
}

fn log_dt(log: &RunLog) -> f64 {
    match log.rows.as_slice() {
        [a, b, ..] => b.t - a.t,
        _ => 0.0,
    }
}
