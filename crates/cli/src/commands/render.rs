//! Pictures of results (`--svg DIR` on `search`, `continue`, `simulate`, and
//! `gaitfind render RESULT.json`).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Result};
use gaitfind_search::trajectory::gait_trajectory;
use gaitfind_search::{GridKind, HalfMap, ModelHalfMap, ScanReport};

use crate::args::RenderOpts;
use crate::config;
use crate::error::{coded, INTEGRATION_FAILED, INVALID_INPUT, SUCCESS};
use crate::output::svg::{cycle_plots, ensure_dir, filmstrip, scatter, Scatter};

/// Snapshots in a filmstrip.
const SNAPSHOTS: usize = 9;

/// Writes `<stem>_filmstrip.svg` and `<stem>_cycle.svg` for the gait at `x`; returns the
/// files written.
///
/// # Errors
/// The half-map failing at `x` (exit code 3), or writing a file.
pub fn gait_pictures(
    map: &ModelHalfMap,
    x: &[f64],
    dir: &Path,
    stem: &str,
    title: &str,
) -> Result<Vec<PathBuf>> {
    ensure_dir(dir)?;
    let tr = gait_trajectory(map, x, f64::NAN)
        .map_err(|e| coded(INTEGRATION_FAILED, anyhow!("{title}: {e}")))?;
    let a = dir.join(format!("{stem}_filmstrip.svg"));
    filmstrip(&a, &tr, SNAPSHOTS, title)?;
    let b = dir.join(format!("{stem}_cycle.svg"));
    cycle_plots(&b, &tr, title)?;
    Ok(vec![a, b])
}

/// The title of gait `i`'s pictures.
pub fn gait_title(
    model: &str,
    search: &str,
    i: usize,
    half_period: Option<f64>,
    energy_ratio: Option<f64>,
) -> String {
    let mut t = format!("{model} — search {search}, gait {i}");
    if let Some(h) = half_period {
        t.push_str(&format!(": T/2 = {} s", crate::output::time(h, 4)));
    }
    if let Some(e) = energy_ratio {
        t.push_str(&format!(", E/E_ref = {e:.3}"));
    }
    t
}

/// The grid coordinates of the solution `x` (for marking it on a scan's plots).
fn grid_coords(map: &ModelHalfMap, x: &[f64]) -> Option<Vec<f64>> {
    match map.spec().grid.kind {
        GridKind::Unknowns => Some(x.to_vec()),
        GridKind::PhaseEnergy => {
            let mut ws = map.workspace();
            map.run_observed(x, &mut ws, &mut ()).ok()?;
            let eom = map.eom();
            let n = eom.n_coords();
            let (q, qd) = ws.start_state().split_at(n);
            let ke = eom.energy(q, qd, &mut eom.workspace()).kinetic;
            Some(vec![x[1].atan2(x[0]), ke / map.energy_ref()?])
        }
    }
}

