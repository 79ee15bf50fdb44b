//! Solver options: what every method shares ([`StepOptions`]: tolerances, step bounds, step
//! limit) and what only one method has ([`DopriConfig`] for the explicit pairs,
//! [`Radau5Config`] for the implicit Radau IIA), the split diffsol makes between its
//! `OdeSolverOptions` and the per-method configurations.
//!
//! Each method takes the shared options in `new()` and its defaults for the rest, which are
//! those of Hairer's Fortran codes; `with_config()` replaces the defaults. Validation happens
//! in `new()`, `with_config()` and `set_tolerances()`.

use super::error::IntegrateError;

/// Error tolerances: a component `i` of the local error is measured against
/// `abs_tol_i + rel_tol·max(|y_i(old)|, |y_i(new)|)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance (dimensionless); must be finite and `> 0`.
    pub rel_tol: f64,
    /// Absolute tolerance, in the units of each state component; finite and `≥ 0`.
    pub abs_tol: AbsTol,
}

impl Tolerances {
    /// Scalar relative and absolute tolerances.
    #[must_use]
    pub fn scalar(rel_tol: f64, abs_tol: f64) -> Self {
        Self {
            rel_tol,
            abs_tol: AbsTol::Scalar(abs_tol),
        }
    }

    /// A relative tolerance with one absolute tolerance per state component (angles and
    /// rates have different scales).
    #[must_use]
    pub fn per_component(rel_tol: f64, abs_tol: Vec<f64>) -> Self {
        Self {
            rel_tol,
            abs_tol: AbsTol::PerComponent(abs_tol),
        }
    }
}

/// Absolute tolerance, one value for all components or one per component.
#[derive(Debug, Clone, PartialEq)]
pub enum AbsTol {
    /// The same absolute tolerance for every component.
    Scalar(f64),
    /// One absolute tolerance per component; the length must equal the system dimension.
    PerComponent(Vec<f64>),
}

/// Options shared by every solver (the tolerances and the `WORK`/`IWORK` step bounds common
/// to `dopri5.f`, `dop853.f` and `radau5.f`).
///
/// Build with [`StepOptions::new`], then adjust fields.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOptions {
    /// Error tolerances.
    pub tol: Tolerances,
    /// Initial step size (s); `None` (default) selects it with Hairer's `HINIT` heuristic
    /// (where `radau5.f` starts with `1e-6`). Must be finite and `> 0` when given.
    pub initial_step: Option<f64>,
    /// Largest step size (s); `None` (default) means `|t_end − t0|`, with `t0` the time of the
    /// last `reset` and `t_end` the end time of the current call. Finite and `> 0` when given.
    pub max_step: Option<f64>,
    /// Largest number of attempted steps since the last `reset` (default 100 000, `≥ 1`).
    pub max_steps: usize,
}

impl StepOptions {
    /// Scalar tolerances `rtol` (dimensionless) and `atol` (state units), automatic initial
    /// step, `max_step = |t_end − t0|`, 100 000 steps.
    #[must_use]
    pub fn new(rtol: f64, atol: f64) -> Self {
        Self {
            tol: Tolerances::scalar(rtol, atol),
            initial_step: None,
            max_step: None,
            max_steps: 100_000,
        }
    }

    /// Checks the options for a system of dimension `dim`.
    pub(crate) fn validate(&self, dim: usize) -> Result<(), IntegrateError> {
        validate_tolerances(&self.tol, dim)?;
        let pos = |h: Option<f64>| match h {
            None => true,
            Some(h) => h.is_finite() && h > 0.0,
        };
        if !pos(self.initial_step) {
            return Err(bad("initial_step must be finite and > 0"));
        }
        if !pos(self.max_step) {
            return Err(bad("max_step must be finite and > 0"));
        }
        if self.max_steps == 0 {
            return Err(bad("max_steps must be >= 1"));
        }
        Ok(())
    }
}

