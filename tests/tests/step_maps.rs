//! Step maps of walkers on a slope (docs/physics.md, step maps): the reference fixed points
//! and multipliers from the model files, the variational step-map Jacobian against central
//! differences, and Newton's quadratic convergence on it.

use gaitfind_acceptance::{half_map, model};
use gaitfind_search::{
    default_grid, search, BifurcationKind, Continuation, ContinuationStop, HalfMap, ModelHalfMap,
    Par, SearchOptions, Stability,
};

fn options() -> SearchOptions {
    SearchOptions {
        par: Par::Seq,
        ..SearchOptions::default()
    }
}

/// The step map of `models/NAME.toml`, search `search`.
fn step_map(name: &str, search: &str) -> ModelHalfMap {
    let m = model(name);
    let map = half_map(name, &m, search);
    assert!(map.is_step_map(), "{name}: a step map");
    map
}

/// The solutions of a search from the file's default grid.
fn scan(map: &ModelHalfMap) -> Vec<gaitfind_search::GaitReport> {
    let grid = default_grid(map, None).expect("grid");
    search(map, Some(&grid), &[], &options(), &|_| {})
        .expect("search")
        .solutions
}

fn print_multipliers(what: &str, g: &gaitfind_search::GaitReport) {
    let f = g
        .floquet
        .as_ref()
        .expect("a step map")
        .as_ref()
        .expect("multipliers");
    for m in &f.multipliers {
        println!(
            "{what}: multiplier {:+.12} {:+.12}i  |λ| = {:.12}",
            m.re,
            m.im,
            m.modulus()
        );
    }
}

#[test]
fn rimless_wheel_fixed_point_step_time_and_multiplier() {
    let map = step_map("rimless_wheel_slope", "roll");
    let sols = scan(&map);
    let gaits: Vec<_> = sols
        .iter()
        .filter(|s| s.step.as_ref().is_some_and(|s| s.refused.is_none()))
        .collect();
    assert_eq!(gaits.len(), 1, "one rolling gait: {sols:#?}");
    let g = gaits[0];
    // Tolerances: ω⁺ to 1e-9 rad/s, ω⁻ to 1e-9, step time to 1e-9 s, r² to 1e-8.
    let w_plus = g.x[0];
    let w_minus = -g.end_state[1];
    let st = g.step.as_ref().unwrap();
    println!(
        "ω⁺ = {w_plus:.15}, ω⁻ = {w_minus:.15}, step time {:.12} s",
        st.step_time
    );
    assert!((w_plus - 1.243478318288417).abs() < 1e-9, "ω⁺ = {w_plus}");
    assert!((w_minus - 1.724528516514676).abs() < 1e-9, "ω⁻ = {w_minus}");
    assert!(
        (st.step_time - 0.728206310523).abs() < 1e-9,
        "T = {}",
        st.step_time
    );
    // r = (I + m l² cos 2α) / (I + m l²), α = π/8.
    let r = (0.05 + (std::f64::consts::PI / 4.0).cos()) / 1.05;
    print_multipliers("rimless wheel", g);
    let f = g.floquet.as_ref().unwrap().as_ref().unwrap();
    assert_eq!(f.multipliers.len(), 1);
    assert!(
        (f.multipliers[0].re - r * r).abs() < 1e-8,
        "{:?} vs r² = {}",
        f.multipliers,
        r * r
    );
    assert!((r * r - 0.519918982420549).abs() < 1e-14);
    assert_eq!(f.stability(1e-6), Stability::Stable);
    assert!(st.impact.normal_impulse() > 0.0 && st.impact.release_normal_velocity() > 0.0);
}

/// The long-period gait of the simplest walker from the file's grid: the stable one.
fn simplest_walker_long_period_gait(map: &ModelHalfMap) -> gaitfind_search::GaitReport {
    let sols = scan(map);
    sols.into_iter()
        .find(|s| {
            s.floquet
                .as_ref()
                .and_then(|f| f.as_ref().ok())
                .is_some_and(|f| f.stability(1e-6) == Stability::Stable)
        })
        .expect("a stable gait on the file's grid")
}

