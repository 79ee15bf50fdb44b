//! SVG pictures: gait filmstrips, cycle plots, initial-condition plots and continuation
//! diagrams, drawn with plotters' SVG backend, and the pictures of results built from them
//! (`--svg DIR` on `search`, `continue` and `simulate`, and `gaitfind render`). Text is
//! emitted as SVG `<text>` in a generic `sans-serif` family, so nothing depends on the fonts
//! installed where the file is made.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use gaitfind_search::trajectory::{gait_trajectory, Frame, Trajectory};
use gaitfind_search::{GridKind, HalfMap, ModelHalfMap, ScanReport};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::error::{coded, INTEGRATION_FAILED};

/// Colour of body `i` (links keep their colour across snapshots and plots).
fn body_colour(i: usize) -> RGBColor {
    const C: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    C[i % C.len()]
}

const FONT: &str = "sans-serif";

fn wrap<E: std::error::Error + Send + Sync + 'static>(
    path: &Path,
) -> impl Fn(E) -> anyhow::Error + '_ {
    move |e| anyhow::Error::new(e).context(format!("drawing {}", path.display()))
}

/// The frame nearest to time `t`.
fn frame_at(tr: &Trajectory, t: f64) -> &Frame {
    tr.frames
        .iter()
        .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
        .expect("invariant: a trajectory has frames")
}

/// `[x_min, x_max, y_min, y_max]` of the finite points and marks of `s` (the unit square
/// when there are none).
fn scatter_bounds(s: &Scatter<'_>) -> [f64; 4] {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in s
        .sets
        .iter()
        .flat_map(|(_, p)| p.iter())
        .chain(s.marks.iter().map(|(_, p)| p))
    {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(*x);
            x1 = x1.max(*x);
            y0 = y0.min(*y);
            y1 = y1.max(*y);
        }
    }
    if !(x1 >= x0) {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    [x0, x1, y0, y1]
}

/// A stick-figure filmstrip: `snapshots` equally spaced instants of the whole cycle, side by
/// side, each with the ceiling or ground, the supports (the holding one filled), the links,
/// joints and centres of mass, and the traced hand or foot path (grey: the whole cycle,
/// coloured: up to the snapshot).
///
/// A model on a slope γ (`slope`, rad) is written in the ground's frame (downhill +x): its
/// picture is turned by −γ so that the world's vertical is vertical and the ground falls
/// to the right; at γ = 0 nothing is turned.
///
/// # Errors
/// Creating or writing `path`.
pub fn filmstrip(
    path: &Path,
    ground: &Trajectory,
    snapshots: usize,
    title: &str,
    slope: f64,
) -> Result<()> {
    crate::io::write_atomic_via(path, |p| filmstrip_to(p, ground, snapshots, title, slope))
}

fn filmstrip_to(
    path: &Path,
    ground: &Trajectory,
    snapshots: usize,
    title: &str,
    slope: f64,
) -> Result<()> {
    let turned = (slope != 0.0).then(|| to_world(ground, slope));
    let tr = turned.as_ref().unwrap_or(ground);
    let tilt = (slope != 0.0).then(|| (slope.cos(), slope.sin()));
    let snapshots = snapshots.max(2);
    let [x0, x1, y0, y1] = tr.bounds();
    let (w, h) = ((x1 - x0).max(1e-3), (y1 - y0).max(1e-3));
    let pad = 0.08 * w.max(h);
    // Narrow figures (a walker standing up) still get room for their time stamps.
    let pitch = (w + 2.0 * pad).max(0.6 * h);
    let (t_first, t_last) = (tr.frames[0].t, tr.frames[tr.frames.len() - 1].t);
    let xr = (x0 - pad)..(x0 - pad + pitch * snapshots as f64);
    let yr = (y0 - pad)..(y1 + pad);
    let px_per_m = (1800.0 / (pitch * snapshots as f64)).min(400.0 / (h + 2.0 * pad));
    let size = (
        ((pitch * snapshots as f64) * px_per_m).ceil() as u32,
        ((h + 2.0 * pad) * px_per_m).ceil() as u32 + 40,
    );
    let root = SVGBackend::new(path, size).into_drawing_area();
    let e = wrap(path);
    root.fill(&WHITE).map_err(&e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 16))
        .margin(4)
        .build_cartesian_2d(xr.clone(), yr.clone())
        .map_err(&e)?;
    let trace = tr.trace_samples().collect::<Vec<_>>();
    for i in 0..snapshots {
        let t = t_first + (t_last - t_first) * i as f64 / (snapshots - 1) as f64;
        let f = frame_at(tr, t);
        let dx = pitch * i as f64;
        let sh = |p: [f64; 2]| (p[0] + dx, p[1]);
        draw_surface(
            &mut chart,
            tr,
            (x0 - pad * 0.5 + dx, x1 + pad * 0.5 + dx),
            tilt.map(|(c, s)| (c, s, dx)),
            &e,
        )?;
        // Supports: all in grey, the one holding this snapshot in red (found in the
        // ground's frame, where the mirror line is vertical).
        let held = ground
            .support_of(f)
            .map(|p| tilt.map_or(p, |(c, s)| turn(p, c, s)));
        chart
            .draw_series(tr.supports.iter().map(|s| {
                let filled = held.is_some_and(|h| (h[0] - s[0]).abs() + (h[1] - s[1]).abs() < 1e-9);
                let style = if filled {
                    RED.filled()
                } else {
                    BLACK.mix(0.4).stroke_width(1)
                };
                Circle::new(sh(*s), 4, style)
            }))
            .map_err(&e)?;
        // The traced path, in two pieces: the mirror swaps which leg or spoke is which,
        // so the traced point may jump at t = 0.
        for half in [false, true] {
            let piece = || trace.iter().filter(move |(ts, _, _)| (*ts >= 0.0) == half);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    piece().map(|(_, p, _)| sh(*p)).collect::<Vec<_>>(),
                    BLACK.mix(0.2).stroke_width(1),
                )))
                .map_err(&e)?;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    piece()
                        .filter(|(ts, _, _)| *ts <= f.t)
                        .map(|(_, p, _)| sh(*p))
                        .collect::<Vec<_>>(),
                    RGBColor(255, 127, 14).stroke_width(2),
                )))
                .map_err(&e)?;
        }
        draw_figure(&mut chart, tr, f, dx, &e)?;
        chart
            .draw_series(std::iter::once(Text::new(
                format!("t = {:+.3} s", f.t),
                (x0 + dx, y0 - 0.6 * pad),
                (FONT, 12),
            )))
            .map_err(&e)?;
    }
    root.present().map_err(&e)?;
    Ok(())
}

