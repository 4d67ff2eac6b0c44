//! Sampled-data stability analysis of the 1-D force loop.
//!
//! The loop analysed is exactly what [`AxisController`](crate::AxisController) does, closed
//! through a model of the inner position loop and a linear wall:
//!
//! ```text
//!   tick k:   f_k    = k_e·(x_k − x_e)                 (in contact)
//!             f̃_k    = f_{k−N}                          (sensor latency N periods)
//!             u_k    = realization(f̃_k, f̃_{k−1}, …)    (see crate::law)
//!             x_dc   ← Φ_f·x_dc + Γ_f·u_k               (filter, exact over T)
//!             c_k    = x_d − x_dc                       (computed at tick k)
//!             c̃_k    = c_{k−M}                          (command latency M periods,
//!                                                        held over [t_k, t_k+T])
//!   plant:    ẍ = ω_p²·(c̃ − x) − 2ζ_p·ω_p·ẋ             (exact over T), or x = c̃ (ideal)
//! ```
//!
//! Collecting every state (filter, plant, the previous measurement for the literal
//! difference, its low-pass, the delay lines) in `z`, one period is `z_{k+1} = A·z_k + c`.
//!
//! **The delay lines.** A latency of N periods adds N states `d_1 … d_N` holding past
//! readings, a shift register: `d_1 ← f_k`, `d_j ← d_{j−1}`, and the controller reads
//! `f̃_k = d_N = f_{k−N}` ([`LoopModel::sensor_latency`], plus one with
//! [`LoopModel::measurement_delay`]). A command latency of M periods adds M states
//! `p_1 … p_M`: `p_1 ← c_k`, `p_j ← p_{j−1}`, and the plant is driven by `p_M = c_{k−M}`
//! ([`LoopModel::command_latency`]). A pure delay line alone has the characteristic
//! polynomial `z^N` (all its eigenvalues at 0); closed around a loop of transfer function
//! `L(z)` it makes the characteristic equation `1 + z^{−(N+M)}·L(z) = 0`, so for a single
//! loop only the total `N + M` matters (the wall-velocity feed-forward's surface observer,
//! which also reads the undelayed encoders, is a second path: there the split matters).
//! [`max_stable_latency`] finds the largest latency that keeps `ρ(A) < 1`.
//! The loop is asymptotically stable iff the spectral radius `ρ(A) < 1`; the slowest mode
//! decays with the time constant `−T/ln ρ`. Contact is assumed maintained (the analysis is the
//! linearization about the in-contact equilibrium).
//!
//! **What the map covers, per law.** The literal law and the equivalent damping exactly.
//! The wall-velocity feed-forward on a flat wall, at rest or sliding at
//! [`OperatingPoint::sliding_speed`] with friction [`OperatingPoint::friction`]: the force
//! direction then gives the constant `d = −μ·v`, and the friction-ratio estimate `μ̂` is a
//! state (an integral action on the force error, taken with its settled gate open), and so is
//! the surface observer's prediction `ξ` (`surface_target`), with `k̂_e` at its converged
//! value or the one given in [`OperatingPoint::stiffness_estimate`]; at rest the map is the
//! equivalent damping's entry for entry. The tilt depth `x_t` has zero gain about a
//! frictionless flat wall's equilibrium and the stiffness estimate `k̂_e` enters `x_t` and the
//! observer as a parameter, so neither is a state. Not covered: the estimators' transients (`μ̂` while the gate opens and
//! closes, `k̂_e` while it converges), the surface observer's clamp and innovation gate (inactive
//! about the equilibrium for friction below `observer_slope_limit`), the feed-forward on a slope or at a slope
//! discontinuity (inputs, not feedback, on a frictionless wall), contact loss. Jung-Hsia-
//! Bonitz exactly (its adaptive term `Φ̃` is a state). After Seraji-Colbaugh with exact,
//! frozen estimates, where the loop is the plain impedance about the adapted reference; its
//! estimator's transient is not covered.
//!
//! The matrix is built from the same discretizations the controller and
//! [`crate::sampled`] use, and a test checks that iterating it reproduces a sampled
//! simulation with the real controller to round-off.

use nalgebra::{DMatrix, DVector, Schur};
use serde::{Deserialize, Serialize};

use crate::controller::{AxisConfig, AxisMode};
use crate::error::{ControlError, Result, finite, non_negative, positive};
use crate::expm::zoh;
use crate::impedance::SecondOrderFilter;
use crate::law::{ForceTrackingGains, Realization, WallFollowing, low_pass_coefficient};

