//! Every ray kernel this CPU can run gives the same bits as the portable one: whole renders of every
//! bundled scene (all layers), and randomized ray queries, packets against one-ray queries.

mod common;

use common::{Rng, closest, occluder};
use glam::Vec3A;
use phongrt::accel::Kernel;
use phongrt::aov::Aov;
use phongrt::description::SceneFile;
use phongrt::film::Film;
use phongrt::geometry::Ray;
use phongrt::render::{RenderOptions, render};
use phongrt::scene::{Hits, OccluderScratch, Rays, Scene, ShadowQuery};
use std::path::{Path, PathBuf};

/// Loads a scene file at a reduced size (a multiple of the tile size plus a ragged edge), or `None`
/// when a mesh it names is missing (the bench models may live outside the checkout).
fn load_small(path: &Path, width: u32, height: u32) -> Option<Scene> {
    let mut file = SceneFile::load(path).unwrap_or_else(|e| panic!("{e}"));
    file.desc.image.width = width;
    file.desc.image.height = height;
    for o in &file.desc.objects {
        if let Some(rel) = &o.get_ref().file
            && !file.resolve(rel).exists()
        {
            eprintln!("{}: skipped, {rel} is missing", path.display());
            return None;
        }
    }
    Some(Scene::compile(&file).unwrap_or_else(|e| panic!("{e}")))
}

/// Every layer the scene can have.
fn all_layers(scene: &Scene) -> Vec<Aov> {
    let mut names = vec![
        "emission".to_string(),
        "ambient".into(),
        "diffuse".into(),
        "specular".into(),
        "fog".into(),
        "normal".into(),
        "depth".into(),
        "position".into(),
    ];
    for i in 0..scene.lights().len() {
        for suffix in ["", ".shadow", ".visibility", ".occluder"] {
            names.push(format!("light{i}{suffix}"));
        }
    }
    Aov::parse_list(names.iter().map(String::as_str), scene.lights().len()).unwrap()
}

fn render_on(scene: &mut Scene, kernel: Kernel, aovs: &[Aov]) -> Film {
    scene.set_kernel(kernel);
    let opts = RenderOptions {
        threads: Some(2),
        aovs: aovs.to_vec(),
        ..Default::default()
    };
    render(scene, &opts).unwrap().0
}

/// Bit-for-bit equality of two films, naming the first differing value.
fn assert_same_bits(a: &Film, b: &Film, what: &str) {
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for (i, (pa, pb)) in a.rgba.iter().zip(&b.rgba).enumerate() {
        assert_eq!(bits(pa), bits(pb), "{what}: pixel {i}: {pa:?} vs {pb:?}");
    }
    assert_eq!(a.layers().len(), b.layers().len(), "{what}: layer count");
    for ((na, la), (nb, lb)) in a.layers().iter().zip(b.layers()) {
        assert_eq!(na, nb);
        if let Some(i) = (0..la.len()).find(|&i| la[i].to_bits() != lb[i].to_bits()) {
            panic!("{what}: layer {na} pixel {i}: {} vs {}", la[i], lb[i]);
        }
    }
}

fn bundled_scenes() -> Vec<PathBuf> {
    let mut v = Vec::new();
    for dir in ["scenes", "scenes/bench"] {
        for e in std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                v.push(p);
            }
        }
    }
    v.sort();
    v
}

#[test]
fn every_kernel_renders_every_bundled_scene_like_portable() {
    let kernels = Kernel::available_all();
    eprintln!("kernels here: {kernels:?}");
    let mut rendered = 0;
    for path in bundled_scenes() {
        let Some(mut scene) = load_small(&path, 77, 45) else {
            continue;
        };
        let aovs = all_layers(&scene);
        let reference = render_on(&mut scene, Kernel::Portable, &aovs);
        assert!(reference.rgba.iter().any(|p| p[3] > 0.0) || scene.triangle_count() == 0);
        for &k in &kernels[1..] {
            let film = render_on(&mut scene, k, &aovs);
            assert_same_bits(&reference, &film, &format!("{} on {k:?}", path.display()));
        }
        rendered += 1;
    }
    assert!(rendered >= 20, "only {rendered} scenes rendered");
}

impl Rng {
    /// Uniform in [-1, 1).
    fn signed(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 23) as f32 - 1.0
    }
    fn unit(&mut self) -> Vec3A {
        loop {
            let v = Vec3A::new(self.signed(), self.signed(), self.signed());
            if v.length_squared() > 1e-4 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }
}

/// A torus above a ground quad and a sphere-free scene, so that every query runs in packets.
fn test_scene() -> Scene {
    common::compile_in(&meshes(), TEST_SCENE)
}

fn meshes() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/meshes")
}