type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// `p` turned by −γ (`c` = cos γ, `s` = sin γ): from the ground's frame to the world's.
fn turn(p: [f64; 2], c: f64, s: f64) -> [f64; 2] {
    [c * p[0] + s * p[1], -s * p[0] + c * p[1]]
}

/// The trajectory `tr` (in the ground's frame of a slope γ) turned into the world's frame:
/// every point, velocity and support turned by −γ, the ground's height kept as the height
/// of the ground line through the world's origin column (see [`draw_surface`]).
fn to_world(tr: &Trajectory, slope: f64) -> Trajectory {
    let (c, s) = (slope.cos(), slope.sin());
    let mut w = tr.clone();
    for pose in w
        .frames
        .iter_mut()
        .flat_map(|f| f.bodies.iter_mut().flatten())
    {
        for p in pose.points.iter_mut() {
            *p = turn(*p, c, s);
        }
        for v in pose.velocities.iter_mut() {
            *v = turn(*v, c, s);
        }
    }
    for p in w.supports.iter_mut() {
        *p = turn(*p, c, s);
    }
    w
}

/// The ceiling or ground from x = `a` to `b`, hatched on the side away from the model; with
/// `tilt = (cos γ, sin γ, dx)` the ground line y = `surface_y` of the ground's frame,
/// turned by −γ and shifted by `dx` (it falls to the right).
fn draw_surface<E2>(
    chart: &mut Chart<'_, '_>,
    tr: &Trajectory,
    (a, b): (f64, f64),
    tilt: Option<(f64, f64, f64)>,
    e: &E2,
) -> Result<()>
where
    E2: Fn(DrawingAreaErrorKind<std::io::Error>) -> anyhow::Error,
{
    let Some(ys) = tr.surface_y else {
        return Ok(());
    };
    // The ground line's height at world x (u: the ground's coordinate along the slope).
    let at = |x: f64| match tilt {
        None => ys,
        Some((c, s, dx)) => {
            let u = (x - dx - s * ys) / c;
            -s * u + c * ys
        }
    };
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(a, at(a)), (b, at(b))],
            BLACK.stroke_width(2),
        )))
        .map_err(e)?;
    let step = (b - a) / 24.0;
    let dir = if tr.hanging { 1.0 } else { -1.0 };
    let hatch = (0..24).map(|k| {
        let xa = a + step * k as f64;
        let ya = at(xa);
        PathElement::new(
            vec![(xa, ya), (xa + step, ya + dir * step)],
            BLACK.mix(0.5).stroke_width(1),
        )
    });
    chart.draw_series(hatch).map_err(e)?;
    Ok(())
}

