//! Conversions between the model's nalgebra types and Rapier's glam-based math types.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::math::{Pose, Rotation, Vector};

/// nalgebra vector → Rapier vector.
pub fn to_vec(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// Rapier vector → nalgebra vector.
pub fn from_vec(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// nalgebra unit quaternion → Rapier rotation.
pub fn to_rot(q: &UnitQuaternion<f64>) -> Rotation {
    Rotation::from_xyzw(q.i, q.j, q.k, q.w)
}

/// Rapier rotation → nalgebra unit quaternion.
pub fn from_rot(r: Rotation) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(Quaternion::new(r.w, r.x, r.y, r.z))
}

/// nalgebra isometry → Rapier pose.
pub fn to_pose(p: &Isometry3<f64>) -> Pose {
    Pose::from_parts(to_vec(&p.translation.vector), to_rot(&p.rotation))
}

/// Rapier pose → nalgebra isometry.
pub fn from_pose(p: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(from_vec(p.translation)),
        from_rot(p.rotation),
    )
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact: the conversions copy components
mod tests {
    use super::*;

    #[test]
    fn poses_round_trip_between_nalgebra_and_rapier() {
        let p = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        );
        let back = from_pose(&to_pose(&p));
        assert!((back.translation.vector - p.translation.vector).norm() == 0.0);
        assert!(back.rotation.angle_to(&p.rotation) < 1e-15);
        let v = Vector3::new(1.5, -2.5, 3.5);
        assert_eq!(from_vec(to_vec(&v)), v);
    }
}
