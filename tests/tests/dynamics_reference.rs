//! Dynamics acceptance tests: reference values of docs/physics.md §3–§5 computed from the
//! model files in `models/` through the public API.

use std::sync::Arc;

use gaitfind_acceptance::{model, model_with};
use gaitfind_dynamics::ode::{Direction, EventSet, EventSpec, Method, Solver, Stop, Tolerances};
use gaitfind_dynamics::{Dual, Eom, Model, MultibodySystem, Root};

/// The first zero of one coordinate's rate (either direction).
struct RateZero {
    index: usize,
}
impl EventSet for RateZero {
    fn len(&self) -> usize {
        1
    }
    fn spec(&self, _: usize) -> EventSpec {
        EventSpec {
            direction: Direction::Either,
            occurrence: 1,
        }
    }
    fn eval(&mut self, _t: f64, y: &[f64], g: &mut [f64]) {
        g[0] = y[self.index];
    }
}

fn param(m: &Model, name: &str) -> f64 {
    m.parameters()
        .get(name)
        .unwrap_or_else(|| panic!("parameter {name}"))
}

#[test]
fn composite_bodies_match_spec_table() {
    // docs/physics.md §3 table (unrounded derivations), to 1e-15 relative.
    let m = model("five_link");
    let close = |a: f64, b: f64, what: &str| {
        assert!(
            (a - b).abs() <= 1e-15 * b.abs().max(1.0),
            "{what}: {a} vs {b}"
        )
    };
    close(param(&m, "m_arm"), 0.8325220532012952, "whole arm mass");
    close(param(&m, "c_arm"), 0.23616981132075474, "whole arm COM");
    close(param(&m, "I_arm"), 0.019968774039753907, "whole arm I");
    close(param(&m, "m_fh"), 0.3612831551628263, "forearm+hand mass");
    close(param(&m, "c_fh"), 0.14769565217391303, "forearm+hand COM");
    close(param(&m, "I_fh"), 0.0029785367100159535, "forearm+hand I");
    close(param(&m, "I_upper"), 0.0023355777884031623, "upper arm I");
    close(param(&m, "m_body"), 4.501509573512475, "torso+legs mass");
    close(param(&m, "c_body"), 0.16252289976445955, "torso+legs COM");
    close(param(&m, "I_body"), 0.03887260478522197, "torso+legs I");
    let t = model("two_link");
    close(param(&t, "m_link"), 3.083276839957533, "two-link arm mass");
    close(param(&t, "c_link"), 0.06376870661657008, "two-link arm COM");
    close(param(&t, "I_link"), 0.05386568898408417, "two-link arm I");
}

#[test]
fn gait_a_reaches_the_ceiling_at_rest() {
    // docs/physics.md §4.3: from θ = 0 with gait A's rates, at the first zero of θ̇₁ the swing arm is
    // at rest and the swing hand at ceiling height (both < 1e-9).
    let m = model("two_link");
    let eom = Arc::new(Eom::new(&m));
    let mut sys = MultibodySystem::new(eom.clone());
    let mut solver = Solver::new(Method::Dopri5, 4, Tolerances::scalar(1e-12, 1e-12)).unwrap();
    solver
        .reset(0.0, &[0.0, 0.0, 1.5505189108054311, 11.73304389640534])
        .unwrap();
    let stop = solver
        .integrate(&mut sys, &mut RateZero { index: 2 }, 5.0, &mut ())
        .unwrap();
    let Stop::Event { t, .. } = stop else {
        panic!("no zero of the support rate: {stop:?}")
    };
    let (_, y) = solver.state();
    let (b, hand) = m.find_point("swing", "hand").unwrap();
    let k = eom.point(b, hand, &y[..2], &y[2..4], None, None);
    assert!(y[3].abs() < 1e-9, "swing rate {} (tol 1e-9)", y[3]);
    assert!(k.pos[1].abs() < 1e-9, "hand height {} (tol 1e-9)", k.pos[1]);
    assert!((t - 0.4321).abs() < 1e-4, "half period {t}");
}

