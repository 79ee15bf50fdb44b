//! The convergence study of the two-link enumeration from rest (docs/physics.md §4.3): the
//! rest searches bracketed on grids of N points, N doubled from the first count given, and
//! per k the gaits found, the mirror images missing, the discontinuities and failures; then,
//! on the finest grid, every gait of k = 2 and k = 3 against the default searches `k2`, `k3`
//! (`gaitfind search models/two_link.toml --search k2`, their `starts_from` included), with
//! Newton on the search's map from each gait the search missed.
//!
//! `cargo run --release -p gaitfind-acceptance --example enumerate_rest -- [N0] [LEVELS] [compare]`

use std::time::Instant;

use gaitfind_acceptance::enumerate::{enumerate, k_map_at, occurrences, Enumeration, RestGait};
use gaitfind_acceptance::{default_search, half_map, model};
use gaitfind_search::{default_grid, HalfMap, Newton, Par};

/// Relative tolerance of a match between an enumerated gait and a search's solution.
const MATCH: f64 = 1e-6;

fn matches(g: &RestGait, x: &[f64]) -> bool {
    g.matches(x, MATCH)
}

fn compare(e: &Enumeration, k: usize) {
    let m = model("two_link");
    let map = half_map("two_link", &m, &format!("k{k}"));
    let t = Instant::now();
    let rep = default_search("two_link", &m, &map);
    let pairs = e.pairs(k);
    println!(
        "k = {k}: default search {} solutions ({:.1} s), enumeration {} mirror pairs",
        rep.solutions.len(),
        t.elapsed().as_secs_f64(),
        pairs.len()
    );
    for s in &rep.solutions {
        let found = pairs.iter().any(|g| matches(g, &s.x));
        println!(
            "  search  E/E_ref {:.10} w = ({:.10}, {:.10}) T {:.6} {}",
            s.energy_ratio.unwrap_or(f64::NAN),
            s.x[0],
            s.x[1],
            s.half_period,
            if found {
                "in the enumeration"
            } else {
                "NOT IN THE ENUMERATION"
            }
        );
    }
    for g in &pairs {
        if rep.solutions.iter().any(|s| matches(g, &s.x)) {
            continue;
        }
        let nr = Newton::default().solve(&map, &g.rates, &mut map.workspace());
        let at = k_map_at(&map, &g.rates);
        println!(
            "  missed  E/E_ref {:.10} w = ({:.10}, {:.10}) T {:.6} {} a = {:.10}; k-map |r| {:.1e}; Newton {:?} in {} to |dx| {:.1e}",
            g.energy_ratio,
            g.rates[0],
            g.rates[1],
            g.half_period,
            g.family,
            g.alpha,
            at.map_or(f64::NAN, |a| a.0),
            nr.status,
            nr.iterations,
            (nr.x[0] - g.rates[0]).abs().max((nr.x[1] - g.rates[1]).abs()),
        );
    }
}

fn cells(name: &str, points: usize, lo: f64, hi: f64) {
    let m = model("two_link");
    let map = half_map("two_link", &m, name);
    let grid = default_grid(&map, Some(&[points])).expect("grid");
    let rep = gaitfind_search::bracket_roots(&map, &grid, &Newton::default(), 1e-8, Par::all())
        .expect("bracket");
    for p in &rep.scan.points {
        if (lo..=hi).contains(&p.x[0].abs()) {
            println!("  point {:.12} {:?}", p.x[0], p.outcome);
        }
    }
    for c in &rep.cells {
        if (lo..=hi).contains(&c.cell[0].abs()) {
            println!("  cell {:?} {:?}", c.cell, c.outcome);
        }
    }
}

fn main() {
    if let Ok(spec) = std::env::var("CELLS") {
        let v: Vec<&str> = spec.split(',').collect();
        cells(
            v[0],
            v[1].parse().unwrap(),
            v[2].parse().unwrap(),
            v[3].parse().unwrap(),
        );
        return;
    }
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n0: usize = args.first().map_or(401, |a| a.parse().expect("N0"));
    let levels: usize = args.get(1).map_or(5, |a| a.parse().expect("LEVELS"));
    let m = model("two_link");
    let mut last = None;
    for level in 0..levels {
        let points = (n0 - 1) * (1 << level) + 1;
        let t = Instant::now();
        let e = enumerate(&m, points, &occurrences(3), Par::all());
        let per_k: Vec<String> = (1..=4)
            .map(|k| {
                format!(
                    "k{k} {} ({} unpaired)",
                    e.of_k(k).len(),
                    e.unpaired(k).len()
                )
            })
            .collect();
        println!(
            "N = {points}: {}; {} jumps, {} failed cells, {} failed points; {:.1} s",
            per_k.join(", "),
            e.jumps,
            e.failed_cells,
            e.failed_points,
            t.elapsed().as_secs_f64()
        );
        if std::env::var_os("UNPAIRED").is_some() {
            for k in 1..=3 {
                for g in e.unpaired(k) {
                    println!("  unpaired k{k} {g:?}");
                }
            }
        }
        last = Some(e);
    }
    let e = last.expect("at least one level");
    for k in 1..=3 {
        println!("k = {k}, one of each mirror pair:");
        for g in e.pairs(k) {
            println!(
                "  E/E_ref {:.10} {:>6} o{} a = {:.10} w = ({:.10}, {:.10}) T {:.6} |r| {:.1e}",
                g.energy_ratio,
                g.family,
                g.occurrence,
                g.alpha,
                g.rates[0],
                g.rates[1],
                g.half_period,
                g.residual
            );
        }
    }
    if args.get(2).is_some_and(|a| a == "compare") {
        compare(&e, 2);
        compare(&e, 3);
    }
}