/// Links (centre of mass to each point), joints (open circles) and centres of mass
/// (filled dots) of one frame, shifted by `dx`.
fn draw_figure<E2>(
    chart: &mut Chart<'_, '_>,
    tr: &Trajectory,
    f: &Frame,
    dx: f64,
    e: &E2,
) -> Result<()>
where
    E2: Fn(DrawingAreaErrorKind<std::io::Error>) -> anyhow::Error,
{
    let sh = |p: [f64; 2]| (p[0] + dx, p[1]);
    for (b, (info, pose)) in tr.bodies.iter().zip(&f.bodies).enumerate() {
        let Some(pose) = pose else { continue };
        let width = if info.mass > 0.0 { 3 } else { 1 };
        let com = pose.points[1];
        // One segment per distinct point (several names may sit at one place).
        let mut ends: Vec<[f64; 2]> = Vec::new();
        for (k, p) in pose.points.iter().enumerate() {
            let same = |q: &[f64; 2]| (q[0] - p[0]).abs() + (q[1] - p[1]).abs() < 1e-12;
            if k != 1 && !same(&com) && !ends.iter().any(same) {
                ends.push(*p);
            }
        }
        let segs = ends
            .iter()
            .map(|p| PathElement::new(vec![sh(com), sh(*p)], body_colour(b).stroke_width(width)));
        chart.draw_series(segs).map_err(e)?;
        if ends.is_empty() {
            // A body with all its points at its centre of mass (a reaction wheel): a ring.
            chart
                .draw_series(std::iter::once(Circle::new(
                    sh(com),
                    8,
                    body_colour(b).stroke_width(width),
                )))
                .map_err(e)?;
        }
    }
    for pose in f.bodies.iter().flatten() {
        chart
            .draw_series([
                Circle::new(sh(pose.points[0]), 3, WHITE.filled()),
                Circle::new(sh(pose.points[0]), 3, BLACK.stroke_width(1)),
                Circle::new(sh(pose.points[1]), 2, BLACK.filled()),
            ])
            .map_err(e)?;
    }
    Ok(())
}

/// One time series with a break at `t = 0` between the mirrored and the computed half.
struct Series {
    name: String,
    pts: Vec<(f64, f64)>,
}

fn draw_panel(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    caption: &str,
    y_desc: &str,
    series: &[Series],
    e: &impl Fn(DrawingAreaErrorKind<std::io::Error>) -> anyhow::Error,
) -> Result<()> {
    let (mut t0, mut t1, mut v0, mut v1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (t, v) in series.iter().flat_map(|s| &s.pts) {
        t0 = t0.min(*t);
        t1 = t1.max(*t);
        v0 = v0.min(*v);
        v1 = v1.max(*v);
    }
    if !(t1 > t0) {
        return Ok(());
    }
    let pad = ((v1 - v0) * 0.05).max(1e-9);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 14))
        .margin(6)
        .x_label_area_size(28)
        .y_label_area_size(56)
        .build_cartesian_2d(t0..t1, (v0 - pad)..(v1 + pad))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_desc)
        .label_style((FONT, 11))
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(e)?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(0.0, v0 - pad), (0.0, v1 + pad)],
            BLACK.mix(0.3).stroke_width(1),
        )))
        .map_err(e)?;
    for (i, s) in series.iter().enumerate() {
        let c = body_colour(i);
        let before: Vec<(f64, f64)> = s.pts.iter().copied().filter(|p| p.0 < 0.0).collect();
        let after: Vec<(f64, f64)> = s.pts.iter().copied().filter(|p| p.0 >= 0.0).collect();
        chart
            .draw_series(LineSeries::new(after, c.stroke_width(2)))
            .map_err(e)?
            .label(s.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
        chart
            .draw_series(LineSeries::new(before, c.mix(0.6).stroke_width(2)))
            .map_err(e)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .label_font((FONT, 11))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(e)?;
    Ok(())
}

/// Angles and rates of every body over the cycle, and the traced hand or foot's height and
/// velocity. The vertical line marks the symmetric start state (`t = 0`); left of it is the
/// mirrored half (where a support change shows as a jump in the angles: the mirror swaps
/// which spoke or leg is which).
///
/// # Errors
/// Creating or writing `path`.
pub fn cycle_plots(path: &Path, tr: &Trajectory, title: &str) -> Result<()> {
    crate::io::write_atomic_via(path, |p| cycle_plots_to(p, tr, title))
}

fn cycle_plots_to(path: &Path, tr: &Trajectory, title: &str) -> Result<()> {
    let mut angles = Vec::new();
    let mut rates = Vec::new();
    for info in &tr.bodies {
        let (mut a, mut r) = (Vec::new(), Vec::new());
        for f in &tr.frames {
            if let Some(i) = tr.coords[f.phase].iter().position(|c| *c == info.name) {
                a.push((f.t, f.q[i]));
                r.push((f.t, f.qd[i]));
            }
        }
        angles.push(Series {
            name: format!("θ {}", info.name),
            pts: a,
        });
        rates.push(Series {
            name: format!("θ̇ {}", info.name),
            pts: r,
        });
    }
    let trace: Vec<_> = tr.trace_samples().collect();
    let rows = if trace.is_empty() { 2 } else { 4 };
    let root = SVGBackend::new(path, (900, 260 * rows as u32 + 40)).into_drawing_area();
    let e = wrap(path);
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(title, (FONT, 16)).map_err(&e)?;
    let areas = root.split_evenly((rows, 1));
    draw_panel(&areas[0], "absolute angles", "rad", &angles, &e)?;
    draw_panel(&areas[1], "rates", "rad/s", &rates, &e)?;
    if let Some((b, p)) = tr.trace {
        let name = format!("{}.{}", tr.bodies[b].name, tr.bodies[b].points[p]);
        let height = Series {
            name: format!("y {name}"),
            pts: trace.iter().map(|(t, x, _)| (*t, x[1])).collect(),
        };
        draw_panel(&areas[2], &format!("{name}: height"), "m", &[height], &e)?;
        let vel = [
            Series {
                name: format!("vx {name}"),
                pts: trace.iter().map(|(t, _, v)| (*t, v[0])).collect(),
            },
            Series {
                name: format!("vy {name}"),
                pts: trace.iter().map(|(t, _, v)| (*t, v[1])).collect(),
            },
        ];
        draw_panel(&areas[3], &format!("{name}: velocity"), "m/s", &vel, &e)?;
    }
    root.present().map_err(&e)?;
    Ok(())
}

/// A scatter plot of curves given as points, with marked points (the gaits) on top.
pub struct Scatter<'a> {
    /// Plot title.
    pub title: &'a str,
    /// Axis labels.
    pub x_desc: &'a str,
    /// Axis labels.
    pub y_desc: &'a str,
    /// Named point sets (each drawn as small dots in its own colour).
    pub sets: Vec<(String, Vec<(f64, f64)>)>,
    /// Marked points with labels (drawn as black crosses).
    pub marks: Vec<(String, (f64, f64))>,
    /// Draw the line y = 0.
    pub zero_line: bool,
    /// Join consecutive points of each set (a branch) instead of dots.
    pub lines: bool,
}

