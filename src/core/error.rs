//! The library's error type. Every variant names the field, flag or stage it concerns, so the
//! binary can print it as one line (and exit with code 2 for bad input).

use thiserror::Error;

#[derive(Debug, Error)]
pub enum HipsoError {
    #[error("cannot read config file {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("malformed TOML in {origin}: {message}")]
    Toml { origin: String, message: String },
    #[error("invalid value for `{field}`: {reason}")]
    Invalid { field: String, reason: String },
    #[error("the design could not be stabilised: {0}")]
    NotStabilisable(String),
    #[error("cancelled")]
    Cancelled,
    #[error("numerical failure in {stage}: {reason}")]
    Numerical { stage: String, reason: String },
    /// A convex program (e.g. an LMI) with no solution: reported as such, never as a result.
    #[error("infeasible {stage}: {reason}")]
    Infeasible { stage: String, reason: String },
}

impl HipsoError {
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        HipsoError::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// Bad input (exit code 2) as opposed to an outcome of the computation (exit code 1).
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            HipsoError::Io { .. } | HipsoError::Toml { .. } | HipsoError::Invalid { .. }
        )
    }
}

pub type Result<T> = std::result::Result<T, HipsoError>;
