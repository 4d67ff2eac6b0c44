//! The surface frame: the constrained direction is the surface normal, estimated on line from
//! what a real controller has — the sensed contact force and the tool's own motion (joint
//! encoders through forward kinematics) — never from the part's geometry; the motion is a path
//! on the surface in the tangent plane of that estimate.
//!
//! # The normal estimate ([`NormalEstimator`])
//!
//! The wall pushes on the tool with `F = N·n − μ·N·û` (normal force `N`, unit normal `n` out of
//! the wall, Coulomb friction against the sliding direction `û`). Left alone, friction tilts the
//! force off the normal by `atan μ` (5.7° at μ = 0.1); and in one reading a tilt of the normal
//! within the plane of the motion cannot be told from friction. The tool's own motion tells
//! them apart: while it slides in contact its velocity `u` (joint encoders through forward
//! kinematics: its displacement over the period) is tangent to the surface, `u·n = 0`, so
//!
//! ```text
//!   F_n = F − (F·û)·û = N·n,        μ = −(F·û)/|F_n|,        û = u/|u|
//! ```
//!
//! That velocity is noisy (the arm's vibration; a slow tool moves a few micrometres a period),
//! so it only measures the friction ratio, low-passed at `friction_cutoff_hz` over the periods
//! in which the tool slides fast (above `friction_speed`, and within [`SLIDING_CONE`] of the
//! plane across the force: not an approach, not an impact) with a steady force (its magnitude
//! changing by less than `friction_gate`: a changing force is a changing depth, a motion along
//! the normal). The friction is then removed along the sliding direction `ĉ` in the
//! estimate's tangent plane — the tool's measured motion there where it exceeds `v₀`, else the
//! commanded one — with the onset `σ = |c|/√(|c|² + v₀²)` of a regularised Coulomb law
//! (`v₀ = min_speed`):
//!
//! ```text
//!   ñ = (F + μ̂·σ·(F·n̂)·ĉ)/|F + μ̂·σ·(F·n̂)·ĉ|
//! ```
//!
//! The friction removed, `μ̂·σ·(F·n̂)·ĉ` ([`NormalEstimator::friction_removed`]), is also
//! taken out of the force that the law's wall observer reads across the axis (the
//! wall-velocity feed-forward realization): that observer reads the force's tangential part
//! as the surface's tilt and its power against the motion as the wall's rate, and friction's
//! share, `−μ·v`, which its slow correction cancels at a steady speed, fed a wrong wall rate
//! forward wherever the speed changes fast (0.8 N at a burr's far edge, where the tool's
//! speed jumps from 9 to 34 cm/s as it pivots over the edge).
//!
//! While the tool does not slide (its measured speed in the tangent plane below
//! `friction_speed`) the force says less: static friction holds it anywhere within `atan μ` of
//! the normal, so the estimate holds from the first reading in contact until the tool slides
//! (at rest the normal under it does not turn). The raw direction `ñ` is
//! tracked by an alpha-beta (g-h) filter on the unit sphere, with the normal `n̂` and its
//! angular velocity `ω̂` as state: per control period `T`,
//!
//! ```text
//!   n⁻ = exp(ω̂·T)·n̂,   δ = n⁻ × ñ,   n̂ ← exp(α·δ)·n⁻,   ω̂ ← ω̂ + (β/T)·δ
//! ```
//!
//! with the critically damped gains `α = 1 − θ²`, `β = (1 − θ)²`, `θ = exp(−2π·f_c·T)`. It
//! follows a normal turning at a constant rate without lag (the surface under a tool moving at
//! `v` over a curvature `κ` turns at `ω = v·κ`), which a first-order low-pass would lag by
//! `ω/(2π·f_c)`: on the 5 mm × 10 cm wave at 5 cm/s (`ω` up to 1 rad/s) that lag would cost
//! 0.08 N of normal force (a tangent off by `ε` makes the surface approach at `v·sin ε`, which
//! the force loop lags by `≈ 260 N` per m/s at the paper's gains).
//!
//! # The path ([`SurfacePath`], [`PathTracker`])
//!
//! A path is a list of segments, each a direction `d` (world, unit) and a length, traversed one
//! after the other, each from rest to rest under a [`SpeedProfile`]. A segment lies in its
//! *section plane*: the plane through its start point `w` that contains `d` and the guide
//! direction `g` (the path's `guide`, by default the normal estimated when the path begins),
//! with unit normal `b = (d × g)/|d × g|`. The tool moves along the surface's intersection with
//! that plane: its tangent at the estimated normal is
//!
//! ```text
//!   t̂ = (n̂ × b)/|n̂ × b|          (t̂ = d where n̂ = g)
//! ```
//!
//! which turns with the surface (a line over a cylinder follows the arc past 90°). Progress is
//! the arc length travelled along `t̂` ([`Progress::ArcLength`], a straight line projected onto
//! the surface) or the tool's displacement along `d` ([`Progress::Projected`], waypoints of a
//! polyline or raster, reached when the tool's projection passes them). Progress and lateral
//! position (`(p − w)·b`, zero on the path) are measured at the estimated contact point
//! `p = c − r·n̂` (`c` the ball centre from the encoders, `r` its radius), and fed back with the
//! gain `k_p` \[1/s\]: the commanded velocity of the contact point is
//!
//! ```text
//!   V = (ṡ_d + k_p·(s_d − s))/max(t̂·d, 0.2)·t̂ − k_p·((p − w)·b)·b_t      (b_t: b in the tangent plane)
//! ```
//!
//! (the division by `t̂·d` only for projected progress), and the ball centre's is
//! `V + r·(ω̂ × n̂)`: on a surface turning under the tool the centre moves faster than the contact
//! point (convex) or slower (concave).
//!
//! # Stability
//!
//! The force law acts on `N = F·n̂` along `−n̂`: locally the 1-D loop of the fixed axis with the
//! same wall stiffness (a ball pressed on a surface of any curvature has the depth `r − d`, `d`
//! the distance to the surface: the normal stiffness is `k_e` whatever the curvature), so the
//! stability check of the fixed axis covers it. The estimate is an alpha-beta filter of a
//! measured direction (stable for every `θ ∈ (0, 1)`); it does not feed back into the
//! force loop except through the disturbance `v·sin ε` (the surface approaching under a tangent
//! off by `ε`), bounded by the estimate's error. What the check does not cover is a frame that
//! turns at a rate comparable to the loop's bandwidth (`v·κ` against `1/τ ≈ 38 1/s`): see the
//! measured limits in the README.

