//! The house rules (docs/architecture.md), checked on the repository itself:
//!
//! - no function in `crates/*/src` longer than [`MAX_FN_LINES`] lines, counted from its
//!   `fn` keyword to its closing brace, except the transcriptions of Hairer's Fortran step
//!   functions in [`LONG_FN_ALLOWED`];
//! - no import cycle between the modules of a crate;
//! - no path outside the repository named in any tracked file.
//!
//! The sources are parsed with `syn` (proc-macro2's `span-locations` gives the lines), so
//! comments, strings and attributes between a `fn` and its body cannot confuse the counts,
//! and `use` trees (grouped, renamed, nested) are read as the compiler reads them.
//!
//! **The module graph.** Its nodes are a crate's modules: one per file (`lib.rs`/`main.rs`
//! is the crate root, `a.rs` and `a/mod.rs` are `a`, `a/b.rs` is `a::b`) and one per inline
//! `mod name { … }` (so a `#[cfg(test)] mod tests` is its own module, depending on its
//! parent, not part of it). Module M depends on module T when M's code names an item that
//! is defined in T: through a `use` (`use crate::a::Item`, `use super::Item`, grouped
//! `use crate::{a, b::c}`, `use child::Item`) or a qualified path in code or in a macro's
//! tokens (`crate::a::f()`, `super::b::C`, `child::f()`, `m::f()` after `use crate::m`).
//! A path is followed through re-exports (`pub use`), so `crate::Model` counts as a
//! dependency on the module that defines `Model`, not on `lib.rs`; a `pub use` itself is
//! not a dependency of the re-exporting module (a facade), and neither is a `mod`
//! declaration.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use proc_macro2::{Span, TokenStream, TokenTree};
use syn::spanned::Spanned;
use syn::visit::Visit;

/// The longest function allowed (lines from `fn` to its closing brace).
const MAX_FN_LINES: usize = 150;

/// The functions allowed to be longer: line-by-line transcriptions of Hairer's Fortran step
/// functions, kept in the shape of the original so they can be compared with it. Each entry
/// is (file under the repository root, function name).
const LONG_FN_ALLOWED: &[(&str, &str)] = &[];

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("invariant: tests/ is inside the repository")
        .to_path_buf()
}

/// The `.rs` files under `dir`, recursively, in a stable order.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The source directories of the workspace's crates: `crates/*/src`.
fn crate_src_dirs() -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(repo_root().join("crates"))
        .expect("crates/ exists")
        .flatten()
        .map(|e| e.path().join("src"))
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    assert!(!dirs.is_empty(), "no crates/*/src found");
    dirs
}

/// Reads the files of one crate's `src` as (path relative to `src`, path for messages,
/// source text).
fn crate_sources(src: &Path) -> Vec<(String, String, String)> {
    let root = repo_root();
    rust_files(src)
        .into_iter()
        .map(|p| {
            let rel = p
                .strip_prefix(src)
                .expect("invariant: under src")
                .to_string_lossy()
                .replace('\\', "/");
            let shown = p
                .strip_prefix(&root)
                .unwrap_or(&p)
                .to_string_lossy()
                .replace('\\', "/");
            let text = std::fs::read_to_string(&p).expect("readable source");
            (rel, shown, text)
        })
        .collect()
}

fn line(span: Span) -> usize {
    span.start().line
}

// ---------------------------------------------------------------------------------------
// Function lengths
// ---------------------------------------------------------------------------------------

/// A function: its name, the line of its `fn` keyword and its length in lines.
#[derive(Debug, Clone, PartialEq, Eq)]
struct FnLength {
    name: String,
    line: usize,
    lines: usize,
}

#[derive(Default)]
struct FnCollector {
    out: Vec<FnLength>,
}

impl FnCollector {
    fn record(&mut self, name: &syn::Ident, fn_token: &syn::token::Fn, block: &syn::Block) {
        let start = line(fn_token.span);
        let end = block.brace_token.span.close().end().line;
        self.out.push(FnLength {
            name: name.to_string(),
            line: start,
            lines: end + 1 - start,
        });
    }
}

