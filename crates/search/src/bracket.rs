//! Every root of a one-unknown, one-condition map on a grid, by bracketing: each sign
//! change of the residual between neighbouring grid points is narrowed by bisection and
//! then polished by Newton, which must converge inside the bracket.
//!
//! Where [`search`](crate::search) starts Newton from the cells of a scan and keeps what
//! converges (a start may land on a root outside its cell, and a cluster of cells is
//! solved once), bracketing accounts for every cell: a sign change of a continuous
//! function holds a root, so a cell either gives a root inside it or is a discontinuity
//! of the map (the section event jumping to another crossing) or meets a point where the
//! map fails. Two roots closer than the grid spacing give no sign change; refining the
//! grid until the count of roots stops changing is the caller's convergence test.

use crate::clusters::solve_every;
use crate::error::SearchError;
use crate::halfmap::{HalfMap, PointFailure};
use crate::newton::{Newton, NewtonReport};
use crate::scan::{GridScan, Par, ScanReport};

/// Bisection steps at most per cell: a cell of any width of doubles is narrowed to
/// adjacent doubles well within this.
const MAX_BISECTIONS: usize = 80;

/// A root Newton finds may lie this many residual tolerances (over the slope) outside
/// the narrowed bracket.
const SLACK: f64 = 1e3;

/// What one sign-change cell (or a grid point where the residual is exactly zero) holds.
#[derive(Debug, Clone, PartialEq)]
pub enum CellOutcome {
    /// Newton from the narrowed bracket converged to a root inside it.
    Root(NewtonReport),
    /// A root at the map's noise floor: the bracket narrowed to `width` with both
    /// residuals below the `floor` of [`bracket_roots`], where Newton did not converge
    /// inside it (its tolerance is below what the integration resolves there). `root` is
    /// the better of the bracket's end and Newton's iterate (when that stayed inside).
    Floor {
        /// The narrowed bracket's width.
        width: f64,
        /// The best point found, with Newton's status.
        root: NewtonReport,
    },
    /// The residual changes sign across a bracket narrowed to `width` without a root
    /// Newton can reach inside it: a discontinuity of the map. `residuals` are its values
    /// at the bracket's ends; `newton` is the solve from the end closer to zero.
    Jump {
        /// The narrowed bracket's width.
        width: f64,
        /// The residual at the bracket's two ends.
        residuals: [f64; 2],
        /// Newton from the end with the smaller residual.
        newton: NewtonReport,
    },
    /// The map failed at a point of the bisection.
    Failed {
        /// Where.
        x: f64,
        /// Why.
        failure: PointFailure,
    },
}

/// One sign-change cell of the grid and what it holds.
#[derive(Debug, Clone, PartialEq)]
pub struct BracketCell {
    /// The cell: two neighbouring grid values (equal for a grid point where the residual
    /// is exactly zero).
    pub cell: [f64; 2],
    /// What it holds.
    pub outcome: CellOutcome,
}

/// A bracketed scan: the grid's points and every sign-change cell.
#[derive(Debug, Clone, PartialEq)]
pub struct BracketReport {
    /// The uniform scan of the grid.
    pub scan: ScanReport,
    /// The sign-change cells, in grid order.
    pub cells: Vec<BracketCell>,
}

impl BracketReport {
    /// The roots found (converged, and at the noise floor), in grid order (one per cell
    /// at most).
    pub fn roots(&self) -> impl Iterator<Item = &NewtonReport> {
        self.cells.iter().filter_map(|c| match &c.outcome {
            CellOutcome::Root(nr) | CellOutcome::Floor { root: nr, .. } => Some(nr),
            _ => None,
        })
    }
    /// Cells that are discontinuities of the map.
    pub fn jumps(&self) -> usize {
        self.cells
            .iter()
            .filter(|c| matches!(c.outcome, CellOutcome::Jump { .. }))
            .count()
    }
    /// Cells in which the map failed during the bisection.
    pub fn failed_cells(&self) -> usize {
        self.cells
            .iter()
            .filter(|c| matches!(c.outcome, CellOutcome::Failed { .. }))
            .count()
    }
}