impl Default for StepOptions {
    /// [`StepOptions::new`] with `rtol = atol = 1e-6`.
    fn default() -> Self {
        Self::new(1e-6, 1e-6)
    }
}

/// The step-size controller of the explicit Dormand–Prince pairs (the `WORK(2..5)` parameters
/// of `dopri5.f`/`dop853.f`).
///
/// Build with [`DopriConfig::dopri5`] or [`DopriConfig::dop853`] to get Hairer's defaults,
/// then adjust fields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DopriConfig {
    /// Safety factor applied to the optimal step ratio, in `(0, 1)` (default 0.9).
    pub safety: f64,
    /// Smallest allowed ratio `h_new/h`, in `(0, 1]` (default 0.2 for DOPRI5, 1/3 for DOP853).
    pub fac_min: f64,
    /// Largest allowed ratio `h_new/h`, `≥ 1` (default 10 for DOPRI5, 6 for DOP853).
    pub fac_max: f64,
    /// Exponent of the Lund (PI) stabilisation, in `[0, 0.2]` (default 0.04 for DOPRI5, 0 for
    /// DOP853).
    pub beta: f64,
}

impl DopriConfig {
    /// Hairer's `dopri5.f` defaults: safety 0.9, step ratio in `[0.2, 10]`, β = 0.04.
    #[must_use]
    pub fn dopri5() -> Self {
        Self {
            safety: 0.9,
            fac_min: 0.2,
            fac_max: 10.0,
            beta: 0.04,
        }
    }

    /// Hairer's `dop853.f` defaults: safety 0.9, step ratio in `[1/3, 6]`, no PI term
    /// (β = 0).
    #[must_use]
    pub fn dop853() -> Self {
        Self {
            safety: 0.9,
            fac_min: 1.0 / 3.0,
            fac_max: 6.0,
            beta: 0.0,
        }
    }

    /// Checks the configuration.
    pub(crate) fn validate(&self) -> Result<(), IntegrateError> {
        validate_step_factors(self.safety, self.fac_min, self.fac_max)?;
        if !(self.beta >= 0.0 && self.beta <= 0.2) {
            return Err(bad("beta must lie in [0, 0.2]"));
        }
        Ok(())
    }
}

/// The configuration of [`Radau5`](crate::ode::Radau5): its step-size controller and the
/// limits of its simplified Newton iteration and of the reuse of Jacobians and
/// factorisations (the `IWORK`/`WORK` parameters of `radau5.f` that it has and the pairs
/// don't).
///
/// [`Radau5Config::default`] gives `radau5.f`'s defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Radau5Config {
    /// Safety factor applied to the optimal step ratio, in `(0, 1)` (default 0.9,
    /// `WORK(2)`).
    pub safety: f64,
    /// Smallest allowed ratio `h_new/h`, in `(0, 1]` (default 0.2, `1/WORK(8)`).
    pub fac_min: f64,
    /// Largest allowed ratio `h_new/h`, `≥ 1` (default 8, `1/WORK(9)`).
    pub fac_max: f64,
    /// Newton iterations allowed per step, `≥ 1` (default 7, `NIT`); it also enters the
    /// step-size factor `safety·(1 + 2·NIT)/(iterations + 2·NIT)`.
    pub max_newton_iterations: usize,
    /// The Jacobian is re-evaluated after a step whose Newton contraction rate exceeded
    /// this, finite and `≥ 0` (default 0.001, `THET`; 0 re-evaluates it after every step).
    pub jacobian_rate: f64,
    /// The step size, and with it the factorised iteration matrices, is kept when the
    /// proposed `h_new/h` lies in `[keep_step.0, keep_step.1]`, with
    /// `0 < keep_step.0 ≤ 1 ≤ keep_step.1` finite (default `(1, 1.2)`, `QUOT1`, `QUOT2`).
    pub keep_step: (f64, f64),
    /// Singular iteration matrices tolerated in a row, each halving the step, before
    /// [`IntegrateError::SingularIterationMatrix`], `≥ 1` (default 5, as in `radau5.f`).
    pub max_singular: usize,
}

