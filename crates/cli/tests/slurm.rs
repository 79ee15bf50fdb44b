//! A sharded scan through a real batch scheduler: `scripts/slurm/local-cluster.sh` brings up
//! a one-node Slurm cluster (munged, slurmctld, slurmd) in a temporary directory,
//! `scripts/slurm/submit.sh` submits a 4-shard scan of `models/three_link.toml` as an array
//! job and `gaitfind merge` as a job that depends on it. Each array task must have scanned
//! its own quarter of the grid (shard I+1 of 4 for task I, as the shards' manifest.json
//! say, their point ranges tiling the grid), and the merged `solutions.json` and `scan.csv`
//! must be byte-identical to those of one unsharded `gaitfind search -o` run on this
//! machine, apart from the timings (`wall_seconds`, set to 0 in both before comparing).
//! A second submission whose shards all fail must get its merge job cancelled (not left
//! pending). The daemons are stopped by their PIDs when the test ends, passed or failed
//! (the [`Cluster`] guard), and `ps` must no longer list them.
//!
//! It runs with `GAITFIND_SLURM=1` (`.ci/run` sets it and installs the Debian packages
//! munge, slurmctld, slurmd and slurm-client); then a missing program is a failure that
//! says what to install. Without the variable the test prints that it was skipped.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// The scan: three_link's first search on a 15³ grid (3 375 half-maps, about 4 s of CPU;
/// it finds two gaits, one of them from a sign-change cell across a shard boundary).
const MODEL: &str = "three_link.toml";
const GRID: &str = "15";
const SHARDS: usize = 4;
/// How long the merge job may take to finish after submission.
const JOB_WAIT: Duration = Duration::from_secs(240);
/// The programs the test needs (Debian packages munge, slurmctld, slurmd, slurm-client).
const PROGRAMS: [&str; 8] = [
    "munged",
    "mungekey",
    "slurmctld",
    "slurmd",
    "sbatch",
    "squeue",
    "scontrol",
    "sinfo",
];

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn script(name: &str) -> PathBuf {
    repo().join("scripts/slurm").join(name)
}

fn wanted() -> bool {
    std::env::var("GAITFIND_SLURM").is_ok_and(|v| v == "1")
}

