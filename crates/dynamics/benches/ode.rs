//! Integrator throughput on the problems of the ODE tests: a 4-state double pendulum (the
//! size of the two-link models, and the comparison case against odeint) and the Arenstorf
//! orbit. Throughput is reported in right-hand-side calls, so the numbers read as
//! "RHS calls per second including all integrator overhead".

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use gaitfind_dynamics::ode::{
    Direction, EventSet, EventSpec, Method, OdeSystem, RhsError, Solver, Tolerances,
};

/// Double pendulum of two unit point masses on unit massless rods, state (θ1, θ2, ω1, ω2).
struct DoublePendulum;

impl OdeSystem for DoublePendulum {
    #[inline]
    fn dim(&self) -> usize {
        4
    }

    #[inline]
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        const G: f64 = 9.81;
        let (t1, t2, w1, w2) = (y[0], y[1], y[2], y[3]);
        let d = t1 - t2;
        let (sd, cd) = d.sin_cos();
        let den = 2.0 - cd * cd;
        dydt[0] = w1;
        dydt[1] = w2;
        dydt[2] = (-G * (2.0 * t1.sin() - t2.sin() * cd) - sd * (w2 * w2 + w1 * w1 * cd)) / den;
        dydt[3] = (2.0 * sd * (w1 * w1 + G * t1.cos()) + sd * cd * w2 * w2) / den;
        Ok(())
    }
}

const MU: f64 = 0.012277471;
#[allow(clippy::excessive_precision)] // all digits of docs/physics.md §7
const ARENSTORF_T: f64 = 17.065_216_560_157_962_558_891_720_624_9;
#[allow(clippy::excessive_precision)] // all digits of docs/physics.md §7
const ARENSTORF_Y0: [f64; 4] = [0.994, 0.0, 0.0, -2.001_585_106_379_082_522_405_378_622_24];

struct Arenstorf;

impl OdeSystem for Arenstorf {
    #[inline]
    fn dim(&self) -> usize {
        4
    }

    #[inline]
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        let mu1 = 1.0 - MU;
        let r1 = (y[0] + MU).powi(2) + y[1] * y[1];
        let r2 = (y[0] - mu1).powi(2) + y[1] * y[1];
        let d1 = r1 * r1.sqrt();
        let d2 = r2 * r2.sqrt();
        dydt[0] = y[2];
        dydt[1] = y[3];
        dydt[2] = y[0] + 2.0 * y[3] - mu1 * (y[0] + MU) / d1 - MU * (y[0] - mu1) / d2;
        dydt[3] = y[1] - 2.0 * y[2] - mu1 * y[1] / d1 - MU * y[1] / d2;
        Ok(())
    }
}

/// Zero crossings of both angles, counted but never stopping: the cost of event sampling.
struct AngleCrossings;

impl EventSet for AngleCrossings {
    fn len(&self) -> usize {
        2
    }
    fn spec(&self, _i: usize) -> EventSpec {
        EventSpec {
            direction: Direction::Either,
            occurrence: 0,
        }
    }
    #[inline]
    fn eval(&mut self, _t: f64, y: &[f64], g: &mut [f64]) {
        g[0] = y[0];
        g[1] = y[1];
    }
}

const PENDULUM_Y0: [f64; 4] = [1.0, 0.5, 0.0, 0.0];

fn solver(method: Method, tol: f64) -> Solver {
    Solver::new(method, 4, Tolerances::scalar(tol, tol)).expect("valid tolerances")
}

fn bench_double_pendulum(c: &mut Criterion) {
    let mut group = c.benchmark_group("double_pendulum_10s");
    for (method, tol) in [
        (Method::Dopri5, 1e-6),
        (Method::Dopri5, 1e-10),
        (Method::Dop853, 1e-10),
    ] {
        let mut s = solver(method, tol);
        s.reset(0.0, &PENDULUM_Y0).expect("valid");
        s.integrate(&mut DoublePendulum, &mut (), 10.0, &mut ())
            .expect("integrates");
        group.throughput(Throughput::Elements(s.stats().n_rhs as u64));
        let id = BenchmarkId::new(format!("{method:?}"), format!("{tol:e}"));
        group.bench_function(id, |b| {
            b.iter(|| {
                s.reset(0.0, black_box(&PENDULUM_Y0)).expect("valid");
                let stop = s
                    .integrate(&mut DoublePendulum, &mut (), black_box(10.0), &mut ())
                    .expect("integrates");
                black_box((stop, s.state().1[0]))
            })
        });
    }
    group.finish();
}

fn bench_double_pendulum_events(c: &mut Criterion) {
    let mut group = c.benchmark_group("double_pendulum_10s_events");
    for (method, tol) in [(Method::Dopri5, 1e-10), (Method::Dop853, 1e-10)] {
        let mut s = solver(method, tol);
        s.reset(0.0, &PENDULUM_Y0).expect("valid");
        s.integrate(&mut DoublePendulum, &mut AngleCrossings, 10.0, &mut ())
            .expect("integrates");
        group.throughput(Throughput::Elements(s.stats().n_rhs as u64));
        let id = BenchmarkId::new(format!("{method:?}"), format!("{tol:e}"));
        group.bench_function(id, |b| {
            b.iter(|| {
                s.reset(0.0, black_box(&PENDULUM_Y0)).expect("valid");
                let stop = s
                    .integrate(&mut DoublePendulum, &mut AngleCrossings, 10.0, &mut ())
                    .expect("integrates");
                black_box((stop, s.state().1[0]))
            })
        });
    }
    group.finish();
}

fn bench_arenstorf(c: &mut Criterion) {
    let mut group = c.benchmark_group("arenstorf_period");
    for (method, tol) in [
        (Method::Dopri5, 1e-7),
        (Method::Dopri5, 1e-10),
        (Method::Dop853, 1e-12),
    ] {
        let mut s = solver(method, tol);
        s.reset(0.0, &ARENSTORF_Y0).expect("valid");
        s.integrate(&mut Arenstorf, &mut (), ARENSTORF_T, &mut ())
            .expect("integrates");
        group.throughput(Throughput::Elements(s.stats().n_rhs as u64));
        let id = BenchmarkId::new(format!("{method:?}"), format!("{tol:e}"));
        group.bench_function(id, |b| {
            b.iter(|| {
                s.reset(0.0, black_box(&ARENSTORF_Y0)).expect("valid");
                let stop = s
                    .integrate(&mut Arenstorf, &mut (), ARENSTORF_T, &mut ())
                    .expect("integrates");
                black_box((stop, s.state().1[0]))
            })
        });
    }
    group.finish();
}

criterion_group!(
    benches,
    bench_double_pendulum,
    bench_double_pendulum_events,
    bench_arenstorf
);
criterion_main!(benches);
