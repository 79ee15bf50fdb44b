//! JSON wire types (schema_version 1). Scripts depend on these field names; add fields,
//! never rename them without bumping `schema_version`.
//!
//! The files other commands read back are written and read here only: `solutions.json`
//! ([`SearchOutput`] from `search -o`, [`EndPointOutput`] from `continue -o`) and
//! `branch.json` ([`BranchOutput`]), both read by [`ResultFile::read`] (`--from-solution`,
//! `gaitfind render`).

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use gaitfind_search::continuation::CrossingChange;
use gaitfind_search::{Bifurcation, BranchPoint, Floquet, GaitReport, Travel};
use serde::{Deserialize, Serialize};

use crate::error::{coded, INVALID_INPUT};

/// Writes `value` as pretty JSON with a final newline to `path`.
///
/// # Errors
/// Creating or writing the file.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value)? + "\n";
    crate::io::write_atomic(path, |w| {
        use std::io::Write as _;
        w.write_all(text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))
    })
}

#[derive(Debug, Serialize)]
pub struct StatsOut {
    pub n_rhs: usize,
    pub n_steps: usize,
    pub n_accepted: usize,
    pub n_rejected: usize,
}

impl From<gaitfind_dynamics::ode::Stats> for StatsOut {
    fn from(s: gaitfind_dynamics::ode::Stats) -> Self {
        Self {
            n_rhs: s.n_rhs,
            n_steps: s.n_steps,
            n_accepted: s.n_accepted,
            n_rejected: s.n_rejected,
        }
    }
}

/// `gaitfind simulate` summary.
#[derive(Debug, Serialize)]
pub struct SimulateOutput {
    pub schema_version: u32,
    pub model: String,
    pub coordinates: Vec<String>,
    /// `event`, `t_end` or `observer`.
    pub stop: String,
    pub t_final: f64,
    pub event_time: Option<f64>,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub energy_start: f64,
    pub energy_end: f64,
    /// (E_end − E_start) / |E_start|.
    pub energy_drift: f64,
    pub stats: StatsOut,
    /// Rows written to the trajectory CSV.
    pub rows: usize,
    /// Frames (messages per channel) written to the MCAP file, with `--mcap`.
    pub frames: Option<usize>,
}

#[derive(Debug, Serialize)]
pub struct Counting {
    pub unknowns: usize,
    pub conditions: usize,
    pub family_dimension: usize,
}

#[derive(Debug, Serialize)]
pub struct SolutionOut {
    pub x: Vec<f64>,
    pub residual: Vec<f64>,
    pub residual_norm: f64,
    pub converged: bool,
    pub iterations: usize,
    pub digits: f64,
    /// The integrator tolerance `x` was solved at (tighter than the search's when the
    /// convergence test tightened it to reach `digits_target`).
    pub solve_tolerance: f64,
    /// The model stays at rest over the half-map: a root, but not a gait (listed last).
    pub trivial: bool,
    pub half_period: f64,
    pub energy: f64,
    pub energy_ratio: Option<f64>,
    pub spacing: Option<f64>,
    /// `forward`, `backward` or `returns`.
    pub travel: Option<String>,
    pub reversals: Vec<usize>,
    /// `[expression, min, max]` over the first phase.
    pub watch: Vec<(String, f64, f64)>,
    /// `[expression, value]` at the start state.
    pub at_start: Vec<(String, f64)>,
    /// The touchdown point at the grab: `{t, height, velocity, acceleration, jerk}`.
    pub touchdown: Option<TouchdownOut>,
    /// Standing gaits: `{min_normal_force, min_normal_force_t, lowest_point, lowest_height,
    /// lowest_t, samples}`.
    pub contact: Option<ContactOut>,
    /// Contacts letting go at a phase start: `{t, phase, point, acceleration_away}`.
    pub lift_offs: Vec<LiftOffOut>,
    pub start_state: Vec<f64>,
    pub end_state: Vec<f64>,
    /// Floquet multipliers of the gait's return map, each `[re, im]`, largest modulus
    /// first; null when the search defines no cycle to linearise (a half-map).
    pub multipliers: Option<Vec<[f64; 2]>>,
    /// For each multiplier, in the same order, why it is trivial (a property of the
    /// coordinates, left out of the verdict), or null when it counts.
    pub multipliers_trivial: Option<Vec<Option<String>>>,
    /// The largest modulus of the counted multipliers.
    pub max_multiplier: Option<f64>,
    /// `stable`, `unstable` or `neutral` (within 1e-6 of modulus 1).
    pub stability: Option<String>,
    /// The return map the multipliers belong to, in words.
    pub rule: Option<String>,
    /// Why the multipliers could not be computed at this solution (null otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub multipliers_error: Option<String>,
    /// A step map's step (absent for a half-map).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step_map: Option<StepMapOut>,
}

