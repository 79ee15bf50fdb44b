//! The compiler of a `[search.NAME]` table: [`ModelHalfMap::new`] checks and compiles it
//! section by section against the model (the unknowns, the phases with their exit events,
//! the start state, the conditions and reported quantities, the grid and the tolerance),
//! naming the key of the first error; [`ModelHalfMap::at_parameter`] recompiles a map for
//! another value of a model parameter.

use std::sync::Arc;

use gaitfind_dynamics::ode::{Direction, EventSpec};
use gaitfind_dynamics::{Eom, Model, Root, Vec2};

use super::model::{ModelHalfMap, Phase, Transfer};
use super::problem::tolerance_problem;
use crate::error::SearchError;
use crate::quantity::{check_names, Compiled, Scope};
use crate::spec::{finite_range, GridKind, PhaseRootKind, PhaseSpec, SearchSpec, SectionSpec};

/// The search being compiled: its name (for the keys of messages) and its table.
struct Search<'a> {
    name: &'a str,
    spec: &'a SearchSpec,
}

impl Search<'_> {
    /// The key `search.NAME.key`.
    fn place(&self, key: &str) -> String {
        format!("search.{}.{key}", self.name)
    }

    fn invalid(&self, key: &str, reason: impl Into<String>) -> SearchError {
        SearchError::Invalid {
            place: self.place(key),
            reason: reason.into(),
        }
    }
}

impl ModelHalfMap {
    /// Compiles search `name` of `model`.
    ///
    /// # Errors
    /// [`SearchError`] naming the key for any expression that does not compile, an
    /// over-determined setup, or invalid settings.
    pub fn new(model: &Model, name: &str, spec: &SearchSpec) -> Result<Self, SearchError> {
        let s = Search { name, spec };
        let unknown_names = unknowns(&s, model)?;
        let n = unknown_names.len();
        if spec.impact.is_none() {
            counting(&s, n)?;
        }
        let (phases, phase_models) = compile_phases(&s, model, &unknown_names)?;
        let first = phase_models[0].clone();
        let last_model = phase_models
            .last()
            .expect("invariant: at least one phase")
            .clone();
        let (start_angles, start_rates) = start_state(&s, &first, &unknown_names)?;
        let event = phases.last().expect("invariant").exit.clone();
        let event_spec = phases.last().expect("invariant").exit_spec;
        if !(spec.section.t_max > 0.0 && spec.section.t_max.is_finite()) {
            return Err(s.invalid("section.t_max", "must be a positive time"));
        }
        let list =
            |m: &Model, texts: &[String], key: &str| state_list(&s, m, &unknown_names, texts, key);
        let step = super::stepmap::compile(name, spec, &last_model, &unknown_names)?;
        let conditions = list(&last_model, &spec.conditions, "conditions")?;
        let watch = list(&first, &spec.watch, "watch")?;
        let at_start = list(&first, &spec.at_start, "at_start")?;
        let touchdown = touchdown(&s, &last_model)?;
        let spacing = spec
            .spacing
            .as_ref()
            .map(|t| {
                Compiled::new(
                    &last_model,
                    &unknown_names,
                    t,
                    Scope::State,
                    &s.place("spacing"),
                )
            })
            .transpose()?;
        let energy_ref = energy_ref(&s, &last_model, &unknown_names)?;
        let tol = grid_and_tolerance(&s, n, energy_ref)?;
        let max_vars = start_angles
            .iter()
            .chain(&start_rates)
            .chain(&conditions)
            .chain(phases.iter().map(|p| &p.exit))
            .chain(&watch)
            .chain(&at_start)
            .chain(spacing.iter())
            .chain(step.iter().flat_map(|st| st.returns()))
            .chain(phases.iter().filter_map(|p| p.exit_when.as_ref()))
            .map(|c| c.vars().len())
            .max()
            .unwrap_or(0)
            .max(1);
        Ok(Self {
            name: name.to_string(),
            given: model.clone(),
            model: first,
            eom: phases[0].eom.clone(),
            unknown_names,
            spec: spec.clone(),
            start_angles,
            start_rates,
            phases,
            phase_models,
            event,
            event_spec,
            conditions,
            step,
            watch,
            at_start,
            touchdown,
            spacing,
            energy_ref,
            tol,
            method_given: spec.method,
            max_vars,
            paired: true,
            four_lanes: None,
        })
    }

