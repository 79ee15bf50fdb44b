//! Reference test: the Arenstorf orbit (docs/physics.md §7), Hairer's standard non-stiff problem.
//!
//! Source: E. Hairer, S. P. Nørsett, G. Wanner, *Solving ODEs I*, 2nd ed., sec. II.0 and
//! II.10, and the driver `dr_dopri5.f` distributed with `dopri5.f`, whose published run at
//! `rtol = atol = 1e-7` reports `fcn = 1442, step = 240, accpt = 216, rejct = 22` and
//! `y(T) = (0.9940021016, 0.8911185692e-5)`. Matching those counters exactly shows that step
//! control, error norm, initial step and counting are those of `dopri5.f`.

use gaitfind_dynamics::ode::{
    Dop853, DormandPrince45, OdeSystem, RhsError, Stats, StepOptions, Stop,
};

const MU: f64 = 0.012277471;
#[allow(clippy::excessive_precision)] // all digits of docs/physics.md §7
const PERIOD: f64 = 17.065_216_560_157_962_558_891_720_624_9;
#[allow(clippy::excessive_precision)] // all digits of docs/physics.md §7
const Y0: [f64; 4] = [0.994, 0.0, 0.0, -2.001_585_106_379_082_522_405_378_622_24];

/// Restricted three-body problem in rotating coordinates, state (y1, y2, y1', y2').
struct Arenstorf;

impl OdeSystem for Arenstorf {
    fn dim(&self) -> usize {
        4
    }

    fn rhs(&mut self, _t: f64, y: &[f64], dydt: &mut [f64]) -> Result<(), RhsError> {
        let mu1 = 1.0 - MU;
        let r1 = (y[0] + MU).powi(2) + y[1] * y[1];
        let r2 = (y[0] - mu1).powi(2) + y[1] * y[1];
        let d1 = r1 * r1.sqrt();
        let d2 = r2 * r2.sqrt();
        dydt[0] = y[2];
        dydt[1] = y[3];
        dydt[2] = y[0] + 2.0 * y[3] - mu1 * (y[0] + MU) / d1 - MU * (y[0] - mu1) / d2;
        dydt[3] = y[1] - 2.0 * y[2] - mu1 * y[1] / d1 - MU * y[1] / d2;
        Ok(())
    }
}

fn run_dopri5(tol: f64) -> (Stats, [f64; 4]) {
    let mut s = DormandPrince45::new(4, StepOptions::new(tol, tol)).expect("valid options");
    s.reset(0.0, &Y0).expect("valid initial state");
    let stop = s
        .integrate(&mut Arenstorf, &mut (), PERIOD, &mut ())
        .expect("integration succeeds");
    assert_eq!(stop, Stop::Reached { t: PERIOD });
    let (t, y) = s.state();
    assert_eq!(t, PERIOD);
    (s.stats(), y.try_into().expect("dim 4"))
}

fn run_dop853(tol: f64) -> (Stats, [f64; 4]) {
    let mut s = Dop853::new(4, StepOptions::new(tol, tol)).expect("valid options");
    s.reset(0.0, &Y0).expect("valid initial state");
    let stop = s
        .integrate(&mut Arenstorf, &mut (), PERIOD, &mut ())
        .expect("integration succeeds");
    assert_eq!(stop, Stop::Reached { t: PERIOD });
    (s.stats(), s.state().1.try_into().expect("dim 4"))
}

/// Euclidean distance of the state after one period from the initial state (the orbit
/// closes, so this is the global error).
fn period_error(y: &[f64; 4]) -> f64 {
    y.iter()
        .zip(Y0)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt()
}

