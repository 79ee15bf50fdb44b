//! Event functions and their location on the dense output.
//!
//! An [`EventSet`] is a vector of scalar functions `g_i(t, y)`; an event is a sign change of
//! one of them. The set is kept apart from the [`OdeSystem`](super::OdeSystem) because the
//! half-map, not the model, owns the section conditions.
//!
//! After each accepted step the tracker looks for sign changes of every `g_i` on the
//! interpolant (no right-hand-side calls). Sign changes are filtered by [`Direction`],
//! counted per event, and the earliest crossing that reaches its event's
//! [`EventSpec::occurrence`] is refined with [`find_root`] on the dense output.
//!
//! Where to look depends on what the event set says about its functions:
//!
//! - A general `g_i(t, y)` is sampled at the ends of [`SUBINTERVALS`] equal parts of the
//!   step, so that a dip through zero and back within one step is seen as long as it spans
//!   one sample.
//! - A level of one state component, `g_i = y_j − c` ([`EventSet::component_level`]), is a
//!   polynomial in the step's normalised time, and its Bernstein coefficients bound it over
//!   the step. The step is bisected (de Casteljau) until every piece either provably has no
//!   root (all coefficients of one sign) or provably exactly one (one sign change in the
//!   coefficients, by Descartes' rule of signs for the Bernstein basis), down to
//!   2^−[`MAX_DEPTH`] of the step. The piece ends are the samples. Most steps are settled
//!   by the first test, at the cost of a few flops instead of evaluating the whole state at
//!   three interior points, and two crossings inside one step are found however close they
//!   are (down to that resolution), where sampling misses any pair between two samples.
//!   Refinement then evaluates that one component only.
//!
//! An event may also have an arming rule ([`EventSet::has_arming`]): each of its crossings
//! that passes the direction filter is located, and counted towards the occurrence only
//! where [`EventSet::armed`] accepts the state there (a heel strike that counts only with
//! the stance leg past the vertical). Such events are always sampled.

use super::dense::{bernstein, DenseStep, Interpolant};
use super::root::find_root;

/// Number of equal parts of each step at whose ends the event functions are sampled.
pub(crate) const SUBINTERVALS: usize = 4;

/// Absolute tolerance (s) on a located event time; refinement also stops at float resolution.
pub(crate) const EVENT_T_TOL: f64 = 1e-13;

