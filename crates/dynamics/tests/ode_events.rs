//! Event location on the dense output: analytic crossing times, occurrence counting,
//! direction filtering, dips inside one step, events at the start, restarts and observers.

use std::f64::consts::{FRAC_PI_2, PI};
use std::ops::ControlFlow;

use gaitfind_dynamics::ode::{
    DenseStep, Direction, Dop853, DormandPrince45, EventSet, EventSpec, Method, OdeSystem,
    RhsError, Solver, StepObserver, StepOptions, Stop, Tolerances,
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

/// y' = 2t − 1, y(0) = 0: y = t² − t, integrated exactly by both pairs.
struct Parabola;

impl OdeSystem for Parabola {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, t: f64, _y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        dydt[0] = 2.0 * t - 1.0;
        Ok(())
    }
}

/// y' = 2(t − v), y(0) = v²: y = (t − v)², integrated exactly by both pairs.
struct Dip(f64);

impl OdeSystem for Dip {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, t: f64, _y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        dydt[0] = 2.0 * (t - self.0);
        Ok(())
    }
}

/// g_i = y[component_i] − level_i, declared as component levels (so the tracker isolates
/// their roots on the interpolant) unless `sampled`, which hides that and makes the tracker
/// treat them as general functions.
struct Levels {
    specs: Vec<(usize, f64, EventSpec)>,
    sampled: bool,
}

impl Levels {
    fn one(component: usize, level: f64, direction: Direction, occurrence: usize) -> Self {
        Self {
            specs: vec![(
                component,
                level,
                EventSpec {
                    direction,
                    occurrence,
                },
            )],
            sampled: false,
        }
    }

    fn sampled(mut self, sampled: bool) -> Self {
        self.sampled = sampled;
        self
    }
}

impl EventSet for Levels {
    fn len(&self) -> usize {
        self.specs.len()
    }
    fn spec(&self, i: usize) -> EventSpec {
        self.specs[i].2
    }
    fn eval(&mut self, _t: f64, y: &[f64], g: &mut [f64]) {
        for (gi, (c, level, _)) in g.iter_mut().zip(&self.specs) {
            *gi = y[*c] - level;
        }
    }
    fn component_level(&self, i: usize) -> Option<(usize, f64)> {
        let (c, level, _) = self.specs[i];
        (!self.sampled).then_some((c, level))
    }
}

/// g = t − t_star.
struct TimeEvent(f64);

impl EventSet for TimeEvent {
    fn len(&self) -> usize {
        1
    }
    fn spec(&self, _i: usize) -> EventSpec {
        EventSpec {
            direction: Direction::Rising,
            occurrence: 1,
        }
    }
    fn eval(&mut self, t: f64, _y: &[f64], g: &mut [f64]) {
        g[0] = t - self.0;
    }
}

fn oscillator(method: Method, tol: f64) -> Solver {
    let mut s = Solver::new(method, 2, Tolerances::scalar(tol, tol)).expect("valid");
    s.reset(0.0, &[1.0, 0.0]).expect("valid");
    s
}

fn event_time(stop: Stop) -> (usize, f64) {
    match stop {
        Stop::Event { index, t } => (index, t),
        other => panic!("expected an event, got {other:?}"),
    }
}

#[test]
fn oscillator_crossings_match_analytic_times() {
    // cos t: falls through 0 at pi/2 + 2k pi, rises at 3pi/2 + 2k pi
    let cases = [
        (Direction::Falling, 1, FRAC_PI_2),
        (Direction::Rising, 1, 3.0 * FRAC_PI_2),
        (Direction::Either, 3, 5.0 * FRAC_PI_2),
        (Direction::Falling, 2, 5.0 * FRAC_PI_2),
        (Direction::Rising, 3, 3.0 * FRAC_PI_2 + 4.0 * PI),
    ];
    for (method, tol, t_tol) in [
        (Method::Dop853, 1e-14, 1e-12),
        (Method::Dopri5, 1e-13, 1e-11),
    ] {
        for ((direction, occurrence, exact), sampled) in
            cases.into_iter().flat_map(|c| [(c, false), (c, true)])
        {
            let mut s = oscillator(method, tol);
            let mut ev = Levels::one(0, 0.0, direction, occurrence).sampled(sampled);
            let stop = s
                .integrate(&mut Oscillator, &mut ev, 100.0, &mut ())
                .expect("integration succeeds");
            let (index, t) = event_time(stop);
            assert_eq!(index, 0);
            assert!(
                (t - exact).abs() <= t_tol,
                "{method:?} {direction:?} #{occurrence} (sampled: {sampled}): t = {t}, exact {exact}, |dt| must be <= {t_tol:e}"
            );
            let (ts, y) = s.state();
            assert_eq!(ts, t, "state rewound to the event time");
            assert!(y[0].abs() <= 10.0 * t_tol, "g(t_event) = {} ~ 0", y[0]);
            assert!((y[1] + exact.sin()).abs() <= 10.0 * t_tol);
        }
    }
}

