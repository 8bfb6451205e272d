//! `phongrt man [COMMAND]`: the manual page of phongrt, and one page per command (titled
//! `phongrt-COMMAND`, with that command's own options); an unknown command is exit code 2.

use std::process::Command;

fn phongrt(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn every_command_has_its_own_page() {
    let main = String::from_utf8(phongrt(&["man"]).stdout).unwrap();
    assert!(main.starts_with(".ie"), "roff expected:\n{main}");
    for (command, option) in [
        ("render", "\\-\\-illustrate"),
        ("explain", "\\-\\-pixel"),
        ("diff", "\\-\\-png"),
        ("batch", "\\-\\-shard"),
    ] {
        let out = phongrt(&["man", command]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let page = String::from_utf8(out.stdout).unwrap();
        assert!(
            page.contains(&format!(".TH phongrt-{command} 1")),
            "{command}: title\n{page}"
        );
        assert!(page.contains(option), "{command}: lacks {option}\n{page}");
        assert_ne!(page, main, "{command}");
    }
    // The illustration's colour key and every layer are in render's page (and --help).
    let render = String::from_utf8(phongrt(&["man", "render"]).stdout).unwrap();
    for word in [
        "warm yellow = lit",
        "crimson = cast shadow",
        "primitive",
        "material",
    ] {
        assert!(render.contains(word), "render's page lacks {word}");
    }
    let out = phongrt(&["man", "rendr"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no command 'rendr'") && err.contains("render"),
        "{err}"
    );
    assert!(out.stdout.is_empty());
}
