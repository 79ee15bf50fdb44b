//! The model: a tree of planar rigid bodies, its root, and force elements, validated from
//! a TOML description.
//!
//! Every body has one absolute angle θ (counter-clockwise, θ = 0 when the body's axis,
//! from its proximal joint toward its distal end, points straight down). A point of a body
//! is given by `[s, p]`: `s` along the axis from the proximal joint, `p` perpendicular
//! (to the left of the axis), both in metres; a bare number means `[s, 0]`. Negative `s`
//! puts a point behind the proximal joint, which is how a torso measured "from straight
//! up" or a stance leg pinned at its foot are described.
//!
//! The file format is documented in the repository's README ("Model files"). Loading is a
//! pure function of the text: [`Model::from_toml_str`].

pub mod params;

mod file;

pub use file::MAX_BODIES;
pub use params::{Expr, ExprError, NumOrExpr, Parameters};

/// A 2-vector `[s, p]` in a body frame or `[x, y]` in the world, metres.
pub type Vec2 = [f64; 2];

/// How the tree is held.
#[derive(Debug, Clone, PartialEq)]
pub enum Root {
    /// The root body's pinned point is fixed at `at` (world coordinates, m).
    Pinned {
        /// World position of the pin (m).
        at: Vec2,
    },
    /// The root point's `x`, `y` are the first two generalized coordinates (flight).
    Floating,
}

/// One rigid body of the tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// Unique name.
    pub name: String,
    /// Index of the parent body; `None` for the root body.
    pub parent: Option<usize>,
    /// Where this body's proximal joint sits on the parent, in the parent's frame (m).
    pub joint: Vec2,
    /// Mass (kg), ≥ 0.
    pub mass: f64,
    /// Moment of inertia about the centre of mass (kg m²), ≥ 0.
    pub inertia: f64,
    /// Centre of mass in the body frame (m).
    pub com: Vec2,
    /// Named points in the body frame (m). Always contains `origin` (the proximal joint as
    /// written in the file; it moves off the frame origin when the tree is re-rooted) and
    /// `com`.
    pub points: Vec<(String, Vec2)>,
}

impl Body {
    /// The body-frame position of point `name`, if the body has it.
    pub fn point(&self, name: &str) -> Option<Vec2> {
        self.points.iter().find(|(n, _)| n == name).map(|(_, p)| *p)
    }
}

/// A force element between two bodies (or one body and the world frame).
#[derive(Debug, Clone, PartialEq)]
pub enum Force {
    /// Torsional spring: potential `k/2 (θ_a − θ_b − rest)²` (θ_b = 0 when `b` is `None`).
    Spring {
        /// First body.
        a: usize,
        /// Second body, or the world.
        b: Option<usize>,
        /// Stiffness (N m/rad).
        stiffness: f64,
        /// Rest angle (rad).
        rest: f64,
    },
    /// Rotary damper: torque `−c (θ̇_a − θ̇_b)` on `a` and the opposite on `b`.
    Damper {
        /// First body.
        a: usize,
        /// Second body, or the world.
        b: Option<usize>,
        /// Coefficient (N m s/rad).
        coefficient: f64,
    },
    /// Inertial coupling (SPEC §5): a differential-driven rotor with kinetic energy
    /// `I_c (θ̇_a − θ̇_b)² / 8`. It enters the mass matrix; negative `I_c` is allowed and
    /// may make the mass matrix singular.
    InertialCoupling {
        /// First body.
        a: usize,
        /// Second body.
        b: usize,
        /// Rotor inertia `I_c` (kg m²).
        inertia: f64,
    },
}

/// A validated planar multibody model.
#[derive(Debug, Clone)]
pub struct Model {
    pub(crate) name: String,
    pub(crate) description: String,
    pub(crate) bodies: Vec<Body>,
    pub(crate) root_body: usize,
    pub(crate) root: Root,
    pub(crate) forces: Vec<Force>,
    pub(crate) gravity: f64,
    pub(crate) parameters: Parameters,
    pub(crate) source: String,
    pub(crate) overrides: Vec<(String, f64)>,
}

