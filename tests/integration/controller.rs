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
