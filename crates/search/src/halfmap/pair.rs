//! Two points of a single-phase DOPRI5 or DOP853 search integrated side by side
//! ([`HalfMap::eval2`]): the paired integrator takes both points' steps in one pass, and
//! each lane's result is bit for bit that of its own run.

use gaitfind_dynamics::ode::{IntegrateError, Stop};

use super::model::ModelHalfMap;
use super::problem::{Crossing, HalfMap, PointFailure};
use super::workspace::HalfMapWorkspace;

impl ModelHalfMap {
    /// [`HalfMap::eval2`]: both points in one paired integration when the search has
    /// one, else one after the other.
    pub(super) fn eval_pair(
        &self,
        x: [&[f64]; 2],
        r: [&mut [f64]; 2],
        ws: &mut HalfMapWorkspace,
    ) -> [Result<Crossing, PointFailure>; 2] {
        let [r0, r1] = r;
        let Some(stops) = self.run2(x, ws) else {
            return [self.eval(x[0], r0, ws), self.eval(x[1], r1, ws)];
        };
        let [s0, s1] = stops;
        [
            self.finish_lane(0, s0, x[0], r0, ws),
            self.finish_lane(1, s1, x[1], r1, ws),
        ]
    }

    /// The single-phase runs of `x[0]` and `x[1]` side by side, if this search has a
    /// [`PairWorkspace`] and both start states exist; `None` if not or if the paired
    /// integration gave up (then [`HalfMap::eval`] has the answers).
    fn run2(
        &self,
        x: [&[f64]; 2],
        ws: &mut HalfMapWorkspace,
    ) -> Option<[Result<Stop, IntegrateError>; 2]> {
        self.check_tolerance().ok()?;
        let pair = ws.pair.as_mut()?;
        for (j, x) in x.iter().enumerate() {
            self.start_state_to(x, &mut ws.y0, None, &mut ws.buf, &mut ws.grad)
                .ok()?;
            pair.solver.reset(j, 0.0, &ws.y0).ok()?;
            pair.events[j].x.copy_from_slice(x);
        }
        let [e0, e1] = &mut pair.events;
        pair.solver
            .integrate(&mut ws.phases[0].sys, [e0, e1], self.spec.section.t_max)
    }

    /// The residuals `r` at `x` from lane `lane` of [`run2`](Self::run2), which stopped
    /// with `stop`.
    fn finish_lane(
        &self,
        lane: usize,
        stop: Result<Stop, IntegrateError>,
        x: &[f64],
        r: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        let Stop::Event { t, .. } = stop? else {
            return Err(PointFailure::EventNotFound {
                t_max: self.spec.section.t_max,
            });
        };
        let pair = ws.pair.as_ref().expect("invariant: run2 used the pair");
        let (_, y) = pair.solver.state(lane);
        ws.end.clear();
        ws.end.extend_from_slice(y);
        ws.phase_times.clear();
        ws.phase_times.push(t);
        self.residuals(t, x, r, ws)?;
        Ok(Crossing { t })
    }
}
