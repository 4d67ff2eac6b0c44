//! Per-axis impedance controllers: classic impedance or variable-stiffness force tracking.
//!
//! Sign conventions, per axis: the axis points *into* the environment; `f > 0` is the
//! compressive contact force the environment exerts back on the tool, measured along the axis
//! (so `f = k_e·(x − x_e)` for a linear wall at `x_e`); `x_dc = x_d − x_c` is the trajectory
//! modification; the controller's output is the compliant target `x_c = x_d − x_dc`.
//!
//! One call to [`AxisController::update`] is one control tick: it takes the measurement at the
//! tick, holds it over the coming period `dt` (zero-order hold), integrates the filter exactly
//! to the end of the period, and returns the state reached, which the inner loop tracks until
//! the next tick. The controller is pure: no I/O, no clocks, no globals; the same sequence of
//! measurements and periods gives bit-identical commands.

use serde::{Deserialize, Serialize};

use crate::error::{ControlError, Result, finite, positive};
use crate::impedance::{SecondOrderFilter, TargetImpedance};
use crate::law::{
    ForceTrackingGains, MIN_OFFSET_FOR_STIFFNESS, Realization, WallFollowing, low_pass_coefficient,
};
use crate::peers::{JungController, JungParams, SerajiController, SerajiParams};

/// What an axis does.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "kebab-case", deny_unknown_fields)]
pub enum AxisMode {
    /// Classic impedance with the constant stiffness `k = k0` (eq. 2): motion axes, and the
    /// paper's pure-impedance comparison (Fig. 5) on the constrained axis. The desired force
    /// is ignored.
    Impedance,
    /// Variable-target-stiffness force tracking (eqs. 6-9) of the desired force.
    ForceTracking {
        /// `k_f`, `k_v`.
        gains: ForceTrackingGains,
        /// How the D-term is realized when sampled.
        realization: Realization,
    },
    /// A peer: Jung, Hsia & Bonitz 2004, null stiffness with the environment as reference
    /// and an adaptive term ([`crate::peers::JungController`]). Uses `m`, `b` of the impedance.
    JungHsiaBonitz {
        /// `η` and the contact threshold.
        params: JungParams,
    },
    /// A peer, after Seraji & Colbaugh 1997: the reference set from on-line estimates of
    /// the wall's stiffness and location ([`crate::peers::SerajiController`]).
    SerajiColbaugh {
        /// The estimator's settings.
        params: SerajiParams,
    },
}

impl AxisMode {
    /// A short name for tables: `impedance`, the realization's name, `jung-hsia-bonitz` or
    /// `seraji-colbaugh`.
    pub fn name(&self) -> &'static str {
        match self {
            AxisMode::Impedance => "impedance",
            AxisMode::ForceTracking { realization, .. } => realization.name(),
            AxisMode::JungHsiaBonitz { .. } => "jung-hsia-bonitz",
            AxisMode::SerajiColbaugh { .. } => "seraji-colbaugh",
        }
    }
}

/// Configuration of one axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisConfig {
    /// Target impedance `(m, b, k0)`.
    pub impedance: TargetImpedance,
    /// Classic impedance or force tracking.
    pub mode: AxisMode,
}

impl AxisConfig {
    /// The paper's force-tracking axis: `(m, b, k0) = (1, 1e2, 1e3)`, `(k_f, k_v) = (1e3, 26)`,
    /// the wall-velocity feed-forward realization with `k̄_e = 1e4 N/m` (on a flat wall at rest
    /// it is the equivalent damping).
    pub fn paper_force_tracking() -> Self {
        Self {
            impedance: TargetImpedance::default(),
            mode: AxisMode::ForceTracking {
                gains: ForceTrackingGains::default(),
                realization: Realization::default(),
            },
        }
    }

    /// The paper's motion axis: classic impedance `(m, b, k) = (1, 1e2, 1e3)`.
    pub fn paper_motion() -> Self {
        Self {
            impedance: TargetImpedance::default(),
            mode: AxisMode::Impedance,
        }
    }

    /// Validates every parameter.
    pub fn validate(&self) -> Result<()> {
        self.impedance.validate()?;
        match &self.mode {
            AxisMode::ForceTracking { gains, realization } => {
                gains.validate()?;
                realization.validate()?;
            }
            AxisMode::JungHsiaBonitz { params } => params.validate()?,
            AxisMode::SerajiColbaugh { params } => params.validate()?,
            AxisMode::Impedance => {}
        }
        Ok(())
    }

