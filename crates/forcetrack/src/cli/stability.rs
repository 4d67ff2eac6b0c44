//! `forcetrack stability`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use forcetrack::control::law::WallFollowing;
use forcetrack::control::paper;
use forcetrack::control::peers::{JungParams, SerajiParams, eta_bound};
use forcetrack::control::stability::{
    InnerLoopModel, LatencySide, LoopModel, MAX_LATENCY, OperatingPoint, ScanReport,
    StabilityReport, StiffnessScan, analyze, max_stable_latency,
};
use forcetrack::control::{AxisConfig, AxisMode, ForceTrackingGains, Realization, TargetImpedance};
use serde::{Deserialize, Serialize};

use super::num;

/// Which law is analysed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Law {
    /// Variable target stiffness (eqs. 6-9).
    VariableStiffness,
    /// Classic impedance with constant k = k0 (eq. 2).
    PureImpedance,
    /// Peer: Jung, Hsia & Bonitz 2004 (null stiffness + adaptive term η; uses m, b).
    JungHsiaBonitz,
    /// Peer, after Seraji & Colbaugh 1997, with exact, frozen wall estimates (the plain
    /// impedance about the adapted reference; the estimator's transient is not covered).
    SerajiColbaugh,
}

/// How the D-term is realized.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RealizationKind {
    /// ė_f by a backward difference of the measured force (the law as written).
    Literal,
    /// The D-term as the equivalent damping k0·k_v·k̄_e on x_dc (sampled-data stable).
    EquivalentDamping,
    /// Equivalent damping plus a feed-forward of the wall's velocity from the sensed force
    /// direction, friction-corrected by a slow observer-based estimate.
    #[serde(rename = "wall-velocity-feedforward")]
    #[value(name = "wall-velocity-feedforward")]
    WallVelocityFeedForward,
}

/// Options of `forcetrack stability`; every one may also come from the TOML file.
#[derive(Debug, Default, clap::Args, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Args {
    /// TOML file with any of the options below (snake_case keys); flags override it.
    #[arg(long, value_name = "FILE")]
    #[serde(skip)]
    config: Option<PathBuf>,
    /// Force law [default: variable-stiffness].
    #[arg(long, value_enum)]
    law: Option<Law>,
    /// Target mass m [kg] [default: 1].
    #[arg(long)]
    mass: Option<f64>,
    /// Target damping b [N·s/m] [default: 100].
    #[arg(long)]
    damping: Option<f64>,
    /// Nominal target stiffness k0 [N/m] [default: 1000].
    #[arg(long)]
    stiffness: Option<f64>,
    /// Proportional force gain k_f [m/N] [default: 1000].
    #[arg(long)]
    kf: Option<f64>,
    /// Derivative force gain k_v [m·s/N] [default: 26].
    #[arg(long)]
    kv: Option<f64>,
    /// Realization of the D-term [default: wall-velocity-feedforward].
    #[arg(long, value_enum)]
    realization: Option<RealizationKind>,
    /// Nominal environment stiffness k̄_e of the equivalent damping [N/m] [default: 1e4].
    #[arg(long)]
    nominal_stiffness: Option<f64>,
    /// Low-pass cut-off on the literal realization's ė_f [Hz] [default: none].
    #[arg(long)]
    derivative_cutoff_hz: Option<f64>,
    /// Wall-velocity feed-forward: cut-off of the friction estimate [Hz] [default: 0.2].
    #[arg(long)]
    friction_cutoff_hz: Option<f64>,
    /// Wall-velocity feed-forward: bandwidth of the surface observer while sliding [Hz]; 0
    /// turns it off (`[controller] observer_cutoff_hz`) [default: 100].
    #[arg(long)]
    observer_cutoff_hz: Option<f64>,
    /// Speed at which the tool slides along the wall [m/s] [default: 0]; above 5 mm/s the
    /// wall-velocity feed-forward's friction estimate is part of the loop analysed.
    #[arg(long)]
    sliding_speed: Option<f64>,
    /// Coulomb friction ratio of the wall while sliding [default: 0].
    #[arg(long)]
    friction: Option<f64>,
    /// Jung-Hsia-Bonitz: adaptation rate η [default: 0.08].
    #[arg(long)]
    eta: Option<f64>,
    /// Control period T [s] [default: 0.002].
    #[arg(long)]
    period: Option<f64>,
    /// Use the force sampled one period earlier (a one-period measurement delay).
    #[arg(long)]
    #[serde(default)]
    measurement_delay: bool,
    /// Sensor latency N [control periods, 0-50]: the force used at tick k is the one read at
    /// tick k−N (a scenario's `[sensor] latency`) [default: 0].
    #[arg(long, value_name = "N")]
    sensor_latency: Option<usize>,
    /// Command latency M [control periods, 0-50]: the command computed at tick k drives the
    /// inner loop from tick k+M (a scenario's `[robot] command_latency`) [default: 0].
    #[arg(long, value_name = "M")]
    command_latency: Option<usize>,
    /// Also print, for each k_e of the scan, the largest latency (every one from 0 up to it
    /// stable, up to 50 periods) of each realization of the variable-stiffness law at these
    /// gains (literal = the paper's law as written; wall-velocity-feedforward = the default),
    /// or of the law analysed: the sensor latency with the command latency as given, and the
    /// command latency with the sensor latency as given.
    #[arg(long)]
    #[serde(default)]
    max_latency: bool,
    /// Inner position loop natural frequency [Hz]; without it the inner loop is ideal.
    #[arg(long)]
    inner_loop_hz: Option<f64>,
    /// Inner position loop damping ratio [default: 1, critically damped].
    #[arg(long)]
    inner_loop_damping: Option<f64>,
    /// Environment stiffness k_e analysed [N/m] [default: 1e4].
    #[arg(long)]
    ke: Option<f64>,
    /// Lowest k_e of the scan [N/m] [default: k_e/10].
    #[arg(long)]
    ke_min: Option<f64>,
    /// Highest k_e of the scan [N/m] [default: 10·k_e].
    #[arg(long)]
    ke_max: Option<f64>,
    /// Number of log-spaced points of the scan [default: 81].
    #[arg(long)]
    ke_points: Option<usize>,
    /// Desired force f_d [N] [default: 50].
    #[arg(long)]
    desired_force: Option<f64>,
    /// x_d − x_e, for the pure-impedance steady error [m] [default: 0.02].
    #[arg(long)]
    penetration: Option<f64>,
    /// Print JSON instead of a table.
    #[arg(long)]
    #[serde(skip)]
    json: bool,
}

