//! Named quantities of a state and the expressions over them that describe start states,
//! section events and conditions.
//!
//! Names a model file can use (bodies and points by their names in the file):
//!
//! ```text
//! th_<body>  dth_<body>  ddth_<body>            angle (rad), rate, angular acceleration
//! x_<body>_<point>  y_…  vx_…  vy_…  ax_…  ay_…   point position (m), velocity, acceleration
//! x_base  y_base  dx_base  dy_base               floating root point
//! fx_pin  fy_pin                                 force of the support on the pinned root (N)
//! t                                              time since the start of the half-map (s)
//! <parameter>  <unknown>                         model parameters and the search's unknowns
//! ```
//!
//! Every expression is compiled once into the list of quantities it reads and the
//! symbolic partial derivatives with respect to each, so that a directional derivative of
//! the expression along a state-space tangent is exact: the quantities are evaluated on
//! dual numbers and combined with the partials by the chain rule.

use gaitfind_dynamics::model::params::MAX_DIFF_OPS;
use gaitfind_dynamics::model::Expr;
use gaitfind_dynamics::{Dual, Eom, Model, Scalar, Vec2};

use crate::error::SearchError;

/// One named quantity, resolved against a model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Quantity {
    /// A model parameter's value.
    Const(f64),
    /// The k-th unknown of the search.
    Unknown(usize),
    /// Time since the start of the half-map (s).
    Time,
    /// Generalized coordinate i.
    Coord(usize),
    /// Rate of generalized coordinate i.
    Rate(usize),
    /// Acceleration of generalized coordinate i.
    Accel(usize),
    /// A point's position (`axis` 0 = x, 1 = y).
    Pos {
        /// Body index.
        body: usize,
        /// Point in the body frame (m).
        local: Vec2,
        /// 0 = x, 1 = y.
        axis: usize,
    },
    /// A point's velocity.
    Vel {
        /// Body index.
        body: usize,
        /// Point in the body frame (m).
        local: Vec2,
        /// 0 = x, 1 = y.
        axis: usize,
    },
    /// The support's force on the pinned root point (`axis` 0 = x, 1 = y; N).
    PinForce {
        /// 0 = x, 1 = y.
        axis: usize,
    },
    /// A point's acceleration.
    Acc {
        /// Body index.
        body: usize,
        /// Point in the body frame (m).
        local: Vec2,
        /// 0 = x, 1 = y.
        axis: usize,
    },
}

impl Quantity {
    /// Returns true if and only if evaluating this quantity needs the accelerations.
    pub fn needs_accel(&self) -> bool {
        matches!(
            self,
            Quantity::Accel(_) | Quantity::Acc { .. } | Quantity::PinForce { .. }
        )
    }
    /// Returns true if and only if this quantity depends on the state.
    pub fn needs_state(&self) -> bool {
        !matches!(
            self,
            Quantity::Const(_) | Quantity::Unknown(_) | Quantity::Time
        )
    }
}

/// Resolves a name to a quantity (unknowns, time and parameters first, then state
/// quantities). [`meanings`] lists every reading of a name; a search refuses names with
/// more than one ([`check_names`]).
pub fn resolve(model: &Model, unknowns: &[String], name: &str) -> Option<Quantity> {
    meanings(model, unknowns, name)
        .into_iter()
        .next()
        .map(|m| m.0)
}

