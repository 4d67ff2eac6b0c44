//! Parameter sweeps: one scenario, many points of overrides, every point run to its summary
//! metrics, one row each.
//!
//! A sweep file names a base scenario, a `[grid]` of values per key (the cartesian product)
//! and/or a seeded `[random]` sample, and the metric that orders the table and colours the
//! heatmap:
//!
//! ```toml
//! scenario = "../scenarios/fig10.toml"    # relative to this file
//! metric = "max_force_error_motion_n"     # default shown
//! [grid]                                  # keys: dotted paths of the scenario format
//! "controller.kf" = [500.0, 1000.0]
//! "task.desired_force" = [20.0, 50.0]
//! [random]                                # optional
//! samples = 8
//! seed = 1                                # default 0
//! "wall.stiffness.initial" = { log_uniform = [5e3, 5e4] }  # or uniform = [a, b], choice = [..]
//! ```
//!
//! **Points, in a fixed order.** The grid is the cartesian product of its keys in file order,
//! the last key fastest. The random sample is `samples` draws, each drawing its keys in file
//! order from one SplitMix64 stream seeded with `seed`. With both, every grid point is
//! crossed with every sample (grid outer, sample inner): each grid cell sees the same sampled
//! environments. Point `i` of the list is the same on every machine, so
//! [`Sweep::shard`]`(i, n)` (1-based) takes points `i−1, i−1+n, i−1+2n, …`.
//!
//! **Overrides** are set on the base scenario's parsed TOML by dotted path (a segment that is
//! a number indexes an array: `faults.0.start`); a table on the way that the base file leaves
//! out is created. The text is then loaded with
//! [`Scenario::load_str`](forcetrack_sim::scenario::Scenario::load_str) as if it were the base
//! file, so relative paths resolve against the base scenario's folder. The scenario format
//! rejects unknown keys and wrong types; a sweep names the key whose value did it
//! ([`SweepError::BadValue`]), before anything runs.
//!
//! **Rows.** [`run`] runs points in parallel on a rayon pool, each streamed into the on-line
//! metrics (nothing kept per step). A point the pre-run stability check rejects (unless its
//! scenario sets `expect_unstable`) is a row with outcome `unstable` and the reason; a run that
//! errors is a row with outcome `error` and the message; neither fails the sweep. Rows hold no
//! wall-clock time, so a rerun, a sharded run and a merge give the same rows bit for bit.
//!
//! For a Python or Ray driver: [`Sweep::points`], then [`Sweep::scenario_text`] of a point
//! is plain text to ship to a worker, which loads it with
//! `Scenario::load_str(text, sweep.scenario_path())`; or call [`run_point`] in the worker.

mod dir;
mod log;
mod merge;
mod output;
mod run;
mod sample;
mod spec;

use std::path::{Path, PathBuf};

use forcetrack_sim::SimError;

pub use dir::{DirOptions, DirRun, run_in_dir};
pub use log::{
    LogHeader, LogLine, OpenMode, ROWS_FILE, RowLog, RowLogContents, ShardStatus, open_output,
    read_log, status,
};
pub use merge::{merge, merge_dirs};
pub use output::{GridAxis, SweepOutput};
pub use run::{
    Outcome, SweepRow, default_jobs, run, run_logged, run_point, run_point_text, run_until,
};
pub use sample::{Distribution, Point, RandomSample};
pub use spec::{Sweep, parse_shard};

use crate::report::ReportError;

/// The metric a sweep file without `metric` uses.
pub const DEFAULT_METRIC: &str = "max_force_error_motion_n";

/// Most points a sweep may have without `allow_large` ([`Sweep::load_limited`],
/// `forcetrack sweep --allow-large`).
pub const LARGE_POINTS: usize = 1_000_000;

/// Most points a sweep may have at all (a guard against a grid multiplied out by mistake).
pub const MAX_POINTS: usize = 10_000_000;

