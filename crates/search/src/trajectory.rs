//! Whole-cycle trajectories of a gait, for pictures and animations.
//!
//! A solution of a symmetric half-map describes half a cycle; the other half is its mirror
//! image in time and space (docs/physics.md §1). [`gait_trajectory`] integrates the half-map at a
//! solution through all its phases, samples it, and pastes the mirrored half in front, so
//! the frames run from the mirror image of the section state (`t = −T`) through the
//! symmetric start state (`t = 0`) to the section state (`t = T`).
//!
//! The mirror line is the vertical through the centre of mass of the start state: a state
//! that is its own mirror-time-reversal image has its centre of mass on the line. A
//! mirrored frame shows every point reflected in it; its coordinates are mapped as the
//! symmetry maps them (angles and `x` reflected, `ẏ` reversed, see [`Frame`]).
//!
//! [`Poser`] turns one state of any tree into world positions of every body's named points;
//! `gaitfind simulate` uses it for trajectories that are not gaits.

use std::ops::ControlFlow;

use gaitfind_dynamics::ode::DenseStep;
use gaitfind_dynamics::{Eom, Model, Root, Vec2};

use crate::halfmap::{HalfMap, ModelHalfMap, PhaseObserver, PointFailure};

/// Names of one body and its points, as drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyInfo {
    /// Body name from the model file.
    pub name: String,
    /// Names of the body's points (always `origin` and `com` first, then the file's).
    pub points: Vec<String>,
    /// Mass (kg); massless bodies are drawn thinner.
    pub mass: f64,
}

/// World positions of one body's points in one frame (same order as [`BodyInfo::points`]).
#[derive(Debug, Clone, PartialEq)]
pub struct BodyPose {
    /// Positions (m).
    pub points: Vec<Vec2>,
    /// Velocities (m/s).
    pub velocities: Vec<Vec2>,
}

/// One sampled instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Time (s), `0` at the start state of the half-map.
    pub t: f64,
    /// Phase of the half-map the state belongs to.
    pub phase: usize,
    /// Whether this frame is in the mirrored half (`t < 0`).
    pub mirrored: bool,
    /// Coordinates of the phase's tree (`x`, `y` of a floating root first, then one
    /// absolute angle per body, rad). In a mirrored frame: the reflected state (angles and
    /// `x` reflected in the mirror line).
    pub q: Vec<f64>,
    /// Rates (m/s, rad/s). In a mirrored frame: mirror and time reversal applied (angle
    /// rates and `ẋ` unchanged, `ẏ` reversed).
    pub qd: Vec<f64>,
    /// Total mechanical energy (J).
    pub energy: f64,
    /// Every body's pose, `None` for a body that the phase drops (a massless arm in flight).
    pub bodies: Vec<Option<BodyPose>>,
}

/// A sampled trajectory with the geometry to draw it.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Model name.
    pub model: String,
    /// The bodies, in the order of [`Frame::bodies`].
    pub bodies: Vec<BodyInfo>,
    /// Coordinate names of each phase (see [`Frame::q`]).
    pub coords: Vec<Vec<String>>,
    /// The frames in time order.
    pub frames: Vec<Frame>,
    /// Pinned supports (handholds, stance feet) used anywhere in the trajectory (m).
    pub supports: Vec<Vec2>,
    /// Where each phase's root is pinned (m), `None` for a floating phase; a mirrored
    /// frame's support is the mirror image (see [`support_of`](Self::support_of)).
    pub phase_roots: Vec<Option<Vec2>>,
    /// Height of the ceiling or ground (m): the `y` of the first pinned support.
    pub surface_y: Option<f64>,
    /// Whether the model hangs below its support (brachiation) rather than stands on it.
    pub hanging: bool,
    /// `x` of the mirror line (m); `None` for a trajectory that is not a mirrored gait.
    pub mirror_x: Option<f64>,
    /// The point whose path is traced (the swing hand or foot): body and point index.
    pub trace: Option<(usize, usize)>,
}

impl Trajectory {
    /// The support holding the tree in frame `f` (m), `None` in flight.
    pub fn support_of(&self, f: &Frame) -> Option<Vec2> {
        let at = self.phase_roots.get(f.phase).copied().flatten()?;
        Some(match (f.mirrored, self.mirror_x) {
            (true, Some(a)) => [2.0 * a - at[0], at[1]],
            _ => at,
        })
    }

    /// Positions of the traced point over all frames where its body exists.
    pub fn trace_path(&self) -> Vec<Vec2> {
        self.trace_samples().map(|(_, p, _)| p).collect()
    }

