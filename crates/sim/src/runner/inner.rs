//! The inner-loop stage: the compliant tip target `X_c(t+dt)` from the desired trajectory
//! and the held offsets, the ball centre one radius behind it with the orientation held,
//! one IK step to the joint motor targets, set on the arm's motors.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::arm::ArmSim;
use crate::error::Result;
use crate::ik::{InnerLoop, MotorTargets};
use crate::model::RobotModel;

/// The compliant tip target `X_c = X_d − Σ x_dc,i·e_i` \[m, world\] of the desired tip
/// position `desired` \[m, world\] and the offsets `offsets` \[m\] on the task axes `axes`.
pub fn compliant(
    desired: Vector3<f64>,
    axes: &[Vector3<f64>; 3],
    offsets: [f64; 3],
) -> Vector3<f64> {
    let [ex, ey, ez] = *axes;
    desired - ex * offsets[0] - ey * offsets[1] - ez * offsets[2]
}

/// What the inner loop tracks over one physics step.
#[derive(Debug, Clone, Copy)]
pub struct InnerTarget {
    /// The compliant tip target at the step's end `X_c(t+dt)` \[m, world\].
    pub tip: Vector3<f64>,
    /// The constrained axis `e_x` (unit, world): the ball centre is one radius behind the
    /// tip along it.
    pub into_wall: Vector3<f64>,
    /// The ball's radius \[m\].
    pub radius: f64,
    /// The tool orientation held \[world\].
    pub orientation: UnitQuaternion<f64>,
}

/// One inner-loop step of length `dt` \[s\] towards `target`: the IK's motor targets, set on
/// `arm`'s motors and returned (held until the next step). Fails where the arm refuses them.
pub fn inner_loop<'a>(
    inner: &'a mut InnerLoop,
    model: &RobotModel,
    arm: &mut ArmSim,
    target: &InnerTarget,
    dt: f64,
) -> Result<&'a MotorTargets> {
    let pose = Isometry3::from_parts(
        Translation3::from(target.tip - target.into_wall * target.radius),
        target.orientation,
    );
    let cmd = inner.update(model, &pose, dt);
    arm.set_targets(&cmd.positions, &cmd.velocities)?;
    Ok(cmd)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_compliant_target_is_the_desired_less_the_offsets_along_the_axes() {
        let axes = [-Vector3::z(), Vector3::x(), Vector3::y()];
        let xc = compliant(Vector3::new(1.0, 2.0, 3.0), &axes, [0.1, 0.2, 0.3]);
        assert!((xc - Vector3::new(0.8, 1.7, 3.1)).norm() < 1e-15);
    }
}
