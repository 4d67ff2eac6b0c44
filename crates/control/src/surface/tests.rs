//! Tests of the surface frame: closed forms (friction removed exactly, the alpha-beta filter's
//! zero lag at a constant turn rate, the profiles' integrals), and a kinematic closed loop on a
//! cylinder.

use super::*;

fn unit(x: f64, y: f64, z: f64) -> Unit<Vector3<f64>> {
    Unit::new_normalize(Vector3::new(x, y, z))
}

#[test]
fn friction_is_read_from_the_motion_and_removed_along_the_command() {
    // N = 50 N along n, μ = 0.1 against the sliding direction u ⊥ n, 5 cm/s.
    let n = unit(0.3, -1.0, 0.2);
    let u = Unit::new_normalize(n.cross(&Vector3::z()));
    let force = n.into_inner() * 50.0 - u.into_inner() * 5.0;
    let v = u.into_inner() * 0.05;
    let mut est = NormalEstimator::new(NormalEstimation::default(), n).expect("valid");
    let mut got = n;
    // 2 s: the friction low-pass (5 Hz) has converged to e^(−2π·5·2) ≈ 1e-27 of its start.
    for _ in 0..1000 {
        got = est.update(&force, &v, &v, 2e-3).expect("finite");
    }
    assert!((est.friction() - 0.1).abs() < 1e-12, "{}", est.friction());
    // What is left is the onset factor σ = v/√(v² + v₀²) = 0.9998 of the friction removed:
    // a residual tilt of μ·(1 − σ) ≈ 2e-5 rad.
    let onset = 0.05 / 0.05f64.hypot(1e-3);
    assert!(
        (got.angle(&n) - (0.1 * (1.0 - onset))).abs() < 1e-6,
        "{}",
        got.angle(&n)
    );
    // Uncorrected, the force direction is off by atan μ = 5.7°.
    assert!((Unit::new_normalize(force).angle(&n) - 0.1f64.atan()).abs() < 1e-12);
    // The friction removed is μ̂·σ·(F·n̂) along û: the force plus it is the frictionless 50 N
    // along n, short by the onset's (1 − σ) of the 5 N. Tolerance 1e-3 N: with the residual
    // tilt of 2e-5 rad, F·n̂ differs from 50 N by ~1e-4 N, so the removed force by ~1e-5 N.
    let removed = est.friction_removed();
    assert!(
        (removed - u.into_inner() * (5.0 * onset)).norm() < 1e-3,
        "{removed:?}"
    );
    assert!(
        (force + removed - n.into_inner() * 50.0).norm() < 5.0 * (1.0 - onset) + 1e-3,
        "{:?}",
        force + removed
    );
    // At rest nothing is removed (static friction is not read).
    est.update(&force, &Vector3::zeros(), &Vector3::zeros(), 2e-3)
        .expect("finite");
    assert_eq!(est.friction_removed(), Vector3::zeros());
}

#[test]
fn an_approach_along_the_normal_is_not_read_as_sliding() {
    // Moving into the wall at 0.1 m/s: the velocity is along the force, no friction is read.
    let n = unit(-1.0, 0.0, 0.0);
    let mut est = NormalEstimator::new(NormalEstimation::default(), n).expect("valid");
    for _ in 0..100 {
        let got = est
            .update(
                &(n.into_inner() * 40.0),
                &Vector3::new(0.1, 0.0, 0.01),
                &Vector3::zeros(),
                2e-3,
            )
            .expect("finite");
        assert!(got.angle(&n) < 1e-12);
    }
    assert!(est.friction().abs() < f64::MIN_POSITIVE, "no friction read");
}

#[test]
fn the_first_reading_in_contact_locks_onto_the_force_direction() {
    let mut est =
        NormalEstimator::new(NormalEstimation::default(), unit(0.0, 0.0, 1.0)).expect("valid");
    let force = Vector3::new(1.0, 2.0, 30.0);
    let got = est
        .update(
            &force,
            &Vector3::new(1e-3, 0.0, 0.0),
            &Vector3::zeros(),
            2e-3,
        )
        .expect("finite");
    assert!(got.angle(&Unit::new_normalize(force)) < 1e-12);
    // Out of contact (below min_force) the estimate holds.
    let held = est
        .update(
            &Vector3::new(0.5, 0.0, 0.0),
            &Vector3::zeros(),
            &Vector3::zeros(),
            2e-3,
        )
        .expect("finite");
    assert!(held.angle(&got) < 1e-12);
}

