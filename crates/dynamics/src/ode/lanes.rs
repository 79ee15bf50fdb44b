//! Component loops two at a time, written once for one trajectory and for two side by side.
//!
//! The integrator and a small model's right-hand side hand each other the state through
//! memory, once per stage, on the critical path of the step. A 16-byte load of two values
//! that were written by two 8-byte stores cannot be forwarded from the store buffer and
//! waits until they reach the cache (about a dozen cycles on current x86 cores); the same
//! load after one 16-byte store is forwarded at once. So both sides move pairs of
//! components as `wide::f64x2` (one SSE2 register on x86-64), with the same expressions as
//! the scalar code and therefore the same bits.
//!
//! A state-sized vector is stored as [`Elem`]s: `f64` for one trajectory, or [`F64x2`]
//! with lane `j` belonging to trajectory `j` (`DormandPrince45x2`). A loop body is a [`Kernel`],
//! generic over the [`Lane`] type it computes with, and [`Elem::for_each`] runs it: on pairs
//! of components and then the odd one left over for `f64` storage, on every component for
//! [`F64x2`] storage. The same kernel therefore gives each trajectory the same operations in
//! both layouts.

use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

use wide::f64x2;

/// Two `f64` side by side, one per trajectory, in the two lanes of one SIMD register (SSE2
/// on x86-64): the element of the state vectors of [`OdeSystem2`](crate::ode::OdeSystem2).
///
/// Every operation acts on each lane alone with IEEE arithmetic, so lane `j` of a result is
/// bit for bit the `f64` operation on the lanes `j` of the operands. The crate's own type, so
/// that the SIMD library it is built on stays out of the public API.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(transparent)]
pub struct F64x2(pub(crate) f64x2);

impl F64x2 {
    /// The lanes `[a, b]`.
    #[inline(always)]
    #[must_use]
    pub fn new(lanes: [f64; 2]) -> Self {
        Self(f64x2::new(lanes))
    }

    /// `x` in both lanes.
    #[inline(always)]
    #[must_use]
    pub fn splat(x: f64) -> Self {
        Self(f64x2::splat(x))
    }

    /// The lanes as an array.
    #[inline(always)]
    #[must_use]
    pub fn to_array(self) -> [f64; 2] {
        self.0.to_array()
    }

    /// Square root of each lane.
    #[inline(always)]
    #[must_use]
    pub fn sqrt(self) -> Self {
        Self(self.0.sqrt())
    }

    /// Absolute value of each lane.
    #[inline(always)]
    #[must_use]
    pub fn abs(self) -> Self {
        Self(self.0.abs())
    }
}

impl From<[f64; 2]> for F64x2 {
    #[inline(always)]
    fn from(lanes: [f64; 2]) -> Self {
        Self::new(lanes)
    }
}

/// The binary operators of [`F64x2`] (with another `F64x2`, and with an `f64` in both lanes
/// for `Mul`) and their assigning forms, lane by lane.
macro_rules! f64x2_ops {
    ($($op:ident $f:ident $opa:ident $fa:ident),*) => {$(
        impl $op for F64x2 {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                Self(self.0.$f(o.0))
            }
        }
        impl $opa for F64x2 {
            #[inline(always)]
            fn $fa(&mut self, o: Self) {
                self.0.$fa(o.0);
            }
        }
    )*};
}
f64x2_ops!(
    Add add AddAssign add_assign,
    Sub sub SubAssign sub_assign,
    Mul mul MulAssign mul_assign,
    Div div DivAssign div_assign
);

impl Mul<f64> for F64x2 {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: f64) -> Self {
        Self(self.0 * o)
    }
}

impl Neg for F64x2 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self(-self.0)
    }
}

/// Per-lane arithmetic of one or two values.
pub(crate) trait LaneOps:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    /// `x` in every lane.
    fn c(x: f64) -> Self;
    /// `|self|` per lane.
    fn abs(self) -> Self;
    /// `if self > o { self } else { o }` per lane (`o` where either is NaN).
    fn max_or_second(self, o: Self) -> Self;
    /// `f64::max` per lane: the larger, or the one that is not NaN.
    fn max_num(self, o: Self) -> Self;
}

/// The element of a state-sized vector: one component of one trajectory (`f64`) or of two
/// (`f64x2`).
pub(crate) trait Elem: Copy {
    /// A value per trajectory (a step size, an error sum): `f64` or `f64x2`.
    type PerTrajectory: Copy + AddAssign + Div<Output = Self::PerTrajectory>;
    /// `x` for every trajectory.
    fn per_trajectory(x: f64) -> Self::PerTrajectory;
    /// Runs `k` on components `0..n`, each exactly once, in increasing order.
    fn for_each<K: Kernel<Self>>(n: usize, k: &mut K);
}

