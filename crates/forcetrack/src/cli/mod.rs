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

pub use forcetrack::prepare::num;

/// A markdown table with padded columns (`header` and every row have the same length).
pub fn table<const N: usize>(header: &[&str; N], rows: &[[String; N]]) -> String {
    let rows: Vec<Vec<String>> = rows.iter().map(|r| r.to_vec()).collect();
    forcetrack::report::markdown_table(header, &rows)
}