    /// The same half-map (search, integrator tolerance, method and exit crossings) with the
    /// model's parameter `name` set to `value`: the model file is re-read with that override
    /// (the others of the model kept), so the value reaches every expression that uses it.
    /// Continuation builds its maps this way.
    ///
    /// # Errors
    /// [`SearchError::Parameter`] naming the parameter and value when the model refuses it
    /// (an unknown name, a mass that turns negative, a singular mass matrix), and any error
    /// of [`new`](Self::new) for the search at that value.
    pub fn at_parameter(&self, name: &str, value: f64) -> Result<Self, SearchError> {
        let model = self
            .given
            .with_parameters(&[(name.to_string(), value)])
            .map_err(|error| SearchError::Parameter {
                parameter: name.to_string(),
                value,
                error: Box::new(error),
            })?;
        let mut map = Self::new(&model, &self.name, &self.spec)?;
        map.tol = self.tol;
        map.method_given = self.method_given;
        for k in 0..self.phases.len() {
            let o = self.exit_occurrence(k);
            if map.exit_occurrence(k) != o {
                map = map.with_exit_occurrence(k, o);
            }
        }
        Ok(map)
    }
}

/// `unknowns`: at least one, no name twice or shadowing a parameter, valid ranges, mirrors
/// and periods, and a grid that can be built from them.
fn unknowns(s: &Search<'_>, model: &Model) -> Result<Vec<String>, SearchError> {
    let spec = s.spec;
    let unknown_names: Vec<String> = spec.unknowns.iter().map(|u| u.name.clone()).collect();
    if unknown_names.is_empty() {
        return Err(s.invalid("unknowns", "a search needs at least one unknown"));
    }
    for (i, u) in unknown_names.iter().enumerate() {
        if unknown_names[..i].contains(u) || model.parameters().get(u).is_some() {
            return Err(s.invalid(
                "unknowns",
                format!("unknown `{u}` is defined twice or shadows a parameter"),
            ));
        }
    }
    let place = |k: &str| s.place(k);
    validate_unknowns(spec, &place)?;
    spec.grid_axes(&place, None, false)?;
    Ok(unknown_names)
}

/// Each unknown's `range` (finite, lo < hi), `mirror` (±1) and `period` (positive).
fn validate_unknowns(spec: &SearchSpec, place: &dyn Fn(&str) -> String) -> Result<(), SearchError> {
    for (i, u) in spec.unknowns.iter().enumerate() {
        let bad = |key: &str, reason: String| SearchError::Invalid {
            place: place(&format!("unknowns[{i}].{key}")),
            reason: format!("unknown `{}`: {reason}", u.name),
        };
        if let Some(r) = u.range {
            finite_range(r, place(&format!("unknowns[{i}].range")))?;
        }
        if let Some(m) = u.mirror.filter(|&m| m != 1.0 && m != -1.0) {
            return Err(bad("mirror", format!("must be 1 or -1, is {m}")));
        }
        if let Some(p) = u.period.filter(|&p| !(p > 0.0 && p.is_finite())) {
            return Err(bad("period", format!("must be positive, is {p}")));
        }
    }
    Ok(())
}

/// `conditions`: at least one, and no more than the `n` unknowns.
fn counting(s: &Search<'_>, n: usize) -> Result<(), SearchError> {
    let m = s.spec.conditions.len();
    if m == 0 {
        return Err(s.invalid("conditions", "a search needs at least one condition"));
    }
    if m > n {
        return Err(SearchError::OverDetermined {
            search: s.name.to_string(),
            unknowns: n,
            conditions: m,
        });
    }
    Ok(())
}

