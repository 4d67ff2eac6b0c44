//! A compact bounding-volume hierarchy over a wall's triangles: 32-byte nodes with `f32`
//! boxes rounded outward (every box holds its triangles' exact `f64` boxes), leaves of up to
//! [`LEAF_SIZE`] triangle indices, built by median splits in a fraction of a second.
//!
//! A million-triangle wall's tree takes about 21 MB (parry's `TriMesh` BVH, in `f64` with
//! its build buffers, held 128 MB and peaked at more than twice that). The queries here are
//! conservative: a node is entered whenever its box might meet the query, and the callers
//! decide on each triangle with exact `f64` arithmetic, so that the answers do not depend on
//! the tree's shape (the contact sorts its candidates by triangle index).

use std::ops::ControlFlow;

use nalgebra::{Point3, Vector3};

/// Most triangles in a leaf.
pub const LEAF_SIZE: usize = 4;

/// Deepest pending-node stack of a traversal: each split halves its range, so a tree over at
/// most 2³² triangles is at most 33 levels deep, and a depth-first walk holds one pending
/// sibling per level.
const STACK: usize = 64;

/// A node's box, `f32` rounded outward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeBox {
    /// Lowest corner.
    pub lo: [f32; 3],
    /// Highest corner.
    pub hi: [f32; 3],
}

impl NodeBox {
    const EMPTY: NodeBox = NodeBox {
        lo: [f32::INFINITY; 3],
        hi: [f32::NEG_INFINITY; 3],
    };

    fn grow(&mut self, p: &Point3<f64>) {
        for k in 0..3 {
            self.lo[k] = self.lo[k].min(down(p[k]));
            self.hi[k] = self.hi[k].max(up(p[k]));
        }
    }

    fn union(&self, o: &NodeBox) -> NodeBox {
        let mut b = *self;
        for k in 0..3 {
            b.lo[k] = b.lo[k].min(o.lo[k]);
            b.hi[k] = b.hi[k].max(o.hi[k]);
        }
        b
    }

    /// Whether the box meets the box `[lo, hi]` (boundaries included).
    pub fn meets(&self, lo: &Point3<f64>, hi: &Point3<f64>) -> bool {
        (0..3).all(|k| f64::from(self.lo[k]) <= hi[k] && f64::from(self.hi[k]) >= lo[k])
    }

    /// The squared distance from `p` to the box (0 inside).
    pub fn distance_squared(&self, p: &Point3<f64>) -> f64 {
        (0..3)
            .map(|k| {
                let d = (f64::from(self.lo[k]) - p[k])
                    .max(p[k] - f64::from(self.hi[k]))
                    .max(0.0);
                d * d
            })
            .sum()
    }

