//! The sampled-data stability check, and what it predicts in sampled simulations.

use forcetrack::control::nalgebra::DVector;
use forcetrack::control::sampled::SampledLoop;
use forcetrack::control::stability::{
    InnerLoopModel, LoopModel, OperatingPoint, StiffnessScan, analyze, closed_loop,
};
use forcetrack::control::{
    AxisConfig, AxisMode, ControlError, ForceTrackingGains, Realization, TargetImpedance,
};

use crate::assert_close;

const ESS: f64 = 50.0 / (1.0 + 1e3 * 1e3);

fn literal(cutoff: Option<f64>) -> AxisConfig {
    AxisConfig {
        mode: AxisMode::ForceTracking {
            gains: ForceTrackingGains::default(),
            realization: Realization::Literal {
                derivative_cutoff_hz: cutoff,
            },
        },
        ..AxisConfig::paper_force_tracking()
    }
}

fn inner_20hz() -> InnerLoopModel {
    InnerLoopModel::SecondOrder {
        natural_frequency_hz: 20.0,
        damping_ratio: 1.0,
    }
}

#[test]
fn literal_realization_with_the_papers_gains_is_unstable_at_2ms() {
    let op = OperatingPoint::default();
    for inner_loop in [InnerLoopModel::Ideal, inner_20hz()] {
        for cutoff in [None, Some(10.0)] {
            let model = LoopModel {
                axis: literal(cutoff),
                inner_loop,
                ..LoopModel::default()
            };
            let r = analyze(&model, 1e4, &op, None).expect("analysis runs");
            assert!(
                !r.stable,
                "{inner_loop:?}, cutoff {cutoff:?}: ρ = {}",
                r.spectral_radius
            );
            assert!(
                r.spectral_radius > 10.0,
                "violently: ρ = {}",
                r.spectral_radius
            );
            assert_eq!(r.dominant_time_constant_s, None);
            // And in a sampled simulation it never settles: it diverges (or, with contact
            // lost, chatters) instead of reaching e_ss.
            let trace = SampledLoop::paper(model).simulate(5.0).expect("runs");
            let late = trace.max_error_after(50.0, 4.0);
            assert!(late > 1.0, "literal loop settled: max late error {late} N");
        }
    }
}

#[test]
fn equivalent_damping_is_stable_from_1e3_to_5e4_with_a_20hz_inner_loop() {
    let model = LoopModel {
        inner_loop: inner_20hz(),
        ..LoopModel::default()
    };
    let op = OperatingPoint::default();
    let scan = StiffnessScan {
        min: 1e3,
        max: 5e4,
        points: 60,
    };
    let r = analyze(&model, 1e4, &op, Some(&scan)).expect("runs");
    assert!(r.stable);
    let s = r.scan.expect("scan");
    assert!(s.all_stable, "ρ over the scan: {:?}", s.samples);
    assert_eq!(s.stable_range, Some((1e3, 5e4)));
    assert_close(r.predicted_steady_error_n, ESS, 1e-15, "predicted e_ss");
    assert_close(
        r.fixed_point_steady_error_n.expect("stable"),
        ESS,
        1e-10,
        "fixed point e_ss",
    );
    // It settles at e_ss in sampled simulations across the range.
    for ke in [1e3, 3e3, 1e4, 2.5e4, 5e4] {
        let sim = SampledLoop {
            wall_stiffness: ke,
            ..SampledLoop::paper(model)
        };
        let rr = analyze(&model, ke, &op, None).expect("runs");
        // Simulate 30 dominant time constants past a 1 s approach.
        let settle = 1.0 + 30.0 * rr.dominant_time_constant_s.expect("stable");
        let trace = sim.simulate(settle + 0.5).expect("runs");
        assert!(trace.diverged_at.is_none());
        for t in trace.ticks.iter().filter(|t| t.t >= settle) {
            // Within 1e-7 N of e_ss (the bound).
            assert_close(
                50.0 - t.force,
                ESS,
                1e-7,
                &format!("e_f at k_e = {ke}, t = {}", t.t),
            );
        }
    }
}

