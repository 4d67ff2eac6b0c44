//! A run as an MCAP file of ROS 2 messages (`forcetrack run --mcap`, `[log] mcap = true`),
//! for Foxglove, rosbag2 and Rerun: the channels, frames and units are in `docs/mcap.md`.
//!
//! Streamed like `run.csv`: one sample at each row the CSV keeps (`[log] every`), the
//! messages gathered into a chunk in memory that is written whole (its message indexes after
//! it) and flushed to the file once it holds [`CHUNK_BYTES`], so memory stays bounded and a
//! killed run leaves a file whose complete chunks a reader can recover (it has no summary
//! section: `mcap recover`, or a reader that reads the data section linearly). The file is
//! written as `NAME.partial` and renamed when complete, as every output.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use forcetrack_sim::nalgebra::Vector3 as V3;
use forcetrack_sim::runner::Observation;
use forcetrack_sim::scenario::LoadedScenario;
use mcap::records::MessageHeader;

pub mod frames;
pub mod msgs;

use frames::Frames;
use msgs::{
    ColorRgba, Float64, Header, JointState, Marker, MsgType, PoseStamped, Quaternion, StringMsg,
    TfMessage, Time, Transform, Vector3, WrenchStamped,
};

/// What can go wrong writing a run's MCAP.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// The file, or the URDF it embeds, could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The MCAP writer failed (its I/O included).
    #[error("{}: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The writer's error.
        source: mcap::McapError,
    },
    /// A message could not be serialized.
    #[error("{topic}: CDR serialization failed: {source}")]
    Cdr {
        /// The channel.
        topic: &'static str,
        /// The serializer's error.
        source: cdr_encoding::Error,
    },
}

/// The uncompressed size at which a chunk is closed and written \[bytes\].
pub const CHUNK_BYTES: usize = 1 << 20;

/// The force arrow's length per newton of contact force \[m/N\].
pub const ARROW_M_PER_N: f64 = 0.005;

/// The channels, in the order they are created (their ids from 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// `/robot_description`: the URDF, once at t = 0 (latched).
    RobotDescription,
    /// `/tf_static`: the constant transforms, once at t = 0 (latched).
    TfStatic,
    /// `/tf`: the moving links (and the sensor's world-axes frame), each sample.
    Tf,
    /// `/joint_states`.
    JointStates,
    /// `/ft_sensor/wrench`: the sensor's reading in its own axes.
    SensorWrench,
    /// `/ft_sensor/wrench_compensated`: the wrench the controller uses.
    CompensatedWrench,
    /// `/contact/wrench`: the environment's true wrench on the tool.
    ContactWrench,
    /// `/tool/desired_pose`.
    DesiredPose,
    /// `/tool/compliant_pose`.
    CompliantPose,
    /// `/tool/actual_pose`.
    ActualPose,
    /// `/force/measured`: `f_n`.
    Force,
    /// `/force/error`: `e_f_n`.
    ForceError,
    /// `/controller/target_stiffness`: `k_n_per_m` (NaN where undefined).
    TargetStiffness,
    /// `/wall/marker`: the wall's triangles, once at t = 0 (latched).
    WallMarker,
    /// `/contact/force_marker`: the contact force as an arrow, each sample.
    ForceArrow,
}

impl Topic {
    /// Every channel, in declaration order (`Topic::ALL[t as usize] == t`).
    pub const ALL: [Topic; 15] = [
        Topic::RobotDescription,
        Topic::TfStatic,
        Topic::Tf,
        Topic::JointStates,
        Topic::SensorWrench,
        Topic::CompensatedWrench,
        Topic::ContactWrench,
        Topic::DesiredPose,
        Topic::CompliantPose,
        Topic::ActualPose,
        Topic::Force,
        Topic::ForceError,
        Topic::TargetStiffness,
        Topic::WallMarker,
        Topic::ForceArrow,
    ];

