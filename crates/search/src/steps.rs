//! Walking a gait step by step: from the start state of a search's unknowns, integrate to
//! the grab (touchdown) event of the search's `[search.NAME.steps]` table, apply a plastic
//! impact at the next contact point, re-root the tree there, and repeat.
//!
//! Where [`ModelHalfMap`] integrates half a step and mirrors it, a [`Walk`] follows the
//! whole motion with the impacts the half-map assumes away: for a collisionless gait every
//! impact loses nothing (the grabbing point arrives at rest) and the state after each step
//! is the start state again, up to the integration error; a perturbed start shows the energy
//! each impact dissipates. Each step's report carries the impact ([`ImpactReport`]: the new
//! root, the state after the impact, the energy lost and the grab speed), its times and the
//! state just before the impact; a [`WalkObserver`] sees every integrator step, for
//! trajectories.
//!
//! ```
//! use gaitfind_dynamics::Model;
//! use gaitfind_search::{ModelHalfMap, SearchSpec, Walk, WalkOptions};
//!
//! let src = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/two_link.toml"))?;
//! let model = Model::from_toml_str(&src)?;
//! # let table: toml::Table = toml::from_str(&src)?;
//! # let spec: SearchSpec = table["search"]["k1"].clone().try_into()?;
//! // `spec` is the file's [search.k1] table (with its [search.k1.steps]), deserialised with serde.
//! let map = ModelHalfMap::new(&model, "k1", &spec)?;
//! let walk = Walk::new(&map)?;
//! // Gait A of the two-link brachiator, three handholds.
//! let report = walk.run(&[1.5505189108054311, 11.73304389640534], 3, &WalkOptions::default(), &mut ())?;
//! assert_eq!(report.steps.len(), 3);
//! assert!(report.steps.iter().all(|s| s.impact.energy_loss.abs() < 1e-9));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## Reference
//! The impact law is [`plastic_impact`] (Hurmuzlu & Marghitu 1994); the gait cycle of
//! brachiation with its impacts is described in docs/physics.md.

use std::ops::ControlFlow;
use std::sync::Arc;

use gaitfind_dynamics::ode::{
    DenseStep, Direction, EventSpec, IntegrateError, Method, Solver, Stats, StepObserver, Stop,
    Tolerances,
};
use gaitfind_dynamics::{plastic_impact, Eom, ImpactReport, Model, ModelError, MultibodySystem};

use crate::quantity::{Compiled, Scope};

mod cycle;
use crate::{ModelHalfMap, PointFailure, SearchError, SectionEvent, StepsSpec};
pub use cycle::{CycleJacobian, CycleOrbit, Growth, Relabelling};

/// How a walk integrates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkOptions {
    /// Integration method (default [`Method::for_tolerance`] of the default tolerance:
    /// DOP853).
    pub method: Method,
    /// Integrator tolerance, relative = absolute (default 1e-10).
    pub tolerance: f64,
}

impl Default for WalkOptions {
    fn default() -> Self {
        Self {
            method: Method::for_tolerance(1e-10),
            tolerance: 1e-10,
        }
    }
}

/// Sees the motion of a walk: the tree of every step and every accepted integrator step.
pub trait WalkObserver {
    /// Step `step` begins with the tree `model` (rooted at the current support) and its
    /// equations of motion; the states of the following [`on_step`](Self::on_step) calls
    /// are `[q, q̇]` of this tree.
    fn on_stance(&mut self, step: usize, model: &Model, eom: &Eom) {
        let _ = (step, model, eom);
    }

