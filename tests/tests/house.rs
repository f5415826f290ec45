//! The house keeps its shape: inside every crate, no two files import each other in a circle
//! (a name re-exported at a crate's or module's face counts as the file that defines it); the
//! orchestrator's modules stand on floors, each using only the floors below; no source file is
//! over 800 lines and no function outside tests over 80; every folder is named as its package.
//!
//! It reads the sources themselves, with no crate but std, so that it also builds alone and
//! measures another checkout: `rustc --edition 2024 --test tests/tests/house.rs -o house &&
//! BST_REPO=/path/to/checkout ./house --nocapture` prints that checkout's house.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The longest a source file may be, lines.
const MAX_FILE_LINES: usize = 800;
/// The longest a function outside tests may be, lines.
const MAX_FN_LINES: usize = 80;

/// The orchestrator's floors, from the one table of them, in `ARCHITECTURE.md` ("The
/// orchestrator's floors"): each top-level module and the floor it stands on. A module uses only
/// modules on lower floors (and itself); a new module must be given its floor there.
fn orchestrator_floors(root: &Path) -> Vec<(String, u32)> {
    let text = std::fs::read_to_string(root.join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let section = text.split("### The orchestrator's floors").nth(1).expect("ARCHITECTURE.md has the orchestrator's floors");
    let mut floors = Vec::new();
    for row in section.lines().skip_while(|l| !l.starts_with('|')).take_while(|l| l.starts_with('|')) {
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        let Ok(floor) = cells[1].parse::<u32>() else { continue };
        floors.extend(cells[2].split(',').map(|m| (m.trim().trim_matches('`').to_owned(), floor)));
    }
    assert!(!floors.is_empty(), "ARCHITECTURE.md's floor table has no rows");
    floors
}

/// The largest share of the library code the orchestrator may hold, and any crate.
const ORCHESTRATOR_SHARE: f64 = 0.25;
const CRATE_SHARE: f64 = 1.0 / 3.0;

fn repo() -> PathBuf {
    match std::env::var_os("BST_REPO") {
        Some(r) => PathBuf::from(r),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_owned(),
    }
}

/// The workspace's members (their folders) and each one's package name, from the manifests.
fn members(root: &Path) -> Vec<(String, String)> {
    let text = std::fs::read_to_string(root.join("Cargo.toml")).expect("Cargo.toml");
    let list = text.split("members").nth(1).and_then(|t| t.split('[').nth(1)).and_then(|t| t.split(']').next()).expect("workspace.members");
    list.split(',')
        .map(|m| m.trim().trim_matches('"').to_owned())
        .filter(|m| !m.is_empty())
        .map(|dir| {
            let manifest = std::fs::read_to_string(root.join(&dir).join("Cargo.toml")).expect("member manifest");
            let package = manifest.split("[package]").nth(1).expect("[package]");
            let name = package.lines().find_map(|l| l.trim().strip_prefix("name")).and_then(|v| v.split('"').nth(1)).expect("package name");
            (dir, name.to_owned())
        })
        .collect()
}

/// One source file of a crate's library: its module path and its code with comments, strings
/// and test modules taken out.
#[derive(Debug, Clone)]
struct Source {
    module: Vec<String>,
    lines: usize,
    code: String,
    /// A file of tests (`tests.rs` beside its module): counted for size, not for imports.
    test: bool,
}

/// Comments, string and character literals blanked out (newlines kept, so lines still count).
fn strip(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    let blank = |out: &mut String, s: &[u8]| out.extend(s.iter().map(|c| if *c == b'\n' { '\n' } else { ' ' }));
    while i < b.len() {
        let rest = &b[i..];
        if rest.starts_with(b"//") {
            let end = rest.iter().position(|c| *c == b'\n').unwrap_or(rest.len());
            blank(&mut out, &rest[..end]);
            i += end;
        } else if rest.starts_with(b"/*") {
            let end = text[i + 2..].find("*/").map_or(rest.len(), |e| e + 4);
            blank(&mut out, &rest[..end]);
            i += end;
        } else if rest.starts_with(b"r#\"") || rest.starts_with(b"r\"") || rest.starts_with(b"br\"") || rest.starts_with(b"br#\"") {
            let hashes = rest.iter().skip_while(|c| **c == b'b' || **c == b'r').take_while(|c| **c == b'#').count();
            let open = rest.iter().position(|c| *c == b'"').expect("a quote") + 1;
            let close = format!("\"{}", "#".repeat(hashes));
            let end = text[i + open..].find(&close).map_or(rest.len(), |e| open + e + close.len());
            out.push('"');
            blank(&mut out, &rest[1..end]);
            i += end;
        } else if rest[0] == b'"' {
            let mut j = 1;
            while j < rest.len() && rest[j] != b'"' {
                j += if rest[j] == b'\\' { 2 } else { 1 };
            }
            out.push('"');
            blank(&mut out, &rest[1..j.min(rest.len())]);
            i += (j + 1).min(rest.len());
        } else if rest[0] == b'\'' {
            // A character literal, or a lifetime (left as it is).
            let len = if rest.get(1) == Some(&b'\\') { rest[2..].iter().position(|c| *c == b'\'').map(|p| p + 3) } else { (rest.get(2) == Some(&b'\'')).then_some(3) };
            match len {
                Some(n) if rest[1..].iter().take(n - 1).all(|c| *c != b'\n') => {
                    out.push_str(&" ".repeat(n));
                    i += n;
                }
                _ => {
                    out.push('\'');
                    i += 1;
                }
            }
        } else {
            let c = text[i..].chars().next().expect("a char");
            out.push(c);
            i += c.len_utf8();
        }
    }
    out
}

/// The end (exclusive) of the brace block that opens at or after `from`.
fn block_end(code: &str, from: usize) -> usize {
    let mut depth = 0usize;
    for (k, c) in code[from..].char_indices() {
        match c {
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    return from + k + 1;
                }
            }
            ';' if depth == 0 => return from + k + 1,
            _ => {}
        }
    }
    code.len()
}