/// The step of a step-map solution.
#[derive(Debug, Serialize)]
pub struct StepMapOut {
    /// Step time (s).
    pub step_time: f64,
    /// The new contact, `body.point`.
    pub contact: String,
    /// Its impulse (N s, model frame `[x, y]`; y is the ground normal).
    pub impulse: [f64; 2],
    /// The old contact's velocity just after the impact (m/s, `[x, y]`).
    pub release_velocity: [f64; 2],
    /// Kinetic energy lost in the impact (J): the energy lost per step.
    pub energy_loss: f64,
    /// Speed of the new contact just before the impact (m/s).
    pub contact_speed: f64,
    /// False when the zero of P(x) − x is not a gait (see `refused`).
    pub gait: bool,
    /// Why it is not a gait, with the numbers (null for a gait).
    pub refused: Option<String>,
}

/// `gaitfind search --format json`.
#[derive(Debug, Serialize)]
pub struct SearchOutput {
    pub schema_version: u32,
    pub model: String,
    /// The model file as given on the command line (for `gaitfind render`).
    pub model_file: String,
    pub search: String,
    pub unknowns: Vec<String>,
    pub conditions: Vec<String>,
    pub counting: Counting,
    pub parameters_set: Vec<(String, f64)>,
    pub tolerance: f64,
    /// The integrator (`dopri5`, `dop853` or `radau5`): `--method`, the search's `method`,
    /// or the cheaper explicit one at `tolerance`.
    pub method: String,
    /// Digits the convergence test asked for (`--digits`).
    pub digits_target: f64,
    pub grid_points: Option<Vec<usize>>,
    pub newton_starts: usize,
    /// Starts that converged, `newton_joined` included.
    pub newton_converged: usize,
    /// Of `newton_converged`, the starts that ended where they reached a solution an
    /// earlier round's start had converged to (0 with `--no-join`).
    pub newton_joined: usize,
    pub solutions: Vec<SolutionOut>,
    /// Grid points whose half-map could not be evaluated.
    pub failures: usize,
    /// The same points counted by the kind of their failure (`PointFailure::kind`).
    pub failure_kinds: std::collections::BTreeMap<String, usize>,
    pub wall_seconds: f64,
    /// Where the search's time went, and the half-maps each stage evaluated.
    pub timings: TimingsOut,
    /// What the scan covered (null without a scan).
    pub scan: Option<ScanOut>,
    /// The Newton starts taken from other searches (null without them).
    pub starts_from: Option<StartsFromOut>,
}

/// `starts_from` of a search: the other searches solved for Newton starts.
#[derive(Debug, Serialize)]
pub struct StartsFromOut {
    pub sources: Vec<SourceOut>,
    /// Distinct starts they gave (the last of `newton_starts`).
    pub newton_starts: usize,
    /// End states outside the ranges of an `unknowns` grid, left out.
    pub outside_range: usize,
    /// Solutions that no scan cell's Newton solve found.
    pub solutions_found_only_here: usize,
    /// Wall seconds solving the other searches (their Newton starts' solves are in
    /// `timings.newton_seconds`).
    pub seconds: f64,
}

/// One search of `starts_from`.
#[derive(Debug, Serialize)]
pub struct SourceOut {
    pub search: String,
    pub grid_points: usize,
    pub failed_points: usize,
    pub solutions: usize,
    /// Sign-change cells that were discontinuities (a one-unknown search).
    pub jumps: usize,
}

impl StartsFromOut {
    /// `rep` with `only_here` solutions no scan cell found.
    pub fn new(rep: &gaitfind_search::StartsFromReport, only_here: usize) -> Self {
        Self {
            sources: rep
                .sources
                .iter()
                .map(|s| SourceOut {
                    search: s.name.clone(),
                    grid_points: s.points,
                    failed_points: s.failed_points,
                    solutions: s.solutions,
                    jumps: s.jumps,
                })
                .collect(),
            newton_starts: rep.starts.len(),
            outside_range: rep.outside_range,
            solutions_found_only_here: only_here,
            seconds: rep.seconds,
        }
    }
}

