//! Structured fuzzing of the expression parser and the model loader: random expressions
//! (numbers with odd literals, parameter and unknown names, operators, functions,
//! parentheses, unbalanced and garbage tokens) through the public expression and parameter
//! API, and mutated `models/*.toml` (lines deleted, duplicated or swapped, numbers, strings
//! and names replaced, keys inserted, the text truncated, bytes flipped) through
//! `Model::from_toml_str` and `ModelHalfMap::new` of every `[search.NAME]`.
//!
//! No input may panic, and each case runs in a thread of its own that must finish within
//! [`LIMIT`]. The short runs are part of the default suite (a fixed seed); the long runs
//! are ignored tests of `GAITFIND_FUZZ_CASES` cases (default 100 000) with the seed
//! `GAITFIND_FUZZ_SEED` (default: from the clock, printed):
//!
//! ```sh
//! cargo test --release -p gaitfind-search --test fuzz -- --ignored --nocapture
//! ```
//!
//! A failure prints the seed and the smallest failing input proptest found.

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};

use gaitfind_dynamics::model::Expr;
use gaitfind_dynamics::Model;
use gaitfind_search::{ModelHalfMap, SearchSpec};
use proptest::prelude::*;
use proptest::sample::{select, Index};
use proptest::test_runner::{Config, RngSeed, TestCaseError, TestRunner};
use serde::Deserialize;

/// The longest one case may take.
const LIMIT: Duration = Duration::from_secs(2);
/// Cases slower than this are reported (but pass).
const SLOW: Duration = Duration::from_secs(1);
/// Generated expressions are cut to this many characters: the fuzzing looks for panics,
/// not for the cost of huge inputs.
const MAX_EXPR: usize = 300;

/// How one run of cases went.
#[derive(Default)]
struct Stats {
    cases: usize,
    slowest: Duration,
    slow: Vec<(Duration, String)>,
}

/// Runs `f(input)` in a thread of its own: `Err` says that it panicked (with the panic's
/// message) or took longer than `limit`.
fn bounded(input: &str, f: fn(&str), limit: Duration) -> Result<Duration, String> {
    let (tx, rx) = mpsc::channel();
    let owned = input.to_string();
    std::thread::Builder::new()
        .name("fuzz case".into())
        .spawn(move || {
            let t = Instant::now();
            let r = catch_unwind(AssertUnwindSafe(|| f(&owned)));
            let msg = r.err().map(|p| {
                p.downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "(no message)".into())
            });
            let _ = tx.send((msg, t.elapsed()));
        })
        .expect("spawns a thread");
    match rx.recv_timeout(limit) {
        Ok((None, dt)) => Ok(dt),
        Ok((Some(msg), _)) => Err(format!("panicked: {msg}")),
        Err(_) => Err(format!("took longer than {limit:?}")),
    }
}

/// The harness sees a panic and an overrun.
#[test]
fn bounded_reports_panics_and_overruns() {
    let ms = Duration::from_millis;
    let fine = bounded("x", |s| assert_eq!(s, "x"), ms(1000));
    assert!(fine.as_ref().is_ok_and(|dt| *dt < ms(1000)), "{fine:?}");
    let boom = bounded("x", |s| panic!("boom at {s}"), ms(1000));
    assert_eq!(boom, Err("panicked: boom at x".to_string()));
    let slow = bounded(
        "x",
        |_| std::thread::sleep(Duration::from_millis(500)),
        ms(20),
    );
    assert_eq!(slow, Err("took longer than 20ms".to_string()));
}

/// The seed and case count of a long run (environment) or the short one (fixed).
fn long_run() -> (u64, u32) {
    let seed = std::env::var("GAITFIND_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(1, |d| d.as_nanos() as u64)
        });
    let cases = std::env::var("GAITFIND_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    (seed, cases)
}

