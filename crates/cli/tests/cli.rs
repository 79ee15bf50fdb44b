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
