//! Two points of a DOPRI5 or DOP853 search integrated side by side ([`HalfMap::eval2`]), or
//! four of a single-phase one ([`HalfMap::eval4`]): the integrator takes every
//! point's steps in one pass, phase by phase, and each lane's result is bit for bit that of
//! its own run.
//!
//! The lanes run phase k together. A lane that meets its exit event idles until the others
//! have met their own; then each starts phase k + 1 from its own state at its own event
//! time (transferred into the next phase's coordinates as a run alone does). When one lane
//! fails, the others finish their remaining phases alone with the scalar integrators, from
//! where they stand.
//!
//! A batch of points ([`HalfMap::eval_many`]) keeps the lanes busy instead: phase k runs
//! for every point of the batch that reached it, and a lane whose point ends the phase
//! (at its exit event, or failing) starts the next such point at once
//! (`integrate_refill`), so no lane idles while points are left.

use gaitfind_dynamics::ode::{IntegrateError, Lane, Stop};

use super::event::SectionEvent;
use super::model::ModelHalfMap;
use super::problem::eval_in_groups;
use super::problem::{Crossing, HalfMap, PointFailure};
use super::workspace::{
    HalfMapWorkspace, LaneEnd, LaneSolver, PairWorkspace, PhaseWorkspace, Stream,
};

/// How many points a scan hands a paired map at once ([`HalfMap::batch`]).
pub(super) const BATCH: usize = 32;

/// Where a lane's run is: lane `j` of the pair or of the four-lane run.
#[derive(Clone, Copy)]
enum LaneOf {
    Pair(usize),
    Quad(usize),
}

impl ModelHalfMap {
    /// Whether the residual buffers `r` have the map's length and the tolerance is one the
    /// integrators take (else the points go to [`HalfMap::eval`], which says why not).
    fn fits(&self, r: &[&mut [f64]]) -> bool {
        let m = self.n_conditions();
        r.iter().all(|r| r.len() == m) && self.check_tolerance().is_ok()
    }

    /// [`HalfMap::eval2`]: both points in one paired integration when the search has
    /// one, else one after the other.
    pub(super) fn eval_pair(
        &self,
        x: [&[f64]; 2],
        r: [&mut [f64]; 2],
        ws: &mut HalfMapWorkspace,
    ) -> [Result<Crossing, PointFailure>; 2] {
        let run = match (self.fits(&r), &mut ws.pair) {
            (true, Some(pair)) => {
                self.run_lanes(x, pair, &mut ws.phases, &mut ws.buf, &mut ws.grad)
            }
            _ => None,
        };
        let Some(ends) = run else {
            let [r0, r1] = r;
            return [self.eval(x[0], r0, ws), self.eval(x[1], r1, ws)];
        };
        let mut lanes = ends.into_iter().zip(r);
        std::array::from_fn(|j| {
            let (end, rj) = lanes.next().expect("two lanes");
            self.finish_lane(LaneOf::Pair(j), end, x[j], rj, ws)
        })
    }

    /// [`HalfMap::eval4`]: the four points in one integration on four lanes when the
    /// workspace has one (see [`ModelHalfMap::lanes`]), else two pairs.
    pub(super) fn eval_quad(
        &self,
        x: [&[f64]; 4],
        r: [&mut [f64]; 4],
        ws: &mut HalfMapWorkspace,
    ) -> [Result<Crossing, PointFailure>; 4] {
        let run = match (self.fits(&r), &mut ws.quad) {
            (true, Some(quad)) => {
                self.run_lanes(x, quad, &mut ws.phases, &mut ws.buf, &mut ws.grad)
            }
            _ => None,
        };
        match run {
            Some(ends) => {
                let mut lanes = ends.into_iter().zip(r);
                std::array::from_fn(|j| {
                    let (end, rj) = lanes.next().expect("four lanes");
                    self.finish_lane(LaneOf::Quad(j), end, x[j], rj, ws)
                })
            }
            None if ws.quad.is_some() => {
                // The evaluation of all four failed somewhere: each point alone.
                let mut r = r.into_iter();
                std::array::from_fn(|j| {
                    let rj = r.next().expect("four residual buffers");
                    self.eval(x[j], rj, ws)
                })
            }
            None => {
                let [r0, r1, r2, r3] = r;
                let [a, b] = self.eval_pair([x[0], x[1]], [r0, r1], ws);
                let [c, d] = self.eval_pair([x[2], x[3]], [r2, r3], ws);
                [a, b, c, d]
            }
        }
    }

