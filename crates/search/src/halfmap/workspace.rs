//! The scratch of one thread ([`HalfMapWorkspace`]): the integrators of every phase and
//! of the paired run, and the buffers of start states, derivatives and results.

use gaitfind_dynamics::ode::{
    DormandPrince45x2, DormandPrince45x4, DormandPrince45x4A, DormandPrince853x2,
    DormandPrince853x4, DormandPrince853x4A, IntegrateError, Lane, Method, Solver, Stats, Stop,
    Tolerances,
};
use gaitfind_dynamics::{Dual, MultibodySystem, VariationalSystem, Workspace};

use super::event::SectionEvent;
use super::model::ModelHalfMap;
use super::problem::{HalfMap, PointFailure};

/// Integrators of one phase.
#[derive(Debug)]
pub(super) struct PhaseWorkspace {
    pub(super) solver: Solver,
    pub(super) sys: MultibodySystem,
    pub(super) vsolver: Option<(Solver, VariationalSystem)>,
    pub(super) event: SectionEvent,
}

/// The paired integrator of the search's method.
#[derive(Debug)]
pub(super) enum PairSolver {
    // Boxed: the two pairs' inline state differs by a few hundred bytes, and a pair is
    // built once per workspace, so the indirection costs nothing per step.
    Dopri5(Box<DormandPrince45x2>),
    Dop853(Box<DormandPrince853x2>),
}

impl PairSolver {
    /// The pair for `method` (DOPRI5 or DOP853) for systems of dimension `dim` at
    /// tolerance `tol`; `None` for a method without one.
    fn new(method: Method, dim: usize, tol: f64) -> Option<Self> {
        let opts = method.default_options(tol, tol);
        let valid = "invariant: tolerance validated in new()";
        match method {
            Method::Dopri5 => Some(Self::Dopri5(Box::new(
                DormandPrince45x2::new(dim, opts).expect(valid),
            ))),
            Method::Dop853 => Some(Self::Dop853(Box::new(
                DormandPrince853x2::new(dim, opts).expect(valid),
            ))),
            Method::Radau5 => None,
        }
    }
}

