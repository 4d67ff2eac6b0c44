//! The surface frame's part of the loop (`[task] frame = "surface"`): at each control tick the
//! normal estimated from the sensed force and the ball centre's displacement over the period
//! (joint encoders through forward kinematics), the path tracker's frame and velocity, and the
//! tool orientation; between ticks, the ball centre's compliant target integrated from the
//! commanded velocity and the controller's offsets along the frame's axes.
//!
//! The target `P` (the ball centre's) moves by the path's velocity `V` and by the change of
//! the force axis's offset along the normal in force, `P ← P + V·dt − (x_dc(t+dt) − x_dc)·e_x`,
//! so that along the normal it always embodies `−x_dc` (the tangent plane is the path
//! tracker's, position-controlled: the motion axes' impedance is not applied): the law sees the 1-D problem of the fixed frame,
//! with the tool's position along the normal `x = x_d − x_dc + (c − P)·e_x` (`x_d` the task's
//! desired position, constant; `c − P` the inner loop's tracking error) in a frame that slides
//! with the surface.

use forcetrack_control::surface::{
    NormalEstimator, NormalOrientation, PathCommand, PathInputs, PathTracker,
};
use nalgebra::{Unit, UnitQuaternion, Vector3};

use crate::error::Result;
use crate::scenario::LoadedScenario;
use crate::task::Orientation;

/// The surface frame's state.
#[derive(Debug, Clone)]
pub struct SurfaceLoop {
    estimator: NormalEstimator,
    tracker: PathTracker,
    orientation: Option<NormalOrientation>,
    held_orientation: UnitQuaternion<f64>,
    /// The ball centre's compliant target at the step's time \[m, world\].
    target: Vector3<f64>,
    /// The offsets `x_dc,i` the target embodies \[m\].
    embodied: [f64; 3],
    /// The ball centre's commanded velocity over the period \[m/s, world\].
    velocity: Vector3<f64>,
    /// The task axes in force: `−n̂`, `t̂`, `−n̂ × t̂`.
    axes: [Vector3<f64>; 3],
    /// The ball centre at the last tick \[m\].
    last_centre: Option<Vector3<f64>>,
    /// The tracker's last command (its section plane, progress).
    command: Option<PathCommand>,
    /// Time since the estimate's last update \[s\].
    estimator_age: f64,
    radius: f64,
}

impl SurfaceLoop {
    /// The loop of `loaded` (a surface-frame scenario: `None` otherwise), the ball centre's
    /// target at the fixed frame's `X_d(0)` less one radius along `into_wall`.
    pub fn new(loaded: &LoadedScenario) -> Result<Option<Self>> {
        let Some(path) = loaded.surface_path() else {
            return Ok(None);
        };
        let s = loaded.scenario();
        let into = loaded.axes()[0];
        let estimator = NormalEstimator::new(s.task.normal, -into)?;
        let orientation = match s.task.orientation {
            Orientation::Held => None,
            Orientation::Normal => Some(NormalOrientation::new(
                *loaded.orientation(),
                into,
                s.task.orientation_rate,
                s.task.orientation_cutoff_hz,
                s.task.orientation_acceleration,
            )?),
        };
        let radius = s.tool.radius;
        Ok(Some(Self {
            estimator,
            tracker: PathTracker::new(path.clone())?,
            orientation,
            held_orientation: *loaded.orientation(),
            target: loaded.desired_tip(0.0) - into.into_inner() * radius,
            embodied: [0.0; 3],
            velocity: Vector3::zeros(),
            axes: loaded.axes().map(Unit::into_inner),
            last_centre: None,
            command: None,
            estimator_age: 0.0,
            radius,
        }))
    }

    /// The task axes in force.
    pub fn axes(&self) -> &[Vector3<f64>; 3] {
        &self.axes
    }

    /// The estimated normal (out of the wall).
    pub fn normal(&self) -> Unit<Vector3<f64>> {
        self.estimator.normal()
    }

