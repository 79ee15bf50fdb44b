//! Two `DOP853` trajectories of one system integrated side by side:
//! [`DormandPrince853x2`].

use super::control::{Core, Scheme};
use super::dense::{DenseStep, Interpolant};
use super::dop853::{accept_stages, attempt_stages, error_sq, AcceptHooks, Dop853, StageVectors};
use super::error::{IntegrateError, RhsError};
use super::events::EventSet;
use super::lanes::F64x2;
use super::options::{DopriConfig, StepOptions};
use super::pair::{pair_api, set_lane, OdeSystem2, Pair, PairStages};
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
pub struct DormandPrince853x2(Pair<Work853>);

pair_api!(DormandPrince853x2, Dop853, "dop853");

/// The stages of both lanes' `DOP853` steps, lane `j` of each entry belonging to lane `j`.
/// `y` and `k1` mirror the lanes' `Core::y` and `Core::k1`; `k[j]` is stage `j + 2`.
#[derive(Debug, Clone)]
pub(super) struct Work853 {
    y: Vec<F64x2>,
    k1: Vec<F64x2>,
    k: [Vec<F64x2>; 15],
    y_stage: Vec<F64x2>,
    y_new: Vec<F64x2>,
    incr: Vec<F64x2>,
}

impl PairStages for Work853 {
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
        let v = || vec![F64x2::splat(0.0); dim];
        Self {
            y: v(),
            k1: v(),
            k: std::array::from_fn(|_| v()),
            y_stage: v(),
            y_new: v(),
            incr: v(),
        }
    }

    fn y_k1(&mut self) -> (&mut [F64x2], &mut [F64x2]) {
        (&mut self.y, &mut self.k1)
    }

    /// [`Dop853`]'s stage sums and error norm (the same functions), lane by lane.
    #[inline(always)]
    fn attempt<S: OdeSystem2>(
        &mut self,
        sys: &mut S,
        t: [f64; 2],
        h: [f64; 2],
        atol: &[f64],
        rtol: f64,
    ) -> Result<[f64; 2], RhsError> {
        let n = self.y.len();
        let v = StageVectors {
            y: &self.y,
            k1: &self.k1,
            k: &mut self.k,
            y_stage: &mut self.y_stage,
            y_new: &mut self.y_new,
            incr: &mut self.incr,
        };
        let (e5, e3) = attempt_stages(v, n, F64x2::new(h), atol, rtol, |c, ys, k| {
            sys.rhs2([t[0] + c * h[0], t[1] + c * h[1]], ys, k)
        })?;
        let (e5, e3) = (e5.to_array(), e3.to_array());
        Ok([0, 1].map(|j| error_sq(h[j], n, e5[j], e3[j])))
    }

    /// As [`Dop853`]'s accept for each lane that accepted, with the four stages of the
    /// lanes that did evaluated together.
    fn accept<S: OdeSystem2>(
        &mut self,
        sys: &mut S,
        cores: [&mut Core; 2],
        acc: [Option<(f64, f64)>; 2],
        t: [f64; 2],
    ) -> Option<[Result<(), IntegrateError>; 2]> {
        let n = self.y.len();
        let mut res = [Ok(()), Ok(())];
        let mut on = [false; 2];
        for j in 0..2 {
            let Some((h, _)) = acc[j] else { continue };
            if self.y_new.iter().all(|v| v.to_array()[j].is_finite()) {
                on[j] = true;
            } else {
                res[j] = Err(IntegrateError::NonFiniteState { t: cores[j].t + h });
            }
        }
        if on == [false; 2] {
            return Some(res);
        }
        let h = [0, 1].map(|j| match acc[j] {
            Some((h, _)) if on[j] => h,
            _ => 0.0,
        });
        let [c0, c1] = cores;
        let mut hooks = PairAccept {
            sys,
            cores: [&mut *c0, &mut *c1],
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
        match accept_stages(v, n, F64x2::new(h), &mut hooks) {
            Ok(()) => {}
            Err(Failed::Rhs2) => return None,
            Err(Failed::AllLanes) => return Some(res),
        }
        let on = hooks.on;
        for (j, c) in [c0, c1].into_iter().enumerate() {
            let Some((h, t_new)) = acc[j].filter(|_| on[j]) else {
                continue;
            };
            let k13 = &self.k[11];
            for i in 0..n {
                c.y[i] = self.y_new[i].to_array()[j];
                c.k1[i] = k13[i].to_array()[j];
                set_lane(&mut self.y[i], j, c.y[i]);
                set_lane(&mut self.k1[i], j, c.k1[i]);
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
struct PairAccept<'a, S> {
    sys: &'a mut S,
    cores: [&'a mut Core; 2],
    y: &'a [F64x2],
    t: [f64; 2],
    h: [f64; 2],
    on: [bool; 2],
    res: &'a mut [Result<(), IntegrateError>; 2],
}

impl<S: OdeSystem2> AcceptHooks<F64x2> for PairAccept<'_, S> {
    type Err = Failed;

    #[inline(always)]
    fn rhs(&mut self, c: f64, y: &mut [F64x2], dydt: &mut [F64x2]) -> Result<(), Failed> {
        for j in 0..2 {
            if self.on[j] {
                self.cores[j].stats.n_rhs += 1;
            } else {
                for (v, y0) in y.iter_mut().zip(self.y) {
                    set_lane(v, j, y0.to_array()[j]);
                }
            }
        }
        let (t, h) = (self.t, self.h);
        self.sys
            .rhs2([t[0] + c * h[0], t[1] + c * h[1]], y, dydt)
            .map_err(|_| Failed::Rhs2)
    }

    fn check_fsal(&mut self, k13: &[F64x2]) -> Result<(), Failed> {
        for j in 0..2 {
            if self.on[j] && !k13.iter().all(|v| v.to_array()[j].is_finite()) {
                self.on[j] = false;
                self.res[j] = Err(IntegrateError::Rhs {
                    t: self.t[j] + self.h[j],
                    source: RhsError::NonFinite,
                });
            }
        }
        if self.on == [false; 2] {
            Err(Failed::AllLanes)
        } else {
            Ok(())
        }
    }

    #[inline(always)]
    fn dense(&mut self, i: usize, cc: [F64x2; 8]) {
        for j in 0..2 {
            if self.on[j] {
                let out = &mut self.cores[j].cont[8 * i..8 * i + 8];
                for (o, v) in out.iter_mut().zip(cc) {
                    *o = v.to_array()[j];
                }
            }
        }
    }
}
