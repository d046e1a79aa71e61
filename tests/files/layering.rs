//! The library's dependencies point one way: every `crate::` path in a file of `src/` names its
//! own module or a module below it in the ladder ARCHITECTURE.md writes down (the line starting
//! `layers:`), and no import cycle runs through files of more than one folder. An upward import
//! fails here with both files named.

use crate::common::harness::{cpu, Test};

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The crate's root folder.
fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The ladder, top first, from ARCHITECTURE.md's `layers:` line (`a > b > c`).
fn ladder() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("ARCHITECTURE.md")).unwrap();
    let line = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("layers:"))
        .expect("ARCHITECTURE.md has a `layers:` line");
    line.split('>').map(|s| s.trim().to_string()).collect()
}

/// Every `.rs` file under `dir`.
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// `src` without comments, string and character literals (an import named in a doc comment or
/// a message is not an import).
fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    while i < b.len() {
        if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i..].starts_with(b"/*") {
            let mut depth = 0;
            while i < b.len() {
                if b[i..].starts_with(b"/*") {
                    depth += 1;
                    i += 2;
                } else if b[i..].starts_with(b"*/") {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
        } else if b[i] == b'r' && b.get(i + 1).is_some_and(|&c| c == b'"' || c == b'#') {
            // A raw string: r"..." or r#"..."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&b'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&b'"') {
                out.push(b[i] as char);
                i += 1;
                continue;
            }
            j += 1;
            let close: Vec<u8> = std::iter::once(b'"')
                .chain(std::iter::repeat_n(b'#', hashes))
                .collect();
            while j < b.len() && !b[j..].starts_with(&close) {
                j += 1;
            }
            i = j + close.len();
        } else if b[i] == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
        } else if b[i] == b'\'' && b.get(i + 2) == Some(&b'\'') {
            i += 3;
        } else if b[i] == b'\'' && b.get(i + 1) == Some(&b'\\') {
            i += 2;
            while i < b.len() && b[i] != b'\'' {
                i += 1;
            }
            i += 1;
        } else {
            out.push(b[i] as char);
            i += 1;
        }
    }
    out
}

/// The module paths after every `crate::` in `code`, groups expanded:
/// `crate::gpu::{GpuContext, bricks::X}` gives `gpu::GpuContext` and `gpu::bricks::X`.
fn crate_paths(code: &str) -> Vec<Vec<String>> {
    let ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
    let mut out = Vec::new();
    for (at, _) in code.match_indices("crate::") {
        if at > 0 && code[..at].chars().last().is_some_and(ident) {
            continue;
        }
        tree(&code[at + "crate::".len()..], Vec::new(), &mut out);
    }
    out
}

/// The paths of a use tree starting at `s` (after `prefix::`), into `out`; returns how much of
/// `s` it spans.
fn tree(s: &str, prefix: Vec<String>, out: &mut Vec<Vec<String>>) -> usize {
    let ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
    let s_len = s.len();
    let mut rest = s.trim_start();
    let mut path = prefix;
    loop {
        if let Some(group) = rest.strip_prefix('{') {
            // Items separated by commas, each a tree of its own.
            let mut g = group;
            loop {
                g = g.trim_start();
                if let Some(after) = g.strip_prefix('}') {
                    rest = after;
                    break;
                }
                if g.is_empty() {
                    rest = g;
                    break;
                }
                let used = tree(g, path.clone(), out);
                g = g[used..].trim_start();
                g = g.strip_prefix(',').unwrap_or(g);
            }
            return s_len - rest.len();
        }
        let name: String = rest.chars().take_while(|&c| ident(c)).collect();
        if name.is_empty() {
            break;
        }
        rest = &rest[name.len()..];
        path.push(name);
        match rest.strip_prefix("::") {
            Some(t) => rest = t,
            None => break,
        }
    }
    // `as alias` is not a path segment.
    if let Some(t) = rest.trim_start().strip_prefix("as ") {
        let alias: String = t.trim_start().chars().take_while(|&c| ident(c)).collect();
        rest = &t.trim_start()[alias.len()..];
    }
    if !path.is_empty() {
        out.push(path);
    }
    s_len - rest.len()
}

/// A library file's module path from `src/` (`src/gpu/mod.rs` is `["gpu"]`).
fn module_of(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().unwrap();
    let stem = last.trim_end_matches(".rs");
    if stem != "mod" && stem != "lib" && stem != "main" {
        parts.push(stem.to_string());
    }
    parts
}

/// What a crate's `src/` holds: each file's module path and the paths it imports.
struct Crate {
    /// Per file (relative to its root), its module path and the `crate::` paths in it.
    files: BTreeMap<PathBuf, (Vec<String>, Vec<Vec<String>>)>,
}

impl Crate {
    fn read(dir: &Path) -> Crate {
        let mut paths = Vec::new();
        rust_files(dir, &mut paths);
        let mut files = BTreeMap::new();
        for p in paths {
            let rel = p.strip_prefix(dir).unwrap().to_path_buf();
            let code = code_only(&std::fs::read_to_string(&p).unwrap());
            files.insert(rel.clone(), (module_of(&rel), crate_paths(&code)));
        }
        Crate { files }
    }

    /// The file a module path lands in: the longest prefix that is a file's module.
    fn file_of(&self, path: &[String]) -> Option<&PathBuf> {
        (1..=path.len()).rev().find_map(|n| {
            self.files
                .iter()
                .find(|(_, (m, _))| m.as_slice() == &path[..n])
                .map(|(f, _)| f)
        })
    }