/// An integrator of `N` points of a phase side by side: the pair of the search's method, or
/// [`QuadSolver`].
pub(super) trait LaneSolver<const N: usize> {
    /// Starts lane `lane` at `t0`, `y0`.
    fn reset(&mut self, lane: usize, t0: f64, y0: &[f64]) -> Result<(), IntegrateError>;
    /// Makes lane `lane` stop after its first accepted step beyond `t` (s) without its
    /// event, until its next reset (see `DormandPrince45x2::stop_after`).
    fn stop_after(&mut self, lane: usize, t: f64);
    /// Integrates every lane to its event or `t_end`, handing each stop to `refill`, which
    /// may start the lane on another point (see `DormandPrince45x2::integrate_refill`);
    /// `None` if an evaluation of all lanes at once failed.
    fn integrate_refill(
        &mut self,
        sys: &mut MultibodySystem,
        events: [&mut SectionEvent; N],
        t_end: f64,
        refill: impl FnMut(usize, Result<Stop, IntegrateError>, &mut Lane<'_>, &mut SectionEvent),
    ) -> Option<()>;
}

/// Four points of a DOPRI5 or DOP853 search side by side, on
/// [`F64x4`](gaitfind_dynamics::ode::F64x4) or, for the AVX2 copy chosen at run time, on
/// [`F64x4A`](gaitfind_dynamics::ode::F64x4A) ([`ModelHalfMap::quad_on_avx2_copy`]).
#[derive(Debug)]
pub(super) enum QuadSolver {
    Dopri5(Box<DormandPrince45x4>),
    Dop853(Box<DormandPrince853x4>),
    Dopri5A(Box<DormandPrince45x4A>),
    Dop853A(Box<DormandPrince853x4A>),
}

impl QuadSolver {
    /// The four lanes for `method` (DOPRI5 or DOP853) for systems of dimension `dim` at
    /// tolerance `tol`, on [`F64x4A`](gaitfind_dynamics::ode::F64x4A) if `array`; `None` for a
    /// method without them.
    fn new(method: Method, dim: usize, tol: f64, array: bool) -> Option<Self> {
        let opts = method.default_options(tol, tol);
        let valid = "invariant: tolerance validated in new()";
        match (method, array) {
            (Method::Dopri5, false) => Some(Self::Dopri5(Box::new(
                DormandPrince45x4::new(dim, opts).expect(valid),
            ))),
            (Method::Dop853, false) => Some(Self::Dop853(Box::new(
                DormandPrince853x4::new(dim, opts).expect(valid),
            ))),
            (Method::Dopri5, true) => Some(Self::Dopri5A(Box::new(
                DormandPrince45x4A::new(dim, opts).expect(valid),
            ))),
            (Method::Dop853, true) => Some(Self::Dop853A(Box::new(
                DormandPrince853x4A::new(dim, opts).expect(valid),
            ))),
            (Method::Radau5, _) => None,
        }
    }
}

/// [`LaneSolver`] of `N` lanes for the enum `$solver` of the DOPRI5 and DOP853 lane
/// solvers (with the variants `$v`): each method forwarded to the variant's solver.
macro_rules! lane_solver {
    ($solver:ident, $n:literal, $($v:ident),*) => {
        impl LaneSolver<$n> for $solver {
            fn reset(&mut self, lane: usize, t0: f64, y0: &[f64]) -> Result<(), IntegrateError> {
                match self {
                    $(Self::$v(p) => p.reset(lane, t0, y0),)*
                }
            }

            fn stop_after(&mut self, lane: usize, t: f64) {
                match self {
                    $(Self::$v(p) => p.stop_after(lane, t),)*
                }
            }

            fn integrate_refill(
                &mut self,
                sys: &mut MultibodySystem,
                events: [&mut SectionEvent; $n],
                t_end: f64,
                refill: impl FnMut(
                    usize,
                    Result<Stop, IntegrateError>,
                    &mut Lane<'_>,
                    &mut SectionEvent,
                ),
            ) -> Option<()> {
                match self {
                    $(Self::$v(p) => p.integrate_refill(sys, events, t_end, refill),)*
                }
            }
        }
    };
}

lane_solver!(PairSolver, 2, Dopri5, Dop853);
lane_solver!(QuadSolver, 4, Dopri5, Dop853, Dopri5A, Dop853A);

/// The integrator and events of one phase for `N` points side by side.
#[derive(Debug)]
pub(super) struct PairPhase<P, const N: usize> {
    pub(super) solver: P,
    pub(super) events: [SectionEvent; N],
}

/// The integrators and events of every phase for `N` points side by side.
#[derive(Debug)]
pub(super) struct PairWorkspace<P, const N: usize> {
    pub(super) phases: Vec<PairPhase<P, N>>,
}

/// How far a point of a run on lanes got: the number of phases it completed (the rest it
/// runs alone), or why it failed.
pub(super) type LaneEnd = Result<usize, PointFailure>;

/// The points of one [`HalfMap::eval_many`] on lanes that are refilled: each point's
/// state, phase end times and how far it got.
#[derive(Debug, Default)]
pub(super) struct Stream {
    /// Point `i`'s state at `i · width`: its start state, then its state at the end of the
    /// last phase it completed (in that phase's coordinates).
    pub(super) y: Vec<f64>,
    /// The room for one point's state: the largest phase's state size.
    pub(super) width: usize,
    /// Point `i`'s end time of phase `k` at `i · phases + k`.
    pub(super) times: Vec<f64>,
    /// The map's number of phases.
    pub(super) phases: usize,
    /// How far point `i` got, `None` for a point to evaluate alone (the run of all lanes at
    /// once gave up while it was on a lane).
    pub(super) ends: Vec<Option<LaneEnd>>,
    /// The points that start the current phase, in order.
    pub(super) queue: Vec<usize>,
}

/// Scratch of one thread for a [`ModelHalfMap`].
#[derive(Debug)]
pub struct HalfMapWorkspace {
    pub(super) phases: Vec<PhaseWorkspace>,
    /// For DOPRI5 and DOP853 searches (unless [unpaired](ModelHalfMap::unpaired)).
    pub(super) pair: Option<PairWorkspace<PairSolver, 2>>,
    /// For searches on four lanes ([`ModelHalfMap::lanes`]).
    pub(super) quad: Option<PairWorkspace<QuadSolver, 4>>,
    /// The points of the last [`HalfMap::eval_many`] on refilled lanes.
    pub(super) stream: Stream,
    pub(super) y0: Vec<f64>,
    pub(super) yv: Vec<f64>,
    pub(super) grad: Vec<f64>,
    pub(super) buf: Vec<f64>,
    pub(super) dbuf: Vec<Dual>,
    pub(super) dy: Vec<Dual>,
    pub(super) dx: Vec<Dual>,
    pub(super) dqdd: Vec<Dual>,
    pub(super) qdd: Vec<f64>,
    pub(super) cur: Vec<f64>,
    pub(super) end: Vec<f64>,
    pub(super) phase_times: Vec<f64>,
    pub(super) tangents: Vec<Vec<f64>>,
    pub(super) wsf: Workspace<f64>,
    pub(super) wsd: Workspace<Dual>,
}

impl HalfMapWorkspace {
    /// The state `[q, q̇]` (of the last phase's coordinates) at the section after the last
    /// successful evaluation.
    pub fn end_state(&self) -> &[f64] {
        &self.end
    }
    /// The start state `[q, q̇]` of the last evaluation.
    pub fn start_state(&self) -> &[f64] {
        &self.y0
    }
    /// The end time of every phase of the last evaluation (s; the last is the section).
    pub fn phase_times(&self) -> &[f64] {
        &self.phase_times
    }
    /// Work counters of the last evaluation, summed over the phases it reached
    /// (right-hand-side calls, attempted, accepted and rejected steps, and an implicit
    /// method's Jacobians and factorisations), the state integration only.
    pub fn stats(&self) -> Stats {
        let reached = (self.phase_times.len() + 1).min(self.phases.len());
        sum_stats(self.phases[..reached].iter().map(|p| p.solver.stats()))
    }

