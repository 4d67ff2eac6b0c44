//! Compliant ball-tool contact against wall meshes: the paper's `f = k_e·(x − x_e)` (eq. 4)
//! generalised to a triangle mesh.
//!
//! The force comes from the *true penetration* of the ball (DESIGN §2): with `d` the distance
//! from the ball centre `c` to the mesh (the nearest surface point `p`, exact, over every
//! triangle near the ball), the depth is `δ = r − d` and
//!
//! ```text
//!   f_n = max(k_e(t)·δ + c_n·δ̇, 0),     δ̇ = −v·n
//!   F   = f_n·n − μ·f_n·v_t/√(|v_t|² + v_ε²)     (regularised Coulomb friction)
//! ```
//!
//! applied at the ball's surface point `c − r·n`, on the line through the centre. Each
//! penetration is counted once, whatever the triangulation: flat walls split into many
//! triangles, edges and vertices shared by several triangles, convex and concave edges.
//!
//! The normal `n` is `(c − p)/d`, the gradient of the distance, exact on faces and continuous
//! across convex edges. At a concave corner (the feet of a burr, the bottom of an indent) the
//! nearest point jumps from one face to the other on the bisecting (medial) plane, and so
//! would the force direction, by the corner angle. Within `blend_width` of that plane the
//! normals of the faces the centre lies over are blended, with weights
//! `(1 − (d_i − d)/blend_width)²`, so that the force turns continuously. The depth, and so the
//! magnitude, is always the true one. With `blend_width = 0` the normal is the plain gradient.
//!
//! A mesh wall in the smooth normal mode ([`crate::wall::NormalMode::Smooth`]) takes instead
//! the Phong normal at the nearest point (its triangle's corner normals interpolated at its
//! barycentric coordinates), with the same depth. A curved wall ([`crate::surface`]) takes
//! the exact smooth surface's distance and normal where its nearest point lies on the patch
//! (`triangle` is then [`NO_TRIANGLE`]), and its tessellation's faceted contact at the rim.
//!
//! A query looks at the triangles near the ball only (see `gather`): a box around the
//! centre sized from the last query's nearest triangle, widened until it holds every
//! triangle the result depends on, and over one plane without creases only the triangle under
//! the centre, found by walking the edge neighbours ([`ToolContact`] keeps that state per
//! wall).

pub use forcetrack_control::stiffness::{StiffnessChange, StiffnessProfile};
use std::sync::Arc;

use nalgebra::{Point3, Unit, Vector3};
use serde::{Deserialize, Serialize};

use crate::convert::to_vec;
use crate::wall::{ContactProperties, NormalMode, Wall};

/// Options of the contact model; each default is stated on its field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactModel {
    /// Width of the normal blending band at concave corners \[m\]. Default: 1e-3. 0 disables.
    #[serde(default = "default_blend")]
    pub blend_width: f64,
    /// Velocity scale `v_ε` of the regularised friction \[m/s\]. Default: 1e-3.
    #[serde(default = "default_friction_velocity")]
    pub friction_velocity: f64,
    /// How far behind the surface the ball centre may be and still be found \[m\] (deep
    /// penetrations during impacts keep pushing back instead of vanishing). Default: 0.05.
    #[serde(default = "default_search")]
    pub search_depth: f64,
    /// Also put the tool ball and the walls into Rapier as (solver-less) colliders and report
    /// its narrow phase's contacts beside the exact ones, as a cross-check. Default: false:
    /// the force never uses them, and they cost a broad and a narrow phase twice a step (in
    /// the pipeline's step and in the cross-check).
    #[serde(default)]
    pub narrow_phase_check: bool,
}

fn default_search() -> f64 {
    0.05
}

fn default_blend() -> f64 {
    1e-3
}

fn default_friction_velocity() -> f64 {
    1e-3
}

impl Default for ContactModel {
    fn default() -> Self {
        Self {
            blend_width: default_blend(),
            friction_velocity: default_friction_velocity(),
            search_depth: default_search(),
            narrow_phase_check: false,
        }
    }
}

/// Geometry of a ball touching a wall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallContact {
    /// Penetration depth `δ` \[m\] (> 0 when touching).
    pub depth: f64,
    /// Unit direction of the force on the ball (out of the wall).
    pub normal: Unit<Vector3<f64>>,
    /// Nearest surface point \[m\].
    pub surface_point: Point3<f64>,
    /// Where the force acts: the ball's surface point `c − r·n` \[m\].
    pub point: Point3<f64>,
    /// The triangle holding the nearest point.
    pub triangle: u32,
    /// Number of faces whose normals were blended (1 away from concave corners).
    pub blended: usize,
    /// The ball centre is behind the surface: the tool has gone through the wall.
    pub through: bool,
}

/// Closest point of triangle `abc` to `p` (Ericson, Real-Time Collision Detection, §5.1.5),
/// and whether `p` projects inside the triangle.
fn closest_on_triangle(
    p: &Point3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> (Point3<f64>, bool) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (*a, false);
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (*b, false);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + ab * v, false);
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (*c, false);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (a + ac * w, false);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * w, false);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (a + ab * v + ac * w, true)
}

