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
    /// Index in [`Sweep::points`](super::Sweep::points).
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

#[cfg(test)]
mod tests {
    use super::{Distribution, RandomSample, points};

    fn sample(seed: u64) -> RandomSample {
        RandomSample {
            samples: 4,
            seed,
            keys: vec![
                (
                    "u".into(),
                    Distribution::Uniform {
                        low: 2.0,
                        high: 3.0,
                    },
                ),
                (
                    "l".into(),
                    Distribution::LogUniform {
                        low: 5e3,
                        high: 5e4,
                    },
                ),
                (
                    "c".into(),
                    Distribution::Choice(vec![toml::Value::Integer(1), toml::Value::Integer(2)]),
                ),
            ],
        }
    }

    /// The same seed draws the same values, each key in its range, keys in file order.
    #[test]
    fn draws_are_deterministic_for_a_seed_and_in_range() {
        let (a, b, c) = (sample(1).draw(), sample(1).draw(), sample(2).draw());
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.len(), 4);
        for d in &a {
            let keys: Vec<&str> = d.iter().map(|(k, _)| k.as_str()).collect();
            assert_eq!(keys, ["u", "l", "c"]);
            let u = d[0].1.as_float().expect("float");
            let l = d[1].1.as_float().expect("float");
            assert!((2.0..3.0).contains(&u), "{u}");
            assert!((5e3..=5e4).contains(&l), "{l}");
            assert!(matches!(d[2].1.as_integer(), Some(1 | 2)));
        }
    }

    /// The first uniform draw of seed 0 is the first SplitMix64 output's top 53 bits over
    /// 2⁵³ (0xe220a8397b1dcdaf for seed 0) mapped onto [low, high).
    #[test]
    fn a_uniform_draw_is_the_splitmix64_unit() {
        let s = RandomSample {
            samples: 1,
            seed: 0,
            keys: vec![(
                "u".into(),
                Distribution::Uniform {
                    low: 0.0,
                    high: 1.0,
                },
            )],
        };
        let u = s.draw()[0][0].1.as_float().expect("float");
        let expected = (0xe220_a839_7b1d_cdaf_u64 >> 11) as f64 / (1u64 << 53) as f64;
        assert_eq!(u.to_bits(), expected.to_bits());
    }

    #[test]
    fn bad_distributions_are_refused() {
        assert!(
            Distribution::Uniform {
                low: 2.0,
                high: 1.0
            }
            .check()
            .is_err()
        );
        assert!(
            Distribution::Uniform {
                low: f64::NAN,
                high: 1.0
            }
            .check()
            .is_err()
        );
        assert!(
            Distribution::LogUniform {
                low: 0.0,
                high: 1.0
            }
            .check()
            .is_err()
        );
        assert!(Distribution::Choice(Vec::new()).check().is_err());
        assert!(
            Distribution::LogUniform {
                low: 1.0,
                high: 1.0
            }
            .check()
            .is_ok()
        );
    }

    /// Grid outer (its last key fastest), sample inner, indexed in that order.
    #[test]
    fn points_cross_the_grid_with_the_sample() {
        let int = toml::Value::Integer;
        let grid = vec![
            ("a".to_string(), vec![int(1), int(2)]),
            ("b".to_string(), vec![int(10), int(20), int(30)]),
        ];
        let random = RandomSample {
            samples: 2,
            ..sample(3)
        };
        let p = points(&grid, Some(&random));
        assert_eq!(p.len(), 12);
        assert!(p.iter().enumerate().all(|(i, p)| p.index == i));
        let ab: Vec<(i64, i64)> = p
            .iter()
            .step_by(2)
            .map(|p| {
                let v = |k: usize| p.values[k].1.as_integer().expect("int");
                (v(0), v(1))
            })
            .collect();
        assert_eq!(ab, [(1, 10), (1, 20), (1, 30), (2, 10), (2, 20), (2, 30)]);
        // Every grid cell sees the same two draws.
        assert!(
            p.iter()
                .all(|q| q.values[2..] == p[q.index % 2].values[2..])
        );
        assert_eq!(points(&grid, None).len(), 6);
        assert_eq!(p[1].describe().split(", ").next(), Some("a = 1"));
    }
}
