//! The Dormand–Prince 8(5,3) pair (`DOP853`) with its 7th-order dense output.
//!
//! Twelve stages; the error estimate blends a 5th- and a 3rd-order embedded solution. An
//! accepted step costs one more call for `f(t+h, y_new)` (reused as the next step's first
//! stage) and three more for the dense output. See [`Dop853`].

// The coefficients keep all the digits Hairer publishes, so that they can be compared with
// dop853.f line by line; the compiler rounds them to the nearest double.
#![allow(clippy::excessive_precision)]

use super::control::{all_finite, call_rhs, explicit_step, solver_api, stepper_impl, Core, Scheme};
use super::dense::Interpolant;
use super::error::{IntegrateError, RhsError};
use super::lanes::LaneOps;
use super::options::{DopriConfig, StepOptions};
use super::system::{OdeSystem, Stats};

// Coefficients of dop853.f (Hairer's decimal expansions of the Dormand–Prince tableau).
const C2: f64 = 0.526001519587677318785587544488e-01;
const C3: f64 = 0.789002279381515978178381316732e-01;
const C4: f64 = 0.118350341907227396726757197510e+00;
const C5: f64 = 0.281649658092772603273242802490e+00;
const C6: f64 = 0.333333333333333333333333333333e+00;
const C7: f64 = 0.25e+00;
const C8: f64 = 0.307692307692307692307692307692e+00;
const C9: f64 = 0.651282051282051282051282051282e+00;
const C10: f64 = 0.6e+00;
const C11: f64 = 0.857142857142857142857142857142e+00;
const C14: f64 = 0.1e+00;
const C15: f64 = 0.2e+00;
const C16: f64 = 0.777777777777777777777777777778e+00;

const B1: f64 = 5.42937341165687622380535766363e-2;
const B6: f64 = 4.45031289275240888144113950566e0;
const B7: f64 = 1.89151789931450038304281599044e0;
const B8: f64 = -5.8012039600105847814672114227e0;
const B9: f64 = 3.1116436695781989440891606237e-1;
const B10: f64 = -1.52160949662516078556178806805e-1;
const B11: f64 = 2.01365400804030348374776537501e-1;
const B12: f64 = 4.47106157277725905176885569043e-2;

const BHH1: f64 = 0.244094488188976377952755905512e+00;
const BHH2: f64 = 0.733846688281611857341361741547e+00;
const BHH3: f64 = 0.220588235294117647058823529412e-01;

const ER1: f64 = 0.1312004499419488073250102996e-01;
const ER6: f64 = -0.1225156446376204440720569753e+01;
const ER7: f64 = -0.4957589496572501915214079952e+00;
const ER8: f64 = 0.1664377182454986536961530415e+01;
const ER9: f64 = -0.3503288487499736816886487290e+00;
const ER10: f64 = 0.3341791187130174790297318841e+00;
const ER11: f64 = 0.8192320648511571246570742613e-01;
const ER12: f64 = -0.2235530786388629525884427845e-01;

