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
//! A fold is where the tangent's p-component changes sign.
//!
//! ## Reference
//! Keller, "Numerical solution of bifurcation and nonlinear eigenvalue problems", in
//! *Applications of Bifurcation Theory*, Academic Press 1977; Allgower & Georg,
//! *Introduction to Numerical Continuation Methods*, SIAM 2003, ch. 2.

use std::ops::ControlFlow;

use nalgebra::{DMatrix, DVector};

use crate::halfmap::{HalfMap, ModelHalfMap, PointFailure};
use crate::SearchError;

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
}

/// A followed branch.
#[derive(Debug, Clone, PartialEq)]
pub struct Branch {
    /// Points in order.
    pub points: Vec<BranchPoint>,
    /// Indices of points next to a fold (the tangent's p-component changed sign after it).
    pub folds: Vec<usize>,
    /// Why it ended.
    pub stop: ContinuationStop,
}

/// Builds the half-map at a parameter value.
pub type MapAt<'a> = dyn Fn(f64) -> Result<ModelHalfMap, SearchError> + 'a;

fn norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, b| a.max(b.abs()))
}

struct Eval {
    r: Vec<f64>,
    jx: Vec<f64>,
    jp: Vec<f64>,
    t: f64,
}

/// r, ∂r/∂x and ∂r/∂p at (x, p).
fn evaluate(build: &MapAt<'_>, x: &[f64], p: f64) -> Result<Eval, String> {
    let map = build(p).map_err(|e| e.to_string())?;
    let (n, m) = (map.n_unknowns(), map.n_conditions());
    let mut ws = map.workspace();
    let mut r = vec![0.0; m];
    let mut jx = vec![0.0; m * n];
    let c = map
        .eval(x, &mut r, &mut ws)
        .map_err(|e: PointFailure| e.to_string())?;
    let mut rr = vec![0.0; m];
    map.eval_jacobian(x, &mut rr, &mut jx, &mut ws)
        .map_err(|e| e.to_string())?;
    let h = 1e-6 * p.abs().max(1.0);
    let mut rp = vec![0.0; m];
    let mut rm = vec![0.0; m];
    let mp = build(p + h).map_err(|e| e.to_string())?;
    mp.eval(x, &mut rp, &mut mp.workspace())
        .map_err(|e| e.to_string())?;
    let mm = build(p - h).map_err(|e| e.to_string())?;
    mm.eval(x, &mut rm, &mut mm.workspace())
        .map_err(|e| e.to_string())?;
    let jp = rp
        .iter()
        .zip(&rm)
        .map(|(a, b)| (a - b) / (2.0 * h))
        .collect();
    Ok(Eval { r, jx, jp, t: c.t })
}

/// The unit tangent solving `[Jx Jp; prev] t = [0; 1]`.
fn tangent(ev: &Eval, n: usize, prev: &[f64]) -> Option<Vec<f64>> {
    let mut a = DMatrix::<f64>::zeros(n + 1, n + 1);
    for i in 0..n {
        for j in 0..n {
            a[(i, j)] = ev.jx[i * n + j];
        }
        a[(i, n)] = ev.jp[i];
    }
    for j in 0..=n {
        a[(n, j)] = prev[j];
    }
    let mut b = DVector::<f64>::zeros(n + 1);
    b[n] = 1.0;
    let t = a.lu().solve(&b)?;
    let len = t.norm();
    (len.is_finite() && len > 0.0).then(|| t.iter().map(|v| v / len).collect())
}

