//! Parameter sweeps: the point order, shards and their merge, bad keys, unstable points, the
//! random sample, and the `forcetrack sweep` command. Runs are cut to 0.3 s (the first hold of
//! fig10: contact and the force build-up, no motion), enough to tell points apart.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use forcetrack::sweep::{self, Outcome, Sweep, SweepError, SweepOutput, SweepRow};

use crate::{forcetrack as bin, temp_dir};

const FIG10: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenarios/fig10.toml");

/// Writes a sweep file over fig10 into `dir` with the given body (after `scenario`).
fn sweep_file(dir: &Path, name: &str, body: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, format!("scenario = {FIG10:?}\n{body}")).expect("write sweep file");
    path
}

/// A 2 x 2 grid, keys deliberately not in alphabetical order (the order is the file's).
const GRID_2X2: &str = r#"metric = "peak_force_n"
[grid]
"task.desired_force" = [20.0, 50.0]
"controller.kf" = [500.0, 1000.0]
"#;

fn load(path: &Path) -> Sweep {
    Sweep::load(path)
        .and_then(|s| s.with_duration(Some(0.3)))
        .unwrap_or_else(|e| panic!("sweep loads: {e}"))
}

fn run_all(s: &Sweep, points: &[sweep::Point]) -> Vec<SweepRow> {
    sweep::run(s, points, 2, &|_| {}).unwrap_or_else(|e| panic!("sweep runs: {e}"))
}

fn value(row: &SweepRow, key: &str) -> f64 {
    row.values[key].as_f64().expect("a number")
}

