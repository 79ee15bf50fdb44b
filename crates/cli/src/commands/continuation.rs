//! `gaitfind continue`: follow a solution through a parameter range.

use std::io::Write;

use anyhow::{anyhow, Context, Result};
use gaitfind_search::{Continuation, ContinuationStop, Stepping};

use crate::args::{BranchFormat, ContinueOpts};
use crate::config;
use crate::error::{coded, INTEGRATION_FAILED, INVALID_INPUT, SUCCESS};
use crate::output::schema::{write_json, BranchOutput, EndPointOutput, EndPointX};
use crate::output::svg::{branch_picture, gait_pictures, BranchView};

pub fn run(o: &ContinueOpts) -> Result<u8> {
    let started = std::time::Instant::now();
    let bad = |e: anyhow::Error| coded(INVALID_INPUT, e);
    let (loaded, solutions) = config::load_with_solutions(
        &o.model,
        &o.set,
        o.from_solution.as_deref(),
        Some((&o.param, o.from)),
    )?;
    let sets = loaded.sets.clone();
    if loaded.model.parameters().get(&o.param).is_none() {
        return Err(bad(anyhow!(
            "--param `{}`: the model has no parameter of that name",
            o.param
        )));
    }
    if !(o.from.is_finite() && o.to.is_finite()) || o.from == o.to {
        return Err(bad(anyhow!("--from and --to must be finite and different")));
    }
    let map0 = loaded.half_map(&o.model, o.search.as_deref())?;
    let search_name = map0.name().to_string();
    let x0 = match (&o.start, &solutions) {
        (Some(s), None) => config::parse_list("--start", s)?,
        (None, Some(f)) => f.starts(map0.unknown_names().len())?.swap_remove(0),
        _ => {
            return Err(bad(anyhow!(
                "give exactly one of --start and --from-solution"
            )))
        }
    };
    let source = &loaded.source;
    let mut spec = loaded
        .searches
        .iter()
        .find(|(n, _)| *n == search_name)
        .map(|(_, s)| s.clone())
        .expect("invariant: the search was found above");
    if let Some(m) = o.method {
        spec.method = Some(m.into());
    }
    if let Some(t) = o.tol {
        spec.tolerance = Some(crate::limits::tolerance("--tol", t)?);
    }
    for (flag, dir) in [("-o", &o.out), ("--svg", &o.svg)] {
        if let Some(d) = dir {
            crate::limits::writable_dir(flag, d)?;
        }
    }
    let build = |p: f64| {
        let mut set = sets.clone();
        set.retain(|(n, _)| *n != o.param);
        set.push((o.param.clone(), p));
        let m = gaitfind_dynamics::Model::from_toml_str_with(source, &set).map_err(|e| {
            gaitfind_search::SearchError::Invalid {
                place: format!("{} = {p}", o.param),
                reason: e.to_string(),
            }
        })?;
        gaitfind_search::ModelHalfMap::new(&m, &search_name, &spec)
    };
    let mut c = Continuation::new(o.from, o.to);
    if o.natural {
        c.stepping = Stepping::Natural;
    }
    if let Some(s) = o.step {
        if !(s > 0.0) {
            return Err(bad(anyhow!("--step must be positive")));
        }
        c.initial_step = s;
    }
    crate::io::note!(
        "continuing search `{search_name}` in `{}` from {} to {}",
        o.param,
        o.from,
        o.to
    );
    // Progress as the per-mille of the parameter range covered (a fold may move it back).
    let bar = crate::progress::bar(1000, o.quiet, &o.param, "‰ of the range");
    let branch = c
        .run(&build, &x0, &mut |bp| {
            let done = ((bp.p - o.from) / (o.to - o.from)).clamp(0.0, 1.0);
            bar.set_position((done * 1000.0).round() as u64);
            bar.set_message(format!(
                "{} = {:.8}  |r| {:.1e}  step {:.2e}",
                o.param, bp.p, bp.residual_norm, bp.step
            ));
            std::ops::ControlFlow::Continue(())
        })
        .map_err(|e| bad(e.into()))?;
    bar.finish_and_clear();
    let stop = match &branch.stop {
        ContinuationStop::Reached => "reached".to_string(),
        ContinuationStop::MinStep { p, near_crossing } => match near_crossing {
            None => format!("min_step at {} = {p}", o.param),
            Some((phase, q, a, b)) => format!(
                "min_step at {} = {p}; near it the exit of phase {phase} changes crossing (at {} = {q} its end time jumps from {a} to {b} s): a time-triggered exit may help",
                o.param, o.param
            ),
        },
        ContinuationStop::MapFailed { p, reason } => {
            format!("map_failed at {} = {p}: {reason}", o.param)
        }
        ContinuationStop::MaxPoints => "max_points".into(),
        ContinuationStop::LeftRange { p } => {
            format!("left_range after a fold, at {} = {p}", o.param)
        }
        ContinuationStop::CrossingLost { p, phase } => format!(
            "crossing_lost after {} = {p}: the exit event of phase {phase} is no longer crossed at the tracked instant (a time-triggered exit avoids this)",
            o.param
        ),
        _ => "observer".into(),
    };
    for &f in &branch.folds {
        crate::io::note!(
            "fold near {} = {} (x = {:?})",
            o.param,
            branch.points[f].p,
            branch.points[f].x
        );
    }
    for c in &branch.crossings {
        if c.occurrence.0 != c.occurrence.1 {
            crate::io::note!(
                "crossing change between {} = {} and {}: phase {} now ends at crossing {} (was {}; the old count jumped from t = {} to {} s)",
                o.param, c.p.0, c.p.1, c.phase, c.occurrence.1, c.occurrence.0, c.t.0, c.t.1
            );
        }
    }
    crate::io::note!("{} points; stop: {stop}", branch.points.len());
    let out = BranchOutput {
        schema_version: 1,
        model: loaded.model.name().to_string(),
        model_file: o.model.display().to_string(),
        search: search_name.clone(),
        parameters_set: sets.clone(),
        parameter: o.param.clone(),
        unknowns: map0.unknown_names().to_vec(),
        points: branch.points.iter().map(Into::into).collect(),
        folds: branch.folds.clone(),
        crossings: branch.crossings.iter().map(Into::into).collect(),
        stop: stop.clone(),
        wall_seconds: started.elapsed().as_secs_f64(),
    };
    let csv = |w: &mut dyn Write| -> std::io::Result<()> {
        let mut h = vec![o.param.clone()];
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
            writeln!(w, "{}", row.join(","))?;
        }
        Ok(())
    };
    // The files first (a closed stdout must not cost them), but the branch reaches stdout
    // even when a file cannot be written.
    let files = (|| -> Result<()> {
        if let Some(dir) = &o.out {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            let write = |name: &str, text: String| {
                let p = dir.join(name);
                std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
            };
            let mut table = Vec::new();
            csv(&mut table)?;
            write(
                "branch.csv",
                String::from_utf8(table).expect("invariant: CSV is UTF-8"),
            )?;
            write_json(&dir.join("branch.json"), &out)?;
            if let Some(last) = branch.points.last() {
                let mut set = sets.clone();
                set.retain(|(n, _)| *n != o.param);
                set.push((o.param.clone(), last.p));
                let sol = EndPointOutput {
                    schema_version: 1,
                    model: out.model.clone(),
                    model_file: out.model_file.clone(),
                    search: search_name.clone(),
                    unknowns: out.unknowns.clone(),
                    parameters_set: set,
                    solutions: vec![EndPointX { x: last.x.clone() }],
                };
                write_json(&dir.join("solutions.json"), &sol)?;
            }
            crate::io::note!("wrote {}", dir.display());
        }
        if let Some(dir) = &o.svg {
            let title = format!("{} — search {search_name}", out.model);
            let mut written = vec![branch_picture(
                &BranchView {
                    title: &title,
                    parameter: &o.param,
                    unknowns: &out.unknowns,
                    points: out.points.iter().map(|p| (p.p, p.x.as_slice())).collect(),
                    folds: &out.folds,
                },
                dir,
            )?];
            if let Some(last) = branch.points.last() {
                let map = build(last.p).map_err(|e| bad(e.into()))?;
                let t = format!("{title}, end point {} = {}", o.param, last.p);
                written.extend(gait_pictures(&map, &last.x, dir, "end", &t)?);
            }
            crate::io::note!("wrote {} pictures into {}", written.len(), dir.display());
        }
        Ok(())
    })();
    let mut stdout = crate::io::stdout();
    match o.format {
        BranchFormat::Csv => csv(&mut stdout)?,
        BranchFormat::Json => writeln!(stdout, "{}", serde_json::to_string_pretty(&out)?)?,
    }
    stdout.flush()?;
    files?;
    Ok(exit_code(&branch.stop))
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
