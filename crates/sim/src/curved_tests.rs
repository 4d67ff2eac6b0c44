//! Curved walls and smooth mesh normals against closed forms.
//!
//! Tolerances: closed-form depths and normals to 1e-12 (a few ulps of the 0.1-1 m
//! coordinates through a handful of operations); finite differences of the distance with a
//! step of 1e-6 m to 1e-6 (truncation `h²·κ ≈ 1e-12·20` plus round-off `ε·|x|/h ≈ 1e-10`).

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Unit, Vector3};

use crate::contact::{BallContact, ball_contact};
use crate::error::SimError;
use crate::surface::Surface;
use crate::wall::{NormalMode, Wall, load, load_str, parse_obj};

const R: f64 = 0.01;

fn cylinder_toml(side: &str, sweep: f64) -> String {
    format!(
        "kind = \"cylinder\"\nname = \"pipe\"\n[cylinder]\naxis_point = [0.45, 0.0, 0.5]\naxis = [0.0, 0.0, 1.0]\nradius = 0.05\nlength = 0.4\nstart = [-0.7071067811865476, 0.7071067811865476, 0.0]\nsweep = {sweep}\nside = \"{side}\"\n"
    )
}

const SPHERE: &str = "kind = \"sphere\"\nname = \"dome\"\n[sphere]\ncenter = [0.45, 0.0, 0.5]\nradius = 0.05\naxis = [-1.0, 0.0, 0.0]\nhalf_angle = 60.0\n";

const WAVE: &str = "kind = \"wave\"\nname = \"wave\"\n[plane]\npoint = [0.4, 0.0, 0.5]\nnormal = [-1.0, 0.0, 0.0]\nalong = [0.0, 0.0, 1.0]\nlength = 0.8\nwidth = 0.3\n[wave]\namplitude = 0.004\nwavelength = 0.05\nphase = 0.3\n";

fn wall(text: &str) -> Wall {
    load_str(text, Path::new("curved.toml")).expect("valid wall")
}

fn contact(w: &Wall, c: Point3<f64>) -> BallContact {
    ball_contact(w, &c, R, 1e-3).expect("touching")
}

fn assert_vec(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64, what: &str) {
    assert!((a - b).norm() <= tol, "{what}: {a:?} vs {b:?}");
}

/// The depth's gradient is −n (the normal is the gradient of the distance).
fn check_gradient(w: &Wall, c: Point3<f64>) {
    let n = contact(w, c).normal;
    let h = 1e-6;
    let mut grad = Vector3::zeros();
    for i in 0..3 {
        let mut e = Vector3::zeros();
        e[i] = h;
        grad[i] = (contact(w, c + e).depth - contact(w, c - e).depth) / (2.0 * h);
    }
    assert_vec(&grad, &-n.into_inner(), 1e-6, "∇depth = −n");
}

#[test]
fn convex_cylinder_depth_and_normal_are_the_closed_forms() {
    let w = wall(&cylinder_toml("outside", 90.0));
    assert!(w.parametric.is_none() && w.surface.is_some());
    // A centre at 0.055 m from the axis toward −x+y (inside the arc 135°..225°), at 0.1 m up.
    for (angle, rho, z) in [
        (PI, 0.055, 0.5),
        (0.8 * PI, 0.0512, 0.6),
        (1.2 * PI, 0.0595, 0.4),
    ] {
        let radial = Vector3::new(angle.cos(), angle.sin(), 0.0);
        let c = Point3::new(0.45, 0.0, z) + radial * rho;
        let k = contact(&w, c);
        assert!(
            (k.depth - (R - (rho - 0.05))).abs() < 1e-12,
            "depth {}",
            k.depth
        );
        assert_vec(&k.normal, &radial, 1e-12, "radial normal");
        assert_vec(
            &k.surface_point.coords,
            &(Point3::new(0.45, 0.0, z) + radial * 0.05).coords,
            1e-12,
            "foot",
        );
        assert_vec(&k.point.coords, &(c - radial * R).coords, 1e-15, "c − r·n");
        assert!(!k.through);
        check_gradient(&w, c);
    }
    // Behind the surface: through, depth r + d.
    let c = Point3::new(0.45 - 0.048, 0.0, 0.5);
    let k = contact(&w, c);
    assert!(k.through && (k.depth - (R + 0.002)).abs() < 1e-12);
}

