//! Two trajectories of one system integrated side by side: [`DormandPrince45x2`].

use wide::f64x2;

use super::control::{
    finish_accept, judge_with, locate_event, plan_attempt, prepare_core, Control, Core, Judged,
    Scheme, Stepper,
};
use super::dense::DenseStep;
use super::dense::Interpolant;
use super::dopri5::DormandPrince45;
use super::dopri5::{attempt_stages, dense_coefficients, with_small_dim, StageVectors};
use super::error::{IntegrateError, RhsError};
use super::events::EventSet;
use super::expln::{exp_x2, ln_x2};
use super::lanes::{F64x2, F64x4, F64x4A, Lanes};
use super::options::{DopriConfig, StepOptions};
use super::system::{OdeSystem, Stats, Stop};

/// A system whose right-hand side can be evaluated for two states at once.
pub trait OdeSystem2: OdeSystem {
    /// [`OdeSystem::rhs`] of two states: lane `j` of `y` (length [`dim`](OdeSystem::dim))
    /// is a state at time `t[j]`, and lane `j` of `dydt` must receive bit for bit what
    /// `rhs(t[j], y_j, …)` writes. It must not allocate.
    ///
    /// # Errors
    ///
    /// A [`RhsError`] when the derivative of either lane cannot be formed.
    fn rhs2(&mut self, t: [f64; 2], y: &[F64x2], dydt: &mut [F64x2]) -> Result<(), RhsError>;
}

/// A system whose right-hand side can be evaluated for four states at once.
pub trait OdeSystem4: OdeSystem {
    /// [`OdeSystem::rhs`] of four states: lane `j` of `y` (length [`dim`](OdeSystem::dim))
    /// is a state at time `t[j]`, and lane `j` of `dydt` must receive bit for bit what
    /// `rhs(t[j], y_j, …)` writes. It must not allocate.
    ///
    /// # Errors
    ///
    /// A [`RhsError`] when the derivative of any lane cannot be formed.
    fn rhs4(&mut self, t: [f64; 4], y: &[F64x4], dydt: &mut [F64x4]) -> Result<(), RhsError>;
}

/// A system whose right-hand side can be evaluated for four states at once on
/// [`F64x4A`], the element of the four-lane solvers that run on AVX2 code chosen at run
/// time ([`DormandPrince853x4A`](crate::ode::DormandPrince853x4A), [`DormandPrince45x4A`]).
pub trait OdeSystem4A: OdeSystem {
    /// [`OdeSystem4::rhs4`] on [`F64x4A`]: lane `j` of `dydt` must receive bit for bit
    /// what `rhs(t[j], y_j, …)` writes. It must not allocate.
    ///
    /// # Errors
    ///
    /// A [`RhsError`] when the derivative of any lane cannot be formed.
    fn rhs4a(&mut self, t: [f64; 4], y: &[F64x4A], dydt: &mut [F64x4A]) -> Result<(), RhsError>;
}

/// The right-hand side of `N` states at once on the `N`-lane element `V`: what the driver
/// of [`Pair`] calls, [`OdeSystem2::rhs2`] or [`OdeSystem4::rhs4`].
pub(super) trait RhsLanes<V, const N: usize>: OdeSystem {
    /// The derivatives of the `N` states of `y` at the times `t`.
    fn rhs_lanes(&mut self, t: [f64; N], y: &[V], dydt: &mut [V]) -> Result<(), RhsError>;
}

impl<S: OdeSystem2> RhsLanes<F64x2, 2> for S {
    #[inline(always)]
    fn rhs_lanes(&mut self, t: [f64; 2], y: &[F64x2], dydt: &mut [F64x2]) -> Result<(), RhsError> {
        self.rhs2(t, y, dydt)
    }
}

impl<S: OdeSystem4> RhsLanes<F64x4, 4> for S {
    #[inline(always)]
    fn rhs_lanes(&mut self, t: [f64; 4], y: &[F64x4], dydt: &mut [F64x4]) -> Result<(), RhsError> {
        self.rhs4(t, y, dydt)
    }
}

impl<S: OdeSystem4A> RhsLanes<F64x4A, 4> for S {
    #[inline(always)]
    fn rhs_lanes(
        &mut self,
        t: [f64; 4],
        y: &[F64x4A],
        dydt: &mut [F64x4A],
    ) -> Result<(), RhsError> {
        self.rhs4a(t, y, dydt)
    }
}

/// One lane's state: everything a scalar solver holds but its stages.
#[derive(Debug, Clone)]
pub(super) struct LaneState {
    pub(super) core: Core,
    /// `HINIT`'s scratch.
    y1: Vec<f64>,
    f1: Vec<f64>,
    /// The lane stops after its first accepted step that ends beyond this time (s)
    /// without its stopping event (`Stop::Observer`); infinite after a reset.
    pub(super) stop_after: f64,
}

