//! The six-axis force/torque sensor.
//!
//! It measures the wrench the environment exerts on everything beyond it (the tool), reduced
//! to the sensor origin, `F` and `τ = Σ (p_i − o) × F_i`, and reports it in sensor axes and in
//! world axes. Ideal by default (the paper's). Options, applied in this order to the
//! sensor-frame wrench each physics step:
//!
//! 1. a first-order low-pass of cut-off `f_c` (exact discretization, `a = 1 − e^{−2π·f_c·dt}`);
//! 2. a constant bias, plus the drift: per axis a first-order Gauss–Markov bias `β` of
//!    stationary standard deviation `σ` and correlation time `T`, advanced between readings
//!    `Δ` apart exactly (`β ← φ·β + σ·√(1 − φ²)·w`, `φ = e^{−Δ/T}`, `w` standard normal; the
//!    first value drawn from the stationary `N(0, σ²)`; autocorrelation `e^{−|lag|/T}`), and a
//!    linear drift `rate·t` (temperature-like), from their own seeded stream so that switching
//!    drift on leaves the white noise's draws unchanged;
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
    // Issue 21: the drift, the controller's payload compensation and its wrench frame.
    /// Stationary standard deviation of the Gauss–Markov bias of force and torque, per axis
    /// \[N, N·m\]. Default: 0, 0 (none).
    pub drift_std: [f64; 2],
    /// Correlation time `T` of the Gauss–Markov bias \[s\]. Default: +∞ (a random
    /// constant bias drawn once).
    pub drift_correlation_time: f64,
    /// Linear drift per axis, `[Fx, Fy, Fz, τx, τy, τz]` in sensor axes \[N/s, N·m/s\]:
    /// `rate·t` is added at the reading time `t`. Default: zeros.
    pub drift_rate: [f64; 6],
    /// What the controller subtracts from the reading ([`Compensation`]). Default: none.
    pub compensation: Compensation,
    /// Relative mis-statement of the compensated payload's mass: the controller subtracts
    /// `(1 + payload_error)` times its mass (and first moment). Default: 0.
    pub payload_error: f64,
    /// `compensation = "identified"` also subtracts the identified payload's inertial force
    /// `m̂·a_ĉ` (and its moment), `a_ĉ` from the encoders' motion (the joint velocities'
    /// difference over the step). Default: false (gravity and bias only).
    pub inertial_compensation: bool,
    /// The frame of the wrench the controller uses ([`WrenchFrame`]). Default: world.
    pub frame: WrenchFrame,
    /// Static poses of the payload identification (`compensation = "identified"`).
    /// Default: 10.
    pub identification_poses: usize,
    /// Readings averaged at each pose. Default: 200.
    pub identification_readings: usize,
    /// Latency `N` \[control periods\], 0 to [`MAX_LATENCY`]: the controller's tick k uses
    /// the reading taken at tick k−N (the runner's delay line; the log keeps the reading at
    /// its own time). Default: 0.
    pub latency: usize,
    /// The readings carry their time stamp and the controller pairs each with the encoders'
    /// ball centre of that time: with `latency`, the position the controller uses is delayed
    /// with the force (one measurement N periods old, as time-stamped readings give),
    /// instead of a delayed force beside a current position, which the wall observer reads as
    /// a wall moving (fig10_real_sensor at 1 period: 3.3 N against 0.97 N). Default: false.
    pub timestamped: bool,
}

/// What the controller subtracts from the sensor's reading before it uses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Compensation {
    /// Nothing: the reading as it is (today's behaviour).
    #[default]
    None,
    /// The true payload's gravity and inertial wrench (from the true motion) and the
    /// constant `bias`: what a perfect model would remove.
    Ideal,
    /// The payload identified by least squares from static poses before the task
    /// (`payload::identify`): its gravity wrench and the identified bias.
    Identified,
}

/// The frame of the wrench the controller uses (and the log's compensated and true
/// wrenches): the axes and the point the torque is taken about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WrenchFrame {
    /// Sensor axes, about the sensor origin.
    Sensor,
    /// Tool axes (the ball centre's frame), about the ball centre:
    /// `τ_tool = τ_sensor − (p_tool − o_sensor) × F`.
    Tool,
    /// World axes, about the sensor origin (today's).
    #[default]
    World,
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
            drift_std: [0.0; 2],
            drift_correlation_time: f64::INFINITY,
            drift_rate: [0.0; 6],
            compensation: Compensation::None,
            payload_error: 0.0,
            inertial_compensation: false,
            frame: WrenchFrame::World,
            identification_poses: 10,
            identification_readings: 200,
            latency: 0,
            timestamped: false,
        }
    }
}

