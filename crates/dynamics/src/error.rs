//! Errors of model loading. Every variant names the place (TOML key path and line) and
//! the cause, so a user can fix the file without guessing.

use crate::model::params::ExprError;

/// A model file that cannot be turned into a [`Model`](crate::Model).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The text is not valid TOML or a key has the wrong type.
    #[error("{}{message}", at(*line))]
    Toml {
        /// 1-based line (0 when unknown).
        line: usize,
        /// The TOML parser's message.
        message: String,
    },
    /// A reference to a body that does not exist.
    #[error("{}`{toml_path}` names unknown body `{name}`", at(*line))]
    UnknownBody {
        /// The unknown name.
        name: String,
        /// Where it was used.
        toml_path: String,
        /// 1-based line.
        line: usize,
    },
    /// Two bodies with the same name.
    #[error("{}body `{name}` is defined twice", at(*line))]
    DuplicateBody {
        /// The name.
        name: String,
        /// 1-based line of the second definition.
        line: usize,
    },
    /// A reference to a named point a body does not have.
    #[error("{}`{toml_path}`: body `{body}` has no point `{point}` (it has: {known})", at(*line))]
    UnknownPoint {
        /// The body.
        body: String,
        /// The point name.
        point: String,
        /// Comma-separated list of the body's points.
        known: String,
        /// Where it was used.
        toml_path: String,
        /// 1-based line.
        line: usize,
    },
    /// A mass or moment of inertia below zero.
    #[error("{}`{toml_path}` = {value} is negative", at(*line))]
    Negative {
        /// The key.
        toml_path: String,
        /// The value.
        value: f64,
        /// 1-based line.
        line: usize,
    },
    /// A numeric field or parameter whose expression fails.
    #[error("{}`{toml_path}`: {source}", at(*line))]
    Expression {
        /// The key.
        toml_path: String,
        /// 1-based line.
        line: usize,
        /// What went wrong.
        source: ExprError,
    },
    /// Parameters that depend on each other in a circle.
    #[error("parameters depend on each other in a cycle: {}", names.join(" -> "))]
    ParameterCycle {
        /// The parameters in the cycle.
        names: Vec<String>,
    },
    /// `--set name=value` for a name the file does not define.
    #[error("cannot set `{name}`: the model has no parameter of that name (it has: {known})")]
    UnknownParameter {
        /// The name.
        name: String,
        /// Comma-separated list of defined parameters.
        known: String,
    },
    /// Parent links that do not lead to the root.
    #[error("bodies {} do not hang from the root `{root}` (a cycle or a missing parent)", bodies.join(", "))]
    NotATree {
        /// Bodies not reachable from the root.
        bodies: Vec<String>,
        /// The root body.
        root: String,
    },
    /// The root body has a parent, or a non-root body has none.
    #[error("{}body `{body}`: {reason}", at(*line))]
    BadParent {
        /// The body.
        body: String,
        /// Why.
        reason: &'static str,
        /// 1-based line.
        line: usize,
    },
    /// The mass matrix is not positive definite at rest: massless bodies carrying nothing,
    /// or an inertial coupling with a negative rotor inertia that cancels a body's own.
    #[error("{}", singular_message(bodies, negative_couplings))]
    SingularMassMatrix {
        /// Bodies whose coordinates have no inertia.
        bodies: Vec<String>,
        /// Inertial couplings with a negative rotor inertia, as `a–b (I_c = value)`.
        negative_couplings: Vec<String>,
    },
    /// Two body/point pairs whose names join to the same quantity name (`y_<body>_<point>`).
    #[error("{}`{name}` names both {first} and {second}: rename one (quantities such as y_{name} would be ambiguous)", at(*line))]
    NameClash {
        /// The joined name `<body>_<point>`.
        name: String,
        /// The first pair.
        first: String,
        /// The second pair.
        second: String,
        /// 1-based line of the second.
        line: usize,
    },
    /// A value that is not allowed for a reason other than its sign.
    #[error("{}`{toml_path}`: {reason}", at(*line))]
    Invalid {
        /// The key.
        toml_path: String,
        /// Why.
        reason: String,
        /// 1-based line.
        line: usize,
    },
}

/// `line N: ` for a known line, nothing for 0 (an error of a model built in code, such as
/// a re-rooted phase, whose caller names the place).
fn at(line: usize) -> String {
    if line == 0 {
        String::new()
    } else {
        format!("line {line}: ")
    }
}

fn singular_message(bodies: &[String], negative: &[String]) -> String {
    if negative.is_empty() {
        format!(
            "the mass matrix is singular: bodies {} carry no mass or inertia (give them mass or inertia, or lock them)",
            bodies.join(", ")
        )
    } else {
        format!(
            "the mass matrix is singular at bodies {}: the negative rotor inertia of the inertial coupling(s) {} cancels their own (an inertial homotopy breaks down for negative I_c)",
            bodies.join(", "),
            negative.join(", ")
        )
    }
}
