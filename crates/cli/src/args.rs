//! Command-line arguments as parsed by clap ("low args"); `config.rs` validates them.

use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};

/// Find collisionless periodic gaits of passive planar locomotion models.
#[derive(Debug, Parser)]
#[command(name = "gaitfind", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Validate a model file; print its bodies, coordinates, mass matrix at rest and searches.
    Check(CheckOpts),
    /// Integrate a model from a start state and write the trajectory.
    Simulate(SimulateOpts),
    /// Find the solutions of a search: grid scan, Newton, convergence test.
    Search(SearchOpts),
    /// Follow a solution as a model parameter changes (pseudo-arclength continuation).
    Continue(ContinueOpts),
    /// Draw the pictures (SVG) of a solutions.json or branch.json written with `-o`.
    Render(RenderOpts),
    /// Join the shards of a scan (`search --shard I/N -o DIR`) into the results of the whole
    /// scan, as `search -o` writes them.
    Merge(MergeOpts),
}

#[derive(Debug, clap::Args)]
pub struct MergeOpts {
    /// The shards' directories (each written by `search --shard I/N -o DIR`), every shard
    /// of the scan exactly once, in any order.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Write scan.csv, zeros_r{i}.csv and solutions.json into this directory.
    #[arg(short = 'o', long = "out", value_name = "DIR", required = true)]
    pub out: PathBuf,
    /// Also write the pictures, into DIR (`--svg=DIR`) or, with no value, into the -o
    /// directory.
    #[arg(long, value_name = "DIR", num_args = 0..=1, require_equals = true,
          default_missing_value = "")]
    pub svg: Option<PathBuf>,
    /// The model file (default: the one the shards name; its SHA-256 must be theirs).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Worker threads for the Newton solves (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output format on stdout.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    pub format: Format,
    /// No progress on stderr.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Debug, clap::Args)]
