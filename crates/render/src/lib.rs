//! # forcetrack-render
//!
//! Offscreen rendering of forcetrack runs with wgpu (Vulkan or GL; Mesa's lavapipe and
//! llvmpipe work headless, no display server): lit, shaded geometry with a depth buffer and
//! 4× MSAA, a ground grid, a side or 3/4 camera, and overlays that make the physics readable —
//! the contact force as an arrow scaled by its magnitude and coloured by the force error,
//! markers at the desired (grey), compliant (blue) and actual (red) tool positions, and a text
//! panel with a live plot of f, f_d and k(t). Frames go to PNG files or, through ffmpeg, to an
//! H.264 MP4.
//!
//! The renderer draws a [`Scene`] (meshes attached to bodies) at a [`Snapshot`] (body poses and
//! the controller's state): plain data, no Rapier types.

pub mod camera;
mod error;
pub mod mesh;
pub mod overlay;
mod passes;
pub mod readback;
mod region;
pub mod renderer;
pub mod scene;
pub mod video;

pub use camera::{Camera, View};
pub use readback::Pixels;
pub use renderer::{RenderError, Renderer, StageTimes};
pub use scene::{Scene, Snapshot};
