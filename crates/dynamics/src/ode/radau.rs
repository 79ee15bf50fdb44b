//! The implicit Radau IIA method of order 5 (three stages), for stiff systems.
//!
//! Each step solves the collocation equations for the stage increments `Z = Y − y` with a
//! simplified Newton iteration whose iteration matrix, after the similarity transform `T` of
//! the Runge–Kutta matrix `A` (`T⁻¹A⁻¹T = diag(γ, [[α, −β], [β, α]])`), splits into one real
//! and one complex `n × n` system:
//!
//! ```text
//! (γ/h · I − J) ΔW₁ = R₁            ((α + iβ)/h · I − J) (ΔW₂ + iΔW₃) = R₂ + iR₃
//! Z = T W
//! ```
//!
//! Both are factorised with `faer`'s partial-pivoting LU and reused for as many steps as the
//! step size allows; the Jacobian is reused until the Newton contraction rate exceeds
//! `THET`. The state and dense output live in the same [`Core`] as the explicit pairs', so
//! events and observers see Radau steps through the unchanged [`DenseStep`](super::DenseStep)
//! machinery (the collocation polynomial is one more interpolant form there).
//!
//! ## Reference
//!
//! E. Hairer, G. Wanner, *Solving Ordinary Differential Equations II: Stiff and
//! Differential-Algebraic Problems*, 2nd ed., Springer 1996, sec. IV.8 (implementation of
//! implicit Runge–Kutta methods: transformation of the Newton system, starting values,
//! stopping criterion, error estimate (8.19)–(8.20), Gustafsson's predictive controller
//! (8.25)), and the authors' Fortran code `radau5.f` (version of 2002), whose parameter
//! defaults and control flow are followed here.

use std::mem::MaybeUninit;

use faer::dyn_stack::MemStack;
use faer::linalg::lu::partial_pivoting::{factor, solve};
use faer::perm::PermRef;
use faer::{c64, Mat, MatMut, Par};

use super::control::{all_finite, call_rhs, solver_api, stepper_impl, Core, H_FLOOR, UROUND};
use super::dense::{Interpolant, RADAU_C1 as C1, RADAU_C2 as C2};
use super::error::{IntegrateError, RhsError};
use super::options::{Radau5Config, StepOptions};
use super::system::OdeSystem;

/// Dense-output coefficients per component: the collocation polynomial of degree 3.
const RADAU_COEFS: usize = Interpolant::Radau5.n_coef();
const C1M1: f64 = C1 - 1.0;
const C2M1: f64 = C2 - 1.0;
const C1MC2: f64 = C1 - C2;
// Error estimate weights: −(13 + 7√6)/3, (−13 + 7√6)/3, −1/3.
const DD1: f64 = -10.048_809_399_827_416;
const DD2: f64 = 1.382_142_733_160_749;
const DD3: f64 = -1.0 / 3.0;
// Eigenvalues of A⁻¹: the real one γ and the pair α ± iβ.
const GAMMA: f64 = 3.637_834_252_744_496;
const ALPHA: f64 = 2.681_082_873_627_752_3;
const BETA: f64 = 3.050_430_199_247_410_5;
/// The transformation `T` with `T⁻¹A⁻¹T = diag(γ, [[α, −β], [β, α]])`, as printed in
/// `radau5.f` (rounded to f64).
const T: [[f64; 3]; 3] = [
    [
        0.09123239487089295,
        -0.1412552950209542,
        -0.030029194105147424,
    ],
    [0.241717932707107, 0.20412935229379994, 0.3829421127572619],
    [0.966048182615093, 1.0, 0.0],
];
/// `T⁻¹`.
const TI: [[f64; 3]; 3] = [
    [4.325579890063155, 0.33919925181580984, 0.5417705399358749],
    [
        -4.178718591551905,
        -0.32768282076106237,
        0.47662355450055044,
    ],
    [-0.5028726349457868, 2.571926949855605, -0.5960392048282249],
];

/// One LU factorisation with its permutation, factorised in place.
#[derive(Debug, Clone)]
struct Lu<T> {
    a: Mat<T>,
    perm: Vec<usize>,
    perm_inv: Vec<usize>,
}

impl<T: faer::traits::ComplexField> Lu<T> {
    fn new(n: usize) -> Self {
        Self {
            a: Mat::zeros(n, n),
            perm: vec![0; n],
            perm_inv: vec![0; n],
        }
    }