use nalgebra::{Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{ControlError, Result, finite, non_negative, positive};

/// Options of the on-line normal estimate; each default is stated on its field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NormalEstimation {
    /// Bandwidth `f_c` of the alpha-beta filter \[Hz\]. Default: 25.
    #[serde(default = "d_cutoff")]
    pub cutoff_hz: f64,
    /// Force magnitude below which the direction is not read (out of contact) \[N\].
    /// Default: 2.
    #[serde(default = "d_min_force")]
    pub min_force: f64,
    /// The speed `v₀` of the friction's onset \[m/s\]. Default: 1e-3.
    #[serde(default = "d_min_speed")]
    pub min_speed: f64,
    /// Tool speed above which the friction ratio is read, and below which (in the tangent
    /// plane) the tool is taken to be at rest and the estimate holds \[m/s\]. Default: 5e-3.
    #[serde(default = "d_friction_speed")]
    pub friction_speed: f64,
    /// Largest rate of change of the force magnitude at which the friction ratio is read
    /// \[N/s\]. Default: 5. A changing force means a changing depth: the tool moves along the
    /// normal at `ḟ/k_e`, which the reading would take for friction (a bias of `ḟ/(k_e·v)`:
    /// 0.01 at 5 N/s on 1e4 N/m at 5 cm/s).
    #[serde(default = "d_friction_gate")]
    pub friction_gate: f64,
    /// Cut-off of the friction ratio's low-pass \[Hz\]. Default: 5.
    #[serde(default = "d_friction_cutoff")]
    pub friction_cutoff_hz: f64,
    /// Largest angular velocity the estimate may carry \[rad/s\]. Default: 20.
    #[serde(default = "d_max_rate")]
    pub max_rate: f64,
}

fn d_cutoff() -> f64 {
    25.0
}
fn d_min_force() -> f64 {
    2.0
}
fn d_min_speed() -> f64 {
    1e-3
}
fn d_friction_speed() -> f64 {
    5e-3
}
fn d_friction_gate() -> f64 {
    5.0
}
fn d_friction_cutoff() -> f64 {
    5.0
}
fn d_max_rate() -> f64 {
    20.0
}

impl Default for NormalEstimation {
    fn default() -> Self {
        Self {
            cutoff_hz: d_cutoff(),
            min_force: d_min_force(),
            min_speed: d_min_speed(),
            friction_speed: d_friction_speed(),
            friction_gate: d_friction_gate(),
            friction_cutoff_hz: d_friction_cutoff(),
            max_rate: d_max_rate(),
        }
    }
}

impl NormalEstimation {
    /// Checks every option finite and positive (`min_force`, `min_speed` ≥ 0).
    pub fn validate(&self) -> Result<()> {
        positive("normal cutoff_hz", self.cutoff_hz)?;
        non_negative("normal min_force", self.min_force)?;
        non_negative("normal min_speed", self.min_speed)?;
        positive("normal friction_speed", self.friction_speed)?;
        positive("normal friction_cutoff_hz", self.friction_cutoff_hz)?;
        positive("normal friction_gate", self.friction_gate)?;
        positive("normal max_rate", self.max_rate)?;
        Ok(())
    }
}

