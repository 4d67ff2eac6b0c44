//! Typed errors of the control crate.

use thiserror::Error;

/// Everything that can go wrong when configuring or running a controller or an analysis.
///
/// Every variant names the offending parameter so that a caller (the CLI, a scenario loader)
/// can point the user at the field to fix.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControlError {
    /// A parameter is NaN or infinite.
    #[error("parameter `{name}` must be finite, got {value}")]
    NonFinite {
        /// Name of the parameter, as spelled in configuration files.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A parameter is finite but outside its admissible range.
    #[error("parameter `{name}` = {value} is out of range: {requirement}")]
    OutOfRange {
        /// Name of the parameter, as spelled in configuration files.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// What the parameter must satisfy, e.g. "must be > 0".
        requirement: &'static str,
    },
    /// Two parameters are individually valid but inconsistent with each other.
    #[error("inconsistent parameters: {0}")]
    Inconsistent(String),
    /// A stiffness profile `k_e(t)` is invalid; the message names the offending change.
    #[error("{0}")]
    Profile(String),
}

/// Result alias of the control crate.
pub type Result<T> = std::result::Result<T, ControlError>;

/// Checks that `value` is finite.
pub(crate) fn finite(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ControlError::NonFinite { name, value })
    }
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64> {
    finite(name, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(ControlError::OutOfRange {
            name,
            value,
            requirement: "must be > 0",
        })
    }
}

/// Checks that `value` is finite and not negative.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64> {
    finite(name, value)?;
    if value >= 0.0 {
        Ok(value)
    } else {
        Err(ControlError::OutOfRange {
            name,
            value,
            requirement: "must be >= 0",
        })
    }
}
