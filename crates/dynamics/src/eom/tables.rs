//! [`Eom`] itself: the tables precomputed from a model's tree (subtree moments `h`, the
//! constant diagonal, the coupled pairs and the chains to the root), and the scratch memory
//! of an evaluation ([`Workspace`], [`Scratch`]).

use crate::model::{Force, Model, Root, Vec2};
use crate::scalar::Scalar;

/// The precomputed equations of motion of one model (immutable, shareable across
/// threads).
#[derive(Debug, Clone)]
pub struct Eom {
    pub(super) n: usize,
    pub(super) nb: usize,
    pub(super) base: usize,
    pub(super) root_at: Vec2,
    /// Gravity's component normal to the ground, `g cos γ` (exactly `g` on level ground).
    pub(super) g: f64,
    /// Gravity's component along the ground (downhill, +x), `g sin γ` (zero on level ground,
    /// and then every term it would add is skipped, so level-ground results are those of
    /// the level-ground code bit for bit).
    pub(super) gs: f64,
    pub(super) m_tot: f64,
    pub(super) h: Vec<Vec2>,
    pub(super) diag: Vec<f64>,
    /// The coupled pairs `(cj, ck, a_jk)`: coordinates of bodies j and k with j a strict
    /// ancestor of k, and the joint on body j of the child that leads toward k, in
    /// row-major order of `(cj, ck)`.
    pub(super) pairs: Vec<(usize, usize, Vec2)>,
    /// The same tables held inline for models with at most [`SMALL`] coordinates.
    pub(super) small: SmallTables,
    pub(super) forces: Vec<Force>,
    /// For each body: the chain (ancestor, vector on ancestor) from the root down to its
    /// proximal joint.
    pub(super) chains: Vec<Vec<(usize, Vec2)>>,
    pub(super) body_names: Vec<String>,
    /// Coordinates held fixed (a wheel resting on two feet): their accelerations are zero
    /// and their rows drop out of the solve.
    pub(super) locked: Vec<usize>,
}

/// `h`, the diagonal and the pairs of [`Eom`] in fixed-size arrays inside the struct, for
/// models with at most [`SMALL`] coordinates. Read through a pointer to `Vec` storage, every
/// access is a dependent load and a bounds check that the optimizer cannot drop; here the
/// lengths are compile-time constants, and the pair table is dense by coordinate so that
/// the assembly loops over constant index ranges and never stores at a computed address.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct SmallTables {
    /// `h` per body.
    pub(super) h: [Vec2; SMALL],
    /// The constant diagonal per body.
    pub(super) diag: [f64; SMALL],
    /// `pair[cj][ck]`: `a_jk` where `(cj, ck)` is a coupled pair, zero otherwise.
    pub(super) pair: [[Vec2; SMALL]; SMALL],
    /// Bit `cj·SMALL + ck` is set for every coupled pair.
    pub(super) mask: u32,
}

/// Scratch memory of one evaluation: allocate once per thread, reuse for every call.
#[derive(Debug, Clone)]
pub struct Workspace<S> {
    pub(super) m: Vec<S>,
    pub(super) b: Vec<S>,
    pub(super) hw: Vec<[S; 2]>,
    pub(super) sc: Vec<(S, S)>,
}

impl<S: Scalar> Workspace<S> {
    pub(super) fn new(n: usize) -> Self {
        Self {
            m: vec![S::cst(0.0); n * n],
            b: vec![S::cst(0.0); n],
            hw: vec![[S::cst(0.0); 2]; n],
            sc: vec![(S::cst(0.0), S::cst(1.0)); n],
        }
    }

    pub(super) fn scratch(&mut self) -> Scratch<'_, S> {
        Scratch {
            m: &mut self.m,
            b: &mut self.b,
            hw: &mut self.hw,
            sc: &mut self.sc,
        }
    }
}

/// The buffers of one evaluation, borrowed from a [`Workspace`] or from stack arrays of a
/// size known at compile time (see [`SMALL`]).
pub(super) struct Scratch<'a, S> {
    /// Mass matrix, row-major n×n.
    pub(super) m: &'a mut [S],
    /// Right-hand side, then the accelerations.
    pub(super) b: &'a mut [S],
    /// `R(θ_j) h_j` per body, at the index of the body's coordinate.
    pub(super) hw: &'a mut [[S; 2]],
    /// `(sin θ_j, cos θ_j)` per body, at the index of the body's coordinate.
    pub(super) sc: &'a mut [(S, S)],
}