/// `scan` of a search: how its grid was covered.
#[derive(Debug, Serialize)]
pub struct ScanOut {
    /// `uniform` (every grid point) or `refined` (coarse to fine).
    pub kind: &'static str,
    /// Grid points evaluated.
    pub points_evaluated: usize,
    /// Grid points in all.
    pub grid_points_total: usize,
    /// Sign-change cells found (the Newton starts before clustering).
    pub sign_change_cells: usize,
    /// The levels of a refined scan, coarsest first (empty for a uniform one).
    pub levels: Vec<gaitfind_search::RefineLevel>,
}

impl ScanOut {
    /// The coverage of `scan`, a scan of a grid of `total` points.
    pub fn new(scan: &gaitfind_search::ScanReport, total: usize) -> Self {
        let levels = scan
            .refinement
            .as_ref()
            .map_or_else(Vec::new, |r| r.levels.clone());
        Self {
            kind: if scan.refinement.is_some() {
                "refined"
            } else {
                "uniform"
            },
            points_evaluated: scan.points.len(),
            grid_points_total: total,
            sign_change_cells: scan.seed_cells().len(),
            levels,
        }
    }
}

/// `timings` of a search: wall seconds of each stage and the half-maps it evaluated.
#[derive(Debug, Serialize)]
pub struct TimingsOut {
    pub scan_seconds: f64,
    pub newton_seconds: f64,
    pub finish_seconds: f64,
    pub total_seconds: f64,
    pub scan_maps: u64,
    pub newton_maps: u64,
    pub newton_jacobians: u64,
    /// `scan_maps + newton_maps + newton_jacobians`.
    pub half_maps: u64,
    /// Points the scan and Newton's trial steps integrate side by side (1, 2 or 4).
    pub lanes: usize,
    /// Whether those integrations run on code compiled for AVX2 (a build for AVX2, or the
    /// four-lane copy chosen at run time).
    pub avx2: bool,
}

impl TimingsOut {
    /// The timings `t` of a search of `map`.
    pub fn new(t: &gaitfind_search::SearchTimings, map: &gaitfind_search::ModelHalfMap) -> Self {
        Self {
            scan_seconds: t.scan_seconds,
            newton_seconds: t.newton_seconds,
            finish_seconds: t.finish_seconds,
            total_seconds: t.total_seconds,
            scan_maps: t.scan_maps,
            newton_maps: t.newton_maps,
            newton_jacobians: t.newton_jacobians,
            half_maps: t.half_maps(),
            lanes: map.lanes_in_use(),
            avx2: map.lanes_on_avx2(),
        }
    }
}

/// One impact of `simulate --steps`.
#[derive(Debug, Serialize)]
pub struct ImpactOut {
    pub step: usize,
    pub t: f64,
    /// The contact that grabbed (`body.point`).
    pub contact: String,
    pub position: [f64; 2],
    /// Speed of the grabbing point just before the impact (m/s).
    pub contact_speed: f64,
    /// Kinetic energy the impact dissipated (J).
    pub energy_loss: f64,
}

impl From<&gaitfind_search::StepReport> for ImpactOut {
    fn from(s: &gaitfind_search::StepReport) -> Self {
        let (body, point) = &s.contact;
        Self {
            step: s.step,
            t: s.t_impact,
            contact: format!("{body}.{point}"),
            position: match s.impact.model.root() {
                gaitfind_dynamics::Root::Pinned { at } => *at,
                gaitfind_dynamics::Root::Floating => [f64::NAN; 2],
            },
            contact_speed: s.impact.contact_speed,
            energy_loss: s.impact.energy_loss,
        }
    }
}

/// `gaitfind simulate --steps` summary.
#[derive(Debug, Serialize)]
pub struct StepsOutput {
    pub schema_version: u32,
    pub model: String,
    pub search: String,
    pub steps: usize,
    pub impacts: Vec<ImpactOut>,
    pub max_energy_loss: f64,
    pub total_energy_loss: f64,
    pub t_final: f64,
    pub stats: StatsOut,
    /// Frames (messages per channel) written to the MCAP file, with `--mcap`.
    pub frames: Option<usize>,
}

