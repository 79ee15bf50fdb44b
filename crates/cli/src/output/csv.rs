//! CSV writers for scans and zero sets.

use std::io::Write;

use gaitfind_search::{ScanReport, ZeroPoint};

/// One row per grid point: index, grid coordinates, unknowns (when the grid uses other
/// coordinates), residuals, section time and failure reason (empty when the point has
/// values).
pub fn write_scan(
    w: &mut impl Write,
    grid_names: &[String],
    unknowns: &[String],
    conditions: usize,
    scan: &ScanReport,
) -> std::io::Result<()> {
    let with_x = grid_names != unknowns;
    let mut h = vec!["index".to_string()];
    h.extend(grid_names.iter().cloned());
    if with_x {
        h.extend(unknowns.iter().cloned());
    }
    h.extend((0..conditions).map(|i| format!("r{i}")));
    h.push("t".into());
    h.push("failure".into());
    writeln!(w, "{}", h.join(","))?;
    for p in &scan.points {
        let mut row = vec![p.index.to_string()];
        row.extend(p.grid.iter().map(|v| v.to_string()));
        if !with_x {
            // the grid coordinates are the unknowns
        } else if p.x.is_empty() {
            row.extend(unknowns.iter().map(|_| String::new()));
        } else {
            row.extend(p.x.iter().map(|v| v.to_string()));
        }
        match &p.outcome {
            Ok((r, t)) => {
                row.extend(r.iter().map(|v| v.to_string()));
                row.push(t.to_string());
                row.push(String::new());
            }
            Err(e) => {
                row.extend((0..conditions + 1).map(|_| String::new()));
                row.push(format!("\"{}\"", e.to_string().replace('"', "'")));
            }
        }
        writeln!(w, "{}", row.join(","))?;
    }
    Ok(())
}

/// The zero set of one residual: grid coordinates and all residuals at each point.
pub fn write_zeros(
    w: &mut impl Write,
    grid_names: &[String],
    conditions: usize,
    pts: &[ZeroPoint],
) -> std::io::Result<()> {
    let mut h: Vec<String> = grid_names.to_vec();
    h.extend((0..conditions).map(|i| format!("r{i}")));
    writeln!(w, "{}", h.join(","))?;
    for p in pts {
        let row: Vec<String> = p
            .grid
            .iter()
            .chain(&p.residuals)
            .map(|v| v.to_string())
            .collect();
        writeln!(w, "{}", row.join(","))?;
    }
    Ok(())
}

/// CSV column names of coordinates and their rates, as the quantities are named in model
/// files: `th_<body>`/`dth_<body>` for angles, `x_base`/`dx_base` for a floating root.
pub fn coord_columns(coords: &[String]) -> (Vec<String>, Vec<String>) {
    coords
        .iter()
        .map(|c| match c.as_str() {
            "x" | "y" => (format!("{c}_base"), format!("d{c}_base")),
            _ => (format!("th_{c}"), format!("dth_{c}")),
        })
        .unzip()
}
