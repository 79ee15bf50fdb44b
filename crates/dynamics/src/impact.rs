//! Plastic impacts: a new contact point sticks, the old one lets go.
//!
//! The tree is treated as free (floating at its old root point) during the impact. With
//! `J` the Jacobian of the new contact point's velocity, the impulsive equations
//!
//! ```text
//! [ M  −Jᵀ ] [ q̇⁺ ]   [ M q̇⁻ ]
//! [ J   0  ] [ Λ  ] = [  0   ]
//! ```
//!
//! conserve generalized momentum except for the impulse `Λ` at the new contact, which
//! stops that point dead. The energy lost is `T(q̇⁻) − T(q̇⁺)`; for a collisionless
//! arrival (`J q̇⁻ = 0`) it is zero.
//!
//! ## Reference
//! Hurmuzlu & Marghitu, "Rigid body collisions of planar kinematic chains with multiple
//! contact points", *Int. J. Robotics Research* 13 (1994); Grizzle et al., *Feedback
//! Control of Dynamic Bipedal Robot Locomotion*, CRC 2007, §3.4.

use nalgebra::{DMatrix, DVector};

use crate::{Eom, Model, ModelError, Root};

/// The outcome of a plastic impact.
#[derive(Debug, Clone)]
pub struct ImpactReport {
    /// The tree pinned at the new contact point.
    pub model: Model,
    /// Its state `[q, q̇]` just after the impact.
    pub state: Vec<f64>,
    /// Kinetic energy lost (J), ≥ 0 up to rounding.
    pub energy_loss: f64,
    /// Speed of the new contact point just before the impact (m/s).
    pub contact_speed: f64,
    /// The impulse `Λ` the new contact applies (N·s, world x and y): the change of the
    /// tree's linear momentum. A support can only push, so on level ground a real impact
    /// has `Λ_y ≥ 0`.
    pub impulse: [f64; 2],
    /// Velocity of the old contact point just after the impact (m/s, world x and y): the
    /// old support lets go, so on level ground a real impact has it moving up (`≥ 0`), and
    /// a collisionless one leaves it at rest.
    pub release_velocity: [f64; 2],
}

