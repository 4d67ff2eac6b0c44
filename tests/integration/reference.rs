//! The paper's 1-D continuous-time reference model against closed-form results.

use forcetrack::control::paper::{PaperCase, RECOVERY_TOLERANCE, run_case};
use forcetrack::control::reference::{
    FeatureKind, MotionProfile, ReferenceLaw, ReferenceModel, ReferenceTrace, TriangularFeature,
    WallProfile,
};
use forcetrack::control::stiffness::StiffnessProfile;
use forcetrack::control::{ForceTrackingGains, TargetImpedance};

use crate::assert_close;

const FD: f64 = 50.0;
/// f_d/(1 + k0·k_f) for the paper's gains.
const ESS: f64 = 50.0 / (1.0 + 1e3 * 1e3);

fn flat_hold(law: ReferenceLaw, impedance: TargetImpedance, ke: f64, x_d: f64) -> ReferenceModel {
    ReferenceModel {
        impedance,
        law,
        desired_position: x_d,
        desired_force: FD,
        wall: WallProfile::flat(0.4),
        stiffness: StiffnessProfile::constant(ke),
        motion: MotionProfile {
            start: 5.0,
            duration: 1.0,
            distance: 0.0,
            strokes: 1,
        },
        duration: 3.0,
        step: 1e-3,
        initial_offset: 0.0,
    }
}

fn last_force(trace: &ReferenceTrace) -> f64 {
    trace.samples.last().expect("samples").force
}

#[test]
fn pure_impedance_settles_at_the_harmonic_mean_force_of_eq5() {
    // f = k·k_e/(k + k_e)·(x_d − x_e) (eq. 5), to 1e-9 relative. Every case is
    // under-damped or fast enough (slowest decay ≥ b/2m = 50 1/s, or k/b ≥ 10 1/s) that
    // 3 s leave less than 1e-12 of the transient.
    let cases = [
        (1e3, 1e4, 0.02),
        (1e3, 1e4, 0.001),
        (5e2, 3e3, 0.05),
        (1e4, 1e5, 0.003),
        (2e3, 2e3, 0.01),
    ];
    for (k, ke, pen) in cases {
        let imp = TargetImpedance {
            mass: 1.0,
            damping: 100.0,
            stiffness: k,
        };
        let trace = flat_hold(ReferenceLaw::PureImpedance, imp, ke, 0.4 + pen)
            .simulate()
            .expect("runs");
        let expected = k * ke / (k + ke) * pen;
        let f = last_force(&trace);
        assert!(
            ((f - expected) / expected).abs() <= 1e-9,
            "k = {k}, k_e = {ke}, x_d − x_e = {pen}: f = {f}, eq. (5) gives {expected}"
        );
        assert_close(
            imp.steady_force(ke, pen),
            expected,
            1e-12 * expected,
            "TargetImpedance::steady_force",
        );
    }
}

#[test]
fn fig05_pure_impedance_misses_the_desired_force_by_more_than_30_n() {
    let (_, m) = run_case(PaperCase::Fig05).expect("runs");
    // 1e3·1e4/1.1e4·0.02 = 18.1818… N; 1e-9 N is round-off level for this well-scaled case.
    assert_close(
        m.steady_force_n,
        1e3 * 1e4 / 1.1e4 * 0.02,
        1e-9,
        "fig05 steady force",
    );
    assert!(
        m.steady_error_n > 30.0,
        "fig05 error {} N",
        m.steady_error_n
    );
    assert_eq!(m.steady_stiffness_n_per_m, None);
    assert_eq!(m.recovery_time_s, None);
}

