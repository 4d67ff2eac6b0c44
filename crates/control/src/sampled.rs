//! A sampled-data 1-D simulation of the force loop with the real controller.
//!
//! The same loop as [`crate::stability`], but nonlinear where reality is: the wall is
//! unilateral, `f = k_e·max(x − x_e, 0)`, and the controller is the actual
//! [`AxisController`] (so the literal realization's first-tick difference, the low-pass and
//! every saturation of reality that the linear analysis leaves out are in). Use it to see what
//! the stability verdict means in time, and to check that verdict.

use serde::Serialize;

use crate::controller::AxisController;
use crate::error::{Result, finite, positive};
use crate::signal::AxisMeasurement;
use crate::stability::{InnerLoopPlant, LoopModel, MAX_LATENCY};

/// A 1-D sampled run: a linear unilateral wall, constant set points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampledLoop {
    /// Controller, period, delay and inner loop.
    pub model: LoopModel,
    /// Wall stiffness `k_e` \[N/m\].
    pub wall_stiffness: f64,
    /// Wall position `x_e` \[m\].
    pub wall_position: f64,
    /// Desired position `x_d` \[m\].
    pub desired_position: f64,
    /// Desired force `f_d` \[N\].
    pub desired_force: f64,
    /// Initial tool position \[m\] (at rest); the paper starts just touching, `x = x_e`.
    pub initial_position: f64,
}

impl SampledLoop {
    /// The paper's set-up on `model`: `x_e = 0.4 m`, `x_d = 0.42 m`, `f_d = 50 N`,
    /// `k_e = 1e4 N/m`, starting just touching.
    pub fn paper(model: LoopModel) -> Self {
        Self {
            model,
            wall_stiffness: 1e4,
            wall_position: 0.4,
            desired_position: 0.42,
            desired_force: crate::paper::DESIRED_FORCE,
            initial_position: 0.4,
        }
    }
}

/// One control tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SampledTick {
    /// Time of the tick \[s\].
    pub t: f64,
    /// Tool position at the tick \[m\].
    pub position: f64,
    /// Contact force at the tick \[N\].
    pub force: f64,
    /// Force the controller used (delayed or not) \[N\].
    pub measured_force: f64,
    /// Compliant target computed at the tick \[m\] (it drives the inner loop
    /// [`LoopModel::command_latency`] ticks later).
    pub target: f64,
    /// Adapted stiffness, when defined \[N/m\].
    pub stiffness: Option<f64>,
}

/// A finished run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SampledTrace {
    /// Every tick up to the end or to the divergence.
    pub ticks: Vec<SampledTick>,
    /// Time \[s\] at which the state became non-finite or beyond 1e6 m, if it did.
    pub diverged_at: Option<f64>,
}

impl SampledTrace {
    /// Largest `|f_d − f|` over ticks with `t ≥ from` (infinite if the run diverged).
    pub fn max_error_after(&self, desired_force: f64, from: f64) -> f64 {
        if self.diverged_at.is_some() {
            return f64::INFINITY;
        }
        self.ticks
            .iter()
            .filter(|k| k.t >= from)
            .map(|k| (desired_force - k.force).abs())
            .fold(0.0, f64::max)
    }
}

impl SampledLoop {
    /// Runs `duration` seconds of control ticks.
    pub fn simulate(&self, duration: f64) -> Result<SampledTrace> {
        self.model.validate()?;
        positive("ke", self.wall_stiffness)?;
        finite("x_e", self.wall_position)?;
        finite("x_d", self.desired_position)?;
        finite("desired_force", self.desired_force)?;
        positive("duration", duration)?;
        let t_ctrl = self.model.period;
        let mut controller = AxisController::new(self.model.axis)?;
        let mut plant = InnerLoopPlant::new(self.model.inner_loop, t_ctrl, self.initial_position)?;
        let ticks_n = (duration / t_ctrl).round() as usize;
        let mut ticks = Vec::with_capacity(ticks_n);
        // The delay lines: the readings of the last N ticks (the first reading repeated until
        // there are N) and the commands of the last M (the tool held where it starts).
        let mut readings = std::collections::VecDeque::with_capacity(MAX_LATENCY + 2);
        let mut commands = std::collections::VecDeque::from(vec![
            self.initial_position;
            self.model.command_latency
        ]);
        let force_at = |x: f64| self.wall_stiffness * (x - self.wall_position).max(0.0);
        for i in 0..ticks_n {
            let t = i as f64 * t_ctrl;
            let x = plant.position();
            let force = force_at(x);
            let latency = self.model.total_sensor_latency();
            if readings.is_empty() {
                readings.extend(std::iter::repeat_n(force, latency));
            }
            readings.push_back(force);
            let measured_force = readings.pop_front().unwrap_or(force);
            let command = controller.update(
                &AxisMeasurement {
                    force: measured_force,
                    desired_force: self.desired_force,
                    desired_position: self.desired_position,
                    position: x,
                    ..AxisMeasurement::default()
                },
                t_ctrl,
            );
            let diverged = |v: f64| !v.is_finite() || v.abs() > 1e6;
            let command = match command {
                Ok(c) if !diverged(c.offset) => c,
                _ => {
                    return Ok(SampledTrace {
                        ticks,
                        diverged_at: Some(t),
                    });
                }
            };
            let target = self.desired_position - command.offset;
            ticks.push(SampledTick {
                t,
                position: x,
                force,
                measured_force,
                target,
                stiffness: command.stiffness,
            });
            commands.push_back(target);
            plant.step(commands.pop_front().unwrap_or(target));
            if diverged(plant.position()) {
                return Ok(SampledTrace {
                    ticks,
                    diverged_at: Some(t + t_ctrl),
                });
            }
        }
        Ok(SampledTrace {
            ticks,
            diverged_at: None,
        })
    }
}