/// Applies a plastic impact at `body.point` to a pinned `model` in state `y = [q, q̇]`
/// (the current pin is taken to be at rest).
///
/// # Errors
/// [`ModelError::UnknownBody`]/[`ModelError::UnknownPoint`] for a bad contact point,
/// [`ModelError::Invalid`] for a floating model or a singular impact system.
pub fn plastic_impact(
    model: &Model,
    y: &[f64],
    body: &str,
    point: &str,
) -> Result<ImpactReport, ModelError> {
    let nb = model.bodies().len();
    if model.base_dofs() != 0 || y.len() != 2 * nb {
        return Err(ModelError::Invalid {
            toml_path: "impact".into(),
            reason: format!(
                "an impact needs a pinned model and a state of length {}",
                2 * nb
            ),
            line: 0,
        });
    }
    let at = match model.root() {
        Root::Pinned { at } => *at,
        Root::Floating => unreachable!("checked above"),
    };
    let free = model.with_root(Root::Floating);
    let eom = Eom::new(&free);
    let n = nb + 2;
    let mut q = vec![at[0], at[1]];
    q.extend_from_slice(&y[..nb]);
    let mut qd = vec![0.0, 0.0];
    qd.extend_from_slice(&y[nb..]);
    let (b, local) = free
        .find_point(body, point)
        .ok_or_else(|| ModelError::UnknownPoint {
            body: body.into(),
            point: point.into(),
            known: String::new(),
            toml_path: "impact".into(),
            line: 0,
        })?;
    let mut mm = vec![0.0; n * n];
    let mut ws = eom.workspace();
    eom.mass_matrix_to(&q, &mut mm, &mut ws);
    // J: the contact point's velocity is linear in q̇; column i is its velocity for q̇ = e_i.
    let mut jac = vec![[0.0; 2]; n];
    let mut e = vec![0.0; n];
    for i in 0..n {
        e.iter_mut().for_each(|v| *v = 0.0);
        e[i] = 1.0;
        jac[i] = eom.point(b, local, &q, &e, None, None).vel;
    }
    let mut a = DMatrix::<f64>::zeros(n + 2, n + 2);
    let mut rhs = DVector::<f64>::zeros(n + 2);
    for i in 0..n {
        for j in 0..n {
            a[(i, j)] = mm[i * n + j];
            rhs[i] += mm[i * n + j] * qd[j];
        }
        for k in 0..2 {
            a[(i, n + k)] = -jac[i][k];
            a[(n + k, i)] = jac[i][k];
        }
    }
    let sol = a.lu().solve(&rhs).ok_or_else(|| ModelError::Invalid {
        toml_path: "impact".into(),
        reason: format!("the impact system at {body}.{point} is singular"),
        line: 0,
    })?;
    let qd_plus: Vec<f64> = (0..n).map(|i| sol[i]).collect();
    let before = eom.point(b, local, &q, &qd, None, None);
    let ke = |v: &[f64]| {
        0.5 * (0..n)
            .map(|i| (0..n).map(|j| v[i] * mm[i * n + j] * v[j]).sum::<f64>())
            .sum::<f64>()
    };
    let energy_loss = ke(&qd) - ke(&qd_plus);
    let pos = before.pos;
    let pinned = model.rerooted(body, point, Root::Pinned { at: pos }, &[])?;
    // Re-rooting keeps absolute angles and body order; the new root is at rest, so only the
    // angle rates carry over.
    let mut state = y[..nb].to_vec();
    state.extend_from_slice(&qd_plus[2..]);
    Ok(ImpactReport {
        model: pinned,
        state,
        energy_loss,
        contact_speed: before.vel[0].hypot(before.vel[1]),
        impulse: [sol[n], sol[n + 1]],
        // The free tree's first two coordinates are the old root point's position.
        release_velocity: [qd_plus[0], qd_plus[1]],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One uniform rod (m = 1, L = 1) pinned at its top end `a.origin`, hitting with its
    /// other end `a.tip`.
    const ONE_ROD: &str = r#"
name = "rod"
[root]
body = "a"
kind = "pinned"
[[body]]
name = "a"
mass = 1
inertia = 0.0833333333333333
com = 0.5
points = { tip = 1 }
"#;

    /// [`ONE_ROD`] with a second rod hinged at its tip.
    fn two_rods() -> String {
        format!(
            r#"{ONE_ROD}[[body]]
name = "b"
parent = "a"
joint = "tip"
mass = 1
inertia = 0.0833333333333333
com = 0.5
points = {{ tip = 1 }}
"#
        )
    }

    #[test]
    fn test_rod_impact_matches_the_closed_form() {
        // The free rod's angular momentum about the tip is conserved through the impact
        // (the impulse acts there): −m L² ω / 6 = (m L² / 3) ω⁺, so ω⁺ = −ω / 2. Then the
        // centre of mass keeps half its velocity, Λ = m (v_c⁺ − v_c⁻) = −m v_tip⁻ / 4, the
        // old pin moves at v_tip⁻ / 2, and the energy lost is m L² ω² / 8.
        let m = Model::from_toml_str(ONE_ROD).unwrap();
        let (th, w) = (0.4, 1.5);
        let r = plastic_impact(&m, &[th, w], "a", "tip").unwrap();
        let eom = Eom::new(&m);
        let (b, local) = m.find_point("a", "tip").unwrap();
        let v = eom.point(b, local, &[th], &[w], None, None).vel;
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(r.state[1], -w / 2.0), "ω⁺ = {}", r.state[1]);
        assert!(close(r.energy_loss, w * w / 8.0), "{}", r.energy_loss);
        for k in 0..2 {
            assert!(
                close(r.impulse[k], -v[k] / 4.0),
                "Λ {:?} v {v:?}",
                r.impulse
            );
            assert!(
                close(r.release_velocity[k], v[k] / 2.0),
                "v_release {:?} v {v:?}",
                r.release_velocity
            );
        }
    }

    #[test]
    fn test_contact_at_rest_loses_nothing() {
        let m = Model::from_toml_str(&two_rods()).unwrap();
        let r = plastic_impact(&m, &[0.3, -0.2, 0.0, 0.0], "b", "tip").unwrap();
        assert!(r.energy_loss.abs() < 1e-15 && r.contact_speed == 0.0);
        assert!(r.state[2..].iter().all(|v| v.abs() < 1e-15));
        assert!(r.impulse.iter().all(|v| v.abs() < 1e-15), "{:?}", r.impulse);
        assert!(r.release_velocity.iter().all(|v| v.abs() < 1e-15));
    }

    #[test]
    fn test_moving_contact_loses_energy_and_stops() {
        let m = Model::from_toml_str(&two_rods()).unwrap();
        let r = plastic_impact(&m, &[0.3, -0.2, 1.0, 2.0], "b", "tip").unwrap();
        assert!(r.energy_loss > 1e-3 && r.contact_speed > 0.1);
        // The re-rooted state carries exactly the post-impact kinetic energy.
        let ke = |m: &Model, y: &[f64]| {
            Eom::new(m)
                .energy(&y[..2], &y[2..], &mut Eom::new(m).workspace())
                .kinetic
        };
        let before = ke(&m, &[0.3, -0.2, 1.0, 2.0]);
        let after = ke(&r.model, &r.state);
        assert!(
            (before - r.energy_loss - after).abs() < 1e-12,
            "{before} - {} vs {after}",
            r.energy_loss
        );
        assert_eq!(r.model.bodies()[r.model.root_body()].name, "b");
    }
}
