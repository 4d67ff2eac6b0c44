//! Joining shard outputs into the whole sweep's output.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::{Result, SweepError, SweepOutput, read_log};

/// Joins shard outputs (each with the folder it came from, for the messages) into the whole
/// sweep's output, rows in point order. Refuses outputs of different sweeps (their
/// [`Sweep::hash`](super::Sweep::hash) or version differ), a point in two outputs and
/// points in none.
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

/// [`merge`] of the `sweep.json` in each folder, or of its `rows.jsonl` where a killed run
/// left no `sweep.json` (then the missing points are named).
pub fn merge_dirs(dirs: &[PathBuf]) -> Result<SweepOutput> {
    let parts = dirs
        .iter()
        .map(|d| read_dir_output(d).map(|o| (d.clone(), o)))
        .collect::<Result<Vec<_>>>()?;
    merge(parts)
}

fn read_dir_output(dir: &Path) -> Result<SweepOutput> {
    if !dir.join("sweep.json").is_file()
        && let Some(log) = read_log(dir)?
    {
        return Ok(log.output());
    }
    SweepOutput::read(dir)
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::merge;
    use crate::sweep::{Outcome, SweepError, SweepOutput, SweepRow};

    fn row(point: usize) -> SweepRow {
        SweepRow {
            point,
            values: Default::default(),
            outcome: Outcome::Complete,
            complete: true,
            stop_reason: None,
            metrics: None,
        }
    }

    fn shard(i: usize, n: usize, total: usize, points: &[usize]) -> (PathBuf, SweepOutput) {
        let out = SweepOutput {
            sweep_hash: "abc".into(),
            version: "0.1.0".into(),
            sweep_file: None,
            scenario_file: "s.toml".into(),
            scenario_hash: "def".into(),
            metric: "m".into(),
            duration: None,
            keys: Vec::new(),
            grid: Vec::new(),
            random_keys: Vec::new(),
            metric_keys: Vec::new(),
            shard: [i, n],
            points_total: total,
            rows: points.iter().copied().map(row).collect(),
        };
        (PathBuf::from(format!("shard_{i}")), out)
    }

    #[test]
    fn shards_merge_into_the_whole_sweep_in_point_order() {
        let whole = merge(vec![shard(2, 2, 4, &[1, 3]), shard(1, 2, 4, &[0, 2])]).expect("merge");
        assert_eq!(whole.shard, [1, 1]);
        assert!(whole.is_whole());
        let order: Vec<usize> = whole.rows.iter().map(|r| r.point).collect();
        assert_eq!(order, [0, 1, 2, 3]);
    }

    #[test]
    fn a_point_in_two_shards_is_refused() {
        let e = merge(vec![shard(1, 2, 3, &[0, 1]), shard(2, 2, 3, &[1, 2])]);
        assert!(
            matches!(e, Err(SweepError::DuplicatePoint { point: 1, .. })),
            "{e:?}"
        );
    }

    #[test]
    fn missing_points_are_refused_and_listed() {
        let e = merge(vec![shard(1, 3, 5, &[0, 3])]);
        match e {
            Err(SweepError::MissingPoints { count, total, list }) => {
                assert_eq!((count, total, list.as_str()), (3, 5, "1, 2, 4"));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn other_sweeps_and_stray_points_are_refused() {
        let (dir, mut other) = shard(2, 2, 2, &[1]);
        other.sweep_hash = "xyz".into();
        let e = merge(vec![shard(1, 2, 2, &[0]), (dir, other)]);
        assert!(
            matches!(e, Err(SweepError::DifferentSweeps { .. })),
            "{e:?}"
        );
        let e = merge(vec![shard(1, 1, 2, &[0, 1, 2])]);
        assert!(matches!(e, Err(SweepError::Output { .. })), "{e:?}");
        assert!(matches!(merge(Vec::new()), Err(SweepError::NothingToMerge)));
    }
}
