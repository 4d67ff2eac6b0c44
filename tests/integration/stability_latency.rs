//! Latency in the loop: the stability map's delay lines against closed forms, the sampled
//! simulation, and the arm.
//!
//! The closed form (Levin & May 1976): `x_{k+1} = x_k − a·x_{k−d}` is asymptotically stable
//! iff `0 < a < 2·cos(d·π/(2d + 1))`. The equivalent damping at an ideal inner loop is that
//! loop: its filter `m·ẍ_dc + b_eff·ẋ_dc = u` has the fast pole `e^{−b_eff·T/m}` (b_eff·T/m =
//! 5.2e5), 0 in f64, so per period `x_dc ← x_dc + γ·u`, `u = (1 + k0·k_f)·f̃ − k0·k_f·f_d`, with
//! the force `f̃ = k_e·(x_d − x_dc)` from `d = N + M` periods earlier: `a = γ·(1 + k0·k_f)·k_e`.

use forcetrack::control::nalgebra::{DMatrix, DVector};
use forcetrack::control::sampled::SampledLoop;
use forcetrack::control::stability::{
    InnerLoopModel, LatencySide, LoopModel, MAX_LATENCY, OperatingPoint, closed_loop,
    max_stable_latency,
};
use forcetrack::control::{
    AxisConfig, AxisMode, ControlError, ForceTrackingGains, Realization, SecondOrderFilter,
};

use std::path::Path;

use forcetrack::sim::edit::{Edits, Source};
use forcetrack::sim::runner::control::DelayLine;
use forcetrack::sim::runner::run;
use forcetrack::sim::scenario::{LoadedScenario, Scenario};

use crate::assert_close;

/// The equivalent damping of the paper's gains, k̄_e = 1e4 N/m.
fn equivalent_damping() -> LoopModel {
    LoopModel {
        axis: AxisConfig {
            mode: AxisMode::ForceTracking {
                gains: ForceTrackingGains::default(),
                realization: Realization::EquivalentDamping {
                    nominal_stiffness: 1e4,
                },
            },
            ..AxisConfig::paper_force_tracking()
        },
        ..LoopModel::default()
    }
}

/// `(Φ, Γ)` of the equivalent damping's filter `m·ẍ_dc + b_eff·ẋ_dc = u` over T = 2 ms
/// (b_eff = b + k0·k_v·k̄_e; k·x_dc = k0·α leaves it no stiffness), row-major, and `a = Γ_0·(1 + k0·k_f)` per N/m of `k_e`.
fn filter_discretization() -> ([f64; 4], [f64; 2], f64) {
    let b_eff = 100.0 + 1e3 * 26.0 * 1e4;
    let mut f = SecondOrderFilter::new(1.0, b_eff, 0.0).expect("filter");
    let (phi, gamma) = f.discretization(2e-3).expect("discretizes");
    (
        [phi[(0, 0)], phi[(0, 1)], phi[(1, 0)], phi[(1, 1)]],
        [gamma[0], gamma[1]],
        gamma[0] * (1.0 + 1e6),
    )
}

/// Levin & May's largest stable delay for gain `a`: the largest `d` with
/// `a < 2·cos(d·π/(2d + 1))` (the bound decreases with `d`).
fn levin_may_max_delay(a: f64) -> Option<usize> {
    let bound = |d: usize| 2.0 * (d as f64 * std::f64::consts::PI / (2 * d + 1) as f64).cos();
    (0..=MAX_LATENCY).take_while(|&d| a < bound(d)).last()
}

