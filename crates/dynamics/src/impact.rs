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
//! [`plastic_impact_jacobian`] differentiates the whole map exactly: with `z = [q̇⁺, Λ]`
//! and the system written `A(q) z = b(q, q̇)`, `A dz = db − dA z` reuses the one
//! factorisation of `A`, and `dA` (`dM/dq`, `dJ/dq`) comes from dual numbers.
//!
//! ## Reference
//! Hurmuzlu & Marghitu, "Rigid body collisions of planar kinematic chains with multiple
//! contact points", *Int. J. Robotics Research* 13 (1994); Grizzle et al., *Feedback
//! Control of Dynamic Bipedal Robot Locomotion*, CRC 2007, §3.4.

use nalgebra::{DMatrix, DVector, Dyn, LU};

use crate::{Dual, Eom, Model, ModelError, Root, Scalar, Vec2};

/// The outcome of a plastic impact.
#[derive(Debug, Clone)]
pub struct ImpactReport {
    /// The tree pinned at the new contact point.
    pub model: Model,
    /// Its state `[q, q̇]` just after the impact, in `model`'s body order, which is that of
    /// the tree the impact was applied to: re-rooting keeps the body list and the absolute
    /// angles, so the angles carry over unchanged and only the rates jump.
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

/// The derivatives of a plastic impact with respect to the state `y = [θ, θ̇]` it is
/// applied to ([`plastic_impact_derivatives`]). Every matrix is row-major with one column per
/// entry of `y`: the bodies' angles in the model's body order, then their rates.
#[derive(Debug, Clone)]
pub struct ImpactDerivatives {
    /// `∂(report.state)/∂y`, 2nb × 2nb: rows are the re-rooted tree's state `[θ, θ̇]` in
    /// its own body order (the same bodies in the same order, see [`ImpactReport::state`]).
    pub state: Vec<f64>,
    /// `∂Λ/∂y`, 2 × 2nb (rows: world x, y).
    pub impulse: Vec<f64>,
    /// `∂(release velocity)/∂y`, 2 × 2nb (rows: world x, y).
    pub release_velocity: Vec<f64>,
}

/// The impact system of one contact, assembled and factorised once.
struct Kkt {
    eom: Eom,
    /// `[x_pin, y_pin, θ]` of the tree held free at its old pin.
    q: Vec<f64>,
    /// `[0, 0, θ̇⁻]`.
    qd: Vec<f64>,
    /// The contact body and point.
    body: usize,
    local: Vec2,
    /// `M(q)`, row-major.
    mm: Vec<f64>,
    lu: LU<f64, Dyn, Dyn>,
    /// `[q̇⁺, Λ]`.
    sol: DVector<f64>,
}

impl Kkt {
    /// Assembles and solves the impact system of `model` (pinned) at `y` for a contact at
    /// `body.point`.
    fn new(model: &Model, y: &[f64], body: &str, point: &str) -> Result<Self, ModelError> {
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
        let lu = a.lu();
        let sol = lu.solve(&rhs).ok_or_else(|| singular(body, point))?;
        Ok(Self {
            eom,
            q,
            qd,
            body: b,
            local,
            mm,
            lu,
            sol,
        })
    }

