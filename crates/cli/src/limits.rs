//! Bounds on what a run may ask for, checked before any work: the grid's size, the
//! number of threads, the integrator tolerance, and that every output path can be written.

use std::num::NonZeroUsize;
use std::path::Path;
use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use gaitfind_search::{tolerance_problem, Axis, GridScan, HalfMap, ModelHalfMap, Par};

use crate::error::{coded, INVALID_INPUT, IO_ERROR};

/// Default of `--max-grid-points`: ten times the largest default grid of the shipped
/// models (101³ ≈ 1.03 M points), about 2.5 GB of scan results.
pub const MAX_GRID_POINTS: usize = 10_000_000;

/// `--threads` may be at most this many times the available cores: more workers than
/// cores only add memory (every worker has its own integrators), and results are the same
/// for any thread count.
pub const THREADS_PER_CORE: usize = 4;

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, NonZeroUsize::get)
}

/// `--threads`: `None` for all cores, refused at 0 or above [`THREADS_PER_CORE`] × cores.
pub fn threads(t: Option<usize>) -> Result<Par> {
    let cap = THREADS_PER_CORE * cores();
    match t {
        None => Ok(Par::all()),
        Some(0) => Err(coded(
            INVALID_INPUT,
            anyhow!("--threads must be at least 1"),
        )),
        Some(t) if t > cap => Err(coded(
            INVALID_INPUT,
            anyhow!(
                "--threads {t}: at most {cap} ({THREADS_PER_CORE} x the {} available cores)",
                cores()
            ),
        )),
        Some(1) => Ok(Par::Seq),
        Some(t) => Ok(Par::Threads(
            NonZeroUsize::new(t).expect("invariant: t > 1"),
        )),
    }
}

/// `--tol` (`flag` names it): in [[`gaitfind_search::MIN_TOLERANCE`], 1), with the search
/// crate's reason.
pub fn tolerance(flag: &str, t: f64) -> Result<f64> {
    match tolerance_problem(t) {
        Some(reason) => Err(coded(INVALID_INPUT, anyhow!("{flag} {reason}"))),
        None => Ok(t),
    }
}

/// Refuses a grid of more than `max_points` points (or more than fit in 64 bits), with the
/// estimated memory and time. `place` names where the point counts came from.
pub fn grid(
    map: &ModelHalfMap,
    g: &GridScan,
    place: &str,
    max_points: usize,
    par: Par,
) -> Result<()> {
    let counts = g
        .axes
        .iter()
        .map(|a| a.points.to_string())
        .collect::<Vec<_>>()
        .join(" x ");
    let Some(points) = g.try_len() else {
        return Err(coded(
            INVALID_INPUT,
            anyhow!(
                "{place}: {counts} points: more than fit in a {}-bit count",
                usize::BITS
            ),
        ));
    };
    if points <= max_points {
        return Ok(());
    }
    let gb = g.estimated_bytes(map.n_conditions()) / 1e9;
    let workers = match par {
        Par::Seq => 1,
        Par::Threads(t) => t.get(),
    };
    let hours = seconds_per_point(map, g) * points as f64 / workers as f64 / 3600.0;
    Err(coded(
        INVALID_INPUT,
        anyhow!(
            "{place}: {counts} = {points} points, estimated {} GB of scan results and about {} h on {workers} thread(s); more than the {max_points} points allowed (--max-grid-points {points} runs it anyway)",
            figure(gb),
            figure(hours)
        ),
    ))
}

/// `x` with three significant digits, in scientific notation when large.
fn figure(x: f64) -> String {
    if x.abs() >= 1e5 {
        format!("{x:.2e}")
    } else {
        format!("{x:.3}")
    }
}

/// The mean time (s) of one point of `g`, from a 3-point-per-axis sample of its box.
fn seconds_per_point(map: &ModelHalfMap, g: &GridScan) -> f64 {
    let sample = GridScan {
        axes: g.axes.iter().map(|a| Axis { points: 3, ..*a }).collect(),
    };
    let started = Instant::now();
    match sample.run(map, Par::Seq, &|_| {}) {
        Ok(r) => started.elapsed().as_secs_f64() / r.points.len().max(1) as f64,
        Err(_) => f64::NAN,
    }
}

/// Creates `dir` (for `flag`) and checks that a file can be written in it.
pub fn writable_dir(flag: &str, dir: &Path) -> Result<()> {
    let fail = |e: anyhow::Error| coded(IO_ERROR, e.context(format!("{flag} {}", dir.display())));
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating {}", dir.display()))
        .map_err(fail)?;
    let probe = dir.join(format!(".gaitfind-probe-{}", std::process::id()));
    std::fs::write(&probe, b"probe")
        .with_context(|| format!("writing in {}", dir.display()))
        .map_err(fail)?;
    std::fs::remove_file(&probe)
        .with_context(|| format!("removing {}", probe.display()))
        .map_err(fail)
}

/// Checks that the file `path` (for `flag`) can be written, without truncating it: an
/// existing file is opened for appending, a new one created and removed again. `-` is
/// stdout.
pub fn writable_file(flag: &str, path: &Path) -> Result<()> {
    if path.as_os_str() == "-" {
        return Ok(());
    }
    let fail = |e: std::io::Error| {
        coded(
            IO_ERROR,
            anyhow!(e).context(format!("{flag} {}: cannot write", path.display())),
        )
    };
    let existed = path.exists();
    std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)
        .map_err(fail)?;
    if !existed {
        std::fs::remove_file(path).map_err(fail)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default grid of every search of every shipped model is within the default limit, so none needs `--max-grid-points`.
    #[test]
    fn every_shipped_default_grid_is_within_the_limit() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
        let mut checked = 0;
        for f in std::fs::read_dir(&dir).expect("models/") {
            let path = f.expect("entry").path();
            if path.extension().is_none_or(|e| e != "toml") {
                continue;
            }
            let l = crate::config::load(&path, &[]).expect("a shipped model loads");
            for (name, _) in &l.searches {
                let map = l
                    .half_map(&path, Some(name))
                    .expect("a shipped search compiles");
                let Ok(g) = gaitfind_search::default_grid(&map, None) else {
                    continue; // no ranges: the search runs from --start only
                };
                grid(&map, &g, name, MAX_GRID_POINTS, Par::Seq)
                    .unwrap_or_else(|e| panic!("{}: {name}: {e:#}", path.display()));
                checked += 1;
            }
        }
        assert!(checked > 10, "only {checked} searches");
    }
}