/// [`test_scene`]'s description.
const TEST_SCENE: &str = r#"
[image]
width = 64
height = 64
[camera]
eye = [0, 2, 5]
look_at = [0, 0, 0]
up = [0, 1, 0]
fov_y = 40
[[light]]
kind = "point"
position = [2, 4, 3]
[[object]]
kind = "mesh"
file = "torus.obj"
rotate = [30, 20, 0]
[[object]]
kind = "mesh"
file = "quad.obj"
scale = [4, 1, 4]
translate = [0, -1, 0]
[[object]]
kind = "mesh"
file = "lowpoly_sphere.obj"
scale = 0.5
translate = [1.2, 0.3, 0.4]
"#;

/// Rays: bundles of 64 nearly parallel rays from one point (primary-like), bundles ending at one
/// point (shadow-like), fully random rays, and axis-aligned rays with ±0 components.
fn test_rays(rng: &mut Rng) -> Vec<Ray> {
    let mut rays = Vec::new();
    for _ in 0..24 {
        let o = Vec3A::new(rng.signed(), 1.5 + rng.signed(), 5.0) * 1.3;
        let axis = (Vec3A::new(rng.signed(), rng.signed(), rng.signed()) * 0.8 - o).normalize();
        for _ in 0..64 {
            let d =
                (axis + Vec3A::new(rng.signed(), rng.signed(), rng.signed()) * 0.02).normalize();
            rays.push(Ray { origin: o, dir: d });
        }
    }
    for _ in 0..12 {
        let end =
            Vec3A::new(2.0, 4.0, 3.0) + Vec3A::new(rng.signed(), rng.signed(), rng.signed()) * 0.1;
        let c = Vec3A::new(rng.signed(), -0.5, rng.signed());
        for _ in 0..64 {
            let o = c + Vec3A::new(rng.signed(), rng.signed() * 0.5, rng.signed()) * 0.3;
            rays.push(Ray {
                origin: o,
                dir: (end - o).normalize(),
            });
        }
    }
    for _ in 0..1500 {
        let o = Vec3A::new(rng.signed(), rng.signed(), rng.signed()) * 3.0;
        rays.push(Ray {
            origin: o,
            dir: rng.unit(),
        });
    }
    for axis in [
        Vec3A::X,
        Vec3A::Y,
        Vec3A::Z,
        -Vec3A::X,
        -Vec3A::Y,
        -Vec3A::Z,
    ] {
        for i in 0..40 {
            let o = Vec3A::new(rng.signed(), rng.signed(), rng.signed()) * 2.0 - axis * 4.0;
            let zero = Vec3A::splat(if i % 2 == 0 { 0.0 } else { -0.0 });
            let d = Vec3A::select(axis.cmpeq(Vec3A::ZERO), zero, axis);
            rays.push(Ray { origin: o, dir: d });
        }
    }
    rays
}

/// Hits compared bit for bit (distance, primitive, barycentrics).
fn hit_bits(h: &Option<phongrt::geometry::Hit>) -> HitBits {
    h.map(|h| (h.t.to_bits(), format!("{:?}", h.prim)))
}

/// A hit as [`hit_bits`] gives it.
type HitBits = Option<(u32, String)>;

/// The reference answers: the portable kernel's one-ray queries, each hit as [`hit_bits`].
fn portable_one_ray_answers(
    scene: &mut Scene,
    rays: &[Ray],
    queries: &[ShadowQuery],
) -> (Vec<HitBits>, Vec<Option<u32>>) {
    scene.set_kernel(Kernel::Portable);
    let hits = rays
        .iter()
        .map(|r| hit_bits(&closest(scene, r, f32::INFINITY)))
        .collect();
    let occ = queries
        .iter()
        .map(|q| occluder(scene, &q.ray, q.t_max, q.exits_of))
        .collect();
    (hits, occ)
}

/// The two query verbs on whole sets: the closest hit of each of `rays` (unbounded), and the
/// blocker of each query named in `which` (`None` for the others).
fn set_answers(
    scene: &Scene,
    rays: &[Ray],
    queries: &[ShadowQuery],
    which: &[u32],
    scratch: &mut OccluderScratch,
) -> (Vec<HitBits>, Vec<Option<u32>>) {
    let mut set = Rays::default();
    for r in rays {
        set.push(r, f32::INFINITY, None);
    }
    let mut hits = Hits::default();
    scene.intersect(&set, &mut hits, scratch);
    let mut occ = vec![None; queries.len()];
    scene.occluded(&Rays::of_queries(queries), which, &mut occ, scratch);
    (
        (0..rays.len()).map(|k| hit_bits(&hits.get(k))).collect(),
        occ,
    )
}