/// The stages of an explicit scheme for `N` lanes, lane `j` of each vector belonging to
/// lane `j`: what [`Pair`] needs of `DOPRI5` ([`Work45`]) and `DOP853`
/// (`dop853x2::Work853`).
pub(super) trait PairStages<const N: usize>: Sized {
    /// The element of the stage vectors.
    type V: Lanes<N>;
    /// The scalar solver of the scheme, which takes over a lane left running alone.
    type Alone: Scheme + std::fmt::Debug + Clone;
    /// The scalar solver for systems of dimension `dim` with `opts` and `config`.
    ///
    /// # Errors
    ///
    /// As the scalar solver's `with_config`.
    fn alone(
        dim: usize,
        opts: StepOptions,
        config: DopriConfig,
    ) -> Result<Self::Alone, IntegrateError>;
    /// `HINIT`'s order.
    const HINIT_ORDER: f64;
    /// The dense output's form.
    const INTERPOLANT: Interpolant;
    /// Right-hand-side calls of one attempt.
    const ATTEMPT_RHS: usize;
    /// The step controller's defaults.
    fn default_config() -> DopriConfig;
    /// `EXPO1` of the controller, as [`Scheme::expo1`].
    fn expo1(beta: f64) -> f64;
    /// Storage for systems of dimension `dim`.
    fn new(dim: usize) -> Self;
    /// The start of the step and its derivative, every lane.
    fn y_k1(&mut self) -> (&mut [Self::V], &mut [Self::V]);
    /// The stages of an attempt of size `h[j]` in each lane `j` from times `t` (the scalar
    /// scheme's expressions, lane by lane); the squared error norm of each lane.
    ///
    /// # Errors
    ///
    /// When a paired evaluation fails.
    fn attempt<S: RhsLanes<Self::V, N>>(
        &mut self,
        sys: &mut S,
        t: [f64; N],
        h: [f64; N],
        atol: &[f64],
        rtol: f64,
    ) -> Result<[f64; N], RhsError>;
    /// Completes the accepted steps `acc[j] = Some((h, t_new))` of the lanes `cores` (a
    /// lane without one was rejected or is idle; `t` are the times of the attempt) as the
    /// scalar scheme's accept: checks, dense output, the next `k1`, advance. Lane `j`'s
    /// result, or `None` if a paired evaluation failed.
    fn accept<S: RhsLanes<Self::V, N>>(
        &mut self,
        sys: &mut S,
        cores: [&mut Core; N],
        acc: [Option<(f64, f64)>; N],
        t: [f64; N],
    ) -> Option<[Result<(), IntegrateError>; N]>;
}

/// `N` integrations of one system by the scheme of `W`, in lockstep (see
/// [`DormandPrince45x2`]).
#[derive(Debug, Clone)]
pub(super) struct Pair<W: PairStages<N>, const N: usize> {
    pub(super) lanes: [LaneState; N],
    config: DopriConfig,
    work: W,
    /// The scalar solver that runs a lane once every other lane has stopped
    /// ([`Pair::finish_alone`]); its state is the lane's only while it does.
    alone: W::Alone,
}

/// Two [`DormandPrince45`] integrations of the same system advanced together in the two
/// lanes of SSE2 registers, each lane with the result it would have alone.
///
/// A grid scan integrates thousands of independent trajectories of one small system. A
/// DOPRI5 step of a two-link model is a chain of dependent operations (stage to stage, step
/// to step) that leaves most of a core's arithmetic units idle, so a second trajectory
/// computed in the other lane of the same registers adds only part of the cost of the
/// first: a paired two-link right-hand side takes 1.6 times as long as a scalar one (42 ns
/// against 26 ns in the `eom` benchmark), and a scan of the peers' two-link grid runs 1.2
/// times as fast as one half-map at a time.
/// [`DormandPrince45x2`] advances two trajectories in lockstep: one attempt of each per
/// round of seven stage evaluations by [`OdeSystem2::rhs2`], with its own step size,
/// acceptance, events and end. Each lane gets bit for bit what
/// [`DormandPrince45::integrate`] gives it alone:
///
/// - the stage sums and the error norm are the scalar code's expressions, evaluated lane by
///   lane (IEEE arithmetic is exact per lane, and no operation mixes the lanes);
/// - the step control, the dense output and the event location are the scalar code's
///   functions, called for each lane with its own state;
/// - the initial derivative and `HINIT` use the system's scalar [`OdeSystem::rhs`], as
///   there.
///
/// A lane that has stopped idles, stepping with `h = 0` at its last state, while another
/// lane runs; a lane left running alone goes on with the scalar solver from its state (the
/// same steps, without the idle lane's cost), before a step, not between the attempts of
/// one.
///
/// ```
/// use gaitfind_dynamics::ode::{
///     F64x2, DormandPrince45, DormandPrince45x2, OdeSystem, OdeSystem2, RhsError, StepOptions,
/// };
///
/// /// The pendulum θ'' = −sin θ.
/// struct Pendulum;
/// impl OdeSystem for Pendulum {
///     fn dim(&self) -> usize { 2 }
///     fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
///         dydt[0] = y[1];
///         dydt[1] = -y[0].sin();
///         Ok(())
///     }
/// }
/// impl OdeSystem2 for Pendulum {
///     fn rhs2(&mut self, _t: [f64; 2], y: &[F64x2], dydt: &mut [F64x2]) -> Result<(), RhsError> {
///         let [a, b] = y[0].to_array();
///         dydt[0] = y[1];
///         dydt[1] = F64x2::new([-a.sin(), -b.sin()]);
///         Ok(())
///     }
/// }
///
/// let opts = StepOptions::new(1e-10, 1e-10);
/// let mut pair = DormandPrince45x2::new(2, opts.clone())?;
/// pair.reset(0, 0.0, &[0.5, 0.0])?;
/// pair.reset(1, 0.0, &[2.5, 0.0])?;
/// let stops = pair.integrate(&mut Pendulum, [&mut (), &mut ()], 10.0).expect("rhs is fine");
///
/// let mut alone = DormandPrince45::new(2, opts)?;
/// alone.reset(0.0, &[2.5, 0.0])?;
/// let stop = alone.integrate(&mut Pendulum, &mut (), 10.0, &mut ())?;
/// assert_eq!(stops[1], Ok(stop));
/// assert_eq!(pair.state(1), alone.state()); // the same bits
/// assert_eq!(pair.stats(1), alone.stats());
/// # Ok::<(), gaitfind_dynamics::ode::IntegrateError>(())
/// ```
#[derive(Debug, Clone)]
pub struct DormandPrince45x2(Pair<Work45<F64x2>, 2>);

