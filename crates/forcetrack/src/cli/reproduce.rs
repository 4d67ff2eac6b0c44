//! `forcetrack reproduce`: the paper's scenarios in parallel, with the 1-D reference of
//! each, into a table and report.md.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use forcetrack::report::{self, Reference};
use forcetrack::sim::metrics::Metrics;
use forcetrack::sim::scenario::LoadedScenario;
use rayon::prelude::*;
use serde_json::json;

use super::{bundled, catch_interrupts, execute, line, num, prepare};

/// Options of `forcetrack reproduce`.
#[derive(Debug, clap::Args)]
pub struct ReproduceArgs {
    /// Output folder for the runs and report.md [default: out/reproduce].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Folder of the scenarios, all run [default: the paper's scenarios of the bundled
    /// assets/scenarios].
    #[arg(long)]
    scenarios: Option<PathBuf>,
    /// Print the array of summaries as JSON instead of the table.
    #[arg(long)]
    json: bool,
}

/// `forcetrack reproduce`.
pub fn run(args: ReproduceArgs) -> Result<()> {
    // The bundled folder also holds examples that are not the paper's (fig10_faults): by
    // default only the paper's scenarios run; a folder given with --scenarios runs whole.
    let paper_only = args.scenarios.is_none();
    let dir = args.scenarios.unwrap_or_else(|| bundled("scenarios"));
    let out = args.out.unwrap_or_else(|| PathBuf::from("out/reproduce"));
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .filter(|p| {
            !paper_only
                || p.file_stem()
                    .and_then(|s| s.to_str())
                    .is_some_and(|s| report::claim(s).is_some())
        })
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("no scenario (*.toml) in {}", dir.display());
    }
    // Loaded and checked in parallel too (the start-pose IK, the path check and the
    // stability scan are a tenth of the whole), all before any run starts.
    let loaded: Vec<LoadedScenario> = files
        .par_iter()
        .map(|f| prepare(f))
        .collect::<Result<_>>()?;
    catch_interrupts();
    let results: Vec<(Metrics, Option<Reference>)> = loaded
        .par_iter()
        .map(|l| {
            let (_, metrics, reference, _) = execute(l, None, &out.join(&l.scenario().name))?;
            Ok((metrics, reference))
        })
        .collect::<Result<_>>()?;
    if args.json {
        let all: Vec<_> = results
            .iter()
            .zip(&loaded)
            .map(|((m, r), l)| {
                let mut v = serde_json::to_value(m).unwrap_or_default();
                v["reference_1d"] =
                    serde_json::to_value(r.as_ref().map(|r| &r.metrics)).unwrap_or_default();
                v["verdict"] = json!(report::verdict(&l.scenario().name, m));
                v["scenario_hash"] = json!(l.hash());
                v
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&all)?);
        return Ok(());
    }
    let mut rows = Vec::new();
    let mut md = String::from(
        "# forcetrack reproduce\n\nThe paper's seven simulations (and the literal law), on the exact 1-D continuous-time model and on the 7-DoF Rapier arm.\n\n",
    );
    for ((m, r), l) in results.iter().zip(&loaded) {
        let name = &l.scenario().name;
        let claim = report::claim(name).unwrap_or("");
        let ref_text = r.as_ref().map_or("—".into(), |r| {
            format!(
                "e_ss {}, peak {} N, max motion {} N{}",
                num(r.metrics.steady_error_n),
                num(r.metrics.peak_force_n),
                num(r.metrics.max_error_motion_n),
                r.metrics
                    .recovery_time_s
                    .map_or(String::new(), |t| format!(", recovery {} s", num(t)))
            )
        });
        let sim_text = if m.complete {
            line(m)
        } else {
            format!("stopped: {}", m.stop_reason.as_deref().unwrap_or("?"))
        };
        let verdict = report::verdict(name, m).map_or("—".into(), |(ok, why)| {
            format!("{} ({why})", if ok { "agrees" } else { "DIFFERS" })
        });
        rows.push([name.clone(), claim.to_string(), ref_text, sim_text, verdict]);
    }
    let header = [
        "scenario",
        "the paper's claim",
        "1-D reference",
        "7-DoF simulation",
        "verdict",
    ];
    let table = super::table(&header, &rows);
    md += &table;
    md += "\nVerdicts compare with the paper's claims, not with a prediction of this product: \"negligible\" on the burr and the indent is max |e_f| in motion ≤ 1 % of f_d (0.5 N); \"settles quickly\" is back within 0.01 N ≤ 0.3 s after the stiffness step (and staying there 0.1 s). On the 1-D reference the continuous-time law tracks the moving wall exactly (its D-term follows the wall). The sampled 7-DoF loop runs the wall-velocity feed-forward realization: the equivalent damping (stable at 2 ms, where the law as written, fig06_literal, diverges within one sample) plus the part of the D-term it drops, the wall's velocity along the normal sensed from the contact force direction and the commanded sliding velocity, friction-corrected by a gated integral of the force error, with the depth a tilted face asks for (k̂_e estimated on flat patches). The equivalent damping alone lags by b_eff·s·v/(1 + k0·k_f) ≈ 4.9 N on these slopes (`forcetrack compare` shows both).\n\n";
    for l in &loaded {
        md += &format!(
            "## {}\n\n{}\n\n![{}]({}/figure.png)\n\n",
            l.scenario().name,
            l.scenario().description,
            l.scenario().name,
            l.scenario().name
        );
    }
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    report::write_atomic(&out.join("report.md"), md.as_bytes())?;
    print!("{table}");
    println!("report: {}", out.join("report.md").display());
    Ok(())
}