#[test]
fn concave_cylinder_pushes_toward_the_axis() {
    let w = wall(&cylinder_toml("inside", 360.0));
    for (angle, rho) in [(0.3, 0.045), (2.0, 0.0401), (4.0, 0.049)] {
        let radial = Vector3::new(f64::cos(angle), f64::sin(angle), 0.0);
        let c = Point3::new(0.45, 0.0, 0.52) + radial * rho;
        let k = contact(&w, c);
        assert!(
            (k.depth - (R - (0.05 - rho))).abs() < 1e-12,
            "depth {}",
            k.depth
        );
        assert_vec(&k.normal, &-radial, 1e-12, "inward normal");
        check_gradient(&w, c);
    }
    assert!(ball_contact(&w, &Point3::new(0.45, 0.0, 0.5), R, 1e-3).is_none());
}

#[test]
fn sphere_cap_depth_and_normal_are_the_closed_forms() {
    let w = wall(SPHERE);
    for dir in [Vector3::new(-1.0, 0.0, 0.0), Vector3::new(-1.0, 0.5, 0.3)] {
        let dir = dir.normalize();
        for rho in [0.0405, 0.051, 0.0599] {
            let c = Point3::new(0.45, 0.0, 0.5) + dir * rho;
            let k = contact(&w, c);
            let expected = if rho < 0.05 {
                R + (0.05 - rho)
            } else {
                R - (rho - 0.05)
            };
            assert!(
                (k.depth - expected).abs() < 1e-12,
                "depth {} vs {expected}",
                k.depth
            );
            assert_eq!(k.through, rho < 0.05);
            assert_vec(&k.normal, &dir, 1e-12, "radial normal");
            if rho > 0.05 {
                check_gradient(&w, c);
            }
        }
    }
}

#[test]
fn wave_nearest_point_is_orthogonal_and_nearest() {
    let w = wall(WAVE);
    assert!(matches!(w.surface, Some(Surface::Wave(_))));
    let (a, k, phase) = (0.004, 2.0 * PI / 0.05, 0.3);
    for (x, z) in [
        (0.393, 0.5),
        (0.3935, 0.517),
        (0.391, 0.61),
        (0.404, 0.45),
        (0.392, 0.5233),
    ] {
        let c = Point3::new(x, 0.01, z);
        let near = w.surface.expect("surface").nearest(&c);
        let s = near.point.z - 0.5;
        // On the surface: height along −x is a·sin(k·s + φ).
        assert!(((0.4 - near.point.x) - a * (k * s + phase).sin()).abs() < 1e-15);
        // Orthogonality: c − p is along the normal, i.e. perpendicular to the tangent.
        let tangent = Vector3::new(-a * k * (k * s + phase).cos(), 0.0, 1.0).normalize();
        assert!(
            (c - near.point).dot(&tangent).abs() < 1e-13,
            "orthogonality"
        );
        assert!(
            (c - near.point).normalize().cross(&near.normal).norm() < 1e-9
                || (c - near.point).norm() < 1e-9
        );
        // Nearest: no denser sample of the profile is nearer.
        let brute = (0..200_001)
            .map(|i| {
                let s = (z - 0.5) - 0.05 + 1e-1 * i as f64 / 200_000.0;
                ((0.4 - a * (k * s + phase).sin() - x).powi(2) + (s + 0.5 - z).powi(2)).sqrt()
            })
            .fold(f64::INFINITY, f64::min);
        let d = near.signed_distance.abs();
        assert!(
            d <= brute + 1e-12 && brute - d < 1e-8,
            "d {d} brute {brute}"
        );
        if near.signed_distance > 0.0 && d < R {
            check_gradient(&w, c);
        }
    }
}