#[test]
fn at_rest_the_estimate_holds_whatever_static_friction_does() {
    // Locked onto the normal, the tool at rest: a tangential force of 0.1·N (static friction
    // at the edge of its cone) does not tilt the estimate; sliding at 5 cm/s with the same
    // force (friction now along −û, μ̂ read from it) does not either.
    let n = unit(0.0, 0.0, 1.0);
    let mut est = NormalEstimator::new(NormalEstimation::default(), n).expect("valid");
    est.update(
        &(n.into_inner() * 50.0),
        &Vector3::zeros(),
        &Vector3::zeros(),
        2e-3,
    )
    .expect("finite");
    let tilted = Vector3::new(5.0, 0.0, 50.0);
    for _ in 0..500 {
        let got = est
            .update(
                &tilted,
                &Vector3::new(1e-4, 0.0, 0.0),
                &Vector3::zeros(),
                2e-3,
            )
            .expect("finite");
        assert!(got.angle(&n) < 1e-12, "{}", got.angle(&n));
    }
    // Sliding along −x against that friction: μ̂ is its running mean from the first reading.
    let v = Vector3::new(-0.05, 0.0, 0.0);
    let got = est.update(&tilted, &v, &v, 2e-3).expect("finite");
    assert!((est.friction() - 0.1).abs() < 1e-12, "{}", est.friction());
    assert!(got.angle(&n) < 1e-3, "{}", got.angle(&n));
}

#[test]
fn a_normal_turning_at_a_constant_rate_is_tracked_without_lag() {
    // ω = 1 rad/s about z (the wave's largest turn rate at 5 cm/s); after the filter settles
    // (θ = 0.73 at 25 Hz and 2 ms: 1000 ticks is ~300 time constants) the error is rounding
    // (an angle read through acos resolves √ε ≈ 1.5e-8 rad), not the first-order lag
    // ω/(2π·f_c) = 6.4 mrad.
    // The tool slides at 5 cm/s along z, across the force (the estimate holds at rest).
    let dt = 2e-3;
    let omega = 1.0;
    let sliding = Vector3::new(0.0, 0.0, 0.05);
    let normal_at = |t: f64| unit((omega * t).cos(), (omega * t).sin(), 0.0);
    let mut est = NormalEstimator::new(NormalEstimation::default(), normal_at(0.0)).expect("valid");
    let mut worst_late = 0.0f64;
    for k in 0..1500 {
        let t = k as f64 * dt;
        let got = est
            .update(&(normal_at(t).into_inner() * 50.0), &sliding, &sliding, dt)
            .expect("finite");
        if k > 1000 {
            worst_late = worst_late.max(got.angle(&normal_at(t)));
        }
    }
    assert!(worst_late < 1e-7, "lag {worst_late} rad");
    assert!((est.rate().z - omega).abs() < 1e-6, "{:?}", est.rate());
}

#[test]
fn a_step_in_the_normal_settles_without_overshoot_past_a_few_percent() {
    // Critically damped: a 10° step is within 0.1° after 40 ms (20 ticks, 5 time constants
    // of 6.4 ms) and never overshoots by more than 15 % of the step (α-β with these gains).
    // The tool slides at 5 cm/s along y, across both normals.
    let dt = 2e-3;
    let sliding = Vector3::new(0.0, 0.05, 0.0);
    let n0 = unit(0.0, 0.0, 1.0);
    let n1 = unit(10f64.to_radians().sin(), 0.0, 10f64.to_radians().cos());
    let mut est = NormalEstimator::new(NormalEstimation::default(), n0).expect("valid");
    est.update(
        &(n0.into_inner() * 50.0),
        &Vector3::zeros(),
        &Vector3::zeros(),
        dt,
    )
    .expect("finite");
    let mut worst_beyond = 0.0f64;
    let mut after = 0.0;
    for k in 0..100 {
        let got = est
            .update(&(n1.into_inner() * 50.0), &sliding, &sliding, dt)
            .expect("finite");
        // Signed position along the step: beyond n1 is overshoot.
        let beyond = got.x.atan2(got.z) - 10f64.to_radians();
        worst_beyond = worst_beyond.max(beyond);
        if k == 40 {
            after = got.angle(&n1);
        }
    }
    assert!(after < 0.1f64.to_radians(), "{after}");
    assert!(worst_beyond < 0.15 * 10f64.to_radians(), "{worst_beyond}");
}