#[test]
fn grid_gives_one_row_per_point_in_the_documented_order() {
    let dir = temp_dir("sweep-order");
    let s = load(&sweep_file(&dir, "grid.toml", GRID_2X2));
    assert_eq!(s.keys(), ["task.desired_force", "controller.kf"]);
    let expected = [(20.0, 500.0), (20.0, 1000.0), (50.0, 500.0), (50.0, 1000.0)];
    assert_eq!(s.points().len(), 4);
    for (p, (fd, kf)) in s.points().iter().zip(expected) {
        assert_eq!(p.values[0].0, "task.desired_force");
        assert_eq!(p.values[0].1.as_float(), Some(fd));
        assert_eq!(p.values[1].1.as_float(), Some(kf));
        // The point's scenario text carries the values and loads as the base file would.
        let text = s.scenario_text(p).expect("text");
        let loaded = forcetrack::sim::scenario::Scenario::load_str(&text, s.scenario_path())
            .expect("the point's text loads");
        assert_eq!(loaded.scenario().task.desired_force, fd);
        assert_eq!(loaded.scenario().controller.kf, kf);
        assert_eq!(loaded.scenario().duration, 0.3);
    }
    let rows = run_all(&s, s.points());
    assert_eq!(rows.len(), 4);
    for (i, (r, (fd, kf))) in rows.iter().zip(expected).enumerate() {
        assert_eq!(r.point, i);
        assert_eq!(value(r, "task.desired_force"), fd);
        assert_eq!(value(r, "controller.kf"), kf);
        assert_eq!(r.outcome, Outcome::Complete, "{r:?}");
        assert!(r.complete && r.stop_reason.is_none());
        let m = r.metrics.as_ref().expect("metrics");
        assert!(
            !m.contains_key("wall_time_s"),
            "no wall-clock time in a row"
        );
        assert_eq!(m["physics_steps"], 300);
    }
    // The overrides took effect: 0.3 s into the hold, the force heads for f_d.
    let peak = |i: usize| rows[i].metric("peak_force_n").expect("peak");
    assert!(
        peak(2) > peak(0) + 5.0,
        "f_d 50 vs 20: {} vs {}",
        peak(2),
        peak(0)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn shards_union_is_the_full_run_and_merge_rebuilds_its_files() {
    let dir = temp_dir("sweep-shards");
    let s = load(&sweep_file(&dir, "grid.toml", GRID_2X2));
    let full = run_all(&s, s.points());
    let one = s.shard(1, 2).expect("shard 1/2");
    let two = s.shard(2, 2).expect("shard 2/2");
    assert_eq!(one.iter().map(|p| p.index).collect::<Vec<_>>(), [0, 2]);
    assert_eq!(two.iter().map(|p| p.index).collect::<Vec<_>>(), [1, 3]);
    let (r1, r2) = (run_all(&s, &one), run_all(&s, &two));
    assert_eq!((r1.len(), r2.len()), (2, 2));
    let mut union: Vec<SweepRow> = r1.iter().chain(&r2).cloned().collect();
    union.sort_by_key(|r| r.point);
    // Bit-identical: the rows compare every metric exactly.
    assert_eq!(union, full);

    let whole = SweepOutput::new(&s, (1, 1), full.clone());
    whole.write(&dir.join("whole")).expect("write whole");
    SweepOutput::new(&s, (1, 2), r1)
        .write(&dir.join("shard_0"))
        .expect("write shard 1");
    SweepOutput::new(&s, (2, 2), r2)
        .write(&dir.join("shard_1"))
        .expect("write shard 2");
    let merged = sweep::merge_dirs(&[dir.join("shard_1"), dir.join("shard_0")]).expect("merge");
    assert_eq!(merged.rows, full);
    assert_eq!(merged, whole);
    merged.write(&dir.join("merged")).expect("write merged");
    for f in ["sweep.csv", "sweep.json"] {
        let a = std::fs::read_to_string(dir.join("whole").join(f)).expect("whole file");
        let b = std::fs::read_to_string(dir.join("merged").join(f)).expect("merged file");
        assert_eq!(a, b, "{f}: merged equals the unsharded run");
    }
    assert!(dir.join("merged/heatmap.png").is_file());
    assert!(dir.join("merged/heatmap.svg").is_file());
    // A shard alone draws no heatmap (half its cells would be missing).
    assert!(!dir.join("shard_0/heatmap.png").exists());
    let csv = std::fs::read_to_string(dir.join("whole/sweep.csv")).expect("csv");
    let header = csv.lines().next().expect("header");
    assert!(
        header.starts_with("point,task.desired_force,controller.kf,outcome,complete,stop_reason,"),
        "{header}"
    );
    assert_eq!(csv.lines().count(), 5);

    // Refusals: a shard twice, a shard missing, a shard of another sweep.
    match sweep::merge_dirs(&[dir.join("shard_0"), dir.join("shard_0")]) {
        Err(SweepError::DuplicatePoint { point: 0, .. }) => {}
        other => panic!("expected a duplicate point 0, got {other:?}"),
    }
    match sweep::merge_dirs(&[dir.join("shard_0")]) {
        Err(e @ SweepError::MissingPoints { count: 2, .. }) => {
            assert!(
                e.to_string().contains("1, 3"),
                "names the missing points: {e}"
            );
        }
        other => panic!("expected missing points 1, 3, got {other:?}"),
    }
    let other = Sweep::load(&sweep_file(&dir, "grid.toml", GRID_2X2))
        .and_then(|s| s.with_duration(Some(0.2)))
        .expect("the same sweep cut to 0.2 s");
    assert_ne!(other.hash(), s.hash(), "the duration is part of the sweep");
    let p = other.shard(2, 2).expect("shard");
    SweepOutput::new(&other, (2, 2), run_all(&other, &p))
        .write(&dir.join("other_1"))
        .expect("write other");
    match sweep::merge_dirs(&[dir.join("shard_0"), dir.join("other_1")]) {
        Err(e @ SweepError::DifferentSweeps { .. }) => {
            assert!(e.to_string().contains("other_1"), "names the folder: {e}");
        }
        other => panic!("expected different sweeps, got {other:?}"),
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn unknown_keys_and_wrong_types_are_errors_naming_the_key() {
    let dir = temp_dir("sweep-keys");
    for (body, key, hint) in [
        (
            "[grid]\n\"controller.kff\" = [1.0]\n",
            "controller.kff",
            "kff",
        ),
        (
            "[grid]\n\"controller.kf\" = [\"fast\"]\n",
            "controller.kf",
            "string",
        ),
        (
            "[grid]\n\"controller.kf\" = [1000.0, true]\n",
            "controller.kf",
            "bool",
        ),
        (
            "[grid]\n\"controller.kf.x\" = [1.0]\n",
            "controller.kf.x",
            "not a table",
        ),
        (
            "[random]\nsamples = 2\n\"task.desired_force\" = { choice = [20.0, \"x\"] }\n",
            "task.desired_force",
            "string",
        ),
    ] {
        let path = sweep_file(&dir, "bad.toml", body);
        match Sweep::load(&path) {
            Err(e @ SweepError::BadValue { .. }) => {
                let msg = e.to_string();
                assert!(
                    msg.contains(&format!("`{key}`")) && msg.contains(hint),
                    "names the key `{key}` and says why ({hint}): {msg}"
                );
            }
            other => panic!("{body}: expected a bad value, got {other:?}"),
        }
    }
    // A key the base file leaves out but the format knows is fine (a table is created).
    let ok = sweep_file(
        &dir,
        "ok.toml",
        "[grid]\n\"wall.stiffness.initial\" = [5e3, 2e4]\n\"controller.eta\" = [0.05]\n",
    );
    let s = Sweep::load(&ok).expect("valid keys absent from fig10");
    let l = s.load_point(&s.points()[0]).expect("loads");
    assert_eq!(l.stiffness().initial, 5e3);
    // Sweep file mistakes name the file and the key.
    for (body, key) in [
        (
            "metrik = \"x\"\n[grid]\n\"controller.kf\" = [1.0]\n",
            "metrik",
        ),
        ("[grid]\n\"controller.kf\" = []\n", "grid.\"controller.kf\""),
        (
            "[random]\nsamples = 2\n\"controller.kf\" = { gauss = [1.0, 2.0] }\n",
            "random.\"controller.kf\"",
        ),
        (
            "[random]\nsamples = 0\n\"controller.kf\" = { uniform = [1.0, 2.0] }\n",
            "random.samples",
        ),
    ] {
        let path = sweep_file(&dir, "bad2.toml", body);
        let e = Sweep::load(&path).expect_err(body);
        let msg = e.to_string();
        assert!(
            msg.contains("bad2.toml") && msg.contains(key),
            "names the file and `{key}`: {msg}"
        );
    }
    let e = Sweep::load(&sweep_file(
        &dir,
        "metric.toml",
        "metric = \"max_error\"\n[grid]\n\"controller.kf\" = [1.0]\n",
    ))
    .expect_err("unknown metric");
    assert!(e.to_string().contains("max_error") && e.to_string().contains("peak_force_n"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_unstable_point_is_a_row_with_the_reason() {
    let dir = temp_dir("sweep-unstable");
    // The paper's law as written is unstable when sampled at 2 ms (DESIGN §1): the check
    // refuses it, as `forcetrack run` does; the sweep goes on.
    let s = load(&sweep_file(
        &dir,
        "unstable.toml",
        "metric = \"peak_force_n\"\n[grid]\n\"controller.realization\" = [\"literal\", \"wall-velocity-feedforward\"]\n",
    ));
    let rows = run_all(&s, s.points());
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0].outcome, Outcome::Unstable);
    assert!(!rows[0].complete && rows[0].metrics.is_none());
    let why = rows[0].stop_reason.as_deref().expect("a reason");
    assert!(
        why.starts_with("unstable: the stability check rejects") && why.contains("spectral radius"),
        "{why}"
    );
    assert_eq!(rows[1].outcome, Outcome::Complete);
    // In the table it sorts last (no value).
    let out = SweepOutput::new(&s, (1, 1), rows);
    assert_eq!(out.sorted_by_metric()[1].point, 0);
    let csv = out.to_csv();
    assert!(
        csv.lines()
            .nth(1)
            .expect("row")
            .contains(",unstable,false,"),
        "{csv}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_random_sample_is_deterministic_for_a_seed_and_crosses_the_grid() {
    let dir = temp_dir("sweep-random");
    let body = |seed: u64| {
        format!(
            "[grid]\n\"controller.kf\" = [500.0, 1000.0]\n[random]\nsamples = 3\nseed = {seed}\n\"wall.stiffness.initial\" = {{ log_uniform = [5e3, 5e4] }}\n\"task.desired_force\" = {{ uniform = [20.0, 60.0] }}\n\"controller.kv\" = {{ choice = [20.0, 26.0] }}\n"
        )
    };
    let a = Sweep::load(&sweep_file(&dir, "a.toml", &body(1))).expect("a");
    let b = Sweep::load(&sweep_file(&dir, "b.toml", &body(1))).expect("b");
    let c = Sweep::load(&sweep_file(&dir, "c.toml", &body(2))).expect("c");
    assert_eq!(a.points(), b.points(), "same seed, same points");
    assert_eq!(a.hash(), b.hash());
    assert_ne!(a.points(), c.points(), "another seed, other points");
    assert_ne!(a.hash(), c.hash());
    // Grid outer, the same three samples inside every grid cell.
    assert_eq!(a.points().len(), 6);
    for (i, p) in a.points().iter().enumerate() {
        assert_eq!(p.index, i);
        assert_eq!(
            p.values[0].1.as_float(),
            Some(if i < 3 { 500.0 } else { 1000.0 })
        );
        assert_eq!(p.values[1..], a.points()[i % 3].values[1..]);
        let k = p.values[1].1.as_float().expect("float");
        let f = p.values[2].1.as_float().expect("float");
        let kv = p.values[3].1.as_float().expect("float");
        assert!((5e3..=5e4).contains(&k), "{k}");
        assert!((20.0..=60.0).contains(&f), "{f}");
        assert!(kv == 20.0 || kv == 26.0, "{kv}");
    }
    let samples: Vec<f64> = a.points()[..3]
        .iter()
        .map(|p| p.values[1].1.as_float().expect("float"))
        .collect();
    assert!(
        samples[0] != samples[1] && samples[1] != samples[2],
        "{samples:?}"
    );
    // No heatmap without a full two-key grid.
    assert!(!SweepOutput::new(&a, (1, 1), Vec::new()).has_heatmap());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bundled_example_sweep_is_valid() {
    let s = Sweep::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/sweeps/fig10_gains.toml"
    )))
    .expect("the bundled sweep loads");
    assert_eq!(s.points().len(), 4);
    assert_eq!(s.keys(), ["controller.kf", "task.desired_force"]);
    assert_eq!(s.metric(), "max_force_error_motion_n");
    sweep::run(&s, &s.points()[..0], 1, &|_| {}).expect("validates");
    s.validate(s.points()).expect("every point loads");
    let soak = Sweep::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/sweeps/soak_gains_4x4.toml"
    )))
    .expect("the bundled 16-point sweep loads");
    assert_eq!(soak.points().len(), 16);
}

#[test]
fn sweep_command_writes_the_table_and_merges_shards() {
    let dir = temp_dir("sweep-cli");
    let file = sweep_file(&dir, "grid.toml", GRID_2X2);
    let f = file.to_str().expect("utf-8 path");
    let out = |name: &str| dir.join(name).to_str().expect("utf-8").to_string();
    let (ok, stdout, err) = bin(&[
        "sweep",
        f,
        "--duration",
        "0.3",
        "--jobs",
        "2",
        "--json",
        "--out",
        &out("whole"),
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("JSON");
    assert_eq!(v["points_total"], 4);
    assert_eq!(v["shard"], serde_json::json!([1, 1]));
    assert_eq!(v["rows"].as_array().expect("rows").len(), 4);
    assert!(dir.join("whole/heatmap.png").is_file());
    for i in 1..=2 {
        let (ok, stdout, err) = bin(&[
            "sweep",
            f,
            "--duration",
            "0.3",
            "--shard",
            &format!("{i}/2"),
            "--out",
            &out(&format!("shard_{}", i - 1)),
        ]);
        assert!(ok, "{err}");
        assert!(stdout.contains("2 of 4 points"), "{stdout}");
    }
    let (ok, stdout, err) = bin(&[
        "sweep",
        "merge",
        &out("shard_0"),
        &out("shard_1"),
        "--out",
        &out("merged"),
    ]);
    assert!(ok, "{err}");
    assert!(stdout.contains("4 of 4 points"), "{stdout}");
    // The table is sorted by the metric: f_d = 20 N (smaller peaks) first.
    let first_row = stdout.lines().nth(2).expect("a row");
    assert!(first_row.contains("| 20 "), "{stdout}");
    let a = std::fs::read_to_string(dir.join("whole/sweep.csv")).expect("csv");
    let b = std::fs::read_to_string(dir.join("merged/sweep.csv")).expect("csv");
    assert_eq!(a, b);
    // A bad key fails before anything runs, naming the key.
    let bad = sweep_file(&dir, "bad.toml", "[grid]\n\"controller.kff\" = [1.0]\n");
    let (ok, _, err) = bin(&["sweep", bad.to_str().expect("utf-8"), "--out", &out("bad")]);
    assert!(!ok && err.contains("controller.kff"), "{err}");
    assert!(!dir.join("bad").exists(), "nothing written");
    std::fs::remove_dir_all(&dir).ok();
}

/// A cancelled sweep (Ctrl-C in the CLI) keeps the rows of the points that finished, each
/// equal to the full run's, in point order; merge then names the missing points.
#[test]
fn a_cancelled_sweep_keeps_the_finished_rows() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let dir = temp_dir("sweep-cancel");
    let s = load(&sweep_file(&dir, "grid.toml", GRID_2X2));
    let full = run_all(&s, s.points());
    let done = AtomicUsize::new(0);
    // One job, cancelled once two points have finished.
    let rows = sweep::run_until(
        &s,
        s.points(),
        1,
        &|n| done.store(n, Ordering::Relaxed),
        &|| done.load(Ordering::Relaxed) >= 2,
    )
    .expect("runs");
    assert_eq!(rows.len(), 2);
    assert_eq!(rows, full[..2]);
    let out = dir.join("partial");
    SweepOutput::new(&s, (1, 1), rows)
        .write(&out)
        .expect("write");
    let err = sweep::merge_dirs(&[out]).expect_err("points 2 and 3 are missing");
    assert!(err.to_string().contains("2, 3"), "{err}");
}

/// A 4 x 4 grid, long enough per point that a kill lands mid-sweep.
const GRID_4X4: &str = r#"metric = "peak_force_n"
[grid]
"task.desired_force" = [20.0, 30.0, 40.0, 50.0]
"controller.kf" = [500.0, 750.0, 1000.0, 1250.0]
"#;

fn sweep_args<'a>(file: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    sweep_args_for("2", file, out, extra)
}

/// [`sweep_args`] with `--duration` `duration`.
fn sweep_args_for<'a>(
    duration: &'a str,
    file: &'a str,
    out: &'a str,
    extra: &[&'a str],
) -> Vec<&'a str> {
    let mut a = vec![
        "sweep",
        file,
        "--duration",
        duration,
        "--jobs",
        "1",
        "--quiet",
        "--out",
        out,
    ];
    a.extend_from_slice(extra);
    a
}

