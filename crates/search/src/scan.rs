//! Grid scans over the unknowns (or other grid coordinates), in parallel and
//! deterministic: every point is computed independently from a reset integrator, and
//! results are collected in grid order, so the output is bitwise identical for any
//! thread count. Points go to the map in batches of consecutive grid points
//! ([`HalfMap::eval_many`], [`HalfMap::batch`] at a time); a
//! [`ModelHalfMap`](crate::ModelHalfMap) of a DOPRI5 or DOP853 search integrates a batch
//! in SIMD lanes, phase by phase, starting the next point of the batch in a lane as soon
//! as the lane's point has ended its phase, each point with the bits it gets alone (so
//! how the points are grouped changes no result).
//!
//! From a scan come Newton seeds (cells in which every residual component changes sign)
//! and, for two-dimensional grids, the zero sets of each residual component (points on
//! grid edges by linear interpolation): the initial-condition curves of the dissertation.

use std::collections::BTreeMap;
use std::num::NonZeroUsize;
use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;
use std::sync::Mutex;

use crate::error::SearchError;
use crate::halfmap::{HalfMap, PointFailure};

/// Parallelism of a scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Par {
    /// On the calling thread.
    Seq,
    /// In a local pool of this many threads.
    Threads(NonZeroUsize),
}

impl Par {
    /// All cores.
    pub fn all() -> Self {
        Par::Threads(std::thread::available_parallelism().unwrap_or(NonZeroUsize::MIN))
    }
}

/// Stack of a pool's worker threads (bytes). Rayon's split levels and stolen jobs nest
/// on a worker's stack, each holding the frames of a map evaluation; the 2 MiB default
/// overflowed on a two-link scan once the half-map grew step maps and arming rules.
const WORKER_STACK: usize = 32 << 20;

/// A local rayon pool of `threads` workers (every parallel stage of a search runs in
/// its own pool, so `--threads` is respected whatever the global pool is).
pub(crate) fn thread_pool(threads: NonZeroUsize) -> Result<rayon::ThreadPool, SearchError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.get())
        .stack_size(WORKER_STACK)
        .build()
        .map_err(|e| SearchError::Invalid {
            place: "threads".into(),
            reason: e.to_string(),
        })
}

/// One grid axis: `points` equally spaced values from `lo` to `hi` inclusive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// First value.
    pub lo: f64,
    /// Last value.
    pub hi: f64,
    /// Number of points (≥ 2).
    pub points: usize,
}

impl Axis {
    /// The i-th value.
    pub fn value(&self, i: usize) -> f64 {
        self.lo + (self.hi - self.lo) * (i as f64) / ((self.points - 1) as f64)
    }
}

/// A grid scan.
#[derive(Debug, Clone, PartialEq)]
pub struct GridScan {
    /// The axes, one per grid coordinate (the first varies slowest).
    pub axes: Vec<Axis>,
}

/// The outcome at one grid point.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanPoint {
    /// Linear index in grid order.
    pub index: usize,
    /// Grid coordinates.
    pub grid: Vec<f64>,
    /// Unknowns (empty if the grid point has none).
    pub x: Vec<f64>,
    /// Residuals and section time, or why there are none.
    pub outcome: Result<(Vec<f64>, f64), PointFailure>,
}

/// Progress of a running scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// Points done.
    pub done: usize,
    /// Points in all.
    pub total: usize,
}

/// A point on the zero set of one residual component (2-D grids).
#[derive(Debug, Clone, PartialEq)]
pub struct ZeroPoint {
    /// Grid coordinates (interpolated along a grid edge).
    pub grid: Vec<f64>,
    /// All residual components, interpolated the same way.
    pub residuals: Vec<f64>,
}

/// Everything a scan computed.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanReport {
    /// The axes.
    pub axes: Vec<Axis>,
    /// Every point evaluated, in grid order: all of the grid's for a uniform scan, those a
    /// [refined](GridScan::run_refined) scan evaluated for one.
    pub points: Vec<ScanPoint>,
    /// For a refined scan, what each of its levels covered; `None` for a uniform scan.
    pub refinement: Option<Refinement>,
}