#[test]
fn analytic_ray_casts_meet_the_surface_exactly() {
    let x = Unit::new_normalize(Vector3::new(1.0, 0.0, 0.0));
    let o = Point3::new(0.3, 0.0, 0.5);
    let hit = |text: &str| wall(text).cast_ray(&o, &x, 10.0).expect("a hit");
    assert!((hit(&cylinder_toml("outside", 90.0)) - 0.1).abs() < 1e-12);
    assert!((hit(&cylinder_toml("inside", 360.0)) - 0.1).abs() < 1e-12);
    assert!((hit(SPHERE) - 0.1).abs() < 1e-12);
    // The wave at z = 0.5 stands a·sin(φ) toward −x.
    assert!((hit(WAVE) - (0.1 - 0.004 * f64::sin(0.3))).abs() < 1e-12);
}

#[test]
fn curved_walls_export_objs_that_read_back_and_lie_on_the_surface() {
    for text in [
        cylinder_toml("outside", 90.0),
        cylinder_toml("inside", 360.0),
        SPHERE.into(),
        WAVE.into(),
    ] {
        let w = wall(&text);
        let (vertices, triangles) = parse_obj(&w.to_obj()).expect("its own OBJ");
        assert_eq!(
            (vertices.as_slice(), triangles.as_slice()),
            (w.vertices.as_slice(), w.triangles.as_slice())
        );
        let s = w.surface.expect("surface");
        for (t, n) in w.triangles.iter().zip(&w.normals) {
            let [a, b, c] = t.map(|i| w.vertices[i as usize]);
            for p in [a, b, c] {
                assert!(
                    s.nearest(&p).signed_distance.abs() < 1e-12,
                    "vertex on the surface"
                );
            }
            // Wound toward the free side, and the chord within the chord error (1e-4).
            let centroid = Point3::from((a.coords + b.coords + c.coords) / 3.0);
            let near = s.nearest(&centroid);
            assert!(n.dot(&near.normal) > 0.9, "{}: winding", w.name);
            assert!(
                near.signed_distance.abs() <= 1.01e-4,
                "{}: chord {}",
                w.name,
                near.signed_distance
            );
        }
    }
}

#[test]
fn bad_curved_values_name_the_file_and_field() {
    let cyl = cylinder_toml("outside", 90.0);
    for (text, field) in [
        (
            cyl.replace("radius = 0.05", "radius = 0.0"),
            "cylinder.radius",
        ),
        (
            cyl.replace("radius = 0.05", "radius = -1.0"),
            "cylinder.radius",
        ),
        (
            cyl.replace("axis = [0.0, 0.0, 1.0]", "axis = [0.0, 0.0, 2.0]"),
            "cylinder.axis",
        ),
        (cyl.replace("sweep = 90", "sweep = 400"), "cylinder.sweep"),
        (
            cyl.replace(
                "start = [-0.7071067811865476, 0.7071067811865476, 0.0]",
                "start = [0.0, 0.0, 1.0]",
            ),
            "cylinder.start",
        ),
        (
            cyl.replace("length = 0.4", "length = nan"),
            "cylinder.length",
        ),
        (
            SPHERE.replace("center = [0.45, 0.0, 0.5]", "center = [nan, 0.0, 0.5]"),
            "sphere.center",
        ),
        (
            SPHERE.replace("half_angle = 60.0", "half_angle = 190.0"),
            "sphere.half_angle",
        ),
        (
            SPHERE.replace("radius = 0.05", "radius = 0.05\nchord_error = 0.1"),
            "sphere.chord_error",
        ),
        (
            WAVE.replace("wavelength = 0.05", "wavelength = 0.0"),
            "wave.wavelength",
        ),
        (
            WAVE.replace("amplitude = 0.004", "amplitude = -0.004"),
            "wave.amplitude",
        ),
        (
            WAVE.replace("phase = 0.3", "phase = 0.3\ndirection = [1.0, 0.0, 0.0]"),
            "wave.direction",
        ),
    ] {
        match load_str(&text, Path::new("bad.toml")) {
            Err(SimError::Wall { file, field: f, .. }) => {
                assert_eq!(file, PathBuf::from("bad.toml"));
                assert_eq!(f, field);
            }
            other => panic!("{field}: {other:?}"),
        }
    }
}

