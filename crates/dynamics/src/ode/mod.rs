//! Runge–Kutta integration (explicit and implicit) with step-size control, dense output and
//! event location.
//!
//! This module is the time stepper under every half-map: the equations of motion are handed
//! in as an [`OdeSystem`] (state as plain slices, so the integrator knows nothing about bodies
//! or linear algebra), section conditions as an [`EventSet`], and the search layer reads the
//! trajectory back through [`DenseStep`] views and [`StepObserver`] callbacks.
//!
//! Two embedded pairs of Dormand and Prince are provided, both owning all their work vectors
//! (no heap allocation per step):
//!
//! - [`DormandPrince45`]: the 5(4) pair with Shampine's 4th-order dense output, with step
//!   control that reproduces Hairer's `dopri5.f` step for step;
//! - [`Dop853`]: the 8(5,3) pair with the 7th-order dense output, step control as in
//!   Hairer's `dop853.f`.
//!
//! For stiff systems there is the implicit [`Radau5`] (Radau IIA of order 5, after Hairer's
//! `radau5.f`), which shares the state, the drivers and the dense-output view with the
//! pairs, so events and observers work the same way.
//!
//! [`Solver`] wraps any of them behind one type when the method is chosen at run time, and
//! [`DormandPrince45x2`] integrates two trajectories of one system side by side in the two
//! lanes of SIMD registers (an [`OdeSystem2`]), each with the bits it would get alone, for
//! grid scans.
//!
//! The driver [`DormandPrince45::integrate`] advances until a target time, an event or an
//! observer's request, and reports which as a [`Stop`]. Events are located on the dense output
//! of each accepted step, without extra right-hand-side calls, by [`find_root`].
//!
//! ```
//! use gaitfind_dynamics::ode::{DopriOptions, DormandPrince45, OdeSystem, RhsError, Stop};
//!
//! /// Harmonic oscillator y'' = -y as a first-order system.
//! struct Oscillator;
//! impl OdeSystem for Oscillator {
//!     fn dim(&self) -> usize { 2 }
//!     fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
//!         dydt[0] = y[1];
//!         dydt[1] = -y[0];
//!         Ok(())
//!     }
//! }
//!
//! let mut solver = DormandPrince45::new(2, DopriOptions::dopri5(1e-10, 1e-10))?;
//! solver.reset(0.0, &[1.0, 0.0])?;
//! let stop = solver.integrate(&mut Oscillator, &mut (), std::f64::consts::PI, &mut ())?;
//! assert_eq!(stop, Stop::Reached { t: std::f64::consts::PI });
//! let (_, y) = solver.state();
//! assert!((y[0] + 1.0).abs() < 1e-8);
//! # Ok::<(), gaitfind_dynamics::ode::IntegrateError>(())
//! ```
//!
//! ## Reference
//!
//! - E. Hairer, S. P. Nørsett, G. Wanner, *Solving Ordinary Differential Equations I: Nonstiff
//!   Problems*, 2nd ed., Springer 1993: sec. II.4 (step-size control, initial step), II.5
//!   (the Dormand–Prince pairs `DOPRI5` and `DOP853`), II.6 (dense output).
//! - E. Hairer, G. Wanner, Fortran codes `dopri5.f` and `dop853.f` (version of 2004), whose
//!   step control, initial step heuristic (`HINIT`) and dense output (`CONTD5`, `CONTD8`) are
//!   followed here.
//! - J. R. Dormand, P. J. Prince, "A family of embedded Runge–Kutta formulae", J. Comp. Appl.
//!   Math. 6 (1980); P. J. Prince, J. R. Dormand, "High order embedded Runge–Kutta formulae",
//!   J. Comp. Appl. Math. 7 (1981); L. F. Shampine, "Some practical Runge–Kutta formulas",
//!   Math. Comp. 46 (1986).

mod control;
mod dense;
mod dop853;
mod dopri5;
mod events;
mod expln;
mod lanes;
mod pair;
mod radau;
mod root;
mod rosenbrock;
mod solver;

pub use dense::{DenseStep, InterpolationError};
pub use dop853::Dop853;
pub use dopri5::DormandPrince45;
pub use events::{Direction, EventSet, EventSpec};
pub use pair::{DormandPrince45x2, OdeSystem2};
pub use radau::Radau5;
pub use root::find_root;
pub use rosenbrock::{OdeJacobian, Ros2, StiffStats};
pub use solver::{Method, Solver};
/// The two-lane SIMD type of [`OdeSystem2`] (from the `wide` crate).
pub use wide::f64x2;

use std::ops::ControlFlow;

