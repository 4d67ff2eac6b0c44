//! The log stage: the [`Row`] a step hands its sink, written from the loop's
//! [`LoopState`] and the motor targets in force, and the CSV text of rows.
//!
//! The row is a view of the state, never read back by the loop: the accessors of
//! [`Stepper`](super::Stepper) read the state, the sink and the CSV read the row.

use super::state::LoopState;
pub use super::state::{SurfaceColumns, WrenchColumns};

/// One logged physics step. Positions are world coordinates along the task axes: `x` along
/// `into_wall` (the paper's x), `y` along the motion (the paper's y), `z` across.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Time \[s\].
    pub t: f64,
    /// Desired tip position `X_d` on (x, y, z) \[m\].
    pub desired: [f64; 3],
    /// Compliant tip target `X_c` \[m\].
    pub compliant: [f64; 3],
    /// Actual tip position (ball surface point along x) \[m\].
    pub actual: [f64; 3],
    /// Desired force `f_d` \[N\].
    pub desired_force: f64,
    /// Measured force along x \[N\] (compressive positive).
    pub force: f64,
    /// `e_f = f_d − f` \[N\].
    pub force_error: f64,
    /// Adapted target stiffness `k(t)` \[N/m\], when defined.
    pub stiffness: Option<f64>,
    /// Filter offsets `x_dc` on (x, y, z) \[m\] (held values).
    pub offset: [f64; 3],
    /// Penetration depth \[m\].
    pub depth: f64,
    /// Environment stiffness `k_e(t)` \[N/m\].
    pub wall_stiffness: f64,
    /// Joint positions \[rad\].
    pub q: Vec<f64>,
    /// Joint motor targets \[rad\].
    pub q_target: Vec<f64>,
    /// The surface columns, after the joints'.
    pub surface: SurfaceColumns,
    /// The wrench columns, after the surface columns.
    pub wrench: WrenchColumns,
}

impl Row {
    /// An empty row for `ndofs` joints with the desired force `f_d` \[N\] (the buffers
    /// reserved, so that writing it allocates nothing).
    pub(super) fn new(ndofs: usize, desired_force: f64) -> Self {
        Self {
            t: 0.0,
            desired: [0.0; 3],
            compliant: [0.0; 3],
            actual: [0.0; 3],
            desired_force,
            force: 0.0,
            force_error: 0.0,
            stiffness: None,
            offset: [0.0; 3],
            depth: 0.0,
            wall_stiffness: 0.0,
            q: Vec::with_capacity(ndofs),
            q_target: Vec::with_capacity(ndofs),
            surface: SurfaceColumns::default(),
            wrench: WrenchColumns::default(),
        }
    }

    /// The log stage: overwrites every field but `desired_force` from `state` and the motor
    /// targets in force `q_target` \[rad\] (the previous step's inner-loop output). Reuses
    /// the row's buffers: allocation-free once they hold the arm's joints.
    pub(super) fn write_from(&mut self, state: &LoopState, q_target: &[f64]) {
        self.t = state.t;
        self.desired = state.desired;
        self.compliant = state.compliant;
        self.actual = state.actual;
        self.force = state.forces[0];
        self.force_error = state.force_error;
        self.stiffness = state.stiffness;
        self.offset = state.offset;
        self.depth = state.depth;
        self.wall_stiffness = state.wall_stiffness;
        self.q.clear();
        self.q.extend(state.q.iter().copied());
        self.q_target.clear();
        self.q_target.extend_from_slice(q_target);
        self.surface = state.surface;
        self.wrench = state.wrench;
    }
}

