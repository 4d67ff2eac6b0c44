//! The verdict of a paper scenario against the paper's claim for it.

use forcetrack_control::paper::{self, Criterion};
use forcetrack_sim::metrics::Metrics;

/// The paper's claim for a scenario name (`fig05` … `fig11`, `fig06_literal`): the text of its
/// row in [`paper::CLAIMS`] (or [`paper::LITERAL_CLAIM`]).
pub fn claim(name: &str) -> Option<&'static str> {
    if name == paper::LITERAL_CLAIM.name {
        return Some(paper::LITERAL_CLAIM.text);
    }
    paper::PaperCase::parse(name).map(|c| c.claim())
}

/// Whether a paper scenario's 7-DoF run agrees with the paper's *claim* for it (not with a
/// prediction of this product), and the figures that decide it; `None` for other scenarios.
///
/// The criteria and their thresholds are the scenario's row of [`paper::CLAIMS`]: fig05
/// error above 30 N; fig06 `e_ss` within [`paper::SIMULATION_STEADY_TOLERANCE`] of
/// `f_d/(1 + k0·k_f)` in a settled window, sliding RMS ≤ 3e-4 N and y tracking ≤ 0.1 mm;
/// fig07 `k < 0`, the same
/// `e_ss`, peak ≤ 50.5 N; fig08 and fig11 back within 0.01 N ≤ 0.3 s after the step (and fig11
/// no contact lost); fig09 and fig10 max `|e_f|` in motion ≤ 1 % of `f_d` with no contact lost.
/// A miss says "differs" with the number and, where this product knows one, the reason.
pub fn verdict(name: &str, m: &Metrics) -> Option<(bool, String)> {
    let criterion = paper::claim_named(name)?.criterion;
    let ess = m.steady_force_error_n.unwrap_or(f64::NAN);
    let settled = m.steady_window_settled == Some(true);
    let ess_ok = (ess - paper::STEADY_ERROR).abs() <= paper::SIMULATION_STEADY_TOLERANCE && settled;
    let final_text = match (m.final_steady_force_error_n, m.final_window_settled) {
        (Some(e), Some(true)) => format!("; final hold e_ss {e:.6e} N"),
        (Some(e), _) => format!("; final hold e_ss {e:.6e} N (not settled)"),
        _ => String::new(),
    };
    let ess_text = if settled {
        format!("e_ss {ess:.6e} N")
    } else {
        format!("e_ss {ess:.6e} N (first hold not settled)")
    };
    let done = m.complete;
    let recovery = |m: &Metrics, limit: f64| {
        let rec = m.recovery_time_after_stiffness_step_s.unwrap_or(f64::NAN);
        (
            rec <= limit,
            format!("back within 0.01 N {rec:.3} s after the step (claim: ≤ {limit} s)"),
        )
    };
    let r = match criterion {
        Criterion::LargeError { min_error_n } => (
            done && ess > min_error_n,
            format!("e_ss {ess:.4} N > {min_error_n} N (eq. 5: 31.8182 N)"),
        ),
        Criterion::SteadyError {
            max_sliding_rms_n,
            max_tracking_m,
        } => {
            let rms = m.rms_force_error_motion_n.unwrap_or(f64::NAN);
            let max = m.max_force_error_motion_n.unwrap_or(f64::NAN);
            let track = m.max_motion_tracking_error_m.unwrap_or(f64::NAN);
            (
                done && ess_ok && rms <= max_sliding_rms_n && track <= max_tracking_m,
                format!(
                    "{ess_text}; sliding RMS {rms:.2e} N, max {max:.2e} N; y tracking {track:.2e} m{final_text}"
                ),
            )
        }
        Criterion::NegativeStiffness { max_peak_n, .. } => {
            let k = m.adapted_stiffness_steady_n_per_m.unwrap_or(f64::NAN);
            (
                done && ess_ok && k < 0.0 && m.peak_force_n <= max_peak_n,
                format!("k {k:.4e} N/m; peak {:.2} N; {ess_text}", m.peak_force_n),
            )
        }
        Criterion::SteadyAcrossStep { recovery_s } => {
            let (ok, text) = recovery(m, recovery_s);
            (
                done && ok && ess_ok,
                format!("{text}; {ess_text}{final_text}"),
            )
        }
        Criterion::Negligible { fraction, .. } => {
            let max = m.max_force_error_motion_n.unwrap_or(f64::NAN);
            let rms = m.rms_force_error_motion_n.unwrap_or(f64::NAN);
            let limit = fraction * paper::DESIRED_FORCE;
            let ok = done && m.contact_lost_motion_s == 0.0 && max <= limit;
            let reason = match m.slope_error_prediction_n {
                Some(p) if !ok => format!(
                    "; the equivalent damping lags on slopes by b_eff·s·v/(1 + k0·k_f) = {p:.2} N"
                ),
                _ if !ok => "; the peaks sit at the slope discontinuities".to_string(),
                _ => String::new(),
            };
            (
                ok,
                format!(
                    "max |e_f| in motion {max:.2} N (negligible: ≤ {limit} N, 1 % of f_d), RMS {rms:.3} N; contact lost {} s{reason}",
                    m.contact_lost_motion_s
                ),
            )
        }
        Criterion::ImpactRecovery { recovery_s } => {
            let (ok, text) = recovery(m, recovery_s);
            (
                done && ok && m.contact_lost_motion_s == 0.0,
                format!(
                    "{text}; contact lost in motion {} s{final_text}",
                    m.contact_lost_motion_s
                ),
            )
        }
        Criterion::Stopped => (
            !m.complete && m.stop_reason.is_some(),
            format!(
                "stopped: {}",
                m.stop_reason.as_deref().unwrap_or("it was not")
            ),
        ),
    };
    Some(r)
}