    /// Files importing files, by `crate::` paths.
    fn edges(&self) -> BTreeMap<&PathBuf, BTreeSet<&PathBuf>> {
        let mut g: BTreeMap<&PathBuf, BTreeSet<&PathBuf>> = BTreeMap::new();
        for (f, (_, imports)) in &self.files {
            let e = g.entry(f).or_default();
            for path in imports {
                if let Some(to) = self.file_of(path).filter(|&t| t != f) {
                    e.insert(to);
                }
            }
        }
        g
    }
}

/// Strongly connected components of more than one file (Tarjan).
fn cycles<'a>(g: &BTreeMap<&'a PathBuf, BTreeSet<&'a PathBuf>>) -> Vec<Vec<&'a PathBuf>> {
    struct T<'a, 'g> {
        g: &'g BTreeMap<&'a PathBuf, BTreeSet<&'a PathBuf>>,
        index: BTreeMap<&'a PathBuf, usize>,
        low: BTreeMap<&'a PathBuf, usize>,
        stack: Vec<&'a PathBuf>,
        on: BTreeSet<&'a PathBuf>,
        out: Vec<Vec<&'a PathBuf>>,
    }
    fn visit<'a>(t: &mut T<'a, '_>, v: &'a PathBuf) {
        let n = t.index.len();
        t.index.insert(v, n);
        t.low.insert(v, n);
        t.stack.push(v);
        t.on.insert(v);
        for &w in t.g.get(v).into_iter().flatten() {
            if !t.index.contains_key(w) {
                visit(t, w);
                let lw = t.low[w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if t.on.contains(w) {
                let iw = t.index[w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if t.low[v] == t.index[v] {
            let mut c = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on.remove(w);
                c.push(w);
                if w == v {
                    break;
                }
            }
            if c.len() > 1 {
                t.out.push(c);
            }
        }
    }
    let mut t = T {
        g,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for &v in g.keys() {
        if !t.index.contains_key(v) {
            visit(&mut t, v);
        }
    }
    t.out
}

/// Every `crate::` import of a library file names its own top-level module or one below it.
fn imports_point_down_the_ladder() {
    let ladder = ladder();
    let lib = Crate::read(&root().join("src"));
    let rank = |m: &str| ladder.iter().position(|l| l == m);
    let mut upward = Vec::new();
    for (file, (module, imports)) in &lib.files {
        let Some(top) = module.first() else {
            continue; // lib.rs: the crate root re-exports
        };
        if top == "bin" {
            continue; // the command line: its own crate, on top
        }
        let Some(mine) = rank(top) else {
            panic!(
                "{}: module {top} is not in ARCHITECTURE.md's layers {ladder:?}",
                file.display()
            );
        };
        for path in imports {
            let target = &path[0];
            if target == top {
                continue;
            }
            // A crate-root item (`crate::Result`) is the root's re-export: the defining
            // module is below everything that may use it, or the ladder check catches it there.
            let Some(theirs) = rank(target) else {
                continue;
            };
            if theirs < mine {
                let to = lib
                    .file_of(path)
                    .map_or_else(|| target.clone(), |f| f.display().to_string());
                upward.push(format!(
                    "src/{} ({top}) imports crate::{} (src/{to}, {target}, above it)",
                    file.display(),
                    path.join("::")
                ));
            }
        }
    }
    assert!(
        upward.is_empty(),
        "imports against the ladder {}:\n  {}",
        ladder.join(" > "),
        upward.join("\n  ")
    );
}

/// No import cycle runs through files of more than one folder: the library's, and the command
/// line's (`src/bin/volslice`, its own crate).
fn no_cycle_crosses_a_folder() {
    let lib = Crate::read(&root().join("src"));
    let bin = Crate::read(&root().join("src/bin/volslice"));
    let mut bad = Vec::new();
    for (name, krate) in [("src", &lib), ("src/bin/volslice", &bin)] {
        let g = krate.edges();
        for c in cycles(&g) {
            let folders: BTreeSet<&Path> = c.iter().map(|f| f.parent().unwrap()).collect();
            if folders.len() > 1 || name == "src/bin/volslice" {
                let mut names: Vec<String> = c
                    .iter()
                    .map(|f| format!("{name}/{}", f.display()))
                    .collect();
                names.sort();
                bad.push(names.join(" <-> "));
            }
        }
    }
    assert!(bad.is_empty(), "import cycles:\n  {}", bad.join("\n  "));
}

/// The test's own parsing: comments and strings are not imports; groups and nested paths are.
fn the_parser_finds_imports_and_only_imports() {
    let code = code_only(
        "use crate::gpu::{GpuContext, bricks::{X, Y as Z}};\n// crate::viewer::App\n\
         let s = \"crate::methods\"; let r = r#\"crate::io\"#;\n/* crate::bin */ \
         let x = crate::scene::volume::Volume::new(); let c = 'x';",
    );
    let got: Vec<String> = crate_paths(&code).iter().map(|p| p.join("::")).collect();
    assert_eq!(
        got,
        [
            "gpu::GpuContext",
            "gpu::bricks::X",
            "gpu::bricks::Y",
            "scene::volume::Volume::new"
        ]
    );
    assert_eq!(module_of(Path::new("gpu/mod.rs")), vec!["gpu"]);
    assert_eq!(
        module_of(Path::new("methods/axis_aligned/slices.rs")),
        vec!["methods", "axis_aligned", "slices"]
    );
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(imports_point_down_the_ladder),
        cpu!(no_cycle_crosses_a_folder),
        cpu!(the_parser_finds_imports_and_only_imports),
    ]
}
