//! Two points of a DOPRI5 or DOP853 search integrated side by side ([`HalfMap::eval2`]): the paired
//! integrator takes both points' steps in one pass, phase by phase, and each lane's result
//! is bit for bit that of its own run.
//!
//! Both lanes run phase k together. A lane that meets its exit event idles until the other
//! has met its own; then each starts phase k + 1 from its own state at its own event time
//! (transferred into the next phase's coordinates as a run alone does). When one lane
//! fails, the other finishes its remaining phases alone with the scalar integrators, from
//! where it stands.

use gaitfind_dynamics::ode::Stop;

use super::model::ModelHalfMap;
use super::problem::{Crossing, HalfMap, PointFailure};
use super::workspace::HalfMapWorkspace;

/// How far a lane of the paired run got: the number of phases it completed (the rest it
/// runs alone), or why it failed.
type LaneEnd = Result<usize, PointFailure>;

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
        let m = self.n_conditions();
        let paired =
            ws.pair.is_some() && r0.len() == m && r1.len() == m && self.check_tolerance().is_ok();
        let Some([s0, s1]) = paired.then(|| self.run2(x, ws)).flatten() else {
            return [self.eval(x[0], r0, ws), self.eval(x[1], r1, ws)];
        };
        [
            self.finish_lane(0, s0, x[0], r0, ws),
            self.finish_lane(1, s1, x[1], r1, ws),
        ]
    }

    /// The runs of `x[0]` and `x[1]` side by side through the phases, as long as both
    /// go on; `None` if the paired integration gave up (then [`HalfMap::eval`] has the
    /// answers). Lane `j`'s phase end times are then in `ws.pair.times[j]`, its last end
    /// state in `ws.pair.end[j]` (its start state in `ws.pair.cur[j]` if it completed
    /// none).
    fn run2(&self, x: [&[f64]; 2], ws: &mut HalfMapWorkspace) -> Option<[LaneEnd; 2]> {
        let HalfMapWorkspace {
            pair,
            phases,
            buf,
            grad,
            ..
        } = ws;
        let pair = pair.as_mut()?;
        let d0 = 2 * self.eom.n_coords();
        let mut out: [Option<LaneEnd>; 2] = [None, None];
        for j in 0..2 {
            pair.times[j].clear();
            if let Err(e) = self.start_state_to(x[j], &mut pair.cur[j][..d0], None, buf, grad) {
                out[j] = Some(Err(e));
            }
        }
        // Once a lane has stopped, the other goes on alone from phase `done`.
        let settle = |out: [Option<LaneEnd>; 2], done: usize| out.map(|o| o.unwrap_or(Ok(done)));
        if out.iter().any(Option::is_some) {
            return Some(settle(out, 0));
        }
        let t_max = self.spec.section.t_max;
        for (k, pp) in pair.phases.iter_mut().enumerate() {
            let d = 2 * self.phases[k].eom.n_coords();
            for j in 0..2 {
                if k > 0 {
                    self.transfer_to(k, &pair.end[j], &mut pair.cur[j]);
                }
                let t = pair.times[j].last().copied().unwrap_or(0.0);
                pp.events[j].x.copy_from_slice(x[j]);
                if let Err(e) = pp.solver.reset(j, t, &pair.cur[j][..d]) {
                    out[j] = Some(Err(e.into()));
                }
            }
            if out.iter().any(Option::is_some) {
                return Some(settle(out, k));
            }
            let [e0, e1] = &mut pp.events;
            let stops = pp.solver.integrate(&mut phases[k].sys, [e0, e1], t_max)?;
            for (j, stop) in stops.into_iter().enumerate() {
                match stop {
                    Ok(Stop::Event { t, .. }) => {
                        pair.times[j].push(t);
                        pair.end[j].clear();
                        pair.end[j].extend_from_slice(&pp.solver.state(j).1[..d]);
                    }
                    Ok(_) => out[j] = Some(Err(PointFailure::EventNotFound { t_max })),
                    Err(e) => out[j] = Some(Err(e.into())),
                }
            }
            if out.iter().any(Option::is_some) {
                return Some(settle(out, k + 1));
            }
        }
        Some(settle(out, self.phases.len()))
    }

    /// The residuals `r` at `x` from lane `lane` of [`run2`](Self::run2), which ended with
    /// `end`: the phases it did not complete there run alone first.
    fn finish_lane(
        &self,
        lane: usize,
        end: LaneEnd,
        x: &[f64],
        r: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        let done = end?;
        let pair = ws.pair.as_ref().expect("invariant: run2 used the pair");
        ws.phase_times.clear();
        ws.phase_times.extend_from_slice(&pair.times[lane]);
        if done == 0 {
            let d0 = ws.y0.len();
            ws.y0.copy_from_slice(&pair.cur[lane][..d0]);
        } else {
            ws.end.clear();
            ws.end.extend_from_slice(&pair.end[lane]);
        }
        let t = ws.phase_times.last().copied().unwrap_or(0.0);
        let c = self.run_rest(done, t, x, ws)?;
        self.residuals(c.t, x, r, ws)?;
        Ok(c)
    }
}
