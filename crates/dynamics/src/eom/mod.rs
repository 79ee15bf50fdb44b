//! Equations of motion of a planar tree, generated from the [`Model`](crate::Model) alone.
//!
//! With absolute body angles θ_j, every body's velocity depends only on the angles along
//! its path to the root, and the mass matrix has the closed form
//!
//! ```text
//! M_jj = I_j + m_j |c_j|² + Σ_{children c of j} m_sub(c) |a_c|²            (constant)
//! M_jk = (R(θ_j) a_jk) · (R(θ_k) h_k)        j a strict ancestor of k
//! M_jk = 0                                  otherwise (disjoint subtrees)
//! h_k  = m_k c_k + Σ_{children c of k} m_sub(c) a_c                         (body frame)
//! ```
//!
//! where `a_jk` is the joint on body j of the child that leads toward k, `c_j` the
//! centre of mass, `m_sub` a subtree's mass, and `R(θ)[s, p] = (s sinθ + p cosθ,
//! −s cosθ + p sinθ)` (axis down at θ = 0). Lagrange's equations then read
//!
//! ```text
//! Σ_k M_jk θ̈_k = Q_j − Σ_k C_jk θ̇_k²,   C_jk = −(R a_jk) × (R h_k),  C_kj = −C_jk,
//! Q_j = −g (R(θ_j) h_j)_x + spring and damper torques
//! ```
//!
//! and a floating root adds the rows of the root point (`m_tot ẍ₀ + …`). Precomputing
//! `a_jk`, `h_k` and the diagonal once makes an evaluation O(n·depth) with no heap
//! traffic; the linear solve is an LDLᵀ factorisation (the matrices are at most a dozen
//! coordinates, where a hand-written factorisation beats a general library and works on
//! [`Dual`](crate::Dual) numbers too).
//!
//! Everything is generic over [`Scalar`](crate::Scalar), so the same code yields exact
//! directional derivatives for the variational equations ([`VariationalSystem`]) and point
//! jerks.
//!
//! ## Reference
//! Featherstone, *Rigid Body Dynamics Algorithms*, Springer 2008, ch. 6 (composite
//! bodies); Greenwood, *Principles of Dynamics*, ch. 6 (Lagrange's equations).
//!
//! ## Files
//! `tables` holds [`Eom`] and the tables it precomputes, `assembly` fills `M` and `f` from
//! them, `solve` turns those into `q̈` (the LDLᵀ factorisation), `kinematics` evaluates
//! points, energies and the pin force, `reach` bounds where a pinned tree's energy lets
//! it go, and `systems` wraps everything as ODEs.

mod assembly;
mod kinematics;
mod reach;
mod solve;
mod systems;
mod tables;

pub use kinematics::{Energy, PointKinematics};
pub use reach::REACH_MARGIN;
pub use systems::{MultibodySystem, VariationalSystem, MAX_TANGENTS};
pub use tables::{Eom, Workspace};
