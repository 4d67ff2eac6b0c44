//! Walls: parametric descriptions and mesh files → triangle meshes (parry), and their files.
//!
//! A wall file is TOML, `kind = "parametric"`, `"cylinder"`, `"sphere"`, `"wave"` or `"mesh"`:
//!
//! ```toml
//! kind = "parametric"
//! name = "burr"
//! [plane]
//! point  = [0.4, 0.0, 0.5]     # a point of the flat surface [m], world frame
//! normal = [-1.0, 0.0, 0.0]    # out of the wall, toward the robot (unit)
//! along  = [0.0, 0.0, 1.0]     # the motion direction (the paper's y), in the plane (unit)
//! length = 0.8                 # extent along `along`, centred on `point` [m]
//! width  = 0.3                 # extent across [m]
//! [feature]                    # optional
//! kind = "burr"                # "burr" (toward the robot) or "indent" (into the wall)
//! depth = 0.01                 # apex height [m]
//! base_width = 0.1             # along `along` [m]
//! center = 0.0                 # apex position along `along`, from `point` [m]
//! [contact]                    # optional, defaults shown
//! stiffness = 1e4              # k_e [N/m]
//! damping = 0.0                # [N·s/m]
//! friction = 0.0               # Coulomb coefficient μ
//! ```
//!
//! ```toml
//! kind = "mesh"
//! name = "burr (OBJ)"
//! [mesh]
//! file = "burr.obj"            # OBJ or STL, relative to this file
//! scale = [1.0, 1.0, 1.0]      # optional
//! translation = [0.0, 0.0, 0.0]  # optional pose of the mesh in the world [m]
//! rpy = [0.0, 0.0, 0.0]          # optional [rad]
//! normals = "auto"               # optional: "auto", "smooth" or "faceted"
//! crease_angle = 30.0            # optional [°]: sharper edges are creases
//! [contact]
//! stiffness = 1e4
//! ```
//!
//! `normals` picks the contact normal of a mesh wall: `"faceted"`, the gradient of the
//! distance to the flat triangles with the concave-corner blending of [`crate::contact`];
//! `"smooth"`, for a mesh that samples a smooth surface, the normal interpolated from per-corner
//! vertex normals at the nearest point (Phong; never across an edge sharper than
//! `crease_angle`), with the depth measured to the Phong-tessellated surface; `"auto"` (the
//! default) takes `"smooth"` when no interior edge is sharper than `crease_angle` and the mesh
//! has at least [`crate::facets::AUTO_MIN_FACES`] planar faces (a flat wall has one, the burr
//! and the indent four: they stay faceted), else `"faceted"`.
//!
//! The curved kinds are exact smooth surfaces: the contact measures the distance to the
//! analytic surface ([`crate::surface`]), in closed form for cylinders and spheres and by a
//! bounded Newton iteration for the wave; they are also tessellated (`chord_error`, the largest
//! distance of a triangle from the surface, default 1e-4 m) for the view, `wall export` and
//! the contact at the patch's rim. They have no 1-D reference model (only the flat
//! parametric wall has).
//!
//! ```toml
//! kind = "cylinder"
//! name = "pipe"
//! [cylinder]
//! axis_point = [0.45, 0.0, 0.5]  # a point of the axis, the middle of the patch along it [m]
//! axis = [0.0, 0.0, 1.0]         # unit axis direction
//! radius = 0.05                  # [m]
//! length = 0.8                   # extent along the axis, centred on axis_point [m]
//! start = [-0.7071067811865476, 0.7071067811865476, 0.0]  # where the arc begins: a unit
//!                                # direction perpendicular to the axis
//! sweep = 90.0                   # the arc's extent [°], counter-clockwise about axis, (0, 360]
//! side = "outside"               # "outside": convex, normals outward; "inside": the inner
//!                                # wall of a pipe, concave, normals toward the axis
//! chord_error = 1e-4             # optional [m]
//! ```
//!
//! ```toml
//! kind = "sphere"
//! name = "dome"
//! [sphere]
//! center = [0.45, 0.0, 0.5]      # [m]
//! radius = 0.05                  # [m]
//! axis = [-1.0, 0.0, 0.0]        # unit, from the centre to the middle of the cap (toward the
//!                                # robot for a dome)
//! half_angle = 60.0              # the cap's half-angle [°], (0, 180]
//! side = "outside"               # optional: "outside" (a dome, convex) or "inside" (a bowl)
//! chord_error = 1e-4             # optional [m]
//! ```
//!
//! ```toml
//! kind = "wave"
//! name = "wave"
//! [plane]                        # the mean plane, as for kind = "parametric"
//! point = [0.4, 0.0, 0.5]
//! normal = [-1.0, 0.0, 0.0]
//! along = [0.0, 0.0, 1.0]
//! length = 0.8
//! width = 0.3
//! [wave]                         # height along normal: amplitude·sin(2π·u/wavelength + phase)
//! amplitude = 0.002              # [m], >= 0
//! wavelength = 0.1               # [m]
//! phase = 0.0                    # optional [rad]
//! direction = [0.0, 0.0, 1.0]    # optional: u's direction, in the plane (default plane.along);
//!                                # u is measured from plane.point
//! chord_error = 1e-4             # optional [m]
//! ```
//!
//! Triangles are wound counter-clockwise seen from the free side (their normals point out of
//! the wall). Mesh files are validated: non-finite vertices, edges shared by more than two
//! triangles (non-manifold) and inconsistent winding are errors; degenerate (zero-area)
//! triangles are removed with a warning. OBJ files are read in full f64 precision.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rapier3d_f64::parry::shape::{TriMesh, TriMeshFlags};

use crate::bvh::TriangleBvh;
use serde::{Deserialize, Serialize};

use crate::convert::to_vec;
use crate::facets::FacetStats;
use crate::mesh::TriangleMesh;
use crate::surface::{Cylinder, SphereCap, Surface, Wave};