/// Model of the inner position loop: how the tool follows the held compliant target `x_c`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum InnerLoopModel {
    /// Perfect tracking: the tool is at the held target at the next tick (`x = x_c`).
    #[default]
    Ideal,
    /// `ẍ = ω_p²·(x_c − x) − 2ζ_p·ω_p·ẋ`, with `ω_p = 2π·natural_frequency_hz`.
    SecondOrder {
        /// Natural frequency `ω_p/2π` \[Hz\], > 0.
        natural_frequency_hz: f64,
        /// Damping ratio `ζ_p`, ≥ 0 (1 = critically damped).
        damping_ratio: f64,
    },
}

impl InnerLoopModel {
    /// Validates the parameters.
    pub fn validate(&self) -> Result<()> {
        if let InnerLoopModel::SecondOrder {
            natural_frequency_hz,
            damping_ratio,
        } = *self
        {
            positive("inner_loop_hz", natural_frequency_hz)?;
            non_negative("inner_loop_damping", damping_ratio)?;
        }
        Ok(())
    }
}

/// Exact per-period discretization of the inner loop model with the target held.
#[derive(Debug, Clone)]
pub struct InnerLoopPlant {
    model: InnerLoopModel,
    /// `(Φ, Γ)` of the state `[x, ẋ]` for the second-order model.
    matrices: Option<(DMatrix<f64>, DMatrix<f64>)>,
    /// `[x, ẋ]`.
    state: [f64; 2],
}

impl InnerLoopPlant {
    /// A plant at rest at `position`, discretized for `period`.
    pub fn new(model: InnerLoopModel, period: f64, position: f64) -> Result<Self> {
        model.validate()?;
        positive("period", period)?;
        finite("initial position", position)?;
        let matrices = match model {
            InnerLoopModel::Ideal => None,
            InnerLoopModel::SecondOrder {
                natural_frequency_hz,
                damping_ratio,
            } => {
                let w = 2.0 * std::f64::consts::PI * natural_frequency_hz;
                let a =
                    DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -w * w, -2.0 * damping_ratio * w]);
                let b = DMatrix::from_row_slice(2, 1, &[0.0, w * w]);
                Some(zoh(&a, &b, period))
            }
        };
        Ok(Self {
            model,
            matrices,
            state: [position, 0.0],
        })
    }

    /// The model.
    pub fn model(&self) -> InnerLoopModel {
        self.model
    }

    /// Tool position `x` \[m\].
    pub fn position(&self) -> f64 {
        self.state[0]
    }

    /// Advances one period with the target `target` held.
    pub fn step(&mut self, target: f64) {
        match &self.matrices {
            None => self.state = [target, 0.0],
            Some((phi, gamma)) => {
                let [x, v] = self.state;
                self.state = [
                    phi[(0, 0)] * x + phi[(0, 1)] * v + gamma[(0, 0)] * target,
                    phi[(1, 0)] * x + phi[(1, 1)] * v + gamma[(1, 0)] * target,
                ];
            }
        }
    }
}

/// The sampled 1-D loop: one controller axis, its control period, the measurement path and
/// the inner loop model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopModel {
    /// The force-controlled axis.
    pub axis: AxisConfig,
    /// Control period `T` \[s\]; the paper's 2 ms.
    pub period: f64,
    /// Whether the force used at tick k is the one sampled at tick k−1 (one period of
    /// sensor latency on top of [`sensor_latency`](Self::sensor_latency)).
    pub measurement_delay: bool,
    /// The inner position loop model.
    pub inner_loop: InnerLoopModel,
    /// Sensor latency `N` \[control periods\]: the force used at tick k is the one sampled
    /// at tick k−N. Default 0; at most [`MAX_LATENCY`].
    #[serde(default)]
    pub sensor_latency: usize,
    /// Command latency `M` \[control periods\]: the command computed at tick k drives the
    /// inner loop from tick k+M. Default 0; at most [`MAX_LATENCY`].
    #[serde(default)]
    pub command_latency: usize,
}

/// The largest latency, sensor or command, a [`LoopModel`] accepts \[control periods\].
pub const MAX_LATENCY: usize = 50;

impl Default for LoopModel {
    /// The paper's force axis (wall-velocity feed-forward, k̄_e = 1e4 N/m), T = 2 ms, no delay,
    /// ideal inner loop.
    fn default() -> Self {
        Self {
            axis: AxisConfig::paper_force_tracking(),
            period: 2e-3,
            measurement_delay: false,
            inner_loop: InnerLoopModel::Ideal,
            sensor_latency: 0,
            command_latency: 0,
        }
    }
}

impl LoopModel {
    /// Validates every parameter.
    pub fn validate(&self) -> Result<()> {
        self.axis.validate()?;
        positive("period", self.period)?;
        for (name, n) in [
            ("sensor_latency", self.sensor_latency),
            ("command_latency", self.command_latency),
        ] {
            if n > MAX_LATENCY {
                return Err(ControlError::OutOfRange {
                    name,
                    value: n as f64,
                    requirement: "must be at most 50 control periods",
                });
            }
        }
        self.inner_loop.validate()
    }

