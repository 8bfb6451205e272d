//! BVH benchmarks on generated meshes: build, closest-hit primary rays, any-hit shadow rays, and a
//! whole frame.
//!
//! ```text
//! cargo bench --bench bvh                 # everything, ~100k and ~1M triangles
//! cargo bench --bench bvh -- primary      # one measurement (criterion filter)
//! ```
//!
//! The mesh is a finely tessellated bumpy sphere (a unit sphere displaced along its normal by a sum of
//! sines), written as OBJ with a small scene TOML into a folder under `std::env::temp_dir()` and loaded
//! the way the CLI loads it, so `Scene::compile` runs its whole path (OBJ parse, transform, dedupe, CWBVH
//! build, reorder). Per mesh size:
//!
//! | id | what is timed | throughput |
//! |---|---|---|
//! | `compile/…` | `Scene::compile` (OBJ parse + dedupe + BVH build) | triangles |
//! | `bvh_build/…` | `SceneStats::build_time` of the same calls (BVH build + reorder only) | triangles |
//! | `primary/…` | `Scene::intersect` over one ray per pixel centre, one thread | rays |
//! | `shadow/…` | `render::shadow_occluder` from those hits toward the point light, one thread | rays |
//! | `frame/…` | `render::render` with default options (rayon's default thread count) | primary + shadow rays |
//!
//! The shadow batch holds exactly the shadow rays the renderer casts: hits where the light is in front
//! of the shading normal (`shading::shade` asks for visibility only there).

use criterion::measurement::WallTime;
use criterion::{
    BenchmarkGroup, Criterion, SamplingMode, Throughput, criterion_group, criterion_main,
};
use glam::Vec3A;
use phongrt::geometry::Ray;
use phongrt::lights::Incident;
use phongrt::mesh::{TriMesh, area_weighted_normals};
use phongrt::render::{RenderOptions, render, shadow_occluder};
use phongrt::scene::{Scene, SurfacePoint};
use phongrt::scene_file::SceneFile;
use std::f32::consts::{PI, TAU};
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Mesh sizes: (benchmark id, stacks). A sphere with `stacks` rings and `2·stacks` slices has
/// `4·stacks·(stacks − 1)` triangles: 100,488 and 1,002,000.
const SIZES: [(&str, u32); 2] = [("100k_tris", 159), ("1M_tris", 501)];

/// Film size of the scene: the primary batch is one ray per pixel centre, and the frame renders it.
const WIDTH: u32 = 640;
const HEIGHT: u32 = 480;

/// Radius of the displaced sphere in direction `n` (unit): bumps of a few percent at two scales,
/// so that grazing shadow rays are blocked by neighbouring bumps.
fn bump_radius(n: Vec3A) -> f32 {
    1.0 + 0.06 * (11.0 * n.x).sin() * (13.0 * n.y).sin() * (7.0 * n.z + 1.0).sin()
        + 0.015 * (41.0 * n.x + 37.0 * n.y - 29.0 * n.z).sin()
}

/// A closed bumpy sphere: one vertex per pole, `stacks − 1` rings of `slices` vertices (the seam is
/// shared, so the mesh is watertight), outward winding, area-weighted vertex normals.
fn bumpy_sphere(stacks: u32, slices: u32) -> TriMesh {
    let mut positions = Vec::with_capacity(((stacks - 1) * slices + 2) as usize);
    let mut push = |dir: Vec3A| positions.push(dir * bump_radius(dir));
    push(Vec3A::Y);
    for i in 1..stacks {
        let (st, ct) = (PI * i as f32 / stacks as f32).sin_cos();
        for j in 0..slices {
            let (sp, cp) = (TAU * j as f32 / slices as f32).sin_cos();
            push(Vec3A::new(st * cp, ct, -st * sp));
        }
    }
    push(-Vec3A::Y);
    let north = 0;
    let south = (stacks - 1) * slices + 1;
    let ring = |i: u32, j: u32| 1 + (i - 1) * slices + j % slices;
    let mut triangles = Vec::with_capacity((2 * slices * (stacks - 1)) as usize);
    for j in 0..slices {
        triangles.push([north, ring(1, j), ring(1, j + 1)]);
    }
    for i in 1..stacks - 1 {
        for j in 0..slices {
            let (a, b) = (ring(i, j), ring(i + 1, j));
            let (a1, b1) = (ring(i, j + 1), ring(i + 1, j + 1));
            triangles.push([a, b, a1]);
            triangles.push([a1, b, b1]);
        }
    }
    for j in 0..slices {
        triangles.push([ring(stacks - 1, j), south, ring(stacks - 1, j + 1)]);
    }
    let normals = area_weighted_normals(&positions, &triangles);
    TriMesh::plain(positions, normals, triangles)
}

