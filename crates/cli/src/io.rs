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

/// The temporary name `path` is written under before it is renamed into place: a hidden
/// file in the same directory (a rename within one file system is atomic).
pub fn temp_path(path: &Path) -> std::path::PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Makes a rename in `dir` durable (fsync of the directory; a no-op where directories
/// cannot be opened).
pub fn sync_dir(dir: &Path) {
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

/// Writes the file `path` through `write` under its [`temp_path`], flushed and fsync'd,
/// then renames it into place: a reader sees the old file or the whole new one, never
/// half a file.
///
/// # Errors
/// Creating, writing or renaming the file, naming it; the temporary file is removed.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<()>,
) -> Result<()> {
    use anyhow::Context as _;
    let tmp = temp_path(path);
    let run = || -> Result<()> {
        let f =
            std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let mut w = std::io::BufWriter::new(f);
        write(&mut w)?;
        let f = w
            .into_inner()
            .map_err(|e| anyhow!("writing {}: {}", path.display(), e.error()))?;
        f.sync_all()
            .with_context(|| format!("writing {}", path.display()))?;
        std::fs::rename(&tmp, path).with_context(|| format!("renaming into {}", path.display()))
    };
    let r = run();
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    } else if let Some(dir) = path.parent() {
        sync_dir(dir);
    }
    r
}

/// [`write_atomic`] for a writer that opens the file itself (a plotting backend): `write`
/// gets the temporary path to create, which is then renamed to `path`.
///
/// # Errors
/// As `write`, or the rename; the temporary file is removed.
pub fn write_atomic_via(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    use anyhow::Context as _;
    let tmp = temp_path(path);
    let r = write(&tmp).and_then(|()| {
        if let Ok(f) = std::fs::OpenOptions::new().append(true).open(&tmp) {
            let _ = f.sync_all();
        }
        std::fs::rename(&tmp, path).with_context(|| format!("renaming into {}", path.display()))
    });
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}
