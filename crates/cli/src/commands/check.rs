//! `gaitfind check`: validate a model file and show what it describes.

use std::io::Write;

use anyhow::Result;
use gaitfind_dynamics::model::Force;
use gaitfind_dynamics::{Eom, Model, Root};

use crate::args::CheckOpts;
use crate::config;
use crate::error::SUCCESS;
use crate::output::family;

pub fn run(o: &CheckOpts) -> Result<u8> {
    let l = config::load(&o.model, &o.set)?;
    let m = &l.model;
    let mut out = crate::io::stdout();
    writeln!(
        out,
        "model `{}`: {} bodies, {} coordinates",
        m.name(),
        m.bodies().len(),
        m.n_coords()
    )?;
    match m.root() {
        Root::Pinned { at } => writeln!(
            out,
            "root: `{}` pinned at ({}, {})",
            m.bodies()[m.root_body()].name,
            at[0],
            at[1]
        )?,
        Root::Floating => writeln!(out, "root: `{}` floating", m.bodies()[m.root_body()].name)?,
    }
    if m.slope() != 0.0 {
        let [gx, gy] = m.gravity_vector();
        writeln!(
            out,
            "slope: γ = {} rad ({:.4}°), downhill toward +x; gravity in the ground's frame ({gx:.6}, {gy:.6}) m/s²",
            m.slope(),
            m.slope().to_degrees()
        )?;
    }
    writeln!(out, "\nbodies (frame: [along axis, perpendicular], m):")?;
    for b in m.bodies() {
        let parent = b
            .parent
            .map_or("-".to_string(), |p| m.bodies()[p].name.clone());
        writeln!(
            out,
            "  {:<14} parent {:<14} mass {:<12.6} I_cm {:<12.6e} com [{:.6}, {:.6}]",
            b.name, parent, b.mass, b.inertia, b.com[0], b.com[1]
        )?;
        for (pn, p) in b.points.iter().filter(|(n, _)| n != "origin" && n != "com") {
            writeln!(
                out,
                "  {:<14}   point {:<10} [{:.6}, {:.6}]",
                "", pn, p[0], p[1]
            )?;
        }
    }
    writeln!(out, "\ncoordinates: {}", m.coord_names().join(", "))?;
    let eom = Eom::new(m);
    let n = m.n_coords();
    let mut mm = vec![0.0; n * n];
    eom.mass_matrix_to(&vec![0.0; n], &mut mm, &mut eom.workspace());
    writeln!(out, "\nmass matrix at q = 0:")?;
    for i in 0..n {
        let row: Vec<String> = (0..n).map(|j| format!("{:>14.8}", mm[i * n + j])).collect();
        writeln!(out, "  {}", row.join(" "))?;
    }
    writeln!(out, "\nparameters:")?;
    for (k, v) in m.parameters().iter() {
        writeln!(out, "  {k} = {v}")?;
    }
    negative_coefficients(m);
    if !l.searches.is_empty() {
        writeln!(out, "\nsearches:")?;
        for (name, _) in &l.searches {
            let map = l.half_map(&o.model, Some(name))?;
            let (nu, nc, fam) = map.counting();
            let from: Vec<String> = l
                .starts_from_sources(&o.model, &map)?
                .into_iter()
                .map(|s| s.name)
                .collect();
            writeln!(
                out,
                "  {name}: {nu} {} ({}), {nc} {} -> {}{}",
                plural(nu, "unknown"),
                map.unknown_names().join(", "),
                plural(nc, "condition"),
                family(fam),
                if from.is_empty() {
                    String::new()
                } else {
                    format!("; Newton starts also from {}", from.join(", "))
                }
            )?;
        }
    }
    Ok(SUCCESS)
}

/// `word`, with an `s` unless `n` is 1.
fn plural(n: usize, word: &str) -> String {
    if n == 1 {
        word.to_owned()
    } else {
        format!("{word}s")
    }
}

/// Notes on stderr for force elements with a negative coefficient. They are allowed (a
/// homotopy may pass through them, as `one_to_two_link.toml`'s `eps_d > 1` does), but a
/// negative damper feeds energy in, a negative spring pushes away from its rest angle and
/// a negative rotor inertia can make the mass matrix singular: worth saying.
fn negative_coefficients(m: &Model) {
    let name = |i: usize| format!("`{}`", m.bodies()[i].name);
    let pair = |a: usize, b: Option<usize>| match b {
        Some(b) => format!("{}-{}", name(a), name(b)),
        None => format!("{}-world", name(a)),
    };
    for f in m.forces() {
        match *f {
            Force::Spring { a, b, stiffness, .. } if stiffness < 0.0 => crate::io::note!(
                "note: spring {}: stiffness {stiffness} N m/rad is negative: it pushes away from its rest angle",
                pair(a, b)
            ),
            Force::Damper { a, b, coefficient } if coefficient < 0.0 => crate::io::note!(
                "note: damper {}: coefficient {coefficient} N m s/rad is negative: it feeds energy in",
                pair(a, b)
            ),
            Force::InertialCoupling { a, b, inertia } if inertia < 0.0 => crate::io::note!(
                "note: coupling {}: rotor inertia {inertia} kg m^2 is negative (the mass matrix may become singular)",
                pair(a, Some(b))
            ),
            _ => {}
        }
    }
}
