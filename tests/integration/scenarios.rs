//! The paper's simulations on the 7-DoF arm, end to end (release mode: ~0.5 s each).
//!
//! Targets are the reproduction issue's, reached by a prototype of this loop; each test
//! states the number and checks it through `forcetrack::report::verdict`, the function the
//! `reproduce` table uses, plus the figures that matter explicitly.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use crate::{assert_close, forcetrack};

use forcetrack::control::paper::STEADY_ERROR as PAPER_STEADY_ERROR;
use forcetrack::report::verdict;
use forcetrack::sim::metrics::{Metrics, compute};
use forcetrack::sim::runner::run;
use forcetrack::sim::scenario::Scenario;

/// A bundled scenario's text with its `../walls/` paths made absolute, to be edited and
/// written elsewhere.
fn scenario_text(name: &str) -> String {
    let walls = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/walls");
    std::fs::read_to_string(scenario(name))
        .expect("read")
        .replace("../walls/", &format!("{}/", walls.display()))
}

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/scenarios")
        .join(format!("{name}.toml"))
}

/// Each bundled scenario is run once per test binary.
fn metrics(name: &str) -> Metrics {
    static CACHE: OnceLock<Mutex<HashMap<String, Metrics>>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(m) = cache.lock().expect("cache").get(name) {
        return m.clone();
    }
    let loaded = Scenario::load(&scenario(name)).expect("bundled scenario loads");
    let log = run(&loaded, &mut |_| {}).expect("runs");
    let m = compute(&loaded, &log);
    cache
        .lock()
        .expect("cache")
        .insert(name.to_string(), m.clone());
    m
}

fn check(name: &str) -> Metrics {
    let m = metrics(name);
    let (ok, why) = verdict(name, &m).expect("a paper scenario");
    assert!(ok, "{name}: targets not met: {why}\n{m:#?}");
    m
}

#[test]
fn fig05_pure_impedance_steady_error_is_eq5() {
    let m = check("fig05");
    // The claim is "> 30 N"; the closed form k·k_e/(k + k_e)·(x_d − x_e) = 18.18 N against
    // 50 N gives 31.818 N, met within 0.5 N (the arm's joints give a little under the load).
    assert!((m.steady_force_error_n.expect("hold") - 31.818).abs() <= 0.5);
}

#[test]
fn fig06_flat_wall_hold_and_slide() {
    let m = check("fig06");
    assert!((m.steady_force_error_n.expect("hold") - PAPER_STEADY_ERROR).abs() <= 1e-6);
    assert_eq!(m.steady_window_settled, Some(true));
    // The final hold settles at the same e_ss (eq. 13 holds on any wall, after the motion too).
    assert!((m.final_steady_force_error_n.expect("final hold") - PAPER_STEADY_ERROR).abs() <= 1e-6);
    // Sliding: the 3e-4 N (equivalent damping measured 2.65e-4 N).
    assert!(m.rms_force_error_motion_n.expect("motion") <= 3e-4);
    assert!(m.max_force_error_motion_n.expect("motion") <= 1e-3);
    assert!(m.max_motion_tracking_error_m.expect("motion") <= 1e-4);
    assert_eq!(m.contact_lost_s, 0.0);
}

#[test]
fn fig07_negative_stiffness_no_overshoot() {
    let m = check("fig07");
    let k = m.adapted_stiffness_steady_n_per_m.expect("defined");
    // ≈ −1.25e4 N/m: x_dc = 0.001 − 0.005 m at 50 N.
    assert!((k + 1.25e4).abs() < 0.01 * 1.25e4, "k = {k}");
    assert!(m.peak_force_n <= 50.5);
}

#[test]
fn fig08_recovers_from_the_stiffness_step() {
    let m = check("fig08");
    // Theory: τ·ln(25 N / 0.01 N) ≈ 0.20 s; the claim "settles quickly": ≤ 0.3 s.
    assert!(m.recovery_time_after_stiffness_step_s.expect("a step") <= 0.3);
}

/// The targets for the uneven walls, at 2 ms control and 1 kHz physics, with the
/// bundled `[controller]` (the same for every scenario): max |e_f| in motion ≤ 0.5 N (1 % of
/// f_d, "negligible"), RMS ≤ 0.05 N.
#[test]
fn fig10_burr_is_tracked_within_one_percent() {
    let m = check("fig10");
    assert!(m.max_force_error_motion_n.expect("motion") <= 0.5);
    assert!(m.rms_force_error_motion_n.expect("motion") <= 0.05);
    assert_eq!(m.contact_lost_motion_s, 0.0);
}

