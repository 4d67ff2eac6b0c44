//! # forcetrack
//!
//! A robot contact simulator reproducing force-tracking impedance control with variable target
//! stiffness. This facade re-exports the workspace crates so that examples, integration tests
//! and downstream users depend on one package:
//!
//! - [`control`] (`forcetrack-control`): the physics-free controller, its exact
//!   discretization, the sampled-data stability check and the paper's 1-D reference model.
//! - [`sim`] (`forcetrack-sim`): URDF arms as Rapier multibodies, walls, contact, the F/T
//!   sensor, scenarios and the closed loop.
//! - [`report`]: a run's CSV, summary and paper-style figures, and the paper targets.
//! - [`ros`]: a run as an MCAP file of ROS 2 messages (`forcetrack run --mcap`).
//! - [`sweep`]: parameter sweeps over a scenario (grid and seeded random points, shards for
//!   a cluster, merging their outputs).
//! - [`mod@format`]: numbers as text for the tables and messages, and the markdown table.
//! - [`stream`]: a run streamed into its on-line metrics (the CLI, the sweeps, Python).
//! - [`prepare`]: the checks before a run of `forcetrack run`, shared with the Python
//!   bindings.

pub mod format;
pub mod prepare;
pub mod report;
pub mod ros;
pub mod stream;
pub mod sweep;

pub use forcetrack_control as control;
/// The wgpu view (cargo feature `render`, on by default).
#[cfg(feature = "render")]
pub use forcetrack_render as render;
pub use forcetrack_sim as sim;
