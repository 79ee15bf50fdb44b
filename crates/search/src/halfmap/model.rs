//! The compiled form of a search ([`ModelHalfMap`]): its phases, expressions and settings,
//! the variants of a map (another tolerance, method or exit crossing), what it describes,
//! and its start state. Compiling is in `compile`, running in `phases`.

use std::sync::Arc;

use gaitfind_dynamics::ode::{avx2_lanes, Direction, EventSpec, IntegrateError, Method};
use gaitfind_dynamics::{Eom, Model, Vec2};

use super::event::SectionEvent;
use super::problem::{check_len, tolerance_problem, usable, HalfMap, PointFailure};
use crate::error::SearchError;
use crate::quantity::Compiled;
use crate::spec::SearchSpec;

/// How one coordinate of a phase is obtained from the previous phase's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Transfer {
    /// The same coordinate (a body angle) at this index of the previous phase.
    Coord(usize),
    /// The floating root point's position (`axis`) from the previous phase's kinematics.
    Base {
        body: usize,
        local: Vec2,
        axis: usize,
    },
}

/// One phase: the tree as held, the event that ends it, the state transfer into it.
#[derive(Debug, Clone)]
pub(super) struct Phase {
    /// The equations the phase integrates (with its locked bodies held).
    pub(super) eom: Arc<Eom>,
    /// The unconstrained equations, for quantities (what a locked body would do).
    pub(super) qeom: Arc<Eom>,
    pub(super) exit: Compiled,
    pub(super) exit_spec: EventSpec,
    /// The exit event's arming rule (`when`).
    pub(super) exit_when: Option<Compiled>,
    pub(super) transfer: Vec<Transfer>,
}

/// The impact and return values of a step map.
#[derive(Debug, Clone)]
pub(crate) struct StepMap {
    /// The new contact: body and point names.
    pub(super) body: String,
    pub(super) point: String,
    /// The tree as held at the section (the last phase's).
    pub(super) before: Model,
    /// The tree re-rooted at the new contact, pinned at the origin.
    pub(super) after_eom: Arc<Eom>,
    /// One expression per unknown, on the re-rooted tree.
    pub(super) returns: Vec<Compiled>,
}

/// A half-map described by a model file's search.
#[derive(Debug, Clone)]
pub struct ModelHalfMap {
    pub(super) name: String,
    /// The model as given to [`new`](Self::new) (before any phase re-roots it).
    pub(super) given: Model,
    pub(super) model: Model,
    pub(super) eom: Arc<Eom>,
    pub(super) unknown_names: Vec<String>,
    pub(super) spec: SearchSpec,
    pub(super) start_angles: Vec<Compiled>,
    pub(super) start_rates: Vec<Compiled>,
    pub(super) phases: Vec<Phase>,
    pub(super) phase_models: Vec<Model>,
    pub(super) event: Compiled,
    pub(super) event_spec: EventSpec,
    pub(super) conditions: Vec<Compiled>,
    /// The impact and return values of a step map (`None` for a half-map).
    pub(super) step: Option<StepMap>,
    pub(super) watch: Vec<Compiled>,
    pub(super) at_start: Vec<Compiled>,
    pub(super) touchdown: Option<(usize, Vec2)>,
    pub(super) spacing: Option<Compiled>,
    pub(super) energy_ref: Option<f64>,
    pub(super) tol: f64,
    /// The method asked for (the search's `method`, or [`with_method`](Self::with_method));
    /// `None`: the cheaper one at the tolerance, [`Method::for_tolerance`].
    pub(super) method_given: Option<Method>,
    pub(super) max_vars: usize,
    /// Whether DOPRI5 and DOP853 searches integrate two points side by side
    /// ([`HalfMap::eval2`]); see [`unpaired`](Self::unpaired).
    pub(super) paired: bool,
    /// Four lanes or two for a DOPRI5 or DOP853 search, when set by
    /// [`with_four_lanes`](Self::with_four_lanes); the default of [`lanes`](Self::lanes)
    /// otherwise.
    pub(super) four_lanes: Option<bool>,
}

