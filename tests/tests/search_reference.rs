//! Search acceptance tests: gaits of docs/physics.md §4.2–§4.3 found from the model files.

use std::num::NonZeroUsize;

use gaitfind_acceptance::{half_map, model, model_with};
use gaitfind_dynamics::ode::Method;
use gaitfind_search::{
    default_grid, search, HalfMap, Newton, Par, PointFailure, SearchOptions, Travel,
};

const GAIT_A: [f64; 2] = [1.5505189108054311, 11.73304389640534];

fn opts(par: Par) -> SearchOptions {
    SearchOptions {
        par,
        ..SearchOptions::default()
    }
}

#[test]
fn two_link_k1_scan_finds_gait_a_and_the_other_gaits() {
    let m = model("two_link");
    let map = half_map("two_link", &m, "k1");
    let grid = default_grid(&map, None).unwrap();
    let rep = search(&map, Some(&grid), &[], &opts(Par::all()), &|_| {}).unwrap();
    let below = rep
        .solutions
        .iter()
        .filter(|s| s.energy_ratio.unwrap() < 2.0)
        .count();
    // The dissertation shows four at ceiling height; we find at least those.
    assert!(below >= 4, "{below} solutions with E < 2 E_ref");
    let a = rep
        .solutions
        .iter()
        .find(|s| (s.x[0] - GAIT_A[0]).abs() < 1e-9 && (s.x[1] - GAIT_A[1]).abs() < 1e-9)
        .unwrap_or_else(|| {
            panic!(
                "gait A not found to 1e-9: {:?}",
                rep.solutions.iter().map(|s| &s.x).collect::<Vec<_>>()
            )
        });
    assert!(
        a.residual_norm < 1e-12 && a.digits >= 9.0,
        "residual {:e}, digits {}",
        a.residual_norm,
        a.digits
    );
    assert_eq!(a.travel, Some(Travel::Forward));
    assert!((a.half_period - 0.4321).abs() < 1e-4);
    assert!(
        rep.solutions
            .iter()
            .any(|s| s.travel == Some(Travel::Returns)),
        "some gaits return to the support hand"
    );
}

#[test]
fn two_link_k2_and_k3_find_solutions() {
    // A coarser grid than the default keeps this test short; the full default-grid runs
    // are `gaitfind search models/two_link.toml --search k2` (docs/physics.md §4.3 lists
    // what they find).
    let m = model("two_link");
    for (k, name) in [(2, "k2"), (3, "k3")] {
        let map = half_map("two_link", &m, name);
        let grid = default_grid(&map, Some(&[61, 30])).unwrap();
        let rep = search(&map, Some(&grid), &[], &opts(Par::all()), &|_| {}).unwrap();
        assert!(!rep.solutions.is_empty(), "k = {k}: no solutions");
        for s in &rep.solutions {
            assert!(
                s.residual_norm < 1e-10,
                "k = {k}: residual {:e}",
                s.residual_norm
            );
        }
    }
}

#[test]
fn newton_from_a_grid_seed_converges_fast_on_gait_a() {
    let m = model("two_link");
    let map = half_map("two_link", &m, "k1");
    let mut ws = map.workspace();
    // A seed as a scan would give it: gait A rounded to the grid spacing.
    let seed = [1.6, 11.7];
    let nr = Newton::default().solve(&map, &seed, &mut ws);
    assert!(nr.converged() && nr.residual_norm < 1e-12, "{nr:?}");
    assert!(nr.iterations <= 8, "{} iterations", nr.iterations);
    assert!(
        (nr.x[0] - GAIT_A[0]).abs() < 1e-9 && (nr.x[1] - GAIT_A[1]).abs() < 1e-9,
        "{:?}",
        nr.x
    );
}

