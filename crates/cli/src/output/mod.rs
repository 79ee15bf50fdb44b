//! Output formats. Wire types live in [`schema`], separate from the library's types; every
//! JSON document carries `schema_version`. Floats are written shortest-round-trip
//! (serde_json), never with a fixed number of decimals.

pub mod csv;
pub mod mcap;
pub mod schema;
pub mod svg;
pub mod table;

/// A time (s) for people to read: `decimals` decimals, or four significant digits in
/// scientific notation when it is below 1 ms (where fixed decimals would show a few
/// nanoseconds as `0.000000`, the same as an exact zero).
pub fn time(t: f64, decimals: usize) -> String {
    if t != 0.0 && t.abs() < 1e-3 {
        format!("{t:.3e}")
    } else {
        format!("{t:.decimals$}")
    }
}

/// The counting argument in words.
pub fn family(dim: usize) -> String {
    match dim {
        0 => "isolated solutions".into(),
        1 => "a one-parameter family".into(),
        d => format!("a {d}-parameter family"),
    }
}

#[cfg(test)]
mod tests {
    use super::time;

    #[test]
    fn time_keeps_tiny_values_apart_from_zero() {
        assert_eq!(time(3e-9, 6), "3.000e-9");
        assert_eq!(time(-2.5e-4, 6), "-2.500e-4");
        assert_eq!(time(0.0, 6), "0.000000");
        assert_eq!(time(0.4321, 6), "0.432100");
        assert_eq!(time(0.001, 4), "0.0010");
    }
}
