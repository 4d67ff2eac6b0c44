//! `forcetrack robot`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use forcetrack::sim::model::{JointKind, JointRole};
use forcetrack::sim::robots::srs7;
use forcetrack::sim::urdf::{LoaderOptions, MimicPolicy, load_file};
use serde_json::json;

use super::num;

/// Options of `forcetrack robot`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The URDF file; without it, the bundled srs7 arm.
    urdf: Option<PathBuf>,
    /// A folder searched for `package://NAME/...` meshes (repeatable).
    #[arg(long = "package-path", value_name = "DIR")]
    package_paths: Vec<PathBuf>,
    /// Lock a joint at a position: `NAME=VALUE` in rad or m (repeatable).
    #[arg(long = "lock", value_name = "JOINT=VALUE")]
    locked: Vec<String>,
    /// Lock mimic joints instead of coupling them to their leader.
    #[arg(long)]
    lock_mimic: bool,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
    /// Lower bound on each moving body's mass [kg], applied with a warning (MuJoCo's
    /// boundmass) [default: none: a massless moving body is an error].
    #[arg(long, value_name = "KG")]
    min_link_mass: Option<f64>,
    /// Lower bound on each moving body's principal moments of inertia [kg·m²] (MuJoCo's
    /// boundinertia) [default: none].
    #[arg(long, value_name = "KG_M2")]
    min_link_inertia: Option<f64>,
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    let mut locked_joints = Vec::new();
    for l in &args.locked {
        let Some((name, value)) = l.split_once('=') else {
            bail!("--lock {l}: expected JOINT=VALUE");
        };
        let v: f64 = value
            .trim()
            .parse()
            .with_context(|| format!("--lock {l}: `{value}` is not a number"))?;
        locked_joints.push((name.trim().to_string(), v));
    }
    let options = LoaderOptions {
        package_paths: args.package_paths.clone(),
        locked_joints,
        mimic: if args.lock_mimic {
            MimicPolicy::Lock
        } else {
            MimicPolicy::Couple
        },
        min_link_mass: args.min_link_mass,
        min_link_inertia: args.min_link_inertia,
        ..LoaderOptions::default()
    };
    let model = match &args.urdf {
        Some(path) => load_file(path, &options)?,
        None => srs7(&options)?,
    };
    let kind = |k: JointKind| match k {
        JointKind::Revolute => "revolute",
        JointKind::Continuous => "continuous",
        JointKind::Prismatic => "prismatic",
    };
    let role = |r: &JointRole| match *r {
        JointRole::Actuated { dof } => format!("q[{dof}]"),
        JointRole::Mimic {
            leader,
            multiplier,
            offset,
        } => format!(
            "mimic {}·{} + {}",
            num(multiplier),
            model.joints[leader].name,
            num(offset)
        ),
    };
    if args.json {
        let v = json!({
            "name": model.name,
            "source": model.source,
            "moving_mass_kg": model.moving_mass(),
            "dofs": model.dof_names(),
            "bodies": model.bodies.iter().map(|b| json!({
                "name": b.name, "links": b.links, "mass_kg": b.mass,
                "com_m": [b.com.x, b.com.y, b.com.z],
                "visuals": b.visuals.len(), "collisions": b.collisions.len(),
            })).collect::<Vec<_>>(),
            "joints": model.joints.iter().map(|j| json!({
                "name": j.name, "type": kind(j.kind), "parent": model.bodies[j.parent].name,
                "child": model.bodies[j.child].name,
                "lower": j.lower.is_finite().then_some(j.lower), "upper": j.upper.is_finite().then_some(j.upper),
                "effort": j.effort_limit.is_finite().then_some(j.effort_limit),
                "velocity": j.velocity_limit.is_finite().then_some(j.velocity_limit),
                "role": role(&j.role),
            })).collect::<Vec<_>>(),
            "frames": model.frames.iter().map(|f| f.name.clone()).collect::<Vec<_>>(),
            "warnings": model.warnings,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!(
        "robot '{}' from {}: {} moving bodies, {} kg, {} generalized coordinates",
        model.name,
        model.source.display(),
        model.bodies.len() - 1,
        num(model.moving_mass()),
        model.ndofs()
    );
    println!("\nbodies (URDF links merged across fixed joints):");
    for b in &model.bodies {
        println!(
            "  {:<20} {:>8} kg  links: {}",
            b.name,
            num(b.mass),
            b.links.join(", ")
        );
    }
    println!("\njoints:");
    for j in &model.joints {
        let range = if j.lower.is_finite() {
            format!("[{}, {}]", num(j.lower), num(j.upper))
        } else {
            "unlimited".into()
        };
        println!(
            "  {:<20} {:<10} {:<22} effort {:>6}  velocity {:>6}  {}",
            j.name,
            kind(j.kind),
            range,
            if j.effort_limit.is_finite() {
                num(j.effort_limit)
            } else {
                "∞".into()
            },
            if j.velocity_limit.is_finite() {
                num(j.velocity_limit)
            } else {
                "∞".into()
            },
            role(&j.role)
        );
    }
    for w in &model.warnings {
        println!("warning: {w}");
    }
    Ok(())
}