impl Default for Radau5Config {
    fn default() -> Self {
        Self {
            safety: 0.9,
            fac_min: 0.2,
            fac_max: 8.0,
            max_newton_iterations: 7,
            jacobian_rate: 1e-3,
            keep_step: (1.0, 1.2),
            max_singular: 5,
        }
    }
}

impl Radau5Config {
    /// Checks the configuration.
    pub(crate) fn validate(&self) -> Result<(), IntegrateError> {
        validate_step_factors(self.safety, self.fac_min, self.fac_max)?;
        if self.max_newton_iterations == 0 {
            return Err(bad("max_newton_iterations must be >= 1"));
        }
        if !(self.jacobian_rate.is_finite() && self.jacobian_rate >= 0.0) {
            return Err(bad("jacobian_rate must be finite and >= 0"));
        }
        let (lo, hi) = self.keep_step;
        if !(lo > 0.0 && lo <= 1.0 && hi >= 1.0 && hi.is_finite()) {
            return Err(bad(
                "keep_step must satisfy 0 < keep_step.0 <= 1 <= keep_step.1",
            ));
        }
        if self.max_singular == 0 {
            return Err(bad("max_singular must be >= 1"));
        }
        Ok(())
    }
}

fn bad(what: &'static str) -> IntegrateError {
    IntegrateError::InvalidTolerance { what }
}

/// Checks `tol` for a system of dimension `dim`.
pub(crate) fn validate_tolerances(tol: &Tolerances, dim: usize) -> Result<(), IntegrateError> {
    if !(tol.rel_tol.is_finite() && tol.rel_tol > 0.0) {
        return Err(bad("rel_tol must be finite and > 0"));
    }
    let ok = |a: f64| a.is_finite() && a >= 0.0;
    match &tol.abs_tol {
        AbsTol::Scalar(a) => {
            if !ok(*a) {
                return Err(bad("abs_tol must be finite and >= 0"));
            }
        }
        AbsTol::PerComponent(v) => {
            if v.len() != dim {
                return Err(bad("abs_tol length must equal the system dimension"));
            }
            if !v.iter().all(|&a| ok(a)) {
                return Err(bad("abs_tol must be finite and >= 0"));
            }
        }
    }
    Ok(())
}

/// Checks a step-size controller's safety factor and step-ratio bounds.
fn validate_step_factors(safety: f64, fac_min: f64, fac_max: f64) -> Result<(), IntegrateError> {
    if !(safety > 0.0 && safety < 1.0) {
        return Err(bad("safety must lie in (0, 1)"));
    }
    if !(fac_min > 0.0 && fac_min <= 1.0) {
        return Err(bad("fac_min must lie in (0, 1]"));
    }
    if !(fac_max >= 1.0 && fac_max.is_finite()) {
        return Err(bad("fac_max must be finite and >= 1"));
    }
    Ok(())
}