/// Distance from `p` to the segment `ab`.
fn segment_distance(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

/// The contact of a ball (centre `center`, radius `radius`) with `wall`, if they touch, with
/// the default search depth of [`ContactModel`].
pub fn ball_contact(
    wall: &Wall,
    center: &Point3<f64>,
    radius: f64,
    blend_width: f64,
) -> Option<BallContact> {
    ball_contact_within(wall, center, radius, blend_width, default_search())
}

/// [`ball_contact`], finding the surface up to `search_depth` behind the ball centre.
pub fn ball_contact_within(
    wall: &Wall,
    center: &Point3<f64>,
    radius: f64,
    blend_width: f64,
    search_depth: f64,
) -> Option<BallContact> {
    ball_contact_using(
        wall,
        center,
        radius,
        blend_width,
        search_depth,
        &mut Vec::new(),
        &mut QueryState::default(),
    )
}

/// A triangle near the ball centre: its closest point and distance.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Candidate {
    tri: u32,
    point: Point3<f64>,
    dist: f64,
    inside: bool,
}

/// The contact with a curved wall's exact surface at its nearest point `near` (on the patch):
/// depth `r − d` in front, `r + d` behind (through), the exact normal.
fn analytic_contact(
    near: &crate::surface::Nearest,
    center: &Point3<f64>,
    radius: f64,
    reach: f64,
) -> Option<BallContact> {
    let d = near.signed_distance.abs();
    let through = near.signed_distance < 0.0;
    if d >= reach || (!through && d >= radius) {
        return None;
    }
    Some(BallContact {
        depth: if through { radius + d } else { radius - d },
        normal: near.normal,
        surface_point: near.point,
        point: center - near.normal.into_inner() * radius,
        triangle: NO_TRIANGLE,
        blended: 1,
        through,
    })
}

/// [`BallContact::triangle`] of a contact with a curved wall's exact surface.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// Whether triangle `t`'s bounding box meets the box `[lo, hi]`.
fn triangle_meets_box(wall: &Wall, t: u32, lo: &Point3<f64>, hi: &Point3<f64>) -> bool {
    let p = wall.triangles[t as usize].map(|i| wall.vertices[i as usize]);
    (0..3).all(|k| {
        p[0][k].min(p[1][k]).min(p[2][k]) <= hi[k] && p[0][k].max(p[1][k]).max(p[2][k]) >= lo[k]
    })
}

/// Whether triangle `abc`'s bounding box meets the box `[lo, hi]` and comes within `bound`
/// of `center` (with a relative slack: never no to a triangle within `bound`).
fn triangle_within(
    [a, b, c]: &[Point3<f64>; 3],
    lo: &Point3<f64>,
    hi: &Point3<f64>,
    center: &Point3<f64>,
    bound: f64,
) -> bool {
    let mut d2 = 0.0;
    for k in 0..3 {
        let (tlo, thi) = (a[k].min(b[k]).min(c[k]), a[k].max(b[k]).max(c[k]));
        if tlo > hi[k] || thi < lo[k] {
            return false;
        }
        let d = (tlo - center[k]).max(center[k] - thi).max(0.0);
        d2 += d * d;
    }
    d2 <= (bound * (1.0 + 1e-12)).powi(2)
}

/// How far from the centre a query's candidates reach when the nearest triangle found is at
/// `d`: `d + 2·blend_width`, and round-off.
fn candidate_bound(d: f64, blend_width: f64) -> f64 {
    (d + 2.0 * blend_width + 2e-12 * (1.0 + d)) * (1.0 + 1e-9) + 1e-12
}

/// The candidate triangles of a query, sorted by index: those of the full search (every
/// triangle whose bounding box meets the box of half-width `reach` around the centre) within
/// [`candidate_bound`] of the centre's distance `d` to the mesh, the set the contact's result
/// depends on (the nearest, the triangles sharing its point, the faces blended and the
/// creases within `blend_width` of their nearest points; with no contact, or the centre
/// behind the surface, only the nearest point and the triangles sharing it). One depth-first
/// walk of the BVH, nearer children first, skipping the nodes farther than the bound of the
/// nearest triangle found so far (from the start, `hint`'s: the triangle of the last
/// contact). The contact sums over the candidates in their order: sorted, a subset of the
/// full search's set gives its result, bit for bit.
fn gather(
    wall: &Wall,
    center: &Point3<f64>,
    blend_width: f64,
    reach: f64,
    hint: Option<u32>,
    cands: &mut Vec<Candidate>,
) {
    let blend_width = blend_width.max(0.0);
    let r = Vector3::repeat(reach);
    let (lo, hi) = (center - r, center + r);
    let mut start = f64::INFINITY;
    if let Some(t) = hint.filter(|&t| (t as usize) < wall.triangles.len()) {
        let [a, b, c] = wall.triangles[t as usize].map(|i| wall.vertices[i as usize]);
        let d = (center - closest_on_triangle(center, &a, &b, &c).0).norm();
        start = candidate_bound(d, blend_width);
    }
    let bound = std::cell::Cell::new(start);
    cands.clear();
    wall.bvh.traverse(
        |_, b| {
            let d2 = b.distance_squared(center);
            (b.meets(&lo, &hi) && d2 <= (bound.get() * (1.0 + 1e-12)).powi(2)).then_some(d2)
        },
        |tri| {
            let abc = wall.triangles[tri as usize].map(|i| wall.vertices[i as usize]);
            if triangle_within(&abc, &lo, &hi, center, bound.get()) {
                let [a, b, c] = abc;
                let (point, inside) = closest_on_triangle(center, &a, &b, &c);
                let dist = (center - point).norm();
                if dist <= bound.get() {
                    cands.push(Candidate {
                        tri,
                        point,
                        dist,
                        inside,
                    });
                    bound.set(bound.get().min(candidate_bound(dist, blend_width)));
                }
            }
            std::ops::ControlFlow::<()>::Continue(())
        },
    );
    let bound = bound.get();
    cands.retain(|c| c.dist <= bound);
    cands.sort_unstable_by_key(|c| c.tri);
}

