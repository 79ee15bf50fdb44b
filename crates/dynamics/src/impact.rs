//! Plastic impacts: a new contact point sticks, the old one lets go.
//!
//! The tree is treated as free during the impact. Held free at the new contact point, its
//! coordinates are `[x_c, y_c, θ]` and the contact's velocity Jacobian is `[I, 0]`, so the
//! impulsive equations `M (q̇⁺ − q̇⁻) = [Λ; 0]` with `q̇⁻ = [v⁻, θ̇⁻]` (`v⁻` the contact's
//! velocity just before) and `q̇⁺ = [0, 0, θ̇⁺]` split into
//!
//! ```text
//! M_θθ δ = M_θx v⁻,   θ̇⁺ = θ̇⁻ + δ,   Λ = −M_xx v⁻ + M_xθ δ
//! ```
//!
//! (generalized momentum is conserved except for the impulse `Λ` at the new contact, which
//! stops that point dead). This is the same map as the KKT system
//! `[M −Jᵀ; J 0] [q̇⁺; Λ] = [M q̇⁻; 0]` of the tree held free at its old root, but better
//! conditioned: a body whose own inertia is tiny (a light foot far from a heavy hip) has a
//! row of order its inertia in `M_θθ`, formed from products, where the KKT system of the old
//! root would find it as the difference of two terms of order one. The energy lost is the
//! kinetic energy of the jump `[−v⁻, δ]` (the impulse does no work after it); for a
//! collisionless arrival (`v⁻ = 0`) it is zero.
//!
//! [`plastic_impact_jacobian`] differentiates the whole map exactly: `M`, `M_θx` and `v⁻`
//! carry dual numbers, and `M_θθ dδ = d(M_θx v⁻) − dM_θθ δ` reuses the one factorisation.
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

/// The derivatives of an impact along one state entry.
struct Tangent {
    /// Of `θ̇⁺`.
    rates: Vec<f64>,
    /// Of `Λ`.
    impulse: [f64; 2],
    /// Of the old contact's release velocity.
    release: [f64; 2],
}

/// The impact of one contact, solved once in the coordinates of the tree held free at the
/// new contact.
struct AtContact {
    /// The tree before, pinned at its old root (for the contact point's velocity).
    old: Eom,
    /// The tree held free at the new contact: coordinates `[x_c, y_c, θ]`.
    free: Model,
    free_eom: Eom,
    /// The contact body and point in `old`.
    body: usize,
    local: Vec2,
    /// The angles and the rates `θ̇⁻` before.
    theta: Vec<f64>,
    rates: Vec<f64>,
    /// The contact point's position and velocity `v⁻` just before.
    pos: Vec2,
    v: Vec2,
    /// `M(q)` of `free`, row-major, (nb + 2)².
    mm: Vec<f64>,
    /// The factorised angle block `M_θθ` of `mm`.
    lu: LU<f64, Dyn, Dyn>,
    /// The rate jump `δ = θ̇⁺ − θ̇⁻`.
    delta: Vec<f64>,
}