/// The same targets on the indent: its concave vertex, where the contact model blends the
/// two faces' normals within 1 mm and the sensed force direction turns flat early, left
/// 0.86 N with the direction alone; the surface observer corrects it (0.43 N).
#[test]
fn fig09_indent_is_tracked_within_one_percent() {
    let m = check("fig09");
    assert!(m.max_force_error_motion_n.expect("motion") <= 0.5);
    assert!(m.rms_force_error_motion_n.expect("motion") <= 0.05);
    assert_eq!(m.contact_lost_motion_s, 0.0);
}

/// The indent's max is not a lucky phase of the 2 ms ticks against the vertex crossing: with
/// the motion 2 % slower or faster, or starting 0.7 ms later (a third of a tick), it stays
/// within 0.5 N, and so does the burr's.
#[test]
fn fig09_and_fig10_max_holds_when_the_timing_shifts() {
    for base in ["fig09", "fig10"] {
        for (tag, start, duration) in [
            ("slow", 1.0, 8.16),
            ("fast", 1.0, 7.84),
            ("late", 1.0007, 8.0),
        ] {
            let m = variant_of(base, &format!("{base}-{tag}"), |t| {
                t.replace(
                    "start = 1.0, duration = 8.0",
                    &format!("start = {start}, duration = {duration}"),
                )
            });
            let max = m.max_force_error_motion_n.expect("motion");
            assert!(max <= 0.5, "{base} {tag}: max |e_f| {max} N");
        }
    }
}

#[test]
fn fig11_recovers_while_crossing_the_burr() {
    let m = check("fig11");
    assert!(m.recovery_time_after_stiffness_step_s.expect("a step") <= 0.3);
    assert_eq!(m.contact_lost_motion_s, 0.0);
}