    /// The normal estimator.
    pub fn estimator(&self) -> &NormalEstimator {
        &self.estimator
    }

    /// The tracker's last command: the section plane `(w, b)` in force, the progress.
    pub fn command(&self) -> Option<&PathCommand> {
        self.command.as_ref()
    }

    /// The number of segments of the path.
    pub fn path_segments(&self) -> usize {
        self.tracker.path().segments.len()
    }

    /// The orientation the inner loop tracks.
    pub fn orientation(&self) -> UnitQuaternion<f64> {
        self.orientation
            .as_ref()
            .map_or(self.held_orientation, NormalOrientation::current)
    }

    /// The ball centre's compliant target at the step's time \[m, world\].
    pub fn target(&self) -> Vector3<f64> {
        self.target
    }

    /// The offsets the target embodies \[m\].
    pub fn embodied(&self) -> [f64; 3] {
        self.embodied
    }

    /// The friction the normal estimate removed from the sensed force at the last tick
    /// \[N, world\] ([`NormalEstimator::friction_removed`]).
    pub fn friction_removed(&self) -> Vector3<f64> {
        self.estimator.friction_removed()
    }

    /// The tangential speed commanded along `t̂` \[m/s\].
    pub fn tangential_speed(&self) -> f64 {
        self.velocity.dot(&self.axes[1])
    }

    /// One control tick: the normal from the sensed force `force` \[N, world\] and the ball
    /// centre `centre` \[m\] (its displacement over the period `period` \[s\]), then the frame,
    /// the velocity and the orientation for the period that starts at `t`.
    pub fn tick(
        &mut self,
        force: &Vector3<f64>,
        centre: &Vector3<f64>,
        t: f64,
        period: f64,
    ) -> Result<()> {
        let velocity = self
            .last_centre
            .map_or_else(Vector3::zeros, |c| (centre - c) / period);
        self.last_centre = Some(*centre);
        // The sliding velocity commanded for the period that ends (the tip's, along t̂).
        let commanded = self.axes[1] * self.velocity.dot(&self.axes[1]);
        let n = self
            .estimator
            .update(force, &velocity, &commanded, period)?;
        self.estimator_age = 0.0;
        let cmd = self.tracker.update(&PathInputs {
            t,
            normal: n,
            rate: self.estimator.rate(),
            contact: centre - n.into_inner() * self.radius,
            radius: self.radius,
        });
        self.axes = cmd.axes;
        self.velocity = cmd.velocity;
        self.command = Some(cmd);
        Ok(())
    }

    /// Advances the target over one physics step `dt` \[s\] to the offsets `offsets` \[m\]
    /// in force at its end.
    pub fn advance(&mut self, offsets: [f64; 3], dt: f64) {
        // The orientation turns every physics step toward the estimate, extrapolated at its
        // rate (a turn in steps at the control rate would shake the wrist).
        if let Some(o) = self.orientation.as_mut() {
            let since = self.estimator_age;
            let n = Unit::new_normalize(
                UnitQuaternion::from_scaled_axis(self.estimator.rate() * (since + dt))
                    * self.estimator.normal().into_inner(),
            );
            o.update(&n, dt);
        }
        self.estimator_age += dt;
        // Along the normal only: the tangent plane is the path tracker's, position-controlled
        // (the motion axes' impedance driven by friction, a force proportional to the sliding
        // velocity through the regularised Coulomb law, closes a loop of gain
        // μ·N/(v_ε·b_motion) ≈ 8 at μ = 0.1 — the tool chatters across the path at 1 m/s).
        self.target += self.velocity * dt - self.axes[0] * (offsets[0] - self.embodied[0]);
        self.embodied = offsets;
    }

    /// The law's position along the normal, `x_d − x_dc + (c − P)·e_x` \[m\], for the task's
    /// desired position `desired` and the ball centre `centre`.
    pub fn position(&self, desired: f64, centre: &Vector3<f64>) -> f64 {
        desired - self.embodied[0] + (centre - self.target).dot(&self.axes[0])
    }
}