/// The public methods of a paired solver `$name` of `$n` lanes wrapping a [`Pair`], the
/// scalar solver `$scalar` and its `DopriConfig` constructor `$config` named in the
/// documentation, and the system trait `$sys` (with its method `$rhs`) it integrates.
macro_rules! pair_api {
    ($name:ident, $scalar:ident, $config:literal, $n:literal, $sys:ident, $rhs:literal) => {
        impl $name {
            #[doc = concat!("A solver of ", stringify!($n), " lanes for systems of dimension ",
                "`dim` with the shared options `opts` (the same for every lane) and the ",
                "defaults of [`DopriConfig::", $config, "`] for the rest, with all storage ",
                "allocated here. Reset every lane before the first call (until then each ",
                "state is `t = 0`, `y = 0`).")]
            ///
            /// # Errors
            ///
            /// [`IntegrateError::InvalidTolerance`] if an option is out of range (see
            /// [`StepOptions`]).
            pub fn new(dim: usize, opts: StepOptions) -> Result<Self, IntegrateError> {
                Pair::with_config(dim, opts, None).map(Self)
            }

            #[doc = concat!("[`new`](Self::new) with the step-size controller `config` (of ",
                "every lane) instead of the default, as [`", stringify!($scalar),
                "::with_config`].")]
            ///
            /// # Errors
            ///
            /// [`IntegrateError::InvalidTolerance`] if an option is out of range (see
            /// [`StepOptions`] and [`DopriConfig`]).
            pub fn with_config(
                dim: usize,
                opts: StepOptions,
                config: DopriConfig,
            ) -> Result<Self, IntegrateError> {
                Pair::with_config(dim, opts, Some(config)).map(Self)
            }

            #[doc = concat!("Starts a new trajectory in lane `lane` (0 to ", stringify!($n),
                " − 1) at time `t0` (s) and state `y0`, as [`", stringify!($scalar),
                "::reset`].")]
            ///
            /// # Errors
            ///
            #[doc = concat!("As [`", stringify!($scalar), "::reset`].")]
            ///
            /// # Panics
            ///
            #[doc = concat!("If `lane >= ", stringify!($n), "`.")]
            pub fn reset(&mut self, lane: usize, t0: f64, y0: &[f64]) -> Result<(), IntegrateError> {
                self.0.lanes[lane].stop_after = f64::INFINITY;
                self.0.lanes[lane].core.reset(t0, y0)
            }

            /// Makes lane `lane` stop with [`Stop::Observer`](crate::ode::Stop::Observer)
            /// after its first accepted step that ends beyond `t` (s) without its stopping
            #[doc = concat!("event: what [`", stringify!($scalar), "::integrate`] does with an ",
                "observer that breaks at such a step. Holds until the lane's next reset or ",
                "restart ([`Lane::stop_after`](crate::ode::Lane::stop_after) sets it again).")]
            ///
            /// # Panics
            ///
            #[doc = concat!("If `lane >= ", stringify!($n), "`.")]
            pub fn stop_after(&mut self, lane: usize, t: f64) {
                self.0.lanes[lane].stop_after = t;
            }

            #[doc = concat!("Time (s) and state of lane `lane`, as [`", stringify!($scalar),
                "::state`].")]
            ///
            /// # Panics
            ///
            #[doc = concat!("If `lane >= ", stringify!($n), "`.")]
            #[must_use]
            pub fn state(&self, lane: usize) -> (f64, &[f64]) {
                let c = &self.0.lanes[lane].core;
                (c.t, &c.y)
            }

            /// Counters of lane `lane` since its last reset.
            ///
            /// # Panics
            ///
            #[doc = concat!("If `lane >= ", stringify!($n), "`.")]
            #[must_use]
            pub fn stats(&self, lane: usize) -> Stats {
                self.0.lanes[lane].core.stats
            }

            #[doc = concat!("The interpolant of lane `lane`'s last accepted step, as [`",
                stringify!($scalar), "::dense`].")]
            ///
            /// # Panics
            ///
            #[doc = concat!("If `lane >= ", stringify!($n), "`.")]
            #[must_use]
            pub fn dense(&self, lane: usize) -> DenseStep<'_> {
                self.0.lanes[lane].core.dense()
            }

            /// Integrates every lane from its current state towards `t_end` (s), lane `j`
            /// with the events `events[j]`, until each has stopped. Lane `j`'s result, state,
            #[doc = concat!("interpolant and counters are then bit for bit those of [`",
                stringify!($scalar), "::integrate`] from the same state with the same ",
                "options, events and no observer.")]
            ///
            /// Returns `None`, with the lanes in an unspecified state, if an evaluation
            #[doc = concat!("of all lanes at once [`", $rhs, "`] fails: it does not say ",
                "which lane failed, so integrate each alone to learn what happens to it.")]
            pub fn integrate<S: $sys, E: EventSet>(
                &mut self,
                sys: &mut S,
                events: [&mut E; $n],
                t_end: f64,
            ) -> Option<[Result<Stop, IntegrateError>; $n]> {
                self.0.integrate(sys, events, t_end)
            }

            /// [`integrate`](Self::integrate) that keeps every lane busy: when lane `j`
            /// stops, `refill(j, stop, lane, events[j])` receives its stop and may start
            /// it on another trajectory ([`Lane::restart`](crate::ode::Lane::restart), after setting up `events[j]`
            /// for it); the call returns once every lane has stopped and was not
            /// restarted. Each trajectory's stop, states, interpolant and counters are bit
            #[doc = concat!("for bit those of [`", stringify!($scalar), "::integrate`] ",
                "from its start, whatever the other lanes run.")]
            ///
            /// Returns `None`, with the lanes in an unspecified state, if an evaluation
            #[doc = concat!("of all lanes at once [`", $rhs, "`] fails; the lanes that ",
                "were running then have had no stop handed to `refill`.")]
            pub fn integrate_refill<S: $sys, E: EventSet>(
                &mut self,
                sys: &mut S,
                events: [&mut E; $n],
                t_end: f64,
                refill: impl FnMut(usize, Result<Stop, IntegrateError>, &mut $crate::ode::Lane<'_>, &mut E),
            ) -> Option<()> {
                self.0.integrate_refill(sys, events, t_end, refill)
            }
        }
    };
}

