//! `gaitfind search`: scan, Newton, convergence test, reports.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use anyhow::{anyhow, Context, Result};
use gaitfind_search::trajectory::gait_trajectory;
use gaitfind_search::{
    search, GaitReport, GridKind, ModelHalfMap, NewtonStatus, Progress, SearchOptions,
    SearchReport, TIGHTEST_TOLERANCE,
};

use crate::args::Format;
use crate::config::search::SearchConfig;
use crate::error::{coded, INTEGRATION_FAILED, INVALID_INPUT, NO_SOLUTION, SUCCESS};
use crate::output::csv::{write_scan, write_zeros};
use crate::output::mcap::{write_mcap, McapInfo};
use crate::output::schema::{write_json, Counting, SearchOutput, SolutionOut};
use crate::output::svg::{gait_pictures, gait_title, scan_pictures};
use crate::output::table::write_table;

pub fn run(c: &SearchConfig) -> Result<u8> {
    let map = &c.map;
    let bar = crate::progress::bar(
        c.grid.as_ref().map_or(0, |g| g.len() as u64),
        c.quiet,
        "scan",
        "points",
    );
    let progress = |p: Progress| {
        bar.set_length(p.total as u64);
        bar.set_position(p.done as u64);
        if p.done == p.total {
            bar.finish_and_clear();
        }
    };
    let report = search(map, c.grid.as_ref(), &c.starts, &c.options, &progress)
        .map_err(|e| coded(INVALID_INPUT, e))?;
    // Starts the user gave deserve a reason when Newton fails from them.
    if !c.starts.is_empty() {
        newton_failures(&report);
    }
    let out = output(c, &report);
    crate::io::note!(
        "{} Newton starts, {} converged, {} distinct solutions; {} grid points failed",
        report.starts.len(),
        out.newton_converged,
        report.solutions.len(),
        report.failures()
    );
    report_digits(&report.solutions, &c.options, map.tolerance());
    // The files first (a closed stdout must not cost them), but the results reach stdout
    // even when a file cannot be written.
    let files = write_files(c, &report, &out);
    let mut stdout = crate::io::stdout();
    match c.format {
        Format::Json => {
            serde_json::to_writer_pretty(&mut stdout, &out)?;
            writeln!(stdout)?;
        }
        Format::Table => write_table(&mut stdout, map.unknown_names(), &out.solutions)?,
    }
    stdout.flush()?;
    files?;
    Ok(if out.solutions.is_empty() {
        NO_SOLUTION
    } else {
        SUCCESS
    })
}

/// On stderr: why Newton did not converge from each start that failed.
fn newton_failures(report: &SearchReport) {
    for (x0, nr) in report.starts.iter().zip(&report.newton) {
        if nr.converged() {
            continue;
        }
        let why = match &nr.status {
            NewtonStatus::MaxIterations => "the iteration limit was reached".to_string(),
            NewtonStatus::Stalled => {
                "no damped step reduced |r| (not near a root, or the map is discontinuous there)"
                    .to_string()
            }
            NewtonStatus::SingularJacobian => "the Jacobian is singular".to_string(),
            NewtonStatus::PointFailed(e) => format!("the half-map failed: {e}"),
            s => format!("{s:?}"),
        };
        crate::io::note!(
            "Newton from {x0:?} did not converge: {why}; after {} iterations |r| = {:.2e} at {:?}",
            nr.iterations,
            nr.residual_norm,
            nr.x
        );
    }
}

/// The results as written (`--format json`, `solutions.json`).
fn output(c: &SearchConfig, report: &SearchReport) -> SearchOutput {
    let map = &c.map;
    let (n, m, fam) = map.counting();
    SearchOutput {
        schema_version: 1,
        model: c.loaded.model.name().to_string(),
        model_file: c.model_file.display().to_string(),
        search: map.name().to_string(),
        unknowns: map.unknown_names().to_vec(),
        conditions: map.condition_texts(),
        counting: Counting {
            unknowns: n,
            conditions: m,
            family_dimension: fam,
        },
        parameters_set: c.loaded.sets.clone(),
        tolerance: map.tolerance(),
        digits_target: c.options.target_digits,
        grid_points: c
            .grid
            .as_ref()
            .map(|g| g.axes.iter().map(|a| a.points).collect()),
        newton_starts: report.starts.len(),
        newton_converged: report.newton.iter().filter(|r| r.converged()).count(),
        solutions: report.solutions.iter().map(SolutionOut::from).collect(),
        failures: report.failures(),
        wall_seconds: c.started.elapsed().as_secs_f64(),
    }
}

/// The names of the grid's coordinates (for the scan's CSV and pictures).
fn grid_names(c: &SearchConfig) -> Vec<String> {
    match c.map.spec().grid.kind {
        GridKind::PhaseEnergy if c.grid.is_some() => vec!["phase".into(), "energy_ratio".into()],
        _ => c.map.unknown_names().to_vec(),
    }
}

