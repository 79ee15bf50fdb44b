//! Borrowed views of the continuous extension (dense output) of one accepted step.
//!
//! Both pairs store, per state component, the coefficients of a polynomial in the normalised
//! time `θ = (t − t_old)/h` written in Hairer's alternating nested form
//!
//! ```text
//! y(θ) = c0 + θ(c1 + (1−θ)(c2 + θ(c3 + (1−θ)(c4 + θ(c5 + (1−θ)(c6 + θ c7))))))
//! ```
//!
//! with 5 coefficients for `DOPRI5` (`CONTD5`, order 4) and 8 for `DOP853` (`CONTD8`,
//! order 7). `Radau5` stores instead the 4 coefficients of its collocation polynomial
//! (`CONTR5`, degree 3) in Newton form about the step end, with `s = θ − 1`:
//!
//! ```text
//! y(s) = c0 + s(c1 + (s − c2 + 1)(c2' + (s − c1 + 1) c3)),   c1, c2 = (4 ∓ √6)/10
//! ```
//!
//! [`Interpolant`] names the form, and this module owns the evaluation of each: the solvers
//! fill the coefficients and depend on this module, never the other way round. The
//! coefficients are laid out component-major (`coeffs[i*M + j]`) so that one component's
//! polynomial is contiguous, which serves both the all-components evaluation and the
//! single-component one used inside event location.

/// Node `c1 = (4 − √6)/10` of Radau IIA (the nodes are `c1 < c2 < c3 = 1`).
pub(crate) const RADAU_C1: f64 = 0.155_051_025_721_682_2;
/// Node `c2 = (4 + √6)/10` of Radau IIA.
pub(crate) const RADAU_C2: f64 = 0.644_948_974_278_317_8;

/// The form of the continuous extension of a step, one per method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Interpolant {
    /// Shampine's continuous extension of `DOPRI5` (`CONTD5`): Hairer's nested form with 5
    /// coefficients, order 4.
    Dopri5,
    /// The continuous extension of `DOP853` (`CONTD8`): nested form with 8 coefficients,
    /// order 7.
    Dop853,
    /// The collocation polynomial of Radau IIA (`CONTR5`): 4 coefficients in Newton form
    /// about the step end, degree 3.
    Radau5,
}

impl Interpolant {
    /// Coefficients per state component.
    #[inline]
    pub(crate) const fn n_coef(self) -> usize {
        match self {
            Interpolant::Dopri5 => 5,
            Interpolant::Dop853 => 8,
            Interpolant::Radau5 => 4,
        }
    }

    /// Order of the interpolant inside the step.
    #[inline]
    const fn order(self) -> usize {
        match self {
            Interpolant::Dopri5 => 4,
            Interpolant::Dop853 => 7,
            Interpolant::Radau5 => 3,
        }
    }
}

/// Why a dense-output evaluation was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum InterpolationError {
    /// The requested time lies outside the step's span (beyond a rounding slack).
    #[error("time {t} lies outside the step [{t_start}, {t_end}]")]
    TimeOutsideStep {
        /// Requested time (s).
        t: f64,
        /// Start of the step (s).
        t_start: f64,
        /// End of the step (s).
        t_end: f64,
    },
    /// The output slice has the wrong length.
    #[error("dimension mismatch: expected {expected}, found {found}")]
    DimensionMismatch {
        /// State dimension.
        expected: usize,
        /// Length of the slice supplied.
        found: usize,
    },
}

/// The interpolant of one accepted step, valid on `[t_start, t_end]`.
///
/// Obtained from `dense()` on a solver, or passed to a [`StepObserver`](super::StepObserver).
/// It borrows the solver's coefficient storage, so it is free to create and copy.
#[derive(Debug, Clone, Copy)]
pub struct DenseStep<'a> {
    /// Start of the polynomial's parametrisation (s).
    t_old: f64,
    /// Step size of the polynomial's parametrisation (s); 0 for a degenerate view.
    h: f64,
    t_start: f64,
    t_end: f64,
    dim: usize,
    /// The form of the polynomial of each component.
    form: Interpolant,
    coeffs: &'a [f64],
}

impl<'a> DenseStep<'a> {
    /// Builds a view; `coeffs` must hold `dim * form.n_coef()` values, component-major.
    pub(crate) fn new(
        t_old: f64,
        h: f64,
        t_end: f64,
        dim: usize,
        form: Interpolant,
        coeffs: &'a [f64],
    ) -> Self {
        debug_assert_eq!(coeffs.len(), dim * form.n_coef());
        Self {
            t_old,
            h,
            t_start: t_old,
            t_end,
            dim,
            form,
            coeffs,
        }
    }

