//! Malformed files. Property tests (proptest) on the scene parser + compiler
//! (`SceneFile::parse` then `Scene::compile`) and on the OBJ (+MTL) path (`TriMesh::load_obj`, alone and
//! through a scene), with random TOML-ish text, mutations of the bundled scenes, random OBJ/MTL text and
//! random bytes.
//!
//! Properties, for every case:
//! - it never panics (each case runs in its own thread under `catch_unwind`);
//! - it never hangs (each case must finish within [`DEADLINE`], else the property fails);
//! - it never allocates without bound: a counting global allocator records, per thread, the largest
//!   single allocation and the total allocated while the case runs; both must stay below
//!   [`MAX_ONE_ALLOCATION`] / [`MAX_TOTAL_ALLOCATION`] (inputs are at most a few hundred KiB, so a
//!   `width × height` film or a mesh sized from a declared index would exceed them);
//! - it gives `Ok`, or an `Error` whose `Display` names the file (the scene file, or the OBJ).
//!
//! CI runs [`CI_CASES`] cases per property. The long run (≥ 100k cases in all) is
//!
//! ```text
//! PHONGRT_FUZZ_CASES=20000 cargo test --release --test fuzz
//! ```
//!
//! (8 properties × 20,000 = 160,000 cases; `PROPTEST_CASES` is honoured too).

use proptest::prelude::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use phongrt::description::SceneFile;
use phongrt::scene::Scene;
use phongrt::scene::mesh::TriMesh;

// ---------------------------------------------------------------------------------------------
// Bounds.

/// Cases per property in CI.
const CI_CASES: u32 = 256;
/// Wall-clock limit per case.
const DEADLINE: Duration = Duration::from_secs(2);
/// Largest single allocation a case may make (on its own thread).
const MAX_ONE_ALLOCATION: usize = 64 << 20;
/// Total bytes a case may allocate (on its own thread), freed or not.
const MAX_TOTAL_ALLOCATION: u64 = 1 << 30;

fn cases() -> u32 {
    ["PHONGRT_FUZZ_CASES", "PROPTEST_CASES"]
        .iter()
        .find_map(|k| std::env::var(k).ok()?.parse().ok())
        .unwrap_or(CI_CASES)
}

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: cases(),
        // Shrinking a hang would take DEADLINE per step; keep it short.
        max_shrink_iters: 256,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

// ---------------------------------------------------------------------------------------------
// A counting allocator: per-thread largest allocation and total bytes allocated.

struct Counting;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
    static TOTAL: Cell<u64> = const { Cell::new(0) };
}