    /// The coefficients `(m, b_filter, k_filter)` of the filter the controller integrates.
    pub(crate) fn filter_coefficients(&self) -> (f64, f64, f64) {
        let TargetImpedance {
            mass,
            damping,
            stiffness,
        } = self.impedance;
        match self.mode {
            AxisMode::Impedance | AxisMode::SerajiColbaugh { .. } => (mass, damping, stiffness),
            AxisMode::JungHsiaBonitz { .. } => (mass, damping, 0.0),
            AxisMode::ForceTracking { gains, realization } => match realization {
                Realization::Literal { .. } => (mass, damping, 0.0),
                Realization::EquivalentDamping { nominal_stiffness }
                | Realization::WallVelocityFeedForward(WallFollowing {
                    nominal_stiffness, ..
                }) => (
                    mass,
                    damping + stiffness * gains.kv * nominal_stiffness,
                    0.0,
                ),
            },
        }
    }
}

/// What the controller reads at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AxisMeasurement {
    /// Measured contact force along the axis \[N\] (compressive positive).
    pub force: f64,
    /// Desired force `f_d` at this tick \[N\]; ignored by [`AxisMode::Impedance`].
    pub desired_force: f64,
    /// Desired position `x_d` along the axis at this tick \[m\]. Read only by laws that
    /// set their own reference (the peers of [`crate::peers`]); 0 where unused.
    pub desired_position: f64,
    /// Measured tool position `x` along the axis \[m\]: joint encoders through forward
    /// kinematics, a signal every robot has. Read by the wall-stiffness estimate of
    /// [`Realization::WallVelocityFeedForward`] and by the Seraji-Colbaugh peer; 0 where unused.
    pub position: f64,
    /// `F_t·v_t` \[W\]: the contact force on the tool across the axis (the sensed wrench's
    /// tangential part) dotted with the tool's (commanded) velocity across the axis. On a frictionless
    /// wall the force is along the surface normal, so `F_t·v_t / f` is the rate at which the
    /// surface moves along the axis under a sliding tool (see
    /// [`Realization::WallVelocityFeedForward`]). 0 where unused.
    pub tangential_power: f64,
    /// `|v_t|` \[m/s\]: the tool's speed across the axis. 0 where unused.
    pub tangential_speed: f64,
    /// `|F_t|` \[N\]: the magnitude of the contact force on the tool across the axis. 0 where
    /// unused.
    pub tangential_force: f64,
}

/// What the controller outputs at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct AxisCommand {
    /// Trajectory modification `x_dc` at the end of the period \[m\]; the inner loop tracks
    /// `x_c = x_d − x_dc`.
    pub offset: f64,
    /// `ẋ_dc` at the end of the period \[m/s\] (a feed-forward for the inner loop).
    pub offset_rate: f64,
    /// Force error `e_f = f_d − f` at this tick \[N\] (0 for impedance axes).
    pub force_error: f64,
    /// The stiffness term `k(t)·x_dc` of eq. (6) \[N\]: `k·x_dc` for impedance axes, `k0·α` for
    /// force-tracking axes (with the realization's estimate of `ė_f`).
    pub stiffness_term: f64,
    /// The target stiffness `k(t)` \[N/m\]: `k0` for impedance axes; `k0·α/x_dc` for
    /// force-tracking axes, `None` where `|x_dc| <` [`MIN_OFFSET_FOR_STIFFNESS`].
    pub stiffness: Option<f64>,
}

/// One axis of the position-based impedance controller.
#[derive(Debug, Clone)]
pub struct AxisController {
    config: AxisConfig,
    filter: SecondOrderFilter,
    /// Previous tick's force error and desired force, for the differences.
    previous: Option<(f64, f64)>,
    /// Low-pass state of the literal realization's `ė_f`.
    derivative: f64,
    /// The wall-velocity estimator of [`Realization::WallVelocityFeedForward`].
    wall: WallEstimate,
    /// The peer law's own state, for the peer modes.
    peer: Option<Peer>,
}

/// State of a peer law.
#[derive(Debug, Clone)]
enum Peer {
    Jung(JungController),
    Seraji(SerajiController),
}

/// State of the wall-velocity estimate (see [`WallFollowing`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct WallEstimate {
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

