//! The wire form of a search, as written in a model file's `[search.NAME]` table.
//! (De)serialisable with serde; reading TOML is the caller's business. The checks that
//! need no model (ranges and the grid's axes) live here too.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::SearchError;

/// One unknown of a half-map.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct UnknownSpec {
    /// Name used in the start expressions.
    pub name: String,
    /// Scan range `[lo, hi]` (for the `unknowns` grid kind).
    #[serde(default)]
    pub range: Option<[f64; 2]>,
    /// Sign of this unknown in the mirror image of a solution (±1); solutions that are
    /// mirror images of each other are reported once. Default: +1 (no mirror identity).
    #[serde(default)]
    pub mirror: Option<f64>,
    /// Period of this unknown (e.g. 2π for an angle); copies are reported once.
    #[serde(default)]
    pub period: Option<f64>,
}

/// The symmetric start state: expressions of parameters and unknowns. Missing
/// coordinates start at 0.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    /// Body angles (rad), by body name (`x`, `y` for a floating root point).
    #[serde(default)]
    pub angles: BTreeMap<String, String>,
    /// Body rates (rad/s), by body name (`x`, `y` for a floating root point).
    #[serde(default)]
    pub rates: BTreeMap<String, String>,
}

/// Which sign changes of an event function count.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DirectionSpec {
    /// − to +.
    Rising,
    /// + to −.
    Falling,
    /// Either way.
    #[default]
    Either,
}

impl From<DirectionSpec> for gaitfind_dynamics::ode::Direction {
    fn from(d: DirectionSpec) -> Self {
        match d {
            DirectionSpec::Rising => Self::Rising,
            DirectionSpec::Falling => Self::Falling,
            DirectionSpec::Either => Self::Either,
        }
    }
}

/// The Poincaré section that ends the half-map.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SectionSpec {
    /// Event function (expression of state quantities); the section is where it crosses 0.
    pub event: String,
    /// Which crossings count.
    #[serde(default)]
    pub direction: DirectionSpec,
    /// Stop at the k-th qualifying crossing (k ≥ 1; default 1).
    #[serde(default = "one")]
    pub occurrence: usize,
    /// Give up if the section is not reached by this time (s; default 10).
    #[serde(default = "ten")]
    pub t_max: f64,
    /// Arming rule: an expression of state quantities; a crossing counts only where it is
    /// positive at the crossing (default: every crossing counts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub when: Option<String>,
}

fn one() -> usize {
    1
}
fn ten() -> f64 {
    10.0
}

/// How grid points map to unknowns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GridKind {
    /// A rectangular grid over the unknowns' ranges.
    #[default]
    Unknowns,
    /// Two rate unknowns in polar form: phase φ (tan φ = u₂/u₁) and start kinetic energy
    /// as a multiple of `energy_ref`.
    PhaseEnergy,
}

/// The scan grid.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// Grid kind.
    #[serde(default)]
    pub kind: GridKind,
    /// Points per axis (default 101 per axis).
    #[serde(default)]
    pub points: Option<Vec<usize>>,
    /// Phase range for `phase_energy` (rad; default [−π, π]).
    #[serde(default)]
    pub phase: Option<[f64; 2]>,
    /// Energy range for `phase_energy`, in units of `energy_ref` (default [0.01, 2]).
    #[serde(default)]
    pub energy: Option<[f64; 2]>,
}

/// Which point holds the tree during a phase.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseRootSpec {
    /// The root body.
    pub body: String,
    /// Its root point (default `origin`).
    #[serde(default = "origin")]
    pub point: String,
    /// `pinned` or `floating`.
    pub kind: PhaseRootKind,
    /// Pin position for `pinned` (m; default [0, 0]).
    #[serde(default)]
    pub at: Option<[f64; 2]>,
}

fn origin() -> String {
    "origin".into()
}

/// How a phase's root is held.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PhaseRootKind {
    /// Fixed at a point.
    Pinned,
    /// Free (flight).
    Floating,
}

/// One phase of a half-map: the tree as held in this phase, and the event that ends it.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseSpec {
    /// Name, for messages.
    #[serde(default)]
    pub name: Option<String>,
    /// The root in this phase (default: the model's own).
    #[serde(default)]
    pub root: Option<PhaseRootSpec>,
    /// Bodies removed in this phase (e.g. a massless arm after release).
    #[serde(default)]
    pub drop: Vec<String>,
    /// Bodies whose angles are held fixed in this phase (a wheel resting on two feet; their
    /// rates must be zero). Quantities such as `ddth_<body>` then give the acceleration the
    /// body would have if it were let go — `ddth_wheel` changing sign is the lift-off test.
    #[serde(default)]
    pub lock: Vec<String>,
    /// The event that ends the phase (every phase but the last; the last ends at the
    /// section). Its `t_max` is ignored.
    #[serde(default)]
    pub until: Option<SectionSpec>,
}

