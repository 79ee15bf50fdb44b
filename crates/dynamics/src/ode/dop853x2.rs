//! Two or four `DOP853` trajectories of one system integrated side by side:
//! [`DormandPrince853x2`] and [`DormandPrince853x4`].

use super::control::{Core, Scheme};
use super::dense::{DenseStep, Interpolant};
use super::dop853::{accept_stages, attempt_stages, error_sq, AcceptHooks, Dop853, StageVectors};
use super::error::{IntegrateError, RhsError};
use super::events::EventSet;
use super::lanes::{F64x2, F64x4, F64x4A, Lanes};
use super::options::{DopriConfig, StepOptions};
use super::pair::{pair_api, OdeSystem2, OdeSystem4, OdeSystem4A, Pair, PairStages, RhsLanes};
use super::system::{Stats, Stop};

/// Two [`Dop853`] integrations of the same system advanced together in the two lanes of
/// SSE2 registers, each lane with the result it would have alone: the `DOP853` twin of
/// [`DormandPrince45x2`](super::DormandPrince45x2), with the same driver (one attempt of
/// each lane per round of eleven paired stage evaluations, each lane with its own step
/// size, acceptance, events and end; an idle lane steps with `h = 0`).
///
/// Each lane gets bit for bit what [`Dop853::integrate`] gives it alone: the stage sums,
/// the error sums and the dense output are the scalar code's functions (generic over one
/// or two trajectories), the step control and the event location are called for each lane
/// with its own state. An accepted step's four more stages (the next step's first one and
/// three for the dense output) are evaluated for the lanes that accepted in the same
/// round together; a lane that did not accept takes them at its own start, whose
/// derivative is known to be fine, and discards them.
///
/// ```
/// use gaitfind_dynamics::ode::{
///     Dop853, DormandPrince853x2, F64x2, OdeSystem, OdeSystem2, RhsError, StepOptions,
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
/// let mut pair = DormandPrince853x2::new(2, opts.clone())?;
/// pair.reset(0, 0.0, &[0.5, 0.0])?;
/// pair.reset(1, 0.0, &[2.5, 0.0])?;
/// let stops = pair.integrate(&mut Pendulum, [&mut (), &mut ()], 10.0).expect("rhs is fine");
///
/// let mut alone = Dop853::new(2, opts)?;
/// alone.reset(0.0, &[2.5, 0.0])?;
/// let stop = alone.integrate(&mut Pendulum, &mut (), 10.0, &mut ())?;
/// assert_eq!(stops[1], Ok(stop));
/// assert_eq!(pair.state(1), alone.state()); // the same bits
/// assert_eq!(pair.stats(1), alone.stats());
/// # Ok::<(), gaitfind_dynamics::ode::IntegrateError>(())
/// ```
#[derive(Debug, Clone)]
pub struct DormandPrince853x2(Pair<Work853<F64x2>, 2>);

pair_api!(
    DormandPrince853x2,
    Dop853,
    "dop853",
    2,
    OdeSystem2,
    "OdeSystem2::rhs2"
);

/// Four [`Dop853`] integrations of the same system advanced together in the four lanes of
/// [`F64x4`] vectors (one AVX register each when the build targets AVX2, two SSE2 ones
/// otherwise), each lane with the result it would have alone: [`DormandPrince853x2`]'s
/// driver and stages on four lanes instead of two. A lane that has stopped idles (steps
/// with `h = 0` at its last state) while another runs; the last lane running goes on alone
/// with the scalar solver.
///
/// ```
/// use gaitfind_dynamics::ode::{
///     Dop853, DormandPrince853x4, F64x4, OdeSystem, OdeSystem4, RhsError, StepOptions,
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
/// let opts = StepOptions::new(1e-10, 1e-10);
/// let mut lanes = DormandPrince853x4::new(2, opts.clone())?;
/// for (j, a) in [0.5, 2.5, 1.0, 3.0].into_iter().enumerate() {
///     lanes.reset(j, 0.0, &[a, 0.0])?;
/// }
/// let mut ev = [(), (), (), ()];
/// let [e0, e1, e2, e3] = &mut ev;
/// let stops = lanes.integrate(&mut Pendulum, [e0, e1, e2, e3], 10.0).expect("rhs is fine");
///
/// let mut alone = Dop853::new(2, opts)?;
/// alone.reset(0.0, &[3.0, 0.0])?;
/// let stop = alone.integrate(&mut Pendulum, &mut (), 10.0, &mut ())?;
/// assert_eq!(stops[3], Ok(stop));
/// assert_eq!(lanes.state(3), alone.state()); // the same bits
/// assert_eq!(lanes.stats(3), alone.stats());
/// # Ok::<(), gaitfind_dynamics::ode::IntegrateError>(())
/// ```
#[derive(Debug, Clone)]
pub struct DormandPrince853x4(Pair<Work853<F64x4>, 4>);

