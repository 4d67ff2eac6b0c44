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
//!
//! An axis is described by an [`AxisConfig`] (the impedance and an [`AxisMode`], plain data
//! as in scenario files) and runs a [`Law`], built from it: one variant per law, each holding
//! its own parameters and state (filter, previous measurement, the surface observer, a peer's
//! estimator), so that no law carries another's. The measurement and command types are in
//! [`crate::signal`].

use serde::{Deserialize, Serialize};

use crate::error::{ControlError, Result, finite, positive};
use crate::impedance::{SecondOrderFilter, TargetImpedance};
use crate::law::{
    ForceTrackingGains, MIN_OFFSET_FOR_STIFFNESS, Realization, WallFollowing, low_pass_coefficient,
};
use crate::observer::SurfaceObserver;
use crate::peers::{JungController, JungParams, SerajiController, SerajiParams};
use crate::signal::{AxisCommand, AxisMeasurement};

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

/// One axis of the position-based impedance controller: the [`Law`] it runs, which holds that
/// law's configuration and state.
#[derive(Debug, Clone)]
pub struct AxisController {
    law: Law,
}

/// The law of one axis, each variant with its own configuration and state: what the law reads
/// and remembers, and nothing of another law's, so that no impossible combination (a mode with
/// a peer's state it does not use) can be built. Made from an [`AxisMode`] by
/// [`AxisController::new`]; [`Law::config`] gives the configuration back.
#[derive(Debug, Clone)]
pub enum Law {
    /// Classic impedance `m·ẍ_dc + b·ẋ_dc + k0·x_dc = f` (eq. 2): [`AxisMode::Impedance`].
    Impedance(ImpedanceLaw),
    /// Variable-target-stiffness force tracking (eqs. 6-9): [`AxisMode::ForceTracking`].
    ForceTracking(ForceTrackingLaw),
    /// Jung, Hsia & Bonitz 2004: [`AxisMode::JungHsiaBonitz`].
    JungHsiaBonitz(JungController),
    /// After Seraji & Colbaugh 1997: [`AxisMode::SerajiColbaugh`].
    SerajiColbaugh(SerajiController),
}

impl Law {
    /// The law of `config`, at rest. Fails on an invalid parameter.
    pub fn new(config: &AxisConfig) -> Result<Self> {
        config.validate()?;
        let impedance = config.impedance;
        Ok(match config.mode {
            AxisMode::Impedance => Law::Impedance(ImpedanceLaw::new(config)?),
            AxisMode::ForceTracking { gains, realization } => {
                Law::ForceTracking(ForceTrackingLaw::new(config, gains, realization)?)
            }
            AxisMode::JungHsiaBonitz { params } => {
                Law::JungHsiaBonitz(JungController::new(params, impedance)?)
            }
            AxisMode::SerajiColbaugh { params } => {
                Law::SerajiColbaugh(SerajiController::new(params, impedance)?)
            }
        })
    }

    /// The configuration the law runs with (its impedance as last set).
    pub fn config(&self) -> AxisConfig {
        match self {
            Law::Impedance(l) => AxisConfig {
                impedance: l.impedance,
                mode: AxisMode::Impedance,
            },
            Law::ForceTracking(l) => AxisConfig {
                impedance: l.impedance,
                mode: AxisMode::ForceTracking {
                    gains: l.gains,
                    realization: l.d_term.realization(),
                },
            },
            Law::JungHsiaBonitz(c) => AxisConfig {
                impedance: *c.impedance(),
                mode: AxisMode::JungHsiaBonitz {
                    params: *c.params(),
                },
            },
            Law::SerajiColbaugh(c) => AxisConfig {
                impedance: *c.impedance(),
                mode: AxisMode::SerajiColbaugh {
                    params: *c.params(),
                },
            },
        }
    }
}

/// Classic impedance, `m·ẍ_dc + b·ẋ_dc + k0·x_dc = f` (eq. 2): the target impedance and the
/// filter's state `(x_dc, ẋ_dc)`.
#[derive(Debug, Clone)]
pub struct ImpedanceLaw {
    impedance: TargetImpedance,
    filter: SecondOrderFilter,
}

impl ImpedanceLaw {
    fn new(config: &AxisConfig) -> Result<Self> {
        let (m, b, k) = config.filter_coefficients();
        Ok(Self {
            impedance: config.impedance,
            filter: SecondOrderFilter::new(m, b, k)?,
        })
    }

