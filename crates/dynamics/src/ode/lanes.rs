//! Component loops two at a time.
//!
//! The integrator and a small model's right-hand side hand each other the state through
//! memory, once per stage, on the critical path of the step. A 16-byte load of two values
//! that were written by two 8-byte stores cannot be forwarded from the store buffer and
//! waits until they reach the cache (about a dozen cycles on current x86 cores); the same
//! load after one 16-byte store is forwarded at once. So both sides move pairs of
//! components as `wide::f64x2` (one SSE2 register on x86-64), with the same expressions as
//! the scalar code and therefore the same bits, and [`lanes!`] runs a loop body on pairs
//! and then on the odd component left over.

use std::ops::{Add, Div, Mul, Sub};

use wide::f64x2;

/// One or two components of a state-sized vector.
pub(crate) trait Lane:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    /// Components per value.
    const WIDTH: usize;
    /// `x` in every lane.
    fn c(x: f64) -> Self;
    /// `v[i..i + WIDTH]`.
    fn at(v: &[f64], i: usize) -> Self;
    /// Stores into `v[i..i + WIDTH]`.
    fn put(self, v: &mut [f64], i: usize);
    /// `if self > o { self } else { o }` per lane (`o` where either is NaN).
    fn max_or_second(self, o: Self) -> Self;
}

impl Lane for f64 {
    const WIDTH: usize = 1;
    #[inline(always)]
    fn c(x: f64) -> Self {
        x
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
    fn max_or_second(self, o: Self) -> Self {
        if self > o {
            self
        } else {
            o
        }
    }
}

impl Lane for f64x2 {
    const WIDTH: usize = 2;
    #[inline(always)]
    fn c(x: f64) -> Self {
        f64x2::splat(x)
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
    fn max_or_second(self, o: Self) -> Self {
        self.simd_gt(o).bitselect(self, o)
    }
}

/// `lanes!(n, |i, L| expr, out)` stores `expr` (of type `L`) at `out[i..]` for every
/// component `i < n`; `lanes!(n, |i, L| { … })` runs the block. `L` is `f64x2` for the pairs
/// and `f64` for an odd last component.
macro_rules! lanes {
    ($n:expr, |$i:ident, $L:ident| $e:expr, $out:expr) => {
        $crate::ode::lanes::lanes!($n, |$i, $L| {
            let v: $L = $e;
            $crate::ode::lanes::Lane::put(v, $out, $i);
        })
    };
    ($n:expr, |$i:ident, $L:ident| $body:block) => {{
        let n: usize = $n;
        let mut $i = 0;
        while $i + 2 <= n {
            #[allow(dead_code)]
            type $L = wide::f64x2;
            $body
            $i += 2;
        }
        while $i < n {
            #[allow(dead_code)]
            type $L = f64;
            $body
            $i += 1;
        }
    }};
}
pub(crate) use lanes;
