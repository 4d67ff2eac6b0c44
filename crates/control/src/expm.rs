//! Matrix exponential and exact zero-order-hold discretization.
//!
//! Every linear time-invariant piece of this crate (the impedance filter, the inner position
//! loop model, the 1-D reference model between events) is discretized with
//!
//! ```text
//!   ẋ = A·x + B·u,  u constant over [t, t+h]   ⇒   x(t+h) = Φ·x(t) + Γ·u,
//!   [Φ Γ]   =  exp( [A B] · h )   (top block rows)
//!   [0 I]          ( [0 0]     )
//! ```
//!
//! which is exact for any step `h` and any eigenvalues of `A`, including the very fast poles
//! (≈ −2.6e8 1/s) that the paper's gains create: no explicit integrator is stable there.
//!
//! The exponential is the scaling-and-squaring algorithm with a degree-13 Padé approximant
//! (N. J. Higham, "The scaling and squaring method for the matrix exponential revisited",
//! SIAM J. Matrix Anal. Appl. 26(4), 2005), which is accurate to a few units of round-off
//! relative to ‖exp(A)‖ for the matrices met here (stable, upper block-triangular).

use nalgebra::DMatrix;

/// Padé-13 coefficients b_0 … b_13 (Higham 2005, table 10.4).
const PADE13: [f64; 14] = [
    64_764_752_532_480_000.0,
    32_382_376_266_240_000.0,
    7_771_770_303_897_600.0,
    1_187_353_796_428_800.0,
    129_060_195_264_000.0,
    10_559_470_521_600.0,
    670_442_572_800.0,
    33_522_128_640.0,
    1_323_241_920.0,
    40_840_800.0,
    960_960.0,
    16_380.0,
    182.0,
    1.0,
];

/// θ_13: the largest 1-norm for which the degree-13 Padé approximant is accurate to unit
/// round-off in double precision.
const THETA13: f64 = 5.371_920_351_148_152;

/// Matrix exponential `exp(a)` of a square matrix.
///
/// # Panics
/// Panics if `a` is not square (a programming error, never user data). Non-finite entries
/// propagate as NaN.
pub fn expm(a: &DMatrix<f64>) -> DMatrix<f64> {
    assert!(a.is_square(), "expm of a non-square matrix");
    let n = a.nrows();
    let norm = a.column_iter().map(|c| c.abs().sum()).fold(0.0, f64::max);
    if !norm.is_finite() {
        return DMatrix::from_element(n, n, f64::NAN);
    }
    if norm == 0.0 {
        return DMatrix::identity(n, n);
    }
    let squarings = if norm > THETA13 {
        (norm / THETA13).log2().ceil() as i32
    } else {
        0
    };
    let a = a * 2f64.powi(-squarings);
    let id = DMatrix::<f64>::identity(n, n);
    let a2 = &a * &a;
    let a4 = &a2 * &a2;
    let a6 = &a4 * &a2;
    let b = &PADE13;
    let u_inner = &a6 * (&a6 * b[13] + &a4 * b[11] + &a2 * b[9])
        + &a6 * b[7]
        + &a4 * b[5]
        + &a2 * b[3]
        + &id * b[1];
    let u = &a * u_inner;
    let v = &a6 * (&a6 * b[12] + &a4 * b[10] + &a2 * b[8])
        + &a6 * b[6]
        + &a4 * b[4]
        + &a2 * b[2]
        + &id * b[0];
    let numerator = &v + &u;
    let denominator = &v - &u;
    // V − U is well conditioned for ‖A‖₁ ≤ θ13 (Higham 2005, §3), so LU always succeeds for
    // finite input; fall back to NaN rather than panicking if it ever does not.
    let mut r = denominator
        .lu()
        .solve(&numerator)
        .unwrap_or_else(|| DMatrix::from_element(n, n, f64::NAN));
    for _ in 0..squarings {
        r = &r * &r;
    }
    r
}

/// Exact zero-order-hold discretization of `ẋ = A·x + B·u` over a step `h`.
///
/// Returns `(Φ, Γ)` with `x(t+h) = Φ·x(t) + Γ·u` for `u` held constant over the step.
///
/// # Panics
/// Panics if `a` is not square or `b` has a different number of rows (programming errors).
pub fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, h: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let m = b.ncols();
    assert_eq!(b.nrows(), n, "zoh: B must have as many rows as A");
    let mut aug = DMatrix::<f64>::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * h));
    aug.view_mut((0, n), (n, m)).copy_from(&(b * h));
    let e = expm(&aug);
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn exponential_of_a_diagonal_matrix_is_elementwise() {
        let a = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![-3.0, 0.5, 20.0]));
        let e = expm(&a);
        for (i, l) in [-3.0f64, 0.5, 20.0].iter().enumerate() {
            // e^x has relative condition number |x|: even exact arithmetic on the rounded input
            // errs by |x|·ε. Allow 10× that for the Padé solve and the squarings.
            let tol = 10.0 * l.abs().max(1.0) * f64::EPSILON;
            assert_relative_eq!(e[(i, i)], l.exp(), max_relative = tol);
        }
    }

    #[test]
    fn rotation_generator_gives_a_rotation() {
        // exp([[0, -w], [w, 0]] t) = [[cos, -sin], [sin, cos]]: tests the complex-pole path.
        let w = 7.3;
        let a = DMatrix::from_row_slice(2, 2, &[0.0, -w, w, 0.0]);
        let e = expm(&a);
        assert_relative_eq!(e[(0, 0)], w.cos(), epsilon = 1e-13);
        assert_relative_eq!(e[(1, 0)], w.sin(), epsilon = 1e-13);
    }

    #[test]
    fn nilpotent_block_gives_the_polynomial() {
        // exp([[0, 1], [0, 0]] h) = [[1, h], [0, 1]]
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 2.5, 0.0, 0.0]);
        let e = expm(&a);
        assert_relative_eq!(e[(0, 1)], 2.5, epsilon = 1e-15);
        assert_relative_eq!(e[(0, 0)], 1.0, epsilon = 1e-15);
    }
}
