//! Symmetric half-maps: from a symmetric start state (a function of the unknowns) through
//! the model's motion to the section event, where the conditions are evaluated.
//!
//! The Jacobian of the conditions with respect to the unknowns comes from the variational
//! equations integrated alongside the state ([`VariationalSystem`]), corrected for the
//! moving event time:
//!
//! ```text
//! dy(t*)/dx = Φ(t*) + f(y*) · dt*/dx,     dt*/dx = −(∇g·Φ + ∂g/∂x) / ġ(y*)
//! dr/dx     = ∇r · dy(t*)/dx + ∂r/∂t · dt*/dx + ∂r/∂x
//! ```
//!
//! with every `∇(·)·v` an exact directional derivative ([`Compiled::eval_dual`]).
//!
//! ## Reference
//! Parker & Chua, *Practical Numerical Algorithms for Chaotic Systems*, Springer 1989,
//! §3.3 (shooting with variational equations and Poincaré sections).

use std::ops::ControlFlow;
use std::sync::Arc;

use gaitfind_dynamics::ode::{
    DenseStep, Direction, DormandPrince45x2, EventSet, EventSpec, IntegrateError, Method,
    OdeSystem, Solver, Stats, StepObserver, Stop, Tolerances,
};
use gaitfind_dynamics::{
    Dual, Eom, Model, MultibodySystem, Root, VariationalSystem, Vec2, Workspace,
};

use crate::quantity::{Compiled, Inputs, Scope};
use crate::spec::{GridKind, PhaseRootKind, PhaseSpec, SearchSpec};
use crate::SearchError;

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

/// Err unless `found == expected`.
fn check_len(what: &'static str, expected: usize, found: usize) -> Result<(), PointFailure> {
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
fn usable(tol: f64) -> bool {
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
    /// ([`ModelHalfMap`] integrates them side by side). What the workspace holds afterwards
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

/// The section event as an [`EventSet`] over `[q, q̇, …]` (extra components ignored).
#[derive(Debug, Clone)]
pub struct SectionEvent {
    eom: Arc<Eom>,
    expr: Compiled,
    spec: EventSpec,
    x: Vec<f64>,
    qdd: Vec<f64>,
    buf: Vec<f64>,
    ws: Workspace<f64>,
    /// The state component the event function is, when it is one (the common case).
    direct: Option<usize>,
}

impl SectionEvent {
    /// An event at the zeros of `expr`, which may read the unknowns `x`.
    pub fn new(eom: Arc<Eom>, expr: Compiled, spec: EventSpec, x: &[f64]) -> Self {
        let n = eom.n_coords();
        let k = expr.vars().len().max(1);
        let ws = eom.workspace();
        let direct = expr.state_component(n);
        Self {
            eom,
            expr,
            spec,
            x: x.to_vec(),
            qdd: vec![0.0; n],
            buf: vec![0.0; k],
            ws,
            direct,
        }
    }
}

impl EventSet for SectionEvent {
    fn len(&self) -> usize {
        1
    }
    fn spec(&self, _i: usize) -> EventSpec {
        self.spec
    }
    fn component_level(&self, _i: usize) -> Option<(usize, f64)> {
        self.direct.map(|j| (j, 0.0))
    }
    fn eval(&mut self, t: f64, y: &[f64], g: &mut [f64]) {
        if let Some(i) = self.direct {
            g[0] = y[i];
            return;
        }
        let n = self.eom.n_coords();
        let qdd = if self.expr.needs_accel() {
            let (q, qd) = y[..2 * n].split_at(n);
            match self.eom.qdd_to(q, qd, &mut self.qdd, &mut self.ws) {
                Ok(()) => Some(&self.qdd[..]),
                Err(_) => None,
            }
        } else {
            None
        };
        let inp = Inputs {
            t,
            x: &self.x,
            y,
            qdd,
        };
        g[0] = self.expr.eval(&self.eom, &inp, &mut self.buf);
    }
}

/// Receives every accepted step of a multi-phase half-map run, tagged with the phase.
pub trait PhaseObserver {
    /// Called after each accepted step of phase `phase` (the view ends at the phase's exit
    /// event in the step that meets it). Returning [`ControlFlow::Break`] aborts the run.
    fn on_phase_step(&mut self, phase: usize, dense: &DenseStep<'_>) -> ControlFlow<()>;
}

/// Passes the first phase's steps to a plain [`StepObserver`].
struct FirstPhase<'a, O>(&'a mut O);

impl<O: StepObserver> PhaseObserver for FirstPhase<'_, O> {
    fn on_phase_step(&mut self, phase: usize, dense: &DenseStep<'_>) -> ControlFlow<()> {
        if phase == 0 {
            self.0.on_step(dense)
        } else {
            ControlFlow::Continue(())
        }
    }
}

/// A [`PhaseObserver`] seen by the integrator of one phase.
struct Tagged<'a, O> {
    phase: usize,
    inner: &'a mut O,
}

impl<O: PhaseObserver> StepObserver for Tagged<'_, O> {
    fn on_step(&mut self, dense: &DenseStep<'_>) -> ControlFlow<()> {
        self.inner.on_phase_step(self.phase, dense)
    }
}

/// How one coordinate of a phase is obtained from the previous phase's state.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Transfer {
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
struct Phase {
    /// The equations the phase integrates (with its locked bodies held).
    eom: Arc<Eom>,
    /// The unconstrained equations, for quantities (what a locked body would do).
    qeom: Arc<Eom>,
    exit: Compiled,
    exit_spec: EventSpec,
    transfer: Vec<Transfer>,
}

