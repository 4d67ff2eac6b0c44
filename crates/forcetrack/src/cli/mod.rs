//! The subcommands, one module each, and the helpers they share (here): loading and
//! preparing a scenario, a run executed into its output folder, interrupts, the progress
//! bar, numbers and tables. A command module uses these and the library, never another
//! command module.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use forcetrack::report::{self, Reference};
use forcetrack::sim::edit::{Edits, Source};
use forcetrack::sim::metrics::Metrics;
use forcetrack::sim::runner::{Row, RunStats};
use forcetrack::sim::scenario::LoadedScenario;
use forcetrack::stream::run_with_metrics_observed;
use indicatif::{ProgressBar, ProgressStyle};

pub mod bench;
pub mod check;
pub mod compare;
pub mod reference;
#[cfg(feature = "render")]
pub mod render;
pub mod reproduce;
pub mod robot;
pub mod run;
pub mod stability;
pub mod sweep;
pub mod wall;

pub use forcetrack::format::num;

/// A markdown table with padded columns (`header` and every row have the same length).
pub fn table<const N: usize>(header: &[&str; N], rows: &[[String; N]]) -> String {
    let rows: Vec<Vec<String>> = rows.iter().map(|r| r.to_vec()).collect();
    forcetrack::format::markdown_table(header, &rows)
}

/// A file of the bundled assets (`assets/<name>`).
pub fn bundled(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(name)
}

/// Loads and checks a scenario; refuses gains the stability check rejects unless the scenario
/// expects instability.
pub fn prepare(path: &Path) -> Result<LoadedScenario> {
    prepare_with(path, None)
}

/// Loads a scenario, optionally cut to its first `duration` seconds (no stability check).
pub fn load_with(path: &Path, duration: Option<f64>) -> Result<LoadedScenario> {
    Ok(Edits::duration(duration).load(Source::File(path))?)
}

/// [`prepare`] with `edits` applied first (overrides, a duration cut), then the checks of
/// [`LoadedScenario::preflight`] (stability, first impact).
pub fn prepare_edited(path: &Path, edits: &Edits) -> Result<LoadedScenario> {
    let loaded = edits.load(Source::File(path))?;
    forcetrack::prepare::refuse_unsafe(&loaded, path)?;
    Ok(loaded)
}

/// `KEY=VALUE` → the dotted key and its TOML value (`0.1`, `"surface"`, `[1, 0, 0]`, `true`;
/// a bare word that is no TOML value is taken as a string).
pub fn parse_setting(text: &str) -> std::result::Result<(String, toml::Value), String> {
    let (key, value) = text
        .split_once('=')
        .ok_or_else(|| format!("'{text}': expected KEY=VALUE, e.g. task.frame=\"surface\""))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(format!("'{text}': the key is empty"));
    }
    let value = value.trim();
    let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    Ok((key.to_string(), parsed))
}

/// [`prepare`], optionally cutting the scenario to its first `duration` seconds: the checks
/// of [`LoadedScenario::preflight`] (stability, first impact).
pub fn prepare_with(path: &Path, duration: Option<f64>) -> Result<LoadedScenario> {
    let loaded = load_with(path, duration)?;
    forcetrack::prepare::refuse_unsafe(&loaded, path)?;
    Ok(loaded)
}

/// Runs `loaded`, streaming its rows into `out` (`run.csv`, then `summary.json` and the
/// figures) and its metrics on line: memory stays bounded whatever the run's length. Returns
/// how it ended, its metrics, its 1-D reference and the decimated rows of its figure. With
/// `[log] mcap = true` also `run.mcap`.
pub fn execute(
    loaded: &LoadedScenario,
    bar: Option<&ProgressBar>,
    out: &Path,
) -> Result<(RunStats, Metrics, Option<Reference>, Vec<Row>)> {
    let mcap = loaded.scenario().log.mcap.then(|| out.join("run.mcap"));
    execute_with(loaded, bar, out, mcap.as_deref())
}

