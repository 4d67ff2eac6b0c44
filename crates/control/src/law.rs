//! The variable-target-stiffness force-tracking law of eqs. (6)-(9) and its realizations.
//!
//! # The law
//!
//! Per force-controlled axis the paper replaces the constant target stiffness by
//!
//! ```text
//!   m·ẍ_dc + b·ẋ_dc + k(t)·x_dc = f                                       (eq. 6)
//!   e_f  = f_d − f                                                        (eq. 7)
//!   k(t) = α·k0 / x_dc                                                    (eq. 8)
//!   α    = k_f·e_f + k_v·ė_f                                              (eq. 9)
//! ```
//!
//! Since `k(t)·x_dc = k0·α` exactly, the controller is implemented in product form,
//! `m·ẍ_dc + b·ẋ_dc = f − k0·α`, with no division by `x_dc` (which crosses zero during
//! every approach): `k(t)` is only *reported*, as `k0·α/x_dc`, and reported as undefined
//! (`None`) where `|x_dc| <` [`MIN_OFFSET_FOR_STIFFNESS`].
//!
//! At steady state (`ẍ_dc = ẋ_dc = ė_f = 0`) the filter gives `f = k0·k_f·e_f`, so
//!
//! ```text
//!   e_f,ss = f_d / (1 + k0·k_f)                                            (eq. 13)
//! ```
//!
//! whatever the environment: 4.99995e-5 N for the paper's `f_d = 50 N`, `k0 = k_f = 1e3`.
//!
//! # Realizations
//!
//! **[`Realization::Literal`]** estimates `ė_f` from the measured force by a backward
//! difference over the control period `T` (optionally low-pass filtered) and holds
//! `u = f − k0·(k_f·e_f + k_v·ė_f)` over the period. It is the paper's law as written and is
//! violently unstable when sampled at 2 ms with the paper's gains: with a stiff wall the force
//! loop is a discrete integrator of gain `(1 + k0·k_f)·k_e·T/b`, which must stay below 2
//! (`1 + k0·k_f < 2·b/(k_e·T)` = 10 for the paper's numbers, against 1e6).
//!
//! **[`Realization::EquivalentDamping`]** keeps the paper's continuous-time closed loop but
//! moves the D-term into the filter. With the inner loop tracking `x = x_c = x_d − x_dc` and a
//! linear wall `f = k_e·(x − x_e)` on a constrained axis (`ẋ_d = ẋ_e = 0`),
//!
//! ```text
//!   ė_f = ḟ_d − ḟ = ḟ_d − k_e·(ẋ_d − ẋ_dc) = ḟ_d + k_e·ẋ_dc,
//! ```
//!
//! so the D-term is a damping on `x_dc`: `k0·k_v·ė_f = k0·k_v·ḟ_d + k0·k_v·k_e·ẋ_dc`.
//! Replacing the unknown `k_e` by a nominal (upper-bound) stiffness `k̄_e` gives the linear
//! time-invariant filter
//!
//! ```text
//!   m·ẍ_dc + (b + k0·k_v·k̄_e)·ẋ_dc = (1 + k0·k_f)·f − k0·k_f·f_d − k0·k_v·ḟ_d
//! ```
//!
//! which is integrated exactly with the measured force held over each period (no numerical
//! derivative of a measured signal anywhere). At `k_e = k̄_e` its slow pole is the paper's,
//! `≈ −(1 + k0·k_f)·k_e/(b + k0·k_v·k_e) ≈ −38.5 1/s`; `e_ss` is unchanged (eq. 13) for any
//! `k_e`; the sampled loop is stable while `(1 + k0·k_f)·k_e·T < 2·(b + k0·k_v·k̄_e)`
//! (ideal inner loop), i.e. for `k_e` up to ≈ 26·k̄_e at the paper's numbers.
//!
//! The price: the realization damps `x_dc` relative to the world where the paper's D-term
//! damps it relative to the wall. Where the wall moves under the tool (a slope `s` crossed at
//! speed `v`) the force lags by `e ≈ τ·k̄_e·s·v`, `τ = k0·k_v/(1 + k0·k_f)` (see
//! [`ForceTrackingGains::slope_lag`]); the paper's continuous-time law shows none.

