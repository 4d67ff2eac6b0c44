//! The wgpu view. These tests need a graphics adapter (Mesa's lavapipe or llvmpipe headless)
//! and ffmpeg: CI installs both and the tests must run there (they fail when `CI` is set and
//! no adapter is found); on a developer machine without an adapter they skip, loudly.

use std::path::{Path, PathBuf};

use forcetrack::render::video::{read_png, rgba_to_rgb, write_png};
use forcetrack::render::{Camera, Pixels, RenderError, Renderer, Scene, Snapshot, View};
use forcetrack::sim::model::RobotModel;
use forcetrack::sim::nalgebra::{Isometry3, Point3, Vector3};
use forcetrack::sim::robots::{srs7, srs7_tool};
use forcetrack::sim::urdf::LoaderOptions;

use crate::{forcetrack, temp_dir};

fn renderer(w: u32, h: u32) -> Option<Renderer> {
    match Renderer::new(w, h) {
        Ok(r) => Some(r),
        Err(e @ RenderError::NoAdapter(_)) if std::env::var_os("CI").is_none() => {
            eprintln!("\n*** SKIPPED render test: {e} ***\n");
            None
        }
        Err(e) => panic!("render test cannot run in CI: {e}"),
    }
}

fn golden_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/srs7_wall_160x120.png")
}

/// The srs7 at fig06's base, 0.35 m back from the origin.
fn arm() -> RobotModel {
    srs7(&LoaderOptions {
        base_pose: Isometry3::translation(-0.35, 0.0, 0.0),
        ..LoaderOptions::default()
    })
    .expect("arm")
}

/// The arm's joint angles in [`fixed_scene`]: the tool on the flat wall [rad].
const Q0: [f64; 7] = [0.0, 0.7745, 0.0, 1.6191, 0.0, -0.8229, 0.0];

/// A fixed scene: srs7 pressing on the flat paper wall, loaded into `r`; returns the scene,
/// its first mesh, the snapshot (markers and a 50 N force arrow) and the camera.
fn fixed_scene(r: &mut Renderer) -> (Scene, usize, Snapshot, Camera) {
    let model = arm();
    let wall = forcetrack::sim::wall::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/walls/flat.toml"),
    )
    .expect("wall");
    let tool = srs7_tool(&model).expect("tool");
    let tip = model.frame_pose(&Q0, &tool) * Point3::new(0.0, 0.0, 0.01);
    let scene = Scene::from_model(&model, std::slice::from_ref(&wall));
    let first = r.load_scene(&scene);
    let poses = model.body_poses(&Q0);
    let (center, extent) = scene.bounds(&poses);
    let camera = Camera::framing(View::ThreeQuarter, center, extent);
    let snapshot = Snapshot {
        body_poses: poses,
        tool_tip: tip,
        desired: tip + Vector3::new(0.02, 0.0, 0.0),
        compliant: tip + Vector3::new(0.015, 0.0, 0.0),
        force: Vector3::new(-50.0, 0.0, 0.0),
        measured_force: 50.0,
        desired_force: 50.0,
        ..Snapshot::default()
    };
    (scene, first, snapshot, camera)
}

/// A fixed picture: [`fixed_scene`] rendered one frame at a time.
fn fixed_frame(r: &mut Renderer) -> Vec<u8> {
    let (scene, first, snapshot, camera) = fixed_scene(r);
    rgba_to_rgb(
        &r.render(&scene, first, &snapshot, &camera, 0.002, 5.0)
            .expect("renders"),
    )
}

