//! The paper's 1-D continuous-time reference model (Fig. 2-(a)), integrated exactly.
//!
//! A point tool on the wall-normal axis `x` with an ideal inner loop (`x = x_c = x_d − x_dc`),
//! sliding along the wall with a prescribed motion `y(t)`, against a unilateral linear wall
//!
//! ```text
//!   f = k_e(t)·max(x − x_e(y(t)), 0)                                      (eq. 4)
//! ```
//!
//! with a stiffness schedule `k_e(t)` (e.g. the paper's 2e4 → 1e4 N/m step at 5 s) and a
//! surface profile `x_e(y)` (flat, triangular burr, triangular indent). The controller is the
//! paper's continuous-time law, pure impedance (eq. 2) or variable stiffness (eqs. 6-9) with
//! the exact derivative `ė_f = −ḟ = k_e·(ẋ_dc + ẋ_e)` in contact (0 out of contact).
//!
//! In contact the variable-stiffness loop has a fast pole near `−k0·k_v·k_e/m ≈ −2.6e8 1/s`:
//! no explicit integrator is stable at any useful step. Here every step is the exact
//! solution of the affine ODE in the state `z = [x_dc, ẋ_dc, x_e, ẋ_e, 1]`,
//! `z(t+h) = exp(A·h)·z(t)`, with `x_e` linear within the step (its secant), `k_e` constant,
//! steps aligned with every event (stiffness steps, motion start and end, the profile's kinks),
//! and contact changes located by bisection on the exact solution.
//!
//! A stiffness step changes `f` discontinuously; `ė_f` is taken as the derivative of `f`
//! between events and carries no impulse at the step (an impulse would move `x_dc` by about
//! `Δf/k_e` within nanoseconds, a limit no sensor-differentiated signal approaches).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{ControlError, Result, finite, non_negative, positive};
use crate::expm::expm;
use crate::impedance::TargetImpedance;
use crate::law::{ForceTrackingGains, MIN_OFFSET_FOR_STIFFNESS};
use crate::stiffness::StiffnessProfile;

/// Which way a triangular surface feature goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FeatureKind {
    /// Protrudes toward the robot (the surface comes closer: `x_e` decreases).
    Burr,
    /// Recessed away from the robot (`x_e` increases).
    Indent,
}

/// A symmetric triangular feature on the wall, along the motion direction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriangularFeature {
    /// Burr or indent.
    pub kind: FeatureKind,
    /// Height of the apex above (burr) or below (indent) the flat wall \[m\], > 0.
    pub depth: f64,
    /// Width of the triangle's base along the motion direction \[m\], > 0.
    pub base_width: f64,
    /// Position of the apex along the motion direction \[m\]. Default: 0.
    #[serde(default)]
    pub center: f64,
}

impl TriangularFeature {
    /// Validates the geometry.
    pub fn validate(&self) -> Result<()> {
        positive("depth", self.depth)?;
        positive("base_width", self.base_width)?;
        finite("center", self.center)?;
        Ok(())
    }

    /// Wall-normal slope magnitude of the flanks, `2·depth/base_width`.
    pub fn slope(&self) -> f64 {
        2.0 * self.depth / self.base_width
    }
}

/// The wall surface along the motion direction: `x_e(y)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallProfile {
    /// Position of the flat wall `x_e` \[m\].
    pub position: f64,
    /// An optional burr or indent.
    pub feature: Option<TriangularFeature>,
}

impl WallProfile {
    /// A flat wall at `position`.
    pub fn flat(position: f64) -> Self {
        Self {
            position,
            feature: None,
        }
    }

    /// Validates the profile.
    pub fn validate(&self) -> Result<()> {
        finite("wall position", self.position)?;
        if let Some(f) = &self.feature {
            f.validate()?;
        }
        Ok(())
    }

    /// Surface position `x_e(y)` \[m\].
    pub fn surface(&self, y: f64) -> f64 {
        match &self.feature {
            None => self.position,
            Some(f) => {
                let half = 0.5 * f.base_width;
                let height = f.depth * (1.0 - (y - f.center).abs() / half).max(0.0);
                match f.kind {
                    FeatureKind::Burr => self.position - height,
                    FeatureKind::Indent => self.position + height,
                }
            }
        }
    }

