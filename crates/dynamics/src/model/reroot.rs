//! Re-rooting: the same bodies held at another point, for phases that pin a different
//! body or let one go.

use std::collections::VecDeque;

use super::validate::check_mass_matrix_at_rest;
use super::{Body, Force, Model, Root, Vec2};
use crate::ModelError;

impl Model {
    /// The same bodies held at another point: body `body`'s point `point` becomes the root
    /// point (pinned at `root`'s position or floating), and the bodies in `drop` are
    /// removed (for example a massless arm that lets go). Absolute angles are unchanged by
    /// re-rooting, so a state maps across by body name; only the body frames' origins move
    /// to the new proximal joints.
    ///
    /// # Errors
    /// [`ModelError::UnknownBody`] / [`ModelError::UnknownPoint`] for bad names,
    /// [`ModelError::NotATree`] when dropping disconnects bodies from the new root,
    /// [`ModelError::Invalid`] for a force element on a dropped body, and a singular mass
    /// matrix as in loading.
    pub fn rerooted(
        &self,
        body: &str,
        point: &str,
        root: Root,
        drop: &[String],
    ) -> Result<Model, ModelError> {
        let (r, rp) = new_root(self, body, point)?;
        let keep = kept(self, drop, r, body)?;
        let tree = regrow(self, &keep, r, rp, body)?;
        let (bodies, index) = moved_bodies(self, &keep, &tree);
        let forces = kept_forces(self, &keep, &index)?;
        let m = Model {
            bodies,
            root_body: index[r],
            root,
            forces,
            ..self.clone()
        };
        check_mass_matrix_at_rest(&m)?;
        Ok(m)
    }
}

/// The tree grown from the new root, in the old body indices and frames.
struct Regrown {
    /// Per body: its new parent and the joint on that parent (old parent frame), `None` for
    /// the new root and for dropped bodies.
    parent: Vec<Option<(usize, Vec2)>>,
    /// Per body: the point of its old frame that is its new proximal joint.
    origin: Vec<Vec2>,
}

fn unknown_body(name: &str, path: &str) -> ModelError {
    ModelError::UnknownBody {
        name: name.to_string(),
        toml_path: path.to_string(),
        line: 0,
    }
}

