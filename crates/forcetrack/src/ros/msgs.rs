//! The ROS 2 messages a run's MCAP holds: their layouts as serde structs (field order and
//! types exactly those of the `.msg` files, so that CDR serializes them as a ROS 2 node
//! would), their definitions as rosbag2 stores them (schema encoding `ros2msg`: the type's
//! text, then each type it uses after a line of 80 `=` and `MSG: pkg/Type`), and the CDR
//! encoding with its 4-byte encapsulation header.
//!
//! The definitions are ROS 2 Humble's and Jazzy's (the same for these types), comments
//! dropped. A reader decodes a message from the definition stored beside it, not from a ROS
//! installation.

use serde::Serialize;
use serde::ser::SerializeStruct;

/// The encapsulation header of a little-endian plain CDR payload (`CDR_LE`, options 0), the
/// first four bytes of every ROS 2 message.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Encodes `msg` into `buf` (cleared first): the encapsulation header, then the message in
/// little-endian CDR, aligned from the byte after the header (as ROS 2's Fast CDR does).
pub fn encode<T: Serialize>(buf: &mut Vec<u8>, msg: &T) -> Result<(), cdr_encoding::Error> {
    buf.clear();
    buf.extend_from_slice(&CDR_LE_HEADER);
    // The serializer counts its alignment from its own first byte: the one after the header.
    cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut *buf, msg)
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

impl Time {
    /// The time of `ns` nanoseconds (seconds saturated at `i32::MAX`).
    pub fn from_nanos(ns: u64) -> Self {
        Self {
            sec: i32::try_from(ns / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Header<'a> {
    /// The time stamp (sim time).
    pub stamp: Time,
    /// The frame the data are in.
    pub frame_id: &'a str,
}

/// `sensor_msgs/msg/JointState`.
#[derive(Debug, Serialize)]
pub struct JointState<'a> {
    /// Header (no frame).
    pub header: Header<'a>,
    /// Joint names.
    pub name: &'a [String],
    /// Positions \[rad or m\].
    pub position: &'a [f64],
    /// Velocities \[rad/s or m/s\].
    pub velocity: &'a [f64],
    /// Efforts \[N·m or N\].
    pub effort: &'a [f64],
}

/// `geometry_msgs/msg/Vector3` (also the layout of `Point`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl From<[f64; 3]> for Vector3 {
    fn from([x, y, z]: [f64; 3]) -> Self {
        Self { x, y, z }
    }
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    /// No rotation.
    pub const IDENTITY: Self = Self {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };
}

impl From<&forcetrack_sim::nalgebra::UnitQuaternion<f64>> for Quaternion {
    fn from(q: &forcetrack_sim::nalgebra::UnitQuaternion<f64>) -> Self {
        Self {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }
    }
}

/// `geometry_msgs/msg/Transform` (its layout is also `Pose`'s: a point, a quaternion).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Transform {
    /// Translation \[m\].
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

impl From<&forcetrack_sim::nalgebra::Isometry3<f64>> for Transform {
    fn from(p: &forcetrack_sim::nalgebra::Isometry3<f64>) -> Self {
        Self {
            translation: Vector3::from(<[f64; 3]>::from(p.translation.vector)),
            rotation: Quaternion::from(&p.rotation),
        }
    }
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TransformStamped<'a> {
    /// Stamp and parent frame.
    pub header: Header<'a>,
    /// The child frame.
    pub child_frame_id: &'a str,
    /// The child frame's pose in the parent frame.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage` over transforms given as (parent, child) frame names and poses
/// of one stamp, serialized without collecting them.
pub struct TfMessage<'a> {
    /// The stamp of every transform.
    pub stamp: Time,
    /// `(parent, child)` frame names.
    pub frames: &'a [(String, String)],
    /// The child's pose in the parent, one per frame pair.
    pub poses: &'a [Transform],
}

impl Serialize for TfMessage<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        struct Transforms<'b>(&'b TfMessage<'b>);
        impl Serialize for Transforms<'_> {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let m = self.0;
                s.collect_seq(m.frames.iter().zip(m.poses).map(|((parent, child), pose)| {
                    TransformStamped {
                        header: Header {
                            stamp: m.stamp,
                            frame_id: parent,
                        },
                        child_frame_id: child,
                        transform: *pose,
                    }
                }))
            }
        }
        let mut st = s.serialize_struct("TFMessage", 1)?;
        st.serialize_field("transforms", &Transforms(self))?;
        st.end()
    }
}

