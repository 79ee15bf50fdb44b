//! The equations of motion as ODEs: [`MultibodySystem`] (state `[q, q̇]`, with a kernel
//! per size for small models, one, two or four states at a time) and [`VariationalSystem`] (the
//! state with its sensitivity columns).

use std::sync::Arc;

use super::tables::{Eom, Workspace};
use crate::ode::{F64x2, F64x4, F64x4A, OdeSystem, OdeSystem2, OdeSystem4, OdeSystem4A, RhsError};
use crate::scalar::{Dual, DualK, Scalar};

impl Eom {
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
            (5, 0) => small_rhs::<S, 5, 0>,
            (5, 2) => small_rhs::<S, 5, 2>,
            _ => return None,
        })
    }
}

/// `[q̇, q̈]` at `y = [q, q̇]` for a model of a size known at compile time.
type SmallRhs<S> = fn(&Eom, &[S], &mut [S]) -> Result<(), RhsError>;

#[cfg(target_arch = "x86_64")]
impl Eom {
    /// [`Eom::small_rhs`] on [`F64x4A`] compiled for AVX2 (see
    /// [`avx2_lanes`](crate::ode::avx2_lanes)): the same operations, so the same bits.
    fn small_rhs4a_avx2(&self) -> Option<SmallRhs<F64x4A>> {
        Some(match (self.n, self.base) {
            (1, 0) => small_rhs4a_avx2::<1, 0>,
            (2, 0) => small_rhs4a_avx2::<2, 0>,
            (3, 0) => small_rhs4a_avx2::<3, 0>,
            (4, 0) => small_rhs4a_avx2::<4, 0>,
            (3, 2) => small_rhs4a_avx2::<3, 2>,
            (4, 2) => small_rhs4a_avx2::<4, 2>,
            (5, 0) => small_rhs4a_avx2::<5, 0>,
            (5, 2) => small_rhs4a_avx2::<5, 2>,
            _ => return None,
        })
    }
}

/// The kernel of [`Eom::small_rhs4a_avx2`]: a safe function to point at, which calls the
/// AVX2 code.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)] // the call of the AVX2 copy, after the run-time check
fn small_rhs4a_avx2<const N: usize, const B: usize>(
    eom: &Eom,
    y: &[F64x4A],
    dydt: &mut [F64x4A],
) -> Result<(), RhsError> {
    // SAFETY: `small_rhs4a` picks this kernel only when `avx2_lanes()` holds, which it does
    // only on a processor with AVX2.
    unsafe { small_rhs4a_avx2_body::<N, B>(eom, y, dydt) }
}

/// [`small_rhs`] on [`F64x4A`] compiled for AVX2.
///
/// # Safety
/// The processor must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)] // a `target_feature` function is unsafe to call
unsafe fn small_rhs4a_avx2_body<const N: usize, const B: usize>(
    eom: &Eom,
    y: &[F64x4A],
    dydt: &mut [F64x4A],
) -> Result<(), RhsError> {
    let (q, qd) = y.split_at(N);
    let (dq, dqd) = dydt.split_at_mut(N);
    eom.qdd_small::<F64x4A, N, B>(q, qd, Some(dq), dqd)
}

