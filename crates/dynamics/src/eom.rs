//! Equations of motion of a planar tree, generated from the [`Model`] alone.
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
//! [`Dual`] numbers too).
//!
//! Everything is generic over [`Scalar`], so the same code yields exact directional
//! derivatives for the variational equations ([`VariationalSystem`]) and point jerks.
//!
//! ## Reference
//! Featherstone, *Rigid Body Dynamics Algorithms*, Springer 2008, ch. 6 (composite
//! bodies); Greenwood, *Principles of Dynamics*, ch. 6 (Lagrange's equations).

use std::sync::Arc;

use crate::model::{Force, Model, Root, Vec2};
use crate::ode::{F64x2, OdeSystem, OdeSystem2, RhsError};
use crate::scalar::{Dual, Scalar};
use crate::ModelError;

/// The precomputed equations of motion of one model (immutable, shareable across
/// threads).
#[derive(Debug, Clone)]
pub struct Eom {
    n: usize,
    nb: usize,
    base: usize,
    root_at: Vec2,
    g: f64,
    m_tot: f64,
    h: Vec<Vec2>,
    diag: Vec<f64>,
    /// The coupled pairs `(cj, ck, a_jk)`: coordinates of bodies j and k with j a strict
    /// ancestor of k, and the joint on body j of the child that leads toward k, in
    /// row-major order of `(cj, ck)`.
    pairs: Vec<(usize, usize, Vec2)>,
    /// The same tables held inline for models with at most [`SMALL`] coordinates.
    small: SmallTables,
    forces: Vec<Force>,
    /// For each body: the chain (ancestor, vector on ancestor) from the root down to its
    /// proximal joint.
    chains: Vec<Vec<(usize, Vec2)>>,
    body_names: Vec<String>,
    /// Coordinates held fixed (a wheel resting on two feet): their accelerations are zero
    /// and their rows drop out of the solve.
    locked: Vec<usize>,
}

/// `h`, the diagonal and the pairs of [`Eom`] in fixed-size arrays inside the struct, for
/// models with at most [`SMALL`] coordinates. Read through a pointer to `Vec` storage, every
/// access is a dependent load and a bounds check that the optimizer cannot drop; here the
/// lengths are compile-time constants, and the pair table is dense by coordinate so that
/// the assembly loops over constant index ranges and never stores at a computed address.
#[derive(Debug, Clone, Copy, Default)]
struct SmallTables {
    /// `h` per body.
    h: [Vec2; SMALL],
    /// The constant diagonal per body.
    diag: [f64; SMALL],
    /// `pair[cj][ck]`: `a_jk` where `(cj, ck)` is a coupled pair, zero otherwise.
    pair: [[Vec2; SMALL]; SMALL],
    /// Bit `cj·SMALL + ck` is set for every coupled pair.
    mask: u32,
}

/// Scratch memory of one evaluation: allocate once per thread, reuse for every call.
#[derive(Debug, Clone)]
pub struct Workspace<S> {
    m: Vec<S>,
    b: Vec<S>,
    hw: Vec<[S; 2]>,
    sc: Vec<(S, S)>,
}

impl<S: Scalar> Workspace<S> {
    fn new(n: usize) -> Self {
        Self {
            m: vec![S::cst(0.0); n * n],
            b: vec![S::cst(0.0); n],
            hw: vec![[S::cst(0.0); 2]; n],
            sc: vec![(S::cst(0.0), S::cst(1.0)); n],
        }
    }

    fn scratch(&mut self) -> Scratch<'_, S> {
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
struct Scratch<'a, S> {
    /// Mass matrix, row-major n×n.
    m: &'a mut [S],
    /// Right-hand side, then the accelerations.
    b: &'a mut [S],
    /// `R(θ_j) h_j` per body, at the index of the body's coordinate.
    hw: &'a mut [[S; 2]],
    /// `(sin θ_j, cos θ_j)` per body, at the index of the body's coordinate.
    sc: &'a mut [(S, S)],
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
/// (forces, locked coordinates) go through [`update_at`].
const SMALL: usize = 4;

/// Position, velocity, acceleration and jerk of a point (world frame, SI units).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PointKinematics {
    /// Position (m).
    pub pos: Vec2,
    /// Velocity (m/s).
    pub vel: Vec2,
    /// Acceleration (m/s²); zero unless accelerations were supplied.
    pub acc: Vec2,
    /// Jerk (m/s³); zero unless third derivatives were supplied.
    pub jerk: Vec2,
}

/// Kinetic, gravitational and spring energy (J).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Energy {
    /// Kinetic energy, including inertial couplings (J).
    pub kinetic: f64,
    /// Gravitational potential energy, zero at y = 0 (J).
    pub gravity: f64,
    /// Spring potential energy (J).
    pub spring: f64,
}

impl Energy {
    /// Total mechanical energy (J).
    pub fn total(&self) -> f64 {
        self.kinetic + self.gravity + self.spring
    }
}