/// Runs `cases` cases of `strategy` through `f`, each bounded; fails with the smallest
/// failing input. Prints the count, the time and the slowest case.
fn fuzz<S>(what: &str, strategy: S, seed: u64, cases: u32, f: fn(&str))
where
    S: Strategy,
    S::Value: AsRef<str>,
{
    let config = Config {
        cases,
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(seed),
        max_shrink_time: 120_000,
        ..Config::default()
    };
    let stats = Mutex::new(Stats::default());
    let start = Instant::now();
    let mut runner = TestRunner::new(config);
    let result = runner.run(&strategy, |input| {
        let input = input.as_ref();
        let dt = bounded(input, f, LIMIT)
            .map_err(|e| TestCaseError::fail(format!("{e}; input:\n{input}\n(input {input:?})")))?;
        let mut s = stats.lock().expect("not poisoned");
        s.cases += 1;
        s.slowest = s.slowest.max(dt);
        if dt > SLOW {
            s.slow.push((dt, input.to_string()));
        }
        Ok(())
    });
    let s = stats.into_inner().expect("not poisoned");
    eprintln!(
        "{what}: {} cases in {:.1?} (seed {seed}), slowest {:.1?}",
        s.cases,
        start.elapsed(),
        s.slowest
    );
    for (dt, input) in &s.slow {
        eprintln!("{what}: slow case ({dt:.1?}): {input:?}");
    }
    if let Err(e) = result {
        panic!("{what} (seed {seed}): {e}");
    }
}

// ---- expressions --------------------------------------------------------------------

/// Parameters the expressions may name, with their values.
const KNOWN: [(&str, f64); 6] = [
    ("a", 2.0),
    ("b", -0.5),
    ("c", 0.0),
    ("x_1", 1e-3),
    ("big", 1e300),
    ("tiny", 5e-324),
];
const UNKNOWN: &[&str] = &[
    "nope", "A", "zz", "m_link", "sin", "ln", "pi", "g", "e", "E",
];
const ODD_NUMBERS: &[&str] = &[
    "1e308",
    "1e309",
    "-1e309",
    "1e-400",
    "4.9e-324",
    ".5",
    "5.",
    "0.",
    "1e",
    "1e+",
    "1e-",
    "2E3",
    "1.2.3",
    "0x1F",
    "1_000",
    "00012",
    "9999999999999999999999",
    "inf",
    "NaN",
    "-0",
    "0.0000000000000000000001",
    "1e5e5",
    "+1",
    "1e-5",
    "3.0e+2",
    "1E-2.5",
];
const GARBAGE: &[&str] = &[
    "$", "@", "#", ",", ";", "\"", "'", "\\", "é", "∞", "π", "", "(", ")", "()", ")(", "[", "]",
    "{", "}", "\u{0}", "\t", "\n", " ", ".", "..", "_", "?", ":", "=", "\u{200b}",
];
const BINARY: &[&str] = &["+", "-", "*", "/", "^", " + ", " * ", "-(-", "^-"];
const ODD_BINARY: &[&str] = &[
    "%", "**", "==", "<", ">=", "&&", "||", "|", "&", " ", "//", "e", "E", ",", "!=", "<<",
];
const UNARY: &[&str] = &["-", "+", "!", "--", "~", "- ", "sin ", "-("];
const FUNCTIONS: &[&str] = &[
    "sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "exp", "ln", "log",
    "log2", "log10", "sqrt", "cbrt", "abs", "signum", "floor", "ceil", "round", "trunc", "fract",
    "atan2", "min", "max", "foo", "sinx", "",
];

fn leaf() -> impl Strategy<Value = String> {
    prop_oneof![
        2 => (0u32..1000).prop_map(|n| n.to_string()),
        1 => (-1e3..1e3f64).prop_map(|v| format!("{v}")),
        1 => any::<f64>().prop_map(|v| format!("{v:e}")),
        1 => select(ODD_NUMBERS).prop_map(String::from),
        4 => select(&KNOWN[..]).prop_map(|(n, _)| n.to_string()),
        1 => select(UNKNOWN).prop_map(String::from),
        1 => select(GARBAGE).prop_map(String::from),
        1 => "[a-zA-Z_][a-zA-Z0-9_]{0,6}",
    ]
}

/// Grammar-based expressions, mostly well-formed, with garbage mixed in.
fn expression() -> impl Strategy<Value = String> {
    leaf()
        .prop_recursive(6, 64, 3, |inner| {
            prop_oneof![
                4 => (inner.clone(), select(BINARY), inner.clone())
                    .prop_map(|(a, o, b)| format!("{a}{o}{b}")),
                1 => (inner.clone(), select(ODD_BINARY), inner.clone())
                    .prop_map(|(a, o, b)| format!("{a}{o}{b}")),
                1 => (select(UNARY), inner.clone()).prop_map(|(o, a)| format!("{o}{a}")),
                2 => (select(FUNCTIONS), inner.clone()).prop_map(|(f, a)| format!("{f}({a})")),
                1 => (select(FUNCTIONS), inner.clone(), inner.clone())
                    .prop_map(|(f, a, b)| format!("{f}({a}, {b})")),
                2 => inner.clone().prop_map(|a| format!("({a})")),
                1 => (inner.clone(), select(GARBAGE), any::<Index>()).prop_map(|(a, g, i)| {
                    let at = floor_char_boundary(&a, i.index(a.len() + 1));
                    format!("{}{g}{}", &a[..at], &a[at..])
                }),
                1 => (inner, " {0,3}").prop_map(|(a, s)| format!("{s}{a}{s}")),
            ]
        })
        .prop_map(|mut s| {
            s.truncate(floor_char_boundary(&s, MAX_EXPR));
            s
        })
}