pub(super) use pair_api;

pair_api!(
    DormandPrince45x2,
    DormandPrince45,
    "dopri5",
    2,
    OdeSystem2,
    "OdeSystem2::rhs2"
);

/// Four trajectories of one system advanced side by side by `DOPRI5` (the SIMD lanes of
/// [`F64x4`]), each lane with the result it would have alone: [`DormandPrince45x2`]'s
/// driver and stages on four lanes instead of two. A lane that has stopped idles (steps
/// with `h = 0` at its last state) while another runs; the last lane running goes on alone
/// with the scalar solver.
///
/// ```
/// use gaitfind_dynamics::ode::{
///     DormandPrince45, DormandPrince45x4, F64x4, OdeSystem, OdeSystem4, RhsError, StepOptions,
/// };
///
/// /// The pendulum θ'' = −sin θ.
/// struct Pendulum;
/// impl OdeSystem for Pendulum {
///     fn dim(&self) -> usize { 2 }
///     fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
///         dydt[0] = y[1];
///         dydt[1] = -y[0].sin();
///         Ok(())
///     }
/// }
/// impl OdeSystem4 for Pendulum {
///     fn rhs4(&mut self, _t: [f64; 4], y: &[F64x4], dydt: &mut [F64x4]) -> Result<(), RhsError> {
///         dydt[0] = y[1];
///         dydt[1] = F64x4::new(y[0].to_array().map(|a| -a.sin()));
///         Ok(())
///     }
/// }
///
/// let opts = StepOptions::new(1e-8, 1e-8);
/// let mut lanes = DormandPrince45x4::new(2, opts.clone())?;
/// for (j, a) in [0.5, 2.5, 1.0, 3.0].into_iter().enumerate() {
///     lanes.reset(j, 0.0, &[a, 0.0])?;
/// }
/// let mut ev = [(), (), (), ()];
/// let [e0, e1, e2, e3] = &mut ev;
/// let stops = lanes.integrate(&mut Pendulum, [e0, e1, e2, e3], 10.0).expect("rhs is fine");
///
/// let mut alone = DormandPrince45::new(2, opts)?;
/// alone.reset(0.0, &[3.0, 0.0])?;
/// let stop = alone.integrate(&mut Pendulum, &mut (), 10.0, &mut ())?;
/// assert_eq!(stops[3], Ok(stop));
/// assert_eq!(lanes.state(3), alone.state()); // the same bits
/// assert_eq!(lanes.stats(3), alone.stats());
/// # Ok::<(), gaitfind_dynamics::ode::IntegrateError>(())
/// ```
#[derive(Debug, Clone)]
pub struct DormandPrince45x4(Pair<Work45<F64x4>, 4>);

pair_api!(
    DormandPrince45x4,
    DormandPrince45,
    "dopri5",
    4,
    OdeSystem4,
    "OdeSystem4::rhs4"
);

/// [`DormandPrince45x4`] on [`F64x4A`]: where the process runs four lanes on AVX2 code
/// ([`avx2_lanes`](crate::ode::avx2_lanes)), its driver and stages run on their copy
/// compiled for AVX2, one AVX register per value; elsewhere on the baseline copy. Every lane
/// gets the bits of [`DormandPrince45`] alone either way.
#[derive(Debug, Clone)]
pub struct DormandPrince45x4A(Pair<Work45<F64x4A>, 4>);

pair_api!(
    DormandPrince45x4A,
    DormandPrince45,
    "dopri5",
    4,
    OdeSystem4A,
    "OdeSystem4A::rhs4a"
);

/// `f` on the lanes of `x` two at a time (`N` even), as the controller's `ln` and `exp`
/// of every lane.
#[inline(always)]
fn by_pairs<const N: usize>(x: [f64; N], f: impl Fn(f64x2) -> f64x2) -> [f64; N] {
    let mut out = [0.0; N];
    for (o, v) in out.chunks_exact_mut(2).zip(x.chunks_exact(2)) {
        o.copy_from_slice(&f(f64x2::new([v[0], v[1]])).to_array());
    }
    out
}

impl<W: PairStages<N>, const N: usize> Pair<W, N> {
    /// Every lane's storage, with `config` or the scheme's default controller.
    pub(super) fn with_config(
        dim: usize,
        opts: StepOptions,
        config: Option<DopriConfig>,
    ) -> Result<Self, IntegrateError> {
        let config = config.unwrap_or_else(W::default_config);
        config.validate()?;
        let opts_alone = opts.clone();
        let lane = LaneState {
            core: Core::new(dim, opts, W::INTERPOLANT)?,
            y1: vec![0.0; dim],
            f1: vec![0.0; dim],
            stop_after: f64::INFINITY,
        };
        Ok(Self {
            lanes: std::array::from_fn(|_| lane.clone()),
            alone: W::alone(dim, opts_alone, config)?,
            config,
            work: W::new(dim),
        })
    }