#[inline(always)]
fn rot<S: Scalar>(v: Vec2, (s, c): (S, S)) -> [S; 2] {
    [s * v[0] + c * v[1], -(c * v[0]) + s * v[1]]
}

#[inline(always)]
fn rotf(v: Vec2, th: f64) -> Vec2 {
    let (s, c) = libm::sincos(th);
    [s * v[0] + c * v[1], -c * v[0] + s * v[1]]
}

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
        Self {
            n,
            nb,
            base,
            root_at,
            g: model.gravity,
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

    /// Fills the mass matrix (row-major, n×n) and right-hand side `Q − C q̇²` into the
    /// workspace.
    fn assemble<S: Scalar>(&self, q: &[S], qd: &[S], ws: &mut Workspace<S>) {
        self.assemble_to(self.n, self.base, q, qd, &mut ws.scratch());
    }

    /// [`Eom::assemble`] into borrowed buffers; `n == self.n` and `base == self.base`,
    /// passed in so that compile-time constants can take their place.
    #[inline(always)]
    fn assemble_to<S: Scalar>(
        &self,
        n: usize,
        base: usize,
        q: &[S],
        qd: &[S],
        ws: &mut Scratch<'_, S>,
    ) {
        debug_assert_eq!((n, base), (self.n, self.base));
        let z = S::cst(0.0);
        let (q, qd) = (&q[..n], &qd[..n]);
        let (h, diag) = if n <= SMALL {
            (&self.small.h[..], &self.small.diag[..])
        } else {
            (&self.h[..], &self.diag[..])
        };
        ws.m[..n * n].fill(z);
        ws.b[..n].fill(z);
        // The bodies' angles two at a time (see `Scalar::sin_cos2`).
        let mut bj = base;
        while bj < n {
            if bj + 1 < n {
                let [a, b] = S::sin_cos2(q[bj], q[bj + 1]);
                ws.sc[bj] = a;
                ws.sc[bj + 1] = b;
                bj += 2;
            } else {
                ws.sc[bj] = q[bj].sin_cos();
                bj += 1;
            }
        }
        for bj in 0..n {
            if bj < base {
                continue;
            }
            ws.hw[bj] = rot(h[bj - base], ws.sc[bj]);
        }
        if base == 2 {
            ws.m[0] = S::cst(self.m_tot);
            ws.m[n + 1] = S::cst(self.m_tot);
            ws.b[1] = S::cst(-self.g * self.m_tot);
        }
        for bj in 0..n {
            if bj < base {
                continue;
            }
            let hw = ws.hw[bj];
            ws.m[bj * n + bj] = S::cst(diag[bj - base]);
            ws.b[bj] -= hw[0] * self.g;
            if base == 2 {
                let w2 = qd[bj] * qd[bj];
                ws.m[bj] = -hw[1];
                ws.m[bj * n] = -hw[1];
                ws.m[n + bj] = hw[0];
                ws.m[bj * n + 1] = hw[0];
                ws.b[0] += hw[0] * w2;
                ws.b[1] += hw[1] * w2;
            }
        }
        if n <= SMALL {
            let t = &self.small;
            for bj in 0..n {
                for bk in 0..n {
                    if bk != bj && t.mask & (1 << (bj * SMALL + bk)) != 0 {
                        couple(n, ws, qd, bj, bk, t.pair[bj][bk]);
                    }
                }
            }
        } else {
            for &(bj, bk, a) in &self.pairs {
                couple(n, ws, qd, bj, bk, a);
            }
        }
        for f in &self.forces {
            match *f {
                Force::Spring {
                    a,
                    b,
                    stiffness,
                    rest,
                } => {
                    let rel = match b {
                        Some(b) => q[base + a] - q[base + b],
                        None => q[base + a],
                    };
                    let tau = (rel - S::cst(rest)) * (-stiffness);
                    add_at(n, ws.b, base + a, tau);
                    if let Some(b) = b {
                        add_at(n, ws.b, base + b, -tau);
                    }
                }
                Force::Damper { a, b, coefficient } => {
                    let rel = match b {
                        Some(b) => qd[base + a] - qd[base + b],
                        None => qd[base + a],
                    };
                    let tau = rel * (-coefficient);
                    add_at(n, ws.b, base + a, tau);
                    if let Some(b) = b {
                        add_at(n, ws.b, base + b, -tau);
                    }
                }
                Force::InertialCoupling { a, b, inertia } => {
                    let (ia, ib) = (base + a, base + b);
                    let c = S::cst(0.25 * inertia);
                    add_at(n, ws.m, ia * n + ia, c);
                    add_at(n, ws.m, ib * n + ib, c);
                    add_at(n, ws.m, ia * n + ib, -c);
                    add_at(n, ws.m, ib * n + ia, -c);
                }
            }
        }
    }

    /// Generalized accelerations `q̈` at `(q, q̇)` into `qdd`.
    ///
    /// # Errors
    /// [`RhsError::SingularMassMatrix`] when the mass matrix is not positive definite
    /// (for example a negative inertial coupling).
    #[inline]
    pub fn qdd_to<S: Scalar>(
        &self,
        q: &[S],
        qd: &[S],
        qdd: &mut [S],
        ws: &mut Workspace<S>,
    ) -> Result<(), RhsError> {
        self.derivative_to(q, qd, None, qdd, ws)
    }

    /// `q̈` into `qdd` and, if given, a copy of `q̇` into `dq` (the first half of the
    /// state derivative), dispatching small models to [`Eom::qdd_small`].
    #[inline(always)]
    fn derivative_to<S: Scalar>(
        &self,
        q: &[S],
        qd: &[S],
        dq: Option<&mut [S]>,
        qdd: &mut [S],
        ws: &mut Workspace<S>,
    ) -> Result<(), RhsError> {
        match (self.n, self.base) {
            (1, 0) => self.qdd_small_outlined::<S, 1, 0>(q, qd, dq, qdd),
            (2, 0) => self.qdd_small_outlined::<S, 2, 0>(q, qd, dq, qdd),
            (3, 0) => self.qdd_small_outlined::<S, 3, 0>(q, qd, dq, qdd),
            (4, 0) => self.qdd_small_outlined::<S, 4, 0>(q, qd, dq, qdd),
            (3, 2) => self.qdd_small_outlined::<S, 3, 2>(q, qd, dq, qdd),
            (4, 2) => self.qdd_small_outlined::<S, 4, 2>(q, qd, dq, qdd),
            (n, base) => {
                copy_rates(n, qd, dq);
                self.qdd_with(n, base, q, qd, qdd, ws.scratch())
            }
        }
    }

    /// The state derivative of a small model as a plain function, chosen once in
    /// [`MultibodySystem::new`] so that a right-hand-side call goes straight to the kernel
    /// for its size instead of through the dispatch of [`Eom::derivative_to`].
    fn small_rhs<S: Scalar>(&self) -> Option<SmallRhs<S>> {
        Some(match (self.n, self.base) {
            (1, 0) => small_rhs::<S, 1, 0>,
            (2, 0) => small_rhs::<S, 2, 0>,
            (3, 0) => small_rhs::<S, 3, 0>,
            (4, 0) => small_rhs::<S, 4, 0>,
            (3, 2) => small_rhs::<S, 3, 2>,
            (4, 2) => small_rhs::<S, 4, 2>,
            _ => return None,
        })
    }

    /// [`Eom::qdd_small`] as a function of its own, for the dispatch of
    /// [`Eom::derivative_to`]. Never inlined: inlined into the dispatch, the arms for
    /// different `N` are the same code but for the constant, and LLVM merges them back into
    /// one body of run-time length, with `memcpy` calls for the copies (a quarter of a
    /// two-link RHS).
    #[inline(never)]
    fn qdd_small_outlined<S: Scalar, const N: usize, const B: usize>(
        &self,
        q: &[S],
        qd: &[S],
        dq: Option<&mut [S]>,
        qdd: &mut [S],
    ) -> Result<(), RhsError> {
        self.qdd_small::<S, N, B>(q, qd, dq, qdd)
    }

    /// [`Eom::derivative_to`] on stack buffers for `N == self.n ≤ SMALL` coordinates of
    /// which `B` are a floating root's.
    #[inline(always)]
    fn qdd_small<S: Scalar, const N: usize, const B: usize>(
        &self,
        q: &[S],
        qd: &[S],
        dq: Option<&mut [S]>,
        qdd: &mut [S],
    ) -> Result<(), RhsError> {
        const { assert!(N <= SMALL) };
        copy_rates(N, qd, dq);
        let z = S::cst(0.0);
        let mut m = [[z; N]; N];
        let mut b = [z; N];
        let mut hw = [[z; 2]; N];
        let mut sc = [(z, z); N];
        let ws = Scratch {
            m: m.as_flattened_mut(),
            b: &mut b,
            hw: &mut hw,
            sc: &mut sc,
        };
        self.qdd_with(N, B, q, qd, qdd, ws)
    }

    /// Assembles and solves `M q̈ = Q − C q̇²` in `ws`; `n == self.n`.
    #[inline(always)]
    fn qdd_with<S: Scalar>(
        &self,
        n: usize,
        base: usize,
        q: &[S],
        qd: &[S],
        qdd: &mut [S],
        mut ws: Scratch<'_, S>,
    ) -> Result<(), RhsError> {
        self.assemble_to(n, base, q, qd, &mut ws);
        for &i in &self.locked {
            for j in 0..n {
                set_at(n, ws.m, i * n + j, S::cst(0.0));
                set_at(n, ws.m, j * n + i, S::cst(0.0));
            }
            set_at(n, ws.m, i * n + i, S::cst(1.0));
            set_at(n, ws.b, i, S::cst(0.0));
        }
        ldlt_solve(n, ws.m, ws.b)?;
        // Not copy_from_slice: for a handful of coordinates the memcpy call costs more than
        // the copy (5 % of a two-link RHS in callgrind).
        S::copy_short(&mut qdd[..n], &ws.b[..n]);
        Ok(())
    }

    /// The mass matrix `M(q)` (row-major n×n) into `out`.
    pub fn mass_matrix_to(&self, q: &[f64], out: &mut [f64], ws: &mut Workspace<f64>) {
        let zeros = vec![0.0; self.n];
        self.assemble(q, &zeros, ws);
        out[..self.n * self.n].copy_from_slice(&ws.m);
    }

    /// Third derivatives of the coordinates, exact (forward-mode differentiation of `q̈`
    /// along the flow).
    ///
    /// # Errors
    /// As [`Eom::qdd_to`].
    pub fn qddd_to(
        &self,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        qddd: &mut [f64],
        ws: &mut Workspace<Dual>,
    ) -> Result<(), RhsError> {
        let n = self.n;
        // Not a hot path (reports and touchdown checks): small vectors are fine here.
        let qq: Vec<Dual> = (0..n).map(|i| Dual::new(q[i], qd[i])).collect();
        let qv: Vec<Dual> = (0..n).map(|i| Dual::new(qd[i], qdd[i])).collect();
        let mut out = vec![Dual::default(); n];
        self.qdd_to(&qq, &qv, &mut out, ws)?;
        for i in 0..n {
            qddd[i] = out[i].eps;
        }
        Ok(())
    }

    /// Kinematics of the point `local` (body frame) of body `body`. Pass `qdd` (and
    /// `qddd`) to get acceleration (and jerk); otherwise those are zero.
    pub fn point(
        &self,
        body: usize,
        local: Vec2,
        q: &[f64],
        qd: &[f64],
        qdd: Option<&[f64]>,
        qddd: Option<&[f64]>,
    ) -> PointKinematics {
        let [pos, vel, acc] = self.point_pva(body, local, q, qd, qdd);
        let mut k = PointKinematics {
            pos,
            vel,
            acc,
            jerk: [0.0; 2],
        };
        if let (Some(a), Some(jk)) = (qdd, qddd) {
            let base = self.base;
            if base == 2 {
                k.jerk = [jk[0], jk[1]];
            }
            let last = (body, local);
            for &(j, v) in self.chains[body].iter().chain(std::iter::once(&last)) {
                let i = base + j;
                let r = rotf(v, q[i]);
                let pr = [-r[1], r[0]];
                let (w, al, je) = (qd[i], a[i], jk[i]);
                k.jerk[0] += pr[0] * (je - w * w * w) - 3.0 * r[0] * w * al;
                k.jerk[1] += pr[1] * (je - w * w * w) - 3.0 * r[1] * w * al;
            }
        }
        k
    }

    /// Position, velocity and acceleration (zero without `qdd`) of a body point, in any
    /// scalar type: with [`Dual`] inputs the tangents are directional derivatives.
    pub fn point_pva<S: Scalar>(
        &self,
        body: usize,
        local: Vec2,
        q: &[S],
        qd: &[S],
        qdd: Option<&[S]>,
    ) -> [[S; 2]; 3] {
        let base = self.base;
        let z = S::cst(0.0);
        let (mut pos, mut vel, mut acc) = if base == 2 {
            (
                [q[0], q[1]],
                [qd[0], qd[1]],
                qdd.map_or([z; 2], |a| [a[0], a[1]]),
            )
        } else {
            (
                [S::cst(self.root_at[0]), S::cst(self.root_at[1])],
                [z; 2],
                [z; 2],
            )
        };
        let last = (body, local);
        for &(j, v) in self.chains[body].iter().chain(std::iter::once(&last)) {
            let i = base + j;
            let r = rot(v, q[i].sin_cos());
            let pr = [-r[1], r[0]];
            let w = qd[i];
            pos[0] += r[0];
            pos[1] += r[1];
            vel[0] += pr[0] * w;
            vel[1] += pr[1] * w;
            if let Some(a) = qdd {
                let al = a[i];
                acc[0] += pr[0] * al - r[0] * (w * w);
                acc[1] += pr[1] * al - r[1] * (w * w);
            }
        }
        [pos, vel, acc]
    }

    /// Kinetic, gravitational and spring energy at `(q, q̇)`.
    pub fn energy(&self, q: &[f64], qd: &[f64], ws: &mut Workspace<f64>) -> Energy {
        let zeros = vec![0.0; self.n];
        self.assemble(q, &zeros, ws);
        let n = self.n;
        let mut ke = 0.0;
        for i in 0..n {
            for j in 0..n {
                ke += qd[i] * ws.m[i * n + j] * qd[j];
            }
        }
        let y_root = if self.base == 2 {
            q[1]
        } else {
            self.root_at[1]
        };
        let mut moment_y = self.m_tot * y_root;
        for j in 0..self.nb {
            moment_y += ws.hw[self.base + j][1];
        }
        let mut spring = 0.0;
        for f in &self.forces {
            if let Force::Spring {
                a,
                b,
                stiffness,
                rest,
            } = *f
            {
                let rel = q[self.base + a] - b.map_or(0.0, |b| q[self.base + b]) - rest;
                spring += 0.5 * stiffness * rel * rel;
            }
        }
        Energy {
            kinetic: 0.5 * ke,
            gravity: self.g * moment_y,
            spring,
        }
    }

    /// Total linear momentum (kg m/s).
    pub fn momentum(&self, q: &[f64], qd: &[f64]) -> Vec2 {
        let mut p = if self.base == 2 {
            [self.m_tot * qd[0], self.m_tot * qd[1]]
        } else {
            [0.0, 0.0]
        };
        for j in 0..self.nb {
            let i = self.base + j;
            let hw = rotf(self.h[j], q[i]);
            p[0] += -hw[1] * qd[i];
            p[1] += hw[0] * qd[i];
        }
        p
    }

    /// The force the support exerts on the tree at the pin (N): rate of change of the
    /// total momentum minus gravity. Zero (to rounding) for a floating root.
    pub fn pin_force(&self, q: &[f64], qd: &[f64], qdd: &[f64]) -> Vec2 {
        self.pin_force_s(q, qd, qdd)
    }

    /// [`Eom::pin_force`] in any scalar type (dual numbers give its derivative).
    pub fn pin_force_s<S: Scalar>(&self, q: &[S], qd: &[S], qdd: &[S]) -> [S; 2] {
        let mut f = if self.base == 2 {
            [qdd[0] * self.m_tot, qdd[1] * self.m_tot]
        } else {
            [S::cst(0.0), S::cst(0.0)]
        };
        for j in 0..self.nb {
            let i = self.base + j;
            let hw = rot(self.h[j], q[i].sin_cos());
            let (w, al) = (qd[i], qdd[i]);
            f[0] += -(hw[1] * al) - hw[0] * (w * w);
            f[1] += hw[0] * al - hw[1] * (w * w);
        }
        f[1] += S::cst(self.m_tot * self.g);
        f
    }

    /// Names of the bodies, in coordinate order.
    pub fn body_names(&self) -> &[String] {
        &self.body_names
    }
}