    /// Positions along the motion direction where `x_e(y)` has a kink.
    pub fn kinks(&self) -> Vec<f64> {
        match &self.feature {
            None => vec![],
            Some(f) => {
                let half = 0.5 * f.base_width;
                vec![f.center - half, f.center, f.center + half]
            }
        }
    }
}

/// Motion along the wall: rest, then a minimum-jerk (quintic) move of `distance` over
/// `duration` starting at `start`, then rest. With `strokes > 1` the move goes back and forth
/// (forward, back, forward, …), stroke after stroke without a pause: a soak.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionProfile {
    /// Start of the move \[s\], ≥ 0.
    pub start: f64,
    /// Duration of one stroke \[s\], > 0.
    pub duration: f64,
    /// Distance of a stroke \[m\] (the paper's 0.4 m).
    pub distance: f64,
    /// Number of strokes, ≥ 1; 1 (the default) is the paper's single move.
    #[serde(default = "one_stroke")]
    pub strokes: u32,
}

fn one_stroke() -> u32 {
    1
}

impl MotionProfile {
    /// The paper's task as timed here: hold 1 s, 0.4 m in 8 s (peak speed 0.094 m/s at 5 s).
    pub fn paper() -> Self {
        Self {
            start: 1.0,
            duration: 8.0,
            distance: 0.4,
            strokes: 1,
        }
    }

    /// Validates the timing.
    pub fn validate(&self) -> Result<()> {
        non_negative("motion start", self.start)?;
        positive("motion duration", self.duration)?;
        finite("motion distance", self.distance)?;
        if self.strokes == 0 {
            return Err(crate::error::ControlError::OutOfRange {
                name: "motion strokes",
                value: 0.0,
                requirement: "must be >= 1",
            });
        }
        Ok(())
    }

    /// The stroke at `t` (clamped to the first and last) and the phase within it in [0, 1].
    fn phase(&self, t: f64) -> (u32, f64) {
        let n = self.strokes.max(1);
        let tau = (t - self.start) / self.duration;
        if tau <= 0.0 {
            return (0, 0.0);
        }
        let k = tau.floor();
        if k >= f64::from(n) {
            return (n - 1, 1.0);
        }
        (k as u32, tau - k)
    }

    /// Position along the wall `y(t)` \[m\], from 0.
    pub fn position(&self, t: f64) -> f64 {
        let (k, s) = self.phase(t);
        let p = self.distance * s * s * s * (10.0 + s * (-15.0 + 6.0 * s));
        if k % 2 == 0 { p } else { self.distance - p }
    }

    /// Speed `ẏ(t)` \[m/s\] (signed: negative on the way back).
    pub fn velocity(&self, t: f64) -> f64 {
        let (k, s) = self.phase(t);
        if s <= 0.0 || s >= 1.0 {
            return 0.0;
        }
        let v = self.distance / self.duration * 30.0 * s * s * (1.0 - s) * (1.0 - s);
        if k % 2 == 0 { v } else { -v }
    }

    /// Peak speed \[m/s\], `1.875·distance/duration`.
    pub fn peak_speed(&self) -> f64 {
        1.875 * self.distance.abs() / self.duration
    }

    /// End of the move \[s\] (of its last stroke).
    pub fn end(&self) -> f64 {
        self.start + self.duration * f64::from(self.strokes.max(1))
    }

    /// The time at which `y(t) = y` on the first stroke, if it passes there (bisection; `y` is
    /// monotonic there).
    pub fn time_at(&self, y: f64) -> Option<f64> {
        let (y0, y1) = (0.0f64, self.distance);
        if y < y0.min(y1) || y > y0.max(y1) || self.distance == 0.0 {
            return None;
        }
        let (mut a, mut b) = (self.start, self.start + self.duration);
        for _ in 0..200 {
            let m = 0.5 * (a + b);
            if (self.position(m) - y) * self.distance.signum() < 0.0 {
                a = m;
            } else {
                b = m;
            }
        }
        Some(0.5 * (a + b))
    }
}

