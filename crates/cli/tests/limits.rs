//! The `gaitfind` binary under hostile conditions: closed and full output streams, huge
//! grids, absurd tolerances and thread counts, oversized models, unusable output paths.
//! None of them may panic (exit code 101) or lose a computed result.

use std::fs::File;
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};

fn models() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

fn model(name: &str) -> String {
    models()
        .join(name)
        .to_str()
        .expect("utf-8 path")
        .to_string()
}

fn gaitfind(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gaitfind"))
        .args(args)
        .output()
        .expect("runs")
}

/// Runs with the given stdout and stderr; returns the exit code and what was captured of the
/// streams that were not redirected.
fn run_with(args: &[&str], stdout: Option<Stdio>, stderr: Option<Stdio>) -> (i32, String, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gaitfind"));
    c.args(args);
    c.stdout(stdout.unwrap_or(Stdio::piped()));
    c.stderr(stderr.unwrap_or(Stdio::piped()));
    let out = c.output().expect("runs");
    (
        out.status.code().expect("exited, not killed"),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A pipe whose read end is already closed: every write to it fails with EPIPE.
fn closed_pipe() -> Stdio {
    let (reader, writer) = std::io::pipe().expect("pipe");
    drop(reader);
    writer.into()
}

/// `/dev/full`: every write fails with ENOSPC.
fn full() -> Stdio {
    File::options()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full")
        .into()
}

const GAIT_A: &str = "1.5505189108054311,11.73304389640534";

/// The three-link ricochet from its published gait at 20°, a short continuation in θ_rel.
const RICOCHET: [&str; 3] = [
    "0.3490658503988659",
    "0.35",
    "9.99154407961616,3.5008409269869265,-6.91996998252932",
];

/// A start that is not a solution: a continuation that got as far as the work would stop
/// there with exit 3, so a refusal (exit 2 or 4) shows that the check came first.
const NOT_A_GAIT: [&str; 3] = ["0.35", "0.36", "10,3.5,-6.9"];

/// `continue models/three_link.toml --search ricochet --param theta_rel --from FROM --to TO
/// --start START` (`[from, to, start]`), then `extra`.
fn ricochet_continue([from, to, start]: [&str; 3], extra: &[&str]) -> Vec<String> {
    let three = model("three_link.toml");
    let head = [
        "continue",
        &three,
        "--search",
        "ricochet",
        "--param",
        "theta_rel",
        "--from",
        from,
        "--to",
        to,
        "--start",
        start,
    ];
    head.iter().chain(extra).map(|s| s.to_string()).collect()
}

/// The strings of `args`.
fn strs(args: &[String]) -> Vec<&str> {
    args.iter().map(String::as_str).collect()
}

/// One short run of every command that writes to stdout.
fn every_command() -> Vec<Vec<String>> {
    let two = model("two_link.toml");
    let v = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    vec![
        v(&["check", &two]),
        v(&["simulate", &two, "--search", "k1", "--start", GAIT_A]),
        v(&[
            "simulate", &two, "--search", "k1", "--start", GAIT_A, "--csv", "-",
        ]),
        v(&["search", &two, "--start", GAIT_A, "-q"]),
        v(&["search", &two, "--start", GAIT_A, "-q", "--format", "json"]),
        ricochet_continue(RICOCHET, &["-q"]),
    ]
}

#[test]
fn closed_stdout_exits_0_for_every_command() {
    for args in every_command() {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, _, stderr) = run_with(&a, Some(closed_pipe()), None);
        assert_eq!(code, 0, "{a:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{a:?}: {stderr}");
    }
}

#[test]
fn full_stdout_exits_4_saying_so() {
    for args in every_command() {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, _, stderr) = run_with(&a, Some(full()), None);
        assert_eq!(code, 4, "{a:?}: {stderr}");
        assert!(stderr.contains("writing stdout failed"), "{a:?}: {stderr}");
    }
}

#[test]
fn failing_stderr_costs_no_result() {
    for args in every_command() {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        for err in [full(), closed_pipe()] {
            let (code, stdout, _) = run_with(&a, None, Some(err));
            assert_eq!(code, 0, "{a:?}");
            assert!(!stdout.is_empty(), "{a:?}: nothing on stdout");
        }
    }
}

