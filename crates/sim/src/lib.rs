//! # forcetrack-sim
//!
//! The physical side of forcetrack: robot arms built from URDF as Rapier (f64) multibodies
//! with motor-driven joints, their kinematics, and the inner position loop that makes the
//! tool follow the compliant pose the controller commands.
//!
//! - [`urdf`]: URDF → [`RobotModel`] (urdf-rs; fixed joints merged, mimic joints coupled,
//!   meshes resolved through `package://` search paths), with errors naming file, line and
//!   element.
//! - [`model`]: the immutable model and its kinematics: forward kinematics, 6×n Jacobians,
//!   mass matrix, gravity torque, manipulability.
//! - [`arm`]: [`ArmSim`], the Rapier world: position motors, gravity compensation, stepping.
//! - [`ik`]: damped-least-squares inverse kinematics and the inner position loop.
//! - [`robots`]: the bundled arm.
//!
//! Units are SI, the world frame is z-up.

pub mod arm;
pub mod bvh;
pub mod contact;
pub mod convert;
pub mod edit;
pub mod error;
pub mod facets;
pub mod faults;
pub mod ik;
pub mod mesh;
pub mod metrics;
pub mod model;
pub mod payload;
pub mod rng;
pub mod robots;
pub mod runner;
pub mod scenario;
pub mod sensor;
pub mod surface;
pub mod task;
pub mod urdf;
pub mod wall;

pub use arm::{ArmOptions, ArmSim, Coriolis, MotorSolver};
pub use error::{Result, SimError};
pub use model::{BodyFrame, RobotModel};
pub use urdf::LoaderOptions;

/// The linear-algebra crate of the public API.
pub use nalgebra;

#[cfg(test)]
mod curved_tests;
/// The physics engine (f64 build), for users who add their own bodies to the world.
pub use rapier3d_f64;