    /// The periods between a reading and the controller's use of it: `N`, plus one with
    /// [`measurement_delay`](Self::measurement_delay).
    pub fn total_sensor_latency(&self) -> usize {
        self.sensor_latency + usize::from(self.measurement_delay)
    }
}

/// Where the loop is operated: the desired force and how far the desired position lies
/// inside the wall.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatingPoint {
    /// Desired force `f_d` \[N\]; the paper's 50 N.
    pub desired_force: f64,
    /// `x_d − x_e` \[m\]; the paper's Fig. 5/6 use 0.02 m.
    pub desired_penetration: f64,
    /// Speed `|v_t|` \[m/s\] at which the tool slides along a flat wall (0: at rest, the
    /// default). Matters only to [`Realization::WallVelocityFeedForward`], whose friction
    /// estimate runs while sliding.
    #[serde(default)]
    pub sliding_speed: f64,
    /// Coulomb friction ratio `μ` of the wall while sliding (default 0). With friction the
    /// sensed force direction is tilted by `−μ·|v_t|` (see [`crate::law::WallFollowing`]).
    #[serde(default)]
    pub friction: f64,
    /// The wall stiffness `k̂_e` \[N/m\] that the surface observer of
    /// [`Realization::WallVelocityFeedForward`] divides by while sliding; `None` (the default):
    /// its converged value, the wall's `k_e` clamped to the estimate's range
    /// `[k̄_e/r, k̄_e·r]`. The observer's loop gain scales with `k_e/k̂_e`.
    #[serde(default)]
    pub stiffness_estimate: Option<f64>,
}

impl Default for OperatingPoint {
    /// `f_d = 50 N`, `x_d − x_e = 0.02 m`, at rest, frictionless, `k̂_e` converged.
    fn default() -> Self {
        Self {
            desired_force: crate::paper::DESIRED_FORCE,
            desired_penetration: 0.02,
            sliding_speed: 0.0,
            friction: 0.0,
            stiffness_estimate: None,
        }
    }
}

impl OperatingPoint {
    /// Checks the values: finite force and penetration, non-negative speed and friction.
    pub fn validate(&self) -> Result<()> {
        finite("desired_force", self.desired_force)?;
        finite("desired_penetration", self.desired_penetration)?;
        non_negative("sliding_speed", self.sliding_speed)?;
        non_negative("friction", self.friction)?;
        Ok(())
    }
}

/// The one-period map `z_{k+1} = A·z_k + c` in homogeneous form.
#[derive(Debug, Clone)]
pub struct ClosedLoop {
    /// `[[A, c], [0, 1]]`, of size (n+1)×(n+1).
    pub matrix: DMatrix<f64>,
    /// Names of the n states, then `"1"`.
    pub labels: Vec<&'static str>,
    /// Index of the tool position `x` in the state.
    pub position_index: usize,
    wall_stiffness: f64,
    wall_position: f64,
}

/// Index of the filter offset `x_dc` in the state.
pub const OFFSET_INDEX: usize = 0;

impl ClosedLoop {
    /// The n×n dynamics block `A`.
    pub fn dynamics(&self) -> DMatrix<f64> {
        let n = self.matrix.nrows() - 1;
        self.matrix.view((0, 0), (n, n)).into_owned()
    }

    /// Eigenvalues of `A` as `(re, im)`. Fails if the Schur iteration does not converge.
    pub fn eigenvalues(&self) -> Result<Vec<(f64, f64)>> {
        let a = self.dynamics();
        let schur = Schur::try_new(a, f64::EPSILON, 10_000).ok_or_else(|| {
            ControlError::Inconsistent("eigenvalue iteration did not converge".into())
        })?;
        Ok(schur
            .complex_eigenvalues()
            .iter()
            .map(|c| (c.re, c.im))
            .collect())
    }

    /// Spectral radius `ρ(A)`.
    pub fn spectral_radius(&self) -> Result<f64> {
        Ok(self
            .eigenvalues()?
            .iter()
            .map(|&(re, im)| re.hypot(im))
            .fold(0.0, f64::max))
    }

    /// The equilibrium `z* = (I − A)⁻¹·c`, if `I − A` is invertible.
    pub fn fixed_point(&self) -> Option<DVector<f64>> {
        let n = self.matrix.nrows() - 1;
        let a = self.dynamics();
        let c = self.matrix.view((0, n), (n, 1)).into_owned();
        let lhs = DMatrix::<f64>::identity(n, n) - a;
        lhs.lu().solve(&c).map(|m| m.column(0).into_owned())
    }

    /// The (true, undelayed) contact force `k_e·(x − x_e)` in a state `z` (length n or n+1).
    pub fn force(&self, z: &DVector<f64>) -> f64 {
        self.wall_stiffness * (z[self.position_index] - self.wall_position)
    }