/// A first-order system `dy/dt = f(t, y)` of fixed dimension.
///
/// The integrator treats the state as a plain slice, so implementors are free to use any
/// linear algebra inside [`rhs`](OdeSystem::rhs).
pub trait OdeSystem {
    /// Number of state components; must equal the dimension the solver was built for.
    fn dim(&self) -> usize;

    /// Writes `dy/dt` at time `t` (s) and state `y` into `dydt` (both of length
    /// [`dim`](OdeSystem::dim)).
    ///
    /// Called 6 times per step by [`DormandPrince45`] and 12 (up to 15 with dense output) times
    /// by [`Dop853`]: it must not allocate.
    ///
    /// # Errors
    ///
    /// Returns a [`RhsError`] when the derivative cannot be formed (for example a singular
    /// mass matrix); the solver aborts and wraps it in [`IntegrateError::Rhs`] with the time.
    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError>;

    /// Writes the Jacobian `∂f/∂y` at time `t` (s) and state `y` into `jac` (row-major,
    /// `dim × dim`: `jac[i*dim + j] = ∂f_i/∂y_j`) and returns `Ok(true)`, or returns
    /// `Ok(false)` without touching `jac` when the system has no Jacobian of its own.
    ///
    /// Only implicit methods ([`Radau5`]) call it, once per Jacobian update; on `Ok(false)`
    /// (the default) they difference [`rhs`](OdeSystem::rhs) instead, at the cost of `dim`
    /// extra right-hand-side calls. They use it only in the matrix of their simplified Newton
    /// iteration, so an approximation changes the convergence speed, not the solution. An
    /// implementation must not allocate.
    ///
    /// # Errors
    ///
    /// As [`rhs`](OdeSystem::rhs).
    fn jacobian_to(&mut self, t: f64, y: &[f64], jac: &mut [f64]) -> Result<bool, RhsError> {
        let _ = (t, y, jac);
        Ok(false)
    }
}

/// Why a right-hand side could not be evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RhsError {
    /// The mass matrix of the equations of motion is singular (zero or negative pivot).
    #[error("mass matrix is singular (pivot {pivot})")]
    SingularMassMatrix {
        /// Index of the failing pivot in the factorisation.
        pivot: usize,
    },
    /// The right-hand side produced NaN or an infinity.
    #[error("right-hand side produced a non-finite value")]
    NonFinite,
}

