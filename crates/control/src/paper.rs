//! The paper's seven simulations (Figs. 5-11) on the 1-D reference model, with their claims.
//!
//! Common to all cases (paper §4): `(m, b, k0) = (1, 1e2, 1e3)`, `f_d = 50 N`, a flat wall at
//! `x_e = 0.4 m`, `(k_f, k_v) = (1e3, 26)`. The paper moves the tool 0.4 m along the wall but
//! gives no timing and no feature dimensions; chosen here (and used by the scenario files):
//! hold 1 s, a minimum-jerk move of 0.4 m in 8 s, hold 1 s (10 s in all), so that the tool is
//! over the feature at t = 5 s, where Fig. 11 has its stiffness step; features 1 cm deep with
//! a 10 cm base, apex at y = 0.2 m.

use serde::Serialize;

use crate::error::Result;
use crate::impedance::TargetImpedance;
use crate::law::ForceTrackingGains;
use crate::reference::{
    FeatureKind, MotionProfile, ReferenceLaw, ReferenceModel, ReferenceTrace, StiffnessSchedule,
    StiffnessStep, TriangularFeature, WallProfile,
};

/// Flat wall position of every case \[m\].
pub const WALL_POSITION: f64 = 0.4;
/// Desired force of every case \[N\].
pub const DESIRED_FORCE: f64 = 50.0;
/// Time of the stiffness step in Figs. 8 and 11 \[s\].
pub const STEP_TIME: f64 = 5.0;
/// Tolerance \[N\] within which the force counts as back to steady after a stiffness step.
pub const RECOVERY_TOLERANCE: f64 = 1e-3;

/// One of the paper's simulations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum PaperCase {
    /// Pure impedance, `(x_e, x_d) = (0.4, 0.42)`, `k_e = 1e4`.
    Fig05,
    /// Variable stiffness, flat wall, `x_d = 0.42`, `k_e = 1e4`.
    Fig06,
    /// Negative stiffness, `x_d = 0.401`, `k_e = 1e4`.
    Fig07,
    /// `k_e` 2e4 → 1e4 N/m at 5 s, `x_d = 0.41`.
    Fig08,
    /// Triangular indent, `x_d = 0.44`, `k_e = 1e4`.
    Fig09,
    /// Triangular burr, `x_d = 0.41`, `k_e = 1e4`.
    Fig10,
    /// Burr and `k_e` 2e4 → 1e4 N/m at 5 s, `x_d = 0.42`.
    Fig11,
}

impl PaperCase {
    /// All seven, in figure order.
    pub const ALL: [PaperCase; 7] = [
        PaperCase::Fig05,
        PaperCase::Fig06,
        PaperCase::Fig07,
        PaperCase::Fig08,
        PaperCase::Fig09,
        PaperCase::Fig10,
        PaperCase::Fig11,
    ];