/// A model error of re-rooting for phase `pplace` (`search.k1.phases[1]`), keyed by the
/// phase's own key (`….root.body`, `….drop`): the model's line numbers do not apply.
fn phase_error(pplace: &str, e: gaitfind_dynamics::ModelError) -> SearchError {
    use gaitfind_dynamics::ModelError as E;
    let key = |path: &str| format!("{pplace}{}", path.strip_prefix("phase").unwrap_or(path));
    match e {
        E::UnknownBody {
            name, toml_path, ..
        } => SearchError::Invalid {
            place: key(&toml_path),
            reason: format!("unknown body `{name}`"),
        },
        E::UnknownPoint {
            body,
            point,
            known,
            toml_path,
            ..
        } => SearchError::Invalid {
            place: key(&toml_path),
            reason: format!("body `{body}` has no point `{point}` (it has: {known})"),
        },
        E::Invalid {
            toml_path, reason, ..
        } => SearchError::Invalid {
            place: key(&toml_path),
            reason,
        },
        e => SearchError::Invalid {
            place: pplace.to_string(),
            reason: e.to_string(),
        },
    }
}

/// Each unknown's `range` (finite, lo < hi), `mirror` (±1) and `period` (positive).
fn validate_unknowns(spec: &SearchSpec, place: &dyn Fn(&str) -> String) -> Result<(), SearchError> {
    for (i, u) in spec.unknowns.iter().enumerate() {
        let bad = |key: &str, reason: String| SearchError::Invalid {
            place: place(&format!("unknowns[{i}].{key}")),
            reason: format!("unknown `{}`: {reason}", u.name),
        };
        if let Some(r) = u.range {
            crate::report::finite_range(r, place(&format!("unknowns[{i}].range")))?;
        }
        if let Some(m) = u.mirror.filter(|&m| m != 1.0 && m != -1.0) {
            return Err(bad("mirror", format!("must be 1 or -1, is {m}")));
        }
        if let Some(p) = u.period.filter(|&p| !(p > 0.0 && p.is_finite())) {
            return Err(bad("period", format!("must be positive, is {p}")));
        }
    }
    Ok(())
}

/// A half-map described by a model file's search.
#[derive(Debug, Clone)]
pub struct ModelHalfMap {
    name: String,
    /// The model as given to [`new`](Self::new) (before any phase re-roots it).
    given: Model,
    model: Model,
    eom: Arc<Eom>,
    unknown_names: Vec<String>,
    spec: SearchSpec,
    start_angles: Vec<Compiled>,
    start_rates: Vec<Compiled>,
    phases: Vec<Phase>,
    phase_models: Vec<Model>,
    event: Compiled,
    event_spec: EventSpec,
    conditions: Vec<Compiled>,
    watch: Vec<Compiled>,
    at_start: Vec<Compiled>,
    touchdown: Option<(usize, Vec2)>,
    spacing: Option<Compiled>,
    energy_ref: Option<f64>,
    tol: f64,
    method: Method,
    max_vars: usize,
}

/// Integrators of one phase.
#[derive(Debug)]
struct PhaseWorkspace {
    solver: Solver,
    sys: MultibodySystem,
    vsolver: Option<(Solver, VariationalSystem)>,
    event: SectionEvent,
}

/// The integrator and events of [`HalfMap::eval2`] on two points side by side.
#[derive(Debug)]
struct PairWorkspace {
    solver: DormandPrince45x2,
    events: [SectionEvent; 2],
}

/// Scratch of one thread for a [`ModelHalfMap`].
#[derive(Debug)]
pub struct HalfMapWorkspace {
    phases: Vec<PhaseWorkspace>,
    /// For single-phase DOPRI5 searches.
    pair: Option<PairWorkspace>,
    y0: Vec<f64>,
    yv: Vec<f64>,
    grad: Vec<f64>,
    buf: Vec<f64>,
    dbuf: Vec<Dual>,
    dy: Vec<Dual>,
    dx: Vec<Dual>,
    dqdd: Vec<Dual>,
    qdd: Vec<f64>,
    cur: Vec<f64>,
    end: Vec<f64>,
    phase_times: Vec<f64>,
    tangents: Vec<Vec<f64>>,
    wsf: Workspace<f64>,
    wsd: Workspace<Dual>,
}

impl HalfMapWorkspace {
    /// The state `[q, q̇]` (of the last phase's coordinates) at the section after the last
    /// successful evaluation.
    pub fn end_state(&self) -> &[f64] {
        &self.end
    }
    /// The start state `[q, q̇]` of the last evaluation.
    pub fn start_state(&self) -> &[f64] {
        &self.y0
    }
    /// The end time of every phase of the last evaluation (s; the last is the section).
    pub fn phase_times(&self) -> &[f64] {
        &self.phase_times
    }
    /// Work counters of the last evaluation, summed over the phases it reached
    /// (right-hand-side calls, attempted, accepted and rejected steps, and an implicit
    /// method's Jacobians and factorisations), the state integration only.
    pub fn stats(&self) -> Stats {
        let reached = (self.phase_times.len() + 1).min(self.phases.len());
        let mut s = Stats::default();
        for p in &self.phases[..reached] {
            let q = p.solver.stats();
            s.n_rhs += q.n_rhs;
            s.n_steps += q.n_steps;
            s.n_accepted += q.n_accepted;
            s.n_rejected += q.n_rejected;
            s.n_jacobian += q.n_jacobian;
            s.n_lu += q.n_lu;
        }
        s
    }
}

