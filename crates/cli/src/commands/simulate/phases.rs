//! `gaitfind simulate --search NAME` for a search with several phases (release and flight,
//! double stance): the half-map from its start state through every phase to the section,
//! written as CSV with one column per coordinate of any phase.

use std::io::Write;
use std::ops::ControlFlow;

use anyhow::{anyhow, Result};
use gaitfind_dynamics::ode::DenseStep;
use gaitfind_search::trajectory::{body_infos, BodyInfo, EveryDt, Poser};
use gaitfind_search::{HalfMap, ModelHalfMap, PhaseObserver};

use crate::config::simulate::SimulateConfig;
use crate::error::{coded, INTEGRATION_FAILED, SUCCESS};
use crate::output::csv::coord_columns;
use crate::output::mcap::write_mcap;
use crate::output::schema::SimulateOutput;

/// Writes CSV rows of the phases' steps every `dt`.
struct PhaseCsv<'a, 'w> {
    map: &'a ModelHalfMap,
    posers: Vec<Poser>,
    infos: Vec<BodyInfo>,
    /// The union of the phases' coordinate names, in first-seen order.
    coords: Vec<String>,
    every: EveryDt,
    out: Option<&'w mut dyn Write>,
    err: Option<std::io::Error>,
    rows: usize,
    /// Time of the last row written (s).
    last_t: Option<f64>,
}

impl PhaseCsv<'_, '_> {
    fn header(&self) -> String {
        let mut h = vec!["t".to_string(), "phase".to_string()];
        let (q, qd) = coord_columns(&self.coords);
        h.extend(q);
        h.extend(qd);
        h.push("energy".into());
        for b in &self.infos {
            for p in b.points.iter().filter(|p| *p != "origin") {
                h.push(format!("x_{}_{p}", b.name));
                h.push(format!("y_{}_{p}", b.name));
            }
        }
        h.join(",")
    }

    fn row(&mut self, phase: usize, t: f64, y: &[f64]) {
        let eom = self.map.phase_eom(phase);
        let names = self.map.phase_model(phase).coord_names();
        let n = names.len();
        let (q, qd) = y[..2 * n].split_at(n);
        let cell = |v: &[f64], c: &String| {
            names
                .iter()
                .position(|m| m == c)
                .map_or(String::new(), |i| v[i].to_string())
        };
        let mut line = vec![t.to_string(), phase.to_string()];
        line.extend(self.coords.iter().map(|c| cell(q, c)));
        line.extend(self.coords.iter().map(|c| cell(qd, c)));
        line.push(eom.energy(q, qd, &mut eom.workspace()).total().to_string());
        let poses = self.posers[phase].pose(eom, q, qd);
        for (b, pose) in self.infos.iter().zip(&poses) {
            for (k, _) in b.points.iter().enumerate().filter(|(_, p)| *p != "origin") {
                match pose {
                    Some(pose) => {
                        line.push(pose.points[k][0].to_string());
                        line.push(pose.points[k][1].to_string());
                    }
                    None => line.extend([String::new(), String::new()]),
                }
            }
        }
        if let Some(w) = self.out.as_mut() {
            if let Err(e) = writeln!(w, "{}", line.join(",")) {
                self.err = Some(e);
            }
        }
        self.rows += 1;
        self.last_t = Some(t);
    }
}

impl PhaseObserver for PhaseCsv<'_, '_> {
    fn on_phase_step(&mut self, phase: usize, dense: &DenseStep<'_>) -> ControlFlow<()> {
        let mut every = std::mem::take(&mut self.every);
        every.sample(dense, |t, y| self.row(phase, t, y));
        self.every = every;
        if self.err.is_some() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}

/// `simulate --search NAME` for a search with several phases: the half-map through every
/// phase to the section (CSV and JSON summary), and its gait cycle for `--mcap`.
pub fn run(c: &SimulateConfig, map: &ModelHalfMap, x: &[f64]) -> Result<u8> {
    let mut out = super::common::csv_out(c)?;
    let out = out.as_mut().map(|w| w.as_mut() as &mut dyn Write);
    let mut summary = trace(map, x, c.dt, out)?;
    let mut late = Ok(());
    if let Some(path) = &c.mcap {
        let tr = super::common::gait_cycle(c, map, x)?;
        let info = super::common::mcap_info(c, "gait_cycle", Some(map), x);
        late = write_mcap(path, &tr, &info).map(|f| summary.frames = Some(f));
    }
    super::common::print_summary(c, &summary)?;
    late?;
    Ok(SUCCESS)
}

/// Runs the half-map of `map` at `x`, writing the trajectory to `out` (if any) every `dt`;
/// returns the JSON summary.
///
/// # Errors
/// The half-map failing (exit code 3) or writing the CSV.
fn trace(
    map: &ModelHalfMap,
    x: &[f64],
    dt: f64,
    out: Option<&mut dyn Write>,
) -> Result<SimulateOutput> {
    let infos = body_infos(map.model());
    let np = map.n_phases();
    let mut coords: Vec<String> = Vec::new();
    for k in 0..np {
        for c in map.phase_model(k).coord_names() {
            if !coords.contains(&c) {
                coords.push(c);
            }
        }
    }
    let mut csv = PhaseCsv {
        map,
        posers: (0..np)
            .map(|k| Poser::new(map.phase_model(k), &infos))
            .collect(),
        infos,
        coords,
        every: EveryDt::new(dt),
        out,
        err: None,
        rows: 0,
        last_t: None,
    };
    let h = csv.header();
    if let Some(w) = csv.out.as_mut() {
        writeln!(w, "{h}")?;
    }
    let mut ws = map.workspace();
    let run = map.run_traced(x, &mut ws, &mut csv);
    if let Some(e) = csv.err.take() {
        return Err(e.into());
    }
    let crossing = run.map_err(|e| {
        coded(
            INTEGRATION_FAILED,
            anyhow!("search `{}` at {x:?}: {e}", map.name()),
        )
    })?;
    let end = ws.end_state().to_vec();
    if csv.last_t.is_none_or(|t| t < crossing.t - 1e-12) {
        csv.row(np - 1, crossing.t, &end);
    }
    if let Some(w) = csv.out.as_mut() {
        w.flush()?;
    }
    let e = |k: usize, y: &[f64]| {
        let eom = map.phase_eom(k);
        let n = eom.n_coords();
        eom.energy(&y[..n], &y[n..2 * n], &mut eom.workspace())
            .total()
    };
    let e0 = e(0, ws.start_state());
    let e1 = e(np - 1, &end);
    let last = map.phase_model(np - 1);
    let n = last.n_coords();
    let st = ws.stats();
    Ok(SimulateOutput {
        schema_version: 1,
        model: map.model().name().to_string(),
        coordinates: last.coord_names(),
        stop: "event".into(),
        t_final: crossing.t,
        event_time: Some(crossing.t),
        q: end[..n].to_vec(),
        qd: end[n..2 * n].to_vec(),
        energy_start: e0,
        energy_end: e1,
        energy_drift: (e1 - e0) / e0.abs().max(1e-300),
        stats: st.into(),
        rows: csv.rows,
        frames: None,
    })
}