/// Where a search's touchdown happens.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TouchdownAt {
    /// At the end of the mirrored half.
    #[default]
    Mirror,
    /// At the section.
    Section,
}

/// The gait cycle for multi-step simulation: which points take turns as the pinned
/// contact, and the event at which the next one grabs.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StepsSpec {
    /// Contact points `body.point`, in the order they are used; the first is the model's
    /// pinned root.
    pub contacts: Vec<String>,
    /// The grab (touchdown) event; `{next}` stands for the next contact as `body_point`
    /// (e.g. `vy_{next}`), `{stance}` for the body of the current contact (in the event and
    /// its `when`).
    pub grab: SectionSpec,
    /// Crossings of the grab event earlier than this after a step's start are ignored
    /// (s; default 0): the event is armed only then, with the sign it has at that time.
    #[serde(default)]
    pub after: f64,
}

/// The plastic impact that ends a step map: the contact that strikes at the section.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ImpactSpec {
    /// The new contact point `body.point` (of the last phase's tree); the tree re-roots
    /// there, pinned, and the old root lets go.
    pub contact: String,
}

/// A whole search.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SearchSpec {
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The unknowns.
    pub unknowns: Vec<UnknownSpec>,
    /// The start state.
    pub start: StartSpec,
    /// Phases in order (default: one phase, the model as written). The state carries over
    /// between phases by body name; a floating root point takes the position and velocity
    /// it had in the previous phase.
    #[serde(default)]
    pub phases: Vec<PhaseSpec>,
    /// The section event (ends the last phase).
    pub section: SectionSpec,
    /// Conditions r(x) = 0 at the section state (a half-map; a step map has none).
    #[serde(default)]
    pub conditions: Vec<String>,
    /// A step map: the plastic impact at the section. The conditions are then
    /// P(x) − x = 0, with P the [`returns`](Self::returns) after the impact.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub impact: Option<ImpactSpec>,
    /// A step map's return values: one expression per unknown, in order, evaluated on the
    /// re-rooted tree just after the impact (its positions measured from the new contact).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub returns: Vec<String>,
    /// The scan grid.
    #[serde(default)]
    pub grid: GridSpec,
    /// Reference energy (an expression of parameters) for E/E_ref in reports and the
    /// `phase_energy` grid.
    #[serde(default)]
    pub energy_ref: Option<String>,
    /// Expression (at the section) for the handhold spacing / step length (m).
    #[serde(default)]
    pub spacing: Option<String>,
    /// Expressions whose smallest and largest values over the first phase are reported
    /// (e.g. a swing foot's height for scuffing, `fy_pin` for the stance normal force).
    #[serde(default)]
    pub watch: Vec<String>,
    /// Expressions reported at the start state (e.g. the lift-off foot's acceleration).
    #[serde(default)]
    pub at_start: Vec<String>,
    /// Integrator tolerance, relative and absolute (default 1e-10).
    #[serde(default)]
    pub tolerance: Option<f64>,
    /// Integration method, `"dopri5"`, `"dop853"` or `"radau5"` (implicit, for stiff
    /// couplings); default: the cheaper explicit one at the tolerance,
    /// [`Method::for_tolerance`](gaitfind_dynamics::ode::Method::for_tolerance) (DOP853 at
    /// 1e-7 and below, DOPRI5 above).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<gaitfind_dynamics::ode::Method>,
    /// The point (`body.point`, named in the last phase) that grabs or touches down at the
    /// end of the mirrored half: the report gives its height, velocity, acceleration and
    /// jerk there (a collisionless arrival has zero height and velocity).
    #[serde(default)]
    pub touchdown: Option<String>,
    /// Where the touchdown is: `mirror` (default: the end of the mirrored half, for gaits
    /// whose half-map starts at a contact change) or `section` (the section itself is the
    /// grab, as in continuous brachiation).
    #[serde(default)]
    pub touchdown_at: TouchdownAt,
    /// The gait cycle for `simulate --steps`.
    #[serde(default)]
    pub steps: Option<StepsSpec>,
    /// Newton starts taken from the solutions of other searches of the same model, in
    /// addition to the scan's sign-change cells.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub starts_from: Option<StartsFromSpec>,
}

/// Where a search takes Newton starts besides its scan: the end states of the solutions
/// of other searches of the same model (`starts_from = { searches = [...] }`), each read
/// into this search's unknowns where its start binds an unknown to a coordinate by name
/// (`start.rates = { support = "w1" }` reads `w1` from the support body's rate).
///
/// A gait seen from its other end is one use: a search that runs a family of states at
/// rest forward to this search's section ends where this search's gaits start, with the
/// rates reversed (`reverse_time = true`).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StartsFromSpec {
    /// The searches to solve first, each on its own default grid.
    pub searches: Vec<String>,
    /// Negate the rates of each end state (the other search runs this one's motion
    /// backwards in time).
    #[serde(default)]
    pub reverse_time: bool,
}

