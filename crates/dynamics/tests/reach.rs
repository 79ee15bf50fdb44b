//! Where a pinned tree's energy lets it go (`Eom::angle_reach`, `Eom::point_range`): the
//! exact turning angle of a pendulum, and no motion of a chaotic tree with a spring and a
//! damper, on a slope, ever leaving its bounds.

use std::ops::ControlFlow;
use std::sync::Arc;

use gaitfind_dynamics::ode::{DenseStep, Method, Solver, StepObserver, Stop, Tolerances};
use gaitfind_dynamics::{Eom, Model, MultibodySystem, Root, REACH_MARGIN};

#[path = "support/slope_models.rs"]
mod slope_models;
use slope_models::{PENDULUM, TWO_LINK};

/// `TWO_LINK` (pinned off the origin, on its slope of 0.12) with a third link on the first
/// one's tip, a spring to the world, a spring and a damper between links, and a coupling.
fn three() -> String {
    format!(
        "{TWO_LINK}{}",
        r#"
[[body]]
name = "c"
parent = "a"
joint = "tip"
mass = 0.8
inertia = 0.03
com = [0.2, -0.05]
points = { end = 0.45 }
[[spring]]
bodies = ["a"]
stiffness = 0.5
rest = 0.2
[[spring]]
bodies = ["b", "c"]
stiffness = 1.5
[[damper]]
bodies = ["c", "b"]
coefficient = 0.01
[[coupling]]
bodies = ["a", "b"]
inertia = 0.01
"#
    )
}

#[test]
fn a_pendulum_reaches_its_turning_angle_and_no_further() {
    // From hanging (θ = γ) at rate w the pendulum turns at Δ, where the potential's rise
    // A (1 − cos Δ), A = m g c, equals the kinetic energy T = ½ I_p w², I_p = I + m c². The
    // bound is that arc, widened only by the margin: its rise is T + REACH_MARGIN (T + A)
    // to 1e-12 J.
    let (m_rod, c, i_cm, g) = (1.5, 0.3, 0.02, 9.81);
    let (ip, amp) = (i_cm + m_rod * c * c, m_rod * g * c);
    for gamma in [0.0, 0.3, -0.3] {
        let m = Model::from_toml_str_with(PENDULUM, &[("gamma".into(), gamma)]).unwrap();
        let eom = Eom::new(&m);
        let mut ws = eom.workspace();
        let mut out = [[0.0; 2]];
        for w in [0.5, 3.0, 6.0] {
            assert!(eom.angle_reach(&[gamma], &[w], &mut out, &mut ws));
            let ke = 0.5 * ip * w * w;
            let [lo, hi] = out[0];
            let rise = amp * (1.0 - (hi - gamma).cos());
            let want = ke + REACH_MARGIN * (ke + amp);
            assert!(
                (rise - want).abs() < 1e-12,
                "γ {gamma}, w {w}: rise {rise} vs {want}"
            );
            assert!(hi - gamma > (1.0 - ke / amp).acos(), "{hi}");
            assert!((gamma - lo - (hi - gamma)).abs() < 1e-12, "{lo} {hi}");
        }
        // Enough for a full turn: no bound. A start two turns on keeps its own arc.
        assert!(eom.angle_reach(&[gamma], &[12.0], &mut out, &mut ws));
        assert_eq!(out[0], [f64::NEG_INFINITY, f64::INFINITY]);
        let turns = 2.0 * std::f64::consts::TAU;
        assert!(eom.angle_reach(&[gamma + turns], &[3.0], &mut out, &mut ws));
        assert!(out[0][0] < gamma + turns && gamma + turns < out[0][1]);
        assert!(out[0][1] - out[0][0] < std::f64::consts::TAU);
    }
}

#[test]
fn only_pinned_trees_that_gain_no_energy_are_bounded() {
    let m = Model::from_toml_str(&three()).unwrap();
    let eom = Eom::new(&m);
    let mut ws = eom.workspace();
    let mut out = [[0.0; 2]; 3];
    assert!(eom.never_gains_energy());
    assert!(eom.angle_reach(&[0.1; 3], &[0.0; 3], &mut out, &mut ws));
    assert!(!eom.angle_reach(&[0.1, f64::NAN, 0.0], &[0.0; 3], &mut out, &mut ws));
    // A locked angle stays put; one that moves cannot be locked.
    let locked = eom.with_locked(&[2]);
    assert!(locked.angle_reach(&[0.1, 0.2, 0.3], &[1.0, 0.5, 0.0], &mut out, &mut ws));
    assert_eq!(out[2], [0.3, 0.3]);
    assert!(!locked.angle_reach(&[0.1, 0.2, 0.3], &[1.0, 0.5, 0.1], &mut out, &mut ws));
    // Falling, or an energy source: nothing to bound.
    let floating = Eom::new(&m.with_root(Root::Floating));
    assert!(!floating.never_gains_energy());
    assert!(floating.point_range(0, [0.0, 0.0], 1, &out).is_none());
    let pumped =
        Model::from_toml_str(&three().replace("coefficient = 0.01", "coefficient = -0.01"))
            .unwrap();
    assert!(!Eom::new(&pumped).never_gains_energy());
}

