//! Coarse-to-fine grid scans: the grid's points evaluated only where a residual surface may
//! cross, instead of everywhere.
//!
//! A grid of three or more unknowns at a useful resolution is mostly far from any solution:
//! of the three-link search's 101³ points, the sign-change cells that seed Newton are a few
//! hundred. A refined scan starts on a sub-lattice of the grid (every `s`-th point on each
//! axis, the last point always included), and keeps, level after level with the strides
//! halved, only the cells that may hold a sign change of the grid below them, with their
//! neighbours; at stride 1 its cells are cells of the grid itself. Every point it evaluates
//! is a point of the grid, with the value a uniform scan gives it, so its sign-change cells
//! are sign-change cells of the uniform scan: a subset, and the same set wherever the
//! refinement reached every one.
//!
//! A cell of a coarse level is refined when
//!
//! - some of its corners failed and some did not (the boundary of a failing region), or
//! - every residual component may vanish in it: the component takes both signs on the
//!   corners, or the corner value nearest zero is within [`REACH`] times the component's
//!   spread over the corners (its largest minus its smallest value), so that a bend of
//!   the component inside the cell could still reach zero;
//!
//! and so is every cell next to one refined by the second rule (faces, edges and corners),
//! so that a residual surface that crosses a cell's corner lattice only inside its
//! neighbour is still followed. (The neighbours of a cell at the edge of a failing region
//! are at that edge too, or judged by their own residuals, or failed.) A cell whose corners
//! all failed is left.
//!
//! At the last level only the sign-change cells are read from the points, and a cell with a
//! failed corner is not one. So the last level's points are evaluated in rounds (the
//! midpoints of the coarser cells' edges first, then of their faces, then their centres),
//! and a point every grid cell of which already has a failed corner is left out
//! ([`RefineLevel::skipped`]): failing points are the dearest (they integrate to the
//! section's `t_max`), and the sign-change cells are those of the whole level.
//!
//! What was examined and evaluated at each level is returned ([`Refinement`]), so that a
//! user can judge how completely the grid was covered.

use std::collections::{BTreeSet, HashMap};

use crate::error::SearchError;
use crate::halfmap::HalfMap;
use crate::scan::{GridScan, Par, Progress, RefineLevel, Refinement, ScanPoint, ScanReport};

/// At least this many intervals of the coarsest level on every refined axis.
pub const MIN_COARSE_INTERVALS: usize = 8;

/// The coarsest stride on any axis (three levels above the grid).
pub const MAX_STRIDE: usize = 8;

/// Fewest axes of a grid that is refined: one- and two-dimensional grids are scanned
/// uniformly (they are cheap, and their zero sets are drawn whole).
pub const MIN_REFINED_AXES: usize = 3;

/// A residual component may vanish in a cell when its corner value nearest zero is within
/// this multiple of its spread over the corners.
pub const REACH: f64 = 1.0;

impl GridScan {
    /// The strides of a refined scan's coarsest level, per axis: the largest power of two
    /// up to [`MAX_STRIDE`] that leaves at least [`MIN_COARSE_INTERVALS`] intervals on the
    /// axis (1 for an axis too short for that, and for every axis of a grid with fewer
    /// than [`MIN_REFINED_AXES`] axes).
    pub fn coarse_strides(&self) -> Vec<usize> {
        if self.axes.len() < MIN_REFINED_AXES {
            return vec![1; self.axes.len()];
        }
        self.axes
            .iter()
            .map(|a| {
                let mut s = 1;
                while 2 * s <= MAX_STRIDE && (a.points - 1) / (2 * s) >= MIN_COARSE_INTERVALS {
                    s *= 2;
                }
                s
            })
            .collect()
    }

    /// Whether a refined scan of this grid evaluates fewer points than a uniform one can:
    /// some axis has a coarse stride above 1.
    pub fn refinable(&self) -> bool {
        self.coarse_strides().iter().any(|&s| s > 1)
    }