/// Where a wall's next query starts: the last contact's triangle, and a box known to hold
/// triangles of one plane only, none with a crease edge.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct QueryState {
    /// The triangle of the last contact.
    hint: Option<u32>,
    /// Centre and half-width of the one-plane box.
    flat: Option<(Point3<f64>, f64)>,
    /// Queries to skip before trying to find a one-plane box again (after a failure).
    backoff: u32,
}

/// Fewest candidates of a query for a one-plane box to be worth looking for: 2, as soon as
/// the nearest triangle is not alone. (From 16 until a coarse flat mesh was measured: fig06
/// on 1e2-1e4-triangle grids gathered 2-15 candidates a step, never looked for the box and
/// cost 69.4k-78.6k instructions a step against 64.8k with it.)
const FLAT_BOX_MIN_CANDIDATES: usize = 2;

/// Most steps of the walk from the last contact's triangle to the one under the centre.
const WALK_STEPS: usize = 64;

/// What the one-plane shortcut's walk ([`walk_to_centre`]) found.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Walk {
    /// The triangle under the centre, inside the one-plane box with the query's reach.
    InBox(Candidate),
    /// The triangle under the centre, the query reaching out of the box.
    OutOfBox(Candidate),
    /// No box, no hint, the walk ran out of steps or off the mesh, or the centre is over an
    /// edge.
    Failed,
}

/// The one-plane shortcut: inside a box of one plane without creases, the contact depends
/// only on the triangle under the centre (the faces blended and the creases near them are
/// that triangle and none), found by walking the edge neighbours from the last contact's
/// triangle: a few triangles a step instead of hundreds. Says whether the box holds the
/// query (see [`Walk`]).
fn walk_to_centre(wall: &Wall, center: &Point3<f64>, blend_width: f64, state: &QueryState) -> Walk {
    let (Some((box_center, half)), Some(mut t)) = (state.flat, state.hint) else {
        return Walk::Failed;
    };
    for _ in 0..WALK_STEPS {
        let [a, b, c] = wall.triangles[t as usize].map(|i| wall.vertices[i as usize]);
        let (point, inside) = closest_on_triangle(center, &a, &b, &c);
        if inside {
            let dist = (center - point).norm();
            let offset = (center - box_center).amax();
            let found = Candidate {
                tri: t,
                point,
                dist,
                inside,
            };
            if offset + (dist + 2.0 * blend_width) * (1.0 + 1e-9) + 1e-12 > half {
                return Walk::OutOfBox(found);
            }
            return Walk::InBox(found);
        }
        // Across the edge opposite the most negative barycentric coordinate of the foot.
        let l = crate::facets::barycentric(center, &a, &b, &c);
        let (i, _) = l
            .iter()
            .enumerate()
            .min_by(|x, y| x.1.total_cmp(y.1))
            .unwrap_or((0, &0.0));
        let next = wall.neighbours[t as usize][(i + 1) % 3];
        if next == crate::facets::NO_NEIGHBOUR || l[i] >= 0.0 {
            return Walk::Failed;
        }
        t = next;
    }
    Walk::Failed
}

/// Whether every triangle of a BVH node passes [`find_flat_box`]'s test against the plane
/// of normal `n` through `p`, from the node's plane summary (its triangles' shared normal
/// `shared`, the range of `v·shared` over their vertices, its box): the normal test is theirs
/// when `shared` is `n` bit for bit, and the plane test `|(v − p)·n| ≤ 1e-12` holds for all
/// when the range's distance from `p·n`, with a bound on the round-off of both sides, does.
fn plane_holds(
    shared: &Unit<Vector3<f64>>,
    range: [f64; 2],
    bounds: &crate::bvh::NodeBox,
    n: &Unit<Vector3<f64>>,
    p: &Point3<f64>,
) -> bool {
    if (0..3).any(|k| shared[k].to_bits() != n[k].to_bits()) || shared.dot(n) < 1.0 - 1e-12 {
        return false;
    }
    let extent = (0..3)
        .map(|k| f64::from(bounds.lo[k].abs().max(bounds.hi[k].abs())))
        .fold(0.0, f64::max);
    // Three-term dot products and differences of coordinates up to `extent` and `|p|`:
    // each within a few units in the last place of their magnitude.
    let slack = 64.0 * f64::EPSILON * (extent + p.coords.amax()) + 1e-300;
    let pn = p.coords.dot(n);
    (range[0] - pn).abs().max((range[1] - pn).abs()) + slack <= 1e-12
}