#[test]
fn simplest_walker_reproduces_the_published_long_period_gait() {
    // From the file's grid (21 × 21 × 5), as `gaitfind search models/simplest_walker.toml`.
    let map = step_map("simplest_walker", "gait");
    let g = simplest_walker_long_period_gait(&map);
    println!(
        "simplest walker: θ = {:.14}, θ̇ = {:.14}, swing rate {:.14}, step time {:.9}",
        g.x[0], g.x[1], g.x[2], g.half_period
    );
    print_multipliers("simplest walker", &g);
    // Tolerance 1e-6 on θ, θ̇ and the step time (β = 1e-9 in the file moves the fixed point
    // by about 0.15 β from the published β → 0 values; measured: 6e-11, 2e-10, 6e-8).
    assert!((g.x[0] - 0.20031090049483).abs() < 1e-6, "θ = {}", g.x[0]);
    assert!((g.x[1] + 0.19983247291764).abs() < 1e-6, "θ̇ = {}", g.x[1]);
    assert!(
        (g.half_period - 3.8824637).abs() < 1e-6,
        "T = {}",
        g.half_period
    );
    // The swing rate just after heel strike is the impact's: θ̇ cos 2θ in the β → 0 limit
    // (tolerance 1e-6, as above).
    assert!(
        (g.x[2] - g.x[1] * (2.0 * g.x[0]).cos()).abs() < 1e-6,
        "{:?}",
        g.x
    );
    assert!(g.step.as_ref().unwrap().refused.is_none());
    // Multipliers: a complex pair of modulus 0.589 (measured −0.1901 ± 0.5576i) and one of
    // order β (the swing rate after the impact hardly depends on the one before).
    let f = g.floquet.as_ref().unwrap().as_ref().unwrap();
    assert_eq!(f.multipliers.len(), 3);
    let m = &f.multipliers;
    assert!(
        (m[0].modulus() - 0.5891).abs() < 1e-3 && m[0].im.abs() > 0.5,
        "{m:?}"
    );
    assert!(m[2].modulus() < 1e-6, "{m:?}");
}

#[test]
fn simplest_walker_loses_stability_by_period_doubling() {
    // Continuation of the long-period gait in the slope from 0.009 to 0.02, as `gaitfind
    // continue models/simplest_walker.toml --param gamma --from 0.009 --to 0.02`.
    let map = step_map("simplest_walker", "gait");
    let g = simplest_walker_long_period_gait(&map);
    let branch = Continuation::new(0.009, 0.02)
        .run(&|p| map.at_parameter("gamma", p), &g.x, &mut |_| {
            std::ops::ControlFlow::Continue(())
        })
        .expect("continuation");
    assert_eq!(branch.stop, ContinuationStop::Reached, "{:?}", branch.stop);
    for b in &branch.bifurcations {
        println!(
            "simplest walker: {} at gamma = {:.12} (bracket {:?}), multipliers {:?}",
            b.kind.as_str(),
            b.p,
            b.bracket,
            b.floquet.multipliers
        );
    }
    assert_eq!(branch.bifurcations.len(), 1, "{:?}", branch.bifurcations);
    let b = &branch.bifurcations[0];
    assert_eq!(b.kind, BifurcationKind::PeriodDoubling);
    assert!(b.located && b.unstable == (0, 1), "{b:?}");
    // Measured: gamma = 0.015088437629, multiplier −0.99999999991 (bracket 9e-12 wide).
    // Tolerances: 1e-8 on gamma and 1e-6 on the multiplier (the corrector solves to
    // ‖r‖ < 1e-10 at an integrator tolerance of 1e-10).
    assert!((b.p - 0.015088437629).abs() < 1e-8, "gamma = {}", b.p);
    let lam = &b.floquet.multipliers[0];
    assert!(
        (lam.re + 1.0).abs() < 1e-6 && lam.im == 0.0,
        "{:?}",
        b.floquet.multipliers
    );
}

#[test]
fn compass_gait_period_one_gait_is_stable() {
    let map = step_map("compass_gait", "gait");
    let sols = scan(&map);
    let gaits: Vec<_> = sols
        .iter()
        .filter(|s| s.step.as_ref().is_some_and(|s| s.refused.is_none()))
        .collect();
    assert!(!gaits.is_empty(), "{sols:#?}");
    for g in &gaits {
        println!(
            "compass gait: x = {:?}, step time {:.9}",
            g.x, g.half_period
        );
        print_multipliers("compass gait", g);
    }
    let stable = gaits.iter().filter(|g| {
        g.floquet
            .as_ref()
            .unwrap()
            .as_ref()
            .unwrap()
            .stability(1e-6)
            == Stability::Stable
    });
    assert_eq!(stable.count(), 1, "the period-one gait is stable");
}

