//! Walls, the compliant ball contact and the F/T sensor against closed-form geometry.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use forcetrack::sim::contact::{
    ContactModel, StiffnessChange, StiffnessProfile, ToolContact, ball_contact, contact_force,
};
use forcetrack::sim::ik::{Chain, IkOptions, solve};
use forcetrack::sim::nalgebra::{
    Isometry3, Point3, Translation3, UnitQuaternion, Vector3, Vector6,
};
use forcetrack::sim::robots::{SRS7_TIP_RADIUS, srs7, srs7_tool};
use forcetrack::sim::sensor::{FtSensor, SensorOptions, wrench_about};
use forcetrack::sim::wall::{
    ContactProperties, Feature, FeatureKind, Plane, Wall, WallDescription, build, load,
};
use forcetrack::sim::{ArmOptions, ArmSim, LoaderOptions, SimError};

use crate::{assert_close, temp_dir};

const R: f64 = 0.01;
const KE: f64 = 1e4;

fn assets(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets/walls")
        .join(name)
}

/// A wall in the paper's frame: the plane x = 0.4 facing −x, motion along +z around z = 0.5.
fn paper_wall(feature: Option<Feature>) -> Wall {
    let d = WallDescription::Parametric {
        name: "test".into(),
        plane: Plane {
            point: [0.4, 0.0, 0.5],
            normal: [-1.0, 0.0, 0.0],
            along: [0.0, 0.0, 1.0],
            length: 0.8,
            width: 0.3,
        },
        feature,
        contact: ContactProperties::default(),
    };
    build(&d, Path::new("<test>")).expect("builds")
}

fn feature(kind: FeatureKind, depth: f64) -> Feature {
    Feature {
        kind,
        depth,
        base_width: 0.1,
        center: 0.0,
    }
}

