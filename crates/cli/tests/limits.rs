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

/// One short run of every command that writes to stdout.
fn every_command() -> Vec<Vec<String>> {
    let two = model("two_link.toml");
    let three = model("three_link.toml");
    let v = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    vec![
        v(&["check", &two]),
        v(&["simulate", &two, "--search", "k1", "--start", GAIT_A]),
        v(&[
            "simulate", &two, "--search", "k1", "--start", GAIT_A, "--csv", "-",
        ]),
        v(&["search", &two, "--start", GAIT_A, "-q"]),
        v(&["search", &two, "--start", GAIT_A, "-q", "--format", "json"]),
        v(&[
            "continue",
            &three,
            "--search",
            "ricochet",
            "--param",
            "theta_rel",
            "--from",
            "0.3490658503988659",
            "--to",
            "0.35",
            "--start",
            "9.99154407961616,3.5008409269869265,-6.91996998252932",
            "-q",
        ]),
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
