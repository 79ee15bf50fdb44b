//! Multi-phase searches evaluated two points at a time (`HalfMap::eval2`, which integrates
//! a DOPRI5 search's two points side by side through every phase) give every point bit for
//! bit what `HalfMap::eval` gives it alone: residuals, crossing times and failures, also when
//! one point of a pair fails in a phase and the other goes on; and a batch of points each
//! with its own time limit (`HalfMap::eval_many_until`) gives each what `eval_until` gives,
//! so that Newton's starts solved side by side (`Newton::solve_many_joining`) end as they
//! do alone.

use std::num::NonZeroUsize;

use gaitfind_acceptance::{model, search_spec};
use gaitfind_dynamics::Model;
use gaitfind_search::{
    cell_starts, default_grid, GridScan, HalfMap, KnownRoots, ModelHalfMap, Newton, NewtonReport,
    Par, PointFailure,
};

/// An outcome with its numbers as bits, so that equality is bit for bit.
type Bits = Result<(Vec<u64>, u64), PointFailure>;

fn bits(o: &Result<(Vec<f64>, f64), PointFailure>) -> Bits {
    o.as_ref()
        .map(|(r, t)| (r.iter().map(|v| v.to_bits()).collect(), t.to_bits()))
        .map_err(Clone::clone)
}

/// `eval` at `x` alone, and how many phases the run completed.
fn alone(map: &ModelHalfMap, x: &[f64]) -> (Bits, usize) {
    let mut ws = map.workspace();
    let mut r = vec![0.0; map.n_conditions()];
    let o = map.eval(x, &mut r, &mut ws).map(|c| (r.clone(), c.t));
    (bits(&o), ws.phase_times().len())
}

/// The search `search` of `models/<file>.toml`, with the section's time limit `t_max` (s)
/// instead of the file's if given.
fn map_with(file: &str, m: &Model, search: &str, t_max: Option<f64>) -> ModelHalfMap {
    let mut spec = search_spec(file, search);
    if let Some(t) = t_max {
        spec.section.t_max = t;
    }
    ModelHalfMap::new(m, search, &spec).unwrap_or_else(|e| panic!("{e}"))
}

/// The search `search` of `models/<file>.toml` and its grid of `dims` points (the last size
/// repeats for further unknowns), with the section's time limit cut to the median crossing
/// time of the grid's points when `cut`: then many points end their first phase in time
/// but not the last one.
fn map_and_grid(file: &str, search: &str, dims: &[usize], cut: bool) -> (ModelHalfMap, GridScan) {
    let m = model(file);
    let map = map_with(file, &m, search, None);
    let mut dims = dims.to_vec();
    dims.resize(map.n_unknowns(), *dims.last().unwrap());
    let grid = default_grid(&map, Some(&dims)).unwrap();
    if !cut {
        return (map, grid);
    }
    let scan = grid.run(&map, Par::Seq, &|_| {}).unwrap();
    let mut t: Vec<f64> = scan
        .points
        .iter()
        .filter_map(|p| p.outcome.as_ref().ok().map(|o| o.1))
        .collect();
    t.sort_by(f64::total_cmp);
    let map = map_with(file, &m, search, Some(t[t.len() / 2]));
    (map, grid)
}

/// The multi-phase searches checked, with small grids.
const CASES: [(&str, &str, &[usize]); 8] = [
    ("three_link", "ricochet", &[5, 4, 5]),
    ("three_link", "ricochet_timed", &[4, 3, 4]),
    ("five_link", "ricochet", &[3]),
    ("five_link", "ricochet_timed", &[3]),
    ("point_mass", "ricochet", &[9, 8]),
    ("point_mass", "release_angle", &[9, 8]),
    ("rigid_body_arm", "ricochet", &[9, 8]),
    ("rimless_wheel_double_stance", "double_stance", &[9, 8]),
];