const A21: f64 = 5.26001519587677318785587544488e-2;
const A31: f64 = 1.97250569845378994544595329183e-2;
const A32: f64 = 5.91751709536136983633785987549e-2;
const A41: f64 = 2.95875854768068491816892993775e-2;
const A43: f64 = 8.87627564304205475450678981324e-2;
const A51: f64 = 2.41365134159266685502369798665e-1;
const A53: f64 = -8.84549479328286085344864962717e-1;
const A54: f64 = 9.24834003261792003115737966543e-1;
const A61: f64 = 3.7037037037037037037037037037e-2;
const A64: f64 = 1.70828608729473871279604482173e-1;
const A65: f64 = 1.25467687566822425016691814123e-1;
const A71: f64 = 3.7109375e-2;
const A74: f64 = 1.70252211019544039314978060272e-1;
const A75: f64 = 6.02165389804559606850219397283e-2;
const A76: f64 = -1.7578125e-2;
const A81: f64 = 3.70920001185047927108779319836e-2;
const A84: f64 = 1.70383925712239993810214054705e-1;
const A85: f64 = 1.07262030446373284651809199168e-1;
const A86: f64 = -1.53194377486244017527936158236e-2;
const A87: f64 = 8.27378916381402288758473766002e-3;
const A91: f64 = 6.24110958716075717114429577812e-1;
const A94: f64 = -3.36089262944694129406857109825e0;
const A95: f64 = -8.68219346841726006818189891453e-1;
const A96: f64 = 2.75920996994467083049415600797e1;
const A97: f64 = 2.01540675504778934086186788979e1;
const A98: f64 = -4.34898841810699588477366255144e1;
const A101: f64 = 4.77662536438264365890433908527e-1;
const A104: f64 = -2.48811461997166764192642586468e0;
const A105: f64 = -5.90290826836842996371446475743e-1;
const A106: f64 = 2.12300514481811942347288949897e1;
const A107: f64 = 1.52792336328824235832596922938e1;
const A108: f64 = -3.32882109689848629194453265587e1;
const A109: f64 = -2.03312017085086261358222928593e-2;
const A111: f64 = -9.3714243008598732571704021658e-1;
const A114: f64 = 5.18637242884406370830023853209e0;
const A115: f64 = 1.09143734899672957818500254654e0;
const A116: f64 = -8.14978701074692612513997267357e0;
const A117: f64 = -1.85200656599969598641566180701e1;
const A118: f64 = 2.27394870993505042818970056734e1;
const A119: f64 = 2.49360555267965238987089396762e0;
const A1110: f64 = -3.0467644718982195003823669022e0;
const A121: f64 = 2.27331014751653820792359768449e0;
const A124: f64 = -1.05344954667372501984066689879e1;
const A125: f64 = -2.00087205822486249909675718444e0;
const A126: f64 = -1.79589318631187989172765950534e1;
const A127: f64 = 2.79488845294199600508499808837e1;
const A128: f64 = -2.85899827713502369474065508674e0;
const A129: f64 = -8.87285693353062954433549289258e0;
const A1210: f64 = 1.23605671757943030647266201528e1;
const A1211: f64 = 6.43392746015763530355970484046e-1;

const A141: f64 = 5.61675022830479523392909219681e-2;
const A147: f64 = 2.53500210216624811088794765333e-1;
const A148: f64 = -2.46239037470802489917441475441e-1;
const A149: f64 = -1.24191423263816360469010140626e-1;
const A1410: f64 = 1.5329179827876569731206322685e-1;
const A1411: f64 = 8.20105229563468988491666602057e-3;
const A1412: f64 = 7.56789766054569976138603589584e-3;
const A1413: f64 = -8.298e-3;
const A151: f64 = 3.18346481635021405060768473261e-2;
const A156: f64 = 2.83009096723667755288322961402e-2;
const A157: f64 = 5.35419883074385676223797384372e-2;
const A158: f64 = -5.49237485713909884646569340306e-2;
const A1511: f64 = -1.08347328697249322858509316994e-4;
const A1512: f64 = 3.82571090835658412954920192323e-4;
const A1513: f64 = -3.40465008687404560802977114492e-4;
const A1514: f64 = 1.41312443674632500278074618366e-1;
const A161: f64 = -4.28896301583791923408573538692e-1;
const A166: f64 = -4.69762141536116384314449447206e0;
const A167: f64 = 7.68342119606259904184240953878e0;
const A168: f64 = 4.06898981839711007970213554331e0;
const A169: f64 = 3.56727187455281109270669543021e-1;
const A1613: f64 = -1.39902416515901462129418009734e-3;
const A1614: f64 = 2.9475147891527723389556272149e0;
const A1615: f64 = -9.15095847217987001081870187138e0;

