//! The conventions of command-line tools: --version, shell completions, a man page, and every
//! command's --help stating its exit codes.

use std::process::Command;

fn run(args: &[&str]) -> (bool, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(args)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
    )
}

#[test]
fn version_is_the_crate_version() {
    let (ok, out) = run(&["--version"]);
    assert!(ok);
    assert_eq!(out.trim(), format!("phongrt {}", env!("CARGO_PKG_VERSION")));
}

#[test]
fn completions_know_every_command_and_the_override_flags() {
    for (shell, marker) in [
        ("bash", "complete -F _phongrt"),
        ("zsh", "#compdef phongrt"),
        ("fish", "complete -c phongrt"),
    ] {
        let (ok, out) = run(&["completions", shell]);
        assert!(ok, "{shell}");
        assert!(out.contains(marker), "{shell}: no {marker:?}");
        for word in ["render", "batch", "merge", "diff", "report"] {
            assert!(out.contains(word), "{shell} completion lacks {word}");
        }
        for flag in ["samples", "size", "set", "exposure"] {
            // fish spells a long option `-l NAME`, the others `--NAME`.
            let spelt = if shell == "fish" {
                format!("-l {flag}")
            } else {
                format!("--{flag}")
            };
            assert!(out.contains(&spelt), "{shell} completion lacks {spelt}");
        }
    }
    let (ok, _) = run(&["completions", "powershell-of-the-future"]);
    assert!(!ok);
}

#[test]
fn man_page_is_roff_and_lists_the_commands() {
    let (ok, out) = run(&["man"]);
    assert!(ok);
    assert!(
        out.contains(".TH phongrt 1"),
        "{}",
        &out[..out.len().min(300)]
    );
    for word in ["render", "batch", "merge", "diff", "report", "completions"] {
        assert!(out.contains(word), "man page lacks {word}");
    }
}

#[test]
fn every_command_s_help_lists_its_exit_codes() {
    for cmd in ["render", "batch", "merge", "diff", "report"] {
        let (ok, out) = run(&[cmd, "--help"]);
        assert!(ok, "{cmd} --help");
        assert!(
            out.contains("Exit code"),
            "{cmd} --help has no exit codes:\n{out}"
        );
    }
}