/// Checks every accepted step's end state against the bounds.
struct Inside<'a> {
    eom: &'a Eom,
    bounds: &'a [[f64; 2]],
    ranges: &'a [(usize, [f64; 2], usize, [f64; 2])],
    steps: usize,
    nearest: f64,
}

impl StepObserver for Inside<'_> {
    fn on_step(&mut self, dense: &DenseStep<'_>) -> ControlFlow<()> {
        let n = self.eom.n_coords();
        let y = dense.eval(dense.t_end()).unwrap();
        for (j, [lo, hi]) in self.bounds.iter().enumerate() {
            assert!(
                *lo <= y[j] && y[j] <= *hi,
                "angle {j} = {} outside [{lo}, {hi}]",
                y[j]
            );
            self.nearest = self.nearest.min(y[j] - lo).min(hi - y[j]);
        }
        for &(body, local, axis, [lo, hi]) in self.ranges {
            let local = [local[0], local[1]];
            let p = self.eom.point_pva(body, local, &y[..n], &y[n..], None)[0][axis];
            assert!(
                lo <= p && p <= hi,
                "point of body {body}: {p} outside [{lo}, {hi}]"
            );
        }
        self.steps += 1;
        ControlFlow::Continue(())
    }
}

#[test]
fn no_motion_leaves_its_reach() {
    // Starts from rest-ish to nearly a full turn, 20 s each at tol 1e-11: every accepted
    // step's angles inside the bounds, and its points inside their ranges. The nearest
    // approach (0.07 rad when written) shows the bounds are not vacuous.
    let m = Model::from_toml_str(&three()).unwrap();
    let eom = Arc::new(Eom::new(&m));
    let n = eom.n_coords();
    let mut ws = eom.workspace();
    let mut closest = f64::INFINITY;
    for y0 in [
        [0.2, -0.4, 0.9, 0.5, 1.0, -2.0],
        [1.0, 0.5, -0.5, 2.0, -3.0, 1.0],
        [0.1, 0.1, 0.1, 0.0, 4.0, 0.0],
    ] {
        let mut bounds = [[0.0; 2]; 3];
        assert!(eom.angle_reach(&y0[..n], &y0[n..], &mut bounds, &mut ws));
        let ranges: Vec<(usize, [f64; 2], usize, [f64; 2])> = [(1, [0.2, 0.1]), (2, [0.45, 0.0])]
            .iter()
            .flat_map(|&(b, l)| (0..2).map(move |axis| (b, l, axis)))
            .map(|(b, l, axis)| (b, l, axis, eom.point_range(b, l, axis, &bounds).unwrap()))
            .collect();
        let mut sys = MultibodySystem::new(eom.clone());
        let tol = Tolerances::scalar(1e-11, 1e-11);
        let mut solver = Solver::new(Method::Dop853, 2 * n, tol).unwrap();
        solver.reset(0.0, &y0).unwrap();
        let mut obs = Inside {
            eom: &eom,
            bounds: &bounds,
            ranges: &ranges,
            steps: 0,
            nearest: f64::INFINITY,
        };
        let stop = solver.integrate(&mut sys, &mut (), 20.0, &mut obs).unwrap();
        assert!(matches!(stop, Stop::Reached { .. }));
        assert!(obs.steps > 100);
        closest = closest.min(obs.nearest);
    }
    assert!(
        closest < 0.2,
        "the motions never came within {closest} rad of a bound"
    );
}

#[test]
fn a_point_ranges_over_exactly_its_angles_arcs() {
    // A chain's point is a sum of one rotated vector per angle, so over a box of arcs the
    // summed range is attained: sampling the arcs finely comes within 1e-4 of both ends.
    let m = Model::from_toml_str(&three()).unwrap();
    let eom = Eom::new(&m);
    let bounds = [[-0.4, 0.9], [2.0, 4.5], [-10.0, 10.0]];
    for axis in 0..2 {
        let [lo, hi] = eom.point_range(1, [0.5, 0.0], axis, &bounds).unwrap();
        let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
        let steps = 400;
        for i in 0..=steps {
            for j in 0..=steps {
                let a = bounds[0][0] + (bounds[0][1] - bounds[0][0]) * i as f64 / steps as f64;
                let b = bounds[1][0] + (bounds[1][1] - bounds[1][0]) * j as f64 / steps as f64;
                let p = eom.point_pva(1, [0.5, 0.0], &[a, b, 0.0], &[0.0; 3], None)[0][axis];
                assert!(
                    lo - 1e-12 <= p && p <= hi + 1e-12,
                    "{p} outside [{lo}, {hi}]"
                );
                min = min.min(p);
                max = max.max(p);
            }
        }
        assert!(
            min - lo < 1e-4 && hi - max < 1e-4,
            "axis {axis}: [{lo}, {hi}] vs [{min}, {max}]"
        );
    }
}
