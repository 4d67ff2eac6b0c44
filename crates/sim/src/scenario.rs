//! Scenario files: everything one simulation run needs, in TOML, SI units.
//!
//! Paths are relative to the scenario file. Unknown keys are errors (a typo must not silently
//! use a default). Every key with a default may be left out; the defaults are the paper's.
//!
//! ```toml
//! name = "fig06"                      # required
//! description = "…"                   # optional text for reports
//! duration = 10.0                     # required [s]
//! seed = 0                            # seeds the F/T sensor noise (default 0)
//! physics_dt = 0.001                  # physics step [s] (default 1 kHz)
//! control_period = 0.002              # controller period [s] (default the paper's 2 ms)
//! expect_unstable = false             # run even if the stability check rejects the gains
//!
//! [robot]                             # optional: the bundled srs7 arm
//! urdf = "../robots/srs7.urdf"        # default: the bundled srs7 (compiled in)
//! base_xyz = [-0.35, 0.0, 0.0]        # world pose of the root link [m] (default shown)
//! base_rpy = [0.0, 0.0, 0.0]          # [rad]
//! package_paths = []                  # folders searched for package:// meshes
//! locked_joints = {}                  # e.g. { finger_joint1 = 0.0 }
//! motor_stiffness = 1e5               # joint motor stiffness [N·m/rad] (default 1e5)
//! motor_damping = 600.0               # [N·m·s/rad] (default: critical per joint)
//! ik_seed = [0.0, 0.3, 0.0, 1.4, 0.0, 1.0, 0.0]   # start of the initial IK (default: srs7's)
//! min_link_mass = 0.01                # lower bounds for moving bodies, applied with a warning
//! min_link_inertia = 1e-6             #   (MuJoCo's boundmass/boundinertia; default none)
//! command_latency = 0                 # the controller's offsets act this many control periods late
//!
//! [tool]                              # optional
//! link = "tool_tip"                   # URDF link at the ball centre (default tool_tip)
//! offset = [0.0, 0.0, 0.0]            # ball centre in that link's frame [m]
//! radius = 0.01                       # ball radius [m] (default 0.01)
//! sensor_link = "ft_sensor"           # F/T sensor frame (default ft_sensor)
//! payload = "none"                    # what the sensor carries: "none" (massless, default) or
//!                                     #   "urdf" (the links beyond it: forcetrack_sim::payload)
//! mass = 1.2                          # override [kg] (implies a payload; replaces the URDF's
//! com = [0.04, 0.0, 0.045]            #   in the multibody too): COM in the sensor frame [m],
//! inertia = [2e-3, 2e-3, 1e-3, 0.0, 0.0, 0.0]  # [ixx, iyy, izz, ixy, ixz, iyz] about the COM,
//!                                     #   sensor axes [kg·m²]
//!
//! [wall]
//! file = "../walls/flat.toml"         # the wall: swap it by editing this line
//! stiffness = { initial = 2e4, changes = [{ time = 5.0, value = 1e4 }] }  # optional schedule
//!
//! [task]
//! start = [0.4, 0.0, 0.3]             # tool tip (ball surface point) at t = 0 [m]
//! into_wall = [1.0, 0.0, 0.0]         # the constrained axis, the paper's x (unit)
//! desired_position = 0.42             # x_d along into_wall [m] (world coordinate)
//! desired_force = 50.0                # f_d [N]
//! motion = { along = [0.0, 0.0, 1.0], distance = 0.4, start = 1.0, duration = 8.0 }
//!                                     # optional strokes = N: back and forth N times
//!
//! [controller]                        # optional, the paper's values shown
//! law = "variable-stiffness"          # or "pure-impedance", "jung-hsia-bonitz", "seraji-colbaugh"
//! mass = 1.0                          # M [kg]
//! damping = 100.0                     # B [N·s/m]
//! stiffness = 1000.0                  # K0 [N/m]
//! kf = 1000.0                         # k_f
//! kv = 26.0                           # k_v
//! realization = "wall-velocity-feedforward"  # or "equivalent-damping", "literal"
//! nominal_stiffness = 1e4             # k̄_e of the equivalent damping [N/m]
//! derivative_cutoff_hz = 50.0         # literal only: low-pass on ė_f (default none)
//! min_contact_force = 1.0             # wall-velocity-feedforward: observe above this [N]
//! settle_cutoff_hz = 2.0              #   the friction estimate's settled gate: low-pass
//! settle_band = 0.5                   #   [Hz], band [N] and how long the error stays in
//! settle_hold = 0.5                   #   it [s]
//! friction_cutoff_hz = 0.2            #   friction-ratio estimate cut-off [Hz]
//! min_sliding_speed = 0.005           #   estimate friction above this speed [m/s]
//! observer_cutoff_hz = 100.0          #   surface observer bandwidth while sliding [Hz]
//! observer_slope_limit = 0.25         #   its correction ≤ this × sliding speed
//! observer_gate = 2.0                 #   innovations above this [N] restart it
//! eta = 0.08                          # jung-hsia-bonitz: adaptation rate η
//! forgetting = 0.995                  # seraji-colbaugh: estimator forgetting per tick
//! stiffness_prior = 1e4               # seraji-colbaugh: estimator's k_e prior [N/m]
//! motion_mass = 1.0                   # impedance of the two motion axes
//! motion_damping = 100.0
//! motion_stiffness = 1000.0
//!
//! [sensor]                            # optional: forcetrack_sim::sensor::SensorOptions
//! latency = 0                         #   the controller reads the reading this many periods old
//! [contact]                           # optional: forcetrack_sim::contact::ContactModel
//! [watchdog]                          # optional
//! max_force = 1000.0                  # stop above this contact force [N]
//! max_offset = 0.1                    # stop when |x_dc| exceeds this [m] (a diverging filter)
//! max_depth = 0.05                    # tool through the wall beyond this depth [m]
//! hold_bad_readings_for = 0.05        # hold the last valid F/T reading this long [s]
//! [[faults]]                          # optional, any number: see forcetrack_sim::faults
//! kind = "sensor-dropout"
//! start = 3.0
//! duration = 0.05
//! [physics]                           # optional: solver settings
//! substeps = 1                        # Rapier solver substeps per physics step
//! pgs_iterations = 8                  # inner PGS iterations per substep
//! motors = "implicit"                 # or "pgs": how the motor law is solved
//! coriolis = "explicit"               # or "semi-implicit": the velocity-product forces
//! [log]                               # optional
//! every = 1                           # write every N-th step to run.csv (summary: all steps)
//! mcap = false                        # also write run.mcap (ROS 2 messages, docs/mcap.md)
//! [stability]                         # optional: the inner-loop model of the pre-run check
//! inner_loop_hz = 20.0
//! inner_loop_damping = 1.0
//! measurement_delay = false
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::faults::{Fault, FaultKind, FaultSpec};
use forcetrack_control::law::WallFollowing;
use forcetrack_control::peers::{JungParams, SerajiParams};
use forcetrack_control::reference::{MotionProfile, ReferenceLaw, ReferenceModel, WallProfile};
use forcetrack_control::stability::{
    InnerLoopModel, LoopModel, OperatingPoint, StabilityReport, StiffnessScan, analyze,
};
use forcetrack_control::{AxisConfig, AxisMode, ForceTrackingGains, Realization, TargetImpedance};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::contact::{ContactModel, StiffnessProfile};
use crate::error::{Result, SimError};
use crate::ik::{Chain, IkOptions, SeedUsed, solve_with_retries};
use crate::model::{BodyFrame, RobotModel};
use crate::payload::Payload;
use crate::sensor::SensorOptions;
use crate::task::{Frame, Orientation, PathSpec, TaskContext};
use crate::urdf::LoaderOptions;
use crate::wall::{Feature, Wall};
use forcetrack_control::surface::{NormalEstimation, SurfacePath};

fn d_physics() -> f64 {
    1e-3
}
fn f64_nan() -> f64 {
    f64::NAN
}
fn is_nan(v: &f64) -> bool {
    v.is_nan()
}
fn d_control() -> f64 {
    2e-3
}
fn d_base() -> [f64; 3] {
    [-0.35, 0.0, 0.0]
}
fn d_motor() -> f64 {
    1e5
}
fn d_tool_link() -> String {
    "tool_tip".into()
}
fn d_sensor_link() -> String {
    "ft_sensor".into()
}
fn d_radius() -> f64 {
    0.01
}