/// `geometry_msgs/msg/Wrench`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Wrench {
    /// Force \[N\].
    pub force: Vector3,
    /// Torque \[N·m\].
    pub torque: Vector3,
}

impl From<&[f64; 6]> for Wrench {
    fn from(w: &[f64; 6]) -> Self {
        Self {
            force: Vector3::from([w[0], w[1], w[2]]),
            torque: Vector3::from([w[3], w[4], w[5]]),
        }
    }
}

/// `geometry_msgs/msg/WrenchStamped`.
#[derive(Debug, Serialize)]
pub struct WrenchStamped<'a> {
    /// Stamp and the frame of the wrench (axes and the point of the torque).
    pub header: Header<'a>,
    /// The wrench.
    pub wrench: Wrench,
}

/// `geometry_msgs/msg/PoseStamped` (`Pose` has `Transform`'s layout).
#[derive(Debug, Serialize)]
pub struct PoseStamped<'a> {
    /// Stamp and frame.
    pub header: Header<'a>,
    /// The pose: position \[m\], orientation.
    pub pose: Transform,
}

/// `std_msgs/msg/Float64`.
#[derive(Debug, Serialize)]
pub struct Float64 {
    /// The value.
    pub data: f64,
}

/// `std_msgs/msg/String`.
#[derive(Debug, Serialize)]
pub struct StringMsg<'a> {
    /// The text.
    pub data: &'a str,
}

/// `std_msgs/msg/ColorRGBA`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ColorRgba {
    /// Red, 0..1.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Alpha (opacity).
    pub a: f32,
}

/// `visualization_msgs/msg/Marker`, with its texture and mesh fields empty.
#[derive(Debug, Serialize)]
pub struct Marker<'a> {
    /// Stamp and frame.
    pub header: Header<'a>,
    /// Namespace.
    pub ns: &'a str,
    /// Id within the namespace.
    pub id: i32,
    /// [`Marker::ARROW`], [`Marker::TRIANGLE_LIST`], ….
    #[serde(rename = "type")]
    pub kind: i32,
    /// 0: add or modify.
    pub action: i32,
    /// The marker's pose in its frame.
    pub pose: Transform,
    /// Scale (an arrow given by points: shaft diameter, head diameter, head length) \[m\].
    pub scale: Vector3,
    /// Colour.
    pub color: ColorRgba,
    /// `builtin_interfaces/Duration` lifetime (0: forever).
    pub lifetime: Time,
    /// Retransformed into its frame every time step.
    pub frame_locked: bool,
    /// Points (an arrow's start and end, a triangle list's corners) \[m\].
    pub points: &'a [Vector3],
    /// Per-point colours (none).
    pub colors: &'a [ColorRgba],
    /// Unused (empty).
    pub texture_resource: &'a str,
    /// `sensor_msgs/CompressedImage`: unused (empty).
    pub texture: CompressedImage<'a>,
    /// `visualization_msgs/UVCoordinate[]`: unused (empty).
    pub uv_coordinates: &'a [[f32; 2]],
    /// Unused (empty).
    pub text: &'a str,
    /// Unused (empty).
    pub mesh_resource: &'a str,
    /// `visualization_msgs/MeshFile`: unused (empty).
    pub mesh_file: MeshFile<'a>,
    /// Unused.
    pub mesh_use_embedded_materials: bool,
}

impl Marker<'_> {
    /// `type` of an arrow.
    pub const ARROW: i32 = 0;
    /// `type` of a triangle list.
    pub const TRIANGLE_LIST: i32 = 11;
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Debug, Default, Serialize)]
pub struct CompressedImage<'a> {
    /// Header.
    pub header: Header<'a>,
    /// Format.
    pub format: &'a str,
    /// Bytes.
    pub data: &'a [u8],
}

/// `visualization_msgs/msg/MeshFile`.
#[derive(Debug, Default, Serialize)]
pub struct MeshFile<'a> {
    /// File name.
    pub filename: &'a str,
    /// Bytes.
    pub data: &'a [u8],
}

impl Default for Header<'_> {
    fn default() -> Self {
        Self {
            stamp: Time { sec: 0, nanosec: 0 },
            frame_id: "",
        }
    }
}

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const POINT: &str = VECTOR3;
const QUATERNION: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
const TRANSFORM: &str = "Vector3 translation\nQuaternion rotation\n";
const TRANSFORM_STAMPED: &str =
    "std_msgs/Header header\nstring child_frame_id\nTransform transform\n";
