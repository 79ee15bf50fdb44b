//! Symmetric half-maps: from a symmetric start state (a function of the unknowns) through
//! the model's motion to the section event, where the conditions are evaluated.
//!
//! [`HalfMap`] is the problem the scans, Newton and continuation solve; [`ModelHalfMap`]
//! is one compiled from a model and its `[search.NAME]` table. The files follow the seams
//! of a map's life:
//!
//! - `problem`: the trait, [`Crossing`], [`PointFailure`] and the tolerances accepted;
//! - `model`: the compiled map, its variants and what it describes;
//! - `compile`: [`ModelHalfMap::new`], one function per section of the table;
//! - `event`: the section and exit events ([`SectionEvent`]);
//! - `workspace`: the scratch of one thread ([`HalfMapWorkspace`]);
//! - `phases`: running through the phases and the transfer between them
//!   ([`PhaseObserver`]);
//! - `jacobian`: the variational Jacobian;
//! - `pair`: two points integrated side by side through every phase
//!   ([`HalfMap::eval2`]);
//! - `eval`: [`ModelHalfMap`] as a [`HalfMap`];
//! - `stepmap`: a step map's impact at the section, its return values, their Jacobian,
//!   the impact check and the multipliers;
//! - `tangent_tests` (tests only): the Jacobian with grouped tangents against single ones.

mod compile;
mod eval;
mod event;
mod jacobian;
mod model;
mod pair;
mod phases;
mod problem;
mod stepmap;
#[cfg(test)]
mod tangent_tests;
mod workspace;

pub use event::SectionEvent;
pub use model::{ModelHalfMap, FOUR_LANES_BY_DEFAULT};
pub use phases::PhaseObserver;
pub use problem::{tolerance_problem, Crossing, HalfMap, PointFailure, MIN_TOLERANCE};
pub use stepmap::ImpactCheck;
pub use workspace::HalfMapWorkspace;
