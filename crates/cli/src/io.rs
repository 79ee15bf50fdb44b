//! Writing to the standard streams without panicking, and reading input files.
//!
//! `println!` and `eprintln!` panic when the stream fails (a closed pipe, a full disk). The
//! results go through [`stdout`] instead, whose errors are returned to the command and end
//! the run: a closed pipe exits 0 (`gaitfind … | head`), any other failure exits 4 with a
//! message saying that writing stdout failed. Diagnostics go through [`note!`], which drops
//! what stderr cannot take: a failing stderr must not cost the results on stdout.

use std::io::{self, StdoutLock, Write};
use std::path::Path;

use anyhow::{anyhow, Result};

use crate::error::{coded, INVALID_INPUT};

/// stdout, locked, with errors that say they came from writing stdout.
pub struct Stdout(StdoutLock<'static>);

/// Locks stdout for the results.
pub fn stdout() -> Stdout {
    Stdout(io::stdout().lock())
}

/// An I/O error of stdout (its kind is kept, so that a broken pipe stays recognisable).
#[derive(Debug)]
pub struct StdoutError(io::Error);

impl std::fmt::Display for StdoutError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "writing stdout failed: {}", self.0)
    }
}
impl std::error::Error for StdoutError {}

fn tag(e: io::Error) -> io::Error {
    io::Error::new(e.kind(), StdoutError(e))
}

impl Write for Stdout {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.0.write(buf).map_err(tag)
    }
    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.0.write_all(buf).map_err(tag)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.0.flush().map_err(tag)
    }
}

/// `eprintln!` that ignores a failing stderr.
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}
pub(crate) use note;

/// Reads an input file (a model, a result, a solutions file) as text.
///
/// # Errors
/// Invalid input (exit code 2) naming the file and the cause: missing, a directory, not
/// UTF-8, unreadable.
pub fn read_input(path: &Path) -> Result<String> {
    std::fs::read_to_string(path)
        .map_err(|e| coded(INVALID_INPUT, anyhow!("reading {}: {e}", path.display())))
}