    /// Factorises `a` in place.
    fn factor(&mut self, stack: &mut [MaybeUninit<u64>]) {
        factor::lu_in_place(
            self.a.as_mut(),
            &mut self.perm,
            &mut self.perm_inv,
            Par::Seq,
            MemStack::new_any(stack),
            Default::default(),
        );
    }

    /// Solves `A x = b` in place, `b` of length `n`.
    fn solve(&self, b: &mut [T], stack: &mut [MaybeUninit<u64>]) {
        let n = b.len();
        let a = self.a.as_ref();
        let perm = PermRef::new_checked(&self.perm, &self.perm_inv, n);
        solve::solve_in_place(
            a,
            a,
            perm,
            MatMut::from_column_major_slice_mut(b, n, 1),
            Par::Seq,
            MemStack::new_any(stack),
        );
    }
}

/// Index of the first zero or non-finite pivot of a factorised real matrix.
fn bad_pivot_real(lu: &Lu<f64>) -> Option<usize> {
    (0..lu.a.nrows()).find(|&i| {
        let d = lu.a[(i, i)];
        d == 0.0 || !d.is_finite()
    })
}

/// Index of the first zero or non-finite pivot of a factorised complex matrix.
fn bad_pivot_complex(lu: &Lu<c64>) -> Option<usize> {
    (0..lu.a.nrows()).find(|&i| {
        let d = lu.a[(i, i)];
        (d.re == 0.0 && d.im == 0.0) || !(d.re.is_finite() && d.im.is_finite())
    })
}

/// Vectors and matrices, sized once.
#[derive(Debug, Clone)]
struct Work {
    /// Stage increments `Z_k = Y_k − y` (also the Newton corrections, transformed).
    z: [Vec<f64>; 3],
    /// Transformed increments `W = T⁻¹ Z`.
    w: [Vec<f64>; 3],
    y_stage: Vec<f64>,
    /// Error estimate; also the scratch derivative of the difference Jacobian.
    err: Vec<f64>,
    /// `atol_i + rtol·|y_i|` with the tolerances transformed as in `radau5.f`.
    scal: Vec<f64>,
    /// `∂f/∂y`, row-major.
    jac: Vec<f64>,
    e1: Lu<f64>,
    e2: Lu<c64>,
    /// The complex right-hand side `R₂ + iR₃`.
    cz: Vec<c64>,
    /// Scratch of `faer`'s LU and solve (one permutation's worth).
    stack: Vec<MaybeUninit<u64>>,
}

/// Reuse state between steps.
#[derive(Debug, Clone)]
struct Control {
    /// The Jacobian was evaluated at the start of the current step (`CALJAC`).
    jac_fresh: bool,
    /// The Jacobian must be re-evaluated before the next attempt.
    jac_stale: bool,
    /// Step size the iteration matrices are factorised for; NaN when they are not.
    lu_h: f64,
    /// Newton contraction rate estimate of the last iteration.
    theta: f64,
    /// `θ/(1 − θ)` of the last step (`FACCON`).
    faccon: f64,
    /// Step size and error of the last accepted step, for Gustafsson's controller.
    h_acc: f64,
    err_acc: f64,
    /// Singular factorisations since the last accepted step.
    n_singular: usize,
}

impl Control {
    /// The state before the first step, `thet` the configured
    /// [`jacobian_rate`](Radau5Config::jacobian_rate).
    fn fresh(thet: f64) -> Self {
        Self {
            jac_fresh: false,
            jac_stale: true,
            lu_h: f64::NAN,
            theta: thet,
            faccon: 1.0,
            h_acc: 0.0,
            err_acc: 1.0,
            n_singular: 0,
        }
    }
}

/// How the Newton iteration of one attempt ended.
enum Newton {
    /// Converged after this many iterations.
    Converged(usize),
    /// Converging too slowly to meet the tolerance: retry with the step scaled by the factor.
    Slow(f64),
    /// Diverged, produced a non-finite correction or hit the iteration limit.
    Failed,
}

