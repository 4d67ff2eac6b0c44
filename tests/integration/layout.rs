//! The shape of our own code (vendor/ excluded): no import circle between the modules of a
//! crate, and no function longer than two screens. A circle makes two modules one concept in
//! two files; a function over 150 lines is several steps without names.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const CRATES: [&str; 6] = [
    "crates/control/src",
    "crates/sim/src",
    "crates/forcetrack/src",
    "crates/render/src",
    "crates/fonts/src",
    "python/src",
];

/// Functions allowed past [`MAX_FUNCTION_LINES`]: (file, function, why).
const LONG_FUNCTIONS: &[(&str, &str, &str)] = &[];

const MAX_FUNCTION_LINES: usize = 150;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<PathBuf> = entries.flatten().map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The module a file belongs to, at the granularity of the graph: a crate's top-level module
/// (`runner`), or one level into a folder module (`cli::run`). `None` for the crate root.
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?.with_extension("");
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|p| p == "mod") {
        parts.pop();
    }
    if parts.is_empty() || parts == ["lib"] || parts == ["main"] {
        return None;
    }
    parts.truncate(2);
    Some(parts.join("::"))
}

/// The text without comments and without its `#[cfg(test)]` tail (tests may reach anywhere).
fn code_of(text: &str) -> String {
    let text = text.split("#[cfg(test)]").next().unwrap_or("");
    text.lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Every `prefix` path's next one or two segments in `code` (`crate::a::b` → `["a", "b"]`).
fn paths_after<'a>(code: &'a str, prefix: &str) -> Vec<Vec<&'a str>> {
    code.match_indices(prefix)
        .filter(|(i, _)| {
            *i == 0 || !code[..*i].ends_with(|c: char| c.is_alphanumeric() || c == '_')
        })
        .map(|(i, _)| {
            code[i + prefix.len()..]
                .split("::")
                .take(2)
                .map(|s| {
                    let end = s
                        .find(|c: char| !(c.is_alphanumeric() || c == '_'))
                        .unwrap_or(s.len());
                    &s[..end]
                })
                .take_while(|s| !s.is_empty())
                .collect()
        })
        .collect()
}

fn graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let mut by_module: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
    for f in files {
        if let Some(m) = module_of(src, &f) {
            by_module.entry(m).or_default().push(f);
        }
    }
    let names: BTreeSet<String> = by_module.keys().cloned().collect();
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (m, files) in &by_module {
        let edges = g.entry(m.clone()).or_default();
        let parent = m.split("::").next().unwrap_or("");
        for f in files {
            let code = code_of(&std::fs::read_to_string(f).expect("readable source"));
            let mut targets = Vec::new();
            for p in paths_after(&code, "crate::") {
                let two = p.join("::");
                targets.push(if names.contains(&two) {
                    two
                } else {
                    p.first().map(|s| s.to_string()).unwrap_or_default()
                });
            }
            if m.contains("::") {
                for p in paths_after(&code, "super::") {
                    if let Some(s) = p.first() {
                        targets.push(format!("{parent}::{s}"));
                    }
                }
            }
            for t in targets {
                // A folder module's files may use its mod.rs (their parent).
                if names.contains(&t) && t != *m && t != parent {
                    edges.insert(t);
                }
            }
        }
    }
    g
}

fn cycles(g: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    fn visit(
        u: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
        found: &mut Vec<Vec<String>>,
    ) {
        state.insert(u.to_string(), 1);
        stack.push(u.to_string());
        for v in g.get(u).into_iter().flatten() {
            match state.get(v.as_str()) {
                Some(1) => {
                    let at = stack.iter().position(|s| s == v).unwrap_or(0);
                    let mut c = stack[at..].to_vec();
                    c.push(v.clone());
                    found.push(c);
                }
                None => visit(v, g, state, stack, found),
                _ => {}
            }
        }
        stack.pop();
        state.insert(u.to_string(), 2);
    }
    let mut state = BTreeMap::new();
    let mut found = Vec::new();
    for u in g.keys() {
        if !state.contains_key(u.as_str()) {
            visit(u, g, &mut state, &mut Vec::new(), &mut found);
        }
    }
    found
}

