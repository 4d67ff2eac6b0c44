//! The verdict of a paper scenario against the paper's claim for it.

use forcetrack_control::paper;
use forcetrack_sim::metrics::Metrics;

/// f_d/(1 + k0·k_f) for the paper's gains \[N\].
pub const PAPER_STEADY_ERROR: f64 = 50.0 / (1.0 + 1e6);

/// The paper's claim for a scenario name (`fig05` … `fig11`, `fig06_literal`).
pub fn claim(name: &str) -> Option<&'static str> {
    if name == "fig06_literal" {
        return Some(
            "(not in the paper) the law as written, sampled at 2 ms: must be stopped by the watchdog",
        );
    }
    paper::PaperCase::parse(name).map(|c| c.claim())
}

/// "Negligible" force error on the paper's uneven walls (Figs. 9, 10): at most 1 % of `f_d`.
pub const NEGLIGIBLE_FRACTION: f64 = 0.01;

/// Recovery after a stiffness step that counts as "settles quickly" (Figs. 8, 11) \[s\].
pub const QUICK_RECOVERY_S: f64 = 0.3;

/// Whether a paper scenario's 7-DoF run agrees with the paper's *claim* for it (not with a
/// prediction of this product), and the figures that decide it; `None` for other scenarios.
///
/// The rules: fig05 error > 30 N; fig06 `e_ss` within 1e-6 N of `f_d/(1 + k0·k_f)` in a
/// settled window, sliding RMS ≤ 3e-4 N and y tracking ≤ 0.1 mm; fig07 `k < 0`, the same
/// `e_ss`, peak ≤ 50.5 N; fig08 and fig11 back within 0.01 N ≤ 0.3 s after the step (and fig11
/// no contact lost); fig09 and fig10 max `|e_f|` in motion ≤ 1 % of `f_d` with no contact lost.
/// A miss says "differs" with the number and, where this product knows one, the reason.
pub fn verdict(name: &str, m: &Metrics) -> Option<(bool, String)> {
    let ess = m.steady_force_error_n.unwrap_or(f64::NAN);
    let settled = m.steady_window_settled == Some(true);
    let ess_ok = (ess - PAPER_STEADY_ERROR).abs() <= 1e-6 && settled;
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
    let recovery = |m: &Metrics| {
        let rec = m.recovery_time_after_stiffness_step_s.unwrap_or(f64::NAN);
        (
            rec <= QUICK_RECOVERY_S,
            format!("back within 0.01 N {rec:.3} s after the step (claim: ≤ {QUICK_RECOVERY_S} s)"),
        )
    };
    let r = match name {
        "fig05" => (
            done && ess > 30.0,
            format!("e_ss {ess:.4} N > 30 N (eq. 5: 31.8182 N)"),
        ),
        "fig06" => {
            let rms = m.rms_force_error_motion_n.unwrap_or(f64::NAN);
            let max = m.max_force_error_motion_n.unwrap_or(f64::NAN);
            let track = m.max_motion_tracking_error_m.unwrap_or(f64::NAN);
            (
                done && ess_ok && rms <= 3e-4 && track <= 1e-4,
                format!(
                    "{ess_text}; sliding RMS {rms:.2e} N, max {max:.2e} N; y tracking {track:.2e} m{final_text}"
                ),
            )
        }
        "fig07" => {
            let k = m.adapted_stiffness_steady_n_per_m.unwrap_or(f64::NAN);
            (
                done && ess_ok && k < 0.0 && m.peak_force_n <= 50.5,
                format!("k {k:.4e} N/m; peak {:.2} N; {ess_text}", m.peak_force_n),
            )
        }
        "fig08" => {
            let (ok, text) = recovery(m);
            (
                done && ok && ess_ok,
                format!("{text}; {ess_text}{final_text}"),
            )
        }
        "fig09" | "fig10" => {
            let max = m.max_force_error_motion_n.unwrap_or(f64::NAN);
            let rms = m.rms_force_error_motion_n.unwrap_or(f64::NAN);
            let limit = NEGLIGIBLE_FRACTION * 50.0;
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
        "fig11" => {
            let (ok, text) = recovery(m);
            (
                done && ok && m.contact_lost_motion_s == 0.0,
                format!(
                    "{text}; contact lost in motion {} s{final_text}",
                    m.contact_lost_motion_s
                ),
            )
        }
        "fig06_literal" => (
            !m.complete && m.stop_reason.is_some(),
            format!(
                "stopped: {}",
                m.stop_reason.as_deref().unwrap_or("it was not")
            ),
        ),
        _ => return None,
    };
    Some(r)
}
