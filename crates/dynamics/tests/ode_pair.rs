//! `DormandPrince45x2`, `DormandPrince45x4` and `DormandPrince45x4A` against
//! `DormandPrince45`, `DormandPrince853x2`, `DormandPrince853x4` and `DormandPrince853x4A`
//! against `Dop853`: every lane's result, state, interpolant and counters must be the same
//! bits as integrating that lane alone; and `MultibodySystem`'s two- and four-lane
//! right-hand sides (on `F64x4` and on `F64x4A`) must equal its scalar one lane by lane for
//! every model file. The `F64x4A` solvers and kernels run on their AVX2 copies where the
//! processor has AVX2 (unless `GAITFIND_NO_AVX2` is set), so the tests check the copy this
//! machine runs.

use std::ops::ControlFlow;
use std::sync::Arc;

use gaitfind_dynamics::ode::{
    DenseStep, Direction, Dop853, DormandPrince45, DormandPrince45x2, DormandPrince45x4,
    DormandPrince45x4A, DormandPrince853x2, DormandPrince853x4, DormandPrince853x4A, EventSet,
    EventSpec, F64x2, F64x4, F64x4A, IntegrateError, Lane as Refill, OdeSystem, OdeSystem2,
    OdeSystem4, OdeSystem4A, RhsError, Stats, StepObserver, StepOptions, Stop,
};
use gaitfind_dynamics::{Eom, Model, MultibodySystem};

/// A pendulum coupled by a spring to an oscillator (4 states); the right-hand side fails
/// where |θ| exceeds `limit`.
struct Pendulum {
    limit: f64,
}

impl OdeSystem for Pendulum {
    fn dim(&self) -> usize {
        4
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        if y[0].abs() > self.limit {
            return Err(RhsError::NonFinite);
        }
        dydt[0] = y[2];
        dydt[1] = y[3];
        dydt[2] = -9.81 * y[0].sin() + 0.1 * (y[1] - y[0]);
        dydt[3] = -4.0 * y[1] - 0.1 * (y[1] - y[0]);
        Ok(())
    }
}

impl Pendulum {
    /// The derivatives of the `N` states `y[j]` at the times `t[j]` by the scalar
    /// right-hand side, component `i` of every lane in `out(i, lanes)`.
    fn by_lanes<const N: usize>(
        &mut self,
        t: [f64; N],
        y: [Vec<f64>; N],
        mut out: impl FnMut(usize, [f64; N]),
    ) -> Result<(), RhsError> {
        let mut d = [[0.0; 4]; N];
        for j in 0..N {
            self.rhs(t[j], &y[j], &mut d[j])?;
        }
        for i in 0..4 {
            out(i, std::array::from_fn(|j| d[j][i]));
        }
        Ok(())
    }
}

/// Lane by lane through the scalar right-hand side, which is what `rhs2` must equal.
impl OdeSystem2 for Pendulum {
    fn rhs2(&mut self, t: [f64; 2], y: &[F64x2], dydt: &mut [F64x2]) -> Result<(), RhsError> {
        let y = std::array::from_fn(|j| y.iter().map(|v| v.to_array()[j]).collect());
        self.by_lanes(t, y, |i, v| dydt[i] = F64x2::new(v))
    }
}

/// The same for `rhs4`.
impl OdeSystem4 for Pendulum {
    fn rhs4(&mut self, t: [f64; 4], y: &[F64x4], dydt: &mut [F64x4]) -> Result<(), RhsError> {
        let y = std::array::from_fn(|j| y.iter().map(|v| v.to_array()[j]).collect());
        self.by_lanes(t, y, |i, v| dydt[i] = F64x4::new(v))
    }
}

/// The same for `rhs4a`.
impl OdeSystem4A for Pendulum {
    fn rhs4a(&mut self, t: [f64; 4], y: &[F64x4A], dydt: &mut [F64x4A]) -> Result<(), RhsError> {
        let y = std::array::from_fn(|j| y.iter().map(|v| v.to_array()[j]).collect());
        self.by_lanes(t, y, |i, v| dydt[i] = F64x4A::new(v))
    }
}

/// Stops at the `k`-th falling zero of θ̇; also counts zeros of θ in either direction.
#[derive(Clone)]
struct Events {
    k: usize,
}

impl EventSet for Events {
    fn len(&self) -> usize {
        2
    }
    fn spec(&self, i: usize) -> EventSpec {
        match i {
            0 => EventSpec {
                direction: Direction::Either,
                occurrence: 0,
            },
            _ => EventSpec {
                direction: Direction::Falling,
                occurrence: self.k,
            },
        }
    }
    fn eval(&mut self, _t: f64, y: &[f64], g: &mut [f64]) {
        g[0] = y[0];
        g[1] = y[2];
    }
}

/// The two explicit schemes with a paired solver.
#[derive(Clone, Copy, Debug)]
enum Scheme {
    Dopri5,
    Dop853,
}

const SCHEMES: [Scheme; 2] = [Scheme::Dopri5, Scheme::Dop853];