fn sphere_mesh_wall(dir: &Path, normals: &str) -> Wall {
    // A whole-ish dome (half-angle 80°) tessellated coarsely (chord error 0.5 mm: facets of
    // about 0.2 rad), read back as a mesh wall.
    let text = SPHERE.replace("half_angle = 60.0", "half_angle = 80.0\nchord_error = 5e-4");
    std::fs::create_dir_all(dir).expect("dir");
    std::fs::write(dir.join("dome.obj"), wall(&text).to_obj()).expect("write");
    let toml = format!("kind = \"mesh\"\n[mesh]\nfile = \"dome.obj\"\nnormals = \"{normals}\"\n");
    load_str(&toml, &dir.join("dome.toml")).expect("mesh wall")
}

#[test]
fn smooth_normals_follow_the_sampled_sphere_across_facet_edges() {
    let dir = std::env::temp_dir().join(format!("forcetrack-smooth-{}", std::process::id()));
    let smooth = sphere_mesh_wall(&dir, "auto");
    let faceted = sphere_mesh_wall(&dir, "faceted");
    assert_eq!(
        smooth.normal_mode,
        NormalMode::Smooth,
        "{}",
        smooth.normal_reason
    );
    assert_eq!(faceted.normal_mode, NormalMode::Faceted);
    let facet = smooth.stats.max_dihedral;
    assert!(facet > 0.1, "facet angle {facet}");
    // Along a meridian arc at 5.5 cm from the centre, 0.05 mrad steps across many facet edges.
    let centre = Point3::new(0.45, 0.0, 0.5);
    let (mut worst_turn, mut worst_error, mut faceted_error) = (0.0f64, 0.0f64, 0.0f64);
    let mut last: Option<Vector3<f64>> = None;
    let steps = 10_000;
    let step = 1.0 / steps as f64;
    for i in 0..=steps {
        let a = -0.5 + i as f64 * step;
        let radial = Vector3::new(-a.cos(), 0.3 * a.sin(), a.sin()).normalize();
        let c = centre + radial * 0.055;
        let n = contact(&smooth, c).normal.into_inner();
        worst_error = worst_error.max(n.angle(&radial));
        faceted_error = faceted_error.max(contact(&faceted, c).normal.angle(&radial));
        if let Some(l) = last {
            worst_turn = worst_turn.max(n.angle(&l));
        }
        last = Some(n);
    }
    // The exact normal turns by `step` per step (1e-4 rad); the smooth one by at most twice
    // that (measured 1.2×: its foot moves over the flat facet at R/|c − C| of the centre's
    // rate and halts in the convex edges' wedges), never by a facet angle (0.18 rad). Its
    // error to the sphere's normal is that lag, about d·θ/|c − C| ≈ 0.005·0.18/0.055
    // (measured 7 % of the facet angle, bound 10 %); the faceted normal's is up to half the
    // facet angle (measured 46 %, bound > 30 %).
    assert!(worst_turn < 2.0 * step, "turn {worst_turn}");
    assert!(
        worst_error < 0.1 * facet,
        "smooth error {worst_error}, facet {facet}"
    );
    assert!(faceted_error > 0.3 * facet, "faceted error {faceted_error}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn auto_keeps_the_bundled_obj_walls_faceted() {
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/walls");
    for name in ["flat_obj", "burr_obj", "indent_obj"] {
        let w = load(&assets.join(format!("{name}.toml"))).expect("bundled wall");
        assert_eq!(
            w.normal_mode,
            NormalMode::Faceted,
            "{name}: {}",
            w.normal_reason
        );
        assert!(w.corner_normals.is_empty());
    }
}