#[test]
fn no_import_circle_in_our_crates() {
    let mut all = Vec::new();
    for c in CRATES {
        let g = graph(&root().join(c));
        // The single-file crates have no module graph; the others must be found.
        assert!(
            g.len() > 1 || ["python/src", "crates/fonts/src"].contains(&c),
            "{c}: no modules found"
        );
        for cycle in cycles(&g) {
            all.push(format!("{c}: {}", cycle.join(" -> ")));
        }
    }
    assert!(all.is_empty(), "import circles:\n{}", all.join("\n"));
}

#[test]
fn the_cycle_finder_finds_a_planted_circle() {
    let mut g = BTreeMap::new();
    g.insert("a".to_string(), BTreeSet::from(["b".to_string()]));
    g.insert("b".to_string(), BTreeSet::from(["c".to_string()]));
    g.insert("c".to_string(), BTreeSet::from(["a".to_string()]));
    g.insert("d".to_string(), BTreeSet::from(["a".to_string()]));
    assert_eq!(cycles(&g), vec![vec!["a", "b", "c", "a"]]);
    if let Some(e) = g.get_mut("c") {
        e.clear();
    }
    assert!(cycles(&g).is_empty());
}

/// `(file:line name, lines)` of every function in `code` longer than `limit` lines, by brace
/// matching on rustfmt'd code (strings and comments stripped first).
fn long_functions(name: &str, text: &str, limit: usize) -> Vec<(String, usize)> {
    let lines: Vec<String> = text
        .lines()
        .map(|l| {
            let mut out = String::new();
            let mut in_str = false;
            let mut prev = ' ';
            for ch in l.chars() {
                if ch == '"' && prev != '\\' {
                    in_str = !in_str;
                } else if !in_str {
                    if ch == '/' && prev == '/' {
                        out.pop();
                        break;
                    }
                    out.push(ch);
                }
                prev = if prev == '\\' && ch == '\\' { ' ' } else { ch };
            }
            out
        })
        .collect();
    let mut found = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let t = t
            .strip_prefix("pub(crate) ")
            .or(t.strip_prefix("pub "))
            .unwrap_or(t);
        let t = t.strip_prefix("const ").unwrap_or(t);
        let Some(rest) = t.strip_prefix("fn ") else {
            continue;
        };
        let fname: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let (mut depth, mut started) = (0i64, false);
        for (j, body) in lines.iter().enumerate().skip(i) {
            depth += body.matches('{').count() as i64 - body.matches('}').count() as i64;
            started |= body.contains('{');
            if !started && body.trim_end().ends_with(';') {
                break;
            }
            if started && depth <= 0 {
                if j - i + 1 > limit {
                    found.push((format!("{name}:{} {fname}", i + 1), j - i + 1));
                }
                break;
            }
        }
    }
    found
}

#[test]
fn no_function_over_two_screens() {
    let mut long = Vec::new();
    for c in CRATES {
        let mut files = Vec::new();
        rust_files(&root().join(c), &mut files);
        for f in files {
            let text = std::fs::read_to_string(&f).expect("readable source");
            let name = f.strip_prefix(root()).unwrap_or(&f).display().to_string();
            for (at, n) in long_functions(&name, &text, MAX_FUNCTION_LINES) {
                let allowed = LONG_FUNCTIONS
                    .iter()
                    .any(|(file, func, _)| name == *file && at.ends_with(&format!(" {func}")));
                if !allowed {
                    long.push(format!("{at}: {n} lines"));
                }
            }
        }
    }
    assert!(
        long.is_empty(),
        "functions over {MAX_FUNCTION_LINES} lines (split them, or list one in LONG_FUNCTIONS with why):\n{}",
        long.join("\n")
    );
}

#[test]
fn the_length_check_counts_a_planted_function() {
    let body = "    let x = \"{\";\n".repeat(3);
    let text = format!("fn short() {{}}\npub fn long() {{\n{body}}}\n");
    assert_eq!(
        long_functions("f.rs", &text, 4),
        vec![("f.rs:2 long".to_string(), 5)]
    );
    assert!(long_functions("f.rs", &text, 5).is_empty());
}
