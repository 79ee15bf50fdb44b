//! TOML wire types of a model file and their validation into a [`Model`]
//! ([`Model::from_toml_str`] and its variants with parameter overrides).

use std::collections::BTreeMap;

use serde::Deserialize;
use toml::Spanned;

use super::params::{self, Expr, NumOrExpr, ParamFailure, Parameters, RawParam};
use super::validate::check_mass_matrix_at_rest;
use super::{Body, Force, Model, Root, Vec2, MAX_BODIES};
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

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSpec {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    parameters: BTreeMap<String, Spanned<NumOrExpr>>,
    root: RootSpec,
    #[serde(rename = "body")]
    bodies: Vec<BodySpec>,
    #[serde(default, rename = "spring")]
    springs: Vec<SpringSpec>,
    #[serde(default, rename = "damper")]
    dampers: Vec<DamperSpec>,
    #[serde(default, rename = "coupling")]
    couplings: Vec<CouplingSpec>,
    /// Search descriptions: read by the search layer, ignored here.
    #[serde(default)]
    #[allow(dead_code)]
    search: Option<toml::Value>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum RootKind {
    Pinned,
    Floating,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RootSpec {
    body: Spanned<String>,
    kind: RootKind,
    #[serde(default)]
    point: Option<Spanned<String>>,
    #[serde(default)]
    at: Option<Spanned<[NumOrExpr; 2]>>,
}

#[derive(Deserialize, Clone)]
#[serde(untagged)]
enum PointSpec {
    Pair([NumOrExpr; 2]),
    Along(NumOrExpr),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BodySpec {
    name: Spanned<String>,
    #[serde(default)]
    parent: Option<Spanned<String>>,
    #[serde(default)]
    joint: Option<Spanned<String>>,
    mass: Spanned<NumOrExpr>,
    #[serde(default)]
    inertia: Option<Spanned<NumOrExpr>>,
    #[serde(default)]
    com: Option<Spanned<PointSpec>>,
    #[serde(default)]
    points: BTreeMap<String, Spanned<PointSpec>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SpringSpec {
    bodies: Spanned<Vec<String>>,
    stiffness: Spanned<NumOrExpr>,
    #[serde(default)]
    rest: Option<Spanned<NumOrExpr>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DamperSpec {
    bodies: Spanned<Vec<String>>,
    coefficient: Spanned<NumOrExpr>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CouplingSpec {
    bodies: Spanned<Vec<String>>,
    inertia: Spanned<NumOrExpr>,
}

/// Maps byte offsets to 1-based line numbers.
struct Lines<'a>(&'a str);

impl Lines<'_> {
    fn of(&self, offset: usize) -> usize {
        let end = offset.min(self.0.len());
        self.0.as_bytes()[..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    }
}

struct Ctx<'a> {
    lines: Lines<'a>,
    params: Parameters,
}

impl Ctx<'_> {
    fn num(&self, v: &Spanned<NumOrExpr>, path: &str) -> Result<f64, ModelError> {
        self.num_at(v.get_ref(), path, self.lines.of(v.span().start))
    }

    fn num_at(&self, v: &NumOrExpr, path: &str, line: usize) -> Result<f64, ModelError> {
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

    fn point(&self, v: &Spanned<PointSpec>, path: &str) -> Result<Vec2, ModelError> {
        let line = self.lines.of(v.span().start);
        match v.get_ref() {
            PointSpec::Along(s) => Ok([self.num_at(s, path, line)?, 0.0]),
            PointSpec::Pair([s, p]) => {
                Ok([self.num_at(s, path, line)?, self.num_at(p, path, line)?])
            }
        }
    }

    fn nonneg(&self, v: &Spanned<NumOrExpr>, path: &str) -> Result<f64, ModelError> {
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

/// Refuses two body/point pairs whose quantity names coincide: body `a` with point `b_c`
/// and body `a_b` with point `c` would both be `y_a_b_c` (and `a_b_c` in output columns).
fn check_point_names(bodies: &[Body], specs: &[BodySpec], lines: &Lines) -> Result<(), ModelError> {
    let mut seen: std::collections::HashMap<String, (&str, &str)> = Default::default();
    for (b, s) in bodies.iter().zip(specs) {
        for (p, _) in &b.points {
            let joined = format!("{}_{p}", b.name);
            if let Some((ob, op)) = seen.insert(joined.clone(), (&b.name, p)) {
                let line = s
                    .points
                    .get(p)
                    .map_or(s.name.span().start, |v| v.span().start);
                return Err(ModelError::NameClash {
                    name: joined,
                    first: format!("point `{op}` of body `{ob}`"),
                    second: format!("point `{p}` of body `{}`", b.name),
                    line: lines.of(line),
                });
            }
        }
    }
    Ok(())
}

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

fn load(src: &str, overrides: &[(String, f64)]) -> Result<Model, ModelError> {
    let spec: FileSpec = toml::from_str(src).map_err(|e| toml_error(src, e))?;
    let lines = Lines(src);

    // Parameters, in file order.
    let mut raw: Vec<RawParam> = spec
        .parameters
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
    let gravity = params.get("g").expect("invariant: g is built in");
    let ctx = Ctx { lines, params };

    // Bodies.
    if let Some(b) = spec.bodies.get(MAX_BODIES) {
        return Err(ModelError::Invalid {
            toml_path: "body".into(),
            reason: format!(
                "{} bodies: at most {MAX_BODIES} are supported (this is body {})",
                spec.bodies.len(),
                MAX_BODIES + 1
            ),
            line: ctx.lines.of(b.name.span().start),
        });
    }
    let mut bodies: Vec<Body> = Vec::with_capacity(spec.bodies.len());
    for (i, b) in spec.bodies.iter().enumerate() {
        let name = b.name.get_ref().clone();
        let line = ctx.lines.of(b.name.span().start);
        if bodies.iter().any(|o| o.name == name) {
            return Err(ModelError::DuplicateBody { name, line });
        }
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(ModelError::Invalid {
                toml_path: format!("body[{i}].name"),
                reason: format!("`{name}` must be a non-empty identifier (letters, digits, _)"),
                line,
            });
        }
        let path = |k: &str| format!("body.{name}.{k}");
        let mass = ctx.nonneg(&b.mass, &path("mass"))?;
        let inertia = match &b.inertia {
            Some(v) => ctx.nonneg(v, &path("inertia"))?,
            None => 0.0,
        };
        let com = match &b.com {
            Some(v) => ctx.point(v, &path("com"))?,
            None => [0.0, 0.0],
        };
        let mut points = vec![("origin".to_string(), [0.0, 0.0]), ("com".to_string(), com)];
        let mut user: Vec<(usize, String, Vec2)> = Vec::new();
        for (pn, pv) in &b.points {
            if pn == "origin" || pn == "com" {
                return Err(ModelError::Invalid {
                    toml_path: path(&format!("points.{pn}")),
                    reason: "`origin` and `com` are built-in point names".into(),
                    line: ctx.lines.of(pv.span().start),
                });
            }
            user.push((
                pv.span().start,
                pn.clone(),
                ctx.point(pv, &path(&format!("points.{pn}")))?,
            ));
        }
        user.sort_by_key(|u| u.0);
        points.extend(user.into_iter().map(|(_, n, p)| (n, p)));
        bodies.push(Body {
            name,
            parent: None,
            joint: [0.0, 0.0],
            mass,
            inertia,
            com,
            points,
        });
    }
    check_point_names(&bodies, &spec.bodies, &ctx.lines)?;
    if bodies.is_empty() {
        return Err(ModelError::Invalid {
            toml_path: "body".into(),
            reason: "a model needs at least one [[body]]".into(),
            line: 0,
        });
    }
    let find_body = |name: &Spanned<String>, path: &str| -> Result<usize, ModelError> {
        bodies
            .iter()
            .position(|b| &b.name == name.get_ref())
            .ok_or_else(|| ModelError::UnknownBody {
                name: name.get_ref().clone(),
                toml_path: path.to_string(),
                line: ctx.lines.of(name.span().start),
            })
    };
    let unknown_point =
        |body: &Body, point: &Spanned<String>, path: &str| ModelError::UnknownPoint {
            body: body.name.clone(),
            point: point.get_ref().clone(),
            known: body
                .points
                .iter()
                .map(|(n, _)| n.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            toml_path: path.to_string(),
            line: ctx.lines.of(point.span().start),
        };

    // Root.
    let root_body = find_body(&spec.root.body, "root.body")?;
    let mut links: Vec<(Option<usize>, Vec2)> = vec![(None, [0.0, 0.0]); bodies.len()];
    for (i, b) in spec.bodies.iter().enumerate() {
        let line = ctx.lines.of(b.name.span().start);
        let name = &bodies[i].name;
        match (&b.parent, i == root_body) {
            (Some(_), true) => {
                return Err(ModelError::BadParent {
                    body: name.clone(),
                    reason: "it is the root body ([root] body), so it cannot have a parent",
                    line,
                })
            }
            (None, false) => {
                return Err(ModelError::BadParent {
                    body: name.clone(),
                    reason: "it has no `parent` but is not the root body",
                    line,
                })
            }
            (None, true) => {
                if b.joint.is_some() {
                    return Err(ModelError::BadParent {
                        body: name.clone(),
                        reason: "the root body has no parent joint: pin it with [root] point",
                        line,
                    });
                }
            }
            (Some(p), false) => {
                let pi = find_body(p, &format!("body.{name}.parent"))?;
                if pi == i {
                    return Err(ModelError::BadParent {
                        body: name.clone(),
                        reason: "a body cannot be its own parent",
                        line,
                    });
                }
                let joint = match &b.joint {
                    Some(j) => bodies[pi].point(j.get_ref()).ok_or_else(|| {
                        unknown_point(&bodies[pi], j, &format!("body.{name}.joint"))
                    })?,
                    None => {
                        return Err(ModelError::Invalid {
                            toml_path: format!("body.{name}.joint"),
                            reason: format!(
                                "missing: name the point of `{}` this body hangs from",
                                bodies[pi].name
                            ),
                            line,
                        })
                    }
                };
                links[i] = (Some(pi), joint);
            }
        }
    }
    // Every body must reach the root by parent links.
    let mut orphans = Vec::new();
    for i in 0..bodies.len() {
        let mut j = i;
        let mut hops = 0;
        while let Some(p) = links[j].0 {
            j = p;
            hops += 1;
            if hops > bodies.len() {
                break;
            }
        }
        if j != root_body || hops > bodies.len() {
            orphans.push(bodies[i].name.clone());
        }
    }
    if !orphans.is_empty() {
        return Err(ModelError::NotATree {
            bodies: orphans,
            root: bodies[root_body].name.clone(),
        });
    }
    for (i, (p, j)) in links.into_iter().enumerate() {
        bodies[i].parent = p;
        bodies[i].joint = j;
    }
    // Re-anchor the root body at its pinned (or floating reference) point.
    if let Some(pt) = &spec.root.point {
        let shift = bodies[root_body]
            .point(pt.get_ref())
            .ok_or_else(|| unknown_point(&bodies[root_body], pt, "root.point"))?;
        let rb = &mut bodies[root_body];
        rb.com = [rb.com[0] - shift[0], rb.com[1] - shift[1]];
        for (_, p) in rb.points.iter_mut() {
            *p = [p[0] - shift[0], p[1] - shift[1]];
        }
        for b in bodies.iter_mut() {
            if b.parent == Some(root_body) {
                b.joint = [b.joint[0] - shift[0], b.joint[1] - shift[1]];
            }
        }
    }
    let root = match spec.root.kind {
        RootKind::Floating => Root::Floating,
        RootKind::Pinned => {
            let at = match &spec.root.at {
                Some(a) => {
                    let line = ctx.lines.of(a.span().start);
                    let [x, y] = a.get_ref();
                    [
                        ctx.num_at(x, "root.at", line)?,
                        ctx.num_at(y, "root.at", line)?,
                    ]
                }
                None => [0.0, 0.0],
            };
            Root::Pinned { at }
        }
    };

    // Force elements.
    let pair = |bs: &Spanned<Vec<String>>,
                path: &str,
                allow_world: bool|
     -> Result<(usize, Option<usize>), ModelError> {
        let line = ctx.lines.of(bs.span().start);
        let names = bs.get_ref();
        let look = |n: &String| {
            bodies
                .iter()
                .position(|b| &b.name == n)
                .ok_or_else(|| ModelError::UnknownBody {
                    name: n.clone(),
                    toml_path: path.to_string(),
                    line,
                })
        };
        match names.as_slice() {
            [a] if allow_world => Ok((look(a)?, None)),
            [a, b] if a != b => Ok((look(a)?, Some(look(b)?))),
            _ => Err(ModelError::Invalid {
                toml_path: path.to_string(),
                reason: if allow_world {
                    "give one body (relative to the world) or two different bodies".into()
                } else {
                    "give two different bodies".into()
                },
                line,
            }),
        }
    };
    let mut forces = Vec::new();
    for (i, s) in spec.springs.iter().enumerate() {
        let path = format!("spring[{i}]");
        let (a, b) = pair(&s.bodies, &format!("{path}.bodies"), true)?;
        let stiffness = ctx.num(&s.stiffness, &format!("{path}.stiffness"))?;
        let rest = match &s.rest {
            Some(r) => ctx.num(r, &format!("{path}.rest"))?,
            None => 0.0,
        };
        forces.push(Force::Spring {
            a,
            b,
            stiffness,
            rest,
        });
    }
    for (i, d) in spec.dampers.iter().enumerate() {
        let path = format!("damper[{i}]");
        let (a, b) = pair(&d.bodies, &format!("{path}.bodies"), true)?;
        let coefficient = ctx.num(&d.coefficient, &format!("{path}.coefficient"))?;
        forces.push(Force::Damper { a, b, coefficient });
    }
    for (i, c) in spec.couplings.iter().enumerate() {
        let path = format!("coupling[{i}]");
        let (a, b) = pair(&c.bodies, &format!("{path}.bodies"), false)?;
        let inertia = ctx.num(&c.inertia, &format!("{path}.inertia"))?;
        forces.push(Force::InertialCoupling {
            a,
            b: b.expect("invariant: two bodies"),
            inertia,
        });
    }

    let model = Model {
        name: spec.name,
        description: spec.description,
        bodies,
        root_body,
        root,
        forces,
        gravity,
        parameters: ctx.params,
        source: src.to_string(),
        overrides: overrides.to_vec(),
    };
    check_mass_matrix_at_rest(&model)?;
    Ok(model)
}
