//! Half-maps whose roots and Jacobians are known in closed form, for the unit tests of
//! Newton, the scans and the de-duplication: no integration, just formulas.

use crate::halfmap::{Crossing, HalfMap, PointFailure};

/// r(x) = (x₀² − a, …, x_{n−1}² − a): roots at every sign pattern of ±√a; ∂r/∂x is
/// diagonal, 2xᵢ (singular where a coordinate is 0). Points with |xᵢ| above `fail_above`
/// fail with [`PointFailure::EventNotFound`]; with `jacobian_fails` the Jacobian is refused
/// everywhere (a tangential crossing).
pub(crate) struct Squares {
    pub(crate) n: usize,
    pub(crate) a: f64,
    pub(crate) fail_above: f64,
    pub(crate) jacobian_fails: bool,
}

impl Squares {
    /// x² − a in `n` unknowns, failing nowhere.
    pub(crate) fn new(n: usize, a: f64) -> Self {
        Self {
            n,
            a,
            fail_above: f64::INFINITY,
            jacobian_fails: false,
        }
    }
}

impl HalfMap for Squares {
    type Workspace = ();
    fn n_unknowns(&self) -> usize {
        self.n
    }
    fn n_conditions(&self) -> usize {
        self.n
    }
    fn workspace(&self) {}
    fn eval(&self, x: &[f64], r: &mut [f64], _: &mut ()) -> Result<Crossing, PointFailure> {
        if x.iter().any(|v| v.abs() > self.fail_above) {
            return Err(PointFailure::EventNotFound { t_max: 1.0 });
        }
        for (ri, xi) in r.iter_mut().zip(x) {
            *ri = xi * xi - self.a;
        }
        Ok(Crossing { t: 1.0 })
    }
    fn eval_jacobian(
        &self,
        x: &[f64],
        r: &mut [f64],
        jac: &mut [f64],
        ws: &mut (),
    ) -> Result<Crossing, PointFailure> {
        if self.jacobian_fails {
            return Err(PointFailure::TangentialCrossing { rate: 0.0 });
        }
        jac.fill(0.0);
        for i in 0..self.n {
            jac[i * self.n + i] = 2.0 * x[i];
        }
        self.eval(x, r, ws)
    }
}

/// One unknown, one condition: r(x) = `r(x)` with ∂r/∂x = `dr(x)`.
pub(crate) struct Scalar {
    pub(crate) r: fn(f64) -> f64,
    pub(crate) dr: fn(f64) -> f64,
}

/// sin x: roots at every multiple of π.
pub(crate) const SINE: Scalar = Scalar {
    r: f64::sin,
    dr: f64::cos,
};

impl HalfMap for Scalar {
    type Workspace = ();
    fn n_unknowns(&self) -> usize {
        1
    }
    fn n_conditions(&self) -> usize {
        1
    }
    fn workspace(&self) {}
    fn eval(&self, x: &[f64], r: &mut [f64], _: &mut ()) -> Result<Crossing, PointFailure> {
        r[0] = (self.r)(x[0]);
        Ok(Crossing { t: 1.0 })
    }
    fn eval_jacobian(
        &self,
        x: &[f64],
        r: &mut [f64],
        jac: &mut [f64],
        ws: &mut (),
    ) -> Result<Crossing, PointFailure> {
        jac[0] = (self.dr)(x[0]);
        self.eval(x, r, ws)
    }
}
