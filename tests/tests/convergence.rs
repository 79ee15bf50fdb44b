//! The convergence test and the trivial solutions, through the public API from the model
//! files: a gait whose first re-solve agrees in fewer digits than asked for is re-solved at
//! tighter tolerances until it does; a model at rest is a root of its half-map but not a
//! gait, and is labelled and listed last.

use gaitfind_acceptance::{half_map, model};
use gaitfind_dynamics::ode::Method;
use gaitfind_search::{search, GaitReport, SearchOptions, Travel, TIGHTEST_TOLERANCE};

/// The gallery's start of the five-link ricochetal gait at 22.3° (locked-elbow rates).
const FIVE_LINK_START: [f64; 5] = [10.10, 10.10, 1.82, 1.82, -8.63];

fn solve(file: &str, search_name: &str, starts: &[&[f64]], target_digits: f64) -> Vec<GaitReport> {
    solve_with(file, search_name, None, starts, target_digits)
}

/// [`solve`] with the integrator `method` instead of the search's default.
fn solve_with(
    file: &str,
    search_name: &str,
    method: Option<Method>,
    starts: &[&[f64]],
    target_digits: f64,
) -> Vec<GaitReport> {
    let m = model(file);
    let mut map = half_map(file, &m, search_name);
    if let Some(method) = method {
        map = map.with_method(method);
    }
    let opts = SearchOptions {
        target_digits,
        ..SearchOptions::default()
    };
    let starts: Vec<Vec<f64>> = starts.iter().map(|s| s.to_vec()).collect();
    search(&map, None, &starts, &opts, &|_| {})
        .unwrap()
        .solutions
}

fn relative_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(u, v)| (u - v).abs() / u.abs().max(1.0))
        .fold(0.0, f64::max)
}

#[test]
fn five_link_gait_is_re_solved_until_nine_digits_agree() {
    // With DOPRI5 at the search's tolerance (1e-10) one re-solve agrees in fewer than 9
    // digits (DOP853, the default at 1e-10, reaches 9 at once: the last assertion).
    let dopri5 = Some(Method::Dopri5);
    let solve =
        |file, name, starts: &[&[f64]], digits| solve_with(file, name, dopri5, starts, digits);
    let once = solve("five_link", "ricochet", &[&FIVE_LINK_START], 0.0);
    assert_eq!(once.len(), 1);
    let once = &once[0];
    assert!(
        once.digits < 9.0 && once.solve_tolerance == 1e-10,
        "{} digits at tol {:e}",
        once.digits,
        once.solve_tolerance
    );
    // The default target (9 digits) tightens the tolerance until 9 digits agree.
    assert_eq!(SearchOptions::default().target_digits, 9.0);
    let nine = &solve("five_link", "ricochet", &[&FIVE_LINK_START], 9.0)[0];
    assert!(
        nine.digits >= 9.0 && nine.solve_tolerance < 1e-10 && nine.solve_tolerance >= 1e-12,
        "{} digits at tol {:e}",
        nine.digits,
        nine.solve_tolerance
    );
    assert!(nine.converged && nine.residual_norm < 1e-12, "{nine:?}");
    // The same gait: the first solution was as far from it as its digits said.
    let d = relative_difference(&once.x, &nine.x);
    assert!(
        d > 0.0 && d < 10f64.powf(-once.digits + 0.5),
        "moved by {d:e}, {} digits",
        once.digits
    );
    assert!((nine.half_period - once.half_period).abs() < 1e-6);
    // A target no tolerance reaches stops at the tightest one, with the best solution.
    let all = &solve("five_link", "ricochet", &[&FIVE_LINK_START], 16.0)[0];
    assert!(
        all.digits >= nine.digits
            && all.digits < 16.0
            && all.solve_tolerance <= nine.solve_tolerance
            && all.solve_tolerance >= TIGHTEST_TOLERANCE,
        "{} digits at tol {:e}",
        all.digits,
        all.solve_tolerance
    );
    let default = &solve_with("five_link", "ricochet", None, &[&FIVE_LINK_START], 9.0)[0];
    assert!(
        default.digits >= 9.0 && default.solve_tolerance == 1e-10,
        "DOP853: {} digits at tol {:e}",
        default.digits,
        default.solve_tolerance
    );
    // Two solutions of 9 digits each: the same gait to about 1e-9.
    let d = relative_difference(&default.x, &nine.x);
    assert!(d < 1e-8, "DOP853 and DOPRI5 differ by {d:e}");
}

#[test]
fn walker_rest_state_is_labelled_trivial_and_listed_last() {
    // From this grid seed of the default scan Newton walks to phi ≈ 1e-11, w_t ≈ 1e-10:
    // the walker standing upright with its legs together, at rest.
    let rest_seed = [0.5025641025641026, -10.365168539325843];
    let gait_start = [1.38, -31.37];
    let sols = solve("walker", "step", &[&rest_seed, &gait_start], 9.0);
    assert_eq!(sols.len(), 2, "{sols:?}");
    let (gait, rest) = (&sols[0], &sols[1]);
    assert!(rest.trivial, "{rest:?}");
    assert!(
        rest.x[0].abs() < 1e-9 && rest.x[1].abs() < 1e-9,
        "{:?}",
        rest.x
    );
    assert_eq!(rest.travel, Some(Travel::Returns));
    // Listed after the gait although its energy is lower.
    assert!(rest.energy < gait.energy);
    assert!(!gait.trivial, "{gait:?}");
    assert!((gait.x[0] - 1.38036604275784).abs() < 1e-9, "{:?}", gait.x);
}

#[test]
fn no_gallery_gait_is_trivial() {
    for (file, search_name, start) in [
        ("two_link", "k1", &[1.6, 11.7][..]),
        ("three_link", "ricochet", &[9.99, 3.50, -6.92]),
        ("five_link", "ricochet", &FIVE_LINK_START),
        ("rimless_wheel", "transfer", &[-10.2]),
        ("walker", "step", &[1.38, -31.37]),
    ] {
        let sols = solve(file, search_name, &[start], 9.0);
        assert_eq!(sols.len(), 1, "{file}.{search_name}");
        let s = &sols[0];
        assert!(!s.trivial, "{file}.{search_name}: {s:?}");
        assert!(s.digits >= 9.0, "{file}.{search_name}: {} digits", s.digits);
    }
}

#[test]
fn a_re_solved_gait_is_still_reported_travelling_forward() {
    // With DOPRI5, Newton from this start reaches the backward image of a k = 5 gait with
    // 8.9 digits at 1e-10; the convergence test re-solves it at 1e-11 (10 digits). Its
    // mirror image must then be solved at 1e-11 too: at 1e-10 Newton stalls at
    // |r| = 1.1e-12 from there, and the backward image would be reported. (DOP853, the
    // default at 1e-10, has 9 digits at once, so the test names DOPRI5.)
    let sols = solve_with(
        "two_link",
        "k5",
        Some(Method::Dopri5),
        &[&[-7.43, 2.46]],
        9.0,
    );
    assert_eq!(sols.len(), 1, "{sols:?}");
    let s = &sols[0];
    assert_eq!(s.travel, Some(Travel::Forward), "{s:?}");
    assert!(s.x[0] > 0.0, "{:?}", s.x);
    assert!(
        s.digits >= 9.0 && s.solve_tolerance < 1e-10,
        "{} digits at tol {:e}",
        s.digits,
        s.solve_tolerance
    );
}
