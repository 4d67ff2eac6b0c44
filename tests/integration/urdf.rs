//! Loading URDFs: third-party layouts (meshes, `package://`, fixed joints, mimic joints) and
//! malformed input, which must give an error naming the file and the element, never a panic.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use forcetrack::sim::model::{Geometry, JointRole, orientation_error};
use forcetrack::sim::nalgebra::{Isometry3, Matrix3, Vector3};
use forcetrack::sim::urdf::{LoaderOptions, MimicPolicy, load_file, load_str};
use forcetrack::sim::{ArmOptions, ArmSim, SimError};

use crate::{assert_close, temp_dir};

/// An ASCII STL tetrahedron with unit edges along the axes.
const TETRA_STL: &str = "solid t
facet normal 0 0 -1
 outer loop
  vertex 0 0 0
  vertex 1 0 0
  vertex 0 1 0
 endloop
endfacet
facet normal 0 -1 0
 outer loop
  vertex 0 0 0
  vertex 0 0 1
  vertex 1 0 0
 endloop
endfacet
facet normal -1 0 0
 outer loop
  vertex 0 0 0
  vertex 0 1 0
  vertex 0 0 1
 endloop
endfacet
facet normal 1 1 1
 outer loop
  vertex 1 0 0
  vertex 0 0 1
  vertex 0 1 0
 endloop
endfacet
endsolid t
";

/// An OBJ square (two triangles) in the x-y plane, 2 m on a side.
const SQUARE_OBJ: &str = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3\nf 1 3 4\n";

fn inertial(mass: f64, xyz: &str, rpy: &str, d: [f64; 3]) -> String {
    format!(
        r#"<inertial><origin xyz="{xyz}" rpy="{rpy}"/><mass value="{mass}"/><inertia ixx="{}" ixy="0" ixz="0" iyy="{}" iyz="0" izz="{}"/></inertial>"#,
        d[0], d[1], d[2]
    )
}

/// A small arm in a ROS-style package: `<ws>/my_arm_description/{urdf,meshes}`.
fn write_package(ws: &Path) -> PathBuf {
    let pkg = ws.join("my_arm_description");
    std::fs::create_dir_all(pkg.join("urdf")).expect("dir");
    std::fs::create_dir_all(pkg.join("meshes")).expect("dir");
    std::fs::write(pkg.join("meshes/base.stl"), TETRA_STL).expect("write");
    std::fs::write(pkg.join("meshes/plate.obj"), SQUARE_OBJ).expect("write");
    let urdf = format!(
        r#"<?xml version="1.0"?>
<robot name="my_arm">
  <link name="world"/>
  <joint name="world_to_base" type="fixed">
    <parent link="world"/><child link="base_link"/>
    <origin xyz="0 0 0.1"/>
  </joint>
  <link name="base_link">
    <visual><geometry><mesh filename="package://my_arm_description/meshes/base.stl" scale="0.001 0.002 0.003"/></geometry></visual>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="2"/>
  </joint>
  <link name="link1">
    {}
    <collision><geometry><mesh filename="../meshes/plate.obj"/></geometry></collision>
  </link>
  <joint name="link1_to_sensor" type="fixed">
    <parent link="link1"/><child link="sensor"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
  </joint>
  <link name="sensor">{}</link>
  <joint name="j2" type="continuous">
    <parent link="sensor"/><child link="link2"/>
    <origin xyz="0.1 0 0" rpy="0 {FRAC_PI_2} 0"/><axis xyz="0 1 0"/>
  </joint>
  <link name="link2">{}</link>
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/><child link="tip"/>
    <origin xyz="0 0 0.25"/>
  </joint>
  <link name="tip"><collision><geometry><sphere radius="0.01"/></geometry></collision></link>
</robot>
"#,
        inertial(
            2.0,
            "0.1 0 0",
            &format!("0 0 {FRAC_PI_2}"),
            [1e-3, 2e-3, 3e-3]
        ),
        inertial(1.0, "0 0 0", "0 0 0", [1e-3, 1e-3, 1e-3]),
        inertial(0.5, "0 0 0.1", "0 0 0", [2e-3, 2e-3, 1e-4]),
    );
    let path = pkg.join("urdf/arm.urdf");
    std::fs::write(&path, urdf).expect("write");
    path
}