/// Every quantity `name` can mean, with a description of each, in [`resolve`]'s order.
pub fn meanings(model: &Model, unknowns: &[String], name: &str) -> Vec<(Quantity, String)> {
    let mut out = Vec::new();
    if let Some(k) = unknowns.iter().position(|u| u == name) {
        out.push((Quantity::Unknown(k), format!("unknown `{name}`")));
    }
    if name == "t" {
        out.push((Quantity::Time, "the time `t`".into()));
    }
    if let Some(v) = model.parameters().get(name) {
        out.push((Quantity::Const(v), format!("parameter `{name}`")));
    }
    let base = model.base_dofs();
    if base == 0 {
        match name {
            "fx_pin" => out.push((Quantity::PinForce { axis: 0 }, "the pin force".into())),
            "fy_pin" => out.push((Quantity::PinForce { axis: 1 }, "the pin force".into())),
            _ => {}
        }
    }
    if base == 2 {
        let q = match name {
            "x_base" => Some(Quantity::Coord(0)),
            "y_base" => Some(Quantity::Coord(1)),
            "dx_base" => Some(Quantity::Rate(0)),
            "dy_base" => Some(Quantity::Rate(1)),
            _ => None,
        };
        if let Some(q) = q {
            out.push((q, "the floating root point's coordinate".into()));
        }
    }
    for (prefix, make, what) in [
        (
            "ddth_",
            Quantity::Accel as fn(usize) -> Quantity,
            "angular acceleration",
        ),
        ("dth_", Quantity::Rate, "angular rate"),
        ("th_", Quantity::Coord, "angle"),
    ] {
        if let Some(b) = name.strip_prefix(prefix) {
            if let Some(i) = model.body_index(b) {
                out.push((
                    make(model.angle_coord(i)),
                    format!("the {what} of body `{b}`"),
                ));
            }
        }
    }
    for (prefix, kind, axis) in [
        ("vx_", 1, 0),
        ("vy_", 1, 1),
        ("ax_", 2, 0),
        ("ay_", 2, 1),
        ("x_", 0, 0),
        ("y_", 0, 1),
    ] {
        if let Some(rest) = name.strip_prefix(prefix) {
            // `<body>_<point>`: body names may contain underscores, so try every split.
            for (i, _) in rest.match_indices('_') {
                let (b, p) = (&rest[..i], &rest[i + 1..]);
                if let Some((body, local)) = model.find_point(b, p) {
                    let q = match kind {
                        0 => Quantity::Pos { body, local, axis },
                        1 => Quantity::Vel { body, local, axis },
                        _ => Quantity::Acc { body, local, axis },
                    };
                    out.push((q, format!("a coordinate of point `{p}` of body `{b}`")));
                }
            }
        }
    }
    out
}

/// Refuses names with two meanings: a parameter or unknown named like a state quantity
/// of `model` (`th_a`, `y_b_tip`, `t`), two body/point pairs that give the same quantity
/// name (body `a` with point `b_c` and body `a_b` with point `c` are both `y_a_b_c`), and
/// unknowns named like exmex's constants (`e`, `PI`). `place` names the search.
///
/// # Errors
/// [`SearchError::NameClash`] naming the name and both meanings.
pub fn check_names(model: &Model, unknowns: &[String], place: &str) -> Result<(), SearchError> {
    let clash = |name: &str, m: &[(Quantity, String)]| SearchError::NameClash {
        place: place.to_string(),
        name: name.to_string(),
        first: m[0].1.clone(),
        second: m[1].1.clone(),
    };
    for u in unknowns {
        if gaitfind_dynamics::model::params::RESERVED_NAMES.contains(&u.as_str()) {
            return Err(SearchError::NameClash {
                place: place.to_string(),
                name: u.clone(),
                first: format!("unknown `{u}`"),
                second: "a constant of the expression parser".into(),
            });
        }
    }
    let mut names: Vec<String> = vec!["t".into()];
    names.extend(model.parameters().iter().map(|(n, _)| n.to_string()));
    names.extend(unknowns.iter().cloned());
    for b in model.bodies() {
        for p in ["th_", "dth_", "ddth_"] {
            names.push(format!("{p}{}", b.name));
        }
        for (pn, _) in &b.points {
            // Velocity and acceleration names clash exactly when positions do.
            names.push(format!("x_{}_{pn}", b.name));
        }
    }
    for n in &names {
        let m = meanings(model, unknowns, n);
        if m.len() > 1 {
            return Err(clash(n, &m));
        }
    }
    Ok(())
}

/// What an expression may refer to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// Only parameters and unknowns (start states).
    Start,
    /// Parameters, unknowns, time and state quantities (events, conditions).
    State,
}

