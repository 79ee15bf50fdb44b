//! RHS evaluation cost of the two-, three- and five-link models (models/*.toml): one state
//! (`rhs/…`), and two states side by side in the lanes of `F64x2` (`rhs2/…`, per call).

use std::hint::black_box;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion};
use gaitfind_dynamics::ode::{F64x2, OdeSystem, OdeSystem2};
use gaitfind_dynamics::{Eom, Model, MultibodySystem};

fn load(name: &str) -> Model {
    let p = format!("{}/../../models/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Model::from_toml_str(&std::fs::read_to_string(p).expect("model file")).expect("valid model")
}

fn rhs(c: &mut Criterion) {
    for name in ["two_link", "three_link", "five_link"] {
        let m = load(name);
        let mut sys = MultibodySystem::new(Arc::new(Eom::new(&m)));
        let d = sys.dim();
        let y: Vec<f64> = (0..d).map(|i| 0.1 * (i as f64 + 1.0)).collect();
        let mut dy = vec![0.0; d];
        c.bench_function(&format!("rhs/{name}"), |b| {
            b.iter(|| {
                sys.rhs(0.0, black_box(&y), &mut dy).expect("rhs");
                black_box(&dy);
            })
        });
        let y2: Vec<F64x2> = y.iter().map(|v| F64x2::new([*v, -0.5 * v])).collect();
        let mut dy2 = vec![F64x2::splat(0.0); d];
        c.bench_function(&format!("rhs2/{name}"), |b| {
            b.iter(|| {
                sys.rhs2([0.0; 2], black_box(&y2), &mut dy2).expect("rhs2");
                black_box(&dy2);
            })
        });
    }
}

criterion_group!(benches, rhs);
criterion_main!(benches);