/// One axis of a search's grid: its range `[lo, hi]` and number of points.
pub(crate) type GridAxis = ([f64; 2], usize);

impl SearchSpec {
    /// The scan axes as (range, number of points): `None` when an `unknowns` grid lacks a
    /// range and `need_ranges` is false (such a search can still run from given starts).
    /// `place` makes the key of a message (`search.NAME.key`); `points` are the counts
    /// given on the command line (`--grid`), else the table's `grid.points`.
    ///
    /// # Errors
    /// [`SearchError::Invalid`] for a range that is empty or not finite, a missing range
    /// when `need_ranges`, fewer than 2 points on an axis, or counts that do not match the
    /// axes.
    pub(crate) fn grid_axes(
        &self,
        place: &dyn Fn(&str) -> String,
        points: Option<&[usize]>,
        need_ranges: bool,
    ) -> Result<Option<Vec<GridAxis>>, SearchError> {
        let (ranges, default_points): (Vec<[f64; 2]>, Vec<usize>) = match self.grid.kind {
            GridKind::Unknowns => {
                let mut v = Vec::new();
                for (i, u) in self.unknowns.iter().enumerate() {
                    match u.range {
                        Some(r) => v.push(finite_range(r, place(&format!("unknowns[{i}].range")))?),
                        None if need_ranges => {
                            return Err(SearchError::Invalid {
                                place: place("unknowns"),
                                reason: format!(
                                    "unknown `{}` needs a range = [lo, hi] to be scanned",
                                    u.name
                                ),
                            })
                        }
                        None => {}
                    }
                }
                let n = self.unknowns.len();
                (v, vec![if n == 1 { 401 } else { 101 }; n])
            }
            GridKind::PhaseEnergy => (
                vec![
                    finite_range(
                        self.grid
                            .phase
                            .unwrap_or([-std::f64::consts::PI, std::f64::consts::PI]),
                        place("grid.phase"),
                    )?,
                    finite_range(
                        self.grid.energy.unwrap_or([0.01, 2.0]),
                        place("grid.energy"),
                    )?,
                ],
                vec![181, 100],
            ),
        };
        let n_axes = default_points.len();
        let key = if points.is_some() {
            "--grid".to_string()
        } else {
            place("grid.points")
        };
        let pts: Vec<usize> = match points.or(self.grid.points.as_deref()) {
            None => default_points,
            Some([one]) => vec![*one; n_axes],
            Some(p) if p.len() == n_axes => p.to_vec(),
            Some(p) => {
                return Err(SearchError::Invalid {
                    place: key,
                    reason: format!(
                    "{} point counts for {n_axes} axes (give one count for all axes, or one per axis)",
                    p.len()
                ),
                })
            }
        };
        if let Some(p) = pts.iter().find(|&&p| p < 2) {
            return Err(SearchError::Invalid {
                place: key,
                reason: format!("every axis needs at least 2 points, one has {p}"),
            });
        }
        if ranges.len() < n_axes {
            return Ok(None);
        }
        Ok(Some(ranges.into_iter().zip(pts).collect()))
    }
}

/// `r` if it is a finite interval `[lo, hi]` with lo < hi; else an error at `key`.
pub(crate) fn finite_range(r: [f64; 2], key: String) -> Result<[f64; 2], SearchError> {
    if r[0].is_finite() && r[1].is_finite() && r[0] < r[1] {
        Ok(r)
    } else {
        Err(SearchError::Invalid {
            place: key,
            reason: format!("[{}, {}] must be finite with lo < hi", r[0], r[1]),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitfind_dynamics::ode::Method;

    const MINIMAL: &str = r#"
        unknowns = [{ name = "w", range = [-1, 1] }]
        start.rates = { a = "w" }
        section = { event = "dth_a", direction = "either", occurrence = 1, t_max = 5 }
        conditions = ["dth_a"]
    "#;

    #[test]
    fn test_method_key_is_optional_and_lower_case() {
        let s: SearchSpec = toml::from_str(MINIMAL).expect("valid");
        assert_eq!(s.method, None);
        let s: SearchSpec =
            toml::from_str(&format!("method = \"radau5\"\n{MINIMAL}")).expect("valid");
        assert_eq!(s.method, Some(Method::Radau5));
        let e = toml::from_str::<SearchSpec>(&format!("method = \"rk4\"\n{MINIMAL}"))
            .expect_err("unknown method");
        assert!(e.to_string().contains("radau5"), "{e}");
    }
}
