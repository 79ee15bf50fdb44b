//! [`HalfMap::eval_jacobian`] with the variational equations' columns evaluated in groups
//! of tangents ([`VariationalSystem::new`], what the half-maps use) against one
//! single-tangent dual number per column ([`VariationalSystem::new_single_tangent`]): the
//! residuals and every Jacobian entry equal bit for bit, on the models of `models/`.

use gaitfind_dynamics::ode::{OdeSystem, Solver, Tolerances};
use gaitfind_dynamics::{Model, VariationalSystem};

use super::{HalfMap, HalfMapWorkspace, ModelHalfMap};
use crate::{GridKind, SearchSpec};

/// The search `name` of `models/FILE` at tolerance 1e-10, evaluated at the unknowns.
fn map(file: &str, name: &str) -> ModelHalfMap {
    let src = std::fs::read_to_string(format!(
        "{}/../../models/{file}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("model file");
    let model = Model::from_toml_str(&src).expect("valid model");
    let table: toml::Table = toml::from_str(&src).expect("model file is TOML");
    let mut spec: SearchSpec = table["search"][name]
        .clone()
        .try_into()
        .expect("valid search spec");
    spec.grid.kind = GridKind::Unknowns;
    spec.tolerance = Some(1e-10);
    ModelHalfMap::new(&model, name, &spec).expect("valid search")
}

/// A workspace whose Jacobians use single-tangent variational systems.
fn single_tangent_workspace(map: &ModelHalfMap) -> HalfMapWorkspace {
    let mut ws = map.workspace();
    let nu = map.n_unknowns();
    for (k, phase) in map.phases.iter().enumerate() {
        let vs = VariationalSystem::new_single_tangent(phase.eom.clone(), nu);
        let tol = Tolerances::scalar(map.tol, map.tol);
        let sv = Solver::new(map.method(), vs.dim(), tol).expect("valid solver");
        ws.phases[k].vsolver = Some((sv, vs));
    }
    ws
}

/// Points spread over the unknowns' ranges (a fixed low-discrepancy sequence).
fn points(map: &ModelHalfMap, count: usize) -> Vec<Vec<f64>> {
    let ranges: Vec<[f64; 2]> = map
        .spec
        .unknowns
        .iter()
        .map(|u| {
            u.range
                .expect("every unknown of these searches has a range")
        })
        .collect();
    (1..=count)
        .map(|i| {
            ranges
                .iter()
                .enumerate()
                .map(|(j, [lo, hi])| {
                    let f = (i as f64 * (0.618_033_988_75 + 0.1 * j as f64)).fract();
                    lo + (hi - lo) * f
                })
                .collect()
        })
        .collect()
}

#[test]
fn grouped_tangents_give_the_single_tangent_jacobian_bit_for_bit() {
    for (file, name, count) in [
        ("two_link.toml", "k1", 12),
        ("three_link.toml", "ricochet", 12),
        ("five_link.toml", "ricochet", 6),
        ("walker.toml", "step", 12),
        ("compass_gait.toml", "gait", 60),
    ] {
        let map = map(file, name);
        let (nu, nc) = (map.n_unknowns(), map.n_conditions());
        let mut grouped = map.workspace();
        let mut single = single_tangent_workspace(&map);
        let mut ok = 0;
        for x in points(&map, count) {
            let (mut ra, mut rb) = (vec![0.0; nc], vec![0.0; nc]);
            let (mut ja, mut jb) = (vec![0.0; nc * nu], vec![0.0; nc * nu]);
            let a = map.eval_jacobian(&x, &mut ra, &mut ja, &mut grouped);
            let b = map.eval_jacobian(&x, &mut rb, &mut jb, &mut single);
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "{file} at {x:?}");
            if a.is_err() {
                continue;
            }
            ok += 1;
            let bits = |v: &[f64]| v.iter().map(|e| e.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&ra), bits(&rb), "{file} residuals at {x:?}");
            assert_eq!(bits(&ja), bits(&jb), "{file} Jacobian at {x:?}");
            assert!(
                ja.iter().any(|v| *v != 0.0),
                "{file}: a zero Jacobian at {x:?}"
            );
        }
        assert!(ok >= 2, "{file}: only {ok} of {count} Jacobians succeeded");
    }
}
