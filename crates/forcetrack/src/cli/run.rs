//! `forcetrack run`, `reproduce`, `check` and `bench`: scenarios end to end.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use forcetrack::report::{self, Reference};
use forcetrack::sim::metrics::{Metrics, MetricsBuilder};
use forcetrack::sim::runner::{Row, RunStats, run_streaming};
use forcetrack::sim::scenario::{LoadedScenario, Scenario};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde_json::json;

use super::num;

/// Options of `forcetrack run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The scenario file (TOML).
    scenario: PathBuf,
    /// Output folder [default: out/<scenario name>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// No progress bar even on a terminal.
    #[arg(long)]
    quiet: bool,
    /// Simulate only the first SECONDS of the scenario.
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Write into the output folder even if it holds the outputs of another scenario.
    #[arg(long)]
    force: bool,
}

/// Options of `forcetrack reproduce`.
#[derive(Debug, clap::Args)]
pub struct ReproduceArgs {
    /// Output folder for the runs and report.md [default: out/reproduce].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Folder of the scenarios, all run [default: the paper's scenarios of the bundled
    /// assets/scenarios].
    #[arg(long)]
    scenarios: Option<PathBuf>,
    /// Print the array of summaries as JSON instead of the table.
    #[arg(long)]
    json: bool,
}

