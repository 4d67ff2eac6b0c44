//! `forcetrack run --mcap`: the file read back with Foxglove's `mcap` crate, every channel
//! decoded from CDR by a deserializer (cdr-encoding's) against the CSV's values, bit for bit;
//! a killed run's partial file readable up to its last complete chunk.

use std::collections::HashMap;
use std::path::Path;

use mcap::read::Options;
use serde::Deserialize;

use crate::{forcetrack, temp_dir};

#[derive(Debug, Deserialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

#[derive(Debug, Deserialize)]
struct Header {
    stamp: Time,
    frame_id: String,
}

#[derive(Debug, Deserialize)]
struct JointState {
    header: Header,
    name: Vec<String>,
    position: Vec<f64>,
    velocity: Vec<f64>,
    effort: Vec<f64>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
struct V3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Debug, Clone, Copy, Deserialize)]
struct Quat {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Debug, Clone, Copy, Deserialize)]
struct Transform {
    translation: V3,
    rotation: Quat,
}

#[derive(Debug, Deserialize)]
struct TransformStamped {
    header: Header,
    child_frame_id: String,
    transform: Transform,
}

#[derive(Debug, Deserialize)]
struct TfMessage {
    transforms: Vec<TransformStamped>,
}

#[derive(Debug, Deserialize)]
struct Wrench {
    force: V3,
    torque: V3,
}

#[derive(Debug, Deserialize)]
struct WrenchStamped {
    header: Header,
    wrench: Wrench,
}

#[derive(Debug, Deserialize)]
struct PoseStamped {
    header: Header,
    pose: Transform,
}

#[derive(Debug, Deserialize)]
struct Float64 {
    data: f64,
}

#[derive(Debug, Deserialize)]
struct StringMsg {
    data: String,
}

/// `visualization_msgs/Marker`, every field, so that decoding it consumes the whole message.
#[derive(Debug, Deserialize)]
#[allow(dead_code)] // Decoded to check the layout; not every field is compared.
struct Marker {
    header: Header,
    ns: String,
    id: i32,
    kind: i32,
    action: i32,
    pose: Transform,
    scale: V3,
    color: [f32; 4],
    lifetime: Time,
    frame_locked: bool,
    points: Vec<V3>,
    colors: Vec<[f32; 4]>,
    texture_resource: String,
    texture: (Header, String, Vec<u8>),
    uv_coordinates: Vec<(f32, f32)>,
    text: String,
    mesh_resource: String,
    mesh_file: (String, Vec<u8>),
    mesh_use_embedded_materials: bool,
}

/// Decodes a ROS 2 CDR message: the little-endian encapsulation header, then the body, whole.
fn decode<T: serde::de::DeserializeOwned>(data: &[u8]) -> T {
    assert_eq!(&data[..4], &[0, 1, 0, 0], "CDR_LE encapsulation header");
    let (v, used) =
        cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(&data[4..]).expect("decodes");
    // The body may end in alignment padding only if the type ends unaligned; ours do not.
    assert_eq!(used, data.len() - 4, "the whole message is consumed");
    v
}

/// The CSV as columns by name (its numbers are in shortest round-trip form: parsing them gives
/// the logged `f64` bit for bit; an empty cell is NaN).
fn csv_columns(path: &Path) -> HashMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(path).expect("run.csv");
    let mut lines = text.lines();
    let names: Vec<String> = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_string)
        .collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for line in lines {
        for (c, cell) in cols.iter_mut().zip(line.split(',')) {
            c.push(if cell.is_empty() {
                f64::NAN
            } else {
                cell.parse().expect("a number")
            });
        }
    }
    names.into_iter().zip(cols).collect()
}

/// The messages of each topic, in file order.
type Topics = HashMap<String, Vec<mcap::Message<'static>>>;

/// The messages of each topic, in file order.
/// `truncated`: the file may lack its end (a killed run's).
fn messages(bytes: &[u8], truncated: bool) -> (Topics, Option<mcap::McapError>) {
    let mut by_topic = Topics::new();
    let stream = if truncated {
        mcap::MessageStream::new_with_options(bytes, Options::IgnoreEndMagic.into())
    } else {
        mcap::MessageStream::new(bytes)
    }
    .expect("a stream");
    for m in stream {
        match m {
            Ok(m) => by_topic.entry(m.channel.topic.clone()).or_default().push(m),
            Err(e) => return (by_topic, Some(e)),
        }
    }
    (by_topic, None)
}

