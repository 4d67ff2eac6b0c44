//! Two published peer laws for force tracking with position-based impedance control on an
//! unknown environment, for comparison with the paper's variable-stiffness law.
//!
//! Both are per-axis, pure and sampled like [`AxisController`](crate::AxisController): one
//! call to `update` is one control tick; the measurement is held over the coming period `dt`
//! (zero-order hold), the law's filter is integrated exactly over it
//! ([`SecondOrderFilter`]), and the command reached at the end of the period is returned.
//! Sign conventions are the crate's ([`crate::controller`]): the axis points into the
//! environment, `f > 0` is the compressive contact force (`f = k_e·(x − x_e)` on a linear
//! wall at `x_e`), the output is `x_dc = x_d − x_c` and the inner loop tracks
//! `x_c = x_d − x_dc`. Both laws read the desired position `x_d`
//! ([`AxisMeasurement::desired_position`]) because they set their own reference;
//! [`SerajiController`] also reads the measured tool position `x`
//! ([`AxisMeasurement::position`]). The desired position is taken as held over each period,
//! so the reported `offset_rate` is `ẋ_dc = −ẋ_c`.
//!
//! # Jung, Hsia & Bonitz 2004 ([`JungController`])
//!
//! S. Jung, T. C. Hsia, R. G. Bonitz, "Force tracking impedance control of robot manipulators
//! under unknown environment", IEEE Trans. Control Systems Technology 12(3), 2004, as restated
//! by Cao et al., IEEE Access 7, 2019, eqs. (5)-(13): the environment position is the
//! reference and the impedance has *null stiffness* on the force axis, plus an adaptive term,
//!
//! ```text
//!   m·ë + b·(ė + Φ(t)) = f_e − f_d,      e = x_c − x_e,
//!   Φ(t) = Φ(t−λ) + η·(f_d(t−λ) − f_e(t−λ))/b,      Φ(0) = 0,
//! ```
//!
//! with `m` \[kg\] and `b` \[N·s/m\] the target mass and damping (the [`TargetImpedance`]'s;
//! its stiffness is ignored), `λ` \[s\] the control period, `η` \[-\] the adaptation rate.
//! In that restatement `f_e` is the force on the robot measured along the axis, negative when
//! pressing. With our compressive-positive `f = −f_e` (and `f_d ↦ −f_d`), `Φ̃ = −Φ` \[m/s\]:
//!
//! ```text
//!   m·ë + b·ė = (f_d − f) + b·Φ̃,      Φ̃(t) = Φ̃(t−λ) + η·(f_d − f)(t−λ)/b.
//! ```
//!
//! **Sign check.** Close the loop on a linear wall with an ideal inner loop (`x = x_c`,
//! `f = k_e·(x_c − x_e)`) and take the continuous limit `dΦ̃/dt ≈ η·(f_d − f)/(b·λ)`. Then
//! `(m·s² + b·s + k_e)·E = b·Φ̃` and `s·Φ̃ = −η·k_e/(b·λ)·E`, so the characteristic
//! polynomial is
//!
//! ```text
//!   m·s³ + b·s² + k_e·s + σ·η·k_e/λ,      σ = +1 (the sign above), −1 (the other).
//! ```
//!
//! With `σ = +1` every coefficient is positive and Routh–Hurwitz gives stability iff
//! `b·k_e > m·η·k_e/λ`, i.e. `η < b·λ/m` whatever `k_e`. With `σ = −1` the polynomial is
//! negative at `s = 0` and positive as `s → ∞`: a real root `s > 0` with two stable ones, a
//! saddle. Substituting `f_e → −f`, `f_d → −f_d` in the impedance equation but not in the
//! update of `Φ` gives exactly that (the test `jung_other_sign_is_unstable` shows the error
//! growing by 1e3 in 0.8 s; the sampled map has a real eigenvalue 1.058).
//!
//! **Sampled stability.** The source states the sampled bound `0 < η < b·λ/(m + b·λ)`
//! ([`eta_bound`]; 1/6 for `m = 1`, `b = 100`, `λ = 2 ms`). The loop realised here (exact
//! ZOH, `Φ̃` lagging one sample, ideal inner loop) is [`jung_loop_matrix`]. Its exact bound
//! on `η` (spectral radius 1), computed at the paper's `m`, `b`, `λ`, tends to the stated
//! bound for a soft wall (0.166667 at `k_e = 0.01 N/m`) and shrinks as the wall stiffens:
//! 0.16654 at 1e2 N/m, 0.1654 at 1e3, 0.1541 at 1e4, 0.0974 at 5e4, 0.0073 at 1e5, and none
//! above ≈ 1.03e5 N/m (`k_e·λ/b ≈ 2`), where the null-stiffness wall loop itself (`η → 0`)
//! is lost. So the stated bound is the soft-wall limit, *not* a sufficient condition here:
//! `η = 0.999·b·λ/(m + b·λ)` diverges on the paper's 1e4 N/m wall (spectral radius 1.0042).
//! The continuous-time limit of the sign check above gives the looser `η < b·λ/m` (0.2).
//!
//! **Steady state.** At a fixed point `ë = 0`; `Φ̃` constant needs `f = f_d`; then
//! `b·ė = b·Φ̃`. On a fixed wall `ė = 0` (else `f` changes), so `Φ̃ = 0` and the force error
//! is exactly 0, for any linear wall and any `η ≥ 0` (the null stiffness alone integrates
//! position until `f = f_d`). On a wall moving at a constant rate `s` (`x_e = x_e0 + s·t`,
//! `s > 0` receding) the tool must follow, `ė = s`: with `η > 0` that is carried by
//! `Φ̃ = s` with zero force error (the loop is of type 2 in `x_e`); with `η = 0` it needs
//! `f_d − f = b·s`. Both hold exactly in the sampled loop too
//! ([`JungParams::steady_error`]).
//!
//! **Reference.** `x_e` is unknown. Before contact (`f ≤ contact_threshold`) the law
//! outputs `x_dc = 0` (`x_c = x_d`, like every other law here at rest). At the first tick
//! with `f > contact_threshold` it latches `x_ref = x_d − x_dc` (the compliant target then
//! commanded, so `x_c` is continuous), starts `e = x_c − x_ref` at `e = ė = 0`, `Φ̃ = 0`, and
//! thereafter commands `x_c = x_ref + e`, `x_dc = x_d − x_c`. With null stiffness the
//! reference appears nowhere in the dynamics of `e` except through the measured force: it
//! only sets the initial condition, and the steady force does not depend on it. After the
//! first touch the law stays in contact mode (a lost contact gives `f_d − f > 0`, which
//! drives the tool back in) until [`JungController::reset`].
//!
//! # After Seraji & Colbaugh 1997 ([`SerajiController`])
//!
//! H. Seraji, R. Colbaugh, "Force tracking in impedance control", Int. J. Robotics Research
//! 16(1), 1997: the indirect adaptive scheme, labelled here "after Seraji & Colbaugh 1997"
//! because their exact adaptation law could not be verified. The environment stiffness
//! `k̂_e` \[N/m\] and location `x̂_e` \[m\] are estimated on line and the reference `r` \[m\]
//! of the impedance
//!
//! ```text
//!   m·ë + b·ė + k·(x − r) = −f,      e = x − r,      f = k_e·(x − x_e)
//! ```
//!
//! is set so that its steady force is `f_d`:
//!
//! ```text
//!   r = x̂_e + f_d·(1/k̂_e + 1/k).
//! ```
//!
//! With `m`, `b`, `k` the [`TargetImpedance`]'s (the paper's `k0 = 1e3 N/m`; `k > 0` is
//! required). At steady state `x = r − f/k`; with exact estimates
//! `x_e + f/k_e = x_e + f_d/k_e + f_d/k − f/k`, i.e. `(f − f_d)·(1/k_e + 1/k) = 0`:
//! `f = f_d` exactly. With frozen estimates `(k̂_e, x̂_e)` the steady force is
//! `f = (r − x_e)/(1/k_e + 1/k)` ([`SerajiController::steady_error`]).
//!
//! **Realisation (our offset form).** The filter runs on `x_rc = r − x_c`,
//!
//! ```text
//!   m·ẍ_rc + b·ẋ_rc + k·x_rc = f,      x_c = r − x_rc,      x_dc = x_d − x_c,
//! ```
//!
//! integrated exactly with `f` held over the period. Before contact `r = x_d`, so
//! `x_rc = x_dc` and the law is the plain impedance. When `r` changes (at first touch, and
//! whenever the estimates move) the filter state is shifted by the change of `r`, so that
//! `x_c` and `ẋ_c` are continuous: this is the impedance written on `x_c`,
//! `m·ẍ_c + b·ẋ_c + k·(x_c − r) = −f`, with `r` held over the period as an input (its rate
//! not fed forward). *This is our choice*: the literal offset form would make `x_c` jump
//! with `r` (3.5 cm at first touch for the paper's numbers).
//!
//! **Estimator (our choice).** Recursive least squares with exponential forgetting on
//! `f = θ1·(x − x0) + θ2`, `θ1 = k_e`, `θ2 = k_e·(x0 − x_e)` (the force the wall would give at
//! `x0`), regressor `φ = [x − x0, 1]` with `x0` the measured position at first touch (the
//! centred form of `f = θ1·x + θ2'`, `θ2' = −k_e·x_e`, equivalent and far better
//! conditioned), fed with the measured `(x, f)` only while in contact (`f >
//! contact_threshold`); see [`WallLeastSquares`]. At first touch `k̂_e = k_prior` and
//! `x̂_e = x0 − f/k_prior`; `k̂_e` is projected onto `[k_min, k_max]`; the covariance is
//! capped at its initial value so that it does not wind up while `x` is constant.
//!
//! **Steady state with a converged estimator.** At a steady state in contact the repeated
//! sample `(x, f)` dominates the forgetting least squares, so the fit passes through the
//! operating point, `x̂_e = x − f/k̂_e`; with `x = r − f/k` that gives `f = f_d` whatever
//! `k̂_e`. The accuracy of `k̂_e` shapes the transient, not the steady force (given
//! convergence). [`SerajiController::steady_error`] is the error with *frozen* estimates
//! (e.g. while out of contact, when the estimator does not run).
//!
//! **Stability.** With exact and frozen estimates `r` is constant and the offset dynamics are
//! exactly those of the plain impedance axis ([`AxisMode::Impedance`](crate::AxisMode)),
//! shifted by the constant `r − x_d`: the closed loop with any environment has the plain
//! impedance loop's poles, and is stable whenever that loop is (e.g. with an ideal inner loop
//! on a wall `k_e` sampled at `T`, as computed by [`crate::stability`]). The estimator's
//! transient is *not* covered by this statement.
//!
//! **Known weakness.** On a surface that moves along the axis under a sliding tool, `x`
//! changes while `f` stays (ideally) at `f_d`: the regression of `f` on `x` is not
//! identifiable and pushes `k̂_e` towards 0 (or any value). The stiffness bounds
//! `[k_min, k_max]` are what keep `r` finite then; the force error is not bounded by them.
//! Two further failure modes seen in 1-D tests: if contact is lost while `r` lies short of
//! the wall (`r < x_e`), the estimator stops, `r` stays, and the tool rests in free space at
//! `x_c = r` (a stall; plain impedance would go back to `x_d`); and pinning `k̂_e` by
//! `k_min = k_max` away from the true stiffness is not a valid way to freeze it (the
//! projection leaves the covariance inconsistent, the location estimate is misdirected: on a
//! 2e4 N/m wall pinned at 1e4 N/m the tool bounced off and stalled).

