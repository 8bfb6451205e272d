//! Ray rates of the two packet queries alone, on a scene's own camera and first light, the way the
//! render loop issues them (8×8 tiles, 64 rays per call): `Scene::intersect_all` for the primary rays
//! and `Scene::occluders` for one shadow ray per hit that faces the light.
//!
//!     cargo run --release --example ray_rates -- scenes/bench/bunny-plane.toml [runs]
//!
//! Prints the median of `runs` (default 7) timings per query on 1 thread and on all threads.

use phongrt::render::shadow_query;
use phongrt::scene::{OccluderScratch, Scene, ShadowQuery};
use rayon::prelude::*;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).expect("usage: ray_rates SCENE.toml [runs]");
    let runs: usize = args.get(2).and_then(|r| r.parse().ok()).unwrap_or(7);
    let scene = Scene::load(std::path::Path::new(path)).unwrap_or_else(|e| panic!("{e}"));
    let (w, h) = (scene.image.width as usize, scene.image.height as usize);
    // Primary rays through pixel centres, tile by tile.
    let mut tiles: Vec<Vec<phongrt::geometry::Ray>> = Vec::new();
    for ty in (0..h).step_by(8) {
        for tx in (0..w).step_by(8) {
            let mut t = Vec::new();
            for y in ty..(ty + 8).min(h) {
                for x in tx..(tx + 8).min(w) {
                    t.push(scene.camera.ray(x as f32 + 0.5, y as f32 + 0.5));
                }
            }
            tiles.push(t);
        }
    }
    let light = scene.lights.first().expect("the scene needs a light");
    // The shadow queries of each tile (hits whose shading normal faces the light).
    let queries: Vec<Vec<ShadowQuery>> = tiles
        .iter()
        .map(|rays| {
            let mut scratch = OccluderScratch::default();
            let mut hits = Vec::new();
            scene.intersect_all(rays, &mut hits, &mut scratch);
            rays.iter()
                .zip(&hits)
                .filter_map(|(ray, hit)| {
                    let mut sp = scene.surface(ray, hit.as_ref()?);
                    if sp.n_geom.dot(ray.dir) > 0.0 {
                        sp.n_geom = -sp.n_geom;
                        sp.n_shade = -sp.n_shade;
                    }
                    let inc = light.illuminate(sp.p);
                    (sp.n_shade.dot(inc.l) > 0.0)
                        .then(|| shadow_query(&scene, &sp, light.position(), &inc))
                        .flatten()
                })
                .collect()
        })
        .collect();
    let n_primary: usize = tiles.iter().map(Vec::len).sum();
    let n_shadow: usize = queries.iter().map(Vec::len).sum();
    let time = |threads: usize, f: &(dyn Fn() + Sync)| -> f64 {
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
        t[runs / 2]
    };
    let primary = || {
        tiles.par_iter().for_each_init(
            || (OccluderScratch::default(), Vec::new()),
            |(s, out), rays| scene.intersect_all(rays, out, s),
        )
    };
    let shadow = || {
        queries.par_iter().for_each_init(
            || (OccluderScratch::default(), Vec::new()),
            |(s, out), q| scene.occluders(q, out, s),
        )
    };
    let all = rayon::current_num_threads();
    for threads in [1, all] {
        let tp = time(threads, &primary);
        let ts = time(threads, &shadow);
        println!(
            "{threads} thread(s): primary {n_primary} rays {:.4} s = {:.1} Mrays/s; shadow {n_shadow} rays {:.4} s = {:.1} Mrays/s",
            tp,
            n_primary as f64 / tp / 1e6,
            ts,
            n_shadow as f64 / ts / 1e6
        );
    }
}