impl<'ast> Visit<'ast> for FnCollector {
    fn visit_item_fn(&mut self, f: &'ast syn::ItemFn) {
        self.record(&f.sig.ident, &f.sig.fn_token, &f.block);
        syn::visit::visit_item_fn(self, f);
    }
    fn visit_impl_item_fn(&mut self, f: &'ast syn::ImplItemFn) {
        self.record(&f.sig.ident, &f.sig.fn_token, &f.block);
        syn::visit::visit_impl_item_fn(self, f);
    }
    fn visit_trait_item_fn(&mut self, f: &'ast syn::TraitItemFn) {
        if let Some(b) = &f.default {
            self.record(&f.sig.ident, &f.sig.fn_token, b);
        }
        syn::visit::visit_trait_item_fn(self, f);
    }
}

/// Every function with a body in `src` (free functions, methods, trait default methods,
/// nested functions), with its length from the `fn` keyword to the closing brace.
fn fn_lengths(src: &str) -> Result<Vec<FnLength>, syn::Error> {
    let file = syn::parse_file(src)?;
    let mut c = FnCollector::default();
    c.visit_file(&file);
    Ok(c.out)
}

#[test]
fn no_function_is_longer_than_150_lines() {
    let mut offenders = Vec::new();
    let mut allowed_seen = BTreeSet::new();
    let mut count = 0;
    for src in crate_src_dirs() {
        for (_, shown, text) in crate_sources(&src) {
            let fns = fn_lengths(&text).unwrap_or_else(|e| panic!("{shown}: {e}"));
            count += fns.len();
            for f in fns.into_iter().filter(|f| f.lines > MAX_FN_LINES) {
                if LONG_FN_ALLOWED.contains(&(shown.as_str(), f.name.as_str())) {
                    allowed_seen.insert((shown.clone(), f.name.clone()));
                } else {
                    offenders.push(format!(
                        "{shown}:{}: fn {} is {} lines",
                        f.line, f.name, f.lines
                    ));
                }
            }
        }
    }
    assert!(
        count > 100,
        "only {count} functions found: is the parser reading the sources?"
    );
    let stale: Vec<String> = LONG_FN_ALLOWED
        .iter()
        .filter(|(f, n)| !allowed_seen.contains(&(f.to_string(), n.to_string())))
        .map(|(f, n)| format!("{f}: fn {n}"))
        .collect();
    assert!(
        offenders.is_empty() && stale.is_empty(),
        "functions longer than {MAX_FN_LINES} lines (fn to closing brace):\n  {}\n\
         allowlisted but no longer over the limit (remove them from LONG_FN_ALLOWED):\n  {}",
        offenders.join("\n  "),
        stale.join("\n  ")
    );
}

#[test]
fn length_counter_counts_from_fn_to_the_closing_brace() {
    let src = "\
/// doc
#[inline]
pub fn short() {}

impl S {
    pub(crate) fn method(&self) -> u8 {
        // a } in a comment and \"}\" in a string
        let s = \"}\";
        fn nested() {
        }
        0
    }
}

trait T {
    fn required(&self);
    fn provided(&self) {
        let _ = 1;
    }
}
";
    let got = fn_lengths(src).expect("parses");
    let want = [
        ("short", 3, 1),
        ("method", 6, 7),
        ("nested", 9, 2),
        ("provided", 17, 3),
    ];
    let got: Vec<(&str, usize, usize)> = got
        .iter()
        .map(|f| (f.name.as_str(), f.line, f.lines))
        .collect();
    assert_eq!(got, want);
}

// ---------------------------------------------------------------------------------------
// Import cycles
// ---------------------------------------------------------------------------------------

type ModPath = Vec<String>;

/// What a `use` binds: the path it names, relative to the module it is in.
#[derive(Debug, Clone)]
struct Binding {
    path: Vec<String>,
    line: usize,
    public: bool,
}

#[derive(Debug, Default)]
struct Module {
    /// The file it is in (for messages).
    file: String,
    /// Child modules (declared with `mod`).
    children: BTreeSet<String>,
    /// Names of items defined here (types, functions, traits, constants, macros).
    items: BTreeSet<String>,
    /// Names bound by `use` (renames under their new name).
    bindings: BTreeMap<String, Binding>,
    /// Glob imports `use path::*`.
    globs: Vec<Binding>,
    /// Paths named in code: (segments, line).
    code_paths: Vec<(Vec<String>, usize)>,
}