    /// One period: `z ↦ A·z + c` for a state of length n.
    pub fn step(&self, z: &DVector<f64>) -> DVector<f64> {
        let n = self.matrix.nrows() - 1;
        let mut h = DVector::zeros(n + 1);
        h.rows_mut(0, n).copy_from(z);
        h[n] = 1.0;
        (&self.matrix * h).rows(0, n).into_owned()
    }
}

/// The inner loop's rows: the tool position `x` (and its velocity at `iv`, for the
/// second-order model) driven by the commanded position `command` over one period.
fn inner_loop_rows(
    model: &LoopModel,
    rows: &mut [DVector<f64>],
    (ix, iv): (usize, usize),
    command: DVector<f64>,
) -> Result<()> {
    let unit = |i: usize| {
        let mut r = DVector::zeros(rows.len());
        r[i] = 1.0;
        r
    };
    match model.inner_loop {
        InnerLoopModel::Ideal => rows[ix] = command,
        InnerLoopModel::SecondOrder { .. } => {
            let plant = InnerLoopPlant::new(model.inner_loop, model.period, 0.0)?;
            let (pphi, pgam) = plant.matrices.as_ref().ok_or_else(|| {
                ControlError::Inconsistent("second-order inner loop without matrices".into())
            })?;
            let (ux, uv) = (unit(ix), unit(iv));
            rows[ix] = &ux * pphi[(0, 0)] + &uv * pphi[(0, 1)] + &command * pgam[(0, 0)];
            rows[iv] = ux * pphi[(1, 0)] + uv * pphi[(1, 1)] + &command * pgam[(1, 0)];
        }
    }
    Ok(())
}

/// The inner loop's and the delay lines' rows: the plant (position at `ix`) driven by the
/// command in force, `c_k` or `p_M = c_{k−M}` through the command delay line, and the shift
/// registers of the readings (fed `f_k`) and of the commands (fed `c_k`).
fn plant_and_delay_rows(
    model: &LoopModel,
    layout: &StateLayout,
    rows: &mut [DVector<f64>],
    (command, f_true): (&DVector<f64>, &DVector<f64>),
    ix: usize,
) -> Result<()> {
    let n1 = rows.len();
    let unit = |i: usize| {
        let mut r = DVector::zeros(n1);
        r[i] = 1.0;
        r
    };
    let in_force = layout
        .commands
        .last()
        .map_or_else(|| command.clone(), |&i| unit(i));
    inner_loop_rows(model, rows, (ix, layout.plant_v.unwrap_or(ix)), in_force)?;
    shift_rows(rows, &layout.delayed, f_true, unit);
    shift_rows(rows, &layout.commands, command, unit);
    Ok(())
}

/// The rows of a delay line (a shift register) at `line`: `line[0] ← input`,
/// `line[j] ← line[j−1]`.
fn shift_rows(
    rows: &mut [DVector<f64>],
    line: &[usize],
    input: &DVector<f64>,
    unit: impl Fn(usize) -> DVector<f64>,
) {
    for (j, &i) in line.iter().enumerate() {
        rows[i] = match j {
            0 => input.clone(),
            _ => unit(line[j - 1]),
        };
    }
}

/// The matrix whose rows are `rows` (each a column vector over the state).
fn matrix_of_rows(rows: &[DVector<f64>]) -> DMatrix<f64> {
    let n = rows.len();
    let mut matrix = DMatrix::zeros(n, n);
    for (i, r) in rows.iter().enumerate() {
        matrix.row_mut(i).copy_from(&r.transpose());
    }
    matrix
}

/// The state of the sampled closed loop: `x_dc`, `v_dc`, `x`, then the states the inner-loop
/// model and the law add (each `Some(index)` where present), and the constant `1` last.
struct StateLayout {
    labels: Vec<&'static str>,
    plant_v: Option<usize>,
    prev_meas: Option<usize>,
    lpf: Option<(usize, f64)>,
    /// The sensor delay line `d_1 … d_N` (`d_N` the reading the controller uses).
    delayed: Vec<usize>,
    /// The command delay line `p_1 … p_M` (`p_M` the command in force).
    commands: Vec<usize>,
    wall_ff: Option<(WallFollowing, ForceTrackingGains)>,
    jung_phi: Option<usize>,
    friction_state: Option<(usize, WallFollowing, ForceTrackingGains)>,
    observer_state: Option<(usize, WallFollowing)>,
    /// The state's size, the constant included.
    n1: usize,
    /// The constant's index.
    one: usize,
}