impl From<&GaitReport> for SolutionOut {
    fn from(s: &GaitReport) -> Self {
        let floquet = s.floquet.as_ref().and_then(|r| r.as_ref().ok());
        Self {
            x: s.x.clone(),
            residual: s.residual.clone(),
            residual_norm: s.residual_norm,
            converged: s.converged,
            iterations: s.iterations,
            digits: s.digits,
            solve_tolerance: s.solve_tolerance,
            trivial: s.trivial,
            half_period: s.half_period,
            energy: s.energy,
            energy_ratio: s.energy_ratio,
            spacing: s.spacing,
            travel: s.travel.map(|t| {
                match t {
                    Travel::Forward => "forward",
                    Travel::Backward => "backward",
                    Travel::Returns => "returns",
                }
                .into()
            }),
            reversals: s.reversals.clone(),
            watch: s.watch.clone(),
            at_start: s.at_start.clone(),
            touchdown: s.touchdown.as_ref().map(|t| TouchdownOut {
                t: t.t,
                height: t.height,
                velocity: t.velocity,
                acceleration: t.acceleration,
                jerk: t.jerk,
            }),
            contact: s.contact.as_ref().map(|c| ContactOut {
                min_normal_force: c.min_normal_force.map(|f| f.0),
                min_normal_force_t: c.min_normal_force.map(|f| f.1),
                lowest_point: c.lowest_point.as_ref().map(|l| l.0.clone()),
                lowest_height: c.lowest_point.as_ref().map(|l| l.1),
                lowest_t: c.lowest_point.as_ref().map(|l| l.2),
                samples: c.samples,
            }),
            lift_offs: s
                .lift_offs
                .iter()
                .map(|l| LiftOffOut {
                    t: l.t,
                    phase: l.phase,
                    point: l.point.clone(),
                    acceleration_away: l.acceleration_away,
                    jerk_away: l.jerk_away,
                })
                .collect(),
            start_state: s.start_state.clone(),
            end_state: s.end_state.clone(),
            multipliers: floquet.map(|f| f.multipliers.iter().map(|m| [m.re, m.im]).collect()),
            multipliers_trivial: floquet
                .map(|f| f.multipliers.iter().map(|m| m.trivial.clone()).collect()),
            max_multiplier: floquet.map(gaitfind_search::Floquet::max_modulus),
            stability: floquet.map(|f| {
                f.stability(gaitfind_search::STABILITY_TOL)
                    .as_str()
                    .to_string()
            }),
            rule: floquet.map(|f| f.rule.clone()),
            multipliers_error: s.floquet.as_ref().and_then(|r| r.as_ref().err().cloned()),
            step_map: s.step.as_ref().map(|st| StepMapOut {
                step_time: st.step_time,
                contact: st.impact.contact.clone(),
                impulse: st.impact.impulse,
                release_velocity: st.impact.release_velocity,
                energy_loss: st.impact.energy_loss,
                contact_speed: st.impact.contact_speed,
                gait: st.refused.is_none(),
                refused: st.refused.clone(),
            }),
        }
    }
}

#[derive(Debug, Serialize)]
pub struct TouchdownOut {
    pub t: f64,
    pub height: f64,
    pub velocity: [f64; 2],
    pub acceleration: [f64; 2],
    pub jerk: [f64; 2],
}

/// The one-sided contact report of a standing gait.
#[derive(Debug, Serialize)]
pub struct ContactOut {
    /// Smallest vertical force of the ground on the stance foot (N; negative = pulls).
    pub min_normal_force: Option<f64>,
    pub min_normal_force_t: Option<f64>,
    /// Lowest point other than the stance foot (`body.point`) and its height above the
    /// ground (m; negative = below it).
    pub lowest_point: Option<String>,
    pub lowest_height: Option<f64>,
    pub lowest_t: Option<f64>,
    /// Samples per half-map.
    pub samples: usize,
}

/// A contact letting go (see `gaitfind_search::trajectory::LiftOff`).
#[derive(Debug, Serialize)]
pub struct LiftOffOut {
    pub t: f64,
    pub phase: usize,
    pub point: String,
    /// m/s², away from the support; negative = it would have to pull.
    pub acceleration_away: f64,
    /// m/s³, away from the support (decides when the acceleration is zero).
    pub jerk_away: f64,
}

/// One point of a continuation branch.
#[derive(Debug, Serialize)]
pub struct BranchPointOut {
    pub p: f64,
    pub x: Vec<f64>,
    pub residual_norm: f64,
    pub half_period: f64,
    pub step: f64,
    pub iterations: usize,
    pub tangent_p: f64,
    /// End time of every phase (s; the last is the section).
    pub phase_times: Vec<f64>,
    /// The gait's Floquet multipliers (absent for a map without them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub multipliers: Option<MultipliersOut>,
    /// Why the multipliers failed here (absent unless they did).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub floquet_error: Option<String>,
    /// Step length or handhold spacing (m), with the multipliers, where the search has a
    /// `spacing`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spacing: Option<f64>,
}