/// Options of `forcetrack check`.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The scenario file (TOML).
    scenario: PathBuf,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Options of `forcetrack bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// The scenario file [default: the bundled fig06].
    scenario: Option<PathBuf>,
    /// Every bundled scenario, one after the other.
    #[arg(long, conflicts_with = "scenario")]
    all: bool,
    /// Simulate only the first SECONDS of each scenario.
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Print JSON (an object, or a list with --all).
    #[arg(long)]
    json: bool,
    /// Also time the wgpu view: render FRAMES frames of the scenario's start.
    #[cfg(feature = "render")]
    #[arg(long, value_name = "FRAMES")]
    render: Option<u32>,
    /// Frame size for --render, WIDTHxHEIGHT.
    #[cfg(feature = "render")]
    #[arg(long, default_value = "1280x720")]
    size: String,
}

fn bundled(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(name)
}

/// Loads and checks a scenario; refuses gains the stability check rejects unless the scenario
/// expects instability.
fn prepare(path: &Path) -> Result<LoadedScenario> {
    prepare_with(path, None)
}

/// Loads a scenario, optionally cut to its first `duration` seconds (no stability check).
pub fn load_with(path: &Path, duration: Option<f64>) -> Result<LoadedScenario> {
    let mut loaded = Scenario::load(path)?;
    if let Some(d) = duration {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration {d}: must be a positive number of seconds");
        }
        loaded.scenario.duration = d.min(loaded.scenario.duration);
    }
    Ok(loaded)
}

/// [`prepare`], optionally cutting the scenario to its first `duration` seconds: the checks
/// of [`LoadedScenario::preflight`] (stability, first impact).
pub fn prepare_with(path: &Path, duration: Option<f64>) -> Result<LoadedScenario> {
    let loaded = load_with(path, duration)?;
    forcetrack::prepare::refuse_unsafe(&loaded, path)?;
    Ok(loaded)
}

/// Runs `loaded`, streaming its rows into `out` (`run.csv`, then `summary.json` and the
/// figures) and its metrics on line: memory stays bounded whatever the run's length. Returns
/// how it ended, its metrics, its 1-D reference and the decimated rows of its figure.
pub fn execute(
    loaded: &LoadedScenario,
    bar: Option<&ProgressBar>,
    out: &Path,
) -> Result<(RunStats, Metrics, Option<Reference>, Vec<Row>)> {
    let mut progress = |f: f64| {
        if let Some(b) = bar {
            b.set_position((f * 1000.0) as u64);
        }
    };
    let joints: Vec<String> = loaded
        .model
        .dof_names()
        .into_iter()
        .map(str::to_string)
        .collect();
    let mut writer = report::RunWriter::create(out, loaded, &joints)?;
    let mut builder = MetricsBuilder::new(loaded);
    let stats = run_streaming(loaded, &mut progress, &mut |o| {
        builder.push(o.row);
        writer
            .push(o.row)
            .map_err(|e| forcetrack::sim::SimError::Output(e.to_string()))?;
        if interrupted() {
            return Err(forcetrack::sim::SimError::Interrupted);
        }
        Ok(())
    })?;
    let metrics = builder.finish(&stats);
    let reference = report::reference(loaded);
    let plot = writer.finish(loaded, &metrics, reference.as_ref())?;
    Ok((stats, metrics, reference, plot))
}

static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether SIGINT or SIGTERM has arrived (after [`catch_interrupts`]).
pub fn interrupted() -> bool {
    INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed)
}

/// From now on SIGINT and SIGTERM end a streaming run cleanly (its outputs written, the
/// summary `complete: false, stop_reason: "interrupted"`) instead of killing the process.
pub fn catch_interrupts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // A handler that cannot be installed leaves the default behaviour: the last flushed
        // CSV prefix survives as run.csv.partial.
        let _ = ctrlc::set_handler(|| {
            INTERRUPTED.store(true, std::sync::atomic::Ordering::Relaxed);
        });
    });
}

/// Refuses to write into `out` when it holds outputs (a summary.json) of another scenario
/// file or text than `loaded`'s.
fn refuse_foreign_outputs(out: &Path, loaded: &LoadedScenario) -> Result<()> {
    let summary = out.join("summary.json");
    let Ok(text) = std::fs::read_to_string(&summary) else {
        return Ok(());
    };
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
    let same = v["scenario_hash"] == json!(loaded.hash)
        && v["scenario_file"] == json!(loaded.path.display().to_string());
    if !same {
        bail!(
            "{} holds the outputs of another scenario ({}, hash {}); pass --force to overwrite, or choose another --out",
            out.display(),
            v["scenario_file"].as_str().unwrap_or("unknown"),
            v["scenario_hash"].as_str().unwrap_or("unknown")
        );
    }
    Ok(())
}

/// A progress bar on a terminal (none in CI, with --quiet, or when stderr is not a TTY).
pub fn bar(name: &str, quiet: bool) -> Option<ProgressBar> {
    if quiet || !std::io::stderr().is_terminal() || std::env::var_os("CI").is_some() {
        return None;
    }
    let b = ProgressBar::new(1000);
    if let Ok(style) = ProgressStyle::with_template(
        "{prefix:>12} [{bar:40}] {percent:>3}% {elapsed_precise} eta {eta}",
    ) {
        b.set_style(style.progress_chars("=> "));
    }
    b.set_prefix(name.to_string());
    Some(b)
}

fn line(m: &Metrics) -> String {
    let o = |v: Option<f64>, unit: &str| v.map_or("—".into(), |x| format!("{} {unit}", num(x)));
    format!(
        "e_ss {}, motion RMS {} max {}, peak {}, recovery {}, k {}",
        o(m.steady_force_error_n, "N"),
        o(m.rms_force_error_motion_n, "N"),
        o(m.max_force_error_motion_n, "N"),
        num(m.peak_force_n),
        o(m.recovery_time_after_stiffness_step_s, "s"),
        o(m.adapted_stiffness_steady_n_per_m, "N/m")
    )
}

/// The joints whose motors asked for more than their URDF effort, for how long and when.
pub fn saturation_line(m: &Metrics) -> Option<String> {
    let parts: Vec<String> = m
        .joint_efforts
        .iter()
        .filter(|e| e.saturated())
        .map(|e| {
            let [a, b] = e.saturated_between_s.unwrap_or([0.0, 0.0]);
            format!(
                "{} {} s between t = {} and {} s (peak {} of {} N·m)",
                e.joint,
                num(e.saturated_s),
                num(a),
                num(b),
                num(e.peak_motor_torque),
                num(e.effort_limit)
            )
        })
        .collect();
    (!parts.is_empty())
        .then(|| format!("motors saturated at the URDF effort: {}", parts.join("; ")))
}

/// `forcetrack run`.
pub fn run_one(args: RunArgs) -> Result<()> {
    let loaded = prepare_with(&args.scenario, args.duration)?;
    let out = args
        .out
        .unwrap_or_else(|| PathBuf::from("out").join(&loaded.scenario.name));
    if !args.force {
        refuse_foreign_outputs(&out, &loaded)?;
    }
    catch_interrupts();
    let b = bar(&loaded.scenario.name, args.quiet);
    let (_, metrics, _, _) = execute(&loaded, b.as_ref(), &out)?;
    if let Some(b) = b {
        b.finish_and_clear();
    }
    if metrics.stop_reason.as_deref() == Some("interrupted") {
        bail!(
            "{}: interrupted after {} steps; the log up to there is in {} (summary.json: complete = false, stop_reason = \"interrupted\")",
            loaded.scenario.name,
            metrics.physics_steps,
            out.display()
        );
    }
    if metrics.complete {
        println!(
            "{}: complete, {} steps in {:.2} s",
            loaded.scenario.name, metrics.physics_steps, metrics.wall_time_s
        );
    } else {
        println!(
            "{}: STOPPED — {}; the log up to the stop is in {} (summary.json: complete = false)",
            loaded.scenario.name,
            metrics.stop_reason.as_deref().unwrap_or("?"),
            out.display()
        );
    }
    println!("  {}", line(&metrics));
    if let Some(s) = saturation_line(&metrics) {
        println!("  {s}");
    }
    if let Some((ok, why)) = report::verdict(&loaded.scenario.name, &metrics) {
        println!(
            "  paper targets: {} ({why})",
            if ok { "met" } else { "NOT met" }
        );
    }
    println!(
        "  outputs: {}/{{run.csv, summary.json, figure.png, figure.svg}}",
        out.display()
    );
    Ok(())
}

/// `forcetrack reproduce`.
pub fn reproduce(args: ReproduceArgs) -> Result<()> {
    // The bundled folder also holds examples that are not the paper's (fig10_faults): by
    // default only the paper's scenarios run; a folder given with --scenarios runs whole.
    let paper_only = args.scenarios.is_none();
    let dir = args.scenarios.unwrap_or_else(|| bundled("scenarios"));
    let out = args.out.unwrap_or_else(|| PathBuf::from("out/reproduce"));
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .filter(|p| {
            !paper_only
                || p.file_stem()
                    .and_then(|s| s.to_str())
                    .is_some_and(|s| report::claim(s).is_some())
        })
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("no scenario (*.toml) in {}", dir.display());
    }
    // Loaded and checked in parallel too (the start-pose IK, the path check and the
    // stability scan are a tenth of the whole), all before any run starts.
    let loaded: Vec<LoadedScenario> = files
        .par_iter()
        .map(|f| prepare(f))
        .collect::<Result<_>>()?;
    catch_interrupts();
    let results: Vec<(Metrics, Option<Reference>)> = loaded
        .par_iter()
        .map(|l| {
            let (_, metrics, reference, _) = execute(l, None, &out.join(&l.scenario.name))?;
            Ok((metrics, reference))
        })
        .collect::<Result<_>>()?;
    if args.json {
        let all: Vec<_> = results
            .iter()
            .zip(&loaded)
            .map(|((m, r), l)| {
                let mut v = serde_json::to_value(m).unwrap_or_default();
                v["reference_1d"] =
                    serde_json::to_value(r.as_ref().map(|r| &r.metrics)).unwrap_or_default();
                v["verdict"] = json!(report::verdict(&l.scenario.name, m));
                v["scenario_hash"] = json!(l.hash);
                v
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&all)?);
        return Ok(());
    }
    let mut rows = Vec::new();
    let mut md = String::from(
        "# forcetrack reproduce\n\nThe paper's seven simulations (and the literal law), on the exact 1-D continuous-time model and on the 7-DoF Rapier arm.\n\n",
    );
    for ((m, r), l) in results.iter().zip(&loaded) {
        let name = &l.scenario.name;
        let claim = report::claim(name).unwrap_or("");
        let ref_text = r.as_ref().map_or("—".into(), |r| {
            format!(
                "e_ss {}, peak {} N, max motion {} N{}",
                num(r.metrics.steady_error_n),
                num(r.metrics.peak_force_n),
                num(r.metrics.max_error_motion_n),
                r.metrics
                    .recovery_time_s
                    .map_or(String::new(), |t| format!(", recovery {} s", num(t)))
            )
        });
        let sim_text = if m.complete {
            line(m)
        } else {
            format!("stopped: {}", m.stop_reason.as_deref().unwrap_or("?"))
        };
        let verdict = report::verdict(name, m).map_or("—".into(), |(ok, why)| {
            format!("{} ({why})", if ok { "agrees" } else { "DIFFERS" })
        });
        rows.push([name.clone(), claim.to_string(), ref_text, sim_text, verdict]);
    }
    let header = [
        "scenario",
        "the paper's claim",
        "1-D reference",
        "7-DoF simulation",
        "verdict",
    ];
    let table = super::table(&header, &rows);
    md += &table;
    md += "\nVerdicts compare with the paper's claims, not with a prediction of this product: \"negligible\" on the burr and the indent is max |e_f| in motion ≤ 1 % of f_d (0.5 N); \"settles quickly\" is back within 0.01 N ≤ 0.3 s after the stiffness step (and staying there 0.1 s). On the 1-D reference the continuous-time law tracks the moving wall exactly (its D-term follows the wall). The sampled 7-DoF loop runs the wall-velocity feed-forward realization: the equivalent damping (stable at 2 ms, where the law as written, fig06_literal, diverges within one sample) plus the part of the D-term it drops, the wall's velocity along the normal sensed from the contact force direction and the commanded sliding velocity, friction-corrected by a gated integral of the force error, with the depth a tilted face asks for (k̂_e estimated on flat patches). The equivalent damping alone lags by b_eff·s·v/(1 + k0·k_f) ≈ 4.9 N on these slopes (`forcetrack compare` shows both).\n\n";
    for l in &loaded {
        md += &format!(
            "## {}\n\n{}\n\n![{}]({}/figure.png)\n\n",
            l.scenario.name, l.scenario.description, l.scenario.name, l.scenario.name
        );
    }
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    report::write_atomic(&out.join("report.md"), md.as_bytes())?;
    print!("{table}");
    println!("report: {}", out.join("report.md").display());
    Ok(())
}

/// `forcetrack check`.
pub fn check(args: CheckArgs) -> Result<()> {
    let loaded = Scenario::load(&args.scenario)?;
    let rep = loaded.stability()?;
    let stable = loaded.predicted_stable(&rep);
    let impact = loaded.impact();
    let path = loaded.check_path()?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({
                "scenario": loaded.scenario.name,
                "valid": true,
                "stable": stable,
                "expect_unstable": loaded.scenario.expect_unstable,
                "expect_large_impact": loaded.scenario.expect_large_impact,
                "impact": impact,
                "path": path,
                "spectral_radius": rep.spectral_radius,
                "stable_ke_range_n_per_m": rep.scan.as_ref().and_then(|s| s.stable_range).map(|(a, b)| [a, b]),
                "predicted_steady_error_n": rep.predicted_steady_error_n,
                "dominant_time_constant_s": rep.dominant_time_constant_s,
                "initial_configuration_rad": loaded.q0,
                "start_seed": match loaded.start_seed {
                    forcetrack::sim::ik::SeedUsed::Given => "given".to_string(),
                    forcetrack::sim::ik::SeedUsed::Retry(n) => format!("retry {n}"),
                },
            }))?
        );
    } else {
        println!(
            "{}: valid ({} joints, wall '{}', {} s)",
            args.scenario.display(),
            loaded.q0.len(),
            loaded.wall.name,
            num(loaded.scenario.duration)
        );
        if let forcetrack::sim::ik::SeedUsed::Retry(n) = loaded.start_seed {
            println!(
                "  start pose: not reached from robot.ik_seed (or the default); found from quasi-random retry seed {n}"
            );
        }
        println!(
            "  stability check: {} (spectral radius {} at k_e = {} N/m; predicted e_ss {} N)",
            if stable { "stable" } else { "UNSTABLE" },
            num(rep.spectral_radius),
            num(rep.wall_stiffness),
            num(rep.predicted_steady_error_n)
        );
        if !stable && !loaded.scenario.expect_unstable {
            println!(
                "  `forcetrack run` will refuse it (set expect_unstable = true to run it anyway)"
            );
        }
        match &impact {
            Some(i) if i.above_limit => {
                println!("  WARNING: {}", i.message);
                if !loaded.scenario.expect_large_impact {
                    println!("  `forcetrack run` will refuse it");
                }
            }
            Some(i) => println!("  {}", i.message),
            None => println!(
                "  first impact: no wall surface along into_wall from the start (the tool may never touch it)"
            ),
        }
        match &path.first_failure {
            Some(f) => println!("  WARNING: {}", f.describe()),
            None => println!(
                "  path: reachable with the held orientation at {} samples (largest IK residual {} m, {} rad)",
                path.samples,
                num(path.max_position_residual_m),
                num(path.max_orientation_residual_rad)
            ),
        }
    }
    Ok(())
}

/// `forcetrack bench`.
pub fn bench(args: BenchArgs) -> Result<()> {
    let paths: Vec<PathBuf> = if args.all {
        let mut v: Vec<PathBuf> = std::fs::read_dir(bundled("scenarios"))
            .context("reading the bundled scenarios")?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        v.sort();
        v
    } else {
        vec![
            args.scenario
                .clone()
                .unwrap_or_else(|| bundled("scenarios/fig06.toml")),
        ]
    };
    let mut all = Vec::new();
    for path in &paths {
        let loaded = prepare_with(path, args.duration)?;
        let steps_total = (loaded.scenario.duration / loaded.scenario.physics_dt).round() as usize;
        let half = steps_total / 2;
        let mut builder = MetricsBuilder::new(&loaded);
        let mut n = 0usize;
        let mut at_half = 0u64;
        let before = crate::allocations();
        let stats = run_streaming(&loaded, &mut |_| {}, &mut |o| {
            builder.push(o.row);
            n += 1;
            if n == half {
                at_half = crate::allocations();
            }
            Ok(())
        })?;
        let after = crate::allocations();
        let _ = builder.finish(&stats);
        let steps = stats.physics_steps.max(1) as f64;
        let us = stats.wall_time_s * 1e6 / steps;
        let steady = if n > half && half > 0 {
            (after - at_half) as f64 / (n - half) as f64
        } else {
            f64::NAN
        };
        all.push(json!({
            "scenario": loaded.scenario.name,
            "complete": stats.complete,
            "physics_steps": stats.physics_steps,
            "us_per_step": us,
            "steps_per_second": 1e6 / us,
            "real_time_factor": loaded.scenario.physics_dt * steps / stats.wall_time_s,
            "breakdown_us": stats.breakdown_us,
            "allocations_per_step": (after - before) as f64 / steps,
            "allocations_per_steady_step": steady,
            "peak_resident_mb": peak_resident_mb(),
        }));
    }
    #[cfg(feature = "render")]
    let render_ms = match (args.render, paths.first()) {
        (Some(n), Some(p)) => Some(super::render::bench(&prepare(p)?, n.max(1), &args.size)?),
        _ => None,
    };
    #[cfg(not(feature = "render"))]
    let render_ms: Option<(f64, String)> = None;
    if let (Some(first), Some(r)) = (all.first_mut(), render_ms.as_ref()) {
        first["render_ms_per_frame"] = json!(r.0);
        first["render_adapter"] = json!(r.1);
    }
    if args.json {
        let v = if args.all {
            serde_json::Value::Array(all)
        } else {
            all.into_iter().next().unwrap_or_default()
        };
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    for v in &all {
        let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        let b = &v["breakdown_us"];
        let g = |k: &str| b[k].as_f64().unwrap_or(f64::NAN);
        println!(
            "{}: {} physics steps{}",
            v["scenario"].as_str().unwrap_or("?"),
            v["physics_steps"],
            if v["complete"] == true {
                ""
            } else {
                " (stopped early)"
            }
        );
        println!(
            "  {:.1} µs per step ({:.0} steps/s), real-time factor {:.1}",
            f("us_per_step"),
            f("steps_per_second"),
            f("real_time_factor")
        );
        println!(
            "  physics {:.1} µs, contact + sensor {:.1} µs, control {:.2} µs, inner loop {:.1} µs",
            g("physics"),
            g("contact"),
            g("control"),
            g("inner_loop")
        );
        println!(
            "  heap allocations {:.1} per step ({:.1} per steady-state step), peak resident {:.0} MB",
            f("allocations_per_step"),
            f("allocations_per_steady_step"),
            f("peak_resident_mb")
        );
    }
    if let Some((ms, adapter)) = render_ms {
        println!("  render: {ms:.2} ms per frame (draw, read back, overlay) on {adapter}");
    }
    Ok(())
}

/// Peak resident set size of this process \[MB\] (Linux: VmHWM of /proc/self/status); NaN
/// where unknown.
fn peak_resident_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}
