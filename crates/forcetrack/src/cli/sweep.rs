//! `forcetrack sweep`: a parameter sweep over a scenario, and `sweep merge` of its shards.
//! The logic is the library's (`forcetrack::sweep`); this is the command line around it.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use forcetrack::sweep::{self, OpenMode, ShardStatus, Sweep, SweepOutput};
use indicatif::ProgressBar;

use super::num;

/// Options of `forcetrack sweep`.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct Args {
    #[command(subcommand)]
    command: Option<Command>,
    /// The sweep file (TOML): `scenario`, `metric`, `[grid]` and/or `[random]`; see
    /// docs/sweeps.md.
    #[arg(required = true)]
    sweep: Option<PathBuf>,
    /// Print sweep.json to stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// Output folder: sweep.csv, sweep.json and, over two grid keys, heatmap.png/svg
    /// [default: out/sweeps/<sweep file name>, or .../shard_<I>_of_<N> with --shard].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run only shard I of N (1-based): points I-1, I-1+N, I-1+2N, … of the fixed point
    /// order (a Slurm array task: --shard $((SLURM_ARRAY_TASK_ID+1))/$SLURM_ARRAY_TASK_COUNT).
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// Simulate only the first SECONDS of every point's scenario.
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Points run at once [default: the number of cores].
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// No progress bar even on a terminal.
    #[arg(long)]
    quiet: bool,
    /// Continue the sweep in --out: skip the points whose rows OUT/rows.jsonl holds, run the
    /// rest. Refused, naming what changed, when the sweep file, the base scenario, the
    /// forcetrack version, --duration or --shard differ from the logged run's.
    #[arg(long, conflicts_with = "overwrite")]
    resume: bool,
    /// Write into an --out that holds another sweep's output (refused otherwise).
    #[arg(long)]
    overwrite: bool,
    /// Stop a point that runs longer than SECONDS: its row says `timeout` (outcome error)
    /// and the sweep goes on. A point that crashes (panics) is likewise a `crashed` row.
    #[arg(long, value_name = "SECONDS")]
    point_timeout: Option<f64>,
    /// Allow a sweep of more than 1,000,000 points (up to 10,000,000).
    #[arg(long)]
    allow_large: bool,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// Joins the outputs of a sweep's shards (each DIR/sweep.json) into the whole sweep's
    /// sweep.csv, sweep.json and heatmap, rows in point order. Refuses shards of different
    /// sweeps, and names points held twice or by no shard.
    Merge(MergeArgs),
    /// Where running or stopped sweep outputs stand, from their rows.jsonl (safe while the
    /// sweep runs): per shard, points finished, failed (outcome error), remaining and an ETA
    /// from the finished points' wall times. DIR is a shard output or a folder of them.
    Status(StatusArgs),
}

/// Options of `forcetrack sweep status`.
#[derive(Debug, clap::Args)]
struct StatusArgs {
    /// Shard output folders, or folders holding them (e.g. results/).
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Print the status as JSON.
    #[arg(long)]
    json: bool,
}

/// Options of `forcetrack sweep merge`.
#[derive(Debug, clap::Args)]
struct MergeArgs {
    /// The shard output folders.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Output folder [default: merged/, beside the first DIR].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the merged sweep.json to stdout instead of the table.
    #[arg(long)]
    json: bool,
}

fn progress_bar(points: usize, quiet: bool) -> Option<ProgressBar> {
    super::progress_bar("sweep", points as u64, "{pos}/{len} points", quiet)
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    match args.command {
        Some(Command::Merge(m)) => return merge(m),
        Some(Command::Status(s)) => return status(s),
        None => {}
    }
    let Some(file) = args.sweep else {
        bail!("name a sweep file (or `forcetrack sweep merge DIR...`)");
    };
    let limit = if args.allow_large {
        sweep::MAX_POINTS
    } else {
        sweep::LARGE_POINTS
    };
    let sweep = Sweep::load_limited(&file, limit)
        .and_then(|s| s.with_duration(args.duration))
        .with_context(|| format!("sweep {}", file.display()))?;
    let (index, count) = match &args.shard {
        Some(s) => sweep::parse_shard(s)?,
        None => (1, 1),
    };
    let out = args.out.unwrap_or_else(|| {
        let stem = file
            .file_stem()
            .map_or_else(|| "sweep".into(), |s| s.to_string_lossy().into_owned());
        let base = PathBuf::from("out").join("sweeps").join(stem);
        if count > 1 {
            base.join(format!("shard_{index}_of_{count}"))
        } else {
            base
        }
    });
    let jobs = args.jobs.unwrap_or_else(sweep::default_jobs);
    if jobs == 0 {
        bail!("--jobs 0: run at least one point at a time");
    }
    let timeout = match args.point_timeout {
        Some(t) if t.is_finite() && t > 0.0 => Some(std::time::Duration::from_secs_f64(t)),
        Some(t) => bail!("--point-timeout {t}: must be a positive number of seconds"),
        None => None,
    };
    let mode = if args.resume {
        OpenMode::Resume
    } else if args.overwrite {
        OpenMode::Overwrite
    } else {
        OpenMode::Fresh
    };
    // Sized to the shard until the log says how many points are left (a resume).
    let bar = progress_bar(sweep.shard(index, count)?.len(), args.quiet);
    // Ctrl-C (or SIGTERM): the points that finished are written, the rest skipped.
    super::catch_interrupts();
    let options = sweep::DirOptions {
        jobs,
        mode,
        point_timeout: timeout,
    };
    let done = sweep::run_in_dir(
        &sweep,
        (index, count),
        &out,
        &options,
        &|done, todo| {
            if let Some(b) = &bar {
                b.set_length(todo as u64);
                b.set_position(done as u64);
            }
        },
        &super::interrupted,
    )?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if !done.complete() {
        bail!(
            "interrupted: {} of {} points finished; their rows are in {} (`forcetrack sweep merge` names the missing points)",
            done.output.rows.len(),
            done.points,
            out.display()
        );
    }
    let (output, files) = (done.output, done.files);
    present(&output, &out, &files, args.json)
}

