//! Event functions and their location on the dense output.
//!
//! An [`EventSet`] is a vector of scalar functions `g_i(t, y)`; an event is a sign change of
//! one of them. The set is kept apart from the [`OdeSystem`](super::OdeSystem) because the
//! half-map, not the model, owns the section conditions.
//!
//! After each accepted step the tracker samples every `g_i` at the ends of [`SUBINTERVALS`]
//! equal parts of the step, using the interpolant (no right-hand-side calls), so that a dip
//! through zero and back within one step is seen as long as it spans one sample. Sign changes
//! are filtered by [`Direction`], counted per event, and the earliest crossing that reaches
//! its event's [`EventSpec::occurrence`] is refined with [`find_root`] on the dense output.

use super::dense::DenseStep;
use super::root::find_root;

/// Number of equal parts of each step at whose ends the event functions are sampled.
pub(crate) const SUBINTERVALS: usize = 4;

/// Absolute tolerance (s) on a located event time; refinement also stops at float resolution.
pub(crate) const EVENT_T_TOL: f64 = 1e-13;

/// Which sign changes of an event function count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// From negative to positive.
    Rising,
    /// From positive to negative.
    Falling,
    /// Either way.
    Either,
}

impl Direction {
    /// Returns true if and only if a change from sign `from` to sign `to` (each ±1) counts.
    #[inline]
    fn accepts(self, from: i8, to: i8) -> bool {
        match self {
            Direction::Rising => from < 0 && to > 0,
            Direction::Falling => from > 0 && to < 0,
            Direction::Either => from != to,
        }
    }
}

/// How one event function is treated by `integrate()`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventSpec {
    /// Which sign changes qualify.
    pub direction: Direction,
    /// Stop at the k-th qualifying crossing within one `integrate()` call (k ≥ 1); earlier
    /// crossings are counted and passed. `0` means the event never stops the integration.
    pub occurrence: usize,
}

/// A set of event functions `g_i(t, y)`, `i < len()`, evaluated together.
pub trait EventSet {
    /// Number of event functions.
    fn len(&self) -> usize;

    /// Returns true if and only if the set has no event functions.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Direction filter and stopping occurrence of event `i`; read once per `integrate()`
    /// call.
    fn spec(&self, i: usize) -> EventSpec;

    /// Writes all `g_i(t, y)` into `g` (length [`len`](EventSet::len)); `t` in s. Called
    /// several times per step and during root finding: it must not allocate.
    fn eval(&mut self, t: f64, y: &[f64], g: &mut [f64]);
}

/// No events.
impl EventSet for () {
    #[inline]
    fn len(&self) -> usize {
        0
    }

    fn spec(&self, _i: usize) -> EventSpec {
        EventSpec {
            direction: Direction::Either,
            occurrence: 0,
        }
    }

    #[inline]
    fn eval(&mut self, _t: f64, _y: &[f64], _g: &mut [f64]) {}
}

#[inline]
fn sign(x: f64) -> i8 {
    if x > 0.0 {
        1
    } else if x < 0.0 {
        -1
    } else {
        // zero and NaN carry no sign information
        0
    }
}

/// Per-integrate() bookkeeping of the event functions. Buffers only grow, so after the first
/// call with a given number of events no allocation happens.
#[derive(Debug, Clone, Default)]
pub(crate) struct EventTracker {
    m: usize,
    specs: Vec<EventSpec>,
    /// Last nonzero sign of each g (0 if none seen yet in this call).
    sign: Vec<i8>,
    /// Value of g at the previous sample.
    g_prev: Vec<f64>,
    g_cur: Vec<f64>,
    g_tmp: Vec<f64>,
    count: Vec<usize>,
    y_tmp: Vec<f64>,
    t_prev: f64,
}

impl EventTracker {
    /// Returns true if and only if the current call tracks at least one event.
    #[inline]
    pub(crate) fn active(&self) -> bool {
        self.m > 0
    }

