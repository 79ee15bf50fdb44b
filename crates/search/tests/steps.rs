//! Walking gait A of the two-link brachiator (`models/two_link.toml`, search `k1`) with
//! [`Walk`]: the step-to-step map has gait A as its fixed point, so every step ends where
//! the half-map ends (mirrored on odd steps, angles modulo 2π), one half period later, one
//! handhold further on, and its impact dissipates nothing; a perturbed start does not.
//!
//! At integrator tolerance 1e-12 the four steps stay on the fixed point to 1e-8 (rad, rad/s,
//! m; the largest deviation is 1.6e-9 rad at step 3: gait A's digits and the integration
//! error, growing step by step) and the impacts lose below 1e-15 J.

use std::f64::consts::TAU;
use std::ops::ControlFlow;

mod common;

use gaitfind_dynamics::ode::DenseStep;
use gaitfind_dynamics::{Eom, Model, Root};
use gaitfind_search::{
    HalfMap, ModelHalfMap, Walk, WalkObserver, WalkOptions, WalkReport, WalkStop,
};

/// Gait A (unknowns w1, w2 in rad/s), as `search k1` finds it.
const GAIT_A: [f64; 2] = [1.5505189108054311, 11.73304389640534];
const TOL: f64 = 1e-12;

/// Search `name` of `models/two_link.toml`.
fn two_link(name: &str) -> ModelHalfMap {
    let (model, spec) = common::two_link_spec(name);
    ModelHalfMap::new(&model, name, &spec).expect("the search compiles")
}

fn k1() -> ModelHalfMap {
    two_link("k1").with_tolerance(TOL)
}

fn walk(map: &ModelHalfMap, x: &[f64], steps: usize) -> WalkReport {
    let opts = WalkOptions {
        tolerance: TOL,
        ..WalkOptions::default()
    };
    Walk::new(map)
        .expect("k1 has a steps table")
        .run(x, steps, &opts, &mut ())
        .expect("the walk runs")
}

/// `a - b` wrapped into (−π, π].
fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    if d > TAU / 2.0 {
        d - TAU
    } else {
        d
    }
}

#[test]
fn gait_a_is_a_fixed_point_of_the_step_map() {
    let map = k1();
    let mut ws = map.workspace();
    let half_period = map
        .run_observed(&GAIT_A, &mut ws, &mut ())
        .expect("the half-map at gait A")
        .t;
    let section = ws.end_state().to_vec();
    let r = walk(&map, &GAIT_A, 4);
    assert_eq!(r.stop, WalkStop::Completed);
    assert_eq!(r.steps.len(), 4);
    let mut spacing = None;
    for (k, s) in r.steps.iter().enumerate() {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        // Step 0 starts at the bottom of the swing (the half-map's start), the others at a
        // grab: a half period, then a whole one per step.
        let t = (2 * k + 1) as f64 * half_period;
        assert!(
            (s.t_impact - t).abs() < 1e-9,
            "step {k}: t {} vs {t}",
            s.t_impact
        );
        let y = &s.impact.state;
        for i in 0..2 {
            let d = angle_diff(y[i], sign * section[i]);
            assert!(d.abs() < 1e-8, "step {k}: angle {i} is {d:e} rad off");
            assert!(
                y[2 + i].abs() < 1e-8,
                "step {k}: rate {i} is {:e} rad/s",
                y[2 + i]
            );
        }
        // Collisionless: the grabbing hand arrives at rest and the impact takes nothing.
        assert!(
            s.impact.contact_speed < 1e-8,
            "step {k}: {:e} m/s",
            s.impact.contact_speed
        );
        assert!(
            s.impact.energy_loss.abs() < 1e-15,
            "step {k}: {:e} J",
            s.impact.energy_loss
        );
        // The hands take turns on the ceiling, one handhold further each step.
        let holder = ["swing", "support"][k % 2];
        let m = &s.impact.model;
        assert_eq!(m.bodies()[m.root_body()].name, holder);
        assert_eq!(s.contact, (holder.to_string(), "hand".to_string()));
        let Root::Pinned { at } = *m.root() else {
            panic!("step {k}: the new root is not pinned");
        };
        let d = *spacing.get_or_insert(at[0]);
        assert!(d > 0.5, "the first handhold is at {d} m");
        assert!(
            (at[0] - (k + 1) as f64 * d).abs() < 1e-8,
            "step {k}: x {}",
            at[0]
        );
        assert!(at[1].abs() < 1e-8, "step {k}: y {}", at[1]);
    }
}

#[test]
fn a_perturbed_start_loses_energy_at_every_impact() {
    let map = k1();
    let x = GAIT_A.map(|w| w * 1.001);
    let r = walk(&map, &x, 4);
    for s in &r.steps {
        assert!(
            s.impact.energy_loss > 1e-6,
            "step {}: {:e} J",
            s.step,
            s.impact.energy_loss
        );
        assert!(
            s.impact.contact_speed > 1e-3,
            "step {}: {:e} m/s",
            s.step,
            s.impact.contact_speed
        );
    }
}

/// Records what a walk shows its observer.
#[derive(Default)]
struct Record {
    stances: Vec<(usize, String)>,
    /// `(step, t_start, t_end)` of every integrator step.
    spans: Vec<(usize, f64, f64)>,
    /// Stop after this many integrator steps.
    limit: Option<usize>,
}

impl WalkObserver for Record {
    fn on_stance(&mut self, step: usize, model: &Model, _eom: &Eom) {
        let root = &model.bodies()[model.root_body()].name;
        self.stances.push((step, root.clone()));
    }
    fn on_step(&mut self, step: usize, _eom: &Eom, dense: &DenseStep<'_>) -> ControlFlow<()> {
        self.spans.push((step, dense.t_start(), dense.t_end()));
        if self.limit.is_some_and(|l| self.spans.len() >= l) {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}

#[test]
fn the_observer_sees_every_step_of_the_walk() {
    let map = k1();
    let walk = Walk::new(&map).expect("steps table");
    let mut rec = Record::default();
    let r = walk
        .run(&GAIT_A, 3, &WalkOptions::default(), &mut rec)
        .expect("the walk runs");
    let roots: Vec<(usize, &str)> = rec.stances.iter().map(|(k, n)| (*k, n.as_str())).collect();
    assert_eq!(roots, [(0, "support"), (1, "swing"), (2, "support")]);
    for s in &r.steps {
        let mine: Vec<_> = rec.spans.iter().filter(|p| p.0 == s.step).collect();
        assert_eq!(mine.len(), s.stats.n_accepted, "step {}", s.step);
        assert_eq!(mine.first().map(|p| p.1), Some(s.t_start));
        assert_eq!(mine.last().map(|p| p.2), Some(s.t_impact));
    }
    // An observer that stops the walk ends it early, without an error.
    let mut rec = Record {
        limit: Some(rec.spans.len() - 1),
        ..Record::default()
    };
    let r = walk
        .run(&GAIT_A, 3, &WalkOptions::default(), &mut rec)
        .expect("a stopped walk is not an error");
    assert_eq!(r.steps.len(), 2);
    assert!(
        matches!(r.stop, WalkStop::Observer { step: 2, .. }),
        "{:?}",
        r.stop
    );
}

#[test]
fn a_search_without_steps_is_refused() {
    let map = two_link("k2");
    let e = Walk::new(&map).expect_err("k2 has no steps table");
    assert_eq!(
        e.to_string(),
        "search `k2` has no [search.k2.steps] table (contacts and grab event)"
    );
}
