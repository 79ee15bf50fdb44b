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
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const ROD: &str = r#"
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
[[body]]
name = "b"
parent = "a"
joint = "tip"
mass = 1
inertia = 0.0833333333333333
com = 0.5
points = { tip = 1 }
"#;

    #[test]
    fn test_contact_at_rest_loses_nothing() {
        let m = Model::from_toml_str(ROD).unwrap();
        let r = plastic_impact(&m, &[0.3, -0.2, 0.0, 0.0], "b", "tip").unwrap();
        assert!(r.energy_loss.abs() < 1e-15 && r.contact_speed == 0.0);
        assert!(r.state[2..].iter().all(|v| v.abs() < 1e-15));
    }

    #[test]
    fn test_moving_contact_loses_energy_and_stops() {
        let m = Model::from_toml_str(ROD).unwrap();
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
