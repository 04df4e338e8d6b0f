//! The house rules of docs/ARCHITECTURE.md, checked from the source so the house stays that way:
//! - the top-level modules are floors, and a module uses only modules on a lower floor (no upward
//!   import, hence no cycle between them);
//! - inside a folder the files use each other without cycles; a parent's declarations and re-exports
//!   of its own children (the `mod.rs` facade) are the one exception, and `dataset/mod.rs` is nothing
//!   but that facade.
//!
//! Every `crate::…`, `super::…`, `self::…` and child-module path in `src/` is read with syn (in `use`
//! trees, types, expressions and macro bodies), resolved through re-exports, and mapped to the file that
//! defines it. Failures name file:line and the rule.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use proc_macro2::{TokenStream, TokenTree};
use syn::visit::Visit;

/// The floors, top to bottom: a module may use only modules on a strictly lower floor.
const FLOORS: &[&[&str]] = &[
    &["app"],
    &["review"],
    &["recorder", "ui"],
    &["runtime"],
    &["robot"],
    &["input"],
    &["keymap"],
    &["teleop"],
    &["kinematics"],
    &["dataset"],
    &["config", "cli"],
];

/// Modules that only the listed ones may use: the clap types belong to the binary's edge.
const ONLY_USED_BY: &[(&str, &[&str])] = &[("cli", &["app"])];

/// Folders whose `mod.rs` may hold only module declarations and re-exports.
const PURE_FACADES: &[&str] = &["dataset"];

type ModPath = Vec<String>;

fn floor_of(top: &str) -> Option<usize> {
    // Higher number = higher floor.
    FLOORS
        .iter()
        .position(|floor| floor.contains(&top))
        .map(|i| FLOORS.len() - i)
}

fn show(m: &[String]) -> String {
    if m.is_empty() {
        "crate".into()
    } else {
        m.join("::")
    }
}

/// One parsed source file.
struct SourceFile {
    module: ModPath,
    path: PathBuf,
    ast: syn::File,
}

/// The module path of a file below `src/` (None for the binary's `main.rs`).
fn module_of(src: &Path, file: &Path) -> Option<ModPath> {
    let rel = file.strip_prefix(src).ok()?;
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    let last = parts.pop()?;
    let stem = last.strip_suffix(".rs")?;
    match (parts.is_empty(), stem) {
        (true, "main") => None,
        (true, "lib") => Some(Vec::new()),
        (_, "mod") => Some(parts),
        _ => {
            parts.push(stem.to_string());
            Some(parts)
        }
    }
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("read {}: {e}", dir.display()))
        .map(|e| e.expect("dir entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn parse_tree(src: &Path) -> Result<Vec<SourceFile>, Vec<String>> {
    let mut paths = Vec::new();
    rust_files(src, &mut paths);
    let mut files = Vec::new();
    let mut errors = Vec::new();
    for path in paths {
        let Some(module) = module_of(src, &path) else {
            continue;
        };
        let text = std::fs::read_to_string(&path).expect("read source");
        match syn::parse_file(&text) {
            Ok(ast) => files.push(SourceFile { module, path, ast }),
            Err(e) => errors.push(format!("{}: cannot parse: {e}", path.display())),
        }
    }
    if errors.is_empty() {
        Ok(files)
    } else {
        Err(errors)
    }
}

/// Flattens a `use` tree into (name it binds, path segments).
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
            let mut path = prefix.clone();
            let bound = if name == "self" {
                prefix.last().cloned().unwrap_or_default()
            } else {
                path.push(name.clone());
                name
            };
            out.push((bound, path));
        }
        syn::UseTree::Rename(r) => {
            let mut path = prefix.clone();
            if r.ident != "self" {
                path.push(r.ident.to_string());
            }
            out.push((r.rename.to_string(), path));
        }
        syn::UseTree::Glob(_) => out.push(("*".into(), prefix.clone())),
        syn::UseTree::Group(g) => {
            for t in &g.items {
                flatten_use(t, prefix, out);
            }
        }
    }
}

