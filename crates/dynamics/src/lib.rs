//! placeholder: the crate docs are written once the model and EOM land.
#![deny(missing_docs)]

pub mod eom;
pub mod error;
pub mod impact;
pub mod model;
pub mod ode;
pub mod scalar;

pub use eom::{Energy, Eom, MultibodySystem, PointKinematics, VariationalSystem, Workspace};
pub use error::ModelError;
pub use impact::{plastic_impact, ImpactReport};
pub use model::{Body, Force, Model, Root, Vec2};
pub use scalar::{Dual, Scalar};
