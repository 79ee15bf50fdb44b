//! Newton's step limit on a model's search (`HalfMap::step_scale`, `Newton::max_step`): the
//! scale of an unknown is the width of its range on an `unknowns` grid, and a solve of the
//! three-link search from a start on a discontinuity of its map, whose Newton steps point
//! far outside the ranges, tries no point further from its iterate than twice the range.

use std::sync::Mutex;

use gaitfind_acceptance::{model, search_spec};
use gaitfind_search::{Crossing, HalfMap, ModelHalfMap, Newton, PointFailure};

fn map(
    file: &str,
    search: &str,
    edit: impl FnOnce(&mut gaitfind_search::SearchSpec),
) -> ModelHalfMap {
    let mut spec = search_spec(file, search);
    edit(&mut spec);
    ModelHalfMap::new(&model(file), search, &spec).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn an_unknown_s_step_scale_is_the_width_of_its_range_on_an_unknowns_grid() {
    // three_link.ricochet: w1 in [0, 15], w2 in [-10, 10], w3 in [-15, 5].
    let three = map("three_link", "ricochet", |_| {});
    let scales: Vec<f64> = (0..3).map(|i| three.step_scale(i)).collect();
    assert_eq!(scales, [15.0, 20.0, 20.0]);
    // An unknown without a range is not limited.
    let open = map("three_link", "ricochet", |s| s.unknowns[1].range = None);
    let scales: Vec<f64> = (0..3).map(|i| open.step_scale(i)).collect();
    assert_eq!(scales, [15.0, f64::INFINITY, 20.0]);
    // A phase–energy grid's ranges are not the unknowns': not limited either.
    let two = map("two_link", "k1", |_| {});
    assert!((0..2).all(|i| two.step_scale(i) == f64::INFINITY));
}

/// The last iterate (the point of the last Jacobian), and every trial with its iterate.
type Log = (Vec<f64>, Vec<(Vec<f64>, Vec<f64>)>);

/// The map, recording each Jacobian's point (an iterate) and each trial with the iterate it
/// was taken from.
struct Recording<'a> {
    map: &'a ModelHalfMap,
    log: Mutex<Log>,
}

impl HalfMap for Recording<'_> {
    type Workspace = <ModelHalfMap as HalfMap>::Workspace;
    fn n_unknowns(&self) -> usize {
        self.map.n_unknowns()
    }
    fn n_conditions(&self) -> usize {
        self.map.n_conditions()
    }
    fn workspace(&self) -> Self::Workspace {
        self.map.workspace()
    }
    fn eval(
        &self,
        x: &[f64],
        r: &mut [f64],
        ws: &mut Self::Workspace,
    ) -> Result<Crossing, PointFailure> {
        self.map.eval(x, r, ws)
    }
    fn eval_until(
        &self,
        x: &[f64],
        r: &mut [f64],
        ws: &mut Self::Workspace,
        t_limit: f64,
    ) -> Result<Crossing, PointFailure> {
        let mut log = self.log.lock().expect("not poisoned");
        let from = log.0.clone();
        log.1.push((from, x.to_vec()));
        drop(log);
        self.map.eval_until(x, r, ws, t_limit)
    }
    fn eval_jacobian(
        &self,
        x: &[f64],
        r: &mut [f64],
        jac: &mut [f64],
        ws: &mut Self::Workspace,
    ) -> Result<Crossing, PointFailure> {
        self.log.lock().expect("not poisoned").0 = x.to_vec();
        self.map.eval_jacobian(x, r, jac, ws)
    }
    fn step_scale(&self, i: usize) -> f64 {
        self.map.step_scale(i)
    }
}

/// The largest move of a trial from its iterate, in widths of the ranges, over a solve
/// from `x0` with `max_step`, and the number of trials.
fn widest_trial(map: &ModelHalfMap, x0: &[f64], max_step: f64) -> (f64, usize) {
    let rec = Recording {
        map,
        log: Mutex::new((Vec::new(), Vec::new())),
    };
    let newton = Newton {
        max_step,
        ..Newton::default()
    };
    newton.solve(&rec, x0, &mut rec.workspace());
    let (_, trials) = rec.log.into_inner().expect("not poisoned");
    let widest = trials
        .iter()
        .flat_map(|(from, to)| {
            (0..from.len()).map(move |i| (to[i] - from[i]).abs() / map.step_scale(i))
        })
        .fold(0.0, f64::max);
    (widest, trials.len())
}

#[test]
fn no_trial_moves_an_unknown_further_than_max_step_times_its_range() {
    // A sign-change cell of the default grid on a discontinuity of the map: unlimited,
    // a trial of its solve lies some 18 range widths from its iterate.
    let three = map("three_link", "ricochet", |_| {});
    let x0 = [0.075, 7.1, -14.5];
    let (unlimited, n) = widest_trial(&three, &x0, f64::INFINITY);
    assert!(
        n > 0 && unlimited > 10.0,
        "{unlimited} widths in {n} trials"
    );
    for max_step in [2.0, 0.5] {
        let (widest, n) = widest_trial(&three, &x0, max_step);
        assert!(n > 0, "{n} trials");
        assert!(
            widest <= max_step * (1.0 + 1e-12),
            "max_step {max_step}: {widest} widths"
        );
    }
}
