//! The full cycle of a gait walked by its `[search.NAME.steps]` table, linearised: from the
//! state just after a grab, the flow to the next grab event (armed `after` seconds in), the
//! plastic impact at the next contact, and the relabelling that maps the re-rooted tree back
//! onto the original one (docs/physics.md §10). Its Jacobian
//!
//! ```text
//! DP = R · DΔ(y⁻) · (I − f⁻ ∇gᵀ / (∇g·f⁻)) · Φ(t*)
//! ```
//!
//! (R the relabelling, DΔ the exact impact Jacobian, the bracket the event time's
//! dependence on the start state, Φ the variational equations' transition matrix) has the
//! gait's Floquet multipliers as eigenvalues.

use std::sync::Arc;

use gaitfind_dynamics::ode::{Direction, OdeSystem, Solver, Stop, Tolerances};
use gaitfind_dynamics::{
    plastic_impact_jacobian, Dual, Eom, Model, MultibodySystem, Root, VariationalSystem,
};

use super::{StepsError, Walk, WalkOptions};
use crate::quantity::{Compiled, Inputs};
use crate::{Floquet, ModelHalfMap, PointFailure};

impl ModelHalfMap {
    /// [`HalfMap::floquet`](crate::HalfMap::floquet) of a search with a
    /// `[search.NAME.steps]` table: [`Walk::floquet`] at tolerance 1e-12 (DOPRI5).
    pub(crate) fn cycle_floquet(&self, x: &[f64]) -> Option<Result<Floquet, PointFailure>> {
        self.spec().steps.as_ref()?;
        let opts = WalkOptions {
            tolerance: 1e-12,
            ..WalkOptions::default()
        };
        let floquet = Walk::new(self).and_then(|w| w.floquet(x, &opts));
        Some(floquet.map_err(|e| PointFailure::Floquet {
            reason: e.to_string(),
        }))
    }
}

/// How the tree re-rooted at a grab plays the original tree: body `b` of the re-rooted
/// tree takes the place of body `body[b]` of the original, its angle shifted by
/// `offset[b]` (`θ_original[body[b]] = θ_rerooted[b] + offset[b]`; rates carry over). The
/// two contacts' bodies swap, every other body stays; the offsets align each body's frame
/// with that of the body it plays (π where a link's axis runs the other way, as for a
/// brachiator's arms).
#[derive(Debug, Clone, PartialEq)]
pub struct Relabelling {
    /// Per body of the re-rooted tree, the body of the original tree it plays.
    pub body: Vec<usize>,
    /// Per body of the re-rooted tree, the angle added to it (rad).
    pub offset: Vec<f64>,
}

impl Relabelling {
    /// A re-rooted tree's state `[θ, θ̇]` in the original tree's coordinates.
    pub fn apply(&self, y: &[f64]) -> Vec<f64> {
        let nb = self.body.len();
        let mut out = vec![0.0; 2 * nb];
        for (b, &o) in self.body.iter().enumerate() {
            out[o] = y[b] + self.offset[b];
            out[nb + o] = y[nb + b];
        }
        out
    }

    /// A tangent vector of the re-rooted tree (a velocity or a state perturbation) in the
    /// original tree's coordinates: [`Relabelling::apply`] without the offsets.
    pub fn permute(&self, v: &[f64]) -> Vec<f64> {
        let nb = self.body.len();
        let mut out = vec![0.0; 2 * nb];
        for (b, &o) in self.body.iter().enumerate() {
            out[o] = v[b];
            out[nb + o] = v[nb + b];
        }
        out
    }

    /// The derivative of [`Relabelling::apply`]: a permutation matrix, row-major.
    fn matrix(&self) -> Vec<f64> {
        let nb = self.body.len();
        let d = 2 * nb;
        let mut p = vec![0.0; d * d];
        for (b, &o) in self.body.iter().enumerate() {
            p[o * d + b] = 1.0;
            p[(nb + o) * d + nb + b] = 1.0;
        }
        p
    }
}

/// The linearised full cycle at one start state.
#[derive(Debug, Clone)]
pub struct CycleJacobian {
    /// The start state, just after a grab, in the original tree's coordinates.
    pub start: Vec<f64>,
    /// Its image under the cycle map (the same coordinates).
    pub end: Vec<f64>,
    /// The time from the start to the grab (s).
    pub period: f64,
    /// `∂end/∂start`, 2nb × 2nb row-major.
    pub jacobian: Vec<f64>,
    /// The vector field at the start: the cycle map's Jacobian sends it to zero.
    pub flow: Vec<f64>,
}