    /// The same interpolant, viewed only up to `t_end` (s).
    pub(crate) fn truncated(mut self, t_end: f64) -> Self {
        self.t_end = t_end;
        self
    }

    /// Start time (s) of the span this view covers.
    #[inline]
    #[must_use]
    pub fn t_start(&self) -> f64 {
        self.t_start
    }

    /// End time (s) of the span this view covers (the event time for a view truncated at an
    /// event).
    #[inline]
    #[must_use]
    pub fn t_end(&self) -> f64 {
        self.t_end
    }

    /// State dimension.
    #[inline]
    #[must_use]
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Order of the interpolant: 4 for DOPRI5, 7 for DOP853, 3 for Radau IIA (the
    /// collocation polynomial; the step end itself is of order 5).
    #[inline]
    #[must_use]
    pub fn order(&self) -> usize {
        self.form.order()
    }

    /// Returns true if and only if `t` (s) lies in `[t_start, t_end]` up to a rounding slack
    /// of a few ulps of the span's end points.
    #[inline]
    #[must_use]
    pub fn contains(&self, t: f64) -> bool {
        let slack = 16.0
            * f64::EPSILON
            * (self.t_start.abs().max(self.t_end.abs()) + (self.t_end - self.t_start));
        t >= self.t_start - slack && t <= self.t_end + slack
    }

    #[inline]
    fn theta(&self, t: f64) -> f64 {
        if self.h == 0.0 {
            0.0
        } else {
            (t - self.t_old) / self.h
        }
    }

    /// Writes the interpolated state at time `t` (s) into `y` (length [`dim`](Self::dim)).
    ///
    /// # Errors
    ///
    /// [`InterpolationError::DimensionMismatch`] if `y` has the wrong length,
    /// [`InterpolationError::TimeOutsideStep`] if `t` is NaN or outside
    /// `[t_start, t_end]` beyond a rounding slack.
    pub fn eval_to(&self, t: f64, y: &mut [f64]) -> Result<(), InterpolationError> {
        if y.len() != self.dim {
            return Err(InterpolationError::DimensionMismatch {
                expected: self.dim,
                found: y.len(),
            });
        }
        if !self.contains(t) {
            return Err(InterpolationError::TimeOutsideStep {
                t,
                t_start: self.t_start,
                t_end: self.t_end,
            });
        }
        self.eval_unchecked(t, y);
        Ok(())
    }

    /// Allocating form of [`eval_to`](Self::eval_to).
    ///
    /// # Errors
    ///
    /// As [`eval_to`](Self::eval_to).
    pub fn eval(&self, t: f64) -> Result<Vec<f64>, InterpolationError> {
        let mut y = vec![0.0; self.dim];
        self.eval_to(t, &mut y)?;
        Ok(y)
    }

    /// Interpolates all components at `t` without checks (`y.len() == dim` is assumed).
    #[inline]
    pub(crate) fn eval_unchecked(&self, t: f64, y: &mut [f64]) {
        let s = self.theta(t);
        match self.form {
            Interpolant::Dop853 => eval_all::<8>(self.coeffs, s, y, poly::<8>),
            Interpolant::Dopri5 => eval_all::<5>(self.coeffs, s, y, poly::<5>),
            Interpolant::Radau5 => eval_all::<4>(self.coeffs, s, y, collocation_poly),
        }
    }

    /// Component `i` of the interpolated state at `t` (s), without any check of `t`; for hot
    /// loops (root finding, plotting) where the caller already knows `t` is in the span.
    ///
    /// # Panics
    ///
    /// If `i ≥ dim`.
    #[inline]
    #[must_use]
    pub fn eval_component(&self, t: f64, i: usize) -> f64 {
        let s = self.theta(t);
        match self.form {
            Interpolant::Dop853 => poly::<8>(self.component_coeffs::<8>(i), s),
            Interpolant::Dopri5 => poly::<5>(self.component_coeffs::<5>(i), s),
            Interpolant::Radau5 => collocation_poly(self.component_coeffs::<4>(i), s),
        }
    }
}

impl DenseStep<'_> {
    /// The form of the interpolant.
    #[inline]
    pub(crate) fn form(&self) -> Interpolant {
        self.form
    }

    /// The coefficients of component `i`; `M` must equal the form's
    /// [`n_coef`](Interpolant::n_coef).
    ///
    /// # Panics
    ///
    /// If `i ≥ dim` or `M` is not the number of coefficients.
    #[inline]
    pub(crate) fn component_coeffs<const M: usize>(&self, i: usize) -> &[f64; M] {
        self.coeffs[i * M..(i + 1) * M]
            .try_into()
            .expect("invariant: M coefficients per component")
    }

