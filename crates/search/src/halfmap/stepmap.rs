//! Step maps: a search with an `impact` table. The run from the section coordinates just
//! after one impact (the unknowns) through the phases to the section ends in a plastic
//! impact at the new contact; the tree re-roots there and the `returns` expressions give
//! the section coordinates just after the impact, P(x). The conditions are P(x) − x = 0
//! (n conditions for n unknowns, no mirror half).
//!
//! The Jacobian is exact: the variational columns at the section (with the section time's
//! correction, as for a half-map), the impact's Jacobian DΔ, and the returns'
//! directional derivatives on the re-rooted tree:
//!
//! ```text
//! dP/dx = ∇ret · DΔ · dy⁻/dx + ∂ret/∂t · dt*/dx + ∂ret/∂x,      dr/dx = dP/dx − I
//! ```
//!
//! The gait's multipliers are the eigenvalues of dP/dx at the fixed point. An impact is a
//! real one only when the new contact pushes (normal impulse ≥ 0) and the old contact
//! leaves the ground (normal velocity ≥ 0 just after); [`ImpactCheck`] says which.

use std::sync::Arc;

use gaitfind_dynamics::{plastic_impact, plastic_impact_jacobian, Eom, ImpactReport, Model, Root};

use super::model::{ModelHalfMap, StepMap};
use super::problem::{Crossing, HalfMap, PointFailure};
use super::workspace::HalfMapWorkspace;
use crate::error::SearchError;
use crate::floquet::Floquet;
use crate::quantity::{Compiled, Inputs, Scope};
use crate::spec::SearchSpec;

impl StepMap {
    /// The conditions as text: `(return) - unknown`.
    pub(crate) fn condition_texts(&self, unknowns: &[String]) -> Vec<String> {
        self.returns
            .iter()
            .zip(unknowns)
            .map(|(c, u)| format!("({}) - {u}", c.text()))
            .collect()
    }

    /// The compiled return expressions.
    pub(crate) fn returns(&self) -> &[Compiled] {
        &self.returns
    }

    /// The new contact as `body.point`.
    pub(crate) fn contact(&self) -> String {
        format!("{}.{}", self.body, self.point)
    }

    fn impact(&self, y: &[f64]) -> Result<ImpactReport, PointFailure> {
        plastic_impact(&self.before, y, &self.body, &self.point).map_err(|e| PointFailure::Impact {
            reason: e.to_string(),
        })
    }
}