/// Central differences of `map`'s residuals at `x`, column by column (h = 1e-6).
fn central_jacobian(map: &ModelHalfMap, x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let mut ws = map.workspace();
    let mut jac = vec![0.0; n * n];
    for c in 0..n {
        let h = 1e-6;
        let (mut a, mut b) = (x.to_vec(), x.to_vec());
        a[c] += h;
        b[c] -= h;
        let (mut ra, mut rb) = (vec![0.0; n], vec![0.0; n]);
        map.eval(&a, &mut ra, &mut ws).unwrap();
        map.eval(&b, &mut rb, &mut ws).unwrap();
        for i in 0..n {
            jac[i * n + c] = (ra[i] - rb[i]) / (2.0 * h);
        }
    }
    jac
}

#[test]
fn variational_step_map_jacobian_agrees_with_central_differences() {
    for (name, search, x) in [
        ("rimless_wheel_slope", "roll", vec![1.3]),
        ("compass_gait", "gait", vec![0.27, -1.09, -0.38]),
        ("simplest_walker", "gait", vec![0.2, -0.2, -0.184]),
    ] {
        let map = step_map(name, search).with_tolerance(1e-12);
        let n = x.len();
        let (mut r, mut jac) = (vec![0.0; n], vec![0.0; n * n]);
        map.eval_jacobian(&x, &mut r, &mut jac, &mut map.workspace())
            .unwrap();
        let fd = central_jacobian(&map, &x);
        let scale = fd.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let err = jac
            .iter()
            .zip(&fd)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        println!("{name}: |J - J_fd| = {err:.2e} (largest entry {scale:.2e})");
        // Tolerance: 1e-6 of the largest entry (central differences with h = 1e-6 at an
        // integrator tolerance of 1e-12).
        assert!(err < 1e-6 * scale, "{name}: {jac:?} vs {fd:?}");
    }
}

/// Solves the n×n system `a z = b` (row-major, partial pivoting).
fn solve(mut a: Vec<f64>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for k in 0..n {
        let p = (k..n)
            .max_by(|&i, &j| a[i * n + k].abs().total_cmp(&a[j * n + k].abs()))
            .unwrap();
        for c in 0..n {
            a.swap(k * n + c, p * n + c);
        }
        b.swap(k, p);
        for i in k + 1..n {
            let f = a[i * n + k] / a[k * n + k];
            for c in k..n {
                a[i * n + c] -= f * a[k * n + c];
            }
            b[i] -= f * b[k];
        }
    }
    let mut z = vec![0.0; n];
    for k in (0..n).rev() {
        let s: f64 = (k + 1..n).map(|c| a[k * n + c] * z[c]).sum();
        z[k] = (b[k] - s) / a[k * n + k];
    }
    z
}

#[test]
fn newton_on_the_step_map_converges_quadratically() {
    // Offsets: 0.002 for the compass gait, 0.001 for the simplest walker (whose fixed point
    // is within 0.006 of the states whose stance leg falls back before the vertical).
    for (name, off) in [("compass_gait", 0.002), ("simplest_walker", 0.001)] {
        println!("{name}:");
        let map = step_map(name, "gait").with_tolerance(1e-13);
        // Start from a point a little off the first gait found by the scan.
        let sols = scan(&step_map(name, "gait"));
        let g = sols.first().expect("a gait");
        let mut x: Vec<f64> = g.x.iter().map(|v| v + off).collect();
        let n = x.len();
        let mut ws = map.workspace();
        let mut norms = Vec::new();
        for _ in 0..8 {
            let (mut r, mut jac) = (vec![0.0; n], vec![0.0; n * n]);
            map.eval_jacobian(&x, &mut r, &mut jac, &mut ws).unwrap();
            let norm = r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            println!("newton: |r| = {norm:.3e}");
            norms.push(norm);
            if norm < 1e-12 {
                break;
            }
            let dx = solve(jac, r.iter().map(|v| -v).collect());
            x.iter_mut().zip(dx).for_each(|(v, d)| *v += d);
        }
        // Roughly squaring: while the residual is above rounding (1e-10), each is at most
        // 50 × the square of the one before (and the iteration reaches 1e-10).
        assert!(*norms.last().unwrap() < 1e-10, "{norms:?}");
        let mut squared = 0;
        for w in norms.windows(2) {
            if w[1] > 1e-10 {
                assert!(w[1] < 50.0 * w[0] * w[0], "not quadratic: {norms:?}");
                squared += 1;
            }
        }
        assert!(squared >= 1, "at least one step measured: {norms:?}");
    }
}
