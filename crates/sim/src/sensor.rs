//! The six-axis force/torque sensor.
//!
//! It measures the wrench the environment exerts on everything beyond it (the tool), reduced
//! to the sensor origin, `F` and `τ = Σ (p_i − o) × F_i`, and reports it in sensor axes and in
//! world axes. Ideal by default (the paper's). Options, applied in this order to the
//! sensor-frame wrench each physics step:
//!
//! 1. a first-order low-pass of cut-off `f_c` (exact discretization, `a = 1 − e^{−2π·f_c·dt}`);
//! 2. a constant bias;
//! 3. Gaussian white noise of given standard deviations, from a seeded generator (SplitMix64 +
//!    Box–Muller: the same seed gives the same readings on every machine);
//! 4. saturation at ±limits, reported in the reading;
//! 5. quantization to the resolution (round to nearest);
//! 6. a reading rate: readings are taken every `1/rate` s and held in between.

use nalgebra::{Isometry3, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::error::{Result, invalid};
use crate::rng::SplitMix64;
use forcetrack_control::stability::MAX_LATENCY;

/// Options of the sensor; each default is stated on its field (all off: an ideal sensor).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorOptions {
    /// Bias added to the reading, `[Fx, Fy, Fz, τx, τy, τz]` in sensor axes \[N, N·m\].
    /// Default: zeros.
    pub bias: [f64; 6],
    /// Standard deviation of the force and torque noise \[N, N·m\]. Default: 0, 0.
    pub noise_std: [f64; 2],
    /// Seed of the noise. Default: 0.
    pub seed: u64,
    /// Resolution (quantization step) of force and torque \[N, N·m\]; 0 for none. Default: 0, 0.
    pub resolution: [f64; 2],
    /// Low-pass cut-off \[Hz\]; `None` (default) for none.
    pub cutoff_hz: Option<f64>,
    /// Saturation limits of force and torque \[N, N·m\]. Default: +∞.
    pub saturation: [f64; 2],
    /// Reading rate \[Hz\]; `None` (default): every physics step.
    pub rate_hz: Option<f64>,
    /// Latency `N` \[control periods\], 0 to [`MAX_LATENCY`]: the controller's tick k uses
    /// the reading taken at tick k−N (the runner's delay line; the log keeps the reading at
    /// its own time). Default: 0.
    pub latency: usize,
}

impl Default for SensorOptions {
    fn default() -> Self {
        Self {
            bias: [0.0; 6],
            noise_std: [0.0; 2],
            seed: 0,
            resolution: [0.0; 2],
            cutoff_hz: None,
            saturation: [f64::INFINITY; 2],
            rate_hz: None,
            latency: 0,
        }
    }
}

impl SensorOptions {
    /// Validates every option, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        if !self.bias.iter().all(|b| b.is_finite()) {
            return Err(invalid("sensor.bias", "must be finite"));
        }
        for (name, v) in [
            ("sensor.noise_std", self.noise_std),
            ("sensor.resolution", self.resolution),
        ] {
            if !v.iter().all(|x| x.is_finite() && *x >= 0.0) {
                return Err(invalid(name, "must be finite and >= 0"));
            }
        }
        if !self.saturation.iter().all(|x| *x > 0.0 && !x.is_nan()) {
            return Err(invalid("sensor.saturation", "must be > 0"));
        }
        for (name, v) in [
            ("sensor.cutoff_hz", self.cutoff_hz),
            ("sensor.rate_hz", self.rate_hz),
        ] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0)
            {
                return Err(invalid(name, "must be finite and > 0"));
            }
        }
        if self.latency > MAX_LATENCY {
            return Err(invalid(
                "sensor.latency",
                format!(
                    "must be 0 to {MAX_LATENCY} control periods, got {}",
                    self.latency
                ),
            ));
        }
        Ok(())
    }
}

/// One reading.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    /// When it was taken \[s\].
    pub time: f64,
    /// `[F; τ]` in sensor axes, about the sensor origin \[N, N·m\].
    pub sensor: Vector6<f64>,
    /// `[F; τ]` in world axes, about the sensor origin \[N, N·m\].
    pub world: Vector6<f64>,
    /// Whether any component hit the saturation limit.
    pub saturated: bool,
}

/// Standard normal (Box–Muller) from two draws of `rng` in (0, 1].
fn normal(rng: &mut SplitMix64) -> f64 {
    let (u1, u2) = (rng.unit_nonzero(), rng.unit_nonzero());
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// The sensor's state.
#[derive(Debug, Clone)]
pub struct FtSensor {
    options: SensorOptions,
    rng: SplitMix64,
    filtered: Option<Vector6<f64>>,
    held: Option<Reading>,
    next_sample: f64,
}

/// The wrench about `origin` of a force `force` acting at `point` (world frame).
pub fn wrench_about(
    origin: &Vector3<f64>,
    force: &Vector3<f64>,
    point: &Vector3<f64>,
) -> Vector6<f64> {
    let tau = (point - origin).cross(force);
    Vector6::new(force.x, force.y, force.z, tau.x, tau.y, tau.z)
}

impl FtSensor {
    /// A sensor with these options.
    pub fn new(options: SensorOptions) -> Result<Self> {
        options.validate()?;
        Ok(Self {
            rng: SplitMix64::new(options.seed),
            options,
            filtered: None,
            held: None,
            next_sample: f64::NEG_INFINITY,
        })
    }

    /// The options.
    pub fn options(&self) -> &SensorOptions {
        &self.options
    }

    /// One physics step of length `dt` ending at `time`: the true wrench `world_wrench`
    /// (world axes, about the sensor origin) with the sensor at `pose` gives the reading.
    pub fn measure(
        &mut self,
        time: f64,
        dt: f64,
        world_wrench: &Vector6<f64>,
        pose: &Isometry3<f64>,
    ) -> Reading {
        let r = pose.rotation.to_rotation_matrix();
        let rt = r.transpose();
        let to_sensor = |w: &Vector6<f64>| {
            let f = rt * w.fixed_rows::<3>(0);
            let t = rt * w.fixed_rows::<3>(3);
            Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z)
        };
        let truth = to_sensor(world_wrench);
        let filtered = match (self.options.cutoff_hz, self.filtered) {
            (Some(fc), Some(prev)) => {
                let a = -(-2.0 * std::f64::consts::PI * fc * dt).exp_m1();
                prev + (truth - prev) * a
            }
            _ => truth,
        };
        self.filtered = Some(filtered);
        if let Some(held) = self.held
            && time + 1e-12 < self.next_sample
        {
            return held;
        }
        let mut v = filtered + Vector6::from(self.options.bias);
        let [sf, st] = self.options.noise_std;
        for i in 0..6 {
            let s = if i < 3 { sf } else { st };
            if s > 0.0 {
                v[i] += s * normal(&mut self.rng);
            }
        }
        let mut saturated = false;
        for i in 0..6 {
            let lim = self.options.saturation[i / 3];
            if v[i].abs() > lim {
                v[i] = lim.copysign(v[i]);
                saturated = true;
            }
            let q = self.options.resolution[i / 3];
            if q > 0.0 {
                v[i] = (v[i] / q).round() * q;
            }
        }
        let f = r * v.fixed_rows::<3>(0);
        let t = r * v.fixed_rows::<3>(3);
        let reading = Reading {
            time,
            sensor: v,
            world: Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z),
            saturated,
        };
        if let Some(rate) = self.options.rate_hz {
            let period = 1.0 / rate;
            self.next_sample = if self.next_sample.is_finite() {
                self.next_sample + period
            } else {
                time + period
            };
        }
        self.held = Some(reading);
        reading
    }
}
