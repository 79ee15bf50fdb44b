//! Floquet multipliers of collisionless gaits under their steps table's grab rule
//! (docs/physics.md §10.1): the full-cycle Jacobian against central differences of the
//! full-cycle map, and the walker's largest multiplier against a perturbed walk.

use gaitfind_acceptance::{half_map, model};
use gaitfind_search::{
    search, Floquet, HalfMap, ModelHalfMap, Par, SearchOptions, Walk, WalkOptions,
};

const OPTS: WalkOptions = WalkOptions {
    method: gaitfind_dynamics::ode::Method::Dopri5,
    tolerance: 1e-13,
};

/// The gait of the walker's search `step`, solved by the search API from a rough start,
/// and the largest multiplier its report carries (the search's own, at tolerance 1e-12).
fn walker_search(map: &ModelHalfMap) -> (Vec<f64>, f64, String) {
    let opts = SearchOptions {
        par: Par::all(),
        ..SearchOptions::default()
    };
    let r = search(map, None, &[vec![1.38, -31.37]], &opts, &|_| {}).unwrap();
    let g = &r.solutions[0];
    let f = g
        .floquet
        .as_ref()
        .expect("a search with a steps table reports multipliers")
        .as_ref()
        .unwrap();
    (g.x.clone(), f.max_modulus(), f.rule.clone())
}

fn walker_gait(map: &ModelHalfMap) -> Vec<f64> {
    walker_search(map).0
}

/// Central differences of the cycle map at the orbit's start, step `h` per state entry,
/// and the grab times of every evaluation.
fn central(walk: &Walk<'_>, x: &[f64], y0: &[f64], h: f64) -> (Vec<f64>, Vec<f64>) {
    let (_, r) = walk.cycle_start(x, &OPTS).unwrap();
    let d = y0.len();
    let mut fd = vec![0.0; d * d];
    let mut times = Vec::new();
    for c in 0..d {
        let mut at = |s: f64| {
            let mut y = y0.to_vec();
            y[c] += s * h;
            let step = walk.cycle_step(&y, x, &OPTS).unwrap();
            times.push(step.t_impact);
            r.apply(&step.impact.state)
        };
        let (p, q) = (at(1.0), at(-1.0));
        for i in 0..d {
            fd[i * d + c] = (p[i] - q[i]) / (2.0 * h);
        }
    }
    (fd, times)
}

/// The exact cycle Jacobian at the orbit's start against central differences with one
/// Richardson extrapolation, (4 D(h/2) − D(h))/3 at h = 1e-6: entries and multipliers to
/// 1e-6 of the largest. The walker's map is smooth only within ~1e-4 of the orbit (a
/// perturbation of −1e-4 in the stance angle removes the touchdown crossing, see
/// `walker_touchdown_disappears_within_1e_4`), so its third derivative is ~1e10 and a
/// plain central difference at h = 1e-6 is off by ~4e-3 (h² P'''/6); the extrapolation
/// removes that term, leaving ~h⁴ P⁽⁵⁾ and the integration noise ~1e-13 |P| / h. Every
/// evaluation must grab within 1e-3 s of the orbit's grab (the same crossing).
fn check_against_differences(file: &str, search_name: &str, x: &[f64]) -> Floquet {
    let m = model(file);
    let map = half_map(file, &m, search_name);
    let walk = Walk::new(&map).unwrap();
    let orbit = walk.cycle_orbit(x, &OPTS).unwrap();
    let (y0, cj) = (&orbit.start, &orbit.cycle);
    let d = y0.len();
    let h = 1e-6;
    let (d1, t1) = central(&walk, x, y0, h);
    let (d2, t2) = central(&walk, x, y0, h / 2.0);
    for t in t1.iter().chain(&t2) {
        assert!(
            (t - cj.period).abs() < 1e-3,
            "{file}: a perturbed start grabs at {t} s, the orbit at {} s",
            cj.period
        );
    }
    let fd: Vec<f64> = d1
        .iter()
        .zip(&d2)
        .map(|(a, b)| (4.0 * b - a) / 3.0)
        .collect();
    let scale = cj.jacobian.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
    for (i, (a, b)) in cj.jacobian.iter().zip(&fd).enumerate() {
        assert!(
            (a - b).abs() < 1e-6 * scale,
            "{file}: entry ({}, {}): exact {a} vs central {b} (largest entry {scale})",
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
    // The refined start lies on the orbit: the cycle maps it to itself (angles modulo 2π).
    assert!(
        orbit.closure_after < 1e-11,
        "{file}: closure error {} after Newton ({} before)",
        orbit.closure_after,
        orbit.closure_before
    );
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
    let (x, reported, rule) = walker_search(&map);
    let f = check_against_differences("walker", "step", &x);
    // The hook and the search's report give the same numbers (they walk at tolerance
    // 1e-12, the test at 1e-13), under the rule of the steps table.
    let hook = map.floquet(&x, &mut map.workspace()).unwrap().unwrap();
    assert!((hook.max_modulus() - f.max_modulus()).abs() < 1e-6 * f.max_modulus());
    assert!((reported - f.max_modulus()).abs() < 1e-6 * f.max_modulus());
    assert!(
        rule.contains("`vy_{next}`") && rule.contains("armed 0.45 s"),
        "{rule}"
    );
    // A 1e-10 perturbation of the orbit's start along the dominant direction grows in each
    // of the first three steps by |λ|max to 10 %, and by the linearised cycle's prediction
    // for that perturbation, |DP^k δ| / |DP^(k−1) δ|, to 1 %.
    let walk = Walk::new(&map).unwrap();
    let orbit = walk.cycle_orbit(&x, &OPTS).unwrap();
    let g = walk
        .perturbation_growth(&x, &orbit, 3, 1e-10, &OPTS)
        .unwrap();
    let lam = f.max_modulus();
    for k in 0..3 {
        assert!(
            (g.measured[k] - lam).abs() < 0.1 * lam,
            "walker: measured growth per step {:?} vs |λ|max {lam} ({:?})",
            g.measured,
            f.multipliers
        );
        assert!(
            (g.measured[k] - g.predicted[k]).abs() < 0.01 * g.predicted[k],
            "walker: measured growth per step {:?} vs linearised {:?}",
            g.measured,
            g.predicted
        );
    }
}

/// Why the check above steps by 1e-6 and not 1e-4: the walker's touchdown (the swing
/// foot's lowest point after 0.45 s) is a crossing that a perturbation of −1e-4 in the
/// stance angle removes, so the walk grabs at a later lowest point, 0.4 s on: the cycle map
/// jumps there.
#[test]
fn walker_touchdown_disappears_within_1e_4() {
    let m = model("walker");
    let map = half_map("walker", &m, "step");
    let x = walker_gait(&map);
    let walk = Walk::new(&map).unwrap();
    let orbit = walk.cycle_orbit(&x, &OPTS).unwrap();
    let t = |s: f64| {
        let mut y = orbit.start.clone();
        y[0] += s;
        walk.cycle_step(&y, &x, &OPTS).unwrap().t_impact
    };
    let t0 = orbit.cycle.period;
    assert!((t(-1e-6) - t0).abs() < 1e-4, "{} vs {t0}", t(-1e-6));
    assert!(t(-1e-4) > t0 + 0.3, "{} vs {t0}", t(-1e-4));
}
