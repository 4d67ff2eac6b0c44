//! `forcetrack compare`: one scenario under each force law, side by side.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use forcetrack::control::AxisMode;
use forcetrack::report::{self, CompareEntry};
use forcetrack::sim::edit::{Edits, Source};
use forcetrack::sim::scenario::{LawSpec, LoadedScenario, RealizationSpec};
use rayon::prelude::*;

use super::{catch_interrupts, execute, load_with, num};

/// The laws `compare` knows, in its default order.
pub const LAWS: [&str; 6] = [
    "pure-impedance",
    "literal",
    "equivalent-damping",
    "wall-velocity-feedforward",
    "jung-hsia-bonitz",
    "seraji-colbaugh",
];

/// Options of `forcetrack compare`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The scenario file (TOML); its `[controller]` gains are kept, its law replaced.
    scenario: PathBuf,
    /// Comma-separated laws [default: all six: pure-impedance, literal, equivalent-damping,
    /// wall-velocity-feedforward, jung-hsia-bonitz, seraji-colbaugh].
    #[arg(long, value_delimiter = ',')]
    laws: Option<Vec<String>>,
    /// Print the entries as JSON (a list with a `law` field each) instead of the table.
    #[arg(long)]
    json: bool,
    /// Output folder: compare.json, compare.md, compare.png/svg and one folder per law with
    /// its run [default: out/compare/<scenario name>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Simulate only the first SECONDS of the scenario.
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
}

/// The edits that put `law` on the constrained axis (keeping the file's realization where
/// the law has none of its own), cut to `duration`. Every law runs, even where the stability
/// check predicts instability (the literal law: that is what it shows); the prediction is
/// reported beside the outcome.
fn law_edits(law: &str, duration: Option<f64>) -> Result<Edits> {
    let choice = match law {
        "pure-impedance" => (LawSpec::PureImpedance, None),
        "literal" => (LawSpec::VariableStiffness, Some(RealizationSpec::Literal)),
        "equivalent-damping" => (
            LawSpec::VariableStiffness,
            Some(RealizationSpec::EquivalentDamping),
        ),
        "wall-velocity-feedforward" => (
            LawSpec::VariableStiffness,
            Some(RealizationSpec::WallVelocityFeedForward),
        ),
        "jung-hsia-bonitz" => (LawSpec::JungHsiaBonitz, None),
        "seraji-colbaugh" => (LawSpec::SerajiColbaugh, None),
        other => bail!("unknown law '{other}' (known: {})", LAWS.join(", ")),
    };
    Ok(Edits {
        max_duration: duration,
        law: Some(choice),
        expect_unstable: true,
        ..Edits::default()
    })
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    let base = load_with(&args.scenario, args.duration)?;
    let laws: Vec<String> = args
        .laws
        .unwrap_or_else(|| LAWS.iter().map(|s| s.to_string()).collect());
    if laws.is_empty() {
        bail!("--laws: name at least one law");
    }
    let scenarios: Vec<(String, LoadedScenario)> = laws
        .iter()
        .map(|law| {
            let edits = law_edits(law, args.duration)?;
            Ok((law.clone(), edits.load(Source::File(&args.scenario))?))
        })
        .collect::<Result<_>>()?;
    catch_interrupts();
    let out = args.out.unwrap_or_else(|| {
        PathBuf::from("out")
            .join("compare")
            .join(&base.scenario().name)
    });
    let entries: Vec<(CompareEntry, Vec<forcetrack::sim::runner::Row>)> = scenarios
        .par_iter()
        .map(|(law, l)| {
            let stability = l.stability();
            let (predicted_stable, spectral_radius) = match &stability {
                Ok(rep) => (Some(l.predicted_stable(rep)), Some(rep.spectral_radius)),
                Err(_) => (None, None),
            };
            let (stats, metrics, _, plot) = execute(l, None, &out.join(law))?;
            let mode = l.scenario().controller.force_axis().mode;
            Ok((
                CompareEntry {
                    law: law.clone(),
                    description: describe(&mode),
                    predicted_stable,
                    spectral_radius,
                    stopped_at_s: (!stats.complete).then_some(stats.last_time),
                    metrics,
                },
                plot,
            ))
        })
        .collect::<Result<_>>()?;
    let (table, _) = report::write_compare(&out, base.scenario(), &entries)
        .with_context(|| format!("writing the comparison into {}", out.display()))?;
    if args.json {
        let list: Vec<&CompareEntry> = entries.iter().map(|(e, _)| e).collect();
        println!("{}", serde_json::to_string_pretty(&list)?);
    } else {
        print!("{table}");
        println!(
            "outputs: {}/{{compare.md, compare.json, compare.png, compare.svg, <law>/}}",
            out.display()
        );
    }
    Ok(())
}

fn describe(mode: &AxisMode) -> String {
    match mode {
        AxisMode::Impedance => "classic impedance, constant k = k0 (eq. 2)".into(),
        AxisMode::ForceTracking { gains, realization } => format!(
            "variable stiffness (eqs. 6-9), k_f = {}, k_v = {}, realization {}",
            num(gains.kf),
            num(gains.kv),
            realization.name()
        ),
        AxisMode::JungHsiaBonitz { params } => format!(
            "Jung, Hsia & Bonitz 2004: null stiffness + adaptive term, η = {}",
            num(params.eta)
        ),
        AxisMode::SerajiColbaugh { params } => format!(
            "after Seraji & Colbaugh 1997: reference from RLS wall estimates, forgetting {}, prior k_e {} N/m",
            num(params.forgetting),
            num(params.k_prior)
        ),
    }
}
