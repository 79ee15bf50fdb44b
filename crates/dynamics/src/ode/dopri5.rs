//! The Dormand–Prince 5(4) pair (`DOPRI5`) with Shampine's dense output.
//!
//! Seven stages with the first-same-as-last property: the last stage is `f(t+h, y_new)`, so an
//! accepted step costs six new right-hand-side calls. Step control, error norm and counters
//! follow `dopri5.f`; see [`DormandPrince45`].

use super::control::{all_finite, call_rhs, explicit_step, solver_api, stepper_impl, Core, Scheme};
use super::dense::Interpolant;
use super::error::IntegrateError;
use super::lanes::{Elem, Kernel, Lane, LaneOps};
use super::options::{DopriConfig, StepOptions};
use super::system::OdeSystem;

// Butcher tableau of Dormand & Prince (1980), as written in dopri5.f (CDOPRI).
const C2: f64 = 0.2;
const C3: f64 = 0.3;
const C4: f64 = 0.8;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 0.2;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
// Difference of the 5th- and 4th-order weights.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// Dense output of Shampine (1986).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// Stage storage, sized once.
#[derive(Debug, Clone)]
struct Work {
    k2: Vec<f64>,
    k3: Vec<f64>,
    k4: Vec<f64>,
    k5: Vec<f64>,
    k6: Vec<f64>,
    /// `f(t+h, y_new)`: becomes `k1` of the next step (FSAL).
    k7: Vec<f64>,
    y_stage: Vec<f64>,
    y_new: Vec<f64>,
}

/// Explicit Runge–Kutta 5(4) integrator of Dormand and Prince with step-size control and
/// 4th-order dense output: a step-for-step port of Hairer's `dopri5.f` logic.
///
/// Step control (all as in `dopri5.f`):
///
/// ```text
/// err  = sqrt( (1/n) Σ (e_i / sk_i)² ),   sk_i = atol_i + rtol·max(|y_i(old)|, |y_i(new)|)
/// fac11 = err^(0.2 − 0.75 β),  fac = fac11 / facold^β,  fac = clamp(fac/safety, 1/fac_max, 1/fac_min)
/// accept (err ≤ 1):  h_new = h/fac (≤ max_step; ≤ h right after a rejection), facold = max(err, 1e-4)
/// reject:            h_new = h / min(1/fac_min, fac11/safety)
/// last step:         if t + 1.01 h > t_end then h = t_end − t
/// ```
///
/// These are evaluated without the root (from `err²`, as `ln err = ln(err²)/2`) and with
/// products where `dopri5.f` divides (`e_i·(1/sk_i)`, `h·(safety/fac)`): the same formulas,
/// with differences in the last bits of `h`, and a shorter chain of dependent operations
/// between one step's last stage and the next step's first.
///
/// The initial step comes from `HINIT` (one extra right-hand-side call). All work vectors are
/// allocated in [`new`](Self::new); stepping never allocates.
///
/// ## Reference
///
/// Hairer, Nørsett, Wanner, *Solving ODEs I*, 2nd ed., sec. II.4 (automatic step size
/// control, starting step size), II.5 (Table 5.2, `DOPRI5`), II.6 (dense output); Hairer's
/// `dopri5.f`; Dormand & Prince (1980); Shampine (1986) for the dense output.
#[derive(Debug, Clone)]
pub struct DormandPrince45 {
    core: Core,
    config: DopriConfig,
    work: Work,
}

impl DormandPrince45 {
    /// A solver for systems of dimension `dim` with the shared options `opts` and `dopri5.f`'s
    /// defaults for the rest ([`DopriConfig::dopri5`]), with all storage allocated here. Call
    /// [`reset`](Self::reset) before the first step (until then the state is `t = 0`,
    /// `y = 0`).
    ///
    /// # Errors
    ///
    /// [`IntegrateError::InvalidTolerance`] if an option is out of range (see
    /// [`StepOptions`]).
    pub fn new(dim: usize, opts: StepOptions) -> Result<Self, IntegrateError> {
        Self::with_config(dim, opts, DopriConfig::dopri5())
    }