/// What the checks need of a solver of `N` lanes, with the scalar solver `Alone` of its
/// scheme.
trait LaneSolver<const N: usize> {
    type Alone: AloneSolver;
    fn build(dim: usize, opts: StepOptions) -> Self;
    fn reset_lane(&mut self, j: usize, t0: f64, y0: &[f64]);
    fn stop_lane_after(&mut self, j: usize, t: f64);
    fn run<S: OdeSystem2 + OdeSystem4 + OdeSystem4A, E: EventSet>(
        &mut self,
        sys: &mut S,
        events: [&mut E; N],
        t_end: f64,
    ) -> Option<[Result<Stop, IntegrateError>; N]>;
    fn run_refill<S: OdeSystem2 + OdeSystem4 + OdeSystem4A, E: EventSet>(
        &mut self,
        sys: &mut S,
        events: [&mut E; N],
        t_end: f64,
        refill: impl FnMut(usize, Result<Stop, IntegrateError>, &mut Refill<'_>, &mut E),
    ) -> Option<()>;
    fn lane(&self, j: usize) -> Lane<'_>;
}

/// What the checks need of the scalar solver of the same scheme.
trait AloneSolver {
    fn build(dim: usize, opts: StepOptions) -> Self;
    fn run<S: OdeSystem, E: EventSet>(
        &mut self,
        t0: f64,
        y0: &[f64],
        sys: &mut S,
        events: &mut E,
        t_end: f64,
        obs: &mut impl StepObserver,
    ) -> Result<Stop, IntegrateError>;
    fn state(&self) -> (f64, &[f64]);
    fn stats(&self) -> Stats;
    fn dense(&self) -> DenseStep<'_>;
}

macro_rules! solvers {
    ($alone:ty: $($lanes:ty, $n:literal);*) => {
        $(impl LaneSolver<$n> for $lanes {
            type Alone = $alone;
            fn build(dim: usize, opts: StepOptions) -> Self {
                <$lanes>::new(dim, opts).expect("valid options")
            }
            fn reset_lane(&mut self, j: usize, t0: f64, y0: &[f64]) {
                self.reset(j, t0, y0).expect("valid start");
            }
            fn stop_lane_after(&mut self, j: usize, t: f64) {
                self.stop_after(j, t);
            }
            fn run<S: OdeSystem2 + OdeSystem4 + OdeSystem4A, E: EventSet>(
                &mut self,
                sys: &mut S,
                events: [&mut E; $n],
                t_end: f64,
            ) -> Option<[Result<Stop, IntegrateError>; $n]> {
                self.integrate(sys, events, t_end)
            }
            fn run_refill<S: OdeSystem2 + OdeSystem4 + OdeSystem4A, E: EventSet>(
                &mut self,
                sys: &mut S,
                events: [&mut E; $n],
                t_end: f64,
                refill: impl FnMut(usize, Result<Stop, IntegrateError>, &mut Refill<'_>, &mut E),
            ) -> Option<()> {
                self.integrate_refill(sys, events, t_end, refill)
            }
            fn lane(&self, j: usize) -> Lane<'_> {
                (self.state(j), self.stats(j), self.dense(j))
            }
        })*
        impl AloneSolver for $alone {
            fn build(dim: usize, opts: StepOptions) -> Self {
                <$alone>::new(dim, opts).expect("valid options")
            }
            fn run<S: OdeSystem, E: EventSet>(
                &mut self,
                t0: f64,
                y0: &[f64],
                sys: &mut S,
                events: &mut E,
                t_end: f64,
                obs: &mut impl StepObserver,
            ) -> Result<Stop, IntegrateError> {
                self.reset(t0, y0).expect("valid start");
                self.integrate(sys, events, t_end, obs)
            }
            fn state(&self) -> (f64, &[f64]) {
                <$alone>::state(self)
            }
            fn stats(&self) -> Stats {
                <$alone>::stats(self)
            }
            fn dense(&self) -> DenseStep<'_> {
                <$alone>::dense(self)
            }
        }
    };
}

solvers!(DormandPrince45: DormandPrince45x2, 2; DormandPrince45x4, 4; DormandPrince45x4A, 4);
solvers!(Dop853: DormandPrince853x2, 2; DormandPrince853x4, 4; DormandPrince853x4A, 4);

/// Runs `N` lanes of `L` on `sys` from `starts` with `events` and each lane alone with its
/// scalar solver, asserts that they agree bit for bit (result, event time, state,
/// counters, interpolant), and returns the lanes' results.
fn check_lanes<L: LaneSolver<N>, S, E, const N: usize>(
    sys: &mut S,
    opts: &StepOptions,
    starts: [(f64, &[f64]); N],
    events: &[E; N],
    t_end: f64,
) -> [Result<Stop, IntegrateError>; N]
where
    S: OdeSystem2 + OdeSystem4 + OdeSystem4A,
    E: EventSet + Clone,
{
    let d = sys.dim();
    let mut lanes = L::build(d, opts.clone());
    for (j, (t0, y0)) in starts.iter().enumerate() {
        lanes.reset_lane(j, *t0, y0);
    }
    let mut ev = events.clone();
    let got = lanes
        .run(sys, ev.each_mut(), t_end)
        .expect("the lanes' right-hand side succeeds");
    for (j, (t0, y0)) in starts.iter().enumerate() {
        let mut alone = L::Alone::build(d, opts.clone());
        let want = alone.run(*t0, y0, sys, &mut events[j].clone(), t_end, &mut ());
        assert_same_lane(j, (&got[j], lanes.lane(j)), (&want, &alone));
    }
    got
}

/// [`check_lanes`] on a pair of `P` (whose scalar solver is `A`).
fn check_pair<P, A, S, E>(
    sys: &mut S,
    opts: &StepOptions,
    starts: [(f64, &[f64]); 2],
    events: &[E; 2],
    t_end: f64,
) -> [Result<Stop, IntegrateError>; 2]
where
    P: LaneSolver<2, Alone = A>,
    A: AloneSolver,
    S: OdeSystem2 + OdeSystem4 + OdeSystem4A,
    E: EventSet + Clone,
{
    check_lanes::<P, S, E, 2>(sys, opts, starts, events, t_end)
}