/// A white 900×600 plot on `root` with the caption and axis labels `(title, x, y)` over
/// `[x0, x1, y0, y1]`.
fn axes<'a, 'b, E2>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    (title, x_desc, y_desc): (&str, &str, &str),
    [x0, x1, y0, y1]: [f64; 4],
    e: &E2,
) -> Result<Chart<'a, 'b>>
where
    E2: Fn(DrawingAreaErrorKind<std::io::Error>) -> anyhow::Error,
{
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 16))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, 12))
        .light_line_style(BLACK.mix(0.05))
        .draw()
        .map_err(e)?;
    Ok(chart)
}

/// Draws a [`Scatter`] to `path`.
///
/// # Errors
/// Creating or writing `path`.
pub fn scatter(path: &Path, s: &Scatter<'_>) -> Result<()> {
    crate::io::write_atomic_via(path, |p| scatter_to(p, s))
}

fn scatter_to(path: &Path, s: &Scatter<'_>) -> Result<()> {
    let [x0, x1, y0, y1] = scatter_bounds(s);
    let (px, py) = (((x1 - x0) * 0.03).max(1e-9), ((y1 - y0) * 0.05).max(1e-9));
    let root = SVGBackend::new(path, (900, 600)).into_drawing_area();
    let e = wrap(path);
    let mut chart = axes(
        &root,
        (s.title, s.x_desc, s.y_desc),
        [x0 - px, x1 + px, y0 - py, y1 + py],
        &e,
    )?;
    if s.zero_line {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x0 - px, 0.0), (x1 + px, 0.0)],
                BLACK.mix(0.5).stroke_width(1),
            )))
            .map_err(&e)?;
    }
    for (i, (name, pts)) in s.sets.iter().enumerate() {
        let c = body_colour(i);
        let drawn = if s.lines {
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                .map_err(&e)?
        } else {
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 1, c.filled())))
                .map_err(&e)?
        };
        drawn
            .label(name.clone())
            .legend(move |(x, y)| Circle::new((x + 8, y), 3, c.filled()));
    }
    chart
        .draw_series(
            s.marks
                .iter()
                .map(|(_, p)| Cross::new(*p, 6, BLACK.stroke_width(2))),
        )
        .map_err(&e)?;
    chart
        .draw_series(
            s.marks
                .iter()
                .map(|(label, p)| Text::new(label.clone(), *p, (FONT, 12)).into_dyn()),
        )
        .map_err(&e)?;
    if !s.sets.is_empty() {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .label_font((FONT, 12))
            .draw()
            .map_err(&e)?;
    }
    root.present().map_err(&e)?;
    Ok(())
}

/// Creates `dir` (and its parents), naming it in the error on failure.
pub fn ensure_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))
}

/// Snapshots in a filmstrip.
const SNAPSHOTS: usize = 9;

/// Writes `<stem>_filmstrip.svg` and `<stem>_cycle.svg` for the gait at `x`; returns the
/// files written.
///
/// # Errors
/// The half-map failing at `x` (exit code 3), or writing a file.
pub fn gait_pictures(
    map: &ModelHalfMap,
    x: &[f64],
    dir: &Path,
    stem: &str,
    title: &str,
) -> Result<Vec<PathBuf>> {
    ensure_dir(dir)?;
    let tr = gait_trajectory(map, x, f64::NAN)
        .map_err(|e| coded(INTEGRATION_FAILED, anyhow!("{title}: {e}")))?;
    let a = dir.join(format!("{stem}_filmstrip.svg"));
    filmstrip(&a, &tr, SNAPSHOTS, title, map.model().slope())?;
    let b = dir.join(format!("{stem}_cycle.svg"));
    cycle_plots(&b, &tr, title)?;
    Ok(vec![a, b])
}