impl StateLayout {
    fn new(model: &LoopModel, operating: &OperatingPoint) -> Result<Self> {
        let t = model.period;
        let mut labels: Vec<&'static str> = vec!["x_dc", "v_dc", "x"];
        let second_order = matches!(model.inner_loop, InnerLoopModel::SecondOrder { .. });
        let plant_v = second_order.then(|| {
            labels.push("v");
            labels.len() - 1
        });
        let literal = match model.axis.mode {
            AxisMode::ForceTracking {
                realization:
                    Realization::Literal {
                        derivative_cutoff_hz,
                    },
                ..
            } => Some(derivative_cutoff_hz),
            _ => None,
        };
        let prev_meas = literal.map(|_| {
            labels.push("f_prev");
            labels.len() - 1
        });
        let lpf = literal.flatten().map(|fc| {
            labels.push("de_f_lpf");
            (labels.len() - 1, low_pass_coefficient(fc, t))
        });
        let mut line = |n: usize, label: &'static str| -> Vec<usize> {
            (0..n)
                .map(|_| {
                    labels.push(label);
                    labels.len() - 1
                })
                .collect()
        };
        let delayed = line(model.total_sensor_latency(), "f_delayed");
        let commands = line(model.command_latency, "command_delayed");
        // The wall-velocity feed-forward's friction ratio, while sliding faster than its gate
        // (the settled gate is taken as open: the loop with the integral action it gates).
        let wall_ff = match model.axis.mode {
            AxisMode::ForceTracking {
                realization: Realization::WallVelocityFeedForward(p),
                gains,
            } => Some((p, gains)),
            _ => None,
        };
        let jung_phi = matches!(model.axis.mode, AxisMode::JungHsiaBonitz { .. }).then(|| {
            labels.push("phi");
            labels.len() - 1
        });
        let friction_state = wall_ff.and_then(|(p, gains)| {
            (operating.sliding_speed.abs() > p.min_sliding_speed).then(|| {
                labels.push("friction_ratio");
                (labels.len() - 1, p, gains)
            })
        });
        // The surface observer's predicted target ξ, while sliding with the observer on.
        let observer_state = wall_ff.and_then(|(p, _)| {
            (operating.sliding_speed.abs() > p.min_sliding_speed && p.observer_cutoff_hz > 0.0)
                .then(|| {
                    labels.push("surface_target");
                    (labels.len() - 1, p)
                })
        });
        if let Some(k) = operating.stiffness_estimate {
            positive("stiffness_estimate", k)?;
        }
        labels.push("1");
        let n1 = labels.len();
        let one = n1 - 1;
        Ok(Self {
            labels,
            plant_v,
            prev_meas,
            lpf,
            delayed,
            commands,
            wall_ff,
            jung_phi,
            friction_state,
            observer_state,
            n1,
            one,
        })
    }
}

