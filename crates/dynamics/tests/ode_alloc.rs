//! Zero heap allocation per step: a counting global allocator (in this test binary only)
//! watches `integrate()` of a reset solver with events and an observer.
//!
//! The counter is thread-local, so allocations made by the test harness on other threads
//! cannot leak into the count.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ops::ControlFlow;

use gaitfind_dynamics::ode::{
    DenseStep, Direction, EventSet, EventSpec, Method, OdeSystem, RhsError, Solver, StepObserver,
    Stop, Tolerances,
};

struct Counting;

thread_local! {
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

fn bump() {
    // try_with: the slot may already be gone while a thread is being torn down
    let _ = COUNT.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every method forwards to `System` unchanged; the counter is a thread-local `Cell`
// with const initialisation, whose access never allocates.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    COUNT.with(Cell::get)
}

/// Planar pendulum with a linear spring on a second coordinate (4 states).
struct Pendulum;

impl OdeSystem for Pendulum {
    fn dim(&self) -> usize {
        4
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        dydt[0] = y[2];
        dydt[1] = y[3];
        dydt[2] = -9.81 * y[0].sin() + 0.1 * (y[1] - y[0]);
        dydt[3] = -4.0 * y[1] - 0.1 * (y[1] - y[0]);
        Ok(())
    }
}

/// Angle crossings and a rate crossing, stopping at the 3rd rate zero.
struct Events;

impl EventSet for Events {
    fn len(&self) -> usize {
        2
    }
    fn spec(&self, i: usize) -> EventSpec {
        match i {
            0 => EventSpec {
                direction: Direction::Either,
                occurrence: 0,
            },
            _ => EventSpec {
                direction: Direction::Falling,
                occurrence: 3,
            },
        }
    }
    fn eval(&mut self, _t: f64, y: &[f64], g: &mut [f64]) {
        g[0] = y[0];
        g[1] = y[2];
    }
}

struct Energy(f64);

impl StepObserver for Energy {
    fn on_step(&mut self, d: &DenseStep<'_>) -> ControlFlow<()> {
        let t = 0.5 * (d.t_start() + d.t_end());
        self.0 += d.eval_component(t, 2).powi(2);
        ControlFlow::Continue(())
    }
}

fn run(s: &mut Solver) -> Stop {
    s.reset(0.0, &[1.0, 0.2, 0.0, 0.0]).expect("valid");
    let mut obs = Energy(0.0);
    let stop = s
        .integrate(&mut Pendulum, &mut Events, 50.0, &mut obs)
        .expect("integration succeeds");
    // continue past the event too: the restart path must not allocate either
    s.integrate(&mut Pendulum, &mut Events, 50.0, &mut obs)
        .expect("integration succeeds");
    stop
}

#[test]
fn integrate_with_events_does_not_allocate() {
    // Radau5 here differences the Jacobian (Pendulum has none of its own)
    for method in [Method::Dopri5, Method::Dop853, Method::Radau5] {
        let mut s = Solver::new(method, 4, Tolerances::scalar(1e-10, 1e-10)).expect("valid");
        let first = run(&mut s); // warm-up sizes the event buffers
        let before = allocations();
        let again = run(&mut s);
        let n = allocations() - before;
        assert!(matches!(first, Stop::Event { index: 1, .. }), "{first:?}");
        assert_eq!(first, again, "reset makes runs identical");
        assert!(
            s.stats().n_accepted > 20,
            "a non-trivial run: {:?}",
            s.stats()
        );
        assert_eq!(n, 0, "{method:?}: {n} heap allocations during integrate()");
    }
}

#[test]
fn counter_sees_allocations() {
    let before = allocations();
    let v = std::hint::black_box(vec![1.0f64; 16]);
    assert!(allocations() > before, "the counting allocator is active");
    drop(v);
}

/// Integrates `sys` from `y0` over `[0, t_end]` twice (the first run sizes the buffers) and
/// returns the heap allocations of the second, after checking that it was a run of more
/// than 20 steps that reached `t_end`.
fn second_run_allocations(
    s: &mut Solver,
    sys: &mut impl OdeSystem,
    y0: &[f64],
    t_end: f64,
) -> usize {
    let mut go = |s: &mut Solver| {
        s.reset(0.0, y0).expect("valid");
        s.integrate(sys, &mut (), t_end, &mut ())
            .expect("integration succeeds")
    };
    go(s);
    let before = allocations();
    let stop = go(s);
    let n = allocations() - before;
    assert!(
        matches!(stop, Stop::Reached { .. }) && s.stats().n_accepted > 20,
        "{stop:?} {:?}",
        s.stats()
    );
    n
}

#[test]
fn multibody_integration_does_not_allocate() {
    // The generated equations of motion of a model file (five links) in the step loop.
    use std::sync::Arc;
    let src = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/five_link.toml"
    ))
    .expect("model file");
    let m = gaitfind_dynamics::Model::from_toml_str(&src).expect("valid model");
    let mut sys =
        gaitfind_dynamics::MultibodySystem::new(Arc::new(gaitfind_dynamics::Eom::new(&m)));
    let y0 = [0.0, 0.0, 0.0, 0.0, 0.0, 9.0, 3.0, -3.0, -9.0, -6.0];
    // Radau5 with the exact dual-number Jacobian of the model
    for method in [Method::Dopri5, Method::Radau5] {
        let mut s = Solver::new(method, 10, Tolerances::scalar(1e-10, 1e-10)).expect("valid");
        let n = second_run_allocations(&mut s, &mut sys, &y0, 1.0);
        assert_eq!(
            n, 0,
            "{method:?}: {n} heap allocations while integrating the five-link model"
        );
    }
}