#[test]
fn a_delay_line_is_a_shift_register_whose_characteristic_polynomial_is_z_to_the_n() {
    // The N delay states' block of A is the lower shift matrix J (ones under the diagonal):
    // J^{N−1} ≠ 0, J^N = 0, so its characteristic polynomial is z^N (every eigenvalue 0).
    // Exact: the entries are copied ones and zeros.
    for (sensor, command) in [(1, 0), (4, 0), (0, 3), (2, 5)] {
        let model = LoopModel {
            sensor_latency: sensor,
            command_latency: command,
            ..equivalent_damping()
        };
        let cl = closed_loop(&model, 1e4, &OperatingPoint::default()).expect("builds");
        let a = cl.dynamics();
        for (label, n) in [("f_delayed", sensor), ("command_delayed", command)] {
            let idx: Vec<usize> = (0..cl.labels.len())
                .filter(|&i| cl.labels[i] == label)
                .collect();
            assert_eq!(idx.len(), n, "{label} states");
            let block = DMatrix::from_fn(n, n, |i, j| a[(idx[i], idx[j])]);
            let shift = DMatrix::from_fn(n, n, |i, j| if i == j + 1 { 1.0 } else { 0.0 });
            assert_eq!(block, shift, "{label}: the shift register");
            if n > 0 {
                assert_ne!(block.pow(n as u32 - 1), DMatrix::zeros(n, n));
                assert_eq!(block.pow(n as u32), DMatrix::zeros(n, n), "J^N = 0");
            }
        }
    }
}

#[test]
fn the_delayed_loop_has_the_closed_form_characteristic_polynomial() {
    // The filter X = (x_dc, ẋ_dc) with the force fed back d = N + M periods late,
    // X_{k+1} = Φ·X_k − Γ·c·e_1ᵀ·X_{k−d} (c = (1 + k0·k_f)·k_e, the ideal inner loop's
    // x_k = x_d − x_dc,k−M), has (det(M + u·vᵀ) = det M + vᵀ·adj(M)·u)
    //   p(z) = z^d·(z² − tr Φ·z + det Φ) + c·(Γ_0·(z − Φ_11) + Φ_01·Γ_1),
    // and the map's other states (the position, the delay lines) add only zero eigenvalues.
    // With Φ_10 = Φ_11 = 0 (the dead fast pole, e^{−5.2e5}) p is z^{d+1}·(z − 1) + a·z + ε,
    // ε = c·Φ_01·Γ_1 ≈ 4e-9·a: d + 1 roots near those of z^d·(z − 1) + a (all above 1e-3 in
    // modulus here) and one within 1e-5 of 0, among the zeros the other states add. So the
    // map has d + 1 eigenvalues above 1e-3, each a root of p. Tolerance: |p(λ)| ≤ tol·(the
    // sum of |terms|) with tol = 16·ε·k_e², the eigen-solver's error ε·‖A‖·κ: the force
    // rows are k_e (N/m) times the position rows, and the eigenvectors' force components
    // k_e times their positions, so ‖A‖·κ grows as k_e² (measured: 4e-9 relative at 3e3 N/m,
    // the bound's 3e-8).
    let ([p00, p01, p10, p11], [g0, g1], a_per_ke) = filter_discretization();
    let (trace, det) = (p00 + p11, p00 * p11 - p01 * p10);
    for ke in [3e3, 1e4, 5e4] {
        let c = (1.0 + 1e6) * ke;
        for (sensor, command) in [(0, 0), (1, 0), (0, 1), (3, 2), (7, 0)] {
            let d = sensor + command;
            let model = LoopModel {
                sensor_latency: sensor,
                command_latency: command,
                ..equivalent_damping()
            };
            let cl = closed_loop(&model, ke, &OperatingPoint::default()).expect("builds");
            let eig = cl.eigenvalues().expect("eigenvalues");
            let roots: Vec<_> = eig
                .iter()
                .filter(|&&(re, im)| re.hypot(im) > 1e-3)
                .collect();
            assert_eq!(roots.len(), d + 1, "k_e {ke}, d {d}: p's roots in {eig:?}");
            for &&(re, im) in &roots {
                let z = forcetrack::control::nalgebra::Complex::new(re, im);
                let zd = z.powu(d as u32);
                let p = zd * (z * z - z * trace + det) + (z * g0 - g0 * p11 + p01 * g1) * c;
                let r = z.norm();
                let scale = r.powi(d as i32) * (r * r + trace.abs() * r + det.abs())
                    + c * (g0 * (r + p11.abs()) + (p01 * g1).abs());
                let tol = 16.0 * f64::EPSILON * ke * ke;
                assert!(
                    p.norm() <= tol * scale,
                    "k_e {ke}, N {sensor}, M {command}: p({z}) = {p}"
                );
            }
            // Levin & May's loop is this one with ẋ_dc dropped: a = Γ_0·(1 + k0·k_f)·k_e.
            assert!((a_per_ke * ke - g0 * c).abs() <= 1e-15 * g0 * c);
        }
    }
}

