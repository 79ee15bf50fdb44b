//! The checks of a model that need its equations of motion: a mass matrix that is
//! positive definite at rest. Loading ([`Model::from_toml_str`]) and re-rooting
//! ([`Model::rerooted`]) run them on every model they return.

use super::{Force, Model};
use crate::eom::Eom;
use crate::ModelError;

/// Checks that the mass matrix at `q = 0` is positive definite, naming the bodies whose
/// coordinates carry no inertia otherwise.
pub(super) fn check_mass_matrix_at_rest(model: &Model) -> Result<(), ModelError> {
    let eom = Eom::new(model);
    let n = eom.n_coords();
    let mut m = vec![0.0; n * n];
    eom.mass_matrix_to(&vec![0.0; n], &mut m, &mut eom.workspace());
    let mut bad = Vec::new();
    // Factor with pivot deflation so every deficient coordinate is reported, not only the
    // first.
    for j in 0..n {
        let mut d = m[j * n + j];
        for k in 0..j {
            if m[k * n + k] != 0.0 {
                d -= m[j * n + k] * m[j * n + k] * m[k * n + k];
            }
        }
        let scale = m[j * n + j].abs().max(f64::MIN_POSITIVE);
        if !(d > 1e-13 * scale) {
            bad.push(j);
            m[j * n + j] = 0.0;
            for i in j + 1..n {
                m[i * n + j] = 0.0;
            }
            continue;
        }
        m[j * n + j] = d;
        for i in j + 1..n {
            let mut s = m[i * n + j];
            for k in 0..j {
                if m[k * n + k] != 0.0 {
                    s -= m[i * n + k] * m[j * n + k] * m[k * n + k];
                }
            }
            m[i * n + j] = s / d;
        }
    }
    if bad.is_empty() {
        return Ok(());
    }
    let names = model.coord_names();
    let body = |i: usize| model.bodies()[i].name.clone();
    let negative_couplings = model
        .forces()
        .iter()
        .filter_map(|f| match *f {
            Force::InertialCoupling { a, b, inertia } if inertia < 0.0 => {
                Some(format!("{}–{} (I_c = {inertia})", body(a), body(b)))
            }
            _ => None,
        })
        .collect();
    Err(ModelError::SingularMassMatrix {
        bodies: bad.into_iter().map(|j| names[j].clone()).collect(),
        negative_couplings,
    })
}