const D41: f64 = -0.84289382761090128651353491142e+01;
const D46: f64 = 0.56671495351937776962531783590e+00;
const D47: f64 = -0.30689499459498916912797304727e+01;
const D48: f64 = 0.23846676565120698287728149680e+01;
const D49: f64 = 0.21170345824450282767155149946e+01;
const D410: f64 = -0.87139158377797299206789907490e+00;
const D411: f64 = 0.22404374302607882758541771650e+01;
const D412: f64 = 0.63157877876946881815570249290e+00;
const D413: f64 = -0.88990336451333310820698117400e-01;
const D414: f64 = 0.18148505520854727256656404962e+02;
const D415: f64 = -0.91946323924783554000451984436e+01;
const D416: f64 = -0.44360363875948939664310572000e+01;
const D51: f64 = 0.10427508642579134603413151009e+02;
const D56: f64 = 0.24228349177525818288430175319e+03;
const D57: f64 = 0.16520045171727028198505394887e+03;
const D58: f64 = -0.37454675472269020279518312152e+03;
const D59: f64 = -0.22113666853125306036270938578e+02;
const D510: f64 = 0.77334326684722638389603898808e+01;
const D511: f64 = -0.30674084731089398182061213626e+02;
const D512: f64 = -0.93321305264302278729567221706e+01;
const D513: f64 = 0.15697238121770843886131091075e+02;
const D514: f64 = -0.31139403219565177677282850411e+02;
const D515: f64 = -0.93529243588444783865713862664e+01;
const D516: f64 = 0.35816841486394083752465898540e+02;
const D61: f64 = 0.19985053242002433820987653617e+02;
const D66: f64 = -0.38703730874935176555105901742e+03;
const D67: f64 = -0.18917813819516756882830838328e+03;
const D68: f64 = 0.52780815920542364900561016686e+03;
const D69: f64 = -0.11573902539959630126141871134e+02;
const D610: f64 = 0.68812326946963000169666922661e+01;
const D611: f64 = -0.10006050966910838403183860980e+01;
const D612: f64 = 0.77771377980534432092869265740e+00;
const D613: f64 = -0.27782057523535084065932004339e+01;
const D614: f64 = -0.60196695231264120758267380846e+02;
const D615: f64 = 0.84320405506677161018159903784e+02;
const D616: f64 = 0.11992291136182789328035130030e+02;
const D71: f64 = -0.25693933462703749003312586129e+02;
const D76: f64 = -0.15418974869023643374053993627e+03;
const D77: f64 = -0.23152937917604549567536039109e+03;
const D78: f64 = 0.35763911791061412378285349910e+03;
const D79: f64 = 0.93405324183624310003907691704e+02;
const D710: f64 = -0.37458323136451633156875139351e+02;
const D711: f64 = 0.10409964950896230045147246184e+03;
const D712: f64 = 0.29840293426660503123344363579e+02;
const D713: f64 = -0.43533456590011143754432175058e+02;
const D714: f64 = 0.96324553959188282948394950600e+02;
const D715: f64 = -0.39177261675615439165231486172e+02;
const D716: f64 = -0.14972683625798562581422125276e+03;

/// Stage storage, sized once. `k[j]` holds stage `j + 2` (`k1` lives in the core): stages
/// 2–12 of the step, 13 = `f(t+h, y_new)` (next step's first stage), 14–16 for dense output.
#[derive(Debug, Clone)]
struct Work {
    k: [Vec<f64>; 15],
    y_stage: Vec<f64>,
    y_new: Vec<f64>,
    /// `Σ b_j k_j`, the increment of the 8th-order solution divided by `h`.
    incr: Vec<f64>,
}

/// Explicit Runge–Kutta 8(5,3) integrator of Dormand and Prince with step-size control and
/// 7th-order dense output, following Hairer's `dop853.f`.
///
/// Step control as for [`DormandPrince45`](super::DormandPrince45) (same acceptance,
/// rejection, last-step and `HINIT` logic, with `IORD = 8` and `fac11 = err^(1/8 − 0.2 β)`),
/// but with the blended error norm of `dop853.f`:
///
/// ```text
/// e5_i = Σ er_j k_ji,   e3_i = Σ b_j k_ji − (bhh1 k1_i + bhh2 k9_i + bhh3 k12_i)
/// E5 = Σ (e5_i/sk_i)²,  E3 = Σ (e3_i/sk_i)²
/// err = |h| · E5 / sqrt( n · (E5 + 0.01·E3) )
/// ```
///
/// Each accepted step evaluates `f(t+h, y_new)` and three more stages for the dense output
/// (`CONTD8`), so it costs 15 right-hand-side calls (11 per rejected attempt). All work
/// vectors are allocated in [`new`](Self::new).
///
/// ## Reference
///
/// Hairer, Nørsett, Wanner, *Solving ODEs I*, 2nd ed., sec. II.5 (`DOP853`), II.6 (dense
/// output of order 7), II.10 (numerical comparisons); Hairer's `dop853.f`; Prince & Dormand
/// (1981).
#[derive(Debug, Clone)]
pub struct Dop853 {
    core: Core,
    config: DopriConfig,
    work: Work,
}

