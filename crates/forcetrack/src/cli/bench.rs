//! `forcetrack bench`: a scenario (or every bundled one) timed headless, and optionally the
//! wgpu view.

use std::path::PathBuf;

use anyhow::{Context, Result};
use forcetrack::sim::metrics::MetricsBuilder;
use forcetrack::sim::runner::run_streaming;
use serde_json::json;

#[cfg(feature = "render")]
use super::prepare;
use super::{bundled, prepare_with};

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

/// `forcetrack bench`.
pub fn run(args: BenchArgs) -> Result<()> {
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
        let steps_total =
            (loaded.scenario().duration / loaded.scenario().physics_dt).round() as usize;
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
            "scenario": loaded.scenario().name,
            "complete": stats.complete,
            "physics_steps": stats.physics_steps,
            "us_per_step": us,
            "steps_per_second": 1e6 / us,
            "real_time_factor": loaded.scenario().physics_dt * steps / stats.wall_time_s,
            "breakdown_us": stats.breakdown_us,
            "allocations_per_step": (after - before) as f64 / steps,
            "allocations_per_steady_step": steady,
            "peak_resident_mb": peak_resident_mb(),
        }));
    }
    #[cfg(feature = "render")]
    let render_ms = match (args.render, paths.first()) {
        (Some(n), Some(p)) => Some(render_bench(&prepare(p)?, n.max(1), &args.size)?),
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

/// Times `frames` frames of the scenario's initial state: ms per frame (draw, read back,
/// overlay), and the adapter.
#[cfg(feature = "render")]
fn render_bench(
    loaded: &forcetrack::sim::scenario::LoadedScenario,
    frames: u32,
    size: &str,
) -> Result<(f64, String)> {
    use forcetrack::render::video::rgba_to_rgb;
    use forcetrack::render::{Camera, Renderer, Scene, Snapshot, View, overlay};
    use forcetrack::sim::nalgebra::Point3;

    let (w, h) = super::parse_size(size)?;
    let mut renderer = Renderer::new(w, h)?;
    let scene = Scene::from_model(loaded.model(), std::slice::from_ref(loaded.wall()));
    let first = renderer.load_scene(&scene);
    let poses = loaded.model().body_poses(loaded.q0());
    let (center, extent) = scene.bounds(&poses);
    let camera = Camera::framing(View::ThreeQuarter, center, extent);
    let snapshot = Snapshot {
        body_poses: poses,
        tool_tip: Point3::from(loaded.scenario().task.start),
        desired: Point3::from(loaded.scenario().task.start),
        compliant: Point3::from(loaded.scenario().task.start),
        force: -loaded.axes()[0].into_inner() * loaded.scenario().task.desired_force,
        measured_force: loaded.scenario().task.desired_force,
        desired_force: loaded.scenario().task.desired_force,
        ..Snapshot::default()
    };
    // One warm-up frame (pipeline and shader compilation).
    renderer.render(&scene, first, &snapshot, &camera, 0.002, 5.0)?;
    let clock = std::time::Instant::now();
    for _ in 0..frames {
        let rgba = renderer.render(&scene, first, &snapshot, &camera, 0.002, 5.0)?;
        let mut rgb = rgba_to_rgb(&rgba);
        overlay::draw(&mut rgb, w, h, &snapshot, &loaded.scenario().name)
            .map_err(|e| anyhow::anyhow!("overlay: {e}"))?;
    }
    Ok((
        clock.elapsed().as_secs_f64() * 1e3 / f64::from(frames),
        renderer.adapter().to_string(),
    ))
}
