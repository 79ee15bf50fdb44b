//! Arguments plus the model file → validated inputs for the commands ("high args"): the
//! model file with its `--set` overrides and searches here, one `*Config` per command in the
//! submodules, built before any work.

pub mod continuation;
pub mod search;
pub mod shard;
pub mod simulate;

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, Result};
use gaitfind_dynamics::model::Expr;
use gaitfind_dynamics::Model;
use gaitfind_search::starts_from::check_sources;
use gaitfind_search::{GridKind, ModelHalfMap, SearchError, SearchSpec, StartSource};
use serde::Deserialize;

use crate::error::{coded, INVALID_INPUT};
use crate::output::schema::{Needs, ResultFile};

/// Splits `--set NAME=EXPR` into the name and the value's text.
fn split_set(s: &str) -> Result<(&str, &str)> {
    match s.split_once('=') {
        Some((n, v)) if !n.trim().is_empty() => Ok((n.trim(), v.trim())),
        _ => Err(coded(
            INVALID_INPUT,
            anyhow!("--set `{s}`: expected NAME=VALUE"),
        )),
    }
}

/// Evaluates the `--set NAME=EXPR` overrides, in order (a later one of the same name wins).
///
/// A value is a number or an expression in the model file's syntax; an expression may use
/// the file's parameters (`pi` and `g` included), evaluated with the earlier overrides
/// applied, so `--set w=2*w` doubles the file's value.
fn eval_sets(source: &str, path: &Path, sets: &[String]) -> Result<Vec<(String, f64)>> {
    let mut done: Vec<(String, f64)> = Vec::with_capacity(sets.len());
    for s in sets {
        let (name, text) = split_set(s)?;
        let bad = |e: &dyn std::fmt::Display| coded(INVALID_INPUT, anyhow!("--set `{s}`: {e}"));
        let v = match text.parse::<f64>() {
            Ok(v) => v,
            Err(_) => {
                let e = Expr::parse(text).map_err(|e| bad(&e))?;
                if e.var_names().is_empty() {
                    e.eval_slice(&[])
                } else {
                    let m =
                        Model::from_toml_str_with(source, &done).map_err(|e| in_file(path, e))?;
                    m.parameters().eval(&e)
                }
                .map_err(|e| bad(&e))?
            }
        };
        if !v.is_finite() {
            return Err(bad(&"value must be finite"));
        }
        done.retain(|(n, _)| n != name);
        done.push((name.to_string(), v));
    }
    Ok(done)
}

/// Invalid input (exit code 2) in the model file `path`.
fn in_file(path: &Path, e: impl std::fmt::Display) -> anyhow::Error {
    coded(INVALID_INPUT, anyhow!("{}: {e}", path.display()))
}

/// A `solutions.json` written by `search -o` or `continue -o`, as `--from-solution` reads it.
pub struct Solutions {
    path: std::path::PathBuf,
    /// The parameters the solutions were computed with.
    parameters_set: Vec<(String, f64)>,
    xs: Vec<Vec<f64>>,
}

/// Reads a `solutions.json` for `--from-solution`.
fn read_solutions(path: &Path) -> Result<Solutions> {
    let doc = ResultFile::read(path, "a solutions.json", Needs::Solutions)?;
    Ok(Solutions {
        path: path.to_path_buf(),
        parameters_set: doc.parameters_set,
        xs: doc.solutions.into_iter().flatten().map(|s| s.x).collect(),
    })
}

impl Solutions {
    /// The solutions' unknowns, checked to be `n` each (and at least one).
    pub fn starts(&self, n: usize) -> Result<Vec<Vec<f64>>> {
        if self.xs.is_empty() || self.xs.iter().any(|x| x.len() != n) {
            return Err(coded(
                INVALID_INPUT,
                anyhow!(
                    "{}: expected \"solutions\": [{{\"x\": [{n} numbers]}}, …]",
                    self.path.display()
                ),
            ));
        }
        Ok(self.xs.clone())
    }
}

/// The `--set` arguments with the `parameters_set` of a `--from-solution` file in front:
/// the file's values apply unless the command line sets the same name, and `except` (the
/// parameter `continue` varies, with its `--from` value) is left out. Says on stderr what it
/// took from the file and what the command line replaced.
fn sets_with(
    sets: &[String],
    file: Option<&Solutions>,
    except: Option<(&str, f64)>,
) -> Vec<String> {
    let Some(file) = file else {
        return sets.to_vec();
    };
    let mut out = Vec::with_capacity(file.parameters_set.len() + sets.len());
    for (name, v) in &file.parameters_set {
        let given = sets
            .iter()
            .find(|s| split_set(s).is_ok_and(|(n, _)| n == name));
        let f = file.path.display();
        if let Some(s) = given {
            let same = split_set(s).is_ok_and(|(_, t)| t.parse::<f64>() == Ok(*v));
            if !same {
                crate::io::note!(
                    "note: --set {s} replaces {name} = {v} of the parameters_set of {f}"
                );
            }
        } else if let Some((p, from)) = except.filter(|(p, _)| p == name) {
            if *v != from {
                crate::io::note!("note: {f} has {p} = {v}; the branch starts at --from {from}");
            }
        } else {
            crate::io::note!("note: {name} = {v} from the parameters_set of {f}");
            out.push(format!("{name}={v}"));
        }
    }
    out.extend(sets.iter().cloned());
    out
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
    /// The `--set` overrides as evaluated (one per name, in the order given).
    pub sets: Vec<(String, f64)>,
}