/// The robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// URDF file; `None`: the bundled srs7.
    #[serde(default)]
    pub urdf: Option<PathBuf>,
    /// World position of the root link \[m\]. Default: (−0.35, 0, 0).
    #[serde(default = "d_base")]
    pub base_xyz: [f64; 3],
    /// World orientation of the root link (roll, pitch, yaw) \[rad\]. Default: 0.
    #[serde(default)]
    pub base_rpy: [f64; 3],
    /// `package://` search folders. Default: none.
    #[serde(default)]
    pub package_paths: Vec<PathBuf>,
    /// Joints locked at a position. Default: none.
    #[serde(default)]
    pub locked_joints: BTreeMap<String, f64>,
    /// Motor stiffness \[N·m/rad\]. Default: 1e5.
    #[serde(default = "d_motor")]
    pub motor_stiffness: f64,
    /// Motor damping \[N·m·s/rad\]. Default: critical per joint.
    #[serde(default)]
    pub motor_damping: Option<f64>,
    /// Seed configuration of the initial IK. Default: srs7's elbow-up posture (or zeros).
    #[serde(default)]
    pub ik_seed: Option<Vec<f64>>,
    /// Lower bound on each moving body's mass \[kg\] (MuJoCo's `boundmass`), applied with a
    /// warning. Default: none (a massless moving body is an error).
    #[serde(default)]
    pub min_link_mass: Option<f64>,
    /// Lower bound on each moving body's principal moments of inertia \[kg·m²\] (MuJoCo's
    /// `boundinertia`), applied with a warning. Default: none.
    #[serde(default)]
    pub min_link_inertia: Option<f64>,
    /// Command latency `M` \[control periods\], 0 to 50: the offsets the controller computes
    /// at tick k take effect at tick k+M. Default: 0.
    #[serde(default)]
    pub command_latency: usize,
}

impl Default for RobotSpec {
    fn default() -> Self {
        Self {
            urdf: None,
            base_xyz: d_base(),
            base_rpy: [0.0; 3],
            package_paths: Vec::new(),
            locked_joints: BTreeMap::new(),
            motor_stiffness: d_motor(),
            motor_damping: None,
            ik_seed: None,
            min_link_mass: None,
            min_link_inertia: None,
            command_latency: 0,
        }
    }
}

/// The ball tool and the F/T sensor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolSpec {
    /// URDF link whose frame (plus `offset`) is the ball centre. Default: `tool_tip`.
    #[serde(default = "d_tool_link")]
    pub link: String,
    /// Ball centre in the link frame \[m\]. Default: 0.
    #[serde(default)]
    pub offset: [f64; 3],
    /// Ball radius \[m\]. Default: 0.01.
    #[serde(default = "d_radius")]
    pub radius: f64,
    /// URDF link of the F/T sensor frame. Default: `ft_sensor`.
    #[serde(default = "d_sensor_link")]
    pub sensor_link: String,
    /// What the sensor carries ([`PayloadKind`]). Default: none (massless).
    #[serde(default, skip_serializing_if = "PayloadKind::is_none")]
    pub payload: PayloadKind,
    /// The payload's mass \[kg\]; given, it implies a payload (the URDF's COM and its
    /// inertia scaled by the mass ratio where `com` and `inertia` are not given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass: Option<f64>,
    /// The payload's centre of mass in the sensor frame \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub com: Option<[f64; 3]>,
    /// The payload's inertia about its centre of mass, sensor axes, `[ixx, iyy, izz, ixy,
    /// ixz, iyz]` \[kg·m²\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia: Option<[f64; 6]>,
}

/// What the F/T sensor carries beyond it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PayloadKind {
    /// Nothing: the reading is the environment's wrench alone (today's behaviour).
    #[default]
    None,
    /// The URDF's links beyond the sensor, as the multibody has them.
    Urdf,
}

impl PayloadKind {
    fn is_none(&self) -> bool {
        *self == PayloadKind::None
    }
}

impl Default for ToolSpec {
    fn default() -> Self {
        Self {
            link: d_tool_link(),
            offset: [0.0; 3],
            radius: d_radius(),
            sensor_link: d_sensor_link(),
            payload: PayloadKind::None,
            mass: None,
            com: None,
            inertia: None,
        }
    }
}

/// The wall.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallSpec {
    /// Wall file (TOML).
    pub file: PathBuf,
    /// Stiffness schedule; default: the wall file's constant stiffness.
    #[serde(default)]
    pub stiffness: Option<StiffnessProfile>,
    /// The Coulomb friction coefficient μ, replacing the wall file's. Default: the file's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<f64>,
}

/// Motion along the wall: minimum jerk.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionSpec {
    /// Unit direction, perpendicular to `into_wall` (the paper's y).
    pub along: [f64; 3],
    /// Distance \[m\].
    pub distance: f64,
    /// Start \[s\].
    pub start: f64,
    /// Duration of a stroke \[s\].
    pub duration: f64,
    /// Strokes, back and forth (default 1: the paper's single move).
    #[serde(default = "one")]
    pub strokes: u32,
}

fn one() -> u32 {
    1
}

impl MotionSpec {
    /// The minimum-jerk profile `y(t)` of this motion.
    pub fn profile(&self) -> MotionProfile {
        MotionProfile {
            start: self.start,
            duration: self.duration,
            distance: self.distance,
            strokes: self.strokes,
        }
    }
}

/// The task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Tool tip (the ball's surface point along `into_wall`) at t = 0 \[m\].
    pub start: [f64; 3],
    /// Unit constrained axis, into the wall (the paper's x).
    pub into_wall: [f64; 3],
    /// Desired position `x_d` along `into_wall` \[m\]: the world position's coordinate along
    /// `into_wall`, `x_d = p·into_wall` (so with `into_wall = [0, 0, -1]`, `0.25` is world
    /// z = −0.25). Give exactly one of this and [`desired_depth`](Self::desired_depth); after
    /// [`Scenario::resolve`] it always holds the resolved `x_d` (NaN in a parsed file that
    /// gives the depth instead).
    #[serde(default = "f64_nan", skip_serializing_if = "is_nan")]
    pub desired_position: f64,
    /// Desired depth beyond the wall surface along `into_wall` \[m\], measured at the start
    /// (where a ray from `start` along `into_wall` meets the wall): `x_d = x_e + depth`. The
    /// direction-free alternative to `desired_position`. Default: not given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub desired_depth: Option<f64>,
    /// Desired force `f_d` \[N\].
    pub desired_force: f64,
    /// The motion along the wall (the fixed frame's; the surface frame's default path).
    pub motion: MotionSpec,
    /// The task frame ([`crate::task`]). Default: fixed.
    #[serde(default, skip_serializing_if = "is_default")]
    pub frame: Frame,
    /// The tool's orientation. Default: held.
    #[serde(default, skip_serializing_if = "is_default")]
    pub orientation: Orientation,
    /// The rate limit of `orientation = "normal"` \[rad/s\]. Default: 0.5 (on the srs7 the
    /// inside of a pipe, R = 0.3 m, goes unstable during the first impact at 1 rad/s; a part
    /// whose normal turns faster under the tool, `v·κ`, needs more: the wave's 1 rad/s).
    #[serde(
        default = "crate::task::default_orientation_rate",
        skip_serializing_if = "is_default_rate"
    )]
    pub orientation_rate: f64,
    /// The bandwidth of the normal the tool axis follows with `orientation = "normal"` \[Hz\].
    /// Default: 5.
    #[serde(
        default = "crate::task::default_orientation_cutoff",
        skip_serializing_if = "is_default_cutoff"
    )]
    pub orientation_cutoff_hz: f64,
    /// The largest angular acceleration of the tool's turn with `orientation = "normal"`
    /// \[rad/s²\]: a servo that turns smoothly instead of reaching the smoothed normal within
    /// each step ([`forcetrack_control::surface::NormalOrientation`]). Default: none (the
    /// rate limit alone). Needed against friction: at μ = 0.1 the wrist's jitter slides the
    /// contact and the tool chatters (10 rad/s² in the bundled curved scenarios).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation_acceleration: Option<f64>,
    /// The surface frame's path. Default: a line along `motion.along`, the motion's timing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathSpec>,
    /// The surface frame's normal estimate. Default: its defaults.
    #[serde(
        default = "crate::task::default_normal",
        skip_serializing_if = "is_default_normal"
    )]
    pub normal: NormalEstimation,
}

fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

fn is_default_rate(v: &f64) -> bool {
    v.to_bits() == crate::task::default_orientation_rate().to_bits()
}

fn is_default_cutoff(v: &f64) -> bool {
    v.to_bits() == crate::task::default_orientation_cutoff().to_bits()
}

fn is_default_normal(v: &NormalEstimation) -> bool {
    *v == NormalEstimation::default()
}

/// Which law runs on the constrained axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LawSpec {
    /// Variable target stiffness (eqs. 6-9).
    #[default]
    VariableStiffness,
    /// Classic impedance (eq. 2).
    PureImpedance,
    /// Peer: Jung, Hsia & Bonitz 2004 (null stiffness, adaptive term; `eta`).
    JungHsiaBonitz,
    /// Peer: after Seraji & Colbaugh 1997 (reference from on-line wall estimates;
    /// `forgetting`, `stiffness_prior`).
    SerajiColbaugh,
}

/// The realization of the D-term.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RealizationSpec {
    /// The D-term as an equivalent damping (sampled-data stable).
    EquivalentDamping,
    /// ė_f by a backward difference (the law as written).
    Literal,
    /// Equivalent damping plus the wall-velocity feed-forward from the sensed force
    /// direction, friction-corrected ([`forcetrack_control::law::WallFollowing`]). The default.
    #[default]
    #[serde(rename = "wall-velocity-feedforward")]
    WallVelocityFeedForward,
}