#[test]
fn the_largest_stable_latency_is_levin_and_mays_bound() {
    // Over k_e = 1e3 … 3e5, on either side of the loop: the largest stable latency of the
    // map is the closed form's largest stable delay. What the closed form leaves out, the
    // rate coupling Φ_01·Γ_1·c (the filter's ẋ_dc, settled within the period), is 4e-9·a:
    // the grid's a stays 1e-4 away from every bound (checked).
    let (_, _, a_per_ke) = filter_discretization();
    let model = equivalent_damping();
    let op = OperatingPoint::default();
    let mut seen = std::collections::BTreeSet::new();
    for i in 0..=40 {
        let ke = 1e3 * 300f64.powf(i as f64 / 40.0);
        let a = a_per_ke * ke;
        let expected = levin_may_max_delay(a);
        let bound = |d: usize| 2.0 * (d as f64 * std::f64::consts::PI / (2 * d + 1) as f64).cos();
        assert!(
            (0..=MAX_LATENCY).all(|d| (a / bound(d) - 1.0).abs() > 1e-4),
            "k_e {ke} too close to a bound"
        );
        for side in [LatencySide::Sensor, LatencySide::Command] {
            let got = max_stable_latency(&model, ke, &op, side, MAX_LATENCY).expect("scans");
            assert_eq!(got, expected, "k_e {ke}, a = {a}, {side:?}");
        }
        seen.insert(expected);
    }
    // The grid crosses many bounds: from ≥ 50 periods down to unstable-free small delays.
    assert!(seen.len() > 10, "bounds crossed: {seen:?}");
    // The paper's walls: 19 periods at 1e4 N/m, 3 at 5e4 N/m.
    for (ke, d) in [(1e4, 19), (5e4, 3)] {
        let got = max_stable_latency(&model, ke, &op, LatencySide::Sensor, MAX_LATENCY);
        assert_eq!(got.expect("scans"), Some(d), "k_e {ke}");
    }
}

#[test]
fn only_the_total_latency_matters_to_a_single_loop() {
    // One loop, z^{−(N+M)}·L(z): the spectral radius depends on N + M alone. Tolerance:
    // 16·ε·k_e², the eigen-solver's error for these matrices (see the closed-form test
    // above: the force rows k_e times the position rows), for the same polynomial's roots
    // from differently built matrices (measured: 5e-9 at 2e4 N/m, the bound's 1.4e-6).
    // ζ = 0.7, not 1: a critically damped plant's double pole is a Jordan block, whose
    // eigenvalues the solver finds only to √ε.
    let inner = InnerLoopModel::SecondOrder {
        natural_frequency_hz: 20.0,
        damping_ratio: 0.7,
    };
    for base in [
        equivalent_damping(),
        LoopModel {
            inner_loop: inner,
            ..equivalent_damping()
        },
    ] {
        let rho = |sensor, command| {
            let m = LoopModel {
                sensor_latency: sensor,
                command_latency: command,
                ..base
            };
            let cl = closed_loop(&m, 2e4, &OperatingPoint::default()).expect("builds");
            let tol = 16.0 * f64::EPSILON * 2e4 * 2e4;
            (cl.spectral_radius().expect("ρ"), tol)
        };
        for total in [1, 3, 6] {
            let (r0, tol) = rho(total, 0);
            for m in 1..=total {
                let (r, _) = rho(total - m, m);
                assert_close(r, r0, tol, &format!("N + M = {total}"));
            }
        }
        // And the old one-period measurement delay is one period of sensor latency.
        let delayed = LoopModel {
            measurement_delay: true,
            sensor_latency: 1,
            ..base
        };
        let r = closed_loop(&delayed, 2e4, &OperatingPoint::default())
            .and_then(|c| c.spectral_radius())
            .expect("ρ");
        let (r2, tol) = rho(2, 0);
        assert_close(r, r2, tol, "measurement_delay + 1");
    }
}

