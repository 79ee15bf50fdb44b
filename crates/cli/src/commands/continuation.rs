//! `gaitfind continue`: follow a solution through a parameter range.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use gaitfind_search::{Branch, ContinuationStop};

use crate::args::BranchFormat;
use crate::config::continuation::ContinueConfig;
use crate::error::{coded, INTEGRATION_FAILED, INVALID_INPUT, SUCCESS};
use crate::output::schema::{write_json, BranchOutput, EndPointOutput, EndPointX, ResultFile};
use crate::output::svg::{branch_picture, gait_pictures, BranchView};

pub fn run(c: &ContinueConfig) -> Result<u8> {
    crate::io::note!(
        "continuing search `{}` in `{}` from {} to {}",
        c.search,
        c.param,
        c.from,
        c.to
    );
    // Progress as the per-mille of the parameter range covered (a fold may move it back).
    let bar = crate::progress::bar(1000, c.quiet, &c.param, "‰ of the range");
    let branch = c
        .continuation
        .run(&|p| c.map.at_parameter(&c.param, p), &c.x0, &mut |bp| {
            let done = ((bp.p - c.from) / (c.to - c.from)).clamp(0.0, 1.0);
            bar.set_position((done * 1000.0).round() as u64);
            bar.set_message(format!(
                "{} = {:.8}  |r| {:.1e}  step {:.2e}",
                c.param, bp.p, bp.residual_norm, bp.step
            ));
            std::ops::ControlFlow::Continue(())
        })
        .map_err(|e| coded(INVALID_INPUT, e))?;
    bar.finish_and_clear();
    let stop = stop_text(&c.param, &branch.stop);
    branch_notes(c, &branch);
    crate::io::note!("{} points; stop: {stop}", branch.points.len());
    let out = BranchOutput {
        schema_version: 1,
        model: c.loaded.model.name().to_string(),
        model_file: c.model_file.display().to_string(),
        search: c.search.clone(),
        parameters_set: c.loaded.sets.clone(),
        parameter: c.param.clone(),
        unknowns: c.unknowns.clone(),
        points: branch.points.iter().map(Into::into).collect(),
        folds: branch.folds.clone(),
        crossings: branch.crossings.iter().map(Into::into).collect(),
        bifurcations: branch
            .points
            .iter()
            .any(|p| p.floquet.is_some() || p.floquet_error.is_some())
            .then(|| branch.bifurcations.iter().map(Into::into).collect()),
        stop,
        wall_seconds: c.started.elapsed().as_secs_f64(),
    };
    // The files first (a closed stdout must not cost them), but the branch reaches stdout
    // even when a file cannot be written.
    let files = write_files(c, &branch, &out);
    let mut stdout = crate::io::stdout();
    match c.format {
        BranchFormat::Csv => write_csv(&mut stdout, &out)?,
        BranchFormat::Json => writeln!(stdout, "{}", serde_json::to_string_pretty(&out)?)?,
    }
    stdout.flush()?;
    files?;
    Ok(exit_code(&branch.stop))
}

/// How the branch ended, for people and `branch.json`.
fn stop_text(param: &str, stop: &ContinuationStop) -> String {
    match stop {
        ContinuationStop::Reached => "reached".to_string(),
        ContinuationStop::MinStep { p, near_crossing } => match near_crossing {
            None => format!("min_step at {param} = {p}"),
            Some((phase, q, a, b)) => format!(
                "min_step at {param} = {p}; near it the exit of phase {phase} changes crossing (at {param} = {q} its end time jumps from {a} to {b} s): a time-triggered exit may help"
            ),
        },
        ContinuationStop::MapFailed { p, reason } => {
            format!("map_failed at {param} = {p}: {reason}")
        }
        ContinuationStop::MaxPoints => "max_points".into(),
        ContinuationStop::LeftRange { p } => {
            format!("left_range after a fold, at {param} = {p}")
        }
        ContinuationStop::CrossingLost { p, phase } => format!(
            "crossing_lost after {param} = {p}: the exit event of phase {phase} is no longer crossed at the tracked instant (a time-triggered exit avoids this)"
        ),
        _ => "observer".into(),
    }
}

/// On stderr: the folds and the crossing changes along the branch.
fn branch_notes(c: &ContinueConfig, branch: &Branch) {
    for &f in &branch.folds {
        crate::io::note!(
            "fold near {} = {} (x = {:?})",
            c.param,
            branch.points[f].p,
            branch.points[f].x
        );
    }
    for b in &branch.bifurcations {
        let lam: Vec<String> = b
            .floquet
            .counted()
            .map(|m| {
                if m.im == 0.0 {
                    format!("{:.6}", m.re)
                } else {
                    format!("{:.6}{:+.6}i", m.re, m.im)
                }
            })
            .collect();
        crate::io::note!(
            "{} at {} = {} (x = {:?}; multipliers {}; unstable {} -> {}, between points {} and {}){}",
            b.kind.as_str().replace('_', " "),
            c.param,
            b.p,
            b.x,
            lam.join(", "),
            b.unstable.0,
            b.unstable.1,
            b.after_point,
            b.after_point + 1,
            b.note.as_ref().map_or(String::new(), |n| format!(": {n}"))
        );
    }
    for q in branch.points.iter().filter(|q| q.floquet_error.is_some()) {
        crate::io::note!(
            "no multipliers at {} = {}: {}",
            c.param,
            q.p,
            q.floquet_error.as_deref().unwrap_or_default()
        );
    }
    for x in &branch.crossings {
        if x.occurrence.0 != x.occurrence.1 {
            crate::io::note!(
                "crossing change between {} = {} and {}: phase {} now ends at crossing {} (was {}; the old count jumped from t = {} to {} s)",
                c.param, x.p.0, x.p.1, x.phase, x.occurrence.1, x.occurrence.0, x.t.0, x.t.1
            );
        }
    }
}