/// What can go wrong with a sweep.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The sweep file is malformed; `key` names the offending key (`toml` for a syntax
    /// error).
    #[error("{}: {key}: {message}", file.display())]
    Parse {
        /// The sweep file (or `<parts>` for [`Sweep::from_parts`]).
        file: PathBuf,
        /// The key, e.g. `random."wall.stiffness.initial"`.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// The base scenario does not load.
    #[error("the sweep's base scenario: {0}")]
    Scenario(#[source] SimError),
    /// A value of one key makes the scenario invalid (an unknown key, a wrong type, a value
    /// out of range).
    #[error("sweep key `{key}` = {value}: {reason}")]
    BadValue {
        /// The dotted key.
        key: String,
        /// The value, as TOML.
        value: String,
        /// Why the scenario refuses it.
        reason: String,
    },
    /// A point whose values are each valid alone but not together.
    #[error("sweep point {index} ({values}): {source}")]
    Point {
        /// The point's index.
        index: usize,
        /// Its values, `key = value, …`.
        values: String,
        /// The scenario's error.
        source: Box<SimError>,
    },
    /// The metric is not a summary metric.
    #[error("metric `{metric}` is not a summary metric (known: {known})")]
    Metric {
        /// The name given.
        metric: String,
        /// The known names.
        known: String,
    },
    /// A bad `--duration`.
    #[error("duration {0}: must be a positive number of seconds")]
    Duration(f64),
    /// A bad shard.
    #[error("shard {spec}: {message}")]
    Shard {
        /// The shard as given.
        spec: String,
        /// What is wrong.
        message: String,
    },
    /// Shard outputs of different sweeps (or versions) given to [`merge`].
    #[error(
        "{} and {} hold different sweeps ({first_hash} vs {other_hash}): merge only shards of one sweep file, one point list and one --duration",
        first.display(),
        other.display()
    )]
    DifferentSweeps {
        /// The first output folder.
        first: PathBuf,
        /// Its sweep hash (and version).
        first_hash: String,
        /// The folder that differs.
        other: PathBuf,
        /// Its sweep hash (and version).
        other_hash: String,
    },
    /// The same point in two shard outputs.
    #[error("point {point} is in both {} and {}", first.display(), second.display())]
    DuplicatePoint {
        /// The point.
        point: usize,
        /// The first folder holding it.
        first: PathBuf,
        /// The second.
        second: PathBuf,
    },
    /// Points no shard output holds.
    #[error("{count} of the sweep's {total} points are missing: {list}")]
    MissingPoints {
        /// How many.
        count: usize,
        /// Of how many.
        total: usize,
        /// The first few, e.g. `1, 3, 5`.
        list: String,
    },
    /// A shard output is malformed.
    #[error("{}: not a sweep output: {message}", path.display())]
    Output {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A sweep past [`LARGE_POINTS`] without `allow_large`.
    #[error(
        "{}: the sweep expands to {points} points, more than {limit}: pass --allow-large (allow_large) if that is meant",
        file.display()
    )]
    TooLarge {
        /// The sweep file.
        file: PathBuf,
        /// Its points.
        points: usize,
        /// The limit.
        limit: usize,
    },
    /// `--resume` into an output of a sweep that is not this one.
    #[error("{}: cannot resume: {what}", dir.display())]
    ResumeMismatch {
        /// The output folder.
        dir: PathBuf,
        /// What changed, e.g. `the sweep file changed (hash a, now b)`.
        what: String,
    },
    /// An output folder that holds another sweep's rows.
    #[error(
        "{}: holds the output of another sweep ({other}, this one is {this}): choose another --out, or pass --overwrite",
        dir.display()
    )]
    ForeignOutput {
        /// The output folder.
        dir: PathBuf,
        /// The sweep hash found there.
        other: String,
        /// This sweep's hash.
        this: String,
    },
    /// Nothing to merge.
    #[error("merge: name at least one shard output folder")]
    NothingToMerge,
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    ThreadPool(String),
    /// Writing the outputs failed.
    #[error(transparent)]
    Report(#[from] ReportError),
}

type Result<T> = std::result::Result<T, SweepError>;

fn parse_err(file: &Path, key: &str, message: impl Into<String>) -> SweepError {
    SweepError::Parse {
        file: file.to_path_buf(),
        key: key.to_string(),
        message: message.into(),
    }
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| SweepError::Io {
        path: path.to_path_buf(),
        source,
    })
}