#[test]
fn the_stability_map_is_the_sampled_loop() {
    // Iterating the analysed map from a state reproduces a sampled simulation with the real
    // controller, tick by tick, while in contact: the analysis models what runs. Tolerance:
    // round-off of positions of 0.4 m (1e-12 m) times k_e.
    let models = [
        LoopModel::default(),
        LoopModel {
            inner_loop: inner_20hz(),
            measurement_delay: true,
            ..LoopModel::default()
        },
        LoopModel {
            // Over-damped pure impedance (ζ ≈ 9.5), so that the unilateral wall stays closed.
            axis: AxisConfig {
                impedance: TargetImpedance {
                    mass: 1.0,
                    damping: 2000.0,
                    stiffness: 1e3,
                },
                mode: AxisMode::Impedance,
            },
            inner_loop: inner_20hz(),
            ..LoopModel::default()
        },
        LoopModel {
            // A literal loop that is stable: (1 + k0·k_f) < 2b/(k_e·T). Its ideal inner loop
            // jumps to x_d on the first tick, so x_d is put near its equilibrium (below).
            axis: AxisConfig {
                mode: AxisMode::ForceTracking {
                    gains: ForceTrackingGains {
                        kf: 0.003,
                        kv: 1e-4,
                    },
                    realization: Realization::Literal {
                        derivative_cutoff_hz: Some(30.0),
                    },
                },
                ..AxisConfig::paper_force_tracking()
            },
            ..LoopModel::default()
        },
    ];
    for model in models {
        let ke = 1e4;
        let literal = matches!(
            model.axis.mode,
            AxisMode::ForceTracking {
                realization: Realization::Literal { .. },
                ..
            }
        );
        // x_d − x_e and the initial tool position (in contact, filter at rest; the map's wall
        // is at 0). The literal case: equilibrium force K·f_d/(1 + K) = 37.5 N, 3.75 mm.
        let (penetration, x0) = if literal {
            (0.00375, 0.003)
        } else {
            (0.02, 0.005)
        };
        let op = OperatingPoint {
            desired_force: 50.0,
            desired_penetration: penetration,
            ..OperatingPoint::default()
        };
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
        let n = cl.labels.len() - 1;
        let mut z = DVector::zeros(n);
        z[cl.position_index] = x0;
        // Previous/delayed measurements as the controller sees them on its first tick.
        for (i, l) in cl.labels.iter().enumerate() {
            if *l == "f_prev" || *l == "f_delayed" {
                z[i] = ke * x0;
            }
        }
        for tick in &trace.ticks {
            assert_close(
                cl.force(&z),
                tick.force,
                1e-7,
                &format!("{:?} at t = {}", model.axis.mode, tick.t),
            );
            z = cl.step(&z);
        }
    }
}

#[test]
fn ideal_inner_loop_boundary_matches_the_closed_form_bound() {
    // With an ideal inner loop and the filter's fast pole e^{−b_eff·T/m} ≈ 0, the loop is
    // x_dc ← x_dc + Γ·(1 + K)·k_e·(…), stable while Γ·(1 + K)·k_e < 2 with
    // Γ = (T − τ(1 − e^{−T/τ}))/b_eff, τ = m/b_eff: k_e,max ≈ 2.6e5 N/m (26·k̄_e).
    let model = LoopModel::default();
    let scan = StiffnessScan {
        min: 1e3,
        max: 1e7,
        points: 41,
    };
    let r = analyze(&model, 1e4, &OperatingPoint::default(), Some(&scan)).expect("runs");
    let (lo, hi) = r.scan.expect("scan").stable_range.expect("some stable");
    let b_eff = 100.0 + 1e3 * 26.0 * 1e4;
    let tau = 1.0 / b_eff;
    let t: f64 = 2e-3;
    let gamma = (t - tau * (-(-t / tau).exp_m1())) / b_eff;
    let bound = 2.0 / (gamma * (1.0 + 1e6));
    assert_eq!(lo, 1e3);
    // Bisection stops at 1e-4 relative.
    assert_close(hi / bound, 1.0, 2e-4, "upper stability edge / closed form");
}

#[test]
fn dominant_time_constant_tends_to_the_continuous_slow_pole() {
    // As T → 0 the sampled loop approaches the continuous one: τ → (b + k0·k_v·k_e)/((1+K)·k_e).
    let tau_c = ForceTrackingGains::default().slow_time_constant(100.0, 1e3, 1e4);
    for (t, tol) in [(1e-4, 0.01), (1e-5, 0.001)] {
        let model = LoopModel {
            period: t,
            ..LoopModel::default()
        };
        let r = analyze(&model, 1e4, &OperatingPoint::default(), None).expect("runs");
        let tau = r.dominant_time_constant_s.expect("stable");
        assert_close(tau / tau_c, 1.0, tol, &format!("τ at T = {t}"));
    }
}