#[derive(Deserialize)]
struct SearchesOnly {
    #[serde(default)]
    search: BTreeMap<String, toml::Spanned<SearchSpec>>,
}

/// [`load`] with the `parameters_set` of a `--from-solution` file (if any) in front of the
/// `--set` arguments, as [`sets_with`] merges them; returns the solutions too.
pub fn load_with_solutions(
    path: &Path,
    sets: &[String],
    from_solution: Option<&Path>,
    except: Option<(&str, f64)>,
) -> Result<(Loaded, Option<Solutions>)> {
    let solutions = from_solution.map(read_solutions).transpose()?;
    let loaded = load(path, &sets_with(sets, solutions.as_ref(), except))?;
    Ok((loaded, solutions))
}

/// Reads and validates a model file with parameter overrides.
pub fn load(path: &Path, sets: &[String]) -> Result<Loaded> {
    let source = crate::io::read_input(path)?;
    let overrides = eval_sets(&source, path, sets)?;
    let model = Model::from_toml_str_with(&source, &overrides).map_err(|e| in_file(path, e))?;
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
        sets: overrides,
    })
}

impl Loaded {
    /// Compiles search `name` (default: the first in the file).
    pub fn half_map(&self, path: &Path, name: Option<&str>) -> Result<ModelHalfMap> {
        let (n, spec) = self.search_spec(path, name)?;
        ModelHalfMap::new(&self.model, n, spec).map_err(|e| self.search_error(path, n, e))
    }

    /// As [`Loaded::half_map`], with the scan ranges of unknowns replaced by `--range
    /// NAME=LO,HI` arguments.
    pub fn half_map_with_ranges(
        &self,
        path: &Path,
        name: Option<&str>,
        ranges: &[String],
    ) -> Result<ModelHalfMap> {
        if ranges.is_empty() {
            return self.half_map(path, name);
        }
        let (n, spec) = self.search_spec(path, name)?;
        let mut spec = spec.clone();
        set_ranges(n, &mut spec, ranges)?;
        ModelHalfMap::new(&self.model, n, &spec).map_err(|e| self.search_error(path, n, e))
    }

    /// The searches of `map`'s `starts_from` (none without one), compiled at `map`'s
    /// tolerance and method and checked against it.
    ///
    /// # Errors
    /// Invalid input naming `search.NAME.starts_from` and the cause: a search that is
    /// missing, is `map` itself, does not compile, or does not end in the coordinates
    /// `map` starts in; an unknown of `map` that is not a start coordinate's name.
    pub fn starts_from_sources(&self, path: &Path, map: &ModelHalfMap) -> Result<Vec<StartSource>> {
        let Some(sf) = &map.spec().starts_from else {
            return Ok(Vec::new());
        };
        let place = format!("{}: search.{}.starts_from", path.display(), map.name());
        let mut out = Vec::new();
        for name in &sf.searches {
            if name == map.name() {
                return Err(coded(
                    INVALID_INPUT,
                    anyhow!("{place}: `{name}` is this search itself"),
                ));
            }
            let m = self
                .half_map(path, Some(name))
                .map_err(|e| coded(INVALID_INPUT, anyhow!("{place}: {e:#}")))?
                .with_tolerance(map.tolerance())
                .with_method(map.method());
            out.push(StartSource {
                name: name.clone(),
                map: m,
            });
        }
        check_sources(map, &out)
            .map_err(|e| coded(INVALID_INPUT, anyhow!("{}: {e}", path.display())))?;
        Ok(out)
    }

    /// Search `name` (default: the first in the file) and its name.
    fn search_spec(&self, path: &Path, name: Option<&str>) -> Result<(&str, &SearchSpec)> {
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
        Ok((n, spec))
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

/// Applies `--range NAME=LO,HI` arguments to the unknowns of search `search`.
fn set_ranges(search: &str, spec: &mut SearchSpec, ranges: &[String]) -> Result<()> {
    if spec.grid.kind == GridKind::PhaseEnergy {
        return Err(coded(
            INVALID_INPUT,
            anyhow!(
                "--range: search `{search}` has a phase_energy grid, which scans the phase and \
                 the energy ratio, not the unknowns' ranges (set grid.phase and grid.energy \
                 in the file)"
            ),
        ));
    }
    for r in ranges {
        let bad = |why: String| coded(INVALID_INPUT, anyhow!("--range `{r}`: {why}"));
        let (name, lo_hi) = r
            .split_once('=')
            .ok_or_else(|| bad("expected NAME=LO,HI".into()))?;
        let bounds: Vec<&str> = lo_hi.split(',').collect();
        let [lo, hi] = bounds[..] else {
            return Err(bad("expected NAME=LO,HI".into()));
        };
        let num = |t: &str| {
            t.trim()
                .parse::<f64>()
                .map_err(|_| bad(format!("`{t}` is not a number")))
        };
        let (lo, hi) = (num(lo)?, num(hi)?);
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(bad("LO and HI must be finite".into()));
        }
        if lo >= hi {
            return Err(bad("needs lo < hi".into()));
        }
        let name = name.trim();
        let Some(u) = spec.unknowns.iter_mut().find(|u| u.name == name) else {
            let known: Vec<&str> = spec.unknowns.iter().map(|u| u.name.as_str()).collect();
            return Err(bad(format!(
                "search `{search}` has no unknown `{name}` (known: {})",
                known.join(", ")
            )));
        };
        u.range = Some([lo, hi]);
    }
    Ok(())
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
