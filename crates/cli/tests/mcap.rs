//! `--mcap` files read back and checked: channels, schemas, message counts, metadata,
//! attachments, one decoded message of each channel and the first frame's energy.
//!
//! Every run checks them with the Rust `mcap` reader ([`check_mcap`]). With
//! `GAITFIND_PYTHON_MCAP=1` (`.ci/run` sets it and installs the package) the same files are
//! also read by an independent reader, the Python `mcap` package running
//! `tests/read_mcap.py`, which makes the same checks; then a missing python3 or package
//! fails the tests with a message saying so.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use mcap::{MessageStream, Summary as McapSummary};
use serde::de::DeserializeOwned;
use serde::Deserialize;
use serde_json::Value;

const GAIT_A: &str = "1.5505189108054311,11.73304389640534";

fn models() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gaitfind-mcap-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs `gaitfind COMMAND models/two_link.toml ARGS…`, which must succeed, and parses its
/// stdout.
fn two_link<T: DeserializeOwned>(command: &str, args: &[&str]) -> T {
    let m = models().join("two_link.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_gaitfind"))
        .arg(command)
        .arg(&m)
        .args(args)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "gaitfind {command} {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON document on stdout")
}

#[derive(Deserialize)]
struct Summary {
    energy_start: Option<f64>,
    frames: Option<usize>,
}

/// What a file must hold: the arguments of `tests/read_mcap.py`.
#[derive(Clone)]
struct Expect<'a> {
    /// The metadata's `kind`.
    kind: &'a str,
    /// The first frame's energy, to relative tolerance `tol`.
    energy: f64,
    tol: f64,
    /// Messages per channel; `None`: the count the metadata states.
    frames: Option<usize>,
    /// The metadata's `search` (`None`: empty).
    search: Option<&'a str>,
    /// A `solution.json` attachment.
    solution: bool,
    /// A `trace` entity in the scene.
    trace: bool,
}

/// `Err(message)` unless `cond`.
macro_rules! ensure {
    ($cond:expr, $($msg:tt)+) => {
        if !$cond {
            return Err(format!("check failed: {}", format!($($msg)+)));
        }
    };
}

fn json(bytes: &[u8], what: &str) -> Result<Value, String> {
    serde_json::from_slice(bytes).map_err(|e| format!("{what}: not JSON: {e}"))
}