/// A lane's state, counters and interpolant.
type Lane<'a> = ((f64, &'a [f64]), Stats, DenseStep<'a>);

/// Asserts that lane `j`'s result, state, counters and interpolant are bit for bit those of
/// the run alone, `want` and `alone`.
fn assert_same_lane<A: AloneSolver>(
    j: usize,
    (got, (state, stats, dp)): (&Result<Stop, IntegrateError>, Lane<'_>),
    (want, alone): (&Result<Stop, IntegrateError>, &A),
) {
    let bits = |(t, y): (f64, &[f64])| {
        (
            t.to_bits(),
            y.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        )
    };
    assert_eq!(got, want, "lane {j}: result");
    if let (Ok(Stop::Event { t: a, .. }), Ok(Stop::Event { t: b, .. })) = (got, want) {
        assert_eq!(a.to_bits(), b.to_bits(), "lane {j}: event time");
    }
    assert_eq!(bits(state), bits(alone.state()), "lane {j}: state");
    assert_eq!(stats, alone.stats(), "lane {j}: counters");
    let da = alone.dense();
    assert_eq!(
        (dp.t_start().to_bits(), dp.t_end().to_bits()),
        (da.t_start().to_bits(), da.t_end().to_bits()),
        "lane {j}: interpolant span"
    );
    for s in [0.0, 0.3, 0.7, 1.0] {
        let t = da.t_start() + s * (da.t_end() - da.t_start());
        for c in 0..state.1.len() {
            assert_eq!(
                dp.eval_component(t, c).to_bits(),
                da.eval_component(t, c).to_bits(),
                "lane {j}: interpolant at {t}"
            );
        }
    }
}

struct Case {
    scheme: Scheme,
    opts: StepOptions,
    starts: [(f64, [f64; 4]); 2],
    events: [Events; 2],
    t_end: f64,
    limit: f64,
}

impl Case {
    fn new(scheme: Scheme, starts: [(f64, [f64; 4]); 2], t_end: f64) -> Self {
        Self {
            scheme,
            opts: StepOptions::new(1e-9, 1e-9),
            starts,
            events: [Events { k: 3 }, Events { k: 3 }],
            t_end,
            limit: f64::INFINITY,
        }
    }

    /// Runs the pair and each lane alone, asserts that they agree bit for bit, and returns
    /// the lanes' results.
    fn check(&self) -> [Result<Stop, IntegrateError>; 2] {
        let mut sys = Pendulum { limit: self.limit };
        let [(t0, y0), (t1, y1)] = &self.starts;
        let starts = [(*t0, &y0[..]), (*t1, &y1[..])];
        let (o, e, t) = (&self.opts, &self.events, self.t_end);
        match self.scheme {
            Scheme::Dopri5 => {
                check_pair::<DormandPrince45x2, DormandPrince45, _, _>(&mut sys, o, starts, e, t)
            }
            Scheme::Dop853 => {
                check_pair::<DormandPrince853x2, Dop853, _, _>(&mut sys, o, starts, e, t)
            }
        }
    }
}

#[test]
fn lanes_of_different_lengths_match_their_scalar_runs() {
    for scheme in SCHEMES {
        // Small and large swings: different periods, so one lane stops long before the other
        // and idles; the second pair starts at different times.
        let got = Case::new(
            scheme,
            [(0.0, [0.3, 0.0, 0.0, 0.1]), (0.0, [2.5, 0.2, 0.0, 0.0])],
            100.0,
        )
        .check();
        assert!(
            got.iter()
                .all(|r| matches!(r, Ok(Stop::Event { index: 1, .. }))),
            "{got:?}"
        );
        let got = Case::new(
            scheme,
            [(1.5, [-1.0, 0.0, 0.5, 0.0]), (-2.0, [0.1, 1.0, 0.0, 0.0])],
            100.0,
        )
        .check();
        assert!(
            got.iter()
                .all(|r| matches!(r, Ok(Stop::Event { index: 1, .. }))),
            "{got:?}"
        );
    }
}

#[test]
fn a_lane_reaching_the_end_time_or_starting_there_matches() {
    for scheme in SCHEMES {
        // Lane 0's third falling zero (of a long period) comes after t_end = 10, lane 1's
        // (about 6 s) before it.
        let mut case = Case::new(
            scheme,
            [(0.0, [2.8, 0.0, 0.0, 0.0]), (0.0, [0.2, 0.0, 0.0, 0.0])],
            10.0,
        );
        let got = case.check();
        assert_eq!(got[0], Ok(Stop::Reached { t: 10.0 }));
        assert!(matches!(got[1], Ok(Stop::Event { .. })), "{got:?}");
        // A lane that starts at t_end has nothing to do.
        case.starts[1].0 = 10.0;
        let got = case.check();
        assert_eq!(got[1], Ok(Stop::Reached { t: 10.0 }));
    }
}

#[test]
fn rejected_steps_and_errors_in_one_lane_match() {
    for scheme in SCHEMES {
        // A far too large first step: rejections before the first acceptance and after.
        let mut case = Case::new(
            scheme,
            [(0.0, [1.0, 0.0, 0.0, 0.0]), (0.0, [2.0, 0.5, 0.0, 0.0])],
            50.0,
        );
        case.opts.initial_step = Some(2.0);
        let got = case.check();
        assert!(got.iter().all(Result::is_ok), "{got:?}");
        let mut alone = DormandPrince45::new(4, case.opts.clone()).expect("valid");
        alone.reset(0.0, &case.starts[1].1).expect("valid");
        alone
            .integrate(
                &mut Pendulum {
                    limit: f64::INFINITY,
                },
                &mut Events { k: 3 },
                50.0,
                &mut (),
            )
            .expect("runs");
        assert!(
            alone.stats().n_steps > alone.stats().n_accepted,
            "the case has rejections: {:?}",
            alone.stats()
        );
        // Too few steps for the slow lane: it fails with MaxSteps, the fast one finishes.
        let mut case = Case::new(
            scheme,
            [(0.0, [0.3, 0.0, 0.0, 0.0]), (0.0, [0.3, 0.0, 0.0, 0.0])],
            50.0,
        );
        case.events[1].k = 40;
        // DOP853 takes longer steps.
        case.opts.max_steps = match scheme {
            Scheme::Dopri5 => 400,
            Scheme::Dop853 => 60,
        };
        let got = case.check();
        assert!(matches!(got[0], Ok(Stop::Event { .. })), "{got:?}");
        assert!(
            matches!(got[1], Err(IntegrateError::MaxSteps { .. })),
            "{got:?}"
        );
        // A start whose derivative cannot be formed fails at once in its lane only.
        let mut case = Case::new(
            scheme,
            [(0.0, [0.3, 0.0, 0.0, 0.0]), (0.0, [2.0, 0.0, 0.0, 0.0])],
            50.0,
        );
        case.limit = 1.0;
        let got = case.check();
        assert!(matches!(got[0], Ok(Stop::Event { .. })), "{got:?}");
        assert!(matches!(got[1], Err(IntegrateError::Rhs { .. })), "{got:?}");
    }
}

#[test]
fn a_failing_paired_evaluation_gives_none() {
    // Lane 1 starts inside the limit but swings out of it during the run: the paired
    // right-hand side fails, and the pair says so instead of guessing which lane it was.
    let mut sys = Pendulum { limit: 1.0 };
    let mut pair = DormandPrince45x2::new(4, StepOptions::new(1e-9, 1e-9)).expect("valid");
    pair.reset(0, 0.0, &[0.3, 0.0, 0.0, 0.0]).expect("valid");
    pair.reset(1, 0.0, &[0.9, 0.0, 2.0, 0.0]).expect("valid");
    let (mut e0, mut e1) = (Events { k: 3 }, Events { k: 3 });
    assert!(pair.integrate(&mut sys, [&mut e0, &mut e1], 50.0).is_none());
    // Alone, the lane fails with the right-hand side's error.
    let mut alone = DormandPrince45::new(4, StepOptions::new(1e-9, 1e-9)).expect("valid");
    alone.reset(0.0, &[0.9, 0.0, 2.0, 0.0]).expect("valid");
    let r = alone.integrate(&mut sys, &mut Events { k: 3 }, 50.0, &mut ());
    assert!(matches!(r, Err(IntegrateError::Rhs { .. })), "{r:?}");
}

#[test]
fn a_failing_paired_evaluation_gives_none_with_dop853() {
    let mut sys = Pendulum { limit: 1.0 };
    let mut pair = DormandPrince853x2::new(4, StepOptions::new(1e-9, 1e-9)).expect("valid");
    pair.reset(0, 0.0, &[0.3, 0.0, 0.0, 0.0]).expect("valid");
    pair.reset(1, 0.0, &[0.9, 0.0, 2.0, 0.0]).expect("valid");
    let (mut e0, mut e1) = (Events { k: 3 }, Events { k: 3 });
    assert!(pair.integrate(&mut sys, [&mut e0, &mut e1], 50.0).is_none());
}

/// A fixed pseudo-random sequence (xorshift64), uniform in `[-scale, scale]`.
fn rng(mut seed: u64) -> impl FnMut(f64) -> f64 {
    move |scale: f64| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        scale * ((seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0)
    }
}

#[test]
fn random_starts_with_events_match_their_scalar_runs() {
    // Many seeded start states, start times, stopping occurrences and tolerances: lanes
    // that stop after one zero or after twelve, at very different times, some that
    // reach t_end, and some whose large swings force rejections.
    let mut rnd = rng(0x2545_F491_4F6C_DD1D);
    for scheme in SCHEMES {
        let mut stops = [0usize; 2];
        for round in 0..150 {
            let start = |rnd: &mut dyn FnMut(f64) -> f64| {
                (
                    rnd(1.0).abs() * 3.0,
                    [rnd(2.9), rnd(1.5), rnd(2.0), rnd(1.0)],
                )
            };
            let mut case = Case::new(scheme, [start(&mut rnd), start(&mut rnd)], 40.0);
            let k = |x: f64| 1 + (x.abs() * 12.0) as usize;
            case.events = [Events { k: k(rnd(1.0)) }, Events { k: k(rnd(1.0)) }];
            let tol = [1e-6, 1e-9, 1e-12][round % 3];
            case.opts = StepOptions::new(tol, tol);
            for r in case.check() {
                match r {
                    Ok(Stop::Event { .. }) => stops[0] += 1,
                    Ok(Stop::Reached { .. }) => stops[1] += 1,
                    other => panic!("{scheme:?}: {other:?}"),
                }
            }
        }
        // Both kinds of end occur, so both paths were compared.
        assert!(stops[0] > 50 && stops[1] > 5, "{scheme:?}: {stops:?}");
    }
}

/// Stops at the first zero of the first rate (the search's section of the two-link
/// model's half-map).
#[derive(Clone)]
struct FirstRateZero;

impl EventSet for FirstRateZero {
    fn len(&self) -> usize {
        1
    }
    fn spec(&self, _i: usize) -> EventSpec {
        EventSpec {
            direction: Direction::Either,
            occurrence: 0,
        }
    }
    fn eval(&mut self, _t: f64, y: &[f64], g: &mut [f64]) {
        g[0] = y[y.len() / 2];
    }
}

#[test]
fn random_two_link_half_maps_match_their_scalar_runs_on_two_and_four_lanes() {
    // The two-link model's paired right-hand side (the search's), from rest angles with
    // seeded random rates, to the first zero of the first rate or t = 5.
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/two_link.toml");
    let m = Model::from_toml_str(&std::fs::read_to_string(path).expect("readable"))
        .expect("valid model");
    let mut sys = MultibodySystem::new(Arc::new(Eom::new(&m)));
    let d = sys.dim();
    let mut rnd = rng(0x9E37_79B9_7F4A_7C15);
    let opts = StepOptions::new(1e-10, 1e-10);
    for _ in 0..100 {
        let mut start = || {
            let mut y = vec![0.0; d];
            for v in &mut y[d / 2..] {
                *v = rnd(12.0);
            }
            y
        };
        let (a, b) = (start(), start());
        let starts = [(0.0, &a[..]), (0.0, &b[..])];
        let ev = [FirstRateZero, FirstRateZero];
        let r8 = check_pair::<DormandPrince853x2, Dop853, _, _>(&mut sys, &opts, starts, &ev, 5.0);
        let r5 = check_pair::<DormandPrince45x2, DormandPrince45, _, _>(
            &mut sys, &opts, starts, &ev, 5.0,
        );
        assert!(r8.iter().chain(&r5).all(Result::is_ok), "{r8:?} {r5:?}");
        // And four lanes: these two and two more.
        let four = [a, b, start(), start()].map(|y| (0.0, y));
        let ev = [FirstRateZero, FirstRateZero, FirstRateZero, FirstRateZero];
        let r4 = check4(&mut sys, &opts, &four, &ev, 5.0);
        assert!(r4.iter().all(Result::is_ok), "{r4:?}");
    }
}

#[test]
fn multibody_rhs2_rhs4_and_rhs4a_equal_rhs_lane_by_lane_for_every_model() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models");
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .expect("models directory")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 10, "{files:?}");
    // A fixed pseudo-random sequence of states, angles up to ±8 rad and rates up to ±12.
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let mut rnd = move |scale: f64| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        scale * ((seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0)
    };
    for f in files {
        let m = Model::from_toml_str(&std::fs::read_to_string(&f).expect("readable"))
            .unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let mut sys = MultibodySystem::new(Arc::new(Eom::new(&m)));
        let d = sys.dim();
        let n = d / 2;
        for _ in 0..200 {
            let lanes: [Vec<f64>; 4] = std::array::from_fn(|_| {
                (0..d)
                    .map(|i| rnd(if i < n { 8.0 } else { 12.0 }))
                    .collect()
            });
            check_rhs4(&mut sys, &lanes, &f);
            check_rhs4a(&mut sys, &lanes, &f);
            let lanes = [lanes[0].clone(), lanes[1].clone()];
            let y2: Vec<F64x2> = (0..d)
                .map(|i| F64x2::new([lanes[0][i], lanes[1][i]]))
                .collect();
            let mut d2 = vec![F64x2::splat(0.0); d];
            let paired = sys.rhs2([0.0, 0.0], &y2, &mut d2);
            let mut ok = true;
            for (j, y) in lanes.iter().enumerate() {
                let mut dy = vec![0.0; d];
                match sys.rhs(0.0, y, &mut dy) {
                    Ok(()) => {
                        if paired.is_ok() {
                            for i in 0..d {
                                assert_eq!(
                                    d2[i].to_array()[j].to_bits(),
                                    dy[i].to_bits(),
                                    "{}: lane {j}, component {i} at {y:?}",
                                    f.display()
                                );
                            }
                        }
                    }
                    Err(_) => ok = false,
                }
            }
            assert_eq!(
                paired.is_ok(),
                ok,
                "{}: paired and scalar agree on failure",
                f.display()
            );
        }
    }
}