impl Dop853 {
    /// A solver for systems of dimension `dim` with the shared options `opts` and `dop853.f`'s
    /// defaults for the rest ([`DopriConfig::dop853`]), with all storage allocated here. Call
    /// [`reset`](Self::reset) before the first step (until then the state is `t = 0`,
    /// `y = 0`).
    ///
    /// # Errors
    ///
    /// [`IntegrateError::InvalidTolerance`] if an option is out of range (see
    /// [`StepOptions`]).
    pub fn new(dim: usize, opts: StepOptions) -> Result<Self, IntegrateError> {
        Self::with_config(dim, opts, DopriConfig::dop853())
    }

    /// [`new`](Self::new) with the step-size controller `config` instead of `dop853.f`'s.
    ///
    /// # Errors
    ///
    /// [`IntegrateError::InvalidTolerance`] if an option is out of range (see
    /// [`StepOptions`] and [`DopriConfig`]).
    pub fn with_config(
        dim: usize,
        opts: StepOptions,
        config: DopriConfig,
    ) -> Result<Self, IntegrateError> {
        config.validate()?;
        let core = Core::new(dim, opts, Interpolant::Dop853)?;
        let v = || vec![0.0; dim];
        Ok(Self {
            core,
            config,
            work: Work {
                k: std::array::from_fn(|_| v()),
                y_stage: v(),
                y_new: v(),
                incr: v(),
            },
        })
    }

    /// The step-size controller's configuration.
    #[must_use]
    pub fn config(&self) -> &DopriConfig {
        &self.config
    }
}

solver_api!(Dop853);

stepper_impl!(Dop853, hinit_order = 8.0, step = explicit_step, |s| {
    let [k2, k3, ..] = &mut s.work.k;
    (&mut s.core, k2, k3)
});

impl Scheme for Dop853 {
    #[inline]
    fn expo1(beta: f64) -> f64 {
        1.0 / 8.0 - beta * 0.2
    }

    #[inline]
    fn config(&self) -> &DopriConfig {
        &self.config
    }

    #[inline]
    fn attempt<S: OdeSystem>(&mut self, sys: &mut S, h: f64) -> Result<f64, IntegrateError> {
        let Core {
            n,
            t,
            y,
            k1,
            atol,
            stats,
            opts,
            ..
        } = &mut self.core;
        let Work {
            k,
            y_stage,
            y_new,
            incr,
        } = &mut self.work;
        let (n, t) = (*n, *t);
        let v = StageVectors {
            y,
            k1,
            k,
            y_stage,
            y_new,
            incr,
        };
        let (err5, err3) = attempt_stages(v, n, h, atol, opts.tol.rel_tol, |c, ys, k| {
            call_rhs(sys, stats, t + c * h, ys, k)
        })?;
        Ok(error_sq(h, n, err5, err3))
    }

    fn accept<S: OdeSystem>(
        &mut self,
        sys: &mut S,
        h: f64,
        t_new: f64,
    ) -> Result<(), IntegrateError> {
        let Core {
            n,
            t,
            y,
            k1,
            stats,
            cont,
            ..
        } = &mut self.core;
        let Work {
            k, y_stage, y_new, ..
        } = &mut self.work;
        let (n, t) = (*n, *t);
        if !all_finite(y_new) {
            return Err(IntegrateError::NonFiniteState { t: t + h });
        }
        let mut hooks = ScalarAccept {
            sys,
            stats,
            t,
            h,
            cont,
        };
        let v = StageVectors {
            y,
            k1,
            k,
            y_stage,
            y_new,
            incr: &mut [],
        };
        accept_stages(v, n, h, &mut hooks)?;
        let c = &mut self.core;
        std::mem::swap(&mut c.k1, &mut self.work.k[11]);
        std::mem::swap(&mut c.y, &mut self.work.y_new);
        c.advance(h, t_new);
        Ok(())
    }
}

/// `err²` of an attempt of size `h` from the sums `err5` and `err3` of [`attempt_stages`]
/// (`dop853.f`'s blend; see [`Dop853`]).
#[inline(always)]
pub(super) fn error_sq(h: f64, n: usize, err5: f64, err3: f64) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let mut deno = err5 + 0.01 * err3;
    if deno <= 0.0 {
        deno = 1.0;
    }
    // err² (see `Scheme::attempt`)
    h * h * err5 * err5 / (n as f64 * deno)
}

