//! Planar multibody trees and their motion: the physics layer of gaitfind.
//!
//! - [`Model`] — a tree of rigid bodies read from TOML ([`Model::from_toml_str`]): masses,
//!   inertias, named points, a pinned or floating root, springs, dampers and inertial
//!   couplings, with every number an expression of named parameters.
//! - [`Eom`] — the equations of motion generated from the tree, `M(q) q̈ = f(q, q̇)`, for
//!   any scalar type ([`Scalar`]: `f64` or the forward-mode [`Dual`]), plus energies, the pin
//!   force and point kinematics. [`MultibodySystem`] and [`VariationalSystem`] wrap them as
//!   ODEs.
//! - [`ode`] — Dormand–Prince 5(4) and 8(5,3) with dense output and event location.
//! - [`plastic_impact`] — the impact map of a new contact that sticks.
//!
//! Nothing here knows about Poincaré maps, files or terminals.
//!
//! ```
//! use std::sync::Arc;
//! use gaitfind_dynamics::ode::{Method, Solver, Stop, Tolerances};
//! use gaitfind_dynamics::{Eom, Model, MultibodySystem};
//!
//! let model = Model::from_toml_str(r#"
//!     name = "pendulum"
//!     [root]
//!     body = "rod"
//!     kind = "pinned"
//!     [[body]]
//!     name = "rod"
//!     mass = 1
//!     inertia = "1/12"
//!     com = 0.5
//! "#)?;
//! let eom = Arc::new(Eom::new(&model));
//! let mut sys = MultibodySystem::new(eom.clone());
//! let mut solver = Solver::new(Method::Dopri5, 2, Tolerances::scalar(1e-10, 1e-10))?;
//! solver.reset(0.0, &[0.5, 0.0])?;
//! let stop = solver.integrate(&mut sys, &mut (), 1.0, &mut ())?;
//! assert!(matches!(stop, Stop::Reached { .. }));
//! let (_, y) = solver.state();
//! let e0 = eom.energy(&[0.5], &[0.0], &mut eom.workspace()).total();
//! let e1 = eom.energy(&y[..1], &y[1..], &mut eom.workspace()).total();
//! assert!((e1 - e0).abs() < 1e-9);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

pub mod eom;
pub mod error;
pub mod impact;
pub mod model;
pub mod ode;
pub mod scalar;
mod trig;

pub use eom::{
    Energy, Eom, MultibodySystem, PointKinematics, VariationalSystem, Workspace, MAX_TANGENTS,
    REACH_MARGIN,
};
pub use error::ModelError;
pub use impact::{
    plastic_impact, plastic_impact_derivatives, plastic_impact_jacobian, ImpactDerivatives,
    ImpactReport,
};
pub use model::{Body, Force, Model, Root, Vec2, MAX_BODIES};
pub use scalar::{Dual, DualK, Scalar};
