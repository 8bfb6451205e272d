//! Warnings for legal but probably unintended scenes: printed on stderr, the render still succeeds.

mod common;

use common::TestDir;
use std::process::Command;

const SCENE: &str = r#"[image]
width = 8
height = 6

[camera]
eye = [0, 0, 4]
look_at = [0, 0, 0]
fov_y = 40

[[light]]
kind = "point"
position = [2, 2, 2]
specular = [1, 1, 1]

[[material]]
name = "m"
diffuse = [0.5, 0.5, 0.5]
specular = [0.5, 0.5, 0.5]

[[object]]
kind = "sphere"
center = [0, 0, 0]
radius = 1
material = "m"
"#;

/// Renders `SCENE` with `args`; returns the warning lines.
fn warnings(dir: &TestDir, args: &[&str]) -> Vec<String> {
    let mut all = vec!["render", "s.toml", "-o", "out.exr"];
    all.extend_from_slice(args);
    let o = Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(&all)
        .current_dir(&dir.path)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{all:?}: {err}");
    assert!(dir.join("out.exr").exists());
    err.lines()
        .filter(|l| l.contains("warning:"))
        .map(str::to_string)
        .collect()
}

#[test]
fn legal_but_unintended_scenes_warn_and_still_render() {
    let dir = TestDir::new("warnings");
    dir.write("s.toml", SCENE);
    // A sound scene with layers that can be non-zero: no warning.
    assert_eq!(
        warnings(&dir, &["--aov", "specular,diffuse,light0.occluder"]),
        Vec::<String>::new()
    );
    let cases: &[(&[&str], &[&str])] = &[
        (&["--aov", "fog"], &["`fog`", "no [fog]", "all zero"]),
        (
            &["--aov", "emission"],
            &["`emission`", "no material has emission"],
        ),
        (
            &["--aov", "specular", "--set", "light[0].specular=[0,0,0]"],
            &["`specular`", "no light has a specular colour"],
        ),
        (
            &[
                "--aov",
                "light0.occluder",
                "--set",
                "light[0].shadows=false",
            ],
            &["`light0.occluder`", "shadows = false", "all −1"],
        ),
    ];
    for (args, needles) in cases {
        let w = warnings(&dir, args);
        assert_eq!(w.len(), 1, "{args:?}: {w:?}");
        for n in *needles {
            assert!(w[0].contains(n), "{args:?}: {n:?} missing in {w:?}");
        }
        assert!(w[0].contains("s.toml"), "names the file: {w:?}");
    }
    // No lights at all.
    let unlit = SCENE.replace(
        "[[light]]\nkind = \"point\"\nposition = [2, 2, 2]\nspecular = [1, 1, 1]\n",
        "",
    );
    assert_ne!(unlit, SCENE);
    dir.write("s.toml", unlit);
    let w = warnings(&dir, &[]);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].contains("no [[light]]"), "{w:?}");
}
