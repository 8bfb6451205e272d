//! docs/architecture.md's module list is the map of `src/`, bottom-up; this test keeps it true.
//! Every `src/` file (lib.rs and main.rs aside) has exactly one entry, every entry is a file, and a
//! file imports only files listed before it: no cycle, no import that runs back up.
//!
//! Entries are the lines of the "## Modules" section indented by four spaces whose first word is a
//! `src/`-relative `.rs` path; longer indents continue the entry above. An import is a path in code
//! (comments stripped) that starts with `crate::`, `super::` or `self::` (braced `use` groups
//! expanded), or with the name of a child module the file declares (`mod walk;` … `walk::closest`),
//! resolved to the file that defines the module it names. A folder's `pub use child::…` re-exports
//! are wiring, not imports.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The module list, in order: `src/`-relative files.
fn entries(doc: &str) -> Vec<String> {
    let start = doc
        .find("## Modules")
        .expect("docs/architecture.md has a ## Modules section");
    let rest = &doc[start + 3..];
    let section = &rest[..rest.find("\n## ").unwrap_or(rest.len())];
    section
        .lines()
        .filter(|line| line.len() - line.trim_start().len() == 4)
        .filter_map(|line| line.split_whitespace().next())
        .filter(|word| word.ends_with(".rs"))
        .map(str::to_string)
        .collect()
}

/// The source without `//` comments (line and doc comments).
fn strip_comments(source: &str) -> String {
    source
        .lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}

fn is_word(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// The module path of a `src/`-relative file (`scene/mod.rs` → `[scene]`, `accel/walk.rs` →
/// `[accel, walk]`).
fn module_path(file: &str) -> Vec<String> {
    let mut p: Vec<String> = file
        .trim_end_matches(".rs")
        .split('/')
        .map(String::from)
        .collect();
    if matches!(p.last().map(String::as_str), Some("mod" | "lib" | "main")) {
        p.pop();
    }
    p
}

/// The file that defines the longest prefix of `segs` that is a module (`lib.rs` for none).
fn resolve(files: &BTreeSet<String>, segs: &[String]) -> String {
    let mut best = "lib.rs".to_string();
    for i in 1..=segs.len() {
        let base = segs[..i].join("/");
        if let Some(f) = [format!("{base}.rs"), format!("{base}/mod.rs")]
            .into_iter()
            .find(|f| files.contains(f))
        {
            best = f;
        } else {
            break;
        }
    }
    best
}

/// The identifiers after `at` separated by `::`, and the rest of the text after them.
fn segments(text: &str) -> (Vec<String>, &str) {
    let mut segs = Vec::new();
    let mut rest = text;
    while let Some(r) = rest.strip_prefix("::") {
        let name: String = r.chars().take_while(|&c| is_word(c)).collect();
        if name.is_empty() {
            break;
        }
        rest = &r[name.len()..];
        segs.push(name);
    }
    (segs, rest)
}

/// The first names of the items of a braced `use` group starting after `{` (nested groups
/// expanded into prefix + names).
fn group_items(text: &str, prefix: &[String], out: &mut Vec<Vec<String>>) {
    let mut depth = 0;
    let mut item = String::new();
    let mut i = 0;
    let b = text.as_bytes();
    while i < b.len() {
        let c = b[i] as char;
        match c {
            '{' => {
                if depth == 0 {
                    // A nested group: prefix::item::{…}
                    let mut p = prefix.to_vec();
                    p.extend(
                        item.split("::")
                            .filter(|s| !s.trim().is_empty())
                            .map(|s| s.trim().to_string()),
                    );
                    group_items(&text[i + 1..], &p, out);
                    item.clear();
                }
                depth += 1;
            }
            '}' if depth == 0 => break,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                push_item(&item, prefix, out);
                item.clear();
            }
            _ if depth == 0 => item.push(c),
            _ => {}
        }
        i += 1;
    }
    push_item(&item, prefix, out);
}