/// The code without its `#[cfg(test)]` items (blanked, lines kept).
fn without_tests(code: &str) -> String {
    let mut out = code.to_owned();
    let mut from = 0;
    while let Some(at) = out[from..].find("#[cfg(test)]") {
        let start = from + at;
        let end = block_end(&out, start);
        let blanked: String = out[start..end].chars().map(|c| if c == '\n' { '\n' } else { ' ' }).collect();
        out.replace_range(start..end, &blanked);
        from = end;
    }
    out
}

/// Every library source file of the crate in `dir` (its `src/`, not `main.rs` or `build.rs`).
fn sources(dir: &Path) -> Vec<Source> {
    let src = dir.join("src");
    let mut out = Vec::new();
    let mut todo = vec![src.clone()];
    while let Some(d) = todo.pop() {
        for entry in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let path = entry.path();
            if path.is_dir() {
                todo.push(path);
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let rel = path.strip_prefix(&src).expect("under src");
            let mut module: Vec<String> = rel.with_extension("").iter().map(|s| s.to_string_lossy().into_owned()).collect();
            if rel == Path::new("main.rs") || rel.starts_with("bin") {
                continue;
            }
            if matches!(module.last().map(String::as_str), Some("mod" | "lib")) {
                module.pop();
            }
            let text = std::fs::read_to_string(&path).expect("source");
            let test = module.last().is_some_and(|m| m == "tests");
            out.push(Source { lines: text.lines().count(), code: without_tests(&strip(&text)), module, test });
        }
    }
    out.sort_by(|a, b| a.module.cmp(&b.module));
    out
}

/// Paths of a use tree after `crate::` (or `super::`): `a::b::{c, d::e}` gives `a::b::c` and
/// `a::b::d::e`; `as` renames are dropped.
fn use_paths(tree: &str) -> Vec<Vec<String>> {
    let tree = tree.trim();
    if let Some(open) = tree.find('{') {
        let prefix: Vec<String> = tree[..open].split("::").map(str::trim).filter(|s| !s.is_empty()).map(str::to_owned).collect();
        let inner = &tree[open + 1..tree.rfind('}').unwrap_or(tree.len())];
        let mut parts = Vec::new();
        let (mut depth, mut start) = (0, 0);
        for (k, c) in inner.char_indices() {
            match c {
                '{' => depth += 1,
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    parts.push(&inner[start..k]);
                    start = k + 1;
                }
                _ => {}
            }
        }
        parts.push(&inner[start..]);
        parts.into_iter().filter(|p| !p.trim().is_empty()).flat_map(|p| use_paths(p).into_iter().map(|tail| prefix.iter().cloned().chain(tail.into_iter().filter(|s| s != "self")).collect())).collect()
    } else {
        let path = tree.split(" as ").next().unwrap_or(tree);
        vec![path.split("::").map(str::trim).filter(|s| !s.is_empty() && *s != "*").map(str::to_owned).collect()]
    }
}

