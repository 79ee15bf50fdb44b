//! The text records of a scan's points and Newton solves on disk, exact to the bit: every
//! float is written as Rust prints it (the shortest text that reads back to the same
//! number), lists comma separated, `-` for an empty list.
//!
//! A point: `INDEX GRID X ok R T` or `INDEX GRID X err "MESSAGE"` (the failure's message
//! as a JSON string). A Newton solve from a sign-change cell:
//! `BASE START X RESIDUAL NORM ITERATIONS STATUS ["MESSAGE"]`.

use gaitfind_search::{NewtonReport, NewtonStatus, PointFailure, ScanPoint};

fn floats(out: &mut String, v: &[f64]) {
    use std::fmt::Write as _;
    if v.is_empty() {
        out.push('-');
    }
    for (i, x) in v.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let _ = write!(out, "{x:?}");
    }
}

fn parse_floats(t: &str) -> Result<Vec<f64>, String> {
    if t == "-" {
        return Ok(Vec::new());
    }
    t.split(',')
        .map(|v| {
            v.parse::<f64>()
                .map_err(|_| format!("`{v}` is not a number"))
        })
        .collect()
}

fn message(out: &mut String, m: &str) {
    out.push_str(&serde_json::to_string(m).expect("invariant: a string serialises"));
}

fn parse_message(t: &str) -> Result<String, String> {
    serde_json::from_str::<String>(t).map_err(|e| format!("bad message {t}: {e}"))
}

/// Appends the record of `p` (one line).
pub fn write_point(out: &mut String, p: &ScanPoint) {
    use std::fmt::Write as _;
    let _ = write!(out, "{} ", p.index);
    floats(out, &p.grid);
    out.push(' ');
    floats(out, &p.x);
    match &p.outcome {
        Ok((r, t)) => {
            out.push_str(" ok ");
            floats(out, r);
            let _ = write!(out, " {t:?}");
        }
        Err(e) => {
            out.push_str(" err ");
            message(out, &e.to_string());
        }
    }
    out.push('\n');
}

/// Reads a point record (without its newline); a failure comes back as
/// [`PointFailure::Recorded`] with its message.
pub fn parse_point(line: &str) -> Result<ScanPoint, String> {
    let mut f = line.splitn(5, ' ');
    let mut next = |what: &str| f.next().ok_or_else(|| format!("no {what}"));
    let index = next("index")?
        .parse::<usize>()
        .map_err(|_| "bad index".to_string())?;
    let grid = parse_floats(next("grid coordinates")?)?;
    let x = parse_floats(next("unknowns")?)?;
    let kind = next("outcome")?;
    let rest = next("values")?;
    let outcome = match kind {
        "ok" => {
            let (r, t) = rest.split_once(' ').ok_or("no section time")?;
            let t = t.parse::<f64>().map_err(|_| format!("bad time `{t}`"))?;
            Ok((parse_floats(r)?, t))
        }
        "err" => Err(PointFailure::Recorded(parse_message(rest)?)),
        k => return Err(format!("unknown outcome `{k}`")),
    };
    Ok(ScanPoint {
        index,
        grid,
        x,
        outcome,
    })
}

/// Appends the record of the Newton solve `nr` from `start`, the seed of the cell whose
/// first corner is `base` (one line).
pub fn write_solve(out: &mut String, base: usize, start: &[f64], nr: &NewtonReport) {
    use std::fmt::Write as _;
    let _ = write!(out, "{base} ");
    floats(out, start);
    out.push(' ');
    floats(out, &nr.x);
    out.push(' ');
    floats(out, &nr.residual);
    let _ = write!(out, " {:?} {} ", nr.residual_norm, nr.iterations);
    match &nr.status {
        NewtonStatus::Converged => out.push_str("converged"),
        NewtonStatus::MaxIterations => out.push_str("max_iterations"),
        NewtonStatus::Stalled => out.push_str("stalled"),
        NewtonStatus::AtFloor => out.push_str("at_floor"),
        NewtonStatus::Joined => out.push_str("joined"),
        NewtonStatus::SingularJacobian => out.push_str("singular_jacobian"),
        NewtonStatus::PointFailed(e) => {
            out.push_str("point_failed ");
            message(out, &e.to_string());
        }
        s => {
            out.push_str("other ");
            message(out, &format!("{s:?}"));
        }
    }
    out.push('\n');
}

/// A Newton solve read back: the cell's first corner, the start and the report.
pub type Solve = (usize, Vec<f64>, NewtonReport);

/// Reads a Newton solve record (without its newline). A status this build does not know
/// reads as [`NewtonStatus::Stalled`] (not converged, which is all the merge uses).
pub fn parse_solve(line: &str) -> Result<Solve, String> {
    let mut f = line.splitn(8, ' ');
    let mut next = |what: &str| f.next().ok_or_else(|| format!("no {what}"));
    let base = next("cell")?
        .parse::<usize>()
        .map_err(|_| "bad cell".to_string())?;
    let start = parse_floats(next("start")?)?;
    let x = parse_floats(next("unknowns")?)?;
    let residual = parse_floats(next("residuals")?)?;
    let norm = next("norm")?;
    let residual_norm = norm
        .parse::<f64>()
        .map_err(|_| format!("bad norm `{norm}`"))?;
    let iterations = next("iterations")?
        .parse::<usize>()
        .map_err(|_| "bad iteration count".to_string())?;
    let status = match next("status")? {
        "converged" => NewtonStatus::Converged,
        "max_iterations" => NewtonStatus::MaxIterations,
        "stalled" | "other" => NewtonStatus::Stalled,
        "at_floor" => NewtonStatus::AtFloor,
        "joined" => NewtonStatus::Joined,
        "singular_jacobian" => NewtonStatus::SingularJacobian,
        "point_failed" => {
            NewtonStatus::PointFailed(PointFailure::Recorded(parse_message(next("message")?)?))
        }
        s => return Err(format!("unknown status `{s}`")),
    };
    Ok((
        base,
        start,
        NewtonReport {
            x,
            residual,
            residual_norm,
            iterations,
            status,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_read_back_to_the_bit() {
        let pts = [
            ScanPoint {
                index: 7,
                grid: vec![0.1, -1e-300],
                x: vec![0.1, -1e-300],
                outcome: Ok((vec![1.0 / 3.0, -0.0, f64::INFINITY], 2.5e17)),
            },
            ScanPoint {
                index: 8,
                grid: vec![1.0, 2.0],
                x: vec![],
                outcome: Err(PointFailure::Recorded("a \"quoted\"\nmessage".into())),
            },
        ];
        for p in &pts {
            let mut s = String::new();
            write_point(&mut s, p);
            let back = parse_point(s.trim_end_matches('\n')).unwrap();
            assert_eq!(format!("{back:?}"), format!("{p:?}"), "{s}");
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&back.grid), bits(&p.grid));
        }
    }

    #[test]
    fn solves_read_back_to_the_bit() {
        let nr = NewtonReport {
            x: vec![std::f64::consts::PI, 1e-7],
            residual: vec![3e-13, -2e-14],
            residual_norm: 3e-13,
            iterations: 4,
            status: NewtonStatus::Converged,
        };
        let mut s = String::new();
        write_solve(&mut s, 12, &[3.0, 0.0], &nr);
        let (base, start, back) = parse_solve(s.trim_end()).unwrap();
        assert_eq!((base, start), (12, vec![3.0, 0.0]));
        assert_eq!(back, nr);
        assert!(parse_solve("12 1 2 3").is_err());
    }
}
