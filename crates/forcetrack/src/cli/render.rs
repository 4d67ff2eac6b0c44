//! `forcetrack render`: a scenario into a video (or PNG frames) through the wgpu view.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use forcetrack::render::video::{Mp4Writer, write_png};
use forcetrack::render::{Camera, Pixels, Renderer, Scene, Snapshot, View, overlay};
use forcetrack::sim::nalgebra::{Point3, Vector3};
use forcetrack::sim::runner::run_observed;

use super::{bar, parse_size, prepare_with};

/// The camera preset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraArg {
    /// The paper's side view: the wall edge-on, the motion upward.
    Side,
    /// A 3/4 view from the robot's side, above.
    ThreeQuarter,
}

/// Options of `forcetrack render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// The scenario file (TOML).
    scenario: PathBuf,
    /// The MP4 to write (H.264 through ffmpeg).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also (or only, without --out) write PNG frames into this folder.
    #[arg(long, value_name = "DIR")]
    frames: Option<PathBuf>,
    /// Frames per second of the video.
    #[arg(long, default_value_t = 30)]
    fps: u32,
    /// Frame size WIDTHxHEIGHT in pixels.
    #[arg(long, default_value = "1280x720")]
    size: String,
    /// Camera preset.
    #[arg(long, value_enum, default_value_t = CameraArg::ThreeQuarter)]
    camera: CameraArg,
    /// Simulate only the first SECONDS of the scenario.
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Also write the run's CSV here (it is the same run as `forcetrack run`'s).
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// No progress bar even on a terminal.
    #[arg(long)]
    quiet: bool,
}

