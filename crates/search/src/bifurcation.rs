//! Local bifurcations along a branch of gaits: where a counted Floquet multiplier crosses
//! the unit circle, what kind of crossing it is, and where it is, located by bisection.
//!
//! Between two branch points the number of counted multipliers outside the unit circle
//! (|λ| > 1) changes exactly when some multiplier crossed it. The kind follows from the one
//! that crossed:
//!
//! ```text
//! fold               one real multiplier through +1   (count changes by 1, λ > 0)
//! period doubling    one real multiplier through −1   (count changes by 1, λ < 0)
//! Neimark–Sacker     a complex pair through |λ| = 1   (count changes by 2, Im λ ≠ 0)
//! ```
//!
//! Which multiplier crossed is read from the count and from the multipliers nearest the
//! circle at both ends of the final bisection bracket, not from following multipliers by
//! their order (which swaps when two are close). When those say different things (two
//! multipliers on the circle at once, a pair on the real axis, more than two changing
//! sides, or a real one on one side and a pair on the other) the bifurcation is reported
//! as [`BifurcationKind::Ambiguous`] with the reason, never guessed. A step over which one
//! multiplier leaves and another enters leaves the count unchanged and is not seen; the
//! continuation's step control keeps the steps short enough that this needs two crossings
//! within one step.
//!
//! ## Reference
//! Kuznetsov, *Elements of Applied Bifurcation Theory*, Springer (3rd ed. 2004), ch. 4
//! (bifurcations of fixed points of maps) and §10.3 (detecting them along a branch).

use crate::floquet::{Floquet, Multiplier};

/// What crossed the unit circle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BifurcationKind {
    /// A real multiplier through +1 (saddle-node: the branch turns back, or another
    /// branch crosses it).
    Fold,
    /// A real multiplier through −1: a gait of twice the period branches off.
    PeriodDoubling,
    /// A complex pair through |λ| = 1: an invariant circle (quasi-periodic gaits).
    NeimarkSacker,
    /// The multipliers do not say which (see [`Bifurcation::note`]).
    Ambiguous,
}

impl BifurcationKind {
    /// The word used in tables and JSON: `fold`, `period_doubling`, `neimark_sacker` or
    /// `ambiguous`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Fold => "fold",
            Self::PeriodDoubling => "period_doubling",
            Self::NeimarkSacker => "neimark_sacker",
            Self::Ambiguous => "ambiguous",
        }
    }
}

/// A located bifurcation.
#[derive(Debug, Clone, PartialEq)]
pub struct Bifurcation {
    /// Its kind.
    pub kind: BifurcationKind,
    /// Index of the last branch point before it.
    pub after_point: usize,
    /// Parameter value at the located point.
    pub p: f64,
    /// Unknowns at the located point.
    pub x: Vec<f64>,
    /// The multipliers at the located point.
    pub floquet: Floquet,
    /// The step length or spacing there, when the map defines one.
    pub spacing: Option<f64>,
    /// Counted multipliers outside the unit circle before and after.
    pub unstable: (usize, usize),
    /// The parameter at the two ends of the last bisection bracket (the located point is
    /// one of them).
    pub bracket: (f64, f64),
    /// Whether the bracket was narrowed to the tolerance (false when the corrector or the
    /// multipliers failed inside it; `note` says why).
    pub located: bool,
    /// Why the kind is ambiguous, or why the bisection stopped early.
    pub note: Option<String>,
}

/// The number of counted multipliers with modulus above 1 (strictly: no band).
pub fn n_unstable(f: &Floquet) -> usize {
    f.counted().filter(|m| m.modulus() > 1.0).count()
}

/// Distance of a multiplier from the unit circle.
fn off_circle(m: &Multiplier) -> f64 {
    (m.modulus() - 1.0).abs()
}

/// Below this imaginary part a multiplier is real (eigenvalues of real 1×1 Schur blocks
/// have exactly zero).
const REAL: f64 = 1e-9;

/// A second multiplier this close to the unit circle at a located crossing makes it
/// ambiguous.
const CLOSE: f64 = 1e-6;

fn show(m: &Multiplier) -> String {
    if m.im == 0.0 {
        format!("{}", m.re)
    } else {
        format!("{}{:+}i", m.re, m.im)
    }
}

