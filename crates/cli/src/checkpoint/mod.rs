//! What a scan with `-o DIR` keeps on disk so that it can be resumed, split into shards
//! and merged: `manifest.json` (what the run is, [`manifest::Manifest`]), `points.chunks` (the scan's
//! points, [`chunks`]) and, for a shard, `starts.txt` (its Newton solves).

pub mod chunks;
pub mod manifest;
pub mod records;
pub mod scan;

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use sha2::{Digest, Sha256};

use self::records::{parse_solve, write_solve, Solve};

pub const MANIFEST: &str = "manifest.json";
pub const POINTS: &str = "points.chunks";
pub const STARTS: &str = "starts.txt";

/// The SHA-256 of `bytes`, in lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use std::fmt::Write as _;
    Sha256::digest(bytes)
        .iter()
        .fold(String::with_capacity(64), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        })
}

/// Returns true for the names of the files a `search -o` or `merge -o` run writes into its
/// directory (and their temporary names): what a new run there removes first.
fn is_result_file(name: &str) -> bool {
    let zeros = name
        .strip_prefix("zeros_r")
        .and_then(|r| r.strip_suffix(".csv"))
        .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()));
    let tmp = name.starts_with('.') && name.ends_with(".tmp");
    zeros || tmp || [MANIFEST, POINTS, STARTS, "scan.csv", "solutions.json"].contains(&name)
}

/// Returns true for the names of the pictures `search --svg` writes.
fn is_picture(name: &str) -> bool {
    let gait = name.strip_prefix("gait_").and_then(|r| {
        r.strip_suffix("_filmstrip.svg")
            .or_else(|| r.strip_suffix("_cycle.svg"))
    });
    gait.is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
        || ["initial_conditions.svg", "modified.svg", "scan.svg"].contains(&name)
        || (name.starts_with('.') && name.contains(".svg.") && name.ends_with(".tmp"))
}

fn remove_matching(dir: &Path, keep: impl Fn(&str) -> bool) -> Result<usize> {
    let mut n = 0;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(0);
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        if keep(name) && e.file_type().is_ok_and(|t| t.is_file()) {
            std::fs::remove_file(e.path())
                .with_context(|| format!("removing {}", e.path().display()))?;
            n += 1;
        }
    }
    Ok(n)
}

/// Removes the result files of an earlier run from `dir` (manifest.json, points.chunks,
/// starts.txt, scan.csv, zeros_r*.csv, solutions.json, unfinished temporary files), so
/// that it never mixes two runs' files. Other files are left alone.
///
/// # Errors
/// A file that cannot be removed.
pub fn clear_results(dir: &Path) -> Result<usize> {
    remove_matching(dir, is_result_file)
}

/// Removes the pictures of an earlier run from `dir` (gait_N_filmstrip.svg,
/// gait_N_cycle.svg, initial_conditions.svg, modified.svg, scan.svg), so that none of
/// an earlier search with more solutions outlives it.
///
/// # Errors
/// A file that cannot be removed.
pub fn clear_pictures(dir: &Path) -> Result<usize> {
    remove_matching(dir, is_picture)
}

/// Removes the gait files of an earlier `search --mcap` from `dir` (gait_N.mcap).
///
/// # Errors
/// A file that cannot be removed.
pub fn clear_gaits(dir: &Path) -> Result<usize> {
    remove_matching(dir, |name| {
        name.strip_prefix("gait_")
            .and_then(|r| r.strip_suffix(".mcap"))
            .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
            || (name.starts_with('.') && name.contains(".mcap.") && name.ends_with(".tmp"))
    })
}

/// Writes `starts.txt`: the Newton solves of the sign-change cells, in cell order, and an
/// end line with their number.
///
/// # Errors
/// Writing the file.
pub fn write_starts(
    dir: &Path,
    solves: &[(usize, &[f64], &gaitfind_search::NewtonReport)],
) -> Result<()> {
    let mut s = String::new();
    for (base, start, nr) in solves {
        write_solve(&mut s, *base, start, nr);
    }
    s.push_str(&format!("end {}\n", solves.len()));
    let path = dir.join(STARTS);
    crate::io::write_atomic(&path, |w| {
        use std::io::Write as _;
        w.write_all(s.as_bytes())
            .with_context(|| format!("writing {}", path.display()))
    })
}

/// Reads `starts.txt`.
///
/// # Errors
/// A missing, short or malformed file, naming it and the line.
pub fn read_starts(dir: &Path) -> Result<Vec<Solve>> {
    let path = dir.join(STARTS);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("reading {} (did the shard finish?)", path.display()))?;
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        if let Some(n) = line.strip_prefix("end ") {
            if n.parse::<usize>() != Ok(out.len()) {
                return Err(anyhow!(
                    "{}: line {}: `{line}` after {} solves",
                    path.display(),
                    k + 1,
                    out.len()
                ));
            }
            return Ok(out);
        }
        out.push(
            parse_solve(line).map_err(|e| anyhow!("{}: line {}: {e}", path.display(), k + 1))?,
        );
    }
    Err(anyhow!(
        "{}: no end line (a shard that did not finish)",
        path.display()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_gaitfinds_own_files_are_cleared() {
        for n in [
            "manifest.json",
            "scan.csv",
            "zeros_r0.csv",
            "zeros_r12.csv",
            ".scan.csv.77.tmp",
        ] {
            assert!(is_result_file(n), "{n}");
        }
        for n in [
            "zeros_r.csv",
            "zeros_rx.csv",
            "notes.txt",
            "scan.csv.bak",
            "gait_0_cycle.svg",
        ] {
            assert!(!is_result_file(n), "{n}");
        }
        for n in [
            "gait_0_cycle.svg",
            "gait_12_filmstrip.svg",
            "scan.svg",
            ".scan.svg.9.tmp",
        ] {
            assert!(is_picture(n), "{n}");
        }
        for n in [
            "gait__cycle.svg",
            "figure.svg",
            "gait_a_cycle.svg",
            "scan.csv",
        ] {
            assert!(!is_picture(n), "{n}");
        }
    }
}
