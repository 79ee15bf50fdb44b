//! Continuation of a solution of r(x; p) = 0 in a model parameter p: pseudo-arclength
//! with a tangent predictor and a Newton corrector on the bordered system, step-size
//! adaptation from the corrector's iteration count, fold detection, and natural-parameter
//! stepping as the simple alternative.
//!
//! The half-map is rebuilt for every parameter value (the parameter can enter anywhere in
//! the model file). `∂r/∂x` comes from the variational equations; `∂r/∂p` is a central
//! difference in p (step 1e-6 relative), because the parameter is not a state variable.
//!
//! ```text
//! predictor   z̃ = z_k + Δs t_k                        z = (x, p), |t_k| = 1
//! corrector   r(x; p) = 0,  t_k · (z − z̃) = 0          (Newton on the bordered system)
//! tangent     [∂r/∂x  ∂r/∂p; t_kᵀ] t_{k+1} = [0; 1]     then normalised
//! ```
//!
//! A fold is where the tangent's p-component changes sign. Both correctors (bordered, and
//! at fixed p for natural stepping and the ends) are [`Newton::correct`].
//!
//! ## Reference
//! Keller, "Numerical solution of bifurcation and nonlinear eigenvalue problems", in
//! *Applications of Bifurcation Theory*, Academic Press 1977; Allgower & Georg,
//! *Introduction to Numerical Continuation Methods*, SIAM 2003, ch. 2.

use std::cell::RefCell;
use std::ops::ControlFlow;

use nalgebra::DVector;

use crate::bifurcation::{self, Bifurcation, Probe};
use crate::error::SearchError;
use crate::floquet::Floquet;
use crate::halfmap::{HalfMap, HalfMapWorkspace, ModelHalfMap, PointFailure};
use crate::newton::{Border, CorrectorError, CorrectorReport, Linearisation, Newton};

/// How to step along the branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stepping {
    /// Pseudo-arclength: follows the branch around folds.
    PseudoArclength,
    /// Natural parameter stepping: fails at folds.
    Natural,
}

/// Continuation settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Continuation {
    /// Start value of the parameter.
    pub from: f64,
    /// End value of the parameter.
    pub to: f64,
    /// First step (arclength in (x, p); default 0.05 of |to − from|).
    pub initial_step: f64,
    /// Smallest step before giving up (default 1e-8).
    pub min_step: f64,
    /// Largest step (default |to − from| / 5).
    pub max_step: f64,
    /// Corrector tolerance on ‖r‖∞ (default 1e-10).
    pub tol: f64,
    /// Corrector iterations per step (default 8).
    pub max_iter: usize,
    /// At most this many branch points (default 2000).
    pub max_points: usize,
    /// Stepping method.
    pub stepping: Stepping,
}

impl Continuation {
    /// Defaults for a run from `from` to `to`.
    pub fn new(from: f64, to: f64) -> Self {
        let span = (to - from).abs().max(1e-12);
        Self {
            from,
            to,
            initial_step: 0.05 * span,
            min_step: 1e-8,
            max_step: span / 5.0,
            tol: 1e-10,
            max_iter: 8,
            max_points: 2000,
            stepping: Stepping::PseudoArclength,
        }
    }
}

/// One point of a branch.
#[derive(Debug, Clone, PartialEq)]
pub struct BranchPoint {
    /// Parameter value.
    pub p: f64,
    /// Unknowns.
    pub x: Vec<f64>,
    /// ‖r‖∞.
    pub residual_norm: f64,
    /// Section time (s).
    pub half_period: f64,
    /// The step that led here.
    pub step: f64,
    /// Corrector iterations.
    pub iterations: usize,
    /// The tangent's parameter component (sign changes at folds).
    pub tangent_p: f64,
    /// The end time of every phase (s; the last is the section), as counted with the
    /// crossings of [`Branch::crossings`] in force at this point.
    pub phase_times: Vec<f64>,
    /// The gait's Floquet multipliers here, when the map defines them
    /// ([`HalfMap::floquet`]); `None` for a map without multipliers or where they failed.
    pub floquet: Option<Floquet>,
    /// Why the multipliers could not be computed here (the point itself stands).
    pub floquet_error: Option<String>,
    /// The step length or handhold spacing (m) where the map defines one, computed with
    /// the multipliers (`None` where there are none).
    pub spacing: Option<f64>,
}

/// A change of which crossing of a phase's exit event the tracked orbit uses.
///
/// The half-map ends each phase at the k-th crossing of an event. When, along the branch,
/// the event function touches zero earlier in the phase, a new pair of crossings appears
/// before the tracked one and "the k-th crossing" suddenly means another instant: the map
/// jumps to another orbit. The continuation detects the jump (an end time that moves
/// discontinuously between two branch points, or between the last point and the predictor
/// of a failing corrector: the midpoint's end time is far from the mean of the two). When
/// the crossing moved *earlier* it re-counts (k + 1 for a one-way event, k + 2 for
/// `either`); when it moved *later* after such a re-count, the earlier pair has vanished
/// again and it counts back down. Either way the step is redone and must find the orbit
/// again (its end time continuous with the last point's). Otherwise the tracked crossing
/// has disappeared and the branch ends there ([`ContinuationStop::CrossingLost`]).
#[derive(Debug, Clone, PartialEq)]
pub struct CrossingChange {
    /// Index of the last branch point before the change.
    pub after_point: usize,
    /// The phase whose exit crossing changed.
    pub phase: usize,
    /// The parameter between the two points (the last point's and the attempted one's).
    pub p: (f64, f64),
    /// The phase's end time at the last point and where the old count would have jumped
    /// to (s).
    pub t: (f64, f64),
    /// The crossing number before and after (equal when the crossing was lost).
    pub occurrence: (usize, usize),
}