#[test]
fn earliest_event_over_all_functions_wins() {
    for sampled in [false, true] {
        earliest_event_wins(sampled);
    }
}

fn earliest_event_wins(sampled: bool) {
    // g0 = cos t rising (3pi/2), g1 = -sin t rising (pi), g2 = cos t - 0.5 falling (pi/3)
    let mut ev = Levels {
        specs: vec![
            (0, 0.0, spec(Direction::Rising, 1)),
            (1, 0.0, spec(Direction::Rising, 1)),
            (0, 0.5, spec(Direction::Falling, 1)),
        ],
        sampled,
    };
    let mut s = oscillator(Method::Dop853, 1e-13);
    let (index, t) = event_time(
        s.integrate(&mut Oscillator, &mut ev, 10.0, &mut ())
            .expect("ok"),
    );
    assert_eq!(index, 2, "pi/3 comes first");
    assert!(
        (t - PI / 3.0).abs() <= 1e-11,
        "t = {t}, |dt| must be <= 1e-11"
    );
    let (index, t) = event_time(
        s.integrate(&mut Oscillator, &mut ev, 10.0, &mut ())
            .expect("ok"),
    );
    assert_eq!(index, 1, "then pi");
    assert!((t - PI).abs() <= 1e-11, "t = {t}, |dt| must be <= 1e-11");
}

fn spec(direction: Direction, occurrence: usize) -> EventSpec {
    EventSpec {
        direction,
        occurrence,
    }
}

#[test]
fn event_zero_at_start_does_not_fire_at_start() {
    // g = -sin t is exactly 0 at t0 = 0; the first crossing is at pi
    for (method, sampled) in [
        (Method::Dopri5, false),
        (Method::Dopri5, true),
        (Method::Dop853, false),
        (Method::Dop853, true),
    ] {
        let mut s = oscillator(method, 1e-12);
        let mut ev = Levels::one(1, 0.0, Direction::Either, 1).sampled(sampled);
        let (_, t) = event_time(
            s.integrate(&mut Oscillator, &mut ev, 10.0, &mut ())
                .expect("ok"),
        );
        assert!(
            (t - PI).abs() <= 1e-9,
            "{method:?}: t = {t}, must be pi to 1e-9"
        );
    }
}

#[test]
fn restart_after_event_continues_without_retriggering() {
    for sampled in [false, true] {
        restart_continues(sampled);
    }
}

fn restart_continues(sampled: bool) {
    let mut s = DormandPrince45::new(2, StepOptions::new(1e-12, 1e-12)).expect("valid");
    s.reset(0.0, &[1.0, 0.0]).expect("valid");
    let mut ev = Levels::one(0, 0.0, Direction::Either, 1).sampled(sampled);
    for k in 0..6 {
        let before = s.stats();
        let (_, t) = event_time(
            s.integrate(&mut Oscillator, &mut ev, 100.0, &mut ())
                .expect("ok"),
        );
        let exact = FRAC_PI_2 + k as f64 * PI;
        assert!(
            (t - exact).abs() <= 1e-10,
            "crossing {k}: t = {t}, exact {exact}, tol 1e-10"
        );
        let after = s.stats();
        let steps = after.n_steps - before.n_steps;
        // the first call pays k1 + HINIT; every restart pays one fresh k1 (FSAL is stale)
        let fixed = if k == 0 { 2 } else { 1 };
        assert_eq!(
            after.n_rhs - before.n_rhs,
            fixed + 6 * steps,
            "call {k}: {after:?}"
        );
        assert!(
            s.dense().t_end() > t,
            "dense() still covers the whole step containing the event"
        );
        let mut y = [0.0; 2];
        s.dense()
            .eval_to(s.dense().t_end(), &mut y)
            .expect("whole step is available");
    }
}

