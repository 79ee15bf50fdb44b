//! The reading context of a model file: line numbers of byte offsets, and the
//! parameters every other number may refer to.

use std::collections::BTreeMap;

use toml::Spanned;

use super::spec::PointSpec;
use crate::model::params::{self, Expr, NumOrExpr, ParamFailure, Parameters, RawParam};
use crate::model::Vec2;
use crate::ModelError;

/// Maps byte offsets to 1-based line numbers.
pub(super) struct Lines<'a>(pub(super) &'a str);

impl Lines<'_> {
    pub(super) fn of(&self, offset: usize) -> usize {
        let end = offset.min(self.0.len());
        self.0.as_bytes()[..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    }
}

/// What every section of a file is read with: the line map of the text and the evaluated
/// parameters.
pub(super) struct Ctx<'a> {
    pub(super) lines: Lines<'a>,
    pub(super) params: Parameters,
}

impl<'a> Ctx<'a> {
    /// Reads the `[parameters]` table (in file order) with `overrides` applied, and
    /// evaluates every parameter.
    pub(super) fn new(
        lines: Lines<'a>,
        parameters: &BTreeMap<String, Spanned<NumOrExpr>>,
        overrides: &[(String, f64)],
    ) -> Result<Self, ModelError> {
        let mut raw: Vec<RawParam> = parameters
            .iter()
            .map(|(n, v)| RawParam {
                name: n.clone(),
                value: v.get_ref().clone(),
                line: lines.of(v.span().start),
            })
            .collect();
        raw.sort_by_key(|r| r.line);
        if let Some(r) = raw
            .iter()
            .find(|r| params::RESERVED_NAMES.contains(&r.name.as_str()))
        {
            return Err(ModelError::Invalid {
            toml_path: format!("parameters.{}", r.name),
            reason: format!(
                "`{}` is a constant of the expression parser (e = E = 2.718…, PI = π, TAU = τ = 2π) and cannot name a parameter",
                r.name
            ),
            line: r.line,
        });
        }
        let builtins = [("pi", std::f64::consts::PI), ("g", 9.81)];
        for (n, _) in overrides {
            if !raw.iter().any(|r| &r.name == n) && !builtins.iter().any(|(b, _)| b == n) {
                let known: Vec<&str> = raw.iter().map(|r| r.name.as_str()).collect();
                return Err(ModelError::UnknownParameter {
                    name: n.clone(),
                    known: known.join(", "),
                });
            }
        }
        let mut params = params::evaluate(&builtins, &raw, overrides).map_err(|f| match f {
            ParamFailure::Expr { name, line, source } => ModelError::Expression {
                toml_path: format!("parameters.{name}"),
                line,
                source,
            },
            ParamFailure::Cycle { names } => ModelError::ParameterCycle { names },
        })?;
        for (n, v) in overrides {
            if builtins.iter().any(|(b, _)| b == n) {
                params.push(n, *v);
            }
        }
        Ok(Ctx { lines, params })
    }

    pub(super) fn num(&self, v: &Spanned<NumOrExpr>, path: &str) -> Result<f64, ModelError> {
        self.num_at(v.get_ref(), path, self.lines.of(v.span().start))
    }

    pub(super) fn num_at(&self, v: &NumOrExpr, path: &str, line: usize) -> Result<f64, ModelError> {
        let err = |source| ModelError::Expression {
            toml_path: path.to_string(),
            line,
            source,
        };
        let x = match v {
            NumOrExpr::Num(x) => *x,
            NumOrExpr::Int(i) => *i as f64,
            NumOrExpr::Expr(t) => {
                let e = Expr::parse(t).map_err(err)?;
                self.params.eval(&e).map_err(err)?
            }
        };
        if !x.is_finite() {
            return Err(err(params::ExprError::NonFinite {
                text: format!("{x}"),
            }));
        }
        Ok(x)
    }

    pub(super) fn point(&self, v: &Spanned<PointSpec>, path: &str) -> Result<Vec2, ModelError> {
        let line = self.lines.of(v.span().start);
        match v.get_ref() {
            PointSpec::Along(s) => Ok([self.num_at(s, path, line)?, 0.0]),
            PointSpec::Pair([s, p]) => {
                Ok([self.num_at(s, path, line)?, self.num_at(p, path, line)?])
            }
        }
    }

    pub(super) fn nonneg(&self, v: &Spanned<NumOrExpr>, path: &str) -> Result<f64, ModelError> {
        let x = self.num(v, path)?;
        if x < 0.0 {
            return Err(ModelError::Negative {
                toml_path: path.to_string(),
                value: x,
                line: self.lines.of(v.span().start),
            });
        }
        Ok(x)
    }
}
