//! A linearly implicit (Rosenbrock) integrator for stiff problems: ROS2, two stages,
//! order 2, L-stable, with the embedded first-order solution for step control.
//!
//! ```text
//! (I − γ h J) k₁ = f(yₙ)
//! (I − γ h J) k₂ = f(yₙ + h k₁) − 2 k₁          γ = 1 + 1/√2
//! yₙ₊₁ = yₙ + h (3/2 k₁ + 1/2 k₂),   error = h/2 (k₁ + k₂)
//! ```
//!
//! One Jacobian and one LU factorisation per step, two right-hand sides. Explicit methods
//! need `h ≲ 3/|λ_max|` for stability however smooth the solution is; this one takes the
//! steps the accuracy of the slow motion allows — the spring-coupled homotopy near ε → 0 is
//! the case in point. It has no dense output or events yet, so half-maps do not use it.
//!
//! ## Reference
//! Verwer, Spee, Blom & Hundsdorfer, "A second-order Rosenbrock method applied to
//! photochemical dispersion problems", *SIAM J. Sci. Comput.* 20 (1999); Hairer & Wanner,
//! *Solving ODEs II*, §IV.7.

use nalgebra::{DMatrix, DVector};

use super::error::{IntegrateError, RhsError};
use super::system::{OdeSystem, Stats};

/// A system that can also give its Jacobian `∂f/∂y` (row-major, dim × dim).
pub trait OdeJacobian: OdeSystem {
    /// `∂f/∂y` at (t, y) into `jac`.
    ///
    /// # Errors
    /// As [`OdeSystem::rhs`].
    fn jacobian(&mut self, t: f64, y: &[f64], jac: &mut [f64]) -> Result<(), RhsError>;
}

/// Counters of a Rosenbrock run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StiffStats {
    /// Right-hand-side and step statistics.
    pub steps: Stats,
    /// Jacobian evaluations.
    pub n_jacobian: usize,
}

/// The ROS2 integrator (allocates its matrices once per call of [`Ros2::integrate`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2 {
    /// Relative tolerance.
    pub rel_tol: f64,
    /// Absolute tolerance.
    pub abs_tol: f64,
    /// Step limit (default 1 000 000).
    pub max_steps: usize,
}

impl Ros2 {
    /// ROS2 at the given tolerances.
    pub fn new(rel_tol: f64, abs_tol: f64) -> Self {
        Self {
            rel_tol,
            abs_tol,
            max_steps: 1_000_000,
        }
    }

    /// Integrates `y` from `t0` to `t_end` in place.
    ///
    /// # Errors
    /// Step-size underflow, too many steps, a failing right-hand side or a singular
    /// iteration matrix, each with the time where it happened.
    #[allow(non_snake_case)]
    pub fn integrate<S: OdeJacobian>(
        &self,
        sys: &mut S,
        t0: f64,
        y: &mut [f64],
        t_end: f64,
    ) -> Result<StiffStats, IntegrateError> {
        let n = sys.dim();
        if y.len() != n {
            return Err(IntegrateError::DimensionMismatch {
                expected: n,
                found: y.len(),
            });
        }
        if !(self.rel_tol > 0.0 && self.abs_tol >= 0.0) {
            return Err(IntegrateError::InvalidTolerance {
                what: "rel_tol must be > 0 and abs_tol >= 0",
            });
        }
        let gamma = 1.0 + 1.0 / 2f64.sqrt();
        let mut st = StiffStats::default();
        let mut t = t0;
        let mut h = ((t_end - t0) * 1e-3).max(1e-8);
        let mut f0 = vec![0.0; n];
        let mut f1 = vec![0.0; n];
        let mut y1 = vec![0.0; n];
        let mut jac = vec![0.0; n * n];
        let rhs = |sys: &mut S, t: f64, y: &[f64], out: &mut [f64]| {
            sys.rhs(t, y, out)
                .map_err(|source| IntegrateError::Rhs { t, source })
        };
        while t < t_end {
            if st.steps.n_steps >= self.max_steps {
                return Err(IntegrateError::MaxSteps {
                    t,
                    max_steps: self.max_steps,
                });
            }
            if h < 1e-14 * t.abs().max(1.0) {
                return Err(IntegrateError::StepSizeUnderflow { t, h });
            }
            h = h.min(t_end - t);
            rhs(sys, t, y, &mut f0)?;
            sys.jacobian(t, y, &mut jac)
                .map_err(|source| IntegrateError::Rhs { t, source })?;
            st.steps.n_rhs += 1;
            st.n_jacobian += 1;
            loop {
                st.steps.n_steps += 1;
                let mut W = DMatrix::<f64>::identity(n, n);
                for i in 0..n {
                    for j in 0..n {
                        W[(i, j)] -= gamma * h * jac[i * n + j];
                    }
                }
                let lu = W.lu();
                let k1 = lu
                    .solve(&DVector::from_column_slice(&f0))
                    .ok_or(IntegrateError::Rhs {
                        t,
                        source: RhsError::SingularMassMatrix { pivot: 0 },
                    })?;
                for i in 0..n {
                    y1[i] = y[i] + h * k1[i];
                }
                rhs(sys, t + h, &y1, &mut f1)?;
                st.steps.n_rhs += 1;
                let b2 = DVector::from_iterator(n, (0..n).map(|i| f1[i] - 2.0 * k1[i]));
                let k2 = lu.solve(&b2).ok_or(IntegrateError::Rhs {
                    t,
                    source: RhsError::SingularMassMatrix { pivot: 0 },
                })?;
                let mut err = 0.0;
                for i in 0..n {
                    y1[i] = y[i] + h * (1.5 * k1[i] + 0.5 * k2[i]);
                    let sk = self.abs_tol + self.rel_tol * y[i].abs().max(y1[i].abs());
                    let e = 0.5 * h * (k1[i] + k2[i]) / sk;
                    err += e * e;
                }
                let err = (err / n as f64).sqrt();
                let fac = (0.9 / err.max(1e-10).sqrt()).clamp(0.2, 5.0);
                if err <= 1.0 && y1.iter().all(|v| v.is_finite()) {
                    t += h;
                    y.copy_from_slice(&y1);
                    st.steps.n_accepted += 1;
                    h *= fac;
                    break;
                }
                st.steps.n_rejected += 1;
                h *= fac.min(0.5);
                if h < 1e-14 * t.abs().max(1.0) {
                    return Err(IntegrateError::StepSizeUnderflow { t, h });
                }
            }
        }
        Ok(st)
    }
}