/// The scene around the mesh: the sphere fills most of the view, one point light above and to the left.
fn scene_toml(obj_name: &str) -> String {
    format!(
        r#"[image]
width = {WIDTH}
height = {HEIGHT}

[camera]
eye = [0.0, 0.6, 2.7]
look_at = [0.0, 0.0, 0.0]
fov_y = 40

[lighting]
global_ambient = [0.1, 0.1, 0.1]

[[light]]
kind = "point"
position = [-3.0, 3.5, 2.5]

[[material]]
name = "clay"
diffuse = [0.8, 0.55, 0.35]
specular = [0.3, 0.3, 0.3]
shininess = 32

[[object]]
kind = "mesh"
file = "{obj_name}"
material = "clay"
"#
    )
}

/// One size's scene with its precomputed ray batches; the folder is removed on drop.
struct Fixture {
    dir: PathBuf,
    file: SceneFile,
    scene: Scene,
    /// One primary ray per pixel centre.
    rays: Vec<Ray>,
    /// The renderer's shadow rays: surface points with the incident light of light 0.
    shadow_jobs: Vec<(SurfacePoint, Incident)>,
    light_position: Option<Vec3A>,
    /// Wall time of the first `Scene::compile`.
    compile_time: Duration,
}

impl Fixture {
    fn new(id: &str, stacks: u32) -> Fixture {
        let t0 = Instant::now();
        let mesh = bumpy_sphere(stacks, 2 * stacks);
        let dir = std::env::temp_dir().join(format!("phongrt-bench-{}-{id}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("create temp folder");
        write(
            &dir.join("bumpy.obj"),
            &mesh.to_obj("phongrt bench: bumpy sphere"),
        );
        let scene_path = dir.join("scene.toml");
        write(&scene_path, &scene_toml("bumpy.obj"));
        let t_gen = t0.elapsed();

        let file = SceneFile::load(&scene_path).unwrap_or_else(|e| panic!("{e}"));
        let t1 = Instant::now();
        let scene = Scene::compile(&file).unwrap_or_else(|e| panic!("{e}"));
        let t_compile = t1.elapsed();

        let rays: Vec<Ray> = (0..HEIGHT)
            .flat_map(|y| (0..WIDTH).map(move |x| (x, y)))
            .map(|(x, y)| scene.camera.ray(x as f32 + 0.5, y as f32 + 0.5))
            .collect();
        let light = scene.lights[0];
        let shadow_jobs: Vec<(SurfacePoint, Incident)> = rays
            .iter()
            .filter_map(|ray| {
                let hit = scene.intersect(ray, f32::INFINITY)?;
                let mut sp = scene.surface(ray, &hit);
                // As in `render::shade_ray`: two-sided lighting turns the normals toward the viewer.
                if scene.lighting.two_sided && sp.n_geom.dot(ray.dir) > 0.0 {
                    sp.n_geom = -sp.n_geom;
                    sp.n_shade = -sp.n_shade;
                }
                let inc = light.illuminate(sp.p);
                (inc.spot * inc.attenuation != 0.0 && sp.n_shade.dot(inc.l) > 0.0)
                    .then_some((sp, inc))
            })
            .collect();
        let light_position = light.position();
        let fixture = Fixture {
            dir,
            file,
            scene,
            rays,
            shadow_jobs,
            light_position,
            compile_time: t_compile,
        };

        let hits = fixture
            .rays
            .iter()
            .filter(|r| fixture.scene.intersect(r, f32::INFINITY).is_some())
            .count();
        let blocked = fixture.count_occluded();
        let st = &fixture.scene.stats;
        eprintln!(
            "{id}: {} triangles in the BVH ({} in the mesh, {} degenerate, {} duplicate skipped); \
             generate + write OBJ {:.2} s; compile {:.2} s of which BVH build {:.2} s",
            st.triangles,
            mesh.triangles.len(),
            st.degenerate_skipped,
            st.duplicates_skipped,
            t_gen.as_secs_f64(),
            t_compile.as_secs_f64(),
            st.build_time.as_secs_f64(),
        );
        eprintln!(
            "{id}: {} primary rays, {hits} hit ({:.1} %); {} shadow rays, {blocked} occluded ({:.1} %)",
            fixture.rays.len(),
            100.0 * hits as f64 / fixture.rays.len() as f64,
            fixture.shadow_jobs.len(),
            100.0 * blocked as f64 / fixture.shadow_jobs.len().max(1) as f64,
        );
        fixture
    }

    /// Casts the whole shadow batch; the number of occluded rays.
    fn count_occluded(&self) -> usize {
        self.shadow_jobs
            .iter()
            .filter(|(sp, inc)| {
                shadow_occluder(&self.scene, sp, self.light_position, inc).is_some()
            })
            .count()
    }
}

impl Drop for Fixture {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap_or_else(|e| panic!("write {}: {e}", path.display()));
}

/// A group for long routines: flat sampling (the same iteration count in every sample), 10 samples.
fn group<'a>(
    c: &'a mut Criterion,
    name: &str,
    elements: u64,
    measurement: Duration,
) -> BenchmarkGroup<'a, WallTime> {
    let mut g = c.benchmark_group(name);
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(measurement)
        .throughput(Throughput::Elements(elements));
    g
}

