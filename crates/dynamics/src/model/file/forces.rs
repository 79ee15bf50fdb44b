//! The force elements of a model file: `[[spring]]`, `[[damper]]` and `[[coupling]]`.

use toml::Spanned;

use super::ctx::Ctx;
use super::spec::FileSpec;
use crate::model::{Body, Force};
use crate::ModelError;

/// The springs, then the dampers, then the inertial couplings, each in file order.
pub(super) fn read(ctx: &Ctx, spec: &FileSpec, bodies: &[Body]) -> Result<Vec<Force>, ModelError> {
    let pair = |bs: &Spanned<Vec<String>>, path: &str, allow_world: bool| {
        body_pair(ctx, bodies, bs, path, allow_world)
    };
    let mut forces = Vec::new();
    for (i, s) in spec.springs.iter().enumerate() {
        let path = format!("spring[{i}]");
        let (a, b) = pair(&s.bodies, &format!("{path}.bodies"), true)?;
        let stiffness = ctx.num(&s.stiffness, &format!("{path}.stiffness"))?;
        let rest = match &s.rest {
            Some(r) => ctx.num(r, &format!("{path}.rest"))?,
            None => 0.0,
        };
        forces.push(Force::Spring {
            a,
            b,
            stiffness,
            rest,
        });
    }
    for (i, d) in spec.dampers.iter().enumerate() {
        let path = format!("damper[{i}]");
        let (a, b) = pair(&d.bodies, &format!("{path}.bodies"), true)?;
        let coefficient = ctx.num(&d.coefficient, &format!("{path}.coefficient"))?;
        forces.push(Force::Damper { a, b, coefficient });
    }
    for (i, c) in spec.couplings.iter().enumerate() {
        let path = format!("coupling[{i}]");
        let (a, b) = pair(&c.bodies, &format!("{path}.bodies"), false)?;
        let inertia = ctx.num(&c.inertia, &format!("{path}.inertia"))?;
        forces.push(Force::InertialCoupling {
            a,
            b: b.expect("invariant: two bodies"),
            inertia,
        });
    }
    Ok(forces)
}

/// The bodies a force element acts between (at TOML path `path`): two different bodies, or
/// one (relative to the world) when `allow_world`.
fn body_pair(
    ctx: &Ctx,
    bodies: &[Body],
    bs: &Spanned<Vec<String>>,
    path: &str,
    allow_world: bool,
) -> Result<(usize, Option<usize>), ModelError> {
    let line = ctx.lines.of(bs.span().start);
    let names = bs.get_ref();
    let look = |n: &String| {
        bodies
            .iter()
            .position(|b| &b.name == n)
            .ok_or_else(|| ModelError::UnknownBody {
                name: n.clone(),
                toml_path: path.to_string(),
                line,
            })
    };
    match names.as_slice() {
        [a] if allow_world => Ok((look(a)?, None)),
        [a, b] if a != b => Ok((look(a)?, Some(look(b)?))),
        _ => Err(ModelError::Invalid {
            toml_path: path.to_string(),
            reason: if allow_world {
                "give one body (relative to the world) or two different bodies".into()
            } else {
                "give two different bodies".into()
            },
            line,
        }),
    }
}
