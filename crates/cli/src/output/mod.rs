//! Output formats. Wire types live in [`schema`], separate from the library's types; every
//! JSON document carries `schema_version`. Floats are written shortest-round-trip
//! (serde_json), never with a fixed number of decimals.

pub mod csv;
pub mod mcap;
pub mod schema;
pub mod svg;