/// After a regular query whose nearest triangle `nearest` is under the centre: looks for a
/// one-plane box of half-width `2·(d + 2·blend_width)` around the centre (its triangles all
/// in `nearest`'s plane, none with a crease edge) for [`walk_to_centre`].
fn find_flat_box(
    wall: &Wall,
    center: &Point3<f64>,
    nearest: &Candidate,
    blend_width: f64,
    candidates: usize,
    state: &mut QueryState,
) {
    if state.backoff > 0 {
        state.backoff -= 1;
        return;
    }
    if !nearest.inside || candidates < FLAT_BOX_MIN_CANDIDATES {
        return;
    }
    let n = wall.normals[nearest.tri as usize];
    let half = 2.0 * (nearest.dist + 2.0 * blend_width.max(0.0));
    let r = Vector3::repeat(half);
    let (lo, hi) = (center - r, center + r);
    let in_plane = |o: u32| {
        let t = wall.triangles[o as usize];
        wall.normals[o as usize].dot(&n) >= 1.0 - 1e-12
            && (wall.vertices[t[0] as usize] - nearest.point).dot(&n).abs() <= 1e-12
            && wall.creases[o as usize] == [false; 3]
    };
    // Whole nodes whose plane summary proves every triangle in the plane are not entered.
    let one_plane = wall
        .bvh
        .traverse(
            |i, b| {
                let whole = wall.bvh.plane(i).is_some_and(|(t, range)| {
                    plane_holds(&wall.normals[t as usize], range, b, &n, &nearest.point)
                });
                (b.meets(&lo, &hi) && !whole).then_some(0.0)
            },
            |o| {
                if !triangle_meets_box(wall, o, &lo, &hi) || in_plane(o) {
                    std::ops::ControlFlow::Continue(())
                } else {
                    std::ops::ControlFlow::Break(())
                }
            },
        )
        .is_none();
    if one_plane {
        state.flat = Some((*center, half));
    } else {
        state.backoff = 32;
    }
}

/// [`ball_contact_within`] with the candidate triangles in `cands` (cleared first; no
/// allocation once it has the capacity), starting from `state` (that of the last query on
/// this wall) and updating it.
fn ball_contact_using(
    wall: &Wall,
    center: &Point3<f64>,
    radius: f64,
    blend_width: f64,
    search_depth: f64,
    cands: &mut Vec<Candidate>,
    state: &mut QueryState,
) -> Option<BallContact> {
    let reach = radius + blend_width.max(0.0) + search_depth.max(0.0);
    if let Some(surface) = &wall.surface {
        let near = surface.nearest(center);
        if near.on_patch {
            state.hint = None;
            return analytic_contact(&near, center, radius, reach);
        }
    }
    let walk = walk_to_centre(wall, center, blend_width.max(0.0), state);
    let in_box = match walk {
        Walk::InBox(c) => Some(c),
        // The query left the box but the walk still reached the triangle under the centre:
        // a new box around the centre (found from the BVH's plane summaries, no gathering)
        // keeps the shortcut on a large flat mesh, where a gather visits hundreds of
        // triangles scattered in memory.
        Walk::OutOfBox(c) if c.dist < 2.0 * radius => {
            state.flat = None;
            // The walk's one triangle stands in for a gather's candidates: the box's check
            // reads the BVH, not them.
            find_flat_box(
                wall,
                center,
                &c,
                blend_width,
                FLAT_BOX_MIN_CANDIDATES,
                state,
            );
            state.flat.map(|_| c)
        }
        Walk::OutOfBox(_) | Walk::Failed => None,
    };
    if let Some(c) = in_box {
        cands.clear();
        cands.push(c);
    } else {
        state.flat = None;
        gather(wall, center, blend_width, reach, state.hint, cands);
        if let Some(nearest) = cands
            .iter()
            .min_by(|x, y| x.dist.total_cmp(&y.dist).then(x.tri.cmp(&y.tri)))
            && nearest.dist < 2.0 * radius
        {
            find_flat_box(wall, center, nearest, blend_width, cands.len(), state);
        }
    }
    // The next query starts from the nearest triangle, touching or not.
    state.hint = cands
        .iter()
        .min_by(|x, y| x.dist.total_cmp(&y.dist).then(x.tri.cmp(&y.tri)))
        .filter(|c| c.dist < reach)
        .map(|c| c.tri);
    contact_from(wall, center, radius, blend_width, reach, cands)
}

/// The contact from the candidate triangles (see [`gather`]).
fn contact_from(
    wall: &Wall,
    center: &Point3<f64>,
    radius: f64,
    blend_width: f64,
    reach: f64,
    cands: &[Candidate],
) -> Option<BallContact> {
    let nearest = cands
        .iter()
        .min_by(|x, y| x.dist.total_cmp(&y.dist).then(x.tri.cmp(&y.tri)))?;
    let d = nearest.dist;
    if d >= reach {
        return None;
    }
    // Which side of the surface is the centre on? The mean normal of the triangles sharing
    // the nearest point (one triangle on a face, several on an edge or vertex).
    let tol = 1e-12 * (1.0 + d);
    let shared: Vector3<f64> = cands
        .iter()
        .filter(|c| (c.point - nearest.point).norm() <= tol)
        .map(|c| wall.normals[c.tri as usize].into_inner())
        .sum();
    let side = (center - nearest.point).dot(&shared);
    let through = side < 0.0;
    if !through && d >= radius {
        return None;
    }
    let (depth, normal, blended) = if through || d <= 1e-15 {
        // On or behind the surface: push out along the local normal.
        let n = Unit::try_new(shared, 1e-12).unwrap_or(wall.normals[nearest.tri as usize]);
        (if through { radius + d } else { radius }, n, 1)
    } else if wall.normal_mode == NormalMode::Smooth {
        (radius - d, smooth_normal(wall, nearest, center), 1)
    } else {
        let (normal, used) = faceted_normal(wall, cands, nearest, center, blend_width);
        (radius - d, normal, used)
    };
    Some(BallContact {
        depth,
        normal,
        surface_point: nearest.point,
        point: center - normal.into_inner() * radius,
        triangle: nearest.tri,
        blended,
        through,
    })
}

