//! `gaitfind simulate` arguments → [`SimulateConfig`]: the model with its overrides and
//! what to run — a plain integration, a search's half-map (one phase or several), or the
//! gait cycle of `--steps` — with its start state and stop event.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{anyhow, Result};
use gaitfind_dynamics::ode::{Direction, EventSpec, Method};
use gaitfind_dynamics::{Eom, Model};
use gaitfind_search::quantity::{Compiled, Scope};
use gaitfind_search::{ModelHalfMap, SectionEvent, StepsError, Walk};

use super::{load, parse_list, Loaded};
use crate::args::SimulateOpts;
use crate::error::{coded, INTEGRATION_FAILED, INVALID_INPUT};

/// What `simulate` runs.
// One value per run: boxing the half-maps would save nothing.
#[allow(clippy::large_enum_variant)]
pub enum SimulateRun {
    /// No search: from `y0` (`--angles`, `--start` rates) to `--until`'s event, if any.
    Plain {
        y0: Vec<f64>,
        event: Option<SectionEvent>,
    },
    /// A single-phase search at its unknowns `x`: from the start state `y0` to the section
    /// (or `--until`'s event).
    Search {
        map: ModelHalfMap,
        x: Vec<f64>,
        y0: Vec<f64>,
        event: SectionEvent,
    },
    /// A search of several phases at `x`, through every phase to its section.
    Phases { map: ModelHalfMap, x: Vec<f64> },
    /// `--steps`: `steps` steps of the gait cycle of the search at `x`.
    Steps {
        map: ModelHalfMap,
        x: Vec<f64>,
        steps: usize,
    },
}

impl SimulateRun {
    /// The search's unknowns (none without a search).
    pub fn unknowns(&self) -> &[f64] {
        match self {
            Self::Plain { .. } => &[],
            Self::Search { x, .. } | Self::Phases { x, .. } | Self::Steps { x, .. } => x,
        }
    }

    /// The search, if one is run.
    pub fn map(&self) -> Option<&ModelHalfMap> {
        match self {
            Self::Plain { .. } => None,
            Self::Search { map, .. } | Self::Phases { map, .. } | Self::Steps { map, .. } => {
                Some(map)
            }
        }
    }
}

/// A validated `gaitfind simulate`.
pub struct SimulateConfig {
    /// The model file as given.
    pub model_file: PathBuf,
    pub loaded: Loaded,
    /// The equations of motion of the model as loaded.
    pub eom: Arc<Eom>,
    pub run: SimulateRun,
    /// Sample interval (s), end time (s), integrator tolerance and method.
    pub dt: f64,
    pub t_end: f64,
    pub tol: f64,
    pub method: Method,
    /// `--until` as given.
    pub until: Option<String>,
    pub quiet: bool,
    /// `--csv` (`-` for stdout) and `--mcap` files and the `--svg` directory, checked
    /// writable.
    pub csv: Option<PathBuf>,
    pub mcap: Option<PathBuf>,
    pub svg: Option<PathBuf>,
}

impl SimulateConfig {
    /// Returns true if and only if the CSV goes to stdout (then the summary goes to stderr).
    pub fn csv_to_stdout(&self) -> bool {
        self.csv.as_ref().is_some_and(|p| p.as_os_str() == "-")
    }

    /// Validates `o`, loading and compiling what it names.
    ///
    /// # Errors
    /// Invalid input (exit code 2) or an output that cannot be written (exit code 4).
    pub fn new(o: &SimulateOpts) -> Result<Self> {
        let loaded = load(&o.model, &o.set)?;
        let eom = Arc::new(Eom::new(&loaded.model));
        check_numbers(o)?;
        crate::limits::tolerance("--tol", o.tol)?;
        if let Some(d) = &o.svg {
            crate::limits::writable_dir("--svg", d)?;
        }
        for (flag, f) in [("--mcap", &o.mcap), ("--csv", &o.csv)] {
            if let Some(f) = f {
                crate::limits::writable_file(flag, f)?;
            }
        }
        let map = match &o.search {
            Some(name) => Some(loaded.half_map(&o.model, Some(name))?),
            None => None,
        };
        if o.svg.is_some() {
            let mp = map.as_ref().ok_or_else(|| {
                coded(
                    INVALID_INPUT,
                    anyhow!(
                        "--svg needs --search and --start: it draws the whole cycle of a search's gait"
                    ),
                )
            })?;
            search_unknowns(o, mp)?;
        }
        let run = match map {
            Some(map) => search_run(o, &loaded.model, &eom, map)?,
            None => plain_run(o, &loaded, &eom)?,
        };
        Ok(Self {
            model_file: o.model.clone(),
            loaded,
            eom,
            run,
            dt: o.dt,
            t_end: o.t_end,
            tol: o.tol,
            method: o
                .method
                .map_or_else(|| Method::for_tolerance(o.tol), Into::into),
            until: o.until.clone(),
            quiet: o.quiet,
            csv: o.csv.clone(),
            mcap: o.mcap.clone(),
            svg: o.svg.clone(),
        })
    }
}