    /// Time (s) at the normalised position `s` of the step, `t_start` at 0 and `t_end`
    /// at 1 exactly.
    #[inline]
    pub(crate) fn time_at(&self, s: f64) -> f64 {
        if s == 1.0 {
            self.t_end
        } else {
            self.t_start + (self.t_end - self.t_start) * s
        }
    }
}

/// The coefficients in the Bernstein basis of degree `M − 1` on θ ∈ [0, 1] of the nested
/// form evaluated by [`poly`], so that the polynomial lies within the range of the
/// returned values over the whole step (convex hull property).
///
/// The nested form is evaluated from the inside out in Bernstein arithmetic: for a
/// polynomial of degree d with coefficients b,
///
/// ```text
/// θ·p      has  b'_k = k/(d+1) · b_{k−1}        (degree d+1)
/// (1−θ)·p  has  b'_k = (d+1−k)/(d+1) · b_k
/// c + p    has  b'_k = c + b_k                  (the basis sums to one)
/// ```
///
/// ## Reference
///
/// R. T. Farouki, V. T. Rajan, "On the numerical condition of polynomials in Bernstein
/// form", Comput. Aided Geom. Des. 4 (1987) 191–216.
///
/// The map is linear in `c`; it is applied as a matrix built at compile time by the
/// recurrence above ([`bernstein_matrix`]), so that a step's conversion is a few dozen
/// multiply-adds with no divisions or branches (as a loop, it was a tenth of a two-link
/// half-map).
#[inline(always)]
pub(crate) fn bernstein<const M: usize>(c: &[f64; M]) -> [f64; M] {
    let t = const { bernstein_matrix::<M>() };
    let mut b = [0.0; M];
    for (bi, row) in b.iter_mut().zip(&t) {
        for (tk, ck) in row.iter().zip(c) {
            *bi += tk * ck;
        }
    }
    b
}

/// The matrix of [`bernstein`]: column k is the recurrence applied to the k-th unit vector.
const fn bernstein_matrix<const M: usize>() -> [[f64; M]; M] {
    let mut t = [[0.0; M]; M];
    let mut col = 0;
    while col < M {
        let mut c = [0.0; M];
        c[col] = 1.0;
        let b = bernstein_recurrence(&c);
        let mut row = 0;
        while row < M {
            t[row][col] = b[row];
            row += 1;
        }
        col += 1;
    }
    t
}

/// The inside-out evaluation of the nested form in Bernstein arithmetic (see
/// [`bernstein`]), as a `const fn`.
const fn bernstein_recurrence<const M: usize>(c: &[f64; M]) -> [f64; M] {
    let mut b = [0.0; M];
    b[0] = c[M - 1];
    let mut d = 0;
    let mut j = M - 1;
    while j > 0 {
        let dn = (d + 1) as f64;
        if j % 2 == 1 {
            let mut k = d + 1;
            while k >= 1 {
                b[k] = k as f64 / dn * b[k - 1];
                k -= 1;
            }
            b[0] = 0.0;
        } else {
            b[d + 1] = 0.0;
            let mut k = 0;
            while k <= d {
                b[k] *= (d + 1 - k) as f64 / dn;
                k += 1;
            }
        }
        d += 1;
        j -= 1;
        let mut k = 0;
        while k <= d {
            b[k] += c[j];
            k += 1;
        }
    }
    b
}

#[inline(always)]
fn eval_all<const M: usize>(
    coeffs: &[f64],
    s: f64,
    y: &mut [f64],
    p: impl Fn(&[f64; M], f64) -> f64,
) {
    for (c, yi) in coeffs.chunks_exact(M).zip(y.iter_mut()) {
        *yi = p(c.try_into().expect("invariant: chunk of M"), s);
    }
}

/// The collocation polynomial of Radau IIA at `θ = (t − t_old)/h` from its coefficients
/// (`CONTR5`).
#[inline(always)]
pub(crate) fn collocation_poly(c: &[f64; 4], theta: f64) -> f64 {
    const C1M1: f64 = RADAU_C1 - 1.0;
    const C2M1: f64 = RADAU_C2 - 1.0;
    let s = theta - 1.0;
    c[0] + s * (c[1] + (s - C2M1) * (c[2] + (s - C1M1) * c[3]))
}

