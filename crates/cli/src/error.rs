//! Exit codes (documented in README.md, "Exit codes").

/// The run did what was asked.
pub const SUCCESS: u8 = 0;
/// A search ran but no solution converged.
pub const NO_SOLUTION: u8 = 1;
/// The model file, a search description or the arguments are invalid, or an input file
/// (model, solutions, result) cannot be read.
pub const INVALID_INPUT: u8 = 2;
/// The integration failed (simulate), the requested event never fired, or a continuation
/// stopped before the end of its range (`min_step`, `map_failed`, `crossing_lost`,
/// `max_points`).
pub const INTEGRATION_FAILED: u8 = 3;
/// Writing output failed.
pub const IO_ERROR: u8 = 4;

/// An error with its exit code attached.
#[derive(Debug)]
pub struct Coded(pub u8, pub anyhow::Error);

impl std::fmt::Display for Coded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:#}", self.1)
    }
}
impl std::error::Error for Coded {}

/// Wraps `e` with exit code `code`.
pub fn coded(code: u8, e: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(Coded(code, e.into()))
}

/// The exit code of an error.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    if let Some(c) = e.downcast_ref::<Coded>() {
        return c.0;
    }
    if e.downcast_ref::<std::io::Error>().is_some() || io_error_kind(e).is_some() {
        return IO_ERROR;
    }
    INVALID_INPUT
}

/// Returns true if and only if the error is a broken pipe (`gaitfind … | head`).
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    io_error_kind(e) == Some(std::io::ErrorKind::BrokenPipe)
}

/// The kind of the I/O error behind `e`, if any, also where serde_json wrapped it (it does
/// for `to_writer`).
fn io_error_kind(e: &anyhow::Error) -> Option<std::io::ErrorKind> {
    e.chain().find_map(|c| {
        c.downcast_ref::<std::io::Error>()
            .map(std::io::Error::kind)
            .or_else(|| {
                c.downcast_ref::<serde_json::Error>()
                    .and_then(serde_json::Error::io_error_kind)
            })
    })
}
