//! Analytic curved wall surfaces: cylinders (convex or concave), spherical caps and sinusoidal
//! waves, with their exact nearest points, ray casts, curvatures and tessellations.
//!
//! Every surface is a bounded *patch* of an unbounded smooth surface. [`Surface::nearest`]
//! returns the nearest point of the unbounded surface in closed form (cylinder, sphere) or by
//! a safeguarded Newton iteration on the 1-D height profile (wave), the exact unit normal there
//! (pointing to the free side, toward the robot), the signed distance (negative behind the
//! surface), and whether that point lies on the patch. The contact ([`crate::contact`]) uses
//! it where it does, and the tessellated mesh near the patch's rim, where the nearest point of
//! the patch is on its boundary.
//!
//! The values are already validated (units, signs) by [`crate::wall`], which builds them from
//! the wall file.

use std::f64::consts::{PI, TAU};

use nalgebra::{Point3, Unit, Vector3};

use crate::mesh::TriangleMesh;

/// A cylinder patch: the points at `radius` from the axis, within `length` along it (centred
/// on `axis_point`), over the arc from `start` turning counter-clockwise about `axis` by
/// `sweep`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cylinder {
    /// A point of the axis, the middle of the patch along it \[m\].
    pub axis_point: Point3<f64>,
    /// Unit axis direction.
    pub axis: Unit<Vector3<f64>>,
    /// Radius \[m\].
    pub radius: f64,
    /// Extent along the axis \[m\].
    pub length: f64,
    /// Unit direction, perpendicular to the axis, from the axis to where the arc begins.
    pub start: Unit<Vector3<f64>>,
    /// Angular extent \[rad\], in (0, 2π], counter-clockwise about `axis` from `start`.
    pub sweep: f64,
    /// The free side is inside (a pipe's inner wall, concave); else outside (convex).
    pub inside: bool,
}

/// A spherical cap: the points at `radius` from `center` within `half_angle` of `axis`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphereCap {
    /// Centre \[m\].
    pub center: Point3<f64>,
    /// Radius \[m\].
    pub radius: f64,
    /// Unit direction from the centre to the middle of the cap (toward the robot for a
    /// convex dome).
    pub axis: Unit<Vector3<f64>>,
    /// Half-angle of the cap \[rad\], in (0, π].
    pub half_angle: f64,
    /// The free side is inside (a bowl, concave); else outside (a dome, convex).
    pub inside: bool,
}

/// A sinusoidal wave on a rectangle of a plane: the surface
/// `x(a, w) = point + a·along + w·across + h(u)·normal`, `h(u) = amplitude·sin(2π·u/wavelength
/// + phase)`, `u` the coordinate along `direction` (in the plane) from `point`, over
/// `|a| ≤ length/2`, `|w| ≤ width/2` (`across = along × normal`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wave {
    /// The middle of the rectangle, at height 0 \[m\].
    pub point: Point3<f64>,
    /// Unit normal of the plane, out of the wall.
    pub normal: Unit<Vector3<f64>>,
    /// Unit direction in the plane along which `length` is measured.
    pub along: Unit<Vector3<f64>>,
    /// Extent along `along` \[m\].
    pub length: f64,
    /// Extent across \[m\].
    pub width: f64,
    /// Amplitude \[m\] (≥ 0).
    pub amplitude: f64,
    /// Wavelength \[m\].
    pub wavelength: f64,
    /// Phase \[rad\].
    pub phase: f64,
    /// Unit direction in the plane along which the height varies.
    pub direction: Unit<Vector3<f64>>,
}

/// An analytic wall surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Surface {
    /// A cylinder patch.
    Cylinder(Cylinder),
    /// A spherical cap.
    Sphere(SphereCap),
    /// A sinusoidal wave.
    Wave(Wave),
}

/// The nearest point of a surface to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    /// The nearest point of the unbounded surface \[m\].
    pub point: Point3<f64>,
    /// The unit surface normal there, toward the free side.
    pub normal: Unit<Vector3<f64>>,
    /// Signed distance from the query point \[m\]: positive on the free side.
    pub signed_distance: f64,
    /// Whether `point` lies on the patch (else the patch's nearest point is on its rim).
    pub on_patch: bool,
}

