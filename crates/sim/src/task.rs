//! The task's frame and path: the paper's fixed axis (`[task] frame = "fixed"`, the default),
//! or the surface frame (`frame = "surface"`), in which the constrained direction is the
//! surface normal estimated on line from the sensed force and the tool's motion
//! ([`forcetrack_control::surface`]) and the motion is a path on the surface.
//!
//! ```toml
//! [task]
//! frame = "surface"            # "fixed" (default) | "surface"
//! orientation = "normal"       # "held" (default) | "normal": the tool axis along the estimate
//! orientation_rate = 0.5       # the turn's rate limit [rad/s], default 0.5
//! orientation_cutoff_hz = 5.0  # the bandwidth of the normal the tool axis follows [Hz]
//! orientation_acceleration = 10.0  # the turn's acceleration limit [rad/s²], default none
//! start = [0.35, 0.0, 0.5]     # as for the fixed frame: the approach along into_wall
//! into_wall = [1.0, 0.0, 0.0]
//! desired_depth = 0.01
//! desired_force = 50.0
//! [task.motion]                # the fixed frame's straight line (and the default path)
//! along = [0.0, 0.0, 1.0]
//! distance = 0.2
//! start = 1.0
//! duration = 6.0
//! [task.path]                  # optional; default: a line along motion.along, motion's timing
//! kind = "line"                # "line" | "polyline" | "raster"
//! start = 1.0                  # [s], default motion.start
//! speed = 0.05                 # cruise speed [m/s] with `ramp` [s] (a trapezoid), or
//! ramp = 0.3                   #   `duration` [s] per segment (minimum jerk); default:
//!                              #   motion.duration, minimum jerk
//! direction = [0.0, 0.0, 1.0]  # line: the world direction projected onto the surface
//! distance = 0.235             # line: the arc length on the surface [m]
//! # waypoints = [[x, y, z], …] # polyline: reached in turn from task.start
//! # center, along, length, width, passes   # raster: zig-zag over a rectangular patch
//! # guide = [-1.0, 0.0, 0.0]   # the section planes' direction, default −into_wall
//! gain = 10.0                  # progress and lateral feedback [1/s]
//! # probe = { distance = 0.003, duration = 0.3 }  # a stroke out and back before the path
//! #                            #   (each way [m], [s]) to read the friction: see below
//! [task.normal]                # the estimate's options (forcetrack_control::surface::NormalEstimation)
//! cutoff_hz = 25.0
//! ```
//!
//! Speeds and distances are the contact point's (the ball's surface point along the estimated
//! normal). A raster's passes run along `along` (default `motion.along`), `length` long,
//! `passes` of them spread over `width` across (`guide × along`), centred on `center`
//! (default `task.start`); the tool goes from its start to the first pass's start first.
//!
//! A `probe` slides the tool out and back along the path's first direction over
//! `[start − 2·duration, start)`, before the motion window: at rest static friction holds the
//! force anywhere within `atan μ` of the normal, so a tool that slid on impact would begin
//! the path from a normal that far off; sliding, the estimator reads `μ` and removes it.

use forcetrack_control::surface::{
    NormalEstimation, PathSegment, Probe, Progress, SpeedProfile, SurfacePath,
};
use nalgebra::{Unit, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::Result;

use crate::error::{positive_scenario_field as positive, scenario_err as sc_err};

/// What a surface path takes from the rest of the task: the start, the approach direction,
/// and the fixed frame's motion (the default path).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskContext {
    /// `task.start` \[m\].
    pub start: [f64; 3],
    /// `task.frame`.
    pub frame: Frame,
    /// `task.orientation`.
    pub orientation: Orientation,
    /// `task.motion.along`.
    pub along: [f64; 3],
    /// `task.motion.distance` \[m\].
    pub distance: f64,
    /// `task.motion.start` \[s\].
    pub motion_start: f64,
    /// `task.motion.duration` \[s\].
    pub duration: f64,
    /// `task.motion.strokes`.
    pub strokes: u32,
}

