//! The search pipeline (scan → seeds → Newton → de-duplication → convergence test) and
//! the per-gait report.

use std::ops::ControlFlow;
use std::sync::atomic::AtomicUsize;
use std::time::Instant;

use gaitfind_dynamics::ode::{DenseStep, StepObserver};
use rayon::prelude::*;

use crate::clusters::{solve_clustered, solve_every, Cells};
use crate::error::SearchError;
use crate::halfmap::{HalfMap, ModelHalfMap};
use crate::newton::{same, KnownRoots, Newton, NewtonReport};
use crate::scan::{thread_pool, Axis, GridScan, Par, Progress, ScanReport, SeedCell};
use crate::timing::{CountingMap, SearchTimings};

/// Which way a gait travels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Travel {
    /// The new support is ahead (+x).
    Forward,
    /// The new support is behind (−x).
    Backward,
    /// The swing hand or foot returns to the support (|spacing| < 1e-6 m).
    Returns,
}

/// The direction of travel of a gait with handhold or step spacing `spacing` (m); `None`
/// when the spacing is NaN or infinite (the spacing expression failed at the end state),
/// which has no direction: a NaN compares false with everything and would read as backward.
fn travel(spacing: f64) -> Option<Travel> {
    if !spacing.is_finite() {
        return None;
    }
    Some(if spacing.abs() < 1e-6 {
        Travel::Returns
    } else if spacing > 0.0 {
        Travel::Forward
    } else {
        Travel::Backward
    })
}

/// The grabbing or touching-down point at the end of the mirrored half (docs/physics.md §4.6's
/// collisionless-touchdown conditions: zero height and velocity; for a touchdown that
/// shares the load smoothly also zero vertical acceleration and negative vertical jerk).
#[derive(Debug, Clone, PartialEq)]
pub struct Touchdown {
    /// Time of the touchdown (s): twice the half period, less the last phase's start.
    pub t: f64,
    /// Height (m).
    pub height: f64,
    /// Velocity (m/s).
    pub velocity: [f64; 2],
    /// Acceleration (m/s²).
    pub acceleration: [f64; 2],
    /// Jerk (m/s³).
    pub jerk: [f64; 2],
}

/// One solution of a search.
#[derive(Debug, Clone, PartialEq)]
pub struct GaitReport {
    /// The unknowns.
    pub x: Vec<f64>,
    /// Residuals at `x`.
    pub residual: Vec<f64>,
    /// ‖r‖∞.
    pub residual_norm: f64,
    /// Newton converged.
    pub converged: bool,
    /// Newton iterations from the start (the convergence test's re-solves not counted).
    pub iterations: usize,
    /// Digits of `x` that agree with a re-solve at a ten times tighter integrator tolerance
    /// than [`solve_tolerance`](Self::solve_tolerance) (NaN without the convergence test;
    /// see [`SearchOptions::target_digits`]).
    pub digits: f64,
    /// The integrator tolerance at which `x` (and everything else reported here) was
    /// obtained: the search's, or a tighter one when the convergence test had to tighten
    /// it to reach [`SearchOptions::target_digits`].
    pub solve_tolerance: f64,
    /// The model stays at rest over the whole half-map (no rate above [`REST_RATE`]):
    /// a rest state satisfies the symmetry conditions at any section time, so it is a
    /// root of the half-map but not a gait. Such solutions are listed after the gaits.
    pub trivial: bool,
    /// Section time: half the period (s).
    pub half_period: f64,
    /// Start energy above the all-hanging rest state q = 0 (J).
    pub energy: f64,
    /// `energy / energy_ref`, when the search defines a reference.
    pub energy_ratio: Option<f64>,
    /// Handhold spacing or step length (m), when the search defines it.
    pub spacing: Option<f64>,
    /// Direction of travel, when the spacing is defined and finite.
    pub travel: Option<Travel>,
    /// Sign reversals of each coordinate's rate over the first phase.
    pub reversals: Vec<usize>,
    /// Each watched expression with its smallest and largest value over the first phase.
    pub watch: Vec<(String, f64, f64)>,
    /// Each `at_start` expression with its value at the start state.
    pub at_start: Vec<(String, f64)>,
    /// The touchdown point at the end of the mirrored half, when the search names one.
    pub touchdown: Option<Touchdown>,
    /// One-sided contact report of a gait standing on the ground (smallest stance normal
    /// force, lowest point); `None` for a hanging model.
    pub contact: Option<crate::trajectory::ContactReport>,
    /// Contacts that let go at the start of a phase, with their acceleration away from
    /// the support (negative: not physical).
    pub lift_offs: Vec<crate::trajectory::LiftOff>,
    /// Start state `[q, q̇]`.
    pub start_state: Vec<f64>,
    /// Section state `[q, q̇]`.
    pub end_state: Vec<f64>,
    /// The gait's Floquet multipliers ([`HalfMap::floquet`]): `None` when the map defines
    /// no cycle to linearise, `Some(Err)` when the linearisation failed at `x`.
    pub floquet: Option<Result<crate::Floquet, String>>,
    /// A step map's impact at the section and its step; `None` for a half-map.
    pub step: Option<StepMapReport>,
}

