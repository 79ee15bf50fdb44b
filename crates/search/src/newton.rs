//! Damped Newton shooting on r(x) = 0 with the variational Jacobian.
//!
//! Square systems take the Newton step `J dx = −r` (LU with partial pivoting); systems
//! with more unknowns than conditions (families) take the minimum-norm step
//! `dx = −Jᵀ (J Jᵀ)⁻¹ r`, which moves to the nearest point of the solution set. The step
//! is damped by backtracking on ‖r‖ (halving down to 1/128 of the Newton step), which also
//! retreats from points where the half-map fails. Each step tries the full Newton step
//! first, except in a start that creeps (two steps in a row damped to 1/32 or less, as
//! along a discontinuity of the map): its next step starts at most
//! [`Newton::damping_growth`] times longer than the step before. Such a start would
//! otherwise evaluate, at every iteration, the longer trials first, far from the seed,
//! where integrations run to the section's time limit. For the same reason a trial whose
//! section would come more than [`Newton::trial_time_factor`] times later than the
//! iterate's is rejected as soon as its integration passes that time
//! ([`HalfMap::eval_until`]), and a Newton step that would move an unknown by more than
//! [`Newton::max_step`] times its range ([`HalfMap::step_scale`]) is shortened to that
//! along its direction before it is damped.
//!
//! [`Newton::correct`] is the plain (undamped) corrector of continuation on r(x; p) = 0:
//! at fixed p, or on the system bordered by the pseudo-arclength row
//!
//! ```text
//! [∂r/∂x  ∂r/∂p; tᵀ] dz = −[r; t · (z − z̃)]      z = (x, p), z̃ the predicted point
//! ```
//!
//! ## Reference
//! Deuflhard, *Newton Methods for Nonlinear Problems*, Springer 2004, §2.1 (damped Newton)
//! and §4.4.1 (Gauss–Newton for underdetermined systems); Allgower & Georg, *Introduction
//! to Numerical Continuation Methods*, SIAM 2003, §2.2 (the bordered corrector).

use nalgebra::{DMatrix, DVector};

use crate::halfmap::{Crossing, HalfMap, PointFailure};

/// How a Newton solve ended.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum NewtonStatus {
    /// ‖r‖∞ below the tolerance.
    Converged,
    /// The iteration limit was reached.
    MaxIterations,
    /// No damped step reduced ‖r‖ (the residual floor of the integration was reached,
    /// or the seed is not near a root).
    Stalled,
    /// No damped step reduced ‖r‖, which was within [`Newton::floor_factor`] times the
    /// tolerance: a root to what the integration resolves there (the residual of a long,
    /// sensitive half swing has a floor of rounding near 1e-12). Counts as converged.
    AtFloor,
    /// The Jacobian is singular.
    SingularJacobian,
    /// The half-map failed at the current iterate.
    PointFailed(PointFailure),
    /// An iterate came within [`KnownRoots`]' tolerance of a root that another solve had
    /// converged to ([`Newton::solve_joining`]): the report is that solve's (its `x`,
    /// residuals and iterations), with this status. Counts as converged.
    Joined,
}

/// Newton settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Newton {
    /// Convergence tolerance on ‖r‖∞ (default 1e-12).
    pub tol: f64,
    /// Maximum iterations (default 20: from a scan seed Newton converges in well under
    /// ten; seeds on discontinuities of the map never do and should not cost more).
    pub max_iter: usize,
    /// How much longer than the last accepted step the first trial of a creeping start's
    /// next step may be (default 4). A step's damping halves from 1 down to 1/128; once
    /// two steps in a row were accepted at 1/32 or less (a start creeping along a
    /// discontinuity of the map), the next starts at `min(1, growth · λ_prev)` instead,
    /// until a step is accepted at more than 1/32. `f64::INFINITY` starts every step at
    /// the full Newton step.
    pub damping_growth: f64,
    /// A trial step is rejected once its section would come more than this many times
    /// later than the current iterate's (default [`TRIAL_TIME_FACTOR_DEFAULT`]): its integration
    /// stops there ([`HalfMap::eval_until`]). Trials that end in time are evaluated bit for
    /// bit as before, so the rule changes a solve only where it would have accepted a step
    /// that lengthens the half period that much. `f64::INFINITY` evaluates every trial to
    /// the end.
    pub trial_time_factor: f64,
    /// The longest Newton step, in units of each unknown's
    /// [`HalfMap::step_scale`] (the width of its range in a search; default
    /// [`MAX_STEP_DEFAULT`]). A step that would move some unknown further is shortened
    /// along its direction before it is damped, so that a start on a discontinuity of the
    /// map, whose Newton step points far outside the scanned box, tries points near the
    /// box instead of integrating from rates hundreds of times the box's. A step within
    /// the limit is the plain Newton step; `f64::INFINITY` never shortens one.
    pub max_step: f64,
    /// A solve whose damped steps no longer reduce ‖r‖∞ while it is below this many
    /// times `tol` ends [`NewtonStatus::AtFloor`], converged (default
    /// [`FLOOR_FACTOR_DEFAULT`]); 1 makes every such solve [`NewtonStatus::Stalled`].
    pub floor_factor: f64,
}

/// The default [`Newton::max_step`]: a step moves no unknown by more than twice its range.
pub const MAX_STEP_DEFAULT: f64 = 2.0;

/// The default [`Newton::floor_factor`]: a stall within one digit of the tolerance.
pub const FLOOR_FACTOR_DEFAULT: f64 = 10.0;

impl Default for Newton {
    fn default() -> Self {
        Self {
            tol: 1e-12,
            max_iter: 20,
            damping_growth: 4.0,
            trial_time_factor: TRIAL_TIME_FACTOR_DEFAULT,
            floor_factor: FLOOR_FACTOR_DEFAULT,
            max_step: MAX_STEP_DEFAULT,
        }
    }
}

/// Result of a Newton solve.
#[derive(Debug, Clone, PartialEq)]
pub struct NewtonReport {
    /// Final iterate.
    pub x: Vec<f64>,
    /// Residuals at `x`.
    pub residual: Vec<f64>,
    /// ‖r‖∞ at `x`.
    pub residual_norm: f64,
    /// Newton iterations taken (Jacobian evaluations).
    pub iterations: usize,
    /// How it ended.
    pub status: NewtonStatus,
}

