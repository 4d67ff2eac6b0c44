//! Getting a scenario ready for a run as `forcetrack run` does: the refusal of gains the
//! stability check rejects and of a first impact above the watchdog's limit, with one
//! message for the CLI and the Python bindings.

use std::path::Path;

use anyhow::{Context, Result};
use forcetrack_sim::scenario::LoadedScenario;

/// The CLI's number format, kept at this path for its callers.
pub use crate::format::num;

/// The checks of [`LoadedScenario::preflight`] as `forcetrack run` makes them, for the CLI
/// and the Python bindings alike: refuses gains the stability check rejects (unless
/// `expect_unstable = true`) and a predicted first impact above `watchdog.max_force` (unless
/// `expect_large_impact = true`), with one message naming the file. `path` names the file
/// when the check itself fails.
pub fn refuse_unsafe(loaded: &LoadedScenario, path: &Path) -> Result<()> {
    match loaded.preflight() {
        Ok(_) => Ok(()),
        Err(e @ forcetrack_sim::SimError::Refused { .. }) => Err(e.into()),
        Err(e) => Err(anyhow::Error::new(e))
            .with_context(|| format!("stability check of {}", path.display())),
    }
}