/// What a step-map solution does in one step (docs/physics.md: step maps).
#[derive(Debug, Clone, PartialEq)]
pub struct StepMapReport {
    /// Step time: the section time (s).
    pub step_time: f64,
    /// The impact, checked: impulse and the old contact's release velocity.
    pub impact: crate::halfmap::ImpactCheck,
    /// Why this zero of P(x) − x is not a gait (the ground would pull, or the old contact
    /// would not leave it), with the numbers; `None` for a gait.
    pub refused: Option<String>,
}

/// Tolerance on the largest multiplier's modulus for the stability verdict: within it of
/// 1 a gait is neutral.
pub const STABILITY_TOL: f64 = 1e-6;

/// Settings of a whole search.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchOptions {
    /// Newton settings.
    pub newton: Newton,
    /// Parallelism.
    pub par: Par,
    /// Solutions closer than this (relative, max-norm) are the same (default 1e-7).
    pub dedup_tol: f64,
    /// Run the convergence test (default true).
    pub convergence_test: bool,
    /// Digits the convergence test asks for (default 9). Every solution is re-solved at a
    /// ten times tighter integrator tolerance and the digits of `x` that agree are counted;
    /// while fewer than this agree, the tolerance is tightened ten times again (down to
    /// [`TIGHTEST_TOLERANCE`]) and the last two solutions are compared. The reported
    /// solution is the one with the most digits so far, with the tolerance it was solved
    /// at ([`GaitReport::solve_tolerance`]). 0 (or NaN) keeps the single re-solve.
    pub target_digits: f64,
    /// Scan a [refinable](GridScan::refinable) grid coarse to fine
    /// ([`GridScan::run_refined`]) instead of whole (default true).
    pub refine: bool,
    /// End a Newton solve from a scan's cell once it comes within `dedup_tol` of a root
    /// that a solve of an earlier round converged to ([`solve_cells`],
    /// [`Newton::solve_joining`]; default true). Such a solve would converge to a
    /// solution the de-duplication merges with that root; `false` solves every start to
    /// its own end.
    pub join_known: bool,
}

impl SearchOptions {
    /// The tolerance Newton solves from a scan's cells join known roots within, if they do.
    pub fn join_tol(&self) -> Option<f64> {
        self.join_known.then_some(self.dedup_tol)
    }
}

/// The tightest integrator tolerance the convergence test tightens to (relative = absolute).
/// Below about 100 ε (ε = 2.2e-16, double precision) the step size control cannot tell
/// truncation error from rounding, and re-solves stop agreeing better.
pub const TIGHTEST_TOLERANCE: f64 = 1e-14;

/// A solution whose rates all stay below this (rad/s, or m/s for a floating root's
/// position) at every sampled instant of the half-map is at rest: [`GaitReport::trivial`].
pub const REST_RATE: f64 = 1e-6;

impl Default for SearchOptions {
    fn default() -> Self {
        Self {
            newton: Newton::default(),
            par: Par::all(),
            dedup_tol: 1e-7,
            convergence_test: true,
            target_digits: 9.0,
            refine: true,
            join_known: true,
        }
    }
}

/// Everything a search found.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchReport {
    /// The scan, if one ran.
    pub scan: Option<ScanReport>,
    /// Newton starts (seeds from the scan, or the given starts).
    pub starts: Vec<Vec<f64>>,
    /// Newton results for every start, in order.
    pub newton: Vec<NewtonReport>,
    /// Distinct converged solutions: the gaits by increasing energy, then the trivial ones
    /// ([`GaitReport::trivial`]).
    pub solutions: Vec<GaitReport>,
    /// Where the time went, and the half-maps each stage evaluated.
    pub timings: SearchTimings,
    /// The Newton starts taken from other searches, if any: the last
    /// `starts_from.starts.len()` of [`starts`](Self::starts) (set by the caller of
    /// [`search_with`] or [`finish_search`]).
    pub starts_from: Option<StartsFromReport>,
}

/// What one source search gave.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceReport {
    /// The search's name.
    pub name: String,
    /// Grid points scanned.
    pub points: usize,
    /// Grid points where its map failed.
    pub failed_points: usize,
    /// Its solutions (bracketed roots for a one-unknown search).
    pub solutions: usize,
    /// Sign-change cells that were discontinuities (one-unknown searches).
    pub jumps: usize,
}

/// The Newton starts taken from other searches
/// ([`starts_from`](crate::starts_from::starts_from)).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StartsFromReport {
    /// Each source search, in the order given.
    pub sources: Vec<SourceReport>,
    /// The distinct starts, in this search's unknowns.
    pub starts: Vec<Vec<f64>>,
    /// End states whose unknowns fell outside the ranges of this search's `unknowns` grid
    /// (left out).
    pub outside_range: usize,
    /// Wall seconds solving the sources.
    pub seconds: f64,
}

impl SearchReport {
    /// Grid points whose evaluation failed.
    pub fn failures(&self) -> usize {
        self.scan.as_ref().map_or(0, |s| s.failures())
    }