/// The kind of crossing that `k` multipliers changing sides make, read from those nearest
/// the unit circle in `f`, or why it cannot be told.
fn kind_at(f: &Floquet, k: usize) -> Result<BifurcationKind, String> {
    let mut near: Vec<&Multiplier> = f.counted().collect();
    near.sort_by(|a, b| off_circle(a).total_cmp(&off_circle(b)));
    let crossing = &near[..k.min(near.len())];
    let list = || {
        crossing
            .iter()
            .map(|m| show(m))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if let Some(next) = near.get(k) {
        if off_circle(next) < CLOSE {
            return Err(format!(
                "besides {} another multiplier, {}, is within {CLOSE:e} of the unit circle",
                list(),
                show(next)
            ));
        }
    }
    match crossing {
        [m] if m.im.abs() <= REAL => Ok(if m.re > 0.0 {
            BifurcationKind::Fold
        } else {
            BifurcationKind::PeriodDoubling
        }),
        [a, b]
            if a.im.abs() > REAL
                && (a.im + b.im).abs() <= REAL * (1.0 + a.im.abs())
                && (a.re - b.re).abs() <= REAL * (1.0 + a.re.abs()) =>
        {
            Ok(BifurcationKind::NeimarkSacker)
        }
        _ => Err(format!(
            "{k} multiplier(s) changed sides ({}), neither one real multiplier nor one complex pair",
            list()
        )),
    }
}

/// The kind from both ends of a bracket over which the count of unstable multipliers
/// changed, with the reason when ambiguous.
fn classify(lo: &Floquet, hi: &Floquet) -> (BifurcationKind, Option<String>) {
    let k = n_unstable(lo).abs_diff(n_unstable(hi));
    match (kind_at(lo, k), kind_at(hi, k)) {
        (Ok(a), Ok(b)) if a == b => (a, None),
        (Ok(a), Ok(b)) => (
            BifurcationKind::Ambiguous,
            Some(format!(
                "the crossing looks like a {} on one side and a {} on the other",
                a.as_str(),
                b.as_str()
            )),
        ),
        (Err(e), _) | (_, Err(e)) => (BifurcationKind::Ambiguous, Some(e)),
    }
}

/// A corrected branch point z = (x, p) with its multipliers.
#[derive(Debug, Clone)]
pub(crate) struct Probe {
    pub(crate) z: Vec<f64>,
    pub(crate) floquet: Floquet,
    pub(crate) spacing: Option<f64>,
}

/// Every change of the count of unstable multipliers between the branch points `a` (at
/// s = 0, index `after_point`) and `b` (at s = `len`), each located by bisection in s to a
/// bracket of width `tol`; `probe(s)` is the corrected branch point at s.
pub(crate) fn locate(
    a: Probe,
    b: &Probe,
    len: f64,
    tol: f64,
    after_point: usize,
    probe: &mut dyn FnMut(f64) -> Result<Probe, String>,
) -> Vec<Bifurcation> {
    let mut out = Vec::new();
    let target = n_unstable(&b.floquet);
    let (mut s0, mut start) = (0.0, a);
    // Each pass moves the start past one change; at most one pass per multiplier and a
    // few more (a count can go up and down within one step).
    for _ in 0..2 * b.floquet.multipliers.len() + 2 {
        if n_unstable(&start.floquet) == target {
            break;
        }
        let (mut slo, mut shi) = (s0, len);
        let (mut lo, mut hi) = (start, b.clone());
        let mut note = None;
        while shi - slo > tol {
            let sm = 0.5 * (slo + shi);
            if sm <= slo || sm >= shi {
                break;
            }
            match probe(sm) {
                Ok(m) if n_unstable(&m.floquet) == n_unstable(&lo.floquet) => (slo, lo) = (sm, m),
                Ok(m) => (shi, hi) = (sm, m),
                Err(e) => {
                    note = Some(format!(
                        "bisection stopped with the bracket {:e} wide in arclength: {e}",
                        shi - slo
                    ));
                    break;
                }
            }
        }
        out.push(record(&lo, &hi, after_point, note));
        (s0, start) = (shi, hi);
    }
    out
}

/// The bifurcation in the bracket `lo`–`hi`: its kind, and the end whose multiplier nearest
/// the circle is nearer to it as the located point.
fn record(lo: &Probe, hi: &Probe, after_point: usize, stopped: Option<String>) -> Bifurcation {
    let (kind, why) = classify(&lo.floquet, &hi.floquet);
    let nearest = |f: &Floquet| f.counted().map(off_circle).fold(f64::INFINITY, f64::min);
    let at = if nearest(&hi.floquet) <= nearest(&lo.floquet) {
        hi
    } else {
        lo
    };
    let n = at.z.len() - 1;
    let note = match (why, &stopped) {
        (Some(w), Some(s)) => Some(format!("{w}; {s}")),
        (Some(w), None) => Some(w),
        (None, s) => s.clone(),
    };
    Bifurcation {
        kind,
        after_point,
        p: at.z[n],
        x: at.z[..n].to_vec(),
        floquet: at.floquet.clone(),
        spacing: at.spacing,
        unstable: (n_unstable(&lo.floquet), n_unstable(&hi.floquet)),
        bracket: (lo.z[n], hi.z[n]),
        located: stopped.is_none(),
        note,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fl(jac: &[f64], n: usize) -> Floquet {
        Floquet::from_jacobian(jac, n, "test").unwrap()
    }

    #[test]
    fn kinds_from_the_crossing_multiplier() {
        // Diagonal maps: one multiplier crosses, the other stays at 0.3.
        let k = |a: &[f64], b: &[f64]| classify(&fl(a, 2), &fl(b, 2));
        let fold = k(&[0.999, 0.0, 0.0, 0.3], &[1.001, 0.0, 0.0, 0.3]);
        assert_eq!(fold, (BifurcationKind::Fold, None));
        let pd = k(&[-1.001, 0.0, 0.0, 0.3], &[-0.999, 0.0, 0.0, 0.3]);
        assert_eq!(pd, (BifurcationKind::PeriodDoubling, None));
        // A rotation by 1 rad scaled through 1.
        let (c, s) = (1f64.cos(), 1f64.sin());
        let rot = |r: f64| [r * c, -r * s, r * s, r * c];
        let ns = k(&rot(0.999), &rot(1.001));
        assert_eq!(ns, (BifurcationKind::NeimarkSacker, None));
    }

    #[test]
    fn close_or_mixed_crossings_are_ambiguous() {
        let k = |a: &[f64], b: &[f64]| classify(&fl(a, 2), &fl(b, 2));
        // Two real multipliers leave together (+1 and −1): the count changes by 2 but
        // there is no complex pair.
        let (kind, why) = k(&[0.999, 0.0, 0.0, -0.999], &[1.001, 0.0, 0.0, -1.001]);
        assert_eq!(kind, BifurcationKind::Ambiguous);
        assert!(why.unwrap().contains("neither one real"), "two real");
        // One crosses (at a bisection's last bracket) while another is within 1e-8 of
        // the circle: which of them moved cannot be told.
        let (kind, why) = k(
            &[1.0 - 1e-9, 0.0, 0.0, -1.0 + 1e-8],
            &[1.0 + 1e-9, 0.0, 0.0, -1.0 + 1e-8],
        );
        assert_eq!(kind, BifurcationKind::Ambiguous);
        let why = why.unwrap();
        assert!(why.contains("another multiplier, -0.99999999"), "{why}");
        // A real multiplier through +1 on one side, −1 on the other (not a crossing a
        // continuous branch makes, but the classification must not pick one).
        let (kind, why) = k(&[0.999, 0.0, 0.0, 0.3], &[-1.001, 0.0, 0.0, 0.3]);
        assert_eq!(kind, BifurcationKind::Ambiguous);
        assert!(why
            .unwrap()
            .contains("fold on one side and a period_doubling"));
    }

    #[test]
    fn trivial_multipliers_do_not_count() {
        let mut a = fl(&[2.0, 0.0, 0.0, 0.999], 2);
        let mut b = fl(&[2.0, 0.0, 0.0, 1.001], 2);
        assert!(a.mark_trivial(2.0, 1e-12, "coordinates"));
        assert!(b.mark_trivial(2.0, 1e-12, "coordinates"));
        assert_eq!((n_unstable(&a), n_unstable(&b)), (0, 1));
        assert_eq!(classify(&a, &b), (BifurcationKind::Fold, None));
    }

    #[test]
    fn bisection_finds_each_change_in_one_step() {
        // Along s ∈ [0, 1] the multipliers are 2s − 0.5 (out through +1 at s = 0.75) and
        // −1.6 s (out through −1 at s = 0.625); x = s, p = s.
        let at = |s: f64| Probe {
            z: vec![s, s],
            floquet: fl(&[2.0 * s - 0.5, 0.0, 0.0, -1.6 * s], 2),
            spacing: None,
        };
        let mut calls = 0;
        let found = locate(at(0.0), &at(1.0), 1.0, 1e-12, 3, &mut |s| {
            calls += 1;
            Ok(at(s))
        });
        assert_eq!(found.len(), 2, "{found:?}");
        assert_eq!(found[0].kind, BifurcationKind::PeriodDoubling);
        assert!((found[0].p - 0.625).abs() < 2e-12, "{}", found[0].p);
        assert_eq!(found[0].unstable, (0, 1));
        assert_eq!(found[1].kind, BifurcationKind::Fold);
        assert!((found[1].p - 0.75).abs() < 2e-12, "{}", found[1].p);
        assert_eq!(found[1].unstable, (1, 2));
        assert!(found.iter().all(|b| b.located && b.after_point == 3));
        assert!(calls < 100, "{calls} probes");
        // A probe that fails ends that bisection with the bracket it had, said so.
        let found = locate(at(0.0), &at(1.0), 1.0, 1e-12, 0, &mut |s| {
            if s < 0.6 {
                Ok(at(s))
            } else {
                Err("no point".into())
            }
        });
        assert!(!found[0].located);
        assert!(found[0].note.as_deref().unwrap().contains("no point"));
    }
}