impl SensorOptions {
    /// Validates every option, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("sensor.bias", self.bias),
            ("sensor.drift_rate", self.drift_rate),
        ] {
            if !v.iter().all(|b| b.is_finite()) {
                return Err(invalid(name, "must be finite"));
            }
        }
        for (name, v) in [
            ("sensor.noise_std", self.noise_std),
            ("sensor.resolution", self.resolution),
            ("sensor.drift_std", self.drift_std),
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
        if self.drift_correlation_time.is_nan() || self.drift_correlation_time <= 0.0 {
            return Err(invalid(
                "sensor.drift_correlation_time",
                "must be > 0 (+inf: a constant random bias)",
            ));
        }
        if !(self.payload_error.is_finite() && self.payload_error > -1.0) {
            return Err(invalid("sensor.payload_error", "must be finite and > -1"));
        }
        if self.identification_poses < 3 {
            return Err(invalid(
                "sensor.identification_poses",
                "must be >= 3 (three gravity directions make the payload identifiable)",
            ));
        }
        if self.identification_readings == 0 {
            return Err(invalid("sensor.identification_readings", "must be >= 1"));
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
    first_sample: f64,
    readings: u64,
    drift: Drift,
}

/// The Gauss–Markov bias's state: its value per axis, the time of its last reading, and its
/// own generator (seeded from the sensor's seed, a stream apart from the white noise's).
#[derive(Debug, Clone)]
struct Drift {
    rng: SplitMix64,
    value: Option<Vector6<f64>>,
    last: f64,
}

/// The drift stream's seed: the sensor's seed moved by a fixed odd constant.
const DRIFT_STREAM: u64 = 0xd1b5_4a32_d192_ed03;

impl Drift {
    /// The Gauss–Markov bias at reading time `time` (see the module's item 2).
    fn advance(&mut self, options: &SensorOptions, time: f64) -> Vector6<f64> {
        let [sf, st] = options.drift_std;
        let sigma = |i: usize| if i < 3 { sf } else { st };
        let value = match self.value {
            None => Vector6::from_fn(|i, _| sigma(i) * normal(&mut self.rng)),
            Some(prev) => {
                let phi = (-(time - self.last) / options.drift_correlation_time).exp();
                let gain = (1.0 - phi * phi).max(0.0).sqrt();
                Vector6::from_fn(|i, _| phi * prev[i] + sigma(i) * gain * normal(&mut self.rng))
            }
        };
        self.value = Some(value);
        self.last = time;
        value
    }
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
            first_sample: 0.0,
            readings: 0,
            drift: Drift {
                rng: SplitMix64::new(options.seed ^ DRIFT_STREAM),
                value: None,
                last: 0.0,
            },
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
        let v = self.read(time, &filtered);
        let f = r * v.0.fixed_rows::<3>(0);
        let t = r * v.0.fixed_rows::<3>(3);
        let reading = Reading {
            time,
            sensor: v.0,
            world: Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z),
            saturated: v.1,
        };
        if let Some(rate) = self.options.rate_hz {
            // The n-th next reading at `first + n/rate`, not a running sum of periods: the
            // sum's rounding (~1e-14 s after 8000 readings at 1 kHz, up to 1e-11 s) passed
            // the 1e-12 s tolerance and held a reading at the physics rate.
            if self.readings == 0 {
                self.first_sample = time;
            }
            self.readings += 1;
            self.next_sample = self.first_sample + self.readings as f64 / rate;
        }
        self.held = Some(reading);
        reading
    }

    /// One reading at `time` of the (filtered) sensor-frame wrench `w`: bias, drift, noise,
    /// saturation and quantization (items 2-5); whether it saturated.
    fn read(&mut self, time: f64, w: &Vector6<f64>) -> (Vector6<f64>, bool) {
        let mut v = w + Vector6::from(self.options.bias);
        if self.options.drift_std.iter().any(|&s| s != 0.0) {
            v += self.drift.advance(&self.options, time);
        }
        if self.options.drift_rate.iter().any(|&r| r != 0.0) {
            v += Vector6::from(self.options.drift_rate) * time;
        }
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
        (v, saturated)
    }

    /// A reading at `time` \[s\] of a constant sensor-frame wrench `w` (the sensor at rest:
    /// the low-pass settled, the reading rate not involved), advancing the noise and the drift
    /// as a reading does. The payload identification's readings.
    pub fn read_static(&mut self, time: f64, w: &Vector6<f64>) -> Vector6<f64> {
        self.read(time, w).0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Gauss–Markov bias sampled at `Δ = T/10` over `N = 10⁶` readings: its stationary
    /// standard deviation and its autocorrelation at the lag `T` (`e^{−1}`), each axis, within
    /// 5 standard errors of the estimates. For an AR(1) of coefficient `φ`:
    /// `sd(s)/σ ≈ ½·√(2/N·(1 + φ²)/(1 − φ²))` (0.22 %), and Bartlett's
    /// `var(r̂_k) ≈ [(1 + φ²)(1 − φ^{2k})/(1 − φ²) − 2k·φ^{2k}]/N` (sd 0.0024 at `k = 10`).
    /// The first value is drawn stationary, so no burn-in is needed.
    #[test]
    fn the_gauss_markov_bias_has_its_stated_std_and_correlation_time() {
        let (sigma_f, sigma_t, tau) = (0.1, 0.004, 30.0);
        let mut s = FtSensor::new(SensorOptions {
            drift_std: [sigma_f, sigma_t],
            drift_correlation_time: tau,
            seed: 7,
            ..SensorOptions::default()
        })
        .expect("valid");
        let (n, k) = (1_000_000usize, 10usize);
        let dt = tau / k as f64;
        let x: Vec<Vector6<f64>> = (0..n)
            .map(|i| s.read_static(i as f64 * dt, &Vector6::zeros()))
            .collect();
        let phi2 = (-2.0 * dt / tau).exp();
        let nf = n as f64;
        let sd_rel = 0.5 * (2.0 / nf * (1.0 + phi2) / (1.0 - phi2)).sqrt();
        let phi2k = phi2.powi(k as i32);
        let var_r = ((1.0 + phi2) * (1.0 - phi2k) / (1.0 - phi2) - 2.0 * k as f64 * phi2k) / nf;
        for axis in 0..6 {
            let sigma = if axis < 3 { sigma_f } else { sigma_t };
            let mean = x.iter().map(|v| v[axis]).sum::<f64>() / nf;
            let dev: Vec<f64> = x.iter().map(|v| v[axis] - mean).collect();
            let var = dev.iter().map(|d| d * d).sum::<f64>() / nf;
            let std = var.sqrt();
            assert!(
                (std / sigma - 1.0).abs() < 5.0 * sd_rel,
                "axis {axis}: std {std} against {sigma} (tolerance {})",
                5.0 * sd_rel
            );
            let r = dev.iter().zip(&dev[k..]).map(|(a, b)| a * b).sum::<f64>() / nf / var;
            assert!(
                (r - (-1.0f64).exp()).abs() < 5.0 * var_r.sqrt(),
                "axis {axis}: autocorrelation at T {r} (tolerance {})",
                5.0 * var_r.sqrt()
            );
        }
    }

    /// The linear drift adds `rate·t` exactly; switching the drift on leaves the white
    /// noise's draws unchanged (its own stream).
    #[test]
    fn linear_drift_adds_rate_times_t_and_drift_keeps_the_noise_stream() {
        let noisy = SensorOptions {
            noise_std: [0.05, 0.001],
            seed: 3,
            ..SensorOptions::default()
        };
        let rate = [0.01, -0.02, 0.03, 1e-3, 0.0, -1e-3];
        let mut a = FtSensor::new(noisy).expect("valid");
        let mut b = FtSensor::new(SensorOptions {
            drift_rate: rate,
            ..noisy
        })
        .expect("valid");
        let w = Vector6::new(1.0, 2.0, 3.0, 0.1, 0.2, 0.3);
        for i in 0..100 {
            let t = i as f64 * 0.01;
            let d = b.read_static(t, &w) - a.read_static(t, &w);
            for j in 0..6 {
                assert!((d[j] - rate[j] * t).abs() < 1e-12, "{d}");
            }
        }
    }

    /// A reading rate equal to the physics rate takes a fresh reading every step, through
    /// 10⁴ steps (a running sum of periods once fell 1e-12 s behind and held one).
    #[test]
    fn a_rate_at_the_physics_rate_reads_every_step() {
        let dt = 1e-3;
        let mut s = FtSensor::new(SensorOptions {
            rate_hz: Some(1.0 / dt),
            ..SensorOptions::default()
        })
        .expect("valid");
        for k in 0..10_000 {
            let t = k as f64 * dt;
            let r = s.measure(t, dt, &Vector6::zeros(), &Isometry3::identity());
            assert!(
                r.time.to_bits() == t.to_bits(),
                "step {k} held the reading of {}",
                r.time
            );
        }
    }

    #[test]
    fn bad_drift_options_are_named() {
        for (opts, key) in [
            (
                SensorOptions {
                    drift_std: [-1.0, 0.0],
                    ..SensorOptions::default()
                },
                "sensor.drift_std",
            ),
            (
                SensorOptions {
                    drift_correlation_time: 0.0,
                    ..SensorOptions::default()
                },
                "sensor.drift_correlation_time",
            ),
            (
                SensorOptions {
                    payload_error: -1.0,
                    ..SensorOptions::default()
                },
                "sensor.payload_error",
            ),
        ] {
            let e = opts.validate().expect_err("refused").to_string();
            assert!(e.contains(key), "{e}");
        }
    }
}
