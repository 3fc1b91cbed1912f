//! Writing to stdout and stderr without panics.
//!
//! `println!` panics when stdout is a closed pipe (`riskseg devices | true`)
//! or a full device (`> /dev/full`). Everything the command prints on stdout
//! goes through [`print`] instead: a closed pipe marks stdout closed (the
//! command then ends quietly with status 141, as a program that SIGPIPE
//! ended does in a shell), any other write error is the error
//! `stdout: reason`. Warnings and errors go to stderr through [`warn`] and
//! [`error`], which ignore a failing stderr: there is nowhere left to say it.

use std::io::{self, Write};
use std::sync::atomic::{AtomicBool, Ordering};

use super::{CliError, CliResult};

static CLOSED: AtomicBool = AtomicBool::new(false);

/// The exit status after stdout was found closed: 128 + SIGPIPE.
pub const CLOSED_STATUS: u8 = 141;

/// Whether a write found stdout closed (its reader gone).
pub fn closed() -> bool {
    CLOSED.load(Ordering::Relaxed)
}

/// The error of a failed write to stdout.
fn stdout_error(e: &io::Error) -> CliError {
    if e.kind() == io::ErrorKind::BrokenPipe {
        CLOSED.store(true, Ordering::Relaxed);
        CliError("stdout: closed".into())
    } else {
        CliError(format!("stdout: cannot write: {e}"))
    }
}

/// Writes `text` to stdout and flushes it.
pub fn print(text: &str) -> CliResult<()> {
    let mut out = io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(|e| stdout_error(&e))
}

/// Writes `text` and a newline to stdout.
pub fn println(text: &str) -> CliResult<()> {
    print(&format!("{text}\n"))
}

/// `riskseg: warning: MESSAGE` on stderr (a failing stderr is ignored).
pub fn warn(message: &str) {
    let _ = writeln!(io::stderr().lock(), "riskseg: warning: {message}");
}

/// `riskseg: error: MESSAGE` on stderr (a failing stderr is ignored).
pub fn error(message: &str) {
    let _ = writeln!(io::stderr().lock(), "riskseg: error: {message}");
}

/// One line on stderr (a failing stderr is ignored).
pub fn stderr_line(text: &str) {
    let _ = writeln!(io::stderr().lock(), "{text}");
}

/// "1 frame", "2 frames": `n` and the noun, plural unless `n` is 1.
pub fn count(n: impl Into<u64>, noun: &str) -> String {
    let n = n.into();
    if n == 1 {
        format!("1 {noun}")
    } else if noun.ends_with("ch") || noun.ends_with('s') {
        format!("{n} {noun}es")
    } else {
        format!("{n} {noun}s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts() {
        assert_eq!(count(1u64, "frame"), "1 frame");
        assert_eq!(count(0u64, "frame"), "0 frames");
        assert_eq!(count(2u32, "save"), "2 saves");
        assert_eq!(count(3u64, "batch"), "3 batches");
    }
}