fn bench_size(c: &mut Criterion, id: &str, stacks: u32) {
    let fx = Fixture::new(id, stacks);
    let tris = fx.scene.stats.triangles as u64;
    // About one call per sample: the 1M-triangle compile takes seconds. (Criterion may warn that
    // 10 samples overrun the budget; that is intended.)
    let budget = |routine: Duration| (routine * 5).max(Duration::from_secs(1));

    // 1. Whole compile: OBJ parse, transform, dedupe, BVH build.
    let mut g = group(c, "compile", tris, budget(fx.compile_time));
    g.bench_function(id, |b| {
        b.iter(|| Scene::compile(&fx.file).unwrap_or_else(|e| panic!("{e}")))
    });
    g.finish();

    // 2. The BVH build alone, as `Scene::compile` reports it.
    let mut g = group(c, "bvh_build", tris, budget(fx.scene.stats.build_time));
    g.bench_function(id, |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let scene = Scene::compile(&fx.file).unwrap_or_else(|e| panic!("{e}"));
                total += scene.stats.build_time;
                black_box(&scene);
            }
            total
        })
    });
    g.finish();

    // 3. Closest hit for every primary ray, one thread.
    let mut g = group(c, "primary", fx.rays.len() as u64, Duration::from_secs(3));
    g.bench_function(id, |b| {
        b.iter(|| {
            fx.rays
                .iter()
                .filter(|r| fx.scene.intersect(black_box(r), f32::INFINITY).is_some())
                .count()
        })
    });
    g.finish();

    // 4. Any hit for every shadow ray the renderer casts, one thread.
    let mut g = group(
        c,
        "shadow",
        fx.shadow_jobs.len() as u64,
        Duration::from_secs(3),
    );
    g.bench_function(id, |b| b.iter(|| fx.count_occluded()));
    g.finish();

    // 5. A whole frame: primary rays, shading and shadow rays on rayon's default pool.
    let opts = RenderOptions::default();
    let (_, stats) = render(&fx.scene, &opts).expect("thread pool");
    eprintln!(
        "{id}: frame {WIDTH}x{HEIGHT} on {} threads: {} primary + {} shadow rays",
        rayon::current_num_threads(),
        stats.primary_rays,
        stats.shadow_rays
    );
    let mut g = group(c, "frame", stats.rays(), Duration::from_secs(3));
    g.bench_function(id, |b| {
        b.iter(|| render(&fx.scene, &opts).expect("thread pool"))
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    for (id, stacks) in SIZES {
        bench_size(c, id, stacks);
    }
}

criterion_group!(bvh, benches);
criterion_main!(bvh);
