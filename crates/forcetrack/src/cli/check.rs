//! `forcetrack check`: a scenario validated and its stability checked, nothing simulated.

use std::path::PathBuf;

use anyhow::Result;
use forcetrack::sim::scenario::Scenario;
use serde_json::json;

use super::num;

/// Options of `forcetrack check`.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The scenario file (TOML).
    scenario: PathBuf,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// `forcetrack check`.
pub fn run(args: CheckArgs) -> Result<()> {
    let loaded = Scenario::load(&args.scenario)?;
    let rep = loaded.stability()?;
    let stable = loaded.predicted_stable(&rep);
    let impact = loaded.impact();
    let path = loaded.check_path()?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({
                "scenario": loaded.scenario().name,
                "valid": true,
                "stable": stable,
                "expect_unstable": loaded.scenario().expect_unstable,
                "expect_large_impact": loaded.scenario().expect_large_impact,
                "impact": impact,
                "path": path,
                "spectral_radius": rep.spectral_radius,
                "stable_ke_range_n_per_m": rep.scan.as_ref().and_then(|s| s.stable_range).map(|(a, b)| [a, b]),
                "predicted_steady_error_n": rep.predicted_steady_error_n,
                "dominant_time_constant_s": rep.dominant_time_constant_s,
                "sensor_latency": loaded.scenario().sensor.latency,
                "command_latency": loaded.scenario().robot.command_latency,
                "initial_configuration_rad": loaded.q0(),
                "start_seed": match loaded.start_seed() {
                    forcetrack::sim::ik::SeedUsed::Given => "given".to_string(),
                    forcetrack::sim::ik::SeedUsed::Retry(n) => format!("retry {n}"),
                },
            }))?
        );
    } else {
        println!(
            "{}: valid ({} joints, wall '{}', {} s)",
            args.scenario.display(),
            loaded.q0().len(),
            loaded.wall().name,
            num(loaded.scenario().duration)
        );
        if let forcetrack::sim::ik::SeedUsed::Retry(n) = loaded.start_seed() {
            println!(
                "  start pose: not reached from robot.ik_seed (or the default); found from quasi-random retry seed {n}"
            );
        }
        println!(
            "  stability check: {} (spectral radius {} at k_e = {} N/m; predicted e_ss {} N; {})",
            if stable { "stable" } else { "UNSTABLE" },
            num(rep.spectral_radius),
            num(rep.wall_stiffness),
            num(rep.predicted_steady_error_n),
            loaded
                .latency_text()
                .unwrap_or_else(|| "no latency".to_string())
        );
        if !stable && !loaded.scenario().expect_unstable {
            println!(
                "  `forcetrack run` will refuse it (set expect_unstable = true to run it anyway)"
            );
        }
        match &impact {
            Some(i) if i.above_limit => {
                println!("  WARNING: {}", i.message);
                if !loaded.scenario().expect_large_impact {
                    println!("  `forcetrack run` will refuse it");
                }
            }
            Some(i) => println!("  {}", i.message),
            None => println!(
                "  first impact: no wall surface along into_wall from the start (the tool may never touch it)"
            ),
        }
        let what = if loaded.surface_path().is_some() {
            // The surface frame's path follows a part the controller does not know: only the
            // fixed frame's straight line can be checked before the run.
            "  path (surface frame: the path follows the part, unknown before the run; checked: task.motion's straight line)"
        } else {
            "  path"
        };
        match &path.first_failure {
            Some(f) => println!("  WARNING: {}", f.describe()),
            None => println!(
                "{what}: reachable with the held orientation at {} samples (largest IK residual {} m, {} rad)",
                path.samples,
                num(path.max_position_residual_m),
                num(path.max_orientation_residual_rad)
            ),
        }
    }
    Ok(())
}