impl Continuation {
    /// Follows the solution `x0` (at `self.from`) of the maps built by `build`; `obs` sees
    /// every accepted point and may stop the run.
    ///
    /// # Errors
    /// [`SearchError::Invalid`] when the start does not converge or the system is not
    /// square (continuation of families is not supported).
    pub fn run(
        &self,
        build: &MapAt<'_>,
        x0: &[f64],
        obs: &mut dyn FnMut(&BranchPoint) -> ControlFlow<()>,
    ) -> Result<Branch, SearchError> {
        let bad = |reason: String| SearchError::Invalid {
            place: "continuation".into(),
            reason,
        };
        let map0 = build(self.from)?;
        let n = map0.n_unknowns();
        if map0.n_conditions() != n {
            return Err(bad(format!(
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
        let dir = (self.to - self.from).signum();
        // Converge the start at p = from.
        let start = self.correct_natural(build, x0, self.from).map_err(|e| {
            bad(format!(
                "the start does not converge at {} = {}: {e}",
                "p", self.from
            ))
        })?;
        let mut points = vec![start.0.clone()];
        let mut folds = Vec::new();
        if obs(&points[0]).is_break() {
            return Ok(Branch {
                points,
                folds,
                stop: ContinuationStop::Observer,
            });
        }
        // Initial tangent: along +p (toward `to`), then projected onto the branch.
        let ev = start.1;
        let mut guess = vec![0.0; n + 1];
        guess[n] = dir;
        let mut t = tangent(&ev, n, &guess)
            .ok_or_else(|| bad("singular bordered system at the start".into()))?;
        if t[n] * dir < 0.0 {
            t.iter_mut().for_each(|v| *v = -*v);
        }
        let mut ds = self.initial_step.min(self.max_step);
        loop {
            if points.len() >= self.max_points {
                return Ok(Branch {
                    points,
                    folds,
                    stop: ContinuationStop::MaxPoints,
                });
            }
            let last = points.last().expect("invariant: non-empty").clone();
            let z: Vec<f64> = last
                .x
                .iter()
                .copied()
                .chain(std::iter::once(last.p))
                .collect();
            // Predictor.
            let (attempt, iters) = match self.stepping {
                Stepping::PseudoArclength => {
                    let pred: Vec<f64> = z.iter().zip(&t).map(|(a, b)| a + ds * b).collect();
                    self.correct_arclength(build, &pred, &t)
                }
                Stepping::Natural => {
                    let p = last.p + dir * ds;
                    // x(p + Δp) ≈ x + (dx/dp) Δp with dx/dp = t_x / t_p from the last tangent.
                    let tp = if t[n].abs() > 1e-12 {
                        t[n]
                    } else {
                        1e-12 * dir
                    };
                    let pred: Vec<f64> = last
                        .x
                        .iter()
                        .zip(&t)
                        .map(|(a, b)| a + b / tp * (p - last.p))
                        .collect();
                    match self.correct_natural(build, &pred, p) {
                        Ok((bp, e)) => (
                            Ok((bp.x.iter().copied().chain(std::iter::once(p)).collect(), e)),
                            bp.iterations,
                        ),
                        Err(e) => (Err(e), self.max_iter),
                    }
                }
            };
            match attempt {
                Ok((znew, evn)) => {
                    let pnew = znew[n];
                    // Past the end: solve exactly at `to` and stop.
                    if (pnew - self.to) * dir > 0.0 {
                        match self.correct_natural(build, &znew[..n], self.to) {
                            Ok((mut bp, _)) => {
                                bp.step = ds;
                                bp.tangent_p = t[n];
                                let _ = obs(&bp);
                                points.push(bp);
                                return Ok(Branch {
                                    points,
                                    folds,
                                    stop: ContinuationStop::Reached,
                                });
                            }
                            Err(_) => {
                                ds *= 0.5;
                                if ds < self.min_step {
                                    return Ok(Branch {
                                        points,
                                        folds,
                                        stop: ContinuationStop::MinStep { p: last.p },
                                    });
                                }
                                continue;
                            }
                        }
                    }
                    // Back out of the range on the start side (after a fold): stop there.
                    if (pnew - self.from) * dir < 0.0 {
                        return Ok(Branch {
                            points,
                            folds,
                            stop: ContinuationStop::LeftRange { p: last.p },
                        });
                    }
                    let tn = match tangent(&evn, n, &t) {
                        Some(mut v) => {
                            // Keep the orientation of travel.
                            if v.iter().zip(&t).map(|(a, b)| a * b).sum::<f64>() < 0.0 {
                                v.iter_mut().for_each(|x| *x = -*x);
                            }
                            v
                        }
                        None => t.clone(),
                    };
                    let bp = BranchPoint {
                        p: pnew,
                        x: znew[..n].to_vec(),
                        residual_norm: norm(&evn.r),
                        half_period: evn.t,
                        step: ds,
                        iterations: iters,
                        tangent_p: tn[n],
                    };
                    if tn[n] * t[n] < 0.0 {
                        folds.push(points.len() - 1);
                    }
                    t = tn;
                    let stop = obs(&bp).is_break();
                    points.push(bp);
                    if stop {
                        return Ok(Branch {
                            points,
                            folds,
                            stop: ContinuationStop::Observer,
                        });
                    }
                    if iters <= 3 {
                        ds = (ds * 1.5).min(self.max_step);
                    } else if iters >= 6 {
                        ds *= 0.7;
                    }
                }
                Err(reason) => {
                    ds *= 0.5;
                    if ds < self.min_step {
                        let stop = if reason.starts_with("map:") {
                            ContinuationStop::MapFailed {
                                p: last.p,
                                reason: reason.trim_start_matches("map:").trim().to_string(),
                            }
                        } else {
                            ContinuationStop::MinStep { p: last.p }
                        };
                        return Ok(Branch {
                            points,
                            folds,
                            stop,
                        });
                    }
                }
            }
        }
    }

    /// Newton in x at fixed p.
    fn correct_natural(
        &self,
        build: &MapAt<'_>,
        x0: &[f64],
        p: f64,
    ) -> Result<(BranchPoint, Eval), String> {
        let n = x0.len();
        let mut x = x0.to_vec();
        for it in 0..=self.max_iter {
            let ev = evaluate(build, &x, p).map_err(|e| format!("map: {e}"))?;
            if norm(&ev.r) < self.tol {
                let bp = BranchPoint {
                    p,
                    x,
                    residual_norm: norm(&ev.r),
                    half_period: ev.t,
                    step: 0.0,
                    iterations: it,
                    tangent_p: 0.0,
                };
                return Ok((bp, ev));
            }
            let j = DMatrix::from_row_slice(n, n, &ev.jx);
            let dx = j
                .lu()
                .solve(&(-DVector::from_column_slice(&ev.r)))
                .ok_or("singular Jacobian")?;
            x.iter_mut().zip(dx.iter()).for_each(|(a, d)| *a += d);
        }
        Err("corrector did not converge".into())
    }

    /// Newton on the bordered system from the predicted point.
    fn correct_arclength(
        &self,
        build: &MapAt<'_>,
        pred: &[f64],
        t: &[f64],
    ) -> (Result<(Vec<f64>, Eval), String>, usize) {
        let n = pred.len() - 1;
        let mut z = pred.to_vec();
        for it in 0..=self.max_iter {
            let ev = match evaluate(build, &z[..n], z[n]) {
                Ok(e) => e,
                Err(e) => return (Err(format!("map: {e}")), it),
            };
            let arc: f64 = z
                .iter()
                .zip(pred)
                .zip(t)
                .map(|((a, b), c)| (a - b) * c)
                .sum();
            if norm(&ev.r) < self.tol && arc.abs() < 1e-12 {
                return (Ok((z, ev)), it);
            }
            let mut a = DMatrix::<f64>::zeros(n + 1, n + 1);
            let mut b = DVector::<f64>::zeros(n + 1);
            for i in 0..n {
                for j in 0..n {
                    a[(i, j)] = ev.jx[i * n + j];
                }
                a[(i, n)] = ev.jp[i];
                b[i] = -ev.r[i];
            }
            for j in 0..=n {
                a[(n, j)] = t[j];
            }
            b[n] = -arc;
            let Some(dz) = a.lu().solve(&b) else {
                return (Err("singular bordered system".into()), it);
            };
            z.iter_mut().zip(dz.iter()).for_each(|(a, d)| *a += d);
            if !z.iter().all(|v| v.is_finite()) {
                return (Err("corrector diverged".into()), it);
            }
        }
        (Err("corrector did not converge".into()), self.max_iter)
    }
}
