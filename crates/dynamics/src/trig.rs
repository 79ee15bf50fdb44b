//! `(sin x, cos x)` of two arguments at once, bit for bit what [`libm::sincos`] returns
//! for each.
//!
//! A two-link right-hand side needs the sine and cosine of both body angles, and the two
//! `libm` calls were a third of its instructions: each classifies its argument through a
//! chain of branches, reduces it, evaluates two polynomials and selects by quadrant, one
//! argument at a time. Here both arguments go through one reduction and one evaluation of
//! each polynomial in the two lanes of an SSE2 register (every x86-64 has one; `wide`
//! provides the type), and the quadrant is applied by masks rather than jumps. A two-link
//! half-map takes 36k fewer instructions (of 280k; the two calls cost 87k).
//!
//! The polynomial coefficients, the split constants of π/2 and the expression trees are
//! those of fdlibm (`__kernel_sin`, `__kernel_cos`, `__ieee754_rem_pio2`; Sun
//! Microsystems, freely redistributable), as used by musl and by the `libm` crate, so the
//! results are the same bits. Where fdlibm's reduction takes another branch than
//! `k = rint(2x/π)` (within 10⁻⁵ of an odd multiple of π/4, where it chooses `k` by the
//! high word of `x`; a reduction that cancels more than 15 bits, which includes every
//! |x| > 2¹⁵·π/4; |x| < 2⁻²⁶) the lane is recomputed by [`libm::sincos`] itself. In the
//! peers' two-link scan that is about 2 of the 974 arguments of a half-map, nearly all of
//! them the start angles θ = 0 (callgrind call counts). The tests compare with `libm` bit for
//! bit on millions of arguments, densely around every one of those boundaries.

use std::f64::consts::FRAC_PI_4;

use wide::bytemuck::cast;
use wide::{f64x2, f64x4, i64x2, i64x4};

use crate::ode::F64x4A;

/// `2/π`.
const INV_PIO2: f64 = f64::from_bits(0x3FE4_5F30_6DC9_C883);
/// The first 33 bits of π/2, so that `k·PIO2_1` is exact for every `|k| < 2²⁰`.
const PIO2_1: f64 = f64::from_bits(0x3FF9_21FB_5440_0000);
/// `π/2 − PIO2_1`.
const PIO2_1T: f64 = f64::from_bits(0x3DD0_B461_1A62_6331);
/// `1.5·2⁵²`: adding and subtracting it rounds to the nearest integer.
const TO_INT: f64 = 1.5 / f64::EPSILON;

/// The odd polynomial of `__kernel_sin`.
const S1: f64 = f64::from_bits(0xBFC5_5555_5555_5549);
const S2: f64 = f64::from_bits(0x3F81_1111_1110_F8A6);
const S3: f64 = f64::from_bits(0xBF2A_01A0_19C1_61D5);
const S4: f64 = f64::from_bits(0x3EC7_1DE3_57B1_FE7D);
const S5: f64 = f64::from_bits(0xBE5A_E5E6_8A2B_9CEB);
const S6: f64 = f64::from_bits(0x3DE5_D93A_5ACF_D57C);
/// The even polynomial of `__kernel_cos`.
const C1: f64 = f64::from_bits(0x3FA5_5555_5555_554C);
const C2: f64 = f64::from_bits(0xBF56_C16C_16C1_5177);
const C3: f64 = f64::from_bits(0x3EFA_01A0_19CB_1590);
const C4: f64 = f64::from_bits(0xBE92_7E4F_809C_52AD);
const C5: f64 = f64::from_bits(0x3E21_EE9E_BDB4_B1C4);
const C6: f64 = f64::from_bits(0xBDA8_FAE9_BE88_38D4);

/// `[(sin a, cos a), (sin b, cos b)]`, each bit for bit equal to [`libm::sincos`] (error
/// below 1 ulp).
#[inline(always)]
pub fn sin_cos2(x: [f64; 2]) -> [(f64, f64); 2] {
    let (sin, cos) = sin_cos_x2(f64x2::new(x));
    let (sin, cos) = (sin.to_array(), cos.to_array());
    [(sin[0], cos[0]), (sin[1], cos[1])]
}

