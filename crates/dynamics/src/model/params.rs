//! Named parameters: numbers and arithmetic expressions of other parameters.
//!
//! A model file's `[parameters]` table lets a file derive composite bodies from primitive
//! dimensions instead of pasting rounded numbers. Expressions are parsed by `exmex`
//! (a maintained expression crate with symbolic partial derivatives, which the search
//! crate uses for exact sensitivities); this module only orders the definitions by their
//! dependencies and evaluates them once. Every numeric field of a model (mass, inertia,
//! point positions, stiffness) is itself an expression over these parameters.

use std::collections::HashMap;

use exmex::prelude::*;
use exmex::{FloatOpsFactory, MatchLiteral};

/// The longest expression text accepted (bytes). Real model expressions are a few dozen
/// characters; parsing and evaluating one at the limit takes milliseconds.
pub const MAX_EXPR_LEN: usize = 10_000;

/// The most operators (`+ - * / ^`, function calls) an expression that is differentiated
/// ([`Expr::partial`]: a search's events, conditions and start states) may have. exmex's
/// symbolic derivative recurses over the expression tree with large stack frames and
/// duplicates subtrees (a chain of 50 divisions overflows an 8 MiB stack); at this limit
/// every shape takes well under a second on the main thread.
pub const MAX_DIFF_OPS: usize = 32;

/// Names exmex reads as constants, never as variables: a parameter, unknown or body point
/// with one of these names would silently be replaced by the constant.
pub const RESERVED_NAMES: [&str; 6] = ["e", "E", "PI", "TAU", "π", "τ"];

/// Number literals: exmex's default (`12`, `1.5`, `.5`, `4.`) plus an optional exponent
/// (`1e-3`, `2.5E+4`). An exponent needs digits, so the `e` of `2e` or `x_e` stays a name.
#[derive(Debug, Clone)]
pub struct SciMatcher;

impl MatchLiteral for SciMatcher {
    fn is_literal(text: &str) -> Option<&str> {
        let b = text.as_bytes();
        let digits = |from: usize| b[from..].iter().take_while(|c| c.is_ascii_digit()).count();
        let int = digits(0);
        let mut end = int;
        if b.get(end) == Some(&b'.') {
            end += 1 + digits(end + 1);
        }
        // Mantissa: at least one digit, and not a lone "."
        if end == 0 || (int == 0 && end == 1) {
            return None;
        }
        if matches!(b.get(end), Some(b'e' | b'E')) {
            let sign = usize::from(matches!(b.get(end + 1), Some(b'+' | b'-')));
            let exp = digits(end + 1 + sign);
            if exp > 0 {
                end += 1 + sign + exp;
            }
        }
        Some(&text[..end])
    }
}

type Flat = FlatEx<f64, FloatOpsFactory<f64>, SciMatcher>;

/// One parsed expression together with the names of its variables (in exmex's
/// alphabetical variable order).
#[derive(Debug, Clone)]
pub struct Expr {
    text: String,
    /// Boxed: exmex's expression holds its nodes inline, tens of kilobytes that every frame
    /// holding an `Expr` would otherwise carry (enough, unoptimised, to overflow a 2 MB
    /// thread stack while a search compiles its derivatives).
    flat: Box<Flat>,
}

/// Why an expression could not be parsed or evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ExprError {
    /// The text is not a valid expression.
    #[error("cannot parse expression `{text}`: {message}")]
    Parse {
        /// The expression text.
        text: String,
        /// The parser's message.
        message: String,
    },
    /// The expression uses a name that is not defined.
    #[error("unknown name `{name}` in expression `{text}`")]
    UnknownName {
        /// The undefined name.
        name: String,
        /// The expression text.
        text: String,
    },
    /// The text is longer than [`MAX_EXPR_LEN`].
    #[error("expression of {len} bytes is longer than the limit of {max}")]
    TooLong {
        /// The text's length (bytes).
        len: usize,
        /// The limit (bytes).
        max: usize,
    },
    /// A differentiated expression with more than [`MAX_DIFF_OPS`] operators.
    #[error("expression `{text}` has {ops} operators, more than the {max} allowed where derivatives are taken (split it with parameters)")]
    TooComplex {
        /// The expression text.
        text: String,
        /// Its number of operators.
        ops: usize,
        /// The limit.
        max: usize,
    },
    /// Evaluation failed or produced NaN or infinity.
    #[error("expression `{text}` does not evaluate to a finite number")]
    NonFinite {
        /// The expression text.
        text: String,
    },
}