/// The true distance from the point (x, z) to the 2-D profile of a paper wall (the wall is
/// an extrusion along y): the minimum over its straight segments.
fn profile_distance(x: f64, z: f64, feature: Option<Feature>) -> f64 {
    let mut pts = vec![(0.4, 0.1)];
    if let Some(f) = feature {
        let h = match f.kind {
            FeatureKind::Burr => -f.depth,
            FeatureKind::Indent => f.depth,
        };
        pts.extend([
            (0.4, 0.5 - f.base_width / 2.0),
            (0.4 + h, 0.5),
            (0.4, 0.5 + f.base_width / 2.0),
        ]);
    }
    pts.push((0.4, 0.9));
    pts.windows(2)
        .map(|s| {
            let ((x0, z0), (x1, z1)) = (s[0], s[1]);
            let (dx, dz) = (x1 - x0, z1 - z0);
            let t = (((x - x0) * dx + (z - z0) * dz) / (dx * dx + dz * dz)).clamp(0.0, 1.0);
            ((x - x0 - t * dx).powi(2) + (z - z0 - t * dz).powi(2)).sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn ball_pressed_on_a_flat_wall_gets_k_times_depth_once() {
    // A flat wall of 2 triangles, and the same plane as a 12×12 grid of 288 triangles (every
    // test point then lies on an edge or a vertex of some triangle): F = k_e·δ along the
    // normal, to 1e-9 relative, never counted twice.
    let coarse = paper_wall(None);
    let dir = temp_dir("grid");
    let mut obj = String::new();
    let n = 12;
    for i in 0..=n {
        for j in 0..=n {
            obj += &format!(
                "v 0.4 {} {}\n",
                -0.15 + 0.3 * j as f64 / n as f64,
                0.1 + 0.8 * i as f64 / n as f64
            );
        }
    }
    for i in 0..n {
        for j in 0..n {
            let a = i * (n + 1) + j + 1;
            let (b, c, d) = (a + 1, a + n + 1, a + n + 2);
            // Counter-clockwise seen from −x.
            obj += &format!("f {a} {c} {b}\nf {b} {c} {d}\n");
        }
    }
    std::fs::write(dir.join("grid.obj"), obj).expect("write");
    std::fs::write(
        dir.join("grid.toml"),
        "kind = \"mesh\"\n[mesh]\nfile = \"grid.obj\"\n",
    )
    .expect("write");
    let grid = load(&dir.join("grid.toml")).expect("grid wall");
    assert_eq!(grid.triangles.len(), 2 * n * n);
    let model = ContactModel::default();
    for wall in [&coarse, &grid] {
        for &(y, z) in &[
            (0.0, 0.5),
            (0.025, 0.1 + 0.8 / 12.0 * 5.0),
            (-0.15 + 0.3 / 12.0 * 4.0, 0.1 + 0.8 / 12.0 * 7.0),
            (0.0123, 0.4567),
            (0.1, 0.3),
        ] {
            for depth in [1e-4, 2e-3, 5e-3, 9e-3] {
                let c = Point3::new(0.4 - (R - depth), y, z);
                let contact = ball_contact(wall, &c, R, model.blend_width).expect("touching");
                let f = contact_force(&contact, &wall.contact, KE, &Vector3::zeros(), &model);
                assert!(
                    (f.x + KE * depth).abs() <= 1e-9 * KE * depth,
                    "{} at ({y}, {z}), δ = {depth}: F = {f}",
                    wall.name
                );
                assert!(
                    f.y.abs() + f.z.abs() <= 1e-9 * KE * depth,
                    "tangential force {f}"
                );
                assert_close(contact.depth, depth, 1e-12, "depth");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn on_a_burr_slope_the_force_is_k_delta_along_the_face_normal() {
    let wall = load(&assets("burr.toml")).expect("bundled burr");
    // Rising flank: from (0.4, z = 0.45) to the apex (0.39, 0.5); outward normal ∝ (−5, 0, −1).
    let n = Vector3::new(-0.05, 0.0, -0.01).normalize();
    let on_face = Point3::new(0.395, 0.0, 0.475);
    for depth in [1e-3, 5e-3, 8e-3] {
        let c = on_face + n * (R - depth);
        let contact = ball_contact(&wall, &c, R, 1e-3).expect("touching");
        assert!(
            (contact.normal.into_inner() - n).norm() < 1e-9,
            "normal {}",
            contact.normal.into_inner()
        );
        assert_close(contact.depth, depth, 1e-12, "depth on the slope");
        let f = contact_force(
            &contact,
            &wall.contact,
            KE,
            &Vector3::zeros(),
            &ContactModel::default(),
        );
        assert_close(f.norm(), KE * depth, 1e-9 * KE * depth, "|F| on the slope");
        assert_eq!(contact.blended, 1);
    }
}

/// Slides the ball along z at x = 0.4 − h, returning (z, force).
fn slide(wall: &Wall, h: f64, step: f64) -> Vec<(f64, Vector3<f64>, f64)> {
    let model = ContactModel::default();
    let n = (0.3 / step).round() as usize;
    (0..=n)
        .map(|i| {
            let z = 0.35 + i as f64 * step;
            let c = Point3::new(0.4 - h, 0.0, z);
            let (f, depth) = ball_contact(wall, &c, R, model.blend_width).map_or(
                (Vector3::zeros(), 0.0),
                |ct| {
                    (
                        contact_force(&ct, &wall.contact, KE, &Vector3::zeros(), &model),
                        ct.depth,
                    )
                },
            );
            (z, f, depth)
        })
        .collect()
}

#[test]
fn sliding_across_a_burr_and_an_indent_is_continuous_and_exact() {
    // A 3 mm burr passed 2 mm deep, and a 3 mm indent passed 6 mm deep (so that the ball
    // stays in front of the surface: depth < r everywhere). Both cross concave corners (the
    // burr's feet, the indent's bottom) and convex ones (the apex, the indent's rims).
    let step = 1e-4;
    for (kind, delta0) in [(FeatureKind::Burr, 2e-3), (FeatureKind::Indent, 6e-3)] {
        let f = feature(kind, 3e-3);
        let wall = paper_wall(Some(f));
        let h = R - delta0;
        let path = slide(&wall, h, step);
        let mut worst_jump: f64 = 0.0;
        for w in path.windows(2) {
            // The magnitude is continuous with the bound, k_e times the step (the true
            // distance is 1-Lipschitz).
            let dm = (w[1].1.norm() - w[0].1.norm()).abs();
            assert!(
                dm <= KE * step * (1.0 + 1e-9),
                "{kind:?}: |F| jumps by {dm} N at z = {}",
                w[1].0
            );
            // The vector too, with the geometric constant: around a convex edge at distance d
            // the direction turns at 1/d rad/m, so |ΔF| ≤ k_e·step·(1 + δ/d). (k_e·step alone
            // is impossible there when δ > d: 1.5 N on 0.1 mm at the indent's rim, δ = 6 mm,
            // d = 4 mm.)
            let delta = w[0].2.max(w[1].2);
            let d = R - delta;
            let jump = (w[1].1 - w[0].1).norm();
            worst_jump = worst_jump.max(jump);
            assert!(
                jump <= KE * step * (1.0 + delta / d) * (1.0 + 1e-6),
                "{kind:?}: force jumps by {jump} N at z = {}",
                w[1].0
            );
        }
        for (z, force, depth) in &path {
            // Never pulls: the wall-normal component pushes the tool out of the wall.
            assert!(force.x <= 0.0, "{kind:?}: force {force} pulls at z = {z}");
            // The magnitude is the true penetration's, everywhere, at the concave corners too.
            let d = profile_distance(0.4 - h, *z, Some(f));
            let expected = KE * (R - d).max(0.0);
            assert_close(
                force.norm(),
                expected,
                1e-9 * KE * R,
                &format!("{kind:?}: |F| at z = {z}"),
            );
            assert!(*depth < R);
        }
        assert!(worst_jump > 0.0);
    }
}

#[test]
fn at_concave_corners_the_force_is_the_true_penetration_not_twice() {
    // Static points on the bisecting plane of the bundled burr's feet and indent's bottom:
    // the ball touches two faces at the same distance; the force is k_e·(r − d) once, along
    // the bisector (the normalized sum of the two face normals).
    let burr = load(&assets("burr.toml")).expect("burr");
    let indent = load(&assets("indent.toml")).expect("indent");
    let n_flat = Vector3::new(-1.0, 0.0, 0.0);
    // Burr foot at (0.4, z = 0.45): the rising slope's outward normal ∝ (−5, 0, −1).
    let n_slope = Vector3::new(-0.05, 0.0, -0.01).normalize();
    let bis = (n_flat + n_slope).normalize();
    let foot = Point3::new(0.4, 0.0, 0.45);
    // Indent bottom at (0.41, z = 0.5): faces with normals (−5, 0, ∓1)/√26.
    let nb1 = Vector3::new(-0.05, 0.0, 0.01).normalize();
    let nb2 = Vector3::new(-0.05, 0.0, -0.01).normalize();
    let bottom = Point3::new(0.41, 0.0, 0.5);
    let bis2 = (nb1 + nb2).normalize();
    for (wall, corner, dir, n1) in [(&burr, foot, bis, n_flat), (&indent, bottom, bis2, nb1)] {
        for s in [0.003, 0.006, 0.009] {
            // A point on the bisector at distance s from the corner is at s·cos(half angle)
            // from each face.
            let c = corner + dir * s;
            let d = s * dir.dot(&n1);
            let contact = ball_contact(wall, &c, R, 1e-3).expect("touching");
            assert_close(
                contact.depth,
                R - d,
                1e-12,
                "true penetration at the corner",
            );
            assert!(
                (contact.normal.into_inner() - dir).norm() < 1e-9,
                "bisector normal {}",
                contact.normal.into_inner()
            );
            assert_eq!(contact.blended, 2);
            let f = contact_force(
                &contact,
                &wall.contact,
                KE,
                &Vector3::zeros(),
                &ContactModel::default(),
            );
            assert_close(f.norm(), KE * (R - d), 1e-9 * KE, "once, not twice");
        }
    }
}

#[test]
fn exported_obj_walls_give_the_same_forces() {
    let dir = temp_dir("export");
    for name in ["flat", "burr", "indent"] {
        let parametric = load(&assets(&format!("{name}.toml"))).expect("parametric");
        // The committed OBJ is what `forcetrack wall export` writes.
        let committed =
            std::fs::read_to_string(assets(&format!("{name}.obj"))).expect("committed obj");
        assert_eq!(
            committed,
            parametric.to_obj(),
            "{name}.obj is stale: rerun `forcetrack wall export`"
        );
        std::fs::write(dir.join(format!("{name}.obj")), parametric.to_obj()).expect("write");
        std::fs::write(
            dir.join(format!("{name}.toml")),
            format!("kind = \"mesh\"\n[mesh]\nfile = \"{name}.obj\"\n"),
        )
        .expect("write");
        let mesh = load(&dir.join(format!("{name}.toml"))).expect("mesh route");
        let bundled = load(&assets(&format!("{name}_obj.toml"))).expect("bundled mesh route");
        for h in [0.004, 0.008, 0.012] {
            let (a, b, c) = (
                slide(&parametric, h, 5e-4),
                slide(&mesh, h, 5e-4),
                slide(&bundled, h, 5e-4),
            );
            for ((pa, pb), pc) in a.iter().zip(&b).zip(&c) {
                assert!(
                    (pa.1 - pb.1).norm() <= 1e-9,
                    "{name} at z = {}: {} vs {}",
                    pa.0,
                    pa.1,
                    pb.1
                );
                assert!((pa.1 - pc.1).norm() <= 1e-9);
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The bundled arm with its ball tip pressed `depth` into the flat paper wall.
fn pressed_arm(depth: f64) -> (ArmSim, ToolContact) {
    let model = Arc::new(
        srs7(&LoaderOptions {
            base_pose: Isometry3::translation(-0.35, 0.0, 0.0),
            ..LoaderOptions::default()
        })
        .expect("arm"),
    );
    let tool = srs7_tool(&model).expect("tool");
    let ik = IkOptions::default();
    let chain = Chain::new(&model, tool, &ik).expect("chain");
    let target = Isometry3::from_parts(
        Translation3::new(0.4 - (SRS7_TIP_RADIUS - depth), 0.0, 0.5),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
    );
    let q = solve(
        &model,
        &chain,
        &target,
        &[0.0, 0.3, 0.0, 1.4, 0.0, 1.0, 0.0],
        &ik,
    )
    .expect("reachable");
    let mut arm = ArmSim::new(model, &q, ArmOptions::default()).expect("arm");
    let wall = load(&assets("flat.toml")).expect("wall");
    let contact = ToolContact::new(
        &mut arm,
        tool,
        SRS7_TIP_RADIUS,
        vec![wall],
        ContactModel {
            narrow_phase_check: true,
            ..ContactModel::default()
        },
    )
    .expect("contact");
    (arm, contact)
}

#[test]
fn in_rapier_the_narrow_phase_sees_the_contact_and_a_stiffness_step_acts_at_once() {
    let (mut arm, contact) = pressed_arm(5e-3);
    let profile = StiffnessProfile {
        initial: 2e4,
        changes: vec![StiffnessChange {
            time: 0.1,
            value: 1e4,
            ramp: 0.0,
        }],
    };
    let dt = arm.options().timestep;
    let mut saw_step = false;
    for k in 0..200 {
        let t = k as f64 * dt;
        let k_e = profile.at(t);
        let sample = contact.evaluate(&mut arm, &[k_e]);
        // Rapier's narrow phase agrees with the exact geometry on whether there is contact.
        let c = &sample.contacts[0];
        assert_eq!(sample.narrow_phase.len(), 1, "narrow phase at t = {t}");
        // … and on the depth: parry's ball-triangle distance is exact too (round-off of 0.4 m).
        assert_close(
            sample.narrow_phase[0].1,
            c.contact.depth,
            1e-12,
            "narrow-phase depth",
        );
        // The force is k_e(t)·δ in the very step: the stiffness step acts at once.
        assert_close(
            sample.force.norm(),
            k_e * c.contact.depth,
            1e-9 * k_e * c.contact.depth,
            "F = k_e δ",
        );
        if (t - 0.1).abs() < 1e-9 {
            saw_step = true;
            assert_eq!(c.stiffness, 1e4);
        }
        contact.apply(&mut arm, &sample);
        arm.step();
    }
    assert!(saw_step);
    // Away from the wall the narrow phase reports nothing and neither does the geometry.
    let (mut far, far_contact) = pressed_arm(-5e-3);
    let s = far_contact.evaluate(&mut far, &[1e4]);
    assert!(s.narrow_phase.is_empty() && s.contacts.is_empty(), "{s:?}");
}

#[test]
fn damping_and_friction() {
    let wall = paper_wall(None);
    let props = ContactProperties {
        stiffness: KE,
        damping: 50.0,
        friction: 0.3,
    };
    let model = ContactModel::default();
    let c =
        ball_contact(&wall, &Point3::new(0.4 - (R - 2e-3), 0.0, 0.5), R, 1e-3).expect("touching");
    // Moving into the wall at 0.1 m/s and up at 0.05 m/s (≫ v_ε = 1 mm/s).
    let v = Vector3::new(0.1, 0.0, 0.05);
    let f = contact_force(&c, &props, KE, &v, &model);
    let f_n = KE * 2e-3 + 50.0 * 0.1;
    assert_close(-f.x, f_n, 1e-9, "spring + damper");
    // Regularised Coulomb: μ·f_n·v_t/√(v_t² + v_ε²).
    assert_close(
        -f.z,
        0.3 * f_n * 0.05 / (0.05f64.powi(2) + 1e-6).sqrt(),
        1e-9,
        "friction opposes sliding",
    );
    // Pulling out fast: the damper cannot pull, the force clamps at zero.
    let f = contact_force(&c, &props, KE, &Vector3::new(-1.0, 0.0, 0.0), &model);
    assert_eq!(f, Vector3::zeros());
}

#[test]
fn sensor_noise_low_pass_saturation_resolution_rate() {
    let pose = Isometry3::from_parts(
        Translation3::new(0.1, 0.2, 0.3),
        UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
    );
    let truth = Vector6::new(10.0, -5.0, 50.0, 0.1, 0.2, -0.3);
    // Ideal: the reading is the wrench, rotated into sensor axes and back.
    let mut ideal = FtSensor::new(SensorOptions::default()).expect("sensor");
    let r = ideal.measure(0.001, 0.001, &truth, &pose);
    assert!((r.world - truth).norm() < 1e-12);
    let rot = pose.rotation.to_rotation_matrix();
    assert!((rot * r.sensor.fixed_rows::<3>(0) - truth.fixed_rows::<3>(0)).norm() < 1e-12);
    // Seeded noise: reproducible, seed-dependent, with the stated standard deviation.
    let noisy = |seed| {
        let mut s = FtSensor::new(SensorOptions {
            noise_std: [0.5, 0.01],
            seed,
            ..SensorOptions::default()
        })
        .expect("sensor");
        (0..20_000)
            .map(|k| {
                s.measure(k as f64 * 1e-3, 1e-3, &truth, &Isometry3::identity())
                    .sensor
            })
            .collect::<Vec<_>>()
    };
    let (a, b, c) = (noisy(7), noisy(7), noisy(8));
    assert_eq!(a, b);
    assert_ne!(a, c);
    let mean = a.iter().map(|v| v[0]).sum::<f64>() / a.len() as f64;
    let std = (a.iter().map(|v| (v[0] - mean).powi(2)).sum::<f64>() / a.len() as f64).sqrt();
    // 20 000 samples: the sample std is within 3 % of 0.5 N with overwhelming probability.
    assert_close(std, 0.5, 0.015, "force noise std");
    assert_close(mean, 10.0, 0.02, "noise has zero mean");
    // Low-pass: a step reaches 1 − e^{−1} of its height after τ = 1/(2π f_c).
    let fc = 10.0;
    let dt = 1e-4;
    let mut lp = FtSensor::new(SensorOptions {
        cutoff_hz: Some(fc),
        ..SensorOptions::default()
    })
    .expect("sensor");
    let zero = Vector6::zeros();
    lp.measure(0.0, dt, &zero, &Isometry3::identity());
    let tau = 1.0 / (2.0 * std::f64::consts::PI * fc);
    let steps = (tau / dt).round() as usize;
    let mut last = 0.0;
    for k in 1..=steps {
        last = lp
            .measure(k as f64 * dt, dt, &truth, &Isometry3::identity())
            .sensor[2];
    }
    let t = steps as f64 * dt;
    assert_close(
        last,
        50.0 * (1.0 - (-t / tau).exp()),
        1e-9,
        "first-order step response",
    );
    // Saturation clips and says so; resolution rounds.
    let mut sat = FtSensor::new(SensorOptions {
        saturation: [40.0, 1.0],
        resolution: [0.1, 0.001],
        ..SensorOptions::default()
    })
    .expect("sensor");
    let r = sat.measure(
        0.0,
        1e-3,
        &Vector6::new(10.04, -5.0, 50.0, 0.1, 0.2, -0.3),
        &Isometry3::identity(),
    );
    assert!(r.saturated);
    assert_close(r.sensor[2], 40.0, 1e-12, "clipped at the limit");
    assert_close(r.sensor[0], 10.0, 1e-12, "rounded to 0.1 N");
    let r = sat.measure(
        0.001,
        1e-3,
        &Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        &Isometry3::identity(),
    );
    assert!(!r.saturated);
    // A 100 Hz reading rate holds each reading for 10 steps of 1 ms.
    let mut slow = FtSensor::new(SensorOptions {
        rate_hz: Some(100.0),
        ..SensorOptions::default()
    })
    .expect("sensor");
    let times: Vec<f64> = (0..30)
        .map(|k| {
            slow.measure(
                k as f64 * 1e-3,
                1e-3,
                &(truth * k as f64),
                &Isometry3::identity(),
            )
            .time
        })
        .collect();
    assert_eq!(times[9], 0.0);
    assert_close(times[10], 0.010, 1e-12, "second reading");
    assert_close(times[29], 0.020, 1e-12, "third reading");
    // The wrench about the sensor origin of a force at a point.
    let w = wrench_about(
        &Vector3::zeros(),
        &Vector3::new(0.0, 0.0, 10.0),
        &Vector3::new(0.1, 0.0, 0.0),
    );
    assert_close(w[4], -1.0, 1e-15, "τ_y = (p × F)_y");
    // Bad options are named.
    let bad = FtSensor::new(SensorOptions {
        cutoff_hz: Some(-1.0),
        ..SensorOptions::default()
    });
    assert!(
        bad.expect_err("negative cut-off")
            .to_string()
            .contains("cutoff_hz")
    );
}

#[test]
fn malformed_wall_files_name_the_file_and_the_field() {
    let dir = temp_dir("bad");
    let good = std::fs::read_to_string(assets("burr.toml")).expect("burr");
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "kind",
            good.replace("kind = \"parametric\"", "kind = \"bumpy\""),
            "bumpy",
        ),
        (
            "depth",
            good.replace("depth = 0.01", "depth = -0.01"),
            "feature.depth",
        ),
        (
            "nan",
            good.replace("stiffness = 1e4", "stiffness = nan"),
            "contact.stiffness",
        ),
        (
            "normal",
            good.replace("normal = [-1.0, 0.0, 0.0]", "normal = [-2.0, 0.0, 0.0]"),
            "plane.normal",
        ),
        (
            "typo",
            good.replace("base_width", "base_widht"),
            "base_widht",
        ),
        (
            "mesh",
            "kind = \"mesh\"\n[mesh]\nfile = \"nowhere.obj\"\n".to_string(),
            "mesh.file",
        ),
        (
            "outside",
            good.replace("center = 0.0", "center = 0.5"),
            "feature.center",
        ),
    ];
    for (name, text, needle) in cases {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).expect("write");
        let err = load(&path).expect_err(name);
        let msg = err.to_string();
        assert!(matches!(err, SimError::Wall { .. }), "{name}: {err:?}");
        assert!(
            msg.contains(&format!("{name}.toml")) && msg.contains(needle),
            "{name}: {msg}"
        );
    }
    // Meshes: inconsistent winding and non-manifold edges are errors; a zero-area triangle is
    // removed with a warning.
    let mesh_case = |name: &str, obj: &str| {
        std::fs::write(dir.join(format!("{name}.obj")), obj).expect("write");
        std::fs::write(
            dir.join(format!("{name}.toml")),
            format!("kind = \"mesh\"\n[mesh]\nfile = \"{name}.obj\"\n"),
        )
        .expect("write");
        load(&dir.join(format!("{name}.toml")))
    };
    let square = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n";
    assert!(mesh_case("ok", &format!("{square}f 1 2 3\nf 1 3 4\n")).is_ok());
    let e = mesh_case("wind", &format!("{square}f 1 2 3\nf 1 4 3\n")).expect_err("winding");
    assert!(e.to_string().contains("inconsistent winding"), "{e}");
    let e = mesh_case(
        "nonmanifold",
        &format!("{square}v 0.5 0.5 1\nv 0.5 0.5 -1\nf 1 2 3\nf 1 3 4\nf 1 5 3\nf 1 3 6\n"),
    )
    .expect_err("non-manifold");
    assert!(e.to_string().contains("non-manifold"), "{e}");
    let w = mesh_case(
        "degenerate",
        &format!("{square}v 2 0 0\nf 1 2 3\nf 1 3 4\nf 1 2 5\n"),
    )
    .expect("repaired");
    assert_eq!(w.triangles.len(), 2);
    assert!(
        w.warnings.iter().any(|m| m.contains("zero area")),
        "{:?}",
        w.warnings
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn stl_walls_load_through_the_mesh_route() {
    // An ASCII STL of a 0.2 m square at x = 0.4 facing −x (two facets, vertices repeated per
    // facet as STL does): merged, validated, and pressed like the parametric flat wall.
    let dir = temp_dir("stl");
    let facet = |a: [f64; 3], b: [f64; 3], c: [f64; 3]| {
        format!(
            "facet normal -1 0 0\n outer loop\n  vertex {} {} {}\n  vertex {} {} {}\n  vertex {} {} {}\n endloop\nendfacet\n",
            a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2]
        )
    };
    let (p00, p10, p11, p01) = (
        [0.4, -0.1, 0.4],
        [0.4, 0.1, 0.4],
        [0.4, 0.1, 0.6],
        [0.4, -0.1, 0.6],
    );
    let stl = format!(
        "solid wall\n{}{}endsolid wall\n",
        facet(p00, p11, p10),
        facet(p00, p01, p11)
    );
    std::fs::write(dir.join("square.stl"), stl).expect("write");
    std::fs::write(
        dir.join("square.toml"),
        "kind = \"mesh\"\n[mesh]\nfile = \"square.stl\"\n",
    )
    .expect("write");
    let wall = load(&dir.join("square.toml")).expect("STL wall");
    assert_eq!(wall.triangles.len(), 2);
    assert_eq!(wall.vertices.len(), 4, "duplicate STL vertices merged");
    assert!(
        wall.normals
            .iter()
            .all(|n| (n.into_inner() - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12)
    );
    let c =
        ball_contact(&wall, &Point3::new(0.4 - (R - 3e-3), 0.02, 0.5), R, 1e-3).expect("touching");
    // STL stores f32: 0.4 m is off by up to 6e-9 m, so the depth is good to ~1e-8 m here.
    assert_close(c.depth, 3e-3, 1e-8, "depth on an STL wall");
    let _ = std::fs::remove_dir_all(&dir);
}