/// Exit code and stderr of a run.
fn code_and_stderr(args: &[&str]) -> (i32, String) {
    let out = gaitfind(args);
    (
        out.status.code().expect("exited, not killed"),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn grid_of_2_pow_64_points_is_refused_not_a_panic() {
    let m = model("two_link.toml");
    for g in ["4294967296,4294967296", "4294967297,4294967297"] {
        let (code, stderr) = code_and_stderr(&["search", &m, "--grid", g, "-q"]);
        assert_eq!(code, 2, "--grid {g}: {stderr}");
        assert!(
            stderr.contains(&format!("--grid {g}")) && stderr.contains("64-bit"),
            "--grid {g}: {stderr}"
        );
        assert!(!stderr.contains("scanning"), "--grid {g}: {stderr}");
    }
}

#[test]
fn grid_of_1e18_points_is_refused_with_its_estimate() {
    let m = model("two_link.toml");
    let started = std::time::Instant::now();
    let (code, stderr) = code_and_stderr(&["search", &m, "--grid", "1000000000", "-q"]);
    assert_eq!(code, 2, "{stderr}");
    for part in [
        "--grid 1000000000",
        "1000000000 x 1000000000 = 1000000000000000000 points",
        "GB of scan results",
        " h on ",
        "--max-grid-points",
    ] {
        assert!(stderr.contains(part), "no `{part}` in: {stderr}");
    }
    assert!(
        started.elapsed().as_secs() < 10,
        "refused only after {:?}",
        started.elapsed()
    );
}

#[test]
fn max_grid_points_is_the_override() {
    let m = model("two_link.toml");
    let (code, stderr) =
        code_and_stderr(&["search", &m, "--grid", "5", "--max-grid-points", "24", "-q"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("25 points"), "{stderr}");
    let (code, stderr) =
        code_and_stderr(&["search", &m, "--grid", "5", "--max-grid-points", "25", "-q"]);
    assert!(code == 0 || code == 1, "{stderr}");
    assert!(stderr.contains("scanning 25 grid points"), "{stderr}");
}

#[test]
fn a_grid_in_the_model_file_is_limited_and_named() {
    let dir = std::env::temp_dir().join(format!("gaitfind-limits-grid-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = std::fs::read_to_string(models().join("two_link.toml")).unwrap();
    let src = src.replacen("points = [181, 100]", "points = [100000, 100000]", 1);
    let f = dir.join("big.toml");
    std::fs::write(&f, src).unwrap();
    let (code, stderr) = code_and_stderr(&["search", f.to_str().unwrap(), "-q"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("search.k1.grid.points") && stderr.contains("10000000000 points"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn threads_beyond_the_cap_are_refused() {
    let m = model("two_link.toml");
    let (code, stderr) = code_and_stderr(&[
        "search",
        &m,
        "--start",
        GAIT_A,
        "--threads",
        "1000000",
        "-q",
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("--threads 1000000: at most") && stderr.contains("available cores"),
        "{stderr}"
    );
}

#[test]
fn tolerances_below_double_precision_are_refused_everywhere() {
    let two = model("two_link.toml");
    let cont = ricochet_continue(NOT_A_GAIT, &["--tol", "1e-30", "-q"]);
    let runs: [&[&str]; 3] = [
        &["search", &two, "--start", GAIT_A, "--tol", "1e-30", "-q"],
        &[
            "simulate", &two, "--search", "k1", "--start", GAIT_A, "--tol", "1e-30",
        ],
        &strs(&cont),
    ];
    for args in runs {
        let (code, stderr) = code_and_stderr(args);
        assert_eq!(code, 2, "{args:?}: {stderr}");
        assert!(
            stderr.contains("--tol 1e-30 is below 2.2e-14"),
            "{args:?}: {stderr}"
        );
    }
    // The same in the search table of a model file.
    let dir = std::env::temp_dir().join(format!("gaitfind-limits-tol-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = std::fs::read_to_string(models().join("two_link.toml")).unwrap();
    let src = src.replacen(
        "grid = { kind = \"phase_energy\", points = [181, 100] }",
        "grid = { kind = \"phase_energy\", points = [181, 100] }\ntolerance = 1e-30",
        1,
    );
    let f = dir.join("tight.toml");
    std::fs::write(&f, src).unwrap();
    let (code, stderr) = code_and_stderr(&["search", f.to_str().unwrap(), "--start", GAIT_A, "-q"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("search.k1.tolerance") && stderr.contains("below 2.2e-14"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A model file of an `n`-body pendulum chain.
fn chain(n: usize) -> String {
    let mut s = String::from("name = \"chain\"\n[root]\nbody = \"b0\"\nkind = \"pinned\"\n");
    for i in 0..n {
        s += &format!("[[body]]\nname = \"b{i}\"\n");
        if i > 0 {
            s += &format!("parent = \"b{}\"\njoint = \"tip\"\n", i - 1);
        }
        s += "mass = 1\ninertia = 0.1\ncom = 0.5\npoints = { tip = 1 }\n";
    }
    s
}

#[test]
fn a_10000_body_model_is_refused_at_once_and_256_bodies_check_fast() {
    let dir = std::env::temp_dir().join(format!("gaitfind-limits-chain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let big = dir.join("chain10000.toml");
    std::fs::write(&big, chain(10_000)).unwrap();
    let started = std::time::Instant::now();
    let (code, stderr) = code_and_stderr(&["check", big.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    // Body 257 is named on line 4 (the root) + 6 (body 1) + 255 * 8 (bodies 2 to 256) + 2.
    assert!(
        stderr.contains(&format!(
            "line {}: `body`: 10000 bodies: at most 256",
            4 + 6 + 255 * 8 + 2
        )),
        "{stderr}"
    );
    assert!(
        started.elapsed().as_secs() < 5,
        "refused after {:?}",
        started.elapsed()
    );
    let ok = dir.join("chain256.toml");
    std::fs::write(&ok, chain(256)).unwrap();
    let started = std::time::Instant::now();
    let (code, stderr) = code_and_stderr(&["check", ok.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        started.elapsed().as_secs() < 5,
        "took {:?}",
        started.elapsed()
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A fresh temporary directory for one test.
fn scratch(what: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gaitfind-limits-{what}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn unusable_outputs_are_refused_before_the_work() {
    let d = scratch("outputs");
    let file = d.join("a_file");
    std::fs::write(&file, "").unwrap();
    let file = file.to_str().unwrap();
    let missing = d.join("no/such/dir/out.csv");
    let missing = missing.to_str().unwrap();
    let two = model("two_link.toml");
    let cont = |flag: &'static str| ricochet_continue(NOT_A_GAIT, &[flag, file]);
    let v = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let runs: Vec<(Vec<String>, String)> = vec![
        (
            v(&["search", &two, "--grid", "5", "-o", file]),
            format!("-o {file}"),
        ),
        (
            v(&["search", &two, "--grid", "5", "--svg", file]),
            format!("--svg {file}"),
        ),
        (
            v(&["search", &two, "--grid", "5", "--mcap", file]),
            format!("--mcap {file}"),
        ),
        (cont("-o"), format!("-o {file}")),
        (cont("--svg"), format!("--svg {file}")),
        (
            v(&[
                "simulate", &two, "--search", "k1", "--start", GAIT_A, "--csv", missing,
            ]),
            format!("--csv {missing}"),
        ),
        (
            v(&[
                "simulate", &two, "--search", "k1", "--start", GAIT_A, "--mcap", missing,
            ]),
            format!("--mcap {missing}"),
        ),
        (
            v(&[
                "simulate", &two, "--search", "k1", "--start", GAIT_A, "--svg", file,
            ]),
            format!("--svg {file}"),
        ),
    ];
    for (args, place) in runs {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, stderr) = code_and_stderr(&a);
        assert_eq!(code, 4, "{a:?}: {stderr}");
        assert!(stderr.contains(&place), "{a:?}: {stderr}");
        // Nothing was computed: no scan, no continuation, no summary.
        assert!(
            !stderr.contains("scanning") && !stderr.contains("continuing"),
            "{a:?}: {stderr}"
        );
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn results_reach_stdout_when_a_file_fails_after_the_work() {
    let d = scratch("late");
    // The directory is writable, but the result file's name is taken by a directory.
    std::fs::create_dir_all(d.join("solutions.json")).unwrap();
    std::fs::create_dir_all(d.join("branch.csv")).unwrap();
    let dir = d.to_str().unwrap();
    let out = gaitfind(&[
        "search",
        &model("two_link.toml"),
        "--start",
        GAIT_A,
        "--format",
        "json",
        "-q",
        "-o",
        dir,
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(4), "{stderr}");
    assert!(stderr.contains("solutions.json"), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("the results on stdout");
    assert_eq!(v["solutions"][0]["converged"], true);
    let cont = ricochet_continue(RICOCHET, &["--format", "json", "-q", "-o", dir]);
    let out = gaitfind(&strs(&cont));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(4), "{stderr}");
    assert!(stderr.contains("branch.csv"), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("the branch on stdout");
    assert_eq!(v["stop"], "reached");
    std::fs::remove_dir_all(&d).ok();
}