/// The tool slides (and its motion is read as the tangent) when its velocity lies within this
/// angle \[rad\] of the plane across the sensed force: 20°, above the friction's tilt of the
/// force off the normal (atan μ = 5.7° at μ = 0.1, 16.7° at μ = 0.3).
pub const SLIDING_CONE: f64 = 20.0 * std::f64::consts::PI / 180.0;

/// The on-line estimate of the surface normal (see the module's documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalEstimator {
    config: NormalEstimation,
    normal: Unit<Vector3<f64>>,
    rate: Vector3<f64>,
    friction: f64,
    raw: Unit<Vector3<f64>>,
    locked: bool,
    /// The friction removed from the force at the last update, `μ̂·σ·(F·n̂)·ĉ` \[N, world\]
    /// (zero where none was: out of contact, at rest).
    removed: Vector3<f64>,
    /// The force magnitude at the previous reading in contact \[N\].
    last_force: Option<f64>,
    /// The number of friction readings taken (the low-pass starts as their running mean).
    readings: u64,
}

impl NormalEstimator {
    /// The friction ratio read from the force and the tool's velocity where it slides fast
    /// and across the force, low-passed.
    fn read_friction(&mut self, force: &Vector3<f64>, velocity: &Vector3<f64>, dt: f64) {
        let magnitude = force.norm();
        let steady = self
            .last_force
            .is_some_and(|f| (magnitude - f).abs() <= self.config.friction_gate * dt);
        self.last_force = Some(magnitude);
        let speed = velocity.norm();
        if speed <= self.config.friction_speed || !steady {
            return;
        }
        let across = force.cross(velocity).norm() / (force.norm() * speed);
        if across < SLIDING_CONE.cos() {
            return;
        }
        let u = velocity / speed;
        let along = force.dot(&u);
        let normal = (force - u * along).norm();
        if normal > 0.0 {
            // The low-pass starts as the running mean of the readings (an unbiased start: from
            // 0, μ̂ would lag the truth by e^(−t/τ), and the normal read with it tilts by
            // that much of atan μ as the tool starts to slide).
            self.readings += 1;
            let lp =
                1.0 - (-2.0 * std::f64::consts::PI * self.config.friction_cutoff_hz * dt).exp();
            let a = lp.max(1.0 / self.readings as f64);
            self.friction += a * (-along / normal - self.friction);
        }
    }
}

/// `v` rotated by the rotation vector `w` \[rad\].
fn rotate(w: &Vector3<f64>, v: &Unit<Vector3<f64>>) -> Unit<Vector3<f64>> {
    Unit::new_normalize(UnitQuaternion::from_scaled_axis(*w) * v.into_inner())
}

