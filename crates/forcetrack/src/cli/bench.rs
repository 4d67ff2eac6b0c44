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
    /// Also time the wgpu view: render FRAMES frames of the scenario's start, one at a time
    /// (latency) and two in flight (sustained throughput), with the time of each stage.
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
    let render = match (args.render, paths.first()) {
        (Some(n), Some(p)) => Some(render_bench(&prepare(p)?, n.max(1), &args.size)?),
        _ => None,
    };
    #[cfg(feature = "render")]
    if let (Some(first), Some(r)) = (all.first_mut(), render.as_ref()) {
        add_render_json(first, r);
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
    #[cfg(feature = "render")]
    if let Some(r) = render {
        print_render(&r);
    }
    Ok(())
}

/// `bench --render`'s numbers into the JSON object of the first scenario.
#[cfg(feature = "render")]
fn add_render_json(v: &mut serde_json::Value, r: &RenderBench) {
    v["render_ms_per_frame"] = json!(r.sustained_ms);
    v["render_fps"] = json!(1e3 / r.sustained_ms);
    v["render_latency_ms"] = json!(r.latency_ms);
    v["render_breakdown_ms"] = r
        .stages
        .iter()
        .map(|(k, ms)| (k.to_string(), json!(ms)))
        .collect();
    v["render_redrawn_share"] = json!(r.redrawn);
    v["render_whole_ms_per_frame"] = json!(r.whole_ms);
    v["render_size"] = json!(format!("{}x{}", r.size.0, r.size.1));
    v["render_adapter"] = json!(r.adapter);
}

