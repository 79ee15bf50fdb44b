//! The `[[body]]` tables: each body's mass, inertia, centre of mass and named points in its
//! own frame. The tree that joins the bodies is read by `tree`.

use super::ctx::{Ctx, Lines};
use super::spec::BodySpec;
use crate::model::{Body, Vec2, MAX_BODIES};
use crate::ModelError;

/// The bodies in file order, not yet linked (no parents, joints at the origin).
pub(super) fn read(ctx: &Ctx, specs: &[BodySpec]) -> Result<Vec<Body>, ModelError> {
    if let Some(b) = specs.get(MAX_BODIES) {
        return Err(ModelError::Invalid {
            toml_path: "body".into(),
            reason: format!(
                "{} bodies: at most {MAX_BODIES} are supported (this is body {})",
                specs.len(),
                MAX_BODIES + 1
            ),
            line: ctx.lines.of(b.name.span().start),
        });
    }
    let mut bodies: Vec<Body> = Vec::with_capacity(specs.len());
    for (i, b) in specs.iter().enumerate() {
        let body = read_body(ctx, i, b, &bodies)?;
        bodies.push(body);
    }
    check_point_names(&bodies, specs, &ctx.lines)?;
    if bodies.is_empty() {
        return Err(ModelError::Invalid {
            toml_path: "body".into(),
            reason: "a model needs at least one [[body]]".into(),
            line: 0,
        });
    }
    Ok(bodies)
}

/// Body `i` of the file, whose name must differ from those of the `earlier` bodies.
fn read_body(ctx: &Ctx, i: usize, b: &BodySpec, earlier: &[Body]) -> Result<Body, ModelError> {
    let name = b.name.get_ref().clone();
    let line = ctx.lines.of(b.name.span().start);
    if earlier.iter().any(|o| o.name == name) {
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
    let points = read_points(ctx, b, com, &path)?;
    Ok(Body {
        name,
        parent: None,
        joint: [0.0, 0.0],
        mass,
        inertia,
        com,
        points,
    })
}

/// The points of a body: `origin`, `com`, then the file's points in file order. `path`
/// gives the TOML path of one of the body's keys.
fn read_points(
    ctx: &Ctx,
    b: &BodySpec,
    com: Vec2,
    path: &dyn Fn(&str) -> String,
) -> Result<Vec<(String, Vec2)>, ModelError> {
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
    Ok(points)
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
