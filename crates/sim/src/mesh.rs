//! Mesh files (STL, OBJ, COLLADA/DAE) → vertices and triangles in f64.

use std::path::Path;

use nalgebra::{Point3, Vector3};

/// Vertices \[m\] and triangles (indices into the vertices).
pub type TriangleMesh = (Vec<Point3<f64>>, Vec<[u32; 3]>);

/// Loads every mesh of a file, merged, with `scale` applied per axis. Fails with a message
/// on unreadable files, unknown formats, empty meshes or out-of-range indices.
pub fn load(path: &Path, scale: &Vector3<f64>) -> Result<TriangleMesh, String> {
    let scene = mesh_loader::Loader::default()
        .load(path)
        .map_err(|e| e.to_string())?;
    merge(&scene, scale)
}

/// [`load`] from the bytes of a file; `name`'s extension gives the format (`.stl`, `.obj`,
/// `.dae`).
pub fn load_bytes(bytes: &[u8], name: &Path, scale: &Vector3<f64>) -> Result<TriangleMesh, String> {
    let scene = mesh_loader::Loader::default()
        .load_from_slice(bytes, name)
        .map_err(|e| e.to_string())?;
    merge(&scene, scale)
}

fn merge(scene: &mesh_loader::Scene, scale: &Vector3<f64>) -> Result<TriangleMesh, String> {
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for mesh in &scene.meshes {
        let base = u32::try_from(vertices.len()).map_err(|_| "too many vertices".to_string())?;
        let n = mesh.vertices.len();
        for v in &mesh.vertices {
            let p = Point3::new(
                f64::from(v[0]) * scale.x,
                f64::from(v[1]) * scale.y,
                f64::from(v[2]) * scale.z,
            );
            if !p.coords.iter().all(|c| c.is_finite()) {
                return Err("non-finite vertex".into());
            }
            vertices.push(p);
        }
        for f in &mesh.faces {
            if f.iter().any(|&i| i as usize >= n) {
                return Err(format!(
                    "face {f:?} indexes past the {n} vertices of mesh '{}'",
                    mesh.name
                ));
            }
            triangles.push([f[0] + base, f[1] + base, f[2] + base]);
        }
    }
    if triangles.is_empty() {
        return Err("no triangles".into());
    }
    Ok((vertices, triangles))
}