impl ModelHalfMap {
    /// Compiles search `name` of `model`.
    ///
    /// # Errors
    /// [`SearchError`] naming the key for any expression that does not compile, an
    /// over-determined setup, or invalid settings.
    pub fn new(model: &Model, name: &str, spec: &SearchSpec) -> Result<Self, SearchError> {
        let model_in = model;
        let place = |k: &str| format!("search.{name}.{k}");
        let unknown_names: Vec<String> = spec.unknowns.iter().map(|u| u.name.clone()).collect();
        if unknown_names.is_empty() {
            return Err(SearchError::Invalid {
                place: place("unknowns"),
                reason: "a search needs at least one unknown".into(),
            });
        }
        for (i, u) in unknown_names.iter().enumerate() {
            if unknown_names[..i].contains(u) || model.parameters().get(u).is_some() {
                return Err(SearchError::Invalid {
                    place: place("unknowns"),
                    reason: format!("unknown `{u}` is defined twice or shadows a parameter"),
                });
            }
        }
        validate_unknowns(spec, &place)?;
        crate::report::grid_axes(spec, &place, None, false)?;
        let n = unknown_names.len();
        let m = spec.conditions.len();
        if m == 0 {
            return Err(SearchError::Invalid {
                place: place("conditions"),
                reason: "a search needs at least one condition".into(),
            });
        }
        if m > n {
            return Err(SearchError::OverDetermined {
                search: name.to_string(),
                unknowns: n,
                conditions: m,
            });
        }
        // Phases: the tree as held in each, and how the state carries over.
        let phase_specs = if spec.phases.is_empty() {
            vec![PhaseSpec::default()]
        } else {
            spec.phases.clone()
        };
        let mut phase_models: Vec<Model> = Vec::new();
        let mut phases: Vec<Phase> = Vec::new();
        for (k, ps) in phase_specs.iter().enumerate() {
            let pplace = place(&format!("phases[{k}]"));
            let pm = match &ps.root {
                None if ps.drop.is_empty() => model.clone(),
                None => {
                    return Err(SearchError::Invalid {
                        place: pplace,
                        reason: "`drop` needs a `root` for the phase".into(),
                    })
                }
                Some(r) => {
                    if let Some(at) = r.at.filter(|a| !a.iter().all(|v| v.is_finite())) {
                        return Err(SearchError::Invalid {
                            place: format!("{pplace}.root.at"),
                            reason: format!("must be finite, is [{}, {}]", at[0], at[1]),
                        });
                    }
                    let root = match r.kind {
                        PhaseRootKind::Pinned => Root::Pinned {
                            at: r.at.unwrap_or([0.0, 0.0]),
                        },
                        PhaseRootKind::Floating => Root::Floating,
                    };
                    model
                        .rerooted(&r.body, &r.point, root, &ps.drop)
                        .map_err(|e| phase_error(&pplace, e))?
                }
            };
            let last = k + 1 == phase_specs.len();
            let ev = match (&ps.until, last) {
                (None, true) => &spec.section,
                (Some(u), false) => u,
                (Some(_), true) => {
                    return Err(SearchError::Invalid {
                        place: pplace,
                        reason: "the last phase ends at [section]; remove its `until`".into(),
                    })
                }
                (None, false) => {
                    return Err(SearchError::Invalid {
                        place: pplace,
                        reason: "every phase but the last needs `until` (the event that ends it)"
                            .into(),
                    })
                }
            };
            if ev.occurrence == 0 {
                return Err(SearchError::Invalid {
                    place: if last {
                        place("section.occurrence")
                    } else {
                        format!("{pplace}.until.occurrence")
                    },
                    reason: "must be at least 1".into(),
                });
            }
            let what = if last {
                place("section.event")
            } else {
                format!("{pplace}.until.event")
            };
            let names_place = if spec.phases.is_empty() {
                format!("search.{name}")
            } else {
                pplace.clone()
            };
            crate::quantity::check_names(&pm, &unknown_names, &names_place)?;
            let exit = Compiled::new(&pm, &unknown_names, &ev.event, Scope::State, &what)?;
            let direction: Direction = ev.direction.into();
            let mut transfer = Vec::new();
            if let Some(prev) = phase_models.last() {
                if pm.base_dofs() == 2 {
                    let r = ps
                        .root
                        .as_ref()
                        .expect("invariant: a floating phase has a root");
                    let (body, local) =
                        prev.find_point(&r.body, &r.point)
                            .ok_or_else(|| SearchError::Invalid {
                                place: pplace.clone(),
                                reason: format!(
                                    "the root point {}.{} does not exist in the previous phase",
                                    r.body, r.point
                                ),
                            })?;
                    transfer.push(Transfer::Base {
                        body,
                        local,
                        axis: 0,
                    });
                    transfer.push(Transfer::Base {
                        body,
                        local,
                        axis: 1,
                    });
                }
                for b in pm.bodies() {
                    let i = prev
                        .body_index(&b.name)
                        .ok_or_else(|| SearchError::Invalid {
                            place: pplace.clone(),
                            reason: format!("body `{}` is not in the previous phase", b.name),
                        })?;
                    transfer.push(Transfer::Coord(prev.angle_coord(i)));
                }
            }
            let qeom = Arc::new(Eom::new(&pm));
            let mut lock = Vec::new();
            for b in &ps.lock {
                lock.push(pm.body_index(b).ok_or_else(|| SearchError::Invalid {
                    place: format!("{pplace}.lock"),
                    reason: format!("`{b}` is not a body of this phase"),
                })?);
            }
            phases.push(Phase {
                eom: if lock.is_empty() {
                    qeom.clone()
                } else {
                    Arc::new(qeom.with_locked(&lock))
                },
                qeom,
                exit,
                exit_spec: EventSpec {
                    direction,
                    occurrence: ev.occurrence,
                },
                transfer,
            });
            phase_models.push(pm);
        }
        let first = phase_models[0].clone();
        let last_model = phase_models
            .last()
            .expect("invariant: at least one phase")
            .clone();
        let model = &first;
        let coords = model.coord_names();
        let base = model.base_dofs();
        let coord_of = |key: &str| -> Option<usize> {
            if base == 2 && (key == "x" || key == "y") {
                return Some(if key == "x" { 0 } else { 1 });
            }
            model.body_index(key).map(|b| model.angle_coord(b))
        };
        let mut angles = vec!["0".to_string(); coords.len()];
        let mut rates = vec!["0".to_string(); coords.len()];
        for (table, out, what) in [
            (&spec.start.angles, &mut angles, "angles"),
            (&spec.start.rates, &mut rates, "rates"),
        ] {
            for (k, v) in table {
                let i = coord_of(k).ok_or_else(|| SearchError::Invalid {
                    place: place(&format!("start.{what}.{k}")),
                    reason: format!(
                        "`{k}` is not a body of the model (bodies: {})",
                        coords.join(", ")
                    ),
                })?;
                out[i] = v.clone();
            }
        }
        let compile_all =
            |texts: &[String], what: &str, scope| -> Result<Vec<Compiled>, SearchError> {
                texts
                    .iter()
                    .enumerate()
                    .map(|(i, t)| {
                        Compiled::new(
                            model,
                            &unknown_names,
                            t,
                            scope,
                            &place(&format!(
                                "{what}.{}",
                                coords.get(i).map_or("?", |s| s.as_str())
                            )),
                        )
                    })
                    .collect()
            };
        let start_angles = compile_all(&angles, "start.angles", Scope::Start)?;
        let start_rates = compile_all(&rates, "start.rates", Scope::Start)?;
        let event = phases.last().expect("invariant").exit.clone();
        let event_spec = phases.last().expect("invariant").exit_spec;
        if !(spec.section.t_max > 0.0 && spec.section.t_max.is_finite()) {
            return Err(SearchError::Invalid {
                place: place("section.t_max"),
                reason: "must be a positive time".into(),
            });
        }
        let model = &last_model;
        // A list of state expressions, compiled against `m`, named `key[i]` in errors.
        let compile_list =
            |m: &Model, texts: &[String], key: &str| -> Result<Vec<Compiled>, SearchError> {
                texts
                    .iter()
                    .enumerate()
                    .map(|(i, t)| {
                        Compiled::new(
                            m,
                            &unknown_names,
                            t,
                            Scope::State,
                            &place(&format!("{key}[{i}]")),
                        )
                    })
                    .collect()
            };
        let conditions = compile_list(model, &spec.conditions, "conditions")?;
        let watch = compile_list(&first, &spec.watch, "watch")?;
        let at_start = compile_list(&first, &spec.at_start, "at_start")?;
        let touchdown = match &spec.touchdown {
            None => None,
            Some(tp) => {
                let (b, p) = tp.split_once('.').ok_or_else(|| SearchError::Invalid {
                    place: place("touchdown"),
                    reason: format!("`{tp}`: expected body.point"),
                })?;
                Some(
                    last_model
                        .find_point(b, p)
                        .ok_or_else(|| SearchError::Invalid {
                            place: place("touchdown"),
                            reason: format!("`{tp}` is not a point of the last phase's model"),
                        })?,
                )
            }
        };
        let spacing = spec
            .spacing
            .as_ref()
            .map(|t| Compiled::new(model, &unknown_names, t, Scope::State, &place("spacing")))
            .transpose()?;
        let energy_ref = match &spec.energy_ref {
            Some(t) => {
                let c =
                    Compiled::new(model, &unknown_names, t, Scope::Start, &place("energy_ref"))?;
                let mut b = vec![0.0; c.vars().len()];
                let mut g = vec![0.0; n];
                let v = c.eval_start(&vec![0.0; n], &mut b, &mut g);
                if !(v > 0.0 && v.is_finite()) {
                    return Err(SearchError::Invalid {
                        place: place("energy_ref"),
                        reason: format!("must be a positive energy, is {v}"),
                    });
                }
                Some(v)
            }
            None => None,
        };
        if spec.grid.kind == GridKind::PhaseEnergy && (n != 2 || energy_ref.is_none()) {
            return Err(SearchError::Invalid {
                place: place("grid.kind"),
                reason: "the phase_energy grid needs exactly two unknowns (rates) and energy_ref"
                    .into(),
            });
        }
        let tol = spec.tolerance.unwrap_or(1e-10);
        if let Some(reason) = tolerance_problem(tol) {
            return Err(SearchError::Invalid {
                place: place("tolerance"),
                reason,
            });
        }
        let max_vars = start_angles
            .iter()
            .chain(&start_rates)
            .chain(&conditions)
            .chain(phases.iter().map(|p| &p.exit))
            .chain(&watch)
            .chain(&at_start)
            .chain(spacing.iter())
            .map(|c| c.vars().len())
            .max()
            .unwrap_or(0)
            .max(1);
        Ok(Self {
            name: name.to_string(),
            given: model_in.clone(),
            model: first.clone(),
            eom: phases[0].eom.clone(),
            unknown_names,
            spec: spec.clone(),
            start_angles,
            start_rates,
            phases,
            phase_models,
            event,
            event_spec,
            conditions,
            watch,
            at_start,
            touchdown,
            spacing,
            energy_ref,
            tol,
            method: spec.method.unwrap_or(Method::Dopri5),
            max_vars,
        })
    }