/// Scans `grid` (one axis) uniformly and brackets every sign change of the residual of
/// `map` between neighbouring points that both have a value; a grid point where the
/// residual is exactly zero is a cell of its own. Each cell is bisected until its ends are
/// adjacent doubles or `MAX_BISECTIONS` halvings, then `newton` runs from the end with the
/// smaller residual: a converged solve inside the bracket (within the bracket's width, or
/// 1000 `newton.tol` over the residual's slope across it) is a [`CellOutcome::Root`];
/// failing that, a narrowed bracket whose residuals are both at most `floor` in size is a
/// root at the map's noise floor ([`CellOutcome::Floor`]), and any other one a
/// discontinuity ([`CellOutcome::Jump`]).
///
/// # Errors
/// [`SearchError::DimensionMismatch`] unless the map has one unknown, one condition and
/// the grid one axis; what [`GridScan::run`] returns.
pub fn bracket_roots<M: HalfMap>(
    map: &M,
    grid: &GridScan,
    newton: &Newton,
    floor: f64,
    par: Par,
) -> Result<BracketReport, SearchError> {
    for found in [map.n_unknowns(), map.n_conditions(), grid.axes.len()] {
        if found != 1 {
            return Err(SearchError::DimensionMismatch { expected: 1, found });
        }
    }
    let scan = grid.run(map, par, &|_| {})?;
    let value = |k: usize| match &scan.points[k].outcome {
        Ok((r, _)) => Some((scan.points[k].x[0], r[0])),
        Err(_) => None,
    };
    let mut brackets: Vec<[(f64, f64); 2]> = Vec::new();
    for k in 0..scan.points.len() {
        match (
            value(k),
            (k + 1 < scan.points.len()).then(|| value(k + 1)).flatten(),
        ) {
            (Some(a), _) if a.1 == 0.0 => brackets.push([a, a]),
            (Some(a), Some(b)) if a.1 * b.1 < 0.0 => brackets.push([a, b]),
            _ => {}
        }
    }
    let cells = solve_every(
        brackets.len(),
        par,
        || Box::new(map.workspace()),
        |i, ws| Ok::<_, SearchError>(narrow(map, newton, floor, brackets[i], ws)),
    )?;
    Ok(BracketReport { scan, cells })
}

