//! Ray rates of the two packet queries alone, on a scene's own camera and first light, the way the
//! render loop issues them (8×8 tiles, 64 × spp rays per call, each pixel's samples at the render's
//! stratified positions): `Scene::intersect` for the primary rays and `Scene::occluded` for one
//! shadow ray per hit that faces the light; and incoherent rays (random
//! origins near the scene's centre, random directions) through `intersect` in sets of 64 and
//! through `intersect` on one-ray sets. Every kernel this CPU can run, one after another.
//!
//!     cargo run --release --example ray_rates -- scenes/bench/bunny-plane.toml [runs] [spp]
//!
//! Prints the median of `runs` (default 7) timings per query on all threads, and the best run's rate
//! in brackets; with `PHONGRT_KERNEL` set, for that kernel only.

use phongrt::accel::Kernel;
use phongrt::scene::{Hits, OccluderScratch, Rays, Scene, ShadowQuery};

/// `rays` as one set, each unbounded.
fn set_of(rays: &[phongrt::geometry::Ray]) -> Rays {
    let mut set = Rays::default();
    for r in rays {
        set.push(r, f32::INFINITY, None);
    }
    set
}
use phongrt::shadows::shadow_query;
use rayon::prelude::*;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).expect("usage: ray_rates SCENE.toml [runs]");
    let runs: usize = args.get(2).and_then(|r| r.parse().ok()).unwrap_or(7);
    let spp: u32 = args.get(3).and_then(|r| r.parse().ok()).unwrap_or(1);
    let grid = phongrt::integrator::SampleGrid::new(spp);
    let mut scene = Scene::load(std::path::Path::new(path)).unwrap_or_else(|e| panic!("{e}"));
    let (w, h) = (scene.image().width as usize, scene.image().height as usize);
    // Primary rays through the sample positions (pixel centres at 1 spp), tile by tile.
    let mut tiles: Vec<Vec<phongrt::geometry::Ray>> = Vec::new();
    for ty in (0..h).step_by(8) {
        for tx in (0..w).step_by(8) {
            let mut t = Vec::new();
            for y in ty..(ty + 8).min(h) {
                for x in tx..(tx + 8).min(w) {
                    for s in 0..grid.n {
                        let (fx, fy) = grid.position(x as u32, y as u32, s);
                        t.push(scene.camera().ray(fx, fy));
                    }
                }
            }
            tiles.push(t);
        }
    }
    let light = scene.lights().first().expect("the scene needs a light");
    // The shadow queries of each tile (hits whose shading normal faces the light).
    let queries: Vec<Vec<ShadowQuery>> = tiles
        .iter()
        .map(|rays| {
            let mut scratch = OccluderScratch::default();
            let mut hits = Hits::default();
            scene.intersect(&set_of(rays), &mut hits, &mut scratch);
            rays.iter()
                .enumerate()
                .filter_map(|(k, ray)| {
                    let mut sp = scene.surface(ray, &hits.get(k)?);
                    if sp.n_geom.dot(ray.dir) > 0.0 {
                        sp.n_geom = -sp.n_geom;
                        sp.n_shade = -sp.n_shade;
                    }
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
    let n_primary: usize = tiles.iter().map(Vec::len).sum();
    let n_shadow: usize = queries.iter().map(Vec::len).sum();
    // Incoherent rays: SplitMix64 origins within 1 unit of the look-at point, uniform directions.
    let mut state = 0x5EEDu64;
    let mut uniform = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    let centre =
        scene.camera().eye + scene.camera().backward() * -scene.camera().eye.length() * 0.9;
    let random: Vec<phongrt::geometry::Ray> = (0..w * h / 4)
        .map(|_| {
            loop {
                let d = glam::Vec3A::new(uniform(), uniform(), uniform());
                let o = centre + glam::Vec3A::new(uniform(), uniform(), uniform());
                if d.length_squared() > 1e-3 && d.length_squared() <= 1.0 {
                    break phongrt::geometry::Ray {
                        origin: o,
                        dir: d.normalize(),
                    };
                }
            }
        })
        .collect();
    let all = rayon::current_num_threads();
    let rate = |n: usize, t: f64| n as f64 / t / 1e6;
    println!(
        "{all} thread(s), {spp} spp, medians of {runs}: {n_primary} primary, {n_shadow} shadow, {} incoherent rays",
        random.len()
    );
    // `PHONGRT_KERNEL` set: that kernel only.
    let kernels = match std::env::var("PHONGRT_KERNEL") {
        Ok(v) if !v.is_empty() => vec![Kernel::from_env().unwrap_or_else(|m| panic!("{m}"))],
        _ => Kernel::available_all(),
    };
    for k in kernels {
        scene.set_kernel(k);
        let (tp, ts, tr, to) = measure(&scene, &tiles, &queries, &random, runs, all);
        println!(
            "{:>8}: primary {:.1} [{:.1}] Mrays/s, shadow {:.1} [{:.1}] Mrays/s, incoherent packets {:.1} [{:.1}] Mrays/s, incoherent one-ray {:.1} [{:.1}] Mrays/s",
            k.name(),
            rate(n_primary, tp.0),
            rate(n_primary, tp.1),
            rate(n_shadow, ts.0),
            rate(n_shadow, ts.1),
            rate(random.len(), tr.0),
            rate(random.len(), tr.1),
            rate(random.len(), to.0),
            rate(random.len(), to.1),
        );
    }
}

/// The median and the minimum of a query's timings (seconds).
type Timing = (f64, f64);

/// Medians and minima of `runs` timings on `threads` threads: primary tiles, shadow tiles,
/// incoherent rays in calls of 64, incoherent rays one by one.
fn measure(
    scene: &Scene,
    tiles: &[Vec<phongrt::geometry::Ray>],
    queries: &[Vec<ShadowQuery>],
    random: &[phongrt::geometry::Ray],
    runs: usize,
    threads: usize,
) -> (Timing, Timing, Timing, Timing) {
    let time = |threads: usize, f: &(dyn Fn() + Sync)| -> Timing {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut t: Vec<f64> = (0..runs)
            .map(|_| {
                let t0 = Instant::now();
                pool.install(f);
                t0.elapsed().as_secs_f64()
            })
            .collect();
        t.sort_by(f64::total_cmp);
        (t[runs / 2], t[0])
    };
    let tiles: Vec<Rays> = tiles.iter().map(|t| set_of(t)).collect();
    let queries: Vec<(Rays, Vec<u32>)> = queries
        .iter()
        .map(|q| (Rays::of_queries(q), (0..q.len() as u32).collect()))
        .collect();
    let chunks: Vec<Rays> = random.chunks(64).map(set_of).collect();
    let primary = || {
        tiles.par_iter().for_each_init(
            || (OccluderScratch::default(), Hits::default()),
            |(s, out), rays| scene.intersect(rays, out, s),
        )
    };
    let shadow = || {
        queries.par_iter().for_each_init(
            || (OccluderScratch::default(), Vec::new()),
            |(s, out), (rays, which)| {
                out.clear();
                out.resize(rays.len(), None);
                scene.occluded(rays, which, out, s)
            },
        )
    };
    let random_packets = || {
        chunks.par_iter().for_each_init(
            || (OccluderScratch::default(), Hits::default()),
            |(s, out), rays| scene.intersect(rays, out, s),
        )
    };
    let random_one = || {
        random.par_chunks(64).for_each_init(
            || (OccluderScratch::default(), Hits::default(), Rays::default()),
            |(s, out, one), rays| {
                for r in rays {
                    one.clear();
                    one.push(r, f32::INFINITY, None);
                    scene.intersect(one, out, s);
                    std::hint::black_box(out.get(0));
                }
            },
        )
    };
    (
        time(threads, &primary),
        time(threads, &shadow),
        time(threads, &random_packets),
        time(threads, &random_one),
    )
}
