//! Newton starts from other searches (`starts_from`) on `models/two_link.toml`: the rest
//! searches' roots read into the rates of `k2`, and an `unknowns` grid's ranges bounding
//! them.

use gaitfind_dynamics::Model;
use gaitfind_search::{starts_from, GridKind, ModelHalfMap, Newton, Par, SearchSpec, StartSource};

mod common;

use common::two_link_spec as two_link;

fn sources(model: &Model, spec: &SearchSpec) -> Vec<StartSource> {
    let sf = spec.starts_from.as_ref().expect("k2 has starts_from");
    sf.searches
        .iter()
        .map(|n| StartSource {
            name: n.clone(),
            map: ModelHalfMap::new(model, n, &two_link(n).1).expect("compiles"),
        })
        .collect()
}

#[test]
fn rest_roots_become_k2_starts_and_an_unknowns_grid_keeps_those_in_its_ranges() {
    let (model, spec) = two_link("k2");
    let k2 = ModelHalfMap::new(&model, "k2", &spec).expect("k2");
    let src = sources(&model, &spec);
    let all = starts_from(&k2, &src, true, &Newton::default(), Par::all()).expect("runs");
    // A phase_energy grid scans energies: its ranges bound nothing.
    assert_eq!(all.outside_range, 0);
    assert_eq!(all.sources.len(), 4);
    let roots: usize = all.sources.iter().map(|s| s.solutions).sum();
    assert!(
        all.starts.len() <= roots && !all.starts.is_empty(),
        "{all:?}"
    );
    let beyond = |x: &Vec<f64>| x.iter().any(|v| v.abs() > 15.0);
    let wide = all.starts.iter().filter(|x| beyond(x)).count();
    assert!(wide > 0, "no start beyond |w| = 15: {:?}", all.starts);

    // The same search on an `unknowns` grid over w1, w2 in [-15, 15] leaves those out.
    let mut boxed = spec.clone();
    boxed.grid.kind = GridKind::Unknowns;
    boxed.grid.points = Some(vec![11, 11]);
    let k2b = ModelHalfMap::new(&model, "k2", &boxed).expect("k2 on the unknowns");
    let some = starts_from(&k2b, &src, true, &Newton::default(), Par::all()).expect("runs");
    // (`outside_range` counts end states, before repeated starts are merged.)
    assert!(
        some.outside_range >= wide,
        "{} < {wide}",
        some.outside_range
    );
    assert!(!some.starts.iter().any(beyond));
    assert_eq!(some.starts.len() + wide, all.starts.len());

    // Without the time reversal the rates are those at the end of the rest searches: the
    // starts are the same up to sign.
    let fwd = starts_from(&k2, &src, false, &Newton::default(), Par::all()).expect("runs");
    assert_eq!(fwd.starts.len(), all.starts.len());
    for (a, b) in fwd.starts.iter().zip(&all.starts) {
        assert_eq!(a.iter().map(|v| -v).collect::<Vec<_>>(), *b);
    }
}

#[test]
fn an_unknown_that_is_not_a_start_coordinate_is_refused() {
    let (model, mut spec) = two_link("k2");
    spec.start.rates.insert("swing".into(), "2 * w2".into());
    let k2 = ModelHalfMap::new(&model, "k2", &spec).expect("k2");
    let err = starts_from(
        &k2,
        &sources(&model, &spec),
        true,
        &Newton::default(),
        Par::Seq,
    )
    .expect_err("w2 cannot be read from a state");
    let msg = err.to_string();
    assert!(
        msg.contains("search.k2.starts_from") && msg.contains("`w2`"),
        "{msg}"
    );
}