/// Builds the one-period closed-loop map for a wall of stiffness `k_e` at `x_e = 0`, with
/// `x_d = x_e + operating.desired_penetration` and `f_d = operating.desired_force`.
pub fn closed_loop(
    model: &LoopModel,
    wall_stiffness: f64,
    operating: &OperatingPoint,
) -> Result<ClosedLoop> {
    model.validate()?;
    positive("ke", wall_stiffness)?;
    operating.validate()?;
    let (t, k0) = (model.period, model.axis.impedance.stiffness);
    let layout = StateLayout::new(model, operating)?;
    let (n1, one) = (layout.n1, layout.one);
    let (ix_dc, iv_dc, ix) = (0, 1, 2);
    let unit = |i: usize| {
        let mut r = DVector::zeros(n1);
        r[i] = 1.0;
        r
    };
    let x_e = 0.0;
    let x_d = x_e + operating.desired_penetration;
    let f_d = operating.desired_force;

    let f_true = unit(ix) * wall_stiffness - unit(one) * (wall_stiffness * x_e);
    let f_meas = match layout.delayed.last() {
        Some(&i) => unit(i),
        None => f_true.clone(),
    };
    let error = unit(one) * f_d - &f_meas;
    let mut rate_row = None;
    // Flat wall, sliding at v with friction μ: F_t·v_t = −μ·f·v, so the direction estimate is
    // the constant d = −μ·v; μ̂ integrates the error about e_ss; ẋ̂_e = d + μ̂·v.
    let speed = operating.sliding_speed.abs();
    let direction_rate = -operating.friction * speed;
    // The surface observer on a flat wall (θ̂ = 0 at the equilibrium, x_t constant):
    // x̂* = x + (f_d − f)/k̂_e, ν = x̂* − ξ, the rate gains a_o·ν/T and ξ ← ξ + T·d + a_o·ν.
    let mut observer_row = None;
    let correction = layout.observer_state.map(|(i, p)| {
        let k_hat = operating.stiffness_estimate.unwrap_or_else(|| {
            wall_stiffness.clamp(
                p.nominal_stiffness / p.stiffness_range,
                p.nominal_stiffness * p.stiffness_range,
            )
        });
        let target = unit(ix) + (unit(one) * f_d - &f_meas) / k_hat;
        let innovation = target - unit(i);
        let a = low_pass_coefficient(p.observer_cutoff_hz, t);
        observer_row = Some((
            i,
            unit(i) + unit(one) * (t * direction_rate) + &innovation * a,
        ));
        innovation * (a / t)
    });
    let mut friction_row = None;
    let wall_rate = layout.wall_ff.map(|_| match layout.friction_state {
        Some((i, p, gains)) => {
            let big_k = 1.0 + k0 * gains.kf;
            let c = k0 * gains.kv * p.nominal_stiffness;
            let a = low_pass_coefficient(p.friction_cutoff_hz, t);
            let relative = &error - unit(one) * (f_d / big_k);
            let mu_next = unit(i) + relative * (a * big_k / (c * speed));
            friction_row = Some((i, mu_next.clone()));
            unit(one) * direction_rate + mu_next * speed
        }
        None => unit(one) * direction_rate,
    });
    let wall_rate = match (wall_rate, correction) {
        (Some(r), Some(c)) => Some(r + c),
        (r, _) => r,
    };
    let mut peer_row = None;
    let u = match model.axis.mode {
        AxisMode::Impedance | AxisMode::SerajiColbaugh { .. } => f_meas.clone(),
        // x_dc = x_d − x_ref − e: the x_dc filter (m, b, 0) is driven by −(f_d − f + b·Φ̃);
        // Φ̃ ← Φ̃ + η·(f_d − f)/b, the new value used at the next tick.
        AxisMode::JungHsiaBonitz { params } => {
            let i = layout.jung_phi.unwrap_or(one);
            let b = model.axis.impedance.damping;
            peer_row = Some((i, unit(i) + &error * (params.eta / b)));
            -(&error + unit(i) * b)
        }
        AxisMode::ForceTracking { gains, realization } => match realization {
            Realization::Literal { .. } => {
                let prev = layout
                    .prev_meas
                    .map(unit)
                    .unwrap_or_else(|| DVector::zeros(n1));
                let raw = (prev - &f_meas) / t;
                let rate = match layout.lpf {
                    Some((i, a)) => unit(i) + (raw - unit(i)) * a,
                    None => raw,
                };
                let u = &f_meas - (&error * gains.kf + &rate * gains.kv) * k0;
                rate_row = Some(rate);
                u
            }
            // f_d is constant in the analysis, so the ḟ_d feed-forward vanishes.
            Realization::EquivalentDamping { .. } => &f_meas - &error * (k0 * gains.kf),
            Realization::WallVelocityFeedForward(p) => {
                let rate = wall_rate.clone().unwrap_or_else(|| DVector::zeros(n1));
                &f_meas - &error * (k0 * gains.kf) - rate * (k0 * gains.kv * p.nominal_stiffness)
            }
        },
    };

    let (m, b, k) = model.axis.filter_coefficients();
    let mut filter = SecondOrderFilter::new(m, b, k)?;
    let (phi, gamma) = filter.discretization(t)?;
    let x_dc_next = unit(ix_dc) * phi[(0, 0)] + unit(iv_dc) * phi[(0, 1)] + &u * gamma[0];
    let v_dc_next = unit(ix_dc) * phi[(1, 0)] + unit(iv_dc) * phi[(1, 1)] + &u * gamma[1];
    // After Seraji & Colbaugh, with exact, frozen estimates: the impedance about the reference
    // r = x_e + f_d·(1/k_e + 1/k) instead of x_d.
    let reference = match model.axis.mode {
        AxisMode::SerajiColbaugh { .. } => x_e + f_d * (1.0 / wall_stiffness + 1.0 / k0),
        _ => x_d,
    };
    let command = unit(one) * reference - &x_dc_next;

    let mut rows: Vec<DVector<f64>> = vec![DVector::zeros(n1); n1];
    rows[ix_dc] = x_dc_next;
    rows[iv_dc] = v_dc_next;
    plant_and_delay_rows(model, &layout, &mut rows, (&command, &f_true), ix)?;
    // The states the law and the measurement add, each with its update row.
    let extra = [
        layout.prev_meas.map(|i| (i, f_meas.clone())),
        layout.lpf.map(|(i, _)| i).zip(rate_row),
        friction_row,
        observer_row,
        peer_row,
    ];
    for (i, r) in extra.into_iter().flatten() {
        rows[i] = r;
    }
    rows[one] = unit(one);
    Ok(ClosedLoop {
        matrix: matrix_of_rows(&rows),
        labels: layout.labels,
        position_index: ix,
        wall_stiffness,
        wall_position: x_e,
    })
}