#[test]
fn golden_image_of_a_fixed_snapshot() {
    let Some(mut r) = renderer(160, 120) else {
        return;
    };
    let rgb = fixed_frame(&mut r);
    let golden = golden_path();
    if std::env::var_os("FORCETRACK_UPDATE_GOLDEN").is_some() {
        write_png(&golden, &rgb, 160, 120).expect("write golden");
    }
    let (expected, w, h) =
        read_png(&golden).expect("golden image (set FORCETRACK_UPDATE_GOLDEN=1 to write it)");
    assert_eq!((w, h), (160, 120));
    // Tolerance: Mesa versions and backends (lavapipe/llvmpipe) differ in rasterization and
    // MSAA resolve by a few levels on edges. At most 1 % of the channel values may differ by
    // more than 24 levels, and the mean absolute difference must stay below 2 levels.
    let diffs: Vec<u8> = rgb
        .iter()
        .zip(&expected)
        .map(|(a, b)| a.abs_diff(*b))
        .collect();
    let big = diffs.iter().filter(|&&d| d > 24).count();
    let mean = diffs.iter().map(|&d| f64::from(d)).sum::<f64>() / diffs.len() as f64;
    assert!(
        big <= diffs.len() / 100 && mean < 2.0,
        "image differs from the golden one on {} of {} values (mean {mean:.2}) with {}",
        big,
        diffs.len(),
        r.adapter()
    );
}

/// Two frames in flight (what `forcetrack render` and `bench --render` do) come back oldest
/// first, each the same to the byte as the frame drawn alone: the second draw, which reuses
/// the render targets, does not touch the first frame's staging copy. A third submit waits
/// for a receive ([`RenderError::InFlight`]).
#[test]
fn frames_in_flight_come_back_in_order_and_as_drawn_alone() {
    let Some(mut r) = renderer(160, 120) else {
        return;
    };
    let (scene, first, a, camera) = fixed_scene(&mut r);
    let b = Snapshot {
        force: Vector3::new(-20.0, 0.0, 0.0),
        desired: a.tool_tip + Vector3::new(0.05, 0.0, 0.05),
        measured_force: 20.0,
        ..a.clone()
    };
    let alone_a = r.render(&scene, first, &a, &camera, 0.002, 5.0).expect("a");
    let alone_b = r.render(&scene, first, &b, &camera, 0.002, 5.0).expect("b");
    assert_ne!(alone_a, alone_b, "the two snapshots must look different");

    r.submit(&scene, first, &a, &camera, 0.002, 5.0)
        .expect("submit a");
    r.submit(&scene, first, &b, &camera, 0.002, 5.0)
        .expect("submit b");
    assert_eq!(Renderer::MAX_IN_FLIGHT, 2);
    assert_eq!(r.in_flight(), 2);
    assert!(matches!(
        r.submit(&scene, first, &a, &camera, 0.002, 5.0),
        Err(RenderError::InFlight(2))
    ));
    let (mut got_a, mut got_b, mut none) = (Vec::new(), Vec::new(), Vec::new());
    assert!(r.receive(&mut got_a, Pixels::Rgba).expect("receive a"));
    assert!(r.receive(&mut got_b, Pixels::Rgba).expect("receive b"));
    assert!(!r.receive(&mut none, Pixels::Rgba).expect("none left"));
    assert!(none.is_empty());
    assert!(
        got_a == alone_a,
        "the first frame in flight differs from it drawn alone"
    );
    assert!(
        got_b == alone_b,
        "the second frame in flight differs from it drawn alone"
    );

    // The RGB layout is the RGBA one without its alpha.
    r.submit(&scene, first, &a, &camera, 0.002, 5.0)
        .expect("submit a again");
    let mut rgb = Vec::new();
    assert!(r.receive(&mut rgb, Pixels::Rgb).expect("receive rgb"));
    assert!(
        rgb == rgba_to_rgb(&alone_a),
        "RGB readback differs from RGBA without alpha"
    );
}

