//! The benchmark peers' workload (the same problem run by boost::odeint, Rust ODE crates and
//! scipy; see docs/performance.md): the two-link half-map on the 200 × 200 grid
//! w1 ∈ [−8, 8], w2 ∈ [−16, 16], section at the first zero of θ̇₁, t ≤ 5 s, DOPRI5 at
//! rtol = atol = TOL, one thread (DOP853 with `--method dop853`). Prints the peers' `RESULT` line so the run can
//! be appended to their results.log and tabulated side by side; with OUT, also writes the
//! peers' per-map file (`i j event t* thd2 y_hand`).
//!
//! `cargo run --release -p gaitfind-acceptance --example peer_grid -- [--method M] 1e-10 [threads] [points per axis] [OUT]`
//!
//! `--method` (anywhere among the arguments) is the search's `method`: `dopri5` (default),
//! `dop853` or `radau5`; it names the peer `gaitfind-M-tTHREADS`. `--lanes 2` or `--lanes 4`
//! sets how many points a DOPRI5 or DOP853 scan integrates side by side (default 4); four lanes add
//! `-x4` to the name.

use std::io::Write;
use std::num::NonZeroUsize;
use std::time::Instant;

use gaitfind_acceptance::{model, search_spec};
use gaitfind_dynamics::ode::Method;
use gaitfind_search::{Axis, GridKind, GridScan, HalfMap, ModelHalfMap, Par};

const USAGE: &str =
    "usage: peer_grid [--method dopri5|dop853|radau5] [--lanes 2|4] [TOL] [THREADS] [POINTS] [OUT]";

/// The command line: method, lanes, tolerance, threads, points per axis, output file.
struct Args {
    method: String,
    lanes: Option<usize>,
    tol: f64,
    threads: usize,
    n: usize,
    out: Option<String>,
}

/// Takes the value after the flag `flag` out of `all`, if the flag is there.
fn take_flag(all: &mut Vec<String>, flag: &str) -> Result<Option<String>, String> {
    let Some(i) = all.iter().position(|a| a == flag) else {
        return Ok(None);
    };
    let v = all
        .get(i + 1)
        .cloned()
        .ok_or(format!("{flag} needs a value"))?;
    all.drain(i..i + 2);
    Ok(Some(v))
}

fn parse_args(mut all: Vec<String>) -> Result<Args, String> {
    let method = take_flag(&mut all, "--method")?.unwrap_or_else(|| "dopri5".to_string());
    let lanes = match take_flag(&mut all, "--lanes")?.as_deref() {
        None => None,
        Some("2") => Some(2),
        Some("4") => Some(4),
        Some(v) => return Err(format!("--lanes {v}: expected 2 or 4")),
    };
    if let Some(flag) = all.iter().find(|a| a.starts_with("--")) {
        return Err(format!("unknown option {flag}"));
    }
    let mut args = all.into_iter();
    let mut next = |what: &str, default: f64| -> Result<f64, String> {
        match args.next() {
            None => Ok(default),
            Some(s) => s
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && *v > 0.0)
                .ok_or(format!("{what} `{s}` is not a positive number")),
        }
    };
    let tol = next("tolerance", 1e-10)?;
    let threads = next("threads", 1.0)?;
    let n = next("points per axis", 200.0)?;
    for (what, v, min) in [("threads", threads, 1.0), ("points per axis", n, 2.0)] {
        if v.fract() != 0.0 || v < min {
            return Err(format!(
                "{what} must be a whole number of at least {min}, is {v}"
            ));
        }
    }
    Ok(Args {
        method,
        lanes,
        tol,
        threads: threads as usize,
        n: n as usize,
        out: args.next(),
    })
}

fn main() -> std::process::ExitCode {
    let all: Vec<String> = std::env::args().skip(1).collect();
    if all.iter().any(|a| a == "--help" || a == "-h") {
        println!("{USAGE}");
        return std::process::ExitCode::SUCCESS;
    }
    let args = match parse_args(all) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("peer_grid: {e}\n{USAGE}");
            return std::process::ExitCode::from(2);
        }
    };
    match run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("peer_grid: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<(), String> {
    let Args {
        method,
        lanes,
        tol,
        threads,
        n,
        out,
    } = args;
    let m = model("two_link");
    let mut spec = search_spec("two_link", "k1");
    spec.grid.kind = GridKind::Unknowns;
    spec.tolerance = Some(tol);
    spec.method = Some(match method.as_str() {
        "dopri5" => Method::Dopri5,
        "dop853" => Method::Dop853,
        "radau5" => Method::Radau5,
        other => {
            return Err(format!(
                "--method {other}: expected dopri5, dop853 or radau5"
            ))
        }
    });
    let mut map = ModelHalfMap::new(&m, "peer", &spec).map_err(|e| e.to_string())?;
    if let Some(l) = lanes {
        map = map.with_four_lanes(l == 4);
    }
    let lanes = map.lanes();
    let grid = GridScan {
        axes: vec![
            Axis {
                lo: -8.0,
                hi: 8.0,
                points: n,
            },
            Axis {
                lo: -16.0,
                hi: 16.0,
                points: n,
            },
        ],
    };
    let par = if threads == 1 {
        Par::Seq
    } else {
        Par::Threads(NonZeroUsize::new(threads).ok_or("threads must be at least 1")?)
    };
    // The output file is opened before the scan, so that a bad path costs no work.
    let mut file = match &out {
        Some(path) => Some((
            path,
            std::io::BufWriter::new(
                std::fs::File::create(path).map_err(|e| format!("{path}: {e}"))?,
            ),
        )),
        None => None,
    };
    let t0 = Instant::now();
    let scan = grid.run(&map, par, &|_| {}).map_err(|e| e.to_string())?;
    let wall = t0.elapsed().as_secs_f64();
    let maps = scan.points.len();
    let events = scan.points.iter().filter(|p| p.outcome.is_ok()).count();
    let (mut st, mut sd, mut sy) = (0.0, 0.0, 0.0);
    for p in &scan.points {
        if let Ok((r, t)) = &p.outcome {
            st += t;
            sd += r[0].abs();
            sy += r[1];
        }
    }
    // Untimed second pass, counting every right-hand-side call as the peers do.
    let mut ws = map.workspace();
    let mut r = [0.0; 2];
    let mut n_rhs = 0;
    for p in &scan.points {
        let _ = map.eval(&p.x, &mut r, &mut ws);
        n_rhs += ws.stats().n_rhs;
    }
    if let Some((path, f)) = &mut file {
        for p in &scan.points {
            let (i, j) = (p.index / n, p.index % n);
            match &p.outcome {
                Ok((r, t)) => writeln!(f, "{i} {j} 1 {t:e} {:e} {:e}", r[0], r[1]),
                Err(_) => writeln!(f, "{i} {j} 0 NaN NaN NaN"),
            }
            .map_err(|e| format!("{path}: {e}"))?;
        }
        f.flush().map_err(|e| format!("{path}: {e}"))?;
    }
    println!(
        "RESULT peer=gaitfind-{method}-t{threads}{} tol={tol} mode=grid maps={maps} events={events} wall_s={wall:.6} maps_per_s={:.3} rhs_per_map={:.3} sum_t={st:.12} sum_abs_thd2={sd:.12} sum_yhand={sy:.12}",
        if lanes == 4 { "-x4" } else { "" },
        maps as f64 / wall,
        n_rhs as f64 / maps as f64
    );
    Ok(())
}