#[test]
fn fig06_steady_error_is_eq13() {
    let (_, m) = run_case(PaperCase::Fig06).expect("runs");
    // The issue quotes 4.99995e-5 N; the exact 50/(1 + 1e6) = 4.999995e-5 N is within 1e-9 N of it.
    assert_close(ESS, 4.99995e-5, 1e-9, "f_d/(1 + k0 k_f)");
    // 1e-9 N, from the issue; the exact propagator reaches ~1e-12 N.
    assert_close(m.steady_error_n, ESS, 1e-9, "fig06 steady error");
    assert!(!m.contact_lost);
    // k(t) = f/x_dc at rest: x_dc = x_d − x_e − f/k_e = 0.02 − 0.005 m.
    let k = m.steady_stiffness_n_per_m.expect("defined");
    assert_close(
        k,
        (FD - ESS) / (0.02 - (FD - ESS) / 1e4),
        1e-6 * k.abs(),
        "fig06 adapted stiffness",
    );
}

#[test]
fn fig07_negative_stiffness_with_no_overshoot() {
    let (trace, m) = run_case(PaperCase::Fig07).expect("runs");
    let k = m.steady_stiffness_n_per_m.expect("defined");
    // x_dc = 0.001 − 0.005 m → k = 50/(−0.004) = −1.25e4 N/m.
    assert!(k < 0.0, "stiffness {k}");
    assert_close(
        k,
        (FD - ESS) / (0.001 - (FD - ESS) / 1e4),
        1e-6 * k.abs(),
        "fig07 adapted stiffness",
    );
    assert_close(m.steady_error_n, ESS, 1e-9, "fig07 steady error");
    assert!(m.peak_force_n < FD + 1.0, "fig07 peak {} N", m.peak_force_n);
    // And much smaller than Fig. 6's impact.
    let (_, m6) = run_case(PaperCase::Fig06).expect("runs");
    assert!(m.peak_force_n < 0.5 * m6.peak_force_n);
    // k(t) is undefined where x_dc crosses zero and the log says so rather than dividing.
    assert!(
        trace
            .samples
            .iter()
            .all(|s| s.stiffness.is_none_or(f64::is_finite))
    );
}

#[test]
fn fig08_recovers_from_the_stiffness_step_on_the_slow_pole() {
    let (trace, m) = run_case(PaperCase::Fig08).expect("runs");
    let rec = m.recovery_time_s.expect("a step");
    // Dip ≈ 25 N (half the force when k_e halves), decaying with τ = k0 k_v/(1 + k0 k_f)
    // ≈ 26 ms: back within 1e-3 N after τ·ln(25/1e-3) ≈ 0.263 s (< 0.3 s, the bound).
    let tau = ForceTrackingGains::default().slow_time_constant(100.0, 1e3, 1e4);
    let predicted = tau * (25.0f64 / RECOVERY_TOLERANCE).ln();
    assert!(rec <= 0.3, "recovery {rec} s");
    assert_close(rec, predicted, 0.01, "recovery time vs the slow pole");
    // The dip: right after the step the force is half of what it was.
    let at_step: Vec<_> = trace.samples.iter().filter(|s| s.t == 5.0).collect();
    assert_eq!(at_step.len(), 2, "one sample before and one after the step");
    assert_close(
        at_step[1].force,
        0.5 * at_step[0].force,
        1e-9,
        "force halves with k_e",
    );
    assert_close(
        m.steady_error_n,
        ESS,
        1e-9,
        "e_ss before the step (k_e = 2e4)",
    );
    assert_close(
        m.final_error_n,
        ESS,
        1e-9,
        "e_ss after the step (k_e = 1e4)",
    );
}