const POSE: &str = "Point position\nQuaternion orientation\n";
const WRENCH: &str = "Vector3 force\nVector3 torque\n";
const COLOR: &str = "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n";
const DURATION: &str = TIME;
const MARKER: &str = "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\n\
int32 LINE_STRIP=4\nint32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n\
int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n\
int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n\
std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n\
geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n\
builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n\
std_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\n\
UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\n\
bool mesh_use_embedded_materials\n";
const COMPRESSED_IMAGE: &str = "std_msgs/Header header\nstring format\nuint8[] data\n";
const UV_COORDINATE: &str = "float32 u\nfloat32 v\n";
const MESH_FILE: &str = "string filename\nuint8[] data\n";

/// The definition text of a type and the types it uses, rosbag2's `ros2msg` schema data.
fn definition(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, text) in deps {
        s.push_str(&"=".repeat(80));
        s.push_str("\nMSG: ");
        s.push_str(name);
        s.push('\n');
        s.push_str(text);
    }
    s
}

/// A message type: its schema name (`pkg/msg/Type`) and its `ros2msg` definition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MsgType {
    /// `sensor_msgs/msg/JointState`.
    JointState,
    /// `tf2_msgs/msg/TFMessage`.
    TfMessage,
    /// `std_msgs/msg/String`.
    String,
    /// `geometry_msgs/msg/WrenchStamped`.
    WrenchStamped,
    /// `geometry_msgs/msg/PoseStamped`.
    PoseStamped,
    /// `std_msgs/msg/Float64`.
    Float64,
    /// `visualization_msgs/msg/Marker`.
    Marker,
}