/// The title of gait `i`'s pictures.
pub fn gait_title(
    model: &str,
    search: &str,
    i: usize,
    half_period: Option<f64>,
    energy_ratio: Option<f64>,
) -> String {
    let mut t = format!("{model} — search {search}, gait {i}");
    if let Some(h) = half_period {
        t.push_str(&format!(": T/2 = {} s", super::time(h, 4)));
    }
    if let Some(e) = energy_ratio {
        t.push_str(&format!(", E/E_ref = {e:.3}"));
    }
    t
}

/// The grid coordinates of the solution `x` (for marking it on a scan's plots).
fn grid_coords(map: &ModelHalfMap, x: &[f64]) -> Option<Vec<f64>> {
    match map.spec().grid.kind {
        GridKind::Unknowns => Some(x.to_vec()),
        GridKind::PhaseEnergy => {
            let mut ws = map.workspace();
            map.run_observed(x, &mut ws, &mut ()).ok()?;
            let eom = map.eom();
            let n = eom.n_coords();
            let (q, qd) = ws.start_state().split_at(n);
            let ke = eom.energy(q, qd, &mut eom.workspace()).kinetic;
            Some(vec![x[1].atan2(x[0]), ke / map.energy_ref()?])
        }
    }
}

/// The scan's pictures: for a 2-D grid the initial-condition plot (the zero curves of every
/// residual in the grid coordinates, gaits marked) and, with two or more conditions, the
/// modified plot (along the zero curve of the first residual, the second residual against
/// the first grid coordinate: its zeros are the gaits); for a 1-D grid the residuals along
/// the axis.
///
/// # Errors
/// Writing a file.
pub fn scan_pictures(
    map: &ModelHalfMap,
    scan: &ScanReport,
    grid_names: &[String],
    solutions: &[Vec<f64>],
    dir: &Path,
) -> Result<Vec<PathBuf>> {
    ensure_dir(dir)?;
    let conds = map.condition_texts();
    let title = format!("{} — search {}", map.model().name(), map.name());
    let marks: Vec<(String, Vec<f64>)> = solutions
        .iter()
        .enumerate()
        .filter_map(|(i, x)| grid_coords(map, x).map(|g| (format!(" {i}"), g)))
        .collect();
    let mut out = Vec::new();
    match scan.axes.len() {
        2 => plane_pictures(dir, scan, (grid_names, &conds), &title, &marks, &mut out)?,
        1 => out.push(line_picture(
            dir,
            scan,
            (grid_names, &conds),
            &title,
            &marks,
        )?),
        _ => {}
    }
    Ok(out)
}

/// Marks on a scan's plots: a label and grid coordinates.
type Marks = [(String, Vec<f64>)];

/// A 2-D scan's initial-condition plot and, with two or more conditions `conds`, its
/// modified plot (see [`scan_pictures`]), pushed onto `out`.
fn plane_pictures(
    dir: &Path,
    scan: &ScanReport,
    (grid_names, conds): (&[String], &[String]),
    title: &str,
    marks: &Marks,
    out: &mut Vec<PathBuf>,
) -> Result<()> {
    let zeros: Vec<_> = (0..conds.len()).map(|c| scan.zero_set(c, 0.1)).collect();
    let p = dir.join("initial_conditions.svg");
    scatter(
        &p,
        &Scatter {
            title: &format!("{title}: initial conditions where a residual vanishes"),
            x_desc: &grid_names[0],
            y_desc: &grid_names[1],
            sets: zeros
                .iter()
                .zip(conds)
                .map(|(z, c)| {
                    let pts = z.iter().map(|p| (p.grid[0], p.grid[1])).collect();
                    (format!("{c} = 0"), pts)
                })
                .collect(),
            marks: marks
                .iter()
                .map(|(l, g)| (l.clone(), (g[0], g[1])))
                .collect(),
            zero_line: false,
            lines: false,
        },
    )?;
    out.push(p);
    if conds.len() >= 2 {
        let p = dir.join("modified.svg");
        scatter(
            &p,
            &Scatter {
                title: &format!("{title}: {} where {} = 0", conds[1], conds[0]),
                x_desc: &grid_names[0],
                y_desc: &conds[1],
                sets: vec![(
                    format!("{} = 0", conds[0]),
                    zeros[0]
                        .iter()
                        .map(|p| (p.grid[0], p.residuals[1]))
                        .collect(),
                )],
                marks: marks
                    .iter()
                    .map(|(l, g)| (l.clone(), (g[0], 0.0)))
                    .collect(),
                zero_line: true,
                lines: false,
            },
        )?;
        out.push(p);
    }
    Ok(())
}

