//! Points of a DOPRI5 or DOP853 search integrated side by side on SIMD lanes: a scan's
//! batches ([`HalfMap::eval_many`]), and two or four points at once ([`HalfMap::eval2`],
//! [`HalfMap::eval4`]). Each point's result is bit for bit that of its own run.
//!
//! Phase k runs for every point that reached it. A lane whose point ends the phase (at its
//! exit event, or failing) starts the next such point at once (`integrate_refill`), so no
//! lane idles while points are left; then each point that met its exit event starts phase
//! k + 1 from its own state at its own event time (transferred into the next phase's
//! coordinates as a run alone does). Points left over when fewer than the lanes remain
//! in a phase finish their phases alone with the scalar integrators, from where they
//! stand.

use gaitfind_dynamics::ode::{IntegrateError, Lane, Stop};

use super::event::SectionEvent;
use super::model::ModelHalfMap;
use super::problem::{Crossing, HalfMap, PointFailure};
use super::workspace::{HalfMapWorkspace, LaneSolver, PairWorkspace, PhaseWorkspace, Stream};

/// How many points a scan hands a paired map at once ([`HalfMap::batch`]).
pub(super) const BATCH: usize = 32;

impl ModelHalfMap {
    /// Whether the residual buffers `r` have the map's length and the tolerance is one the
    /// integrators take (else the points go to [`HalfMap::eval`], which says why not).
    fn fits(&self, r: &[&mut [f64]]) -> bool {
        let m = self.n_conditions();
        r.iter().all(|r| r.len() == m) && self.check_tolerance().is_ok()
    }

    /// [`HalfMap::eval2`]: both points side by side ([`eval_lanes`](Self::eval_lanes)).
    pub(super) fn eval_pair(
        &self,
        x: [&[f64]; 2],
        r: [&mut [f64]; 2],
        ws: &mut HalfMapWorkspace,
    ) -> [Result<Crossing, PointFailure>; 2] {
        let mut r = r;
        let out = self.eval_lanes(&x, None, &mut r, ws);
        out.try_into().expect("invariant: a result per point")
    }

    /// [`HalfMap::eval4`]: the four points side by side ([`eval_lanes`](Self::eval_lanes)).
    pub(super) fn eval_quad(
        &self,
        x: [&[f64]; 4],
        r: [&mut [f64]; 4],
        ws: &mut HalfMapWorkspace,
    ) -> [Result<Crossing, PointFailure>; 4] {
        let mut r = r;
        let out = self.eval_lanes(&x, None, &mut r, ws);
        out.try_into().expect("invariant: a result per point")
    }

    /// [`HalfMap::eval_many`], or with `t_limit` [`HalfMap::eval_many_until`]: the points
    /// on refilled lanes, four of them when the workspace has four lanes
    /// ([`ModelHalfMap::lanes`]) and there are four points, else two
    /// ([`stream`](Self::stream)); one at a time for a search without lanes.
    ///
    /// # Panics
    /// If `x` and `r` (and `t_limit`) differ in length.
    pub(super) fn eval_lanes(
        &self,
        x: &[&[f64]],
        t_limit: Option<&[f64]>,
        r: &mut [&mut [f64]],
        ws: &mut HalfMapWorkspace,
    ) -> Vec<Result<Crossing, PointFailure>> {
        assert_eq!(x.len(), r.len(), "one residual buffer per point");
        let alone = |i: usize, r: &mut [f64], ws: &mut HalfMapWorkspace| match t_limit {
            Some(l) => self.eval_until(x[i], r, ws, l[i]),
            None => self.eval(x[i], r, ws),
        };
        if x.len() < 2 || !self.fits(r) || ws.pair.is_none() {
            return r
                .iter_mut()
                .enumerate()
                .map(|(i, r)| alone(i, r, ws))
                .collect();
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
        match (quad.as_mut().filter(|_| x.len() >= 4), pair.as_mut()) {
            (Some(q), _) => self.stream(x, t_limit, q, &mut st, phases, buf, grad, cur),
            (None, Some(p)) => self.stream(x, t_limit, p, &mut st, phases, buf, grad, cur),
            (None, None) => unreachable!("checked above"),
        }
        let out = (0..x.len())
            .zip(r.iter_mut())
            .map(|(i, r)| match st.ends[i].take() {
                None => alone(i, r, ws),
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
                    let t = ws.phase_times.last().copied().unwrap_or(0.0);
                    let c = match t_limit {
                        Some(l) => self.run_rest_until(done, t, x[i], ws, l[i])?,
                        None => self.run_rest(done, t, x[i], ws)?,
                    };
                    self.residuals(c.t, x[i], r, ws)?;
                    Ok(c)
                }
            })
            .collect();
        ws.stream = st;
        out
    }

    /// Runs the points `x` through the phases on the lanes of `lw`, refilling each lane
    /// as its point ends a phase, into `st`; point `i` stops as
    /// [`HalfMap::eval_until`] does at `t_limit[i]`. A phase with fewer points than lanes
    /// is left to the points' runs alone (`st.ends` says where each stands).
    #[allow(clippy::too_many_arguments)]
    fn stream<P: LaneSolver<N>, const N: usize>(
        &self,
        x: &[&[f64]],
        t_limit: Option<&[f64]>,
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
                        Ok(()) => {
                            on_lane[j] = Some(i);
                            if let Some(l) = t_limit {
                                pp.solver.stop_after(j, l[i]);
                            }
                        }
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
                    Ok(Stop::Observer { .. }) => Err(PointFailure::TooLate {
                        t_limit: t_limit.map_or(f64::INFINITY, |l| l[i]),
                    }),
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
                            if let Some(l) = t_limit {
                                lane.stop_after(l[i]);
                            }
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
}