/// The kill test's runs: the whole 10 s of fig10, ~0.1 s a point here, so that the 16
/// points outlast the start-up (validating every point, ~0.07 s) many times over.
const KILL_DURATION: &str = "10";

/// Runs (or resumes) the sweep in `out` and SIGKILLs it `after` its start (or lets it finish
/// first); returns the rows the log held just before the kill and the rows it holds after.
fn run_and_kill(file: &str, out: &Path, after: Duration) -> (Vec<SweepRow>, Vec<SweepRow>) {
    let o = out.to_str().expect("utf-8");
    let logged = || -> Vec<SweepRow> {
        sweep::read_log(out)
            .expect("the log reads, whatever instant the kill hit")
            .map_or_else(Vec::new, |l| l.lines.into_iter().map(|l| l.row).collect())
    };
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_forcetrack"))
        .args(sweep_args_for(KILL_DURATION, file, o, &["--resume"]))
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    let start = Instant::now();
    while start.elapsed() < after && child.try_wait().expect("wait").is_none() {
        std::thread::sleep(Duration::from_micros(200));
    }
    let before = logged();
    child.kill().ok();
    child.wait().expect("reaped");
    (before, logged())
}

/// SplitMix64: the kill instants' seeded stream.
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// SIGKILL a 16-point sweep at 10 random instants of its run, resuming after each:
/// every row the log held before a kill is still there after it, and every logged row is the
/// uninterrupted run's row of its point; a torn tail is dropped; the final `--resume` ends
/// with sweep.json and sweep.csv identical byte for byte to the uninterrupted run's, and
/// merge accepts the resumed output.
///
/// The instants: 10 sorted uniform draws (seeded) T₁ < … < T₁₀ over the uninterrupted run's
/// wall time W. Run i is killed T_i − T_{i−1} after its start plus the start-up s that the
/// resume costs again (s: the wall time of the same sweep cut to 10 ms a point), so kill i
/// lands at about T_i of the sweep's own timeline: before the first row, between rows, in
/// the middle of an fsync, wherever the draw falls.
#[test]
fn a_killed_sweep_resumes_to_the_uninterrupted_rows() {
    let dir = temp_dir("sweep-kill");
    let file = sweep_file(&dir, "grid.toml", GRID_4X4);
    let f = file.to_str().expect("utf-8");
    let timed = |duration: &str, out: &Path| {
        let started = Instant::now();
        let o = out.to_str().expect("utf-8");
        let (ok, _, err) = bin(&sweep_args_for(duration, f, o, &[]));
        assert!(ok, "{err}");
        started.elapsed()
    };
    let startup = timed("0.01", &dir.join("startup"));
    let whole = dir.join("whole");
    let wall = timed(KILL_DURATION, &whole);
    let expected = SweepOutput::read(&whole).expect("whole output");
    let cut = dir.join("cut");
    let mut state = 0x5eed_u64;
    let mut instants: Vec<f64> = (0..10)
        .map(|_| (splitmix64(&mut state) >> 11) as f64 / (1u64 << 53) as f64)
        .collect();
    instants.sort_by(f64::total_cmp);
    let mut killed_with = Vec::new();
    let mut previous = 0.0;
    for t in instants {
        let after = startup + wall.mul_f64(t - previous);
        previous = t;
        let (before, after) = run_and_kill(f, &cut, after);
        for row in &before {
            assert!(
                after.contains(row),
                "the row of point {} was lost in the kill",
                row.point
            );
        }
        for row in &after {
            assert_eq!(
                *row, expected.rows[row.point],
                "logged row of {}",
                row.point
            );
        }
        killed_with.push(after.len());
    }
    eprintln!(
        "startup {startup:?}, whole run {wall:?}; rows on disk after each of the 10 kills: {killed_with:?}"
    );
    let logged = *killed_with.last().expect("ten kills");
    assert!(
        logged > 0,
        "no row reached the disk in 10 kills: {killed_with:?}"
    );
    // Tear the last line too, as a kill mid-write would.
    let log_path = cut.join(sweep::ROWS_FILE);
    let bytes = std::fs::read(&log_path).expect("log");
    std::fs::write(&log_path, &bytes[..bytes.len() - 7]).expect("tear");
    let log = sweep::read_log(&cut).expect("reads").expect("a log");
    assert!(log.torn);
    assert_eq!(log.lines.len(), logged - 1, "only the torn row is dropped");
    let c = cut.to_str().expect("utf-8");
    let (ok, _, err) = bin(&sweep_args_for(KILL_DURATION, f, c, &["--resume"]));
    assert!(ok, "{err}");
    for name in ["sweep.json", "sweep.csv"] {
        let a = std::fs::read(whole.join(name)).expect("whole");
        let b = std::fs::read(cut.join(name)).expect("resumed");
        assert!(a == b, "{name} differs after resume");
    }
    let merged = sweep::merge_dirs(std::slice::from_ref(&cut)).expect("a resumed output merges");
    assert_eq!(merged.rows, expected.rows);
    let (ok, stdout, err) = bin(&["sweep", "status", dir.to_str().expect("utf-8")]);
    assert!(ok, "{err}");
    assert!(stdout.contains("16/16"), "{stdout}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A resume into the output of a changed sweep file, base scenario or --duration is refused
/// before anything runs, naming what changed; a plain run into another sweep's folder too.
#[test]
fn resume_refuses_a_changed_sweep_naming_what_changed() {
    let dir = temp_dir("sweep-refuse");
    let walls = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/walls/burr.toml");
    let base = std::fs::read_to_string(FIG10)
        .expect("fig10")
        .replace("\"../walls/burr.toml\"", &format!("{walls:?}"));
    let scenario = dir.join("base.toml");
    std::fs::write(&scenario, &base).expect("write");
    let body = format!("scenario = {scenario:?}\n{GRID_2X2}");
    let file = dir.join("grid.toml");
    std::fs::write(&file, &body).expect("write");
    let f = file.to_str().expect("utf-8");
    let out = dir.join("out");
    let o = out.to_str().expect("utf-8");
    let (ok, _, err) = bin(&sweep_args(f, o, &[]));
    assert!(ok, "{err}");
    let before = std::fs::read(out.join(sweep::ROWS_FILE)).expect("log");
    let mut shorter = sweep_args(f, o, &["--resume"]);
    shorter[3] = "1";
    let (ok, _, err) = bin(&shorter);
    assert!(
        !ok && err.contains("--duration changed (was 2 s, now 1 s)"),
        "{err}"
    );
    std::fs::write(&file, format!("{body}# edited\n")).expect("edit");
    let (ok, _, err) = bin(&sweep_args(f, o, &["--resume"]));
    assert!(!ok && err.contains("the sweep file changed"), "{err}");
    let (ok, _, err) = bin(&sweep_args(f, o, &[]));
    assert!(
        !ok && err.contains("holds the output of another sweep"),
        "{err}"
    );
    std::fs::write(&file, &body).expect("restore");
    std::fs::write(&scenario, base.replace("[task]", "# edited\n[task]")).expect("edit");
    let (ok, _, err) = bin(&sweep_args(f, o, &["--resume"]));
    assert!(!ok && err.contains("the base scenario"), "{err}");
    assert_eq!(
        std::fs::read(out.join(sweep::ROWS_FILE)).expect("log"),
        before,
        "a refused resume leaves the log alone"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A grid past a million points is refused before anything is listed or run.
#[test]
fn a_grid_past_a_million_points_needs_allow_large() {
    let dir = temp_dir("sweep-large");
    let values: Vec<String> = (0..1001).map(|i| format!("{}.0", 500 + i)).collect();
    let body = format!(
        "[grid]\n\"controller.kf\" = [{}]\n\"task.desired_force\" = [{}]\n",
        values.join(", "),
        values[..1000].join(", ")
    );
    let file = sweep_file(&dir, "large.toml", &body);
    let out = dir.join("out");
    let e = Sweep::load_limited(&file, sweep::LARGE_POINTS).expect_err("too large");
    assert!(
        matches!(
            e,
            SweepError::TooLarge {
                points: 1_001_000,
                ..
            }
        ),
        "{e}"
    );
    let (ok, _, err) = bin(&sweep_args(
        file.to_str().expect("utf-8"),
        out.to_str().expect("utf-8"),
        &[],
    ));
    assert!(
        !ok && err.contains("1001000 points") && err.contains("--allow-large"),
        "{err}"
    );
    assert!(err.contains("large.toml"), "{err}");
    assert!(!out.exists(), "nothing written");
    std::fs::remove_dir_all(&dir).ok();
}

/// A point that runs past `--point-timeout` is a row saying so (outcome error), not a hole:
/// with a timeout far below one step's cost every point times out, and the sweep completes.
#[test]
fn a_point_past_its_timeout_is_a_row_saying_so() {
    let dir = temp_dir("sweep-timeout");
    let file = sweep_file(&dir, "grid.toml", GRID_2X2);
    let out = dir.join("out");
    let o = out.to_str().expect("utf-8");
    let (ok, _, err) = bin(&sweep_args(
        file.to_str().expect("utf-8"),
        o,
        &["--point-timeout", "1e-9"],
    ));
    assert!(ok, "{err}");
    let output = SweepOutput::read(&out).expect("output");
    assert_eq!(output.rows.len(), 4);
    for r in &output.rows {
        assert_eq!(r.outcome, Outcome::Error);
        assert!(r.metrics.is_none());
        let why = r.stop_reason.as_deref().unwrap_or("");
        assert!(
            why.starts_with("timeout: ran past --point-timeout"),
            "{why}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}
