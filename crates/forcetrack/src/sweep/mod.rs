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

use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use forcetrack_sim::SimError;
use forcetrack_sim::metrics::MetricsBuilder;
use forcetrack_sim::runner::{Breakdown, RunStats, run_streaming};
use forcetrack_sim::scenario::{LoadedScenario, Refusal, Scenario, fnv1a};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::report::{self, Heatmap, ReportError};

/// The metric a sweep file without `metric` uses.
pub const DEFAULT_METRIC: &str = "max_force_error_motion_n";

/// Most points a sweep may have (a guard against a grid multiplied out by mistake).
pub const MAX_POINTS: usize = 10_000_000;

/// Summary keys that are row fields of their own (or wall-clock time, which would make
/// reruns differ) and so are not among a row's [`SweepRow::metrics`].
const NOT_METRICS: [&str; 5] = [
    "scenario",
    "complete",
    "stop_reason",
    "wall_time_s",
    // Per-joint records: `saturated_joints` stays as the row's summary of them.
    "joint_efforts",
];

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

/// How one random key is drawn (`u` uniform in [0, 1)).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Distribution {
    /// `low + u·(high − low)`.
    Uniform {
        /// Lower bound.
        low: f64,
        /// Upper bound.
        high: f64,
    },
    /// `exp(ln low + u·(ln high − ln low))`, `0 < low ≤ high`.
    LogUniform {
        /// Lower bound (> 0).
        low: f64,
        /// Upper bound.
        high: f64,
    },
    /// One of the values, each equally likely.
    Choice(Vec<toml::Value>),
}

impl Distribution {
    fn sample(&self, u: f64) -> toml::Value {
        match self {
            Self::Uniform { low, high } => toml::Value::Float(low + u * (high - low)),
            Self::LogUniform { low, high } => {
                let (a, b) = (low.ln(), high.ln());
                toml::Value::Float((a + u * (b - a)).exp().clamp(*low, *high))
            }
            Self::Choice(values) => {
                let i = ((u * values.len() as f64) as usize).min(values.len().saturating_sub(1));
                values
                    .get(i)
                    .cloned()
                    .unwrap_or(toml::Value::Boolean(false))
            }
        }
    }

    /// The values that must each be valid: the bounds, or every choice.
    fn probes(&self) -> Vec<toml::Value> {
        match self {
            Self::Uniform { low, high } | Self::LogUniform { low, high } => {
                vec![toml::Value::Float(*low), toml::Value::Float(*high)]
            }
            Self::Choice(values) => values.clone(),
        }
    }

    fn check(&self) -> std::result::Result<(), String> {
        match self {
            Self::Uniform { low, high }
                if !(low.is_finite() && high.is_finite() && low <= high) =>
            {
                Err(format!(
                    "uniform [{low}, {high}]: needs finite bounds, low <= high"
                ))
            }
            Self::LogUniform { low, high }
                if !(low.is_finite() && high.is_finite() && *low > 0.0 && low <= high) =>
            {
                Err(format!(
                    "log_uniform [{low}, {high}]: needs finite bounds, 0 < low <= high"
                ))
            }
            Self::Choice(v) if v.is_empty() => Err("choice: needs at least one value".into()),
            _ => Ok(()),
        }
    }
}

/// The seeded random part of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RandomSample {
    /// Number of draws (≥ 1).
    pub samples: usize,
    /// Seed of the SplitMix64 stream.
    pub seed: u64,
    /// Keys and their distributions, drawn in this order within each sample.
    pub keys: Vec<(String, Distribution)>,
}

impl RandomSample {
    /// The draws: `samples` lists of (key, value), deterministic for a seed.
    pub fn draw(&self) -> Vec<Vec<(String, toml::Value)>> {
        let mut rng = SplitMix64(self.seed);
        (0..self.samples)
            .map(|_| {
                self.keys
                    .iter()
                    .map(|(k, d)| (k.clone(), d.sample(rng.unit())))
                    .collect()
            })
            .collect()
    }
}

/// SplitMix64 (Steele, Lea & Flood 2014): small, fast, and the same on every platform.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), 53 bits.
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// One point of a sweep: its index in the sweep's point list and its values, one per key.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Point {
    /// Index in [`Sweep::points`].
    pub index: usize,
    /// (dotted key, value), grid keys then random keys, each in file order.
    pub values: Vec<(String, toml::Value)>,
}