/// The CSV header line (with its newline). Columns: `t_s, x_d_m, y_d_m, z_d_m, x_c_m, y_c_m,
/// z_c_m, x_m, y_m, z_m, f_d_n, f_n, e_f_n, k_n_per_m, x_dc_m, y_dc_m, z_dc_m, depth_m,
/// k_e_n_per_m`, then `q_<joint>_rad` and `q_target_<joint>_rad` for every joint, then the
/// surface columns ([`SurfaceColumns::NAMES`]), then the wrench columns
/// ([`WrenchColumns::NAMES`]).
pub fn csv_header(joints: &[String]) -> String {
    let mut s = String::from(
        "t_s,x_d_m,y_d_m,z_d_m,x_c_m,y_c_m,z_c_m,x_m,y_m,z_m,f_d_n,f_n,e_f_n,k_n_per_m,x_dc_m,y_dc_m,z_dc_m,depth_m,k_e_n_per_m",
    );
    for j in joints {
        s += &format!(",q_{j}_rad");
    }
    for j in joints {
        s += &format!(",q_target_{j}_rad");
    }
    for name in SurfaceColumns::NAMES.iter().chain(&WrenchColumns::NAMES) {
        s.push(',');
        s.push_str(name);
    }
    s.push('\n');
    s
}

/// The CSV's column names for a run of `joints`, in order (`t_s`, …, `q_target_<joint>_rad`).
pub fn column_names(joints: &[String]) -> Vec<String> {
    csv_header(joints)
        .trim_end()
        .split(',')
        .map(str::to_string)
        .collect()
}

/// The values of `r` in the CSV's column order; `k_n_per_m` is NaN where the CSV leaves it
/// empty (no adapted stiffness).
pub fn row_values(r: &Row) -> impl Iterator<Item = f64> + '_ {
    [r.t]
        .into_iter()
        .chain(r.desired)
        .chain(r.compliant)
        .chain(r.actual)
        .chain([
            r.desired_force,
            r.force,
            r.force_error,
            r.stiffness.unwrap_or(f64::NAN),
        ])
        .chain(r.offset)
        .chain([r.depth, r.wall_stiffness])
        .chain(r.q.iter().copied())
        .chain(r.q_target.iter().copied())
        .chain(r.surface.values())
        .chain(r.wrench.values())
}

/// The index of `k_n_per_m` among [`row_values`]: the column the CSV leaves empty where the
/// adapted stiffness is undefined.
const STIFFNESS_COLUMN: usize = 13;

/// Appends one CSV line for `r` to `out`: [`row_values`] in shortest round-trip form (see
/// [`push_number`]), `k_n_per_m` empty where undefined.
pub fn write_csv_row(out: &mut String, r: &Row) {
    for (i, v) in row_values(r).enumerate() {
        if i > 0 {
            out.push(',');
        }
        if i != STIFFNESS_COLUMN || r.stiffness.is_some() {
            push_number(out, v);
        }
    }
    out.push('\n');
}