pub struct RenderOpts {
    /// A solutions.json (from `search -o` or `continue -o`) or branch.json (`continue -o`).
    pub result: PathBuf,
    /// The model file (default: the one named in the result).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Directory for the SVGs (default: the result's directory).
    #[arg(short = 'o', long = "out", value_name = "DIR")]
    pub out: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
pub struct ContinueOpts {
    /// Model file (TOML).
    pub model: PathBuf,
    /// Which [search.NAME] of the file (default: the first).
    #[arg(long)]
    pub search: Option<String>,
    /// Override a parameter: a number or an expression of the file's parameters, as in the
    /// file (repeatable; a later one of the same name wins).
    #[arg(long = "set", value_name = "NAME=EXPR")]
    pub set: Vec<String>,
    /// The parameter to vary.
    #[arg(long)]
    pub param: String,
    /// Start value of the parameter.
    #[arg(long, allow_hyphen_values = true)]
    pub from: f64,
    /// End value of the parameter.
    #[arg(long, allow_hyphen_values = true)]
    pub to: f64,
    /// The solution at `--from` (unknowns, comma separated).
    #[arg(long, value_name = "V1,V2,…", allow_hyphen_values = true)]
    pub start: Option<String>,
    /// Take the start from a solutions.json written by `search -o` or `continue -o` (its
    /// first solution), with the file's parameters_set except --param (a --set of the same
    /// name wins).
    #[arg(long, value_name = "FILE")]
    pub from_solution: Option<PathBuf>,
    /// Integration method (default: the search's `method`, else dop853 at tolerances of
    /// 1e-7 and below and dopri5 above).
    #[arg(long, value_enum)]
    pub method: Option<MethodArg>,
    /// Integrator tolerance (default: the search's, else 1e-10; at least 2.2e-14). The
    /// corrector asks for |r| below 1e-10, so the map must be smoother than that: 1e-12 for
    /// radau5.
    #[arg(long)]
    pub tol: Option<f64>,
    /// Natural-parameter stepping instead of pseudo-arclength.
    #[arg(long)]
    pub natural: bool,
    /// First step (default 5 % of the range).
    #[arg(long)]
    pub step: Option<f64>,
    /// Output format of the branch on stdout.
    #[arg(long, value_enum, default_value_t = BranchFormat::Csv)]
    pub format: BranchFormat,
    /// Write branch.csv, branch.json and solutions.json (the end point) into this directory
    /// (created and checked writable before the work; the branch still goes to stdout if a
    /// file fails).
    #[arg(short = 'o', long = "out", value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// No progress bar on stderr.
    #[arg(long, short)]
    pub quiet: bool,
    /// Write branch.svg (the continuation diagram) and the end point's gait pictures into
    /// this directory.
    #[arg(long, value_name = "DIR")]
    pub svg: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BranchFormat {
    Csv,
    Json,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    Table,
    Json,
}

/// How `search` scans its grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ScanArg {
    /// Coarse to fine: the grid's points evaluated only where a residual surface may cross
    /// (grids of 3 or more axes with 17 or more points on some axis; others uniformly).
    Refined,
    /// Every grid point.
    Uniform,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    Dopri5,
    Dop853,
    /// Implicit Radau IIA(5), for stiff models (strong spring couplings).
    Radau5,
}

impl From<MethodArg> for gaitfind_dynamics::ode::Method {
    fn from(m: MethodArg) -> Self {
        match m {
            MethodArg::Dopri5 => Self::Dopri5,
            MethodArg::Dop853 => Self::Dop853,
            MethodArg::Radau5 => Self::Radau5,
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct CheckOpts {
    /// Model file (TOML).
    pub model: PathBuf,
    /// Override a parameter: a number or an expression of the file's parameters, as in the
    /// file (repeatable; a later one of the same name wins).
    #[arg(long = "set", value_name = "NAME=EXPR")]
    pub set: Vec<String>,
}

#[derive(Debug, clap::Args)]
pub struct SimulateOpts {
    /// Model file (TOML).
    pub model: PathBuf,
    /// Override a parameter: a number or an expression of the file's parameters, as in the
    /// file (repeatable; a later one of the same name wins).
    #[arg(long = "set", value_name = "NAME=EXPR")]
    pub set: Vec<String>,
    /// Start rates (rad/s), comma separated, one per coordinate; with --search: the
    /// search's unknowns instead.
    #[arg(long, value_name = "V1,V2,…", allow_hyphen_values = true)]
    pub start: Option<String>,
    /// Start angles (rad), comma separated (default all 0; not with --search, whose start
    /// expressions give the angles).
    #[arg(
        long,
        value_name = "A1,A2,…",
        allow_hyphen_values = true,
        conflicts_with = "search"
    )]
    pub angles: Option<String>,
    /// Take the start state and the section event from this search of the model file.
    #[arg(long)]
    pub search: Option<String>,
    /// Stop at the first zero of this expression (e.g. `dth_support`), or `section` for
    /// the search's section event.
    #[arg(long, value_name = "EVENT")]
    pub until: Option<String>,
    /// Stop at this time if no event fires first (s).
    #[arg(long, default_value_t = 10.0)]
    pub t_end: f64,
    /// Integrator tolerance (relative = absolute; at least 2.2e-14, 100 x the
    /// double-precision epsilon).
    #[arg(long, default_value_t = 1e-10)]
    pub tol: f64,
    /// Integration method (default: dop853 at --tol 1e-7 and below, dopri5 above).
    #[arg(long, value_enum)]
    pub method: Option<MethodArg>,
    /// With --search: run this many steps of the gait cycle ([search.NAME.steps]), applying
    /// a plastic impact at every grab and reporting the energy each one loses.
    #[arg(long)]
    pub steps: Option<usize>,
    /// Trajectory sample interval for the CSV and MCAP (s).
    #[arg(long, default_value_t = 1e-3)]
    pub dt: f64,
    /// Write the trajectory as CSV to this file (`-` for stdout).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// No progress bar on stderr (for --steps).
    #[arg(long, short)]
    pub quiet: bool,
    /// With --search: write the gait's filmstrip and cycle plots (the whole mirrored
    /// cycle of the half-map at the given unknowns) into this directory.
    #[arg(long, value_name = "DIR")]
    pub svg: Option<PathBuf>,
    /// Write the trajectory as an MCAP file for Foxglove (3D scene on `/scene`, state on
    /// `/state`), sampled every --dt. With --search: the whole gait cycle of the half-map at
    /// --start (the mirrored half first, t from -T to T; a closed cycle when --start is a
    /// solution) instead of the run to --until/--t-end. With --steps: the N steps with their
    /// impacts.
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
pub struct SearchOpts {
    /// Model file (TOML).
    pub model: PathBuf,
    /// Which [search.NAME] of the file (default: the first).
    #[arg(long)]
    pub search: Option<String>,
    /// Override a parameter: a number or an expression of the file's parameters, as in the
    /// file (repeatable; a later one of the same name wins).
    #[arg(long = "set", value_name = "NAME=EXPR")]
    pub set: Vec<String>,
    /// Grid points per axis: one number for all axes or one per axis.
    #[arg(long, value_name = "N[,M…]")]
    pub grid: Option<String>,
    /// Scan unknown NAME over [LO, HI] instead of the file's range (repeatable; grid kind
    /// `unknowns` only).
    #[arg(long = "range", value_name = "NAME=LO,HI", allow_hyphen_values = true,
          conflicts_with_all = ["start", "from_solution"])]
    pub range: Vec<String>,
    /// Skip the scan and run Newton from these unknowns.
    #[arg(long, value_name = "V1,V2,…", allow_hyphen_values = true)]
    pub start: Option<String>,
    /// Skip the scan and run Newton from the solutions in this solutions.json (written by
    /// `search -o` or `continue -o`), with the file's parameters_set (a --set of the same
    /// name wins).
    #[arg(long, value_name = "FILE", conflicts_with = "start")]
    pub from_solution: Option<PathBuf>,
    /// Worker threads (default: all cores; at most 4 x the cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Refuse grids of more points than this (the message estimates their memory and
    /// time); raise it to run a larger grid anyway.
    #[arg(long, value_name = "N", default_value_t = crate::limits::MAX_GRID_POINTS)]
    pub max_grid_points: usize,
    /// Integrator tolerance (default: the search's, else 1e-10; at least 2.2e-14, 100 x
    /// the double-precision epsilon).
    #[arg(long)]
    pub tol: Option<f64>,
    /// Digits every solution must keep when re-solved at a ten times tighter tolerance;
    /// while fewer agree, the tolerance is tightened tenfold again, down to 1e-14 (0: one
    /// re-solve only).
    #[arg(
        long,
        value_name = "D",
        default_value_t = 9.0,
        allow_hyphen_values = true
    )]
    pub digits: f64,
    /// Integration method (default: the search's `method`, else dop853 at tolerances of
    /// 1e-7 and below and dopri5 above).
    #[arg(long, value_enum)]
    pub method: Option<MethodArg>,
    /// Output format on stdout.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    pub format: Format,
    /// Write scan.csv, zeros_r{i}.csv and solutions.json into this directory (created and
    /// checked writable before the scan; the results still go to stdout if a file fails).
    #[arg(short = 'o', long = "out", value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Write the pictures into this directory: the initial-condition and modified plots of
    /// the scan, and a filmstrip and cycle plots of every gait.
    #[arg(long, value_name = "DIR")]
    pub svg: Option<PathBuf>,
    /// Write gait_I.mcap into this directory for every converged solution I (its index
    /// in the output): the whole mirrored gait cycle for Foxglove, sampled every
    /// min(T/100, 5 ms) with T the half period.
    #[arg(long, value_name = "DIR")]
    pub mcap: Option<PathBuf>,
    /// No progress on stderr.
    #[arg(long, short)]
    pub quiet: bool,
    /// Scan only the I-th of N parts of the grid (1-based; contiguous, even ranges of the
    /// point index) and write its points and Newton solves into the -o directory, for
    /// `gaitfind merge`. Without it, SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_COUNT and
    /// SLURM_ARRAY_TASK_MIN select the shard when set.
    #[arg(long, value_name = "I/N", conflicts_with_all = ["start", "from_solution", "no_shard"])]
    pub shard: Option<String>,
    /// Scan the whole grid even when the Slurm array variables are set.
    #[arg(long)]
    pub no_shard: bool,
    /// Continue the interrupted run in the -o directory from the points it wrote (the
    /// run's manifest.json must match this one).
    #[arg(long)]
    pub resume: bool,
    /// Seconds of scan work per checkpoint chunk with -o (the work a kill can lose).
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    pub chunk_seconds: f64,
    /// How the grid is scanned: refined (coarse to fine, where a residual surface may
    /// cross; grids of 3 or more axes with 17 or more points on some axis, the others
    /// whole) or uniform (every point; what --shard and --resume checkpoint).
    #[arg(long, value_enum, default_value_t = ScanArg::Refined)]
    pub scan: ScanArg,
    /// Skip the Newton starts a search takes from other searches (its `starts_from`): only
    /// the scan's sign-change cells are solved.
    #[arg(long)]
    pub no_starts_from: bool,
    /// Solve every Newton start from the scan to its own end, instead of ending a start
    /// once it comes within the de-duplication tolerance (1e-7) of a solution that a start
    /// of an earlier round converged to
    #[arg(long)]
    pub no_join: bool,
    /// The longest Newton step, in widths of each unknown's range (default 2; `inf`: no
    /// limit). A longer step is shortened along its direction before it is damped; unknowns
    /// without a range, and phase-energy grids, are not limited.
    #[arg(long, value_name = "RANGES", allow_hyphen_values = true)]
    pub max_step: Option<f64>,
}