/// The band around |λ| = 1 that the stability verdicts of `continue` call neutral.
pub const NEUTRAL_BAND: f64 = 1e-6;

/// A gait's Floquet multipliers.
#[derive(Debug, Serialize)]
pub struct MultipliersOut {
    /// The return map they belong to.
    pub rule: String,
    /// Largest modulus of the counted (non-trivial) multipliers.
    pub max_modulus: f64,
    /// `stable`, `unstable` or `neutral` (within [`NEUTRAL_BAND`] of 1).
    pub stability: &'static str,
    /// Every multiplier, largest modulus first.
    pub multipliers: Vec<MultiplierOut>,
}

/// One multiplier.
#[derive(Debug, Serialize)]
pub struct MultiplierOut {
    pub re: f64,
    pub im: f64,
    pub modulus: f64,
    /// Why it is trivial (absent for one that counts).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trivial: Option<String>,
}

impl From<&Floquet> for MultipliersOut {
    fn from(f: &Floquet) -> Self {
        Self {
            rule: f.rule.clone(),
            max_modulus: f.max_modulus(),
            stability: f.stability(NEUTRAL_BAND).as_str(),
            multipliers: f
                .multipliers
                .iter()
                .map(|m| MultiplierOut {
                    re: m.re,
                    im: m.im,
                    modulus: m.modulus(),
                    trivial: m.trivial.clone(),
                })
                .collect(),
        }
    }
}

/// A bifurcation located along a branch (see `gaitfind_search::bifurcation`).
#[derive(Debug, Serialize)]
pub struct BifurcationOut {
    /// `fold`, `period_doubling`, `neimark_sacker` or `ambiguous`.
    pub kind: &'static str,
    /// Index of the last branch point before it.
    pub after_point: usize,
    pub p: f64,
    pub x: Vec<f64>,
    /// Step length or spacing there, where the search has a `spacing`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spacing: Option<f64>,
    /// The multipliers at the located point.
    pub multipliers: MultipliersOut,
    /// Counted multipliers outside the unit circle before and after.
    pub unstable: (usize, usize),
    /// The parameter at the ends of the last bisection bracket.
    pub bracket: (f64, f64),
    /// False when the bisection stopped before the tolerance (`note` says why).
    pub located: bool,
    /// Why the kind is ambiguous, or why the bisection stopped early.
    pub note: Option<String>,
}

impl From<&Bifurcation> for BifurcationOut {
    fn from(b: &Bifurcation) -> Self {
        Self {
            kind: b.kind.as_str(),
            after_point: b.after_point,
            p: b.p,
            x: b.x.clone(),
            spacing: b.spacing,
            multipliers: (&b.floquet).into(),
            unstable: b.unstable,
            bracket: b.bracket,
            located: b.located,
            note: b.note.clone(),
        }
    }
}

impl From<&BranchPoint> for BranchPointOut {
    fn from(b: &BranchPoint) -> Self {
        Self {
            p: b.p,
            x: b.x.clone(),
            residual_norm: b.residual_norm,
            half_period: b.half_period,
            step: b.step,
            iterations: b.iterations,
            tangent_p: b.tangent_p,
            phase_times: b.phase_times.clone(),
            multipliers: b.floquet.as_ref().map(Into::into),
            floquet_error: b.floquet_error.clone(),
            spacing: b.spacing,
        }
    }
}

/// `branch.json` and `gaitfind continue --format json`.
#[derive(Debug, Serialize)]
pub struct BranchOutput {
    pub schema_version: u32,
    pub model: String,
    pub model_file: String,
    pub search: String,
    /// The `--set` overrides (the continuation parameter varies along the branch).
    pub parameters_set: Vec<(String, f64)>,
    pub parameter: String,
    pub unknowns: Vec<String>,
    pub points: Vec<BranchPointOut>,
    /// Indices of points next to a fold.
    pub folds: Vec<usize>,
    /// Changes of the crossing a phase ends at (see `gaitfind continue --help`).
    pub crossings: Vec<CrossingOut>,
    /// Where a multiplier crossed the unit circle: present when some point has
    /// multipliers (or failed to get them), absent for a map without multipliers.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bifurcations: Option<Vec<BifurcationOut>>,
    /// `reached`, `left_range …`, `min_step …`, `map_failed …`, `crossing_lost …`,
    /// `max_points`.
    pub stop: String,
    pub wall_seconds: f64,
}