    /// Whether the ray `origin + s·dir` might meet the box for some `s ∈ [0, max]` (a slab
    /// test with a relative slack: it may say yes to a near miss, never no to a hit).
    pub fn meets_ray(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max: f64) -> bool {
        let (mut t0, mut t1) = (0.0f64, max);
        for k in 0..3 {
            let (lo, hi) = (f64::from(self.lo[k]), f64::from(self.hi[k]));
            if dir[k] == 0.0 {
                if origin[k] < lo || origin[k] > hi {
                    return false;
                }
                continue;
            }
            let (a, b) = ((lo - origin[k]) / dir[k], (hi - origin[k]) / dir[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        t0 <= t1 + 1e-9 * (t0.abs() + t1.abs()) + 1e-12
    }
}

/// The largest `f32` not above `x`.
fn down(x: f64) -> f32 {
    let f = x as f32;
    if f64::from(f) > x { f.next_down() } else { f }
}

/// The smallest `f32` not below `x`.
fn up(x: f64) -> f32 {
    let f = x as f32;
    if f64::from(f) < x { f.next_up() } else { f }
}

/// The nodes of the tree over `n` triangles: ranges are halved until they fit in a leaf.
fn node_count(n: usize) -> usize {
    match n {
        0 => 0,
        n if n <= LEAF_SIZE => 1,
        n => 1 + node_count(n / 2) + node_count(n - n / 2),
    }
}

/// A node: a leaf (`count > 0`: `order[first..first + count]`) or an inner node (`count == 0`:
/// its left child follows it, its right child is node `first`).
#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: NodeBox,
    first: u32,
    count: u32,
}

/// The tree over a mesh's triangles (see the module doc).
#[derive(Debug, Clone, Default)]
pub struct TriangleBvh {
    nodes: Vec<Node>,
    /// Triangle indices, leaf by leaf.
    order: Vec<u32>,
    /// Per node, when its triangles are all crease-free with one normal (bit for bit): see
    /// [`TriangleBvh::plane`]. Empty until [`TriangleBvh::summarize_planes`].
    planes: Vec<NodePlane>,
}

/// A node's plane summary: a triangle of it whose normal all its triangles share, bit for
/// bit, none with a crease edge ([`NO_PLANE`] otherwise), and the range of `v·n` over the
/// subtree's vertices (computed as `v.coords.dot(&n)`).
#[derive(Debug, Clone, Copy)]
struct NodePlane {
    triangle: u32,
    range: [f64; 2],
}

/// [`NodePlane::triangle`] of a node whose triangles are not one crease-free plane.
const NO_PLANE: u32 = u32::MAX;

/// What the build reads: the triangles, their vertices and centroids.
struct Build<'a> {
    vertices: &'a [Point3<f64>],
    triangles: &'a [[u32; 3]],
    centroids: Vec<[f32; 3]>,
}

impl TriangleBvh {
    /// Builds the tree over `triangles` (indices into `vertices`, all in range: checked by
    /// the wall's validation); an empty tree for no triangles.
    pub fn new(vertices: &[Point3<f64>], triangles: &[[u32; 3]]) -> Self {
        let centroids = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| vertices[i as usize].coords);
                let m = (a + b + c) / 3.0;
                [m.x as f32, m.y as f32, m.z as f32]
            })
            .collect();
        let build = Build {
            vertices,
            triangles,
            centroids,
        };
        let mut bvh = TriangleBvh {
            nodes: Vec::with_capacity(node_count(triangles.len())),
            order: (0..triangles.len() as u32).collect(),
            planes: Vec::new(),
        };
        if !triangles.is_empty() {
            bvh.build_range(&build, 0, triangles.len());
        }
        debug_assert_eq!(bvh.nodes.len(), node_count(triangles.len()));
        bvh
    }

    /// Builds the subtree over `order[start..end]` at the end of `nodes`; returns its box.
    fn build_range(&mut self, b: &Build, start: usize, end: usize) -> NodeBox {
        let index = self.nodes.len();
        self.nodes.push(Node {
            bounds: NodeBox::EMPTY,
            first: start as u32,
            count: (end - start) as u32,
        });
        let bounds = if end - start <= LEAF_SIZE {
            let mut bounds = NodeBox::EMPTY;
            for &t in &self.order[start..end] {
                for &v in &b.triangles[t as usize] {
                    bounds.grow(&b.vertices[v as usize]);
                }
            }
            bounds
        } else {
            // Split at the median centroid along the centroids' widest axis.
            let mut spread = NodeBox::EMPTY;
            for &t in &self.order[start..end] {
                for (k, &c) in b.centroids[t as usize].iter().enumerate() {
                    spread.lo[k] = spread.lo[k].min(c);
                    spread.hi[k] = spread.hi[k].max(c);
                }
            }
            let axis = (0..3)
                .max_by(|&i, &j| {
                    (spread.hi[i] - spread.lo[i]).total_cmp(&(spread.hi[j] - spread.lo[j]))
                })
                .unwrap_or(0);
            let mid = start + (end - start) / 2;
            self.order[start..end].select_nth_unstable_by(mid - start, |&x, &y| {
                b.centroids[x as usize][axis].total_cmp(&b.centroids[y as usize][axis])
            });
            let left = self.build_range(b, start, mid);
            let right_index = self.nodes.len();
            let right = self.build_range(b, mid, end);
            self.nodes[index].first = right_index as u32;
            self.nodes[index].count = 0;
            left.union(&right)
        };
        self.nodes[index].bounds = bounds;
        bounds
    }

    /// Heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>()
            + self.order.capacity() * 4
            + self.planes.capacity() * std::mem::size_of::<NodePlane>()
    }

    /// Computes the per-node plane summaries (see [`TriangleBvh::plane`]) from the mesh's
    /// triangles, their unit normals and crease flags (all indexed as the tree's triangles).
    pub fn summarize_planes(
        &mut self,
        vertices: &[Point3<f64>],
        triangles: &[[u32; 3]],
        normals: &[nalgebra::Unit<Vector3<f64>>],
        creases: &[[bool; 3]],
    ) {
        let none = NodePlane {
            triangle: NO_PLANE,
            range: [0.0; 2],
        };
        let same = |a: u32, b: u32| {
            let (x, y) = (normals[a as usize], normals[b as usize]);
            (0..3).all(|k| x[k].to_bits() == y[k].to_bits())
        };
        let mut planes = vec![none; self.nodes.len()];
        // Children come after their parent: a reverse sweep sees them first.
        for i in (0..self.nodes.len()).rev() {
            let node = self.nodes[i];
            planes[i] = if node.count > 0 {
                let ts = &self.order[node.first as usize..(node.first + node.count) as usize];
                let t0 = ts[0];
                let n = normals[t0 as usize].into_inner();
                if ts
                    .iter()
                    .all(|&t| same(t, t0) && creases[t as usize] == [false; 3])
                {
                    let mut range = [f64::INFINITY, f64::NEG_INFINITY];
                    for &t in ts {
                        for &v in &triangles[t as usize] {
                            let h = vertices[v as usize].coords.dot(&n);
                            range = [range[0].min(h), range[1].max(h)];
                        }
                    }
                    NodePlane {
                        triangle: t0,
                        range,
                    }
                } else {
                    none
                }
            } else {
                let (l, r) = (planes[i + 1], planes[node.first as usize]);
                if l.triangle != NO_PLANE && r.triangle != NO_PLANE && same(l.triangle, r.triangle)
                {
                    NodePlane {
                        triangle: l.triangle,
                        range: [l.range[0].min(r.range[0]), l.range[1].max(r.range[1])],
                    }
                } else {
                    none
                }
            };
        }
        self.planes = planes;
    }

    /// Node `index`'s plane summary, when [`TriangleBvh::summarize_planes`] found its
    /// triangles all crease-free with one normal: a triangle of it (whose normal they share)
    /// and the range of `v·n` over their vertices.
    pub fn plane(&self, index: usize) -> Option<(u32, [f64; 2])> {
        self.planes
            .get(index)
            .filter(|p| p.triangle != NO_PLANE)
            .map(|p| (p.triangle, p.range))
    }

    /// Walks the tree depth first: enters a node when `enter` says yes (a key) to its index
    /// and box, and calls `leaf` on each triangle of an entered leaf until it breaks (that
    /// value is returned). Of an inner node's children, the one `enter` ranks nearer (a
    /// smaller key) goes first. Allocates nothing.
    pub fn traverse<B>(
        &self,
        mut enter: impl FnMut(usize, &NodeBox) -> Option<f64>,
        mut leaf: impl FnMut(u32) -> ControlFlow<B>,
    ) -> Option<B> {
        let mut stack = [0u32; STACK];
        let mut len = 0;
        if self
            .nodes
            .first()
            .is_some_and(|n| enter(0, &n.bounds).is_some())
        {
            stack[0] = 0;
            len = 1;
        }
        while len > 0 {
            len -= 1;
            let node = &self.nodes[stack[len] as usize];
            if node.count > 0 {
                let (first, count) = (node.first as usize, node.count as usize);
                for &t in &self.order[first..first + count] {
                    if let ControlFlow::Break(b) = leaf(t) {
                        return Some(b);
                    }
                }
                continue;
            }
            let (l, r) = (stack[len] + 1, node.first);
            let kl = enter(l as usize, &self.nodes[l as usize].bounds);
            let kr = enter(r as usize, &self.nodes[r as usize].bounds);
            // Pushed last, popped first: the nearer child.
            let order = match (kl, kr) {
                (Some(a), Some(b)) if b < a => [Some(l), Some(r)],
                (kl, kr) => [kr.map(|_| r), kl.map(|_| l)],
            };
            for n in order.into_iter().flatten() {
                stack[len] = n;
                len += 1;
            }
        }
        None
    }

    /// Calls `f` on each triangle in a leaf whose box meets the box `[lo, hi]`, until it
    /// breaks (see [`TriangleBvh::traverse`]).
    pub fn in_box<B>(
        &self,
        lo: &Point3<f64>,
        hi: &Point3<f64>,
        f: impl FnMut(u32) -> ControlFlow<B>,
    ) -> Option<B> {
        self.traverse(|_, b| b.meets(lo, hi).then_some(0.0), f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grid of `n × n` unit squares, two triangles each, in the plane z = 0.
    fn grid(n: u32) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
        let v = (0..=n)
            .flat_map(|i| (0..=n).map(move |j| Point3::new(f64::from(i), f64::from(j), 0.0)))
            .collect();
        let mut t = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let a = i * (n + 1) + j;
                t.push([a, a + n + 1, a + 1]);
                t.push([a + 1, a + n + 1, a + n + 2]);
            }
        }
        (v, t)
    }

    #[test]
    fn a_box_query_finds_every_triangle_whose_box_meets_it() {
        let (v, t) = grid(20);
        let bvh = TriangleBvh::new(&v, &t);
        assert_eq!(bvh.nodes.len(), node_count(t.len()));
        assert_eq!(bvh.nodes.capacity(), bvh.nodes.len());
        let (lo, hi) = (Point3::new(3.5, 7.2, -1.0), Point3::new(6.0, 9.9, 1.0));
        let mut found = Vec::new();
        bvh.in_box(&lo, &hi, |i| {
            found.push(i);
            ControlFlow::<()>::Continue(())
        });
        found.sort_unstable();
        let meets = |i: u32| {
            let p = t[i as usize].map(|k| v[k as usize]);
            (0..3).all(|k| {
                p.iter().map(|q| q[k]).fold(f64::INFINITY, f64::min) <= hi[k]
                    && p.iter().map(|q| q[k]).fold(f64::NEG_INFINITY, f64::max) >= lo[k]
            })
        };
        let expected: Vec<u32> = (0..t.len() as u32).filter(|&i| meets(i)).collect();
        // The leaves' triangles: a superset, each once.
        assert!(found.windows(2).all(|w| w[0] < w[1]));
        let exact: Vec<u32> = found.iter().copied().filter(|&i| meets(i)).collect();
        assert_eq!(exact, expected);
    }

    #[test]
    fn boxes_round_outward_and_a_traversal_stops_when_asked() {
        assert!(f64::from(down(0.1)) <= 0.1 && f64::from(up(0.1)) >= 0.1);
        assert!(f64::from(down(-0.1)) <= -0.1 && f64::from(up(-0.1)) >= -0.1);
        let (v, t) = grid(8);
        let bvh = TriangleBvh::new(&v, &t);
        let first = bvh.traverse(|_, _| Some(0.0), ControlFlow::Break);
        assert!(first.is_some_and(|i| (i as usize) < t.len()));
        assert_eq!(
            TriangleBvh::new(&v, &[]).in_box(&v[0], &v[0], ControlFlow::Break),
            None
        );
    }
}
