//! The section event (or a phase's exit event) as an [`EventSet`] of the integrators: an
//! expression of the state, the time and the unknowns, with its direction and crossing count.

use std::sync::Arc;

use gaitfind_dynamics::ode::{EventSet, EventSpec};
use gaitfind_dynamics::{Eom, Workspace};

use crate::quantity::{Compiled, Inputs};

/// The section event as an [`EventSet`] over `[q, q̇, …]` (extra components ignored).
#[derive(Debug, Clone)]
pub struct SectionEvent {
    eom: Arc<Eom>,
    expr: Compiled,
    spec: EventSpec,
    /// The unknowns the event function may read.
    pub(super) x: Vec<f64>,
    qdd: Vec<f64>,
    buf: Vec<f64>,
    ws: Workspace<f64>,
    /// The state component the event function is, when it is one (the common case).
    direct: Option<usize>,
    /// The arming rule: a crossing counts only where this is positive.
    when: Option<Compiled>,
    /// Scratch for the angles' bounds when the event can be shown not to occur
    /// ([`cannot_occur`](Self::cannot_occur)); `None` when it never can.
    reach: Option<Vec<[f64; 2]>>,
}

impl SectionEvent {
    /// An event at the zeros of `expr`, which may read the unknowns `x`.
    pub fn new(eom: Arc<Eom>, expr: Compiled, spec: EventSpec, x: &[f64]) -> Self {
        let n = eom.n_coords();
        let k = expr.vars().len().max(1);
        let ws = eom.workspace();
        let direct = expr.state_component(n);
        let reach =
            (eom.never_gains_energy() && expr.affine_in_positions()).then(|| vec![[0.0; 2]; n]);
        Self {
            eom,
            expr,
            spec,
            x: x.to_vec(),
            qdd: vec![0.0; n],
            buf: vec![0.0; k],
            ws,
            direct,
            when: None,
            reach,
        }
    }

    /// Returns true if and only if the event cannot occur on any motion from `(t, y)`:
    /// the energy keeps the tree where the event function does not vanish (the tree is
    /// pinned and gains no energy, and the function is affine in angles and point
    /// positions; see [`Eom::angle_reach`] and [`Compiled::range_over`]). False whenever
    /// that cannot be shown; `x` must hold the unknowns.
    pub fn cannot_occur(&mut self, t: f64, y: &[f64]) -> bool {
        let Some(bounds) = &mut self.reach else {
            return false;
        };
        let n = self.eom.n_coords();
        let (q, qd) = y[..2 * n].split_at(n);
        if !self.eom.angle_reach(q, qd, bounds, &mut self.ws) {
            return false;
        }
        let inp = Inputs {
            t,
            x: &self.x,
            y,
            qdd: None,
        };
        match self.expr.range_over(&self.eom, &inp, bounds, &mut self.buf) {
            Some([lo, hi]) => lo > 0.0 || hi < 0.0,
            None => false,
        }
    }

    /// The same event with the arming rule `when` (a crossing counts only where `when` is
    /// positive at the crossing; `None`: every crossing counts).
    pub fn with_when(mut self, when: Option<Compiled>) -> Self {
        if let Some(w) = &when {
            let k = w.vars().len().max(self.buf.len());
            self.buf.resize(k, 0.0);
        }
        self.when = when;
        self
    }

    /// The event function (`when` false) or the arming rule (`when` true) at `(t, y)`,
    /// with the accelerations when it needs them.
    fn value(&mut self, when: bool, t: f64, y: &[f64]) -> f64 {
        let c = match (when, &self.when) {
            (true, Some(w)) => w,
            _ => &self.expr,
        };
        let n = self.eom.n_coords();
        let qdd = if c.needs_accel() {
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
        c.eval(&self.eom, &inp, &mut self.buf)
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
        g[0] = self.value(false, t, y);
    }
    fn has_arming(&self, _i: usize) -> bool {
        self.when.is_some()
    }
    fn armed(&mut self, _i: usize, t: f64, y: &[f64]) -> bool {
        self.when.is_none() || self.value(true, t, y) > 0.0
    }
}
