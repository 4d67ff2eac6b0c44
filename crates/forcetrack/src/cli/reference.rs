//! `forcetrack reference`.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use forcetrack::control::paper::{CaseMetrics, DESIRED_FORCE, PaperCase, run_case, verdict};
use forcetrack::control::reference::ReferenceTrace;
use forcetrack::control::{ForceTrackingGains, TargetImpedance};

use super::num;

/// Options of `forcetrack reference`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run only these cases (fig05 … fig11; repeatable). Default: all seven.
    #[arg(long = "case", value_name = "CASE")]
    cases: Vec<String>,
    /// Print a JSON array with one object per case instead of the table.
    #[arg(long)]
    json: bool,
    /// Also write each case's time series as CSV (`<case>_reference.csv`) into this folder.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    let cases: Vec<PaperCase> = if args.cases.is_empty() {
        PaperCase::ALL.to_vec()
    } else {
        args.cases
            .iter()
            .map(|s| {
                PaperCase::parse(s).with_context(|| {
                    format!("unknown case `{s}`: expected one of fig05, fig06, …, fig11")
                })
            })
            .collect::<Result<_>>()?
    };
    let mut results: Vec<(PaperCase, CaseMetrics)> = Vec::new();
    for case in cases {
        let (trace, metrics) =
            run_case(case).with_context(|| format!("1-D reference of {}", case.id()))?;
        if let Some(dir) = &args.out {
            write_csv(dir, case, &trace)?;
        }
        results.push((case, metrics));
    }
    if args.json {
        let all: Vec<&CaseMetrics> = results.iter().map(|(_, m)| m).collect();
        println!("{}", serde_json::to_string_pretty(&all)?);
        return Ok(());
    }
    println!(
        "forcetrack reference: the paper's simulations on the exact 1-D continuous-time model"
    );
    let (imp, gains) = (TargetImpedance::PAPER, ForceTrackingGains::PAPER);
    println!(
        "(f_d = {} N, (m, b, k0) = ({}, {:e}, {:e}), k_f = {:e}, k_v = {}; hold 1 s, 0.4 m in 8 s, hold 1 s)\n",
        DESIRED_FORCE, imp.mass, imp.damping, imp.stiffness, gains.kf, gains.kv
    );
    let header = ["case", "the paper's claim", "this model", "verdict"];
    let rows: Vec<[String; 4]> = results
        .iter()
        .map(|(case, m)| {
            let (ok, why) = verdict(*case, m);
            [
                m.case.to_string(),
                m.claim.to_string(),
                summary(m, &why),
                if ok {
                    "agrees".into()
                } else {
                    "DIFFERS".into()
                },
            ]
        })
        .collect();
    print!("{}", super::table(&header, &rows));
    Ok(())
}

fn summary(m: &CaseMetrics, why: &str) -> String {
    format!(
        "steady {} N, peak {} N; {why}",
        num(m.steady_force_n),
        num(m.peak_force_n)
    )
}

fn write_csv(dir: &std::path::Path, case: PaperCase, trace: &ReferenceTrace) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        bail!("{} exists and is not a folder", dir.display());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(format!("{}_reference.csv", case.id()));
    let file =
        std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(
        w,
        "t_s,y_m,surface_x_m,x_m,x_dc_m,force_n,wall_stiffness_n_per_m,target_stiffness_n_per_m"
    )?;
    for s in &trace.samples {
        let k = s.stiffness.map_or(String::new(), |k| format!("{k:e}"));
        writeln!(
            w,
            "{:e},{:e},{:e},{:e},{:e},{:e},{:e},{k}",
            s.t, s.y, s.surface, s.position, s.offset, s.force, s.wall_stiffness
        )?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