/// Partial redraw: frames with the arm moving, the markers and the force arrow changing, the
/// camera moving once and a marker behind the eye, drawn one after the other by one renderer
/// (which redraws only around what moved), are each the same to the byte as the frame drawn
/// whole by a fresh renderer. The redrawn pixel counts show which frames took the partial path.
#[test]
fn frames_redrawn_in_part_are_the_frames_drawn_whole() {
    let (w, h) = (320, 240);
    let Some(mut r) = renderer(w, h) else {
        return;
    };
    let (scene, first, base, camera) = fixed_scene(&mut r);
    let model = arm();
    let at = |dq: [f64; 7], force: f64| {
        let q: Vec<f64> = Q0.iter().zip(dq).map(|(a, b)| a + b).collect();
        Snapshot {
            body_poses: model.body_poses(&q),
            force: Vector3::new(-force, 0.0, 0.0),
            measured_force: force,
            ..base.clone()
        }
    };
    // The desired-position marker far above the arm, out of the rectangle around the arm: the
    // frame after it must erase it.
    let marker_up = Snapshot {
        desired: base.desired + Vector3::new(-0.3, -0.3, 0.5),
        ..at([0.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0], 45.0)
    };
    let moved = Camera {
        eye: camera.eye + Vector3::new(0.05, -0.02, 0.03),
        ..camera
    };
    let behind = Snapshot {
        desired: camera.eye + (camera.eye - camera.target),
        ..at([0.0; 7], 50.0)
    };
    let whole = u64::from(w * h);
    // (snapshot, camera, whether the whole frame must be redrawn)
    let frames = [
        (base.clone(), camera, true),
        (marker_up, camera, false),
        (
            at([0.1, 0.05, 0.0, 0.1, 0.0, 0.0, 0.3], 30.0),
            camera,
            false,
        ),
        (at([0.1, 0.05, 0.0, 0.1, 0.0, 0.0, 0.3], 30.0), moved, true),
        (at([0.0; 7], 50.0), moved, false),
        (behind, moved, true),
        (at([-0.1, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0], 60.0), camera, true),
        (at([-0.1, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0], 0.0), camera, false),
    ];
    r.take_times();
    for (k, (snapshot, camera, full)) in frames.iter().enumerate() {
        let got = r
            .render(&scene, first, snapshot, camera, 0.002, 5.0)
            .expect("renders");
        let redrawn = r.take_times().redrawn;
        let mut fresh = Renderer::new(w, h).expect("a second renderer");
        let fresh_first = fresh.load_scene(&scene);
        let expected = fresh
            .render(&scene, fresh_first, snapshot, camera, 0.002, 5.0)
            .expect("renders");
        assert_eq!(fresh.take_times().redrawn, whole);
        if *full {
            assert_eq!(redrawn, whole, "frame {k} must be redrawn whole");
        } else {
            assert!(
                redrawn > 0 && redrawn < whole * 3 / 4,
                "frame {k} redrew {redrawn} of {whole} pixels"
            );
        }
        let differ = got.iter().zip(&expected).filter(|(a, b)| a != b).count();
        assert!(
            differ == 0,
            "frame {k}: {differ} bytes differ from the frame drawn whole"
        );
    }
}

