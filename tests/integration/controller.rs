//! The per-axis controller: product form, realizations, purity.

use forcetrack::control::{
    AxisConfig, AxisController, AxisMeasurement, AxisMode, ControlError, ForceTrackingGains,
    ImpedanceController, Realization, TargetImpedance,
};

use crate::assert_close;

fn meas(force: f64) -> AxisMeasurement {
    AxisMeasurement {
        force,
        desired_force: 50.0,
        ..AxisMeasurement::default()
    }
}

#[test]
fn stiffness_is_undefined_not_infinite_where_the_offset_vanishes() {
    // At rest with zero force the first tick moves x_dc by ~1e-8 m only; the product form
    // never divides, and k(t) is reported only where |x_dc| ≥ 1e-9 m.
    let mut c = AxisController::new(AxisConfig::paper_force_tracking()).expect("valid");
    let cmd = c
        .update(&meas(50.0 * 1e6 / (1.0 + 1e6)), 2e-3)
        .expect("tick");
    // At the equilibrium force the filter moves only by round-off (u ≈ 1e6·50·ε ≈ 1e-8 N
    // over b_eff = 2.6e8 N·s/m).
    assert!(cmd.offset.abs() < 1e-15, "x_dc = {}", cmd.offset);
    assert_eq!(cmd.stiffness, None);
    // The stiffness term k(t)·x_dc = k0·α itself is well defined: it carries the force.
    assert!((cmd.stiffness_term - 50.0 * 1e6 / (1.0 + 1e6)).abs() < 1e-6);
}

#[test]
fn equivalent_damping_rest_point_is_eq13() {
    // Holding the measured force at f* = K·f_d/(1 + K) leaves the filter at rest; any other
    // force moves it in the direction that corrects the error.
    let mut c = AxisController::new(AxisConfig::paper_force_tracking()).expect("valid");
    let f_star = 50.0 * 1e6 / (1.0 + 1e6);
    for _ in 0..10 {
        let cmd = c.update(&meas(f_star), 2e-3).expect("tick");
        assert!(cmd.offset_rate.abs() < 1e-15, "ẋ_dc = {}", cmd.offset_rate);
    }
    let cmd = c.update(&meas(60.0), 2e-3).expect("tick");
    assert!(
        cmd.offset > 0.0,
        "too much force: x_c retracts (x_dc grows)"
    );
    c.reset();
    let cmd = c.update(&meas(40.0), 2e-3).expect("tick");
    assert!(cmd.offset < 0.0, "too little force: x_c advances");
    // Its rate is (u/b_eff)(1 − e^{−b_eff T/m}) ≈ u/b_eff, u = (1 + K)f − K f_d.
    let b_eff = 100.0 + 1e3 * 26.0 * 1e4;
    let u = (1.0 + 1e6) * 40.0 - 1e6 * 50.0;
    assert_close(
        cmd.offset_rate,
        u / b_eff,
        1e-12 * (u / b_eff).abs(),
        "ẋ_dc",
    );
}

#[test]
fn impedance_axis_is_a_spring_at_steady_state() {
    let mut c = AxisController::new(AxisConfig::paper_motion()).expect("valid");
    let mut cmd = Default::default();
    for _ in 0..5000 {
        cmd = c.update(&meas(18.0), 2e-3).expect("tick");
    }
    assert_close(cmd.offset, 18.0 / 1e3, 1e-12, "x_dc = f/k");
    assert_eq!(cmd.stiffness, Some(1e3));
    assert_eq!(cmd.force_error, 0.0);
}

#[test]
fn literal_realization_differentiates_the_measured_error() {
    // kf = 0, kv = 1: u = f − k0·ė_f with ė_f = −(f_k − f_{k−1})/T.
    let cfg = AxisConfig {
        impedance: TargetImpedance::default(),
        mode: AxisMode::ForceTracking {
            gains: ForceTrackingGains { kf: 0.0, kv: 1.0 },
            realization: Realization::Literal {
                derivative_cutoff_hz: None,
            },
        },
    };
    let mut c = AxisController::new(cfg).expect("valid");
    let a = c.update(&meas(10.0), 1e-3).expect("tick");
    // First tick: no previous sample, ė_f := 0.
    assert_close(a.stiffness_term, 0.0, 0.0, "first tick D-term");
    let b = c.update(&meas(12.0), 1e-3).expect("tick");
    // ė_f = −(12 − 10)/1e-3 = −2000 N/s, stiffness term k0·k_v·ė_f = −2e6.
    assert_close(b.stiffness_term, -2e6, 1e-6, "k0·k_v·ė_f");
}