/// The numeric options, each with a message of its own.
fn check_numbers(o: &SimulateOpts) -> Result<()> {
    let checks = [
        (o.dt > 0.0 && o.dt.is_finite(), "--dt", o.dt),
        (o.t_end > 0.0 && o.t_end.is_finite(), "--t-end", o.t_end),
    ];
    match checks.iter().find(|c| !c.0) {
        Some((_, opt, v)) => Err(coded(
            INVALID_INPUT,
            anyhow!("{opt} must be positive and finite (got {v})"),
        )),
        None => Ok(()),
    }
}

/// The search's unknowns from `--start`, checked against their number.
fn search_unknowns(o: &SimulateOpts, map: &ModelHalfMap) -> Result<Vec<f64>> {
    let names = map.unknown_names();
    let bad = |e: anyhow::Error| coded(INVALID_INPUT, e);
    let s = o.start.as_deref().ok_or_else(|| {
        bad(anyhow!(
            "--search needs --start with the search's unknowns ({})",
            names.join(", ")
        ))
    })?;
    let x = parse_list("--start", s)?;
    if x.len() != names.len() {
        return Err(bad(anyhow!(
            "--start: {} values for {} unknowns ({})",
            x.len(),
            names.len(),
            names.join(", ")
        )));
    }
    Ok(x)
}

/// `--search NAME`: its phases, its steps, or its one phase to the section or `--until`.
fn search_run(
    o: &SimulateOpts,
    model: &Model,
    eom: &Arc<Eom>,
    map: ModelHalfMap,
) -> Result<SimulateRun> {
    let bad = |e: anyhow::Error| coded(INVALID_INPUT, e);
    if let Some(steps) = o.steps {
        let start = o
            .start
            .as_deref()
            .ok_or_else(|| bad(anyhow!("--steps needs --start with the search's unknowns")))?;
        let x = parse_list("--start", start)?;
        Walk::new(&map).map_err(walk_error)?;
        if x.len() != map.unknown_names().len() {
            return Err(bad(anyhow!(
                "--start: {} values for {} unknowns",
                x.len(),
                map.unknown_names().len()
            )));
        }
        return Ok(SimulateRun::Steps { map, x, steps });
    }
    if map.n_phases() > 1 {
        if o.until.as_deref().is_some_and(|u| u != "section") {
            return Err(bad(anyhow!(
                "search `{}` has {} phases: simulate runs it to its section; --until is not supported",
                map.name(),
                map.n_phases()
            )));
        }
        let x = search_unknowns(o, &map)?;
        return Ok(SimulateRun::Phases { map, x });
    }
    let x = search_unknowns(o, &map)?;
    let mut y0 = vec![0.0; 2 * model.n_coords()];
    let mut buf = vec![0.0; 64];
    let mut grad = vec![0.0; x.len()];
    map.start_state_to(&x, &mut y0, None, &mut buf, &mut grad)
        .map_err(|e| bad(anyhow!("start state: {e}")))?;
    let event = match o.until.as_deref() {
        None | Some("section") => map.section_event(&x),
        Some(expr) => until(model, eom, map.unknown_names(), expr, &x)?,
    };
    Ok(SimulateRun::Search { map, x, y0, event })
}

/// No search: the start state of `--angles` and `--start` (rates) and `--until`'s event.
fn plain_run(o: &SimulateOpts, l: &Loaded, eom: &Arc<Eom>) -> Result<SimulateRun> {
    let bad = |e: anyhow::Error| coded(INVALID_INPUT, e);
    if o.steps.is_some() {
        return Err(bad(anyhow!(
            "--steps needs --search (the gait cycle is described in [search.NAME.steps])"
        )));
    }
    let m = &l.model;
    let n = m.n_coords();
    let mut y0 = vec![0.0; 2 * n];
    for (flag, what, given, at) in [
        ("--start", "rates", &o.start, n),
        ("--angles", "values", &o.angles, 0),
    ] {
        if let Some(s) = given {
            let v = parse_list(flag, s)?;
            if v.len() != n {
                return Err(bad(anyhow!(
                    "{flag}: {} {what} for {} coordinates ({})",
                    v.len(),
                    n,
                    m.coord_names().join(", ")
                )));
            }
            y0[at..at + n].copy_from_slice(&v);
        }
    }
    let event = match o.until.as_deref() {
        None => None,
        Some("section") => return Err(bad(anyhow!("--until section needs --search"))),
        Some(expr) => Some(until(m, eom, &[], expr, &[])?),
    };
    Ok(SimulateRun::Plain { y0, event })
}

/// `--until EXPR`: the first zero of `expr`, crossed either way.
fn until(
    model: &Model,
    eom: &Arc<Eom>,
    names: &[String],
    expr: &str,
    x: &[f64],
) -> Result<SectionEvent> {
    let c = Compiled::new(model, names, expr, Scope::State, "--until")
        .map_err(|e| coded(INVALID_INPUT, e))?;
    Ok(SectionEvent::new(
        eom.clone(),
        c,
        EventSpec {
            direction: Direction::Either,
            occurrence: 1,
        },
        x,
    ))
}

/// A walk's error with its exit code: a setup the file or the arguments got wrong is
/// invalid input, a step that fails is a failed integration.
pub fn walk_error(e: StepsError) -> anyhow::Error {
    let code = match e {
        StepsError::Integration { .. }
        | StepsError::GrabNotFound { .. }
        | StepsError::Impact { .. } => INTEGRATION_FAILED,
        _ => INVALID_INPUT,
    };
    coded(code, anyhow!("{e}"))
}
