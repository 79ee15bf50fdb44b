//! The scalar type of the equations of motion: `f64`, a forward-mode dual number (with one
//! tangent or `K` of them), or two or four `f64` side by side.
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
//! [`crate::ode::DormandPrince45x2`] integrates; [`F64x4`] does the same with four
//! (for [`crate::ode::DormandPrince853x4`]).
//!
//! ## Reference
//! Griewank & Walther, *Evaluating Derivatives*, 2nd ed., SIAM 2008, ch. 3 (tangent mode).

use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

use crate::ode::{F64x2, F64x4, F64x4A};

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
    /// Independent values held side by side (1, or 2 for [`F64x2`], 4 for [`F64x4`]).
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

/// The [`Scalar`] methods that a dual number's primal part decides alone: the lane, and the
/// sine and cosine of the primal (computed as for `f64`) from which `with_sin_cos` forms the
/// tangents. The same text for [`Dual`] and [`DualK`], so that both take the same primal.
macro_rules! dual_primal_methods {
    () => {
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
    };
}

impl Scalar for Dual {
    #[inline(always)]
    fn cst(x: f64) -> Self {
        Self::new(x, 0.0)
    }
    dual_primal_methods!();
    #[inline(always)]
    fn sqrt(self) -> Self {
        let r = self.re.sqrt();
        Self::new(r, self.eps / (2.0 * r))
    }
}

/// A dual number with `K` tangents, `re + Σ_k eps[k]·ε_k` with `ε_j ε_k = 0`: `K` directions
/// of forward-mode differentiation at once, with the primal part computed once.
///
/// Tangent `k` of every result is, bit for bit, the tangent of the single [`Dual`] whose
/// tangent is `eps[k]`: every operation applies [`Dual`]'s formula, in the same order, to
/// each tangent, with the same primal. That is what lets the variational equations
/// ([`crate::VariationalSystem`]) evaluate all their columns in one pass without changing a
/// bit of their result; the primal part too is what the `f64` evaluation gives (the same
/// operations on the same values).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DualK<const K: usize> {
    /// Primal value.
    pub re: f64,
    /// Tangents (directional derivatives).
    pub eps: [f64; K],
}

impl<const K: usize> Default for DualK<K> {
    fn default() -> Self {
        Self::new(0.0, [0.0; K])
    }
}

impl<const K: usize> DualK<K> {
    /// `re + Σ_k eps[k]·ε_k`.
    pub const fn new(re: f64, eps: [f64; K]) -> Self {
        Self { re, eps }
    }

    /// The tangents `t(eps[k])`, primal `re`.
    #[inline(always)]
    fn map(re: f64, t: impl Fn(usize) -> f64) -> Self {
        Self::new(re, std::array::from_fn(t))
    }

    /// [`Dual::with_sin_cos`] for every tangent.
    #[inline(always)]
    fn with_sin_cos(self, (s, c): (f64, f64)) -> (Self, Self) {
        (
            Self::map(s, |k| c * self.eps[k]),
            Self::map(c, |k| -s * self.eps[k]),
        )
    }
}

impl<const K: usize> Add for DualK<K> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Self::map(self.re + o.re, |k| self.eps[k] + o.eps[k])
    }
}
impl<const K: usize> Sub for DualK<K> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Self::map(self.re - o.re, |k| self.eps[k] - o.eps[k])
    }
}
impl<const K: usize> Mul for DualK<K> {
    type Output = Self;
    #[inline(always)]
    #[allow(clippy::suspicious_arithmetic_impl)] // the product rule
    fn mul(self, o: Self) -> Self {
        Self::map(self.re * o.re, |k| self.re * o.eps[k] + self.eps[k] * o.re)
    }
}
impl<const K: usize> Mul<f64> for DualK<K> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: f64) -> Self {
        Self::map(self.re * o, |k| self.eps[k] * o)
    }
}
impl<const K: usize> Div for DualK<K> {
    type Output = Self;
    #[inline(always)]
    #[allow(clippy::suspicious_arithmetic_impl)] // the quotient rule
    fn div(self, o: Self) -> Self {
        let q = self.re / o.re;
        Self::map(q, |k| (self.eps[k] - q * o.eps[k]) / o.re)
    }
}
impl<const K: usize> Neg for DualK<K> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self::map(-self.re, |k| -self.eps[k])
    }
}
impl<const K: usize> AddAssign for DualK<K> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}
impl<const K: usize> SubAssign for DualK<K> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}
impl<const K: usize> MulAssign for DualK<K> {
    #[inline(always)]
    fn mul_assign(&mut self, o: Self) {
        *self = *self * o;
    }
}

