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
    /// Loads a wall file and prints its mesh (triangles, facet angles, curvature), the contact
    /// normal it uses and why, its contact properties and warnings.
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
            print_shape(&w);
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

/// The wall's shape: facet angles, curvature (exact for a curved wall, estimated for a mesh)
/// and the contact normal mode with its reason.
fn print_shape(w: &forcetrack::sim::wall::Wall) {
    let s = &w.stats;
    println!(
        "  facets: {} triangles, {} planar faces; dihedral between neighbours max {:.3}°, median {:.3}° (over the {} bent of {} interior edges; {} sharper than the crease angle {:.1}°)",
        w.triangles.len(),
        s.faces,
        s.max_dihedral.to_degrees(),
        s.median_dihedral.to_degrees(),
        s.bent_edges,
        s.interior_edges,
        s.sharp_edges,
        w.crease_angle.to_degrees()
    );
    if let Some(surface) = &w.surface {
        let (lo, hi) = surface.curvature_range();
        println!("  surface: {}", surface.describe());
        println!(
            "  curvature (exact): {} to {} 1/m{}",
            num(lo),
            num(hi),
            if surface.concave() {
                ", concave parts"
            } else {
                ", convex"
            }
        );
    } else if s.bent_edges > 0 {
        let (lo, med, hi) = s.curvature;
        println!(
            "  curvature (estimate, dihedral / distance between facet centroids over the bent edges): min {}, median {}, max {} 1/m",
            num(lo),
            num(med),
            num(hi)
        );
    } else {
        println!("  curvature: 0 (flat faces only)");
    }
    if w.surface.is_some() {
        println!(
            "  contact normals: exact, the analytic surface's (the tessellation's faceted ones only at the patch's rim)"
        );
        return;
    }
    let mode = match w.normal_mode {
        forcetrack::sim::wall::NormalMode::Faceted => "faceted",
        forcetrack::sim::wall::NormalMode::Smooth => "smooth",
    };
    println!("  contact normals: {mode} — {}", w.normal_reason);
}
