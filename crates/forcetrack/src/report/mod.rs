//! Outputs of a run: the CSV ([`csv`]), `summary.json` ([`summary`]), the paper-style
//! figure and the sweep heatmap ([`figure`]), the comparison of laws ([`compare`]), and the
//! verdict of a paper scenario against its targets ([`mod@verdict`]).
//!
//! Every file is written under a temporary name and renamed when complete
//! ([`write_atomic`]), so a half-written file is never presented as a finished one.

use std::path::{Path, PathBuf};

/// What can go wrong writing outputs.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A plot could not be drawn.
    #[error("{}: plotting failed: {message}", path.display())]
    Plot {
        /// The file.
        path: PathBuf,
        /// What the plotting backend said.
        message: String,
    },
}

/// Draws `$draw(root, args…)` into `$dir/$stem.png` and `$dir/$stem.svg` (plotters' two
/// backends are different types, so one closure cannot serve both), mapping a failure to
/// [`ReportError::Plot`] with the file.
macro_rules! png_and_svg {
    ($dir:expr, $stem:expr, $size:expr, $draw:ident ( $($arg:expr),* )) => {{
        forcetrack_fonts::register();
        // Drawn under `<stem>.partial.<ext>` (the backend picks the format from the
        // extension) and renamed, like every output.
        let (png, png_tmp) = (
            $dir.join(format!("{}.png", $stem)),
            $dir.join(format!("{}.partial.png", $stem)),
        );
        $draw(BitMapBackend::new(&png_tmp, $size).into_drawing_area(), $($arg),*)
            .map_err(|e| ReportError::Plot { path: png.clone(), message: e })?;
        std::fs::rename(&png_tmp, &png).map_err(io(&png))?;
        let (svg, svg_tmp) = (
            $dir.join(format!("{}.svg", $stem)),
            $dir.join(format!("{}.partial.svg", $stem)),
        );
        $draw(SVGBackend::new(&svg_tmp, $size).into_drawing_area(), $($arg),*)
            .map_err(|e| ReportError::Plot { path: svg.clone(), message: e })?;
        std::fs::rename(&svg_tmp, &svg).map_err(io(&svg))?;
    }};
}

pub mod compare;
pub mod csv;
pub mod figure;
pub mod summary;
pub mod verdict;

pub use compare::{CompareEntry, SurfaceGrade, compare_table, write_compare};
pub use csv::{PLOT_POINTS, RunWriter, write_outputs};
pub use figure::{Heatmap, MISSING_COLOUR, write_heatmap};
pub use summary::{Reference, Summary, reference, summary_json};
pub use verdict::{
    SurfaceTargets, claim, real_sensor_verdict, surface_grade, surface_line, surface_targets,
    surface_verdict, verdict,
};

pub use crate::format::{format_number, markdown_table};

fn io(path: &Path) -> impl Fn(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` through `path.partial` and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}
