//! Typed errors of the simulation crate.

use std::path::PathBuf;

use thiserror::Error;

/// Everything that can go wrong when loading a robot or running the arm.
#[derive(Debug, Error)]
pub enum SimError {
    /// A URDF file is malformed or unsupported. `element` names the offending element
    /// (e.g. `joint 'elbow'`) and `line` its line in the file when known.
    #[error("{}: {element}: {message}", location(file, *line))]
    Urdf {
        /// The URDF file (or `<string>` for in-memory input).
        file: PathBuf,
        /// Line of the element, 1-based, when known.
        line: Option<u32>,
        /// The element, e.g. `link 'forearm'`.
        element: String,
        /// What is wrong.
        message: String,
    },
    /// A mesh referenced by a URDF cannot be found or read.
    #[error(
        "{}: link '{link}': mesh '{reference}': {message}",
        location(file, None)
    )]
    Mesh {
        /// The URDF file.
        file: PathBuf,
        /// The link whose geometry references the mesh.
        link: String,
        /// The reference as written in the URDF.
        reference: String,
        /// What went wrong (including the paths tried).
        message: String,
    },
    /// A wall file is malformed; `field` names the offending key (e.g. `feature.depth`).
    #[error("{}: {field}: {message}", file.display())]
    Wall {
        /// The wall file.
        file: PathBuf,
        /// The field, dotted (`plane.normal`), or `toml` for a syntax error.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A scenario file is malformed or inconsistent; `field` names the key.
    #[error("{}: {field}: {message}", file.display())]
    Scenario {
        /// The scenario file.
        file: PathBuf,
        /// The key, dotted (`controller.kf`), or `toml` for a syntax error.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// An override of a scenario's key (a sweep point's value, Python's `overrides=`) cannot
    /// be set: the key walks into a value, or indexes past an array.
    #[error("{}: override '{key}': {message}", file.display())]
    Override {
        /// The scenario file.
        file: PathBuf,
        /// The dotted key, as given.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// The checks before a run refuse the scenario (an unstable loop, a predicted impact above
    /// the watchdog's limit); `message` says why and how to proceed.
    #[error("{}: {message}", file.display())]
    Refused {
        /// The scenario file.
        file: PathBuf,
        /// Why, with the numbers.
        message: String,
    },
    /// A controller parameter is invalid.
    #[error(transparent)]
    Control(#[from] forcetrack_control::ControlError),
    /// A file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// An option or argument is out of range.
    #[error("invalid {name}: {message}")]
    Invalid {
        /// The option, e.g. `motor_stiffness`.
        name: String,
        /// What is wrong.
        message: String,
    },
    /// Inverse kinematics found no configuration reaching the target.
    #[error("unreachable target: {message}")]
    Unreachable {
        /// Residual errors and what was tried.
        message: String,
    },
    /// A streaming run's sink (e.g. its log writer) failed; the run stopped there.
    #[error("writing the run's output: {0}")]
    Output(String),
    /// A streaming run's sink asked the run to stop (e.g. on SIGINT/SIGTERM): not an error of
    /// the run, which ends with `complete = false` and the stop reason `interrupted`.
    #[error("interrupted")]
    Interrupted,
}

fn location(file: &std::path::Path, line: Option<u32>) -> String {
    match line {
        Some(l) => format!("{}:{l}", file.display()),
        None => file.display().to_string(),
    }
}

/// Result alias of the simulation crate.
pub type Result<T> = std::result::Result<T, SimError>;

/// Shorthand for [`SimError::Invalid`].
pub(crate) fn invalid(name: impl Into<String>, message: impl Into<String>) -> SimError {
    SimError::Invalid {
        name: name.into(),
        message: message.into(),
    }
}

/// A [`SimError::Scenario`]: the scenario file `file`, its `field`, what is wrong.
pub(crate) fn scenario_err(
    file: &std::path::Path,
    field: &str,
    message: impl Into<String>,
) -> SimError {
    SimError::Scenario {
        file: file.to_path_buf(),
        field: field.into(),
        message: message.into(),
    }
}

/// `v` if finite and positive, else an error naming `field` of the scenario at `file`.
pub(crate) fn positive_scenario_field(file: &std::path::Path, field: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(scenario_err(
            file,
            field,
            format!("must be finite and > 0, got {v}"),
        ))
    }
}

/// Reads and parses a TOML file. Syntax and type errors go through `make` with the key the
/// parser names (`toml` when it names none) and its message with line and column.
pub(crate) fn read_toml<T: serde::de::DeserializeOwned>(
    path: &std::path::Path,
    make: fn(&std::path::Path, &str, String) -> SimError,
) -> Result<(T, String)> {
    let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let value = parse_toml(&text, path, make)?;
    Ok((value, text))
}

/// Parses TOML `text` (as if read from `path`), errors as [`read_toml`]'s.
pub(crate) fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    path: &std::path::Path,
    make: fn(&std::path::Path, &str, String) -> SimError,
) -> Result<T> {
    toml::from_str(text).map_err(|e| {
        let field = e
            .message()
            .split('`')
            .nth(1)
            .map_or_else(|| "toml".to_string(), str::to_string);
        make(path, &field, e.to_string().trim_end().to_string())
    })
}