impl MsgType {
    /// The schema name, `pkg/msg/Type`.
    pub fn name(self) -> &'static str {
        match self {
            Self::JointState => "sensor_msgs/msg/JointState",
            Self::TfMessage => "tf2_msgs/msg/TFMessage",
            Self::String => "std_msgs/msg/String",
            Self::WrenchStamped => "geometry_msgs/msg/WrenchStamped",
            Self::PoseStamped => "geometry_msgs/msg/PoseStamped",
            Self::Float64 => "std_msgs/msg/Float64",
            Self::Marker => "visualization_msgs/msg/Marker",
        }
    }

    /// The `ros2msg` definition: the type's fields, then every type it uses.
    pub fn definition(self) -> String {
        let header = ("std_msgs/Header", HEADER);
        let time = ("builtin_interfaces/Time", TIME);
        match self {
            Self::JointState => definition(
                "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
                &[header, time],
            ),
            Self::TfMessage => definition(
                "geometry_msgs/TransformStamped[] transforms\n",
                &[
                    ("geometry_msgs/TransformStamped", TRANSFORM_STAMPED),
                    header,
                    time,
                    ("geometry_msgs/Transform", TRANSFORM),
                    ("geometry_msgs/Vector3", VECTOR3),
                    ("geometry_msgs/Quaternion", QUATERNION),
                ],
            ),
            Self::String => definition("string data\n", &[]),
            Self::WrenchStamped => definition(
                "std_msgs/Header header\nWrench wrench\n",
                &[
                    header,
                    time,
                    ("geometry_msgs/Wrench", WRENCH),
                    ("geometry_msgs/Vector3", VECTOR3),
                ],
            ),
            Self::PoseStamped => definition(
                "std_msgs/Header header\nPose pose\n",
                &[
                    header,
                    time,
                    ("geometry_msgs/Pose", POSE),
                    ("geometry_msgs/Point", POINT),
                    ("geometry_msgs/Quaternion", QUATERNION),
                ],
            ),
            Self::Float64 => definition("float64 data\n", &[]),
            Self::Marker => definition(
                MARKER,
                &[
                    header,
                    time,
                    ("geometry_msgs/Pose", POSE),
                    ("geometry_msgs/Point", POINT),
                    ("geometry_msgs/Quaternion", QUATERNION),
                    ("geometry_msgs/Vector3", VECTOR3),
                    ("std_msgs/ColorRGBA", COLOR),
                    ("builtin_interfaces/Duration", DURATION),
                    ("sensor_msgs/CompressedImage", COMPRESSED_IMAGE),
                    ("visualization_msgs/UVCoordinate", UV_COORDINATE),
                    ("visualization_msgs/MeshFile", MESH_FILE),
                ],
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bytes<T: Serialize>(msg: &T) -> Vec<u8> {
        let mut b = Vec::new();
        encode(&mut b, msg).expect("encodes");
        b
    }

    /// `std_msgs/String "hi"`: header, length 3 (with the NUL), `h i \0`.
    #[test]
    fn a_string_is_its_length_with_the_nul_then_its_bytes() {
        assert_eq!(
            bytes(&StringMsg { data: "hi" }),
            [0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0]
        );
    }

    /// A float64 right after the header sits at offset 0 of the body: no padding.
    #[test]
    fn a_float64_needs_no_padding_after_the_header() {
        let b = bytes(&Float64 { data: 1.5 });
        assert_eq!(b.len(), 12);
        assert_eq!(&b[..4], &CDR_LE_HEADER);
        assert_eq!(&b[4..], &1.5f64.to_le_bytes());
    }

    /// `JointState` with one joint: the header (stamp 8 bytes, frame "" = length 1 + NUL),
    /// then the name sequence, and each float64 sequence's length padded to 8 before its
    /// elements, the alignment counted from the byte after the encapsulation header.
    #[test]
    fn joint_state_pads_its_float64_sequences_to_eight() {
        let names = ["j".to_string()];
        let b = bytes(&JointState {
            header: Header {
                stamp: Time { sec: 1, nanosec: 2 },
                frame_id: "",
            },
            name: &names,
            position: &[0.5],
            velocity: &[],
            effort: &[-2.0],
        });
        let body = &b[4..];
        let mut want = Vec::new();
        want.extend_from_slice(&1i32.to_le_bytes()); // 0: sec
        want.extend_from_slice(&2u32.to_le_bytes()); // 4: nanosec
        want.extend_from_slice(&[1, 0, 0, 0, 0]); // 8: frame_id "" (length 1, NUL)
        want.extend_from_slice(&[0, 0, 0]); // 13: pad to 16
        want.extend_from_slice(&1u32.to_le_bytes()); // 16: one name
        want.extend_from_slice(&[2, 0, 0, 0, b'j', 0]); // 20: "j"
        want.extend_from_slice(&[0, 0]); // 26: pad to 28
        want.extend_from_slice(&1u32.to_le_bytes()); // 28: one position
        want.extend_from_slice(&0.5f64.to_le_bytes()); // 32: (8-aligned)
        want.extend_from_slice(&0u32.to_le_bytes()); // 40: no velocity
        want.extend_from_slice(&1u32.to_le_bytes()); // 44: one effort
        want.extend_from_slice(&(-2.0f64).to_le_bytes()); // 48
        assert_eq!(body, &want[..]);
    }

    /// A transform's stamp, frames and pose in order, the float64s 8-aligned.
    #[test]
    fn a_tf_message_lists_its_transforms() {
        let frames = [("world".to_string(), "base".to_string())];
        let poses = [Transform {
            translation: Vector3::from([1.0, 2.0, 3.0]),
            rotation: Quaternion::IDENTITY,
        }];
        let b = bytes(&TfMessage {
            stamp: Time { sec: 0, nanosec: 7 },
            frames: &frames,
            poses: &poses,
        });
        let body = &b[4..];
        assert_eq!(&body[..4], &1u32.to_le_bytes());
        assert_eq!(&body[8..12], &7u32.to_le_bytes());
        assert_eq!(&body[12..22], b"\x06\0\0\0world\0");
        // 22: pad to 24, child "base" (length 5) to 33, pad to 40, then 7 float64s.
        assert_eq!(&body[24..33], b"\x05\0\0\0base\0");
        assert_eq!(&body[40..48], &1.0f64.to_le_bytes());
        assert_eq!(&body[88..96], &1.0f64.to_le_bytes()); // w
        assert_eq!(body.len(), 96);
    }

    #[test]
    fn definitions_name_their_dependencies_as_rosbag2_does() {
        let d = MsgType::WrenchStamped.definition();
        assert!(d.starts_with("std_msgs/Header header\nWrench wrench\n"));
        assert!(d.contains(&format!("{}\nMSG: geometry_msgs/Wrench\n", "=".repeat(80))));
        assert_eq!(d.matches("MSG: ").count(), 4);
        assert!(!MsgType::Float64.definition().contains("MSG:"));
    }

    #[test]
    fn time_splits_nanoseconds() {
        assert_eq!(
            Time::from_nanos(12_000_000_345),
            Time {
                sec: 12,
                nanosec: 345
            }
        );
    }
}
