//! What a caller hands the solvers and gets back: the problem trait [`OdeSystem`], the
//! per-step callback [`StepObserver`], how an integration ended ([`Stop`]) and the work
//! counters ([`Stats`]).

use std::ops::ControlFlow;

use super::dense::DenseStep;
use super::error::RhsError;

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
    /// Called 6 times per step by [`DormandPrince45`](crate::ode::DormandPrince45) and 12 (up to 15 with dense output) times
    /// by [`Dop853`](crate::ode::Dop853): it must not allocate.
    ///
    /// # Errors
    ///
    /// Returns a [`RhsError`] when the derivative cannot be formed (for example a singular
    /// mass matrix); the solver aborts and wraps it in [`IntegrateError::Rhs`](crate::ode::IntegrateError::Rhs) with the time.
    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError>;

    /// Writes the Jacobian `∂f/∂y` at time `t` (s) and state `y` into `jac` (row-major,
    /// `dim × dim`: `jac[i*dim + j] = ∂f_i/∂y_j`) and returns `Ok(true)`, or returns
    /// `Ok(false)` without touching `jac` when the system has no Jacobian of its own.
    ///
    /// Only implicit methods ([`Radau5`](crate::ode::Radau5)) call it, once per Jacobian update; on `Ok(false)`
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

/// Receives every accepted step of [`DormandPrince45::integrate`](crate::ode::DormandPrince45::integrate) (and its siblings).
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
        /// Index of the event in the [`EventSet`](crate::ode::EventSet).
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
    /// the initial evaluation, the one in the initial-step heuristic and, for [`Dop853`](crate::ode::Dop853), the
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
    /// factorisation of [`Radau5`](crate::ode::Radau5) as one (as `radau5.f`'s `NDEC`); 0 for the explicit pairs.
    pub n_lu: usize,
}