fn d_m() -> f64 {
    TargetImpedance::PAPER.mass
}
fn d_b() -> f64 {
    TargetImpedance::PAPER.damping
}
fn d_k() -> f64 {
    TargetImpedance::PAPER.stiffness
}
fn d_kf() -> f64 {
    ForceTrackingGains::PAPER.kf
}
fn d_kv() -> f64 {
    ForceTrackingGains::PAPER.kv
}
fn d_kbar() -> f64 {
    1e4
}
fn d_eta() -> f64 {
    JungParams::default().eta
}
fn d_forgetting() -> f64 {
    SerajiParams::default().forgetting
}
fn d_prior() -> f64 {
    SerajiParams::default().k_prior
}
fn d_wall() -> WallFollowing {
    WallFollowing::default()
}
fn d_min_force() -> f64 {
    d_wall().min_contact_force
}
fn d_settle_hz() -> f64 {
    d_wall().settle_cutoff_hz
}
fn d_settle_band() -> f64 {
    d_wall().settle_band
}
fn d_settle_hold() -> f64 {
    d_wall().settle_hold
}
fn d_friction_hz() -> f64 {
    d_wall().friction_cutoff_hz
}
fn d_min_speed() -> f64 {
    d_wall().min_sliding_speed
}
fn d_observer_hz() -> f64 {
    d_wall().observer_cutoff_hz
}
fn d_observer_slope_limit() -> f64 {
    d_wall().observer_slope_limit
}
fn d_observer_gate() -> f64 {
    d_wall().observer_gate
}

/// The controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// Law on the constrained axis. Default: variable stiffness.
    #[serde(default)]
    pub law: LawSpec,
    /// Target mass \[kg\]. Default: 1.
    #[serde(default = "d_m")]
    pub mass: f64,
    /// Target damping \[N·s/m\]. Default: 100.
    #[serde(default = "d_b")]
    pub damping: f64,
    /// Nominal target stiffness k0 \[N/m\]. Default: 1000.
    #[serde(default = "d_k")]
    pub stiffness: f64,
    /// k_f. Default: 1000.
    #[serde(default = "d_kf")]
    pub kf: f64,
    /// k_v. Default: 26.
    #[serde(default = "d_kv")]
    pub kv: f64,
    /// Realization. Default: the wall-velocity feed-forward.
    #[serde(default)]
    pub realization: RealizationSpec,
    /// k̄_e \[N/m\]. Default: 1e4.
    #[serde(default = "d_kbar")]
    pub nominal_stiffness: f64,
    /// Literal only: low-pass on ė_f \[Hz\]. Default: none.
    #[serde(default)]
    pub derivative_cutoff_hz: Option<f64>,
    /// Wall-velocity feed-forward: contact force above which the wall is observed \[N\].
    /// Default: 1.
    #[serde(default = "d_min_force")]
    pub min_contact_force: f64,
    /// Wall-velocity feed-forward: low-pass of the friction estimate's settled gate \[Hz\].
    /// Default: 2.
    #[serde(default = "d_settle_hz")]
    pub settle_cutoff_hz: f64,
    /// Wall-velocity feed-forward: band of the settled gate \[N\]. Default: 0.5.
    #[serde(default = "d_settle_band")]
    pub settle_band: f64,
    /// Wall-velocity feed-forward: how long the error must stay in the band \[s\]. Default: 0.5.
    #[serde(default = "d_settle_hold")]
    pub settle_hold: f64,
    /// Wall-velocity feed-forward: cut-off of the friction-ratio estimate \[Hz\]. Default: 0.2.
    #[serde(default = "d_friction_hz")]
    pub friction_cutoff_hz: f64,
    /// Wall-velocity feed-forward: sliding speed above which friction is estimated \[m/s\].
    /// Default: 0.005.
    #[serde(default = "d_min_speed")]
    pub min_sliding_speed: f64,
    /// Wall-velocity feed-forward: bandwidth of the surface observer that corrects the
    /// direction rate while sliding \[Hz\]; 0 disables it. Default: 100.
    #[serde(default = "d_observer_hz")]
    pub observer_cutoff_hz: f64,
    /// Wall-velocity feed-forward: the observer's correction stays within this times the
    /// sliding speed. Default: 0.25.
    #[serde(default = "d_observer_slope_limit")]
    pub observer_slope_limit: f64,
    /// Wall-velocity feed-forward: innovations above this in force (|ν|·k̂_e) restart the
    /// observer instead of correcting \[N\]. Default: 2.
    #[serde(default = "d_observer_gate")]
    pub observer_gate: f64,
    /// Jung-Hsia-Bonitz: adaptation rate η. Default: 0.08.
    #[serde(default = "d_eta")]
    pub eta: f64,
    /// After Seraji-Colbaugh: forgetting factor of the estimator per tick. Default: 0.995.
    #[serde(default = "d_forgetting")]
    pub forgetting: f64,
    /// After Seraji-Colbaugh: the estimator's stiffness prior \[N/m\]. Default: 1e4.
    #[serde(default = "d_prior")]
    pub stiffness_prior: f64,
    /// Motion axes: target mass \[kg\]. Default: 1.
    #[serde(default = "d_m")]
    pub motion_mass: f64,
    /// Motion axes: target damping \[N·s/m\]. Default: 100.
    #[serde(default = "d_b")]
    pub motion_damping: f64,
    /// Motion axes: target stiffness \[N/m\]. Default: 1000.
    #[serde(default = "d_k")]
    pub motion_stiffness: f64,
}

impl Default for ControllerSpec {
    fn default() -> Self {
        Self {
            law: LawSpec::VariableStiffness,
            mass: d_m(),
            damping: d_b(),
            stiffness: d_k(),
            kf: d_kf(),
            kv: d_kv(),
            realization: RealizationSpec::WallVelocityFeedForward,
            nominal_stiffness: d_kbar(),
            derivative_cutoff_hz: None,
            min_contact_force: d_min_force(),
            settle_cutoff_hz: d_settle_hz(),
            settle_band: d_settle_band(),
            settle_hold: d_settle_hold(),
            friction_cutoff_hz: d_friction_hz(),
            min_sliding_speed: d_min_speed(),
            observer_cutoff_hz: d_observer_hz(),
            observer_slope_limit: d_observer_slope_limit(),
            observer_gate: d_observer_gate(),
            eta: d_eta(),
            forgetting: d_forgetting(),
            stiffness_prior: d_prior(),
            motion_mass: d_m(),
            motion_damping: d_b(),
            motion_stiffness: d_k(),
        }
    }
}

impl ControllerSpec {
    /// The constrained axis's configuration.
    pub fn force_axis(&self) -> AxisConfig {
        AxisConfig {
            impedance: TargetImpedance {
                mass: self.mass,
                damping: self.damping,
                stiffness: self.stiffness,
            },
            mode: match self.law {
                LawSpec::PureImpedance => AxisMode::Impedance,
                LawSpec::JungHsiaBonitz => AxisMode::JungHsiaBonitz {
                    params: JungParams {
                        eta: self.eta,
                        ..JungParams::default()
                    },
                },
                LawSpec::SerajiColbaugh => AxisMode::SerajiColbaugh {
                    params: SerajiParams {
                        forgetting: self.forgetting,
                        k_prior: self.stiffness_prior,
                        ..SerajiParams::default()
                    },
                },
                LawSpec::VariableStiffness => AxisMode::ForceTracking {
                    gains: ForceTrackingGains {
                        kf: self.kf,
                        kv: self.kv,
                    },
                    realization: match self.realization {
                        RealizationSpec::EquivalentDamping => Realization::EquivalentDamping {
                            nominal_stiffness: self.nominal_stiffness,
                        },
                        RealizationSpec::Literal => Realization::Literal {
                            derivative_cutoff_hz: self.derivative_cutoff_hz,
                        },
                        RealizationSpec::WallVelocityFeedForward => {
                            Realization::WallVelocityFeedForward(WallFollowing {
                                nominal_stiffness: self.nominal_stiffness,
                                min_contact_force: self.min_contact_force,
                                settle_cutoff_hz: self.settle_cutoff_hz,
                                settle_band: self.settle_band,
                                settle_hold: self.settle_hold,
                                friction_cutoff_hz: self.friction_cutoff_hz,
                                min_sliding_speed: self.min_sliding_speed,
                                observer_cutoff_hz: self.observer_cutoff_hz,
                                observer_slope_limit: self.observer_slope_limit,
                                observer_gate: self.observer_gate,
                                ..WallFollowing::default()
                            })
                        }
                    },
                },
            },
        }
    }

    /// A motion axis's configuration.
    pub fn motion_axis(&self) -> AxisConfig {
        AxisConfig {
            impedance: TargetImpedance {
                mass: self.motion_mass,
                damping: self.motion_damping,
                stiffness: self.motion_stiffness,
            },
            mode: AxisMode::Impedance,
        }
    }
}

fn d_max_force() -> f64 {
    1000.0
}
fn d_max_offset() -> f64 {
    0.1
}
fn d_max_depth() -> f64 {
    0.05
}
fn d_hold_bad() -> f64 {
    0.05
}