/// The real-sensor scenario (`fig10_real_sensor`: fig10's burr through a wrist sensor with a
/// 1.2 kg tool, identified compensation, noise and drift), graded like fig10 with issue 21's
/// targets: complete, no contact lost in motion, max `|e_f|` in motion ≤ 1.0 N, RMS ≤ 0.1 N.
/// `None` for other scenarios.
pub fn real_sensor_verdict(name: &str, m: &Metrics) -> Option<(bool, String)> {
    const MAX_N: f64 = 1.0;
    const RMS_N: f64 = 0.1;
    if name != "fig10_real_sensor" {
        return None;
    }
    let max = m.max_force_error_motion_n.unwrap_or(f64::NAN);
    let rms = m.rms_force_error_motion_n.unwrap_or(f64::NAN);
    let ok = m.complete && m.contact_lost_motion_s == 0.0 && max <= MAX_N && rms <= RMS_N;
    Some((
        ok,
        format!(
            "max |e_f| in motion {max:.2} N (≤ {MAX_N} N), RMS {rms:.3} N (≤ {RMS_N} N); contact lost {} s",
            m.contact_lost_motion_s
        ),
    ))
}

/// The targets of a constant-normal-force task on a curved part (2 ms control, f_d = 50 N,
/// k_e = 1e4 N/m, 5 cm/s): what a surface-frame run is graded against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceTargets {
    /// Largest `|f_d − N|` in motion \[N\]: 0.5 (1 % of f_d); 1.0 on a freeform mesh.
    pub max_normal_error_n: f64,
    /// RMS `f_d − N` in motion \[N\]: 0.05 (not graded on a freeform mesh).
    pub rms_normal_error_n: Option<f64>,
    /// RMS angle between the estimated and the true normal in motion \[deg\]: 1.
    pub rms_normal_angle_deg: f64,
    /// Largest tool tilt from the true normal with `orientation = "normal"` \[deg\]: 2.
    pub max_tilt_deg: f64,
    /// RMS path deviation in the tangent plane \[m\]: 1 mm.
    pub rms_path_deviation_m: f64,
}

impl SurfaceTargets {
    /// On an analytic surface (cylinder, sphere, wave) or a flat wall with a feature.
    pub const SMOOTH: SurfaceTargets = SurfaceTargets {
        max_normal_error_n: 0.5,
        rms_normal_error_n: Some(0.05),
        rms_normal_angle_deg: 1.0,
        max_tilt_deg: 2.0,
        rms_path_deviation_m: 1e-3,
    };
    /// On a freeform mesh that forcetrack did not generate.
    pub const FREEFORM: SurfaceTargets = SurfaceTargets {
        max_normal_error_n: 1.0,
        rms_normal_error_n: None,
        ..Self::SMOOTH
    };
}

