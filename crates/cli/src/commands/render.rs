//! `gaitfind render RESULT.json`: the pictures of a result written with `-o`.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Result};

use crate::args::RenderOpts;
use crate::config;
use crate::error::{coded, INVALID_INPUT, SUCCESS};
use crate::output::schema::{Needs, ResultFile};
use crate::output::svg::{
    bifurcation_picture, branch_picture, gait_pictures, gait_title, BranchView, StabilityView,
};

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
    let r = ResultFile::read(&o.result, "a solutions.json or branch.json", Needs::Search)?;
    let search = r.search.clone().unwrap_or_default();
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
    let map = l.half_map(&model_file, Some(search.as_str()))?;
    let dir = o.out.clone().unwrap_or_else(|| {
        o.result
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
    });
    let mut written = Vec::new();
    let title = format!("{} — search {}", l.model.name(), search);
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
        written.extend(bifurcation_of(
            &title,
            param,
            map.unknown_names(),
            &r,
            &dir,
        )?);
    }
    for (i, s) in r.solutions.iter().flatten().enumerate() {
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
        let t = gait_title(l.model.name(), &search, i, s.half_period, s.energy_ratio);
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

/// `bifurcation.svg` of the branch in `r` (continued in `parameter`), if its points have
/// multipliers.
///
/// # Errors
/// Writing the file.
pub fn bifurcation_of(
    title: &str,
    parameter: &str,
    unknowns: &[String],
    r: &ResultFile,
    dir: &Path,
) -> Result<Option<PathBuf>> {
    let view = StabilityView {
        title,
        parameter,
        unknowns,
        points: r
            .points
            .iter()
            .map(|p| {
                let m = p.multipliers.as_ref().map(|m| m.max_modulus);
                (p.p, p.x.as_slice(), p.spacing, m)
            })
            .collect(),
        bifurcations: r
            .bifurcations
            .iter()
            .map(|b| {
                (
                    b.kind.as_str(),
                    b.after_point,
                    b.p,
                    b.x.as_slice(),
                    b.spacing,
                )
            })
            .collect(),
    };
    bifurcation_picture(&view, dir)
}
