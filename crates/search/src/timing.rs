//! Where a search's time goes: the wall seconds of its stages and the half-maps each
//! stage evaluated, counted as they are evaluated ([`CountingMap`]).

use std::sync::atomic::{AtomicU64, Ordering};

use crate::floquet::Floquet;
use crate::halfmap::{Crossing, HalfMap, PointFailure};

/// Wall seconds and half-map counts of one search ([`SearchReport::timings`](crate::SearchReport::timings)).
///
/// A stage that did not run (no scan for a search from given starts) has zero seconds and
/// zero maps. Counts are of the evaluations this process made: a merge of shards counts
/// its own Newton solves, not the shards'.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SearchTimings {
    /// The grid scan (s).
    pub scan_seconds: f64,
    /// Newton from the starts (s), the choice of starts from the scan's cells included.
    pub newton_seconds: f64,
    /// The end of the search ([`finish_search`](crate::finish_search)): de-duplication,
    /// the convergence test's re-solves, the per-gait reports and the mirror images (s).
    pub finish_seconds: f64,
    /// The whole search, from the start of the scan to the last report (s).
    pub total_seconds: f64,
    /// Half-maps the scan evaluated (one per grid point that has unknowns).
    pub scan_maps: u64,
    /// Half-maps Newton evaluated (residuals only: the start and every damped trial step).
    pub newton_maps: u64,
    /// Variational integrations Newton made for its Jacobians (one per iteration).
    pub newton_jacobians: u64,
}

impl SearchTimings {
    /// Every half-map integration counted: scan, Newton and Jacobians.
    pub fn half_maps(&self) -> u64 {
        self.scan_maps + self.newton_maps + self.newton_jacobians
    }
}

/// A [`HalfMap`] that counts the evaluations made through it and is otherwise `map`
/// itself: every method forwards to `map`, so the numbers are those of `map`, bit for bit.
#[derive(Debug)]
pub struct CountingMap<'a, M> {
    map: &'a M,
    maps: AtomicU64,
    jacobians: AtomicU64,
}

impl<'a, M: HalfMap> CountingMap<'a, M> {
    /// `map`, counted from zero.
    pub fn new(map: &'a M) -> Self {
        Self {
            map,
            maps: AtomicU64::new(0),
            jacobians: AtomicU64::new(0),
        }
    }
    /// Residual evaluations so far ([`HalfMap::eval`], two per [`HalfMap::eval2`], four per
    /// [`HalfMap::eval4`]).
    pub fn maps(&self) -> u64 {
        self.maps.load(Ordering::Relaxed)
    }
    /// Jacobian evaluations so far ([`HalfMap::eval_jacobian`]).
    pub fn jacobians(&self) -> u64 {
        self.jacobians.load(Ordering::Relaxed)
    }
}

impl<M: HalfMap> HalfMap for CountingMap<'_, M> {
    type Workspace = M::Workspace;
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
        self.maps.fetch_add(1, Ordering::Relaxed);
        self.map.eval(x, r, ws)
    }
    fn eval2(
        &self,
        x: [&[f64]; 2],
        r: [&mut [f64]; 2],
        ws: &mut Self::Workspace,
    ) -> [Result<Crossing, PointFailure>; 2] {
        self.maps.fetch_add(2, Ordering::Relaxed);
        self.map.eval2(x, r, ws)
    }
    fn eval_until(
        &self,
        x: &[f64],
        r: &mut [f64],
        ws: &mut Self::Workspace,
        t_limit: f64,
    ) -> Result<Crossing, PointFailure> {
        self.maps.fetch_add(1, Ordering::Relaxed);
        self.map.eval_until(x, r, ws, t_limit)
    }
    fn step_scale(&self, i: usize) -> f64 {
        self.map.step_scale(i)
    }
    fn lanes(&self) -> usize {
        self.map.lanes()
    }
    fn eval4(
        &self,
        x: [&[f64]; 4],
        r: [&mut [f64]; 4],
        ws: &mut Self::Workspace,
    ) -> [Result<Crossing, PointFailure>; 4] {
        self.maps.fetch_add(4, Ordering::Relaxed);
        self.map.eval4(x, r, ws)
    }
    fn batch(&self) -> usize {
        self.map.batch()
    }
    fn eval_many(
        &self,
        x: &[&[f64]],
        r: &mut [&mut [f64]],
        ws: &mut Self::Workspace,
    ) -> Vec<Result<Crossing, PointFailure>> {
        self.maps.fetch_add(x.len() as u64, Ordering::Relaxed);
        self.map.eval_many(x, r, ws)
    }
    fn eval_many_until(
        &self,
        x: &[&[f64]],
        t_limit: &[f64],
        r: &mut [&mut [f64]],
        ws: &mut Self::Workspace,
    ) -> Vec<Result<Crossing, PointFailure>> {
        self.maps.fetch_add(x.len() as u64, Ordering::Relaxed);
        self.map.eval_many_until(x, t_limit, r, ws)
    }
    fn eval_jacobian(
        &self,
        x: &[f64],
        r: &mut [f64],
        jac: &mut [f64],
        ws: &mut Self::Workspace,
    ) -> Result<Crossing, PointFailure> {
        self.jacobians.fetch_add(1, Ordering::Relaxed);
        self.map.eval_jacobian(x, r, jac, ws)
    }
    fn floquet(
        &self,
        x: &[f64],
        ws: &mut Self::Workspace,
    ) -> Option<Result<Floquet, PointFailure>> {
        self.map.floquet(x, ws)
    }
    fn grid_to_unknowns(
        &self,
        g: &[f64],
        x: &mut [f64],
        ws: &mut Self::Workspace,
    ) -> Result<(), PointFailure> {
        self.map.grid_to_unknowns(g, x, ws)
    }
}

#[cfg(test)]
mod tests {
    use super::CountingMap;
    use crate::newton::Newton;
    use crate::scan::{Axis, GridScan, Par};
    use crate::toy::Squares;
    use crate::HalfMap;

    #[test]
    fn a_counted_map_counts_every_evaluation_and_changes_nothing() {
        let map = Squares::new(2, 1.0);
        let axis = Axis {
            lo: -2.0,
            hi: 2.0,
            points: 7,
        };
        let grid = GridScan {
            axes: vec![axis, axis],
        };
        let counted = CountingMap::new(&map);
        let plain = grid.run(&map, Par::Seq, &|_| {}).unwrap();
        let through = grid.run(&counted, Par::Seq, &|_| {}).unwrap();
        assert_eq!(format!("{plain:?}"), format!("{through:?}"));
        assert_eq!((counted.maps(), counted.jacobians()), (49, 0));
        // Newton from (1.5, 1.5): one residual evaluation at the start, then one Jacobian
        // and at least one trial step per iteration.
        let counted = CountingMap::new(&map);
        let nr = Newton::default().solve(&counted, &[1.5, 1.5], &mut counted.workspace());
        let direct = Newton::default().solve(&map, &[1.5, 1.5], &mut map.workspace());
        assert_eq!(nr, direct);
        assert!(nr.converged() && nr.iterations > 1);
        assert_eq!(counted.jacobians(), nr.iterations as u64);
        assert!(counted.maps() > nr.iterations as u64, "{}", counted.maps());
    }
}
