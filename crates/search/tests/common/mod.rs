//! What the integration tests of this crate share: `models/two_link.toml` loaded.

use gaitfind_dynamics::Model;
use gaitfind_search::SearchSpec;

/// The model of `models/two_link.toml` and the spec of its search `name`.
pub fn two_link_spec(name: &str) -> (Model, SearchSpec) {
    let src = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/two_link.toml"
    ))
    .expect("models/two_link.toml");
    let model = Model::from_toml_str(&src).expect("two_link.toml loads");
    let table: toml::Table = toml::from_str(&src).expect("TOML");
    let spec = table["search"][name]
        .clone()
        .try_into()
        .expect("[search.NAME]");
    (model, spec)
}
