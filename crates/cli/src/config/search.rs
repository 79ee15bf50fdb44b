//! `gaitfind search` arguments → [`SearchConfig`]: the model with its overrides, the
//! compiled search, its starts or grid within the limits, and the library's options.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{anyhow, Result};
use gaitfind_search::{
    default_grid, GridKind, GridScan, ModelHalfMap, Newton, SearchOptions, StartSource,
    MAX_STEP_DEFAULT,
};

use super::shard::Shard;
use super::{load_with_solutions, parse_list, Loaded};
use crate::args::{Format, MethodArg, ScanArg, SearchOpts};
use crate::error::{coded, INVALID_INPUT};
use crate::output::family;

/// A validated `gaitfind search`.
pub struct SearchConfig {
    /// When the command started (for `wall_seconds`).
    pub started: Instant,
    /// The model file as given.
    pub model_file: PathBuf,
    pub loaded: Loaded,
    /// The search, with `--range`, `--tol` and `--method` applied.
    pub map: ModelHalfMap,
    /// Newton starts from `--start` or `--from-solution` (then there is no grid).
    pub starts: Vec<Vec<f64>>,
    /// The grid to scan, within `--max-grid-points`.
    pub grid: Option<GridScan>,
    /// The searches the scan's Newton starts are joined by (`starts_from`, with a grid and
    /// without `--no-starts-from`), at the search's tolerance and method, and whether
    /// their end states are reversed in time.
    pub starts_from: Option<(Vec<StartSource>, bool)>,
    pub options: SearchOptions,
    pub format: Format,
    /// `-o`, `--svg` and `--mcap` directories, checked writable.
    pub out: Option<PathBuf>,
    pub svg: Option<PathBuf>,
    pub mcap: Option<PathBuf>,
    pub quiet: bool,
    /// The shard of the grid to scan (`--shard`, or the Slurm array variables).
    pub shard: Option<Shard>,
    /// `--resume`.
    pub resume: bool,
    /// `--chunk-seconds`.
    pub chunk_seconds: f64,
    /// The arguments that say what is computed, as given (for the manifest).
    pub args: SearchArgs,
}

/// The arguments of a search that a merge needs to rebuild it.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchArgs {
    pub search: Option<String>,
    pub set: Vec<String>,
    pub range: Vec<String>,
    pub grid: Option<String>,
    pub tol: Option<f64>,
    pub method: Option<MethodArg>,
    pub digits: f64,
    pub max_step: Option<f64>,
}

impl SearchConfig {
    /// Validates `o`, loading and compiling what it names; says on stderr what the search
    /// is and what it will scan.
    ///
    /// # Errors
    /// Invalid input (exit code 2) or an output that cannot be written (exit code 4).
    pub fn new(o: &SearchOpts) -> Result<Self> {
        let started = Instant::now();
        if !(0.0..=16.0).contains(&o.digits) {
            return Err(coded(
                INVALID_INPUT,
                anyhow!("--digits must be between 0 and 16, is {}", o.digits),
            ));
        }
        let (loaded, solutions) =
            load_with_solutions(&o.model, &o.set, o.from_solution.as_deref(), None)?;
        let map = compile(o, &loaded)?;
        let par = crate::limits::threads(o.threads)?;
        for (flag, dir) in [("-o", &o.out), ("--svg", &o.svg), ("--mcap", &o.mcap)] {
            if let Some(d) = dir {
                crate::limits::writable_dir(flag, d)?;
            }
        }
        if let Some(s) = o.max_step.filter(|s| !(*s > 0.0)) {
            return Err(coded(
                INVALID_INPUT,
                anyhow!("--max-step must be positive (inf for no limit), is {s}"),
            ));
        }
        let options = SearchOptions {
            newton: Newton {
                max_step: o.max_step.unwrap_or(MAX_STEP_DEFAULT),
                ..Newton::default()
            },
            par,
            target_digits: o.digits,
            refine: o.scan == ScanArg::Refined,
            join_known: !o.no_join,
            ..SearchOptions::default()
        };
        let n = map.unknown_names().len();
        let starts = match (solutions, &o.start) {
            (Some(s), _) => s.starts(n)?,
            (None, Some(s)) => vec![start(&map, s)?],
            (None, None) => Vec::new(),
        };
        let shard = shard(o)?;
        checkpoint_args(o, shard, starts.is_empty())?;
        let grid = if starts.is_empty() {
            Some(grid(o, &loaded, &map, options.par)?)
        } else {
            None
        };
        if let Some(g) = grid.as_ref().filter(|g| options.refine && g.refinable()) {
            refined_args(o, shard, g)?;
        }
        let starts_from = match &map.spec().starts_from {
            // A shard leaves them to the merge.
            Some(sf) if grid.is_some() && !o.no_starts_from && shard.is_none() => {
                Some((sources(o, &loaded, &map, &sf.searches)?, sf.reverse_time))
            }
            _ => None,
        };
        Ok(Self {
            started,
            model_file: o.model.clone(),
            loaded,
            map,
            starts,
            grid,
            starts_from,
            options,
            format: o.format,
            out: o.out.clone(),
            svg: o.svg.clone(),
            mcap: o.mcap.clone(),
            quiet: o.quiet,
            shard,
            resume: o.resume,
            chunk_seconds: o.chunk_seconds,
            args: SearchArgs {
                search: o.search.clone(),
                set: o.set.clone(),
                range: o.range.clone(),
                grid: o.grid.clone(),
                tol: o.tol,
                method: o.method,
                digits: o.digits,
                max_step: o.max_step,
            },
        })
    }
}