fn note(size: usize) {
    // `try_with`: thread-locals may already be gone while a thread shuts down.
    let _ = LARGEST.try_with(|c| c.set(c.get().max(size)));
    let _ = TOTAL.try_with(|c| c.set(c.get().saturating_add(size as u64)));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// What one case did.
struct Outcome {
    /// `Ok(())` or the error's `Display`.
    result: Result<(), String>,
    largest: usize,
    total: u64,
    took: Duration,
}

/// Runs `f` on a fresh thread with a deadline, catching panics and measuring allocation.
fn bounded(
    f: impl FnOnce() -> Result<(), String> + Send + 'static,
) -> Result<Outcome, TestCaseError> {
    let (tx, rx) = std::sync::mpsc::channel();
    let t0 = Instant::now();
    std::thread::Builder::new()
        .name("fuzz-case".into())
        .spawn(move || {
            LARGEST.with(|c| c.set(0));
            TOTAL.with(|c| c.set(0));
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
            let largest = LARGEST.with(|c| c.get());
            let total = TOTAL.with(|c| c.get());
            let _ = tx.send((r, largest, total));
        })
        .map_err(|e| TestCaseError::fail(format!("cannot spawn: {e}")))?;
    match rx.recv_timeout(DEADLINE) {
        Err(_) => Err(TestCaseError::fail(format!(
            "case did not finish within {DEADLINE:?} (hang?)"
        ))),
        Ok((Err(panic), _, _)) => {
            let msg = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            Err(TestCaseError::fail(format!("panicked: {msg}")))
        }
        Ok((Ok(result), largest, total)) => {
            let took = t0.elapsed();
            if largest > MAX_ONE_ALLOCATION {
                return Err(TestCaseError::fail(format!(
                    "one allocation of {largest} bytes (limit {MAX_ONE_ALLOCATION})"
                )));
            }
            if total > MAX_TOTAL_ALLOCATION {
                return Err(TestCaseError::fail(format!(
                    "{total} bytes allocated in all (limit {MAX_TOTAL_ALLOCATION})"
                )));
            }
            Ok(Outcome {
                result,
                largest,
                total,
                took,
            })
        }
    }
}

/// The error (if any) must name `file`.
fn names_file(outcome: &Outcome, file: &Path) -> Result<(), TestCaseError> {
    if let Err(msg) = &outcome.result {
        let name = file.display().to_string();
        prop_assert!(msg.contains(&name), "error does not name {name}: {msg:?}");
        prop_assert!(msg.len() > name.len() + 2, "error says nothing: {msg:?}");
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// The operations under test.

/// Where fuzzed scene text claims to live: the bundled scenes' folder, so that `file =
/// "meshes/torus.obj"` resolves to the shipped mesh (only read, never written).
fn scene_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join("fuzz-case.toml")
}

/// Parse and compile scene text; an error's Display, or Ok.
fn parse_and_compile(path: &Path, text: String) -> Result<(), String> {
    let file = SceneFile::parse(path, text).map_err(|e| e.to_string())?;
    let scene = Scene::compile(&file).map_err(|e| e.to_string())?;
    // What compiled must be usable: finite camera, lights and materials.
    assert!(scene.camera().eye.is_finite() && scene.camera().forward.is_finite());
    assert!(scene.materials().iter().all(|m| m.shininess.is_finite()));
    Ok(())
}

fn check_scene_text(text: String) -> Result<Outcome, TestCaseError> {
    let path = scene_path();
    let p = path.clone();
    let outcome = bounded(move || parse_and_compile(&p, text))?;
    names_file(&outcome, &path)?;
    Ok(outcome)
}

/// A per-case scratch folder (thread id + counter), removed afterwards.
struct Scratch(PathBuf);

impl Scratch {
    fn new() -> Scratch {
        static N: AtomicU64 = AtomicU64::new(0);
        let d = std::env::temp_dir().join(format!(
            "phongrt-fuzz-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Writes the OBJ (and MTL) and loads it, alone and through a scene.
fn check_obj(
    obj: Vec<u8>,
    mtl: Option<Vec<u8>>,
    out: &mut Vec<Outcome>,
) -> Result<(), TestCaseError> {
    let dir = Scratch::new();
    let obj_path = dir.0.join("case.obj");
    std::fs::write(&obj_path, &obj).unwrap();
    if let Some(mtl) = &mtl {
        std::fs::write(dir.0.join("case.mtl"), mtl).unwrap();
    }
    // 1. TriMesh::load_obj alone.
    let p = obj_path.clone();
    let outcome = bounded(move || {
        let mesh = TriMesh::load_obj(&p).map_err(|e| e.to_string())?;
        assert_eq!(mesh.normals.len(), mesh.positions.len());
        assert_eq!(mesh.material_ids.len(), mesh.triangles.len());
        assert!(mesh.positions.iter().all(|v| v.is_finite()));
        assert!(mesh.normals.iter().all(|n| n.is_finite()));
        for t in &mesh.triangles {
            assert!(t.iter().all(|&i| (i as usize) < mesh.positions.len()));
        }
        Ok(())
    })?;
    names_file(&outcome, &obj_path)?;
    out.push(outcome);
    // 2. Through a scene (compile builds the BVH too).
    let scene_path = dir.0.join("scene.toml");
    let text = "[image]\nwidth = 4\nheight = 3\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n\
                [[light]]\nkind = \"point\"\nposition = [1, 2, 3]\n\
                [[object]]\nkind = \"mesh\"\nfile = \"case.obj\"\nscale = 2\n"
        .to_string();
    let sp = scene_path.clone();
    let outcome = bounded(move || parse_and_compile(&sp, text))?;
    // A mesh error names the OBJ first and the scene file after it.
    names_file(&outcome, &obj_path)?;
    names_file(&outcome, &scene_path)?;
    out.push(outcome);
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Generators.

const SCENES: &[&str] = &[
    "ambient.toml",
    "ambient_diffuse.toml",
    "ambient_diffuse_specular.toml",
    "attenuation_linear.toml",
    "attenuation_none.toml",
    "attenuation_quadratic.toml",
    "directional.toml",
    "headlight.toml",
    "mesh_torus.toml",
    "phong_specular.toml",
    "point.toml",
    "spot_30.toml",
    "spot_30_dropoff_5.toml",
    "spot_beam.toml",
];

fn bundled(i: usize) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(SCENES[i % SCENES.len()]);
    std::fs::read_to_string(&p).unwrap()
}

/// Numbers that break naive code: overflow to f32 infinity, signed zero, subnormals, huge integers,
/// TOML's nan/inf, boundary values of the scene format's ranges.
const EXTREMES: &[&str] = &[
    "1e39",
    "-1e39",
    "3.4028235e38",
    "-3.4028235e38",
    "1e308",
    "-0.0",
    "0",
    "0.0",
    "1e-45",
    "1e-39",
    "nan",
    "+inf",
    "-inf",
    "-nan",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967295",
    "4294967296",
    "2147483648",
    "65536",
    "65537",
    "100000",
    "1000000",
    "-1",
    "1",
    "180",
    "180.0000001",
    "90",
    "90.00001",
    "0.00001",
    "1e-30",
    "1e30",
    "360",
    "1e9",
    "0x10",
    "1_000",
    "01",
    "1.",
    ".5",
    "1e",
    "--1",
    "true",
    "\"1\"",
    "[1, 2, 3]",
    "[1e39, 0, 0]",
    "[0, 0, 0]",
    "[nan, 0, 1]",
    "[-0.0, -0.0, -0.0]",
    "[1, 2]",
    "[1, 2, 3, 4]",
    "{}",
];

/// Keys and values of the scene format, for TOML-ish text.
const TABLES: &[&str] = &[
    "[image]",
    "[camera]",
    "[lighting]",
    "[[light]]",
    "[[material]]",
    "[[object]]",
    "[image",
    "[[x]]",
    "[light]",
    "[camera.eye]",
];
const KEYS: &[&str] = &[
    "width",
    "height",
    "samples",
    "background",
    "output",
    "eye",
    "look_at",
    "up",
    "projection",
    "fov_y",
    "global_ambient",
    "specular_model",
    "local_viewer",
    "two_sided",
    "kind",
    "position",
    "direction",
    "ambient",
    "diffuse",
    "specular",
    "attenuation",
    "spot_cutoff",
    "spot_exponent",
    "shadows",
    "name",
    "emission",
    "shininess",
    "center",
    "radius",
    "point",
    "normal",
    "file",
    "material",
    "scale",
    "rotate",
    "translate",
    "bogus",
    "width.x",
];
const STRINGS: &[&str] = &[
    "\"point\"",
    "\"spot\"",
    "\"directional\"",
    "\"headlight\"",
    "\"sphere\"",
    "\"plane\"",
    "\"mesh\"",
    "\"orthographic\"",
    "\"perspective\"",
    "\"blinn\"",
    "\"phong\"",
    "\"m\"",
    "\"\"",
    "\"meshes/torus.obj\"",
    "\"/dev/zero\"",
    "\"/\"",
    "\"missing.obj\"",
    "\"../scenes\"",
    "\"out.exr\"",
    "'''x\ny'''",
    "\"\\u0000\"",
    "\"é\"",
];

fn pick(list: &'static [&'static str]) -> impl Strategy<Value = &'static str> {
    (0..list.len()).prop_map(move |i| list[i])
}

/// One line of TOML-ish text.
fn toml_line() -> impl Strategy<Value = String> {
    let value = prop_oneof![
        pick(EXTREMES).prop_map(str::to_string),
        pick(STRINGS).prop_map(str::to_string),
        (-1000.0f64..1000.0).prop_map(|x| format!("{x}")),
        prop::array::uniform3(-10.0f64..10.0)
            .prop_map(|a| format!("[{}, {}, {}]", a[0], a[1], a[2])),
        (0u32..5000).prop_map(|x| x.to_string()),
        "[ -~]{0,12}",
    ];
    prop_oneof![
        3 => pick(TABLES).prop_map(str::to_string),
        8 => (pick(KEYS), value).prop_map(|(k, v)| format!("{k} = {v}")),
        1 => "[ -~]{0,40}",
        1 => Just(String::new()),
    ]
}

/// Keys per table, so that many cases get past the parser into `compile`.
const SECTIONS: &[(&str, &[&str])] = &[
    (
        "[[light]]",
        &[
            "kind",
            "position",
            "direction",
            "ambient",
            "diffuse",
            "specular",
            "attenuation",
            "spot_cutoff",
            "spot_exponent",
            "shadows",
        ],
    ),
    (
        "[[material]]",
        &[
            "name",
            "emission",
            "ambient",
            "diffuse",
            "specular",
            "shininess",
        ],
    ),
    (
        "[[object]]",
        &[
            "kind",
            "center",
            "radius",
            "point",
            "normal",
            "file",
            "material",
            "scale",
            "rotate",
            "translate",
        ],
    ),
    (
        "[lighting]",
        &[
            "global_ambient",
            "specular_model",
            "local_viewer",
            "two_sided",
        ],
    ),
];

/// A plausible value for a key (and sometimes an extreme or a wrong type).
fn value_for(key: &'static str) -> BoxedStrategy<String> {
    let num = prop_oneof![
        6 => (-5.0f64..5.0).prop_map(|x| format!("{x}")),
        1 => pick(EXTREMES).prop_map(str::to_string),
    ];
    let vec3 = prop_oneof![
        8 => prop::array::uniform3(-5.0f64..5.0).prop_map(|a| format!("[{}, {}, {}]", a[0], a[1], a[2])),
        1 => pick(EXTREMES).prop_map(str::to_string),
    ];
    match key {
        "kind" => pick(&[
            "\"point\"",
            "\"spot\"",
            "\"directional\"",
            "\"headlight\"",
            "\"sphere\"",
            "\"plane\"",
            "\"mesh\"",
            "\"cube\"",
        ])
        .prop_map(str::to_string)
        .boxed(),
        "specular_model" => pick(&["\"blinn\"", "\"phong\"", "\"gouraud\""])
            .prop_map(str::to_string)
            .boxed(),
        "local_viewer" | "two_sided" | "shadows" => pick(&["true", "false", "1"])
            .prop_map(str::to_string)
            .boxed(),
        "name" | "material" => pick(&["\"a\"", "\"b\"", "\"\""])
            .prop_map(str::to_string)
            .boxed(),
        "file" => pick(&[
            "\"meshes/torus.obj\"",
            "\"missing.obj\"",
            "\"/dev/zero\"",
            "\"meshes\"",
            "\"ambient.toml\"",
        ])
        .prop_map(str::to_string)
        .boxed(),
        "radius" | "spot_cutoff" | "spot_exponent" | "shininess" => num.boxed(),
        "scale" => prop_oneof![num, vec3].boxed(),
        _ => vec3.boxed(),
    }
}

fn section() -> impl Strategy<Value = String> {
    (0..SECTIONS.len())
        .prop_flat_map(|i| {
            let (header, keys) = SECTIONS[i];
            let line = (0..keys.len()).prop_flat_map(move |k| {
                let key = keys[k];
                value_for(key).prop_map(move |v| format!("{key} = {v}"))
            });
            (Just(header), prop::collection::vec(line, 0..7))
        })
        .prop_map(|(h, lines)| format!("{h}\n{}\n", lines.join("\n")))
}

/// Either structured scenes (a valid [image] and [camera], then tables with their own keys and
/// mostly plausible values), or free TOML-ish lines over a valid skeleton.
fn tomlish() -> impl Strategy<Value = String> {
    let structured = (
        (1u32..64, 1u32..64, 1u32..8),
        prop::collection::vec(section(), 0..8),
    )
        .prop_map(|((w, h, spp), sections)| {
            format!(
                "[image]\nwidth = {w}\nheight = {h}\nsamples = {spp}\n[camera]\neye = [0, 1, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n{}",
                sections.concat()
            )
        });
    let free = (prop::collection::vec(toml_line(), 0..40), any::<bool>()).prop_map(|(lines, skeleton)| {
        let mut s = String::new();
        if skeleton {
            s.push_str("[image]\nwidth = 8\nheight = 6\n[camera]\neye = [0, 1, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n");
        }
        for l in lines {
            s.push_str(&l);
            s.push('\n');
        }
        s
    });
    prop_oneof![structured, free]
}

#[derive(Clone, Debug)]
enum Mutation {
    FlipBit {
        at: usize,
        bit: u8,
    },
    Delete {
        at: usize,
        len: usize,
    },
    Duplicate {
        at: usize,
        len: usize,
    },
    Insert {
        at: usize,
        what: &'static str,
    },
    /// Replace the k-th number in the text by an extreme value.
    Number {
        k: usize,
        what: &'static str,
    },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        1 => (any::<usize>(), 0u8..8).prop_map(|(at, bit)| Mutation::FlipBit { at, bit }),
        1 => (any::<usize>(), 1usize..64).prop_map(|(at, len)| Mutation::Delete { at, len }),
        1 => (any::<usize>(), 1usize..400).prop_map(|(at, len)| Mutation::Duplicate { at, len }),
        1 => (any::<usize>(), prop_oneof![pick(EXTREMES), pick(STRINGS), pick(TABLES), pick(KEYS)])
            .prop_map(|(at, what)| Mutation::Insert { at, what }),
        4 => (any::<usize>(), pick(EXTREMES)).prop_map(|(k, what)| Mutation::Number { k, what }),
    ]
}

/// Byte ranges of the numbers in `text` (runs of digits with sign, dot, exponent).
fn numbers(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < text.len() {
        if text[i].is_ascii_digit() {
            let mut start = i;
            if start > 0 && (text[start - 1] == b'-' || text[start - 1] == b'+') {
                start -= 1;
            }
            while i < text.len() && (text[i].is_ascii_alphanumeric() || b".+-_".contains(&text[i]))
            {
                i += 1;
            }
            out.push((start, i));
        } else {
            i += 1;
        }
    }
    out
}

fn apply(mut text: Vec<u8>, muts: &[Mutation]) -> Vec<u8> {
    for m in muts {
        let n = text.len().max(1);
        match *m {
            Mutation::FlipBit { at, bit } => {
                if !text.is_empty() {
                    text[at % n] ^= 1 << bit;
                }
            }
            Mutation::Delete { at, len } => {
                let a = at % n;
                let b = (a + len).min(text.len());
                if a < b {
                    text.drain(a..b);
                }
            }
            Mutation::Duplicate { at, len } => {
                let a = at % n;
                let b = (a + len).min(text.len());
                if a < b {
                    let piece = text[a..b].to_vec();
                    text.splice(b..b, piece);
                }
            }
            Mutation::Insert { at, what } => {
                let a = (at % n).min(text.len());
                text.splice(a..a, what.bytes());
            }
            Mutation::Number { k, what } => {
                let nums = numbers(&text);
                if !nums.is_empty() {
                    let (a, b) = nums[k % nums.len()];
                    text.splice(a..b, what.bytes());
                }
            }
        }
    }
    text
}

/// A float for an OBJ line: ordinary, extreme or malformed.
fn obj_float() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => (-3.0f32..3.0).prop_map(|x| format!("{x}")),
        1 => pick(&[
            "nan", "NaN", "inf", "-inf", "1e39", "-1e39", "3.4e38", "-0.0", "0", "1e-45", "1e-40", "x",
            "", "1e", "--1", "0x1p3", "1.5.5",
        ])
        .prop_map(str::to_string),
    ]
}

/// A face index: valid-looking, relative, zero, huge, overflowing or malformed.
fn obj_index() -> impl Strategy<Value = String> {
    prop_oneof![
        8 => (1i64..12).prop_map(|i| i.to_string()),
        2 => (-12i64..0).prop_map(|i| i.to_string()),
        1 => pick(&[
            "0", "1000000000", "-1000000000", "4294967296", "4294967297", "9223372036854775807",
            "-9223372036854775807", "99999999999999999999", "x", "", "1.5",
        ])
        .prop_map(str::to_string),
    ]
}

fn obj_vertex_ref() -> impl Strategy<Value = String> {
    (obj_index(), obj_index(), obj_index(), 0u8..4).prop_map(|(v, t, n, form)| match form {
        0 => v,
        1 => format!("{v}//{n}"),
        2 => format!("{v}/{t}"),
        _ => format!("{v}/{t}/{n}"),
    })
}

fn obj_line() -> impl Strategy<Value = String> {
    let f3 = || prop::collection::vec(obj_float(), 0..5).prop_map(|v| v.join(" "));
    prop_oneof![
        10 => f3().prop_map(|s| format!("v {s}")),
        3 => f3().prop_map(|s| format!("vn {s}")),
        2 => f3().prop_map(|s| format!("vt {s}")),
        10 => prop::collection::vec(obj_vertex_ref(), 0..8).prop_map(|v| format!("f {}", v.join(" "))),
        1 => Just("mtllib case.mtl".to_string()),
        1 => pick(&["mtllib missing.mtl", "mtllib /dev/zero", "mtllib /", "mtllib", "mtllib ."]).prop_map(str::to_string),
        1 => pick(&["usemtl a", "usemtl b", "usemtl", "o x", "o", "g g1", "s 1", "l 1 2", "p 1", "#", "\\"]).prop_map(str::to_string),
        1 => "[ -~]{0,30}",
        // A long line (≈ 100 kB).
        1 => (1usize..4).prop_map(|k| format!("v {} 0 0", "9".repeat(k * 30_000))),
    ]
}

/// Hostile OBJ text, or clean text (good vertices, in-range faces, some normals) so that many
/// cases load and go on to the BVH build.
fn obj_text() -> impl Strategy<Value = String> {
    let hostile = (
        prop::collection::vec((-2.0f32..2.0, -2.0f32..2.0, -2.0f32..2.0), 0..8),
        prop::collection::vec(obj_line(), 0..40),
    )
        .prop_map(|(verts, lines)| {
            // A few good vertices first, so that many faces are in range.
            let mut s = String::new();
            for (x, y, z) in verts {
                s.push_str(&format!("v {x} {y} {z}\n"));
            }
            for l in lines {
                s.push_str(&l);
                s.push('\n');
            }
            s
        });
    let clean = (
        prop::collection::vec((-2i8..3, -2i8..3, -2i8..3), 3..12),
        prop::collection::vec(prop::collection::vec(0usize..64, 3..6), 1..30),
        any::<bool>(),
    )
        .prop_map(|(verts, faces, normals)| {
            // Small integer coordinates: many coincident, collinear and duplicate triangles.
            let n = verts.len();
            let mut s = String::new();
            for (x, y, z) in &verts {
                s.push_str(&format!("v {x} {y} {z}\n"));
                if normals {
                    s.push_str(&format!("vn {} {} {}\n", y, z, x));
                }
            }
            for f in faces {
                let refs: Vec<String> = f
                    .iter()
                    .map(|&i| {
                        let i = i % (2 * n);
                        let idx = if i < n {
                            (i + 1) as i64
                        } else {
                            -((i - n + 1) as i64)
                        };
                        if normals {
                            format!("{idx}//{idx}")
                        } else {
                            idx.to_string()
                        }
                    })
                    .collect();
                s.push_str(&format!("f {}\n", refs.join(" ")));
            }
            s
        });
    prop_oneof![hostile, clean]
}

fn mtl_text() -> impl Strategy<Value = String> {
    let key = pick(&[
        "Ka", "Kd", "Ks", "Ke", "Ns", "Ni", "d", "illum", "map_Kd", "Tr", "newmtl",
    ]);
    let line = prop_oneof![
        4 => (key, prop::collection::vec(obj_float(), 0..5)).prop_map(|(k, v)| format!("{k} {}", v.join(" "))),
        2 => pick(&["newmtl a", "newmtl b", "newmtl", "# c", ""]).prop_map(str::to_string),
        1 => "[ -~]{0,30}",
    ];
    prop::collection::vec(line, 0..16).prop_map(|l| l.join("\n"))
}

// ---------------------------------------------------------------------------------------------
// Properties.

/// Figures of one property's run.
#[derive(Default)]
struct Tally {
    cases: u64,
    ok: u64,
    slowest: Duration,
    largest: usize,
}

impl Tally {
    fn add(&mut self, o: &Outcome) {
        self.cases += 1;
        self.ok += o.result.is_ok() as u64;
        self.slowest = self.slowest.max(o.took);
        self.largest = self.largest.max(o.largest);
    }
}

/// Runs `case` on `cases()` inputs from `strategy` and prints the figures.
fn property<S: Strategy>(
    name: &str,
    strategy: S,
    case: impl Fn(S::Value, &mut Vec<Outcome>) -> Result<(), TestCaseError>,
) where
    S::Value: std::fmt::Debug,
{
    let t0 = Instant::now();
    let tally = std::cell::RefCell::new(Tally::default());
    let mut runner = proptest::test_runner::TestRunner::new(config());
    let result = runner.run(&strategy, |v| {
        let mut outcomes = Vec::new();
        let r = case(v, &mut outcomes);
        let mut t = tally.borrow_mut();
        for o in &outcomes {
            t.add(o);
        }
        r
    });
    let t = tally.into_inner();
    eprintln!(
        "{name}: {} checks (1 or 2 per case, incl. shrinking) in {:.1} s, {} Ok / {} errors naming the file, 0 panics, 0 hangs; slowest {:.1} ms (limit {DEADLINE:?}), largest allocation {} B",
        t.cases,
        t0.elapsed().as_secs_f64(),
        t.ok,
        t.cases - t.ok,
        t.slowest.as_secs_f64() * 1e3,
        t.largest
    );
    if let Err(e) = result {
        panic!("{name}: {e}");
    }
}

/// Random TOML-ish text (a valid skeleton half the time, then random table headers, known keys with
/// extreme values, and garbage).
#[test]
fn scene_random_tomlish() {
    property("scene_random_tomlish", tomlish(), |text, out| {
        out.push(check_scene_text(text)?);
        Ok(())
    });
}

/// The bundled scenes with 1–8 mutations: bit flips, deletions, duplications, insertions, and
/// numbers replaced by extremes (1e39, -0.0, nan, inf, huge integers, range boundaries).
#[test]
fn scene_mutated_bundled() {
    let s = (0..SCENES.len(), prop::collection::vec(mutation(), 1..8));
    property("scene_mutated_bundled", s, |(i, muts), out| {
        let text = apply(bundled(i).into_bytes(), &muts);
        out.push(check_scene_text(
            String::from_utf8_lossy(&text).into_owned(),
        )?);
        Ok(())
    });
}

/// Random bytes as a scene file read from disk (invalid UTF-8 included).
#[test]
fn scene_random_bytes() {
    let s = prop::collection::vec(any::<u8>(), 0..512);
    property("scene_random_bytes", s, |bytes, out| {
        let dir = Scratch::new();
        let path = dir.0.join("bytes.toml");
        std::fs::write(&path, &bytes).unwrap();
        let p = path.clone();
        let outcome = bounded(move || {
            let file = SceneFile::load(&p).map_err(|e| e.to_string())?;
            Scene::compile(&file).map(|_| ()).map_err(|e| e.to_string())
        })?;
        names_file(&outcome, &path)?;
        out.push(outcome);
        Ok(())
    });
}

/// Random OBJ text: NaN/inf/1e39 coordinates, zero, negative, huge and overflowing indices,
/// missing fields, long lines, MTL references (missing, /dev/zero, a folder).
#[test]
fn obj_random_text() {
    property("obj_random_text", obj_text(), |obj, out| {
        check_obj(obj.into_bytes(), None, out)
    });
}

/// Random OBJ text with a random MTL file next to it (short colour lines, bad numbers).
#[test]
fn obj_with_random_mtl() {
    property(
        "obj_with_random_mtl",
        (obj_text(), mtl_text()),
        |(obj, mtl), out| {
            let obj = format!("mtllib case.mtl\nusemtl a\n{obj}");
            check_obj(obj.into_bytes(), Some(mtl.into_bytes()), out)
        },
    );
}

/// The shipped torus with mutations.
#[test]
fn obj_mutated_torus() {
    let torus =
        std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/meshes/torus.obj"))
            .unwrap();
    let s = prop::collection::vec(mutation(), 1..8);
    property("obj_mutated_torus", s, |muts, out| {
        check_obj(apply(torus.clone(), &muts), None, out)
    });
}

/// Random bytes as an OBJ and as its MTL.
#[test]
fn obj_random_bytes() {
    let s = (
        prop::collection::vec(any::<u8>(), 0..512),
        prop::collection::vec(any::<u8>(), 0..256),
    );
    property("obj_random_bytes", s, |(obj, mtl), out| {
        let mut o = b"mtllib case.mtl\n".to_vec();
        o.extend_from_slice(&obj);
        check_obj(o, Some(mtl), out)
    });
}

/// File names of arbitrary Unicode (any scalar value but `/` and NUL, up to 60 characters, cut to the
/// file system's 255 bytes): a scene at that path loads, renders, and its EXR carries the path in
/// `phongrt.scene` exactly (EXR text attributes are written as UTF-8), and OBJ files so named load.
#[test]
fn unicode_file_paths() {
    let name = prop::collection::vec(any::<char>(), 1..60).prop_map(|chars| {
        let mut s = String::new();
        for c in chars.into_iter().filter(|&c| c != '/' && c != '\0') {
            if s.len() + c.len_utf8() + ".toml".len() > 255 {
                break;
            }
            s.push(c);
        }
        s
    });
    property("unicode_file_paths", name, |name, out| {
        if name.is_empty() || name == "." || name == ".." {
            return Ok(());
        }
        let dir = Scratch::new();
        let obj = dir.0.join(format!("{name}.obj"));
        std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        let scene = dir.0.join(format!("{name}.toml"));
        let obj_rel = toml_basic_string(&format!("{name}.obj"));
        std::fs::write(
            &scene,
            format!(
                "[image]\nwidth = 4\nheight = 3\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n\
                 [[object]]\nkind = \"mesh\"\nfile = {obj_rel}\n"
            ),
        )
        .unwrap();
        let exr = dir.0.join(format!("{name}.exr"));
        let (sp, ep) = (scene.clone(), exr.clone());
        let outcome = bounded(move || {
            let scene = Scene::load(&sp).map_err(|e| e.to_string())?;
            let (film, _) = phongrt::render::render(
                &scene,
                &phongrt::render::RenderOptions {
                    threads: Some(1),
                    ..Default::default()
                },
            )
            .map_err(|e| e.to_string())?;
            let label = sp.display().to_string();
            phongrt::film::write_exr(&ep, &film, &vec![("phongrt.scene".into(), label.clone())])
                .map_err(|e| e.to_string())?;
            let back = phongrt::film::read_exr(&ep).map_err(|e| e.to_string())?;
            let got = back.attributes.iter().find(|(k, _)| k == "phongrt.scene");
            assert_eq!(got.map(|(_, v)| v.as_str()), Some(label.as_str()));
            Ok(())
        })?;
        prop_assert!(outcome.result.is_ok(), "{name:?}: {:?}", outcome.result);
        out.push(outcome);
        Ok(())
    });
}

/// `s` as a TOML basic string (quotes, backslashes and control characters escaped).
fn toml_basic_string(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 || c == '\u{7f}' => {
                out.push_str(&format!("\\u{:04X}", c as u32))
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

// ---------------------------------------------------------------------------------------------
// Fixed cases: the inputs the issue names, each checked once with the same properties.

fn scene_with_image(w: &str, h: &str) -> String {
    format!(
        "[image]\nwidth = {w}\nheight = {h}\nsamples = 65536\n[camera]\neye = [0, 1, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n\
         [[object]]\nkind = \"mesh\"\nfile = \"meshes/torus.obj\"\n"
    )
}

/// An image size that passes the memory check must still allocate nothing of its size while
/// loading and compiling (the film is allocated by the render, not before it).
#[test]
fn large_image_allocates_nothing_before_render() {
    for (w, h) in [
        ("100000", "1"),
        ("1", "100000"),
        ("30000", "20000"),
        ("65536", "65536"),
        ("4294967295", "4294967295"),
    ] {
        let o = check_scene_text(scene_with_image(w, h)).unwrap_or_else(|e| panic!("{w}x{h}: {e}"));
        eprintln!(
            "{w}x{h} at 65536 spp: {:?} in {:?}, largest allocation {} B, {} B in all",
            o.result
                .as_ref()
                .map(|_| "compiled")
                .map_err(|e| e.as_str()),
            o.took,
            o.largest,
            o.total
        );
        assert!(
            o.largest < 16 << 20,
            "{w}x{h}: {} B in one allocation",
            o.largest
        );
    }
}

/// Faces naming a vertex 1e9 (or 2^32 + 1, which wraps to 1 in u32) must be refused without
/// allocating for that many vertices.
#[test]
fn huge_face_indices_allocate_nothing() {
    for idx in [
        "1000000000",
        "4294967297",
        "-1000000000",
        "9223372036854775807",
        "0",
    ] {
        let obj = format!("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 {idx}\n");
        let dir = Scratch::new();
        let path = dir.0.join("case.obj");
        std::fs::write(&path, &obj).unwrap();
        let p = path.clone();
        let o =
            bounded(move || TriMesh::load_obj(&p).map(|_| ()).map_err(|e| e.to_string())).unwrap();
        eprintln!(
            "f 1 2 {idx}: {:?}, largest allocation {} B",
            o.result, o.largest
        );
        assert!(o.result.is_err(), "index {idx} accepted");
        names_file(&o, &path).unwrap();
        assert!(o.largest < 1 << 20);
    }
}

/// An MTL with fewer than three numbers on a colour line (`Kd 1 2`): tobj 4.0.5 panics on it
/// (`parse_float3` unwraps a `try_into`). phongrt treats it like any wrong value in a material
/// library: an error naming the OBJ and the MTL line. Found by `obj_with_random_mtl`.
#[test]
fn mtl_with_short_colour_line_is_not_a_panic() {
    let dir = Scratch::new();
    let obj = dir.0.join("case.obj");
    std::fs::write(
        &obj,
        "mtllib case.mtl\nusemtl a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    for mtl in [
        "newmtl a\nKd 1 2\n",
        "newmtl a\nKa 1\n",
        "newmtl a\nKs\n",
        "newmtl a\nKe 0.5 0.5\n",
    ] {
        std::fs::write(dir.0.join("case.mtl"), mtl).unwrap();
        let p = obj.clone();
        let o = bounded(move || TriMesh::load_obj(&p).map(|_| ()).map_err(|e| e.to_string()))
            .unwrap_or_else(|e| panic!("{mtl:?}: {e}"));
        eprintln!("MTL {mtl:?}: {:?}", o.result);
        names_file(&o, &obj).unwrap();
    }
}

/// `mtllib /dev/zero` (an endless file without newlines) must not be read: it would be one
/// unbounded line (a hang and unbounded allocation). Found by `obj_random_text`.
#[test]
fn mtllib_naming_an_endless_file_is_not_read() {
    let dir = Scratch::new();
    let obj = dir.0.join("case.obj");
    std::fs::write(
        &obj,
        "mtllib /dev/zero\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    let p = obj.clone();
    let o = bounded(move || TriMesh::load_obj(&p).map(|_| ()).map_err(|e| e.to_string())).unwrap();
    eprintln!(
        "mtllib /dev/zero: {:?} in {:?}, {} B allocated",
        o.result, o.took, o.total
    );
    names_file(&o, &obj).unwrap();
}

/// Geometry whose bounds overflow f32: obvhs 0.4's CWBVH build panics on an infinite AABB
/// (`bvh2_to_cwbvh.rs`: index out of bounds), and primitives at ±3e38 overflow the scene's extent even
/// when each box is finite. Found by `scene_mutated_bundled` (a sphere center set to 3.4028235e38).
/// phongrt refuses world coordinates beyond ±1e18 (so that differences and squares stay finite) with
/// an error naming the object.
#[test]
fn geometry_beyond_f32_range_is_an_error_not_a_panic() {
    let head = "[image]\nwidth = 4\nheight = 3\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n";
    let sphere =
        |c: &str, r: &str| format!("[[object]]\nkind = \"sphere\"\ncenter = {c}\nradius = {r}\n");
    let mesh = |extra: &str| {
        format!("[[object]]\nkind = \"mesh\"\nfile = \"meshes/torus.obj\"\n{extra}\n")
    };
    let cases = [
        ("sphere at 3.4e38", sphere("[3.4028235e38, 0, 0]", "1")),
        ("sphere of radius 3e38", sphere("[0, 0, 0]", "3e38")),
        (
            "spheres at ±3e38",
            sphere("[3e38, 0, 0]", "1") + &sphere("[-3e38, 0, 0]", "1"),
        ),
        (
            "sphere scaled to 1e30",
            sphere("[0, 0, 0]", "1") + "scale = 1e30\n",
        ),
        ("mesh translated to 3e38", mesh("translate = [3e38, 0, 0]")),
        (
            "meshes at ±3e38",
            mesh("translate = [3e38, 0, 0]") + &mesh("translate = [-3e38, 0, 0]"),
        ),
        ("mesh scaled by 1e36", mesh("scale = 1e36")),
    ];
    for (name, objects) in cases {
        let o =
            check_scene_text(format!("{head}{objects}")).unwrap_or_else(|e| panic!("{name}: {e}"));
        eprintln!("{name}: {:?}", o.result);
        let msg = o.result.expect_err(name);
        assert!(
            msg.contains("object[") && msg.contains("1e18"),
            "{name}: {msg}"
        );
        if name.contains("mesh") {
            assert!(
                msg.starts_with(
                    &scene_path()
                        .with_file_name("meshes")
                        .join("torus.obj")
                        .display()
                        .to_string()
                ),
                "{name}: {msg}"
            );
        }
    }
}
