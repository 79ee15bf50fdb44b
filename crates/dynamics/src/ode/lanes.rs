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
//! (or [`F64x4`]) with lane `j` belonging to trajectory `j` (`DormandPrince45x2`,
//! `DormandPrince853x4`). A loop body is a [`Kernel`],
//! generic over the [`Lane`] type it computes with, and [`Elem::for_each`] runs it: on pairs
//! of components and then the odd one left over for `f64` storage, on every component for
//! [`F64x2`] and [`F64x4`] storage. The same kernel therefore gives each trajectory the same operations in
//! both layouts.

use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

use wide::{f64x2, f64x4};

/// A crate-owned SIMD type `$name` over `wide::$w` with `$n` lanes: the constructors,
/// the lane-wise square root and absolute value, and the binary operators (with another
/// `$name`, and with an `f64` in every lane for `Mul`), their assigning forms and `Neg`,
/// each acting on every lane alone with IEEE arithmetic.
macro_rules! lanes_type {
    ($(#[$doc:meta])* $name:ident, $w:ident, $n:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, Default, PartialEq)]
        #[repr(transparent)]
        pub struct $name(pub(crate) $w);

        impl $name {
            /// The lanes, lane `j` from `lanes[j]`.
            #[inline(always)]
            #[must_use]
            pub fn new(lanes: [f64; $n]) -> Self {
                Self($w::new(lanes))
            }

            /// `x` in every lane.
            #[inline(always)]
            #[must_use]
            pub fn splat(x: f64) -> Self {
                Self($w::splat(x))
            }

            /// The lanes as an array.
            #[inline(always)]
            #[must_use]
            pub fn to_array(self) -> [f64; $n] {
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

        impl From<[f64; $n]> for $name {
            #[inline(always)]
            fn from(lanes: [f64; $n]) -> Self {
                Self::new(lanes)
            }
        }

        lanes_type!(@ops $name,
            Add add AddAssign add_assign,
            Sub sub SubAssign sub_assign,
            Mul mul MulAssign mul_assign,
            Div div DivAssign div_assign
        );

        impl Mul<f64> for $name {
            type Output = Self;
            #[inline(always)]
            fn mul(self, o: f64) -> Self {
                Self(self.0 * o)
            }
        }

        impl Neg for $name {
            type Output = Self;
            #[inline(always)]
            fn neg(self) -> Self {
                Self(-self.0)
            }
        }

        impl LaneOps for $name {
            #[inline(always)]
            fn c(x: f64) -> Self {
                $name::splat(x)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                $name::abs(self)
            }
            #[inline(always)]
            fn max_or_second(self, o: Self) -> Self {
                Self(self.0.simd_gt(o.0).bitselect(self.0, o.0))
            }
            #[inline(always)]
            fn max_num(self, o: Self) -> Self {
                // `self` where it is larger or `o` is NaN, else `o`.
                Self((self.0.simd_gt(o.0) | o.0.simd_ne(o.0)).bitselect(self.0, o.0))
            }
        }

        impl Elem for $name {
            type PerTrajectory = $name;
            #[inline(always)]
            fn per_trajectory(x: f64) -> $name {
                $name::splat(x)
            }
            #[inline(always)]
            fn for_each<K: Kernel<$name>>(n: usize, k: &mut K) {
                for i in 0..n {
                    k.run::<$name>(i);
                }
            }
        }

        /// One component of every trajectory.
        impl Lane<$name> for $name {
            #[inline(always)]
            fn of(p: $name) -> Self {
                p
            }
            #[inline(always)]
            fn at(v: &[$name], i: usize) -> Self {
                v[i]
            }
            #[inline(always)]
            fn put(self, v: &mut [$name], i: usize) {
                v[i] = self;
            }
            #[inline(always)]
            fn shared(v: &[f64], i: usize) -> Self {
                $name::splat(v[i])
            }
            #[inline(always)]
            fn add_to(self, acc: &mut $name) {
                *acc += self;
            }
        }

        impl Lanes<$n> for $name {
            #[inline(always)]
            fn from_array(a: [f64; $n]) -> Self {
                Self::new(a)
            }
            #[inline(always)]
            fn to_array(self) -> [f64; $n] {
                self.0.to_array()
            }
        }
    };
    (@ops $name:ident, $($op:ident $f:ident $opa:ident $fa:ident),*) => {$(
        impl $op for $name {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                Self(self.0.$f(o.0))
            }
        }
        impl $opa for $name {
            #[inline(always)]
            fn $fa(&mut self, o: Self) {
                self.0.$fa(o.0);
            }
        }
    )*};
}

lanes_type!(
    /// Two `f64` side by side, one per trajectory, in the two lanes of one SIMD register
    /// (SSE2 on x86-64): the element of the state vectors of
    /// [`OdeSystem2`](crate::ode::OdeSystem2).
    ///
    /// Every operation acts on each lane alone with IEEE arithmetic, so lane `j` of a result
    /// is bit for bit the `f64` operation on the lanes `j` of the operands. The crate's own
    /// type, so that the SIMD library it is built on stays out of the public API.
    F64x2,
    f64x2,
    2
);

lanes_type!(
    /// Four `f64` side by side, one per trajectory: the element of the state vectors of
    /// [`OdeSystem4`](crate::ode::OdeSystem4). One AVX register when the build targets AVX
    /// (`-C target-feature=+avx2`, see docs/performance.md), two SSE2 registers otherwise.
    ///
    /// Every operation acts on each lane alone with IEEE arithmetic (no fused multiply-add),
    /// so lane `j` of a result is bit for bit the `f64` operation on the lanes `j` of the
    /// operands, whatever the build targets.
    F64x4,
    f64x4,
    4
);

/// Four `f64` side by side, one per trajectory, as a plain 32-byte-aligned array: the
/// element of the state vectors of [`OdeSystem4A`](crate::ode::OdeSystem4A), which the
/// four-lane solvers of searches with phases run on the AVX2 copy of their code, chosen at
/// run time ([`avx2_lanes`](crate::ode::avx2_lanes)).
///
/// Every operation is an element loop with IEEE arithmetic on each lane alone (no fused
/// multiply-add), so lane `j` of a result is bit for bit the `f64` operation on the lanes
/// `j` of the operands, in any code. The compiler vectorises the loops for the code they
/// are inlined into: one AVX register per value in the AVX2 copy. [`F64x4`] cannot serve
/// there: `wide::f64x4` fixes its representation when `wide` is compiled (two SSE2 halves
/// unless the whole build targets AVX), so an AVX2 copy of code on it still issues two
/// 128-bit instructions per operation. It stays the element of the other four-lane
/// solvers, on which the two-link kernel is faster than on this type.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(32))]
pub struct F64x4A(pub(crate) [f64; 4]);

impl F64x4A {
    /// The lanes, lane `j` from `lanes[j]`.
    #[inline(always)]
    #[must_use]
    pub fn new(lanes: [f64; 4]) -> Self {
        Self(lanes)
    }

    /// `x` in every lane.
    #[inline(always)]
    #[must_use]
    pub fn splat(x: f64) -> Self {
        Self([x; 4])
    }

    /// The lanes as an array.
    #[inline(always)]
    #[must_use]
    pub fn to_array(self) -> [f64; 4] {
        self.0
    }

    /// Square root of each lane.
    #[inline(always)]
    #[must_use]
    pub fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }

    /// Absolute value of each lane.
    #[inline(always)]
    #[must_use]
    pub fn abs(self) -> Self {
        self.map(f64::abs)
    }

    /// `f` of each lane.
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let a = self.0;
        Self([f(a[0]), f(a[1]), f(a[2]), f(a[3])])
    }

    /// `f` of each pair of lanes.
    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let (a, b) = (self.0, o.0);
        Self([f(a[0], b[0]), f(a[1], b[1]), f(a[2], b[2]), f(a[3], b[3])])
    }
}