pair_api!(
    DormandPrince853x4,
    Dop853,
    "dop853",
    4,
    OdeSystem4,
    "OdeSystem4::rhs4"
);

/// [`DormandPrince853x4`] on [`F64x4A`]: where the process runs four lanes on AVX2 code
/// ([`avx2_lanes`](crate::ode::avx2_lanes)), its driver and stages run on their copy
/// compiled for AVX2, one AVX register per value; elsewhere on the baseline copy. Every lane
/// gets the bits of [`Dop853`] alone either way.
#[derive(Debug, Clone)]
pub struct DormandPrince853x4A(Pair<Work853<F64x4A>, 4>);

pair_api!(
    DormandPrince853x4A,
    Dop853,
    "dop853",
    4,
    OdeSystem4A,
    "OdeSystem4A::rhs4a"
);

/// The stages of every lane's `DOP853` steps, lane `j` of each entry belonging to lane
/// `j`. `y` and `k1` mirror the lanes' `Core::y` and `Core::k1`; `k[j]` is stage `j + 2`.
#[derive(Debug, Clone)]
pub(super) struct Work853<V> {
    y: Vec<V>,
    k1: Vec<V>,
    k: [Vec<V>; 15],
    y_stage: Vec<V>,
    y_new: Vec<V>,
    incr: Vec<V>,
}

impl<V: Lanes<N>, const N: usize> PairStages<N> for Work853<V> {
    type V = V;
    type Alone = Dop853;

    fn alone(dim: usize, opts: StepOptions, config: DopriConfig) -> Result<Dop853, IntegrateError> {
        Dop853::with_config(dim, opts, config)
    }
    const HINIT_ORDER: f64 = 8.0;
    const INTERPOLANT: Interpolant = Interpolant::Dop853;
    const ATTEMPT_RHS: usize = 11;

    fn default_config() -> DopriConfig {
        DopriConfig::dop853()
    }

    #[inline(always)]
    fn expo1(beta: f64) -> f64 {
        Dop853::expo1(beta)
    }

    fn new(dim: usize) -> Self {
        let v = || vec![V::c(0.0); dim];
        Self {
            y: v(),
            k1: v(),
            k: std::array::from_fn(|_| v()),
            y_stage: v(),
            y_new: v(),
            incr: v(),
        }
    }

    fn y_k1(&mut self) -> (&mut [V], &mut [V]) {
        (&mut self.y, &mut self.k1)
    }

    /// [`Dop853`]'s stage sums and error norm (the same functions), lane by lane.
    #[inline(always)]
    fn attempt<S: RhsLanes<V, N>>(
        &mut self,
        sys: &mut S,
        t: [f64; N],
        h: [f64; N],
        atol: &[f64],
        rtol: f64,
    ) -> Result<[f64; N], RhsError> {
        let n = self.y.len();
        let v = StageVectors {
            y: &self.y,
            k1: &self.k1,
            k: &mut self.k,
            y_stage: &mut self.y_stage,
            y_new: &mut self.y_new,
            incr: &mut self.incr,
        };
        let (e5, e3) = attempt_stages(v, n, V::from_array(h), atol, rtol, |c, ys, k| {
            sys.rhs_lanes(std::array::from_fn(|j| t[j] + c * h[j]), ys, k)
        })?;
        let (e5, e3) = (e5.to_array(), e3.to_array());
        Ok(std::array::from_fn(|j| error_sq(h[j], n, e5[j], e3[j])))
    }

    /// As [`Dop853`]'s accept for each lane that accepted, with the four stages of the
    /// lanes that did evaluated together. Inlined into the driver for an element with an
    /// AVX2 copy ([`Lanes::AVX2_COPY`]), so that the AVX2 copy computes it on AVX2 code
    /// too; a function of its own for the others, as before that copy existed.
    #[inline(always)]
    fn accept<S: RhsLanes<V, N>>(
        &mut self,
        sys: &mut S,
        cores: [&mut Core; N],
        acc: [Option<(f64, f64)>; N],
        t: [f64; N],
    ) -> Option<[Result<(), IntegrateError>; N]> {
        if V::AVX2_COPY {
            self.accept_body(sys, cores, acc, t)
        } else {
            self.accept_outlined(sys, cores, acc, t)
        }
    }
}

impl<V> Work853<V> {
    /// [`PairStages::accept`] as a function of its own.
    fn accept_outlined<S: RhsLanes<V, N>, const N: usize>(
        &mut self,
        sys: &mut S,
        cores: [&mut Core; N],
        acc: [Option<(f64, f64)>; N],
        t: [f64; N],
    ) -> Option<[Result<(), IntegrateError>; N]>
    where
        V: Lanes<N>,
    {
        self.accept_body(sys, cores, acc, t)
    }