    /// Readies lane `j` for its first step towards `t_end` from its current state: its
    /// stop if it stops before (an error, or `t_end` already reached), else its start in
    /// the stage vectors and its event tracker begun.
    fn start_lane<S: RhsLanes<W::V, N>, E: EventSet>(
        &mut self,
        j: usize,
        sys: &mut S,
        event: &mut E,
        t_end: f64,
    ) -> Option<Result<Stop, IntegrateError>> {
        let LaneState {
            core: c, y1, f1, ..
        } = &mut self.lanes[j];
        match prepare_core(c, sys, t_end, W::HINIT_ORDER, y1, f1) {
            Err(e) => Some(Err(e)),
            Ok(false) => Some(Ok(Stop::Reached { t: t_end })),
            Ok(true) => {
                c.tracker.begin(event, c.t, &c.y);
                let (y, k1) = self.work.y_k1();
                for i in 0..c.n {
                    y[i].set_lane(j, c.y[i]);
                    k1[i].set_lane(j, c.k1[i]);
                }
                None
            }
        }
    }

    /// The time each lane idles at while stopped (stepping with h = 0 at the state its
    /// stage vectors hold, where the right-hand side is known to be fine): its own, except
    /// that a lane stopped before its first step idles at the start of the first lane that
    /// goes on (`live`), whose start its stage vectors then receive.
    fn idle_times(&mut self, live: &[bool; N]) -> [f64; N] {
        let mut t_idle: [f64; N] = std::array::from_fn(|j| self.lanes[j].core.t);
        if let Some(first) = live.iter().position(|&l| l) {
            let n = self.lanes[0].core.n;
            for j in (0..N).filter(|&j| !live[j]) {
                let (y, k1) = self.work.y_k1();
                for i in 0..n {
                    let (yo, k1o) = (y[i].to_array()[first], k1[i].to_array()[first]);
                    y[i].set_lane(j, yo);
                    k1[i].set_lane(j, k1o);
                }
                t_idle[j] = self.lanes[first].core.t;
            }
        }
        t_idle
    }

    /// The step controller `ctl[j]` and first step `h[j]` of lane `j`, started towards
    /// `t_end`.
    fn arm(&self, j: usize, t_end: f64, ctl: &mut [Control; N], h: &mut [f64; N]) {
        let c = &self.lanes[j].core;
        ctl[j] = Control::new(c, &self.config, t_end, W::expo1);
        h[j] = c.h.min(ctl[j].hmax);
    }