/// Largest component of the state error after one period.
fn max_error(y: &[f64; 4]) -> f64 {
    y.iter()
        .zip(Y0)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

#[test]
fn dopri5_arenstorf_1e7_matches_dopri5_f() {
    let (st, y) = run_dopri5(1e-7);
    eprintln!("DOPRI5 1e-7: {st:?}, error {:.3e}", period_error(&y));
    assert_eq!(st.n_rhs, 1442, "dopri5.f: fcn = 1442 ({st:?})");
    assert_eq!(st.n_steps, 240, "dopri5.f: step = 240 ({st:?})");
    assert_eq!(st.n_accepted, 216, "dopri5.f: accpt = 216 ({st:?})");
    assert_eq!(st.n_rejected, 22, "dopri5.f: rejct = 22 ({st:?})");
    assert!(
        (y[0] - 0.9940021016).abs() < 1e-6,
        "y1(T) = {} must be within 1e-6 of 0.9940021016",
        y[0]
    );
    assert!(
        (y[1] - 0.8911185692e-5).abs() < 1e-6,
        "y2(T) = {} must be within 1e-6 of 0.8911185692e-5",
        y[1]
    );
    // Hairer prints 10 significant digits; we agree with them far beyond 1e-6.
    assert!(
        (y[0] - 0.9940021016).abs() < 1e-9,
        "y1(T) = {} should agree with dopri5.f to 1e-9",
        y[0]
    );
    assert!(
        (y[1] - 0.8911185692e-5).abs() < 1e-12,
        "y2(T) = {} should agree with dopri5.f to 1e-12",
        y[1]
    );
}

#[test]
fn dopri5_arenstorf_1e10_counts() {
    let (st, y) = run_dopri5(1e-10);
    eprintln!("DOPRI5 1e-10: {st:?}, error {:.3e}", period_error(&y));
    assert_eq!(
        st.n_rhs, 5060,
        "docs/physics.md §7: 5060 evaluations at 1e-10 ({st:?})"
    );
    assert_eq!(
        st.n_steps, 843,
        "docs/physics.md §7: 843 steps at 1e-10 ({st:?})"
    );
}

#[test]
fn dopri5_arenstorf_1e12_counts() {
    let (st, y) = run_dopri5(1e-12);
    let err = period_error(&y);
    eprintln!("DOPRI5 1e-12: {st:?}, error {err:.3e}");
    assert_eq!(
        st.n_rhs, 12692,
        "docs/physics.md §7: 12692 evaluations at 1e-12 ({st:?})"
    );
}

#[test]
fn dop853_arenstorf_1e12_closes_orbit() {
    let (st, y) = run_dop853(1e-12);
    let err_max = max_error(&y);
    eprintln!(
        "DOP853 1e-12: {st:?}, error max {err_max:.3e}, euclidean {:.3e}",
        period_error(&y)
    );
    assert!(
        err_max < 1e-9,
        "max-norm state error after one period = {err_max:.3e} must be < 1e-9 (docs/physics.md §7: about 8e-10)"
    );
    // dop853.f without dense output counts 2 + 11 per attempted step + 1 per accepted step
    // (docs/physics.md §7: about 4249); our dense output adds 3 calls per accepted step.
    let without_dense = 2 + 11 * st.n_steps + st.n_accepted;
    assert_eq!(
        without_dense, 4249,
        "dop853.f count without dense output ({st:?})"
    );
    assert_eq!(
        st.n_rhs,
        without_dense + 3 * st.n_accepted,
        "dense output costs 3 per step"
    );
}

#[test]
fn stepping_by_hand_matches_integrate_bitwise() {
    let (st, y) = run_dopri5(1e-7);
    let mut s = DormandPrince45::new(4, StepOptions::new(1e-7, 1e-7)).expect("valid options");
    s.reset(0.0, &Y0).expect("valid initial state");
    while s.state().0 < PERIOD {
        s.step(&mut Arenstorf, PERIOD).expect("step succeeds");
    }
    assert_eq!(s.stats(), st);
    let y_step: [f64; 4] = s.state().1.try_into().expect("dim 4");
    assert_eq!(y_step.map(f64::to_bits), y.map(f64::to_bits));
}
