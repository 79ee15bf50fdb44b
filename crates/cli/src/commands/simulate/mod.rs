//! `gaitfind simulate`: integrate a model from a start state; with `--search`, a search's
//! half-map ([`phases`] for several phases) or its gait cycle of `--steps` ([`steps`]).

mod common;
mod phases;
mod steps;

use std::io::Write;
use std::ops::ControlFlow;

use anyhow::{anyhow, Result};
use gaitfind_dynamics::ode::{DenseStep, Solver, StepObserver, Stop, Tolerances};
use gaitfind_dynamics::{Eom, Model, MultibodySystem};
use gaitfind_search::trajectory::{body_infos, BodyInfo, Frame, Poser, Trajectory};
use gaitfind_search::{ModelHalfMap, SectionEvent};

use crate::config::simulate::{SimulateConfig, SimulateRun};
use crate::error::{coded, INTEGRATION_FAILED, INVALID_INPUT, SUCCESS};
use crate::output::csv::coord_columns;
use crate::output::mcap::write_mcap;
use crate::output::schema::SimulateOutput;
use crate::output::svg::gait_pictures;
use common::{csv_out, frame, gait_cycle, late, mcap_info, plain_trajectory, print_summary};

pub fn run(c: &SimulateConfig) -> Result<u8> {
    if let (Some(dir), Some(mp)) = (&c.svg, c.run.map()) {
        let x = c.run.unknowns();
        let title = format!(
            "{} — search {}, x = {x:?}",
            c.loaded.model.name(),
            mp.name()
        );
        for p in &gait_pictures(mp, x, dir, "gait", &title)? {
            crate::io::note!("wrote {}", p.display());
        }
    }
    match &c.run {
        SimulateRun::Plain { y0, event } => single(c, None, y0, event.clone()),
        SimulateRun::Search { map, x, y0, event } => {
            single(c, Some((map, x)), y0, Some(event.clone()))
        }
        SimulateRun::Phases { map, x } => phases::run(c, map, x),
        SimulateRun::Steps { map, x, steps } => steps::run(c, map, x, *steps),
    }
}

/// One integration of the model as loaded from `y0` to `event` or `--t-end`, with the
/// search and its unknowns it started from (for the MCAP's gait cycle).
fn single(
    c: &SimulateConfig,
    search: Option<(&ModelHalfMap, &Vec<f64>)>,
    y0: &[f64],
    mut event: Option<SectionEvent>,
) -> Result<u8> {
    let (m, eom) = (&c.loaded.model, &c.eom);
    let n = m.n_coords();
    let bad = |e: gaitfind_dynamics::ode::IntegrateError| coded(INVALID_INPUT, e);
    let mut solver = Solver::new(c.method, 2 * n, Tolerances::scalar(c.tol, c.tol)).map_err(bad)?;
    solver.reset(0.0, y0).map_err(bad)?;
    let mut sys = MultibodySystem::new(eom.clone());
    let points = named_points(m);
    let out = csv_out(c)?;
    // A plain run is drawn from its own samples; a run of a search is drawn as its whole
    // gait cycle.
    let infos = body_infos(m);
    let poser = Poser::new(m, &infos);
    let frames = (c.mcap.is_some() && search.is_none()).then(|| Frames {
        poser: &poser,
        list: Vec::new(),
    });
    let mut sampler = Sampler::new(eom, &points, c.dt, out, frames);
    if let Some(w) = sampler.out.as_mut() {
        writeln!(w, "{}", csv_header(m, &points))?;
    }
    let result = match event.as_mut() {
        Some(ev) => solver.integrate(&mut sys, ev, c.t_end, &mut sampler),
        None => solver.integrate(&mut sys, &mut (), c.t_end, &mut sampler),
    };
    if let Some(e) = sampler.err.take() {
        return Err(e.into());
    }
    let stop = result.map_err(|e| {
        coded(
            INTEGRATION_FAILED,
            anyhow!("{}: {e}", c.model_file.display()),
        )
    })?;
    let (t, y) = solver.state();
    let y = y.to_vec();
    // the final state as the last CSV row, unless it was just written
    sampler.y.copy_from_slice(&y);
    sampler.row(t);
    if let Some(w) = sampler.out.as_mut() {
        w.flush()?;
    }
    let mut written = None;
    if let Some(path) = &c.mcap {
        let (tr, kind) = single_trajectory(c, search, &mut sampler, infos)?;
        let (map, x) = search.map_or((None, &[][..]), |(mp, x)| (Some(mp), x.as_slice()));
        written = Some(write_mcap(path, &tr, &mcap_info(c, kind, map, x)));
    }
    let written = late(written);
    let summary = SimulateOutput {
        rows: sampler.rows,
        frames: written.0,
        ..summary(m, eom, stop, t, y0, &y, solver.stats())
    };
    let event_time = summary.event_time;
    print_summary(c, &summary)?;
    written.1?;
    if c.until.is_some() && event_time.is_none() {
        return Err(coded(
            INTEGRATION_FAILED,
            anyhow!(
                "the event `{}` never fired before t = {} s",
                c.until.as_deref().unwrap_or(""),
                c.t_end
            ),
        ));
    }
    Ok(SUCCESS)
}