/// Receives every accepted step of [`DormandPrince45::integrate`] (and its siblings).
///
/// The push model: the integrator calls [`on_step`](StepObserver::on_step) once per accepted
/// step with a view of the step's interpolant, and the observer may ask to stop by returning
/// [`ControlFlow::Break`]. `()` implements it as a no-op.
pub trait StepObserver {
    /// Called after each accepted step with its dense output. When an event stops the
    /// integration inside the step, the view ends at the event time.
    ///
    /// Returning [`ControlFlow::Break`] ends the integration with [`Stop::Observer`] (unless
    /// an event already ends it in this step, which takes precedence).
    fn on_step(&mut self, dense: &DenseStep<'_>) -> ControlFlow<()>;
}

impl StepObserver for () {
    #[inline]
    fn on_step(&mut self, _dense: &DenseStep<'_>) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

/// How an integration ended successfully.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Stop {
    /// The target time was reached; `t` (s) equals the requested end time exactly.
    Reached {
        /// Final time (s).
        t: f64,
    },
    /// Event `index` reached its requested occurrence at time `t` (s); the solver state has
    /// been rewound to that time.
    Event {
        /// Index of the event in the [`EventSet`].
        index: usize,
        /// Located event time (s).
        t: f64,
    },
    /// The [`StepObserver`] asked to stop after the step ending at `t` (s).
    Observer {
        /// End time (s) of the last accepted step.
        t: f64,
    },
}

/// Work counters since the last `reset`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Right-hand-side evaluations, counted as `dopri5.f`/`dop853.f` count them (including
    /// the initial evaluation, the one in the initial-step heuristic and, for [`Dop853`], the
    /// three dense-output stages of each accepted step).
    pub n_rhs: usize,
    /// Attempted steps (accepted plus rejected, including rejections before the first
    /// acceptance).
    pub n_steps: usize,
    /// Accepted steps.
    pub n_accepted: usize,
    /// Rejected steps after the first accepted one (as `dopri5.f` counts them).
    pub n_rejected: usize,
    /// Jacobian evaluations (analytic or by differences); 0 for the explicit pairs.
    pub n_jacobian: usize,
    /// LU decompositions of the iteration matrix, each counting the real and the complex
    /// factorisation of [`Radau5`] as one (as `radau5.f`'s `NDEC`); 0 for the explicit pairs.
    pub n_lu: usize,
}

/// Why an integration failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum IntegrateError {
    /// The step size fell below what the time `t` (s) can resolve (`0.1·|h| ≤ |t|·u` with
    /// unit round-off `u`, as in `dopri5.f`), or below an absolute floor of `1e-300` s.
    #[error("step size underflow at t = {t} (h = {h})")]
    StepSizeUnderflow {
        /// Time (s) at which no step could be completed.
        t: f64,
        /// The step size (s) that was too small.
        h: f64,
    },
    /// More than [`DopriOptions::max_steps`] attempted steps since the last reset.
    #[error("more than {max_steps} steps needed; stopped at t = {t}")]
    MaxSteps {
        /// Time (s) reached.
        t: f64,
        /// The configured limit.
        max_steps: usize,
    },
    /// An accepted step produced a NaN or infinite state (or the initial state is not
    /// finite).
    #[error("state became non-finite at t = {t}")]
    NonFiniteState {
        /// Time (s) of the offending state.
        t: f64,
    },
    /// The right-hand side returned an error at time `t` (s), or a non-finite derivative at
    /// the initial state or (DOP853) at a freshly accepted state. A non-finite derivative at
    /// an intermediate stage is not reported here: it makes the error estimate NaN, the step
    /// is rejected and shrunk, and persistent NaNs end in [`IntegrateError::StepSizeUnderflow`].
    #[error("right-hand side failed at t = {t}")]
    Rhs {
        /// Stage time (s) of the failing evaluation.
        t: f64,
        /// The underlying failure.
        source: RhsError,
    },
    /// The iteration matrix of an implicit method was singular (a zero or non-finite pivot)
    /// five times in a row at time `t` (s), even after halving the step each time.
    #[error("singular iteration matrix at t = {t} (h = {h})")]
    SingularIterationMatrix {
        /// Time (s) at the start of the failing step.
        t: f64,
        /// Last step size (s) tried.
        h: f64,
    },
    /// The Newton iteration of an implicit method kept diverging (or hitting its iteration
    /// limit) until the step size fell below what the time `t` (s) can resolve.
    #[error("Newton iteration failed to converge at t = {t} (h = {h})")]
    NewtonFailure {
        /// Time (s) at the start of the failing step.
        t: f64,
        /// The step size (s) that was too small.
        h: f64,
    },
    /// A slice or system had the wrong dimension.
    #[error("dimension mismatch: expected {expected}, found {found}")]
    DimensionMismatch {
        /// Dimension the solver was built for.
        expected: usize,
        /// Dimension supplied.
        found: usize,
    },
    /// A tolerance or step-control option is out of range or not finite.
    #[error("invalid tolerance or option: {what}")]
    InvalidTolerance {
        /// Which value is wrong, and what was expected.
        what: &'static str,
    },
    /// A time is non-finite, or the requested end time lies behind the current time
    /// (integration runs forward only).
    #[error("invalid time t = {t}")]
    InvalidTime {
        /// The offending time (s).
        t: f64,
    },
}

/// Error tolerances: a component `i` of the local error is measured against
/// `abs_tol_i + rel_tol·max(|y_i(old)|, |y_i(new)|)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance (dimensionless); must be finite and `> 0`.
    pub rel_tol: f64,
    /// Absolute tolerance, in the units of each state component; finite and `≥ 0`.
    pub abs_tol: AbsTol,
}

impl Tolerances {
    /// Scalar relative and absolute tolerances.
    #[must_use]
    pub fn scalar(rel_tol: f64, abs_tol: f64) -> Self {
        Self {
            rel_tol,
            abs_tol: AbsTol::Scalar(abs_tol),
        }
    }

    /// A relative tolerance with one absolute tolerance per state component (angles and
    /// rates have different scales).
    #[must_use]
    pub fn per_component(rel_tol: f64, abs_tol: Vec<f64>) -> Self {
        Self {
            rel_tol,
            abs_tol: AbsTol::PerComponent(abs_tol),
        }
    }
}

/// Absolute tolerance, one value for all components or one per component.
#[derive(Debug, Clone, PartialEq)]
pub enum AbsTol {
    /// The same absolute tolerance for every component.
    Scalar(f64),
    /// One absolute tolerance per component; the length must equal the system dimension.
    PerComponent(Vec<f64>),
}