impl Model {
    /// Parses and validates a model from TOML text.
    ///
    /// # Errors
    /// A [`ModelError`](crate::ModelError) that names the line and key: malformed TOML,
    /// unknown bodies or points, negative masses, bad expressions, a parent structure that
    /// is not a tree, or a mass matrix that is singular at rest.
    pub fn from_toml_str(src: &str) -> Result<Self, crate::ModelError> {
        file::load(src, &[])
    }

    /// Like [`Model::from_toml_str`], with parameter values replaced before anything that
    /// depends on them is evaluated (`--set name=value`).
    ///
    /// # Errors
    /// As [`Model::from_toml_str`], and
    /// [`ModelError::UnknownParameter`](crate::ModelError::UnknownParameter) for an
    /// override of a name the file does not define.
    pub fn from_toml_str_with(
        src: &str,
        overrides: &[(String, f64)],
    ) -> Result<Self, crate::ModelError> {
        file::load(src, overrides)
    }

    /// The same model with more parameter overrides (later ones win).
    ///
    /// # Errors
    /// As [`Model::from_toml_str_with`].
    pub fn with_parameters(&self, overrides: &[(String, f64)]) -> Result<Self, crate::ModelError> {
        let mut all = self.overrides.clone();
        for (n, v) in overrides {
            all.retain(|(m, _)| m != n);
            all.push((n.clone(), *v));
        }
        file::load(&self.source, &all)
    }

