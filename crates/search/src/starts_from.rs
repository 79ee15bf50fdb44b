//! Newton starts from other searches ([`StartsFromSpec`](crate::spec::StartsFromSpec)):
//! the end states of another search's solutions, read into this search's unknowns.
//!
//! A grid scan finds a solution only where the residual changes sign between grid points;
//! where solutions crowd together (the long half swings of a brachiator near the energy
//! of its inverted rest states) no affordable grid separates them. The same gaits seen
//! from their other end can be far apart: every continuous-contact half swing of the
//! two-link brachiator ends at rest, and the rest states are a one-parameter family whose
//! one-unknown map [`bracket_roots`] resolves root by root. Run forward from rest, such a
//! search ends where the gait starts, with the rates reversed. Each of its roots becomes
//! a Newton start of this search, and Newton on this search's own map decides: a start
//! counts only when it converges there, exactly as a scan cell's does.

use std::time::Instant;

use crate::bracket::bracket_roots;
use crate::error::SearchError;
use crate::halfmap::{HalfMap, ModelHalfMap};
use crate::newton::Newton;
use crate::report::{default_grid, search, SearchOptions, SourceReport, StartsFromReport};
use crate::scan::Par;
use crate::spec::GridKind;

/// The residual size at both ends of a bracket narrowed to adjacent doubles below which a
/// one-unknown search's sign change counts as a root where Newton stalls
/// ([`CellOutcome::Floor`](crate::bracket::CellOutcome::Floor)). A false one costs one
/// Newton solve of the search it seeds, which rejects it.
pub const ROOT_FLOOR: f64 = 1e-8;

/// Two starts closer than this (relative, in every unknown) are one start.
const SAME_START: f64 = 1e-9;

/// One search whose solutions give Newton starts, compiled.
#[derive(Debug, Clone)]
pub struct StartSource {
    /// The search's name in the model file.
    pub name: String,
    /// Its half-map (at the tolerance and method of the search it seeds).
    pub map: ModelHalfMap,
}

/// How each unknown of a search is read from a state `[q, q̇]`: the index of the start
/// coordinate its name alone binds.
fn bindings(target: &ModelHalfMap) -> Result<Vec<usize>, SearchError> {
    let model = target.phase_model(0);
    let nc = model.n_coords();
    let coord_of = |key: &str| -> Option<usize> {
        if model.base_dofs() == 2 && (key == "x" || key == "y") {
            return Some(usize::from(key == "y"));
        }
        model.body_index(key).map(|b| model.angle_coord(b))
    };
    let start = &target.spec().start;
    target
        .unknown_names()
        .iter()
        .map(|u| {
            let angle = start.angles.iter().map(|(k, v)| (k, v, 0));
            let rate = start.rates.iter().map(|(k, v)| (k, v, nc));
            angle
                .chain(rate)
                .find(|(_, v, _)| v.trim() == u)
                .and_then(|(k, _, off)| coord_of(k).map(|c| c + off))
                .ok_or_else(|| SearchError::Invalid {
                    place: format!("search.{}.starts_from", target.name()),
                    reason: format!(
                        "the unknown `{u}` is not the whole start expression of any angle or \
                         rate, so it cannot be read from another search's end state"
                    ),
                })
        })
        .collect()
}

/// Checks that every source ends in the coordinates `target` starts in and that `target`'s
/// unknowns can be read from a state.
///
/// # Errors
/// [`SearchError::Invalid`] naming `search.<target>.starts_from` and the cause.
pub fn check_sources(target: &ModelHalfMap, sources: &[StartSource]) -> Result<(), SearchError> {
    checked(target, sources).map(|_| ())
}

/// [`check_sources`], returning the state index each unknown is read from.
fn checked(target: &ModelHalfMap, sources: &[StartSource]) -> Result<Vec<usize>, SearchError> {
    let slots = bindings(target)?;
    let coords = target.phase_model(0).coord_names();
    for s in sources {
        let last = s.map.phase_model(s.map.n_phases() - 1).coord_names();
        if last != coords {
            return Err(SearchError::Invalid {
                place: format!("search.{}.starts_from", target.name()),
                reason: format!(
                    "`{}` ends in the coordinates ({}), and `{}` starts in ({})",
                    s.name,
                    last.join(", "),
                    target.name(),
                    coords.join(", ")
                ),
            });
        }
    }
    Ok(slots)
}

