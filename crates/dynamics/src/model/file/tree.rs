//! The tree of a model file: every body's parent and joint, the root body, and where the
//! root is held (`[root]`).

use toml::Spanned;

use super::ctx::Ctx;
use super::spec::{BodySpec, FileSpec, RootKind, RootSpec};
use crate::model::{Body, Root, Vec2};
use crate::ModelError;

/// Links `bodies` (read from `spec.bodies`, in the same order) to their parents and returns
/// the index of the root body, refusing parent structures that are not one tree.
pub(super) fn link(ctx: &Ctx, spec: &FileSpec, bodies: &mut [Body]) -> Result<usize, ModelError> {
    let root_body = find_body(ctx, bodies, &spec.root.body, "root.body")?;
    let links = (spec.bodies.iter().enumerate())
        .map(|(i, b)| parent_link(ctx, bodies, i, b, i == root_body))
        .collect::<Result<Vec<_>, _>>()?;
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
    Ok(root_body)
}

/// The parent and joint of body `i` (none and the origin for the root body), checked
/// against what the file says about it.
fn parent_link(
    ctx: &Ctx,
    bodies: &[Body],
    i: usize,
    b: &BodySpec,
    is_root: bool,
) -> Result<(Option<usize>, Vec2), ModelError> {
    let line = ctx.lines.of(b.name.span().start);
    let name = &bodies[i].name;
    match (&b.parent, is_root) {
        (Some(_), true) => Err(ModelError::BadParent {
            body: name.clone(),
            reason: "it is the root body ([root] body), so it cannot have a parent",
            line,
        }),
        (None, false) => Err(ModelError::BadParent {
            body: name.clone(),
            reason: "it has no `parent` but is not the root body",
            line,
        }),
        (None, true) => {
            if b.joint.is_some() {
                return Err(ModelError::BadParent {
                    body: name.clone(),
                    reason: "the root body has no parent joint: pin it with [root] point",
                    line,
                });
            }
            Ok((None, [0.0, 0.0]))
        }
        (Some(p), false) => {
            let pi = find_body(ctx, bodies, p, &format!("body.{name}.parent"))?;
            if pi == i {
                return Err(ModelError::BadParent {
                    body: name.clone(),
                    reason: "a body cannot be its own parent",
                    line,
                });
            }
            let joint = match &b.joint {
                Some(j) => bodies[pi].point(j.get_ref()).ok_or_else(|| {
                    unknown_point(ctx, &bodies[pi], j, &format!("body.{name}.joint"))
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
            Ok((Some(pi), joint))
        }
    }
}

/// How the linked tree is held: re-anchors the root body at `[root] point` (its pinned or
/// floating reference point) and reads the pin position.
pub(super) fn hold(
    ctx: &Ctx,
    spec: &RootSpec,
    bodies: &mut [Body],
    root_body: usize,
) -> Result<Root, ModelError> {
    // Re-anchor the root body at its pinned (or floating reference) point.
    if let Some(pt) = &spec.point {
        let shift = bodies[root_body]
            .point(pt.get_ref())
            .ok_or_else(|| unknown_point(ctx, &bodies[root_body], pt, "root.point"))?;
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
    Ok(match spec.kind {
        RootKind::Floating => Root::Floating,
        RootKind::Pinned => {
            let at = match &spec.at {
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
    })
}

/// The index of the body `name` names (at TOML path `path`).
fn find_body(
    ctx: &Ctx,
    bodies: &[Body],
    name: &Spanned<String>,
    path: &str,
) -> Result<usize, ModelError> {
    bodies
        .iter()
        .position(|b| &b.name == name.get_ref())
        .ok_or_else(|| ModelError::UnknownBody {
            name: name.get_ref().clone(),
            toml_path: path.to_string(),
            line: ctx.lines.of(name.span().start),
        })
}

/// The error for a point `body` does not have (at TOML path `path`).
fn unknown_point(ctx: &Ctx, body: &Body, point: &Spanned<String>, path: &str) -> ModelError {
    ModelError::UnknownPoint {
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
    }
}