    /// The grid points whose evaluation failed, counted by kind
    /// ([`PointFailure::kind`](crate::halfmap::PointFailure::kind)).
    pub fn failure_kinds(&self) -> std::collections::BTreeMap<&'static str, usize> {
        self.scan
            .as_ref()
            .map_or_else(Default::default, ScanReport::failure_kinds)
    }

    /// The solutions that only the starts from other searches found: the distinct
    /// solutions of all starts less those of the scan's own.
    pub fn found_only_by_starts_from(&self, map: &ModelHalfMap, dedup_tol: f64) -> usize {
        let Some(sf) = &self.starts_from else {
            return 0;
        };
        let own = self.newton.len().saturating_sub(sf.starts.len());
        let all = distinct_solves(map, &self.newton, dedup_tol).len();
        all - distinct_solves(map, &self.newton[..own], dedup_tol).len()
    }
}

/// The default grid of a search: the spec's axes, with `points` overriding the number of
/// points per axis (one number for all axes, or one per axis; from `--grid`).
///
/// # Errors
/// [`SearchError::Invalid`] when an unknown has no range for an `unknowns` grid, a range
/// is empty or not finite, an axis has fewer than 2 points, or the point counts do not
/// match the axes.
pub fn default_grid(map: &ModelHalfMap, points: Option<&[usize]>) -> Result<GridScan, SearchError> {
    let place = |k: &str| format!("search.{}.{k}", map.name());
    let axes = map
        .spec()
        .grid_axes(&place, points, true)?
        .expect("invariant: ranges required");
    Ok(GridScan {
        axes: axes
            .into_iter()
            .map(|(r, points)| Axis {
                lo: r[0],
                hi: r[1],
                points,
            })
            .collect(),
    })
}

/// Follows the first phase: sign reversals of every rate, and the range of the watched
/// expressions (sampled at four points per step and at the step ends).
struct Tracker<'a> {
    n: usize,
    sign: Vec<i8>,
    count: Vec<usize>,
    y: Vec<f64>,
    qdd: Vec<f64>,
    eom: &'a gaitfind_dynamics::Eom,
    ws: gaitfind_dynamics::Workspace<f64>,
    watch: &'a [crate::quantity::Compiled],
    x: &'a [f64],
    range: Vec<(f64, f64)>,
    buf: Vec<f64>,
}

impl Tracker<'_> {
    fn sample(&mut self, t: f64) {
        let n = self.n;
        let needs = self.watch.iter().any(|c| c.needs_accel());
        let qdd = if needs {
            let (q, qd) = self.y.split_at(n);
            self.eom
                .qdd_to(q, qd, &mut self.qdd, &mut self.ws)
                .ok()
                .map(|_| &self.qdd[..])
        } else {
            None
        };
        let inp = crate::quantity::Inputs {
            t,
            x: self.x,
            y: &self.y,
            qdd,
        };
        for (c, r) in self.watch.iter().zip(self.range.iter_mut()) {
            let v = c.eval(self.eom, &inp, &mut self.buf);
            r.0 = r.0.min(v);
            r.1 = r.1.max(v);
        }
    }
}

impl StepObserver for Tracker<'_> {
    fn on_step(&mut self, dense: &DenseStep<'_>) -> ControlFlow<()> {
        let (a, b) = (dense.t_start(), dense.t_end());
        for k in 0..=4 {
            let t = a + (b - a) * (k as f64) / 4.0;
            if dense.eval_to(t, &mut self.y).is_err() {
                continue;
            }
            if !self.watch.is_empty() {
                self.sample(t);
            }
            if k == 0 {
                continue;
            }
            for i in 0..self.n {
                // Rates within 1e-10 rad/s of zero (a start at rest, a section on a rate
                // zero) carry no sign.
                let v = self.y[self.n + i];
                let s = if v > 1e-10 {
                    1
                } else if v < -1e-10 {
                    -1
                } else {
                    0
                };
                if s != 0 {
                    if self.sign[i] != 0 && s != self.sign[i] {
                        self.count[i] += 1;
                    }
                    self.sign[i] = s;
                }
            }
        }
        ControlFlow::Continue(())
    }
}

/// Integrates the last phase on from the section for as long as the last phase had lasted:
/// by the time-reversal symmetry that is the mirror image of the last phase's start, where
/// the touchdown point arrives.
fn touchdown_finite_range(map: &ModelHalfMap, x: &[f64]) -> Option<Touchdown> {
    use gaitfind_dynamics::ode::{Method, Solver, Tolerances};
    let (body, local) = map.touchdown_point()?;
    let mut ws = map.workspace();
    map.run_observed(x, &mut ws, &mut ()).ok()?;
    let times = ws.phase_times().to_vec();
    let t_sec = *times.last()?;
    let t_start = if times.len() > 1 {
        times[times.len() - 2]
    } else {
        0.0
    };
    let t_end = match map.spec().touchdown_at {
        crate::spec::TouchdownAt::Mirror => 2.0 * t_sec - t_start,
        crate::spec::TouchdownAt::Section => t_sec,
    };
    let eom = map.last_eom().clone();
    let n = eom.n_coords();
    let mut sys = gaitfind_dynamics::MultibodySystem::new(eom.clone());
    let tol = (map.tolerance() * 1e-2).max(1e-14);
    let mut s = Solver::new(Method::Dopri5, 2 * n, Tolerances::scalar(tol, tol)).ok()?;
    s.reset(t_sec, ws.end_state()).ok()?;
    if t_end > t_sec {
        s.integrate(&mut sys, &mut (), t_end, &mut ()).ok()?;
    }
    let y = s.state().1.to_vec();
    let (q, qd) = y.split_at(n);
    let mut qdd = vec![0.0; n];
    eom.qdd_to(q, qd, &mut qdd, &mut eom.workspace()).ok()?;
    let mut qddd = vec![0.0; n];
    eom.qddd_to(q, qd, &qdd, &mut qddd, &mut eom.workspace())
        .ok()?;
    let k = eom.point(body, local, q, qd, Some(&qdd), Some(&qddd));
    Some(Touchdown {
        t: t_end,
        height: k.pos[1],
        velocity: k.vel,
        acceleration: k.acc,
        jerk: k.jerk,
    })
}