const PER_SAMPLE: [&str; 12] = [
    "/tf",
    "/joint_states",
    "/ft_sensor/wrench",
    "/ft_sensor/wrench_compensated",
    "/contact/wrench",
    "/tool/desired_pose",
    "/tool/compliant_pose",
    "/tool/actual_pose",
    "/force/measured",
    "/force/error",
    "/controller/target_stiffness",
    "/contact/force_marker",
];
const ONCE: [&str; 3] = ["/robot_description", "/tf_static", "/wall/marker"];

fn fig10() -> String {
    format!("{}/assets/scenarios/fig10.toml", env!("CARGO_MANIFEST_DIR"))
}

/// Bit-for-bit equality of a decoded value and the CSV's (NaN equal to NaN).
#[track_caller]
fn same(got: f64, want: f64, what: &str) {
    assert!(
        got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
        "{what}: {got:e} in the MCAP, {want:e} in the CSV"
    );
}

/// The world pose of `frame` composed from the static and one sample's moving transforms.
fn world_pose(
    frame: &str,
    edges: &HashMap<String, (String, Transform)>,
) -> forcetrack::sim::nalgebra::Isometry3<f64> {
    use forcetrack::sim::nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
    let mut pose = Isometry3::identity();
    let mut f = frame.to_string();
    while f != "world" {
        let (parent, t) = edges
            .get(&f)
            .unwrap_or_else(|| panic!("no transform to {f}"));
        let r = t.rotation;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z));
        let p = t.translation;
        pose = Isometry3::from_parts(Translation3::new(p.x, p.y, p.z), q) * pose;
        f = parent.clone();
    }
    pose
}

/// fig10's first 0.3 s with `--mcap`: every channel, with its ROS 2 schema; one message per
/// CSV row on each per-sample channel, one on the latched ones; the joint states, wrenches,
/// poses and scalars equal to the CSV's columns bit for bit, stamped with the row's time; the
/// TF tree puts the tool where the CSV has it.
#[test]
fn run_mcap_holds_every_channel_with_the_csv_values() {
    let dir = temp_dir("mcap-run");
    let out = dir.join("out");
    let file = dir.join("fig10.mcap");
    let (ok, stdout, err) = forcetrack(&[
        "run",
        &fig10(),
        "--quiet",
        "--duration",
        "0.3",
        "--out",
        out.to_str().expect("utf-8"),
        "--mcap",
        file.to_str().expect("utf-8"),
    ]);
    assert!(ok, "{err}");
    assert!(stdout.contains("mcap: "), "{stdout}");
    assert!(!dir.join("fig10.mcap.partial").exists());
    let bytes = std::fs::read(&file).expect("the mcap");
    let summary = mcap::Summary::read(&bytes)
        .expect("a summary")
        .expect("summary section");
    let cols = csv_columns(&out.join("run.csv"));
    let rows = cols["t_s"].len();
    assert_eq!(rows, 300);
    let stats = summary.stats.as_ref().expect("statistics");
    for ch in summary.channels.values() {
        let schema = ch.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "ros2msg", "{}", ch.topic);
        assert_eq!(ch.message_encoding, "cdr");
        assert!(schema.name.contains("/msg/"), "{}", schema.name);
        let want = if ONCE.contains(&ch.topic.as_str()) {
            1
        } else {
            rows as u64
        };
        assert_eq!(stats.channel_message_counts[&ch.id], want, "{}", ch.topic);
    }
    let (msgs, error) = messages(&bytes, false);
    assert!(error.is_none(), "{error:?}");
    let mut topics: Vec<&str> = msgs.keys().map(String::as_str).collect();
    topics.sort_unstable();
    let mut expected: Vec<&str> = PER_SAMPLE.iter().chain(&ONCE).copied().collect();
    expected.sort_unstable();
    assert_eq!(topics, expected);
    check_samples(&msgs, &cols);
    check_latched(&msgs);
    check_tf(&msgs, &cols);
}