impl From<[f64; 4]> for F64x4A {
    #[inline(always)]
    fn from(lanes: [f64; 4]) -> Self {
        Self::new(lanes)
    }
}

/// The binary operators of [`F64x4A`] and their assigning forms, lane by lane.
macro_rules! x4_ops {
    ($($op:ident $f:ident $opa:ident $fa:ident $sym:tt),*) => {$(
        impl $op for F64x4A {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                self.zip(o, |a, b| a $sym b)
            }
        }
        impl $opa for F64x4A {
            #[inline(always)]
            fn $fa(&mut self, o: Self) {
                *self = *self $sym o;
            }
        }
    )*};
}

x4_ops!(
    Add add AddAssign add_assign +,
    Sub sub SubAssign sub_assign -,
    Mul mul MulAssign mul_assign *,
    Div div DivAssign div_assign /
);

impl Mul<f64> for F64x4A {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: f64) -> Self {
        self.map(|a| a * o)
    }
}

impl Neg for F64x4A {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|a| -a)
    }
}

impl LaneOps for F64x4A {
    #[inline(always)]
    fn c(x: f64) -> Self {
        F64x4A::splat(x)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        F64x4A::abs(self)
    }
    #[inline(always)]
    fn max_or_second(self, o: Self) -> Self {
        self.zip(o, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    fn max_num(self, o: Self) -> Self {
        // `self` where it is larger or `o` is NaN, else `o`.
        self.zip(o, |a, b| if a > b || b.is_nan() { a } else { b })
    }
}

impl Elem for F64x4A {
    type PerTrajectory = F64x4A;
    #[inline(always)]
    fn per_trajectory(x: f64) -> F64x4A {
        F64x4A::splat(x)
    }
    #[inline(always)]
    fn for_each<K: Kernel<F64x4A>>(n: usize, k: &mut K) {
        for i in 0..n {
            k.run::<F64x4A>(i);
        }
    }
}

impl Lane<F64x4A> for F64x4A {
    #[inline(always)]
    fn of(p: F64x4A) -> Self {
        p
    }
    #[inline(always)]
    fn at(v: &[F64x4A], i: usize) -> Self {
        v[i]
    }
    #[inline(always)]
    fn put(self, v: &mut [F64x4A], i: usize) {
        v[i] = self;
    }
    #[inline(always)]
    fn shared(v: &[f64], i: usize) -> Self {
        F64x4A::splat(v[i])
    }
    #[inline(always)]
    fn add_to(self, acc: &mut F64x4A) {
        *acc += self;
    }
}

impl Lanes<4> for F64x4A {
    const AVX2_COPY: bool = true;
    #[inline(always)]
    fn from_array(a: [f64; 4]) -> Self {
        Self::new(a)
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 4] {
        self.0
    }
    /// In place: the default's copy of the four lanes, one written, then loaded whole,
    /// waits for that 8-byte store to reach the cache (a 32-byte load cannot be forwarded
    /// from it), which cost a fifth of the AVX2 copy of the DOP853 driver's time.
    #[inline(always)]
    fn set_lane(&mut self, j: usize, x: f64) {
        self.0[j] = x;
    }
}

/// A SIMD element of `N` lanes, one trajectory per lane: [`F64x2`] or [`F64x4`] or [`F64x4A`].
pub(crate) trait Lanes<const N: usize>:
    Elem<PerTrajectory = Self> + Lane<Self> + LaneOps + Neg<Output = Self> + std::fmt::Debug
{
    /// Whether four-lane code on this element runs on its AVX2 copy where the process
    /// uses it ([`avx2_lanes`](crate::ode::avx2_lanes)): only [`F64x4A`]'s.
    const AVX2_COPY: bool = false;
    /// Lane `j` from `a[j]`.
    fn from_array(a: [f64; N]) -> Self;
    /// The lanes.
    fn to_array(self) -> [f64; N];
    /// Sets lane `j` to `x`.
    #[inline(always)]
    fn set_lane(&mut self, j: usize, x: f64) {
        let mut a = self.to_array();
        a[j] = x;
        *self = Self::from_array(a);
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