#[test]
fn updates_are_deterministic_and_pure() {
    let run = || {
        let mut c = ImpedanceController::new([
            AxisConfig::paper_force_tracking(),
            AxisConfig::paper_motion(),
            AxisConfig::paper_motion(),
        ])
        .expect("valid");
        (0..500)
            .map(|i| {
                let f = 30.0 + 20.0 * (i as f64 * 0.05).sin();
                let cmds = c
                    .update(&[meas(f), meas(0.1 * f), meas(-0.2)], 2e-3)
                    .expect("tick");
                cmds.map(|c| c.offset.to_bits())
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(run(), run(), "bit-identical commands for identical inputs");
}

#[test]
fn bad_measurements_and_periods_leave_the_state_alone() {
    let mut c = AxisController::new(AxisConfig::paper_force_tracking()).expect("valid");
    c.update(&meas(20.0), 2e-3).expect("tick");
    let before = c.offset();
    assert!(matches!(
        c.update(&meas(f64::NAN), 2e-3),
        Err(ControlError::NonFinite { name: "force", .. })
    ));
    assert!(matches!(
        c.update(&meas(20.0), 0.0),
        Err(ControlError::OutOfRange { name: "period", .. })
    ));
    assert!(matches!(
        c.update(&meas(20.0), f64::INFINITY),
        Err(ControlError::NonFinite { name: "period", .. })
    ));
    assert_eq!(c.offset(), before);
}

#[test]
fn invalid_configurations_are_typed_errors() {
    let bad_mass = AxisConfig {
        impedance: TargetImpedance {
            mass: 0.0,
            ..TargetImpedance::default()
        },
        mode: AxisMode::Impedance,
    };
    assert!(matches!(
        AxisController::new(bad_mass),
        Err(ControlError::OutOfRange { name: "mass", .. })
    ));
    let bad_nominal = AxisConfig {
        impedance: TargetImpedance::default(),
        mode: AxisMode::ForceTracking {
            gains: ForceTrackingGains::default(),
            realization: Realization::EquivalentDamping {
                nominal_stiffness: -1.0,
            },
        },
    };
    assert!(matches!(
        AxisController::new(bad_nominal),
        Err(ControlError::OutOfRange {
            name: "nominal_stiffness",
            ..
        })
    ));
    let nan_gain = AxisConfig {
        impedance: TargetImpedance::default(),
        mode: AxisMode::ForceTracking {
            gains: ForceTrackingGains {
                kf: 1e3,
                kv: f64::NAN,
            },
            realization: Realization::default(),
        },
    };
    assert!(matches!(
        AxisController::new(nan_gain),
        Err(ControlError::NonFinite { name: "kv", .. })
    ));
}

mod wall_estimate {
    //! The wall-velocity feed-forward's estimators against closed-form signals.
    use crate::assert_close;
    use forcetrack::control::law::WallFollowing;
    use forcetrack::control::observer::SurfaceObserver;
    use forcetrack::control::{AxisMeasurement, ForceTrackingGains};

    const K0: f64 = 1e3;

    fn at(force: f64, position: f64, power: f64, speed: f64, tangential: f64) -> AxisMeasurement {
        AxisMeasurement {
            force,
            desired_force: 50.0,
            position,
            tangential_power: power,
            tangential_speed: speed,
            tangential_force: tangential,
            ..AxisMeasurement::default()
        }
    }

    /// A frictionless ramp wall x_e = x_e0 + s·y crossed at ẏ = v: the force on the tool is
    /// N·(−1, s)/√(1 + s²), so F_t·v_t/f = s·v, the wall's rate, exactly; the tilt depth is
    /// (f_d/k̂_e)·(sec θ − 1)·sec θ with tan θ = s.
    #[test]
    fn ramp_wall_rate_and_tilt_are_exact() {
        let p = WallFollowing::default();
        let g = ForceTrackingGains::default();
        let (s, v, n): (f64, f64, f64) = (0.2, 0.094, 51.0);
        let root = (1.0 + s * s).sqrt();
        let f = n / root;
        let ft = n * s / root;
        let e = SurfaceObserver::default().update(&p, &g, K0, &at(f, 0.4, ft * v, v, ft), 2e-3);
        assert_close(e.wall_rate, s * v, 1e-15, "wall rate");
        let sec = root;
        assert_close(
            e.tilt_depth,
            50.0 * (sec - 1.0) * sec / 1e4,
            1e-18,
            "tilt depth at k̂_e = k̄_e",
        );
        // Out of contact nothing is fed forward.
        let e = SurfaceObserver::default().update(&p, &g, K0, &at(0.5, 0.4, 1.0, v, 1.0), 2e-3);
        assert_eq!((e.wall_rate, e.tilt_depth), (0.0, 0.0));
    }

    /// Friction biases the force direction by −μ·v; a steady force error e about e_ss is the
    /// trace of a wall-rate bias β = e·(1 + k0·k_f)/(k0·k_v·k̄_e). Fed the error that a
    /// friction μ leaves (with μ̂ = 0), μ̂ moves by the low-pass step a·μ per tick, and is
    /// frozen until the error has been in the band for settle_hold.
    #[test]
    fn friction_ratio_integrates_the_steady_error() {
        let p = WallFollowing::default();
        let g = ForceTrackingGains::default();
        let (mu, v, dt) = (0.1, 0.05, 2e-3);
        let big_k = 1.0 + K0 * g.kf;
        let c = K0 * g.kv * p.nominal_stiffness;
        let e_ss = 50.0 / big_k;
        // The error a bias −μ·v leaves: c·μ·v/(1 + k0·k_f).
        let bias_error = c * mu * v / big_k;
        let f = 50.0 - e_ss - bias_error;
        // First the error low-pass must catch up (|e − ē| < settle_band), then the error must
        // stay in the band for settle_hold: μ̂ is frozen until then.
        let mut e = SurfaceObserver::default();
        let mut ticks = 0;
        let e1 = loop {
            let next = e.update(&p, &g, K0, &at(f, 0.4, -mu * f * v, v, mu * f), dt);
            ticks += 1;
            if next.friction != 0.0 || ticks > 10_000 {
                break next;
            }
            e = next;
        };
        assert!(
            ticks as f64 * dt >= p.settle_hold,
            "μ̂ moved after {ticks} ticks, before the force settled"
        );
        let a = -(-2.0 * std::f64::consts::PI * p.friction_cutoff_hz * dt).exp_m1();
        assert_close(e1.friction, a * mu, 1e-12, "one step of μ̂");
        // With μ̂ = μ the fed-forward rate is the true (zero) wall rate, and the tilt sees a
        // flat wall.
        let mut e2 = e1;
        e2.friction = mu;
        // (A fresh surface observer, so that only μ̂ acts on the rate: its own test below.)
        e2.surface = None;
        let e3 = e2.update(
            &p,
            &g,
            K0,
            &at(
                50.0 - e_ss,
                0.4,
                -mu * (50.0 - e_ss) * v,
                v,
                mu * (50.0 - e_ss),
            ),
            dt,
        );
        assert_close(e3.wall_rate, 0.0, 1e-15, "wall rate with μ̂ = μ");
        assert_close(e3.tilt_depth, 0.0, 1e-18, "tilt with μ̂ = μ");
    }

    /// The surface observer against closed forms. A tool sliding up a frictionless ramp
    /// `x_e = x_e0 + s·y` at `f = f_d`, on the path `x = x_e + f_d·sec²θ/k_e`: the target
    /// `x̂*` moves at `s·v`, exactly what the direction says, so the innovation stays 0 and the
    /// rate is `s·v`. A bias `β` of the direction rate on a flat wall (tool at rest along the
    /// axis, `f = f_d`): `ν_k = −(T·β/a_o)·(1 − (1 − a_o)^k)`, so the fed-forward rate is
    /// `β·(1 − a_o)^k` → 0.
    #[test]
    fn surface_observer_ramp_and_bias_closed_forms() {
        let p = WallFollowing::default();
        let g = ForceTrackingGains::default();
        let (s, v, dt) = (0.2_f64, 0.094, 2e-3);
        let a = -(-2.0 * std::f64::consts::PI * p.observer_cutoff_hz * dt).exp_m1();
        let root = (1.0 + s * s).sqrt();
        let (f, ft) = (50.0, 50.0 * s);
        let mut e = SurfaceObserver::default();
        for k in 0..50 {
            let x = 0.4 + s * v * dt * k as f64 + 50.0 * root * root / 1e4;
            e = e.update(&p, &g, K0, &at(f, x, ft * v, v, ft), dt);
            assert_close(e.innovation, 0.0, 1e-15, "innovation on the ramp");
            assert_close(e.wall_rate, s * v, 1e-12, "rate on the ramp");
        }
        let beta = -0.01;
        let mut e = SurfaceObserver::default();
        for k in 0..50 {
            e = e.update(
                &p,
                &g,
                K0,
                &at(f, 0.405, beta * f, v, beta.abs() * f / v),
                dt,
            );
            let nu = -(dt * beta / a) * (1.0 - (1.0 - a).powi(k));
            assert_close(e.innovation, nu, 1e-15, "innovation under a direction bias");
            assert_close(e.wall_rate, beta * (1.0 - a).powi(k), 1e-12, "rate");
        }
        assert!(
            e.wall_rate.abs() < 1e-9,
            "the bias is gone: {}",
            e.wall_rate
        );
    }

    /// Told changes: a step of f_d (known to the controller) moves the target `x̂*` and
    /// `ξ` with it, so the innovation stays 0; a step of the wall's stiffness (unknown) moves
    /// the force and is read, as it should, as a position error `Δf·sec²θ̂/k̂_e`. At rest
    /// (below `v_min`) the observer is off and the rate is the direction's alone.
    #[test]
    fn surface_observer_is_told_of_force_steps_and_off_at_rest() {
        let p = WallFollowing::default();
        let g = ForceTrackingGains::default();
        let (v, dt) = (0.05, 2e-3);
        let mut e = SurfaceObserver::default();
        for _ in 0..10 {
            e = e.update(&p, &g, K0, &at(50.0, 0.405, 0.0, v, 0.0), dt);
        }
        let mut m = at(50.0, 0.405, 0.0, v, 0.0);
        m.desired_force = 60.0;
        let stepped = e.update(&p, &g, K0, &m, dt);
        assert_close(stepped.innovation, 0.0, 1e-15, "f_d step");
        assert_close(stepped.wall_rate, 0.0, 1e-12, "f_d step rate");
        let softer = e.update(&p, &g, K0, &at(25.0, 0.405, 0.0, v, 0.0), dt);
        assert_close(softer.innovation, 25.0 / 1e4, 1e-15, "wall stiffness step");
        // 25 N of innovation is beyond the 2 N gate: nothing is fed forward, and the observer
        // restarts from the measurement, so the next tick sees no innovation.
        assert_close(softer.wall_rate, 0.0, 1e-15, "gated rate");
        let after = softer.update(&p, &g, K0, &at(25.0, 0.405, 0.0, v, 0.0), dt);
        assert_close(after.innovation, 0.0, 1e-15, "innovation after the restart");
        let rest = e.update(&p, &g, K0, &at(25.0, 0.405, 0.0, 0.0, 0.0), dt);
        assert_eq!((rest.surface, rest.wall_rate), (None, 0.0));
    }

    /// The observer's guards, on a reading stuck at 45 N (below f_d = 50 N, a saturated
    /// sensor) while the tool slides at 5 cm/s on a flat wall and a force loop pushes it in at
    /// 2 cm/s: `x̂*` then moves with the tool, and an unguarded observer feeds that motion
    /// back as wall rate, which grows (to 0.7 m/s, 14 times the sliding speed, within 0.1 s). With the guards
    /// the observer's part of the rate never exceeds `observer_slope_limit·|v_t|` (here the
    /// clamp does it: the stuck force also drags the stiffness estimate `k̂_e` down, so
    /// `|ν|·k̂_e` stays under the gate; the gate's own closed form is the wall-stiffness step
    /// of the next test).
    #[test]
    fn surface_observer_guards_bound_a_stuck_reading() {
        let g = ForceTrackingGains::default();
        let (v, dt, push) = (0.05, 2e-3, 0.02);
        let run = |p: &WallFollowing| {
            let mut e = SurfaceObserver::default();
            let mut x = 0.405;
            let mut rates = Vec::new();
            for _ in 0..50 {
                e = e.update(p, &g, K0, &at(45.0, x, 0.0, v, 0.0), dt);
                rates.push((e.wall_rate, e.innovation * e.stiffness));
                x += dt * (e.wall_rate + push);
            }
            rates
        };
        let guarded = WallFollowing::default();
        let limit = guarded.observer_slope_limit * v;
        for (k, &(rate, nu_force)) in run(&guarded).iter().enumerate() {
            assert!(
                rate.abs() <= limit + 1e-15,
                "tick {k}: rate {rate} above {limit}"
            );
            if nu_force.abs() > guarded.observer_gate {
                assert_eq!(
                    rate, 0.0,
                    "tick {k}: a gated innovation feeds nothing forward"
                );
            }
        }
        let unguarded = WallFollowing {
            observer_slope_limit: 1e9,
            observer_gate: 1e9,
            ..WallFollowing::default()
        };
        let peak = run(&unguarded)
            .iter()
            .map(|r| r.0.abs())
            .fold(0.0, f64::max);
        assert!(
            peak > 10.0 * v,
            "without the guards it runs away: peak rate {peak} m/s"
        );
    }

    /// The wall-stiffness estimate: exact increments of f = k_e·(x − x_e) on a flat wall give
    /// k̂_e = k_e after one exciting increment (least squares of a noiseless line), and a
    /// stiffness step is followed as the forgetting factor forgets the old slope.
    #[test]
    fn stiffness_estimate_follows_a_step() {
        let p = WallFollowing::default();
        let g = ForceTrackingGains::default();
        let mut e = SurfaceObserver::default();
        let (xe, dt) = (0.4, 2e-3);
        let mut x = 0.402;
        for _ in 0..20 {
            x += 1e-5;
            e = e.update(&p, &g, K0, &at(2e4 * (x - xe), x, 0.0, 0.0, 0.0), dt);
        }
        assert_close(e.stiffness, 2e4, 1e-6, "k̂_e on a 2e4 N/m wall");
        // The step: from here the wall is 1e4 N/m. The first increment spans the step (its
        // ratio is meaningless, weight 1 of ~100); after 1000 increments the old slope's weight
        // is 0.99^1000 ≈ 4e-5.
        for _ in 0..1000 {
            x += 1e-5;
            e = e.update(&p, &g, K0, &at(1e4 * (x - xe), x, 0.0, 0.0, 0.0), dt);
        }
        assert_close(e.stiffness, 1e4, 1e4 * 1e-3, "k̂_e after the step");
        // Steady sliding (no exciting increment) keeps the estimate.
        let kept = e.stiffness;
        for _ in 0..1000 {
            e = e.update(&p, &g, K0, &at(1e4 * (x - xe), x, 0.0, 0.05, 0.0), dt);
        }
        assert_eq!(e.stiffness, kept);
    }
}

#[test]
fn impedance_schedule_keeps_the_state_and_matches_a_controller_built_with_it() {
    // Setting the impedance in force changes nothing, to the bit.
    let mut a = AxisController::new(AxisConfig::paper_force_tracking()).expect("valid");
    let mut b = a.clone();
    for _ in 0..5 {
        a.update(&meas(40.0), 2e-3).expect("tick");
        b.update(&meas(40.0), 2e-3).expect("tick");
    }
    b.set_impedance(AxisConfig::paper_force_tracking().impedance)
        .expect("same impedance");
    assert_eq!(
        a.update(&meas(41.0), 2e-3).expect("tick"),
        b.update(&meas(41.0), 2e-3).expect("tick")
    );
    // A new k0 keeps (x_dc, ẋ_dc) and the estimates, and from then on the steady error is
    // the new k0's, f_d/(1 + k0·k_f).
    let before = b.offset();
    let stiff = TargetImpedance {
        stiffness: 2000.0,
        ..AxisConfig::paper_force_tracking().impedance
    };
    b.set_impedance(stiff).expect("valid impedance");
    assert_eq!(b.offset(), before);
    assert_eq!(b.config().impedance, stiff);
    // At the new equilibrium force the filter input vanishes (to round-off): x_dc stays
    // (its rate decays within microseconds under b_eff = b + k0·k_v·k̄_e).
    let f_eq = 50.0 - ForceTrackingGains::default().steady_error(2000.0, 50.0);
    let c0 = b.offset();
    let c1 = b.update(&meas(f_eq), 2e-3).expect("tick");
    assert!(
        (c1.offset - c0.0).abs() < 1e-9 && c1.offset_rate.abs() < 1e-9,
        "{c1:?} from {c0:?}"
    );
    // Under the old k0 the same force is off its equilibrium: the filter input is
    // u = f − k0·k_f·e_f ≈ f_d/2 and x_dc drifts at u/b_eff, b_eff = b + k0·k_v·k̄_e.
    let c2 = a.update(&meas(f_eq), 2e-3).expect("tick");
    let u = f_eq - 1e3 * 1e3 * (50.0 - f_eq);
    assert_close(
        c2.offset_rate,
        u / (100.0 + 1e3 * 26.0 * 1e4),
        1e-10,
        "drift under the old k0",
    );
    // Invalid impedances and the peers are refused, the controller untouched.
    let bad = TargetImpedance {
        stiffness: -1.0,
        ..stiff
    };
    assert!(b.set_impedance(bad).is_err());
    assert_eq!(b.config().impedance, stiff);
    let mut jung = ImpedanceController::new([
        AxisConfig {
            impedance: TargetImpedance::default(),
            mode: AxisMode::JungHsiaBonitz {
                params: Default::default(),
            },
        },
        AxisConfig::paper_motion(),
        AxisConfig::paper_motion(),
    ])
    .expect("valid");
    assert!(matches!(
        jung.set_impedance(0, stiff),
        Err(ControlError::Inconsistent(_))
    ));
    assert!(jung.set_impedance(3, stiff).is_err());
    jung.set_impedance(1, stiff)
        .expect("a motion axis takes it");
}