/// Bisects the bracket `[(x, r(x)); 2]` (residuals of opposite signs, or one point with
/// r = 0) and polishes the narrowest bracket's better end with Newton.
fn narrow<M: HalfMap>(
    map: &M,
    newton: &Newton,
    floor: f64,
    bracket: [(f64, f64); 2],
    ws: &mut M::Workspace,
) -> BracketCell {
    let cell = [bracket[0].0, bracket[1].0];
    let [mut lo, mut hi] = bracket;
    let mut r = [0.0];
    for _ in 0..MAX_BISECTIONS {
        let mid = 0.5 * (lo.0 + hi.0);
        if lo.1 == 0.0 || mid == lo.0 || mid == hi.0 {
            break;
        }
        if let Err(failure) = map.eval(&[mid], &mut r, ws) {
            return BracketCell {
                cell,
                outcome: CellOutcome::Failed { x: mid, failure },
            };
        }
        if r[0] == 0.0 {
            (lo, hi) = ((mid, 0.0), (mid, 0.0));
        } else if (r[0] < 0.0) == (lo.1 < 0.0) {
            lo = (mid, r[0]);
        } else {
            hi = (mid, r[0]);
        }
    }
    let best = if lo.1.abs() <= hi.1.abs() { lo } else { hi };
    let nr = newton.solve(map, &[best.0], ws);
    let width = (hi.0 - lo.0).abs();
    // How far outside the bracket a converged root may lie: the bracket's width, or a
    // thousand times the residual tolerance over the residual's slope across it (the
    // computed residual is a sampled integration, with sign changes anywhere in the band
    // where it is within its rounding of zero). A discontinuity has a huge slope.
    let slope = (hi.1 - lo.1).abs() / width.max(f64::MIN_POSITIVE);
    let slack = width.max(SLACK * newton.tol / slope.max(f64::MIN_POSITIVE));
    let (a, b) = (lo.0.min(hi.0) - slack, lo.0.max(hi.0) + slack);
    let inside = (a..=b).contains(&nr.x[0]);
    let outcome = if nr.converged() && inside {
        CellOutcome::Root(nr)
    } else if lo.1.abs().max(hi.1.abs()) <= floor {
        let root = if inside && nr.residual_norm < best.1.abs() {
            nr
        } else {
            NewtonReport {
                x: vec![best.0],
                residual: vec![best.1],
                residual_norm: best.1.abs(),
                ..nr
            }
        };
        CellOutcome::Floor { width, root }
    } else {
        CellOutcome::Jump {
            width,
            residuals: [lo.1, hi.1],
            newton: nr,
        }
    };
    BracketCell { cell, outcome }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scan::Axis;
    use crate::toy::{Scalar, SINE};

    fn grid(lo: f64, hi: f64, points: usize) -> GridScan {
        GridScan {
            axes: vec![Axis { lo, hi, points }],
        }
    }

    #[test]
    fn test_every_root_of_the_sine_is_bracketed_including_one_on_a_grid_point() {
        // 41 points on [-10, 10]: x = 0 is a grid point, the other multiples of π are not.
        let rep = bracket_roots(
            &SINE,
            &grid(-10.0, 10.0, 41),
            &Newton::default(),
            1e-8,
            Par::Seq,
        )
        .expect("one unknown");
        let roots: Vec<f64> = rep.roots().map(|nr| nr.x[0]).collect();
        assert_eq!(roots.len(), 7, "{:?}", rep.cells);
        for (k, x) in (-3..=3).zip(&roots) {
            assert!(
                (x - k as f64 * std::f64::consts::PI).abs() < 1e-12,
                "{roots:?}"
            );
        }
        assert_eq!(
            rep.cells[3].cell,
            [0.0, 0.0],
            "the zero at a grid point is its own cell"
        );
        assert_eq!((rep.jumps(), rep.failed_cells()), (0, 0));
    }

    #[test]
    fn test_a_pole_is_a_jump_not_a_root() {
        // tan changes sign across π/2 without a root there, and has one at π.
        let tan = Scalar {
            r: f64::tan,
            dr: |x| 1.0 / (x.cos() * x.cos()),
        };
        let rep = bracket_roots(
            &tan,
            &grid(1.0, 3.5, 11),
            &Newton::default(),
            1e-8,
            Par::Seq,
        )
        .expect("one unknown");
        assert_eq!(rep.cells.len(), 2, "{:?}", rep.cells);
        assert!(matches!(rep.cells[0].outcome, CellOutcome::Jump { .. }));
        let roots: Vec<f64> = rep.roots().map(|nr| nr.x[0]).collect();
        assert_eq!(roots.len(), 1);
        assert!((roots[0] - std::f64::consts::PI).abs() < 1e-12, "{roots:?}");
    }

    #[test]
    fn test_two_roots_in_one_cell_give_no_sign_change() {
        // (x − 1)(x − 1.01) on a spacing of 0.1: the pair is invisible, as documented; on a
        // spacing of 0.002 both are found.
        let pair = Scalar {
            r: |x| (x - 1.0) * (x - 1.01),
            dr: |x| 2.0 * x - 2.01,
        };
        let coarse = bracket_roots(
            &pair,
            &grid(0.55, 1.55, 11),
            &Newton::default(),
            1e-8,
            Par::Seq,
        );
        assert_eq!(coarse.expect("one unknown").roots().count(), 0);
        let fine = bracket_roots(
            &pair,
            &grid(0.551, 1.551, 501),
            &Newton::default(),
            1e-8,
            Par::Seq,
        );
        assert_eq!(fine.expect("one unknown").roots().count(), 2);
    }
}