impl Expr {
    /// Parses `text`.
    ///
    /// # Errors
    /// [`ExprError::Parse`] if exmex rejects the text.
    pub fn parse(text: &str) -> Result<Self, ExprError> {
        if text.len() > MAX_EXPR_LEN {
            return Err(ExprError::TooLong {
                len: text.len(),
                max: MAX_EXPR_LEN,
            });
        }
        let flat = Flat::parse(text).map_err(|e| ExprError::Parse {
            text: text.to_string(),
            message: parse_message(&e.to_string()),
        })?;
        Ok(Self {
            text: text.to_string(),
            flat: Box::new(flat),
        })
    }

    /// The source text.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// The variable names the expression refers to, in the order `eval_slice` expects.
    pub fn var_names(&self) -> &[String] {
        self.flat.var_names()
    }

    /// Returns false only if variable `var_names()[i]` does not appear in the expression
    /// as exmex holds it (a derivative is held simplified: `d(2 x - y)/dx` holds `2.0`), so
    /// that the value cannot depend on it. Any appearance counts, even one multiplied by
    /// zero or inside a longer name: true may be said of a variable the value ignores.
    pub fn mentions(&self, i: usize) -> bool {
        let name = &self.var_names()[i];
        self.flat.unparse().contains(name.as_str())
    }

    /// Evaluates with variables looked up by `lookup`.
    ///
    /// # Errors
    /// [`ExprError::UnknownName`] if `lookup` returns `None` for a variable,
    /// [`ExprError::NonFinite`] if the value is NaN or infinite.
    pub fn eval_with(&self, lookup: impl Fn(&str) -> Option<f64>) -> Result<f64, ExprError> {
        let mut vals = Vec::with_capacity(self.var_names().len());
        for n in self.var_names() {
            match lookup(n) {
                Some(v) => vals.push(v),
                None => {
                    return Err(ExprError::UnknownName {
                        name: n.clone(),
                        text: self.text.clone(),
                    })
                }
            }
        }
        self.eval_slice(&vals)
    }

    /// Evaluates with `vars[i]` the value of `var_names()[i]`.
    ///
    /// # Errors
    /// [`ExprError::NonFinite`] if the value is NaN or infinite or the slice has the wrong
    /// length.
    pub fn eval_slice(&self, vars: &[f64]) -> Result<f64, ExprError> {
        match self.flat.eval(vars) {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(ExprError::NonFinite {
                text: self.text.clone(),
            }),
        }
    }

    /// The number of operators: `+ - * / ^` and function calls (a name followed by `(`);
    /// the sign of a literal's exponent (`1e-3`) is part of the number.
    pub fn n_operators(&self) -> usize {
        let t = self.text.as_str();
        let b = t.as_bytes();
        let (mut k, mut ops) = (0, 0);
        while k < b.len() {
            let c = b[k];
            if c.is_ascii_digit() || c == b'.' {
                k += SciMatcher::is_literal(&t[k..]).map_or(1, str::len);
            } else if c.is_ascii_alphabetic() || c == b'_' {
                while k < b.len() && (b[k].is_ascii_alphanumeric() || b[k] == b'_') {
                    k += 1;
                }
                ops += usize::from(t[k..].trim_start().starts_with('('));
            } else {
                ops += usize::from(matches!(c, b'+' | b'-' | b'*' | b'/' | b'^'));
                k += 1;
            }
        }
        ops
    }

    /// The symbolic partial derivative with respect to variable `var_names()[i]`.
    ///
    /// # Errors
    /// [`ExprError::TooComplex`] beyond [`MAX_DIFF_OPS`] operators, [`ExprError::Parse`] if
    /// exmex cannot differentiate an operator in the expression.
    pub fn partial(&self, i: usize) -> Result<Expr, ExprError> {
        let ops = self.n_operators();
        if ops > MAX_DIFF_OPS {
            return Err(ExprError::TooComplex {
                text: self.text.clone(),
                ops,
                max: MAX_DIFF_OPS,
            });
        }
        let d = (*self.flat)
            .clone()
            .partial(i)
            .map_err(|e| ExprError::Parse {
                text: self.text.clone(),
                message: format!("cannot differentiate: {e}"),
            })?;
        Ok(Expr {
            text: format!("d({})/d{}", self.text, self.var_names()[i]),
            flat: Box::new(d),
        })
    }
}