use serde::{Deserialize, Serialize};

use crate::error::{Result, non_negative, positive};

/// `|x_dc|` \[m\] below which the adapted stiffness `k(t) = k0·α/x_dc` is reported as undefined.
pub const MIN_OFFSET_FOR_STIFFNESS: f64 = 1e-9;

/// Gains of the force-tracking law (eq. 9). The nominal stiffness `k0` is the target
/// impedance's [`stiffness`](crate::TargetImpedance::stiffness).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceTrackingGains {
    /// Proportional gain `k_f` \[m/N\] (`α` is a length, so that `k0·α` is a force); the paper
    /// uses 1e3.
    pub kf: f64,
    /// Derivative gain `k_v` \[m·s/N\]; the paper uses 26.
    pub kv: f64,
}

impl Default for ForceTrackingGains {
    /// The paper's `(k_f, k_v) = (1e3, 26)`: [`ForceTrackingGains::PAPER`].
    fn default() -> Self {
        Self::PAPER
    }
}

impl ForceTrackingGains {
    /// The paper's force gains (§4), `(k_f, k_v) = (1e3, 26)`: the one definition of these
    /// numbers, with [`TargetImpedance::PAPER`](crate::TargetImpedance::PAPER) and
    /// [`crate::paper::DESIRED_FORCE`].
    pub const PAPER: ForceTrackingGains = ForceTrackingGains { kf: 1e3, kv: 26.0 };

    /// Checks that both gains are finite and non-negative.
    pub fn validate(&self) -> Result<()> {
        non_negative("kf", self.kf)?;
        non_negative("kv", self.kv)?;
        Ok(())
    }

    /// The steady force-tracking error `f_d/(1 + k0·k_f)` of eq. (13) \[N\].
    pub fn steady_error(&self, k0: f64, desired_force: f64) -> f64 {
        desired_force / (1.0 + k0 * self.kf)
    }

    /// Time constant `τ = k0·k_v/(1 + k0·k_f)` \[s\] of the slow force pole in the limit of a
    /// stiff wall (`k0·k_v·k_e ≫ b`): ≈ 26 ms for the paper's gains.
    pub fn force_time_constant(&self, k0: f64) -> f64 {
        k0 * self.kv / (1.0 + k0 * self.kf)
    }

    /// Slow closed-loop pole time constant \[s\] of the continuous law for a wall `k_e` with
    /// damping `b`: `(b + k0·k_v·k_e)/((1 + k0·k_f)·k_e)`.
    pub fn slow_time_constant(&self, damping: f64, k0: f64, wall_stiffness: f64) -> f64 {
        (damping + k0 * self.kv * wall_stiffness) / ((1.0 + k0 * self.kf) * wall_stiffness)
    }

    /// Force lag \[N\] of the equivalent-damping realization on a wall slope `s` (dimensionless,
    /// wall-normal displacement per unit travel) crossed at speed `v` \[m/s\]:
    /// `b_eff·s·v/(1 + k0·k_f)` with `b_eff = b + k0·k_v·k̄_e`.
    pub fn slope_lag(
        &self,
        damping: f64,
        k0: f64,
        nominal_stiffness: f64,
        slope_speed: f64,
    ) -> f64 {
        (damping + k0 * self.kv * nominal_stiffness) * slope_speed.abs() / (1.0 + k0 * self.kf)
    }
}

/// How the derivative term of eq. (9) is realized in a sampled controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Realization {
    /// The law as written: `ė_f` by a backward difference of the measured error over the
    /// control period, optionally passed through a first-order low-pass. Unstable when sampled
    /// with the paper's gains; offered for fidelity and to show that failure.
    Literal {
        /// Cut-off \[Hz\] of a first-order low-pass on the differenced `ė_f`; `None` (the
        /// default) for the raw difference.
        #[serde(default)]
        derivative_cutoff_hz: Option<f64>,
    },
    /// The D-term as the equivalent damping `k0·k_v·k̄_e` on `x_dc` (module docs).
    EquivalentDamping {
        /// The nominal (upper-bound) environment stiffness `k̄_e` \[N/m\]; 1e4 N/m by default.
        nominal_stiffness: f64,
    },
    /// The equivalent damping plus the part of the D-term it drops: a feed-forward of the
    /// wall's velocity along the axis, sensed from the contact force direction and corrected
    /// for friction on line (module docs, [`WallFollowing`]). The default for full
    /// simulations.
    #[serde(rename = "wall-velocity-feedforward")]
    WallVelocityFeedForward(WallFollowing),
}