/// The scan's pictures: for a 2-D grid the initial-condition plot (the zero curves of every
/// residual in the grid coordinates, gaits marked) and, with two or more conditions, the
/// modified plot (along the zero curve of the first residual, the second residual against
/// the first grid coordinate: its zeros are the gaits); for a 1-D grid the residuals along
/// the axis.
///
/// # Errors
/// Writing a file.
pub fn scan_pictures(
    map: &ModelHalfMap,
    scan: &ScanReport,
    grid_names: &[String],
    solutions: &[Vec<f64>],
    dir: &Path,
) -> Result<Vec<PathBuf>> {
    ensure_dir(dir)?;
    let conds = map.condition_texts();
    let title = format!("{} — search {}", map.model().name(), map.name());
    let marks: Vec<(String, Vec<f64>)> = solutions
        .iter()
        .enumerate()
        .filter_map(|(i, x)| grid_coords(map, x).map(|g| (format!(" {i}"), g)))
        .collect();
    let mut out = Vec::new();
    match scan.axes.len() {
        2 => {
            let zeros: Vec<_> = (0..conds.len()).map(|c| scan.zero_set(c, 0.1)).collect();
            let p = dir.join("initial_conditions.svg");
            scatter(
                &p,
                &Scatter {
                    title: &format!("{title}: initial conditions where a residual vanishes"),
                    x_desc: &grid_names[0],
                    y_desc: &grid_names[1],
                    sets: zeros
                        .iter()
                        .zip(&conds)
                        .map(|(z, c)| {
                            let pts = z.iter().map(|p| (p.grid[0], p.grid[1])).collect();
                            (format!("{c} = 0"), pts)
                        })
                        .collect(),
                    marks: marks
                        .iter()
                        .map(|(l, g)| (l.clone(), (g[0], g[1])))
                        .collect(),
                    zero_line: false,
                    lines: false,
                },
            )?;
            out.push(p);
            if conds.len() >= 2 {
                let p = dir.join("modified.svg");
                scatter(
                    &p,
                    &Scatter {
                        title: &format!("{title}: {} where {} = 0", conds[1], conds[0]),
                        x_desc: &grid_names[0],
                        y_desc: &conds[1],
                        sets: vec![(
                            format!("{} = 0", conds[0]),
                            zeros[0]
                                .iter()
                                .map(|p| (p.grid[0], p.residuals[1]))
                                .collect(),
                        )],
                        marks: marks
                            .iter()
                            .map(|(l, g)| (l.clone(), (g[0], 0.0)))
                            .collect(),
                        zero_line: true,
                        lines: false,
                    },
                )?;
                out.push(p);
            }
        }
        1 => {
            let sets = conds
                .iter()
                .enumerate()
                .map(|(c, name)| {
                    let pts = scan
                        .points
                        .iter()
                        .filter_map(|p| p.outcome.as_ref().ok().map(|(r, _)| (p.grid[0], r[c])))
                        .collect();
                    (name.clone(), pts)
                })
                .collect();
            let p = dir.join("scan.svg");
            scatter(
                &p,
                &Scatter {
                    title: &format!("{title}: residuals along the scan"),
                    x_desc: &grid_names[0],
                    y_desc: "residual",
                    sets,
                    marks: marks
                        .iter()
                        .map(|(l, g)| (l.clone(), (g[0], 0.0)))
                        .collect(),
                    zero_line: true,
                    lines: true,
                },
            )?;
            out.push(p);
        }
        _ => {}
    }
    Ok(out)
}

/// One continuation branch for [`branch_picture`].
pub struct BranchView<'a> {
    /// Model and search, for the title.
    pub title: &'a str,
    /// The continuation parameter's name.
    pub parameter: &'a str,
    /// Unknown names.
    pub unknowns: &'a [String],
    /// `(p, x)` of every point.
    pub points: Vec<(f64, &'a [f64])>,
    /// Indices of points next to a fold.
    pub folds: &'a [usize],
}

/// The continuation diagram: every unknown against the parameter, folds marked.
///
/// # Errors
/// Writing the file.
pub fn branch_picture(b: &BranchView<'_>, dir: &Path) -> Result<PathBuf> {
    ensure_dir(dir)?;
    let p = dir.join("branch.svg");
    let sets = b
        .unknowns
        .iter()
        .enumerate()
        .map(|(i, name)| {
            (
                name.clone(),
                b.points.iter().map(|(p, x)| (*p, x[i])).collect(),
            )
        })
        .collect();
    let marks = b
        .folds
        .iter()
        .filter_map(|&k| b.points.get(k))
        .flat_map(|(p, x)| {
            x.iter()
                .map(move |v| (" fold".to_string(), (*p, *v)))
                .collect::<Vec<_>>()
        })
        .collect();
    scatter(
        &p,
        &Scatter {
            title: &format!("{}: continuation in {}", b.title, b.parameter),
            x_desc: b.parameter,
            y_desc: "unknowns",
            sets,
            marks,
            zero_line: false,
            lines: true,
        },
    )?;
    Ok(p)
}