/// Each row's messages against the CSV: stamps, joint positions, wrenches, poses, scalars.
fn check_samples(msgs: &Topics, cols: &HashMap<String, Vec<f64>>) {
    for (i, t) in cols["t_s"].iter().enumerate() {
        let ns = (t * 1e9).round() as u64;
        for topic in PER_SAMPLE {
            let m = &msgs[topic][i];
            assert_eq!(
                (m.log_time, m.publish_time, m.sequence),
                (ns, ns, i as u32),
                "{topic}"
            );
        }
        let js: JointState = decode(&msgs["/joint_states"][i].data);
        let stamp = &js.header.stamp;
        assert_eq!(
            u64::from(stamp.nanosec) + 1_000_000_000 * stamp.sec as u64,
            ns
        );
        assert_eq!(js.header.frame_id, "");
        assert_eq!(js.name.len(), 7);
        assert_eq!(js.velocity.len(), js.name.len());
        assert_eq!(js.effort.len(), js.name.len());
        assert!(js.velocity.iter().chain(&js.effort).all(|v| v.is_finite()));
        for (name, q) in js.name.iter().zip(&js.position) {
            same(*q, cols[&format!("q_{name}_rad")][i], name);
        }
        for (topic, kind, frame) in [
            ("/ft_sensor/wrench", "sensor", "ft_sensor"),
            (
                "/ft_sensor/wrench_compensated",
                "comp",
                "ft_sensor_world_axes",
            ),
            ("/contact/wrench", "true", "ft_sensor_world_axes"),
        ] {
            let w: WrenchStamped = decode(&msgs[topic][i].data);
            assert_eq!(w.header.frame_id, frame);
            let v = [w.wrench.force, w.wrench.torque];
            for (j, axis) in ["x", "y", "z"].iter().enumerate() {
                let get = |v: &V3| [v.x, v.y, v.z][j];
                same(get(&v[0]), cols[&format!("f{axis}_{kind}_n")][i], topic);
                same(get(&v[1]), cols[&format!("t{axis}_{kind}_nm")][i], topic);
            }
        }
        for (topic, c) in [
            ("/tool/desired_pose", "_d_m"),
            ("/tool/compliant_pose", "_c_m"),
            ("/tool/actual_pose", "_m"),
        ] {
            let p: PoseStamped = decode(&msgs[topic][i].data);
            assert_eq!(p.header.frame_id, "task");
            let t = p.pose.translation;
            for (axis, v) in [("x", t.x), ("y", t.y), ("z", t.z)] {
                same(v, cols[&format!("{axis}{c}")][i], topic);
            }
        }
        for (topic, c) in [
            ("/force/measured", "f_n"),
            ("/force/error", "e_f_n"),
            ("/controller/target_stiffness", "k_n_per_m"),
        ] {
            let f: Float64 = decode(&msgs[topic][i].data);
            same(f.data, cols[c][i], topic);
        }
        let arrow: Marker = decode(&msgs["/contact/force_marker"][i].data);
        assert_eq!((arrow.kind, arrow.points.len()), (0, 2));
        let len = {
            let [a, b] = [arrow.points[0], arrow.points[1]];
            ((b.x - a.x).powi(2) + (b.y - a.y).powi(2) + (b.z - a.z).powi(2)).sqrt()
        };
        // The true force's magnitude at 5 mm per newton.
        let f = ["fx_true_n", "fy_true_n", "fz_true_n"].map(|c| cols[c][i]);
        let norm = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
        crate::assert_close(len, norm * 0.005, 1e-9, "arrow length");
    }
}

/// The URDF, the static transforms and the wall's triangles, at t = 0.
fn check_latched(msgs: &Topics) {
    let urdf: StringMsg = decode(&msgs["/robot_description"][0].data);
    assert_eq!(urdf.data, forcetrack::sim::robots::SRS7_URDF);
    let wall: Marker = decode(&msgs["/wall/marker"][0].data);
    assert_eq!(wall.kind, 11);
    assert_eq!(wall.header.frame_id, "wall");
    assert!(!wall.points.is_empty() && wall.points.len().is_multiple_of(3));
    let stat: TfMessage = decode(&msgs["/tf_static"][0].data);
    let children: Vec<&str> = stat
        .transforms
        .iter()
        .map(|t| t.child_frame_id.as_str())
        .collect();
    for f in ["task", "wall", "tool_center"] {
        assert!(children.contains(&f), "{children:?}");
    }
    for m in ONCE.map(|t| &msgs[t][0]) {
        assert_eq!(m.log_time, 0);
    }
}

