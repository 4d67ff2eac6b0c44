//! Partial redraw: the part of a frame that can differ from the frame before.
//!
//! While the camera and the still objects (walls, ground grid) stay as they were, a pixel
//! outside the screen rectangles of the moving objects (the arm's links, the markers, the force
//! arrow) in this frame and in the frame before shows only still objects, as it did in the
//! frame before. The renderer clears and resolves only inside the union of those two
//! rectangles (scissored) and keeps the rest of the resolved frame (on GL the draw pass
//! resolves the whole frame, where outside the rectangle the samples are the frame before's). The draws themselves run
//! unscissored over the whole target, so that every sample inside the rectangle is computed as
//! in a frame drawn whole: on llvmpipe a scissor edge changes which samples a line or triangle
//! crossing it covers along that edge. The rectangle's outermost pixels (the margin) show still
//! objects only, in this frame and the one before, so they come out the same whether or not
//! the scissored clear and resolve reach them. Every frame is the same to the byte as one drawn
//! whole (tested in `tests/integration/render.rs`).

use nalgebra::{Matrix4, Point3};

/// Pixels added on each side of a projected box. The GPU transforms in f32 and this module in
/// f64 (they differ by far less than a pixel); a pixel is covered when one of its four MSAA
/// samples is, and those lie inside the pixel. Two pixels hold both with room to spare.
const MARGIN: f64 = 2.0;

/// A rectangle of pixels `x0..x1` × `y0..y1` (x right, y down from the top-left corner);
/// empty when `x0 >= x1` or `y0 >= y1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct Rect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl Rect {
    /// The whole `width`×`height` frame.
    pub(crate) fn full(width: u32, height: u32) -> Self {
        Rect {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.x0 >= self.x1 || self.y0 >= self.y1
    }

    /// The number of pixels inside.
    pub(crate) fn area(&self) -> u64 {
        if self.is_empty() {
            0
        } else {
            u64::from(self.x1 - self.x0) * u64::from(self.y1 - self.y0)
        }
    }

    /// The smallest rectangle holding both (an empty one adds nothing).
    pub(crate) fn union(self, other: Rect) -> Rect {
        match (self.is_empty(), other.is_empty()) {
            (true, _) => other,
            (_, true) => self,
            _ => Rect {
                x0: self.x0.min(other.x0),
                y0: self.y0.min(other.y0),
                x1: self.x1.max(other.x1),
                y1: self.y1.max(other.y1),
            },
        }
    }
}

/// The pixels of a `width`×`height` frame that a mesh with local bounds `lo..hi`, drawn with
/// `model` under `view_proj`, can cover (empty when it projects off the frame). `None` when a
/// corner of the box is not in front of the eye: its projection is then unbounded.
///
/// In front of the eye the perspective map takes the box to the convex hull of its projected
/// corners, and clipping at the near plane only takes away from it.
pub(crate) fn screen_rect(
    view_proj: &Matrix4<f64>,
    model: &Matrix4<f64>,
    lo: [f32; 3],
    hi: [f32; 3],
    width: u32,
    height: u32,
) -> Option<Rect> {
    let m = view_proj * model;
    let (mut min, mut max) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for k in 0..8 {
        let pick = |axis: usize| f64::from(if k & (1 << axis) == 0 { lo } else { hi }[axis]);
        let c = m * Point3::new(pick(0), pick(1), pick(2)).to_homogeneous();
        // NaN (a degenerate model matrix) counts as not in front.
        if c.w.is_nan() || c.w <= 1e-9 {
            return None;
        }
        let px = (c.x / c.w + 1.0) / 2.0 * f64::from(width);
        let py = (1.0 - c.y / c.w) / 2.0 * f64::from(height);
        min = [min[0].min(px), min[1].min(py)];
        max = [max[0].max(px), max[1].max(py)];
    }
    let clamp = |v: f64, end: u32| v.clamp(0.0, f64::from(end)) as u32;
    Some(Rect {
        x0: clamp((min[0] - MARGIN).floor(), width),
        y0: clamp((min[1] - MARGIN).floor(), height),
        x1: clamp((max[0] + MARGIN).ceil(), width),
        y1: clamp((max[1] + MARGIN).ceil(), height),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, View};
    use nalgebra::Vector3;

    fn camera() -> Camera {
        Camera::framing(View::ThreeQuarter, Point3::new(0.3, 0.0, 0.5), 0.6)
    }

    /// Every projected point of the box lies inside its rectangle, at least the margin in.
    #[test]
    fn the_rectangle_holds_every_projected_point_of_the_box() {
        let cam = camera();
        let (w, h) = (1280, 720);
        let vp = cam.view_projection(f64::from(w) / f64::from(h));
        let model = Matrix4::new_translation(&Vector3::new(0.3, 0.05, 0.6))
            * Matrix4::new_rotation(Vector3::new(0.3, -0.2, 0.9));
        let (lo, hi) = ([-0.05f32, -0.02, -0.1], [0.05f32, 0.02, 0.1]);
        let r = screen_rect(&vp, &model, lo, hi, w, h).expect("in front");
        assert!(!r.is_empty() && r.area() < u64::from(w * h) / 4, "{r:?}");
        for i in 0..=10 {
            for j in 0..=10 {
                for k in 0..=10 {
                    let t = |a: f32, b: f32, s: i32| f64::from(a + (b - a) * s as f32 / 10.0);
                    let p = model.transform_point(&Point3::new(
                        t(lo[0], hi[0], i),
                        t(lo[1], hi[1], j),
                        t(lo[2], hi[2], k),
                    ));
                    let (x, y, _) = cam.project(&p, w, h).expect("in front");
                    assert!(
                        x >= f64::from(r.x0) + 1.9 && x <= f64::from(r.x1) - 1.9,
                        "{x}"
                    );
                    assert!(
                        y >= f64::from(r.y0) + 1.9 && y <= f64::from(r.y1) - 1.9,
                        "{y}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_box_behind_the_eye_has_no_rectangle_and_one_off_screen_an_empty_one() {
        let cam = camera();
        let vp = cam.view_projection(16.0 / 9.0);
        let at = |p: Point3<f64>| Matrix4::new_translation(&p.coords);
        let (lo, hi) = ([-0.01f32; 3], [0.01f32; 3]);
        let behind = cam.eye + (cam.eye - cam.target);
        assert_eq!(screen_rect(&vp, &at(behind), lo, hi, 160, 90), None);
        // Far to the side of the view, in front of the eye.
        let side = (cam.target - cam.eye).cross(&Vector3::z()).normalize();
        let off = cam.target + side * 50.0;
        let r = screen_rect(&vp, &at(off), lo, hi, 160, 90).expect("in front");
        assert!(r.is_empty() && r.area() == 0, "{r:?}");
    }

    #[test]
    fn union_and_area() {
        let a = Rect {
            x0: 1,
            y0: 2,
            x1: 5,
            y1: 4,
        };
        let b = Rect {
            x0: 3,
            y0: 0,
            x1: 9,
            y1: 3,
        };
        assert_eq!(a.area(), 8);
        assert_eq!(
            a.union(b),
            Rect {
                x0: 1,
                y0: 0,
                x1: 9,
                y1: 4
            }
        );
        assert_eq!(a.union(Rect::default()), a);
        assert_eq!(Rect::default().union(b), b);
        assert_eq!(Rect::full(4, 3).area(), 12);
    }
}
