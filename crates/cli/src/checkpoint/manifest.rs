//! `manifest.json`: what a scan with `-o DIR` is (the model file's hash, the search, the
//! overrides, the grid, the tolerances, the method, the version), which part of the grid
//! it covers, and how far it got. A resumed run and a merge compare manifests field by
//! field.

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::config::search::SearchConfig;
use crate::error::{coded, INVALID_INPUT};

/// The arguments a merge needs to rebuild the search (as given; floats as Rust prints
/// them, so that they read back to the same bits).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Arguments {
    pub search: Option<String>,
    pub set: Vec<String>,
    pub range: Vec<String>,
    pub grid: Option<String>,
    pub tol: Option<String>,
    pub method: Option<String>,
    pub digits: String,
    /// `--max-step`, when given (absent from the manifest otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_step: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisOut {
    pub name: String,
    pub lo: f64,
    pub hi: f64,
    pub points: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridOut {
    pub kind: gaitfind_search::GridKind,
    pub axes: Vec<AxisOut>,
    pub points: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tolerances {
    /// The integrator's (relative = absolute).
    pub integrator: f64,
    pub newton: f64,
    pub newton_max_iterations: usize,
    pub dedup: f64,
    pub digits_target: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardOut {
    pub index: usize,
    pub count: usize,
}

/// The points this run covers: `first..end` of the linear index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RangeOut {
    pub first: usize,
    pub end: usize,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Counts {
    /// Points on disk.
    pub points: usize,
    pub failed_points: usize,
    pub sign_change_cells: Option<usize>,
    pub newton_starts: Option<usize>,
    pub newton_converged: Option<usize>,
    /// Distinct converged solutions (of a shard: among its own cells).
    pub solutions: Option<usize>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Points this run (this invocation, for a resumed one) computed, and in how long.
    pub points_computed: usize,
    /// Half-maps this run evaluated for them (points without unknowns have none).
    #[serde(skip)]
    pub maps_computed: u64,
    pub scan_seconds: f64,
    pub points_per_second: Option<f64>,
    pub seconds_per_point: Option<f64>,
    pub threads: usize,
    /// The whole invocation, Newton and files included.
    pub wall_seconds: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub gaitfind_version: String,
    pub model_file: String,
    pub model_sha256: String,
    pub search: String,
    pub parameters_set: Vec<(String, f64)>,
    pub grid: GridOut,
    pub tolerances: Tolerances,
    pub method: gaitfind_dynamics::ode::Method,
    pub arguments: Arguments,
    /// `null` for a whole scan.
    pub shard: Option<ShardOut>,
    pub range: RangeOut,
    /// `scanning`, `scanned` (all points on disk) or `complete`.
    pub status: String,
    pub counts: Counts,
    pub timing: Timing,
}

/// The fields that say what the run computes: two runs agree when these do.
pub const IDENTITY: [&str; 8] = [
    "gaitfind_version",
    "model_sha256",
    "search",
    "parameters_set",
    "grid",
    "tolerances",
    "method",
    "arguments",
];

fn f(x: f64) -> String {
    format!("{x:?}")
}

impl Manifest {
    /// The manifest of the run `c` over `range` (status `scanning`, nothing counted yet).
    pub fn new(c: &SearchConfig, range: std::ops::Range<usize>) -> Self {
        let map = &c.map;
        let g = c
            .grid
            .as_ref()
            .expect("invariant: a manifest is written for scans only");
        let names = c.grid_names();
        let o = &c.args;
        Self {
            gaitfind_version: env!("CARGO_PKG_VERSION").to_string(),
            model_file: c.model_file.display().to_string(),
            model_sha256: super::sha256_hex(c.loaded.source.as_bytes()),
            search: map.name().to_string(),
            parameters_set: c.loaded.sets.clone(),
            grid: GridOut {
                kind: map.spec().grid.kind,
                axes: g
                    .axes
                    .iter()
                    .zip(names)
                    .map(|(a, name)| AxisOut {
                        name,
                        lo: a.lo,
                        hi: a.hi,
                        points: a.points,
                    })
                    .collect(),
                points: g.len(),
            },
            tolerances: Tolerances {
                integrator: map.tolerance(),
                newton: c.options.newton.tol,
                newton_max_iterations: c.options.newton.max_iter,
                dedup: c.options.dedup_tol,
                digits_target: c.options.target_digits,
            },
            method: map.method(),
            arguments: Arguments {
                search: o.search.clone(),
                set: o.set.clone(),
                range: o.range.clone(),
                grid: o.grid.clone(),
                tol: o.tol.map(f),
                method: o.method.map(|m| {
                    format!("{:?}", gaitfind_dynamics::ode::Method::from(m)).to_lowercase()
                }),
                digits: f(o.digits),
                max_step: o.max_step.map(f),
            },
            shard: c.shard.map(|s| ShardOut {
                index: s.index,
                count: s.count,
            }),
            range: RangeOut {
                first: range.start,
                end: range.end,
            },
            status: "scanning".into(),
            counts: Counts::default(),
            timing: Timing {
                threads: match c.options.par {
                    gaitfind_search::Par::Seq => 1,
                    gaitfind_search::Par::Threads(t) => t.get(),
                },
                ..Timing::default()
            },
        }
    }

    /// Writes `DIR/manifest.json` (atomically).
    ///
    /// # Errors
    /// Writing the file.
    pub fn write(&self, dir: &Path) -> Result<()> {
        crate::output::schema::write_json(&dir.join(super::MANIFEST), self)
    }

    /// Reads `DIR/manifest.json`, with its fields as JSON values for comparing.
    ///
    /// # Errors
    /// Invalid input naming the file when it is missing or not a manifest.
    pub fn read(dir: &Path) -> Result<(Self, Value)> {
        let path = dir.join(super::MANIFEST);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            coded(
                INVALID_INPUT,
                anyhow!(
                    "reading {}: {e} (not a directory written by `search -o`?)",
                    path.display()
                ),
            )
        })?;
        let value: Value = serde_json::from_str(&text)
            .with_context(|| format!("{}: not JSON", path.display()))
            .map_err(|e| coded(INVALID_INPUT, e))?;
        let m = serde_json::from_value(value.clone())
            .with_context(|| format!("{}: not a gaitfind manifest", path.display()))
            .map_err(|e| coded(INVALID_INPUT, e))?;
        Ok((m, value))
    }

    /// This manifest's fields as JSON values read back from its text (as [`Manifest::read`] gives
    /// them: both sides of a comparison go through the same parser).
    pub fn value(&self) -> Value {
        let text = serde_json::to_string(self).expect("invariant: a manifest serialises");
        serde_json::from_str(&text).expect("invariant: its own text parses")
    }
}

/// The first of `fields` in which `a` and `b` differ, with both values.
pub fn first_difference(a: &Value, b: &Value, fields: &[&str]) -> Option<(String, String, String)> {
    fields.iter().find_map(|k| {
        let (x, y) = (&a[*k], &b[*k]);
        (x != y).then(|| (k.to_string(), x.to_string(), y.to_string()))
    })
}