/// Digits in which `a` agrees with `b` (relative to the larger of |a| and 1, max-norm),
/// between 0 and 16.
fn agreeing_digits(a: &[f64], b: &[f64]) -> f64 {
    let d = a
        .iter()
        .zip(b)
        .map(|(a, b)| (a - b).abs() / a.abs().max(1.0))
        .fold(0.0f64, f64::max);
    (-d.max(1e-16).log10()).clamp(0.0, 16.0)
}

/// The convergence test of one solution (see [`SearchOptions::target_digits`]): the
/// solution to report (`None`: `nr` on `map` itself, else the tighter map and the re-solve
/// on it) and its digits.
fn convergence_test(
    map: &ModelHalfMap,
    nr: &NewtonReport,
    opts: &SearchOptions,
) -> (Option<(ModelHalfMap, NewtonReport)>, f64) {
    if !opts.convergence_test {
        return (None, f64::NAN);
    }
    let mut cur: Option<(ModelHalfMap, NewtonReport)> = None;
    let mut best: (Option<(ModelHalfMap, NewtonReport)>, f64) = (None, f64::NEG_INFINITY);
    let mut tol = map.tolerance();
    loop {
        let x = cur.as_ref().map_or(&nr.x, |c| &c.1.x);
        tol /= 10.0;
        let tight = map.with_tolerance(tol);
        let again = opts.newton.refine(&tight, x, &mut tight.workspace());
        let converged = again.converged();
        let digits = if converged {
            agreeing_digits(x, &again.x)
        } else {
            0.0
        };
        if digits > best.1 {
            best = (cur.take(), digits);
        }
        // The slack absorbs the rounding of the repeated division.
        let can_tighten = tol / 10.0 >= TIGHTEST_TOLERANCE * (1.0 - 1e-9);
        let enough = digits >= opts.target_digits || opts.target_digits.is_nan();
        if enough || !converged || !can_tighten {
            return best;
        }
        cur = Some((tight, again));
    }
}

/// Follows every phase for the largest rate along the half-map (sampled like [`Tracker`]),
/// and passes the first phase's steps on to the [`Tracker`].
struct Motion<'a, 'b> {
    first: &'a mut Tracker<'b>,
    max_rate: f64,
}

impl crate::halfmap::PhaseObserver for Motion<'_, '_> {
    fn on_phase_step(&mut self, phase: usize, dense: &DenseStep<'_>) -> ControlFlow<()> {
        let (a, b) = (dense.t_start(), dense.t_end());
        let n = dense.dim() / 2;
        for k in 0..=4 {
            let t = a + (b - a) * (k as f64) / 4.0;
            for i in n..2 * n {
                self.max_rate = self.max_rate.max(dense.eval_component(t, i).abs());
            }
        }
        if phase == 0 {
            self.first.on_step(dense)
        } else {
            ControlFlow::Continue(())
        }
    }
}