/// Parameters of [`Realization::WallVelocityFeedForward`].
///
/// # What it computes
///
/// The paper's D-term damps `x_dc` relative to the wall, `k0·k_v·ė_f` with
/// `ė_f = ḟ_d + k_e·(ẋ_dc + ẋ_e)` on a constrained axis; the equivalent damping keeps
/// `k0·k_v·k̄_e·ẋ_dc` and drops `k0·k_v·k̄_e·ẋ_e`, the wall's own velocity along the axis
/// under a sliding tool. This realization feeds it forward, and on a tilted face also the
/// depth the tilt asks for:
///
/// ```text
///   m·ẍ_f + (b + k0·k_v·k̄_e)·ẋ_f = (1 + k0·k_f)·f − k0·k_f·f_d − k0·k_v·ḟ_d − k0·k_v·k̄_e·ẋ̂_e
///   x_dc = x_f − x_t
/// ```
///
/// with the wall estimated from what the sensors measure and no wall geometry:
///
/// ```text
///   d    = (F_t·v_t)/f                           force direction × sliding velocity  [m/s]
///   ẋ̂_e  = d + μ̂·|v_t|                            (0 while f ≤ f_min)
///   μ̂   ← μ̂ + a_μ·(e_f − e_ss)·(1 + k0·k_f)/(k0·k_v·k̄_e·|v_t|)   while sliding, settled
///   tan θ̂ = |F_t + μ̂·f·v̂_t| / f,   x_t = (f_d/k̂_e)·(sec θ̂ − 1)·sec θ̂
///   k̂_e  = Σλ Δx·Δf / Σλ Δx²                      on flat patches, exciting increments only
/// ```
///
/// and, while the tool slides in contact, a surface observer that corrects `d` from the tip
/// position `x` (joint encoders through forward kinematics) and the force:
///
/// ```text
///   x̂*_k = x_k − x_t,k + (f_d − f_k)·sec²θ̂_k / k̂_e    where the tool should be for f_d
///   ν_k  = x̂*_k − ξ_k                                  innovation against the prediction
///   ẋ̂_e  = d_k + a_o·ν_k/T + μ̂·|v_t|,   a_o = 1 − exp(−2π·f_o·T)
///   ξ_{k+1} = ξ_k + T·d_k + a_o·ν_k                     (ξ = x̂* when sliding begins)
/// ```
///
/// - **Wall velocity.** On a frictionless wall the contact force is along the surface normal
///   `ν`, so for a surface `x = x_e(y, z)` under a tool sliding at `v_t` (the commanded
///   tangential velocity), `ẋ_e = −(ν_t·v_t)/ν_x = (F_t·v_t)/f` exactly; for a ball tool the
///   same holds for its centre's offset surface, which is what the tool follows.
/// - **Friction.** Coulomb friction adds `−μ·N·v̂_t` to `F_t`, which biases `d` by `−μ·|v_t|`
///   (to first order in the slope); a wall-rate bias `β` leaves a steady force error
///   `k0·k_v·k̄_e·β/(1 + k0·k_f)`, so `μ̂` is that error's quasi-static inverse, low-passed at
///   `friction_cutoff_hz`: an integral action on the force error, normalised by the speed, run
///   only while the tool slides (`|v_t| > v_min`) and the force is settled
///   (`|(e_f − e_ss) − ē| < settle_band` for `settle_hold` seconds, `ē` the error
///   low-passed at `settle_cutoff_hz`), so that a stiffness step or an impact does not leak
///   into it.
/// - **Tilt.** On a face tilted by `θ` the sensed force along the axis is `N·cos θ`: holding
///   it at `f_d` takes a normal penetration deeper by `(f_d/k̄_e)·(sec θ − 1)`, and so
///   `x_t` along the axis, commanded at once instead of through the force loop's `τ`. That
///   depth scales with `1/k_e`, so it uses an on-line estimate `k̂_e`: least squares of the
///   force increments on the position increments (joint encoders through forward
///   kinematics) with forgetting, where the wall is flat (it does not move under the tool
///   there), bounded, starting from `k̄_e`. It enters no feedback gain: the filter keeps `k̄_e`.
/// - **Surface observer.** `d` is the rate of the surface only where the force direction is
///   the surface normal: friction tilts it (above), and so does the contact model at a
///   concave corner, where the two faces' normals are blended within `blend_width` of the
///   bisector and the sensed direction turns flat ~1 mm before the geometry does (fig09's
///   indent vertex: 0.86 N from `d` alone). The tool position says where the surface really
///   is: on a face tilted by `θ`, `f = k_e·cos²θ·(x − x_0)`, so one Newton step
///   `x + (f_d − f)·sec²θ̂/k̂_e` is where the tool should be, and less the commanded `x_t` it
///   moves at the rate `d` describes (the path at constant normal depth). `ξ` integrates the
///   rate the observer fed forward; the innovation `ν` is what `d` missed, and a fraction
///   `a_o` of it per period joins the rate: a complementary filter, `d` at high frequency
///   (no lag), the position at low frequency (no bias). In steady sliding on a face
///   `ν → 0`; with friction it settles at `ν = μ·|v_t|·T/a_o` and takes over from `μ̂`
///   (which then settles at 0 on a flat wall). A change of `f_d` or of `k̂_e` moves `x̂*`,
///   not the wall: `ξ` is moved with it, so neither reads as wall motion. A step of the
///   wall's own stiffness (unknown to the controller) does: the observer then acts as a
///   force feedback normalised by `k̂_e`, which speeds the recovery (fig08: 0.205 → 0.104 s).
///   Its loop gain per period is `a_o·k_e/k̂_e` about a flat wall (`x̂*` does not depend on
///   `x` when `k̂_e = k_e`): the stability map carries `ξ` as a state, at the converged
///   `k̂_e` unless told otherwise ([`crate::stability::OperatingPoint::stiffness_estimate`]).
///   It runs only while sliding (`|v_t| > v_min`); at rest the realization is the
///   equivalent damping's, entry for entry.
/// - **Observer guards.** The observer believes that the force responds to the position
///   with the stiffness `k̂_e`. A reading that does not (stuck, saturated) makes `x̂*` move
///   with the tool, and the rate it feeds forward would chase it into the wall (fig10_faults'
///   45 N saturation diverged within 0.1 s). Two guards keep it to what a moving surface can
///   explain: the correction is clamped to `|a_o·ν/T| ≤ s_max·|v_t|` (`observer_slope_limit`,
///   a slope error of at most `atan s_max`; the indent's vertex needs 0.14, friction `μ`
///   needs `μ`), and an innovation worth more than `observer_gate` in force (`|ν|·k̂_e > 2 N`;
///   the bundled walls' largest is 0.36 N) restarts it from the measurement (`ξ = x̂*`)
///   without a correction that tick: a wall-stiffness step (25 N at fig08's step), an
///   impact, a faulty reading. With them the saturation fault ends at 83 N of true force
///   (69 N without the observer) and the run completes. Both are inactive about the
///   equilibrium (the gate always; the clamp for friction `μ < s_max`, where the observer's
///   steady correction `μ·|v_t|` stays inside it), so the map's linearization is unchanged;
///   what they do in a transient is not covered by it.
/// - **Stability with a wrong `k̂_e`.** The map with the 20 Hz inner-loop model is stable for
///   any underestimate down to `k̄_e/10` and for overestimates up to about the loop's own
///   stiffness edge (`k̂_e = 5e4` stable, `1e5` not, for `k_e` from 1e4 to 5e4; the test
///   `wall_feedforward_surface_observer_in_the_map`). The estimate's bound `10·k̄_e = 1e5`
///   lies beyond that with this conservative model; the arm itself tracks `k_e = 1e5`.
///
/// On a flat frictionless wall `F_t = 0`, so everything the equivalent damping guarantees
/// holds unchanged: `e_ss = f_d/(1 + k0·k_f)` for any `k_e`. Nothing here scales with the
/// unknown `k_e` in a feedback path but the observer's `k_e/k̂_e`: `d` and `θ̂` are ratios
/// of forces, `μ̂` integrates the error with a gain set by the filter, the observer divides
/// by the on-line `k̂_e`, so the loop stays as stable at high `k_e` as the equivalent
/// damping's (the stability map includes `μ̂` and `ξ`; `x_t` has zero gain about a
/// frictionless flat wall's equilibrium; with friction it depends on `μ̂` through `θ̂`, a slow
/// second-order path the map leaves out).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallFollowing {
    /// The nominal environment stiffness `k̄_e` \[N/m\] of the equivalent damping; 1e4 N/m
    /// by default.
    pub nominal_stiffness: f64,
    /// Contact force \[N\] above which the wall is estimated and fed forward; 1 N by default.
    pub min_contact_force: f64,
    /// Cut-off \[Hz\] of the friction-ratio estimate `μ̂`; 0.2 Hz by default (slow against a
    /// feature's crossing and against the force loop's 25 ms).
    pub friction_cutoff_hz: f64,
    /// Cut-off \[Hz\] of the low-passed error `ē` of the settled gate; 2 Hz by default.
    pub settle_cutoff_hz: f64,
    /// Settled gate: `|(e_f − e_ss) − ē|` below this \[N\]; 0.5 N by default.
    pub settle_band: f64,
    /// Settled gate: … and so for at least this long \[s\] (since contact began or the error
    /// last left the band); 0.5 s by default, long against the force loop's recovery.
    pub settle_hold: f64,
    /// Sliding speed \[m/s\] above which `μ̂` is updated; 5 mm/s by default.
    pub min_sliding_speed: f64,
    /// Forgetting factor of the stiffness estimate per exciting increment; 0.99 by default
    /// (a memory of ~100 increments, 0.2 s of an approach or a recovery).
    pub stiffness_forgetting: f64,
    /// Smallest position increment \[m\] that updates the stiffness estimate; 1 µm by default.
    pub min_increment: f64,
    /// A patch counts as flat for the stiffness estimate when `tan θ̂` is below this (and the
    /// sensed wall rate below this times `v_min`); 0.02 by default.
    pub flat_tilt: f64,
    /// `k̂_e` is kept within `[k̄_e/r, k̄_e·r]` for this `r`; 10 by default.
    pub stiffness_range: f64,
    /// Bandwidth `f_o` \[Hz\] of the surface observer's correction of the direction rate,
    /// applied per period as the fraction `a_o = 1 − exp(−2π·f_o·T)` of the innovation;
    /// 0 disables it (the force direction alone). 100 Hz by default (`a_o = 0.72` at 2 ms).
    #[serde(default = "default_observer_hz")]
    pub observer_cutoff_hz: f64,
    /// The observer's correction of the direction rate is kept within this many times the
    /// sliding speed, `|a_o·ν/T| ≤ s_max·|v_t|` (a slope correction of at most `atan s_max`);
    /// 0.25 by default (the bundled indent's vertex uses 0.14, friction μ uses μ).
    #[serde(default = "default_observer_slope_limit")]
    pub observer_slope_limit: f64,
    /// Innovation gate \[N\]: an innovation worth more than this in force, `|ν|·k̂_e`, is not
    /// a moving surface but a model mismatch (a wall stiffness change, an impact, a stuck or
    /// saturated reading): the observer restarts from the measurement and corrects nothing
    /// that tick. 2 N by default (the bundled walls' largest is 0.36 N, at the indent's
    /// vertex).
    #[serde(default = "default_observer_gate")]
    pub observer_gate: f64,
}