    /// The topic name.
    pub fn name(self) -> &'static str {
        match self {
            Topic::RobotDescription => "/robot_description",
            Topic::TfStatic => "/tf_static",
            Topic::Tf => "/tf",
            Topic::JointStates => "/joint_states",
            Topic::SensorWrench => "/ft_sensor/wrench",
            Topic::CompensatedWrench => "/ft_sensor/wrench_compensated",
            Topic::ContactWrench => "/contact/wrench",
            Topic::DesiredPose => "/tool/desired_pose",
            Topic::CompliantPose => "/tool/compliant_pose",
            Topic::ActualPose => "/tool/actual_pose",
            Topic::Force => "/force/measured",
            Topic::ForceError => "/force/error",
            Topic::TargetStiffness => "/controller/target_stiffness",
            Topic::WallMarker => "/wall/marker",
            Topic::ForceArrow => "/contact/force_marker",
        }
    }

    /// The message type.
    pub fn msg_type(self) -> MsgType {
        match self {
            Topic::RobotDescription => MsgType::String,
            Topic::TfStatic | Topic::Tf => MsgType::TfMessage,
            Topic::JointStates => MsgType::JointState,
            Topic::SensorWrench | Topic::CompensatedWrench | Topic::ContactWrench => {
                MsgType::WrenchStamped
            }
            Topic::DesiredPose | Topic::CompliantPose | Topic::ActualPose => MsgType::PoseStamped,
            Topic::Force | Topic::ForceError | Topic::TargetStiffness => MsgType::Float64,
            Topic::WallMarker | Topic::ForceArrow => MsgType::Marker,
        }
    }

    /// Written once, at t = 0, and offered as rosbag2 offers a latched topic (transient
    /// local durability).
    pub fn latched(self) -> bool {
        matches!(
            self,
            Topic::RobotDescription | Topic::TfStatic | Topic::WallMarker
        )
    }
}

/// rosbag2's `offered_qos_profiles` of a reliable topic, transient local (latched) or
/// volatile, as `ros2 bag record` writes them (YAML).
fn qos_profile(latched: bool) -> String {
    let forever = "\n    sec: 2147483647\n    nsec: 4294967295";
    format!(
        "- history: 3\n  depth: 0\n  reliability: 1\n  durability: {}\n  deadline:{forever}\n  lifespan:{forever}\n  liveliness: 1\n  liveliness_lease_duration:{forever}\n  avoid_ros_namespace_conventions: false",
        if latched { 1 } else { 2 }
    )
}

/// A run's MCAP, written as the run goes (see the module's documentation).
pub struct McapLog {
    path: PathBuf,
    partial: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    /// Each topic's channel id and next sequence number, in [`Topic::ALL`]'s order.
    channels: [(u16, u32); Topic::ALL.len()],
    every: usize,
    rows_seen: usize,
    /// Bytes of messages in the open chunk.
    chunk_bytes: usize,
    buf: Vec<u8>,
    joints: Vec<String>,
    velocities: Vec<f64>,
    frames: Frames,
    sensor_frame: usize,
    loaded: LoadedScenario,
    /// The tool's orientation in the task frame (the held one).
    tool_orientation: Quaternion,
    arrow: [Vector3; 2],
}

/// The URDF text of `loaded`'s robot: the bundled arm's, or the file's.
fn urdf_text(loaded: &LoadedScenario) -> Result<String, McapError> {
    if loaded.scenario().robot.urdf.is_none() {
        return Ok(forcetrack_sim::robots::SRS7_URDF.to_string());
    }
    let path = &loaded.model().source;
    std::fs::read_to_string(path).map_err(|source| McapError::Io {
        path: path.clone(),
        source,
    })
}