#[test]
fn the_trapezoid_covers_its_length_at_its_speed() {
    let p = SpeedProfile::Trapezoid {
        speed: 0.05,
        ramp: 0.4,
    };
    let length = 0.2;
    let total = p.duration(length);
    assert!((total - (0.2 / 0.05 + 0.4)).abs() < 1e-15);
    assert_eq!(p.at(length, total + 1.0), (length, 0.0));
    assert_eq!(p.at(length, -1.0), (0.0, 0.0));
    // The speed is the derivative of the distance (central differences, h = 1e-6 s: error
    // ~h²·|s'''| ≈ 1e-12·1 m/s, far below the 1e-8 m/s tolerance), continuous, at most 5 cm/s.
    let h = 1e-6;
    let mut previous = 0.0;
    for k in 1..2000 {
        let tau = k as f64 * total / 2000.0;
        let (_, v) = p.at(length, tau);
        let fd = (p.at(length, tau + h).0 - p.at(length, tau - h).0) / (2.0 * h);
        assert!((fd - v).abs() < 1e-8, "at {tau}: {fd} vs {v}");
        assert!(v <= 0.05 + 1e-15);
        assert!((v - previous).abs() < 1e-3, "jump at {tau}");
        previous = v;
    }
    // A short segment ramps up and down at a lower peak.
    let short = p.at(0.01, p.duration(0.01) / 2.0);
    assert!((short.1 - 0.01 / 0.4).abs() < 1e-12);
}

#[test]
fn the_min_jerk_profile_is_the_motion_profile_s() {
    let mj = SpeedProfile::MinJerk { duration: 8.0 };
    let reference = crate::reference::MotionProfile {
        start: 0.0,
        duration: 8.0,
        distance: 0.4,
        strokes: 1,
    };
    for k in 0..=80 {
        let t = f64::from(k) * 0.1;
        let (s, v) = mj.at(0.4, t);
        assert!((s - reference.position(t)).abs() < 1e-15);
        assert!((v - reference.velocity(t)).abs() < 1e-15);
    }
}

fn line_on(direction: Vector3<f64>, length: f64, progress: Progress) -> SurfacePath {
    SurfacePath {
        segments: vec![PathSegment {
            from: None,
            direction: Unit::new_normalize(direction),
            length,
            progress,
        }],
        profile: SpeedProfile::Trapezoid {
            speed: 0.05,
            ramp: 0.2,
        },
        start: 0.0,
        guide: None,
        probe: None,
        gain: 10.0,
    }
}

