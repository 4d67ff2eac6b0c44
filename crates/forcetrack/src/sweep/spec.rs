//! The sweep file: parsing, checking every key against the base scenario, the point's
//! scenario text (overrides by dotted path) and shards.

use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::path::{Path, PathBuf};

use forcetrack_sim::SimError;
use forcetrack_sim::edit::{Edits, Source};
use forcetrack_sim::metrics::MetricsBuilder;
use forcetrack_sim::runner::RunStats;
use forcetrack_sim::scenario::{LoadedScenario, Scenario, fnv1a};
use rayon::prelude::*;

use super::sample::{self, Distribution, Point, RandomSample, toml_inline};
use super::{DEFAULT_METRIC, MAX_POINTS, Result, SweepError, parse_err, read};

/// A sweep: the base scenario, the keys it varies and its point list.
#[derive(Debug, Clone)]
pub struct Sweep {
    source: Option<PathBuf>,
    definition: String,
    scenario_path: PathBuf,
    scenario_text: String,
    scenario_hash: String,
    grid: Vec<(String, Vec<toml::Value>)>,
    random: Option<RandomSample>,
    metric: String,
    metric_keys: Vec<String>,
    duration: Option<f64>,
    points: Vec<Point>,
    hash: String,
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
        Self::load_limited(path, MAX_POINTS)
    }

    /// [`load`](Self::load), refusing a sweep of more than `limit` points
    /// ([`SweepError::TooLarge`]) before its points are listed or checked: the CLI passes
    /// [`LARGE_POINTS`](super::LARGE_POINTS) unless `--allow-large`.
    pub fn load_limited(path: &Path, limit: usize) -> Result<Self> {
        let text = read(path)?;
        Self::load_str_limited(&text, path, limit)
    }

    /// [`load`](Self::load) from the text of a sweep file, as if read from `path`.
    pub fn load_str(text: &str, path: &Path) -> Result<Self> {
        Self::load_str_limited(text, path, MAX_POINTS)
    }

    fn load_str_limited(text: &str, path: &Path, limit: usize) -> Result<Self> {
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
            limit,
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
        Self::build(
            None,
            definition,
            scenario_path,
            grid,
            random,
            metric,
            MAX_POINTS,
        )
    }

    fn build(
        source: Option<PathBuf>,
        definition: String,
        scenario_path: &Path,
        grid: Vec<(String, Vec<toml::Value>)>,
        random: Option<RandomSample>,
        metric: &str,
        limit: usize,
    ) -> Result<Self> {
        let file = source.clone().unwrap_or_else(|| PathBuf::from("<parts>"));
        let scenario_text = read(scenario_path)?;
        let base =
            Scenario::load_str(&scenario_text, scenario_path).map_err(SweepError::Scenario)?;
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
        if total > limit {
            return Err(SweepError::TooLarge {
                file,
                points: total,
                limit,
            });
        }
        let mut sweep = Self {
            source,
            definition,
            scenario_path: scenario_path.to_path_buf(),
            scenario_text,
            scenario_hash: base.hash().to_string(),
            grid,
            random,
            metric: metric.to_string(),
            metric_keys,
            duration: None,
            points: Vec::with_capacity(total),
            hash: String::new(),
        };
        sweep.points = sample::points(&sweep.grid, sweep.random.as_ref());
        sweep.check_keys()?;
        sweep.hash = sweep.compute_hash();
        Ok(sweep)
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
        let edits = self.edits(&[(key.to_string(), value.clone())]);
        edits
            .load(Source::Text {
                text: &self.scenario_text,
                path: &self.scenario_path,
            })
            .map(|_| ())
            .map_err(|e| SweepError::BadValue {
                key: key.to_string(),
                value: toml_inline(value),
                reason: match e {
                    SimError::Override { message, .. } => message,
                    other => other.to_string(),
                },
            })
    }

    /// The edits of a point with `values`: its overrides and the sweep's duration cut.
    fn edits(&self, values: &[(String, toml::Value)]) -> Edits {
        Edits {
            overrides: values.to_vec(),
            max_duration: self.duration,
            ..Edits::default()
        }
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

    /// The FNV-1a hash (hex) of the sweep file's text (of the definition, for
    /// [`Sweep::from_parts`]): part of [`Sweep::hash`], recorded apart in the row log so that
    /// a refused resume can say that the sweep file changed.
    pub fn definition_hash(&self) -> String {
        format!("{:016x}", fnv1a(self.definition.as_bytes()))
    }

    /// The FNV-1a hash of the base scenario's text (as `summary.json`'s `scenario_hash`).
    pub fn scenario_hash(&self) -> &str {
        &self.scenario_hash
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

    /// The point's scenario as TOML text: the base file with the point's values set and the
    /// duration cut ([`Edits::to_text`]). Load it with `Scenario::load_str(text,
    /// sweep.scenario_path())`.
    pub fn scenario_text(&self, point: &Point) -> Result<String> {
        self.edits(&point.values)
            .to_text(&self.scenario_text, &self.scenario_path)
            .map_err(|source| self.point_error(point, source))
    }

    /// The point's scenario, loaded ([`Edits::load`]). A failure names the key whose value
    /// alone fails ([`SweepError::BadValue`]), or the point ([`SweepError::Point`]) when only
    /// the combination does.
    pub fn load_point(&self, point: &Point) -> Result<LoadedScenario> {
        self.edits(&point.values)
            .load(Source::Text {
                text: &self.scenario_text,
                path: &self.scenario_path,
            })
            .map_err(|source| self.point_error(point, source))
    }

    /// A point that fails: the first of its values that fails alone, or the point.
    fn point_error(&self, point: &Point, source: SimError) -> SweepError {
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

/// The row metric names for a scenario: the summary's keys less [`NOT_METRICS`], sorted.
fn metric_keys(loaded: &LoadedScenario) -> Vec<String> {
    let m = MetricsBuilder::new(loaded).finish(&RunStats::default());
    metric_map(&m)
        .map(|m| m.into_keys().collect())
        .unwrap_or_default()
}

pub(super) fn metric_map(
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

#[cfg(test)]
mod tests {
    use super::parse_shard;
    use crate::sweep::SweepError;

    #[test]
    fn a_shard_is_one_based_i_of_n() {
        assert_eq!(parse_shard("2/8").expect("2/8"), (2, 8));
        assert_eq!(parse_shard(" 1 / 1 ").expect("1/1"), (1, 1));
        for bad in ["3/2", "0/4", "1/0", "2", "a/4", "1/b", "-1/4"] {
            assert!(
                matches!(parse_shard(bad), Err(SweepError::Shard { .. })),
                "{bad} accepted"
            );
        }
    }
}