#[test]
fn loads_meshes_fixed_joints_and_package_paths() {
    let ws = temp_dir("pkg");
    let path = write_package(&ws);
    let model = load_file(&path, &LoaderOptions::default()).expect("loads");
    // world + base merged; link1 + sensor merged; link2 + tip merged.
    assert_eq!(model.bodies.len(), 3);
    assert_eq!(model.dof_names(), ["j1", "j2"]);
    for f in ["world", "base_link", "link1", "sensor", "link2", "tip"] {
        assert!(model.frame(f).is_some(), "frame {f}");
    }
    // Merged frames keep their poses: the sensor sits 0.3 m along link1's x.
    let sensor = model.frame("sensor").expect("sensor");
    assert_eq!(sensor.body, 1);
    assert_close(
        sensor.pose.translation.x,
        0.3,
        1e-15,
        "sensor frame in link1's body",
    );
    // The package:// mesh was found by walking up from the URDF and scaled per axis.
    let base = &model.bodies[0].visuals[0];
    match &base.geometry {
        Geometry::Mesh {
            vertices,
            triangles,
            path,
            ..
        } => {
            assert_eq!(triangles.len(), 4);
            let max = vertices
                .iter()
                .fold(Vector3::zeros(), |m: Vector3<f64>, v| m.sup(&v.coords));
            assert_close(max.x, 0.001, 1e-12, "scaled x");
            assert_close(max.y, 0.002, 1e-12, "scaled y");
            assert_close(max.z, 0.003, 1e-12, "scaled z");
            assert!(path.ends_with("my_arm_description/meshes/base.stl"));
        }
        other => panic!("expected a mesh, got {other:?}"),
    }
    // The base visual is posed by the fixed world → base joint.
    assert_close(
        base.pose.translation.z,
        0.1,
        1e-15,
        "visual pose through the merged joint",
    );
    // A relative mesh path resolves against the URDF's folder.
    assert!(
        matches!(&model.bodies[1].collisions[0].geometry, Geometry::Mesh { triangles, .. } if triangles.len() == 2)
    );

    // Mass properties of the merged body: link1 (2 kg, COM (0.1, 0, 0), inertial rotated by
    // 90° about z: diag(1, 2, 3)e-3 becomes diag(2, 1, 3)e-3) and the sensor (1 kg at
    // (0.3, 0, 0), 1e-3 I): COM at (1/6 + … ) = (0.5/3, 0, 0), parallel-axis terms m·d².
    let b = &model.bodies[1];
    assert_close(b.mass, 3.0, 1e-15, "merged mass");
    let com = (2.0 * 0.1 + 1.0 * 0.3) / 3.0;
    assert_close(b.com.x, com, 1e-15, "merged COM");
    let (d1, d2) = (0.1 - com, 0.3 - com);
    let expected = Matrix3::from_diagonal(&Vector3::new(
        2e-3 + 1e-3,
        1e-3 + 1e-3 + 2.0 * d1 * d1 + 1.0 * d2 * d2,
        3e-3 + 1e-3 + 2.0 * d1 * d1 + 1.0 * d2 * d2,
    ));
    assert!(
        (b.inertia - expected).abs().max() < 1e-15,
        "merged inertia {}",
        b.inertia
    );

    // From another folder, the package is found through LoaderOptions::package_paths.
    let elsewhere = temp_dir("elsewhere");
    let copy = elsewhere.join("arm.urdf");
    std::fs::copy(&path, &copy).expect("copy");
    let text = std::fs::read_to_string(&copy).expect("read").replace(
        "../meshes/plate.obj",
        "package://my_arm_description/meshes/plate.obj",
    );
    std::fs::write(&copy, text).expect("write");
    assert!(
        load_file(&copy, &LoaderOptions::default()).is_err(),
        "not found without a search path"
    );
    let options = LoaderOptions {
        package_paths: vec![ws.clone()],
        ..LoaderOptions::default()
    };
    let again = load_file(&copy, &options).expect("found through package_paths");
    assert_eq!(again.bodies.len(), 3);
    // And it simulates.
    let mut sim =
        ArmSim::new(Arc::new(again), &[0.3, -0.4], ArmOptions::default()).expect("builds");
    for _ in 0..200 {
        sim.step();
    }
    assert!((sim.positions()[0] - 0.3).abs() < 1e-6);
    let _ = std::fs::remove_dir_all(&ws);
    let _ = std::fs::remove_dir_all(&elsewhere);
}

