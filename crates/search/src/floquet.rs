//! Floquet multipliers: the eigenvalues of a gait's linearised return map, and what they
//! say about its stability.
//!
//! A gait is a fixed point x* = P(x*) of a return map P (a step map, or the full cycle of a
//! collisionless gait under its grab rule). Its multipliers are the eigenvalues of ∂P/∂x at
//! x*; small perturbations grow by the largest modulus per cycle, so the gait is
//! asymptotically stable when every multiplier lies inside the unit circle. Some
//! multipliers say nothing about the gait but about the coordinates the map is written in
//! (the zero that a section's own constraint gives in the full state): those are *trivial*
//! and named, and the stability verdict leaves them out.
//!
//! ## Reference
//! Guckenheimer & Holmes, *Nonlinear Oscillations, Dynamical Systems, and Bifurcations of
//! Vector Fields*, Springer 1983, §1.5 (Poincaré maps) and §3.5 (local bifurcations of maps).

use nalgebra::DMatrix;

/// One Floquet multiplier.
#[derive(Debug, Clone, PartialEq)]
pub struct Multiplier {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
    /// Why this multiplier is trivial (a property of the coordinates, not of the gait),
    /// or `None` for a multiplier that counts.
    pub trivial: Option<String>,
}

impl Multiplier {
    /// Modulus |λ|.
    pub fn modulus(&self) -> f64 {
        self.re.hypot(self.im)
    }
}

/// Stability of a gait from its non-trivial multipliers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stability {
    /// Every counted multiplier has modulus below 1 − tolerance.
    Stable,
    /// Some counted multiplier has modulus above 1 + tolerance.
    Unstable,
    /// The largest counted modulus is within the tolerance of 1.
    Neutral,
}

impl Stability {
    /// The word used in tables and JSON: `stable`, `unstable` or `neutral`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Stable => "stable",
            Self::Unstable => "unstable",
            Self::Neutral => "neutral",
        }
    }
}

/// The multipliers of one gait and the return map they belong to.
#[derive(Debug, Clone, PartialEq)]
pub struct Floquet {
    /// Every eigenvalue of ∂P/∂x, largest modulus first.
    pub multipliers: Vec<Multiplier>,
    /// The return map they belong to, in words (for example "step map on the section
    /// just after heel strike", or the grab rule of a full cycle).
    pub rule: String,
}

impl Floquet {
    /// The multipliers of the square matrix `jac` (n×n, row-major), sorted by modulus,
    /// largest first (ties: larger real part, then larger imaginary part first), none
    /// marked trivial.
    ///
    /// # Errors
    /// A message when `jac` is not square or holds a non-finite entry.
    pub fn from_jacobian(jac: &[f64], n: usize, rule: impl Into<String>) -> Result<Self, String> {
        if jac.len() != n * n || n == 0 {
            return Err(format!(
                "a return map's Jacobian must be square and non-empty: {} entries for n = {n}",
                jac.len()
            ));
        }
        if let Some(i) = jac.iter().position(|v| !v.is_finite()) {
            return Err(format!(
                "the return map's Jacobian has a non-finite entry ({} at row {}, column {})",
                jac[i],
                i / n,
                i % n
            ));
        }
        let m = DMatrix::from_row_slice(n, n, jac);
        let mut multipliers: Vec<Multiplier> = m
            .complex_eigenvalues()
            .iter()
            .map(|z| Multiplier {
                re: z.re,
                im: z.im,
                trivial: None,
            })
            .collect();
        multipliers.sort_by(|a, b| {
            b.modulus()
                .total_cmp(&a.modulus())
                .then(b.re.total_cmp(&a.re))
                .then(b.im.total_cmp(&a.im))
        });
        Ok(Self {
            multipliers,
            rule: rule.into(),
        })
    }