/// Whether a single-phase DOPRI5 or DOP853 search integrates four points side by side by
/// default: in every build. Four lanes scanned the peers' two-link grid faster than pairs
/// both in the default x86-64 build, where an [`F64x4`](gaitfind_dynamics::ode::F64x4) is
/// two SSE2 registers, and, by more, in a build for AVX2
/// (`RUSTFLAGS="-C target-feature=+avx2"`), where it is one (docs/performance.md).
/// A search with phases uses four lanes by default where they run on AVX2 code: in a build
/// for AVX2, and in the default build on a processor with AVX2, where they run on
/// [`F64x4A`](gaitfind_dynamics::ode::F64x4A) and the AVX2 copy of the four-lane solver
/// chosen at run time ([`avx2_lanes`]; `GAITFIND_NO_AVX2` turns it off). There they scanned
/// the three-link grid 1.3 (the run-time copy) to 1.4 (the AVX2 build) times as fast as
/// pairs, while on two SSE2 registers per value they were no faster than pairs.
pub const FOUR_LANES_BY_DEFAULT: bool = true;

/// Whether this binary was built for AVX2 (`-C target-feature=+avx2`), where an
/// [`F64x4`](gaitfind_dynamics::ode::F64x4) is one register.
const AVX2_BUILD: bool = cfg!(target_feature = "avx2");

impl ModelHalfMap {
    /// The same half-map at another integrator tolerance (relative = absolute), not
    /// checked: a tolerance the integrators refuse (not finite, or ≤ 0) makes every
    /// evaluation fail with [`PointFailure::Integration`];
    /// [`try_with_tolerance`](Self::try_with_tolerance) checks it.
    pub fn with_tolerance(&self, tol: f64) -> Self {
        let mut s = self.clone();
        s.tol = tol;
        s
    }

    /// The same half-map at another integrator tolerance (relative = absolute).
    ///
    /// # Errors
    /// [`SearchError::Invalid`] at `search.NAME.tolerance` unless `tol` is in
    /// [[`MIN_TOLERANCE`](super::MIN_TOLERANCE), 1).
    pub fn try_with_tolerance(&self, tol: f64) -> Result<Self, SearchError> {
        match tolerance_problem(tol) {
            Some(reason) => Err(SearchError::Invalid {
                place: format!("search.{}.tolerance", self.name),
                reason,
            }),
            None => Ok(self.with_tolerance(tol)),
        }
    }

    /// The tolerance the workspace's integrators are built with: a placeholder when
    /// [`with_tolerance`](Self::with_tolerance) was given one they refuse (every run then
    /// fails in [`check_tolerance`](Self::check_tolerance) before it starts).
    pub(super) fn solver_tol(&self) -> f64 {
        if usable(self.tol) {
            self.tol
        } else {
            1e-10
        }
    }

    pub(super) fn check_tolerance(&self) -> Result<(), PointFailure> {
        if usable(self.tol) {
            Ok(())
        } else {
            Err(PointFailure::Integration(
                IntegrateError::InvalidTolerance {
                    what: "rel_tol must be finite and > 0",
                },
            ))
        }
    }

    /// The same half-map integrating the two points of [`HalfMap::eval2`] one after the
    /// other instead of side by side: the same results bit for bit, more slowly (for
    /// tests and timings of the pairing).
    pub fn unpaired(&self) -> Self {
        let mut s = self.clone();
        s.paired = false;
        s
    }

    /// The same half-map with four lanes (`true`) or two for a DOPRI5 or DOP853 search,
    /// with or without phases, instead of the default of [`lanes`](Self::lanes): the same
    /// results bit for bit, at another speed.
    pub fn with_four_lanes(&self, four: bool) -> Self {
        let mut s = self.clone();
        s.four_lanes = Some(four);
        s
    }

    /// How many points a scan hands to the map at once ([`HalfMap::lanes`]): 4 for a
    /// paired DOPRI5 or DOP853 search with four lanes, else 2. Four lanes are the default
    /// for a search of one phase, and for a search with phases where they run on AVX2
    /// code (see [`FOUR_LANES_BY_DEFAULT`]); [`with_four_lanes`](Self::with_four_lanes)
    /// overrides both.
    pub fn lanes(&self) -> usize {
        let four = self.four_lanes.unwrap_or(
            FOUR_LANES_BY_DEFAULT && (self.phases.len() == 1 || AVX2_BUILD || avx2_lanes()),
        );
        let explicit = matches!(self.method(), Method::Dopri5 | Method::Dop853);
        if four && self.paired && explicit {
            4
        } else {
            2
        }
    }