#[test]
fn variational_jacobian_matches_central_differences() {
    let m = model("two_link");
    let map = half_map("two_link", &m, "k1").with_tolerance(1e-12);
    let mut ws = map.workspace();
    let x = [2.0, 9.0];
    let mut r = [0.0; 2];
    let mut jac = [0.0; 4];
    map.eval_jacobian(&x, &mut r, &mut jac, &mut ws).unwrap();
    let h = 1e-5;
    for c in 0..2 {
        let (mut xp, mut xm) = (x, x);
        xp[c] += h;
        xm[c] -= h;
        let (mut rp, mut rm) = ([0.0; 2], [0.0; 2]);
        map.eval(&xp, &mut rp, &mut ws).unwrap();
        map.eval(&xm, &mut rm, &mut ws).unwrap();
        for i in 0..2 {
            let fd = (rp[i] - rm[i]) / (2.0 * h);
            let rel = (jac[i * 2 + c] - fd).abs() / fd.abs().max(1e-3);
            assert!(
                rel < 1e-6,
                "dr{i}/dx{c}: variational {} vs central difference {fd} (rel {rel:e}, tol 1e-6)",
                jac[i * 2 + c]
            );
        }
    }
}

#[test]
fn scan_is_bitwise_identical_for_one_and_two_threads() {
    let m = model("two_link");
    let map = half_map("two_link", &m, "k1");
    let grid = default_grid(&map, Some(&[37, 23])).unwrap();
    let a = grid.run(&map, Par::Seq, &|_| {}).unwrap();
    let b = grid
        .run(&map, Par::Threads(NonZeroUsize::new(2).unwrap()), &|_| {})
        .unwrap();
    assert_eq!(a.points.len(), b.points.len());
    for (p, q) in a.points.iter().zip(&b.points) {
        assert_eq!(format!("{:?}", p), format!("{:?}", q), "point {}", p.index);
        if let (Ok((r1, t1)), Ok((r2, t2))) = (&p.outcome, &q.outcome) {
            assert_eq!(t1.to_bits(), t2.to_bits());
            assert!(r1.iter().zip(r2).all(|(u, v)| u.to_bits() == v.to_bits()));
        }
    }
}

#[test]
fn scans_in_pairs_equal_single_point_evaluations() {
    // A scan hands its points to `HalfMap::eval2` two at a time; DOPRI5 and DOP853
    // searches integrate the two side by side (`DormandPrince45x2`, `DormandPrince853x2`;
    // multi-phase searches also in tests/tests/paired_phases.rs). Every point must be bit
    // for bit what `eval` gives it alone. Odd grids leave one point to `eval`. DOPRI5 and
    // DOP853 searches with four lanes hand them four at a time to `HalfMap::eval4`
    // (`DormandPrince45x4`, `DormandPrince853x4`), searches with phases too (the default
    // only in a build for AVX2); grids whose size is not a multiple of 4 leave a pair or a
    // point.
    for ((file, search, dims, method), four) in [
        ("two_link", "k1", &[37, 23][..], Method::Dopri5),
        ("two_link", "k3", &[9, 8], Method::Dopri5),
        ("rigid_body_arm", "continuous", &[7, 9], Method::Dopri5),
        ("walker", "step", &[6, 7], Method::Dopri5),
        ("rimless_wheel", "transfer", &[5], Method::Dopri5),
        ("three_link", "ricochet", &[3, 3, 3], Method::Dopri5),
        ("two_link", "k1", &[37, 23], Method::Dop853),
        ("two_link", "k3", &[9, 8], Method::Dop853),
        ("walker", "step", &[6, 7], Method::Dop853),
        ("three_link", "ricochet", &[3, 3, 3], Method::Dop853),
    ]
    .into_iter()
    .flat_map(|c| [(c, false), (c, true)])
    {
        let m = model(file);
        // Four lanes forced on or off, so that every build tests both.
        let map = half_map(file, &m, search)
            .with_method(method)
            .with_four_lanes(four);
        assert_eq!(map.lanes(), if four { 4 } else { 2 }, "{file}.{search}");
        let mut dims = dims.to_vec();
        dims.resize(map.n_unknowns(), 4);
        let grid = default_grid(&map, Some(&dims)).unwrap();
        let scan = grid.run(&map, Par::Seq, &|_| {}).unwrap();
        let mut ws = map.workspace();
        let mut r = vec![0.0; map.n_conditions()];
        let mut ok = 0;
        for p in scan.points.iter().filter(|p| !p.x.is_empty()) {
            let alone = map.eval(&p.x, &mut r, &mut ws).map(|c| (r.clone(), c.t));
            let bits = |o: &Result<(Vec<f64>, f64), PointFailure>| {
                o.as_ref()
                    .map(|(r, t)| {
                        (
                            r.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                            t.to_bits(),
                        )
                    })
                    .map_err(Clone::clone)
            };
            assert_eq!(
                bits(&p.outcome),
                bits(&alone),
                "{file}.{search}: point {} at {:?}",
                p.index,
                p.x
            );
            ok += usize::from(alone.is_ok());
        }
        assert!(
            ok * 2 > scan.points.len(),
            "{file}.{search}: most points have values ({ok})"
        );
    }
}