/// `bench --render`'s numbers as text.
#[cfg(feature = "render")]
fn print_render(r: &RenderBench) {
    println!(
        "  render {}x{} on {}: {:.2} ms per frame sustained = {:.1} fps (throughput, 2 frames in flight; draw, read back as RGB, overlay)",
        r.size.0,
        r.size.1,
        r.adapter,
        r.sustained_ms,
        1e3 / r.sustained_ms
    );
    let stages: Vec<String> = r
        .stages
        .iter()
        .map(|(k, ms)| format!("{k} {ms:.2}"))
        .collect();
    println!(
        "    per frame [ms]: {} (on lavapipe the draw's submit only queues it; readback waits for what is left of it)",
        stages.join(", ")
    );
    println!(
        "    redrawn {:.0} % of the pixels a frame (around the arm; the camera and the wall stay); each frame redrawn whole (the camera moving): {:.2} ms per frame = {:.1} fps",
        r.redrawn * 100.0,
        r.whole_ms,
        1e3 / r.whole_ms
    );
    println!(
        "    latency, one frame at a time: {:.2} ms per frame = {:.1} fps",
        r.latency_ms,
        1e3 / r.latency_ms
    );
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

/// What `bench --render` measured.
#[cfg(feature = "render")]
struct RenderBench {
    adapter: String,
    size: (u32, u32),
    /// ms per frame drawing, reading back and overlaying one frame at a time.
    latency_ms: f64,
    /// ms per frame with two frames in flight (wall time over all frames / frames).
    sustained_ms: f64,
    /// The sustained run's ms per frame in each stage.
    stages: [(&'static str, f64); 4],
    /// The sustained run's share of the pixels redrawn a frame.
    redrawn: f64,
    /// ms per frame sustained with the camera moved every frame, so that each is redrawn whole.
    whole_ms: f64,
}

/// The scenario's initial state as the renderer draws it, with 3 s of force history (a ramp
/// to f_d, a point every 10 steps as `forcetrack render` keeps it) so that the overlay draws
/// its plot as in a video's frames.
#[cfg(feature = "render")]
fn initial_snapshot(
    loaded: &forcetrack::sim::scenario::LoadedScenario,
) -> forcetrack::render::Snapshot {
    use forcetrack::sim::nalgebra::Point3;
    let start = Point3::from(loaded.scenario().task.start);
    let (dt, fd) = (
        10.0 * loaded.scenario().physics_dt,
        loaded.scenario().task.desired_force,
    );
    let points = (3.0 / dt) as usize;
    let history = (0..points)
        .map(|i| {
            let t = i as f64 * dt;
            (t, fd * (t / 1.5).min(1.0), fd)
        })
        .collect();
    forcetrack::render::Snapshot {
        time: 3.0,
        history,
        body_poses: loaded.model().body_poses(loaded.q0()),
        tool_tip: start,
        desired: start,
        compliant: start,
        force: -loaded.axes()[0].into_inner() * loaded.scenario().task.desired_force,
        measured_force: loaded.scenario().task.desired_force,
        desired_force: loaded.scenario().task.desired_force,
        ..Default::default()
    }
}

/// Times `frames` frames of the scenario's initial state (draw, read back as RGB, overlay),
/// first one frame at a time (latency), then with two in flight (sustained throughput).
#[cfg(feature = "render")]
fn render_bench(
    loaded: &forcetrack::sim::scenario::LoadedScenario,
    frames: u32,
    size: &str,
) -> Result<RenderBench> {
    use std::time::{Duration, Instant};

    use forcetrack::render::{Camera, Pixels, Renderer, Scene, View, overlay};

    let (w, h) = super::parse_size(size)?;
    let mut renderer = Renderer::new(w, h)?;
    let scene = Scene::from_model(loaded.model(), std::slice::from_ref(loaded.wall()));
    let first = renderer.load_scene(&scene);
    let snapshot = initial_snapshot(loaded);
    let (center, extent) = scene.bounds(&snapshot.body_poses);
    let camera = Camera::framing(View::ThreeQuarter, center, extent);
    let title = &loaded.scenario().name;
    let mut rgb = Vec::new();
    let overlay_time = std::cell::Cell::new(Duration::ZERO);
    let receive = |r: &mut Renderer, rgb: &mut Vec<u8>| -> Result<bool> {
        if !r.receive(rgb, Pixels::Rgb)? {
            return Ok(false);
        }
        let clock = Instant::now();
        overlay::draw(rgb, w, h, &snapshot, title).map_err(|e| anyhow::anyhow!("overlay: {e}"))?;
        overlay_time.set(overlay_time.get() + clock.elapsed());
        Ok(true)
    };
    // The camera moved by a tenth of a millimetre: a frame after one with the other camera is
    // redrawn whole.
    let nudged = Camera {
        eye: camera.eye + forcetrack::sim::nalgebra::Vector3::new(1e-4, 0.0, 0.0),
        ..camera
    };
    let submit_with =
        |r: &mut Renderer, camera: &Camera| r.submit(&scene, first, &snapshot, camera, 0.002, 5.0);
    let submit = |r: &mut Renderer| submit_with(r, &camera);
    // One warm-up frame (pipeline and shader compilation).
    submit(&mut renderer)?;
    receive(&mut renderer, &mut rgb)?;
    let clock = Instant::now();
    for _ in 0..frames {
        submit(&mut renderer)?;
        receive(&mut renderer, &mut rgb)?;
    }
    let latency = clock.elapsed();
    renderer.take_times();
    overlay_time.set(Duration::ZERO);
    let clock = Instant::now();
    for _ in 0..frames {
        if renderer.in_flight() == Renderer::MAX_IN_FLIGHT {
            receive(&mut renderer, &mut rgb)?;
        }
        submit(&mut renderer)?;
    }
    while receive(&mut renderer, &mut rgb)? {}
    let sustained = clock.elapsed();
    let t = renderer.take_times();
    let clock = Instant::now();
    for k in 0..frames {
        if renderer.in_flight() == Renderer::MAX_IN_FLIGHT {
            receive(&mut renderer, &mut rgb)?;
        }
        submit_with(&mut renderer, if k % 2 == 0 { &nudged } else { &camera })?;
    }
    while receive(&mut renderer, &mut rgb)? {}
    let whole = clock.elapsed();
    let ms = |d: Duration| d.as_secs_f64() * 1e3 / f64::from(frames);
    Ok(RenderBench {
        adapter: renderer.adapter().to_string(),
        size: (w, h),
        latency_ms: ms(latency),
        sustained_ms: ms(sustained),
        stages: [
            ("draw", ms(t.draw)),
            ("readback", ms(t.readback)),
            ("copy", ms(t.copy)),
            ("overlay", ms(overlay_time.get())),
        ],
        redrawn: t.redrawn as f64 / (f64::from(w) * f64::from(h) * f64::from(frames)),
        whole_ms: ms(whole),
    })
}
