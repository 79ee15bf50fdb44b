//! The two-link brachiator's gaits of k = 2 enumerated from their end at rest
//! (docs/physics.md §4.3), against the default search `k2`: every gait the search reports is
//! one of the enumeration's, and the ones it misses are gaits of its map all the same.
//! The k = 3 study (not converged on any affordable grid) is the example `enumerate_rest`.

use gaitfind_acceptance::enumerate::{close, enumerate, k_map_at, occurrences};
use gaitfind_acceptance::{half_map, model};
use gaitfind_search::{default_grid, search, HalfMap, Newton, Par, SearchOptions};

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

    let grid = default_grid(&k2, None).expect("default grid");
    let rep = search(&k2, Some(&grid), &[], &SearchOptions::default(), &|_| {}).expect("search");
    for s in &rep.solutions {
        assert!(
            pairs.iter().any(|g| g.matches(&s.x, MATCH)),
            "search solution {:?} (E/E_ref {:?}) is not enumerated",
            s.x,
            s.energy_ratio
        );
    }
    let missed: Vec<_> = pairs
        .iter()
        .filter(|g| !rep.solutions.iter().any(|s| g.matches(&s.x, MATCH)))
        .collect();
    assert_eq!(missed.len() + rep.solutions.len(), K2_PAIRS);
    // Newton on the k2 map from each missed gait's rates stays there: converged to its
    // tolerance 1e-12, or stalled at the integration's floor within 1e-8 of them.
    let mut ws = k2.workspace();
    for g in missed {
        let nr = Newton::default().solve(&k2, &g.rates, &mut ws);
        let near = (0..2).all(|i| close(nr.x[i], g.rates[i], 1e-8));
        assert!(
            near && nr.residual_norm < 1e-8,
            "missed gait {g:?}: Newton {:?} to {:?}, |r| {:e}",
            nr.status,
            nr.x,
            nr.residual_norm
        );
    }
}