/// The controller of the reference model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "law", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ReferenceLaw {
    /// Classic impedance, constant `k = k0` (eq. 2).
    PureImpedance,
    /// Variable target stiffness (eqs. 6-9), continuous-time, exact `ė_f`.
    VariableStiffness {
        /// `k_f`, `k_v`.
        gains: ForceTrackingGains,
    },
}

/// A complete 1-D reference run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceModel {
    /// `(m, b, k0)`.
    pub impedance: TargetImpedance,
    /// Pure impedance or variable stiffness.
    pub law: ReferenceLaw,
    /// Desired position on the wall normal `x_d` \[m\].
    pub desired_position: f64,
    /// Desired force `f_d` \[N\].
    pub desired_force: f64,
    /// Surface `x_e(y)`.
    pub wall: WallProfile,
    /// `k_e(t)`, steps only (no ramps: the model is integrated exactly between events).
    pub stiffness: StiffnessProfile,
    /// `y(t)`.
    pub motion: MotionProfile,
    /// Simulated time \[s\].
    pub duration: f64,
    /// Integration (and output) step \[s\]; exact for any value, small only to resolve the
    /// curvature of `x_e(t)` and the output. the paper cases use 1e-4 s ([`crate::paper::PaperCase::reference_model`]).
    pub step: f64,
    /// Initial `x_dc` \[m\]; 0 (the filter at rest: with the ideal inner loop the tool starts
    /// at `x_d`).
    pub initial_offset: f64,
}

/// One output sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReferenceSample {
    /// Time \[s\].
    pub t: f64,
    /// Position along the wall `y` \[m\].
    pub y: f64,
    /// Surface position `x_e(y)` \[m\].
    pub surface: f64,
    /// Tool (= compliant) position `x = x_d − x_dc` \[m\].
    pub position: f64,
    /// `x_dc` \[m\].
    pub offset: f64,
    /// Contact force \[N\].
    pub force: f64,
    /// Environment stiffness at this time \[N/m\].
    pub wall_stiffness: f64,
    /// Target stiffness `k(t)` \[N/m\], undefined where `|x_dc|` is tiny.
    pub stiffness: Option<f64>,
}

/// A finished reference run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReferenceTrace {
    /// Samples at `t = 0, h, 2h, …` plus each event.
    pub samples: Vec<ReferenceSample>,
    /// Number of contact changes located during the run.
    pub contact_changes: usize,
}

/// Size of the state `z = [q̃, ẋ_dc, x_e, ẋ_e, 1]` (module docs of [`ReferenceModel::simulate`]).
const Z: usize = 5;

impl ReferenceModel {
    /// Validates every parameter.
    pub fn validate(&self) -> Result<()> {
        self.impedance.validate()?;
        if let ReferenceLaw::VariableStiffness { gains } = &self.law {
            gains.validate()?;
        }
        finite("desired_position", self.desired_position)?;
        finite("desired_force", self.desired_force)?;
        self.wall.validate()?;
        self.stiffness.validate()?;
        if self.stiffness.changes.iter().any(|c| c.ramp != 0.0) {
            return Err(ControlError::Inconsistent(
                "the reference model takes stiffness steps only (ramp = 0)".into(),
            ));
        }
        self.motion.validate()?;
        positive("duration", self.duration)?;
        positive("step", self.step)?;
        finite("initial_offset", self.initial_offset)?;
        Ok(())
    }

    /// The virtual-force offset `q_ref` of the state: the equilibrium contact force of the
    /// variable-stiffness law, `K·f_d/(1 + K)` with `K = k0·k_f` (0 for pure impedance).
    ///
    /// Integrating `q̃ = q − q_ref` instead of `q` removes the constant `−K·f_d ≈ −5e7 N`
    /// from the stiff in-contact dynamics, which would otherwise cost ~1e-5 N of the 5e-5 N
    /// steady error to round-off.
    fn force_offset(&self) -> f64 {
        match self.law {
            ReferenceLaw::PureImpedance => 0.0,
            ReferenceLaw::VariableStiffness { gains } => {
                let kk = self.impedance.stiffness * gains.kf;
                kk * self.desired_force / (1.0 + kk)
            }
        }
    }