/// A value that is either a plain number or an expression over parameters.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(untagged)]
pub enum NumOrExpr {
    /// A literal number.
    Num(f64),
    /// An integer literal (TOML distinguishes them).
    Int(i64),
    /// An expression text.
    Expr(String),
}

/// The evaluated parameter table of a model, in definition order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Parameters {
    names: Vec<String>,
    values: Vec<f64>,
    index: HashMap<String, usize>,
}

impl Parameters {
    /// Returns the value of parameter `name`, if defined.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.index.get(name).map(|&i| self.values[i])
    }

    /// Iterates over `(name, value)` in definition order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, f64)> {
        self.names
            .iter()
            .map(String::as_str)
            .zip(self.values.iter().copied())
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Returns true if and only if there are no parameters.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    pub(crate) fn push(&mut self, name: &str, value: f64) {
        if let Some(&i) = self.index.get(name) {
            self.values[i] = value;
        } else {
            self.index.insert(name.to_string(), self.names.len());
            self.names.push(name.to_string());
            self.values.push(value);
        }
    }

    /// Evaluates `e` against these parameters.
    ///
    /// # Errors
    /// See [`Expr::eval_with`].
    pub fn eval(&self, e: &Expr) -> Result<f64, ExprError> {
        e.eval_with(|n| self.get(n))
    }
}

/// One raw definition: name, value, and where it is in the file.
pub(crate) struct RawParam {
    pub name: String,
    pub value: NumOrExpr,
    pub line: usize,
}

/// Failure in the parameter table: which parameter, which line, and why.
pub(crate) enum ParamFailure {
    Expr {
        name: String,
        line: usize,
        source: ExprError,
    },
    Cycle {
        names: Vec<String>,
    },
}

/// Evaluates definitions in dependency order. `builtins` come first and may be overridden
/// by a definition of the same name; `overrides` replace definitions (and are applied
/// before any dependent is evaluated).
pub(crate) fn evaluate(
    builtins: &[(&str, f64)],
    raw: &[RawParam],
    overrides: &[(String, f64)],
) -> Result<Parameters, ParamFailure> {
    let mut out = Parameters::default();
    let defined: HashMap<&str, usize> = raw
        .iter()
        .enumerate()
        .map(|(i, r)| (r.name.as_str(), i))
        .collect();
    for (n, v) in builtins {
        if !defined.contains_key(n) {
            out.push(n, *v);
        }
    }
    let mut parsed: Vec<Option<Expr>> = Vec::with_capacity(raw.len());
    for r in raw {
        parsed.push(match &r.value {
            NumOrExpr::Expr(t) => Some(Expr::parse(t).map_err(|source| ParamFailure::Expr {
                name: r.name.clone(),
                line: r.line,
                source,
            })?),
            _ => None,
        });
    }
    let mut order = Order {
        raw,
        parsed: &parsed,
        defined: &defined,
        overrides,
        state: vec![0u8; raw.len()],
        stack: Vec::new(),
        out,
    };
    for i in 0..raw.len() {
        order.visit(i)?;
    }
    let out = order.out;
    // Keep definition order for reporting: rebuild in file order after builtins.
    let mut ordered = Parameters::default();
    for (n, v) in builtins {
        if !defined.contains_key(n) {
            ordered.push(n, *v);
        }
    }
    for r in raw {
        ordered.push(&r.name, out.get(&r.name).expect("invariant: evaluated"));
    }
    Ok(ordered)
}

