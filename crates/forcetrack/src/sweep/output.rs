//! A sweep's outputs: `sweep.json`, `sweep.csv` and the heatmap.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::run::json_value;
use super::{Outcome, Result, Sweep, SweepError, SweepRow, read};
use crate::report::{self, Heatmap};

/// One axis of a sweep's grid (as written to `sweep.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridAxis {
    /// The dotted key.
    pub key: String,
    /// Its values, in order.
    pub values: Vec<serde_json::Value>,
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
            sweep_hash: sweep.hash().to_string(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            sweep_file: sweep.source().map(|p| p.display().to_string()),
            scenario_file: sweep.scenario_path().display().to_string(),
            scenario_hash: sweep.scenario_hash().to_string(),
            metric: sweep.metric().to_string(),
            duration: sweep.duration(),
            keys: sweep.keys(),
            grid: sweep
                .grid()
                .iter()
                .map(|(k, v)| GridAxis {
                    key: k.clone(),
                    values: v.iter().map(json_value).collect(),
                })
                .collect(),
            random_keys: sweep
                .random()
                .iter()
                .flat_map(|r| r.keys.iter().map(|(k, _)| k.clone()))
                .collect(),
            metric_keys: sweep.metric_keys().to_vec(),
            shard: [shard.0, shard.1],
            points_total: sweep.points().len(),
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

#[cfg(test)]
mod tests {
    use super::csv_cell;

    #[test]
    fn csv_cells_quote_only_what_needs_it() {
        let s = |t: &str| serde_json::Value::String(t.into());
        assert_eq!(csv_cell(None), "");
        assert_eq!(csv_cell(Some(&serde_json::Value::Null)), "");
        assert_eq!(csv_cell(Some(&s("plain"))), "plain");
        assert_eq!(csv_cell(Some(&s("a, b"))), "\"a, b\"");
        assert_eq!(csv_cell(Some(&s("say \"hi\""))), "\"say \"\"hi\"\"\"");
        assert_eq!(csv_cell(Some(&serde_json::json!(0.5))), "0.5");
        assert_eq!(csv_cell(Some(&serde_json::json!(true))), "true");
    }
}