fn drift_over_10s(m: &Model, y0: &[f64]) -> f64 {
    let eom = Arc::new(Eom::new(m));
    let n = eom.n_coords();
    let mut sys = MultibodySystem::new(eom.clone());
    let mut solver = Solver::new(Method::Dopri5, 2 * n, Tolerances::scalar(1e-12, 1e-12)).unwrap();
    solver.reset(0.0, y0).unwrap();
    let mut ws = eom.workspace();
    let e0 = eom.energy(&y0[..n], &y0[n..], &mut ws).total();
    let stop = solver.integrate(&mut sys, &mut (), 10.0, &mut ()).unwrap();
    assert!(matches!(stop, Stop::Reached { .. }));
    let (_, y) = solver.state();
    let e1 = eom.energy(&y[..n], &y[n..], &mut ws).total();
    // relative to the energy scale of the motion (kinetic + |potential|)
    let scale = e0
        .abs()
        .max(eom.energy(&y0[..n], &y0[n..], &mut ws).kinetic);
    (e1 - e0).abs() / scale
}

#[test]
fn energy_drift_two_link() {
    let m = model("two_link");
    let d = drift_over_10s(&m, &[0.3, -0.5, 1.5505189108054311, 11.73304389640534]);
    assert!(
        d < 1e-10,
        "relative energy drift {d:e} over 10 s at tol 1e-12 (bound 1e-10)"
    );
}

#[test]
fn energy_drift_floating_five_body_tree() {
    // The five-link brachiator released into flight: a floating tree of five bodies.
    let m = model("five_link").with_root(Root::Floating);
    assert_eq!(m.n_coords(), 7);
    let y0 = [
        0.0, 0.0, 0.2, -0.1, 0.4, 0.3, -0.2, 1.0, 2.0, 3.0, -4.0, 5.0, -6.0, 2.5,
    ];
    let d = drift_over_10s(&m, &y0);
    assert!(
        d < 1e-10,
        "relative energy drift {d:e} over 10 s at tol 1e-12 (bound 1e-10)"
    );
}

#[test]
fn pin_force_is_momentum_rate_minus_gravity() {
    // F_pin = dp/dt − m_tot g (to 1e-8), dp/dt by a central difference along the flow.
    let m = model("three_link");
    let eom = Eom::new(&m);
    let n = eom.n_coords();
    let mut ws = eom.workspace();
    let q = [0.4, -1.1, 0.3];
    let qd = [2.0, -3.0, 1.5];
    let mut qdd = [0.0; 3];
    eom.qdd_to(&q, &qd, &mut qdd, &mut ws).unwrap();
    let f = eom.pin_force(&q, &qd, &qdd);
    let h = 1e-5;
    let mut p = [[0.0; 2]; 2];
    for (k, s) in [(0, -1.0), (1, 1.0)] {
        let qs: Vec<f64> = (0..n)
            .map(|i| q[i] + s * h * qd[i] + 0.5 * h * h * qdd[i])
            .collect();
        let qds: Vec<f64> = (0..n).map(|i| qd[i] + s * h * qdd[i]).collect();
        p[k] = eom.momentum(&qs, &qds);
    }
    let mg = m.total_mass() * m.gravity();
    let want = [
        (p[1][0] - p[0][0]) / (2.0 * h),
        (p[1][1] - p[0][1]) / (2.0 * h) + mg,
    ];
    for i in 0..2 {
        assert!(
            (f[i] - want[i]).abs() < 1e-8 * mg,
            "component {i}: {} vs {} (tol 1e-8 m g)",
            f[i],
            want[i]
        );
    }
}