/// The depth-first walk of [`evaluate`]: each definition is evaluated after the ones its
/// expression names, and a definition met again while it is in progress is a cycle.
struct Order<'a> {
    raw: &'a [RawParam],
    parsed: &'a [Option<Expr>],
    defined: &'a HashMap<&'a str, usize>,
    overrides: &'a [(String, f64)],
    /// Per definition: 0 = todo, 1 = in progress, 2 = done.
    state: Vec<u8>,
    /// The definitions in progress, outermost first.
    stack: Vec<usize>,
    /// The values so far, in evaluation order.
    out: Parameters,
}

impl Order<'_> {
    /// Evaluates definition `i` and, first, everything it depends on.
    fn visit(&mut self, i: usize) -> Result<(), ParamFailure> {
        let raw = self.raw;
        if self.state[i] == 2 {
            return Ok(());
        }
        if self.state[i] == 1 {
            let start = self.stack.iter().position(|&s| s == i).unwrap_or(0);
            return Err(ParamFailure::Cycle {
                names: self.stack[start..]
                    .iter()
                    .map(|&s| raw[s].name.clone())
                    .collect(),
            });
        }
        self.state[i] = 1;
        self.stack.push(i);
        let r = &raw[i];
        let value = if let Some((_, v)) = self.overrides.iter().find(|(n, _)| *n == r.name) {
            *v
        } else {
            match (&r.value, &self.parsed[i]) {
                (NumOrExpr::Num(v), _) => *v,
                (NumOrExpr::Int(v), _) => *v as f64,
                (NumOrExpr::Expr(_), Some(e)) => {
                    for dep in e.var_names() {
                        if let Some(&j) = self.defined.get(dep.as_str()) {
                            self.visit(j)?;
                        }
                    }
                    self.out.eval(e).map_err(|source| ParamFailure::Expr {
                        name: r.name.clone(),
                        line: r.line,
                        source,
                    })?
                }
                (NumOrExpr::Expr(_), None) => unreachable!("invariant: expressions are parsed"),
            }
        };
        if !value.is_finite() {
            return Err(ParamFailure::Expr {
                name: r.name.clone(),
                line: r.line,
                source: ExprError::NonFinite {
                    text: format!("{value}"),
                },
            });
        }
        self.out.push(&r.name, value);
        self.stack.pop();
        self.state[i] = 2;
        Ok(())
    }
}

