//! placeholder: the crate docs are written once the model and EOM land.
#![deny(missing_docs)]

pub mod ode;