/// Appends `v` in the shortest form that parses back to the same `f64`: plain decimals
/// (`0.42`, `50`, `0.001`), scientific notation for small or large magnitudes (`-8.6e-6`,
/// `8.852837377670027e-36`), `NaN`, `inf`, `-inf`. (std's `Display` writes the same digits
/// but spells a tiny number out in full, 36 zeros for that one, and is several times slower:
/// the CSV's formatting was a tenth of `reproduce`.)
pub fn push_number(out: &mut String, v: f64) {
    let mut buffer = zmij::Buffer::new();
    let s = buffer.format(v);
    // Whole numbers as `Display` writes them: `50`, not `50.0`.
    out.push_str(s.strip_suffix(".0").unwrap_or(s));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn number(v: f64) -> String {
        let mut s = String::new();
        push_number(&mut s, v);
        s
    }

    #[test]
    fn numbers_in_shortest_round_trip_form() {
        assert_eq!(number(50.0), "50");
        assert_eq!(number(0.42), "0.42");
        assert_eq!(number(-0.0000086), "-8.6e-6");
        assert_eq!(number(0.001), "0.001");
        assert_eq!(number(8.852837377670027e-36), "8.852837377670027e-36");
        assert_eq!(number(f64::NAN), "NaN");
        assert_eq!(number(f64::INFINITY), "inf");
        assert_eq!(number(f64::NEG_INFINITY), "-inf");
        for v in [0.1 + 0.2, 1e300, -3.0e-7, 12345.678] {
            assert_eq!(number(v).parse::<f64>().ok(), Some(v));
        }
    }

    fn row() -> Row {
        Row {
            t: 0.5,
            desired: [0.42, 1.0, -2.0],
            compliant: [0.41, 1.0, -2.0],
            actual: [0.4, 1.0, -2.0],
            desired_force: 10.0,
            force: 9.5,
            force_error: 0.5,
            stiffness: None,
            offset: [0.01, 0.0, 0.0],
            depth: 0.001,
            wall_stiffness: 10000.0,
            q: vec![0.1, -0.2],
            q_target: vec![0.15, -0.25],
            surface: SurfaceColumns::default(),
            wrench: WrenchColumns::default(),
        }
    }

    #[test]
    fn a_row_is_one_line_with_the_header_s_columns() {
        let joints = ["a".to_string(), "b".to_string()];
        let header = csv_header(&joints);
        assert!(header.contains(",q_a_rad,q_b_rad,q_target_a_rad,q_target_b_rad,fx_world_n,"));
        assert!(header.contains(",tilt_deg,path_deviation_m,in_contact,fx_raw_n,"));
        assert!(header.ends_with(",ty_true_nm,tz_true_nm\n"));
        let mut line = String::new();
        write_csv_row(&mut line, &row());
        // Today's columns first, unchanged; the surface columns after them.
        assert!(line.starts_with(
            "0.5,0.42,1,-2,0.41,1,-2,0.4,1,-2,10,9.5,0.5,,0.01,0,0,0.001,10000,0.1,-0.2,0.15,-0.25,"
        ));
        assert_eq!(line.split(',').count(), header.split(',').count());
    }

    #[test]
    fn the_stiffness_column_holds_k_where_defined() {
        let mut line = String::new();
        write_csv_row(
            &mut line,
            &Row {
                stiffness: Some(2500.0),
                ..row()
            },
        );
        assert!(line.contains(",0.5,2500,0.01,"), "{line}");
    }
}

#[cfg(test)]
mod column_tests {
    use super::{
        Row, SurfaceColumns, WrenchColumns, column_names, push_number, row_values, write_csv_row,
    };

    fn row(stiffness: Option<f64>) -> Row {
        Row {
            t: 0.5,
            desired: [1.0, 2.0, 3.0],
            compliant: [4.0, 5.0, 6.0],
            actual: [7.0, 8.0, 9.0],
            desired_force: 50.0,
            force: 49.5,
            force_error: 0.5,
            stiffness,
            offset: [10.0, 11.0, 12.0],
            depth: 1e-3,
            wall_stiffness: 1e4,
            q: vec![0.1, 0.2],
            q_target: vec![0.3, 0.4],
            surface: SurfaceColumns::default(),
            wrench: WrenchColumns::default(),
        }
    }

    /// `row_values` printed as the CSV prints numbers is the CSV's line.
    #[test]
    fn values_follow_the_csv_order() {
        let r = row(Some(1234.5));
        let mut line = String::new();
        write_csv_row(&mut line, &r);
        let mut ours = String::new();
        for (i, v) in row_values(&r).enumerate() {
            if i > 0 {
                ours.push(',');
            }
            push_number(&mut ours, v);
        }
        ours.push('\n');
        assert_eq!(ours, line);
        let names = column_names(&["a".into(), "b".into()]);
        assert_eq!(names.len(), row_values(&r).count());
        assert_eq!(names[13], "k_n_per_m");
        assert_eq!(names[22], "q_target_b_rad");
        assert_eq!(names.last().map(String::as_str), Some("tz_true_nm"));
    }

    #[test]
    fn undefined_stiffness_is_nan() {
        let r = row(None);
        assert!(row_values(&r).nth(13).is_some_and(f64::is_nan));
        // The CSV leaves that cell empty; a defined NaN would print `NaN`.
        let mut line = String::new();
        write_csv_row(&mut line, &r);
        assert_eq!(line.split(',').nth(13), Some(""));
        assert!(line.starts_with(
            "0.5,1,2,3,4,5,6,7,8,9,50,49.5,0.5,,10,11,12,0.001,10000,0.1,0.2,0.3,0.4,"
        ));
    }
}