    /// The report of the impact, the tree re-rooted at `body.point`.
    fn report(
        &self,
        model: &Model,
        y: &[f64],
        body: &str,
        point: &str,
    ) -> Result<ImpactReport, ModelError> {
        let (n, nb) = (self.q.len(), self.q.len() - 2);
        let (mm, sol) = (&self.mm, &self.sol);
        let qd_plus: Vec<f64> = (0..n).map(|i| sol[i]).collect();
        let before = self
            .eom
            .point(self.body, self.local, &self.q, &self.qd, None, None);
        let ke = |v: &[f64]| {
            0.5 * (0..n)
                .map(|i| (0..n).map(|j| v[i] * mm[i * n + j] * v[j]).sum::<f64>())
                .sum::<f64>()
        };
        let energy_loss = ke(&self.qd) - ke(&qd_plus);
        let pos = before.pos;
        let pinned = model.rerooted(body, point, Root::Pinned { at: pos }, &[])?;
        // Re-rooting keeps absolute angles and body order; the new root is at rest, so only
        // the angle rates carry over.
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

    /// `dz/dy_c` for every state entry `c` (angles, then rates) with `z = [q̇⁺, Λ]`: from
    /// `A(q) z = b(q, q̇)`, `A dz = db − dA z` with the one factorisation of `A`. An angle
    /// moves `M` and `J` (their derivatives from dual numbers), a rate only `b = [M q̇⁻, 0]`.
    fn tangents(&self, body: &str, point: &str) -> Result<Vec<DVector<f64>>, ModelError> {
        let (n, nb) = (self.q.len(), self.q.len() - 2);
        let z = &self.sol;
        let lam = [z[n], z[n + 1]];
        let mut ws = self.eom.workspace::<Dual>();
        let mut dm = vec![Dual::cst(0.0); n * n];
        let plus: Vec<Dual> = (0..n).map(|i| Dual::cst(z[i])).collect();
        let mut e = vec![Dual::cst(0.0); n];
        let mut out = Vec::with_capacity(2 * nb);
        for k in 0..nb {
            let qv: Vec<Dual> = (0..n)
                .map(|i| Dual::new(self.q[i], if i == 2 + k { 1.0 } else { 0.0 }))
                .collect();
            self.eom.mass_matrix_s(&qv, &mut dm, &mut ws);
            let mut rhs = DVector::<f64>::zeros(n + 2);
            for i in 0..n {
                for j in 0..n {
                    rhs[i] += dm[i * n + j].eps * (self.qd[j] - z[j]);
                }
                // (dJᵀ Λ)_i: the derivative of column i of J, dotted with Λ.
                e.iter_mut().for_each(|v| *v = Dual::cst(0.0));
                e[i] = Dual::cst(1.0);
                let v = self.eom.point_pva(self.body, self.local, &qv, &e, None)[1];
                rhs[i] += v[0].eps * lam[0] + v[1].eps * lam[1];
            }
            let v = self.eom.point_pva(self.body, self.local, &qv, &plus, None)[1];
            rhs[n] = -v[0].eps;
            rhs[n + 1] = -v[1].eps;
            out.push(self.lu.solve(&rhs).ok_or_else(|| singular(body, point))?);
        }
        for k in 0..nb {
            let mut rhs = DVector::<f64>::zeros(n + 2);
            for i in 0..n {
                rhs[i] = self.mm[i * n + 2 + k];
            }
            out.push(self.lu.solve(&rhs).ok_or_else(|| singular(body, point))?);
        }
        Ok(out)
    }
}

fn singular(body: &str, point: &str) -> ModelError {
    ModelError::Invalid {
        toml_path: "impact".into(),
        reason: format!("the impact system at {body}.{point} is singular"),
        line: 0,
    }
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
    Kkt::new(model, y, body, point)?.report(model, y, body, point)
}

/// [`plastic_impact`] and its exact Jacobian `∂(report.state)/∂y`, 2nb × 2nb row-major.
///
/// Columns follow `y = [θ, θ̇]` in `model`'s body order; rows follow `report.state`, the
/// re-rooted tree's `[θ, θ̇]` in its own body order, which is the same bodies in the same
/// order (re-rooting keeps the absolute angles and the body list, so its coordinate map is
/// the identity: the angle rows are the identity and the rate rows are those of q̇⁺). The
/// new pin's position depends on `y` too but is not part of the state: uniform gravity
/// makes the dynamics the same at every support point. The derivative is that of the
/// impact system itself, `dM/dq` and `dJ/dq` included (see [`plastic_impact_derivatives`]).
///
/// # Errors
/// As [`plastic_impact`].
pub fn plastic_impact_jacobian(
    model: &Model,
    y: &[f64],
    body: &str,
    point: &str,
) -> Result<(ImpactReport, Vec<f64>), ModelError> {
    let (r, d) = plastic_impact_derivatives(model, y, body, point)?;
    Ok((r, d.state))
}

/// [`plastic_impact`] with the exact derivatives of its state, impulse and release
/// velocity with respect to `y` ([`ImpactDerivatives`]).
///
/// # Errors
/// As [`plastic_impact`].
pub fn plastic_impact_derivatives(
    model: &Model,
    y: &[f64],
    body: &str,
    point: &str,
) -> Result<(ImpactReport, ImpactDerivatives), ModelError> {
    let kkt = Kkt::new(model, y, body, point)?;
    let report = kkt.report(model, y, body, point)?;
    let dz = kkt.tangents(body, point)?;
    let nb = model.bodies().len();
    let (m, n) = (2 * nb, nb + 2);
    let mut state = vec![0.0; m * m];
    let mut impulse = vec![0.0; 2 * m];
    let mut release_velocity = vec![0.0; 2 * m];
    for (c, d) in dz.iter().enumerate() {
        for i in 0..nb {
            state[(nb + i) * m + c] = d[2 + i];
        }
        for k in 0..2 {
            impulse[k * m + c] = d[n + k];
            release_velocity[k * m + c] = d[k];
        }
    }
    for i in 0..nb {
        state[i * m + i] = 1.0;
    }
    let d = ImpactDerivatives {
        state,
        impulse,
        release_velocity,
    };
    Ok((report, d))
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
    fn test_rod_impact_jacobian_matches_the_closed_form() {
        // ω⁺ = −ω/2 whatever θ (angular momentum about the tip): ∂ω⁺/∂θ = 0, ∂ω⁺/∂ω = −1/2.
        // Λ = −m v_tip⁻/4 with v_tip = L ω (cos θ, sin θ): ∂Λ_x/∂θ = m L ω sin θ / 4,
        // ∂Λ_y/∂ω = −m L sin θ / 4 (tolerance 1e-12: the closed form is exact).
        let m = Model::from_toml_str(ONE_ROD).unwrap();
        let (th, w) = (0.4, 1.5);
        let (_, d) = plastic_impact_derivatives(&m, &[th, w], "a", "tip").unwrap();
        let want = [1.0, 0.0, 0.0, -0.5];
        for (a, b) in d.state.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{:?} vs {want:?}", d.state);
        }
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(d.impulse[0], w * th.sin() / 4.0), "{:?}", d.impulse);
        assert!(close(d.impulse[3], -th.sin() / 4.0), "{:?}", d.impulse);
        // The tip's velocity is L ω (cos θ, sin θ) here (the closed form's premise).
        let (b, local) = m.find_point("a", "tip").unwrap();
        let v = Eom::new(&m).point(b, local, &[th], &[w], None, None).vel;
        assert!(
            close(v[0], w * th.cos()) && close(v[1], w * th.sin()),
            "{v:?}"
        );
        // And the derivative is that of `plastic_impact` (central differences, h = 1e-6,
        // to 1e-8: the map is smooth and the rod's entries are O(1)).
        let h = 1e-6;
        for c in 0..2 {
            let at = |s: f64| {
                let mut y = [th, w];
                y[c] += s * h;
                plastic_impact(&m, &y, "a", "tip").unwrap().state
            };
            let (p, q) = (at(1.0), at(-1.0));
            for r in 0..2 {
                let fd = (p[r] - q[r]) / (2.0 * h);
                assert!((d.state[r * 2 + c] - fd).abs() < 1e-8, "({r}, {c}): {fd}");
            }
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
