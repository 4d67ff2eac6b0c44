//! The loop's state: what the last step computed at its observation time, kept apart from
//! the log row (the log stage writes the [`Row`](super::Row) from it), and read by
//! [`Stepper`](super::Stepper)'s accessors.

use nalgebra::Vector3;

/// What the last step observed and commanded at its time `t`, on the task axes (x along
/// `into_wall`, y along the motion, z across). Before the first step: the initial pose at
/// `t = 0`, no force, the offsets at rest.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopState {
    /// The observation time \[s\].
    pub t: f64,
    /// Desired tip position `X_d(t)` \[m\].
    pub desired: [f64; 3],
    /// Compliant tip target `X_c(t)` \[m\].
    pub compliant: [f64; 3],
    /// Actual tip position (the ball's surface point along x) \[m\].
    pub actual: [f64; 3],
    /// The sensed force along each task axis, `f_i = −F·e_i` \[N\] (compressive positive on
    /// the constrained axis; the held reading on a bad one).
    pub forces: [f64; 3],
    /// `e_f = f_d − f_x` \[N\].
    pub force_error: f64,
    /// Adapted target stiffness `k(t)` \[N/m\], where defined.
    pub stiffness: Option<f64>,
    /// The offsets `x_dc` in force (the held command) \[m\].
    pub offset: [f64; 3],
    /// Penetration depth \[m\].
    pub depth: f64,
    /// Environment stiffness `k_e(t)` \[N/m\].
    pub wall_stiffness: f64,
    /// The true contact force on the tool \[N, world\].
    pub contact_force: Vector3<f64>,
    /// Joint positions \[rad\].
    pub q: Vec<f64>,
    /// The surface-frame columns: the sensed wrench, the normal and tangential force, the
    /// contact geometry and the estimate (logged for every frame).
    pub surface: SurfaceColumns,
    /// The wrench columns: raw, compensated and true, in the `[sensor] frame`.
    pub wrench: WrenchColumns,
}

/// The wrench columns, after the surface columns: the sensor's raw reading (before its
/// faults), the compensated wrench the controller uses, and the true contact wrench of the
/// environment on the tool, each `(f_x, f_y, f_z, τ_x, τ_y, τ_z)` in the `[sensor] frame`
/// (its axes, about its point) \[N, N·m\].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WrenchColumns {
    /// The raw reading (payload, bias, drift and noise in it).
    pub raw: [f64; 6],
    /// The reading less the compensation.
    pub compensated: [f64; 6],
    /// The environment's wrench on the tool.
    pub truth: [f64; 6],
}

impl WrenchColumns {
    /// Column names, in [`values`](Self::values)' order.
    pub const NAMES: [&'static str; 18] = [
        "fx_raw_n",
        "fy_raw_n",
        "fz_raw_n",
        "tx_raw_nm",
        "ty_raw_nm",
        "tz_raw_nm",
        "fx_comp_n",
        "fy_comp_n",
        "fz_comp_n",
        "tx_comp_nm",
        "ty_comp_nm",
        "tz_comp_nm",
        "fx_true_n",
        "fy_true_n",
        "fz_true_n",
        "tx_true_nm",
        "ty_true_nm",
        "tz_true_nm",
    ];

    /// The values, in [`NAMES`](Self::NAMES)' order.
    pub fn values(&self) -> impl Iterator<Item = f64> + '_ {
        self.raw
            .into_iter()
            .chain(self.compensated)
            .chain(self.truth)
    }
}

/// The columns of the contact in the surface's own frame, logged for every task frame after
/// the joints' (world frame; NaN where undefined, e.g. out of contact).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SurfaceColumns {
    /// The sensor's wrench reading `(f_x, f_y, f_z, τ_x, τ_y, τ_z)` in world axes \[N, N·m\]
    /// (about the sensor's origin; before the injected sensor faults).
    pub wrench_world: [f64; 6],
    /// The same reading in the sensor's own axes.
    pub wrench_sensor: [f64; 6],
    /// The true normal force `N = F·n` \[N\]: the contact force on the tool along the true
    /// surface normal (compressive positive; 0 out of contact).
    pub normal_force: f64,
    /// The true tangential (friction) force `|F − N·n|` \[N\].
    pub tangential_force: f64,
    /// The contact point, the nearest surface point \[m, world\].
    pub contact_point: [f64; 3],
    /// The true surface normal at it (unit, out of the wall), from the wall's geometry.
    pub true_normal: [f64; 3],
    /// The normal the controller presses along (unit, out of the wall): the surface frame's
    /// estimate, or `−into_wall` for the fixed frame.
    pub estimated_normal: [f64; 3],
    /// The angle between the two \[deg\].
    pub normal_error_deg: f64,
    /// The tool axis's tilt from the true normal \[deg\] (the axis that starts along
    /// `into_wall`, against `−n`).
    pub tilt_deg: f64,
    /// The contact point's distance from the path in the tangent plane \[m\] (surface frame,
    /// on a path segment; NaN otherwise).
    pub path_deviation: f64,
    /// Whether the tool touches the wall.
    pub in_contact: bool,
}

impl SurfaceColumns {
    /// Column names, in [`values`](Self::values)' order.
    pub const NAMES: [&'static str; 27] = [
        "fx_world_n",
        "fy_world_n",
        "fz_world_n",
        "tx_world_nm",
        "ty_world_nm",
        "tz_world_nm",
        "fx_sensor_n",
        "fy_sensor_n",
        "fz_sensor_n",
        "tx_sensor_nm",
        "ty_sensor_nm",
        "tz_sensor_nm",
        "f_normal_n",
        "f_tangential_n",
        "contact_x_m",
        "contact_y_m",
        "contact_z_m",
        "n_true_x",
        "n_true_y",
        "n_true_z",
        "n_est_x",
        "n_est_y",
        "n_est_z",
        "normal_error_deg",
        "tilt_deg",
        "path_deviation_m",
        "in_contact",
    ];

    /// The values, in [`NAMES`](Self::NAMES)' order (`in_contact` 1 or 0).
    pub fn values(&self) -> impl Iterator<Item = f64> + '_ {
        self.wrench_world
            .into_iter()
            .chain(self.wrench_sensor)
            .chain([self.normal_force, self.tangential_force])
            .chain(self.contact_point)
            .chain(self.true_normal)
            .chain(self.estimated_normal)
            .chain([
                self.normal_error_deg,
                self.tilt_deg,
                self.path_deviation,
                f64::from(u8::from(self.in_contact)),
            ])
    }
}