    /// An accepted integrator step of step `step`, with its dense output.
    /// [`ControlFlow::Break`] ends the walk ([`WalkStop::Observer`]).
    fn on_step(&mut self, step: usize, eom: &Eom, dense: &DenseStep<'_>) -> ControlFlow<()>;
}

/// No observation.
impl WalkObserver for () {
    fn on_step(&mut self, _step: usize, _eom: &Eom, _dense: &DenseStep<'_>) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

/// One step of a walk: from its start to the impact that ends it.
#[derive(Debug, Clone)]
pub struct StepReport {
    /// Index of the step (from 0).
    pub step: usize,
    /// Time the step starts (s).
    pub t_start: f64,
    /// Time of the grab and its impact (s).
    pub t_impact: f64,
    /// The contact that grabs: body and point.
    pub contact: (String, String),
    /// The state `[q, q̇]` just before the impact (of the tree the step was held by).
    pub state_before: Vec<f64>,
    /// The impact: the tree rooted at the new contact (`impact.model`), the state just
    /// after (`impact.state`), the energy lost (J) and the grab speed (m/s).
    pub impact: ImpactReport,
    /// Integrator work of the step.
    pub stats: Stats,
}

/// How a walk ended.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum WalkStop {
    /// All the steps asked for were taken.
    Completed,
    /// The observer stopped it during step `step`, at time `t` (s).
    Observer {
        /// The step that was cut short (it has no report).
        step: usize,
        /// Time (s).
        t: f64,
    },
}

/// A walk of several steps.
#[derive(Debug, Clone)]
pub struct WalkReport {
    /// The start state `[q, q̇]` at the unknowns.
    pub start_state: Vec<f64>,
    /// Every completed step, in order.
    pub steps: Vec<StepReport>,
    /// How the walk ended.
    pub stop: WalkStop,
}

impl WalkReport {
    /// Integrator work summed over the steps.
    pub fn stats(&self) -> Stats {
        let mut s = Stats::default();
        for r in &self.steps {
            s.n_rhs += r.stats.n_rhs;
            s.n_steps += r.stats.n_steps;
            s.n_accepted += r.stats.n_accepted;
            s.n_rejected += r.stats.n_rejected;
        }
        s
    }
}

/// Why a walk cannot be set up or could not go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum StepsError {
    /// The search has no `[search.NAME.steps]` table.
    #[error("search `{search}` has no [search.{search}.steps] table (contacts and grab event)")]
    NoStepsTable {
        /// The search.
        search: String,
    },
    /// Fewer than two contact points.
    #[error("search.{search}.steps.contacts needs at least two contact points")]
    TooFewContacts {
        /// The search.
        search: String,
    },
    /// A contact that is not `body.point`.
    #[error("contact `{contact}`: expected body.point")]
    BadContact {
        /// The contact as written.
        contact: String,
    },
    /// The unknowns have the wrong length.
    #[error("dimension mismatch: expected {expected} unknowns, found {found}")]
    DimensionMismatch {
        /// The search's number of unknowns.
        expected: usize,
        /// Values given.
        found: usize,
    },
    /// The start state cannot be computed at the unknowns.
    #[error("start state: {0}")]
    StartState(PointFailure),
    /// The grab event does not compile for the tree of a step.
    #[error("{0}")]
    Expression(SearchError),
    /// The integrator rejected its setup.
    #[error("{0}")]
    Setup(IntegrateError),
    /// The integration of step `step` failed.
    #[error("step {step}: {error}")]
    Integration {
        /// The step.
        step: usize,
        /// What failed.
        error: IntegrateError,
    },
    /// The grab event did not fire within its `t_max` of step `step`'s start.
    #[error("step {step}: the grab event `{event}` never fired within {t_max} s")]
    GrabNotFound {
        /// The step.
        step: usize,
        /// The event, with `{next}` filled in.
        event: String,
        /// Its `t_max` (s).
        t_max: f64,
    },
    /// The full cycle cannot be linearised (no relabelling of the re-rooted tree onto the
    /// original one, a tangential grab, …).
    #[error("full cycle: {reason}")]
    Cycle {
        /// Why.
        reason: String,
    },
    /// The impact of step `step` failed.
    #[error("step {step}: impact: {error}")]
    Impact {
        /// The step.
        step: usize,
        /// What failed.
        error: ModelError,
    },
}

/// The gait cycle of one search: its unknowns, start state and `[search.NAME.steps]`.
#[derive(Debug, Clone)]
pub struct Walk<'a> {
    map: &'a ModelHalfMap,
    spec: StepsSpec,
    /// `(body, point)` of every contact, in the order they are used.
    contacts: Vec<(String, String)>,
}

