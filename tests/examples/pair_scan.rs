//! A scan's half-maps two at a time (`HalfMap::eval2`, side by side) against one at a time
//! (`HalfMap::eval`), in interleaved rounds in one process, one thread: prints each round's
//! seconds of both and the medians (docs/performance.md).
//!
//! `cargo run --release -p gaitfind-acceptance --example pair_scan -- MODEL SEARCH POINTS [ROUNDS]`

use std::time::Instant;

use gaitfind_acceptance::{half_map, model};
use gaitfind_search::{
    default_grid, Crossing, HalfMap, HalfMapWorkspace, ModelHalfMap, Par, PointFailure,
};

/// The map with the default `eval2`: one point after the other.
struct OneAtATime<'a>(&'a ModelHalfMap);

impl HalfMap for OneAtATime<'_> {
    type Workspace = HalfMapWorkspace;
    fn n_unknowns(&self) -> usize {
        self.0.n_unknowns()
    }
    fn n_conditions(&self) -> usize {
        self.0.n_conditions()
    }
    fn workspace(&self) -> HalfMapWorkspace {
        self.0.workspace()
    }
    fn eval(
        &self,
        x: &[f64],
        r: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        self.0.eval(x, r, ws)
    }
    fn eval_jacobian(
        &self,
        x: &[f64],
        r: &mut [f64],
        jac: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        self.0.eval_jacobian(x, r, jac, ws)
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let mut args = std::env::args().skip(1);
    let file = args.next().expect("MODEL (a name in models/)");
    let search = args.next().expect("SEARCH");
    let points: usize = args
        .next()
        .map_or(11, |s| s.parse().expect("points per axis"));
    let rounds: usize = args.next().map_or(5, |s| s.parse().expect("rounds"));
    let m = model(&file);
    let map = half_map(&file, &m, &search);
    let grid = default_grid(&map, Some(&vec![points; map.n_unknowns()])).expect("grid");
    let (mut paired, mut single) = (Vec::new(), Vec::new());
    for round in 0..rounds {
        let t = Instant::now();
        let a = grid.run(&map, Par::Seq, &|_| {}).expect("scan");
        paired.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let b = grid
            .run(&OneAtATime(&map), Par::Seq, &|_| {})
            .expect("scan");
        single.push(t.elapsed().as_secs_f64());
        let same = a
            .points
            .iter()
            .zip(&b.points)
            .all(|(p, q)| format!("{:?}", p.outcome) == format!("{:?}", q.outcome));
        println!(
            "round {round}: paired {:.3} s, one at a time {:.3} s, same outcomes {same}",
            paired[round], single[round]
        );
    }
    let (p, s) = (median(&mut paired), median(&mut single));
    println!(
        "{file}.{search}, {} points: median paired {p:.3} s, one at a time {s:.3} s, ratio {:.3}",
        grid.len(),
        s / p
    );
}