impl NewtonReport {
    /// Returns true if and only if the solve converged.
    pub fn converged(&self) -> bool {
        matches!(
            self.status,
            NewtonStatus::Converged | NewtonStatus::AtFloor | NewtonStatus::Joined
        )
    }
}

/// Roots that other solves converged to, which a solve ends at once an iterate comes
/// within `tol` of one ([`Newton::solve_joining`]): relative, max-norm, modulo each
/// unknown's period, as a search de-duplicates its solutions.
///
/// Within that distance of a root whose Jacobian is regular, Newton's next full step lands
/// within about `tol²` of it, so a solve that joins a root would have converged to a
/// solution the de-duplication merges with it; the joined solve stops there instead of
/// spending one or two more Jacobians and their trials on it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KnownRoots {
    roots: Vec<NewtonReport>,
    periods: Vec<Option<f64>>,
    tol: f64,
}

impl KnownRoots {
    /// No roots yet, for unknowns of the periods `periods`, joined within `tol`.
    pub fn new(periods: Vec<Option<f64>>, tol: f64) -> Self {
        Self {
            roots: Vec::new(),
            periods,
            tol,
        }
    }
    /// Adds the solve `nr` if it converged on its own (not [`NewtonStatus::Joined`]) and
    /// is not within the tolerance of a root already known.
    pub fn push(&mut self, nr: &NewtonReport) {
        let own = matches!(nr.status, NewtonStatus::Converged | NewtonStatus::AtFloor);
        if own && self.near(&nr.x).is_none() {
            self.roots.push(nr.clone());
        }
    }
    /// The first known root within the tolerance of `x`.
    pub fn near(&self, x: &[f64]) -> Option<&NewtonReport> {
        // An unknown without a period given (`KnownRoots::default()` has none) has none.
        let period = |k: usize| self.periods.get(k).copied().flatten();
        self.roots.iter().find(|r| {
            r.x.len() == x.len()
                && (r.x.iter().zip(x).enumerate())
                    .all(|(k, (u, v))| close(*u, *v, period(k), self.tol))
        })
    }
    /// The solve a joining solve reports at `x`: the known root's, marked
    /// [`NewtonStatus::Joined`], if `x` is within the tolerance of one.
    pub fn joined(&self, x: &[f64]) -> Option<NewtonReport> {
        self.near(x).map(|r| NewtonReport {
            status: NewtonStatus::Joined,
            ..r.clone()
        })
    }
    /// How many roots are known.
    pub fn len(&self) -> usize {
        self.roots.len()
    }
    /// Whether no root is known.
    pub fn is_empty(&self) -> bool {
        self.roots.is_empty()
    }
}

/// The shortest damped step tried, as a fraction of the Newton step.
const MIN_DAMPING: f64 = 1.0 / 128.0;

/// A step accepted at this damping or less is a creeping one.
const CREEP_DAMPING: f64 = 1.0 / 32.0;

/// After this many creeping steps in a row, a step starts from the last damping grown by
/// [`Newton::damping_growth`].
const CREEP_RUN: usize = 2;

/// The default [`Newton::trial_time_factor`]: a trial that would lengthen the half period
/// by more than half is given up (docs/performance.md has the measurements behind it: at
/// 1.5 and at 1.25 the benchmark searches found every gait they find at 2, at 1.1 they
/// lost some).
pub const TRIAL_TIME_FACTOR_DEFAULT: f64 = 1.5;

/// Whether `a` and `b` are within `tol` of each other (relative, max-norm, modulo each
/// unknown's period).
pub(crate) fn same(a: &[f64], b: &[f64], periods: &[Option<f64>], tol: f64) -> bool {
    a.iter()
        .zip(b)
        .zip(periods)
        .all(|((u, v), p)| close(*u, *v, *p, tol))
}

/// Whether `u` and `v` are within `tol` (relative to the larger and 1), modulo `period`.
fn close(u: f64, v: f64, period: Option<f64>, tol: f64) -> bool {
    let mut d = (u - v).abs();
    if let Some(p) = period {
        d = d.rem_euclid(p);
        d = d.min(p - d);
    }
    d <= tol * u.abs().max(v.abs()).max(1.0)
}

/// Scales `dx` along its direction so that no component exceeds `max_step` times the
/// scale of its unknown; a step within that is left as it is, bit for bit.
fn shorten(dx: &mut [f64], max_step: f64, scale: impl Fn(usize) -> f64) {
    let mut f: f64 = 1.0;
    for (i, d) in dx.iter().enumerate() {
        let limit = max_step * scale(i);
        if d.abs() > limit {
            f = f.min(limit / d.abs());
        }
    }
    if f < 1.0 {
        dx.iter_mut().for_each(|d| *d *= f);
    }
}

fn norm(r: &[f64]) -> f64 {
    r.iter().fold(0.0f64, |a, v| a.max(v.abs()))
}

/// r(x; p) and its derivatives at one point, as [`Newton::correct`] needs them.
#[derive(Debug, Clone, PartialEq)]
pub struct Linearisation {
    /// The residuals r (length n).
    pub r: Vec<f64>,
    /// ∂r/∂x (n × n, row-major).
    pub jx: Vec<f64>,
    /// ∂r/∂p (length n).
    pub jp: Vec<f64>,
}

impl Linearisation {
    /// The bordered matrix `[∂r/∂x ∂r/∂p; rowᵀ]` ((n + 1) × (n + 1); `row` has n + 1
    /// entries).
    pub fn bordered(&self, row: &[f64]) -> DMatrix<f64> {
        let n = self.r.len();
        let mut a = DMatrix::<f64>::zeros(n + 1, n + 1);
        for i in 0..n {
            for j in 0..n {
                a[(i, j)] = self.jx[i * n + j];
            }
            a[(i, n)] = self.jp[i];
        }
        for j in 0..=n {
            a[(n, j)] = row[j];
        }
        a
    }
}

/// The pseudo-arclength row of [`Newton::correct`]: the corrected point z = (x, p) must
/// satisfy `tangent · (z − predicted) = 0`, to [`Border::TOL`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Border<'a> {
    /// The unit tangent t at the last point (length n + 1).
    pub tangent: &'a [f64],
    /// The predicted point z̃ (length n + 1).
    pub predicted: &'a [f64],
}

