//! `gaitfind merge`: the shards of a scan joined into the results of the whole scan.
//!
//! The merge checks that the shards' manifests agree and that they cover the grid once,
//! joins their points, and picks the Newton solves of the sign-change cells as an
//! unsharded search does ([`solve_cells`]: the clusters of the whole grid's cells): a cell
//! within one shard has its solve in that shard's `starts.txt`, a cell that straddles two
//! shards (which no shard could see) is solved here. The solves, in the order of the
//! cells, go to the same de-duplication and reports as an unsharded search, in the same
//! rounds. A shard solves its cells to their own ends; where the unsharded search's solve
//! joins a root of an earlier round ([`Newton::solve_joining`](gaitfind_search::Newton::solve_joining)),
//! the shard's ends within the tolerance of it, and the merge reports it joined. So the
//! result is the unsharded one bit for bit, unless a solve passes within the
//! de-duplication tolerance of a known root and then converges elsewhere (which a root
//! with a regular Jacobian does not allow).

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{anyhow, Result};
use gaitfind_search::{
    cell_starts, clusters::one_by_one, finish_search, solve_cells, CountingMap, HalfMap,
    HalfMapWorkspace, NewtonReport, ScanReport, SearchTimings,
};
use serde_json::Value;

use crate::args::{MergeOpts, MethodArg, ScanArg, SearchOpts};
use crate::checkpoint::manifest::{first_difference, Manifest, IDENTITY};
use crate::checkpoint::{chunks, read_starts, POINTS};
use crate::config::search::SearchConfig;
use crate::error::{coded, INVALID_INPUT};

fn refuse(m: String) -> anyhow::Error {
    coded(INVALID_INPUT, anyhow!(m))
}

/// One shard: its directory and manifest.
struct Part {
    dir: PathBuf,
    manifest: Manifest,
    value: Value,
}

/// The shards in index order, checked to agree and to cover the grid once.
fn parts(dirs: &[PathBuf]) -> Result<Vec<Part>> {
    let mut parts = Vec::new();
    for d in dirs {
        let (manifest, value) = Manifest::read(d)?;
        let Some(s) = manifest.shard else {
            return Err(refuse(format!(
                "{}: not a shard (written by `search -o` without --shard)",
                d.display()
            )));
        };
        if manifest.status != "complete" {
            return Err(refuse(format!(
                "{}: shard {}/{} is not complete (status `{}`): run its search again with \
                 --resume",
                d.display(),
                s.index,
                s.count,
                manifest.status
            )));
        }
        parts.push(Part {
            dir: d.clone(),
            manifest,
            value,
        });
    }
    let first = &parts[0];
    let count = first.manifest.shard.map_or(1, |s| s.count);
    for p in &parts[1..] {
        if let Some((k, a, b)) = first_difference(&first.value, &p.value, &IDENTITY) {
            return Err(refuse(format!(
                "{} is not a shard of the same scan as {}: its {k} is {b}, not {a}",
                p.dir.display(),
                first.dir.display()
            )));
        }
        let s = p.manifest.shard.expect("checked above");
        if s.count != count {
            return Err(refuse(format!(
                "{} is shard {}/{}, but {} is one of {count} shards",
                p.dir.display(),
                s.index,
                s.count,
                first.dir.display()
            )));
        }
    }
    let mut by_index: Vec<Option<Part>> = (0..count).map(|_| None).collect();
    for p in parts {
        let i = p.manifest.shard.expect("checked above").index - 1;
        if let Some(q) = &by_index[i] {
            return Err(refuse(format!(
                "shard {}/{count} is given twice: {} and {}",
                i + 1,
                q.dir.display(),
                p.dir.display()
            )));
        }
        by_index[i] = Some(p);
    }
    let missing: Vec<String> = (0..count)
        .filter(|i| by_index[*i].is_none())
        .map(|i| format!("{}/{count}", i + 1))
        .collect();
    if !missing.is_empty() {
        return Err(refuse(format!(
            "shard {} missing: the {} directories given hold only {} of the {count} shards",
            missing.join(", "),
            dirs.len(),
            count - missing.len()
        )));
    }
    Ok(by_index.into_iter().flatten().collect())
}

