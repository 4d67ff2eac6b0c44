//! `forcetrack run`: one scenario into its output folder.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use forcetrack::report;
use forcetrack::sim::metrics::Metrics;
use forcetrack::sim::scenario::LoadedScenario;
use serde_json::json;

use super::{bar, catch_interrupts, execute_with, line, num, prepare_edited};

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
    /// Override a key of the scenario file before it is loaded, as a dotted path and a TOML
    /// value, e.g. `--set task.frame='"surface"' --set wall.friction=0.1` (repeatable; a bare
    /// word is a string). The run's hash is the edited text's.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = super::parse_setting)]
    settings: Vec<(String, toml::Value)>,
    /// Also write the run as an MCAP file of ROS 2 messages (CDR, their definitions inside)
    /// at PATH, for Foxglove, `ros2 bag` and Rerun: joint states, the arm's TF tree, the URDF,
    /// the sensed and the true wrench, the tool poses, the force error, the target stiffness,
    /// the wall and the force arrow, at every row of run.csv (see docs/mcap.md). Written as
    /// PATH.partial while the run goes, in chunks of 1 MiB (a killed run leaves the complete
    /// chunks readable); the scenario's `[log] mcap = true` writes <out>/run.mcap.
    #[arg(long, value_name = "PATH")]
    mcap: Option<PathBuf>,
}

/// Refuses to write into `out` when it holds outputs (a summary.json) of another scenario
/// file or text than `loaded`'s.
fn refuse_foreign_outputs(out: &Path, loaded: &LoadedScenario) -> Result<()> {
    let summary = out.join("summary.json");
    let Ok(text) = std::fs::read_to_string(&summary) else {
        return Ok(());
    };
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
    let same = v["scenario_hash"] == json!(loaded.hash())
        && v["scenario_file"] == json!(loaded.path().display().to_string());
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
pub fn run(args: RunArgs) -> Result<()> {
    let edits = forcetrack::sim::edit::Edits {
        overrides: args.settings.clone(),
        max_duration: args.duration,
        ..Default::default()
    };
    let loaded = prepare_edited(&args.scenario, &edits)?;
    let out = args
        .out
        .unwrap_or_else(|| PathBuf::from("out").join(&loaded.scenario().name));
    if !args.force {
        refuse_foreign_outputs(&out, &loaded)?;
    }
    let mcap = args
        .mcap
        .clone()
        .or_else(|| loaded.scenario().log.mcap.then(|| out.join("run.mcap")));
    catch_interrupts();
    let b = bar(&loaded.scenario().name, args.quiet);
    let (_, metrics, _, _) = execute_with(&loaded, b.as_ref(), &out, mcap.as_deref())?;
    if let Some(b) = b {
        b.finish_and_clear();
    }
    if metrics.stop_reason.as_deref() == Some("interrupted") {
        bail!(
            "{}: interrupted after {} steps; the log up to there is in {} (summary.json: complete = false, stop_reason = \"interrupted\")",
            loaded.scenario().name,
            metrics.physics_steps,
            out.display()
        );
    }
    if metrics.complete {
        println!(
            "{}: complete, {} steps in {:.2} s",
            loaded.scenario().name,
            metrics.physics_steps,
            metrics.wall_time_s
        );
    } else {
        println!(
            "{}: STOPPED — {}; the log up to the stop is in {} (summary.json: complete = false)",
            loaded.scenario().name,
            metrics.stop_reason.as_deref().unwrap_or("?"),
            out.display()
        );
    }
    println!("  {}", line(&metrics));
    if let Some(s) = saturation_line(&metrics) {
        println!("  {s}");
    }
    if let Some((ok, why)) = report::verdict(&loaded.scenario().name, &metrics) {
        println!(
            "  paper targets: {} ({why})",
            if ok { "met" } else { "NOT met" }
        );
    }
    if let Some((ok, why)) = report::real_sensor_verdict(&loaded.scenario().name, &metrics) {
        println!(
            "  real-sensor targets: {} ({why})",
            if ok { "met" } else { "NOT met" }
        );
    }
    if loaded.surface_path().is_some() || loaded.wall().parametric.is_none() {
        println!("  {}", report::surface_line(&metrics));
    }
    let targets = report::surface_targets(&loaded);
    let tilt = loaded.scenario().task.orientation == forcetrack::sim::task::Orientation::Normal;
    if let Some((ok, why)) = report::surface_verdict(&metrics, &targets, tilt) {
        println!(
            "  surface targets: {} ({why})",
            if ok { "met" } else { "NOT met" }
        );
    }
    let surface_figure = if loaded.surface_path().is_some() {
        ", surface.png, surface.svg"
    } else {
        ""
    };
    println!(
        "  outputs: {}/{{run.csv, summary.json, figure.png, figure.svg{surface_figure}}}",
        out.display()
    );
    if let Some(p) = mcap {
        println!("  mcap: {}", p.display());
    }
    Ok(())
}