/// Divergence watchdog.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WatchdogSpec {
    /// Largest admissible contact force \[N\]. Default: 1000.
    #[serde(default = "d_max_force")]
    pub max_force: f64,
    /// Largest admissible |x_dc| on any axis \[m\]. Default: 0.1.
    #[serde(default = "d_max_offset")]
    pub max_offset: f64,
    /// Deepest admissible penetration \[m\]; the tool counts as through the wall beyond it.
    /// Default: 0.05 (the contact's search depth: deeper, the wall could not be found).
    #[serde(default = "d_max_depth")]
    pub max_depth: f64,
    /// A missing or non-finite F/T reading is replaced by the last valid one for at most this
    /// long \[s\]; beyond, the run stops cleanly. 0: the first bad reading stops it.
    /// Default: 0.05.
    #[serde(default = "d_hold_bad")]
    pub hold_bad_readings_for: f64,
}

impl Default for WatchdogSpec {
    fn default() -> Self {
        Self {
            max_force: d_max_force(),
            max_offset: d_max_offset(),
            max_depth: d_max_depth(),
            hold_bad_readings_for: d_hold_bad(),
        }
    }
}

fn d_every() -> usize {
    1
}
fn d_substeps() -> usize {
    1
}
fn d_pgs() -> usize {
    crate::arm::ArmOptions::default().pgs_iterations
}

/// Settings of the physics solver that change accuracy and cost (the step itself is the
/// top-level `physics_dt`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsSpec {
    /// Rapier solver substeps per physics step. Default: 1, measured: on the bundled
    /// scenarios the paper's metrics move by less than their tolerances against 4 (Rapier's
    /// default; fig06 e_ss 4.984e-5 vs 4.987e-5 N, fig10 max 0.32 vs 0.42 N) at less than
    /// half the cost of a step (fig10: 25-30 vs 60-62 µs).
    #[serde(default = "d_substeps")]
    pub substeps: usize,
    /// Rapier's inner PGS iterations per substep. Default: 8.
    #[serde(default = "d_pgs")]
    pub pgs_iterations: usize,
    /// How the joint motors are solved: `"implicit"` (the default: exactly, as implicit joint
    /// springs, with the motor row near an effort cap) or `"pgs"` (Rapier's motor rows). See
    /// [`crate::arm::MotorSolver`].
    #[serde(default)]
    pub motors: crate::arm::MotorSolver,
    /// How the arm's velocity-product forces enter a step: `"explicit"` (the default) or
    /// `"semi-implicit"` (Rapier's own). See [`crate::arm::Coriolis`].
    #[serde(default)]
    pub coriolis: crate::arm::Coriolis,
}

impl Default for PhysicsSpec {
    fn default() -> Self {
        Self {
            substeps: d_substeps(),
            pgs_iterations: d_pgs(),
            motors: Default::default(),
            coriolis: Default::default(),
        }
    }
}

/// What the run's CSV log keeps. The summary and the figures always come from every step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogSpec {
    /// Write every N-th physics step to `run.csv` (the first step always). Default: 1.
    #[serde(default = "d_every")]
    pub every: usize,
    /// Also write the run as `run.mcap` in the output folder: ROS 2 messages (CDR) at the
    /// CSV's rows, for Foxglove, rosbag2 and Rerun (`docs/mcap.md`). Default: false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mcap: bool,
}

impl Default for LogSpec {
    fn default() -> Self {
        Self {
            every: d_every(),
            mcap: false,
        }
    }
}

fn d_inner_hz() -> f64 {
    20.0
}
fn d_zeta() -> f64 {
    1.0
}

/// The inner-loop model used by the pre-run stability check.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StabilitySpec {
    /// Natural frequency \[Hz\]. Default: 20.
    #[serde(default = "d_inner_hz")]
    pub inner_loop_hz: f64,
    /// Damping ratio. Default: 1.
    #[serde(default = "d_zeta")]
    pub inner_loop_damping: f64,
    /// One-period measurement delay. Default: false.
    #[serde(default)]
    pub measurement_delay: bool,
}

impl Default for StabilitySpec {
    fn default() -> Self {
        Self {
            inner_loop_hz: d_inner_hz(),
            inner_loop_damping: d_zeta(),
            measurement_delay: false,
        }
    }
}

/// A scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name (the output folder's name in `reproduce`).
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Simulated time \[s\].
    pub duration: f64,
    /// Seed of the sensor noise. Default: 0.
    #[serde(default)]
    pub seed: u64,
    /// Physics step \[s\]. Default: 1e-3.
    #[serde(default = "d_physics")]
    pub physics_dt: f64,
    /// Control period \[s\]. Default: 2e-3.
    #[serde(default = "d_control")]
    pub control_period: f64,
    /// Run even if the stability check predicts instability. Default: false.
    #[serde(default)]
    pub expect_unstable: bool,
    /// Run even if the first impact is predicted above `watchdog.max_force`
    /// ([`LoadedScenario::impact`]). Default: false.
    #[serde(default)]
    pub expect_large_impact: bool,
    /// The robot. Default: the bundled srs7.
    #[serde(default)]
    pub robot: RobotSpec,
    /// The tool. Default: srs7's ball tip.
    #[serde(default)]
    pub tool: ToolSpec,
    /// The wall.
    pub wall: WallSpec,
    /// The task.
    pub task: TaskSpec,
    /// The controller. Default: the paper's.
    #[serde(default)]
    pub controller: ControllerSpec,
    /// The F/T sensor. Default: ideal.
    #[serde(default)]
    pub sensor: SensorOptions,
    /// Contact model options.
    #[serde(default)]
    pub contact: ContactModel,
    /// Divergence watchdog.
    #[serde(default)]
    pub watchdog: WatchdogSpec,
    /// Inner-loop model of the stability check.
    #[serde(default)]
    pub stability: StabilitySpec,
    /// What the CSV log keeps.
    #[serde(default)]
    pub log: LogSpec,
    /// Solver settings.
    #[serde(default)]
    pub physics: PhysicsSpec,
    /// Injected faults ([`crate::faults`]).
    #[serde(default)]
    pub faults: Vec<FaultSpec>,
}

/// A scenario with everything it refers to loaded and checked: immutable after its checks
/// (read it through its accessors; to change a scenario, edit it before it is resolved, with
/// [`Edits`](crate::edit::Edits)).
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    /// The file.
    pub(crate) path: PathBuf,
    /// Its text's FNV-1a 64-bit hash, hex (identifies the exact input of a run).
    pub(crate) hash: String,
    /// The parsed file.
    pub(crate) scenario: Scenario,
    /// The robot model.
    pub(crate) model: Arc<RobotModel>,
    /// Ball centre frame.
    pub(crate) tool: BodyFrame,
    /// F/T sensor frame.
    pub(crate) sensor_frame: BodyFrame,
    /// The wall (shared with the steppers' contacts).
    pub(crate) wall: Arc<Wall>,
    /// Its stiffness in time.
    pub(crate) stiffness: StiffnessProfile,
    /// Initial configuration (tool at `task.start`, axis along `into_wall`).
    pub(crate) q0: Vec<f64>,
    /// The constrained axis (into the wall), the motion axis, and their cross product.
    pub(crate) axes: [Unit<Vector3<f64>>; 3],
    /// Tool orientation held throughout.
    pub(crate) orientation: UnitQuaternion<f64>,
    /// The injected faults, checked (weak motors name a joint of the arm).
    pub(crate) faults: Vec<Fault>,
    /// The IK seed that found `q0`: `robot.ik_seed` (or the default), or a retry.
    pub(crate) start_seed: SeedUsed,
    /// The wall surface along `into_wall` where a ray from `task.start` meets it \[m\]
    /// ([`surface_along`]); `None` when the wall is not ahead of the tool.
    pub(crate) surface_position: Option<f64>,
    /// The surface frame's path (`None` for the fixed frame).
    pub(crate) surface_path: Option<SurfacePath>,
    /// What the sensor carries, in its frame (`None`: massless, today's reading).
    pub(crate) payload: Option<Payload>,
}

use crate::error::positive_scenario_field as positive_field;
pub(crate) use crate::error::scenario_err as sc_err;

/// FNV-1a, 64 bit.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The srs7's default IK seed: elbow up, wrist bent back toward a wall in front.
pub const SRS7_SEED: [f64; 7] = [0.0, 0.3, 0.0, 1.4, 0.0, 1.0, 0.0];

impl Scenario {
    /// Reads, parses, validates and loads a scenario file and everything it names, as the
    /// file says (to change it first, see [`Edits`](crate::edit::Edits)).
    pub fn load(path: &Path) -> Result<LoadedScenario> {
        let (scenario, text): (Scenario, String) = crate::error::read_toml(path, sc_err)?;
        scenario.resolve_hashed(path, &text)
    }

    /// [`load`](Self::load) from the text of a scenario file, as if read from `path` (which
    /// names it in errors and anchors its relative paths).
    pub fn load_str(text: &str, path: &Path) -> Result<LoadedScenario> {
        let scenario: Scenario = crate::error::parse_toml(text, path, sc_err)?;
        scenario.resolve_hashed(path, text)
    }