/// The crate's module tree and its re-exports.
struct Tree {
    modules: BTreeSet<ModPath>,
    /// module → exported name → absolute path it stands for.
    reexports: BTreeMap<ModPath, BTreeMap<String, ModPath>>,
}

impl Tree {
    /// A path as written in module `cur` → an absolute path below the crate root, or None when it
    /// names something outside the crate (std, a dependency, a local item).
    fn absolute(&self, cur: &[String], segs: &[String]) -> Option<ModPath> {
        let first = segs.first()?;
        let (mut base, rest): (ModPath, &[String]) = match first.as_str() {
            "crate" => (Vec::new(), &segs[1..]),
            "self" => (cur.to_vec(), &segs[1..]),
            "super" => {
                let mut base = cur.to_vec();
                let mut i = 0;
                while segs.get(i).is_some_and(|s| s == "super") {
                    base.pop();
                    i += 1;
                }
                (base, &segs[i..])
            }
            child => {
                let mut m = cur.to_vec();
                m.push(child.to_string());
                if !self.modules.contains(&m) {
                    return None;
                }
                (cur.to_vec(), segs)
            }
        };
        base.extend(rest.iter().cloned());
        Some(base)
    }

    /// The file module that defines what an absolute path names, following re-exports.
    fn defining_module(&self, path: &[String]) -> ModPath {
        let mut path = path.to_vec();
        for _ in 0..16 {
            let module = (0..=path.len())
                .rev()
                .map(|n| path[..n].to_vec())
                .find(|p| self.modules.contains(p))
                .unwrap_or_default();
            let Some(next) = path.get(module.len()) else {
                return module;
            };
            match self.reexports.get(&module).and_then(|r| r.get(next)) {
                Some(target) if target.as_slice() != &path[..module.len() + 1] => {
                    let mut redirected = target.clone();
                    redirected.extend(path[module.len() + 1..].iter().cloned());
                    path = redirected;
                }
                _ => return module,
            }
        }
        path
    }
}

fn is_exported(vis: &syn::Visibility) -> bool {
    !matches!(vis, syn::Visibility::Inherited)
}

fn build_tree(files: &[SourceFile]) -> Tree {
    let modules: BTreeSet<ModPath> = files.iter().map(|f| f.module.clone()).collect();
    let mut tree = Tree {
        modules,
        reexports: BTreeMap::new(),
    };
    for f in files {
        let mut map = BTreeMap::new();
        for item in &f.ast.items {
            if let syn::Item::Use(u) = item {
                if !is_exported(&u.vis) {
                    continue;
                }
                let mut flat = Vec::new();
                flatten_use(&u.tree, &mut Vec::new(), &mut flat);
                for (name, segs) in flat {
                    if name == "*" {
                        continue;
                    }
                    if let Some(abs) = tree.absolute(&f.module, &segs) {
                        map.insert(name, abs);
                    }
                }
            }
        }
        tree.reexports.insert(f.module.clone(), map);
    }
    tree
}

/// A reference from one file to a path, with its line.
struct Reference {
    segs: Vec<String>,
    /// The module the path is written in (the file's module plus inline `mod` blocks).
    scope: ModPath,
    line: usize,
}

struct Collector {
    scope: ModPath,
    refs: Vec<Reference>,
}

impl Collector {
    fn push(&mut self, segs: Vec<String>, line: usize) {
        self.refs.push(Reference {
            segs,
            scope: self.scope.clone(),
            line,
        });
    }