/// Partial redraw along a motion, at `forcetrack render`'s size and camera: 24 frames of the
/// arm swinging through every joint, the arrow and the markers changing with it, drawn by one
/// renderer (in part from the second frame on), are each the same to the byte as the frame
/// drawn whole by a second renderer (which draws a frame from a nudged camera between them, so
/// that each is redrawn whole). The arm's base runs out of the bottom of the frame, so the
/// redrawn rectangle ends at the frame's edge. (Scissoring the draws to the rectangle changes
/// one pixel at its bottom-right corner in some of fig10's frames, not in these.)
#[test]
fn a_moving_arm_redrawn_in_part_is_the_arm_drawn_whole() {
    let (w, h) = (1280, 720);
    let (Some(mut r), Some(mut reference)) = (renderer(w, h), renderer(w, h)) else {
        return;
    };
    let (scene, first, base, _) = fixed_scene(&mut r);
    let reference_first = reference.load_scene(&scene);
    // `forcetrack render`'s camera (crates/forcetrack/src/cli/render.rs), on the tool's region.
    let (center, extent) = scene.bounds(&base.body_poses);
    let focus = Point3::from(base.tool_tip.coords * 0.6 + center.coords * 0.4);
    let camera = Camera::framing(View::ThreeQuarter, focus, extent.clamp(0.3, 1.5) * 0.8);
    let model = arm();
    let nudged = Camera {
        eye: camera.eye + Vector3::new(1e-4, 0.0, 0.0),
        ..camera
    };
    let whole = u64::from(w * h);
    let mut partial = 0;
    for k in 0..24 {
        let s = (f64::from(k) * 0.4).sin();
        let q: Vec<f64> = Q0
            .iter()
            .enumerate()
            .map(|(j, a)| a + 0.04 * s * (1.0 + j as f64 * 0.3))
            .collect();
        let force = 50.0 + 15.0 * s;
        let snapshot = Snapshot {
            body_poses: model.body_poses(&q),
            desired: base.desired + Vector3::new(0.0, 0.01 * s, 0.01 * s),
            force: Vector3::new(-force, 0.0, 2.0 * s),
            measured_force: force,
            ..base.clone()
        };
        let got = r
            .render(&scene, first, &snapshot, &camera, 0.002, 5.0)
            .expect("renders");
        if r.take_times().redrawn < whole {
            partial += 1;
        }
        reference
            .render(&scene, reference_first, &snapshot, &nudged, 0.002, 5.0)
            .expect("renders");
        reference.take_times();
        let expected = reference
            .render(&scene, reference_first, &snapshot, &camera, 0.002, 5.0)
            .expect("renders");
        assert_eq!(
            reference.take_times().redrawn,
            whole,
            "frame {k}: reference drawn whole"
        );
        let differ = got.iter().zip(&expected).filter(|(a, b)| a != b).count();
        assert!(
            differ == 0,
            "frame {k}: {differ} bytes differ from the frame drawn whole"
        );
    }
    assert_eq!(partial, 23, "every frame after the first redrawn in part");
}

#[test]
fn markers_land_where_their_points_project() {
    // Close up (0.24 m away, 0.7 mm a pixel), so that the 4 mm marker covers ~11 pixels.
    let Some(mut r) = renderer(320, 240) else {
        return;
    };
    let scene = Scene::default();
    let first = r.load_scene(&scene);
    let camera = Camera::framing(View::ThreeQuarter, Point3::new(0.3, 0.0, 0.4), 0.1);
    let far_behind = camera.eye + (camera.eye - camera.target) * 10.0;
    for p in [
        Point3::new(0.3, 0.0, 0.4),
        Point3::new(0.33, 0.01, 0.42),
        Point3::new(0.28, -0.02, 0.39),
    ] {
        let snapshot = Snapshot {
            tool_tip: p,
            desired: far_behind,
            compliant: far_behind,
            ..Snapshot::default()
        };
        let rgba = r
            .render(&scene, first, &snapshot, &camera, 0.002, 5.0)
            .expect("renders");
        let (x, y, _) = camera
            .project(&p, 320, 240)
            .expect("in front of the camera");
        let px = |x: f64, y: f64| {
            let i = (y as usize * 320 + x as usize) * 4;
            [rgba[i], rgba[i + 1], rgba[i + 2]]
        };
        let c = px(x, y);
        // Red dominant (the lit sphere has a specular highlight at its centre).
        let red = c[0] > 150 && c[0] > c[1].saturating_add(60) && c[0] > c[2].saturating_add(60);
        assert!(
            red,
            "no red marker at the projection ({x:.1}, {y:.1}) of {p}: {c:?}"
        );
        let bg = px((x + 25.0).min(319.0), y);
        assert!(
            bg[0] < 250 && bg[1] > 200,
            "background expected 25 px away: {bg:?}"
        );
    }
}