impl Args {
    /// Fills every option the command line left out from `file`.
    fn merged_with(self, file: Args) -> Args {
        Args {
            config: self.config,
            law: self.law.or(file.law),
            mass: self.mass.or(file.mass),
            damping: self.damping.or(file.damping),
            stiffness: self.stiffness.or(file.stiffness),
            kf: self.kf.or(file.kf),
            kv: self.kv.or(file.kv),
            realization: self.realization.or(file.realization),
            nominal_stiffness: self.nominal_stiffness.or(file.nominal_stiffness),
            derivative_cutoff_hz: self.derivative_cutoff_hz.or(file.derivative_cutoff_hz),
            friction_cutoff_hz: self.friction_cutoff_hz.or(file.friction_cutoff_hz),
            observer_cutoff_hz: self.observer_cutoff_hz.or(file.observer_cutoff_hz),
            sliding_speed: self.sliding_speed.or(file.sliding_speed),
            friction: self.friction.or(file.friction),
            eta: self.eta.or(file.eta),
            period: self.period.or(file.period),
            measurement_delay: self.measurement_delay || file.measurement_delay,
            sensor_latency: self.sensor_latency.or(file.sensor_latency),
            command_latency: self.command_latency.or(file.command_latency),
            max_latency: self.max_latency || file.max_latency,
            inner_loop_hz: self.inner_loop_hz.or(file.inner_loop_hz),
            inner_loop_damping: self.inner_loop_damping.or(file.inner_loop_damping),
            ke: self.ke.or(file.ke),
            ke_min: self.ke_min.or(file.ke_min),
            ke_max: self.ke_max.or(file.ke_max),
            ke_points: self.ke_points.or(file.ke_points),
            desired_force: self.desired_force.or(file.desired_force),
            penetration: self.penetration.or(file.penetration),
            json: self.json,
        }
    }
}