/// Implicit Runge–Kutta method Radau IIA of order 5 (3 stages, stiffly accurate,
/// L-stable) with step-size control, Jacobian and LU reuse and dense output: the algorithm
/// of Hairer and Wanner's `radau5.f`, for systems `y' = f(t, y)` (identity mass matrix).
///
/// Per step, a simplified Newton iteration (at most 7 iterations, starting from the
/// extrapolated collocation polynomial of the previous step) costs 3 right-hand-side calls
/// and one real plus one complex `n × n` back-substitution per iteration. The Jacobian comes
/// from [`OdeSystem::jacobian_to`], or by forward differences (`n` extra calls) when the
/// system provides none. Control, as in `radau5.f`:
///
/// ```text
/// tolerances:  rtol' = 0.1·rtol^(2/3),  atol' = atol·rtol'/rtol,  sc_i = atol'_i + rtol'·|y_i|
/// Newton:      stop when θ/(1−θ)·‖ΔZ‖ ≤ κ = max(10u/rtol', min(0.03, √rtol')); give up when
///              θ ≥ 0.99 or after 7 iterations (h ← h/2); shrink early when the predicted
///              final correction exceeds κ
/// error:       e = (γ/h − J)⁻¹ (f(y) + (d₁Z₁ + d₂Z₂ + d₃Z₃)/h), filtered once more through
///              (γ/h − J)⁻¹ after a rejection or on the first step
/// step size:   h_new = h / clamp(err^(1/4)/fac, 1/fac_max, 1/fac_min),
///              fac = min(safety, safety·(1 + 2·7)/(iterations + 2·7)), then Gustafsson's
///              predictive correction; h is kept if h_new/h ∈ [1, 1.2] and the Jacobian is
///              reused (no refactorisation)
/// Jacobian:    re-evaluated after a step whose contraction rate exceeded 0.001, or after
///              a rejection made with an old Jacobian
/// ```
///
/// [`Radau5Config`] holds these settings ([`Radau5Config::default`]: `radau5.f`'s, safety
/// 0.9, step ratio in `[0.2, 8]`, 7 Newton iterations). The first step is chosen by the `HINIT` heuristic unless
/// `initial_step` is set. All storage, including the LU factors, is allocated in
/// [`new`](Self::new); stepping does not allocate as long as the system's
/// [`rhs`](OdeSystem::rhs) and [`jacobian_to`](OdeSystem::jacobian_to) don't.
///
/// The dense output is the collocation polynomial (order 3 inside the step, exact at the
/// nodes); [`Stats`](super::Stats) counts Jacobians and LU decompositions besides
/// right-hand-side calls (difference-Jacobian calls included there).
///
/// ## Reference
///
/// Hairer, Wanner, *Solving ODEs II*, 2nd ed., sec. IV.8; Hairer's `radau5.f`.
#[derive(Debug, Clone)]
pub struct Radau5 {
    core: Core,
    config: Radau5Config,
    work: Work,
    ctl: Control,
}

impl Radau5 {
    /// A solver for systems of dimension `dim` with the shared options `opts` and
    /// `radau5.f`'s defaults for the rest ([`Radau5Config::default`]), with all storage
    /// allocated here. Call [`reset`](Self::reset) before the first step.
    ///
    /// # Errors
    ///
    /// [`IntegrateError::InvalidTolerance`] if an option is out of range (see
    /// [`StepOptions`]).
    pub fn new(dim: usize, opts: StepOptions) -> Result<Self, IntegrateError> {
        Self::with_config(dim, opts, Radau5Config::default())
    }

    /// [`new`](Self::new) with the configuration `config` instead of `radau5.f`'s.
    ///
    /// # Errors
    ///
    /// [`IntegrateError::InvalidTolerance`] if an option is out of range (see
    /// [`StepOptions`] and [`Radau5Config`]).
    pub fn with_config(
        dim: usize,
        opts: StepOptions,
        config: Radau5Config,
    ) -> Result<Self, IntegrateError> {
        config.validate()?;
        let core = Core::new(dim, opts, Interpolant::Radau5)?;
        let v = || vec![0.0; dim];
        let req = factor::lu_in_place_scratch::<usize, c64>(dim, dim, Par::Seq, Default::default())
            .or(factor::lu_in_place_scratch::<usize, f64>(
                dim,
                dim,
                Par::Seq,
                Default::default(),
            ))
            .or(solve::solve_in_place_scratch::<usize, c64>(
                dim,
                1,
                Par::Seq,
            ))
            .or(solve::solve_in_place_scratch::<usize, f64>(
                dim,
                1,
                Par::Seq,
            ));
        let words = req.unaligned_bytes_required().div_ceil(8) + 1;
        Ok(Self {
            core,
            work: Work {
                z: [v(), v(), v()],
                w: [v(), v(), v()],
                y_stage: v(),
                err: v(),
                scal: v(),
                jac: vec![0.0; dim * dim],
                e1: Lu::new(dim),
                e2: Lu::new(dim),
                cz: vec![c64::new(0.0, 0.0); dim],
                stack: vec![MaybeUninit::uninit(); words],
            },
            ctl: Control::fresh(config.jacobian_rate),
            config,
        })
    }

