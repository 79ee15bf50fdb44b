//! Half-maps whose roots and Jacobians are known in closed form, for the unit tests of
//! Newton, the scans and the de-duplication: no integration, just formulas.

use crate::continuation::BranchMap;
use crate::floquet::Floquet;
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

/// A fixed point of a map P(x; μ) as a half-map: r(x) = P(x) − x, ∂r/∂x = DP − I, and
/// the multipliers are the eigenvalues of DP (no phases, so continuation never re-counts
/// a crossing).
#[derive(Clone, Copy)]
pub(crate) struct FixedPoint {
    pub(crate) n: usize,
    pub(crate) mu: f64,
    /// Writes P(x; μ) into the first slice and DP (n×n, row-major) into the second.
    pub(crate) map: fn(&[f64], f64, &mut [f64], &mut [f64]),
}

impl FixedPoint {
    /// The same map at μ = `mu`.
    pub(crate) fn at(self, mu: f64) -> Self {
        Self { mu, ..self }
    }

    fn dp(&self, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let mut p = vec![0.0; self.n];
        let mut d = vec![0.0; self.n * self.n];
        (self.map)(x, self.mu, &mut p, &mut d);
        (p, d)
    }
}

impl HalfMap for FixedPoint {
    type Workspace = ();
    fn n_unknowns(&self) -> usize {
        self.n
    }
    fn n_conditions(&self) -> usize {
        self.n
    }
    fn workspace(&self) {}
    fn eval(&self, x: &[f64], r: &mut [f64], _: &mut ()) -> Result<Crossing, PointFailure> {
        let (p, _) = self.dp(x);
        for i in 0..self.n {
            r[i] = p[i] - x[i];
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
        let (_, d) = self.dp(x);
        jac.copy_from_slice(&d);
        for i in 0..self.n {
            jac[i * self.n + i] -= 1.0;
        }
        self.eval(x, r, ws)
    }
    fn floquet(&self, x: &[f64], _: &mut ()) -> Option<Result<Floquet, PointFailure>> {
        let (_, d) = self.dp(x);
        Some(Ok(
            Floquet::from_jacobian(&d, self.n, "the map P").expect("finite DP")
        ))
    }
}

impl BranchMap for FixedPoint {
    fn with_exit_occurrence(&self, _: usize, _: usize) -> Self {
        unreachable!("a map without phases has no exit to re-count")
    }
}

/// The logistic map P(x) = μ x (1 − x): its fixed point x* = 1 − 1/μ has the multiplier
/// 2 − μ, through −1 at μ = 3 (period doubling).
pub(crate) const LOGISTIC: FixedPoint = FixedPoint {
    n: 1,
    mu: 2.5,
    map: |x, mu, p, d| {
        p[0] = mu * x[0] * (1.0 - x[0]);
        d[0] = mu * (1.0 - 2.0 * x[0]);
    },
};

/// P(x) = x + (μ − x²)/2: fixed points ±√μ with the multiplier 1 − x, through +1 at the
/// fold μ = 0 where the two meet.
pub(crate) const SADDLE_NODE: FixedPoint = FixedPoint {
    n: 1,
    mu: 1.0,
    map: |x, mu, p, d| {
        p[0] = x[0] + 0.5 * (mu - x[0] * x[0]);
        d[0] = 1.0 - x[0];
    },
};

/// The Neimark–Sacker normal form about a moving centre c(μ) = (μ, μ²/2), rotation 1 rad:
/// with y = x − c, P = c + (1 + μ − |y|²) R(1) y. The fixed point x* = c(μ) has the
/// multipliers (1 + μ) e^{±i}, through the unit circle at μ = 0.
pub(crate) const NEIMARK_SACKER: FixedPoint = FixedPoint {
    n: 2,
    mu: -0.5,
    map: |x, mu, p, d| {
        let (cs, sn) = (1f64.cos(), 1f64.sin());
        let y = [x[0] - mu, x[1] - 0.5 * mu * mu];
        let a = 1.0 + mu - (y[0] * y[0] + y[1] * y[1]);
        let ry = [cs * y[0] - sn * y[1], sn * y[0] + cs * y[1]];
        p[0] = mu + a * ry[0];
        p[1] = 0.5 * mu * mu + a * ry[1];
        // D(a R y) = a R + (R y)(∇a)ᵀ with ∇a = −2y.
        let rm = [cs, -sn, sn, cs];
        for i in 0..2 {
            for j in 0..2 {
                d[i * 2 + j] = a * rm[i * 2 + j] - 2.0 * ry[i] * y[j];
            }
        }
    },
};