/// The [`F64x4A`] kernel of a small model in this process: the AVX2 copy where four lanes
/// run on AVX2 code, else the baseline one.
fn small_rhs4a(eom: &Eom) -> Option<SmallRhs<F64x4A>> {
    #[cfg(target_arch = "x86_64")]
    if crate::ode::avx2_lanes() {
        return eom.small_rhs4a_avx2();
    }
    eom.small_rhs()
}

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
    /// The same for four states at once.
    small4: Option<SmallRhs<F64x4>>,
    ws4: Workspace<F64x4>,
    /// The same on [`F64x4A`] (the AVX2 copy of the kernel where the process uses it).
    small4a: Option<SmallRhs<F64x4A>>,
    ws4a: Workspace<F64x4A>,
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
        let small4 = eom.small_rhs();
        let ws4 = eom.workspace();
        let small4a = small_rhs4a(&eom);
        let ws4a = eom.workspace();
        Self {
            eom,
            ws,
            wsd,
            dbuf,
            small,
            small2,
            ws2,
            small4,
            ws4,
            small4a,
            ws4a,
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

/// `$tr for MultibodySystem` (`$rhs` on `$n` lanes of `$v`, through the small kernel
/// `$small` or the general path `$general` with the workspace `$ws`).
macro_rules! lanes_system {
    ($(#[$doc:meta])* $tr:ident, $rhs:ident, $v:ident, $n:literal, $small:ident, $general:ident, $ws:ident) => {
        $(#[$doc])*
        impl $tr for MultibodySystem {
            #[inline(always)]
            fn $rhs(&mut self, _t: [f64; $n], y: &[$v], dydt: &mut [$v]) -> Result<(), RhsError> {
                if let Some(f) = self.$small {
                    return f(&self.eom, y, dydt);
                }
                self.$general(y, dydt)
            }
        }

        impl MultibodySystem {
            #[doc = concat!("[`", stringify!($tr), "::", stringify!($rhs),
                "`] for models without a small kernel.")]
            #[inline(never)]
            fn $general(&mut self, y: &[$v], dydt: &mut [$v]) -> Result<(), RhsError> {
                let n = self.eom.n;
                let (q, qd) = y.split_at(n);
                let (dq, dqd) = dydt.split_at_mut(n);
                self.eom.derivative_to(q, qd, Some(dq), dqd, &mut self.$ws)
            }
        }
    };
}

lanes_system!(
    /// Two states at once, evaluated on [`F64x2`]: each lane bit for bit [`OdeSystem::rhs`]
    /// of its state (see [`crate::scalar`]).
    OdeSystem2, rhs2, F64x2, 2, small2, rhs2_general, ws2
);

lanes_system!(
    /// Four states at once, evaluated on [`F64x4`]: each lane bit for bit
    /// [`OdeSystem::rhs`] of its state.
    OdeSystem4, rhs4, F64x4, 4, small4, rhs4_general, ws4
);

lanes_system!(
    /// Four states at once, evaluated on [`F64x4A`] (by the AVX2 copy of a small model's
    /// kernel where the process uses it): each lane bit for bit [`OdeSystem::rhs`] of its
    /// state.
    OdeSystem4A, rhs4a, F64x4A, 4, small4a, rhs4a_general, ws4a
);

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
///
/// [`VariationalSystem::new`] evaluates the columns in groups of up to [`MAX_TANGENTS`] on
/// [`DualK`] numbers: one pass computes the primal (the mass matrix, its factorisation, the
/// forces, the trigonometry) once for the whole group, and each column's tangent gets the
/// operations a single [`Dual`] would give it, so the right-hand side is bit for bit that of
/// [`VariationalSystem::new_single_tangent`] (one `f64` evaluation, then one [`Dual`]
/// evaluation per column), only cheaper.
#[derive(Debug, Clone)]
pub struct VariationalSystem {
    eom: Arc<Eom>,
    ws: Workspace<f64>,
    wsd: Workspace<Dual>,
    cols: usize,
    buf: Vec<Dual>,
    groups: Groups,
}

/// The most tangents evaluated together ([`DualK`] with `K ≤ MAX_TANGENTS`); more columns
/// are split into equal groups.
pub const MAX_TANGENTS: usize = 8;

/// `groups` passes of `K` tangents each over the columns (the last pass padded with zero
/// tangents), with their workspace and `[q, q̇, q̈]` buffer.
#[derive(Debug, Clone)]
struct Group<const K: usize> {
    groups: usize,
    ws: Workspace<DualK<K>>,
    buf: Vec<DualK<K>>,
}

impl<const K: usize> Group<K> {
    fn new(eom: &Eom, cols: usize) -> Self {
        Self {
            groups: cols.div_ceil(K),
            ws: eom.workspace(),
            buf: vec![DualK::default(); 3 * eom.n],
        }
    }

    /// The state derivative and the columns' derivatives, `cols ≥ 1`: the primal of the
    /// first pass is the state's `q̈`.
    fn rhs(&mut self, eom: &Eom, cols: usize, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        let n = eom.n;
        let d = 2 * n;
        for g in 0..self.groups {
            let c0 = g * K;
            let (qq, rest) = self.buf.split_at_mut(n);
            let (qv, out) = rest.split_at_mut(n);
            let seed = |i: usize, k: usize| {
                let c = c0 + k;
                if c < cols {
                    y[d * (c + 1) + i]
                } else {
                    0.0
                }
            };
            for i in 0..n {
                qq[i] = DualK::new(y[i], std::array::from_fn(|k| seed(i, k)));
                qv[i] = DualK::new(y[n + i], std::array::from_fn(|k| seed(n + i, k)));
            }
            eom.qdd_to(qq, qv, out, &mut self.ws)?;
            if g == 0 {
                let (dq, dqd) = dydt[..d].split_at_mut(n);
                dq.copy_from_slice(&y[n..d]);
                for i in 0..n {
                    dqd[i] = out[i].re;
                }
            }
            for k in 0..K.min(cols - c0) {
                let c = c0 + k;
                let (phi, dphi) = (d * (c + 1), d * (c + 2));
                dydt[phi..phi + n].copy_from_slice(&y[phi + n..dphi]);
                for i in 0..n {
                    dydt[phi + n + i] = out[i].eps[k];
                }
            }
        }
        Ok(())
    }
}

/// Generates [`Groups`] with one variant per group size `1..=MAX_TANGENTS`.
macro_rules! groups {
    ($($v:ident = $k:literal),*) => {
        /// How the columns are evaluated: one [`Dual`] each, or groups of `K` on [`DualK`].
        #[derive(Debug, Clone)]
        enum Groups {
            Single,
            $($v(Box<Group<$k>>),)*
        }

        impl Groups {
            /// Groups of equal size for `cols ≥ 1` columns: the fewest passes, then the
            /// fewest tangents per pass.
            fn new(eom: &Eom, cols: usize) -> Self {
                let passes = cols.div_ceil(MAX_TANGENTS);
                match cols.div_ceil(passes.max(1)) {
                    $($k => Groups::$v(Box::new(Group::new(eom, cols))),)*
                    _ => Groups::Single,
                }
            }
        }

        impl VariationalSystem {
            /// [`OdeSystem::rhs`] by groups; `None` for the single-tangent path.
            #[inline(always)]
            fn rhs_groups(&mut self, y: &[f64], dydt: &mut [f64]) -> Option<Result<(), RhsError>> {
                let (eom, cols) = (&*self.eom, self.cols);
                Some(match &mut self.groups {
                    Groups::Single => return None,
                    $(Groups::$v(g) => g.rhs(eom, cols, y, dydt),)*
                })
            }
        }
    };
}

groups!(
    K1 = 1,
    K2 = 2,
    K3 = 3,
    K4 = 4,
    K5 = 5,
    K6 = 6,
    K7 = 7,
    K8 = 8
);

impl VariationalSystem {
    /// `cols` sensitivity columns, evaluated in groups on [`DualK`] numbers.
    pub fn new(eom: Arc<Eom>, cols: usize) -> Self {
        let groups = if cols == 0 {
            Groups::Single
        } else {
            Groups::new(&eom, cols)
        };
        Self::with_groups(eom, cols, groups)
    }

    /// `cols` sensitivity columns, each evaluated on its own [`Dual`] numbers after one
    /// `f64` evaluation of the state: the reference that [`VariationalSystem::new`]'s
    /// right-hand side equals bit for bit, at `1 + cols` evaluations of the primal.
    pub fn new_single_tangent(eom: Arc<Eom>, cols: usize) -> Self {
        Self::with_groups(eom, cols, Groups::Single)
    }

    fn with_groups(eom: Arc<Eom>, cols: usize, groups: Groups) -> Self {
        let ws = eom.workspace();
        let wsd = eom.workspace();
        let n = eom.n;
        Self {
            eom,
            ws,
            wsd,
            cols,
            buf: vec![Dual::default(); 3 * n],
            groups,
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

    /// [`OdeSystem::rhs`] with one [`Dual`] evaluation per column.
    fn rhs_single(&mut self, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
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
}

impl OdeSystem for VariationalSystem {
    fn dim(&self) -> usize {
        2 * self.eom.n * (1 + self.cols)
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        match self.rhs_groups(y, dydt) {
            Some(r) => r,
            None => self.rhs_single(y, dydt),
        }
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
