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
    // Energy loss per impact <= 1e-9 J for gait A over 10 handholds; with the start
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
    // docs/physics.md §4.4: the apex (section) at 0.2067624 s, after release and flight.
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

/// A fresh scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gaitfind-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Runs `gaitfind args`, asserts exit code `code` and that stderr contains every one of
/// `says`; returns stderr.
fn fails(args: &[&str], code: i32, says: &[&str]) -> String {
    let out = gaitfind(args);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(code), "{args:?}: {err}");
    for s in says {
        assert!(err.contains(s), "{args:?}: no `{s}` in: {err}");
    }
    err
}

/// Gait A of `models/two_link.toml`, search k1, as a `solutions.json` naming `model_file`.
fn gait_a_solutions(model_file: &str) -> String {
    format!(
        r#"{{"schema_version": 1, "model": "two_link", "model_file": {model_file:?}, "search": "k1",
"parameters_set": [], "solutions": [{{"x": [1.5505189108054311, 11.73304389640534]}}]}}"#
    )
}

#[test]
fn unreadable_model_exits_2_naming_the_file_and_the_cause() {
    let dir = scratch("unreadable");
    let not_utf8 = dir.join("latin1.toml");
    std::fs::write(&not_utf8, b"name = \"caf\xe9\"\n").unwrap();
    let missing = dir.join("missing.toml");
    let missing = missing.to_str().unwrap();
    for (p, cause) in [
        (missing, "No such file"),
        (dir.to_str().unwrap(), "directory"),
        (not_utf8.to_str().unwrap(), "UTF-8"),
    ] {
        for cmd in ["check", "search", "simulate"] {
            fails(&[cmd, p], 2, &[p, cause]);
        }
    }
    // render with a missing model, named by the result or by --model
    let result = dir.join("solutions.json");
    let r = result.to_str().unwrap();
    std::fs::write(&result, gait_a_solutions(missing)).unwrap();
    fails(&["render", r], 2, &[missing, "No such file"]);
    let m = models().join("two_link.toml");
    std::fs::write(&result, gait_a_solutions(m.to_str().unwrap())).unwrap();
    fails(
        &["render", r, "--model", missing],
        2,
        &[missing, "No such file"],
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn unreadable_result_or_solution_file_exits_2() {
    let dir = scratch("unreadable-json");
    let missing = dir.join("nothing.json");
    let missing = missing.to_str().unwrap();
    let m = models().join("two_link.toml");
    let m = m.to_str().unwrap();
    let continue_from = [
        "continue",
        m,
        "--param",
        "l_arm",
        "--from",
        "0.61",
        "--to",
        "0.62",
        "--from-solution",
        missing,
    ];
    for args in [
        &["search", m, "--from-solution", missing][..],
        &continue_from,
        &["render", missing],
    ] {
        fails(args, 2, &[missing, "No such file"]);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn continue_that_turns_back_at_a_fold_exits_0_with_left_range() {
    // The point mass's spacing has a maximum over the release angle: continuing in D_target
    // goes round the fold and back out of the range on the `from` side.
    let m = models().join("point_mass.toml");
    let out = gaitfind(&[
        "continue",
        m.to_str().unwrap(),
        "--search",
        "release_angle",
        "--param",
        "D_target",
        "--from",
        "1.0899884794986687",
        "--to",
        "1.3",
        "--start",
        "0.5235987755982988",
        "--format",
        "json",
        "--quiet",
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        v["stop"].as_str().unwrap().starts_with("left_range"),
        "{}",
        v["stop"]
    );
    assert_eq!(v["folds"].as_array().unwrap().len(), 1);
}

#[test]
fn simulate_bad_dt_names_dt_alone() {
    let m = models().join("double_pendulum.toml");
    let m = m.to_str().unwrap();
    for dt in ["0", "-1", "NaN", "inf"] {
        let opt = format!("--dt={dt}");
        let err = fails(&["simulate", m, &opt], 2, &["--dt"]);
        assert!(!err.contains("--tol") && !err.contains("--t-end"), "{err}");
    }
    let err = fails(&["simulate", m, "--t-end", "0"], 2, &["--t-end"]);
    assert!(!err.contains("--dt"), "{err}");
}

#[test]
fn simulate_angles_with_search_is_an_error() {
    let m = models().join("two_link.toml");
    let args = [
        "simulate",
        m.to_str().unwrap(),
        "--search",
        "k1",
        "--start",
        "1.5505189108054311,11.73304389640534",
        "--angles",
        "0.1,0",
    ];
    fails(&args, 2, &["--angles", "--search"]);
}

#[test]
fn tiny_half_period_is_printed_in_scientific_notation() {
    // A section 3 ns after the start: the table must not print it as 0.000000.
    let dir = scratch("tiny-time");
    let f = dir.join("tiny.toml");
    std::fs::write(
        &f,
        r#"name = "tiny"
[root]
body = "arm"
kind = "pinned"
[[body]]
name = "arm"
mass = 1
inertia = 0
com = 1
[search.s]
unknowns = [{ name = "w", range = [0, 2] }]
start.rates = { arm = "w" }
section = { event = "t - 0.000000003", direction = "rising", occurrence = 1, t_max = 1 }
conditions = ["dth_arm - 1"]
"#,
    )
    .unwrap();
    let out = gaitfind(&["search", f.to_str().unwrap(), "--start", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = String::from_utf8_lossy(&out.stdout);
    let row = table.lines().nth(1).expect("one solution row");
    assert!(
        row.contains("3.000e-9") && !row.contains("0.000000"),
        "{table}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn render_finds_a_relative_model_next_to_the_result() {
    // The result names `two_link.toml` relative to its own directory (not to the current one).
    let dir = scratch("render-relative");
    std::fs::copy(models().join("two_link.toml"), dir.join("two_link.toml")).unwrap();
    let result = dir.join("solutions.json");
    std::fs::write(&result, gait_a_solutions("two_link.toml")).unwrap();
    let out = gaitfind(&["render", result.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(dir.join("gait_0_filmstrip.svg").exists());
    // Found in neither place: both are named.
    std::fs::remove_file(dir.join("two_link.toml")).unwrap();
    let beside = dir.join("two_link.toml");
    fails(
        &["render", result.to_str().unwrap()],
        2,
        &["current directory", beside.to_str().unwrap(), "--model"],
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn set_accepts_an_expression_like_the_file() {
    let m = models().join("rigid_body_arm.toml");
    let m = m.to_str().unwrap();
    let out = gaitfind(&[
        "check",
        m,
        "--set",
        "theta_rel=50*pi/180",
        "--set",
        "w_arm_ric = 2*w_arm_start",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    let theta = 50.0 * std::f64::consts::PI / 180.0;
    assert!(text.contains(&format!("  theta_rel = {theta}\n")), "{text}");
    assert!(text.contains("  w_arm_ric = 18\n"), "{text}");
    // A later --set of the same name wins.
    let out = gaitfind(&["check", m, "--set", "w_arm_ric=1", "--set", "w_arm_ric=2"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("  w_arm_ric = 2\n"), "{text}");
    for (set, what) in [
        ("theta_rel=50*pi/", "cannot parse"),
        ("theta_rel=50*nope", "unknown name `nope`"),
        ("theta_rel=", "cannot parse"),
        ("theta_rel=1/0", "finite"),
    ] {
        fails(&["check", m, "--set", set], 2, &["--set", set, what]);
    }
}

/// Unknowns of the first solution of a `search --format json` document.
fn first_x(doc: &serde_json::Value) -> Vec<f64> {
    doc["solutions"][0]["x"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

#[test]
fn from_solution_applies_the_files_parameters_set() {
    // Three-link ricochet at 20.5 deg: a solutions.json that records theta_rel.
    let dir = scratch("from-solution-sets");
    let m = models().join("three_link.toml");
    let m = m.to_str().unwrap();
    let theta = 20.5f64.to_radians();
    let set = format!("theta_rel={theta}");
    let search = |extra: &[&str]| {
        let mut args = vec!["search", m, "--search", "ricochet", "--format", "json"];
        args.extend_from_slice(extra);
        let out = gaitfind(&args);
        let err = stderr(&out);
        assert!(out.status.success(), "{err}");
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        (v, err)
    };
    let (first, _) = search(&[
        "--set",
        &set,
        "--start",
        "9.99,3.50,-6.92",
        "-o",
        dir.to_str().unwrap(),
    ]);
    let sol = dir.join("solutions.json");
    let sol = sol.to_str().unwrap();
    // without --set: the file's theta_rel applies, with a note
    let (v, err) = search(&["--from-solution", sol]);
    assert!(err.contains("theta_rel") && err.contains(sol), "{err}");
    assert_eq!(v["parameters_set"][0][0], "theta_rel");
    assert_eq!(v["parameters_set"][0][1].as_f64(), Some(theta));
    for (a, b) in first_x(&v).iter().zip(first_x(&first)) {
        assert!((a - b).abs() < 1e-9, "the same gait again: {a} {b}");
    }
    // a --set of the same name wins, and the note says so
    let (v, err) = search(&["--from-solution", sol, "--set", "theta_rel=0.35"]);
    assert_eq!(v["parameters_set"][0][1].as_f64(), Some(0.35), "{err}");
    assert!(err.contains("theta_rel") && err.contains("--set"), "{err}");
    // continue from the file: its other parameters apply, --param starts at --from
    let out = gaitfind(&[
        "continue",
        m,
        "--search",
        "ricochet",
        "--param",
        "l_torso",
        "--from",
        "0.27",
        "--to",
        "0.271",
        "--from-solution",
        sol,
        "--format",
        "json",
        "--quiet",
    ]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["parameters_set"][0][0], "theta_rel", "{err}");
    assert_eq!(v["parameters_set"][0][1].as_f64(), Some(theta));
    assert!(v["points"][0]["residual_norm"].as_f64().unwrap() < 1e-10);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn range_override_finds_the_50_degree_ricochet() {
    // Released at 50 deg with the arm nearly at rest (0.1 rad/s), the body starts at
    // +17.46 rad/s: outside the file's range [-20, 5] for w_body. (On a coarser grid Newton
    // from a cell near w_body = 5 can wander out to it; on this one it does not.)
    let m = models().join("rigid_body_arm.toml");
    let m = m.to_str().unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec![
            "search",
            m,
            "--search",
            "ricochet",
            "--set",
            "theta_rel=50*pi/180",
            "--set",
            "w_arm_ric=0.1",
            "--grid",
            "41",
            "--format",
            "json",
            "--quiet",
        ];
        args.extend_from_slice(extra);
        let out = gaitfind(&args);
        assert!(
            out.status.code().is_some_and(|c| c <= 1),
            "{}",
            stderr(&out)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        v["solutions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["x"][0].as_f64().unwrap())
            .collect::<Vec<f64>>()
    };
    let near = |xs: &[f64]| xs.iter().any(|w| (w - 17.4553).abs() < 1e-3);
    let without = run(&[]);
    assert!(!near(&without), "the file's range excludes it: {without:?}");
    let found = run(&["--range", "w_body=-20,20"]);
    assert!(near(&found), "{found:?}");
}

#[test]
fn range_errors_name_the_option_and_the_cause() {
    let m = models().join("rigid_body_arm.toml");
    let m = m.to_str().unwrap();
    for (range, what) in [
        ("w_arm=0,1", "known: w_body"),
        ("w_body=5,5", "lo < hi"),
        ("w_body=5,-5", "lo < hi"),
        ("w_body=0,inf", "finite"),
        ("w_body=NaN,1", "finite"),
        ("w_body=1", "NAME=LO,HI"),
        ("w_body", "NAME=LO,HI"),
    ] {
        let args = ["search", m, "--search", "ricochet", "--range", range];
        fails(&args, 2, &["--range", range, what]);
    }
    // A phase_energy grid does not scan the unknowns.
    let t = models().join("two_link.toml");
    let args = ["search", t.to_str().unwrap(), "--range", "w1=0,1"];
    fails(&args, 2, &["--range", "phase_energy"]);
    // No scan, nothing to range over.
    let args = [
        "search",
        m,
        "--search",
        "ricochet",
        "--start",
        "-9",
        "--range",
        "w_body=0,1",
    ];
    fails(&args, 2, &["--range", "--start"]);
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
    // With DOPRI5 this gait has fewer than 9 digits at the search's tolerance, 1e-10; the
    // default there, DOP853, reaches 9 at once.
    let start = "10.10,10.10,1.82,1.82,-8.63";
    let dopri5 = ["--method", "dopri5"];
    let (code, json, stderr) = search_from(
        "five_link.toml",
        start,
        &["--format", "json", "--method", "dopri5"],
    );
    assert_eq!(code, Some(0), "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["digits_target"], 9.0);
    assert_eq!(v["method"], "dopri5");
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
        &["--format", "json", "--digits", "0", dopri5[0], dopri5[1]],
    );
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["solutions"][0]["solve_tolerance"], 1e-10);
    assert!(v["solutions"][0]["digits"].as_f64().unwrap() < 9.0);
    // The table's tol column.
    let (_, table, _) = search_from("five_link.toml", start, &dopri5);
    let mut lines = table.lines();
    assert!(lines.next().unwrap().contains("  digits  tol  T/2 (s)"));
    assert!(lines.next().unwrap().contains("  1.0e-11  "), "{table}");
    // Without --method: DOP853 at 1e-10, 9 digits without tightening.
    let (_, json, _) = search_from("five_link.toml", start, &["--format", "json"]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["method"], "dop853");
    let s = &v["solutions"][0];
    assert_eq!(s["solve_tolerance"], 1e-10);
    assert!(s["digits"].as_f64().unwrap() >= 9.0, "{s}");
}

#[test]
fn search_rejects_a_digit_target_out_of_range_and_a_max_step_that_is_not_positive() {
    let cases = [
        (
            "--digits",
            ["17", "-1", "nan"],
            "--digits must be between 0 and 16",
        ),
        (
            "--max-step",
            ["0", "-1", "nan"],
            "--max-step must be positive (inf for no limit)",
        ),
    ];
    for (flag, bads, says) in cases {
        for bad in bads {
            let (code, _, stderr) = search_from("two_link.toml", "1.6,11.7", &[flag, bad]);
            assert_eq!(code, Some(2), "{flag} {bad}: {stderr}");
            assert!(stderr.contains(says), "{flag} {bad}: {stderr}");
        }
    }
}

#[test]
fn timings_say_how_many_lanes_ran_and_whether_on_avx2() {
    // A three-link search (phases) from a start: four lanes on AVX2 code where the processor
    // has AVX2 (the run-time copy, or a build for AVX2), pairs on baseline code without it
    // or with GAITFIND_NO_AVX2=1 in the default build; one lane with RADAU5. The results are
    // the same bits whichever ran.
    let m = models().join("three_link.toml");
    let run = |no_avx2: bool, extra: &[&str]| {
        let mut args = vec![
            "search",
            m.to_str().unwrap(),
            "--start",
            "1.9196927,-14.759262,-10.714402",
            "--quiet",
            "--format",
            "json",
        ];
        args.extend_from_slice(extra);
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_gaitfind"));
        cmd.args(&args);
        if no_avx2 {
            cmd.env("GAITFIND_NO_AVX2", "1");
        } else {
            cmd.env_remove("GAITFIND_NO_AVX2");
        }
        let out = cmd.output().expect("runs");
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let mut v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let t = v["timings"].take();
        v["wall_seconds"].take();
        (
            t["lanes"].as_u64().unwrap(),
            t["avx2"].as_bool().unwrap(),
            v,
        )
    };
    #[cfg(target_arch = "x86_64")]
    let cpu = std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    let cpu = false;
    let build = cfg!(target_feature = "avx2");
    let (lanes, avx2, on) = run(false, &[]);
    assert_eq!((lanes, avx2), if cpu { (4, true) } else { (2, build) });
    let (lanes, avx2, off) = run(true, &[]);
    assert_eq!((lanes, avx2), if build { (4, true) } else { (2, false) });
    assert_eq!(on, off, "the same output but for the timings");
    let (lanes, avx2, _) = run(false, &["--method", "radau5"]);
    assert_eq!((lanes, avx2), (1, build));
}

#[test]
fn max_step_limits_newton_s_steps_and_inf_lifts_the_limit() {
    // A three-link start on a discontinuity of the map: its Newton steps point far outside
    // the ranges, so the limit changes the solve (the maps it takes); 2 is the default.
    let maps = |extra: &[&str]| {
        let mut args = vec!["--format", "json"];
        args.extend_from_slice(extra);
        // No solution converges: exit code 1, with the report on stdout.
        let (code, json, stderr) = search_from("three_link.toml", "0.075,7.1,-14.5", &args);
        assert_eq!(code, Some(1), "{extra:?}: {stderr}");
        let v: serde_json::Value = serde_json::from_str(&json).unwrap();
        v["timings"]["newton_maps"].as_u64().unwrap()
    };
    let default = maps(&[]);
    assert_eq!(maps(&["--max-step", "2"]), default);
    assert_ne!(maps(&["--max-step", "inf"]), default);
    assert_ne!(maps(&["--max-step", "0.5"]), default);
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

/// `gaitfind check` on `models/<model>` with the first `from` replaced by `to`: the exit
/// code and stderr.
fn check_edited(model: &str, from: &str, to: &str) -> (Option<i32>, String) {
    let src = std::fs::read_to_string(models().join(model)).unwrap();
    assert!(src.contains(from), "{model} has no `{from}`");
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("gaitfind-edit-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("edited.toml");
    std::fs::write(&f, src.replacen(from, to, 1)).unwrap();
    let out = gaitfind(&["check", f.to_str().unwrap()]);
    std::fs::remove_dir_all(&dir).ok();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Asserts that `check` refuses the edit with exit code 2 and a message holding every
/// one of `want` (file, line, key, cause).
fn assert_check_refuses(model: &str, from: &str, to: &str, want: &[&str]) {
    let (code, err) = check_edited(model, from, to);
    assert_eq!(code, Some(2), "{to}: {err}");
    assert!(err.contains("edited.toml"), "{err}");
    for w in want {
        assert!(err.contains(w), "`{to}`: expected `{w}` in: {err}");
    }
    assert!(!err.contains("line 0"), "{err}");
}

#[test]
fn check_validates_search_ranges_mirrors_and_grids_like_search() {
    let w1 = r#"{ name = "w1", range = [-15, 15], mirror = -1 }"#;
    for (to, key, why) in [
        (
            r#"{ name = "w1", range = [nan, 1], mirror = -1 }"#,
            "search.k1.unknowns[0].range",
            "finite",
        ),
        (
            r#"{ name = "w1", range = [1, 1], mirror = -1 }"#,
            "search.k1.unknowns[0].range",
            "lo < hi",
        ),
        (
            r#"{ name = "w1", range = [-15, 15], mirror = 2 }"#,
            "search.k1.unknowns[0].mirror",
            "1 or -1",
        ),
        (
            r#"{ name = "w1", range = [-15, 15], mirror = -1, period = -1 }"#,
            "search.k1.unknowns[0].period",
            "positive",
        ),
    ] {
        assert_check_refuses("two_link.toml", w1, to, &["line 79", key, why]);
    }
    let grid = "points = [181, 100]";
    assert_check_refuses(
        "two_link.toml",
        grid,
        "points = [0, 20]",
        &["line 85", "search.k1.grid.points", "at least 2 points"],
    );
    assert_check_refuses(
        "two_link.toml",
        grid,
        "points = [1, 2, 3]",
        &[
            "line 85",
            "search.k1.grid.points",
            "3 point counts for 2 axes",
        ],
    );
    assert_check_refuses(
        "two_link.toml",
        grid,
        "points = [181, 100], energy = [2, 1]",
        &["line 85", "search.k1.grid.energy", "lo < hi"],
    );
}

#[test]
fn search_grid_errors_name_the_key_not_a_struct() {
    let m = models().join("two_link.toml");
    let out = gaitfind(&["search", m.to_str().unwrap(), "--grid", "1,5"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("two_link.toml") && err.contains("--grid") && err.contains("at least 2"),
        "{err}"
    );
    assert!(!err.contains("Axis {"), "{err}");
}

#[test]
fn check_refuses_names_with_two_meanings() {
    // A parameter named like a state quantity would replace it in events and conditions.
    assert_check_refuses(
        "two_link.toml",
        "[parameters]",
        "[parameters]\nth_support = 0.5",
        &[
            "search.k1",
            "`th_support`",
            "parameter",
            "angle of body `support`",
        ],
    );
    assert_check_refuses(
        "two_link.toml",
        "[parameters]",
        "[parameters]\nt = 0.5",
        &["search.k1", "`t`", "parameter", "time"],
    );
    // An unknown named like a point coordinate.
    assert_check_refuses(
        "two_link.toml",
        r#"{ name = "w2", range = [-15, 15], mirror = -1 }"#,
        r#"{ name = "y_swing_hand", range = [-15, 15], mirror = -1 }"#,
        &[
            "search.k1",
            "`y_swing_hand`",
            "unknown",
            "point `hand` of body `swing`",
        ],
    );
    // exmex reads `e` as Euler's number, never as a variable.
    assert_check_refuses(
        "two_link.toml",
        r#"{ name = "w2", range = [-15, 15], mirror = -1 }"#,
        r#"{ name = "e", range = [-15, 15], mirror = -1 }"#,
        &["search.k1", "`e`", "constant"],
    );
}

#[test]
fn phase_errors_give_the_phase_line_and_key() {
    assert_check_refuses(
        "three_link.toml",
        r#"root = { body = "support", point = "hand", kind = "floating" }"#,
        r#"root = { body = "suport", point = "hand", kind = "floating" }"#,
        &[
            "line 102",
            "search.ricochet.phases[1].root.body",
            "`suport`",
        ],
    );
    assert_check_refuses(
        "three_link.toml",
        r#"root = { body = "support", point = "hand", kind = "floating" }"#,
        r#"root = { body = "support", point = "hnd", kind = "floating" }"#,
        &["line 102", "search.ricochet.phases[1].root.point", "`hnd`"],
    );
}

#[test]
fn search_settings_that_are_numbers_say_so() {
    assert_check_refuses(
        "two_link.toml",
        "t_max = 5 }",
        r#"t_max = "2+3" }"#,
        &["line 83", "plain numbers", "t_max"],
    );
}

#[test]
fn search_expressions_take_scientific_notation_and_refuse_huge_ones() {
    let (code, err) = check_edited(
        "two_link.toml",
        r#"conditions = ["dth_swing", "y_swing_hand"]"#,
        r#"conditions = ["dth_swing + 0e-3", "y_swing_hand - 2.5E-12*w1"]"#,
    );
    assert_eq!(code, Some(0), "{err}");
    let huge = format!(
        r#"conditions = ["dth_swing", "y_swing_hand{}"]"#,
        "+w1".repeat(50_000)
    );
    let t = std::time::Instant::now();
    assert_check_refuses(
        "two_link.toml",
        r#"conditions = ["dth_swing", "y_swing_hand"]"#,
        &huge,
        &[
            "line 84",
            "search.k1.conditions[1]",
            "longer than the limit",
        ],
    );
    let long = format!(
        r#"conditions = ["dth_swing", "y_swing_hand{}"]"#,
        "/w1".repeat(60)
    );
    assert_check_refuses(
        "two_link.toml",
        r#"conditions = ["dth_swing", "y_swing_hand"]"#,
        &long,
        &["line 84", "search.k1.conditions[1]", "60 operators"],
    );
    assert!(t.elapsed().as_secs() < 10, "{:?}", t.elapsed());
}

#[test]
fn check_notes_negative_force_coefficients() {
    let m = models().join("one_to_two_link.toml");
    let m = m.to_str().unwrap();
    // damper coefficient damper_on*(1 - eps_d)/eps_d: -0.5 at eps_d = 2, 0 by default
    let out = gaitfind(&["check", m, "--set", "damper_on=1", "--set", "eps_d=2"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(
        err.contains("damper") && err.contains("-0.5") && err.contains("feeds energy in"),
        "no note on the negative damper in: {err}"
    );
    let out = gaitfind(&["check", m, "--set", "damper_on=1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(
        !err.contains("note: damper"),
        "a note on a damper that is not negative: {err}"
    );
}

#[test]
fn check_refuses_starts_from_that_cannot_give_starts() {
    for (from, to, want) in [
        (
            "\"rest_apart_1\", \"rest_apart_2\", \"rest_folded_1\"",
            "\"rest_nowhere\", \"rest_apart_2\", \"rest_folded_1\"",
            &["search.k2.starts_from", "rest_nowhere"][..],
        ),
        (
            "\"rest_folded_2\"], reverse_time",
            "\"k2\"], reverse_time",
            &["search.k2.starts_from", "`k2` is this search itself"][..],
        ),
        (
            // k2's start (k1's, written first, is the same text).
            "start.rates = { support = \"w1\", swing = \"w2\" }\nsection = { event = \"dth_support\", direction = \"either\", occurrence = 2",
            "start.rates = { support = \"w1\", swing = \"1 * w2\" }\nsection = { event = \"dth_support\", direction = \"either\", occurrence = 2",
            &["search.k2.starts_from", "`w2`", "cannot be read"][..],
        ),
    ] {
        assert_check_refuses("two_link.toml", from, to, want);
    }
}

/// `search models/MODEL ARGS… --format json` plus `extra`: the parsed document and stderr.
fn search_value(model: &str, args: &[&str], extra: &[&str]) -> (serde_json::Value, String) {
    let m = models().join(model);
    let mut all = vec!["search", m.to_str().unwrap()];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--format", "json"]);
    all.extend_from_slice(extra);
    let out = gaitfind(&all);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    (serde_json::from_slice(&out.stdout).expect("JSON"), err)
}

/// `search models/two_link.toml --search k2 --grid 31,20 --format json --digits 0` plus
/// `extra`.
fn k2_coarse(extra: &[&str]) -> (serde_json::Value, String) {
    let args = ["--search", "k2", "--grid", "31,20", "--digits", "0"];
    search_value("two_link.toml", &args, extra)
}

#[test]
fn starts_from_the_rest_searches_add_the_gaits_a_coarse_scan_misses() {
    let (with, err) = k2_coarse(&[]);
    let (without, err_without) = k2_coarse(&["--no-starts-from"]);
    assert!(err.contains("starts_from:"), "{err}");
    assert!(!err_without.contains("starts_from:"), "{err_without}");
    assert!(without["starts_from"].is_null(), "{without}");
    let sf = &with["starts_from"];
    let sources = sf["sources"].as_array().expect("sources");
    let names: Vec<&str> = sources
        .iter()
        .map(|s| s["search"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "rest_apart_1",
            "rest_apart_2",
            "rest_folded_1",
            "rest_folded_2"
        ]
    );
    assert!(sources.iter().all(|s| s["grid_points"] == 3201), "{sf}");
    let count = |d: &serde_json::Value, k: &str| d[k].as_array().map_or(0, |a| a.len());
    let only = sf["solutions_found_only_here"].as_u64().unwrap() as usize;
    let starts = sf["newton_starts"].as_u64().unwrap();
    assert!(only > 0 && starts > 0, "{sf}");
    // The scan's solves are the same with or without the extra starts, which come last.
    assert_eq!(
        count(&with, "solutions"),
        count(&without, "solutions") + only
    );
    assert_eq!(
        with["newton_starts"].as_u64().unwrap(),
        without["newton_starts"].as_u64().unwrap() + starts
    );
}

/// `search models/five_link.toml --grid 4 --format json --digits 0` plus `extra`.
fn five_link_coarse(extra: &[&str]) -> serde_json::Value {
    search_value("five_link.toml", &["--grid", "4", "--digits", "0"], extra).0
}

#[test]
fn starts_that_reach_a_solution_found_before_end_there_and_find_the_same_gaits() {
    let joined = five_link_coarse(&[]);
    let own = five_link_coarse(&["--no-join"]);
    let n = |d: &serde_json::Value, k: &str| d[k].as_u64().unwrap();
    assert_eq!(n(&own, "newton_joined"), 0, "{own}");
    assert!(n(&joined, "newton_joined") > 0, "{joined}");
    assert_eq!(n(&joined, "newton_starts"), n(&own, "newton_starts"));
    let jacobians = |d: &serde_json::Value| d["timings"]["newton_jacobians"].as_u64().unwrap();
    assert!(jacobians(&joined) < jacobians(&own), "{joined} {own}");
    // The same gaits, to well within the de-duplication tolerance (1e-7).
    let xs = |d: &serde_json::Value| -> Vec<Vec<f64>> {
        let mut v: Vec<Vec<f64>> = d["solutions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| {
                s["x"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect()
            })
            .collect();
        v.sort_by(|a, b| a[0].total_cmp(&b[0]));
        v
    };
    let (a, b) = (xs(&joined), xs(&own));
    assert_eq!(a.len(), b.len());
    assert!(a.len() >= 2, "{joined}");
    for (u, v) in a.iter().zip(&b) {
        for (p, q) in u.iter().zip(v) {
            assert!((p - q).abs() <= 1e-9 * p.abs().max(1.0), "{u:?} {v:?}");
        }
    }
}

#[test]
fn failed_points_are_counted_by_kind() {
    // On a coarse three-link grid some swings have too little energy to reach the release
    // angle (they fail at once) and others never reach the section before t_max.
    let (v, err) = search_value("three_link.toml", &["--grid", "9", "--digits", "0"], &[]);
    let kinds = v["failure_kinds"].as_object().expect("failure_kinds");
    let total: u64 = kinds.values().map(|n| n.as_u64().unwrap()).sum();
    assert_eq!(total, v["failures"].as_u64().unwrap());
    for kind in ["exit_unreachable", "no_section"] {
        let n = kinds[kind].as_u64().unwrap_or(0);
        assert!(n > 0, "{kinds:?}");
        assert!(err.contains(&format!("{n} {kind}")), "{err}");
    }
}