/// Flattens a use tree into (bound name, full path) pairs; a glob binds `*`.
fn flatten_use(
    tree: &syn::UseTree,
    prefix: &mut Vec<String>,
    out: &mut Vec<(String, Vec<String>)>,
) {
    match tree {
        syn::UseTree::Path(p) => {
            prefix.push(p.ident.to_string());
            flatten_use(&p.tree, prefix, out);
            prefix.pop();
        }
        syn::UseTree::Name(n) => {
            let name = n.ident.to_string();
            if name == "self" {
                // `use a::b::{self}` binds `b`.
                if let Some(last) = prefix.last() {
                    out.push((last.clone(), prefix.clone()));
                }
            } else {
                let mut p = prefix.clone();
                p.push(name.clone());
                out.push((name, p));
            }
        }
        syn::UseTree::Rename(r) => {
            let mut p = prefix.clone();
            if r.ident != "self" {
                p.push(r.ident.to_string());
            }
            out.push((r.rename.to_string(), p));
        }
        syn::UseTree::Glob(_) => out.push(("*".into(), prefix.clone())),
        syn::UseTree::Group(g) => {
            for t in &g.items {
                flatten_use(t, prefix, out);
            }
        }
    }
}

/// `a :: b :: c` sequences in macro tokens (`format!("{}", crate::x::f())`).
fn token_paths(ts: TokenStream, out: &mut Vec<(Vec<String>, usize)>) {
    let toks: Vec<TokenTree> = ts.into_iter().collect();
    let mut i = 0;
    while i < toks.len() {
        match &toks[i] {
            TokenTree::Group(g) => {
                token_paths(g.stream(), out);
                i += 1;
            }
            TokenTree::Ident(id) => {
                let mut segs = vec![id.to_string()];
                let ln = line(id.span());
                let mut j = i + 1;
                loop {
                    let colons = matches!(
                        (toks.get(j), toks.get(j + 1)),
                        (Some(TokenTree::Punct(a)), Some(TokenTree::Punct(b)))
                            if a.as_char() == ':' && b.as_char() == ':'
                    );
                    match (colons, toks.get(j + 2)) {
                        (true, Some(TokenTree::Ident(next))) => {
                            segs.push(next.to_string());
                            j += 3;
                        }
                        _ => break,
                    }
                }
                if segs.len() > 1 {
                    out.push((segs, ln));
                }
                i = j.max(i + 1);
            }
            _ => i += 1,
        }
    }
}

/// Collects the paths named in a module's code (not in nested inline modules, which are
/// their own modules).
struct PathCollector<'a> {
    out: &'a mut Vec<(Vec<String>, usize)>,
}

