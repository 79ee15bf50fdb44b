//! Property tests on random trees: the mass matrix is symmetric positive definite, and
//! point accelerations agree with finite differences of point velocities along the flow.

use std::sync::Arc;

use gaitfind_dynamics::{Eom, Model};
use proptest::prelude::*;

#[path = "support/tree.rs"]
mod tree;
use tree::tree;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn mass_matrix_is_spd(n in 1usize..7, vals in prop::collection::vec(0.0f64..1.0, 42), parents in prop::collection::vec(0usize..100, 7),
                          q in prop::collection::vec(-3.0f64..3.0, 9), x in prop::collection::vec(-1.0f64..1.0, 9), floating in any::<bool>()) {
        let m = Model::from_toml_str(&tree(n, &vals, &parents, floating)).expect("valid random tree");
        let eom = Eom::new(&m);
        let nc = eom.n_coords();
        let mut mm = vec![0.0; nc * nc];
        eom.mass_matrix_to(&q[..nc], &mut mm, &mut eom.workspace());
        let scale = mm.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for i in 0..nc {
            for j in 0..nc {
                prop_assert!((mm[i * nc + j] - mm[j * nc + i]).abs() <= 1e-14 * scale);
            }
        }
        let quad: f64 = (0..nc).map(|i| (0..nc).map(|j| x[i] * mm[i * nc + j] * x[j]).sum::<f64>()).sum();
        let norm2: f64 = x[..nc].iter().map(|v| v * v).sum();
        prop_assert!(quad > 0.0 || norm2 == 0.0, "x^T M x = {quad}");
        // and the factorisation used by the equations of motion succeeds
        let mut qdd = vec![0.0; nc];
        prop_assert!(eom.qdd_to(&q[..nc], &x[..nc], &mut qdd, &mut eom.workspace()).is_ok());
    }

    #[test]
    fn point_acceleration_matches_velocity_differences(n in 1usize..6, vals in prop::collection::vec(0.0f64..1.0, 36), parents in prop::collection::vec(0usize..100, 6),
                                                       q in prop::collection::vec(-3.0f64..3.0, 8), qd in prop::collection::vec(-2.0f64..2.0, 8), floating in any::<bool>()) {
        let m = Model::from_toml_str(&tree(n, &vals, &parents, floating)).expect("valid random tree");
        let eom = Arc::new(Eom::new(&m));
        let nc = eom.n_coords();
        let mut ws = eom.workspace();
        let (q, qd) = (&q[..nc], &qd[..nc]);
        let mut qdd = vec![0.0; nc];
        eom.qdd_to(q, qd, &mut qdd, &mut ws).unwrap();
        let (b, p) = m.find_point(&format!("b{}", n - 1), "tip").unwrap();
        let k = eom.point(b, p, q, qd, Some(&qdd), None);
        let h = 1e-6;
        let at = |s: f64| {
            let qs: Vec<f64> = (0..nc).map(|i| q[i] + s * h * qd[i] + 0.5 * h * h * qdd[i]).collect();
            let qds: Vec<f64> = (0..nc).map(|i| qd[i] + s * h * qdd[i]).collect();
            eom.point(b, p, &qs, &qds, None, None).vel
        };
        let (vp, vm) = (at(1.0), at(-1.0));
        for a in 0..2 {
            let fd = (vp[a] - vm[a]) / (2.0 * h);
            prop_assert!((k.acc[a] - fd).abs() <= 1e-5 * (1.0 + fd.abs()), "axis {a}: {} vs {fd}", k.acc[a]);
        }
    }
}

#[test]
fn point_jerk_matches_acceleration_differences() {
    // Exact jerk (dual numbers) against a central difference of the acceleration along the
    // integrated flow, for the five-link model file's swing hand.
    use gaitfind_dynamics::ode::{Method, Solver, Tolerances};
    use gaitfind_dynamics::MultibodySystem;
    let src = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/five_link.toml"
    ))
    .unwrap();
    let m = Model::from_toml_str(&src).unwrap();
    let eom = Arc::new(Eom::new(&m));
    let n = eom.n_coords();
    let (b, p) = m.find_point("swing_fore", "hand").unwrap();
    let y0 = [0.2, -0.1, 0.4, 0.3, -0.2, 1.0, 2.0, -3.0, 4.0, -2.0];
    let acc_at = |t: f64| {
        let mut s = Solver::new(Method::Dopri5, 2 * n, Tolerances::scalar(1e-13, 1e-13)).unwrap();
        let mut sys = MultibodySystem::new(eom.clone());
        s.reset(0.0, &y0).unwrap();
        if t > 0.0 {
            s.integrate(&mut sys, &mut (), t, &mut ()).unwrap();
        }
        let y = s.state().1.to_vec();
        let mut qdd = vec![0.0; n];
        eom.qdd_to(&y[..n], &y[n..], &mut qdd, &mut eom.workspace())
            .unwrap();
        (y, qdd)
    };
    let h = 1e-4;
    let (y, qdd) = acc_at(0.1);
    let mut qddd = vec![0.0; n];
    eom.qddd_to(&y[..n], &y[n..], &qdd, &mut qddd, &mut eom.workspace())
        .unwrap();
    let jerk = eom
        .point(b, p, &y[..n], &y[n..], Some(&qdd), Some(&qddd))
        .jerk;
    let a = |t: f64| {
        let (y, qdd) = acc_at(t);
        eom.point(b, p, &y[..n], &y[n..], Some(&qdd), None).acc
    };
    let (ap, am) = (a(0.1 + h), a(0.1 - h));
    for k in 0..2 {
        let fd = (ap[k] - am[k]) / (2.0 * h);
        assert!(
            (jerk[k] - fd).abs() <= 1e-5 * (1.0 + fd.abs()),
            "axis {k}: jerk {} vs difference {fd}",
            jerk[k]
        );
    }
}
