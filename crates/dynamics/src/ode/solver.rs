//! Run-time choice between the two explicit pairs and the implicit Radau IIA method.
//!
//! [`Solver`] is a plain enum over the concrete solvers, so the method can come from a
//! configuration file while every call still dispatches statically inside the step (one
//! `match` per call, no trait objects).

use super::dense::DenseStep;
use super::dop853::Dop853;
use super::dopri5::DormandPrince45;
use super::error::IntegrateError;
use super::events::EventSet;
use super::options::{StepOptions, Tolerances};
use super::radau::Radau5;
use super::system::{OdeSystem, Stats, StepObserver, Stop};

/// Which integration method to use. In configuration files it is written in lower case
/// (`"dopri5"`, `"dop853"`, `"radau5"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// [`DormandPrince45`]: 5(4) pair, 4th-order dense output; the cheaper one at loose
    /// tolerances (above [`DOP853_AT_OR_BELOW`]).
    Dopri5,
    /// [`Dop853`]: 8(5,3) pair, 7th-order dense output; the cheaper one at tight tolerances
    /// (at or below [`DOP853_AT_OR_BELOW`]).
    Dop853,
    /// [`Radau5`]: implicit Radau IIA of order 5 with Jacobian and LU reuse; for stiff
    /// systems (stiff spring couplings), where the explicit pairs' steps are bounded by
    /// stability rather than accuracy.
    Radau5,
}

/// The tolerance at and below which [`Method::for_tolerance`] picks DOP853. On the two-link
/// half-map, DOP853 integrates fewer maps per second than DOPRI5 at 1e-6 (0.95 times as
/// many) and more at 1e-7 (1.09 times), 1e-8 (1.19) and 1e-10 (1.6); the figures are in the
/// project's docs/performance.md.
pub const DOP853_AT_OR_BELOW: f64 = 1e-7;

impl Method {
    /// The explicit method that costs less at integrator tolerance `tol`:
    /// [`Dop853`](Self::Dop853) when `tol` ≤ [`DOP853_AT_OR_BELOW`], else
    /// [`Dopri5`](Self::Dopri5). A search that names no `method` integrates with it.
    #[must_use]
    pub fn for_tolerance(tol: f64) -> Self {
        if tol <= DOP853_AT_OR_BELOW {
            Self::Dop853
        } else {
            Self::Dopri5
        }
    }

    /// The default shared options with scalar tolerances: [`StepOptions::new`], the same for
    /// every method (Hairer's codes share them; what differs between the methods is in their
    /// configurations, [`DopriConfig`](super::DopriConfig) and
    /// [`Radau5Config`](super::Radau5Config), which [`Solver`] leaves at their defaults).
    #[must_use]
    pub fn default_options(self, rtol: f64, atol: f64) -> StepOptions {
        StepOptions::new(rtol, atol)
    }
}

/// One of the solvers, chosen at run time; every method dispatches to the wrapped solver.
// A solver is built once per worker and reused, so the few hundred bytes between the
// variants cost nothing, while boxing would put an indirection in front of every step.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Solver {
    /// A [`DormandPrince45`].
    Dopri5(DormandPrince45),
    /// A [`Dop853`].
    Dop853(Dop853),
    /// A [`Radau5`].
    Radau5(Radau5),
}

macro_rules! dispatch {
    ($self:expr, $s:ident => $body:expr) => {
        match $self {
            Solver::Dopri5($s) => $body,
            Solver::Dop853($s) => $body,
            Solver::Radau5($s) => $body,
        }
    };
}

impl Solver {
    /// A solver of `method` for dimension `dim` with that method's default options (Hairer's
    /// `dopri5.f`/`dop853.f`/`radau5.f` defaults) and the given tolerances.
    ///
    /// # Errors
    ///
    /// [`IntegrateError::InvalidTolerance`] for invalid tolerances.
    pub fn new(method: Method, dim: usize, tol: Tolerances) -> Result<Self, IntegrateError> {
        let opts = StepOptions {
            tol,
            ..StepOptions::new(1.0, 1.0)
        };
        Self::with_options(method, dim, opts)
    }