#[test]
fn the_delayed_map_is_the_sampled_loop_with_delays() {
    // Iterating the map reproduces the sampled simulation with the real controller and the
    // same delay lines, tick by tick, in contact (the filter settles without losing contact
    // at these latencies). Initial delay states: the first reading (k_e·x0) and the tool held
    // at x0, as the simulation fills its lines. Tolerance as in the undelayed test: round-off
    // of 0.4 m positions (1e-12 m) times k_e, grown over the ticks.
    let inner = InnerLoopModel::SecondOrder {
        natural_frequency_hz: 20.0,
        damping_ratio: 1.0,
    };
    for (sensor, command, inner_loop) in
        [(3, 0, inner), (0, 2, inner), (2, 3, InnerLoopModel::Ideal)]
    {
        let model = LoopModel {
            sensor_latency: sensor,
            command_latency: command,
            inner_loop,
            ..LoopModel::default()
        };
        let (ke, x0) = (1e4, 0.005);
        let op = OperatingPoint::default();
        let cl = closed_loop(&model, ke, &op).expect("builds");
        let sim = SampledLoop {
            model,
            wall_stiffness: ke,
            wall_position: 0.0,
            desired_position: op.desired_penetration,
            desired_force: op.desired_force,
            initial_position: x0,
        };
        let trace = sim.simulate(0.5).expect("runs");
        assert!(trace.diverged_at.is_none());
        let n = cl.labels.len() - 1;
        let mut z = DVector::zeros(n);
        z[cl.position_index] = x0;
        for (i, l) in cl.labels.iter().enumerate() {
            match *l {
                "f_delayed" => z[i] = ke * x0,
                "command_delayed" => z[i] = x0,
                _ => {}
            }
        }
        for tick in &trace.ticks {
            assert!(tick.force > 0.0, "contact kept (the map is linear)");
            assert_close(
                cl.force(&z),
                tick.force,
                1e-7,
                &format!("N {sensor}, M {command} at t = {}", tick.t),
            );
            z = cl.step(&z);
        }
    }
}

#[test]
fn the_runners_delay_line_gives_each_value_n_ticks_later() {
    // n = 3: out = the first value for the first three ticks, then in[k − 3]. Exact: the
    // values are moved, not computed.
    let mut line = DelayLine::new(3);
    let out: Vec<i32> = (10..18).map(|v| line.pass(v)).collect();
    assert_eq!(out, [10, 10, 10, 10, 11, 12, 13, 14]);
    let mut none = DelayLine::new(0);
    assert_eq!((none.pass(4), none.pass(5)), (4, 5));
    // Refilled (a caller's override): the next three ticks give the fill, then the new ones.
    line.fill(&-1);
    assert_eq!([line.pass(1), line.pass(2), line.pass(3)], [-1; 3]);
    assert_eq!(line.pass(4), 1);
}

#[test]
fn a_latency_beyond_the_cap_is_refused_by_name() {
    for (sensor, command, name) in [
        (MAX_LATENCY + 1, 0, "sensor_latency"),
        (0, MAX_LATENCY + 1, "command_latency"),
    ] {
        let model = LoopModel {
            sensor_latency: sensor,
            command_latency: command,
            ..LoopModel::default()
        };
        match closed_loop(&model, 1e4, &OperatingPoint::default()) {
            Err(ControlError::OutOfRange { name: n, .. }) => assert_eq!(n, name),
            other => panic!("{name}: {other:?}"),
        }
    }
    // At the cap, the scan does not go past it.
    let at_cap = LoopModel {
        sensor_latency: MAX_LATENCY,
        ..equivalent_damping()
    };
    let got = max_stable_latency(
        &at_cap,
        1e3,
        &OperatingPoint::default(),
        LatencySide::Sensor,
        10,
    );
    assert_eq!(got.expect("scans"), Some(0), "no room above the cap");
}

/// fig06's flat wall at `k_e`, the tool held (the motion after the end), 4 s, with the
/// latencies `(sensor, command)` and the check's inner loop at 200 Hz (the arm's position
/// loop, motors 1e6 N·m/rad and one IK step, is far faster than the 20 Hz default).
fn fig06_held(ke: f64, latency: (usize, usize)) -> LoadedScenario {
    fig06_held_with(ke, latency, 1e4)
}