    /// Time, position and velocity of the traced point in every frame where its body
    /// exists.
    pub fn trace_samples(&self) -> impl Iterator<Item = (f64, Vec2, Vec2)> + '_ {
        let tr = self.trace;
        self.frames.iter().filter_map(move |f| {
            let (b, p) = tr?;
            f.bodies[b]
                .as_ref()
                .map(|pose| (f.t, pose.points[p], pose.velocities[p]))
        })
    }

    /// The smallest axis-aligned box holding every point of every frame and the supports,
    /// as `[x_min, x_max, y_min, y_max]` (m).
    pub fn bounds(&self) -> [f64; 4] {
        let mut b = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        let all = self
            .frames
            .iter()
            .flat_map(|f| f.bodies.iter().flatten())
            .flat_map(|pose| pose.points.iter())
            .chain(self.supports.iter());
        for p in all {
            b[0] = b[0].min(p[0]);
            b[1] = b[1].max(p[0]);
            b[2] = b[2].min(p[1]);
            b[3] = b[3].max(p[1]);
        }
        b
    }
}

/// Computes world positions of the bodies' points of one tree.
#[derive(Debug, Clone)]
pub struct Poser {
    /// For each drawn body: its index in the tree and its points' body-frame positions.
    map: Vec<Option<(usize, Vec<Vec2>)>>,
}

impl Poser {
    /// A poser for states of `tree` (a model, possibly re-rooted or with dropped bodies),
    /// drawing the bodies `bodies` (matched by name).
    pub fn new(tree: &Model, bodies: &[BodyInfo]) -> Self {
        let map = bodies
            .iter()
            .map(|info| {
                let k = tree.body_index(&info.name)?;
                let body = &tree.bodies()[k];
                let pts = info
                    .points
                    .iter()
                    .map(|p| body.point(p).unwrap_or(body.com))
                    .collect();
                Some((k, pts))
            })
            .collect();
        Self { map }
    }

    /// The poses of all bodies at the state `q`, `qd` of the tree (`eom` its equations).
    pub fn pose(&self, eom: &Eom, q: &[f64], qd: &[f64]) -> Vec<Option<BodyPose>> {
        self.map
            .iter()
            .map(|m| {
                m.as_ref().map(|(k, pts)| {
                    let (points, velocities) = pts
                        .iter()
                        .map(|&local| {
                            let k = eom.point(*k, local, q, qd, None, None);
                            (k.pos, k.vel)
                        })
                        .unzip();
                    BodyPose { points, velocities }
                })
            })
            .collect()
    }
}

/// The bodies of `model` with their point names (`origin`, `com`, then the file's points).
pub fn body_infos(model: &Model) -> Vec<BodyInfo> {
    model
        .bodies()
        .iter()
        .map(|b| {
            let mut points = vec!["origin".to_string(), "com".to_string()];
            points.extend(
                b.points
                    .iter()
                    .map(|(n, _)| n.clone())
                    .filter(|n| n != "origin" && n != "com"),
            );
            BodyInfo {
                name: b.name.clone(),
                points,
                mass: b.mass,
            }
        })
        .collect()
}

/// Samples the accepted steps of an integration at `t = k·dt`, `k = 0, 1, 2, …` (times
/// counted, not summed, so they do not drift).
#[derive(Debug, Clone, Default)]
pub struct EveryDt {
    dt: f64,
    k: u64,
    y: Vec<f64>,
}

impl EveryDt {
    /// Samples every `dt` seconds from `t = 0`.
    pub fn new(dt: f64) -> Self {
        Self {
            dt,
            k: 0,
            y: Vec::new(),
        }
    }

    /// Calls `f(t, y)` with the interpolated state at every sample time in the step of
    /// `dense` (up to and including its end) not yet taken.
    pub fn sample(&mut self, dense: &DenseStep<'_>, mut f: impl FnMut(f64, &[f64])) {
        self.y.resize(dense.dim(), 0.0);
        loop {
            let t = self.k as f64 * self.dt;
            if t > dense.t_end() {
                break;
            }
            if dense.eval_to(t, &mut self.y).is_ok() {
                f(t, &self.y);
            }
            self.k += 1;
        }
    }
}

/// Samples the phases' steps every `dt` into frames.
struct Sampler<'a> {
    map: &'a ModelHalfMap,
    posers: Vec<Poser>,
    every: EveryDt,
    frames: Vec<Frame>,
}