const GOOD: &str = r#"<robot name="r">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial></link>
</robot>"#;

fn load_err(text: &str) -> String {
    match load_str(text, Path::new("fixture.urdf"), &LoaderOptions::default()) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn malformed_urdfs_name_the_file_and_the_element() {
    assert!(load_str(GOOD, Path::new("fixture.urdf"), &LoaderOptions::default()).is_ok());
    let cases: Vec<(String, Vec<&str>)> = vec![
        (GOOD.replace("type=\"revolute\"", "type=\"hinge\""), vec!["fixture.urdf:3", "joint 'j1'", "unknown joint type 'hinge'"]),
        (GOOD.replace("type=\"revolute\"", "type=\"floating\""), vec!["fixture.urdf:3", "joint 'j1'", "not supported"]),
        (GOOD.replace("<link name=\"base\"/>", "<link name=\"base\">"), vec!["fixture.urdf:", "malformed XML"]),
        (GOOD.replace("<mass value=\"1\"/>", "<mass value=\"0\"/>"), vec!["fixture.urdf:7", "link 'l1'", "mass"]),
        (GOOD.replace("<mass value=\"1\"/>", "<mass value=\"heavy\"/>"), vec!["link 'l1'", "not a number"]),
        (
            GOOD.replace("</robot>", "<joint name=\"j2\" type=\"fixed\"><parent link=\"l1\"/><child link=\"base\"/></joint></robot>"),
            vec!["joint", "loop"],
        ),
        (
            GOOD.replace(
                "</robot>",
                "<link name=\"l2\"/><joint name=\"j2\" type=\"fixed\"><parent link=\"l1\"/><child link=\"l2\"/></joint><joint name=\"j3\" type=\"fixed\"><parent link=\"base\"/><child link=\"l2\"/></joint></robot>",
            ),
            vec!["joint 'j3'", "already the child of joint 'j2'"],
        ),
        (GOOD.replace("<child link=\"l1\"/>", "<child link=\"l9\"/>"), vec!["joint 'j1'", "'l9'", "not defined"]),
        (GOOD.replace("<limit lower=\"-1\" upper=\"1\" effort=\"10\" velocity=\"1\"/>", ""), vec!["joint 'j1'", "<limit"]),
        (GOOD.replace("lower=\"-1\" upper=\"1\"", "lower=\"1\" upper=\"-1\""), vec!["joint 'j1'", "lower must not exceed upper"]),
        (GOOD.replace("ixx=\"1e-3\"", "ixx=\"5e-3\""), vec!["link 'l1'", "triangle inequality"]),
        (GOOD.replace("ixx=\"1e-3\"", "ixx=\"-1e-3\""), vec!["link 'l1'", "positive semi-definite"]),
        (GOOD.replace("<axis xyz=\"0 0 1\"/>", "<axis xyz=\"0 0 0\"/>"), vec!["joint 'j1'", "axis"]),
        (GOOD.replace("</robot>", "<link name=\"stray\"/></robot>"), vec!["link 'stray'", "one tree"]),
        (GOOD.replace("<joint name=\"j1\" type=\"revolute\">", "<joint name=\"j1\" type=\"revolute\"><mimic joint=\"nope\"/>"), vec!["joint 'j1'", "nope"]),
        (
            GOOD.replace(
                "<link name=\"l1\">",
                "<link name=\"l1\"><visual><geometry><mesh filename=\"package://missing_pkg/meshes/l1.stl\"/></geometry></visual>",
            ),
            vec!["fixture.urdf", "link 'l1'", "package://missing_pkg/meshes/l1.stl", "not found"],
        ),
        (GOOD.replace("<mass value=\"1\"/><inertia", "<mass value=\"1\"/><!-- --><inertia").replace("<inertial>", "<inertial><origin xyz=\"0 0 0\"/>"), vec![]),
        ("<robot name=\"empty\"></robot>".to_string(), vec!["no <link>"]),
        ("<model/>".to_string(), vec!["root element must be <robot>"]),
        (GOOD.replace("</robot>", "<link name=\"l1\"/></robot>"), vec!["link 'l1'", "defined twice"]),
        (GOOD.replace("<link name=\"base\"/>", "<link/>"), vec!["<link>", "missing attribute `name`"]),
    ];
    for (text, needles) in cases {
        if needles.is_empty() {
            // A variation that is fine: comments and explicit zero origins.
            assert!(load_str(&text, Path::new("fixture.urdf"), &LoaderOptions::default()).is_ok());
            continue;
        }
        let msg = load_err(&text);
        for n in needles {
            assert!(msg.contains(n), "error should mention `{n}`: {msg}");
        }
    }
    // A moving link without <inertial>: an error by default, a documented default on request.
    let massless = GOOD.replace(
        "<inertial><mass value=\"1\"/><inertia ixx=\"1e-3\" ixy=\"0\" ixz=\"0\" iyy=\"1e-3\" iyz=\"0\" izz=\"1e-3\"/></inertial>",
        "",
    );
    assert!(load_err(&massless).contains("no mass"));
    let options = LoaderOptions {
        missing_inertial: forcetrack::sim::urdf::MissingInertial::Default {
            mass: 0.01,
            radius: 0.01,
        },
        ..LoaderOptions::default()
    };
    let m =
        load_str(&massless, Path::new("fixture.urdf"), &options).expect("with a default inertial");
    assert_close(m.bodies[1].mass, 0.01, 0.0, "default mass");
    assert!(
        m.warnings.iter().any(|w| w.contains("l1")),
        "{:?}",
        m.warnings
    );
    // A file that does not exist.
    let err = load_file(
        Path::new("/nonexistent/robot.urdf"),
        &LoaderOptions::default(),
    )
    .expect_err("missing file");
    assert!(
        matches!(err, SimError::Io { .. }) && err.to_string().contains("/nonexistent/robot.urdf")
    );
}

/// A Franka Panda-style URDF: real kinematics (franka_description), STL collision meshes
/// through `package://franka_description`, a fixed flange and hand, two prismatic fingers of
/// which the second mimics the first, and a massless TCP frame.
fn write_panda(dir: &Path) -> PathBuf {
    let pkg = dir.join("franka_description");
    std::fs::create_dir_all(pkg.join("meshes/collision")).expect("dir");
    std::fs::create_dir_all(pkg.join("robots")).expect("dir");
    let mut links = String::new();
    let masses = [4.97, 2.74, 2.74, 2.38, 2.43, 3.5, 1.47, 0.45];
    for (i, m) in masses.iter().enumerate() {
        std::fs::write(pkg.join(format!("meshes/collision/link{i}.stl")), TETRA_STL)
            .expect("write");
        links += &format!(
            r#"<link name="panda_link{i}">{}<collision><geometry><mesh filename="package://franka_description/meshes/collision/link{i}.stl"/></geometry></collision></link>
"#,
            inertial(*m, "0.01 -0.02 0.03", "0.1 0.2 0.3", [0.02, 0.025, 0.03])
        );
    }
    let h = FRAC_PI_2;
    let joints: [(&str, &str, f64, f64); 7] = [
        ("0 0 0.333", "0 0 0", -2.8973, 2.8973),
        ("0 0 0", &format!("-{h} 0 0"), -1.7628, 1.7628),
        ("0 -0.316 0", &format!("{h} 0 0"), -2.8973, 2.8973),
        ("0.0825 0 0", &format!("{h} 0 0"), -3.0718, -0.0698),
        ("-0.0825 0.384 0", &format!("-{h} 0 0"), -2.8973, 2.8973),
        ("0 0 0", &format!("{h} 0 0"), -0.0175, 3.7525),
        ("0.088 0 0", &format!("{h} 0 0"), -2.8973, 2.8973),
    ];
    let mut js = String::new();
    for (i, (xyz, rpy, lo, hi)) in joints.iter().enumerate() {
        js += &format!(
            r#"<joint name="panda_joint{}" type="revolute"><origin xyz="{xyz}" rpy="{rpy}"/><parent link="panda_link{i}"/><child link="panda_link{}"/><axis xyz="0 0 1"/><limit lower="{lo}" upper="{hi}" effort="87" velocity="2.175"/></joint>
"#,
            i + 1,
            i + 1
        );
    }
    let urdf = format!(
        r#"<?xml version="1.0"?>
<robot name="panda">
  <link name="world"/>
  <joint name="world_joint" type="fixed"><parent link="world"/><child link="panda_link0"/></joint>
  {links}
  {js}
  <joint name="panda_joint8" type="fixed"><parent link="panda_link7"/><child link="panda_link8"/><origin xyz="0 0 0.107"/></joint>
  <link name="panda_link8"/>
  <joint name="panda_hand_joint" type="fixed"><parent link="panda_link8"/><child link="panda_hand"/><origin rpy="0 0 -{FRAC_PI_4}"/></joint>
  <link name="panda_hand">{}</link>
  <joint name="panda_hand_tcp_joint" type="fixed"><parent link="panda_hand"/><child link="panda_hand_tcp"/><origin xyz="0 0 0.1034"/></joint>
  <link name="panda_hand_tcp"/>
  <link name="panda_leftfinger">{}</link>
  <link name="panda_rightfinger">{}</link>
  <joint name="panda_finger_joint1" type="prismatic"><parent link="panda_hand"/><child link="panda_leftfinger"/><origin xyz="0 0 0.0584"/><axis xyz="0 1 0"/><limit effort="100" lower="0.0" upper="0.04" velocity="0.2"/></joint>
  <joint name="panda_finger_joint2" type="prismatic"><parent link="panda_hand"/><child link="panda_rightfinger"/><origin xyz="0 0 0.0584"/><axis xyz="0 -1 0"/><limit effort="100" lower="0.0" upper="0.04" velocity="0.2"/><mimic joint="panda_finger_joint1"/></joint>
</robot>
"#,
        inertial(0.73, "0 0 0.04", "0 0 0", [0.001, 0.0025, 0.0017]),
        inertial(0.015, "0 0.01 0.02", "0 0 0", [2.4e-6, 2.4e-6, 1.6e-6]),
        inertial(0.015, "0 -0.01 0.02", "0 0 0", [2.4e-6, 2.4e-6, 1.6e-6]),
    );
    let path = pkg.join("robots/panda.urdf");
    std::fs::write(&path, urdf).expect("write");
    path
}

#[test]
fn panda_style_urdf_with_a_mimic_finger() {
    let dir = temp_dir("panda");
    let path = write_panda(&dir);
    let model = Arc::new(load_file(&path, &LoaderOptions::default()).expect("loads"));
    assert!(model.warnings.is_empty(), "{:?}", model.warnings);
    let names = model.dof_names();
    assert_eq!(names.len(), 8, "{names:?}");
    assert_eq!(
        &names[..7],
        [
            "panda_joint1",
            "panda_joint2",
            "panda_joint3",
            "panda_joint4",
            "panda_joint5",
            "panda_joint6",
            "panda_joint7"
        ]
    );
    assert_eq!(names[7], "panda_finger_joint1");
    let follower = model.joint_index("panda_finger_joint2").expect("joint");
    assert!(
        matches!(model.joints[follower].role, JointRole::Mimic { multiplier, .. } if multiplier == 1.0)
    );
    // The TCP's controlled chain is exactly the 7 arm joints.
    let tcp = model
        .body_frame("panda_hand_tcp", Isometry3::identity())
        .expect("tcp");
    assert_eq!(model.chain_dofs(tcp.body), (0..7).collect::<Vec<_>>());
    // Kinematics through rpy-rotated origins: Jacobian vs central differences, and the
    // documented ready pose height (0.333 + 0.316 + 0.384 … ) is not needed: FD is enough.
    let q: Vec<f64> = vec![0.1, -0.4, 0.2, -2.1, 0.3, 1.9, 0.7, 0.02];
    let (_, jac) = model.frame_jacobian(&q, &tcp);
    let h = 1e-6;
    for d in 0..8 {
        let (mut qp, mut qm) = (q.clone(), q.clone());
        qp[d] += h;
        qm[d] -= h;
        let (xp, xm) = (model.frame_pose(&qp, &tcp), model.frame_pose(&qm, &tcp));
        let v = (xp.translation.vector - xm.translation.vector) / (2.0 * h);
        let w = orientation_error(&xp.rotation, &xm.rotation) / (2.0 * h);
        for r in 0..3 {
            assert_close(jac[(r, d)], v[r], 1e-7, &format!("Panda linear J[{r},{d}]"));
            assert_close(
                jac[(r + 3, d)],
                w[r],
                1e-7,
                &format!("Panda angular J[{r},{d}]"),
            );
        }
    }
    // In Rapier: same hand pose; the follower finger tracks the leader through the coupling.
    let mut sim = ArmSim::new(model.clone(), &q, ArmOptions::default()).expect("builds");
    let hand = model.frame("panda_hand").expect("hand").body;
    let dp = (model.body_poses(&q)[hand].translation.vector
        - sim.body_pose(hand).translation.vector)
        .norm();
    assert!(dp < 1e-12, "hand position differs by {dp:e}");
    let mut target = q.clone();
    target[7] = 0.035;
    sim.set_targets(&target, &[0.0; 8]).expect("targets");
    for _ in 0..1500 {
        sim.step();
    }
    let values = sim.joint_values();
    let leader = model.joint_index("panda_finger_joint1").expect("joint");
    assert_close(values[leader], 0.035, 1e-4, "finger 1 reached its target");
    assert_close(
        values[follower],
        values[leader],
        1e-6,
        "finger 2 coupled to finger 1",
    );

    // Mimic joints locked instead: one body fewer, with a warning.
    let locked = load_file(
        &path,
        &LoaderOptions {
            mimic: MimicPolicy::Lock,
            ..LoaderOptions::default()
        },
    )
    .expect("loads");
    assert_eq!(locked.bodies.len(), model.bodies.len() - 1);
    assert!(
        locked
            .warnings
            .iter()
            .any(|w| w.contains("panda_finger_joint2"))
    );
    // The gripper locked by name: the 7 arm joints are all that is left, the mimic follows.
    let arm_only = load_file(
        &path,
        &LoaderOptions {
            locked_joints: vec![("panda_finger_joint1".into(), 0.01)],
            ..LoaderOptions::default()
        },
    )
    .expect("loads");
    assert_eq!(arm_only.ndofs(), 7);
    assert_eq!(arm_only.joints.len(), 7);
    let right = arm_only.frame("panda_rightfinger").expect("frame");
    let hand_frame = arm_only.frame("panda_hand").expect("frame");
    let offset = hand_frame.pose.inverse() * right.pose;
    assert_close(
        offset.translation.y,
        -0.01,
        1e-15,
        "right finger locked at the leader's 0.01 m",
    );
    let bad = LoaderOptions {
        locked_joints: vec![("no_such_joint".into(), 0.0)],
        ..LoaderOptions::default()
    };
    assert!(
        load_file(&path, &bad)
            .expect_err("unknown joint")
            .to_string()
            .contains("no_such_joint")
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Mass and inertia as robot packages publish them: a fixed base with `<mass value="0"/>`
/// and a massless frame link between two fixed joints at the flange load (the frame merges
/// into the moving body, which has mass from its other links).
const PUBLISHED: &str = r#"<robot name="published">
  <link name="world_base"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <link name="link1"><inertial><origin xyz="0 0 0.1"/><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.005"/></inertial></link>
  <link name="flange_frame"/>
  <link name="hand"><inertial><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="world_base"/><child link="link1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <joint name="to_frame" type="fixed"><parent link="link1"/><child link="flange_frame"/><origin xyz="0 0 0.2"/></joint>
  <joint name="to_hand" type="fixed"><parent link="flange_frame"/><child link="hand"/><origin xyz="0 0 0.05"/></joint>
</robot>"#;

#[test]
fn zero_mass_base_and_massless_flange_frame_load() {
    let model = load_str(
        PUBLISHED,
        Path::new("published.urdf"),
        &LoaderOptions::default(),
    )
    .expect("a published layout loads");
    // One moving body: link1 + flange_frame + hand, 1.5 kg.
    assert_eq!(model.ndofs(), 1);
    let moving: Vec<_> = model.bodies.iter().skip(1).collect();
    assert_eq!(moving.len(), 1);
    assert_close(moving[0].mass, 1.5, 1e-12, "merged mass");
    assert!(model.frame("flange_frame").is_some());
}

/// [`PUBLISHED`] with a massless hand and a massless finger sliding on it: a moving body
/// without mass.
fn massless_finger() -> String {
    PUBLISHED
        .replace(
            r#"<link name="hand"><inertial><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>"#,
            r#"<link name="hand"/><link name="finger"/>"#,
        )
        .replace(
            "</robot>",
            r#"<joint name="slide" type="prismatic"><parent link="hand"/><child link="finger"/><axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/></joint></robot>"#,
        )
}

/// A moving body without mass: the error names the link and says how to fix it; with the
/// bounds set it loads, with a warning naming the body and what was raised.
#[test]
fn massless_moving_body_errors_or_is_bounded_with_a_warning() {
    let text = massless_finger();
    let err = load_str(&text, Path::new("fixture.urdf"), &LoaderOptions::default())
        .expect_err("a massless moving body is refused")
        .to_string();
    assert!(
        err.contains("fixture.urdf") && err.contains("finger") && err.contains("min_link_mass"),
        "{err}"
    );
    let bounded = LoaderOptions {
        min_link_mass: Some(0.01),
        min_link_inertia: Some(1e-6),
        ..LoaderOptions::default()
    };
    let model = load_str(&text, Path::new("fixture.urdf"), &bounded).expect("bounded");
    let finger = model
        .bodies
        .iter()
        .find(|b| b.links.iter().any(|l| l == "finger"))
        .expect("finger body");
    assert_close(finger.mass, 0.01, 0.0, "bounded mass");
    assert!(finger.inertia.symmetric_eigenvalues().min() >= 1e-6 * (1.0 - 1e-12));
    assert!(
        model
            .warnings
            .iter()
            .any(|w| w.contains("finger") && w.contains("min_link_mass")),
        "{:?}",
        model.warnings
    );
    // A negative mass is still refused.
    let bad = PUBLISHED.replace(r#"<mass value="0.5"/>"#, r#"<mass value="-0.5"/>"#);
    let err = load_str(&bad, Path::new("fixture.urdf"), &LoaderOptions::default())
        .expect_err("negative mass")
        .to_string();
    assert!(err.contains("hand") && err.contains("negative"), "{err}");
}

/// The Panda-style fixture (mimic finger, package:// meshes, massless TCP frame) doing the
/// paper's flat-wall task: the force loop does not care whose arm it is. Closed form: the
/// steady error of the variable-stiffness law is e_ss = f_d/(1 + k0·k_f) = 50/(1 + 1e6) N
/// (eq. 9), met within 1e-8 N (measured 5e-15 N off: the first hold is settled; the issue
/// asks 1e-4 N).
#[test]
fn panda_style_fixture_tracks_force_with_its_mimic_gripper() {
    use forcetrack::sim::metrics::compute;
    use forcetrack::sim::runner::run;
    use forcetrack::sim::scenario::Scenario;
    let dir = temp_dir("panda-run");
    let urdf = write_panda(&dir);
    let walls = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/walls/flat.toml");
    let text = format!(
        r#"name = "panda_flat"
duration = 4.0
[robot]
urdf = "{}"
package_paths = ["{}"]
base_xyz = [-0.2, 0.0, -0.2]
motor_stiffness = 1e6
[tool]
link = "panda_hand_tcp"
sensor_link = "panda_hand"
radius = 0.01
[wall]
file = "{}"
[task]
start = [0.4, 0.0, 0.3]
into_wall = [1.0, 0.0, 0.0]
desired_depth = 0.02
desired_force = 50.0
motion = {{ along = [0.0, 0.0, 1.0], distance = 0.1, start = 2.0, duration = 1.5 }}
[controller]
motion_damping = 632.5
motion_stiffness = 1e5
"#,
        urdf.display(),
        dir.display(),
        walls.display()
    );
    let path = dir.join("panda_flat.toml");
    std::fs::write(&path, text).expect("write");
    let loaded = Scenario::load(&path).expect("the fixture scenario loads");
    assert_eq!(
        loaded.model().ndofs(),
        8,
        "7 arm joints and the finger leader"
    );
    loaded.preflight().expect("stable, no large impact");
    let log = run(&loaded, &mut |_| {}).expect("runs");
    assert!(log.stats.complete, "{:?}", log.stats.stop_reason);
    let m = compute(&loaded, &log);
    let e_ss = 50.0 / (1.0 + 1000.0 * 1000.0);
    assert_close(
        m.steady_force_error_n.expect("a first hold"),
        e_ss,
        1e-8,
        "Panda fixture e_ss",
    );
    assert!(
        m.max_force_error_motion_n.expect("a motion") < 2.0,
        "sliding on the flat wall: {m:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `forcetrack robot` on each fixture: the bodies with their (bounded) masses and the joints;
/// a massless moving link is an error naming it, and with the bounds a warning naming it.
#[test]
fn robot_command_prints_each_fixture() {
    use crate::forcetrack;
    let dir = temp_dir("robot-cli");
    let panda = write_panda(&dir);
    let (ok, out, err) = forcetrack(&[
        "robot",
        panda.to_str().expect("utf-8"),
        "--package-path",
        dir.to_str().expect("utf-8"),
    ]);
    assert!(ok, "{err}");
    for needle in [
        "9 moving bodies",
        "panda_link7, panda_link8, panda_hand, panda_hand_tcp",
        "mimic 1·panda_finger_joint1",
        "effort     87",
    ] {
        assert!(out.contains(needle), "{needle}: {out}");
    }
    let published = dir.join("published.urdf");
    std::fs::write(&published, PUBLISHED).expect("write");
    let (ok, out, err) = forcetrack(&["robot", published.to_str().expect("utf-8")]);
    assert!(ok, "{err}");
    assert!(
        out.contains("1 moving bodies") || out.contains("1 moving body"),
        "{out}"
    );
    assert!(
        out.contains("1.5 kg") && out.contains("flange_frame"),
        "{out}"
    );
    let massless = dir.join("massless.urdf");
    std::fs::write(&massless, massless_finger()).expect("write");
    let (ok, _, err) = forcetrack(&["robot", massless.to_str().expect("utf-8")]);
    // The loader's message names the link and the scenario key that bounds it.
    assert!(
        !ok && err.contains("finger") && err.contains("min_link_mass"),
        "{err}"
    );
    let (ok, out, err) = forcetrack(&[
        "robot",
        massless.to_str().expect("utf-8"),
        "--min-link-mass",
        "0.01",
        "--min-link-inertia",
        "1e-6",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("finger") && out.contains("0.01 kg"), "{out}");
    assert!(
        (out + &err).to_lowercase().contains("warning"),
        "the bounds are applied with a warning"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