#[test]
fn pure_impedance_fixed_point_is_eq5() {
    let model = LoopModel {
        axis: AxisConfig::paper_motion(),
        ..LoopModel::default()
    };
    let op = OperatingPoint::default();
    let r = analyze(&model, 1e4, &op, None).expect("runs");
    assert!(r.stable);
    let f = 1e3 * 1e4 / 1.1e4 * 0.02;
    assert_close(
        r.predicted_steady_error_n,
        50.0 - f,
        1e-12,
        "eq. (5) prediction",
    );
    assert_close(
        r.fixed_point_steady_error_n.expect("stable"),
        50.0 - f,
        1e-9,
        "fixed point",
    );
}

#[test]
fn bad_input_is_a_typed_error() {
    let op = OperatingPoint::default();
    let mut m = LoopModel::default();
    m.axis.impedance = TargetImpedance {
        mass: -1.0,
        ..TargetImpedance::default()
    };
    assert!(matches!(
        analyze(&m, 1e4, &op, None),
        Err(ControlError::OutOfRange { name: "mass", .. })
    ));
    let mut m = LoopModel::default();
    m.axis.mode = AxisMode::ForceTracking {
        gains: ForceTrackingGains {
            kf: f64::NAN,
            kv: 26.0,
        },
        realization: Realization::default(),
    };
    assert!(matches!(
        analyze(&m, 1e4, &op, None),
        Err(ControlError::NonFinite { name: "kf", .. })
    ));
    let m = LoopModel {
        period: 0.0,
        ..LoopModel::default()
    };
    assert!(matches!(
        analyze(&m, 1e4, &op, None),
        Err(ControlError::OutOfRange { name: "period", .. })
    ));
    let m = LoopModel::default();
    assert!(matches!(
        analyze(&m, -5.0, &op, None),
        Err(ControlError::OutOfRange { name: "ke", .. })
    ));
    let bad_scan = StiffnessScan {
        min: 1e4,
        max: 1e3,
        points: 10,
    };
    assert!(matches!(
        analyze(&m, 1e4, &op, Some(&bad_scan)),
        Err(ControlError::Inconsistent(_))
    ));
}

fn wall_ff() -> forcetrack::control::law::WallFollowing {
    forcetrack::control::law::WallFollowing::default()
}

fn sliding(speed: f64, friction: f64) -> OperatingPoint {
    OperatingPoint {
        sliding_speed: speed,
        friction,
        ..OperatingPoint::default()
    }
}

/// At rest on a flat wall the wall-velocity feed-forward is the equivalent damping: the same
/// one-period map, entry for entry (no extra state: `μ̂` is not updated below `v_min`).
#[test]
fn wall_feedforward_at_rest_is_the_equivalent_damping() {
    let eqd = LoopModel {
        axis: AxisConfig {
            mode: AxisMode::ForceTracking {
                gains: ForceTrackingGains::default(),
                realization: Realization::EquivalentDamping {
                    nominal_stiffness: 1e4,
                },
            },
            ..AxisConfig::paper_force_tracking()
        },
        inner_loop: inner_20hz(),
        ..LoopModel::default()
    };
    let wff = LoopModel {
        axis: AxisConfig::paper_force_tracking(),
        ..eqd
    };
    assert!(matches!(
        wff.axis.mode,
        AxisMode::ForceTracking {
            realization: Realization::WallVelocityFeedForward(_),
            ..
        }
    ));
    for ke in [5e3, 1e4, 5e4] {
        let a = closed_loop(&eqd, ke, &OperatingPoint::default()).expect("eqd");
        let b = closed_loop(&wff, ke, &OperatingPoint::default()).expect("wff");
        assert_eq!(a.matrix, b.matrix, "k_e = {ke}");
    }
}

/// The paper's axis with the surface observer off (`observer_cutoff_hz = 0`).
fn without_observer() -> AxisConfig {
    let mut axis = AxisConfig::paper_force_tracking();
    if let AxisMode::ForceTracking {
        realization: Realization::WallVelocityFeedForward(p),
        ..
    } = &mut axis.mode
    {
        p.observer_cutoff_hz = 0.0;
    }
    axis
}