/// `-o`, `--svg` and `--mcap`.
fn write_files(c: &SearchConfig, report: &SearchReport, out: &SearchOutput) -> Result<()> {
    let map = &c.map;
    let grid_names = &grid_names(c);
    if let Some(dir) = &c.out {
        write_results(dir, map, report, out, grid_names)?;
    }
    if let Some(dir) = &c.svg {
        write_pictures(dir, map, report, out, grid_names)?;
    }
    if let Some(dir) = &c.mcap {
        write_gaits(dir, &c.loaded.source, map, out)?;
    }
    Ok(())
}

/// `-o DIR`: scan.csv, zeros_r{i}.csv (2-D grids) and solutions.json.
fn write_results(
    dir: &Path,
    map: &ModelHalfMap,
    report: &SearchReport,
    out: &SearchOutput,
    grid_names: &[String],
) -> Result<()> {
    let m = map.counting().1;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let create = |name: &str| -> Result<BufWriter<File>> {
        let p = dir.join(name);
        Ok(BufWriter::new(
            File::create(&p).with_context(|| format!("creating {}", p.display()))?,
        ))
    };
    if let Some(scan) = &report.scan {
        let mut w = create("scan.csv")?;
        write_scan(&mut w, grid_names, map.unknown_names(), m, scan)?;
        w.flush()?;
        if scan.axes.len() == 2 {
            for c in 0..m {
                let mut w = create(&format!("zeros_r{c}.csv"))?;
                write_zeros(&mut w, grid_names, m, &scan.zero_set(c, 0.1))?;
                w.flush()?;
            }
        }
    }
    write_json(&dir.join("solutions.json"), out)?;
    crate::io::note!("wrote {}", dir.display());
    Ok(())
}

/// `--svg DIR`: the scan's pictures and every converged gait's.
fn write_pictures(
    dir: &Path,
    map: &ModelHalfMap,
    report: &SearchReport,
    out: &SearchOutput,
    grid_names: &[String],
) -> Result<()> {
    let mut written = Vec::new();
    if let Some(scan) = &report.scan {
        let xs: Vec<Vec<f64>> = out
            .solutions
            .iter()
            .filter(|s| s.converged)
            .map(|s| s.x.clone())
            .collect();
        written.extend(scan_pictures(map, scan, grid_names, &xs, dir)?);
    }
    for (i, s) in out
        .solutions
        .iter()
        .enumerate()
        .filter(|(_, s)| s.converged)
    {
        let title = gait_title(
            &out.model,
            &out.search,
            i,
            Some(s.half_period),
            s.energy_ratio,
        );
        written.extend(gait_pictures(map, &s.x, dir, &format!("gait_{i}"), &title)?);
    }
    crate::io::note!("wrote {} pictures into {}", written.len(), dir.display());
    Ok(())
}

/// On stderr: the solutions the convergence test re-solved at a tighter tolerance, those
/// that still have fewer digits than asked for, and the trivial ones.
fn report_digits(solutions: &[GaitReport], opts: &SearchOptions, tol: f64) {
    for (i, s) in solutions.iter().enumerate() {
        if s.solve_tolerance < tol {
            crate::io::note!(
                "solution {i}: fewer than {} digits at tol {tol:e}; re-solved at tol {:.1e} ({:.1} digits)",
                opts.target_digits, s.solve_tolerance, s.digits
            );
        }
        if s.digits < opts.target_digits {
            crate::io::note!(
                "solution {i}: only {:.1} digits (asked for {}), the most any tolerance down to {:e} gave",
                s.digits, opts.target_digits, TIGHTEST_TOLERANCE
            );
        }
        if s.trivial {
            crate::io::note!("solution {i} is trivial: the model stays at rest (listed last)");
        }
    }
}

/// `--mcap DIR`: `gait_<i>.mcap` for every converged solution `i`.
///
/// Sampled every `min(T/100, 5 ms)`: 100 frames a half cycle keep a fast gait smooth, and
/// 5 ms (200 frames/s) keeps a slow one smooth at real-time playback.
fn write_gaits(dir: &Path, model_text: &str, map: &ModelHalfMap, out: &SearchOutput) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut n = 0;
    for (i, s) in out
        .solutions
        .iter()
        .enumerate()
        .filter(|(_, s)| s.converged)
    {
        let dt = (s.half_period / 100.0).min(0.005);
        let tr = gait_trajectory(map, &s.x, dt).map_err(|e| {
            coded(
                INTEGRATION_FAILED,
                anyhow!("solution {i}: the gait cycle: {e}"),
            )
        })?;
        let info = McapInfo {
            kind: "gait_cycle",
            search: Some(map.name()),
            unknowns: map.unknown_names(),
            x: &s.x,
            parameters_set: &out.parameters_set,
            model_text,
            solution_json: Some(serde_json::to_string_pretty(s)?),
        };
        write_mcap(&dir.join(format!("gait_{i}.mcap")), &tr, &info)?;
        n += 1;
    }
    crate::io::note!("wrote {n} MCAP files to {}", dir.display());
    Ok(())
}