/// The vectors of one step, of one trajectory (`E = f64`) or two side by side
/// (`E = F64x2`): the start `y` with its derivative `k1`, the stages (`k[j]` is stage
/// `j + 2`), the stage state, the candidate new state and the increment `Σ b_j k_j`.
pub(super) struct StageVectors<'a, E> {
    pub(super) y: &'a [E],
    pub(super) k1: &'a [E],
    pub(super) k: &'a mut [Vec<E>; 15],
    pub(super) y_stage: &'a mut [E],
    pub(super) y_new: &'a mut [E],
    pub(super) incr: &'a mut [E],
}

/// The stages 2–12 of an attempt of size `h` (per trajectory) and the error sums
/// `(E5, E3)` (per trajectory; [`error_sq`] blends them), for [`Dop853`] and, lane by
/// lane, `DormandPrince853x2`: the one copy of `dop853.f`'s stage sums and error norm, so
/// that both give each trajectory the same bits. `rhs(c, y, dydt)` evaluates the
/// derivative at the node `c` of the step (the time `t + c·h` of each trajectory).
#[inline(always)]
pub(super) fn attempt_stages<E: LaneOps, Er>(
    v: StageVectors<'_, E>,
    n: usize,
    h: E,
    atol: &[f64],
    rtol: f64,
    mut rhs: impl FnMut(f64, &[E], &mut [E]) -> Result<(), Er>,
) -> Result<(E, E), Er> {
    let c = E::c;
    let (y, k1) = (&v.y[..n], &v.k1[..n]);
    let [k2, k3, k4, k5, k6, k7, k8, k9, k10, k11, k12, ..] = v.k;
    let (k2, k3, k4, k5, k6, k7, k8, k9, k10, k11, k12) = (
        &mut k2[..n],
        &mut k3[..n],
        &mut k4[..n],
        &mut k5[..n],
        &mut k6[..n],
        &mut k7[..n],
        &mut k8[..n],
        &mut k9[..n],
        &mut k10[..n],
        &mut k11[..n],
        &mut k12[..n],
    );
    let (ys, yn, incr) = (&mut v.y_stage[..n], &mut v.y_new[..n], &mut v.incr[..n]);
    for i in 0..n {
        ys[i] = y[i] + h * c(A21) * k1[i];
    }
    rhs(C2, ys, k2)?;
    for i in 0..n {
        ys[i] = y[i] + h * (c(A31) * k1[i] + c(A32) * k2[i]);
    }
    rhs(C3, ys, k3)?;
    for i in 0..n {
        ys[i] = y[i] + h * (c(A41) * k1[i] + c(A43) * k3[i]);
    }
    rhs(C4, ys, k4)?;
    for i in 0..n {
        ys[i] = y[i] + h * (c(A51) * k1[i] + c(A53) * k3[i] + c(A54) * k4[i]);
    }
    rhs(C5, ys, k5)?;
    for i in 0..n {
        ys[i] = y[i] + h * (c(A61) * k1[i] + c(A64) * k4[i] + c(A65) * k5[i]);
    }
    rhs(C6, ys, k6)?;
    for i in 0..n {
        ys[i] = y[i] + h * (c(A71) * k1[i] + c(A74) * k4[i] + c(A75) * k5[i] + c(A76) * k6[i]);
    }
    rhs(C7, ys, k7)?;
    for i in 0..n {
        ys[i] = y[i]
            + h * (c(A81) * k1[i]
                + c(A84) * k4[i]
                + c(A85) * k5[i]
                + c(A86) * k6[i]
                + c(A87) * k7[i]);
    }
    rhs(C8, ys, k8)?;
    for i in 0..n {
        ys[i] = y[i]
            + h * (c(A91) * k1[i]
                + c(A94) * k4[i]
                + c(A95) * k5[i]
                + c(A96) * k6[i]
                + c(A97) * k7[i]
                + c(A98) * k8[i]);
    }
    rhs(C9, ys, k9)?;
    for i in 0..n {
        ys[i] = y[i]
            + h * (c(A101) * k1[i]
                + c(A104) * k4[i]
                + c(A105) * k5[i]
                + c(A106) * k6[i]
                + c(A107) * k7[i]
                + c(A108) * k8[i]
                + c(A109) * k9[i]);
    }
    rhs(C10, ys, k10)?;
    for i in 0..n {
        ys[i] = y[i]
            + h * (c(A111) * k1[i]
                + c(A114) * k4[i]
                + c(A115) * k5[i]
                + c(A116) * k6[i]
                + c(A117) * k7[i]
                + c(A118) * k8[i]
                + c(A119) * k9[i]
                + c(A1110) * k10[i]);
    }
    rhs(C11, ys, k11)?;
    for i in 0..n {
        ys[i] = y[i]
            + h * (c(A121) * k1[i]
                + c(A124) * k4[i]
                + c(A125) * k5[i]
                + c(A126) * k6[i]
                + c(A127) * k7[i]
                + c(A128) * k8[i]
                + c(A129) * k9[i]
                + c(A1210) * k10[i]
                + c(A1211) * k11[i]);
    }
    rhs(1.0, ys, k12)?;
    for i in 0..n {
        incr[i] = c(B1) * k1[i]
            + c(B6) * k6[i]
            + c(B7) * k7[i]
            + c(B8) * k8[i]
            + c(B9) * k9[i]
            + c(B10) * k10[i]
            + c(B11) * k11[i]
            + c(B12) * k12[i];
        yn[i] = y[i] + h * incr[i];
    }

    let atol = &atol[..n];
    let mut err5 = c(0.0);
    let mut err3 = c(0.0);
    for i in 0..n {
        let sk = c(atol[i]) + c(rtol) * y[i].abs().max_num(yn[i].abs());
        let e3 = incr[i] - c(BHH1) * k1[i] - c(BHH2) * k9[i] - c(BHH3) * k12[i];
        let r3 = e3 / sk;
        err3 = err3 + r3 * r3;
        let e5 = c(ER1) * k1[i]
            + c(ER6) * k6[i]
            + c(ER7) * k7[i]
            + c(ER8) * k8[i]
            + c(ER9) * k9[i]
            + c(ER10) * k10[i]
            + c(ER11) * k11[i]
            + c(ER12) * k12[i];
        let r5 = e5 / sk;
        err5 = err5 + r5 * r5;
    }
    Ok((err5, err3))
}