/// The full cycle's start refined onto the periodic orbit ([`Walk::cycle_orbit`]).
#[derive(Debug, Clone)]
pub struct CycleOrbit {
    /// The start state, just after a grab, in the original tree's coordinates.
    pub start: Vec<f64>,
    /// The relabelling of the re-rooted tree onto the original one.
    pub relabelling: Relabelling,
    /// The linearised cycle at `start`.
    pub cycle: CycleJacobian,
    /// The closure error `|P(y) − y|` (max norm, angles modulo 2π) at the walk's start.
    pub closure_before: f64,
    /// The same at `start`.
    pub closure_after: f64,
}

/// A perturbation's growth per cycle ([`Walk::perturbation_growth`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Growth {
    /// `|δ_k| / |δ_{k−1}|` of the walked perturbation, per cycle.
    pub measured: Vec<f64>,
    /// `|DP^k δ| / |DP^(k−1) δ|` for the same δ, per cycle.
    pub predicted: Vec<f64>,
}

fn cycle_error(reason: String) -> StepsError {
    StepsError::Cycle { reason }
}

/// The angle of a body-frame vector, standard orientation.
fn arg(v: [f64; 2]) -> f64 {
    v[1].atan2(v[0])
}

impl Walk<'_> {
    /// The relabelling that maps the tree re-rooted at the first grab (`moved`) onto the
    /// original tree: the two contacts' bodies swap, each body's angle offset aligns its
    /// centre of mass with that of the body it plays, and the result is verified: at sample
    /// states the relabelled vector field and the next contact's position must be the
    /// original tree's (to 1e-9 relative).
    ///
    /// # Errors
    /// [`StepsError::Cycle`] naming the bodies when no such relabelling exists.
    pub fn relabelling(&self, moved: &Model) -> Result<Relabelling, StepsError> {
        let orig = self.map.model();
        let nb = orig.bodies().len();
        let same = moved.bodies().len() == nb
            && (0..nb).all(|i| moved.bodies()[i].name == orig.bodies()[i].name);
        if !same {
            return Err(cycle_error(
                "the tree after the grab has other bodies than the original one".into(),
            ));
        }
        let (c0, c1) = (&self.contacts[0], &self.contacts[1]);
        let idx = |m: &Model, b: &str| {
            m.body_index(b)
                .ok_or_else(|| cycle_error(format!("unknown contact body `{b}`")))
        };
        let (b0, b1) = (idx(orig, &c0.0)?, idx(orig, &c1.0)?);
        let mut body: Vec<usize> = (0..nb).collect();
        body.swap(b0, b1);
        let mut offset = vec![0.0; nb];
        for b in 0..nb {
            let (p1, p0) = (moved.bodies()[b].com, orig.bodies()[body[b]].com);
            let (r1, r0) = (p1[0].hypot(p1[1]), p0[0].hypot(p0[1]));
            if r1 > 1e-12 && r0 > 1e-12 {
                offset[b] = arg(p1) - arg(p0);
            }
        }
        let r = Relabelling { body, offset };
        self.verify(orig, moved, &r)?;
        Ok(r)
    }

    /// [`Walk::relabelling`]'s check: the relabelled motion is the original tree's.
    fn verify(&self, orig: &Model, moved: &Model, r: &Relabelling) -> Result<(), StepsError> {
        let nb = orig.bodies().len();
        let d = 2 * nb;
        let (e0, e1) = (Arc::new(Eom::new(orig)), Arc::new(Eom::new(moved)));
        let (mut s0, mut s1) = (
            MultibodySystem::new(e0.clone()),
            MultibodySystem::new(e1.clone()),
        );
        let (c0, c1) = (&self.contacts[0], &self.contacts[1]);
        let names = || {
            let list: Vec<String> = r
                .body
                .iter()
                .enumerate()
                .map(|(b, &o)| {
                    format!(
                        "{} → {} (+{:.6} rad)",
                        moved.bodies()[b].name,
                        orig.bodies()[o].name,
                        r.offset[b]
                    )
                })
                .collect();
            list.join(", ")
        };
        let pin = |m: &Model| match m.root() {
            Root::Pinned { at } => *at,
            Root::Floating => [0.0, 0.0],
        };
        for k in 0..3 {
            let y: Vec<f64> = (0..d)
                .map(|i| {
                    0.37 * (k + 1) as f64 * if i % 2 == 0 { 1.0 } else { -0.8 } + 0.11 * i as f64
                })
                .collect();
            let x = r.apply(&y);
            let (mut f1, mut f0) = (vec![0.0; d], vec![0.0; d]);
            let ok = s1.rhs(0.0, &y, &mut f1).is_ok() && s0.rhs(0.0, &x, &mut f0).is_ok();
            // A velocity maps by the permutation alone (no angle offsets).
            let f1 = r.permute(&f1);
            let scale = f0.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
            let field = ok
                && f0
                    .iter()
                    .zip(&f1)
                    .all(|(a, b)| (a - b).abs() <= 1e-9 * scale);
            // The next contact of the re-rooted tree (the original's first) sits where the
            // original tree's next contact does, relative to the pin.
            let point = |m: &Model, e: &Eom, c: &(String, String), y: &[f64]| {
                m.find_point(&c.0, &c.1).map(|(b, l)| {
                    let p = e.point(b, l, &y[..nb], &y[nb..], None, None);
                    let at = pin(m);
                    [p.pos[0] - at[0], p.pos[1] - at[1], p.vel[0], p.vel[1]]
                })
            };
            let geometry = match (point(moved, &e1, c0, &y), point(orig, &e0, c1, &x)) {
                (Some(a), Some(b)) => a
                    .iter()
                    .zip(&b)
                    .all(|(u, v)| (u - v).abs() <= 1e-9 * (1.0 + v.abs())),
                _ => false,
            };
            if !(field && geometry) {
                return Err(cycle_error(format!(
                    "no relabelling maps the tree held at {}.{} onto the tree held at {}.{}: \
                     swapping the contacts' bodies ({}) changes the {}",
                    c1.0,
                    c1.1,
                    c0.0,
                    c0.1,
                    names(),
                    if field {
                        "contact geometry"
                    } else {
                        "equations of motion"
                    }
                )));
            }
        }
        Ok(())
    }

    /// The start of the full cycle on the orbit of the unknowns `x`: the walk's first grab,
    /// its post-impact state relabelled onto the original tree, and the relabelling.
    ///
    /// # Errors
    /// As [`Walk::run`], and [`StepsError::Cycle`] without a relabelling.
    pub fn cycle_start(
        &self,
        x: &[f64],
        opts: &WalkOptions,
    ) -> Result<(Vec<f64>, Relabelling), StepsError> {
        let first = self.run(x, 1, opts, &mut ())?;
        let step = first
            .steps
            .first()
            .ok_or_else(|| cycle_error("the walk took no step".into()))?;
        let r = self.relabelling(&step.impact.model)?;
        Ok((r.apply(&step.impact.state), r))
    }

    /// The full-cycle map: from `y0` (just after a grab, original tree's coordinates) to
    /// the same just after the next grab, relabelled by `r`; `x` are the unknowns the grab
    /// event may read.
    ///
    /// # Errors
    /// As one step of [`Walk::run`].
    pub fn cycle_map(
        &self,
        y0: &[f64],
        x: &[f64],
        r: &Relabelling,
        opts: &WalkOptions,
    ) -> Result<Vec<f64>, StepsError> {
        self.cycle_step(y0, x, opts)
            .map(|s| r.apply(&s.impact.state))
    }

    /// One step of the original tree from `y0` at time 0 to its grab and impact, as
    /// [`Walk::cycle_map`] takes it (the report in the re-rooted tree's coordinates).
    ///
    /// # Errors
    /// As one step of [`Walk::run`].
    pub fn cycle_step(
        &self,
        y0: &[f64],
        x: &[f64],
        opts: &WalkOptions,
    ) -> Result<super::StepReport, StepsError> {
        let model = self.map.model();
        match self.step(0, model, 0.0, y0, x, opts, &mut ())? {
            Ok(s) => Ok(s),
            Err(t) => Err(cycle_error(format!("stopped at t = {t}"))),
        }
    }

    /// The full-cycle map at `y0` and its exact Jacobian (variational equations, the event
    /// time's dependence, the impact Jacobian and the relabelling).
    ///
    /// # Errors
    /// As [`Walk::cycle_map`], and [`StepsError::Cycle`] for a grab crossed tangentially.
    pub fn cycle_jacobian(
        &self,
        y0: &[f64],
        x: &[f64],
        r: &Relabelling,
        opts: &WalkOptions,
    ) -> Result<CycleJacobian, StepsError> {
        let model = self.map.model();
        let eom = Arc::new(Eom::new(model));
        let d = 2 * eom.n_coords();
        let event = self.grab_event(0);
        let (compiled, mut ev) = self.grab(0, model, &eom, x)?;
        let grab = &self.spec.grab;
        let mut vs = VariationalSystem::new(eom.clone(), d);
        let tol = Tolerances::scalar(opts.tolerance, opts.tolerance);
        let mut solver = Solver::new(opts.method, vs.dim(), tol).map_err(StepsError::Setup)?;
        let mut z = vec![0.0; d * (1 + d)];
        z[..d].copy_from_slice(y0);
        for c in 0..d {
            z[d * (c + 1) + c] = 1.0;
        }
        solver.reset(0.0, &z).map_err(StepsError::Setup)?;
        let failed = |error| StepsError::Integration { step: 0, error };
        if self.spec.after > 0.0 {
            solver
                .integrate(&mut vs, &mut (), self.spec.after, &mut ())
                .map_err(failed)?;
        }
        let stop = solver
            .integrate(&mut vs, &mut ev, grab.t_max, &mut ())
            .map_err(failed)?;
        let Stop::Event { t, .. } = stop else {
            return Err(StepsError::GrabNotFound {
                step: 0,
                event,
                t_max: grab.t_max,
            });
        };
        let z = solver.state().1.to_vec();
        let before = &z[..d];
        let mut sys = MultibodySystem::new(eom.clone());
        let rhs = |sys: &mut MultibodySystem, y: &[f64]| {
            let mut f = vec![0.0; d];
            sys.rhs(t, y, &mut f)
                .map(|()| f)
                .map_err(|e| cycle_error(format!("vector field at t = {t}: {e}")))
        };
        let f = rhs(&mut sys, before)?;
        let flow = rhs(&mut sys, y0)?;
        let mut grad = Gradient::new(&eom, x);
        let gdot = grad.along(&eom, &compiled, t, before, &f, 1.0)?;
        if !(gdot.abs() > 1e-300) || !gdot.is_finite() {
            return Err(cycle_error(format!(
                "the grab event `{event}` is crossed tangentially (dg/dt = {gdot:e})"
            )));
        }
        // Columns of dy⁻/dy0 = Φ + f dt*/dy0.
        let mut dminus = vec![0.0; d * d];
        for c in 0..d {
            let phi = &z[d * (c + 1)..d * (c + 2)];
            let dt = -grad.along(&eom, &compiled, t, before, phi, 0.0)? / gdot;
            for i in 0..d {
                dminus[i * d + c] = phi[i] + f[i] * dt;
            }
        }
        let (body, point) = self.contact(0);
        let (impact, dimpact) = plastic_impact_jacobian(model, before, body, point)
            .map_err(|error| StepsError::Impact { step: 0, error })?;
        let jacobian = matmul(&matmul(&r.matrix(), &dimpact, d), &dminus, d);
        Ok(CycleJacobian {
            start: y0.to_vec(),
            end: r.apply(&impact.state),
            period: t,
            jacobian,
            flow,
        })
    }

    /// The start of the full cycle refined onto the periodic orbit: from
    /// [`Walk::cycle_start`], Newton steps on P(y) − y = 0 (angles modulo 2π) with the
    /// exact Jacobian, `(DP − I) Δ = −(P(y) − y)`, while the closure error falls (at most
    /// four). The search's unknowns put the start ~1e-9 off the orbit; an unstable cycle
    /// (the walker's grows ~75 per step) carries that away within a few steps, so a
    /// measured growth needs the refined start. Returns the start, the relabelling, the
    /// Jacobian there, and the closure error before and after (max norm).
    ///
    /// # Errors
    /// As [`Walk::cycle_start`] and [`Walk::cycle_jacobian`], and [`StepsError::Cycle`]
    /// when the walk's start is more than 1e-6 off a periodic orbit (unknowns that are not
    /// a gait).
    pub fn cycle_orbit(&self, x: &[f64], opts: &WalkOptions) -> Result<CycleOrbit, StepsError> {
        let (mut y, r) = self.cycle_start(x, opts)?;
        let mut cj = self.cycle_jacobian(&y, x, &r, opts)?;
        let d = y.len();
        let closure = |cj: &CycleJacobian| -> Vec<f64> {
            (0..d)
                .map(|i| {
                    let e = cj.end[i] - cj.start[i];
                    if i < d / 2 {
                        e - (e / std::f64::consts::TAU).round() * std::f64::consts::TAU
                    } else {
                        e
                    }
                })
                .collect()
        };
        // The max norm, NaN when any entry is (f64::max would skip it and call a NaN
        // closure 0).
        let max = |v: &[f64]| {
            v.iter().fold(0.0_f64, |a, b| {
                if a.is_nan() || b.is_nan() {
                    f64::NAN
                } else {
                    a.max(b.abs())
                }
            })
        };
        let mut e = closure(&cj);
        let initial = max(&e);
        if !(initial <= 1e-6) {
            return Err(cycle_error(format!(
                "the walk from these unknowns is not a periodic orbit of the cycle: one cycle \
                 moves the post-grab state by {initial:.3e} (max norm, angles modulo 2π; \
                 more than 1e-6), so it has no multipliers"
            )));
        }
        for _ in 0..4 {
            if max(&e) < 1e-14 * (1.0 + max(&y)) {
                break;
            }
            let mut a = nalgebra::DMatrix::from_row_slice(d, d, &cj.jacobian);
            for i in 0..d {
                a[(i, i)] -= 1.0;
            }
            let rhs = nalgebra::DVector::from_iterator(d, e.iter().map(|v| -v));
            let Some(step) = a.lu().solve(&rhs) else {
                break;
            };
            let next: Vec<f64> = y.iter().zip(step.iter()).map(|(a, b)| a + b).collect();
            let Ok(cn) = self.cycle_jacobian(&next, x, &r, opts) else {
                break;
            };
            let en = closure(&cn);
            if !(max(&en) < max(&e)) {
                break;
            }
            (y, cj, e) = (next, cn, en);
        }
        Ok(CycleOrbit {
            start: y,
            relabelling: r,
            cycle: cj,
            closure_before: initial,
            closure_after: max(&e),
        })
    }

    /// The growth per cycle of a perturbation `scale · δ` of the orbit's start `orbit`,
    /// measured by walking the start and the perturbed start through `steps` cycles of
    /// [`Walk::cycle_map`] (`|δ_k| / |δ_{k−1}|`, Euclidean norm of the state), next to the
    /// linear prediction for the same δ, `|DP^k δ| / |DP^(k−1) δ|`. δ is the direction
    /// DP^30 (1, −0.7, 1, −0.7, …) normalised: along the dominant eigenvector when the
    /// largest multiplier is real and separated, so that both ratios are then |λ|max.
    ///
    /// # Errors
    /// As [`Walk::cycle_map`].
    pub fn perturbation_growth(
        &self,
        x: &[f64],
        orbit: &CycleOrbit,
        steps: usize,
        scale: f64,
        opts: &WalkOptions,
    ) -> Result<Growth, StepsError> {
        let d = orbit.start.len();
        let jac = &orbit.cycle.jacobian;
        let apply = |v: &[f64]| -> Vec<f64> {
            (0..d)
                .map(|i| (0..d).map(|j| jac[i * d + j] * v[j]).sum())
                .collect()
        };
        let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
        let unit = |v: Vec<f64>| {
            let n = norm(&v);
            v.into_iter().map(|a| a / n).collect::<Vec<f64>>()
        };
        let mut dir: Vec<f64> = unit(
            (0..d)
                .map(|i| if i % 2 == 0 { 1.0 } else { -0.7 })
                .collect(),
        );
        for _ in 0..30 {
            let next = apply(&dir);
            if !(norm(&next) > 0.0) {
                break;
            }
            dir = unit(next);
        }
        let mut a = orbit.start.clone();
        let mut b: Vec<f64> = a.iter().zip(&dir).map(|(v, e)| v + scale * e).collect();
        let dist = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .map(|(p, q)| (p - q) * (p - q))
                .sum::<f64>()
                .sqrt()
        };
        let mut prev = dist(&a, &b);
        let mut lin = dir.clone();
        let mut out = Growth {
            measured: Vec::with_capacity(steps),
            predicted: Vec::with_capacity(steps),
        };
        for _ in 0..steps {
            a = self.cycle_map(&a, x, &orbit.relabelling, opts)?;
            b = self.cycle_map(&b, x, &orbit.relabelling, opts)?;
            let now = dist(&a, &b);
            out.measured.push(now / prev);
            prev = now;
            let next = apply(&lin);
            out.predicted.push(norm(&next) / norm(&lin));
            lin = next;
        }
        Ok(out)
    }

    /// The Floquet multipliers of the gait at the unknowns `x` under the steps table's grab
    /// rule: the eigenvalues of the full cycle's Jacobian on the orbit, the zero along the
    /// flow named trivial.
    ///
    /// # Errors
    /// As [`Walk::cycle_start`] and [`Walk::cycle_jacobian`].
    pub fn floquet(&self, x: &[f64], opts: &WalkOptions) -> Result<Floquet, StepsError> {
        self.floquet_of(&self.cycle_orbit(x, opts)?.cycle)
    }

    /// The Floquet multipliers of a linearised cycle `cj` (as [`Walk::floquet`]).
    ///
    /// # Errors
    /// [`StepsError::Cycle`] when the eigenvalues cannot be computed.
    pub fn floquet_of(&self, cj: &CycleJacobian) -> Result<Floquet, StepsError> {
        let d = cj.start.len();
        let grab = &self.spec.grab;
        let rule = format!(
            "full cycle from just after a grab to just after the next, grab rule `{}`{} ({}, occurrence {}, armed {} s after each grab), re-rooted tree relabelled onto the original",
            self.spec.grab.event,
            grab.when
                .as_ref()
                .map_or(String::new(), |w| format!(" where `{w}` > 0")),
            match Direction::from(grab.direction) {
                Direction::Rising => "rising",
                Direction::Falling => "falling",
                _ => "either direction",
            },
            grab.occurrence,
            self.spec.after
        );
        let mut fl = Floquet::from_jacobian(&cj.jacobian, d, rule).map_err(cycle_error)?;
        // The flow direction at the start is in the kernel (a shift along the orbit only
        // moves the grab time); mark the zero it gives, when the kernel is really there.
        let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
        let jn = norm(&cj.jacobian).max(1.0);
        let jf: Vec<f64> = (0..d)
            .map(|i| (0..d).map(|j| cj.jacobian[i * d + j] * cj.flow[j]).sum())
            .collect();
        if norm(&jf) <= 1e-6 * jn * norm(&cj.flow) {
            fl.mark_trivial(
                0.0,
                1e-6 * jn,
                "along the flow: a shift of the start along the orbit only moves the grab time",
            );
        }
        Ok(fl)
    }
}