/// One level of a refined scan ([`GridScan::run_refined`]).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct RefineLevel {
    /// Stride of the level on each axis (grid points between the level's points).
    pub strides: Vec<usize>,
    /// Cells of the level examined (all of the coarsest level's; then the children of
    /// the cells refined at the level above).
    pub cells: usize,
    /// Of them, the cells refined (by the rules, and as neighbours of those); 0 at the
    /// last level.
    pub refined: usize,
    /// Of the cells examined, those refined because some corners failed and some did not.
    pub at_failures: usize,
    /// Of the cells examined, those refined because every residual component may vanish
    /// in them.
    pub at_residuals: usize,
    /// Grid points evaluated for this level (corners not evaluated at a level above).
    pub points: usize,
    /// Corners of the level's cells not evaluated: at the last level, the points every
    /// grid cell of which already had a failed corner, so that no value of theirs could
    /// make a sign-change cell; 0 at the other levels.
    pub skipped: usize,
}

/// What a refined scan covered, level by level from the coarsest.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refinement {
    /// The levels, coarsest first; the last has stride 1 on every axis.
    pub levels: Vec<RefineLevel>,
}

impl Refinement {
    /// Grid points evaluated in all.
    pub fn points(&self) -> usize {
        self.levels.iter().map(|l| l.points).sum()
    }
}