/// The `impact` and `returns` of search `name` (a step map), compiled against the last
/// phase's tree `last`; `None` for a half-map.
///
/// # Errors
/// [`SearchError::Invalid`] naming the key: `conditions` in a step map, `returns` without
/// `impact` or not one per unknown, a contact that is not a point of the last phase's
/// tree, a last phase that is not pinned; any expression error of `returns`.
pub(super) fn compile(
    name: &str,
    spec: &SearchSpec,
    last: &Model,
    unknowns: &[String],
) -> Result<Option<StepMap>, SearchError> {
    let bad = |key: &str, reason: String| SearchError::Invalid {
        place: format!("search.{name}.{key}"),
        reason,
    };
    let Some(imp) = &spec.impact else {
        if !spec.returns.is_empty() {
            return Err(bad(
                "returns",
                "`returns` belongs to a step map, which needs an `impact` table".into(),
            ));
        }
        return Ok(None);
    };
    if !spec.conditions.is_empty() {
        return Err(bad(
            "conditions",
            "a step map (a search with `impact`) has no `conditions`: its conditions are \
             P(x) - x = 0, with P given by `returns`"
                .into(),
        ));
    }
    if spec.returns.len() != unknowns.len() {
        return Err(bad(
            "returns",
            format!(
                "a step map needs one return expression per unknown ({}), has {}",
                unknowns.len(),
                spec.returns.len()
            ),
        ));
    }
    let (body, point) = imp.contact.split_once('.').ok_or_else(|| {
        bad(
            "impact.contact",
            format!("`{}`: expected body.point", imp.contact),
        )
    })?;
    if last.find_point(body, point).is_none() {
        return Err(bad(
            "impact.contact",
            format!(
                "`{}` is not a point of the tree at the section",
                imp.contact
            ),
        ));
    }
    if !matches!(last.root(), Root::Pinned { .. }) {
        return Err(bad(
            "impact",
            "a plastic impact needs the tree pinned at the section (the last phase's root \
             is floating)"
                .into(),
        ));
    }
    let after = last
        .rerooted(body, point, Root::Pinned { at: [0.0, 0.0] }, &[])
        .map_err(|e| bad("impact.contact", e.to_string()))?;
    let returns = spec
        .returns
        .iter()
        .enumerate()
        .map(|(i, t)| {
            Compiled::new(
                &after,
                unknowns,
                t,
                Scope::State,
                &format!("search.{name}.returns[{i}]"),
            )
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Some(StepMap {
        body: body.to_string(),
        point: point.to_string(),
        before: last.clone(),
        after_eom: Arc::new(Eom::new(&after)),
        returns,
    }))
}

/// The impact at a step map's section, checked: the new contact must push and the old
/// one must leave the ground (the ground's normal is +y in the model's frame).
#[derive(Debug, Clone, PartialEq)]
pub struct ImpactCheck {
    /// The new contact, `body.point`.
    pub contact: String,
    /// The impulse of the new contact (N·s, model frame x and y).
    pub impulse: [f64; 2],
    /// The old contact's velocity just after the impact (m/s, model frame x and y).
    pub release_velocity: [f64; 2],
    /// Kinetic energy lost in the impact (J).
    pub energy_loss: f64,
    /// Speed of the new contact just before the impact (m/s).
    pub contact_speed: f64,
}

impl ImpactCheck {
    /// The normal impulse (N·s): negative means the ground would have to pull.
    pub fn normal_impulse(&self) -> f64 {
        self.impulse[1]
    }

    /// The old contact's normal velocity just after the impact (m/s): negative means the
    /// old foot would move into the ground instead of leaving it.
    pub fn release_normal_velocity(&self) -> f64 {
        self.release_velocity[1]
    }

    /// Returns true if and only if the impact is a real one: the new contact pushes and
    /// the old one leaves (both normal components ≥ 0).
    pub fn admissible(&self) -> bool {
        self.normal_impulse() >= 0.0 && self.release_normal_velocity() >= 0.0
    }

    /// Why the impact is not a real one, in words with the numbers (`None` if it is).
    pub fn refusal(&self) -> Option<String> {
        let mut why = Vec::new();
        if !(self.normal_impulse() >= 0.0) {
            why.push(format!(
                "the ground would pull on {} (normal impulse {:.6e} N s)",
                self.contact,
                self.normal_impulse()
            ));
        }
        if !(self.release_normal_velocity() >= 0.0) {
            why.push(format!(
                "the old contact would not leave the ground (normal velocity {:.6e} m/s after the impact)",
                self.release_normal_velocity()
            ));
        }
        (!why.is_empty()).then(|| why.join("; "))
    }
}

impl ModelHalfMap {
    /// The step map's conditions `P(x) − x` at the section state of the last run.
    pub(super) fn step_residuals(
        &self,
        st: &StepMap,
        t: f64,
        x: &[f64],
        r: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<(), PointFailure> {
        let imp = st.impact(&ws.end)?;
        self.returns_to(st, t, x, &imp.state, r, ws)
    }

    /// `returns_i(y⁺) − x_i` into `r`, for the state `after` of the re-rooted tree.
    fn returns_to(
        &self,
        st: &StepMap,
        t: f64,
        x: &[f64],
        after: &[f64],
        r: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<(), PointFailure> {
        let eom = &st.after_eom;
        let n = eom.n_coords();
        let qdd = if st.returns.iter().any(Compiled::needs_accel) {
            let (q, qd) = after.split_at(n);
            eom.qdd_to(q, qd, &mut ws.qdd[..n], &mut ws.wsf)
                .map_err(|e| PointFailure::Impact {
                    reason: e.to_string(),
                })?;
            Some(&ws.qdd[..n])
        } else {
            None
        };
        let inp = Inputs {
            t,
            x,
            y: after,
            qdd,
        };
        for (i, c) in st.returns.iter().enumerate() {
            r[i] = c.eval(eom, &inp, &mut ws.buf) - x[i];
            if !r[i].is_finite() {
                return Err(PointFailure::NonFiniteResidual { index: i });
            }
        }
        Ok(())
    }

    /// The step map's Jacobian `jac` (n×n, row-major) of `P(x) − x` from the section
    /// state's derivatives `tangents` (one column per unknown, the section time's
    /// correction included) and the section time's derivatives `dt`.
    pub(super) fn step_jacobian(
        &self,
        st: &StepMap,
        t: f64,
        x: &[f64],
        dt: &[f64],
        jac: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<(), PointFailure> {
        let nu = x.len();
        let d = ws.end.len();
        let (imp, dd) = impact_jacobian(st, &ws.end)?;
        let tangents = std::mem::take(&mut ws.tangents);
        let mut dplus = vec![0.0; d];
        let mut out = Ok(());
        'cols: for col in 0..nu {
            let tan = &tangents[col];
            for (i, v) in dplus.iter_mut().enumerate() {
                *v = (0..d).map(|j| dd[i * d + j] * tan[j]).sum();
            }
            for (i, c) in st.returns.iter().enumerate() {
                let di = self.derivative_on(
                    &st.after_eom,
                    c,
                    t,
                    x,
                    &imp.state,
                    &dplus,
                    dt[col],
                    Some(col),
                    ws,
                );
                match di {
                    Ok(v) => jac[i * nu + col] = v - if i == col { 1.0 } else { 0.0 },
                    Err(e) => {
                        out = Err(e);
                        break 'cols;
                    }
                }
            }
        }
        ws.tangents = tangents;
        out
    }

    /// The impact at the section of the run at `x`, checked (`None` for a half-map).
    ///
    /// # Errors
    /// As [`HalfMap::eval`].
    pub fn impact_check(&self, x: &[f64]) -> Option<Result<ImpactCheck, PointFailure>> {
        let st = self.step.as_ref()?;
        let mut ws = self.workspace();
        Some(self.run(x, &mut ws).and_then(|_| {
            let imp = st.impact(&ws.end)?;
            Ok(ImpactCheck {
                contact: st.contact(),
                impulse: imp.impulse,
                release_velocity: imp.release_velocity,
                energy_loss: imp.energy_loss,
                contact_speed: imp.contact_speed,
            })
        }))
    }

    /// The state `[q, q̇]` of the re-rooted tree just after the impact of the run at `x`
    /// (`None` for a half-map).
    ///
    /// # Errors
    /// As [`HalfMap::eval`].
    pub fn state_after_impact(&self, x: &[f64]) -> Option<Result<Vec<f64>, PointFailure>> {
        let st = self.step.as_ref()?;
        let mut ws = self.workspace();
        Some(
            self.run(x, &mut ws)
                .and_then(|_| Ok(st.impact(&ws.end)?.state)),
        )
    }

    /// The multipliers of the step map at `x`: the eigenvalues of ∂P/∂x = ∂r/∂x + I.
    pub(super) fn step_floquet(
        &self,
        st: &StepMap,
        x: &[f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Floquet, PointFailure> {
        let n = self.n_unknowns();
        let mut r = vec![0.0; n];
        let mut jac = vec![0.0; n * n];
        let _: Crossing = self.jacobian_to(x, &mut r, &mut jac, ws)?;
        for i in 0..n {
            jac[i * n + i] += 1.0;
        }
        let rule = format!(
            "step map: the section coordinates ({}) just after one impact at {} to those just after the next",
            self.unknown_names.join(", "),
            st.contact()
        );
        Floquet::from_jacobian(&jac, n, rule).map_err(|reason| PointFailure::Impact { reason })
    }
}

/// The impact at the state `y` (of the tree at the section) and its exact Jacobian DΔ
/// (2n×2n, row-major): ∂(state after, re-rooted tree)/∂(state before).
fn impact_jacobian(st: &StepMap, y: &[f64]) -> Result<(ImpactReport, Vec<f64>), PointFailure> {
    plastic_impact_jacobian(&st.before, y, &st.body, &st.point).map_err(|e| PointFailure::Impact {
        reason: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(impulse: f64, release: f64) -> ImpactCheck {
        ImpactCheck {
            contact: "swing.foot".into(),
            impulse: [0.3, impulse],
            release_velocity: [0.1, release],
            energy_loss: 0.01,
            contact_speed: 0.2,
        }
    }

    #[test]
    fn an_impact_that_pulls_or_keeps_the_old_foot_down_is_refused_with_its_numbers() {
        assert!(check(1.0, 0.5).admissible() && check(1.0, 0.5).refusal().is_none());
        let pull = check(-0.25, 0.5);
        assert!(!pull.admissible());
        assert!(
            pull.refusal().unwrap().contains("-2.5"),
            "{:?}",
            pull.refusal()
        );
        let stuck = check(1.0, -0.125);
        assert!(!stuck.admissible());
        assert!(
            stuck.refusal().unwrap().contains("-1.25"),
            "{:?}",
            stuck.refusal()
        );
        assert!(!check(f64::NAN, 1.0).admissible());
    }
}
