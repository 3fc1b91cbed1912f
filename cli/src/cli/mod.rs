//! The `riskseg` command line tool: `run`, `eval`, `bench` and `devices`.

pub mod bench;
pub mod cameras;
pub mod decode;
pub mod devices;
pub mod eval;
pub mod frames;
pub mod messages;
pub mod output;
pub mod params;
pub mod plot;
pub mod progress;
pub mod run;
pub mod stdout;

use std::fmt;
use std::path::Path;

/// A command failure, shown to the user as one line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CliError(pub String);

impl CliError {
    /// An error about one file or folder: `PATH: reason`.
    pub fn file(path: &Path, reason: impl fmt::Display) -> Self {
        CliError(format!("{}: {reason}", path.display()))
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // One line, whatever the underlying messages hold.
        let mut first = true;
        for line in self.0.lines().map(str::trim).filter(|l| !l.is_empty()) {
            if !first {
                f.write_str("; ")?;
            }
            f.write_str(line)?;
            first = false;
        }
        Ok(())
    }
}

impl From<riskseg::Error> for CliError {
    fn from(e: riskseg::Error) -> Self {
        CliError(messages::engine_error(&e))
    }
}

impl From<crate::eval::EvalError> for CliError {
    fn from(e: crate::eval::EvalError) -> Self {
        CliError(e.to_string())
    }
}

/// `Result` with [`CliError`].
pub type CliResult<T> = Result<T, CliError>;