    /// A coarse-to-fine scan (module docs): the report's `points` are the evaluated grid
    /// points only, in grid order, and its `refinement` says what each level covered. A
    /// grid that is not [`refinable`](Self::refinable) is scanned whole, as by
    /// [`run`](Self::run). Progress counts the points evaluated, the total growing level
    /// by level.
    ///
    /// # Errors
    /// As [`run`](Self::run).
    pub fn run_refined<M: HalfMap>(
        &self,
        map: &M,
        par: Par,
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<ScanReport, SearchError> {
        self.check(map)?;
        let mut strides = self.coarse_strides();
        if strides.iter().all(|&s| s == 1) {
            return self.run(map, par, progress);
        }
        let lattice = Lattice::new(self);
        let mut points: Vec<ScanPoint> = Vec::new();
        let mut at: HashMap<usize, usize> = HashMap::new();
        let mut cells: BTreeSet<usize> = lattice.all_cells(&strides);
        let mut coarser = strides.clone();
        let mut levels = Vec::new();
        loop {
            let mut need: BTreeSet<usize> = BTreeSet::new();
            for &c in &cells {
                lattice.for_corners(c, &strides, |i| {
                    if !at.contains_key(&i) {
                        need.insert(i);
                    }
                });
            }
            let need: Vec<usize> = need.into_iter().collect();
            let last = strides.iter().all(|&s| s == 1);
            let before = points.len();
            let mut evaluated = Evaluated {
                lattice: &lattice,
                points: &mut points,
                at: &mut at,
            };
            let skipped = if last {
                evaluated.last_level(self, map, par, &need, &coarser, progress)?
            } else {
                evaluated.evaluate(self, map, par, &need, before + need.len(), progress)?;
                0
            };
            let mut level = RefineLevel {
                strides: strides.clone(),
                cells: cells.len(),
                refined: 0,
                at_failures: 0,
                at_residuals: 0,
                points: points.len() - before,
                skipped,
            };
            if last {
                levels.push(level);
                break;
            }
            let (refined, at_failures, at_residuals) =
                lattice.refined(&cells, &strides, |i| &points[at[&i]].outcome);
            level.refined = refined.len();
            level.at_failures = at_failures;
            level.at_residuals = at_residuals;
            levels.push(level);
            let finer: Vec<usize> = strides.iter().map(|&s| (s / 2).max(1)).collect();
            cells = refined
                .iter()
                .flat_map(|&c| lattice.children(c, &strides, &finer))
                .collect();
            coarser = std::mem::replace(&mut strides, finer);
        }
        points.sort_by_key(|p| p.index);
        Ok(ScanReport {
            axes: self.axes.clone(),
            points,
            refinement: Some(Refinement { levels }),
        })
    }
}

/// The points a refined scan has evaluated, in the order evaluated, with each one's
/// position among them by grid index.
struct Evaluated<'a> {
    lattice: &'a Lattice,
    points: &'a mut Vec<ScanPoint>,
    at: &'a mut HashMap<usize, usize>,
}

/// Where a grid point stands while the last level runs ([`Evaluated::last_level`]).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Known {
    /// Evaluated, with residuals.
    Valid,
    /// Evaluated, failed.
    Failed,
    /// Of this level, not evaluated yet.
    Pending,
    /// Neither evaluated nor of this level.
    Absent,
}