/// Options of the Dormand–Prince solvers (the `WORK` parameters of `dopri5.f`/`dop853.f`).
///
/// Build with [`DopriOptions::dopri5`] or [`DopriOptions::dop853`] to get Hairer's defaults,
/// then adjust fields. Validation happens in `new()` and `set_tolerances()`.
#[derive(Debug, Clone, PartialEq)]
pub struct DopriOptions {
    /// Error tolerances.
    pub tol: Tolerances,
    /// Initial step size (s); `None` (default) selects it with Hairer's `HINIT` heuristic.
    /// Must be finite and `> 0` when given.
    pub initial_step: Option<f64>,
    /// Largest step size (s); `None` (default) means `|t_end − t0|`, with `t0` the time of the
    /// last `reset` and `t_end` the end time of the current call. Finite and `> 0` when given.
    pub max_step: Option<f64>,
    /// Largest number of attempted steps since the last `reset` (default 100 000, `≥ 1`).
    pub max_steps: usize,
    /// Safety factor applied to the optimal step ratio, in `(0, 1)` (default 0.9).
    pub safety: f64,
    /// Smallest allowed ratio `h_new/h`, in `(0, 1]` (default 0.2 for DOPRI5, 1/3 for DOP853).
    pub fac_min: f64,
    /// Largest allowed ratio `h_new/h`, `≥ 1` (default 10 for DOPRI5, 6 for DOP853).
    pub fac_max: f64,
    /// Exponent of the Lund (PI) stabilisation, in `[0, 0.2]` (default 0.04 for DOPRI5, 0 for
    /// DOP853).
    pub beta: f64,
}

impl DopriOptions {
    /// Hairer's `dopri5.f` defaults with scalar tolerances `rtol` (dimensionless) and `atol`
    /// (state units): safety 0.9, step ratio in `[0.2, 10]`, β = 0.04, automatic initial
    /// step, `max_step = |t_end − t0|`, 100 000 steps.
    #[must_use]
    pub fn dopri5(rtol: f64, atol: f64) -> Self {
        Self {
            tol: Tolerances::scalar(rtol, atol),
            initial_step: None,
            max_step: None,
            max_steps: 100_000,
            safety: 0.9,
            fac_min: 0.2,
            fac_max: 10.0,
            beta: 0.04,
        }
    }

    /// Hairer's `dop853.f` defaults with scalar tolerances `rtol` and `atol`: safety 0.9,
    /// step ratio in `[1/3, 6]`, no PI term (β = 0), automatic initial step,
    /// `max_step = |t_end − t0|`, 100 000 steps.
    #[must_use]
    pub fn dop853(rtol: f64, atol: f64) -> Self {
        Self {
            tol: Tolerances::scalar(rtol, atol),
            initial_step: None,
            max_step: None,
            max_steps: 100_000,
            safety: 0.9,
            fac_min: 1.0 / 3.0,
            fac_max: 6.0,
            beta: 0.0,
        }
    }

    /// The defaults of Hairer's `radau5.f` for [`Radau5`] with scalar tolerances `rtol` and
    /// `atol`: safety 0.9, step ratio in `[0.2, 8]` (β is not used), automatic initial step
    /// (`HINIT`, where `radau5.f` starts with `1e-6`), `max_step = |t_end − t0|`, 100 000
    /// steps.
    #[must_use]
    pub fn radau5(rtol: f64, atol: f64) -> Self {
        Self {
            fac_min: 0.2,
            fac_max: 8.0,
            ..Self::dop853(rtol, atol)
        }
    }
}

impl Default for DopriOptions {
    /// [`DopriOptions::dopri5`] with `rtol = atol = 1e-6`.
    fn default() -> Self {
        Self::dopri5(1e-6, 1e-6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_defaults_match_hairer() {
        let o = DopriOptions::dopri5(1e-7, 1e-8);
        assert_eq!(
            (o.safety, o.fac_min, o.fac_max, o.beta),
            (0.9, 0.2, 10.0, 0.04)
        );
        assert_eq!(o.max_steps, 100_000);
        assert_eq!(o.tol, Tolerances::scalar(1e-7, 1e-8));
        let o = DopriOptions::dop853(1e-7, 1e-8);
        assert_eq!(
            (o.safety, o.fac_min, o.fac_max, o.beta),
            (0.9, 1.0 / 3.0, 6.0, 0.0)
        );
    }

    #[test]
    fn test_error_messages() {
        let e = IntegrateError::Rhs {
            t: 0.5,
            source: RhsError::SingularMassMatrix { pivot: 2 },
        };
        assert_eq!(e.to_string(), "right-hand side failed at t = 0.5");
        let src = std::error::Error::source(&e).expect("source is exposed");
        assert_eq!(src.to_string(), "mass matrix is singular (pivot 2)");
        assert_eq!(
            IntegrateError::StepSizeUnderflow { t: 1.0, h: 1e-17 }.to_string(),
            "step size underflow at t = 1 (h = 0.00000000000000001)"
        );
    }
}