/// `v[i] = f(v[i])` on a buffer of a model with `n` coordinates. On the stack path
/// (`n ≤ SMALL`, a compile-time constant there) this is a scan of selects over constant
/// indices rather than a store at a computed address, so that the buffer need not live in
/// memory (see [`SMALL`]).
#[inline(always)]
fn update_at<S: Scalar>(n: usize, v: &mut [S], i: usize, f: impl Fn(S) -> S) {
    if n <= SMALL {
        for (k, e) in v.iter_mut().enumerate() {
            if k == i {
                *e = f(*e);
            }
        }
    } else {
        v[i] = f(v[i]);
    }
}

/// The inertial and velocity terms of the coupled pair `(bj, bk)` with joint vector `a`.
#[inline(always)]
fn couple<S: Scalar>(n: usize, ws: &mut Scratch<'_, S>, qd: &[S], bj: usize, bk: usize, a: Vec2) {
    let a = rot(a, ws.sc[bj]);
    let hk = ws.hw[bk];
    let dot = a[0] * hk[0] + a[1] * hk[1];
    let cr = a[0] * hk[1] - a[1] * hk[0];
    ws.m[bj * n + bk] = dot;
    ws.m[bk * n + bj] = dot;
    ws.b[bj] += cr * (qd[bk] * qd[bk]);
    ws.b[bk] -= cr * (qd[bj] * qd[bj]);
}

