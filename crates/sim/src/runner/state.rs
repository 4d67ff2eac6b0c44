//! The loop's state: what the last step computed at its observation time, kept apart from
//! the log row (the log stage writes the [`Row`](super::Row) from it), and read by
//! [`Stepper`](super::Stepper)'s accessors.

use nalgebra::Vector3;

pub use super::log::SurfaceColumns;

/// What the last step observed and commanded at its time `t`, on the task axes (x along
/// `into_wall`, y along the motion, z across). Before the first step: the initial pose at
/// `t = 0`, no force, the offsets at rest.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopState {
    /// The observation time \[s\].
    pub t: f64,
    /// Desired tip position `X_d(t)` \[m\].
    pub desired: [f64; 3],
    /// Compliant tip target `X_c(t)` \[m\].
    pub compliant: [f64; 3],
    /// Actual tip position (the ball's surface point along x) \[m\].
    pub actual: [f64; 3],
    /// The sensed force along each task axis, `f_i = −F·e_i` \[N\] (compressive positive on
    /// the constrained axis; the held reading on a bad one).
    pub forces: [f64; 3],
    /// `e_f = f_d − f_x` \[N\].
    pub force_error: f64,
    /// Adapted target stiffness `k(t)` \[N/m\], where defined.
    pub stiffness: Option<f64>,
    /// The offsets `x_dc` in force (the held command) \[m\].
    pub offset: [f64; 3],
    /// Penetration depth \[m\].
    pub depth: f64,
    /// Environment stiffness `k_e(t)` \[N/m\].
    pub wall_stiffness: f64,
    /// The true contact force on the tool \[N, world\].
    pub contact_force: Vector3<f64>,
    /// Joint positions \[rad\].
    pub q: Vec<f64>,
    /// The surface-frame columns: the sensed wrench, the normal and tangential force, the
    /// contact geometry and the estimate (logged for every frame).
    pub surface: SurfaceColumns,
}