/// exmex's message, unless it describes exmex's internals (token and node
/// counts, token dumps): then a plain description of the likely cause.
fn parse_message(exmex: &str) -> String {
    if exmex.contains(" ops and ") {
        return "two operands without an operator between them (write `2*x`, not `2x` or \
                `2 x`; an exponent needs digits, as in `1e-3`)"
            .into();
    }
    if let Some(rest) = exmex.strip_prefix("don't know how to parse ") {
        return format!("cannot read `{rest}`");
    }
    if exmex.contains("on the right of a closing parenthesis") {
        return "a number or name next to a parenthesis needs an operator (write `2*(x)`, \
                `(a)*b`)"
            .into();
    }
    match exmex.split_once(", left:") {
        Some((head, _)) => head.trim_start_matches("wlog ").to_string(),
        None => exmex.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw(defs: &[(&str, NumOrExpr)]) -> Vec<RawParam> {
        defs.iter()
            .enumerate()
            .map(|(i, (n, v))| RawParam {
                name: n.to_string(),
                value: v.clone(),
                line: i + 1,
            })
            .collect()
    }

    #[test]
    fn a_derivative_mentions_the_variables_its_value_depends_on() {
        let e = Expr::parse("2*th_a - th_b*3 + c*th_a*th_b + sin(th_c) + x").unwrap();
        let names = e.var_names().to_vec();
        let idx = |n: &str| names.iter().position(|v| v == n).unwrap();
        assert!(e.mentions(idx("x")) && e.mentions(idx("th_c")));
        let da = e.partial(idx("th_a")).unwrap();
        assert!(da.mentions(idx("c")) && da.mentions(idx("th_b")));
        assert!(!da.mentions(idx("th_c")) && !da.mentions(idx("x")));
        let dx = e.partial(idx("x")).unwrap();
        assert!((0..names.len()).all(|i| !dx.mentions(i)));
        let dc = e.partial(idx("th_c")).unwrap();
        assert!(dc.mentions(idx("th_c")));
        let lin = Expr::parse("th_a - theta_rel").unwrap();
        assert!(!lin.partial(0).unwrap().mentions(0));
    }

    #[test]
    fn test_out_of_order_dependencies() {
        let r = raw(&[
            ("m", NumOrExpr::Expr("rho * pi * r^2 * l".into())),
            ("rho", NumOrExpr::Int(1000)),
            ("r", NumOrExpr::Num(0.01)),
            ("l", NumOrExpr::Num(0.11)),
        ]);
        let p = evaluate(&[("pi", std::f64::consts::PI)], &r, &[])
            .ok()
            .expect("evaluates");
        let want = 1000.0 * std::f64::consts::PI * 0.01f64.powi(2) * 0.11;
        assert!((p.get("m").unwrap() - want).abs() < 1e-15);
        assert_eq!(p.iter().next().unwrap().0, "pi");
    }

    #[test]
    fn test_override_propagates() {
        let r = raw(&[
            ("a", NumOrExpr::Num(1.0)),
            ("b", NumOrExpr::Expr("2*a".into())),
        ]);
        let p = evaluate(&[], &r, &[("a".into(), 5.0)]).ok().unwrap();
        assert_eq!(p.get("b"), Some(10.0));
    }

    #[test]
    fn test_cycle_is_reported() {
        let r = raw(&[
            ("a", NumOrExpr::Expr("b+1".into())),
            ("b", NumOrExpr::Expr("a+1".into())),
        ]);
        match evaluate(&[], &r, &[]) {
            Err(ParamFailure::Cycle { names }) => assert_eq!(names, vec!["a", "b"]),
            _ => panic!("expected a cycle"),
        }
    }

    #[test]
    fn test_unknown_name_is_reported() {
        let r = raw(&[("a", NumOrExpr::Expr("nope*2".into()))]);
        match evaluate(&[], &r, &[]) {
            Err(ParamFailure::Expr {
                name,
                line,
                source: ExprError::UnknownName { name: n, .. },
            }) => {
                assert_eq!((name.as_str(), line, n.as_str()), ("a", 1, "nope"));
            }
            _ => panic!("expected unknown name"),
        }
    }

    #[test]
    fn test_literals_with_exponents_and_names_with_e() {
        let val = |t: &str| Expr::parse(t).and_then(|e| e.eval_slice(&[]));
        assert_eq!(val("1e-3"), Ok(1e-3));
        assert_eq!(val("2.5E+4"), Ok(2.5e4));
        assert_eq!(val(".5e1"), Ok(5.0));
        assert_eq!(val("3E2-1e2"), Ok(200.0));
        let e = Expr::parse("x_e*2e1 + e1x").unwrap();
        assert_eq!(e.var_names(), &["e1x".to_string(), "x_e".to_string()]);
        assert!(matches!(Expr::parse("2e"), Err(ExprError::Parse { .. })));
        assert!(matches!(Expr::parse("1e+"), Err(ExprError::Parse { .. })));
    }

    #[test]
    fn test_reserved_names_are_constants() {
        for n in RESERVED_NAMES {
            let e = Expr::parse(n).unwrap();
            assert!(e.var_names().is_empty(), "{n} is read as a variable");
        }
        assert_eq!(
            Expr::parse("e").unwrap().eval_slice(&[]),
            Ok(std::f64::consts::E)
        );
    }

    #[test]
    fn test_operator_count_and_limit() {
        assert_eq!(Expr::parse("-a + sin(b)*2e-3^c").unwrap().n_operators(), 5);
        let long = Expr::parse(&format!("a{}", "/a".repeat(MAX_DIFF_OPS + 1))).unwrap();
        assert!(matches!(long.partial(0), Err(ExprError::TooComplex { .. })));
        let t = "1+".repeat(MAX_EXPR_LEN / 2) + "1";
        assert!(matches!(Expr::parse(&t), Err(ExprError::TooLong { .. })));
    }

    #[test]
    fn test_partial_derivative() {
        let e = Expr::parse("x^2 + 3*y").unwrap();
        let dx = e.partial(0).unwrap();
        assert_eq!(e.var_names(), &["x".to_string(), "y".to_string()]);
        assert!((dx.eval_slice(&[2.0, 1.0]).unwrap() - 4.0).abs() < 1e-14);
    }
}
