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
//!
//! This file holds the model's types; `file` reads them from TOML, `reroot` holds a tree
//! at another point, and `validate` checks what needs the equations of motion (a mass
//! matrix positive definite at rest). The types depend on none of those, so
//! [`crate::eom`] builds on them while loading builds on [`crate::eom`].

pub mod params;

mod file;
mod reroot;
mod validate;

pub use params::{Expr, ExprError, NumOrExpr, Parameters};

/// The most bodies a model file may have. Planar locomotion models have tens; the
/// equations of motion and `check`'s mass matrix grow as the cube and the square of the
/// count (a 10 000-body chain took minutes and gigabytes), and 256 bodies still load and
/// check in a fraction of a second.
pub const MAX_BODIES: usize = 256;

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
    /// Inertial coupling (docs/physics.md §5): a differential-driven rotor with kinetic energy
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

/// A validated planar multibody model: read one with [`Model::from_toml_str`], hold it
/// elsewhere with [`Model::with_root`] or [`Model::rerooted`].
#[derive(Debug, Clone)]
pub struct Model {
    pub(crate) name: String,
    pub(crate) description: String,
    pub(crate) bodies: Vec<Body>,
    pub(crate) root_body: usize,
    pub(crate) root: Root,
    pub(crate) forces: Vec<Force>,
    pub(crate) gravity: f64,
    pub(crate) slope: f64,
    pub(crate) parameters: Parameters,
    pub(crate) source: String,
    pub(crate) overrides: Vec<(String, f64)>,
}

impl Model {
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
    /// The ground's inclination γ (rad, top-level key `slope`, default 0). The model is
    /// written in the ground's frame: x along the slope, downhill toward +x, y normal to it;
    /// gravity there is `g (sin γ, −cos γ)`. Every phase and re-rooted tree keeps it.
    pub fn slope(&self) -> f64 {
        self.slope
    }
    /// The gravity vector in the ground's frame (m/s²): `g (sin γ, −cos γ)`.
    pub fn gravity_vector(&self) -> Vec2 {
        let (s, c) = libm::sincos(self.slope);
        [self.gravity * s, -(self.gravity * c)]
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
    /// Looks up `body.point`, returning the body index and the body-frame position.
    pub fn find_point(&self, body: &str, point: &str) -> Option<(usize, Vec2)> {
        let i = self.body_index(body)?;
        Some((i, self.bodies[i].point(point)?))
    }
}
