//! Models on inclined ground (the top-level key `slope`): gravity g (sin γ, −cos γ) in the
//! ground's frame, through the equations of motion, the energy, the pin force, re-rooting
//! and the checks of the key.

use std::sync::Arc;

use gaitfind_dynamics::ode::{Method, Solver, Stop, Tolerances};
use gaitfind_dynamics::{Eom, Model, MultibodySystem, Root};

#[path = "support/slope_models.rs"]
mod slope_models;
use slope_models::{PENDULUM, TWO_LINK};

fn pendulum(gamma: f64) -> Model {
    Model::from_toml_str_with(PENDULUM, &[("gamma".into(), gamma)]).unwrap()
}

fn qdd(m: &Model, q: &[f64], qd: &[f64]) -> Vec<f64> {
    let eom = Eom::new(m);
    let mut out = vec![0.0; q.len()];
    eom.qdd_to(q, qd, &mut out, &mut eom.workspace()).unwrap();
    out
}

#[test]
fn a_pendulum_hangs_along_gravity_and_is_pulled_back() {
    // V = −m c g cos(θ − γ) in the ground's frame (docs/physics.md §9): rest at θ = γ, the
    // axis along gravity (tilted toward +x, downhill, for γ > 0), and the restoring torque
    // −m c g sin(θ − γ). Both signs of γ; accelerations to 1e-12 of the closed form.
    let (m_rod, c, i_cm, g) = (1.5, 0.3, 0.02, 9.81);
    for gamma in [0.3, -0.3] {
        let m = pendulum(gamma);
        assert_eq!(m.slope(), gamma);
        let rest = qdd(&m, &[gamma], &[0.0])[0];
        assert!(rest.abs() < 1e-14, "γ = {gamma}: q̈ at θ = γ is {rest}");
        let level = qdd(&m, &[0.0], &[0.0])[0];
        assert!(
            level * gamma > 0.0,
            "γ = {gamma}: from θ = 0 the pendulum must swing toward θ = γ, q̈ = {level}"
        );
        for d in [-0.2, -0.01, 0.01, 0.2] {
            let a = qdd(&m, &[gamma + d], &[0.0])[0];
            let want = -m_rod * c * g * f64::sin(d) / (i_cm + m_rod * c * c);
            assert!(
                a * d < 0.0,
                "γ = {gamma}, θ − γ = {d}: q̈ = {a} does not restore"
            );
            assert!(
                (a - want).abs() < 1e-12,
                "γ = {gamma}, θ − γ = {d}: {a} vs {want}"
            );
        }
        let [gx, gy] = m.gravity_vector();
        assert!((gx - g * gamma.sin()).abs() < 1e-15 && (gy + g * gamma.cos()).abs() < 1e-15);
    }
}

fn drift(m: &Model, y0: &[f64], t_end: f64) -> f64 {
    let eom = Arc::new(Eom::new(m));
    let n = eom.n_coords();
    let mut sys = MultibodySystem::new(eom.clone());
    let mut solver = Solver::new(Method::Dopri5, 2 * n, Tolerances::scalar(1e-12, 1e-12)).unwrap();
    solver.reset(0.0, y0).unwrap();
    let mut ws = eom.workspace();
    let e0 = eom.energy(&y0[..n], &y0[n..], &mut ws);
    let stop = solver.integrate(&mut sys, &mut (), t_end, &mut ()).unwrap();
    assert!(matches!(stop, Stop::Reached { .. }));
    let (_, y) = solver.state();
    let e1 = eom.energy(&y[..n], &y[n..], &mut ws).total();
    (e1 - e0.total()).abs() / e0.kinetic.max(e0.gravity.abs())
}

#[test]
fn energy_is_conserved_on_a_slope() {
    // A chaotic two-link on the slope for 30 s and the same tree in flight (where the
    // potential's x term grows without bound as it falls downhill) for 1 s: the potential
    // −m g⃗·r must be the one the equations of motion derive from. Relative drift < 1e-9 at
    // tolerance 1e-12 (the level-ground acceptance test's bound is 1e-10 over 10 s).
    let m = Model::from_toml_str(TWO_LINK).unwrap();
    let d = drift(&m, &[0.3, -0.5, 2.5, 9.0], 30.0);
    assert!(d < 1e-9, "pinned: relative energy drift {d:e} over 30 s");
    let f = m.with_root(Root::Floating);
    assert_eq!(f.slope(), m.slope());
    let d = drift(&f, &[0.1, 0.2, 0.3, -0.5, 0.5, 1.0, 2.5, 9.0], 1.0);
    assert!(d < 1e-9, "floating: relative energy drift {d:e} over 1 s");
}