/// Models with at most this many coordinates are evaluated on stack arrays whose size is a
/// compile-time constant: the assembly and the LDLᵀ loops then unroll, the bounds checks
/// and the zeroing fold away, and the copies stay in registers instead of becoming `memcpy`
/// calls (which LLVM substitutes for element loops of unknown length). With the memory
/// traffic gone, a two-link RHS is its two `sin_cos` calls plus a few dozen flops.
///
/// For that to work every access to these buffers must have an index that is constant
/// after unrolling: the assembly loops over coordinates (skipping the floating root's two
/// with a branch, not a shifted range), and the few writes at indices read from the model
/// (forces, locked coordinates) go through [`update_at`](super::assembly::update_at).
pub(super) const SMALL: usize = 5;

// `SmallTables::mask` holds a bit per (coordinate, coordinate) pair.
const _: () = assert!(SMALL * SMALL <= u32::BITS as usize);

impl Eom {
    /// Precomputes the equations of motion of `model`.
    pub fn new(model: &Model) -> Self {
        let nb = model.bodies.len();
        let base = model.base_dofs();
        let mut m_sub: Vec<f64> = model.bodies.iter().map(|b| b.mass).collect();
        // Accumulate subtree masses: process bodies deepest first.
        let depth = |mut i: usize| {
            let mut d = 0;
            while let Some(p) = model.bodies[i].parent {
                i = p;
                d += 1;
            }
            d
        };
        let mut order: Vec<usize> = (0..nb).collect();
        order.sort_by_key(|&i| std::cmp::Reverse(depth(i)));
        for &i in &order {
            if let Some(p) = model.bodies[i].parent {
                m_sub[p] += m_sub[i];
            }
        }
        let mut h = vec![[0.0; 2]; nb];
        let mut diag = vec![0.0; nb];
        for (j, b) in model.bodies.iter().enumerate() {
            h[j] = [b.mass * b.com[0], b.mass * b.com[1]];
            diag[j] = b.inertia + b.mass * (b.com[0] * b.com[0] + b.com[1] * b.com[1]);
        }
        for (c, b) in model.bodies.iter().enumerate() {
            if let Some(p) = b.parent {
                h[p][0] += m_sub[c] * b.joint[0];
                h[p][1] += m_sub[c] * b.joint[1];
                diag[p] += m_sub[c] * (b.joint[0] * b.joint[0] + b.joint[1] * b.joint[1]);
            }
        }
        let n = nb + base;
        let mut pairs = Vec::new();
        let mut chains = vec![Vec::new(); nb];
        for k in 0..nb {
            let mut child = k;
            let mut chain = Vec::new();
            while let Some(p) = model.bodies[child].parent {
                let a = model.bodies[child].joint;
                pairs.push((base + p, base + k, a));
                chain.push((p, a));
                child = p;
            }
            chain.reverse();
            chains[k] = chain;
        }
        pairs.sort_by_key(|&(cj, ck, _)| (cj, ck));
        let mut small = SmallTables::default();
        if n <= SMALL {
            small.h[..nb].copy_from_slice(&h);
            small.diag[..nb].copy_from_slice(&diag);
            for &(cj, ck, a) in &pairs {
                small.pair[cj][ck] = a;
                small.mask |= 1 << (cj * SMALL + ck);
            }
        }
        let root_at = match model.root {
            Root::Pinned { at } => at,
            Root::Floating => [0.0, 0.0],
        };
        let (sin_slope, cos_slope) = libm::sincos(model.slope);
        Self {
            n,
            nb,
            base,
            root_at,
            g: model.gravity * cos_slope,
            gs: model.gravity * sin_slope,
            m_tot: model.total_mass(),
            h,
            diag,
            pairs,
            small,
            forces: model.forces.clone(),
            chains,
            body_names: model.bodies.iter().map(|b| b.name.clone()).collect(),
            locked: Vec::new(),
        }
    }

    /// The same equations with the angles of `bodies` locked: their accelerations are zero
    /// (their rates must then be zero too), the others move as the constrained system does.
    /// With every locked rate zero, the velocity terms of the locked coordinates vanish, so
    /// dropping their rows and columns from `M q̈ = f` is exact.
    pub fn with_locked(&self, bodies: &[usize]) -> Self {
        let mut e = self.clone();
        e.locked = bodies.iter().map(|b| self.base + b).collect();
        e
    }

    /// The locked coordinates.
    pub fn locked(&self) -> &[usize] {
        &self.locked
    }

    /// Number of generalized coordinates.
    pub fn n_coords(&self) -> usize {
        self.n
    }

    /// A workspace for evaluations in scalar type `S`.
    pub fn workspace<S: Scalar>(&self) -> Workspace<S> {
        Workspace::new(self.n)
    }

    /// Names of the bodies, in coordinate order.
    pub fn body_names(&self) -> &[String] {
        &self.body_names
    }
}