    /// `"fig05"` … `"fig11"`.
    pub fn id(&self) -> &'static str {
        match self {
            PaperCase::Fig05 => "fig05",
            PaperCase::Fig06 => "fig06",
            PaperCase::Fig07 => "fig07",
            PaperCase::Fig08 => "fig08",
            PaperCase::Fig09 => "fig09",
            PaperCase::Fig10 => "fig10",
            PaperCase::Fig11 => "fig11",
        }
    }

    /// Parses `"fig05"` … `"fig11"` (also `"5"`, `"fig5"`).
    pub fn parse(s: &str) -> Option<Self> {
        let digits = s.trim_start_matches("fig").trim_start_matches('0');
        Self::ALL
            .into_iter()
            .find(|c| c.id().trim_start_matches("fig").trim_start_matches('0') == digits)
    }

    /// What the paper says about this case.
    pub fn claim(&self) -> &'static str {
        match self {
            PaperCase::Fig05 => "pure impedance: force error > 30 N",
            PaperCase::Fig06 => "e_ss = f_d/(1 + k0 k_f) < 5e-5 N",
            PaperCase::Fig07 => "negative k(t); same e_ss; much smaller impact than Fig. 6",
            PaperCase::Fig08 => "same e_ss for both k_e; settles very quickly after the step",
            PaperCase::Fig09 => "indent: negligible force error throughout",
            PaperCase::Fig10 => "burr: negligible force error, flat or inclined",
            PaperCase::Fig11 => {
                "burr + step: large impact at 5 s, settles quickly, negligible e_ss"
            }
        }
    }

    /// Desired position `x_d` \[m\].
    pub fn desired_position(&self) -> f64 {
        match self {
            PaperCase::Fig05 | PaperCase::Fig06 | PaperCase::Fig11 => 0.42,
            PaperCase::Fig07 => 0.401,
            PaperCase::Fig08 | PaperCase::Fig10 => 0.41,
            PaperCase::Fig09 => 0.44,
        }
    }

    /// The surface feature, if any.
    pub fn feature(&self) -> Option<TriangularFeature> {
        let kind = match self {
            PaperCase::Fig09 => FeatureKind::Indent,
            PaperCase::Fig10 | PaperCase::Fig11 => FeatureKind::Burr,
            _ => return None,
        };
        Some(TriangularFeature {
            kind,
            depth: 0.01,
            base_width: 0.1,
            center: 0.2,
        })
    }

    /// The environment stiffness schedule.
    pub fn stiffness(&self) -> StiffnessSchedule {
        match self {
            PaperCase::Fig08 | PaperCase::Fig11 => StiffnessSchedule {
                initial: 2e4,
                steps: vec![StiffnessStep {
                    time: STEP_TIME,
                    stiffness: 1e4,
                }],
            },
            _ => StiffnessSchedule::constant(1e4),
        }
    }

    /// The controller.
    pub fn law(&self) -> ReferenceLaw {
        match self {
            PaperCase::Fig05 => ReferenceLaw::PureImpedance,
            _ => ReferenceLaw::VariableStiffness {
                gains: ForceTrackingGains::default(),
            },
        }
    }

    /// The full 1-D reference model of this case.
    pub fn reference_model(&self) -> ReferenceModel {
        ReferenceModel {
            impedance: TargetImpedance::default(),
            law: self.law(),
            desired_position: self.desired_position(),
            desired_force: DESIRED_FORCE,
            wall: WallProfile {
                position: WALL_POSITION,
                feature: self.feature(),
            },
            stiffness: self.stiffness(),
            motion: MotionProfile::paper(),
            duration: 10.0,
            step: 1e-4,
            initial_offset: 0.0,
        }
    }
}

/// Figures of merit of one run, as `forcetrack reference --json` prints them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseMetrics {
    /// `"fig05"` … `"fig11"`.
    pub case: &'static str,
    /// The paper's claim.
    pub claim: &'static str,
    /// Mean force over the last 0.1 s of the first hold \[N\].
    pub steady_force_n: f64,
    /// `f_d −` that \[N\].
    pub steady_error_n: f64,
    /// Largest force of the run \[N\].
    pub peak_force_n: f64,
    /// Mean adapted stiffness over the same window \[N/m\]; `None` for pure impedance.
    pub steady_stiffness_n_per_m: Option<f64>,
    /// From a stiffness step until the force stays within [`RECOVERY_TOLERANCE`] of its final
    /// value \[s\]; `None` without a step.
    pub recovery_time_s: Option<f64>,
    /// Largest `|e_f|` during the motion \[N\].
    pub max_error_motion_n: f64,
    /// Mean force error over the last 0.1 s of the run \[N\].
    pub final_error_n: f64,
    /// Whether contact was ever lost after first contact.
    pub contact_lost: bool,
}