impl Point {
    /// `key = value, …` (TOML values).
    pub fn describe(&self) -> String {
        self.values
            .iter()
            .map(|(k, v)| format!("{k} = {}", toml_inline(v)))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

fn toml_inline(v: &toml::Value) -> String {
    v.to_string()
}

/// One axis of a sweep's grid (as written to `sweep.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridAxis {
    /// The dotted key.
    pub key: String,
    /// Its values, in order.
    pub values: Vec<serde_json::Value>,
}

/// A sweep: the base scenario, the keys it varies and its point list.
#[derive(Debug, Clone)]
pub struct Sweep {
    source: Option<PathBuf>,
    definition: String,
    scenario_path: PathBuf,
    scenario_text: String,
    scenario_hash: String,
    scenario: toml::Table,
    grid: Vec<(String, Vec<toml::Value>)>,
    random: Option<RandomSample>,
    metric: String,
    metric_keys: Vec<String>,
    duration: Option<f64>,
    points: Vec<Point>,
    hash: String,
}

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

fn parse_distribution(file: &Path, key: &str, v: &toml::Value) -> Result<Distribution> {
    let what = format!("random.\"{key}\"");
    let t = v.as_table().filter(|t| t.len() == 1).ok_or_else(|| {
        parse_err(
            file,
            &what,
            "must be a table with one of uniform = [a, b], log_uniform = [a, b], choice = [...]",
        )
    })?;
    let bounds = |v: &toml::Value, name: &str| -> Result<(f64, f64)> {
        let num = |x: &toml::Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
        match v.as_array().map(|a| a.as_slice()) {
            Some([a, b]) => match (num(a), num(b)) {
                (Some(a), Some(b)) => Ok((a, b)),
                _ => Err(parse_err(file, &what, format!("{name}: needs two numbers"))),
            },
            _ => Err(parse_err(file, &what, format!("{name}: needs [low, high]"))),
        }
    };
    let d = match t.iter().next() {
        Some((name, v)) if name == "uniform" => {
            let (low, high) = bounds(v, name)?;
            Distribution::Uniform { low, high }
        }
        Some((name, v)) if name == "log_uniform" => {
            let (low, high) = bounds(v, name)?;
            Distribution::LogUniform { low, high }
        }
        Some((name, v)) if name == "choice" => Distribution::Choice(
            v.as_array()
                .cloned()
                .ok_or_else(|| parse_err(file, &what, "choice: needs a list"))?,
        ),
        Some((name, _)) => {
            return Err(parse_err(
                file,
                &what,
                format!("unknown distribution `{name}` (known: uniform, log_uniform, choice)"),
            ));
        }
        None => return Err(parse_err(file, &what, "needs a distribution")),
    };
    d.check().map_err(|m| parse_err(file, &what, m))?;
    Ok(d)
}

fn parse_count(file: &Path, key: &str, v: &toml::Value, min: i64) -> Result<u64> {
    v.as_integer()
        .filter(|&i| i >= min)
        .map(|i| i as u64)
        .ok_or_else(|| parse_err(file, key, format!("must be an integer >= {min}, got {v}")))
}

impl Sweep {
    /// Reads a sweep file (its `scenario` relative to the file's folder), loads the base
    /// scenario and checks every key: each grid value, each choice and each distribution's
    /// bounds is loaded into the scenario alone, so an unknown key or a wrong type is an error
    /// naming the key.
    pub fn load(path: &Path) -> Result<Self> {
        let text = read(path)?;
        Self::load_str(&text, path)
    }

    /// [`load`](Self::load) from the text of a sweep file, as if read from `path`.
    pub fn load_str(text: &str, path: &Path) -> Result<Self> {
        let table: toml::Table = toml::from_str(text)
            .map_err(|e| parse_err(path, "toml", e.to_string().trim_end().to_string()))?;
        let mut scenario = None;
        let mut metric = None;
        let mut grid = Vec::new();
        let mut random = None;
        for (k, v) in &table {
            match k.as_str() {
                "scenario" => {
                    scenario =
                        Some(v.as_str().ok_or_else(|| {
                            parse_err(path, k, "must be the path of a scenario file")
                        })?)
                }
                "metric" => {
                    metric = Some(
                        v.as_str()
                            .ok_or_else(|| parse_err(path, k, "must be a metric name"))?,
                    )
                }
                "grid" => {
                    let t = v
                        .as_table()
                        .ok_or_else(|| parse_err(path, k, "must be a table of key = [values]"))?;
                    for (key, values) in t {
                        let list =
                            values.as_array().filter(|a| !a.is_empty()).ok_or_else(|| {
                                parse_err(
                                    path,
                                    &format!("grid.\"{key}\""),
                                    "must be a non-empty list of values",
                                )
                            })?;
                        grid.push((key.clone(), list.clone()));
                    }
                }
                "random" => {
                    let t = v.as_table().ok_or_else(|| {
                        parse_err(
                            path,
                            k,
                            "must be a table: samples, seed, key = {distribution}",
                        )
                    })?;
                    let mut samples = None;
                    let mut seed = 0;
                    let mut keys = Vec::new();
                    for (key, v) in t {
                        match key.as_str() {
                            "samples" => samples = Some(parse_count(path, "random.samples", v, 1)?),
                            "seed" => seed = parse_count(path, "random.seed", v, 0)?,
                            _ => keys.push((key.clone(), parse_distribution(path, key, v)?)),
                        }
                    }
                    let samples =
                        samples.ok_or_else(|| parse_err(path, "random.samples", "is required"))?;
                    if keys.is_empty() {
                        return Err(parse_err(path, "random", "names no key to draw"));
                    }
                    random = Some(RandomSample {
                        samples: usize::try_from(samples)
                            .map_err(|_| parse_err(path, "random.samples", "too large"))?,
                        seed,
                        keys,
                    });
                }
                other => {
                    return Err(parse_err(
                        path,
                        other,
                        "unknown key (known: scenario, metric, grid, random)",
                    ));
                }
            }
        }
        let scenario = scenario.ok_or_else(|| parse_err(path, "scenario", "is required"))?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::build(
            Some(path.to_path_buf()),
            text.to_string(),
            &base.join(scenario),
            grid,
            random,
            metric.unwrap_or(DEFAULT_METRIC),
        )
    }

