//! Damped Newton shooting on r(x) = 0 with the variational Jacobian.
//!
//! Square systems take the Newton step `J dx = −r` (LU with partial pivoting); systems
//! with more unknowns than conditions (families) take the minimum-norm step
//! `dx = −Jᵀ (J Jᵀ)⁻¹ r`, which moves to the nearest point of the solution set. The step
//! is damped by backtracking on ‖r‖ (halving up to 8 times), which also retreats from
//! points where the half-map fails.
//!
//! ## Reference
//! Deuflhard, *Newton Methods for Nonlinear Problems*, Springer 2004, §2.1 (damped Newton)
//! and §4.4.1 (Gauss–Newton for underdetermined systems).

use nalgebra::{DMatrix, DVector};

use crate::halfmap::{HalfMap, PointFailure};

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
    /// The Jacobian is singular.
    SingularJacobian,
    /// The half-map failed at the current iterate.
    PointFailed(PointFailure),
}

/// Newton settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Newton {
    /// Convergence tolerance on ‖r‖∞ (default 1e-12).
    pub tol: f64,
    /// Maximum iterations (default 20: from a scan seed Newton converges in well under
    /// ten; seeds on discontinuities of the map never do and should not cost more).
    pub max_iter: usize,
}

impl Default for Newton {
    fn default() -> Self {
        Self {
            tol: 1e-12,
            max_iter: 20,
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
        self.status == NewtonStatus::Converged
    }
}

fn norm(r: &[f64]) -> f64 {
    r.iter().fold(0.0f64, |a, v| a.max(v.abs()))
}

impl Newton {
    /// Solves `map(x) = 0` from `x0`.
    pub fn solve<M: HalfMap>(&self, map: &M, x0: &[f64], ws: &mut M::Workspace) -> NewtonReport {
        self.solve_at_least(map, x0, ws, 0)
    }

    /// Like [`solve`](Self::solve), but takes at least one Newton step even when `x0`
    /// already meets the tolerance. A solution re-solved on a more accurate map (a tighter
    /// integrator tolerance) must move to that map's root: its residual there is often
    /// below the tolerance already, and stopping at once would report the old root as the
    /// new one. A step taken only for this is accepted when it keeps ‖r‖∞ below the
    /// tolerance.
    pub fn refine<M: HalfMap>(&self, map: &M, x0: &[f64], ws: &mut M::Workspace) -> NewtonReport {
        self.solve_at_least(map, x0, ws, 1)
    }

    fn solve_at_least<M: HalfMap>(
        &self,
        map: &M,
        x0: &[f64],
        ws: &mut M::Workspace,
        min_iter: usize,
    ) -> NewtonReport {
        let n = map.n_unknowns();
        let m = map.n_conditions();
        let mut x = x0.to_vec();
        let mut r = vec![0.0; m];
        let mut jac = vec![0.0; m * n];
        let mut trial = vec![0.0; n];
        let mut rt = vec![0.0; m];
        let mut iterations = 0;
        let report = |x: Vec<f64>, r: Vec<f64>, it, status| NewtonReport {
            residual_norm: norm(&r),
            x,
            residual: r,
            iterations: it,
            status,
        };
        // Residuals come from the plain map (the scan's numbers); the variational run, whose
        // step sequence differs slightly, supplies only the Jacobian.
        if let Err(e) = map.eval(&x, &mut r, ws) {
            return report(x, r, 0, NewtonStatus::PointFailed(e));
        }
        loop {
            let rn = norm(&r);
            let forced = iterations < min_iter;
            if rn < self.tol && !forced {
                return report(x, r, iterations, NewtonStatus::Converged);
            }
            if iterations >= self.max_iter {
                return report(x, r, iterations, NewtonStatus::MaxIterations);
            }
            if let Err(e) = map.eval_jacobian(&x, &mut rt, &mut jac, ws) {
                return report(x, r, iterations, NewtonStatus::PointFailed(e));
            }
            iterations += 1;
            let j = DMatrix::from_row_slice(m, n, &jac);
            let rv = DVector::from_column_slice(&r);
            let dx = if m == n {
                j.lu().solve(&(-&rv))
            } else {
                let jjt = &j * j.transpose();
                jjt.lu().solve(&(-&rv)).map(|y| j.transpose() * y)
            };
            let Some(dx) = dx.filter(|d| d.iter().all(|v| v.is_finite())) else {
                return report(x, r, iterations, NewtonStatus::SingularJacobian);
            };
            let mut lambda = 1.0;
            let mut accepted = false;
            for _ in 0..8 {
                for i in 0..n {
                    trial[i] = x[i] + lambda * dx[i];
                }
                let bound = if forced && rn < self.tol {
                    self.tol
                } else {
                    (1.0 - 1e-4 * lambda) * rn
                };
                if map.eval(&trial, &mut rt, ws).is_ok() && norm(&rt) < bound {
                    accepted = true;
                    break;
                }
                lambda *= 0.5;
            }
            if !accepted {
                return report(x, r, iterations, NewtonStatus::Stalled);
            }
            x.copy_from_slice(&trial);
            r.copy_from_slice(&rt);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::halfmap::Crossing;

    /// r(x) = x − root: a map whose root sits below the Newton tolerance from 0.
    struct Shifted {
        root: f64,
    }

    impl HalfMap for Shifted {
        type Workspace = ();
        fn n_unknowns(&self) -> usize {
            1
        }
        fn n_conditions(&self) -> usize {
            1
        }
        fn workspace(&self) {}
        fn eval(&self, x: &[f64], r: &mut [f64], _: &mut ()) -> Result<Crossing, PointFailure> {
            r[0] = x[0] - self.root;
            Ok(Crossing { t: 1.0 })
        }
        fn eval_jacobian(
            &self,
            x: &[f64],
            r: &mut [f64],
            jac: &mut [f64],
            ws: &mut (),
        ) -> Result<Crossing, PointFailure> {
            jac[0] = 1.0;
            self.eval(x, r, ws)
        }
    }

    #[test]
    fn refine_moves_to_the_root_even_when_the_start_meets_the_tolerance() {
        let map = Shifted { root: 3e-13 };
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
        let map = Shifted { root: 0.5 };
        let newton = Newton::default();
        let (a, b) = (
            newton.solve(&map, &[0.0], &mut ()),
            newton.refine(&map, &[0.0], &mut ()),
        );
        assert_eq!(a, b);
        assert_eq!(a.iterations, 1);
    }
}