    /// [`resolve`](Self::resolve), the loaded scenario identified by the hash of `text`, the
    /// text it was parsed from.
    pub(crate) fn resolve_hashed(&self, path: &Path, text: &str) -> Result<LoadedScenario> {
        let mut loaded = self.resolve(path)?;
        loaded.hash = format!("{:016x}", fnv1a(text.as_bytes()));
        Ok(loaded)
    }

    /// Validates the values and loads the robot, tool, wall and initial configuration.
    pub fn resolve(&self, path: &Path) -> Result<LoadedScenario> {
        let e = |field: &str, m: String| sc_err(path, field, m);
        self.check_settings(path)?;
        let [into, along, third] = self.task_axes(path)?;
        self.controller
            .force_axis()
            .validate()
            .map_err(|c| e("controller", c.to_string()))?;
        self.controller
            .motion_axis()
            .validate()
            .map_err(|c| e("controller", c.to_string()))?;
        self.sensor
            .validate()
            .map_err(|c| e("sensor", c.to_string()))?;

        let base = path.parent().unwrap_or(Path::new("."));
        let mut model = self.robot_model(base)?;
        let payload = self.tool_payload(path, &mut model)?;
        let model = Arc::new(model);
        let faults = self.checked_faults(path, &model)?;
        let (tool, sensor_frame) = self.tool_frames(path, &model)?;
        let (wall, stiffness) = self.wall_and_stiffness(path, base)?;
        let t = &self.task;
        // Where the tool meets the wall: the surface along into_wall from the start.
        let surface_position =
            surface_along(&wall, &Vector3::from(t.start), &into, self.tool.radius);
        let mut scenario = self.clone();
        if let Some(depth) = t.desired_depth {
            let x_e = surface_position.ok_or_else(|| {
                e(
                    "task.desired_depth",
                    format!(
                        "no surface of the wall '{}' along task.into_wall = {} from task.start = {:?}: the depth has nothing to be measured from (use task.desired_position, or check into_wall and start)",
                        wall.name,
                        direction_name(&into),
                        t.start
                    ),
                )
            })?;
            scenario.task.desired_position = x_e + depth;
        }

        let (q0, start_seed, orientation) = self.start_configuration(path, &model, tool, &into)?;
        let surface_path = self
            .task_context()
            .surface_path(path, t.path.as_ref(), &into)?;
        t.normal
            .validate()
            .map_err(|c| e("task.normal", c.to_string()))?;
        positive_field(path, "task.orientation_rate", t.orientation_rate)?;
        positive_field(path, "task.orientation_cutoff_hz", t.orientation_cutoff_hz)?;
        if let Some(a) = t.orientation_acceleration {
            positive_field(path, "task.orientation_acceleration", a)?;
        }
        Ok(LoadedScenario {
            path: path.to_path_buf(),
            hash: String::new(),
            scenario,
            model,
            tool,
            sensor_frame,
            wall: Arc::new(wall),
            stiffness,
            q0,
            axes: [into, along, third],
            orientation,
            faults,
            start_seed,
            surface_position,
            surface_path,
            payload,
        })
    }

    /// The payload `[tool]` asks for (the module doc's `payload`, `mass`, `com`, `inertia`),
    /// in the sensor frame; an override replaces the URDF's payload in `model`'s body too, so
    /// that the arm carries what the sensor weighs.
    fn tool_payload(&self, path: &Path, model: &mut RobotModel) -> Result<Option<Payload>> {
        let e = |field: &str, m: String| sc_err(path, field, m);
        let t = &self.tool;
        let overridden = t.mass.is_some() || t.com.is_some() || t.inertia.is_some();
        if t.payload == PayloadKind::None && !overridden {
            return Ok(None);
        }
        let urdf =
            Payload::beyond(model, &t.sensor_link).map_err(|c| e("tool.payload", c.to_string()))?;
        if !overridden {
            return Ok(Some(urdf));
        }
        let mass = t.mass.unwrap_or(urdf.mass);
        if !(mass.is_finite() && mass > 0.0) {
            return Err(e("tool.mass", format!("{mass} kg: must be finite and > 0")));
        }
        let com = t.com.map_or(urdf.com, Vector3::from);
        if !com.iter().all(|v| v.is_finite()) {
            return Err(e("tool.com", "must be finite".into()));
        }
        let inertia = match t.inertia {
            Some([xx, yy, zz, xy, xz, yz]) => {
                nalgebra::Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
            }
            None if urdf.mass > 0.0 => urdf.inertia * (mass / urdf.mass),
            None => nalgebra::Matrix3::zeros(),
        };
        check_inertia(&inertia).map_err(|m| e("tool.inertia", m))?;
        let payload = Payload { mass, com, inertia };
        // The body: minus the URDF's payload, plus the override (both moved into the body frame).
        let frame = model
            .frame(&t.sensor_link)
            .map(|f| (f.body, f.pose))
            .ok_or_else(|| e("tool.sensor_link", format!("no link '{}'", t.sensor_link)))?;
        let body = &mut model.bodies[frame.0];
        let now = Payload {
            mass: body.mass,
            com: body.com,
            inertia: body.inertia,
        };
        let removed = Payload {
            mass: -urdf.mass,
            ..urdf
        };
        let new = now
            .combined(&removed.transformed(&frame.1))
            .combined(&payload.transformed(&frame.1));
        (body.mass, body.com, body.inertia) = (new.mass, new.com, new.inertia);
        Ok(Some(payload))
    }

    /// What the surface path takes from the task.
    fn task_context(&self) -> TaskContext {
        let t = &self.task;
        TaskContext {
            start: t.start,
            frame: t.frame,
            orientation: t.orientation,
            along: t.motion.along,
            distance: t.motion.distance,
            motion_start: t.motion.start,
            duration: t.motion.duration,
            strokes: t.motion.strokes,
        }
    }

    /// The numerical settings: times, the tool radius, the motors, the solver, the watchdog
    /// and the log.
    fn check_settings(&self, path: &Path) -> Result<()> {
        let e = |field: &str, m: String| sc_err(path, field, m);
        let pos = |field: &str, v: f64| positive_field(path, field, v);
        pos("duration", self.duration)?;
        pos("physics_dt", self.physics_dt)?;
        pos("control_period", self.control_period)?;
        let ratio = self.control_period / self.physics_dt;
        if (ratio - ratio.round()).abs() > 1e-9 || ratio.round() < 1.0 {
            return Err(e(
                "control_period",
                format!(
                    "must be a whole multiple of physics_dt ({} s)",
                    self.physics_dt
                ),
            ));
        }
        pos("tool.radius", self.tool.radius)?;
        pos("robot.motor_stiffness", self.robot.motor_stiffness)?;
        let max = forcetrack_control::stability::MAX_LATENCY;
        if self.robot.command_latency > max {
            return Err(e(
                "robot.command_latency",
                format!(
                    "must be 0 to {max} control periods, got {}",
                    self.robot.command_latency
                ),
            ));
        }
        if self.physics.substeps == 0 || self.physics.pgs_iterations == 0 {
            return Err(e(
                "physics",
                "substeps and pgs_iterations must be >= 1".into(),
            ));
        }
        if !(self.watchdog.hold_bad_readings_for.is_finite()
            && self.watchdog.hold_bad_readings_for >= 0.0)
        {
            return Err(e(
                "watchdog.hold_bad_readings_for",
                format!(
                    "must be finite and >= 0, got {}",
                    self.watchdog.hold_bad_readings_for
                ),
            ));
        }
        if self.log.every == 0 {
            return Err(e("log.every", "must be >= 1".into()));
        }
        pos("watchdog.max_force", self.watchdog.max_force)?;
        pos("watchdog.max_offset", self.watchdog.max_offset)?;
        pos("watchdog.max_depth", self.watchdog.max_depth)?;
        if self.watchdog.max_depth > self.contact.search_depth + self.tool.radius {
            return Err(e(
                "watchdog.max_depth",
                format!(
                    "must not exceed contact.search_depth + tool.radius = {} m (deeper, the wall is not found)",
                    self.contact.search_depth + self.tool.radius
                ),
            ));
        }
        Ok(())
    }