    /// [`new`](Self::new) with the step-size controller `config` instead of `dopri5.f`'s.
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
        config.validate()?;
        let core = Core::new(dim, opts, Interpolant::Dopri5)?;
        let v = || vec![0.0; dim];
        Ok(Self {
            core,
            config,
            work: Work {
                k2: v(),
                k3: v(),
                k4: v(),
                k5: v(),
                k6: v(),
                k7: v(),
                y_stage: v(),
                y_new: v(),
            },
        })
    }

    /// The step-size controller's configuration.
    #[must_use]
    pub fn config(&self) -> &DopriConfig {
        &self.config
    }
}

/// Evaluates `$body` with `$n` bound to `$dim`, as a literal for the state sizes of small
/// models (1 to 4 coordinates) so that the component loops of the inlined body unroll
/// without a remainder loop, and as the run-time value otherwise.
macro_rules! with_small_dim {
    ($dim:expr, $n:ident => $body:expr) => {
        with_small_dim!(@sizes $dim, $n => $body; 2 4 6 8)
    };
    (@sizes $dim:expr, $n:ident => $body:expr; $($k:literal)*) => {
        match $dim {
            $($k => { let $n = $k; $body })*
            $n => $body,
        }
    };
}

pub(super) use with_small_dim;

solver_api!(DormandPrince45);

stepper_impl!(
    DormandPrince45,
    hinit_order = 5.0,
    step = explicit_step,
    |s| (&mut s.core, &mut s.work.k2, &mut s.work.k3)
);

impl Scheme for DormandPrince45 {
    #[inline]
    fn expo1(beta: f64) -> f64 {
        0.2 - beta * 0.75
    }

    #[inline]
    fn config(&self) -> &DopriConfig {
        &self.config
    }

    #[inline]
    fn attempt<S: OdeSystem>(&mut self, sys: &mut S, h: f64) -> Result<f64, IntegrateError> {
        with_small_dim!(self.core.n, n => self.attempt_n(sys, h, n))
    }

    #[inline]
    fn accept<S: OdeSystem>(
        &mut self,
        _sys: &mut S,
        h: f64,
        t_new: f64,
    ) -> Result<(), IntegrateError> {
        with_small_dim!(self.core.n, n => self.accept_n(h, t_new, n))
    }
}

impl DormandPrince45 {
    /// [`Scheme::attempt`] for `n == self.core.n`.
    #[inline(always)]
    fn attempt_n<S: OdeSystem>(
        &mut self,
        sys: &mut S,
        h: f64,
        n: usize,
    ) -> Result<f64, IntegrateError> {
        let Core {
            t,
            y,
            k1,
            atol,
            stats,
            opts,
            ..
        } = &mut self.core;
        let Work {
            k2,
            k3,
            k4,
            k5,
            k6,
            k7,
            y_stage,
            y_new,
        } = &mut self.work;
        let t = *t;
        let v = StageVectors {
            y,
            k1,
            k: [k2, k3, k4, k5, k6, k7],
            y_stage,
            y_new,
        };
        attempt_stages(v, n, h, atol, opts.tol.rel_tol, |c, ys, k| {
            call_rhs(sys, stats, t + c * h, ys, k)
        })
    }

    /// [`Scheme::accept`] for `n == self.core.n`.
    #[inline(always)]
    fn accept_n(&mut self, h: f64, t_new: f64, n: usize) -> Result<(), IntegrateError> {
        let c = &mut self.core;
        let w = &mut self.work;
        if !all_finite(&w.y_new[..n]) {
            return Err(IntegrateError::NonFiniteState { t: c.t + h });
        }
        {
            let (y, k1, yn) = (&c.y[..n], &c.k1[..n], &w.y_new[..n]);
            let (k3, k4, k5, k6, k7) = (&w.k3[..n], &w.k4[..n], &w.k5[..n], &w.k6[..n], &w.k7[..n]);
            for (i, cc) in c.cont[..5 * n].chunks_exact_mut(5).enumerate() {
                let k = [k1[i], k3[i], k4[i], k5[i], k6[i], k7[i]];
                cc.copy_from_slice(&dense_coefficients(h, y[i], yn[i], k));
            }
        }
        std::mem::swap(&mut c.k1, &mut w.k7);
        std::mem::swap(&mut c.y, &mut w.y_new);
        c.advance(h, t_new);
        Ok(())
    }
}

