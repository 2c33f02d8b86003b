//! Why a command did not complete; the kind is the exit code (2 bad input, nothing moved;
//! 1 the campaign ran and was aborted).

use std::process::ExitCode;

/// A command's failure.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad input: nothing moved.
    #[error("{0}")]
    Input(String),
    /// The bench ran and the command was stopped, or a device did not answer.
    #[error("{0}")]
    Aborted(String),
}

impl CliError {
    /// Bad input, in the words of the error that found it.
    pub fn input<E: std::fmt::Display>(e: E) -> Self {
        CliError::Input(e.to_string())
    }

    /// An abort, in the words of the error that caused it.
    pub fn aborted<E: std::fmt::Display>(e: E) -> Self {
        CliError::Aborted(e.to_string())
    }

    pub fn code(&self) -> ExitCode {
        match self {
            CliError::Input(_) => ExitCode::from(2),
            CliError::Aborted(_) => ExitCode::from(1),
        }
    }
}