    /// The model's name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The free-text description.
    pub fn description(&self) -> &str {
        &self.description
    }
    /// The bodies, in file order (which is the order of their angle coordinates).
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }
    /// Index of body `name`.
    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }
    /// Index of the root body.
    pub fn root_body(&self) -> usize {
        self.root_body
    }
    /// How the tree is held.
    pub fn root(&self) -> &Root {
        &self.root
    }
    /// The force elements.
    pub fn forces(&self) -> &[Force] {
        &self.forces
    }
    /// Gravitational acceleration (m/s², parameter `g`, default 9.81).
    pub fn gravity(&self) -> f64 {
        self.gravity
    }
    /// The evaluated parameters (built-ins `pi` and `g` included).
    pub fn parameters(&self) -> &Parameters {
        &self.parameters
    }
    /// The TOML text this model was read from.
    pub fn source(&self) -> &str {
        &self.source
    }
    /// Number of generalized coordinates: one angle per body, plus `x`, `y` when floating.
    pub fn n_coords(&self) -> usize {
        self.bodies.len() + self.base_dofs()
    }
    /// 2 for a floating root, 0 for a pinned one.
    pub fn base_dofs(&self) -> usize {
        match self.root {
            Root::Floating => 2,
            Root::Pinned { .. } => 0,
        }
    }
    /// Names of the generalized coordinates: `x`, `y` (floating only), then the body names.
    pub fn coord_names(&self) -> Vec<String> {
        let mut v = Vec::with_capacity(self.n_coords());
        if self.base_dofs() == 2 {
            v.push("x".to_string());
            v.push("y".to_string());
        }
        v.extend(self.bodies.iter().map(|b| b.name.clone()));
        v
    }
    /// Index of the generalized coordinate that is body `body`'s angle.
    pub fn angle_coord(&self, body: usize) -> usize {
        self.base_dofs() + body
    }
    /// Total mass (kg).
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.mass).sum()
    }
    /// The same tree held differently (for example pinned → floating at release).
    pub fn with_root(&self, root: Root) -> Self {
        let mut m = self.clone();
        m.root = root;
        m
    }
    /// The same bodies held at another point: body `body`'s point `point` becomes the root
    /// point (pinned at `root`'s position or floating), and the bodies in `drop` are
    /// removed (for example a massless arm that lets go). Absolute angles are unchanged by
    /// re-rooting, so a state maps across by body name; only the body frames' origins move
    /// to the new proximal joints.
    ///
    /// # Errors
    /// [`ModelError::UnknownBody`](crate::ModelError::UnknownBody) /
    /// [`ModelError::UnknownPoint`](crate::ModelError::UnknownPoint) for bad names,
    /// [`ModelError::NotATree`](crate::ModelError::NotATree) when dropping disconnects
    /// bodies from the new root, [`ModelError::Invalid`](crate::ModelError::Invalid) for a
    /// force element on a dropped body, and a singular mass matrix as in loading.
    pub fn rerooted(
        &self,
        body: &str,
        point: &str,
        root: Root,
        drop: &[String],
    ) -> Result<Model, crate::ModelError> {
        use crate::ModelError;
        let unknown = |name: &str, path: &str| ModelError::UnknownBody {
            name: name.to_string(),
            toml_path: path.to_string(),
            line: 0,
        };
        let r = self
            .body_index(body)
            .ok_or_else(|| unknown(body, "phase.root.body"))?;
        let rp = self.bodies[r]
            .point(point)
            .ok_or_else(|| ModelError::UnknownPoint {
                body: body.to_string(),
                point: point.to_string(),
                known: self.bodies[r]
                    .points
                    .iter()
                    .map(|(n, _)| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                toml_path: "phase.root.point".into(),
                line: 0,
            })?;
        let mut keep = vec![true; self.bodies.len()];
        for d in drop {
            let i = self.body_index(d).ok_or_else(|| unknown(d, "phase.drop"))?;
            keep[i] = false;
        }
        if !keep[r] {
            return Err(ModelError::Invalid {
                toml_path: "phase.drop".into(),
                reason: format!("the new root body `{body}` cannot be dropped"),
                line: 0,
            });
        }
        // Undirected edges: (a, point on a, b, point on b) in the current body frames.
        let edges: Vec<(usize, Vec2, usize, Vec2)> = self
            .bodies
            .iter()
            .enumerate()
            .filter_map(|(c, b)| b.parent.map(|p| (p, b.joint, c, [0.0, 0.0])))
            .filter(|(p, _, c, _)| keep[*p] && keep[*c])
            .collect();
        let nb = self.bodies.len();
        let mut parent: Vec<Option<(usize, Vec2)>> = vec![None; nb];
        let mut origin: Vec<Vec2> = vec![[0.0, 0.0]; nb];
        let mut seen = vec![false; nb];
        origin[r] = rp;
        seen[r] = true;
        let mut queue = std::collections::VecDeque::from([r]);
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
            .map(|i| self.bodies[i].name.clone())
            .collect();
        if !orphans.is_empty() {
            return Err(ModelError::NotATree {
                bodies: orphans,
                root: body.to_string(),
            });
        }
        let mut index = vec![usize::MAX; nb];
        let mut bodies = Vec::new();
        for i in 0..nb {
            if keep[i] {
                index[i] = bodies.len();
                let b = &self.bodies[i];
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
        let map = |i: usize| -> Result<usize, ModelError> {
            if keep[i] {
                Ok(index[i])
            } else {
                Err(ModelError::Invalid {
                    toml_path: "phase.drop".into(),
                    reason: format!(
                        "a force element acts on dropped body `{}`",
                        self.bodies[i].name
                    ),
                    line: 0,
                })
            }
        };
        let forces = self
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
            .collect::<Result<Vec<_>, ModelError>>()?;
        let m = Model {
            bodies,
            root_body: index[r],
            root,
            forces,
            ..self.clone()
        };
        crate::eom::check_mass_matrix_at_rest(&m)?;
        Ok(m)
    }

    /// Looks up `body.point`, returning the body index and the body-frame position.
    pub fn find_point(&self, body: &str, point: &str) -> Option<(usize, Vec2)> {
        let i = self.body_index(body)?;
        Some((i, self.bodies[i].point(point)?))
    }
}