impl Evaluated<'_> {
    /// Evaluates the grid points `run` and adds them, progress counting up from the points
    /// evaluated so far towards `total`.
    fn evaluate<M: HalfMap>(
        &mut self,
        grid: &GridScan,
        map: &M,
        par: Par,
        run: &[usize],
        total: usize,
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<(), SearchError> {
        let before = self.points.len();
        let fresh = grid.run_indices(map, par, run, &|p: Progress| {
            progress(Progress {
                done: before + p.done,
                total,
            })
        })?;
        for p in fresh {
            self.at.insert(p.index, self.points.len());
            self.points.push(p);
        }
        Ok(())
    }

    /// The last level of a refined scan (stride 1 on every axis): evaluates its points
    /// `need` (ascending grid indices; `coarser` are the strides of the level above) in rounds,
    /// first those off the level above's lattice on one axis (the midpoints of its cells'
    /// edges), then on two, and so on. Before each round a point is left out when every
    /// grid cell it is a corner of already has a failed corner: such a cell cannot be a
    /// sign-change cell whatever the point gives, and nothing after the last level reads
    /// a point but the sign-change cells. The sign-change cells are therefore those the
    /// whole level gives, while the points left out are mostly failing ones, which
    /// integrate to the section's `t_max` and are the dearest of the scan. Returns how
    /// many were left out.
    fn last_level<M: HalfMap>(
        &mut self,
        grid: &GridScan,
        map: &M,
        par: Par,
        need: &[usize],
        coarser: &[usize],
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<usize, SearchError> {
        let off_lattice = |i: usize| {
            let idx = self.lattice.split(i);
            idx.iter()
                .zip(coarser)
                .filter(|(c, s)| *c % *s != 0)
                .count()
        };
        let start = self.points.len();
        let mut skipped = 0;
        for round in 0..=coarser.len() {
            let known = |i: usize| match self.at.get(&i) {
                Some(&k) if self.points[k].outcome.is_ok() => Known::Valid,
                Some(_) => Known::Failed,
                None if need.binary_search(&i).is_ok() => Known::Pending,
                None => Known::Absent,
            };
            let (run, left): (Vec<usize>, Vec<usize>) = need
                .iter()
                .copied()
                .filter(|&i| off_lattice(i) == round)
                .partition(|&i| self.lattice.in_live_cell(i, known));
            skipped += left.len();
            let done = self.points.len() - start;
            let total = self.points.len() + need.len() - done - skipped;
            self.evaluate(grid, map, par, &run, total, progress)?;
        }
        Ok(skipped)
    }
}

/// The grid's index arithmetic for cells of a level: a cell is named by the linear index
/// of its first corner, which lies on the level's lattice (a multiple of the stride on each
/// axis); it reaches one stride further on each axis, or to the grid's last point.
struct Lattice {
    points: Vec<usize>,
    lin: Vec<usize>,
}

impl Lattice {
    fn new(grid: &GridScan) -> Self {
        let points: Vec<usize> = grid.axes.iter().map(|a| a.points).collect();
        let mut lin = vec![1usize; points.len()];
        for k in (0..points.len().saturating_sub(1)).rev() {
            lin[k] = lin[k + 1] * points[k + 1];
        }
        Self { points, lin }
    }

    fn split(&self, mut index: usize) -> Vec<usize> {
        let mut out = vec![0; self.points.len()];
        for k in (0..self.points.len()).rev() {
            out[k] = index % self.points[k];
            index /= self.points[k];
        }
        out
    }

    fn join(&self, idx: &[usize]) -> usize {
        idx.iter().zip(&self.lin).map(|(i, l)| i * l).sum()
    }

    /// The far end of a cell starting at `b` with stride `s` on an axis of `n` points.
    fn end(b: usize, s: usize, n: usize) -> usize {
        (b + s).min(n - 1)
    }

    /// Every cell of the level with strides `s`.
    fn all_cells(&self, s: &[usize]) -> BTreeSet<usize> {
        let mut out = BTreeSet::new();
        let mut idx = vec![0usize; self.points.len()];
        'outer: loop {
            out.insert(self.join(&idx));
            for k in (0..idx.len()).rev() {
                idx[k] += s[k];
                if idx[k] < self.points[k] - 1 {
                    continue 'outer;
                }
                idx[k] = 0;
            }
            return out;
        }
    }

    /// Calls `f` with the linear index of every corner of cell `c` at strides `s`.
    fn for_corners(&self, c: usize, s: &[usize], mut f: impl FnMut(usize)) {
        let b = self.split(c);
        let dim = b.len();
        let mut idx = vec![0usize; dim];
        for corner in 0..(1usize << dim) {
            for k in 0..dim {
                idx[k] = if corner >> k & 1 == 1 {
                    Self::end(b[k], s[k], self.points[k])
                } else {
                    b[k]
                };
            }
            f(self.join(&idx));
        }
    }

    /// Whether grid point `p` is a corner of a grid cell (stride 1) that may still be a
    /// sign-change cell, given what `known` says of each point: every corner evaluated or
    /// pending, none failed.
    fn in_live_cell(&self, p: usize, known: impl Fn(usize) -> Known) -> bool {
        let at = self.split(p);
        let dim = at.len();
        let ones = vec![1; dim];
        let mut base = vec![0usize; dim];
        'cells: for code in 0..(1usize << dim) {
            for k in 0..dim {
                let back = code >> k & 1;
                if at[k] < back || at[k] - back + 1 >= self.points[k] {
                    continue 'cells;
                }
                base[k] = at[k] - back;
            }
            let mut live = true;
            self.for_corners(self.join(&base), &ones, |q| {
                live &= matches!(known(q), Known::Valid | Known::Pending);
            });
            if live {
                return true;
            }
        }
        false
    }

    /// The cells of `cells` (at strides `s`) to refine by the module's rules, with their
    /// neighbours on the same lattice, and how many of `cells` each rule picked (failures,
    /// residuals).
    fn refined<'a, E: 'a>(
        &self,
        cells: &BTreeSet<usize>,
        s: &[usize],
        outcome: impl Fn(usize) -> &'a Result<(Vec<f64>, f64), E>,
    ) -> (BTreeSet<usize>, usize, usize) {
        let mut out = BTreeSet::new();
        let (mut at_failures, mut at_residuals) = (0, 0);
        let mut lo: Vec<f64> = Vec::new();
        let mut hi: Vec<f64> = Vec::new();
        for &c in cells {
            let (mut ok, mut failed) = (0usize, 0usize);
            lo.clear();
            hi.clear();
            self.for_corners(c, s, |i| match outcome(i) {
                Ok((r, _)) => {
                    ok += 1;
                    if lo.is_empty() {
                        lo.extend_from_slice(r);
                        hi.extend_from_slice(r);
                    } else {
                        for (j, v) in r.iter().enumerate() {
                            lo[j] = lo[j].min(*v);
                            hi[j] = hi[j].max(*v);
                        }
                    }
                }
                Err(_) => failed += 1,
            });
            let boundary = failed > 0 && ok > 0;
            let may_vanish = failed == 0 && lo.iter().zip(&hi).all(|(&l, &h)| may_vanish(l, h));
            at_failures += usize::from(boundary);
            at_residuals += usize::from(may_vanish);
            if may_vanish {
                self.with_neighbours(c, s, &mut out);
            } else if boundary {
                out.insert(c);
            }
        }
        (out, at_failures, at_residuals)
    }

    /// Inserts cell `c` and its neighbours at strides `s` (offsets −1, 0, 1 stride on
    /// every axis, inside the grid) into `out`.
    fn with_neighbours(&self, c: usize, s: &[usize], out: &mut BTreeSet<usize>) {
        let b = self.split(c);
        let dim = b.len();
        let mut idx = vec![0usize; dim];
        'offsets: for code in 0..3usize.pow(dim as u32) {
            let mut rest = code;
            for k in 0..dim {
                let d = rest % 3;
                rest /= 3;
                idx[k] = match d {
                    0 => b[k],
                    1 if b[k] >= s[k] => b[k] - s[k],
                    2 if b[k] + s[k] < self.points[k] - 1 => b[k] + s[k],
                    _ => continue 'offsets,
                };
            }
            out.insert(self.join(&idx));
        }
    }

    /// The cells at strides `fine` inside cell `c` at strides `s`.
    fn children(&self, c: usize, s: &[usize], fine: &[usize]) -> Vec<usize> {
        let b = self.split(c);
        let dim = b.len();
        let per_axis: Vec<Vec<usize>> = (0..dim)
            .map(|k| {
                let e = Self::end(b[k], s[k], self.points[k]);
                (b[k]..e).step_by(fine[k]).collect()
            })
            .collect();
        let mut out = Vec::new();
        let mut pick = vec![0usize; dim];
        let mut idx = vec![0usize; dim];
        'outer: loop {
            for k in 0..dim {
                idx[k] = per_axis[k][pick[k]];
            }
            out.push(self.join(&idx));
            for k in (0..dim).rev() {
                pick[k] += 1;
                if pick[k] < per_axis[k].len() {
                    continue 'outer;
                }
                pick[k] = 0;
            }
            return out;
        }
    }
}

