//! Subcommands.

pub mod compare;
pub mod reference;
#[cfg(feature = "render")]
pub mod render;
pub mod robot;
pub mod run;
pub mod stability;
pub mod sweep;
pub mod wall;

/// Formats a number compactly for tables: plain for moderate magnitudes, else scientific.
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

/// A markdown table with padded columns (`header` and every row have the same length).
pub fn table<const N: usize>(header: &[&str; N], rows: &[[String; N]]) -> String {
    let rows: Vec<Vec<String>> = rows.iter().map(|r| r.to_vec()).collect();
    forcetrack::report::markdown_table(header, &rows)
}