impl NormalEstimator {
    /// An estimator that starts from `initial` (out of the wall, e.g. minus the approach
    /// direction) and locks onto the force's direction at the first reading in contact.
    pub fn new(config: NormalEstimation, initial: Unit<Vector3<f64>>) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            normal: initial,
            rate: Vector3::zeros(),
            friction: 0.0,
            raw: initial,
            locked: false,
            removed: Vector3::zeros(),
            last_force: None,
            readings: 0,
        })
    }

    /// The estimated normal `n̂` (unit, out of the wall).
    pub fn normal(&self) -> Unit<Vector3<f64>> {
        self.normal
    }

    /// The estimate's angular velocity `ω̂` \[rad/s, world\].
    pub fn rate(&self) -> Vector3<f64> {
        self.rate
    }

    /// The friction ratio estimate `μ̂` (low-passed; 0 until the tool has slid).
    pub fn friction(&self) -> f64 {
        self.friction
    }

    /// The last raw direction `ñ` read from the force.
    pub fn raw(&self) -> Unit<Vector3<f64>> {
        self.raw
    }

    /// The friction the last update removed from the sensed force, `μ̂·σ·(F·n̂)·ĉ` \[N,
    /// world\]: `F` plus it is the force the wall would exert without friction (zero out of
    /// contact and while the tool does not slide).
    pub fn friction_removed(&self) -> Vector3<f64> {
        self.removed
    }

    /// Whether a reading in contact has been seen.
    pub fn in_contact(&self) -> bool {
        self.locked
    }

    /// One control period `dt` \[s\]: the sensed force on the tool `force` \[N, world\], the
    /// tool's velocity `velocity` \[m/s, world\] (its displacement over the period) and the
    /// commanded sliding velocity `commanded` \[m/s, world\]. Returns the updated normal. Out
    /// of contact the estimate keeps turning at its rate, which decays with the filter's time
    /// constant.
    pub fn update(
        &mut self,
        force: &Vector3<f64>,
        velocity: &Vector3<f64>,
        commanded: &Vector3<f64>,
        dt: f64,
    ) -> Result<Unit<Vector3<f64>>> {
        positive("period", dt)?;
        if ![force, velocity, commanded]
            .iter()
            .all(|v| v.iter().all(|c| c.is_finite()))
        {
            return Err(ControlError::NonFinite {
                name: "surface normal inputs",
                value: f64::NAN,
            });
        }
        let theta = (-2.0 * std::f64::consts::PI * self.config.cutoff_hz * dt).exp();
        self.removed = Vector3::zeros();
        if force.norm() < self.config.min_force {
            self.last_force = None;
            self.rate *= theta;
            self.normal = rotate(&(self.rate * dt), &self.normal);
            return Ok(self.normal);
        }
        self.read_friction(force, velocity, dt);
        // The friction removed along the sliding direction in the tangent plane: the tool's
        // own (measured) motion where it slides, else the commanded one.
        let n = self.normal.into_inner();
        let measured = velocity - n * velocity.dot(&n);
        if self.locked && measured.norm() < self.config.friction_speed {
            // Not sliding: static friction holds the force anywhere within the cone of half
            // angle atan μ around the normal, so its direction says no more than that. The
            // estimate holds (turning on at its decaying rate) until the tool slides again.
            self.rate *= theta;
            self.normal = rotate(&(self.rate * dt), &self.normal);
            return Ok(self.normal);
        }
        let c = if measured.norm() > self.config.min_speed {
            measured
        } else {
            commanded - n * commanded.dot(&n)
        };
        let speed = c.norm();
        if speed > 0.0 {
            let onset = speed / speed.hypot(self.config.min_speed);
            self.removed = c * (self.friction.max(0.0) * onset * force.dot(&n) / speed);
        }
        let f_n = force + self.removed;
        let Some(raw) = Unit::try_new(f_n, 1e-12) else {
            return Ok(self.normal);
        };
        self.raw = raw;
        if !self.locked {
            self.locked = true;
            self.normal = raw;
            self.rate = Vector3::zeros();
            return Ok(self.normal);
        }
        (self.normal, self.rate) = alpha_beta(
            &self.normal,
            &self.rate,
            &raw,
            theta,
            dt,
            self.config.max_rate,
        );
        Ok(self.normal)
    }
}

/// One step `dt` of the alpha-beta filter on the unit sphere (see the module's docs): the
/// direction `n` and its angular velocity `rate`, corrected toward the reading `raw` with
/// `θ = exp(−2π·f_c·dt)`; the rate kept across `n` and below `max_rate`.
fn alpha_beta(
    n: &Unit<Vector3<f64>>,
    rate: &Vector3<f64>,
    raw: &Unit<Vector3<f64>>,
    theta: f64,
    dt: f64,
    max_rate: f64,
) -> (Unit<Vector3<f64>>, Vector3<f64>) {
    let (alpha, beta) = (1.0 - theta * theta, (1.0 - theta).powi(2));
    let predicted = rotate(&(rate * dt), n);
    let delta = predicted.cross(raw);
    let n = rotate(&(delta * alpha), &predicted);
    let mut rate = rate + delta * (beta / dt);
    rate -= n.into_inner() * rate.dot(&n);
    if rate.norm() > max_rate {
        rate *= max_rate / rate.norm();
    }
    (n, rate)
}

/// The speed along a path segment in time, from rest to rest.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "profile", rename_all = "kebab-case", deny_unknown_fields)]
pub enum SpeedProfile {
    /// Minimum jerk (quintic) over `duration` \[s\] per segment: peak speed
    /// `1.875·length/duration`.
    MinJerk {
        /// Duration of a segment \[s\].
        duration: f64,
    },
    /// Cruise at `speed` \[m/s\], with smooth ramps of `ramp` \[s\] at both ends (the speed
    /// follows `3u² − 2u³` on a ramp): a segment of length `L` lasts `L/speed + ramp`. A
    /// segment shorter than `speed·ramp` is ramped up and down at a lower peak speed `L/ramp`.
    Trapezoid {
        /// Cruise speed \[m/s\].
        speed: f64,
        /// Ramp time \[s\].
        ramp: f64,
    },
}

impl SpeedProfile {
    /// Checks the profile's values.
    pub fn validate(&self) -> Result<()> {
        match *self {
            Self::MinJerk { duration } => positive("path duration", duration).map(|_| ()),
            Self::Trapezoid { speed, ramp } => {
                positive("path speed", speed)?;
                positive("path ramp", ramp)?;
                Ok(())
            }
        }
    }

    /// The cruise speed of a trapezoid on a segment of `length`: `speed`, or `length/ramp`
    /// for a short one.
    fn cruise(speed: f64, ramp: f64, length: f64) -> f64 {
        speed.min(length / ramp)
    }

