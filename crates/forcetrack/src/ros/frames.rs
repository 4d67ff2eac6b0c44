//! The TF tree of a run: the URDF's links (their joints' motion from the logged joint
//! positions, by the model's forward kinematics), the task frame, the wall, the tool centre
//! and the frame the logged wrenches are in.

use forcetrack_sim::model::{KinematicsScratch, RobotModel};
use forcetrack_sim::nalgebra::{
    Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use forcetrack_sim::scenario::LoadedScenario;
use forcetrack_sim::sensor::WrenchFrame;

use super::msgs::Transform;

/// The world frame.
pub const WORLD: &str = "world";
/// The task frame: x along `into_wall`, y along the motion, z across (the CSV's axes).
pub const TASK: &str = "task";
/// The wall's frame (the wall's vertices are world coordinates: the identity).
pub const WALL: &str = "wall";
/// The ball centre's frame (the tool link plus `[tool] offset`).
pub const TOOL_CENTER: &str = "tool_center";

/// A link whose pose in its URDF parent moves with the joints.
struct Moving {
    /// Index in the model's frames of the parent link and of the link.
    parent: usize,
    child: usize,
}

/// The frames of a run and their transforms.
pub struct Frames {
    /// `(parent, child)` of the constant transforms, and the transforms.
    pub static_pairs: Vec<(String, String)>,
    /// The constant transforms, one per pair.
    pub static_poses: Vec<Transform>,
    /// `(parent, child)` of the moving transforms (one `/tf` message per sample).
    pub moving_pairs: Vec<(String, String)>,
    moving: Vec<Moving>,
    /// The sensor frame with world axes, moved with the sensor (the `world` wrench frame).
    sensor_world: Option<usize>,
    /// The moving transforms of the last sample.
    pub moving_poses: Vec<Transform>,
    scratch: KinematicsScratch,
    /// The frame of the logged compensated and true wrenches.
    pub wrench_frame: String,
    /// The F/T sensor's frame (a URDF link).
    pub sensor: String,
    /// The task frame's rotation in the world (columns: the task axes).
    pub task_rotation: UnitQuaternion<f64>,
}

/// The rotation whose columns are the task axes.
fn task_rotation(loaded: &LoadedScenario) -> UnitQuaternion<f64> {
    let [x, y, z] = loaded.axes().map(|a| a.into_inner());
    let m = Matrix3::from_columns(&[x, y, z]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

impl Frames {
    /// The frames of `loaded`'s robot, task, wall and tool.
    pub fn new(loaded: &LoadedScenario) -> Self {
        let model = loaded.model();
        let s = loaded.scenario();
        let mut static_pairs = Vec::new();
        let mut static_poses = Vec::new();
        let mut moving = Vec::new();
        let mut moving_pairs = Vec::new();
        for (i, f) in model.frames.iter().enumerate() {
            let parent = f
                .parent
                .as_ref()
                .and_then(|p| model.frames.iter().position(|g| &g.name == p));
            match parent {
                None => {
                    // The root link: on the root body, fixed to the world.
                    static_pairs.push((WORLD.to_string(), f.name.clone()));
                    static_poses.push(Transform::from(&(model.base_pose * f.pose)));
                }
                Some(p) if model.frames[p].body == f.body => {
                    let rel = model.frames[p].pose.inverse() * f.pose;
                    static_pairs.push((model.frames[p].name.clone(), f.name.clone()));
                    static_poses.push(Transform::from(&rel));
                }
                Some(p) => {
                    moving_pairs.push((model.frames[p].name.clone(), f.name.clone()));
                    moving.push(Moving {
                        parent: p,
                        child: i,
                    });
                }
            }
        }
        let task_rotation = task_rotation(loaded);
        static_pairs.push((WORLD.to_string(), TASK.to_string()));
        static_poses.push(Transform::from(&Isometry3::from_parts(
            Translation3::identity(),
            task_rotation,
        )));
        static_pairs.push((WORLD.to_string(), WALL.to_string()));
        static_poses.push(Transform::from(&Isometry3::identity()));
        let offset = Vector3::from(s.tool.offset);
        static_pairs.push((s.tool.link.clone(), TOOL_CENTER.to_string()));
        static_poses.push(Transform::from(&Isometry3::translation(
            offset.x, offset.y, offset.z,
        )));
        let sensor = s.tool.sensor_link.clone();
        let (wrench_frame, sensor_world) = match s.sensor.frame {
            WrenchFrame::Sensor => (sensor.clone(), None),
            WrenchFrame::Tool => (TOOL_CENTER.to_string(), None),
            WrenchFrame::World => {
                let name = format!("{sensor}_world_axes");
                moving_pairs.push((WORLD.to_string(), name.clone()));
                (name, Some(moving_pairs.len() - 1))
            }
        };
        let n = moving_pairs.len();
        Self {
            static_pairs,
            static_poses,
            moving_pairs,
            moving,
            sensor_world,
            moving_poses: vec![Transform::from(&Isometry3::identity()); n],
            scratch: KinematicsScratch::default(),
            wrench_frame,
            sensor,
            task_rotation,
        }
    }

    /// The moving transforms at joint positions `q` (into [`Frames::moving_poses`]), by the
    /// model's forward kinematics. No allocation after the first call.
    pub fn update(&mut self, model: &RobotModel, sensor_frame: usize, q: &[f64]) {
        if q.len() != model.ndofs() {
            return;
        }
        let poses = model.body_poses_with(q, &mut self.scratch);
        let world = |frame: usize| {
            let f = &model.frames[frame];
            poses[f.body] * f.pose
        };
        for (out, m) in self.moving_poses.iter_mut().zip(&self.moving) {
            *out = Transform::from(&(world(m.parent).inverse() * world(m.child)));
        }
        if let Some(i) = self.sensor_world {
            let origin = world(sensor_frame).translation;
            self.moving_poses[i] =
                Transform::from(&Isometry3::from_parts(origin, UnitQuaternion::identity()));
        }
    }
}
