//! A shard run into an output folder, durable and resumable: what `forcetrack sweep --out`
//! and the Python `forcetrack.sweep(..., out=...)` both do.

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::Mutex;
use std::time::Duration;

use super::{OpenMode, Point, Result, Sweep, SweepOutput, open_output, run_logged};

/// How [`run_in_dir`] runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirOptions {
    /// Points run at once (at least 1).
    pub jobs: usize,
    /// A fresh output, an overwrite, or a resume of the rows logged there.
    pub mode: OpenMode,
    /// A point that runs longer is stopped: a row of outcome `error` saying `timeout`.
    pub point_timeout: Option<Duration>,
}

/// What [`run_in_dir`] did.
#[derive(Debug, Clone)]
pub struct DirRun {
    /// The output written: every finished row of the shard, in point order.
    pub output: SweepOutput,
    /// The files written into the folder (`sweep.csv`, `sweep.json`, a heatmap).
    pub files: Vec<String>,
    /// The shard's points.
    pub points: usize,
    /// Rows that a resume found already logged (not run again).
    pub resumed: usize,
}

impl DirRun {
    /// Whether every point of the shard has its row (not so after a cancel).
    pub fn complete(&self) -> bool {
        self.output.rows.len() == self.points
    }
}

/// Runs shard `shard` (`(I, N)`, 1-based) of `sweep` into `dir`: opens the row log
/// ([`open_output`]: refusing another sweep's folder, or a resume of a changed sweep),
/// runs the points it does not hold yet, each row fsynced into `rows.jsonl` as it finishes,
/// then writes `sweep.json` and `sweep.csv` of every row. `progress(done, todo)` counts the
/// points run by this call. A `cancel` that returns true stops early: the output then holds
/// the rows that finished ([`DirRun::complete`] is false).
pub fn run_in_dir(
    sweep: &Sweep,
    shard: (usize, usize),
    dir: &Path,
    options: &DirOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
    cancel: &(dyn Fn() -> bool + Sync),
) -> Result<DirRun> {
    let points = sweep.shard(shard.0, shard.1)?;
    let (log, mut rows) = open_output(dir, sweep, shard, options.jobs, options.mode)?;
    let resumed = rows.len();
    let done: BTreeSet<usize> = rows.iter().map(|r| r.point).collect();
    let todo: Vec<Point> = points
        .iter()
        .filter(|p| !done.contains(&p.index))
        .cloned()
        .collect();
    progress(0, todo.len());
    let log = Mutex::new(log);
    let new_rows = run_logged(
        sweep,
        &todo,
        options.jobs,
        &|n| progress(n, todo.len()),
        cancel,
        options.point_timeout,
        &|row, wall_s| {
            log.lock()
                .unwrap_or_else(|e| e.into_inner())
                .push(row, wall_s)
        },
    )?;
    rows.extend(new_rows);
    rows.sort_by_key(|r| r.point);
    let output = SweepOutput::new(sweep, shard, rows);
    let files = output.write(dir)?;
    Ok(DirRun {
        output,
        files,
        points: points.len(),
        resumed,
    })
}