/// The absolute tolerance expanded to one value per component into `atol`.
pub(crate) fn expand_atol(abs_tol: &AbsTol, atol: &mut [f64]) {
    match abs_tol {
        AbsTol::Scalar(a) => atol.fill(*a),
        AbsTol::PerComponent(v) => atol.copy_from_slice(v),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_defaults_match_hairer() {
        let o = StepOptions::new(1e-7, 1e-8);
        assert_eq!(o.max_steps, 100_000);
        assert_eq!((o.initial_step, o.max_step), (None, None));
        assert_eq!(o.tol, Tolerances::scalar(1e-7, 1e-8));
        let d = DopriConfig::dopri5();
        assert_eq!(
            (d.safety, d.fac_min, d.fac_max, d.beta),
            (0.9, 0.2, 10.0, 0.04)
        );
        let d = DopriConfig::dop853();
        assert_eq!(
            (d.safety, d.fac_min, d.fac_max, d.beta),
            (0.9, 1.0 / 3.0, 6.0, 0.0)
        );
        let r = Radau5Config::default();
        assert_eq!((r.safety, r.fac_min, r.fac_max), (0.9, 0.2, 8.0));
        assert_eq!(
            (
                r.max_newton_iterations,
                r.jacobian_rate,
                r.keep_step,
                r.max_singular
            ),
            (7, 1e-3, (1.0, 1.2), 5)
        );
    }

    fn rejects(r: Result<(), IntegrateError>, what: &str) {
        assert!(
            matches!(r, Err(IntegrateError::InvalidTolerance { what: w }) if w == what),
            "{r:?}, expected {what}"
        );
    }

    #[test]
    fn test_step_options_reject_bad_values() {
        let base = StepOptions::new(1e-6, 1e-6);
        assert!(base.validate(3).is_ok());
        let cases: Vec<(StepOptions, &str)> = vec![
            (
                StepOptions::new(0.0, 1e-6),
                "rel_tol must be finite and > 0",
            ),
            (
                StepOptions::new(f64::NAN, 1e-6),
                "rel_tol must be finite and > 0",
            ),
            (
                StepOptions::new(1e-6, -1.0),
                "abs_tol must be finite and >= 0",
            ),
            (
                StepOptions::new(1e-6, f64::NAN),
                "abs_tol must be finite and >= 0",
            ),
            (
                StepOptions {
                    tol: Tolerances::per_component(1e-6, vec![1e-6; 2]),
                    ..base.clone()
                },
                "abs_tol length must equal the system dimension",
            ),
            (
                StepOptions {
                    initial_step: Some(0.0),
                    ..base.clone()
                },
                "initial_step must be finite and > 0",
            ),
            (
                StepOptions {
                    max_step: Some(f64::INFINITY),
                    ..base.clone()
                },
                "max_step must be finite and > 0",
            ),
            (
                StepOptions {
                    max_steps: 0,
                    ..base.clone()
                },
                "max_steps must be >= 1",
            ),
        ];
        for (opts, what) in cases {
            rejects(opts.validate(3), what);
        }
    }

    #[test]
    fn test_method_configs_reject_bad_values() {
        let base = DopriConfig::dopri5();
        assert!(base.validate().is_ok());
        let cases: Vec<(DopriConfig, &str)> = vec![
            (
                DopriConfig {
                    safety: 1.0,
                    ..base
                },
                "safety must lie in (0, 1)",
            ),
            (
                DopriConfig {
                    fac_min: 0.0,
                    ..base
                },
                "fac_min must lie in (0, 1]",
            ),
            (
                DopriConfig {
                    fac_max: 0.5,
                    ..base
                },
                "fac_max must be finite and >= 1",
            ),
            (
                DopriConfig { beta: 0.3, ..base },
                "beta must lie in [0, 0.2]",
            ),
        ];
        for (cfg, what) in cases {
            rejects(cfg.validate(), what);
        }
        let base = Radau5Config::default();
        assert!(base.validate().is_ok());
        let cases: Vec<(Radau5Config, &str)> = vec![
            (
                Radau5Config {
                    fac_max: f64::INFINITY,
                    ..base
                },
                "fac_max must be finite and >= 1",
            ),
            (
                Radau5Config {
                    max_newton_iterations: 0,
                    ..base
                },
                "max_newton_iterations must be >= 1",
            ),
            (
                Radau5Config {
                    jacobian_rate: f64::NAN,
                    ..base
                },
                "jacobian_rate must be finite and >= 0",
            ),
            (
                Radau5Config {
                    keep_step: (1.1, 1.2),
                    ..base
                },
                "keep_step must satisfy 0 < keep_step.0 <= 1 <= keep_step.1",
            ),
            (
                Radau5Config {
                    max_singular: 0,
                    ..base
                },
                "max_singular must be >= 1",
            ),
        ];
        for (cfg, what) in cases {
            rejects(cfg.validate(), what);
        }
    }
}