/// [`check_lanes`] on four lanes of both schemes (each lane of each checked against its
/// scalar run); returns DOP853's results, which the tests' expectations are about.
fn check4<S: OdeSystem2 + OdeSystem4 + OdeSystem4A, E: EventSet + Clone>(
    sys: &mut S,
    opts: &StepOptions,
    starts: &[(f64, Vec<f64>); 4],
    events: &[E; 4],
    t_end: f64,
) -> [Result<Stop, IntegrateError>; 4] {
    let starts = std::array::from_fn(|j| (starts[j].0, starts[j].1.as_slice()));
    let _ = check_lanes::<DormandPrince45x4, S, E, 4>(sys, opts, starts, events, t_end);
    let _ = check_lanes::<DormandPrince45x4A, S, E, 4>(sys, opts, starts, events, t_end);
    let a = check_lanes::<DormandPrince853x4A, S, E, 4>(sys, opts, starts, events, t_end);
    let r = check_lanes::<DormandPrince853x4, S, E, 4>(sys, opts, starts, events, t_end);
    assert_eq!(
        format!("{a:?}"),
        format!("{r:?}"),
        "F64x4A and F64x4 lanes agree"
    );
    r
}

/// Four pendulum starts `(t0, [θ, φ, θ̇, φ̇])`.
fn starts(s: [(f64, [f64; 4]); 4]) -> [(f64, Vec<f64>); 4] {
    s.map(|(t, y)| (t, y.to_vec()))
}