impl<'ast> Visit<'ast> for PathCollector<'_> {
    fn visit_path(&mut self, p: &'ast syn::Path) {
        if p.segments.len() > 1 {
            let segs = p.segments.iter().map(|s| s.ident.to_string()).collect();
            self.out.push((segs, line(p.span())));
        }
        syn::visit::visit_path(self, p);
    }
    fn visit_macro(&mut self, m: &'ast syn::Macro) {
        self.visit_path(&m.path);
        token_paths(m.tokens.clone(), self.out);
    }
    fn visit_item_mod(&mut self, _: &'ast syn::ItemMod) {}
    fn visit_item_use(&mut self, _: &'ast syn::ItemUse) {}
}

fn item_name(item: &syn::Item) -> Option<String> {
    Some(match item {
        syn::Item::Const(i) => i.ident.to_string(),
        syn::Item::Enum(i) => i.ident.to_string(),
        syn::Item::Fn(i) => i.sig.ident.to_string(),
        syn::Item::Static(i) => i.ident.to_string(),
        syn::Item::Struct(i) => i.ident.to_string(),
        syn::Item::Trait(i) => i.ident.to_string(),
        syn::Item::TraitAlias(i) => i.ident.to_string(),
        syn::Item::Type(i) => i.ident.to_string(),
        syn::Item::Union(i) => i.ident.to_string(),
        syn::Item::Macro(i) => i.ident.as_ref()?.to_string(),
        _ => return None,
    })
}

/// Reads the items of one module (a file's or an inline module's) into `modules`.
fn read_module(
    path: ModPath,
    file: &str,
    items: &[syn::Item],
    modules: &mut BTreeMap<ModPath, Module>,
) {
    let mut m = Module {
        file: file.to_string(),
        ..Default::default()
    };
    for item in items {
        match item {
            syn::Item::Mod(im) => {
                let name = im.ident.to_string();
                m.children.insert(name.clone());
                if let Some((_, inner)) = &im.content {
                    let mut child = path.clone();
                    child.push(name);
                    read_module(child, file, inner, modules);
                }
            }
            syn::Item::Use(u) => {
                let public = !matches!(u.vis, syn::Visibility::Inherited);
                let mut flat = Vec::new();
                flatten_use(&u.tree, &mut Vec::new(), &mut flat);
                for (name, p) in flat {
                    let b = Binding {
                        path: p,
                        line: line(u.span()),
                        public,
                    };
                    if name == "*" {
                        m.globs.push(b);
                    } else {
                        m.bindings.insert(name, b);
                    }
                }
            }
            other => {
                if let Some(n) = item_name(other) {
                    m.items.insert(n);
                }
                PathCollector {
                    out: &mut m.code_paths,
                }
                .visit_item(other);
            }
        }
    }
    modules.insert(path, m);
}

/// A crate's module graph.
struct Graph {
    modules: BTreeMap<ModPath, Module>,
}

/// Where a path leads: the module that defines its item (or the module it names).
enum Target {
    Module(ModPath),
    Item(ModPath),
}

impl Graph {
    /// Builds the graph from a crate's files, given as (path relative to `src`, path for
    /// messages, source).
    fn new(files: &[(String, String, String)]) -> Result<Self, String> {
        let mut modules = BTreeMap::new();
        for (rel, shown, text) in files {
            let mut path: ModPath = rel
                .trim_end_matches(".rs")
                .split('/')
                .map(String::from)
                .collect();
            if matches!(
                path.last().map(String::as_str),
                Some("mod" | "lib" | "main")
            ) {
                path.pop();
            }
            let file = syn::parse_file(text).map_err(|e| format!("{shown}: {e}"))?;
            read_module(path, shown, &file.items, &mut modules);
        }
        Ok(Self { modules })
    }

    /// Resolves `segs`, written in module `from`. `None`: not a path into this crate.
    fn resolve(&self, from: &ModPath, segs: &[String], depth: usize) -> Option<Target> {
        if depth > 32 || segs.is_empty() {
            return None;
        }
        let (mut cur, rest): (ModPath, &[String]) = match segs[0].as_str() {
            "crate" => (Vec::new(), &segs[1..]),
            "self" => (from.clone(), &segs[1..]),
            "super" => {
                let mut p = from.clone();
                let mut rest = segs;
                while rest.first().is_some_and(|s| s == "super") {
                    p.pop()?;
                    rest = &rest[1..];
                }
                (p, rest)
            }
            first => {
                let m = self.modules.get(from)?;
                if m.children.contains(first) {
                    (from.clone(), segs)
                } else if let Some(b) = m.bindings.get(first) {
                    let mut p = b.path.clone();
                    p.extend_from_slice(&segs[1..]);
                    return self.resolve(from, &p, depth + 1);
                } else {
                    return None;
                }
            }
        };
        for (i, s) in rest.iter().enumerate() {
            let m = self.modules.get(&cur)?;
            if m.children.contains(s) {
                cur.push(s.clone());
                if !self.modules.contains_key(&cur) {
                    return None; // a module without a file here (e.g. #[path]): not followed
                }
                continue;
            }
            if m.items.contains(s) {
                return Some(Target::Item(cur));
            }
            if let Some(b) = m.bindings.get(s).filter(|b| b.public) {
                let mut p = b.path.clone();
                p.extend_from_slice(&rest[i + 1..]);
                return self.resolve(&cur, &p, depth + 1);
            }
            for g in m.globs.iter().filter(|g| g.public) {
                let mut p = g.path.clone();
                p.extend_from_slice(&rest[i..]);
                if let Some(t) = self.resolve(&cur, &p, depth + 1) {
                    return Some(t);
                }
            }
            // Not found (a variant of a re-exported enum, an item made by a macro): the
            // module that was reached.
            return Some(Target::Item(cur));
        }
        Some(Target::Module(cur))
    }

    /// Dependency edges: from module → to module → the first line that names it.
    fn edges(&self) -> BTreeMap<ModPath, BTreeMap<ModPath, usize>> {
        let mut e: BTreeMap<ModPath, BTreeMap<ModPath, usize>> = BTreeMap::new();
        for (mp, m) in &self.modules {
            let mut add = |to: ModPath, line: usize| {
                if &to != mp {
                    let l = e.entry(mp.clone()).or_default().entry(to).or_insert(line);
                    *l = (*l).min(line);
                }
            };
            for b in m.bindings.values().filter(|b| !b.public) {
                if let Some(Target::Item(t)) = self.resolve(mp, &b.path, 0) {
                    add(t, b.line);
                }
            }
            for g in m.globs.iter().filter(|g| !g.public) {
                if let Some(Target::Module(t) | Target::Item(t)) = self.resolve(mp, &g.path, 0) {
                    add(t, g.line);
                }
            }
            for (segs, line) in &m.code_paths {
                if let Some(Target::Item(t) | Target::Module(t)) = self.resolve(mp, segs, 0) {
                    add(t, *line);
                }
            }
        }
        e
    }

    /// Every import cycle: for each group of modules that reach each other, a shortest
    /// cycle through each member (each cycle once), as a chain of `file:line (module)`
    /// steps that returns to its start.
    fn cycles(&self) -> Vec<String> {
        let edges = self.edges();
        let nodes: Vec<&ModPath> = self.modules.keys().collect();
        let reach = |from: &ModPath| -> BTreeSet<ModPath> {
            let mut seen = BTreeSet::new();
            let mut stack = vec![from.clone()];
            while let Some(n) = stack.pop() {
                for t in edges.get(&n).into_iter().flat_map(|m| m.keys()) {
                    if seen.insert(t.clone()) {
                        stack.push(t.clone());
                    }
                }
            }
            seen
        };
        let reachable: BTreeMap<&ModPath, BTreeSet<ModPath>> =
            nodes.iter().map(|n| (*n, reach(n))).collect();
        let mut done = BTreeSet::new();
        let mut out = Vec::new();
        for n in &nodes {
            if done.contains(*n) || !reachable[n].contains(*n) {
                continue;
            }
            let scc: BTreeSet<ModPath> = nodes
                .iter()
                .filter(|m| reachable[n].contains(**m) && reachable[*m].contains(*n))
                .map(|m| (*m).clone())
                .collect();
            done.extend(scc.iter().cloned());
            // A shortest cycle through every member, each cycle once.
            let mut seen: BTreeSet<BTreeSet<ModPath>> = BTreeSet::new();
            for m in &scc {
                let cycle = Self::shortest_cycle(m, &edges, &scc);
                if seen.insert(cycle.iter().cloned().collect()) {
                    out.push(self.show_chain(&cycle, &edges));
                }
            }
        }
        out
    }

    /// A shortest cycle through `start` inside `scc` (breadth first): the modules from
    /// `start` back to `start`.
    fn shortest_cycle(
        start: &ModPath,
        edges: &BTreeMap<ModPath, BTreeMap<ModPath, usize>>,
        scc: &BTreeSet<ModPath>,
    ) -> Vec<ModPath> {
        let mut prev: BTreeMap<ModPath, ModPath> = BTreeMap::new();
        let mut queue = std::collections::VecDeque::from([start.clone()]);
        let mut found = None;
        'bfs: while let Some(n) = queue.pop_front() {
            for t in edges.get(&n).into_iter().flat_map(|m| m.keys()) {
                if !scc.contains(t) {
                    continue;
                }
                if t == start {
                    found = Some(n.clone());
                    break 'bfs;
                }
                if !prev.contains_key(t) {
                    prev.insert(t.clone(), n.clone());
                    queue.push_back(t.clone());
                }
            }
        }
        let mut path = vec![found.expect("invariant: start is on a cycle")];
        while path.last() != Some(start) {
            let p = prev[path.last().expect("non-empty")].clone();
            path.push(p);
        }
        path.reverse();
        path.push(start.clone());
        path
    }

    /// `file:line (module) -> … -> file (module)`, each line the first that names the next.
    fn show_chain(
        &self,
        path: &[ModPath],
        edges: &BTreeMap<ModPath, BTreeMap<ModPath, usize>>,
    ) -> String {
        let name = |m: &ModPath| {
            let module = if m.is_empty() {
                "crate".to_string()
            } else {
                m.join("::")
            };
            (self.modules[m].file.clone(), module)
        };
        let mut s = String::new();
        for w in path.windows(2) {
            let (file, module) = name(&w[0]);
            let line = edges[&w[0]][&w[1]];
            s.push_str(&format!("{file}:{line} ({module}) -> "));
        }
        let (file, module) = name(&path[path.len() - 1]);
        s.push_str(&format!("{file} ({module})"));
        s
    }
}