impl GridScan {
    /// Total number of points (`usize::MAX` if the product overflows; see
    /// [`try_len`](Self::try_len)).
    pub fn len(&self) -> usize {
        self.try_len().unwrap_or(usize::MAX)
    }
    /// Total number of points, or `None` if their number does not fit in a `usize`.
    pub fn try_len(&self) -> Option<usize> {
        self.axes
            .iter()
            .try_fold(1usize, |n, a| n.checked_mul(a.points))
    }
    /// An estimate of the memory (bytes) a [`ScanReport`] of this grid holds for a map
    /// with `n_conditions` conditions: every [`ScanPoint`] with its three vectors (grid
    /// coordinates, unknowns, residuals), each counted with the allocator's 16-byte
    /// granule and header. A float, so that it also estimates grids too large to count.
    pub fn estimated_bytes(&self, n_conditions: usize) -> f64 {
        let granule = |len: usize| ((len * 8).div_ceil(16) * 16 + 16) as f64;
        let dim = self.axes.len();
        let per_point =
            std::mem::size_of::<ScanPoint>() as f64 + 2.0 * granule(dim) + granule(n_conditions);
        let points: f64 = self.axes.iter().map(|a| a.points as f64).product();
        points * per_point
    }
    /// Returns true if and only if the grid has no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn coords(&self, mut index: usize, out: &mut [f64]) {
        for (k, a) in self.axes.iter().enumerate().rev() {
            out[k] = a.value(index % a.points);
            index /= a.points;
        }
    }

    /// Checks the grid against `map` and returns its number of points.
    ///
    /// # Errors
    /// As [`run`](Self::run).
    pub fn check<M: HalfMap>(&self, map: &M) -> Result<usize, SearchError> {
        if self.axes.len() != map.n_unknowns() {
            return Err(SearchError::DimensionMismatch {
                expected: map.n_unknowns(),
                found: self.axes.len(),
            });
        }
        if let Some((k, a)) = self
            .axes
            .iter()
            .enumerate()
            .find(|(_, a)| a.points < 2 || !a.lo.is_finite() || !a.hi.is_finite())
        {
            return Err(SearchError::Invalid {
                place: format!("grid axis {k}"),
                reason: format!(
                    "{} points from {} to {}: an axis needs at least 2 points and finite bounds",
                    a.points, a.lo, a.hi
                ),
            });
        }
        self.try_len().ok_or_else(|| SearchError::Invalid {
            place: "grid".into(),
            reason: format!(
                "{} points overflow a {}-bit count",
                self.axes
                    .iter()
                    .map(|a| a.points.to_string())
                    .collect::<Vec<_>>()
                    .join(" x "),
                usize::BITS
            ),
        })
    }

    /// Evaluates the map at every grid point.
    ///
    /// # Errors
    /// [`SearchError::Invalid`] for an axis with fewer than 2 points or more points than
    /// fit in a `usize`; [`SearchError::DimensionMismatch`] for a grid whose dimension
    /// differs from the map's number of unknowns.
    pub fn run<M: HalfMap>(
        &self,
        map: &M,
        par: Par,
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<ScanReport, SearchError> {
        let total = self.check(map)?;
        Ok(ScanReport {
            axes: self.axes.clone(),
            points: self.run_range(map, par, 0..total, progress)?,
            refinement: None,
        })
    }

    /// The `part`-th (0-based) of `parts` contiguous ranges of the linear point index,
    /// as even as possible in pairs of points: every range starts at an even index. A
    /// range's points go to the map in batches of their own ([`HalfMap::eval_many`]), and
    /// each point's result is the one it gets in a whole scan, bit for bit.
    /// Ranges may be empty when there are more parts than pairs.
    ///
    /// # Panics
    /// If `part >= parts`.
    pub fn part(&self, part: usize, parts: usize) -> Range<usize> {
        assert!(part < parts, "part {part} of {parts}");
        let total = self.len();
        let pairs = total.div_ceil(2);
        let at = |k: usize| {
            // k · pairs / parts without overflow.
            let p = (k as u128 * pairs as u128 / parts as u128) as usize;
            (2 * p).min(total)
        };
        at(part)..at(part + 1)
    }

    /// Evaluates the map at the grid points `range` (of the linear index), in order.
    /// `range.start` must be even (or the end of the grid); the points go to the map in
    /// batches of [`HalfMap::batch`] points, aligned on multiples of it.
    /// Progress counts the points of the range.
    ///
    /// # Errors
    /// As [`run`](Self::run), and [`SearchError::Invalid`] for a range beyond the grid or
    /// with an odd start.
    pub fn run_range<M: HalfMap>(
        &self,
        map: &M,
        par: Par,
        range: Range<usize>,
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<Vec<ScanPoint>, SearchError> {
        let total = self.check(map)?;
        if range.start > range.end
            || range.end > total
            || (range.start % 2 == 1 && range.start != total)
        {
            return Err(SearchError::Invalid {
                place: "grid range".into(),
                reason: format!(
                    "{}..{} of {total} points: a range must lie in the grid and start at an even index",
                    range.start, range.end
                ),
            });
        }
        let (first, end) = (range.start, range.end);
        // Batches of `lanes` consecutive points, aligned on multiples of `lanes`.
        let lanes = map.batch();
        let groups = first / lanes..end.div_ceil(lanes);
        let group = |g: usize| (lanes * g).max(first)..(lanes * g + lanes).min(end);
        self.run_groups(map, par, end - first, groups, group, progress)
    }

    /// Evaluates the map at the grid points `indices` (ascending), in batches of
    /// [`HalfMap::batch`] consecutive entries ([`HalfMap::eval_many`]). Progress counts
    /// the points of the list.
    ///
    /// # Errors
    /// As [`run`](Self::run), and [`SearchError::Invalid`] for an index beyond the grid.
    pub fn run_indices<M: HalfMap>(
        &self,
        map: &M,
        par: Par,
        indices: &[usize],
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<Vec<ScanPoint>, SearchError> {
        let total = self.check(map)?;
        if let Some(&bad) = indices.iter().find(|&&i| i >= total) {
            return Err(SearchError::Invalid {
                place: "grid indices".into(),
                reason: format!("point {bad} of a grid of {total} points"),
            });
        }
        let lanes = map.batch();
        let group = |k: usize| lanes * k..(lanes * k + lanes).min(indices.len());
        self.run_groups(
            map,
            par,
            indices.len(),
            0..indices.len().div_ceil(lanes),
            |k| group(k).map(|i| indices[i]),
            progress,
        )
    }

    /// Evaluates the groups `groups` of grid points (`group(k)`: the linear indices of the
    /// points of group `k`, at most [`HalfMap::batch`], consecutive in `len` points in
    /// all), in order.
    fn run_groups<M: HalfMap, G: Iterator<Item = usize>>(
        &self,
        map: &M,
        par: Par,
        len: usize,
        groups: Range<usize>,
        group: impl Fn(usize) -> G + Sync,
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<Vec<ScanPoint>, SearchError> {
        let done = AtomicUsize::new(0);
        let step = (len / 200).max(1);
        let dim = self.axes.len();
        let m = map.n_conditions();
        // Points go to the map a batch at a time (`HalfMap::eval_many`), which may
        // integrate them side by side; every point gets the bits of its own
        // `HalfMap::eval` either way.
        let eval = |ws: &mut M::Workspace, k: usize| -> Vec<ScanPoint> {
            let mut pts: Vec<ScanPoint> = group(k)
                .map(|index| {
                    let mut grid = vec![0.0; dim];
                    self.coords(index, &mut grid);
                    let mut x = vec![0.0; dim];
                    let outcome = match map.grid_to_unknowns(&grid, &mut x, ws) {
                        Err(e) => {
                            x.clear();
                            Err(e)
                        }
                        Ok(()) => Ok((vec![0.0; m], f64::NAN)),
                    };
                    ScanPoint {
                        index,
                        grid,
                        x,
                        outcome,
                    }
                })
                .collect();
            eval_group(map, &mut pts, ws);
            let k = pts.len();
            let d = done.fetch_add(k, Ordering::Relaxed) + k;
            if d / step != (d - k) / step || d == len {
                progress(Progress {
                    done: d,
                    total: len,
                });
            }
            pts
        };
        Ok(match par {
            Par::Seq => {
                let mut ws = map.workspace();
                groups.flat_map(|p| eval(&mut ws, p)).collect()
            }
            Par::Threads(t) => {
                let pool = thread_pool(t)?;
                // Every batch is a task of its own (`with_max_len(1)`), so that a worker
                // that runs out of work can take any batch not started: with rayon's
                // default splitting a two-thread scan made a handful of long runs of
                // batches, and where failing points cluster one of them kept a worker
                // busy while the other idled (a fifth of a refinement level's time).
                // The workspaces go back to a shared stack after each batch instead of
                // being made per task.
                let spare: Mutex<Vec<Box<M::Workspace>>> = Mutex::new(Vec::new());
                let take = || {
                    let ws = spare.lock().ok().and_then(|mut s| s.pop());
                    ws.unwrap_or_else(|| Box::new(map.workspace()))
                };
                pool.install(|| {
                    groups
                        .into_par_iter()
                        .with_max_len(1)
                        .map(|p| {
                            let mut ws = take();
                            let out = eval(&mut ws, p);
                            if let Ok(mut s) = spare.lock() {
                                s.push(ws);
                            }
                            out
                        })
                        .flat_map_iter(|v| v)
                        .collect()
                })
            }
        })
    }

    fn strides(&self) -> Vec<usize> {
        let mut s = vec![1; self.axes.len()];
        for k in (0..self.axes.len().saturating_sub(1)).rev() {
            s[k] = s[k + 1] * self.axes[k + 1].points;
        }
        s
    }

    /// The sign-change cells among `points` (the grid's points in ascending index order:
    /// a contiguous run of them, or the sparse set a [refined](Self::run_refined) scan
    /// evaluated): the cells whose corners all lie among `points` and have values, and in
    /// which every residual component takes both signs (for more unknowns than conditions,
    /// the conditions there are). Each is named by its first corner's linear index, with its
    /// centre in grid coordinates, in grid order.
    pub fn seed_cells(&self, points: &[ScanPoint]) -> Vec<SeedCell> {
        let mut out = Vec::new();
        let dim = self.axes.len();
        let strides = self.strides();
        let lookup = PointLookup::new(points);
        let mut corner_idx = vec![0usize; dim];
        let mut lo: Vec<f64> = Vec::new();
        let mut hi: Vec<f64> = Vec::new();
        for p in points {
            let base = p.index;
            let mut c = base;
            for k in (0..dim).rev() {
                corner_idx[k] = c % self.axes[k].points;
                c /= self.axes[k].points;
            }
            if corner_idx
                .iter()
                .zip(&self.axes)
                .any(|(i, a)| *i + 1 >= a.points)
            {
                continue;
            }
            lo.clear();
            hi.clear();
            let mut ok = true;
            for corner in 0..(1usize << dim) {
                let mut idx = base;
                for k in 0..dim {
                    if corner >> k & 1 == 1 {
                        idx += strides[k];
                    }
                }
                match lookup.get(idx).map(|q| &q.outcome) {
                    Some(Ok((r, _))) => {
                        if lo.is_empty() {
                            lo.extend_from_slice(r);
                            hi.extend_from_slice(r);
                        } else {
                            for i in 0..r.len() {
                                lo[i] = lo[i].min(r[i]);
                                hi[i] = hi[i].max(r[i]);
                            }
                        }
                    }
                    _ => {
                        ok = false;
                        break;
                    }
                }
            }
            if ok && lo.iter().zip(&hi).all(|(l, h)| *l <= 0.0 && *h >= 0.0) {
                let centre = (0..dim)
                    .map(|k| {
                        let a = &self.axes[k];
                        0.5 * (a.value(corner_idx[k]) + a.value(corner_idx[k] + 1))
                    })
                    .collect();
                out.push(SeedCell { base, centre });
            }
        }
        out
    }

    /// The linear index of the last corner of the cell whose first corner is `base`.
    pub fn cell_last_corner(&self, base: usize) -> usize {
        base + self.strides().iter().sum::<usize>()
    }
}

/// A sign-change cell of a scan ([`GridScan::seed_cells`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SeedCell {
    /// Linear index of the cell's first corner (the one with the smallest index).
    pub base: usize,
    /// The cell's centre in grid coordinates.
    pub centre: Vec<f64>,
}

/// The point of a given linear index among a scan's points (ascending indices): by offset
/// when they are a contiguous run, by binary search when they are the sparse set of a
/// refined scan.
pub(crate) struct PointLookup<'a> {
    points: &'a [ScanPoint],
    contiguous: bool,
}

impl<'a> PointLookup<'a> {
    pub(crate) fn new(points: &'a [ScanPoint]) -> Self {
        let contiguous = match (points.first(), points.last()) {
            (Some(a), Some(b)) => b.index - a.index + 1 == points.len(),
            _ => true,
        };
        Self { points, contiguous }
    }

    pub(crate) fn get(&self, index: usize) -> Option<&'a ScanPoint> {
        if self.contiguous {
            let first = self.points.first()?.index;
            self.points.get(index.checked_sub(first)?)
        } else {
            let k = self.points.binary_search_by_key(&index, |p| p.index).ok()?;
            Some(&self.points[k])
        }
    }
}