    /// One tick with the (checked) measured force `force`.
    fn update(&mut self, force: f64, dt: f64) -> Result<AxisCommand> {
        let k0 = self.impedance.stiffness;
        let (offset, offset_rate) = self.filter.step(force, dt)?;
        Ok(AxisCommand {
            offset,
            offset_rate,
            force_error: 0.0,
            stiffness_term: k0 * offset,
            stiffness: Some(k0),
        })
    }
}

/// Variable-target-stiffness force tracking in product form,
/// `m·ẍ_dc + b·ẋ_dc = f − k0·(k_f·e_f + k_v·ė_f)` (eqs. 6-9, [`crate::law`]): the impedance,
/// the gains, the realization of the D-term with its own state, the filter's state and the
/// previous tick's `(e_f, f_d)`.
#[derive(Debug, Clone)]
pub struct ForceTrackingLaw {
    impedance: TargetImpedance,
    gains: ForceTrackingGains,
    d_term: DTerm,
    filter: SecondOrderFilter,
    /// Previous tick's force error and desired force, for the differences.
    previous: Option<(f64, f64)>,
}

/// A [`Realization`] of the D-term with the state it keeps.
// By value, not boxed: `ImpedanceController::update` clones the axes every tick, and a tick
// must not allocate.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
enum DTerm {
    /// [`Realization::Literal`] and the low-pass state of its `ė_f`.
    Literal {
        derivative_cutoff_hz: Option<f64>,
        rate: f64,
    },
    /// [`Realization::EquivalentDamping`]: no state.
    EquivalentDamping { nominal_stiffness: f64 },
    /// [`Realization::WallVelocityFeedForward`] and its surface observer.
    WallVelocityFeedForward {
        params: WallFollowing,
        observer: SurfaceObserver,
    },
}

impl DTerm {
    /// The realization at rest.
    fn new(realization: Realization) -> Self {
        match realization {
            Realization::Literal {
                derivative_cutoff_hz,
            } => DTerm::Literal {
                derivative_cutoff_hz,
                rate: 0.0,
            },
            Realization::EquivalentDamping { nominal_stiffness } => {
                DTerm::EquivalentDamping { nominal_stiffness }
            }
            Realization::WallVelocityFeedForward(params) => DTerm::WallVelocityFeedForward {
                params,
                observer: SurfaceObserver::default(),
            },
        }
    }

    /// The configuration.
    fn realization(&self) -> Realization {
        match *self {
            DTerm::Literal {
                derivative_cutoff_hz,
                ..
            } => Realization::Literal {
                derivative_cutoff_hz,
            },
            DTerm::EquivalentDamping { nominal_stiffness } => {
                Realization::EquivalentDamping { nominal_stiffness }
            }
            DTerm::WallVelocityFeedForward { params, .. } => {
                Realization::WallVelocityFeedForward(params)
            }
        }
    }

    /// The observer's `(tilt depth, wall rate)`, 0 for the realizations without one.
    fn surface(&self) -> (f64, f64) {
        match self {
            DTerm::WallVelocityFeedForward { observer, .. } => {
                (observer.tilt_depth, observer.wall_rate)
            }
            _ => (0.0, 0.0),
        }
    }
}

impl ForceTrackingLaw {
    fn new(
        config: &AxisConfig,
        gains: ForceTrackingGains,
        realization: Realization,
    ) -> Result<Self> {
        let (m, b, k) = config.filter_coefficients();
        Ok(Self {
            impedance: config.impedance,
            gains,
            d_term: DTerm::new(realization),
            filter: SecondOrderFilter::new(m, b, k)?,
            previous: None,
        })
    }

    /// The surface observer, for [`Realization::WallVelocityFeedForward`].
    pub fn surface_observer(&self) -> Option<&SurfaceObserver> {
        match &self.d_term {
            DTerm::WallVelocityFeedForward { observer, .. } => Some(observer),
            _ => None,
        }
    }

