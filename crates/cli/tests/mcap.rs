//! `--mcap` files read back by an independent reader: the Python `mcap` package runs
//! `tests/read_mcap.py`, which checks channels, schemas, message counts, metadata,
//! attachments and one decoded message of each channel. `.ci/run` installs the package; a
//! machine without python3 or the package fails these tests with a message saying so.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde::de::DeserializeOwned;
use serde::Deserialize;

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

/// Runs the reader on `file`; `extra` are its further arguments.
fn read_back(file: &Path, kind: &str, energy: f64, tol: f64, extra: &[&str]) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_mcap.py");
    let model = models().join("two_link.toml");
    let out = Command::new("python3")
        .arg(&script)
        .arg(file)
        .args(["--kind", kind])
        .args([
            "--energy",
            &energy.to_string(),
            "--energy-tol",
            &tol.to_string(),
        ])
        .arg("--model-file")
        .arg(&model)
        .args(extra)
        .output()
        .unwrap_or_else(|e| {
            panic!("python3 is needed to read the MCAP back ({e}); .ci/run installs `mcap`")
        });
    assert!(
        out.status.success(),
        "{} {}: {}",
        script.display(),
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("ok:"));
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
    let n = frames.to_string();
    read_back(
        &f,
        "gait_cycle",
        energy,
        1e-8,
        &["--frames", &n, "--search", "k1", "--trace"],
    );

    let f = dir.join("steps.mcap");
    let path = f.to_str().unwrap();
    let args = [
        "--search", "k1", "--start", GAIT_A, "--steps", "3", "--mcap", path,
    ];
    let s: Summary = two_link("simulate", &args);
    let n = s
        .frames
        .expect("the summary counts the MCAP frames")
        .to_string();
    read_back(
        &f,
        "steps",
        energy,
        1e-12,
        &["--frames", &n, "--search", "k1"],
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn plain_simulate_reads_back() {
    let dir = scratch("plain");
    let f = dir.join("plain.mcap");
    let path = f.to_str().unwrap();
    let args = [
        "--start", "1,-2", "--t-end", "0.5", "--dt", "0.01", "--mcap", path,
    ];
    let s: Summary = two_link("simulate", &args);
    let n = s.frames.unwrap();
    assert_eq!(n, 51, "samples at 0, 0.01, …, 0.5 s");
    let e = s.energy_start.unwrap();
    read_back(&f, "simulate", e, 1e-12, &["--frames", &n.to_string()]);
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
    let extra = ["--search", "k1", "--trace", "--solution"];
    read_back(&f, "gait_cycle", s.energy_start.unwrap(), 1e-8, &extra);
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
