//! `forcetrack compare`: one scenario under each force law, side by side.
//!
//! On a surface-frame scenario (`[task] frame = "surface"`) the laws run in the surface frame,
//! and the scenario's own law runs once more in the fixed frame (the paper's constant axis
//! `into_wall`, its straight motion: [`Edits::frame`]), first in the table: why the surface
//! frame is there. Every entry is graded against the surface targets; a fixed-frame run the
//! watchdog stops on a curved part is a result (its outcome), not an error.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use forcetrack::control::AxisMode;
use forcetrack::report::{self, CompareEntry};
use forcetrack::sim::edit::{Edits, Source};
use forcetrack::sim::scenario::{LawSpec, LoadedScenario, RealizationSpec, Scenario};
use forcetrack::sim::task::{Frame, Orientation};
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
    /// its run (`<law>-fixed-frame` for a surface-frame scenario's fixed-frame run) [default:
    /// out/compare/<scenario name>].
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

/// The name `compare` gives the scenario's own law (`None` for none of [`LAWS`]).
fn file_law(scenario: &Scenario) -> Option<&'static str> {
    let c = &scenario.controller;
    Some(match (c.law, c.realization) {
        (LawSpec::PureImpedance, _) => "pure-impedance",
        (LawSpec::VariableStiffness, RealizationSpec::Literal) => "literal",
        (LawSpec::VariableStiffness, RealizationSpec::EquivalentDamping) => "equivalent-damping",
        (LawSpec::VariableStiffness, RealizationSpec::WallVelocityFeedForward) => {
            "wall-velocity-feedforward"
        }
        (LawSpec::JungHsiaBonitz, _) => "jung-hsia-bonitz",
        (LawSpec::SerajiColbaugh, _) => "seraji-colbaugh",
    })
}

/// One run of the comparison, loaded.
struct Planned {
    /// The law's name.
    law: String,
    /// Its folder under the output folder.
    dir: String,
    /// Its frame, on a surface-frame scenario.
    frame: Option<Frame>,
    /// The edited scenario.
    loaded: LoadedScenario,
}

/// The runs: each of `laws` in the scenario's frame; on a surface-frame scenario (`base`)
/// first the scenario's own law in the fixed frame.
fn plan(args: &Args, base: &LoadedScenario, laws: &[String]) -> Result<Vec<Planned>> {
    let surface = base.scenario().task.frame == Frame::Surface;
    let source = Source::File(&args.scenario);
    let mut runs = Vec::with_capacity(laws.len() + 1);
    if surface {
        let law = file_law(base.scenario()).unwrap_or("wall-velocity-feedforward");
        let edits = Edits {
            frame: Some(Frame::Fixed),
            ..law_edits(law, args.duration)?
        };
        runs.push(Planned {
            law: law.into(),
            dir: format!("{law}-fixed-frame"),
            frame: Some(Frame::Fixed),
            loaded: edits.load(source)?,
        });
    }
    for law in laws {
        let edits = law_edits(law, args.duration)?;
        runs.push(Planned {
            law: law.clone(),
            dir: law.clone(),
            frame: surface.then_some(Frame::Surface),
            loaded: edits.load(source)?,
        });
    }
    Ok(runs)
}

/// Runs `p` into its folder under `out`: its entry and its decimated rows.
fn run_one(
    p: &Planned,
    out: &std::path::Path,
) -> Result<(CompareEntry, Vec<forcetrack::sim::runner::Row>)> {
    let l = &p.loaded;
    let stability = l.stability();
    let (predicted_stable, spectral_radius) = match &stability {
        Ok(rep) => (Some(l.predicted_stable(rep)), Some(rep.spectral_radius)),
        Err(_) => (None, None),
    };
    let (stats, metrics, _, plot) = execute(l, None, &out.join(&p.dir))?;
    let mode = l.scenario().controller.force_axis().mode;
    let surface_targets = p.frame.map(|_| {
        let tilt = l.scenario().task.orientation == Orientation::Normal;
        let (met, detail) = report::surface_grade(&metrics, &report::surface_targets(l), tilt);
        report::SurfaceGrade { met, detail }
    });
    let description = match p.frame {
        Some(Frame::Fixed) => format!(
            "{}; fixed frame: the constant axis into_wall, the straight motion",
            describe(&mode)
        ),
        Some(Frame::Surface) => format!("{}; surface frame", describe(&mode)),
        None => describe(&mode),
    };
    let frame = p.frame.map(|f| match f {
        Frame::Fixed => "fixed".to_string(),
        Frame::Surface => "surface".to_string(),
    });
    Ok((
        CompareEntry {
            law: p.law.clone(),
            description,
            predicted_stable,
            spectral_radius,
            stopped_at_s: (!stats.complete).then_some(stats.last_time),
            frame,
            surface_targets,
            metrics,
        },
        plot,
    ))
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    let base = load_with(&args.scenario, args.duration)?;
    let laws: Vec<String> = args
        .laws
        .clone()
        .unwrap_or_else(|| LAWS.iter().map(|s| s.to_string()).collect());
    if laws.is_empty() {
        bail!("--laws: name at least one law");
    }
    let runs = plan(&args, &base, &laws)?;
    catch_interrupts();
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from("out")
            .join("compare")
            .join(&base.scenario().name)
    });
    let entries: Vec<(CompareEntry, Vec<forcetrack::sim::runner::Row>)> = runs
        .par_iter()
        .map(|p| run_one(p, &out))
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