/// What `--json` prints.
#[derive(Debug, Serialize)]
struct JsonReport {
    stable: bool,
    spectral_radius: f64,
    stable_ke_range_n_per_m: Option<[f64; 2]>,
    predicted_steady_error_n: f64,
    dominant_time_constant_s: Option<f64>,
    fixed_point_steady_error_n: Option<f64>,
    wall_stiffness_n_per_m: f64,
    ke_scan: ScanJson,
    eigenvalues: Vec<[f64; 2]>,
    model: LoopModel,
    operating_point: OperatingPoint,
    #[serde(skip_serializing_if = "Option::is_none")]
    max_latency: Option<Vec<LatencyRow>>,
}

/// The largest stable latencies at one `k_e`, per realization (or for the one law).
#[derive(Debug, Serialize)]
struct LatencyRow {
    ke_n_per_m: f64,
    columns: Vec<LatencyCell>,
}

/// One model's largest stable sensor latency (command latency as given) and command latency
/// (sensor latency as given) [control periods]; `None`: unstable at the given latencies.
#[derive(Debug, Serialize)]
struct LatencyCell {
    model: &'static str,
    sensor: Option<usize>,
    command: Option<usize>,
}

#[derive(Debug, Serialize)]
struct ScanJson {
    min_n_per_m: f64,
    max_n_per_m: f64,
    points: usize,
    all_stable: bool,
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    let args = match &args.config {
        None => args,
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            let file: Args =
                toml::from_str(&text).with_context(|| format!("in {}", path.display()))?;
            args.merged_with(file)
        }
    };
    let source = args.config.as_ref().map_or_else(
        || "the command line".to_string(),
        |p| format!("{} or the command line", p.display()),
    );

    let (law, model) = loop_model(&args, &source)?;
    let ke = args.ke.unwrap_or(1e4);
    let scan = StiffnessScan {
        min: args.ke_min.unwrap_or(ke / 10.0),
        max: args.ke_max.unwrap_or(ke * 10.0),
        points: args.ke_points.unwrap_or(81),
    };
    let operating = OperatingPoint {
        desired_force: args.desired_force.unwrap_or(paper::DESIRED_FORCE),
        desired_penetration: args.penetration.unwrap_or(0.02),
        sliding_speed: args.sliding_speed.unwrap_or(0.0),
        friction: args.friction.unwrap_or(0.0),
        stiffness_estimate: None,
    };
    let report = analyze(&model, ke, &operating, Some(&scan))
        .with_context(|| format!("invalid stability input from {source}"))?;
    let scan_report = report.scan.clone().context("scan missing from report")?;
    let latency = match args.max_latency {
        true => Some(latency_rows(&model, &operating, &scan)?),
        false => None,
    };

    if args.json {
        let json = JsonReport {
            stable: report.stable,
            spectral_radius: report.spectral_radius,
            stable_ke_range_n_per_m: scan_report.stable_range.map(|(a, b)| [a, b]),
            predicted_steady_error_n: report.predicted_steady_error_n,
            dominant_time_constant_s: report.dominant_time_constant_s,
            fixed_point_steady_error_n: report.fixed_point_steady_error_n,
            wall_stiffness_n_per_m: ke,
            ke_scan: ScanJson {
                min_n_per_m: scan.min,
                max_n_per_m: scan.max,
                points: scan.points,
                all_stable: scan_report.all_stable,
            },
            eigenvalues: report.eigenvalues.iter().map(|&(r, i)| [r, i]).collect(),
            model,
            operating_point: operating,
            max_latency: latency,
        };
        println!("{}", serde_json::to_string_pretty(&json)?);
        return Ok(());
    }

    if args.eta.is_some() && law != Law::JungHsiaBonitz {
        bail!("eta applies to the jung-hsia-bonitz law only (from {source})");
    }
    print_report(&model, ke, &scan, &report, &scan_report);
    if let Some(rows) = latency {
        print_latency(&rows);
    }
    Ok(())
}

