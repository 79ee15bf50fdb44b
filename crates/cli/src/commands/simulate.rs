//! `gaitfind simulate`: integrate a model from a start state.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::ops::ControlFlow;
use std::sync::Arc;

use anyhow::{anyhow, Context, Result};
use gaitfind_dynamics::ode::{
    DenseStep, Direction, EventSpec, Solver, StepObserver, Stop, Tolerances,
};
use gaitfind_dynamics::{Eom, Model, MultibodySystem, Root, Vec2};
use gaitfind_search::quantity::{Compiled, Scope};
use gaitfind_search::trajectory::{
    body_infos, gait_trajectory, BodyInfo, Frame, Poser, Trajectory,
};
use gaitfind_search::{SectionEvent, StepsError, Walk, WalkObserver, WalkOptions};

use crate::args::SimulateOpts;
use crate::config;
use crate::error::{coded, INTEGRATION_FAILED, INVALID_INPUT, SUCCESS};
use crate::output::csv::coord_columns;
use crate::output::mcap::{write_mcap, McapInfo};
use crate::output::schema::{ImpactOut, SimulateOutput, StepsOutput};
use crate::output::svg::gait_pictures;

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

/// The frames of an MCAP trajectory, drawn with `poser`.
struct Frames<'a> {
    poser: &'a Poser,
    list: Vec<Frame>,
}

