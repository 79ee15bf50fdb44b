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
