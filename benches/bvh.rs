//! Benchmarks: BVH build, closest-hit primary rays, any-hit shadow rays and
//! whole frames, on generated meshes from 10k to 2M triangles, on "bunny-plane" and on the bundled
//! scenes; plus how a frame grows with pixels, lights and threads.
//!
//! ```text
//! cargo bench --bench bvh                   # everything (a few minutes)
//! cargo bench --bench bvh -- primary        # one group (criterion filter)
//! ```
//!
//! The generated mesh is a finely tessellated bumpy sphere (a unit sphere displaced along its normal by
//! a sum of sines), written as OBJ with a small scene TOML into a folder under `std::env::temp_dir()` and
//! loaded the way the CLI loads it. Groups (criterion ids `group/size`):
//!
//! | group | what is timed | throughput |
//! |---|---|---|
//! | `bvh_build` | obvhs `build_cwbvh_from_tris` with the renderer's preset, on the scene's triangles | triangles |
//! | `primary_1t`, `primary_2t` | `Scene::intersect` on one-ray sets, one ray per pixel centre, 1 or 2 threads | rays |
//! | `shadow_1t`, `shadow_2t` | `Scene::occluded` on one-ray sets from those hits toward the point light | rays |
//! | `frame` | `render::render` on 2 threads (primary rays, shading, shadow rays) | primary + shadow rays |
//! | `frame_pixels` | the 100k frame at 320×240, 640×480, 1280×960 | rays |
//! | `frame_lights` | the 100k frame with 1, 2, 4 shadowed point lights | rays |
//! | `frame_threads` | the 100k frame on 1 and 2 threads | rays |
//! | `bunny_plane` | primary/shadow batches (1 and 2 threads) and the frame of `scenes/bench/bunny-plane.toml` | rays |
//! | `scenes` | `render::render` of each bundled `scenes/*.toml` as shipped, 2 threads | rays |
//! | `kernel_primary`, `kernel_shadow` | bunny-plane's packet queries as the render loop issues them (8×8 tiles: `Scene::intersect`, then `Scene::occluded` for the hits facing the light), 2 threads, per kernel (`portable`, `sse2`, `avx2`, `avx512`, those this CPU runs) | rays |
//! | `kernel_incoherent_packets`, `kernel_incoherent_one_ray` | random rays (origins within a unit of the bunny, uniform directions) in sets of 64 to `Scene::intersect`, and in one-ray sets, 2 threads, per kernel | rays |
//!
//! `cargo bench --bench bvh -- kernel_` runs only the per-kernel groups.
//!
//! The shadow batch holds exactly the shadow rays the renderer casts: hits where the light is in front
//! of the shading normal.

use criterion::measurement::WallTime;
use criterion::{
    BenchmarkGroup, Criterion, SamplingMode, Throughput, criterion_group, criterion_main,
};
use glam::Vec3A;
use phongrt::accel::Kernel;
use phongrt::description::SceneFile;
use phongrt::geometry::Ray;
use phongrt::geometry::SurfacePoint;
use phongrt::lights::Incident;
use phongrt::render::{RenderOptions, render};
use phongrt::scene::mesh::{TriMesh, area_weighted_normals};
use phongrt::scene::{Hits, OccluderScratch, Rays, Scene, ShadowQuery};

/// `rays` as one set, each unbounded.
fn set_of(rays: &[Ray]) -> Rays {
    let mut set = Rays::default();
    for r in rays {
        set.push(r, f32::INFINITY, None);
    }
    set
}

/// One-ray queries through the two verbs, reusing one set and its buffers.
#[derive(Default)]
struct OneRay {
    set: Rays,
    hits: Hits,
    scratch: OccluderScratch,
}

impl OneRay {
    fn closest(&mut self, scene: &Scene, ray: &Ray) -> Option<phongrt::geometry::Hit> {
        self.set.clear();
        self.set.push(ray, f32::INFINITY, None);
        scene.intersect(&self.set, &mut self.hits, &mut self.scratch);
        self.hits.get(0)
    }