use crate::error::{Result, SimError};

/// A triangular burr or indent across the whole width of the wall, along the motion
/// direction: the same description as the 1-D reference model's, so that a wall file and the
/// reference run of a scenario share it (`center` is measured along `plane.along` from
/// `plane.point`).
pub use forcetrack_control::reference::{FeatureKind, TriangularFeature as Feature};

/// The flat plane of a parametric wall.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plane {
    /// A point of the flat surface \[m\].
    pub point: [f64; 3],
    /// Unit normal out of the wall (toward the robot).
    pub normal: [f64; 3],
    /// Unit motion direction in the plane.
    pub along: [f64; 3],
    /// Extent along `along` \[m\].
    pub length: f64,
    /// Extent across \[m\].
    pub width: f64,
}

/// Contact properties of the wall's surface.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactProperties {
    /// Environment stiffness `k_e` \[N/m\]. Default: 1e4 (the paper's).
    #[serde(default = "default_stiffness")]
    pub stiffness: f64,
    /// Normal damping \[N·s/m\]. Default: 0 (the paper's spring-only wall, eq. 4).
    #[serde(default)]
    pub damping: f64,
    /// Coulomb friction coefficient. Default: 0 (the paper's frictionless wall).
    #[serde(default)]
    pub friction: f64,
}

fn default_stiffness() -> f64 {
    1e4
}

impl Default for ContactProperties {
    fn default() -> Self {
        Self {
            stiffness: default_stiffness(),
            damping: 0.0,
            friction: 0.0,
        }
    }
}

/// A mesh file reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshSource {
    /// OBJ or STL file, relative to the wall file.
    pub file: PathBuf,
    /// Per-axis scale. Default: 1.
    #[serde(default = "unit_scale")]
    pub scale: [f64; 3],
    /// Translation of the mesh frame in the world \[m\]. Default: 0.
    #[serde(default)]
    pub translation: [f64; 3],
    /// Roll, pitch, yaw of the mesh frame \[rad\]. Default: 0.
    #[serde(default)]
    pub rpy: [f64; 3],
    /// The contact normal. Default: auto.
    #[serde(default)]
    pub normals: NormalsOption,
    /// Edges sharper than this are creases \[°\] (smooth normals never cross them; auto
    /// stays faceted with one). Default: 30.
    #[serde(default = "default_crease_angle")]
    pub crease_angle: f64,
}

fn unit_scale() -> [f64; 3] {
    [1.0; 3]
}

fn default_crease_angle() -> f64 {
    30.0
}

fn default_chord_error() -> f64 {
    1e-4
}

/// The contact normal a mesh wall asks for (`[mesh] normals`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NormalsOption {
    /// Smooth for a mesh that samples a smooth surface, faceted otherwise (see the module
    /// doc). The default.
    #[default]
    Auto,
    /// Interpolated vertex normals (Phong), not across creases.
    Smooth,
    /// The gradient of the distance to the flat triangles, blended at concave corners.
    Faceted,
}

/// The contact normal a wall uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NormalMode {
    /// Flat triangles: the gradient of the distance, blended at concave corners.
    Faceted,
    /// Vertex normals interpolated at the nearest point (Phong), depth to the
    /// Phong-tessellated surface.
    Smooth,
}

/// Which side of a cylinder or sphere is free (faces the robot).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// Outside: convex. The default.
    #[default]
    Outside,
    /// Inside: concave (a pipe's inner wall, a bowl).
    Inside,
}

/// `[cylinder]` of a `kind = "cylinder"` wall file (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderSpec {
    /// A point of the axis, the middle of the patch along it \[m\].
    pub axis_point: [f64; 3],
    /// Unit axis direction.
    pub axis: [f64; 3],
    /// Radius \[m\].
    pub radius: f64,
    /// Extent along the axis \[m\].
    pub length: f64,
    /// Unit direction perpendicular to the axis where the arc begins.
    pub start: [f64; 3],
    /// The arc's extent \[°\], counter-clockwise about `axis`, in (0, 360].
    pub sweep: f64,
    /// The free side. Default: outside.
    #[serde(default)]
    pub side: Side,
    /// Largest distance of the tessellation from the surface \[m\]. Default: 1e-4.
    #[serde(default = "default_chord_error")]
    pub chord_error: f64,
}

/// `[sphere]` of a `kind = "sphere"` wall file (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereSpec {
    /// Centre \[m\].
    pub center: [f64; 3],
    /// Radius \[m\].
    pub radius: f64,
    /// Unit direction from the centre to the middle of the cap.
    pub axis: [f64; 3],
    /// The cap's half-angle \[°\], in (0, 180].
    pub half_angle: f64,
    /// The free side. Default: outside.
    #[serde(default)]
    pub side: Side,
    /// Largest distance of the tessellation from the surface \[m\]. Default: 1e-4.
    #[serde(default = "default_chord_error")]
    pub chord_error: f64,
}

/// `[wave]` of a `kind = "wave"` wall file (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaveSpec {
    /// Amplitude \[m\], >= 0.
    pub amplitude: f64,
    /// Wavelength \[m\].
    pub wavelength: f64,
    /// Phase \[rad\]. Default: 0.
    #[serde(default)]
    pub phase: f64,
    /// Unit direction in the plane along which the height varies. Default: `plane.along`.
    #[serde(default)]
    pub direction: Option<[f64; 3]>,
    /// Largest distance of the tessellation from the surface \[m\]. Default: 1e-4.
    #[serde(default = "default_chord_error")]
    pub chord_error: f64,
}

