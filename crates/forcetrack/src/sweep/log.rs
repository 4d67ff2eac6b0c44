//! The durable row log of a sweep's output folder, `rows.jsonl`: what survives a SIGKILL,
//! what `--resume` continues and what `forcetrack sweep status` reads.
//!
//! **Format.** One JSON object per line, each line ending in `\n`: the first is the
//! [`LogHeader`] (the sweep's identity and the output header), each later one a
//! [`LogLine`] (a finished point's row and its wall time). A row is appended with one
//! `write_all` of the whole line, newline last, then `fsync`ed (`sync_data`) before the point
//! counts as done, so every finished point's row is on disk.
//!
//! **Torn lines.** A SIGKILL in the middle of a write leaves a last line without its newline:
//! the reader takes only complete lines (ending in `\n`), so that tail is dropped, never
//! parsed, and a resume truncates the file to the last complete line before appending. A
//! complete line that does not parse is corruption, not a torn write: an error naming the
//! line.

use std::collections::BTreeSet;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Outcome, Result, Sweep, SweepError, SweepOutput, SweepRow};

/// The row log's file name in an output folder.
pub const ROWS_FILE: &str = "rows.jsonl";

/// The header line's `format`.
const FORMAT: &str = "forcetrack-sweep-rows-1";

/// The first line of `rows.jsonl`: the sweep's identity, apart, so that a refused resume can
/// name what changed, and the output's header (its `rows` empty).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogHeader {
    /// `forcetrack-sweep-rows-1`.
    pub format: String,
    /// [`Sweep::definition_hash`]: the sweep file's text.
    pub sweep_file_hash: String,
    /// Points run at once (for the ETA of [`status`]).
    pub jobs: usize,
    /// The output header: sweep hash, version, scenario hash, duration, shard, keys, ….
    pub output: SweepOutput,
}

/// One finished point: its row and the wall time its run took (\[s\]; only in the log, not
/// in `sweep.json`, whose rows hold no wall-clock time).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogLine {
    /// Seconds the point took.
    pub wall_s: f64,
    /// Its row.
    pub row: SweepRow,
}

/// What a `rows.jsonl` holds.
#[derive(Debug, Clone)]
pub struct RowLogContents {
    /// Its header.
    pub header: LogHeader,
    /// The finished points, in the order they finished.
    pub lines: Vec<LogLine>,
    /// Bytes of complete lines (where an append continues).
    pub valid_len: u64,
    /// Whether a torn last line was dropped.
    pub torn: bool,
}

impl RowLogContents {
    /// The output these rows make: the header with the rows in point order.
    pub fn output(&self) -> SweepOutput {
        let mut out = self.header.output.clone();
        out.rows = self.lines.iter().map(|l| l.row.clone()).collect();
        out.rows.sort_by_key(|r| r.point);
        out
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> SweepError + '_ {
    move |source| SweepError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Reads `dir/rows.jsonl`: `None` when there is none, or when not even its header line is
/// complete (nothing finished). Drops a torn last line; a complete line that does not parse,
/// or a point logged twice, is an error.
pub fn read_log(dir: &Path) -> Result<Option<RowLogContents>> {
    let path = dir.join(ROWS_FILE);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(io_err(&path)(e)),
    };
    let complete = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let bad = |line: usize, message: String| SweepError::Output {
        path: path.clone(),
        message: format!("line {line}: {message}"),
    };
    let mut lines = bytes[..complete].split(|&b| b == b'\n');
    let Some(first) = lines.next().filter(|l| !l.is_empty()) else {
        return Ok(None);
    };
    let header: LogHeader =
        serde_json::from_slice(first).map_err(|e| bad(1, format!("header: {e}")))?;
    if header.format != FORMAT {
        return Err(bad(1, format!("format `{}`, not {FORMAT}", header.format)));
    }
    let mut seen = BTreeSet::new();
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate().filter(|(_, l)| !l.is_empty()) {
        let line: LogLine = serde_json::from_slice(l).map_err(|e| bad(i + 2, e.to_string()))?;
        if !seen.insert(line.row.point) {
            return Err(bad(i + 2, format!("point {} logged twice", line.row.point)));
        }
        rows.push(line);
    }
    Ok(Some(RowLogContents {
        header,
        lines: rows,
        valid_len: complete as u64,
        torn: complete < bytes.len(),
    }))
}

/// An open `rows.jsonl`, appending.
#[derive(Debug)]
pub struct RowLog {
    file: File,
    path: PathBuf,
}

impl RowLog {
    /// Starts `dir/rows.jsonl` afresh (truncating any) with `header`, synced.
    fn create(dir: &Path, header: &LogHeader) -> Result<Self> {
        let path = dir.join(ROWS_FILE);
        let file = File::create(&path).map_err(io_err(&path))?;
        let mut log = Self { file, path };
        log.write_line(header)?;
        Ok(log)
    }

