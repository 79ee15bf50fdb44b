//! The `gaitfind` binary: output contracts, exit codes and error messages.

use std::path::PathBuf;
use std::process::{Command, Output};

use serde::Deserialize;

fn models() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

fn gaitfind(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gaitfind"))
        .args(args)
        .output()
        .expect("runs")
}

#[derive(Deserialize)]
struct Solution {
    x: Vec<f64>,
    residual_norm: f64,
    converged: bool,
    digits: f64,
    half_period: f64,
    energy: f64,
}

#[derive(Deserialize)]
struct SearchDoc {
    schema_version: u32,
    model: String,
    unknowns: Vec<String>,
    conditions: Vec<String>,
    solutions: Vec<Solution>,
    failures: usize,
}

/// `gaitfind search models/two_link.toml --start 1.6,11.7 --format json` plus `extra`: the
/// parsed document and stderr.
fn two_link_search_from_start(extra: &[&str]) -> (SearchDoc, String) {
    let m = models().join("two_link.toml");
    let mut args = vec![
        "search",
        m.to_str().unwrap(),
        "--start",
        "1.6,11.7",
        "--format",
        "json",
    ];
    args.extend_from_slice(extra);
    let out = gaitfind(&args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    let doc = serde_json::from_slice(&out.stdout).expect("one JSON document on stdout");
    (doc, stderr)
}

#[test]
fn search_json_contract_with_start() {
    let (doc, stderr) = two_link_search_from_start(&[]);
    assert_eq!(doc.schema_version, 1);
    assert_eq!(doc.model, "two_link");
    assert_eq!(doc.unknowns, ["w1", "w2"]);
    assert_eq!(doc.conditions, ["dth_swing", "y_swing_hand"]);
    assert_eq!(doc.failures, 0);
    let s = &doc.solutions[0];
    assert!(s.converged && s.residual_norm < 1e-12 && s.digits > 9.0);
    assert!(
        (s.x[0] - 1.5505189108054311).abs() < 1e-9 && (s.x[1] - 11.73304389640534).abs() < 1e-9
    );
    assert!(s.half_period > 0.43 && s.energy > 0.0);
    assert!(
        stderr.contains("2 unknowns") && stderr.contains("isolated solutions"),
        "{stderr}"
    );
}

#[test]
fn search_with_radau5_finds_gait_a() {
    let (doc, _) = two_link_search_from_start(&["--method", "radau5"]);
    let s = &doc.solutions[0];
    assert!(s.converged && s.residual_norm < 1e-9, "{:?}", s.x);
    assert!(
        (s.x[0] - 1.5505189108054311).abs() < 1e-7 && (s.x[1] - 11.73304389640534).abs() < 1e-7,
        "{:?}",
        s.x
    );
    let m = models().join("two_link.toml");
    let bad = gaitfind(&["search", m.to_str().unwrap(), "--method", "rk4"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("radau5"));
}

#[test]
fn search_writes_scan_and_zero_sets() {
    let dir = std::env::temp_dir().join(format!("gaitfind-cli-{}", std::process::id()));
    let m = models().join("two_link.toml");
    let out = gaitfind(&[
        "search",
        m.to_str().unwrap(),
        "--search",
        "k5",
        "--grid",
        "40,20",
        "-o",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(
        out.status.code().is_some_and(|c| c == 0 || c == 1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let scan = std::fs::read_to_string(dir.join("scan.csv")).unwrap();
    assert_eq!(scan.lines().count(), 1 + 40 * 20);
    assert!(scan.starts_with("index,phase,energy_ratio,w1,w2,r0,r1,t,failure"));
    let zeros = std::fs::read_to_string(dir.join("zeros_r0.csv")).unwrap();
    assert!(zeros.starts_with("phase,energy_ratio,r0,r1") && zeros.lines().count() > 5);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn simulate_gait_a_summary() {
    let m = models().join("two_link.toml");
    let out = gaitfind(&[
        "simulate",
        m.to_str().unwrap(),
        "--search",
        "k1",
        "--start",
        "1.5505189108054311,11.73304389640534",
        "--tol",
        "1e-12",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["stop"], "event");
    assert!(v["qd"][1].as_f64().unwrap().abs() < 1e-9);
    assert!(v["energy_drift"].as_f64().unwrap().abs() < 1e-10);
    assert!(v["stats"]["n_rhs"].as_u64().unwrap() > 100);
}

#[test]
fn simulate_event_that_never_fires_exits_3() {
    let m = models().join("double_pendulum.toml");
    let out = gaitfind(&[
        "simulate",
        m.to_str().unwrap(),
        "--until",
        "th_upper - 10",
        "--t-end",
        "1",
    ]);
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stderr).contains("never fired"));
}

#[test]
fn bad_model_file_names_line_and_key() {
    let dir = std::env::temp_dir().join(format!("gaitfind-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("bad.toml");
    let src = std::fs::read_to_string(models().join("double_pendulum.toml"))
        .unwrap()
        .replace("mass = \"m\"\ninertia", "mass = \"-m\"\ninertia");
    std::fs::write(&f, src).unwrap();
    let out = gaitfind(&["check", f.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml")
            && err.contains("line 18")
            && err.contains("body.upper.mass")
            && err.contains("negative"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn unknown_search_and_parameter_are_clear() {
    let m = models().join("two_link.toml");
    let out = gaitfind(&["search", m.to_str().unwrap(), "--search", "k9"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no [search.k9]") && err.contains("k1, k2, k3, k5"),
        "{err}"
    );
    let out = gaitfind(&["check", m.to_str().unwrap(), "--set", "nope=1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no parameter of that name"));
}

#[test]
fn missing_file_is_an_error_not_a_panic() {
    let out = gaitfind(&["check", "/nonexistent/model.toml"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("reading /nonexistent/model.toml"));
}

fn steps(model: &str, search: &str, start: &str, n: &str) -> Vec<f64> {
    let m = models().join(model);
    let out = gaitfind(&[
        "simulate",
        m.to_str().unwrap(),
        "--search",
        search,
        "--start",
        start,
        "--steps",
        n,
        "--tol",
        "1e-12",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    v["impacts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["energy_loss"].as_f64().unwrap())
        .collect()
}

#[test]
fn gait_a_ten_steps_lose_nothing_and_a_perturbed_start_does() {
    // Issue 4: energy loss per impact <= 1e-9 J for gait A over 10 handholds; with the start
    // rates perturbed by 1e-3 every impact loses energy visibly (the loss is quadratic in the
    // grab speed: 1e-8 J at the first grab, growing as the perturbation grows).
    let exact = steps(
        "two_link.toml",
        "k1",
        "1.5505189108054311,11.73304389640534",
        "10",
    );
    assert_eq!(exact.len(), 10);
    assert!(exact.iter().all(|e| e.abs() <= 1e-9), "{exact:?}");
    let perturbed = steps(
        "two_link.toml",
        "k1",
        "1.5515189108054311,11.73404389640534",
        "10",
    );
    assert!(perturbed.iter().all(|e| *e > 1e-9), "{perturbed:?}");
    let mean = perturbed.iter().sum::<f64>() / 10.0;
    assert!(mean > 1e-6, "mean loss per impact {mean:e} J");
    // Perturbed by 1e-3 relative (both rates times 1.001), every impact loses > 1e-6 J.
    let w: Vec<String> = [1.5505189108054311f64, 11.73304389640534]
        .iter()
        .map(|w| (w * 1.001).to_string())
        .collect();
    let relative = steps("two_link.toml", "k1", &w.join(","), "10");
    assert!(relative.iter().all(|e| *e > 1e-6), "{relative:?}");
}

#[test]
fn walker_steps_lose_nothing_until_the_instability_grows() {
    // The walker's gait is strongly unstable (integration errors grow ~1000x per step), so
    // only the first steps stay collisionless to 1e-9 J in double precision.
    let exact = steps(
        "walker.toml",
        "step",
        "1.3803660427724973,-31.370319355293493",
        "3",
    );
    assert!(exact.iter().all(|e| e.abs() <= 1e-9), "{exact:?}");
    let perturbed = steps(
        "walker.toml",
        "step",
        "1.3803660427724973,-31.369319355293493",
        "3",
    );
    assert!(perturbed.iter().all(|e| *e > 1e-6), "{perturbed:?}");
}

#[test]
fn continue_writes_a_branch_and_a_solution_file_that_search_accepts() {
    let dir = std::env::temp_dir().join(format!("gaitfind-cont-{}", std::process::id()));
    let m = models().join("three_link.toml");
    let (a, b) = (
        20f64.to_radians().to_string(),
        22.3f64.to_radians().to_string(),
    );
    let out = gaitfind(&[
        "continue",
        m.to_str().unwrap(),
        "--search",
        "ricochet",
        "--param",
        "theta_rel",
        "--from",
        &a,
        "--to",
        &b,
        "--start",
        "9.99154407961616,3.5008409269869265,-6.91996998252932",
        "--format",
        "json",
        "-o",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["stop"], "reached");
    let pts = v["points"].as_array().unwrap();
    assert_eq!(
        pts.last().unwrap()["p"].as_f64().unwrap(),
        b.parse::<f64>().unwrap()
    );
    let csv = std::fs::read_to_string(dir.join("branch.csv")).unwrap();
    assert!(csv.starts_with("theta_rel,w1,w2,w3,residual_norm"));
    let set = format!("theta_rel={b}");
    let sol = dir.join("solutions.json");
    let out = gaitfind(&[
        "search",
        m.to_str().unwrap(),
        "--set",
        &set,
        "--from-solution",
        sol.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(doc["solutions"][0]["residual_norm"].as_f64().unwrap() < 1e-12);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn simulate_writes_a_multi_phase_trajectory() {
    let m = models().join("three_link.toml");
    let csv = std::env::temp_dir().join(format!("gaitfind-phases-{}.csv", std::process::id()));
    let out = gaitfind(&[
        "simulate",
        m.to_str().unwrap(),
        "--search",
        "ricochet",
        "--start",
        "9.99154407961616,3.5008409269869265,-6.91996998252932",
        "--dt",
        "0.01",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // SPEC §4.4: the apex (section) at 0.2067624 s, after release and flight.
    let t_end = v["event_time"].as_f64().unwrap();
    assert!((t_end - 0.2067624).abs() < 1e-6, "{t_end}");
    assert!(v["energy_drift"].as_f64().unwrap().abs() < 1e-8);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..3], ["t", "phase", "th_support"]);
    assert!(header.contains(&"x_base") && header.contains(&"dy_base"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), v["rows"].as_u64().unwrap() as usize);
    let phases: Vec<&str> = rows.iter().map(|r| r[1]).collect();
    assert_eq!(phases.first(), Some(&"0"));
    assert_eq!(phases.last(), Some(&"1"));
    // The floating root's position is empty while the hand holds on, filled in flight.
    let xb = header.iter().position(|h| *h == "x_base").unwrap();
    assert!(rows.iter().all(|r| (r[1] == "0") == r[xb].is_empty()));
    let last_t: f64 = rows.last().unwrap()[0].parse().unwrap();
    assert_eq!(last_t, t_end);
    std::fs::remove_file(&csv).ok();
}

/// `gaitfind search models/<file> --start <start>` plus `extra`: exit code, stdout, stderr.
fn search_from(file: &str, start: &str, extra: &[&str]) -> (Option<i32>, String, String) {
    let m = models().join(file);
    let mut args = vec!["search", m.to_str().unwrap(), "--start", start, "--quiet"];
    args.extend_from_slice(extra);
    let out = gaitfind(&args);
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn search_tightens_the_tolerance_until_the_digits_agree() {
    let start = "10.10,10.10,1.82,1.82,-8.63";
    let (code, json, stderr) = search_from("five_link.toml", start, &["--format", "json"]);
    assert_eq!(code, Some(0), "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["digits_target"], 9.0);
    let s = &v["solutions"][0];
    let (digits, tol) = (s["digits"].as_f64().unwrap(), &s["solve_tolerance"]);
    assert!(digits >= 9.0, "{digits}");
    assert!(tol.as_f64().unwrap() < 1e-10, "{tol}");
    assert_eq!(s["trivial"], false);
    assert!(
        stderr.contains("solution 0: fewer than 9 digits at tol 1e-10; re-solved at tol 1.0e-11"),
        "{stderr}"
    );
    // --digits 0: the single re-solve, the search's tolerance.
    let (_, json, _) = search_from(
        "five_link.toml",
        start,
        &["--format", "json", "--digits", "0"],
    );
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["solutions"][0]["solve_tolerance"], 1e-10);
    assert!(v["solutions"][0]["digits"].as_f64().unwrap() < 9.0);
    // The table's tol column.
    let (_, table, _) = search_from("five_link.toml", start, &[]);
    let mut lines = table.lines();
    assert!(lines.next().unwrap().contains("  digits  tol  T/2 (s)"));
    assert!(lines.next().unwrap().contains("  1.0e-11  "), "{table}");
}

#[test]
fn search_rejects_a_digit_target_out_of_range() {
    for bad in ["17", "-1", "nan"] {
        let (code, _, stderr) = search_from("two_link.toml", "1.6,11.7", &["--digits", bad]);
        assert_eq!(code, Some(2), "--digits {bad}: {stderr}");
        assert!(
            stderr.contains("--digits must be between 0 and 16"),
            "--digits {bad}: {stderr}"
        );
    }
}

#[test]
fn search_labels_the_walker_at_rest_trivial() {
    // A grid seed of the default scan from which Newton reaches the walker standing at rest.
    let seed = "0.5025641025641026,-10.365168539325843";
    let (code, json, stderr) = search_from("walker.toml", seed, &["--format", "json"]);
    assert_eq!(code, Some(0), "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["solutions"][0]["trivial"], true);
    assert!(
        stderr.contains("solution 0 is trivial: the model stays at rest"),
        "{stderr}"
    );
    let (_, table, _) = search_from("walker.toml", seed, &[]);
    assert!(
        table.contains("trivial: the model stays at rest (every rate below 1e-6)"),
        "{table}"
    );
}