impl<'a> Walk<'a> {
    /// The walk of `map`'s search.
    ///
    /// # Errors
    /// [`StepsError::NoStepsTable`], [`StepsError::TooFewContacts`],
    /// [`StepsError::BadContact`].
    pub fn new(map: &'a ModelHalfMap) -> Result<Self, StepsError> {
        let search = map.name().to_string();
        let spec = map
            .spec()
            .steps
            .clone()
            .ok_or_else(|| StepsError::NoStepsTable {
                search: search.clone(),
            })?;
        if spec.contacts.len() < 2 {
            return Err(StepsError::TooFewContacts { search });
        }
        let contacts = spec
            .contacts
            .iter()
            .map(|c| {
                c.split_once('.')
                    .map(|(b, p)| (b.to_string(), p.to_string()))
                    .ok_or_else(|| StepsError::BadContact { contact: c.clone() })
            })
            .collect::<Result<_, _>>()?;
        Ok(Self {
            map,
            spec,
            contacts,
        })
    }

    /// The contact that grabs at the end of step `step`: body and point.
    pub fn contact(&self, step: usize) -> (&str, &str) {
        let (b, p) = &self.contacts[(step + 1) % self.contacts.len()];
        (b, p)
    }

    /// The grab event of step `step`, with `{next}` filled in.
    pub fn grab_event(&self, step: usize) -> String {
        self.fill(step, &self.spec.grab.event)
    }

    /// `text` for step `step`: `{next}` is the next contact as `body_point`, `{stance}`
    /// the body of the current one.
    fn fill(&self, step: usize, text: &str) -> String {
        let (b, p) = self.contact(step);
        let stance = &self.contacts[step % self.contacts.len()].0;
        text.replace("{next}", &format!("{b}_{p}"))
            .replace("{stance}", stance)
    }

    /// Walks `steps` steps from the start state at the unknowns `x`, calling `obs` for the
    /// motion.
    ///
    /// # Errors
    /// [`StepsError::DimensionMismatch`] and [`StepsError::StartState`] for `x`,
    /// [`StepsError::Expression`] and [`StepsError::Setup`] for a grab event or integrator
    /// that cannot be set up, and [`StepsError::Integration`],
    /// [`StepsError::GrabNotFound`] or [`StepsError::Impact`] naming the step that failed.
    pub fn run(
        &self,
        x: &[f64],
        steps: usize,
        opts: &WalkOptions,
        obs: &mut impl WalkObserver,
    ) -> Result<WalkReport, StepsError> {
        let start_state = self.start_state(x)?;
        let mut report = WalkReport {
            start_state: start_state.clone(),
            steps: Vec::with_capacity(steps),
            stop: WalkStop::Completed,
        };
        let mut model = self.map.model().clone();
        let (mut t, mut y) = (0.0, start_state);
        for step in 0..steps {
            let r = match self.step(step, &model, t, &y, x, opts, obs)? {
                Ok(r) => r,
                Err(t) => {
                    report.stop = WalkStop::Observer { step, t };
                    break;
                }
            };
            t = r.t_impact;
            model = r.impact.model.clone();
            y.clone_from(&r.impact.state);
            report.steps.push(r);
        }
        Ok(report)
    }

    /// The start state `[q, q̇]` at `x`.
    fn start_state(&self, x: &[f64]) -> Result<Vec<f64>, StepsError> {
        let expected = self.map.unknown_names().len();
        if x.len() != expected {
            return Err(StepsError::DimensionMismatch {
                expected,
                found: x.len(),
            });
        }
        let mut y = vec![0.0; 2 * self.map.model().n_coords()];
        let mut grad = vec![0.0; x.len()];
        // The expression scratch must hold the most variables any start expression reads;
        // the half-map says how many when the first guess is short.
        let mut buf = vec![0.0; 64];
        loop {
            match self
                .map
                .start_state_to(x, &mut y, None, &mut buf, &mut grad)
            {
                Err(PointFailure::DimensionMismatch {
                    what: "buf",
                    expected,
                    ..
                }) if expected > buf.len() => buf.resize(expected, 0.0),
                r => return r.map(|()| y).map_err(StepsError::StartState),
            }
        }
    }