    /// The method's configuration.
    #[must_use]
    pub fn config(&self) -> &Radau5Config {
        &self.config
    }

    /// `∂f/∂y` at the current state into `work.jac`, from the system or by differences.
    fn jacobian<S: OdeSystem>(&mut self, sys: &mut S) -> Result<(), IntegrateError> {
        let c = &mut self.core;
        let wk = &mut self.work;
        let (n, t) = (c.n, c.t);
        c.stats.n_jacobian += 1;
        let exact = sys
            .jacobian_to(t, &c.y, &mut wk.jac)
            .map_err(|source| IntegrateError::Rhs { t, source })?;
        if !exact {
            // radau5.f's increments: √(u·max(1e-5, |y_j|))
            wk.y_stage.copy_from_slice(&c.y);
            for j in 0..n {
                let ysafe = wk.y_stage[j];
                let delt = (UROUND * ysafe.abs().max(1e-5)).sqrt();
                wk.y_stage[j] = ysafe + delt;
                call_rhs(sys, &mut c.stats, t, &wk.y_stage, &mut wk.err)?;
                for i in 0..n {
                    wk.jac[i * n + j] = (wk.err[i] - c.k1[i]) / delt;
                }
                wk.y_stage[j] = ysafe;
            }
        }
        self.ctl.jac_fresh = true;
        self.ctl.jac_stale = false;
        self.ctl.lu_h = f64::NAN;
        Ok(())
    }

    /// Forms and factorises `γ/h − J` and `(α + iβ)/h − J`. Returns false if either is
    /// singular.
    fn decompose(&mut self, h: f64) -> bool {
        let n = self.core.n;
        let wk = &mut self.work;
        let fac1 = GAMMA / h;
        let shift = c64::new(ALPHA / h, BETA / h);
        for i in 0..n {
            for j in 0..n {
                let a = -wk.jac[i * n + j];
                wk.e1.a[(i, j)] = a;
                wk.e2.a[(i, j)] = c64::new(a, 0.0);
            }
            wk.e1.a[(i, i)] += fac1;
            wk.e2.a[(i, i)] += shift;
        }
        wk.e1.factor(&mut wk.stack);
        wk.e2.factor(&mut wk.stack);
        self.core.stats.n_lu += 1;
        bad_pivot_real(&wk.e1).is_none() && bad_pivot_complex(&wk.e2).is_none()
    }

    /// Starting values of the Newton iteration: the previous step's collocation polynomial
    /// continued past its end (`extrapolate`), or zero.
    fn starting_values(&mut self, h: f64, extrapolate: bool) {
        let c = &self.core;
        let [z1, z2, z3] = &mut self.work.z;
        let [w1, w2, w3] = &mut self.work.w;
        if !extrapolate {
            for v in [z1, z2, z3, w1, w2, w3] {
                v.fill(0.0);
            }
            return;
        }
        let c3q = h / c.h_acc;
        let (c1q, c2q) = (C1 * c3q, C2 * c3q);
        for (i, cc) in c.cont.chunks_exact(RADAU_COEFS).enumerate().take(c.n) {
            let at = |q: f64| q * (cc[1] + (q - C2M1) * (cc[2] + (q - C1M1) * cc[3]));
            let (a1, a2, a3) = (at(c1q), at(c2q), at(c3q));
            z1[i] = a1;
            z2[i] = a2;
            z3[i] = a3;
            w1[i] = TI[0][0] * a1 + TI[0][1] * a2 + TI[0][2] * a3;
            w2[i] = TI[1][0] * a1 + TI[1][1] * a2 + TI[1][2] * a3;
            w3[i] = TI[2][0] * a1 + TI[2][1] * a2 + TI[2][2] * a3;
        }
    }