/// A 1-D scan's residuals along the axis (see [`scan_pictures`]).
fn line_picture(
    dir: &Path,
    scan: &ScanReport,
    (grid_names, conds): (&[String], &[String]),
    title: &str,
    marks: &Marks,
) -> Result<PathBuf> {
    let sets = conds
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let pts = scan
                .points
                .iter()
                .filter_map(|p| p.outcome.as_ref().ok().map(|(r, _)| (p.grid[0], r[c])))
                .collect();
            (name.clone(), pts)
        })
        .collect();
    let p = dir.join("scan.svg");
    scatter(
        &p,
        &Scatter {
            title: &format!("{title}: residuals along the scan"),
            x_desc: &grid_names[0],
            y_desc: "residual",
            sets,
            marks: marks
                .iter()
                .map(|(l, g)| (l.clone(), (g[0], 0.0)))
                .collect(),
            zero_line: true,
            lines: true,
        },
    )?;
    Ok(p)
}

/// One continuation branch for [`branch_picture`].
pub struct BranchView<'a> {
    /// Model and search, for the title.
    pub title: &'a str,
    /// The continuation parameter's name.
    pub parameter: &'a str,
    /// Unknown names.
    pub unknowns: &'a [String],
    /// `(p, x)` of every point.
    pub points: Vec<(f64, &'a [f64])>,
    /// Indices of points next to a fold.
    pub folds: &'a [usize],
}

/// The continuation diagram: every unknown against the parameter, folds marked.
///
/// # Errors
/// Writing the file.
pub fn branch_picture(b: &BranchView<'_>, dir: &Path) -> Result<PathBuf> {
    ensure_dir(dir)?;
    let p = dir.join("branch.svg");
    let sets = b
        .unknowns
        .iter()
        .enumerate()
        .map(|(i, name)| {
            (
                name.clone(),
                b.points.iter().map(|(p, x)| (*p, x[i])).collect(),
            )
        })
        .collect();
    let marks = b
        .folds
        .iter()
        .filter_map(|&k| b.points.get(k))
        .flat_map(|(p, x)| {
            x.iter()
                .map(move |v| (" fold".to_string(), (*p, *v)))
                .collect::<Vec<_>>()
        })
        .collect();
    scatter(
        &p,
        &Scatter {
            title: &format!("{}: continuation in {}", b.title, b.parameter),
            x_desc: b.parameter,
            y_desc: "unknowns",
            sets,
            marks,
            zero_line: false,
            lines: true,
        },
    )?;
    Ok(p)
}

/// `(p, x, spacing, largest counted modulus)` of a branch point.
pub type StabilityPoint<'a> = (f64, &'a [f64], Option<f64>, Option<f64>);

/// `(kind, after which point, p, x, spacing)` of a bifurcation.
pub type BifurcationMark<'a> = (&'a str, usize, f64, &'a [f64], Option<f64>);

/// A branch's stability for [`bifurcation_picture`].
pub struct StabilityView<'a> {
    /// Model and search, for the title.
    pub title: &'a str,
    /// The continuation parameter's name.
    pub parameter: &'a str,
    /// Unknown names.
    pub unknowns: &'a [String],
    /// `(p, x, spacing, largest counted modulus)` of every point (`None`: no spacing, no
    /// multipliers there).
    pub points: Vec<StabilityPoint<'a>>,
    /// `(kind, after which point, p, x, spacing)` of every bifurcation.
    pub bifurcations: Vec<BifurcationMark<'a>>,
}

/// How a stretch of a branch is drawn.
#[derive(Clone, Copy, PartialEq)]
enum Stretch {
    Stable,
    Unstable,
    Unknown,
}

/// The stretch between two vertices of the drawn branch: unstable if either end is
/// (a bifurcation vertex takes its neighbour's verdict), unknown without multipliers.
fn stretch(a: Option<f64>, b: Option<f64>) -> Stretch {
    match (a, b) {
        (None, None) => Stretch::Unknown,
        (a, b)
            if a.or(b)
                .zip(b.or(a))
                .is_some_and(|(u, v)| u >= 1.0 || v >= 1.0) =>
        {
            Stretch::Unstable
        }
        _ => Stretch::Stable,
    }
}

/// The short label of a bifurcation kind on the picture.
fn kind_label(kind: &str) -> &str {
    match kind {
        "fold" => "fold (+1)",
        "period_doubling" => "period doubling (−1)",
        "neimark_sacker" => "Neimark–Sacker",
        _ => "ambiguous",
    }
}

/// The bifurcation diagram `bifurcation.svg`: the step length (or the first unknown)
/// against the parameter, stable stretches solid, unstable ones dashed, unknown ones grey,
/// each bifurcation marked and named. `None` (no file) when no point has multipliers.
///
/// # Errors
/// Writing the file.
pub fn bifurcation_picture(v: &StabilityView<'_>, dir: &Path) -> Result<Option<PathBuf>> {
    if v.points.iter().all(|p| p.3.is_none()) {
        return Ok(None);
    }
    ensure_dir(dir)?;
    let path = dir.join("bifurcation.svg");
    crate::io::write_atomic_via(&path, |p| bifurcation_to(v, p))?;
    Ok(Some(path))
}

