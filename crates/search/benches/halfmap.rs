//! Half-map throughput of the two-link model at tol 1e-10: one map at gait A, and a
//! 40 × 40 grid (the peers' ranges) on 1 and 2 threads; a search with phases, the
//! three-link `ricochet` on a uniform 9³ grid, one thread, in pairs and on four lanes
//! (`phases/pairs`, `phases/four_lanes`: on a processor with AVX2 the four lanes run the
//! AVX2 copy of their code, unless `GAITFIND_NO_AVX2` is set); and one half-map of
//! generated chains of 2 to 12 links (`links/N`; the table and fitted exponent come from
//! the `cost_vs_links` example).

#[path = "support/chain.rs"]
mod chain;

use std::hint::black_box;
use std::num::NonZeroUsize;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use gaitfind_search::{Axis, GridScan, HalfMap, ModelHalfMap, Par};

fn two_link() -> ModelHalfMap {
    let src = std::fs::read_to_string(format!(
        "{}/../../models/two_link.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("model file");
    chain::map_from_toml(&src, "k1", 1e-10)
}

fn bench(c: &mut Criterion) {
    let map = two_link();
    let mut ws = map.workspace();
    let mut r = [0.0; 2];
    c.bench_function("halfmap/gait_a", |b| {
        b.iter(|| {
            black_box(
                map.eval(
                    black_box(&[1.5505189108054311, 11.73304389640534]),
                    &mut r,
                    &mut ws,
                )
                .expect("map"),
            )
        })
    });
    let mut jac = [0.0; 4];
    c.bench_function("halfmap/gait_a_jacobian", |b| {
        b.iter(|| {
            black_box(
                map.eval_jacobian(
                    black_box(&[1.5505189108054311, 11.73304389640534]),
                    &mut r,
                    &mut jac,
                    &mut ws,
                )
                .expect("map"),
            )
        })
    });
    let grid = GridScan {
        axes: vec![
            Axis {
                lo: -8.0,
                hi: 8.0,
                points: 40,
            },
            Axis {
                lo: -16.0,
                hi: 16.0,
                points: 40,
            },
        ],
    };
    let mut g = c.benchmark_group("grid");
    g.throughput(Throughput::Elements(grid.len() as u64));
    g.sample_size(10);
    for (name, par) in [
        ("1_thread", Par::Seq),
        ("2_threads", Par::Threads(NonZeroUsize::new(2).expect("2"))),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| black_box(grid.run(&map, par, &|_| {}).expect("scan")))
        });
    }
    g.finish();
}

fn phases(c: &mut Criterion) {
    let src = std::fs::read_to_string(format!(
        "{}/../../models/three_link.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("model file");
    let map = chain::map_from_toml(&src, "ricochet", 1e-10);
    let axis = |lo: f64, hi: f64| Axis { lo, hi, points: 9 };
    let grid = GridScan {
        axes: vec![axis(0.0, 15.0), axis(-10.0, 10.0), axis(-15.0, 5.0)],
    };
    let mut g = c.benchmark_group("phases");
    g.throughput(Throughput::Elements(grid.len() as u64));
    g.sample_size(10);
    for (name, four) in [("pairs", false), ("four_lanes", true)] {
        let m = map.with_four_lanes(four);
        g.bench_function(name, |b| {
            b.iter(|| black_box(grid.run(&m, Par::Seq, &|_| {}).expect("scan")))
        });
    }
    g.finish();
}

fn links(c: &mut Criterion) {
    let mut g = c.benchmark_group("links");
    g.sample_size(20);
    for n in [2, 3, 5, 8, 12] {
        let map = chain::chain_map(n, 1e-10);
        let mut ws = map.workspace();
        let x = vec![chain::RATE; n];
        let mut r = vec![0.0; n];
        g.bench_function(n.to_string(), |b| {
            b.iter(|| black_box(map.eval(black_box(&x), &mut r, &mut ws).expect("map")))
        });
    }
    g.finish();
}

criterion_group!(benches, bench, phases, links);
criterion_main!(benches);