    /// `crate :: a :: b` (and `super`/`self`) sequences inside macro bodies, which syn leaves as tokens.
    fn scan_tokens(&mut self, tokens: TokenStream) {
        let toks: Vec<TokenTree> = tokens.into_iter().collect();
        let mut i = 0;
        while i < toks.len() {
            match &toks[i] {
                TokenTree::Group(g) => self.scan_tokens(g.stream()),
                TokenTree::Ident(id) if id == "crate" || id == "super" => {
                    let line = id.span().start().line;
                    let mut segs = vec![id.to_string()];
                    let mut j = i + 1;
                    while j + 2 < toks.len() + 1 {
                        let colons = matches!(
                            (&toks.get(j), &toks.get(j + 1)),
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
                        self.push(segs, line);
                    }
                    i = j;
                    continue;
                }
                _ => {}
            }
            i += 1;
        }
    }
}

impl<'ast> Visit<'ast> for Collector {
    fn visit_item_use(&mut self, u: &'ast syn::ItemUse) {
        let line = u.use_token.span.start().line;
        let mut flat = Vec::new();
        flatten_use(&u.tree, &mut Vec::new(), &mut flat);
        for (_, segs) in flat {
            self.push(segs, line);
        }
    }

    fn visit_path(&mut self, p: &'ast syn::Path) {
        if p.leading_colon.is_none() {
            let segs: Vec<String> = p.segments.iter().map(|s| s.ident.to_string()).collect();
            let line = p
                .segments
                .first()
                .map(|s| s.ident.span().start().line)
                .unwrap_or(0);
            self.push(segs, line);
        }
        syn::visit::visit_path(self, p);
    }

    fn visit_macro(&mut self, m: &'ast syn::Macro) {
        self.scan_tokens(m.tokens.clone());
        syn::visit::visit_macro(self, m);
    }

