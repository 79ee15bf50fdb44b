//! Arguments plus the model file → validated inputs for the commands ("high args").

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use gaitfind_dynamics::Model;
use gaitfind_search::{ModelHalfMap, SearchSpec};
use serde::Deserialize;

use crate::error::{coded, INVALID_INPUT};

/// `--set name=value` pairs.
pub fn parse_sets(sets: &[String]) -> Result<Vec<(String, f64)>> {
    sets.iter()
        .map(|s| {
            let (n, v) = s
                .split_once('=')
                .ok_or_else(|| anyhow!("--set `{s}`: expected NAME=VALUE"))?;
            let v: f64 = v
                .trim()
                .parse()
                .map_err(|_| anyhow!("--set `{s}`: `{v}` is not a number"))?;
            if !v.is_finite() {
                bail!("--set `{s}`: value must be finite");
            }
            Ok((n.trim().to_string(), v))
        })
        .collect::<Result<_>>()
        .map_err(|e| coded(INVALID_INPUT, e))
}

/// A comma-separated list of numbers.
pub fn parse_list(what: &str, s: &str) -> Result<Vec<f64>> {
    s.split(',')
        .map(|t| {
            let v: f64 = t
                .trim()
                .parse()
                .map_err(|_| anyhow!("{what}: `{t}` is not a number"))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(anyhow!("{what}: `{t}` is not finite"))
            }
        })
        .collect::<Result<_>>()
        .map_err(|e| coded(INVALID_INPUT, e))
}

/// The model file: its text and the validated model.
pub struct Loaded {
    /// The file's text, as read.
    pub source: String,
    pub model: Model,
    pub searches: Vec<(String, SearchSpec)>,
}

#[derive(Deserialize)]
struct SearchesOnly {
    #[serde(default)]
    search: BTreeMap<String, toml::Spanned<SearchSpec>>,
}

/// Reads and validates a model file with parameter overrides.
pub fn load(path: &Path, sets: &[String]) -> Result<Loaded> {
    let overrides = parse_sets(sets)?;
    let source =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let model = Model::from_toml_str_with(&source, &overrides)
        .map_err(|e| coded(INVALID_INPUT, anyhow!("{}: {e}", path.display())))?;
    let parsed: SearchesOnly = toml::from_str(&source).map_err(|e| {
        let line = e
            .span()
            .map(|s| source[..s.start].matches('\n').count() + 1)
            .unwrap_or(0);
        coded(
            INVALID_INPUT,
            anyhow!(
                "{}: line {line}: in [search]: {}",
                path.display(),
                e.message().trim()
            ),
        )
    })?;
    let mut searches: Vec<(usize, String, SearchSpec)> = parsed
        .search
        .into_iter()
        .map(|(n, s)| (s.span().start, n, s.into_inner()))
        .collect();
    searches.sort_by_key(|s| s.0);
    Ok(Loaded {
        source,
        model,
        searches: searches.into_iter().map(|(_, n, s)| (n, s)).collect(),
    })
}

impl Loaded {
    /// Compiles search `name` (default: the first in the file).
    pub fn half_map(&self, path: &Path, name: Option<&str>) -> Result<ModelHalfMap> {
        let (n, spec) = match name {
            Some(n) => self.searches.iter().find(|(m, _)| m == n).ok_or_else(|| {
                let known: Vec<&str> = self.searches.iter().map(|(m, _)| m.as_str()).collect();
                coded(
                    INVALID_INPUT,
                    anyhow!(
                        "{}: no [search.{n}] (searches: {})",
                        path.display(),
                        if known.is_empty() {
                            "none".into()
                        } else {
                            known.join(", ")
                        }
                    ),
                )
            })?,
            None => self.searches.first().ok_or_else(|| {
                coded(
                    INVALID_INPUT,
                    anyhow!(
                        "{}: the model file has no [search.NAME] table",
                        path.display()
                    ),
                )
            })?,
        };
        ModelHalfMap::new(&self.model, n, spec)
            .map_err(|e| coded(INVALID_INPUT, anyhow!("{}: {e}", path.display())))
    }
}