/// Slack of the patch tests (angles \[rad\] and lengths \[m\]): a point on the rim counts as on.
const RIM: f64 = 1e-12;

/// Any unit vector perpendicular to `a`.
fn perpendicular(a: &Unit<Vector3<f64>>) -> Unit<Vector3<f64>> {
    let helper = if a.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    Unit::new_normalize(a.cross(&helper))
}

/// Angular step whose chord stays within `chord_error` of a circle of `radius` \[rad\], at most
/// π/4.
fn angular_step(radius: f64, chord_error: f64) -> f64 {
    let c = (1.0 - chord_error / radius).clamp(-1.0, 1.0);
    (2.0 * c.acos()).clamp(1e-6, PI / 4.0)
}

/// The smaller root in `[0, max]` of `a·s² + b·s + c` (both roots tried, the first accepted by
/// `keep`).
fn first_root(a: f64, b: f64, c: f64, max: f64, keep: impl Fn(f64) -> bool) -> Option<f64> {
    if a <= 1e-300 {
        return None;
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return None;
    }
    // The numerically stable pair (no cancellation).
    let q = -0.5 * (b + b.signum() * disc.sqrt());
    let (mut s1, mut s2) = (q / a, if q != 0.0 { c / q } else { -b / a });
    if s1 > s2 {
        std::mem::swap(&mut s1, &mut s2);
    }
    [s1, s2]
        .into_iter()
        .find(|&s| (0.0..=max).contains(&s) && keep(s))
}

impl Cylinder {
    /// The arc angle of the radial direction `dir` from `start` \[rad\], in [0, 2π).
    fn angle(&self, dir: &Vector3<f64>) -> f64 {
        let side = self.axis.cross(&self.start);
        dir.dot(&side).atan2(dir.dot(&self.start)).rem_euclid(TAU)
    }

    fn on_patch(&self, t: f64, dir: &Vector3<f64>) -> bool {
        t.abs() <= self.length / 2.0 + RIM
            && (self.sweep >= TAU - RIM || self.angle(dir) <= self.sweep + RIM)
    }

    /// The radial direction at arc angle `theta` from `start`.
    fn radial(&self, theta: f64) -> Vector3<f64> {
        let side = self.axis.cross(&self.start);
        self.start.into_inner() * theta.cos() + side * theta.sin()
    }

    fn nearest(&self, c: &Point3<f64>) -> Nearest {
        let q = c - self.axis_point;
        let t = q.dot(&self.axis);
        let radial = q - self.axis.into_inner() * t;
        let rho = radial.norm();
        // On the axis every direction is nearest: take the middle of the arc.
        let dir = if rho > 1e-300 {
            radial / rho
        } else {
            self.radial(self.sweep / 2.0)
        };
        let point = self.axis_point + self.axis.into_inner() * t + dir * self.radius;
        let (normal, signed_distance) = if self.inside {
            (-dir, self.radius - rho)
        } else {
            (dir, rho - self.radius)
        };
        Nearest {
            point,
            normal: Unit::new_unchecked(normal),
            signed_distance,
            on_patch: self.on_patch(t, &dir),
        }
    }

    fn cast_ray(&self, o: &Point3<f64>, d: &Vector3<f64>, max: f64) -> Option<f64> {
        let e = self.axis.into_inner();
        let q = o - self.axis_point;
        let qp = q - e * q.dot(&e);
        let dp = d - e * d.dot(&e);
        first_root(
            dp.norm_squared(),
            2.0 * qp.dot(&dp),
            qp.norm_squared() - self.radius * self.radius,
            max,
            |s| {
                let p = q + d * s;
                let t = p.dot(&e);
                let radial = p - e * t;
                self.on_patch(t, &(radial / radial.norm()))
            },
        )
    }

