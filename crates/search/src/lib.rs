//! Symmetric Poincaré half-maps of passive planar models and the methods that solve them:
//! parallel grid scans, damped Newton shooting with variational Jacobians, and reports.
//!
//! A [`ModelHalfMap`] is compiled from a [`Model`](gaitfind_dynamics::Model) and a
//! [`SearchSpec`] (the `[search.NAME]` table of a model file); [`search`] runs the whole
//! pipeline. Everything here is independent of files and terminals.
//!
//! ```
//! use gaitfind_dynamics::Model;
//! use gaitfind_search::{default_grid, search, ModelHalfMap, SearchOptions, SearchSpec};
//!
//! let src = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/two_link.toml"))?;
//! let model = Model::from_toml_str(&src)?;
//! # let table: toml::Table = toml::from_str(&src)?;
//! # let spec: SearchSpec = table["search"]["k1"].clone().try_into()?;
//! // `spec` is the file's [search.k1] table, deserialised with serde.
//! let map = ModelHalfMap::new(&model, "k1", &spec)?;
//! let grid = default_grid(&map, Some(&[61, 30]))?;
//! let report = search(&map, Some(&grid), &[], &SearchOptions::default(), &|_| {})?;
//! assert!(report.solutions.iter().any(|g| (g.x[0] - 1.5505189108).abs() < 1e-8));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

pub mod bifurcation;
pub mod bracket;
pub mod clusters;
pub mod continuation;
pub mod error;
pub mod floquet;
pub mod halfmap;
pub mod newton;
pub mod quantity;
pub mod refine;
pub mod report;
pub mod scan;
pub mod spec;
pub mod starts_from;
pub mod steps;
pub mod timing;
#[cfg(test)]
mod toy;
pub mod trajectory;

pub use bifurcation::{Bifurcation, BifurcationKind};
pub use bracket::{bracket_roots, BracketCell, BracketReport, CellOutcome};
pub use continuation::{
    Branch, BranchMap, BranchPoint, Continuation, ContinuationStop, MapAt, Stepping,
};
pub use error::SearchError;
pub use floquet::{Floquet, Multiplier, Stability};
pub use halfmap::{
    tolerance_problem, Crossing, HalfMap, HalfMapWorkspace, ImpactCheck, ModelHalfMap,
    PhaseObserver, PointFailure, SectionEvent, FOUR_LANES_BY_DEFAULT, MIN_TOLERANCE,
};
pub use newton::{
    Border, CorrectorError, CorrectorReport, KnownRoots, Linearisation, Newton, NewtonReport,
    NewtonStatus, MAX_STEP_DEFAULT,
};
pub use report::{
    cell_starts, default_grid, distinct_solves, finish_search, gait_report, search, search_with,
    solve_cells, solve_more_starts, solve_starts, GaitReport, SearchOptions, SearchReport,
    SourceReport, StartsFromReport, StepMapReport, Touchdown, Travel, REST_RATE, STABILITY_TOL,
    TIGHTEST_TOLERANCE,
};
pub use scan::{
    Axis, GridScan, Par, Progress, RefineLevel, Refinement, ScanPoint, ScanReport, SeedCell,
    ZeroPoint,
};
pub use spec::{
    DirectionSpec, GridKind, GridSpec, ImpactSpec, PhaseRootKind, PhaseRootSpec, PhaseSpec,
    SearchSpec, SectionSpec, StartSpec, StartsFromSpec, StepsSpec, UnknownSpec,
};
pub use starts_from::{starts_from, StartSource};
pub use steps::{
    CycleJacobian, CycleOrbit, Growth, Relabelling, StepReport, StepsError, Walk, WalkObserver,
    WalkOptions, WalkReport, WalkStop,
};
pub use timing::{CountingMap, SearchTimings};
