//! Fewer Newton solves from a scan: the sign-change cells gathered into clusters of
//! face-neighbours, each cluster solved a few cells at a time in grid order until one of
//! its solves converges to a root inside the cluster.
//!
//! Around a root of a square system (as many conditions as unknowns) the cells that change
//! sign in every residual are a few face-neighbours, and Newton from any of them reaches
//! that root: solving the first that does and leaving the others out loses nothing but
//! copies. A cluster whose solves fail, or converge to roots outside it, is solved on, cell
//! after cell, so a cluster on a discontinuity of the map costs what it did before.
//!
//! The choice is a function of the whole scan's cells and of the solves' results only
//! (never of the order in which threads finish), so the shards of a scan, merged, give the
//! solves of an unsharded run.

use rayon::prelude::*;

use crate::error::SearchError;
use crate::newton::NewtonReport;
use crate::scan::{thread_pool, GridScan, Par};

/// The clusters of `bases` (the first corners of sign-change cells of `grid`, ascending):
/// cells sharing a face are in one cluster. Each cluster lists indices into `bases`,
/// ascending; clusters come in the order of their first cell.
pub fn cell_clusters(grid: &GridScan, bases: &[usize]) -> Vec<Vec<usize>> {
    let dim = grid.axes.len();
    let mut strides = vec![1usize; dim];
    for k in (0..dim.saturating_sub(1)).rev() {
        strides[k] = strides[k + 1] * grid.axes[k + 1].points;
    }
    let mut parent: Vec<usize> = (0..bases.len()).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for (i, &b) in bases.iter().enumerate() {
        for s in &strides {
            // A cell's base plus one stride is the base of its face-neighbour along that
            // axis (a cell's index on every axis is below the last point, so no wrap).
            if let Ok(j) = bases.binary_search(&(b + s)) {
                let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                if ri != rj {
                    parent[ri.max(rj)] = ri.min(rj);
                }
            }
        }
    }
    let mut slot = vec![usize::MAX; bases.len()];
    let mut out: Vec<Vec<usize>> = Vec::new();
    for i in 0..bases.len() {
        let r = root(&mut parent, i);
        if slot[r] == usize::MAX {
            slot[r] = out.len();
            out.push(Vec::new());
        }
        out[slot[r]].push(i);
    }
    out
}

/// Newton from the sign-change cells `cells` (`(base, start)` in grid order, the starts
/// in grid coordinates), a cluster ([`cell_clusters`]) at a time: each cluster solves its
/// cells in grid order in batches (one cell in each of the first two, then twice as many
/// each time), through `solve` (which solves cell `i`, an index into `cells`, with one
/// thread's `workspace`), until it is settled: one of its solves converged to a point
/// within one cell spacing of the cluster's cells on every axis. Returns each cell's solve,
/// `None` for the cells left out.
///
/// A cluster's batches depend on its own solves only, so clusters run side by side with
/// `par` (the cells of a batch too) and the cells solved do not depend on the thread count
/// or on which solve finishes first.
///
/// # Errors
/// What `solve` returns, or [`SearchError::Invalid`] when the thread pool cannot be built.
pub fn solve_clustered<W, E>(
    grid: &GridScan,
    cells: &[(usize, Vec<f64>)],
    par: Par,
    workspace: impl Fn() -> W + Sync + Send,
    solve: impl Fn(usize, &mut W) -> Result<NewtonReport, E> + Sync + Send,
) -> Result<Vec<Option<NewtonReport>>, E>
where
    E: Send + From<SearchError>,
{
    let bases: Vec<usize> = cells.iter().map(|c| c.0).collect();
    let clusters = cell_clusters(grid, &bases);
    let spacing: Vec<f64> = grid
        .axes
        .iter()
        .map(|a| (a.hi - a.lo) / (a.points - 1) as f64)
        .collect();
    let batch = Batch {
        parallel: par != Par::Seq,
        workspace: &workspace,
        solve: &solve,
    };
    let settle = |members: &Vec<usize>| {
        let cluster_box = cluster_box(cells, members, &spacing);
        let inside = |x: &[f64]| {
            x.iter()
                .zip(&cluster_box)
                .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
        };
        let mut solved: Vec<(usize, NewtonReport)> = Vec::new();
        let (mut next, mut size, mut round) = (0usize, 1usize, 0usize);
        while next < members.len() {
            let end = (next + size).min(members.len());
            let take = &members[next..end];
            solved.extend(take.iter().copied().zip(batch.run(take)?));
            next = end;
            if solved.iter().any(|(_, nr)| nr.converged() && inside(&nr.x)) {
                break;
            }
            round += 1;
            if round >= 2 {
                size *= 2;
            }
        }
        Ok::<_, E>(solved)
    };
    let per_cluster: Vec<Vec<(usize, NewtonReport)>> = match par {
        Par::Seq => clusters.iter().map(settle).collect::<Result<_, E>>()?,
        Par::Threads(t) => {
            thread_pool(t)?.install(|| clusters.par_iter().map(settle).collect::<Result<_, E>>())?
        }
    };
    let mut out: Vec<Option<NewtonReport>> = vec![None; cells.len()];
    for (i, nr) in per_cluster.into_iter().flatten() {
        out[i] = Some(nr);
    }
    Ok(out)
}

