//! How much of a search's Newton work goes into starts that converge to a gait an earlier
//! start (in the order of the starts) already found.
//!
//! Runs the default search of a model file's search (default `models/five_link.toml`,
//! `ricochet`) as `gaitfind search` does, one thread, and prints per start the iterations
//! (Jacobians) and whether it converged to a new gait, an already-found one or not at all,
//! then the totals.
//!
//! ```text
//! cargo run --release -p gaitfind-search --example newton_duplicates -- [MODEL [SEARCH]]
//! ```

use gaitfind_dynamics::Model;
use gaitfind_search::{default_grid, distinct_solves, search, ModelHalfMap, Par, SearchOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args.next().unwrap_or_else(|| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/five_link.toml").to_string()
    });
    let name = args.next().unwrap_or_else(|| "ricochet".to_string());
    let src = std::fs::read_to_string(&path)?;
    let model = Model::from_toml_str(&src)?;
    let table: toml::Table = toml::from_str(&src)?;
    let spec = table["search"][name.as_str()].clone().try_into()?;
    let map = ModelHalfMap::new(&model, &name, &spec)?;
    let grid = default_grid(&map, None)?;
    let opts = SearchOptions {
        par: Par::Seq,
        ..SearchOptions::default()
    };
    let rep = search(&map, Some(&grid), &[], &opts, &|_| {})?;
    let (mut found, mut new_it, mut dup_it, mut fail_it, mut dups) = (0, 0, 0, 0, 0);
    for (i, nr) in rep.newton.iter().enumerate() {
        let kind = if !nr.converged() {
            fail_it += nr.iterations;
            "not converged"
        } else {
            let d = distinct_solves(&map, &rep.newton[..=i], opts.dedup_tol).len();
            if d > found {
                found = d;
                new_it += nr.iterations;
                "new gait"
            } else {
                dups += 1;
                dup_it += nr.iterations;
                "already found"
            }
        };
        println!("start {i:4}: {:3} iterations, {kind}", nr.iterations);
    }
    println!(
        "{} starts: {found} gaits in {new_it} iterations; {dups} starts to an already-found \
         gait in {dup_it} iterations; {} not converged in {fail_it} iterations",
        rep.newton.len(),
        rep.newton.len() - found - dups
    );
    Ok(())
}
