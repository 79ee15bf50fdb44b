//! `gaitfind search`: scan, Newton, convergence test, reports.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::num::NonZeroUsize;
use std::path::Path;
use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use gaitfind_search::trajectory::gait_trajectory;
use gaitfind_search::{
    default_grid, search, GridKind, ModelHalfMap, Newton, NewtonStatus, Par, Progress,
    SearchOptions, Travel,
};

use crate::args::{Format, SearchOpts};
use crate::commands::check::family;
use crate::commands::render::{gait_pictures, gait_title, scan_pictures};
use crate::config;
use crate::error::{coded, INTEGRATION_FAILED, INVALID_INPUT, NO_SOLUTION, SUCCESS};
use crate::output::csv::{write_scan, write_zeros};
use crate::output::mcap::{write_mcap, McapInfo};
use crate::output::schema::{
    ContactOut, Counting, LiftOffOut, SearchOutput, SolutionOut, TouchdownOut,
};

pub fn run(o: &SearchOpts) -> Result<u8> {
    let started = Instant::now();
    let l = config::load(&o.model, &o.set)?;
    let mut map = l.half_map(&o.model, o.search.as_deref())?;
    if let Some(t) = o.tol {
        if !(t > 0.0 && t < 1.0) {
            return Err(coded(INVALID_INPUT, anyhow!("--tol must be in (0, 1)")));
        }
        map = map.with_tolerance(t);
    }
    if let Some(m) = o.method {
        map = map.with_method(m.into());
    }
    let (n, m, fam) = map.counting();
    eprintln!(
        "search `{}` of `{}`: {n} unknowns ({}), {m} conditions ({}) -> expect {}",
        map.name(),
        l.model.name(),
        map.unknown_names().join(", "),
        map.condition_texts().join(", "),
        family(fam)
    );
    let par = match o.threads {
        Some(0) => {
            return Err(coded(
                INVALID_INPUT,
                anyhow!("--threads must be at least 1"),
            ))
        }
        Some(1) => Par::Seq,
        Some(t) => Par::Threads(NonZeroUsize::new(t).expect("invariant: t > 1")),
        None => Par::all(),
    };
    let opts = SearchOptions {
        newton: Newton::default(),
        par,
        ..SearchOptions::default()
    };
    let from_file: Option<Vec<Vec<f64>>> = match &o.from_solution {
        None => None,
        Some(f) => {
            let text =
                std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
            let v: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| coded(INVALID_INPUT, anyhow!("{}: {e}", f.display())))?;
            let xs: Option<Vec<Vec<f64>>> = v["solutions"].as_array().map(|a| {
                a.iter()
                    .filter_map(|s| {
                        s["x"]
                            .as_array()
                            .map(|x| x.iter().filter_map(|e| e.as_f64()).collect())
                    })
                    .collect()
            });
            match xs {
                Some(xs) if !xs.is_empty() && xs.iter().all(|x: &Vec<f64>| x.len() == n) => {
                    Some(xs)
                }
                _ => {
                    return Err(coded(
                        INVALID_INPUT,
                        anyhow!(
                            "{}: expected \"solutions\": [{{\"x\": [{n} numbers]}}, …]",
                            f.display()
                        ),
                    ))
                }
            }
        }
    };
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
        eprintln!(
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
            eprintln!(
                "Newton from {x0:?} did not converge: {why}; after {} iterations |r| = {:.2e} at {:?}",
                nr.iterations, nr.residual_norm, nr.x
            );
        }
    }
    eprintln!(
        "{} Newton starts, {} converged, {} distinct solutions; {} grid points failed",
        report.starts.len(),
        converged,
        report.solutions.len(),
        report.failures()
    );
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
        parameters_set: config::parse_sets(&o.set)?,
        tolerance: map.tolerance(),
        grid_points: grid
            .as_ref()
            .map(|g| g.axes.iter().map(|a| a.points).collect()),
        newton_starts: report.starts.len(),
        newton_converged: converged,
        solutions: report
            .solutions
            .iter()
            .map(|s| SolutionOut {
                x: s.x.clone(),
                residual: s.residual.clone(),
                residual_norm: s.residual_norm,
                converged: s.converged,
                iterations: s.iterations,
                digits: s.digits,
                half_period: s.half_period,
                energy: s.energy,
                energy_ratio: s.energy_ratio,
                spacing: s.spacing,
                travel: s.travel.map(|t| match t {
                    Travel::Forward => "forward".into(),
                    Travel::Backward => "backward".into(),
                    Travel::Returns => "returns".into(),
                }),
                reversals: s.reversals.clone(),
                watch: s.watch.clone(),
                at_start: s.at_start.clone(),
                touchdown: s.touchdown.as_ref().map(|t| TouchdownOut {
                    t: t.t,
                    height: t.height,
                    velocity: t.velocity,
                    acceleration: t.acceleration,
                    jerk: t.jerk,
                }),
                contact: s.contact.as_ref().map(|c| ContactOut {
                    min_normal_force: c.min_normal_force.map(|f| f.0),
                    min_normal_force_t: c.min_normal_force.map(|f| f.1),
                    lowest_point: c.lowest_point.as_ref().map(|l| l.0.clone()),
                    lowest_height: c.lowest_point.as_ref().map(|l| l.1),
                    lowest_t: c.lowest_point.as_ref().map(|l| l.2),
                    samples: c.samples,
                }),
                lift_offs: s
                    .lift_offs
                    .iter()
                    .map(|l| LiftOffOut {
                        t: l.t,
                        phase: l.phase,
                        point: l.point.clone(),
                        acceleration_away: l.acceleration_away,
                        jerk_away: l.jerk_away,
                    })
                    .collect(),
                start_state: s.start_state.clone(),
                end_state: s.end_state.clone(),
            })
            .collect(),
        failures: report.failures(),
        wall_seconds: started.elapsed().as_secs_f64(),
    };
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
            write_scan(&mut w, &grid_names, map.unknown_names(), m, scan)?;
            w.flush()?;
            if scan.axes.len() == 2 {
                for c in 0..m {
                    let mut w = create(&format!("zeros_r{c}.csv"))?;
                    write_zeros(&mut w, &grid_names, m, &scan.zero_set(c, 0.1))?;
                    w.flush()?;
                }
            }
        }
        let mut w = create("solutions.json")?;
        serde_json::to_writer_pretty(&mut w, &out)?;
        writeln!(w)?;
        w.flush()?;
        eprintln!("wrote {}", dir.display());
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
            written.extend(scan_pictures(&map, scan, &grid_names, &xs, dir)?);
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
            written.extend(gait_pictures(
                &map,
                &s.x,
                dir,
                &format!("gait_{i}"),
                &title,
            )?);
        }
        eprintln!("wrote {} pictures into {}", written.len(), dir.display());
    }
    if let Some(dir) = &o.mcap {
        write_gaits(dir, &l, &map, &out)?;
    }
    let mut stdout = std::io::stdout().lock();
    match o.format {
        Format::Json => {
            serde_json::to_writer_pretty(&mut stdout, &out)?;
            writeln!(stdout)?;
        }
        Format::Table => {
            let names = map.unknown_names();
            let mut h: Vec<String> = vec!["#".into()];
            h.extend(names.iter().map(|s| format!("{s:>20}")));
            h.extend([
                "|r|".into(),
                "digits".into(),
                "T/2 (s)".into(),
                "E/E_ref".into(),
                "spacing".into(),
                "travel".into(),
                "reversals".into(),
            ]);
            writeln!(stdout, "{}", h.join("  "))?;
            for (i, s) in out.solutions.iter().enumerate() {
                let mut row = vec![format!("{i}")];
                row.extend(s.x.iter().map(|v| format!("{v:>20.15}")));
                row.push(format!("{:.1e}", s.residual_norm));
                row.push(format!("{:.1}", s.digits));
                row.push(format!("{:.6}", s.half_period));
                row.push(s.energy_ratio.map_or("-".into(), |e| format!("{e:.4}")));
                row.push(s.spacing.map_or("-".into(), |d| format!("{d:.4}")));
                row.push(s.travel.clone().unwrap_or_else(|| "-".into()));
                row.push(format!("{:?}", s.reversals));
                writeln!(stdout, "{}", row.join("  "))?;
                for (e, lo, hi) in &s.watch {
                    writeln!(
                        stdout,
                        "      {e}: min {lo:.6e}, max {hi:.6e} over the first phase"
                    )?;
                }
                for (e, v) in &s.at_start {
                    writeln!(stdout, "      {e} at the start: {v:.6e}")?;
                }
                for l in &s.lift_offs {
                    // At a lift-off by zero normal force the acceleration vanishes and the
                    // jerk decides.
                    let (value, unit) = if l.acceleration_away.abs() > 1e-9 {
                        (l.acceleration_away, "acceleration (m/s^2)")
                    } else {
                        (l.jerk_away, "acceleration 0, jerk (m/s^3)")
                    };
                    let verdict = if value > 0.0 {
                        "away from the support"
                    } else {
                        "INTO the support: the contact would have to pull"
                    };
                    writeln!(
                        stdout,
                        "      lift-off of {} at t = {:.6} s (phase {}): {unit} {value:+.4e} {verdict}",
                        l.point, l.t, l.phase
                    )?;
                }
                if let Some(c) = &s.contact {
                    if let (Some(f), Some(t)) = (c.min_normal_force, c.min_normal_force_t) {
                        let pull = if f < 0.0 {
                            " (the foot must pull on the floor)"
                        } else {
                            ""
                        };
                        writeln!(
                            stdout,
                            "      stance normal force: min {f:.4e} N at t = {t:.4} s{pull}"
                        )?;
                    }
                    if let (Some(p), Some(h), Some(t)) =
                        (&c.lowest_point, c.lowest_height, c.lowest_t)
                    {
                        let dip = if h < 0.0 { " (below the ground)" } else { "" };
                        writeln!(
                            stdout,
                            "      lowest point: {p} at {h:.4e} m, t = {t:.4} s{dip}"
                        )?;
                    }
                }
                if let Some(t) = &s.touchdown {
                    writeln!(
                        stdout,
                        "      touchdown at t = {:.6} s: height {:.2e} m, velocity ({:.2e}, {:.2e}) m/s, vertical acceleration {:.3e} m/s^2, vertical jerk {:.3e} m/s^3",
                        t.t, t.height, t.velocity[0], t.velocity[1], t.acceleration[1], t.jerk[1]
                    )?;
                }
            }
        }
    }
    Ok(if out.solutions.is_empty() {
        NO_SOLUTION
    } else {
        SUCCESS
    })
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
    eprintln!("wrote {n} MCAP files to {}", dir.display());
    Ok(())
}