/// The summary of a run of `m` from `y0` to `y` at `t` that ended with `stop` (without the
/// counts of CSV rows and MCAP frames).
fn summary(
    m: &Model,
    eom: &Eom,
    stop: Stop,
    t: f64,
    y0: &[f64],
    y: &[f64],
    stats: gaitfind_dynamics::ode::Stats,
) -> SimulateOutput {
    let n = m.n_coords();
    let e0 = eom.energy(&y0[..n], &y0[n..], &mut eom.workspace()).total();
    let e1 = eom.energy(&y[..n], &y[n..], &mut eom.workspace()).total();
    let (stop_reason, event_time) = match stop {
        Stop::Event { t, .. } => ("event", Some(t)),
        Stop::Reached { .. } => ("t_end", None),
        _ => ("observer", None),
    };
    SimulateOutput {
        schema_version: 1,
        model: m.name().to_string(),
        coordinates: m.coord_names(),
        stop: stop_reason.into(),
        t_final: t,
        event_time,
        q: y[..n].to_vec(),
        qd: y[n..].to_vec(),
        energy_start: e0,
        energy_end: e1,
        energy_drift: (e1 - e0) / e0.abs().max(1e-300),
        stats: stats.into(),
        rows: 0,
        frames: None,
    }
}

/// The `--mcap` trajectory of a single integration: the search's gait cycle, or the run's
/// own samples.
fn single_trajectory(
    c: &SimulateConfig,
    search: Option<(&ModelHalfMap, &Vec<f64>)>,
    sampler: &mut Sampler<'_>,
    infos: Vec<BodyInfo>,
) -> Result<(Trajectory, &'static str)> {
    let m = &c.loaded.model;
    Ok(match search {
        Some((mp, x)) => (gait_cycle(c, mp, x)?, "gait_cycle"),
        None => {
            let list = sampler.frames.take().map(|f| f.list).unwrap_or_default();
            (
                plain_trajectory(m, infos, vec![m.coord_names()], list, Vec::new()),
                "simulate",
            )
        }
    })
}

/// Every point of every body but its origin, named `<body>_<point>`, with its body index.
fn named_points(m: &Model) -> Vec<(String, usize, [f64; 2])> {
    m.bodies()
        .iter()
        .enumerate()
        .flat_map(|(i, b)| {
            b.points
                .iter()
                .filter(|(pn, _)| pn != "origin")
                .map(move |(pn, p)| (format!("{}_{}", b.name, pn), i, *p))
        })
        .collect()
}

/// The CSV header of a single integration: time, coordinates, rates, energy, points.
fn csv_header(m: &Model, points: &[(String, usize, [f64; 2])]) -> String {
    let names = m.coord_names();
    let mut h = vec!["t".to_string()];
    let (q, qd) = coord_columns(&names);
    h.extend(q);
    h.extend(qd);
    h.push("energy".into());
    for (pn, _, _) in points {
        h.push(format!("x_{pn}"));
        h.push(format!("y_{pn}"));
    }
    h.join(",")
}

struct Sampler<'a> {
    eom: &'a Eom,
    points: Vec<(usize, [f64; 2])>,
    dt: f64,
    next: f64,
    y: Vec<f64>,
    out: Option<Box<dyn Write + 'a>>,
    ws: gaitfind_dynamics::Workspace<f64>,
    err: Option<std::io::Error>,
    rows: usize,
    /// With `--mcap`: every sample as a drawn frame.
    frames: Option<Frames<'a>>,
}

impl<'a> Sampler<'a> {
    /// A sampler of `eom`'s states from t = 0 on, every `dt`, writing the CSV rows of
    /// `points` to `out` and recording `frames`.
    fn new(
        eom: &'a Eom,
        points: &[(String, usize, [f64; 2])],
        dt: f64,
        out: Option<Box<dyn Write + 'a>>,
        frames: Option<Frames<'a>>,
    ) -> Self {
        Self {
            frames,
            eom,
            points: points.iter().map(|(_, b, p)| (*b, *p)).collect(),
            dt,
            next: 0.0,
            y: vec![0.0; 2 * eom.n_coords()],
            out,
            ws: eom.workspace(),
            err: None,
            rows: 0,
        }
    }
}

/// The frames of an MCAP trajectory, drawn with `poser`.
struct Frames<'a> {
    poser: &'a Poser,
    list: Vec<Frame>,
}

impl Sampler<'_> {
    fn row(&mut self, t: f64) {
        let n = self.eom.n_coords();
        let (q, qd) = self.y.split_at(n);
        let e = self.eom.energy(q, qd, &mut self.ws).total();
        if let Some(f) = self.frames.as_mut() {
            f.list.push(frame(self.eom, f.poser, 0, t, &self.y, e));
        }
        self.rows += 1;
        let Some(w) = self.out.as_mut() else {
            return;
        };
        let mut line = format!("{t}");
        for v in &self.y {
            line.push_str(&format!(",{v}"));
        }
        line.push_str(&format!(",{e}"));
        for &(b, p) in &self.points {
            let k = self.eom.point(b, p, q, qd, None, None);
            line.push_str(&format!(",{},{}", k.pos[0], k.pos[1]));
        }
        if let Err(e) = writeln!(w, "{line}") {
            self.err = Some(e);
        }
    }
}

impl StepObserver for Sampler<'_> {
    fn on_step(&mut self, dense: &DenseStep<'_>) -> ControlFlow<()> {
        while self.next <= dense.t_end() {
            if dense.eval_to(self.next, &mut self.y).is_ok() {
                self.row(self.next);
            }
            self.next += self.dt;
        }
        if self.err.is_some() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}
