//! Bracketing scalar root finder used for event location (and available to callers).
//!
//! One implementation serves every event of both solvers: the Illinois variant of regula
//! falsi, safeguarded by bisection. Illinois was preferred over Brent's method because it
//! keeps a true bracket `[a, b]` at every iteration, so the returned point can be chosen on a
//! known side of the root — the side where the sign change has already happened. An event
//! state placed there cannot re-trigger the same crossing when the integration is resumed
//! from it.

/// Iteration cap; with a forced bisection at least every fourth iteration the bracket of
/// any step shrinks to adjacent floats well before this.
const MAX_ITER: usize = 200;

/// Finds a root of `f` in the bracket between `a` and `b` (either order), given
/// `fa = f(a)` and `fb = f(b)` of opposite signs (or one of them zero).
///
/// Returns a point `t` within `t_tol` (same units as `a`, `b`) of a sign change of `f` such
/// that `f(t)` is zero or has the sign of `fb`: the crossing from `a`'s side to `b`'s side has
/// happened at `t`. Iteration also ends when the bracket shrinks to adjacent floating-point
/// numbers, so `t_tol = 0` asks for full precision.
///
/// `f` is called only at interior points of the bracket. Degenerate input does not panic:
/// if `fa == 0` the result is `a`, if `fb == 0` it is `b`; if `fa` and `fb` do not bracket a
/// sign change (same sign or NaN), the end point with the smaller `|f|` is returned (`b` if
/// that is undecidable). If `f` returns NaN at an interior point, the current `b` is returned.
///
/// ```text
/// Illinois step:  c = (a·fb − b·fa)/(fb − fa);
///                 the end point kept twice in a row has its stored f halved.
/// ```
///
/// ## Reference
///
/// M. Dowell, P. Jarratt, "A modified regula falsi method for computing the root of an
/// equation", BIT 11 (1971) 168–174; Hairer–Nørsett–Wanner, *Solving ODEs I*, sec. II.6
/// (dense output for event location).
pub fn find_root<F: FnMut(f64) -> f64>(
    mut f: F,
    a: f64,
    b: f64,
    fa: f64,
    fb: f64,
    t_tol: f64,
) -> f64 {
    if fa == 0.0 {
        return a;
    }
    if fb == 0.0 {
        return b;
    }
    let pos_b = fb > 0.0;
    if !((fa > 0.0 && fb < 0.0) || (fa < 0.0 && pos_b)) {
        // No bracket: fall back to the better end point.
        return if fa.abs() < fb.abs() { a } else { b };
    }
    let (mut a, mut b, mut fa, mut fb) = (a, b, fa, fb);
    // Which end was replaced in the previous iteration: -1 = b, +1 = a, 0 = none yet.
    let mut last = 0i8;
    let mut stalls = 0u8;
    let mut width = (b - a).abs();
    for _ in 0..MAX_ITER {
        if width <= t_tol {
            break;
        }
        let mid = 0.5 * (a + b);
        let mut c = (a * fb - b * fa) / (fb - fa);
        // Secant point must lie strictly inside (false for NaN too); otherwise, or when
        // Illinois stalls, bisect.
        let inside = (c - a) * (c - b) < 0.0;
        if stalls >= 3 || !inside {
            c = mid;
            stalls = 0;
        }
        if c == a || c == b {
            // a and b are adjacent floats
            break;
        }
        let fc = f(c);
        if fc == 0.0 {
            return c;
        }
        if fc.is_nan() {
            break;
        }
        if (fc > 0.0) == pos_b {
            b = c;
            fb = fc;
            if last == -1 {
                fa *= 0.5;
            }
            last = -1;
        } else {
            a = c;
            fa = fc;
            if last == 1 {
                fb *= 0.5;
            }
            last = 1;
        }
        let new_width = (b - a).abs();
        if new_width > 0.5 * width {
            stalls += 1;
        } else {
            stalls = 0;
        }
        width = new_width;
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_find_root_cubic_to_tolerance() {
        let mut calls = 0;
        let r = find_root(
            |x| {
                calls += 1;
                x * x * x - 2.0
            },
            0.0,
            2.0,
            -2.0,
            6.0,
            1e-14,
        );
        let exact = 2f64.cbrt();
        assert!(
            (r - exact).abs() <= 1e-14,
            "r = {r}, |err| must be <= 1e-14"
        );
        assert!(r >= exact - 1e-15, "result on b's (positive) side");
        assert!(calls < 40, "calls = {calls}");
    }

    #[test]
    fn test_find_root_returns_b_side() {
        // falling crossing at pi/2, b side negative
        for &tol in &[1e-3, 1e-8, 1e-13, 0.0] {
            let r = find_root(f64::cos, 1.0, 2.0, 1f64.cos(), 2f64.cos(), tol);
            assert!(r.cos() <= 0.0, "cos(r) must be <= 0 at tol {tol}");
            assert!((r - std::f64::consts::FRAC_PI_2).abs() <= tol.max(1e-15));
        }
    }

    #[test]
    fn test_find_root_reversed_bracket() {
        let r = find_root(|x| x - 0.25, 1.0, 0.0, 0.75, -0.25, 1e-15);
        assert!((r - 0.25).abs() <= 1e-15);
        assert!(r <= 0.25, "b side (below the root)");
    }

    #[test]
    fn test_find_root_degenerate_input() {
        assert_eq!(find_root(|x| x, 0.0, 1.0, 0.0, 1.0, 1e-12), 0.0);
        assert_eq!(find_root(|x| x - 1.0, 0.0, 1.0, -1.0, 0.0, 1e-12), 1.0);
        assert_eq!(find_root(|x| x + 1.0, 0.0, 1.0, 1.0, 2.0, 1e-12), 0.0);
        assert_eq!(find_root(|x| x, 0.0, 1.0, f64::NAN, 1.0, 1e-12), 1.0);
    }

    #[test]
    fn test_find_root_flat_function_uses_bisection() {
        // x^9 is very flat near 0: plain regula falsi crawls; the safeguard must not.
        let mut calls = 0;
        let r = find_root(
            |x: f64| {
                calls += 1;
                x.powi(9) - 1e-9
            },
            -1.0,
            1.5,
            -1.0 - 1e-9,
            1.5f64.powi(9) - 1e-9,
            1e-13,
        );
        assert!((r - 0.1).abs() <= 1e-12, "r = {r}");
        assert!(calls <= MAX_ITER, "calls = {calls}");
    }
}