/// The search the shards ran, rebuilt from their arguments, with the merge's outputs.
fn config(o: &MergeOpts, m: &Manifest) -> Result<SearchConfig> {
    let a = &m.arguments;
    let bad = |what: &str, v: &str| refuse(format!("the shards' manifest: bad {what} `{v}`"));
    let tol = match &a.tol {
        Some(t) => Some(t.parse::<f64>().map_err(|_| bad("tol", t))?),
        None => None,
    };
    let max_step = match &a.max_step {
        Some(t) => Some(t.parse::<f64>().map_err(|_| bad("max_step", t))?),
        None => None,
    };
    let method = match &a.method {
        Some(t) => {
            Some(<MethodArg as clap::ValueEnum>::from_str(t, true).map_err(|_| bad("method", t))?)
        }
        None => None,
    };
    let svg = o.svg.as_ref().map(|d| {
        if d.as_os_str().is_empty() {
            o.out.clone()
        } else {
            d.clone()
        }
    });
    let opts = SearchOpts {
        model: o
            .model
            .clone()
            .unwrap_or_else(|| PathBuf::from(&m.model_file)),
        search: a.search.clone(),
        set: a.set.clone(),
        grid: a.grid.clone(),
        range: a.range.clone(),
        start: None,
        from_solution: None,
        threads: o.threads,
        max_grid_points: usize::MAX,
        tol,
        digits: a
            .digits
            .parse::<f64>()
            .map_err(|_| bad("digits", &a.digits))?,
        method,
        format: o.format,
        out: Some(o.out.clone()),
        svg,
        mcap: None,
        quiet: o.quiet,
        shard: None,
        no_shard: true,
        resume: false,
        chunk_seconds: 10.0,
        // Shards are scanned whole (a refined scan is not sharded).
        scan: ScanArg::Uniform,
        no_starts_from: false,
        no_join: false,
        max_step,
    };
    let mut c = SearchConfig::new(&opts)?;
    c.model_file = PathBuf::from(&m.model_file);
    Ok(c)
}

/// The index of the part whose range holds point `i`.
fn part_of(ranges: &[Range<usize>], i: usize) -> usize {
    ranges.partition_point(|r| r.end <= i)
}

/// Every shard's points, checked whole and in place.
fn points(parts: &[Part], ranges: &[Range<usize>]) -> Result<Vec<gaitfind_search::ScanPoint>> {
    let mut all = Vec::with_capacity(ranges.last().map_or(0, |r| r.end));
    for (p, r) in parts.iter().zip(ranges) {
        let c = chunks::read(&p.dir.join(POINTS), r).map_err(|e| coded(INVALID_INPUT, e))?;
        if c.points.len() != r.len() || c.torn.is_some() {
            return Err(refuse(format!(
                "{}: {} holds {} of the shard's {} points{}: run its search again with --resume",
                p.dir.display(),
                POINTS,
                c.points.len(),
                r.len(),
                c.torn.map_or(String::new(), |(b, why)| format!(
                    " and {b} bytes of a torn chunk ({why})"
                ))
            )));
        }
        all.extend(c.points);
    }
    Ok(all)
}