/// [`fig06_held`] with the equivalent damping's nominal stiffness `k̄_e` \[N/m\].
fn fig06_held_with(ke: f64, (sensor, command): (usize, usize), nominal: f64) -> LoadedScenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenarios/fig06.toml");
    let value = |s: &str| s.parse::<toml::Table>().expect("toml")["v"].clone();
    let edits = Edits {
        overrides: [
            ("wall.stiffness", format!("v = {{ initial = {ke:e} }}")),
            ("sensor.latency", format!("v = {sensor}")),
            ("robot.command_latency", format!("v = {command}")),
            ("task.motion.start", "v = 100.0".into()),
            ("stability.inner_loop_hz", "v = 200.0".into()),
            ("controller.nominal_stiffness", format!("v = {nominal:e}")),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), value(&v)))
        .collect(),
        max_duration: Some(4.0),
        ..Edits::default()
    };
    edits.load(Source::File(&path)).expect("fig06 loads")
}

/// Whether the arm holds: the run completes and the force error's envelope decays, its
/// largest |e_f| over 3-4 s below that over 1-2 s, or both within 1e-3 N (settled: e_ss =
/// 5e-5 N). Returns the verdict and the two maxima [N].
fn arm_holds(loaded: &LoadedScenario) -> (bool, f64, f64) {
    let log = run(loaded, &mut |_| {}).expect("runs");
    let max_in = |a: f64, b: f64| {
        log.rows
            .iter()
            .filter(|r| r.t >= a && r.t < b)
            .map(|r| r.force_error.abs())
            .fold(0.0, f64::max)
    };
    let (mid, late) = (max_in(1.0, 2.0), max_in(3.0, 4.0));
    (
        log.stats.complete && (late < mid || late.max(mid) < 1e-3),
        mid,
        late,
    )
}

#[test]
fn the_arm_confirms_the_predicted_latency_edge_within_one_period() {
    // The check's edge L (largest stable latency, from the scenario's own loop model) against
    // the arm's: at L the arm holds; beyond its edge the loop is unstable, and the unilateral
    // wall bounds the growth in a limit cycle through contact loss (|e_f| ≥ f_d = 50 N).
    // Measured: k_e = 1e4, L = 19, the arm holds at 19 and 20 (20 decays 0.73×/s; the model's
    // ρ there is 1.00014, e-fold in 14 s), at 21 it cycles at 55 N: the arm's edge is L + 1.
    // k_e = 5e4, L = 3: the arm holds at 3 and cycles at 61 N at 4, on either side. The
    // recommendation for more latency, k̄_e = 2e4 N/m: L = 7 at 5e4, the arm holds at 7 and
    // cycles at 52 N at 8.
    for (ke, side, beyond, nominal) in [
        (1e4, LatencySide::Sensor, 2, 1e4),
        (5e4, LatencySide::Sensor, 1, 1e4),
        (5e4, LatencySide::Command, 1, 1e4),
        (5e4, LatencySide::Sensor, 1, 2e4),
    ] {
        let at = |n: usize| match side {
            LatencySide::Sensor => (n, 0),
            LatencySide::Command => (0, n),
        };
        let base = fig06_held_with(ke, (0, 0), nominal);
        // The tool held: the loop at rest (no sliding, no friction estimate).
        let op = OperatingPoint::default();
        let edge = max_stable_latency(&base.loop_model(), ke, &op, side, MAX_LATENCY)
            .expect("scans")
            .expect("stable without latency");
        let (holds, mid, late) = arm_holds(&fig06_held_with(ke, at(edge), nominal));
        assert!(holds, "k_e {ke}, {side:?} {edge}: |e_f| {mid} → {late} N");
        let (holds, mid, late) = arm_holds(&fig06_held_with(ke, at(edge + beyond), nominal));
        assert!(
            !holds && late >= 50.0,
            "k_e {ke}, {side:?} {}: |e_f| {mid} → {late} N",
            edge + beyond
        );
        println!("k_e {ke}, k̄_e {nominal}: {side:?} edge {edge}, +{beyond}: {mid} → {late} N");
    }
}

