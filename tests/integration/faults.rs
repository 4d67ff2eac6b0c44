//! Injected faults (`[[faults]]`, `forcetrack_sim::faults`): each kind does what its docs
//! say, the controller never consumes a bad reading, and a run that must stop stops cleanly
//! with its log. Each case is the flat wall of fig06 cut to 3 s, the fault at 1.5 s (the
//! force settled at f_d since ≈ 0.3 s).

use std::path::Path;

use forcetrack::sim::metrics::compute;
use forcetrack::sim::runner::{RunLog, run};
use forcetrack::sim::scenario::Scenario;

const F_D: f64 = 50.0;

/// fig06's text with its wall paths made absolute, to be edited and written elsewhere.
fn fig06_text() -> String {
    let root = env!("CARGO_MANIFEST_DIR");
    std::fs::read_to_string(Path::new(root).join("assets/scenarios/fig06.toml"))
        .expect("fig06")
        .replace("../walls/", &format!("{root}/assets/walls/"))
}

/// Whether every step in `[from, to)` reads the force within `tol` of f_d.
fn at_f_d(log: &RunLog, from: f64, to: f64, tol: f64) -> bool {
    window(log, from, to)
        .iter()
        .all(|r| (r.force - F_D).abs() < tol)
}

/// fig06 cut to 3 s with `extra` TOML appended (faults, watchdog keys).
fn with_faults(tag: &str, extra: &str) -> (forcetrack::sim::scenario::LoadedScenario, RunLog) {
    let text = fig06_text().replace("duration = 10.0", "duration = 3.0");
    let dir = std::env::temp_dir().join(format!("forcetrack-faults-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("fault.toml");
    std::fs::write(&path, format!("{text}\n{extra}\n")).expect("write");
    let loaded = Scenario::load(&path).expect("loads");
    let log = run(&loaded, &mut |_| {}).expect("runs");
    (loaded, log)
}

fn window(log: &RunLog, from: f64, to: f64) -> Vec<&forcetrack::sim::runner::Row> {
    log.rows
        .iter()
        .filter(|r| r.t >= from && r.t < to)
        .collect()
}

/// The true contact force along the axis on the flat wall, k_e·depth.
fn true_force(r: &forcetrack::sim::runner::Row) -> f64 {
    r.wall_stiffness * r.depth
}

#[test]
fn dropout_holds_the_last_reading_then_the_watchdog_stops() {
    let (_, log) = with_faults(
        "drop",
        "[[faults]]\nkind = \"sensor-dropout\"\nstart = 1.5\nduration = 0.03\n",
    );
    assert!(log.stats.complete);
    let held = window(&log, 1.5, 1.53);
    let before = window(&log, 1.499, 1.5)[0].force;
    assert!(held.iter().all(|r| r.force == before), "not held");
    // Longer than watchdog.hold_bad_readings_for (0.05 s): stopped 0.05 s after the start.
    let (_, log) = with_faults(
        "drop-long",
        "[[faults]]\nkind = \"sensor-dropout\"\nstart = 1.5\nduration = 0.5\n",
    );
    assert!(!log.stats.complete);
    let reason = log.stats.stop_reason.clone().expect("a reason");
    assert!(
        reason.contains("missing") && reason.contains("0.05 s"),
        "{reason}"
    );
    let last = log.rows.last().expect("rows").t;
    assert!((last - 1.55).abs() <= 2e-3, "stopped at {last}");
}

#[test]
fn nan_and_infinite_readings_never_reach_the_controller() {
    for kind in ["sensor-nan", "sensor-infinite"] {
        let (_, log) = with_faults(
            kind,
            &format!("[[faults]]\nkind = \"{kind}\"\nstart = 1.5\nduration = 0.02\n"),
        );
        assert!(log.stats.complete, "{kind}: {:?}", log.stats.stop_reason);
        assert!(
            log.rows
                .iter()
                .all(|r| r.force.is_finite() && r.offset.iter().all(|o| o.is_finite()))
        );
        // The force stayed at f_d (the reading held over 20 ms of steady contact).
        assert!(at_f_d(&log, 1.5, 1.6, 1e-3));
        // With no hold allowed, the first bad reading stops the run.
        let (_, log) = with_faults(
            &format!("{kind}-stop"),
            &format!(
                "[watchdog]\nhold_bad_readings_for = 0.0\n[[faults]]\nkind = \"{kind}\"\nstart = 1.5\nduration = 0.02\n"
            ),
        );
        assert!(!log.stats.complete);
        assert!(
            log.stats
                .stop_reason
                .expect("reason")
                .contains("non-finite")
        );
    }
}

#[test]
fn a_stuck_reading_is_frozen() {
    let (_, log) = with_faults(
        "stuck",
        "[[faults]]\nkind = \"sensor-stuck\"\nstart = 0.05\nduration = 0.1\n",
    );
    // During the impact transient the true force moves by tens of newtons; the reading not.
    let w = window(&log, 0.05, 0.15);
    assert!(w.iter().all(|r| r.force == w[0].force));
    let spread = w
        .iter()
        .map(|r| true_force(r))
        .fold(f64::NEG_INFINITY, f64::max)
        - w.iter()
            .map(|r| true_force(r))
            .fold(f64::INFINITY, f64::min);
    assert!(spread > 1.0, "the true force did not move: {spread}");
    assert!(log.stats.complete);
}

/// A bias b on the reading along the axis: the controller tracks the biased reading at f_d,
/// so the true force settles at f_d − b_axis (b = +2 N on world x, the axis into the wall
/// being +x and f compressive: the reading is 2 N low, the true force 2 N high). After
/// 0.5 s (20 τ) the error is below 1e-3 N.
#[test]
fn a_bias_step_passes_into_the_true_force() {
    let (_, log) = with_faults(
        "bias",
        "[[faults]]\nkind = \"sensor-bias\"\nstart = 1.5\nduration = 1.0\nbias = [2.0, 0.0, 0.0]\n",
    );
    assert!(log.stats.complete);
    for r in window(&log, 2.0, 2.5) {
        assert!((r.force - F_D).abs() < 1e-3, "reading {}", r.force);
        assert!(
            (true_force(r) - (F_D + 2.0)).abs() < 1e-2,
            "true {}",
            true_force(r)
        );
    }
}

#[test]
fn saturation_clamps_the_reading_and_the_loop_pushes() {
    let (_, log) = with_faults(
        "sat",
        "[[faults]]\nkind = \"sensor-saturation\"\nstart = 1.5\nduration = 0.1\nlimit = 45.0\n",
    );
    assert!(log.stats.complete);
    let w = window(&log, 1.5, 1.6);
    assert!(w.iter().all(|r| r.force <= 45.0 + 1e-12));
    // The reading stays 5 N short, so the integrating loop drives the true force past f_d.
    let peak = w.iter().map(|r| true_force(r)).fold(0.0, f64::max);
    assert!(peak > F_D + 5.0, "true force peak {peak}");
    // And recovers after it.
    assert!(at_f_d(&log, 2.5, 3.0, 1e-2));
}

/// A weak elbow (5 N·m for 0.3 s, where holding the arm against the wall takes more): the
/// arm gives way (it drops along the motion axis by centimetres and loses the wall) and the
/// force leaves f_d by far more than in the fault-free run; once the motor is back the force
/// returns to within 0.05 N of f_d by 0.9 s later (the friction estimate, which saw the arm
/// catching up with its motion, still carries a 0.01 N transient then).
#[test]
fn a_weak_motor_gives_way_and_recovers() {
    let (loaded, log) = with_faults(
        "weak",
        "[[faults]]\nkind = \"weak-motor\"\nstart = 1.5\nduration = 0.3\njoint = \"elbow\"\nmax_torque = 5.0\n",
    );
    assert!(log.stats.complete, "{:?}", log.stats.stop_reason);
    let worst = window(&log, 1.5, 1.9)
        .iter()
        .map(|r| (r.force - F_D).abs())
        .fold(0.0, f64::max);
    assert!(worst > 10.0, "the capped elbow held: {worst} N");
    assert!(at_f_d(&log, 2.7, 3.0, 5e-2));
    let _ = compute(&loaded, &log);
    // A joint that is not in the arm is refused at load, naming the key.
    let text = fig06_text();
    let dir = std::env::temp_dir().join(format!("forcetrack-faults-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("bad.toml");
    std::fs::write(
        &path,
        format!("{text}\n[[faults]]\nkind = \"weak-motor\"\nstart = 1.0\nduration = 0.1\njoint = \"knee\"\nmax_torque = 1.0\n"),
    )
    .expect("write");
    let err = Scenario::load(&path).expect_err("refused").to_string();
    assert!(
        err.contains("faults[0].joint") && err.contains("knee"),
        "{err}"
    );
    std::fs::write(
        &path,
        format!("{text}\n[[faults]]\nkind = \"sensor-bias\"\nstart = 1.0\nduration = 0.1\n"),
    )
    .expect("write");
    let err = Scenario::load(&path).expect_err("refused").to_string();
    assert!(
        err.contains("faults[0].bias") && err.contains("required"),
        "{err}"
    );
}

/// The wall retreats 8 mm (more than the 5 mm penetration) for 0.3 s: contact is lost, the
/// controller follows the wall in, and after the wall returns the force settles back at f_d.
#[test]
fn a_retreating_wall_loses_contact_and_comes_back() {
    let (_, log) = with_faults(
        "retreat",
        "[[faults]]\nkind = \"wall-retreat\"\nstart = 1.5\nduration = 0.3\ndistance = 0.008\n",
    );
    assert!(log.stats.complete, "{:?}", log.stats.stop_reason);
    let lost = window(&log, 1.5, 1.8)
        .iter()
        .filter(|r| r.depth <= 0.0)
        .count();
    assert!(lost > 0, "contact never lost");
    assert!(at_f_d(&log, 2.7, 3.0, 1e-2));
}

/// The bundled example ends, stopped by its last dropout, with its log and never a panic.
#[test]
fn bundled_faults_scenario_ends_with_its_log() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenarios/fig10_faults.toml");
    let loaded = Scenario::load(&path).expect("loads");
    let log = run(&loaded, &mut |_| {}).expect("runs");
    assert!(!log.stats.complete);
    assert!(
        log.stats
            .stop_reason
            .clone()
            .expect("reason")
            .contains("missing")
    );
    assert!((log.rows.last().expect("rows").t - 9.55).abs() <= 2e-3);
    let m = compute(&loaded, &log);
    assert!(!m.complete && m.physics_steps == log.rows.len());
}

/// A wall that retreats beyond `watchdog.max_offset` is an offset limit reached, not a
/// divergence: the contact is lost (`e_f = f_d`), the filter follows at a steady rate.
#[test]
fn a_wall_retreat_beyond_the_offset_limit_is_not_a_divergence() {
    use forcetrack::sim::runner::StopReason;
    let (_, log) = with_faults(
        "retreat",
        "[[faults]]\nkind = \"wall-retreat\"\nstart = 1.0\nduration = 5.0\ndistance = 0.2\n",
    );
    assert!(!log.stats.complete);
    assert!(
        matches!(
            log.stats.stop,
            Some(StopReason::OffsetLimit { axis: 0, limit, .. }) if limit == 0.1
        ),
        "{:?}",
        log.stats.stop
    );
    let reason = log.stats.stop_reason.clone().expect("a reason");
    assert!(
        reason.starts_with("compliant offset |x_dc| = 1.000e-1 m on the x axis reached")
            && reason.contains("not a divergence")
            && reason.contains("the stability check predicted a stable loop"),
        "{reason}"
    );
}