    /// The same half-map (search, integrator tolerance, method and exit crossings) with the
    /// model's parameter `name` set to `value`: the model file is re-read with that override
    /// (the others of the model kept), so the value reaches every expression that uses it.
    /// Continuation builds its maps this way.
    ///
    /// # Errors
    /// [`SearchError::Parameter`] naming the parameter and value when the model refuses it
    /// (an unknown name, a mass that turns negative, a singular mass matrix), and any error
    /// of [`new`](Self::new) for the search at that value.
    pub fn at_parameter(&self, name: &str, value: f64) -> Result<Self, SearchError> {
        let model = self
            .given
            .with_parameters(&[(name.to_string(), value)])
            .map_err(|error| SearchError::Parameter {
                parameter: name.to_string(),
                value,
                error: Box::new(error),
            })?;
        let mut map = Self::new(&model, &self.name, &self.spec)?;
        map.tol = self.tol;
        map.method = self.method;
        for k in 0..self.phases.len() {
            let o = self.exit_occurrence(k);
            if map.exit_occurrence(k) != o {
                map = map.with_exit_occurrence(k, o);
            }
        }
        Ok(map)
    }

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
    /// [[`MIN_TOLERANCE`], 1).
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
    fn solver_tol(&self) -> f64 {
        if usable(self.tol) {
            self.tol
        } else {
            1e-10
        }
    }

