//! MCAP files of a [`Trajectory`], for Foxglove's 3D and Plot panels.
//!
//! A file holds, in one indexed, zstd-chunked data section (so that a viewer can seek):
//!
//! - channel `/scene`: one `foxglove.SceneUpdate` per frame (JSON messages, a JSON Schema of
//!   the fields written). Entity `bodies` has one line primitive per drawn segment (from each
//!   body's centre of mass to each of its other points; massless bodies thinner) and a sphere
//!   at each body's origin (its joint) and centre of mass; entity `surface` has the ceiling or
//!   ground as a long line and a small cube at every support; entity `trace` is the path of the
//!   swing hand or foot so far as a line strip. Every message carries every entity, so a
//!   viewer that seeks shows the right picture at once.
//! - channel `/state`: one JSON message per frame with `t` (the trajectory's own time, s),
//!   `time` (s since the first frame), `phase`, `mirrored`, `q` and `qd` keyed by coordinate
//!   name, `energy` (J), and `points.<body>.<point>.{x,y}` (m) for every drawn body. Nesting
//!   body and point, rather than a key `"body.point"`, keeps each name a plain field, so a
//!   Plot path reads `/state.points.swing.hand.y`.
//! - a metadata record `gaitfind` (version, model, kind, search, unknowns, solution,
//!   parameters set, frame count, the original time of the first frame) and attachments: the
//!   model file as `model.toml` and, for a search solution, its JSON as `solution.json`.
//!
//! Axes: the planar model lies in the x–z plane of the 3D scene, planar `x` → 3D `x`,
//! planar `y` → 3D `z` (3D `y` = 0), so up in the model is up in Foxglove; look along +y
//! (from the −y side) to see +x to the right. Scene coordinates are written as `f32`: they only
//! draw, and the shorter numbers keep the files small; `/state` keeps full `f64`.
//!
//! Message log and publish times are nanoseconds since the first frame: gait cycles start at
//! `t = −T`, and a viewer's timeline starts at 0.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use ::mcap::records::{MessageHeader, Metadata};
use ::mcap::{Attachment, WriteOptions};
use anyhow::{Context, Result};
use gaitfind_dynamics::Vec2;
use gaitfind_search::trajectory::{Frame, Trajectory};
use serde::Serialize;
use serde_json::{json, Map, Value};

use crate::error::{coded, IO_ERROR};

/// What the file records besides the frames.
pub struct McapInfo<'a> {
    /// `gait_cycle`, `simulate` or `steps`.
    pub kind: &'a str,
    /// The search the frames come from.
    pub search: Option<&'a str>,
    /// The search's unknown names.
    pub unknowns: &'a [String],
    /// The search's unknowns at this trajectory (empty without a search).
    pub x: &'a [f64],
    /// `--set` overrides.
    pub parameters_set: &'a [(String, f64)],
    /// The model file's text.
    pub model_text: &'a str,
    /// The solution as JSON, for a file written by `search`.
    pub solution_json: Option<String>,
}

#[derive(Serialize, Clone, Copy)]
struct Vec3 {
    x: f32,
    y: f32,
    z: f32,
}

#[derive(Serialize, Clone, Copy)]
struct Quaternion {
    x: f32,
    y: f32,
    z: f32,
    w: f32,
}

#[derive(Serialize, Clone, Copy)]
struct Pose {
    position: Vec3,
    orientation: Quaternion,
}

#[derive(Serialize, Clone, Copy)]
struct Color {
    r: f32,
    g: f32,
    b: f32,
    a: f32,
}

#[derive(Serialize, Clone, Copy)]
struct Time {
    sec: u64,
    nsec: u32,
}

#[derive(Serialize)]
struct LinePrimitive {
    #[serde(rename = "type")]
    kind: u8,
    pose: Pose,
    thickness: f32,
    scale_invariant: bool,
    points: Vec<Vec3>,
    color: Color,
    colors: [Color; 0],
    indices: [u32; 0],
}

/// A `foxglove.SpherePrimitive` or `foxglove.CubePrimitive` (the same fields).
#[derive(Serialize)]
struct Solid {
    pose: Pose,
    size: Vec3,
    color: Color,
}

#[derive(Serialize)]
struct KeyValue {
    key: String,
    value: String,
}

#[derive(Serialize)]
struct SceneEntity {
    timestamp: Time,
    frame_id: &'static str,
    id: &'static str,
    lifetime: Time,
    frame_locked: bool,
    metadata: Vec<KeyValue>,
    arrows: [(); 0],
    cubes: Vec<Solid>,
    spheres: Vec<Solid>,
    cylinders: [(); 0],
    lines: Vec<LinePrimitive>,
    triangles: [(); 0],
    texts: [(); 0],
    models: [(); 0],
}