/// An expression compiled against a model.
#[derive(Debug, Clone)]
pub struct Compiled {
    text: String,
    expr: Expr,
    vars: Vec<Quantity>,
    /// `None` for parameters.
    partials: Vec<Option<Expr>>,
    needs_accel: bool,
    /// True when the expression is its single variable (fast path).
    single: bool,
    /// When the expression is the sum or the difference of two of its variables, as
    /// `th_support - theta_rel` (the usual exit event), their indices and whether it is
    /// the difference: evaluated as that one operation, which is all the interpreter
    /// computes for it (fast path, the same bits).
    two: Option<(usize, bool, usize)>,
    /// True when the expression is affine in the state quantities it reads, and those are
    /// angles and point positions only ([`Compiled::range_over`]).
    affine_in_positions: bool,
}

/// Values of the inputs of an evaluation: time, unknowns, state `[q, q̇]` and (if needed)
/// accelerations.
pub struct Inputs<'a, S> {
    /// Time (s).
    pub t: S,
    /// The unknowns.
    pub x: &'a [S],
    /// The state `[q, q̇]`.
    pub y: &'a [S],
    /// The accelerations, when some quantity needs them.
    pub qdd: Option<&'a [S]>,
}

impl Compiled {
    /// Compiles `text`; `what` names the place for error messages (`search.k1.conditions[0]`).
    ///
    /// # Errors
    /// [`SearchError::Expression`] for a parse error, an unknown name, or a state quantity
    /// used where only parameters and unknowns are allowed.
    pub fn new(
        model: &Model,
        unknowns: &[String],
        text: &str,
        scope: Scope,
        what: &str,
    ) -> Result<Self, SearchError> {
        let err = |reason: String| SearchError::Expression {
            place: what.to_string(),
            text: text.to_string(),
            reason,
        };
        let expr = Expr::parse(text).map_err(|e| err(e.to_string()))?;
        let ops = expr.n_operators();
        if ops > MAX_DIFF_OPS {
            return Err(err(format!(
                "{ops} operators, more than the {MAX_DIFF_OPS} a search expression may have \
                 (define parts of it as parameters)"
            )));
        }
        let mut vars = Vec::new();
        for n in expr.var_names() {
            let mut m = meanings(model, unknowns, n);
            if m.len() > 1 {
                return Err(err(format!(
                    "`{n}` is both {} and {}; rename one",
                    m[0].1, m[1].1
                )));
            }
            let q = m.pop().map(|m| m.0).ok_or_else(|| {
                err(format!(
                    "unknown name `{n}` (not a parameter, unknown or quantity such as th_<body>, dth_<body>, y_<body>_<point>)"
                ))
            })?;
            if scope == Scope::Start && (q.needs_state() || q == Quantity::Time) {
                return Err(err(format!("`{n}` depends on the state; a start state may use only parameters and unknowns")));
            }
            vars.push(q);
        }
        // A parameter's partial is never used (its tangent is zero): skip differentiating.
        let partials = (0..vars.len())
            .map(|i| match vars[i] {
                Quantity::Const(_) => Ok(None),
                _ => expr.partial(i).map(Some).map_err(|e| err(e.to_string())),
            })
            .collect::<Result<Vec<_>, _>>()?;
        let needs_accel = vars.iter().any(Quantity::needs_accel);
        let single = vars.len() == 1 && text.trim() == expr.var_names()[0];
        let two = sum_or_difference(text, expr.var_names());
        let affine_in_positions = affine_in_positions(&vars, &partials);
        Ok(Self {
            text: text.to_string(),
            expr,
            vars,
            partials,
            needs_accel,
            single,
            two,
            affine_in_positions,
        })
    }

    /// The source text.
    pub fn text(&self) -> &str {
        &self.text
    }
    /// Returns true if and only if evaluation needs the accelerations.
    pub fn needs_accel(&self) -> bool {
        self.needs_accel
    }
    /// `Some(i)` when the expression is just the state component `y[i]` (a coordinate or
    /// a rate): event functions then read it directly.
    pub fn state_component(&self, n_coords: usize) -> Option<usize> {
        match (self.single, self.vars.first()) {
            (true, Some(Quantity::Coord(i))) => Some(*i),
            (true, Some(Quantity::Rate(i))) => Some(n_coords + i),
            _ => None,
        }
    }

