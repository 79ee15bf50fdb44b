//! Embeds the library: load `models/two_link.toml`, find gait A, print it.
//!
//! `cargo run --release -p gaitfind-search --example gait_a`

use gaitfind_dynamics::Model;
use gaitfind_search::{default_grid, search, ModelHalfMap, SearchOptions, SearchSpec};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let src = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/two_link.toml"
    ))?;
    let model = Model::from_toml_str(&src)?;
    // The library does not read files: the search table is deserialised here.
    let table: toml::Table = toml::from_str(&src)?;
    let spec: SearchSpec = table["search"]["k1"].clone().try_into()?;
    let map = ModelHalfMap::new(&model, "k1", &spec)?;
    let grid = default_grid(&map, None)?;
    let report = search(&map, Some(&grid), &[], &SearchOptions::default(), &|_| {})?;
    // Gait A: the lowest-energy forward gait without reversals.
    let a = report
        .solutions
        .iter()
        .find(|s| s.reversals.iter().all(|r| *r == 0))
        .ok_or("no gait found")?;
    println!(
        "gait A: rates {:?} rad/s, half period {:.6} s, E/E_ref {:.4}, |r| {:.1e}, {:.1} digits",
        a.x,
        a.half_period,
        a.energy_ratio.unwrap_or(f64::NAN),
        a.residual_norm,
        a.digits
    );
    Ok(())
}