/// The task frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Frame {
    /// The paper's: one fixed constrained axis `into_wall`, a straight motion.
    #[default]
    Fixed,
    /// The constrained direction is the estimated surface normal; the motion a path on the
    /// surface.
    Surface,
}

/// The tool's orientation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Orientation {
    /// Held at the start's throughout.
    #[default]
    Held,
    /// The tool axis kept along the estimated normal, at `orientation_rate` at most (surface
    /// frame only).
    Normal,
}

/// The kind of a surface path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PathKind {
    /// A straight line along a world direction, projected onto the surface.
    #[default]
    Line,
    /// Waypoints reached in turn.
    Polyline,
    /// A zig-zag over a rectangular patch.
    Raster,
}

/// `[task.path]` (see the module's documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PathSpec {
    /// The kind. Default: a line.
    #[serde(default)]
    pub kind: PathKind,
    /// Start \[s\]. Default: `motion.start`.
    #[serde(default)]
    pub start: Option<f64>,
    /// Cruise speed \[m/s\] (with `ramp`).
    #[serde(default)]
    pub speed: Option<f64>,
    /// Ramp time \[s\] of the trapezoid. Default: 0.3.
    #[serde(default)]
    pub ramp: Option<f64>,
    /// Minimum-jerk duration per segment \[s\] (instead of `speed`).
    #[serde(default)]
    pub duration: Option<f64>,
    /// Line: the direction. Default: `motion.along`.
    #[serde(default)]
    pub direction: Option<[f64; 3]>,
    /// Line: the arc length \[m\]. Default: `motion.distance`.
    #[serde(default)]
    pub distance: Option<f64>,
    /// Polyline: the waypoints \[m, world\].
    #[serde(default)]
    pub waypoints: Vec<[f64; 3]>,
    /// Raster: the patch's centre. Default: `task.start`.
    #[serde(default)]
    pub center: Option<[f64; 3]>,
    /// Raster: the passes' direction. Default: `motion.along`.
    #[serde(default)]
    pub along: Option<[f64; 3]>,
    /// Raster: the passes' length \[m\].
    #[serde(default)]
    pub length: Option<f64>,
    /// Raster: the patch's width across the passes \[m\].
    #[serde(default)]
    pub width: Option<f64>,
    /// Raster: the number of passes (≥ 2).
    #[serde(default)]
    pub passes: Option<u32>,
    /// The section planes' guide direction (out of the wall). Default: `−into_wall`.
    #[serde(default)]
    pub guide: Option<[f64; 3]>,
    /// Feedback gain on progress and lateral position \[1/s\]. Default: 10.
    #[serde(default)]
    pub gain: Option<f64>,
    /// A friction-identification stroke out and back before the path begins. Default: none.
    #[serde(default)]
    pub probe: Option<ProbeSpec>,
}

/// `[task.path] probe = { distance, duration }`: a stroke out and back along the path's first
/// direction, `distance` \[m\] each way in minimum jerk over `duration` \[s\] each way,
/// ending as the path begins ([`forcetrack_control::surface::Probe`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeSpec {
    /// Length of each way \[m\].
    pub distance: f64,
    /// Duration of each way \[s\].
    pub duration: f64,
}

/// A unit vector from a file's field, or an error naming it.
fn unit_field(path: &std::path::Path, field: &str, v: [f64; 3]) -> Result<Unit<Vector3<f64>>> {
    let v = Vector3::from(v);
    if !v.iter().all(|c| c.is_finite()) || v.norm() < 1e-12 {
        return Err(sc_err(path, field, "must be a finite, non-zero direction"));
    }
    Ok(Unit::new_normalize(v))
}

