//! [`ModelHalfMap`] as a [`HalfMap`]: residuals at the section, and the grid's
//! coordinates (the unknowns, or a phase and an energy) mapped to unknowns.

use std::ops::ControlFlow;

use gaitfind_dynamics::ode::{DenseStep, IntegrateError, Method};

use super::model::ModelHalfMap;
use super::pair::BATCH;
use super::phases::PhaseObserver;
use super::problem::{check_len, Crossing, HalfMap, PointFailure};
use super::workspace::HalfMapWorkspace;
use crate::quantity::{Compiled, Inputs};
use crate::spec::GridKind;

/// Stops a run after the first accepted step that ends beyond `t_limit` without the
/// phase's exit (an exit inside the step ends the run first, the integrator's rule).
struct TimeLimit {
    t_limit: f64,
    passed: bool,
}

impl PhaseObserver for TimeLimit {
    fn on_phase_step(&mut self, _phase: usize, dense: &DenseStep<'_>) -> ControlFlow<()> {
        if dense.t_end() > self.t_limit {
            self.passed = true;
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}

/// `run` with a [`TimeLimit`] at `t_limit` as its observer: `run`'s result, or
/// [`PointFailure::TooLate`] when the limit stopped it. The observer only reads the steps,
/// so a run it lets finish is the run without it.
fn limited(
    t_limit: f64,
    run: impl FnOnce(&mut TimeLimit) -> Result<Crossing, PointFailure>,
) -> Result<Crossing, PointFailure> {
    let mut limit = TimeLimit {
        t_limit,
        passed: false,
    };
    match run(&mut limit) {
        Err(PointFailure::EventNotFound { .. }) if limit.passed => {
            Err(PointFailure::TooLate { t_limit })
        }
        c => c,
    }
}

impl ModelHalfMap {
    /// [`run_rest`](Self::run_rest) that gives up as [`HalfMap::eval_until`] does.
    pub(super) fn run_rest_until(
        &self,
        first: usize,
        t: f64,
        x: &[f64],
        ws: &mut HalfMapWorkspace,
        t_limit: f64,
    ) -> Result<Crossing, PointFailure> {
        limited(t_limit, |obs| self.run_from(first, t, x, ws, obs))
    }
}

impl HalfMap for ModelHalfMap {
    type Workspace = HalfMapWorkspace;

    fn n_unknowns(&self) -> usize {
        self.unknown_names.len()
    }
    fn n_conditions(&self) -> usize {
        if self.step.is_some() {
            self.unknown_names.len()
        } else {
            self.conditions.len()
        }
    }
    fn workspace(&self) -> HalfMapWorkspace {
        self.new_workspace()
    }

    fn eval(
        &self,
        x: &[f64],
        r: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        check_len("r", self.n_conditions(), r.len())?;
        let c = self.run(x, ws)?;
        self.residuals(c.t, x, r, ws)?;
        Ok(c)
    }

    fn eval_until(
        &self,
        x: &[f64],
        r: &mut [f64],
        ws: &mut HalfMapWorkspace,
        t_limit: f64,
    ) -> Result<Crossing, PointFailure> {
        check_len("r", self.n_conditions(), r.len())?;
        let c = limited(t_limit, |obs| self.run_traced(x, ws, obs))?;
        self.residuals(c.t, x, r, ws)?;
        Ok(c)
    }

    fn eval2(
        &self,
        x: [&[f64]; 2],
        r: [&mut [f64]; 2],
        ws: &mut HalfMapWorkspace,
    ) -> [Result<Crossing, PointFailure>; 2] {
        self.eval_pair(x, r, ws)
    }

    /// The width of unknown `i`'s range where the spec gives one and scans the unknowns
    /// (`grid.kind = "unknowns"`), else infinite.
    fn step_scale(&self, i: usize) -> f64 {
        let spec = self.spec();
        match (spec.grid.kind, spec.unknowns.get(i).and_then(|u| u.range)) {
            (crate::spec::GridKind::Unknowns, Some([lo, hi])) if hi > lo => hi - lo,
            _ => f64::INFINITY,
        }
    }

    fn lanes(&self) -> usize {
        ModelHalfMap::lanes(self)
    }

    fn eval4(
        &self,
        x: [&[f64]; 4],
        r: [&mut [f64]; 4],
        ws: &mut HalfMapWorkspace,
    ) -> [Result<Crossing, PointFailure>; 4] {
        self.eval_quad(x, r, ws)
    }

    fn batch(&self) -> usize {
        if self.paired && matches!(self.method(), Method::Dopri5 | Method::Dop853) {
            BATCH
        } else {
            ModelHalfMap::lanes(self)
        }
    }

    fn eval_many(
        &self,
        x: &[&[f64]],
        r: &mut [&mut [f64]],
        ws: &mut HalfMapWorkspace,
    ) -> Vec<Result<Crossing, PointFailure>> {
        self.eval_lanes(x, None, r, ws)
    }

    fn eval_many_until(
        &self,
        x: &[&[f64]],
        t_limit: &[f64],
        r: &mut [&mut [f64]],
        ws: &mut HalfMapWorkspace,
    ) -> Vec<Result<Crossing, PointFailure>> {
        assert_eq!(x.len(), t_limit.len(), "one limit per point");
        self.eval_lanes(x, Some(t_limit), r, ws)
    }

    fn eval_jacobian(
        &self,
        x: &[f64],
        r: &mut [f64],
        jac: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        self.jacobian_to(x, r, jac, ws)
    }

    /// A step map's multipliers (of `P` on the section), or for a half-map with a
    /// `[search.NAME.steps]` table those of the full cycle under its grab rule
    /// (`steps::cycle`); `None` otherwise.
    fn floquet(
        &self,
        x: &[f64],
        ws: &mut HalfMapWorkspace,
    ) -> Option<Result<crate::floquet::Floquet, PointFailure>> {
        if let Some(st) = &self.step {
            return Some(self.step_floquet(st, x, ws));
        }
        self.cycle_floquet(x)
    }

    fn grid_to_unknowns(
        &self,
        g: &[f64],
        x: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<(), PointFailure> {
        match self.spec.grid.kind {
            GridKind::Unknowns => {
                x.copy_from_slice(g);
                Ok(())
            }
            GridKind::PhaseEnergy => {
                let e_ref = self.energy_ref.expect("invariant: checked in new()");
                let (phi, e) = (g[0], g[1]);
                x[0] = phi.cos();
                x[1] = phi.sin();
                // Rates are linear in the unknowns: scale the direction to the energy.
                self.start_state_to(x, &mut ws.y0, None, &mut ws.buf, &mut ws.grad)?;
                let nc = self.eom.n_coords();
                let (q, qd) = ws.y0.split_at(nc);
                let ke = self.eom.energy(q, qd, &mut ws.wsf).kinetic;
                if !(ke > 0.0) || !(e >= 0.0) {
                    return Err(PointFailure::Grid {
                        reason: "direction carries no kinetic energy or energy is negative",
                    });
                }
                let s = (e * e_ref / ke).sqrt();
                x[0] *= s;
                x[1] *= s;
                Ok(())
            }
        }
    }
}

impl ModelHalfMap {
    /// The conditions at the section state of the last run into `r`.
    pub(super) fn residuals(
        &self,
        t: f64,
        x: &[f64],
        r: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<(), PointFailure> {
        if let Some(st) = &self.step {
            return self.step_residuals(st, t, x, r, ws);
        }
        let eom = self.last_eom();
        let n = eom.n_coords();
        let need_acc = self.conditions.iter().any(Compiled::needs_accel);
        let qdd = if need_acc {
            let (q, qd) = ws.end.split_at(n);
            eom.qdd_to(q, qd, &mut ws.qdd[..n], &mut ws.wsf)
                .map_err(|e| PointFailure::Integration(IntegrateError::Rhs { t, source: e }))?;
            Some(&ws.qdd[..n])
        } else {
            None
        };
        let inp = Inputs {
            t,
            x,
            y: &ws.end,
            qdd,
        };
        for (i, c) in self.conditions.iter().enumerate() {
            r[i] = c.eval(eom, &inp, &mut ws.buf);
            if !r[i].is_finite() {
                return Err(PointFailure::NonFiniteResidual { index: i });
            }
        }
        Ok(())
    }

    /// Evaluates `c` at the section state of the last run, with `x` the unknowns.
    pub(crate) fn eval_at_end(
        &self,
        c: &Compiled,
        t: f64,
        x: &[f64],
        ws: &mut HalfMapWorkspace,
    ) -> f64 {
        let eom = self.last_eom();
        let n = eom.n_coords();
        let qdd = if c.needs_accel() {
            let (q, qd) = ws.end.split_at(n);
            eom.qdd_to(q, qd, &mut ws.qdd[..n], &mut ws.wsf)
                .ok()
                .map(|_| &ws.qdd[..n])
        } else {
            None
        };
        let inp = Inputs {
            t,
            x,
            y: &ws.end,
            qdd,
        };
        c.eval(eom, &inp, &mut ws.buf)
    }
}
