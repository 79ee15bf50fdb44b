//! Failure modes: every bad input or breakdown is an `Err`, never a panic.

use gaitfind_dynamics::ode::{
    AbsTol, Dop853, DopriConfig, DormandPrince45, DormandPrince45x2, IntegrateError,
    InterpolationError, Method, OdeSystem, Radau5, Radau5Config, RhsError, Solver, StepOptions,
    Stop, Tolerances,
};

/// y' = y², y(0) = 1: y = 1/(1 − t) blows up at t = 1.
struct BlowUp;

impl OdeSystem for BlowUp {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        dydt[0] = y[0] * y[0];
        Ok(())
    }
}

/// Oscillator whose right-hand side fails (or returns NaN) from `t_fail` on.
struct Failing {
    t_fail: f64,
    nan: bool,
}

impl OdeSystem for Failing {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        if t >= self.t_fail {
            if self.nan {
                dydt[0] = f64::NAN;
                dydt[1] = 0.0;
                return Ok(());
            }
            return Err(RhsError::SingularMassMatrix { pivot: 1 });
        }
        dydt[0] = y[1];
        dydt[1] = -y[0];
        Ok(())
    }
}

fn ok_failing() -> Failing {
    Failing {
        t_fail: f64::INFINITY,
        nan: false,
    }
}

#[test]
fn blow_up_ends_in_underflow_or_non_finite_state() {
    for method in [Method::Dopri5, Method::Dop853] {
        let mut s = Solver::new(method, 1, Tolerances::scalar(1e-8, 1e-8)).expect("valid");
        s.reset(0.0, &[1.0]).expect("valid");
        let err = s
            .integrate(&mut BlowUp, &mut (), 2.0, &mut ())
            .expect_err("cannot pass the singularity");
        match err {
            IntegrateError::StepSizeUnderflow { t, h } => {
                assert!((t - 1.0).abs() < 1e-6, "{method:?}: t = {t} near 1");
                assert!(h > 0.0 && h < 1e-10, "{method:?}: h = {h}");
            }
            IntegrateError::NonFiniteState { t } => {
                assert!((t - 1.0).abs() < 1e-6, "{method:?}: t = {t} near 1");
            }
            other => panic!("{method:?}: unexpected {other:?}"),
        }
        let (t, y) = s.state();
        // the numerical blow-up time differs from 1 by the global error
        assert!((t - 1.0).abs() < 1e-6, "{method:?}: stopped at t = {t}");
        assert!(
            y[0].is_finite() && y[0] > 1e6,
            "last good state y = {}",
            y[0]
        );
    }
}

#[test]
fn max_steps_is_enforced() {
    let opts = StepOptions {
        max_steps: 10,
        max_step: Some(1e-3),
        ..StepOptions::new(1e-8, 1e-8)
    };
    let mut s = DormandPrince45::new(2, opts).expect("valid");
    s.reset(0.0, &[1.0, 0.0]).expect("valid");
    let err = s
        .integrate(&mut ok_failing(), &mut (), 10.0, &mut ())
        .expect_err("10 steps cannot reach t = 10");
    let (t, _) = s.state();
    assert_eq!(err, IntegrateError::MaxSteps { t, max_steps: 10 });
    assert_eq!(s.stats().n_steps, 10);
    assert!(t > 0.0 && t <= 10.0 * 1e-3 + 1e-15);
}

#[test]
fn rhs_error_is_wrapped_with_its_time() {
    for method in [Method::Dopri5, Method::Dop853] {
        let mut s = Solver::new(method, 2, Tolerances::scalar(1e-8, 1e-8)).expect("valid");
        s.reset(0.0, &[1.0, 0.0]).expect("valid");
        let mut sys = Failing {
            t_fail: 0.5,
            nan: false,
        };
        let err = s
            .integrate(&mut sys, &mut (), 2.0, &mut ())
            .expect_err("rhs fails");
        match err {
            IntegrateError::Rhs { t, source } => {
                assert!(
                    (0.5..1.0).contains(&t),
                    "{method:?}: failing stage time {t}"
                );
                assert_eq!(source, RhsError::SingularMassMatrix { pivot: 1 });
            }
            other => panic!("{method:?}: unexpected {other:?}"),
        }
        assert!(s.state().0 < 0.5, "state stays at the last accepted step");
    }
}