    /// The simplified Newton iteration for a step of size `h` from `(t, y)`.
    fn newton<S: OdeSystem>(
        &mut self,
        sys: &mut S,
        h: f64,
        extrapolate: bool,
        fnewt: f64,
    ) -> Result<Newton, IntegrateError> {
        self.starting_values(h, extrapolate);
        let c = &mut self.core;
        let wk = &mut self.work;
        let ctl = &mut self.ctl;
        let (n, t) = (c.n, c.t);
        let [z1, z2, z3] = &mut wk.z;
        let [w1, w2, w3] = &mut wk.w;
        let fac1 = GAMMA / h;
        let (alphn, betan) = (ALPHA / h, BETA / h);
        ctl.faccon = ctl.faccon.max(UROUND).powf(0.8);
        ctl.theta = self.config.jacobian_rate;
        let nit = self.config.max_newton_iterations;
        let mut dynold = 0.0;
        let mut thqold = 0.0;
        let mut newt = 0;
        loop {
            if newt >= nit {
                return Ok(Newton::Failed);
            }
            for (zk, ck) in [(&mut *z1, C1), (&mut *z2, C2), (&mut *z3, 1.0)] {
                for i in 0..n {
                    wk.y_stage[i] = c.y[i] + zk[i];
                }
                // the stage derivative overwrites the increment it was formed from
                call_rhs(sys, &mut c.stats, t + ck * h, &wk.y_stage, zk)?;
            }
            for i in 0..n {
                let (a1, a2, a3) = (z1[i], z2[i], z3[i]);
                z1[i] = TI[0][0] * a1 + TI[0][1] * a2 + TI[0][2] * a3 - w1[i] * fac1;
                let r2 = TI[1][0] * a1 + TI[1][1] * a2 + TI[1][2] * a3;
                let r3 = TI[2][0] * a1 + TI[2][1] * a2 + TI[2][2] * a3;
                wk.cz[i] = c64::new(
                    r2 - w2[i] * alphn + w3[i] * betan,
                    r3 - w3[i] * alphn - w2[i] * betan,
                );
            }
            wk.e1.solve(z1, &mut wk.stack);
            wk.e2.solve(&mut wk.cz, &mut wk.stack);
            for i in 0..n {
                z2[i] = wk.cz[i].re;
                z3[i] = wk.cz[i].im;
            }
            newt += 1;
            let mut dyno = 0.0;
            for i in 0..n {
                let s = wk.scal[i];
                dyno += (z1[i] / s).powi(2) + (z2[i] / s).powi(2) + (z3[i] / s).powi(2);
            }
            let dyno = (dyno / (3 * n).max(1) as f64).sqrt();
            if !dyno.is_finite() {
                return Ok(Newton::Failed);
            }
            if newt > 1 && newt < nit {
                let thq = dyno / dynold;
                ctl.theta = if newt == 2 {
                    thq
                } else {
                    f64::sqrt(thq * thqold)
                };
                thqold = thq;
                if !(ctl.theta < 0.99) {
                    return Ok(Newton::Failed);
                }
                ctl.faccon = ctl.theta / (1.0 - ctl.theta);
                let left = (nit - 1 - newt) as i32;
                let dyth = ctl.faccon * dyno * ctl.theta.powi(left) / fnewt;
                if dyth >= 1.0 {
                    // the correction predicted after the last allowed iteration is too big
                    let qnewt = dyth.clamp(1e-4, 20.0);
                    return Ok(Newton::Slow(0.8 * qnewt.powf(-1.0 / (4.0 + left as f64))));
                }
            }
            dynold = dyno.max(UROUND);
            for i in 0..n {
                let (f1, f2, f3) = (w1[i] + z1[i], w2[i] + z2[i], w3[i] + z3[i]);
                w1[i] = f1;
                w2[i] = f2;
                w3[i] = f3;
                z1[i] = T[0][0] * f1 + T[0][1] * f2 + T[0][2] * f3;
                z2[i] = T[1][0] * f1 + T[1][1] * f2 + T[1][2] * f3;
                z3[i] = T[2][0] * f1 + f2;
            }
            if ctl.faccon * dyno <= fnewt {
                return Ok(Newton::Converged(newt));
            }
        }
    }

