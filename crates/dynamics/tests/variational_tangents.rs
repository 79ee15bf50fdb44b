//! The grouped multi-tangent right-hand side of [`VariationalSystem::new`] against the
//! single-tangent reference [`VariationalSystem::new_single_tangent`]: equal bit for bit
//! (state derivative and every column's), on the models of `models/` and on random trees,
//! for column counts that use every group size and padded groups.

use std::sync::Arc;

use gaitfind_dynamics::ode::OdeSystem;
use gaitfind_dynamics::{Eom, Model, VariationalSystem, MAX_TANGENTS};
use proptest::prelude::*;

/// The rhs of both systems at the state `x` (length 2n) with columns filled from `phi`
/// (cycled), compared bit for bit; returns how many components were compared.
fn compare(eom: &Arc<Eom>, cols: usize, x: &[f64], phi: &[f64]) -> usize {
    let d = 2 * eom.n_coords();
    let mut grouped = VariationalSystem::new(eom.clone(), cols);
    let mut single = VariationalSystem::new_single_tangent(eom.clone(), cols);
    let dim = grouped.dim();
    assert_eq!(dim, d * (1 + cols));
    let mut y = vec![0.0; dim];
    y[..d].copy_from_slice(&x[..d]);
    for (i, v) in y[d..].iter_mut().enumerate() {
        *v = phi[i % phi.len()] * (1.0 + (i / phi.len()) as f64);
    }
    let (mut a, mut b) = (vec![f64::NAN; dim], vec![f64::NAN; dim]);
    let ra = grouped.rhs(0.0, &y, &mut a);
    let rb = single.rhs(0.0, &y, &mut b);
    assert_eq!(ra.is_ok(), rb.is_ok(), "{ra:?} vs {rb:?}");
    if ra.is_err() {
        return 0;
    }
    for i in 0..dim {
        assert_eq!(
            a[i].to_bits(),
            b[i].to_bits(),
            "component {i} of {dim} ({cols} columns): {} vs {}",
            a[i],
            b[i]
        );
    }
    dim
}

fn model_eom(file: &str) -> Arc<Eom> {
    let src = std::fs::read_to_string(format!(
        "{}/../../models/{file}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("model file");
    Arc::new(Eom::new(&Model::from_toml_str(&src).expect("valid model")))
}

#[test]
fn grouped_tangents_equal_single_duals_on_the_models() {
    let phi = [
        0.3, -1.7, 2.5, 0.0, -0.01, 4.0, 1e-9, -3.25, 0.7, 11.0, -0.4,
    ];
    for file in [
        "two_link.toml",
        "three_link.toml",
        "five_link.toml",
        "walker.toml",
        "compass_gait.toml",
        "split_pendulum_spring.toml",
        "split_pendulum_inertial.toml",
    ] {
        let eom = model_eom(file);
        let d = 2 * eom.n_coords();
        let x: Vec<f64> = (0..d)
            .map(|i| 0.4 * (i as f64) - 0.9 + 0.37 * (i % 3) as f64)
            .collect();
        let mut compared = 0;
        for cols in 1..=2 * MAX_TANGENTS + 3 {
            compared += compare(&eom, cols, &x, &phi);
        }
        assert!(compared > 0, "{file}: every evaluation failed");
    }
}

#[path = "support/tree.rs"]
mod tree;
use tree::tree;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn grouped_tangents_equal_single_duals_on_random_trees(
        n in 1usize..8,
        vals in prop::collection::vec(0.0f64..1.0, 42),
        parents in prop::collection::vec(0usize..100, 8),
        x in prop::collection::vec(-3.0f64..3.0, 18),
        phi in prop::collection::vec(-5.0f64..5.0, 7),
        cols in 1usize..20,
        floating in any::<bool>(),
    ) {
        let m = Model::from_toml_str(&tree(n, &vals, &parents, floating)).expect("valid random tree");
        let eom = Arc::new(Eom::new(&m));
        compare(&eom, cols, &x, &phi);
    }
}