/// `v[i] += x` by [`update_at`].
#[inline(always)]
fn add_at<S: Scalar>(n: usize, v: &mut [S], i: usize, x: S) {
    update_at(n, v, i, |e| e + x);
}

/// `v[i] = x` by [`update_at`].
#[inline(always)]
fn set_at<S: Scalar>(n: usize, v: &mut [S], i: usize, x: S) {
    update_at(n, v, i, |_| x);
}

/// Copies the rates `qd` into `dq` when given. Element loops, not `copy_from_slice`: for a
/// handful of coordinates the `memcpy` call costs more than the copy.
#[inline(always)]
fn copy_rates<S: Scalar>(n: usize, qd: &[S], dq: Option<&mut [S]>) {
    if let Some(dq) = dq {
        S::copy_short(&mut dq[..n], &qd[..n]);
    }
}

/// In-place LDLᵀ solve of the symmetric system `m x = b` (row-major `m`, overwritten);
/// `b` becomes `x`.
#[allow(non_snake_case)]
#[inline(always)]
fn ldlt_solve<S: Scalar>(n: usize, m: &mut [S], b: &mut [S]) -> Result<(), RhsError> {
    // The two-link models spend a fifth of their time here: unroll the 1×1 and 2×2 cases.
    // The 2×2 solve is Cramer's rule, x = adj(M) b / det with det = d0·d1: the same pivots
    // as the loops below, but its one division (1/det) depends on M alone, whereas the
    // LDLᵀ substitution chains three (l = m10/d0, then x1 = …/d1, then x0 = …/d0), and that
    // latency chain was the most expensive part of a two-link RHS after the trigonometry.
    if n <= 2 {
        let (m, b) = (&mut m[..n * n], &mut b[..n]);
        let d0 = m[0];
        // The pivot tests of the loops below in fewer instructions: for finite d0,
        // d0 > 1e-13·|d0| is d0 > 0; d1 = det/d0 > 1e-13·|m11| is the test on det
        // multiplied by d0 > 0; `< ∞` and the comparisons' failure on NaN replace the
        // finiteness tests (an infinite d0 makes det infinite or NaN). Written as two tests,
        // `d0 > 0 && d0 < ∞` becomes thirty instructions of bit classification.
        // Every test holds in every lane (one loop pass for `f64`).
        if !(0..S::LANES).all(|j| d0.lane(j) > 0.0) {
            return Err(RhsError::SingularMassMatrix { pivot: 0 });
        }
        if n == 1 {
            if !(0..S::LANES).all(|j| d0.lane(j) < f64::INFINITY) {
                return Err(RhsError::SingularMassMatrix { pivot: 0 });
            }
            b[0] = b[0] / d0;
            return Ok(());
        }
        let det = d0 * m[3] - m[2] * m[2];
        let regular = |j: usize| {
            let (det, m11, d0) = (det.lane(j), m[3].lane(j), d0.lane(j));
            det > 1e-13 * m11.abs() * d0 && det < f64::INFINITY
        };
        if !(0..S::LANES).all(regular) {
            return Err(RhsError::SingularMassMatrix { pivot: 1 });
        }
        // Times 1/det rather than divided by det: M depends on q alone, so 1/det is ready
        // while b (which needs q̇²) is still being formed, and the chain from q̇ to q̈ ends
        // with a product instead of a division.
        let inv = S::cst(1.0) / det;
        let x0 = (m[3] * b[0] - m[2] * b[1]) * inv;
        let x1 = (d0 * b[1] - m[2] * b[0]) * inv;
        b[0] = x0;
        b[1] = x1;
        return Ok(());
    }
    // Lower triangle of m holds L (unit diagonal implied), the diagonal holds D.
    for j in 0..n {
        let mut d = m[j * n + j];
        for k in 0..j {
            let l = m[j * n + k];
            d -= l * l * m[k * n + k];
        }
        let regular = |l: usize| {
            let (d, scale) = (d.lane(l), m[j * n + j].lane(l).abs().max(f64::MIN_POSITIVE));
            d > 1e-13 * scale && d.is_finite()
        };
        if !(0..S::LANES).all(regular) {
            return Err(RhsError::SingularMassMatrix { pivot: j });
        }
        m[j * n + j] = d;
        for i in j + 1..n {
            let mut s = m[i * n + j];
            for k in 0..j {
                s -= m[i * n + k] * m[j * n + k] * m[k * n + k];
            }
            m[i * n + j] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= m[i * n + k] * b[k];
        }
        b[i] = s;
    }
    for i in 0..n {
        b[i] = b[i] / m[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= m[k * n + i] * b[k];
        }
        b[i] = s;
    }
    Ok(())
}