/// Why a continuation ended.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum ContinuationStop {
    /// The end of the parameter range was reached (and solved exactly there).
    Reached,
    /// The corrector failed at the smallest step.
    MinStep {
        /// Parameter value of the last good point.
        p: f64,
        /// When the map at the last point's unknowns changes which crossing ends a phase
        /// within a small change of the parameter (probed up to ±128 difference steps): the
        /// phase, the parameter value where the end time jumped, and the end times before
        /// and after. A likely reason the corrector failed.
        near_crossing: Option<(usize, f64, f64, f64)>,
    },
    /// The half-map could not be evaluated (e.g. the section event is no longer crossed,
    /// or the mass matrix became singular).
    MapFailed {
        /// Parameter value of the last good point.
        p: f64,
        /// Why.
        reason: String,
    },
    /// Too many points.
    MaxPoints,
    /// The branch turned back (through a fold) and left the range on the `from` side.
    LeftRange {
        /// Parameter value of the last point inside the range.
        p: f64,
    },
    /// The observer asked to stop.
    Observer,
    /// The tracked crossing of a phase's exit event disappeared (the event function no
    /// longer reaches zero there): the orbit does not continue. A release triggered by a
    /// time instead of an angle avoids this end.
    CrossingLost {
        /// Parameter value of the last good point.
        p: f64,
        /// The phase whose exit event is no longer crossed.
        phase: usize,
    },
}

/// A followed branch.
#[derive(Debug, Clone, PartialEq)]
pub struct Branch {
    /// Points in order.
    pub points: Vec<BranchPoint>,
    /// Indices of points next to a fold (the tangent's p-component changed sign after it).
    pub folds: Vec<usize>,
    /// Changes of the crossing a phase ends at, in order.
    pub crossings: Vec<CrossingChange>,
    /// Where a counted multiplier crossed the unit circle between two points, located
    /// along the branch, in order.
    pub bifurcations: Vec<Bifurcation>,
    /// Why it ended.
    pub stop: ContinuationStop,
}

/// Builds the half-map at a parameter value: usually `&|p| map.at_parameter(name, p)`
/// ([`ModelHalfMap::at_parameter`]) for a model parameter `name`.
pub type MapAt<'a, M = ModelHalfMap> = dyn Fn(f64) -> Result<M, SearchError> + 'a;

/// What continuation needs of a half-map beyond [`HalfMap`]: the end times of its phases
/// and which crossing of each phase's exit event it counts (see [`CrossingChange`]). A map
/// without phases (a formula, such as a test's analytic map) keeps the defaults: no phase,
/// so no crossing ever changes.
pub trait BranchMap: HalfMap + Sized {
    /// The end time of every phase of the last evaluation in `ws` (s; the last is the
    /// section).
    fn phase_times(ws: &Self::Workspace) -> &[f64] {
        let _ = ws;
        &[]
    }
    /// Number of phases.
    fn n_phases(&self) -> usize {
        0
    }
    /// Which crossing of its exit event ends phase `k` (1 = the first).
    fn exit_occurrence(&self, k: usize) -> usize {
        let _ = k;
        1
    }
    /// Whether phase `k`'s exit counts crossings in one direction only.
    fn exit_is_directional(&self, k: usize) -> bool {
        let _ = k;
        true
    }
    /// The same map with phase `k` ending at crossing `occurrence`.
    #[must_use]
    fn with_exit_occurrence(&self, k: usize, occurrence: usize) -> Self;
    /// The step length or handhold spacing of the gait at the solution `x` (m), when the
    /// map defines one (a search's `spacing`); `None` by default.
    fn spacing_at(&self, x: &[f64], ws: &mut Self::Workspace) -> Option<f64> {
        let _ = (x, ws);
        None
    }
}

impl BranchMap for ModelHalfMap {
    fn phase_times(ws: &HalfMapWorkspace) -> &[f64] {
        ws.phase_times()
    }
    fn n_phases(&self) -> usize {
        ModelHalfMap::n_phases(self)
    }
    fn exit_occurrence(&self, k: usize) -> usize {
        ModelHalfMap::exit_occurrence(self, k)
    }
    fn exit_is_directional(&self, k: usize) -> bool {
        ModelHalfMap::exit_is_directional(self, k)
    }
    fn with_exit_occurrence(&self, k: usize, occurrence: usize) -> Self {
        ModelHalfMap::with_exit_occurrence(self, k, occurrence)
    }
    fn spacing_at(&self, x: &[f64], ws: &mut HalfMapWorkspace) -> Option<f64> {
        let e = self.spacing_expr()?;
        let mut r = vec![0.0; self.n_conditions()];
        let c = self.eval(x, &mut r, ws).ok()?;
        Some(self.eval_at_end(e, c.t, x, ws))
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, b| a.max(b.abs()))
}

/// Why the map could not be evaluated at (x, p).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
enum EvalError {
    /// The map could not be built at p.
    #[error("{error}")]
    Build { error: SearchError },
    /// The map failed at x.
    #[error("{error}")]
    Point { error: PointFailure },
    /// Neither one-sided difference in p is smooth.
    #[error("the map is not smooth in the parameter within ±{h:e} of {p} (a crossing changes on both sides)")]
    NotSmooth { p: f64, h: f64 },
}

impl From<SearchError> for EvalError {
    fn from(error: SearchError) -> Self {
        Self::Build { error }
    }
}

impl From<PointFailure> for EvalError {
    fn from(error: PointFailure) -> Self {
        Self::Point { error }
    }
}

/// The map's linearisation at (x, p) with its section time and phase end times.
struct Eval<M: HalfMap> {
    lin: Linearisation,
    t: f64,
    phase_times: Vec<f64>,
    /// The map at p and its workspace after the run at x (for the multipliers there),
    /// boxed: a workspace holds every phase's integrators, too big to move from frame to
    /// frame on the stack.
    run: Box<(M, M::Workspace)>,
}

