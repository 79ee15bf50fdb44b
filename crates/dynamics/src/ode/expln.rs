//! `ln` and `exp` of the step-size controller, two lanes at a time.
//!
//! Every attempted step takes one logarithm (of its error) and one exponential (the new
//! step's factor). Through the platform library each is a call through the PLT, one lane at
//! a time, and for two trajectories integrated side by side (`DormandPrince45x2`) they were a
//! tenth of the time. Here both are the `libm` crate's functions (musl's `log` and `exp`,
//! after fdlibm; Sun Microsystems, freely redistributable: the same reductions, polynomials
//! and expression trees, error below 1 ulp) on `f64x2`, inlined, bit for bit: arguments
//! where `libm` takes another path (zero, negative, subnormal, infinite or NaN for `log`;
//! |x| ≤ 2⁻²⁸, |x| > 708, not finite, or x/ln 2 within 10⁻⁹ of a half-integer, where its
//! truncation may round the other way, for `exp`) are handed to `libm` itself lane by lane.
//! The scalar driver calls them with one lane in use, so both drivers compute the same bits.

use wide::bytemuck::cast;
use wide::{f64x2, i64x2};

const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
const INV_LN2: f64 = f64::from_bits(0x3FF7_1547_652B_82FE);
/// `1.5·2⁵²`: adding and subtracting it rounds to the nearest integer, which then sits in the
/// low bits of the sum.
const TO_INT: f64 = 1.5 / f64::EPSILON;

/// The integers `k` (|k| < 2⁵¹) as `f64`.
#[inline(always)]
fn to_f64(k: i64x2) -> f64x2 {
    let t: i64x2 = cast(f64x2::splat(TO_INT));
    cast::<i64x2, f64x2>(k + t) - f64x2::splat(TO_INT)
}

// `__ieee754_log`: the polynomial in s² of (log(1+f) − 2s)/s, s = f/(2+f).
const LG1: f64 = f64::from_bits(0x3FE5_5555_5555_5593);
const LG2: f64 = f64::from_bits(0x3FD9_9999_9997_FA04);
const LG3: f64 = f64::from_bits(0x3FD2_4924_9422_9359);
const LG4: f64 = f64::from_bits(0x3FCC_71C5_1D8E_78AF);
const LG5: f64 = f64::from_bits(0x3FC7_4664_96CB_03DE);
const LG6: f64 = f64::from_bits(0x3FC3_9A09_D078_C69F);
const LG7: f64 = f64::from_bits(0x3FC2_F112_DF3E_5244);

// `__ieee754_exp`: the Remez polynomial of r·(e^r + 1)/(e^r − 1) − 2 in r².
const P1: f64 = f64::from_bits(0x3FC5_5555_5555_553E);
const P2: f64 = f64::from_bits(0xBF66_C16C_16BE_BD93);
const P3: f64 = f64::from_bits(0x3F11_566A_AF25_DE2C);
const P4: f64 = f64::from_bits(0xBEBB_BD41_C5D2_6BF1);
const P5: f64 = f64::from_bits(0x3E66_3769_72BE_A4D0);