/// The five coefficients of Shampine's dense output (`CONTD5`) of one component over a step
/// of size `h` from `y` to `y_new`, with that component's stages `k = [k1, k3, k4, k5, k6,
/// k7]` (of one trajectory, or of two side by side).
#[inline(always)]
pub(super) fn dense_coefficients<L: LaneOps + std::ops::Neg<Output = L>>(
    h: L,
    y: L,
    y_new: L,
    k: [L; 6],
) -> [L; 5] {
    let [k1, k3, k4, k5, k6, k7] = k;
    let ydiff = y_new - y;
    let bspl = h * k1 - ydiff;
    [
        y,
        ydiff,
        bspl,
        -h * k7 + ydiff - bspl,
        h * (L::c(D1) * k1
            + L::c(D3) * k3
            + L::c(D4) * k4
            + L::c(D5) * k5
            + L::c(D6) * k6
            + L::c(D7) * k7),
    ]
}

/// The vectors of one attempt, of one trajectory (`E = f64`) or two (`E = f64x2`), each
/// of length `n`: the start `y` with its derivative `k1`, the stages `k2..k7` (`k7` is
/// `f(t+h, y_new)`), the stage state and the candidate new state.
pub(super) struct StageVectors<'a, E> {
    pub(super) y: &'a [E],
    pub(super) k1: &'a [E],
    pub(super) k: [&'a mut [E]; 6],
    pub(super) y_stage: &'a mut [E],
    pub(super) y_new: &'a mut [E],
}

/// The stages of an attempt of size `h` (per trajectory) and its squared error norm (per
/// trajectory), for `DormandPrince45` and, lane by lane, `DormandPrince45x2`: the one copy
/// of `dopri5.f`'s stage sums and error norm, so that both give each trajectory the same
/// bits. `rhs(c, y, dydt)` evaluates the derivative at the node `c` of the step (the time
/// `t + c·h` of each trajectory). `atol` and `rtol` are the tolerances of every trajectory.
///
/// Every stage combination runs over pairs of components (see [`Lane`]). The newest stage's
/// term is added last, outside the sum, as y + h·Σ_{j<i} a_j k_j + (h·a_i)·k_i (and so is
/// k7's in the error): the rest of the sum is ready before k_i is, and what is left on the
/// chain from one stage to the next is one product and one sum instead of two of each.
/// dopri5.f's h·(Σ a_j k_j) differs in the last bits.
#[inline(always)]
pub(super) fn attempt_stages<E: Elem, Er>(
    v: StageVectors<'_, E>,
    n: usize,
    h: E::PerTrajectory,
    atol: &[f64],
    rtol: f64,
    mut rhs: impl FnMut(f64, &[E], &mut [E]) -> Result<(), Er>,
) -> Result<E::PerTrajectory, Er> {
    // Re-slicing everything to `n` lets the compiler drop the bounds checks.
    let (y, k1) = (&v.y[..n], &v.k1[..n]);
    let [k2, k3, k4, k5, k6, k7] = v.k;
    let (k2, k3, k4, k5, k6, k7) = (
        &mut k2[..n],
        &mut k3[..n],
        &mut k4[..n],
        &mut k5[..n],
        &mut k6[..n],
        &mut k7[..n],
    );
    let (ys, yn) = (&mut v.y_stage[..n], &mut v.y_new[..n]);
    let none: &[E] = &[];
    let stage = |k| Stage::new(h, y, k1, k);
    E::for_each(n, &mut stage([none; 5]).into::<2>(ys));
    rhs(C2, ys, k2)?;
    E::for_each(n, &mut stage([k2, none, none, none, none]).into::<3>(ys));
    rhs(C3, ys, k3)?;
    E::for_each(n, &mut stage([k2, k3, none, none, none]).into::<4>(ys));
    rhs(C4, ys, k4)?;
    E::for_each(n, &mut stage([k2, k3, k4, none, none]).into::<5>(ys));
    rhs(C5, ys, k5)?;
    E::for_each(n, &mut stage([k2, k3, k4, k5, none]).into::<6>(ys));
    rhs(1.0, ys, k6)?;
    E::for_each(n, &mut stage([k2, k3, k4, k5, k6]).into::<7>(yn));
    rhs(1.0, yn, k7)?;
    let mut norm = ErrorNorm {
        stage: stage([k3, k4, k5, k6, k7]),
        y_new: yn,
        atol: &atol[..n],
        rtol,
        sum: E::per_trajectory(0.0),
    };
    E::for_each(n, &mut norm);
    Ok(if n == 0 {
        E::per_trajectory(0.0)
    } else {
        norm.sum / E::per_trajectory(n as f64)
    })
}