#[test]
fn the_paper_walls_edges_from_the_scenario_check() {
    // The scenario's check (200 Hz inner-loop model) at rest gives the edges the arm test
    // uses: 19 and 3 periods, the ideal inner loop's Levin-May values (above).
    for (ke, edge) in [(1e4, 19), (5e4, 3)] {
        let loaded = fig06_held(ke, (0, 0));
        let got = max_stable_latency(
            &loaded.loop_model(),
            ke,
            &OperatingPoint::default(),
            LatencySide::Sensor,
            MAX_LATENCY,
        );
        assert_eq!(got.expect("scans"), Some(edge), "k_e {ke}");
    }
}

#[test]
fn the_latency_keys_are_checked_and_named() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenarios/fig06.toml");
    let text = std::fs::read_to_string(&path).expect("fig06");
    for (section, line, key) in [
        ("[sensor]", "latency = 51", "sensor.latency"),
        ("[robot]", "command_latency = 51", "robot.command_latency"),
        ("[sensor]", "latency = -1", "latency"),
        ("[robot]", "command_latency = 1.5", "command_latency"),
    ] {
        let edited = match text.contains(section) {
            true => text.replacen(section, &format!("{section}\n{line}"), 1),
            false => format!("{text}\n{section}\n{line}\n"),
        };
        let err = Scenario::load_str(&edited, &path)
            .err()
            .unwrap_or_else(|| panic!("{line} accepted"))
            .to_string();
        assert!(
            err.contains("fig06.toml") && err.contains(key),
            "{line}: {err}"
        );
    }
    // And a loaded scenario's check carries them into its loop model and its words.
    let loaded = fig06_held(1e4, (2, 1));
    let m = loaded.loop_model();
    assert_eq!((m.sensor_latency, m.command_latency), (2, 1));
    assert_eq!(
        loaded.latency_text().as_deref(),
        Some("sensor latency 2, command latency 1 control periods")
    );
    assert_eq!(fig06_held(1e4, (0, 0)).latency_text(), None);
}

#[test]
fn while_sliding_the_surface_observer_is_what_a_sensor_latency_upsets() {
    // The map while sliding (fig06's peak 0.094 m/s): the default realization tolerates one
    // period of sensor latency with its 100 Hz surface observer (which compares the encoders'
    // position, undelayed, with the delayed force), 19 with it off or on the command side.
    // On the arm (fig06 as bundled, 10 s, the 0.4 m slide): without latency max |e_f| in
    // motion is 2.6e-4 N; with 2 periods of sensor latency the observer's loop, unstable in
    // the map, is held by its slope limit and gate at 1.6 N; with it off the latency costs
    // nothing (the same 2.6e-4 N to 1e-6 N), and so does a 2-period command latency.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenarios/fig06.toml");
    let max_in_motion = |overrides: &[(&str, &str)]| {
        let edits = Edits {
            overrides: overrides
                .iter()
                .map(|(k, v)| {
                    let t: toml::Table = format!("v = {v}").parse().expect("toml");
                    ((*k).to_string(), t["v"].clone())
                })
                .collect(),
            ..Edits::default()
        };
        let loaded = edits.load(Source::File(&path)).expect("loads");
        let log = run(&loaded, &mut |_| {}).expect("runs");
        let m = forcetrack::sim::metrics::compute(&loaded, &log);
        assert!(m.complete, "{overrides:?}");
        m.max_force_error_motion_n.expect("motion")
    };
    let none = max_in_motion(&[]);
    assert!(none < 3e-4, "no latency: {none} N");
    let observed = max_in_motion(&[("sensor.latency", "2")]);
    assert!(observed > 1.0, "observer on, 2 periods: {observed} N");
    for overrides in [
        &[
            ("sensor.latency", "2"),
            ("controller.observer_cutoff_hz", "0.0"),
        ][..],
        &[("robot.command_latency", "2")][..],
    ] {
        let got = max_in_motion(overrides);
        assert_close(got, none, 1e-6, &format!("{overrides:?}"));
    }
}
