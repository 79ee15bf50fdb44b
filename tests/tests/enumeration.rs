//! The two-link brachiator's gaits of k = 2 enumerated from their end at rest
//! (docs/physics.md §4.3), against the default search `k2`: every gait the search reports is
//! one of the enumeration's, and it misses none.
//! The k = 3 study (not converged on any affordable grid) is the example `enumerate_rest`;
//! here its roots are checked to be gaits of the `k3` map.

use gaitfind_acceptance::enumerate::{close, enumerate, k_map_at, occurrences};
use gaitfind_acceptance::{default_search, half_map, model};
use gaitfind_search::{HalfMap, Newton, Par, SearchOptions};

/// An enumerated gait and a search's solution are the same to this, relative, in both
/// rates (mirror images identified).
const MATCH: f64 = 1e-6;

/// The mirror pairs of k = 2 gaits with a half period up to the searches' t_max = 5 s. Every
/// E/E_ref < 2 (the rest states reach E/E_ref = 2 − c/l = 1.8955 at most). Established by
/// the example `enumerate_rest`: 24 pairs (48 roots) on 3201, 6401, 12801, 25601, 51201 and
/// 102401 points per rest search, 22 on 1601, 18 on 801.
const K2_PAIRS: usize = 24;

#[test]
fn k2_enumeration_converges_and_holds_every_gait_of_the_default_search() {
    let m = model("two_link");
    let occ = occurrences(2);
    let coarse = enumerate(&m, 3201, &occ, Par::all());
    let fine = enumerate(&m, 6401, &occ, Par::all());
    for e in [&coarse, &fine] {
        assert!(
            e.unpaired(2).is_empty(),
            "{} points: mirror images missing for {:?}",
            e.points,
            e.unpaired(2)
        );
    }
    // Every root is a gait of the k2 map: its rates, run forward to the second zero of the
    // support arm's rate, meet the conditions (to the sensitivity of the longest half
    // swings, 1e-5) at the enumerated half period (to 1e-8 s).
    let k2 = half_map("two_link", &m, "k2");
    for g in fine.of_k(2) {
        let (r, t) = k_map_at(&k2, &g.rates).unwrap_or_else(|| panic!("k2 map fails at {g:?}"));
        assert!(
            r < 1e-5 && (t - g.half_period).abs() < 1e-8,
            "{g:?}: |r| {r:e}, T {t}"
        );
    }
    let pairs = fine.pairs(2);
    let coarse_pairs = coarse.pairs(2);
    assert_eq!(
        pairs.len(),
        coarse_pairs.len(),
        "not converged from 3201 to 6401 points"
    );
    for (a, b) in pairs.iter().zip(&coarse_pairs) {
        assert!(close(a.alpha, b.alpha, 1e-9), "{a:?} against {b:?}");
    }
    assert_eq!(pairs.len(), K2_PAIRS, "{pairs:#?}");

    let rep = default_search("two_link", &m, &k2);
    for s in &rep.solutions {
        assert!(
            pairs.iter().any(|g| g.matches(&s.x, MATCH)),
            "search solution {:?} (E/E_ref {:?}) is not enumerated",
            s.x,
            s.energy_ratio
        );
    }
    // Every enumerated gait is a solution of the default search: its scan's sign-change
    // cells find some (12 of the 24 on 2026-12-18), the Newton starts from the rest
    // searches (its `starts_from`) the rest.
    let missed: Vec<_> = pairs
        .iter()
        .filter(|g| !rep.solutions.iter().any(|s| g.matches(&s.x, MATCH)))
        .collect();
    assert!(
        missed.is_empty(),
        "the default k2 search misses {missed:#?}"
    );
    assert_eq!(rep.solutions.len(), K2_PAIRS);
    let only = rep.found_only_by_starts_from(&k2, SearchOptions::default().dedup_tol);
    assert!(
        only > 0 && only < K2_PAIRS,
        "{only} of the {K2_PAIRS} found only from the rest searches"
    );
}

#[test]
fn k3_enumeration_roots_are_gaits_of_the_k3_map_and_keep_multiplying_under_refinement() {
    // The k = 3 count does not converge on any affordable grid (docs/physics.md §4.3: 121,
    // 135, 151, 167, 189 mirror pairs from 6401 to 102401 points, the example
    // `enumerate_rest`), so this checks what holds on every grid: each root is a gait of the
    // k3 map with its mirror image, and a finer grid finds more of them.
    let m = model("two_link");
    let occ = occurrences(3);
    let coarse = enumerate(&m, 801, &occ, Par::all());
    let fine = enumerate(&m, 1601, &occ, Par::all());
    let k3 = half_map("two_link", &m, "k3");
    for e in [&coarse, &fine] {
        assert!(e.unpaired(3).is_empty(), "{:?}", e.unpaired(3));
        let mut ws = k3.workspace();
        for g in e.of_k(3) {
            let (r, t) = k_map_at(&k3, &g.rates).unwrap_or_else(|| panic!("k3 fails at {g:?}"));
            // The most sensitive k = 3 gaits meet the conditions only to about 5e-5 from
            // rates obtained at the other end (a rate that is no gait leaves residuals of
            // order 1); Newton on the k3 map then stays within 1e-7 of them, converged or
            // stalled at the integration's floor.
            assert!(
                r < 1e-3 && (t - g.half_period).abs() < 1e-6,
                "{g:?}: |r| {r:e}, T {t}"
            );
            let nr = Newton::default().solve(&k3, &g.rates, &mut ws);
            let near = (0..2).all(|i| close(nr.x[i], g.rates[i], 1e-7));
            assert!(near && nr.residual_norm < 1e-7, "{g:?}: Newton {nr:?}");
        }
    }
    assert!(
        fine.pairs(3).len() > coarse.pairs(3).len(),
        "{} pairs on 801 points, {} on 1601: converged here?",
        coarse.pairs(3).len(),
        fine.pairs(3).len()
    );
}