    /// `A` of `ż = A·z` in or out of contact with stiffness `ke`, in the state
    /// `z = [q̃, ẋ_dc, x_e, ẋ_e, 1]` where `q = q̃ + q_ref = k_e·(x_d − x_dc − x_e)` is the
    /// virtual force (the contact force when positive).
    fn dynamics(&self, contact: bool, ke: f64) -> DMatrix<f64> {
        let TargetImpedance {
            mass: m,
            damping: b,
            stiffness: k0,
        } = self.impedance;
        let (xd, fd) = (self.desired_position, self.desired_force);
        let q_ref = self.force_offset();
        let mut a = DMatrix::<f64>::zeros(Z, Z);
        // q̇ = k_e·(−ẋ_dc − ẋ_e)
        a[(0, 1)] = -ke;
        a[(0, 3)] = -ke;
        a[(2, 3)] = 1.0; // ẋ_e = r_e
        // m·v̇ = row · z
        let mut row = [0.0; Z];
        row[1] = -b;
        match self.law {
            ReferenceLaw::PureImpedance => {
                // m·v̇ = f − b·v − k·x_dc,  x_dc = x_d − x_e − q/k_e,  f = q in contact.
                row[0] = k0 / ke + if contact { 1.0 } else { 0.0 };
                row[2] = k0;
                row[4] = -k0 * xd;
            }
            ReferenceLaw::VariableStiffness { gains } => {
                let kk = k0 * gains.kf;
                if contact {
                    // m·v̇ = (1+K)·q − K·f_d − b·v − k0·k_v·k_e·(v + ẋ_e); the constant cancels
                    // with q = q̃ + q_ref.
                    let kd = k0 * gains.kv * ke;
                    row[0] = 1.0 + kk;
                    row[1] -= kd;
                    row[3] = -kd;
                    row[4] = (1.0 + kk) * q_ref - kk * fd;
                } else {
                    // m·v̇ = −K·f_d − b·v
                    row[4] = -kk * fd;
                }
            }
        }
        for (j, r) in row.iter().enumerate() {
            a[(1, j)] = r / m;
        }
        a
    }

    fn sample(&self, t: f64, z: &DVector<f64>, ke: f64) -> ReferenceSample {
        let y = self.motion.position(t);
        let surface = z[2];
        let q = z[0] + self.force_offset();
        let offset = self.desired_position - surface - q / ke;
        let force = q.max(0.0);
        let k0 = self.impedance.stiffness;
        let stiffness = match self.law {
            ReferenceLaw::PureImpedance => Some(k0),
            ReferenceLaw::VariableStiffness { gains } => {
                let e = self.desired_force - force;
                let edot = if q > 0.0 { ke * (z[1] + z[3]) } else { 0.0 };
                let alpha = gains.kf * e + gains.kv * edot;
                (offset.abs() >= MIN_OFFSET_FOR_STIFFNESS).then(|| k0 * alpha / offset)
            }
        };
        ReferenceSample {
            t,
            y,
            surface,
            position: self.desired_position - offset,
            offset,
            force,
            wall_stiffness: ke,
            stiffness,
        }
    }

    /// Event times in `(0, duration)`, sorted and de-duplicated.
    fn events(&self) -> Vec<f64> {
        let mut ev: Vec<f64> = vec![self.motion.start, self.motion.end()];
        ev.extend(self.stiffness.changes.iter().map(|c| c.time));
        ev.extend(
            self.wall
                .kinks()
                .into_iter()
                .filter_map(|y| self.motion.time_at(y)),
        );
        ev.retain(|&t| t > 0.0 && t < self.duration);
        ev.push(self.duration);
        ev.sort_by(f64::total_cmp);
        ev.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        ev
    }