impl<const K: usize> Scalar for DualK<K> {
    #[inline(always)]
    fn cst(x: f64) -> Self {
        Self::new(x, [0.0; K])
    }
    dual_primal_methods!();
    #[inline(always)]
    fn sqrt(self) -> Self {
        let r = self.re.sqrt();
        Self::map(r, |k| self.eps[k] / (2.0 * r))
    }
}

/// `Scalar for $t` of `$n` lanes with the trigonometry `$sc`.
macro_rules! lanes_scalar {
    ($(#[$doc:meta])* $t:ident, $n:literal, $sc:ident) => {
        $(#[$doc])*
        impl Scalar for $t {
            const LANES: usize = $n;
            #[inline(always)]
            fn cst(x: f64) -> Self {
                $t::splat(x)
            }
            #[inline(always)]
            fn lane(self, j: usize) -> f64 {
                self.to_array()[j]
            }
            #[inline(always)]
            fn sin_cos(self) -> (Self, Self) {
                let (s, c) = crate::trig::$sc(self.0);
                ($t(s), $t(c))
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                $t::sqrt(self)
            }
        }
    };
}

lanes_scalar!(
    /// Two independent values per variable: lane `j` of every result is what the `f64`
    /// operations on lane `j` give, bit for bit (`Neg` flips the sign bit, as `f64`'s does).
    F64x2,
    2,
    sin_cos_x2
);

lanes_scalar!(
    /// Four independent values per variable, as [`F64x2`]'s two.
    F64x4,
    4,
    sin_cos_x4
);

/// Four independent values per variable on [`F64x4A`], as [`F64x4`]'s four.
impl Scalar for F64x4A {
    const LANES: usize = 4;
    #[inline(always)]
    fn cst(x: f64) -> Self {
        F64x4A::splat(x)
    }
    #[inline(always)]
    fn lane(self, j: usize) -> f64 {
        self.to_array()[j]
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        crate::trig::sin_cos_x4a(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        F64x4A::sqrt(self)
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

    /// Every operation of [`DualK`] against [`Dual`] on each tangent, bit for bit, on an
    /// expression that uses each of them (and tangents of both signs, zero and subnormal).
    #[test]
    fn test_dual_k_tangents_are_single_duals_bit_for_bit() {
        fn f<S: Scalar>(x: S, y: S) -> S {
            let (s, c) = x.sin_cos();
            let [(s2, c2), (s3, _)] = S::sin_cos2(y, x * y);
            let mut a = (s * y - c / x) * 1.7 + (-s2) * c2;
            a += (x * x + y).sqrt();
            a -= s3 / (y - S::cst(0.25));
            a *= x;
            a
        }
        let tx = [1.0, -0.5, 0.0, 3.0e-310, 7.25];
        let ty = [0.0, 2.0, -1.0e300, 0.125, -3.5];
        let m = f(DualK::<5>::new(0.7, tx), DualK::<5>::new(-1.3, ty));
        for k in 0..5 {
            let d = f(Dual::new(0.7, tx[k]), Dual::new(-1.3, ty[k]));
            assert_eq!(m.re.to_bits(), d.re.to_bits(), "primal");
            assert_eq!(m.eps[k].to_bits(), d.eps.to_bits(), "tangent {k}");
        }
        assert_eq!(m.re.to_bits(), f(0.7, -1.3).to_bits(), "primal against f64");
    }
}
