//! Links between the documents: every relative `[text](file.md#anchor)` in README.md and docs/*.md
//! names a file that exists and, with an anchor, a heading of it (GitHub's anchors: lower case,
//! punctuation dropped, spaces as hyphens); every mention of a README section by name
//! (`README.md, "Section"` or `README.md "Section"`) names one of its headings.

use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == ' ' || *c == '-' || *c == '_')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

fn headings(text: &str) -> Vec<String> {
    text.lines()
        .filter(|l| l.starts_with('#'))
        .map(|l| l.trim_start_matches('#').trim().to_string())
        .collect()
}

fn documents() -> Vec<PathBuf> {
    let mut v = vec![root().join("README.md")];
    for e in std::fs::read_dir(root().join("docs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "md") {
            v.push(p);
        }
    }
    v.sort();
    v
}

#[test]
fn links_and_section_names_resolve() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let readme_headings = headings(&readme);
    let mut bad = Vec::new();
    for doc in documents() {
        let text = std::fs::read_to_string(&doc).unwrap();
        let name = doc.strip_prefix(root()).unwrap().display().to_string();
        // Sections of the README named in prose.
        for quote in ["README.md, \"", "README.md \""] {
            for (i, _) in text.match_indices(quote) {
                let rest = &text[i + quote.len()..];
                let section = &rest[..rest.find('"').unwrap_or(rest.len())];
                if !readme_headings.iter().any(|h| h == section) {
                    bad.push(format!("{name}: README.md has no section \"{section}\""));
                }
            }
        }
        // Relative Markdown links to .md files.
        for (i, _) in text.match_indices("](") {
            let rest = &text[i + 2..];
            let Some(end) = rest.find(')') else { continue };
            let target = &rest[..end];
            if target.contains("://") || !target.split('#').next().unwrap().ends_with(".md") {
                continue;
            }
            let (file, anchor) = match target.split_once('#') {
                Some((f, a)) => (f, Some(a)),
                None => (target, None),
            };
            let path = doc.parent().unwrap().join(file);
            let Ok(linked) = std::fs::read_to_string(&path) else {
                bad.push(format!("{name}: link to missing {target}"));
                continue;
            };
            if let Some(a) = anchor
                && !headings(&linked).iter().any(|h| slug(h) == a)
            {
                bad.push(format!("{name}: {file} has no heading #{a}"));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}
