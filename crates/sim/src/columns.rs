//! A log row as the CSV's columns: their names ([`column_names`], from
//! [`csv_header`]) and a row's values in that order
//! ([`row_values`]), for a reader that wants numbers rather than text (the Python bindings'
//! arrays). The test below holds [`row_values`] to
//! [`write_csv_row`](crate::runner::write_csv_row), so the two orders cannot drift apart.

use crate::runner::{Row, csv_header};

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
}

#[cfg(test)]
mod tests {
    use super::{column_names, row_values};
    use crate::runner::{Row, push_number, write_csv_row};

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
        assert_eq!(names.last().map(String::as_str), Some("q_target_b_rad"));
    }

    #[test]
    fn undefined_stiffness_is_nan() {
        let r = row(None);
        assert!(row_values(&r).nth(13).is_some_and(f64::is_nan));
    }
}