/// The models whose latency is scanned: the three realizations of the variable-stiffness
/// law at `model`'s gains (the wall-velocity feed-forward's and the equivalent damping's
/// k̄_e shared, the literal's low-pass kept), or `model` alone for the other laws.
fn latency_models(model: &LoopModel) -> Vec<(&'static str, LoopModel)> {
    let AxisMode::ForceTracking { gains, realization } = model.axis.mode else {
        return vec![("law", *model)];
    };
    let with = |realization| LoopModel {
        axis: AxisConfig {
            mode: AxisMode::ForceTracking { gains, realization },
            ..model.axis
        },
        ..*model
    };
    let defaults = WallFollowing::default();
    let (literal, wall) = match realization {
        Realization::Literal { .. } => (realization, defaults),
        Realization::EquivalentDamping { nominal_stiffness } => (
            Realization::Literal {
                derivative_cutoff_hz: None,
            },
            WallFollowing {
                nominal_stiffness,
                ..defaults
            },
        ),
        Realization::WallVelocityFeedForward(w) => (
            Realization::Literal {
                derivative_cutoff_hz: None,
            },
            w,
        ),
    };
    vec![
        ("literal", with(literal)),
        (
            "equivalent-damping",
            with(Realization::EquivalentDamping {
                nominal_stiffness: wall.nominal_stiffness,
            }),
        ),
        (
            "wall-velocity-feedforward",
            with(Realization::WallVelocityFeedForward(wall)),
        ),
    ]
}