#[test]
fn non_finite_rhs_at_start_is_reported() {
    let mut s = Dop853::new(2, StepOptions::new(1e-8, 1e-8)).expect("valid");
    s.reset(0.0, &[1.0, 0.0]).expect("valid");
    let mut sys = Failing {
        t_fail: 0.0,
        nan: true,
    };
    assert_eq!(
        s.integrate(&mut sys, &mut (), 1.0, &mut ()),
        Err(IntegrateError::Rhs {
            t: 0.0,
            source: RhsError::NonFinite
        })
    );
}

#[test]
fn nan_from_rhs_mid_run_shrinks_the_step_until_underflow() {
    let mut s = DormandPrince45::new(2, StepOptions::new(1e-8, 1e-8)).expect("valid");
    s.reset(0.0, &[1.0, 0.0]).expect("valid");
    let mut sys = Failing {
        t_fail: 0.5,
        nan: true,
    };
    match s.integrate(&mut sys, &mut (), 2.0, &mut ()) {
        Err(IntegrateError::StepSizeUnderflow { t, .. }) => {
            assert!((t - 0.5).abs() < 1e-12, "stuck just before t = 0.5, at {t}");
        }
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn bad_initial_state_and_times_are_rejected() {
    let mut s = DormandPrince45::new(2, StepOptions::new(1e-8, 1e-8)).expect("valid");
    assert_eq!(
        s.reset(0.0, &[1.0, f64::NAN]),
        Err(IntegrateError::NonFiniteState { t: 0.0 })
    );
    assert_eq!(
        s.reset(0.0, &[1.0]),
        Err(IntegrateError::DimensionMismatch {
            expected: 2,
            found: 1
        })
    );
    assert!(matches!(
        s.reset(f64::NAN, &[1.0, 0.0]),
        Err(IntegrateError::InvalidTime { .. })
    ));
    s.reset(1.0, &[1.0, 0.0]).expect("valid");
    assert_eq!(
        s.integrate(&mut ok_failing(), &mut (), 0.5, &mut ()),
        Err(IntegrateError::InvalidTime { t: 0.5 }),
        "integration runs forward only"
    );
    assert!(matches!(
        s.step(&mut ok_failing(), f64::INFINITY),
        Err(IntegrateError::InvalidTime { .. })
    ));
    assert!(matches!(
        s.integrate(&mut ok_failing(), &mut (), f64::NAN, &mut ()),
        Err(IntegrateError::InvalidTime { .. })
    ));
    assert_eq!(
        s.integrate(&mut BlowUp, &mut (), 2.0, &mut ()),
        Err(IntegrateError::DimensionMismatch {
            expected: 2,
            found: 1
        })
    );
    // t_end == t: nothing to do, no evaluations
    assert_eq!(
        s.integrate(&mut ok_failing(), &mut (), 1.0, &mut ()),
        Ok(Stop::Reached { t: 1.0 })
    );
    assert_eq!(s.stats().n_rhs, 0);
}

#[test]
fn bad_tolerances_are_rejected() {
    for tol in [
        Tolerances::scalar(0.0, 1e-8),
        Tolerances::scalar(f64::NAN, 1e-8),
        Tolerances::scalar(1e-8, -1e-8),
        Tolerances::scalar(1e-8, f64::INFINITY),
        Tolerances::per_component(1e-8, vec![1e-8]),
        Tolerances::per_component(1e-8, vec![1e-8, f64::NAN]),
    ] {
        assert!(
            matches!(
                Solver::new(Method::Dopri5, 2, tol.clone()),
                Err(IntegrateError::InvalidTolerance { .. })
            ),
            "{tol:?}"
        );
        let mut s = Dop853::new(2, StepOptions::new(1e-8, 1e-9)).expect("valid");
        assert!(s.set_tolerances(tol).is_err());
        assert_eq!(
            s.options().tol.abs_tol,
            AbsTol::Scalar(1e-9),
            "old tolerances kept"
        );
    }
    let mut s = Dop853::new(2, StepOptions::new(1e-8, 1e-9)).expect("valid");
    s.set_tolerances(Tolerances::per_component(1e-6, vec![1e-6, 1e-3]))
        .expect("valid per-component tolerances");
    assert_eq!(s.options().tol.rel_tol, 1e-6);
    assert!(matches!(
        DormandPrince45::new(
            2,
            StepOptions {
                initial_step: Some(f64::NAN),
                ..StepOptions::new(1e-8, 1e-8)
            }
        ),
        Err(IntegrateError::InvalidTolerance { .. })
    ));
}

#[test]
fn dense_output_outside_the_step_is_an_error() {
    let mut s = DormandPrince45::new(2, StepOptions::new(1e-8, 1e-8)).expect("valid");
    s.reset(0.0, &[1.0, 0.0]).expect("valid");
    s.step(&mut ok_failing(), 1.0).expect("one step");
    let d = s.dense();
    let mut y = [0.0; 2];
    assert!(matches!(
        d.eval_to(d.t_end() + 0.1, &mut y),
        Err(InterpolationError::TimeOutsideStep { .. })
    ));
    assert!(matches!(
        d.eval_to(-0.1, &mut y),
        Err(InterpolationError::TimeOutsideStep { .. })
    ));
    assert_eq!(
        d.eval_to(d.t_end(), &mut [0.0; 3]),
        Err(InterpolationError::DimensionMismatch {
            expected: 2,
            found: 3
        })
    );
}

#[test]
fn per_component_tolerances_are_used() {
    // a loose absolute tolerance on one component lets the steps grow
    let run = |abs: Vec<f64>| {
        let opts = StepOptions {
            tol: Tolerances::per_component(1e-12, abs),
            ..StepOptions::new(1.0, 1.0)
        };
        let mut s = DormandPrince45::new(2, opts).expect("valid");
        s.reset(0.0, &[1.0, 0.0]).expect("valid");
        s.integrate(&mut ok_failing(), &mut (), 10.0, &mut ())
            .expect("ok");
        s.stats().n_steps
    };
    assert!(run(vec![1e-12, 1e-3]) < run(vec![1e-12, 1e-12]));
}

#[test]
fn invalid_method_configurations_are_rejected() {
    let opts = StepOptions::new(1e-8, 1e-8);
    let bad_beta = DopriConfig {
        beta: 0.3,
        ..DopriConfig::dopri5()
    };
    assert_eq!(
        DormandPrince45::with_config(2, opts.clone(), bad_beta).err(),
        Some(IntegrateError::InvalidTolerance {
            what: "beta must lie in [0, 0.2]"
        })
    );
    assert!(Dop853::with_config(2, opts.clone(), bad_beta).is_err());
    assert!(DormandPrince45x2::with_config(2, opts.clone(), bad_beta).is_err());
    let bad_newton = Radau5Config {
        max_newton_iterations: 0,
        ..Radau5Config::default()
    };
    assert_eq!(
        Radau5::with_config(2, opts, bad_newton).err(),
        Some(IntegrateError::InvalidTolerance {
            what: "max_newton_iterations must be >= 1"
        })
    );
}

#[test]
fn method_configuration_takes_effect() {
    // the default configuration is what new() uses, step for step
    let run = |mut s: DormandPrince45| {
        s.reset(0.0, &[1.0, 0.0]).expect("valid");
        s.integrate(&mut ok_failing(), &mut (), 10.0, &mut ())
            .expect("ok");
        (s.state().1.to_vec(), s.stats())
    };
    let opts = StepOptions::new(1e-8, 1e-8);
    let default = run(DormandPrince45::new(2, opts.clone()).expect("valid"));
    let same = DormandPrince45::with_config(2, opts.clone(), DopriConfig::dopri5());
    assert_eq!(run(same.expect("valid")), default);
    // a tighter bound on the step growth takes more steps
    let slow = DopriConfig {
        fac_max: 1.05,
        ..DopriConfig::dopri5()
    };
    let slow = run(DormandPrince45::with_config(2, opts, slow).expect("valid"));
    assert!(
        slow.1.n_accepted > default.1.n_accepted,
        "{} vs {}",
        slow.1.n_accepted,
        default.1.n_accepted
    );
}
