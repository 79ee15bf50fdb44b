//! Reading a model file: TOML text into a validated [`Model`] ([`Model::from_toml_str`] and
//! its variants with parameter overrides).
//!
//! One submodule per part of the file, read in this order: `spec` (the wire types serde
//! reads), `ctx` (the parameters, which every later number may use), `bodies`, `tree` (the
//! parent links and `[root]`) and `forces`. Every error names the TOML path and line.

mod bodies;
mod ctx;
mod forces;
mod spec;
mod tree;

use ctx::{Ctx, Lines};
use spec::FileSpec;

use super::validate::check_mass_matrix_at_rest;
use super::{params, Model};
use crate::ModelError;

impl Model {
    /// Parses and validates a model from TOML text.
    ///
    /// # Errors
    /// A [`ModelError`] that names the line and key: malformed TOML,
    /// unknown bodies or points, negative masses, bad expressions, a parent structure that
    /// is not a tree, or a mass matrix that is singular at rest.
    pub fn from_toml_str(src: &str) -> Result<Self, ModelError> {
        load(src, &[])
    }

    /// Like [`Model::from_toml_str`], with parameter values replaced before anything that
    /// depends on them is evaluated (`--set name=value`).
    ///
    /// # Errors
    /// As [`Model::from_toml_str`], and [`ModelError::UnknownParameter`] for an override of
    /// a name the file does not define.
    pub fn from_toml_str_with(src: &str, overrides: &[(String, f64)]) -> Result<Self, ModelError> {
        load(src, overrides)
    }

    /// The same model with more parameter overrides (later ones win).
    ///
    /// # Errors
    /// As [`Model::from_toml_str_with`].
    pub fn with_parameters(&self, overrides: &[(String, f64)]) -> Result<Self, ModelError> {
        let mut all = self.overrides.clone();
        for (n, v) in overrides {
            all.retain(|(m, _)| m != n);
            all.push((n.clone(), *v));
        }
        load(&self.source, &all)
    }
}

/// The model that `src` describes, with parameter `overrides` applied.
fn load(src: &str, overrides: &[(String, f64)]) -> Result<Model, ModelError> {
    let spec: FileSpec = toml::from_str(src).map_err(|e| toml_error(src, e))?;
    let ctx = Ctx::new(Lines(src), &spec.parameters, overrides)?;
    let gravity = ctx.params.get("g").expect("invariant: g is built in");
    let slope = read_slope(&ctx, spec.slope.as_ref())?;
    let mut bodies = bodies::read(&ctx, &spec.bodies)?;
    let root_body = tree::link(&ctx, &spec, &mut bodies)?;
    let root = tree::hold(&ctx, &spec.root, &mut bodies, root_body)?;
    let forces = forces::read(&ctx, &spec, &bodies)?;
    let model = Model {
        name: spec.name,
        description: spec.description,
        bodies,
        root_body,
        root,
        forces,
        gravity,
        slope,
        parameters: ctx.params,
        source: src.to_string(),
        overrides: overrides.to_vec(),
    };
    check_mass_matrix_at_rest(&model)?;
    Ok(model)
}

/// The top-level `slope` (rad, 0 when absent): finite and strictly between −π/2 and π/2,
/// so that gravity still presses the ground (its normal component `g cos γ` is positive).
fn read_slope(
    ctx: &Ctx<'_>,
    v: Option<&toml::Spanned<params::NumOrExpr>>,
) -> Result<f64, ModelError> {
    let Some(v) = v else { return Ok(0.0) };
    let gamma = ctx.num(v, "slope")?;
    if gamma.abs() >= std::f64::consts::FRAC_PI_2 {
        return Err(ModelError::Invalid {
            toml_path: "slope".into(),
            reason: format!(
                "the slope γ = {gamma} rad must lie strictly between −π/2 and π/2 (the ground's inclination, downhill toward +x)"
            ),
            line: ctx.lines.of(v.span().start),
        });
    }
    Ok(gamma)
}

/// A TOML syntax or type error, located and worded for the user.
fn toml_error(src: &str, e: toml::de::Error) -> ModelError {
    let line = e.span().map(|s| Lines(src).of(s.start)).unwrap_or(0);
    let mut message = e.message().trim().to_string();
    if message.contains("untagged enum NumOrExpr") {
        message = "expected a number or an expression string".into();
    } else if message.contains("untagged enum PointSpec") {
        message = "expected a distance along the axis, or [along, perpendicular]".into();
    }
    // serde does not report the key of a type error; the offending line does.
    if let Some(text) = line.checked_sub(1).and_then(|i| src.lines().nth(i)) {
        let text = text.trim();
        if !text.is_empty() && text.len() < 120 {
            message = format!("{message} (in `{text}`)");
        }
    }
    ModelError::Toml { line, message }
}