    /// A sweep without a file: the base scenario, the grid (key, values) in order, an
    /// optional random sample and the metric. Checked as [`load`](Self::load) checks a file.
    pub fn from_parts(
        scenario_path: &Path,
        grid: Vec<(String, Vec<toml::Value>)>,
        random: Option<RandomSample>,
        metric: &str,
    ) -> Result<Self> {
        let parts = Path::new("<parts>");
        for (k, v) in &grid {
            if v.is_empty() {
                return Err(parse_err(
                    parts,
                    &format!("grid.\"{k}\""),
                    "must be a non-empty list of values",
                ));
            }
        }
        if let Some(r) = &random {
            if r.samples == 0 {
                return Err(parse_err(parts, "random.samples", "must be >= 1"));
            }
            for (k, d) in &r.keys {
                d.check()
                    .map_err(|m| parse_err(parts, &format!("random.\"{k}\""), m))?;
            }
        }
        let definition =
            serde_json::to_string(&(scenario_path.display().to_string(), &grid, &random, metric))
                .map_err(|e| parse_err(parts, "toml", e.to_string()))?;
        Self::build(None, definition, scenario_path, grid, random, metric)
    }

    fn build(
        source: Option<PathBuf>,
        definition: String,
        scenario_path: &Path,
        grid: Vec<(String, Vec<toml::Value>)>,
        random: Option<RandomSample>,
        metric: &str,
    ) -> Result<Self> {
        let file = source.clone().unwrap_or_else(|| PathBuf::from("<parts>"));
        let scenario_text = read(scenario_path)?;
        let base =
            Scenario::load_str(&scenario_text, scenario_path).map_err(SweepError::Scenario)?;
        let scenario: toml::Table = toml::from_str(&scenario_text).map_err(|e| {
            SweepError::Scenario(SimError::Scenario {
                file: scenario_path.to_path_buf(),
                field: "toml".into(),
                message: e.to_string(),
            })
        })?;
        let metric_keys = metric_keys(&base);
        if !metric_keys.iter().any(|k| k == metric) {
            return Err(SweepError::Metric {
                metric: metric.to_string(),
                known: metric_keys.join(", "),
            });
        }
        let mut seen = BTreeSet::new();
        let keys = grid
            .iter()
            .map(|(k, _)| k)
            .chain(random.iter().flat_map(|r| r.keys.iter().map(|(k, _)| k)));
        for k in keys {
            if k.split('.').any(str::is_empty) {
                return Err(parse_err(&file, k, "not a dotted key (an empty segment)"));
            }
            if !seen.insert(k.clone()) {
                return Err(parse_err(&file, k, "varied twice (in [grid] and [random])"));
            }
        }
        if seen.is_empty() {
            return Err(parse_err(
                &file,
                "grid",
                "the sweep varies nothing: add a [grid] or a [random] key",
            ));
        }
        let grid_points = grid
            .iter()
            .try_fold(1usize, |n, (_, v)| n.checked_mul(v.len()));
        let total = grid_points
            .and_then(|n| n.checked_mul(random.as_ref().map_or(1, |r| r.samples)))
            .filter(|&n| n <= MAX_POINTS)
            .ok_or_else(|| parse_err(&file, "grid", format!("more than {MAX_POINTS} points")))?;
        let mut sweep = Self {
            source,
            definition,
            scenario_path: scenario_path.to_path_buf(),
            scenario_text,
            scenario_hash: base.hash.clone(),
            scenario,
            grid,
            random,
            metric: metric.to_string(),
            metric_keys,
            duration: None,
            points: Vec::with_capacity(total),
            hash: String::new(),
        };
        sweep.points = sweep.make_points();
        sweep.check_keys()?;
        sweep.hash = sweep.compute_hash();
        Ok(sweep)
    }