#[test]
fn no_import_cycle_between_the_modules_of_a_crate() {
    let mut found = Vec::new();
    let mut modules = 0;
    for src in crate_src_dirs() {
        let g = Graph::new(&crate_sources(&src)).unwrap_or_else(|e| panic!("{e}"));
        modules += g.modules.len();
        found.extend(g.cycles());
    }
    assert!(modules > 20, "only {modules} modules found");
    assert!(
        found.is_empty(),
        "import cycles (file:line of the use -> the module it uses):\n  {}",
        found.join("\n  ")
    );
}

fn toy(files: &[(&str, &str)]) -> Graph {
    let owned: Vec<(String, String, String)> = files
        .iter()
        .map(|(p, s)| (p.to_string(), format!("src/{p}"), s.to_string()))
        .collect();
    Graph::new(&owned).expect("toy crate parses")
}

#[test]
fn cycle_finder_reports_the_chain_of_files() {
    // a -> b (grouped use) -> c (qualified path in code) -> a (use through a re-export).
    let g = toy(&[
        ("lib.rs", "mod a; mod b; mod c; pub use a::A;"),
        ("a.rs", "use crate::{b::B, c as _};\npub struct A;"),
        ("b.rs", "pub struct B;\nfn f() { crate::c::g(); }"),
        ("c.rs", "use crate::A;\npub fn g() {}"),
    ]);
    assert_eq!(
        g.cycles(),
        ["src/a.rs:1 (a) -> src/b.rs:2 (b) -> src/c.rs:1 (c) -> src/a.rs (a)"]
    );
    // super:: in a child, a path in a macro, and a module imported then used by path.
    let g = toy(&[
        ("lib.rs", "mod m;"),
        (
            "m/mod.rs",
            "mod k;\npub struct T;\nfn f() { let _ = format!(\"{}\", k::g()); }",
        ),
        ("m/k.rs", "use super::T;\npub fn g() -> u8 { 0 }"),
    ]);
    assert_eq!(
        g.cycles(),
        ["src/m/mod.rs:3 (m) -> src/m/k.rs:1 (m::k) -> src/m/mod.rs (m)"]
    );
}

