//! Subcommands.

pub mod compare;
pub mod reference;
#[cfg(feature = "render")]
pub mod render;
pub mod robot;
pub mod run;
pub mod stability;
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
    let mut widths = header.map(|h| h.chars().count());
    for r in rows {
        for (w, c) in widths.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let line = |cells: Vec<&str>| {
        let padded: Vec<String> = cells
            .iter()
            .zip(widths)
            .map(|(c, w)| format!("{c}{}", " ".repeat(w - c.chars().count())))
            .collect();
        format!("| {} |\n", padded.join(" | "))
    };
    let mut out = line(header.to_vec());
    out += &format!("|{}|\n", widths.map(|w| "-".repeat(w + 2)).join("|"));
    for r in rows {
        out += &line(r.iter().map(String::as_str).collect());
    }
    out
}