/// `phases` (one plain phase when there are none): the tree as held in each, the event
/// that ends it, and how the state carries over from the previous one.
fn compile_phases(
    s: &Search<'_>,
    model: &Model,
    unknown_names: &[String],
) -> Result<(Vec<Phase>, Vec<Model>), SearchError> {
    let spec = s.spec;
    let phase_specs = if spec.phases.is_empty() {
        vec![PhaseSpec::default()]
    } else {
        spec.phases.clone()
    };
    let mut phase_models: Vec<Model> = Vec::new();
    let mut phases: Vec<Phase> = Vec::new();
    for (k, ps) in phase_specs.iter().enumerate() {
        let pplace = s.place(&format!("phases[{k}]"));
        let pm = phase_model(model, ps, &pplace)?;
        let last = k + 1 == phase_specs.len();
        let ev = exit_event(s, ps, last, &pplace)?;
        let what = if last {
            s.place("section.event")
        } else {
            format!("{pplace}.until.event")
        };
        let names_place = if spec.phases.is_empty() {
            format!("search.{}", s.name)
        } else {
            pplace.clone()
        };
        check_names(&pm, unknown_names, &names_place)?;
        let exit = Compiled::new(&pm, unknown_names, &ev.event, Scope::State, &what)?;
        let exit_when = ev
            .when
            .as_ref()
            .map(|w| {
                let key = what.strip_suffix(".event").unwrap_or(&what);
                Compiled::new(&pm, unknown_names, w, Scope::State, &format!("{key}.when"))
            })
            .transpose()?;
        let direction: Direction = ev.direction.into();
        let transfer = match phase_models.last() {
            Some(prev) => transfer(prev, &pm, ps, &pplace)?,
            None => Vec::new(),
        };
        let qeom = Arc::new(Eom::new(&pm));
        let lock = locked(&pm, ps, &pplace)?;
        phases.push(Phase {
            eom: if lock.is_empty() {
                qeom.clone()
            } else {
                Arc::new(qeom.with_locked(&lock))
            },
            qeom,
            exit,
            exit_spec: EventSpec {
                direction,
                occurrence: ev.occurrence,
            },
            exit_when,
            transfer,
        });
        phase_models.push(pm);
    }
    Ok((phases, phase_models))
}

/// A phase's `root` and `drop`: the model re-rooted for it (the model itself without them).
fn phase_model(model: &Model, ps: &PhaseSpec, pplace: &str) -> Result<Model, SearchError> {
    let Some(r) = &ps.root else {
        if ps.drop.is_empty() {
            return Ok(model.clone());
        }
        return Err(SearchError::Invalid {
            place: pplace.to_string(),
            reason: "`drop` needs a `root` for the phase".into(),
        });
    };
    if let Some(at) = r.at.filter(|a| !a.iter().all(|v| v.is_finite())) {
        return Err(SearchError::Invalid {
            place: format!("{pplace}.root.at"),
            reason: format!("must be finite, is [{}, {}]", at[0], at[1]),
        });
    }
    let root = match r.kind {
        PhaseRootKind::Pinned => Root::Pinned {
            at: r.at.unwrap_or([0.0, 0.0]),
        },
        PhaseRootKind::Floating => Root::Floating,
    };
    model
        .rerooted(&r.body, &r.point, root, &ps.drop)
        .map_err(|e| phase_error(pplace, e))
}

/// A model error of re-rooting for phase `pplace` (`search.k1.phases[1]`), keyed by the
/// phase's own key (`….root.body`, `….drop`): the model's line numbers do not apply.
fn phase_error(pplace: &str, e: gaitfind_dynamics::ModelError) -> SearchError {
    use gaitfind_dynamics::ModelError as E;
    let key = |path: &str| format!("{pplace}{}", path.strip_prefix("phase").unwrap_or(path));
    match e {
        E::UnknownBody {
            name, toml_path, ..
        } => SearchError::Invalid {
            place: key(&toml_path),
            reason: format!("unknown body `{name}`"),
        },
        E::UnknownPoint {
            body,
            point,
            known,
            toml_path,
            ..
        } => SearchError::Invalid {
            place: key(&toml_path),
            reason: format!("body `{body}` has no point `{point}` (it has: {known})"),
        },
        E::Invalid {
            toml_path, reason, ..
        } => SearchError::Invalid {
            place: key(&toml_path),
            reason,
        },
        e => SearchError::Invalid {
            place: pplace.to_string(),
            reason: e.to_string(),
        },
    }
}