fn free() -> Pendulum {
    Pendulum {
        limit: f64::INFINITY,
    }
}

#[test]
fn four_lanes_of_different_lengths_and_ends_match_their_scalar_runs() {
    let opts = StepOptions::new(1e-9, 1e-9);
    // Small and large swings (different periods: lanes stop far apart and idle), start
    // times that differ, a lane whose third falling zero comes after t_end = 10 and one
    // that starts at t_end.
    let s = starts([
        (0.0, [0.3, 0.0, 0.0, 0.1]),
        (1.5, [-1.0, 0.0, 0.5, 0.0]),
        (0.0, [2.8, 0.0, 0.0, 0.0]),
        (10.0, [0.2, 0.0, 0.0, 0.0]),
    ]);
    let got = check4(
        &mut free(),
        &opts,
        &s,
        &[0; 4].map(|_| Events { k: 3 }),
        10.0,
    );
    assert!(
        matches!(got[0], Ok(Stop::Event { index: 1, .. })),
        "{got:?}"
    );
    assert!(
        matches!(got[1], Ok(Stop::Event { index: 1, .. })),
        "{got:?}"
    );
    assert_eq!(got[2], Ok(Stop::Reached { t: 10.0 }));
    assert_eq!(got[3], Ok(Stop::Reached { t: 10.0 }));
}

