//! What follows from a state besides the accelerations: point kinematics (up to the jerk),
//! the mass matrix, energies, momentum and the pin force.

use super::assembly::rot;
use super::tables::{Eom, Workspace};
use crate::model::{Force, Vec2};
use crate::scalar::Scalar;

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
    /// Gravitational potential energy `−m g⃗·r_cm`, zero at the origin of the ground's frame
    /// (J); on level ground `m g y_cm`.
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
fn rotf(v: Vec2, th: f64) -> Vec2 {
    let (s, c) = libm::sincos(th);
    [s * v[0] + c * v[1], -c * v[0] + s * v[1]]
}

impl Eom {
    /// The mass matrix `M(q)` (row-major n×n) into `out`.
    pub fn mass_matrix_to(&self, q: &[f64], out: &mut [f64], ws: &mut Workspace<f64>) {
        let zeros = vec![0.0; self.n];
        self.assemble(q, &zeros, ws);
        out[..self.n * self.n].copy_from_slice(&ws.m);
    }

    /// [`Eom::mass_matrix_to`] in any scalar type: with [`Dual`](crate::Dual) angles the
    /// tangent is the directional derivative of `M(q)`.
    pub fn mass_matrix_s<S: Scalar>(&self, q: &[S], out: &mut [S], ws: &mut Workspace<S>) {
        let zeros = vec![S::cst(0.0); self.n];
        self.assemble(q, &zeros, ws);
        out[..self.n * self.n].copy_from_slice(&ws.m);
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
    /// scalar type: with [`Dual`](crate::Dual) inputs the tangents are directional
    /// derivatives.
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
        let kinetic = self.kinetic_energy(q, qd, ws);
        let y_root = if self.base == 2 {
            q[1]
        } else {
            self.root_at[1]
        };
        let mut moment_y = self.m_tot * y_root;
        for j in 0..self.nb {
            moment_y += ws.hw[self.base + j][1];
        }
        let mut potential = self.g * moment_y;
        if self.gs != 0.0 {
            let x_root = if self.base == 2 {
                q[0]
            } else {
                self.root_at[0]
            };
            let mut moment_x = self.m_tot * x_root;
            for j in 0..self.nb {
                moment_x += ws.hw[self.base + j][0];
            }
            potential -= self.gs * moment_x;
        }
        Energy {
            kinetic,
            gravity: potential,
            spring: self.spring_energy(q),
        }
    }

    /// `½ q̇ᵀ M(q) q̇`, leaving the assembly at `(q, q̇)` in `ws` (the rotated first
    /// moments `ws.hw` among it).
    pub(super) fn kinetic_energy(&self, q: &[f64], qd: &[f64], ws: &mut Workspace<f64>) -> f64 {
        // The mass matrix does not depend on the rates.
        self.assemble(q, qd, ws);
        let n = self.n;
        let mut ke = 0.0;
        for i in 0..n {
            for j in 0..n {
                ke += qd[i] * ws.m[i * n + j] * qd[j];
            }
        }
        0.5 * ke
    }

    /// The springs' potential energy at `q`.
    pub(super) fn spring_energy(&self, q: &[f64]) -> f64 {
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
        spring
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

    /// The force the support exerts on the tree at the pin (N, ground frame): rate of
    /// change of the total momentum minus gravity `m g (sin γ, −cos γ)`. Zero (to rounding) for a floating root.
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
        if self.gs != 0.0 {
            f[0] -= S::cst(self.m_tot * self.gs);
        }
        f
    }
}
