//! Where a pinned tree can go with the energy it has: an interval for every angle that no
//! motion from a given state leaves, and a point coordinate's range over those intervals.
//!
//! With the root pinned, gravity's potential is a constant plus one term per angle,
//!
//! ```text
//! V(θ) = c + Σ_j V_j(θ_j),   V_j(θ) = −g⃗ · R(θ) h_j = A_j cos(θ − φ_j),   A_j = |g⃗| |h_j|
//! ```
//!
//! (`h_j` the first moment of mass of body j's subtree about its joint, as in the module
//! docs), so that each term lies in [−A_j, A_j] whatever the other angles do. Springs
//! store k/2 (…)² ≥ 0, dampers with c ≥ 0 only take energy, and the kinetic energy is
//! ≥ 0 when every inertia, including couplings', is. Then along any motion
//! `T + V + V_s` never exceeds its start value `E₀`, and so
//!
//! ```text
//! V_j(θ_j) − V_j(θ_j⁰) ≤ T⁰ + V_s⁰ + Σ_{i ≠ j} (V_i(θ_i⁰) + A_i)
//! ```
//!
//! confines θ_j to the arc around its hanging angle φ_j + π that contains θ_j⁰ (or
//! nowhere, when the right side reaches the term's whole swing). A locked angle (rate
//! zero) stays where it is and its term is constant. The bound is exact for one angle
//! alone (the others hanging), so an event at a fixed angle is excluded exactly when the
//! energy cannot reach it; for anything else it is a box around the reachable set.

use super::tables::{Eom, Workspace};
use crate::model::{Force, Vec2};

/// The bounds are widened by this fraction of the start state's energy range
/// (`T⁰ + V_s⁰ + Σ A_i`), so that a motion the integrator follows with its small energy
/// error is never excluded by rounding: only states clearly out of reach are.
pub const REACH_MARGIN: f64 = 1e-6;

impl Eom {
    /// Returns true if and only if no motion of these equations gains energy: the root is
    /// pinned, and every spring's stiffness, damper's coefficient and coupling's inertia
    /// is ≥ 0 (the module docs). [`Eom::angle_reach`] bounds only such trees.
    pub fn never_gains_energy(&self) -> bool {
        self.base == 0
            && self.forces.iter().all(|f| match *f {
                Force::Spring { stiffness, .. } => stiffness >= 0.0,
                Force::Damper { coefficient, .. } => coefficient >= 0.0,
                Force::InertialCoupling { inertia, .. } => inertia >= 0.0,
            })
    }

    /// The angles' intervals that no motion from `(q, q̇)` leaves into `out` (one
    /// `[lo, hi]` per coordinate; infinite ends where the energy allows a full turn), or
    /// false when this tree has none ([`Eom::never_gains_energy`] is false, a locked
    /// coordinate moves, or the state is not finite).
    pub fn angle_reach(
        &self,
        q: &[f64],
        qd: &[f64],
        out: &mut [[f64; 2]],
        ws: &mut Workspace<f64>,
    ) -> bool {
        let n = self.n;
        if !self.never_gains_energy()
            || self.locked.iter().any(|&i| qd[i] != 0.0)
            || !q[..n].iter().chain(&qd[..n]).all(|v| v.is_finite())
        {
            return false;
        }
        let ke = self.kinetic_energy(q, qd, ws);
        let spring = self.spring_energy(q);
        // Σ over the free angles of (V_i(θ_i⁰) + A_i) ≥ 0, and of A_i.
        let (mut above, mut swing) = (0.0, 0.0);
        for j in 0..n {
            if !self.locked.contains(&j) {
                let (a, phi) = self.gravity_term(j);
                above += a * (q[j] - phi).cos() + a;
                swing += a;
            }
        }
        let margin = REACH_MARGIN * (ke + spring + swing);
        for j in 0..n {
            if self.locked.contains(&j) {
                out[j] = [q[j], q[j]];
                continue;
            }
            let (a, phi) = self.gravity_term(j);
            let here = a * (q[j] - phi).cos();
            // T⁰ + V_s⁰ + Σ_{i≠j} (V_i⁰ + A_i), and the term's own rise allowed.
            let budget = ke + spring + (above - (here + a)).max(0.0) + margin;
            let top = here + budget;
            if !(a > 0.0) || top >= a {
                out[j] = [f64::NEG_INFINITY, f64::INFINITY];
                continue;
            }
            // cos(θ − φ) ≤ top / a: the arc of half-width π − acos(top / a) around the
            // hanging angle φ + π nearest θ_j⁰.
            let tau = std::f64::consts::TAU;
            let hang = phi + std::f64::consts::PI;
            let centre = hang + tau * ((q[j] - hang) / tau).round();
            let half = std::f64::consts::PI - (top / a).clamp(-1.0, 1.0).acos();
            out[j] = [centre - half, centre + half];
        }
        true
    }

    /// Coordinate `axis` (0 = x, 1 = y) of the point `local` of `body` over every angle
    /// in `bounds` (as from [`Eom::angle_reach`]): `[min, max]`, each term's range summed
    /// (so exact when the point's angles are free of each other, and wider otherwise).
    /// `None` for a floating root, whose position is unbounded.
    pub fn point_range(
        &self,
        body: usize,
        local: Vec2,
        axis: usize,
        bounds: &[[f64; 2]],
    ) -> Option<[f64; 2]> {
        if self.base != 0 {
            return None;
        }
        let last = (body, local);
        let mut range = [self.root_at[axis], self.root_at[axis]];
        for &(j, v) in self.chains[body].iter().chain(std::iter::once(&last)) {
            // rot(v, θ)[axis] = a cos θ + b sin θ.
            let (a, b) = if axis == 0 {
                (v[1], v[0])
            } else {
                (-v[0], v[1])
            };
            let [lo, hi] = sinusoid_range(a.hypot(b), b.atan2(a), bounds[j]);
            range[0] += lo;
            range[1] += hi;
        }
        Some(range)
    }

    /// Body j's gravity term as `A cos(θ − φ)`: `(A, φ)`.
    fn gravity_term(&self, j: usize) -> (f64, f64) {
        // −g⃗ · R(θ) h = g (R h)_y − g_s (R h)_x with R(θ) h = (s sinθ + p cosθ, −s cosθ + p sinθ).
        let [s, p] = self.h[j];
        let a = -self.g * s - self.gs * p;
        let b = self.g * p - self.gs * s;
        (a.hypot(b), b.atan2(a))
    }
}

/// The range of `amp · cos(θ − phi)` over θ in `[lo, hi]`.
fn sinusoid_range(amp: f64, phi: f64, [lo, hi]: [f64; 2]) -> [f64; 2] {
    let tau = std::f64::consts::TAU;
    if !(hi - lo < tau) {
        return [-amp, amp];
    }
    let (flo, fhi) = (amp * (lo - phi).cos(), amp * (hi - phi).cos());
    let (mut min, mut max) = (flo.min(fhi), flo.max(fhi));
    // A crest φ + 2πk or a trough φ + π + 2πk inside the interval.
    if phi + tau * ((lo - phi) / tau).ceil() <= hi {
        max = amp;
    }
    let trough = phi + std::f64::consts::PI;
    if trough + tau * ((lo - trough) / tau).ceil() <= hi {
        min = -amp;
    }
    [min, max]
}