    fn tessellate(&self, chord_error: f64) -> TriangleMesh {
        let full = self.sweep >= TAU - RIM;
        let n = ((self.sweep / angular_step(self.radius, chord_error)).ceil() as usize)
            .max(if full { 3 } else { 1 });
        let columns = if full { n } else { n + 1 };
        let e = self.axis.into_inner();
        let mut vertices = Vec::with_capacity(2 * columns);
        for i in 0..columns {
            let r = self.radial(self.sweep * i as f64 / n as f64) * self.radius;
            for s in [-0.5, 0.5] {
                vertices.push(self.axis_point + r + e * (s * self.length));
            }
        }
        let mut triangles = Vec::with_capacity(2 * n);
        for i in 0..n {
            let (a, b) = (2 * i as u32, 2 * i as u32 + 1);
            let j = ((i + 1) % columns) as u32;
            let (c, d) = (2 * j, 2 * j + 1);
            triangles.push([a, c, b]);
            triangles.push([b, c, d]);
        }
        let surface = Surface::Cylinder(*self);
        orient(&surface, &vertices, &mut triangles);
        (vertices, triangles)
    }
}

impl SphereCap {
    fn on_patch(&self, dir: &Vector3<f64>) -> bool {
        self.half_angle >= PI - RIM
            || dir.dot(&self.axis).clamp(-1.0, 1.0).acos() <= self.half_angle + RIM
    }

    fn nearest(&self, c: &Point3<f64>) -> Nearest {
        let q = c - self.center;
        let rho = q.norm();
        let dir = if rho > 1e-300 {
            q / rho
        } else {
            self.axis.into_inner()
        };
        let (normal, signed_distance) = if self.inside {
            (-dir, self.radius - rho)
        } else {
            (dir, rho - self.radius)
        };
        Nearest {
            point: self.center + dir * self.radius,
            normal: Unit::new_unchecked(normal),
            signed_distance,
            on_patch: self.on_patch(&dir),
        }
    }

    fn cast_ray(&self, o: &Point3<f64>, d: &Vector3<f64>, max: f64) -> Option<f64> {
        let q = o - self.center;
        first_root(
            d.norm_squared(),
            2.0 * q.dot(d),
            q.norm_squared() - self.radius * self.radius,
            max,
            |s| {
                let p = q + d * s;
                self.on_patch(&(p / p.norm()))
            },
        )
    }

    /// Rings and meridians `step/1.5` apart: a triangle spans both directions, and its
    /// centroid sits up to 2.2× a single chord's sagitta below the sphere at `step`.
    fn tessellate(&self, chord_error: f64) -> TriangleMesh {
        let step = angular_step(self.radius, chord_error) / 1.5;
        let rings = ((self.half_angle / step).ceil() as usize).max(1);
        let around = ((TAU / step).ceil() as usize).max(3);
        let closed = self.half_angle >= PI - RIM;
        let b1 = perpendicular(&self.axis).into_inner();
        let b2 = self.axis.cross(&b1);
        let at = |phi: f64, theta: f64| {
            self.center
                + (self.axis.into_inner() * phi.cos()
                    + (b1 * theta.cos() + b2 * theta.sin()) * phi.sin())
                    * self.radius
        };
        let mut vertices = vec![at(0.0, 0.0)];
        let full_rings = if closed { rings - 1 } else { rings };
        for i in 1..=full_rings {
            let phi = self.half_angle * i as f64 / rings as f64;
            for j in 0..around {
                vertices.push(at(phi, TAU * j as f64 / around as f64));
            }
        }
        let ring = |i: usize, j: usize| (1 + (i - 1) * around + j % around) as u32;
        let mut triangles = Vec::new();
        for j in 0..around {
            triangles.push([0, ring(1, j), ring(1, j + 1)]);
        }
        for i in 1..full_rings {
            for j in 0..around {
                let (a, b, c, d) = (
                    ring(i, j),
                    ring(i, j + 1),
                    ring(i + 1, j),
                    ring(i + 1, j + 1),
                );
                triangles.push([a, c, b]);
                triangles.push([b, c, d]);
            }
        }
        if closed {
            let pole = vertices.len() as u32;
            vertices.push(self.center - self.axis.into_inner() * self.radius);
            for j in 0..around {
                triangles.push([pole, ring(full_rings, j + 1), ring(full_rings, j)]);
            }
        }
        let surface = Surface::Sphere(*self);
        orient(&surface, &vertices, &mut triangles);
        (vertices, triangles)
    }
}

