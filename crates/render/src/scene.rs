//! What is drawn: meshes attached to bodies (or to the world), and a per-frame snapshot of
//! poses and overlays. Plain data: no physics types.

use forcetrack_sim::model::{Geometry, RobotModel};
use forcetrack_sim::wall::Wall;
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use crate::mesh::Mesh;

/// A drawable object: a mesh, the body it rides on (`None`: fixed in the world), its pose on
/// that body, and a colour.
#[derive(Debug, Clone)]
pub struct Object {
    /// Index into [`Scene::meshes`].
    pub mesh: usize,
    /// Body index in [`Snapshot::body_poses`], or `None` for world-fixed objects.
    pub body: Option<usize>,
    /// Pose on the body (or in the world).
    pub pose: Isometry3<f64>,
    /// Linear RGBA.
    pub color: [f32; 4],
}

/// The static part of the picture.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    /// Meshes.
    pub meshes: Vec<Mesh>,
    /// Objects.
    pub objects: Vec<Object>,
}

/// One frame's state.
#[derive(Debug, Clone, Default)]
pub struct Snapshot {
    /// Time \[s\].
    pub time: f64,
    /// World pose of every body.
    pub body_poses: Vec<Isometry3<f64>>,
    /// Tool tip (ball surface point) \[m\].
    pub tool_tip: Point3<f64>,
    /// Desired tip position `X_d` \[m\].
    pub desired: Point3<f64>,
    /// Compliant tip target `X_c` \[m\].
    pub compliant: Point3<f64>,
    /// Contact force on the tool \[N, world\].
    pub force: Vector3<f64>,
    /// Measured force along the constrained axis \[N\].
    pub measured_force: f64,
    /// Desired force \[N\].
    pub desired_force: f64,
    /// Adapted stiffness \[N/m\], when defined.
    pub stiffness: Option<f64>,
    /// Recent history `(t, f, f_d)` for the live plot.
    pub history: Vec<(f64, f64, f64)>,
}

fn shape_mesh(g: &Geometry) -> Mesh {
    match g {
        Geometry::Box { size } => Mesh::cuboid(*size),
        Geometry::Cylinder { radius, length } => Mesh::cylinder(*radius, *length, 32),
        Geometry::Sphere { radius } => Mesh::sphere(*radius, 16, 24),
        Geometry::Mesh {
            vertices,
            triangles,
            ..
        } => Mesh::from_triangles(vertices, triangles),
    }
}

fn srgb_to_linear(c: f64) -> f32 {
    (if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }) as f32
}

impl Scene {
    /// The robot's visual geometry and the walls.
    pub fn from_model(model: &RobotModel, walls: &[Wall]) -> Self {
        let mut scene = Scene::default();
        for (b, body) in model.bodies.iter().enumerate() {
            for v in &body.visuals {
                let color = v.rgba.map_or([0.7, 0.7, 0.7, 1.0], |c| {
                    [
                        srgb_to_linear(c[0]),
                        srgb_to_linear(c[1]),
                        srgb_to_linear(c[2]),
                        c[3] as f32,
                    ]
                });
                scene.meshes.push(shape_mesh(&v.geometry));
                scene.objects.push(Object {
                    mesh: scene.meshes.len() - 1,
                    body: Some(b),
                    pose: v.pose,
                    color,
                });
            }
        }
        for w in walls {
            scene
                .meshes
                .push(Mesh::from_triangles(&w.vertices, &w.triangles));
            scene.objects.push(Object {
                mesh: scene.meshes.len() - 1,
                body: None,
                pose: Isometry3::identity(),
                color: [0.55, 0.42, 0.30, 1.0],
            });
        }
        scene
    }

    /// The centre and size of the region to frame: the walls and the robot at `poses`.
    pub fn bounds(&self, poses: &[Isometry3<f64>]) -> (Point3<f64>, f64) {
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        );
        for o in &self.objects {
            let pose = match o.body {
                Some(b) => poses.get(b).copied().unwrap_or_default() * o.pose,
                None => o.pose,
            };
            for p in &self.meshes[o.mesh].positions {
                let w = pose * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                lo = lo.inf(&w.coords);
                hi = hi.sup(&w.coords);
            }
        }
        if !lo.iter().all(|v| v.is_finite()) {
            return (Point3::origin(), 1.0);
        }
        (
            Point3::from((lo + hi) / 2.0),
            (hi - lo).norm().max(0.1) / 2.0,
        )
    }
}

/// The pose of a unit arrow mesh (along +z from the origin) from `from` along `v`.
pub fn arrow_pose(from: &Point3<f64>, v: &Vector3<f64>) -> Isometry3<f64> {
    let rot = UnitQuaternion::rotation_between(&Vector3::z(), v).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    Isometry3::from_parts(from.coords.into(), rot)
}
