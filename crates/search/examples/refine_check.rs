//! Compares a refined scan with a uniform one on a model's search: the sign-change cells
//! of both, the points evaluated and the wall times.
//!
//! `cargo run --release -p gaitfind-search --example refine_check -- MODEL SEARCH POINTS [THREADS]`

use std::time::Instant;

use gaitfind_dynamics::Model;
use gaitfind_search::{default_grid, ModelHalfMap, Par, SearchSpec};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [model, search, points, rest @ ..] = &args[..] else {
        return Err("usage: refine_check MODEL SEARCH POINTS [THREADS]".into());
    };
    let threads: usize = rest.first().map_or(Ok(2), |t| t.parse())?;
    let src = std::fs::read_to_string(model)?;
    let model = Model::from_toml_str(&src)?;
    let table: toml::Table = toml::from_str(&src)?;
    let spec: SearchSpec = table["search"][search.as_str()].clone().try_into()?;
    let map = ModelHalfMap::new(&model, search, &spec)?;
    let mut grid = default_grid(&map, None)?;
    let points: usize = points.parse()?;
    grid.axes.iter_mut().for_each(|a| a.points = points);
    let par = Par::Threads(std::num::NonZeroUsize::new(threads).ok_or("threads")?);
    let t0 = Instant::now();
    let refined = grid.run_refined(&map, par, &|_| {})?;
    let t_refined = t0.elapsed().as_secs_f64();
    let cells_refined = refined.seed_cells();
    println!(
        "refined: {} points in {t_refined:.2} s, {} sign-change cells, {:?}",
        refined.points.len(),
        cells_refined.len(),
        refined.refinement
    );
    if std::env::var_os("UNIFORM").is_some() {
        let t0 = Instant::now();
        let uniform = grid.run(&map, par, &|_| {})?;
        let t_uniform = t0.elapsed().as_secs_f64();
        let cells_uniform = uniform.seed_cells();
        let missed: Vec<usize> = cells_uniform
            .iter()
            .filter(|c| !cells_refined.contains(c))
            .map(|c| c.base)
            .collect();
        println!(
            "uniform: {} points in {t_uniform:.2} s, {} sign-change cells; missed by the refined scan: {missed:?}",
            uniform.points.len(),
            cells_uniform.len()
        );
        for p in &refined.points {
            assert_eq!(p, &uniform.points[p.index], "point {}", p.index);
        }
    }
    Ok(())
}