impl ScanReport {
    /// Number of points whose evaluation failed.
    pub fn failures(&self) -> usize {
        self.points.iter().filter(|p| p.outcome.is_err()).count()
    }

    /// The failed points counted by [`PointFailure::kind`], kinds in alphabetical order.
    pub fn failure_kinds(&self) -> BTreeMap<&'static str, usize> {
        let mut out = BTreeMap::new();
        for p in &self.points {
            if let Err(e) = &p.outcome {
                *out.entry(e.kind()).or_insert(0) += 1;
            }
        }
        out
    }

    /// Newton seeds: the centres (in grid coordinates) of cells whose corners all have
    /// values and in which every residual component takes both signs. For more unknowns
    /// than conditions the same test applies to the conditions there are.
    pub fn seeds(&self) -> Vec<Vec<f64>> {
        self.seed_cells().into_iter().map(|c| c.centre).collect()
    }

    /// The sign-change cells of the whole scan, in grid order ([`GridScan::seed_cells`]).
    pub fn seed_cells(&self) -> Vec<SeedCell> {
        GridScan {
            axes: self.axes.clone(),
        }
        .seed_cells(&self.points)
    }

    /// The zero set of residual component `component` on a 2-D grid: one point on every
    /// grid edge (both ends valid) where the component changes sign, at the linear
    /// interpolate. Edges across which the section time jumps by more than the fraction
    /// `max_jump` of the larger time are skipped: the sign change there comes from the
    /// event switching to another crossing, not from a zero.
    pub fn zero_set(&self, component: usize, max_jump: f64) -> Vec<ZeroPoint> {
        let mut out = Vec::new();
        if self.axes.len() != 2 {
            return out;
        }
        let (n0, n1) = (self.axes[0].points, self.axes[1].points);
        let lookup = PointLookup::new(&self.points);
        for p in &self.points {
            let (i, j) = (p.index / n1, p.index % n1);
            for (di, dj) in [(1, 0), (0, 1)] {
                if i + di >= n0 || j + dj >= n1 {
                    continue;
                }
                let Some(q) = lookup.get((i + di) * n1 + j + dj) else {
                    continue;
                };
                if let (Ok((ra, ta)), Ok((rb, tb))) = (&p.outcome, &q.outcome) {
                    let (a, b) = (ra[component], rb[component]);
                    if (a <= 0.0) != (b <= 0.0) && (ta - tb).abs() <= max_jump * ta.max(*tb) {
                        let s = a / (a - b);
                        out.push(ZeroPoint {
                            grid: p
                                .grid
                                .iter()
                                .zip(&q.grid)
                                .map(|(u, v)| u + s * (v - u))
                                .collect(),
                            residuals: ra.iter().zip(rb).map(|(u, v)| u + s * (v - u)).collect(),
                        });
                    }
                }
            }
        }
        out
    }
}