impl Border<'_> {
    /// Tolerance on |t · (z − z̃)| (1e-12).
    pub const TOL: f64 = 1e-12;

    /// `t · (z − z̃)`.
    fn offset(&self, z: &[f64]) -> f64 {
        z.iter()
            .zip(self.predicted)
            .zip(self.tangent)
            .map(|((a, b), c)| (a - b) * c)
            .sum()
    }
}

/// A converged [`Newton::correct`].
#[derive(Debug, Clone, PartialEq)]
pub struct CorrectorReport<T> {
    /// The solution z = (x, p).
    pub z: Vec<f64>,
    /// The evaluation at `z`.
    pub eval: T,
    /// Newton steps taken.
    pub iterations: usize,
}

/// Why [`Newton::correct`] failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CorrectorError<E> {
    /// The system could not be evaluated at an iterate.
    #[error("map: {error}")]
    Map {
        /// The iterate's number (0 = the start).
        iteration: usize,
        /// Why.
        error: E,
    },
    /// ∂r/∂x is singular (at fixed p).
    #[error("singular Jacobian")]
    SingularJacobian {
        /// The iterate's number.
        iteration: usize,
    },
    /// The bordered matrix is singular.
    #[error("singular bordered system")]
    SingularBorderedSystem {
        /// The iterate's number.
        iteration: usize,
    },
    /// A bordered step left the finite numbers.
    #[error("corrector diverged")]
    Diverged {
        /// The number of the step that did.
        iteration: usize,
    },
    /// Not converged within [`Newton::max_iter`] steps.
    #[error("corrector did not converge")]
    NotConverged {
        /// Steps taken.
        iterations: usize,
    },
}

impl Newton {
    /// Solves `map(x) = 0` from `x0`.
    pub fn solve<M: HalfMap>(&self, map: &M, x0: &[f64], ws: &mut M::Workspace) -> NewtonReport {
        self.solve_at_least(map, x0, ws, 0, None)
    }

    /// Like [`solve`](Self::solve), but ends as soon as the start or an accepted iterate
    /// lies within the tolerance of a root in `known` ([`KnownRoots`]): the report is then
    /// that root's, [`NewtonStatus::Joined`]. Until then the iterates are those of
    /// [`solve`](Self::solve), bit for bit.
    pub fn solve_joining<M: HalfMap>(
        &self,
        map: &M,
        x0: &[f64],
        ws: &mut M::Workspace,
        known: &KnownRoots,
    ) -> NewtonReport {
        let known = (!known.is_empty()).then_some(known);
        self.solve_at_least(map, x0, ws, 0, known)
    }

    /// Like [`solve`](Self::solve), but takes at least one Newton step even when `x0`
    /// already meets the tolerance. A solution re-solved on a more accurate map (a tighter
    /// integrator tolerance) must move to that map's root: its residual there is often
    /// below the tolerance already, and stopping at once would report the old root as the
    /// new one. A step taken only for this is accepted when it keeps ‖r‖∞ below the
    /// tolerance.
    pub fn refine<M: HalfMap>(&self, map: &M, x0: &[f64], ws: &mut M::Workspace) -> NewtonReport {
        self.solve_at_least(map, x0, ws, 1, None)
    }

    /// Plain (undamped) Newton on r(x; p) = 0 from `z0 = (x0, p0)` (length n + 1), with
    /// `eval(x, p)` giving r and its derivatives: without a `border` p stays p0 and the
    /// step solves `∂r/∂x dx = −r`; with one, z moves on the bordered system (see the
    /// module docs). Converged when ‖r‖∞ < [`tol`](Self::tol) (and the border's row meets
    /// [`Border::TOL`]), after at most [`max_iter`](Self::max_iter) steps.
    ///
    /// Continuation corrects with it: no damping, since a predicted point far from the
    /// branch is answered with a smaller step, not a longer search. At fixed p a step is
    /// not checked for finiteness: the next evaluation fails at a non-finite x.
    ///
    /// # Errors
    /// [`CorrectorError`]: the evaluation's error at an iterate, a singular matrix, a
    /// bordered step that is not finite, or no convergence.
    pub fn correct<T, E>(
        &self,
        z0: &[f64],
        border: Option<Border<'_>>,
        mut eval: impl FnMut(&[f64], f64) -> Result<T, E>,
    ) -> Result<CorrectorReport<T>, CorrectorError<E>>
    where
        T: AsRef<Linearisation>,
    {
        let n = z0.len() - 1;
        let mut z = z0.to_vec();
        for iteration in 0..=self.max_iter {
            let ev =
                eval(&z[..n], z[n]).map_err(|error| CorrectorError::Map { iteration, error })?;
            let lin = ev.as_ref();
            let arc = border.map(|b| b.offset(&z));
            if norm(&lin.r) < self.tol && arc.is_none_or(|a| a.abs() < Border::TOL) {
                return Ok(CorrectorReport {
                    z,
                    eval: ev,
                    iterations: iteration,
                });
            }
            match (border, arc) {
                (Some(b), Some(arc)) => {
                    let mut rhs = DVector::<f64>::zeros(n + 1);
                    for i in 0..n {
                        rhs[i] = -lin.r[i];
                    }
                    rhs[n] = -arc;
                    let dz = lin
                        .bordered(b.tangent)
                        .lu()
                        .solve(&rhs)
                        .ok_or(CorrectorError::SingularBorderedSystem { iteration })?;
                    z.iter_mut().zip(dz.iter()).for_each(|(a, d)| *a += d);
                    if !z.iter().all(|v| v.is_finite()) {
                        return Err(CorrectorError::Diverged { iteration });
                    }
                }
                _ => {
                    let j = DMatrix::from_row_slice(n, n, &lin.jx);
                    let dx = j
                        .lu()
                        .solve(&(-DVector::from_column_slice(&lin.r)))
                        .ok_or(CorrectorError::SingularJacobian { iteration })?;
                    z[..n].iter_mut().zip(dx.iter()).for_each(|(a, d)| *a += d);
                }
            }
        }
        Err(CorrectorError::NotConverged {
            iterations: self.max_iter,
        })
    }

