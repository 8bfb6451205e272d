//! `cargo build` and `cargo test` must resolve the same features for every crate phongrt's binary
//! uses, so that the README's two commands (`cargo run --release`, then `cargo test --release`) share
//! one build of the dependencies; only the test-only crates and phongrt itself are compiled again.
//! (Cargo.toml names a few indirect dependencies with the features the test-only crates switch on.)

use std::collections::BTreeMap;
use std::process::Command;

/// `package version` → its features, for the graph cargo resolves with `edges`.
fn features(edges: &str) -> BTreeMap<String, String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml");
    let out = Command::new(cargo)
        .args([
            "tree",
            "--offline",
            "--manifest-path",
            manifest,
            "--prefix",
            "none",
        ])
        .args(["-e", edges, "-f", "{p}|{f}"])
        .output()
        .expect("cannot run cargo tree");
    assert!(
        out.status.success(),
        "cargo tree failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let (p, f) = l.trim_end_matches(" (*)").split_once('|')?;
            // `{p}` ends in the source path for the root crate only; keep name and version.
            let p: String = p.split_whitespace().take(2).collect::<Vec<_>>().join(" ");
            Some((p, f.to_string()))
        })
        .collect()
}

#[test]
fn test_only_crates_do_not_change_the_features_of_the_binary_s_dependencies() {
    let build = features("normal,build");
    let test = features("normal,build,dev");
    assert!(build.len() > 30, "cargo tree listed too little: {build:?}");
    let changed: Vec<String> = build
        .iter()
        .filter_map(|(p, f)| {
            let t = test.get(p)?;
            (t != f).then(|| format!("{p}: build [{f}] vs test [{t}]"))
        })
        .collect();
    assert!(
        changed.is_empty(),
        "these crates would be compiled twice; add their test features in Cargo.toml:\n{}",
        changed.join("\n")
    );
}