/// The branch as CSV: the parameter, the unknowns and the corrector's figures per point,
/// and, for a map with multipliers, the largest counted modulus and the stability (empty
/// where they failed).
fn write_csv(w: &mut dyn Write, out: &BranchOutput) -> std::io::Result<()> {
    let stab = out.bifurcations.is_some();
    let mut h = vec![out.parameter.clone()];
    h.extend(out.unknowns.iter().cloned());
    h.extend(
        [
            "residual_norm",
            "half_period",
            "step",
            "iterations",
            "tangent_p",
        ]
        .map(String::from),
    );
    if stab {
        h.extend(["max_modulus", "stability"].map(String::from));
    }
    writeln!(w, "{}", h.join(","))?;
    for p in &out.points {
        let mut row = vec![p.p.to_string()];
        row.extend(p.x.iter().map(|v| v.to_string()));
        row.extend([
            p.residual_norm.to_string(),
            p.half_period.to_string(),
            p.step.to_string(),
            p.iterations.to_string(),
            p.tangent_p.to_string(),
        ]);
        if stab {
            match &p.multipliers {
                Some(m) => row.extend([m.max_modulus.to_string(), m.stability.to_string()]),
                None => row.extend([String::new(), String::new()]),
            }
        }
        writeln!(w, "{}", row.join(","))?;
    }
    Ok(())
}

/// `-o` and `--svg`.
fn write_files(c: &ContinueConfig, branch: &Branch, out: &BranchOutput) -> Result<()> {
    if let Some(dir) = &c.out {
        write_results(c, dir, branch, out)?;
    }
    if let Some(dir) = &c.svg {
        let title = format!("{} — search {}", out.model, c.search);
        let mut written = vec![branch_picture(
            &BranchView {
                title: &title,
                parameter: &c.param,
                unknowns: &out.unknowns,
                points: out.points.iter().map(|p| (p.p, p.x.as_slice())).collect(),
                folds: &out.folds,
            },
            dir,
        )?];
        written.extend(stability_picture(&title, out, dir)?);
        if let Some(last) = branch.points.last() {
            let map = c
                .map
                .at_parameter(&c.param, last.p)
                .map_err(|e| coded(INVALID_INPUT, e))?;
            let t = format!("{title}, end point {} = {}", c.param, last.p);
            written.extend(gait_pictures(&map, &last.x, dir, "end", &t)?);
        }
        crate::io::note!("wrote {} pictures into {}", written.len(), dir.display());
    }
    Ok(())
}

/// `-o DIR`: branch.csv, branch.json and the end point as solutions.json.
fn write_results(
    c: &ContinueConfig,
    dir: &Path,
    branch: &Branch,
    out: &BranchOutput,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let p = dir.join("branch.csv");
    crate::io::write_atomic(&p, |w| Ok(write_csv(w, out)?))?;
    write_json(&dir.join("branch.json"), out)?;
    if let Some(last) = branch.points.last() {
        let mut set = c.loaded.sets.clone();
        set.retain(|(n, _)| *n != c.param);
        set.push((c.param.clone(), last.p));
        let sol = EndPointOutput {
            schema_version: 1,
            model: out.model.clone(),
            model_file: out.model_file.clone(),
            search: c.search.clone(),
            unknowns: out.unknowns.clone(),
            parameters_set: set,
            solutions: vec![EndPointX { x: last.x.clone() }],
        };
        write_json(&dir.join("solutions.json"), &sol)?;
    }
    crate::io::note!("wrote {}", dir.display());
    Ok(())
}

/// `reached`, and `left_range` (the branch turned back at a fold and left the range on the
/// `--from` side: all of it inside the range has been followed) are successes; any other
/// stop ended the branch before it was done.
fn exit_code(stop: &ContinuationStop) -> u8 {
    match stop {
        ContinuationStop::Reached | ContinuationStop::LeftRange { .. } => SUCCESS,
        _ => INTEGRATION_FAILED,
    }
}

/// `bifurcation.svg` of the branch `out`, drawn from it read back as `branch.json` is, so
/// that `render branch.json` draws the same picture.
fn stability_picture(title: &str, out: &BranchOutput, dir: &Path) -> Result<Option<PathBuf>> {
    let back: ResultFile = serde_json::from_str(&serde_json::to_string(out)?)?;
    crate::commands::render::bifurcation_of(title, &out.parameter, &out.unknowns, &back, dir)
}
