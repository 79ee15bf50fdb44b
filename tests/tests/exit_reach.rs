//! Points whose energy cannot carry the tree to a phase's exit fail at once with
//! `PointFailure::ExitUnreachable`: integrating each of them through the whole time limit
//! shows the exit's angle never reached.

use std::ops::ControlFlow;
use std::sync::Arc;

use gaitfind_acceptance::{half_map, model};
use gaitfind_dynamics::ode::{DenseStep, Method, Solver, StepObserver, Stop, Tolerances};
use gaitfind_dynamics::MultibodySystem;
use gaitfind_search::halfmap::PointFailure;
use gaitfind_search::{default_grid, HalfMap, Par};

/// The largest value of one coordinate over the accepted steps (at 16 points per step).
struct Highest {
    coord: usize,
    max: f64,
}

impl StepObserver for Highest {
    fn on_step(&mut self, dense: &DenseStep<'_>) -> ControlFlow<()> {
        let (a, b) = (dense.t_start(), dense.t_end());
        for i in 0..=16 {
            let t = a + (b - a) * f64::from(i) / 16.0;
            self.max = self.max.max(dense.eval_component(t, self.coord));
        }
        ControlFlow::Continue(())
    }
}

#[test]
fn a_swing_without_the_energy_to_reach_its_release_fails_at_once() {
    // The three-link brachiator's swing ends when the support arm rises to θ_rel = 20°.
    // On a 9³ grid of start rates, the points it calls unreachable are integrated alone
    // for the section's whole t_max (5 s) at the search's tolerance: the arm stays below
    // θ_rel (by more than 1e-3 rad, far beyond the sampling's error). The grid runs as a
    // scan does (four lanes), and each point alone gives the same outcome.
    let m = model("three_link");
    let map = half_map("three_link", &m, "ricochet");
    let theta_rel = m.parameters().get("theta_rel").unwrap();
    let support = m.body_index("support").unwrap();
    let coord = m.angle_coord(support);
    let eom = map.phase_eom(0).clone();
    let n = eom.n_coords();
    let mut grid = default_grid(&map, None).unwrap();
    for ax in &mut grid.axes {
        ax.points = 9;
    }
    let scan = grid.run(&map, Par::all(), &|_| {}).unwrap();
    let mut ws = map.workspace();
    let mut r = vec![0.0; 3];
    let (mut unreachable, mut others) = (0, 0);
    for p in &scan.points {
        let alone = map.eval(&p.x, &mut r, &mut ws).map(|c| (r.clone(), c.t));
        assert_eq!(alone, p.outcome, "{:?}", p.x);
        let Err(PointFailure::ExitUnreachable { phase }) = p.outcome else {
            others += 1;
            continue;
        };
        assert_eq!(phase, 0);
        unreachable += 1;
        let y0 = ws.start_state().to_vec();
        let mut sys = MultibodySystem::new(Arc::clone(&eom));
        let tol = Tolerances::scalar(map.tolerance(), map.tolerance());
        let mut solver = Solver::new(Method::Dop853, 2 * n, tol).unwrap();
        solver.reset(0.0, &y0).unwrap();
        let mut obs = Highest {
            coord,
            max: y0[coord],
        };
        let stop = solver
            .integrate(&mut sys, &mut (), map.t_max(), &mut obs)
            .unwrap();
        assert!(matches!(stop, Stop::Reached { .. }));
        assert!(
            obs.max < theta_rel - 1e-3,
            "{:?}: the support arm rose to {} (θ_rel {theta_rel})",
            p.x,
            obs.max
        );
    }
    assert!(
        unreachable >= 20 && others >= 500,
        "{unreachable} unreachable, {others} others"
    );
}
