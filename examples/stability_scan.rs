//! Purpose: decide, before any simulation, whether a force-tracking gain set is stable at a
//! given control period and over a range of environment stiffness, and see the verdict hold
//! in a sampled 1-D simulation with the real controller.
//!
//! Steps:
//! 1. Build the paper's force axis twice: the literal law and the equivalent-damping
//!    realization (k̄_e = 1e4 N/m), sampled at 2 ms, with a 20 Hz inner position loop.
//! 2. Analyse each at k_e = 1e4 N/m and scan k_e from 1e3 to 1e6 N/m.
//! 3. Run each in the sampled 1-D loop for 3 s and print the final force error.
//!
//! Run: `cargo run --release --example stability_scan`

use forcetrack::control::sampled::SampledLoop;
use forcetrack::control::stability::{
    InnerLoopModel, LoopModel, OperatingPoint, StiffnessScan, analyze,
};
use forcetrack::control::{AxisConfig, AxisMode, ForceTrackingGains, Realization};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // 1. Two realizations of the same gains.
    let inner_loop = InnerLoopModel::SecondOrder {
        natural_frequency_hz: 20.0,
        damping_ratio: 1.0,
    };
    let literal = LoopModel {
        axis: AxisConfig {
            mode: AxisMode::ForceTracking {
                gains: ForceTrackingGains::default(),
                realization: Realization::Literal {
                    derivative_cutoff_hz: None,
                },
            },
            ..AxisConfig::paper_force_tracking()
        },
        inner_loop,
        ..LoopModel::default()
    };
    let equivalent = LoopModel {
        inner_loop,
        ..LoopModel::default()
    };
    let scan = StiffnessScan {
        min: 1e3,
        max: 1e6,
        points: 61,
    };
    for (name, model) in [("literal", literal), ("equivalent damping", equivalent)] {
        // 2. The verdict at k_e = 1e4 N/m and over the scan.
        let report = analyze(&model, 1e4, &OperatingPoint::default(), Some(&scan))?;
        let range = report.scan.as_ref().and_then(|s| s.stable_range);
        println!(
            "{name:>18}: spectral radius {:.6} ({}), stable k_e interval {:?} N/m",
            report.spectral_radius,
            if report.stable { "stable" } else { "UNSTABLE" },
            range
        );
        // 3. What it means in time.
        let trace = SampledLoop::paper(model).simulate(3.0)?;
        match trace.diverged_at {
            Some(t) => println!("{:>18}  sampled run diverged at t = {t:.3} s", ""),
            None => {
                let last = trace.ticks.last().ok_or("no ticks")?;
                println!(
                    "{:>18}  sampled run: e_f = {:.6e} N at t = {:.1} s",
                    "",
                    50.0 - last.force,
                    last.t
                );
            }
        }
    }
    Ok(())
}