/// The event that ends a phase: its `until`, or `[section]` for the last phase; crossings
/// are counted from 1.
fn exit_event<'s>(
    s: &Search<'s>,
    ps: &'s PhaseSpec,
    last: bool,
    pplace: &str,
) -> Result<&'s SectionSpec, SearchError> {
    let bad = |reason: &str| SearchError::Invalid {
        place: pplace.to_string(),
        reason: reason.into(),
    };
    let ev = match (&ps.until, last) {
        (None, true) => &s.spec.section,
        (Some(u), false) => u,
        (Some(_), true) => return Err(bad("the last phase ends at [section]; remove its `until`")),
        (None, false) => {
            return Err(bad(
                "every phase but the last needs `until` (the event that ends it)",
            ))
        }
    };
    if ev.occurrence == 0 {
        return Err(SearchError::Invalid {
            place: if last {
                s.place("section.occurrence")
            } else {
                format!("{pplace}.until.occurrence")
            },
            reason: "must be at least 1".into(),
        });
    }
    Ok(ev)
}

/// How phase `pm`'s coordinates come from the previous phase's `prev`: every body by name,
/// and a floating root's position from the previous phase's kinematics of the root point.
fn transfer(
    prev: &Model,
    pm: &Model,
    ps: &PhaseSpec,
    pplace: &str,
) -> Result<Vec<Transfer>, SearchError> {
    let mut transfer = Vec::new();
    if pm.base_dofs() == 2 {
        let r = ps
            .root
            .as_ref()
            .expect("invariant: a floating phase has a root");
        let (body, local) =
            prev.find_point(&r.body, &r.point)
                .ok_or_else(|| SearchError::Invalid {
                    place: pplace.to_string(),
                    reason: format!(
                        "the root point {}.{} does not exist in the previous phase",
                        r.body, r.point
                    ),
                })?;
        transfer.push(Transfer::Base {
            body,
            local,
            axis: 0,
        });
        transfer.push(Transfer::Base {
            body,
            local,
            axis: 1,
        });
    }
    for b in pm.bodies() {
        let i = prev
            .body_index(&b.name)
            .ok_or_else(|| SearchError::Invalid {
                place: pplace.to_string(),
                reason: format!("body `{}` is not in the previous phase", b.name),
            })?;
        transfer.push(Transfer::Coord(prev.angle_coord(i)));
    }
    Ok(transfer)
}

/// A phase's `lock`: the indices of the bodies it holds still.
fn locked(pm: &Model, ps: &PhaseSpec, pplace: &str) -> Result<Vec<usize>, SearchError> {
    ps.lock
        .iter()
        .map(|b| {
            pm.body_index(b).ok_or_else(|| SearchError::Invalid {
                place: format!("{pplace}.lock"),
                reason: format!("`{b}` is not a body of this phase"),
            })
        })
        .collect()
}

/// `start.angles` and `start.rates`: one expression of the unknowns per coordinate of the
/// first phase (`0` where not given; `x`, `y` for a floating root).
fn start_state(
    s: &Search<'_>,
    model: &Model,
    unknown_names: &[String],
) -> Result<(Vec<Compiled>, Vec<Compiled>), SearchError> {
    let coords = model.coord_names();
    let base = model.base_dofs();
    let coord_of = |key: &str| -> Option<usize> {
        if base == 2 && (key == "x" || key == "y") {
            return Some(if key == "x" { 0 } else { 1 });
        }
        model.body_index(key).map(|b| model.angle_coord(b))
    };
    let mut angles = vec!["0".to_string(); coords.len()];
    let mut rates = vec!["0".to_string(); coords.len()];
    for (table, out, what) in [
        (&s.spec.start.angles, &mut angles, "angles"),
        (&s.spec.start.rates, &mut rates, "rates"),
    ] {
        for (k, v) in table {
            let i = coord_of(k).ok_or_else(|| {
                s.invalid(
                    &format!("start.{what}.{k}"),
                    format!(
                        "`{k}` is not a body of the model (bodies: {})",
                        coords.join(", ")
                    ),
                )
            })?;
            out[i] = v.clone();
        }
    }
    let compile_all = |texts: &[String], what: &str| -> Result<Vec<Compiled>, SearchError> {
        texts
            .iter()
            .enumerate()
            .map(|(i, t)| {
                Compiled::new(
                    model,
                    unknown_names,
                    t,
                    Scope::Start,
                    &s.place(&format!(
                        "{what}.{}",
                        coords.get(i).map_or("?", |s| s.as_str())
                    )),
                )
            })
            .collect()
    };
    Ok((
        compile_all(&angles, "start.angles")?,
        compile_all(&rates, "start.rates")?,
    ))
}