/// The largest char boundary of `s` at or below `i`.
fn floor_char_boundary(s: &str, i: usize) -> usize {
    (0..=i.min(s.len()))
        .rev()
        .find(|&j| s.is_char_boundary(j))
        .unwrap_or(0)
}

/// A TOML basic string holding `s` (escaped).
fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// One expression through the public API: parse, evaluate (by lookup and by slice, also
/// with the wrong number of values), differentiate, and as a parameter and a mass of a
/// model file. Whatever evaluates must be finite.
fn check_expression(text: &str) {
    let lookup = |n: &str| KNOWN.iter().find(|(k, _)| *k == n).map(|&(_, v)| v);
    if let Ok(e) = Expr::parse(text) {
        assert_eq!(e.text(), text);
        let n = e.var_names().len();
        if let Ok(v) = e.eval_with(lookup) {
            assert!(v.is_finite(), "eval_with gave {v}");
        }
        for vals in [vec![1.0; n], vec![], vec![0.0; n + 1]] {
            if let Ok(v) = e.eval_slice(&vals) {
                assert!(v.is_finite(), "eval_slice gave {v}");
            }
        }
        for i in 0..n {
            if let Ok(d) = e.partial(i) {
                if let Ok(v) = d.eval_slice(&vec![0.5; d.var_names().len()]) {
                    assert!(v.is_finite(), "partial {i} gave {v}");
                }
            }
        }
    }
    let params: String = KNOWN
        .iter()
        .map(|(k, v)| format!("{k} = {v:e}\n"))
        .collect();
    let q = toml_string(text);
    let files = [
        format!("name = \"p\"\n[parameters]\n{params}p = {q}\n{BODY}mass = \"p\"\n"),
        format!("name = \"m\"\n[parameters]\n{params}{BODY}mass = {q}\ncom = {q}\n"),
    ];
    for src in &files {
        if let Ok(m) = Model::from_toml_str(src) {
            for (name, v) in m.parameters().iter() {
                assert!(v.is_finite(), "parameter {name} = {v}");
            }
            if let Ok(p) = Expr::parse("p") {
                if let Ok(v) = m.parameters().eval(&p) {
                    assert!(v.is_finite(), "Parameters::eval gave {v}");
                }
            }
        }
    }
}

/// A pinned one-body model missing its `mass` line.
const BODY: &str =
    "[root]\nbody = \"rod\"\nkind = \"pinned\"\n[[body]]\nname = \"rod\"\ninertia = 0.1\n";

#[test]
fn fuzz_expressions_short() {
    fuzz("expressions", expression(), 1, 2000, check_expression);
}

#[test]
#[ignore = "long: GAITFIND_FUZZ_CASES cases (default 100 000); run with --ignored"]
fn fuzz_expressions_long() {
    let (seed, cases) = long_run();
    fuzz("expressions", expression(), seed, cases, check_expression);
}

// ---- model files --------------------------------------------------------------------