impl<M: HalfMap> AsRef<Linearisation> for Eval<M> {
    fn as_ref(&self) -> &Linearisation {
        &self.lin
    }
}

/// The phase end times of the map at (x, p), without derivatives.
fn phase_times_at<M: BranchMap>(
    build: &MapAt<'_, M>,
    x: &[f64],
    p: f64,
) -> Result<Vec<f64>, EvalError> {
    let map = build(p)?;
    let mut ws = map.workspace();
    let mut r = vec![0.0; map.n_conditions()];
    map.eval(x, &mut r, &mut ws)?;
    Ok(M::phase_times(&ws).to_vec())
}

/// r, ∂r/∂x and ∂r/∂p at (x, p).
fn evaluate<M: BranchMap>(build: &MapAt<'_, M>, x: &[f64], p: f64) -> Result<Eval<M>, EvalError> {
    let map = build(p)?;
    let (n, m) = (map.n_unknowns(), map.n_conditions());
    let mut ws = map.workspace();
    let mut r = vec![0.0; m];
    let mut jx = vec![0.0; m * n];
    let c = map.eval(x, &mut r, &mut ws)?;
    let phase_times = M::phase_times(&ws).to_vec();
    let mut rr = vec![0.0; m];
    map.eval_jacobian(x, &mut rr, &mut jx, &mut ws)?;
    // ∂r/∂p by a central difference; next to a change of crossing (an end time that jumps
    // within the difference step) by the one-sided difference on the smooth side.
    let h = 1e-6 * p.abs().max(1.0);
    let side = |q: f64| -> Result<Option<Vec<f64>>, EvalError> {
        let mq = build(q)?;
        let mut wq = mq.workspace();
        let mut rq = vec![0.0; m];
        match mq.eval(x, &mut rq, &mut wq) {
            Ok(cq) => {
                let scale = 1e-3 * c.t.abs().max(1e-9);
                let smooth = M::phase_times(&wq)
                    .iter()
                    .zip(&phase_times)
                    .all(|(a, b)| (a - b).abs() < scale)
                    && (cq.t - c.t).abs() < scale;
                Ok(smooth.then_some(rq))
            }
            Err(_) => Ok(None),
        }
    };
    let jp = match (side(p + h)?, side(p - h)?) {
        (Some(rp), Some(rm)) => rp
            .iter()
            .zip(&rm)
            .map(|(a, b)| (a - b) / (2.0 * h))
            .collect(),
        (Some(rp), None) => rp.iter().zip(&r).map(|(a, b)| (a - b) / h).collect(),
        (None, Some(rm)) => r.iter().zip(&rm).map(|(a, b)| (a - b) / h).collect(),
        (None, None) => return Err(EvalError::NotSmooth { p, h }),
    };
    Ok(Eval {
        lin: Linearisation { r, jx, jp },
        t: c.t,
        phase_times,
        run: Box::new((map, ws)),
    })
}

/// Probes the map at the unknowns of `last` for parameter changes of 1, 2, 4, … 128
/// difference steps either way: the first where a phase's end time jumps (by more than
/// 1e-3 of the half period), as `(phase, p, t at the point, t there)`.
fn crossing_near<M: BranchMap>(
    build: &MapAt<'_, M>,
    last: &BranchPoint,
) -> Option<(usize, f64, f64, f64)> {
    let h = 1e-6 * last.p.abs().max(1.0);
    let scale = 1e-3 * last.half_period.abs().max(1e-9);
    for k in 0..8 {
        for sign in [1.0, -1.0] {
            let p = last.p + sign * h * f64::from(1u32 << k);
            let Ok(t) = phase_times_at(build, &last.x, p) else {
                continue;
            };
            let jump = t
                .iter()
                .zip(&last.phase_times)
                .position(|(a, b)| (a - b).abs() > scale);
            if let Some(i) = jump {
                return Some((i, p, last.phase_times[i], t[i]));
            }
        }
    }
    None
}

/// What to do after comparing a new point's phase end times with the last point's.
enum Recount {
    /// No change of crossing: go on.
    Keep,
    /// A crossing appeared earlier and was counted in: redo the step.
    Retry,
    /// The tracked crossing of this phase vanished (or could not be found again).
    Lost(usize),
}

/// The first phase whose end time jumps between the branch point `last` and the new point
/// `znew = (x, p)` (end times `t_new`): it changes by more than 1e-3 of the half period and
/// the midpoint's end time is further than a quarter of the change from the mean (a smooth
/// change would put it near the mean). A midpoint where the map fails counts as a jump.
fn jumped<M: BranchMap>(
    build: &MapAt<'_, M>,
    last: &BranchPoint,
    znew: &[f64],
    t_new: &[f64],
) -> Option<usize> {
    let n = last.x.len();
    let scale = 1e-3 * last.half_period.abs().max(1e-9);
    let big: Vec<usize> = (0..t_new.len().min(last.phase_times.len()))
        .filter(|&k| (t_new[k] - last.phase_times[k]).abs() > scale)
        .collect();
    let first = *big.first()?;
    let xm: Vec<f64> = (0..n).map(|i| 0.5 * (last.x[i] + znew[i])).collect();
    let Ok(tm) = phase_times_at(build, &xm, 0.5 * (last.p + znew[n])) else {
        return Some(first);
    };
    big.into_iter().find(|&k| {
        let (a, b) = (last.phase_times[k], t_new[k]);
        (tm[k] - 0.5 * (a + b)).abs() > 0.25 * (b - a).abs()
    })
}