/// Builds the report of one converged solution after the convergence test (which may
/// replace it by its re-solve at a tighter tolerance, see [`SearchOptions::target_digits`]).
pub fn gait_report(map: &ModelHalfMap, nr: &NewtonReport, opts: &SearchOptions) -> GaitReport {
    let iterations = nr.iterations;
    let (tightened, digits) = convergence_test(map, nr, opts);
    let (map, nr) = tightened.as_ref().map_or((map, nr), |(m, r)| (m, r));
    let mut ws = map.workspace();
    let eom0 = map.eom().clone();
    let nc = eom0.n_coords();
    let mut obs = Tracker {
        n: nc,
        sign: vec![0; nc],
        count: vec![0; nc],
        y: vec![0.0; 2 * nc],
        qdd: vec![0.0; nc],
        eom: &eom0,
        ws: eom0.workspace(),
        watch: map.watch_exprs(),
        x: &nr.x,
        range: vec![(f64::INFINITY, f64::NEG_INFINITY); map.watch_exprs().len()],
        buf: vec![0.0; 64],
    };
    let mut motion = Motion {
        first: &mut obs,
        max_rate: 0.0,
    };
    let run = map.run_traced(&nr.x, &mut ws, &mut motion);
    let at_rest = run.is_ok() && motion.max_rate < REST_RATE;
    let (half_period, end_state, spacing) = match run {
        Ok(c) => {
            let sp = map
                .spacing_expr()
                .map(|e| map.eval_at_end(e, c.t, &nr.x, &mut ws));
            (c.t, ws.end_state().to_vec(), sp)
        }
        Err(_) => (f64::NAN, vec![f64::NAN; 2 * nc], None),
    };
    let start_state = ws.start_state().to_vec();
    let floquet = map
        .floquet(&nr.x, &mut ws)
        .map(|r| r.map_err(|e| e.to_string()));
    let step = step_report(map, &nr.x, half_period);
    let watch: Vec<(String, f64, f64)> = map
        .watch_exprs()
        .iter()
        .zip(&obs.range)
        .map(|(c, r)| (c.text().to_string(), r.0, r.1))
        .collect();
    let at_start: Vec<(String, f64)> = {
        let (q, qd) = start_state.split_at(nc);
        let mut qdd = vec![0.0; nc];
        let ok = eom0.qdd_to(q, qd, &mut qdd, &mut eom0.workspace()).is_ok();
        let inp = crate::quantity::Inputs {
            t: 0.0,
            x: &nr.x,
            y: &start_state,
            qdd: ok.then_some(&qdd[..]),
        };
        let mut buf = vec![0.0; 64];
        map.at_start_exprs()
            .iter()
            .map(|c| (c.text().to_string(), c.eval(&eom0, &inp, &mut buf)))
            .collect()
    };
    let eom = map.eom();
    let mut wsf = eom.workspace();
    let zero = vec![0.0; nc];
    let e_rest = eom.energy(&zero, &zero, &mut wsf).total();
    let energy = eom
        .energy(&start_state[..nc], &start_state[nc..], &mut wsf)
        .total()
        - e_rest;
    GaitReport {
        x: nr.x.clone(),
        residual: nr.residual.clone(),
        residual_norm: nr.residual_norm,
        converged: nr.converged(),
        iterations,
        digits,
        solve_tolerance: map.tolerance(),
        trivial: at_rest,
        half_period,
        energy,
        energy_ratio: map.energy_ref().map(|e| energy / e),
        travel: spacing.and_then(travel),
        spacing,
        touchdown: touchdown_finite_range(map, &nr.x),
        contact: crate::trajectory::contact_report(map, &nr.x).ok().flatten(),
        lift_offs: crate::trajectory::lift_offs(map, &nr.x).unwrap_or_default(),
        reversals: obs.count.clone(),
        watch,
        at_start,
        start_state,
        end_state,
        floquet,
        step,
    }
}

/// The step of a step-map solution at `x` with section time `t` (`None` for a half-map,
/// or when the impact cannot be computed).
fn step_report(map: &ModelHalfMap, x: &[f64], t: f64) -> Option<StepMapReport> {
    let impact = map.impact_check(x)?.ok()?;
    Some(StepMapReport {
        step_time: t,
        refused: impact.refusal(),
        impact,
    })
}