    fn visit_item_mod(&mut self, m: &'ast syn::ItemMod) {
        if m.content.is_some() {
            self.scope.push(m.ident.to_string());
            syn::visit::visit_item_mod(self, m);
            self.scope.pop();
        }
    }
}

/// Every rule, over the tree rooted at `src`: the problems found, one line each.
fn check(src: &Path) -> Vec<String> {
    let files = match parse_tree(src) {
        Ok(files) => files,
        Err(errors) => return errors,
    };
    let tree = build_tree(&files);
    let mut problems = Vec::new();
    // Edges inside each top-level module: from file module to file module, with one place each.
    let mut edges: BTreeMap<(ModPath, ModPath), String> = BTreeMap::new();

    for f in &files {
        let shown = f.path.display();
        if let Some(top) = f.module.first() {
            if floor_of(top).is_none() {
                problems.push(format!(
                    "{shown}: module `{top}` is on no floor: add it to FLOORS in tests/suite/layering.rs and to docs/ARCHITECTURE.md"
                ));
            }
        }
        if PURE_FACADES
            .iter()
            .any(|p| f.module.len() == 1 && f.module[0] == *p)
        {
            for item in &f.ast.items {
                if !matches!(item, syn::Item::Mod(_) | syn::Item::Use(_)) {
                    let line = syn::spanned::Spanned::span(item).start().line;
                    problems.push(format!(
                        "{shown}:{line}: `{}` is a facade: only `mod` and `use` items belong here; move this item into a file of its own",
                        show(&f.module)
                    ));
                }
            }
        }
        let mut collector = Collector {
            scope: f.module.clone(),
            refs: Vec::new(),
        };
        collector.visit_file(&f.ast);
        for r in collector.refs {
            let Some(abs) = tree.absolute(&r.scope, &r.segs) else {
                continue;
            };
            let target = tree.defining_module(&abs);
            let (Some(from_top), Some(to_top)) = (f.module.first(), target.first()) else {
                continue; // lib.rs, or a path naming the crate root itself
            };
            let place = format!("{shown}:{}", r.line);
            if let Some((_, users)) = ONLY_USED_BY.iter().find(|(m, _)| m == to_top) {
                if from_top != to_top && !users.contains(&from_top.as_str()) {
                    problems.push(format!(
                        "{place}: `{}` uses `{}`: only {} may use `{to_top}` (see ONLY_USED_BY)",
                        show(&f.module),
                        show(&abs),
                        users.join(", "),
                    ));
                    continue;
                }
            }
            if from_top != to_top {
                let (Some(a), Some(b)) = (floor_of(from_top), floor_of(to_top)) else {
                    continue; // reported above
                };
                if a <= b {
                    problems.push(format!(
                        "{place}: `{}` uses `{}` ({}): `{from_top}` may only use modules on a lower floor (see FLOORS)",
                        show(&f.module),
                        show(&abs),
                        if a == b { "same floor" } else { "upward" },
                    ));
                }
            } else if target != f.module && !target.starts_with(&f.module) {
                // A parent naming its own children is the facade; everything else is an edge.
                edges.entry((f.module.clone(), target)).or_insert(place);
            }
        }
    }

    for (members, cycle) in cycles(&edges) {
        let mut text = format!(
            "import cycle among {{{}}}, e.g. {}",
            members
                .iter()
                .map(|m| show(m))
                .collect::<Vec<_>>()
                .join(", "),
            cycle
                .iter()
                .map(|m| show(m))
                .collect::<Vec<_>>()
                .join(" → ")
        );
        for w in cycle.windows(2) {
            if let Some(place) = edges.get(&(w[0].clone(), w[1].clone())) {
                text.push_str(&format!(
                    "\n    {} → {} at {place}",
                    show(&w[0]),
                    show(&w[1])
                ));
            }
        }
        problems.push(text);
    }
    problems
}

/// The cycles of a directed graph: each strongly connected component with more than one node, with one
/// closed walk through it (Tarjan's algorithm; the graphs here have tens of nodes).
fn cycles(edges: &BTreeMap<(ModPath, ModPath), String>) -> Vec<(Vec<ModPath>, Vec<ModPath>)> {
    let mut adj: BTreeMap<&ModPath, Vec<&ModPath>> = BTreeMap::new();
    for (a, b) in edges.keys() {
        adj.entry(a).or_default().push(b);
        adj.entry(b).or_default();
    }
    struct State<'a> {
        index: BTreeMap<&'a ModPath, usize>,
        low: BTreeMap<&'a ModPath, usize>,
        stack: Vec<&'a ModPath>,
        on: BTreeSet<&'a ModPath>,
        sccs: Vec<Vec<&'a ModPath>>,
    }
    fn strong<'a>(
        v: &'a ModPath,
        adj: &BTreeMap<&'a ModPath, Vec<&'a ModPath>>,
        s: &mut State<'a>,
    ) {
        let i = s.index.len();
        s.index.insert(v, i);
        s.low.insert(v, i);
        s.stack.push(v);
        s.on.insert(v);
        for &w in &adj[v] {
            if !s.index.contains_key(w) {
                strong(w, adj, s);
                let lw = s.low[w];
                let lv = s.low.get_mut(v).expect("visited");
                *lv = (*lv).min(lw);
            } else if s.on.contains(w) {
                let iw = s.index[w];
                let lv = s.low.get_mut(v).expect("visited");
                *lv = (*lv).min(iw);
            }
        }
        if s.low[v] == s.index[v] {
            let mut scc = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on.remove(w);
                scc.push(w);
                if w == v {
                    break;
                }
            }
            s.sccs.push(scc);
        }
    }
    let mut s = State {
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        sccs: Vec::new(),
    };
    for v in adj.keys().copied().collect::<Vec<_>>() {
        if !s.index.contains_key(v) {
            strong(v, &adj, &mut s);
        }
    }
    let mut out = Vec::new();
    for scc in s.sccs.into_iter().filter(|c| c.len() > 1) {
        // Walk from the smallest node along edges inside the component until a node repeats.
        let members: BTreeSet<&ModPath> = scc.iter().copied().collect();
        let start = *members.iter().next().expect("non-empty");
        let mut walk = vec![start];
        let mut seen = BTreeSet::from([start]);
        loop {
            let here = *walk.last().expect("non-empty");
            let next = adj[here]
                .iter()
                .copied()
                .find(|w| members.contains(w))
                .expect("a node of a cycle has an edge inside it");
            walk.push(next);
            if !seen.insert(next) {
                let first = walk.iter().position(|w| *w == next).expect("seen");
                out.push((
                    members.iter().map(|m| (*m).clone()).collect(),
                    walk[first..].iter().map(|m| (*m).clone()).collect(),
                ));
                break;
            }
        }
    }
    out
}

