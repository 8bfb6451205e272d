//! The examples in README.md and docs/*.md cannot go stale: every ```` ```console ```` block is run.
//!
//! In a console block, a line `$ COMMAND` is a command and the lines after it, up to the next `$ `,
//! are what it prints (stdout and stderr together, in order). In an expected line `[..]` stands for any
//! text (numbers that vary by machine: times, rates); a line `...` stands for any number of lines.
//! `phongrt ...` runs the binary under test and `cargo run --release -- ARGS` runs it with ARGS; other
//! `cargo` commands (`cargo test`, `cargo install`, `cargo bench`) are not run here (they are this
//! suite, or build steps). Each document runs in a fresh folder holding links to the repository's
//! `scenes/` and `docs/`, its blocks in order, so a later command may read an earlier one's output.
//! A command must exit 0 unless its block's expected output ends with `[exit N]`.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;

/// One command of a console block and what it must print.
#[derive(Debug)]
struct Example {
    line: usize,
    command: String,
    expected: Vec<String>,
}

/// The console blocks of a Markdown text, as examples in order.
fn examples(text: &str) -> Vec<Example> {
    let mut out: Vec<Example> = Vec::new();
    let mut in_console = false;
    let mut in_other = false;
    for (i, line) in text.lines().enumerate() {
        let t = line.trim_end();
        if t.starts_with("```") {
            if in_console || in_other {
                in_console = false;
                in_other = false;
            } else if t == "```console" {
                in_console = true;
            } else {
                in_other = true;
            }
            continue;
        }
        if !in_console {
            continue;
        }
        if let Some(cmd) = t.strip_prefix("$ ") {
            out.push(Example {
                line: i + 1,
                command: cmd.to_string(),
                expected: Vec::new(),
            });
        } else if let Some(last) = out.last_mut() {
            last.expected.push(t.to_string());
        } else {
            panic!("line {}: a console block must start with `$ `", i + 1);
        }
    }
    out
}

/// Whether `line` matches `pattern`, where `[..]` in the pattern matches any text.
fn line_matches(pattern: &str, line: &str) -> bool {
    let parts: Vec<&str> = pattern.split("[..]").collect();
    if parts.len() == 1 {
        return pattern == line;
    }
    let (first, last) = (parts[0], parts[parts.len() - 1]);
    if !line.starts_with(first) || !line[first.len()..].ends_with(last) {
        return false;
    }
    let mut rest = &line[first.len()..line.len() - last.len()];
    for p in &parts[1..parts.len() - 1] {
        match rest.find(p) {
            Some(k) => rest = &rest[k + p.len()..],
            None => return false,
        }
    }
    true
}

/// Whether `lines` match `expected`, where a `...` line matches any number of lines.
fn lines_match(expected: &[String], lines: &[&str]) -> bool {
    match expected.split_first() {
        None => lines.is_empty(),
        Some((e, rest)) if e == "..." => (0..=lines.len()).any(|k| lines_match(rest, &lines[k..])),
        Some((e, rest)) => {
            !lines.is_empty() && line_matches(e, lines[0]) && lines_match(rest, &lines[1..])
        }
    }
}