/// The direction `v` made perpendicular to `g`, unit, with the length of the perpendicular part.
fn across(v: Vector3<f64>, g: &Unit<Vector3<f64>>) -> Option<(Unit<Vector3<f64>>, f64)> {
    let p = v - g.into_inner() * v.dot(g);
    let len = p.norm();
    (len > 1e-9).then(|| (Unit::new_normalize(p), len))
}

impl TaskContext {
    /// The surface path of a `frame = "surface"` task (`None` for the fixed frame), built
    /// from `[task.path]` (`spec`) and checked; the scenario at `path` names the field of an
    /// error.
    pub fn surface_path(
        &self,
        path: &std::path::Path,
        spec: Option<&PathSpec>,
        into_wall: &Unit<Vector3<f64>>,
    ) -> Result<Option<SurfacePath>> {
        if self.frame == Frame::Fixed {
            if spec.is_some() || self.orientation == Orientation::Normal {
                return Err(sc_err(
                    path,
                    "task.frame",
                    "[task.path] and orientation = \"normal\" need frame = \"surface\"",
                ));
            }
            return Ok(None);
        }
        let spec = spec.cloned().unwrap_or_default();
        let e = |field: &str, msg: String| sc_err(path, field, msg);
        let guide = match spec.guide {
            Some(g) => unit_field(path, "task.path.guide", g)?,
            None => -*into_wall,
        };
        let profile = match (spec.speed, spec.duration) {
            (Some(_), Some(_)) => {
                return Err(e(
                    "task.path",
                    "give `speed` (a trapezoid) or `duration` (minimum jerk), not both".into(),
                ));
            }
            (Some(speed), None) => SpeedProfile::Trapezoid {
                speed: positive(path, "task.path.speed", speed)?,
                ramp: positive(path, "task.path.ramp", spec.ramp.unwrap_or(0.3))?,
            },
            (None, d) => SpeedProfile::MinJerk {
                duration: positive(path, "task.path.duration", d.unwrap_or(self.duration))?,
            },
        };
        let start = spec.start.unwrap_or(self.motion_start);
        if !(start.is_finite() && start >= 0.0) {
            return Err(e(
                "task.path.start",
                format!("must be finite and >= 0, got {start}"),
            ));
        }
        let segments = match spec.kind {
            PathKind::Line => self.line_segments(path, &spec, &guide)?,
            PathKind::Polyline => {
                if spec.waypoints.is_empty() {
                    return Err(e(
                        "task.path.waypoints",
                        "a polyline needs waypoints".into(),
                    ));
                }
                self.polyline_segments(path, &spec.waypoints, &guide)?
            }
            PathKind::Raster => {
                let waypoints = self.raster_waypoints(path, &spec, &guide)?;
                self.polyline_segments(path, &waypoints, &guide)?
            }
        };
        let surface = SurfacePath {
            segments,
            profile,
            start,
            // A line's section plane holds the normal estimated when it begins; a polyline's
            // and a raster's the guide their waypoints were laid out with.
            guide: (spec.kind != PathKind::Line || spec.guide.is_some()).then_some(guide),
            gain: spec.gain.unwrap_or(10.0),
            probe: match spec.probe {
                Some(p) => Some(Probe {
                    distance: positive(path, "task.path.probe.distance", p.distance)?,
                    duration: positive(path, "task.path.probe.duration", p.duration)?,
                }),
                None => None,
            },
        };
        surface
            .validate()
            .map_err(|err| e("task.path", err.to_string()))?;
        Ok(Some(surface))
    }