/// Reads `file` with the Rust `mcap` crate and makes `tests/read_mcap.py`'s checks against
/// `e` and the model file `model`; `Ok` holds the reader's one-line summary.
fn check_mcap(file: &Path, model: &Path, e: &Expect<'_>) -> Result<String, String> {
    let bytes = std::fs::read(file).map_err(|err| format!("{}: {err}", file.display()))?;
    let summary = McapSummary::read(&bytes)
        .map_err(|err| format!("summary: {err}"))?
        .ok_or("check failed: the file has a summary section")?;
    ensure!(
        !summary.chunk_indexes.is_empty(),
        "chunk indexes (seekable)"
    );

    let metas = summary
        .metadata_indexes
        .iter()
        .map(|i| mcap::read::metadata(&bytes, i))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|err| format!("metadata: {err}"))?;
    let names: Vec<&str> = metas.iter().map(|m| m.name.as_str()).collect();
    ensure!(
        names == ["gaitfind"],
        "one metadata record `gaitfind`: {names:?}"
    );
    let meta = &metas[0].metadata;
    let field = |k: &str| meta.get(k).map_or("", String::as_str);
    let frames = match e.frames {
        Some(n) => n,
        None => field("frames")
            .parse()
            .map_err(|err| format!("metadata frames {:?}: {err}", field("frames")))?,
    };
    ensure!(frames > 1, "{frames} frames");

    let expected: BTreeMap<&str, (&str, &str, &str)> = [
        ("/scene", ("foxglove.SceneUpdate", "jsonschema", "json")),
        ("/state", ("gaitfind.State", "jsonschema", "json")),
    ]
    .into();
    let mut channels = BTreeMap::new();
    for ch in summary.channels.values() {
        let schema = ch
            .schema
            .as_ref()
            .ok_or(format!("{}: no schema", ch.topic))?;
        ensure!(
            summary.schemas.get(&schema.id) == Some(schema),
            "{}: schema {} in the summary",
            ch.topic,
            schema.id
        );
        let title = json(&schema.data, &schema.name)?["title"].clone();
        ensure!(
            title == schema.name.as_str(),
            "{}: schema title {title}",
            ch.topic
        );
        channels.insert(
            ch.topic.as_str(),
            (
                schema.name.as_str(),
                schema.encoding.as_str(),
                ch.message_encoding.as_str(),
            ),
        );
    }
    ensure!(channels == expected, "channels {channels:?}");
    let per_channel: BTreeMap<&str, usize> = [("/scene", frames), ("/state", frames)].into();
    let stats = summary.stats.as_ref().ok_or("check failed: statistics")?;
    let counts: BTreeMap<&str, usize> = stats
        .channel_message_counts
        .iter()
        .map(|(id, &n)| (summary.channels[id].topic.as_str(), n as usize))
        .collect();
    ensure!(
        counts == per_channel,
        "statistics: {counts:?}, expected {frames} per channel"
    );

    ensure!(field("kind") == e.kind, "metadata kind {}", field("kind"));
    ensure!(
        field("frames") == frames.to_string(),
        "metadata frames {}",
        field("frames")
    );
    ensure!(
        field("search") == e.search.unwrap_or(""),
        "metadata search {}",
        field("search")
    );
    ensure!(!field("version").is_empty(), "metadata version");
    let solution = json(field("solution").as_bytes(), "metadata solution")?;
    json(
        field("parameters_set").as_bytes(),
        "metadata parameters_set",
    )?;

    let attachments = summary
        .attachment_indexes
        .iter()
        .map(|i| mcap::read::attachment(&bytes, i).map(|a| (a.name.clone(), a)))
        .collect::<Result<BTreeMap<_, _>, _>>()
        .map_err(|err| format!("attachments: {err}"))?;
    let names: BTreeSet<&str> = attachments.keys().map(String::as_str).collect();
    let want: BTreeSet<&str> = if e.solution {
        ["model.toml", "solution.json"].into()
    } else {
        ["model.toml"].into()
    };
    ensure!(names == want, "attachments {names:?}");
    let m = &attachments["model.toml"];
    ensure!(m.media_type == "application/toml", "model.toml media type");
    let text = std::fs::read(model).map_err(|err| format!("{}: {err}", model.display()))?;
    ensure!(*m.data == text[..], "model.toml is the model file's text");
    if e.solution {
        let sol = json(&attachments["solution.json"].data, "solution.json")?;
        ensure!(sol["x"] == solution, "solution.json x");
    }

    // Read every message back in log-time order, not trusting the statistics.
    let mut messages = MessageStream::new(&bytes)
        .map_err(|err| format!("messages: {err}"))?
        .collect::<Result<Vec<_>, _>>()
        .map_err(|err| format!("messages: {err}"))?;
    messages.sort_by_key(|m| m.log_time);
    let mut n: BTreeMap<&str, usize> = [("/scene", 0), ("/state", 0)].into();
    let mut times = Vec::new();
    let mut first = BTreeMap::new();
    for msg in &messages {
        let topic = msg.channel.topic.as_str();
        *n.entry(topic).or_default() += 1;
        ensure!(msg.publish_time == msg.log_time, "publish time = log time");
        if topic == "/state" {
            times.push(msg.log_time);
        }
        first.entry(topic).or_insert(msg);
    }
    ensure!(n == per_channel, "messages read {n:?}");
    ensure!(times[0] == 0, "time starts at 0, not {} ns", times[0]);
    ensure!(times.windows(2).all(|w| w[1] > w[0]), "times increase");

    let state = json(&first["/state"].data, "/state")?;
    let energy = state["energy"].as_f64().ok_or("check failed: energy")?;
    let rel = (energy - e.energy).abs() / e.energy.abs();
    ensure!(rel <= e.tol, "first energy {energy} vs {}", e.energy);
    // Both through serde_json's float parser: equal digits give equal numbers.
    let t_first = json(field("t_first").as_bytes(), "metadata t_first")?;
    ensure!(
        state["t"].as_f64().is_some() && state["t"].as_f64() == t_first.as_f64(),
        "first t {} is the metadata's t_first {t_first}",
        state["t"]
    );
    ensure!(state["time"].as_f64() == Some(0.0), "first time is 0");
    let keys = |k: &str| -> BTreeSet<String> {
        state[k]
            .as_object()
            .map(|o| o.keys().cloned().collect())
            .unwrap_or_default()
    };
    ensure!(
        keys("q") == keys("qd") && !keys("q").is_empty(),
        "q and qd by name"
    );

    let scene = json(&first["/scene"].data, "/scene")?;
    let ents: BTreeMap<&str, &Value> = scene["entities"]
        .as_array()
        .ok_or("check failed: scene entities")?
        .iter()
        .map(|x| (x["id"].as_str().unwrap_or(""), x))
        .collect();
    let ids: BTreeSet<&str> = ents.keys().copied().collect();
    let want: BTreeSet<&str> = if e.trace {
        ["bodies", "surface", "trace"].into()
    } else {
        ["bodies", "surface"].into()
    };
    ensure!(ids == want, "entities {ids:?}");
    let points = state["points"]
        .as_object()
        .ok_or("check failed: state points")?;
    let segments: usize = points
        .values()
        .map(|p| p.as_object().map_or(0, |o| o.len().saturating_sub(1)))
        .sum();
    let bodies = ents["bodies"];
    let lines = bodies["lines"]
        .as_array()
        .ok_or("check failed: body lines")?;
    ensure!(
        lines.len() == segments,
        "{} line primitives for {segments} segments",
        lines.len()
    );
    ensure!(
        lines
            .iter()
            .all(|l| l["points"].as_array().map(Vec::len) == Some(2)),
        "segments have 2 points"
    );
    let stamp = &bodies["timestamp"];
    ensure!(
        *stamp == serde_json::json!({"sec": 0, "nsec": 0}),
        "entity timestamp {stamp}"
    );
    // The scene is the x-z plane: a com sphere is at (x, 0, y) of a body's /state com.
    let pos = &bodies["spheres"][1]["pose"]["position"];
    let at = |v: &Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let coms: Vec<&Value> = points.values().map(|p| &p["com"]).collect();
    ensure!(
        at(pos, "y") == 0.0
            && coms.iter().any(|c| {
                (at(pos, "x") - at(c, "x")).abs() < 1e-6 && (at(pos, "z") - at(c, "y")).abs() < 1e-6
            }),
        "com sphere {pos} is none of the state's {coms:?}"
    );
    ensure!(
        ents["surface"]["lines"].as_array().map(Vec::len) == Some(1),
        "one ceiling/ground line"
    );
    Ok(format!(
        "ok: {frames} frames, {segments} segments, energy {energy}"
    ))
}