/// ω² of the linearisation about q = 0 (2×2), from the exact ∂q̈/∂q (dual numbers).
fn omega2(m: &Model) -> (f64, f64) {
    let eom = Eom::new(m);
    let mut ws = eom.workspace::<Dual>();
    let mut a = [[0.0; 2]; 2];
    for j in 0..2 {
        let q: Vec<Dual> = (0..2)
            .map(|i| Dual::new(0.0, if i == j { 1.0 } else { 0.0 }))
            .collect();
        let qd = [Dual::default(); 2];
        let mut qdd = [Dual::default(); 2];
        eom.qdd_to(&q, &qd, &mut qdd, &mut ws).unwrap();
        for i in 0..2 {
            a[i][j] = -qdd[i].eps;
        }
    }
    let tr = a[0][0] + a[1][1];
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let disc = (tr * tr - 4.0 * det).sqrt();
    ((tr - disc) / 2.0, (tr + disc) / 2.0)
}

#[test]
fn double_pendulum_frequencies() {
    let (lo, hi) = omega2(&model("double_pendulum"));
    let s7 = 7f64.sqrt();
    assert!((lo - (21.0 - 6.0 * s7) / 7.0).abs() < 1e-9, "{lo}");
    assert!((hi - (21.0 + 6.0 * s7) / 7.0).abs() < 1e-9, "{hi}");
}

#[test]
fn spring_coupled_split_pendulum_frequencies() {
    for eps in [0.01, 0.1, 0.5, 1.0, 3.0] {
        let (lo, hi) = omega2(&model_with("split_pendulum_spring", &[("eps", eps)]));
        let r = 6.0 * (7.0 * eps * eps + 42.0 * eps + 64.0f64).sqrt();
        let w_lo = -(r - 21.0 * eps - 48.0) / (7.0 * eps);
        let w_hi = -(-r - 21.0 * eps - 48.0) / (7.0 * eps);
        assert!(
            (lo - w_lo).abs() < 1e-9 * w_lo.max(1.0),
            "eps {eps}: {lo} vs {w_lo}"
        );
        assert!(
            (hi - w_hi).abs() < 1e-9 * w_hi.max(1.0),
            "eps {eps}: {hi} vs {w_hi}"
        );
    }
}

#[test]
fn inertially_coupled_split_pendulum_frequencies() {
    for eps in [0.05, 0.1, 0.5, 1.0, 3.0] {
        let (lo, hi) = omega2(&model_with("split_pendulum_inertial", &[("eps", eps)]));
        let r = 3.0 * (448.0 * eps * eps - 40.0 * eps + 1.0f64).sqrt();
        let w_lo = -(r - 84.0 * eps - 3.0) / (28.0 * eps + 8.0);
        let w_hi = -(-r - 84.0 * eps - 3.0) / (28.0 * eps + 8.0);
        assert!(
            (lo - w_lo).abs() < 1e-9 * w_lo.max(1.0),
            "eps {eps}: {lo} vs {w_lo}"
        );
        assert!(
            (hi - w_hi).abs() < 1e-9 * w_hi.max(1.0),
            "eps {eps}: {hi} vs {w_hi}"
        );
    }
}

/// docs/physics.md §5's spring-coupled split pendulum at eps = 1e-4 and a tilted straight link at rest.
fn stiff_split_pendulum() -> (MultibodySystem, [f64; 4]) {
    let m = model_with("split_pendulum_spring", &[("eps", 1e-4)]);
    (
        MultibodySystem::new(Arc::new(Eom::new(&m))),
        [0.3, 0.3, 0.0, 0.0],
    )
}