#[derive(Serialize)]
struct SceneUpdate {
    deletions: [(); 0],
    entities: Vec<SceneEntity>,
}

const LINE_STRIP: u8 = 0;
const IDENTITY: Quaternion = Quaternion {
    x: 0.0,
    y: 0.0,
    z: 0.0,
    w: 1.0,
};
/// At most this many points of the traced path per message (plus the current one): the path
/// so far in every message grows the file with the square of the frame count otherwise.
const TRACE_POINTS: usize = 256;
const PALETTE: [Color; 4] = [
    rgb(0.12, 0.47, 0.71),
    rgb(0.84, 0.15, 0.16),
    rgb(0.17, 0.63, 0.17),
    rgb(0.58, 0.40, 0.74),
];
const GREY: Color = rgb(0.5, 0.5, 0.5);
const DARK: Color = rgb(0.15, 0.15, 0.15);
const ORANGE: Color = rgb(1.0, 0.5, 0.05);

const fn rgb(r: f32, g: f32, b: f32) -> Color {
    Color { r, g, b, a: 1.0 }
}

/// Planar `(x, y)` → scene `(x, 0, y)`.
fn to_3d(p: Vec2) -> Vec3 {
    Vec3 {
        x: p[0] as f32,
        y: 0.0,
        z: p[1] as f32,
    }
}

fn at(p: Vec2) -> Pose {
    Pose {
        position: to_3d(p),
        orientation: IDENTITY,
    }
}

fn cube(size: f64) -> Vec3 {
    let s = size as f32;
    Vec3 { x: s, y: s, z: s }
}

fn strip(points: Vec<Vec3>, thickness: f64, color: Color) -> LinePrimitive {
    LinePrimitive {
        kind: LINE_STRIP,
        pose: at([0.0, 0.0]),
        thickness: thickness as f32,
        scale_invariant: false,
        points,
        color,
        colors: [],
        indices: [],
    }
}

fn time(ns: u64) -> Time {
    Time {
        sec: ns / 1_000_000_000,
        nsec: (ns % 1_000_000_000) as u32,
    }
}

/// Sizes of the drawn things, as fractions of the scene's extent (so that no model needs its
/// own numbers).
struct Look {
    extent: f64,
    surface: Option<(f64, f64, f64)>,
    trace_stride: usize,
}

impl Look {
    fn new(tr: &Trajectory) -> Self {
        let b = tr.bounds();
        let extent = (b[1] - b[0]).max(b[3] - b[2]).max(1e-3);
        let surface = tr.surface_y.map(|y| {
            let pad = 0.25 * extent;
            (b[0] - pad, b[1] + pad, y)
        });
        Self {
            extent: if extent.is_finite() { extent } else { 1.0 },
            surface,
            trace_stride: tr.frames.len().div_ceil(TRACE_POINTS).max(1),
        }
    }
}

fn entity(id: &'static str, stamp: Time) -> SceneEntity {
    SceneEntity {
        timestamp: stamp,
        frame_id: "world",
        id,
        lifetime: time(0),
        frame_locked: false,
        metadata: Vec::new(),
        arrows: [],
        cubes: Vec::new(),
        spheres: Vec::new(),
        cylinders: [],
        lines: Vec::new(),
        triangles: [],
        texts: [],
        models: [],
    }
}

