//! `gaitfind search`: scan, Newton, convergence test, reports.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use gaitfind_search::trajectory::gait_trajectory;
use gaitfind_search::{
    cell_starts, distinct_solves, finish_search, search_with, solve_cells, solve_more_starts,
    solve_starts, CountingMap, GaitReport, GridScan, HalfMap, ModelHalfMap, NewtonStatus, Progress,
    ScanReport, SearchOptions, SearchReport, SearchTimings, StartsFromReport, TIGHTEST_TOLERANCE,
};

use crate::args::Format;
use crate::checkpoint::{self, manifest::Manifest};
use crate::config::search::SearchConfig;
use crate::error::{coded, INTEGRATION_FAILED, INVALID_INPUT, NO_SOLUTION, SUCCESS};
use crate::output::csv::{write_scan, write_zeros};
use crate::output::mcap::{write_mcap, McapInfo};
use crate::output::schema::{
    write_json, Counting, ScanOut, SearchOutput, SolutionOut, StartsFromOut, TimingsOut,
};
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
    if let (Some(grid), Some(dir)) = (&c.grid, &c.out) {
        // A refined scan runs in memory (its points depend on the levels above them);
        // only the uniform scan is checkpointed.
        if !(c.options.refine && grid.refinable()) {
            return checkpointed(c, grid, dir, &progress);
        }
    }
    if let Some(dir) = &c.out {
        checkpoint::clear_results(dir)?;
    }
    let from = starts_from(c)?;
    let more = from.as_ref().map_or(&[][..], |f| &f.starts[..]);
    let mut report = search_with(map, c.grid.as_ref(), &c.starts, more, &c.options, &progress)
        .map_err(|e| coded(INVALID_INPUT, e))?;
    report.starts_from = from;
    present(c, &report, None)
}

/// The Newton starts of the search's `starts_from`, solved from the other searches (said
/// on stderr), or `None` without them.
pub(crate) fn starts_from(c: &SearchConfig) -> Result<Option<StartsFromReport>> {
    let Some((sources, reverse)) = &c.starts_from else {
        return Ok(None);
    };
    let rep =
        gaitfind_search::starts_from(&c.map, sources, *reverse, &c.options.newton, c.options.par)
            .map_err(|e| coded(INVALID_INPUT, e))?;
    let each: Vec<String> = rep
        .sources
        .iter()
        .map(|s| format!("{} {} of {} points", s.name, s.solutions, s.points))
        .collect();
    crate::io::note!(
        "starts_from: {} solutions ({}) give {} distinct Newton starts{} in {:.1} s",
        rep.sources.iter().map(|s| s.solutions).sum::<usize>(),
        each.join(", "),
        rep.starts.len(),
        if rep.outside_range > 0 {
            format!(" ({} outside the ranges left out)", rep.outside_range)
        } else {
            String::new()
        },
        rep.seconds
    );
    Ok(Some(rep))
}

/// Solves the starts of `from` on `counted` and appends them and their solves.
pub(crate) fn solve_starts_from(
    c: &SearchConfig,
    counted: &CountingMap<'_, ModelHalfMap>,
    from: Option<&StartsFromReport>,
    starts: &mut Vec<Vec<f64>>,
    newton: &mut Vec<gaitfind_search::NewtonReport>,
) -> Result<()> {
    if let Some(f) = from {
        let solved = solve_more_starts(&c.map, counted, &f.starts, newton, &c.options)
            .map_err(|e| coded(INVALID_INPUT, e))?;
        newton.extend(solved);
        starts.extend_from_slice(&f.starts);
    }
    Ok(())
}

