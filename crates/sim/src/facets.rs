//! What a triangle mesh says about the surface it samples: edge neighbours (by sorting, no
//! hash map: a million triangles in a fraction of a second), creases, dihedral angles, planar
//! faces, a curvature estimate, and the vertex normals of smooth ("Phong") shading.
//!
//! A mesh wall's contact normal is either the faceted one (the gradient of the distance to
//! the flat triangles, [`crate::contact`]) or, for a mesh that samples a smooth surface, the
//! *smooth* one: the normal interpolated at the nearest point's barycentric coordinates from
//! per-corner vertex normals. A corner's normal is the corner-angle-weighted mean of the face
//! normals around its vertex that are within the crease angle of its own face, so that the
//! shading never averages across a crease.

use nalgebra::{Point3, Unit, Vector3};

/// No neighbour across an edge (a boundary edge, or one shared by more than two triangles).
pub const NO_NEIGHBOUR: u32 = u32::MAX;

/// For each triangle edge (`[v0v1, v1v2, v2v0]`), the triangle on the other side, or
/// [`NO_NEIGHBOUR`].
pub fn neighbours(triangles: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let mut edges: Vec<(u64, u32)> = Vec::with_capacity(3 * triangles.len());
    for (k, t) in triangles.iter().enumerate() {
        for e in 0..3 {
            let (a, b) = (t[e], t[(e + 1) % 3]);
            let key = (u64::from(a.min(b)) << 32) | u64::from(a.max(b));
            edges.push((key, 3 * k as u32 + e as u32));
        }
    }
    edges.sort_unstable();
    let mut out = vec![[NO_NEIGHBOUR; 3]; triangles.len()];
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j].0 == edges[i].0 {
            j += 1;
        }
        if j - i == 2 {
            let (x, y) = (edges[i].1, edges[i + 1].1);
            out[(x / 3) as usize][(x % 3) as usize] = y / 3;
            out[(y / 3) as usize][(y % 3) as usize] = x / 3;
        }
        i = j;
    }
    out
}

/// Marks the crease edges: boundary edges and edges between non-coplanar triangles (normals
/// differing by more than 1e-12 in their dot product).
pub fn creases(neighbours: &[[u32; 3]], normals: &[Unit<Vector3<f64>>]) -> Vec<[bool; 3]> {
    neighbours
        .iter()
        .enumerate()
        .map(|(k, nb)| {
            nb.map(|o| {
                o == NO_NEIGHBOUR
                    || (o as usize != k && normals[o as usize].dot(&normals[k]) < 1.0 - 1e-12)
            })
        })
        .collect()
}

/// The dihedral angle between two unit normals \[rad\] (0 for coplanar triangles).
pub fn dihedral(a: &Unit<Vector3<f64>>, b: &Unit<Vector3<f64>>) -> f64 {
    // atan2 of |a×b| and a·b: accurate for small angles, unlike acos.
    a.cross(b).norm().atan2(a.dot(b))
}

/// Facet statistics of a mesh.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FacetStats {
    /// Edges shared by two triangles.
    pub interior_edges: usize,
    /// Interior edges whose dihedral angle exceeds the crease angle.
    pub sharp_edges: usize,
    /// Interior edges between non-coplanar triangles.
    pub bent_edges: usize,
    /// Largest dihedral angle over the interior edges \[rad\].
    pub max_dihedral: f64,
    /// Median dihedral angle over the bent edges \[rad\] (0 when none is bent).
    pub median_dihedral: f64,
    /// Planar faces: connected sets of coplanar triangles.
    pub faces: usize,
    /// Curvature estimate over the bent edges, dihedral angle / distance between the two
    /// triangles' centroids \[1/m\]: (min, median, max); zeros when none is bent.
    pub curvature: (f64, f64, f64),
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// Facet statistics of the mesh, with `crease_angle` \[rad\] telling sharp edges.
pub fn stats(
    vertices: &[Point3<f64>],
    triangles: &[[u32; 3]],
    normals: &[Unit<Vector3<f64>>],
    neighbours: &[[u32; 3]],
    crease_angle: f64,
) -> FacetStats {
    let centroid = |k: usize| {
        let [a, b, c] = triangles[k].map(|i| vertices[i as usize].coords);
        (a + b + c) / 3.0
    };
    let mut s = FacetStats::default();
    let mut angles = Vec::new();
    let mut curvatures = Vec::new();
    // Union-find over the coplanar (non-bent) interior edges: the planar faces.
    let mut parent: Vec<u32> = (0..triangles.len() as u32).collect();
    fn root(parent: &mut [u32], mut i: u32) -> u32 {
        while parent[i as usize] != i {
            parent[i as usize] = parent[parent[i as usize] as usize];
            i = parent[i as usize];
        }
        i
    }
    for (k, nb) in neighbours.iter().enumerate() {
        for &o in nb {
            if o == NO_NEIGHBOUR || (o as usize) < k {
                continue;
            }
            s.interior_edges += 1;
            let angle = dihedral(&normals[k], &normals[o as usize]);
            s.max_dihedral = s.max_dihedral.max(angle);
            if angle > crease_angle {
                s.sharp_edges += 1;
            }
            if normals[o as usize].dot(&normals[k]) < 1.0 - 1e-12 {
                s.bent_edges += 1;
                angles.push(angle);
                let gap = (centroid(k) - centroid(o as usize)).norm();
                curvatures.push(if gap > 0.0 { angle / gap } else { 0.0 });
            } else {
                let (a, b) = (root(&mut parent, k as u32), root(&mut parent, o));
                parent[a as usize] = b;
            }
        }
    }
    s.faces = (0..triangles.len() as u32)
        .filter(|&k| root(&mut parent, k) == k)
        .count();
    s.median_dihedral = median(&mut angles);
    if !curvatures.is_empty() {
        let lo = curvatures.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = curvatures.iter().copied().fold(0.0, f64::max);
        s.curvature = (lo, median(&mut curvatures), hi);
    }
    s
}