fn merge(args: MergeArgs) -> Result<()> {
    let output = sweep::merge_dirs(&args.dirs)?;
    let out = args.out.unwrap_or_else(|| {
        args.dirs
            .first()
            .and_then(|d| d.parent())
            .unwrap_or(Path::new("."))
            .join("merged")
    });
    let files = output
        .write(&out)
        .with_context(|| format!("writing the merged sweep into {}", out.display()))?;
    present(&output, &out, &files, args.json)
}

/// The shard outputs under `dir`: itself when it has a row log, else its sub-folders that
/// have one, sorted.
fn shard_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    if dir.join(sweep::ROWS_FILE).is_file() {
        return Ok(vec![dir.to_path_buf()]);
    }
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join(sweep::ROWS_FILE).is_file())
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        bail!(
            "{}: no sweep output here ({} in it or in a sub-folder)",
            dir.display(),
            sweep::ROWS_FILE
        );
    }
    Ok(dirs)
}

fn status(args: StatusArgs) -> Result<()> {
    let mut all: Vec<ShardStatus> = Vec::new();
    for d in &args.dirs {
        for s in shard_dirs(d)? {
            all.extend(sweep::status(&s)?);
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&all)?);
        return Ok(());
    }
    let secs = |v: Option<f64>| v.map_or_else(|| "—".into(), |v| format!("{v:.1} s"));
    let rows: Vec<Vec<String>> = all
        .iter()
        .map(|s| {
            vec![
                s.dir.display().to_string(),
                format!("{}/{}", s.shard[0], s.shard[1]),
                format!("{}/{}", s.finished, s.points),
                s.failed.to_string(),
                s.remaining.to_string(),
                secs(s.mean_point_s),
                secs(s.eta_s),
            ]
        })
        .collect();
    let header = [
        "output",
        "shard",
        "finished",
        "failed",
        "remaining",
        "per point",
        "ETA",
    ];
    print!("{}", forcetrack::report::markdown_table(&header, &rows));
    let finished: usize = all.iter().map(|s| s.finished).sum();
    let failed: usize = all.iter().map(|s| s.failed).sum();
    let total = all.first().map_or(0, |s| s.points_total);
    println!(
        "{finished} of {total} points finished ({failed} failed), {} remaining over the {} shard outputs read",
        total.saturating_sub(finished),
        all.len()
    );
    Ok(())
}

fn present(output: &SweepOutput, out: &Path, files: &[String], json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(output)?);
        return Ok(());
    }
    let mut header: Vec<&str> = vec!["point"];
    header.extend(output.keys.iter().map(String::as_str));
    header.extend([output.metric.as_str(), "outcome"]);
    let cell = |v: Option<&serde_json::Value>| match v {
        Some(serde_json::Value::Number(n)) => n.as_f64().map_or_else(|| n.to_string(), num),
        Some(serde_json::Value::String(s)) => s.clone(),
        Some(serde_json::Value::Null) | None => "—".into(),
        Some(other) => other.to_string(),
    };
    let rows: Vec<Vec<String>> = output
        .sorted_by_metric()
        .into_iter()
        .map(|r| {
            let mut cells = vec![r.point.to_string()];
            cells.extend(output.keys.iter().map(|k| cell(r.values.get(k))));
            cells.push(r.metric(&output.metric).map_or_else(|| "—".into(), num));
            cells.push(match &r.stop_reason {
                Some(why) if r.outcome != sweep::Outcome::Complete => {
                    let short: String = why.chars().take(60).collect();
                    if short.len() < why.len() {
                        format!("{}: {short}…", r.outcome.name())
                    } else {
                        format!("{}: {short}", r.outcome.name())
                    }
                }
                _ => r.outcome.name().to_string(),
            });
            cells
        })
        .collect();
    print!("{}", forcetrack::report::markdown_table(&header, &rows));
    let count = |o: sweep::Outcome| output.rows.iter().filter(|r| r.outcome == o).count();
    println!(
        "{} of {} points (shard {}/{}), sorted by {}: {} complete, {} stopped, {} unstable, {} refused, {} error",
        output.rows.len(),
        output.points_total,
        output.shard[0],
        output.shard[1],
        output.metric,
        count(sweep::Outcome::Complete),
        count(sweep::Outcome::Stopped),
        count(sweep::Outcome::Unstable),
        count(sweep::Outcome::Refused),
        count(sweep::Outcome::Error),
    );
    println!("outputs: {}/{{{}}}", out.display(), files.join(", "));
    Ok(())
}
