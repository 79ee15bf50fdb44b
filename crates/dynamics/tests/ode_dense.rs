//! Dense output accuracy on problems with known solutions.
//!
//! Source for the orders: Hairer–Nørsett–Wanner, *Solving ODEs I*, sec. II.6: the
//! continuous extension of DOPRI5 (Shampine 1986) has order 4, that of DOP853 order 7, so the
//! interpolation error inside one step shrinks like h^5 and h^8 respectively.

use std::ops::ControlFlow;

use gaitfind_dynamics::ode::{
    DenseStep, Dop853, DormandPrince45, Method, OdeSystem, RhsError, Solver, StepObserver,
    StepOptions, Tolerances,
};

/// y'' = -y with y(0) = (1, 0): y = (cos t, -sin t).
struct Oscillator;

impl OdeSystem for Oscillator {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        dydt[0] = y[1];
        dydt[1] = -y[0];
        Ok(())
    }
}

/// y' = y with y(0) = 1: y = e^t.
struct Growth;

impl OdeSystem for Growth {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        dydt[0] = y[0];
        Ok(())
    }
}

/// Worst interpolation error of the oscillator at 7 interior points of every step.
struct MidStepError {
    worst: f64,
    steps: usize,
}

impl StepObserver for MidStepError {
    fn on_step(&mut self, d: &DenseStep<'_>) -> ControlFlow<()> {
        let mut y = [0.0; 2];
        for j in 1..8 {
            let t = d.t_start() + (d.t_end() - d.t_start()) * j as f64 / 8.0;
            d.eval_to(t, &mut y).expect("interior point");
            let e = (y[0] - t.cos()).abs().max((y[1] + t.sin()).abs());
            self.worst = self.worst.max(e);
            assert_eq!(
                d.eval_component(t, 1),
                y[1],
                "component and full eval agree"
            );
        }
        self.steps += 1;
        ControlFlow::Continue(())
    }
}

fn mid_step_error(method: Method, tol: f64) -> (f64, f64, usize) {
    let mut s = Solver::new(method, 2, Tolerances::scalar(tol, tol)).expect("valid");
    s.reset(0.0, &[1.0, 0.0]).expect("valid");
    let mut obs = MidStepError {
        worst: 0.0,
        steps: 0,
    };
    s.integrate(&mut Oscillator, &mut (), 10.0, &mut obs)
        .expect("integration succeeds");
    let (t, y) = s.state();
    let end_err = (y[0] - t.cos()).abs().max((y[1] + t.sin()).abs());
    (obs.worst, end_err, obs.steps)
}

#[test]
fn dense_mid_step_error_is_of_global_error_size() {
    for (method, tol, bound) in [
        (Method::Dopri5, 1e-8, 1e-6),
        (Method::Dopri5, 1e-11, 1e-9),
        (Method::Dop853, 1e-8, 1e-6),
        (Method::Dop853, 1e-12, 1e-10),
    ] {
        let (mid, end, steps) = mid_step_error(method, tol);
        assert!(steps > 5, "{method:?}: several steps expected, got {steps}");
        assert!(
            mid < bound,
            "{method:?} tol {tol:e}: worst mid-step error {mid:.2e} must be < {bound:e} (end error {end:.2e})"
        );
    }
}

/// Error at θ = 1/2 of a single step of size h of y' = y, and the error at the step end.
fn single_step_errors<F>(mut step_once: F, h: f64) -> (f64, f64)
where
    F: FnMut(f64) -> (f64, f64, f64),
{
    let (y_mid, y_end, t_end) = step_once(h);
    assert_eq!(t_end, h, "one step of exactly h");
    ((y_mid - (0.5 * h).exp()).abs(), (y_end - h.exp()).abs())
}

fn dopri5_once(h: f64) -> (f64, f64, f64) {
    let opts = StepOptions {
        initial_step: Some(h),
        ..StepOptions::new(1.0, 1.0)
    };
    let mut s = DormandPrince45::new(1, opts).expect("valid");
    s.reset(0.0, &[1.0]).expect("valid");
    s.step(&mut Growth, h).expect("step succeeds");
    assert_eq!(s.stats().n_accepted, 1);
    let d = s.dense();
    assert_eq!(d.t_start(), 0.0);
    assert_eq!(d.t_end(), h);
    assert_eq!(
        d.eval_component(0.0, 0),
        1.0,
        "dense starts at the old state"
    );
    let (t, y) = s.state();
    assert!((d.eval_component(h, 0) - y[0]).abs() <= 4.0 * f64::EPSILON * y[0]);
    (d.eval_component(0.5 * h, 0), y[0], t)
}

fn dop853_once(h: f64) -> (f64, f64, f64) {
    let opts = StepOptions {
        initial_step: Some(h),
        ..StepOptions::new(1.0, 1.0)
    };
    let mut s = Dop853::new(1, opts).expect("valid");
    s.reset(0.0, &[1.0]).expect("valid");
    s.step(&mut Growth, h).expect("step succeeds");
    assert_eq!(s.stats().n_accepted, 1);
    assert_eq!(
        s.stats().n_rhs,
        1 + 11 + 1 + 3,
        "k1, 11 stages, FSAL, 3 dense"
    );
    let d = s.dense();
    let (t, y) = s.state();
    assert!((d.eval_component(h, 0) - y[0]).abs() <= 4.0 * f64::EPSILON * y[0]);
    (d.eval_component(0.5 * h, 0), y[0], t)
}

#[test]
fn dopri5_dense_output_has_order_4() {
    let (e1, _) = single_step_errors(dopri5_once, 0.1);
    let (e2, _) = single_step_errors(dopri5_once, 0.05);
    let (e3, _) = single_step_errors(dopri5_once, 0.025);
    // local interpolation error ~ C h^5: halving h divides it by ~32
    for (a, b) in [(e1, e2), (e2, e3)] {
        let ratio = a / b;
        assert!(
            (24.0..44.0).contains(&ratio),
            "mid-step error ratio {ratio:.1} (errors {a:.2e}, {b:.2e}) should be about 2^5 = 32"
        );
    }
}

#[test]
fn dop853_dense_output_has_order_7() {
    let (e1, _) = single_step_errors(dop853_once, 1.0);
    let (e2, _) = single_step_errors(dop853_once, 0.5);
    let (e3, _) = single_step_errors(dop853_once, 0.25);
    // local interpolation error ~ C h^8: halving h divides it by ~256
    for (a, b) in [(e1, e2), (e2, e3)] {
        let ratio = a / b;
        assert!(
            (180.0..360.0).contains(&ratio),
            "mid-step error ratio {ratio:.1} (errors {a:.2e}, {b:.2e}) should be about 2^8 = 256"
        );
    }
}

#[test]
fn dense_view_before_any_step_is_the_initial_state() {
    let mut s = Dop853::new(2, StepOptions::new(1e-8, 1e-8)).expect("valid");
    s.reset(3.0, &[1.5, -2.0]).expect("valid");
    let d = s.dense();
    assert_eq!((d.t_start(), d.t_end()), (3.0, 3.0));
    assert_eq!(d.eval(3.0).expect("at t0"), vec![1.5, -2.0]);
    assert!(d.eval(3.1).is_err());
}