/// Mean of `value` over samples with `t` in `[a, b]`.
fn window_mean(
    trace: &ReferenceTrace,
    a: f64,
    b: f64,
    value: impl Fn(&crate::reference::ReferenceSample) -> Option<f64>,
) -> Option<f64> {
    let v: Vec<f64> = trace
        .samples
        .iter()
        .filter(|s| s.t >= a - 1e-12 && s.t <= b + 1e-12)
        .filter_map(value)
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Computes the metrics of a finished run of `model` (any model, not only the paper's).
pub fn metrics(
    case: &'static str,
    claim: &'static str,
    model: &ReferenceModel,
    trace: &ReferenceTrace,
) -> CaseMetrics {
    let fd = model.desired_force;
    let hold_end = model.motion.start.min(model.duration);
    let steady_force_n =
        window_mean(trace, hold_end - 0.1, hold_end, |s| Some(s.force)).unwrap_or(f64::NAN);
    let steady_stiffness_n_per_m = match model.law {
        ReferenceLaw::PureImpedance => None,
        ReferenceLaw::VariableStiffness { .. } => {
            window_mean(trace, hold_end - 0.1, hold_end, |s| s.stiffness)
        }
    };
    let final_force = window_mean(trace, model.duration - 0.1, model.duration, |s| {
        Some(s.force)
    })
    .unwrap_or(f64::NAN);
    let recovery_time_s = model.stiffness.steps.first().map(|step| {
        let last_out = trace
            .samples
            .iter()
            .filter(|s| s.t >= step.time && (s.force - final_force).abs() > RECOVERY_TOLERANCE)
            .map(|s| s.t)
            .fold(step.time, f64::max);
        last_out - step.time
    });
    let max_error_motion_n = trace
        .samples
        .iter()
        .filter(|s| s.t >= model.motion.start && s.t <= model.motion.end())
        .map(|s| (fd - s.force).abs())
        .fold(0.0, f64::max);
    let first_contact = trace.samples.iter().position(|s| s.force > 0.0);
    let contact_lost =
        first_contact.is_some_and(|i| trace.samples[i..].iter().any(|s| s.force <= 0.0));
    CaseMetrics {
        case,
        claim,
        steady_force_n,
        steady_error_n: fd - steady_force_n,
        peak_force_n: trace.samples.iter().map(|s| s.force).fold(0.0, f64::max),
        steady_stiffness_n_per_m,
        recovery_time_s,
        max_error_motion_n,
        final_error_n: fd - final_force,
        contact_lost,
    }
}

/// Runs one paper case on the 1-D reference model.
pub fn run_case(case: PaperCase) -> Result<(ReferenceTrace, CaseMetrics)> {
    let model = case.reference_model();
    let trace = model.simulate()?;
    let m = metrics(case.id(), case.claim(), &model, &trace);
    Ok((trace, m))
}

/// Whether the 1-D result agrees with the paper's claim, and a one-line reason.
///
/// Criteria: Fig. 5 error > 30 N; Figs. 6-8 steady error equal to eq. (13) within 1e-9 N;
/// Fig. 7 negative stiffness and peak below `f_d + 1 N`; Figs. 8 and 11 recovery within 0.3 s;
/// Figs. 9-10 `max |e_f|` during motion below 1e-3 N (the resolution of a good load cell);
/// no loss of contact in Figs. 6-11.
pub fn verdict(case: PaperCase, m: &CaseMetrics) -> (bool, String) {
    let ess = ForceTrackingGains::default()
        .steady_error(TargetImpedance::default().stiffness, DESIRED_FORCE);
    let ess_ok = (m.steady_error_n - ess).abs() <= 1e-9;
    let recovered = m.recovery_time_s.is_some_and(|r| r <= 0.3);
    let negligible = m.max_error_motion_n < 1e-3;
    match case {
        PaperCase::Fig05 => (
            m.steady_error_n > 30.0,
            format!("error {:.4} N", m.steady_error_n),
        ),
        PaperCase::Fig06 => (
            ess_ok && !m.contact_lost,
            format!("e_ss {:.6e} N", m.steady_error_n),
        ),
        PaperCase::Fig07 => (
            ess_ok
                && m.steady_stiffness_n_per_m.is_some_and(|k| k < 0.0)
                && m.peak_force_n < DESIRED_FORCE + 1.0,
            format!(
                "k {:.4e} N/m, e_ss {:.6e} N, peak {:.2} N",
                m.steady_stiffness_n_per_m.unwrap_or(f64::NAN),
                m.steady_error_n,
                m.peak_force_n
            ),
        ),
        PaperCase::Fig08 => (
            ess_ok && recovered && (m.final_error_n - ess).abs() <= 1e-9,
            format!(
                "recovery {:.3} s, e_ss {:.6e} / {:.6e} N",
                m.recovery_time_s.unwrap_or(f64::NAN),
                m.steady_error_n,
                m.final_error_n
            ),
        ),
        PaperCase::Fig09 | PaperCase::Fig10 => (
            negligible && !m.contact_lost,
            format!("max |e_f| in motion {:.3e} N", m.max_error_motion_n),
        ),
        PaperCase::Fig11 => (
            recovered && !m.contact_lost && (m.final_error_n - ess).abs() <= 1e-9,
            format!(
                "recovery {:.3} s, final e_ss {:.6e} N",
                m.recovery_time_s.unwrap_or(f64::NAN),
                m.final_error_n
            ),
        ),
    }
}