    /// Runs the model.
    ///
    /// Internally the state is `z = [q̃, ẋ_dc, x_e, ẋ_e, 1]` with the virtual force
    /// `q = k_e·(x_d − x_dc − x_e)` (offset by a constant, see `force_offset`): a well-scaled
    /// state, in which the exact propagator keeps the steady error of eq. (13) to ~1e-12 N.
    pub fn simulate(&self) -> Result<ReferenceTrace> {
        self.validate()?;
        let q_ref = self.force_offset();
        let mut cache: Vec<(bool, u64, u64, DMatrix<f64>)> = Vec::new();
        let mut propagator = |model: &Self, contact: bool, ke: f64, h: f64| -> DMatrix<f64> {
            if let Some((_, _, _, p)) = cache
                .iter()
                .find(|(c, k, hh, _)| *c == contact && *k == ke.to_bits() && *hh == h.to_bits())
            {
                return p.clone();
            }
            let p = expm(&(model.dynamics(contact, ke) * h));
            if cache.len() > 16 {
                cache.clear();
            }
            cache.push((contact, ke.to_bits(), h.to_bits(), p.clone()));
            p
        };

        let mut t = 0.0;
        let mut ke = self.stiffness.at(0.0);
        let x_e0 = self.wall.surface(self.motion.position(0.0));
        let mut z = DVector::<f64>::zeros(Z);
        z[0] = ke * (self.desired_position - self.initial_offset - x_e0) - q_ref;
        z[2] = x_e0;
        z[4] = 1.0;
        let mut samples = vec![self.sample(0.0, &z, ke)];
        let mut contact_changes = 0;
        for event in self.events() {
            let ke_now = self.stiffness.at(t);
            if ke_now.to_bits() != ke.to_bits() {
                // A stiffness step: the penetration is continuous, the force jumps.
                z[0] = (z[0] + q_ref) * (ke_now / ke) - q_ref;
                ke = ke_now;
                samples.push(self.sample(t, &z, ke));
            }
            let n = ((event - t) / self.step).ceil().max(1.0) as usize;
            let t_seg = t;
            for i in 1..=n {
                let t1 = if i == n {
                    event
                } else {
                    t_seg + i as f64 * self.step
                };
                let x_e1 = self.wall.surface(self.motion.position(t1));
                z[3] = (x_e1 - z[2]) / (t1 - t);
                let mut remaining = t1 - t;
                let mut switches = 0;
                while remaining > 0.0 {
                    let q0 = z[0] + q_ref;
                    // In contact when pressing, or when touching and about to press.
                    let contact = q0 > 0.0 || (q0 == 0.0 && -z[1] - z[3] > 0.0);
                    let phi = propagator(self, contact, ke, remaining);
                    let z1 = &phi * &z;
                    let q1 = z1[0] + q_ref;
                    let crossed = if contact { q1 < 0.0 } else { q1 > 0.0 };
                    if !crossed || switches >= 8 {
                        z = z1;
                        remaining = 0.0;
                    } else {
                        // Locate the contact change on the exact solution.
                        let a = self.dynamics(contact, ke);
                        let (mut lo, mut hi) = (0.0, remaining);
                        for _ in 0..60 {
                            let mid = 0.5 * (lo + hi);
                            let qm = (expm(&(&a * mid)) * &z)[0] + q_ref;
                            let still = if contact { qm >= 0.0 } else { qm <= 0.0 };
                            if still {
                                lo = mid;
                            } else {
                                hi = mid;
                            }
                        }
                        z = expm(&(&a * hi)) * &z;
                        remaining -= hi;
                        switches += 1;
                        contact_changes += 1;
                    }
                }
                t = t1;
                z[2] = x_e1;
                if !z.iter().all(|v| v.is_finite()) {
                    return Err(ControlError::NonFinite {
                        name: "reference state",
                        value: f64::NAN,
                    });
                }
                samples.push(self.sample(t, &z, ke));
            }
        }
        Ok(ReferenceTrace {
            samples,
            contact_changes,
        })
    }
}