/// Most iterations of the wave's Newton refinement (it converges quadratically in a handful).
pub const WAVE_NEWTON_ITERATIONS: usize = 60;

/// Most samples of the wave's bracketing scan over the nearest point's range.
pub const WAVE_SCAN_SAMPLES: usize = 512;

impl Wave {
    fn k(&self) -> f64 {
        TAU / self.wavelength
    }

    /// Height, slope and curvature of the profile at `u`.
    fn profile(&self, u: f64) -> (f64, f64, f64) {
        let k = self.k();
        let (s, c) = (k * u + self.phase).sin_cos();
        (
            self.amplitude * s,
            self.amplitude * k * c,
            -self.amplitude * k * k * s,
        )
    }

    fn across(&self) -> Vector3<f64> {
        self.along.cross(&self.normal)
    }

    fn on_patch(&self, p: &Point3<f64>) -> bool {
        let q = p - self.point;
        q.dot(&self.along).abs() <= self.length / 2.0 + RIM
            && q.dot(&self.across()).abs() <= self.width / 2.0 + RIM
    }

    /// The profile coordinate `s` nearest to `(u, z)` in the (direction, normal) plane: the
    /// minimiser of `g(s) = ½(s − u)² + ½(h(s) − z)²`. It lies within `|z − h(u)|` of `u`;
    /// that range is scanned (at most [`WAVE_SCAN_SAMPLES`] samples, λ/16 apart) for the
    /// best sample, then refined by Newton on `g′` inside the bracket of its neighbours,
    /// bisecting where a Newton step would leave it (at most [`WAVE_NEWTON_ITERATIONS`]).
    /// Without a sign change of `g′` in the bracket the best sample is returned.
    pub fn nearest_profile(&self, u: f64, z: f64) -> f64 {
        let g = |s: f64| {
            let h = self.profile(s).0;
            (s - u).powi(2) + (h - z).powi(2)
        };
        let dg = |s: f64| {
            let (h, h1, h2) = self.profile(s);
            ((s - u) + (h - z) * h1, 1.0 + h1 * h1 + (h - z) * h2)
        };
        let reach = (z - self.profile(u).0).abs();
        let n =
            ((2.0 * reach / (self.wavelength / 16.0)).ceil() as usize).clamp(2, WAVE_SCAN_SAMPLES);
        let step = 2.0 * reach / n as f64;
        let mut best = (u, g(u));
        for i in 0..=n {
            let s = u - reach + step * i as f64;
            let v = g(s);
            if v < best.1 {
                best = (s, v);
            }
        }
        let (mut lo, mut hi) = (best.0 - step, best.0 + step);
        let (glo, ghi) = (dg(lo).0, dg(hi).0);
        if step == 0.0 || glo > 0.0 || ghi < 0.0 {
            return best.0;
        }
        let mut s = best.0;
        for _ in 0..WAVE_NEWTON_ITERATIONS {
            let (d1, d2) = dg(s);
            if d1 == 0.0 {
                break;
            }
            if d1 < 0.0 {
                lo = s;
            } else {
                hi = s;
            }
            let newton = s - d1 / d2;
            let next = if d2 > 0.0 && newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            let done = (next - s).abs() <= 1e-15 * (1.0 + s.abs());
            s = next;
            if done {
                break;
            }
        }
        s
    }