/// The smooth mode's normal: the corner normals of the nearest triangle interpolated at the
/// nearest point's barycentric coordinates (Phong); the gradient if that points away.
fn smooth_normal(wall: &Wall, nearest: &Candidate, center: &Point3<f64>) -> Unit<Vector3<f64>> {
    let t = nearest.tri as usize;
    let [a, b, c] = wall.triangles[t].map(|i| wall.vertices[i as usize]);
    let l = crate::facets::barycentric(&nearest.point, &a, &b, &c).map(|x| x.max(0.0));
    let n = crate::facets::phong_normal(&l, &wall.corner_normals[t]);
    let u0 = (center - nearest.point) / nearest.dist;
    match Unit::try_new(n, 1e-300) {
        Some(n) if n.dot(&u0) > 0.0 => n,
        _ => Unit::new_normalize(u0),
    }
}

/// The faceted normal of a centre at distance `d = nearest.dist > 0` in front of the mesh: the
/// gradient, blended near concave corners (see the module doc); and how many faces were
/// blended.
fn faceted_normal(
    wall: &Wall,
    cands: &[Candidate],
    nearest: &Candidate,
    center: &Point3<f64>,
    blend_width: f64,
) -> (Unit<Vector3<f64>>, usize) {
    let d = nearest.dist;
    let u0 = (center - nearest.point) / d;
    let mut sum = Vector3::zeros();
    let mut used = 0;
    if blend_width > 0.0 {
        // Faces the centre lies over, within the band of the nearest distance. Each weight
        // also fades in over `blend_width` from the face's creases (its boundary edges
        // and the edges it shares with other planes), so that a face entering the set
        // (the centre crossing over its edge) starts from zero weight.
        for c in cands
            .iter()
            .filter(|c| c.inside && c.dist < d + blend_width)
        {
            let n = wall.normals[c.tri as usize];
            let mut sigma = f64::INFINITY;
            for o in cands.iter() {
                let on = wall.normals[o.tri as usize];
                let t = wall.triangles[o.tri as usize];
                // Coplanar with c's face: same normal, same plane.
                if on.dot(&n) < 1.0 - 1e-12
                    || (wall.vertices[t[0] as usize] - c.point).dot(&n).abs() > 1e-12
                {
                    continue;
                }
                for e in 0..3 {
                    if wall.creases[o.tri as usize][e] {
                        let (a, b) = (
                            wall.vertices[t[e] as usize],
                            wall.vertices[t[(e + 1) % 3] as usize],
                        );
                        sigma = sigma.min(segment_distance(&c.point, &a, &b));
                    }
                }
            }
            let w = (1.0 - (c.dist - d) / blend_width).powi(2) * (sigma / blend_width).min(1.0);
            if w > 0.0 {
                sum += n.into_inner() * w;
                used += 1;
            }
        }
    }
    // Nothing to blend (or one face beside a nearest edge): the plain gradient.
    let normal = if used == 0 || (used == 1 && !nearest.inside) {
        Unit::new_normalize(u0)
    } else {
        Unit::try_new(sum, 1e-300).unwrap_or(Unit::new_normalize(u0))
    };
    (normal, used.max(1))
}

/// The contact force on the ball \[N, world frame\] for contact geometry `contact`, surface
/// properties `props` with the current stiffness `stiffness`, and the ball's velocity at the
/// contact point `velocity` \[m/s\].
pub fn contact_force(
    contact: &BallContact,
    props: &ContactProperties,
    stiffness: f64,
    velocity: &Vector3<f64>,
    model: &ContactModel,
) -> Vector3<f64> {
    let n = contact.normal.into_inner();
    let depth_rate = -velocity.dot(&n);
    let f_n = (stiffness * contact.depth + props.damping * depth_rate).max(0.0);
    let mut f = n * f_n;
    if props.friction > 0.0 && f_n > 0.0 {
        let v_t = velocity - n * velocity.dot(&n);
        let scale = (v_t.norm_squared() + model.friction_velocity.powi(2)).sqrt();
        f -= v_t * (props.friction * f_n / scale);
    }
    f
}

/// A wall's contact with the tool during one evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallContact {
    /// Index of the wall in [`ToolContact::walls`].
    pub wall: usize,
    /// The geometry.
    pub contact: BallContact,
    /// The force on the tool \[N, world\].
    pub force: Vector3<f64>,
    /// The stiffness used \[N/m\].
    pub stiffness: f64,
}