/// Every `models/*.toml`, sorted by name.
fn model_files() -> Vec<String> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("models/")
        .map(|e| e.expect("a directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    paths.sort();
    assert!(paths.len() > 10, "models/ holds the model files");
    paths
        .iter()
        .map(|p| std::fs::read_to_string(p).expect("reads a model file"))
        .collect()
}

/// Replacements for a number of a model file.
const NUMBERS: &[&str] = &[
    "0",
    "-1",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-308",
    "5e-324",
    "1e400",
    "99999999999999999999",
    "-0.0",
    "0.5",
    "2",
    "1e9",
    "-1e9",
    "3",
    "100000",
    "\"x\"",
    "\"\"",
    "\"nan\"",
    "\"1/0\"",
    "\"-1\"",
    "\"sqrt(-1)\"",
    "\"1e999\"",
    "true",
    "[]",
    "{}",
    "[0, 0]",
    "[0]",
    "[1, 2, 3]",
    "[-15, 15]",
    "[15, -15]",
    "[0, 1e308]",
    "[1, 1]",
];
/// Lines to insert.
const LINES: &[&str] = &[
    "[[body]]",
    "[root]",
    "[parameters]",
    "[search.fuzz]",
    "[search.k1.steps]",
    "[[spring]]",
    "[[damper]]",
    "[[coupling]]",
    "[[search.k1.phases]]",
    "name = \"support\"",
    "parent = \"support\"",
    "parent = \"nope\"",
    "joint = \"nope\"",
    "mass = 0",
    "mass = -1",
    "inertia = 0",
    "com = [0, 0]",
    "points = { hand = 0, hand2 = \"l\" }",
    "kind = \"floating\"",
    "kind = \"pinned\"",
    "point = \"nope\"",
    "at = [0, 0]",
    "g = 0",
    "pi = 3",
    "unknowns = []",
    "unknowns = [{ name = \"w1\", range = [-1, 1] }, { name = \"w1\", range = [0, 1] }]",
    "conditions = []",
    "conditions = [\"nope\", \"dth_swing\", \"dth_swing\"]",
    "section = { event = \"nope\", direction = \"either\", occurrence = 0, t_max = -1 }",
    "section = { event = \"dth_support\", direction = \"up\", occurrence = 1, t_max = 1e308 }",
    "grid = { kind = \"phase_energy\", points = [0, 0] }",
    "grid = { kind = \"box\", points = [1] }",
    "start.rates = { support = \"w1\", nope = \"w2\" }",
    "start.angles = { support = \"w1\" }",
    "energy_ref = \"0\"",
    "tolerance = 0",
    "tolerance = -1",
    "method = \"radau5\"",
    "method = \"nope\"",
    "touchdown = \"nope.hand\"",
    "touchdown = \"swing\"",
    "contacts = [\"support.hand\"]",
    "contacts = []",
    "x = 1",
];

/// One edit of a model file's text; the indices pick lines, numbers, strings or words
/// modulo how many there are.
#[derive(Debug, Clone)]
enum Mutation {
    DeleteLine(Index),
    DuplicateLine(Index),
    SwapLines(Index, Index),
    Number(Index, &'static str),
    Str(Index, String),
    Word(Index, Index),
    Insert(Index, &'static str),
    Truncate(Index),
    FlipByte(Index, u8),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let i = any::<Index>;
    prop_oneof![
        1 => i().prop_map(Mutation::DeleteLine),
        1 => i().prop_map(Mutation::DuplicateLine),
        1 => (i(), i()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        4 => (i(), select(NUMBERS)).prop_map(|(a, n)| Mutation::Number(a, n)),
        3 => (i(), expression()).prop_map(|(a, s)| Mutation::Str(a, s)),
        3 => (i(), i()).prop_map(|(a, b)| Mutation::Word(a, b)),
        2 => (i(), select(LINES)).prop_map(|(a, l)| Mutation::Insert(a, l)),
        1 => i().prop_map(Mutation::Truncate),
        1 => (i(), 1u8..=255).prop_map(|(a, x)| Mutation::FlipByte(a, x)),
    ]
}

/// Byte ranges of `s` whose first byte satisfies `start` and the rest `more`.
fn tokens(s: &str, start: impl Fn(u8) -> bool, more: impl Fn(u8) -> bool) -> Vec<(usize, usize)> {
    let b = s.as_bytes();
    let word = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if start(b[i]) && (i == 0 || !word(b[i - 1])) {
            let j = (i + 1..b.len()).find(|&j| !more(b[j])).unwrap_or(b.len());
            out.push((i, j));
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

/// Numbers: a digit (or a sign before one) followed by digits, `.`, `e`, signs, `_`.
fn numbers(s: &str) -> Vec<(usize, usize)> {
    tokens(
        s,
        |c| c.is_ascii_digit() || c == b'-',
        |c| c.is_ascii_digit() || matches!(c, b'.' | b'e' | b'E' | b'-' | b'+' | b'_'),
    )
    .into_iter()
    .filter(|&(a, b)| s[a..b].bytes().any(|c| c.is_ascii_digit()))
    .collect()
}

/// Identifiers (keys, names, variables).
fn words(s: &str) -> Vec<(usize, usize)> {
    tokens(
        s,
        |c| c.is_ascii_alphabetic() || c == b'_',
        |c| c.is_ascii_alphanumeric() || c == b'_',
    )
}

/// The insides of one-line basic strings `"…"`.
fn strings(s: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut open = None;
    for (i, c) in s.char_indices() {
        match (c, open) {
            ('"', None) => open = Some(i + 1),
            ('"', Some(a)) => {
                out.push((a, i));
                open = None;
            }
            ('\n', _) => open = None,
            _ => {}
        }
    }
    out
}

fn replace(s: &mut String, ranges: &[(usize, usize)], k: &Index, with: &str) {
    if !ranges.is_empty() {
        let (a, b) = ranges[k.index(ranges.len())];
        s.replace_range(a..b, with);
    }
}

fn apply(text: &str, m: &Mutation) -> String {
    let mut lines: Vec<String> = text.split_inclusive('\n').map(String::from).collect();
    let pick = |k: &Index, n: usize| k.index(n.max(1));
    let mut s = text.to_string();
    match m {
        Mutation::DeleteLine(k) if !lines.is_empty() => {
            lines.remove(pick(k, lines.len()));
        }
        Mutation::DuplicateLine(k) if !lines.is_empty() => {
            let i = pick(k, lines.len());
            lines.insert(i, lines[i].clone());
        }
        Mutation::SwapLines(a, b) if !lines.is_empty() => {
            let n = lines.len();
            lines.swap(pick(a, n), pick(b, n));
        }
        Mutation::Insert(k, line) => {
            let i = pick(k, lines.len() + 1);
            lines.insert(i, format!("{line}\n"));
        }
        Mutation::Number(k, n) => {
            let r = numbers(&s);
            replace(&mut s, &r, k, n);
            return s;
        }
        Mutation::Str(k, e) => {
            let escaped = toml_string(e);
            let r = strings(&s);
            replace(&mut s, &r, k, &escaped[1..escaped.len() - 1]);
            return s;
        }
        Mutation::Word(k, j) => {
            let w = words(&s);
            if !w.is_empty() {
                let (a, b) = w[pick(j, w.len())];
                let other = s[a..b].to_string();
                replace(&mut s, &w, k, &other);
            }
            return s;
        }
        Mutation::Truncate(k) => {
            s.truncate(floor_char_boundary(&s, pick(k, s.len() + 1)));
            return s;
        }
        Mutation::FlipByte(k, x) => {
            let mut b = s.into_bytes();
            if !b.is_empty() {
                let i = pick(k, b.len());
                b[i] ^= x;
            }
            return String::from_utf8_lossy(&b).into_owned();
        }
        _ => {}
    }
    lines.concat()
}

/// A model file with 1 to 4 mutations.
fn mutated_model() -> impl Strategy<Value = String> {
    let files = model_files();
    (0..files.len(), prop::collection::vec(mutation(), 1..=4))
        .prop_map(move |(f, ms)| ms.iter().fold(files[f].clone(), |s, m| apply(&s, m)))
}

#[derive(Deserialize)]
struct Searches {
    #[serde(default)]
    search: BTreeMap<String, SearchSpec>,
}

/// Loads the model, also with one parameter set to 0 and to -1e9 (`--set`), and compiles
/// each of its searches; errors are fine, panics are not.
fn check_model(src: &str) {
    let Ok(model) = Model::from_toml_str(src) else {
        return;
    };
    for (name, v) in model.parameters().iter() {
        assert!(v.is_finite(), "parameter {name} = {v}");
    }
    let names: Vec<String> = model.parameters().iter().map(|(n, _)| n.into()).collect();
    if !names.is_empty() {
        let name = &names[src.len() % names.len()];
        for v in [0.0, -1e9] {
            let _ = model.with_parameters(&[(name.clone(), v)]);
        }
    }
    let Ok(searches) = toml::from_str::<Searches>(src) else {
        return;
    };
    for (name, spec) in &searches.search {
        let _ = ModelHalfMap::new(&model, name, spec);
    }
}

/// Without mutations every model loads and every search compiles: the mutations start
/// from valid files.
#[test]
fn unmutated_models_load_and_compile() {
    for src in model_files() {
        let model = Model::from_toml_str(&src).expect("a model of models/ loads");
        let searches: Searches = toml::from_str(&src).expect("search tables");
        for (name, spec) in &searches.search {
            ModelHalfMap::new(&model, name, spec).expect("a search of models/ compiles");
        }
    }
}

#[test]
fn fuzz_model_files_short() {
    fuzz("model files", mutated_model(), 1, 1000, check_model);
}

#[test]
#[ignore = "long: GAITFIND_FUZZ_CASES cases (default 100 000); run with --ignored"]
fn fuzz_model_files_long() {
    let (seed, cases) = long_run();
    fuzz("model files", mutated_model(), seed, cases, check_model);
}