    /// The body of [`PairStages::accept`].
    #[inline(always)]
    fn accept_body<S: RhsLanes<V, N>, const N: usize>(
        &mut self,
        sys: &mut S,
        mut cores: [&mut Core; N],
        acc: [Option<(f64, f64)>; N],
        t: [f64; N],
    ) -> Option<[Result<(), IntegrateError>; N]>
    where
        V: Lanes<N>,
    {
        let n = self.y.len();
        let mut res: [Result<(), IntegrateError>; N] = std::array::from_fn(|_| Ok(()));
        let mut on = [false; N];
        for j in 0..N {
            let Some((h, _)) = acc[j] else { continue };
            if self.y_new.iter().all(|v| v.to_array()[j].is_finite()) {
                on[j] = true;
            } else {
                res[j] = Err(IntegrateError::NonFiniteState { t: cores[j].t + h });
            }
        }
        if !on.contains(&true) {
            return Some(res);
        }
        let h: [f64; N] = std::array::from_fn(|j| match acc[j] {
            Some((h, _)) if on[j] => h,
            _ => 0.0,
        });
        let mut hooks = PairAccept {
            sys,
            cores: cores.each_mut().map(|c| &mut **c),
            y: &self.y,
            t,
            h,
            on,
            res: &mut res,
        };
        let v = StageVectors {
            y: &self.y,
            k1: &self.k1,
            k: &mut self.k,
            y_stage: &mut self.y_stage,
            y_new: &mut self.y_new,
            incr: &mut [],
        };
        match accept_stages(v, n, V::from_array(h), &mut hooks) {
            Ok(()) => {}
            Err(Failed::Rhs2) => return None,
            Err(Failed::AllLanes) => return Some(res),
        }
        let on = hooks.on;
        for (j, c) in cores.into_iter().enumerate() {
            let Some((h, t_new)) = acc[j].filter(|_| on[j]) else {
                continue;
            };
            let k13 = &self.k[11];
            for i in 0..n {
                c.y[i] = self.y_new[i].to_array()[j];
                c.k1[i] = k13[i].to_array()[j];
                self.y[i].set_lane(j, c.y[i]);
                self.k1[i].set_lane(j, c.k1[i]);
            }
            c.advance(h, t_new);
        }
        Some(res)
    }
}

/// Why the paired accept stopped early.
enum Failed {
    /// A paired evaluation failed.
    Rhs2,
    /// No lane is left (each has its error in `PairAccept::res`).
    AllLanes,
}

/// [`DormandPrince853x2`]'s hooks of [`accept_stages`]: lanes `on` are completing a step
/// of size `h` from `t`, the others evaluate at their start `y` and are left alone.
struct PairAccept<'a, S, V, const N: usize> {
    sys: &'a mut S,
    cores: [&'a mut Core; N],
    y: &'a [V],
    t: [f64; N],
    h: [f64; N],
    on: [bool; N],
    res: &'a mut [Result<(), IntegrateError>; N],
}

impl<S: RhsLanes<V, N>, V: Lanes<N>, const N: usize> AcceptHooks<V> for PairAccept<'_, S, V, N> {
    type Err = Failed;

    #[inline(always)]
    fn rhs(&mut self, c: f64, y: &mut [V], dydt: &mut [V]) -> Result<(), Failed> {
        for j in 0..N {
            if self.on[j] {
                self.cores[j].stats.n_rhs += 1;
            } else {
                for (v, y0) in y.iter_mut().zip(self.y) {
                    v.set_lane(j, y0.to_array()[j]);
                }
            }
        }
        let (t, h) = (self.t, self.h);
        self.sys
            .rhs_lanes(std::array::from_fn(|j| t[j] + c * h[j]), y, dydt)
            .map_err(|_| Failed::Rhs2)
    }

    fn check_fsal(&mut self, k13: &[V]) -> Result<(), Failed> {
        for j in 0..N {
            if self.on[j] && !k13.iter().all(|v| v.to_array()[j].is_finite()) {
                self.on[j] = false;
                self.res[j] = Err(IntegrateError::Rhs {
                    t: self.t[j] + self.h[j],
                    source: RhsError::NonFinite,
                });
            }
        }
        if !self.on.contains(&true) {
            Err(Failed::AllLanes)
        } else {
            Ok(())
        }
    }

    #[inline(always)]
    fn dense(&mut self, i: usize, cc: [V; 8]) {
        for j in 0..N {
            if self.on[j] {
                let out = &mut self.cores[j].cont[8 * i..8 * i + 8];
                for (o, v) in out.iter_mut().zip(cc) {
                    *o = v.to_array()[j];
                }
            }
        }
    }
}
