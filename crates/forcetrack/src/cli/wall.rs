//! `forcetrack wall`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Subcommand;
use forcetrack::sim::wall::load;

use super::num;

/// `forcetrack wall` subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Writes a wall's triangle mesh as an OBJ file (full f64 precision: reading it back is
    /// exact), e.g. to swap a parametric wall for its mesh in a scenario.
    Export {
        /// The wall file (TOML).
        wall: PathBuf,
        /// The OBJ to write [default: the wall file with .obj].
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Loads a wall file and prints its mesh, contact properties and warnings.
    Info {
        /// The wall file (TOML).
        wall: PathBuf,
    },
}

/// Runs the command.
pub fn run(command: Command) -> Result<()> {
    match command {
        Command::Export { wall, out } => {
            let w = load(&wall)?;
            let out = out.unwrap_or_else(|| wall.with_extension("obj"));
            std::fs::write(&out, w.to_obj())
                .with_context(|| format!("writing {}", out.display()))?;
            println!(
                "{}: {} triangles → {}",
                wall.display(),
                w.triangles.len(),
                out.display()
            );
        }
        Command::Info { wall } => {
            let w = load(&wall)?;
            println!(
                "wall '{}' from {}: {} vertices, {} triangles; k_e = {} N/m, damping {} N·s/m, friction {}",
                w.name,
                w.source.display(),
                w.vertices.len(),
                w.triangles.len(),
                num(w.contact.stiffness),
                num(w.contact.damping),
                num(w.contact.friction)
            );
            if let Some((plane, feature)) = w.parametric {
                println!(
                    "  plane through {:?}, normal {:?}, motion along {:?}",
                    plane.point, plane.normal, plane.along
                );
                if let Some(f) = feature {
                    println!(
                        "  {:?}: depth {} m, base {} m, apex at {} m along the motion",
                        f.kind,
                        num(f.depth),
                        num(f.base_width),
                        num(f.center)
                    );
                }
            }
            for warning in &w.warnings {
                println!("warning: {warning}");
            }
        }
    }
    Ok(())
}
