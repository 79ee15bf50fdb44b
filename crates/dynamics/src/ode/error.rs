//! The errors of the integrators: [`RhsError`] from a system's right-hand side, and
//! [`IntegrateError`] from a solver, which wraps the former with its time.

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
    /// More than [`StepOptions::max_steps`](crate::ode::StepOptions::max_steps) attempted steps since the last reset.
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

#[cfg(test)]
mod tests {
    use super::*;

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