/// Checks that the mass matrix at `q = 0` is positive definite, naming the bodies whose
/// coordinates carry no inertia otherwise.
pub(crate) fn check_mass_matrix_at_rest(model: &Model) -> Result<(), ModelError> {
    let eom = Eom::new(model);
    let n = eom.n;
    let mut ws = eom.workspace::<f64>();
    let z = vec![0.0; n];
    eom.assemble(&z, &z, &mut ws);
    let mut bad = Vec::new();
    // Factor with pivot deflation so every deficient coordinate is reported, not only the
    // first.
    let mut m = ws.m.clone();
    for j in 0..n {
        let mut d = m[j * n + j];
        for k in 0..j {
            if m[k * n + k] != 0.0 {
                d -= m[j * n + k] * m[j * n + k] * m[k * n + k];
            }
        }
        let scale = m[j * n + j].abs().max(f64::MIN_POSITIVE);
        if !(d > 1e-13 * scale) {
            bad.push(j);
            m[j * n + j] = 0.0;
            for i in j + 1..n {
                m[i * n + j] = 0.0;
            }
            continue;
        }
        m[j * n + j] = d;
        for i in j + 1..n {
            let mut s = m[i * n + j];
            for k in 0..j {
                if m[k * n + k] != 0.0 {
                    s -= m[i * n + k] * m[j * n + k] * m[k * n + k];
                }
            }
            m[i * n + j] = s / d;
        }
    }
    if bad.is_empty() {
        return Ok(());
    }
    let names = model.coord_names();
    let body = |i: usize| model.bodies()[i].name.clone();
    let negative_couplings = model
        .forces()
        .iter()
        .filter_map(|f| match *f {
            Force::InertialCoupling { a, b, inertia } if inertia < 0.0 => {
                Some(format!("{}–{} (I_c = {inertia})", body(a), body(b)))
            }
            _ => None,
        })
        .collect();
    Err(ModelError::SingularMassMatrix {
        bodies: bad.into_iter().map(|j| names[j].clone()).collect(),
        negative_couplings,
    })
}

