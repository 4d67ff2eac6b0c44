//! The sweep's point list: the grid's cartesian product crossed with the seeded random
//! draws, in a fixed order.

use forcetrack_sim::rng::SplitMix64;
use serde::Serialize;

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
    pub(super) fn probes(&self) -> Vec<toml::Value> {
        match self {
            Self::Uniform { low, high } | Self::LogUniform { low, high } => {
                vec![toml::Value::Float(*low), toml::Value::Float(*high)]
            }
            Self::Choice(values) => values.clone(),
        }
    }

    pub(super) fn check(&self) -> std::result::Result<(), String> {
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
        let mut rng = SplitMix64::new(self.seed);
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

pub(super) fn toml_inline(v: &toml::Value) -> String {
    v.to_string()
}

/// The points of `grid` (its cartesian product in order, the last key fastest) crossed
/// with the draws of `random` (grid outer, sample inner), indexed from 0.
pub(super) fn points(
    grid: &[(String, Vec<toml::Value>)],
    random: Option<&RandomSample>,
) -> Vec<Point> {
    let draws = random.map_or_else(|| vec![Vec::new()], RandomSample::draw);
    let mut cells: Vec<Vec<(String, toml::Value)>> = vec![Vec::new()];
    for (key, values) in grid {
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
