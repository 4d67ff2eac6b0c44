//! The surface observer of
//! [`Realization::WallVelocityFeedForward`](crate::law::Realization::WallVelocityFeedForward):
//! from the contact force's direction, the tool's tangential motion and the measured position
//! it estimates the wall's velocity along the axis `ẋ̂_e`, the friction ratio `μ̂`, the wall
//! stiffness `k̂_e` and the surface's tilt, which the realization feeds forward (see
//! [`WallFollowing`]).
//!
//! Not to be confused with the Seraji–Colbaugh peer's
//! [`WallLeastSquares`](crate::peers::WallLeastSquares), a least-squares fit of the wall's
//! stiffness and location that sets that law's reference.

use serde::Serialize;

use crate::law::{ForceTrackingGains, WallFollowing, low_pass_coefficient};
use crate::signal::AxisMeasurement;

/// State of the surface observer, the wall-velocity estimate (see [`WallFollowing`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SurfaceObserver {
    /// Low-passed force error `ē` about the steady error, `e_f − f_d/(1 + k0·k_f)` \[N\]: the
    /// reference of the "settled" gate.
    pub error_lp: f64,
    /// Time \[s\] since the force was last seen unsettled (or since contact began).
    pub settled_for: f64,
    /// Friction-ratio estimate `μ̂`.
    pub friction: f64,
    /// Wall-stiffness estimate `k̂_e` \[N/m\] (0 until the first contact: then `k̄_e`).
    pub stiffness: f64,
    /// Exponentially weighted `Σ Δx·Δf` \[N·m\] and `Σ Δx²` \[m²\] of the stiffness estimate.
    pub moments: (f64, f64),
    /// Position and force at the previous tick in contact, for the increments.
    pub previous: Option<(f64, f64)>,
    /// The wall velocity fed forward at the last tick, `ẋ̂_e` \[m/s\].
    pub wall_rate: f64,
    /// The extra depth commanded for a tilted surface at the last tick,
    /// `x_t = (f_d/k̂_e)·(sec θ̂ − 1)·sec θ̂` \[m\].
    pub tilt_depth: f64,
    /// The surface observer's predicted target `ξ` \[m\] for the next tick and the
    /// `(f_d, k̂_e)` it was computed with, while the tool slides in contact (`None` otherwise).
    pub surface: Option<(f64, f64, f64)>,
    /// The observer's innovation `ν = x̂* − ξ` at the last tick \[m\].
    pub innovation: f64,
}