use nalgebra::{Matrix2, Matrix3, Vector2};
use serde::{Deserialize, Serialize};

use crate::error::{ControlError, Result, finite, non_negative, positive};
use crate::impedance::{SecondOrderFilter, TargetImpedance};
use crate::signal::{AxisCommand, AxisMeasurement};

/// The sampled stability bound on `η` stated for Jung et al.'s law:
/// `b·λ/(m + b·λ)` (dimensionless), with `m` \[kg\], `b` \[N·s/m\], `λ` \[s\] the control period.
/// 1/6 for the paper's `m = 1`, `b = 100`, `λ = 2 ms`. It is the soft-wall limit of the exact
/// bound of the loop realised here ([`jung_loop_matrix`]), which is smaller on stiffer walls
/// (0.154 at 1e4 N/m): not a sufficient condition (module docs).
pub fn eta_bound(mass: f64, damping: f64, period: f64) -> f64 {
    damping * period / (mass + damping * period)
}

/// One period of the sampled in-contact loop of [`JungController`] with an ideal inner loop
/// (`x = x_c` at the next tick) on a linear wall of stiffness `k_e`, about its equilibrium:
///
/// ```text
///   z = [e, ė, Φ̃] (deviations),  f_d − f = −k_e·e,
///   [e, ė] ← Φ_f·[e, ė] + Γ_f·(−k_e·e + b·Φ̃),     Φ̃ ← Φ̃ − η·k_e·e/b,
/// ```
///
/// with `(Φ_f, Γ_f)` the exact ZOH discretization of `m·ë + b·ė = u` over `period`. The loop
/// is asymptotically stable iff the spectral radius of the returned matrix is below 1.
/// Fails on non-physical parameters (`m > 0`, `b > 0`, `η ≥ 0`, `k_e ≥ 0`, `period > 0`).
pub fn jung_loop_matrix(
    impedance: &TargetImpedance,
    eta: f64,
    wall_stiffness: f64,
    period: f64,
) -> Result<Matrix3<f64>> {
    impedance.validate()?;
    let b = positive("damping", impedance.damping)?;
    non_negative("eta", eta)?;
    let ke = non_negative("wall_stiffness", wall_stiffness)?;
    let mut filter = SecondOrderFilter::new(impedance.mass, b, 0.0)?;
    let (phi, gamma) = filter.discretization(period)?;
    Ok(Matrix3::new(
        phi[(0, 0)] - gamma.x * ke,
        phi[(0, 1)],
        gamma.x * b,
        phi[(1, 0)] - gamma.y * ke,
        phi[(1, 1)],
        gamma.y * b,
        -eta * ke / b,
        0.0,
        1.0,
    ))
}