/// The unit tangent solving `[Jx Jp; prev] t = [0; 1]`.
fn tangent<M: HalfMap>(ev: &Eval<M>, n: usize, prev: &[f64]) -> Option<Vec<f64>> {
    let a = ev.lin.bordered(prev);
    let mut b = DVector::<f64>::zeros(n + 1);
    b[n] = 1.0;
    let t = a.lu().solve(&b)?;
    let len = t.norm();
    (len.is_finite() && len > 0.0).then(|| t.iter().map(|v| v / len).collect())
}

/// A corrected point z = (x, p), or why the corrector failed.
type Corrected<M> = Result<CorrectorReport<Eval<M>>, CorrectorError<EvalError>>;

impl Continuation {
    /// Follows the solution `x0` (at `self.from`) of the maps built by `build`; `obs` sees
    /// every accepted point and may stop the run.
    ///
    /// # Errors
    /// [`SearchError::Invalid`] when the start does not converge or the system is not
    /// square (continuation of families is not supported).
    pub fn run<M: BranchMap>(
        &self,
        build: &MapAt<'_, M>,
        x0: &[f64],
        obs: &mut dyn FnMut(&BranchPoint) -> ControlFlow<()>,
    ) -> Result<Branch, SearchError> {
        let map0 = build(self.from)?;
        let n = map0.n_unknowns();
        if map0.n_conditions() != n {
            return Err(invalid(format!(
                "needs as many conditions as unknowns ({} vs {n})",
                map0.n_conditions()
            )));
        }
        if x0.len() != n {
            return Err(SearchError::DimensionMismatch {
                expected: n,
                found: x0.len(),
            });
        }
        // Every map is built with the crossing counts in force (see `CrossingChange`).
        let occ = RefCell::new(
            (0..map0.n_phases())
                .map(|k| map0.exit_occurrence(k))
                .collect::<Vec<_>>(),
        );
        let counted = |p: f64| -> Result<M, SearchError> {
            let mut m = build(p)?;
            for (k, &o) in occ.borrow().iter().enumerate() {
                if m.exit_occurrence(k) != o {
                    m = m.with_exit_occurrence(k, o);
                }
            }
            Ok(m)
        };
        let mut tracer = Tracer::start(self, &counted, &occ, x0)?;
        if obs(&tracer.points[0]).is_break() {
            return Ok(tracer.finish(ContinuationStop::Observer));
        }
        loop {
            if let Some(stop) = tracer.step(obs)? {
                return Ok(tracer.finish(stop));
            }
        }
    }

    /// The corrector's settings.
    fn newton(&self) -> Newton {
        Newton {
            tol: self.tol,
            max_iter: self.max_iter,
            ..Newton::default()
        }
    }

    /// Newton in x at fixed p, from x0: the branch point there.
    fn correct_natural<M: BranchMap>(
        &self,
        build: &MapAt<'_, M>,
        x0: &[f64],
        p: f64,
    ) -> Result<(BranchPoint, Eval<M>), CorrectorError<EvalError>> {
        let z0: Vec<f64> = x0.iter().copied().chain(std::iter::once(p)).collect();
        let mut c = self
            .newton()
            .correct(&z0, None, |x, p| evaluate(build, x, p))?;
        let n = x0.len();
        let (floquet, floquet_error, spacing) = stability_at(&mut c.eval, &c.z[..n]);
        let bp = BranchPoint {
            p,
            x: c.z[..n].to_vec(),
            residual_norm: norm(&c.eval.lin.r),
            half_period: c.eval.t,
            step: 0.0,
            iterations: c.iterations,
            tangent_p: 0.0,
            phase_times: c.eval.phase_times.clone(),
            floquet,
            floquet_error,
            spacing,
        };
        Ok((bp, c.eval))
    }
}

/// The multipliers at the solution `x` of the map of `ev` (its workspace is reused), or
/// why they failed; `(None, None)` for a map without multipliers.
fn multipliers<M: HalfMap>(ev: &mut Eval<M>, x: &[f64]) -> (Option<Floquet>, Option<String>) {
    let (map, ws) = &mut *ev.run;
    match map.floquet(x, ws) {
        None => (None, None),
        Some(Ok(f)) => (Some(f), None),
        Some(Err(e)) => (None, Some(e.to_string())),
    }
}

/// What a branch point carries about its gait's stability: the multipliers, why they
/// failed, and (only with multipliers, for the bifurcation picture) the spacing.
type Stab = (Option<Floquet>, Option<String>, Option<f64>);

/// [`multipliers`] and, where there are any, the spacing.
fn stability_at<M: BranchMap>(ev: &mut Eval<M>, x: &[f64]) -> Stab {
    let (f, e) = multipliers(ev, x);
    let sp = if f.is_some() || e.is_some() {
        let (map, ws) = &mut *ev.run;
        map.spacing_at(x, ws)
    } else {
        None
    };
    (f, e, sp)
}

/// A [`SearchError::Invalid`] of the continuation.
fn invalid(reason: String) -> SearchError {
    SearchError::Invalid {
        place: "continuation".into(),
        reason,
    }
}

/// What to do after a step.
type Next = Result<Option<ContinuationStop>, SearchError>;

/// The state of a run of [`Continuation::run`].
struct Tracer<'a, M: BranchMap> {
    c: &'a Continuation,
    /// Builds the map at p with the crossing counts `occ`.
    build: &'a MapAt<'a, M>,
    occ: &'a RefCell<Vec<usize>>,
    /// Number of unknowns.
    n: usize,
    /// +1 toward `to`, −1 if `to` is below `from`.
    dir: f64,
    points: Vec<BranchPoint>,
    folds: Vec<usize>,
    crossings: Vec<CrossingChange>,
    bifurcation_list: Vec<Bifurcation>,
    /// A re-counted crossing waiting for its first point: (phase, end time there, the end
    /// time the old count jumped to).
    pending: Option<(usize, f64, f64)>,
    /// The unit tangent at the last point.
    t: Vec<f64>,
    /// The next step.
    ds: f64,
}