/// What the stage sums read: the step size, the start and the stages computed so far
/// (`k[0]` = k2, … for the sums; k3, …, k7 for the error).
struct Stage<'a, E: Elem> {
    h: E::PerTrajectory,
    y: &'a [E],
    k1: &'a [E],
    k: [&'a [E]; 5],
}

impl<'a, E: Elem> Stage<'a, E> {
    #[inline(always)]
    fn new(h: E::PerTrajectory, y: &'a [E], k1: &'a [E], k: [&'a [E]; 5]) -> Self {
        Self { h, y, k1, k }
    }

    /// The kernel writing the state of stage `S` into `out`.
    #[inline(always)]
    fn into<const S: usize>(self, out: &'a mut [E]) -> StageSum<'a, E, S> {
        StageSum { stage: self, out }
    }
}

/// The state of stage `S` (2..=6; 7 is `y_new`).
struct StageSum<'a, E: Elem, const S: usize> {
    stage: Stage<'a, E>,
    out: &'a mut [E],
}

impl<E: Elem, const S: usize> Kernel<E> for StageSum<'_, E, S> {
    #[inline(always)]
    fn run<L: Lane<E>>(&mut self, i: usize) {
        let s = &self.stage;
        let h = L::of(s.h);
        let c = L::c;
        let (y, k1) = (L::at(s.y, i), L::at(s.k1, i));
        let k = |j: usize| L::at(s.k[j - 2], i);
        let v = match S {
            2 => y + k1 * (h * c(A21)),
            3 => y + h * (c(A31) * k1) + k(2) * (h * c(A32)),
            4 => y + h * (c(A41) * k1 + c(A42) * k(2)) + k(3) * (h * c(A43)),
            5 => y + h * (c(A51) * k1 + c(A52) * k(2) + c(A53) * k(3)) + k(4) * (h * c(A54)),
            6 => {
                y + h * (c(A61) * k1 + c(A62) * k(2) + c(A63) * k(3) + c(A64) * k(4))
                    + k(5) * (h * c(A65))
            }
            _ => {
                y + h * (c(A71) * k1 + c(A73) * k(3) + c(A74) * k(4) + c(A75) * k(5))
                    + k(6) * (h * c(A76))
            }
        };
        v.put(self.out, i);
    }
}

/// The sum over the components of the squared scaled error, in component order.
struct ErrorNorm<'a, E: Elem> {
    /// With `k` = k3, …, k7.
    stage: Stage<'a, E>,
    y_new: &'a [E],
    atol: &'a [f64],
    rtol: f64,
    sum: E::PerTrajectory,
}

impl<E: Elem> Kernel<E> for ErrorNorm<'_, E> {
    #[inline(always)]
    fn run<L: Lane<E>>(&mut self, i: usize) {
        let s = &self.stage;
        let h = L::of(s.h);
        let c = L::c;
        let k = |j: usize| L::at(s.k[j - 3], i);
        let e =
            (c(E1) * L::at(s.k1, i) + c(E3) * k(3) + c(E4) * k(4) + c(E5) * k(5) + c(E6) * k(6))
                * h
                + k(7) * (h * c(E7));
        // `if a > b { a } else { b }`, which a NaN makes NaN either way (it rejects the
        // step); cheaper than `f64::max`.
        let y_max = L::at(s.y, i)
            .abs()
            .max_or_second(L::at(self.y_new, i).abs());
        let sk = L::shared(self.atol, i) + c(self.rtol) * y_max;
        // e·(1/sk): the reciprocal waits only for y_new, the product for k7.
        let r = e * (c(1.0) / sk);
        (r * r).add_to(&mut self.sum);
    }
}