/// The drawn frame of the state `y = [q, q̇]` (of energy `energy`, J) at `t`, tagged `phase`.
fn frame(eom: &Eom, poser: &Poser, phase: usize, t: f64, y: &[f64], energy: f64) -> Frame {
    let (q, qd) = y.split_at(eom.n_coords());
    Frame {
        t,
        phase,
        mirrored: false,
        q: q.to_vec(),
        qd: qd.to_vec(),
        energy,
        bodies: poser.pose(eom, q, qd),
    }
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

/// The search's unknowns from `--start`, checked against their number.
fn search_unknowns(o: &SimulateOpts, map: &gaitfind_search::ModelHalfMap) -> Result<Vec<f64>> {
    let names = map.unknown_names();
    let bad = |e: anyhow::Error| coded(INVALID_INPUT, e);
    let s = o.start.as_deref().ok_or_else(|| {
        bad(anyhow!(
            "--search needs --start with the search's unknowns ({})",
            names.join(", ")
        ))
    })?;
    let x = config::parse_list("--start", s)?;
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

/// The numeric options, each with a message of its own.
fn check_numbers(o: &SimulateOpts) -> Result<()> {
    let checks = [
        (
            o.dt > 0.0 && o.dt.is_finite(),
            "--dt",
            o.dt,
            "positive and finite",
        ),
        (
            o.t_end > 0.0 && o.t_end.is_finite(),
            "--t-end",
            o.t_end,
            "positive and finite",
        ),
    ];
    match checks.iter().find(|c| !c.0) {
        Some((_, opt, v, want)) => Err(coded(
            INVALID_INPUT,
            anyhow!("{opt} must be {want} (got {v})"),
        )),
        None => Ok(()),
    }
}

pub fn run(o: &SimulateOpts) -> Result<u8> {
    let l = config::load(&o.model, &o.set)?;
    let m = &l.model;
    let n = m.n_coords();
    let eom = Arc::new(Eom::new(m));
    let bad = |e: anyhow::Error| coded(INVALID_INPUT, e);
    check_numbers(o)?;
    crate::limits::tolerance("--tol", o.tol)?;
    outputs(o)?;
    let mut y0 = vec![0.0; 2 * n];
    let mut event: Option<SectionEvent> = None;
    let map = match &o.search {
        Some(name) => Some(l.half_map(&o.model, Some(name))?),
        None => None,
    };
    if let Some(dir) = &o.svg {
        let mp = map.as_ref().ok_or_else(|| {
            bad(anyhow!(
                "--svg needs --search and --start: it draws the whole cycle of a search's gait"
            ))
        })?;
        let x = search_unknowns(o, mp)?;
        let title = format!("{} — search {}, x = {x:?}", m.name(), mp.name());
        let written = gait_pictures(mp, &x, dir, "gait", &title)?;
        for p in &written {
            crate::io::note!("wrote {}", p.display());
        }
    }
    if let Some(mp) = map
        .as_ref()
        .filter(|mp| mp.n_phases() > 1 && o.steps.is_none())
    {
        return run_phases(o, &l, mp);
    }
    if let (Some(steps), Some(mp)) = (o.steps, &map) {
        let x = config::parse_list(
            "--start",
            o.start
                .as_deref()
                .ok_or_else(|| bad(anyhow!("--steps needs --start with the search's unknowns")))?,
        )?;
        return run_steps(o, &l, mp, &x, steps);
    }
    if o.steps.is_some() {
        return Err(bad(anyhow!(
            "--steps needs --search (the gait cycle is described in [search.NAME.steps])"
        )));
    }
    let x = match &map {
        Some(map) => {
            let x = search_unknowns(o, map)?;
            let mut buf = vec![0.0; 64];
            let mut grad = vec![0.0; x.len()];
            map.start_state_to(&x, &mut y0, None, &mut buf, &mut grad)
                .map_err(|e| bad(anyhow!("start state: {e}")))?;
            x
        }
        None => {
            if let Some(s) = &o.start {
                let v = config::parse_list("--start", s)?;
                if v.len() != n {
                    return Err(bad(anyhow!(
                        "--start: {} rates for {} coordinates ({})",
                        v.len(),
                        n,
                        m.coord_names().join(", ")
                    )));
                }
                y0[n..].copy_from_slice(&v);
            }
            if let Some(s) = &o.angles {
                let v = config::parse_list("--angles", s)?;
                if v.len() != n {
                    return Err(bad(anyhow!(
                        "--angles: {} values for {} coordinates ({})",
                        v.len(),
                        n,
                        m.coord_names().join(", ")
                    )));
                }
                y0[..n].copy_from_slice(&v);
            }
            Vec::new()
        }
    };
    match (o.until.as_deref(), &map) {
        (Some("section"), Some(map)) => event = Some(map.section_event(&x)),
        (Some("section"), None) => return Err(bad(anyhow!("--until section needs --search"))),
        (Some(expr), _) => {
            let names = map
                .as_ref()
                .map(|mp| mp.unknown_names().to_vec())
                .unwrap_or_default();
            let c = Compiled::new(m, &names, expr, Scope::State, "--until")
                .map_err(|e| bad(e.into()))?;
            event = Some(SectionEvent::new(
                eom.clone(),
                c,
                EventSpec {
                    direction: Direction::Either,
                    occurrence: 1,
                },
                &x,
            ));
        }
        (None, Some(map)) => event = Some(map.section_event(&x)),
        (None, None) => {}
    }
    let t_end = o.t_end;
    let method = o.method.into();
    let mut solver =
        Solver::new(method, 2 * n, Tolerances::scalar(o.tol, o.tol)).map_err(|e| bad(e.into()))?;
    solver.reset(0.0, &y0).map_err(|e| bad(e.into()))?;
    let mut sys = MultibodySystem::new(eom.clone());
    let points: Vec<(String, usize, [f64; 2])> = m
        .bodies()
        .iter()
        .enumerate()
        .flat_map(|(i, b)| {
            b.points
                .iter()
                .filter(|(pn, _)| pn != "origin")
                .map(move |(pn, p)| (format!("{}_{}", b.name, pn), i, *p))
        })
        .collect();
    let out: Option<Box<dyn Write>> = match &o.csv {
        None => None,
        Some(p) if p.as_os_str() == "-" => Some(Box::new(BufWriter::new(crate::io::stdout()))),
        Some(p) => Some(Box::new(BufWriter::new(
            File::create(p).with_context(|| format!("creating {}", p.display()))?,
        ))),
    };
    // A plain run is drawn from its own samples; a run of a search is drawn as its whole
    // gait cycle below.
    let infos = body_infos(m);
    let poser = Poser::new(m, &infos);
    let frames = (o.mcap.is_some() && map.is_none()).then(|| Frames {
        poser: &poser,
        list: Vec::new(),
    });
    let mut sampler = Sampler {
        frames,
        eom: &eom,
        points: points.iter().map(|(_, b, p)| (*b, *p)).collect(),
        dt: o.dt,
        next: 0.0,
        y: vec![0.0; 2 * n],
        out,
        ws: eom.workspace(),
        err: None,
        rows: 0,
    };
    if let Some(w) = sampler.out.as_mut() {
        let names = m.coord_names();
        let mut h = vec!["t".to_string()];
        let (q, qd) = coord_columns(&names);
        h.extend(q);
        h.extend(qd);
        h.push("energy".into());
        for (pn, _, _) in &points {
            h.push(format!("x_{pn}"));
            h.push(format!("y_{pn}"));
        }
        writeln!(w, "{}", h.join(","))?;
    }
    let e0 = eom.energy(&y0[..n], &y0[n..], &mut eom.workspace()).total();
    let result = match event.as_mut() {
        Some(ev) => solver.integrate(&mut sys, ev, t_end, &mut sampler),
        None => solver.integrate(&mut sys, &mut (), t_end, &mut sampler),
    };
    if let Some(e) = sampler.err.take() {
        return Err(e.into());
    }
    let stop =
        result.map_err(|e| coded(INTEGRATION_FAILED, anyhow!("{}: {e}", o.model.display())))?;
    let (t, y) = solver.state();
    let y = y.to_vec();
    // the final state as the last CSV row, unless it was just written
    sampler.y.copy_from_slice(&y);
    sampler.row(t);
    if let Some(w) = sampler.out.as_mut() {
        w.flush()?;
    }
    let e1 = eom.energy(&y[..n], &y[n..], &mut eom.workspace()).total();
    let mut written = None;
    if let Some(path) = &o.mcap {
        let (tr, kind) = match (&map, sampler.frames.take()) {
            (Some(mp), _) => (gait_cycle(o, mp, &x)?, "gait_cycle"),
            (None, frames) => {
                let list = frames.map(|f| f.list).unwrap_or_default();
                (
                    plain_trajectory(m, infos, vec![m.coord_names()], list, Vec::new()),
                    "simulate",
                )
            }
        };
        let info = McapInfo {
            kind,
            search: map.as_ref().map(|mp| mp.name()),
            unknowns: map.as_ref().map_or(&[], |mp| mp.unknown_names()),
            x: &x,
            parameters_set: &l.sets,
            model_text: &l.source,
            solution_json: None,
        };
        written = Some(write_mcap(path, &tr, &info));
    }
    let written = late(written);
    let st = solver.stats();
    let (stop_reason, event_time) = match stop {
        Stop::Event { t, .. } => ("event", Some(t)),
        Stop::Reached { .. } => ("t_end", None),
        _ => ("observer", None),
    };
    let summary = SimulateOutput {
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
        stats: st.into(),
        rows: sampler.rows,
        frames: written.0,
    };
    let to_stdout = o.csv.as_ref().is_some_and(|p| p.as_os_str() == "-");
    let json = serde_json::to_string_pretty(&summary)?;
    if to_stdout {
        crate::io::note!("{json}");
    } else {
        writeln!(crate::io::stdout(), "{json}")?;
    }
    written.1?;
    if o.until.is_some() && event_time.is_none() {
        return Err(coded(
            INTEGRATION_FAILED,
            anyhow!(
                "the event `{}` never fired before t = {t_end} s",
                o.until.as_deref().unwrap_or("")
            ),
        ));
    }
    Ok(SUCCESS)
}

/// The whole mirrored cycle of the half-map at `x`, sampled every `--dt`.
fn gait_cycle(
    o: &SimulateOpts,
    mp: &gaitfind_search::ModelHalfMap,
    x: &[f64],
) -> Result<Trajectory> {
    gait_trajectory(mp, x, o.dt).map_err(|e| {
        coded(
            INTEGRATION_FAILED,
            anyhow!("{}: the gait cycle at --start: {e}", o.model.display()),
        )
    })
}

/// `simulate --search NAME` for a search with several phases: the half-map through every
/// phase to the section (CSV and JSON summary), and its gait cycle for `--mcap`.
fn run_phases(
    o: &SimulateOpts,
    l: &config::Loaded,
    mp: &gaitfind_search::ModelHalfMap,
) -> Result<u8> {
    if o.until.as_deref().is_some_and(|u| u != "section") {
        return Err(coded(
            INVALID_INPUT,
            anyhow!(
                "search `{}` has {} phases: simulate runs it to its section; --until is not supported",
                mp.name(),
                mp.n_phases()
            ),
        ));
    }
    let x = search_unknowns(o, mp)?;
    let mut file;
    let mut stdout;
    let out: Option<&mut dyn Write> = match &o.csv {
        None => None,
        Some(p) if p.as_os_str() == "-" => {
            stdout = BufWriter::new(crate::io::stdout());
            Some(&mut stdout)
        }
        Some(p) => {
            file = BufWriter::new(
                File::create(p).with_context(|| format!("creating {}", p.display()))?,
            );
            Some(&mut file)
        }
    };
    let mut summary = super::simulate_phases::run(mp, &x, o.dt, out)?;
    let mut late = Ok(());
    if let Some(path) = &o.mcap {
        let tr = gait_cycle(o, mp, &x)?;
        let info = McapInfo {
            kind: "gait_cycle",
            search: Some(mp.name()),
            unknowns: mp.unknown_names(),
            x: &x,
            parameters_set: &l.sets,
            model_text: &l.source,
            solution_json: None,
        };
        late = write_mcap(path, &tr, &info).map(|f| summary.frames = Some(f));
    }
    let json = serde_json::to_string_pretty(&summary)?;
    if o.csv.as_ref().is_some_and(|p| p.as_os_str() == "-") {
        crate::io::note!("{json}");
    } else {
        writeln!(crate::io::stdout(), "{json}")?;
    }
    late?;
    Ok(SUCCESS)
}

/// `simulate --search NAME --steps N`: the gait cycle with a plastic impact at every grab.
fn run_steps(
    o: &SimulateOpts,
    l: &config::Loaded,
    map: &gaitfind_search::ModelHalfMap,
    x: &[f64],
    steps: usize,
) -> Result<u8> {
    let walk = Walk::new(map).map_err(walk_error)?;
    if x.len() != map.unknown_names().len() {
        return Err(coded(
            INVALID_INPUT,
            anyhow!(
                "--start: {} values for {} unknowns",
                x.len(),
                map.unknown_names().len()
            ),
        ));
    }
    let opts = WalkOptions {
        method: o.method.into(),
        tolerance: o.tol,
    };
    let bar = crate::progress::bar(steps as u64, o.quiet, "steps", "impacts");
    let mut obs = StepFrames::new(body_infos(map.model()), o.dt, o.mcap.is_some(), &bar);
    let report = walk.run(x, steps, &opts, &mut obs).map_err(walk_error)?;
    let impacts: Vec<ImpactOut> = report.steps.iter().map(ImpactOut::from).collect();
    let mut written = None;
    if let Some(path) = &o.mcap {
        let supports = impacts.iter().map(|i| i.position).collect();
        let tr = plain_trajectory(map.model(), obs.infos, obs.coords, obs.frames, supports);
        let info = McapInfo {
            kind: "steps",
            search: Some(map.name()),
            unknowns: map.unknown_names(),
            x,
            parameters_set: &l.sets,
            model_text: &l.source,
            solution_json: None,
        };
        written = Some(write_mcap(path, &tr, &info));
    }
    let written = late(written);
    let max_energy_loss = impacts.iter().map(|i| i.energy_loss).fold(0.0, f64::max);
    let total_energy_loss = impacts.iter().map(|i| i.energy_loss).sum();
    bar.finish_and_clear();
    let out = StepsOutput {
        schema_version: 1,
        model: map.model().name().to_string(),
        search: map.name().to_string(),
        steps,
        impacts,
        max_energy_loss,
        total_energy_loss,
        t_final: report.steps.last().map_or(0.0, |s| s.t_impact),
        stats: report.stats().into(),
        frames: written.0,
    };
    writeln!(
        crate::io::stdout(),
        "{}",
        serde_json::to_string_pretty(&out)?
    )?;
    written.1?;
    Ok(SUCCESS)
}

/// A walk's error with its exit code: a setup the file or the arguments got wrong is
/// invalid input, a step that fails is a failed integration.
fn walk_error(e: StepsError) -> anyhow::Error {
    let code = match e {
        StepsError::Integration { .. }
        | StepsError::GrabNotFound { .. }
        | StepsError::Impact { .. } => INTEGRATION_FAILED,
        _ => INVALID_INPUT,
    };
    coded(code, anyhow!("{e}"))
}

/// The progress of a walk and, for `--mcap`, its samples every `dt`, tagged with the step
/// index (each step's tree is rooted at another contact, so its coordinates are listed per
/// step).
struct StepFrames<'a> {
    infos: Vec<BodyInfo>,
    dt: f64,
    next: f64,
    y: Vec<f64>,
    record: bool,
    bar: &'a indicatif::ProgressBar,
    /// The current step's poser and energy scratch.
    stance: Option<(Poser, gaitfind_dynamics::Workspace<f64>)>,
    coords: Vec<Vec<String>>,
    frames: Vec<Frame>,
}

impl<'a> StepFrames<'a> {
    fn new(infos: Vec<BodyInfo>, dt: f64, record: bool, bar: &'a indicatif::ProgressBar) -> Self {
        Self {
            infos,
            dt,
            next: 0.0,
            y: Vec::new(),
            record,
            bar,
            stance: None,
            coords: Vec::new(),
            frames: Vec::new(),
        }
    }
}

impl WalkObserver for StepFrames<'_> {
    fn on_stance(&mut self, step: usize, model: &Model, eom: &Eom) {
        self.bar.set_position(step as u64);
        if self.record {
            self.coords.push(model.coord_names());
            self.y = vec![0.0; 2 * eom.n_coords()];
            self.stance = Some((Poser::new(model, &self.infos), eom.workspace()));
        }
    }

    fn on_step(&mut self, step: usize, eom: &Eom, dense: &DenseStep<'_>) -> ControlFlow<()> {
        let Some((poser, ws)) = self.stance.as_mut() else {
            return ControlFlow::Continue(());
        };
        while self.next <= dense.t_end() {
            if dense.eval_to(self.next, &mut self.y).is_ok() {
                let (q, qd) = self.y.split_at(eom.n_coords());
                let e = eom.energy(q, qd, ws).total();
                self.frames
                    .push(frame(eom, poser, step, self.next, &self.y, e));
            }
            self.next += self.dt;
        }
        ControlFlow::Continue(())
    }
}

