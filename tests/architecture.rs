//! docs/architecture.md's module list is the map of `src/`; this test keeps it true. Every `src/` file
//! (lib.rs and main.rs aside) has an entry, every entry is a file, and a file names (`crate::NAME`)
//! only the modules its entry's "may touch" allows, itself, and `error`. Entries are the lines of the
//! "## Modules" section indented by four spaces (six for the files of a folder entry such as
//! `accel/`, which share the folder's "may touch"); longer indents continue the entry above.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// What an entry allows: `None` for "every ... module", else the module names.
type Allowed = Option<BTreeSet<String>>;

/// The module list: `src/`-relative file (or `dir/` for a folder entry) → its text.
fn entries(doc: &str) -> Vec<(String, String)> {
    let start = doc
        .find("## Modules")
        .expect("docs/architecture.md has a ## Modules section");
    let rest = &doc[start + 3..];
    let section = &rest[..rest.find("\n## ").unwrap_or(rest.len())];
    let mut out: Vec<(String, String)> = Vec::new();
    let mut folder = String::new();
    for line in section.lines() {
        let indent = line.len() - line.trim_start().len();
        let word = line.split_whitespace().next().unwrap_or("");
        match indent {
            4 => {
                folder = if word.ends_with('/') {
                    word.to_string()
                } else {
                    String::new()
                };
                out.push((
                    word.to_string(),
                    line.trim_start()[word.len()..].to_string(),
                ));
            }
            6 if word.ends_with(".rs") && !folder.is_empty() => {
                out.push((
                    format!("{folder}{word}"),
                    line.trim_start()[word.len()..].to_string(),
                ));
            }
            n if n > 6 && !out.is_empty() => {
                let last = out.len() - 1;
                out[last].1.push(' ');
                out[last].1.push_str(line.trim());
            }
            _ => {}
        }
    }
    out
}

/// The modules an entry's text allows.
fn allowed(text: &str) -> Allowed {
    let text = text.split_whitespace().collect::<Vec<_>>().join(" ");
    if text.contains("touches no phongrt module") || text.contains("touches glam only") {
        return Some(BTreeSet::new());
    }
    let after = &text[text.find("may touch ")? + "may touch ".len()..];
    if after.starts_with("every ") {
        return None;
    }
    // "a, b (why), c; rest of the sentence" — names up to the first ';'.
    let mut names = BTreeSet::new();
    let mut depth = 0;
    let mut word = String::new();
    for c in after.chars().chain(std::iter::once(',')) {
        match c {
            '(' => depth += 1,
            ')' => depth -= 1,
            ',' | ';' if depth == 0 => {
                if let Some(w) = word.split_whitespace().next() {
                    names.insert(w.trim_end_matches('.').to_string());
                }
                word.clear();
                if c == ';' {
                    break;
                }
            }
            _ if depth == 0 => word.push(c),
            _ => {}
        }
    }
    Some(names)
}

/// The phongrt modules a source file names outside comments (`crate::NAME`).
fn named_modules(source: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in source.lines() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + "crate::".len()..];
            let name: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            // `crate::name!` is a macro, not a module.
            if !name.is_empty() && !rest[name.len()..].starts_with('!') {
                out.insert(name);
            }
        }
    }
    out
}

fn source_files(dir: &Path, prefix: &str, out: &mut BTreeSet<String>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if path.is_dir() {
            source_files(&path, &format!("{prefix}{name}/"), out);
        } else if name.ends_with(".rs") {
            out.insert(format!("{prefix}{name}"));
        }
    }
}

#[test]
fn the_module_list_parser_reads_what_it_should() {
    let doc = "## Modules\n\n    a.rs    one thing — may touch b, c (why, not d), e; rest\n    \
               d/      a folder — may touch a\n      x.rs    inside\n    b.rs    \
               long line\n                 continued — touches no phongrt module\n    \
               c.rs    the top — may touch every module\n## Next\n    z.rs  not an entry\n";
    let e = entries(doc);
    let names: Vec<&str> = e.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["a.rs", "d/", "d/x.rs", "b.rs", "c.rs"]);
    let set = |v: &[&str]| Some(v.iter().map(|s| s.to_string()).collect::<BTreeSet<_>>());
    assert_eq!(allowed(&e[0].1), set(&["b", "c", "e"]));
    assert_eq!(allowed(&e[1].1), set(&["a"]));
    assert_eq!(allowed(&e[3].1), set(&[]));
    assert_eq!(allowed(&e[4].1), None);
    let src = "use crate::a::X;\n// crate::comment\nlet y = crate::b::f(crate::with!(1));\n";
    let named: Vec<String> = named_modules(src).into_iter().collect();
    assert_eq!(named, ["a", "b"]);
}

#[test]
fn the_module_list_matches_the_tree_and_the_imports() {
    let doc = std::fs::read_to_string(repo().join("docs/architecture.md")).unwrap();
    let entries = entries(&doc);
    let mut documented: BTreeMap<String, Allowed> = BTreeMap::new();
    let mut folder_allows: BTreeMap<String, Allowed> = BTreeMap::new();
    for (name, text) in &entries {
        if let Some(folder) = name.strip_suffix('/') {
            folder_allows.insert(folder.to_string(), allowed(text));
        } else {
            let inherited = name
                .split_once('/')
                .and_then(|(folder, _)| folder_allows.get(folder).cloned());
            let own = allowed(text);
            documented.insert(name.clone(), inherited.unwrap_or(own));
        }
    }

    let mut files = BTreeSet::new();
    source_files(&repo().join("src"), "", &mut files);
    files.remove("lib.rs");
    files.remove("main.rs");
    let listed: BTreeSet<String> = documented.keys().cloned().collect();
    let missing: Vec<_> = files.difference(&listed).collect();
    let stale: Vec<_> = listed.difference(&files).collect();
    assert!(
        missing.is_empty() && stale.is_empty(),
        "docs/architecture.md's module list and src/ differ: not listed {missing:?}, listed but \
         not a file {stale:?}"
    );

    let mut wrong = Vec::new();
    for (file, allows) in &documented {
        let Some(allows) = allows else { continue };
        let this = file.split(['/', '.']).next().unwrap();
        let source = std::fs::read_to_string(repo().join("src").join(file)).unwrap();
        for module in named_modules(&source) {
            if module != this && module != "error" && !allows.contains(&module) {
                wrong.push(format!("src/{file} names crate::{module}"));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "imports that docs/architecture.md does not allow (fix the code or the entry's \"may \
         touch\"):\n  {}",
        wrong.join("\n  ")
    );
}