/// [`execute`], also streaming the run into the MCAP file `mcap` when given
/// ([`forcetrack::ros::McapLog`], renamed from `NAME.partial` when complete).
pub fn execute_with(
    loaded: &LoadedScenario,
    bar: Option<&ProgressBar>,
    out: &Path,
    mcap: Option<&Path>,
) -> Result<(RunStats, Metrics, Option<Reference>, Vec<Row>)> {
    let mut progress = |f: f64| {
        if let Some(b) = bar {
            b.set_position((f * 1000.0) as u64);
        }
    };
    let joints = loaded.joint_names();
    let mut writer = report::RunWriter::create(out, loaded, &joints)?;
    let mut bag = mcap
        .map(|p| forcetrack::ros::McapLog::create(p, loaded))
        .transpose()?;
    let output = |e: String| forcetrack::sim::SimError::Output(e);
    let (stats, metrics) = run_with_metrics_observed(loaded, &mut progress, &mut |o| {
        writer.push(o.row).map_err(|e| output(e.to_string()))?;
        if let Some(bag) = bag.as_mut() {
            bag.push(o).map_err(|e| output(e.to_string()))?;
        }
        if interrupted() {
            return Err(forcetrack::sim::SimError::Interrupted);
        }
        Ok(())
    })?;
    let reference = report::reference(loaded);
    let plot = writer.finish(loaded, &metrics, reference.as_ref())?;
    if let Some(bag) = bag {
        bag.finish()?;
    }
    Ok((stats, metrics, reference, plot))
}

static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether SIGINT or SIGTERM has arrived (after [`catch_interrupts`]).
pub fn interrupted() -> bool {
    INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed)
}

/// From now on SIGINT and SIGTERM end a streaming run cleanly (its outputs written, the
/// summary `complete: false, stop_reason: "interrupted"`) instead of killing the process.
pub fn catch_interrupts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // A handler that cannot be installed leaves the default behaviour: the last flushed
        // CSV prefix survives as run.csv.partial.
        let _ = ctrlc::set_handler(|| {
            INTERRUPTED.store(true, std::sync::atomic::Ordering::Relaxed);
        });
    });
}

/// A progress bar on a terminal (none in CI, with --quiet, or when stderr is not a TTY),
/// prefixed `prefix`, of `len` steps, `counter` (an indicatif template part such as
/// `{percent:>3}%`) before the times.
pub fn progress_bar(prefix: &str, len: u64, counter: &str, quiet: bool) -> Option<ProgressBar> {
    if quiet || !std::io::stderr().is_terminal() || std::env::var_os("CI").is_some() {
        return None;
    }
    let b = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template(&format!(
        "{{prefix:>12}} [{{bar:40}}] {counter} {{elapsed_precise}} eta {{eta}}"
    )) {
        b.set_style(style.progress_chars("=> "));
    }
    b.set_prefix(prefix.to_string());
    Some(b)
}

/// The progress bar of one run (per mille of its duration).
pub fn bar(name: &str, quiet: bool) -> Option<ProgressBar> {
    progress_bar(name, 1000, "{percent:>3}%", quiet)
}

/// A run's figures of merit on one line (`e_ss …, motion RMS … max …, peak …`).
pub fn line(m: &Metrics) -> String {
    let o = |v: Option<f64>, unit: &str| v.map_or("—".into(), |x| format!("{} {unit}", num(x)));
    format!(
        "e_ss {}, motion RMS {} max {}, peak {}, recovery {}, k {}",
        o(m.steady_force_error_n, "N"),
        o(m.rms_force_error_motion_n, "N"),
        o(m.max_force_error_motion_n, "N"),
        num(m.peak_force_n),
        o(m.recovery_time_after_stiffness_step_s, "s"),
        o(m.adapted_stiffness_steady_n_per_m, "N/m")
    )
}

/// Parses `WxH` (a frame size of `render` and `bench --render`).
#[cfg(feature = "render")]
pub fn parse_size(s: &str) -> Result<(u32, u32)> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .with_context(|| format!("--size {s}: expected WIDTHxHEIGHT, e.g. 1280x720"))?;
    let w: u32 = w
        .trim()
        .parse()
        .with_context(|| format!("--size {s}: bad width"))?;
    let h: u32 = h
        .trim()
        .parse()
        .with_context(|| format!("--size {s}: bad height"))?;
    if w < 16 || h < 16 || w > 8192 || h > 8192 {
        bail!("--size {s}: each side must be between 16 and 8192 pixels");
    }
    Ok((w, h))
}