impl Sampler<'_> {
    fn push(&mut self, phase: usize, t: f64, y: &[f64]) {
        let eom = self.map.phase_eom(phase);
        let n = eom.n_coords();
        let (q, qd) = y[..2 * n].split_at(n);
        let mut ws = eom.workspace::<f64>();
        let energy = eom.energy(q, qd, &mut ws).total();
        self.frames.push(Frame {
            t,
            phase,
            mirrored: false,
            q: q.to_vec(),
            qd: qd.to_vec(),
            energy,
            bodies: self.posers[phase].pose(eom, q, qd),
        });
    }
}

impl PhaseObserver for Sampler<'_> {
    fn on_phase_step(&mut self, phase: usize, dense: &DenseStep<'_>) -> ControlFlow<()> {
        let mut every = std::mem::take(&mut self.every);
        every.sample(dense, |t, y| self.push(phase, t, y));
        self.every = every;
        ControlFlow::Continue(())
    }
}

/// The whole cycle of the gait at solution `x` of `map`, sampled every `dt` seconds (the
/// start and section states are always included).
///
/// A `dt` that is not a positive number gives 200 frames per half; `dt` is bounded below by
/// `T / 10 000` (`T` the half period).
///
/// # Errors
/// The [`PointFailure`] of the half-map run at `x`.
pub fn gait_trajectory(map: &ModelHalfMap, x: &[f64], dt: f64) -> Result<Trajectory, PointFailure> {
    let model = map.model();
    let bodies = body_infos(model);
    let np = map.n_phases();
    let posers: Vec<Poser> = (0..np)
        .map(|k| Poser::new(map.phase_model(k), &bodies))
        .collect();
    let mut ws = map.workspace();
    // A first run finds the half period, so that `dt` can be bounded below.
    let half = map.run_traced(x, &mut ws, &mut NoObserver)?.t;
    let dt = if dt.is_finite() && dt > 0.0 {
        dt.max(half / 10_000.0)
    } else {
        half / 200.0
    };
    let mut s = Sampler {
        map,
        posers,
        every: EveryDt::new(dt),
        frames: Vec::new(),
    };
    let t_end = map.run_traced(x, &mut ws, &mut s)?.t;
    let last = np - 1;
    if s.frames.last().is_none_or(|f| f.t < t_end - 1e-12) {
        let end = ws.end_state().to_vec();
        s.push(last, t_end, &end);
    }
    let mut forward = s.frames;

    // The mirror line through the start state's centre of mass.
    let first = &forward[0];
    let mirror_x = centre_of_mass(model, first)[0];
    let coords: Vec<Vec<String>> = (0..np).map(|k| map.phase_model(k).coord_names()).collect();
    let mut frames: Vec<Frame> = forward
        .iter()
        .rev()
        .filter(|f| f.t > 0.0)
        .map(|f| mirror(f, mirror_x, map.phase_model(f.phase).base_dofs()))
        .collect();
    frames.append(&mut forward);

    let mut supports: Vec<Vec2> = Vec::new();
    for k in 0..np {
        if let Root::Pinned { at } = map.phase_model(k).root() {
            for p in [*at, [2.0 * mirror_x - at[0], at[1]]] {
                if !supports
                    .iter()
                    .any(|s| (s[0] - p[0]).abs() + (s[1] - p[1]).abs() < 1e-9)
                {
                    supports.push(p);
                }
            }
        }
    }
    let phase_roots = (0..np)
        .map(|k| match map.phase_model(k).root() {
            Root::Pinned { at } => Some(*at),
            Root::Floating => None,
        })
        .collect();
    let surface_y = supports.first().map(|s| s[1]);
    let com_y = centre_of_mass(model, &frames[frames.len() / 2])[1];
    let hanging = surface_y.is_some_and(|y| com_y < y);
    let trace = map.spec().touchdown.as_deref().and_then(|td| {
        let (b, p) = td.split_once('.')?;
        let bi = bodies.iter().position(|i| i.name == b)?;
        let pi = bodies[bi].points.iter().position(|n| n == p)?;
        Some((bi, pi))
    });
    Ok(Trajectory {
        model: model.name().to_string(),
        bodies,
        coords,
        frames,
        supports,
        phase_roots,
        surface_y,
        hanging,
        mirror_x: Some(mirror_x),
        trace,
    })
}

struct NoObserver;

