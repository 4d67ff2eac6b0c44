//! The wrist sensor as on a real robot (issue 21): the payload's weight and inertia in the
//! reading, its compensation, the frames of the logged wrenches, and the bundled
//! `fig10_real_sensor` (release mode: ~0.3 s a run).

use std::path::{Path, PathBuf};

use crate::temp_dir;

use forcetrack::report::real_sensor_verdict;
use forcetrack::sim::edit::{Edits, Source};
use forcetrack::sim::metrics::{Metrics, compute};
use forcetrack::sim::runner::{RunLog, run};
use forcetrack::sim::scenario::Scenario;

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/scenarios")
        .join(format!("{name}.toml"))
}

/// fig10's text with `tool` added to its `[tool]` section (its wall by absolute path).
fn fig10_text(tool: &str) -> String {
    let walls = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/walls");
    std::fs::read_to_string(scenario("fig10"))
        .expect("read")
        .replace("../walls/", &format!("{}/", walls.display()))
        .replace(
            "sensor_link = \"ft_sensor\"\n",
            &format!("sensor_link = \"ft_sensor\"\n{tool}\n"),
        )
}

/// fig10 with `tool` added to its `[tool]` section and `sensor` as its `[sensor]`, run.
fn fig10_with(tag: &str, tool: &str, sensor: &str) -> (Metrics, RunLog) {
    let text = fig10_text(tool) + "\n[sensor]\n" + sensor;
    let dir = temp_dir(&format!("sensor-{tag}"));
    let path = dir.join("fig10.toml");
    std::fs::write(&path, text).expect("write");
    let loaded = Scenario::load(&path).expect("loads");
    let log = run(&loaded, &mut |_| {}).expect("runs");
    let m = compute(&loaded, &log);
    std::fs::remove_dir_all(&dir).ok();
    (m, log)
}

const TOOL: &str = "mass = 1.2\ncom = [0.04, 0.0, 0.045]";

/// The bundled scenario meets issue 21's targets: max |e_f| in motion ≤ 1.0 N, RMS ≤ 0.1 N
/// (measured: 0.97 N, 0.073 N, with its 1-period latency), with no contact lost.
#[test]
fn fig10_real_sensor_meets_its_targets() {
    let loaded = Scenario::load(&scenario("fig10_real_sensor")).expect("loads");
    let m = compute(&loaded, &run(&loaded, &mut |_| {}).expect("runs"));
    let (ok, why) = real_sensor_verdict("fig10_real_sensor", &m).expect("graded");
    assert!(ok, "targets not met: {why}\n{m:#?}");
}

/// fig10 with the 1.2 kg tool (4 cm COM offset), noise-free: identified compensation with its
/// inertial force meets max |e_f| in motion ≤ 0.6 N (measured 0.42 N, fig10's own 0.42 N).
/// Without compensation, or with the weight alone removed, the tool's inertial force
/// `m·a` (100 m/s² in the first impact: 120 N) enters the force loop and the run diverges:
/// the contact never settles (the force swings by ±130 N) and the watchdog stops the run
/// before fig10's motion starts at 1 s. When it trips is the instant a growing oscillation
/// first passes `watchdog.max_offset`, which moves with the last bits of the arithmetic:
/// measured 0.25 s and 0.10 s with the per-link `Jᵀ·M·J` mass matrix, 0.46 s and 0.10 s with
/// the composite-rigid-body one (the two runs agree to 1e-9 until 0.12 s, then part).
#[test]
fn the_identified_payload_keeps_fig10_and_its_absence_diverges() {
    let (m, _) = fig10_with(
        "identified",
        TOOL,
        "compensation = \"identified\"\ninertial_compensation = true",
    );
    assert!(m.complete, "{:?}", m.stop_reason);
    let max = m.max_force_error_motion_n.expect("motion");
    assert!(max <= 0.6, "max |e_f| in motion {max} N");
    for (tag, sensor) in [
        ("none", ""),
        ("gravity-only", "compensation = \"identified\""),
    ] {
        let (m, log) = fig10_with(tag, TOOL, sensor);
        assert!(!m.complete, "{tag}: expected the watchdog to stop it");
        let end = log.rows.last().expect("rows").t;
        assert!(
            end < 1.0,
            "{tag}: stopped at {end} s, after the motion's start"
        );
    }
}

/// Ideal compensation removes exactly what the payload added: at every step the compensated
/// wrench equals the true contact wrench within round-off (1e-9 of the largest true force;
/// the payload's wrench reaches 150 N in the impact), in the sensor frame. And at the start,
/// at rest, the raw reading is the weight: `F_z = −m·g`.
#[test]
fn ideal_compensation_leaves_the_contact_wrench() {
    let (m, log) = fig10_with(
        "ideal",
        "payload = \"urdf\"",
        "compensation = \"ideal\"\nframe = \"sensor\"",
    );
    assert!(m.complete);
    let scale = log
        .rows
        .iter()
        .flat_map(|r| r.wrench.truth[..3].iter().map(|v| v.abs()))
        .fold(0.0, f64::max);
    for r in &log.rows {
        for i in 0..6 {
            let d = (r.wrench.compensated[i] - r.wrench.truth[i]).abs();
            assert!(d <= 1e-9 * scale, "t = {}: axis {i} off by {d}", r.t);
        }
    }
    // The srs7's URDF payload: 0.5 kg; the sensor frame's axes at t = 0 are the world's
    // turned, so compare the norm of the force: m·g.
    let f0 = &log.rows[0].wrench.raw;
    let weight = (f0[0].powi(2) + f0[1].powi(2) + f0[2].powi(2)).sqrt();
    assert!((weight - 0.5 * 9.81).abs() < 1e-9, "{weight}");
}

