//! The solutions table `gaitfind search` prints on stdout (`--format table`): one row per
//! solution, then indented lines for what a row cannot hold (trivial roots, watched
//! expressions, lift-offs, contact forces, touchdown).

use std::io::Write;

use gaitfind_search::REST_RATE;

use super::schema::SolutionOut;
use super::time;

/// Writes the table of `solutions` (of unknowns `names`).
///
/// # Errors
/// Writing `w`.
pub fn write_table(
    w: &mut impl Write,
    names: &[String],
    solutions: &[SolutionOut],
) -> std::io::Result<()> {
    let mut h: Vec<String> = vec!["#".into()];
    h.extend(names.iter().map(|s| format!("{s:>20}")));
    h.extend([
        "|r|".into(),
        "digits".into(),
        "tol".into(),
        "T/2 (s)".into(),
        "E/E_ref".into(),
        "spacing".into(),
        "travel".into(),
        "reversals".into(),
    ]);
    writeln!(w, "{}", h.join("  "))?;
    for (i, s) in solutions.iter().enumerate() {
        let mut row = vec![format!("{i}")];
        row.extend(s.x.iter().map(|v| format!("{v:>20.15}")));
        row.push(format!("{:.1e}", s.residual_norm));
        row.push(format!("{:.1}", s.digits));
        row.push(format!("{:.1e}", s.solve_tolerance));
        row.push(time(s.half_period, 6));
        row.push(s.energy_ratio.map_or("-".into(), |e| format!("{e:.4}")));
        row.push(s.spacing.map_or("-".into(), |d| format!("{d:.4}")));
        row.push(s.travel.clone().unwrap_or_else(|| "-".into()));
        row.push(format!("{:?}", s.reversals));
        writeln!(w, "{}", row.join("  "))?;
        details(w, s)?;
    }
    Ok(())
}

/// The lines under solution `s`'s row.
fn details(w: &mut impl Write, s: &SolutionOut) -> std::io::Result<()> {
    if s.trivial {
        writeln!(
            w,
            "      trivial: the model stays at rest (every rate below {REST_RATE:e}): a root of the half-map, not a gait"
        )?;
    }
    step_map_details(w, s)?;
    for (e, lo, hi) in &s.watch {
        writeln!(
            w,
            "      {e}: min {lo:.6e}, max {hi:.6e} over the first phase"
        )?;
    }
    for (e, v) in &s.at_start {
        writeln!(w, "      {e} at the start: {v:.6e}")?;
    }
    for l in &s.lift_offs {
        // At a lift-off by zero normal force the acceleration vanishes and the
        // jerk decides.
        let (value, unit) = if l.acceleration_away.abs() > 1e-9 {
            (l.acceleration_away, "acceleration (m/s^2)")
        } else {
            (l.jerk_away, "acceleration 0, jerk (m/s^3)")
        };
        let verdict = if value > 0.0 {
            "away from the support"
        } else {
            "INTO the support: the contact would have to pull"
        };
        writeln!(
            w,
            "      lift-off of {} at t = {} s (phase {}): {unit} {value:+.4e} {verdict}",
            l.point,
            time(l.t, 6),
            l.phase
        )?;
    }
    if let Some(c) = &s.contact {
        if let (Some(f), Some(t)) = (c.min_normal_force, c.min_normal_force_t) {
            let pull = if f < 0.0 {
                " (the foot must pull on the floor)"
            } else {
                ""
            };
            writeln!(
                w,
                "      stance normal force: min {f:.4e} N at t = {} s{pull}",
                time(t, 4)
            )?;
        }
        if let (Some(p), Some(h), Some(t)) = (&c.lowest_point, c.lowest_height, c.lowest_t) {
            let dip = if h < 0.0 { " (below the ground)" } else { "" };
            writeln!(
                w,
                "      lowest point: {p} at {h:.4e} m, t = {} s{dip}",
                time(t, 4)
            )?;
        }
    }
    if let Some(t) = &s.touchdown {
        writeln!(
            w,
            "      touchdown at t = {} s: height {:.2e} m, velocity ({:.2e}, {:.2e}) m/s, vertical acceleration {:.3e} m/s^2, vertical jerk {:.3e} m/s^3",
            time(t.t, 6), t.height, t.velocity[0], t.velocity[1], t.acceleration[1], t.jerk[1]
        )?;
    }
    Ok(())
}

/// A step map's lines: the verdict of the impact check, the step, and the multipliers.
fn step_map_details(w: &mut impl Write, s: &SolutionOut) -> std::io::Result<()> {
    if let Some(st) = &s.step_map {
        if let Some(why) = &st.refused {
            writeln!(w, "      REFUSED, not a gait: {why}")?;
        }
        writeln!(
            w,
            "      step: time {:.9} s, energy lost {:.6e} J; impact at {}: impulse [{:.6e}, {:.6e}] N s, old contact leaves at [{:.6e}, {:.6e}] m/s",
            st.step_time,
            st.energy_loss,
            st.contact,
            st.impulse[0],
            st.impulse[1],
            st.release_velocity[0],
            st.release_velocity[1]
        )?;
    }
    if let Some(e) = &s.multipliers_error {
        writeln!(w, "      multipliers: not computed ({e})")?;
    }
    if let (Some(m), Some(r), Some(v)) = (s.max_multiplier, &s.stability, &s.multipliers) {
        let list: Vec<String> = v
            .iter()
            .map(|z| {
                if z[1] == 0.0 {
                    format!("{:.9}", z[0])
                } else {
                    format!("{:.9}{:+.9}i", z[0], z[1])
                }
            })
            .collect();
        writeln!(
            w,
            "      multipliers: largest |λ| {m:.9}, {r}: {}",
            list.join(", ")
        )?;
        // A half-map's multipliers belong to the full cycle of its steps table: say which.
        if let (None, Some(rule)) = (&s.step_map, &s.rule) {
            writeln!(w, "      multipliers of the {rule}")?;
        }
    }
    Ok(())
}