fn scene(tr: &Trajectory, look: &Look, i: usize, stamp: Time) -> SceneUpdate {
    let f = &tr.frames[i];
    let l = look.extent;
    let mut bodies = entity("bodies", stamp);
    for (k, (info, pose)) in tr.bodies.iter().zip(&f.bodies).enumerate() {
        let Some(pose) = pose else { continue };
        let color = PALETTE[k % PALETTE.len()];
        let massive = info.mass > 0.0;
        let thickness = if massive { 0.015 * l } else { 0.006 * l };
        // Point 0 is the origin (the joint), point 1 the centre of mass.
        let com = pose.points[1];
        for (j, &p) in pose.points.iter().enumerate() {
            if j != 1 {
                bodies
                    .lines
                    .push(strip(vec![to_3d(com), to_3d(p)], thickness, color));
            }
        }
        bodies.spheres.push(Solid {
            pose: at(pose.points[0]),
            size: cube(0.035 * l),
            color: DARK,
        });
        if massive {
            bodies.spheres.push(Solid {
                pose: at(com),
                size: cube(0.05 * l),
                color,
            });
        }
    }
    let mut surface = entity("surface", stamp);
    if let Some((x0, x1, y)) = look.surface {
        surface
            .lines
            .push(strip(vec![to_3d([x0, y]), to_3d([x1, y])], 0.008 * l, GREY));
    }
    surface.cubes = tr
        .supports
        .iter()
        .map(|&s| Solid {
            pose: at(s),
            size: cube(0.04 * l),
            color: DARK,
        })
        .collect();
    let mut entities = vec![bodies, surface];
    if let Some((b, p)) = tr.trace {
        let mut path: Vec<Vec3> = tr.frames[..=i]
            .iter()
            .enumerate()
            .filter(|(j, _)| j % look.trace_stride == 0 || *j == i)
            .filter_map(|(_, g)| g.bodies[b].as_ref().map(|pose| to_3d(pose.points[p])))
            .collect();
        if path.len() == 1 {
            path.push(path[0]);
        }
        let mut trace = entity("trace", stamp);
        trace.lines.push(strip(path, 0.005 * l, ORANGE));
        entities.push(trace);
    }
    SceneUpdate {
        deletions: [],
        entities,
    }
}

fn named(names: &[String], values: &[f64]) -> Map<String, Value> {
    names
        .iter()
        .zip(values)
        .map(|(n, v)| (n.clone(), json!(v)))
        .collect()
}

fn state(tr: &Trajectory, f: &Frame, time: f64) -> Value {
    let names = &tr.coords[f.phase];
    let mut points = Map::new();
    for (info, pose) in tr.bodies.iter().zip(&f.bodies) {
        let Some(pose) = pose else { continue };
        let body: Map<String, Value> = info
            .points
            .iter()
            .zip(&pose.points)
            .map(|(n, p)| (n.clone(), json!({"x": p[0], "y": p[1]})))
            .collect();
        points.insert(info.name.clone(), Value::Object(body));
    }
    json!({
        "t": f.t,
        "time": time,
        "phase": f.phase,
        "mirrored": f.mirrored,
        "q": named(names, &f.q),
        "qd": named(names, &f.qd),
        "energy": f.energy,
        "points": points,
    })
}

fn typed(t: &str) -> Value {
    json!({ "type": t })
}

fn object(title: Option<&str>, props: Vec<(String, Value)>) -> Value {
    let mut o = json!({
        "type": "object",
        "properties": props.into_iter().collect::<Map<String, Value>>(),
    });
    if let Some(t) = title {
        o["title"] = json!(t);
    }
    o
}

fn fields(title: &str, names: &[&str], t: &str) -> Value {
    object(
        Some(title),
        names.iter().map(|n| (n.to_string(), typed(t))).collect(),
    )
}

fn array(items: Value) -> Value {
    json!({ "type": "array", "items": items })
}

fn props(v: Vec<(&str, Value)>) -> Vec<(String, Value)> {
    v.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
}

/// JSON Schema of the `foxglove.SceneUpdate` fields this module writes (the names and
/// nesting of Foxglove's published schema, without the primitives left empty).
fn scene_schema() -> Value {
    let xyz = |title: &str| fields(title, &["x", "y", "z"], "number");
    let pose = || {
        object(
            Some("foxglove.Pose"),
            props(vec![
                ("position", xyz("foxglove.Vector3")),
                (
                    "orientation",
                    fields("foxglove.Quaternion", &["x", "y", "z", "w"], "number"),
                ),
            ]),
        )
    };
    let color = || fields("foxglove.Color", &["r", "g", "b", "a"], "number");
    let time = || fields("time", &["sec", "nsec"], "integer");
    let solid = |title: &str| {
        array(object(
            Some(title),
            props(vec![
                ("pose", pose()),
                ("size", xyz("foxglove.Vector3")),
                ("color", color()),
            ]),
        ))
    };
    let line = object(
        Some("foxglove.LinePrimitive"),
        props(vec![
            ("type", typed("integer")),
            ("pose", pose()),
            ("thickness", typed("number")),
            ("scale_invariant", typed("boolean")),
            ("points", array(xyz("foxglove.Point3"))),
            ("color", color()),
            ("colors", array(color())),
            ("indices", array(typed("integer"))),
        ]),
    );
    let kv = fields("foxglove.KeyValuePair", &["key", "value"], "string");
    let entity = object(
        Some("foxglove.SceneEntity"),
        props(vec![
            ("timestamp", time()),
            ("frame_id", typed("string")),
            ("id", typed("string")),
            ("lifetime", fields("duration", &["sec", "nsec"], "integer")),
            ("frame_locked", typed("boolean")),
            ("metadata", array(kv)),
            ("cubes", solid("foxglove.CubePrimitive")),
            ("spheres", solid("foxglove.SpherePrimitive")),
            ("lines", array(line)),
        ]),
    );
    object(
        Some("foxglove.SceneUpdate"),
        props(vec![("entities", array(entity))]),
    )
}

