//! The Python module (python/): builds the wheel with maturin into a temporary virtual environment
//! and runs its pytest suite (python/tests/), printing pytest's output.
//!
//! Needs a `python3` (3.9 or newer) with `maturin`, `pytest`, `numpy` and `dask[distributed]`
//! importable (`.ci/run` installs them); the venv sees them through `--system-site-packages`, so
//! nothing is downloaded here. Without them the test is skipped, unless `PHONGRT_REQUIRE_PYTHON` is
//! set (CI), where it fails instead.
//!
//! The wheel is built from this workspace into its own target folder (`cargo rustc --release` of
//! python/), so phongrt's compiled library and dependencies are reused.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn required() -> bool {
    std::env::var_os("PHONGRT_REQUIRE_PYTHON").is_some()
}

/// Skips (outside CI) or fails (in CI) with `why`.
fn missing(why: &str) {
    assert!(!required(), "PHONGRT_REQUIRE_PYTHON is set but {why}");
    eprintln!("skipped: {why}");
}

fn python() -> String {
    std::env::var("PHONGRT_PYTHON").unwrap_or_else(|_| "python3".into())
}

fn has_modules(py: &str) -> Result<(), String> {
    let out = Command::new(py)
        .args([
            "-c",
            "import sys; assert sys.version_info >= (3, 9), sys.version\n\
             import maturin, pytest, numpy, dask, distributed",
        ])
        .output()
        .map_err(|e| format!("cannot run {py}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{py} lacks maturin, pytest, numpy or dask[distributed] (pip install maturin pytest numpy 'dask[distributed]'): {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

fn run(cmd: &mut Command, what: &str) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {what}: {e}"));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{what} failed:\n{text}");
    text
}

fn venv_python(venv: &Path) -> PathBuf {
    venv.join("bin").join("python")
}

#[test]
fn python_module_builds_installs_and_passes_its_tests() {
    let py = python();
    if let Err(why) = has_modules(&py) {
        return missing(&why);
    }
    let tmp = std::env::temp_dir().join(format!("phongrt-python-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    let venv = tmp.join("venv");
    let wheels = tmp.join("wheels");

    // 1. The wheel (release, this workspace's target folder) and a venv with it installed.
    let t0 = std::time::Instant::now();
    let maturin = run(
        Command::new(&py)
            .args(["-m", "maturin", "build", "--release", "--quiet", "-o"])
            .arg(&wheels)
            .arg("--manifest-path")
            .arg(root().join("python/Cargo.toml"))
            .arg("--interpreter")
            .arg(&py)
            .env("CARGO_TARGET_DIR", root().join("target")),
        "maturin build",
    );
    let build_s = t0.elapsed().as_secs_f64();
    let wheel = std::fs::read_dir(&wheels)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "whl"))
        .unwrap_or_else(|| panic!("maturin wrote no wheel:\n{maturin}"));
    let name = wheel.file_name().unwrap().to_string_lossy().to_string();
    assert!(
        name.starts_with("phongrt-") && name.contains("-cp39-abi3-"),
        "expected one abi3 wheel for CPython >= 3.9, got {name}"
    );
    run(
        Command::new(&py)
            .args(["-m", "venv", "--system-site-packages"])
            .arg(&venv),
        "python -m venv",
    );
    run(
        Command::new(venv_python(&venv))
            .args(["-m", "pip", "install", "--quiet", "--no-deps", "--no-index"])
            .arg(&wheel),
        "pip install the wheel",
    );
    let _ = std::io::Write::write_all(
        &mut std::io::stderr(),
        format!("\nwheel {name} built in {build_s:.1} s\n").as_bytes(),
    );

    // 2. pytest, from the repository root (the tests use scenes/ and docs/ by relative path).
    let out = Command::new(venv_python(&venv))
        .args([
            "-m",
            "pytest",
            "-v",
            "-p",
            "no:cacheprovider",
            "python/tests",
        ])
        .current_dir(root())
        .env("PHONGRT_BIN", env!("CARGO_BIN_EXE_phongrt"))
        .env("PHONGRT_TMP", &tmp)
        .output()
        .expect("cannot run pytest");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // Straight to the process's stderr, past the test harness's capture, so that pytest's report
    // is part of `cargo test`'s output whether or not the test passes.
    use std::io::Write;
    let _ =
        std::io::stderr().write_all(format!("\n--- pytest python/tests ---\n{text}").as_bytes());
    let _ = std::fs::remove_dir_all(&tmp);
    assert!(out.status.success(), "pytest failed (output above)");
}