    fn check_tolerance(&self) -> Result<(), PointFailure> {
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
    /// The same half-map with another integration method.
    pub fn with_method(&self, method: Method) -> Self {
        let mut s = self.clone();
        s.method = method;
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

    /// The integration method (the search's `method`, default DOPRI5, unless changed by
    /// [`with_method`](Self::with_method)).
    pub fn method(&self) -> Method {
        self.method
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
    /// The conditions' texts.
    pub fn condition_texts(&self) -> Vec<String> {
        self.conditions
            .iter()
            .map(|c| c.text().to_string())
            .collect()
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
        SectionEvent::new(self.eom.clone(), self.event.clone(), self.event_spec, x)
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

    fn run(&self, x: &[f64], ws: &mut HalfMapWorkspace) -> Result<Crossing, PointFailure> {
        self.run_observed(x, ws, &mut ())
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

    /// The state at the start of phase `k` from the state `prev` at the end of phase
    /// `k − 1` into `out`.
    fn transfer_to(&self, k: usize, prev: &[f64], out: &mut [f64]) {
        let pe = &self.phases[k - 1].eom;
        let np = pe.n_coords();
        let n = self.phases[k].eom.n_coords();
        let (q, qd) = prev[..2 * np].split_at(np);
        for (i, tr) in self.phases[k].transfer.iter().enumerate() {
            match *tr {
                Transfer::Coord(j) => {
                    out[i] = q[j];
                    out[n + i] = qd[j];
                }
                Transfer::Base { body, local, axis } => {
                    let [pos, vel, _] = pe.point_pva(body, local, q, qd, None);
                    out[i] = pos[axis];
                    out[n + i] = vel[axis];
                }
            }
        }
    }

    /// The derivative of [`transfer_to`](Self::transfer_to) along `dprev` into `out`.
    fn transfer_tangent(
        &self,
        k: usize,
        prev: &[f64],
        dprev: &[f64],
        out: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) {
        let pe = &self.phases[k - 1].eom;
        let np = pe.n_coords();
        let n = self.phases[k].eom.n_coords();
        for i in 0..2 * np {
            ws.dy[i] = Dual::new(prev[i], dprev[i]);
        }
        let (q, qd) = ws.dy[..2 * np].split_at(np);
        for (i, tr) in self.phases[k].transfer.iter().enumerate() {
            match *tr {
                Transfer::Coord(j) => {
                    out[i] = dprev[j];
                    out[n + i] = dprev[np + j];
                }
                Transfer::Base { body, local, axis } => {
                    let [pos, vel, _] = pe.point_pva(body, local, q, qd, None);
                    out[i] = pos[axis].eps;
                    out[n + i] = vel[axis].eps;
                }
            }
        }
    }

    /// Runs the half-map at `x`, passing every accepted step of the first phase to `obs`;
    /// the section state is then in [`HalfMapWorkspace::end_state`].
    ///
    /// # Errors
    /// As [`HalfMap::eval`].
    pub fn run_observed<O: StepObserver>(
        &self,
        x: &[f64],
        ws: &mut HalfMapWorkspace,
        obs: &mut O,
    ) -> Result<Crossing, PointFailure> {
        self.run_traced(x, ws, &mut FirstPhase(obs))
    }

    /// Runs the half-map at `x`, passing every accepted step of every phase to `obs` with
    /// the phase's index (the state in a step is in that phase's coordinates, see
    /// [`phase_model`](Self::phase_model)).
    ///
    /// # Errors
    /// As [`HalfMap::eval`].
    pub fn run_traced<O: PhaseObserver>(
        &self,
        x: &[f64],
        ws: &mut HalfMapWorkspace,
        obs: &mut O,
    ) -> Result<Crossing, PointFailure> {
        self.check_tolerance()?;
        self.start_state_to(x, &mut ws.y0, None, &mut ws.buf, &mut ws.grad)?;
        let mut t = 0.0;
        let t_max = self.spec.section.t_max;
        ws.phase_times.clear();
        for k in 0..self.phases.len() {
            let d = 2 * self.phases[k].eom.n_coords();
            if k == 0 {
                ws.cur[..d].copy_from_slice(&ws.y0);
            } else {
                // Disjoint fields: no copy of the previous phase's end state is needed.
                self.transfer_to(k, &ws.end, &mut ws.cur);
            }
            let pw = &mut ws.phases[k];
            pw.event.x.copy_from_slice(x);
            pw.solver.reset(t, &ws.cur[..d])?;
            let mut tagged = Tagged {
                phase: k,
                inner: obs,
            };
            let stop = pw
                .solver
                .integrate(&mut pw.sys, &mut pw.event, t_max, &mut tagged)?;
            match stop {
                Stop::Event { t: te, .. } => t = te,
                _ => return Err(PointFailure::EventNotFound { t_max }),
            }
            ws.phase_times.push(t);
            let (_, y) = pw.solver.state();
            ws.end.clear();
            ws.end.extend_from_slice(&y[..d]);
        }
        Ok(Crossing { t })
    }

    /// The single-phase runs of `x[0]` and `x[1]` side by side, if this search has a
    /// [`PairWorkspace`] and both start states exist; `None` if not or if the paired
    /// integration gave up (then [`HalfMap::eval`] has the answers).
    fn run2(
        &self,
        x: [&[f64]; 2],
        ws: &mut HalfMapWorkspace,
    ) -> Option<[Result<Stop, IntegrateError>; 2]> {
        self.check_tolerance().ok()?;
        let pair = ws.pair.as_mut()?;
        for (j, x) in x.iter().enumerate() {
            self.start_state_to(x, &mut ws.y0, None, &mut ws.buf, &mut ws.grad)
                .ok()?;
            pair.solver.reset(j, 0.0, &ws.y0).ok()?;
            pair.events[j].x.copy_from_slice(x);
        }
        let [e0, e1] = &mut pair.events;
        pair.solver
            .integrate(&mut ws.phases[0].sys, [e0, e1], self.spec.section.t_max)
    }

    /// The residuals `r` at `x` from lane `lane` of [`run2`](Self::run2), which stopped
    /// with `stop`.
    fn finish_lane(
        &self,
        lane: usize,
        stop: Result<Stop, IntegrateError>,
        x: &[f64],
        r: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        let Stop::Event { t, .. } = stop? else {
            return Err(PointFailure::EventNotFound {
                t_max: self.spec.section.t_max,
            });
        };
        let pair = ws.pair.as_ref().expect("invariant: run2 used the pair");
        let (_, y) = pair.solver.state(lane);
        ws.end.clear();
        ws.end.extend_from_slice(y);
        ws.phase_times.clear();
        ws.phase_times.push(t);
        self.residuals(t, x, r, ws)?;
        Ok(Crossing { t })
    }

    fn residuals(
        &self,
        t: f64,
        x: &[f64],
        r: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<(), PointFailure> {
        let eom = self.last_eom().clone();
        let n = eom.n_coords();
        let need_acc = self.conditions.iter().any(Compiled::needs_accel);
        let qdd = if need_acc {
            let (q, qd) = ws.end.split_at(n);
            eom.qdd_to(q, qd, &mut ws.qdd[..n], &mut ws.wsf)
                .map_err(|e| PointFailure::Integration(IntegrateError::Rhs { t, source: e }))?;
            Some(&ws.qdd[..n])
        } else {
            None
        };
        let inp = Inputs {
            t,
            x,
            y: &ws.end,
            qdd,
        };
        for (i, c) in self.conditions.iter().enumerate() {
            r[i] = c.eval(&eom, &inp, &mut ws.buf);
            if !r[i].is_finite() {
                return Err(PointFailure::NonFiniteResidual { index: i });
            }
        }
        Ok(())
    }

    /// Evaluates `c` at the section state of the last run, with `x` the unknowns.
    pub(crate) fn eval_at_end(
        &self,
        c: &Compiled,
        t: f64,
        x: &[f64],
        ws: &mut HalfMapWorkspace,
    ) -> f64 {
        let eom = self.last_eom().clone();
        let n = eom.n_coords();
        let qdd = if c.needs_accel() {
            let (q, qd) = ws.end.split_at(n);
            eom.qdd_to(q, qd, &mut ws.qdd[..n], &mut ws.wsf)
                .ok()
                .map(|_| &ws.qdd[..n])
        } else {
            None
        };
        let inp = Inputs {
            t,
            x,
            y: &ws.end,
            qdd,
        };
        c.eval(&eom, &inp, &mut ws.buf)
    }

    /// Directional derivative of `c` of phase `k` at the state `y` along (`tangent_y`,
    /// `dt`, unit vector `dxcol` in the unknowns).
    #[allow(clippy::too_many_arguments)]
    fn derivative(
        &self,
        k: usize,
        c: &Compiled,
        t: f64,
        x: &[f64],
        y: &[f64],
        tangent_y: &[f64],
        dt: f64,
        dxcol: Option<usize>,
        ws: &mut HalfMapWorkspace,
    ) -> Result<f64, PointFailure> {
        let eom = &self.phases[k].qeom;
        let n = eom.n_coords();
        for i in 0..2 * n {
            ws.dy[i] = Dual::new(y[i], tangent_y[i]);
        }
        for (j, v) in x.iter().enumerate() {
            ws.dx[j] = Dual::new(*v, if Some(j) == dxcol { 1.0 } else { 0.0 });
        }
        let qdd = if c.needs_accel() {
            let (q, qd) = ws.dy[..2 * n].split_at(n);
            eom.qdd_to(q, qd, &mut ws.dqdd[..n], &mut ws.wsd)
                .map_err(|e| PointFailure::Integration(IntegrateError::Rhs { t, source: e }))?;
            Some(&ws.dqdd[..n])
        } else {
            None
        };
        let inp = Inputs {
            t: Dual::new(t, dt),
            x: &ws.dx,
            y: &ws.dy[..2 * n],
            qdd,
        };
        Ok(c.eval_dual(eom, &inp, &mut ws.dbuf, &mut ws.buf).eps)
    }
}

impl HalfMap for ModelHalfMap {
    type Workspace = HalfMapWorkspace;

    fn n_unknowns(&self) -> usize {
        self.unknown_names.len()
    }
    fn n_conditions(&self) -> usize {
        self.conditions.len()
    }
    fn workspace(&self) -> HalfMapWorkspace {
        let nu = self.n_unknowns();
        let tol = Tolerances::scalar(self.solver_tol(), self.solver_tol());
        let dmax = self
            .phases
            .iter()
            .map(|p| 2 * p.eom.n_coords())
            .max()
            .expect("invariant: a phase");
        let phases = self
            .phases
            .iter()
            .map(|p| PhaseWorkspace {
                solver: Solver::new(self.method, 2 * p.eom.n_coords(), tol.clone())
                    .expect("invariant: tolerance validated in new()"),
                sys: MultibodySystem::new(p.eom.clone()),
                vsolver: None,
                event: SectionEvent::new(
                    p.qeom.clone(),
                    p.exit.clone(),
                    p.exit_spec,
                    &vec![0.0; nu],
                ),
            })
            .collect();
        let wmax = self
            .phases
            .iter()
            .max_by_key(|p| p.eom.n_coords())
            .expect("invariant")
            .eom
            .clone();
        let pair = match (self.method, &self.phases[..]) {
            (Method::Dopri5, [p]) => {
                let event = || {
                    SectionEvent::new(p.qeom.clone(), p.exit.clone(), p.exit_spec, &vec![0.0; nu])
                };
                Some(PairWorkspace {
                    solver: DormandPrince45x2::new(
                        2 * p.eom.n_coords(),
                        Method::Dopri5.default_options(self.solver_tol(), self.solver_tol()),
                    )
                    .expect("invariant: tolerance validated in new()"),
                    events: [event(), event()],
                })
            }
            _ => None,
        };
        HalfMapWorkspace {
            phases,
            pair,
            y0: vec![0.0; 2 * self.eom.n_coords()],
            yv: vec![0.0; dmax * (1 + nu)],
            grad: vec![0.0; nu],
            buf: vec![0.0; self.max_vars],
            dbuf: vec![Dual::default(); self.max_vars],
            dy: vec![Dual::default(); dmax],
            dx: vec![Dual::default(); nu],
            dqdd: vec![Dual::default(); dmax / 2],
            qdd: vec![0.0; dmax / 2],
            cur: vec![0.0; dmax],
            end: vec![0.0; 2 * self.last_eom().n_coords()],
            phase_times: Vec::with_capacity(self.phases.len()),
            tangents: vec![vec![0.0; dmax]; nu],
            wsf: wmax.workspace(),
            wsd: wmax.workspace(),
        }
    }

    fn eval(
        &self,
        x: &[f64],
        r: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        check_len("r", self.n_conditions(), r.len())?;
        let c = self.run(x, ws)?;
        self.residuals(c.t, x, r, ws)?;
        Ok(c)
    }

    fn eval2(
        &self,
        x: [&[f64]; 2],
        r: [&mut [f64]; 2],
        ws: &mut HalfMapWorkspace,
    ) -> [Result<Crossing, PointFailure>; 2] {
        let [r0, r1] = r;
        let Some(stops) = self.run2(x, ws) else {
            return [self.eval(x[0], r0, ws), self.eval(x[1], r1, ws)];
        };
        let [s0, s1] = stops;
        [
            self.finish_lane(0, s0, x[0], r0, ws),
            self.finish_lane(1, s1, x[1], r1, ws),
        ]
    }

    fn eval_jacobian(
        &self,
        x: &[f64],
        r: &mut [f64],
        jac: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<Crossing, PointFailure> {
        let nu = self.n_unknowns();
        check_len("x", nu, x.len())?;
        check_len("r", self.n_conditions(), r.len())?;
        check_len("jac", self.n_conditions() * nu, jac.len())?;
        let t_max = self.spec.section.t_max;
        let mut dt_total = vec![0.0; nu];
        let mut t = 0.0;
        for k in 0..self.phases.len() {
            let eom = self.phases[k].eom.clone();
            let d = 2 * eom.n_coords();
            if ws.phases[k].vsolver.is_none() {
                let vs = VariationalSystem::new(eom.clone(), nu);
                let tol = Tolerances::scalar(self.tol, self.tol);
                let sv = Solver::new(self.method, vs.dim(), tol)?;
                ws.phases[k].vsolver = Some((sv, vs));
            }
            // Initial state and sensitivity columns of this phase.
            if k == 0 {
                let (y0, phi0) = ws.yv.split_at_mut(d);
                self.start_state_to(x, y0, Some(&mut phi0[..d * nu]), &mut ws.buf, &mut ws.grad)?;
                ws.y0.copy_from_slice(y0);
            } else {
                let prev = ws.end.clone();
                let mut y = vec![0.0; d];
                self.transfer_to(k, &prev, &mut y);
                ws.yv[..d].copy_from_slice(&y);
                let tangents = std::mem::take(&mut ws.tangents);
                let mut col = vec![0.0; d];
                for (c, tan) in tangents.iter().enumerate() {
                    self.transfer_tangent(k, &prev, tan, &mut col, ws);
                    ws.yv[d * (c + 1)..d * (c + 2)].copy_from_slice(&col);
                }
                ws.tangents = tangents;
            }
            let len = d * (1 + nu);
            let pw = &mut ws.phases[k];
            pw.event.x.copy_from_slice(x);
            let (solver, vsys) = pw.vsolver.as_mut().expect("invariant: created above");
            solver.reset(t, &ws.yv[..len])?;
            match solver.integrate(vsys, &mut pw.event, t_max, &mut ())? {
                Stop::Event { t: te, .. } => t = te,
                _ => return Err(PointFailure::EventNotFound { t_max }),
            }
            let state = solver.state().1[..len].to_vec();
            ws.end.clear();
            ws.end.extend_from_slice(&state[..d]);
            // f(y*) and the exit event's rate ġ = ∇g·f + ∂g/∂t.
            let mut f = vec![0.0; d];
            pw.sys
                .rhs(t, &state[..d], &mut f)
                .map_err(|e| PointFailure::Integration(IntegrateError::Rhs { t, source: e }))?;
            let exit = self.phases[k].exit.clone();
            let yend = state[..d].to_vec();
            let gdot = self.derivative(k, &exit, t, x, &yend, &f, 1.0, None, ws)?;
            if !(gdot.abs() > 1e-300) || !gdot.is_finite() {
                return Err(PointFailure::TangentialCrossing { rate: gdot });
            }
            for col in 0..nu {
                let phi = &state[d * (col + 1)..d * (col + 2)];
                let gphi =
                    self.derivative(k, &exit, t, x, &yend, phi, dt_total[col], Some(col), ws)?;
                let dtau = -gphi / gdot;
                dt_total[col] += dtau;
                let tan = &mut ws.tangents[col];
                tan.clear();
                tan.extend((0..d).map(|i| phi[i] + f[i] * dtau));
            }
        }
        self.residuals(t, x, r, ws)?;
        let kl = self.phases.len() - 1;
        let yend = ws.end.clone();
        for col in 0..nu {
            let tan = ws.tangents[col].clone();
            for (i, c) in self.conditions.iter().enumerate() {
                jac[i * nu + col] =
                    self.derivative(kl, c, t, x, &yend, &tan, dt_total[col], Some(col), ws)?;
            }
        }
        Ok(Crossing { t })
    }

    fn grid_to_unknowns(
        &self,
        g: &[f64],
        x: &mut [f64],
        ws: &mut HalfMapWorkspace,
    ) -> Result<(), PointFailure> {
        match self.spec.grid.kind {
            GridKind::Unknowns => {
                x.copy_from_slice(g);
                Ok(())
            }
            GridKind::PhaseEnergy => {
                let e_ref = self.energy_ref.expect("invariant: checked in new()");
                let (phi, e) = (g[0], g[1]);
                x[0] = phi.cos();
                x[1] = phi.sin();
                // Rates are linear in the unknowns: scale the direction to the energy.
                self.start_state_to(x, &mut ws.y0, None, &mut ws.buf, &mut ws.grad)?;
                let nc = self.eom.n_coords();
                let (q, qd) = ws.y0.split_at(nc);
                let ke = self.eom.energy(q, qd, &mut ws.wsf).kinetic;
                if !(ke > 0.0) || !(e >= 0.0) {
                    return Err(PointFailure::Grid {
                        reason: "direction carries no kinetic energy or energy is negative",
                    });
                }
                let s = (e * e_ref / ke).sqrt();
                x[0] *= s;
                x[1] *= s;
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_link() -> (String, SearchSpec) {
        let src = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../models/two_link.toml"
        ))
        .expect("models/two_link.toml");
        let table: toml::Table = toml::from_str(&src).expect("valid TOML");
        let spec = table["search"]["k1"].clone().try_into().expect("search.k1");
        (src, spec)
    }

    fn residual(map: &ModelHalfMap, x: &[f64]) -> Vec<f64> {
        let mut r = vec![0.0; map.n_conditions()];
        map.eval(x, &mut r, &mut map.workspace())
            .expect("evaluates");
        r
    }

    #[test]
    fn at_parameter_is_the_map_of_the_model_read_with_that_value() {
        let (src, spec) = two_link();
        let map = ModelHalfMap::new(&Model::from_toml_str(&src).unwrap(), "k1", &spec).unwrap();
        let set = [("l_fore".to_string(), 0.3)];
        let direct =
            ModelHalfMap::new(&Model::from_toml_str_with(&src, &set).unwrap(), "k1", &spec)
                .unwrap();
        let rebuilt = map.at_parameter("l_fore", 0.3).unwrap();
        let x = [1.55, 11.7];
        let (a, b) = (residual(&direct, &x), residual(&rebuilt, &x));
        assert_eq!(
            a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert_ne!(a, residual(&map, &x), "the parameter changes the map");
    }

    #[test]
    fn at_parameter_keeps_the_tolerance_method_and_crossings() {
        let (src, spec) = two_link();
        let map = ModelHalfMap::new(&Model::from_toml_str(&src).unwrap(), "k1", &spec)
            .unwrap()
            .with_tolerance(1e-12)
            .with_method(Method::Radau5)
            .with_exit_occurrence(0, 3);
        let at = map.at_parameter("l_fore", 0.3).unwrap();
        assert_eq!(
            (at.tolerance(), at.method(), at.exit_occurrence(0)),
            (1e-12, Method::Radau5, 3)
        );
    }

    #[test]
    fn at_parameter_names_the_parameter_the_model_refuses() {
        let (src, spec) = two_link();
        let map = ModelHalfMap::new(&Model::from_toml_str(&src).unwrap(), "k1", &spec).unwrap();
        for (name, value) in [("rho", -1000.0), ("no_such_parameter", 2.0)] {
            let e = map.at_parameter(name, value).unwrap_err();
            assert!(
                matches!(&e, SearchError::Parameter { parameter, value: v, .. }
                    if parameter == name && *v == value),
                "{e:?}"
            );
            assert!(
                e.to_string().starts_with(&format!("{name} = {value}: ")),
                "{e}"
            );
        }
    }
}