impl McapLog {
    /// Creates `path.partial` (and its folder) with the channels, the robot description, the
    /// static transforms and the wall, all at t = 0.
    pub fn create(path: &Path, loaded: &LoadedScenario) -> Result<Self, McapError> {
        let io = |source| McapError::Io {
            path: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let mut name = path.file_name().unwrap_or_default().to_os_string();
        name.push(".partial");
        let partial = path.with_file_name(name);
        let file = File::create(&partial).map_err(io)?;
        let options = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(None)
            .chunk_size(None)
            .disable_seeking(true);
        let mcap_err = |source| McapError::Mcap {
            path: path.to_path_buf(),
            source,
        };
        let writer = options
            .create(BufWriter::with_capacity(1 << 16, file))
            .map_err(mcap_err)?;
        let frames = Frames::new(loaded);
        let model = loaded.model();
        let sensor_frame = model
            .frames
            .iter()
            .position(|f| f.name == frames.sensor)
            .unwrap_or(0);
        let tool = frames.task_rotation.inverse() * loaded.orientation();
        let joints = loaded.joint_names();
        let mut log = Self {
            path: path.to_path_buf(),
            partial,
            writer,
            channels: [(0, 0); Topic::ALL.len()],
            every: loaded.scenario().log.every.max(1),
            rows_seen: 0,
            chunk_bytes: 0,
            buf: Vec::with_capacity(4096),
            velocities: vec![0.0; joints.len()],
            joints,
            frames,
            sensor_frame,
            loaded: loaded.clone(),
            tool_orientation: Quaternion::from(&tool),
            arrow: [Vector3::from([0.0; 3]); 2],
        };
        log.add_channels()?;
        log.write_latched()?;
        Ok(log)
    }

    /// The final path (the file is `path.partial` until [`finish`](Self::finish)).
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn mcap_err(&self) -> impl Fn(mcap::McapError) -> McapError + '_ {
        move |source| McapError::Mcap {
            path: self.partial.clone(),
            source,
        }
    }

    /// One channel a topic (the writer keeps one schema per message type).
    fn add_channels(&mut self) -> Result<(), McapError> {
        for (i, topic) in Topic::ALL.into_iter().enumerate() {
            let t = topic.msg_type();
            let schema = self
                .writer
                .add_schema(t.name(), "ros2msg", t.definition().as_bytes())
                .map_err(self.mcap_err())?;
            let metadata = BTreeMap::from([(
                "offered_qos_profiles".to_string(),
                qos_profile(topic.latched()),
            )]);
            let id = self
                .writer
                .add_channel(schema, topic.name(), "cdr", &metadata)
                .map_err(self.mcap_err())?;
            self.channels[i] = (id, 0);
        }
        Ok(())
    }

    /// Serializes `msg` and writes it on `topic` at `ns`.
    fn write<T: serde::Serialize>(
        &mut self,
        topic: Topic,
        ns: u64,
        msg: &T,
    ) -> Result<(), McapError> {
        encode(&mut self.buf, topic, msg)?;
        self.write_encoded(topic, ns)
    }

    /// The robot description, the static transforms and the wall, at t = 0.
    fn write_latched(&mut self) -> Result<(), McapError> {
        let urdf = urdf_text(&self.loaded)?;
        self.write(Topic::RobotDescription, 0, &StringMsg { data: &urdf })?;
        let tf = TfMessage {
            stamp: Time::from_nanos(0),
            frames: &self.frames.static_pairs,
            poses: &self.frames.static_poses,
        };
        encode(&mut self.buf, Topic::TfStatic, &tf)?;
        self.write_encoded(Topic::TfStatic, 0)?;
        let wall = self.loaded.wall();
        let points: Vec<Vector3> = wall
            .triangles
            .iter()
            .flat_map(|t| t.map(|v| wall.vertices[v as usize].coords.into()))
            .map(|p: [f64; 3]| Vector3::from(p))
            .collect();
        let marker = marker(
            (Time::from_nanos(0), frames::WALL),
            Marker::TRIANGLE_LIST,
            Vector3::from([1.0; 3]),
            ColorRgba {
                r: 0.6,
                g: 0.6,
                b: 0.65,
                a: 1.0,
            },
            &points,
        );
        self.write(Topic::WallMarker, 0, &marker)
    }

    /// Takes the next row (every row of the run; one sample at each row the CSV keeps).
    pub fn push(&mut self, o: &Observation<'_>) -> Result<(), McapError> {
        let keep = self.rows_seen.is_multiple_of(self.every);
        self.rows_seen += 1;
        if !keep {
            return Ok(());
        }
        self.sample(o)?;
        if self.chunk_bytes >= CHUNK_BYTES {
            self.writer.flush().map_err(self.mcap_err())?;
            self.chunk_bytes = 0;
        }
        Ok(())
    }