    fn solve_at_least<M: HalfMap>(
        &self,
        map: &M,
        x0: &[f64],
        ws: &mut M::Workspace,
        min_iter: usize,
        known: Option<&KnownRoots>,
    ) -> NewtonReport {
        let mut s = Solve::new(map, x0, min_iter);
        let mut end = s.begin(known);
        loop {
            if let Some(report) = end {
                return report;
            }
            let ev = if s.t_limit.is_finite() {
                map.eval_until(&s.trial, &mut s.rt, ws, s.t_limit)
            } else {
                map.eval(&s.trial, &mut s.rt, ws)
            };
            end = s.advance(self, map, ws, known, ev);
        }
    }

    /// [`solve_joining`](Self::solve_joining) from every start that `starts` hands out
    /// (each with an index of the caller's), `width` solves at a time in lockstep: each
    /// round hands the pending evaluation of every solve (its start, or its next trial
    /// step) to the map at once ([`HalfMap::eval_many_until`], which a paired map
    /// integrates on refilled lanes), and a solve that ends makes room for the next start.
    /// Each report, returned with its start's index in the order the solves end, is that
    /// of [`solve_joining`](Self::solve_joining) from its start, bit for bit.
    pub fn solve_many_joining<M: HalfMap>(
        &self,
        map: &M,
        starts: &mut dyn Iterator<Item = (usize, &[f64])>,
        width: usize,
        ws: &mut M::Workspace,
        known: &KnownRoots,
    ) -> Vec<(usize, NewtonReport)> {
        let known = (!known.is_empty()).then_some(known);
        let mut out = Vec::new();
        let mut active: Vec<(usize, Solve)> = Vec::new();
        loop {
            while active.len() < width.max(1) {
                let Some((i, x0)) = starts.next() else { break };
                let mut s = Solve::new(map, x0, 0);
                match s.begin(known) {
                    Some(report) => out.push((i, report)),
                    None => active.push((i, s)),
                }
            }
            if active.is_empty() {
                return out;
            }
            let limits: Vec<f64> = active.iter().map(|(_, s)| s.t_limit).collect();
            let (x, mut rt): (Vec<&[f64]>, Vec<&mut [f64]>) = active
                .iter_mut()
                .map(|(_, s)| (&s.trial[..], &mut s.rt[..]))
                .unzip();
            let mut evs = map.eval_many_until(&x, &limits, &mut rt, ws).into_iter();
            active.retain_mut(|(i, s)| {
                let ev = evs.next().expect("invariant: a result per solve");
                match s.advance(self, map, ws, known, ev) {
                    Some(report) => {
                        out.push((*i, report));
                        false
                    }
                    None => true,
                }
            });
        }
    }
}

/// One damped Newton solve as a sequence of evaluations: the point `trial` with its time
/// limit `t_limit` (infinite for the start) is evaluated into `rt` by the caller, and
/// [`advance`](Self::advance) takes the result and sets up the next evaluation, or ends
/// the solve. [`Newton::solve`] runs one to its end; [`Newton::solve_many_joining`] runs
/// several in lockstep.
struct Solve {
    min_iter: usize,
    /// The iterate and its residuals.
    x: Vec<f64>,
    r: Vec<f64>,
    jac: Vec<f64>,
    /// The point to evaluate next, its time limit, and the buffer for its residuals.
    trial: Vec<f64>,
    t_limit: f64,
    rt: Vec<f64>,
    /// The Newton step at the iterate, its damping and the bound on the trial's ‖r‖∞.
    dx: Vec<f64>,
    lambda: f64,
    bound: f64,
    /// ‖r‖∞ at the iterate, and whether this step is one taken only for `min_iter`.
    rn: f64,
    forced: bool,
    iterations: usize,
    last_lambda: f64,
    creep: usize,
    /// The section time of the iterate, which bounds its trials'; `None` until the start
    /// has been evaluated.
    t_x: Option<f64>,
}

impl Solve {
    fn new<M: HalfMap>(map: &M, x0: &[f64], min_iter: usize) -> Self {
        let (n, m) = (map.n_unknowns(), map.n_conditions());
        Self {
            min_iter,
            x: x0.to_vec(),
            r: vec![0.0; m],
            jac: vec![0.0; m * n],
            trial: x0.to_vec(),
            t_limit: f64::INFINITY,
            rt: vec![0.0; m],
            dx: vec![0.0; n],
            lambda: 1.0,
            bound: 0.0,
            rn: 0.0,
            forced: false,
            iterations: 0,
            last_lambda: 1.0,
            creep: 0,
            t_x: None,
        }
    }

    fn report(&self, status: NewtonStatus) -> NewtonReport {
        NewtonReport {
            residual_norm: norm(&self.r),
            x: self.x.clone(),
            residual: self.r.clone(),
            iterations: self.iterations,
            status,
        }
    }

    /// The report of the known root the start lies at, if it does; else the start is the
    /// first evaluation.
    fn begin(&mut self, known: Option<&KnownRoots>) -> Option<NewtonReport> {
        known.and_then(|k| k.joined(&self.x))
    }

    /// Takes the result `ev` of the pending evaluation (residuals in `rt`) and sets up the
    /// next one, or returns the solve's report.
    fn advance<M: HalfMap>(
        &mut self,
        newton: &Newton,
        map: &M,
        ws: &mut M::Workspace,
        known: Option<&KnownRoots>,
        ev: Result<Crossing, PointFailure>,
    ) -> Option<NewtonReport> {
        let Some(t_x) = self.t_x else {
            // Residuals come from the plain map (the scan's numbers); the variational
            // run, whose step sequence differs slightly, supplies only the Jacobian.
            self.r.copy_from_slice(&self.rt);
            return match ev {
                Ok(c) => {
                    self.t_x = Some(c.t);
                    self.step(newton, map, ws)
                }
                Err(e) => Some(self.report(NewtonStatus::PointFailed(e))),
            };
        };
        match ev {
            Ok(c) if norm(&self.rt) < self.bound => {
                self.t_x = Some(c.t);
                self.last_lambda = self.lambda;
                self.creep = if self.lambda <= CREEP_DAMPING {
                    self.creep + 1
                } else {
                    0
                };
                self.x.copy_from_slice(&self.trial);
                self.r.copy_from_slice(&self.rt);
                if let Some(j) = known.and_then(|k| k.joined(&self.x)) {
                    return Some(j);
                }
                self.step(newton, map, ws)
            }
            _ => {
                self.lambda *= 0.5;
                self.try_lambda(newton, t_x)
            }
        }
    }