impl<'a, M: BranchMap> Tracer<'a, M> {
    /// Converges the start at p = `from` and takes the tangent there.
    fn start(
        c: &'a Continuation,
        build: &'a MapAt<'a, M>,
        occ: &'a RefCell<Vec<usize>>,
        x0: &[f64],
    ) -> Result<Self, SearchError> {
        let n = x0.len();
        let dir = (c.to - c.from).signum();
        let (start, ev) = c.correct_natural(build, x0, c.from).map_err(|e| {
            invalid(format!(
                "the start does not converge at {} = {}: {e}",
                "p", c.from
            ))
        })?;
        // Initial tangent: along +p (toward `to`), then projected onto the branch.
        let mut guess = vec![0.0; n + 1];
        guess[n] = dir;
        let mut t = tangent(&ev, n, &guess)
            .ok_or_else(|| invalid("singular bordered system at the start".into()))?;
        if t[n] * dir < 0.0 {
            t.iter_mut().for_each(|v| *v = -*v);
        }
        Ok(Self {
            c,
            build,
            occ,
            n,
            dir,
            points: vec![start],
            folds: Vec::new(),
            crossings: Vec::new(),
            bifurcation_list: Vec::new(),
            pending: None,
            t,
            ds: c.initial_step.min(c.max_step),
        })
    }

    fn finish(self, stop: ContinuationStop) -> Branch {
        Branch {
            points: self.points,
            folds: self.folds,
            crossings: self.crossings,
            bifurcations: self.bifurcation_list,
            stop,
        }
    }

    /// One predictor–corrector step from the last point: the stop, if the run ends.
    fn step(&mut self, obs: &mut dyn FnMut(&BranchPoint) -> ControlFlow<()>) -> Next {
        if self.points.len() >= self.c.max_points {
            return Ok(Some(ContinuationStop::MaxPoints));
        }
        let last = self.points.last().expect("invariant: non-empty").clone();
        let (pred_z, attempt) = self.predict_correct(&last);
        match attempt {
            Ok(c) => self.accept(&last, c, obs),
            Err(e) => self.retreat(&last, &pred_z, &e),
        }
    }

    /// The predicted point (kept to look for a crossing change when the corrector fails)
    /// and the corrector's answer from there.
    fn predict_correct(&self, last: &BranchPoint) -> (Vec<f64>, Corrected<M>) {
        let (n, t, ds) = (self.n, &self.t, self.ds);
        let z: Vec<f64> = last
            .x
            .iter()
            .copied()
            .chain(std::iter::once(last.p))
            .collect();
        let newton = self.c.newton();
        let eval = |x: &[f64], p| evaluate(self.build, x, p);
        match self.c.stepping {
            Stepping::PseudoArclength => {
                let pred_z: Vec<f64> = z.iter().zip(t).map(|(a, b)| a + ds * b).collect();
                let border = Border {
                    tangent: t,
                    predicted: &pred_z,
                };
                let c = newton.correct(&pred_z, Some(border), eval);
                (pred_z, c)
            }
            Stepping::Natural => {
                let p = last.p + self.dir * ds;
                // x(p + Δp) ≈ x + (dx/dp) Δp with dx/dp = t_x / t_p from the last tangent.
                let tp = if t[n].abs() > 1e-12 {
                    t[n]
                } else {
                    1e-12 * self.dir
                };
                let pred_z: Vec<f64> = last
                    .x
                    .iter()
                    .zip(t)
                    .map(|(a, b)| a + b / tp * (p - last.p))
                    .chain(std::iter::once(p))
                    .collect();
                let c = newton.correct(&pred_z, None, eval);
                (pred_z, c)
            }
        }
    }

    /// Takes the corrected point `c` unless it is past an end of the range or its end
    /// times say the crossing count changed.
    fn accept(
        &mut self,
        last: &BranchPoint,
        mut c: CorrectorReport<Eval<M>>,
        obs: &mut dyn FnMut(&BranchPoint) -> ControlFlow<()>,
    ) -> Next {
        let (n, dir) = (self.n, self.dir);
        let pnew = c.z[n];
        if (pnew - self.c.to) * dir > 0.0 {
            return Ok(self.end_at_to(last, &c.z[..n], obs));
        }
        // Back out of the range on the start side (after a fold): stop there.
        if (pnew - self.c.from) * dir < 0.0 {
            return Ok(Some(ContinuationStop::LeftRange { p: last.p }));
        }
        // A phase end time that jumped: the count of crossings changed.
        match self.recount(&c.z, &c.eval.phase_times)? {
            Recount::Keep => {}
            Recount::Retry => return Ok(None),
            Recount::Lost(phase) => {
                return Ok(Some(ContinuationStop::CrossingLost { p: last.p, phase }))
            }
        }
        let tn = match tangent(&c.eval, n, &self.t) {
            Some(mut v) => {
                // Keep the orientation of travel.
                if v.iter().zip(&self.t).map(|(a, b)| a * b).sum::<f64>() < 0.0 {
                    v.iter_mut().for_each(|x| *x = -*x);
                }
                v
            }
            None => self.t.clone(),
        };
        let (floquet, floquet_error, spacing) = stability_at(&mut c.eval, &c.z[..n]);
        let bp = BranchPoint {
            p: pnew,
            x: c.z[..n].to_vec(),
            residual_norm: norm(&c.eval.lin.r),
            half_period: c.eval.t,
            step: self.ds,
            iterations: c.iterations,
            tangent_p: tn[n],
            phase_times: c.eval.phase_times.clone(),
            floquet,
            floquet_error,
            spacing,
        };
        if tn[n] * self.t[n] < 0.0 {
            self.folds.push(self.points.len() - 1);
        }
        self.t = tn;
        let stop = obs(&bp).is_break();
        self.points.push(bp);
        self.bifurcations();
        if stop {
            return Ok(Some(ContinuationStop::Observer));
        }
        if c.iterations <= 3 {
            self.ds = (self.ds * 1.5).min(self.c.max_step);
        } else if c.iterations >= 6 {
            self.ds *= 0.7;
        }
        Ok(None)
    }