fn bifurcation_to(v: &StabilityView<'_>, path: &Path) -> Result<()> {
    let path = path.to_path_buf();
    // The step length where every point has one, else the first unknown.
    let spaced = v.points.iter().all(|p| p.2.is_some());
    let measure = if spaced {
        "spacing (m)"
    } else {
        v.unknowns[0].as_str()
    };
    let y = |x: &[f64], sp: Option<f64>| {
        if spaced {
            sp.unwrap_or(f64::NAN)
        } else {
            x[0]
        }
    };
    // The vertices in order: branch points, each bifurcation after its point (modulus
    // `None` there: a stretch to it takes its other end's verdict).
    let mut verts: Vec<(f64, f64, Option<f64>)> = Vec::new();
    for (i, &(p, x, sp, m)) in v.points.iter().enumerate() {
        verts.push((p, y(x, sp), m));
        for b in v.bifurcations.iter().filter(|b| b.1 == i) {
            verts.push((b.2, y(b.3, b.4), None));
        }
    }
    let mut runs: Vec<(Stretch, Vec<(f64, f64)>)> = Vec::new();
    for k in 1..verts.len() {
        let s = stretch(verts[k - 1].2, verts[k].2);
        let seg = [(verts[k - 1].0, verts[k - 1].1), (verts[k].0, verts[k].1)];
        match runs.last_mut() {
            Some((t, pts)) if *t == s => pts.push(seg[1]),
            _ => runs.push((s, seg.to_vec())),
        }
    }
    let all: Vec<(f64, f64)> = verts.iter().map(|v| (v.0, v.1)).collect();
    let s = Scatter {
        title: v.title,
        x_desc: v.parameter,
        y_desc: measure,
        sets: vec![(String::new(), all)],
        marks: Vec::new(),
        zero_line: false,
        lines: true,
    };
    let [x0, x1, y0, y1] = scatter_bounds(&s);
    let (px, py) = (((x1 - x0) * 0.03).max(1e-9), ((y1 - y0) * 0.08).max(1e-9));
    let root = SVGBackend::new(&path, (900, 600)).into_drawing_area();
    let e = wrap(&path);
    let title = format!("{}: stability along {}", v.title, v.parameter);
    let mut chart = axes(
        &root,
        (&title, v.parameter, measure),
        [x0 - px, x1 + px, y0 - py, y1 + py],
        &e,
    )?;
    draw_stretches(&mut chart, &runs, &e)?;
    let marks: Vec<(&str, f64, f64)> = v
        .bifurcations
        .iter()
        .map(|b| (b.0, b.2, y(b.3, b.4)))
        .collect();
    draw_bifurcation_marks(&mut chart, &marks, &e)?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .label_font((FONT, 12))
        .draw()
        .map_err(&e)?;
    root.present().map_err(&e)?;
    Ok(())
}

/// The runs of a bifurcation diagram, each labelled once in the legend.
fn draw_stretches<E2>(
    chart: &mut Chart<'_, '_>,
    runs: &[(Stretch, Vec<(f64, f64)>)],
    e: &E2,
) -> Result<()>
where
    E2: Fn(DrawingAreaErrorKind<std::io::Error>) -> anyhow::Error,
{
    let blue = body_colour(0);
    let mut labelled = Vec::new();
    for (s, pts) in runs {
        let drawn = match s {
            Stretch::Stable => chart
                .draw_series(LineSeries::new(pts.iter().copied(), blue.stroke_width(2)))
                .map_err(e)?,
            Stretch::Unstable => chart
                .draw_series(DashedLineSeries::new(
                    pts.iter().copied(),
                    8,
                    6,
                    blue.stroke_width(2),
                ))
                .map_err(e)?,
            Stretch::Unknown => chart
                .draw_series(LineSeries::new(
                    pts.iter().copied(),
                    BLACK.mix(0.3).stroke_width(1),
                ))
                .map_err(e)?,
        };
        if !labelled.contains(s) {
            labelled.push(*s);
            let (name, style) = match s {
                Stretch::Stable => ("stable (all |λ| < 1)", blue.stroke_width(2)),
                Stretch::Unstable => ("unstable (dashed)", blue.mix(0.6).stroke_width(2)),
                Stretch::Unknown => ("no multipliers", BLACK.mix(0.3).stroke_width(1)),
            };
            let dashed = *s == Stretch::Unstable;
            drawn.label(name).legend(move |(x, y)| {
                if dashed {
                    PathElement::new(vec![(x, y), (x + 6, y)], style)
                } else {
                    PathElement::new(vec![(x, y), (x + 16, y)], style)
                }
            });
        }
    }
    Ok(())
}