    /// At a new iterate: its report if it ends the solve, else the Newton step and its
    /// first trial.
    fn step<M: HalfMap>(
        &mut self,
        newton: &Newton,
        map: &M,
        ws: &mut M::Workspace,
    ) -> Option<NewtonReport> {
        let (n, m) = (self.x.len(), self.r.len());
        self.rn = norm(&self.r);
        self.forced = self.iterations < self.min_iter;
        if self.rn < newton.tol && !self.forced {
            return Some(self.report(NewtonStatus::Converged));
        }
        if self.iterations >= newton.max_iter {
            return Some(self.report(NewtonStatus::MaxIterations));
        }
        if let Err(e) = map.eval_jacobian(&self.x, &mut self.rt, &mut self.jac, ws) {
            return Some(self.report(NewtonStatus::PointFailed(e)));
        }
        self.iterations += 1;
        let j = DMatrix::from_row_slice(m, n, &self.jac);
        let rv = DVector::from_column_slice(&self.r);
        let dx = if m == n {
            j.lu().solve(&(-&rv))
        } else {
            let jjt = &j * j.transpose();
            jjt.lu().solve(&(-&rv)).map(|y| j.transpose() * y)
        };
        let Some(dx) = dx.filter(|d| d.iter().all(|v| v.is_finite())) else {
            return Some(self.report(NewtonStatus::SingularJacobian));
        };
        self.dx.copy_from_slice(dx.as_slice());
        shorten(&mut self.dx, newton.max_step, |i| map.step_scale(i));
        // A start creeping along a discontinuity (its last CREEP_RUN steps accepted at
        // CREEP_DAMPING or less) starts at `damping_growth` times its last damping; any
        // other starts at the full step.
        self.lambda = if self.creep >= CREEP_RUN {
            (newton.damping_growth * self.last_lambda).min(1.0)
        } else {
            1.0
        };
        let t_x = self.t_x.expect("invariant: the start was evaluated");
        self.try_lambda(newton, t_x)
    }

    /// The trial at the current damping, or the end of a solve whose damping is spent.
    fn try_lambda(&mut self, newton: &Newton, t_x: f64) -> Option<NewtonReport> {
        if self.lambda < MIN_DAMPING {
            let status = if self.rn < newton.floor_factor * newton.tol && !self.forced {
                NewtonStatus::AtFloor
            } else {
                NewtonStatus::Stalled
            };
            return Some(self.report(status));
        }
        for i in 0..self.x.len() {
            self.trial[i] = self.x[i] + self.lambda * self.dx[i];
        }
        self.bound = if self.forced && self.rn < newton.tol {
            newton.tol
        } else {
            (1.0 - 1e-4 * self.lambda) * self.rn
        };
        self.t_limit = newton.trial_time_factor * t_x;
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::halfmap::Crossing;
    use crate::timing::CountingMap;
    use crate::toy::{Scalar, SINE as SINE_MAP};

    /// r(x) = x − 3e-13: a root below the Newton tolerance from 0.
    const JUST_OFF: Scalar = Scalar {
        r: |x| x - 3e-13,
        dr: |_| 1.0,
    };

    #[test]
    fn a_joining_solve_is_the_plain_solve_until_it_reaches_a_known_root() {
        let map = crate::toy::Squares::new(2, 1.0);
        let newton = Newton::default();
        let start = [1.5, 1.5];
        let own = newton.solve(&map, &start, &mut map.workspace());
        assert!(own.converged() && own.iterations > 2, "{own:?}");
        let none = KnownRoots::default();
        assert_eq!(
            newton.solve_joining(&map, &start, &mut map.workspace(), &none),
            own
        );
        // (1, 1) known: the solve ends at the first iterate within 1e-7 of it, before it
        // has met the tolerance, and reports the known root's solve.
        let root = NewtonReport {
            x: vec![1.0, 1.0],
            residual: vec![0.0, 0.0],
            residual_norm: 0.0,
            iterations: 7,
            status: NewtonStatus::Converged,
        };
        let mut known = KnownRoots::new(vec![None, None], 1e-7);
        known.push(&root);
        let counted = CountingMap::new(&map);
        let joined = newton.solve_joining(&counted, &start, &mut counted.workspace(), &known);
        let expect = NewtonReport {
            status: NewtonStatus::Joined,
            ..root.clone()
        };
        assert_eq!(joined, expect);
        assert!(joined.converged());
        assert!(
            counted.jacobians() < own.iterations as u64,
            "{}",
            counted.jacobians()
        );
        // A start within the tolerance of it evaluates nothing.
        let counted = CountingMap::new(&map);
        let at = newton.solve_joining(
            &counted,
            &[1.0 + 1e-9, 1.0],
            &mut counted.workspace(),
            &known,
        );
        assert_eq!((at, counted.maps()), (expect.clone(), 0));
        // A start converging to another root solves on as alone.
        let other = newton.solve(&map, &[-1.5, 1.5], &mut map.workspace());
        assert_eq!(
            newton.solve_joining(&map, &[-1.5, 1.5], &mut map.workspace(), &known),
            other
        );
        // Without periods (the default) an unknown has none: a far point is not near.
        let mut plain = KnownRoots::default();
        plain.push(&root);
        assert!(plain.near(&[5.0, 5.0]).is_none());
        assert!(plain.near(&[1.0, 1.0]).is_some());
        // Only a solve's own convergence becomes a known root, once.
        let mut more = KnownRoots::new(vec![None, None], 1e-7);
        more.push(&expect);
        more.push(&other);
        more.push(&other);
        assert_eq!(more.len(), 1);
    }

    #[test]
    fn refine_moves_to_the_root_even_when_the_start_meets_the_tolerance() {
        let map = JUST_OFF;
        let newton = Newton::default();
        let solved = newton.solve(&map, &[0.0], &mut ());
        assert_eq!(
            (solved.x[0], solved.iterations),
            (0.0, 0),
            "solve stops at once"
        );
        let refined = newton.refine(&map, &[0.0], &mut ());
        assert!(refined.converged(), "{refined:?}");
        assert_eq!(refined.iterations, 1);
        assert!((refined.x[0] - 3e-13).abs() < 1e-20, "{}", refined.x[0]);
    }

    #[test]
    fn refine_iterates_as_solve_from_a_start_above_the_tolerance() {
        let map = Scalar {
            r: |x| x - 0.5,
            dr: |_| 1.0,
        };
        let newton = Newton::default();
        let (a, b) = (
            newton.solve(&map, &[0.0], &mut ()),
            newton.refine(&map, &[0.0], &mut ()),
        );
        assert_eq!(a, b);
        assert_eq!(a.iterations, 1);
    }

    /// r(x; p) = x² + p² − 1 (the unit circle) and its derivatives.
    fn circle(x: &[f64], p: f64) -> Result<Linearisation, &'static str> {
        if !x[0].is_finite() {
            return Err("not finite");
        }
        Ok(Linearisation {
            r: vec![x[0] * x[0] + p * p - 1.0],
            jx: vec![2.0 * x[0]],
            jp: vec![2.0 * p],
        })
    }