    /// Hands lane `j`'s stop to `refill` until the lane is started on a trajectory that
    /// takes a step (then sets up its controller `ctl[j]` and step `h[j]`) or is left
    /// stopped. Whether the lane goes on.
    #[allow(clippy::too_many_arguments)]
    fn stopped<S: RhsLanes<W::V, N>, E: EventSet>(
        &mut self,
        j: usize,
        mut stop: Result<Stop, IntegrateError>,
        sys: &mut S,
        event: &mut E,
        t_end: f64,
        ctl: &mut [Control; N],
        h: &mut [f64; N],
        refill: &mut impl FnMut(usize, Result<Stop, IntegrateError>, &mut Lane<'_>, &mut E),
    ) -> bool {
        loop {
            let mut lane = Lane {
                lane: &mut self.lanes[j],
                restarted: false,
            };
            refill(j, stop, &mut lane, event);
            if !lane.restarted {
                return false;
            }
            match self.start_lane(j, sys, event, t_end) {
                Some(s) => stop = s,
                None => {
                    self.arm(j, t_end, ctl, h);
                    return true;
                }
            }
        }
    }

    /// Runs lane `j`, whose next step starts afresh from its state, to its stop with the
    /// scalar solver of the scheme (the same steps, bit for bit, at the cost of one
    /// trajectory instead of `N` lanes' of which the others idle).
    fn finish_alone<S: RhsLanes<W::V, N>, E: EventSet>(
        &mut self,
        j: usize,
        sys: &mut S,
        event: &mut E,
        t_end: f64,
    ) -> Result<Stop, IntegrateError> {
        let stop_after = self.lanes[j].stop_after;
        std::mem::swap(&mut self.lanes[j].core, self.alone.core_mut());
        let stop = loop {
            if let Err(e) = self.alone.accepted_step(sys, t_end) {
                break Err(e);
            }
            let c = self.alone.core_mut();
            if let Some((index, te)) = locate_event(c, event) {
                break Ok(Stop::Event { index, t: te });
            }
            if c.t > stop_after {
                break Ok(Stop::Observer { t: c.t });
            }
            if c.t == t_end {
                break Ok(Stop::Reached { t: t_end });
            }
        };
        std::mem::swap(&mut self.lanes[j].core, self.alone.core_mut());
        stop
    }

    /// The paired solver's `integrate` (see [`DormandPrince45x2::integrate`]).
    pub(super) fn integrate<S: RhsLanes<W::V, N>, E: EventSet>(
        &mut self,
        sys: &mut S,
        events: [&mut E; N],
        t_end: f64,
    ) -> Option<[Result<Stop, IntegrateError>; N]> {
        let mut out: [Option<Result<Stop, IntegrateError>>; N] = std::array::from_fn(|_| None);
        self.integrate_refill(sys, events, t_end, |j, stop, _, _| out[j] = Some(stop))?;
        Some(out.map(|d| d.expect("invariant: every lane stopped")))
    }

    /// The paired solver's `integrate_refill` (see [`DormandPrince45x2::integrate_refill`]):
    /// on the AVX2 copy of the driver for an element that has one ([`Lanes::AVX2_COPY`])
    /// where the process uses it ([`avx2_lanes`](super::avx2_lanes)).
    #[allow(unsafe_code)] // the call of the AVX2 copy, after the run-time check
    pub(super) fn integrate_refill<S: RhsLanes<W::V, N>, E: EventSet>(
        &mut self,
        sys: &mut S,
        events: [&mut E; N],
        t_end: f64,
        refill: impl FnMut(usize, Result<Stop, IntegrateError>, &mut Lane<'_>, &mut E),
    ) -> Option<()> {
        #[cfg(target_arch = "x86_64")]
        if <W::V as Lanes<N>>::AVX2_COPY && super::avx2_lanes() {
            // SAFETY: avx2_lanes() holds only on a processor with AVX2.
            return unsafe { integrate_refill_avx2(self, sys, events, t_end, refill) };
        }
        self.refill_body(sys, events, t_end, refill)
    }

    /// The body of [`integrate_refill`](Self::integrate_refill), inlined with the stages it
    /// calls into the baseline copy and into the AVX2 copy.
    #[inline(always)]
    fn refill_body<S: RhsLanes<W::V, N>, E: EventSet>(
        &mut self,
        sys: &mut S,
        events: [&mut E; N],
        t_end: f64,
        mut refill: impl FnMut(usize, Result<Stop, IntegrateError>, &mut Lane<'_>, &mut E),
    ) -> Option<()> {
        let mut ctl: [Control; N] = std::array::from_fn(|j| {
            Control::new(&self.lanes[j].core, &self.config, t_end, W::expo1)
        });
        let mut h: [f64; N] = std::array::from_fn(|j| self.lanes[j].core.h.min(ctl[j].hmax));
        let mut live = [true; N];
        for j in 0..N {
            let ev = &mut *events[j];
            if let Some(stop) = self.start_lane(j, sys, ev, t_end) {
                live[j] = self.stopped(j, stop, sys, ev, t_end, &mut ctl, &mut h, &mut refill);
            } else {
                self.arm(j, t_end, &mut ctl, &mut h);
            }
        }
        let mut t_idle = self.idle_times(&live);
        let mut fresh = [true; N];
        loop {
            if let Some(j) = lone(&live, &fresh) {
                let stop = self.finish_alone(j, sys, &mut *events[j], t_end);
                let ev = &mut *events[j];
                live[j] = self.stopped(j, stop, sys, ev, t_end, &mut ctl, &mut h, &mut refill);
                // Restarted, the lane's stage vectors hold its new start.
                t_idle[j] = self.lanes[j].core.t;
                continue;
            }
            let mut planned = [None; N];
            for j in 0..N {
                while live[j] {
                    let c = &mut self.lanes[j].core;
                    match plan_attempt(c, &ctl[j], h[j], t_end) {
                        Ok(p) => {
                            planned[j] = Some(p);
                            break;
                        }
                        Err(e) => {
                            t_idle[j] = c.t;
                            let ev = &mut *events[j];
                            live[j] = self.stopped(
                                j,
                                Err(e),
                                sys,
                                ev,
                                t_end,
                                &mut ctl,
                                &mut h,
                                &mut refill,
                            );
                            if live[j] {
                                t_idle[j] = self.lanes[j].core.t;
                            }
                        }
                    }
                }
            }
            if planned.iter().all(Option::is_none) {
                break;
            }
            let hv = planned.map(|p| p.map_or(0.0, |p| p.h));
            let t: [f64; N] = std::array::from_fn(|j| match planned[j] {
                Some(_) => self.lanes[j].core.t,
                None => t_idle[j],
            });
            // Every lane was built with the same options (there is no per-lane setter).
            let (atol, rtol) = (
                &self.lanes[0].core.atol,
                self.lanes[0].core.opts.tol.rel_tol,
            );
            let err_sq = self.work.attempt(sys, t, hv, atol, rtol).ok()?;
            // The controller's logarithm and exponential for two lanes at once (an idle
            // lane's are not used: it takes err = 1, which needs no fallback to `libm`).
            let err_in: [f64; N] =
                std::array::from_fn(|j| if planned[j].is_some() { err_sq[j] } else { 1.0 });
            let ln_err = by_pairs(err_in, |x| f64x2::splat(0.5) * ln_x2(x));
            let arg: [f64; N] =
                std::array::from_fn(|j| ctl[j].exponent(&self.lanes[j].core, ln_err[j]));
            let fac = by_pairs(arg, exp_x2);
            let mut judged = [None; N];
            for j in 0..N {
                let Some(p) = planned[j] else { continue };
                let c = &mut self.lanes[j].core;
                c.stats.n_rhs += W::ATTEMPT_RHS;
                let inv = ctl[j].safety() * fac[j];
                fresh[j] = true;
                match judge_with(c, &ctl[j], &p, err_sq[j], ln_err[j], inv, t_end) {
                    Judged::Reject { h: h_next } => (h[j], fresh[j]) = (h_next, false),
                    Judged::Accept {
                        t_new,
                        hnew,
                        reject,
                    } => judged[j] = Some((p, t_new, hnew, reject)),
                }
            }
            if judged.iter().all(Option::is_none) {
                continue;
            }
            let acc = judged.map(|a| a.map(|(p, t_new, ..)| (p.h, t_new)));
            let cores = self.lanes.each_mut().map(|l| &mut l.core);
            let accepted = self.work.accept(sys, cores, acc, t)?;
            for (j, res) in accepted.into_iter().enumerate() {
                let Some((p, _, hnew, reject)) = judged[j] else {
                    continue;
                };
                let stop_after = self.lanes[j].stop_after;
                let c = &mut self.lanes[j].core;
                let stop = match res {
                    Err(e) => {
                        t_idle[j] = c.t;
                        Some(Err(e))
                    }
                    Ok(()) => {
                        finish_accept(c, &ctl[j], &p, hnew, reject);
                        // The stage vectors now hold the step's end, also after an event
                        // rewinds the lane's state.
                        t_idle[j] = c.t;
                        if let Some((index, te)) = locate_event(c, &mut *events[j]) {
                            Some(Ok(Stop::Event { index, t: te }))
                        } else if c.t > stop_after {
                            Some(Ok(Stop::Observer { t: c.t }))
                        } else if c.t == t_end {
                            Some(Ok(Stop::Reached { t: t_end }))
                        } else {
                            h[j] = c.h.min(ctl[j].hmax);
                            None
                        }
                    }
                };
                if let Some(stop) = stop {
                    let ev = &mut *events[j];
                    live[j] = self.stopped(j, stop, sys, ev, t_end, &mut ctl, &mut h, &mut refill);
                    if live[j] {
                        // Refilled: the stage vectors hold the new start.
                        t_idle[j] = self.lanes[j].core.t;
                    }
                }
            }
        }
        Some(())
    }
}

/// [`Pair::integrate_refill`] compiled for AVX2: the same operations, so the same bits, on
/// one AVX register per [`F64x4A`] instead of two SSE2 ones.
///
/// # Safety
/// The processor must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)] // a `target_feature` function is unsafe to call
unsafe fn integrate_refill_avx2<W, S, E, const N: usize>(
    pair: &mut Pair<W, N>,
    sys: &mut S,
    events: [&mut E; N],
    t_end: f64,
    refill: impl FnMut(usize, Result<Stop, IntegrateError>, &mut Lane<'_>, &mut E),
) -> Option<()>
where
    W: PairStages<N>,
    S: RhsLanes<W::V, N>,
    E: EventSet,
{
    pair.refill_body(sys, events, t_end, refill)
}

/// The lane left running alone, if one is and its next step starts afresh from its state
/// (`fresh`: not after a rejected attempt), so that it can go on with the scalar solver.
fn lone<const N: usize>(live: &[bool; N], fresh: &[bool; N]) -> Option<usize> {
    let mut running = (0..N).filter(|&j| live[j]);
    match (running.next(), running.next()) {
        (Some(j), None) if fresh[j] => Some(j),
        _ => None,
    }
}

/// A lane of a paired solver that has just stopped, handed to the `refill` of
/// [`DormandPrince45x2::integrate_refill`] (and of the other lane solvers): its end, and
/// the means to start it on another trajectory.
#[derive(Debug)]
pub struct Lane<'a> {
    lane: &'a mut LaneState,
    restarted: bool,
}

impl Lane<'_> {
    /// The lane's time (s) and state where it stopped (at the event, if one stopped it).
    #[must_use]
    pub fn state(&self) -> (f64, &[f64]) {
        (self.lane.core.t, &self.lane.core.y)
    }

    /// The lane's counters since its last reset.
    #[must_use]
    pub fn stats(&self) -> Stats {
        self.lane.core.stats
    }

    /// The interpolant of the lane's last accepted step.
    #[must_use]
    pub fn dense(&self) -> DenseStep<'_> {
        self.lane.core.dense()
    }

    /// Starts the lane on a new trajectory at time `t0` (s) and state `y0`, as the solver's
    /// `reset`; the integration then goes on with it, towards the same `t_end`, with the
    /// events the lane was handed with it (set them up for the new trajectory first).
    ///
    /// # Errors
    ///
    /// As `reset` (then the lane stays stopped unless restarted again).
    pub fn restart(&mut self, t0: f64, y0: &[f64]) -> Result<(), IntegrateError> {
        self.lane.stop_after = f64::INFINITY;
        self.lane.core.reset(t0, y0)?;
        self.restarted = true;
        Ok(())
    }

    /// Makes the lane's new trajectory (after [`restart`](Self::restart)) stop with
    /// [`Stop::Observer`] after its first accepted step that ends beyond `t` (s) without its
    /// stopping event, as the solver's `stop_after` does for a lane it starts.
    pub fn stop_after(&mut self, t: f64) {
        self.lane.stop_after = t;
    }
}

/// The stages of every lane's `DOPRI5` attempts, lane `j` of each entry belonging to lane
/// `j`. `y` and `k1` mirror the lanes' `Core::y` and `Core::k1`.
#[derive(Debug, Clone)]
pub(super) struct Work45<V> {
    y: Vec<V>,
    k1: Vec<V>,
    k2: Vec<V>,
    k3: Vec<V>,
    k4: Vec<V>,
    k5: Vec<V>,
    k6: Vec<V>,
    k7: Vec<V>,
    y_stage: Vec<V>,
    y_new: Vec<V>,
}

impl<V: Lanes<N>, const N: usize> PairStages<N> for Work45<V> {
    type V = V;
    type Alone = DormandPrince45;