/// Runs a whole search: the scan (unless `starts` are given), Newton from every seed,
/// de-duplication (mirror images and period copies included) and the per-solution
/// reports.
///
/// # Errors
/// [`SearchError`] for an invalid grid.
pub fn search(
    map: &ModelHalfMap,
    grid: Option<&GridScan>,
    starts: &[Vec<f64>],
    opts: &SearchOptions,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<SearchReport, SearchError> {
    search_with(map, grid, starts, &[], opts, progress)
}

/// [`search`] with `more` Newton starts after the scan's (or the given) ones, such as
/// those of [`starts_from`](crate::starts_from::starts_from). Their solves come last, so
/// a solution both find is the scan's, bit for bit as without them.
///
/// # Errors
/// As [`search`].
pub fn search_with(
    map: &ModelHalfMap,
    grid: Option<&GridScan>,
    starts: &[Vec<f64>],
    more: &[Vec<f64>],
    opts: &SearchOptions,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<SearchReport, SearchError> {
    let n = map.n_unknowns();
    for s in starts.iter().chain(more) {
        if s.len() != n {
            return Err(SearchError::DimensionMismatch {
                expected: n,
                found: s.len(),
            });
        }
    }
    let started = Instant::now();
    let mut timings = SearchTimings::default();
    let (scan, starts) = match grid {
        Some(g) if starts.is_empty() => {
            let counted = CountingMap::new(map);
            let scan = if opts.refine {
                g.run_refined(&counted, opts.par, progress)?
            } else {
                g.run(&counted, opts.par, progress)?
            };
            timings.scan_maps = counted.maps();
            timings.scan_seconds = started.elapsed().as_secs_f64();
            (Some(scan), Vec::new())
        }
        _ => (None, starts.to_vec()),
    };
    let t_newton = Instant::now();
    let counted = CountingMap::new(map);
    let (mut starts, mut newton) = match (&scan, grid) {
        (Some(scan), Some(g)) => {
            let cells = cell_starts(map, &scan.seed_cells());
            solve_cells(
                map,
                g,
                &cells,
                opts.par,
                opts.join_tol(),
                || Box::new(counted.workspace()),
                |q, ws, known| {
                    let width = q.width();
                    let mut starts = q.map(|i| (i, &cells[i].1[..]));
                    Ok::<_, SearchError>(opts.newton.solve_many_joining(
                        &counted,
                        &mut starts,
                        width,
                        ws,
                        known,
                    ))
                },
            )?
        }
        _ => {
            let newton = solve_starts(&counted, &starts, &opts.newton, opts.par)?;
            (starts, newton)
        }
    };
    if !more.is_empty() {
        newton.extend(solve_more_starts(map, &counted, more, &newton, opts)?);
        starts.extend_from_slice(more);
    }
    timings.newton_maps = counted.maps();
    timings.newton_jacobians = counted.jacobians();
    timings.newton_seconds = t_newton.elapsed().as_secs_f64();
    let mut report = finish_search(map, scan, starts, newton, opts, timings)?;
    report.timings.total_seconds = started.elapsed().as_secs_f64();
    Ok(report)
}

/// The end of a [`search`] once Newton has run from every start: de-duplication in the
/// order of the starts (mirror images and period copies included), the per-solution
/// reports, and the order of the solutions. A search assembled from parts (the shards of
/// a scan, each with its own Newton solves) gives the same report as [`search`] when
/// `starts` and `newton` come in the same order, that of the scan's cells.
///
/// `timings` are those of the stages before; the report's add this stage's
/// [`finish_seconds`](SearchTimings::finish_seconds) (its `total_seconds` is the caller's to
/// set).
///
/// # Errors
/// [`SearchError::Invalid`] when the thread pool cannot be built.
pub fn finish_search(
    map: &ModelHalfMap,
    scan: Option<ScanReport>,
    starts: Vec<Vec<f64>>,
    newton: Vec<NewtonReport>,
    opts: &SearchOptions,
    mut timings: SearchTimings,
) -> Result<SearchReport, SearchError> {
    let started = Instant::now();
    let mirror = mirrors(map);
    let unique = distinct_solves(map, &newton, opts.dedup_tol);
    let reports = |nr: &&NewtonReport| gait_report(map, nr, opts);
    let mut solutions: Vec<GaitReport> = match opts.par {
        Par::Seq => unique.iter().map(reports).collect(),
        Par::Threads(t) => {
            let pool = thread_pool(t)?;
            pool.install(|| unique.par_iter().map(reports).collect())
        }
    };
    if mirror.iter().any(|m| *m != 1.0) {
        forward_mirrors(map, &mut solutions, &mirror, opts)?;
    }
    // Gaits by increasing energy, then the refused step-map zeros, then the trivial
    // solutions (at rest).
    let refused = |s: &GaitReport| s.step.as_ref().is_some_and(|st| st.refused.is_some());
    solutions.sort_by(|a, b| {
        a.trivial
            .cmp(&b.trivial)
            .then_with(|| refused(a).cmp(&refused(b)))
            .then_with(|| a.energy.total_cmp(&b.energy))
            .then_with(|| a.x[0].total_cmp(&b.x[0]))
    });
    timings.finish_seconds = started.elapsed().as_secs_f64();
    Ok(SearchReport {
        scan,
        starts,
        newton,
        solutions,
        timings,
        starts_from: None,
    })
}

/// The mirror factor ±1 of each unknown.
fn mirrors(map: &ModelHalfMap) -> Vec<f64> {
    map.spec()
        .unknowns
        .iter()
        .map(|u| u.mirror.unwrap_or(1.0))
        .collect()
}

/// The distinct converged solves of `newton`, in order, as [`search`] keeps them: a
/// solution within `tol` (relative, max-norm, modulo each unknown's period) of an earlier
/// one, or of its mirror image, is left out.
pub fn distinct_solves<'a>(
    map: &ModelHalfMap,
    newton: &'a [NewtonReport],
    tol: f64,
) -> Vec<&'a NewtonReport> {
    distinct(newton, &periods(map), &mirrors(map), tol)
}

/// The Newton starts of sign-change cells ([`GridScan::seed_cells`]): each cell's centre
/// as unknowns, with the cell's first corner; cells whose centre has no unknowns are left
/// out.
pub fn cell_starts<M: HalfMap>(map: &M, cells: &[SeedCell]) -> Vec<(usize, Vec<f64>)> {
    let n = map.n_unknowns();
    let mut ws = map.workspace();
    let mut xs = Vec::new();
    for c in cells {
        let mut x = vec![0.0; n];
        if map.grid_to_unknowns(&c.centre, &mut x, &mut ws).is_ok() {
            xs.push((c.base, x));
        }
    }
    xs
}