/// A wall file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum WallDescription {
    /// A flat plane with an optional triangular feature, generated into a mesh.
    Parametric {
        /// Display name.
        #[serde(default)]
        name: String,
        /// The plane.
        plane: Plane,
        /// An optional burr or indent.
        #[serde(default)]
        feature: Option<Feature>,
        /// Surface contact properties.
        #[serde(default)]
        contact: ContactProperties,
    },
    /// A cylinder patch, convex or concave.
    Cylinder {
        /// Display name.
        #[serde(default)]
        name: String,
        /// The cylinder.
        cylinder: CylinderSpec,
        /// Surface contact properties.
        #[serde(default)]
        contact: ContactProperties,
    },
    /// A spherical cap (a dome, or a bowl).
    Sphere {
        /// Display name.
        #[serde(default)]
        name: String,
        /// The sphere.
        sphere: SphereSpec,
        /// Surface contact properties.
        #[serde(default)]
        contact: ContactProperties,
    },
    /// A sinusoidal wave over a rectangle of a plane.
    Wave {
        /// Display name.
        #[serde(default)]
        name: String,
        /// The mean plane and the rectangle.
        plane: Plane,
        /// The wave.
        wave: WaveSpec,
        /// Surface contact properties.
        #[serde(default)]
        contact: ContactProperties,
    },
    /// A triangle mesh from a file.
    Mesh {
        /// Display name.
        #[serde(default)]
        name: String,
        /// The file and its pose.
        mesh: MeshSource,
        /// Surface contact properties.
        #[serde(default)]
        contact: ContactProperties,
    },
}

/// A loaded wall: world-frame triangles (wound so that normals point out of the wall), the
/// bounding-volume hierarchy over them, and the contact properties.
#[derive(Debug, Clone)]
pub struct Wall {
    /// Display name.
    pub name: String,
    /// The file it came from (`<inline>` when built in code).
    pub source: PathBuf,
    /// The hierarchy over [`Wall::triangles`] that finds the triangles near the ball (a
    /// parry mesh is built only for Rapier's narrow phase: [`Wall::collider_mesh`]).
    pub bvh: TriangleBvh,
    /// Vertices \[m\], world frame (duplicates merged, as parry's `MERGE_DUPLICATE_VERTICES`
    /// would).
    pub vertices: Vec<Point3<f64>>,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
    /// Unit outward normal of each triangle.
    pub normals: Vec<Unit<Vector3<f64>>>,
    /// For each triangle edge (`[v0v1, v1v2, v2v0]`): whether it is a crease — on the mesh
    /// boundary or between triangles of different planes (not an internal edge of a face).
    pub creases: Vec<[bool; 3]>,
    /// Contact properties.
    pub contact: ContactProperties,
    /// The parametric description, when there is one (for 1-D reference runs).
    pub parametric: Option<(Plane, Option<Feature>)>,
    /// Non-fatal findings (repaired triangles, …).
    pub warnings: Vec<String>,
    /// The exact smooth surface of a curved wall (`cylinder`, `sphere`, `wave`): the contact
    /// measures the distance to it; `None` for the flat parametric and the mesh walls.
    pub surface: Option<Surface>,
    /// The contact normal used on the triangles.
    pub normal_mode: NormalMode,
    /// Why that normal mode (the `auto` criterion's finding, or the option).
    pub normal_reason: String,
    /// The smooth mode's per-corner vertex normals (`[facets::corner_normals]`); empty when
    /// faceted.
    pub corner_normals: Vec<[Unit<Vector3<f64>>; 3]>,
    /// Facet statistics (dihedral angles, planar faces, curvature estimate).
    pub stats: FacetStats,
    /// The crease angle \[rad\] of the statistics and the smooth normals.
    pub crease_angle: f64,
    /// For each triangle edge, the triangle across it ([`crate::facets::NO_NEIGHBOUR`] on
    /// the boundary): the contact walks them from the last contact's triangle.
    pub neighbours: Vec<[u32; 3]>,
}

fn wall_err(file: &Path, field: &str, message: impl Into<String>) -> SimError {
    SimError::Wall {
        file: file.to_path_buf(),
        field: field.to_string(),
        message: message.into(),
    }
}

fn unit(file: &Path, field: &str, v: [f64; 3]) -> Result<Unit<Vector3<f64>>> {
    let v = Vector3::from(v);
    if !v.iter().all(|c| c.is_finite()) {
        return Err(wall_err(file, field, "must be finite"));
    }
    if (v.norm() - 1.0).abs() > 1e-9 {
        return Err(wall_err(
            file,
            field,
            format!("must be a unit vector (norm {})", v.norm()),
        ));
    }
    Ok(Unit::new_normalize(v))
}

fn positive(file: &Path, field: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(wall_err(
            file,
            field,
            format!("must be finite and > 0, got {v}"),
        ))
    }
}

fn non_negative(file: &Path, field: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(wall_err(
            file,
            field,
            format!("must be finite and >= 0, got {v}"),
        ))
    }
}

impl ContactProperties {
    fn validate(&self, file: &Path) -> Result<()> {
        positive(file, "contact.stiffness", self.stiffness)?;
        non_negative(file, "contact.damping", self.damping)?;
        non_negative(file, "contact.friction", self.friction)?;
        Ok(())
    }
}

/// Reads and builds a wall file.
pub fn load(path: &Path) -> Result<Wall> {
    let (description, _): (WallDescription, String) = crate::error::read_toml(path, wall_err)?;
    build(&description, path)
}

/// Parses and builds a wall from the text of a wall file; `path` names it in errors and
/// anchors relative paths (as if the text were read from there).
pub fn load_str(text: &str, path: &Path) -> Result<Wall> {
    let description: WallDescription = crate::error::parse_toml(text, path, wall_err)?;
    build(&description, path)
}

