//! Generated chains of n identical links for the cost-against-links benchmarks: a hanging
//! chain of total length 1 m and mass 1 kg, pinned at its top, each link a uniform rod.
//! The half-map starts from the chain hanging straight down with every link turning at the
//! same rate `w` (so the first mode carries most of the energy whatever n is) and ends at
//! the first reversal of the top link's rate, like the two-link brachiator's `k1` search.

use gaitfind_dynamics::Model;
use gaitfind_search::{GridKind, ModelHalfMap, SearchSpec};

/// The start rate of every link (rad/s) at which a map is timed.
pub const RATE: f64 = 1.5;

/// The model file of an `n`-link chain, with one search `swing` of `n` unknowns.
pub fn chain_toml(n: usize) -> String {
    let mut s = format!(
        "name = \"chain{n}\"\n\
         description = \"{n} uniform links in a hanging chain, 1 m and 1 kg in all\"\n\n\
         [parameters]\nn = {n}\nl = \"1/n\"\nm = \"1/n\"\n\n\
         [root]\nbody = \"l1\"\nkind = \"pinned\"\npoint = \"top\"\n"
    );
    for i in 1..=n {
        s.push_str(&format!(
            "\n[[body]]\nname = \"l{i}\"\nmass = \"m\"\ninertia = \"m*l^2/12\"\ncom = \"l/2\"\n"
        ));
        if i == 1 {
            s.push_str("points = { top = 0, end = \"l\" }\n");
        } else {
            s.push_str(&format!(
                "parent = \"l{}\"\njoint = \"end\"\npoints = {{ end = \"l\" }}\n",
                i - 1
            ));
        }
    }
    let unknowns: Vec<String> = (1..=n)
        .map(|i| format!("{{ name = \"w{i}\", range = [-5, 5], mirror = -1 }}"))
        .collect();
    let rates: Vec<String> = (1..=n).map(|i| format!("l{i} = \"w{i}\"")).collect();
    // n conditions: the other links' rates, and the bottom link's angle.
    let mut conditions: Vec<String> = (2..=n).map(|i| format!("\"dth_l{i}\"")).collect();
    conditions.push(format!("\"th_l{n}\""));
    s.push_str(&format!(
        "\n[search.swing]\nunknowns = [{}]\nstart.rates = {{ {} }}\n\
         section = {{ event = \"dth_l1\", direction = \"either\", occurrence = 1, t_max = 5 }}\n\
         conditions = [{}]\ngrid = {{ points = [2] }}\n",
        unknowns.join(", "),
        rates.join(", "),
        conditions.join(", ")
    ));
    s
}

/// The `swing` half-map of an `n`-link chain at tolerance `tol`.
pub fn chain_map(n: usize, tol: f64) -> ModelHalfMap {
    map_from_toml(&chain_toml(n), "swing", tol)
}

/// The search `name` of a model file's text, at tolerance `tol`, evaluated at the
/// unknowns themselves (no grid transform).
pub fn map_from_toml(src: &str, name: &str, tol: f64) -> ModelHalfMap {
    let model = Model::from_toml_str(src).expect("valid model");
    let table: toml::Table = toml::from_str(src).expect("model file is TOML");
    let mut spec: SearchSpec = table["search"][name]
        .clone()
        .try_into()
        .expect("valid search spec");
    spec.grid.kind = GridKind::Unknowns;
    spec.tolerance = Some(tol);
    ModelHalfMap::new(&model, name, &spec).expect("valid search")
}
