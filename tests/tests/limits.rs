//! The public search API on bad values: tolerances the integrators refuse or double
//! precision cannot meet, slices of the wrong length, grids too large to count. None may
//! panic; each gets a located error or a recorded point failure.

use gaitfind_acceptance::{half_map, model};
use gaitfind_search::{
    Axis, GridScan, HalfMap, Newton, NewtonStatus, Par, PointFailure, SearchError, MIN_TOLERANCE,
};

const GAIT_A: [f64; 2] = [1.5505189108054311, 11.73304389640534];

#[test]
fn with_tolerance_the_integrators_refuse_fails_every_point_without_panicking() {
    let m = model("two_link");
    let base = half_map("two_link", &m, "k1");
    for tol in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let map = base.with_tolerance(tol);
        let mut ws = map.workspace();
        let mut r = [0.0; 2];
        let mut r1 = [0.0; 2];
        let mut jac = [0.0; 4];
        assert!(
            matches!(
                map.eval(&GAIT_A, &mut r, &mut ws),
                Err(PointFailure::Integration(_))
            ),
            "tol {tol}"
        );
        let [a, b] = map.eval2([&GAIT_A, &GAIT_A], [&mut r, &mut r1], &mut ws);
        assert!(a.is_err() && b.is_err(), "tol {tol}");
        assert!(
            map.eval_jacobian(&GAIT_A, &mut r, &mut jac, &mut ws)
                .is_err(),
            "tol {tol}"
        );
        let nr = Newton::default().solve(&map, &GAIT_A, &mut ws);
        assert!(
            matches!(nr.status, NewtonStatus::PointFailed(_)),
            "tol {tol}: {:?}",
            nr.status
        );
    }
}

#[test]
fn try_with_tolerance_refuses_what_double_precision_cannot_meet() {
    let m = model("two_link");
    let map = half_map("two_link", &m, "k1");
    for tol in [0.0, f64::NAN, 1.0, 1e-30, MIN_TOLERANCE / 2.0] {
        match map.try_with_tolerance(tol) {
            Err(SearchError::Invalid { place, .. }) => {
                assert_eq!(place, "search.k1.tolerance", "tol {tol}")
            }
            other => panic!("tol {tol}: {other:?}"),
        }
    }
    for tol in [MIN_TOLERANCE, 1e-12, 0.5] {
        let t = map.try_with_tolerance(tol).expect("a usable tolerance");
        assert_eq!(t.tolerance(), tol);
    }
}

#[test]
fn slices_of_the_wrong_length_are_point_failures() {
    let m = model("two_link");
    let map = half_map("two_link", &m, "k1");
    let mut ws = map.workspace();
    let mismatch = |r: Result<_, PointFailure>, what: &str| match r {
        Err(PointFailure::DimensionMismatch { what: w, .. }) => assert_eq!(w, what),
        other => panic!("{what}: {other:?}"),
    };
    let (mut r2, mut r3, mut j4, mut j3) = ([0.0; 2], [0.0; 3], [0.0; 4], [0.0; 3]);
    mismatch(map.eval(&[1.5], &mut r2, &mut ws), "x");
    mismatch(map.eval(&GAIT_A, &mut r3, &mut ws), "r");
    mismatch(
        map.eval_jacobian(&[1.5, 11.7, 0.0], &mut r2, &mut j4, &mut ws),
        "x",
    );
    mismatch(map.eval_jacobian(&GAIT_A, &mut r2, &mut j3, &mut ws), "jac");
    let nr = Newton::default().solve(&map, &[1.5], &mut ws);
    assert!(
        matches!(
            nr.status,
            NewtonStatus::PointFailed(PointFailure::DimensionMismatch { what: "x", .. })
        ),
        "{:?}",
        nr.status
    );
    // A good call afterwards still gives the gait.
    map.eval(&GAIT_A, &mut r2, &mut ws).expect("gait A");
    assert!(r2.iter().all(|v| v.abs() < 1e-8), "{r2:?}");
}

#[test]
fn a_grid_too_large_to_count_is_refused() {
    let m = model("two_link");
    let map = half_map("two_link", &m, "k1");
    for points in [1usize << 32, (1 << 32) + 1] {
        let g = GridScan {
            axes: vec![
                Axis {
                    lo: -1.0,
                    hi: 1.0,
                    points,
                };
                2
            ],
        };
        assert_eq!(g.try_len(), None);
        assert_eq!(g.len(), usize::MAX);
        assert!(g.estimated_bytes(2) > 1e20);
        match g.run(&map, Par::Seq, &|_| {}) {
            Err(SearchError::Invalid { place, reason }) => {
                assert_eq!(place, "grid");
                assert!(reason.contains("overflow"), "{reason}");
            }
            other => panic!("{points}: {:?}", other.map(|r| r.points.len())),
        }
    }
}
