//! Symmetric Poincaré half-maps of passive planar models and the methods that solve them:
//! parallel grid scans, damped Newton shooting with variational Jacobians, and reports.
//!
//! A [`ModelHalfMap`] is compiled from a [`Model`](gaitfind_dynamics::Model) and a
//! [`SearchSpec`] (the `[search.NAME]` table of a model file); [`search`] runs the whole
//! pipeline. Everything here is independent of files and terminals.
//!
//! ```no_run
//! use gaitfind_dynamics::Model;
//! use gaitfind_search::{default_grid, search, ModelHalfMap, SearchOptions, SearchSpec};
//! # fn spec() -> SearchSpec { unimplemented!() }
//! let model = Model::from_toml_str(&std::fs::read_to_string("models/two_link.toml")?)?;
//! let map = ModelHalfMap::new(&model, "k1", &spec())?;
//! let grid = default_grid(&map, None)?;
//! let report = search(&map, Some(&grid), &[], &SearchOptions::default(), &|_| {})?;
//! for gait in &report.solutions {
//!     println!("{:?} half period {} s", gait.x, gait.half_period);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

pub mod error;
pub mod halfmap;
pub mod newton;
pub mod quantity;
pub mod report;
pub mod scan;
pub mod spec;

pub use error::SearchError;
pub use halfmap::{Crossing, HalfMap, HalfMapWorkspace, ModelHalfMap, PointFailure, SectionEvent};
pub use newton::{Newton, NewtonReport, NewtonStatus};
pub use report::{
    default_grid, gait_report, search, GaitReport, SearchOptions, SearchReport, Touchdown, Travel,
};
pub use scan::{Axis, GridScan, Par, Progress, ScanPoint, ScanReport, ZeroPoint};
pub use spec::{
    DirectionSpec, GridKind, GridSpec, PhaseRootKind, PhaseRootSpec, PhaseSpec, SearchSpec,
    SectionSpec, StartSpec, StepsSpec, UnknownSpec,
};