/// A surface-frame run against `targets`: whether every target is met, and the figures
/// (`None` for a fixed-frame run, which has no estimate or path to grade). `tilt_graded`: the
/// tool axis follows the normal (`orientation = "normal"`).
pub fn surface_verdict(
    m: &Metrics,
    targets: &SurfaceTargets,
    tilt_graded: bool,
) -> Option<(bool, String)> {
    (m.surface.frame == "surface").then(|| surface_grade(m, targets, tilt_graded))
}

/// Any run's surface metrics against `targets`, whatever its frame: whether every target is
/// met, and the figures. A fixed-frame run on a curved part is graded on the true normal
/// force and the normal it presses along (its fixed axis); it has no path deviation (no
/// path on the surface), which misses the target. What `compare` marks each entry with;
/// [`surface_verdict`] is this for surface-frame runs only.
pub fn surface_grade(m: &Metrics, targets: &SurfaceTargets, tilt_graded: bool) -> (bool, String) {
    let s = &m.surface;
    let nan = |v: Option<f64>| v.unwrap_or(f64::NAN);
    let max = nan(s.max_normal_force_error_motion_n);
    let rms = nan(s.rms_normal_force_error_motion_n);
    let angle = nan(s.rms_normal_angle_error_motion_deg);
    let tilt = nan(s.max_tilt_motion_deg);
    let deviation = nan(s.rms_path_deviation_motion_m);
    let mut ok = m.complete
        && m.contact_lost_motion_s == 0.0
        && max <= targets.max_normal_error_n
        && angle <= targets.rms_normal_angle_deg
        && deviation <= targets.rms_path_deviation_m;
    let mut text = format!(
        "normal force max |e| {max:.3} N (≤ {}), ",
        targets.max_normal_error_n
    );
    if let Some(limit) = targets.rms_normal_error_n {
        ok &= rms <= limit;
        text += &format!("RMS {rms:.4} N (≤ {limit}); ");
    } else {
        text += &format!("RMS {rms:.4} N; ");
    }
    text += &format!(
        "normal off by {angle:.3}° RMS (≤ {}); path deviation {:.3} mm RMS (≤ {}); contact lost {} s",
        targets.rms_normal_angle_deg,
        deviation * 1e3,
        targets.rms_path_deviation_m * 1e3,
        m.contact_lost_motion_s
    );
    if tilt_graded {
        ok &= tilt <= targets.max_tilt_deg;
        text += &format!("; tilt max {tilt:.3}° (≤ {})", targets.max_tilt_deg);
    }
    (ok, text)
}

/// The surface metrics in one line, for every frame: the true normal force's error, the
/// friction, the normal pressed along against the true one, the tilt and the path deviation.
pub fn surface_line(m: &Metrics) -> String {
    let s = &m.surface;
    let f = |v: Option<f64>, scale: f64, digits: usize| {
        v.map_or_else(|| "–".to_string(), |v| format!("{:.*}", digits, v * scale))
    };
    format!(
        "surface frame ({}): normal force |e| max {} N, RMS {} N; friction max {} N; normal off by {}° RMS (max {}°); tilt max {}°; path deviation {} mm RMS (max {} mm)",
        s.frame,
        f(s.max_normal_force_error_motion_n, 1.0, 3),
        f(s.rms_normal_force_error_motion_n, 1.0, 4),
        f(s.max_tangential_force_motion_n, 1.0, 2),
        f(s.rms_normal_angle_error_motion_deg, 1.0, 3),
        f(s.max_normal_angle_error_motion_deg, 1.0, 3),
        f(s.max_tilt_motion_deg, 1.0, 3),
        f(s.rms_path_deviation_motion_m, 1e3, 3),
        f(s.max_path_deviation_motion_m, 1e3, 3),
    )
}

/// The targets a scenario's surface-frame run is graded against: [`SurfaceTargets::FREEFORM`]
/// on a mesh wall read from a file (neither the flat parametric plane nor an analytic curved
/// kind), else [`SurfaceTargets::SMOOTH`].
pub fn surface_targets(loaded: &forcetrack_sim::scenario::LoadedScenario) -> SurfaceTargets {
    let wall = loaded.wall();
    if wall.parametric.is_none() && wall.surface.is_none() {
        SurfaceTargets::FREEFORM
    } else {
        SurfaceTargets::SMOOTH
    }
}