#[derive(Debug, Serialize)]
pub struct CrossingOut {
    pub after_point: usize,
    pub phase: usize,
    pub p: (f64, f64),
    pub t: (f64, f64),
    pub occurrence: (usize, usize),
    /// `recounted` (the orbit goes on at the new crossing number) or `lost`.
    pub outcome: &'static str,
}

impl From<&CrossingChange> for CrossingOut {
    fn from(c: &CrossingChange) -> Self {
        Self {
            after_point: c.after_point,
            phase: c.phase,
            p: c.p,
            t: c.t,
            occurrence: c.occurrence,
            outcome: if c.occurrence.0 == c.occurrence.1 {
                "lost"
            } else {
                "recounted"
            },
        }
    }
}

/// The `solutions.json` of `continue -o`: the branch's end point, with the parameters it
/// was computed at.
#[derive(Debug, Serialize)]
pub struct EndPointOutput {
    pub schema_version: u32,
    pub model: String,
    pub model_file: String,
    pub search: String,
    pub unknowns: Vec<String>,
    pub parameters_set: Vec<(String, f64)>,
    pub solutions: Vec<EndPointX>,
}

#[derive(Debug, Serialize)]
pub struct EndPointX {
    pub x: Vec<f64>,
}

/// A `solutions.json` or `branch.json` read back: what `--from-solution` and `gaitfind
/// render` use of it.
#[derive(Debug, Deserialize)]
pub struct ResultFile {
    #[serde(default)]
    pub model_file: Option<std::path::PathBuf>,
    #[serde(default)]
    pub search: Option<String>,
    /// The parameters the result was computed with.
    #[serde(default)]
    pub parameters_set: Vec<(String, f64)>,
    #[serde(default)]
    pub solutions: Option<Vec<SolutionIn>>,
    /// A branch's parameter, points and folds.
    #[serde(default)]
    pub parameter: Option<String>,
    #[serde(default)]
    pub points: Vec<BranchPointIn>,
    #[serde(default)]
    pub folds: Vec<usize>,
    /// A branch's bifurcations.
    #[serde(default)]
    pub bifurcations: Vec<BifurcationIn>,
}

#[derive(Debug, Deserialize)]
pub struct SolutionIn {
    pub x: Vec<f64>,
    #[serde(default)]
    pub half_period: Option<f64>,
    #[serde(default)]
    pub energy_ratio: Option<f64>,
}

#[derive(Debug, Deserialize)]
pub struct BranchPointIn {
    pub p: f64,
    pub x: Vec<f64>,
    #[serde(default)]
    pub multipliers: Option<MultipliersIn>,
    #[serde(default)]
    pub spacing: Option<f64>,
}

/// What `render` reads of a point's multipliers.
#[derive(Debug, Deserialize)]
pub struct MultipliersIn {
    pub max_modulus: f64,
}

/// What `render` reads of a bifurcation.
#[derive(Debug, Deserialize)]
pub struct BifurcationIn {
    pub kind: String,
    pub after_point: usize,
    pub p: f64,
    pub x: Vec<f64>,
    #[serde(default)]
    pub spacing: Option<f64>,
}

/// A field a [`ResultFile`] must have for its use.
#[derive(Debug, Clone, Copy)]
pub enum Needs {
    /// `search` (to draw it).
    Search,
    /// `solutions` (to start from it).
    Solutions,
}

#[derive(Deserialize)]
struct WithSearch {
    #[allow(dead_code)]
    search: String,
}

#[derive(Deserialize)]
struct WithSolutions {
    #[allow(dead_code)]
    solutions: Vec<SolutionIn>,
}

impl ResultFile {
    /// Reads the result `path`, which must have the field `needs`; `what` names what it
    /// should be, for the message when it is not (`a solutions.json`).
    ///
    /// # Errors
    /// Invalid input (exit code 2): the file cannot be read or is not such a result (with
    /// serde's message, which names the field and the place).
    pub fn read(path: &Path, what: &str, needs: Needs) -> Result<Self> {
        let text = crate::io::read_input(path)?;
        let not = |e: serde_json::Error| {
            coded(
                INVALID_INPUT,
                anyhow!("{}: not {what} of gaitfind ({e})", path.display()),
            )
        };
        let doc: Self = serde_json::from_str(&text).map_err(not)?;
        match needs {
            Needs::Search => serde_json::from_str::<WithSearch>(&text).map(drop),
            Needs::Solutions => serde_json::from_str::<WithSolutions>(&text).map(drop),
        }
        .map_err(not)?;
        Ok(doc)
    }
}
