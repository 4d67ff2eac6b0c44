//! The surface frame on the bundled curved parts: each scenario run on the arm and graded
//! through the same metric code as `forcetrack run` ([`surface_verdict`] against
//! [`surface_targets`]), with the targets: at 2 ms control, f_d = 50 N, k_e = 1e4 N/m,
//! 5 cm/s, max |f_d − N| in motion ≤ 0.5 N (1 % of f_d; 1.0 N on the freeform mesh), RMS ≤
//! 0.05 N, the estimated normal within 1° RMS of the true one, the tool tilt ≤ 2° where it
//! follows the normal, the path deviation ≤ 1 mm RMS, no contact lost. The tolerances are the
//! targets themselves: nothing is loosened for the test.

use std::path::{Path, PathBuf};

use forcetrack::report::{SurfaceTargets, surface_targets, surface_verdict};
use forcetrack::sim::edit::{Edits, Source};
use forcetrack::sim::metrics::{Metrics, compute};
use forcetrack::sim::runner::run;
use forcetrack::sim::scenario::LoadedScenario;
use forcetrack::sim::task::Orientation;

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/scenarios")
        .join(format!("{name}.toml"))
}

/// A bundled scenario with `overrides` (dotted keys, TOML values), run to the end.
fn run_edited(name: &str, overrides: &[(&str, toml::Value)]) -> (LoadedScenario, Metrics) {
    let edits = Edits {
        overrides: overrides
            .iter()
            .map(|(k, v)| ((*k).to_string(), v.clone()))
            .collect(),
        ..Edits::default()
    };
    let loaded = edits
        .load(Source::File(&scenario(name)))
        .expect("bundled scenario loads");
    let log = run(&loaded, &mut |_| {}).expect("runs");
    let m = compute(&loaded, &log);
    (loaded, m)
}

/// The scenario meets its surface targets.
fn meets_targets(name: &str) -> Metrics {
    meets_targets_with(name, &[])
}

/// The scenario with `overrides` meets its surface targets.
fn meets_targets_with(name: &str, overrides: &[(&str, toml::Value)]) -> Metrics {
    let (loaded, m) = run_edited(name, overrides);
    let tilt = loaded.scenario().task.orientation == Orientation::Normal;
    let (ok, why) = surface_verdict(&m, &surface_targets(&loaded), tilt).expect("surface frame");
    assert!(ok, "{name}: surface targets not met: {why}");
    assert!(m.complete, "{name}: {:?}", m.stop_reason);
    m
}

#[test]
fn convex_cylinder_over_a_quarter_arc() {
    let m = meets_targets("cylinder_convex");
    // The tool turned with the part: the true normal swept 90° under it.
    assert!(m.surface.max_tilt_motion_deg.is_some_and(|t| t < 2.0));
}

#[test]
fn inside_of_a_pipe() {
    meets_targets("pipe_concave");
}

#[test]
fn sphere_cap_raster() {
    meets_targets("dome_raster");
}

#[test]
fn sinusoidal_wave() {
    meets_targets("wave");
}

/// μ = 0.1 (`wall.friction`), the same `[controller]` and targets: the friction removed from
/// the force along the tool's measured sliding direction, the estimate held while the tool
/// is at rest, the tool turned by the acceleration-limited servo.
#[test]
fn with_friction_the_curved_parts_meet_the_same_targets() {
    let mu = [("wall.friction", toml::Value::Float(0.1))];
    for name in ["cylinder_convex", "pipe_concave", "dome_raster", "wave"] {
        let m = meets_targets_with(name, &mu);
        // The friction was there: μ·N = 5 N along the path.
        let friction = m.surface.max_tangential_force_motion_n.unwrap_or(0.0);
        assert!(
            (friction - 5.0).abs() < 0.5,
            "{name}: friction {friction} N"
        );
    }
}

/// The freeform mesh at μ = 0.1 against the freeform targets, the tilt (≤ 2°) included: the
/// probe before the path (`[task.path] probe`) slides the tool so that the path begins from a
/// normal read with the friction removed (without it the tool began the path 5.2° off, the
/// estimate held from the impact at the friction cone's edge).
#[test]
fn with_friction_the_freeform_mesh_meets_its_targets() {
    let m = meets_targets_with("freeform", &[("wall.friction", toml::Value::Float(0.1))]);
    assert!(
        m.surface.max_tilt_motion_deg.is_some_and(|t| t <= 2.0),
        "{:?}",
        m.surface
    );
}

#[test]
fn fig10_burr_in_the_surface_frame() {
    // The target for the burr as a surface-frame task: normal-force max ≤ 0.5 N, at
    // μ = 0 and at μ = 0.1 (there the friction the normal estimate measures is removed from
    // what the law's wall observer reads: its power, −μ·v, would feed a wall rate forward as
    // the tool's speed jumps at the burr's far edge).
    for mu in [0.0, 0.1] {
        let m = meets_targets_with(
            "fig10_surface",
            &[("wall.friction", toml::Value::Float(mu))],
        );
        let e = m.surface.max_normal_force_error_motion_n;
        assert!(e.is_some_and(|e| e <= 0.5), "mu = {mu}: {e:?}");
    }
}

/// The freeform mesh (Bullet's terrain, read as the smooth surface it samples), graded against
/// the freeform targets (1.0 N max; the normal, the tilt, the path and the contact as on the
/// analytic parts).
#[test]
fn freeform_mesh() {
    let loaded = forcetrack::sim::scenario::Scenario::load(&scenario("freeform")).expect("loads");
    assert_eq!(surface_targets(&loaded), SurfaceTargets::FREEFORM);
    meets_targets("freeform");
}

/// The same scenario pressed along the fixed axis instead (its `[task.path]` and the
/// orientation's following removed): the fixed frame cannot describe a curved part — on the
/// wave the normal force misses the 0.5 N target many times over.
#[test]
fn the_fixed_frame_misses_the_wave() {
    let walls = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/walls");
    let text = std::fs::read_to_string(scenario("wave")).expect("read");
    let (head, tail) = text.split_at(text.find("[task.path]").expect("a path"));
    let tail = &tail[tail.find("[controller]").expect("a controller")..];
    let fixed = format!("{head}{tail}")
        .replace("frame = \"surface\"\n", "")
        .replace("orientation = \"normal\"\n", "")
        .replace("orientation_rate = 1.5\n", "")
        .replace("orientation_acceleration = 10.0\n", "")
        .replace("../walls/", &format!("{}/", walls.display()));
    let dir = crate::temp_dir("surface-fixed-wave");
    let path = dir.join("wave_fixed.toml");
    std::fs::write(&path, fixed).expect("write");
    let loaded = forcetrack::sim::scenario::Scenario::load(&path).expect("loads");
    assert!(loaded.surface_path().is_none());
    let log = run(&loaded, &mut |_| {}).expect("runs");
    let m = compute(&loaded, &log);
    assert_eq!(m.surface.frame, "fixed");
    let max = m
        .surface
        .max_normal_force_error_motion_n
        .unwrap_or(f64::INFINITY);
    assert!(
        max > 1.0,
        "the fixed frame on the wave: max |f_d − N| = {max} N"
    );
}