impl SurfaceObserver {
    /// One tick of the estimator for an axis with target stiffness `k0` and force gains
    /// `gains`: returns the updated state (the input is left untouched).
    pub fn update(
        &self,
        p: &WallFollowing,
        gains: &ForceTrackingGains,
        k0: f64,
        m: &AxisMeasurement,
        dt: f64,
    ) -> SurfaceObserver {
        let f = m.force;
        if f <= p.min_contact_force {
            // Out of contact: nothing to observe; the friction estimate is kept.
            return SurfaceObserver {
                friction: self.friction,
                stiffness: self.stiffness,
                moments: self.moments,
                ..SurfaceObserver::default()
            };
        }
        let big_k = 1.0 + k0 * gains.kf;
        let relative = m.desired_force - f - m.desired_force / big_k;
        let error_lp = self.error_lp
            + low_pass_coefficient(p.settle_cutoff_hz, dt) * (relative - self.error_lp);
        let direction_rate = m.tangential_power / f;
        let speed = m.tangential_speed.abs();
        // A wall-rate bias β leaves the force error (c/(1 + k0·k_f))·β, c = k0·k_v·k̄_e: the
        // quasi-static sample of μ̂ is μ̂ + e·(1 + k0·k_f)/(c·|v_t|), low-passed.
        let c = k0 * gains.kv * p.nominal_stiffness;
        let settled_for = if (relative - error_lp).abs() < p.settle_band {
            self.settled_for + dt
        } else {
            0.0
        };
        let settled = settled_for > p.settle_hold;
        let friction = if speed > p.min_sliding_speed && settled && c > 0.0 {
            let a = low_pass_coefficient(p.friction_cutoff_hz, dt);
            (self.friction + a * relative * big_k / (c * speed)).clamp(0.0, 1.0)
        } else {
            self.friction
        };
        // The surface's tilt θ from the axis: the tangential force less the estimated
        // friction, F_n,t = F_t + μ̂·f·v̂_t, against f (|F_n,t|² expanded with F_t·v̂_t = P/|v_t|).
        let along = if speed > 0.0 {
            m.tangential_power / speed
        } else {
            0.0
        };
        let tilted =
            (m.tangential_force.powi(2) + 2.0 * friction * f * along + (friction * f).powi(2))
                .max(0.0);
        // On a face tilted by θ, f_x = N·cos θ: tracking f_d takes N = f_d/cos θ, a normal
        // penetration deeper by (f_d/k̂_e)·(1/cos θ − 1), i.e. (1/cos θ) times that along x
        // (the ball's offset surface itself moves with the face, in the wall rate above).
        let tan2 = tilted / (f * f);
        let sec = (1.0 + tan2).sqrt();
        // k̂_e: least squares of Δf = k_e·Δx with forgetting, on a flat patch (the wall does
        // not move under the tool: tan θ̂ small, no sensed wall rate) and only on increments
        // that excite it, so that it is kept, not forgotten, while the tool slides steadily.
        let mut stiffness = if self.stiffness > 0.0 {
            self.stiffness
        } else {
            p.nominal_stiffness
        };
        let mut moments = self.moments;
        if let Some((x0, f0)) = self.previous {
            let (dx, df) = (m.position - x0, f - f0);
            let flat = tan2 < p.flat_tilt * p.flat_tilt
                && direction_rate.abs() < p.min_sliding_speed * p.flat_tilt;
            if flat && dx.abs() > p.min_increment {
                let l = p.stiffness_forgetting;
                moments = (l * moments.0 + dx * df, l * moments.1 + dx * dx);
                if moments.1 > 0.0 {
                    stiffness = (moments.0 / moments.1).clamp(
                        p.nominal_stiffness / p.stiffness_range,
                        p.nominal_stiffness * p.stiffness_range,
                    );
                }
            }
        }
        let tilt_depth = m.desired_force * (sec - 1.0) * sec / stiffness;
        // The surface observer: where the tool should be along the axis for f_d, less the
        // tilt depth (one Newton step on f = k̂_e·cos²θ̂·(x − x_0)), against its prediction ξ
        // from the previous tick's rate; a fraction a_o of the innovation joins the rate.
        let target =
            |desired: f64, k: f64| m.position - tilt_depth + (desired - f) * (1.0 + tan2) / k;
        let observed = target(m.desired_force, stiffness);
        let mut corrected = direction_rate;
        let mut innovation = 0.0;
        let surface = if p.observer_cutoff_hz > 0.0 && speed > p.min_sliding_speed {
            // A change of f_d (known) or of k̂_e moves the target, not the wall: ξ moves with it.
            let predicted = match self.surface {
                Some((xi, desired, k)) => xi + observed - target(desired, k),
                None => observed,
            };
            innovation = observed - predicted;
            // Beyond the gate it is not a moving surface (a stiffness change, an impact, a
            // stuck or saturated reading): restart from the measurement, correct nothing.
            let start = if innovation.abs() * stiffness > p.observer_gate {
                observed
            } else {
                let limit = p.observer_slope_limit * speed;
                let correction = low_pass_coefficient(p.observer_cutoff_hz, dt) * innovation / dt;
                corrected += correction.clamp(-limit, limit);
                predicted
            };
            Some((start + dt * corrected, m.desired_force, stiffness))
        } else {
            None
        };
        SurfaceObserver {
            error_lp,
            settled_for,
            friction,
            wall_rate: corrected + friction * speed,
            tilt_depth,
            stiffness,
            moments,
            previous: Some((m.position, f)),
            surface,
            innovation,
        }
    }
}