/// Builds a wall from its description; `source` names it in errors and anchors relative paths.
pub fn build(description: &WallDescription, source: &Path) -> Result<Wall> {
    match description {
        WallDescription::Parametric {
            name,
            plane,
            feature,
            contact,
        } => {
            contact.validate(source)?;
            let (vertices, triangles) = generate(plane, feature.as_ref(), source)?;
            let shape = Shape {
                parametric: Some((*plane, *feature)),
                ..Shape::faceted("parametric: flat triangles")
            };
            finish(name, source, vertices, triangles, *contact, shape)
        }
        WallDescription::Cylinder {
            name,
            cylinder,
            contact,
        } => {
            contact.validate(source)?;
            let surface = cylinder_surface(cylinder, source)?;
            build_surface(
                name,
                source,
                surface,
                cylinder.chord_error,
                "cylinder",
                *contact,
            )
        }
        WallDescription::Sphere {
            name,
            sphere,
            contact,
        } => {
            contact.validate(source)?;
            let surface = sphere_surface(sphere, source)?;
            build_surface(
                name,
                source,
                surface,
                sphere.chord_error,
                "sphere",
                *contact,
            )
        }
        WallDescription::Wave {
            name,
            plane,
            wave,
            contact,
        } => {
            contact.validate(source)?;
            let surface = wave_surface(plane, wave, source)?;
            build_surface(name, source, surface, wave.chord_error, "wave", *contact)
        }
        WallDescription::Mesh {
            name,
            mesh,
            contact,
        } => {
            contact.validate(source)?;
            build_mesh(name, mesh, *contact, source)
        }
    }
}

/// What [`finish`] needs beyond the triangles: the exact surface, the normal option.
struct Shape {
    parametric: Option<(Plane, Option<Feature>)>,
    surface: Option<Surface>,
    normals: NormalsOption,
    /// Why faceted, when `normals` is `Faceted` by construction (not by the user's option).
    reason: &'static str,
    crease_angle: f64,
    warnings: Vec<String>,
}

impl Shape {
    fn faceted(reason: &'static str) -> Self {
        Self {
            parametric: None,
            surface: None,
            normals: NormalsOption::Faceted,
            reason,
            crease_angle: default_crease_angle().to_radians(),
            warnings: Vec::new(),
        }
    }
}

/// Most triangles a curved wall's tessellation may have (a finer `chord_error` is refused).
const MAX_TESSELLATION: usize = 4_000_000;

/// A curved wall: the exact surface, tessellated within `chord_error`.
fn build_surface(
    name: &str,
    source: &Path,
    surface: Surface,
    chord_error: f64,
    table: &str,
    contact: ContactProperties,
) -> Result<Wall> {
    let field = format!("{table}.chord_error");
    positive(source, &field, chord_error)?;
    if let Surface::Cylinder(Cylinder { radius, .. }) | Surface::Sphere(SphereCap { radius, .. }) =
        surface
        && chord_error >= radius
    {
        return Err(wall_err(source, &field, "must be smaller than the radius"));
    }
    let (vertices, triangles) = surface.tessellate(chord_error);
    if triangles.len() > MAX_TESSELLATION {
        return Err(wall_err(
            source,
            &field,
            format!(
                "{} triangles: more than {MAX_TESSELLATION}, choose a larger chord_error",
                triangles.len()
            ),
        ));
    }
    let shape = Shape {
        surface: Some(surface),
        ..Shape::faceted(
            "analytic surface: exact normals (the tessellation, faceted, only at the rim)",
        )
    };
    finish(name, source, vertices, triangles, contact, shape)
}

/// A mesh wall: the file read, posed, validated.
fn build_mesh(
    name: &str,
    mesh: &MeshSource,
    contact: ContactProperties,
    source: &Path,
) -> Result<Wall> {
    let base = source.parent().unwrap_or(Path::new("."));
    let file = base.join(&mesh.file);
    if !file.is_file() {
        return Err(wall_err(
            source,
            "mesh.file",
            format!("{} does not exist", file.display()),
        ));
    }
    for (i, s) in mesh.scale.iter().enumerate() {
        if !(s.is_finite() && *s != 0.0) {
            return Err(wall_err(
                source,
                "mesh.scale",
                format!("component {i} must be finite and non-zero"),
            ));
        }
    }
    if !mesh
        .translation
        .iter()
        .chain(&mesh.rpy)
        .all(|v| v.is_finite())
    {
        return Err(wall_err(source, "mesh.translation/rpy", "must be finite"));
    }
    if !(mesh.crease_angle.is_finite() && mesh.crease_angle > 0.0 && mesh.crease_angle < 180.0) {
        return Err(wall_err(
            source,
            "mesh.crease_angle",
            format!("must be in (0, 180) degrees, got {}", mesh.crease_angle),
        ));
    }
    let (local, tris) = read_mesh(&file)
        .map_err(|m| wall_err(source, "mesh.file", format!("{}: {m}", file.display())))?;
    let pose = Isometry3::from_parts(
        Translation3::from(Vector3::from(mesh.translation)),
        UnitQuaternion::from_euler_angles(mesh.rpy[0], mesh.rpy[1], mesh.rpy[2]),
    );
    let s = Vector3::from(mesh.scale);
    let mut vertices: Vec<Point3<f64>> = local
        .iter()
        .map(|p| pose * Point3::from(p.coords.component_mul(&s)))
        .collect();
    // A mirroring scale flips the winding: undo it so normals keep pointing out.
    let mut triangles = tris;
    if s.x * s.y * s.z < 0.0 {
        for t in &mut triangles {
            t.swap(1, 2);
        }
    }
    let (tris, warnings) = validate_mesh(&mut vertices, triangles)
        .map_err(|m| wall_err(source, "mesh.file", format!("{}: {m}", file.display())))?;
    let shape = Shape {
        normals: mesh.normals,
        reason: "",
        crease_angle: mesh.crease_angle.to_radians(),
        warnings,
        ..Shape::faceted("")
    };
    finish(name, source, vertices, tris, contact, shape)
}

fn finite_point(file: &Path, field: &str, p: [f64; 3]) -> Result<Point3<f64>> {
    if p.iter().all(|v| v.is_finite()) {
        Ok(Point3::from(p))
    } else {
        Err(wall_err(file, field, "must be finite"))
    }
}