#[test]
fn packets_equal_one_ray_queries_on_every_kernel() {
    let mut scene = test_scene();
    let mut rng = Rng(7);
    let rays = test_rays(&mut rng);
    let queries: Vec<ShadowQuery> = rays
        .iter()
        .enumerate()
        .map(|(i, r)| ShadowQuery {
            ray: *r,
            t_max: if i % 3 == 0 {
                f32::INFINITY
            } else {
                0.5 + 6.0 * (rng.signed() + 1.0)
            },
            exits_of: (i % 4 == 1).then_some((i % 3) as u32),
        })
        .collect();
    let (want_hits, want_occ) = portable_one_ray_answers(&mut scene, &rays, &queries);
    let hits = want_hits.iter().filter(|h| h.is_some()).count();
    let blocked = want_occ.iter().filter(|o| o.is_some()).count();
    assert!(
        hits > rays.len() / 4 && hits < rays.len(),
        "{hits} of {} rays hit",
        rays.len()
    );
    assert!(blocked > 100, "{blocked} segments blocked");
    for k in Kernel::available_all() {
        scene.set_kernel(k);
        let mut scratch = OccluderScratch::default();
        let all: Vec<u32> = (0..queries.len() as u32).collect();
        let (got_hits, got_occ) = set_answers(&scene, &rays, &queries, &all, &mut scratch);
        // Only some named (as a tile names the shadow rays it traces): the others stay unanswered.
        let odd: Vec<u32> = all.iter().copied().filter(|k| k % 3 != 0).collect();
        let (_, some_occ) = set_answers(&scene, &rays, &queries, &odd, &mut scratch);
        for i in 0..rays.len() {
            let one = closest(&scene, &rays[i], f32::INFINITY);
            assert_eq!(hit_bits(&one), want_hits[i], "{k:?} one-ray hit {i}");
            assert_eq!(got_hits[i], want_hits[i], "{k:?} packet hit {i}");
            let q = &queries[i];
            let one = occluder(&scene, &q.ray, q.t_max, q.exits_of);
            assert_eq!(one, want_occ[i], "{k:?} one-ray occluder {i}");
            assert_eq!(got_occ[i], want_occ[i], "{k:?} packet occluder {i}");
            let want = if i % 3 != 0 { want_occ[i] } else { None };
            assert_eq!(some_occ[i], want, "{k:?} named occluder {i}");
        }
    }
}

/// `phongrt render scenes/point.toml` with the environment variable `var` set to `value`: the exit
/// code and stderr.
fn render_with_env(var: &str, value: &str) -> (Option<i32>, String) {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/point.toml");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args([
            "render",
            scene.to_str().unwrap(),
            "-o",
            "/dev/null/never.exr",
        ])
        .env(var, value)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn unknown_or_unavailable_kernel_is_exit_2_naming_the_variable() {
    let (code, err) = render_with_env("PHONGRT_KERNEL", "avx1024");
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("PHONGRT_KERNEL") && err.contains("portable"),
        "{err}"
    );
    if let Some(k) = Kernel::ALL.into_iter().find(|k| !k.available()) {
        let (code, err) = render_with_env("PHONGRT_KERNEL", k.name());
        assert_eq!(code, Some(2), "{k:?}: {err}");
    }
}

