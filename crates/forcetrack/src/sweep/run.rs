//! Running points: each point's scenario streamed into the on-line metrics, one row each,
//! in parallel on a rayon pool.

use std::collections::BTreeMap;
use std::panic::AssertUnwindSafe;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use forcetrack_sim::scenario::{LoadedScenario, Refusal, Scenario};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::spec::metric_map;
use super::{Point, Result, Sweep, SweepError};
use crate::stream::run_with_metrics;

/// How a point ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// The run reached its duration.
    Complete,
    /// The watchdog (or a fault) stopped it; its metrics cover the run up to the stop.
    Stopped,
    /// The stability check rejected the gains; nothing ran.
    Unstable,
    /// The predicted first impact exceeds `watchdog.max_force` (and the scenario does not
    /// set `expect_large_impact`); nothing ran.
    Refused,
    /// Loading or running failed; `stop_reason` has the message.
    Error,
}

impl Outcome {
    /// The name used in the outputs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Complete => "complete",
            Self::Stopped => "stopped",
            Self::Unstable => "unstable",
            Self::Refused => "refused",
            Self::Error => "error",
        }
    }
}

/// One point's result: its values, how it ended and its summary metrics (no wall-clock time).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRow {
    /// The point's index in the sweep.
    pub point: usize,
    /// The point's values by key (JSON values).
    pub values: BTreeMap<String, serde_json::Value>,
    /// How it ended.
    pub outcome: Outcome,
    /// Whether the run reached its duration.
    pub complete: bool,
    /// Why not: the watchdog's reason, `unstable: …` or `error: …`.
    pub stop_reason: Option<String>,
    /// The summary metrics (`summary.json`'s keys less `scenario`, `complete`,
    /// `stop_reason`, `wall_time_s`); `None` when nothing ran.
    pub metrics: Option<BTreeMap<String, serde_json::Value>>,
}

impl SweepRow {
    /// The row of `point` before it runs: its values, outcome `error` and no metrics (what
    /// [`run_point_text`] fills in).
    pub fn pending(point: &Point) -> Self {
        SweepRow {
            point: point.index,
            values: point
                .values
                .iter()
                .map(|(k, v)| (k.clone(), json_value(v)))
                .collect(),
            outcome: Outcome::Error,
            complete: false,
            stop_reason: None,
            metrics: None,
        }
    }

    /// A metric's value as a number, if there is one.
    pub fn metric(&self, name: &str) -> Option<f64> {
        self.metrics.as_ref()?.get(name)?.as_f64()
    }
}

pub(super) fn json_value(v: &toml::Value) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or_else(|_| serde_json::Value::String(v.to_string()))
}

/// Runs one point (on the calling thread): loads its scenario, refuses it as `forcetrack run`
/// would when the stability check rejects its gains, and streams the run into the metrics.
/// Never fails: a refusal or an error is the row's outcome.
pub fn run_point(sweep: &Sweep, point: &Point) -> SweepRow {
    let pending = SweepRow::pending(point);
    finished(
        run_loaded(pending.clone(), sweep.load_point(point), &|| false),
        pending,
    )
}

/// The row of a run that no cancel can stop (`run_loaded` returns `None` only when its
/// cancel returned true).
fn finished(row: Option<SweepRow>, pending: SweepRow) -> SweepRow {
    row.unwrap_or(pending)
}

/// [`run_point`] from the point's scenario text ([`Sweep::scenario_text`], loaded as if read
/// from `scenario_path`, the sweep's base scenario) and its [`SweepRow::pending`] row: what a
/// worker that has neither the sweep nor its files in memory (a Ray task) runs. A point that
/// loads gives the same row either way (a load error's message may differ).
pub fn run_point_text(text: &str, scenario_path: &Path, pending: SweepRow) -> SweepRow {
    finished(
        run_loaded(
            pending.clone(),
            Scenario::load_str(text, scenario_path),
            &|| false,
        ),
        pending,
    )
}

/// The row of one point: `None` when `cancel` stopped its run.
fn run_loaded<E: std::fmt::Display>(
    mut row: SweepRow,
    loaded: std::result::Result<LoadedScenario, E>,
    cancel: &(dyn Fn() -> bool + Sync),
) -> Option<SweepRow> {
    let error = |mut row: SweepRow, message: String| {
        row.stop_reason = Some(format!("error: {message}"));
        row
    };
    let loaded = match loaded {
        Ok(l) => l,
        Err(e) => return Some(error(row, e.to_string())),
    };
    // The refusals of `forcetrack run` (LoadedScenario::preflight), as rows.
    let report = match loaded.stability() {
        Ok(r) => r,
        Err(e) => return Some(error(row, format!("stability check: {e}"))),
    };
    match loaded.refusal(&report) {
        Some(Refusal::Unstable(m)) => {
            row.outcome = Outcome::Unstable;
            row.stop_reason = Some(format!("unstable: {m}"));
            return Some(row);
        }
        Some(Refusal::LargeImpact(m)) => {
            row.outcome = Outcome::Refused;
            row.stop_reason = Some(format!("refused: {m}"));
            return Some(row);
        }
        None => {}
    }
    let run = run_with_metrics(&loaded, &mut |_| {}, &mut |_| {
        if cancel() {
            return Err(forcetrack_sim::SimError::Interrupted);
        }
        Ok(())
    });
    if cancel() {
        return None;
    }
    Some(match run {
        Err(e) => error(row, e.to_string()),
        Ok((stats, metrics)) => match metric_map(&metrics) {
            Err(e) => error(row, format!("metrics: {e}")),
            Ok(m) => {
                row.outcome = if stats.complete {
                    Outcome::Complete
                } else {
                    Outcome::Stopped
                };
                row.complete = stats.complete;
                row.stop_reason = stats.stop_reason;
                row.metrics = Some(m);
                row
            }
        },
    })
}