/// JSON Schema of the `/state` messages of `tr`: its coordinate, body and point names.
fn state_schema(tr: &Trajectory) -> Value {
    let mut coords: Vec<String> = Vec::new();
    for c in tr.coords.iter().flatten() {
        if !coords.contains(c) {
            coords.push(c.clone());
        }
    }
    let keyed = || {
        object(
            None,
            coords
                .iter()
                .map(|c| (c.clone(), typed("number")))
                .collect(),
        )
    };
    let points = object(
        None,
        tr.bodies
            .iter()
            .map(|b| {
                let pts = b
                    .points
                    .iter()
                    .map(|p| (p.clone(), fields("point", &["x", "y"], "number")))
                    .collect();
                (b.name.clone(), object(None, pts))
            })
            .collect(),
    );
    object(
        Some("gaitfind.State"),
        props(vec![
            ("t", typed("number")),
            ("time", typed("number")),
            ("phase", typed("integer")),
            ("mirrored", typed("boolean")),
            ("q", keyed()),
            ("qd", keyed()),
            ("energy", typed("number")),
            ("points", points),
        ]),
    )
}

/// Writes `tr` to `path`; returns the number of frames written (messages per channel).
///
/// # Errors
/// Creating or writing the file (exit code [`IO_ERROR`], the message names the file).
pub fn write_mcap(path: &Path, tr: &Trajectory, info: &McapInfo<'_>) -> Result<usize> {
    let mut n = 0;
    crate::io::write_atomic_via(path, |p| {
        n = write_to(p, tr, info)?;
        Ok(())
    })
    .map(|()| n)
    .with_context(|| format!("writing {}", path.display()))
    .map_err(|e| coded(IO_ERROR, e))
}

fn write_to(path: &Path, tr: &Trajectory, info: &McapInfo<'_>) -> Result<usize> {
    let file = File::create(path).context("creating the file")?;
    let mut w = WriteOptions::new().create(BufWriter::new(file))?;
    let json_schema = |v: Value| serde_json::to_vec(&v).expect("invariant: a JSON value");
    let scene_id = w.add_schema(
        "foxglove.SceneUpdate",
        "jsonschema",
        &json_schema(scene_schema()),
    )?;
    let state_id = w.add_schema(
        "gaitfind.State",
        "jsonschema",
        &json_schema(state_schema(tr)),
    )?;
    let none = BTreeMap::new();
    let scene_ch = w.add_channel(scene_id, "/scene", "json", &none)?;
    let state_ch = w.add_channel(state_id, "/state", "json", &none)?;

    let look = Look::new(tr);
    let t0 = tr.frames.first().map_or(0.0, |f| f.t);
    let mut last: Option<u64> = None;
    let mut written = 0u32;
    for (i, f) in tr.frames.iter().enumerate() {
        let ns = ((f.t - t0) * 1e9).round().max(0.0) as u64;
        // Equal times (a final state that is also a sample) would give two pictures at one
        // instant; keep the first.
        if last.is_some_and(|l| ns <= l) {
            continue;
        }
        last = Some(ns);
        let header = |channel_id| MessageHeader {
            channel_id,
            sequence: written,
            log_time: ns,
            publish_time: ns,
        };
        let s = serde_json::to_vec(&scene(tr, &look, i, time(ns)))?;
        w.write_to_known_channel(&header(scene_ch), &s)?;
        let st = serde_json::to_vec(&state(tr, f, ns as f64 * 1e-9))?;
        w.write_to_known_channel(&header(state_ch), &st)?;
        written += 1;
    }

    let mut meta = BTreeMap::new();
    meta.insert("version".into(), env!("CARGO_PKG_VERSION").to_string());
    meta.insert("model".into(), tr.model.clone());
    meta.insert("kind".into(), info.kind.to_string());
    meta.insert("search".into(), info.search.unwrap_or("").to_string());
    meta.insert("unknowns".into(), as_json(&info.unknowns));
    meta.insert("solution".into(), as_json(&info.x));
    meta.insert("parameters_set".into(), as_json(&info.parameters_set));
    meta.insert("frames".into(), written.to_string());
    meta.insert("t_first".into(), t0.to_string());
    meta.insert("hanging".into(), tr.hanging.to_string());
    meta.insert("axes".into(), "planar x -> 3D x, planar y -> 3D z".into());
    w.write_metadata(&Metadata {
        name: "gaitfind".into(),
        metadata: meta,
    })?;
    let mut attach = |name: &str, media_type: &str, data: &[u8]| {
        w.attach(&Attachment {
            log_time: 0,
            create_time: 0,
            name: name.into(),
            media_type: media_type.into(),
            data: data.into(),
        })
    };
    attach("model.toml", "application/toml", info.model_text.as_bytes())?;
    if let Some(s) = &info.solution_json {
        attach("solution.json", "application/json", s.as_bytes())?;
    }
    w.finish()?;
    w.into_inner().into_inner().map_err(|e| e.into_error())?;
    Ok(written as usize)
}