fn text(out: &Output) -> String {
    format!(
        "status {}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// Runs `cmd`, which must succeed; returns its stdout.
fn run(cmd: &mut Command) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    assert!(out.status.success(), "{cmd:?} failed: {}", text(&out));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn on_path(program: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {program}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Whether `ps` lists process `pid`.
fn listed(pid: u32) -> bool {
    Command::new("ps")
        .args(["-o", "pid=", "-p", &pid.to_string()])
        .output()
        .is_ok_and(|o| !String::from_utf8_lossy(&o.stdout).trim().is_empty())
}

/// The cluster of `local-cluster.sh up DIR`; dropping it runs `down DIR`.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    /// munged, slurmctld and slurmd, by name, as their pid files in DIR/run say.
    pids: BTreeMap<String, u32>,
    down: bool,
}

impl Cluster {
    fn up(dir: &Path) -> Cluster {
        let mut cluster = Cluster {
            dir: dir.to_path_buf(),
            conf: dir.join("slurm.conf"),
            pids: BTreeMap::new(),
            down: false,
        };
        // The guard exists before `up` runs: a panic from here on stops whatever it started.
        let stdout = run(Command::new(script("local-cluster.sh")).arg("up").arg(dir));
        assert_eq!(
            stdout.trim(),
            format!("export SLURM_CONF={}", cluster.conf.display()),
            "what `up` prints"
        );
        for name in ["munged", "slurmctld", "slurmd"] {
            let file = dir.join("run").join(format!("{name}.pid"));
            let pid: u32 = std::fs::read_to_string(&file)
                .unwrap_or_else(|e| panic!("{}: {e}", file.display()))
                .trim()
                .parse()
                .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            assert!(listed(pid), "{name} (pid {pid}) is not running after `up`");
            cluster.pids.insert(name.to_string(), pid);
        }
        cluster
    }

    /// A client command (sbatch, squeue, …) of this cluster.
    fn client(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    /// `down DIR` (twice: the second must be a no-op that succeeds); then `ps` must list
    /// none of the daemons.
    fn down(&mut self) -> Result<(), String> {
        self.down = true;
        for _ in 0..2 {
            let out = Command::new(script("local-cluster.sh"))
                .arg("down")
                .arg(&self.dir)
                .output()
                .map_err(|e| format!("cannot run local-cluster.sh down: {e}"))?;
            if !out.status.success() {
                return Err(format!("local-cluster.sh down failed: {}", text(&out)));
            }
        }
        let left: Vec<String> = self
            .pids
            .iter()
            .filter(|(_, &pid)| listed(pid))
            .map(|(name, pid)| format!("{name} (pid {pid})"))
            .collect();
        if left.is_empty() {
            Ok(())
        } else {
            Err(format!("still running after `down`: {}", left.join(", ")))
        }
    }

    /// The tails of the daemons' logs, for a failure message.
    fn logs(&self) -> String {
        let mut s = String::new();
        for name in ["slurmctld", "slurmd", "munged"] {
            let file = self.dir.join("log").join(format!("{name}.log"));
            let log = std::fs::read_to_string(&file).unwrap_or_default();
            let lines: Vec<&str> = log.lines().collect();
            let from = lines.len().saturating_sub(20);
            s += &format!("---- {}\n{}\n", file.display(), lines[from..].join("\n"));
        }
        s
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        if !self.down {
            if let Err(e) = self.down() {
                // Already unwinding from a failure: report this one too, without a
                // second panic.
                println!("stopping the test cluster: {e}");
            }
        }
    }
}

/// `JobState=…` of every record `scontrol show job ID` prints (one per array task).
fn job_states(cluster: &Cluster, id: &str) -> Vec<String> {
    let out = run(cluster.client("scontrol").args(["show", "job", "-o", id]));
    out.lines()
        .filter_map(|l| {
            l.split_whitespace()
                .find_map(|w| w.strip_prefix("JobState="))
                .map(str::to_string)
        })
        .collect()
}

/// Waits (at most [`JOB_WAIT`]) until job `id` has left the queue; returns its state.
fn wait_for(cluster: &Cluster, id: &str, out: &Path) -> String {
    let start = Instant::now();
    loop {
        let states = job_states(cluster, id);
        let state = states.first().cloned().unwrap_or_default();
        if !["PENDING", "RUNNING", "CONFIGURING", "COMPLETING", ""].contains(&state.as_str()) {
            return state;
        }
        if start.elapsed() > JOB_WAIT {
            panic!(
                "job {id} still {state} after {JOB_WAIT:?}\n{}\n{}",
                job_logs(out),
                cluster.logs()
            );
        }
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// Every job log under OUT/logs, for a failure message.
fn job_logs(out: &Path) -> String {
    let mut s = String::new();
    let mut files: Vec<PathBuf> = std::fs::read_dir(out.join("logs"))
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    files.sort();
    for f in files {
        s += &format!(
            "---- {}\n{}\n",
            f.display(),
            std::fs::read_to_string(&f).unwrap_or_default()
        );
    }
    s
}

/// Runs submit.sh with `args`; returns the (search, merge) job ids it prints.
fn submit(cluster: &Cluster, args: &[&str]) -> (String, String) {
    let stdout = run(cluster.client("bash").arg(script("submit.sh")).args(args));
    let id = |key: &str| {
        stdout
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .unwrap_or_else(|| panic!("no {key} in submit.sh's output: {stdout}"))
            .to_string()
    };
    (id("SEARCH_JOB="), id("MERGE_JOB="))
}

/// `text` (a JSON document) with the number after every `"wall_seconds":` replaced by 0 and
/// without its `timings`.
fn without_timings(text: &str) -> String {
    const KEY: &str = "\"wall_seconds\":";
    let mut out = String::new();
    let mut rest = text;
    while let Some(at) = rest.find(KEY) {
        let (head, tail) = rest.split_at(at + KEY.len());
        out += head;
        let spaces = tail.len() - tail.trim_start().len();
        out += &tail[..spaces];
        let value = &tail[spaces..];
        let end = value
            .find(|c: char| !(c.is_ascii_digit() || "+-.eE".contains(c)))
            .unwrap_or(value.len());
        assert!(
            end > 0,
            "wall_seconds without a number: {}",
            &value[..20.min(value.len())]
        );
        out += "0";
        rest = &value[end..];
    }
    // The `timings` object goes: a merge counts only the half-maps it evaluated itself.
    let mut doc: serde_json::Value = serde_json::from_str(&(out + rest)).expect("JSON");
    if let Some(o) = doc.as_object_mut() {
        o.remove("timings");
    }
    serde_json::to_string_pretty(&doc).expect("JSON")
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Shard directories `out/shard-0` … : task I scanned shard I+1 of [`SHARDS`] (the array
/// variables chose it), and their point ranges tile the grid.
fn check_shards(out: &Path) {
    let mut next = 0;
    for i in 0..SHARDS {
        let file = out.join(format!("shard-{i}")).join("manifest.json");
        let m: serde_json::Value = serde_json::from_str(&read(&file))
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let want = serde_json::json!({"index": i + 1, "count": SHARDS});
        assert_eq!(
            m["shard"],
            want,
            "{}: which shard task {i} scanned",
            file.display()
        );
        assert_eq!(m["status"], "complete", "{}", file.display());
        assert_eq!(
            m["range"]["first"],
            next,
            "{}: where the range starts",
            file.display()
        );
        next = m["range"]["end"].as_u64().expect("range.end");
        let points = m["grid"]["points"].as_u64().expect("grid.points");
        if i + 1 == SHARDS {
            assert_eq!(
                next,
                points,
                "{}: the last shard ends the grid",
                file.display()
            );
        }
    }
}

/// The merged result in `merged` equals the unsharded one in `local`.
fn compare(local: &Path, merged: &Path) {
    let a = read(&local.join("scan.csv"));
    let b = read(&merged.join("scan.csv"));
    assert!(
        a == b,
        "scan.csv differs between {} and {}",
        local.display(),
        merged.display()
    );
    let a = without_timings(&read(&local.join("solutions.json")));
    let b = without_timings(&read(&merged.join("solutions.json")));
    assert!(
        a == b,
        "solutions.json differs (timings aside) between {} and {}",
        local.display(),
        merged.display()
    );
    let doc: serde_json::Value = serde_json::from_str(&a).expect("solutions.json is JSON");
    let n = doc["solutions"].as_array().map_or(0, Vec::len);
    assert!(
        n > 0,
        "the scan found no solution: the comparison would prove little"
    );
}

#[test]
fn sharded_scan_through_slurm_matches_one_run() {
    if !wanted() {
        println!(
            "skipped: set GAITFIND_SLURM=1 to run it (it needs the packages munge, slurmctld, \
             slurmd, slurm-client; .ci/run installs them and sets it)"
        );
        return;
    }
    let missing: Vec<&str> = PROGRAMS.into_iter().filter(|p| !on_path(p)).collect();
    assert!(
        missing.is_empty(),
        "GAITFIND_SLURM=1 but not found: {} (apt-get install munge slurmctld slurmd \
         slurm-client; .ci/run does)",
        missing.join(", ")
    );
    let scratch = std::env::temp_dir().join(format!("gaitfind-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).unwrap();
    // Canonical, as submit.sh makes it: `model_file` in solutions.json is the path given.
    let model = repo().join("models").join(MODEL).canonicalize().unwrap();
    let bin = env!("CARGO_BIN_EXE_gaitfind");

    // The reference: one unsharded run here (the Slurm array variables, should the test
    // itself run in a Slurm job, removed).
    let local = scratch.join("local");
    let t = Instant::now();
    let mut one = Command::new(bin);
    one.arg("search")
        .arg(&model)
        .args(["--grid", GRID, "--quiet", "-o"])
        .arg(&local);
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_MIN",
    ] {
        one.env_remove(v);
    }
    run(&mut one);
    let t_local = t.elapsed();

    let t = Instant::now();
    let mut cluster = Cluster::up(&scratch.join("cluster"));
    let t_up = t.elapsed();

    let out = scratch.join("sharded");
    let t = Instant::now();
    let shards = SHARDS.to_string();
    let (search, merge) = submit(
        &cluster,
        &[
            "--model",
            model.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--shards",
            &shards,
            "--gaitfind",
            bin,
            "--time",
            "10:00",
            "--",
            "--grid",
            GRID,
            "--quiet",
        ],
    );
    let state = wait_for(&cluster, &merge, &out);
    let t_jobs = t.elapsed();
    assert_eq!(
        state,
        "COMPLETED",
        "merge job {merge}\n{}\n{}",
        job_logs(&out),
        cluster.logs()
    );
    let tasks = job_states(&cluster, &search);
    assert_eq!(
        tasks,
        vec!["COMPLETED"; SHARDS],
        "the array job {search}'s tasks"
    );
    check_shards(&out);
    compare(&local, &out.join("merged"));

    // Shards that fail (an unknown search) must cancel the merge, not leave it pending.
    let bad = scratch.join("failing");
    let (search, merge) = submit(
        &cluster,
        &[
            "--model",
            model.to_str().unwrap(),
            "--out",
            bad.to_str().unwrap(),
            "--shards",
            "2",
            "--gaitfind",
            bin,
            "--search",
            "no_such_search",
        ],
    );
    let state = wait_for(&cluster, &merge, &bad);
    assert_eq!(
        state,
        "CANCELLED",
        "merge job {merge} after failed shards\n{}",
        job_logs(&bad)
    );
    assert_eq!(
        job_states(&cluster, &search),
        vec!["FAILED"; 2],
        "array job {search}"
    );

    let t = Instant::now();
    if let Err(e) = cluster.down() {
        panic!("{e}");
    }
    let t_down = t.elapsed();
    println!(
        "slurm test: local run {t_local:.1?}, cluster up {t_up:.1?}, {SHARDS} shards + merge \
         through sbatch {t_jobs:.1?}, down {t_down:.1?}; daemons {:?} gone",
        cluster.pids
    );
    let _ = std::fs::remove_dir_all(&scratch);
}