/// Hairer's nested form: the multiplier of `c_j` alternates θ, 1−θ, θ, … from `j = 1`.
#[inline(always)]
fn poly<const M: usize>(c: &[f64; M], s: f64) -> f64 {
    let s1 = 1.0 - s;
    let mut acc = c[M - 1];
    let mut j = M - 1;
    while j > 0 {
        // multiplier of c_j is θ when j is odd, 1−θ when j is even
        let w = if j % 2 == 1 { s } else { s1 };
        j -= 1;
        acc = c[j] + w * acc;
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_poly_matches_contd5_form() {
        let c = [1.0, 2.0, 3.0, 4.0, 5.0];
        let s: f64 = 0.3;
        let s1 = 1.0 - s;
        let expect = c[0] + s * (c[1] + s1 * (c[2] + s * (c[3] + s1 * c[4])));
        assert_eq!(poly::<5>(&c, s), expect);
    }

    /// The bound behind the events' fast exclusion: over the step the nested form stays
    /// within Σ_{k≥1} |c_k| of c_0, with equality reachable.
    #[test]
    fn test_nested_form_stays_within_the_sum_of_its_tail() {
        let mut seed: u64 = 12345;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..2000 {
            let c5: [f64; 5] = std::array::from_fn(|_| next());
            let c8: [f64; 8] = std::array::from_fn(|_| next());
            let tail5: f64 = c5[1..].iter().map(|x| x.abs()).sum();
            let tail8: f64 = c8[1..].iter().map(|x| x.abs()).sum();
            for k in 0..=20 {
                let s = f64::from(k) / 20.0;
                assert!((poly::<5>(&c5, s) - c5[0]).abs() <= tail5 * (1.0 + 1e-15));
                assert!((poly::<8>(&c8, s) - c8[0]).abs() <= tail8 * (1.0 + 1e-15));
            }
        }
        // c = (0, 1, 0, 0, 0) reaches the bound at θ = 1
        assert_eq!(poly::<5>(&[0.0, 1.0, 0.0, 0.0, 0.0], 1.0), 1.0);
    }

    #[test]
    fn test_poly_matches_contd8_form() {
        let c = [1.0, -2.0, 3.0, 0.5, 5.0, -6.0, 7.0, 0.25];
        let s: f64 = 0.7;
        let s1 = 1.0 - s;
        let conpar = c[4] + s * (c[5] + s1 * (c[6] + s * c[7]));
        let expect = c[0] + s * (c[1] + s1 * (c[2] + s * (c[3] + s1 * conpar)));
        assert_eq!(poly::<8>(&c, s), expect);
    }

    #[test]
    fn test_bernstein_matches_the_nested_form() {
        let c5 = [1.0, -2.0, 3.0, 0.5, 5.0];
        // closed form of the degree-4 conversion, worked out by hand
        let expect = [
            c5[0],
            c5[0] + c5[1] / 4.0 + c5[2] / 4.0,
            c5[0] + c5[1] / 2.0 + c5[2] / 3.0 + (c5[3] + c5[4]) / 6.0,
            c5[0] + 0.75 * c5[1] + (c5[2] + c5[3]) / 4.0,
            c5[0] + c5[1],
        ];
        for (b, e) in bernstein(&c5).iter().zip(expect) {
            assert!((b - e).abs() <= 1e-15, "{b} vs {e}");
        }
        let c8 = [1.0, -2.0, 3.0, 0.5, 5.0, -6.0, 7.0, 0.25];
        let b8 = bernstein(&c8);
        for s in [0.0f64, 0.1, 0.35, 0.5, 0.8, 1.0] {
            let binom = [1.0, 7.0, 21.0, 35.0, 35.0, 21.0, 7.0, 1.0];
            let v: f64 = (0..8)
                .map(|k| binom[k] * b8[k] * s.powi(k as i32) * (1.0 - s).powi(7 - k as i32))
                .sum();
            assert!((v - poly::<8>(&c8, s)).abs() <= 1e-13, "s = {s}");
        }
    }

    #[test]
    fn test_eval_to_checks_span_and_length() {
        let coeffs = [1.0, 1.0, 0.0, 0.0, 0.0];
        let d = DenseStep::new(1.0, 2.0, 3.0, 1, Interpolant::Dopri5, &coeffs);
        let mut y = [0.0];
        d.eval_to(2.0, &mut y).expect("inside");
        assert_eq!(y[0], 1.5);
        assert!(d.eval_to(3.0 + 1e-15, &mut y).is_ok(), "rounding slack");
        assert_eq!(
            d.eval_to(3.1, &mut y),
            Err(InterpolationError::TimeOutsideStep {
                t: 3.1,
                t_start: 1.0,
                t_end: 3.0
            })
        );
        assert!(d.eval_to(f64::NAN, &mut y).is_err());
        assert_eq!(
            d.eval_to(2.0, &mut [0.0, 0.0]),
            Err(InterpolationError::DimensionMismatch {
                expected: 1,
                found: 2
            })
        );
        let t = d.truncated(2.5);
        assert!(t.eval_to(2.7, &mut y).is_err());
        assert_eq!(t.eval_component(2.7, 0), 1.85);
    }
}