    /// The task's checks; its axes: `into_wall`, the motion's `along`, and their cross product.
    fn task_axes(&self, path: &Path) -> Result<[Unit<Vector3<f64>>; 3]> {
        let e = |field: &str, m: String| sc_err(path, field, m);
        let pos = |field: &str, v: f64| positive_field(path, field, v);
        let t = &self.task;
        let unit = |field: &str, v: [f64; 3]| {
            let v = Vector3::from(v);
            if v.iter().all(|c| c.is_finite()) && (v.norm() - 1.0).abs() <= 1e-9 {
                Ok(Unit::new_normalize(v))
            } else {
                Err(e(field, format!("must be a finite unit vector, got {v:?}")))
            }
        };
        let into = unit("task.into_wall", t.into_wall)?;
        let along = unit("task.motion.along", t.motion.along)?;
        if into.dot(&along).abs() > 1e-9 {
            return Err(e(
                "task.motion.along",
                "must be perpendicular to task.into_wall".into(),
            ));
        }
        let third = Unit::new_normalize(into.cross(&along));
        match (t.desired_position.is_nan(), t.desired_depth) {
            (true, None) => {
                return Err(e(
                    "task",
                    "give the target as task.desired_position (x_d along into_wall) or task.desired_depth (m beyond the wall surface)".into(),
                ));
            }
            (false, Some(_)) => {
                return Err(e(
                    "task.desired_depth",
                    "give exactly one of task.desired_position and task.desired_depth, not both"
                        .into(),
                ));
            }
            (true, Some(d)) if !d.is_finite() => {
                return Err(e("task.desired_depth", format!("must be finite, got {d}")));
            }
            (false, None) if !t.desired_position.is_finite() => {
                return Err(e(
                    "task.desired_position",
                    format!("must be finite, got {}", t.desired_position),
                ));
            }
            _ => {}
        }
        for (f, v) in [
            ("task.desired_force", t.desired_force),
            ("task.motion.distance", t.motion.distance),
            ("task.motion.start", t.motion.start),
        ] {
            if !v.is_finite() {
                return Err(e(f, format!("must be finite, got {v}")));
            }
        }
        if !t.start.iter().all(|v| v.is_finite()) {
            return Err(e("task.start", "must be finite".into()));
        }
        pos("task.motion.duration", t.motion.duration)?;
        if t.motion.strokes == 0 {
            return Err(e("task.motion.strokes", "must be >= 1".into()));
        }
        Ok([into, along, third])
    }

    /// The robot: the URDF named (or the bundled srs7) with the scenario's loader options.
    fn robot_model(&self, base: &Path) -> Result<RobotModel> {
        let [rx, ry, rz] = self.robot.base_rpy;
        let options = LoaderOptions {
            package_paths: self
                .robot
                .package_paths
                .iter()
                .map(|p| base.join(p))
                .collect(),
            base_pose: Isometry3::from_parts(
                Translation3::from(Vector3::from(self.robot.base_xyz)),
                UnitQuaternion::from_euler_angles(rx, ry, rz),
            ),
            locked_joints: self
                .robot
                .locked_joints
                .iter()
                .map(|(k, v)| (k.clone(), *v))
                .collect(),
            min_link_mass: self.robot.min_link_mass,
            min_link_inertia: self.robot.min_link_inertia,
            ..LoaderOptions::default()
        };
        let model = match &self.robot.urdf {
            Some(u) => crate::urdf::load_file(&base.join(u), &options)?,
            None => crate::robots::srs7(&options)?,
        };
        Ok(model)
    }

    /// The injected faults, resolved; a weak motor must name a joint of `model`.
    fn checked_faults(&self, path: &Path, model: &RobotModel) -> Result<Vec<Fault>> {
        let e = |field: &str, m: String| sc_err(path, field, m);
        let mut faults = Vec::with_capacity(self.faults.len());
        for (i, spec) in self.faults.iter().enumerate() {
            let f = spec
                .resolve()
                .map_err(|(key, m)| e(&format!("faults[{i}].{key}"), m))?;
            if let FaultKind::WeakMotor { joint, .. } = &f.kind
                && model.joint_index(joint).is_none()
            {
                return Err(e(
                    &format!("faults[{i}].joint"),
                    format!("no joint '{joint}' in the robot"),
                ));
            }
            faults.push(f);
        }
        Ok(faults)
    }

    /// The ball centre's frame and the F/T sensor's, on the same body of `model`.
    fn tool_frames(&self, path: &Path, model: &RobotModel) -> Result<(BodyFrame, BodyFrame)> {
        let e = |field: &str, m: String| sc_err(path, field, m);
        let tool = model
            .body_frame(
                &self.tool.link,
                Isometry3::translation(
                    self.tool.offset[0],
                    self.tool.offset[1],
                    self.tool.offset[2],
                ),
            )
            .ok_or_else(|| {
                e(
                    "tool.link",
                    format!("the robot has no link '{}'", self.tool.link),
                )
            })?;
        let sensor_frame = model
            .body_frame(&self.tool.sensor_link, Isometry3::identity())
            .ok_or_else(|| {
                e(
                    "tool.sensor_link",
                    format!("the robot has no link '{}'", self.tool.sensor_link),
                )
            })?;
        if model.chain_joints(sensor_frame.body) != model.chain_joints(tool.body) {
            return Err(e(
                "tool.sensor_link",
                "the sensor must be on the same body as the tool (no joint between them)".into(),
            ));
        }

        Ok((tool, sensor_frame))
    }

    /// The wall file, loaded, and its stiffness in time (the scenario's profile, or the
    /// wall's constant stiffness).
    fn wall_and_stiffness(&self, path: &Path, base: &Path) -> Result<(Wall, StiffnessProfile)> {
        let e = |field: &str, m: String| sc_err(path, field, m);
        let wall_path = base.join(&self.wall.file);
        if !wall_path.is_file() {
            return Err(e(
                "wall.file",
                format!("{} does not exist", wall_path.display()),
            ));
        }
        let mut wall = crate::wall::load(&wall_path)?;
        if let Some(mu) = self.wall.friction {
            if !(mu.is_finite() && mu >= 0.0) {
                return Err(e(
                    "wall.friction",
                    format!("must be finite and >= 0, got {mu}"),
                ));
            }
            wall.contact.friction = mu;
        }
        let stiffness = self
            .wall
            .stiffness
            .clone()
            .unwrap_or_else(|| StiffnessProfile::constant(wall.contact.stiffness));
        stiffness
            .validate()
            .map_err(|m| e("wall.stiffness", m.to_string()))?;

        Ok((wall, stiffness))
    }

    /// The initial configuration: the ball centre one radius behind the tip at `task.start`,
    /// the tool's z axis into the wall, by IK from the seed (retried from 32 others); with
    /// the seed used and the orientation held.
    fn start_configuration(
        &self,
        path: &Path,
        model: &RobotModel,
        tool: BodyFrame,
        into: &Unit<Vector3<f64>>,
    ) -> Result<(Vec<f64>, SeedUsed, UnitQuaternion<f64>)> {
        let e = |field: &str, m: String| sc_err(path, field, m);
        let t = &self.task;
        let orientation =
            UnitQuaternion::rotation_between(&Vector3::z(), into).unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            });
        let centre = Vector3::from(t.start) - into.into_inner() * self.tool.radius;
        let target = Isometry3::from_parts(Translation3::from(centre), orientation);
        let ik = IkOptions::default();
        let chain = Chain::new(model, tool, &ik).map_err(|m| e("tool.link", m.to_string()))?;
        let seed = match &self.robot.ik_seed {
            Some(s) if s.len() == model.ndofs() => s.clone(),
            Some(s) => {
                return Err(e(
                    "robot.ik_seed",
                    format!(
                        "has {} entries, the robot has {} joints",
                        s.len(),
                        model.ndofs()
                    ),
                ));
            }
            None if model.ndofs() == 7 && self.robot.urdf.is_none() => SRS7_SEED.to_vec(),
            None => model
                .dof_limits()
                .iter()
                .map(|&(lo, hi)| {
                    if lo.is_finite() && hi.is_finite() {
                        0.5 * (lo + hi)
                    } else {
                        0.0
                    }
                })
                .collect(),
        };
        let (q0, start_seed) = solve_with_retries(model, &chain, &target, &seed, &ik, 32)
            .map_err(|m| e("task.start", m.to_string()))?;
        Ok((q0, start_seed, orientation))
    }
}

/// Where a ray from `start` along `into` meets the wall, as a coordinate along `into` \[m\]:
/// the surface the tool first touches. The ray starts two tool radii behind `start` (a tool
/// that starts just inside the wall still finds it) and looks 10 m ahead.
pub fn surface_along(
    wall: &Wall,
    start: &Vector3<f64>,
    into: &Unit<Vector3<f64>>,
    radius: f64,
) -> Option<f64> {
    let back = 2.0 * radius;
    let origin = start - into.into_inner() * back;
    let toi = wall.cast_ray(&nalgebra::Point3::from(origin), into, back + 10.0)?;
    Some((origin + into.into_inner() * toi).dot(into))
}

/// A unit vector as a world direction: `+x`, `−z`, or the components.
pub fn direction_name(v: &Unit<Vector3<f64>>) -> String {
    for (i, axis) in ["x", "y", "z"].iter().enumerate() {
        if (v[i].abs() - 1.0).abs() < 1e-9 {
            return format!("{}{axis}", if v[i] > 0.0 { "+" } else { "−" });
        }
    }
    format!("[{}, {}, {}]", v[0], v[1], v[2])
}

/// Sampling interval of [`LoadedScenario::check_path`] \[s\].
pub const PATH_SAMPLE_S: f64 = 0.01;
/// Largest IK residual along the desired path that [`LoadedScenario::check_path`] accepts,
/// position \[m\]: a tenth of a millimetre (the IK converges to 1e-10 m where the pose is
/// reachable; an unreachable one leaves millimetres or more).
pub const PATH_POSITION_TOLERANCE: f64 = 1e-4;
/// Orientation counterpart of [`PATH_POSITION_TOLERANCE`] \[rad\].
pub const PATH_ORIENTATION_TOLERANCE: f64 = 1e-3;