/// A single step [0, 2] of the parabola y = t² − t; g = y + 0.2 dips below zero on
/// (0.2764, 0.7236) while g(0) = 0.2 and g(2) = 2.2 have the same sign.
fn parabola_one_step(
    method: Method,
    direction: Direction,
    occurrence: usize,
    sampled: bool,
) -> (Stop, usize) {
    let opts = StepOptions {
        initial_step: Some(2.0),
        ..method.default_options(1e-6, 1e-6)
    };
    let mut s = Solver::with_options(method, 1, opts).expect("valid");
    s.reset(0.0, &[0.0]).expect("valid");
    let mut ev = Levels::one(0, -0.2, direction, occurrence).sampled(sampled);
    let stop = s
        .integrate(&mut Parabola, &mut ev, 2.0, &mut ())
        .expect("ok");
    (stop, s.stats().n_accepted)
}

#[test]
fn two_crossings_inside_one_step_are_detected() {
    let down = (1.0 - 0.2f64.sqrt()) / 2.0;
    let up = (1.0 + 0.2f64.sqrt()) / 2.0;
    for (method, sampled) in [
        (Method::Dopri5, false),
        (Method::Dopri5, true),
        (Method::Dop853, false),
        (Method::Dop853, true),
    ] {
        for (direction, occurrence, exact) in [
            (Direction::Falling, 1, down),
            (Direction::Rising, 1, up),
            (Direction::Either, 1, down),
            (Direction::Either, 2, up),
        ] {
            let (stop, accepted) = parabola_one_step(method, direction, occurrence, sampled);
            assert_eq!(
                accepted, 1,
                "{method:?}: the whole dip lies inside one step"
            );
            let (_, t) = event_time(stop);
            assert!(
                (t - exact).abs() <= 1e-13,
                "{method:?} {direction:?} #{occurrence}: t = {t}, exact {exact}, tol 1e-13"
            );
        }
        let (stop, _) = parabola_one_step(method, Direction::Either, 3, sampled);
        assert_eq!(stop, Stop::Reached { t: 2.0 }, "only two crossings exist");
    }
}

#[test]
fn two_crossings_between_two_samples_of_one_step_are_found() {
    // One step [0, 2] of y = (t − 0.6)²; g = y − δ² dips below zero on (0.6 − δ, 0.6 + δ),
    // inside (0.5, 1), between two of the samples a general event function gets, and for
    // the smallest δ narrower than a thousandth of the step. As a component level, the
    // Bernstein bound does not exclude a root, and bisection isolates both crossings.
    for method in [Method::Dopri5, Method::Dop853] {
        for delta in [0.05, 1e-2, 1e-3] {
            for (direction, occurrence, exact) in [
                (Direction::Falling, 1, Some(0.6 - delta)),
                (Direction::Either, 1, Some(0.6 - delta)),
                (Direction::Rising, 1, Some(0.6 + delta)),
                (Direction::Either, 2, Some(0.6 + delta)),
                (Direction::Either, 3, None),
            ] {
                let opts = StepOptions {
                    initial_step: Some(2.0),
                    ..method.default_options(1e-6, 1e-6)
                };
                let mut s = Solver::with_options(method, 1, opts).expect("valid");
                s.reset(0.0, &[0.36]).expect("valid");
                let mut ev = Levels::one(0, delta * delta, direction, occurrence);
                let stop = s
                    .integrate(&mut Dip(0.6), &mut ev, 2.0, &mut ())
                    .expect("ok");
                assert_eq!(s.stats().n_accepted, 1, "{method:?}: one step");
                let what = format!("{method:?} δ = {delta} {direction:?} #{occurrence}");
                // root finding to 1e-13 s, or rounding of the interpolant (~1e-15) over
                // the slope 2δ of g at the root, whichever is larger
                let tol = 1e-13f64.max(1e-15 / delta);
                match exact {
                    Some(exact) => {
                        let (_, t) = event_time(stop);
                        assert!(
                            (t - exact).abs() <= tol,
                            "{what}: t = {t}, exact {exact}, tol {tol:e}"
                        );
                    }
                    None => assert_eq!(stop, Stop::Reached { t: 2.0 }, "{what}: two crossings"),
                }
            }
        }
    }
}

#[test]
fn tangency_inside_one_step_is_not_a_crossing() {
    // g = (t − 0.6)² touches zero at 0.6 without changing sign: bisection runs to its
    // depth limit around the touching point and reports nothing.
    for method in [Method::Dopri5, Method::Dop853] {
        let opts = StepOptions {
            initial_step: Some(2.0),
            ..method.default_options(1e-6, 1e-6)
        };
        let mut s = Solver::with_options(method, 1, opts).expect("valid");
        s.reset(0.0, &[0.36]).expect("valid");
        let mut ev = Levels::one(0, 0.0, Direction::Either, 1);
        let stop = s
            .integrate(&mut Dip(0.6), &mut ev, 2.0, &mut ())
            .expect("ok");
        assert_eq!(stop, Stop::Reached { t: 2.0 }, "{method:?}");
    }
}

