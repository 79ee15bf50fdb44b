//! The accelerations: assembly, locked coordinates, and the LDLᵀ solve of `M q̈ = f`, on
//! stack buffers for small models (see [`SMALL`]) and on a [`Workspace`] otherwise.

use super::assembly::set_at;
use super::tables::{Eom, Scratch, Workspace, SMALL};
use crate::ode::RhsError;
use crate::scalar::{Dual, Scalar};

impl Eom {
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
    pub(super) fn derivative_to<S: Scalar>(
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
            (5, 0) => self.qdd_small_outlined::<S, 5, 0>(q, qd, dq, qdd),
            (5, 2) => self.qdd_small_outlined::<S, 5, 2>(q, qd, dq, qdd),
            (n, base) => {
                copy_rates(n, qd, dq);
                self.qdd_with(n, base, q, qd, qdd, ws.scratch())
            }
        }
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
    pub(super) fn qdd_small<S: Scalar, const N: usize, const B: usize>(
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