    fn make_points(&self) -> Vec<Point> {
        let draws = self
            .random
            .as_ref()
            .map_or_else(|| vec![Vec::new()], RandomSample::draw);
        let mut cells: Vec<Vec<(String, toml::Value)>> = vec![Vec::new()];
        for (key, values) in &self.grid {
            cells = cells
                .into_iter()
                .flat_map(|c| {
                    values.iter().map(move |v| {
                        let mut c = c.clone();
                        c.push((key.clone(), v.clone()));
                        c
                    })
                })
                .collect();
        }
        cells
            .iter()
            .flat_map(|c| {
                draws.iter().map(move |d| {
                    let mut values = c.clone();
                    values.extend(d.iter().cloned());
                    values
                })
            })
            .enumerate()
            .map(|(index, values)| Point { index, values })
            .collect()
    }

    /// Each grid value, each choice and each bound alone in the base scenario.
    fn check_keys(&self) -> Result<()> {
        let mut probes: Vec<(&str, toml::Value)> = Vec::new();
        for (k, values) in &self.grid {
            probes.extend(values.iter().map(|v| (k.as_str(), v.clone())));
        }
        if let Some(r) = &self.random {
            for (k, d) in &r.keys {
                probes.extend(d.probes().into_iter().map(|v| (k.as_str(), v)));
            }
        }
        let mut done = HashSet::new();
        for (k, v) in probes {
            if !done.insert((k, v.to_string())) {
                continue;
            }
            self.check_one(k, &v)?;
        }
        Ok(())
    }

    fn check_one(&self, key: &str, value: &toml::Value) -> Result<()> {
        let bad = |reason: String| SweepError::BadValue {
            key: key.to_string(),
            value: toml_inline(value),
            reason,
        };
        let mut table = self.scenario.clone();
        set_path(&mut table, key, value.clone()).map_err(bad)?;
        let text = self.render(table).map_err(bad)?;
        Scenario::load_str(&text, &self.scenario_path)
            .map(|_| ())
            .map_err(|e| bad(e.to_string()))
    }

    /// Cuts every point's scenario to its first `duration` seconds (as `forcetrack run
    /// --duration`); `None` runs them whole. Part of the sweep's identity (its hash).
    pub fn with_duration(mut self, duration: Option<f64>) -> Result<Self> {
        if let Some(d) = duration
            && !(d.is_finite() && d > 0.0)
        {
            return Err(SweepError::Duration(d));
        }
        self.duration = duration;
        self.hash = self.compute_hash();
        Ok(self)
    }

    fn compute_hash(&self) -> String {
        let points = serde_json::to_string(&self.points).unwrap_or_default();
        let text = format!(
            "forcetrack-sweep-1\n{}\n--scenario--\n{}\n--duration--\n{:?}\n--points--\n{points}",
            self.definition, self.scenario_text, self.duration
        );
        format!("{:016x}", fnv1a(text.as_bytes()))
    }

    /// The FNV-1a hash (hex) of the sweep file's text, the base scenario's text, the
    /// duration cut and the full point list: shards of one sweep share it.
    pub fn hash(&self) -> &str {
        &self.hash
    }

    /// The sweep file, when loaded from one.
    pub fn source(&self) -> Option<&Path> {
        self.source.as_deref()
    }

    /// The base scenario file (anchor of the relative paths of every point's scenario).
    pub fn scenario_path(&self) -> &Path {
        &self.scenario_path
    }

    /// The metric that sorts the table and colours the heatmap.
    pub fn metric(&self) -> &str {
        &self.metric
    }

    /// The metric names of a row (the summary's, less the row's own fields and wall time).
    pub fn metric_keys(&self) -> &[String] {
        &self.metric_keys
    }

    /// The varied keys: the grid's, then the random sample's, each in file order.
    pub fn keys(&self) -> Vec<String> {
        self.grid
            .iter()
            .map(|(k, _)| k.clone())
            .chain(
                self.random
                    .iter()
                    .flat_map(|r| r.keys.iter().map(|(k, _)| k.clone())),
            )
            .collect()
    }

    /// The grid, (key, values) in file order.
    pub fn grid(&self) -> &[(String, Vec<toml::Value>)] {
        &self.grid
    }

    /// The random sample, if any.
    pub fn random(&self) -> Option<&RandomSample> {
        self.random.as_ref()
    }