#[test]
fn a_dop853_search_gives_the_same_scan_and_solutions_paired_four_lanes_and_unpaired() {
    // The two-link search at DOP853, its scan integrated in SIMD pairs and one point at a
    // time: the same scan (every residual and section time to the bit), the same Newton
    // runs and the same solutions.
    let m = model("two_link");
    let paired = half_map("two_link", &m, "k1").with_method(Method::Dop853);
    let unpaired = paired.unpaired();
    let grid = default_grid(&paired, Some(&[41, 33])).unwrap();
    let run = |map| search(map, Some(&grid), &[], &opts(Par::Seq), &|_| {}).unwrap();
    let (a, b) = (run(&paired), run(&unpaired));
    // And on four lanes (the same scan, Newton runs and solutions again).
    let four = paired.with_four_lanes(true);
    assert_eq!(four.lanes(), 4);
    let c = run(&four);
    assert_eq!(format!("{:?}", a.scan), format!("{:?}", c.scan));
    assert_eq!(format!("{:?}", a.newton), format!("{:?}", c.newton));
    assert_eq!(format!("{:?}", a.solutions), format!("{:?}", c.solutions));
    let (sa, sb) = (a.scan.as_ref().unwrap(), b.scan.as_ref().unwrap());
    assert_eq!(sa.points.len(), 41 * 33);
    for (p, q) in sa.points.iter().zip(&sb.points) {
        assert_eq!(format!("{p:?}"), format!("{q:?}"), "point {}", p.index);
        if let (Ok((r1, t1)), Ok((r2, t2))) = (&p.outcome, &q.outcome) {
            assert_eq!(t1.to_bits(), t2.to_bits());
            assert!(r1.iter().zip(r2).all(|(u, v)| u.to_bits() == v.to_bits()));
        }
    }
    assert_eq!(format!("{:?}", a.newton), format!("{:?}", b.newton));
    assert!(!a.solutions.is_empty(), "the scan finds gaits");
    assert_eq!(format!("{:?}", a.solutions), format!("{:?}", b.solutions));
}

#[test]
fn rigid_body_continuous_contact_reference() {
    // docs/physics.md §4.2: θ̇_arm = 9 → θ̇_body = −8.946938654017783 (to 1e-9), half period 0.2906610955 s.
    let m = model_with("rigid_body_arm", &[("w_arm_start", 9.0)]);
    let map = half_map("rigid_body_arm", &m, "continuous");
    let mut ws = map.workspace();
    let nr = Newton::default().solve(&map, &[-8.0], &mut ws);
    assert!(nr.converged(), "{nr:?}");
    assert!(
        (nr.x[0] + 8.946938654017783).abs() < 1e-9,
        "theta_body rate {} (tol 1e-9)",
        nr.x[0]
    );
    let mut r = [0.0];
    let c = map.eval(&nr.x, &mut r, &mut ws).unwrap();
    assert!((c.t - 0.2906610955).abs() < 1e-9, "half period {}", c.t);
}

#[test]
fn rigid_body_family_scan_traces_the_family() {
    let m = model("rigid_body_arm");
    let map = half_map("rigid_body_arm", &m, "continuous_family");
    assert_eq!(map.counting(), (2, 1, 1));
    let grid = default_grid(&map, Some(&[24, 48])).unwrap();
    let scan = grid.run(&map, Par::all(), &|_| {}).unwrap();
    let zeros = scan.zero_set(0, 0.1);
    assert!(zeros.len() > 20, "{} points on the family", zeros.len());
    // Points of the traced family refine onto it with the minimum-norm Newton step; the
    // one near w_arm = 9 is the reference gait.
    let mut ws = map.workspace();
    let near = zeros
        .iter()
        .filter(|z| (z.grid[1] + 9.0).abs() < 2.0)
        .min_by(|a, b| (a.grid[0] - 9.0).abs().total_cmp(&(b.grid[0] - 9.0).abs()))
        .expect("a family point near (9, -9)");
    let nr = Newton::default().solve(&map, &near.grid, &mut ws);
    assert!(nr.converged(), "{nr:?}");
}