/// Deepest bisection of a step when isolating the roots of a component level: pieces of
/// 2^−16 of the step are sampled at their ends instead of being split further (only ever
/// reached at a tangency or a root within rounding of a piece end).
pub(crate) const MAX_DEPTH: usize = 16;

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

    /// `Some((j, c))` if and only if event function `i` is `g_i(t, y) = y[j] − c` for every
    /// `t` and `y` (a level of one state component; `c` in the units of `y[j]`). The
    /// tracker then works on that component's interpolant alone, with roots excluded or
    /// isolated exactly instead of sampled (see the module documentation); [`eval`]
    /// is still called at the start of each `integrate()` call. Read once per call.
    /// Default: `None`.
    ///
    /// [`eval`]: EventSet::eval
    fn component_level(&self, i: usize) -> Option<(usize, f64)> {
        let _ = i;
        None
    }

    /// Returns true if and only if event `i` has an arming rule: then each of its
    /// crossings that passes the direction filter is located and counted only where
    /// [`armed`](EventSet::armed) says so. Read once per `integrate()` call. Default: false.
    fn has_arming(&self, i: usize) -> bool {
        let _ = i;
        false
    }

    /// Whether a crossing of event `i` located at `(t, y)` counts (only called for events
    /// with [`has_arming`](EventSet::has_arming)). Must not allocate. Default: true.
    fn armed(&mut self, i: usize, t: f64, y: &[f64]) -> bool {
        let _ = (i, t, y);
        true
    }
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
    /// `(j, c)` per event when every event is a component level `y_j − c`.
    levels: Vec<(usize, f64)>,
    /// True if and only if every event of the current call is a component level (and none
    /// has an arming rule).
    all_levels: bool,
    /// Whether each event has an arming rule ([`EventSet::has_arming`]).
    arming: Vec<bool>,
    /// Last nonzero sign of each g (0 if none seen yet in this call).
    sign: Vec<i8>,
    /// Time and value of g at the previous sample of each event.
    t_prev: Vec<f64>,
    g_prev: Vec<f64>,
    g_cur: Vec<f64>,
    g_tmp: Vec<f64>,
    count: Vec<usize>,
    y_tmp: Vec<f64>,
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
        self.t_prev.resize(m, 0.0);
        self.g_prev.resize(m, 0.0);
        self.g_cur.resize(m, 0.0);
        self.g_tmp.resize(m, 0.0);
        self.count.resize(m, 0);
        self.y_tmp.resize(y.len(), 0.0);
        for (i, s) in self.specs[..m].iter_mut().enumerate() {
            *s = events.spec(i);
        }
        self.levels.clear();
        for i in 0..m {
            match events.component_level(i) {
                Some((j, _)) if j >= y.len() => break,
                Some(level) => self.levels.push(level),
                None => break,
            }
        }
        self.arming.clear();
        self.arming.extend((0..m).map(|i| events.has_arming(i)));
        // An armed event is checked at each located crossing, on the sampled path.
        self.all_levels = self.levels.len() == m && !self.arming.contains(&true);
        self.count[..m].fill(0);
        events.eval(t, y, &mut self.g_prev[..m]);
        for (s, &g) in self.sign[..m].iter_mut().zip(&self.g_prev[..m]) {
            *s = sign(g);
        }
        self.t_prev[..m].fill(t);
    }

    /// Takes the sample `g` of event `i` at time `tj`. Returns true if and only if it
    /// completes the crossing that reaches the event's occurrence; the crossing then lies
    /// between the previous sample (`t_prev[i]`, `g_prev[i]`, not yet overwritten) and this
    /// one. A zero sample carries no sign and changes nothing.
    #[inline]
    fn sample(&mut self, i: usize, g: f64) -> bool {
        self.crossed(i, g) && self.reached(i)
    }

    /// Counts a qualifying crossing of event `i`; returns true if and only if it is the
    /// stopping one.
    #[inline]
    fn reached(&mut self, i: usize) -> bool {
        self.count[i] += 1;
        self.count[i] == self.specs[i].occurrence
    }

    /// Takes the sample `g` of event `i`: returns true if and only if it completes a
    /// crossing that passes the direction filter (not yet counted).
    #[inline]
    fn crossed(&mut self, i: usize, g: f64) -> bool {
        let s_new = sign(g);
        if s_new == 0 {
            return false;
        }
        let s_old = self.sign[i];
        self.sign[i] = s_new;
        if s_old == 0 || s_old == s_new {
            return false;
        }
        self.specs[i].direction.accepts(s_old, s_new)
    }

    /// Scans the step of `dense` (which ends at the state `y_end`). Returns the event index
    /// and located time of the earliest crossing that reaches its stopping occurrence.
    pub(crate) fn scan<E: EventSet>(
        &mut self,
        events: &mut E,
        dense: &DenseStep<'_>,
        y_end: &[f64],
    ) -> Option<(usize, f64)> {
        // Level events on the Dormand–Prince interpolants (nested form, 5 or 8 coefficients)
        // are isolated exactly; Radau's collocation polynomial is sampled like any event.
        match (self.all_levels, dense.form()) {
            (true, Interpolant::Dopri5) => return self.scan_levels::<5>(dense, y_end),
            (true, Interpolant::Dop853) => return self.scan_levels::<8>(dense, y_end),
            _ => {}
        }
        let m = self.m;
        for j in 1..=SUBINTERVALS {
            let tj = dense.time_at(j as f64 / SUBINTERVALS as f64);
            if j == SUBINTERVALS {
                events.eval(tj, y_end, &mut self.g_cur[..m]);
            } else {
                dense.eval_unchecked(tj, &mut self.y_tmp);
                events.eval(tj, &self.y_tmp, &mut self.g_cur[..m]);
            }
            let mut best: Option<(usize, f64)> = None;
            for i in 0..m {
                let te = if self.arming[i] {
                    if !self.crossed(i, self.g_cur[i]) {
                        continue;
                    }
                    let te = self.locate(events, dense, i, tj);
                    dense.eval_unchecked(te, &mut self.y_tmp);
                    if !events.armed(i, te, &self.y_tmp) || !self.reached(i) {
                        continue;
                    }
                    te
                } else {
                    if !self.sample(i, self.g_cur[i]) {
                        continue;
                    }
                    self.locate(events, dense, i, tj)
                };
                match best {
                    Some((_, tb)) if tb <= te => {}
                    _ => best = Some((i, te)),
                }
            }
            if best.is_some() {
                return best;
            }
            std::mem::swap(&mut self.g_prev, &mut self.g_cur);
            self.t_prev[..m].fill(tj);
        }
        None
    }

    /// [`scan`](Self::scan) when every event is a component level, on interpolants of `M`
    /// coefficients per component: each event's crossings in the step, isolated on its
    /// Bernstein form, and the earliest that reaches its occurrence.
    fn scan_levels<const M: usize>(
        &mut self,
        dense: &DenseStep<'_>,
        y_end: &[f64],
    ) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        for i in 0..self.m {
            let (j, c) = self.levels[i];
            if self.specs[i].occurrence == 0 {
                // never stops: counting its crossings cannot change the outcome
                continue;
            }
            let lv = Level { i, j, c };
            if let Some(te) = self.scan_level::<M>(lv, dense, y_end[j] - c) {
                match best {
                    Some((_, tb)) if tb <= te => {}
                    _ => best = Some((i, te)),
                }
            }
        }
        best
    }

    /// The crossings of a level event (`g_end` at the step end), in time order over the
    /// step; returns the located time of the one that reaches the occurrence.
    fn scan_level<const M: usize>(
        &mut self,
        lv: Level,
        dense: &DenseStep<'_>,
        g_end: f64,
    ) -> Option<f64> {
        let Level { j, c, .. } = lv;
        let coeffs = dense.component_coeffs::<M>(j);
        let tail: f64 = coeffs[1..].iter().map(|x| x.abs()).sum();
        // Rounding of the coefficients: values this close to zero may be either sign.
        let margin = 8.0 * M as f64 * f64::EPSILON * (c.abs() + coeffs[0].abs() + tail);
        // Every multiplier of the nested form (θ or 1 − θ) lies in [0, 1], so the component
        // stays within Σ_{k≥1} |c_k| of c_0 over the step: far from the level, no root and
        // no Bernstein form needed (most steps).
        if (coeffs[0] - c).abs() > tail + margin {
            return self.piece_end(lv, dense, 1.0, g_end);
        }
        let mut b = bernstein(coeffs);
        for v in &mut b {
            *v -= c;
        }
        if settled(&b, margin) {
            // the common case: no root in the step, or exactly one
            return self.piece_end(lv, dense, 1.0, g_end);
        }
        self.isolate(lv, dense, b, margin, g_end)
    }

    /// [`scan_level`](Self::scan_level) on a step whose coefficients `b` leave the roots
    /// open: bisects into pieces until each is [`settled`].
    #[inline(never)]
    fn isolate<const M: usize>(
        &mut self,
        lv: Level,
        dense: &DenseStep<'_>,
        b: [f64; M],
        margin: f64,
        g_end: f64,
    ) -> Option<f64> {
        // Depth-first, left piece first: pieces come off the stack in time order. A piece
        // of depth d leaves at most d right halves pending.
        let mut stack = [(0.0, 1.0, [0.0; M], 0usize); MAX_DEPTH + 1];
        stack[0].2 = b;
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let (s0, s1, q, depth) = stack[top];
            if depth < MAX_DEPTH && !settled(&q, margin) {
                let mid = 0.5 * (s0 + s1);
                let (left, right) = split_half(&q);
                stack[top] = (mid, s1, right, depth + 1);
                stack[top + 1] = (s0, mid, left, depth + 1);
                top += 2;
                continue;
            }
            let g = if s1 == 1.0 { g_end } else { q[M - 1] };
            if let Some(te) = self.piece_end(lv, dense, s1, g) {
                return Some(te);
            }
        }
        None
    }

    /// Takes the sample `g` of the level event at the end `s1` (normalised) of a piece; if
    /// it completes the stopping crossing, returns its located time.
    #[inline]
    fn piece_end(&mut self, lv: Level, dense: &DenseStep<'_>, s1: f64, g: f64) -> Option<f64> {
        let Level { i, j, c } = lv;
        let tj = dense.time_at(s1);
        if self.sample(i, g) {
            let (ta, fa) = (self.t_prev[i], self.g_prev[i]);
            return Some(find_root(
                |t| dense.eval_component(t, j) - c,
                ta,
                tj,
                fa,
                g,
                EVENT_T_TOL,
            ));
        }
        self.t_prev[i] = tj;
        self.g_prev[i] = g;
        None
    }

    /// Refines the crossing of event `i` between its previous sample and `(tb, g_cur[i])`
    /// on the interpolant.
    fn locate<E: EventSet>(
        &mut self,
        events: &mut E,
        dense: &DenseStep<'_>,
        i: usize,
        tb: f64,
    ) -> f64 {
        let m = self.m;
        let (ta, fa, fb) = (self.t_prev[i], self.g_prev[i], self.g_cur[i]);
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

/// Event `i` of a set whose events are all component levels: `g_i = y_j − c`.
#[derive(Debug, Clone, Copy)]
struct Level {
    i: usize,
    j: usize,
    c: f64,
}

/// Returns true if and only if the polynomial with Bernstein coefficients `q` on a piece
/// has no root there (all coefficients beyond `margin` and of one sign) or exactly one
/// (no coefficient within `margin` of zero and one sign change between neighbours, which by
/// Descartes' rule for the Bernstein basis bounds the number of roots and fixes its parity).
#[inline]
fn settled<const M: usize>(q: &[f64; M], margin: f64) -> bool {
    let mut changes = 0;
    for k in 0..M {
        if !(q[k].abs() > margin) {
            return false;
        }
        if k > 0 && (q[k] > 0.0) != (q[k - 1] > 0.0) {
            changes += 1;
        }
    }
    changes <= 1
}

/// De Casteljau subdivision at the midpoint: the Bernstein coefficients of the two halves.
#[inline]
fn split_half<const M: usize>(q: &[f64; M]) -> ([f64; M], [f64; M]) {
    let mut left = [0.0; M];
    let mut right = [0.0; M];
    let mut w = *q;
    for r in 0..M {
        left[r] = w[0];
        right[M - 1 - r] = w[M - 1 - r];
        for k in 0..M - 1 - r {
            w[k] = 0.5 * (w[k] + w[k + 1]);
        }
    }
    (left, right)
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