    /// The runs of the points `x` side by side through the phases, as long as every lane
    /// goes on; `None` if the integration of all lanes at once gave up (then
    /// [`HalfMap::eval`] has the answers). Lane `j`'s phase end times are then in
    /// `lw.times[j]`, its last end state in `lw.end[j]` (its start state in `lw.cur[j]` if
    /// it completed none).
    fn run_lanes<P: LaneSolver<N>, const N: usize>(
        &self,
        x: [&[f64]; N],
        lw: &mut PairWorkspace<P, N>,
        phases: &mut [PhaseWorkspace],
        buf: &mut [f64],
        grad: &mut [f64],
    ) -> Option<[LaneEnd; N]> {
        let d0 = 2 * self.eom.n_coords();
        let mut out: [Option<LaneEnd>; N] = std::array::from_fn(|_| None);
        for j in 0..N {
            lw.times[j].clear();
            if let Err(e) = self.start_state_to(x[j], &mut lw.cur[j][..d0], None, buf, grad) {
                out[j] = Some(Err(e));
            }
        }
        // Once a lane has stopped, the others go on alone from phase `done`.
        let settle = |out: [Option<LaneEnd>; N], done: usize| out.map(|o| o.unwrap_or(Ok(done)));
        if out.iter().any(Option::is_some) {
            return Some(settle(out, 0));
        }
        let t_max = self.spec.section.t_max;
        for (k, pp) in lw.phases.iter_mut().enumerate() {
            let d = 2 * self.phases[k].eom.n_coords();
            for j in 0..N {
                if k > 0 {
                    self.transfer_to(k, &lw.end[j], &mut lw.cur[j]);
                }
                let t = lw.times[j].last().copied().unwrap_or(0.0);
                pp.events[j].x.copy_from_slice(x[j]);
                if pp.events[j].cannot_occur(t, &lw.cur[j][..d]) {
                    out[j] = Some(Err(PointFailure::ExitUnreachable { phase: k }));
                } else if let Err(e) = pp.solver.reset(j, t, &lw.cur[j][..d]) {
                    out[j] = Some(Err(e.into()));
                }
            }
            if out.iter().any(Option::is_some) {
                return Some(settle(out, k));
            }
            let events = pp.events.each_mut();
            let stops = pp.solver.integrate(&mut phases[k].sys, events, t_max)?;
            for (j, stop) in stops.into_iter().enumerate() {
                match stop {
                    Ok(Stop::Event { t, .. }) => {
                        lw.times[j].push(t);
                        lw.end[j].clear();
                        lw.end[j].extend_from_slice(&pp.solver.state(j).1[..d]);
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

    /// [`HalfMap::eval_many`]: the points on refilled lanes ([`stream`](Self::stream)),
    /// else as [`eval_in_groups`].
    pub(super) fn eval_batch(
        &self,
        x: &[&[f64]],
        r: &mut [&mut [f64]],
        ws: &mut HalfMapWorkspace,
    ) -> Vec<Result<Crossing, PointFailure>> {
        assert_eq!(x.len(), r.len(), "one residual buffer per point");
        if x.len() < 2 || !self.fits(r) || ws.pair.is_none() {
            return eval_in_groups(self, x, r, ws);
        }
        let mut st = std::mem::take(&mut ws.stream);
        let HalfMapWorkspace {
            pair,
            quad,
            phases,
            buf,
            grad,
            cur,
            ..
        } = ws;
        match (quad.as_mut(), pair.as_mut()) {
            (Some(q), _) => self.stream(x, q, &mut st, phases, buf, grad, cur),
            (None, Some(p)) => self.stream(x, p, &mut st, phases, buf, grad, cur),
            (None, None) => unreachable!("checked above"),
        }
        let out = (0..x.len())
            .zip(r.iter_mut())
            .map(|(i, r)| match st.ends[i].take() {
                None => self.eval(x[i], r, ws),
                Some(end) => {
                    let done = end?;
                    let ph = st.phases;
                    ws.phase_times.clear();
                    ws.phase_times
                        .extend_from_slice(&st.times[i * ph..i * ph + done]);
                    let y = &st.y[i * st.width..];
                    if done == 0 {
                        let d0 = ws.y0.len();
                        ws.y0.copy_from_slice(&y[..d0]);
                    } else {
                        let d = 2 * self.phases[done - 1].eom.n_coords();
                        ws.end.clear();
                        ws.end.extend_from_slice(&y[..d]);
                    }
                    self.finish_copied(done, x[i], r, ws)
                }
            })
            .collect();
        ws.stream = st;
        out
    }

    /// Runs the points `x` through the phases on the lanes of `lw`, refilling each lane
    /// as its point ends a phase, into `st`. A phase with fewer points than lanes is left
    /// to the points' runs alone (`st.ends` says where each stands).
    #[allow(clippy::too_many_arguments)]
    fn stream<P: LaneSolver<N>, const N: usize>(
        &self,
        x: &[&[f64]],
        lw: &mut PairWorkspace<P, N>,
        st: &mut Stream,
        phases: &mut [PhaseWorkspace],
        buf: &mut [f64],
        grad: &mut [f64],
        tmp: &mut [f64],
    ) {
        let m = x.len();
        st.phases = self.phases.len();
        st.width = tmp.len();
        st.y.resize(m * st.width, 0.0);
        st.times.resize(m * st.phases, 0.0);
        st.ends.clear();
        let d0 = 2 * self.eom.n_coords();
        for (i, x) in x.iter().enumerate() {
            let y = &mut st.y[i * st.width..i * st.width + d0];
            st.ends
                .push(Some(self.start_state_to(x, y, None, buf, grad).map(|()| 0)));
        }
        let t_max = self.spec.section.t_max;
        for (k, pp) in lw.phases.iter_mut().enumerate() {
            st.queue.clear();
            st.queue
                .extend((0..m).filter(|&i| st.ends[i] == Some(Ok(k))));
            if st.queue.len() < N {
                return;
            }
            let d = 2 * self.phases[k].eom.n_coords();
            // Point `i` set up on a lane with the events `ev`: its start time, with its
            // start state in `tmp`; `None` (and its end in `st`) if it cannot start.
            let setup = |st: &mut Stream, tmp: &mut [f64], i: usize, ev: &mut SectionEvent| {
                let t = if k == 0 {
                    tmp[..d].copy_from_slice(&st.y[i * st.width..][..d]);
                    0.0
                } else {
                    self.transfer_to(k, &st.y[i * st.width..], tmp);
                    st.times[i * st.phases + k - 1]
                };
                ev.x.copy_from_slice(x[i]);
                if ev.cannot_occur(t, &tmp[..d]) {
                    st.ends[i] = Some(Err(PointFailure::ExitUnreachable { phase: k }));
                    return None;
                }
                Some(t)
            };
            let mut next = 0;
            let mut on_lane = [None; N];
            for (j, ev) in pp.events.iter_mut().enumerate() {
                while on_lane[j].is_none() && next < st.queue.len() {
                    let i = st.queue[next];
                    next += 1;
                    let Some(t) = setup(st, tmp, i, ev) else {
                        continue;
                    };
                    match pp.solver.reset(j, t, &tmp[..d]) {
                        Ok(()) => on_lane[j] = Some(i),
                        Err(e) => st.ends[i] = Some(Err(e.into())),
                    }
                }
            }
            if on_lane.iter().any(Option::is_none) {
                // Too few points could start: they run alone from here.
                return;
            }
            let refill = |j: usize,
                          stop: Result<Stop, IntegrateError>,
                          lane: &mut Lane<'_>,
                          ev: &mut SectionEvent| {
                let i = on_lane[j]
                    .take()
                    .expect("invariant: a point on every running lane");
                st.ends[i] = Some(match stop {
                    Ok(Stop::Event { t, .. }) => {
                        st.times[i * st.phases + k] = t;
                        st.y[i * st.width..][..d].copy_from_slice(&lane.state().1[..d]);
                        Ok(k + 1)
                    }
                    Ok(_) => Err(PointFailure::EventNotFound { t_max }),
                    Err(e) => Err(e.into()),
                });
                while next < st.queue.len() {
                    let i = st.queue[next];
                    next += 1;
                    let Some(t) = setup(st, tmp, i, ev) else {
                        continue;
                    };
                    match lane.restart(t, &tmp[..d]) {
                        Ok(()) => {
                            on_lane[j] = Some(i);
                            return;
                        }
                        Err(e) => st.ends[i] = Some(Err(e.into())),
                    }
                }
            };
            let events = pp.events.each_mut();
            if pp
                .solver
                .integrate_refill(&mut phases[k].sys, events, t_max, refill)
                .is_none()
            {
                // The points on the lanes then are evaluated alone, the rest go on alone.
                for i in on_lane.into_iter().flatten() {
                    st.ends[i] = None;
                }
                return;
            }
        }
    }

    /// The rest of a point's run alone from phase `done` (its state and phase times
    /// already in the workspace, as [`finish_lane`](Self::finish_lane) leaves them), and
    /// its residuals `r`.
    fn finish_copied(
        &self,
        done: usize,
        x: &[f64],
        r: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        let t = ws.phase_times.last().copied().unwrap_or(0.0);
        let c = self.run_rest(done, t, x, ws)?;
        self.residuals(c.t, x, r, ws)?;
        Ok(c)
    }

    /// The residuals `r` at `x` from the lane `from` of [`run_lanes`](Self::run_lanes),
    /// which ended with `end`: the phases it did not complete there run alone first.
    fn finish_lane(
        &self,
        from: LaneOf,
        end: LaneEnd,
        x: &[f64],
        r: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        let done = end?;
        let HalfMapWorkspace {
            pair,
            quad,
            phase_times,
            y0,
            end: ws_end,
            ..
        } = ws;
        let invariant = "invariant: run_lanes used these lanes";
        let (times, cur, last) = match from {
            LaneOf::Pair(j) => pair.as_ref().expect(invariant).lane(j),
            LaneOf::Quad(j) => quad.as_ref().expect(invariant).lane(j),
        };
        phase_times.clear();
        phase_times.extend_from_slice(times);
        if done == 0 {
            let d0 = y0.len();
            y0.copy_from_slice(&cur[..d0]);
        } else {
            ws_end.clear();
            ws_end.extend_from_slice(last);
        }
        self.finish_copied(done, x, r, ws)
    }
}