#[test]
fn a_floating_body_falls_along_gravity() {
    // With all angles at rest the tree's root point accelerates at g⃗ = g (sin γ, −cos γ).
    let m = Model::from_toml_str(TWO_LINK)
        .unwrap()
        .with_root(Root::Floating);
    let a = qdd(&m, &[0.0, 0.0, 0.3, -0.5], &[0.0; 4]);
    let g = m.gravity_vector();
    for k in 0..2 {
        assert!((a[k] - g[k]).abs() < 1e-12, "{a:?} vs {g:?}");
    }
    for (k, ak) in a.iter().enumerate().skip(2) {
        assert!(ak.abs() < 1e-12, "angle {k}: {ak}");
    }
}

#[test]
fn pin_force_is_momentum_rate_minus_gravity_on_a_slope() {
    // F_pin = dp/dt − m_tot g⃗ (to 1e-8 m g), dp/dt by a central difference along the flow.
    let m = Model::from_toml_str(TWO_LINK).unwrap();
    let eom = Eom::new(&m);
    let (q, qd) = ([0.4, -1.1], [2.0, -3.0]);
    let a = qdd(&m, &q, &qd);
    let f = eom.pin_force(&q, &qd, &a);
    let h = 1e-5;
    let p = [-1.0, 1.0].map(|s| {
        let qs: Vec<f64> = (0..2)
            .map(|i| q[i] + s * h * qd[i] + 0.5 * h * h * a[i])
            .collect();
        let qds: Vec<f64> = (0..2).map(|i| qd[i] + s * h * a[i]).collect();
        eom.momentum(&qs, &qds)
    });
    let g = m.gravity_vector();
    let mg = m.total_mass() * m.gravity();
    for k in 0..2 {
        let want = (p[1][k] - p[0][k]) / (2.0 * h) - m.total_mass() * g[k];
        assert!(
            (f[k] - want).abs() < 1e-8 * mg,
            "component {k}: {} vs {want}",
            f[k]
        );
    }
    // Standing still on the slope the support carries the weight: friction uphill (−x)
    // and the normal force.
    let p = pendulum(0.3);
    let rest = Eom::new(&p).pin_force(&[0.3], &[0.0], &[0.0]);
    let w = p.total_mass() * p.gravity();
    let want = [-w * f64::sin(0.3), w * f64::cos(0.3)];
    for k in 0..2 {
        assert!((rest[k] - want[k]).abs() < 1e-12, "{rest:?} vs {want:?}");
    }
}

#[test]
fn the_slope_follows_its_parameter_and_survives_rerooting() {
    let m = Model::from_toml_str(TWO_LINK).unwrap();
    assert_eq!(m.slope(), 0.12);
    let m2 = m.with_parameters(&[("gamma".into(), -0.2)]).unwrap();
    assert_eq!(m2.slope(), -0.2);
    let r = m2
        .rerooted("b", "tip", Root::Pinned { at: [0.0, 0.0] }, &[])
        .unwrap();
    assert_eq!(r.slope(), -0.2);
}

#[test]
fn a_zero_slope_changes_nothing() {
    // `slope = 0` gives the level-ground equations bit for bit.
    let level = TWO_LINK.replace("slope = \"gamma\"\n", "");
    let a = Model::from_toml_str(&level).unwrap();
    let b = Model::from_toml_str_with(TWO_LINK, &[("gamma".into(), 0.0)]).unwrap();
    let (q, qd) = ([0.4, -1.1], [2.0, -3.0]);
    let bits = |v: Vec<f64>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(qdd(&a, &q, &qd)), bits(qdd(&b, &q, &qd)));
    let (ea, eb) = (Eom::new(&a), Eom::new(&b));
    let e = |eom: &Eom| eom.energy(&q, &qd, &mut eom.workspace());
    assert_eq!(e(&ea), e(&eb));
}

#[test]
fn a_bad_slope_is_refused_with_its_key() {
    for (text, why) in [
        ("slope = 1.5708", "π/2"),
        ("slope = -2", "π/2"),
        ("slope = \"pi/2\"", "π/2"),
        ("slope = \"1/0\"", "finite"),
        ("slope = \"nope\"", "nope"),
    ] {
        let src = PENDULUM.replace("slope = \"gamma\"", text);
        let e = Model::from_toml_str(&src).expect_err(text).to_string();
        assert!(e.contains("slope") && e.contains("line 3"), "{text}: {e}");
        assert!(e.contains(why), "{text}: `{e}` should mention {why}");
    }
}