    fn occluder(&mut self, scene: &Scene, q: Option<ShadowQuery>) -> Option<u32> {
        let q = q?;
        self.set.clear();
        self.set.push(&q.ray, q.t_max, q.exits_of);
        let mut out = [None];
        scene.occluded(&self.set, &[0], &mut out, &mut self.scratch);
        out[0]
    }
}
use phongrt::shadows::shadow_query;
use rayon::prelude::*;
use std::f32::consts::{PI, TAU};
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Mesh sizes: (benchmark id, stacks). A sphere with `stacks` rings and `2·stacks` slices has
/// `4·stacks·(stacks − 1)` triangles: 9,800, 100,488, 1,002,000 and 2,002,224.
const SIZES: [(&str, u32); 4] = [
    ("10k_tris", 50),
    ("100k_tris", 159),
    ("1M_tris", 501),
    ("2M_tris", 708),
];

/// Film size of the generated scenes: the primary batch is one ray per pixel centre.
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
    scene_toml_with(obj_name, WIDTH, HEIGHT, 1)
}

/// [`scene_toml`] at `width` × `height` with `lights` point lights: the first one as there, the others
/// turned about the y axis by equal angles.
fn scene_toml_with(obj_name: &str, width: u32, height: u32, lights: usize) -> String {
    let mut light_tables = String::new();
    for k in 0..lights {
        let a = k as f32 * TAU / lights as f32;
        let (x, z) = (
            -3.0 * a.cos() - 2.5 * a.sin(),
            2.5 * a.cos() - 3.0 * a.sin(),
        );
        light_tables += &format!("[[light]]\nkind = \"point\"\nposition = [{x}, 3.5, {z}]\n\n");
    }
    format!(
        r#"[image]
width = {width}
height = {height}

[camera]
eye = [0.0, 0.6, 2.7]
look_at = [0.0, 0.0, 0.0]
fov_y = 40

[lighting]
global_ambient = [0.1, 0.1, 0.1]

{light_tables}[[material]]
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

/// A scene with its precomputed ray batches; a generated folder is removed on drop.
struct Fixture {
    dir: Option<PathBuf>,
    scene: Scene,
    /// The scene's triangles as obvhs input, for the build benchmark.
    tris: Vec<obvhs::triangle::Triangle>,
    /// One primary ray per pixel centre.
    rays: Vec<Ray>,
    /// The renderer's shadow rays: surface points with the incident light of light 0.
    shadow_jobs: Vec<(SurfacePoint, Incident)>,
    light_position: Option<glam::DVec3>,
}

impl Fixture {
    /// A generated bumpy sphere of `stacks` rings.
    fn generated(id: &str, stacks: u32) -> Fixture {
        let mesh = bumpy_sphere(stacks, 2 * stacks);
        let dir = temp_folder(id);
        write(
            &dir.join("bumpy.obj"),
            &mesh.to_obj("phongrt bench: bumpy sphere"),
        );
        let scene_path = dir.join("scene.toml");
        write(&scene_path, &scene_toml("bumpy.obj"));
        Fixture::load(id, &scene_path, Some(dir))
    }

    fn load(id: &str, scene_path: &Path, dir: Option<PathBuf>) -> Fixture {
        let t0 = Instant::now();
        let file = SceneFile::load(scene_path).unwrap_or_else(|e| panic!("{e}"));
        let scene = Scene::compile(&file).unwrap_or_else(|e| panic!("{e}"));
        let t_compile = t0.elapsed();
        let tris = (0..scene.triangle_count() as u32)
            .map(|i| {
                let p = scene.triangle(i).positions;
                obvhs::triangle::Triangle {
                    v0: p[0],
                    v1: p[1],
                    v2: p[2],
                }
            })
            .collect();
        let (w, h) = (scene.image().width, scene.image().height);
        let rays: Vec<Ray> = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| scene.camera().ray(x as f32 + 0.5, y as f32 + 0.5))
            .collect();
        let light = scene.lights()[0];
        let mut one = OneRay::default();
        let shadow_jobs: Vec<(SurfacePoint, Incident)> = rays
            .iter()
            .filter_map(|ray| {
                let hit = one.closest(&scene, ray)?;
                let mut sp = scene.surface(ray, &hit);
                // As in `integrator::Frame::prepare`: two-sided lighting turns the normals toward the viewer.
                if scene.lighting().two_sided && sp.n_geom.dot(ray.dir) > 0.0 {
                    sp.n_geom = -sp.n_geom;
                    sp.n_shade = -sp.n_shade;
                }
                let inc = light.illuminate64(sp.p.as_dvec3()).to_f32();
                (inc.spot * inc.attenuation != 0.0 && sp.n_shade.dot(inc.l) > 0.0)
                    .then_some((sp, inc))
            })
            .collect();
        let fixture = Fixture {
            dir,
            scene,
            tris,
            rays,
            shadow_jobs,
            light_position: light.position64(),
        };
        let hits = fixture
            .rays
            .iter()
            .filter(|r| one.closest(&fixture.scene, r).is_some())
            .count();
        let blocked = fixture.count_occluded(&fixture.shadow_jobs);
        let st = &fixture.scene.stats();
        eprintln!(
            "{id}: {} triangles ({} degenerate, {} duplicate skipped); compile {:.2} s of which BVH build {:.2} s; \
             {} primary rays, {hits} hit ({:.1} %); {} shadow rays, {blocked} occluded ({:.1} %)",
            st.triangles,
            st.degenerate_skipped,
            st.duplicates_skipped,
            t_compile.as_secs_f64(),
            st.build_time.as_secs_f64(),
            fixture.rays.len(),
            100.0 * hits as f64 / fixture.rays.len() as f64,
            fixture.shadow_jobs.len(),
            100.0 * blocked as f64 / fixture.shadow_jobs.len().max(1) as f64,
        );
        fixture
    }

    /// Casts a batch of shadow rays; the number of occluded ones.
    fn count_occluded(&self, jobs: &[(SurfacePoint, Incident)]) -> usize {
        let mut one = OneRay::default();
        jobs.iter()
            .filter(|(sp, inc)| {
                let fix = self.scene.terminator_fix();
                let q = shadow_query(fix, sp, self.light_position, inc);
                one.occluder(&self.scene, q).is_some()
            })
            .count()
    }

    fn count_hits(&self, rays: &[Ray]) -> usize {
        let mut one = OneRay::default();
        rays.iter()
            .filter(|r| one.closest(&self.scene, black_box(r)).is_some())
            .count()
    }
}

impl Drop for Fixture {
    fn drop(&mut self) {
        if let Some(d) = &self.dir {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

fn temp_folder(id: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("phongrt-bench-{}-{id}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("create temp folder");
    dir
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
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(measurement)
        .throughput(Throughput::Elements(elements));
    g
}

/// A pool of `n` worker threads.
fn pool(n: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .expect("thread pool")
}

/// Ray batches are split into chunks of this many rays for the 2-thread runs.
const CHUNK: usize = 4096;

/// Primary and shadow batches on 1 and 2 threads, under `prefix` (e.g. "primary_1t/100k_tris").
fn bench_queries(c: &mut Criterion, fx: &Fixture, id: &str, group_prefix: &str) {
    let two = pool(2);
    let nr = fx.rays.len() as u64;
    let ns = fx.shadow_jobs.len() as u64;
    let t = Duration::from_secs(2);
    let mut g = group(c, &format!("{group_prefix}primary_1t"), nr, t);
    g.bench_function(id, |b| b.iter(|| fx.count_hits(&fx.rays)));
    g.finish();
    let mut g = group(c, &format!("{group_prefix}primary_2t"), nr, t);
    g.bench_function(id, |b| {
        b.iter(|| {
            two.install(|| {
                fx.rays
                    .par_chunks(CHUNK)
                    .map(|r| fx.count_hits(r))
                    .sum::<usize>()
            })
        })
    });
    g.finish();
    let mut g = group(c, &format!("{group_prefix}shadow_1t"), ns, t);
    g.bench_function(id, |b| b.iter(|| fx.count_occluded(&fx.shadow_jobs)));
    g.finish();
    let mut g = group(c, &format!("{group_prefix}shadow_2t"), ns, t);
    g.bench_function(id, |b| {
        b.iter(|| {
            two.install(|| {
                fx.shadow_jobs
                    .par_chunks(CHUNK)
                    .map(|j| fx.count_occluded(j))
                    .sum::<usize>()
            })
        })
    });
    g.finish();
}

fn opts(threads: usize) -> RenderOptions {
    RenderOptions {
        threads: Some(threads),
        ..Default::default()
    }
}

/// A whole frame on `threads` threads, named `group/id`.
fn bench_frame(c: &mut Criterion, scene: &Scene, name: &str, id: &str, threads: usize) {
    let o = opts(threads);
    let (_, stats) = render(scene, &o).expect("thread pool");
    let budget = (stats.render_time * 12).clamp(Duration::from_secs(1), Duration::from_secs(4));
    let mut g = group(c, name, stats.rays(), budget);
    g.bench_function(id, |b| b.iter(|| render(scene, &o).expect("thread pool")));
    g.finish();
}

fn bench_size(c: &mut Criterion, id: &str, stacks: u32) {
    let fx = Fixture::generated(id, stacks);
    // 1. The BVH build alone, with the renderer's preset.
    let tris = fx.tris.len() as u64;
    let t0 = Instant::now();
    black_box(build(&fx.tris));
    let once = t0.elapsed();
    let mut g = group(
        c,
        "bvh_build",
        tris,
        (once * 11).max(Duration::from_secs(1)),
    );
    g.bench_function(id, |b| b.iter(|| build(&fx.tris)));
    g.finish();
    // 2. The two queries on fixed batches.
    bench_queries(c, &fx, id, "");
    // 3. A whole frame.
    bench_frame(c, &fx.scene, "frame", id, 2);
    // 4. Growth with pixels, lights and threads, on the 100k mesh.
    if stacks == 159 {
        // Variants are written beside the mesh and compiled as the CLI compiles them.
        let dir = fx.dir.clone().expect("a generated fixture has a folder");
        let variant = |w: u32, h: u32, lights: usize| {
            let path = dir.join("variant.toml");
            write(&path, &scene_toml_with("bumpy.obj", w, h, lights));
            Scene::load(&path).unwrap_or_else(|e| panic!("{e}"))
        };
        for (w, h) in [(320u32, 240u32), (640, 480), (1280, 960)] {
            bench_frame(
                c,
                &variant(w, h, 1),
                "frame_pixels",
                &format!("100k_tris_{w}x{h}"),
                2,
            );
        }
        for n in [1usize, 2, 4] {
            bench_frame(
                c,
                &variant(WIDTH, HEIGHT, n),
                "frame_lights",
                &format!("100k_tris_{n}_lights"),
                2,
            );
        }
        for th in [1usize, 2] {
            bench_frame(
                c,
                &fx.scene,
                "frame_threads",
                &format!("100k_tris_{th}_threads"),
                th,
            );
        }
    }
}

fn build(tris: &[obvhs::triangle::Triangle]) -> obvhs::cwbvh::CwBvh {
    obvhs::cwbvh::builder::build_cwbvh_from_tris(
        tris,
        obvhs::BvhBuildParams::medium_build(),
        &mut Duration::default(),
    )
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// bunny-plane as shipped (its model, scenes/bench/models/stanford-bunny.obj.gz, ships with the repo).
fn bench_bunny_plane(c: &mut Criterion) {
    let shipped = repo().join("scenes/bench/bunny-plane.toml");
    let fx = Fixture::load("bunny-plane", &shipped, None);
    bench_queries(c, &fx, "bunny-plane", "bunny_plane_");
    bench_frame(c, &fx.scene, "bunny_plane_frame", "2_threads", 2);
    bench_frame(c, &fx.scene, "bunny_plane_frame", "1_thread", 1);
}

/// Every bundled scenes/*.toml as shipped.
fn bench_scenes(c: &mut Criterion) {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(repo().join("scenes"))
        .expect("scenes/")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    for p in paths {
        let file = SceneFile::load(&p).unwrap_or_else(|e| panic!("{e}"));
        let scene = Scene::compile(&file).unwrap_or_else(|e| panic!("{e}"));
        let id = p.file_stem().unwrap().to_string_lossy().into_owned();
        bench_frame(c, &scene, "scenes", &id, 2);
    }
}

/// The packet and one-ray queries of bunny-plane on each kernel this CPU can run.
fn bench_kernels(c: &mut Criterion) {
    let path = repo().join("scenes/bench/bunny-plane.toml");
    let file = SceneFile::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut scene = Scene::compile(&file).unwrap_or_else(|e| panic!("{e}"));
    let (w, h) = (scene.image().width, scene.image().height);
    let mut tiles: Vec<Vec<Ray>> = Vec::new();
    for ty in (0..h).step_by(8) {
        for tx in (0..w).step_by(8) {
            let mut t = Vec::new();
            for y in ty..(ty + 8).min(h) {
                for x in tx..(tx + 8).min(w) {
                    t.push(scene.camera().ray(x as f32 + 0.5, y as f32 + 0.5));
                }
            }
            tiles.push(t);
        }
    }
    let light = scene.lights()[0];
    let queries: Vec<Vec<ShadowQuery>> = tiles
        .iter()
        .map(|rays| {
            let mut scratch = OccluderScratch::default();
            let mut hits = Hits::default();
            scene.intersect(&set_of(rays), &mut hits, &mut scratch);
            rays.iter()
                .enumerate()
                .filter_map(|(k, ray)| {
                    let sp = scene.surface(ray, &hits.get(k)?);
                    let inc = light.illuminate64(sp.p.as_dvec3()).to_f32();
                    (sp.n_shade.dot(inc.l) > 0.0)
                        .then(|| {
                            shadow_query(scene.terminator_fix(), &sp, light.position64(), &inc)
                        })
                        .flatten()
                })
                .collect()
        })
        .collect();
    // SplitMix64 for the incoherent rays.
    let mut state = 0x5EEDu64;
    let mut uniform = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    let random: Vec<Ray> = (0..262_144)
        .map(|_| {
            loop {
                let d = Vec3A::new(uniform(), uniform(), uniform());
                let o = Vec3A::new(0.0, 0.5, 0.0) + Vec3A::new(uniform(), uniform(), uniform());
                if d.length_squared() > 1e-3 && d.length_squared() <= 1.0 {
                    break Ray {
                        origin: o,
                        dir: d.normalize(),
                    };
                }
            }
        })
        .collect();
    let n_primary: usize = tiles.iter().map(Vec::len).sum();
    let n_shadow: usize = queries.iter().map(Vec::len).sum();
    let tiles: Vec<Rays> = tiles.iter().map(|t| set_of(t)).collect();
    let queries: Vec<(Rays, Vec<u32>)> = queries
        .iter()
        .map(|q| (Rays::of_queries(q), (0..q.len() as u32).collect()))
        .collect();
    let chunks: Vec<Rays> = random.chunks(64).map(set_of).collect();
    let two = pool(2);
    let t = Duration::from_secs(2);
    for k in Kernel::available_all() {
        scene.set_kernel(k);
        let scene = &scene;
        let mut g = group(c, "kernel_primary", n_primary as u64, t);
        g.bench_function(k.name(), |b| {
            b.iter(|| {
                two.install(|| {
                    tiles.par_iter().for_each_init(
                        || (OccluderScratch::default(), Hits::default()),
                        |(s, out), rays| scene.intersect(rays, out, s),
                    )
                })
            })
        });
        g.finish();
        let mut g = group(c, "kernel_shadow", n_shadow as u64, t);
        g.bench_function(k.name(), |b| {
            b.iter(|| {
                two.install(|| {
                    queries.par_iter().for_each_init(
                        || (OccluderScratch::default(), Vec::new()),
                        |(s, out), (rays, which)| {
                            out.clear();
                            out.resize(rays.len(), None);
                            scene.occluded(rays, which, out, s)
                        },
                    )
                })
            })
        });
        g.finish();
        let mut g = group(c, "kernel_incoherent_packets", random.len() as u64, t);
        g.bench_function(k.name(), |b| {
            b.iter(|| {
                two.install(|| {
                    chunks.par_iter().for_each_init(
                        || (OccluderScratch::default(), Hits::default()),
                        |(s, out), rays| scene.intersect(rays, out, s),
                    )
                })
            })
        });
        g.finish();
        let mut g = group(c, "kernel_incoherent_one_ray", random.len() as u64, t);
        g.bench_function(k.name(), |b| {
            b.iter(|| {
                two.install(|| {
                    random
                        .par_chunks(CHUNK)
                        .map(|r| {
                            let mut one = OneRay::default();
                            r.iter().filter(|r| one.closest(scene, r).is_some()).count()
                        })
                        .sum::<usize>()
                })
            })
        });
        g.finish();
    }
}

fn benches(c: &mut Criterion) {
    bench_kernels(c);
    bench_bunny_plane(c);
    for (id, stacks) in SIZES {
        bench_size(c, id, stacks);
    }
    bench_scenes(c);
}

criterion_group!(bvh, benches);
criterion_main!(bvh);