/// The bifurcations of a diagram: a marker each and its kind beside it.
fn draw_bifurcation_marks<E2>(
    chart: &mut Chart<'_, '_>,
    marks: &[(&str, f64, f64)],
    e: &E2,
) -> Result<()>
where
    E2: Fn(DrawingAreaErrorKind<std::io::Error>) -> anyhow::Error,
{
    let red = body_colour(1);
    chart
        .draw_series(
            marks
                .iter()
                .map(|(_, p, y)| Circle::new((*p, *y), 5, red.filled())),
        )
        .map_err(e)?;
    chart
        .draw_series(marks.iter().map(|(k, p, y)| {
            Text::new(format!("  {}", kind_label(k)), (*p, *y), (FONT, 12)).into_dyn()
        }))
        .map_err(e)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitfind_search::trajectory::{BodyInfo, BodyPose};

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("gaitfind-unit-{name}-{}", std::process::id()));
        std::fs::remove_dir_all(&d).ok();
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// A leg standing on its foot at the origin, upright in the ground's frame, over two
    /// frames: the ground at y = 0.
    fn leg() -> Trajectory {
        let frame = |t: f64| Frame {
            t,
            phase: 0,
            mirrored: false,
            q: vec![0.0],
            qd: vec![0.0],
            energy: 0.0,
            bodies: vec![Some(BodyPose {
                points: vec![[0.0, 0.0], [0.0, 0.5], [0.0, 1.0]],
                velocities: vec![[0.0; 2]; 3],
            })],
        };
        Trajectory {
            model: "leg".into(),
            bodies: vec![BodyInfo {
                name: "leg".into(),
                points: vec!["origin".into(), "com".into(), "hip".into()],
                mass: 1.0,
            }],
            coords: vec![vec!["th_leg".into()]],
            frames: vec![frame(0.0), frame(1.0)],
            supports: vec![[0.0, 0.0]],
            phase_roots: vec![Some([0.0, 0.0])],
            surface_y: Some(0.0),
            hanging: false,
            mirror_x: None,
            trace: None,
        }
    }

    /// The two-point black polylines of stroke width 2 (the ground lines), as pixel
    /// coordinates.
    fn ground_lines(svg: &str) -> Vec<[f64; 4]> {
        svg.lines()
            .filter(|l| l.contains("<polyline") && l.contains("stroke=\"#000000\""))
            .filter(|l| l.contains("stroke-width=\"2\""))
            .filter_map(|l| {
                let pts = l.split("points=\"").nth(1)?.split('"').next()?;
                let v: Vec<f64> = pts
                    .split([' ', ','])
                    .filter(|s| !s.is_empty())
                    .map(|s| s.parse().unwrap())
                    .collect();
                (v.len() == 4).then(|| [v[0], v[1], v[2], v[3]])
            })
            .collect()
    }

    #[test]
    fn a_filmstrip_on_a_slope_turns_the_ground_down_to_the_right() {
        let d = temp("slope");
        let (level, tilted) = (d.join("level.svg"), d.join("tilted.svg"));
        filmstrip(&level, &leg(), 2, "leg", 0.0).unwrap();
        filmstrip(&tilted, &leg(), 2, "leg", 0.2).unwrap();
        let lines = |p: &Path| ground_lines(&std::fs::read_to_string(p).unwrap());
        let flat = lines(&level);
        assert_eq!(flat.len(), 2, "one ground line per snapshot: {flat:?}");
        assert!(flat.iter().all(|l| l[1] == l[3]), "level: {flat:?}");
        let steep = lines(&tilted);
        assert_eq!(steep.len(), 2, "{steep:?}");
        for l in &steep {
            // Pixel y grows downward: the right end is lower, at the slope's angle
            // (the plot's x and y scales differ by the caption and margins: a loose bound).
            let angle = ((l[3] - l[1]) / (l[2] - l[0])).atan();
            assert!((angle - 0.2).abs() < 0.05, "ground at {angle} rad: {l:?}");
        }
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn the_bifurcation_picture_dashes_the_unstable_stretch_and_names_the_crossing() {
        let d = temp("bif");
        let xs: Vec<[f64; 1]> = (0..6).map(|i| [0.1 * f64::from(i)]).collect();
        let mut view = StabilityView {
            title: "toy",
            parameter: "mu",
            unknowns: &["x".to_string()],
            points: xs
                .iter()
                .enumerate()
                .map(|(i, x)| (i as f64, x.as_slice(), None, Some(0.6 + 0.15 * i as f64)))
                .collect(),
            bifurcations: vec![("period_doubling", 2, 2.6, xs[2].as_slice(), None)],
        };
        let p = bifurcation_picture(&view, &d)
            .unwrap()
            .expect("multipliers: drawn");
        let svg = std::fs::read_to_string(&p).unwrap();
        assert!(svg.contains("period doubling (−1)"), "the kind is named");
        assert!(svg.contains("unstable (dashed)") && svg.contains("stable (all"));
        // The dashed stretch is many short pieces, the solid one a single polyline.
        let blue = svg.matches("stroke=\"#1F77B4\"").count();
        assert!(blue > 6, "{blue} blue pieces");
        // Without multipliers there is no picture.
        view.points.iter_mut().for_each(|p| p.3 = None);
        let none = temp("none");
        assert!(bifurcation_picture(&view, &none).unwrap().is_none());
        for dir in [d, none] {
            std::fs::remove_dir_all(dir).ok();
        }
    }
}