    /// The scaled error norm of the converged step (`ESTRAD`); `filter` applies the second
    /// solve that damps the estimate's stiff components.
    fn error_estimate<S: OdeSystem>(
        &mut self,
        sys: &mut S,
        h: f64,
        filter: bool,
    ) -> Result<f64, IntegrateError> {
        let c = &mut self.core;
        let wk = &mut self.work;
        let n = c.n;
        let [z1, z2, z3] = &wk.z;
        // w is free once the increments are final: w[1] keeps the combination, w[0] the
        // derivative of the filtering pass
        let [f1, f2, _] = &mut wk.w;
        let (hee1, hee2, hee3) = (DD1 / h, DD2 / h, DD3 / h);
        for i in 0..n {
            f2[i] = hee1 * z1[i] + hee2 * z2[i] + hee3 * z3[i];
            wk.err[i] = f2[i] + c.k1[i];
        }
        wk.e1.solve(&mut wk.err, &mut wk.stack);
        let scal = &wk.scal;
        let norm = |err: &[f64]| {
            let s: f64 = err.iter().zip(scal).map(|(e, s)| (e / s).powi(2)).sum();
            (s / n.max(1) as f64).sqrt().max(1e-10)
        };
        let mut e = norm(&wk.err);
        if e >= 1.0 && filter {
            for i in 0..n {
                wk.y_stage[i] = c.y[i] + wk.err[i];
            }
            call_rhs(sys, &mut c.stats, c.t, &wk.y_stage, f1)?;
            for i in 0..n {
                wk.err[i] = f1[i] + f2[i];
            }
            wk.e1.solve(&mut wk.err, &mut wk.stack);
            e = norm(&wk.err);
        }
        // NaN compares false everywhere: report it as a huge error so the step is rejected
        Ok(if e.is_nan() { f64::INFINITY } else { e })
    }

    /// Completes an accepted step of size `h`: new state and collocation coefficients.
    fn accept(&mut self, h: f64, t_new: f64) -> Result<(), IntegrateError> {
        let c = &mut self.core;
        let Work { z, y_stage, .. } = &mut self.work;
        let n = c.n;
        let [z1, z2, z3] = z;
        for i in 0..n {
            y_stage[i] = c.y[i] + z3[i];
        }
        if !all_finite(y_stage) {
            return Err(IntegrateError::NonFiniteState { t: c.t + h });
        }
        for (i, cc) in c.cont.chunks_exact_mut(RADAU_COEFS).enumerate().take(n) {
            let c1 = (z2[i] - z3[i]) / C2M1;
            let ak = (z1[i] - z2[i]) / C1MC2;
            let acont3 = (ak - z1[i] / C1) / C2;
            let c2 = (ak - c1) / C1M1;
            cc[0] = y_stage[i];
            cc[1] = c1;
            cc[2] = c2;
            cc[3] = c2 - acont3;
        }
        std::mem::swap(&mut c.y, y_stage);
        c.k1_valid = false;
        c.advance(h, t_new);
        Ok(())
    }
}

solver_api!(Radau5);

stepper_impl!(Radau5, hinit_order = 5.0, step = Radau5::step_once, |s| (
    &mut s.core,
    &mut s.work.y_stage,
    &mut s.work.err
));

