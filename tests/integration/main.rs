//! Integration tests of forcetrack: one binary, one module per topic.
//!
//! Tolerances are stated where they are used, with the reason for their size. Exact float
//! comparisons are deliberate where they appear: times on one grid, bit-identical reruns,
//! scan end points that are returned as given.

#![allow(clippy::float_cmp)]

mod arm;
mod cli;
mod contact;
mod controller;
mod faults;
mod filter;
mod layout;
mod mcap_run;
mod reference;
#[cfg(feature = "render")]
mod render;
mod scenarios;
mod sensor;
mod stability;
mod stability_latency;
mod surface;
mod sweep;
mod urdf;

/// Asserts `|actual − expected| ≤ tol`, naming the quantity.
#[track_caller]
pub fn assert_close(actual: f64, expected: f64, tol: f64, what: &str) {
    assert!(
        (actual - expected).abs() <= tol,
        "{what}: got {actual:.15e}, expected {expected:.15e} (|diff| = {:.3e} > tol {tol:.1e})",
        (actual - expected).abs()
    );
}

/// A fresh temporary folder for one test (`name` unique across the tests).
pub fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("forcetrack-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Runs the `forcetrack` binary: (success, stdout, stderr).
pub fn forcetrack(args: &[&str]) -> (bool, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_forcetrack"))
        .args(args)
        .output()
        .expect("the binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
