//! Fewer Newton solves from a scan: the sign-change cells gathered into clusters of
//! face-neighbours, each cluster solved a few cells at a time in grid order until one of
//! its solves converges to a root inside the cluster, and every solve ended once it reaches
//! a root that a solve of an earlier round converged to.
//!
//! Around a root of a square system (as many conditions as unknowns) the cells that change
//! sign in every residual are a few face-neighbours, and Newton from any of them reaches
//! that root: solving the first that does and leaving the others out loses nothing but
//! copies. A cluster whose solves fail, or converge to roots outside it, is solved on, cell
//! after cell, so a cluster on a discontinuity of the map costs what it did before. Its
//! solves often converge to roots found already (on a coarse grid, many clusters' solves
//! leave their clusters for the same few roots): those end as they come within the
//! de-duplication tolerance of one ([`KnownRoots`]).
//!
//! The choice is a function of the whole scan's cells and of the solves' results only
//! (never of the order in which threads finish), so the shards of a scan, merged, give the
//! solves of an unsharded run.

use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use crate::error::SearchError;
use crate::newton::{KnownRoots, NewtonReport};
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
/// each time), through `solve` (which solves every cell that a [`Cells`] queue hands it,
/// indices into `cells`, with one thread's `workspace`, given the roots known so far; see
/// [`one_by_one`] for a `solve` of one cell at a time), until it is settled: one of its
/// solves converged to a point within one cell spacing of the cluster's cells on every
/// axis. Returns each cell's solve, `None` for the cells left out.
///
/// The clusters go in rounds: round k solves the k-th batch of every cluster not yet
/// settled, side by side with `par`. `known` (empty, with the unknowns' periods and the
/// tolerance to join within) gains the roots converged in each round, in the order of the
/// cells, and `solve` is handed the roots of the rounds before its own, so that a solve
/// may end where an earlier one converged ([`Newton::solve_joining`](crate::Newton::solve_joining)).
/// What each round solves and knows depends on the earlier rounds' results only, so the
/// cells solved and their solves do not depend on the thread count or on which solve
/// finishes first.
///
/// # Errors
/// What `solve` returns, or [`SearchError::Invalid`] when the thread pool cannot be built.
pub fn solve_clustered<W, E>(
    grid: &GridScan,
    cells: &[(usize, Vec<f64>)],
    par: Par,
    mut known: KnownRoots,
    workspace: impl Fn() -> W + Sync + Send,
    solve: impl Fn(&mut Cells<'_>, &mut W, &KnownRoots) -> Result<Vec<(usize, NewtonReport)>, E>
        + Sync
        + Send,
) -> Result<Vec<Option<NewtonReport>>, E>
where
    E: Send + From<SearchError>,
{
    let bases: Vec<usize> = cells.iter().map(|c| c.0).collect();
    let spacing: Vec<f64> = grid
        .axes
        .iter()
        .map(|a| (a.hi - a.lo) / (a.points - 1) as f64)
        .collect();
    let mut clusters: Vec<Cluster> = cell_clusters(grid, &bases)
        .into_iter()
        .map(|members| Cluster {
            bounds: cluster_box(cells, &members, &spacing),
            members,
            next: 0,
            size: 1,
            round: 0,
            settled: false,
        })
        .collect();
    let mut out: Vec<Option<NewtonReport>> = vec![None; cells.len()];
    let mut rounds = || -> Result<(), E> {
        loop {
            // This round's cells, cluster by cluster, each with its cluster.
            let mut take: Vec<(usize, usize)> = Vec::new();
            for (c, cl) in clusters.iter_mut().enumerate() {
                if cl.settled || cl.next >= cl.members.len() {
                    continue;
                }
                let end = (cl.next + cl.size).min(cl.members.len());
                take.extend(cl.members[cl.next..end].iter().map(|&i| (c, i)));
                cl.next = end;
                cl.round += 1;
                if cl.round >= 2 {
                    cl.size *= 2;
                }
            }
            if take.is_empty() {
                return Ok(());
            }
            // Each thread solves from one queue of the round's cells, `width` at a time.
            let threads = if par == Par::Seq {
                1
            } else {
                rayon::current_num_threads()
            };
            let width = take.len().div_ceil(2 * threads).clamp(1, LOCKSTEP_WIDTH);
            let next = AtomicUsize::new(0);
            let run = |ws: &mut W| {
                let mut q = Cells {
                    take: &take,
                    next: &next,
                    width,
                };
                solve(&mut q, ws, &known)
            };
            let solved: Vec<Vec<(usize, NewtonReport)>> = if par == Par::Seq {
                vec![run(&mut workspace())?]
            } else {
                (0..threads)
                    .into_par_iter()
                    .map_init(&workspace, |ws, _| run(ws))
                    .collect::<Result<_, E>>()?
            };
            for (i, nr) in solved.into_iter().flatten() {
                out[i] = Some(nr);
            }
            for (c, i) in take {
                let Some(nr) = out[i].as_ref() else {
                    return Err(SearchError::Invalid {
                        place: format!("Newton from sign-change cell {i}"),
                        reason: "the solve returned no report for it (a solve must report \
                                 every cell its queue hands out, and take them all)"
                            .into(),
                    }
                    .into());
                };
                let cl = &mut clusters[c];
                if nr.converged() && cl.contains(&nr.x) {
                    cl.settled = true;
                }
                known.push(nr);
            }
        }
    };
    match par {
        Par::Seq => rounds()?,
        Par::Threads(t) => thread_pool(t)?.install(rounds)?,
    }
    Ok(out)
}

/// The most solves one thread of [`solve_clustered`] runs side by side.
const LOCKSTEP_WIDTH: usize = 16;

/// The queue of a round's cells that the threads of [`solve_clustered`] share: each
/// `next()` hands out a cell not yet handed out (an index into the cells).
#[derive(Debug)]
pub struct Cells<'a> {
    take: &'a [(usize, usize)],
    next: &'a AtomicUsize,
    width: usize,
}