/// The tool's contact state before a physics step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ContactSample {
    /// Ball centre \[m, world\].
    pub center: Point3<f64>,
    /// Velocity of the ball centre \[m/s, world\] (the tool body's, from the joint rates).
    pub velocity: Vector3<f64>,
    /// Total force on the tool \[N, world\].
    pub force: Vector3<f64>,
    /// Each touching wall.
    pub contacts: Vec<WallContact>,
    /// Walls for which Rapier's narrow phase reported penetrating contact points with the
    /// tool, with the deepest penetration it reported \[m\] (a cross-check of the exact depth;
    /// the narrow phase also reports points up to its prediction distance away, ignored here).
    pub narrow_phase: Vec<(usize, f64)>,
}

impl ContactSample {
    /// The deepest penetration \[m\] (0 without contact).
    pub fn depth(&self) -> f64 {
        self.contacts
            .iter()
            .map(|c| c.contact.depth)
            .fold(0.0, f64::max)
    }

    /// Whether the ball centre has crossed a wall surface.
    pub fn through(&self) -> bool {
        self.contacts.iter().any(|c| c.contact.through)
    }
}

/// The ball tool and the walls it can touch, in an [`crate::ArmSim`]'s world.
///
/// The walls are fixed Rapier colliders; the tool is a ball collider on its body with the
/// solver's rigid response disabled (`solver_groups` none), so that the narrow phase computes
/// its contacts but the solver never acts on them: the compliant force of this module does,
/// applied to the tool body each step. Contact recycling is turned off, so that manifolds are
/// never stale.
#[derive(Debug, Clone)]
pub struct ToolContact {
    /// The tool centre (ball centre) frame.
    pub tool: crate::model::BodyFrame,
    /// Ball radius \[m\].
    pub radius: f64,
    /// The walls (shared: a million-triangle wall is held once, by the scenario and every
    /// stepper that runs it).
    pub walls: Vec<Arc<Wall>>,
    /// Contact model options.
    pub model: ContactModel,
    /// The Rapier colliders of the tool and the walls, with [`ContactModel::narrow_phase_check`].
    colliders: Option<(
        rapier3d_f64::geometry::ColliderHandle,
        Vec<rapier3d_f64::geometry::ColliderHandle>,
    )>,
    /// The candidate triangles of the last query (reused: a step allocates nothing).
    candidates: Vec<Candidate>,
    /// Per wall, where the next query starts (the last contact's triangle, a one-plane box).
    states: Vec<QueryState>,
}

/// The tool ball and fixed wall colliders of the narrow-phase cross-check, solver-less.
fn insert_colliders(
    arm: &mut crate::ArmSim,
    tool: &crate::model::BodyFrame,
    radius: f64,
    walls: &[Arc<Wall>],
) -> crate::Result<(
    rapier3d_f64::geometry::ColliderHandle,
    Vec<rapier3d_f64::geometry::ColliderHandle>,
)> {
    use rapier3d_f64::dynamics::RigidBodyBuilder;
    use rapier3d_f64::geometry::{ColliderBuilder, InteractionGroups, SharedShape};
    arm.world.integration_parameters.contact_recycling = false;
    let ball = ColliderBuilder::ball(radius)
        .position(crate::convert::to_pose(&tool.pose))
        .density(0.0)
        .solver_groups(InteractionGroups::none())
        .build();
    let body = arm.body_handle(tool.body);
    let tool_collider = arm.world.insert_collider(ball, Some(body));
    let mut wall_colliders = Vec::new();
    for wall in walls {
        let fixed = arm.world.insert_body(RigidBodyBuilder::fixed());
        let c = ColliderBuilder::new(SharedShape::new(wall.collider_mesh()?))
            .solver_groups(InteractionGroups::none())
            .build();
        wall_colliders.push(arm.world.insert_collider(c, Some(fixed)));
    }
    Ok((tool_collider, wall_colliders))
}

impl ToolContact {
    /// Adds the tool ball and the walls (owned [`Wall`]s or shared `Arc<Wall>`s) to `arm`'s
    /// world.
    pub fn new(
        arm: &mut crate::ArmSim,
        tool: crate::model::BodyFrame,
        radius: f64,
        walls: Vec<impl Into<Arc<Wall>>>,
        model: ContactModel,
    ) -> crate::Result<Self> {
        let walls: Vec<Arc<Wall>> = walls.into_iter().map(Into::into).collect();
        if !(radius.is_finite() && radius > 0.0) {
            return Err(crate::error::invalid(
                "tool radius",
                "must be finite and > 0",
            ));
        }
        if tool.body >= arm.model().bodies.len() {
            return Err(crate::error::invalid("tool", "no such body"));
        }
        if !(model.blend_width.is_finite()
            && model.blend_width >= 0.0
            && model.search_depth.is_finite()
            && model.search_depth >= 0.0
            && model.friction_velocity.is_finite()
            && model.friction_velocity > 0.0)
        {
            return Err(crate::error::invalid(
                "contact model",
                "blend_width and search_depth must be >= 0, friction_velocity > 0",
            ));
        }
        let walls_len = walls.len();
        let colliders = if model.narrow_phase_check {
            Some(insert_colliders(arm, &tool, radius, &walls)?)
        } else {
            None
        };
        Ok(Self {
            tool,
            radius,
            walls,
            model,
            colliders,
            // Room for the triangles near the ball on the bundled walls (a query meets up to
            // ~20 on the burr's and the indent's creases): the steady step never grows it.
            candidates: Vec::with_capacity(64),
            states: vec![QueryState::default(); walls_len],
        })
    }