    /// How long a segment of `length` \[m\] takes \[s\].
    pub fn duration(&self, length: f64) -> f64 {
        match *self {
            Self::MinJerk { duration } => duration,
            Self::Trapezoid { speed, ramp } => {
                let v = Self::cruise(speed, ramp, length);
                if v > 0.0 { length / v + ramp } else { 0.0 }
            }
        }
    }

    /// Distance covered and speed `(s, ṡ)` at `tau` \[s\] into a segment of `length` \[m\]
    /// (clamped: 0 before, `length` after).
    pub fn at(&self, length: f64, tau: f64) -> (f64, f64) {
        let total = self.duration(length);
        if tau <= 0.0 || total <= 0.0 {
            return (0.0, 0.0);
        }
        if tau >= total {
            return (length, 0.0);
        }
        match *self {
            Self::MinJerk { duration } => {
                let s = tau / duration;
                (
                    length * s * s * s * (10.0 + s * (-15.0 + 6.0 * s)),
                    length / duration * 30.0 * s * s * (1.0 - s) * (1.0 - s),
                )
            }
            Self::Trapezoid { speed, ramp } => {
                let v = Self::cruise(speed, ramp, length);
                // ∫₀ᵘ (3s² − 2s³) ds = u³ − u⁴/2.
                let ramped = |u: f64| v * ramp * (u * u * u - 0.5 * u * u * u * u);
                let blend = |u: f64| v * u * u * (3.0 - 2.0 * u);
                if tau < ramp {
                    let u = tau / ramp;
                    (ramped(u), blend(u))
                } else if tau > total - ramp {
                    let u = (total - tau) / ramp;
                    (length - ramped(u), blend(u))
                } else {
                    (0.5 * v * ramp + v * (tau - ramp), v)
                }
            }
        }
    }
}

/// How progress along a segment is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Progress {
    /// The arc length travelled on the surface (a line projected onto the surface).
    ArcLength,
    /// The displacement along the segment's direction (toward a waypoint).
    Projected,
}

/// One segment of a [`SurfacePath`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSegment {
    /// The segment's start point `w` \[m, world\]; `None`: where the tool's contact point is
    /// when the segment begins.
    pub from: Option<Vector3<f64>>,
    /// Direction `d` (unit, world).
    pub direction: Unit<Vector3<f64>>,
    /// Length \[m\]: arc length, or the displacement along `d`.
    pub length: f64,
    /// How progress is measured.
    pub progress: Progress,
}

/// A path on the surface: segments one after the other from `start` \[s\], each from rest to
/// rest under `profile`, in section planes that contain `guide` (see the module's docs).
#[derive(Debug, Clone, PartialEq)]
pub struct SurfacePath {
    /// The segments, in order.
    pub segments: Vec<PathSegment>,
    /// The speed profile of every segment.
    pub profile: SpeedProfile,
    /// When the first segment begins \[s\].
    pub start: f64,
    /// The guide direction `g` of the section planes (unit, out of the wall); `None`: the
    /// normal estimated when the path begins.
    pub guide: Option<Unit<Vector3<f64>>>,
    /// Feedback gain `k_p` on progress and lateral position \[1/s\].
    pub gain: f64,
    /// The friction-identification stroke before the path ([`Probe`]); `None`: none.
    pub probe: Option<Probe>,
}

/// A stroke out and back along the first segment's direction that ends as the path begins,
/// each way `distance` \[m\] (projected progress) in minimum jerk over `duration` \[s\]:
/// over `[start − 2·duration, start)`.
///
/// Why: at rest static friction holds the force anywhere within `atan μ` of the normal, so
/// no reading of a tool at rest tells the normal better than that (5.7° at μ = 0.1), and a
/// tool that slid on impact rests at the cone's edge. Sliding, the friction lies along the
/// motion only, and the estimator reads `μ` and removes it; the stroke makes the path begin
/// from a normal read that way, with `μ̂` known, instead of from the impact's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Probe {
    /// The stroke's length each way \[m\].
    pub distance: f64,
    /// The duration of each way \[s\].
    pub duration: f64,
}

impl SurfacePath {
    /// Checks the segments (finite, positive lengths, not along the guide) and the profile.
    pub fn validate(&self) -> Result<()> {
        self.profile.validate()?;
        non_negative("path start", self.start)?;
        non_negative("path gain", self.gain)?;
        if let Some(p) = self.probe {
            positive("path probe distance", p.distance)?;
            positive("path probe duration", p.duration)?;
            if self.start < 2.0 * p.duration {
                return Err(ControlError::Inconsistent(format!(
                    "the probe's two strokes of {} s do not fit before the path's start at {} s",
                    p.duration, self.start
                )));
            }
        }
        if self.segments.is_empty() {
            return Err(ControlError::Inconsistent("a path needs a segment".into()));
        }
        for s in &self.segments {
            positive("path segment length", s.length)?;
            if let Some(w) = s.from {
                for c in w.iter() {
                    finite("path waypoint", *c)?;
                }
            }
            if let Some(g) = self.guide
                && s.direction.cross(&g).norm() < 1e-6
            {
                return Err(ControlError::Inconsistent(
                    "a path segment runs along the guide direction: it has no section plane".into(),
                ));
            }
        }
        Ok(())
    }

