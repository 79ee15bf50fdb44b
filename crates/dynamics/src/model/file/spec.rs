//! The TOML wire types of a model file, as serde reads them: numbers may still be
//! expressions, names are not yet resolved, and spans locate every value for error
//! messages.

use std::collections::BTreeMap;

use serde::Deserialize;
use toml::Spanned;

use crate::model::params::NumOrExpr;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct FileSpec {
    pub(super) name: String,
    #[serde(default)]
    pub(super) description: String,
    #[serde(default)]
    pub(super) parameters: BTreeMap<String, Spanned<NumOrExpr>>,
    /// The ground's inclination γ (rad), downhill toward +x.
    #[serde(default)]
    pub(super) slope: Option<Spanned<NumOrExpr>>,
    pub(super) root: RootSpec,
    #[serde(rename = "body")]
    pub(super) bodies: Vec<BodySpec>,
    #[serde(default, rename = "spring")]
    pub(super) springs: Vec<SpringSpec>,
    #[serde(default, rename = "damper")]
    pub(super) dampers: Vec<DamperSpec>,
    #[serde(default, rename = "coupling")]
    pub(super) couplings: Vec<CouplingSpec>,
    /// Search descriptions: read by the search layer, ignored here.
    #[serde(default)]
    #[allow(dead_code)]
    pub(super) search: Option<toml::Value>,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub(super) enum RootKind {
    Pinned,
    Floating,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RootSpec {
    pub(super) body: Spanned<String>,
    pub(super) kind: RootKind,
    #[serde(default)]
    pub(super) point: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) at: Option<Spanned<[NumOrExpr; 2]>>,
}

#[derive(Deserialize, Clone)]
#[serde(untagged)]
pub(super) enum PointSpec {
    Pair([NumOrExpr; 2]),
    Along(NumOrExpr),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct BodySpec {
    pub(super) name: Spanned<String>,
    #[serde(default)]
    pub(super) parent: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) joint: Option<Spanned<String>>,
    pub(super) mass: Spanned<NumOrExpr>,
    #[serde(default)]
    pub(super) inertia: Option<Spanned<NumOrExpr>>,
    #[serde(default)]
    pub(super) com: Option<Spanned<PointSpec>>,
    #[serde(default)]
    pub(super) points: BTreeMap<String, Spanned<PointSpec>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SpringSpec {
    pub(super) bodies: Spanned<Vec<String>>,
    pub(super) stiffness: Spanned<NumOrExpr>,
    #[serde(default)]
    pub(super) rest: Option<Spanned<NumOrExpr>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct DamperSpec {
    pub(super) bodies: Spanned<Vec<String>>,
    pub(super) coefficient: Spanned<NumOrExpr>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CouplingSpec {
    pub(super) bodies: Spanned<Vec<String>>,
    pub(super) inertia: Spanned<NumOrExpr>,
}