/// `ln x` per lane, bit for bit [`libm::log`].
#[inline(always)]
pub(crate) fn ln_x2(x: f64x2) -> f64x2 {
    let bits: i64x2 = cast(x);
    // Normal positive finite x only; the rest goes to `libm::log`.
    let fallback =
        !(x.simd_ge(f64x2::splat(f64::MIN_POSITIVE)) & x.simd_lt(f64x2::splat(f64::INFINITY)));
    // x = 2^k·m with m in [√2/2, √2), by the high word as in musl.
    let hx = ((bits >> 32) & i64x2::splat(0xFFFF_FFFF)) + i64x2::splat(0x3FF0_0000 - 0x3FE6_A09E);
    let k = (hx >> 20) - i64x2::splat(0x3FF);
    let hm = (hx & i64x2::splat(0x000F_FFFF)) + i64x2::splat(0x3FE6_A09E);
    let m: f64x2 = cast((hm << 32) | (bits & i64x2::splat(0xFFFF_FFFF)));
    let f = m - f64x2::ONE;
    let hfsq = f64x2::splat(0.5) * f * f;
    let s = f / (f64x2::splat(2.0) + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (f64x2::splat(LG2) + w * (f64x2::splat(LG4) + w * f64x2::splat(LG6)));
    let t2 = z
        * (f64x2::splat(LG1)
            + w * (f64x2::splat(LG3) + w * (f64x2::splat(LG5) + w * f64x2::splat(LG7))));
    let r = t2 + t1;
    let dk = to_f64(k);
    let out = s * (hfsq + r) + dk * f64x2::splat(LN2_LO) - hfsq + f + dk * f64x2::splat(LN2_HI);
    finish(out, x, fallback, libm::log)
}

/// `e^x` per lane, bit for bit [`libm::exp`].
#[inline(always)]
pub(crate) fn exp_x2(x: f64x2) -> f64x2 {
    let ax = x.abs();
    // x = k·ln2 + r with k = round(x/ln2), except k = 0 up to musl's threshold (just above
    // ln2/2, by the high word 0x3fd62e42).
    let v = x * f64x2::splat(INV_LN2);
    let tmp = v + f64x2::splat(TO_INT);
    let small = ax.simd_lt(f64x2::splat(f64::from_bits(0x3FD6_2E43_0000_0000)));
    let kf = small.bitselect(f64x2::ZERO, tmp - f64x2::splat(TO_INT));
    // Finite |x| in (2⁻²⁸, 708] only (no overflow or subnormal result in the scaling), and
    // not where musl's k = trunc(x/ln2 ± ½) may differ from rounding to nearest (x/ln2 within
    // 10⁻⁹ of a half-integer); the rest (and NaN) goes to `libm::exp`.
    let near_tie = (v - kf).abs().simd_gt(f64x2::splat(0.5 - 1e-9)) & !small;
    let fallback = !(ax.simd_gt(f64x2::splat(f64::from_bits(0x3E30_0000_FFFF_FFFF)))
        & ax.simd_le(f64x2::splat(708.0)))
        | near_tie;
    let hi = x - kf * f64x2::splat(LN2_HI);
    let lo = kf * f64x2::splat(LN2_LO);
    let r = hi - lo;
    let t = r * r;
    let c = r - t
        * (f64x2::splat(P1)
            + t * (f64x2::splat(P2)
                + t * (f64x2::splat(P3) + t * (f64x2::splat(P4) + t * f64x2::splat(P5)))));
    let y = f64x2::ONE + (r * c / (f64x2::splat(2.0) - c) - lo + hi);
    // y·2^k by adding k to the exponent (musl's `scalbn`, exact here): |k| ≤ 1021 and y is
    // in [1/2, 2].
    let k = small.bitselect(
        f64x2::ZERO,
        cast(cast::<f64x2, i64x2>(tmp) - cast::<f64x2, i64x2>(f64x2::splat(TO_INT))),
    );
    let scaled: f64x2 = cast(cast::<f64x2, i64x2>(y) + (cast::<f64x2, i64x2>(k) << 52));
    finish(scaled, x, fallback, libm::exp)
}

/// `v`, with the lanes set in `fallback` replaced by `f` of `x`.
#[inline(always)]
fn finish(v: f64x2, x: f64x2, fallback: f64x2, f: fn(f64) -> f64) -> f64x2 {
    let mask = fallback.to_bitmask();
    if mask == 0 {
        return v;
    }
    let (x, mut v) = (x.to_array(), v.to_array());
    for l in 0..2 {
        if mask & (1 << l) != 0 {
            v[l] = f(x[l]);
        }
    }
    f64x2::new(v)
}

/// [`ln_x2`] of one value.
#[inline(always)]
pub(crate) fn ln(x: f64) -> f64 {
    ln_x2(f64x2::splat(x)).to_array()[0]
}

/// [`exp_x2`] of one value.
#[inline(always)]
pub(crate) fn exp(x: f64) -> f64 {
    exp_x2(f64x2::splat(x)).to_array()[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Rng(u64);
    impl Rng {
        fn unit(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn same(got: f64, want: f64, what: &str, x: f64) {
        assert!(
            got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
            "{what}({x:e} = {:#x}) = {got:e}, libm {want:e}",
            x.to_bits()
        );
    }

    #[test]
    fn ln_is_libm_log() {
        let mut rng = Rng(0x2545_F491_4F6C_DD1D);
        for _ in 0..500_000 {
            // log-uniform over the whole range (subnormals included), and dense near 1
            let a = ((rng.unit() * 2.0 - 1.0) * 1070.0).exp2();
            let b = 1.0 + (rng.unit() * 2.0 - 1.0) * 0.3;
            let got = ln_x2(f64x2::new([a, b])).to_array();
            same(got[0], libm::log(a), "ln", a);
            same(got[1], libm::log(b), "ln", b);
        }
        // around the reduction's switch at √2/2 and every power of two near 1
        for base in [std::f64::consts::FRAC_1_SQRT_2, 0.5, 1.0, 2.0] {
            for d in -2000i64..2000 {
                let x = f64::from_bits(base.to_bits().wrapping_add_signed(d));
                same(ln(x), libm::log(x), "ln", x);
            }
        }
        for x in [
            0.0,
            -0.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            1e-310,
            f64::MIN_POSITIVE,
            1.0,
            f64::MAX,
        ] {
            same(ln(x), libm::log(x), "ln", x);
        }
    }

    #[test]
    fn exp_is_libm_exp() {
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        for _ in 0..500_000 {
            let a = (rng.unit() * 2.0 - 1.0) * 760.0;
            let b = (rng.unit() * 2.0 - 1.0) * 2.0;
            let got = exp_x2(f64x2::new([a, b])).to_array();
            same(got[0], libm::exp(a), "exp", a);
            same(got[1], libm::exp(b), "exp", b);
        }
        // around musl's thresholds and the half-integers of x/ln 2
        let ln2 = std::f64::consts::LN_2;
        let mut edges = vec![
            f64::from_bits(0x3FD6_2E43_0000_0000),
            f64::from_bits(0x3FF0_A2B2_0000_0000),
            f64::from_bits(0x3E30_0000_0000_0000),
            708.0,
        ];
        edges.extend((0..40).map(|h| (h as f64 + 0.5) * ln2));
        for e in edges {
            for sign in [1.0, -1.0] {
                for d in -300i64..300 {
                    let x = sign * f64::from_bits(e.to_bits().wrapping_add_signed(d));
                    same(exp(x), libm::exp(x), "exp", x);
                }
            }
        }
        for x in [
            0.0,
            -0.0,
            1e-30,
            -1e-30,
            709.5,
            -745.0,
            -800.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ] {
            same(exp(x), libm::exp(x), "exp", x);
        }
    }
}