/// A scan with `-o DIR`: in checkpointed chunks (resumable), then, for a whole grid, the
/// rest of the search as without `-o`; for a shard, its own cells' Newton solves.
fn checkpointed(
    c: &SearchConfig,
    grid: &GridScan,
    dir: &Path,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<u8> {
    let map = &c.map;
    let range = match c.shard {
        Some(s) => grid.part(s.index - 1, s.count),
        None => 0..grid.len(),
    };
    let started = Instant::now();
    let mut manifest = Manifest::new(c, range.clone());
    let mut timings = SearchTimings::default();
    let scanned = checkpoint::scan::scan(c, dir, range.clone(), &mut manifest, progress)?;
    timings.scan_seconds = started.elapsed().as_secs_f64();
    timings.scan_maps = manifest.timing.maps_computed;
    // Solving the other searches is timed on its own (`starts_from.seconds`), as without -o.
    let from = starts_from(c)?;
    let t_newton = Instant::now();
    let cells = grid.seed_cells(&scanned);
    let seeds = cell_starts(map, &cells);
    let counted = CountingMap::new(map);
    let solve = |xs: &[Vec<f64>]| {
        solve_starts(&counted, xs, &c.options.newton, c.options.par)
            .map_err(|e| coded(INVALID_INPUT, e))
    };
    if let Some(s) = c.shard {
        // A shard solves all its cells: which of them a whole scan solves depends on the
        // cells of the other shards, and the merge picks those.
        let (bases, starts): (Vec<usize>, Vec<Vec<f64>>) = seeds.into_iter().unzip();
        let newton = solve(&starts)?;
        let converged = newton.iter().filter(|r| r.converged()).count();
        manifest.counts.sign_change_cells = Some(cells.len());
        manifest.counts.newton_starts = Some(starts.len());
        manifest.counts.newton_converged = Some(converged);
        let distinct = distinct_solves(map, &newton, c.options.dedup_tol).len();
        let solves: Vec<_> = bases
            .iter()
            .zip(&starts)
            .zip(&newton)
            .map(|((b, x), nr)| (*b, &x[..], nr))
            .collect();
        checkpoint::write_starts(dir, &solves)?;
        manifest.counts.solutions = Some(distinct);
        manifest.status = "complete".into();
        manifest.timing.wall_seconds = c.started.elapsed().as_secs_f64();
        manifest.write(dir)?;
        crate::io::note!(
            "shard {s}: points {}..{} of {} ({} failed; {:.3e} s per point on {} threads), {} \
             sign-change cells, {converged} of {} Newton starts converged, {distinct} distinct; \
             wrote {}",
            range.start,
            range.end,
            grid.len(),
            manifest.counts.failed_points,
            manifest.timing.seconds_per_point.unwrap_or(f64::NAN),
            manifest.timing.threads,
            cells.len(),
            starts.len(),
            dir.display()
        );
        return Ok(SUCCESS);
    }
    let (mut starts, mut newton) = solve_cells(
        map,
        grid,
        &seeds,
        c.options.par,
        c.options.join_tol(),
        || Box::new(counted.workspace()),
        |q, ws, known| {
            let width = q.width();
            let mut starts = q.map(|i| (i, &seeds[i].1[..]));
            Ok::<_, anyhow::Error>(c.options.newton.solve_many_joining(
                &counted,
                &mut starts,
                width,
                ws,
                known,
            ))
        },
    )
    .map_err(|e| coded(INVALID_INPUT, e))?;
    solve_starts_from(c, &counted, from.as_ref(), &mut starts, &mut newton)?;
    manifest.counts.sign_change_cells = Some(cells.len());
    manifest.counts.newton_starts = Some(starts.len());
    manifest.counts.newton_converged = Some(newton.iter().filter(|r| r.converged()).count());
    timings.newton_maps = counted.maps();
    timings.newton_jacobians = counted.jacobians();
    timings.newton_seconds = t_newton.elapsed().as_secs_f64();
    let scan = ScanReport {
        axes: grid.axes.clone(),
        points: scanned,
        refinement: None,
    };
    let mut report = finish_search(map, Some(scan), starts, newton, &c.options, timings)
        .map_err(|e| coded(INVALID_INPUT, e))?;
    report.timings.total_seconds = started.elapsed().as_secs_f64();
    report.starts_from = from;
    manifest.counts.solutions = Some(report.solutions.len());
    manifest.status = "complete".into();
    present(c, &report, Some(manifest))
}

/// What follows the search: the notes on stderr, the files, the results on stdout, and
/// (after the files) the run's manifest.
pub(crate) fn present(
    c: &SearchConfig,
    report: &SearchReport,
    manifest: Option<Manifest>,
) -> Result<u8> {
    let map = &c.map;
    // Starts the user gave deserve a reason when Newton fails from them.
    if !c.starts.is_empty() {
        newton_failures(report);
    }
    let out = output(c, report);
    if let Some(s) = out.scan.as_ref().filter(|s| !s.levels.is_empty()) {
        let skipped: usize = s.levels.iter().map(|l| l.skipped).sum();
        let skipped = match skipped {
            0 => String::new(),
            n => format!(" ({n} more left out: all their cells had a failed corner)"),
        };
        crate::io::note!(
            "refined scan: {} of {} grid points evaluated ({:.1}%){skipped} in {} levels, {} sign-change cells",
            s.points_evaluated,
            s.grid_points_total,
            100.0 * s.points_evaluated as f64 / s.grid_points_total.max(1) as f64,
            s.levels.len(),
            s.sign_change_cells
        );
    }
    let joined = match out.newton_joined {
        0 => String::new(),
        n => format!(" ({n} of them ended at a solution found before)"),
    };
    let kinds = match out.failure_kinds.len() {
        0 => String::new(),
        _ => {
            let each: Vec<String> = out
                .failure_kinds
                .iter()
                .map(|(k, n)| format!("{n} {k}"))
                .collect();
            format!(" ({})", each.join(", "))
        }
    };
    crate::io::note!(
        "{} Newton starts, {} converged{joined}, {} distinct solutions; {} grid points failed{kinds}",
        report.starts.len(),
        out.newton_converged,
        report.solutions.len(),
        report.failures()
    );
    report_digits(&report.solutions, &c.options, map.tolerance());
    // The files first (a closed stdout must not cost them), but the results reach stdout
    // even when a file cannot be written.
    let files = write_files(c, report, &out).and_then(|()| match (manifest, &c.out) {
        (Some(mut m), Some(dir)) => {
            m.timing.wall_seconds = c.started.elapsed().as_secs_f64();
            m.write(dir)
        }
        _ => Ok(()),
    });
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
        method: format!("{:?}", map.method()).to_lowercase(),
        digits_target: c.options.target_digits,
        grid_points: c
            .grid
            .as_ref()
            .map(|g| g.axes.iter().map(|a| a.points).collect()),
        newton_starts: report.starts.len(),
        newton_converged: report.newton.iter().filter(|r| r.converged()).count(),
        newton_joined: report
            .newton
            .iter()
            .filter(|r| r.status == NewtonStatus::Joined)
            .count(),
        solutions: report.solutions.iter().map(SolutionOut::from).collect(),
        failures: report.failures(),
        failure_kinds: report
            .failure_kinds()
            .into_iter()
            .map(|(k, n)| (k.to_string(), n))
            .collect(),
        wall_seconds: c.started.elapsed().as_secs_f64(),
        timings: TimingsOut::new(&report.timings, &c.map),
        scan: report
            .scan
            .as_ref()
            .zip(c.grid.as_ref())
            .map(|(s, g)| ScanOut::new(s, g.len())),
        starts_from: report.starts_from.as_ref().map(|f| {
            StartsFromOut::new(
                f,
                report.found_only_by_starts_from(map, c.options.dedup_tol),
            )
        }),
    }
}

/// `-o`, `--svg` and `--mcap`.
fn write_files(c: &SearchConfig, report: &SearchReport, out: &SearchOutput) -> Result<()> {
    let map = &c.map;
    let grid_names = &c.grid_names();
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
    let create = |name: &str, write: &dyn Fn(&mut BufWriter<File>) -> std::io::Result<()>| {
        let p = dir.join(name);
        crate::io::write_atomic(&p, |w| {
            write(w).with_context(|| format!("writing {}", p.display()))
        })
    };
    if let Some(scan) = &report.scan {
        create("scan.csv", &|w| {
            write_scan(w, grid_names, map.unknown_names(), m, scan)
        })?;
        if scan.axes.len() == 2 {
            for c in 0..m {
                create(&format!("zeros_r{c}.csv"), &|w| {
                    write_zeros(w, grid_names, m, &scan.zero_set(c, 0.1))
                })?;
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
    crate::output::svg::ensure_dir(dir)?;
    checkpoint::clear_pictures(dir)?;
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
    checkpoint::clear_gaits(dir)?;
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