/// `$name(x)`: [`sin_cos2`] lane by lane on a vector `$f` (with the integer vector `$i`
/// and `$n` lanes): `(sin x, cos x)`, each lane bit for bit [`libm::sincos`].
macro_rules! sin_cos_lanes {
    ($(#[$doc:meta])* $name:ident, $f:ident, $i:ident, $n:literal) => {
        $(#[$doc])*
        #[inline(always)]
        pub fn $name(xv: $f) -> ($f, $f) {
            // k = rint(x·2/π), round to nearest: the integer lands in the low bits of `tmp`.
            let tmp = xv * $f::splat(INV_PIO2) + $f::splat(TO_INT);
            let k = tmp - $f::splat(TO_INT);
            // Reduction: x = k·π/2 + y0 + y1, |y0| ≲ π/4 (for k = 0, y0 = x and y1 = 0).
            let r = xv - k * $f::splat(PIO2_1);
            let w = k * $f::splat(PIO2_1T);
            let y0 = r - w;
            let y1 = (r - y0) - w;
            // Where this could differ from libm, libm itself:
            // - near an odd multiple of π/4 (|y0| ≈ π/4), where fdlibm chooses k by the high word
            //   of x, which may differ from rint by one;
            // - where the reduction cancelled more than about 15 bits (fdlibm takes a second round
            //   when it cancelled 16). This also covers every |x| > 2¹⁵·π/4, beyond which |y0| is
            //   always that small relative to x, and so every x for which k·PIO2_1 is inexact;
            // - below 2⁻²⁶, where libm returns (x, 1) (for −0 the polynomial would give +0).
            // ±∞ and NaN come out as NaN either way.
            let (ax, ay0) = (xv.abs(), y0.abs());
            let fallback = ay0.simd_gt($f::splat(FRAC_PI_4 - 1e-5))
                | ay0.simd_lt(ax * $f::splat(1.0 / 32768.0))
                | ax.simd_lt($f::splat(1.0 / 67_108_864.0));

            let z = y0 * y0;
            let w = z * z;
            let rs = $f::splat(S2)
                + z * ($f::splat(S3) + z * $f::splat(S4))
                + z * w * ($f::splat(S5) + z * $f::splat(S6));
            let v = z * y0;
            // `__kernel_sin` with a tail after a reduction (iy = 1), without one when there was
            // none (iy = 0): the two round differently, so take the one libm takes.
            let s_tail = y0 - ((z * ($f::splat(0.5) * y1 - v * rs) - y1) - v * $f::splat(S1));
            let s_plain = y0 + v * ($f::splat(S1) + z * rs);
            let s = k.simd_eq($f::ZERO).bitselect(s_plain, s_tail);
            let rc = z * ($f::splat(C1) + z * ($f::splat(C2) + z * $f::splat(C3)))
                + w * w * ($f::splat(C4) + z * ($f::splat(C5) + z * $f::splat(C6)));
            let hz = $f::splat(0.5) * z;
            let wc = $f::ONE - hz;
            let c = wc + ((($f::ONE - wc) - hz) + (z * rc - y0 * y1));
            // Quadrant q = k mod 4, the low bits of `tmp`: (s, c), (c, −s), (−s, −c), (−c, s).
            let q: $i = cast(tmp);
            let one = $i::splat(1);
            let two = $i::splat(2);
            let odd: $f = cast($i::ZERO - (q & one));
            let neg_s: $f = cast((q & two) << 62);
            let neg_c: $f = cast(((q + one) & two) << 62);
            let sin = odd.bitselect(c, s) ^ neg_s;
            let cos = odd.bitselect(s, c) ^ neg_c;
            let fallback = fallback.to_bitmask();
            if fallback == 0 {
                return (sin, cos);
            }
            let (x, mut sin, mut cos) = (xv.to_array(), sin.to_array(), cos.to_array());
            for l in 0..$n {
                if fallback & (1 << l) != 0 {
                    (sin[l], cos[l]) = libm::sincos(x[l]);
                }
            }
            ($f::new(sin), $f::new(cos))
        }
    };
}

sin_cos_lanes!(
    /// [`sin_cos2`] lane by lane on a vector: `(sin x, cos x)`, each lane bit for bit
    /// [`libm::sincos`].
    sin_cos_x2,
    f64x2,
    i64x2,
    2
);

sin_cos_lanes!(
    /// [`sin_cos_x2`] on four lanes.
    sin_cos_x4,
    f64x4,
    i64x4,
    4
);

/// [`sin_cos_x2`] on [`F64x4A`]: `(sin x, cos x)`, each lane bit for bit
/// [`libm::sincos`]. The same operations as the vector code above, with the selections and
/// the quadrant's sign flips lane by lane on the bits, so that the compiler vectorises all
/// of it for the code it is inlined into (the AVX2 copy of the four-lane code).
#[inline(always)]
pub fn sin_cos_x4a(xv: F64x4A) -> (F64x4A, F64x4A) {
    let c = F64x4A::splat;
    let tmp = xv * c(INV_PIO2) + c(TO_INT);
    let k = tmp - c(TO_INT);
    let r = xv - k * c(PIO2_1);
    let w = k * c(PIO2_1T);
    let y0 = r - w;
    let y1 = (r - y0) - w;
    let (ax, ay0) = (xv.abs(), y0.abs());
    let ax_small = ax * c(1.0 / 32768.0);
    let fallback: [bool; 4] = std::array::from_fn(|l| {
        (ay0.0[l] > FRAC_PI_4 - 1e-5) | (ay0.0[l] < ax_small.0[l]) | (ax.0[l] < 1.0 / 67_108_864.0)
    });
    let z = y0 * y0;
    let w = z * z;
    let rs = c(S2) + z * (c(S3) + z * c(S4)) + z * w * (c(S5) + z * c(S6));
    let v = z * y0;
    let s_tail = y0 - ((z * (c(0.5) * y1 - v * rs) - y1) - v * c(S1));
    let s_plain = y0 + v * (c(S1) + z * rs);
    let s = F64x4A(std::array::from_fn(|l| {
        if k.0[l] == 0.0 {
            s_plain.0[l]
        } else {
            s_tail.0[l]
        }
    }));
    let rc = z * (c(C1) + z * (c(C2) + z * c(C3))) + w * w * (c(C4) + z * (c(C5) + z * c(C6)));
    let hz = c(0.5) * z;
    let wc = c(1.0) - hz;
    let cc = wc + (((c(1.0) - wc) - hz) + (z * rc - y0 * y1));
    // Quadrant q = k mod 4, the low bits of `tmp`, as in the vector code.
    let q: [u64; 4] = tmp.0.map(f64::to_bits);
    let quadrant = |l: usize, a: F64x4A, b: F64x4A, flip: u64| {
        let v = if q[l] & 1 != 0 { a.0[l] } else { b.0[l] };
        f64::from_bits(v.to_bits() ^ flip)
    };
    let mut sin = std::array::from_fn(|l| quadrant(l, cc, s, (q[l] & 2) << 62));
    let mut cos = std::array::from_fn(|l| quadrant(l, s, cc, (q[l].wrapping_add(1) & 2) << 62));
    if fallback.contains(&true) {
        for l in 0..4 {
            if fallback[l] {
                (sin[l], cos[l]) = libm::sincos(xv.0[l]);
            }
        }
    }
    (F64x4A(sin), F64x4A(cos))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same(x: [f64; 2]) {
        let got = sin_cos2(x);
        for l in 0..2 {
            let want = libm::sincos(x[l]);
            assert!(
                got[l].0.to_bits() == want.0.to_bits() && got[l].1.to_bits() == want.1.to_bits(),
                "x = {:e} ({:#x}): got {:?}, libm {:?}",
                x[l],
                x[l].to_bits(),
                got[l],
                want
            );
        }
    }

    /// A small xorshift generator, so that the test needs no dependency and is the same on
    /// every run.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
        fn unit(&mut self) -> f64 {
            (self.next() >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn test_matches_libm_on_gait_angles() {
        // Uniform in [−8π, 8π]: every branch of the reduction, both signs.
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let span = 8.0 * std::f64::consts::PI;
        for _ in 0..1_000_000 {
            same([
                (2.0 * rng.unit() - 1.0) * span,
                (2.0 * rng.unit() - 1.0) * span,
            ]);
        }
    }

    #[test]
    fn test_four_lanes_match_libm() {
        // Gait angles, every magnitude, the branch points' neighbourhoods and the specials,
        // four at a time, each lane against `libm` bit for bit.
        let mut rng = Rng(0x5851_f42d_4c95_7f2d);
        let mut xs: Vec<f64> = (0..400_000)
            .map(|k| {
                let m = if k % 2 == 0 {
                    (2.0 * rng.unit() - 1.0) * 8.0 * std::f64::consts::PI
                } else {
                    (2.0f64).powf(80.0 * rng.unit() - 40.0)
                };
                if rng.next() & 1 == 0 {
                    m
                } else {
                    -m
                }
            })
            .collect();
        for j in 0..=32 {
            let p = j as f64 * std::f64::consts::FRAC_PI_4;
            xs.extend(
                (-2000i64..=2000).map(|d| f64::from_bits((p.to_bits() as i64 + d).max(0) as u64)),
            );
        }
        xs.extend([
            0.0,
            -0.0,
            5e-324,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            1e22,
        ]);
        let eq = |u: f64, v: f64| u.to_bits() == v.to_bits() || (u.is_nan() && v.is_nan());
        for x in xs.chunks(4) {
            let x4: [f64; 4] = std::array::from_fn(|l| x[l % x.len()]);
            let (s, c) = sin_cos_x4(f64x4::new(x4));
            let (sa, ca) = sin_cos_x4a(F64x4A::new(x4));
            for l in 0..4 {
                let (ws, wc) = libm::sincos(x4[l]);
                assert!(
                    eq(s.to_array()[l], ws) && eq(c.to_array()[l], wc),
                    "x = {:e} ({:#x})",
                    x4[l],
                    x4[l].to_bits()
                );
                assert!(
                    eq(sa.to_array()[l], ws) && eq(ca.to_array()[l], wc),
                    "F64x4A: x = {:e} ({:#x})",
                    x4[l],
                    x4[l].to_bits()
                );
            }
        }
    }

    #[test]
    fn test_matches_libm_at_every_magnitude() {
        // Log-uniform magnitudes from 2⁻⁴⁰ to 2⁴⁰ (tiny arguments, the general path and
        // the fallback for large ones), random signs.
        let mut rng = Rng(0x2545_f491_4f6c_dd1d);
        for _ in 0..1_000_000 {
            let mut x = [0.0; 2];
            for v in &mut x {
                let m = (2.0f64).powf(80.0 * rng.unit() - 40.0);
                *v = if rng.next() & 1 == 0 { m } else { -m };
            }
            same(x);
        }
    }

    #[test]
    fn test_matches_libm_near_the_branch_points() {
        // Within a few thousand ulps of j·π/4 (where the reduction switches its multiple,
        // or cancels) and of fdlibm's high-word thresholds, for j up to 32.
        let mut points: Vec<f64> = (0..=32)
            .map(|j| j as f64 * std::f64::consts::FRAC_PI_4)
            .collect();
        for hi in [
            0x3e46_a09e_u64,
            0x3fe9_21fb,
            0x4002_d97c,
            0x400f_6a7a,
            0x4012_d97c,
            0x4015_fdbc,
            0x4019_21fb,
            0x401c_463b,
            0x4139_21fb,
        ] {
            points.push(f64::from_bits(hi << 32));
            points.push(f64::from_bits((hi << 32) | 0xffff_ffff));
        }
        let mut rng = Rng(0x1234_5678_9abc_def1);
        for p in points {
            for d in -3000i64..=3000 {
                let a = f64::from_bits((p.to_bits() as i64 + d * 1_000_003).max(0) as u64);
                let b = f64::from_bits((p.to_bits() as i64 + d).max(0) as u64);
                same([a, -b]);
                same([-a, b]);
            }
            // And a band of about 2⁻¹⁵ relative around each point (the second round).
            for _ in 0..20_000 {
                let e = (2.0 * rng.unit() - 1.0) * 3e-5 * p.abs().max(1e-300);
                same([p + e, -(p - e)]);
            }
        }
    }

    #[test]
    fn test_special_values_match_libm() {
        let specials = [
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            5e-324,
            1e-300,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            1e22,
        ];
        for &a in &specials {
            for &b in &specials {
                let got = sin_cos2([a, b]);
                for (g, x) in got.iter().zip([a, b]) {
                    let want = libm::sincos(x);
                    // NaN compares by kind, not by payload.
                    let eq =
                        |u: f64, v: f64| u.to_bits() == v.to_bits() || (u.is_nan() && v.is_nan());
                    assert!(
                        eq(g.0, want.0) && eq(g.1, want.1),
                        "x = {x}: {g:?} vs {want:?}"
                    );
                }
            }
        }
    }
}