    /// A line: `motion.strokes` segments back and forth along the direction, arc length.
    fn line_segments(
        &self,
        path: &std::path::Path,
        spec: &PathSpec,
        guide: &Unit<Vector3<f64>>,
    ) -> Result<Vec<PathSegment>> {
        let d = unit_field(
            path,
            "task.path.direction",
            spec.direction.unwrap_or(self.along),
        )?;
        let (d, _) = across(d.into_inner(), guide)
            .ok_or_else(|| sc_err(path, "task.path.direction", "runs along the surface normal"))?;
        let length = positive(
            path,
            "task.path.distance",
            spec.distance.unwrap_or(self.distance.abs()),
        )?;
        let strokes = if spec.direction.is_none() && spec.distance.is_none() {
            self.strokes.max(1)
        } else {
            1
        };
        let sign = if spec.distance.is_none() && self.distance < 0.0 {
            -1.0
        } else {
            1.0
        };
        Ok((0..strokes)
            .map(|k| PathSegment {
                from: None,
                direction: if (k % 2 == 0) == (sign > 0.0) { d } else { -d },
                length,
                progress: Progress::ArcLength,
            })
            .collect())
    }

    /// Segments from `task.start` through each waypoint, their directions and lengths across
    /// the guide; points that coincide (across the guide) with the previous are skipped.
    fn polyline_segments(
        &self,
        path: &std::path::Path,
        waypoints: &[[f64; 3]],
        guide: &Unit<Vector3<f64>>,
    ) -> Result<Vec<PathSegment>> {
        let mut from = Vector3::from(self.start);
        let mut out = Vec::new();
        for (i, w) in waypoints.iter().enumerate() {
            let w = Vector3::from(*w);
            if !w.iter().all(|c| c.is_finite()) {
                return Err(sc_err(
                    path,
                    &format!("task.path.waypoints[{i}]"),
                    "must be finite",
                ));
            }
            if let Some((direction, length)) = across(w - from, guide) {
                out.push(PathSegment {
                    from: Some(from),
                    direction,
                    length,
                    progress: Progress::Projected,
                });
                from = w;
            }
        }
        if out.is_empty() {
            return Err(sc_err(
                path,
                "task.path.waypoints",
                "every waypoint is the start (across the guide direction)",
            ));
        }
        Ok(out)
    }

    /// A raster's waypoints: `passes` passes of `length` along `along`, spread over `width`.
    fn raster_waypoints(
        &self,
        path: &std::path::Path,
        spec: &PathSpec,
        guide: &Unit<Vector3<f64>>,
    ) -> Result<Vec<[f64; 3]>> {
        let along = unit_field(path, "task.path.along", spec.along.unwrap_or(self.along))?;
        let (along, _) = across(along.into_inner(), guide)
            .ok_or_else(|| sc_err(path, "task.path.along", "runs along the guide direction"))?;
        let side = guide.cross(&along);
        let need = |v: Option<f64>, field: &str| {
            v.ok_or_else(|| sc_err(path, field, "a raster needs it"))
                .and_then(|v| positive(path, field, v))
        };
        let length = need(spec.length, "task.path.length")?;
        let width = need(spec.width, "task.path.width")?;
        let passes = spec.passes.unwrap_or(3);
        if passes < 2 {
            return Err(sc_err(
                path,
                "task.path.passes",
                "a raster needs at least 2 passes",
            ));
        }
        let c = Vector3::from(spec.center.unwrap_or(self.start));
        let mut out = Vec::new();
        for j in 0..passes {
            let v = -0.5 * width + width * f64::from(j) / f64::from(passes - 1);
            let (a, b) = if j % 2 == 0 { (-0.5, 0.5) } else { (0.5, -0.5) };
            for u in [a, b] {
                let p = c + along.into_inner() * (u * length) + side * v;
                out.push([p.x, p.y, p.z]);
            }
        }
        Ok(out)
    }
}

/// The default normal-estimate options, for serde.
pub(crate) fn default_normal() -> NormalEstimation {
    NormalEstimation::default()
}

/// The orientation's default rate limit \[rad/s\], for serde.
pub(crate) fn default_orientation_rate() -> f64 {
    0.5
}

/// The orientation's default bandwidth \[Hz\], for serde.
pub(crate) fn default_orientation_cutoff() -> f64 {
    5.0
}
