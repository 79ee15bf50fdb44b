//! `gaitfind continue` arguments → [`ContinueConfig`]: the model with its overrides, the
//! search (with `--method` and `--tol`), the start, the parameter range and the stepping.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{anyhow, Result};
use gaitfind_search::{Continuation, ModelHalfMap, Stepping};

use super::{load_with_solutions, parse_list, Loaded};
use crate::args::{BranchFormat, ContinueOpts};
use crate::error::{coded, INVALID_INPUT};

/// A validated `gaitfind continue`.
pub struct ContinueConfig {
    /// When the command started (for `wall_seconds`).
    pub started: Instant,
    /// The model file as given.
    pub model_file: PathBuf,
    pub loaded: Loaded,
    /// The search's name.
    pub search: String,
    /// The search's half-map at the file's parameters (and `--set`), with `--method` and
    /// `--tol` applied: continuation rebuilds it at each value of `--param`.
    pub map: ModelHalfMap,
    /// The search's unknowns.
    pub unknowns: Vec<String>,
    /// The solution at `from`.
    pub x0: Vec<f64>,
    /// The parameter and its range.
    pub param: String,
    pub from: f64,
    pub to: f64,
    pub continuation: Continuation,
    pub format: BranchFormat,
    /// `-o` and `--svg` directories, checked writable.
    pub out: Option<PathBuf>,
    pub svg: Option<PathBuf>,
    pub quiet: bool,
}

impl ContinueConfig {
    /// Validates `o`, loading and compiling what it names.
    ///
    /// # Errors
    /// Invalid input (exit code 2) or an output that cannot be written (exit code 4).
    pub fn new(o: &ContinueOpts) -> Result<Self> {
        let started = Instant::now();
        let bad = |e: anyhow::Error| coded(INVALID_INPUT, e);
        let (loaded, solutions) = load_with_solutions(
            &o.model,
            &o.set,
            o.from_solution.as_deref(),
            Some((&o.param, o.from)),
        )?;
        if loaded.model.parameters().get(&o.param).is_none() {
            return Err(bad(anyhow!(
                "--param `{}`: the model has no parameter of that name",
                o.param
            )));
        }
        if !(o.from.is_finite() && o.to.is_finite()) || o.from == o.to {
            return Err(bad(anyhow!("--from and --to must be finite and different")));
        }
        let map0 = loaded.half_map(&o.model, o.search.as_deref())?;
        let x0 = match (&o.start, &solutions) {
            (Some(s), None) => parse_list("--start", s)?,
            (None, Some(f)) => f.starts(map0.unknown_names().len())?.swap_remove(0),
            _ => {
                return Err(bad(anyhow!(
                    "give exactly one of --start and --from-solution"
                )))
            }
        };
        let mut spec = loaded
            .searches
            .iter()
            .find(|(n, _)| n == map0.name())
            .map(|(_, s)| s.clone())
            .expect("invariant: the search was found above");
        if let Some(m) = o.method {
            spec.method = Some(m.into());
        }
        if let Some(t) = o.tol {
            spec.tolerance = Some(crate::limits::tolerance("--tol", t)?);
        }
        let map =
            ModelHalfMap::new(&loaded.model, map0.name(), &spec).map_err(|e| bad(e.into()))?;
        for (flag, dir) in [("-o", &o.out), ("--svg", &o.svg)] {
            if let Some(d) = dir {
                crate::limits::writable_dir(flag, d)?;
            }
        }
        Ok(Self {
            started,
            model_file: o.model.clone(),
            search: map0.name().to_string(),
            unknowns: map0.unknown_names().to_vec(),
            loaded,
            map,
            x0,
            param: o.param.clone(),
            from: o.from,
            to: o.to,
            continuation: continuation(o)?,
            format: o.format,
            out: o.out.clone(),
            svg: o.svg.clone(),
            quiet: o.quiet,
        })
    }
}

/// The continuation of `--from` to `--to` with `--natural` and `--step`.
fn continuation(o: &ContinueOpts) -> Result<Continuation> {
    let mut c = Continuation::new(o.from, o.to);
    if o.natural {
        c.stepping = Stepping::Natural;
    }
    if let Some(s) = o.step {
        if !(s > 0.0) {
            return Err(coded(INVALID_INPUT, anyhow!("--step must be positive")));
        }
        c.initial_step = s;
    }
    Ok(c)
}