    /// One sample: every per-sample channel at the row's time.
    fn sample(&mut self, o: &Observation<'_>) -> Result<(), McapError> {
        let r = o.row;
        let ns = (r.t * 1e9).round().max(0.0) as u64;
        let stamp = Time::from_nanos(ns);
        self.joint_states(o, ns, stamp)?;
        let model = std::sync::Arc::clone(self.loaded.model());
        self.frames.update(&model, self.sensor_frame, &r.q);
        let tf = TfMessage {
            stamp,
            frames: &self.frames.moving_pairs,
            poses: &self.frames.moving_poses,
        };
        encode(&mut self.buf, Topic::Tf, &tf)?;
        self.write_encoded(Topic::Tf, ns)?;
        self.wrenches(o, ns, stamp)?;
        self.poses(o, ns, stamp)?;
        let k = r.stiffness.unwrap_or(f64::NAN);
        self.write(Topic::Force, ns, &Float64 { data: r.force })?;
        self.write(
            Topic::ForceError,
            ns,
            &Float64 {
                data: r.force_error,
            },
        )?;
        self.write(Topic::TargetStiffness, ns, &Float64 { data: k })?;
        self.force_arrow(o, ns, stamp)
    }

    /// Writes the message already in `buf` on `topic`.
    fn write_encoded(&mut self, topic: Topic, ns: u64) -> Result<(), McapError> {
        write_buf(
            &mut self.writer,
            &mut self.channels,
            &self.partial,
            topic,
            ns,
            &self.buf,
        )?;
        self.chunk_bytes += self.buf.len();
        Ok(())
    }

    fn joint_states(&mut self, o: &Observation<'_>, ns: u64, stamp: Time) -> Result<(), McapError> {
        o.arm.velocities_into(&mut self.velocities);
        let msg = JointState {
            header: Header {
                stamp,
                frame_id: "",
            },
            name: &self.joints,
            position: &o.row.q,
            velocity: &self.velocities,
            effort: o.motor_torques,
        };
        encode(&mut self.buf, Topic::JointStates, &msg)?;
        self.write_encoded(Topic::JointStates, ns)
    }

    fn wrenches(&mut self, o: &Observation<'_>, ns: u64, stamp: Time) -> Result<(), McapError> {
        let r = o.row;
        for (topic, w) in [
            (Topic::SensorWrench, &r.surface.wrench_sensor),
            (Topic::CompensatedWrench, &r.wrench.compensated),
            (Topic::ContactWrench, &r.wrench.truth),
        ] {
            // The frame borrowed only while the message is encoded, then written.
            let f = &self.frames;
            let frame_id = match topic {
                Topic::SensorWrench => &f.sensor,
                _ => &f.wrench_frame,
            };
            let msg = WrenchStamped {
                header: Header { stamp, frame_id },
                wrench: msgs::Wrench::from(w),
            };
            encode(&mut self.buf, topic, &msg)?;
            self.write_encoded(topic, ns)?;
        }
        Ok(())
    }

    fn poses(&mut self, o: &Observation<'_>, ns: u64, stamp: Time) -> Result<(), McapError> {
        let r = o.row;
        let header = Header {
            stamp,
            frame_id: frames::TASK,
        };
        for (topic, p) in [
            (Topic::DesiredPose, r.desired),
            (Topic::CompliantPose, r.compliant),
            (Topic::ActualPose, r.actual),
        ] {
            let pose = Transform {
                translation: Vector3::from(p),
                rotation: self.tool_orientation,
            };
            self.write(topic, ns, &PoseStamped { header, pose })?;
        }
        Ok(())
    }

