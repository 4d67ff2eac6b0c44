//! Numbers as text for people, and the markdown table they fill: one place for the CLI's
//! messages and tables ([`num`]), the report files' tables and figures ([`format_number`])
//! and the tables of both ([`markdown_table`]).
//!
//! The two number formats are two contracts, both part of the product's output: [`num`]
//! keeps six decimals (a steady error of 5e-5 N stays readable beside 50 N), for the
//! terminal; [`format_number`] keeps three, to fit a cell of `compare.md` or a heatmap square.
//! The CSV's numbers are a third contract, the shortest text that reads back to the same
//! `f64` (`forcetrack_sim::runner::push_number`).

/// A number for messages and tables: `0`, six decimals with trailing zeros dropped, or six
/// significant digits in exponent form outside `[1e-3, 1e6)`.
///
/// `num(50.0)` is `50`, `num(0.1234567)` is `0.123457`, `num(4.9e-5)` is `4.9e-5` in Rust's
/// exponent form (`4.900000e-5`).
pub fn num(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if !(1e-3..1e6).contains(&a) {
        format!("{v:.6e}")
    } else {
        let s = format!("{v:.6}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// A number as the report's tables and figures print it: `0`, three decimals in
/// `[0.01, 1e4)`, else three decimals in exponent form (`1.235e4`).
pub fn format_number(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if (1e-2..1e4).contains(&v.abs()) {
        format!("{v:.3}")
    } else {
        format!("{v:.3e}")
    }
}

/// A markdown table with padded columns (`header` and every row have the same length), for
/// the terminal and for report files alike.
pub fn markdown_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut widths: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        for (w, c) in widths.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let line = |cells: Vec<&str>| {
        let padded: Vec<String> = cells
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c}{}", " ".repeat(w - c.chars().count())))
            .collect();
        format!("| {} |\n", padded.join(" | "))
    };
    let mut out = line(header.to_vec());
    out += &format!(
        "|{}|\n",
        widths
            .iter()
            .map(|w| "-".repeat(w + 2))
            .collect::<Vec<_>>()
            .join("|")
    );
    for r in rows {
        out += &line(r.iter().map(String::as_str).collect());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::{format_number, markdown_table, num};

    #[test]
    fn num_keeps_six_decimals_and_drops_trailing_zeros() {
        assert_eq!(num(0.0), "0");
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(50.0), "50");
        assert_eq!(num(0.1234567), "0.123457");
        assert_eq!(num(-2.5), "-2.5");
        assert_eq!(num(4.9e-5), "4.900000e-5");
        assert_eq!(num(1e6), "1.000000e6");
        assert_eq!(num(999_999.0), "999999");
        assert_eq!(num(1e-3), "0.001");
    }

    #[test]
    fn format_number_keeps_three_decimals() {
        assert_eq!(format_number(0.0), "0");
        assert_eq!(format_number(50.0), "50.000");
        assert_eq!(format_number(0.01), "0.010");
        assert_eq!(format_number(0.00999), "9.990e-3");
        assert_eq!(format_number(12_346.0), "1.235e4");
        assert_eq!(format_number(-1.23456), "-1.235");
        assert_eq!(format_number(f64::NAN), "NaN");
    }

    #[test]
    fn markdown_table_pads_columns_by_characters() {
        let t = markdown_table(&["a", "∣e∣"], &[vec!["long".into(), "1".into()]]);
        assert_eq!(t, "| a    | ∣e∣ |\n|------|-----|\n| long | 1   |\n");
    }
}