/// Parameters of [`JungController`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JungParams {
    /// Adaptation rate `η` \[-\], ≥ 0 (0 disables the adaptive term: null stiffness alone).
    pub eta: f64,
    /// Contact threshold \[N\], ≥ 0: the first tick with `f >` this latches the reference.
    pub contact_threshold: f64,
}

impl Default for JungParams {
    /// `eta = 0.08`: about half the stated bound [`eta_bound`] = 1/6 for the paper's
    /// `m = 1 kg`, `b = 1e2 N·s/m`, `λ = 2 ms`, and about half the exact bound of the
    /// realised loop on the paper's 1e4 N/m wall (0.154, module docs), a margin against the
    /// inner loop's lag (both bounds assume perfect tracking). With an ideal inner loop it is
    /// stable for walls up to ≈ 6.1e4 N/m (the `η → 0` limit is ≈ 1.03e5 N/m) and
    /// settles on 1e4 N/m with a slowest time constant of 57 ms (spectral radius 0.9655).
    /// `contact_threshold = 1 N`: above sensor noise, far below the paper's `f_d = 50 N`.
    fn default() -> Self {
        Self {
            eta: 0.08,
            contact_threshold: 1.0,
        }
    }
}

impl JungParams {
    /// Checks that `eta` and `contact_threshold` are finite and non-negative.
    pub fn validate(&self) -> Result<()> {
        non_negative("eta", self.eta)?;
        non_negative("contact_threshold", self.contact_threshold)?;
        Ok(())
    }

    /// Steady force error `f_d − f` \[N\] on a linear wall moving along the axis at the
    /// constant rate `wall_rate` `s` \[m/s\] (`s > 0` receding, 0 for a fixed wall), with
    /// target damping `damping` `b` \[N·s/m\]: 0 for `η > 0` (any wall stiffness, any
    /// `s`), `b·s` for `η = 0` (module docs). Exact in the sampled loop, given stability.
    pub fn steady_error(&self, damping: f64, wall_rate: f64) -> f64 {
        if self.eta > 0.0 {
            0.0
        } else {
            damping * wall_rate
        }
    }
}

/// Jung, Hsia & Bonitz (2004): null-stiffness impedance with the environment as reference and
/// an adaptive term (module docs).
#[derive(Debug, Clone)]
pub struct JungController {
    params: JungParams,
    impedance: TargetImpedance,
    /// `m·ë + b·ė = u` on `e = x_c − x_ref`.
    filter: SecondOrderFilter,
    /// The adaptive term `Φ̃` \[m/s\] used over the coming period.
    phi: f64,
    /// `x_ref` \[m\], latched at first touch.
    reference: Option<f64>,
    /// Last command's `(x_dc, ẋ_dc)`.
    offset: (f64, f64),
}

