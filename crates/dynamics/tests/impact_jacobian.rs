//! The exact derivative of the plastic impact ([`plastic_impact_jacobian`]) against central
//! differences of [`plastic_impact`] itself (the free rod's closed form is a unit test of
//! `impact.rs`).

use gaitfind_dynamics::{
    plastic_impact, plastic_impact_derivatives, plastic_impact_jacobian, Model,
};

const TWO_LINK: &str = include_str!("../../../models/two_link.toml");
const WALKER: &str = include_str!("../../../models/walker.toml");

/// The Jacobian by central differences of `plastic_impact`'s state, step `h` per entry.
fn central(model: &Model, y: &[f64], body: &str, point: &str, h: f64) -> Vec<f64> {
    let m = y.len();
    let mut out = vec![0.0; m * m];
    for c in 0..m {
        let at = |s: f64| {
            let mut yy = y.to_vec();
            yy[c] += s * h;
            plastic_impact(model, &yy, body, point).unwrap().state
        };
        let (p, q) = (at(1.0), at(-1.0));
        for r in 0..m {
            out[r * m + c] = (p[r] - q[r]) / (2.0 * h);
        }
    }
    out
}

/// The exact Jacobian agrees with central differences to `1e-7` relative to the largest
/// entry. Central differences with h = 1e-5 carry a truncation error ~h² |∂³| ~ 1e-10 and a
/// rounding error ~ε |state| / h ~ 1e-11 relative, so 1e-7 leaves room for the larger third
/// derivatives of a multi-body mass matrix while still catching a missing dM/dq or dJ/dq
/// term (those are O(1) relative; see the rod's zero entries below).
fn agrees(model: &Model, y: &[f64], body: &str, point: &str) {
    let (r, jac) = plastic_impact_jacobian(model, y, body, point).unwrap();
    assert_eq!(
        r.state,
        plastic_impact(model, y, body, point).unwrap().state
    );
    let fd = central(model, y, body, point, 1e-5);
    let scale = jac.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
    let m = y.len();
    for (i, (a, b)) in jac.iter().zip(&fd).enumerate() {
        assert!(
            (a - b).abs() <= 1e-7 * scale,
            "{} at {body}.{point}: entry ({}, {}) exact {a} vs central {b} (scale {scale})",
            model.name(),
            i / m,
            i % m
        );
    }
    // The angle rows are the identity (re-rooting keeps the angles); the rate rows are not.
    assert!(jac[(m / 2) * m..].iter().any(|v| v.abs() > 1e-3));
}

#[test]
fn the_two_link_brachiator_grabbing_with_its_swing_hand() {
    let m = Model::from_toml_str(TWO_LINK).unwrap();
    agrees(&m, &[0.7, -1.9, 1.3, -4.2], "swing", "hand");
    agrees(&m, &[-0.3, 2.4, -2.1, 0.8], "swing", "hand");
}

#[test]
fn the_walker_touching_down_with_its_swing_foot() {
    let m = Model::from_toml_str(WALKER).unwrap();
    agrees(&m, &[0.35, -0.4, 0.1, -1.2, 0.9, -3.0], "swing", "foot");
    agrees(&m, &[-0.2, 0.25, -0.3, 0.7, -1.4, 2.2], "swing", "foot");
}

#[test]
fn the_walker_on_a_slope() {
    let src = format!("slope = 0.08\n{WALKER}");
    let m = Model::from_toml_str(&src).unwrap();
    assert_eq!(m.slope(), 0.08);
    agrees(&m, &[0.35, -0.4, 0.1, -1.2, 0.9, -3.0], "swing", "foot");
    // The slope does not enter an impact (impulses dwarf gravity), so the Jacobian is the
    // level walker's to rounding.
    let level = Model::from_toml_str(WALKER).unwrap();
    let y = [0.35, -0.4, 0.1, -1.2, 0.9, -3.0];
    let a = plastic_impact_jacobian(&m, &y, "swing", "foot").unwrap().1;
    let b = plastic_impact_jacobian(&level, &y, "swing", "foot")
        .unwrap()
        .1;
    assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12));
}

#[test]
fn impulse_and_release_velocity_derivatives_match_central_differences() {
    let m = Model::from_toml_str(TWO_LINK).unwrap();
    let y = [0.7, -1.9, 1.3, -4.2];
    let (_, d) = plastic_impact_derivatives(&m, &y, "swing", "hand").unwrap();
    let h = 1e-5;
    for c in 0..4 {
        let at = |s: f64| {
            let mut yy = y;
            yy[c] += s * h;
            plastic_impact(&m, &yy, "swing", "hand").unwrap()
        };
        let (p, q) = (at(1.0), at(-1.0));
        for k in 0..2 {
            let fi = (p.impulse[k] - q.impulse[k]) / (2.0 * h);
            let fv = (p.release_velocity[k] - q.release_velocity[k]) / (2.0 * h);
            let (ei, ev) = (d.impulse[k * 4 + c], d.release_velocity[k * 4 + c]);
            assert!(
                (ei - fi).abs() < 1e-7 * ei.abs().max(1.0),
                "Λ ({k}, {c}): {ei} vs {fi}"
            );
            assert!(
                (ev - fv).abs() < 1e-7 * ev.abs().max(1.0),
                "v ({k}, {c}): {ev} vs {fv}"
            );
        }
    }
}