    /// The contact force on the tool as an arrow from the contact point (the tool tip out of
    /// contact), [`ARROW_M_PER_N`] long per newton, world frame.
    fn force_arrow(&mut self, o: &Observation<'_>, ns: u64, stamp: Time) -> Result<(), McapError> {
        let r = o.row;
        let start = if r.surface.in_contact {
            V3::from(r.surface.contact_point)
        } else {
            let [ex, ey, ez] = self.loaded.axes().map(|a| a.into_inner());
            ex * r.actual[0] + ey * r.actual[1] + ez * r.actual[2]
        };
        let end = start + o.force * ARROW_M_PER_N;
        self.arrow = [
            Vector3::from(<[f64; 3]>::from(start)),
            Vector3::from(<[f64; 3]>::from(end)),
        ];
        let points = self.arrow;
        let m = marker(
            (stamp, frames::WORLD),
            Marker::ARROW,
            Vector3::from([0.004, 0.01, 0.015]),
            ColorRgba {
                r: 0.9,
                g: 0.2,
                b: 0.1,
                a: 1.0,
            },
            &points,
        );
        self.write(Topic::ForceArrow, ns, &m)
    }

    /// Closes the last chunk, writes the summary and renames `path.partial` to `path`.
    pub fn finish(mut self) -> Result<PathBuf, McapError> {
        self.writer.finish().map_err(self.mcap_err())?;
        let partial = self.partial.clone();
        let path = self.path.clone();
        let mut inner = self.writer.into_inner();
        std::io::Write::flush(&mut inner).map_err(|source| McapError::Io {
            path: partial.clone(),
            source,
        })?;
        drop(inner);
        std::fs::rename(&partial, &path).map_err(|source| McapError::Io {
            path: path.clone(),
            source,
        })?;
        Ok(path)
    }
}

/// Serializes `msg` of `topic` into `buf` ([`msgs::encode`]).
fn encode<T: serde::Serialize>(buf: &mut Vec<u8>, topic: Topic, msg: &T) -> Result<(), McapError> {
    msgs::encode(buf, msg).map_err(|source| McapError::Cdr {
        topic: topic.name(),
        source,
    })
}

/// Writes the message in `buf` on `topic`'s channel at `ns`, with the channel's next
/// sequence number (`channels` in [`Topic::ALL`]'s order).
fn write_buf(
    writer: &mut mcap::Writer<BufWriter<File>>,
    channels: &mut [(u16, u32); Topic::ALL.len()],
    partial: &Path,
    topic: Topic,
    ns: u64,
    buf: &[u8],
) -> Result<(), McapError> {
    let (channel_id, sequence) = channels[topic as usize];
    channels[topic as usize].1 = sequence.wrapping_add(1);
    let header = MessageHeader {
        channel_id,
        sequence,
        log_time: ns,
        publish_time: ns,
    };
    writer
        .write_to_known_channel(&header, buf)
        .map_err(|source| McapError::Mcap {
            path: partial.to_path_buf(),
            source,
        })
}

/// A marker of `kind` in namespace `forcetrack`, id 0, at its frame's origin.
fn marker<'a>(
    (stamp, frame_id): (Time, &'a str),
    kind: i32,
    scale: Vector3,
    color: ColorRgba,
    points: &'a [Vector3],
) -> Marker<'a> {
    Marker {
        header: Header { stamp, frame_id },
        ns: "forcetrack",
        id: 0,
        kind,
        action: 0,
        pose: Transform {
            translation: Vector3::from([0.0; 3]),
            rotation: Quaternion::IDENTITY,
        },
        scale,
        color,
        lifetime: Time { sec: 0, nanosec: 0 },
        frame_locked: false,
        points,
        colors: &[],
        texture_resource: "",
        texture: msgs::CompressedImage::default(),
        uv_coordinates: &[],
        text: "",
        mesh_resource: "",
        mesh_file: msgs::MeshFile::default(),
        mesh_use_embedded_materials: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The channel table is indexed by `topic as usize`.
    #[test]
    fn topics_are_listed_in_declaration_order() {
        for (i, t) in Topic::ALL.into_iter().enumerate() {
            assert_eq!(t as usize, i, "{}", t.name());
        }
        let latched: Vec<&str> = Topic::ALL
            .into_iter()
            .filter(|t| t.latched())
            .map(Topic::name)
            .collect();
        assert_eq!(
            latched,
            ["/robot_description", "/tf_static", "/wall/marker"]
        );
    }

    #[test]
    fn latched_topics_are_offered_transient_local() {
        assert!(qos_profile(true).contains("durability: 1\n"));
        assert!(qos_profile(false).contains("durability: 2\n"));
    }
}