/// The number of cores (the default of `jobs`).
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Loads every point's scenario ([`Sweep::validate`]), then runs the points on a pool of
/// `jobs` threads (0: [`default_jobs`]), calling `progress` with the number done after each.
/// The rows come back in the order of `points`.
pub fn run(
    sweep: &Sweep,
    points: &[Point],
    jobs: usize,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Vec<SweepRow>> {
    run_until(sweep, points, jobs, progress, &|| false)
}

/// [`run`], stopping early when `cancel` returns true (e.g. after Ctrl-C): points not yet
/// started are skipped and a point running then is abandoned, so the rows returned are the
/// points that finished, in point order, fewer than `points` if cancelled. Written as a
/// shard, such an output shows its missing points to [`merge`](super::merge).
pub fn run_until(
    sweep: &Sweep,
    points: &[Point],
    jobs: usize,
    progress: &(dyn Fn(usize) + Sync),
    cancel: &(dyn Fn() -> bool + Sync),
) -> Result<Vec<SweepRow>> {
    run_logged(sweep, points, jobs, progress, cancel, None, &|_, _| Ok(()))
}

/// The row of a point that ran past `limit` or panicked: outcome `error`, its reason in
/// `stop_reason` (`timeout: …` or `crashed: …`), no metrics.
fn failed_row(point: &Point, reason: String) -> SweepRow {
    let mut row = SweepRow::pending(point);
    row.stop_reason = Some(reason);
    row
}

/// One point of [`run_logged`]: `None` when `stop` cancelled it, a `timeout` row when it
/// ran past `limit`, a `crashed` row when it panicked.
fn run_one(
    sweep: &Sweep,
    point: &Point,
    limit: Option<Duration>,
    stop: &(dyn Fn() -> bool + Sync),
) -> Option<SweepRow> {
    let start = Instant::now();
    let late = || limit.is_some_and(|l| start.elapsed() > l);
    let cancel = || stop() || late();
    let run = std::panic::catch_unwind(AssertUnwindSafe(|| {
        run_loaded(SweepRow::pending(point), sweep.load_point(point), &cancel)
    }));
    match run {
        Ok(Some(row)) => Some(row),
        Ok(None) if stop() => None,
        Ok(None) => Some(failed_row(
            point,
            format!(
                "timeout: ran past --point-timeout {} s",
                limit.map_or(0.0, |l| l.as_secs_f64())
            ),
        )),
        Err(panic) => {
            let message = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".to_string());
            Some(failed_row(point, format!("crashed: {message}")))
        }
    }
}

/// [`run_until`], handing each finished point's row and its wall time \[s\] to `sink` (e.g.
/// [`RowLog::push`](super::RowLog::push)) before `progress` counts it. A sink error stops the
/// sweep (as a cancel) and is returned. A point that runs past `point_timeout` is stopped
/// and one that panics is caught: each a row of outcome `error` saying so, not a hole.
pub fn run_logged(
    sweep: &Sweep,
    points: &[Point],
    jobs: usize,
    progress: &(dyn Fn(usize) + Sync),
    cancel: &(dyn Fn() -> bool + Sync),
    point_timeout: Option<Duration>,
    sink: &(dyn Fn(&SweepRow, f64) -> Result<()> + Sync),
) -> Result<Vec<SweepRow>> {
    let jobs = if jobs == 0 { default_jobs() } else { jobs };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| SweepError::ThreadPool(e.to_string()))?;
    let failure: Mutex<Option<SweepError>> = Mutex::new(None);
    let failed = AtomicBool::new(false);
    let stop = || cancel() || failed.load(Ordering::Relaxed);
    let rows = pool.install(|| -> Result<Vec<SweepRow>> {
        sweep.validate(points)?;
        let done = AtomicUsize::new(0);
        let rows: Vec<Option<SweepRow>> = points
            .par_iter()
            .with_max_len(1)
            .map(|p| {
                if stop() {
                    return None;
                }
                let start = Instant::now();
                let row = run_one(sweep, p, point_timeout, &stop)?;
                if let Err(e) = sink(&row, start.elapsed().as_secs_f64()) {
                    failed.store(true, Ordering::Relaxed);
                    failure
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .get_or_insert(e);
                    return None;
                }
                progress(done.fetch_add(1, Ordering::Relaxed) + 1);
                Some(row)
            })
            .collect();
        Ok(rows.into_iter().flatten().collect())
    })?;
    match failure.into_inner().unwrap_or_else(|e| e.into_inner()) {
        Some(e) => Err(e),
        None => Ok(rows),
    }
}
