//! Coarse-to-fine scans against uniform ones on the models' own searches: the same
//! sign-change cells, the same Newton starts and the same gaits, from fewer half-maps.

use gaitfind_acceptance::{half_map, model};
use gaitfind_search::{default_grid, search, GridScan, Par, SearchOptions, SearchReport};

fn run(name: &str, search_name: &str, points: Option<&[usize]>, refine: bool) -> SearchReport {
    let m = model(name);
    let map = half_map(name, &m, search_name);
    let grid: GridScan = default_grid(&map, points).unwrap();
    let opts = SearchOptions {
        par: Par::all(),
        refine,
        ..SearchOptions::default()
    };
    search(&map, Some(&grid), &[], &opts, &|_| {}).unwrap()
}

/// Asserts that the refined search `r` found what the uniform `u` did: the same
/// sign-change cells, every evaluated point with the uniform scan's bits, the same Newton
/// starts and the same solutions (bit for bit), and returns the fraction of the grid the
/// refined scan evaluated.
fn same_search(r: &SearchReport, u: &SearchReport) -> f64 {
    let (rs, us) = (r.scan.as_ref().unwrap(), u.scan.as_ref().unwrap());
    assert!(rs.refinement.is_some() && us.refinement.is_none());
    assert_eq!(rs.seed_cells(), us.seed_cells());
    for p in &rs.points {
        assert_eq!(p, &us.points[p.index], "grid point {}", p.index);
    }
    assert_eq!(r.starts, u.starts);
    let xs = |s: &SearchReport| -> Vec<Vec<u64>> {
        s.solutions
            .iter()
            .map(|g| g.x.iter().map(|v| v.to_bits()).collect())
            .collect()
    };
    assert_eq!(xs(r), xs(u));
    rs.points.len() as f64 / us.points.len() as f64
}

#[test]
fn three_link_refined_scan_finds_the_uniform_scans_cells_and_gaits() {
    // 33 points per axis: coarse strides 4, three levels.
    let grid = [33, 33, 33];
    let r = run("three_link", "ricochet", Some(&grid), true);
    let u = run("three_link", "ricochet", Some(&grid), false);
    let fraction = same_search(&r, &u);
    assert!(!u.solutions.is_empty());
    assert!(
        fraction < 0.6,
        "refined scan evaluated {fraction} of the grid"
    );
    // The last level left points out (all their cells had a failed corner), and the
    // cells and gaits above are the same all the same.
    let levels = &r.scan.as_ref().unwrap().refinement.as_ref().unwrap().levels;
    assert!(levels.last().unwrap().skipped > 0, "{levels:?}");
}

#[test]
fn simplest_walker_refined_scan_keeps_the_gait_next_to_the_failing_states() {
    // The file's [21, 21, 5] grid: strides 2, 2, 1. The gait lies 0.006 from states that
    // fail, so the cells at the edge of the failures must be refined.
    let r = run("simplest_walker", "gait", None, true);
    let u = run("simplest_walker", "gait", None, false);
    let fraction = same_search(&r, &u);
    assert!(
        fraction < 0.8,
        "refined scan evaluated {fraction} of the grid"
    );
    assert!(r
        .solutions
        .iter()
        .any(|s| (s.x[0] - 0.200310900430923).abs() < 1e-9));
}
