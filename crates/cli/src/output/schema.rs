//! JSON wire types (schema_version 1). Scripts depend on these field names; add fields,
//! never rename them without bumping `schema_version`.

use serde::Serialize;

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
    /// Digits the convergence test asked for (`--digits`).
    pub digits_target: f64,
    pub grid_points: Option<Vec<usize>>,
    pub newton_starts: usize,
    pub newton_converged: usize,
    pub solutions: Vec<SolutionOut>,
    /// Grid points whose half-map could not be evaluated.
    pub failures: usize,
    pub wall_seconds: f64,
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