#[test]
fn cycle_finder_accepts_facades_tests_and_one_way_uses() {
    let g = toy(&[
        // lib.rs re-exports everything and everyone imports through it: no cycle.
        (
            "lib.rs",
            "pub mod a; pub mod b; pub use a::A; pub use b::B;",
        ),
        ("a.rs", "use crate::B;\npub struct A(B);"),
        // b's test module uses a, which uses b: the tests are a module of their own.
        (
            "b.rs",
            "pub struct B;\n#[cfg(test)]\nmod tests { use super::*; use crate::A; }",
        ),
        // A module imported and used by a qualified path, and a renamed import.
        (
            "c.rs",
            "use crate::a;\nuse crate::b::B as Bee;\nfn f(_: a::A, _: Bee) {}",
        ),
    ]);
    assert_eq!(g.cycles(), Vec::<String>::new());
    let e = g.edges();
    let m = |s: &str| -> ModPath {
        s.split("::")
            .filter(|x| !x.is_empty())
            .map(String::from)
            .collect()
    };
    let deps = |from: &str| -> Vec<ModPath> {
        e.get(&m(from))
            .map(|t| t.keys().cloned().collect())
            .unwrap_or_default()
    };
    assert_eq!(deps("a"), [m("b")]);
    assert_eq!(deps("b::tests"), [m("a"), m("b")]);
    assert_eq!(deps("c"), [m("a"), m("b")]);
    assert_eq!(deps(""), Vec::<ModPath>::new());
}

