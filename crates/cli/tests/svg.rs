//! SVG pictures: `search --svg`, `render`, `simulate --svg`, `continue --svg` write
//! well-formed SVG with the expected content.

use std::path::{Path, PathBuf};
use std::process::Command;

fn models() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

fn gaitfind(args: &[&str]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_gaitfind"))
        .args(args)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "gaitfind {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gaitfind-svg-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

/// Parses `path` as XML with an `<svg>` root and counts its elements by tag name.
fn svg_counts(path: &Path) -> std::collections::HashMap<String, usize> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("{} is not well-formed XML: {e}", path.display()));
    assert_eq!(
        doc.root_element().tag_name().name(),
        "svg",
        "{}",
        path.display()
    );
    let mut n = std::collections::HashMap::new();
    for node in doc.descendants().filter(|d| d.is_element()) {
        *n.entry(node.tag_name().name().to_string()).or_insert(0) += 1;
    }
    n
}

/// Texts of the `<text>` elements of `path`.
fn svg_texts(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    doc.descendants()
        .filter(|d| d.has_tag_name("text"))
        .map(|d| d.text().unwrap_or("").trim().to_string())
        .collect()
}

#[test]
fn search_svg_writes_initial_condition_plots_and_a_filmstrip_per_gait() {
    let dir = temp("search");
    let m = models().join("two_link.toml");
    let d = dir.to_str().unwrap();
    gaitfind(&[
        "search",
        m.to_str().unwrap(),
        "--grid",
        "91,50",
        "-o",
        d,
        "--svg",
        d,
        "-q",
    ]);
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("solutions.json")).unwrap()).unwrap();
    let sols = doc["solutions"].as_array().unwrap();
    assert!(!sols.is_empty());
    let ic = svg_counts(&dir.join("initial_conditions.svg"));
    assert!(ic["circle"] > 100, "zero curves are drawn as dots: {ic:?}");
    let modified = svg_counts(&dir.join("modified.svg"));
    assert!(modified["circle"] > 50, "{modified:?}");
    for i in 0..sols.len() {
        let f = dir.join(format!("gait_{i}_filmstrip.svg"));
        let c = svg_counts(&f);
        assert!(c["polyline"] >= 9 * 2, "links of nine snapshots: {c:?}");
        let stamps = svg_texts(&f)
            .iter()
            .filter(|t| t.starts_with("t = "))
            .count();
        assert_eq!(stamps, 9, "nine time-stamped snapshots in {}", f.display());
        let cyc = dir.join(format!("gait_{i}_cycle.svg"));
        let texts = svg_texts(&cyc);
        for want in [
            "absolute angles",
            "rates",
            "swing.hand: height",
            "swing.hand: velocity",
        ] {
            assert!(
                texts.iter().any(|t| t == want),
                "{want} in {}",
                cyc.display()
            );
        }
    }
    // `render` redraws the gaits from the result file alone.
    let again = temp("render");
    gaitfind(&[
        "render",
        dir.join("solutions.json").to_str().unwrap(),
        "-o",
        again.to_str().unwrap(),
    ]);
    let a = std::fs::read_to_string(dir.join("gait_0_filmstrip.svg")).unwrap();
    let b = std::fs::read_to_string(again.join("gait_0_filmstrip.svg")).unwrap();
    assert!(
        a == b,
        "render draws a different filmstrip than search --svg"
    );
    std::fs::remove_dir_all(&dir).ok();
    std::fs::remove_dir_all(&again).ok();
}

#[test]
fn simulate_svg_draws_a_multi_phase_gait() {
    let dir = temp("sim");
    let m = models().join("three_link.toml");
    gaitfind(&[
        "simulate",
        m.to_str().unwrap(),
        "--search",
        "ricochet",
        "--start",
        "9.99154407961616,3.5008409269869265,-6.91996998252932",
        "--svg",
        dir.to_str().unwrap(),
    ]);
    let c = svg_counts(&dir.join("gait_filmstrip.svg"));
    assert!(c["polyline"] >= 9 * 3, "{c:?}");
    svg_counts(&dir.join("gait_cycle.svg"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn svg_without_a_search_is_a_clear_error() {
    let m = models().join("two_link.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_gaitfind"))
        .args([
            "simulate",
            m.to_str().unwrap(),
            "--start",
            "1,2",
            "--svg",
            "/tmp/x",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--svg needs --search"), "{err}");
}