/// Solves every source search on its default grid (a one-unknown search by
/// [`bracket_roots`], any other by [`search`]) and reads each solution's end state (its
/// state at the section, before the impact of a step map) into
/// `target`'s unknowns, the rates negated when `reverse_time`. On an `unknowns` grid
/// (whose ranges are the scanned domain) an angle outside its unknown's range is moved by
/// whole turns into it, and starts still outside the ranges are counted, not kept.
///
/// # Errors
/// What [`check_sources`], [`default_grid`], [`bracket_roots`] and [`search`] return.
pub fn starts_from(
    target: &ModelHalfMap,
    sources: &[StartSource],
    reverse_time: bool,
    newton: &Newton,
    par: Par,
) -> Result<StartsFromReport, SearchError> {
    let slots = checked(target, sources)?;
    let started = Instant::now();
    let nc = target.phase_model(0).n_coords();
    // The ranges bound the scan only on an `unknowns` grid (a `phase_energy` grid scans
    // energies, and its solutions may lie outside them).
    let bounded = target.spec().grid.kind == GridKind::Unknowns;
    let ranges: Vec<Option<[f64; 2]>> = target
        .spec()
        .unknowns
        .iter()
        .map(|u| u.range.filter(|_| bounded))
        .collect();
    let mut out = StartsFromReport::default();
    for s in sources {
        let grid = default_grid(&s.map, None)?;
        let (roots, rep) = if s.map.n_unknowns() == 1 && s.map.n_conditions() == 1 {
            let b = bracket_roots(&s.map, &grid, newton, ROOT_FLOOR, par)?;
            let roots: Vec<Vec<f64>> = b.roots().map(|nr| nr.x.clone()).collect();
            let rep = SourceReport {
                name: s.name.clone(),
                points: b.scan.points.len(),
                failed_points: b.scan.failures(),
                solutions: roots.len(),
                jumps: b.jumps(),
            };
            (roots, rep)
        } else {
            let opts = SearchOptions {
                convergence_test: false,
                newton: newton.clone(),
                par,
                ..SearchOptions::default()
            };
            let r = search(&s.map, Some(&grid), &[], &opts, &|_| {})?;
            let roots: Vec<Vec<f64>> = r.solutions.iter().map(|g| g.x.clone()).collect();
            let rep = SourceReport {
                name: s.name.clone(),
                points: grid.len(),
                failed_points: r.failures(),
                solutions: roots.len(),
                jumps: 0,
            };
            (roots, rep)
        };
        out.sources.push(rep);
        let mut ws = s.map.workspace();
        let mut r = vec![0.0; s.map.n_conditions()];
        for x in &roots {
            if s.map.eval(x, &mut r, &mut ws).is_err() {
                continue;
            }
            let end = ws.end_state();
            let mut start: Vec<f64> = slots
                .iter()
                .map(|&i| {
                    let v = end[i];
                    if reverse_time && i >= nc {
                        -v
                    } else {
                        v
                    }
                })
                .collect();
            let inside = start
                .iter_mut()
                .zip(&slots)
                .zip(&ranges)
                .all(|((v, &i), r)| {
                    let Some([lo, hi]) = *r else { return true };
                    if i < nc && !(lo..=hi).contains(v) {
                        let turn = std::f64::consts::TAU;
                        *v -= turn * ((*v - lo) / turn).floor();
                    }
                    (lo..=hi).contains(v)
                });
            if !inside {
                out.outside_range += 1;
            } else if !out.starts.iter().any(|y| same(y, &start)) {
                out.starts.push(start);
            }
        }
    }
    out.seconds = started.elapsed().as_secs_f64();
    Ok(out)
}

fn same(a: &[f64], b: &[f64]) -> bool {
    a.iter()
        .zip(b)
        .all(|(a, b)| (a - b).abs() <= SAME_START * 1f64.max(a.abs()).max(b.abs()))
}
