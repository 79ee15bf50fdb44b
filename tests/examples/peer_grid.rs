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

fn main() {
    let mut all: Vec<String> = std::env::args().skip(1).collect();
    let method = match all.iter().position(|a| a == "--method") {
        Some(i) => {
            let name = all.get(i + 1).expect("--method needs a value").clone();
            all.drain(i..i + 2);
            name
        }
        None => "dopri5".to_string(),
    };
    let lanes = match all.iter().position(|a| a == "--lanes") {
        Some(i) => {
            let n: usize = all
                .get(i + 1)
                .and_then(|s| s.parse().ok())
                .expect("--lanes needs 2 or 4");
            all.drain(i..i + 2);
            Some(n)
        }
        None => None,
    };
    let mut args = all.into_iter();
    let tol: f64 = args.next().map_or(1e-10, |s| s.parse().expect("tolerance"));
    let threads: usize = args.next().map_or(1, |s| s.parse().expect("threads"));
    let n: usize = args
        .next()
        .map_or(200, |s| s.parse().expect("grid points per axis"));
    let out = args.next();
    let m = model("two_link");
    let mut spec = search_spec("two_link", "k1");
    spec.grid.kind = GridKind::Unknowns;
    spec.tolerance = Some(tol);
    spec.method = Some(match method.as_str() {
        "dopri5" => Method::Dopri5,
        "dop853" => Method::Dop853,
        "radau5" => Method::Radau5,
        other => panic!("--method {other}: expected dopri5, dop853 or radau5"),
    });
    let mut map = ModelHalfMap::new(&m, "peer", &spec).expect("valid search");
    match lanes {
        Some(2) => map = map.with_four_lanes(false),
        Some(4) => map = map.with_four_lanes(true),
        Some(n) => panic!("--lanes {n}: expected 2 or 4"),
        None => {}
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
        Par::Threads(NonZeroUsize::new(threads).expect("threads > 0"))
    };
    let t0 = Instant::now();
    let scan = grid.run(&map, par, &|_| {}).expect("scan");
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
    if let Some(path) = out {
        let mut f = std::io::BufWriter::new(std::fs::File::create(path).expect("output file"));
        for p in &scan.points {
            let (i, j) = (p.index / n, p.index % n);
            match &p.outcome {
                Ok((r, t)) => writeln!(f, "{i} {j} 1 {t:e} {:e} {:e}", r[0], r[1]),
                Err(_) => writeln!(f, "{i} {j} 0 NaN NaN NaN"),
            }
            .expect("write");
        }
    }
    println!(
        "RESULT peer=gaitfind-{method}-t{threads}{} tol={tol} mode=grid maps={maps} events={events} wall_s={wall:.6} maps_per_s={:.3} rhs_per_map={:.3} sum_t={st:.12} sum_abs_thd2={sd:.12} sum_yhand={sy:.12}",
        if lanes == 4 { "-x4" } else { "" },
        maps as f64 / wall,
        n_rhs as f64 / maps as f64
    );
}