    /// One tick with the (checked) measured and desired forces `force`, `desired`.
    fn update(
        &mut self,
        measurement: &AxisMeasurement,
        force: f64,
        desired: f64,
        dt: f64,
    ) -> Result<AxisCommand> {
        let (k0, gains) = (self.impedance.stiffness, self.gains);
        let error = desired - force;
        let (prev_error, prev_desired) = self.previous.unwrap_or((error, desired));
        let desired_rate = (desired - prev_desired) / dt;
        let mut d_term = self.d_term;
        let (input, error_rate_of) = match &mut d_term {
            DTerm::Literal {
                derivative_cutoff_hz,
                rate: derivative,
            } => {
                let raw = (error - prev_error) / dt;
                let rate = match *derivative_cutoff_hz {
                    None => raw,
                    Some(fc) => {
                        let a = low_pass_coefficient(fc, dt);
                        *derivative + a * (raw - *derivative)
                    }
                };
                *derivative = rate;
                let u = force - k0 * (gains.kf * error + gains.kv * rate);
                (u, ErrorRate::Measured(rate))
            }
            DTerm::EquivalentDamping { nominal_stiffness } => {
                let u = force - k0 * (gains.kf * error + gains.kv * desired_rate);
                (u, ErrorRate::Modelled(*nominal_stiffness))
            }
            DTerm::WallVelocityFeedForward { params, observer } => {
                *observer = observer.update(params, &gains, k0, measurement, dt);
                let u = force
                    - k0 * (gains.kf * error
                        + gains.kv
                            * (desired_rate + params.nominal_stiffness * observer.wall_rate));
                (u, ErrorRate::Modelled(params.nominal_stiffness))
            }
        };
        if !input.is_finite() {
            return Err(ControlError::NonFinite {
                name: "filter input",
                value: input,
            });
        }
        let (tilt_depth, wall_rate) = d_term.surface();
        let (filtered, offset_rate) = self.filter.step(input, dt)?;
        let offset = filtered - tilt_depth;
        self.previous = Some((error, desired));
        self.d_term = d_term;
        let error_rate = match error_rate_of {
            ErrorRate::Measured(r) => r,
            ErrorRate::Modelled(kbar) => desired_rate + kbar * (offset_rate + wall_rate),
        };
        let stiffness_term = k0 * (gains.kf * error + gains.kv * error_rate);
        let stiffness = (offset.abs() >= MIN_OFFSET_FOR_STIFFNESS).then(|| stiffness_term / offset);
        Ok(AxisCommand {
            offset,
            offset_rate,
            force_error: error,
            stiffness_term,
            stiffness,
        })
    }
}

/// Where the reported `ė_f` comes from.
enum ErrorRate {
    /// The literal realization's (filtered) difference.
    Measured(f64),
    /// The equivalent-damping model `ḟ_d + k̄_e·(ẋ_dc + ẋ̂_e)`.
    Modelled(f64),
}

/// The filter of `config` in the state of `filter`.
fn refiltered(filter: &SecondOrderFilter, config: &AxisConfig) -> Result<SecondOrderFilter> {
    let (m, b, k) = config.filter_coefficients();
    let mut next = SecondOrderFilter::new(m, b, k)?;
    let (x, v) = filter.state();
    next.set_state(x, v);
    Ok(next)
}

impl AxisController {
    /// A controller at rest (`x_dc = ẋ_dc = 0`, no previous measurement).
    pub fn new(config: AxisConfig) -> Result<Self> {
        Ok(Self {
            law: Law::new(&config)?,
        })
    }

    /// The law, with its state.
    pub fn law(&self) -> &Law {
        &self.law
    }

    /// The surface observer of [`Realization::WallVelocityFeedForward`] (`None` for every
    /// other law).
    pub fn surface_observer(&self) -> Option<&SurfaceObserver> {
        match &self.law {
            Law::ForceTracking(l) => l.surface_observer(),
            _ => None,
        }
    }

    /// The configuration (its impedance as last set by [`set_impedance`](Self::set_impedance)).
    pub fn config(&self) -> AxisConfig {
        self.law.config()
    }