    /// Evaluates the contact at the arm's current state with the walls' current stiffnesses
    /// (one per wall), runs the narrow phase, and returns the sample (nothing is applied).
    pub fn evaluate(&self, arm: &mut crate::ArmSim, stiffness: &[f64]) -> ContactSample {
        self.evaluate_shifted(arm, stiffness, &Vector3::zeros())
    }

    /// [`evaluate`](Self::evaluate) with every wall translated by `shift` \[m, world\] (a wall
    /// that moves away, an injected fault): the geometry is evaluated for the ball displaced
    /// by `−shift` and the contact points moved back.
    pub fn evaluate_shifted(
        &self,
        arm: &mut crate::ArmSim,
        stiffness: &[f64],
        shift: &Vector3<f64>,
    ) -> ContactSample {
        let mut sample = ContactSample::default();
        let mut states = vec![QueryState::default(); self.walls.len()];
        self.evaluate_using(
            arm,
            stiffness,
            shift,
            &mut sample,
            &mut Vec::new(),
            &mut states,
        );
        sample
    }

    /// [`evaluate_shifted`](Self::evaluate_shifted) into `sample` (overwritten), with the
    /// contact's own buffers: no allocation once they have their working size.
    pub fn evaluate_shifted_into(
        &mut self,
        arm: &mut crate::ArmSim,
        stiffness: &[f64],
        shift: &Vector3<f64>,
        sample: &mut ContactSample,
    ) {
        let mut cands = std::mem::take(&mut self.candidates);
        let mut states = std::mem::take(&mut self.states);
        self.evaluate_using(arm, stiffness, shift, sample, &mut cands, &mut states);
        self.candidates = cands;
        self.states = states;
    }

    fn evaluate_using(
        &self,
        arm: &mut crate::ArmSim,
        stiffness: &[f64],
        shift: &Vector3<f64>,
        sample: &mut ContactSample,
        cands: &mut Vec<Candidate>,
        states: &mut [QueryState],
    ) {
        if self.colliders.is_some() {
            arm.world.detect_collisions(&(), &());
        }
        let pose = arm.body_pose(self.tool.body) * self.tool.pose;
        let center = Point3::from(pose.translation.vector);
        let v = arm.world.bodies[arm.body_handle(self.tool.body)]
            .velocity_at_point(to_vec(&center.coords));
        sample.center = center;
        sample.velocity = Vector3::new(v.x, v.y, v.z);
        sample.force = Vector3::zeros();
        sample.contacts.clear();
        sample.narrow_phase.clear();
        for (i, wall) in self.walls.iter().enumerate() {
            if let Some((tool_collider, walls)) = &self.colliders
                && let Some(pair) = arm.world.contact_pair(*tool_collider, walls[i])
            {
                let deepest = pair
                    .manifolds()
                    .iter()
                    .flat_map(|m| m.points.iter())
                    .map(|p| -p.dist)
                    .fold(f64::NEG_INFINITY, f64::max);
                if deepest > 0.0 {
                    sample.narrow_phase.push((i, deepest));
                }
            }
            let Some(mut contact) = ball_contact_using(
                wall,
                &(center - shift),
                self.radius,
                self.model.blend_width,
                self.model.search_depth,
                cands,
                &mut states[i],
            ) else {
                continue;
            };
            contact.point += shift;
            contact.surface_point += shift;
            let k = stiffness.get(i).copied().unwrap_or(wall.contact.stiffness);
            let rb = &arm.world.bodies[arm.body_handle(self.tool.body)];
            let v = rb.velocity_at_point(to_vec(&contact.point.coords));
            let velocity = Vector3::new(v.x, v.y, v.z);
            let force = contact_force(&contact, &wall.contact, k, &velocity, &self.model);
            sample.force += force;
            sample.contacts.push(WallContact {
                wall: i,
                contact,
                force,
                stiffness: k,
            });
        }
    }

