//! What a half-map is: the [`HalfMap`] trait (a root-finding problem r(x) = 0 defined by
//! integrating a model), where a run ended ([`Crossing`]), why a point has no value
//! ([`PointFailure`]), and which integrator tolerances a search accepts.

use gaitfind_dynamics::ode::IntegrateError;

/// Where a half-map ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// Section time (s): the half period of the gait.
    pub t: f64,
}

/// Why a half-map could not be evaluated at a point. Recorded, not fatal.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PointFailure {
    /// The section event did not occur before `t_max`.
    #[error("section event not reached before t = {t_max} s")]
    EventNotFound {
        /// The time limit (s).
        t_max: f64,
    },
    /// The event that ends phase `phase` (counted from 0; the last phase ends at the
    /// section) cannot occur: at the phase's start the energy is too low for the tree ever
    /// to reach a state where the event function vanishes (the phase's tree is pinned and
    /// gains no energy, and the event function is affine in angles and point positions).
    /// Integrating on would have ended at `t_max` without it.
    #[error("the event that ends phase {phase} cannot occur: the energy at the phase's start cannot reach it")]
    ExitUnreachable {
        /// The phase, counted from 0.
        phase: usize,
    },
    /// [`HalfMap::eval_until`] gave up: the integration passed `t_limit` without reaching
    /// the section, so the section (if any) comes later.
    #[error("section not reached by t = {t_limit} s, the time limit of this evaluation")]
    TooLate {
        /// The evaluation's time limit (s).
        t_limit: f64,
    },
    /// The integrator failed.
    #[error("integration failed: {0}")]
    Integration(#[from] IntegrateError),
    /// The start state is not finite.
    #[error("start state is not finite (coordinate {coord})")]
    NonFiniteStart {
        /// The coordinate index.
        coord: usize,
    },
    /// A residual is NaN.
    #[error("condition {index} is not finite at the section")]
    NonFiniteResidual {
        /// The condition index.
        index: usize,
    },
    /// The grid point has no unknowns (e.g. zero kinetic energy direction).
    #[error("grid point does not map to unknowns: {reason}")]
    Grid {
        /// Why.
        reason: &'static str,
    },
    /// The section is crossed tangentially, so the Jacobian is undefined.
    #[error("the section is crossed tangentially (dg/dt = {rate:e})")]
    TangentialCrossing {
        /// The event function's time derivative.
        rate: f64,
    },
    /// A failure read back from a file (a checkpoint or a shard of a scan): its message
    /// as it was first reported.
    #[error("{0}")]
    Recorded(String),
    /// A step map's impact at the section failed (a singular impact system), or its
    /// linearisation has no multipliers.
    #[error("impact at the section: {reason}")]
    Impact {
        /// Why.
        reason: String,
    },
    /// The multipliers of the gait's cycle could not be computed.
    #[error("Floquet multipliers: {reason}")]
    Floquet {
        /// Why.
        reason: String,
    },
    /// A slice passed to the map has the wrong length.
    #[error("`{what}` has {found} entries, expected {expected}")]
    DimensionMismatch {
        /// Which argument (`x`, `r`, `jac`, `y0`).
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Found length.
        found: usize,
    },
}

/// The kinds of [`PointFailure`] ([`PointFailure::kind`]), with the start of the message
/// each prints, by which a [`PointFailure::Recorded`] is told apart.
const KINDS: [(&str, &str); 11] = [
    ("no_section", "section event not reached before"),
    ("exit_unreachable", "the event that ends phase "),
    ("too_late", "section not reached by t = "),
    ("integration", "integration failed: "),
    ("non_finite_start", "start state is not finite"),
    ("non_finite_residual", "condition "),
    ("grid", "grid point does not map to unknowns: "),
    ("tangential", "the section is crossed tangentially"),
    ("impact", "impact at the section: "),
    ("floquet", "Floquet multipliers: "),
    ("dimension", "`"),
];