/// A bundled scenario's text edited, run to the end.
fn variant_of(base: &str, tag: &str, edit: impl Fn(String) -> String) -> Metrics {
    let dir = std::env::temp_dir().join(format!("forcetrack-var-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let text = edit(scenario_text(base));
    assert!(
        text != scenario_text(base),
        "{tag}: the edit changed nothing"
    );
    let path = dir.join(format!("{base}.toml"));
    std::fs::write(&path, text).expect("write");
    let loaded = Scenario::load(&path).expect("variant loads");
    let log = run(&loaded, &mut |_| {}).expect("runs");
    let m = compute(&loaded, &log);
    assert!(m.complete, "{tag}: {:?}", m.stop_reason);
    std::fs::remove_dir_all(&dir).ok();
    m
}

/// fig10's scenario with its `[controller]` section edited (and optionally its wall's
/// stiffness or friction), run to the end.
fn fig10_variant(tag: &str, edit: impl Fn(String) -> String, wall: Option<&str>) -> Metrics {
    let dir = std::env::temp_dir().join(format!("forcetrack-var-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let mut text = edit(scenario_text("fig10"));
    if let Some(wall_text) = wall {
        let w = dir.join("wall.toml");
        let burr = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/walls/burr.toml"),
        )
        .expect("read burr");
        std::fs::write(&w, burr.replace("stiffness = 1e4", wall_text)).expect("write wall");
        let walls = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/walls");
        text = text.replace(
            &format!("{}/burr.toml", walls.display()),
            &w.display().to_string(),
        );
    }
    let path = dir.join("fig10.toml");
    std::fs::write(&path, text).expect("write");
    let loaded = Scenario::load(&path).expect("variant loads");
    let rep = loaded.stability().expect("stability check");
    assert!(loaded.predicted_stable(&rep), "{tag}: predicted unstable");
    let log = run(&loaded, &mut |_| {}).expect("runs");
    let m = compute(&loaded, &log);
    assert!(m.complete, "{tag}: {:?}", m.stop_reason);
    m
}

/// The robustness targets with the same controller: the burr on walls of 5e3, 2e4
/// and 5e4 N/m (max ≤ 2 N, stable) and with friction 0.1 (max ≤ 1.5 N).
#[test]
fn fig10_burr_other_walls_same_controller() {
    for ke in ["5e3", "2e4", "5e4"] {
        let m = fig10_variant(
            &format!("ke{ke}"),
            |t| t,
            Some(&format!("stiffness = {ke}")),
        );
        let max = m.max_force_error_motion_n.expect("motion");
        assert!(max <= 2.0, "k_e = {ke}: max |e_f| {max} N");
    }
    let m = fig10_variant("mu", |t| t, Some("stiffness = 1e4\nfriction = 0.1"));
    let max = m.max_force_error_motion_n.expect("motion");
    assert!(max <= 1.5, "friction 0.1: max |e_f| {max} N");
}

/// The equivalent damping (selectable) still lags on the slopes by its closed form
/// `b_eff·s·v/(1 + k0·k_f)` (4.87 N for 1 cm × 10 cm at 0.094 m/s), and the verdict now
/// says "differs" for it.
#[test]
fn equivalent_damping_lags_by_the_predicted_amount() {
    let m = fig10_variant(
        "eqd",
        |t| t.replace("wall-velocity-feedforward", "equivalent-damping"),
        None,
    );
    let pred = m.slope_error_prediction_n.expect("a feature");
    assert!((pred - 4.87).abs() < 0.05, "prediction {pred}");
    let max = m.max_force_error_motion_n.expect("motion");
    assert!(max >= pred && max <= 1.25 * pred, "max {max} vs {pred}");
    let (ok, why) = verdict("fig10", &m).expect("known");
    assert!(!ok && why.contains("lags"), "{why}");
}

#[test]
fn literal_law_is_stopped_by_the_watchdog() {
    let m = metrics("fig06_literal");
    assert!(!m.complete);
    let reason = m.stop_reason.expect("a reason");
    assert!(
        reason.contains("diverged") && reason.contains("predicted instability"),
        "{reason}"
    );
    assert!(
        verdict("fig06_literal", &metrics("fig06_literal"))
            .expect("known")
            .0
    );
}

#[test]
fn runs_are_bit_identical_and_the_wall_swaps_in_one_line() {
    let loaded = Scenario::load(&scenario("fig10")).expect("loads");
    let a = run(&loaded, &mut |_| {}).expect("runs").to_csv();
    let b = run(&loaded, &mut |_| {}).expect("runs").to_csv();
    assert!(a == b, "two runs of fig10 differ");
    // The burr as its exported OBJ: the same mesh, so the same run, byte for byte.
    let dir = std::env::temp_dir().join(format!("forcetrack-swap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let text = scenario_text("fig10").replace("burr.toml\"", "burr_obj.toml\"");
    let swapped = dir.join("fig10_obj.toml");
    std::fs::write(&swapped, text).expect("write");
    let l2 = Scenario::load(&swapped).expect("loads");
    assert_eq!(l2.wall().name, "burr (OBJ)");
    let c = run(&l2, &mut |_| {}).expect("runs").to_csv();
    assert!(
        a == c,
        "the OBJ burr runs differently from the parametric one"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_scenarios_fail_clearly_and_write_nothing_complete() {
    let dir = std::env::temp_dir().join(format!("forcetrack-badsc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let good = scenario_text("fig06");
    let cases = [
        (
            "typo",
            good.replace(
                "desired_force = 50.0",
                "desired_force = 50.0\ndesired_forse = 5.0",
            ),
            "desired_forse",
        ),
        (
            "nowall",
            good.replace("flat.toml", "no_such_wall.toml"),
            "wall.file",
        ),
        (
            "far",
            good.replace("start = [0.4, 0.0, 0.3]", "start = [2.0, 0.0, 0.3]"),
            "unreachable",
        ),
        ("nan", good.replace("kf = 1000.0", "kf = nan"), "kf"),
        (
            "period",
            good.replace("control_period = 0.002", "control_period = 0.0025"),
            "control_period",
        ),
    ];
    for (name, text, needle) in cases {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).expect("write");
        let out = dir.join(format!("out_{name}"));
        let (ok, _, err) = forcetrack(&[
            "run",
            path.to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
        ]);
        assert!(!ok, "{name} accepted");
        assert!(
            err.contains(&format!("{name}.toml")) && err.contains(needle),
            "{name}: {err}"
        );
        assert!(
            !out.join("summary.json").exists(),
            "{name}: wrote a summary"
        );
    }
    // Gains the check rejects are refused unless the scenario expects instability.
    let literal = scenario_text("fig06_literal").replace("expect_unstable = true", "");
    let path = dir.join("literal.toml");
    std::fs::write(&path, literal).expect("write");
    let (ok, _, err) = forcetrack(&[
        "run",
        path.to_str().expect("utf-8"),
        "--out",
        dir.join("o").to_str().expect("utf-8"),
    ]);
    assert!(
        !ok && err.contains("stability check rejects") && err.contains("expect_unstable"),
        "{err}"
    );
    let (ok, out, _) = forcetrack(&["check", path.to_str().expect("utf-8")]);
    assert!(
        ok && out.contains("UNSTABLE") && out.contains("refuse"),
        "{out}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn run_writes_csv_summary_and_figures() {
    let dir = std::env::temp_dir().join(format!("forcetrack-runout-{}", std::process::id()));
    let (ok, out, err) = forcetrack(&[
        "run",
        scenario("fig06_literal").to_str().expect("utf-8"),
        "--out",
        dir.to_str().expect("utf-8"),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("STOPPED"), "{out}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary"))
            .expect("json");
    for key in [
        "scenario",
        "complete",
        "stop_reason",
        "steady_force_error_n",
        "rms_force_error_motion_n",
        "max_force_error_motion_n",
        "peak_force_n",
        "settling_time_s",
        "recovery_time_after_stiffness_step_s",
        "max_motion_tracking_error_m",
        "contact_lost_s",
        "adapted_stiffness_steady_n_per_m",
        "physics_steps",
        "wall_time_s",
        "version",
        "scenario_hash",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(summary["complete"], false);
    let csv = std::fs::read_to_string(dir.join("run.csv")).expect("csv");
    assert!(csv.starts_with("t_s,x_d_m,"));
    for f in ["figure.png", "figure.svg"] {
        assert!(std::fs::metadata(dir.join(f)).expect(f).len() > 1000, "{f}");
    }
    let (ok, out, _) = forcetrack(&["bench", "--json"]);
    assert!(ok);
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert!(v["us_per_step"].as_f64().expect("number") > 0.0);
    assert!(v["breakdown_us"]["physics"].as_f64().is_some());
    std::fs::remove_dir_all(&dir).ok();
}

/// The pre-run check against the 7-DoF runs on the burr. With its 20 Hz inner-loop model it
/// predicts the default controller stable up to ≈ 6.4e4 N/m, with an ideal inner loop up to
/// ≈ 2.6e5 N/m. Measured on the arm: 5e4 N/m tracks (see
/// `fig10_burr_other_walls_same_controller`), so does 1e5 N/m (max 1.7 N: the 20 Hz model is
/// conservative, by ~4× in k_e), 3e5 N/m oscillates with errors of hundreds of newtons: the
/// ideal-loop edge is where the arm loses it.
#[test]
fn stability_check_agrees_with_the_runs_beyond_its_edge() {
    let walls = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/walls");
    let dir = std::env::temp_dir().join(format!("forcetrack-edge-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let text = scenario_text("fig10")
        .replace(
            &format!("file = \"{}/burr.toml\"", walls.display()),
            &format!(
                "file = \"{}/burr.toml\"\nstiffness = {{ initial = 3e5 }}",
                walls.display()
            ),
        )
        .replace(
            "name = \"fig10\"",
            "name = \"fig10\"\nexpect_unstable = true",
        );
    let path = dir.join("fig10_3e5.toml");
    std::fs::write(&path, text).expect("write");
    let loaded = Scenario::load(&path).expect("loads");
    let rep = loaded.stability().expect("check");
    assert!(!loaded.predicted_stable(&rep), "{rep:?}");
    let edge = rep
        .scan
        .as_ref()
        .and_then(|s| s.stable_range)
        .map(|r| r.1)
        .unwrap_or(0.0);
    assert!(edge == 0.0 || edge < 3e5);
    let ideal = forcetrack::control::stability::analyze(
        &forcetrack::control::stability::LoopModel {
            inner_loop: forcetrack::control::stability::InnerLoopModel::Ideal,
            ..loaded.loop_model()
        },
        3e5,
        &forcetrack::control::stability::OperatingPoint::default(),
        None,
    )
    .expect("ideal-loop check");
    assert!(!ideal.stable, "{ideal:?}");
    let m = compute(&loaded, &run(&loaded, &mut |_| {}).expect("runs"));
    let max = m.max_force_error_motion_n.unwrap_or(f64::INFINITY);
    assert!(!m.complete || max > 50.0, "max |e_f| {max} N at 3e5 N/m");
}

/// The streaming path (rows to a sink as they come: the CSV through `RunWriter`, the metrics
/// through `MetricsBuilder`) gives the same bytes and the same figures of merit as the run
/// held in memory.
#[test]
fn streaming_outputs_equal_the_in_memory_run() {
    use forcetrack::report::RunWriter;
    use forcetrack::sim::metrics::MetricsBuilder;
    use forcetrack::sim::runner::run_streaming;
    let loaded = Scenario::load(&scenario("fig11")).expect("loads");
    let log = run(&loaded, &mut |_| {}).expect("runs");
    let memory = compute(&loaded, &log);
    let dir = std::env::temp_dir().join(format!("forcetrack-stream-{}", std::process::id()));
    let mut writer = RunWriter::create(&dir, &loaded, &log.stats.joints).expect("writer");
    let mut builder = MetricsBuilder::new(&loaded);
    let stats = run_streaming(&loaded, &mut |_| {}, &mut |o| {
        builder.push(o.row);
        writer
            .push(o.row)
            .map_err(|e| forcetrack::sim::SimError::Output(e.to_string()))
    })
    .expect("streams");
    let streamed = builder.finish(&stats);
    writer.finish(&loaded, &streamed, None).expect("finish");
    let csv = std::fs::read_to_string(dir.join("run.csv")).expect("run.csv");
    assert!(
        csv == log.to_csv(),
        "streamed CSV differs from the in-memory one"
    );
    assert!(!dir.join("run.csv.partial").exists());
    let strip = |m: &Metrics| Metrics {
        wall_time_s: 0.0,
        ..m.clone()
    };
    assert_eq!(strip(&streamed), strip(&memory));
}

/// The metrics of bundled scenario `name` with `extra` appended to its text (e.g. a
/// `[physics]` section), run from a folder of its own named by `tag`.
fn metrics_with(name: &str, tag: &str, extra: &str) -> Metrics {
    let dir = std::env::temp_dir().join(format!(
        "forcetrack-with-{}-{name}-{tag}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, scenario_text(name) + extra).expect("write");
    let loaded = Scenario::load(&path).expect("loads");
    compute(&loaded, &run(&loaded, &mut |_| {}).expect("runs"))
}

/// One solver substep (the default) against Rapier's 4: the paper's metrics stay within
/// stated tolerances — e_ss within 1e-6 N of each other (both within 1e-6 N of eq. 13), the
/// sliding RMS on the flat wall within 30 % (1.2e-4 vs 1.4e-4 N measured), the burr's max
/// |e_f| within 0.15 N (0.42 vs 0.29 N), the recovery after the stiffness step within 10 ms.
#[test]
fn one_substep_keeps_the_papers_metrics() {
    let with = |name: &str, substeps: usize| {
        metrics_with(
            name,
            &format!("sub{substeps}"),
            &format!("\n[physics]\nsubsteps = {substeps}\n"),
        )
    };
    let (a, b) = (with("fig06", 1), with("fig06", 4));
    let (ea, eb) = (
        a.steady_force_error_n.expect("hold"),
        b.steady_force_error_n.expect("hold"),
    );
    assert!((ea - eb).abs() <= 1e-6 && (ea - PAPER_STEADY_ERROR).abs() <= 1e-6);
    let (ra, rb) = (
        a.rms_force_error_motion_n.expect("motion"),
        b.rms_force_error_motion_n.expect("motion"),
    );
    assert!((ra - rb).abs() <= 0.3 * rb, "sliding RMS {ra} vs {rb}");
    let (a, b) = (with("fig10", 1), with("fig10", 4));
    let (ma, mb) = (
        a.max_force_error_motion_n.expect("motion"),
        b.max_force_error_motion_n.expect("motion"),
    );
    assert!((ma - mb).abs() <= 0.15, "burr max {ma} vs {mb}");
    let (a, b) = (with("fig08", 1), with("fig08", 4));
    let (ta, tb) = (
        a.recovery_time_after_stiffness_step_s.expect("step"),
        b.recovery_time_after_stiffness_step_s.expect("step"),
    );
    assert!((ta - tb).abs() <= 0.01, "recovery {ta} vs {tb}");
}

/// The default solver forms (exact implicit motors, explicit velocity products) against
/// Rapier's own (`motors = "pgs"`, `coriolis = "semi-implicit"`): the paper's metrics agree —
/// measured: fig06 e_ss 4.98424e-5 vs 4.98430e-5 N, sliding RMS 1.3719e-4 vs 1.3709e-4 N,
/// fig10 max 0.42476 vs 0.42479 N, fig08 recovery 0.104 s both. Tolerances: e_ss within
/// 1e-8 N of each other (and both within 1e-6 N of eq. 13), the RMS within 1 %, the burr's
/// max within 5 mN, the recovery within 2 ms: ten times and more what was measured, and
/// small next to the targets (5e-5 N, 3e-4 N, 0.5 N, 0.3 s).
#[test]
fn default_solver_forms_keep_the_papers_metrics() {
    let with = |name: &str, rapier: bool| {
        let physics = if rapier {
            "\n[physics]\nmotors = \"pgs\"\ncoriolis = \"semi-implicit\"\n"
        } else {
            ""
        };
        metrics_with(name, &format!("forms-{rapier}"), physics)
    };
    let (a, b) = (with("fig06", false), with("fig06", true));
    let (ea, eb) = (
        a.steady_force_error_n.expect("hold"),
        b.steady_force_error_n.expect("hold"),
    );
    assert!((ea - eb).abs() <= 1e-8, "e_ss {ea} vs {eb}");
    assert!((ea - PAPER_STEADY_ERROR).abs() <= 1e-6 && (eb - PAPER_STEADY_ERROR).abs() <= 1e-6);
    let (ra, rb) = (
        a.rms_force_error_motion_n.expect("motion"),
        b.rms_force_error_motion_n.expect("motion"),
    );
    assert!((ra - rb).abs() <= 0.01 * rb, "sliding RMS {ra} vs {rb}");
    let (a, b) = (with("fig10", false), with("fig10", true));
    let (ma, mb) = (
        a.max_force_error_motion_n.expect("motion"),
        b.max_force_error_motion_n.expect("motion"),
    );
    assert!((ma - mb).abs() <= 5e-3, "burr max {ma} vs {mb}");
    let (a, b) = (with("fig08", false), with("fig08", true));
    let (ta, tb) = (
        a.recovery_time_after_stiffness_step_s.expect("step"),
        b.recovery_time_after_stiffness_step_s.expect("step"),
    );
    assert!((ta - tb).abs() <= 2e-3, "recovery {ta} vs {tb}");
}

/// An unknown solver form is refused with the file and the key named.
#[test]
fn an_unknown_solver_form_names_the_file_and_the_key() {
    let dir = std::env::temp_dir().join(format!("forcetrack-forms-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("bad_motors.toml");
    std::fs::write(
        &path,
        scenario_text("fig06") + "\n[physics]\nmotors = \"fast\"\n",
    )
    .expect("write");
    let err = Scenario::load(&path).expect_err("refused").to_string();
    assert!(
        err.contains("bad_motors.toml") && err.contains("motors") && err.contains("pgs"),
        "{err}"
    );
}

/// Force-error statistics (RMS, max |e_f|, mean) of the steps in `[from, to)`.
#[derive(Debug, Clone, Copy, Default)]
struct Window {
    sq: f64,
    max: f64,
    sum: f64,
    n: usize,
}

impl Window {
    fn rms(&self) -> f64 {
        (self.sq / self.n.max(1) as f64).sqrt()
    }
    fn mean(&self) -> f64 {
        self.sum / self.n.max(1) as f64
    }
}

fn resident_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// The soak of `assets/soak/burr_600s.toml` cut to `duration`: streams every step (nothing
/// kept), and compares the force-error statistics of the first and the last `window` seconds
/// of strokes (whole strokes each: 6 s a stroke, as many forward as back).
fn soak(duration: f64, first: (f64, f64), last: (f64, f64)) {
    use forcetrack::sim::runner::run_streaming;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/soak/burr_600s.toml");
    let loaded = forcetrack::sim::edit::Edits::duration(Some(duration))
        .load(forcetrack::sim::edit::Source::File(&path))
        .expect("soak loads");
    let limits = loaded.model().dof_limits();
    let (mut a, mut b) = (Window::default(), Window::default());
    let mut worst_limit = f64::INFINITY;
    let before = resident_mb();
    let stats = run_streaming(&loaded, &mut |_| {}, &mut |o| {
        let r = o.row;
        for (w, (from, to)) in [(&mut a, first), (&mut b, last)] {
            if r.t >= from && r.t < to {
                w.sq += r.force_error * r.force_error;
                w.max = w.max.max(r.force_error.abs());
                w.sum += r.force_error;
                w.n += 1;
            }
        }
        for (q, &(lo, hi)) in r.q.iter().zip(&limits) {
            assert!(q.is_finite(), "non-finite joint at t = {}", r.t);
            worst_limit = worst_limit.min(q - lo).min(hi - q);
        }
        Ok(())
    })
    .expect("runs");
    let grown = resident_mb() - before;
    assert!(stats.complete, "{:?}", stats.stop_reason);
    assert!(
        worst_limit >= 0.0,
        "a joint left its limits by {}",
        -worst_limit
    );
    // No drift: the same strokes give the same errors. RMS within 2 %, the mean within
    // 1e-4 N (both measured equal to 4 digits over 600 s); the max within 10 % (a peak is one
    // sample at a corner, whose phase on the 1 ms grid differs from stroke to stroke).
    assert!(
        (a.rms() - b.rms()).abs() <= 0.02 * a.rms(),
        "{a:?} vs {b:?}"
    );
    assert!((a.mean() - b.mean()).abs() <= 1e-4, "{a:?} vs {b:?}");
    assert!((a.max - b.max).abs() <= 0.1 * a.max, "{a:?} vs {b:?}");
    // Memory stays flat: the streaming run keeps no rows (1.65 GB for 600 s when it did).
    assert!(grown < 50.0, "resident memory grew by {grown} MB");
}

#[test]
fn soak_60s_no_drift() {
    soak(60.0, (1.0, 19.0), (37.0, 55.0));
}

/// The 600 s soak (≈ 15 s in release): `cargo test --release --test integration soak -- --ignored`.
#[test]
#[ignore = "600 s of simulated time; run with --ignored"]
fn soak_600s_no_drift() {
    soak(600.0, (1.0, 61.0), (535.0, 595.0));
}

/// fig06 with its `[robot]` section given `extra` lines and its start moved to `start`.
fn fig06_with(tag: &str, robot_extra: &str, start: Option<&str>) -> std::path::PathBuf {
    let mut text = scenario_text("fig06").replace(
        "motor_stiffness = 1e6",
        &format!("motor_stiffness = 1e6\n{robot_extra}"),
    );
    if let Some(s) = start {
        text = text.replace("start = [0.4, 0.0, 0.3]", s);
    }
    let dir = std::env::temp_dir().join(format!("forcetrack-ik-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("fig06.toml");
    std::fs::write(&path, text).expect("write");
    path
}

/// A seed from which the damped least squares does not reach the start pose (all joints
/// near their upper limits): the loader retries from quasi-random seeds inside the limits,
/// finds the pose, and says which seed did.
#[test]
fn a_failing_ik_seed_is_retried_from_quasi_random_seeds() {
    use forcetrack::sim::ik::SeedUsed;
    let path = fig06_with(
        "retry",
        "ik_seed = [2.5, -1.5, 2.5, 0.2, 2.5, -1.5, 2.5]",
        None,
    );
    let loaded = Scenario::load(&path).expect("the retry finds the start pose");
    assert!(
        matches!(loaded.start_seed(), SeedUsed::Retry(_)),
        "{:?}",
        loaded.start_seed()
    );
    let limits = loaded.model().dof_limits();
    assert!(
        loaded
            .q0()
            .iter()
            .zip(&limits)
            .all(|(q, (lo, hi))| q >= lo && q <= hi)
    );
    // The bundled default seed still works as given.
    let plain = Scenario::load(&scenario("fig06")).expect("loads");
    assert_eq!(plain.start_seed(), SeedUsed::Given);
}

/// A start beyond the arm's reach: the error says so at once (regression: found by the
/// scenario fuzz target, a far start ran 33 full IK descents, over 1 s under the sanitizer);
/// one within reach but not with the held orientation: the error says how close the best
/// seed came and what is off.
#[test]
fn an_unreachable_start_says_how_far_and_what_is_off() {
    let path = fig06_with("far", "", Some("start = [1.5, 0.0, 0.3]"));
    let err = Scenario::load(&path).expect_err("out of reach").to_string();
    assert!(
        err.contains("task.start") && err.contains("beyond its reach") && err.contains("position"),
        "{err}"
    );
    // Within reach but not with the held orientation (the tool pointing along +x from behind
    // the base): every seed tried, and the error says how close the best came.
    let path = fig06_with("behind", "", Some("start = [-0.9, 0.0, 0.3]"));
    let err = Scenario::load(&path)
        .expect_err("not with this orientation")
        .to_string();
    assert!(
        err.contains("task.start")
            && err.contains("quasi-random seeds")
            && err.contains("got within"),
        "{err}"
    );
}

/// Pressing down on a table: `table_down.toml` (target by `desired_depth`) completes and
/// tracks the burr like fig10 does on the vertical wall (same controller, same burr turned).
#[test]
fn table_down_presses_down_and_crosses_the_burr() {
    let loaded = Scenario::load(&scenario("table_down")).expect("loads");
    // The surface found along into_wall = −z from the start: the table top at z = 0.2 m is
    // the coordinate −0.2 along −z, and the depth puts x_d 1 cm beyond it.
    assert_close(
        loaded.surface_position().expect("surface"),
        -0.2,
        1e-12,
        "x_e",
    );
    assert_close(loaded.scenario().task.desired_position, -0.19, 1e-12, "x_d");
    let impact = loaded.impact().expect("estimate");
    assert!(!impact.above_limit);
    assert_close(impact.force_n, 1e4 * 0.01, 1e-6, "k_e·depth");
    let m = metrics("table_down");
    assert!(m.complete, "{:?}", m.stop_reason);
    // e_ss = f_d/(1 + k0·k_f) on the flat part of the table, within the sensor-free 1e-6 N.
    assert_close(
        m.steady_force_error_n.expect("hold"),
        50.0 / (1.0 + 1e6),
        1e-6,
        "e_ss",
    );
    // The burr crossed within 2 % of f_d (measured 0.48 N; fig10 itself: 0.42 N).
    assert!(
        m.max_force_error_motion_n.expect("motion") < 1.0,
        "{:?}",
        m.max_force_error_motion_n
    );
}

/// The sign mistake of a table task: `desired_position = 0.19` meant as world z = 0.19, but
/// the coordinate is along `into_wall = −z`, i.e. world z = −0.19, 0.39 m into the table.
/// `check` warns with the numbers and the likely fix, `run` refuses, `expect_large_impact`
/// lets it run; giving both targets, or neither, is an error naming the keys.
#[test]
fn a_flipped_desired_position_is_warned_and_refused() {
    let walls = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/walls");
    let good = std::fs::read_to_string(scenario("table_down"))
        .expect("read")
        .replace("../walls/", &format!("{}/", walls.display()));
    let dir = std::env::temp_dir().join(format!("forcetrack-flip-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let flipped = good.replace(
        "desired_depth = 0.01              # 1 cm beyond the surface",
        "desired_position = 0.19",
    );
    assert_ne!(flipped, good);
    let path = dir.join("flipped.toml");
    std::fs::write(&path, &flipped).expect("write");
    let loaded = Scenario::load(&path).expect("loads");
    let impact = loaded.impact().expect("estimate");
    assert!(impact.above_limit);
    assert_close(impact.force_n, 1e4 * 0.39, 1e-6, "k_e·(x_d − x_e)");
    for needle in [
        "3900 N",
        "watchdog.max_force",
        "along into_wall",
        "desired_position = -0.19",
        "desired_depth",
    ] {
        assert!(
            impact.message.contains(needle),
            "{needle}: {}",
            impact.message
        );
    }
    let (ok, out, _) = forcetrack(&["check", path.to_str().expect("utf-8")]);
    assert!(
        ok && out.contains("WARNING") && out.contains("will refuse"),
        "{out}"
    );
    let (ok, _, err) = forcetrack(&[
        "run",
        path.to_str().expect("utf-8"),
        "--out",
        dir.join("o").to_str().expect("utf-8"),
    ]);
    assert!(
        !ok && err.contains("flipped.toml") && err.contains("3900 N"),
        "{err}"
    );
    // Asked for, it runs (and the watchdog stops the impact, as promised).
    let expected = flipped.replacen(
        "duration = 10.0",
        "duration = 0.5\nexpect_large_impact = true",
        1,
    );
    std::fs::write(&path, expected).expect("write");
    Scenario::load(&path)
        .expect("loads")
        .preflight()
        .expect("accepted when expected");
    // Exactly one of the two targets.
    let both = good.replace(
        "desired_depth = 0.01",
        "desired_position = -0.19\ndesired_depth = 0.01",
    );
    let neither = good.replace("desired_depth = 0.01", "");
    for (name, text, needle) in [
        ("both", both, "exactly one"),
        ("neither", neither, "task.desired_depth"),
    ] {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).expect("write");
        let err = Scenario::load(&path).expect_err(name).to_string();
        assert!(
            err.contains(&format!("{name}.toml")) && err.contains(needle),
            "{name}: {err}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The path check: fig06's path is reachable everywhere (IK residuals at round-off); the same
/// motion stretched to 1.5 m leaves the arm's reach during the motion, and `check` names
/// the first time, the target and the residual.
#[test]
fn the_path_check_names_the_first_unreachable_time() {
    let ok = Scenario::load(&scenario("fig06"))
        .expect("loads")
        .check_path()
        .expect("checks");
    assert!(ok.first_failure.is_none(), "{ok:?}");
    assert!(ok.max_position_residual_m < 1e-9, "{ok:?}");
    let path = fig06_with("longpath", "", None);
    let text = std::fs::read_to_string(&path)
        .expect("read")
        .replace("distance = 0.4", "distance = 1.5");
    std::fs::write(&path, text).expect("write");
    let loaded = Scenario::load(&path).expect("the start is reachable");
    let check = loaded.check_path().expect("checks");
    let f = check.first_failure.expect("the far end is out of reach");
    // Inside the motion (1 s to 9 s), and the sample before it was fine.
    assert!(f.time > 1.0 && f.time < 9.0, "{f:?}");
    assert!(f.position_residual_m > 1e-4, "{f:?}");
    let before = (f.time - 0.01).max(0.0);
    let z_before = loaded.desired_tip(before).z;
    assert!(z_before < f.target[2], "the path rises along z");
    let (ok, out, _) = forcetrack(&["check", path.to_str().expect("utf-8")]);
    assert!(
        ok && out.contains("WARNING") && out.contains(&format!("t = {:.3} s", f.time)),
        "{out}"
    );
}

/// A cloned `Stepper` is an exact save point: stepped on, the clone and the original give the
/// same rows bit for bit (the Python `Sim.state()`/`set_state()` and `reset()` rest on it),
/// across fig10's contact and burr; a clone at `t = 0` reseeded
/// equals a stepper built with that seed.
#[test]
fn a_cloned_stepper_continues_bit_for_bit() {
    use forcetrack::sim::runner::{Stepper, row_values};
    let loaded = Scenario::load(&scenario("fig10")).expect("loads");
    let bits = |s: &Stepper| row_values(s.row()).map(f64::to_bits).collect::<Vec<_>>();
    let mut a = Stepper::new(&loaded).expect("builds");
    let mut fresh = a.clone();
    fresh.reseed_sensor(42).expect("at t = 0");
    let mut seeded = Stepper::with_sensor_seed(&loaded, 42).expect("builds");
    for _ in 0..300 {
        a.step_period(None).expect("steps");
        fresh.step_period(None).expect("steps");
        seeded.step_period(None).expect("steps");
        assert_eq!(bits(&fresh), bits(&seeded));
    }
    let mut b = a.clone();
    assert!(b.reseed_sensor(1).is_err(), "no reseed after a step");
    for _ in 0..700 {
        a.step_period(None).expect("steps");
        b.step_period(None).expect("steps");
        assert_eq!(bits(&a), bits(&b));
    }
}