/// Whether the Python reader runs too (`GAITFIND_PYTHON_MCAP=1`, set by `.ci/run`).
fn python_reader_wanted() -> bool {
    std::env::var("GAITFIND_PYTHON_MCAP").is_ok_and(|v| v == "1")
}

/// Checks `file` against `e` with the Rust reader and, when wanted, the Python one.
fn read_back(file: &Path, e: &Expect<'_>) {
    let model = models().join("two_link.toml");
    if let Err(msg) = check_mcap(file, &model, e) {
        panic!("{}: {msg}", file.display());
    }
    if python_reader_wanted() {
        read_back_python(file, &model, e);
    }
}

/// Runs `tests/read_mcap.py` on `file`, which must succeed.
fn read_back_python(file: &Path, model: &Path, e: &Expect<'_>) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_mcap.py");
    let mut cmd = Command::new("python3");
    cmd.arg(&script)
        .arg(file)
        .args(["--kind", e.kind])
        .args(["--energy", &e.energy.to_string()])
        .args(["--energy-tol", &e.tol.to_string()])
        .arg("--model-file")
        .arg(model);
    if let Some(n) = e.frames {
        cmd.args(["--frames", &n.to_string()]);
    }
    if let Some(s) = e.search {
        cmd.args(["--search", s]);
    }
    if e.solution {
        cmd.arg("--solution");
    }
    if e.trace {
        cmd.arg("--trace");
    }
    let out = cmd.output().unwrap_or_else(|err| {
        panic!(
            "GAITFIND_PYTHON_MCAP=1: python3 is needed to read the MCAP back ({err}); \
             .ci/run installs `mcap`"
        )
    });
    assert!(
        out.status.success(),
        "GAITFIND_PYTHON_MCAP=1: {} {}: {}",
        script.display(),
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.starts_with("ok:"), "{stdout}");
    // Shown with --nocapture: which reader read what.
    println!("python reader, {}: {}", file.display(), stdout.trim());
}

#[test]
fn simulate_gait_a_cycle_and_steps_read_back() {
    let dir = scratch("gait");
    let f = dir.join("gait_a.mcap");
    let path = f.to_str().unwrap();
    let s: Summary = two_link(
        "simulate",
        &["--search", "k1", "--start", GAIT_A, "--mcap", path],
    );
    let frames = s.frames.expect("the summary counts the MCAP frames");
    // The whole cycle at the default --dt of 1 ms: twice the 0.432 s half period.
    assert!((860..=870).contains(&frames), "{frames} frames");
    let energy = s.energy_start.unwrap();
    // The first frame is the mirrored section state: the energy agrees to the integration
    // tolerance (1e-10), not bitwise.
    let cycle = Expect {
        kind: "gait_cycle",
        energy,
        tol: 1e-8,
        frames: Some(frames),
        search: Some("k1"),
        solution: false,
        trace: true,
    };
    read_back(&f, &cycle);

    let f = dir.join("steps.mcap");
    let path = f.to_str().unwrap();
    let args = [
        "--search", "k1", "--start", GAIT_A, "--steps", "3", "--mcap", path,
    ];
    let s: Summary = two_link("simulate", &args);
    let steps = Expect {
        kind: "steps",
        tol: 1e-12,
        frames: Some(s.frames.expect("the summary counts the MCAP frames")),
        trace: false,
        ..cycle
    };
    read_back(&f, &steps);
    std::fs::remove_dir_all(&dir).ok();
}

