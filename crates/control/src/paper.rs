//! The paper's seven simulations (Figs. 5-11) on the 1-D reference model, with their claims.
//!
//! Common to all cases (paper §4): `(m, b, k0) = (1, 1e2, 1e3)` ([`TargetImpedance::PAPER`]),
//! `f_d = 50 N` ([`DESIRED_FORCE`]), a flat wall at `x_e = 0.4 m`, `(k_f, k_v) = (1e3, 26)`
//! ([`ForceTrackingGains::PAPER`]): these constants are the one place of the paper's numbers.
//! The paper moves the tool 0.4 m along the wall but gives no timing and no feature dimensions; chosen here (and used by the scenario files):
//! hold 1 s, a minimum-jerk move of 0.4 m in 8 s, hold 1 s (10 s in all), so that the tool is
//! over the feature at t = 5 s, where Fig. 11 has its stiffness step; features 1 cm deep with
//! a 10 cm base, apex at y = 0.2 m.

use serde::Serialize;

use crate::error::Result;
use crate::impedance::TargetImpedance;
use crate::law::ForceTrackingGains;
use crate::reference::{
    FeatureKind, MotionProfile, ReferenceLaw, ReferenceModel, ReferenceTrace, TriangularFeature,
    WallProfile,
};
use crate::stiffness::{StiffnessChange, StiffnessProfile};

/// Flat wall position of every case \[m\].
pub const WALL_POSITION: f64 = 0.4;
/// Desired force of every case \[N\].
pub const DESIRED_FORCE: f64 = 50.0;
/// Time of the stiffness step in Figs. 8 and 11 \[s\].
pub const STEP_TIME: f64 = 5.0;
/// Tolerance \[N\] within which the force counts as back to steady after a stiffness step.
pub const RECOVERY_TOLERANCE: f64 = 1e-3;

/// The steady error of eq. (13) with the paper's gains, `f_d/(1 + k0·k_f)` \[N\] (4.99995e-5 N).
pub const STEADY_ERROR: f64 =
    DESIRED_FORCE / (1.0 + TargetImpedance::PAPER.stiffness * ForceTrackingGains::PAPER.kf);

/// Tolerance \[N\] of "the same `e_ss`" (eq. 13) on the exact 1-D reference model.
pub const REFERENCE_STEADY_TOLERANCE: f64 = 1e-9;

/// Tolerance \[N\] of "the same `e_ss`" (eq. 13) on a 7-DoF run, in a settled window.
pub const SIMULATION_STEADY_TOLERANCE: f64 = 1e-6;

/// How a claim of the paper is judged, with its thresholds: those of the 1-D reference model
/// ([`verdict`]) and those of a 7-DoF run (the verdict of the `forcetrack` crate's report, on
/// the simulation's metrics), where they differ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Criterion {
    /// Pure impedance misses the force: steady error above `min_error_n` \[N\] (eq. 5 gives
    /// 31.8182 N).
    LargeError {
        /// The smallest steady error that agrees \[N\].
        min_error_n: f64,
    },
    /// The steady error of eq. (13) ([`REFERENCE_STEADY_TOLERANCE`],
    /// [`SIMULATION_STEADY_TOLERANCE`]) without loss of contact; on a 7-DoF run also a small
    /// force error while sliding and tracking of the motion.
    SteadyError {
        /// Largest RMS force error in motion on a 7-DoF run \[N\].
        max_sliding_rms_n: f64,
        /// Largest tracking error of the motion on a 7-DoF run \[m\].
        max_tracking_m: f64,
    },
    /// A negative `k(t)`, the same steady error, a much smaller impact.
    NegativeStiffness {
        /// The 1-D peak force must stay below `f_d +` this \[N\].
        reference_overshoot_n: f64,
        /// The 7-DoF peak force must stay at or below this \[N\].
        max_peak_n: f64,
    },
    /// The same steady error before and after a stiffness step, back to steady quickly.
    SteadyAcrossStep {
        /// Largest recovery time after the step \[s\].
        recovery_s: f64,
    },
    /// A negligible force error during the motion over an uneven wall, no contact lost.
    Negligible {
        /// 1-D: the largest `|e_f|` in motion must stay below this \[N\] (a good load cell's
        /// resolution).
        reference_max_error_n: f64,
        /// 7-DoF: the largest `|e_f|` in motion must stay at or below this fraction of `f_d`.
        fraction: f64,
    },
    /// A large impact at the stiffness step, a quick recovery, no contact lost.
    ImpactRecovery {
        /// Largest recovery time after the step \[s\].
        recovery_s: f64,
    },
    /// Not a claim of the paper: the run must be stopped by the watchdog.
    Stopped,
}