#[test]
fn the_source_keeps_the_floors_and_has_no_cycles() {
    // UNTETHER_LAYERING_SRC points the check at another tree (e.g. an old checkout, to see it fail).
    let src = std::env::var_os("UNTETHER_LAYERING_SRC")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("src"));
    let problems = check(&src);
    assert!(
        problems.is_empty(),
        "{} layering problem(s) in src/ (rules: tests/suite/layering.rs, docs/ARCHITECTURE.md):\n{}",
        problems.len(),
        problems.join("\n")
    );
}

/// The checker itself can fail: a small tree with each kind of defect.
#[test]
fn the_checker_finds_upward_imports_cycles_and_impure_facades() {
    let dir = tempfile::tempdir().expect("temp dir");
    let src = dir.path();
    let write = |rel: &str, text: &str| {
        let p = src.join(rel);
        std::fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
        std::fs::write(p, text).expect("write");
    };
    write(
        "lib.rs",
        "pub mod kinematics; pub mod ui; pub mod dataset; pub mod teleop; pub mod cli; pub mod app;",
    );
    write("cli.rs", "pub struct Args;");
    write("app/mod.rs", "pub fn run(_: crate::cli::Args) {}");
    // Downward, but the clap types are the edge's alone.
    write("kinematics/jsonl.rs", "use crate::cli::Args;");
    write("main.rs", "fn main() { untether::ui::run(); }");
    write("ui/mod.rs", "pub fn run() { crate::kinematics::fk(); }");
    // Upward, in a fully qualified expression path.
    write(
        "kinematics/mod.rs",
        "mod jsonl; pub fn fk() { let _ = crate::ui::run; }",
    );
    // Upward, hidden in a macro body.
    write(
        "teleop/mod.rs",
        "pub fn step() { println!(\"{:?}\", crate::ui::run as fn()); }",
    );
    // A cycle between two files of a folder, one edge through the facade's re-export.
    write(
        "dataset/mod.rs",
        "mod a; mod b; pub use a::Alpha; pub fn helper() {}",
    );
    write(
        "dataset/a.rs",
        "use super::b::Beta; pub struct Alpha(Beta);",
    );
    write("dataset/b.rs", "pub struct Beta; fn f(_: super::Alpha) {}");
    let problems = check(src);
    let all = problems.join("\n");
    assert!(
        all.contains("kinematics/mod.rs:1: `kinematics` uses `ui::run` (upward)"),
        "{all}"
    );
    assert!(
        all.contains("teleop/mod.rs:1: `teleop` uses `ui::run` (upward)"),
        "{all}"
    );
    assert!(
        all.contains("import cycle among {dataset::a, dataset::b}, e.g. dataset::a → dataset::b → dataset::a"),
        "{all}"
    );
    assert!(
        all.contains("dataset/mod.rs:1: `dataset` is a facade"),
        "{all}"
    );
    assert!(
        all.contains(
            "kinematics/jsonl.rs:1: `kinematics::jsonl` uses `cli::Args`: only app may use `cli`"
        ),
        "{all}"
    );
    // What is allowed stays allowed: ui → kinematics (downward), app → cli, the facade's re-export.
    assert!(!all.contains("`ui` uses"), "{all}");
    assert!(!all.contains("`app` uses"), "{all}");
    assert_eq!(problems.len(), 5, "{all}");
}