#[test]
fn zero_at_a_sample_point_is_located_there_and_not_repeated() {
    // one step [0, 2] sampled at 0.5, 1, 1.5, 2: g = t - 0.5 is exactly zero at a sample
    let opts = StepOptions {
        initial_step: Some(2.0),
        ..StepOptions::new(1e-6, 1e-6)
    };
    let mut s = DormandPrince45::new(1, opts).expect("valid");
    s.reset(0.0, &[0.0]).expect("valid");
    let mut ev = TimeEvent(0.5);
    let stop = s
        .integrate(&mut Parabola, &mut ev, 2.0, &mut ())
        .expect("ok");
    assert_eq!(stop, Stop::Event { index: 0, t: 0.5 });
    let stop = s
        .integrate(&mut Parabola, &mut ev, 2.0, &mut ())
        .expect("ok");
    assert_eq!(
        stop,
        Stop::Reached { t: 2.0 },
        "g = 0 at the restart does not fire again"
    );
}

#[test]
fn occurrence_zero_never_stops() {
    let mut s = oscillator(Method::Dopri5, 1e-8);
    let mut ev = Levels::one(0, 0.0, Direction::Either, 0);
    let stop = s
        .integrate(&mut Oscillator, &mut ev, 20.0, &mut ())
        .expect("ok");
    assert_eq!(stop, Stop::Reached { t: 20.0 });
}

/// Records every view and optionally breaks after `break_after` steps.
struct Recorder {
    spans: Vec<(f64, f64)>,
    break_after: Option<usize>,
}

impl StepObserver for Recorder {
    fn on_step(&mut self, d: &DenseStep<'_>) -> ControlFlow<()> {
        self.spans.push((d.t_start(), d.t_end()));
        let mut y = [0.0; 2];
        d.eval_to(d.t_end(), &mut y)
            .expect("end of the view is inside");
        let beyond = d.t_end() + 1e-3 * (d.t_end() - d.t_start());
        assert!(
            d.eval_to(beyond, &mut y).is_err(),
            "a view refuses times after its end"
        );
        if self.break_after == Some(self.spans.len()) {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}

#[test]
fn observer_sees_contiguous_steps_truncated_at_the_event() {
    let mut s = Dop853::new(2, StepOptions::new(1e-10, 1e-10)).expect("valid");
    s.reset(0.0, &[1.0, 0.0]).expect("valid");
    let mut obs = Recorder {
        spans: Vec::new(),
        break_after: None,
    };
    let mut ev = Levels::one(0, 0.0, Direction::Rising, 1);
    let (_, te) = event_time(
        s.integrate(&mut Oscillator, &mut ev, 10.0, &mut obs)
            .expect("ok"),
    );
    assert_eq!(
        obs.spans.len(),
        s.stats().n_accepted,
        "one call per accepted step"
    );
    assert_eq!(obs.spans[0].0, 0.0);
    for w in obs.spans.windows(2) {
        assert_eq!(w[0].1, w[1].0, "views are contiguous");
    }
    let last = obs.spans.last().expect("at least one step");
    assert_eq!(last.1, te, "last view ends at the event");
    let full = s.dense();
    assert_eq!(full.t_start(), last.0);
    assert!(full.t_end() > te, "dense() covers the full step");
    let mut y = [0.0; 2];
    full.eval_to(0.5 * (te + full.t_end()), &mut y)
        .expect("the full step is available after the event");
}

#[test]
fn observer_break_stops_after_that_step() {
    let mut s = oscillator(Method::Dopri5, 1e-8);
    let mut obs = Recorder {
        spans: Vec::new(),
        break_after: Some(3),
    };
    let stop = s
        .integrate(&mut Oscillator, &mut (), 10.0, &mut obs)
        .expect("ok");
    let (t, _) = s.state();
    assert_eq!(stop, Stop::Observer { t });
    assert_eq!(t, obs.spans[2].1);
    assert_eq!(s.stats().n_accepted, 3);
    // continuing reaches the end
    let stop = s
        .integrate(&mut Oscillator, &mut (), 10.0, &mut ())
        .expect("ok");
    assert_eq!(stop, Stop::Reached { t: 10.0 });
}