/// One claim: the scenario it is about, what is claimed, and how it is judged.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Claim {
    /// The scenario's name: `fig05` … `fig11` ([`PaperCase::id`]), `fig06_literal`.
    pub name: &'static str,
    /// The claim, as the tables print it.
    pub text: &'static str,
    /// The criterion and its thresholds.
    pub criterion: Criterion,
}

/// "Settles very quickly" after a stiffness step (Figs. 8, 11) \[s\].
const QUICK_RECOVERY_S: f64 = 0.3;

/// The paper's claims, one per case in [`PaperCase::ALL`] order: the one table both verdicts
/// (1-D reference, 7-DoF run) read.
pub const CLAIMS: [Claim; 7] = [
    Claim {
        name: "fig05",
        text: "pure impedance: force error > 30 N",
        criterion: Criterion::LargeError { min_error_n: 30.0 },
    },
    Claim {
        name: "fig06",
        text: "e_ss = f_d/(1 + k0 k_f) < 5e-5 N",
        criterion: Criterion::SteadyError {
            max_sliding_rms_n: 3e-4,
            max_tracking_m: 1e-4,
        },
    },
    Claim {
        name: "fig07",
        text: "negative k(t); same e_ss; much smaller impact than Fig. 6",
        criterion: Criterion::NegativeStiffness {
            reference_overshoot_n: 1.0,
            max_peak_n: 50.5,
        },
    },
    Claim {
        name: "fig08",
        text: "same e_ss for both k_e; settles very quickly after the step",
        criterion: Criterion::SteadyAcrossStep {
            recovery_s: QUICK_RECOVERY_S,
        },
    },
    Claim {
        name: "fig09",
        text: "indent: negligible force error throughout",
        criterion: NEGLIGIBLE,
    },
    Claim {
        name: "fig10",
        text: "burr: negligible force error, flat or inclined",
        criterion: NEGLIGIBLE,
    },
    Claim {
        name: "fig11",
        text: "burr + step: large impact at 5 s, settles quickly, negligible e_ss",
        criterion: Criterion::ImpactRecovery {
            recovery_s: QUICK_RECOVERY_S,
        },
    },
];

/// "Negligible" on the uneven walls (Figs. 9, 10): below 1e-3 N on the 1-D model, at most 1 %
/// of `f_d` on a 7-DoF run.
const NEGLIGIBLE: Criterion = Criterion::Negligible {
    reference_max_error_n: 1e-3,
    fraction: 0.01,
};

/// Not in the paper: the law as written (`fig06_literal`), which the watchdog must stop.
pub const LITERAL_CLAIM: Claim = Claim {
    name: "fig06_literal",
    text: "(not in the paper) the law as written, sampled at 2 ms: must be stopped by the watchdog",
    criterion: Criterion::Stopped,
};