/// For each `k_e` of `scan`, each [`latency_models`] model's largest stable latencies.
fn latency_rows(
    model: &LoopModel,
    operating: &OperatingPoint,
    scan: &StiffnessScan,
) -> Result<Vec<LatencyRow>> {
    let models = latency_models(model);
    scan.grid()
        .into_iter()
        .map(|ke| {
            let columns = models
                .iter()
                .map(|(name, m)| {
                    let largest = |side| max_stable_latency(m, ke, operating, side, MAX_LATENCY);
                    Ok(LatencyCell {
                        model: name,
                        sensor: largest(LatencySide::Sensor)?.map(|e| e + m.sensor_latency),
                        command: largest(LatencySide::Command)?.map(|e| e + m.command_latency),
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            Ok(LatencyRow {
                ke_n_per_m: ke,
                columns,
            })
        })
        .collect()
}

/// The latency table: one row per `k_e`, one column per model; a cell is the largest
/// stable latency, `sensor / command` where the two differ.
fn print_latency(rows: &[LatencyRow]) {
    println!(
        "largest stable latency [control periods] (every latency from 0 to it stable; \
         `N / M`: sensor N, command M where they differ; —: unstable; ≥{MAX_LATENCY}: the cap)"
    );
    let cell = |v: Option<usize>| match v {
        None => "—".to_string(),
        Some(n) if n >= MAX_LATENCY => format!("≥{n}"),
        Some(n) => n.to_string(),
    };
    let Some(first) = rows.first() else { return };
    let names: Vec<&str> = first.columns.iter().map(|c| c.model).collect();
    let widths: Vec<usize> = names.iter().map(|n| n.len().max(7)).collect();
    let mut header = format!("  {:<12}", "k_e [N/m]");
    for (n, w) in names.iter().zip(&widths) {
        header += &format!("  {n:>w$}");
    }
    println!("{header}");
    for r in rows {
        let mut line = format!("  {:<12}", num(r.ke_n_per_m));
        for (c, w) in r.columns.iter().zip(&widths) {
            let text = if c.sensor == c.command {
                cell(c.sensor)
            } else {
                format!("{} / {}", cell(c.sensor), cell(c.command))
            };
            line += &format!("  {text:>w$}");
        }
        println!("{line}");
    }
}

/// The law and the 1-D loop model of the options (the paper's defaults where not given);
/// `source` names where the options came from, for the messages.
fn loop_model(args: &Args, source: &str) -> Result<(Law, LoopModel)> {
    let law = args.law.unwrap_or(Law::VariableStiffness);
    let impedance = TargetImpedance {
        mass: args.mass.unwrap_or(TargetImpedance::PAPER.mass),
        damping: args.damping.unwrap_or(TargetImpedance::PAPER.damping),
        stiffness: args.stiffness.unwrap_or(TargetImpedance::PAPER.stiffness),
    };
    let realization = match args
        .realization
        .unwrap_or(RealizationKind::WallVelocityFeedForward)
    {
        RealizationKind::Literal => {
            if args.nominal_stiffness.is_some() {
                bail!(
                    "nominal_stiffness applies to the equivalent-damping realization only (from {source})"
                );
            }
            Realization::Literal {
                derivative_cutoff_hz: args.derivative_cutoff_hz,
            }
        }
        RealizationKind::EquivalentDamping => {
            if args.derivative_cutoff_hz.is_some() {
                bail!(
                    "derivative_cutoff_hz applies to the literal realization only (from {source})"
                );
            }
            Realization::EquivalentDamping {
                nominal_stiffness: args.nominal_stiffness.unwrap_or(1e4),
            }
        }
        RealizationKind::WallVelocityFeedForward => {
            if args.derivative_cutoff_hz.is_some() {
                bail!(
                    "derivative_cutoff_hz applies to the literal realization only (from {source})"
                );
            }
            let d = WallFollowing::default();
            Realization::WallVelocityFeedForward(WallFollowing {
                nominal_stiffness: args.nominal_stiffness.unwrap_or(d.nominal_stiffness),
                friction_cutoff_hz: args.friction_cutoff_hz.unwrap_or(d.friction_cutoff_hz),
                observer_cutoff_hz: args.observer_cutoff_hz.unwrap_or(d.observer_cutoff_hz),
                ..d
            })
        }
    };
    if !matches!(realization, Realization::WallVelocityFeedForward(_))
        && (args.friction_cutoff_hz.is_some() || args.observer_cutoff_hz.is_some())
    {
        bail!(
            "friction_cutoff_hz and observer_cutoff_hz apply to the wall-velocity-feedforward realization only (from {source})"
        );
    }
    if law != Law::VariableStiffness {
        let given: Vec<&str> = [
            ("kf", args.kf.is_some()),
            ("kv", args.kv.is_some()),
            ("realization", args.realization.is_some()),
            ("nominal_stiffness", args.nominal_stiffness.is_some()),
            ("derivative_cutoff_hz", args.derivative_cutoff_hz.is_some()),
        ]
        .into_iter()
        .filter_map(|(name, set)| set.then_some(name))
        .collect();
        if !given.is_empty() {
            bail!(
                "{} apply to the variable-stiffness law only, not to {} (from {source})",
                given.join(", "),
                law.to_possible_value()
                    .map_or_else(String::new, |v| v.get_name().to_string())
            );
        }
    }
    let mode = match law {
        Law::PureImpedance => AxisMode::Impedance,
        Law::JungHsiaBonitz => AxisMode::JungHsiaBonitz {
            params: JungParams {
                eta: args.eta.unwrap_or(JungParams::default().eta),
                ..JungParams::default()
            },
        },
        Law::SerajiColbaugh => AxisMode::SerajiColbaugh {
            params: SerajiParams::default(),
        },
        Law::VariableStiffness => AxisMode::ForceTracking {
            gains: ForceTrackingGains {
                kf: args.kf.unwrap_or(ForceTrackingGains::PAPER.kf),
                kv: args.kv.unwrap_or(ForceTrackingGains::PAPER.kv),
            },
            realization,
        },
    };
    let inner_loop = match args.inner_loop_hz {
        None => {
            if args.inner_loop_damping.is_some() {
                bail!("inner_loop_damping needs inner_loop_hz (from {source})");
            }
            InnerLoopModel::Ideal
        }
        Some(hz) => InnerLoopModel::SecondOrder {
            natural_frequency_hz: hz,
            damping_ratio: args.inner_loop_damping.unwrap_or(1.0),
        },
    };
    let model = LoopModel {
        axis: AxisConfig { impedance, mode },
        period: args.period.unwrap_or(2e-3),
        measurement_delay: args.measurement_delay,
        inner_loop,
        sensor_latency: args.sensor_latency.unwrap_or(0),
        command_latency: args.command_latency.unwrap_or(0),
    };
    Ok((law, model))
}

/// The text report: the model, then the verdict and the figures of the analysis.
fn print_report(
    model: &LoopModel,
    ke: f64,
    scan: &StiffnessScan,
    report: &StabilityReport,
    scan_report: &ScanReport,
) {
    let impedance = model.axis.impedance;
    let law_text = match model.axis.mode {
        AxisMode::JungHsiaBonitz { params } => format!(
            "Jung, Hsia & Bonitz 2004 (null stiffness, η = {}; stated bound b·λ/(m + b·λ) = {})",
            num(params.eta),
            num(eta_bound(model.axis.impedance.mass, model.axis.impedance.damping, model.period))
        ),
        AxisMode::SerajiColbaugh { .. } => {
            "after Seraji & Colbaugh 1997 (impedance about r = x̂_e + f_d·(1/k̂_e + 1/k), estimates exact and frozen)".to_string()
        }
        AxisMode::Impedance => "pure impedance (constant k = k0)".to_string(),
        AxisMode::ForceTracking { gains, realization } => {
            let r = match realization {
                Realization::Literal {
                    derivative_cutoff_hz: None,
                } => "literal (ė_f by backward difference)".to_string(),
                Realization::Literal {
                    derivative_cutoff_hz: Some(fc),
                } => format!(
                    "literal (ė_f by backward difference, low-pass {} Hz)",
                    num(fc)
                ),
                Realization::EquivalentDamping { nominal_stiffness } => {
                    format!("equivalent damping (k̄_e = {} N/m)", num(nominal_stiffness))
                }
                Realization::WallVelocityFeedForward(w) => format!(
                    "wall-velocity feed-forward (k̄_e = {} N/m, friction estimate {} Hz, surface observer {})",
                    num(w.nominal_stiffness),
                    num(w.friction_cutoff_hz),
                    if w.observer_cutoff_hz > 0.0 {
                        format!("{} Hz", num(w.observer_cutoff_hz))
                    } else {
                        "off".to_string()
                    }
                ),
            };
            format!(
                "variable stiffness, k_f = {}, k_v = {}; {r}",
                num(gains.kf),
                num(gains.kv)
            )
        }
    };
    let inner = match model.inner_loop {
        InnerLoopModel::Ideal => "ideal (x = x_c at the next tick)".to_string(),
        InnerLoopModel::SecondOrder {
            natural_frequency_hz,
            damping_ratio,
        } => format!(
            "2nd order, {} Hz, ζ = {}",
            num(natural_frequency_hz),
            num(damping_ratio)
        ),
    };
    let rows: Vec<(&str, String)> = vec![
        ("law", law_text),
        (
            "target impedance",
            format!(
                "m = {} kg, b = {} N·s/m, k0 = {} N/m",
                num(impedance.mass),
                num(impedance.damping),
                num(impedance.stiffness)
            ),
        ),
        (
            "control period",
            format!(
                "{} s{}; latency: sensor {}, command {} periods",
                num(model.period),
                if model.measurement_delay {
                    ", one-period measurement delay"
                } else {
                    ""
                },
                model.sensor_latency,
                model.command_latency
            ),
        ),
        ("inner loop", inner),
        ("environment k_e", format!("{} N/m", num(ke))),
        (
            "verdict",
            if report.stable {
                "STABLE".into()
            } else {
                "UNSTABLE".into()
            },
        ),
        ("spectral radius", num(report.spectral_radius)),
        (
            "dominant time constant",
            report
                .dominant_time_constant_s
                .map_or("— (unstable)".into(), |t| format!("{} s", num(t))),
        ),
        (
            "predicted e_ss",
            format!("{} N", num(report.predicted_steady_error_n)),
        ),
        (
            "fixed-point e_ss",
            report
                .fixed_point_steady_error_n
                .map_or("— (unstable)".into(), |e| format!("{} N", num(e))),
        ),
        (
            "k_e scan",
            format!(
                "{} … {} N/m, {} log-spaced points",
                num(scan.min),
                num(scan.max),
                scan.points
            ),
        ),
        (
            "stable k_e interval",
            match scan_report.stable_range {
                None => "none in the scan".into(),
                Some((a, b)) => format!(
                    "[{}, {}] N/m{}",
                    num(a),
                    num(b),
                    if scan_report.all_stable {
                        " (the whole scan)"
                    } else {
                        ""
                    }
                ),
            },
        ),
    ];
    let w = rows
        .iter()
        .map(|(k, _)| k.chars().count())
        .max()
        .unwrap_or(0);
    println!("forcetrack stability: sampled 1-D force loop");
    for (k, v) in rows {
        println!("  {k:<w$}  {v}");
    }
}