    /// Whether the four lanes of this search run on [`F64x4A`](gaitfind_dynamics::ode::F64x4A)
    /// and the AVX2 copy of their solver: a search with phases in a binary not built for
    /// AVX2, in a process that runs four lanes on AVX2 code ([`avx2_lanes`]). A search of
    /// one phase stays on [`F64x4`](gaitfind_dynamics::ode::F64x4), on which the two-link
    /// kernel is faster (docs/performance.md).
    pub(super) fn quad_on_avx2_copy(&self) -> bool {
        self.phases.len() > 1 && !AVX2_BUILD && avx2_lanes()
    }

    /// How many points a scan of this map integrates side by side: [`lanes`](Self::lanes)
    /// for a paired DOPRI5 or DOP853 search, else 1 (RADAU5, or
    /// [`unpaired`](Self::unpaired)).
    pub fn lanes_in_use(&self) -> usize {
        if self.paired && matches!(self.method(), Method::Dopri5 | Method::Dop853) {
            self.lanes()
        } else {
            1
        }
    }

    /// Whether the integrations of a scan of this map run on code compiled for AVX2: in a
    /// build for AVX2, or, for a search with phases on four lanes, on the AVX2 copy of
    /// their code chosen at run time ([`avx2_lanes`]).
    pub fn lanes_on_avx2(&self) -> bool {
        AVX2_BUILD || (self.lanes_in_use() == 4 && self.quad_on_avx2_copy())
    }

    /// The same half-map with another integration method.
    pub fn with_method(&self, method: Method) -> Self {
        let mut s = self.clone();
        s.method_given = Some(method);
        s
    }

    /// Which crossing of its exit event ends phase `k` (1 = the first; the last phase's exit
    /// is the section).
    ///
    /// # Panics
    /// If `k` is not below [`n_phases`](Self::n_phases).
    pub fn exit_occurrence(&self, k: usize) -> usize {
        self.phases[k].exit_spec.occurrence
    }

    /// Whether phase `k`'s exit event counts crossings in one direction only (`false` for
    /// `either`).
    ///
    /// # Panics
    /// If `k` is not below [`n_phases`](Self::n_phases).
    pub fn exit_is_directional(&self, k: usize) -> bool {
        self.phases[k].exit_spec.direction != Direction::Either
    }

    /// The same half-map with phase `k` ended by the `occurrence`-th crossing of its exit
    /// event (continuation uses it to stay on an orbit when a crossing appears before the
    /// tracked one).
    ///
    /// # Panics
    /// If `k` is not below [`n_phases`](Self::n_phases) or `occurrence` is 0.
    pub fn with_exit_occurrence(&self, k: usize, occurrence: usize) -> Self {
        assert!(occurrence >= 1, "crossings are counted from 1");
        let mut s = self.clone();
        s.phases[k].exit_spec.occurrence = occurrence;
        if k + 1 == s.phases.len() {
            s.event_spec.occurrence = occurrence;
        }
        s
    }

    /// The integration method: the search's `method` or the one set by
    /// [`with_method`](Self::with_method); when neither names one,
    /// [`Method::for_tolerance`] of the map's tolerance (DOP853 at 1e-7 and below, DOPRI5
    /// above), so [`with_tolerance`](Self::with_tolerance) can change it.
    pub fn method(&self) -> Method {
        self.method_given
            .unwrap_or_else(|| Method::for_tolerance(self.tol))
    }

    /// The integrator tolerance.
    pub fn tolerance(&self) -> f64 {
        self.tol
    }

    /// The search's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The equations of motion.
    pub fn eom(&self) -> &Arc<Eom> {
        &self.eom
    }

    /// The search description.
    pub fn spec(&self) -> &SearchSpec {
        &self.spec
    }

    /// Names of the unknowns.
    pub fn unknown_names(&self) -> &[String] {
        &self.unknown_names
    }

    /// The conditions' texts (for a step map, `P_i − x_i` as `(return) - unknown`).
    pub fn condition_texts(&self) -> Vec<String> {
        if let Some(st) = &self.step {
            return st.condition_texts(&self.unknown_names);
        }
        self.conditions
            .iter()
            .map(|c| c.text().to_string())
            .collect()
    }

    /// Returns true if and only if this search is a step map (it has an `impact`).
    pub fn is_step_map(&self) -> bool {
        self.step.is_some()
    }