/// A value computed from components `i..i + w` of vectors of `E`, `w` components per value
/// (1 or 2).
pub(crate) trait Lane<E: Elem>: LaneOps {
    /// A per-trajectory value in every lane of its trajectory.
    fn of(p: E::PerTrajectory) -> Self;
    /// `v[i..i + w]`.
    fn at(v: &[E], i: usize) -> Self;
    /// Stores into `v[i..i + w]`.
    fn put(self, v: &mut [E], i: usize);
    /// Components `i..i + w` of a vector shared by all trajectories (tolerances).
    fn shared(v: &[f64], i: usize) -> Self;
    /// Adds the lanes to the per-trajectory sum `acc`, component by component in order.
    fn add_to(self, acc: &mut E::PerTrajectory);
}

/// A loop body over the components of vectors of `E`.
pub(crate) trait Kernel<E: Elem> {
    /// The body at the components `i..` that one `L` holds.
    fn run<L: Lane<E>>(&mut self, i: usize);
}

impl LaneOps for f64 {
    #[inline(always)]
    fn c(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn max_or_second(self, o: Self) -> Self {
        if self > o {
            self
        } else {
            o
        }
    }
    #[inline(always)]
    fn max_num(self, o: Self) -> Self {
        self.max(o)
    }
}

impl LaneOps for f64x2 {
    #[inline(always)]
    fn c(x: f64) -> Self {
        f64x2::splat(x)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64x2::abs(self)
    }
    #[inline(always)]
    fn max_or_second(self, o: Self) -> Self {
        self.simd_gt(o).bitselect(self, o)
    }
    #[inline(always)]
    fn max_num(self, o: Self) -> Self {
        // `self` where it is larger or `o` is NaN, else `o`.
        (self.simd_gt(o) | o.simd_ne(o)).bitselect(self, o)
    }
}

impl Elem for f64 {
    type PerTrajectory = f64;
    #[inline(always)]
    fn per_trajectory(x: f64) -> f64 {
        x
    }
    #[inline(always)]
    fn for_each<K: Kernel<f64>>(n: usize, k: &mut K) {
        let mut i = 0;
        while i + 2 <= n {
            k.run::<f64x2>(i);
            i += 2;
        }
        while i < n {
            k.run::<f64>(i);
            i += 1;
        }
    }
}

impl LaneOps for F64x2 {
    #[inline(always)]
    fn c(x: f64) -> Self {
        F64x2::splat(x)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        F64x2::abs(self)
    }
    #[inline(always)]
    fn max_or_second(self, o: Self) -> Self {
        Self(self.0.max_or_second(o.0))
    }
    #[inline(always)]
    fn max_num(self, o: Self) -> Self {
        Self(self.0.max_num(o.0))
    }
}

impl Elem for F64x2 {
    type PerTrajectory = F64x2;
    #[inline(always)]
    fn per_trajectory(x: f64) -> F64x2 {
        F64x2::splat(x)
    }
    #[inline(always)]
    fn for_each<K: Kernel<F64x2>>(n: usize, k: &mut K) {
        for i in 0..n {
            k.run::<F64x2>(i);
        }
    }
}

impl Lane<f64> for f64 {
    #[inline(always)]
    fn of(p: f64) -> Self {
        p
    }
    #[inline(always)]
    fn at(v: &[f64], i: usize) -> Self {
        v[i]
    }
    #[inline(always)]
    fn put(self, v: &mut [f64], i: usize) {
        v[i] = self;
    }
    #[inline(always)]
    fn shared(v: &[f64], i: usize) -> Self {
        v[i]
    }
    #[inline(always)]
    fn add_to(self, acc: &mut f64) {
        *acc += self;
    }
}

/// Two components of one trajectory.
impl Lane<f64> for f64x2 {
    #[inline(always)]
    fn of(p: f64) -> Self {
        f64x2::splat(p)
    }
    #[inline(always)]
    fn at(v: &[f64], i: usize) -> Self {
        let v: [f64; 2] = v[i..i + 2].try_into().expect("two components");
        f64x2::new(v)
    }
    #[inline(always)]
    fn put(self, v: &mut [f64], i: usize) {
        v[i..i + 2].copy_from_slice(&self.to_array());
    }
    #[inline(always)]
    fn shared(v: &[f64], i: usize) -> Self {
        <f64x2 as Lane<f64>>::at(v, i)
    }
    #[inline(always)]
    fn add_to(self, acc: &mut f64) {
        let [a, b] = self.to_array();
        *acc += a;
        *acc += b;
    }
}

/// One component of two trajectories.
impl Lane<F64x2> for F64x2 {
    #[inline(always)]
    fn of(p: F64x2) -> Self {
        p
    }
    #[inline(always)]
    fn at(v: &[F64x2], i: usize) -> Self {
        v[i]
    }
    #[inline(always)]
    fn put(self, v: &mut [F64x2], i: usize) {
        v[i] = self;
    }
    #[inline(always)]
    fn shared(v: &[f64], i: usize) -> Self {
        F64x2::splat(v[i])
    }
    #[inline(always)]
    fn add_to(self, acc: &mut F64x2) {
        *acc += self;
    }
}
