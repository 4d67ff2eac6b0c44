//! # forcetrack-control
//!
//! Physics-free force-tracking impedance control with variable target stiffness, after
//! "Force Tracking Impedance Control with Variable Target Stiffness" (the paper; eqs. below
//! are its numbering).
//!
//! Per translational axis, the position-based impedance controller turns the measured contact
//! force `f` into a trajectory modification `x_dc = x_d − x_c`,
//!
//! ```text
//!   m·ẍ_dc + b·ẋ_dc + k(t)·x_dc = f,   k(t)·x_dc = k0·(k_f·e_f + k_v·ė_f),   e_f = f_d − f
//! ```
//!
//! and an inner position loop tracks the compliant trajectory `x_c`. Units are SI throughout
//! (m, s, kg, N, N/m, N·s/m).
//!
//! - [`impedance`]: the target impedance `(m, b, k)` and its exact discretization.
//! - [`law`]: the variable-stiffness law, its realizations (literal; equivalent damping) and
//!   closed-form predictions (`e_ss = f_d/(1 + k0·k_f)`, time constants, slope lag).
//! - [`signal`]: what every law reads at a tick and what it outputs.
//! - [`controller`]: the per-axis controller, a pure `update(&measurement, dt) → command`.
//! - [`stability`]: the sampled-data closed-loop map and its spectral radius, scans over the
//!   environment stiffness.
//! - [`sampled`]: a 1-D sampled-data simulation with the real controller.
//! - [`mod@reference`]: the paper's 1-D continuous-time model, integrated exactly.
//! - [`paper`]: the paper's seven simulations on that model, with their claims.
//! - [`surface`]: the surface frame: the normal estimated from the force and the tool's motion, paths on the surface.
//! - [`stiffness`]: the environment stiffness in time `k_e(t)`, shared with the simulation.
//! - [`expm`]: the matrix exponential behind every exact discretization.
//!
//! Nothing here knows about rigid bodies, contact detection or time: the caller owns the clock.
//!
//! # Example
//!
//! The paper's force axis (equivalent-damping realization) pressing on a wall of 1e4 N/m
//! with an ideal inner loop settles at the steady error of eq. (13):
//!
//! ```
//! use forcetrack_control::{AxisConfig, AxisController, AxisMeasurement};
//!
//! let mut axis = AxisController::new(AxisConfig::paper_force_tracking())?;
//! let (x_d, x_e, k_e): (f64, f64, f64) = (0.42, 0.40, 1e4);
//! let mut x = x_e; // just touching
//! for _ in 0..2000 {
//!     let f = k_e * (x - x_e).max(0.0);
//!     let m = AxisMeasurement { force: f, desired_force: 50.0, ..Default::default() };
//!     let cmd = axis.update(&m, 2e-3)?;
//!     x = x_d - cmd.offset; // ideal inner loop: the tool reaches x_c by the next tick
//! }
//! let error = 50.0 - k_e * (x - x_e);
//! assert!((error - 50.0 / (1.0 + 1e3 * 1e3)).abs() < 1e-9);
//! # Ok::<(), forcetrack_control::ControlError>(())
//! ```

pub mod controller;
pub mod error;
pub mod expm;
pub mod impedance;
pub mod law;
pub mod observer;
pub mod paper;
pub mod peers;
pub mod reference;
pub mod sampled;
pub mod signal;
pub mod stability;
pub mod stiffness;
pub mod surface;

/// The linear-algebra crate of the public API (`ClosedLoop::matrix`, `expm`).
pub use nalgebra;

pub use controller::{AxisConfig, AxisController, AxisMode, ImpedanceController, Law};
pub use error::{ControlError, Result};
pub use impedance::{SecondOrderFilter, TargetImpedance};
pub use law::{ForceTrackingGains, Realization};
pub use signal::{AxisCommand, AxisMeasurement};
pub use stability::{InnerLoopModel, LoopModel, OperatingPoint, StabilityReport, StiffnessScan};
pub use stiffness::{StiffnessChange, StiffnessProfile};