    /// The quantities read.
    pub fn vars(&self) -> &[Quantity] {
        &self.vars
    }

    /// Returns true if and only if [`range_over`](Self::range_over) can bound the value:
    /// besides parameters and unknowns the expression reads only angles and point
    /// positions, and is affine in them (its derivative by each of them mentions none of
    /// them), as `th_support - theta_rel` or `y_swing_foot` are.
    pub fn affine_in_positions(&self) -> bool {
        self.affine_in_positions
    }

    /// The range of the value over every state whose angles lie in `bounds` (from
    /// [`Eom::angle_reach`], on a pinned tree) at the time and unknowns of `inp`, whose
    /// state is one of them: `[min, max]`, each quantity's range weighted by its constant
    /// coefficient. `None` unless [`affine_in_positions`](Self::affine_in_positions), or
    /// when a value is not finite. `buf` is scratch of length ≥ `vars().len()`.
    pub fn range_over(
        &self,
        eom: &Eom,
        inp: &Inputs<'_, f64>,
        bounds: &[[f64; 2]],
        buf: &mut [f64],
    ) -> Option<[f64; 2]> {
        if !self.affine_in_positions {
            return None;
        }
        let k = self.vars.len();
        self.quantities(eom, inp, buf);
        let here = if self.single {
            buf[0]
        } else {
            self.expr.eval_slice(&buf[..k]).ok()?
        };
        let mut range = [here, here];
        for (i, v) in self.vars.iter().enumerate() {
            let [lo, hi] = match *v {
                Quantity::Coord(j) => bounds[j],
                Quantity::Pos { body, local, axis } => {
                    eom.point_range(body, local, axis, bounds)?
                }
                _ => continue,
            };
            let c = partial_at(&self.partials[i], &buf[..k]);
            if !(c.is_finite() && lo <= buf[i] && buf[i] <= hi) {
                return None;
            }
            if c != 0.0 {
                let (a, b) = (c * (lo - buf[i]), c * (hi - buf[i]));
                range[0] += a.min(b);
                range[1] += a.max(b);
            }
        }
        (!range[0].is_nan() && !range[1].is_nan()).then_some(range)
    }

    /// Evaluates the quantities into `buf` (len ≥ `vars().len()`).
    fn quantities<S: Scalar>(&self, eom: &Eom, inp: &Inputs<'_, S>, buf: &mut [S]) {
        let n = eom.n_coords();
        let (q, qd) = inp.y[..2 * n].split_at(n);
        for (b, v) in buf.iter_mut().zip(&self.vars) {
            *b = match *v {
                Quantity::Const(c) => S::cst(c),
                Quantity::Unknown(k) => inp.x[k],
                Quantity::Time => inp.t,
                Quantity::Coord(i) => q[i],
                Quantity::Rate(i) => qd[i],
                Quantity::Accel(i) => inp.qdd.map_or(S::cst(f64::NAN), |a| a[i]),
                Quantity::Pos { body, local, axis } => {
                    eom.point_pva(body, local, q, qd, None)[0][axis]
                }
                Quantity::Vel { body, local, axis } => {
                    eom.point_pva(body, local, q, qd, None)[1][axis]
                }
                Quantity::PinForce { axis } => match inp.qdd {
                    Some(a) => eom.pin_force_s(q, qd, a)[axis],
                    None => S::cst(f64::NAN),
                },
                Quantity::Acc { body, local, axis } => match inp.qdd {
                    Some(a) => eom.point_pva(body, local, q, qd, Some(a))[2][axis],
                    None => S::cst(f64::NAN),
                },
            };
        }
    }