    /// Reads the specs and the initial signs at `(t, y)`; counts restart at zero.
    pub(crate) fn begin<E: EventSet>(&mut self, events: &mut E, t: f64, y: &[f64]) {
        let m = events.len();
        self.m = m;
        if m == 0 {
            return;
        }
        let fill = EventSpec {
            direction: Direction::Either,
            occurrence: 0,
        };
        self.specs.resize(m, fill);
        self.sign.resize(m, 0);
        self.g_prev.resize(m, 0.0);
        self.g_cur.resize(m, 0.0);
        self.g_tmp.resize(m, 0.0);
        self.count.resize(m, 0);
        self.y_tmp.resize(y.len(), 0.0);
        for (i, s) in self.specs[..m].iter_mut().enumerate() {
            *s = events.spec(i);
        }
        self.count[..m].fill(0);
        events.eval(t, y, &mut self.g_prev[..m]);
        for (s, &g) in self.sign[..m].iter_mut().zip(&self.g_prev[..m]) {
            *s = sign(g);
        }
        self.t_prev = t;
    }

    /// Scans the step of `dense` (which ends at the state `y_end`). Returns the event index
    /// and located time of the earliest crossing that reaches its stopping occurrence.
    pub(crate) fn scan<E: EventSet>(
        &mut self,
        events: &mut E,
        dense: &DenseStep<'_>,
        y_end: &[f64],
    ) -> Option<(usize, f64)> {
        let m = self.m;
        let t0 = dense.t_start();
        let t1 = dense.t_end();
        let span = t1 - t0;
        for j in 1..=SUBINTERVALS {
            let tj = if j == SUBINTERVALS {
                events.eval(t1, y_end, &mut self.g_cur[..m]);
                t1
            } else {
                let tj = t0 + span * (j as f64 / SUBINTERVALS as f64);
                dense.eval_unchecked(tj, &mut self.y_tmp);
                events.eval(tj, &self.y_tmp, &mut self.g_cur[..m]);
                tj
            };
            let mut best: Option<(usize, f64)> = None;
            for i in 0..m {
                let s_new = sign(self.g_cur[i]);
                if s_new == 0 {
                    continue;
                }
                let s_old = self.sign[i];
                self.sign[i] = s_new;
                if s_old == 0 || s_old == s_new {
                    continue;
                }
                let spec = self.specs[i];
                if !spec.direction.accepts(s_old, s_new) {
                    continue;
                }
                self.count[i] += 1;
                if self.count[i] != spec.occurrence {
                    continue;
                }
                let te = self.locate(events, dense, i, self.t_prev, tj);
                match best {
                    Some((_, tb)) if tb <= te => {}
                    _ => best = Some((i, te)),
                }
            }
            if best.is_some() {
                return best;
            }
            std::mem::swap(&mut self.g_prev, &mut self.g_cur);
            self.t_prev = tj;
        }
        None
    }

    /// Refines the crossing of event `i` in `[ta, tb]` on the interpolant.
    fn locate<E: EventSet>(
        &mut self,
        events: &mut E,
        dense: &DenseStep<'_>,
        i: usize,
        ta: f64,
        tb: f64,
    ) -> f64 {
        let m = self.m;
        let (fa, fb) = (self.g_prev[i], self.g_cur[i]);
        let y_tmp = &mut self.y_tmp;
        let g_tmp = &mut self.g_tmp[..m];
        find_root(
            |t| {
                dense.eval_unchecked(t, y_tmp);
                events.eval(t, y_tmp, g_tmp);
                g_tmp[i]
            },
            ta,
            tb,
            fa,
            fb,
            EVENT_T_TOL,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_direction_filter() {
        assert!(Direction::Rising.accepts(-1, 1));
        assert!(!Direction::Rising.accepts(1, -1));
        assert!(Direction::Falling.accepts(1, -1));
        assert!(!Direction::Falling.accepts(-1, 1));
        assert!(Direction::Either.accepts(1, -1) && Direction::Either.accepts(-1, 1));
    }

    #[test]
    fn test_sign_of_zero_and_nan_is_unknown() {
        assert_eq!(sign(0.0), 0);
        assert_eq!(sign(-0.0), 0);
        assert_eq!(sign(f64::NAN), 0);
        assert_eq!(sign(-1e-300), -1);
    }
}
