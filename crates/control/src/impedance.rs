//! The target impedance of eqs. (1)-(2) and its exact discretization.
//!
//! Per translational axis the position-based impedance controller of the paper (Fig. 1)
//! shapes the trajectory modification `x_dc = x_d − x_c` by the measured contact force `f`:
//!
//! ```text
//!   m·ẍ_dc + b·ẋ_dc + k·x_dc = f                                    (eq. 2)
//! ```
//!
//! with `m` \[kg\], `b` \[N·s/m\], `k` \[N/m\], `f` \[N\], `x_dc` \[m\]. The compliant trajectory
//! `x_c = x_d − x_dc` is what the inner position loop tracks.
//!
//! [`SecondOrderFilter`] integrates the more general `m·ẍ + b·ẋ + k·x = u` exactly over each
//! control period with `u` held constant (zero-order hold), via the matrix exponential of
//! [`crate::expm`]. It is therefore stable for any `m > 0`, `b ≥ 0`, `k ≥ 0` and any period:
//! the discrete poles are `exp(λ·T)` of the continuous ones, inside the unit circle whenever
//! the continuous filter is stable, even for `b/m` of 1e9 1/s.

use nalgebra::{DMatrix, Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use crate::error::{Result, non_negative, positive};
use crate::expm::zoh;

/// Target impedance `(m, b, k)` of one translational axis (eq. 2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetImpedance {
    /// Target mass `m` \[kg\], > 0. The paper uses 1 kg.
    pub mass: f64,
    /// Target damping `b` \[N·s/m\], ≥ 0. The paper uses 1e2 N·s/m.
    pub damping: f64,
    /// Target (nominal) stiffness `k`, called `k0` in the variable-stiffness law \[N/m\], ≥ 0.
    /// The paper uses 1e3 N/m.
    pub stiffness: f64,
}

impl Default for TargetImpedance {
    /// The paper's `(m, b, k0) = (1, 1e2, 1e3)`: [`TargetImpedance::PAPER`].
    fn default() -> Self {
        Self::PAPER
    }
}

impl TargetImpedance {
    /// The paper's target impedance (§4), `(m, b, k0) = (1 kg, 1e2 N·s/m, 1e3 N/m)`: the one
    /// definition of these numbers, with
    /// [`ForceTrackingGains::PAPER`](crate::ForceTrackingGains::PAPER) and
    /// [`crate::paper::DESIRED_FORCE`].
    pub const PAPER: TargetImpedance = TargetImpedance {
        mass: 1.0,
        damping: 1e2,
        stiffness: 1e3,
    };

    /// Checks that the parameters are finite, `m > 0`, `b ≥ 0`, `k ≥ 0`.
    pub fn validate(&self) -> Result<()> {
        positive("mass", self.mass)?;
        non_negative("damping", self.damping)?;
        non_negative("stiffness", self.stiffness)?;
        Ok(())
    }

    /// Steady force of pure impedance control against a linear wall (eq. 5):
    /// `f = k·k_e/(k + k_e)·(x_d − x_e)` for `x_d > x_e`, else 0.
    pub fn steady_force(&self, wall_stiffness: f64, penetration_of_desired: f64) -> f64 {
        let k = self.stiffness;
        let ke = wall_stiffness;
        if penetration_of_desired <= 0.0 || k + ke == 0.0 {
            0.0
        } else {
            k * ke / (k + ke) * penetration_of_desired
        }
    }
}

/// `m·ẍ + b·ẋ + k·x = u`, integrated exactly over steps of any length with `u` held.
///
/// The discretization `(Φ, Γ)` is cached for the last step length, so calling
/// [`SecondOrderFilter::step`] with a constant period costs two 2×2 products.
#[derive(Debug, Clone)]
pub struct SecondOrderFilter {
    mass: f64,
    damping: f64,
    stiffness: f64,
    state: Vector2<f64>,
    cache: Option<(f64, Matrix2<f64>, Vector2<f64>)>,
}

impl SecondOrderFilter {
    /// A filter at rest (`x = ẋ = 0`). Fails on non-finite or out-of-range coefficients
    /// (`mass > 0`, `damping ≥ 0`, `stiffness ≥ 0`).
    pub fn new(mass: f64, damping: f64, stiffness: f64) -> Result<Self> {
        positive("mass", mass)?;
        non_negative("damping", damping)?;
        non_negative("stiffness", stiffness)?;
        Ok(Self {
            mass,
            damping,
            stiffness,
            state: Vector2::zeros(),
            cache: None,
        })
    }

    /// Position `x` and rate `ẋ`.
    pub fn state(&self) -> (f64, f64) {
        (self.state.x, self.state.y)
    }

    /// Overwrites the state (e.g. to start a filter away from rest).
    pub fn set_state(&mut self, position: f64, rate: f64) {
        self.state = Vector2::new(position, rate);
    }

    /// The continuous-time `(A, B)` of the filter in the state `[x, ẋ]`.
    pub fn continuous(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let (m, b, k) = (self.mass, self.damping, self.stiffness);
        (
            DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k / m, -b / m]),
            DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / m]),
        )
    }

    /// The exact discretization `(Φ, Γ)` for a step `h > 0` (cached for the last `h`).
    pub fn discretization(&mut self, h: f64) -> Result<(Matrix2<f64>, Vector2<f64>)> {
        positive("period", h)?;
        if let Some((ch, phi, gamma)) = self.cache
            && ch.to_bits() == h.to_bits()
        {
            return Ok((phi, gamma));
        }
        let (a, b) = self.continuous();
        let (phi, gamma) = zoh(&a, &b, h);
        let phi = Matrix2::new(phi[(0, 0)], phi[(0, 1)], phi[(1, 0)], phi[(1, 1)]);
        let gamma = Vector2::new(gamma[(0, 0)], gamma[(1, 0)]);
        self.cache = Some((h, phi, gamma));
        Ok((phi, gamma))
    }

    /// Advances the state by `h` with input `u` held constant; returns the new `(x, ẋ)`.
    pub fn step(&mut self, u: f64, h: f64) -> Result<(f64, f64)> {
        let (phi, gamma) = self.discretization(h)?;
        self.state = phi * self.state + gamma * u;
        Ok(self.state())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn rejects_non_physical_coefficients() {
        assert!(SecondOrderFilter::new(-1.0, 1.0, 1.0).is_err());
        assert!(SecondOrderFilter::new(1.0, f64::NAN, 1.0).is_err());
        assert!(SecondOrderFilter::new(1.0, 1.0, -3.0).is_err());
        let mut f = SecondOrderFilter::new(1.0, 1.0, 1.0).expect("valid");
        assert!(f.step(1.0, 0.0).is_err());
    }

    #[test]
    fn static_gain_is_one_over_stiffness() {
        // A constant input u settles the filter at u/k: the impedance's compliance.
        let mut f = SecondOrderFilter::new(1.0, 100.0, 1e3).expect("valid");
        for _ in 0..5000 {
            f.step(18.0, 2e-3).expect("valid step");
        }
        assert_relative_eq!(f.state().0, 18.0 / 1e3, max_relative = 1e-12);
    }
}
