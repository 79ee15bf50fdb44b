//! Where the time of a five-link Jacobian goes.
//!
//! At a gait of the five-link brachiator's `ricochet` search (tolerance 1e-10, one thread),
//! times one half-map and one Jacobian ([`HalfMap::eval_jacobian`]), counts their
//! integration steps and right-hand-side calls (plain state against state with its
//! sensitivity columns), and times the right-hand sides they are made of, on the support
//! phase's equations of motion (five pinned coordinates) at the gait's start state: the
//! `f64` state derivative, one single-tangent [`Dual`] evaluation of `q̈`, and the
//! variational right-hand side with the five columns on single duals
//! ([`VariationalSystem::new_single_tangent`]) and in one group ([`VariationalSystem::new`]).
//! Medians of interleaved rounds.
//!
//! ```text
//! cargo run --release -p gaitfind-search --example jacobian_cost -- [--rounds R]
//! ```

#[path = "../benches/support/chain.rs"]
#[allow(dead_code)] // only `map_from_toml` is used here
mod chain;

use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

use gaitfind_dynamics::ode::OdeSystem;
use gaitfind_dynamics::{Dual, Eom, Model, MultibodySystem, VariationalSystem};
use gaitfind_search::HalfMap;

/// The gait that `gaitfind search models/five_link.toml` finds first.
const GAIT: [f64; 5] = [
    13.696793227121276,
    -2.4791517482544743,
    7.926151191091123,
    -1.7030279997461495,
    -5.63628925171649,
];

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Seconds per call of `f`, repeated `reps` times.
fn per_call(reps: usize, mut f: impl FnMut()) -> f64 {
    let t0 = Instant::now();
    for _ in 0..reps {
        f();
    }
    t0.elapsed().as_secs_f64() / reps as f64
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rounds = 7;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--rounds" => rounds = args.next().ok_or("--rounds needs a number")?.parse()?,
            _ => return Err(format!("unknown argument {a}").into()),
        }
    }
    if rounds == 0 {
        return Err("--rounds must be at least 1".into());
    }
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/five_link.toml");
    let src = std::fs::read_to_string(path)?;
    let map = chain::map_from_toml(&src, "ricochet", 1e-10);
    let mut ws = map.workspace();
    let (nu, nc) = (map.n_unknowns(), map.n_conditions());
    let (mut r, mut jac) = (vec![0.0; nc], vec![0.0; nc * nu]);
    map.eval(&GAIT, &mut r, &mut ws)
        .map_err(|e| format!("{e:?}"))?;
    let plain = ws.stats();
    let y0 = ws.start_state().to_vec();
    map.eval_jacobian(&GAIT, &mut r, &mut jac, &mut ws)
        .map_err(|e| format!("{e:?}"))?;
    let var = ws.jacobian_stats();

    let eom = Arc::new(Eom::new(&Model::from_toml_str(&src)?));
    let n = eom.n_coords();
    let d = 2 * n;
    let mut sys = MultibodySystem::new(eom.clone());
    let mut single = VariationalSystem::new_single_tangent(eom.clone(), nu);
    let mut grouped = VariationalSystem::new(eom.clone(), nu);
    let mut yv = vec![0.0; d * (1 + nu)];
    yv[..d].copy_from_slice(&y0);
    for c in 0..nu {
        yv[d * (c + 1) + n + c] = 1.0;
    }
    let (mut f, mut fv) = (vec![0.0; d], vec![0.0; yv.len()]);
    let qq: Vec<Dual> = (0..n).map(|i| Dual::new(y0[i], 1.0)).collect();
    let qv: Vec<Dual> = (0..n).map(|i| Dual::new(y0[n + i], 0.5)).collect();
    let mut out = vec![Dual::default(); n];
    let mut wsd = eom.workspace::<Dual>();

    let names = [
        "half-map",
        "Jacobian",
        "f64 rhs",
        "one Dual q̈",
        "variational rhs, single duals",
        "variational rhs, one group",
    ];
    let mut samples = vec![Vec::new(); names.len()];
    for _ in 0..rounds {
        let t = [
            per_call(20, || {
                black_box(map.eval(black_box(&GAIT), &mut r, &mut ws).expect("map"));
            }),
            per_call(3, || {
                black_box(
                    map.eval_jacobian(black_box(&GAIT), &mut r, &mut jac, &mut ws)
                        .expect("Jacobian"),
                );
            }),
            per_call(20_000, || {
                sys.rhs(0.0, black_box(&y0), &mut f).expect("rhs");
            }),
            per_call(20_000, || {
                eom.qdd_to(black_box(&qq), &qv, &mut out, &mut wsd)
                    .expect("q̈");
            }),
            per_call(5_000, || {
                single.rhs(0.0, black_box(&yv), &mut fv).expect("rhs");
            }),
            per_call(5_000, || {
                grouped.rhs(0.0, black_box(&yv), &mut fv).expect("rhs");
            }),
        ];
        for (s, v) in samples.iter_mut().zip(t) {
            s.push(v);
        }
    }
    let med: Vec<f64> = samples.iter_mut().map(|s| median(s)).collect();
    println!("five-link ricochet at the gait, tolerance 1e-10, medians of {rounds} rounds");
    for (name, m) in names.iter().zip(&med) {
        println!("{name:32} {:10.3} µs", 1e6 * m);
    }
    println!(
        "plain map: {} accepted steps, {} rhs calls; Jacobian: {} accepted steps, {} rhs calls",
        plain.n_accepted, plain.n_rhs, var.n_accepted, var.n_rhs
    );
    let (jac_s, rhs_s) = (med[1], med[5]);
    println!(
        "Jacobian = {:.1} half-maps; variational rhs calls × (one group) = {:.0} % of it",
        jac_s / med[0],
        100.0 * var.n_rhs as f64 * rhs_s / jac_s
    );
    println!(
        "single-dual rhs = f64 rhs + {nu} × Dual q̈ + copies: {:.2} vs {:.2} µs",
        1e6 * med[4],
        1e6 * (med[2] + nu as f64 * med[3])
    );
    Ok(())
}