fn ffprobe(path: &Path, entry: &str) -> Option<String> {
    let out = std::process::Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-count_frames",
            "-select_streams",
            "v:0",
            "-show_entries",
            entry,
            "-of",
            "default=noprint_wrappers=1:nokey=1",
        ])
        .arg(path)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

#[test]
fn a_two_second_render_makes_a_decodable_mp4_and_leaves_the_run_unchanged() {
    if renderer(16, 16).is_none() {
        return;
    }
    if std::process::Command::new("ffprobe")
        .arg("-version")
        .output()
        .is_err()
    {
        assert!(
            std::env::var_os("CI").is_none(),
            "ffmpeg/ffprobe must be installed in CI"
        );
        eprintln!("\n*** SKIPPED mp4 test: ffprobe not found (apt-get install ffmpeg) ***\n");
        return;
    }
    let dir = temp_dir("mp4");
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenarios/fig06.toml");
    let (video, csv) = (dir.join("fig06.mp4"), dir.join("render.csv"));
    let (ok, out, err) = forcetrack(&[
        "render",
        scenario.to_str().expect("utf-8"),
        "--duration",
        "2",
        "--size",
        "160x120",
        "--fps",
        "30",
        "--out",
        video.to_str().expect("utf-8"),
        "--csv",
        csv.to_str().expect("utf-8"),
        "--quiet",
    ]);
    assert!(ok, "{out}{err}");
    assert_eq!(
        ffprobe(&video, "stream=nb_read_frames").as_deref(),
        Some("60")
    );
    assert_eq!(
        ffprobe(&video, "stream=width,height").as_deref(),
        Some("160\n120")
    );
    let duration: f64 = ffprobe(&video, "format=duration")
        .expect("duration")
        .parse()
        .expect("number");
    assert!((duration - 2.0).abs() < 0.05, "duration {duration} s");
    // The same 2 s without rendering: the CSV is byte-identical.
    let (ok, _, err) = forcetrack(&[
        "run",
        scenario.to_str().expect("utf-8"),
        "--duration",
        "2",
        "--out",
        dir.join("plain").to_str().expect("utf-8"),
        "--quiet",
    ]);
    assert!(ok, "{err}");
    let plain = std::fs::read(dir.join("plain/run.csv")).expect("csv");
    assert!(
        plain == std::fs::read(&csv).expect("render csv"),
        "rendering changed the simulation"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bench_reports_the_render_cost() {
    if renderer(16, 16).is_none() {
        return;
    }
    let (ok, out, err) = forcetrack(&["bench", "--json", "--render", "3", "--size", "320x180"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert!(v["render_ms_per_frame"].as_f64().expect("timed") > 0.0);
}

#[cfg(feature = "bundled-encoder")]
#[test]
fn the_bundled_encoder_writes_a_decodable_mp4() {
    use forcetrack::render::video::Mp4Writer;
    let dir = temp_dir("bundled");
    let path = dir.join("bars.mp4");
    let mut w = Mp4Writer::Bundled(Box::new(
        forcetrack::render::video::BundledWriter::new(&path, 64, 48, 10).expect("encoder"),
    ));
    for k in 0..20u8 {
        let frame: Vec<u8> = (0..64 * 48)
            .flat_map(|i| [(i % 64) as u8 * 4, k * 12, 128])
            .collect();
        w.write(&frame).expect("frame");
    }
    assert_eq!(w.finish().expect("finish"), 20);
    if std::process::Command::new("ffprobe")
        .arg("-version")
        .output()
        .is_ok()
    {
        assert_eq!(
            ffprobe(&path, "stream=nb_read_frames").as_deref(),
            Some("20")
        );
        assert_eq!(ffprobe(&path, "stream=codec_name").as_deref(), Some("h264"));
    }
    std::fs::remove_dir_all(&dir).ok();
}