/// `[q̇, q̈]` at `y = [q, q̇]` for a model of a size known at compile time.
type SmallRhs<S> = fn(&Eom, &[S], &mut [S]) -> Result<(), RhsError>;

/// [`SmallRhs`] for `N` coordinates of which `B` are a floating root's: the whole
/// evaluation in one function.
fn small_rhs<S: Scalar, const N: usize, const B: usize>(
    eom: &Eom,
    y: &[S],
    dydt: &mut [S],
) -> Result<(), RhsError> {
    let (q, qd) = y.split_at(N);
    let (dq, dqd) = dydt.split_at_mut(N);
    eom.qdd_small::<S, N, B>(q, qd, Some(dq), dqd)
}

/// The model as a first-order ODE, state `y = [q, q̇]`.
#[derive(Debug, Clone)]
pub struct MultibodySystem {
    eom: Arc<Eom>,
    ws: Workspace<f64>,
    /// Dual-number workspace and `[q, q̇, q̈]` buffer of the Jacobian.
    wsd: Workspace<Dual>,
    dbuf: Vec<Dual>,
    /// The kernel of a small model, if it is one.
    small: Option<SmallRhs<f64>>,
    /// The same for two states at once, and the workspace of larger models.
    small2: Option<SmallRhs<F64x2>>,
    ws2: Workspace<F64x2>,
}

