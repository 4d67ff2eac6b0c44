//! A pinhole camera: look-at view, perspective projection with wgpu's depth range 0..1.

use nalgebra::{Matrix4, Point3, Vector3};

/// A perspective camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Eye position \[m\].
    pub eye: Point3<f64>,
    /// Point looked at \[m\].
    pub target: Point3<f64>,
    /// Up direction.
    pub up: Vector3<f64>,
    /// Vertical field of view \[rad\].
    pub fov_y: f64,
    /// Near and far planes \[m\].
    pub near: f64,
    /// Far plane \[m\].
    pub far: f64,
}

/// Where the camera looks from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// The paper's side view: looking along the wall, across the motion (the profile of the
    /// wall and the tool's approach are seen edge-on).
    Side,
    /// A 3/4 view from the robot's side, above.
    ThreeQuarter,
}

impl Camera {
    /// A camera framing the region around `center` of size `extent` \[m\] from `view`, for a
    /// wall normal along x and motion along z (the paper's layout).
    pub fn framing(view: View, center: Point3<f64>, extent: f64) -> Self {
        let d = extent * 2.4;
        let eye = match view {
            View::Side => center + Vector3::new(0.0, -d, 0.0),
            View::ThreeQuarter => center + Vector3::new(-0.8 * d, -0.9 * d, 0.55 * d),
        };
        Self {
            eye,
            target: center,
            up: Vector3::z(),
            fov_y: 40f64.to_radians(),
            near: 0.02,
            far: 20.0,
        }
    }

    /// The view-projection matrix for an aspect ratio (width/height).
    pub fn view_projection(&self, aspect: f64) -> Matrix4<f64> {
        let view = Matrix4::look_at_rh(&self.eye, &self.target, &self.up);
        let f = 1.0 / (self.fov_y / 2.0).tan();
        let (n, fr) = (self.near, self.far);
        // Right-handed, depth in [0, 1] (wgpu), looking down −z in view space.
        #[rustfmt::skip]
        let proj = Matrix4::new(
            f / aspect, 0.0, 0.0, 0.0,
            0.0, f, 0.0, 0.0,
            0.0, 0.0, fr / (n - fr), n * fr / (n - fr),
            0.0, 0.0, -1.0, 0.0,
        );
        proj * view
    }

    /// The pixel (x right, y down, from the top-left corner) where `p` projects in a
    /// `width`×`height` image, and its depth in \[0, 1\]; `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>, width: u32, height: u32) -> Option<(f64, f64, f64)> {
        let m = self.view_projection(f64::from(width) / f64::from(height));
        let c = m * p.to_homogeneous();
        if c.w <= 0.0 {
            return None;
        }
        let (x, y, z) = (c.x / c.w, c.y / c.w, c.z / c.w);
        Some((
            (x + 1.0) / 2.0 * f64::from(width),
            (1.0 - y) / 2.0 * f64::from(height),
            z,
        ))
    }
}