#[test]
fn multi_phase_scans_in_pairs_and_four_lanes_equal_single_point_evaluations() {
    // Points failing in the first phase and in a later one, over all cases: the pairs (and
    // groups of four) with such a point are those whose lanes part. Four lanes are forced
    // on, and off, so that every build checks both (the default for a search with phases
    // is four lanes only in a build for AVX2).
    let (mut fail_first, mut fail_later, mut ok) = (0, 0, 0);
    let cases = CASES.iter().flat_map(|c| [(c, false), (c, true)]);
    for (((file, search, dims), cut), four) in cases.flat_map(|c| [(c, false), (c, true)]) {
        let (map, grid) = map_and_grid(file, search, dims, cut);
        let map = map.with_four_lanes(four);
        assert_eq!(map.lanes(), if four { 4 } else { 2 }, "{file}.{search}");
        assert!(map.n_phases() > 1, "{file}.{search} has phases");
        let scan = grid.run(&map, Par::Seq, &|_| {}).unwrap();
        let two = grid
            .run(&map, Par::Threads(NonZeroUsize::new(2).unwrap()), &|_| {})
            .unwrap();
        assert_eq!(scan.points.len(), two.points.len());
        for (p, q) in scan.points.iter().zip(&two.points) {
            assert_eq!(
                bits(&p.outcome),
                bits(&q.outcome),
                "{file}.{search}: 1 and 2 threads, point {}",
                p.index
            );
            if p.x.is_empty() {
                continue;
            }
            let (a, phases) = alone(&map, &p.x);
            assert_eq!(
                bits(&p.outcome),
                a,
                "{file}.{search} (cut {cut}, four lanes {four}): point {} at {:?}",
                p.index,
                p.x
            );
            match (&a, phases) {
                (Ok(_), _) => ok += 1,
                (Err(_), 0) => fail_first += 1,
                (Err(_), _) => fail_later += 1,
            }
        }
    }
    assert!(
        ok > 0 && fail_first > 0 && fail_later > 0,
        "points with values ({ok}), failing in the first phase ({fail_first}) and in a later one ({fail_later})"
    );
}

#[test]
fn a_lane_that_fails_leaves_the_other_to_go_on() {
    // Every failing point of a three-link grid (with a time limit that many points reach
    // in the swing but not in the flight) paired with a point that has a value, in both
    // lanes: each gets what it gets alone.
    let (map, grid) = map_and_grid("three_link", "ricochet", &[5, 4, 5], true);
    let scan = grid.run(&map, Par::Seq, &|_| {}).unwrap();
    let xs: Vec<&[f64]> = scan.points.iter().map(|p| &p.x[..]).collect();
    let outcomes: Vec<(Bits, usize)> = xs.iter().map(|x| alone(&map, x)).collect();
    let good = outcomes
        .iter()
        .position(|(o, _)| o.is_ok())
        .expect("a point with a value");
    let mut ws = map.workspace();
    let m = map.n_conditions();
    let (mut r0, mut r1) = (vec![0.0; m], vec![0.0; m]);
    let mut phases_seen = [false; 2];
    for (i, (o, phases)) in outcomes.iter().enumerate() {
        if o.is_ok() {
            continue;
        }
        phases_seen[(*phases).min(1)] = true;
        for (a, b) in [(i, good), (good, i)] {
            let [ca, cb] = map.eval2([xs[a], xs[b]], [&mut r0, &mut r1], &mut ws);
            let ra = ca.map(|c| (r0.clone(), c.t));
            let rb = cb.map(|c| (r1.clone(), c.t));
            assert_eq!(
                bits(&ra),
                outcomes[a].0,
                "lane 0: point {a} paired with {b}"
            );
            assert_eq!(
                bits(&rb),
                outcomes[b].0,
                "lane 1: point {b} paired with {a}"
            );
        }
    }
    assert!(
        phases_seen[0] && phases_seen[1],
        "points failing in the swing and in the flight: {phases_seen:?}"
    );
}