impl Radau5 {
    /// One accepted step towards `t_end` (`Stepper::accepted_step`): `radau5.f`'s step
    /// loop with its rejections, Newton failures and Jacobian/LU reuse decisions.
    fn step_once<S: OdeSystem>(&mut self, sys: &mut S, t_end: f64) -> Result<(), IntegrateError> {
        if self.core.stats.n_steps == 0 {
            // a new trajectory (reset): nothing of the old one may be reused
            self.ctl = Control::fresh(self.config.jacobian_rate);
        }
        let n = self.core.n;
        {
            let c = &mut self.core;
            if !c.k1_valid {
                call_rhs(sys, &mut c.stats, c.t, &c.y, &mut c.k1)?;
                if !all_finite(&c.k1) {
                    return Err(IntegrateError::Rhs {
                        t: c.t,
                        source: RhsError::NonFinite,
                    });
                }
                c.k1_valid = true;
            }
        }
        let c = &self.core;
        let max_steps = c.opts.max_steps;
        let Radau5Config {
            safety,
            fac_min,
            fac_max,
            max_newton_iterations: nit,
            jacobian_rate: thet,
            keep_step: (quot1, quot2),
            max_singular,
        } = self.config;
        let rtol_user = c.opts.tol.rel_tol;
        // radau5.f's transformation: the order-3 error estimate is measured against a
        // tolerance that makes the order-5 solution's error about the requested one
        let rtol = 0.1 * rtol_user.powf(2.0 / 3.0);
        let quot = rtol / rtol_user;
        for i in 0..n {
            self.work.scal[i] = c.atol[i] * quot + rtol * c.y[i].abs();
        }
        let fnewt = (10.0 * UROUND / rtol).max(0.03_f64.min(rtol.sqrt()));
        let hmax = c.hmax(t_end);
        let (facl, facr) = (1.0 / fac_min, 1.0 / fac_max);
        let cfac = safety * (1 + 2 * nit) as f64;
        let extrapolate = c.stats.n_accepted > 0 && c.t == c.t_dense_end && c.h_acc > 0.0;
        let mut h = c.h.min(hmax);
        let mut reject = false;
        let mut newton_failed = false;
        loop {
            let c = &mut self.core;
            if c.stats.n_steps >= max_steps {
                return Err(IntegrateError::MaxSteps { t: c.t, max_steps });
            }
            if 0.1 * h.abs() <= c.t.abs() * UROUND || h.abs() < H_FLOOR {
                return Err(if newton_failed {
                    IntegrateError::NewtonFailure { t: c.t, h }
                } else {
                    IntegrateError::StepSizeUnderflow { t: c.t, h }
                });
            }
            let h_planned = h;
            let last = c.t + 1.0001 * h >= t_end;
            if last {
                h = t_end - c.t;
            }
            c.stats.n_steps += 1;
            let first = c.stats.n_accepted == 0;
            if self.ctl.jac_stale {
                self.jacobian(sys)?;
            }
            if self.ctl.lu_h != h {
                if !self.decompose(h) {
                    self.ctl.lu_h = f64::NAN;
                    self.ctl.n_singular += 1;
                    if self.ctl.n_singular >= max_singular {
                        return Err(IntegrateError::SingularIterationMatrix { t: self.core.t, h });
                    }
                    h *= 0.5;
                    reject = true;
                    self.ctl.jac_stale |= !self.ctl.jac_fresh;
                    continue;
                }
                self.ctl.lu_h = h;
            }
            let newt = match self.newton(sys, h, extrapolate, fnewt)? {
                Newton::Converged(k) => k,
                Newton::Slow(factor) => {
                    h *= factor;
                    reject = true;
                    self.ctl.jac_stale |= !self.ctl.jac_fresh;
                    continue;
                }
                Newton::Failed => {
                    h *= 0.5;
                    reject = true;
                    newton_failed = true;
                    self.ctl.jac_stale |= !self.ctl.jac_fresh;
                    continue;
                }
            };
            newton_failed = false;
            let err = self.error_estimate(sys, h, first || reject)?;
            let fac = safety.min(cfac / (newt + 2 * nit) as f64);
            let mut quot = facr.max(facl.min(err.powf(0.25) / fac));
            let mut hnew = h / quot;
            let c = &mut self.core;
            if err < 1.0 {
                c.stats.n_accepted += 1;
                let ctl = &mut self.ctl;
                if c.stats.n_accepted > 1 {
                    // Gustafsson's predictive controller
                    let facgus = (ctl.h_acc / h) * (err * err / ctl.err_acc).powf(0.25) / safety;
                    quot = quot.max(facr.max(facl.min(facgus)));
                    hnew = h / quot;
                }
                ctl.h_acc = h;
                ctl.err_acc = err.max(1e-2);
                let t_new = if last { t_end } else { c.t + h };
                self.accept(h, t_new)?;
                let ctl = &mut self.ctl;
                ctl.jac_fresh = false;
                ctl.n_singular = 0;
                ctl.jac_stale = ctl.theta > thet;
                hnew = hnew.min(hmax);
                if reject {
                    hnew = hnew.min(h);
                }
                let qt = hnew / h;
                self.core.h = if last {
                    // the proposal survives into the next call: a step shortened to hit
                    // t_end must not shrink it
                    hnew.max(h_planned)
                } else if !ctl.jac_stale && (quot1..=quot2).contains(&qt) {
                    // keep h, and with it the factorisations
                    h
                } else {
                    hnew
                };
                return Ok(());
            }
            reject = true;
            if first {
                h *= 0.1;
            } else {
                c.stats.n_rejected += 1;
                h = hnew;
            }
            self.ctl.jac_stale |= !self.ctl.jac_fresh;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::dense::collocation_poly;
    use super::*;

    #[test]
    fn test_transformation_matrices_are_inverse() {
        let (t, ti) = (T, TI);
        for i in 0..3 {
            for j in 0..3 {
                let p: f64 = (0..3).map(|k| t[i][k] * ti[k][j]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((p - want).abs() < 1e-14, "(T T⁻¹)[{i}][{j}] = {p}");
            }
        }
    }

    #[test]
    fn test_transform_diagonalises_inverse_of_a() {
        // Radau IIA(5) matrix A; T⁻¹ A⁻¹ T must be diag(γ, [[α, −β], [β, α]])
        let s6 = 6f64.sqrt();
        let a = [
            [
                (88.0 - 7.0 * s6) / 360.0,
                (296.0 - 169.0 * s6) / 1800.0,
                (-2.0 + 3.0 * s6) / 225.0,
            ],
            [
                (296.0 + 169.0 * s6) / 1800.0,
                (88.0 + 7.0 * s6) / 360.0,
                (-2.0 - 3.0 * s6) / 225.0,
            ],
            [(16.0 - s6) / 36.0, (16.0 + s6) / 36.0, 1.0 / 9.0],
        ];
        let (t, ti) = (T, TI);
        let mul = |x: &[[f64; 3]; 3], y: &[[f64; 3]; 3]| {
            let mut r = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    r[i][j] = (0..3).map(|k| x[i][k] * y[k][j]).sum();
                }
            }
            r
        };
        // T⁻¹ A T is the inverse of the block form: compare (T⁻¹ A T)·block = I
        let tat = mul(&mul(&ti, &a), &t);
        let block = [[GAMMA, 0.0, 0.0], [0.0, ALPHA, -BETA], [0.0, BETA, ALPHA]];
        let p = mul(&tat, &block);
        for i in 0..3 {
            for j in 0..3 {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((p[i][j] - want).abs() < 1e-12, "[{i}][{j}] = {}", p[i][j]);
            }
        }
    }

    #[test]
    fn test_collocation_polynomial_end_and_nodes() {
        // increments of y(t) = t³ on [0, 1] from y(0) = 0: Z_k = c_k³
        let (z1, z2, z3) = (C1.powi(3), C2.powi(3), 1.0);
        let c1 = (z2 - z3) / C2M1;
        let ak = (z1 - z2) / C1MC2;
        let acont3 = (ak - z1 / C1) / C2;
        let c2 = (ak - c1) / C1M1;
        let c = [z3, c1, c2, c2 - acont3];
        for th in [0.0, 0.3, C1, C2, 0.8, 1.0] {
            let p = collocation_poly(&c, th);
            assert!((p - th.powi(3)).abs() < 1e-14, "θ = {th}: {p}");
        }
    }

    #[test]
    fn test_lu_solves_real_and_complex_systems() {
        let mut stack = vec![MaybeUninit::uninit(); 64];
        let mut lu = Lu::<f64>::new(3);
        let a = [[0.0, 2.0, 1.0], [1.0, 1.0, 0.0], [3.0, 0.0, 1.0]];
        for i in 0..3 {
            for j in 0..3 {
                lu.a[(i, j)] = a[i][j];
            }
        }
        lu.factor(&mut stack);
        assert_eq!(bad_pivot_real(&lu), None);
        let x = [1.0, -2.0, 0.5];
        let mut b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| a[i][j] * x[j]).sum())
            .collect();
        lu.solve(&mut b, &mut stack);
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-14, "{b:?}");
        }
        let mut lc = Lu::<c64>::new(2);
        lc.a[(0, 0)] = c64::new(1.0, 1.0);
        lc.a[(0, 1)] = c64::new(2.0, 0.0);
        lc.a[(1, 0)] = c64::new(0.0, -1.0);
        lc.a[(1, 1)] = c64::new(3.0, 0.5);
        let (a00, a01, a10, a11) = (lc.a[(0, 0)], lc.a[(0, 1)], lc.a[(1, 0)], lc.a[(1, 1)]);
        lc.factor(&mut stack);
        let x = [c64::new(0.5, -1.0), c64::new(2.0, 0.25)];
        let mut b = vec![a00 * x[0] + a01 * x[1], a10 * x[0] + a11 * x[1]];
        lc.solve(&mut b, &mut stack);
        assert!((b[0] - x[0]).norm() < 1e-14 && (b[1] - x[1]).norm() < 1e-14);
        let mut sing = Lu::<f64>::new(2);
        sing.a[(0, 0)] = 1.0;
        sing.a[(0, 1)] = 2.0;
        sing.a[(1, 0)] = 2.0;
        sing.a[(1, 1)] = 4.0;
        sing.factor(&mut stack);
        assert_eq!(bad_pivot_real(&sing), Some(1));
    }
}