/// `solve` of every index `0..n` with `par` (one `workspace` per thread), the results in
/// the order of the indices.
///
/// # Errors
/// What `solve` returns, or [`SearchError::Invalid`] when the thread pool cannot be built.
pub(crate) fn solve_every<W, T, E>(
    n: usize,
    par: Par,
    workspace: impl Fn() -> W + Sync + Send,
    solve: impl Fn(usize, &mut W) -> Result<T, E> + Sync + Send,
) -> Result<Vec<T>, E>
where
    T: Send,
    E: Send + From<SearchError>,
{
    let all: Vec<usize> = (0..n).collect();
    let batch = Batch {
        parallel: par != Par::Seq,
        workspace: &workspace,
        solve: &solve,
    };
    match par {
        Par::Seq => batch.run(&all),
        Par::Threads(t) => thread_pool(t)?.install(|| batch.run(&all)),
    }
}

/// A cluster's box: its cells' starts, grown by one spacing on each axis.
fn cluster_box(cells: &[(usize, Vec<f64>)], members: &[usize], spacing: &[f64]) -> Vec<(f64, f64)> {
    (0..spacing.len())
        .map(|k| {
            let (lo, hi) = members
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &i| {
                    let v = cells[i].1[k];
                    (l.min(v), h.max(v))
                });
            (lo - spacing[k].abs(), hi + spacing[k].abs())
        })
        .collect()
}

/// Solves batches of cells, in the current thread pool when `parallel`.
struct Batch<'a, WF, SF> {
    parallel: bool,
    workspace: &'a WF,
    solve: &'a SF,
}