/// A list of state expressions, compiled against `m`, named `key[i]` in errors.
fn state_list(
    s: &Search<'_>,
    m: &Model,
    unknown_names: &[String],
    texts: &[String],
    key: &str,
) -> Result<Vec<Compiled>, SearchError> {
    texts
        .iter()
        .enumerate()
        .map(|(i, t)| {
            Compiled::new(
                m,
                unknown_names,
                t,
                Scope::State,
                &s.place(&format!("{key}[{i}]")),
            )
        })
        .collect()
}

/// `touchdown`: a `body.point` of the last phase's model.
fn touchdown(s: &Search<'_>, last_model: &Model) -> Result<Option<(usize, Vec2)>, SearchError> {
    let Some(tp) = &s.spec.touchdown else {
        return Ok(None);
    };
    let (b, p) = tp
        .split_once('.')
        .ok_or_else(|| s.invalid("touchdown", format!("`{tp}`: expected body.point")))?;
    last_model.find_point(b, p).map(Some).ok_or_else(|| {
        s.invalid(
            "touchdown",
            format!("`{tp}` is not a point of the last phase's model"),
        )
    })
}

/// `energy_ref`: a positive energy (an expression of the parameters).
fn energy_ref(
    s: &Search<'_>,
    model: &Model,
    unknown_names: &[String],
) -> Result<Option<f64>, SearchError> {
    let Some(t) = &s.spec.energy_ref else {
        return Ok(None);
    };
    let n = unknown_names.len();
    let c = Compiled::new(
        model,
        unknown_names,
        t,
        Scope::Start,
        &s.place("energy_ref"),
    )?;
    let mut b = vec![0.0; c.vars().len()];
    let mut g = vec![0.0; n];
    let v = c.eval_start(&vec![0.0; n], &mut b, &mut g);
    if !(v > 0.0 && v.is_finite()) {
        return Err(s.invalid("energy_ref", format!("must be a positive energy, is {v}")));
    }
    Ok(Some(v))
}

/// `grid.kind` (a phase–energy grid needs two unknowns and `energy_ref`) and `tolerance`
/// (default 1e-10): the tolerance.
fn grid_and_tolerance(
    s: &Search<'_>,
    n: usize,
    energy_ref: Option<f64>,
) -> Result<f64, SearchError> {
    if s.spec.grid.kind == GridKind::PhaseEnergy && (n != 2 || energy_ref.is_none()) {
        return Err(s.invalid(
            "grid.kind",
            "the phase_energy grid needs exactly two unknowns (rates) and energy_ref",
        ));
    }
    let tol = s.spec.tolerance.unwrap_or(1e-10);
    match tolerance_problem(tol) {
        Some(reason) => Err(s.invalid("tolerance", reason)),
        None => Ok(tol),
    }
}

#[cfg(test)]
mod tests {
    use gaitfind_dynamics::ode::Method;

    use super::super::problem::{HalfMap, PointFailure};
    use super::*;

