//! Radau IIA(5): accuracy on stiff problems with known solutions, agreement with the
//! explicit pairs, events on its dense output, the difference-Jacobian fallback and the
//! errors of the implicit iteration.

use std::ops::ControlFlow;

use gaitfind_dynamics::ode::{
    DenseStep, Direction, EventSet, EventSpec, IntegrateError, Method, OdeSystem, Radau5,
    Radau5Config, RhsError, Solver, StepObserver, StepOptions, Stop, Tolerances,
};

/// y' = A y with A symmetric, eigenvalues −1 (vector (1, 1)) and −1e5 (vector (1, −1)); from
/// y(0) = (2, 0): y(t) = e^(−t)(1, 1) + e^(−1e5 t)(1, −1).
struct StiffLinear {
    exact_jacobian: bool,
}

const FAST: f64 = 1e5;

impl OdeSystem for StiffLinear {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        let (d, o) = (-(1.0 + FAST) / 2.0, (FAST - 1.0) / 2.0);
        dydt[0] = d * y[0] + o * y[1];
        dydt[1] = o * y[0] + d * y[1];
        Ok(())
    }
    fn jacobian_to(&mut self, _t: f64, _y: &[f64], jac: &mut [f64]) -> Result<bool, RhsError> {
        if !self.exact_jacobian {
            return Ok(false);
        }
        let (d, o) = (-(1.0 + FAST) / 2.0, (FAST - 1.0) / 2.0);
        jac.copy_from_slice(&[d, o, o, d]);
        Ok(true)
    }
}

fn stiff_exact(t: f64) -> [f64; 2] {
    let (s, f) = ((-t).exp(), (-FAST * t).exp());
    [s + f, s - f]
}

/// Van der Pol in Hairer and Wanner's scaling, y₁' = y₂, y₂' = ((1 − y₁²) y₂ − y₁)/ε (time
/// scaled by μ = ε^(−1/2) relative to the textbook form), with its analytic Jacobian.
struct VanDerPol {
    eps: f64,
}

impl OdeSystem for VanDerPol {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        dydt[0] = y[1];
        dydt[1] = ((1.0 - y[0] * y[0]) * y[1] - y[0]) / self.eps;
        Ok(())
    }
    fn jacobian_to(&mut self, _t: f64, y: &[f64], jac: &mut [f64]) -> Result<bool, RhsError> {
        jac[0] = 0.0;
        jac[1] = 1.0;
        jac[2] = (-2.0 * y[0] * y[1] - 1.0) / self.eps;
        jac[3] = (1.0 - y[0] * y[0]) / self.eps;
        Ok(true)
    }
}

fn solve(method: Method, tol: f64, sys: &mut impl OdeSystem, y0: &[f64], t_end: f64) -> Solver {
    let mut s = Solver::new(method, y0.len(), Tolerances::scalar(tol, tol)).expect("valid");
    s.reset(0.0, y0).expect("valid");
    let stop = s.integrate(sys, &mut (), t_end, &mut ()).expect("succeeds");
    assert_eq!(stop, Stop::Reached { t: t_end });
    s
}

#[test]
fn stiff_linear_system_matches_exact_solution_in_few_steps() {
    for (tol, bound) in [(1e-4, 1e-4), (1e-7, 1e-7), (1e-10, 1e-10)] {
        let mut sys = StiffLinear {
            exact_jacobian: true,
        };
        let s = solve(Method::Radau5, tol, &mut sys, &[2.0, 0.0], 3.0);
        let (_, y) = s.state();
        let ex = stiff_exact(3.0);
        let err = (y[0] - ex[0]).abs().max((y[1] - ex[1]).abs());
        let st = s.stats();
        eprintln!("stiff linear, tol {tol:e}: error {err:.2e}, {st:?}");
        assert!(err < bound, "tol {tol:e}: error {err:e}");
        // DOPRI5 would need about 3·1e5/3.3 ≈ 1e5 steps for stability alone
        assert!(st.n_accepted < 400, "{st:?}");
        assert!(st.n_jacobian >= 1 && st.n_lu >= st.n_jacobian, "{st:?}");
        assert!(
            st.n_lu < st.n_steps,
            "LU reused between steps of equal size: {st:?}"
        );
    }
}