impl PointFailure {
    /// A short name of the failure's kind, for counting failures by kind: `no_section`
    /// (no section before `t_max`), `exit_unreachable`, `too_late`, `integration`,
    /// `non_finite_start`, `non_finite_residual`, `grid`, `tangential`, `impact`,
    /// `floquet` or `dimension`. A failure read back from a file
    /// ([`Recorded`](Self::Recorded)) has the kind its message was printed from, or
    /// `other` for a message no kind prints.
    pub fn kind(&self) -> &'static str {
        let k = match self {
            Self::EventNotFound { .. } => 0,
            Self::ExitUnreachable { .. } => 1,
            Self::TooLate { .. } => 2,
            Self::Integration(_) => 3,
            Self::NonFiniteStart { .. } => 4,
            Self::NonFiniteResidual { .. } => 5,
            Self::Grid { .. } => 6,
            Self::TangentialCrossing { .. } => 7,
            Self::Impact { .. } => 8,
            Self::Floquet { .. } => 9,
            Self::DimensionMismatch { .. } => 10,
            Self::Recorded(msg) => {
                return KINDS
                    .iter()
                    .find(|(_, start)| msg.starts_with(start))
                    .map_or("other", |(kind, _)| kind);
            }
        };
        KINDS[k].0
    }
}

/// Err unless `found == expected`.
pub(super) fn check_len(
    what: &'static str,
    expected: usize,
    found: usize,
) -> Result<(), PointFailure> {
    if found == expected {
        Ok(())
    } else {
        Err(PointFailure::DimensionMismatch {
            what,
            expected,
            found,
        })
    }
}

/// The smallest integrator tolerance (relative = absolute) a search accepts: 100 ε ≈
/// 2.2e-14, with ε = 2.2e-16 the spacing of doubles at 1.
///
/// A step's result is rounded to about ε·|y| however small the step, so a tolerance
/// within a few ε cannot be verified by the error estimate: the step size shrinks until the
/// step limit or an underflow ends every run (1e-30 fails at every point after 100 000
/// steps). Hairer's RADAU5 refuses `rtol ≤ 10·UROUND`; the convergence test
/// ([`SearchOptions::convergence_test`](crate::SearchOptions)) re-solves at a tenth of the
/// tolerance, which at this floor is 10 ε, at that limit.
pub const MIN_TOLERANCE: f64 = 100.0 * f64::EPSILON;

/// Why `tol` is not an integrator tolerance a search accepts (in [[`MIN_TOLERANCE`], 1)),
/// or `None` if it is one.
pub fn tolerance_problem(tol: f64) -> Option<String> {
    if !(tol.is_finite() && tol > 0.0 && tol < 1.0) {
        Some(format!("must be in (0, 1), is {tol}"))
    } else if tol < MIN_TOLERANCE {
        Some(format!(
            "{tol:e} is below {MIN_TOLERANCE:.1e} (100 x the double-precision epsilon), which double precision cannot meet"
        ))
    } else {
        None
    }
}

/// Returns true if and only if the integrators take `tol` (finite and positive).
pub(super) fn usable(tol: f64) -> bool {
    tol.is_finite() && tol > 0.0
}

