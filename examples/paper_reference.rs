//! Purpose: run the paper's Fig. 6 and Fig. 7 cases on the exact 1-D continuous-time model and
//! compare them with the paper's closed-form claims.
//!
//! Steps:
//! 1. Build each case's reference model (wall, stiffness schedule, motion, law).
//! 2. Simulate it exactly (matrix exponential per step, contact changes located).
//! 3. Print the steady error next to eq. (13) and the adapted stiffness k(t) = k0·α/x_dc.
//!
//! Run: `cargo run --release --example paper_reference`

use forcetrack::control::ForceTrackingGains;
use forcetrack::control::paper::{PaperCase, metrics};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let predicted = ForceTrackingGains::default().steady_error(1e3, 50.0);
    for case in [PaperCase::Fig06, PaperCase::Fig07] {
        // 1. The model.
        let model = case.reference_model();
        // 2. The exact run.
        let trace = model.simulate()?;
        // 3. Against the paper.
        let m = metrics(case.id(), case.claim(), &model, &trace);
        println!("{} ({})", case.id(), case.claim());
        println!(
            "  steady error   {:.9e} N   eq. (13): {predicted:.9e} N",
            m.steady_error_n
        );
        println!("  peak force     {:.3} N", m.peak_force_n);
        if let Some(k) = m.steady_stiffness_n_per_m {
            println!("  target k(t)    {k:.1} N/m at steady state");
        }
    }
    Ok(())
}