/// Solutions of the k = 1 search of `file` (default grid), with overrides.
fn k1_solutions(file: &str, set: &[(&str, f64)]) -> Vec<gaitfind_search::GaitReport> {
    let m = model_with(file, set);
    let map = half_map(file, &m, "k1");
    let grid = default_grid(&map, None).unwrap();
    search(&map, Some(&grid), &[], &opts(Par::all()), &|_| {})
        .unwrap()
        .solutions
}

/// Gibbon-like: low energy, forward, the swing arm's rate never reverses.
fn gibbon_like(s: &gaitfind_search::GaitReport) -> bool {
    s.energy_ratio.unwrap() < 1.0 && s.travel == Some(Travel::Forward) && s.reversals[1] == 0
}

#[test]
fn parameter_studies_preuschoft_demes_and_swartz() {
    // docs/physics.md §4.3: many collisionless motions, none gibbon-like.
    for file in ["two_link_preuschoft_demes", "two_link_swartz"] {
        let sols = k1_solutions(file, &[]);
        assert!(sols.len() >= 2, "{file}: {} solutions", sols.len());
        assert!(sols.iter().all(|s| s.residual_norm < 1e-12));
        assert!(!sols.iter().any(gibbon_like), "{file}: a gibbon-like gait");
    }
}

#[test]
fn parameter_study_6kg_heavier_arms() {
    // docs/physics.md §4.3: the initial-condition curve moves as the arms get heavier; with these
    // dimensions gibbon-like gaits appear only at the heaviest arms.
    let light = k1_solutions("two_link_6kg", &[("arm_fraction", 0.25)]);
    let heavy = k1_solutions("two_link_6kg", &[("arm_fraction", 0.40)]);
    assert!(!light.is_empty() && !heavy.is_empty());
    assert!(!light.iter().any(gibbon_like), "25% arms: gibbon-like gait");
    assert!(
        heavy.iter().any(gibbon_like),
        "40% arms: no gibbon-like gait"
    );
}

#[test]
fn radau5_half_map_agrees_with_dopri5() {
    // two_link k1 at a grid point of the scan box and at gait A: the residuals, the section
    // time and the variational Jacobian computed with Radau5 match DOPRI5's to about the
    // tolerance (1e-10).
    use gaitfind_dynamics::ode::Method;
    let m = model("two_link");
    let dp = half_map("two_link", &m, "k1");
    let rd = dp.with_method(Method::Radau5);
    assert_eq!(rd.method(), Method::Radau5);
    let (mut wd, mut wr) = (dp.workspace(), rd.workspace());
    for x in [[2.0, 9.0], GAIT_A] {
        let (mut r1, mut r2) = ([0.0; 2], [0.0; 2]);
        let (mut j1, mut j2) = ([0.0; 4], [0.0; 4]);
        let c1 = dp.eval_jacobian(&x, &mut r1, &mut j1, &mut wd).unwrap();
        let c2 = rd.eval_jacobian(&x, &mut r2, &mut j2, &mut wr).unwrap();
        eprintln!(
            "x = {x:?}: DOPRI5 r {r1:?} t {}; Radau5 r {r2:?} t {}",
            c1.t, c2.t
        );
        assert!((c1.t - c2.t).abs() < 1e-8, "{} vs {}", c1.t, c2.t);
        for i in 0..2 {
            assert!((r1[i] - r2[i]).abs() < 1e-7, "r{i}: {r1:?} vs {r2:?}");
        }
        for k in 0..4 {
            let scale = j1[k].abs().max(1.0);
            assert!((j1[k] - j2[k]).abs() < 1e-6 * scale, "{j1:?} vs {j2:?}");
        }
    }
}