impl<'a> Cells<'a> {
    /// A queue of the cells `take` (`(cluster, cell)`), from `next` on, `width` of them at
    /// a time.
    pub(crate) fn new(take: &'a [(usize, usize)], next: &'a AtomicUsize, width: usize) -> Self {
        Self { take, next, width }
    }

    /// How many of its cells a thread should solve side by side
    /// ([`Newton::solve_many_joining`](crate::Newton::solve_many_joining)): enough for the
    /// lanes of a paired map, few enough that the threads share the round evenly.
    pub fn width(&self) -> usize {
        self.width
    }
}

impl Iterator for Cells<'_> {
    type Item = usize;
    fn next(&mut self) -> Option<usize> {
        let k = self.next.fetch_add(1, Ordering::Relaxed);
        self.take.get(k).map(|&(_, i)| i)
    }
}

/// A `solve` for [`solve_clustered`] and [`solve_cells`](crate::solve_cells) from one
/// that solves a single cell: the cells a queue hands out, one after the other.
pub fn one_by_one<W, E>(
    solve: impl Fn(usize, &mut W, &KnownRoots) -> Result<NewtonReport, E> + Sync + Send,
) -> impl Fn(&mut Cells<'_>, &mut W, &KnownRoots) -> Result<Vec<(usize, NewtonReport)>, E> + Sync + Send
{
    move |cells, ws, known| {
        cells
            .map(|i| solve(i, ws, known).map(|nr| (i, nr)))
            .collect()
    }
}

/// A cluster of cells being solved ([`solve_clustered`]).
struct Cluster {
    /// Indices into the cells, in grid order.
    members: Vec<usize>,
    /// The cells' starts grown by one spacing on each axis ([`cluster_box`]).
    bounds: Vec<(f64, f64)>,
    /// The first member not yet solved.
    next: usize,
    /// The next batch's size.
    size: usize,
    /// Batches solved.
    round: usize,
    /// Whether a solve converged inside `bounds`.
    settled: bool,
}

impl Cluster {
    fn contains(&self, x: &[f64]) -> bool {
        x.iter()
            .zip(&self.bounds)
            .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
    }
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

    use super::{cell_clusters, one_by_one, solve_clustered, Cells};
    use crate::error::SearchError;
    use crate::newton::{KnownRoots, Newton, NewtonReport, NewtonStatus};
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
            KnownRoots::default(),
            || (),
            one_by_one(|i, ws: &mut (), _| {
                asked.lock().unwrap().push(i);
                Ok::<_, SearchError>(Newton::default().solve(&map, &cells[i].1, ws))
            }),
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
            KnownRoots::default(),
            || (),
            one_by_one(|i, _: &mut (), _| {
                asked.lock().unwrap().push(i);
                Ok::<_, SearchError>(answer(i))
            }),
        )
        .unwrap();
        // Batches [0], [1], [2, 3]: the third settles the cluster.
        assert_eq!(asked.into_inner().unwrap(), vec![0, 1, 2, 3]);
        // On two threads, the same cells (their order of solving is the pool's).
        let two = solve_clustered(
            &g,
            &cells,
            Par::Threads(std::num::NonZeroUsize::new(2).unwrap()),
            KnownRoots::default(),
            || (),
            one_by_one(|i, _: &mut (), _| Ok::<_, SearchError>(answer(i))),
        )
        .unwrap();
        assert_eq!(two, solves);
        // A solve that leaves a cell it was handed, or does not take them all, is an error.
        for skip in [0, usize::MAX] {
            let e = solve_clustered(
                &g,
                &cells,
                Par::Seq,
                KnownRoots::default(),
                || (),
                |q: &mut Cells<'_>, _: &mut (), _: &KnownRoots| {
                    Ok::<_, SearchError>(if skip == 0 {
                        q.skip(1).map(|i| (i, answer(i))).collect()
                    } else {
                        Vec::new()
                    })
                },
            )
            .unwrap_err();
            assert!(e.to_string().contains("no report"), "{e}");
        }
        assert_eq!(
            solves.iter().map(Option::is_some).collect::<Vec<_>>(),
            [true, true, true, true, false]
        );
    }

    #[test]
    fn solves_of_later_rounds_end_at_the_roots_of_earlier_ones_whatever_the_threads() {
        // One cluster of five cells in a row around the root (1, 1) of x² − 1, y² − 1,
        // with a cluster box too small to hold it, so that every round runs: the first
        // round's solve converges, and every later one ends where it comes within 1e-7
        // of that root, reporting it.
        let map = Squares::new(2, 1.0);
        let g = grid(401);
        let h = 0.01;
        let cells: Vec<(usize, Vec<f64>)> = (0..5)
            .map(|j| {
                (
                    401 * 10 + 10 + j,
                    vec![-2.0 + 10.5 * h, -2.0 + (10.5 + j as f64) * h],
                )
            })
            .collect();
        let solve = |par| {
            solve_clustered(
                &g,
                &cells,
                par,
                KnownRoots::new(vec![None, None], 1e-7),
                || (),
                |q, ws, known| {
                    let width = q.width();
                    let mut starts = q.map(|i| (i, &cells[i].1[..]));
                    Ok::<_, SearchError>(Newton::default().solve_many_joining(
                        &map,
                        &mut starts,
                        width,
                        ws,
                        known,
                    ))
                },
            )
            .unwrap()
        };
        let seq = solve(Par::Seq);
        let two = solve(Par::Threads(std::num::NonZeroUsize::new(2).unwrap()));
        assert_eq!(seq, two);
        let all: Vec<NewtonReport> = seq.into_iter().map(|s| s.expect("every cell")).collect();
        assert_eq!(all[0].status, NewtonStatus::Converged);
        let plain: Vec<NewtonReport> = cells
            .iter()
            .map(|c| Newton::default().solve(&map, &c.1, &mut ()))
            .collect();
        for (joined, own) in all.iter().zip(&plain).skip(1) {
            assert_eq!(joined.status, NewtonStatus::Joined, "{joined:?}");
            assert_eq!(joined.x, all[0].x, "the first root's bits");
            assert!(own.converged());
            assert!((own.x[0] - joined.x[0]).abs() < 1e-12, "{own:?}");
        }
    }
}