/// The shell command to run for a documented command; `None` for one this suite does not run.
fn runnable(command: &str) -> Option<String> {
    if let Some(args) = command.strip_prefix("cargo run --release -- ") {
        return Some(format!("phongrt {args}"));
    }
    if command.starts_with("cargo ") {
        return None;
    }
    Some(command.to_string())
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn run_document(doc: &Path) -> usize {
    let text = std::fs::read_to_string(doc).unwrap();
    let examples = examples(&text);
    if examples.is_empty() {
        return 0;
    }
    let dir = common::TestDir::new(&format!(
        "docs-{}",
        doc.file_stem().unwrap().to_string_lossy()
    ));
    for sub in ["scenes", "docs", "tests"] {
        std::os::unix::fs::symlink(repo().join(sub), dir.join(sub)).unwrap();
    }
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_phongrt"));
    let path = format!(
        "{}:{}",
        bin.parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut ran = 0;
    for ex in &examples {
        let Some(cmd) = runnable(&ex.command) else {
            continue;
        };
        let (expected, code) = match ex.expected.last().and_then(|l| {
            l.strip_prefix("[exit ")
                .and_then(|c| c.strip_suffix(']'))
                .and_then(|c| c.parse::<i32>().ok())
        }) {
            Some(c) => (&ex.expected[..ex.expected.len() - 1], c),
            None => (&ex.expected[..], 0),
        };
        let out = Command::new("sh")
            .arg("-c")
            .arg(format!("exec 2>&1; {cmd}"))
            .current_dir(&dir.path)
            .env("PATH", &path)
            .env_remove("RUST_BACKTRACE")
            .output()
            .unwrap();
        let printed = String::from_utf8_lossy(&out.stdout);
        let lines: Vec<&str> = printed.lines().map(str::trim_end).collect();
        let here = format!("{}:{}: `{}`", doc.display(), ex.line, ex.command);
        assert_eq!(
            out.status.code(),
            Some(code),
            "{here}: exit code\nprinted:\n{printed}"
        );
        let expected: Vec<String> = expected.iter().map(|l| l.trim_end().to_string()).collect();
        assert!(
            lines_match(&expected, &lines),
            "{here}: output differs from the document\nexpected:\n{}\nprinted:\n{printed}",
            expected.join("\n")
        );
        ran += 1;
    }
    ran
}

#[test]
fn the_matcher_matches_what_it_should() {
    assert!(line_matches(
        "render [..] s, [..] Mrays/s",
        "render 0.1 s, 21.5 Mrays/s"
    ));
    assert!(!line_matches("render [..] s", "render 0.1 ms"));
    assert!(line_matches("exact", "exact"));
    assert!(!line_matches("exact", "exact!"));
    let e = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    assert!(lines_match(&e(&["a", "...", "z"]), &["a", "b", "c", "z"]));
    assert!(lines_match(&e(&["a", "...", "z"]), &["a", "z"]));
    assert!(!lines_match(&e(&["a", "...", "z"]), &["a", "b"]));
    assert!(!lines_match(&e(&["a"]), &["a", "b"]));
}

#[test]
fn every_console_example_in_the_readme_and_docs_prints_what_it_shows() {
    let mut docs = vec![repo().join("README.md")];
    let mut more: Vec<PathBuf> = std::fs::read_dir(repo().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    more.sort();
    docs.extend(more);
    let ran: usize = docs.iter().map(|d| run_document(d)).sum();
    assert!(ran >= 8, "only {ran} documented commands ran");
}

#[test]
fn documents_link_only_inside_the_repository() {
    let mut docs = vec![repo().join("README.md")];
    for e in std::fs::read_dir(repo().join("docs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|e| e == "md") {
            docs.push(p);
        }
    }
    for d in docs {
        let text = std::fs::read_to_string(&d).unwrap();
        for (i, line) in text.lines().enumerate() {
            for link in line.split("](").skip(1) {
                let target = link.split(')').next().unwrap_or("");
                let file = target.split('#').next().unwrap_or("");
                if file.is_empty() || file.starts_with("http") {
                    continue;
                }
                let resolved = d.parent().unwrap().join(file).canonicalize();
                let inside = resolved
                    .as_ref()
                    .is_ok_and(|r| r.starts_with(repo().canonicalize().unwrap()));
                assert!(
                    inside,
                    "{}:{}: link to {target}, which is not a file of the repository",
                    d.display(),
                    i + 1
                );
            }
        }
    }
}

/// `docs/images.sh` regenerates every picture of docs/: run small, it must write each `docs/*.png`
/// (and nothing else), each a PNG that decodes.
#[test]
fn every_docs_picture_is_made_by_docs_images_sh() {
    let dir = common::TestDir::new("docs-images");
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_phongrt"));
    let path = format!(
        "{}:{}",
        bin.parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let out = Command::new("sh")
        .arg(repo().join("docs/images.sh"))
        .arg(&dir.path)
        .arg("small")
        .current_dir(repo())
        .env("PATH", &path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "docs/images.sh failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let pngs = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".png"))
            .collect();
        v.sort();
        v
    };
    let made = pngs(&dir.path);
    assert_eq!(
        made,
        pngs(&repo().join("docs")),
        "docs/*.png vs what docs/images.sh makes"
    );
    for name in &made {
        let img = image::open(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(
            img.width() >= 64 && img.height() >= 48,
            "{name}: {}x{}",
            img.width(),
            img.height()
        );
    }
}