    /// The grab event of step `step` compiled for the tree `model` (equations `eom`), and
    /// as the integrators' event set, reading the unknowns `x`.
    fn grab(
        &self,
        step: usize,
        model: &Model,
        eom: &Arc<Eom>,
        x: &[f64],
    ) -> Result<(Compiled, SectionEvent), StepsError> {
        let compiled = Compiled::new(
            model,
            self.map.unknown_names(),
            &self.grab_event(step),
            Scope::State,
            "steps.grab.event",
        )
        .map_err(StepsError::Expression)?;
        let grab = &self.spec.grab;
        let spec = EventSpec {
            direction: Direction::from(grab.direction),
            occurrence: grab.occurrence,
        };
        let when = grab
            .when
            .as_ref()
            .map(|w| {
                Compiled::new(
                    model,
                    self.map.unknown_names(),
                    &self.fill(step, w),
                    Scope::State,
                    "steps.grab.when",
                )
            })
            .transpose()
            .map_err(StepsError::Expression)?;
        let ev = SectionEvent::new(eom.clone(), compiled.clone(), spec, x).with_when(when);
        Ok((compiled, ev))
    }

    /// One step of the tree `model` from state `y` at time `t`: `Ok(Err(t))` when the
    /// observer stopped it at `t`.
    #[allow(clippy::too_many_arguments)]
    fn step(
        &self,
        step: usize,
        model: &Model,
        t: f64,
        y: &[f64],
        x: &[f64],
        opts: &WalkOptions,
        obs: &mut impl WalkObserver,
    ) -> Result<Result<StepReport, f64>, StepsError> {
        let event = self.grab_event(step);
        let eom = Arc::new(Eom::new(model));
        let (_, mut ev) = self.grab(step, model, &eom, x)?;
        let grab = &self.spec.grab;
        let mut sys = MultibodySystem::new(eom.clone());
        let tol = Tolerances::scalar(opts.tolerance, opts.tolerance);
        let mut solver = Solver::new(opts.method, y.len(), tol).map_err(StepsError::Setup)?;
        solver.reset(t, y).map_err(StepsError::Setup)?;
        obs.on_stance(step, model, &eom);
        let mut tagged = Tagged {
            step,
            eom: &eom,
            inner: obs,
        };
        let failed = |error| StepsError::Integration { step, error };
        if self.spec.after > 0.0 {
            let stop = solver
                .integrate(&mut sys, &mut (), t + self.spec.after, &mut tagged)
                .map_err(failed)?;
            if let Stop::Observer { t } = stop {
                return Ok(Err(t));
            }
        }
        let stop = solver
            .integrate(&mut sys, &mut ev, t + grab.t_max, &mut tagged)
            .map_err(failed)?;
        let t_impact = match stop {
            Stop::Event { t, .. } => t,
            Stop::Observer { t } => return Ok(Err(t)),
            _ => {
                return Err(StepsError::GrabNotFound {
                    step,
                    event,
                    t_max: grab.t_max,
                })
            }
        };
        let state_before = solver.state().1.to_vec();
        let (body, point) = self.contact(step);
        let impact = plastic_impact(model, &state_before, body, point)
            .map_err(|error| StepsError::Impact { step, error })?;
        Ok(Ok(StepReport {
            step,
            t_start: t,
            t_impact,
            contact: (body.to_string(), point.to_string()),
            state_before,
            impact,
            stats: solver.stats(),
        }))
    }
}

/// A [`WalkObserver`] as the integrator's [`StepObserver`] during one step.
struct Tagged<'o, 'e, O> {
    step: usize,
    eom: &'e Eom,
    inner: &'o mut O,
}

impl<O: WalkObserver> StepObserver for Tagged<'_, '_, O> {
    fn on_step(&mut self, dense: &DenseStep<'_>) -> ControlFlow<()> {
        self.inner.on_step(self.step, self.eom, dense)
    }
}