    /// Continues `dir/rows.jsonl` after its first `valid_len` bytes (dropping a torn tail).
    fn append(dir: &Path, valid_len: u64) -> Result<Self> {
        let path = dir.join(ROWS_FILE);
        let file = OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(io_err(&path))?;
        file.set_len(valid_len).map_err(io_err(&path))?;
        file.sync_data().map_err(io_err(&path))?;
        Ok(Self { file, path })
    }

    fn write_line<T: Serialize>(&mut self, value: &T) -> Result<()> {
        let mut line = serde_json::to_vec(value).map_err(|e| SweepError::Output {
            path: self.path.clone(),
            message: e.to_string(),
        })?;
        line.push(b'\n');
        self.file.write_all(&line).map_err(io_err(&self.path))?;
        self.file.sync_data().map_err(io_err(&self.path))
    }

    /// Appends a finished point's row (one line, fsynced before this returns).
    pub fn push(&mut self, row: &SweepRow, wall_s: f64) -> Result<()> {
        self.write_line(&LogLine {
            wall_s,
            row: row.clone(),
        })
    }
}

/// How [`open_output`] treats a folder that already holds rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenMode {
    /// Start afresh; refuse a folder of another sweep.
    Fresh,
    /// Start afresh whatever the folder holds.
    Overwrite,
    /// Keep the rows of this sweep's finished points; refuse another sweep's, naming what
    /// changed.
    Resume,
}

/// Prepares output folder `dir` for shard `shard` of `sweep`, before anything runs: refuses
/// another sweep's folder (unless [`OpenMode::Overwrite`]), removes a stale `sweep.json` and
/// `sweep.csv` (written again at the end) and opens the row log. Returns it and the rows
/// already finished (none unless [`OpenMode::Resume`]).
pub fn open_output(
    dir: &Path,
    sweep: &Sweep,
    shard: (usize, usize),
    jobs: usize,
    mode: OpenMode,
) -> Result<(RowLog, Vec<SweepRow>)> {
    // An overwrite ignores what the folder holds, even a corrupt log.
    let existing = match mode {
        OpenMode::Overwrite => None,
        _ => read_log(dir)?,
    };
    let mut header = SweepOutput::new(sweep, shard, Vec::new());
    header.rows.clear();
    let header = LogHeader {
        format: FORMAT.to_string(),
        sweep_file_hash: sweep.definition_hash(),
        jobs,
        output: header,
    };
    let resume = match (mode, existing) {
        (OpenMode::Resume, Some(found)) => {
            if let Some(what) = changed(&found.header, &header) {
                return Err(SweepError::ResumeMismatch {
                    dir: dir.to_path_buf(),
                    what,
                });
            }
            Some(found)
        }
        (OpenMode::Overwrite, _) => None,
        (_, existing) => {
            refuse_foreign(dir, sweep, existing.as_ref())?;
            None
        }
    };
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    for stale in ["sweep.json", "sweep.csv"] {
        let p = dir.join(stale);
        if p.exists() {
            std::fs::remove_file(&p).map_err(io_err(&p))?;
        }
    }
    match resume {
        Some(found) => {
            let log = RowLog::append(dir, found.valid_len)?;
            Ok((log, found.lines.into_iter().map(|l| l.row).collect()))
        }
        None => Ok((RowLog::create(dir, &header)?, Vec::new())),
    }
}

/// Refuses `dir` when its row log or its `sweep.json` is another sweep's.
fn refuse_foreign(dir: &Path, sweep: &Sweep, log: Option<&RowLogContents>) -> Result<()> {
    let other = match log {
        Some(l) => Some(l.header.output.sweep_hash.clone()),
        None if dir.join("sweep.json").is_file() => Some(SweepOutput::read(dir)?.sweep_hash),
        None => None,
    };
    match other {
        Some(other) if other != sweep.hash() => Err(SweepError::ForeignOutput {
            dir: dir.to_path_buf(),
            other,
            this: sweep.hash().to_string(),
        }),
        _ => Ok(()),
    }
}