    /// The value. `buf` is scratch of length ≥ `vars().len()`.
    pub fn eval(&self, eom: &Eom, inp: &Inputs<'_, f64>, buf: &mut [f64]) -> f64 {
        self.quantities(eom, inp, buf);
        if self.single {
            return buf[0];
        }
        if let Some((a, minus, b)) = self.two {
            let v = if minus {
                buf[a] - buf[b]
            } else {
                buf[a] + buf[b]
            };
            // As the interpreter's evaluation: a value that is not finite is NaN.
            return if v.is_finite() { v } else { f64::NAN };
        }
        self.expr
            .eval_slice(&buf[..self.vars.len()])
            .unwrap_or(f64::NAN)
    }

    /// Value and directional derivative: the inputs' tangents (`eps` parts) give the
    /// direction. `buf` and `dbuf` are scratch of length ≥ `vars().len()`.
    pub fn eval_dual(
        &self,
        eom: &Eom,
        inp: &Inputs<'_, Dual>,
        dbuf: &mut [Dual],
        buf: &mut [f64],
    ) -> Dual {
        self.quantities(eom, inp, dbuf);
        let k = self.vars.len();
        if self.single {
            return dbuf[0];
        }
        for i in 0..k {
            buf[i] = dbuf[i].re;
        }
        let v = self.expr.eval_slice(&buf[..k]).unwrap_or(f64::NAN);
        let mut d = 0.0;
        for i in 0..k {
            if dbuf[i].eps != 0.0 {
                d += partial_at(&self.partials[i], &buf[..k]) * dbuf[i].eps;
            }
        }
        Dual::new(v, d)
    }

    /// Value and gradient with respect to the unknowns, for an expression of parameters
    /// and unknowns only.
    pub fn eval_start(&self, x: &[f64], buf: &mut [f64], grad: &mut [f64]) -> f64 {
        let k = self.vars.len();
        for (b, v) in buf.iter_mut().zip(&self.vars) {
            *b = match *v {
                Quantity::Const(c) => c,
                Quantity::Unknown(u) => x[u],
                _ => f64::NAN,
            };
        }
        grad.iter_mut().for_each(|g| *g = 0.0);
        for (i, v) in self.vars.iter().enumerate() {
            if let Quantity::Unknown(u) = *v {
                grad[u] += partial_at(&self.partials[i], &buf[..k]);
            }
        }
        if self.single {
            return buf[0];
        }
        self.expr.eval_slice(&buf[..k]).unwrap_or(f64::NAN)
    }
}

/// `Some((a, minus, b))` when `text` is `name_a + name_b` or `name_a - name_b` (`minus`)
/// with both names among `names` (spaces aside), `a` and `b` their indices there.
fn sum_or_difference(text: &str, names: &[String]) -> Option<(usize, bool, usize)> {
    let t = text.trim();
    let at = t.find(['+', '-'])?;
    if t[at + 1..].contains(['+', '-']) {
        return None;
    }
    let index = |side: &str| names.iter().position(|n| n == side.trim());
    Some((
        index(&t[..at])?,
        t.as_bytes()[at] == b'-',
        index(&t[at + 1..])?,
    ))
}

/// Whether an expression reading `vars`, whose partial derivatives are `partials`, is
/// affine in its state quantities and those are angles and point positions only.
fn affine_in_positions(vars: &[Quantity], partials: &[Option<Expr>]) -> bool {
    let state = |v: &Quantity| v.needs_state() || *v == Quantity::Time;
    let positional = |v: &Quantity| matches!(v, Quantity::Coord(_) | Quantity::Pos { .. });
    vars.iter().any(state)
        && vars.iter().all(|v| !state(v) || positional(v))
        && vars.iter().zip(partials).all(|(v, p)| {
            !state(v)
                || p.as_ref()
                    .is_some_and(|p| (0..vars.len()).all(|k| !state(&vars[k]) || !p.mentions(k)))
        })
}