/// Sliding on a flat wall with friction μ, the surface observer off: the friction ratio
/// joins the state; its fixed point is `μ̂ = μ` with `e_ss = f_d/(1 + k0·k_f)` unchanged
/// (the integral action removes the friction bias of the force direction, `−μ·v`), and the
/// loop stays stable over the 1e3..5e4 N/m with a 20 Hz inner loop.
#[test]
fn wall_feedforward_friction_estimate_converges_to_mu() {
    let model = LoopModel {
        axis: without_observer(),
        inner_loop: inner_20hz(),
        ..LoopModel::default()
    };
    for (v, mu) in [(0.05, 0.1), (0.094, 0.3)] {
        let op = sliding(v, mu);
        let cl = closed_loop(&model, 1e4, &op).expect("builds");
        let i = cl
            .labels
            .iter()
            .position(|l| *l == "friction_ratio")
            .expect("a friction state while sliding");
        let z = cl.fixed_point().expect("fixed point");
        // Linear algebra on a 6-state map: round-off far below these.
        assert_close(z[i], mu, 1e-9, "μ̂ at the fixed point");
        assert_close(50.0 - cl.force(&z), ESS, 1e-9, "e_ss while sliding");
        let rep = analyze(
            &model,
            1e4,
            &op,
            Some(&StiffnessScan {
                min: 1e3,
                max: 5e4,
                points: 41,
            }),
        )
        .expect("analysis");
        assert!(rep.stable && rep.scan.expect("scan").all_stable, "v = {v}");
    }
    // Below the sliding gate the state is absent.
    let cl = closed_loop(
        &model,
        1e4,
        &sliding(wall_ff().min_sliding_speed / 2.0, 0.1),
    )
    .expect("builds");
    assert!(!cl.labels.contains(&"friction_ratio"));
}

/// With the surface observer (the default) the observer takes the friction bias: the fixed
/// point has `ν = μ·v·T/a_o`, `μ̂ = 0` and the same `e_ss`; the loop is stable over
/// 1e3..5e4 N/m with the converged `k̂_e`, and with `k̂_e` off by a factor 2 either way (the
/// observer's gain per period is `a_o·k_e/k̂_e`); with `k̂_e` ten times too soft (a_o·k_e/k̂_e
/// ≈ 7) it is not.
#[test]
fn wall_feedforward_surface_observer_in_the_map() {
    let model = LoopModel {
        axis: AxisConfig::paper_force_tracking(),
        inner_loop: inner_20hz(),
        ..LoopModel::default()
    };
    let (v, mu, t) = (0.094, 0.1, 2e-3);
    let a = -(-2.0 * std::f64::consts::PI * wall_ff().observer_cutoff_hz * t).exp_m1();
    let cl = closed_loop(&model, 1e4, &sliding(v, mu)).expect("builds");
    let state = |name: &str| cl.labels.iter().position(|l| *l == name).expect(name);
    let (i_mu, i_xi, i_x) = (
        state("friction_ratio"),
        state("surface_target"),
        cl.position_index,
    );
    let z = cl.fixed_point().expect("fixed point");
    assert_close(z[i_mu], 0.0, 1e-9, "μ̂ at the fixed point");
    assert_close(50.0 - cl.force(&z), ESS, 1e-9, "e_ss while sliding");
    let target = z[i_x] + (50.0 - cl.force(&z)) / 1e4;
    assert_close(
        target - z[i_xi],
        mu * v * t / a,
        1e-12,
        "ν at the fixed point",
    );
    let scan = StiffnessScan {
        min: 1e3,
        max: 5e4,
        points: 41,
    };
    let rep = analyze(&model, 1e4, &sliding(v, mu), Some(&scan)).expect("analysis");
    assert!(rep.stable && rep.scan.expect("scan").all_stable);
    // A mismatched k̂_e in the observer (the map with the 20 Hz inner-loop model): any
    // underestimate down to a tenth is stable; an overestimate is stable up to about the
    // loop's own stiffness edge with this model (6.4e4 N/m), not beyond. Measured with this
    // map (spectral radius): k̂_e = 5e4 gives 0.9974-0.9975 for k_e from 1e4 to 5e4, while
    // k̂_e = 1e5 gives 1.0031 (k_e = 1e4) to 1.0117 (5e4). The estimator bounds k̂_e to
    // [k̄_e/10, 10·k̄_e] = [1e3, 1e5], so the top of that range is outside what the map
    // supports with this inner-loop model (which is ~4x conservative in k_e on the arm:
    // `stability_check_agrees_with_the_runs_beyond_its_edge`).
    let stable = |ke: f64, khat: f64| {
        let op = OperatingPoint {
            stiffness_estimate: Some(khat),
            ..sliding(v, mu)
        };
        analyze(&model, ke, &op, None).expect("analysis").stable
    };
    for ke in [1e3, 1e4, 2e4, 3e4, 5e4] {
        for ratio in [0.1, 0.5, 1.0] {
            assert!(stable(ke, ke * ratio), "k_e = {ke}, k̂_e = {}", ke * ratio);
        }
    }
    for ke in [1e4, 2e4, 3e4, 5e4] {
        assert!(stable(ke, 5e4), "k_e = {ke}, k̂_e = 5e4");
        assert!(!stable(ke, 1e5), "k_e = {ke}, k̂_e = 1e5");
    }
    // Off (or at rest) the state is absent.
    let off = LoopModel {
        axis: without_observer(),
        ..model
    };
    let cl = closed_loop(&off, 1e4, &sliding(v, mu)).expect("builds");
    assert!(!cl.labels.contains(&"surface_target"));
}