    fn alone(
        dim: usize,
        opts: StepOptions,
        config: DopriConfig,
    ) -> Result<DormandPrince45, IntegrateError> {
        DormandPrince45::with_config(dim, opts, config)
    }
    const HINIT_ORDER: f64 = 5.0;
    const INTERPOLANT: Interpolant = Interpolant::Dopri5;
    const ATTEMPT_RHS: usize = 6;

    fn default_config() -> DopriConfig {
        DopriConfig::dopri5()
    }

    #[inline(always)]
    fn expo1(beta: f64) -> f64 {
        DormandPrince45::expo1(beta)
    }

    fn new(dim: usize) -> Self {
        let v = || vec![V::c(0.0); dim];
        Self {
            y: v(),
            k1: v(),
            k2: v(),
            k3: v(),
            k4: v(),
            k5: v(),
            k6: v(),
            k7: v(),
            y_stage: v(),
            y_new: v(),
        }
    }

    fn y_k1(&mut self) -> (&mut [V], &mut [V]) {
        (&mut self.y, &mut self.k1)
    }

    /// [`DormandPrince45`]'s stage sums and error norm (the same function), lane by lane.
    #[inline(always)]
    fn attempt<S: RhsLanes<V, N>>(
        &mut self,
        sys: &mut S,
        t: [f64; N],
        h: [f64; N],
        atol: &[f64],
        rtol: f64,
    ) -> Result<[f64; N], RhsError> {
        with_small_dim!(self.y.len(), n => self.attempt_n::<S, N>(sys, t, h, atol, rtol, n))
    }