// ---------------------------------------------------------------------------------------
// Paths outside the repository
// ---------------------------------------------------------------------------------------

/// Text that names something outside the repository. Built from pieces so that this file
/// does not contain them itself.
fn outside_patterns() -> Vec<String> {
    vec![
        ["..", "/shared"].concat(),
        ["SPEC", " "].concat(),
        ["example", ".invalid"].concat(),
        ["/wo", "rk/"].concat(),
        ["closing", " note"].concat(),
    ]
}

/// Whether a line refers to an issue of the tracker by number (the word followed by a
/// number): the tracker is not part of the repository, so its reader cannot follow it.
fn names_an_issue(line: &str) -> bool {
    let lower = line.to_lowercase();
    let word = ["iss", "ue "].concat();
    lower.match_indices(word.as_str()).any(|(i, w)| {
        lower[i + w.len()..]
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_digit())
    })
}

/// (line, pattern) of every occurrence of a pattern in `text`.
fn outside_mentions(text: &str, patterns: &[String]) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate() {
        for p in patterns {
            if l.contains(p.as_str()) {
                out.push((i + 1, p.clone()));
            }
        }
        if names_an_issue(l) {
            out.push((i + 1, "an issue number".to_string()));
        }
    }
    out
}

/// The tracked files (`git ls-files`), or every file but `target/` and `.git/` when the
/// checkout has no git.
fn tracked_files() -> Vec<PathBuf> {
    let root = repo_root();
    let git = std::process::Command::new("git")
        .arg("ls-files")
        .arg("-z")
        .current_dir(&root)
        .output();
    if let Some(o) = git
        .ok()
        .filter(|o| o.status.success() && !o.stdout.is_empty())
    {
        return o
            .stdout
            .split(|&b| b == 0)
            .filter(|s| !s.is_empty())
            .map(|s| root.join(String::from_utf8_lossy(s).as_ref()))
            .filter(|p| p.is_file())
            .collect();
    }
    let mut out = Vec::new();
    let mut stack = vec![root.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            let name = e.file_name();
            if p.is_dir() {
                if name != "target" && name != ".git" {
                    stack.push(p);
                }
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn no_tracked_file_names_a_path_outside_the_repository() {
    let root = repo_root();
    let patterns = outside_patterns();
    let files = tracked_files();
    assert!(files.len() > 50, "only {} files found", files.len());
    let mut offenders = Vec::new();
    for f in files {
        let Ok(text) = std::fs::read_to_string(&f) else {
            continue; // not UTF-8 text
        };
        let shown = f.strip_prefix(&root).unwrap_or(&f).display().to_string();
        for (line, p) in outside_mentions(&text, &patterns) {
            offenders.push(format!("{shown}:{line}: `{p}`"));
        }
    }
    assert!(
        offenders.is_empty(),
        "{} mentions of a path outside the repository (cite docs/ instead):\n  {}",
        offenders.len(),
        offenders.join("\n  ")
    );
}

#[test]
fn outside_mentions_are_found_with_their_lines() {
    let p = outside_patterns();
    let text = format!("ok\nsee {}\nfine\n{}x and {}\n", p[0], p[1], p[3]);
    assert_eq!(
        outside_mentions(&text, &p),
        [(2, p[0].clone()), (4, p[1].clone()), (4, p[3].clone())]
    );
    assert!(outside_mentions("docs/physics.md §4.2", &p).is_empty());
    let numbered = ["fixed in Iss", "ue 12 and iss", "ue 3"].concat();
    assert_eq!(
        outside_mentions(&numbered, &p),
        [(1, "an issue number".to_string())]
    );
    assert!(outside_mentions("no open issues; the issue is a fold", &p).is_empty());
}