fn push_item(item: &str, prefix: &[String], out: &mut Vec<Vec<String>>) {
    let item = item.trim();
    let item = item.split(" as ").next().unwrap_or("").trim();
    if item.is_empty() || item == "self" || item == "*" {
        if !prefix.is_empty() {
            out.push(prefix.to_vec());
        }
        return;
    }
    let mut p = prefix.to_vec();
    p.extend(
        item.split("::")
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty() && s != "self"),
    );
    out.push(p);
}

/// The files `file` imports (itself excluded).
fn imports(files: &BTreeSet<String>, file: &str, source: &str) -> BTreeSet<String> {
    let code = strip_comments(source);
    let me = module_path(file);
    // Inline modules (`mod tests {`): a path after one is relative to it.
    let mut inline: Vec<(usize, String)> = Vec::new();
    let mut children: Vec<String> = Vec::new();
    let mut offset = 0;
    for line in code.lines() {
        let t = line.trim_start();
        let t = t
            .strip_prefix("pub(crate) ")
            .or_else(|| t.strip_prefix("pub(super) "))
            .or_else(|| t.strip_prefix("pub "))
            .unwrap_or(t);
        if let Some(r) = t.strip_prefix("mod ") {
            let name: String = r.chars().take_while(|&c| is_word(c)).collect();
            let after = r[name.len()..].trim_start();
            if after.starts_with('{') {
                inline.push((offset, name));
            } else if after.starts_with(';') {
                children.push(name);
            }
        }
        offset += line.len() + 1;
    }
    let scope_at = |pos: usize| -> Vec<String> {
        let mut s = me.clone();
        if let Some((_, name)) = inline.iter().rev().find(|(at, _)| *at < pos) {
            s.push(name.clone());
        }
        s
    };
    let mut paths: Vec<Vec<String>> = Vec::new();
    let chars: Vec<(usize, char)> = code.char_indices().collect();
    for (k, &(pos, _)) in chars.iter().enumerate() {
        let prev = if k == 0 { ' ' } else { chars[k - 1].1 };
        if is_word(prev) || prev == ':' {
            continue;
        }
        let rest = &code[pos..];
        let head = ["crate", "super", "self"]
            .into_iter()
            .find(|h| rest.starts_with(h) && rest[h.len()..].starts_with("::"));
        let child = children
            .iter()
            .find(|c| rest.starts_with(c.as_str()) && rest[c.len()..].starts_with("::"));
        let (base, after_head) = match (head, child) {
            (Some("crate"), _) => (Vec::new(), &rest["crate".len()..]),
            (Some("self"), _) => (scope_at(pos), &rest["self".len()..]),
            (Some(_), _) => {
                let mut b = scope_at(pos);
                b.pop();
                (b, &rest["super".len()..])
            }
            (None, Some(c)) => {
                // A re-export of a child (`pub use child::…`) is the folder's wiring.
                let line_start = code[..pos].rfind('\n').map_or(0, |i| i + 1);
                let line = code[line_start..pos].trim_start();
                if line.starts_with("pub use") || line.starts_with("pub(crate) use") {
                    continue;
                }
                let mut b = scope_at(pos);
                b.push(c.clone());
                (b, &rest[c.len()..])
            }
            _ => continue,
        };
        let (mut segs, after) = segments(after_head);
        // `super::super::x`
        let mut base = base;
        while segs.first().map(String::as_str) == Some("super") {
            segs.remove(0);
            base.pop();
        }
        let mut full = base.clone();
        full.extend(segs);
        if let Some(group) = after.strip_prefix("::{") {
            group_items(group, &full, &mut paths);
        } else {
            paths.push(full);
        }
    }
    paths
        .iter()
        .map(|p| resolve(files, p))
        .filter(|f| f != file && f != "lib.rs")
        .collect()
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

/// The imports of every listed file that run up (to a file listed at or after it).
fn upward_imports(
    order: &[String],
    files: &BTreeSet<String>,
    read: impl Fn(&str) -> String,
) -> Vec<String> {
    let rank: BTreeMap<&str, usize> = order
        .iter()
        .enumerate()
        .map(|(i, f)| (f.as_str(), i))
        .collect();
    let mut wrong = Vec::new();
    for (i, file) in order.iter().enumerate() {
        for target in imports(files, file, &read(file)) {
            match rank.get(target.as_str()) {
                Some(&j) if j < i => {}
                Some(_) => wrong.push(format!("src/{file} imports src/{target}, listed after it")),
                None => wrong.push(format!("src/{file} imports src/{target}, not listed")),
            }
        }
    }
    wrong
}

#[test]
fn the_import_reader_reads_what_it_should() {
    let files: BTreeSet<String> = ["a.rs", "b/mod.rs", "b/x.rs", "b/y.rs", "c.rs", "d.rs"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let got =
        |file: &str, src: &str| -> Vec<String> { imports(&files, file, src).into_iter().collect() };
    // Plain, braced and nested groups, `as`, a macro-free path in an expression.
    assert_eq!(
        got(
            "d.rs",
            "use crate::a::Thing;\nuse crate::{c::{self, C}, b::x::X as Y};\nfn f() { crate::b::y::g() }\n"
        ),
        ["a.rs", "b/x.rs", "b/y.rs", "c.rs"]
    );
    // Comments are not imports; `super` from a folder file; a child module's bare path; a
    // re-export of a child is wiring.
    assert_eq!(
        got("b/x.rs", "// crate::a::X\nuse super::y::Z;\n"),
        ["b/y.rs"]
    );
    assert_eq!(
        got(
            "b/mod.rs",
            "mod x;\nmod y;\npub use x::X;\nfn f() { y::g() }\n"
        ),
        ["b/y.rs"]
    );
    // Inside an inline test module, `super` is the file itself.
    assert_eq!(
        got(
            "c.rs",
            "fn g() {}\n#[cfg(test)]\nmod tests {\n    use super::g;\n    use super::super::a::A;\n}\n"
        ),
        ["a.rs"]
    );
    // The order check: an import of a file listed later is reported; one listed earlier is not.
    let order: Vec<String> = ["a.rs", "c.rs", "d.rs"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let sources = |f: &str| match f {
        "a.rs" => "use crate::d::D;\n".to_string(),
        "c.rs" => "use crate::a::A;\n".to_string(),
        _ => String::new(),
    };
    assert_eq!(
        upward_imports(&order, &files, sources),
        ["src/a.rs imports src/d.rs, listed after it"]
    );
}

#[test]
fn the_module_list_matches_the_tree_and_imports_run_one_way() {
    let doc = std::fs::read_to_string(repo().join("docs/architecture.md")).unwrap();
    let order = entries(&doc);
    let mut files = BTreeSet::new();
    source_files(&repo().join("src"), "", &mut files);
    let mut listed = BTreeSet::new();
    let twice: Vec<&String> = order
        .iter()
        .filter(|f| !listed.insert(f.to_string()))
        .collect();
    assert!(
        twice.is_empty(),
        "listed twice in docs/architecture.md: {twice:?}"
    );
    let mut sources = files.clone();
    sources.remove("lib.rs");
    sources.remove("main.rs");
    let missing: Vec<_> = sources.difference(&listed).collect();
    let stale: Vec<_> = listed.difference(&sources).collect();
    assert!(
        missing.is_empty() && stale.is_empty(),
        "docs/architecture.md's module list and src/ differ: not listed {missing:?}, listed but \
         not a file {stale:?}"
    );
    assert!(order.len() >= 40, "only {} entries read", order.len());
    let wrong = upward_imports(&order, &files, |f| {
        std::fs::read_to_string(repo().join("src").join(f)).unwrap()
    });
    assert!(
        wrong.is_empty(),
        "imports that run back up docs/architecture.md's module list (each file may import only \
         files listed before it):\n  {}",
        wrong.join("\n  ")
    );
}