/// Whether a component with corner values from `lo` to `hi` may vanish in the cell
/// (module docs). A NaN bound counts as possible.
fn may_vanish(lo: f64, hi: f64) -> bool {
    let nearest = if lo > 0.0 {
        lo
    } else if hi < 0.0 {
        -hi
    } else {
        return true;
    };
    !(nearest > REACH * (hi - lo))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scan::Axis;
    use crate::toy::Squares;

    fn cube(points: usize) -> GridScan {
        let axis = Axis {
            lo: -2.0,
            hi: 2.0,
            points,
        };
        GridScan {
            axes: vec![axis; 3],
        }
    }

    #[test]
    fn strides_leave_enough_coarse_intervals() {
        assert_eq!(cube(101).coarse_strides(), vec![8, 8, 8]);
        assert_eq!(cube(33).coarse_strides(), vec![4, 4, 4]);
        assert_eq!(cube(17).coarse_strides(), vec![2, 2, 2]);
        assert_eq!(cube(16).coarse_strides(), vec![1, 1, 1]);
        assert!(!cube(16).refinable());
        let mut flat = cube(101);
        flat.axes.truncate(2);
        assert_eq!(flat.coarse_strides(), vec![1, 1]);
    }

    #[test]
    fn a_refined_scan_finds_the_uniform_scans_cells_with_fewer_points() {
        // x² − 0.8, y² − 0.8, z² − 0.8 on 65³ points: eight roots (±0.894…, …), none on a
        // grid plane, so each lies in one cell.
        let map = Squares::new(3, 0.8);
        let grid = cube(65);
        let uniform = grid.run(&map, Par::Seq, &|_| {}).unwrap();
        let refined = grid.run_refined(&map, Par::Seq, &|_| {}).unwrap();
        assert_eq!(refined.seed_cells(), uniform.seed_cells());
        assert_eq!(uniform.seed_cells().len(), 8);
        let r = refined.refinement.as_ref().unwrap();
        assert_eq!(r.points(), refined.points.len());
        assert!(refined.points.len() * 4 < uniform.points.len(), "{r:?}");
        assert_eq!(r.levels.first().unwrap().strides, vec![8, 8, 8]);
        assert_eq!(r.levels.last().unwrap().strides, vec![1, 1, 1]);
        // Every evaluated point has the uniform scan's value.
        for p in &refined.points {
            assert_eq!(p, &uniform.points[p.index]);
        }
    }

    #[test]
    fn a_refined_scan_is_the_same_on_every_thread_count() {
        let map = Squares::new(3, 0.7);
        let grid = cube(33);
        let seq = grid.run_refined(&map, Par::Seq, &|_| {}).unwrap();
        let par = grid
            .run_refined(
                &map,
                Par::Threads(std::num::NonZeroUsize::new(2).unwrap()),
                &|_| {},
            )
            .unwrap();
        assert_eq!(format!("{seq:?}"), format!("{par:?}"));
    }

    #[test]
    fn cells_at_the_edge_of_failing_points_are_refined() {
        // Points with a coordinate beyond 1.5 fail; the roots at ±1 stay inside.
        let map = Squares {
            fail_above: 1.5,
            ..Squares::new(3, 0.8)
        };
        let grid = cube(41);
        let uniform = grid.run(&map, Par::Seq, &|_| {}).unwrap();
        let refined = grid.run_refined(&map, Par::Seq, &|_| {}).unwrap();
        assert_eq!(refined.seed_cells(), uniform.seed_cells());
        assert!(refined.failures() > 0);
    }

    #[test]
    fn the_last_level_leaves_out_points_whose_cells_all_have_a_failed_corner() {
        // The roots at ±0.894 lie in cells one spacing (0.1) from points that fail (beyond
        // ±0.95): their sign-change cells share corners with cells that have failed
        // corners, and must keep them.
        let map = Squares {
            fail_above: 0.95,
            ..Squares::new(3, 0.8)
        };
        let grid = cube(41);
        let uniform = grid.run(&map, Par::Seq, &|_| {}).unwrap();
        let refined = grid.run_refined(&map, Par::Seq, &|_| {}).unwrap();
        assert_eq!(uniform.seed_cells().len(), 8);
        assert_eq!(refined.seed_cells(), uniform.seed_cells());
        let levels = &refined.refinement.as_ref().unwrap().levels;
        let last = levels.last().unwrap();
        assert!(last.skipped > 0, "{levels:?}");
        assert!(levels[..levels.len() - 1].iter().all(|l| l.skipped == 0));
        // The roots' cells share corners with cells that have failed corners (one step
        // further out on an axis): those corners were kept.
        let lattice = Lattice::new(&grid);
        let kept_next_to_failures = refined
            .seed_cells()
            .iter()
            .filter(|c| {
                let b = lattice.split(c.base);
                (0..3).any(|k| {
                    let mut far = b.clone();
                    far[k] += if c.centre[k] > 0.0 { 2 } else { 0 };
                    far[k] = far[k].wrapping_sub(usize::from(c.centre[k] < 0.0));
                    uniform.points[lattice.join(&far)].outcome.is_err()
                })
            })
            .count();
        assert_eq!(kept_next_to_failures, 8);
        for p in &refined.points {
            assert_eq!(p, &uniform.points[p.index]);
        }
    }

    #[test]
    fn a_component_may_vanish_when_its_nearest_corner_is_within_its_spread() {
        assert!(may_vanish(-1.0, 1.0));
        assert!(may_vanish(0.5, 1.5));
        assert!(!may_vanish(2.5, 3.0));
        assert!(!may_vanish(-3.0, -2.5));
        assert!(may_vanish(f64::NAN, 1.0));
    }
}