impl MultibodySystem {
    /// Wraps shared equations of motion with a fresh workspace.
    pub fn new(eom: Arc<Eom>) -> Self {
        let ws = eom.workspace();
        let wsd = eom.workspace();
        let dbuf = vec![Dual::default(); 3 * eom.n];
        let small = eom.small_rhs();
        let small2 = eom.small_rhs();
        let ws2 = eom.workspace();
        Self {
            eom,
            ws,
            wsd,
            dbuf,
            small,
            small2,
            ws2,
        }
    }
    /// The equations of motion.
    pub fn eom(&self) -> &Eom {
        &self.eom
    }

    /// [`OdeSystem::rhs`] for models without a small kernel.
    #[inline(never)]
    fn rhs_general(&mut self, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        let n = self.eom.n;
        let (q, qd) = y.split_at(n);
        let (dq, dqd) = dydt.split_at_mut(n);
        self.eom.derivative_to(q, qd, Some(dq), dqd, &mut self.ws)
    }
}

/// Two states at once, evaluated on [`F64x2`]: each lane bit for bit [`OdeSystem::rhs`] of
/// its state (see [`crate::scalar`]).
impl OdeSystem2 for MultibodySystem {
    #[inline(always)]
    fn rhs2(&mut self, _t: [f64; 2], y: &[F64x2], dydt: &mut [F64x2]) -> Result<(), RhsError> {
        if let Some(f) = self.small2 {
            return f(&self.eom, y, dydt);
        }
        self.rhs2_general(y, dydt)
    }
}

impl MultibodySystem {
    /// [`OdeSystem2::rhs2`] for models without a small kernel.
    #[inline(never)]
    fn rhs2_general(&mut self, y: &[F64x2], dydt: &mut [F64x2]) -> Result<(), RhsError> {
        let n = self.eom.n;
        let (q, qd) = y.split_at(n);
        let (dq, dqd) = dydt.split_at_mut(n);
        self.eom.derivative_to(q, qd, Some(dq), dqd, &mut self.ws2)
    }
}

impl OdeSystem for MultibodySystem {
    fn dim(&self) -> usize {
        2 * self.eom.n
    }
    /// Inlined into the integrator's stages down to the call of the small-model kernel;
    /// the general path is a function of its own.
    #[inline(always)]
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        if let Some(f) = self.small {
            return f(&self.eom, y, dydt);
        }
        self.rhs_general(y, dydt)
    }

    /// Exact `∂f/∂y` by dual numbers, one column (one seeded evaluation of `q̈`) per state
    /// component, without allocating.
    fn jacobian_to(&mut self, _t: f64, y: &[f64], jac: &mut [f64]) -> Result<bool, RhsError> {
        state_jacobian_to(
            &self.eom,
            y,
            jac,
            2 * self.eom.n,
            &mut self.wsd,
            &mut self.dbuf,
        )?;
        Ok(true)
    }
}