/// Newton from the sign-change cells `cells` of a scan of `grid` ([`cell_starts`], in
/// grid order), as [`search`] runs it: for a square system (as many conditions as
/// unknowns) on a grid of the unknowns, cluster by cluster of neighbouring cells
/// ([`solve_clustered`], the clusters side by side, in rounds), leaving out the cells of a
/// cluster whose root another of its cells has found; otherwise from every cell. `solve`
/// solves every cell (an index into `cells`) that the queue [`Cells`] hands it, with one
/// thread's `workspace`, given the roots that earlier rounds converged to (joined within
/// `join_tol`, relative; empty on the second path, and always when `join_tol` is `None`):
/// side by side, as [`Newton::solve_many_joining`] does, or one by one
/// ([`one_by_one`](crate::clusters::one_by_one)); `par` says how many threads.
/// Returns the starts solved from and their solves, in grid order; which cells are solved,
/// and their solves, do not depend on `par`.
///
/// # Errors
/// What `solve` returns, or [`SearchError::Invalid`] when the thread pool cannot be built.
pub fn solve_cells<W, E>(
    map: &ModelHalfMap,
    grid: &GridScan,
    cells: &[(usize, Vec<f64>)],
    par: Par,
    join_tol: Option<f64>,
    workspace: impl Fn() -> W + Sync + Send,
    solve: impl Fn(&mut Cells<'_>, &mut W, &KnownRoots) -> Result<Vec<(usize, NewtonReport)>, E>
        + Sync
        + Send,
) -> Result<(Vec<Vec<f64>>, Vec<NewtonReport>), E>
where
    E: Send + From<SearchError>,
{
    let clustered = map.n_unknowns() == map.n_conditions()
        && map.spec().grid.kind == crate::spec::GridKind::Unknowns;
    let none = KnownRoots::default();
    let solves: Vec<Option<NewtonReport>> = match (clustered, join_tol) {
        (true, Some(tol)) => {
            let known = KnownRoots::new(periods(map), tol);
            solve_clustered(grid, cells, par, known, workspace, solve)?
        }
        (true, None) => solve_clustered(grid, cells, par, none, workspace, |q, ws, _| {
            solve(q, ws, &KnownRoots::default())
        })?,
        (false, _) => solve_every(cells.len(), par, workspace, |i, ws| {
            let next = AtomicUsize::new(0);
            let one = [(0, i)];
            let mut q = Cells::new(&one, &next, 1);
            match solve(&mut q, ws, &none)?.pop() {
                Some((_, nr)) => Ok(nr),
                None => Err(E::from(SearchError::Invalid {
                    place: format!("Newton from sign-change cell {i}"),
                    reason: "the solve returned no report for it".into(),
                })),
            }
        })?
        .into_iter()
        .map(Some)
        .collect(),
    };
    Ok(cells
        .iter()
        .zip(solves)
        .filter_map(|((_, x), nr)| nr.map(|nr| (x.clone(), nr)))
        .unzip())
}

/// Each unknown's period, if it has one.
fn periods(map: &ModelHalfMap) -> Vec<Option<f64>> {
    map.spec().unknowns.iter().map(|u| u.period).collect()
}

/// The scan's Newton seeds ([`ScanReport::seeds`]) as unknowns, in order; seeds whose
/// grid point has no unknowns are left out.
#[cfg(test)]
pub(crate) fn seed_starts<M: HalfMap>(map: &M, scan: &ScanReport) -> Vec<Vec<f64>> {
    cell_starts(map, &scan.seed_cells())
        .into_iter()
        .map(|(_, x)| x)
        .collect()
}

/// Newton from every start, the reports in the order of the starts whatever `par`.
///
/// # Errors
/// [`SearchError::Invalid`] when the thread pool cannot be built.
pub fn solve_starts<M: HalfMap>(
    map: &M,
    starts: &[Vec<f64>],
    newton: &Newton,
    par: Par,
) -> Result<Vec<NewtonReport>, SearchError> {
    solve_every(
        starts.len(),
        par,
        || Box::new(map.workspace()),
        |i, ws| Ok(newton.solve(map, &starts[i], ws)),
    )
}

/// Newton from the starts `more` on `counted` (`map`, counted) after the solves `before`,
/// as [`search_with`] runs them: the reports in the order of the starts whatever
/// `opts.par`. With [`SearchOptions::join_known`] a solve ends at a root that one of
/// `before` converged to once it comes within `opts.dedup_tol` of it
/// ([`Newton::solve_joining`]); the roots are those of `before` alone, so the solves do not
/// depend on one another.
///
/// # Errors
/// [`SearchError::Invalid`] when the thread pool cannot be built.
pub fn solve_more_starts<M: HalfMap>(
    map: &ModelHalfMap,
    counted: &M,
    more: &[Vec<f64>],
    before: &[NewtonReport],
    opts: &SearchOptions,
) -> Result<Vec<NewtonReport>, SearchError> {
    let mut known = KnownRoots::new(periods(map), opts.dedup_tol);
    if opts.join_known {
        before.iter().for_each(|nr| known.push(nr));
    }
    solve_every(
        more.len(),
        opts.par,
        || Box::new(counted.workspace()),
        |i, ws| Ok(opts.newton.solve_joining(counted, &more[i], ws, &known)),
    )
}

/// The distinct converged solves of `newton`, in order: a solution within `tol` (relative,
/// max-norm, modulo each unknown's period) of an earlier one, or of its mirror image
/// (`mirror`: the factor ±1 of each unknown), is left out.
pub(crate) fn distinct<'a>(
    newton: &'a [NewtonReport],
    periods: &[Option<f64>],
    mirror: &[f64],
    tol: f64,
) -> Vec<&'a NewtonReport> {
    let has_mirror = mirror.iter().any(|m| *m != 1.0);
    let mut unique: Vec<&NewtonReport> = Vec::new();
    for nr in newton.iter().filter(|r| r.converged()) {
        let mirrored: Vec<f64> = nr.x.iter().zip(mirror).map(|(v, m)| v * m).collect();
        let dup = unique.iter().any(|u| {
            same(&u.x, &nr.x, periods, tol) || (has_mirror && same(&u.x, &mirrored, periods, tol))
        });
        if !dup {
            unique.push(nr);
        }
    }
    unique
}