/// The module paths a file's code names: `crate::...` and `super::...`, in `use` trees and in
/// expressions.
fn references(code: &str, module: &[String]) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for (anchor, base) in [("crate::", Vec::new()), ("super::", module[..module.len().saturating_sub(1)].to_vec())] {
        let mut from = 0;
        while let Some(at) = code[from..].find(anchor) {
            let start = from + at;
            from = start + anchor.len();
            if code[..start].chars().next_back().is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            let rest = &code[from..];
            let path_len = rest.find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':')).unwrap_or(rest.len());
            let braced = (path_len == 0 || rest[..path_len].ends_with("::")) && rest[path_len..].starts_with('{');
            let tree = if braced { &rest[..block_end(rest, path_len)] } else { &rest[..path_len] };
            out.extend(use_paths(tree).into_iter().map(|path| base.iter().cloned().chain(path).collect()));
        }
    }
    out
}

/// The names each module re-exports at its face (`pub use a::b::{X, Y}` in it): name -> the module
/// path the name comes from; `pub use a::*` as a glob of module `a`.
fn faces(files: &[Source]) -> BTreeMap<Vec<String>, (BTreeMap<String, Vec<String>>, Vec<Vec<String>>)> {
    let mut out: BTreeMap<Vec<String>, (BTreeMap<String, Vec<String>>, Vec<Vec<String>>)> = BTreeMap::new();
    for f in files {
        let mut from = 0;
        while let Some(at) = f.code[from..].find("pub use ") {
            let start = from + at + "pub use ".len();
            let end = block_end(&f.code, start);
            from = end;
            let tree = f.code[start..end].trim_end_matches(';');
            let glob = tree.trim().ends_with("::*");
            for path in use_paths(tree) {
                let entry = out.entry(f.module.clone()).or_default();
                let path: Vec<String> = path.into_iter().skip_while(|s| s == "crate").collect();
                let absolute = |p: &[String]| -> Vec<String> { if tree.trim_start().starts_with("crate::") { p.to_vec() } else { f.module.iter().cloned().chain(p.iter().cloned()).collect() } };
                if glob {
                    entry.1.push(absolute(&path));
                } else if let Some((name, from_module)) = path.split_last() {
                    entry.0.insert(name.clone(), absolute(from_module));
                }
            }
        }
    }
    out
}

/// Whether `name` is an item defined in `file`'s code.
fn defines(file: &Source, name: &str) -> bool {
    ["struct", "enum", "fn", "const", "static", "type", "trait", "mod"].iter().any(|kind| {
        let needle = format!("{kind} {name}");
        file.code.match_indices(&needle).any(|(k, _)| {
            let after = file.code[k + needle.len()..].chars().next();
            after.is_none_or(|c| !(c.is_alphanumeric() || c == '_'))
        })
    })
}

/// Each file's imports of the crate's other files: module path -> the modules it names.
fn import_graph(files: &[Source]) -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| f.module.clone()).collect();
    let faces = faces(files);
    let by_module: BTreeMap<Vec<String>, &Source> = files.iter().map(|f| (f.module.clone(), f)).collect();
    // The file a path ends in: its longest module prefix, then the module that defines the name
    // it goes on to, through that module's face (and that module's, and so on).
    let resolve = |path: &[String]| -> Option<Vec<String>> {
        let mut m: Vec<String> = (0..=path.len()).rev().map(|k| path[..k].to_vec()).find(|p| modules.contains(p))?;
        let Some(name) = path.get(m.len()) else { return Some(m) };
        for _ in 0..8 {
            let Some((named, globs)) = faces.get(&m) else { break };
            let next = named.get(name).cloned().or_else(|| globs.iter().find(|g| by_module.get(*g).is_some_and(|f| defines(f, name))).cloned());
            match next {
                Some(n) if modules.contains(&n) && n != m => m = n,
                _ => break,
            }
        }
        Some(m)
    };
    let mut graph = BTreeMap::new();
    for f in files.iter().filter(|f| !f.test) {
        let targets: BTreeSet<Vec<String>> = references(&f.code, &f.module).iter().filter_map(|p| resolve(p)).filter(|t| *t != f.module && !by_module.get(t).is_some_and(|s| s.test)).collect();
        graph.insert(f.module.clone(), targets);
    }
    graph
}