/// The claim about the scenario `name` (exactly `fig05` … `fig11`, `fig06_literal`).
pub fn claim_named(name: &str) -> Option<&'static Claim> {
    CLAIMS
        .iter()
        .chain(std::iter::once(&LITERAL_CLAIM))
        .find(|c| c.name == name)
}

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

    /// What the paper says about this case: [`PaperCase::paper_claim`]'s text.
    pub fn claim(&self) -> &'static str {
        self.paper_claim().text
    }

    /// This case's row of [`CLAIMS`].
    pub fn paper_claim(&self) -> &'static Claim {
        &CLAIMS[*self as usize]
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
    pub fn stiffness(&self) -> StiffnessProfile {
        match self {
            PaperCase::Fig08 | PaperCase::Fig11 => StiffnessProfile {
                initial: 2e4,
                changes: vec![StiffnessChange {
                    time: STEP_TIME,
                    value: 1e4,
                    ramp: 0.0,
                }],
            },
            _ => StiffnessProfile::constant(1e4),
        }
    }

    /// The controller.
    pub fn law(&self) -> ReferenceLaw {
        match self {
            PaperCase::Fig05 => ReferenceLaw::PureImpedance,
            _ => ReferenceLaw::VariableStiffness {
                gains: ForceTrackingGains::PAPER,
            },
        }
    }

    /// The full 1-D reference model of this case.
    pub fn reference_model(&self) -> ReferenceModel {
        ReferenceModel {
            impedance: TargetImpedance::PAPER,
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
    let recovery_time_s = model.stiffness.changes.first().map(|step| {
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
/// The criteria and thresholds are the case's row of [`CLAIMS`]: Fig. 5 error > 30 N;
/// Figs. 6-8 steady error equal to eq. (13) within [`REFERENCE_STEADY_TOLERANCE`]; Fig. 7
/// negative stiffness and peak below `f_d + 1 N`; Figs. 8 and 11 recovery within 0.3 s;
/// Figs. 9-10 `max |e_f|` during motion below 1e-3 N (the resolution of a good load cell);
/// no loss of contact in Figs. 6-11.
pub fn verdict(case: PaperCase, m: &CaseMetrics) -> (bool, String) {
    let ess =
        ForceTrackingGains::PAPER.steady_error(TargetImpedance::PAPER.stiffness, DESIRED_FORCE);
    let ess_ok = (m.steady_error_n - ess).abs() <= REFERENCE_STEADY_TOLERANCE;
    let final_ok = (m.final_error_n - ess).abs() <= REFERENCE_STEADY_TOLERANCE;
    let recovered = |limit: f64| m.recovery_time_s.is_some_and(|r| r <= limit);
    match case.paper_claim().criterion {
        Criterion::LargeError { min_error_n } => (
            m.steady_error_n > min_error_n,
            format!("error {:.4} N", m.steady_error_n),
        ),
        Criterion::SteadyError { .. } => (
            ess_ok && !m.contact_lost,
            format!("e_ss {:.6e} N", m.steady_error_n),
        ),
        Criterion::NegativeStiffness {
            reference_overshoot_n,
            ..
        } => (
            ess_ok
                && m.steady_stiffness_n_per_m.is_some_and(|k| k < 0.0)
                && m.peak_force_n < DESIRED_FORCE + reference_overshoot_n,
            format!(
                "k {:.4e} N/m, e_ss {:.6e} N, peak {:.2} N",
                m.steady_stiffness_n_per_m.unwrap_or(f64::NAN),
                m.steady_error_n,
                m.peak_force_n
            ),
        ),
        Criterion::SteadyAcrossStep { recovery_s } => (
            ess_ok && recovered(recovery_s) && final_ok,
            format!(
                "recovery {:.3} s, e_ss {:.6e} / {:.6e} N",
                m.recovery_time_s.unwrap_or(f64::NAN),
                m.steady_error_n,
                m.final_error_n
            ),
        ),
        Criterion::Negligible {
            reference_max_error_n,
            ..
        } => (
            m.max_error_motion_n < reference_max_error_n && !m.contact_lost,
            format!("max |e_f| in motion {:.3e} N", m.max_error_motion_n),
        ),
        Criterion::ImpactRecovery { recovery_s } => (
            recovered(recovery_s) && !m.contact_lost && final_ok,
            format!(
                "recovery {:.3} s, final e_ss {:.6e} N",
                m.recovery_time_s.unwrap_or(f64::NAN),
                m.final_error_n
            ),
        ),
        Criterion::Stopped => (false, "not a case of the 1-D reference".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn claims_are_in_case_order() {
        for case in PaperCase::ALL {
            assert_eq!(case.paper_claim().name, case.id());
            assert_eq!(claim_named(case.id()), Some(case.paper_claim()));
        }
        assert_eq!(claim_named("fig06_literal"), Some(&LITERAL_CLAIM));
        assert_eq!(claim_named("fig6"), None);
    }

    #[test]
    fn steady_error_is_eq_13() {
        let ess =
            ForceTrackingGains::PAPER.steady_error(TargetImpedance::PAPER.stiffness, DESIRED_FORCE);
        assert_eq!(STEADY_ERROR.to_bits(), ess.to_bits());
        assert_eq!(STEADY_ERROR.to_bits(), (50.0 / (1.0 + 1e6_f64)).to_bits());
    }
}
