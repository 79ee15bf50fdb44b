//! The scalar type of the equations of motion: `f64`, a forward-mode dual number, or two
//! `f64` side by side.
//!
//! The equations of motion are written once, generic over [`Scalar`]. Evaluated on
//! [`Dual`] numbers whose tangent is a direction `δy` in state space, they return
//! `f(y)` together with the exact directional derivative `(∂f/∂y)·δy`, which is what
//! the variational (sensitivity) equations and a point's jerk need. This avoids both
//! hand-derived Jacobians (which would be per-model) and finite differences.
//!
//! Evaluated on [`F64x2`], each lane holds the state of a different trajectory: one
//! evaluation computes two right-hand sides in the two lanes of SSE2 registers, each bit
//! for bit what the `f64` evaluation of its lane gives (IEEE operations are exact per lane,
//! and the trigonometry is `trig::sin_cos2`, which equals `libm`). That is what
//! [`crate::ode::DormandPrince45x2`] integrates.
//!
//! ## Reference
//! Griewank & Walther, *Evaluating Derivatives*, 2nd ed., SIAM 2008, ch. 3 (tangent mode).

use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

use crate::ode::F64x2;

/// Arithmetic the equations of motion need.
pub trait Scalar:
    Copy
    + std::fmt::Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + Mul<f64, Output = Self>
{
    /// Independent values held side by side (1, or 2 for [`F64x2`]).
    const LANES: usize = 1;
    /// A constant (in every lane).
    fn cst(x: f64) -> Self;
    /// The primal (real) part of lane `j < LANES`.
    fn lane(self, j: usize) -> f64;
    /// `(sin x, cos x)`, from the `libm` crate (musl's kernels, error below 1 ulp) rather
    /// than the platform's `sincos`: glibc's saves and restores the rounding mode on every
    /// call and is slower on the angles of a gait, and `libm` gives the same bits on every
    /// platform.
    fn sin_cos(self) -> (Self, Self);
    /// [`Scalar::sin_cos`] of two values, the same bits as two calls; for `f64` (and the
    /// primal part of a [`Dual`]) both are computed together, in half the instructions.
    #[inline(always)]
    fn sin_cos2(a: Self, b: Self) -> [(Self, Self); 2] {
        [a.sin_cos(), b.sin_cos()]
    }
    /// Square root.
    fn sqrt(self) -> Self;
    /// `dst.copy_from_slice(src)` for a handful of values, without a `memcpy` call. For
    /// `f64` the values move in pairs, as 16-byte stores that the integrator's 16-byte loads
    /// of the same pairs can be forwarded from (see `ode::lanes`).
    #[inline(always)]
    fn copy_short(dst: &mut [Self], src: &[Self]) {
        for (o, v) in dst.iter_mut().zip(src) {
            *o = *v;
        }
    }
}

impl Scalar for f64 {
    #[inline(always)]
    fn cst(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn lane(self, _j: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        libm::sincos(self)
    }
    #[inline(always)]
    fn sin_cos2(a: Self, b: Self) -> [(Self, Self); 2] {
        crate::trig::sin_cos2([a, b])
    }
    #[inline(always)]
    fn copy_short(dst: &mut [Self], src: &[Self]) {
        let n = dst.len().min(src.len());
        let mut i = 0;
        while i + 2 <= n {
            let v = wide::f64x2::new([src[i], src[i + 1]]);
            dst[i..i + 2].copy_from_slice(&v.to_array());
            i += 2;
        }
        if i < n {
            dst[i] = src[i];
        }
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
}

/// A dual number `re + eps·ε` with `ε² = 0`: one tangent direction of forward-mode
/// automatic differentiation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Dual {
    /// Primal value.
    pub re: f64,
    /// Tangent (directional derivative).
    pub eps: f64,
}

impl Dual {
    /// `re + eps·ε`.
    pub const fn new(re: f64, eps: f64) -> Self {
        Self { re, eps }
    }

    /// `(sin x, cos x)` of this dual number `x`, given those of its primal part.
    #[inline(always)]
    fn with_sin_cos(self, (s, c): (f64, f64)) -> (Self, Self) {
        (Self::new(s, c * self.eps), Self::new(c, -s * self.eps))
    }
}

impl Add for Dual {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Self::new(self.re + o.re, self.eps + o.eps)
    }
}
impl Sub for Dual {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Self::new(self.re - o.re, self.eps - o.eps)
    }
}
impl Mul for Dual {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        Self::new(self.re * o.re, self.re * o.eps + self.eps * o.re)
    }
}
impl Mul<f64> for Dual {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: f64) -> Self {
        Self::new(self.re * o, self.eps * o)
    }
}
impl Div for Dual {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let q = self.re / o.re;
        Self::new(q, (self.eps - q * o.eps) / o.re)
    }
}
impl Neg for Dual {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self::new(-self.re, -self.eps)
    }
}
impl AddAssign for Dual {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}
impl SubAssign for Dual {
    #[inline(always)]
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}
impl MulAssign for Dual {
    #[inline(always)]
    fn mul_assign(&mut self, o: Self) {
        *self = *self * o;
    }
}

impl Scalar for Dual {
    #[inline(always)]
    fn cst(x: f64) -> Self {
        Self::new(x, 0.0)
    }
    #[inline(always)]
    fn lane(self, _j: usize) -> f64 {
        self.re
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        self.with_sin_cos(libm::sincos(self.re))
    }
    #[inline(always)]
    fn sin_cos2(a: Self, b: Self) -> [(Self, Self); 2] {
        let [sca, scb] = crate::trig::sin_cos2([a.re, b.re]);
        [a.with_sin_cos(sca), b.with_sin_cos(scb)]
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let r = self.re.sqrt();
        Self::new(r, self.eps / (2.0 * r))
    }
}

/// Two independent values per variable: lane `j` of every result is what the `f64`
/// operations on lane `j` give, bit for bit (`Neg` flips the sign bit, as `f64`'s does).
impl Scalar for F64x2 {
    const LANES: usize = 2;
    #[inline(always)]
    fn cst(x: f64) -> Self {
        F64x2::splat(x)
    }
    #[inline(always)]
    fn lane(self, j: usize) -> f64 {
        self.to_array()[j]
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = crate::trig::sin_cos_x2(self.0);
        (F64x2(s), F64x2(c))
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        F64x2::sqrt(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_dual_matches_derivative() {
        // f(x) = sin(x)·x / sqrt(x) at x = 0.7, f' by hand.
        let x = Dual::new(0.7, 1.0);
        let (s, c) = x.sin_cos();
        let f = s * x / x.sqrt();
        let xr: f64 = 0.7;
        let want = c.re * xr.sqrt() + s.re * 0.5 / xr.sqrt();
        assert!((f.eps - want).abs() < 1e-15, "{} vs {}", f.eps, want);
    }
}