    /// When each segment begins \[s\], and the end of the last.
    pub fn schedule(&self) -> Vec<f64> {
        let mut t = self.start;
        let mut out = vec![t];
        for s in &self.segments {
            t += self.profile.duration(s.length);
            out.push(t);
        }
        out
    }

    /// When the path ends \[s\].
    pub fn end(&self) -> f64 {
        self.schedule().last().copied().unwrap_or(self.start)
    }
}

/// What the path tracker needs at a control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathInputs {
    /// The tick's time \[s\].
    pub t: f64,
    /// The estimated normal `n̂`.
    pub normal: Unit<Vector3<f64>>,
    /// Its angular velocity `ω̂` \[rad/s\].
    pub rate: Vector3<f64>,
    /// The estimated contact point `p = c − r·n̂` \[m, world\].
    pub contact: Vector3<f64>,
    /// The ball's radius `r` \[m\].
    pub radius: f64,
}

/// What the path tracker commands for the next control period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathCommand {
    /// The task axes: into the wall `−n̂`, the tangent `t̂`, and `−n̂ × t̂`.
    pub axes: [Vector3<f64>; 3],
    /// The ball centre's commanded velocity \[m/s, world\].
    pub velocity: Vector3<f64>,
    /// The segment in progress (the number of segments once the path is done).
    pub segment: usize,
    /// The section plane in force: its point `w` and unit normal `b` (`None` before the
    /// path begins).
    pub plane: Option<(Vector3<f64>, Vector3<f64>)>,
    /// Progress along the segment `s` \[m\] and its desired value `s_d` \[m\].
    pub progress: (f64, f64),
}

/// The state of a path being followed (see the module's documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct PathTracker {
    path: SurfacePath,
    schedule: Vec<f64>,
    guide: Option<Unit<Vector3<f64>>>,
    segment: Option<usize>,
    from: Vector3<f64>,
    progress: f64,
    last: Option<(Vector3<f64>, Vector3<f64>)>,
    /// The probe's stroke in progress (0 out, 1 back).
    probe_leg: Option<usize>,
}

/// What drives the contact point along a segment at a tick.
struct Drive<'a> {
    m: &'a PathInputs,
    t_hat: Vector3<f64>,
    b: Vector3<f64>,
    direction: Vector3<f64>,
    progress: Progress,
    /// The desired progress and its rate `(s_d, ṡ_d)`.
    desired: (f64, f64),
}

impl PathTracker {
    /// A tracker of `path` (validated).
    pub fn new(path: SurfacePath) -> Result<Self> {
        path.validate()?;
        Ok(Self {
            schedule: path.schedule(),
            guide: path.guide,
            path,
            segment: None,
            from: Vector3::zeros(),
            progress: 0.0,
            last: None,
            probe_leg: None,
        })
    }

    /// The ball centre's commanded velocity along a segment: progress fed back along `t̂`,
    /// the lateral position across (see the module's docs).
    fn drive(&self, d: &Drive) -> Vector3<f64> {
        let n = d.m.normal;
        let k = self.path.gain;
        let (s_d, v_d) = d.desired;
        let mut along = v_d + k * (s_d - self.progress);
        if d.progress == Progress::Projected {
            along /= d.t_hat.dot(&d.direction).max(0.2);
        }
        let lateral = (d.m.contact - self.from).dot(&d.b);
        let b_t = d.b - n.into_inner() * d.b.dot(&n);
        let tip_velocity = d.t_hat * along - b_t * (k * lateral);
        tip_velocity + d.m.rate.cross(&n) * d.m.radius
    }