/// What the stages of an accepted step's dense output need from their caller: the
/// derivative, the check of the first-same-as-last stage, and where the coefficients go.
pub(super) trait AcceptHooks<E> {
    /// The failure of a stage.
    type Err;
    /// `dydt = f(t + c·h, y)` for each trajectory (`y` may be changed, see
    /// `DormandPrince853x2`).
    fn rhs(&mut self, c: f64, y: &mut [E], dydt: &mut [E]) -> Result<(), Self::Err>;
    /// Checks `k13 = f(t + h, y_new)` before it is used.
    fn check_fsal(&mut self, k13: &[E]) -> Result<(), Self::Err>;
    /// Stores the eight dense-output coefficients of component `i`.
    fn dense(&mut self, i: usize, cc: [E; 8]);
}

/// [`Dop853`]'s hooks: counted calls, errors with their times, coefficients into `cont`.
struct ScalarAccept<'a, S> {
    sys: &'a mut S,
    stats: &'a mut Stats,
    t: f64,
    h: f64,
    cont: &'a mut [f64],
}

impl<S: OdeSystem> AcceptHooks<f64> for ScalarAccept<'_, S> {
    type Err = IntegrateError;
    #[inline(always)]
    fn rhs(&mut self, c: f64, y: &mut [f64], dydt: &mut [f64]) -> Result<(), IntegrateError> {
        call_rhs(self.sys, self.stats, self.t + c * self.h, y, dydt)
    }
    #[inline(always)]
    fn check_fsal(&mut self, k13: &[f64]) -> Result<(), IntegrateError> {
        if all_finite(k13) {
            Ok(())
        } else {
            Err(IntegrateError::Rhs {
                t: self.t + self.h,
                source: RhsError::NonFinite,
            })
        }
    }
    #[inline(always)]
    fn dense(&mut self, i: usize, cc: [f64; 8]) {
        self.cont[8 * i..8 * i + 8].copy_from_slice(&cc);
    }
}

