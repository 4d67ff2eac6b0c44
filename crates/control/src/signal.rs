//! The signals of one axis at a control tick, shared by every law: what a law reads
//! ([`AxisMeasurement`]) and what it outputs ([`AxisCommand`]).
//!
//! Sign conventions, per axis: the axis points *into* the environment; `f > 0` is the
//! compressive contact force the environment exerts back on the tool, measured along the axis;
//! `x_dc = x_d − x_c` is the trajectory modification, and the inner loop tracks the compliant
//! target `x_c = x_d − x_dc`.

use serde::{Deserialize, Serialize};

use crate::error::{Result, finite, positive};

/// What the controller reads at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AxisMeasurement {
    /// Measured contact force along the axis \[N\] (compressive positive).
    pub force: f64,
    /// Desired force `f_d` at this tick \[N\]; ignored by
    /// [`AxisMode::Impedance`](crate::AxisMode::Impedance).
    pub desired_force: f64,
    /// Desired position `x_d` along the axis at this tick \[m\]. Read only by laws that
    /// set their own reference (the peers of [`crate::peers`]); 0 where unused.
    pub desired_position: f64,
    /// Measured tool position `x` along the axis \[m\]: joint encoders through forward
    /// kinematics, a signal every robot has. Read by the wall-stiffness estimate of
    /// [`Realization::WallVelocityFeedForward`](crate::Realization::WallVelocityFeedForward)
    /// and by the Seraji-Colbaugh peer; 0 where unused.
    pub position: f64,
    /// `F_t·v_t` \[W\]: the contact force on the tool across the axis (the sensed wrench's
    /// tangential part) dotted with the tool's (commanded) velocity across the axis. On a
    /// frictionless wall the force is along the surface normal, so `F_t·v_t / f` is the rate at
    /// which the surface moves along the axis under a sliding tool (see
    /// [`Realization::WallVelocityFeedForward`](crate::Realization::WallVelocityFeedForward)).
    /// 0 where unused.
    pub tangential_power: f64,
    /// `|v_t|` \[m/s\]: the tool's speed across the axis. 0 where unused.
    pub tangential_speed: f64,
    /// `|F_t|` \[N\]: the magnitude of the contact force on the tool across the axis. 0 where
    /// unused.
    pub tangential_force: f64,
}

impl AxisMeasurement {
    /// `(force, desired_force, desired_position)`, each checked finite, after checking that
    /// the period `dt` is finite and positive: what a law that sets its own reference reads.
    pub fn checked_reference_inputs(&self, dt: f64) -> Result<(f64, f64, f64)> {
        positive("period", dt)?;
        Ok((
            finite("force", self.force)?,
            finite("desired_force", self.desired_force)?,
            finite("desired_position", self.desired_position)?,
        ))
    }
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
    /// force-tracking axes, `None` where `|x_dc| <`
    /// [`MIN_OFFSET_FOR_STIFFNESS`](crate::law::MIN_OFFSET_FOR_STIFFNESS).
    pub stiffness: Option<f64>,
}