/// The names of the grid's coordinates (for the scan's CSV, pictures and manifest).
impl SearchConfig {
    pub fn grid_names(&self) -> Vec<String> {
        match self.map.spec().grid.kind {
            GridKind::PhaseEnergy if self.grid.is_some() => {
                vec!["phase".into(), "energy_ratio".into()]
            }
            _ => self.map.unknown_names().to_vec(),
        }
    }
}

/// `--shard`, or the shard the Slurm array variables select (said on stderr).
fn shard(o: &SearchOpts) -> Result<Option<Shard>> {
    if let Some(s) = &o.shard {
        return super::shard::parse(s).map(Some);
    }
    if o.no_shard {
        return Ok(None);
    }
    let Some((s, why)) = super::shard::from_env(|k| std::env::var(k).ok())? else {
        return Ok(None);
    };
    crate::io::note!("{why}");
    Ok(Some(s))
}

/// A refined scan is not checkpointed: `--shard` and `--resume` need `--scan uniform`.
fn refined_args(o: &SearchOpts, shard: Option<Shard>, g: &GridScan) -> Result<()> {
    let flag = match (shard, o.resume) {
        (Some(_), _) => "--shard (or the Slurm array variables)",
        (None, true) => "--resume",
        (None, false) => return Ok(()),
    };
    Err(coded(
        INVALID_INPUT,
        anyhow!(
            "{flag} works on the checkpointed uniform scan, and this grid ({} points) would be \
             scanned coarse to fine: add --scan uniform",
            g.len()
        ),
    ))
}

/// The checks of `--shard`, `--resume` and `--chunk-seconds` against the other options.
fn checkpoint_args(o: &SearchOpts, shard: Option<Shard>, scans: bool) -> Result<()> {
    let bad = |m: String| Err(coded(INVALID_INPUT, anyhow!(m)));
    if !(o.chunk_seconds > 0.0 && o.chunk_seconds.is_finite()) {
        return bad(format!(
            "--chunk-seconds must be a positive number of seconds, is {}",
            o.chunk_seconds
        ));
    }
    if let Some(s) = shard {
        let from = if o.shard.is_some() {
            "--shard"
        } else {
            "the Slurm array variables"
        };
        if !scans {
            return bad(format!("shard {s} (from {from}) needs a grid scan, not --start or --from-solution (--no-shard ignores the Slurm variables)"));
        }
        if o.out.is_none() {
            return bad(format!("shard {s} (from {from}) needs -o DIR for its points (--no-shard ignores the Slurm variables)"));
        }
        for (flag, given) in [("--svg", o.svg.is_some()), ("--mcap", o.mcap.is_some())] {
            if given {
                return bad(format!("shard {s} (from {from}): a shard writes no pictures or gaits ({flag}); pass it to `gaitfind merge`"));
            }
        }
    }
    if o.resume && (o.out.is_none() || !scans) {
        return bad(
            "--resume continues a grid scan written with -o DIR: give the same -o DIR and grid"
                .into(),
        );
    }
    Ok(())
}

/// The search with `--range`, `--tol` and `--method`, announced on stderr.
fn compile(o: &SearchOpts, l: &Loaded) -> Result<ModelHalfMap> {
    let mut map = l.half_map_with_ranges(&o.model, o.search.as_deref(), &o.range)?;
    if let Some(t) = o.tol {
        map = map.with_tolerance(crate::limits::tolerance("--tol", t)?);
    }
    if let Some(m) = o.method {
        map = map.with_method(m.into());
    }
    let (n, m, fam) = map.counting();
    crate::io::note!(
        "search `{}` of `{}`: {n} unknowns ({}), {m} conditions ({}) -> expect {}; {} at tol {:e}",
        map.name(),
        l.model.name(),
        map.unknown_names().join(", "),
        map.condition_texts().join(", "),
        family(fam),
        format!("{:?}", map.method()).to_lowercase(),
        map.tolerance()
    );
    Ok(map)
}

/// The searches of `starts_from`, compiled and checked ([`Loaded::starts_from_sources`]),
/// announced on stderr.
fn sources(
    o: &SearchOpts,
    l: &Loaded,
    map: &ModelHalfMap,
    names: &[String],
) -> Result<Vec<StartSource>> {
    let out = l.starts_from_sources(&o.model, map)?;
    crate::io::note!(
        "Newton starts also from the solutions of {} (starts_from; --no-starts-from skips them)",
        names.join(", ")
    );
    Ok(out)
}

/// `--start`, checked against the number of unknowns.
fn start(map: &ModelHalfMap, s: &str) -> Result<Vec<f64>> {
    let x = parse_list("--start", s)?;
    let n = map.unknown_names().len();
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
    Ok(x)
}

/// The grid of `--grid` or the file, within `--max-grid-points`, announced on stderr.
fn grid(
    o: &SearchOpts,
    l: &Loaded,
    map: &ModelHalfMap,
    par: gaitfind_search::Par,
) -> Result<GridScan> {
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
    let g = default_grid(map, points.as_deref())
        .map_err(|e| l.search_error(&o.model, map.name(), e))?;
    crate::limits::grid(map, &g, &grid_place(o, map), o.max_grid_points, par)?;
    let join = |v: Vec<usize>| {
        v.iter()
            .map(|n| n.to_string())
            .collect::<Vec<_>>()
            .join(" x ")
    };
    let how = if o.scan == ScanArg::Refined && g.refinable() {
        format!(", coarse to fine from strides {}", join(g.coarse_strides()))
    } else {
        String::new()
    };
    crate::io::note!(
        "scanning {} grid points ({}{how}) at tol {:e}",
        g.len(),
        join(g.axes.iter().map(|a| a.points).collect()),
        map.tolerance()
    );
    Ok(g)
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