fn perpendicular_unit(
    file: &Path,
    field: &str,
    v: [f64; 3],
    to: &Unit<Vector3<f64>>,
    to_name: &str,
) -> Result<Unit<Vector3<f64>>> {
    let u = unit(file, field, v)?;
    if u.dot(to).abs() > 1e-9 {
        return Err(wall_err(
            file,
            field,
            format!("must be perpendicular to {to_name}"),
        ));
    }
    Ok(u)
}

fn cylinder_surface(c: &CylinderSpec, file: &Path) -> Result<Surface> {
    let axis = unit(file, "cylinder.axis", c.axis)?;
    let sweep = positive(file, "cylinder.sweep", c.sweep)?;
    if sweep > 360.0 {
        return Err(wall_err(
            file,
            "cylinder.sweep",
            format!("must be <= 360 degrees, got {sweep}"),
        ));
    }
    Ok(Surface::Cylinder(Cylinder {
        axis_point: finite_point(file, "cylinder.axis_point", c.axis_point)?,
        axis,
        radius: positive(file, "cylinder.radius", c.radius)?,
        length: positive(file, "cylinder.length", c.length)?,
        start: perpendicular_unit(file, "cylinder.start", c.start, &axis, "cylinder.axis")?,
        sweep: sweep.to_radians(),
        inside: c.side == Side::Inside,
    }))
}

fn sphere_surface(c: &SphereSpec, file: &Path) -> Result<Surface> {
    let half = positive(file, "sphere.half_angle", c.half_angle)?;
    if half > 180.0 {
        return Err(wall_err(
            file,
            "sphere.half_angle",
            format!("must be <= 180 degrees, got {half}"),
        ));
    }
    Ok(Surface::Sphere(SphereCap {
        center: finite_point(file, "sphere.center", c.center)?,
        radius: positive(file, "sphere.radius", c.radius)?,
        axis: unit(file, "sphere.axis", c.axis)?,
        half_angle: half.to_radians(),
        inside: c.side == Side::Inside,
    }))
}

fn wave_surface(plane: &Plane, w: &WaveSpec, file: &Path) -> Result<Surface> {
    let normal = unit(file, "plane.normal", plane.normal)?;
    let along = perpendicular_unit(file, "plane.along", plane.along, &normal, "plane.normal")?;
    let direction = match w.direction {
        Some(d) => perpendicular_unit(file, "wave.direction", d, &normal, "plane.normal")?,
        None => along,
    };
    if !w.phase.is_finite() {
        return Err(wall_err(file, "wave.phase", "must be finite"));
    }
    Ok(Surface::Wave(Wave {
        point: finite_point(file, "plane.point", plane.point)?,
        normal,
        along,
        length: positive(file, "plane.length", plane.length)?,
        width: positive(file, "plane.width", plane.width)?,
        amplitude: non_negative(file, "wave.amplitude", w.amplitude)?,
        wavelength: positive(file, "wave.wavelength", w.wavelength)?,
        phase: w.phase,
        direction,
    }))
}

/// Generates the parametric wall's vertices and triangles (outward normals).
fn generate(plane: &Plane, feature: Option<&Feature>, file: &Path) -> Result<TriangleMesh> {
    let normal = unit(file, "plane.normal", plane.normal)?;
    let along = unit(file, "plane.along", plane.along)?;
    if normal.dot(&along).abs() > 1e-9 {
        return Err(wall_err(
            file,
            "plane.along",
            "must be perpendicular to plane.normal",
        ));
    }
    let point = Vector3::from(plane.point);
    if !point.iter().all(|v| v.is_finite()) {
        return Err(wall_err(file, "plane.point", "must be finite"));
    }
    let length = positive(file, "plane.length", plane.length)?;
    let width = positive(file, "plane.width", plane.width)?;
    let across = along.cross(&normal);
    // Breakpoints of the profile along `along`, with their heights along `normal`.
    let mut profile: Vec<(f64, f64)> = vec![(-length / 2.0, 0.0)];
    if let Some(f) = feature {
        positive(file, "feature.depth", f.depth)?;
        positive(file, "feature.base_width", f.base_width)?;
        if !f.center.is_finite() {
            return Err(wall_err(file, "feature.center", "must be finite"));
        }
        let (a, c, b) = (
            f.center - f.base_width / 2.0,
            f.center,
            f.center + f.base_width / 2.0,
        );
        if a <= -length / 2.0 || b >= length / 2.0 {
            return Err(wall_err(
                file,
                "feature.center",
                "the feature must lie inside the wall's length",
            ));
        }
        let h = match f.kind {
            FeatureKind::Burr => f.depth,
            FeatureKind::Indent => -f.depth,
        };
        profile.extend([(a, 0.0), (c, h), (b, 0.0)]);
    }
    profile.push((length / 2.0, 0.0));
    let mut vertices = Vec::new();
    for &(s, h) in &profile {
        for w in [-width / 2.0, width / 2.0] {
            vertices.push(Point3::from(
                point + along.into_inner() * s + across * w + normal.into_inner() * h,
            ));
        }
    }
    let mut triangles = Vec::new();
    for i in 0..profile.len() - 1 {
        let (a, b, c, d) = (
            2 * i as u32,
            2 * i as u32 + 1,
            2 * i as u32 + 2,
            2 * i as u32 + 3,
        );
        for t in [[a, c, b], [b, c, d]] {
            // Wind so that the normal points out of the wall (its flat part's normal side).
            let n = (vertices[t[1] as usize] - vertices[t[0] as usize])
                .cross(&(vertices[t[2] as usize] - vertices[t[0] as usize]));
            triangles.push(if n.dot(&normal) > 0.0 {
                t
            } else {
                [t[0], t[2], t[1]]
            });
        }
    }
    Ok((vertices, triangles))
}