/// What differs between the logged sweep and this one, `None` when they are one sweep.
fn changed(found: &LogHeader, now: &LogHeader) -> Option<String> {
    let (f, n) = (&found.output, &now.output);
    let pair = |what: &str, a: &str, b: &str| format!("{what} changed (was {a}, now {b})");
    Some(if f.version != n.version {
        pair("the forcetrack version", &f.version, &n.version)
    } else if found.sweep_file_hash != now.sweep_file_hash {
        pair(
            "the sweep file",
            &format!("hash {}", found.sweep_file_hash),
            &format!("hash {}", now.sweep_file_hash),
        )
    } else if f.scenario_hash != n.scenario_hash {
        pair(
            &format!("the base scenario {}", n.scenario_file),
            &format!("hash {}", f.scenario_hash),
            &format!("hash {}", n.scenario_hash),
        )
    } else if f.duration != n.duration {
        let d = |d: Option<f64>| d.map_or_else(|| "none".to_string(), |d| format!("{d} s"));
        pair("--duration", &d(f.duration), &d(n.duration))
    } else if f.shard != n.shard {
        let s = |s: [usize; 2]| format!("{}/{}", s[0], s[1]);
        pair("--shard", &s(f.shard), &s(n.shard))
    } else if f.sweep_hash != n.sweep_hash {
        pair("the sweep (its point list)", &f.sweep_hash, &n.sweep_hash)
    } else {
        return None;
    })
}

/// Where one shard's output stands (`forcetrack sweep status`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShardStatus {
    /// The output folder.
    pub dir: PathBuf,
    /// `[I, N]`.
    pub shard: [usize; 2],
    /// Points in the whole sweep.
    pub points_total: usize,
    /// Points of this shard.
    pub points: usize,
    /// Points finished (any outcome).
    pub finished: usize,
    /// Finished points whose outcome is `error`.
    pub failed: usize,
    /// Points not finished yet.
    pub remaining: usize,
    /// Mean wall time of a finished point \[s\].
    pub mean_point_s: Option<f64>,
    /// Estimated seconds to finish: remaining × mean ÷ jobs.
    pub eta_s: Option<f64>,
    /// Whether a torn last line was dropped (a run killed mid-write, or one writing now).
    pub torn: bool,
}