/// A log-spaced scan of the environment stiffness.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StiffnessScan {
    /// Lowest `k_e` \[N/m\], > 0.
    pub min: f64,
    /// Highest `k_e` \[N/m\], ≥ `min`.
    pub max: f64,
    /// Number of log-spaced points, ≥ 2 (unless `min == max`).
    pub points: usize,
}

impl StiffnessScan {
    /// Validates the range.
    pub fn validate(&self) -> Result<()> {
        positive("ke_min", self.min)?;
        positive("ke_max", self.max)?;
        if self.max < self.min {
            return Err(ControlError::Inconsistent(format!(
                "ke_max = {} is below ke_min = {}",
                self.max, self.min
            )));
        }
        if self.points < 2 && self.max > self.min {
            return Err(ControlError::OutOfRange {
                name: "ke_points",
                value: self.points as f64,
                requirement: "must be >= 2",
            });
        }
        Ok(())
    }

    /// The scanned stiffnesses.
    pub fn grid(&self) -> Vec<f64> {
        if self.points < 2 || self.max <= self.min {
            return vec![self.min];
        }
        let (l0, l1) = (self.min.ln(), self.max.ln());
        (0..self.points)
            .map(|i| match i {
                0 => self.min,
                i if i + 1 == self.points => self.max,
                i => (l0 + (l1 - l0) * i as f64 / (self.points - 1) as f64).exp(),
            })
            .collect()
    }
}

/// Result of the scan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScanReport {
    /// The scan performed.
    pub scan: StiffnessScan,
    /// `(k_e, ρ)` at each grid point.
    pub samples: Vec<(f64, f64)>,
    /// Whether every grid point is stable.
    pub all_stable: bool,
    /// The widest contiguous stable interval `[lo, hi]` \[N/m\] within the scan, with interior
    /// edges refined by bisection to 1e-4 relative; `None` if no point is stable.
    pub stable_range: Option<(f64, f64)>,
}

/// The verdict on one gain set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StabilityReport {
    /// The environment stiffness analysed \[N/m\].
    pub wall_stiffness: f64,
    /// `ρ(A) < 1` at `wall_stiffness`.
    pub stable: bool,
    /// `ρ(A)` at `wall_stiffness`.
    pub spectral_radius: f64,
    /// `−T/ln ρ` \[s\] of the slowest mode when stable; `None` when unstable.
    pub dominant_time_constant_s: Option<f64>,
    /// Steady force error predicted in closed form \[N\]: `f_d/(1 + k0·k_f)` (eq. 13) for force
    /// tracking, `f_d − k·k_e/(k + k_e)·(x_d − x_e)` (eq. 5) for pure impedance.
    pub predicted_steady_error_n: f64,
    /// Steady force error at the fixed point of the sampled map \[N\], when stable.
    pub fixed_point_steady_error_n: Option<f64>,
    /// Eigenvalues `(re, im)` of the one-period map.
    pub eigenvalues: Vec<(f64, f64)>,
    /// The stiffness scan, if one was asked for.
    pub scan: Option<ScanReport>,
}

/// Analyses `model` against a wall of stiffness `wall_stiffness` and, optionally, over a
/// scan of stiffnesses.
pub fn analyze(
    model: &LoopModel,
    wall_stiffness: f64,
    operating: &OperatingPoint,
    scan: Option<&StiffnessScan>,
) -> Result<StabilityReport> {
    let cl = closed_loop(model, wall_stiffness, operating)?;
    let eigenvalues = cl.eigenvalues()?;
    let rho = eigenvalues
        .iter()
        .map(|&(re, im)| re.hypot(im))
        .fold(0.0, f64::max);
    let stable = rho < 1.0;
    let dominant_time_constant_s = stable.then(|| {
        if rho == 0.0 {
            0.0
        } else {
            -model.period / rho.ln()
        }
    });
    let predicted_steady_error_n = match model.axis.mode {
        // Zero on any linear wall (Jung); zero with exact estimates (Seraji).
        AxisMode::JungHsiaBonitz { .. } | AxisMode::SerajiColbaugh { .. } => 0.0,
        AxisMode::ForceTracking { gains, .. } => {
            gains.steady_error(model.axis.impedance.stiffness, operating.desired_force)
        }
        AxisMode::Impedance => {
            operating.desired_force
                - model
                    .axis
                    .impedance
                    .steady_force(wall_stiffness, operating.desired_penetration)
        }
    };
    let fixed_point_steady_error_n = if stable {
        cl.fixed_point()
            .map(|z| operating.desired_force - cl.force(&z))
    } else {
        None
    };
    let scan = match scan {
        Some(s) => Some(scan_stiffness(model, operating, s)?),
        None => None,
    };
    Ok(StabilityReport {
        wall_stiffness,
        stable,
        spectral_radius: rho,
        dominant_time_constant_s,
        predicted_steady_error_n,
        fixed_point_steady_error_n,
        eigenvalues,
        scan,
    })
}

