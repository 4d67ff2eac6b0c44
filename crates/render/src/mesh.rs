//! Triangle meshes for drawing, and the tessellation of URDF primitives.

use nalgebra::{Point3, Vector3};

/// A mesh in its own frame: positions, per-vertex normals, triangle indices.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions \[m\].
    pub positions: Vec<[f32; 3]>,
    /// Unit vertex normals.
    pub normals: Vec<[f32; 3]>,
    /// Triangles, counter-clockwise seen from outside.
    pub indices: Vec<u32>,
}

fn f3(v: Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

impl Mesh {
    /// A triangle soup with flat (per-face) normals.
    pub fn from_triangles(vertices: &[Point3<f64>], triangles: &[[u32; 3]]) -> Self {
        let mut m = Mesh::default();
        for t in triangles {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            let n = (b - a).cross(&(c - a));
            let n = if n.norm() > 0.0 {
                n.normalize()
            } else {
                Vector3::z()
            };
            for p in [a, b, c] {
                m.indices.push(m.positions.len() as u32);
                m.positions.push(f3(p.coords));
                m.normals.push(f3(n));
            }
        }
        m
    }

    /// A box of full edge lengths `size`, centred.
    pub fn cuboid(size: Vector3<f64>) -> Self {
        let h = size / 2.0;
        let mut m = Mesh::default();
        let faces: [(Vector3<f64>, Vector3<f64>, Vector3<f64>); 6] = [
            (Vector3::x(), Vector3::y(), Vector3::z()),
            (-Vector3::x(), Vector3::z(), Vector3::y()),
            (Vector3::y(), Vector3::z(), Vector3::x()),
            (-Vector3::y(), Vector3::x(), Vector3::z()),
            (Vector3::z(), Vector3::x(), Vector3::y()),
            (-Vector3::z(), Vector3::y(), Vector3::x()),
        ];
        for (n, u, v) in faces {
            let base = m.positions.len() as u32;
            for (su, sv) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let p = n.component_mul(&h) + u.component_mul(&h) * su + v.component_mul(&h) * sv;
                m.positions.push(f3(p));
                m.normals.push(f3(n));
            }
            m.indices
                .extend([base, base + 1, base + 2, base, base + 2, base + 3]);
        }
        m
    }

    /// A cylinder along z, centred, with `segments` around.
    pub fn cylinder(radius: f64, length: f64, segments: u32) -> Self {
        let mut m = Mesh::default();
        let h = length / 2.0;
        let ring = |k: u32| {
            let a = 2.0 * std::f64::consts::PI * f64::from(k) / f64::from(segments);
            Vector3::new(a.cos(), a.sin(), 0.0)
        };
        // Side.
        for k in 0..segments {
            let (d0, d1) = (ring(k), ring(k + 1));
            let base = m.positions.len() as u32;
            for (d, z) in [(d0, -h), (d1, -h), (d1, h), (d0, h)] {
                m.positions.push(f3(d * radius + Vector3::z() * z));
                m.normals.push(f3(d));
            }
            m.indices
                .extend([base, base + 1, base + 2, base, base + 2, base + 3]);
        }
        // Caps.
        for (z, n) in [(h, 1.0), (-h, -1.0)] {
            let c = m.positions.len() as u32;
            m.positions.push(f3(Vector3::z() * z));
            m.normals.push([0.0, 0.0, n as f32]);
            for k in 0..segments {
                m.positions.push(f3(ring(k) * radius + Vector3::z() * z));
                m.normals.push([0.0, 0.0, n as f32]);
            }
            for k in 0..segments {
                let (a, b) = (c + 1 + k, c + 1 + (k + 1) % segments);
                if n > 0.0 {
                    m.indices.extend([c, a, b]);
                } else {
                    m.indices.extend([c, b, a]);
                }
            }
        }
        m
    }

    /// A cone along +z from its base circle at z = 0 to its apex at z = `length`.
    pub fn cone(radius: f64, length: f64, segments: u32) -> Self {
        let mut m = Mesh::default();
        let slant = (radius * radius + length * length).sqrt();
        for k in 0..segments {
            let a0 = 2.0 * std::f64::consts::PI * f64::from(k) / f64::from(segments);
            let a1 = 2.0 * std::f64::consts::PI * f64::from(k + 1) / f64::from(segments);
            let base = m.positions.len() as u32;
            for a in [a0, a1] {
                m.positions
                    .push(f3(Vector3::new(a.cos() * radius, a.sin() * radius, 0.0)));
                m.normals.push(f3(Vector3::new(
                    a.cos() * length / slant,
                    a.sin() * length / slant,
                    radius / slant,
                )));
            }
            let am = 0.5 * (a0 + a1);
            m.positions.push(f3(Vector3::z() * length));
            m.normals.push(f3(Vector3::new(
                am.cos() * length / slant,
                am.sin() * length / slant,
                radius / slant,
            )));
            m.indices.extend([base, base + 1, base + 2]);
            // Base.
            let b = m.positions.len() as u32;
            for p in [
                Vector3::zeros(),
                Vector3::new(a1.cos() * radius, a1.sin() * radius, 0.0),
                Vector3::new(a0.cos() * radius, a0.sin() * radius, 0.0),
            ] {
                m.positions.push(f3(p));
                m.normals.push([0.0, 0.0, -1.0]);
            }
            m.indices.extend([b, b + 1, b + 2]);
        }
        m
    }

    /// A UV sphere, centred.
    pub fn sphere(radius: f64, stacks: u32, slices: u32) -> Self {
        let mut m = Mesh::default();
        for i in 0..=stacks {
            let th = std::f64::consts::PI * f64::from(i) / f64::from(stacks);
            for j in 0..=slices {
                let ph = 2.0 * std::f64::consts::PI * f64::from(j) / f64::from(slices);
                let n = Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                m.positions.push(f3(n * radius));
                m.normals.push(f3(n));
            }
        }
        for i in 0..stacks {
            for j in 0..slices {
                let a = i * (slices + 1) + j;
                let b = a + slices + 1;
                m.indices.extend([a, b, a + 1, a + 1, b, b + 1]);
            }
        }
        m
    }
}
