//! The `forcetrack` binary, as a user or a script calls it.

use crate::forcetrack;

fn json(args: &[&str]) -> serde_json::Value {
    let (ok, out, err) = forcetrack(args);
    assert!(ok, "forcetrack {args:?} failed: {err}");
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("not JSON ({e}): {out}"))
}

#[test]
fn stability_defaults_are_the_papers_and_stable() {
    let v = json(&["stability", "--json"]);
    assert_eq!(v["stable"], true);
    let rho = v["spectral_radius"].as_f64().expect("number");
    assert!(rho > 0.0 && rho < 1.0);
    let ess = v["predicted_steady_error_n"].as_f64().expect("number");
    assert!((ess - 50.0 / (1.0 + 1e6)).abs() < 1e-15);
    assert!(v["dominant_time_constant_s"].as_f64().is_some());
    let range = v["stable_ke_range_n_per_m"].as_array().expect("range");
    assert_eq!(range.len(), 2);
    assert_eq!(v["model"]["period"], 0.002);
}

#[test]
fn stability_literal_is_unstable() {
    let v = json(&["stability", "--realization", "literal", "--json"]);
    assert_eq!(v["stable"], false);
    assert!(v["spectral_radius"].as_f64().expect("number") > 1.0);
    assert!(v["stable_ke_range_n_per_m"].is_null());
    assert!(v["dominant_time_constant_s"].is_null());
}