/// What plain `simulate` writes: `frames` samples starting at `energy`.
fn plain(energy: f64, frames: usize) -> Expect<'static> {
    Expect {
        kind: "simulate",
        energy,
        tol: 1e-12,
        frames: Some(frames),
        search: None,
        solution: false,
        trace: false,
    }
}

/// Plain `simulate --dt 0.01 --t-end T --mcap` into scratch directory `name`: the
/// directory, the file and the summary.
fn simulate_plain(name: &str, t_end: &str) -> (PathBuf, PathBuf, Summary) {
    let dir = scratch(name);
    let f = dir.join("plain.mcap");
    let path = f.to_str().unwrap();
    let args = [
        "--start", "1,-2", "--t-end", t_end, "--dt", "0.01", "--mcap", path,
    ];
    let s: Summary = two_link("simulate", &args);
    (dir, f, s)
}

#[test]
fn plain_simulate_reads_back() {
    let (dir, f, s) = simulate_plain("plain", "0.5");
    let n = s.frames.unwrap();
    assert_eq!(n, 51, "samples at 0, 0.01, …, 0.5 s");
    read_back(&f, &plain(s.energy_start.unwrap(), n));
    std::fs::remove_dir_all(&dir).ok();
}

/// The Rust reader's checks can fail: a good file against wrong expectations, and a
/// truncated file.
#[test]
fn rust_reader_rejects_a_file_that_breaks_the_contract() {
    let (dir, f, s) = simulate_plain("reject", "0.1");
    let (e, n) = (s.energy_start.unwrap(), s.frames.unwrap());
    let model = models().join("two_link.toml");
    let good = plain(e, n);
    assert!(check_mcap(&f, &model, &good).is_ok());
    let fails = |x: &Expect<'_>, m: &Path, what: &str| {
        let err = check_mcap(&f, m, x).expect_err(what);
        assert!(err.contains(what), "{err}");
    };
    fails(
        &Expect {
            kind: "steps",
            ..good.clone()
        },
        &model,
        "metadata kind",
    );
    fails(&plain(e * 1.001, n), &model, "first energy");
    fails(&plain(e, n + 1), &model, "statistics");
    fails(
        &Expect {
            search: Some("k1"),
            ..good.clone()
        },
        &model,
        "metadata search",
    );
    fails(
        &Expect {
            solution: true,
            ..good.clone()
        },
        &model,
        "attachments",
    );
    fails(
        &Expect {
            trace: true,
            ..good.clone()
        },
        &model,
        "entities",
    );
    let other = models().join("three_link.toml");
    fails(&good, &other, "model.toml is the model file's text");
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    assert!(check_mcap(&f, &model, &good).is_err(), "a truncated file");
    std::fs::remove_dir_all(&dir).ok();
}

#[derive(Deserialize)]
struct SolutionDoc {
    solutions: Vec<SolutionX>,
}

#[derive(Deserialize)]
struct SolutionX {
    x: Vec<f64>,
}

#[test]
fn search_writes_one_mcap_per_solution() {
    let dir = scratch("search");
    let path = dir.to_str().unwrap();
    let args = ["--start", "1.6,11.7", "--format", "json", "--mcap", path];
    let doc: SolutionDoc = two_link("search", &args);
    assert_eq!(doc.solutions.len(), 1);
    // The solution's `energy` is measured from rest; the frames carry the total energy, which
    // simulate reports for the same start.
    let x: Vec<String> = doc.solutions[0].x.iter().map(|v| v.to_string()).collect();
    let s: Summary = two_link("simulate", &["--search", "k1", "--start", &x.join(",")]);
    assert!(s.frames.is_none(), "no --mcap, no frames");
    let f = dir.join("gait_0.mcap");
    let e = Expect {
        kind: "gait_cycle",
        energy: s.energy_start.unwrap(),
        tol: 1e-8,
        frames: None,
        search: Some("k1"),
        solution: true,
        trace: true,
    };
    read_back(&f, &e);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn unwritable_mcap_names_the_file_and_exits_4() {
    let m = models().join("two_link.toml");
    let f = std::env::temp_dir().join("gaitfind-no-such-dir/x.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_gaitfind"))
        .args(["simulate", m.to_str().unwrap(), "--t-end", "0.1", "--mcap"])
        .arg(&f)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(4));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("x.mcap"), "{err}");
}