/// Fewest planar faces for `normals = "auto"` to take a mesh as sampling a smooth surface.
pub const AUTO_MIN_FACES: usize = 16;

/// `normals = "auto"`: whether the mesh samples a smooth surface, and why. Smooth when no
/// interior edge is sharper than the crease angle and the mesh has at least
/// [`AUTO_MIN_FACES`] planar faces (a sampled curved surface has many small faces; a flat
/// wall has one, the burr and the indent four).
pub fn auto_smooth(s: &FacetStats, crease_angle: f64) -> (bool, String) {
    let deg = |a: f64| a.to_degrees();
    if s.sharp_edges > 0 {
        (
            false,
            format!(
                "{} edges are sharper than the crease angle {:.1}° (max {:.2}°): a faceted shape",
                s.sharp_edges,
                deg(crease_angle),
                deg(s.max_dihedral)
            ),
        )
    } else if s.faces < AUTO_MIN_FACES {
        (
            false,
            format!(
                "{} planar faces (< {AUTO_MIN_FACES}): a faceted shape, not a sampled curved surface",
                s.faces
            ),
        )
    } else {
        (
            true,
            format!(
                "{} planar faces, no edge sharper than {:.1}° (max {:.2}°): a sampled smooth surface",
                s.faces,
                deg(crease_angle),
                deg(s.max_dihedral)
            ),
        )
    }
}

/// Per-corner vertex normals: for corner `(t, i)`, the mean of the normals of the triangles
/// around vertex `triangles[t][i]` within `crease_angle` of `t`'s, each weighted by its corner
/// angle at the vertex (Thürmer & Wüthrich's angle weighting: independent of how the faces
/// are split into triangles).
pub fn corner_normals(
    vertices: &[Point3<f64>],
    triangles: &[[u32; 3]],
    normals: &[Unit<Vector3<f64>>],
    crease_angle: f64,
) -> Vec<[Unit<Vector3<f64>>; 3]> {
    // Triangles around each vertex (compressed rows).
    let mut start = vec![0u32; vertices.len() + 1];
    for t in triangles {
        for &v in t {
            start[v as usize + 1] += 1;
        }
    }
    for i in 0..vertices.len() {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut around = vec![(0u32, 0.0f64); 3 * triangles.len()];
    for (k, t) in triangles.iter().enumerate() {
        for i in 0..3 {
            let [p, a, b] = [t[i], t[(i + 1) % 3], t[(i + 2) % 3]].map(|j| vertices[j as usize]);
            let angle = (a - p).angle(&(b - p));
            let slot = &mut fill[t[i] as usize];
            around[*slot as usize] = (k as u32, angle);
            *slot += 1;
        }
    }
    let cos_crease = crease_angle.cos();
    triangles
        .iter()
        .enumerate()
        .map(|(k, t)| {
            t.map(|v| {
                let rows = &around[start[v as usize] as usize..start[v as usize + 1] as usize];
                let sum: Vector3<f64> = rows
                    .iter()
                    .filter(|(o, _)| normals[*o as usize].dot(&normals[k]) >= cos_crease)
                    .map(|(o, w)| normals[*o as usize].into_inner() * *w)
                    .sum();
                Unit::try_new(sum, 1e-300).unwrap_or(normals[k])
            })
        })
        .collect()
}

/// Barycentric coordinates of `p` (a point of the triangle's plane) in triangle `abc`.
pub fn barycentric(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>) -> [f64; 3] {
    let (v0, v1, v2) = (b - a, c - a, p - a);
    let (d00, d01, d11) = (v0.dot(&v0), v0.dot(&v1), v1.dot(&v1));
    let (d20, d21) = (v2.dot(&v0), v2.dot(&v1));
    let denom = d00 * d11 - d01 * d01;
    let v = (d11 * d20 - d01 * d21) / denom;
    let w = (d00 * d21 - d01 * d20) / denom;
    [1.0 - v - w, v, w]
}

/// The Phong normal at barycentric coordinates `l` from the corner normals `n`.
pub fn phong_normal(l: &[f64; 3], n: &[Unit<Vector3<f64>>; 3]) -> Vector3<f64> {
    n[0].into_inner() * l[0] + n[1].into_inner() * l[1] + n[2].into_inner() * l[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbours_pair_shared_edges_and_leave_boundaries() {
        let nb = neighbours(&[[0, 1, 2], [0, 2, 3]]);
        assert_eq!(
            nb,
            vec![
                [NO_NEIGHBOUR, NO_NEIGHBOUR, 1],
                [0, NO_NEIGHBOUR, NO_NEIGHBOUR]
            ]
        );
    }

    #[test]
    fn barycentric_coordinates_rebuild_the_point() {
        let (a, b, c) = (
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
            Point3::new(0.0, 3.0, 0.0),
        );
        let l = barycentric(&Point3::new(0.5, 0.75, 0.0), &a, &b, &c);
        let p = a.coords * l[0] + b.coords * l[1] + c.coords * l[2];
        assert!((p - Vector3::new(0.5, 0.75, 0.0)).norm() < 1e-15);
    }
}
