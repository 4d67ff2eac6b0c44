//! Joining shard outputs into the whole sweep's output.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::{Result, SweepError, SweepOutput};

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