#[test]
fn dense_output_of_stiff_linear_system_is_accurate() {
    struct MaxErr(f64);
    impl StepObserver for MaxErr {
        fn on_step(&mut self, d: &DenseStep<'_>) -> ControlFlow<()> {
            assert_eq!(d.order(), 3);
            for k in 1..8 {
                let t = d.t_start() + (d.t_end() - d.t_start()) * k as f64 / 8.0;
                // skip the initial layer, where the fast mode is still alive
                if t > 1e-3 {
                    let y = d.eval(t).expect("inside");
                    let ex = stiff_exact(t);
                    self.0 = self.0.max((y[0] - ex[0]).abs().max((y[1] - ex[1]).abs()));
                }
            }
            ControlFlow::Continue(())
        }
    }
    let mut s = Solver::new(Method::Radau5, 2, Tolerances::scalar(1e-8, 1e-8)).expect("valid");
    s.reset(0.0, &[2.0, 0.0]).expect("valid");
    let mut obs = MaxErr(0.0);
    let mut sys = StiffLinear {
        exact_jacobian: true,
    };
    s.integrate(&mut sys, &mut (), 3.0, &mut obs)
        .expect("succeeds");
    eprintln!("stiff linear dense output: max error {:.2e}", obs.0);
    assert!(obs.0 < 1e-6, "dense output error {:e}", obs.0);
}

#[test]
fn difference_jacobian_gives_the_same_solution() {
    let run = |exact_jacobian| {
        let mut sys = StiffLinear { exact_jacobian };
        let s = solve(Method::Radau5, 1e-8, &mut sys, &[2.0, 0.0], 3.0);
        (s.state().1.to_vec(), s.stats())
    };
    let (ya, sa) = run(true);
    let (yd, sd) = run(false);
    eprintln!("exact Jacobian {sa:?}\ndifferences    {sd:?}");
    assert!((ya[0] - yd[0]).abs() < 1e-9 && (ya[1] - yd[1]).abs() < 1e-9);
    // each difference Jacobian costs dim = 2 extra calls
    assert!(
        sd.n_rhs >= sa.n_rhs + 2 * sd.n_jacobian - 4,
        "{sa:?} vs {sd:?}"
    );
}

#[test]
fn van_der_pol_mu_1000_matches_tight_dop853() {
    // ε = 1e-6 (μ = 1e3) from (2, −0.66) over [0, 2], Hairer and Wanner's test problem: the
    // slow branch, a fast jump near t ≈ 0.8 and the next slow branch. The reference is DOP853
    // at 1e-13 (its steps are bounded by stability, about 1e6 of them, so its error is far
    // below its tolerance). Radau5 at 1e-8 agrees with it to about 3e-9.
    let y0 = [2.0, -0.66];
    let t_end = 2.0;
    let mut reference = Solver::with_options(
        Method::Dop853,
        2,
        StepOptions {
            max_steps: 5_000_000,
            ..StepOptions::new(1e-13, 1e-13)
        },
    )
    .expect("valid");
    reference.reset(0.0, &y0).expect("valid");
    reference
        .integrate(&mut VanDerPol { eps: 1e-6 }, &mut (), t_end, &mut ())
        .expect("succeeds");
    let yr = reference.state().1.to_vec();
    let s = solve(
        Method::Radau5,
        1e-8,
        &mut VanDerPol { eps: 1e-6 },
        &y0,
        t_end,
    );
    let (_, y) = s.state();
    let st = s.stats();
    eprintln!(
        "Van der Pol eps = 1e-6 at t = 2: Radau5 {y:?} {st:?}\n  DOP853 {yr:?} {:?}",
        reference.stats()
    );
    for i in 0..2 {
        assert!((y[i] - yr[i]).abs() < 1e-7, "{y:?} vs {yr:?}");
    }
    assert!(
        st.n_rhs + st.n_jacobian < reference.stats().n_rhs / 100,
        "{st:?}"
    );
}

/// A non-stiff oscillator with cubic damping, y'' = −y − 0.1 y'³.
struct Oscillator;

impl OdeSystem for Oscillator {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        dydt[0] = y[1];
        dydt[1] = -y[0] - 0.1 * y[1] * y[1] * y[1];
        Ok(())
    }
}

/// Falling zeros of y₀ (stopping at the 3rd) and rising zeros of y₁ (counted only).
struct Zeros;

impl EventSet for Zeros {
    fn len(&self) -> usize {
        2
    }
    fn spec(&self, i: usize) -> EventSpec {
        if i == 0 {
            EventSpec {
                direction: Direction::Falling,
                occurrence: 3,
            }
        } else {
            EventSpec {
                direction: Direction::Rising,
                occurrence: 2,
            }
        }
    }
    fn eval(&mut self, _t: f64, y: &[f64], g: &mut [f64]) {
        g[0] = y[0];
        g[1] = y[1] - 0.3;
    }
}