#[test]
fn stiff_spring_coupling_needs_fewer_evaluations_with_radau5() {
    // A stiff homotopy point of the spring-coupled split pendulum (eps = 1e-4,
    // k = 1e4 m g l, 5 s from a tilted straight link) at tolerance 1e-6: Radau5
    // with the exact dual-number Jacobian needs far fewer RHS + Jacobian evaluations than
    // DOPRI5, whose steps are bounded by stability, and both agree on the slow motion.
    const TOL: f64 = 1e-6;
    let (mut sys, y0) = stiff_split_pendulum();
    let run = |method, sys: &mut MultibodySystem| {
        let mut s = Solver::new(method, 4, Tolerances::scalar(TOL, TOL)).unwrap();
        s.reset(0.0, &y0).unwrap();
        s.integrate(sys, &mut (), 5.0, &mut ()).unwrap();
        (s.state().1.to_vec(), s.stats())
    };
    let (y_dp, dp) = run(Method::Dopri5, &mut sys);
    let (y_rd, rd) = run(Method::Radau5, &mut sys);
    let stiff = rd.n_rhs + rd.n_jacobian;
    eprintln!(
        "eps = 1e-4, 5 s at tol {TOL:e}: DOPRI5 {} RHS ({} steps); Radau5 {} RHS + {} \
         Jacobians = {stiff} ({} steps, {} LU)",
        dp.n_rhs, dp.n_steps, rd.n_rhs, rd.n_jacobian, rd.n_steps, rd.n_lu
    );
    assert!(
        2 * stiff < dp.n_rhs,
        "Radau5 {stiff} vs DOPRI5 {}",
        dp.n_rhs
    );
    eprintln!(
        "  angles at 5 s: Radau5 {:?}, DOPRI5 {:?}",
        &y_rd[..2],
        &y_dp[..2]
    );
    // the angles: the slow motion to about the tolerance (the fast mode has amplitude
    // O(eps) and is damped out by Radau5, not by DOPRI5)
    for i in 0..2 {
        assert!(
            (y_rd[i] - y_dp[i]).abs() < 1e-4,
            "q{i}: {y_rd:?} vs {y_dp:?}"
        );
    }
}

#[test]
fn a_link_added_at_its_centre_of_mass_starts_uncoupled_and_ends_as_the_double_pendulum() {
    // docs/physics.md §5, the fourth homotopy, from models/add_link_at_com.toml.
    use gaitfind_acceptance::model_with;
    use gaitfind_dynamics::Eom;
    let states = [
        ([0.3, -1.1], [0.7, 2.0]),
        ([2.0, 0.4], [-1.5, 0.3]),
        ([-0.8, 2.9], [0.0, -3.0]),
    ];
    // eps = 0: the added rod's angular acceleration is zero in any state; the upper rod is a
    // pendulum with a point mass m at its tip.
    let m0 = model_with("add_link_at_com", &[("eps", 0.0)]);
    let e0 = Eom::new(&m0);
    let mut ws = e0.workspace();
    for (q, qd) in states {
        let mut qdd = [0.0; 2];
        e0.qdd_to(&q, &qd, &mut qdd, &mut ws).unwrap();
        assert!(qdd[1].abs() < 1e-12, "the added rod spins freely: {qdd:?}");
        // (I_rod + m l²/4 + m l²) θ̈ = −(m l/2 + m l) g sin θ
        let want = -(0.5 + 1.0) * q[0].sin() / (1.0 / 12.0 + 0.25 + 1.0);
        assert!((qdd[0] - want).abs() < 1e-12, "{} vs {want}", qdd[0]);
    }
    // eps = 1: the same equations as the homogeneous double pendulum.
    let m1 = model_with("add_link_at_com", &[("eps", 1.0)]);
    let (e1, ed) = (
        Eom::new(&m1),
        Eom::new(&gaitfind_acceptance::model("double_pendulum")),
    );
    let (mut w1, mut wd) = (e1.workspace(), ed.workspace());
    for (q, qd) in states {
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        e1.qdd_to(&q, &qd, &mut a, &mut w1).unwrap();
        ed.qdd_to(&q, &qd, &mut b, &mut wd).unwrap();
        for i in 0..2 {
            assert!((a[i] - b[i]).abs() < 1e-12, "{a:?} vs {b:?}");
        }
    }
}
