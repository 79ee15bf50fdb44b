//! `gaitfind simulate --search NAME --steps N`: the gait cycle walked with
//! [`gaitfind_search::Walk`], a plastic impact at every grab; its JSON summary lists the
//! impacts, and `--mcap` gets the samples of every step.

use std::io::Write;
use std::ops::ControlFlow;

use anyhow::Result;
use gaitfind_dynamics::ode::DenseStep;
use gaitfind_dynamics::{Eom, Model};
use gaitfind_search::trajectory::{body_infos, BodyInfo, Frame, Poser};
use gaitfind_search::{ModelHalfMap, Walk, WalkObserver, WalkOptions};

use super::common::{frame, late, plain_trajectory};
use crate::config::simulate::{walk_error, SimulateConfig};
use crate::error::SUCCESS;
use crate::output::mcap::write_mcap;
use crate::output::schema::{ImpactOut, StepsOutput};

/// `simulate --search NAME --steps N`: the gait cycle with a plastic impact at every grab.
pub fn run(c: &SimulateConfig, map: &ModelHalfMap, x: &[f64], steps: usize) -> Result<u8> {
    let walk = Walk::new(map).map_err(walk_error)?;
    let opts = WalkOptions {
        method: c.method,
        tolerance: c.tol,
    };
    let bar = crate::progress::bar(steps as u64, c.quiet, "steps", "impacts");
    let mut obs = StepFrames::new(body_infos(map.model()), c.dt, c.mcap.is_some(), &bar);
    let report = walk.run(x, steps, &opts, &mut obs).map_err(walk_error)?;
    let impacts: Vec<ImpactOut> = report.steps.iter().map(ImpactOut::from).collect();
    let mut written = None;
    if let Some(path) = &c.mcap {
        let supports = impacts.iter().map(|i| i.position).collect();
        let tr = plain_trajectory(map.model(), obs.infos, obs.coords, obs.frames, supports);
        let info = super::common::mcap_info(c, "steps", Some(map), x);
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
    growth_note(&walk, x, steps, &opts);
    Ok(SUCCESS)
}

/// The predicted growth of a perturbation per step, the largest Floquet multiplier of the
/// full cycle (docs/physics.md §10.1), next to the growth measured by walking the gait's
/// post-grab state (refined onto the orbit) and a copy perturbed by 1e-10 through `steps`
/// cycles, `|δ_k| / |δ_{k−1}|` per step, and the linear prediction for the same
/// perturbation, `|DP^k δ| / |DP^(k−1) δ|`. On stderr.
fn growth_note(walk: &Walk<'_>, x: &[f64], steps: usize, opts: &WalkOptions) {
    let orbit = match walk.cycle_orbit(x, opts) {
        Ok(o) => o,
        Err(e) => {
            crate::io::note!("growth per step: not predicted: {e}");
            return;
        }
    };
    let predicted = walk.floquet_of(&orbit.cycle).map(|f| f.max_modulus());
    let measured = walk.perturbation_growth(x, &orbit, steps, 1e-10, opts);
    match (predicted, measured) {
        (Ok(p), Ok(g)) if steps > 0 => {
            let list = |v: &[f64]| {
                v.iter()
                    .map(|a| format!("{a:.6}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            crate::io::note!(
                "growth per step: predicted |λ|max = {p:.6} (largest Floquet multiplier of the full cycle); a 1e-10 perturbation of the post-grab state (on the orbit to {:.1e}) grows per step by {} (measured), {} (linearised, same perturbation)",
                orbit.closure_after,
                list(&g.measured),
                list(&g.predicted)
            );
        }
        (Ok(p), Ok(_)) => crate::io::note!("growth per step: predicted |λ|max = {p:.6}"),
        (Ok(p), Err(e)) => {
            crate::io::note!("growth per step: predicted |λ|max = {p:.6}; not measured: {e}");
        }
        (Err(e), _) => crate::io::note!("growth per step: not predicted: {e}"),
    }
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