/// A metadata value: MCAP stores them as strings.
fn as_json<T: Serialize + ?Sized>(v: &T) -> String {
    serde_json::to_string(v).expect("invariant: names and numbers serialise")
}

#[cfg(test)]
mod tests {
    use gaitfind_search::trajectory::{BodyInfo, BodyPose};

    use super::*;

    /// One massive body with origin, com and one more point, hanging from a ceiling at y = 0.
    fn pendulum() -> Trajectory {
        let frame = |t: f64, x: f64| Frame {
            t,
            phase: 0,
            mirrored: false,
            q: vec![x],
            qd: vec![0.0],
            energy: -1.0,
            bodies: vec![Some(BodyPose {
                points: vec![[0.0, 0.0], [x / 2.0, -0.5], [x, -1.0]],
                velocities: vec![[0.0; 2]; 3],
            })],
        };
        Trajectory {
            model: "pendulum".into(),
            bodies: vec![BodyInfo {
                name: "rod".into(),
                points: vec!["origin".into(), "com".into(), "tip".into()],
                mass: 1.0,
            }],
            coords: vec![vec!["rod".into()]],
            frames: vec![frame(-0.5, 0.1), frame(0.0, 0.2)],
            supports: vec![[0.0, 0.0]],
            phase_roots: vec![Some([0.0, 0.0])],
            surface_y: Some(0.0),
            hanging: true,
            mirror_x: None,
            trace: Some((0, 2)),
        }
    }

    #[test]
    fn scene_entities_have_every_field_foxglove_requires() {
        let tr = pendulum();
        let v = serde_json::to_value(scene(&tr, &Look::new(&tr), 1, time(500_000_000))).unwrap();
        assert!(v["deletions"].as_array().unwrap().is_empty());
        let required = [
            "timestamp",
            "frame_id",
            "id",
            "lifetime",
            "frame_locked",
            "metadata",
            "arrows",
            "cubes",
            "spheres",
            "cylinders",
            "lines",
            "triangles",
            "texts",
            "models",
        ];
        for e in v["entities"].as_array().unwrap() {
            let keys: Vec<&str> = e.as_object().unwrap().keys().map(|k| k.as_str()).collect();
            let mut want = required.to_vec();
            want.sort_unstable();
            assert_eq!(keys, want, "entity {}", e["id"]);
            assert_eq!(e["timestamp"], json!({"sec": 0, "nsec": 500_000_000}));
        }
    }

    #[test]
    fn scene_draws_the_plane_as_x_z() {
        let tr = pendulum();
        let v = serde_json::to_value(scene(&tr, &Look::new(&tr), 1, time(0))).unwrap();
        let bodies = &v["entities"][0];
        assert_eq!(bodies["id"], "bodies");
        // com→origin and com→tip; spheres at the joint and the com.
        assert_eq!(bodies["lines"].as_array().unwrap().len(), 2);
        let com = &bodies["spheres"][1]["pose"]["position"];
        assert_eq!(*com, json!({"x": 0.1f32, "y": 0.0, "z": -0.5}));
        // The trace so far: the tip in both frames.
        let trace = &v["entities"][2]["lines"][0]["points"];
        assert_eq!(trace[0]["x"], json!(0.1f32));
        assert_eq!(trace[1]["z"], json!(-1.0));
    }

    #[test]
    fn state_names_coordinates_and_points() {
        let tr = pendulum();
        let v = state(&tr, &tr.frames[0], 0.0);
        assert_eq!(v["t"], json!(-0.5));
        assert_eq!(v["q"]["rod"], json!(0.1));
        assert_eq!(v["points"]["rod"]["tip"], json!({"x": 0.1, "y": -1.0}));
        let schema = state_schema(&tr);
        assert!(
            schema["properties"]["points"]["properties"]["rod"]["properties"]["tip"].is_object()
        );
    }
}