/// `a · b` for square row-major `d × d` matrices.
fn matmul(a: &[f64], b: &[f64], d: usize) -> Vec<f64> {
    let mut c = vec![0.0; d * d];
    for i in 0..d {
        for k in 0..d {
            let aik = a[i * d + k];
            if aik != 0.0 {
                for j in 0..d {
                    c[i * d + j] += aik * b[k * d + j];
                }
            }
        }
    }
    c
}

/// Directional derivatives of a state expression (dual numbers).
struct Gradient {
    x: Vec<Dual>,
    y: Vec<Dual>,
    qdd: Vec<Dual>,
    dbuf: Vec<Dual>,
    buf: Vec<f64>,
    ws: gaitfind_dynamics::Workspace<Dual>,
}

impl Gradient {
    fn new(eom: &Eom, x: &[f64]) -> Self {
        let n = eom.n_coords();
        Self {
            x: x.iter().map(|v| Dual::new(*v, 0.0)).collect(),
            y: vec![Dual::default(); 2 * n],
            qdd: vec![Dual::default(); n],
            dbuf: vec![Dual::default(); 64],
            buf: vec![0.0; 64],
            ws: eom.workspace(),
        }
    }

    /// `∇c · v + ∂c/∂t · dt` at the state `y`, time `t`.
    fn along(
        &mut self,
        eom: &Eom,
        c: &Compiled,
        t: f64,
        y: &[f64],
        v: &[f64],
        dt: f64,
    ) -> Result<f64, StepsError> {
        let n = eom.n_coords();
        for i in 0..2 * n {
            self.y[i] = Dual::new(y[i], v[i]);
        }
        let k = c.vars().len().max(1);
        if self.buf.len() < k {
            self.buf.resize(k, 0.0);
            self.dbuf.resize(k, Dual::default());
        }
        let qdd = if c.needs_accel() {
            let (q, qd) = self.y.split_at(n);
            eom.qdd_to(q, qd, &mut self.qdd, &mut self.ws)
                .map_err(|e| cycle_error(format!("accelerations at t = {t}: {e}")))?;
            Some(&self.qdd[..])
        } else {
            None
        };
        let inp = Inputs {
            t: Dual::new(t, dt),
            x: &self.x,
            y: &self.y,
            qdd,
        };
        Ok(c.eval_dual(eom, &inp, &mut self.dbuf, &mut self.buf).eps)
    }
}