#[derive(serde::Deserialize)]
struct ResultIn {
    #[serde(default)]
    model_file: Option<PathBuf>,
    search: String,
    #[serde(default)]
    parameters_set: Vec<(String, f64)>,
    #[serde(default)]
    solutions: Vec<XIn>,
    // A branch (continue -o branch.json).
    #[serde(default)]
    parameter: Option<String>,
    #[serde(default)]
    points: Vec<PointIn>,
    #[serde(default)]
    folds: Vec<usize>,
}

#[derive(serde::Deserialize)]
struct XIn {
    x: Vec<f64>,
    #[serde(default)]
    half_period: Option<f64>,
    #[serde(default)]
    energy_ratio: Option<f64>,
}

#[derive(serde::Deserialize)]
struct PointIn {
    p: f64,
    x: Vec<f64>,
}

/// The model file a result names: as written if it is absolute or exists relative to the
/// current directory, else relative to the result's directory (a result moved together with
/// its model, or written from another directory).
fn model_next_to(result: &Path, named: &Path) -> Result<PathBuf> {
    if named.is_absolute() || named.exists() {
        return Ok(named.to_path_buf());
    }
    let beside = result.parent().unwrap_or(Path::new("")).join(named);
    if beside.exists() {
        return Ok(beside);
    }
    Err(coded(
        INVALID_INPUT,
        anyhow!(
            "{}: its model file {} is neither in the current directory nor at {}; pass --model FILE",
            result.display(),
            named.display(),
            beside.display()
        ),
    ))
}

/// `gaitfind render RESULT.json`.
pub fn run(o: &RenderOpts) -> Result<u8> {
    let text = config::read_input(&o.result)?;
    let r: ResultIn = serde_json::from_str(&text).map_err(|e| {
        coded(
            INVALID_INPUT,
            anyhow!(
                "{}: not a solutions.json or branch.json of gaitfind ({e})",
                o.result.display()
            ),
        )
    })?;
    let model_file = match (&o.model, &r.model_file) {
        (Some(m), _) => m.clone(),
        (None, Some(m)) => model_next_to(&o.result, m)?,
        (None, None) => {
            return Err(coded(
                INVALID_INPUT,
                anyhow!(
                    "{} does not name its model file; pass --model FILE",
                    o.result.display()
                ),
            ))
        }
    };
    let sets: Vec<String> = r
        .parameters_set
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    let l = config::load(&model_file, &sets)?;
    let map = l.half_map(&model_file, Some(&r.search))?;
    let dir = o.out.clone().unwrap_or_else(|| {
        o.result
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
    });
    let mut written = Vec::new();
    let title = format!("{} — search {}", l.model.name(), r.search);
    if let Some(param) = &r.parameter {
        written.push(branch_picture(
            &BranchView {
                title: &title,
                parameter: param,
                unknowns: map.unknown_names(),
                points: r.points.iter().map(|p| (p.p, p.x.as_slice())).collect(),
                folds: &r.folds,
            },
            &dir,
        )?);
    }
    for (i, s) in r.solutions.iter().enumerate() {
        if s.x.len() != map.unknown_names().len() {
            return Err(coded(
                INVALID_INPUT,
                anyhow!(
                    "{}: solution {i} has {} values for {} unknowns",
                    o.result.display(),
                    s.x.len(),
                    map.unknown_names().len()
                ),
            ));
        }
        let t = gait_title(l.model.name(), &r.search, i, s.half_period, s.energy_ratio);
        written.extend(gait_pictures(&map, &s.x, &dir, &format!("gait_{i}"), &t)?);
    }
    if written.is_empty() {
        return Err(coded(
            INVALID_INPUT,
            anyhow!(
                "{}: no solutions or branch points to draw",
                o.result.display()
            ),
        ));
    }
    for p in &written {
        crate::io::note!("wrote {}", p.display());
    }
    Ok(SUCCESS)
}