    /// Locates every bifurcation between the last two points (see [`crate::bifurcation`]):
    /// bisection along their secant, each probe a point of the branch corrected on the
    /// hyperplane normal to the secant at that arclength (the pseudo-arclength corrector).
    fn bifurcations(&mut self) {
        let k = self.points.len() - 2;
        let (a, b) = (&self.points[k], &self.points[k + 1]);
        let (Some(fa), Some(fb)) = (&a.floquet, &b.floquet) else {
            return;
        };
        if bifurcation::n_unstable(fa) == bifurcation::n_unstable(fb) {
            return;
        }
        let z = |q: &BranchPoint| -> Vec<f64> { q.x.iter().copied().chain([q.p]).collect() };
        let (za, zb) = (z(a), z(b));
        let len = za
            .iter()
            .zip(&zb)
            .map(|(u, v)| (v - u) * (v - u))
            .sum::<f64>()
            .sqrt();
        let d: Vec<f64> = za.iter().zip(&zb).map(|(u, v)| (v - u) / len).collect();
        let (n, build, newton) = (self.n, self.build, self.c.newton());
        let mut probe = |s: f64| -> Result<Probe, String> {
            let pred: Vec<f64> = za.iter().zip(&d).map(|(u, v)| u + s * v).collect();
            let border = Border {
                tangent: &d,
                predicted: &pred,
            };
            let mut c = newton
                .correct(&pred, Some(border), |x, p| evaluate(build, x, p))
                .map_err(|e| format!("the corrector failed at {} = {}: {e}", "p", pred[n]))?;
            match stability_at(&mut c.eval, &c.z[..n]) {
                (Some(floquet), _, spacing) => Ok(Probe {
                    z: c.z,
                    floquet,
                    spacing,
                }),
                (None, e, _) => Err(e.unwrap_or_else(|| "the map gave no multipliers".into())),
            }
        };
        let start = Probe {
            z: za.clone(),
            floquet: fa.clone(),
            spacing: a.spacing,
        };
        let end = Probe {
            z: zb.clone(),
            floquet: fb.clone(),
            spacing: b.spacing,
        };
        let found = bifurcation::locate(start, &end, len, self.c.tol, k, &mut probe);
        self.bifurcation_list.extend(found);
    }

    /// A step that went past `to`: solves exactly there and ends, or halves the step.
    fn end_at_to(
        &mut self,
        last: &BranchPoint,
        x: &[f64],
        obs: &mut dyn FnMut(&BranchPoint) -> ControlFlow<()>,
    ) -> Option<ContinuationStop> {
        match self.c.correct_natural(self.build, x, self.c.to) {
            Ok((mut bp, _)) => {
                bp.step = self.ds;
                bp.tangent_p = self.t[self.n];
                let _ = obs(&bp);
                self.points.push(bp);
                self.bifurcations();
                Some(ContinuationStop::Reached)
            }
            Err(_) => {
                self.ds *= 0.5;
                (self.ds < self.c.min_step).then(|| ContinuationStop::MinStep {
                    p: last.p,
                    near_crossing: crossing_near(self.build, last),
                })
            }
        }
    }

    /// After a failed corrector: looks for a crossing change between the last point and
    /// the predictor `pred_z`, or halves the step and ends at the smallest.
    fn retreat(
        &mut self,
        last: &BranchPoint,
        pred_z: &[f64],
        error: &CorrectorError<EvalError>,
    ) -> Next {
        let n = self.n;
        // A corrector that still fails at tiny steps may have met a crossing change: the
        // map jumps between the last point and the predictor. (At larger steps the end
        // times may just be far from linear.)
        if self.pending.is_none() && self.ds < 64.0 * self.c.min_step {
            if let Ok(tp) = phase_times_at(self.build, &pred_z[..n], pred_z[n]) {
                match self.recount(pred_z, &tp)? {
                    Recount::Keep => {}
                    Recount::Retry => return Ok(None),
                    Recount::Lost(phase) => {
                        return Ok(Some(ContinuationStop::CrossingLost { p: last.p, phase }))
                    }
                }
            }
        }
        self.ds *= 0.5;
        if self.ds < self.c.min_step {
            Ok(Some(self.smallest_step_stop(last, error)))
        } else {
            Ok(None)
        }
    }

    /// Why the run ends when the corrector failed with `error` at the smallest step.
    fn smallest_step_stop(
        &mut self,
        last: &BranchPoint,
        error: &CorrectorError<EvalError>,
    ) -> ContinuationStop {
        if let Some((phase, _, _)) = self.pending {
            // The re-counted orbit was never found: the crossing is lost.
            let c = self
                .crossings
                .last_mut()
                .expect("invariant: pending change");
            c.occurrence.1 = c.occurrence.0;
            return ContinuationStop::CrossingLost { p: last.p, phase };
        }
        match error {
            CorrectorError::Map { error, .. } => ContinuationStop::MapFailed {
                p: last.p,
                reason: error.to_string().trim().to_string(),
            },
            _ => ContinuationStop::MinStep {
                p: last.p,
                near_crossing: crossing_near(self.build, last),
            },
        }
    }