/// The index of the new root body `body` and the position of its point `point`.
fn new_root(model: &Model, body: &str, point: &str) -> Result<(usize, Vec2), ModelError> {
    let r = model
        .body_index(body)
        .ok_or_else(|| unknown_body(body, "phase.root.body"))?;
    let rp = model.bodies[r]
        .point(point)
        .ok_or_else(|| ModelError::UnknownPoint {
            body: body.to_string(),
            point: point.to_string(),
            known: model.bodies[r]
                .points
                .iter()
                .map(|(n, _)| n.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            toml_path: "phase.root.point".into(),
            line: 0,
        })?;
    Ok((r, rp))
}

/// Per body, whether it stays (is not in `drop`); the new root body `r` (named `body`)
/// must.
fn kept(model: &Model, drop: &[String], r: usize, body: &str) -> Result<Vec<bool>, ModelError> {
    let mut keep = vec![true; model.bodies.len()];
    for d in drop {
        let i = model
            .body_index(d)
            .ok_or_else(|| unknown_body(d, "phase.drop"))?;
        keep[i] = false;
    }
    if !keep[r] {
        return Err(ModelError::Invalid {
            toml_path: "phase.drop".into(),
            reason: format!("the new root body `{body}` cannot be dropped"),
            line: 0,
        });
    }
    Ok(keep)
}

/// The kept bodies' tree grown breadth-first from body `r` (named `body`) at its point
/// `rp`, refusing kept bodies that the dropped ones cut off.
fn regrow(
    model: &Model,
    keep: &[bool],
    r: usize,
    rp: Vec2,
    body: &str,
) -> Result<Regrown, ModelError> {
    // Undirected edges: (a, point on a, b, point on b) in the current body frames.
    let edges: Vec<(usize, Vec2, usize, Vec2)> = model
        .bodies
        .iter()
        .enumerate()
        .filter_map(|(c, b)| b.parent.map(|p| (p, b.joint, c, [0.0, 0.0])))
        .filter(|(p, _, c, _)| keep[*p] && keep[*c])
        .collect();
    let nb = model.bodies.len();
    let mut parent: Vec<Option<(usize, Vec2)>> = vec![None; nb];
    let mut origin: Vec<Vec2> = vec![[0.0, 0.0]; nb];
    let mut seen = vec![false; nb];
    origin[r] = rp;
    seen[r] = true;
    let mut queue = VecDeque::from([r]);
    while let Some(a) = queue.pop_front() {
        for &(u, pu, v, pv) in &edges {
            let (other, on_a, on_other) = if u == a {
                (v, pu, pv)
            } else if v == a {
                (u, pv, pu)
            } else {
                continue;
            };
            if seen[other] {
                continue;
            }
            seen[other] = true;
            parent[other] = Some((a, on_a));
            origin[other] = on_other;
            queue.push_back(other);
        }
    }
    let orphans: Vec<String> = (0..nb)
        .filter(|&i| keep[i] && !seen[i])
        .map(|i| model.bodies[i].name.clone())
        .collect();
    if !orphans.is_empty() {
        return Err(ModelError::NotATree {
            bodies: orphans,
            root: body.to_string(),
        });
    }
    Ok(Regrown { parent, origin })
}

/// The kept bodies in their new frames and tree, and each old body's new index
/// (`usize::MAX` for dropped ones).
fn moved_bodies(model: &Model, keep: &[bool], tree: &Regrown) -> (Vec<Body>, Vec<usize>) {
    let Regrown { parent, origin } = tree;
    let nb = model.bodies.len();
    let mut index = vec![usize::MAX; nb];
    let mut bodies = Vec::new();
    for i in 0..nb {
        if keep[i] {
            index[i] = bodies.len();
            let b = &model.bodies[i];
            let o = origin[i];
            let sh = |v: Vec2| [v[0] - o[0], v[1] - o[1]];
            bodies.push(Body {
                name: b.name.clone(),
                parent: None,
                joint: [0.0, 0.0],
                mass: b.mass,
                inertia: b.inertia,
                com: sh(b.com),
                points: b.points.iter().map(|(n, p)| (n.clone(), sh(*p))).collect(),
            });
        }
    }
    for i in 0..nb {
        if let (true, Some((p, j))) = (keep[i], parent[i]) {
            let op = origin[p];
            bodies[index[i]].parent = Some(index[p]);
            bodies[index[i]].joint = [j[0] - op[0], j[1] - op[1]];
        }
    }
    (bodies, index)
}

/// The force elements renumbered by `index`, refusing one on a dropped body.
fn kept_forces(model: &Model, keep: &[bool], index: &[usize]) -> Result<Vec<Force>, ModelError> {
    let map = |i: usize| -> Result<usize, ModelError> {
        if keep[i] {
            Ok(index[i])
        } else {
            Err(ModelError::Invalid {
                toml_path: "phase.drop".into(),
                reason: format!(
                    "a force element acts on dropped body `{}`",
                    model.bodies[i].name
                ),
                line: 0,
            })
        }
    };
    model
        .forces
        .iter()
        .map(|f| {
            Ok(match *f {
                Force::Spring {
                    a,
                    b,
                    stiffness,
                    rest,
                } => Force::Spring {
                    a: map(a)?,
                    b: b.map(map).transpose()?,
                    stiffness,
                    rest,
                },
                Force::Damper { a, b, coefficient } => Force::Damper {
                    a: map(a)?,
                    b: b.map(map).transpose()?,
                    coefficient,
                },
                Force::InertialCoupling { a, b, inertia } => Force::InertialCoupling {
                    a: map(a)?,
                    b: map(b)?,
                    inertia,
                },
            })
        })
        .collect::<Result<Vec<_>, ModelError>>()
}