#[test]
fn batches_with_time_limits_equal_each_point_alone_with_its_limit() {
    // Every point of each case's grid with a limit before its first phase ends, between
    // its first phase's end and its crossing, just after its crossing, or none, handed to
    // `eval_many_until` in one batch: each gets what `eval_until` gives it alone.
    let (mut too_late, mut ok, mut later_phase) = (0, 0, 0);
    for (file, search, dims) in CASES {
        let (map, grid) = map_and_grid(file, search, dims, false);
        let scan = grid.run(&map, Par::Seq, &|_| {}).unwrap();
        let xs: Vec<&[f64]> = scan
            .points
            .iter()
            .filter(|p| !p.x.is_empty())
            .map(|p| &p.x[..])
            .collect();
        let mut ws = map.workspace();
        let m = map.n_conditions();
        let limits: Vec<f64> = xs
            .iter()
            .enumerate()
            .map(|(i, x)| {
                let mut r = vec![0.0; m];
                let t = map.eval(x, &mut r, &mut ws).map(|c| c.t);
                let first = ws.phase_times().first().copied();
                match (i % 4, t, first) {
                    (0, _, Some(t0)) => 0.5 * t0,
                    (1, Ok(t), Some(t0)) if t0 < t => 0.5 * (t0 + t),
                    (2, Ok(t), _) => t * (1.0 + 1e-9),
                    _ => f64::INFINITY,
                }
            })
            .collect();
        let mut bufs = vec![vec![0.0; m]; xs.len()];
        let mut rs: Vec<&mut [f64]> = bufs.iter_mut().map(|b| &mut b[..]).collect();
        let got = map.eval_many_until(&xs, &limits, &mut rs, &mut ws);
        for (i, x) in xs.iter().enumerate() {
            let mut r = vec![0.0; m];
            let want = map
                .eval_until(x, &mut r, &mut ws, limits[i])
                .map(|c| (r.clone(), c.t));
            let got = got[i].clone().map(|c| (bufs[i].clone(), c.t));
            assert_eq!(
                bits(&got),
                bits(&want),
                "{file}.{search}: point {i} at {x:?}, limit {}",
                limits[i]
            );
            match &want {
                Ok(_) => ok += 1,
                Err(PointFailure::TooLate { .. }) => {
                    too_late += 1;
                    later_phase += usize::from(i % 4 == 1);
                }
                Err(_) => {}
            }
        }
    }
    assert!(
        ok > 0 && too_late > 0 && later_phase > 0,
        "points with values ({ok}), stopped by their limit ({too_late}), of those in a later \
         phase ({later_phase})"
    );
}

#[test]
fn newton_in_lockstep_gives_every_start_its_solve_alone() {
    // The Newton starts of small three- and five-link scans (converging, stalling,
    // failing), solved side by side on the lanes and one at a time: the same reports, bit
    // for bit, at every width, with and without known roots to join.
    for (file, dims) in [("three_link", &[13, 12, 13][..]), ("five_link", &[3][..])] {
        let (map, grid) = map_and_grid(file, "ricochet", dims, false);
        let scan = grid.run(&map, Par::Seq, &|_| {}).unwrap();
        let cells = cell_starts(&map, &scan.seed_cells());
        assert!(cells.len() >= 6, "{file}: {} starts", cells.len());
        let newton = Newton::default();
        let mut ws = map.workspace();
        let periods = vec![None; map.n_unknowns()];
        let mut known = KnownRoots::new(periods.clone(), 1e-7);
        let alone: Vec<NewtonReport> = cells
            .iter()
            .map(|(_, x)| newton.solve(&map, x, &mut ws))
            .collect();
        alone.iter().for_each(|nr| known.push(nr));
        let joined: Vec<NewtonReport> = cells
            .iter()
            .map(|(_, x)| newton.solve_joining(&map, x, &mut ws, &known))
            .collect();
        let kinds: std::collections::BTreeSet<String> = alone
            .iter()
            .map(|nr| format!("{:?}", nr.status).chars().take(8).collect())
            .collect();
        assert!(kinds.len() >= 2, "{file}: only {kinds:?}");
        for (roots, want) in [(KnownRoots::new(periods, 1e-7), &alone), (known, &joined)] {
            for width in [1, 2, 5, 16] {
                let mut starts = cells.iter().enumerate().map(|(i, c)| (i, &c.1[..]));
                let mut got = newton.solve_many_joining(&map, &mut starts, width, &mut ws, &roots);
                got.sort_by_key(|(i, _)| *i);
                assert_eq!(got.len(), cells.len());
                for ((i, g), w) in got.iter().zip(want.iter()) {
                    assert_eq!(
                        format!("{g:?}"),
                        format!("{w:?}"),
                        "{file}: start {i} at width {width}"
                    );
                }
            }
        }
    }
}
