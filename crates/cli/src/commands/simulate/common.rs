//! The pieces every kind of `simulate` run shares: the CSV writer, the JSON summary, the
//! MCAP description, the sampled gait cycle and frames.

use std::fs::File;
use std::io::{BufWriter, Write};

use anyhow::{anyhow, Context, Result};
use gaitfind_dynamics::{Eom, Model, Root, Vec2};
use gaitfind_search::trajectory::{gait_trajectory, BodyInfo, Frame, Poser, Trajectory};
use gaitfind_search::ModelHalfMap;

use crate::config::simulate::SimulateConfig;
use crate::error::{coded, INTEGRATION_FAILED};
use crate::output::mcap::McapInfo;

/// What an MCAP file of `simulate` says about its run.
pub(super) fn mcap_info<'a>(
    c: &'a SimulateConfig,
    kind: &'static str,
    map: Option<&'a ModelHalfMap>,
    x: &'a [f64],
) -> McapInfo<'a> {
    McapInfo {
        kind,
        search: map.map(ModelHalfMap::name),
        unknowns: map.map_or(&[], |mp| mp.unknown_names()),
        x,
        parameters_set: &c.loaded.sets,
        model_text: &c.loaded.source,
        solution_json: None,
    }
}

/// The `--csv` writer: the file, stdout for `-`, or none.
pub(super) fn csv_out(c: &SimulateConfig) -> Result<Option<Box<dyn Write>>> {
    Ok(match &c.csv {
        None => None,
        Some(p) if p.as_os_str() == "-" => Some(Box::new(BufWriter::new(crate::io::stdout()))),
        Some(p) => Some(Box::new(BufWriter::new(
            File::create(p).with_context(|| format!("creating {}", p.display()))?,
        ))),
    })
}

/// The JSON summary: on stdout, or on stderr when the CSV took stdout.
pub(super) fn print_summary(c: &SimulateConfig, summary: &impl serde::Serialize) -> Result<()> {
    let json = serde_json::to_string_pretty(summary)?;
    if c.csv_to_stdout() {
        crate::io::note!("{json}");
    } else {
        writeln!(crate::io::stdout(), "{json}")?;
    }
    Ok(())
}

/// The whole mirrored cycle of the half-map at `x`, sampled every `--dt`.
pub(super) fn gait_cycle(c: &SimulateConfig, mp: &ModelHalfMap, x: &[f64]) -> Result<Trajectory> {
    gait_trajectory(mp, x, c.dt).map_err(|e| {
        coded(
            INTEGRATION_FAILED,
            anyhow!("{}: the gait cycle at --start: {e}", c.model_file.display()),
        )
    })
}

/// The drawn frame of the state `y = [q, q̇]` (of energy `energy`, J) at `t`, tagged `phase`.
pub(super) fn frame(
    eom: &Eom,
    poser: &Poser,
    phase: usize,
    t: f64,
    y: &[f64],
    energy: f64,
) -> Frame {
    let (q, qd) = y.split_at(eom.n_coords());
    Frame {
        t,
        phase,
        mirrored: false,
        q: q.to_vec(),
        qd: qd.to_vec(),
        energy,
        bodies: poser.pose(eom, q, qd),
    }
}

/// A trajectory that is not a mirrored gait: `frames` of `model` (phase `k` has coordinates
/// `coords[k]`), with the model's own pinned support and `supports` (m).
pub(super) fn plain_trajectory(
    model: &Model,
    bodies: Vec<BodyInfo>,
    coords: Vec<Vec<String>>,
    frames: Vec<Frame>,
    supports: Vec<Vec2>,
) -> Trajectory {
    let mut all: Vec<Vec2> = match model.root() {
        Root::Pinned { at } => vec![*at],
        Root::Floating => Vec::new(),
    };
    for p in supports {
        if p.iter().all(|v| v.is_finite()) && !all.contains(&p) {
            all.push(p);
        }
    }
    let surface_y = all.first().map(|s| s[1]);
    // The model hangs when its centre of mass starts below the support (point 1 is `com`).
    let com_y = frames.first().map(|f| {
        let (m, my) = bodies
            .iter()
            .zip(&f.bodies)
            .filter_map(|(b, p)| p.as_ref().map(|p| (b.mass, b.mass * p.points[1][1])))
            .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
        my / m.max(f64::MIN_POSITIVE)
    });
    let hanging = matches!((com_y, surface_y), (Some(c), Some(s)) if c < s);
    Trajectory {
        model: model.name().to_string(),
        bodies,
        coords,
        frames,
        supports: all,
        // Which support holds which frame is not tracked for simulated runs.
        phase_roots: Vec::new(),
        surface_y,
        hanging,
        mirror_x: None,
        trace: None,
    }
}

/// A file written after the run, split into what goes into the summary and the error to
/// return once the summary is out (a failed write must not cost the printed results).
pub(super) fn late<T>(written: Option<Result<T>>) -> (Option<T>, Result<()>) {
    match written.transpose() {
        Ok(w) => (w, Ok(())),
        Err(e) => (None, Err(e)),
    }
}