    /// A solver of `method` for dimension `dim` with explicit shared options and the
    /// method's default configuration.
    ///
    /// # Errors
    ///
    /// [`IntegrateError::InvalidTolerance`] if an option is out of range.
    pub fn with_options(
        method: Method,
        dim: usize,
        opts: StepOptions,
    ) -> Result<Self, IntegrateError> {
        Ok(match method {
            Method::Dopri5 => Solver::Dopri5(DormandPrince45::new(dim, opts)?),
            Method::Dop853 => Solver::Dop853(Dop853::new(dim, opts)?),
            Method::Radau5 => Solver::Radau5(Radau5::new(dim, opts)?),
        })
    }

    /// The wrapped method.
    #[must_use]
    pub fn method(&self) -> Method {
        match self {
            Solver::Dopri5(_) => Method::Dopri5,
            Solver::Dop853(_) => Method::Dop853,
            Solver::Radau5(_) => Method::Radau5,
        }
    }

    /// See [`DormandPrince45::options`].
    #[must_use]
    pub fn options(&self) -> &StepOptions {
        dispatch!(self, s => s.options())
    }

    /// See [`DormandPrince45::set_tolerances`].
    ///
    /// # Errors
    ///
    /// [`IntegrateError::InvalidTolerance`] for invalid tolerances.
    pub fn set_tolerances(&mut self, tol: Tolerances) -> Result<(), IntegrateError> {
        dispatch!(self, s => s.set_tolerances(tol))
    }

    /// See [`DormandPrince45::reset`].
    ///
    /// # Errors
    ///
    /// As [`DormandPrince45::reset`].
    pub fn reset(&mut self, t0: f64, y0: &[f64]) -> Result<(), IntegrateError> {
        dispatch!(self, s => s.reset(t0, y0))
    }

    /// See [`DormandPrince45::step`].
    ///
    /// # Errors
    ///
    /// As [`DormandPrince45::step`].
    pub fn step<S: OdeSystem>(&mut self, sys: &mut S, t_end: f64) -> Result<(), IntegrateError> {
        dispatch!(self, s => s.step(sys, t_end))
    }

    /// See [`DormandPrince45::dense`].
    #[must_use]
    pub fn dense(&self) -> DenseStep<'_> {
        dispatch!(self, s => s.dense())
    }

    /// See [`DormandPrince45::integrate`].
    ///
    /// # Errors
    ///
    /// As [`DormandPrince45::integrate`].
    pub fn integrate<S: OdeSystem, E: EventSet, O: StepObserver>(
        &mut self,
        sys: &mut S,
        events: &mut E,
        t_end: f64,
        obs: &mut O,
    ) -> Result<Stop, IntegrateError> {
        dispatch!(self, s => s.integrate(sys, events, t_end, obs))
    }

    /// See [`DormandPrince45::state`].
    #[must_use]
    pub fn state(&self) -> (f64, &[f64]) {
        dispatch!(self, s => s.state())
    }

    /// See [`DormandPrince45::stats`].
    #[must_use]
    pub fn stats(&self) -> Stats {
        dispatch!(self, s => s.stats())
    }

    /// State dimension.
    #[must_use]
    pub fn dim(&self) -> usize {
        dispatch!(self, s => s.dim())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_solver_new_uses_method_defaults() {
        let s = Solver::new(Method::Dop853, 3, Tolerances::scalar(1e-9, 1e-10)).expect("valid");
        assert_eq!(s.method(), Method::Dop853);
        let Solver::Dop853(d) = &s else {
            panic!("a Dop853")
        };
        assert_eq!(d.config().fac_max, 6.0);
        assert_eq!(s.options().tol, Tolerances::scalar(1e-9, 1e-10));
        let s = Solver::new(Method::Dopri5, 3, Tolerances::scalar(1e-9, 1e-10)).expect("valid");
        let Solver::Dopri5(d) = &s else {
            panic!("a DormandPrince45")
        };
        assert_eq!(d.config().beta, 0.04);
        assert_eq!(s.dim(), 3);
        assert!(Solver::new(Method::Dopri5, 3, Tolerances::scalar(-1.0, 0.0)).is_err());
        let s = Solver::new(Method::Radau5, 3, Tolerances::scalar(1e-6, 1e-8)).expect("valid");
        assert_eq!(s.method(), Method::Radau5);
        let Solver::Radau5(r) = &s else {
            panic!("a Radau5")
        };
        assert_eq!((r.config().fac_min, r.config().fac_max), (0.2, 8.0));
    }
}