/// Checks a mesh: finite vertices, no edge shared by more than two triangles, consistent
/// winding; removes zero-area triangles with a warning.
fn validate_mesh(
    vertices: &mut [Point3<f64>],
    triangles: Vec<[u32; 3]>,
) -> std::result::Result<(Vec<[u32; 3]>, Vec<String>), String> {
    if let Some(i) = vertices
        .iter()
        .position(|v| !v.coords.iter().all(|c| c.is_finite()))
    {
        return Err(format!("vertex {} is not finite", i + 1));
    }
    let n = vertices.len();
    if let Some(t) = triangles
        .iter()
        .find(|t| t.iter().any(|&i| i as usize >= n))
    {
        return Err(format!("triangle {t:?} indexes past the {n} vertices"));
    }
    let extent = vertices.iter().fold(
        (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), v| (lo.inf(&v.coords), hi.sup(&v.coords)),
    );
    let diag = (extent.1 - extent.0).norm();
    let mut warnings = Vec::new();
    let mut kept = Vec::new();
    for (k, t) in triangles.into_iter().enumerate() {
        let [a, b, c] = t.map(|i| vertices[i as usize]);
        if (b - a).cross(&(c - a)).norm() <= 1e-12 * diag * diag {
            warnings.push(format!("triangle {} ({t:?}) has zero area: removed", k + 1));
        } else {
            kept.push(t);
        }
    }
    if kept.is_empty() {
        return Err("no triangle with a non-zero area".into());
    }
    check_edges(vertices, &kept)?;
    Ok((kept, warnings))
}

/// Position classes: equal coordinates (bit for bit), equal class; by sorting.
fn position_classes(vertices: &[Point3<f64>]) -> Vec<u32> {
    let key = |i: usize| {
        let p = vertices[i];
        (p.x.to_bits(), p.y.to_bits(), p.z.to_bits())
    };
    let mut order: Vec<u32> = (0..vertices.len() as u32).collect();
    order.sort_unstable_by_key(|&i| key(i as usize));
    let mut class = vec![0u32; vertices.len()];
    let mut c = 0u32;
    for w in 0..order.len() {
        if w > 0 && key(order[w] as usize) != key(order[w - 1] as usize) {
            c += 1;
        }
        class[order[w] as usize] = c;
    }
    class
}

/// Merges the vertices of equal coordinates, numbered by first use in the triangles (corner
/// by corner) and the unused dropped: what parry's `MERGE_DUPLICATE_VERTICES` makes, without
/// its hash map and without the pseudo-normals that flag also computes.
fn merge_duplicates(
    vertices: &[Point3<f64>],
    triangles: &[[u32; 3]],
) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    let class = position_classes(vertices);
    let mut new_id = vec![u32::MAX; vertices.len()];
    let mut merged = Vec::with_capacity(vertices.len());
    let indices = triangles
        .iter()
        .map(|t| {
            t.map(|i| {
                let c = class[i as usize] as usize;
                if new_id[c] == u32::MAX {
                    new_id[c] = merged.len() as u32;
                    merged.push(vertices[i as usize]);
                }
                new_id[c]
            })
        })
        .collect();
    merged.shrink_to_fit();
    (merged, indices)
}

/// Edges by vertex position (files often duplicate vertices per face): no edge shared by
/// more than two triangles, none run twice in the same direction. Sorting, not hashing: a
/// million triangles in a fraction of a second and a few tens of MB. The error names the
/// first offender in the order of a sequential scan (triangle by triangle, edge by edge).
fn check_edges(vertices: &[Point3<f64>], kept: &[[u32; 3]]) -> std::result::Result<(), String> {
    let class = position_classes(vertices);
    // (directed edge as (from, to) classes, sequential position 3·k + e).
    let mut edges: Vec<(u64, u32)> = Vec::with_capacity(3 * kept.len());
    for (k, t) in kept.iter().enumerate() {
        for e in 0..3 {
            let (a, b) = (class[t[e] as usize], class[t[(e + 1) % 3] as usize]);
            edges.push(((u64::from(a) << 32) | u64::from(b), 3 * k as u32 + e as u32));
        }
    }
    let undirected = |x: u64| {
        let (a, b) = (x >> 32, x & 0xffff_ffff);
        (a.min(b) << 32) | a.max(b)
    };
    let mut by_edge: Vec<(u64, u32)> = edges.iter().map(|&(x, s)| (undirected(x), s)).collect();
    by_edge.sort_unstable();
    // The third triangle on an edge, earliest first.
    let third = by_edge
        .windows(3)
        .filter(|w| w[0].0 == w[2].0)
        .map(|w| w[2].1)
        .min();
    if let Some(s) = third {
        return Err(format!(
            "an edge of triangle {} is shared by more than two triangles (non-manifold)",
            s / 3 + 1
        ));
    }
    drop(by_edge);
    edges.sort_unstable();
    // A directed edge met twice: (where the second is met, the first's triangle).
    let twice = edges
        .windows(2)
        .filter(|w| w[0].0 == w[1].0)
        .map(|w| (w[1].1, w[0].1 / 3))
        .min();
    if let Some((s, other)) = twice {
        return Err(format!(
            "triangles {} and {} run along a shared edge in the same direction: inconsistent winding (wind every triangle counter-clockwise seen from the free side)",
            other + 1,
            s / 3 + 1
        ));
    }
    Ok(())
}