/// The frames of the logged wrench: the contact force acts at the ball's surface along the
/// (frictionless) normal, through the ball centre, so about the tool point (the ball centre)
/// its torque vanishes (≤ 1e-9 N·m per N of force), while about the sensor origin it is
/// `(p − o) × F`, the 0.135 m lever arm from the sensor to the ball centre (along the tool axis).
#[test]
fn the_tool_frame_moves_the_torque_to_the_ball_centre() {
    let (_, tool) = fig10_with("tool-frame", "", "frame = \"tool\"");
    let (_, sensor) = fig10_with("sensor-frame", "", "frame = \"sensor\"");
    let mut checked = 0;
    for (rt, rs) in tool.rows.iter().zip(&sensor.rows) {
        let ft = &rt.wrench.truth;
        let f = (ft[0].powi(2) + ft[1].powi(2) + ft[2].powi(2)).sqrt();
        if f < 10.0 {
            continue;
        }
        let tau_tool = (ft[3].powi(2) + ft[4].powi(2) + ft[5].powi(2)).sqrt();
        assert!(tau_tool <= 1e-9 * f, "t = {}: {tau_tool} N·m", rt.t);
        // About the sensor origin: the force across the tool axis times the lever arm.
        let fs = &rs.wrench.truth;
        let tau_sensor = (fs[3].powi(2) + fs[4].powi(2) + fs[5].powi(2)).sqrt();
        let across = (fs[0].powi(2) + fs[1].powi(2)).sqrt();
        let lever = 0.035 + 0.10;
        assert!(
            (tau_sensor - across * lever).abs() <= 1e-6 * f,
            "t = {}: {tau_sensor} against {}",
            rs.t,
            across * lever
        );
        checked += 1;
    }
    assert!(checked > 1000, "only {checked} steps in contact");
}

/// Bad payload input names the file and the key.
#[test]
fn a_bad_payload_names_the_key() {
    for (tool, key) in [
        ("mass = -1.0", "tool.mass"),
        (
            "mass = 1.0\ninertia = [1.0, 0.1, 0.1, 0.0, 0.0, 0.0]",
            "tool.inertia",
        ),
        ("payload = \"heavy\"", "payload"),
    ] {
        let dir = temp_dir(&format!("sensor-bad-{}", key.replace('.', "-")));
        let text = fig10_text(tool);
        let path = dir.join("bad.toml");
        std::fs::write(&path, text).expect("write");
        let e = Scenario::load(&path).expect_err("refused").to_string();
        assert!(e.contains("bad.toml") && e.contains(key), "{e}");
    }
}

/// `[tool] mass / com` replace the URDF's payload in the multibody too: the sensor's body
/// weighs the URDF's body less its 0.5 kg payload plus the 1.2 kg tool, and its centre of
/// mass moves accordingly (first moments add: `M'·c' = M·c − m_u·c_u + m·c_t`, body frame).
#[test]
fn a_payload_override_is_carried_by_the_arm() {
    let plain = Scenario::load(&scenario("fig10")).expect("loads");
    let heavy = Scenario::load(&scenario("fig10_real_sensor")).expect("loads");
    let b = plain.sensor_frame().body;
    let (before, after) = (&plain.model().bodies[b], &heavy.model().bodies[b]);
    assert!(
        (after.mass - (before.mass - 0.5 + 1.2)).abs() < 1e-12,
        "{}",
        after.mass
    );
    let urdf = plain.model().frame("ft_sensor").expect("sensor").pose;
    let c_u = urdf * forcetrack::sim::nalgebra::Point3::new(0.0, 0.0, 0.04875);
    let c_t = urdf * forcetrack::sim::nalgebra::Point3::new(0.04, 0.0, 0.045);
    let moment = before.com * before.mass - c_u.coords * 0.5 + c_t.coords * 1.2;
    assert!(
        (after.com * after.mass - moment).norm() < 1e-12,
        "{}",
        after.com
    );
    let p = heavy.payload().expect("a payload");
    assert!(p.mass == 1.2 && plain.payload().is_none());
}

/// A late reading paired with the current encoder position reads, to the wall observer, as a
/// wall moving by the tool's motion over the delay: with `timestamped = false` the same
/// scenario misses its targets by far (measured 3.3 N), so the time stamps are what lets the
/// 1-period latency through. At zero latency the flag changes nothing, bit for bit.
#[test]
fn time_stamped_readings_pair_the_late_force_with_its_position() {
    let edited = |latency: i64, timestamped: bool| {
        let edits = Edits {
            overrides: [
                ("sensor.latency", toml::Value::Integer(latency)),
                ("sensor.timestamped", toml::Value::Boolean(timestamped)),
            ]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect(),
            ..Edits::default()
        };
        let loaded = edits
            .load(Source::File(&scenario("fig10_real_sensor")))
            .expect("loads");
        let log = run(&loaded, &mut |_| {}).expect("runs");
        (compute(&loaded, &log), log)
    };
    let (untimed, _) = edited(1, false);
    let max = untimed.max_force_error_motion_n.unwrap_or(f64::INFINITY);
    assert!(max > 2.0, "a late force beside a current position: {max} N");
    let ((_, a), (_, b)) = (edited(0, true), edited(0, false));
    // Compared through their printed form: the rows hold NaN (columns a fixed-frame run leaves
    // undefined), which `==` never equates.
    assert_eq!(a.rows.len(), b.rows.len());
    assert!(
        format!("{:?}", a.rows) == format!("{:?}", b.rows),
        "timestamped changes nothing without latency"
    );
}