impl AtContact {
    /// Solves the impact of `model` (pinned) at `y` for a contact at `body.point`.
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
        let old = Eom::new(model);
        let (b, local) = model
            .find_point(body, point)
            .ok_or_else(|| ModelError::UnknownPoint {
                body: body.into(),
                point: point.into(),
                known: String::new(),
                toml_path: "impact".into(),
                line: 0,
            })?;
        let (theta, rates) = (y[..nb].to_vec(), y[nb..].to_vec());
        let before = old.point(b, local, &theta, &rates, None, None);
        let free = model.rerooted(body, point, Root::Floating, &[])?;
        let free_eom = Eom::new(&free);
        let n = nb + 2;
        let mut q = vec![0.0; 2];
        q.extend_from_slice(&theta);
        let mut mm = vec![0.0; n * n];
        free_eom.mass_matrix_to(&q, &mut mm, &mut free_eom.workspace());
        let lu = DMatrix::<f64>::from_fn(nb, nb, |i, j| mm[(2 + i) * n + 2 + j]).lu();
        let v = before.vel;
        let rhs = DVector::<f64>::from_fn(nb, |i, _| {
            mm[(2 + i) * n] * v[0] + mm[(2 + i) * n + 1] * v[1]
        });
        let delta = lu.solve(&rhs).ok_or_else(|| singular(body, point))?;
        Ok(Self {
            old,
            free,
            free_eom,
            body: b,
            local,
            theta,
            rates,
            pos: before.pos,
            v,
            mm,
            lu,
            delta: delta.iter().copied().collect(),
        })
    }

    /// The report of the impact, the tree re-rooted (pinned) at the contact.
    fn report(&self) -> ImpactReport {
        let (nb, n) = (self.theta.len(), self.theta.len() + 2);
        let mm = &self.mm;
        let plus: Vec<f64> = (0..nb).map(|i| self.rates[i] + self.delta[i]).collect();
        // The velocity jump [−v⁻, δ] of the free tree: the impulse is M times it, and the
        // energy lost is the kinetic energy of the jump (the impulse does no work after).
        let jump: Vec<f64> = [-self.v[0], -self.v[1]]
            .into_iter()
            .chain(self.delta.iter().copied())
            .collect();
        let row = |i: usize| (0..n).map(|j| mm[i * n + j] * jump[j]).sum::<f64>();
        let energy_loss = 0.5 * (0..n).map(|i| jump[i] * row(i)).sum::<f64>();
        let after = self
            .old
            .point(self.body, self.local, &self.theta, &plus, None, None);
        let mut state = self.theta.clone();
        state.extend_from_slice(&plus);
        ImpactReport {
            model: self.free.with_root(Root::Pinned { at: self.pos }),
            state,
            energy_loss,
            contact_speed: self.v[0].hypot(self.v[1]),
            impulse: [row(0), row(1)],
            // The old root point moves so that the contact stays at rest.
            release_velocity: [-after.vel[0], -after.vel[1]],
        }
    }

    /// For every state entry `c` (angles, then rates): the derivatives of `θ̇⁺`, `Λ` and the
    /// release velocity, from dual numbers through `M(q)` and the contact's velocity, and
    /// `M_θθ dδ = d(M_θx v⁻) − dM_θθ δ` with the one factorisation.
    fn tangents(&self, body: &str, point: &str) -> Result<Vec<Tangent>, ModelError> {
        let (nb, n) = (self.theta.len(), self.theta.len() + 2);
        let mut ws = self.free_eom.workspace::<Dual>();
        let mut dm = vec![Dual::cst(0.0); n * n];
        let mut out = Vec::with_capacity(2 * nb);
        for c in 0..2 * nb {
            let seed = |k: usize, x: f64| Dual::new(x, if k == c { 1.0 } else { 0.0 });
            let th: Vec<Dual> = (0..nb).map(|k| seed(k, self.theta[k])).collect();
            let w: Vec<Dual> = (0..nb).map(|k| seed(nb + k, self.rates[k])).collect();
            let v = self.old.point_pva(self.body, self.local, &th, &w, None)[1];
            let mut q = vec![Dual::cst(0.0); 2];
            q.extend_from_slice(&th);
            self.free_eom.mass_matrix_s(&q, &mut dm, &mut ws);
            let rhs = DVector::<f64>::from_fn(nb, |i, _| {
                let r = 2 + i;
                let b = dm[r * n] * v[0] + dm[r * n + 1] * v[1];
                b.eps
                    - (0..nb)
                        .map(|j| dm[r * n + 2 + j].eps * self.delta[j])
                        .sum::<f64>()
            });
            let dd = self.lu.solve(&rhs).ok_or_else(|| singular(body, point))?;
            let delta: Vec<Dual> = (0..nb).map(|i| Dual::new(self.delta[i], dd[i])).collect();
            let plus: Vec<Dual> = (0..nb).map(|i| w[i] + delta[i]).collect();
            let imp = |k: usize| {
                let mut s = -(dm[k * n] * v[0] + dm[k * n + 1] * v[1]);
                for j in 0..nb {
                    s += dm[k * n + 2 + j] * delta[j];
                }
                s.eps
            };
            let after = self.old.point_pva(self.body, self.local, &th, &plus, None)[1];
            out.push(Tangent {
                rates: plus.iter().map(|p| p.eps).collect(),
                impulse: [imp(0), imp(1)],
                release: [-after[0].eps, -after[1].eps],
            });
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
    Ok(AtContact::new(model, y, body, point)?.report())
}

/// [`plastic_impact`] and its exact Jacobian `∂(report.state)/∂y`, 2nb × 2nb row-major.
///
/// Columns follow `y = [θ, θ̇]` in `model`'s body order; rows follow `report.state`, the
/// re-rooted tree's `[θ, θ̇]` in its own body order, which is the same bodies in the same
/// order (re-rooting keeps the absolute angles and the body list, so its coordinate map is
/// the identity: the angle rows are the identity and the rate rows are those of q̇⁺). The
/// new pin's position depends on `y` too but is not part of the state: uniform gravity
/// makes the dynamics the same at every support point. The derivative is that of the
/// impact system itself, the configuration dependence of the mass matrix included (see
/// [`plastic_impact_derivatives`]).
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
    let imp = AtContact::new(model, y, body, point)?;
    let report = imp.report();
    let nb = model.bodies().len();
    let m = 2 * nb;
    let mut state = vec![0.0; m * m];
    let mut impulse = vec![0.0; 2 * m];
    let mut release_velocity = vec![0.0; 2 * m];
    for (c, t) in imp.tangents(body, point)?.into_iter().enumerate() {
        for (i, d) in t.rates.iter().enumerate() {
            state[(nb + i) * m + c] = *d;
        }
        for k in 0..2 {
            impulse[k * m + c] = t.impulse[k];
            release_velocity[k * m + c] = t.release[k];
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

    /// Two massless legs of length 1 with a unit hip mass and a foot mass `beta` at each
    /// foot, pinned at foot `a.foot` (the simplest walker's mass distribution).
    fn light_feet(beta: f64) -> String {
        format!(
            r#"
name = "light_feet"
[root]
body = "a"
kind = "pinned"
point = "foot"
[[body]]
name = "a"
mass = {m}
com = {c}
inertia = {i}
points = {{ hip = 0, foot = 1 }}
[[body]]
name = "b"
parent = "a"
joint = "hip"
mass = {beta}
com = 1
inertia = 0
points = {{ foot = 1 }}
"#,
            m = 1.0 + beta,
            c = beta / (1.0 + beta),
            i = beta / (1.0 + beta),
        )
    }

    #[test]
    fn test_light_feet_impact_is_smooth_and_has_the_massless_limit() {
        // Held free at its old root, the tree finds the light old stance foot's rate as a
        // difference of order-one terms, with rounding that grows like 1/beta. Held free at
        // the new contact, the map is smooth: its exact derivative agrees with central
        // differences (h = 1e-6) to 1e-7 of the largest entry, for every beta.
        for beta in [1e-3, 1e-6, 1e-9] {
            let m = Model::from_toml_str(&light_feet(beta)).unwrap();
            let y = [-0.2, 0.2, -0.2, -0.18];
            let (r, d) = plastic_impact_derivatives(&m, &y, "b", "foot").unwrap();
            let h = 1e-6;
            let mut err = 0.0f64;
            for c in 0..4 {
                let at = |s: f64| {
                    let mut z = y;
                    z[c] += s * h;
                    plastic_impact(&m, &z, "b", "foot").unwrap().state
                };
                let (p, q) = (at(1.0), at(-1.0));
                for row in 0..4 {
                    let fd = (p[row] - q[row]) / (2.0 * h);
                    err = err.max((d.state[row * 4 + c] - fd).abs());
                }
            }
            let scale = d.state.iter().fold(1.0f64, |s, v| s.max(v.abs()));
            assert!(err < 1e-7 * scale, "beta = {beta}: |D - D_fd| = {err:e}");
            // The β → 0 limit (physics.md §10): the new stance rate is cos 2θ times the
            // old one, to O(β).
            let want = (2.0 * y[0]).cos() * y[2];
            assert!(
                (r.state[3] - want).abs() < 10.0 * beta,
                "beta = {beta}: {:?}",
                r.state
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