fn finish(
    name: &str,
    source: &Path,
    vertices: Vec<Point3<f64>>,
    triangles: Vec<[u32; 3]>,
    contact: ContactProperties,
    shape: Shape,
) -> Result<Wall> {
    // Duplicates merged (as `FIX_INTERNAL_EDGES` does), without the pseudo-normals: the exact
    // contact never uses them, and they cost a tenth of a million-triangle wall's load and
    // 84 MB. No parry mesh: its BVH (f64 nodes, 128 MB for a million triangles, twice that
    // while it is built) gives way to the compact one of `crate::bvh`; the narrow-phase
    // cross-check builds its own (`Wall::collider_mesh`).
    let (vertices, triangles) = {
        let (input_vertices, input_triangles) = (vertices, triangles);
        merge_duplicates(&input_vertices, &input_triangles)
    };
    if triangles.is_empty() {
        return Err(wall_err(source, "mesh", "no triangles"));
    }
    let mut bvh = TriangleBvh::new(&vertices, &triangles);
    let normals: Vec<Unit<Vector3<f64>>> = triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            Unit::new_normalize((b - a).cross(&(c - a)))
        })
        .collect();
    let neighbours = crate::facets::neighbours(&triangles);
    let creases = crate::facets::creases(&neighbours, &normals);
    bvh.summarize_planes(&vertices, &triangles, &normals, &creases);
    let stats = crate::facets::stats(
        &vertices,
        &triangles,
        &normals,
        &neighbours,
        shape.crease_angle,
    );
    let (smooth, normal_reason) = match shape.normals {
        NormalsOption::Auto => {
            let (smooth, why) = crate::facets::auto_smooth(&stats, shape.crease_angle);
            (smooth, format!("auto: {why}"))
        }
        NormalsOption::Smooth => (true, "smooth (the wall file's option)".to_string()),
        NormalsOption::Faceted if shape.reason.is_empty() => {
            (false, "faceted (the wall file's option)".to_string())
        }
        NormalsOption::Faceted => (false, shape.reason.to_string()),
    };
    let corner_normals = if smooth {
        crate::facets::corner_normals(&vertices, &triangles, &normals, shape.crease_angle)
    } else {
        Vec::new()
    };
    Ok(Wall {
        creases,
        name: if name.is_empty() {
            source
                .file_stem()
                .map_or_else(|| "wall".into(), |s| s.to_string_lossy().into_owned())
        } else {
            name.to_string()
        },
        source: source.to_path_buf(),
        bvh,
        vertices,
        triangles,
        normals,
        contact,
        parametric: shape.parametric,
        warnings: shape.warnings,
        surface: shape.surface,
        normal_mode: if smooth {
            NormalMode::Smooth
        } else {
            NormalMode::Faceted
        },
        normal_reason,
        corner_normals,
        stats,
        crease_angle: shape.crease_angle,
        neighbours,
    })
}

/// Reads an OBJ (in f64) or STL file into vertices and triangles (polygons fanned).
pub fn read_mesh(path: &Path) -> std::result::Result<TriangleMesh, String> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    if ext.as_deref() == Some("obj") {
        let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
        return parse_obj(&text);
    }
    crate::mesh::load(path, &Vector3::repeat(1.0))
}