/// The stages 13–16 of an accepted step of size `h` (per trajectory) and its dense
/// output (`CONTD8`), for [`Dop853`] and `DormandPrince853x2`: `k[11]` receives
/// `f(t + h, y_new)`, the first stage of the next step.
#[inline(always)]
pub(super) fn accept_stages<E: LaneOps, H: AcceptHooks<E>>(
    v: StageVectors<'_, E>,
    n: usize,
    h: E,
    hooks: &mut H,
) -> Result<(), H::Err> {
    let c = E::c;
    let (y, k1) = (&v.y[..n], &v.k1[..n]);
    let [_, _, _, _, k6, k7, k8, k9, k10, k11, k12, k13, k14, k15, k16] = v.k;
    let (yn, ys) = (&mut v.y_new[..n], &mut v.y_stage[..n]);
    hooks.rhs(1.0, yn, &mut k13[..n])?;
    hooks.check_fsal(&k13[..n])?;
    let yn = &yn[..n];
    let (k6, k7, k8, k9, k10, k11, k12, k13) = (
        &k6[..n],
        &k7[..n],
        &k8[..n],
        &k9[..n],
        &k10[..n],
        &k11[..n],
        &k12[..n],
        &k13[..n],
    );
    for i in 0..n {
        ys[i] = y[i]
            + h * (c(A141) * k1[i]
                + c(A147) * k7[i]
                + c(A148) * k8[i]
                + c(A149) * k9[i]
                + c(A1410) * k10[i]
                + c(A1411) * k11[i]
                + c(A1412) * k12[i]
                + c(A1413) * k13[i]);
    }
    hooks.rhs(C14, ys, k14)?;
    let k14 = &k14[..n];
    for i in 0..n {
        ys[i] = y[i]
            + h * (c(A151) * k1[i]
                + c(A156) * k6[i]
                + c(A157) * k7[i]
                + c(A158) * k8[i]
                + c(A1511) * k11[i]
                + c(A1512) * k12[i]
                + c(A1513) * k13[i]
                + c(A1514) * k14[i]);
    }
    hooks.rhs(C15, ys, k15)?;
    let k15 = &k15[..n];
    for i in 0..n {
        ys[i] = y[i]
            + h * (c(A161) * k1[i]
                + c(A166) * k6[i]
                + c(A167) * k7[i]
                + c(A168) * k8[i]
                + c(A169) * k9[i]
                + c(A1613) * k13[i]
                + c(A1614) * k14[i]
                + c(A1615) * k15[i]);
    }
    hooks.rhs(C16, ys, k16)?;
    let k16 = &k16[..n];
    // All stages succeeded: only now overwrite the previous step's dense output. The
    // sums are grouped as in dop853.f (stages 1–12 first, then 13–16), so the bits match.
    for i in 0..n {
        let ydiff = yn[i] - y[i];
        let bspl = h * k1[i] - ydiff;
        let p4 = c(D41) * k1[i]
            + c(D46) * k6[i]
            + c(D47) * k7[i]
            + c(D48) * k8[i]
            + c(D49) * k9[i]
            + c(D410) * k10[i]
            + c(D411) * k11[i]
            + c(D412) * k12[i];
        let p5 = c(D51) * k1[i]
            + c(D56) * k6[i]
            + c(D57) * k7[i]
            + c(D58) * k8[i]
            + c(D59) * k9[i]
            + c(D510) * k10[i]
            + c(D511) * k11[i]
            + c(D512) * k12[i];
        let p6 = c(D61) * k1[i]
            + c(D66) * k6[i]
            + c(D67) * k7[i]
            + c(D68) * k8[i]
            + c(D69) * k9[i]
            + c(D610) * k10[i]
            + c(D611) * k11[i]
            + c(D612) * k12[i];
        let p7 = c(D71) * k1[i]
            + c(D76) * k6[i]
            + c(D77) * k7[i]
            + c(D78) * k8[i]
            + c(D79) * k9[i]
            + c(D710) * k10[i]
            + c(D711) * k11[i]
            + c(D712) * k12[i];
        let cc = [
            y[i],
            ydiff,
            bspl,
            ydiff - h * k13[i] - bspl,
            h * (p4 + c(D413) * k13[i] + c(D414) * k14[i] + c(D415) * k15[i] + c(D416) * k16[i]),
            h * (p5 + c(D513) * k13[i] + c(D514) * k14[i] + c(D515) * k15[i] + c(D516) * k16[i]),
            h * (p6 + c(D613) * k13[i] + c(D614) * k14[i] + c(D615) * k15[i] + c(D616) * k16[i]),
            h * (p7 + c(D713) * k13[i] + c(D714) * k14[i] + c(D715) * k15[i] + c(D716) * k16[i]),
        ];
        hooks.dense(i, cc);
    }
    Ok(())
}