/// A root-finding problem r(x) = 0 defined by integrating a model.
pub trait HalfMap: Sync {
    /// Per-thread scratch: integrators and buffers.
    type Workspace: Send;
    /// Number of unknowns n.
    fn n_unknowns(&self) -> usize;
    /// Number of conditions m ≤ n.
    fn n_conditions(&self) -> usize;
    /// A fresh workspace.
    fn workspace(&self) -> Self::Workspace;
    /// Residuals `r` (length m) at `x` (length n).
    ///
    /// # Errors
    /// A [`PointFailure`] saying why this point has no value.
    fn eval(
        &self,
        x: &[f64],
        r: &mut [f64],
        ws: &mut Self::Workspace,
    ) -> Result<Crossing, PointFailure>;
    /// [`eval`](HalfMap::eval) at two points, `r[j]` the residuals at `x[j]`: the results
    /// are those of two calls, bit for bit, but a map may compute both at once
    /// ([`ModelHalfMap`](super::ModelHalfMap) integrates them side by side). What the workspace holds afterwards
    /// (a last run's state or counters) is unspecified.
    fn eval2(
        &self,
        x: [&[f64]; 2],
        r: [&mut [f64]; 2],
        ws: &mut Self::Workspace,
    ) -> [Result<Crossing, PointFailure>; 2] {
        let [r0, r1] = r;
        [self.eval(x[0], r0, ws), self.eval(x[1], r1, ws)]
    }
    /// [`eval`](HalfMap::eval) that may give up with [`PointFailure::TooLate`] once its
    /// integration has passed `t_limit` (s) without reaching the section, i.e. only when the
    /// section time would exceed `t_limit`. An evaluation it does not give up is `eval`'s,
    /// bit for bit. Newton's trial steps call it ([`Newton::trial_time_factor`](crate::Newton::trial_time_factor)) so that
    /// a trial far from the iterate, which would mostly integrate to the section's `t_max`
    /// and be rejected, costs less. The default never gives up.
    ///
    /// # Errors
    /// As [`HalfMap::eval`], and [`PointFailure::TooLate`].
    fn eval_until(
        &self,
        x: &[f64],
        r: &mut [f64],
        ws: &mut Self::Workspace,
        t_limit: f64,
    ) -> Result<Crossing, PointFailure> {
        let _ = t_limit;
        self.eval(x, r, ws)
    }
    /// The length scale of unknown `i` that bounds Newton's steps in it
    /// ([`Newton::max_step`](crate::Newton::max_step)): the width of the range a search
    /// scans it over. Infinite (the default) where there is none: the step is not limited.
    fn step_scale(&self, i: usize) -> f64 {
        let _ = i;
        f64::INFINITY
    }
    /// How many points a scan hands to the map at once: 2 ([`eval2`](HalfMap::eval2), the
    /// default) or 4 ([`eval4`](HalfMap::eval4)).
    fn lanes(&self) -> usize {
        2
    }
    /// [`eval`](HalfMap::eval) at four points, `r[j]` the residuals at `x[j]`: the results
    /// are those of four calls, bit for bit (by default two calls of
    /// [`eval2`](HalfMap::eval2)). What the workspace holds afterwards is unspecified.
    fn eval4(
        &self,
        x: [&[f64]; 4],
        r: [&mut [f64]; 4],
        ws: &mut Self::Workspace,
    ) -> [Result<Crossing, PointFailure>; 4] {
        let [r0, r1, r2, r3] = r;
        let [a, b] = self.eval2([x[0], x[1]], [r0, r1], ws);
        let [c, d] = self.eval2([x[2], x[3]], [r2, r3], ws);
        [a, b, c, d]
    }
    /// How many points a scan hands to [`eval_many`](HalfMap::eval_many) at once: by
    /// default [`lanes`](HalfMap::lanes). A map that keeps its lanes busy across points
    /// ([`ModelHalfMap`](super::ModelHalfMap)) takes more.
    fn batch(&self) -> usize {
        self.lanes()
    }
    /// [`eval`](HalfMap::eval) at every point `x[i]`, the residuals into `r[i]`: the
    /// results are those of one call each, bit for bit (by default
    /// [`eval4`](HalfMap::eval4) or [`eval2`](HalfMap::eval2) on consecutive points, as
    /// [`lanes`](HalfMap::lanes) says). What the workspace holds afterwards is unspecified.
    ///
    /// # Panics
    /// If `x` and `r` differ in length.
    fn eval_many(
        &self,
        x: &[&[f64]],
        r: &mut [&mut [f64]],
        ws: &mut Self::Workspace,
    ) -> Vec<Result<Crossing, PointFailure>> {
        eval_in_groups(self, x, r, ws)
    }
    /// [`eval_until`](HalfMap::eval_until) at every point `x[i]` with its limit
    /// `t_limit[i]`, the residuals into `r[i]`: the results are those of one call each, bit
    /// for bit (by default those calls, one after the other). Newton's lockstep solves
    /// ([`Newton::solve_many_joining`](crate::Newton::solve_many_joining)) hand it the
    /// trial steps of several starts at once. What the workspace holds afterwards is
    /// unspecified.
    ///
    /// # Panics
    /// If `x`, `t_limit` and `r` differ in length.
    fn eval_many_until(
        &self,
        x: &[&[f64]],
        t_limit: &[f64],
        r: &mut [&mut [f64]],
        ws: &mut Self::Workspace,
    ) -> Vec<Result<Crossing, PointFailure>> {
        assert!(
            x.len() == r.len() && x.len() == t_limit.len(),
            "one limit and residual buffer per point"
        );
        x.iter()
            .zip(t_limit)
            .zip(r.iter_mut())
            .map(|((x, &t), r)| self.eval_until(x, r, ws, t))
            .collect()
    }
    /// Residuals and Jacobian `jac` (m×n, row-major).
    ///
    /// # Errors
    /// As [`HalfMap::eval`].
    fn eval_jacobian(
        &self,
        x: &[f64],
        r: &mut [f64],
        jac: &mut [f64],
        ws: &mut Self::Workspace,
    ) -> Result<Crossing, PointFailure>;
    /// The Floquet multipliers of the gait at a solution `x`: the eigenvalues of its return
    /// map's Jacobian, with the rule that map follows. `None` when the map defines no cycle
    /// to linearise (the default).
    fn floquet(
        &self,
        x: &[f64],
        ws: &mut Self::Workspace,
    ) -> Option<Result<crate::floquet::Floquet, PointFailure>> {
        let _ = (x, ws);
        None
    }
    /// Maps a grid point to unknowns (identity unless the grid uses other coordinates).
    ///
    /// # Errors
    /// [`PointFailure::Grid`] when the grid point has no image.
    fn grid_to_unknowns(
        &self,
        g: &[f64],
        x: &mut [f64],
        ws: &mut Self::Workspace,
    ) -> Result<(), PointFailure> {
        let _ = ws;
        x.copy_from_slice(g);
        Ok(())
    }
}