#[test]
fn unknown_bvh_preset_is_exit_2_naming_the_variable() {
    let (code, err) = render_with_env("PHONGRT_BVH", "quickest");
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("PHONGRT_BVH=quickest") && err.contains("very_slow"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

/// The packet queries on slices shaped like a render's: tiles of nearly parallel rays from one eye
/// (runs of 64 consecutive rays that share a packet group, traced as they come) with a few rays of
/// another group mixed in (their runs are grouped instead), shadow rays from a small patch toward
/// the light, and slices of ragged lengths at ragged offsets; every answer equals the one-ray
/// query's bit for bit, on every kernel.
#[test]
fn tile_shaped_slices_equal_one_ray_queries_on_every_kernel() {
    let mut scene = test_scene();
    let mut rng = Rng(11);
    let eye = Vec3A::new(0.0, 2.0, 5.0);
    let mut rays = Vec::new();
    for tile in 0..6 {
        let axis = (Vec3A::new(rng.signed() * 0.6, rng.signed() * 0.3, 0.0) - eye).normalize();
        for i in 0..1024 {
            let d = if (tile + i) % 301 == 7 {
                // Another group: dominant x.
                Vec3A::new(1.0, rng.signed() * 0.3, rng.signed() * 0.3).normalize()
            } else {
                (axis + Vec3A::new(rng.signed(), rng.signed(), 0.0) * 0.01).normalize()
            };
            rays.push(Ray {
                origin: eye,
                dir: d,
            });
        }
    }
    let light = Vec3A::new(2.0, 4.0, 3.0);
    let mut queries = Vec::new();
    for patch in 0..6 {
        let c = Vec3A::new(rng.signed() * 1.5, -0.99, rng.signed() * 1.5);
        for i in 0..1024 {
            let o = c + Vec3A::new(rng.signed(), 0.0, rng.signed()) * 0.02;
            let to = light - o;
            queries.push(ShadowQuery {
                ray: Ray {
                    origin: o,
                    dir: to.normalize(),
                },
                t_max: to.length() * 0.999,
                exits_of: (patch % 2 == 1 && i % 3 == 0).then_some(0),
            });
        }
    }
    let (want_hits, want_occ) = portable_one_ray_answers(&mut scene, &rays, &queries);
    let hits = want_hits.iter().filter(|h| h.is_some()).count();
    let blocked = want_occ.iter().filter(|o| o.is_some()).count();
    assert!(hits > rays.len() / 2, "{hits} of {} rays hit", rays.len());
    assert!(
        blocked > 200 && blocked < queries.len() - 200,
        "{blocked} of {} segments blocked",
        queries.len()
    );
    // (offset, length) of the slices: whole tiles, and ragged ones.
    let mut slices = vec![(0, rays.len())];
    slices.extend((0..6).map(|t| (t * 1024, 1024)));
    slices.extend([
        (5, 1),
        (100, 15),
        (130, 64),
        (1000, 65),
        (2047, 130),
        (3000, 999),
    ]);
    for k in Kernel::available_all() {
        scene.set_kernel(k);
        let mut scratch = OccluderScratch::default();
        for &(at, len) in &slices {
            let all: Vec<u32> = (0..len as u32).collect();
            let (rays, queries) = (&rays[at..at + len], &queries[at..at + len]);
            let (got_hits, got_occ) = set_answers(&scene, rays, queries, &all, &mut scratch);
            for i in 0..len {
                assert_eq!(
                    got_hits[i],
                    want_hits[at + i],
                    "{k:?} slice ({at}, {len}) hit {i}"
                );
                assert_eq!(
                    got_occ[i],
                    want_occ[at + i],
                    "{k:?} slice ({at}, {len}) occluder {i}"
                );
            }
        }
    }
}

/// `Scene::intersect` on a scene with spheres and planes beside the triangles: the rows' triangle
/// hits, then the spheres and planes tested ray by ray, give the one-ray query's hit bit for bit on
/// every kernel (triangles, spheres, planes and misses all occur).
#[test]
fn rows_with_spheres_and_planes_equal_one_ray_queries_on_every_kernel() {
    // The test scene with an analytic sphere and a plane below its ground quad.
    let extra = r#"
[[object]]
kind = "sphere"
center = [-0.8, 0.1, 1.2]
radius = 0.5
[[object]]
kind = "plane"
point = [0, -1.5, 0]
normal = [0, 1, 0]
"#;
    let mut scene = common::compile_in(&meshes(), &format!("{TEST_SCENE}{extra}"));
    let eye = Vec3A::new(0.0, 2.0, 5.0);
    let mut rng = Rng(5);
    let dirs: Vec<Vec3A> = (0..2048)
        .map(|i| {
            let (u, v) = ((i % 64) as f32 / 32.0 - 1.0, (i / 64) as f32 / 16.0 - 1.0);
            let jitter = Vec3A::new(rng.signed(), rng.signed(), 0.0) * 0.01;
            (Vec3A::new(u * 1.5, v * 2.0 + 1.0, 0.0) + jitter - eye).normalize()
        })
        .collect();
    let rays: Vec<Ray> = dirs.iter().map(|&dir| Ray { origin: eye, dir }).collect();
    let want: Vec<HitBits> = {
        scene.set_kernel(Kernel::Portable);
        rays.iter()
            .map(|r| hit_bits(&closest(&scene, r, f32::INFINITY)))
            .collect()
    };
    for kind in ["Triangle", "Sphere", "Plane"] {
        let n = want
            .iter()
            .filter(|h| h.as_ref().is_some_and(|(_, p)| p.starts_with(kind)))
            .count();
        assert!(n > 50, "{n} rays hit a {kind}");
    }
    assert!(want.iter().filter(|h| h.is_none()).count() > 50);
    for k in Kernel::available_all() {
        scene.set_kernel(k);
        let mut scratch = OccluderScratch::default();
        let (got, _) = set_answers(&scene, &rays, &[], &[], &mut scratch);
        assert_eq!(got.len(), dirs.len());
        for (i, (got, want)) in got.iter().zip(&want).enumerate() {
            assert_eq!(got, want, "{k:?} ray {i}");
        }
    }
}
