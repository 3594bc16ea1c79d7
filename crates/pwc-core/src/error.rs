//! Typed errors at the library boundary.
//!
//! Every error names what was wrong (file, row, field, key) and, where there is one, the fix.
//! [`Error::is_bad_input`] separates the user's mistakes (exit code 2 in the binary) from solves
//! that failed (exit code 1).

use thiserror::Error;

/// Errors of the pwc library.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    /// A value in a problem, a signal or an argument is not acceptable.
    #[error("{field}: {message}")]
    Input { field: String, message: String },

    /// A cell or row of a CSV file is not acceptable.
    #[error("{file}: row {row}, column '{column}': {message}")]
    Csv {
        file: String,
        row: usize,
        column: String,
        message: String,
    },

    /// A file could not be read or written.
    #[error("{path}: {message}")]
    Io { path: String, message: String },

    /// The model has no value at this point (for example an ocean current on land, below the
    /// seafloor, outside the grid or outside the model's time span).
    #[error("model: {0}")]
    Model(String),

    /// A state became NaN or infinite while integrating.
    #[error("integration: state '{state}' became {value} at t = {t_s} s (check the model and the control there)")]
    NonFinite {
        t_s: f64,
        state: String,
        value: f64,
        /// The state's value one step before (huge when the state grew without bound, moderate
        /// when a division by zero or a domain error made it non-finite at once).
        previous: f64,
    },

    /// A solve ran but could not produce a result.
    #[error("solve failed: {0}")]
    Solve(String),
}

impl Error {
    /// Shorthand for [`Error::Input`].
    pub fn input(field: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Input {
            field: field.into(),
            message: message.into(),
        }
    }

    /// True for mistakes in what the user gave (bad file, bad value, model without data there);
    /// false for a solve that ran and failed.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, Error::Solve(_) | Error::NonFinite { .. })
    }
}

/// Result with the library's [`enum@Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// The longest text (in characters) a message echoes from the user's input.
pub const ECHO_MAX_CHARS: usize = 200;

/// `text` as echoed in a message: whole up to [`ECHO_MAX_CHARS`] characters, else its first
/// characters and how long it is (a 200 KB expression or a 790 KB header line must not become
/// the message).
pub fn excerpt(text: &str) -> String {
    excerpt_at(text, 1)
}

/// Like [`excerpt`], but around the 1-based character `column` (where a parse error is), with
/// `...` marking what was cut on either side.
pub fn excerpt_at(text: &str, column: usize) -> String {
    let n = text.chars().count();
    if n <= ECHO_MAX_CHARS {
        return text.to_string();
    }
    let start = column
        .saturating_sub(1)
        .saturating_sub(ECHO_MAX_CHARS / 2)
        .min(n - ECHO_MAX_CHARS);
    let part: String = text.chars().skip(start).take(ECHO_MAX_CHARS).collect();
    format!(
        "{}{part}{} ({n} characters in all)",
        if start > 0 { "..." } else { "" },
        if start + ECHO_MAX_CHARS < n {
            "..."
        } else {
            ""
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn excerpts_are_bounded() {
        assert_eq!(excerpt("short"), "short");
        let long = "a".repeat(10_000) + "X" + &"b".repeat(10_000);
        let e = excerpt(&long);
        assert!(
            e.len() < ECHO_MAX_CHARS + 40 && e.contains("20001 characters"),
            "{e}"
        );
        let e = excerpt_at(&long, 10_001);
        assert!(
            e.starts_with("...") && e.contains("aXb") && e.contains("b... ("),
            "{e}"
        );
        let e = excerpt_at(&long, 20_001);
        assert!(
            e.starts_with("...") && !e.contains("b...") && e.contains('b'),
            "{e}"
        );
    }
}