    /// The probe's command where a stroke is under way at `m.t`: out along the first
    /// segment's direction, then back, in the section plane of the estimate in force (the
    /// path's guide is fixed only when the path begins, from the normal the stroke read).
    fn probe(&mut self, m: &PathInputs) -> Option<PathCommand> {
        let p = self.path.probe?;
        let begin = self.schedule[0] - 2.0 * p.duration;
        if m.t < begin || m.t >= self.schedule[0] {
            return None;
        }
        let leg = usize::from(m.t >= begin + p.duration);
        let n = m.normal;
        let first = self.path.segments[0].direction;
        let direction = if leg == 0 { first } else { -first };
        // The first segment's section plane; on the way back `−d × g = −b`.
        let b = self.plane_normal(0, &self.guide.unwrap_or(n)) * if leg == 0 { 1.0 } else { -1.0 };
        if self.probe_leg != Some(leg) {
            self.probe_leg = Some(leg);
            self.from = m.contact;
        }
        self.progress = (m.contact - self.from).dot(&direction);
        let t_hat = Self::tangent(&n, &b, &direction);
        let stroke = SpeedProfile::MinJerk {
            duration: p.duration,
        };
        let tau = m.t - begin - p.duration * leg as f64;
        let desired = stroke.at(p.distance, tau);
        let velocity = self.drive(&Drive {
            m,
            t_hat,
            b,
            direction: direction.into_inner(),
            progress: Progress::Projected,
            desired,
        });
        let ex = -n.into_inner();
        Some(PathCommand {
            axes: [ex, t_hat, ex.cross(&t_hat)],
            velocity,
            segment: 0,
            plane: None,
            progress: (self.progress, desired.0),
        })
    }

    /// The path followed.
    pub fn path(&self) -> &SurfacePath {
        &self.path
    }

    /// The section-plane normal `b` of segment `i` under the guide `g`.
    fn plane_normal(&self, i: usize, g: &Unit<Vector3<f64>>) -> Vector3<f64> {
        let d = self.path.segments[i].direction;
        Unit::try_new(d.cross(g), 1e-9).map_or_else(Vector3::zeros, Unit::into_inner)
    }

    /// The tangent `t̂ = n̂ × b` (or, with no section plane, `d` made tangent).
    fn tangent(n: &Unit<Vector3<f64>>, b: &Vector3<f64>, d: &Vector3<f64>) -> Vector3<f64> {
        Unit::try_new(n.cross(b), 1e-9)
            .or_else(|| Unit::try_new(d - n.into_inner() * d.dot(n), 1e-9))
            .map_or_else(|| n.cross(&Vector3::x()), Unit::into_inner)
    }

    /// One control tick: the frame and the commanded velocity for the period that starts.
    pub fn update(&mut self, m: &PathInputs) -> PathCommand {
        if let Some(command) = self.probe(m) {
            return command;
        }
        let n = m.normal;
        let count = self.path.segments.len();
        let end = self.schedule[count];
        let active = (m.t >= self.schedule[0] && m.t < end).then(|| {
            self.schedule[..count]
                .iter()
                .rposition(|&start| m.t >= start)
                .unwrap_or(0)
        });
        // The guide is fixed when the path begins; before, the estimate stands in for it.
        let guide = match (active, self.guide) {
            (_, Some(g)) => g,
            (Some(_), None) => *self.guide.insert(n),
            (None, None) => n,
        };
        let index = active.unwrap_or(if m.t >= end { count - 1 } else { 0 });
        let seg = self.path.segments[index];
        let b = self.plane_normal(index, &guide);
        let t_hat = Self::tangent(&n, &b, &seg.direction);
        if let Some(i) = active
            && self.segment != Some(i)
        {
            // A segment begins: from its waypoint, or where the tool is.
            self.segment = Some(i);
            self.from = seg.from.unwrap_or(m.contact);
            self.progress = 0.0;
            self.last = None;
        }
        match (seg.progress, self.last) {
            (Progress::ArcLength, Some((p, t_prev))) => {
                self.progress += (m.contact - p).dot(&t_prev);
            }
            (Progress::Projected, _) if self.segment.is_some() => {
                self.progress = (m.contact - self.from).dot(&seg.direction);
            }
            _ => {}
        }
        self.last = active.map(|_| (m.contact, t_hat));
        let ex = -n.into_inner();
        let axes = [ex, t_hat, ex.cross(&t_hat)];
        let plane = self.segment.map(|_| (self.from, b));
        let Some(i) = active else {
            return PathCommand {
                axes,
                velocity: Vector3::zeros(),
                segment: if m.t >= end { count } else { 0 },
                plane,
                progress: (self.progress, if m.t >= end { seg.length } else { 0.0 }),
            };
        };
        let (s_d, v_d) = self.path.profile.at(seg.length, m.t - self.schedule[i]);
        let velocity = self.drive(&Drive {
            m,
            t_hat,
            b,
            direction: seg.direction.into_inner(),
            progress: seg.progress,
            desired: (s_d, v_d),
        });
        PathCommand {
            axes,
            velocity,
            segment: i,
            plane,
            progress: (self.progress, s_d),
        }
    }
}