/// The circles of a graph: its strongly connected parts of more than one file.
fn circles(graph: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Vec<Vec<String>> {
    // Kosaraju: finish order on the graph, then components on its reverse.
    let nodes: Vec<&Vec<String>> = graph.keys().collect();
    let mut seen = BTreeSet::new();
    let mut order = Vec::new();
    for n in &nodes {
        let mut stack = vec![(*n, false)];
        while let Some((v, done)) = stack.pop() {
            if done {
                order.push(v);
                continue;
            }
            if !seen.insert(v) {
                continue;
            }
            stack.push((v, true));
            for w in graph.get(v).into_iter().flatten().filter(|w| graph.contains_key(*w)) {
                stack.push((w, false));
            }
        }
    }
    let mut reverse: BTreeMap<&Vec<String>, Vec<&Vec<String>>> = BTreeMap::new();
    for (v, ws) in graph {
        for w in ws.iter().filter(|w| graph.contains_key(*w)) {
            reverse.entry(w).or_default().push(v);
        }
    }
    let mut assigned = BTreeSet::new();
    let mut out = Vec::new();
    for v in order.into_iter().rev() {
        if assigned.contains(v) {
            continue;
        }
        let mut part = Vec::new();
        let mut stack = vec![v];
        while let Some(x) = stack.pop() {
            if assigned.insert(x) {
                part.push(x.join("::"));
                stack.extend(reverse.get(x).into_iter().flatten().copied());
            }
        }
        if part.len() > 1 {
            part.sort();
            out.push(part);
        }
    }
    out
}

/// Arrows between the orchestrator's top-level modules that do not point to a lower floor, and
/// modules that have no floor.
fn floor_violations(graph: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>, floors: &[(&str, u32)]) -> Vec<String> {
    let floor = |m: &[String]| m.first().and_then(|top| floors.iter().find(|(n, _)| n == top)).map(|(_, f)| *f);
    let mut out = Vec::new();
    for (from, tos) in graph {
        if from.is_empty() {
            continue;
        }
        let Some(f) = floor(from) else {
            out.push(format!("{} stands on no floor: give it one in ARCHITECTURE.md's floor table", from[0]));
            continue;
        };
        for to in tos.iter().filter(|t| t.first() != from.first()) {
            match floor(to) {
                Some(t) if t < f => {}
                Some(t) => out.push(format!("{} (floor {f}) uses {} (floor {t})", from.join("::"), to.join("::"))),
                None if to.is_empty() => out.push(format!("{} uses the crate's root", from.join("::"))),
                None => {}
            }
        }
    }
    out.sort();
    out.dedup();
    out
}

/// Functions of `code` longer than `max` lines: (name, first line, lines).
fn long_functions(code: &str, max: usize) -> Vec<(String, usize, usize)> {
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(at) = code[from..].find("fn ") {
        let start = from + at;
        from = start + 3;
        if code[..start].chars().next_back().is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let name: String = code[from..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        if name.is_empty() {
            continue;
        }
        // The body: the first `{` outside parentheses and brackets; a `;` there first is a
        // declaration without one.
        let mut depth = 0i32;
        let mut open = None;
        for (k, c) in code[from..].char_indices() {
            match c {
                '(' | '[' => depth += 1,
                ')' | ']' => depth -= 1,
                '{' if depth == 0 => {
                    open = Some(k);
                    break;
                }
                ';' if depth == 0 => break,
                _ => {}
            }
        }
        let Some(open) = open else { continue };
        let end = block_end(code, from + open);
        let first = code[..start].matches('\n').count() + 1;
        let lines = code[start..end].matches('\n').count() + 1;
        if lines > max {
            out.push((name, first, lines));
        }
    }
    out
}

/// Everything the house test judges, for one checkout.
struct House {
    /// Per crate folder: its files and lines.
    crates: Vec<(String, usize, usize)>,
    circles: Vec<(String, Vec<String>)>,
    floor_violations: Vec<String>,
    long_files: Vec<(PathBuf, usize)>,
    long_functions: Vec<(PathBuf, String, usize, usize)>,
    misnamed: Vec<(String, String)>,
    largest_file: (PathBuf, usize),
    second_paths: Vec<String>,
}

/// Other crates' names a crate may give a path of its own to, each with why: its own interface
/// is made of it, and its users need not name the other crate.
const FOREIGN_REEXPORTS: &[(&str, &str)] = &[("iceoryx2::prelude::EventId", "the event index of swarm-link's own Ipc API")];

/// Names given a second path in `code` (a library file, tests blanked): a `pub use` of a
/// module that is public itself (`pub mod m; pub use m::X;` names `X` twice), or of another
/// crate's item (not in [`FOREIGN_REEXPORTS`]).
fn second_paths(code: &str) -> Vec<String> {
    let public_mods: Vec<&str> = code.lines().filter_map(|l| l.trim().strip_prefix("pub mod ")).map(|m| m.trim_end_matches(';').trim()).collect();
    let private_mods: Vec<&str> = code.lines().filter_map(|l| l.trim().strip_prefix("mod ")).map(|m| m.trim_end_matches(';').trim()).collect();
    let mut out = Vec::new();
    for line in code.lines().map(str::trim).filter(|l| l.starts_with("pub use ")) {
        let path = line["pub use ".len()..].trim_end_matches(';');
        let first = path.split("::").next().unwrap_or("");
        if public_mods.contains(&first) {
            out.push(format!("{path}: the module {first} is public too, so each name has two paths"));
        } else if !private_mods.contains(&first) && !["crate", "self", "super"].contains(&first) && !FOREIGN_REEXPORTS.iter().any(|(p, _)| *p == path) {
            out.push(format!("{path}: another crate's name given a second path"));
        }
    }
    out
}

fn survey(root: &Path) -> House {
    let mut house = House {
        crates: Vec::new(),
        circles: Vec::new(),
        floor_violations: Vec::new(),
        long_files: Vec::new(),
        long_functions: Vec::new(),
        misnamed: Vec::new(),
        largest_file: (PathBuf::new(), 0),
        second_paths: Vec::new(),
    };
    for (dir, package) in members(root) {
        if dir != package {
            house.misnamed.push((dir.clone(), package.clone()));
        }
        let files = sources(&root.join(&dir));
        let graph = import_graph(&files);
        house.circles.extend(circles(&graph).into_iter().map(|c| (dir.clone(), c)));
        if package == "orchestrator" {
            let floors = orchestrator_floors(root);
            let floors: Vec<(&str, u32)> = floors.iter().map(|(m, f)| (m.as_str(), *f)).collect();
            house.floor_violations = floor_violations(&graph, &floors);
        }
        // Every Rust file of the member for size; its library's code outside tests for functions.
        let mut all = Vec::new();
        let mut todo = vec![root.join(&dir)];
        while let Some(d) = todo.pop() {
            for entry in std::fs::read_dir(&d).into_iter().flatten().flatten() {
                let p = entry.path();
                if p.is_dir() && p.file_name().is_some_and(|n| n != "target") {
                    todo.push(p);
                } else if p.extension().is_some_and(|e| e == "rs") {
                    all.push(p);
                }
            }
        }
        let lines: usize = files.iter().map(|f| f.lines).sum();
        house.crates.push((dir.clone(), files.len(), lines));
        for p in all {
            let text = std::fs::read_to_string(&p).expect("source");
            let n = text.lines().count();
            let rel = p.strip_prefix(root).unwrap_or(&p).to_owned();
            if n > house.largest_file.1 {
                house.largest_file = (rel.clone(), n);
            }
            if n > MAX_FILE_LINES {
                house.long_files.push((rel.clone(), n));
            }
            let in_tests = package == "tests" || rel.components().any(|c| c.as_os_str() == "tests") || rel.file_name().is_some_and(|f| f == "tests.rs");
            if !in_tests {
                let code = without_tests(&strip(&text));
                house.second_paths.extend(second_paths(&code).into_iter().map(|s| format!("{}: {s}", rel.display())));
                for (name, first, lines) in long_functions(&code, MAX_FN_LINES) {
                    house.long_functions.push((rel.clone(), name, first, lines));
                }
            }
        }
    }
    house
}

#[test]
fn the_house_keeps_its_shape() {
    let root = repo();
    let house = survey(&root);
    let total: usize = house.crates.iter().map(|c| c.2).sum();
    let (big_crate, _, big_lines) = house.crates.iter().max_by_key(|c| c.2).expect("crates");
    eprintln!(
        "{} library files in {} crates, {total} lines; the largest crate {big_crate} ({:.0}%), the largest file {} ({} lines); {} circle(s)",
        house.crates.iter().map(|c| c.1).sum::<usize>(),
        house.crates.len(),
        100.0 * *big_lines as f64 / total as f64,
        house.largest_file.0.display(),
        house.largest_file.1,
        house.circles.len()
    );
    for (krate, circle) in &house.circles {
        eprintln!("  circle in {krate}: {}", circle.join(" -> "));
    }
    eprintln!(
        "  {} arrow(s) of the orchestrator against its floors, {} file(s) over {MAX_FILE_LINES} lines, {} function(s) over {MAX_FN_LINES} lines outside tests",
        house.floor_violations.len(),
        house.long_files.len(),
        house.long_functions.len()
    );
    for (file, lines) in &house.long_files {
        eprintln!("  {} lines: {}", lines, file.display());
    }
    for (file, name, first, lines) in &house.long_functions {
        eprintln!("  {lines} lines: {name} at {}:{first}", file.display());
    }
    assert!(house.second_paths.is_empty(), "names with a second path: {:#?}", house.second_paths);
    assert!(house.misnamed.is_empty(), "folders named otherwise than their packages: {:?}", house.misnamed);
    assert!(house.circles.is_empty(), "files that import each other in a circle: {:?}", house.circles);
    assert!(house.floor_violations.is_empty(), "the orchestrator's floors: {:#?}", house.floor_violations);
    assert!(house.long_files.is_empty(), "files over {MAX_FILE_LINES} lines: {:?}", house.long_files);
    assert!(house.long_functions.is_empty(), "functions over {MAX_FN_LINES} lines outside tests: {:?}", house.long_functions);
    let share = |name: &str| house.crates.iter().find(|c| c.0 == name).map_or(0.0, |c| c.2 as f64 / total as f64);
    assert!(share("orchestrator") <= ORCHESTRATOR_SHARE, "the orchestrator holds {:.0}% of the library code, more than {:.0}%", 100.0 * share("orchestrator"), 100.0 * ORCHESTRATOR_SHARE);
    assert!(*big_lines as f64 <= CRATE_SHARE * total as f64, "{big_crate} holds more than a third of the library code");
}

/// A crate of `files` (module path, code), as `sources` would give it.
fn fake(files: &[(&str, &str)]) -> Vec<Source> {
    files
        .iter()
        .map(|(m, code)| Source { module: m.split("::").filter(|s| !s.is_empty()).map(str::to_owned).collect(), lines: code.lines().count(), code: without_tests(&strip(code)), test: false })
        .collect()
}

#[test]
fn the_checks_catch_a_circle_a_floor_and_a_long_function() {
    // A name with two paths: through a public module and its crate's face, or another crate's.
    assert_eq!(second_paths("pub mod geodesy;\nmod area;\npub use area::Disk;\npub use geodesy::LocalFrame;\npub use foxglove::Encode;\npub use iceoryx2::prelude::EventId;").len(), 2);
    assert!(second_paths("mod area;\npub use area::{Disk, Peanut};\npub use crate::x::Y;").is_empty());
    // A circle through a name the crate's face re-exports, and one through `super`.
    let through_face = fake(&[("", "mod a; mod b; pub use a::Thing;"), ("a", "pub struct Thing; use crate::b::other;"), ("b", "pub fn other() { let _ = crate::Thing; }")]);
    assert_eq!(circles(&import_graph(&through_face)), vec![vec!["a".to_owned(), "b".to_owned()]]);
    let through_super = fake(&[("p", "mod q; pub fn f() { q::g() } use crate::p::q::g;"), ("p::q", "pub fn g() { super::f() }")]);
    assert_eq!(circles(&import_graph(&through_super)), vec![vec!["p".to_owned(), "p::q".to_owned()]]);
    // No circle where the arrows point one way, and none through a comment, a string or a test.
    let one_way = fake(&[("a", "use crate::b::{x, y::z};"), ("b", "// crate::a::f\nfn s() -> &'static str { \"crate::a\" }\n#[cfg(test)]\nmod tests { use crate::a::f; }"), ("b::y", "")]);
    assert!(circles(&import_graph(&one_way)).is_empty(), "{:?}", import_graph(&one_way));
    // A floor used from below, and a module with no floor.
    let floors = [("runtime", 0), ("run", 4)];
    let upward = fake(&[("runtime", "use crate::run::go;"), ("run", "pub fn go() {}"), ("stray", "use crate::runtime::x;")]);
    assert_eq!(floor_violations(&import_graph(&upward), &floors), vec!["runtime (floor 0) uses run (floor 4)", "stray stands on no floor: give it one in ARCHITECTURE.md's floor table"]);
    // A long function, counted from its `fn` to its closing brace; a short one is not.
    let body = "    let x = 1;\n".repeat(130);
    let long = format!("fn short() {{}}\nfn long() {{\n{body}}}\n");
    assert_eq!(long_functions(&long, MAX_FN_LINES), vec![("long".to_owned(), 2, 132)]);
}
