//! The Jacobian of the conditions with respect to the unknowns, from the variational
//! equations integrated alongside the state ([`VariationalSystem`]) and corrected for the
//! moving event time:
//!
//! ```text
//! dy(t*)/dx = Φ(t*) + f(y*) · dt*/dx,     dt*/dx = −(∇g·Φ + ∂g/∂x) / ġ(y*)
//! dr/dx     = ∇r · dy(t*)/dx + ∂r/∂t · dt*/dx + ∂r/∂x
//! ```
//!
//! with every `∇(·)·v` an exact directional derivative ([`Compiled::eval_dual`]). At a
//! phase's exit the columns carry over through the derivative of the state transfer.
//!
//! ## Reference
//! Parker & Chua, *Practical Numerical Algorithms for Chaotic Systems*, Springer 1989,
//! §3.3 (shooting with variational equations and Poincaré sections).

use gaitfind_dynamics::ode::{IntegrateError, OdeSystem, Solver, Stop, Tolerances};
use gaitfind_dynamics::{Dual, VariationalSystem};

use super::model::ModelHalfMap;
use super::problem::{check_len, Crossing, HalfMap, PointFailure};
use super::workspace::HalfMapWorkspace;
use crate::quantity::{Compiled, Inputs};

impl ModelHalfMap {
    /// [`HalfMap::eval_jacobian`]: the state runs with its variational equations through
    /// every phase, each exit time's derivative moves the columns along the flow, and the
    /// conditions are differentiated at the section.
    pub(super) fn jacobian_to(
        &self,
        x: &[f64],
        r: &mut [f64],
        jac: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        let nu = self.n_unknowns();
        check_len("x", nu, x.len())?;
        check_len("r", self.n_conditions(), r.len())?;
        check_len("jac", self.n_conditions() * nu, jac.len())?;
        let t_max = self.spec.section.t_max;
        let mut dt_total = vec![0.0; nu];
        let mut t = 0.0;
        for k in 0..self.phases.len() {
            let eom = self.phases[k].eom.clone();
            let d = 2 * eom.n_coords();
            if ws.phases[k].vsolver.is_none() {
                let vs = VariationalSystem::new(eom.clone(), nu);
                let tol = Tolerances::scalar(self.tol, self.tol);
                let sv = Solver::new(self.method(), vs.dim(), tol)?;
                ws.phases[k].vsolver = Some((sv, vs));
            }
            // Initial state and sensitivity columns of this phase.
            if k == 0 {
                let (y0, phi0) = ws.yv.split_at_mut(d);
                self.start_state_to(x, y0, Some(&mut phi0[..d * nu]), &mut ws.buf, &mut ws.grad)?;
                ws.y0.copy_from_slice(y0);
            } else {
                let prev = ws.end.clone();
                let mut y = vec![0.0; d];
                self.transfer_to(k, &prev, &mut y);
                ws.yv[..d].copy_from_slice(&y);
                let tangents = std::mem::take(&mut ws.tangents);
                let mut col = vec![0.0; d];
                for (c, tan) in tangents.iter().enumerate() {
                    self.transfer_tangent(k, &prev, tan, &mut col, ws);
                    ws.yv[d * (c + 1)..d * (c + 2)].copy_from_slice(&col);
                }
                ws.tangents = tangents;
            }
            let len = d * (1 + nu);
            let pw = &mut ws.phases[k];
            pw.event.x.copy_from_slice(x);
            if pw.event.cannot_occur(t, &ws.yv[..d]) {
                return Err(PointFailure::ExitUnreachable { phase: k });
            }
            let (solver, vsys) = pw.vsolver.as_mut().expect("invariant: created above");
            solver.reset(t, &ws.yv[..len])?;
            match solver.integrate(vsys, &mut pw.event, t_max, &mut ())? {
                Stop::Event { t: te, .. } => t = te,
                _ => return Err(PointFailure::EventNotFound { t_max }),
            }
            let state = solver.state().1[..len].to_vec();
            ws.end.clear();
            ws.end.extend_from_slice(&state[..d]);
            // f(y*) and the exit event's rate ġ = ∇g·f + ∂g/∂t.
            let mut f = vec![0.0; d];
            pw.sys
                .rhs(t, &state[..d], &mut f)
                .map_err(|e| PointFailure::Integration(IntegrateError::Rhs { t, source: e }))?;
            let exit = self.phases[k].exit.clone();
            let yend = state[..d].to_vec();
            let gdot =
                self.derivative_on(&self.phases[k].qeom, &exit, t, x, &yend, &f, 1.0, None, ws)?;
            if !(gdot.abs() > 1e-300) || !gdot.is_finite() {
                return Err(PointFailure::TangentialCrossing { rate: gdot });
            }
            for col in 0..nu {
                let phi = &state[d * (col + 1)..d * (col + 2)];
                let gphi = self.derivative_on(
                    &self.phases[k].qeom,
                    &exit,
                    t,
                    x,
                    &yend,
                    phi,
                    dt_total[col],
                    Some(col),
                    ws,
                )?;
                let dtau = -gphi / gdot;
                dt_total[col] += dtau;
                let tan = &mut ws.tangents[col];
                tan.clear();
                tan.extend((0..d).map(|i| phi[i] + f[i] * dtau));
            }
        }
        self.residuals(t, x, r, ws)?;
        if let Some(st) = &self.step {
            self.step_jacobian(st, t, x, &dt_total, jac, ws)?;
            return Ok(Crossing { t });
        }
        let kl = self.phases.len() - 1;
        let yend = ws.end.clone();
        for col in 0..nu {
            let tan = ws.tangents[col].clone();
            for (i, c) in self.conditions.iter().enumerate() {
                jac[i * nu + col] = self.derivative_on(
                    &self.phases[kl].qeom,
                    c,
                    t,
                    x,
                    &yend,
                    &tan,
                    dt_total[col],
                    Some(col),
                    ws,
                )?;
            }
        }
        Ok(Crossing { t })
    }

    /// Directional derivative of `c`, compiled for the tree of `eom` (a phase's
    /// unconstrained equations), at the state `y` along (`tangent_y`, `dt`, unit vector
    /// `dxcol` in the unknowns).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn derivative_on(
        &self,
        eom: &gaitfind_dynamics::Eom,
        c: &Compiled,
        t: f64,
        x: &[f64],
        y: &[f64],
        tangent_y: &[f64],
        dt: f64,
        dxcol: Option<usize>,
        ws: &mut HalfMapWorkspace,
    ) -> Result<f64, PointFailure> {
        let n = eom.n_coords();
        for i in 0..2 * n {
            ws.dy[i] = Dual::new(y[i], tangent_y[i]);
        }
        for (j, v) in x.iter().enumerate() {
            ws.dx[j] = Dual::new(*v, if Some(j) == dxcol { 1.0 } else { 0.0 });
        }
        let qdd = if c.needs_accel() {
            let (q, qd) = ws.dy[..2 * n].split_at(n);
            eom.qdd_to(q, qd, &mut ws.dqdd[..n], &mut ws.wsd)
                .map_err(|e| PointFailure::Integration(IntegrateError::Rhs { t, source: e }))?;
            Some(&ws.dqdd[..n])
        } else {
            None
        };
        let inp = Inputs {
            t: Dual::new(t, dt),
            x: &ws.dx,
            y: &ws.dy[..2 * n],
            qdd,
        };
        Ok(c.eval_dual(eom, &inp, &mut ws.dbuf, &mut ws.buf).eps)
    }
}