/// What [`LoadedScenario::check_path`] found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PathCheck {
    /// Samples checked (up to the first failure).
    pub samples: usize,
    /// Largest position residual over the path \[m\].
    pub max_position_residual_m: f64,
    /// Largest orientation residual \[rad\].
    pub max_orientation_residual_rad: f64,
    /// The first step beyond the tolerances, if any.
    pub first_failure: Option<PathFailure>,
}

/// Where the desired path first leaves what the arm can follow.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PathFailure {
    /// Time \[s\].
    pub time: f64,
    /// The ball-centre target then \[m, world\].
    pub target: [f64; 3],
    /// Position residual \[m\].
    pub position_residual_m: f64,
    /// Orientation residual \[rad\].
    pub orientation_residual_rad: f64,
    /// Joints of the chain at (within the IK's margin of) a limit then.
    pub joints_at_limits: Vec<String>,
}

impl PathFailure {
    /// One sentence with the numbers.
    pub fn describe(&self) -> String {
        format!(
            "the desired path is not reachable with the held orientation at t = {:.3} s (ball centre at [{:.4}, {:.4}, {:.4}] m): the IK gets within {:.3e} m, {:.3e} rad{}",
            self.time,
            self.target[0],
            self.target[1],
            self.target[2],
            self.position_residual_m,
            self.orientation_residual_rad,
            if self.joints_at_limits.is_empty() {
                String::from(" (no joint at a limit: out of reach)")
            } else {
                format!("; at their limits: {}", self.joints_at_limits.join(", "))
            }
        )
    }
}

/// Why a run is refused ([`LoadedScenario::refusal`]), with the message `forcetrack run`
/// prints.
#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    /// The stability check rejects the gains.
    Unstable(String),
    /// The predicted first impact exceeds `watchdog.max_force`.
    LargeImpact(String),
}

impl Refusal {
    /// The message: the numbers, and how to proceed.
    pub fn message(&self) -> &str {
        match self {
            Self::Unstable(m) | Self::LargeImpact(m) => m,
        }
    }
}

/// The first impact as the 1-D reference predicts it: the wall pushed to the desired position
/// by a stiff position loop, `k_e·(x_d − x_e)`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImpactEstimate {
    /// Wall surface along `into_wall` at the start, `x_e` \[m\].
    pub surface_position: f64,
    /// Desired position `x_d` along `into_wall` \[m\].
    pub desired_position: f64,
    /// Wall stiffness at t = 0 \[N/m\].
    pub wall_stiffness: f64,
    /// `k_e·(x_d − x_e)` \[N\] (0 when `x_d` is in front of the wall).
    pub force_n: f64,
    /// `watchdog.max_force` \[N\].
    pub max_force_n: f64,
    /// Whether `force_n` is above `max_force_n`.
    pub above_limit: bool,
    /// What a user reads: the numbers, and the likely mistake when above the limit.
    pub message: String,
}

impl LoadedScenario {
    /// The scenario file (or the path its text stands for).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The FNV-1a 64-bit hash (hex) of the text it was parsed from, after any overrides
    /// (identifies the exact input of a run).
    pub fn hash(&self) -> &str {
        &self.hash
    }

    /// The parsed file, with the [`Edits`](crate::edit::Edits) it was loaded with.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The robot model.
    pub fn model(&self) -> &Arc<RobotModel> {
        &self.model
    }

    /// The ball centre's frame on its body.
    pub fn tool(&self) -> BodyFrame {
        self.tool
    }

    /// The F/T sensor's frame on its body.
    pub fn sensor_frame(&self) -> BodyFrame {
        self.sensor_frame
    }

    /// What the sensor carries, in its frame (`None`: a massless tool).
    pub fn payload(&self) -> Option<Payload> {
        self.payload
    }

    /// The wall.
    pub fn wall(&self) -> &Wall {
        &self.wall
    }

    /// The wall's stiffness in time, `k_e(t)`.
    pub fn stiffness(&self) -> &StiffnessProfile {
        &self.stiffness
    }

    /// The initial configuration (tool at `task.start`, axis along `into_wall`) \[rad\].
    pub fn q0(&self) -> &[f64] {
        &self.q0
    }

    /// The task axes: the constrained axis (into the wall), the motion axis, and their cross
    /// product.
    pub fn axes(&self) -> &[Unit<Vector3<f64>>; 3] {
        &self.axes
    }

    /// The surface frame's path; `None` for the paper's fixed frame.
    pub fn surface_path(&self) -> Option<&SurfacePath> {
        self.surface_path.as_ref()
    }

    /// The motion's window `[start, end]` \[s\]: the fixed frame's `task.motion`, or the
    /// surface path's schedule.
    pub fn motion_window(&self) -> (f64, f64) {
        match &self.surface_path {
            Some(p) => (p.start, p.end()),
            None => {
                let m = self.scenario.task.motion.profile();
                (m.start, m.end())
            }
        }
    }

    /// The tool orientation at the start (held throughout unless `orientation = "normal"`).
    pub fn orientation(&self) -> &UnitQuaternion<f64> {
        &self.orientation
    }

    /// The injected faults, checked (weak motors name a joint of the arm).
    pub fn faults(&self) -> &[Fault] {
        &self.faults
    }

    /// The robot's moving joints by name, in the order of [`q0`](Self::q0) (the CSV's `q_*`
    /// columns).
    pub fn joint_names(&self) -> Vec<String> {
        self.model
            .dof_names()
            .into_iter()
            .map(str::to_string)
            .collect()
    }

    /// The IK seed that found [`q0`](Self::q0).
    pub fn start_seed(&self) -> SeedUsed {
        self.start_seed
    }

    /// The wall surface along `into_wall` where a ray from `task.start` meets it \[m\];
    /// `None` when the wall is not ahead of the tool.
    pub fn surface_position(&self) -> Option<f64> {
        self.surface_position
    }

    /// The 1-D sampled loop that the pre-run stability check analyses.
    pub fn loop_model(&self) -> LoopModel {
        let s = &self.scenario;
        LoopModel {
            axis: s.controller.force_axis(),
            period: s.control_period,
            measurement_delay: s.stability.measurement_delay,
            inner_loop: InnerLoopModel::SecondOrder {
                natural_frequency_hz: s.stability.inner_loop_hz,
                damping_ratio: s.stability.inner_loop_damping,
            },
            sensor_latency: s.sensor.latency,
            command_latency: s.robot.command_latency,
        }
    }

    /// The run's latencies in words, `sensor latency N, command latency M control periods`;
    /// `None` when both are 0 (what the stability statements append).
    pub fn latency_text(&self) -> Option<String> {
        let (n, m) = (
            self.scenario.sensor.latency,
            self.scenario.robot.command_latency,
        );
        (n + m > 0).then(|| format!("sensor latency {n}, command latency {m} control periods"))
    }