/// Runs the command.
pub fn run(args: RenderArgs) -> Result<()> {
    if args.out.is_none() && args.frames.is_none() {
        bail!("nothing to write: give --out VIDEO.mp4 and/or --frames DIR");
    }
    if args.fps == 0 || args.fps > 240 {
        bail!("--fps {} must be between 1 and 240", args.fps);
    }
    let (w, h) = parse_size(&args.size)?;
    let loaded = prepare_with(&args.scenario, args.duration)?;
    let mut renderer = Renderer::new(w, h)?;
    let scene = Scene::from_model(loaded.model(), std::slice::from_ref(loaded.wall()));
    let first = renderer.load_scene(&scene);
    let (center, extent) = scene.bounds(&loaded.model().body_poses(loaded.q0()));
    let view = match args.camera {
        CameraArg::Side => View::Side,
        CameraArg::ThreeQuarter => View::ThreeQuarter,
    };
    // Frame the arm, the wall and the tool's path.
    let start = Point3::from(loaded.scenario().task.start);
    let along =
        Vector3::from(loaded.scenario().task.motion.along) * loaded.scenario().task.motion.distance;
    let focus = Point3::from((start.coords + along / 2.0) * 0.6 + center.coords * 0.4);
    let camera = Camera::framing(view, focus, extent.clamp(0.3, 1.5) * 0.8);
    let video = match &args.out {
        Some(p) => {
            if let Some(d) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
            }
            Some(Mp4Writer::new(p, w, h, args.fps)?)
        }
        None => None,
    };
    if let Some(d) = &args.frames {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let dt = loaded.scenario().physics_dt;
    // Frame i shows the state at t = i/fps: exactly duration·fps frames.
    let total_frames = (loaded.scenario().duration * f64::from(args.fps) + 1e-9).floor() as usize;
    let title = loaded.scenario().name.clone();
    let mut sink = FrameSink {
        video,
        frames: args.frames.as_deref(),
        size: (w, h),
        title: &title,
        rgb: Vec::new(),
        pending: VecDeque::new(),
    };
    let b = bar(&title, args.quiet);
    let mut step = 0usize;
    let mut frame = 0usize;
    let mut history: Vec<(f64, f64, f64)> = Vec::new();
    let mut failure: Option<anyhow::Error> = None;
    let ex = loaded.axes()[0].into_inner();
    let ey = loaded.axes()[1].into_inner();
    let ez = loaded.axes()[2].into_inner();
    let world = |c: [f64; 3]| Point3::from(ex * c[0] + ey * c[1] + ez * c[2]);
    let log = run_observed(
        &loaded,
        &mut |f| {
            if let Some(b) = &b {
                b.set_position((f * 1000.0) as u64);
            }
        },
        &mut |obs| {
            let r = obs.row;
            if step.is_multiple_of(10) {
                history.push((r.t, r.force, r.desired_force));
                let keep = (3.0 / (10.0 * dt)) as usize;
                if history.len() > keep {
                    history.remove(0);
                }
            }
            if frame < total_frames
                && r.t + 0.5 * dt >= frame as f64 / f64::from(args.fps)
                && failure.is_none()
            {
                let snapshot = Snapshot {
                    time: r.t,
                    body_poses: (0..loaded.model().bodies.len())
                        .map(|i| obs.arm.body_pose(i))
                        .collect(),
                    tool_tip: world(r.actual),
                    desired: world(r.desired),
                    compliant: world(r.compliant),
                    force: obs.force,
                    measured_force: r.force,
                    desired_force: r.desired_force,
                    stiffness: r.stiffness,
                    history: history.clone(),
                };
                // Frame i draws while frame i-1 gets its overlay and is written.
                let result = (|| -> Result<()> {
                    if renderer.in_flight() == Renderer::MAX_IN_FLIGHT {
                        sink.write_oldest(&mut renderer)?;
                    }
                    renderer.submit(&scene, first, &snapshot, &camera, 0.002, 5.0)?;
                    sink.pending.push_back((frame, snapshot));
                    Ok(())
                })();
                if let Err(e) = result {
                    failure = Some(e);
                }
                frame += 1;
            }
            step += 1;
        },
    )?;
    if let Some(b) = b {
        b.finish_and_clear();
    }
    if let Some(e) = failure {
        return Err(e);
    }
    while !sink.pending.is_empty() {
        sink.write_oldest(&mut renderer)?;
    }
    let video = sink.video;
    if let Some(csv) = &args.csv {
        std::fs::write(csv, log.to_csv()).with_context(|| format!("writing {}", csv.display()))?;
    }
    let encoder = video.as_ref().map(|v| v.encoder());
    let frames = match video {
        Some(v) => v.finish()?,
        None => frame,
    };
    println!(
        "{}: {} frames of {w}×{h} at {} fps on {}{}{}",
        loaded.scenario().name,
        frames,
        args.fps,
        renderer.adapter(),
        args.out.as_ref().map_or(String::new(), |p| format!(
            " → {} ({})",
            p.display(),
            encoder.unwrap_or("?")
        )),
        args.frames.as_ref().map_or(String::new(), |p| format!(
            " + PNG frames in {}",
            p.display()
        ))
    );
    if !log.stats.complete {
        println!(
            "  the run STOPPED: {}",
            log.stats.stop_reason.as_deref().unwrap_or("?")
        );
    }
    Ok(())
}

/// Where rendered frames go: the video and/or PNG files, each with its overlay; the frames
/// in flight in the renderer wait in `pending` with their snapshots (for the overlay).
struct FrameSink<'a> {
    video: Option<Mp4Writer>,
    frames: Option<&'a Path>,
    size: (u32, u32),
    title: &'a str,
    /// The frame being written, RGB8 (reused: no allocation a frame).
    rgb: Vec<u8>,
    pending: VecDeque<(usize, Snapshot)>,
}

impl FrameSink<'_> {
    /// Receives the oldest frame in flight, draws its overlay and writes it.
    fn write_oldest(&mut self, renderer: &mut Renderer) -> Result<()> {
        let (frame, snapshot) = self
            .pending
            .pop_front()
            .context("no frame in flight to write")?;
        if !renderer.receive(&mut self.rgb, Pixels::Rgb)? {
            bail!("frame {frame} was not in flight");
        }
        let (w, h) = self.size;
        overlay::draw(&mut self.rgb, w, h, &snapshot, self.title)
            .map_err(|e| anyhow::anyhow!("overlay: {e}"))?;
        if let Some(v) = self.video.as_mut() {
            v.write(&self.rgb)?;
        }
        if let Some(d) = self.frames {
            write_png(&d.join(format!("frame_{frame:05}.png")), &self.rgb, w, h)?;
        }
        Ok(())
    }
}
