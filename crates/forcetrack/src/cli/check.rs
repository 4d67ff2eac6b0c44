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
    let payload = payload_report(&loaded)?;
    if args.json {
        let mut v = json!({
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
        });
        if let Some((json, _)) = &payload {
            v["payload"] = json.clone();
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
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
        for line in payload.iter().flat_map(|(_, lines)| lines) {
            println!("  {line}");
        }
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

/// The payload the sensor carries and, for `compensation = "identified"`, the payload
/// identified before the task (the run's own identification, the same seed): JSON and
/// lines of text; `None` for a massless tool without identification.
fn payload_report(
    loaded: &forcetrack::sim::scenario::LoadedScenario,
) -> Result<Option<(serde_json::Value, Vec<String>)>> {
    let (_, identified) = forcetrack::sim::runner::run_sensor(loaded, None)?;
    let truth = loaded.payload();
    if truth.is_none() && identified.is_none() {
        return Ok(None);
    }
    let vec3 = |v: &forcetrack::sim::nalgebra::Vector3<f64>| [v.x, v.y, v.z].map(num).join(", ");
    let mut lines = Vec::new();
    let mut json = json!({});
    if let Some(p) = truth {
        lines.push(format!(
            "payload (beyond the sensor): {} kg, centre of mass [{}] m in the sensor frame",
            num(p.mass),
            vec3(&p.com)
        ));
        json["true"] = json!({"mass_kg": p.mass, "com_m": [p.com.x, p.com.y, p.com.z]});
    }
    if let Some(id) = identified {
        let b = id.bias;
        lines.push(format!(
            "identified payload ({} static poses): {} kg, centre of mass [{}] m; bias [{}] N, [{}] N·m; residual at rest {} N, {} N·m (RMS over the poses)",
            id.poses,
            num(id.mass),
            vec3(&id.com),
            [b[0], b[1], b[2]].map(num).join(", "),
            [b[3], b[4], b[5]].map(num).join(", "),
            num(id.residual_force),
            num(id.residual_torque)
        ));
        json["identified"] = json!({
            "mass_kg": id.mass,
            "com_m": [id.com.x, id.com.y, id.com.z],
            "bias": b.as_slice(),
            "residual_force_n": id.residual_force,
            "residual_torque_nm": id.residual_torque,
            "poses": id.poses,
        });
    }
    Ok(Some((json, lines)))
}