    fn two_link() -> (String, SearchSpec) {
        let src = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../models/two_link.toml"
        ))
        .expect("models/two_link.toml");
        let table: toml::Table = toml::from_str(&src).expect("valid TOML");
        let spec = table["search"]["k1"].clone().try_into().expect("search.k1");
        (src, spec)
    }

    fn residual(map: &ModelHalfMap, x: &[f64]) -> Vec<f64> {
        let mut r = vec![0.0; map.n_conditions()];
        map.eval(x, &mut r, &mut map.workspace())
            .expect("evaluates");
        r
    }

    #[test]
    fn at_parameter_is_the_map_of_the_model_read_with_that_value() {
        let (src, spec) = two_link();
        let map = ModelHalfMap::new(&Model::from_toml_str(&src).unwrap(), "k1", &spec).unwrap();
        let set = [("l_fore".to_string(), 0.3)];
        let direct =
            ModelHalfMap::new(&Model::from_toml_str_with(&src, &set).unwrap(), "k1", &spec)
                .unwrap();
        let rebuilt = map.at_parameter("l_fore", 0.3).unwrap();
        let x = [1.55, 11.7];
        let (a, b) = (residual(&direct, &x), residual(&rebuilt, &x));
        assert_eq!(
            a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        assert_ne!(a, residual(&map, &x), "the parameter changes the map");
    }

    #[test]
    fn at_parameter_keeps_the_tolerance_method_and_crossings() {
        let (src, spec) = two_link();
        let map = ModelHalfMap::new(&Model::from_toml_str(&src).unwrap(), "k1", &spec)
            .unwrap()
            .with_tolerance(1e-12)
            .with_method(Method::Radau5)
            .with_exit_occurrence(0, 3);
        let at = map.at_parameter("l_fore", 0.3).unwrap();
        assert_eq!(
            (at.tolerance(), at.method(), at.exit_occurrence(0)),
            (1e-12, Method::Radau5, 3)
        );
    }

    #[test]
    fn eval_until_gives_up_only_a_section_after_its_limit_and_is_eval_otherwise() {
        // One phase (two-link) and several (three-link ricochet: flight phases).
        for (file, name, x) in [
            ("two_link", "k1", &[1.55, 11.7][..]),
            ("three_link", "ricochet", &[9.99, 3.50, -6.92]),
        ] {
            let path = format!("{}/../../models/{file}.toml", env!("CARGO_MANIFEST_DIR"));
            let src = std::fs::read_to_string(path).unwrap();
            let table: toml::Table = toml::from_str(&src).unwrap();
            let spec: SearchSpec = table["search"][name].clone().try_into().unwrap();
            let map = ModelHalfMap::new(&Model::from_toml_str(&src).unwrap(), name, &spec).unwrap();
            let mut ws = map.workspace();
            let bits = |r: &[f64]| r.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            let mut r = vec![0.0; map.n_conditions()];
            let t = map.eval(x, &mut r, &mut ws).unwrap().t;
            let mut r2 = vec![0.0; map.n_conditions()];
            for limit in [t * (1.0 + 1e-9), 2.0 * t, f64::INFINITY] {
                let c = map.eval_until(x, &mut r2, &mut ws, limit).unwrap();
                assert_eq!(
                    (c.t.to_bits(), bits(&r2)),
                    (t.to_bits(), bits(&r)),
                    "{file}"
                );
            }
            // Below t: given up, or (the section in the step that crosses the limit) eval.
            let mut given_up = Vec::new();
            for limit in [0.1 * t, 0.5 * t, 0.9 * t] {
                match map.eval_until(x, &mut r2, &mut ws, limit) {
                    Err(e) => assert_eq!(e, PointFailure::TooLate { t_limit: limit }),
                    Ok(c) => assert_eq!((c.t.to_bits(), bits(&r2)), (t.to_bits(), bits(&r))),
                }
                given_up.push(map.eval_until(x, &mut r2, &mut ws, limit).is_err());
            }
            assert_eq!(given_up[..2], [true, true], "{file}: {given_up:?}");
            // The workspace is left fit for the next evaluation.
            map.eval(x, &mut r2, &mut ws).unwrap();
            assert_eq!(bits(&r2), bits(&r), "{file}");
        }
    }

    #[test]
    fn a_map_without_a_method_takes_the_cheaper_one_at_its_tolerance() {
        let (src, mut spec) = two_link();
        let model = Model::from_toml_str(&src).unwrap();
        assert_eq!(spec.method, None, "search.k1 names no method");
        let map = ModelHalfMap::new(&model, "k1", &spec).unwrap();
        assert_eq!(map.method(), Method::Dop853, "tolerance 1e-10");
        assert_eq!(map.with_tolerance(1e-6).method(), Method::Dopri5);
        assert_eq!(map.with_tolerance(1e-7).method(), Method::Dop853);
        // A method asked for stays at every tolerance, also in the file.
        let dopri = map.with_method(Method::Dopri5);
        assert_eq!(dopri.with_tolerance(1e-12).method(), Method::Dopri5);
        spec.method = Some(Method::Dopri5);
        let given = ModelHalfMap::new(&model, "k1", &spec).unwrap();
        assert_eq!(given.method(), Method::Dopri5);
        assert_eq!(
            given.at_parameter("l_fore", 0.3).unwrap().method(),
            Method::Dopri5
        );
    }

    /// Section times of `spec` at `x` with the section's `occurrence` and arming rule.
    fn section_time(src: &str, spec: &SearchSpec, occurrence: usize, when: Option<&str>) -> f64 {
        let mut spec = spec.clone();
        spec.section.occurrence = occurrence;
        spec.section.when = when.map(String::from);
        // A long enough t_max for three swings.
        spec.section.t_max = 20.0;
        let map = ModelHalfMap::new(&Model::from_toml_str(src).unwrap(), "k1", &spec).unwrap();
        let mut r = vec![0.0; map.n_conditions()];
        map.eval(&[1.0, -2.0], &mut r, &mut map.workspace())
            .expect("evaluates")
            .t
    }

    #[test]
    fn when_skips_the_crossings_where_it_is_not_positive() {
        let (src, spec) = two_link();
        let (t1, t2, t3) = (
            section_time(&src, &spec, 1, None),
            section_time(&src, &spec, 2, None),
            section_time(&src, &spec, 3, None),
        );
        assert!(t1 < t2 && t2 < t3, "{t1} {t2} {t3}");
        // Armed only after the first crossing: the second crossing is the first counted.
        let mid = 0.5 * (t1 + t2);
        let armed = section_time(&src, &spec, 1, Some(&format!("t - {mid}")));
        // (An armed event is located on sampled values, a plain level on its polynomial:
        // the two agree to the event-time tolerance, 1e-13 s, not bit for bit.)
        assert!((armed - t2).abs() < 1e-11, "{armed} vs {t2}");
        // Occurrences count armed crossings only.
        let second = section_time(&src, &spec, 2, Some(&format!("t - {mid}")));
        assert!((second - t3).abs() < 1e-11, "{second} vs {t3}");
        // A rule that is never positive leaves no crossing.
        let mut never = spec.clone();
        never.section.when = Some("-1 - t".into());
        let map = ModelHalfMap::new(&Model::from_toml_str(&src).unwrap(), "k1", &never).unwrap();
        let mut r = vec![0.0; 2];
        assert!(matches!(
            map.eval(&[1.0, -2.0], &mut r, &mut map.workspace()),
            Err(PointFailure::EventNotFound { .. })
        ));
    }

    #[test]
    fn a_when_that_does_not_compile_names_its_key() {
        let (src, mut spec) = two_link();
        spec.section.when = Some("th_nobody".into());
        let e = ModelHalfMap::new(&Model::from_toml_str(&src).unwrap(), "k1", &spec).unwrap_err();
        assert!(e.to_string().contains("search.k1.section.when"), "{e}");
    }

    #[test]
    fn at_parameter_names_the_parameter_the_model_refuses() {
        let (src, spec) = two_link();
        let map = ModelHalfMap::new(&Model::from_toml_str(&src).unwrap(), "k1", &spec).unwrap();
        for (name, value) in [("rho", -1000.0), ("no_such_parameter", 2.0)] {
            let e = map.at_parameter(name, value).unwrap_err();
            assert!(
                matches!(&e, SearchError::Parameter { parameter, value: v, .. }
                    if parameter == name && *v == value),
                "{e:?}"
            );
            assert!(
                e.to_string().starts_with(&format!("{name} = {value}: ")),
                "{e}"
            );
        }
    }
}