    /// The duration cut, if any.
    pub fn duration(&self) -> Option<f64> {
        self.duration
    }

    /// Every point, in the sweep's fixed order.
    pub fn points(&self) -> &[Point] {
        &self.points
    }

    /// Shard `index` of `count` (1-based): points `index−1, index−1+count, …`.
    pub fn shard(&self, index: usize, count: usize) -> Result<Vec<Point>> {
        if count == 0 || index == 0 || index > count {
            return Err(SweepError::Shard {
                spec: format!("{index}/{count}"),
                message: "needs 1 <= I <= N".into(),
            });
        }
        Ok(self
            .points
            .iter()
            .skip(index - 1)
            .step_by(count)
            .cloned()
            .collect())
    }

    fn render(&self, table: toml::Table) -> std::result::Result<String, String> {
        let mut table = table;
        if let Some(d) = self.duration {
            let current = table
                .get("duration")
                .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)));
            if let Some(c) = current {
                table.insert("duration".into(), toml::Value::Float(d.min(c)));
            }
        }
        toml::to_string(&table).map_err(|e| format!("cannot write the scenario: {e}"))
    }

    /// The point's scenario as TOML text: the base file with the point's values set (and
    /// the duration cut). Load it with `Scenario::load_str(text, sweep.scenario_path())`.
    pub fn scenario_text(&self, point: &Point) -> Result<String> {
        let mut table = self.scenario.clone();
        for (k, v) in &point.values {
            set_path(&mut table, k, v.clone()).map_err(|reason| SweepError::BadValue {
                key: k.clone(),
                value: toml_inline(v),
                reason,
            })?;
        }
        self.render(table).map_err(|reason| SweepError::Point {
            index: point.index,
            values: point.describe(),
            source: Box::new(SimError::Scenario {
                file: self.scenario_path.clone(),
                field: "toml".into(),
                message: reason,
            }),
        })
    }

    /// The point's scenario, loaded. A failure names the key whose value alone fails
    /// ([`SweepError::BadValue`]), or the point ([`SweepError::Point`]) when only the
    /// combination does.
    pub fn load_point(&self, point: &Point) -> Result<LoadedScenario> {
        let text = self.scenario_text(point)?;
        Scenario::load_str(&text, &self.scenario_path).map_err(|source| {
            for (k, v) in &point.values {
                if let Err(e) = self.check_one(k, v) {
                    return e;
                }
            }
            SweepError::Point {
                index: point.index,
                values: point.describe(),
                source: Box::new(source),
            }
        })
    }

    /// Loads every point's scenario (in parallel on the current rayon pool); the first
    /// failure in point order is the error.
    pub fn validate(&self, points: &[Point]) -> Result<()> {
        let errors: Vec<(usize, SweepError)> = points
            .par_iter()
            .filter_map(|p| self.load_point(p).err().map(|e| (p.index, e)))
            .collect();
        match errors.into_iter().min_by_key(|(i, _)| *i) {
            Some((_, e)) => Err(e),
            None => Ok(()),
        }
    }
}

/// Sets `key` (dotted; numeric segments index arrays) in `table` to `value`, creating the
/// tables on the way.
fn set_path(
    table: &mut toml::Table,
    key: &str,
    value: toml::Value,
) -> std::result::Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    let Some((last, parents)) = parts.split_last() else {
        return Err("empty key".into());
    };
    let mut root = toml::Value::Table(std::mem::take(table));
    let result = (|| {
        let mut cur = &mut root;
        for (i, part) in parents.iter().enumerate() {
            let here = parts[..=i].join(".");
            cur = match cur {
                toml::Value::Table(t) => t
                    .entry((*part).to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new())),
                toml::Value::Array(a) => {
                    let n = a.len();
                    part.parse::<usize>()
                        .ok()
                        .and_then(|j| a.get_mut(j))
                        .ok_or_else(|| {
                            format!(
                                "`{}` is a list of {n}: `{part}` is not an index into it",
                                parts[..i].join(".")
                            )
                        })?
                }
                other => {
                    return Err(format!(
                        "`{}` is a {}, not a table: `{here}` cannot be set",
                        parts[..i].join("."),
                        other.type_str()
                    ));
                }
            };
        }
        match cur {
            toml::Value::Table(t) => {
                t.insert((*last).to_string(), value);
                Ok(())
            }
            toml::Value::Array(a) => {
                let n = a.len();
                let slot = last
                    .parse::<usize>()
                    .ok()
                    .and_then(|j| a.get_mut(j))
                    .ok_or_else(|| {
                        format!(
                            "`{}` is a list of {n}: `{last}` is not an index into it",
                            parents.join(".")
                        )
                    })?;
                *slot = value;
                Ok(())
            }
            other => Err(format!(
                "`{}` is a {}, not a table",
                parents.join("."),
                other.type_str()
            )),
        }
    })();
    if let toml::Value::Table(t) = root {
        *table = t;
    }
    result
}