/// A partial derivative's value (NaN where it cannot be evaluated; parameters, whose
/// partial is not kept, never reach here with a nonzero tangent).
fn partial_at(p: &Option<Expr>, vals: &[f64]) -> f64 {
    p.as_ref()
        .map_or(f64::NAN, |p| p.eval_slice(vals).unwrap_or(f64::NAN))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_link() -> Model {
        let src = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../models/two_link.toml"
        ))
        .expect("models/two_link.toml");
        Model::from_toml_str(&src).expect("a valid model")
    }

    fn compiled(m: &Model, text: &str) -> Compiled {
        Compiled::new(m, &["w".to_string()], text, Scope::State, "test").unwrap()
    }

    #[test]
    fn a_sum_or_difference_of_two_names_is_evaluated_directly_with_the_interpreters_bits() {
        let m = two_link();
        let eom = Eom::new(&m);
        let fast = |text: &str| compiled(&m, text).two.is_some();
        for text in [
            "th_support - w",
            " th_swing+th_support ",
            "w-th_support",
            "w - w",
        ] {
            assert!(fast(text), "{text}");
        }
        for text in [
            "th_support - 0.3",
            "-th_support - w",
            "w - th_support - w",
            "th_support",
        ] {
            assert!(!fast(text), "{text}");
        }
        let mut buf = vec![0.0; 2];
        for y in [
            [0.1, 3.0, 0.0, 0.0],
            [-2.5e-3, 1e300, 0.0, 0.0],
            [1.0, f64::MAX, 0.0, 0.0],
        ] {
            for text in ["th_support - w", "th_swing + w", "w - th_swing"] {
                for w in [0.3, -1e300, f64::MAX] {
                    let c = compiled(&m, text);
                    let x = [w];
                    let inp = Inputs {
                        t: 0.0,
                        x: &x,
                        y: &y,
                        qdd: None,
                    };
                    let got = c.eval(&eom, &inp, &mut buf);
                    let want = c.expr.eval_slice(&buf[..2]).unwrap_or(f64::NAN);
                    assert_eq!(got.to_bits(), want.to_bits(), "{text} at {y:?}, w = {w}");
                }
            }
        }
    }

    #[test]
    fn only_affine_expressions_of_angles_and_positions_are_bounded() {
        let m = two_link();
        for (text, affine) in [
            ("th_support - 0.3", true),
            ("y_swing_hand", true),
            ("2*y_swing_hand - th_support + w*th_swing", true),
            ("th_support*th_swing", false),
            ("sin(th_support)", false),
            ("dth_support", false),
            ("vy_swing_hand", false),
            ("t - 1", false),
            ("w - 1", false),
        ] {
            assert_eq!(compiled(&m, text).affine_in_positions(), affine, "{text}");
        }
    }

    #[test]
    fn a_range_weights_each_quantitys_range_by_its_coefficient() {
        // 2 y_hand − θ_support + w θ_swing over the box: 2 × the hand's range, minus the
        // support angle's, plus w times the swing angle's.
        let m = two_link();
        let eom = Eom::new(&m);
        let c = compiled(&m, "2*y_swing_hand - th_support + w*th_swing");
        let bounds = [[-0.5, 0.4], [2.0, 3.5]];
        let y = [0.1, 3.0, 0.0, 0.0];
        let x = [-1.5];
        let inp = Inputs {
            t: 0.0,
            x: &x,
            y: &y,
            qdd: None,
        };
        let mut buf = vec![0.0; c.vars().len()];
        let [lo, hi] = c.range_over(&eom, &inp, &bounds, &mut buf).unwrap();
        let swing = m.body_index("swing").unwrap();
        let hand = m.find_point("swing", "hand").unwrap().1;
        let [plo, phi] = eom.point_range(swing, hand, 1, &bounds).unwrap();
        let want = [2.0 * plo - 0.4 - 1.5 * 3.5, 2.0 * phi + 0.5 - 1.5 * 2.0];
        assert!((lo - want[0]).abs() < 1e-12 && (hi - want[1]).abs() < 1e-12);
        // A state outside the bounds, or an expression that is not affine: no range.
        let outside = [0.6, 3.0, 0.0, 0.0];
        let inp = Inputs { y: &outside, ..inp };
        assert!(c.range_over(&eom, &inp, &bounds, &mut buf).is_none());
        let bent = compiled(&m, "th_support*th_swing");
        assert!(bent.range_over(&eom, &inp, &bounds, &mut buf).is_none());
    }
}
