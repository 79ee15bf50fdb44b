//! Helpers of the acceptance suite: load the model files in `models/` and their searches
//! exactly as the CLI does (through the public API).

pub mod enumerate;

use std::path::PathBuf;

use gaitfind_dynamics::Model;
use gaitfind_search::{
    default_grid, search_with, starts_from, ModelHalfMap, SearchOptions, SearchReport, SearchSpec,
    StartSource,
};

/// Path of `models/<name>.toml`.
pub fn model_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("models")
        .join(format!("{name}.toml"))
}

/// The text of `models/<name>.toml`.
pub fn model_source(name: &str) -> String {
    std::fs::read_to_string(model_path(name))
        .unwrap_or_else(|e| panic!("reading models/{name}.toml: {e}"))
}

/// Loads `models/<name>.toml`.
pub fn model(name: &str) -> Model {
    Model::from_toml_str(&model_source(name)).unwrap_or_else(|e| panic!("models/{name}.toml: {e}"))
}

/// Loads `models/<name>.toml` with parameter overrides.
pub fn model_with(name: &str, set: &[(&str, f64)]) -> Model {
    let o: Vec<(String, f64)> = set.iter().map(|(n, v)| (n.to_string(), *v)).collect();
    Model::from_toml_str_with(&model_source(name), &o)
        .unwrap_or_else(|e| panic!("models/{name}.toml: {e}"))
}

/// The search `search` of `models/<name>.toml` as written.
pub fn search_spec(name: &str, search: &str) -> SearchSpec {
    let table: toml::Table = toml::from_str(&model_source(name)).expect("valid TOML");
    let spec = table
        .get("search")
        .and_then(|s| s.get(search))
        .unwrap_or_else(|| panic!("models/{name}.toml has no [search.{search}]"))
        .clone();
    spec.try_into()
        .unwrap_or_else(|e| panic!("search.{search}: {e}"))
}

/// The search `search` of `models/<name>.toml`, compiled against `model`.
pub fn half_map(name: &str, model: &Model, search: &str) -> ModelHalfMap {
    let spec = search_spec(name, search);
    ModelHalfMap::new(model, search, &spec).unwrap_or_else(|e| panic!("{e}"))
}

/// The search `map` (of `models/<name>.toml`) as `gaitfind search` runs it by default: its
/// default grid, the Newton starts of its `starts_from` (at its tolerance and method), and
/// the default options.
///
/// # Panics
/// If a search of `starts_from` is missing or the search fails to run.
pub fn default_search(name: &str, model: &Model, map: &ModelHalfMap) -> SearchReport {
    let opts = SearchOptions::default();
    let more = map.spec().starts_from.as_ref().map(|sf| {
        let sources: Vec<StartSource> = sf
            .searches
            .iter()
            .map(|n| StartSource {
                name: n.clone(),
                map: half_map(name, model, n)
                    .with_tolerance(map.tolerance())
                    .with_method(map.method()),
            })
            .collect();
        starts_from(map, &sources, sf.reverse_time, &opts.newton, opts.par)
            .unwrap_or_else(|e| panic!("starts_from of {}: {e}", map.name()))
    });
    let grid = default_grid(map, None).expect("default grid");
    let starts = more.as_ref().map_or(&[][..], |f| &f.starts[..]);
    let mut rep = search_with(map, Some(&grid), &[], starts, &opts, &|_| {})
        .unwrap_or_else(|e| panic!("search {}: {e}", map.name()));
    rep.starts_from = more;
    rep
}