impl PhaseObserver for NoObserver {
    fn on_phase_step(&mut self, _: usize, _: &DenseStep<'_>) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

/// The frame's image under mirror (about `x = a`) and time reversal.
fn mirror(f: &Frame, a: f64, base: usize) -> Frame {
    let mut q: Vec<f64> = f.q.iter().map(|v| -v).collect();
    let mut qd = f.qd.clone();
    if base == 2 {
        q[0] = 2.0 * a - f.q[0];
        q[1] = f.q[1];
        qd[1] = -f.qd[1];
    }
    Frame {
        t: -f.t,
        phase: f.phase,
        mirrored: true,
        q,
        qd,
        energy: f.energy,
        bodies: f
            .bodies
            .iter()
            .map(|b| {
                b.as_ref().map(|pose| BodyPose {
                    points: pose.points.iter().map(|p| [2.0 * a - p[0], p[1]]).collect(),
                    velocities: pose.velocities.iter().map(|v| [v[0], -v[1]]).collect(),
                })
            })
            .collect(),
    }
}

/// Mass-weighted mean of the bodies' centres of mass in a frame (point index 1 is `com`).
fn centre_of_mass(model: &Model, f: &Frame) -> Vec2 {
    let (mut m, mut x, mut y) = (0.0, 0.0, 0.0);
    for (b, pose) in model.bodies().iter().zip(&f.bodies) {
        if let Some(pose) = pose {
            m += b.mass;
            x += b.mass * pose.points[1][0];
            y += b.mass * pose.points[1][1];
        }
    }
    if m > 0.0 {
        [x / m, y / m]
    } else {
        [0.0, 0.0]
    }
}

/// The one-sided contact report of a standing gait (docs/physics.md §4.6, §4.7): a foot can push on
/// the ground but not pull, and no point should pass below it.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactReport {
    /// Samples per half-map the report is taken over.
    pub samples: usize,
    /// The smallest vertical force of the ground on the stance foot (N) and when (s), over
    /// the phases pinned on the ground without locked bodies. Negative: the gait needs a
    /// foot that pulls on the floor.
    pub min_normal_force: Option<(f64, f64)>,
    /// The lowest point of the tree relative to the ground, other than the stance foot:
    /// `body.point`, height (m; negative: it passes through the floor) and time (s).
    pub lowest_point: Option<(String, f64, f64)>,
}

/// The [`ContactReport`] of the gait at `x` of `map`, sampled at 500 instants of the
/// half-map (the mirrored half has the same values). `None` for a model that hangs from
/// its support (brachiation: the grip holds in both directions) or has no pinned support.
///
/// # Errors
/// The [`PointFailure`] of the half-map run at `x`.
pub fn contact_report(
    map: &ModelHalfMap,
    x: &[f64],
) -> Result<Option<ContactReport>, PointFailure> {
    const SAMPLES: usize = 500;
    let mut ws = map.workspace();
    let half = map.run_traced(x, &mut ws, &mut NoObserver)?.t;
    let tr = gait_trajectory(map, x, half / SAMPLES as f64)?;
    let Some(ground) = tr.surface_y.filter(|_| !tr.hanging) else {
        return Ok(None);
    };
    let mut min_force: Option<(f64, f64)> = None;
    let mut lowest: Option<(String, f64, f64)> = None;
    for f in tr.frames.iter().filter(|f| !f.mirrored) {
        let support = tr.support_of(f);
        if let (Some(s), false) = (support, map.phase_locked(f.phase)) {
            if (s[1] - ground).abs() < 1e-12 {
                let eom = map.phase_eom(f.phase);
                let mut qdd = vec![0.0; f.q.len()];
                if eom
                    .qdd_to(&f.q, &f.qd, &mut qdd, &mut eom.workspace())
                    .is_ok()
                {
                    let fy = eom.pin_force(&f.q, &f.qd, &qdd)[1];
                    if min_force.is_none_or(|(m, _)| fy < m) {
                        min_force = Some((fy, f.t));
                    }
                }
            }
        }
        for (info, pose) in tr.bodies.iter().zip(&f.bodies) {
            let Some(pose) = pose else { continue };
            for (name, p) in info.points.iter().zip(&pose.points) {
                let held =
                    support.is_some_and(|s| (s[0] - p[0]).abs() + (s[1] - p[1]).abs() < 1e-9);
                let h = p[1] - ground;
                if !held && lowest.as_ref().is_none_or(|(_, m, _)| h < *m) {
                    lowest = Some((format!("{}.{name}", info.name), h, f.t));
                }
            }
        }
    }
    Ok(Some(ContactReport {
        samples: SAMPLES,
        min_normal_force: min_force,
        lowest_point: lowest,
    }))
}

/// A contact that lets go: a point resting on the ceiling or ground (on it, at rest) at the
/// start of a phase whose tree does not hold it.
#[derive(Debug, Clone, PartialEq)]
pub struct LiftOff {
    /// Time (s).
    pub t: f64,
    /// The phase that begins.
    pub phase: usize,
    /// `body.point`.
    pub point: String,
    /// The point's acceleration away from the support (m/s²): upward from a ground,
    /// downward from a ceiling. Negative: it would accelerate *into* the support, so the
    /// phase sequence is not physical there (the contact would have to pull).
    pub acceleration_away: f64,
    /// The jerk away from the support (m/s³): decides when the acceleration is zero (a
    /// lift-off at zero normal force must then have positive jerk).
    pub jerk_away: f64,
}

/// Records the first state of every phase.
struct PhaseStarts(Vec<Option<(f64, Vec<f64>)>>);

impl PhaseObserver for PhaseStarts {
    fn on_phase_step(&mut self, phase: usize, dense: &DenseStep<'_>) -> ControlFlow<()> {
        if self.0[phase].is_none() {
            let mut y = vec![0.0; dense.dim()];
            if dense.eval_to(dense.t_start(), &mut y).is_ok() {
                self.0[phase] = Some((dense.t_start(), y));
            }
        }
        ControlFlow::Continue(())
    }
}

/// Every [`LiftOff`] of the gait at `x` of `map`: at the start of each phase without locked
/// bodies, the named points that sit on the support surface (within 1e-9 m of the first
/// phase's pin height) at rest (speed below 1e-6 m/s), other than the phase's own pin, with
/// their acceleration away from the surface in that phase. Empty for a model without a
/// pinned support.
///
/// # Errors
/// The [`PointFailure`] of the half-map run at `x`.
pub fn lift_offs(map: &ModelHalfMap, x: &[f64]) -> Result<Vec<LiftOff>, PointFailure> {
    let np = map.n_phases();
    let mut starts = PhaseStarts(vec![None; np]);
    let mut ws = map.workspace();
    map.run_traced(x, &mut ws, &mut starts)?;
    let Root::Pinned { at: surface } = map.phase_model(0).root() else {
        return Ok(Vec::new());
    };
    let surface_y = surface[1];
    let mut out = Vec::new();
    let mut away_sign = None;
    for (k, start) in starts.0.iter().enumerate() {
        let Some((t, y)) = start else { continue };
        let (model, eom) = (map.phase_model(k), map.phase_eom(k));
        let n = eom.n_coords();
        let (q, qd) = y[..2 * n].split_at(n);
        let (mut qdd, mut qddd) = (vec![0.0; n], vec![0.0; n]);
        let ok = eom.qdd_to(q, qd, &mut qdd, &mut eom.workspace()).is_ok()
            && eom
                .qddd_to(q, qd, &qdd, &mut qddd, &mut eom.workspace())
                .is_ok();
        if !ok {
            continue;
        }
        // Up is away from a ground, down from a ceiling (the tree hangs below it).
        let sign = *away_sign.get_or_insert_with(|| {
            let (mut m, mut my) = (0.0, 0.0);
            for (b, body) in model.bodies().iter().enumerate() {
                m += body.mass;
                my += body.mass * eom.point(b, body.com, q, qd, None, None).pos[1];
            }
            if my < m * surface_y {
                -1.0
            } else {
                1.0
            }
        });
        if map.phase_locked(k) {
            continue;
        }
        let pin = match model.root() {
            Root::Pinned { at } => Some(*at),
            Root::Floating => None,
        };
        for (b, body) in model.bodies().iter().enumerate() {
            let mut seen: Vec<Vec2> = Vec::new();
            // The file's own point names first, so a hand is not reported as `origin`.
            let mut points: Vec<&(String, Vec2)> = body.points.iter().collect();
            points.sort_by_key(|(name, _)| name == "origin" || name == "com");
            for (name, local) in points {
                if seen.contains(local) {
                    continue;
                }
                seen.push(*local);
                let pk = eom.point(b, *local, q, qd, Some(&qdd), Some(&qddd));
                let on = (pk.pos[1] - surface_y).abs() < 1e-9;
                let still = pk.vel[0].hypot(pk.vel[1]) < 1e-6;
                let pinned =
                    pin.is_some_and(|a| (a[0] - pk.pos[0]).abs() + (a[1] - pk.pos[1]).abs() < 1e-9);
                if on && still && !pinned {
                    out.push(LiftOff {
                        t: *t,
                        phase: k,
                        point: format!("{}.{name}", body.name),
                        acceleration_away: sign * pk.acc[1],
                        jerk_away: sign * pk.jerk[1],
                    });
                }
            }
        }
    }
    Ok(out)
}