/// The tool centre composed from the TF tree (FK of the logged joints) is the CSV's tip less
/// the ball radius along `into_wall` (world +x in fig10): within 1e-9 m, the FK against
/// Rapier's body poses.
fn check_tf(msgs: &Topics, cols: &HashMap<String, Vec<f64>>) {
    let stat: TfMessage = decode(&msgs["/tf_static"][0].data);
    let mut edges: HashMap<String, (String, Transform)> = HashMap::new();
    for t in stat.transforms {
        edges.insert(t.child_frame_id, (t.header.frame_id, t.transform));
    }
    for i in [0, 150, 299] {
        let tf: TfMessage = decode(&msgs["/tf"][i].data);
        assert!(tf.transforms.len() >= 7);
        let mut e = edges.clone();
        for t in tf.transforms {
            assert_eq!(
                t.header.stamp.nanosec,
                msgs["/tf"][i].log_time as u32 % 1_000_000_000
            );
            e.insert(t.child_frame_id, (t.header.frame_id, t.transform));
        }
        let centre = world_pose("tool_center", &e).translation.vector;
        let task = world_pose("task", &e).rotation;
        // The CSV's task coordinates of the tip: the centre plus one radius into the wall.
        let tip = task.inverse() * (centre + task * forcetrack::sim::nalgebra::Vector3::x() * 0.01);
        for (j, c) in ["x_m", "y_m", "z_m"].iter().enumerate() {
            crate::assert_close(tip[j], cols[*c][i], 1e-9, c);
        }
    }
}

/// `[log] mcap = true` (here through `--set`) writes `run.mcap` in the output folder at the
/// CSV's rate (`every = 4`).
#[test]
fn the_log_key_writes_run_mcap_at_the_csv_rate() {
    let dir = temp_dir("mcap-key");
    let (ok, _, err) = forcetrack(&[
        "run",
        &fig10(),
        "--quiet",
        "--duration",
        "0.1",
        "--out",
        dir.to_str().expect("utf-8"),
        "--set",
        "log.mcap=true",
        "--set",
        "log.every=4",
    ]);
    assert!(ok, "{err}");
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap");
    let (msgs, error) = messages(&bytes, false);
    assert!(error.is_none(), "{error:?}");
    let rows = csv_columns(&dir.join("run.csv"))["t_s"].len();
    assert_eq!(rows, 25);
    for topic in PER_SAMPLE {
        assert_eq!(msgs[topic].len(), rows, "{topic}");
    }
}

/// A run killed (SIGKILL: no handler runs) leaves `NAME.mcap.partial` without a summary: read
/// linearly it yields every message of its complete chunks (whole samples: a chunk closes
/// between two), then, this reader reading an uncompressed chunk record by record, the
/// complete messages of the chunk the kill cut (a last sample perhaps partial), then at most
/// an error where the file ends.
#[test]
fn a_killed_run_leaves_its_complete_chunks_readable() {
    let dir = temp_dir("mcap-kill");
    let root = env!("CARGO_MANIFEST_DIR");
    let text = std::fs::read_to_string(fig10())
        .expect("fig10")
        .replace("duration = 10.0", "duration = 600.0")
        .replace("../walls/", &format!("{root}/assets/walls/"));
    let scenario = dir.join("long.toml");
    std::fs::write(&scenario, text).expect("write");
    let file = dir.join("long.mcap");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_forcetrack"))
        .args(["run", scenario.to_str().expect("utf-8"), "--quiet", "--out"])
        .arg(dir.join("out"))
        .arg("--mcap")
        .arg(&file)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    let partial = dir.join("long.mcap.partial");
    let started = std::time::Instant::now();
    while std::fs::metadata(&partial).map_or(0, |m| m.len()) < 3 << 20 {
        assert!(started.elapsed().as_secs() < 120, "no chunks within 120 s");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().expect("SIGKILL");
    child.wait().expect("wait");
    assert!(!file.exists());
    let bytes = std::fs::read(&partial).expect("the partial file");
    assert!(mcap::Summary::read(&bytes).map_or(true, |s| s.is_none()));
    let (msgs, _cut) = messages(&bytes, true);
    let counts = PER_SAMPLE.map(|t| msgs.get(t).map_or(0, Vec::len));
    let (n, most) = (counts.iter().min(), counts.iter().max());
    let (n, most) = (*n.expect("topics"), *most.expect("topics"));
    assert!(n > 500, "{n} samples recovered");
    assert!(most - n <= 1, "whole samples but the last: {counts:?}");
    for topic in PER_SAMPLE {
        let m = &msgs[topic];
        assert!(m.iter().enumerate().all(|(i, m)| m.sequence == i as u32));
        assert!(m.windows(2).all(|w| w[0].log_time < w[1].log_time));
    }
    for m in &msgs["/joint_states"] {
        let js: JointState = decode(&m.data);
        assert!(js.position.iter().all(|q| q.is_finite()));
    }
}
