//! Running a half-map through its phases: each phase integrates its own tree (as held,
//! with its locked bodies) to its exit event, and the state carries over into the next
//! phase's coordinates (same body angles, the new root point's position from the old
//! kinematics). [`PhaseObserver`] sees every accepted step, tagged with its phase.

use std::ops::ControlFlow;

use gaitfind_dynamics::ode::{DenseStep, StepObserver, Stop};
use gaitfind_dynamics::Dual;

use super::model::{ModelHalfMap, Transfer};
use super::problem::{Crossing, PointFailure};
use super::workspace::HalfMapWorkspace;

/// Receives every accepted step of a multi-phase half-map run, tagged with the phase.
pub trait PhaseObserver {
    /// Called after each accepted step of phase `phase` (the view ends at the phase's exit
    /// event in the step that meets it). Returning [`ControlFlow::Break`] aborts the run.
    fn on_phase_step(&mut self, phase: usize, dense: &DenseStep<'_>) -> ControlFlow<()>;
}

/// Passes the first phase's steps to a plain [`StepObserver`].
struct FirstPhase<'a, O>(&'a mut O);

impl<O: StepObserver> PhaseObserver for FirstPhase<'_, O> {
    fn on_phase_step(&mut self, phase: usize, dense: &DenseStep<'_>) -> ControlFlow<()> {
        if phase == 0 {
            self.0.on_step(dense)
        } else {
            ControlFlow::Continue(())
        }
    }
}

/// A [`PhaseObserver`] seen by the integrator of one phase.
struct Tagged<'a, O> {
    phase: usize,
    inner: &'a mut O,
}

impl<O: PhaseObserver> StepObserver for Tagged<'_, O> {
    fn on_step(&mut self, dense: &DenseStep<'_>) -> ControlFlow<()> {
        self.inner.on_phase_step(self.phase, dense)
    }
}

impl ModelHalfMap {
    /// Runs the half-map at `x` without observing it.
    pub(super) fn run(
        &self,
        x: &[f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        self.run_observed(x, ws, &mut ())
    }

    /// [`run_from`](Self::run_from) without observing it, as [`run`](Self::run) would.
    pub(super) fn run_rest(
        &self,
        first: usize,
        t: f64,
        x: &[f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        self.run_from(first, t, x, ws, &mut FirstPhase(&mut ()))
    }

    /// The state at the start of phase `k` from the state `prev` at the end of phase
    /// `k − 1` into `out`.
    pub(super) fn transfer_to(&self, k: usize, prev: &[f64], out: &mut [f64]) {
        let pe = &self.phases[k - 1].eom;
        let np = pe.n_coords();
        let n = self.phases[k].eom.n_coords();
        let (q, qd) = prev[..2 * np].split_at(np);
        for (i, tr) in self.phases[k].transfer.iter().enumerate() {
            match *tr {
                Transfer::Coord(j) => {
                    out[i] = q[j];
                    out[n + i] = qd[j];
                }
                Transfer::Base { body, local, axis } => {
                    let [pos, vel, _] = pe.point_pva(body, local, q, qd, None);
                    out[i] = pos[axis];
                    out[n + i] = vel[axis];
                }
            }
        }
    }

    /// The derivative of [`transfer_to`](Self::transfer_to) along `dprev` into `out`.
    pub(super) fn transfer_tangent(
        &self,
        k: usize,
        prev: &[f64],
        dprev: &[f64],
        out: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) {
        let pe = &self.phases[k - 1].eom;
        let np = pe.n_coords();
        let n = self.phases[k].eom.n_coords();
        for i in 0..2 * np {
            ws.dy[i] = Dual::new(prev[i], dprev[i]);
        }
        let (q, qd) = ws.dy[..2 * np].split_at(np);
        for (i, tr) in self.phases[k].transfer.iter().enumerate() {
            match *tr {
                Transfer::Coord(j) => {
                    out[i] = dprev[j];
                    out[n + i] = dprev[np + j];
                }
                Transfer::Base { body, local, axis } => {
                    let [pos, vel, _] = pe.point_pva(body, local, q, qd, None);
                    out[i] = pos[axis].eps;
                    out[n + i] = vel[axis].eps;
                }
            }
        }
    }

    /// Runs the half-map at `x`, passing every accepted step of the first phase to `obs`;
    /// the section state is then in [`HalfMapWorkspace::end_state`].
    ///
    /// # Errors
    /// As [`HalfMap::eval`](super::HalfMap::eval).
    pub fn run_observed<O: StepObserver>(
        &self,
        x: &[f64],
        ws: &mut HalfMapWorkspace,
        obs: &mut O,
    ) -> Result<Crossing, PointFailure> {
        self.run_traced(x, ws, &mut FirstPhase(obs))
    }

    /// Runs the half-map at `x`, passing every accepted step of every phase to `obs` with
    /// the phase's index (the state in a step is in that phase's coordinates, see
    /// [`phase_model`](Self::phase_model)).
    ///
    /// # Errors
    /// As [`HalfMap::eval`](super::HalfMap::eval).
    pub fn run_traced<O: PhaseObserver>(
        &self,
        x: &[f64],
        ws: &mut HalfMapWorkspace,
        obs: &mut O,
    ) -> Result<Crossing, PointFailure> {
        self.check_tolerance()?;
        self.start_state_to(x, &mut ws.y0, None, &mut ws.buf, &mut ws.grad)?;
        ws.phase_times.clear();
        self.run_from(0, 0.0, x, ws, obs)
    }

    /// The phases from `first` on at `x`, from time `t`: phase 0 starts at the start state
    /// [`HalfMapWorkspace::start_state`], a later one from the end state of the phase
    /// before it in [`HalfMapWorkspace::end_state`] (whose end times, those of the phases
    /// before `first`, are in [`HalfMapWorkspace::phase_times`]). With `first` the number
    /// of phases the run is complete and the crossing is at `t`.
    pub(super) fn run_from<O: PhaseObserver>(
        &self,
        first: usize,
        mut t: f64,
        x: &[f64],
        ws: &mut HalfMapWorkspace,
        obs: &mut O,
    ) -> Result<Crossing, PointFailure> {
        let t_max = self.spec.section.t_max;
        for k in first..self.phases.len() {
            let d = 2 * self.phases[k].eom.n_coords();
            if k == 0 {
                ws.cur[..d].copy_from_slice(&ws.y0);
            } else {
                // Disjoint fields: no copy of the previous phase's end state is needed.
                self.transfer_to(k, &ws.end, &mut ws.cur);
            }
            let pw = &mut ws.phases[k];
            pw.event.x.copy_from_slice(x);
            if pw.event.cannot_occur(t, &ws.cur[..d]) {
                return Err(PointFailure::ExitUnreachable { phase: k });
            }
            pw.solver.reset(t, &ws.cur[..d])?;
            let mut tagged = Tagged {
                phase: k,
                inner: obs,
            };
            let stop = pw
                .solver
                .integrate(&mut pw.sys, &mut pw.event, t_max, &mut tagged)?;
            match stop {
                Stop::Event { t: te, .. } => t = te,
                _ => return Err(PointFailure::EventNotFound { t_max }),
            }
            ws.phase_times.push(t);
            let (_, y) = pw.solver.state();
            ws.end.clear();
            ws.end.extend_from_slice(&y[..d]);
        }
        Ok(Crossing { t })
    }
}