#[test]
fn rejections_and_failing_lanes_match_their_scalar_runs() {
    // A far too large first step (rejections) and a lane that runs out of steps.
    let mut opts = StepOptions::new(1e-9, 1e-9);
    opts.initial_step = Some(2.0);
    opts.max_steps = 120;
    let s = starts([
        (0.0, [1.0, 0.0, 0.0, 0.0]),
        (0.0, [0.3, 0.0, 0.0, 0.0]),
        (0.0, [2.0, 0.5, 0.0, 0.0]),
        (0.0, [0.5, 0.5, 0.0, 0.0]),
    ]);
    let ev = [3, 40, 3, 3].map(|k| Events { k });
    let got = check4(&mut free(), &opts, &s, &ev, 50.0);
    assert!(matches!(got[0], Ok(Stop::Event { .. })), "{got:?}");
    assert!(
        matches!(got[1], Err(IntegrateError::MaxSteps { .. })),
        "{got:?}"
    );
    let mut alone = Dop853::new(4, opts.clone()).expect("valid");
    alone.reset(0.0, &s[0].1).expect("valid");
    alone
        .integrate(&mut free(), &mut Events { k: 3 }, 50.0, &mut ())
        .expect("runs");
    assert!(
        alone.stats().n_steps > alone.stats().n_accepted,
        "the case has rejections: {:?}",
        alone.stats()
    );
    // A start whose derivative cannot be formed fails at once in its lane only; the lane
    // that fails first idles at another's state.
    let s = starts([
        (0.0, [2.0, 0.0, 0.0, 0.0]),
        (0.0, [0.3, 0.0, 0.0, 0.0]),
        (0.5, [0.2, 0.1, 0.0, 0.0]),
        (0.0, [0.5, 0.5, 0.0, 0.0]),
    ]);
    let ev = [0; 4].map(|_| Events { k: 3 });
    let opts = StepOptions::new(1e-9, 1e-9);
    let got = check4(&mut Pendulum { limit: 1.0 }, &opts, &s, &ev, 50.0);
    assert!(matches!(got[0], Err(IntegrateError::Rhs { .. })), "{got:?}");
    assert!(
        got[1..].iter().all(|r| matches!(r, Ok(Stop::Event { .. }))),
        "{got:?}"
    );
}

#[test]
fn a_failing_four_lane_evaluation_gives_none() {
    // Lane 2 starts inside the limit but swings out of it during the run.
    let mut four = DormandPrince853x4::new(4, StepOptions::new(1e-9, 1e-9)).expect("valid");
    for (j, y) in [
        [0.3, 0.0, 0.0, 0.0],
        [0.1, 0.0, 0.0, 0.0],
        [0.9, 0.0, 2.0, 0.0],
        [0.2; 4],
    ]
    .iter()
    .enumerate()
    {
        four.reset(j, 0.0, y).expect("valid");
    }
    let mut ev = [0; 4].map(|_| Events { k: 3 });
    let [e0, e1, e2, e3] = &mut ev;
    let r = four.integrate(&mut Pendulum { limit: 1.0 }, [e0, e1, e2, e3], 50.0);
    assert!(r.is_none());
}

#[test]
fn random_four_lane_starts_with_events_match_their_scalar_runs() {
    // Seeded start states, start times, stopping occurrences and tolerances: lanes that
    // stop after one zero or after twelve, some that reach t_end.
    let mut rnd = rng(0x2545_F491_4F6C_DD1D);
    let mut stops = [0usize; 2];
    for round in 0..100 {
        let s: [(f64, Vec<f64>); 4] = std::array::from_fn(|_| {
            (
                rnd(1.0).abs() * 3.0,
                vec![rnd(2.9), rnd(1.5), rnd(2.0), rnd(1.0)],
            )
        });
        let ev: [Events; 4] = std::array::from_fn(|_| Events {
            k: 1 + (rnd(1.0).abs() * 12.0) as usize,
        });
        let tol = [1e-6, 1e-9, 1e-12][round % 3];
        for r in check4(&mut free(), &StepOptions::new(tol, tol), &s, &ev, 40.0) {
            match r {
                Ok(Stop::Event { .. }) => stops[0] += 1,
                Ok(Stop::Reached { .. }) => stops[1] += 1,
                other => panic!("{other:?}"),
            }
        }
    }
    // Both kinds of end occur, so both paths were compared.
    assert!(stops[0] > 50 && stops[1] > 5, "{stops:?}");
}