    /// As [`DormandPrince45`]'s accept, lane by lane (no right-hand side to evaluate).
    fn accept<S: RhsLanes<V, N>>(
        &mut self,
        _sys: &mut S,
        cores: [&mut Core; N],
        acc: [Option<(f64, f64)>; N],
        _t: [f64; N],
    ) -> Option<[Result<(), IntegrateError>; N]> {
        let mut res: [Result<(), IntegrateError>; N] = std::array::from_fn(|_| Ok(()));
        for (j, c) in cores.into_iter().enumerate() {
            if let Some((h, t_new)) = acc[j] {
                res[j] = self.accept_lane::<N>(c, j, h, t_new);
            }
        }
        Some(res)
    }
}

impl<V> Work45<V> {
    /// [`PairStages::attempt`] for `n == dim`.
    #[inline(always)]
    fn attempt_n<S: RhsLanes<V, N>, const N: usize>(
        &mut self,
        sys: &mut S,
        t: [f64; N],
        h: [f64; N],
        atol: &[f64],
        rtol: f64,
        n: usize,
    ) -> Result<[f64; N], RhsError>
    where
        V: Lanes<N>,
    {
        let Work45 {
            y,
            k1,
            k2,
            k3,
            k4,
            k5,
            k6,
            k7,
            y_stage,
            y_new,
        } = self;
        let v = StageVectors {
            y,
            k1,
            k: [k2, k3, k4, k5, k6, k7],
            y_stage,
            y_new,
        };
        let err = attempt_stages(v, n, V::from_array(h), atol, rtol, |c, ys, k| {
            sys.rhs_lanes(std::array::from_fn(|j| t[j] + c * h[j]), ys, k)
        })?;
        Ok(err.to_array())
    }

    /// Completes lane `j`'s accepted step of size `h` to `t_new` in its state `c`, as
    /// [`DormandPrince45`]'s accept: checks the new state, forms the dense output, takes
    /// the FSAL derivative as the next `k1` and advances.
    fn accept_lane<const N: usize>(
        &mut self,
        c: &mut Core,
        j: usize,
        h: f64,
        t_new: f64,
    ) -> Result<(), IntegrateError>
    where
        V: Lanes<N>,
    {
        // The lane as a constant, so that picking and replacing it compiles to a shuffle.
        match j {
            0 => with_small_dim!(c.n, n => self.accept_n::<N, 0>(c, h, t_new, n)),
            1 => with_small_dim!(c.n, n => self.accept_n::<N, 1>(c, h, t_new, n)),
            2 => with_small_dim!(c.n, n => self.accept_n::<N, 2>(c, h, t_new, n)),
            _ => with_small_dim!(c.n, n => self.accept_n::<N, 3>(c, h, t_new, n)),
        }
    }

    /// [`Work45::accept_lane`] for lane `J` (below `N`) and `n == c.n`. The dense output is
    /// formed in every lane (the same expressions as the scalar code's) and lane `J` kept.
    #[inline(always)]
    fn accept_n<const N: usize, const J: usize>(
        &mut self,
        c: &mut Core,
        h: f64,
        t_new: f64,
        n: usize,
    ) -> Result<(), IntegrateError>
    where
        V: Lanes<N>,
    {
        let lane = |v: V| v.to_array()[J];
        let (y, yn) = (&mut self.y[..n], &self.y_new[..n]);
        let k1 = &mut self.k1[..n];
        let (k3, k4, k5, k6, k7) = (
            &self.k3[..n],
            &self.k4[..n],
            &self.k5[..n],
            &self.k6[..n],
            &self.k7[..n],
        );
        if !yn.iter().all(|v| lane(*v).is_finite()) {
            return Err(IntegrateError::NonFiniteState { t: c.t + h });
        }
        let hv = V::c(h);
        let (cy, ck1) = (&mut c.y[..n], &mut c.k1[..n]);
        for (i, cc) in c.cont[..5 * n].chunks_exact_mut(5).enumerate() {
            let k = [k1[i], k3[i], k4[i], k5[i], k6[i], k7[i]];
            let d = dense_coefficients(hv, y[i], yn[i], k);
            for (o, v) in cc.iter_mut().zip(d) {
                *o = lane(v);
            }
            cy[i] = lane(yn[i]);
            ck1[i] = lane(k7[i]);
            y[i] = keep_lane::<V, N, J>(y[i], yn[i]);
            k1[i] = keep_lane::<V, N, J>(k1[i], k7[i]);
        }
        c.advance(h, t_new);
        Ok(())
    }
}

/// `old` with lane `J` replaced by that of `new`.
#[inline(always)]
fn keep_lane<V: Lanes<N>, const N: usize, const J: usize>(old: V, new: V) -> V {
    let (mut o, n) = (old.to_array(), new.to_array());
    o[J] = n[J];
    V::from_array(o)
}
