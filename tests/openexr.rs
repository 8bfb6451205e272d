//! The EXR that `phongrt render` writes, read by OpenEXR's own `exrheader` (Debian package openexr).
//! `.ci/run` installs it and sets PHONGRT_REQUIRE_OPENEXR=1, so CI fails rather than skip; elsewhere
//! the test says "SKIPPED" (past the test harness's output capture) when the tool is missing.

mod common;

use std::process::Command;

#[test]
fn openexr_reads_our_files() {
    let Ok(probe) = Command::new("exrheader").arg("--help").output() else {
        assert!(
            std::env::var_os("PHONGRT_REQUIRE_OPENEXR").is_none(),
            "exrheader is required (PHONGRT_REQUIRE_OPENEXR is set) but missing"
        );
        common::skip(
            "openexr_reads_our_files",
            "exrheader not installed (apt-get install openexr)",
        );
        return;
    };
    let _ = probe;
    let dir = std::env::temp_dir().join(format!("phongrt-openexr-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("point.exr");
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/point.toml");
    let status = Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(["render", scene, "-o"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let header = Command::new("exrheader").arg(&out).output().unwrap();
    assert!(
        header.status.success(),
        "exrheader failed: {}",
        String::from_utf8_lossy(&header.stderr)
    );
    let text = String::from_utf8_lossy(&header.stdout);
    for ch in ["A", "B", "G", "R"] {
        assert!(
            text.contains(&format!("    {ch}, 32-bit floating-point")),
            "channel {ch} missing:\n{text}"
        );
    }
    assert!(text.contains("(0 0) - (639 479)"), "data window:\n{text}");
    assert!(
        text.contains("phongrt.samples (type string): \"4\""),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
