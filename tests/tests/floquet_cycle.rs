//! Floquet multipliers of collisionless gaits under their steps table's grab rule
//! (docs/physics.md §10): the full-cycle Jacobian against central differences of the
//! full-cycle map, and the walker's largest multiplier against a perturbed walk.

use gaitfind_acceptance::{half_map, model};
use gaitfind_search::{
    search, Floquet, HalfMap, ModelHalfMap, Par, SearchOptions, Walk, WalkOptions,
};

const OPTS: WalkOptions = WalkOptions {
    method: gaitfind_dynamics::ode::Method::Dopri5,
    tolerance: 1e-13,
};

/// The gait of the walker's search `step`, solved by the search API from a rough start.
fn walker_gait(map: &ModelHalfMap) -> Vec<f64> {
    let opts = SearchOptions {
        par: Par::all(),
        ..SearchOptions::default()
    };
    let r = search(map, None, &[vec![1.38, -31.37]], &opts, &|_| {}).unwrap();
    r.solutions[0].x.clone()
}

/// The multipliers of the exact cycle Jacobian and of its central-difference estimate
/// (step 1e-4 per state entry) agree to 1e-6 of the largest entry: the integration at
/// tolerance 1e-13 puts noise ~1e-13 |DP| / h into the differences (2e-5 relative at
/// h = 1e-6 for the walker, whose map stretches by ~75 per step), their truncation error
/// is ~h² |P'''| ~ 1e-8.
fn check_against_differences(file: &str, search_name: &str, x: &[f64]) -> Floquet {
    let m = model(file);
    let map = half_map(file, &m, search_name);
    let walk = Walk::new(&map).unwrap();
    let (y0, r) = walk.cycle_start(x, &OPTS).unwrap();
    let cj = walk.cycle_jacobian(&y0, x, &r, &OPTS).unwrap();
    let d = y0.len();
    let h = 1e-4;
    let mut fd = vec![0.0; d * d];
    for c in 0..d {
        let at = |s: f64| {
            let mut y = y0.clone();
            y[c] += s * h;
            walk.cycle_map(&y, x, &r, &OPTS).unwrap()
        };
        let (p, q) = (at(1.0), at(-1.0));
        for i in 0..d {
            fd[i * d + c] = (p[i] - q[i]) / (2.0 * h);
        }
    }
    let scale = cj.jacobian.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
    for (i, (a, b)) in cj.jacobian.iter().zip(&fd).enumerate() {
        assert!(
            (a - b).abs() < 1e-6 * scale,
            "{file}: entry ({}, {}): exact {a} vs central {b}",
            i / d,
            i % d
        );
    }
    let exact = Floquet::from_jacobian(&cj.jacobian, d, "exact").unwrap();
    let numeric = Floquet::from_jacobian(&fd, d, "central").unwrap();
    for (a, b) in exact.multipliers.iter().zip(&numeric.multipliers) {
        let dist = (a.re - b.re).hypot(a.im - b.im);
        assert!(
            dist < 1e-6 * a.modulus().max(1.0),
            "{file}: multiplier {a:?} vs {b:?}"
        );
    }
    // The start lies on the orbit: the cycle maps it to itself (angles modulo 2π).
    for i in 0..d {
        let mut e = cj.end[i] - y0[i];
        if i < d / 2 {
            e -= (e / std::f64::consts::TAU).round() * std::f64::consts::TAU;
        }
        assert!(e.abs() < 1e-7, "{file}: the cycle moves entry {i} by {e}");
    }
    let f = walk.floquet(x, &OPTS).unwrap();
    assert_eq!(f.multipliers.len(), d);
    assert!(
        f.multipliers
            .iter()
            .any(|m| m.trivial.is_some() && m.modulus() < 1e-6),
        "{file}: the zero along the flow is named: {:?}",
        f.multipliers
    );
    f
}

#[test]
fn two_link_gait_a_multipliers_match_central_differences() {
    let f = check_against_differences("two_link", "k1", &[1.5505189108054311, 11.73304389640534]);
    assert!(f.rule.contains("vy_{next}"), "{}", f.rule);
}

#[test]
fn walker_multipliers_match_central_differences_and_a_perturbed_walk() {
    let m = model("walker");
    let map = half_map("walker", &m, "step");
    let x = walker_gait(&map);
    let f = check_against_differences("walker", "step", &x);
    // The hook gives the same numbers.
    let hook = map.floquet(&x, &mut map.workspace()).unwrap().unwrap();
    assert!((hook.max_modulus() - f.max_modulus()).abs() < 1e-6 * f.max_modulus());
    // Growth of a 1e-10 perturbation of the post-grab state in each of the first three
    // steps: by the third, the largest multiplier dominates it, and |δ₃|/|δ₂| is within
    // 10 % of its modulus. (The mean over the three steps, (|δ₃|/|δ₀|)^(1/3), is not: it
    // carries the cube root of the start's projection onto that mode.)
    let walk = Walk::new(&map).unwrap();
    let (y0, r) = walk.cycle_start(&x, &OPTS).unwrap();
    let growth = walk.perturbation_growth(&x, &y0, &r, 3, &OPTS).unwrap();
    let lam = f.max_modulus();
    assert!(
        (growth[2] - lam).abs() < 0.1 * lam,
        "walker: measured growth per step {growth:?} vs |λ|max {lam} ({:?})",
        f.multipliers
    );
}