/// The tool's orientation kept along the estimated normal: the rotation that takes the tool's
/// initial axis `a₀` (into the wall) onto `−n̄`, applied to the initial orientation, reached at
/// no more than `max_rate` \[rad/s\]. `n̄` is the estimate smoothed by an alpha-beta filter of
/// its own, of bandwidth `cutoff_hz` (lower than the estimate's: the wrist's motion moves the
/// contact, and a tool axis that follows the force's direction at the force loop's bandwidth
/// couples the two; at a constant turn rate the filter does not lag).
///
/// With `max_acceleration` the turn is a servo instead: its angular velocity `w` is the
/// smoothed normal's rate `ω̄` plus a proportional pull on the remaining rotation `e`
/// (braked so as to stop at it, `min(k·|e|, √(2·a·|e|))`, `k` =
/// [`ORIENTATION_SERVO_GAIN`]), capped at `max_rate`, and `w` changes by at most
/// `a = max_acceleration` per second. Reaching the target within each step turns the wrist by
/// the estimate's step-to-step jitter; with friction that jitter slides the contact (the ball
/// turns with the tool) and tilts the force the estimate reads, a loop that chattered at
/// 13–50 Hz at μ = 0.1. Bounding the acceleration bounds what the wrist does at those
/// frequencies by `a/(2πf)²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalOrientation {
    initial: UnitQuaternion<f64>,
    axis: Unit<Vector3<f64>>,
    current: UnitQuaternion<f64>,
    max_rate: f64,
    cutoff_hz: f64,
    max_acceleration: Option<f64>,
    smoothed: Unit<Vector3<f64>>,
    rate: Vector3<f64>,
    /// The servo's angular velocity \[rad/s, world\].
    spin: Vector3<f64>,
}

/// The proportional gain `k` of the acceleration-limited orientation servo \[1/s\]: a time
/// constant of 0.1 s, below the 5 Hz of the normal it follows.
pub const ORIENTATION_SERVO_GAIN: f64 = 10.0;

impl NormalOrientation {
    /// Starts at `initial` with the tool axis `axis` (world, into the wall); the turn at
    /// `max_rate` \[rad/s\] at most and, where given, `max_acceleration` \[rad/s²\].
    pub fn new(
        initial: UnitQuaternion<f64>,
        axis: Unit<Vector3<f64>>,
        max_rate: f64,
        cutoff_hz: f64,
        max_acceleration: Option<f64>,
    ) -> Result<Self> {
        positive("orientation max_rate", max_rate)?;
        positive("orientation cutoff_hz", cutoff_hz)?;
        if let Some(a) = max_acceleration {
            positive("orientation max_acceleration", a)?;
        }
        Ok(Self {
            initial,
            axis,
            current: initial,
            max_rate,
            cutoff_hz,
            max_acceleration,
            smoothed: -axis,
            rate: Vector3::zeros(),
            spin: Vector3::zeros(),
        })
    }

    /// The servo's angular velocity \[rad/s, world\] (zero without `max_acceleration`).
    pub fn spin(&self) -> Vector3<f64> {
        self.spin
    }

    /// One servo step `dt` toward `target` with the acceleration limit `a`.
    fn servo(&mut self, target: &UnitQuaternion<f64>, a: f64, dt: f64) {
        let e = (target * self.current.inverse()).scaled_axis();
        let left = e.norm();
        let mut want = self.rate;
        if left > 0.0 {
            want += e * ((ORIENTATION_SERVO_GAIN * left).min((2.0 * a * left).sqrt()) / left);
        }
        if want.norm() > self.max_rate {
            want *= self.max_rate / want.norm();
        }
        let change = want - self.spin;
        let most = a * dt;
        self.spin += if change.norm() > most {
            change * (most / change.norm())
        } else {
            change
        };
        self.current = UnitQuaternion::from_scaled_axis(self.spin * dt) * self.current;
    }

    /// The orientation in force.
    pub fn current(&self) -> UnitQuaternion<f64> {
        self.current
    }

    /// One period `dt` \[s\] toward the orientation that puts the tool axis along the
    /// smoothed `−normal`.
    pub fn update(&mut self, normal: &Unit<Vector3<f64>>, dt: f64) -> UnitQuaternion<f64> {
        let theta = (-2.0 * std::f64::consts::PI * self.cutoff_hz * dt).exp();
        (self.smoothed, self.rate) =
            alpha_beta(&self.smoothed, &self.rate, normal, theta, dt, self.max_rate);
        let turn =
            UnitQuaternion::rotation_between(&self.axis.into_inner(), &-self.smoothed.into_inner())
                .unwrap_or_else(UnitQuaternion::identity);
        let target = turn * self.initial;
        if let Some(a) = self.max_acceleration {
            self.servo(&target, a, dt);
            return self.current;
        }
        let angle = self.current.angle_to(&target);
        let step = self.max_rate * dt;
        self.current = if angle <= step {
            target
        } else {
            self.current
                .try_slerp(&target, step / angle, 1e-12)
                .unwrap_or(target)
        };
        self.current
    }
}

#[cfg(test)]
mod tests;