    /// Compares the phase end times `t_new` at `znew = (x, p)` with the last branch
    /// point's and updates the crossing counts (see [`CrossingChange`]); a re-count that
    /// still has to find the orbit again waits in `pending`.
    fn recount(&mut self, znew: &[f64], t_new: &[f64]) -> Result<Recount, SearchError> {
        let last = self.points.last().expect("invariant: non-empty branch");
        if let Some((k, t_last, t_jump)) = self.pending {
            if (t_new[k] - t_last).abs() < 0.25 * (t_jump - t_last).abs() {
                self.pending = None;
                return Ok(Recount::Keep);
            }
            // Re-counting did not find the orbit again: it ends here.
            let c = self
                .crossings
                .last_mut()
                .expect("invariant: pending change");
            c.occurrence.1 = c.occurrence.0;
            self.occ.borrow_mut()[k] = c.occurrence.0;
            return Ok(Recount::Lost(k));
        }
        let Some(k) = jumped(self.build, last, znew, t_new) else {
            return Ok(Recount::Keep);
        };
        let (t_last, t_jump) = (last.phase_times[k], t_new[k]);
        let before = self.occ.borrow()[k];
        // A crossing pair appeared before the tracked one (it now has a higher number), or
        // an earlier pair vanished (a lower number); otherwise the tracked crossing itself
        // is gone.
        let step = if (self.build)(last.p)?.exit_is_directional(k) {
            1
        } else {
            2
        };
        let after = if t_jump < t_last {
            before + step
        } else if before > step {
            before - step
        } else {
            before
        };
        self.crossings.push(CrossingChange {
            after_point: self.points.len() - 1,
            phase: k,
            p: (last.p, znew[znew.len() - 1]),
            t: (t_last, t_jump),
            occurrence: (before, after),
        });
        if after == before {
            return Ok(Recount::Lost(k));
        }
        self.occ.borrow_mut()[k] = after;
        self.pending = Some((k, t_last, t_jump));
        Ok(Recount::Retry)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bifurcation::BifurcationKind;
    use crate::toy::{FixedPoint, LOGISTIC, NEIMARK_SACKER, SADDLE_NODE};
    use gaitfind_dynamics::Model;

    /// r(w; p) = w² + p² − 1 (a pendulum run to t = 0.1 whose condition reads only the
    /// unknown and the parameter): the branch w = ±√(1 − p²) turns back at p = 1.
    const CIRCLE: &str = r#"
name = "circle"
description = "a branch with a fold at p = 1"

[parameters]
p = 0

[root]
body = "link"
kind = "pinned"

[[body]]
name = "link"
mass = 1
inertia = "1/12"
com = 0.5

[search.s]
unknowns = [{ name = "w", range = [-2, 2] }]
start.rates = { link = "w" }
section = { event = "t - 0.1", direction = "rising", t_max = 1 }
conditions = ["w^2 + p^2 - 1"]
"#;

    fn circle() -> ModelHalfMap {
        let model = Model::from_toml_str(CIRCLE).expect("model");
        let table: toml::Table = toml::from_str(CIRCLE).expect("TOML");
        let spec = table["search"]["s"].clone().try_into().expect("search");
        ModelHalfMap::new(&model, "s", &spec).expect("search compiles")
    }

    fn follow(stepping: Stepping) -> Branch {
        let map = circle();
        let mut c = Continuation::new(0.0, 2.0);
        c.stepping = stepping;
        c.run(&|p| map.at_parameter("p", p), &[1.0], &mut |_| {
            ControlFlow::Continue(())
        })
        .expect("the start converges")
    }

    #[test]
    fn pseudo_arclength_goes_round_the_fold() {
        let b = follow(Stepping::PseudoArclength);
        for q in &b.points {
            let r = q.x[0] * q.x[0] + q.p * q.p - 1.0;
            assert!(r.abs() < 1e-10, "off the circle at {q:?}");
        }
        assert_eq!(b.folds.len(), 1, "{:?}", b.stop);
        let fold = b.folds[0];
        // The fold sits between the point before the turn and the one after it.
        let (before, after) = (&b.points[fold], &b.points[fold + 1]);
        assert!(before.x[0] > -0.5 && after.x[0] < 0.5 && before.p > 0.8);
        assert!(before.tangent_p > 0.0 && after.tangent_p < 0.0);
        // Before the fold w > 0 and p grows, after it w < 0 and p shrinks.
        assert!(b.points[..=fold].windows(2).all(|w| w[1].p > w[0].p));
        assert!(b.points[fold + 1..].windows(2).all(|w| w[1].p < w[0].p));
        assert!(b.points[fold + 1..].iter().all(|q| q.x[0] < 0.0));
        let ContinuationStop::LeftRange { p } = b.stop else {
            panic!("{:?}", b.stop);
        };
        assert_eq!(p, b.points.last().unwrap().p);
        assert!(p > 0.0 && p < 0.8, "left the range at p = {p}");
    }

    #[test]
    fn natural_stepping_stops_at_the_fold() {
        let b = follow(Stepping::Natural);
        assert!(b.folds.is_empty());
        assert!(b.points.iter().all(|q| q.x[0] > 0.0));
        let ContinuationStop::MinStep { p, near_crossing } = b.stop else {
            panic!("{:?}", b.stop);
        };
        assert_eq!(near_crossing, None);
        assert_eq!(p, b.points.last().unwrap().p);
        assert!(p > 0.99 && p <= 1.0, "stalled at p = {p}");
    }

    #[test]
    fn the_start_must_converge() {
        // At p = 2 the circle has no point: the start fails, naming the parameter value.
        let map = circle();
        let e = Continuation::new(2.0, 3.0)
            .run(&|p| map.at_parameter("p", p), &[1.0], &mut |_| {
                ControlFlow::Continue(())
            })
            .unwrap_err();
        let SearchError::Invalid { place, reason } = &e else {
            panic!("{e:?}");
        };
        assert_eq!(place, "continuation");
        assert!(
            reason.starts_with("the start does not converge at p = 2: "),
            "{reason}"
        );
    }

    #[test]
    fn an_observer_stops_the_run() {
        let map = circle();
        let mut seen = 0;
        let b = Continuation::new(0.0, 0.5)
            .run(&|p| map.at_parameter("p", p), &[1.0], &mut |_| {
                seen += 1;
                if seen == 3 {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            })
            .unwrap();
        assert_eq!(
            (b.stop, b.points.len(), seen),
            (ContinuationStop::Observer, 3, 3)
        );
    }

    #[test]
    fn a_parameter_the_model_refuses_ends_the_run_as_a_map_failure() {
        // A model with a mass that turns negative past p = 0.5.
        let src = CIRCLE.replace("mass = 1", "mass = \"1 - 2*p\"");
        let model = Model::from_toml_str(&src).expect("model");
        let table: toml::Table = toml::from_str(&src).expect("TOML");
        let spec = table["search"]["s"].clone().try_into().expect("search");
        let map = ModelHalfMap::new(&model, "s", &spec).expect("search compiles");
        let b = Continuation::new(0.0, 0.9)
            .run(&|p| map.at_parameter("p", p), &[1.0], &mut |_| {
                ControlFlow::Continue(())
            })
            .unwrap();
        let ContinuationStop::MapFailed { p, reason } = &b.stop else {
            panic!("{:?}", b.stop);
        };
        assert!(*p < 0.5 && *p > 0.49, "last good point at {p}");
        assert!(reason.starts_with("p = 0.5"), "{reason}");
    }

    /// Follows the fixed point of the toy `map` from `from` to `to`.
    fn toy(map: FixedPoint, x0: &[f64], from: f64, to: f64) -> Branch {
        Continuation::new(from, to)
            .run(&|mu| Ok(map.at(mu)), x0, &mut |_| ControlFlow::Continue(()))
            .expect("the start converges")
    }

    /// The one bifurcation of `b`, of `kind`, at `p` (to twice the corrector tolerance).
    fn one_at(b: &Branch, kind: BifurcationKind, p: f64) -> &Bifurcation {
        assert_eq!(b.bifurcations.len(), 1, "{:?}", b.bifurcations);
        let f = &b.bifurcations[0];
        assert_eq!((f.kind, f.located, &f.note), (kind, true, &None), "{f:?}");
        let tol = Continuation::new(0.0, 1.0).tol;
        assert!((f.p - p).abs() <= 2.0 * tol, "located at {} not {p}", f.p);
        assert!((f.bracket.0 - f.bracket.1).abs() <= 2.0 * tol, "{f:?}");
        f
    }

    #[test]
    fn every_point_carries_the_multipliers_of_its_map() {
        let b = toy(LOGISTIC, &[0.6], 2.5, 3.5);
        assert_eq!(b.stop, ContinuationStop::Reached);
        for q in &b.points {
            let f = q.floquet.as_ref().expect("the toy has multipliers");
            // The logistic map's fixed point 1 − 1/μ has the multiplier 2 − μ.
            assert!((f.multipliers[0].re - (2.0 - q.p)).abs() < 1e-9, "{q:?}");
            assert_eq!(q.floquet_error, None);
        }
        // A map without multipliers: none anywhere, and no bifurcation.
        let c = follow(Stepping::PseudoArclength);
        assert!(c.points.iter().all(|q| q.floquet.is_none()));
        assert!(c.bifurcations.is_empty());
    }

    #[test]
    fn the_logistic_fixed_point_period_doubles_at_mu_3() {
        let b = toy(LOGISTIC, &[0.6], 2.5, 3.5);
        let f = one_at(&b, BifurcationKind::PeriodDoubling, 3.0);
        // Its multiplier there is −1 (2 − μ), and x = 1 − 1/μ = 2/3.
        assert!((f.floquet.multipliers[0].re + 1.0).abs() < 1e-9, "{f:?}");
        assert!((f.x[0] - 2.0 / 3.0).abs() < 1e-9);
        assert_eq!(f.unstable, (0, 1));
        // Between the points it names.
        let (a, c) = (&b.points[f.after_point], &b.points[f.after_point + 1]);
        assert!(a.p < 3.0 && c.p > 3.0);
        // Backwards the multiplier re-enters: the same point, the count the other way.
        let back = toy(LOGISTIC, &[1.0 - 1.0 / 3.5], 3.5, 2.5);
        assert_eq!(
            one_at(&back, BifurcationKind::PeriodDoubling, 3.0).unstable,
            (1, 0)
        );
    }

    #[test]
    fn a_saddle_node_is_a_fold_through_plus_one_where_the_branch_turns() {
        let b = toy(SADDLE_NODE, &[1.0], 1.0, -1.0);
        assert!(
            matches!(b.stop, ContinuationStop::LeftRange { .. }),
            "{:?}",
            b.stop
        );
        let f = one_at(&b, BifurcationKind::Fold, 0.0);
        assert!((f.floquet.multipliers[0].re - 1.0).abs() < 1e-9, "{f:?}");
        assert!(f.x[0].abs() < 1e-9, "x = {}", f.x[0]);
        // The multiplier's fold is the branch's fold.
        assert_eq!(b.folds, vec![f.after_point]);
    }

    #[test]
    fn the_normal_form_has_a_neimark_sacker_at_mu_0() {
        let b = toy(NEIMARK_SACKER, &[-0.5, 0.125], -0.5, 0.5);
        assert_eq!(b.stop, ContinuationStop::Reached);
        let f = one_at(&b, BifurcationKind::NeimarkSacker, 0.0);
        assert_eq!(f.unstable, (0, 2));
        for m in &f.floquet.multipliers {
            assert!((m.modulus() - 1.0).abs() < 1e-9, "{m:?}");
            assert!((m.im.abs() - 1f64.sin()).abs() < 1e-9, "{m:?}");
        }
    }
}
