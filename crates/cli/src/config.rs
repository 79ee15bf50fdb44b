//! Arguments plus the model file → validated inputs for the commands ("high args").

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use gaitfind_dynamics::Model;
use gaitfind_search::{ModelHalfMap, SearchError, SearchSpec};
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
        let mut message = e.message().trim().to_string();
        if message.contains("invalid type: string") && message.contains("expected f64") {
            message.push_str(
                " (a search's settings are plain numbers; only its expression keys take expressions)",
            );
        }
        if let Some(text) = line.checked_sub(1).and_then(|i| source.lines().nth(i)) {
            let text = text.trim();
            if !text.is_empty() && text.len() < 120 {
                message = format!("{message} (in `{text}`)");
            }
        }
        coded(
            INVALID_INPUT,
            anyhow!("{}: line {line}: in [search]: {message}", path.display()),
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
        ModelHalfMap::new(&self.model, n, spec).map_err(|e| self.search_error(path, n, e))
    }

    /// A search's setup error as an invalid-input error naming the file, the line (of the
    /// key when it can be found, else of the search's table) and the search.
    pub fn search_error(&self, path: &Path, search: &str, e: SearchError) -> anyhow::Error {
        let place = match &e {
            SearchError::Expression { place, .. }
            | SearchError::Invalid { place, .. }
            | SearchError::NameClash { place, .. } => Some(place.as_str()),
            _ => None,
        };
        let prefix = format!("search.{search}");
        let key = place.and_then(|p| p.strip_prefix(&prefix));
        let line = match (key, place) {
            (Some(k), _) => key_line(&self.source, search, k.trim_start_matches('.')),
            // A key outside the file (`--grid`): no line.
            (None, Some(_)) => None,
            (None, None) => key_line(&self.source, search, ""),
        };
        let at = line.map_or(String::new(), |l| format!("line {l}: "));
        let msg = if key.is_some() || matches!(e, SearchError::OverDetermined { .. }) {
            format!("{at}{e}")
        } else {
            format!("{at}search `{search}`: {e}")
        };
        coded(INVALID_INPUT, anyhow!("{}: {msg}", path.display()))
    }
}

/// The line of key `key` (`unknowns[1].range`, `phases[2].root.body`, `section.t_max`)
/// of search `search` in `src`: the `[[search.S.K]]` header of the array element, the
/// `[search.S.K…]` header, or the `K = …` / `K.… = …` line inside `[search.S]`; else the
/// line of the `[search.S]` header. `None` when the search has no header of its own.
fn key_line(src: &str, search: &str, key: &str) -> Option<usize> {
    let first = key.split(['.', '[']).next().unwrap_or("");
    let index: usize = key
        .strip_prefix(first)
        .and_then(|r| r.strip_prefix('['))
        .and_then(|r| r.split(']').next())
        .and_then(|i| i.parse().ok())
        .unwrap_or(0);
    let table = format!("search.{search}");
    let sub = format!("{table}.{first}");
    let mut header = None;
    let mut in_table = false;
    let mut elements = 0;
    for (i, line) in src.lines().enumerate() {
        let t = line.trim();
        if let Some(h) = t.strip_prefix("[[").and_then(|h| h.split("]]").next()) {
            in_table = false;
            if !first.is_empty() && h.trim() == sub {
                if elements == index {
                    return Some(i + 1);
                }
                elements += 1;
            }
        } else if let Some(h) = t.strip_prefix('[').and_then(|h| h.split(']').next()) {
            let h = h.trim();
            in_table = h == table;
            if in_table {
                header = Some(i + 1);
            } else if !first.is_empty()
                && (h == sub || h.strip_prefix(&sub).is_some_and(|r| r.starts_with('.')))
            {
                return Some(i + 1);
            }
        } else if in_table && !first.is_empty() {
            if let Some(r) = t.strip_prefix(first) {
                if r.trim_start().starts_with(['=', '.']) {
                    return Some(element_line(src, i, index).unwrap_or(i + 1));
                }
            }
        }
    }
    header
}

/// For `key = [` on 0-based line `at` followed by one `{ … }` element per line: the
/// 1-based line of element `index`.
fn element_line(src: &str, at: usize, index: usize) -> Option<usize> {
    let mut lines = src.lines().enumerate().skip(at);
    let (_, first) = lines.next()?;
    if !first.trim_end().ends_with('[') {
        return None;
    }
    lines
        .take_while(|(_, l)| !l.trim_start().starts_with(']'))
        .filter(|(_, l)| l.trim_start().starts_with('{'))
        .nth(index)
        .map(|(i, _)| i + 1)
}