/// The row metric names for a scenario: the summary's keys less [`NOT_METRICS`], sorted.
fn metric_keys(loaded: &LoadedScenario) -> Vec<String> {
    let m = MetricsBuilder::new(loaded).finish(&RunStats {
        joints: Vec::new(),
        complete: false,
        stop_reason: None,
        physics_steps: 0,
        last_time: 0.0,
        wall_time_s: 0.0,
        breakdown_us: Breakdown::default(),
        efforts: Vec::new(),
    });
    metric_map(&m)
        .map(|m| m.into_keys().collect())
        .unwrap_or_default()
}

fn metric_map(
    m: &forcetrack_sim::metrics::Metrics,
) -> std::result::Result<BTreeMap<String, serde_json::Value>, String> {
    match serde_json::to_value(m) {
        Ok(serde_json::Value::Object(map)) => Ok(map
            .into_iter()
            .filter(|(k, _)| !NOT_METRICS.contains(&k.as_str()))
            .collect()),
        Ok(_) => Err("metrics are not an object".into()),
        Err(e) => Err(e.to_string()),
    }
}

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

fn json_value(v: &toml::Value) -> serde_json::Value {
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
    let mut builder = MetricsBuilder::new(&loaded);
    let stats = run_streaming(&loaded, &mut |_| {}, &mut |o| {
        builder.push(o.row);
        if cancel() {
            return Err(forcetrack_sim::SimError::Interrupted);
        }
        Ok(())
    });
    if cancel() {
        return None;
    }
    Some(match stats {
        Err(e) => error(row, e.to_string()),
        Ok(stats) => match metric_map(&builder.finish(&stats)) {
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
/// shard, such an output shows its missing points to [`merge`].
pub fn run_until(
    sweep: &Sweep,
    points: &[Point],
    jobs: usize,
    progress: &(dyn Fn(usize) + Sync),
    cancel: &(dyn Fn() -> bool + Sync),
) -> Result<Vec<SweepRow>> {
    let jobs = if jobs == 0 { default_jobs() } else { jobs };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| SweepError::ThreadPool(e.to_string()))?;
    pool.install(|| {
        sweep.validate(points)?;
        let done = AtomicUsize::new(0);
        let rows: Vec<Option<SweepRow>> = points
            .par_iter()
            .with_max_len(1)
            .map(|p| {
                if cancel() {
                    return None;
                }
                let row = run_loaded(SweepRow::pending(p), sweep.load_point(p), cancel)?;
                progress(done.fetch_add(1, Ordering::Relaxed) + 1);
                Some(row)
            })
            .collect();
        Ok(rows.into_iter().flatten().collect())
    })
}

/// Parses a shard `I/N` (1-based).
pub fn parse_shard(spec: &str) -> Result<(usize, usize)> {
    let bad = |message: &str| SweepError::Shard {
        spec: spec.to_string(),
        message: message.to_string(),
    };
    let (i, n) = spec
        .split_once('/')
        .ok_or_else(|| bad("expected I/N, e.g. 2/8"))?;
    let i: usize = i
        .trim()
        .parse()
        .map_err(|_| bad("I is not a whole number"))?;
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| bad("N is not a whole number"))?;
    if n == 0 || i == 0 || i > n {
        return Err(bad("needs 1 <= I <= N"));
    }
    Ok((i, n))
}

/// The outputs of a sweep or one of its shards: `sweep.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepOutput {
    /// [`Sweep::hash`]: shards of one sweep share it.
    pub sweep_hash: String,
    /// forcetrack's version.
    pub version: String,
    /// The sweep file, as given.
    pub sweep_file: Option<String>,
    /// The base scenario file.
    pub scenario_file: String,
    /// FNV-1a hash of the base scenario's text.
    pub scenario_hash: String,
    /// The metric that sorts the table and colours the heatmap.
    pub metric: String,
    /// The duration cut, if any \[s\].
    pub duration: Option<f64>,
    /// The varied keys, in point-value order.
    pub keys: Vec<String>,
    /// The grid axes.
    pub grid: Vec<GridAxis>,
    /// The random sample's keys.
    pub random_keys: Vec<String>,
    /// The metric names of the rows (the CSV's columns).
    pub metric_keys: Vec<String>,
    /// `[I, N]`: this is shard I of N (`[1, 1]`: the whole sweep).
    pub shard: [usize; 2],
    /// Points in the whole sweep.
    pub points_total: usize,
    /// One row per point of this output, in point order.
    pub rows: Vec<SweepRow>,
}

fn csv_cell(v: Option<&serde_json::Value>) -> String {
    let text = match v {
        None | Some(serde_json::Value::Null) => return String::new(),
        Some(serde_json::Value::String(s)) => s.clone(),
        Some(other) => other.to_string(),
    };
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text
    }
}