/// The residuals of the points `pts` of a group whose start is `Ok` (the others keep their
/// failure), all by one [`HalfMap::eval_many`].
fn eval_group<M: HalfMap>(map: &M, pts: &mut [ScanPoint], ws: &mut M::Workspace) {
    let mut ready: Vec<&mut ScanPoint> = pts.iter_mut().filter(|p| p.outcome.is_ok()).collect();
    let mut rs: Vec<Vec<f64>> = ready
        .iter_mut()
        .map(|p| match &mut p.outcome {
            Ok((r, _)) => std::mem::take(r),
            Err(_) => unreachable!("only ready points"),
        })
        .collect();
    let x: Vec<&[f64]> = ready.iter().map(|p| &p.x[..]).collect();
    let mut r: Vec<&mut [f64]> = rs.iter_mut().map(|r| &mut r[..]).collect();
    let results = map.eval_many(&x, &mut r, ws);
    drop(x);
    for ((p, c), r) in ready.into_iter().zip(results).zip(rs) {
        p.outcome = c.map(|c| (r, c.t));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::toy::Squares;

    fn square(points: usize) -> GridScan {
        let axis = Axis {
            lo: -2.0,
            hi: 2.0,
            points,
        };
        GridScan {
            axes: vec![axis, axis],
        }
    }

    #[test]
    fn seeds_are_the_cells_where_every_residual_changes_sign() {
        // x² − 1 and y² − 1 on 8 × 8 points from −2 to 2: each root (±1, ±1) lies inside
        // one cell (spacing 4/7), and only those four cells change sign in both.
        let scan = square(8)
            .run(&Squares::new(2, 1.0), Par::Seq, &|_| {})
            .unwrap();
        assert_eq!(scan.points.len(), 64);
        assert_eq!(scan.failures(), 0);
        let mut seeds = scan.seeds();
        seeds.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let half_cell = 2.0 / 7.0;
        let roots = [[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]];
        assert_eq!(seeds.len(), 4, "{seeds:?}");
        for (s, r) in seeds.iter().zip(roots) {
            assert!(
                (s[0] - r[0]).abs() < half_cell && (s[1] - r[1]).abs() < half_cell,
                "seed {s:?} for root {r:?}"
            );
        }
    }

    #[test]
    fn a_scan_is_the_same_on_every_thread_count() {
        let map = Squares::new(2, 1.0);
        let seq = square(9).run(&map, Par::Seq, &|_| {}).unwrap();
        let par = square(9)
            .run(&map, Par::Threads(NonZeroUsize::new(2).unwrap()), &|_| {})
            .unwrap();
        assert_eq!(format!("{seq:?}"), format!("{par:?}"));
    }

    #[test]
    fn failing_points_are_recorded_and_their_cells_give_no_seeds() {
        // Points with a coordinate beyond 1.5 fail: the cells around (±1, ±1) that reach
        // ±2 have a failing corner, so only cells within [−1.5, 1.5] seed.
        let map = Squares {
            fail_above: 1.5,
            ..Squares::new(2, 1.0)
        };
        let scan = square(9).run(&map, Par::Seq, &|_| {}).unwrap();
        // 9 × 9 points, of which those with a coordinate ±2 fail: 81 − 49.
        assert_eq!(scan.failures(), 32);
        let seeds = scan.seeds();
        assert!(!seeds.is_empty());
        assert!(
            seeds.iter().all(|s| s.iter().all(|v| v.abs() < 1.5)),
            "{seeds:?}"
        );
    }
}