/// Parses the geometry of an OBJ file (`v` and `f` lines; `f` entries may be `i`, `i/t`,
/// `i/t/n`, `i//n`, negative for relative indices; polygons are fanned).
pub fn parse_obj(text: &str) -> std::result::Result<TriangleMesh, String> {
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for (lineno, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f64> = it
                    .take(3)
                    .map(|s| {
                        s.parse::<f64>().map_err(|_| {
                            format!("line {}: bad vertex coordinate `{s}`", lineno + 1)
                        })
                    })
                    .collect::<std::result::Result<_, _>>()?;
                if c.len() != 3 {
                    return Err(format!("line {}: a vertex needs x y z", lineno + 1));
                }
                vertices.push(Point3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let idx: Vec<u32> = it
                    .map(|s| {
                        let first = s.split('/').next().unwrap_or("");
                        let i: i64 = first
                            .parse()
                            .map_err(|_| format!("line {}: bad face index `{s}`", lineno + 1))?;
                        let n = vertices.len() as i64;
                        let abs = if i < 0 { n + i } else { i - 1 };
                        if abs < 0 || abs >= n {
                            return Err(format!(
                                "line {}: face index {i} out of range (1..={n})",
                                lineno + 1
                            ));
                        }
                        Ok(abs as u32)
                    })
                    .collect::<std::result::Result<_, _>>()?;
                if idx.len() < 3 {
                    return Err(format!(
                        "line {}: a face needs at least 3 vertices",
                        lineno + 1
                    ));
                }
                for k in 1..idx.len() - 1 {
                    triangles.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    if triangles.is_empty() {
        return Err("no faces".into());
    }
    Ok((vertices, triangles))
}

impl Wall {
    /// Where the ray `origin + s·dir` (`dir` unit) first meets the wall, `s ∈ [0, max]` \[m\],
    /// from either side: exact on a curved wall's analytic surface, the mesh's (parry's ray
    /// cast) otherwise.
    pub fn cast_ray(
        &self,
        origin: &Point3<f64>,
        dir: &Unit<Vector3<f64>>,
        max: f64,
    ) -> Option<f64> {
        use rapier3d_f64::parry::query::{Ray, RayCast};
        use rapier3d_f64::parry::shape::Triangle;
        use std::ops::ControlFlow;
        if let Some(surface) = &self.surface {
            return surface.cast_ray(origin, dir, max);
        }
        // Parry's triangle ray cast on every triangle the ray may meet, the nearest hit: what
        // parry's `TriMesh::cast_local_ray` returns, bit for bit.
        let ray = Ray::new(to_vec(&origin.coords), to_vec(&dir.into_inner()));
        let best = std::cell::Cell::new(max);
        self.bvh.traverse(
            |_, b| b.meets_ray(origin, dir, best.get()).then_some(0.0),
            |t| {
                let [a, b, c] =
                    self.triangles[t as usize].map(|i| to_vec(&self.vertices[i as usize].coords));
                if let Some(toi) = Triangle::new(a, b, c).cast_local_ray(&ray, best.get(), false) {
                    best.set(best.get().min(toi));
                }
                ControlFlow::<()>::Continue(())
            },
        );
        (best.get() < max).then_some(best.get())
    }

    /// A parry mesh of the triangles with `FIX_INTERNAL_EDGES` (its pseudo-normals), for a
    /// Rapier collider: the narrow phase's contacts then do not catch on the internal edges
    /// of flat faces. Built on each call (only the narrow-phase cross-check needs one).
    pub fn collider_mesh(&self) -> Result<TriMesh> {
        let vertices = self.vertices.iter().map(|v| to_vec(&v.coords)).collect();
        // The duplicates are merged already: the flag only adds the pseudo-normals.
        TriMesh::with_flags(
            vertices,
            self.triangles.clone(),
            TriMeshFlags::FIX_INTERNAL_EDGES,
        )
        .map_err(|e| {
            wall_err(
                &self.source,
                "mesh",
                format!("parry rejected the mesh: {e:?}"),
            )
        })
    }

    /// The mesh as an OBJ file (17 significant digits: reading it back is exact).
    pub fn to_obj(&self) -> String {
        let mut s = format!(
            "# forcetrack wall '{}', metres, world frame\n# triangles wound counter-clockwise seen from the free side\n",
            self.name
        );
        for v in &self.vertices {
            let _ = writeln!(s, "v {:?} {:?} {:?}", v.x, v.y, v.z);
        }
        for t in &self.triangles {
            let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
        }
        s
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact: the OBJ export writes round-trip digits
mod tests {
    use super::*;

    #[test]
    fn obj_faces_are_fanned_with_relative_and_slashed_indices() {
        let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1/1 2//1 3 4\nf -4 -3 -2\n";
        let (vertices, triangles) = parse_obj(text).expect("valid OBJ");
        assert_eq!(vertices.len(), 4);
        assert_eq!(triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
    }

    #[test]
    fn obj_errors_name_the_line() {
        let e = parse_obj("v 0 0 0\nv 1 0 0\nf 1 2 3\n").expect_err("must fail");
        assert_eq!(e, "line 3: face index 3 out of range (1..=2)");
        let e = parse_obj("v 0 0 x\n").expect_err("must fail");
        assert_eq!(e, "line 1: bad vertex coordinate `x`");
        let e = parse_obj("v 0 0 0\nv 1 0 0\nf 1 2\n").expect_err("must fail");
        assert_eq!(e, "line 3: a face needs at least 3 vertices");
        assert_eq!(parse_obj("v 0 0 0\n").expect_err("must fail"), "no faces");
    }

    #[test]
    fn creases_mark_boundaries_and_folds_not_flat_diagonals() {
        use crate::facets::{creases, neighbours};
        // A unit square in two coplanar triangles: the diagonal (0-2) is internal.
        let up = Vector3::z_axis();
        let nb = neighbours(&[[0, 1, 2], [0, 2, 3]]);
        let c = creases(&nb, &[up, up]);
        assert_eq!(c, vec![[true, true, false], [false, true, true]]);
        // Folded along the diagonal: it becomes a crease.
        let tilted = Unit::new_normalize(Vector3::new(0.0, 0.1, 1.0));
        let c = creases(&nb, &[up, tilted]);
        assert_eq!(c, vec![[true, true, true], [true, true, true]]);
    }

    #[test]
    fn ray_casts_through_the_bvh_match_parrys_trimesh_bit_for_bit() {
        use rapier3d_f64::parry::query::{Ray, RayCast};
        let text = "kind = \"parametric\"\nname = \"burr\"\n[plane]\npoint = [0.4, 0.0, 0.5]\nnormal = [-1.0, 0.0, 0.0]\nalong = [0.0, 0.0, 1.0]\nlength = 0.8\nwidth = 0.3\n[feature]\nkind = \"burr\"\ndepth = 0.01\nbase_width = 0.1\ncenter = 0.0\n";
        let wall = load_str(text, Path::new("burr.toml")).expect("valid wall");
        let parry = wall.collider_mesh().expect("a parry mesh");
        let mut hits = 0;
        for i in 0..40 {
            for j in 0..12 {
                let o = Point3::new(
                    0.3,
                    -0.18 + 0.03 * f64::from(j),
                    0.05 + 0.0225 * f64::from(i),
                );
                let d = Unit::new_normalize(Vector3::new(1.0, 0.1 * f64::from(j % 3) - 0.1, 0.05));
                let ray = Ray::new(to_vec(&o.coords), to_vec(&d.into_inner()));
                let expected = parry.cast_local_ray(&ray, 1.0, false);
                assert_eq!(wall.cast_ray(&o, &d, 1.0), expected, "ray {i}, {j}");
                hits += usize::from(expected.is_some());
            }
        }
        assert!(hits > 300, "{hits} hits");
    }

    #[test]
    fn a_parametric_wall_exports_an_obj_that_reads_back_exactly() {
        let text = "kind = \"parametric\"\nname = \"burr\"\n[plane]\npoint = [0.4, 0.0, 0.5]\nnormal = [-1.0, 0.0, 0.0]\nalong = [0.0, 0.0, 1.0]\nlength = 0.8\nwidth = 0.3\n[feature]\nkind = \"burr\"\ndepth = 0.01\nbase_width = 0.1\ncenter = 0.0\n";
        let wall = load_str(text, Path::new("burr.toml")).expect("valid wall");
        let (vertices, triangles) = parse_obj(&wall.to_obj()).expect("its own OBJ");
        assert_eq!(vertices, wall.vertices);
        assert_eq!(triangles, wall.triangles);
        // The burr's apex stands 1 cm toward the robot (−x) from the plane at x = 0.4.
        let min_x = vertices.iter().map(|v| v.x).fold(f64::INFINITY, f64::min);
        assert!((min_x - 0.39).abs() < 1e-12, "apex at x = {min_x}");
    }
}
