//! Getting a scenario ready for a run as `forcetrack run` does: the refusal of gains the
//! stability check rejects, with one message for the CLI and the Python bindings.

use std::path::Path;

use anyhow::{Context, Result, bail};
use forcetrack_sim::scenario::LoadedScenario;

/// A number for messages and tables: `0`, six decimals with trailing zeros dropped, or six
/// significant digits in exponent form outside `[1e-3, 1e6)`.
pub fn num(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if !(1e-3..1e6).contains(&a) {
        format!("{v:.6e}")
    } else {
        let s = format!("{v:.6}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Runs the stability check of `loaded` (read from `path`, which names it in the message) and
/// refuses gains it rejects, unless the scenario sets `expect_unstable = true`: the run would
/// diverge.
pub fn refuse_unstable(loaded: &LoadedScenario, path: &Path) -> Result<()> {
    let report = loaded
        .stability()
        .with_context(|| format!("stability check of {}", path.display()))?;
    if !loaded.predicted_stable(&report) && !loaded.scenario.expect_unstable {
        bail!(
            "{}: the stability check rejects these gains (spectral radius {} at k_e = {} N/m, control period {} s, inner loop {} Hz): \
             the run would diverge. Fix the gains (see `forcetrack stability`), or set `expect_unstable = true` to run it anyway.",
            path.display(),
            num(report.spectral_radius),
            num(report.wall_stiffness),
            num(loaded.scenario.control_period),
            num(loaded.scenario.stability.inner_loop_hz)
        );
    }
    Ok(())
}
