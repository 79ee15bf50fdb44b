//! `gaitfind search`: scan, Newton, convergence test, reports.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use gaitfind_search::trajectory::gait_trajectory;
use gaitfind_search::{
    default_grid, search, GaitReport, GridKind, ModelHalfMap, Newton, NewtonStatus, Progress,
    SearchOptions, SearchReport, TIGHTEST_TOLERANCE,
};

use crate::args::{Format, SearchOpts};
use crate::config;
use crate::error::{coded, INTEGRATION_FAILED, INVALID_INPUT, NO_SOLUTION, SUCCESS};
use crate::output::csv::{write_scan, write_zeros};
use crate::output::family;
use crate::output::mcap::{write_mcap, McapInfo};
use crate::output::schema::{write_json, Counting, SearchOutput, SolutionOut};
use crate::output::svg::{gait_pictures, gait_title, scan_pictures};
use crate::output::table::write_table;

pub fn run(o: &SearchOpts) -> Result<u8> {
    let started = Instant::now();
    if !(0.0..=16.0).contains(&o.digits) {
        return Err(coded(
            INVALID_INPUT,
            anyhow!("--digits must be between 0 and 16, is {}", o.digits),
        ));
    }
    let (l, solutions) =
        config::load_with_solutions(&o.model, &o.set, o.from_solution.as_deref(), None)?;
    let mut map = l.half_map_with_ranges(&o.model, o.search.as_deref(), &o.range)?;
    if let Some(t) = o.tol {
        map = map.with_tolerance(crate::limits::tolerance("--tol", t)?);
    }
    if let Some(m) = o.method {
        map = map.with_method(m.into());
    }
    let (n, m, fam) = map.counting();
    crate::io::note!(
        "search `{}` of `{}`: {n} unknowns ({}), {m} conditions ({}) -> expect {}",
        map.name(),
        l.model.name(),
        map.unknown_names().join(", "),
        map.condition_texts().join(", "),
        family(fam)
    );
    let par = crate::limits::threads(o.threads)?;
    outputs(o)?;
    let opts = SearchOptions {
        newton: Newton::default(),
        par,
        target_digits: o.digits,
        ..SearchOptions::default()
    };
    let from_file = solutions.map(|s| s.starts(n)).transpose()?;
    let starts: Vec<Vec<f64>> = match &o.start {
        _ if from_file.is_some() => from_file.expect("invariant: checked"),
        Some(s) => {
            let x = config::parse_list("--start", s)?;
            if x.len() != n {
                return Err(coded(
                    INVALID_INPUT,
                    anyhow!(
                        "--start: {} values for {n} unknowns ({})",
                        x.len(),
                        map.unknown_names().join(", ")
                    ),
                ));
            }
            vec![x]
        }
        None => Vec::new(),
    };
    let points = match &o.grid {
        Some(g) => Some(
            g.split(',')
                .map(|t| {
                    t.trim()
                        .parse::<usize>()
                        .map_err(|_| coded(INVALID_INPUT, anyhow!("--grid: `{t}` is not a count")))
                })
                .collect::<Result<Vec<_>>>()?,
        ),
        None => None,
    };
    let grid = if starts.is_empty() {
        Some(
            default_grid(&map, points.as_deref())
                .map_err(|e| l.search_error(&o.model, map.name(), e))?,
        )
    } else {
        None
    };
    if let Some(g) = &grid {
        crate::limits::grid(&map, g, &grid_place(o, &map), o.max_grid_points, par)?;
        crate::io::note!(
            "scanning {} grid points ({}) at tol {:e}",
            g.len(),
            g.axes
                .iter()
                .map(|a| a.points.to_string())
                .collect::<Vec<_>>()
                .join(" x "),
            map.tolerance()
        );
    }
    let bar = crate::progress::bar(
        grid.as_ref().map_or(0, |g| g.len() as u64),
        o.quiet,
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
    let report = search(&map, grid.as_ref(), &starts, &opts, &progress)
        .map_err(|e| coded(INVALID_INPUT, e))?;
    let converged = report.newton.iter().filter(|r| r.converged()).count();
    // Starts the user gave deserve a reason when Newton fails from them.
    if !starts.is_empty() {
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
                nr.iterations, nr.residual_norm, nr.x
            );
        }
    }
    crate::io::note!(
        "{} Newton starts, {} converged, {} distinct solutions; {} grid points failed",
        report.starts.len(),
        converged,
        report.solutions.len(),
        report.failures()
    );
    report_digits(&report.solutions, &opts, map.tolerance());
    let grid_names: Vec<String> = match map.spec().grid.kind {
        GridKind::PhaseEnergy if grid.is_some() => vec!["phase".into(), "energy_ratio".into()],
        _ => map.unknown_names().to_vec(),
    };
    let out = SearchOutput {
        schema_version: 1,
        model: l.model.name().to_string(),
        model_file: o.model.display().to_string(),
        search: map.name().to_string(),
        unknowns: map.unknown_names().to_vec(),
        conditions: map.condition_texts(),
        counting: Counting {
            unknowns: n,
            conditions: m,
            family_dimension: fam,
        },
        parameters_set: l.sets.clone(),
        tolerance: map.tolerance(),
        digits_target: opts.target_digits,
        grid_points: grid
            .as_ref()
            .map(|g| g.axes.iter().map(|a| a.points).collect()),
        newton_starts: report.starts.len(),
        newton_converged: converged,
        solutions: report.solutions.iter().map(SolutionOut::from).collect(),
        failures: report.failures(),
        wall_seconds: started.elapsed().as_secs_f64(),
    };
    // The files first (a closed stdout must not cost them), but the results reach stdout
    // even when a file cannot be written.
    let files = write_files(o, &l, &map, &report, &out, &grid_names);
    let mut stdout = crate::io::stdout();
    match o.format {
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

/// Where the grid's point counts come from, for messages.
fn grid_place(o: &SearchOpts, map: &ModelHalfMap) -> String {
    if let Some(g) = &o.grid {
        format!("--grid {g}")
    } else if map.spec().grid.points.is_some() {
        format!("{}: search.{}.grid.points", o.model.display(), map.name())
    } else {
        format!(
            "{}: the default grid of search `{}`",
            o.model.display(),
            map.name()
        )
    }
}

/// Checks before the work that `-o`, `--svg` and `--mcap` can be written.
fn outputs(o: &SearchOpts) -> Result<()> {
    for (flag, dir) in [("-o", &o.out), ("--svg", &o.svg), ("--mcap", &o.mcap)] {
        if let Some(d) = dir {
            crate::limits::writable_dir(flag, d)?;
        }
    }
    Ok(())
}

/// `-o`, `--svg` and `--mcap`.
fn write_files(
    o: &SearchOpts,
    l: &config::Loaded,
    map: &ModelHalfMap,
    report: &SearchReport,
    out: &SearchOutput,
    grid_names: &[String],
) -> Result<()> {
    let m = map.counting().1;
    if let Some(dir) = &o.out {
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
    }
    if let Some(dir) = &o.svg {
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
    }
    if let Some(dir) = &o.mcap {
        write_gaits(dir, l, map, out)?;
    }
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
fn write_gaits(
    dir: &Path,
    l: &config::Loaded,
    map: &ModelHalfMap,
    out: &SearchOutput,
) -> Result<()> {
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
            model_text: &l.source,
            solution_json: Some(serde_json::to_string_pretty(s)?),
        };
        write_mcap(&dir.join(format!("gait_{i}.mcap")), &tr, &info)?;
        n += 1;
    }
    crate::io::note!("wrote {n} MCAP files to {}", dir.display());
    Ok(())
}
