//! The exact zero-order-hold discretization of the impedance filter.

use forcetrack::control::SecondOrderFilter;
use forcetrack::control::expm::expm;
use forcetrack::control::nalgebra::DMatrix;

use crate::assert_close;

/// RK4 of m·ẍ + b·ẋ + k·x = u with u constant.
fn rk4(m: f64, b: f64, k: f64, u: f64, mut x: [f64; 2], t: f64, h: f64) -> [f64; 2] {
    let f = |s: [f64; 2]| [s[1], (u - b * s[1] - k * s[0]) / m];
    let n = (t / h).round() as usize;
    for _ in 0..n {
        let k1 = f(x);
        let k2 = f([x[0] + 0.5 * h * k1[0], x[1] + 0.5 * h * k1[1]]);
        let k3 = f([x[0] + 0.5 * h * k2[0], x[1] + 0.5 * h * k2[1]]);
        let k4 = f([x[0] + h * k3[0], x[1] + h * k3[1]]);
        for i in 0..2 {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    x
}

#[test]
fn exact_discretization_matches_fine_rk4_on_a_non_stiff_case() {
    // Under-damped (ζ ≈ 0.34), over-damped and critically damped filters, a piecewise-constant
    // input over 50 periods of 10 ms. RK4 at h = 1e-5 s has a global error ~ (ω·h)^4 ≈ 1e-16
    // per unit time: the 1e-9 tolerance is set by the issue and dominated by neither method.
    for &(m, b, k) in &[(1.0, 3.0, 20.0), (2.0, 40.0, 50.0), (1.0, 20.0, 100.0)] {
        let mut filter = SecondOrderFilter::new(m, b, k).expect("valid filter");
        let mut x = [0.0, 0.0];
        for i in 0..50 {
            let u = 5.0 * ((i as f64) * 0.37).sin() + 2.0;
            let (p, v) = filter.step(u, 0.01).expect("valid step");
            x = rk4(m, b, k, u, x, 0.01, 1e-5);
            assert_close(p, x[0], 1e-9, "position vs RK4");
            assert_close(v, x[1], 1e-9, "rate vs RK4");
        }
    }
}

#[test]
fn discretization_is_exact_and_bounded_for_enormous_damping() {
    // b = 1e9 N·s/m, m = 1 kg: the pole −1e9 1/s is 2e6 periods fast. With k = 0 the exact
    // solution is x(t) = x0 + v0·τ·(1 − e^{−t/τ}) + (u/b)·(t − τ·(1 − e^{−t/τ})), τ = m/b.
    let (m, b, dt) = (1.0, 1e9, 2e-3);
    let mut filter = SecondOrderFilter::new(m, b, 0.0).expect("valid filter");
    let tau = m / b;
    let decay = -(-dt / tau).exp_m1();
    let (mut x, mut v) = (0.0f64, 0.0f64);
    for i in 0..10_000 {
        let u = if i % 2 == 0 { 1e4 } else { -3e3 };
        let (p, r) = filter.step(u, dt).expect("valid step");
        let x_exact = x + v * tau * decay + u / b * (dt - tau * decay);
        let v_exact = v * (1.0 - decay) + u / b * decay;
        // Relative 1e-12 of the per-step increment u·T/b ≈ 2e-8 m: round-off level.
        assert_close(
            p,
            x_exact,
            1e-12 * (x_exact.abs() + (u * dt / b).abs()),
            "position, b = 1e9",
        );
        assert_close(r, v_exact, 1e-12 * (u / b).abs(), "rate, b = 1e9");
        assert!(p.is_finite() && r.is_finite());
        (x, v) = (p, r);
    }
}

#[test]
fn stiff_spring_filter_is_stable_at_any_period() {
    // m = 1, b = 1e9, k = 1e12: both poles fast (−1e3, −1e9 1/s); any period keeps the state
    // bounded by the static deflection u/k (over-damped: no overshoot) and converges to it.
    // Tolerance 1e-6 relative: at T = 1e3 s the exponential needs ~48 squarings, each adding
    // round-off (measured: 9e-8 relative).
    let u_over_k = 1e3 / 1e12;
    for &dt in &[1e-9, 1e-6, 2e-3, 1.0, 1e3] {
        let mut f = SecondOrderFilter::new(1.0, 1e9, 1e12).expect("valid");
        let mut x = 0.0;
        for _ in 0..100 {
            (x, _) = f.step(1e3, dt).expect("valid");
            assert!(
                x.is_finite() && x <= u_over_k * (1.0 + 1e-6),
                "x = {x} at dt = {dt}"
            );
        }
        if dt >= 2e-3 {
            assert_close(
                x,
                u_over_k,
                1e-6 * u_over_k,
                &format!("static deflection at dt = {dt}"),
            );
        }
    }
}

#[test]
fn matrix_exponential_satisfies_the_semigroup_property() {
    // exp(A·2h) = exp(A·h)², for a stiff non-normal matrix like the ones the paper's gains make.
    let a = DMatrix::from_row_slice(
        3,
        3,
        &[0.0, 1.0, 0.0, -1e10, -2.6e8, -2.6e8, 0.0, 0.0, -5.0],
    );
    let h = 1e-4;
    let e1 = expm(&(&a * h));
    let e2 = expm(&(&a * (2.0 * h)));
    let diff = (&e1 * &e1 - &e2).abs().max();
    // Relative to ‖exp‖ (entries up to ~1e4 here): round-off level.
    assert!(
        diff <= 1e-12 * e2.abs().max().max(1.0),
        "semigroup defect {diff:e}"
    );
}