    fn nearest(&self, c: &Point3<f64>) -> Nearest {
        let q = c - self.point;
        let (u, z) = (q.dot(&self.direction), q.dot(&self.normal));
        let s = self.nearest_profile(u, z);
        let (h, h1, _) = self.profile(s);
        let point = c - self.direction.into_inner() * (u - s) - self.normal.into_inner() * (z - h);
        let normal =
            Unit::new_normalize(self.normal.into_inner() - self.direction.into_inner() * h1);
        let d = (c - point).norm();
        Nearest {
            point,
            normal,
            signed_distance: if (c - point).dot(&normal) < 0.0 {
                -d
            } else {
                d
            },
            on_patch: self.on_patch(&point),
        }
    }

    /// First crossing of the surface along the ray: the part of the ray inside the slab
    /// `|height| ≤ amplitude` is scanned for a sign change of `height − h(u)` (steps of at most
    /// λ/64 along `direction`, at most 2e5), then bisected to round-off.
    fn cast_ray(&self, o: &Point3<f64>, d: &Vector3<f64>, max: f64) -> Option<f64> {
        let q = o - self.point;
        let (z0, dz) = (q.dot(&self.normal), d.dot(&self.normal));
        let (u0, du) = (q.dot(&self.direction), d.dot(&self.direction));
        let f = |s: f64| z0 + dz * s - self.profile(u0 + du * s).0;
        let a = self.amplitude * (1.0 + 1e-9) + 1e-12;
        let (mut s0, mut s1) = if dz.abs() > 1e-300 {
            let (x, y) = ((-a - z0) / dz, (a - z0) / dz);
            (x.min(y), x.max(y))
        } else if z0.abs() <= a {
            (0.0, max)
        } else {
            return None;
        };
        s0 = s0.max(0.0);
        s1 = s1.min(max);
        if s0 > s1 {
            return None;
        }
        let n =
            (((s1 - s0) * du.abs() / (self.wavelength / 64.0)).ceil() as usize + 16).min(200_000);
        let step = (s1 - s0) / n as f64;
        let mut prev = (s0, f(s0));
        for i in 1..=n {
            let s = s0 + step * i as f64;
            let v = f(s);
            if prev.1 == 0.0 || prev.1.signum() != v.signum() {
                let (mut lo, mut hi, flo) = (prev.0, s, prev.1);
                for _ in 0..200 {
                    let mid = 0.5 * (lo + hi);
                    if mid <= lo || mid >= hi {
                        break;
                    }
                    if f(mid).signum() == flo.signum() && flo != 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let hit = if prev.1 == 0.0 { prev.0 } else { hi };
                if self.on_patch(&(o + d * hit)) {
                    return Some(hit);
                }
            }
            prev = (s, v);
        }
        None
    }

    fn tessellate(&self, chord_error: f64) -> TriangleMesh {
        let kappa = self.amplitude * self.k() * self.k();
        let du = if kappa > 0.0 {
            (8.0 * chord_error / kappa)
                .sqrt()
                .min(self.wavelength / 8.0)
        } else {
            self.wavelength / 8.0
        };
        let across = self.across();
        let cells = |extent: f64, cos: f64| ((extent * cos.abs() / du).ceil() as usize).max(1);
        let na = cells(self.length, self.direction.dot(&self.along));
        let nw = cells(self.width, self.direction.dot(&across));
        let mut vertices = Vec::with_capacity((na + 1) * (nw + 1));
        for i in 0..=na {
            for j in 0..=nw {
                let a = self.length * (i as f64 / na as f64 - 0.5);
                let w = self.width * (j as f64 / nw as f64 - 0.5);
                let flat = self.point + self.along.into_inner() * a + across * w;
                let h = self.profile((flat - self.point).dot(&self.direction)).0;
                vertices.push(flat + self.normal.into_inner() * h);
            }
        }
        let idx = |i: usize, j: usize| (i * (nw + 1) + j) as u32;
        let mut triangles = Vec::with_capacity(2 * na * nw);
        for i in 0..na {
            for j in 0..nw {
                let (a, b, c, d) = (idx(i, j), idx(i, j + 1), idx(i + 1, j), idx(i + 1, j + 1));
                triangles.push([a, c, b]);
                triangles.push([b, c, d]);
            }
        }
        let surface = Surface::Wave(*self);
        orient(&surface, &vertices, &mut triangles);
        (vertices, triangles)
    }
}

/// Winds each triangle so that its normal points to the surface's free side (that of the
/// exact normal at the nearest point to its centroid).
fn orient(surface: &Surface, vertices: &[Point3<f64>], triangles: &mut [[u32; 3]]) {
    for t in triangles {
        let [a, b, c] = t.map(|i| vertices[i as usize]);
        let n = (b - a).cross(&(c - a));
        let centroid = Point3::from((a.coords + b.coords + c.coords) / 3.0);
        if n.dot(&surface.nearest(&centroid).normal) < 0.0 {
            t.swap(1, 2);
        }
    }
}

impl Surface {
    /// The nearest point of the (unbounded) surface to `c`: see [`Nearest`].
    pub fn nearest(&self, c: &Point3<f64>) -> Nearest {
        match self {
            Surface::Cylinder(s) => s.nearest(c),
            Surface::Sphere(s) => s.nearest(c),
            Surface::Wave(s) => s.nearest(c),
        }
    }