/// `∂f/∂y` of `y' = [q̇, q̈(q, q̇)]` at the state `y[..2n]`, written into the top-left
/// `2n × 2n` block of the row-major matrix `jac` of row length `ld`: one dual-number
/// evaluation of `q̈` per column. `buf` holds `3n` duals.
fn state_jacobian_to(
    eom: &Eom,
    y: &[f64],
    jac: &mut [f64],
    ld: usize,
    wsd: &mut Workspace<Dual>,
    buf: &mut [Dual],
) -> Result<(), RhsError> {
    let n = eom.n;
    let (q, rest) = buf.split_at_mut(n);
    let (qd, out) = rest.split_at_mut(n);
    for c in 0..2 * n {
        for i in 0..n {
            q[i] = Dual::new(y[i], if c == i { 1.0 } else { 0.0 });
            qd[i] = Dual::new(y[n + i], if c == n + i { 1.0 } else { 0.0 });
        }
        eom.qdd_to(q, qd, out, wsd)?;
        for i in 0..n {
            jac[i * ld + c] = if c == n + i { 1.0 } else { 0.0 };
            jac[(n + i) * ld + c] = out[i].eps;
        }
    }
    Ok(())
}

/// The model with its variational equations: state `y = [q, q̇, Φ₁, …, Φ_m]` where
/// each column `Φ_i` (length 2n) evolves by `Φ̇_i = (∂f/∂y) Φ_i`. The Jacobian-vector
/// products are exact (dual numbers), so `Φ` is the sensitivity of the flow to the
/// initial state up to the integration error.
#[derive(Debug, Clone)]
pub struct VariationalSystem {
    eom: Arc<Eom>,
    ws: Workspace<f64>,
    wsd: Workspace<Dual>,
    cols: usize,
    buf: Vec<Dual>,
}

impl VariationalSystem {
    /// `cols` sensitivity columns.
    pub fn new(eom: Arc<Eom>, cols: usize) -> Self {
        let ws = eom.workspace();
        let wsd = eom.workspace();
        let n = eom.n;
        Self {
            eom,
            ws,
            wsd,
            cols,
            buf: vec![Dual::default(); 3 * n],
        }
    }
    /// Number of sensitivity columns.
    pub fn cols(&self) -> usize {
        self.cols
    }
    /// The equations of motion.
    pub fn eom(&self) -> &Eom {
        &self.eom
    }
}

impl OdeSystem for VariationalSystem {
    fn dim(&self) -> usize {
        2 * self.eom.n * (1 + self.cols)
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        let n = self.eom.n;
        let d = 2 * n;
        {
            let (q, qd) = y[..d].split_at(n);
            let (dq, dqd) = dydt[..d].split_at_mut(n);
            dq.copy_from_slice(qd);
            self.eom.qdd_to(q, qd, dqd, &mut self.ws)?;
        }
        for c in 0..self.cols {
            let phi = &y[d * (c + 1)..d * (c + 2)];
            let (qq, rest) = self.buf.split_at_mut(n);
            let (qv, out) = rest.split_at_mut(n);
            for i in 0..n {
                qq[i] = Dual::new(y[i], phi[i]);
                qv[i] = Dual::new(y[n + i], phi[n + i]);
            }
            self.eom.qdd_to(qq, qv, out, &mut self.wsd)?;
            let dphi = &mut dydt[d * (c + 1)..d * (c + 2)];
            dphi[..n].copy_from_slice(&phi[n..]);
            for i in 0..n {
                dphi[n + i] = out[i].eps;
            }
        }
        Ok(())
    }

    /// The block-diagonal approximation `diag(J, J, …, J)` of `∂f/∂y`, `J = ∂f/∂x` of the
    /// model state, without allocating. It drops the blocks `∂(J Φ_i)/∂x` below the diagonal
    /// (second derivatives of the model): implicit methods use the Jacobian only in their
    /// Newton iteration matrix, where the exact state block makes the iteration converge for
    /// the state first and then, the rest being linear in `Φ`, for the sensitivities.
    fn jacobian_to(&mut self, _t: f64, y: &[f64], jac: &mut [f64]) -> Result<bool, RhsError> {
        let d = 2 * self.eom.n;
        let dim = d * (1 + self.cols);
        jac.fill(0.0);
        state_jacobian_to(&self.eom, y, jac, dim, &mut self.wsd, &mut self.buf)?;
        for k in 1..=self.cols {
            for r in 0..d {
                let (head, tail) = jac.split_at_mut((k * d + r) * dim);
                tail[k * d..(k + 1) * d].copy_from_slice(&head[r * dim..r * dim + d]);
            }
        }
        Ok(true)
    }
}