#[test]
fn on_a_plane_the_tool_moves_along_the_direction_and_back_to_the_line() {
    let mut tracker =
        PathTracker::new(line_on(Vector3::x(), 0.1, Progress::ArcLength)).expect("valid");
    let n = unit(0.0, 0.0, 1.0);
    let inputs = |t, contact| PathInputs {
        t,
        normal: n,
        rate: Vector3::zeros(),
        contact,
        radius: 0.01,
    };
    let first = tracker.update(&inputs(0.0, Vector3::zeros()));
    assert_eq!(first.axes[0], -Vector3::z());
    assert!((first.axes[1] - Vector3::x()).norm() < 1e-15);
    // Mid-cruise on the line: exactly the profile's speed along x.
    let cruise = tracker.update(&inputs(1.0, Vector3::new(0.0, 0.0, 0.0)));
    let (s_d, v_d) = tracker.path().profile.at(0.1, 1.0);
    assert!((cruise.velocity.x - (v_d + 10.0 * s_d)).abs() < 1e-12);
    // 1 mm beside the line (+y): pulled back at k_p·1 mm.
    let beside = tracker.update(&inputs(1.002, Vector3::new(0.0, 1e-3, 0.0)));
    assert!(
        (beside.velocity.y + 10.0 * 1e-3).abs() < 1e-12,
        "{:?}",
        beside.velocity
    );
    // After the end: at rest.
    let done = tracker.update(&inputs(10.0, Vector3::new(0.1, 0.0, 0.0)));
    assert_eq!(done.velocity, Vector3::zeros());
    assert_eq!(done.segment, 1);
}

/// A probe of 3 mm each way over 0.3 s each, before a path at t = 1 s, the contact point moved
/// by the commanded velocity each tick on a plane: at rest before 0.4 s, 3 mm out along the
/// path's direction at 0.7 s and back at 1.0 s (within 20 µm: forward Euler on the sampled
/// profile errs by `v·dt/2`, 19 µm at its 18.75 mm/s peak, which the feedback then removes),
/// the section plane set only when the path begins, and a probe that does not fit before the
/// start refused.
#[test]
fn a_probe_strokes_out_and_back_before_the_path() {
    let mut path = line_on(Vector3::x(), 0.1, Progress::ArcLength);
    path.start = 1.0;
    path.probe = Some(Probe {
        distance: 3e-3,
        duration: 0.3,
    });
    let mut tracker = PathTracker::new(path.clone()).expect("valid");
    let n = unit(0.0, 0.0, 1.0);
    let dt = 2e-3;
    let mut p = Vector3::zeros();
    let mut at = |t: f64, p: &mut Vector3<f64>| {
        let cmd = tracker.update(&PathInputs {
            t,
            normal: n,
            rate: Vector3::zeros(),
            contact: *p,
            radius: 0.0,
        });
        *p += cmd.velocity * dt;
        cmd
    };
    let mut t = 0.0;
    let mut farthest = 0.0f64;
    while t < 1.0 - 1e-9 {
        let cmd = at(t, &mut p);
        if t < 0.4 - 1e-9 {
            assert_eq!(
                cmd.velocity,
                Vector3::zeros(),
                "at rest before the probe, t = {t}"
            );
        }
        assert!(cmd.plane.is_none(), "the probe is not the path");
        farthest = farthest.max(p.x);
        if (t - 0.7).abs() < 1e-9 {
            assert!((p.x - 3e-3).abs() < 2e-5, "out at 0.7 s: {p:?}");
        }
        t += dt;
    }
    assert!((farthest - 3e-3).abs() < 2e-5, "{farthest}");
    assert!(
        p.x.abs() < 2e-5 && p.y.abs() < 1e-12,
        "back at the start: {p:?}"
    );
    let begun = at(1.0, &mut p);
    assert!(begun.plane.is_some(), "the path begins at 1 s");
    path.start = 0.5;
    assert!(
        PathTracker::new(path).is_err(),
        "0.6 s of probe before 0.5 s"
    );
}

