//! Assembly of `M(q)` and `Q − C q̇²` from the precomputed tables: the composite-body
//! terms of every coupled pair, gravity (normal and, on a slope, along the ground), a floating root's rows, and the force elements.

use super::tables::{Eom, Scratch, Workspace, SMALL};
use crate::model::{Force, Vec2};
use crate::scalar::Scalar;

#[inline(always)]
pub(super) fn rot<S: Scalar>(v: Vec2, (s, c): (S, S)) -> [S; 2] {
    [s * v[0] + c * v[1], -(c * v[0]) + s * v[1]]
}

impl Eom {
    /// Fills the mass matrix (row-major, n×n) and right-hand side `Q − C q̇²` into the
    /// workspace.
    pub(super) fn assemble<S: Scalar>(&self, q: &[S], qd: &[S], ws: &mut Workspace<S>) {
        self.assemble_to(self.n, self.base, q, qd, &mut ws.scratch());
    }

    /// [`Eom::assemble`] into borrowed buffers; `n == self.n` and `base == self.base`,
    /// passed in so that compile-time constants can take their place.
    #[inline(always)]
    pub(super) fn assemble_to<S: Scalar>(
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
            if self.gs != 0.0 {
                ws.b[0] = S::cst(self.gs * self.m_tot);
            }
        }
        for bj in 0..n {
            if bj < base {
                continue;
            }
            let hw = ws.hw[bj];
            ws.m[bj * n + bj] = S::cst(diag[bj - base]);
            ws.b[bj] -= hw[0] * self.g;
            if self.gs != 0.0 {
                // Q_j = g⃗ · ∂(R h_j)/∂θ_j with ∂(R h)/∂θ = (−hw_y, hw_x).
                ws.b[bj] -= hw[1] * self.gs;
            }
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
        self.add_forces(n, base, q, qd, ws);
    }

    /// The terms of the force elements: spring and damper torques into `f`, inertial
    /// couplings into `M`.
    #[inline(always)]
    fn add_forces<S: Scalar>(
        &self,
        n: usize,
        base: usize,
        q: &[S],
        qd: &[S],
        ws: &mut Scratch<'_, S>,
    ) {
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
}

/// `v[i] = f(v[i])` on a buffer of a model with `n` coordinates. On the stack path
/// (`n ≤ SMALL`, a compile-time constant there) this is a scan of selects over constant
/// indices rather than a store at a computed address, so that the buffer need not live in
/// memory (see [`SMALL`]).
#[inline(always)]
pub(super) fn update_at<S: Scalar>(n: usize, v: &mut [S], i: usize, f: impl Fn(S) -> S) {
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
pub(super) fn set_at<S: Scalar>(n: usize, v: &mut [S], i: usize, x: S) {
    update_at(n, v, i, |_| x);
}