impl SweepOutput {
    /// The output of `rows`, shard `shard = (I, N)` of `sweep`.
    pub fn new(sweep: &Sweep, shard: (usize, usize), rows: Vec<SweepRow>) -> Self {
        Self {
            sweep_hash: sweep.hash.clone(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            sweep_file: sweep.source.as_ref().map(|p| p.display().to_string()),
            scenario_file: sweep.scenario_path.display().to_string(),
            scenario_hash: sweep.scenario_hash.clone(),
            metric: sweep.metric.clone(),
            duration: sweep.duration,
            keys: sweep.keys(),
            grid: sweep
                .grid
                .iter()
                .map(|(k, v)| GridAxis {
                    key: k.clone(),
                    values: v.iter().map(json_value).collect(),
                })
                .collect(),
            random_keys: sweep
                .random
                .iter()
                .flat_map(|r| r.keys.iter().map(|(k, _)| k.clone()))
                .collect(),
            metric_keys: sweep.metric_keys.clone(),
            shard: [shard.0, shard.1],
            points_total: sweep.points.len(),
            rows,
        }
    }

    /// Whether this output holds every point of its sweep.
    pub fn is_whole(&self) -> bool {
        self.rows.len() == self.points_total
    }

    /// `sweep.csv`: `point`, one column per key, `outcome`, `complete`, `stop_reason`, then
    /// the metrics (empty where none).
    pub fn to_csv(&self) -> String {
        let mut header = vec!["point".to_string()];
        header.extend(self.keys.iter().cloned());
        header.extend(["outcome", "complete", "stop_reason"].map(String::from));
        header.extend(self.metric_keys.iter().cloned());
        let mut out = header
            .iter()
            .map(|h| csv_cell(Some(&serde_json::Value::String(h.clone()))))
            .collect::<Vec<_>>()
            .join(",");
        out.push('\n');
        for r in &self.rows {
            let mut cells = vec![r.point.to_string()];
            cells.extend(self.keys.iter().map(|k| csv_cell(r.values.get(k))));
            cells.push(r.outcome.name().to_string());
            cells.push(r.complete.to_string());
            cells.push(csv_cell(
                r.stop_reason
                    .as_ref()
                    .map(|s| serde_json::Value::String(s.clone()))
                    .as_ref(),
            ));
            cells.extend(
                self.metric_keys
                    .iter()
                    .map(|k| csv_cell(r.metrics.as_ref().and_then(|m| m.get(k)))),
            );
            out += &cells.join(",");
            out.push('\n');
        }
        out
    }

    /// The rows sorted by the metric, ascending (best first for an error metric), rows
    /// without a value last, ties in point order.
    pub fn sorted_by_metric(&self) -> Vec<&SweepRow> {
        let mut rows: Vec<&SweepRow> = self.rows.iter().collect();
        rows.sort_by(|a, b| {
            let key = |r: &SweepRow| r.metric(&self.metric).filter(|v| !v.is_nan());
            match (key(a), key(b)) {
                (Some(x), Some(y)) => x.total_cmp(&y),
                (Some(_), None) => std::cmp::Ordering::Less,
                (None, Some(_)) => std::cmp::Ordering::Greater,
                (None, None) => std::cmp::Ordering::Equal,
            }
            .then(a.point.cmp(&b.point))
        });
        rows
    }

    /// Whether [`write`](Self::write) draws a heatmap: a whole sweep over exactly two grid
    /// keys and no random key.
    pub fn has_heatmap(&self) -> bool {
        self.grid.len() == 2 && self.random_keys.is_empty() && self.is_whole()
    }

    /// Writes `sweep.json`, `sweep.csv` and, for [`has_heatmap`](Self::has_heatmap),
    /// `heatmap.png`/`heatmap.svg` of the metric into `dir` (created). Returns the file
    /// names written.
    pub fn write(&self, dir: &Path) -> Result<Vec<String>> {
        std::fs::create_dir_all(dir).map_err(|source| SweepError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let json = serde_json::to_string_pretty(self).map_err(|e| SweepError::Output {
            path: dir.join("sweep.json"),
            message: e.to_string(),
        })?;
        report::write_atomic(&dir.join("sweep.json"), (json + "\n").as_bytes())?;
        report::write_atomic(&dir.join("sweep.csv"), self.to_csv().as_bytes())?;
        let mut files = vec!["sweep.json".to_string(), "sweep.csv".to_string()];
        if self.has_heatmap()
            && let [x, y] = self.grid.as_slice()
        {
            let label = |v: &serde_json::Value| match v {
                serde_json::Value::String(s) => s.clone(),
                serde_json::Value::Number(n) => n.as_f64().map_or_else(
                    || n.to_string(),
                    |v| {
                        let plain = format!("{v}");
                        if plain.len() <= 8 {
                            plain
                        } else {
                            format!("{v:.3e}")
                        }
                    },
                ),
                other => other.to_string(),
            };
            let mut cells = vec![(None, String::new()); self.points_total];
            for r in &self.rows {
                if let Some(c) = cells.get_mut(r.point) {
                    let v = r.metric(&self.metric).filter(|v| v.is_finite());
                    *c = match (v, r.outcome) {
                        (Some(v), Outcome::Complete) => (Some(v), report::format_number(v)),
                        (Some(v), o) => (
                            Some(v),
                            format!("{} ({})", report::format_number(v), o.name()),
                        ),
                        (None, o) => (None, o.name().to_string()),
                    };
                }
            }
            let name = Path::new(&self.scenario_file)
                .file_stem()
                .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
            report::write_heatmap(
                dir,
                "heatmap",
                &Heatmap {
                    title: format!("{name}: {} over {} × {}", self.metric, x.key, y.key),
                    metric: self.metric.clone(),
                    x_key: x.key.clone(),
                    x_labels: x.values.iter().map(label).collect(),
                    y_key: y.key.clone(),
                    y_labels: y.values.iter().map(label).collect(),
                    cells,
                },
            )?;
            files.extend(["heatmap.png".to_string(), "heatmap.svg".to_string()]);
        }
        Ok(files)
    }

    /// Reads `dir/sweep.json`.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join("sweep.json");
        let text = read(&path)?;
        serde_json::from_str(&text).map_err(|e| SweepError::Output {
            path,
            message: e.to_string(),
        })
    }
}

/// Joins shard outputs (each with the folder it came from, for the messages) into the whole
/// sweep's output, rows in point order. Refuses outputs of different sweeps (their
/// [`Sweep::hash`] or version differ), a point in two outputs and points in none.
pub fn merge(parts: Vec<(PathBuf, SweepOutput)>) -> Result<SweepOutput> {
    let mut parts = parts.into_iter();
    let (first_dir, first) = parts.next().ok_or(SweepError::NothingToMerge)?;
    let id = |o: &SweepOutput| format!("{} (forcetrack {})", o.sweep_hash, o.version);
    let mut owner: BTreeMap<usize, PathBuf> = BTreeMap::new();
    let mut rows = Vec::with_capacity(first.points_total);
    let mut take = |dir: &Path, out: SweepOutput| -> Result<()> {
        for r in out.rows {
            if r.point >= out.points_total {
                return Err(SweepError::Output {
                    path: dir.join("sweep.json"),
                    message: format!(
                        "point {} is beyond the sweep's {} points",
                        r.point, out.points_total
                    ),
                });
            }
            if let Some(prev) = owner.insert(r.point, dir.to_path_buf()) {
                return Err(SweepError::DuplicatePoint {
                    point: r.point,
                    first: prev,
                    second: dir.to_path_buf(),
                });
            }
            rows.push(r);
        }
        Ok(())
    };
    let mut header = first.clone();
    header.rows = Vec::new();
    header.shard = [1, 1];
    take(&first_dir, first)?;
    for (dir, out) in parts {
        if out.sweep_hash != header.sweep_hash || out.version != header.version {
            return Err(SweepError::DifferentSweeps {
                first: first_dir,
                first_hash: id(&header),
                other: dir,
                other_hash: id(&out),
            });
        }
        take(&dir, out)?;
    }
    let missing: Vec<usize> = (0..header.points_total)
        .filter(|p| !owner.contains_key(p))
        .collect();
    if !missing.is_empty() {
        let mut list = missing
            .iter()
            .take(20)
            .map(usize::to_string)
            .collect::<Vec<_>>()
            .join(", ");
        if missing.len() > 20 {
            list += ", …";
        }
        return Err(SweepError::MissingPoints {
            count: missing.len(),
            total: header.points_total,
            list,
        });
    }
    rows.sort_by_key(|r| r.point);
    header.rows = rows;
    Ok(header)
}

/// [`merge`] of the `sweep.json` in each folder.
pub fn merge_dirs(dirs: &[PathBuf]) -> Result<SweepOutput> {
    let parts = dirs
        .iter()
        .map(|d| SweepOutput::read(d).map(|o| (d.clone(), o)))
        .collect::<Result<Vec<_>>>()?;
    merge(parts)
}