#[test]
fn uneven_walls_cost_the_continuous_law_only_b_times_the_wall_speed() {
    // In contact the paper's law tracks a moving wall with the error b·ẋ_e/(1 + k0·k_f): the
    // D-term follows the wall, only the plain damping b lags. ≈ 1.9e-6 N at 0.094 m/s on a
    // 0.2 slope: negligible, as the paper says.
    for case in [PaperCase::Fig09, PaperCase::Fig10] {
        let (trace, m) = run_case(case).expect("runs");
        assert!(!m.contact_lost);
        let model = case.reference_model();
        let feature = model.wall.feature.expect("a feature");
        let mut checked = 0;
        for pair in trace.samples.windows(2) {
            let s = pair[1];
            let inside = (s.y - feature.center).abs();
            // Mid-flank, away from the kinks where the quasi-static picture breaks down.
            if inside > 0.01 && inside < 0.04 && s.t > model.motion.start {
                let wall_rate = (pair[1].surface - pair[0].surface) / (pair[1].t - pair[0].t);
                let expected = FD - ESS - 100.0 * wall_rate / (1.0 + 1e6);
                // 2 % of the 1.9e-6 N lag, plus round-off.
                let lag = (100.0 * wall_rate / 1e6).abs();
                assert_close(s.force, expected, 0.02 * lag + 1e-11, "force on a flank");
                checked += 1;
            }
        }
        assert!(checked > 1000, "{checked} samples checked");
        assert!(
            m.max_error_motion_n < 1e-4,
            "{}: {}",
            case.id(),
            m.max_error_motion_n
        );
    }
}

#[test]
fn burr_and_indent_are_mirror_images() {
    // In contact, the force dynamics of the law do not depend on x_d or x_e themselves, only
    // on the wall's motion, linearly: a burr and an indent of the same shape push the force
    // off its flat-wall value by equal and opposite amounts.
    let base = |kind: Option<FeatureKind>| ReferenceModel {
        wall: WallProfile {
            position: 0.4,
            feature: kind.map(|kind| TriangularFeature {
                kind,
                depth: 0.01,
                base_width: 0.1,
                center: 0.2,
            }),
        },
        desired_position: 0.43,
        ..PaperCase::Fig10.reference_model()
    };
    let flat = base(None).simulate().expect("runs");
    let burr = base(Some(FeatureKind::Burr)).simulate().expect("runs");
    let indent = base(Some(FeatureKind::Indent)).simulate().expect("runs");
    // The flat wall holds f_d − e_ss throughout the motion (to round-off).
    let f_flat = FD - ESS;
    for s in flat.samples.iter().filter(|s| s.t >= 0.9) {
        assert_close(s.force, f_flat, 1e-10, "flat wall during the motion");
    }
    assert_eq!(burr.samples.len(), indent.samples.len());
    let mut largest: f64 = 0.0;
    for (b, i) in burr
        .samples
        .iter()
        .zip(&indent.samples)
        .filter(|(b, _)| b.t >= 0.9)
    {
        assert_eq!(b.t, i.t);
        let (db, di) = (b.force - f_flat, i.force - f_flat);
        largest = largest.max(db.abs());
        // The deviations are ~1e-6 N; 1e-10 N bounds the round-off of forces of 50 N.
        assert_close(db, -di, 1e-10, "burr deviation vs minus indent deviation");
    }
    assert!(largest > 1e-6, "the feature must show at all: {largest}");
}

#[test]
fn fig11_recovers_while_crossing_the_burr() {
    let (_, m) = run_case(PaperCase::Fig11).expect("runs");
    assert!(!m.contact_lost);
    assert!(m.recovery_time_s.expect("a step") <= 0.3);
    assert_close(m.final_error_n, ESS, 1e-9, "fig11 final error");
}

#[test]
fn reference_json_shape_is_per_case() {
    let (_, m) = run_case(PaperCase::Fig06).expect("runs");
    let v = serde_json::to_value(&m).expect("serializes");
    for key in [
        "case",
        "steady_force_n",
        "steady_error_n",
        "peak_force_n",
        "steady_stiffness_n_per_m",
        "recovery_time_s",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["case"], "fig06");
    assert!(v["recovery_time_s"].is_null());
}

#[test]
fn invalid_reference_models_are_rejected() {
    let mut m = PaperCase::Fig06.reference_model();
    m.step = 0.0;
    assert!(m.simulate().is_err());
    let mut m = PaperCase::Fig06.reference_model();
    m.stiffness = StiffnessProfile::constant(f64::NAN);
    assert!(m.simulate().is_err());
    let mut m = PaperCase::Fig10.reference_model();
    if let Some(f) = m.wall.feature.as_mut() {
        f.depth = -0.01;
    }
    assert!(m.simulate().is_err());
}
