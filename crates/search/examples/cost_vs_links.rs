//! How the cost of one half-map grows with the number of links.
//!
//! Generated hanging chains of 2, 3, 5, 8 and 12 links (1 m and 1 kg in all, see
//! `benches/support/chain.rs`), one half-map each at tolerance 1e-10 on one thread, from the
//! same start (every link turning at 1.5 rad/s). Rounds are interleaved (every chain once per
//! round) and the medians reported, so a noisy machine shifts all chains alike. Prints a
//! Markdown table and the fitted exponents of `time ∝ n^p`, and with `--svg PATH` draws the
//! log-log plot.
//!
//! ```text
//! cargo run --release -p gaitfind-search --example cost_vs_links -- [--rounds R] [--svg PATH]
//! ```

#[path = "../benches/support/chain.rs"]
mod chain;

use std::time::Instant;

use gaitfind_search::HalfMap;
use plotters::prelude::*;

const LINKS: [usize; 5] = [2, 3, 5, 8, 12];
const TOL: f64 = 1e-10;
/// Seconds of work per chain and round.
const SLICE: f64 = 0.25;

struct Row {
    n: usize,
    map_s: f64,
    jac_s: f64,
    rhs: usize,
    steps: usize,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// Least-squares slope of log y against log x.
fn exponent(x: &[f64], y: &[f64]) -> f64 {
    let lx: Vec<f64> = x.iter().map(|v| v.ln()).collect();
    let ly: Vec<f64> = y.iter().map(|v| v.ln()).collect();
    let k = lx.len() as f64;
    let (mx, my) = (lx.iter().sum::<f64>() / k, ly.iter().sum::<f64>() / k);
    let sxy: f64 = lx.iter().zip(&ly).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = lx.iter().map(|a| (a - mx) * (a - mx)).sum();
    sxy / sxx
}

fn plot(path: &str, rows: &[Row]) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::new(path, (640, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let ys: Vec<f64> = rows.iter().flat_map(|r| [r.map_s, r.jac_s]).collect();
    let lo = ys.iter().cloned().fold(f64::INFINITY, f64::min) / 2.0;
    let hi = ys.iter().cloned().fold(0.0, f64::max) * 2.0;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "one half-map against the number of links",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d((1.8f64..13.0).log_scale(), (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("links n")
        .y_desc("seconds per map")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    for (name, color, pick) in [
        ("map", BLUE, (|r: &Row| r.map_s) as fn(&Row) -> f64),
        ("map + Jacobian", RED, |r: &Row| r.jac_s),
    ] {
        let pts: Vec<(f64, f64)> = rows.iter().map(|r| (r.n as f64, pick(r))).collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))?;
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE)
        .draw()?;
    root.present()?;
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rounds = 7usize;
    let mut svg = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--rounds" => rounds = args.next().ok_or("--rounds needs a number")?.parse()?,
            "--svg" => svg = Some(args.next().ok_or("--svg needs a path")?),
            _ => return Err(format!("unknown argument {a}").into()),
        }
    }
    if rounds == 0 {
        return Err("--rounds must be at least 1".into());
    }
    let maps: Vec<_> = LINKS.iter().map(|&n| chain::chain_map(n, TOL)).collect();
    let mut rows = Vec::new();
    let mut reps = Vec::new();
    for (&n, map) in LINKS.iter().zip(&maps) {
        let mut ws = map.workspace();
        let x = vec![chain::RATE; n];
        let (mut r, mut jac) = (vec![0.0; n], vec![0.0; n * n]);
        map.eval(&x, &mut r, &mut ws)
            .map_err(|e| format!("{n} links: {e:?}"))?;
        let s = ws.stats();
        // Calibrate the repetitions so that one slice takes about SLICE seconds.
        let t0 = Instant::now();
        map.eval(&x, &mut r, &mut ws).expect("map");
        let one = t0.elapsed().as_secs_f64();
        reps.push(((SLICE / one).ceil() as usize).max(1));
        let t0 = Instant::now();
        map.eval_jacobian(&x, &mut r, &mut jac, &mut ws)
            .map_err(|e| format!("{n} links, Jacobian: {e:?}"))?;
        let onej = t0.elapsed().as_secs_f64();
        reps.push(((SLICE / onej).ceil() as usize).max(1));
        rows.push(Row {
            n,
            map_s: 0.0,
            jac_s: 0.0,
            rhs: s.n_rhs,
            steps: s.n_accepted,
        });
    }
    let mut samples = vec![(Vec::new(), Vec::new()); LINKS.len()];
    for _ in 0..rounds {
        for (i, (&n, map)) in LINKS.iter().zip(&maps).enumerate() {
            let mut ws = map.workspace();
            let x = vec![chain::RATE; n];
            let (mut r, mut jac) = (vec![0.0; n], vec![0.0; n * n]);
            let k = reps[2 * i];
            let t0 = Instant::now();
            for _ in 0..k {
                std::hint::black_box(
                    map.eval(std::hint::black_box(&x), &mut r, &mut ws)
                        .expect("map"),
                );
            }
            samples[i].0.push(t0.elapsed().as_secs_f64() / k as f64);
            let k = reps[2 * i + 1];
            let t0 = Instant::now();
            for _ in 0..k {
                std::hint::black_box(
                    map.eval_jacobian(std::hint::black_box(&x), &mut r, &mut jac, &mut ws)
                        .expect("map"),
                );
            }
            samples[i].1.push(t0.elapsed().as_secs_f64() / k as f64);
        }
    }
    for (row, (m, j)) in rows.iter_mut().zip(samples.iter_mut()) {
        row.map_s = median(m);
        row.jac_s = median(j);
    }
    println!("links | steps | RHS calls | map (s) | per RHS call (µs) | map + Jacobian (s)");
    println!("---: | ---: | ---: | ---: | ---: | ---:");
    for r in &rows {
        println!(
            "{} | {} | {} | {:.3e} | {:.2} | {:.3e}",
            r.n,
            r.steps,
            r.rhs,
            r.map_s,
            1e6 * r.map_s / r.rhs as f64,
            r.jac_s
        );
    }
    let n: Vec<f64> = rows.iter().map(|r| r.n as f64).collect();
    let per_map: Vec<f64> = rows.iter().map(|r| r.map_s).collect();
    let per_rhs: Vec<f64> = rows.iter().map(|r| r.map_s / r.rhs as f64).collect();
    let rhs: Vec<f64> = rows.iter().map(|r| r.rhs as f64).collect();
    let jac: Vec<f64> = rows.iter().map(|r| r.jac_s).collect();
    println!();
    println!(
        "fitted exponents p (time ∝ n^p, {rounds} interleaved rounds, medians): map {:.2}, \
         per RHS call {:.2}, RHS calls per map {:.2}, map + Jacobian {:.2}",
        exponent(&n, &per_map),
        exponent(&n, &per_rhs),
        exponent(&n, &rhs),
        exponent(&n, &jac)
    );
    if let Some(path) = svg {
        plot(&path, &rows)?;
        println!("wrote {path}");
    }
    Ok(())
}