/// `rhs4` of the four states `lanes` against `rhs` of each: the same bits in every lane,
/// and a failure exactly when some lane alone fails.
fn check_rhs4(sys: &mut MultibodySystem, lanes: &[Vec<f64>; 4], f: &std::path::Path) {
    let rhs4 = |s: &mut MultibodySystem, y: &[[f64; 4]], d: &mut [[f64; 4]]| {
        let y4: Vec<F64x4> = y.iter().map(|&v| F64x4::new(v)).collect();
        let mut d4 = vec![F64x4::splat(0.0); y.len()];
        let r = s.rhs4([0.0; 4], &y4, &mut d4);
        d.iter_mut().zip(&d4).for_each(|(o, v)| *o = v.to_array());
        r
    };
    check_four_lanes(sys, lanes, f, "F64x4", rhs4);
}

/// [`check_rhs4`] for `rhs4a`.
fn check_rhs4a(sys: &mut MultibodySystem, lanes: &[Vec<f64>; 4], f: &std::path::Path) {
    let rhs4a = |s: &mut MultibodySystem, y: &[[f64; 4]], d: &mut [[f64; 4]]| {
        let y4: Vec<F64x4A> = y.iter().map(|&v| F64x4A::new(v)).collect();
        let mut d4 = vec![F64x4A::splat(0.0); y.len()];
        let r = s.rhs4a([0.0; 4], &y4, &mut d4);
        d.iter_mut().zip(&d4).for_each(|(o, v)| *o = v.to_array());
        r
    };
    check_four_lanes(sys, lanes, f, "F64x4A", rhs4a);
}

/// A four-lane right-hand side `rhs4` (on the components' lanes as arrays) at the four
/// states `lanes` against `rhs` of each, as [`check_rhs4`] says.
fn check_four_lanes(
    sys: &mut MultibodySystem,
    lanes: &[Vec<f64>; 4],
    f: &std::path::Path,
    what: &str,
    rhs4: impl Fn(&mut MultibodySystem, &[[f64; 4]], &mut [[f64; 4]]) -> Result<(), RhsError>,
) {
    let d = sys.dim();
    let y4: Vec<[f64; 4]> = (0..d)
        .map(|i| std::array::from_fn(|j| lanes[j][i]))
        .collect();
    let mut d4 = vec![[0.0; 4]; d];
    let four = rhs4(sys, &y4, &mut d4);
    let mut ok = true;
    for (j, y) in lanes.iter().enumerate() {
        let mut dy = vec![0.0; d];
        match sys.rhs(0.0, y, &mut dy) {
            Ok(()) if four.is_ok() => {
                for i in 0..d {
                    assert_eq!(
                        d4[i][j].to_bits(),
                        dy[i].to_bits(),
                        "{}: {what} lane {j}, component {i} at {y:?}",
                        f.display()
                    );
                }
            }
            Ok(()) => {}
            Err(_) => ok = false,
        }
    }
    assert_eq!(
        four.is_ok(),
        ok,
        "{}: {what} lanes and scalar agree on failure",
        f.display()
    );
}

/// What a run leaves of a trajectory, as bits: its stop, end time and state, counters and
/// interpolant (span and values at four times).
fn fingerprint(
    stop: &Result<Stop, IntegrateError>,
    (t, y): (f64, &[f64]),
    stats: Stats,
    dense: &DenseStep<'_>,
) -> String {
    let mut out = format!("{stop:?} {:x} {stats:?}", t.to_bits());
    for v in y {
        out += &format!(" {:x}", v.to_bits());
    }
    let (a, b) = (dense.t_start(), dense.t_end());
    out += &format!(" [{:x} {:x}]", a.to_bits(), b.to_bits());
    for s in [0.0, 0.3, 0.7, 1.0] {
        for c in 0..y.len() {
            out += &format!(" {:x}", dense.eval_component(a + s * (b - a), c).to_bits());
        }
    }
    out
}

/// Breaks after the first step that ends beyond `t`.
struct Beyond(f64);

