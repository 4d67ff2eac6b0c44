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

#[cfg(test)]
mod tests {
    //! The surface observer against closed-form signals.
    use super::*;

    /// `|actual − expected| ≤ tol`, naming `what` otherwise.
    fn assert_close(actual: f64, expected: f64, tol: f64, what: &str) {
        assert!(
            (actual - expected).abs() <= tol,
            "{what}: got {actual:.15e}, expected {expected:.15e}"
        );
    }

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
                assert!(
                    rate.abs() <= 0.0,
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
        assert_eq!(e.stiffness.to_bits(), kept.to_bits());
    }
}