#[test]
fn events_on_radau_dense_output_agree_with_dopri5() {
    let mut times = Vec::new();
    for method in [Method::Dopri5, Method::Radau5] {
        let mut s = Solver::new(method, 2, Tolerances::scalar(1e-12, 1e-12)).expect("valid");
        s.reset(0.0, &[1.0, 0.0]).expect("valid");
        let mut ev = Zeros;
        let mut found = Vec::new();
        // every stop, then continue past it: both events, and the restart after each
        for _ in 0..3 {
            match s
                .integrate(&mut Oscillator, &mut ev, 40.0, &mut ())
                .expect("ok")
            {
                Stop::Event { index, t } => found.push((index, t, s.state().1.to_vec())),
                other => panic!("{method:?}: {other:?}"),
            }
        }
        eprintln!("{method:?}: {found:?} {:?}", s.stats());
        times.push(found);
    }
    for ((ia, ta, ya), (ib, tb, yb)) in times[0].iter().zip(&times[1]) {
        assert_eq!(ia, ib);
        assert!((ta - tb).abs() < 1e-9, "event {ia}: {ta} vs {tb}");
        assert!((ya[0] - yb[0]).abs() < 1e-9 && (ya[1] - yb[1]).abs() < 1e-9);
    }
}

/// A system whose Jacobian is NaN: every iteration matrix is singular.
struct NanJacobian;

impl OdeSystem for NanJacobian {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        dydt[0] = -y[0];
        Ok(())
    }
    fn jacobian_to(&mut self, _t: f64, _y: &[f64], jac: &mut [f64]) -> Result<bool, RhsError> {
        jac[0] = f64::NAN;
        Ok(true)
    }
}

#[test]
fn singular_iteration_matrix_is_an_error_with_the_time() {
    let mut s = Radau5::new(1, StepOptions::new(1e-6, 1e-6)).expect("valid");
    s.reset(0.5, &[1.0]).expect("valid");
    let e = s
        .integrate(&mut NanJacobian, &mut (), 1.0, &mut ())
        .expect_err("singular");
    assert!(
        matches!(e, IntegrateError::SingularIterationMatrix { t, .. } if t == 0.5),
        "{e:?}"
    );
    assert!(e
        .to_string()
        .starts_with("singular iteration matrix at t = 0.5"));
}

/// y' = −√(1 − t): the right-hand side is NaN beyond t = 1.
struct EndsAtOne;

impl OdeSystem for EndsAtOne {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, t: f64, _y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        dydt[0] = -(1.0 - t).sqrt();
        Ok(())
    }
}

#[test]
fn newton_failing_before_a_singularity_is_an_error_not_a_panic() {
    let mut s = Radau5::new(1, StepOptions::new(1e-6, 1e-6)).expect("valid");
    s.reset(0.0, &[0.0]).expect("valid");
    let e = s
        .integrate(&mut EndsAtOne, &mut (), 2.0, &mut ())
        .expect_err("cannot pass t = 1");
    match e {
        IntegrateError::NewtonFailure { t, .. } | IntegrateError::StepSizeUnderflow { t, .. } => {
            assert!(t > 0.99 && t <= 1.0, "{e:?}")
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn reset_makes_runs_identical() {
    let mut s = Solver::new(Method::Radau5, 2, Tolerances::scalar(1e-7, 1e-7)).expect("valid");
    let go = |s: &mut Solver| {
        s.reset(0.0, &[2.0, 0.0]).expect("valid");
        s.integrate(&mut VanDerPol { eps: 1e-4 }, &mut (), 2.0, &mut ())
            .expect("ok");
        (s.state().1.to_vec(), s.stats())
    };
    let a = go(&mut s);
    let b = go(&mut s);
    assert_eq!(a, b);
}

#[test]
fn configuration_sets_the_jacobian_reuse() {
    // van der Pol at μ = 1000 over its first slow branch: with the default configuration
    // (new() and with_config of the default agree step for step), a Jacobian serves several
    // steps; with `jacobian_rate` 0 every step whose Newton iteration contracted at all
    // takes a fresh one, and the solution stays the same to the tolerance.
    let run = |config: Radau5Config| {
        let mut s =
            Radau5::with_config(2, StepOptions::new(1e-6, 1e-6), config).expect("valid config");
        s.reset(0.0, &[2.0, -0.66]).expect("valid");
        let stop = s
            .integrate(&mut VanDerPol { eps: 1e-3 }, &mut (), 0.5, &mut ())
            .expect("succeeds");
        assert_eq!(stop, Stop::Reached { t: 0.5 });
        (s.state().1.to_vec(), s.stats())
    };
    let default = run(Radau5Config::default());
    let mut s = Radau5::new(2, StepOptions::new(1e-6, 1e-6)).expect("valid");
    s.reset(0.0, &[2.0, -0.66]).expect("valid");
    s.integrate(&mut VanDerPol { eps: 1e-3 }, &mut (), 0.5, &mut ())
        .expect("succeeds");
    assert_eq!((s.state().1.to_vec(), s.stats()), default);
    let eager = run(Radau5Config {
        jacobian_rate: 0.0,
        ..Radau5Config::default()
    });
    assert!(
        eager.1.n_jacobian > default.1.n_jacobian,
        "{} vs {} Jacobians",
        eager.1.n_jacobian,
        default.1.n_jacobian
    );
    assert!(
        (eager.0[0] - default.0[0]).abs() < 1e-4,
        "{eager:?} vs {default:?}"
    );
}
