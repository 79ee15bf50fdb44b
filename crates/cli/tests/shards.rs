//! Scans split into shards and merged, and scans killed and resumed: the results must be
//! those of one uninterrupted, unsharded `search -o`, byte for byte (timings aside).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn models() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

/// `gaitfind` with the Slurm array variables cleared (a test run inside a Slurm job must
/// not be sharded by them).
fn command(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gaitfind"));
    c.args(args);
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_MIN",
    ] {
        c.env_remove(v);
    }
    c
}

fn run(args: &[&str]) -> Output {
    command(args).output().expect("runs")
}

fn ok(args: &[&str]) -> Output {
    let out = run(args);
    assert!(
        out.status.code().is_some_and(|c| c <= 1),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gaitfind-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `text` without its timings: the `"wall_seconds": …` lines and the `"timings"` object
/// (whose counts differ too: a merge counts only the half-maps it evaluated itself).
fn untimed(text: &str) -> String {
    let mut in_timings = false;
    text.lines()
        .filter(|l| {
            let t = l.trim_start();
            if t.starts_with("\"timings\"") {
                in_timings = true;
            }
            let keep = !in_timings && !t.starts_with("\"wall_seconds\"");
            if in_timings && t.starts_with('}') {
                in_timings = false;
            }
            keep
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// A result file with its timings taken out ([`untimed`]).
fn normalised(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    untimed(&text)
}

/// The result files of `a` and `b` (scan.csv, zeros_r*.csv, solutions.json) agree byte for
/// byte, timings aside; returns how many files were compared.
fn same_results(a: &Path, b: &Path) -> usize {
    let names = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n == "scan.csv" || n == "solutions.json" || n.starts_with("zeros_r"))
            .collect();
        v.sort();
        v
    };
    let (na, nb) = (names(a), names(b));
    assert_eq!(
        na,
        nb,
        "the result files of {} and {}",
        a.display(),
        b.display()
    );
    assert!(na.contains(&"scan.csv".to_string()) && na.contains(&"solutions.json".to_string()));
    for n in &na {
        assert!(
            normalised(&a.join(n)) == normalised(&b.join(n)),
            "{n} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
    na.len()
}

/// Runs the search `args` unsharded into `dir/whole` and as `n` shards merged into
/// `dir/merged`; asserts the results are the same files, and the stdout too.
fn sharded_equals_whole(dir: &Path, args: &[&str], n: usize) {
    let whole = dir.join("whole");
    let mut a = args.to_vec();
    a.extend(["-q", "--format", "json", "-o", s(&whole)]);
    let w = ok(&a);
    let mut shards = Vec::new();
    for i in 1..=n {
        let d = dir.join(format!("shard{i}"));
        let shard = format!("{i}/{n}");
        let mut a = args.to_vec();
        a.extend(["-q", "--shard", &shard, "-o", s(&d)]);
        ok(&a);
        shards.push(d);
    }
    let merged = dir.join("merged");
    // The shards in another order than their indices.
    shards.rotate_left(1);
    let mut a = vec!["merge"];
    a.extend(shards.iter().map(|d| s(d)));
    a.extend(["-q", "--format", "json", "-o", s(&merged)]);
    let m = ok(&a);
    let err = String::from_utf8_lossy(&m.stderr);
    assert!(err.contains("across shard boundaries"), "{err}");
    assert_eq!(w.status.code(), m.status.code());
    let strip = |o: &Output| untimed(&String::from_utf8_lossy(&o.stdout));
    assert_eq!(strip(&w), strip(&m), "stdout of search and of merge");
    same_results(&whole, &merged);
}

/// The Newton starts the shards solved themselves (cells within one shard), from their
/// manifests: with the merge's cells across boundaries, both kinds must occur.
fn counts(dir: &Path, n: usize) -> usize {
    (1..=n)
        .map(|i| {
            let m: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(dir.join(format!("shard{i}/manifest.json"))).unwrap(),
            )
            .unwrap();
            m["counts"]["newton_starts"].as_u64().unwrap() as usize
        })
        .sum()
}

#[test]
fn two_link_k1_in_three_shards_is_the_whole_scan() {
    let dir = scratch("shards-two-link");
    let m = models().join("two_link.toml");
    let args = ["search", s(&m), "--search", "k1", "--grid", "61,30"];
    sharded_equals_whole(&dir, &args, 3);
    assert!(counts(&dir, 3) > 0, "some cells lie within one shard");
    // The scan is 2-D: the zero sets are compared too.
    assert!(dir.join("merged/zeros_r1.csv").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn five_link_in_three_shards_is_the_whole_scan() {
    // 8 x 3 x 3 x 2 x 2 points: a cell reaches 55 points down the index, a shard holds 96,
    // so cells lie both within shards and across their boundaries.
    let dir = scratch("shards-five-link");
    let m = models().join("five_link.toml");
    let args = ["search", s(&m), "--grid", "8,3,3,2,2"];
    sharded_equals_whole(&dir, &args, 3);
    assert!(counts(&dir, 3) > 0, "some cells lie within one shard");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("merged/solutions.json")).unwrap())
            .unwrap();
    assert!(
        !doc["solutions"].as_array().unwrap().is_empty(),
        "the grid finds gaits"
    );
    // Solves end at gaits of earlier rounds, in the whole run as in the merge, which
    // reads the shards' own solves of such cells as joined.
    assert!(doc["newton_joined"].as_u64().unwrap() > 0, "{doc}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `merge args` fails with exit code 2 and a message holding every one of `says`.
fn merge_refuses(args: &[&str], says: &[&str]) {
    let mut a = vec!["merge"];
    a.extend_from_slice(args);
    let out = run(&a);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{a:?}: {err}");
    for w in says {
        assert!(err.contains(w), "{a:?}: no `{w}` in: {err}");
    }
}

#[test]
fn merge_refuses_missing_repeated_and_inconsistent_shards() {
    let dir = scratch("shards-refused");
    let model = models().join("two_link.toml");
    let shard = |i: usize, model: &Path, extra: &[&str], name: &str| {
        let d = dir.join(name);
        let sh = format!("{i}/3");
        let mut a = vec![
            "search",
            s(model),
            "--search",
            "k1",
            "--grid",
            "31,12",
            "-q",
        ];
        a.extend_from_slice(extra);
        a.extend(["--shard", &sh, "-o", s(&d)]);
        ok(&a);
        d
    };
    let d: Vec<PathBuf> = (1..=3)
        .map(|i| shard(i, &model, &[], &format!("s{i}")))
        .collect();
    let out = dir.join("out");
    let o = s(&out);
    merge_refuses(&[s(&d[0]), s(&d[2]), "-o", o], &["shard 2/3 missing"]);
    merge_refuses(
        &[s(&d[0]), s(&d[1]), s(&d[1]), s(&d[2]), "-o", o],
        &["shard 2/3 is given twice", s(&d[1])],
    );
    // Shard 2 at another integrator tolerance.
    let tol = shard(2, &model, &["--tol", "1e-9"], "s2_tol");
    merge_refuses(
        &[s(&d[0]), s(&tol), s(&d[2]), "-o", o],
        &[s(&tol), "tolerances", "1e-9"],
    );
    // Shard 3 of a model file with other bytes (a comment more): another hash.
    let edited = dir.join("two_link_edited.toml");
    let text = std::fs::read_to_string(&model).unwrap() + "\n# edited\n";
    std::fs::write(&edited, text).unwrap();
    let other = shard(3, &edited, &[], "s3_edited");
    merge_refuses(
        &[s(&d[0]), s(&d[1]), s(&other), "-o", o],
        &[s(&other), "model_sha256"],
    );
    // A shard of another split.
    let d4 = dir.join("of4");
    ok(&[
        "search",
        s(&model),
        "--search",
        "k1",
        "--grid",
        "31,12",
        "-q",
        "--shard",
        "1/4",
        "-o",
        s(&d4),
    ]);
    merge_refuses(&[s(&d[0]), s(&d4), "-o", o], &[s(&d4), "shard 1/4"]);
    // The merge writes nothing into a shard's directory.
    merge_refuses(
        &[s(&d[0]), s(&d[1]), s(&d[2]), "-o", s(&d[1])],
        &["must not be one of the shards"],
    );
    // And the three right ones merge.
    ok(&["merge", s(&d[0]), s(&d[1]), s(&d[2]), "-q", "-o", o]);
    assert!(out.join("solutions.json").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_shards_and_a_foreign_resume_are_clear_errors() {
    let dir = scratch("shards-args");
    let m = models().join("two_link.toml");
    let mm = s(&m);
    let d = dir.join("d");
    let o = s(&d);
    let fails = |args: &[&str], says: &str| {
        let out = run(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: no `{says}` in: {err}");
    };
    fails(
        &["search", mm, "--shard", "0/3", "-o", o],
        "between 1 and 3",
    );
    fails(
        &["search", mm, "--shard", "4/3", "-o", o],
        "between 1 and 3",
    );
    fails(&["search", mm, "--shard", "1/0", "-o", o], "at least 1");
    fails(&["search", mm, "--shard", "x", "-o", o], "expected I/N");
    fails(&["search", mm, "--shard", "1/2"], "needs -o DIR");
    fails(
        &["search", mm, "--resume"],
        "--resume continues a grid scan",
    );
    // The Slurm variables select a shard, and say so.
    let out = command(&[
        "search", mm, "--search", "k1", "--grid", "21,10", "-q", "-o", o,
    ])
    .env("SLURM_ARRAY_TASK_ID", "3")
    .env("SLURM_ARRAY_TASK_MIN", "2")
    .env("SLURM_ARRAY_TASK_COUNT", "2")
    .output()
    .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("shard 2/2 selected by the environment"),
        "{err}"
    );
    let manifest = std::fs::read_to_string(d.join("manifest.json")).unwrap();
    assert!(
        manifest.contains("\"index\": 2") && manifest.contains("\"count\": 2"),
        "{manifest}"
    );
    // Resuming it as another run is refused, naming what differs.
    fails(
        &[
            "search", mm, "--search", "k1", "--grid", "21,11", "--shard", "2/2", "-o", o,
            "--resume",
        ],
        "its grid is",
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Whole chunks and torn bytes of a `points.chunks`.
fn chunks_on_disk(path: &Path) -> (usize, bool) {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let whole = text.lines().filter(|l| l.starts_with("end ")).count();
    let torn = !text.is_empty()
        && !text
            .trim_end_matches('\n')
            .lines()
            .last()
            .unwrap_or("")
            .starts_with("end ");
    (whole, torn || !text.ends_with('\n') && !text.is_empty())
}

#[test]
fn a_scan_killed_at_several_moments_resumes_to_the_same_files() {
    let dir = scratch("shards-kill");
    let m = models().join("two_link.toml");
    let base = [
        "search",
        s(&m),
        "--search",
        "k1",
        "--grid",
        "121,60",
        "-q",
        "--chunk-seconds",
        "0.05",
    ];
    let reference = dir.join("reference");
    let mut a = base.to_vec();
    a.extend(["-o", s(&reference)]);
    ok(&a);
    let full = std::fs::metadata(reference.join("points.chunks"))
        .unwrap()
        .len();
    let (total_chunks, _) = chunks_on_disk(&reference.join("points.chunks"));
    let killed = dir.join("killed");
    let points = killed.join("points.chunks");
    // Kill when the chunk file has reached these fractions of its full size (so that the
    // kills land mid-scan whatever the machine's speed), plus a short fixed delay that
    // varies where within a chunk the kill falls.
    let mut landed = Vec::new();
    for (k, (fraction, delay_ms)) in [(0.15, 0u64), (0.45, 7), (0.75, 23)]
        .into_iter()
        .enumerate()
    {
        let mut a = base.to_vec();
        a.extend(["-o", s(&killed)]);
        if k > 0 {
            a.push("--resume");
        }
        let mut child = command(&a)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        let target = (full as f64 * fraction) as u64;
        while std::fs::metadata(&points).map_or(0, |m| m.len()) < target
            && t0.elapsed() < Duration::from_secs(30)
            && child.try_wait().unwrap().is_none()
        {
            std::thread::sleep(Duration::from_millis(2));
        }
        std::thread::sleep(Duration::from_millis(delay_ms));
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        landed.push(chunks_on_disk(&points));
        if k == 1 {
            // A torn write as a crash mid-append leaves it: half of a chunk's text.
            let text = std::fs::read_to_string(&points).unwrap();
            let last = text.trim_end().rfind("\nchunk ").map_or(0, |i| i + 1);
            let torn = &text[last..last + (text.len() - last) / 2];
            let mut f = std::fs::OpenOptions::new()
                .append(true)
                .open(&points)
                .unwrap();
            std::io::Write::write_all(&mut f, torn.as_bytes()).unwrap();
            assert!(chunks_on_disk(&points).1, "the tail is torn");
        }
    }
    eprintln!("{total_chunks} chunks in the uninterrupted scan; kills landed after (whole chunks, torn tail): {landed:?}");
    assert!(
        landed.iter().any(|(c, _)| *c > 0 && *c < total_chunks),
        "no kill landed mid-scan: {landed:?} of {total_chunks} chunks"
    );
    let mut a = base.to_vec();
    a.extend(["-o", s(&killed), "--resume"]);
    ok(&a);
    same_results(&reference, &killed);
    // And the points on disk are the uninterrupted run's, point for point.
    let pts = |d: &Path| {
        std::fs::read_to_string(d.join("points.chunks"))
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with("chunk ") && !l.starts_with("end "))
            .map(String::from)
            .collect::<Vec<_>>()
    };
    assert!(
        pts(&reference) == pts(&killed),
        "points.chunks records differ"
    );
    std::fs::remove_dir_all(&dir).ok();
}