    /// Queues the sample's forces on the tool body for the next physics step.
    pub fn apply(&self, arm: &mut crate::ArmSim, sample: &ContactSample) {
        for c in &sample.contacts {
            arm.apply_wrench(crate::arm::AppliedWrench {
                body: self.tool.body,
                force: c.force,
                point: c.contact.point.coords,
                torque: Vector3::zeros(),
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    /// The contact from every triangle whose box meets the full search box (radius + blend +
    /// search depth), found by scanning them all (no BVH), in index order: the query before
    /// the bounded gather, the walk and the one-plane shortcut.
    fn full_search(wall: &Wall, c: &Point3<f64>, r: f64, blend: f64) -> Option<BallContact> {
        let reach = r + blend + default_search();
        let v = Vector3::repeat(reach);
        let (lo, hi) = (c - v, c + v);
        let cands: Vec<Candidate> = (0..wall.triangles.len() as u32)
            .filter(|&t| triangle_meets_box(wall, t, &lo, &hi))
            .map(|tri| {
                let [a, b, d] = wall.triangles[tri as usize].map(|i| wall.vertices[i as usize]);
                let (point, inside) = closest_on_triangle(c, &a, &b, &d);
                Candidate {
                    tri,
                    point,
                    dist: (c - point).norm(),
                    inside,
                }
            })
            .collect();
        contact_from(wall, c, r, blend, reach, &cands)
    }

    /// A flat grid wall: the plane x = 0.4 facing −x, `nz × ny` cells over 0.2 × 0.1 m, two
    /// triangles each.
    fn grid_wall(nz: u32, ny: u32, dir: &Path) -> Wall {
        let mut vertices = Vec::new();
        for i in 0..=nz {
            for j in 0..=ny {
                vertices.push(Point3::new(
                    0.4,
                    -0.05 + 0.1 * f64::from(j) / f64::from(ny),
                    0.4 + 0.2 * f64::from(i) / f64::from(nz),
                ));
            }
        }
        let mut obj = String::new();
        for v in &vertices {
            obj.push_str(&format!("v {:?} {:?} {:?}\n", v.x, v.y, v.z));
        }
        for i in 0..nz {
            for j in 0..ny {
                let a = i * (ny + 1) + j + 1;
                let (b, c, d) = (a + 1, a + ny + 1, a + ny + 2);
                obj.push_str(&format!("f {a} {c} {b}\nf {b} {c} {d}\n"));
            }
        }
        let file = format!("grid_{nz}x{ny}.obj");
        std::fs::write(dir.join(&file), obj).expect("write");
        let text = format!("kind = \"mesh\"\n[mesh]\nfile = \"{file}\"\n");
        crate::wall::load_str(&text, &dir.join("grid.toml")).expect("grid wall")
    }

    /// A fine flat wall (a 100 × 50 grid, 10 000 triangles), a coarse one (10 × 5, 100
    /// triangles: 20 mm × 20 mm cells, a few candidates a query) and the burr: a ball swept
    /// across them, in contact, hovering and through, from one query to the next as a stepper
    /// does, gives the full search's contact: bit for bit through the small boxes; through the
    /// one-plane shortcut, to round-off (1e-12 m) where the centre is over an edge between two
    /// triangles at the same distance.
    #[test]
    fn fast_queries_give_the_full_search_bit_for_bit() {
        let dir = std::env::temp_dir().join(format!("forcetrack-fast-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let fine = grid_wall(100, 50, &dir);
        let coarse = grid_wall(10, 5, &dir);
        let burr = crate::wall::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/walls/burr.toml"),
        )
        .expect("burr");
        let (r, blend) = (0.01, 1e-3);
        for wall in [&fine, &coarse, &burr] {
            let mut state = QueryState::default();
            let mut cands = Vec::new();
            let mut shortcuts = 0;
            let mut recentred = 0;
            for k in 0..10_000 {
                let t = f64::from(k) / 10_000.0;
                // Along the motion over the wall's middle, the depth swinging from 1 cm in
                // front (hovering) to 3 mm behind the surface (through).
                let x = 0.4 - 0.0035 + 0.0065 * (40.0 * t).sin();
                let c = Point3::new(x, 0.003 * (7.0 * t).sin(), 0.45 + 0.1 * t);
                let walk = walk_to_centre(wall, &c, blend, &state);
                let fast = ball_contact_using(
                    wall,
                    &c,
                    r,
                    blend,
                    default_search(),
                    &mut cands,
                    &mut state,
                );
                let full = full_search(wall, &c, r, blend);
                // The shortcut: the centre in the box, or out of it and a new box found
                // around it (its one candidate, the walk's).
                let shortcut = match walk {
                    Walk::InBox(_) => true,
                    Walk::OutOfBox(w) => state.flat.is_some() && cands == [w],
                    Walk::Failed => false,
                };
                recentred += usize::from(matches!(walk, Walk::OutOfBox(_)) && shortcut);
                if !shortcut {
                    assert_eq!(fast, full, "{} at {c:?}", wall.name);
                    continue;
                }
                // The shortcut takes the triangle the centre is over; over an edge of the
                // grid (within round-off) the full search may take the one beside it, at the
                // same distance: the same depth and normal to round-off.
                shortcuts += 1;
                let (a, b) = (fast.expect("touching"), full.expect("touching"));
                assert!((a.depth - b.depth).abs() < 1e-15, "{c:?}");
                assert!(
                    (a.normal.into_inner() - b.normal.into_inner()).norm() < 1e-12,
                    "{c:?}"
                );
                assert!((a.surface_point - b.surface_point).norm() < 1e-12, "{c:?}");
                assert_eq!(a.through, b.through);
            }
            // The flat walls' queries take the shortcut, the coarse one's too (since it is
            // sought from 2 candidates on); the burr's never (its faces' creases).
            // On the flat walls the box moves with the centre without a gather (the path
            // runs 0.1 m, ten times the box's 10-20 mm).
            if std::ptr::eq(wall, &burr) {
                assert_eq!(shortcuts, 0);
            } else {
                assert!(
                    shortcuts > 7_000,
                    "{}: {shortcuts} shortcuts",
                    wall.triangles.len()
                );
                assert!(recentred > 0, "{}: no box moved", wall.triangles.len());
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