    /// Work counters of the variational integrations (state and sensitivity columns) of the
    /// last successful [`HalfMap::eval_jacobian`], summed over the phases: how many steps the
    /// Jacobian's integration took, against [`HalfMapWorkspace::stats`] of a plain map.
    pub fn jacobian_stats(&self) -> Stats {
        sum_stats(
            self.phases
                .iter()
                .filter_map(|p| p.vsolver.as_ref().map(|(solver, _)| solver.stats())),
        )
    }
}

/// The counters of several integrations added up.
fn sum_stats(stats: impl Iterator<Item = Stats>) -> Stats {
    let mut s = Stats::default();
    for q in stats {
        s.n_rhs += q.n_rhs;
        s.n_steps += q.n_steps;
        s.n_accepted += q.n_accepted;
        s.n_rejected += q.n_rejected;
        s.n_jacobian += q.n_jacobian;
        s.n_lu += q.n_lu;
    }
    s
}

impl ModelHalfMap {
    /// A fresh workspace: integrators for every phase (and for two points side by side in
    /// a DOPRI5 or DOP853 search), buffers sized for the largest phase.
    pub(super) fn new_workspace(&self) -> HalfMapWorkspace {
        let nu = self.n_unknowns();
        let tol = Tolerances::scalar(self.solver_tol(), self.solver_tol());
        let dmax = self
            .phases
            .iter()
            .map(|p| 2 * p.eom.n_coords())
            .max()
            .expect("invariant: a phase");
        let phases = self
            .phases
            .iter()
            .map(|p| PhaseWorkspace {
                solver: Solver::new(self.method(), 2 * p.eom.n_coords(), tol.clone())
                    .expect("invariant: tolerance validated in new()"),
                sys: MultibodySystem::new(p.eom.clone()),
                vsolver: None,
                event: SectionEvent::new(
                    p.qeom.clone(),
                    p.exit.clone(),
                    p.exit_spec,
                    &vec![0.0; nu],
                )
                .with_when(p.exit_when.clone()),
            })
            .collect();
        let wmax = self
            .phases
            .iter()
            .max_by_key(|p| p.eom.n_coords())
            .expect("invariant")
            .eom
            .clone();
        let pairable = matches!(self.method(), Method::Dopri5 | Method::Dop853);
        let pair = (self.paired && pairable).then(|| {
            self.lanes_workspace(|dim| {
                PairSolver::new(self.method(), dim, self.solver_tol())
                    .expect("invariant: DOPRI5 and DOP853 have a pair")
            })
        });
        let quad = (self.lanes() == 4).then(|| {
            self.lanes_workspace(|dim| {
                QuadSolver::new(
                    self.method(),
                    dim,
                    self.solver_tol(),
                    self.quad_on_avx2_copy(),
                )
                .expect("invariant: lanes() is 4 for DOPRI5 and DOP853 only")
            })
        });
        HalfMapWorkspace {
            phases,
            pair,
            quad,
            stream: Stream::default(),
            y0: vec![0.0; 2 * self.eom.n_coords()],
            yv: vec![0.0; dmax * (1 + nu)],
            grad: vec![0.0; nu],
            buf: vec![0.0; self.max_vars],
            dbuf: vec![Dual::default(); self.max_vars],
            dy: vec![Dual::default(); dmax],
            dx: vec![Dual::default(); nu],
            dqdd: vec![Dual::default(); dmax / 2],
            qdd: vec![0.0; dmax / 2],
            cur: vec![0.0; dmax],
            end: vec![0.0; 2 * self.last_eom().n_coords()],
            phase_times: Vec::with_capacity(self.phases.len()),
            tangents: vec![vec![0.0; dmax]; nu],
            wsf: wmax.workspace(),
            wsd: wmax.workspace(),
        }
    }
}

impl ModelHalfMap {
    /// The workspace of `N` points side by side, with the integrator `solver(dim)` of each
    /// phase, `dim` its state's size.
    fn lanes_workspace<P, const N: usize>(
        &self,
        solver: impl Fn(usize) -> P,
    ) -> PairWorkspace<P, N> {
        let nu = self.n_unknowns();
        PairWorkspace {
            phases: self
                .phases
                .iter()
                .map(|p| PairPhase {
                    solver: solver(2 * p.eom.n_coords()),
                    events: std::array::from_fn(|_| {
                        SectionEvent::new(
                            p.qeom.clone(),
                            p.exit.clone(),
                            p.exit_spec,
                            &vec![0.0; nu],
                        )
                        .with_when(p.exit_when.clone())
                    }),
                })
                .collect(),
        }
    }
}