    /// The stability check over the range of wall stiffness the run will see.
    pub fn stability(&self) -> Result<StabilityReport> {
        let mut ks: Vec<f64> = vec![self.stiffness.initial];
        ks.extend(self.stiffness.changes.iter().map(|c| c.value));
        let (lo, hi) = ks
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &k| (a.min(k), b.max(k)));
        let op = OperatingPoint {
            desired_force: self.scenario.task.desired_force,
            desired_penetration: (self.scenario.task.desired_position - self.wall_position())
                .max(0.0),
            // The sliding phase at the motion's peak speed, on the wall's friction: the
            // wall-velocity feed-forward's friction estimate and surface observer run then
            // (other realizations do not depend on either), with the converged k̂_e.
            sliding_speed: self.scenario.task.motion.profile().peak_speed(),
            friction: self.wall.contact.friction,
            stiffness_estimate: None,
        };
        let scan = StiffnessScan {
            min: lo,
            max: hi,
            points: if hi > lo { 21 } else { 1 },
        };
        Ok(analyze(
            &self.loop_model(),
            self.stiffness.initial,
            &op,
            Some(&scan),
        )?)
    }

    /// Whether the check passes over the whole stiffness range.
    pub fn predicted_stable(&self, report: &StabilityReport) -> bool {
        report.stable && report.scan.as_ref().is_none_or(|s| s.all_stable)
    }

    /// The wall's flat position `x_e` along the constrained axis \[m\] (the plane of a
    /// parametric wall; for a mesh wall, the surface point under the start).
    pub fn wall_position(&self) -> f64 {
        let into = self.axes[0].into_inner();
        match &self.wall.parametric {
            Some((plane, _)) => Vector3::from(plane.point).dot(&into),
            None => self
                .surface_position
                .unwrap_or_else(|| Vector3::from(self.scenario.task.start).dot(&into)),
        }
    }

    /// The first impact predicted by the 1-D reference, `k_e·(x_d − x_e)` with `x_e` the
    /// surface under the start; `None` when the wall is not ahead of the tool along
    /// `into_wall`.
    pub fn impact(&self) -> Option<ImpactEstimate> {
        let x_e = self.surface_position?;
        let s = &self.scenario;
        let x_d = s.task.desired_position;
        let k_e = self.stiffness.initial;
        let force = k_e * (x_d - x_e).max(0.0);
        let limit = s.watchdog.max_force;
        let into = &self.axes[0];
        let dir = direction_name(into);
        let depth = x_d - x_e;
        let mut message = format!(
            "first impact predicted at k_e·(x_d − x_e) = {k_e} N/m × {depth:.4} m = {force:.0} N (x_d = {x_d:.4} and wall surface x_e = {x_e:.4} along into_wall = {dir})"
        );
        let above = force > limit;
        if above {
            message += &format!(
                ", above watchdog.max_force = {limit} N: the run would end in an impact stop."
            );
            let typical = s.task.desired_force / k_e;
            if s.task.desired_depth.is_none() {
                message += &format!(
                    " task.desired_position is a coordinate along into_wall (x_d = p·into_wall), not a world coordinate: {x_d} m is {depth:.4} m beyond the surface."
                );
                let flipped = -x_d - x_e;
                if into.iter().any(|c| *c < -0.5) && (0.0..0.05).contains(&flipped) {
                    message += &format!(
                        " If you meant world {} = {x_d}: that is desired_position = {} ({flipped:.4} m beyond the surface), likely a sign mistake.",
                        dir.trim_start_matches('−'),
                        -x_d
                    );
                }
            }
            message += &format!(
                " Give the target as task.desired_depth (m beyond the surface; f_d/k_e = {typical:.4} m for this force and wall), or set expect_large_impact = true to run it anyway."
            );
        }
        Some(ImpactEstimate {
            surface_position: x_e,
            desired_position: x_d,
            wall_stiffness: k_e,
            force_n: force,
            max_force_n: limit,
            above_limit: above,
            message,
        })
    }

    /// The desired tip position `X_d(t)` \[m, world\]: the start moved to `x_d` along
    /// `into_wall` and along the motion by the motion profile.
    pub fn desired_tip(&self, t: f64) -> Vector3<f64> {
        let s = &self.scenario;
        let [ex, ey, _] = self.axes.map(|a| a.into_inner());
        let start = Vector3::from(s.task.start);
        start
            + ex * (s.task.desired_position - start.dot(&ex))
            + ey * s.task.motion.profile().position(t)
    }

    /// Whether the arm can reach the desired path with the held orientation and within its
    /// joint limits: `X_d(t)` sampled every [`PATH_SAMPLE_S`] over the run (and at its end),
    /// each sample solved by the IK from the previous sample's configuration (from `q0` at
    /// first), as the inner loop follows it. A sample whose pose residual exceeds
    /// [`PATH_POSITION_TOLERANCE`] or [`PATH_ORIENTATION_TOLERANCE`] fails; the first is
    /// reported with the joints at their limits then. Static: the speed of the path against
    /// the joints' velocity limits is not checked, nor the band of at most `x_d − x_e` by
    /// which the force loop moves the tool off `X_d` along `into_wall`.
    pub fn check_path(&self) -> Result<PathCheck> {
        use crate::ik::{Chain, IkOptions, descend};
        let s = &self.scenario;
        let model = &self.model;
        let ex = self.axes[0].into_inner();
        let ik = IkOptions::default();
        let chain = Chain::new(model, self.tool, &ik)?;
        let samples = (s.duration / PATH_SAMPLE_S).ceil().max(1.0) as usize;
        let limits = model.dof_limits();
        let mut q = self.q0.clone();
        let mut check = PathCheck {
            samples: samples + 1,
            max_position_residual_m: 0.0,
            max_orientation_residual_rad: 0.0,
            first_failure: None,
        };
        for k in 0..=samples {
            let t = (k as f64 * PATH_SAMPLE_S).min(s.duration);
            let target = Isometry3::from_parts(
                Translation3::from(self.desired_tip(t) - ex * s.tool.radius),
                self.orientation,
            );
            let (next, dp, dr) = descend(model, &chain, &target, &q, &ik)?;
            check.max_position_residual_m = check.max_position_residual_m.max(dp);
            check.max_orientation_residual_rad = check.max_orientation_residual_rad.max(dr);
            if dp > PATH_POSITION_TOLERANCE || dr > PATH_ORIENTATION_TOLERANCE {
                check.samples = k + 1;
                let at_limits = chain
                    .dofs
                    .iter()
                    .filter(|&&d| {
                        let (lo, hi) = limits[d];
                        next[d] <= lo + ik.limit_margin + 1e-6
                            || next[d] >= hi - ik.limit_margin - 1e-6
                    })
                    .map(|&d| model.dof_names()[d].to_string())
                    .collect();
                check.first_failure = Some(PathFailure {
                    time: t,
                    target: target.translation.vector.into(),
                    position_residual_m: dp,
                    orientation_residual_rad: dr,
                    joints_at_limits: at_limits,
                });
                break;
            }
            q = next;
        }
        Ok(check)
    }

    /// Why `forcetrack run` refuses this scenario, given its stability `report`: gains the
    /// check rejects (unless `expect_unstable`), or a predicted first impact above
    /// `watchdog.max_force` (unless `expect_large_impact`); `None` when it runs.
    pub fn refusal(&self, report: &StabilityReport) -> Option<Refusal> {
        let s = &self.scenario;
        if !self.predicted_stable(report) && !s.expect_unstable {
            return Some(Refusal::Unstable(format!(
                "the stability check rejects these gains (spectral radius {:.6} at k_e = {} N/m, control period {} s, inner loop {} Hz{}): \
                 the run would diverge. Fix the gains (see `forcetrack stability`), or set `expect_unstable = true` to run it anyway.",
                report.spectral_radius,
                report.wall_stiffness,
                s.control_period,
                s.stability.inner_loop_hz,
                self.latency_text()
                    .map_or_else(String::new, |l| format!(", {l}"))
            )));
        }
        self.impact()
            .filter(|i| i.above_limit && !s.expect_large_impact)
            .map(|i| Refusal::LargeImpact(i.message))
    }

    /// The checks before a run, as `forcetrack run` makes them: the stability check over the
    /// run's wall stiffness range, and the first impact. Returns the stability report, or
    /// [`SimError::Refused`] with the [`refusal`](Self::refusal)'s message.
    pub fn preflight(&self) -> Result<StabilityReport> {
        let report = self.stability()?;
        match self.refusal(&report) {
            Some(r) => Err(SimError::Refused {
                file: self.path.clone(),
                message: r.message().to_string(),
            }),
            None => Ok(report),
        }
    }

    /// The paper's 1-D continuous-time reference for this scenario (same wall profile,
    /// stiffness schedule, timing and gains), when the wall is parametric and the stiffness
    /// has no ramps; `None` otherwise.
    pub fn reference(&self) -> Option<ReferenceModel> {
        let (plane, feature) = self.wall.parametric?;
        if self.stiffness.changes.iter().any(|c| c.ramp > 0.0) {
            return None;
        }
        let s = &self.scenario;
        let into = self.axes[0].into_inner();
        let along = self.axes[1].into_inner();
        let plane_normal = Vector3::from(plane.normal);
        if (plane_normal + into).norm() > 1e-9 {
            return None;
        }
        // The reference measures the apex from the start of the motion.
        let feature = feature.map(|f| {
            let apex = Vector3::from(plane.point) + Vector3::from(plane.along) * f.center;
            Feature {
                center: (apex - Vector3::from(s.task.start)).dot(&along),
                ..f
            }
        });
        let law = match s.controller.law {
            LawSpec::PureImpedance => ReferenceLaw::PureImpedance,
            // The 1-D reference integrates the paper's laws only.
            LawSpec::JungHsiaBonitz | LawSpec::SerajiColbaugh => return None,
            LawSpec::VariableStiffness => ReferenceLaw::VariableStiffness {
                gains: ForceTrackingGains {
                    kf: s.controller.kf,
                    kv: s.controller.kv,
                },
            },
        };
        Some(ReferenceModel {
            impedance: TargetImpedance {
                mass: s.controller.mass,
                damping: s.controller.damping,
                stiffness: s.controller.stiffness,
            },
            law,
            desired_position: s.task.desired_position,
            desired_force: s.task.desired_force,
            wall: WallProfile {
                position: self.wall_position(),
                feature,
            },
            stiffness: self.stiffness.clone(),
            motion: s.task.motion.profile(),
            duration: s.duration,
            // The integration is exact whatever the step; the step sets the trace's
            // resolution, so a long run keeps at most 1e5 samples (0.1 ms for the paper's 10 s).
            step: (s.duration / 1e5).max(1e-4),
            initial_offset: 0.0,
        })
    }
}

/// An inertia tensor is physical: finite, principal moments `≥ 0` and obeying the triangle
/// inequality (`I_a ≤ I_b + I_c`, within 1e-12 of the largest).
fn check_inertia(i: &nalgebra::Matrix3<f64>) -> std::result::Result<(), String> {
    if !i.iter().all(|v| v.is_finite()) {
        return Err("must be finite".into());
    }
    let e = i.symmetric_eigen().eigenvalues;
    let tol = 1e-12 * e.amax().max(1e-300);
    let sum = e.sum();
    if e.iter().any(|&v| v < -tol || v > sum - v + tol) {
        return Err(format!(
            "principal moments {:?} kg·m² are not physical (each >= 0 and at most the sum of the other two)",
            e.as_slice()
        ));
    }
    Ok(())
}