impl StepObserver for Beyond {
    fn on_step(&mut self, dense: &DenseStep<'_>) -> ControlFlow<()> {
        if dense.t_end() > self.0 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}

/// Runs the trajectories `starts` (each with its own events, and stopping after its first
/// step beyond `stop_after[i]`) through `N` lanes of `L` refilled as they stop, and asserts
/// that each trajectory's end is bit for bit its run alone with an observer that breaks
/// after that step. Returns how many trajectories that limit stopped.
fn check_refill<L: LaneSolver<N>, const N: usize>(
    starts: &[(f64, [f64; 4], usize)],
    stop_after: &[f64],
    t_end: f64,
) -> usize {
    let mut sys = Pendulum { limit: 3.0 };
    let opts = StepOptions::new(1e-9, 1e-9);
    let mut lanes = L::build(4, opts.clone());
    let mut ev: [Events; N] = std::array::from_fn(|_| Events { k: 1 });
    let mut on_lane = [0; N];
    for j in 0..N {
        let (t0, y0, k) = starts[j];
        lanes.reset_lane(j, t0, &y0);
        lanes.stop_lane_after(j, stop_after[j]);
        ev[j].k = k;
        on_lane[j] = j;
    }
    let mut next = N;
    let mut got = vec![String::new(); starts.len()];
    lanes
        .run_refill(&mut sys, ev.each_mut(), t_end, |j, stop, lane, e| {
            got[on_lane[j]] = fingerprint(&stop, lane.state(), lane.stats(), &lane.dense());
            if let Some(&(t0, y0, k)) = starts.get(next) {
                e.k = k;
                lane.restart(t0, &y0).expect("a valid start");
                lane.stop_after(stop_after[next]);
                on_lane[j] = next;
                next += 1;
            }
        })
        .expect("the lanes' right-hand side succeeds");
    assert_eq!(next, starts.len(), "every trajectory started");
    for (i, &(t0, y0, k)) in starts.iter().enumerate() {
        let mut alone = L::Alone::build(4, opts.clone());
        let mut obs = Beyond(stop_after[i]);
        let stop = alone.run(t0, &y0, &mut sys, &mut Events { k }, t_end, &mut obs);
        let want = fingerprint(&stop, alone.state(), alone.stats(), &alone.dense());
        assert_eq!(got[i], want, "trajectory {i} on {N} lanes");
    }
    got.iter().filter(|g| g.starts_with("Ok(Observer")).count()
}

#[test]
fn refilled_lanes_give_every_trajectory_its_run_alone() {
    // Swings of different lengths and event counts, one whose right-hand side fails at
    // its start (|θ| beyond 3), one that starts at the end time, and later start times.
    let mut starts = Vec::new();
    for i in 0..11 {
        let a = 0.2 + 0.25 * i as f64;
        starts.push((
            0.1 * (i % 3) as f64,
            [a, 0.1, 0.0, 0.05 * i as f64],
            1 + i % 3,
        ));
    }
    starts[4].1[0] = 3.5;
    starts[7].0 = 30.0;
    // Without a time limit, then with one on every third trajectory (0, 3, 6 and 9, each
    // still swinging 0.7 s after its start), beyond the end time on others, at the start
    // of the one that fails there, and a microsecond before the stopping event on the
    // rest (the step that passes the limit meets the event, which then stops the lane).
    let event_time = |&(t0, y0, k): &(f64, [f64; 4], usize)| {
        let mut alone = DormandPrince45::new(4, StepOptions::new(1e-9, 1e-9)).expect("valid");
        alone.reset(t0, &y0).expect("a valid start");
        match alone.integrate(
            &mut Pendulum { limit: 3.0 },
            &mut Events { k },
            30.0,
            &mut (),
        ) {
            Ok(Stop::Event { t, .. }) => t,
            other => panic!("trajectory from {t0} s ends {other:?}"),
        }
    };
    let none = vec![f64::INFINITY; starts.len()];
    let some: Vec<f64> = (0..starts.len())
        .map(|i| match i % 3 {
            0 => starts[i].0 + 0.7,
            1 if i == 4 => 0.0,
            1 => 40.0,
            _ => event_time(&starts[i]) - 1e-6,
        })
        .collect();
    for (limits, limited) in [(&none, 0), (&some, 4)] {
        let stopped = [
            check_refill::<DormandPrince45x2, 2>(&starts, limits, 30.0),
            check_refill::<DormandPrince45x4, 4>(&starts, limits, 30.0),
            check_refill::<DormandPrince853x2, 2>(&starts, limits, 30.0),
            check_refill::<DormandPrince853x4, 4>(&starts, limits, 30.0),
            check_refill::<DormandPrince45x4A, 4>(&starts, limits, 30.0),
            check_refill::<DormandPrince853x4A, 4>(&starts, limits, 30.0),
        ];
        assert_eq!(
            stopped, [limited; 6],
            "trajectories stopped by their time limit"
        );
    }
}

#[test]
fn a_lane_left_running_alone_ends_as_its_run_alone() {
    // One long swing (its third falling crossing) among short ones (their first): once the
    // short ones stop, the long one runs on alone, and must end as it does alone: at its
    // event, at a time limit passed before it, at a limit a microsecond before the event
    // (the step that passes the limit meets the event), or at the end time.
    let short = |a: f64| (0.0, [a, 0.1, 0.0, 0.0], 1);
    let long = (0.05, [1.9, 0.1, 0.0, 0.3], 3);
    let starts = [long, short(0.2), short(0.3), short(0.4)];
    let event = {
        let mut alone = DormandPrince45::new(4, StepOptions::new(1e-9, 1e-9)).expect("valid");
        alone.reset(long.0, &long.1).expect("a valid start");
        match alone.integrate(
            &mut Pendulum { limit: 3.0 },
            &mut Events { k: 3 },
            30.0,
            &mut (),
        ) {
            Ok(Stop::Event { t, .. }) => t,
            other => panic!("the long swing ends {other:?}"),
        }
    };
    let inf = f64::INFINITY;
    for (limit, t_end, limited) in [
        (inf, 30.0, 0),
        (0.5 * event, 30.0, 1),
        (event - 1e-6, 30.0, 0),
        (inf, 0.8 * event, 0),
    ] {
        let limits = [limit, inf, inf, inf];
        let stopped = [
            check_refill::<DormandPrince45x2, 2>(&starts[..2], &limits[..2], t_end),
            check_refill::<DormandPrince45x4, 4>(&starts, &limits, t_end),
            check_refill::<DormandPrince853x2, 2>(&starts[..2], &limits[..2], t_end),
            check_refill::<DormandPrince853x4, 4>(&starts, &limits, t_end),
            check_refill::<DormandPrince45x4A, 4>(&starts, &limits, t_end),
            check_refill::<DormandPrince853x4A, 4>(&starts, &limits, t_end),
        ];
        assert_eq!(stopped, [limited; 6], "limit {limit}, end {t_end}");
    }
}
