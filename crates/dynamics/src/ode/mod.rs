//! Runge–Kutta integration (explicit and implicit) with step-size control, dense output and
//! event location.
//!
//! This module is the time stepper under every half-map: the equations of motion are handed
//! in as an [`OdeSystem`] (state as plain slices, so the integrator knows nothing about bodies
//! or linear algebra), section conditions as an [`EventSet`], and the search layer reads the
//! trajectory back through [`DenseStep`] views and [`StepObserver`] callbacks.
//!
//! Two embedded pairs of Dormand and Prince are provided, both owning all their work vectors
//! (no heap allocation per step):
//!
//! - [`DormandPrince45`]: the 5(4) pair with Shampine's 4th-order dense output, with step
//!   control that reproduces Hairer's `dopri5.f` step for step;
//! - [`Dop853`]: the 8(5,3) pair with the 7th-order dense output, step control as in
//!   Hairer's `dop853.f`.
//!
//! For stiff systems there is the implicit [`Radau5`] (Radau IIA of order 5, after Hairer's
//! `radau5.f`), which shares the state, the drivers and the dense-output view with the
//! pairs, so events and observers work the same way.
//!
//! [`Solver`] wraps any of them behind one type when the method is chosen at run time, and
//! [`DormandPrince45x2`] and [`DormandPrince853x2`] integrate two trajectories of one system
//! side by side in the two lanes of SIMD registers (an [`OdeSystem2`]), each with the bits
//! it would get alone, for grid scans; [`DormandPrince45x4`] and [`DormandPrince853x4`]
//! integrate four (an [`OdeSystem4`]).
//!
//! The driver [`DormandPrince45::integrate`] advances until a target time, an event or an
//! observer's request, and reports which as a [`Stop`]. Events are located on the dense output
//! of each accepted step, without extra right-hand-side calls, by [`find_root`].
//!
//! ```
//! use gaitfind_dynamics::ode::{DormandPrince45, OdeSystem, RhsError, StepOptions, Stop};
//!
//! /// Harmonic oscillator y'' = -y as a first-order system.
//! struct Oscillator;
//! impl OdeSystem for Oscillator {
//!     fn dim(&self) -> usize { 2 }
//!     fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
//!         dydt[0] = y[1];
//!         dydt[1] = -y[0];
//!         Ok(())
//!     }
//! }
//!
//! let mut solver = DormandPrince45::new(2, StepOptions::new(1e-10, 1e-10))?;
//! solver.reset(0.0, &[1.0, 0.0])?;
//! let stop = solver.integrate(&mut Oscillator, &mut (), std::f64::consts::PI, &mut ())?;
//! assert_eq!(stop, Stop::Reached { t: std::f64::consts::PI });
//! let (_, y) = solver.state();
//! assert!((y[0] + 1.0).abs() < 1e-8);
//! # Ok::<(), gaitfind_dynamics::ode::IntegrateError>(())
//! ```
//!
//! ## Reference
//!
//! - E. Hairer, S. P. Nørsett, G. Wanner, *Solving Ordinary Differential Equations I: Nonstiff
//!   Problems*, 2nd ed., Springer 1993: sec. II.4 (step-size control, initial step), II.5
//!   (the Dormand–Prince pairs `DOPRI5` and `DOP853`), II.6 (dense output).
//! - E. Hairer, G. Wanner, Fortran codes `dopri5.f` and `dop853.f` (version of 2004), whose
//!   step control, initial step heuristic (`HINIT`) and dense output (`CONTD5`, `CONTD8`) are
//!   followed here.
//! - J. R. Dormand, P. J. Prince, "A family of embedded Runge–Kutta formulae", J. Comp. Appl.
//!   Math. 6 (1980); P. J. Prince, J. R. Dormand, "High order embedded Runge–Kutta formulae",
//!   J. Comp. Appl. Math. 7 (1981); L. F. Shampine, "Some practical Runge–Kutta formulas",
//!   Math. Comp. 46 (1986).

mod control;
mod dense;
mod dop853;
mod dop853x2;
mod dopri5;
mod error;
mod events;
mod expln;
mod isa;
mod lanes;
mod options;
mod pair;
mod radau;
mod root;
mod solver;
mod system;

pub use dense::{DenseStep, InterpolationError};
pub use dop853::Dop853;
pub use dop853x2::{DormandPrince853x2, DormandPrince853x4, DormandPrince853x4A};
pub use dopri5::DormandPrince45;
pub use error::{IntegrateError, RhsError};
pub use events::{Direction, EventSet, EventSpec};
pub use isa::{avx2_lanes, NO_AVX2_VAR};
pub use lanes::{F64x2, F64x4, F64x4A};
pub use options::{AbsTol, DopriConfig, Radau5Config, StepOptions, Tolerances};
pub use pair::{
    DormandPrince45x2, DormandPrince45x4, DormandPrince45x4A, Lane, OdeSystem2, OdeSystem4,
    OdeSystem4A,
};
pub use radau::Radau5;
pub use root::find_root;
pub use solver::{Method, Solver, DOP853_AT_OR_BELOW};
pub use system::{OdeSystem, Stats, StepObserver, Stop};
