//! The bundled arm.
//!
//! `srs7`: a 7-DoF S-R-S arm after the paper's test robot (§4, Fig. 4), 13.5 kg, 0.86 m from
//! the shoulder centre to the flange, a six-axis F/T sensor on the flange and a 100 mm tool
//! with a 10 mm ball tip. The file, `assets/robots/srs7.urdf`, documents what was taken from
//! the paper and what was chosen; it is compiled in, so no path is needed.

use std::path::Path;

use nalgebra::Isometry3;

use crate::error::Result;
use crate::model::{BodyFrame, RobotModel};
use crate::urdf::{LoaderOptions, load_str};

/// The URDF text of the bundled arm.
pub const SRS7_URDF: &str = include_str!("../../../assets/robots/srs7.urdf");

/// Name of the bundled arm's F/T sensor frame.
pub const SRS7_SENSOR_FRAME: &str = "ft_sensor";
/// Name of the bundled arm's tool-tip frame (the ball centre).
pub const SRS7_TOOL_FRAME: &str = "tool_tip";
/// Ball-tip radius of the bundled tool \[m\].
pub const SRS7_TIP_RADIUS: f64 = 0.01;

/// Loads the bundled arm with `options` (its base pose, for instance).
pub fn srs7(options: &LoaderOptions) -> Result<RobotModel> {
    load_str(SRS7_URDF, Path::new("assets/robots/srs7.urdf"), options)
}

/// The bundled arm's tool-tip frame on `model` (loaded by [`srs7`]).
pub fn srs7_tool(model: &RobotModel) -> Option<BodyFrame> {
    model.body_frame(SRS7_TOOL_FRAME, Isometry3::identity())
}