    impl AsRef<Linearisation> for Linearisation {
        fn as_ref(&self) -> &Linearisation {
            self
        }
    }

    #[test]
    fn correct_at_fixed_p_finds_the_root_and_keeps_p() {
        let c = Newton::default()
            .correct(&[1.0, 0.6], None, circle)
            .unwrap();
        assert_eq!(c.z[1], 0.6);
        assert!((c.z[0] - 0.8).abs() < 1e-12, "{:?}", c.z);
        assert!(c.eval.r[0].abs() < 1e-12);
        assert!(
            c.iterations >= 3,
            "from 1.0 it takes steps: {}",
            c.iterations
        );
    }

    #[test]
    fn correct_with_a_border_lands_on_the_circle_and_the_row() {
        // From (0.8, 0.6) along the tangent (−0.6, 0.8) by 0.1: the corrected point is on
        // the circle and on the line through the predictor normal to the tangent.
        let t = [-0.6, 0.8];
        let pred = [0.8 - 0.06, 0.6 + 0.08];
        let border = Border {
            tangent: &t,
            predicted: &pred,
        };
        let c = Newton::default()
            .correct(&pred, Some(border), circle)
            .unwrap();
        let (x, p) = (c.z[0], c.z[1]);
        assert!((x * x + p * p - 1.0).abs() < 1e-12, "{:?}", c.z);
        let row = (x - pred[0]) * t[0] + (p - pred[1]) * t[1];
        assert!(row.abs() < Border::TOL, "{row}");
        assert!(p > 0.6 && x < 0.8, "it moved along the branch: {:?}", c.z);
    }

    #[test]
    fn correct_reports_a_singular_jacobian_at_its_iterate() {
        let e = Newton::default()
            .correct(&[0.0, 0.6], None, circle)
            .unwrap_err();
        assert_eq!(e, CorrectorError::SingularJacobian { iteration: 0 });
        assert_eq!(e.to_string(), "singular Jacobian");
    }

    #[test]
    fn correct_without_a_root_stops_after_max_iter_steps() {
        // x² = −3 has no real root: Newton wanders.
        let newton = Newton {
            tol: 1e-10,
            max_iter: 8,
            ..Newton::default()
        };
        let e = newton.correct(&[1.0, 2.0], None, circle).unwrap_err();
        assert_eq!(e, CorrectorError::NotConverged { iterations: 8 });
        assert_eq!(e.to_string(), "corrector did not converge");
    }

    #[test]
    fn correct_passes_the_evaluation_error_on_with_the_iterate() {
        let mut calls = 0;
        let e = Newton::default()
            .correct(&[1.0, 0.6], None, |x, p| {
                calls += 1;
                if calls == 2 {
                    Err("gone")
                } else {
                    circle(x, p)
                }
            })
            .unwrap_err();
        assert_eq!(
            e,
            CorrectorError::Map {
                iteration: 1,
                error: "gone"
            }
        );
        assert_eq!(e.to_string(), "map: gone");
    }