/// The friction estimate is an integral action on the force error with the filter's gain:
/// the slowest mode is set by `friction_cutoff_hz` (0.2 Hz: τ ≈ 0.8 s) and it loses no
/// stability margin against the equivalent damping at the stiffest wall of the scan.
#[test]
fn wall_feedforward_sliding_margin() {
    let model = LoopModel {
        axis: AxisConfig::paper_force_tracking(),
        inner_loop: inner_20hz(),
        ..LoopModel::default()
    };
    let rest = analyze(&model, 5e4, &OperatingPoint::default(), None).expect("rest");
    let slide = analyze(&model, 5e4, &sliding(0.094, 0.1), None).expect("sliding");
    assert!(slide.stable);
    // The extra eigenvalue sits near exp(−2π·0.2 Hz·T): within 1 % of it.
    let expected = (-2.0 * std::f64::consts::PI * 0.2 * 2e-3).exp();
    assert!(
        slide
            .eigenvalues
            .iter()
            .any(|&(re, im)| im.abs() < 1e-9
                && (re - expected).abs() < 0.01 * (1.0 - expected) + 1e-6),
        "{:?}",
        slide.eigenvalues
    );
    assert!(slide.spectral_radius <= rest.spectral_radius.max(expected) + 1e-9);
}

/// The peers' rows: Jung-Hsia-Bonitz's map with an ideal inner loop is the peers module's
/// closed form, and its fixed point has zero force error; after Seraji-Colbaugh (exact,
/// frozen estimates) the fixed point tracks f_d exactly where the map is stable (with a
/// 20 Hz inner loop the plain impedance it reduces to is lost above ≈ 1.11e4 N/m).
#[test]
fn peer_maps_match_their_closed_forms() {
    use forcetrack::control::peers::{JungParams, SerajiParams, jung_loop_matrix};
    let jung = LoopModel {
        axis: AxisConfig {
            mode: AxisMode::JungHsiaBonitz {
                params: JungParams::default(),
            },
            ..AxisConfig::paper_force_tracking()
        },
        ..LoopModel::default()
    };
    let cl = closed_loop(&jung, 1e4, &OperatingPoint::default()).expect("jung");
    let rho = cl.spectral_radius().expect("eigenvalues");
    let m3 = jung_loop_matrix(&TargetImpedance::default(), 0.08, 1e4, 2e-3).expect("closed form");
    let rho3 = m3
        .complex_eigenvalues()
        .iter()
        .map(|c| c.norm())
        .fold(0.0, f64::max);
    // The builder's extra state (the tool position, equal to the command) adds a zero
    // eigenvalue; the others are the same to round-off.
    assert_close(rho, rho3, 1e-12, "Jung spectral radius");
    let z = cl.fixed_point().expect("fixed point");
    assert_close(50.0 - cl.force(&z), 0.0, 1e-9, "Jung e_ss");
    let seraji = LoopModel {
        axis: AxisConfig {
            mode: AxisMode::SerajiColbaugh {
                params: SerajiParams::default(),
            },
            ..AxisConfig::paper_force_tracking()
        },
        inner_loop: inner_20hz(),
        ..LoopModel::default()
    };
    for ke in [5e3, 1e4] {
        let rep = analyze(&seraji, ke, &OperatingPoint::default(), None).expect("seraji");
        assert!(rep.stable, "k_e = {ke}");
        assert_close(
            rep.fixed_point_steady_error_n.expect("stable"),
            0.0,
            1e-9,
            "Seraji e_ss with exact estimates",
        );
    }
}