impl<WF, SF> Batch<'_, WF, SF> {
    /// The solves of `take`, in its order.
    fn run<W, T, E>(&self, take: &[usize]) -> Result<Vec<T>, E>
    where
        WF: Fn() -> W + Sync,
        SF: Fn(usize, &mut W) -> Result<T, E> + Sync,
        T: Send,
        E: Send,
    {
        if self.parallel {
            take.par_iter()
                .map_init(self.workspace, |ws, &i| (self.solve)(i, ws))
                .collect()
        } else {
            let mut ws = (self.workspace)();
            take.iter().map(|&i| (self.solve)(i, &mut ws)).collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;

    use super::{cell_clusters, solve_clustered};
    use crate::error::SearchError;
    use crate::newton::{Newton, NewtonReport, NewtonStatus};
    use crate::report::{cell_starts, distinct, solve_starts};
    use crate::scan::{Axis, GridScan, Par};
    use crate::toy::Squares;

    fn grid(points: usize) -> GridScan {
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
    fn the_cells_around_a_root_are_one_cluster_and_one_solve_finds_it() {
        // On 9 points from −2 to 2 the roots (±1, ±1) of x² − 1, y² − 1 are grid points:
        // each lies in the corner of four sign-change cells, which share faces.
        let map = Squares::new(2, 1.0);
        let g = grid(9);
        let scan = g.run(&map, Par::Seq, &|_| {}).unwrap();
        let cells = cell_starts(&map, &scan.seed_cells());
        assert_eq!(cells.len(), 16);
        let bases: Vec<usize> = cells.iter().map(|c| c.0).collect();
        let clusters = cell_clusters(&g, &bases);
        assert_eq!(clusters.len(), 4, "{clusters:?}");
        assert!(clusters.iter().all(|c| c.len() == 4), "{clusters:?}");
        let asked = Mutex::new(Vec::new());
        let solves = solve_clustered(
            &g,
            &cells,
            Par::Seq,
            || (),
            |i, ws| {
                asked.lock().unwrap().push(i);
                Ok::<_, SearchError>(Newton::default().solve(&map, &cells[i].1, ws))
            },
        )
        .unwrap();
        // The first cell of each cluster, each converging inside its cluster.
        let asked = asked.into_inner().unwrap();
        assert_eq!(asked, clusters.iter().map(|c| c[0]).collect::<Vec<_>>());
        let kept: Vec<NewtonReport> = solves.into_iter().flatten().collect();
        assert_eq!(kept.len(), 4);
        let all: Vec<Vec<f64>> = cells.iter().map(|c| c.1.clone()).collect();
        let every = solve_starts(&map, &all, &Newton::default(), Par::Seq).unwrap();
        let (a, b) = (
            distinct(&kept, &[None, None], &[1.0, 1.0], 1e-7),
            distinct(&every, &[None, None], &[1.0, 1.0], 1e-7),
        );
        let xs = |v: &[&NewtonReport]| v.iter().map(|r| r.x.clone()).collect::<Vec<_>>();
        assert_eq!(xs(&a), xs(&b), "the same roots, from the same cells");
    }

    fn report(x: Vec<f64>, status: NewtonStatus) -> NewtonReport {
        NewtonReport {
            x,
            residual: vec![0.0; 2],
            residual_norm: 0.0,
            iterations: 1,
            status,
        }
    }

    #[test]
    fn a_cluster_is_solved_on_until_a_solve_lands_inside_it() {
        // A row of five neighbouring cells (one cluster) on a 9 × 9 grid: the first solve
        // fails, the second converges far outside, the next two (the third round's two)
        // converge inside, and the fifth is left out.
        let g = grid(9);
        let h = 0.5;
        let cells: Vec<(usize, Vec<f64>)> = (0..5)
            .map(|j| (9 + 1 + j, vec![-2.0 + 1.5 * h, -2.0 + (1.5 + j as f64) * h]))
            .collect();
        let answer = |i: usize| match i {
            0 => report(cells[0].1.clone(), NewtonStatus::Stalled),
            1 => report(vec![1.9, 1.9], NewtonStatus::Converged),
            _ => report(cells[i].1.clone(), NewtonStatus::Converged),
        };
        let asked = Mutex::new(Vec::new());
        let solves = solve_clustered(
            &g,
            &cells,
            Par::Seq,
            || (),
            |i, _: &mut ()| {
                asked.lock().unwrap().push(i);
                Ok::<_, SearchError>(answer(i))
            },
        )
        .unwrap();
        // Batches [0], [1], [2, 3]: the third settles the cluster.
        assert_eq!(asked.into_inner().unwrap(), vec![0, 1, 2, 3]);
        // On two threads, the same cells (their order of solving is the pool's).
        let two = solve_clustered(
            &g,
            &cells,
            Par::Threads(std::num::NonZeroUsize::new(2).unwrap()),
            || (),
            |i, _: &mut ()| Ok::<_, SearchError>(answer(i)),
        )
        .unwrap();
        assert_eq!(two, solves);
        assert_eq!(
            solves.iter().map(Option::is_some).collect::<Vec<_>>(),
            [true, true, true, true, false]
        );
    }
}