impl JungController {
    /// A controller at rest, before contact. Fails on invalid parameters or an impedance
    /// without damping (`b > 0` is required: `Φ̃` is updated by `η·(f_d − f)/b`).
    pub fn new(params: JungParams, impedance: TargetImpedance) -> Result<Self> {
        params.validate()?;
        impedance.validate()?;
        positive("damping", impedance.damping)?;
        Ok(Self {
            params,
            impedance,
            filter: SecondOrderFilter::new(impedance.mass, impedance.damping, 0.0)?,
            phi: 0.0,
            reference: None,
            offset: (0.0, 0.0),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &JungParams {
        &self.params
    }

    /// The target impedance (its stiffness is not used).
    pub fn impedance(&self) -> &TargetImpedance {
        &self.impedance
    }

    /// The latched reference `x_ref` \[m\], `None` before the first touch.
    pub fn reference(&self) -> Option<f64> {
        self.reference
    }

    /// The adaptive term `Φ̃` \[m/s\] (in our sign, `−Φ` of the source).
    pub fn adaptive_term(&self) -> f64 {
        self.phi
    }

    /// Current `(x_dc, ẋ_dc)` (those of the last command; `(0, 0)` at rest).
    pub fn offset(&self) -> (f64, f64) {
        self.offset
    }

    /// Back to rest, before contact: forgets the reference and `Φ̃`.
    pub fn reset(&mut self) {
        self.filter.set_state(0.0, 0.0);
        self.phi = 0.0;
        self.reference = None;
        self.offset = (0.0, 0.0);
    }

    /// One control tick: reads `force`, `desired_force` and `desired_position`, holds them
    /// over `dt` and returns the command at the end of the period. Fails on a non-finite
    /// input or a period that is not finite and positive, leaving the state untouched.
    pub fn update(&mut self, m: &AxisMeasurement, dt: f64) -> Result<AxisCommand> {
        let (force, desired, xd) = m.checked_reference_inputs(dt)?;
        let error = desired - force;
        let reference = match self.reference {
            Some(r) => r,
            None if force > self.params.contact_threshold => xd - self.offset.0,
            None => {
                self.offset = (0.0, 0.0);
                return Ok(self.command(error));
            }
        };
        let b = self.impedance.damping;
        let mut filter = self.filter.clone();
        let (e, e_rate) = filter.step(error + b * self.phi, dt)?;
        let phi = self.phi + self.params.eta * error / b;
        let offset = (xd - (reference + e), -e_rate);
        if !(offset.0.is_finite() && offset.1.is_finite() && phi.is_finite()) {
            return Err(ControlError::NonFinite {
                name: "offset",
                value: offset.0,
            });
        }
        self.filter = filter;
        self.phi = phi;
        self.reference = Some(reference);
        self.offset = offset;
        Ok(self.command(error))
    }

    fn command(&self, force_error: f64) -> AxisCommand {
        AxisCommand {
            offset: self.offset.0,
            offset_rate: self.offset.1,
            force_error,
            stiffness_term: 0.0,
            stiffness: Some(0.0),
        }
    }
}

/// Parameters of [`SerajiController`] and its [`WallLeastSquares`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerajiParams {
    /// Forgetting factor `ρ` of the least squares, per tick, in (0, 1] (1: no forgetting).
    pub forgetting: f64,
    /// Stiffness prior `k_prior` \[N/m\] at first touch, > 0, within `[k_min, k_max]`.
    pub k_prior: f64,
    /// Lower bound `k_min` \[N/m\] of `k̂_e`, > 0.
    pub k_min: f64,
    /// Upper bound `k_max` \[N/m\] of `k̂_e`, ≥ `k_min`.
    pub k_max: f64,
    /// Initial standard deviation `σ_k` \[N/m\] of `θ1 = k_e`, > 0; also its cap.
    pub stiffness_std: f64,
    /// Initial standard deviation `σ_f` \[N\] of `θ2` (the wall's force at the touch
    /// position), > 0; also its cap. The initial covariance is `diag(σ_k², σ_f²)`.
    pub force_std: f64,
    /// Contact threshold \[N\], ≥ 0: the estimator runs only while `f >` this; the first such
    /// tick is the first touch.
    pub contact_threshold: f64,
}

impl Default for SerajiParams {
    /// - `forgetting = 0.995` per tick: a memory of `1/(1 − ρ)` = 200 ticks (0.4 s at 2 ms),
    ///   longer than the contact transient that excites the regression (≈ 0.1-0.3 s with
    ///   the paper's impedance) so that it is not forgotten at once, short enough to follow a
    ///   stiffness that changes along the surface within a second.
    /// - `k_prior = 1e4 N/m`: the paper's nominal wall.
    /// - `k_min = 1e3 N/m`, `k_max = 1e6 N/m`: soft tissue-like to steel-on-compliant-tool,
    ///   around the paper's 1e4 N/m.
    /// - `stiffness_std = 1e4 N/m` (σ as large as the prior: a weak prior) and
    ///   `force_std = 10 N` (the touch force is measured, uncertain by its noise).
    /// - `contact_threshold = 1 N`, as for [`JungParams`].
    fn default() -> Self {
        Self {
            forgetting: 0.995,
            k_prior: 1e4,
            k_min: 1e3,
            k_max: 1e6,
            stiffness_std: 1e4,
            force_std: 10.0,
            contact_threshold: 1.0,
        }
    }
}

impl SerajiParams {
    /// Checks ranges: `0 < forgetting ≤ 1`, `0 < k_min ≤ k_prior ≤ k_max`, positive
    /// standard deviations, `contact_threshold ≥ 0`.
    pub fn validate(&self) -> Result<()> {
        positive("forgetting", self.forgetting)?;
        if self.forgetting > 1.0 {
            return Err(ControlError::OutOfRange {
                name: "forgetting",
                value: self.forgetting,
                requirement: "must be <= 1",
            });
        }
        positive("k_prior", self.k_prior)?;
        positive("k_min", self.k_min)?;
        positive("k_max", self.k_max)?;
        if !(self.k_min <= self.k_prior && self.k_prior <= self.k_max) {
            return Err(ControlError::Inconsistent(format!(
                "need k_min <= k_prior <= k_max, got {} <= {} <= {}",
                self.k_min, self.k_prior, self.k_max
            )));
        }
        positive("stiffness_std", self.stiffness_std)?;
        positive("force_std", self.force_std)?;
        non_negative("contact_threshold", self.contact_threshold)?;
        Ok(())
    }
}

/// Recursive least squares with exponential forgetting for a linear wall,
///
/// ```text
///   f = θ1·(x − x0) + θ2,   θ1 = k_e, θ2 = k_e·(x0 − x_e),   φ = [x − x0, 1],
///   K = P·φ/(ρ + φᵀ·P·φ),   θ ← θ + K·(f − φᵀ·θ),   P ← (P − K·φᵀ·P)/ρ,
/// ```
///
/// then `θ1` projected onto `[k_min, k_max]`, `P` symmetrized and, if a diagonal entry
/// exceeds its initial value, scaled down as a whole so that none does (a cap against
/// wind-up when `x` is constant: without excitation `P` grows as `ρ⁻ⁿ` along the
/// unexcited direction). Estimates: `k̂_e = θ1`, `x̂_e = x0 − θ2/θ1`.
///
/// The on-line wall estimator of [`SerajiController`]; not the variable-stiffness law's
/// [`SurfaceObserver`](crate::observer::SurfaceObserver), which follows a moving surface.
#[derive(Debug, Clone, PartialEq)]
pub struct WallLeastSquares {
    origin: f64,
    theta: Vector2<f64>,
    covariance: Matrix2<f64>,
    initial: Vector2<f64>,
    forgetting: f64,
    bounds: (f64, f64),
}

impl WallLeastSquares {
    /// An estimator centred at `origin` `x0` \[m\] with the prior `(k_e, x_e)` = `(stiffness,
    /// location)` and the covariance of `params` (`diag(σ_k², σ_f²)`). Fails on invalid
    /// parameters or a non-finite prior.
    pub fn new(params: &SerajiParams, origin: f64, stiffness: f64, location: f64) -> Result<Self> {
        params.validate()?;
        finite("origin", origin)?;
        let k = positive("stiffness prior", stiffness)?.clamp(params.k_min, params.k_max);
        finite("location prior", location)?;
        let initial = Vector2::new(
            params.stiffness_std * params.stiffness_std,
            params.force_std * params.force_std,
        );
        Ok(Self {
            origin,
            theta: Vector2::new(k, k * (origin - location)),
            covariance: Matrix2::from_diagonal(&initial),
            initial,
            forgetting: params.forgetting,
            bounds: (params.k_min, params.k_max),
        })
    }

    /// Feeds one in-contact sample: measured position `x` \[m\] and force `f` \[N\]. Fails on
    /// non-finite data, leaving the estimator untouched.
    pub fn update(&mut self, position: f64, force: f64) -> Result<()> {
        finite("position", position)?;
        finite("force", force)?;
        let phi = Vector2::new(position - self.origin, 1.0);
        let p_phi = self.covariance * phi;
        let gain = p_phi / (self.forgetting + phi.dot(&p_phi));
        let residual = force - phi.dot(&self.theta);
        let mut theta = self.theta + gain * residual;
        theta.x = theta.x.clamp(self.bounds.0, self.bounds.1);
        let mut p = (self.covariance - gain * p_phi.transpose()) / self.forgetting;
        p = (p + p.transpose()) * 0.5;
        let excess = (p[(0, 0)] / self.initial.x).max(p[(1, 1)] / self.initial.y);
        if excess > 1.0 {
            p /= excess;
        }
        if !(theta.iter().all(|v| v.is_finite()) && p.iter().all(|v| v.is_finite())) {
            return Err(ControlError::NonFinite {
                name: "wall estimate",
                value: theta.x,
            });
        }
        self.theta = theta;
        self.covariance = p;
        Ok(())
    }

    /// `k̂_e` \[N/m\], within the bounds.
    pub fn stiffness(&self) -> f64 {
        self.theta.x
    }

    /// `x̂_e = x0 − θ2/θ1` \[m\].
    pub fn location(&self) -> f64 {
        self.origin - self.theta.y / self.theta.x
    }

    /// The covariance `P` (units: `(N/m)²`, `N²/m`, `N²`).
    pub fn covariance(&self) -> Matrix2<f64> {
        self.covariance
    }
}

/// "After Seraji & Colbaugh 1997": indirect adaptive force tracking, the impedance's reference
/// set from on-line estimates of the wall (module docs).
#[derive(Debug, Clone)]
pub struct SerajiController {
    params: SerajiParams,
    impedance: TargetImpedance,
    /// `m·ẍ_rc + b·ẋ_rc + k·x_rc = f` on `x_rc = r − x_c` (`= x_dc` before contact).
    filter: SecondOrderFilter,
    /// The estimator, from first touch on.
    estimator: Option<WallLeastSquares>,
    /// The reference `r` \[m\] of the last tick (`x_d` before contact).
    reference: f64,
    /// Last command's `(x_dc, ẋ_dc)`.
    offset: (f64, f64),
}

impl SerajiController {
    /// A controller at rest, before contact. Fails on invalid parameters or an impedance
    /// without stiffness (`k > 0` is required: `r` contains `f_d/k`).
    pub fn new(params: SerajiParams, impedance: TargetImpedance) -> Result<Self> {
        params.validate()?;
        impedance.validate()?;
        positive("stiffness", impedance.stiffness)?;
        Ok(Self {
            params,
            impedance,
            filter: SecondOrderFilter::new(impedance.mass, impedance.damping, impedance.stiffness)?,
            estimator: None,
            reference: 0.0,
            offset: (0.0, 0.0),
        })
    }

    /// Steady force error `f_d − f` \[N\] on a linear wall `(k_e, x_e)` =
    /// `(wall_stiffness, wall_position)` with frozen estimates `(k̂_e, x̂_e)` =
    /// `(estimated_stiffness, estimated_location)` and impedance stiffness `k`:
    /// `f = (r − x_e)/(1/k_e + 1/k)`, `r = x̂_e + f_d·(1/k̂_e + 1/k)` (in contact, `f > 0`).
    /// 0 with exact estimates.
    pub fn steady_error(
        stiffness: f64,
        desired_force: f64,
        wall_stiffness: f64,
        wall_position: f64,
        estimated_stiffness: f64,
        estimated_location: f64,
    ) -> f64 {
        let r = estimated_location + desired_force * (1.0 / estimated_stiffness + 1.0 / stiffness);
        desired_force - (r - wall_position) / (1.0 / wall_stiffness + 1.0 / stiffness)
    }

    /// The parameters.
    pub fn params(&self) -> &SerajiParams {
        &self.params
    }

    /// The target impedance.
    pub fn impedance(&self) -> &TargetImpedance {
        &self.impedance
    }

    /// The estimator, `None` before the first touch.
    pub fn estimator(&self) -> Option<&WallLeastSquares> {
        self.estimator.as_ref()
    }

    /// The reference `r` \[m\] used over the last period (`x_d` before contact).
    pub fn reference(&self) -> f64 {
        self.reference
    }

    /// Current `(x_dc, ẋ_dc)` (those of the last command; `(0, 0)` at rest).
    pub fn offset(&self) -> (f64, f64) {
        self.offset
    }

    /// Back to rest, before contact: forgets the estimates.
    pub fn reset(&mut self) {
        self.filter.set_state(0.0, 0.0);
        self.estimator = None;
        self.reference = 0.0;
        self.offset = (0.0, 0.0);
    }

    /// One control tick: reads `force`, `desired_force`, `desired_position` and `position`,
    /// holds them over `dt` and returns the command at the end of the period. Fails on a
    /// non-finite input or a period that is not finite and positive, leaving the state
    /// untouched.
    pub fn update(&mut self, m: &AxisMeasurement, dt: f64) -> Result<AxisCommand> {
        let (force, desired, xd) = m.checked_reference_inputs(dt)?;
        let x = finite("position", m.position)?;
        let in_contact = force > self.params.contact_threshold;
        let k = self.impedance.stiffness;
        let mut filter = self.filter.clone();
        let mut estimator = self.estimator.clone();
        // x_rc at the tick, before the step: x_dc before contact.
        let (mut x_rc, rate) = filter.state();
        let reference = match estimator.as_mut() {
            None if !in_contact => xd,
            None => {
                let k0 = self.params.k_prior;
                let mut est = WallLeastSquares::new(&self.params, x, k0, x - force / k0)?;
                est.update(x, force)?;
                let r = est.location() + desired * (1.0 / est.stiffness() + 1.0 / k);
                // x_c = x_d − x_dc continuous: x_rc = r − x_c.
                x_rc += r - xd;
                estimator = Some(est);
                r
            }
            Some(est) => {
                if in_contact {
                    est.update(x, force)?;
                }
                let r = est.location() + desired * (1.0 / est.stiffness() + 1.0 / k);
                x_rc += r - self.reference;
                r
            }
        };
        filter.set_state(x_rc, rate);
        let (x_rc, rate) = filter.step(force, dt)?;
        // x_dc = x_d − x_c = (x_d − r) + x_rc: exactly x_rc before contact.
        let offset = ((xd - reference) + x_rc, rate);
        if !(offset.0.is_finite() && offset.1.is_finite() && reference.is_finite()) {
            return Err(ControlError::NonFinite {
                name: "offset",
                value: offset.0,
            });
        }
        self.filter = filter;
        self.estimator = estimator;
        self.reference = reference;
        self.offset = offset;
        Ok(AxisCommand {
            offset: offset.0,
            offset_rate: offset.1,
            force_error: desired - force,
            stiffness_term: k * x_rc,
            stiffness: Some(k),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's control period \[s\].
    const DT: f64 = 2e-3;
    /// The test wall and task: `k_e = 1e4 N/m` at `x_e = 0.4 m`, `x_d = 0.42 m`, `f_d = 50 N`.
    const KE: f64 = 1e4;
    const XE: f64 = 0.4;
    const XD: f64 = 0.42;
    const FD: f64 = 50.0;

    fn spectral_radius(a: &Matrix3<f64>) -> f64 {
        a.complex_eigenvalues()
            .iter()
            .map(|c| c.norm())
            .fold(0.0, f64::max)
    }

    fn rho(eta: f64, ke: f64) -> f64 {
        let a = jung_loop_matrix(&TargetImpedance::default(), eta, ke, DT).expect("valid");
        spectral_radius(&a)
    }

    /// The largest `η` with `ρ < 1` on a wall `ke`, by bisection on [0, 1].
    fn eta_limit(ke: f64) -> f64 {
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if rho(mid, ke) < 1.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    fn measurement(force: f64, position: f64) -> AxisMeasurement {
        AxisMeasurement {
            force,
            desired_force: FD,
            desired_position: XD,
            position,
            ..AxisMeasurement::default()
        }
    }

    /// A 1-D loop with an ideal inner loop (`x = x_c` at the next tick) on a linear wall at
    /// `wall(t)` of stiffness `ke`, starting just touching (`x = x_e(0)`, `f = 0`). Returns
    /// the force error `f_d − f` at every tick.
    fn closed_loop(
        mut update: impl FnMut(&AxisMeasurement) -> AxisCommand,
        ke: f64,
        wall: impl Fn(f64) -> f64,
        seconds: f64,
    ) -> Vec<f64> {
        let mut x = wall(0.0);
        let n = (seconds / DT).round() as usize;
        (0..n)
            .map(|i| {
                let f = ke * (x - wall(i as f64 * DT)).max(0.0);
                x = XD - update(&measurement(f, x)).offset;
                FD - f
            })
            .collect()
    }

    fn jung(eta: f64) -> JungController {
        let params = JungParams {
            eta,
            ..JungParams::default()
        };
        JungController::new(params, TargetImpedance::default()).expect("valid")
    }

    fn run_jung(eta: f64, ke: f64, wall: impl Fn(f64) -> f64, seconds: f64) -> Vec<f64> {
        let mut c = jung(eta);
        closed_loop(|m| c.update(m, DT).expect("finite"), ke, wall, seconds)
    }

    fn run_seraji(params: SerajiParams, ke: f64, seconds: f64) -> (Vec<f64>, SerajiController) {
        let mut c = SerajiController::new(params, TargetImpedance::default()).expect("valid");
        let e = closed_loop(|m| c.update(m, DT).expect("finite"), ke, |_| XE, seconds);
        (e, c)
    }

    fn last(v: &[f64]) -> f64 {
        *v.last().expect("non-empty")
    }

    #[test]
    fn defaults_validate_and_bad_parameters_are_rejected() {
        JungParams::default().validate().expect("valid");
        SerajiParams::default().validate().expect("valid");
        let bad_eta = JungParams {
            eta: -0.1,
            ..JungParams::default()
        };
        assert!(JungController::new(bad_eta, TargetImpedance::default()).is_err());
        let no_damping = TargetImpedance {
            damping: 0.0,
            ..TargetImpedance::default()
        };
        assert!(JungController::new(JungParams::default(), no_damping).is_err());
        let no_stiffness = TargetImpedance {
            stiffness: 0.0,
            ..TargetImpedance::default()
        };
        assert!(SerajiController::new(SerajiParams::default(), no_stiffness).is_err());
        for p in [
            SerajiParams {
                forgetting: 1.01,
                ..SerajiParams::default()
            },
            SerajiParams {
                k_prior: 2e6,
                ..SerajiParams::default()
            },
            SerajiParams {
                k_min: 0.0,
                ..SerajiParams::default()
            },
            SerajiParams {
                force_std: f64::NAN,
                ..SerajiParams::default()
            },
        ] {
            assert!(p.validate().is_err(), "{p:?}");
        }
    }

    #[test]
    fn jung_converges_to_the_desired_force() {
        // Null stiffness integrates position until f = f_d: zero steady error on any linear
        // wall. The slowest sampled mode has τ = −T/ln ρ ≈ 57 ms, and the first-tick
        // overshoot is 150 N, so after 5 s (≈ 88 τ) the error is at round-off of the
        // 0.4 m positions times k_e (≈ 1e4·1e-16·0.4 ≈ 4e-13 N); 1e-6 N is a wide margin.
        let e = run_jung(0.08, KE, |_| XE, 5.0);
        println!("jung: final |e_f| = {:e} N", last(&e).abs());
        assert!(last(&e).abs() < 1e-6);
        assert!(JungParams::default().steady_error(100.0, 1e-3).abs() < f64::MIN_POSITIVE);
    }

    #[test]
    fn jung_reference_latches_at_first_touch_with_continuous_target() {
        // Before contact the offset is 0; at the first tick above the threshold x_ref = x_c
        // then commanded (= x_d), and the controller stays in contact mode.
        let mut c = jung(0.08);
        let cmd = c.update(&measurement(0.5, 0.39), DT).expect("finite");
        assert_eq!((cmd.offset, cmd.offset_rate), (0.0, 0.0));
        assert_eq!(c.reference(), None);
        c.update(&measurement(200.0, 0.42), DT).expect("finite");
        assert_eq!(c.reference(), Some(XD));
        assert_eq!(cmd.stiffness, Some(0.0));
        c.reset();
        assert_eq!(c.reference(), None);
        assert_eq!(c.offset(), (0.0, 0.0));
    }

    #[test]
    fn jung_other_sign_is_unstable() {
        // The source's sign kept with our compressive-positive force: Φ̃ ← Φ̃ − η·(f_d − f)/b.
        // The linear analysis predicts a real unstable root (a saddle); the sampled map has a
        // real eigenvalue > 1, and the error grows.
        let mut a = jung_loop_matrix(&TargetImpedance::default(), 0.08, KE, DT).expect("valid");
        a[(2, 0)] = -a[(2, 0)];
        let unstable: Vec<_> = a
            .complex_eigenvalues()
            .iter()
            .filter(|c| c.norm() > 1.0)
            .copied()
            .collect();
        println!("other sign: unstable eigenvalues {unstable:?}");
        assert_eq!(unstable.len(), 1);
        assert!(unstable[0].im.abs() < 1e-12 && unstable[0].re > 1.0);
        // Simulated with the same exact ZOH filter, contact maintained (linear wall).
        let (m, b) = (1.0, 100.0);
        let mut filter = SecondOrderFilter::new(m, b, 0.0).expect("valid");
        let mut phi = 0.0;
        let mut x = XD;
        let mut errors = Vec::new();
        for _ in 0..500 {
            let ef = FD - KE * (x - XE);
            errors.push(ef.abs());
            let (e, _) = filter.step(ef + b * phi, DT).expect("valid");
            phi -= 0.08 * ef / b;
            x = XD + e;
        }
        println!(
            "other sign: |e_f| = {:e} N at 0.2 s, {:e} N at 1 s",
            errors[100], errors[499]
        );
        assert!(errors[499] > 1e3 * errors[100]);
        // Our sign, same loop: decays.
        assert!(rho(0.08, KE) < 1.0);
    }

    #[test]
    fn jung_sampled_bound() {
        // The stated bound b·λ/(m + b·λ) = 1/6 is the soft-wall (k_e → 0) limit of the exact
        // sampled loop's bound, and it shrinks as the wall stiffens (the null-stiffness wall
        // loop itself is lost at k_e ≈ 1.03e5 N/m): it is not sufficient for this loop.
        let bound = eta_bound(1.0, 100.0, DT);
        assert!((bound - 1.0 / 6.0).abs() < 1e-15);
        let soft = eta_limit(1e-2);
        println!("eta limit: {soft:.7} at k_e = 1e-2 (stated {bound:.7})");
        assert!((soft - bound).abs() < 1e-5 * bound);
        let mut previous = soft;
        for ke in [1e2, 1e3, 1e4, 5e4] {
            let limit = eta_limit(ke);
            println!("eta limit: {limit:.6} at k_e = {ke:e}");
            assert!(limit < previous);
            previous = limit;
        }
        // At k_e = 1e4: the limit is ≈ 0.154; just below the stated bound diverges, below
        // the limit converges, twice the stated bound diverges on every wall.
        let limit = eta_limit(KE);
        assert!((limit - 0.154).abs() < 1e-3);
        assert!(rho(0.999 * bound, KE) > 1.0);
        let e = run_jung(0.999 * bound, KE, |_| XE, 5.0);
        assert!(e.iter().any(|v| (v - FD).abs() < 1e-12), "loses contact");
        let e = run_jung(0.15, KE, |_| XE, 30.0);
        println!(
            "eta = 0.15: rho = {:.6}, |e_f| = {:e} N after 30 s",
            rho(0.15, KE),
            last(&e).abs()
        );
        assert!(last(&e).abs() < 1e-6);
        for ke in [1e-2, 1e2, 1e3, 1e4, 1e5] {
            assert!(rho(2.0 * bound, ke) > 1.0);
        }
        // The default η = 0.08 is stable from soft walls up to k_e ≈ 6.1e4 N/m.
        for ke in [1e-2, 1e2, 1e3, 1e4, 6e4] {
            assert!(rho(0.08, ke) < 1.0, "k_e = {ke}");
        }
        assert!(rho(0.08, 6.2e4) > 1.0);
        assert!(eta_limit(1e5) > 0.0 && eta_limit(1.1e5) == 0.0);
    }

    #[test]
    fn jung_loop_matrix_reproduces_the_controller() {
        // Iterating the analysed map from the state after the first contact tick reproduces
        // the controller in closed loop to round-off (relative 1e-9 of the 2 cm initial
        // deviation; the map and the controller round differently).
        let mut c = jung(0.08);
        let a = jung_loop_matrix(&TargetImpedance::default(), 0.08, KE, DT).expect("valid");
        let mut x = XD; // deep first touch: f = 200 N
        let mut z: Option<nalgebra::Vector3<f64>> = None;
        let e_star = XE + FD / KE - XD; // e at f = f_d, with x_ref = x_d
        for _ in 0..300 {
            let cmd = c
                .update(&measurement(KE * (x - XE), x), DT)
                .expect("finite");
            x = XD - cmd.offset;
            let now = nalgebra::Vector3::new(
                x - c.reference().expect("in contact") - e_star,
                -cmd.offset_rate,
                c.adaptive_term(),
            );
            if let Some(zp) = z {
                let predicted = a * zp;
                assert!(
                    (predicted - now).norm() < 1e-9 * 0.02,
                    "{predicted} vs {now}"
                );
            }
            z = Some(now);
        }
    }

    #[test]
    fn jung_ramp_wall_has_zero_lag() {
        // x_e(t) = 0.4 + s·t: type 2 in x_e, so with η > 0 the steady error is exactly 0
        // (Φ̃ = s carries the motion); with η = 0 it is b·s. Margins: round-off of the
        // 0.4 m positions times k_e (1e-12 N), after 5 s ≈ 88 τ.
        for s in [1e-3, -1e-3] {
            let wall = move |t: f64| XE + s * t;
            let e = run_jung(0.08, KE, wall, 5.0);
            println!("ramp s = {s}: e_f = {:e} N", last(&e));
            assert!(last(&e).abs() < 1e-6);
            let e = run_jung(0.0, KE, wall, 5.0);
            let expected = JungParams {
                eta: 0.0,
                ..JungParams::default()
            }
            .steady_error(100.0, s);
            println!(
                "ramp s = {s}, η = 0: e_f = {:e} N, b·s = {expected}",
                last(&e)
            );
            assert!((last(&e) - expected).abs() < 1e-6);
        }
    }

    #[test]
    fn seraji_exact_prior_converges_to_the_desired_force() {
        // k_e = k_prior: the first-touch initialisation x̂_e = x − f/k_prior is exact, every
        // later residual is 0, the estimates stay exact and the loop is the plain impedance
        // about r = x_e + f_d·(1/k_e + 1/k): f → f_d. After 5 s the error is at round-off.
        let (e, c) = run_seraji(SerajiParams::default(), KE, 5.0);
        let est = c.estimator().expect("touched");
        println!(
            "seraji k_e = prior: e_f = {:e} N, k̂ = {}, x̂ = {}",
            last(&e),
            est.stiffness(),
            est.location()
        );
        assert!(last(&e).abs() < 1e-6);
        assert!((est.stiffness() - KE).abs() < 1e-9 * KE);
        assert!((est.location() - XE).abs() < 1e-12);
        let r = XE + FD * (1.0 / KE + 1.0 / 1e3);
        assert!((c.reference() - r).abs() < 1e-12);
    }

    #[test]
    fn seraji_learns_a_stiffer_wall() {
        // k_e = 2e4 against a prior 1e4: the first-touch x̂_e is 2 cm off; the approach
        // transient (x from 0.42 to 0.4025 m) excites the regression. Measured: the error
        // is below 1e-3 N from 0.32 s on, ≈ 6e-10 N at 5 s; k̂ within ≈ 5e-6 relative.
        let ke = 2e4;
        let (e, c) = run_seraji(SerajiParams::default(), ke, 5.0);
        let est = c.estimator().expect("touched");
        let settled = e
            .iter()
            .rposition(|v| v.abs() > 1e-3)
            .map(|i| i as f64 * DT);
        println!(
            "seraji k_e = 2e4: e_f = {:e} N, |e_f| > 1e-3 N last at {settled:?} s, k̂ = {}, x̂ = {}",
            last(&e),
            est.stiffness(),
            est.location()
        );
        assert!(last(&e).abs() < 1e-3);
        assert!(settled.expect("transient") < 1.0);
        assert!((est.stiffness() - ke).abs() < 1e-4 * ke);
        assert!((est.location() - XE).abs() < 1e-6);
    }

    #[test]
    fn seraji_steady_error_closed_form() {
        // Exact estimates: 0. Wrong frozen estimates: the plain impedance's steady force with
        // x_d = r (TargetImpedance::steady_force, eq. 5), an independent formula.
        let k = 1e3;
        assert!(SerajiController::steady_error(k, FD, KE, XE, KE, XE).abs() < 1e-12);
        let (k_hat, x_hat) = (1.5e4, 0.401);
        let r = x_hat + FD * (1.0 / k_hat + 1.0 / k);
        let f = TargetImpedance::default().steady_force(KE, r - XE);
        let closed = SerajiController::steady_error(k, FD, KE, XE, k_hat, x_hat);
        assert!((closed - (FD - f)).abs() < 1e-9);
    }

    #[test]
    fn seraji_target_is_continuous_at_first_touch() {
        // The reference jumps from x_d to r at first touch; the filter state is shifted so
        // that x_c = x_d − x_dc moves only by the impedance's response over one period.
        let mut s = SerajiController::new(SerajiParams::default(), TargetImpedance::default())
            .expect("valid");
        let before = s.update(&measurement(0.0, 0.39), DT).expect("finite");
        let at = s.update(&measurement(200.0, XD), DT).expect("finite");
        let jump = (XD - at.offset) - (XD - before.offset);
        let r = s.reference();
        println!(
            "first touch: r − x_d = {} m, x_c moved by {jump:e} m",
            r - XD
        );
        // One period of m·ẍ = k·(r − x_c) − f from rest: |Δx_c| ≤ |k·(r − x_c) − f|·T²/(2m).
        let bound = (1e3 * (r - XD) - 200.0).abs() * DT * DT / 2.0;
        assert!(jump.abs() <= bound * (1.0 + 1e-9), "{jump} vs {bound}");
        assert!(r - XD > 0.01);
    }

    #[test]
    fn rls_recovers_a_linear_wall_from_a_sinusoid() {
        // f = k_e·(x − x_e) exactly, x = 0.41 + 5 mm·sin(2π·2 Hz·t) sampled at 2 ms, from a
        // wrong prior (1e4 N/m, 5 mm off). With exact data the only error is the prior's,
        // forgotten as ρ^n (0.995^5000 ≈ 1e-11); round-off of the centred regression is
        // ≈ 1e-13. Hence 1e-9 relative.
        let (ke, xe) = (3e4, 0.4);
        let mut est =
            WallLeastSquares::new(&SerajiParams::default(), 0.41, 1e4, 0.405).expect("valid");
        for i in 0..5000 {
            let x = 0.41 + 5e-3 * (2.0 * std::f64::consts::PI * 2.0 * i as f64 * DT).sin();
            est.update(x, ke * (x - xe)).expect("finite");
        }
        let (k_err, x_err) = (
            (est.stiffness() - ke).abs() / ke,
            (est.location() - xe).abs() / xe,
        );
        println!("rls: relative errors k {k_err:e}, x_e {x_err:e}");
        assert!(k_err < 1e-9 && x_err < 1e-9);
    }

    #[test]
    fn rls_covariance_does_not_wind_up_without_excitation() {
        // 60 s at a constant operating point: without the cap P would grow as 0.995^-n along
        // the unexcited direction (e^150); with it no diagonal entry exceeds its initial value,
        // and with exact data the estimates stay where they are.
        let p = SerajiParams::default();
        let mut est = WallLeastSquares::new(&p, 0.405, 1e4, 0.4).expect("valid");
        for _ in 0..30_000 {
            est.update(0.405, 50.0).expect("finite");
        }
        let cov = est.covariance();
        println!("rls: P after 60 s unexcited = {cov:?}");
        assert!(cov[(0, 0)] <= p.stiffness_std.powi(2) * (1.0 + 1e-12));
        assert!(cov[(1, 1)] <= p.force_std.powi(2) * (1.0 + 1e-12));
        assert!((est.stiffness() - 1e4).abs() < 1e-9);
        assert!((est.location() - 0.4).abs() < 1e-12);
        // Projection onto [k_min, k_max].
        let mut est = WallLeastSquares::new(&p, 0.4, 1e4, 0.399).expect("valid");
        est.update(0.41, 1e9).expect("finite");
        assert!(est.stiffness() <= p.k_max);
    }

    #[test]
    fn non_finite_input_is_rejected_and_state_untouched() {
        // A controller that saw a bad tick must continue bit-identically with one that did
        // not see it.
        let bad = [
            AxisMeasurement {
                force: f64::NAN,
                ..measurement(0.0, 0.41)
            },
            AxisMeasurement {
                desired_force: f64::INFINITY,
                ..measurement(30.0, 0.41)
            },
            AxisMeasurement {
                desired_position: f64::NAN,
                ..measurement(30.0, 0.41)
            },
            AxisMeasurement {
                position: f64::NEG_INFINITY,
                ..measurement(30.0, 0.41)
            },
        ];
        let good = |i: usize| measurement(10.0 + i as f64, 0.401 + 1e-4 * i as f64);
        let mut j = jung(0.08);
        let mut j_twin = jung(0.08);
        let params = SerajiParams {
            k_prior: 2e4,
            ..SerajiParams::default()
        };
        let mut s = SerajiController::new(params, TargetImpedance::default()).expect("valid");
        let mut s_twin = s.clone();
        for i in 0..20 {
            let m = good(i);
            let (a, b) = (j.update(&m, DT), j_twin.update(&m, DT));
            assert_eq!(a, b);
            let (a, b) = (s.update(&m, DT), s_twin.update(&m, DT));
            assert_eq!(a, b);
            for (k, bm) in bad.iter().enumerate() {
                // Jung does not read the position: it may accept that one.
                if k < 3 {
                    assert!(j.update(bm, DT).is_err());
                }
                assert!(s.update(bm, DT).is_err());
            }
            assert!(j.update(&m, f64::NAN).is_err());
            assert!(s.update(&m, 0.0).is_err());
            assert_eq!(j.offset(), j_twin.offset());
            assert_eq!(s.offset(), s_twin.offset());
            assert_eq!(s.estimator(), s_twin.estimator());
        }
    }
}