/// Spectral radius at one stiffness.
fn radius_at(model: &LoopModel, operating: &OperatingPoint, ke: f64) -> Result<f64> {
    closed_loop(model, ke, operating)?.spectral_radius()
}

/// Scans `k_e` over `scan` (see [`ScanReport`]).
pub fn scan_stiffness(
    model: &LoopModel,
    operating: &OperatingPoint,
    scan: &StiffnessScan,
) -> Result<ScanReport> {
    scan.validate()?;
    let grid = scan.grid();
    let samples = grid
        .iter()
        .map(|&ke| radius_at(model, operating, ke).map(|r| (ke, r)))
        .collect::<Result<Vec<_>>>()?;
    let stable: Vec<bool> = samples.iter().map(|&(_, r)| r < 1.0).collect();
    // Widest run of consecutive stable points.
    let mut best: Option<(usize, usize)> = None;
    let mut start = None;
    for (i, &s) in stable.iter().enumerate() {
        match (s, start) {
            (true, None) => start = Some(i),
            (false, Some(a)) => {
                best = wider(best, (a, i - 1), &grid);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = start {
        best = wider(best, (a, stable.len() - 1), &grid);
    }
    let stable_range = match best {
        None => None,
        Some((a, b)) => {
            let lo = if a == 0 {
                grid[0]
            } else {
                bisect_edge(model, operating, grid[a - 1], grid[a])?
            };
            let hi = if b + 1 == grid.len() {
                grid[b]
            } else {
                bisect_edge(model, operating, grid[b], grid[b + 1])?
            };
            Some((lo, hi))
        }
    };
    Ok(ScanReport {
        scan: *scan,
        all_stable: stable.iter().all(|&s| s),
        samples,
        stable_range,
    })
}

fn wider(
    best: Option<(usize, usize)>,
    cand: (usize, usize),
    grid: &[f64],
) -> Option<(usize, usize)> {
    let width = |(a, b): (usize, usize)| grid[b].ln() - grid[a].ln();
    match best {
        Some(b) if width(b) >= width(cand) => Some(b),
        _ => Some(cand),
    }
}

/// Finds, by bisection in log k_e, the stability boundary between `a` and `b` (one stable,
/// one unstable), to 1e-4 relative; returns the stable side of the bracket.
fn bisect_edge(model: &LoopModel, operating: &OperatingPoint, a: f64, b: f64) -> Result<f64> {
    let stable_a = radius_at(model, operating, a)? < 1.0;
    let (mut s, mut u) = if stable_a { (a, b) } else { (b, a) };
    while (u / s).ln().abs() > 1e-4 {
        let mid = (s.ln() * 0.5 + u.ln() * 0.5).exp();
        if radius_at(model, operating, mid)? < 1.0 {
            s = mid;
        } else {
            u = mid;
        }
    }
    Ok(s)
}

/// Where an added latency sits in the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LatencySide {
    /// In the measurement path: [`LoopModel::sensor_latency`].
    Sensor,
    /// In the command path: [`LoopModel::command_latency`].
    Command,
}

/// The largest latency `L ≤ cap` \[control periods\], added on `side` to `model`'s own, such
/// that the loop is stable (`ρ(A) < 1`) at `wall_stiffness` for every added latency
/// `0, 1, …, L`; `None` when it is unstable with none added. `cap` is clamped so that the
/// model's latency on `side` stays within [`MAX_LATENCY`]; a result equal to that bound
/// means "at least".
///
/// For the loop `x_{k+1} = x_k − a·x_{k−d}` (a first-order loop of gain `a` per period with
/// `d` periods of delay) the bound is Levin & May's (1976): stable iff
/// `0 < a < 2·cos(d·π/(2d + 1))`. The force loop of the equivalent damping at an ideal inner
/// loop is that loop with `a ≈ T·(1 + k0·k_f)·k_e/(b + k0·k_v·k̄_e)`.
pub fn max_stable_latency(
    model: &LoopModel,
    wall_stiffness: f64,
    operating: &OperatingPoint,
    side: LatencySide,
    cap: usize,
) -> Result<Option<usize>> {
    let base = match side {
        LatencySide::Sensor => model.sensor_latency,
        LatencySide::Command => model.command_latency,
    };
    let cap = cap.min(MAX_LATENCY.saturating_sub(base));
    let with = |extra: usize| {
        let mut m = *model;
        match side {
            LatencySide::Sensor => m.sensor_latency = base + extra,
            LatencySide::Command => m.command_latency = base + extra,
        }
        radius_at(&m, operating, wall_stiffness)
    };
    let mut largest = None;
    for extra in 0..=cap {
        if with(extra)? >= 1.0 {
            break;
        }
        largest = Some(extra);
    }
    Ok(largest)
}