    #[test]
    fn correct_stops_a_bordered_step_that_is_not_finite() {
        // ∂r/∂x = 1e-320 (not zero, so the matrix is not singular) and r = 1: the step
        // overflows.
        let tiny = |_: &[f64], _: f64| -> Result<Linearisation, &'static str> {
            Ok(Linearisation {
                r: vec![1.0],
                jx: vec![1e-320],
                jp: vec![0.0],
            })
        };
        let (t, pred) = ([0.0, 1.0], [0.0, 0.0]);
        let border = Border {
            tangent: &t,
            predicted: &pred,
        };
        let e = Newton::default()
            .correct(&pred, Some(border), tiny)
            .unwrap_err();
        assert_eq!(e, CorrectorError::Diverged { iteration: 0 });
        // At fixed p the same step reaches the next evaluation, which refuses it.
        let e = Newton::default()
            .correct(&[0.0, 0.0], None, |x, p| {
                if x[0].is_finite() {
                    tiny(x, p)
                } else {
                    Err("not finite")
                }
            })
            .unwrap_err();
        assert_eq!(
            e,
            CorrectorError::Map {
                iteration: 1,
                error: "not finite"
            }
        );
    }

    use crate::toy::Squares;

    /// Newton limited to `max_iter` steps.
    fn steps(max_iter: usize) -> Newton {
        Newton {
            max_iter,
            ..Newton::default()
        }
    }

    #[test]
    fn solve_converges_quadratically_to_the_root() {
        // r = x² − 2 from 1: near the root r_{k+1} = r_k² / 8 (e_{k+1} = e_k² / 2√2).
        let map = Squares::new(1, 2.0);
        let nr = Newton::default().solve(&map, &[1.0], &mut ());
        assert!(nr.converged(), "{nr:?}");
        assert!((nr.x[0] - 2f64.sqrt()).abs() < 1e-12, "{}", nr.x[0]);
        assert!(nr.residual_norm < 1e-12);
        let r: Vec<f64> = (0..nr.iterations)
            .map(|k| steps(k).solve(&map, &[1.0], &mut ()).residual_norm)
            .collect();
        let ratios: Vec<f64> = r
            .windows(2)
            .filter(|w| w[0] < 1e-2)
            .map(|w| w[1] / (w[0] * w[0]))
            .collect();
        assert!(ratios.len() >= 2, "{r:?}");
        for q in &ratios {
            assert!((q - 0.125).abs() < 0.002, "r_(k+1) / r_k^2 = {q} in {r:?}");
        }
    }

    #[test]
    fn solve_reports_a_singular_jacobian() {
        let nr = Newton::default().solve(&Squares::new(1, 2.0), &[0.0], &mut ());
        assert_eq!(
            (nr.status, nr.iterations, nr.x),
            (NewtonStatus::SingularJacobian, 1, vec![0.0])
        );
    }

    #[test]
    fn solve_without_a_root_does_not_converge() {
        // x² + 1 has no real root: the damped steps settle towards its minimum at 0.
        let nr = Newton::default().solve(&Squares::new(1, -1.0), &[0.5], &mut ());
        assert!(!nr.converged());
        assert!(nr.residual_norm >= 1.0, "{nr:?}");
        assert!(matches!(nr.status, NewtonStatus::Stalled), "{nr:?}");
    }

    /// r(x) = x − 3 with a floor of rounding: the residual moves in steps of 4e-12 and is
    /// never smaller than 2e-12 in size, above the tolerance 1e-12 and below 10 times it.
    const ROUNDED: Scalar = Scalar {
        r: |x| 4e-12 * ((x - 3.0) / 4e-12).floor() + 2e-12,
        dr: |_| 1.0,
    };

    #[test]
    fn a_stall_within_the_floor_factor_of_the_tolerance_is_at_the_floor_and_converged() {
        let nr = Newton::default().solve(&ROUNDED, &[3.5], &mut ());
        assert_eq!(nr.status, NewtonStatus::AtFloor, "{nr:?}");
        assert!(nr.converged());
        assert!((nr.x[0] - 3.0).abs() < 1e-11, "{nr:?}");
        let strict = Newton {
            floor_factor: 1.0,
            ..Newton::default()
        };
        let nr = strict.solve(&ROUNDED, &[3.5], &mut ());
        assert_eq!(nr.status, NewtonStatus::Stalled, "{nr:?}");
        assert!(!nr.converged());
    }

    #[test]
    fn solve_stops_at_the_iteration_limit() {
        let nr = steps(2).solve(&Squares::new(1, 2.0), &[10.0], &mut ());
        assert_eq!(
            (nr.status.clone(), nr.iterations),
            (NewtonStatus::MaxIterations, 2)
        );
        assert!(
            nr.residual_norm < 98.0 && nr.residual_norm > 1e-12,
            "{nr:?}"
        );
    }

    #[test]
    fn solve_passes_on_a_point_failure_at_the_start() {
        let map = Squares {
            fail_above: 3.0,
            ..Squares::new(1, 2.0)
        };
        let nr = Newton::default().solve(&map, &[5.0], &mut ());
        assert_eq!(
            (nr.status, nr.iterations, nr.x),
            (
                NewtonStatus::PointFailed(PointFailure::EventNotFound { t_max: 1.0 }),
                0,
                vec![5.0]
            )
        );
    }

    #[test]
    fn solve_passes_on_a_failing_jacobian() {
        let map = Squares {
            jacobian_fails: true,
            ..Squares::new(1, 2.0)
        };
        let nr = Newton::default().solve(&map, &[1.0], &mut ());
        assert_eq!(
            (nr.status, nr.iterations),
            (
                NewtonStatus::PointFailed(PointFailure::TangentialCrossing { rate: 0.0 }),
                0
            )
        );
    }

    #[test]
    fn a_creeping_start_tries_at_most_the_grown_damping_first() {
        // r = sign(x)·|x|^0.01: the Newton step −100 x overshoots, and only dampings below
        // 1/50 reduce |r|, so every step is accepted at 1/64 (the start creeps and ends at
        // the iteration limit). From the third step on, after two creeping steps, the
        // backtracking starts at 4 × 1/64 instead of 1: fewer maps, the same iterates,
        // since no longer step was acceptable.
        const CREEP: Scalar = Scalar {
            r: |x| x.signum() * x.abs().powf(0.01),
            dr: |x| 0.01 * x.abs().powf(-0.99),
        };
        let run = |growth: f64| {
            let map = CountingMap::new(&CREEP);
            let newton = Newton {
                damping_growth: growth,
                ..Newton::default()
            };
            let nr = newton.solve(&map, &[1.0], &mut ());
            (nr, map.maps())
        };
        let (full, full_maps) = run(f64::INFINITY);
        let (grown, grown_maps) = run(4.0);
        assert_eq!(full.status, NewtonStatus::MaxIterations, "{full:?}");
        assert_eq!(full, grown);
        // 1 + 20 × 7 trials (1 to 1/64) against 1 + 2 × 7 + 18 × 3 (1/16 to 1/64).
        assert_eq!((full_maps, grown_maps), (141, 69));
    }

    #[test]
    fn a_start_that_does_not_creep_tries_the_full_step_every_time() {
        // r = atan x from 10: every step is accepted at 1/8 (not creeping), so each
        // starts at the full step whatever the growth.
        let maps = |growth: f64| {
            let map = CountingMap::new(&ATAN);
            let newton = Newton {
                damping_growth: growth,
                ..Newton::default()
            };
            let nr = newton.solve(&map, &[10.0], &mut ());
            assert!(nr.converged(), "{nr:?}");
            (nr.x, map.maps())
        };
        assert_eq!(maps(f64::INFINITY), maps(4.0));
    }

    #[test]
    fn solve_damps_a_step_into_points_that_fail() {
        // From 0.3 the full step lands at 3.48, where the map fails: half of it is taken.
        let map = Squares {
            fail_above: 3.0,
            ..Squares::new(1, 2.0)
        };
        let full = 0.3 - (0.3f64 * 0.3 - 2.0) / 0.6;
        assert!(map.eval(&[full], &mut [0.0], &mut ()).is_err(), "{full}");
        let nr = Newton::default().solve(&map, &[0.3], &mut ());
        assert!(nr.converged(), "{nr:?}");
        assert!((nr.x[0] - 2f64.sqrt()).abs() < 1e-12);
    }

    /// atan x, whose section comes at t = 1 + |x|; [`eval_until`](HalfMap::eval_until)
    /// gives up beyond its limit and counts the evaluations it gave up.
    struct Timed(std::sync::atomic::AtomicUsize);

    const ATAN: Scalar = Scalar {
        r: f64::atan,
        dr: |x| 1.0 / (1.0 + x * x),
    };

    impl HalfMap for Timed {
        type Workspace = ();
        fn n_unknowns(&self) -> usize {
            1
        }
        fn n_conditions(&self) -> usize {
            1
        }
        fn workspace(&self) {}
        fn eval(&self, x: &[f64], r: &mut [f64], ws: &mut ()) -> Result<Crossing, PointFailure> {
            ATAN.eval(x, r, ws).map(|_| Crossing {
                t: 1.0 + x[0].abs(),
            })
        }
        fn eval_until(
            &self,
            x: &[f64],
            r: &mut [f64],
            ws: &mut (),
            t_limit: f64,
        ) -> Result<Crossing, PointFailure> {
            if 1.0 + x[0].abs() > t_limit {
                self.0.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                return Err(PointFailure::TooLate { t_limit });
            }
            self.eval(x, r, ws)
        }
        fn eval_jacobian(
            &self,
            x: &[f64],
            r: &mut [f64],
            jac: &mut [f64],
            ws: &mut (),
        ) -> Result<Crossing, PointFailure> {
            ATAN.eval_jacobian(x, r, jac, ws)?;
            self.eval(x, r, ws)
        }
    }

    #[test]
    fn trials_whose_section_comes_too_late_are_given_up_without_changing_the_solve() {
        // From x = 10 (t = 11) the first step's full trial lands at x ≈ −139 and its
        // half at x ≈ −64: beyond 4 × 11, so both are given up, and so are three long
        // trials of later steps; every step is accepted at the damping it has when every
        // trial is evaluated, so the solve is the same.
        let solve = |factor: f64| {
            let map = Timed(std::sync::atomic::AtomicUsize::new(0));
            let newton = Newton {
                trial_time_factor: factor,
                ..Newton::default()
            };
            let nr = newton.solve(&map, &[10.0], &mut ());
            assert!(nr.converged(), "{nr:?}");
            (nr, map.0.into_inner())
        };
        let (all, none_given_up) = solve(f64::INFINITY);
        let (limited, given_up) = solve(4.0);
        assert_eq!(none_given_up, 0);
        assert_eq!(all, limited);
        assert_eq!(given_up, 5);
        // A tighter factor gives up more trials.
        let (_, tight_given_up) = solve(1.05);
        assert!(tight_given_up > given_up, "{tight_given_up}");
    }

    /// A scalar map with the step scale 1, recording the points it is evaluated at.
    struct Scaled {
        map: Scalar,
        points: std::sync::Mutex<Vec<f64>>,
    }

    impl HalfMap for Scaled {
        type Workspace = ();
        fn n_unknowns(&self) -> usize {
            self.map.n_unknowns()
        }
        fn n_conditions(&self) -> usize {
            self.map.n_conditions()
        }
        fn workspace(&self) {}
        fn eval(&self, x: &[f64], r: &mut [f64], ws: &mut ()) -> Result<Crossing, PointFailure> {
            self.points.lock().expect("not poisoned").push(x[0]);
            self.map.eval(x, r, ws)
        }
        fn eval_jacobian(
            &self,
            x: &[f64],
            r: &mut [f64],
            jac: &mut [f64],
            ws: &mut (),
        ) -> Result<Crossing, PointFailure> {
            self.map.eval_jacobian(x, r, jac, ws)
        }
        fn step_scale(&self, _: usize) -> f64 {
            1.0
        }
    }

    /// The solve of `map` (with the step scale 1) from `x0` at `max_step`, and the points
    /// it evaluated the map at (Jacobians aside).
    fn solve_scaled(map: Scalar, x0: f64, max_step: f64) -> (NewtonReport, Vec<f64>) {
        let map = Scaled {
            map,
            points: std::sync::Mutex::new(Vec::new()),
        };
        let newton = Newton {
            max_step,
            ..Newton::default()
        };
        let nr = newton.solve(&map, &[x0], &mut ());
        (nr, map.points.into_inner().expect("not poisoned"))
    }

    #[test]
    fn a_step_longer_than_max_step_times_the_scale_is_shortened_to_it() {
        // r = atan x from 10: the Newton step −atan(10)·101 ≈ −149 is shortened to −2
        // (max_step 2, scale 1), which is accepted at once; the plain solve first tries
        // x ≈ −139 and accepts a step only at 1/8 of it. Both converge to 0.
        for max_step in [2.0, f64::INFINITY] {
            let (nr, _) = solve_scaled(ATAN, 10.0, max_step);
            assert!(nr.converged() && nr.x[0].abs() < 1e-12, "{nr:?}");
        }
        let (_, short) = solve_scaled(ATAN, 10.0, 2.0);
        assert_eq!(&short[..3], &[10.0, 8.0, 6.0]);
        let (_, plain) = solve_scaled(ATAN, 10.0, f64::INFINITY);
        assert_eq!(&plain[..2], &[10.0, 10.0 - 10f64.atan() * 101.0]);
        // A map without a scale (the default, infinite) is never shortened.
        let unlimited = Newton {
            max_step: f64::INFINITY,
            ..Newton::default()
        };
        assert_eq!(
            Newton::default().solve(&ATAN, &[10.0], &mut ()),
            unlimited.solve(&ATAN, &[10.0], &mut ())
        );
    }

    #[test]
    fn a_step_within_max_step_is_the_plain_newton_step() {
        // sin x from 3: every step is below 0.15, within 2 × 1.
        let limited = solve_scaled(SINE_MAP, 3.0, 2.0);
        assert!(limited.0.converged(), "{limited:?}");
        assert_eq!(limited, solve_scaled(SINE_MAP, 3.0, f64::INFINITY));
    }

    #[test]
    fn shorten_keeps_the_direction_and_meets_the_tightest_limit() {
        let scales = [1.0, 10.0, f64::INFINITY];
        let mut dx = [4.0, -1.0, 1e300];
        shorten(&mut dx[..2], 2.0, |i| scales[i]);
        assert_eq!(&dx[..2], &[2.0, -0.5]);
        // Within every limit: unchanged; an infinite scale never limits.
        let mut within = [1.5, -20.0, 1e300];
        shorten(&mut within, 2.0, |i| scales[i]);
        assert_eq!(within, [1.5, -20.0, 1e300]);
    }
}