/// [`HalfMap::eval_many`]'s default: [`HalfMap::eval4`] or [`HalfMap::eval2`] on
/// consecutive points, as [`HalfMap::lanes`] says, [`HalfMap::eval`] on a last odd one.
///
/// # Panics
/// If `x` and `r` differ in length.
pub(crate) fn eval_in_groups<M: HalfMap + ?Sized>(
    map: &M,
    x: &[&[f64]],
    r: &mut [&mut [f64]],
    ws: &mut M::Workspace,
) -> Vec<Result<Crossing, PointFailure>> {
    assert_eq!(x.len(), r.len(), "one residual buffer per point");
    let lanes = map.lanes();
    let mut out = Vec::with_capacity(x.len());
    for (x, r) in x.chunks(lanes).zip(r.chunks_mut(lanes)) {
        if let ([a, b, c, d], [ra, rb, rc, rd]) = (x, &mut *r) {
            out.extend(map.eval4([a, b, c, d], [ra, rb, rc, rd], ws));
            continue;
        }
        for (x, r) in x.chunks(2).zip(r.chunks_mut(2)) {
            match (x, r) {
                ([a, b], [ra, rb]) => out.extend(map.eval2([a, b], [ra, rb], ws)),
                ([a], [ra]) => out.push(map.eval(a, ra, ws)),
                _ => unreachable!("chunks of at most two"),
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failure_read_back_from_its_message_has_its_kind() {
        let all = [
            PointFailure::EventNotFound { t_max: 5.0 },
            PointFailure::ExitUnreachable { phase: 1 },
            PointFailure::TooLate { t_limit: 0.4 },
            PointFailure::Integration(IntegrateError::NonFiniteState { t: 0.2 }),
            PointFailure::NonFiniteStart { coord: 2 },
            PointFailure::NonFiniteResidual { index: 0 },
            PointFailure::Grid {
                reason: "no kinetic energy",
            },
            PointFailure::TangentialCrossing { rate: 0.0 },
            PointFailure::Impact {
                reason: "singular".into(),
            },
            PointFailure::Floquet {
                reason: "no multipliers".into(),
            },
            PointFailure::DimensionMismatch {
                what: "x",
                expected: 2,
                found: 3,
            },
        ];
        let kinds: Vec<&str> = all.iter().map(PointFailure::kind).collect();
        let distinct: std::collections::BTreeSet<&str> = kinds.iter().copied().collect();
        assert_eq!(distinct.len(), all.len(), "{kinds:?}");
        for (f, k) in all.iter().zip(&kinds) {
            assert_eq!(PointFailure::Recorded(f.to_string()).kind(), *k, "{f}");
        }
        assert_eq!(PointFailure::Recorded("failed 3".into()).kind(), "other");
    }
}