    /// The reference energy, if the search defines one (J).
    pub fn energy_ref(&self) -> Option<f64> {
        self.energy_ref
    }

    /// The watched expressions (evaluated along the first phase).
    pub(crate) fn watch_exprs(&self) -> &[Compiled] {
        &self.watch
    }

    /// The touchdown point (body index and body-frame position in the last phase).
    pub(crate) fn touchdown_point(&self) -> Option<(usize, Vec2)> {
        self.touchdown
    }

    /// The expressions reported at the start state.
    pub(crate) fn at_start_exprs(&self) -> &[Compiled] {
        &self.at_start
    }

    /// The spacing expression, if any.
    pub(crate) fn spacing_expr(&self) -> Option<&Compiled> {
        self.spacing.as_ref()
    }

    /// The section event of this search, for unknowns `x`.
    pub fn section_event(&self, x: &[f64]) -> SectionEvent {
        let when = self.phases.last().and_then(|p| p.exit_when.clone());
        SectionEvent::new(self.eom.clone(), self.event.clone(), self.event_spec, x).with_when(when)
    }

    /// The section's time limit (s).
    pub fn t_max(&self) -> f64 {
        self.spec.section.t_max
    }

    /// The counting argument: n unknowns, m conditions, expected family dimension n − m.
    pub fn counting(&self) -> (usize, usize, usize) {
        let (n, m) = (self.n_unknowns(), self.n_conditions());
        (n, m, n - m)
    }

    /// The start state `[q, q̇]` at `x` into `y0` and, if given, its derivative
    /// `dy0/dx` (2n_coords × n_unknowns, column-major: column c at `c·2n_coords`).
    pub fn start_state_to(
        &self,
        x: &[f64],
        y0: &mut [f64],
        mut dy0: Option<&mut [f64]>,
        buf: &mut [f64],
        grad: &mut [f64],
    ) -> Result<(), PointFailure> {
        let nc = self.eom.n_coords();
        let d = 2 * nc;
        check_len("x", self.n_unknowns(), x.len())?;
        check_len("y0", d, y0.len())?;
        check_len("grad", self.n_unknowns(), grad.len())?;
        if buf.len() < self.max_vars {
            return Err(PointFailure::DimensionMismatch {
                what: "buf",
                expected: self.max_vars,
                found: buf.len(),
            });
        }
        if let Some(dy) = dy0.as_deref() {
            check_len("dy0", d * self.n_unknowns(), dy.len())?;
        }
        for (i, c) in self
            .start_angles
            .iter()
            .chain(&self.start_rates)
            .enumerate()
        {
            let v = c.eval_start(x, buf, grad);
            if !v.is_finite() {
                return Err(PointFailure::NonFiniteStart { coord: i % nc });
            }
            y0[i] = v;
            if let Some(dy) = dy0.as_deref_mut() {
                for (col, g) in grad.iter().enumerate() {
                    dy[col * d + i] = *g;
                }
            }
        }
        Ok(())
    }

    /// Number of phases.
    pub fn n_phases(&self) -> usize {
        self.phases.len()
    }

    /// The tree as held in phase `k` (its root, its bodies and their points; body indices
    /// and coordinates of that phase's states refer to it).
    ///
    /// # Panics
    /// If `k` is not below [`n_phases`](Self::n_phases).
    pub fn phase_model(&self, k: usize) -> &Model {
        &self.phase_models[k]
    }

    /// The equations of motion of phase `k` without locked bodies (for kinematics and
    /// energy of that phase's states).
    ///
    /// # Panics
    /// If `k` is not below [`n_phases`](Self::n_phases).
    pub fn phase_eom(&self, k: usize) -> &Arc<Eom> {
        &self.phases[k].qeom
    }

    /// Whether phase `k` holds some bodies locked (its support forces are then not those
    /// of [`phase_eom`](Self::phase_eom)).
    ///
    /// # Panics
    /// If `k` is not below [`n_phases`](Self::n_phases).
    pub fn phase_locked(&self, k: usize) -> bool {
        !self.phases[k].eom.locked().is_empty()
    }

    /// The equations of motion of the last phase (where the conditions are evaluated).
    pub fn last_eom(&self) -> &Arc<Eom> {
        &self
            .phases
            .last()
            .expect("invariant: at least one phase")
            .qeom
    }
}