fn default_observer_hz() -> f64 {
    100.0
}

fn default_observer_slope_limit() -> f64 {
    0.25
}

fn default_observer_gate() -> f64 {
    2.0
}

impl Default for WallFollowing {
    /// `k̄_e = 1e4 N/m`, `f_min = 1 N`, friction 0.2 Hz, settle 2 Hz, 0.5 N for 0.5 s,
    /// `v_min = 5 mm/s`, surface observer 100 Hz.
    fn default() -> Self {
        Self {
            nominal_stiffness: 1e4,
            min_contact_force: 1.0,
            friction_cutoff_hz: 0.2,
            settle_cutoff_hz: 2.0,
            settle_band: 0.5,
            settle_hold: 0.5,
            min_sliding_speed: 5e-3,
            stiffness_forgetting: 0.99,
            min_increment: 1e-6,
            flat_tilt: 0.02,
            stiffness_range: 10.0,
            observer_cutoff_hz: default_observer_hz(),
            observer_slope_limit: default_observer_slope_limit(),
            observer_gate: default_observer_gate(),
        }
    }
}

impl WallFollowing {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<()> {
        positive("nominal_stiffness", self.nominal_stiffness)?;
        non_negative("min_contact_force", self.min_contact_force)?;
        non_negative("friction_cutoff_hz", self.friction_cutoff_hz)?;
        positive("settle_cutoff_hz", self.settle_cutoff_hz)?;
        positive("settle_band", self.settle_band)?;
        non_negative("settle_hold", self.settle_hold)?;
        positive("min_sliding_speed", self.min_sliding_speed)?;
        positive("stiffness_forgetting", self.stiffness_forgetting)?;
        if self.stiffness_forgetting > 1.0 {
            return Err(crate::error::ControlError::OutOfRange {
                name: "stiffness_forgetting",
                value: self.stiffness_forgetting,
                requirement: "must be in (0, 1]",
            });
        }
        positive("min_increment", self.min_increment)?;
        positive("flat_tilt", self.flat_tilt)?;
        positive("stiffness_range", self.stiffness_range)?;
        non_negative("observer_cutoff_hz", self.observer_cutoff_hz)?;
        non_negative("observer_slope_limit", self.observer_slope_limit)?;
        positive("observer_gate", self.observer_gate)?;
        if self.stiffness_range < 1.0 {
            return Err(crate::error::ControlError::OutOfRange {
                name: "stiffness_range",
                value: self.stiffness_range,
                requirement: "must be >= 1",
            });
        }
        Ok(())
    }
}