impl WallEstimate {
    /// One tick of the estimator for an axis with target stiffness `k0` and force gains
    /// `gains`: returns the updated state (the input is left untouched).
    pub fn update(
        &self,
        p: &WallFollowing,
        gains: &ForceTrackingGains,
        k0: f64,
        m: &AxisMeasurement,
        dt: f64,
    ) -> WallEstimate {
        let f = m.force;
        if f <= p.min_contact_force {
            // Out of contact: nothing to observe; the friction estimate is kept.
            return WallEstimate {
                friction: self.friction,
                stiffness: self.stiffness,
                moments: self.moments,
                ..WallEstimate::default()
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
        WallEstimate {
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

impl AxisController {
    /// A controller at rest (`x_dc = ẋ_dc = 0`, no previous measurement).
    pub fn new(config: AxisConfig) -> Result<Self> {
        config.validate()?;
        let (m, b, k) = config.filter_coefficients();
        Ok(Self {
            config,
            filter: SecondOrderFilter::new(m, b, k)?,
            previous: None,
            derivative: 0.0,
            wall: WallEstimate::default(),
            peer: match config.mode {
                AxisMode::JungHsiaBonitz { params } => {
                    Some(Peer::Jung(JungController::new(params, config.impedance)?))
                }
                AxisMode::SerajiColbaugh { params } => Some(Peer::Seraji(SerajiController::new(
                    params,
                    config.impedance,
                )?)),
                _ => None,
            },
        })
    }

    /// The wall-velocity estimate (all zero unless the realization is
    /// [`Realization::WallVelocityFeedForward`]).
    pub fn wall_estimate(&self) -> &WallEstimate {
        &self.wall
    }

    /// The configuration.
    pub fn config(&self) -> &AxisConfig {
        &self.config
    }

    /// Current `(x_dc, ẋ_dc)`.
    pub fn offset(&self) -> (f64, f64) {
        match &self.peer {
            Some(Peer::Jung(c)) => c.offset(),
            Some(Peer::Seraji(c)) => c.offset(),
            None => {
                let (x, v) = self.filter.state();
                (x - self.wall.tilt_depth, v)
            }
        }
    }

    /// Replaces the target impedance `(m, b, k0)` from the next tick on, keeping the filter's
    /// state `(x_dc, ẋ_dc)` and every estimate: a per-period stiffness/damping schedule (e.g.
    /// a learned policy's, as robosuite's `variable_kp` impedance mode). The filter's exact
    /// discretization is recomputed only when a coefficient changes; setting the impedance in
    /// force is free.
    ///
    /// Fails, leaving the controller untouched, on an invalid impedance, or on the peer laws
    /// ([`AxisMode::JungHsiaBonitz`], [`AxisMode::SerajiColbaugh`]), which set their own
    /// reference from the impedance they were built with.
    pub fn set_impedance(&mut self, impedance: TargetImpedance) -> Result<()> {
        if matches!(
            self.config.mode,
            AxisMode::JungHsiaBonitz { .. } | AxisMode::SerajiColbaugh { .. }
        ) {
            return Err(ControlError::Inconsistent(format!(
                "the {} law does not take an impedance schedule",
                self.config.mode.name()
            )));
        }
        impedance.validate()?;
        if impedance == self.config.impedance {
            return Ok(());
        }
        let config = AxisConfig {
            impedance,
            ..self.config
        };
        let (m, b, k) = config.filter_coefficients();
        let mut filter = SecondOrderFilter::new(m, b, k)?;
        let (x, v) = self.filter.state();
        filter.set_state(x, v);
        self.filter = filter;
        self.config = config;
        Ok(())
    }

    /// Back to rest, forgetting the previous measurement.
    pub fn reset(&mut self) {
        self.filter.set_state(0.0, 0.0);
        self.previous = None;
        self.derivative = 0.0;
        self.wall = WallEstimate::default();
        match &mut self.peer {
            Some(Peer::Jung(c)) => c.reset(),
            Some(Peer::Seraji(c)) => c.reset(),
            None => {}
        }
    }

    /// One control tick: read `measurement`, hold it over the next `dt` seconds, and return
    /// the command reached at the end of that period.
    ///
    /// On the first tick after construction or [`reset`](Self::reset) the differences
    /// (`ė_f` of the literal realization, `ḟ_d`) are taken as zero.
    ///
    /// Fails on a non-finite measurement or a period that is not finite and positive; the
    /// state is left untouched then.
    pub fn update(&mut self, measurement: &AxisMeasurement, dt: f64) -> Result<AxisCommand> {
        positive("period", dt)?;
        let force = finite("force", measurement.force)?;
        let desired = finite("desired_force", measurement.desired_force)?;
        finite("position", measurement.position)?;
        finite("desired_position", measurement.desired_position)?;
        finite("tangential_power", measurement.tangential_power)?;
        finite("tangential_speed", measurement.tangential_speed)?;
        finite("tangential_force", measurement.tangential_force)?;
        let k0 = self.config.impedance.stiffness;
        match self.config.mode {
            AxisMode::JungHsiaBonitz { .. } | AxisMode::SerajiColbaugh { .. } => {
                match self.peer.as_mut() {
                    Some(Peer::Jung(c)) => c.update(measurement, dt),
                    Some(Peer::Seraji(c)) => c.update(measurement, dt),
                    None => Err(ControlError::Inconsistent(
                        "peer law without its state".into(),
                    )),
                }
            }
            AxisMode::Impedance => {
                let (offset, offset_rate) = self.filter.step(force, dt)?;
                Ok(AxisCommand {
                    offset,
                    offset_rate,
                    force_error: 0.0,
                    stiffness_term: k0 * offset,
                    stiffness: Some(k0),
                })
            }
            AxisMode::ForceTracking { gains, realization } => {
                let error = desired - force;
                let (prev_error, prev_desired) = self.previous.unwrap_or((error, desired));
                let desired_rate = (desired - prev_desired) / dt;
                let mut wall = self.wall;
                let (input, error_rate_of) = match realization {
                    Realization::Literal {
                        derivative_cutoff_hz,
                    } => {
                        let raw = (error - prev_error) / dt;
                        let rate = match derivative_cutoff_hz {
                            None => raw,
                            Some(fc) => {
                                let a = low_pass_coefficient(fc, dt);
                                self.derivative + a * (raw - self.derivative)
                            }
                        };
                        let u = force - k0 * (gains.kf * error + gains.kv * rate);
                        (u, ErrorRate::Measured(rate))
                    }
                    Realization::EquivalentDamping { nominal_stiffness } => {
                        let u = force - k0 * (gains.kf * error + gains.kv * desired_rate);
                        (u, ErrorRate::Modelled(nominal_stiffness))
                    }
                    Realization::WallVelocityFeedForward(p) => {
                        wall = self.wall.update(&p, &gains, k0, measurement, dt);
                        let u = force
                            - k0 * (gains.kf * error
                                + gains.kv * (desired_rate + p.nominal_stiffness * wall.wall_rate));
                        (u, ErrorRate::Modelled(p.nominal_stiffness))
                    }
                };
                if !input.is_finite() {
                    return Err(ControlError::NonFinite {
                        name: "filter input",
                        value: input,
                    });
                }
                let (filtered, offset_rate) = self.filter.step(input, dt)?;
                let offset = filtered - wall.tilt_depth;
                self.previous = Some((error, desired));
                self.wall = wall;
                let error_rate = match error_rate_of {
                    ErrorRate::Measured(r) => {
                        self.derivative = r;
                        r
                    }
                    ErrorRate::Modelled(kbar) => {
                        desired_rate + kbar * (offset_rate + wall.wall_rate)
                    }
                };
                let stiffness_term = k0 * (gains.kf * error + gains.kv * error_rate);
                let stiffness =
                    (offset.abs() >= MIN_OFFSET_FOR_STIFFNESS).then(|| stiffness_term / offset);
                Ok(AxisCommand {
                    offset,
                    offset_rate,
                    force_error: error,
                    stiffness_term,
                    stiffness,
                })
            }
        }
    }
}

/// Where the reported `ė_f` comes from.
enum ErrorRate {
    /// The literal realization's (filtered) difference.
    Measured(f64),
    /// The equivalent-damping model `ḟ_d + k̄_e·(ẋ_dc + ẋ̂_e)`.
    Modelled(f64),
}

/// Three independent translational axes (x, y, z of the task frame), each with its own mode:
/// the paper's task has one force-tracking axis (the wall normal) and two motion axes.
#[derive(Debug, Clone)]
pub struct ImpedanceController {
    axes: [AxisController; 3],
}

impl ImpedanceController {
    /// Builds the three axes; fails naming the first invalid parameter.
    pub fn new(axes: [AxisConfig; 3]) -> Result<Self> {
        let [a, b, c] = axes;
        Ok(Self {
            axes: [
                AxisController::new(a)?,
                AxisController::new(b)?,
                AxisController::new(c)?,
            ],
        })
    }

    /// The axes, in task-frame order.
    pub fn axes(&self) -> &[AxisController; 3] {
        &self.axes
    }

    /// All axes back to rest.
    pub fn reset(&mut self) {
        self.axes.iter_mut().for_each(AxisController::reset);
    }

    /// [`AxisController::set_impedance`] on axis `axis` (0, 1, 2: task-frame order); fails on
    /// an axis index out of range.
    pub fn set_impedance(&mut self, axis: usize, impedance: TargetImpedance) -> Result<()> {
        let n = self.axes.len();
        self.axes
            .get_mut(axis)
            .ok_or_else(|| {
                ControlError::Inconsistent(format!("axis {axis} out of range (0..{n})"))
            })?
            .set_impedance(impedance)
    }

    /// One control tick on all three axes (see [`AxisController::update`]). Either all axes
    /// advance or, on an error, none does.
    pub fn update(
        &mut self,
        measurements: &[AxisMeasurement; 3],
        dt: f64,
    ) -> Result<[AxisCommand; 3]> {
        let mut next = self.axes.clone();
        let mut out = [AxisCommand::default(); 3];
        for ((axis, m), o) in next.iter_mut().zip(measurements).zip(out.iter_mut()) {
            *o = axis.update(m, dt)?;
        }
        self.axes = next;
        Ok(out)
    }
}