pub fn run(o: &MergeOpts) -> Result<u8> {
    let started = Instant::now();
    let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    };
    if let Some(d) = o.dirs.iter().find(|d| same(d, &o.out)) {
        return Err(refuse(format!(
            "-o {}: the merge's directory must not be one of the shards' ({})",
            o.out.display(),
            d.display()
        )));
    }
    let parts = parts(&o.dirs)?;
    let c = config(o, &parts[0].manifest)?;
    let grid = c.grid.as_ref().expect("invariant: a merge rebuilds a scan");
    let n = parts.len();
    let ranges: Vec<Range<usize>> = (0..n).map(|i| grid.part(i, n)).collect();
    // The rebuilt search must be the one the shards ran (the model file unchanged).
    let rebuilt = Manifest::new(&c, 0..grid.len()).value();
    if let Some((k, was, now)) = first_difference(&parts[0].value, &rebuilt, &IDENTITY) {
        return Err(refuse(format!(
            "the shards in {} were run with {k} {was}, but the model file {} now gives {now}",
            parts[0].dir.display(),
            c.model_file.display()
        )));
    }
    for (p, r) in parts.iter().zip(&ranges) {
        let have = p.manifest.range;
        if (have.first, have.end) != (r.start, r.end) {
            return Err(refuse(format!(
                "{}: shard covers points {}..{}, but shard {}/{n} of this grid is {}..{}",
                p.dir.display(),
                have.first,
                have.end,
                part_of(&ranges, r.start) + 1,
                r.start,
                r.end
            )));
        }
    }
    let scan = ScanReport {
        axes: grid.axes.clone(),
        points: points(&parts, &ranges)?,
        refinement: None,
    };
    let map = &c.map;
    let all = cell_starts(map, &scan.seed_cells());
    let straddles =
        |base: usize| part_of(&ranges, base) != part_of(&ranges, grid.cell_last_corner(base));
    // The shards' own cells, checked against the cells of the joined scan; the straddling
    // cells (no shard saw them whole) are solved here when the search needs them.
    let mut own = Vec::new();
    for p in &parts {
        own.extend(
            read_starts(&p.dir)?
                .into_iter()
                .map(|s| (s, p.dir.as_path())),
        );
    }
    let mut own = own.into_iter();
    let mut known: Vec<Option<NewtonReport>> = Vec::with_capacity(all.len());
    for (base, x) in &all {
        known.push(if straddles(*base) {
            None
        } else {
            let ((b, x0, nr), dir) = own.next().ok_or_else(|| lost(*base, None))?;
            if b != *base || x0 != *x {
                return Err(lost(*base, Some(dir)));
            }
            Some(nr)
        });
    }
    if let Some(((b, _, _), dir)) = own.next() {
        return Err(lost(b, Some(dir)));
    }
    // The starts from other searches are not sharded: the merge solves them (timed on
    // their own, `starts_from.seconds`).
    let from = super::search::starts_from(&c)?;
    let t_newton = Instant::now();
    let counted = CountingMap::new(map);
    let solved_here = AtomicUsize::new(0);
    let (mut starts, mut newton) = solve_cells(
        map,
        grid,
        &all,
        c.options.par,
        c.options.join_tol(),
        || Box::new(counted.workspace()),
        one_by_one(|i, ws: &mut Box<HalfMapWorkspace>, roots| {
            Ok::<_, anyhow::Error>(match &known[i] {
                // A shard's solve, to its own end: ended where the unsharded search's
                // would have joined a known root (see the module docs).
                Some(nr) => roots.joined(&nr.x).unwrap_or_else(|| nr.clone()),
                None => {
                    solved_here.fetch_add(1, Ordering::Relaxed);
                    c.options
                        .newton
                        .solve_joining(&counted, &all[i].1, ws, roots)
                }
            })
        }),
    )
    .map_err(|e| coded(INVALID_INPUT, e))?;
    super::search::solve_starts_from(&c, &counted, from.as_ref(), &mut starts, &mut newton)?;
    let solved_here = solved_here.into_inner();
    let timings = SearchTimings {
        newton_seconds: t_newton.elapsed().as_secs_f64(),
        newton_maps: counted.maps(),
        newton_jacobians: counted.jacobians(),
        ..SearchTimings::default()
    };
    crate::io::note!(
        "merged {n} shards: {} points, {} sign-change cells ({} across shard boundaries), {} \
         Newton solves used ({solved_here} solved here)",
        scan.points.len(),
        all.len(),
        all.iter().filter(|(b, _)| straddles(*b)).count(),
        starts.len()
    );
    crate::checkpoint::clear_results(&o.out)?;
    let mut report = finish_search(map, Some(scan), starts, newton, &c.options, timings)
        .map_err(|e| coded(INVALID_INPUT, e))?;
    report.timings.total_seconds = started.elapsed().as_secs_f64();
    report.starts_from = from;
    super::search::present(&c, &report, None)
}

/// A shard's Newton solves that do not match the cells of its points.
fn lost(base: usize, dir: Option<&Path>) -> anyhow::Error {
    refuse(match dir {
        Some(d) => format!(
            "{}: its starts.txt does not match its points at the cell of point {base} (files of different runs?)",
            d.display()
        ),
        None => format!("no shard holds the Newton solve of the cell at point {base} (a starts.txt is short)"),
    })
}