/// A trajectory that is not a mirrored gait: `frames` of `model` (phase `k` has coordinates
/// `coords[k]`), with the model's own pinned support and `supports` (m).
fn plain_trajectory(
    model: &Model,
    bodies: Vec<BodyInfo>,
    coords: Vec<Vec<String>>,
    frames: Vec<Frame>,
    supports: Vec<Vec2>,
) -> Trajectory {
    let mut all: Vec<Vec2> = match model.root() {
        Root::Pinned { at } => vec![*at],
        Root::Floating => Vec::new(),
    };
    for p in supports {
        if p.iter().all(|v| v.is_finite()) && !all.contains(&p) {
            all.push(p);
        }
    }
    let surface_y = all.first().map(|s| s[1]);
    // The model hangs when its centre of mass starts below the support (point 1 is `com`).
    let com_y = frames.first().map(|f| {
        let (m, my) = bodies
            .iter()
            .zip(&f.bodies)
            .filter_map(|(b, p)| p.as_ref().map(|p| (b.mass, b.mass * p.points[1][1])))
            .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
        my / m.max(f64::MIN_POSITIVE)
    });
    let hanging = matches!((com_y, surface_y), (Some(c), Some(s)) if c < s);
    Trajectory {
        model: model.name().to_string(),
        bodies,
        coords,
        frames,
        supports: all,
        // Which support holds which frame is not tracked for simulated runs.
        phase_roots: Vec::new(),
        surface_y,
        hanging,
        mirror_x: None,
        trace: None,
    }
}

/// A file written after the run, split into what goes into the summary and the error to
/// return once the summary is out (a failed write must not cost the printed results).
fn late<T>(written: Option<Result<T>>) -> (Option<T>, Result<()>) {
    match written.transpose() {
        Ok(w) => (w, Ok(())),
        Err(e) => (None, Err(e)),
    }
}

/// Checks before the run that `--svg`, `--mcap` and `--csv` can be written.
fn outputs(o: &SimulateOpts) -> Result<()> {
    if let Some(d) = &o.svg {
        crate::limits::writable_dir("--svg", d)?;
    }
    for (flag, f) in [("--mcap", &o.mcap), ("--csv", &o.csv)] {
        if let Some(f) = f {
            crate::limits::writable_file(flag, f)?;
        }
    }
    Ok(())
}
