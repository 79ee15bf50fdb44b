//! Errors of search setup. A failing grid point or a non-converged Newton solve is not an
//! error: those are data ([`PointFailure`](crate::PointFailure),
//! [`NewtonStatus`](crate::NewtonStatus)).

/// A search description that cannot be run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SearchError {
    /// An expression that does not compile.
    #[error("{place}: `{text}`: {reason}")]
    Expression {
        /// Where (`search.k1.conditions[1]`).
        place: String,
        /// The expression.
        text: String,
        /// Why.
        reason: String,
    },
    /// More conditions than unknowns: no solutions are expected.
    #[error("search `{search}` is over-determined: {conditions} conditions for {unknowns} unknowns; remove conditions or add unknowns")]
    OverDetermined {
        /// The search.
        search: String,
        /// Number of unknowns.
        unknowns: usize,
        /// Number of conditions.
        conditions: usize,
    },
    /// A setting with an invalid value.
    #[error("{place}: {reason}")]
    Invalid {
        /// Where.
        place: String,
        /// Why.
        reason: String,
    },
    /// A name with two meanings in a search's expressions.
    #[error("{place}: `{name}` is both {first} and {second}; rename one")]
    NameClash {
        /// Where (`search.k1`).
        place: String,
        /// The name.
        name: String,
        /// One meaning.
        first: String,
        /// The other.
        second: String,
    },
    /// A vector of the wrong length passed to the API.
    #[error("dimension mismatch: expected {expected}, found {found}")]
    DimensionMismatch {
        /// Expected length.
        expected: usize,
        /// Found length.
        found: usize,
    },
    /// A parameter value the model file does not accept (a mass that turns negative, a
    /// singular mass matrix, …), met when the model is rebuilt at that value
    /// ([`ModelHalfMap::at_parameter`](crate::ModelHalfMap::at_parameter)).
    #[error("{parameter} = {value}: {error}")]
    Parameter {
        /// The parameter's name.
        parameter: String,
        /// The value that was set.
        value: f64,
        /// Why the model refused it.
        error: Box<gaitfind_dynamics::ModelError>,
    },
    /// The integrator rejected its configuration.
    #[error("integrator setup: {0}")]
    Integrator(#[from] gaitfind_dynamics::ode::IntegrateError),
}