    /// Where the ray `origin + s·dir` (`dir` unit) first meets the patch, `s ∈ [0, max]`
    /// \[m\], from either side.
    pub fn cast_ray(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max: f64) -> Option<f64> {
        match self {
            Surface::Cylinder(s) => s.cast_ray(origin, dir, max),
            Surface::Sphere(s) => s.cast_ray(origin, dir, max),
            Surface::Wave(s) => s.cast_ray(origin, dir, max),
        }
    }

    /// The patch as triangles wound counter-clockwise seen from the free side, their vertices
    /// on the surface and their chords within about `chord_error` \[m\] of it.
    pub fn tessellate(&self, chord_error: f64) -> TriangleMesh {
        match self {
            Surface::Cylinder(s) => s.tessellate(chord_error),
            Surface::Sphere(s) => s.tessellate(chord_error),
            Surface::Wave(s) => s.tessellate(chord_error),
        }
    }

    /// The range of the principal curvatures' magnitudes over the patch \[1/m\], exact:
    /// cylinder `[0, 1/R]`, sphere `[1/R, 1/R]`, wave `[0, A·(2π/λ)²]` (at the crests).
    pub fn curvature_range(&self) -> (f64, f64) {
        match self {
            Surface::Cylinder(s) => (0.0, 1.0 / s.radius),
            Surface::Sphere(s) => (1.0 / s.radius, 1.0 / s.radius),
            Surface::Wave(s) => (0.0, s.amplitude * s.k() * s.k()),
        }
    }

    /// Whether the surface is concave seen from the free side (somewhere).
    pub fn concave(&self) -> bool {
        match self {
            Surface::Cylinder(s) => s.inside,
            Surface::Sphere(s) => s.inside,
            Surface::Wave(s) => s.amplitude > 0.0,
        }
    }

    /// A short description (kind and dimensions) for reports.
    pub fn describe(&self) -> String {
        // Degrees to 9 decimals: 60, not 59.99999999999999 after the round trip in radians.
        let deg = |a: f64| (a.to_degrees() * 1e9).round() / 1e9;
        match self {
            Surface::Cylinder(s) => format!(
                "cylinder ({}), radius {} m, length {} m, arc {}°",
                if s.inside {
                    "inside, concave"
                } else {
                    "outside, convex"
                },
                s.radius,
                s.length,
                deg(s.sweep)
            ),
            Surface::Sphere(s) => format!(
                "sphere cap ({}), radius {} m, half-angle {}°",
                if s.inside {
                    "inside, concave"
                } else {
                    "outside, convex"
                },
                s.radius,
                deg(s.half_angle)
            ),
            Surface::Wave(s) => format!(
                "wave, amplitude {} m, wavelength {} m, phase {} rad, {} m × {} m",
                s.amplitude, s.wavelength, s.phase, s.length, s.width
            ),
        }
    }
}