    /// Marks the multiplier nearest to `value` (real) as trivial with `reason`, if one lies
    /// within `tol` of it and is not marked yet; returns true if and only if one was marked.
    pub fn mark_trivial(&mut self, value: f64, tol: f64, reason: &str) -> bool {
        let best = self
            .multipliers
            .iter_mut()
            .filter(|m| m.trivial.is_none())
            .map(|m| {
                let d = (m.re - value).hypot(m.im);
                (d, m)
            })
            .filter(|(d, _)| *d <= tol)
            .min_by(|a, b| a.0.total_cmp(&b.0));
        match best {
            Some((_, m)) => {
                m.trivial = Some(reason.to_owned());
                true
            }
            None => false,
        }
    }

    /// The largest modulus among the counted (non-trivial) multipliers; 0 when all are
    /// trivial.
    pub fn max_modulus(&self) -> f64 {
        self.counted().map(Multiplier::modulus).fold(0.0, f64::max)
    }

    /// The counted (non-trivial) multipliers, largest modulus first.
    pub fn counted(&self) -> impl Iterator<Item = &Multiplier> {
        self.multipliers.iter().filter(|m| m.trivial.is_none())
    }

    /// Stability from the largest counted modulus, with `tol` the band around 1 called
    /// neutral.
    pub fn stability(&self, tol: f64) -> Stability {
        let r = self.max_modulus();
        if r > 1.0 + tol {
            Stability::Unstable
        } else if r < 1.0 - tol {
            Stability::Stable
        } else {
            Stability::Neutral
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_times_contraction_has_a_complex_pair_of_its_modulus() {
        // 0.8 × rotation by 0.3 rad: eigenvalues 0.8 e^{±0.3i}.
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let jac = [0.8 * c, -0.8 * s, 0.8 * s, 0.8 * c];
        let f = Floquet::from_jacobian(&jac, 2, "test").unwrap();
        assert_eq!(f.multipliers.len(), 2);
        for m in &f.multipliers {
            assert!((m.modulus() - 0.8).abs() < 1e-14, "{m:?}");
            assert!((m.im.abs() - 0.8 * s).abs() < 1e-14, "{m:?}");
        }
        assert!(
            f.multipliers[0].im > 0.0,
            "ties put +im first: {:?}",
            f.multipliers
        );
        assert_eq!(f.stability(1e-9), Stability::Stable);
    }

    #[test]
    fn sorted_by_modulus_and_trivial_ones_do_not_count() {
        // Upper triangular: eigenvalues on the diagonal.
        let jac = [0.5, 3.0, 1.0, 0.0, -1.5, 2.0, 0.0, 0.0, 0.0];
        let mut f = Floquet::from_jacobian(&jac, 3, "test").unwrap();
        let mods: Vec<f64> = f.multipliers.iter().map(|m| m.re).collect();
        assert_eq!(mods, vec![-1.5, 0.5, 0.0]);
        assert_eq!(f.stability(1e-9), Stability::Unstable);
        assert!(f.mark_trivial(0.0, 1e-12, "section"));
        assert!(!f.mark_trivial(0.0, 1e-12, "section"), "already marked");
        assert!(!f.mark_trivial(1.0, 1e-3, "none near 1"));
        assert_eq!(f.multipliers[2].trivial.as_deref(), Some("section"));
        assert_eq!(f.max_modulus(), 1.5);
        // Only the trivial multiplier above 1: the rest decide.
        let mut g = Floquet::from_jacobian(&[2.0, 0.0, 0.0, 0.25], 2, "t").unwrap();
        assert!(g.mark_trivial(2.0, 1e-12, "coordinates"));
        assert_eq!(g.stability(1e-9), Stability::Stable);
        let h = Floquet::from_jacobian(&[1.0 + 1e-12], 1, "t").unwrap();
        assert_eq!(h.stability(1e-9), Stability::Neutral);
    }

    #[test]
    fn refuses_bad_jacobians() {
        assert!(Floquet::from_jacobian(&[1.0, 2.0, 3.0], 2, "t")
            .unwrap_err()
            .contains("square"));
        let e = Floquet::from_jacobian(&[1.0, f64::NAN, 0.0, 1.0], 2, "t").unwrap_err();
        assert!(e.contains("row 0, column 1"), "{e}");
    }
}