impl Default for Realization {
    /// `WallVelocityFeedForward(WallFollowing::default())` (`k̄_e = 1e4 N/m`).
    fn default() -> Self {
        Realization::WallVelocityFeedForward(WallFollowing::default())
    }
}

impl Realization {
    /// Checks the realization's own parameters.
    pub fn validate(&self) -> Result<()> {
        match *self {
            Realization::Literal {
                derivative_cutoff_hz,
            } => {
                if let Some(fc) = derivative_cutoff_hz {
                    positive("derivative_cutoff_hz", fc)?;
                }
            }
            Realization::EquivalentDamping { nominal_stiffness } => {
                positive("nominal_stiffness", nominal_stiffness)?;
            }
            Realization::WallVelocityFeedForward(w) => w.validate()?,
        }
        Ok(())
    }

    /// The nominal stiffness `k̄_e` of the equivalent damping, where the realization has one.
    pub fn nominal_stiffness(&self) -> Option<f64> {
        match *self {
            Realization::Literal { .. } => None,
            Realization::EquivalentDamping { nominal_stiffness } => Some(nominal_stiffness),
            Realization::WallVelocityFeedForward(w) => Some(w.nominal_stiffness),
        }
    }

    /// A short name for tables and logs: `literal`, `equivalent-damping` or
    /// `wall-velocity-feedforward`.
    pub fn name(&self) -> &'static str {
        match self {
            Realization::Literal { .. } => "literal",
            Realization::EquivalentDamping { .. } => "equivalent-damping",
            Realization::WallVelocityFeedForward(_) => "wall-velocity-feedforward",
        }
    }
}

/// Discrete low-pass coefficient `a = 1 − exp(−2π·f_c·T)` of `y ← y + a·(u − y)`: the exact
/// zero-order-hold discretization of `τ·ẏ + y = u` with `τ = 1/(2π·f_c)`.
pub fn low_pass_coefficient(cutoff_hz: f64, period: f64) -> f64 {
    -(-2.0 * std::f64::consts::PI * cutoff_hz * period).exp_m1()
}