    /// Current `(x_dc, ẋ_dc)`.
    pub fn offset(&self) -> (f64, f64) {
        match &self.law {
            Law::Impedance(l) => l.filter.state(),
            Law::ForceTracking(l) => {
                let (x, v) = l.filter.state();
                (x - l.d_term.surface().0, v)
            }
            Law::JungHsiaBonitz(c) => c.offset(),
            Law::SerajiColbaugh(c) => c.offset(),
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
        if matches!(self.law, Law::JungHsiaBonitz(_) | Law::SerajiColbaugh(_)) {
            return Err(ControlError::Inconsistent(format!(
                "the {} law does not take an impedance schedule",
                self.config().mode.name()
            )));
        }
        impedance.validate()?;
        let config = AxisConfig {
            impedance,
            ..self.config()
        };
        match &mut self.law {
            Law::Impedance(l) if impedance != l.impedance => {
                l.filter = refiltered(&l.filter, &config)?;
                l.impedance = impedance;
            }
            Law::ForceTracking(l) if impedance != l.impedance => {
                l.filter = refiltered(&l.filter, &config)?;
                l.impedance = impedance;
            }
            _ => {}
        }
        Ok(())
    }

    /// Back to rest, forgetting the previous measurement.
    pub fn reset(&mut self) {
        match &mut self.law {
            Law::Impedance(l) => l.filter.set_state(0.0, 0.0),
            Law::ForceTracking(l) => {
                l.filter.set_state(0.0, 0.0);
                l.previous = None;
                l.d_term = DTerm::new(l.d_term.realization());
            }
            Law::JungHsiaBonitz(c) => c.reset(),
            Law::SerajiColbaugh(c) => c.reset(),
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
        match &mut self.law {
            Law::Impedance(l) => l.update(force, dt),
            Law::ForceTracking(l) => l.update(measurement, force, desired, dt),
            Law::JungHsiaBonitz(c) => c.update(measurement, dt),
            Law::SerajiColbaugh(c) => c.update(measurement, dt),
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's control period \[s\].
    const DT: f64 = 2e-3;
    /// The paper's desired force \[N\].
    const FD: f64 = 50.0;

    #[test]
    fn config_round_trips_through_the_law() {
        let jung = AxisConfig {
            mode: AxisMode::JungHsiaBonitz {
                params: JungParams::default(),
            },
            ..AxisConfig::paper_motion()
        };
        let seraji = AxisConfig {
            mode: AxisMode::SerajiColbaugh {
                params: SerajiParams::default(),
            },
            ..AxisConfig::paper_motion()
        };
        let literal = AxisConfig {
            mode: AxisMode::ForceTracking {
                gains: ForceTrackingGains::default(),
                realization: Realization::Literal {
                    derivative_cutoff_hz: Some(50.0),
                },
            },
            ..AxisConfig::paper_motion()
        };
        for config in [
            AxisConfig::paper_motion(),
            AxisConfig::paper_force_tracking(),
            literal,
            jung,
            seraji,
        ] {
            let axis = AxisController::new(config).expect("valid");
            assert_eq!(axis.config(), config);
        }
    }

    #[test]
    fn only_the_wall_following_realization_has_an_observer() {
        let wff = AxisController::new(AxisConfig::paper_force_tracking()).expect("valid");
        assert!(wff.surface_observer().is_some());
        let plain = AxisController::new(AxisConfig::paper_motion()).expect("valid");
        assert!(plain.surface_observer().is_none());
    }

    #[test]
    fn peers_refuse_an_impedance_schedule() {
        let mut axis = AxisController::new(AxisConfig {
            mode: AxisMode::JungHsiaBonitz {
                params: JungParams::default(),
            },
            ..AxisConfig::paper_motion()
        })
        .expect("valid");
        let before = axis.config();
        let stiff = TargetImpedance {
            stiffness: 2e3,
            ..TargetImpedance::default()
        };
        assert!(axis.set_impedance(stiff).is_err());
        assert_eq!(axis.config(), before);
    }

    #[test]
    fn seraji_is_plain_impedance_before_contact() {
        // Below the contact threshold (f ≤ 1 N) r = x_d and the filter is the impedance's: the
        // offsets are bit-identical to the plain impedance axis, even with x_d moving.
        let mut s = SerajiController::new(SerajiParams::default(), TargetImpedance::default())
            .expect("valid");
        let mut p = AxisController::new(AxisConfig::paper_motion()).expect("valid");
        for i in 0..200 {
            let t = i as f64 * DT;
            let m = AxisMeasurement {
                force: 0.9 * (10.0 * t).sin().abs(),
                desired_force: FD,
                desired_position: 0.3 + 0.1 * t,
                position: 0.3,
                ..AxisMeasurement::default()
            };
            let a = s.update(&m, DT).expect("finite");
            let b = p.update(&m, DT).expect("finite");
            assert_eq!(a.offset.to_bits(), b.offset.to_bits());
            assert_eq!(a.offset_rate.to_bits(), b.offset_rate.to_bits());
        }
        assert!(s.estimator().is_none());
    }
}