/// Of a mirror pair, reports the one that travels forward: a solution travelling backward
/// is replaced by its mirror image when that solves and travels forward.
fn forward_mirrors(
    map: &ModelHalfMap,
    solutions: &mut [GaitReport],
    mirror: &[f64],
    opts: &SearchOptions,
) -> Result<(), SearchError> {
    let flip = |s: &mut GaitReport| {
        if s.travel == Some(Travel::Backward) {
            let mx: Vec<f64> = s.x.iter().zip(mirror).map(|(v, m)| v * m).collect();
            // The mirror image is solved at the tolerance `s` was: a solution the
            // convergence test tightened need not be within Newton's tolerance of a
            // root of the search's own map.
            let tightened = (s.solve_tolerance != map.tolerance())
                .then(|| map.with_tolerance(s.solve_tolerance));
            let at = tightened.as_ref().unwrap_or(map);
            let mut ws = at.workspace();
            let nr = opts.newton.solve(at, &mx, &mut ws);
            if nr.converged() {
                let r = gait_report(at, &nr, opts);
                if r.travel == Some(Travel::Forward) {
                    *s = r;
                }
            }
        }
    };
    match opts.par {
        Par::Seq => solutions.iter_mut().for_each(flip),
        Par::Threads(t) => {
            let pool = thread_pool(t)?;
            pool.install(|| solutions.par_iter_mut().for_each(flip));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{distinct, seed_starts, solve_starts, travel, Newton, Travel};
    use crate::scan::{Axis, GridScan, Par};
    use crate::toy::{Squares, SINE};

    #[test]
    fn travel_follows_the_sign_of_the_spacing() {
        assert_eq!(travel(1.7), Some(Travel::Forward));
        assert_eq!(travel(-0.2), Some(Travel::Backward));
        assert_eq!(travel(3e-7), Some(Travel::Returns));
        assert_eq!(travel(-3e-7), Some(Travel::Returns));
    }

    #[test]
    fn travel_of_a_nan_spacing_is_none() {
        assert_eq!(travel(f64::NAN), None);
        assert_eq!(travel(f64::INFINITY), None);
    }

    /// The distinct roots from the seeds of a scan of `map` over `axis` in every unknown,
    /// with the number of seeds.
    fn roots<M: crate::HalfMap>(
        map: &M,
        axis: Axis,
        periods: &[Option<f64>],
        mirror: &[f64],
    ) -> (usize, Vec<Vec<f64>>) {
        let grid = GridScan {
            axes: vec![axis; map.n_unknowns()],
        };
        let scan = grid.run(map, Par::Seq, &|_| {}).unwrap();
        let starts = seed_starts(map, &scan);
        let newton = solve_starts(map, &starts, &Newton::default(), Par::Seq).unwrap();
        assert!(newton.iter().all(|r| r.converged()), "{newton:?}");
        let unique = distinct(&newton, periods, mirror, 1e-7);
        (starts.len(), unique.iter().map(|r| r.x.clone()).collect())
    }

    #[test]
    fn seeds_converge_to_the_distinct_roots_once_each() {
        // On 9 points from −2 to 2 the roots ±1 of x² − 1 are grid points, so every root
        // lies in the corner of four cells that all change sign: 16 seeds, 4 roots.
        let axis = Axis {
            lo: -2.0,
            hi: 2.0,
            points: 9,
        };
        let (seeds, mut found) = roots(&Squares::new(2, 1.0), axis, &[None, None], &[1.0, 1.0]);
        assert_eq!(seeds, 16);
        found.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let expected = [[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]];
        assert_eq!(found.len(), 4, "{found:?}");
        for (x, r) in found.iter().zip(expected) {
            assert!((x[0] - r[0]).abs() < 1e-12 && (x[1] - r[1]).abs() < 1e-12);
        }
    }

    #[test]
    fn mirror_images_are_one_solution() {
        // With both unknowns mirrored (x → −x), (1, 1) is (−1, −1) and (1, −1) is (−1, 1).
        let axis = Axis {
            lo: -2.0,
            hi: 2.0,
            points: 9,
        };
        let (_, found) = roots(&Squares::new(2, 1.0), axis, &[None, None], &[-1.0, -1.0]);
        assert_eq!(found.len(), 2, "{found:?}");
        assert!(
            (found[0][0] * found[0][1] + found[1][0] * found[1][1]).abs() < 1e-12,
            "one of each pair: {found:?}"
        );
    }

    #[test]
    fn copies_a_period_apart_are_one_solution() {
        // sin x on −1..7 has the roots 0 (a grid point: two seeds), π and 2π; modulo 2π
        // the last is the first.
        let axis = Axis {
            lo: -1.0,
            hi: 7.0,
            points: 9,
        };
        let pi = std::f64::consts::PI;
        let (seeds, plain) = roots(&SINE, axis, &[None], &[1.0]);
        assert_eq!(seeds, 4);
        let plain: Vec<f64> = plain.iter().map(|x| x[0]).collect();
        assert_eq!(plain.len(), 3, "{plain:?}");
        for (x, r) in plain.iter().zip([0.0, pi, 2.0 * pi]) {
            assert!((x - r).abs() < 1e-12, "{plain:?}");
        }
        let (_, periodic) = roots(&SINE, axis, &[Some(2.0 * pi)], &[1.0]);
        assert_eq!(periodic.len(), 2, "{periodic:?}");
        assert!(periodic[0][0].abs() < 1e-12 && (periodic[1][0] - pi).abs() < 1e-12);
    }
}