/// The contact point moved by the commanded velocity each tick, put back on a convex cylinder
/// of radius `radius` about z through the origin (the surface holding the tool), the normal
/// the exact radial one: over a 90° arc the tool stays in the section plane and covers the arc.
#[test]
fn a_line_follows_a_cylinder_past_the_quarter_arc() {
    let radius = 0.15;
    let arc = std::f64::consts::FRAC_PI_2 * radius;
    let mut tracker =
        PathTracker::new(line_on(Vector3::x(), arc, Progress::ArcLength)).expect("valid");
    let dt = 2e-3;
    // Start at the top (the normal +y), moving along +x: the section plane is z = 0.
    let mut p = Vector3::new(0.0, radius, 0.0);
    let end = tracker.path().end();
    let mut worst_lateral = 0.0f64;
    let mut t = 0.0;
    while t < end + 0.5 {
        let n = Unit::new_normalize(Vector3::new(p.x, p.y, 0.0));
        let cmd = tracker.update(&PathInputs {
            t,
            normal: n,
            rate: Vector3::zeros(),
            contact: p,
            radius: 0.0,
        });
        p += cmd.velocity * dt;
        // Back onto the surface (the force loop's job, ideal here).
        let r = Vector3::new(p.x, p.y, 0.0).norm();
        p.x *= radius / r;
        p.y *= radius / r;
        worst_lateral = worst_lateral.max(p.z.abs());
        t += dt;
    }
    let angle = p.x.atan2(p.y);
    assert!(worst_lateral < 1e-12, "{worst_lateral}");
    // The arc covered: the chord steps put back on the circle lose ~(v·dt)²/(2R) per tick
    // relative to the arc; the progress feedback (k_p = 10/s) removes the lag: within 0.5°.
    assert!(
        (angle - std::f64::consts::FRAC_PI_2).abs() < 0.5f64.to_radians(),
        "{}°",
        angle.to_degrees()
    );
}

#[test]
fn the_orientation_turns_at_its_rate_limit_onto_the_normal() {
    let initial = UnitQuaternion::identity();
    let axis = unit(0.0, 0.0, -1.0);
    let mut o = NormalOrientation::new(initial, axis, 1.0, 5.0, None).expect("valid");
    // The normal tilted 30° about y: the tool axis must go to −n.
    let n = unit(0.5, 0.0, 3f64.sqrt() / 2.0);
    let dt = 2e-3;
    let mut previous = o.current();
    for _ in 0..3000 {
        let now = o.update(&n, dt);
        assert!(previous.angle_to(&now) <= 1.0 * dt + 1e-12);
        previous = now;
    }
    let tool_axis = o.current() * axis.into_inner();
    assert!((tool_axis + n.into_inner()).norm() < 1e-9);
}

#[test]
fn a_segment_along_the_guide_is_refused() {
    let mut path = line_on(Vector3::z(), 0.1, Progress::Projected);
    path.guide = Some(unit(0.0, 0.0, 1.0));
    assert!(PathTracker::new(path).is_err());
}

#[test]
fn the_orientation_servo_bounds_its_acceleration_and_follows_a_turn_without_lag() {
    // A normal turning at 0.33 rad/s about y (5 cm/s over R = 0.15 m), the servo at
    // a = 10 rad/s² and 0.5 rad/s: the spin never changes by more than a·dt a step, and once
    // the turn is steady (after 3 s: the 5 Hz filter and the servo's 0.1 s have settled) the
    // tool axis is on −n to within one step's turn ω·dt = 0.33 mrad (the step moves the tool
    // on by w·dt past the normal it was given) plus 1e-6 — the rate feed-forward leaves no
    // lag (a proportional servo alone would lag ω/k = 33 mrad).
    let axis = unit(0.0, 0.0, -1.0);
    let (a, rate, omega, dt) = (10.0, 0.5, 0.33, 1e-3);
    let mut o =
        NormalOrientation::new(UnitQuaternion::identity(), axis, rate, 5.0, Some(a)).expect("ok");
    let normal_at = |t: f64| unit((omega * t).sin(), 0.0, (omega * t).cos());
    let mut previous = o.spin();
    let mut worst_late = 0.0f64;
    for k in 0..4000 {
        let t = k as f64 * dt;
        o.update(&normal_at(t), dt);
        assert!((o.spin() - previous).norm() <= a * dt * (1.0 + 1e-12));
        assert!(o.spin().norm() <= rate * (1.0 + 1e-12));
        previous = o.spin();
        if k > 3000 {
            let tool_axis = o.current() * axis.into_inner();
            worst_late = worst_late.max(tool_axis.angle(&-normal_at(t).into_inner()));
        }
    }
    assert!(worst_late < omega * dt + 1e-6, "{worst_late} rad");
    assert!(
        NormalOrientation::new(UnitQuaternion::identity(), axis, rate, 5.0, Some(0.0)).is_err()
    );
}
