//! The two-link brachiator's gaits enumerated from their end at rest (docs/physics.md §4.3):
//! the searches `rest_apart_1` … `rest_folded_3` of `models/two_link.toml`, each a map of
//! one unknown (the support arm's angle at rest), bracketed on a uniform grid
//! ([`gaitfind_search::bracket_roots`]); every root converted to the unknowns of the search
//! `k<k>` it is a gait of (the rates where both arms hang down, negated: time reversal).

use gaitfind_dynamics::Model;
use gaitfind_search::{
    bracket_roots, default_grid, gait_report, HalfMap, Newton, Par, SearchOptions,
};

use crate::half_map;

/// The rest families, as named in the searches `rest_<family>_<occurrence>`.
pub const FAMILIES: [&str; 2] = ["apart", "folded"];

/// The occurrences of the zero of `th_support` that hold the gaits of `k<k>`: 1 to k (the
/// o-th zero comes after at least o − 1 reversals).
pub fn occurrences(k: usize) -> Vec<usize> {
    (1..=k).collect()
}

/// A sign change narrowed to adjacent doubles with |sin(th_swing/2)| at most this at both
/// ends is a root even where Newton (to 1e-12) stalls: th_swing is then within 2e-8 of a
/// multiple of 2π, and the integration (at 1e-10) resolves no better near the support
/// arm's inverted position. A jump of the section changes th_swing by far more.
pub const FLOOR: f64 = 1e-8;

/// One root of a rest search.
#[derive(Debug, Clone, PartialEq)]
pub struct RestGait {
    /// `apart` or `folded`.
    pub family: &'static str,
    /// Which zero of `th_support` the run ends at.
    pub occurrence: usize,
    /// The support arm's angle at rest (rad).
    pub alpha: f64,
    /// The search `k<k>` it is a gait of: reversals of the support arm's rate before the
    /// section, plus one.
    pub k: usize,
    /// E/E_ref: the rest state's potential energy above hanging straight down.
    pub energy_ratio: f64,
    /// The run's time: the gait's half period (s).
    pub half_period: f64,
    /// The unknowns (w1, w2) of the search `k<k>`: the rates at the section, negated.
    pub rates: [f64; 2],
    /// ‖r‖∞ of the rest search at `alpha`.
    pub residual: f64,
}

/// An enumeration on one grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Enumeration {
    /// Grid points per search.
    pub points: usize,
    /// Every root of every rest search, by family, occurrence and angle.
    pub gaits: Vec<RestGait>,
    /// Sign changes that are discontinuities of the map (no root inside).
    pub jumps: usize,
    /// Sign-change cells in which the map failed during the bisection.
    pub failed_cells: usize,
    /// Grid points at which the map failed (the section not reached by `t_max`, near the
    /// equilibria at a = 0 and a = ±π).
    pub failed_points: usize,
}

impl Enumeration {
    /// The gaits of the search `k<k>`, by energy.
    pub fn of_k(&self, k: usize) -> Vec<&RestGait> {
        let mut v: Vec<&RestGait> = self.gaits.iter().filter(|g| g.k == k).collect();
        v.sort_by(|a, b| a.energy_ratio.total_cmp(&b.energy_ratio));
        v
    }
    /// The gaits of `k<k>` whose mirror image (the same family and occurrence at −a) was
    /// not found: on a converged grid there are none.
    pub fn unpaired(&self, k: usize) -> Vec<&RestGait> {
        let of_k = self.of_k(k);
        of_k.iter()
            .filter(|g| !of_k.iter().any(|h| is_mirror(g, h)))
            .copied()
            .collect()
    }
    /// One of each mirror pair of `k<k>` (the one at a > 0), by energy; with
    /// [`unpaired`](Self::unpaired) empty, these are all the gaits up to mirror images.
    pub fn pairs(&self, k: usize) -> Vec<&RestGait> {
        self.of_k(k).into_iter().filter(|g| g.alpha > 0.0).collect()
    }
}

impl RestGait {
    /// Returns true if and only if the unknowns `x` of a `k<k>` search are this gait's
    /// rates or their mirror image (both negated, as the search reports one of each mirror
    /// pair), to `tol` relative.
    pub fn matches(&self, x: &[f64], tol: f64) -> bool {
        let same =
            |s: f64| close(self.rates[0], s * x[0], tol) && close(self.rates[1], s * x[1], tol);
        same(1.0) || same(-1.0)
    }
}

/// Returns true if and only if `b` is the mirror image of `a`: the same family and
/// occurrence at the opposite angle, with the opposite rates (to 1e-7 relative).
pub fn is_mirror(a: &RestGait, b: &RestGait) -> bool {
    a.family == b.family
        && a.occurrence == b.occurrence
        && close(a.alpha, -b.alpha, 1e-7)
        && close(a.rates[0], -b.rates[0], 1e-7)
        && close(a.rates[1], -b.rates[1], 1e-7)
}

/// |a − b| ≤ tol · max(1, |a|, |b|).
pub fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * 1f64.max(a.abs()).max(b.abs())
}

/// Enumerates the rest searches of `model` that end at the zeros `occurrences` of
/// `th_support`, each on `points` grid points over its unknown's range, each root with the
/// search `k` it belongs to (`occurrences(k)` holds every gait of `k<k>`, and some of
/// higher k).
///
/// # Panics
/// If a rest search is missing from `models/two_link.toml` or cannot be compiled.
pub fn enumerate(model: &Model, points: usize, occurrences: &[usize], par: Par) -> Enumeration {
    let opts = SearchOptions {
        convergence_test: false,
        par,
        ..SearchOptions::default()
    };
    let coord = |b: &str| model.angle_coord(model.body_index(b).expect("bodies support, swing"));
    let (support, swing) = (coord("support"), coord("swing"));
    let n = model.n_coords();
    let mut out = Enumeration {
        points,
        gaits: Vec::new(),
        jumps: 0,
        failed_cells: 0,
        failed_points: 0,
    };
    for family in FAMILIES {
        for &occurrence in occurrences {
            let name = format!("rest_{family}_{occurrence}");
            let map = half_map("two_link", model, &name);
            let grid = default_grid(&map, Some(&[points])).expect("a valid grid");
            let rep =
                bracket_roots(&map, &grid, &Newton::default(), FLOOR, par).expect("one unknown");
            out.jumps += rep.jumps();
            out.failed_cells += rep.failed_cells();
            out.failed_points += rep.scan.failures();
            for nr in rep.roots() {
                let g = gait_report(&map, nr, &opts);
                out.gaits.push(RestGait {
                    family,
                    occurrence,
                    alpha: nr.x[0],
                    k: g.reversals[support] + 1,
                    energy_ratio: g.energy_ratio.expect("energy_ref is set"),
                    half_period: g.half_period,
                    rates: [-g.end_state[n + support], -g.end_state[n + swing]],
                    residual: nr.residual_norm,
                });
            }
        }
    }
    out
}

/// The residual ‖r‖∞ and section time of the search `map` (a `k<k>` search) at the rates
/// `x`, or `None` where it fails.
pub fn k_map_at<M: HalfMap>(map: &M, x: &[f64]) -> Option<(f64, f64)> {
    let mut r = vec![0.0; map.n_conditions()];
    let mut ws = map.workspace();
    let c = map.eval(x, &mut r, &mut ws).ok()?;
    Some((r.iter().fold(0.0, |m, v| m.max(v.abs())), c.t))
}