/// The two-link model's equations of motion.
fn two_link() -> gaitfind_dynamics::MultibodySystem {
    let src = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/two_link.toml"
    ))
    .expect("model file");
    let m = gaitfind_dynamics::Model::from_toml_str(&src).expect("valid model");
    gaitfind_dynamics::MultibodySystem::new(std::sync::Arc::new(gaitfind_dynamics::Eom::new(&m)))
}

#[test]
fn paired_integration_does_not_allocate() {
    // Two trajectories of the two-link model side by side (`DormandPrince45x2`), each
    // stopping at its third falling zero of the first rate.
    use gaitfind_dynamics::ode::{DormandPrince45x2, StepOptions};
    let mut sys = two_link();
    let mut pair = DormandPrince45x2::new(4, StepOptions::new(1e-10, 1e-10)).expect("valid");
    let (mut e0, mut e1) = (Events, Events);
    let mut go = |pair: &mut DormandPrince45x2| {
        pair.reset(0, 0.0, &[0.0, 0.0, 4.0, 9.0]).expect("valid");
        pair.reset(1, 0.0, &[0.0, 0.0, -3.0, 12.0]).expect("valid");
        pair.integrate(&mut sys, [&mut e0, &mut e1], 20.0)
            .expect("paired right-hand side succeeds")
    };
    let warm = go(&mut pair); // sizes the event buffers
    let before = allocations();
    let stops = go(&mut pair);
    assert_eq!(warm, stops, "reset makes runs identical");
    let n = allocations() - before;
    assert!(
        stops.iter().all(Result::is_ok) && pair.stats(0).n_accepted > 20,
        "{stops:?} {:?}",
        pair.stats(0)
    );
    assert_eq!(n, 0, "{n} heap allocations during the paired integration");
}

/// A test that four trajectories of the two-link model side by side on `$four`, each
/// stopping at its third falling zero of the first rate, allocate nothing.
macro_rules! four_lanes_do_not_allocate {
    ($name:ident, $four:ident) => {
        #[test]
        fn $name() {
            use gaitfind_dynamics::ode::{$four, StepOptions};
            let mut sys = two_link();
            let mut four = $four::new(4, StepOptions::new(1e-10, 1e-10)).expect("valid");
            let mut ev = [Events, Events, Events, Events];
            let starts = [[4.0, 9.0], [-3.0, 12.0], [1.0, -5.0], [6.0, 2.0]];
            let mut go = |four: &mut $four| {
                for (j, [a, b]) in starts.iter().enumerate() {
                    four.reset(j, 0.0, &[0.0, 0.0, *a, *b]).expect("valid");
                }
                let [e0, e1, e2, e3] = &mut ev;
                four.integrate(&mut sys, [e0, e1, e2, e3], 20.0)
                    .expect("four-lane right-hand side succeeds")
            };
            let warm = go(&mut four); // sizes the event buffers
            let before = allocations();
            let stops = go(&mut four);
            assert_eq!(warm, stops, "reset makes runs identical");
            let n = allocations() - before;
            assert!(
                stops.iter().all(Result::is_ok) && four.stats(0).n_accepted > 20,
                "{stops:?} {:?}",
                four.stats(0)
            );
            assert_eq!(
                n, 0,
                "{n} heap allocations during the four-lane integration"
            );
        }
    };
}

four_lanes_do_not_allocate!(four_lane_integration_does_not_allocate, DormandPrince853x4);
four_lanes_do_not_allocate!(
    four_lane_dopri5_integration_does_not_allocate,
    DormandPrince45x4
);
four_lanes_do_not_allocate!(
    four_lane_integration_on_f64x4a_does_not_allocate,
    DormandPrince853x4A
);
four_lanes_do_not_allocate!(
    four_lane_dopri5_integration_on_f64x4a_does_not_allocate,
    DormandPrince45x4A
);

#[test]
fn variational_integration_does_not_allocate() {
    // The five-link model with 5 and with 13 sensitivity columns (one group of 5 tangents,
    // and two groups of 7 with a padded tangent), and the single-tangent reference.
    use gaitfind_dynamics::{Eom, Model, VariationalSystem};
    use std::sync::Arc;
    let src = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/five_link.toml"
    ))
    .expect("model file");
    let eom = Arc::new(Eom::new(&Model::from_toml_str(&src).expect("valid model")));
    let x0 = [0.0, 0.0, 0.0, 0.0, 0.0, 9.0, 3.0, -3.0, -9.0, -6.0];
    for (cols, single) in [(5, false), (13, false), (5, true)] {
        let mut sys = if single {
            VariationalSystem::new_single_tangent(eom.clone(), cols)
        } else {
            VariationalSystem::new(eom.clone(), cols)
        };
        let dim = sys.dim();
        let mut y0 = vec![0.0; dim];
        y0[..10].copy_from_slice(&x0);
        for c in 0..cols {
            y0[10 * (c + 1) + c % 10] = 1.0;
        }
        let mut s =
            Solver::new(Method::Dopri5, dim, Tolerances::scalar(1e-10, 1e-10)).expect("valid");
        let n = second_run_allocations(&mut s, &mut sys, &y0, 0.3);
        assert_eq!(
            n, 0,
            "{cols} columns (single {single}): {n} heap allocations in the variational integration"
        );
    }
}