/// Reads `dir/rows.jsonl` into its [`ShardStatus`]; `None` when the folder has no row log
/// yet. Safe while the sweep runs (it only reads, and drops a line being written).
pub fn status(dir: &Path) -> Result<Option<ShardStatus>> {
    let Some(log) = read_log(dir)? else {
        return Ok(None);
    };
    let out = &log.header.output;
    let [i, n] = out.shard;
    let points = (i.saturating_sub(1)..out.points_total)
        .step_by(n.max(1))
        .count();
    let finished = log.lines.len();
    let failed = log
        .lines
        .iter()
        .filter(|l| l.row.outcome == Outcome::Error)
        .count();
    let remaining = points.saturating_sub(finished);
    let mean =
        (finished > 0).then(|| log.lines.iter().map(|l| l.wall_s).sum::<f64>() / finished as f64);
    Ok(Some(ShardStatus {
        dir: dir.to_path_buf(),
        shard: out.shard,
        points_total: out.points_total,
        points,
        finished,
        failed,
        remaining,
        mean_point_s: mean,
        eta_s: mean.map(|m| m * remaining as f64 / log.header.jobs.max(1) as f64),
        torn: log.torn,
    }))
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::{FORMAT, LogHeader, ROWS_FILE, RowLog, changed, read_log, status};
    use crate::sweep::{Outcome, SweepError, SweepOutput, SweepRow};

    fn header() -> LogHeader {
        LogHeader {
            format: FORMAT.into(),
            sweep_file_hash: "f1".into(),
            jobs: 2,
            output: SweepOutput {
                sweep_hash: "abc".into(),
                version: "0.1.0".into(),
                sweep_file: None,
                scenario_file: "s.toml".into(),
                scenario_hash: "def".into(),
                metric: "m".into(),
                duration: Some(0.3),
                keys: Vec::new(),
                grid: Vec::new(),
                random_keys: Vec::new(),
                metric_keys: Vec::new(),
                shard: [1, 2],
                points_total: 8,
                rows: Vec::new(),
            },
        }
    }

    fn row(point: usize, outcome: Outcome) -> SweepRow {
        SweepRow {
            point,
            values: Default::default(),
            outcome,
            complete: outcome == Outcome::Complete,
            stop_reason: None,
            metrics: None,
        }
    }

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ft-rowlog-{name}-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        std::fs::create_dir_all(&dir).expect("scratch dir");
        dir
    }

    /// Three rows logged, the file cut in the middle of the third: the reader keeps the two
    /// complete rows, flags the torn tail, and an append continues after the second row.
    #[test]
    fn a_torn_last_line_is_dropped_and_an_append_replaces_it() {
        let dir = scratch("torn");
        let mut log = RowLog::create(&dir, &header()).expect("create");
        for p in [0, 2, 4] {
            log.push(&row(p, Outcome::Complete), 1.5).expect("push");
        }
        drop(log);
        let path = dir.join(ROWS_FILE);
        let full = std::fs::read(&path).expect("read");
        let cut = full.len() - 20;
        std::fs::write(&path, &full[..cut]).expect("truncate");
        let read = read_log(&dir).expect("reads").expect("a log");
        assert!(read.torn);
        let points: Vec<usize> = read.lines.iter().map(|l| l.row.point).collect();
        assert_eq!(points, [0, 2]);
        assert_eq!(read.header, header());
        let mut log = RowLog::append(&dir, read.valid_len).expect("append");
        log.push(&row(4, Outcome::Error), 1.0).expect("push");
        let again = read_log(&dir).expect("reads").expect("a log");
        assert!(!again.torn);
        let rows: Vec<SweepRow> = again.lines.iter().map(|l| l.row.clone()).collect();
        assert_eq!(
            rows,
            [
                row(0, Outcome::Complete),
                row(2, Outcome::Complete),
                row(4, Outcome::Error)
            ]
        );
        let s = status(&dir).expect("status").expect("a log");
        assert_eq!((s.points, s.finished, s.failed, s.remaining), (4, 3, 1, 1));
        // 1 remaining point at the mean of 1.5, 1.5, 1.0 s on 2 jobs.
        assert!((s.eta_s.expect("eta") - 4.0 / 3.0 / 2.0).abs() < 1e-12);
        std::fs::remove_dir_all(&dir).ok();
    }

    /// A complete line that does not parse is corruption: an error naming the line, never a
    /// row read wrong or skipped. A torn header (nothing finished) is no log.
    #[test]
    fn a_corrupt_complete_line_is_an_error_and_a_torn_header_no_log() {
        let dir = scratch("corrupt");
        let mut log = RowLog::create(&dir, &header()).expect("create");
        log.push(&row(0, Outcome::Complete), 1.0).expect("push");
        drop(log);
        let path = dir.join(ROWS_FILE);
        let mut text = std::fs::read_to_string(&path).expect("read");
        text.push_str("{\"wall_s\": 1.0, \"row\": {\"point\": 2}}\n");
        std::fs::write(&path, &text).expect("write");
        match read_log(&dir) {
            Err(SweepError::Output { message, .. }) => assert!(message.contains("line 3")),
            other => panic!("{other:?}"),
        }
        let header_line = text.lines().next().expect("header");
        std::fs::write(&path, &header_line[..header_line.len() / 2]).expect("write");
        assert!(read_log(&dir).expect("reads").is_none());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_changed_identity_is_named() {
        let h = header();
        assert_eq!(changed(&h, &h.clone()), None);
        let mut other = h.clone();
        other.sweep_file_hash = "f2".into();
        other.output.sweep_hash = "xyz".into();
        let what = changed(&h, &other).expect("differs");
        assert!(what.starts_with("the sweep file changed"), "{what}");
        let mut other = h.clone();
        other.output.scenario_hash = "ghi".into();
        let what = changed(&h, &other).expect("differs");
        assert!(what.contains("base scenario s.toml changed"), "{what}");
        let mut other = h.clone();
        other.output.version = "0.2.0".into();
        let what = changed(&h, &other).expect("differs");
        assert!(
            what.contains("version changed (was 0.1.0, now 0.2.0)"),
            "{what}"
        );
        let mut other = h.clone();
        other.output.shard = [2, 2];
        let what = changed(&h, &other).expect("differs");
        assert!(
            what.contains("--shard changed (was 1/2, now 2/2)"),
            "{what}"
        );
    }
}