#[test]
fn stability_reads_a_toml_file_and_flags_override_it() {
    let dir = std::env::temp_dir().join(format!("forcetrack-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("gains.toml");
    std::fs::write(
        &file,
        "kf = 1000.0\nkv = 26.0\ninner_loop_hz = 20.0\nke_min = 1e3\nke_max = 5e4\n",
    )
    .expect("write");
    let f = file.to_str().expect("utf-8 path");
    let v = json(&["stability", "--config", f, "--json"]);
    assert_eq!(v["stable"], true);
    assert_eq!(v["ke_scan"]["all_stable"], true);
    assert_eq!(v["model"]["inner_loop"]["natural_frequency_hz"], 20.0);
    let v = json(&[
        "stability",
        "--config",
        f,
        "--realization",
        "literal",
        "--json",
    ]);
    assert_eq!(v["stable"], false);

    std::fs::write(&file, "kf = 1000.0\nk_v = 26.0\n").expect("write");
    let (ok, _, err) = forcetrack(&["stability", "--config", f]);
    assert!(!ok);
    assert!(
        err.contains("gains.toml") && err.contains("k_v"),
        "names file and key: {err}"
    );

    std::fs::write(&file, "kf = \"fast\"\n").expect("write");
    let (ok, _, err) = forcetrack(&["stability", "--config", f]);
    assert!(!ok);
    assert!(
        err.contains("gains.toml") && err.contains("kf"),
        "names file and key: {err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn stability_rejects_bad_numbers_with_the_parameter_name() {
    for (flag, value, name) in [
        ("--mass", "-1", "mass"),
        ("--period", "0", "period"),
        ("--kf", "NaN", "kf"),
    ] {
        let (ok, _, err) = forcetrack(&["stability", flag, value]);
        assert!(!ok, "{flag} {value} accepted");
        assert!(err.contains(name), "{flag} {value}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let (ok, _, err) = forcetrack(&["stability", "--law", "pure-impedance", "--kf", "3"]);
    assert!(
        !ok && err.contains("kf"),
        "gains of another law are not silently ignored: {err}"
    );
    let (ok, _, err) = forcetrack(&["stability", "--config", "/nonexistent/gains.toml"]);
    assert!(!ok && err.contains("/nonexistent/gains.toml"), "{err}");
}

#[test]
fn stability_table_says_the_verdict() {
    let (ok, out, _) = forcetrack(&["stability", "--realization", "literal"]);
    assert!(ok);
    assert!(out.contains("UNSTABLE"), "{out}");
    let (ok, out, _) = forcetrack(&["stability"]);
    assert!(ok);
    assert!(out.contains("STABLE") && !out.contains("UNSTABLE"), "{out}");
}

#[test]
fn reference_json_has_one_object_per_case() {
    let v = json(&["reference", "--json"]);
    let cases = v.as_array().expect("array");
    let ids: Vec<&str> = cases
        .iter()
        .map(|c| c["case"].as_str().expect("id"))
        .collect();
    assert_eq!(
        ids,
        [
            "fig05", "fig06", "fig07", "fig08", "fig09", "fig10", "fig11"
        ]
    );
    for c in cases {
        for key in ["steady_force_n", "steady_error_n", "peak_force_n"] {
            assert!(c[key].as_f64().is_some(), "{key} in {c}");
        }
    }
    assert!(
        cases[0]["steady_stiffness_n_per_m"].is_null(),
        "pure impedance has no adapted stiffness"
    );
    assert!(
        cases[2]["steady_stiffness_n_per_m"]
            .as_f64()
            .expect("fig07")
            < 0.0
    );
    assert!(cases[1]["recovery_time_s"].is_null());
    assert!(cases[3]["recovery_time_s"].as_f64().expect("fig08") < 0.3);
}

#[test]
fn reference_table_and_csv() {
    let dir = std::env::temp_dir().join(format!("forcetrack-ref-{}", std::process::id()));
    let (ok, out, err) = forcetrack(&[
        "reference",
        "--case",
        "fig07",
        "--out",
        dir.to_str().expect("utf-8"),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("| fig07") && out.contains("agrees"), "{out}");
    let csv = std::fs::read_to_string(dir.join("fig07_reference.csv")).expect("csv written");
    let mut lines = csv.lines();
    assert!(lines.next().expect("header").starts_with("t_s,"));
    assert!(lines.count() > 10_000);
    std::fs::remove_dir_all(&dir).ok();
    let (ok, _, err) = forcetrack(&["reference", "--case", "fig99"]);
    assert!(!ok && err.contains("fig99"), "{err}");
}

#[test]
fn help_explains_itself() {
    let (ok, out, _) = forcetrack(&["--help"]);
    assert!(ok && out.contains("stability") && out.contains("reference"));
    let (ok, out, _) = forcetrack(&["stability", "--help"]);
    assert!(ok && out.contains("--realization") && out.contains("--ke-min"));
}

#[test]
fn bundled_stability_file_is_valid_and_stable() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/stability/paper_20hz.toml"
    );
    let v = json(&["stability", "--config", path, "--json"]);
    assert_eq!(v["stable"], true);
    assert_eq!(
        v["ke_scan"]["all_stable"], true,
        "1e3 … 5e4 N/m with the 20 Hz inner loop"
    );
}

#[test]
fn robot_lists_the_bundled_arm_and_names_bad_files() {
    let v = json(&["robot", "--json"]);
    assert_eq!(v["name"], "srs7");
    assert_eq!(v["dofs"].as_array().expect("dofs").len(), 7);
    assert!((v["moving_mass_kg"].as_f64().expect("mass") - 13.5).abs() < 1e-12);
    let (ok, out, _) = forcetrack(&["robot", "--lock", "flange_roll=0.5"]);
    assert!(ok && out.contains("6 generalized coordinates"), "{out}");
    let dir = std::env::temp_dir().join(format!("forcetrack-robot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let bad = dir.join("bad.urdf");
    std::fs::write(&bad, "<robot name=\"x\"><link name=\"a\"/><joint name=\"j\" type=\"hinge\"><parent link=\"a\"/><child link=\"a\"/></joint></robot>").expect("write");
    let (ok, _, err) = forcetrack(&["robot", bad.to_str().expect("utf-8")]);
    assert!(
        !ok && err.contains("bad.urdf:1") && err.contains("joint 'j'"),
        "{err}"
    );
    let (ok, _, err) = forcetrack(&["robot", "--lock", "elbow"]);
    assert!(!ok && err.contains("JOINT=VALUE"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn wall_export_writes_an_obj_that_loads_back() {
    let dir = std::env::temp_dir().join(format!("forcetrack-wall-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/walls/indent.toml");
    let out = dir.join("indent.obj");
    let (ok, stdout, err) =
        forcetrack(&["wall", "export", src, "--out", out.to_str().expect("utf-8")]);
    assert!(ok, "{err}");
    assert!(stdout.contains("8 triangles"), "{stdout}");
    let committed = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/walls/indent.obj"
    ))
    .expect("asset");
    assert_eq!(std::fs::read_to_string(&out).expect("written"), committed);
    let (ok, stdout, _) = forcetrack(&[
        "wall",
        "info",
        concat!(env!("CARGO_MANIFEST_DIR"), "/assets/walls/indent_obj.toml"),
    ]);
    assert!(ok && stdout.contains("8 triangles"), "{stdout}");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "kind = \"parametric\"\n[plane]\npoint = [0, 0, 0]\n").expect("write");
    let (ok, _, err) = forcetrack(&["wall", "info", bad.to_str().expect("utf-8")]);
    assert!(!ok && err.contains("bad.toml"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn compare_runs_six_laws_and_writes_its_outputs() {
    let dir = std::env::temp_dir().join(format!("forcetrack-compare-{}", std::process::id()));
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenarios/fig10.toml");
    let out = dir.to_str().expect("utf-8 path");
    let v = json(&[
        "compare",
        scenario,
        "--json",
        "--duration",
        "1.5",
        "--out",
        out,
    ]);
    let list = v.as_array().expect("a list");
    let laws: Vec<&str> = list
        .iter()
        .map(|e| e["law"].as_str().expect("law"))
        .collect();
    assert_eq!(
        laws,
        [
            "pure-impedance",
            "literal",
            "equivalent-damping",
            "wall-velocity-feedforward",
            "jung-hsia-bonitz",
            "seraji-colbaugh"
        ]
    );
    // The literal law is predicted unstable and stopped; the paper's realizations settle at
    // e_ss = f_d/(1 + k0·k_f) within 1e-6 N in the first hold.
    let by = |law: &str| list.iter().find(|e| e["law"] == law).expect("entry");
    assert_eq!(by("literal")["predicted_stable"], false);
    assert_eq!(by("literal")["complete"], false);
    for law in ["equivalent-damping", "wall-velocity-feedforward"] {
        let ess = by(law)["steady_force_error_n"].as_f64().expect("e_ss");
        assert!((ess - 50.0 / (1.0 + 1e6)).abs() <= 1e-6, "{law}: {ess}");
    }
    for f in ["compare.json", "compare.md", "compare.png", "compare.svg"] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    assert!(dir.join("jung-hsia-bonitz/run.csv").is_file());
    let (ok, _, err) = forcetrack(&["compare", scenario, "--laws", "nonsense", "--out", out]);
    assert!(!ok && err.contains("unknown law 'nonsense'"), "{err}");
}

/// `compare` on the wave (a surface-frame scenario): the scenario's law in the fixed frame
/// first, then every law in the surface frame; graded through `surface_verdict` against the
/// wave's targets, the fixed axis misses them (its sensed error along the fixed axis is within
/// the force target all the same: what the surface columns show) and the surface frame meets
/// them.
#[test]
fn compare_on_a_curved_part_shows_the_fixed_frame_missing_the_surface_targets() {
    use forcetrack::report::{surface_grade, surface_targets, surface_verdict};
    use forcetrack::sim::metrics::Metrics;
    let dir = crate::temp_dir("compare-wave");
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenarios/wave.toml");
    let out = dir.to_str().expect("utf-8 path");
    let v = json(&["compare", scenario, "--json", "--out", out]);
    let list = v.as_array().expect("a list");
    let frames: Vec<(&str, &str)> = list
        .iter()
        .map(|e| {
            let law = e["law"].as_str().expect("law");
            (law, e["frame"].as_str().expect("frame"))
        })
        .collect();
    assert_eq!(frames.len(), 7, "{frames:?}");
    assert_eq!(frames[0], ("wall-velocity-feedforward", "fixed"));
    assert!(
        frames[1..].iter().all(|(_, f)| *f == "surface"),
        "{frames:?}"
    );
    let targets = surface_targets(
        &forcetrack::sim::scenario::Scenario::load(std::path::Path::new(scenario))
            .expect("the wave loads"),
    );
    let metrics = |e: &serde_json::Value| -> Metrics {
        serde_json::from_value(e.clone()).expect("an entry's metrics")
    };
    let entry = |law: &str, frame: &str| {
        list.iter()
            .find(|e| e["law"] == law && e["frame"] == frame)
            .unwrap_or_else(|| panic!("{law} in the {frame} frame"))
    };
    let fixed = entry("wall-velocity-feedforward", "fixed");
    let m = metrics(fixed);
    assert_eq!(m.surface.frame, "fixed");
    assert!(!matches!(
        surface_verdict(&m, &targets, false),
        Some((true, _))
    ));
    let (met, why) = surface_grade(&m, &targets, false);
    assert!(!met, "the fixed frame meets the surface targets: {why}");
    assert_eq!(fixed["surface_targets"]["met"], false);
    // Along its own axis the fixed frame sees the force within the target: only the true
    // normal force shows what it misses.
    let sensed = m.max_force_error_motion_n.expect("a motion");
    let normal = m.surface.max_normal_force_error_motion_n.expect("a motion");
    assert!(sensed <= targets.max_normal_error_n && normal > targets.max_normal_error_n);
    let surface = entry("wall-velocity-feedforward", "surface");
    let m = metrics(surface);
    let verdict = surface_verdict(&m, &targets, true).expect("a surface-frame run");
    assert!(
        verdict.0,
        "the surface frame misses the targets: {}",
        verdict.1
    );
    assert_eq!(surface["surface_targets"]["met"], true);
    // Pure impedance presses along the estimated normal too, with its offset.
    let pure = metrics(entry("pure-impedance", "surface"));
    assert!(!surface_verdict(&pure, &targets, true).expect("surface").0);
    let md = std::fs::read_to_string(dir.join("compare.md")).expect("compare.md");
    assert!(
        md.contains("surface targets") && md.contains("| fixed "),
        "{md}"
    );
    assert!(
        dir.join("wall-velocity-feedforward-fixed-frame/run.csv")
            .is_file()
    );
    assert!(dir.join("wall-velocity-feedforward/run.csv").is_file());
    // The surface figure is drawn for the surface-frame runs only.
    for f in ["surface.png", "surface.svg"] {
        assert!(
            dir.join("wall-velocity-feedforward").join(f).is_file(),
            "{f}"
        );
        assert!(
            !dir.join("wall-velocity-feedforward-fixed-frame")
                .join(f)
                .exists()
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn stability_covers_the_wall_feedforward_while_sliding() {
    let v = json(&[
        "stability",
        "--realization",
        "wall-velocity-feedforward",
        "--sliding-speed",
        "0.094",
        "--friction",
        "0.1",
        "--inner-loop-hz",
        "20",
        "--ke-min",
        "1e3",
        "--ke-max",
        "5e4",
        "--json",
    ]);
    assert_eq!(v["stable"], true);
    assert_eq!(v["ke_scan"]["all_stable"], true);
    let ess = v["fixed_point_steady_error_n"].as_f64().expect("number");
    assert!((ess - 50.0 / (1.0 + 1e6)).abs() < 1e-9, "{ess}");
}

/// A long run told to stop (SIGTERM, as a scheduler or `kill` sends it) leaves a valid CSV of
/// every step up to the stop and a summary saying `complete: false`, `interrupted`; a second
/// scenario is then refused that folder unless `--force`.
#[test]
fn sigterm_leaves_a_valid_log_and_an_interrupted_summary() {
    let dir = std::env::temp_dir().join(format!("forcetrack-sigterm-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let root = env!("CARGO_MANIFEST_DIR");
    let text = std::fs::read_to_string(format!("{root}/assets/scenarios/fig06.toml"))
        .expect("fig06")
        .replace("duration = 10.0", "duration = 600.0")
        .replace("../walls/", &format!("{root}/assets/walls/"));
    let scenario = dir.join("long.toml");
    std::fs::write(&scenario, text).expect("write");
    let out = dir.join("out");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_forcetrack"))
        .args(["run", scenario.to_str().expect("utf-8"), "--quiet", "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    // Wait until the run has flushed some rows (it flushes at least once a second).
    let partial = out.join("run.csv.partial");
    let started = std::time::Instant::now();
    while std::fs::metadata(&partial).map_or(0, |m| m.len()) < 100_000 {
        assert!(
            started.elapsed().as_secs() < 60,
            "no rows flushed within 60 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let killed = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(killed.success());
    let output = child.wait_with_output().expect("wait");
    assert!(!output.status.success());
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(err.contains("interrupted"), "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary"))
            .expect("JSON");
    assert_eq!(summary["complete"], false);
    assert_eq!(summary["stop_reason"], "interrupted");
    let steps = summary["physics_steps"].as_u64().expect("steps") as usize;
    assert!(steps > 0 && steps < 600_000);
    let csv = std::fs::read_to_string(out.join("run.csv")).expect("run.csv");
    assert!(!partial.exists(), "the partial file was not renamed");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), steps + 1, "header + one row per step");
    let fields = lines[0].split(',').count();
    assert!(lines.iter().all(|l| l.split(',').count() == fields));
    assert!(csv.ends_with('\n'));
    // Another scenario into the same folder: refused, then allowed with --force.
    let fig10 = format!("{root}/assets/scenarios/fig10.toml");
    let o = out.to_str().expect("utf-8");
    let (ok, _, err) = forcetrack(&["run", &fig10, "--quiet", "--duration", "0.1", "--out", o]);
    assert!(!ok && err.contains("--force"), "{err}");
    let (ok, _, err) = forcetrack(&[
        "run",
        &fig10,
        "--quiet",
        "--duration",
        "0.1",
        "--out",
        o,
        "--force",
    ]);
    assert!(ok, "{err}");
}

/// The figure's text is drawn (from the font embedded in the binary, no system font): the
/// title band above the plots, white but for the title, holds dark glyph pixels.
#[test]
fn run_figure_draws_its_text() {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = crate::temp_dir("figure-text");
    let fig10 = format!("{root}/assets/scenarios/fig10.toml");
    let o = out.to_str().expect("utf-8");
    let (ok, _, err) = forcetrack(&["run", &fig10, "--quiet", "--duration", "0.05", "--out", o]);
    assert!(ok, "{err}");
    let file = std::fs::File::open(out.join("figure.png")).expect("figure.png");
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .expect("a PNG");
    let mut rgb = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut rgb).expect("decoded");
    assert_eq!(info.color_type, png::ColorType::Rgb, "RGB8");
    let (w, h) = (info.width as usize, info.height as usize);
    assert!(w >= 1000 && h >= 400, "{w}×{h}");
    // The title (22 px) lies in the top 40 rows: a dark pixel there is a glyph's.
    let dark = |y: usize, x: usize| rgb[(y * w + x) * 3..][..3].iter().all(|&c| c < 128);
    let glyph_pixels = (0..40)
        .flat_map(|y| (0..w).map(move |x| (y, x)))
        .filter(|&(y, x)| dark(y, x))
        .count();
    assert!(
        glyph_pixels > 300,
        "{glyph_pixels} dark pixels in the title band"
    );
    let svg = std::fs::read_to_string(out.join("figure.svg")).expect("figure.svg");
    assert!(
        svg.contains("<text") && svg.contains("sans-serif"),
        "the SVG's text"
    );
}

/// Output into a closed pipe (`forcetrack reference | head -1` once `head` has exited) ends
/// the process quietly: status 141 (128 + SIGPIPE, as a shell reports a program SIGPIPE
/// killed) or 0, and no panic message on stderr.
#[test]
fn a_closed_pipe_ends_quietly() {
    let root = env!("CARGO_MANIFEST_DIR");
    let fig06 = format!("{root}/assets/scenarios/fig06.toml");
    let out = std::env::temp_dir().join(format!("forcetrack-pipe-{}", std::process::id()));
    let out = out.to_str().expect("utf-8").to_string();
    let commands: [&[&str]; 6] = [
        &["reference"],
        &["reference", "--json"],
        &["--help"],
        &["robot"],
        &["check", &fig06],
        &[
            "run",
            &fig06,
            "--duration",
            "0.05",
            "--quiet",
            "--out",
            &out,
        ],
    ];
    for args in commands {
        // The reading end is closed before the process starts: its first write fails.
        let (reader, writer) = std::io::pipe().expect("pipe");
        drop(reader);
        let output = std::process::Command::new(env!("CARGO_BIN_EXE_forcetrack"))
            .args(args)
            .stdout(writer)
            .stderr(std::process::Stdio::piped())
            .output()
            .expect("run forcetrack");
        let err = String::from_utf8_lossy(&output.stderr);
        assert!(
            !err.contains("panicked") && !err.contains("Broken pipe"),
            "forcetrack {args:?} into a closed pipe: {err}"
        );
        assert!(
            matches!(output.status.code(), Some(0 | 141)),
            "forcetrack {args:?}: {:?}, {err}",
            output.status
        );
    }
}

#[test]
fn stability_max_latency_prints_each_realizations_edge() {
    // The paper's gains, ideal inner loop: the law as written is unstable at any latency, the
    // equivalent damping and the default hold 19 periods at 1e4 N/m and 3 at 5e4 N/m
    // (Levin & May's bound, see stability_latency.rs).
    let args = [
        "stability",
        "--max-latency",
        "--ke-min",
        "1e4",
        "--ke-max",
        "5e4",
        "--ke-points",
        "2",
    ];
    let (ok, out, err) = forcetrack(&args);
    assert!(ok, "{err}");
    assert!(
        out.contains("latency: sensor 0, command 0 periods"),
        "{out}"
    );
    let row = |ke: &str| {
        out.lines()
            .find(|l| l.split_whitespace().next() == Some(ke))
            .map(|l| l.split_whitespace().skip(1).collect::<Vec<_>>())
            .unwrap_or_else(|| panic!("no row {ke}: {out}"))
    };
    assert_eq!(row("10000"), ["—", "19", "19"]);
    assert_eq!(row("50000"), ["—", "3", "3"]);
    let mut with_json = args.to_vec();
    with_json.push("--json");
    let v = json(&with_json);
    let cells = &v["max_latency"][1]["columns"];
    assert_eq!(cells[2]["model"], "wall-velocity-feedforward");
    assert_eq!(
        (cells[2]["sensor"].as_u64(), cells[0]["sensor"].as_u64()),
        (Some(3), None)
    );
    // A latency beyond the cap is an error naming it.
    let (ok, _, err) = forcetrack(&["stability", "--command-latency", "51"]);
    assert!(!ok && err.contains("command_latency"), "{err}");
}

#[test]
fn check_and_run_state_the_scenarios_latencies() {
    let root = env!("CARGO_MANIFEST_DIR");
    let dir = crate::temp_dir("latency-check");
    let text = std::fs::read_to_string(format!("{root}/assets/scenarios/fig06.toml"))
        .expect("fig06")
        .replace(
            "file = \"../walls/flat.toml\"",
            &format!("file = \"{root}/assets/walls/flat.toml\""),
        );
    let write = |name: &str, sensor: usize| {
        let p = dir.join(name);
        std::fs::write(&p, format!("{text}\n[sensor]\nlatency = {sensor}\n")).expect("write");
        p.to_str().expect("utf-8").to_string()
    };
    let one = write("one.toml", 1);
    let (ok, out, err) = forcetrack(&["check", &one]);
    assert!(ok, "{err}");
    assert!(
        out.contains("stability check: stable")
            && out.contains("sensor latency 1, command latency 0 control periods"),
        "{out}"
    );
    // 20 periods is beyond the check's edge (14 with its 20 Hz inner loop): refused, saying so.
    let twenty = write("twenty.toml", 20);
    let (ok, _, err) = forcetrack(&["run", &twenty, "--out", dir.to_str().expect("utf-8")]);
    assert!(
        !ok && err.contains("stability check rejects") && err.contains("sensor latency 20"),
        "{err}"
    );
}
