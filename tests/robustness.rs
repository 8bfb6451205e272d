//! Each obvhs 0.4 pitfall reproduced with obvhs alone, next to phongrt's
//! query on the same data showing the workaround holds; plus scale-independence of shadow rays and
//! degenerate input.

mod common;

use common::*;
use glam::{DVec3, Vec3A};
use obvhs::{
    BvhBuildParams, cwbvh::builder::build_cwbvh_from_tris, ray::RayHit, triangle::Triangle,
};
use phongrt::geometry::Ray;
use phongrt::scene::Scene;
use phongrt::scene::mesh::TriMesh;
use std::path::Path;
use std::time::{Duration, Instant};

/// A scene holding one OBJ mesh written from `mesh` (plus optional extra TOML), camera anywhere.
fn mesh_scene(dir: &Path, mesh: &TriMesh, object_extra: &str) -> Scene {
    std::fs::write(dir.join("m.obj"), mesh.to_obj("test mesh")).unwrap();
    let toml = format!(
        "[image]\nwidth = 8\nheight = 8\n[camera]\neye = [0, 0, 10]\nlook_at = [0, 0, 0]\nfov_y = 30\n\
         [[object]]\nkind = \"mesh\"\nfile = \"m.obj\"\n{object_extra}\n"
    );
    compile_in(dir, &toml)
}

fn quad(z: f32, half: f32) -> TriMesh {
    let p = vec![
        Vec3A::new(-half, -half, z),
        Vec3A::new(half, -half, z),
        Vec3A::new(half, half, z),
        Vec3A::new(-half, half, z),
    ];
    let mut mesh = TriMesh::plain(p, vec![Vec3A::Z; 4], vec![[0, 1, 2], [0, 2, 3]]);
    mesh.material_ids = vec![u32::MAX; 2];
    mesh
}

/// The mesh's triangles as obvhs sees them.
fn obvhs_triangles(mesh: &TriMesh) -> Vec<Triangle> {
    let v = |i: u32| mesh.positions[i as usize];
    mesh.triangles
        .iter()
        .map(|t| Triangle {
            v0: v(t[0]),
            v1: v(t[1]),
            v2: v(t[2]),
        })
        .collect()
}

fn naive_bvh(tris: &[Triangle]) -> obvhs::cwbvh::CwBvh {
    build_cwbvh_from_tris(
        tris,
        BvhBuildParams::medium_build(),
        &mut Duration::default(),
    )
}

/// obvhs on its own: its BVH with its Möller–Trumbore test and `Ray::new`.
struct Naive {
    bvh: obvhs::cwbvh::CwBvh,
    /// Triangles in BVH order.
    ordered: Vec<Triangle>,
}

impl Naive {
    fn new(tris: &[Triangle]) -> Naive {
        let bvh = naive_bvh(tris);
        let ordered = bvh
            .primitive_indices
            .iter()
            .map(|&i| tris[i as usize])
            .collect();
        Naive { bvh, ordered }
    }

    fn closest(&self, o: Vec3A, d: Vec3A) -> bool {
        let mut hit = RayHit::none();
        self.bvh.ray_traverse(
            obvhs::ray::Ray::new(o, d, 0.0, f32::INFINITY),
            &mut hit,
            |r, id| self.ordered[id].intersect(r),
        )
    }
}

/// Pitfall 1: CWBVH misses rays whose direction has a −0.0 component.
#[test]
fn negative_zero_direction_components() {
    let dir = temp_dir("negzero");
    let mesh = quad(0.0, 1.0);
    let scene = mesh_scene(&dir, &mesh, "");
    let d = Vec3A::new(-0.0, -0.0, -1.0);
    let o = Vec3A::new(0.25, 0.25, 5.0);
    // obvhs alone misses it...
    let tris = obvhs_triangles(&mesh);
    let naive = Naive::new(&tris).closest(o, d);
    eprintln!("obvhs alone with a -0.0 direction: hit = {naive}");
    assert!(
        !naive,
        "obvhs no longer misses -0.0 rays; the workaround may be dropped"
    );
    // ...phongrt hits it, in both queries.
    let ray = Ray { origin: o, dir: d };
    let hit = closest(&scene, &ray, f32::INFINITY).expect("closest hit with -0.0 direction");
    assert!((hit.t - 5.0).abs() < 1e-6);
    assert_eq!(occluder(&scene, &ray, 10.0, None), Some(0));
}

/// Pitfall 2: CWBVH ignores hits nearer than 1e-4 (in units of the direction's length).
#[test]
fn hits_nearer_than_1e_4() {
    let dir = temp_dir("near");
    let mesh = quad(0.0, 1e-3);
    let scene = mesh_scene(&dir, &mesh, "");
    let o = Vec3A::new(1e-4, 2e-4, 5e-5);
    let d = Vec3A::new(0.0, 0.0, -1.0);
    let tris = obvhs_triangles(&mesh);
    let naive = Naive::new(&tris).closest(o, d);
    eprintln!("obvhs alone, surface 5e-5 away: hit = {naive}");
    assert!(!naive, "obvhs no longer has the 1e-4 blind zone");
    for gap in [5e-5f32, 1e-7, 1e-9] {
        let ray = Ray {
            origin: Vec3A::new(1e-4, 2e-4, gap),
            dir: d,
        };
        let hit = closest(&scene, &ray, f32::INFINITY)
            .unwrap_or_else(|| panic!("missed a surface {gap} away"));
        assert!(
            (hit.t - gap).abs() <= gap * 1e-5,
            "t = {} for gap {gap}",
            hit.t
        );
        assert!(
            occluder(&scene, &ray, 1.0, None).is_some(),
            "occluder {gap} away missed"
        );
    }
}

/// Pitfall 3: `Triangle::compute_barycentric` returns (u, v)·|e1×e2|; phongrt interpolates with its
/// own watertight barycentrics, which put the hit point back on the ray.
#[test]
fn barycentrics_reproduce_the_hit_point() {
    let dir = temp_dir("bary");
    let mut mesh = quad(0.0, 3.0);
    mesh.normals = vec![Vec3A::X, Vec3A::Y, Vec3A::Z, Vec3A::new(0.0, 0.6, 0.8)];
    let scene = mesh_scene(&dir, &mesh, "");
    let tri = Triangle {
        v0: mesh.positions[0],
        v1: mesh.positions[1],
        v2: mesh.positions[2],
    };
    let o = Vec3A::new(1.0, -1.5, 4.0);
    let d = Vec3A::new(0.1, -0.2, -1.0).normalize();
    let oray = obvhs::ray::Ray::new(o, d, 0.0, f32::INFINITY);
    let t = tri.intersect(&oray);
    let uv = tri.compute_barycentric(&oray);
    let p_true = o + d * t;
    let p_naive = tri.v0 * (1.0 - uv.x - uv.y) + tri.v1 * uv.x + tri.v2 * uv.y;
    eprintln!(
        "obvhs Triangle::compute_barycentric puts the point {} away",
        (p_naive - p_true).length()
    );
    assert!(
        (p_naive - p_true).length() > 0.1,
        "compute_barycentric is no longer scaled"
    );
    let ray = Ray { origin: o, dir: d };
    let hit = closest(&scene, &ray, f32::INFINITY).unwrap();
    let sp = scene.surface(&ray, &hit);
    assert!((sp.p - p_true).length() < 1e-5, "{} vs {}", sp.p, p_true);
    // The shading normal is the barycentric blend of the vertex normals, in f64.
    let b = |p: DVec3| {
        let (a, bb, c) = (
            mesh.positions[0].as_dvec3(),
            mesh.positions[1].as_dvec3(),
            mesh.positions[2].as_dvec3(),
        );
        let area = (bb - a).cross(c - a).length();
        [
            (bb - p).cross(c - p).length() / area,
            (c - p).cross(a - p).length() / area,
            (a - p).cross(bb - p).length() / area,
        ]
    };
    let w = b(p_true.as_dvec3());
    let n = (mesh.normals[0].as_dvec3() * w[0]
        + mesh.normals[1].as_dvec3() * w[1]
        + mesh.normals[2].as_dvec3() * w[2])
        .normalize();
    assert!(
        (sp.n_shade.as_dvec3() - n).length() < 1e-5,
        "{} vs {n}",
        sp.n_shade
    );
}

/// Pitfall 4: obvhs's Möller–Trumbore test is not watertight. Rays aimed exactly at shared vertices and
/// edges of closed meshes from outside must hit; count the leaks of phongrt (target 0) and of obvhs's
/// own triangle test on the same rays.
#[test]
fn watertight_at_shared_edges_and_vertices() {
    let dir = temp_dir("watertight");
    let meshes: Vec<(&str, TriMesh, Vec3A)> = vec![
        (
            "icosphere-like uv sphere 12x24",
            TriMesh::uv_sphere(12, 24),
            Vec3A::ZERO,
        ),
        (
            "subdivided cube 6x6",
            TriMesh::subdivided_cube(6),
            Vec3A::ZERO,
        ),
        (
            "cube far from the origin",
            TriMesh::subdivided_cube(4),
            Vec3A::new(1.0e4, -2.0e4, 1.5e4),
        ),
    ];
    let mut total_rays = 0;
    let mut total_naive_leaks = 0;
    for (name, mut mesh, offset) in meshes {
        for p in &mut mesh.positions {
            *p += offset;
        }
        let scene = mesh_scene(&dir, &mesh, "");
        let tris = obvhs_triangles(&mesh);
        let naive = Naive::new(&tris);
        // Targets: every vertex, and points on every edge (midpoints and quarter points).
        let mut targets: Vec<(Vec3A, Vec3A)> = Vec::new();
        for t in &mesh.triangles {
            for k in 0..3 {
                let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
                for s in [0.0f32, 0.25, 0.5] {
                    let p = mesh.positions[a] * (1.0 - s) + mesh.positions[b] * s;
                    let n = (mesh.normals[a] + mesh.normals[b]).normalize();
                    targets.push((p, n));
                }
            }
        }
        let (mut leaks, mut naive_leaks, mut rays) = (0, 0, 0);
        let mut rng = 0x2545_F491_4F6C_DD1Du64;
        let mut rand = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        for &(target, n) in &targets {
            for _ in 0..RAYS_PER_TARGET {
                // From outside, within 45° of the outward normal, aimed exactly at the target.
                let jitter = Vec3A::new(rand(), rand(), rand()) * 0.7;
                let origin = target + (n + jitter - n * n.dot(jitter)).normalize() * 3.0;
                let d = (target - origin).normalize();
                // Keep rays that really enter the (convex) solid at the target rather than graze it.
                let q = target + d * 1e-2;
                if !inside_convex(&mesh, offset, q) {
                    continue;
                }
                // The scene's queries take render coordinates (world minus the render origin).
                let ray = Ray {
                    origin: (origin.as_dvec3() - scene.origin()).as_vec3a(),
                    dir: d,
                };
                rays += 1;
                if closest(&scene, &ray, f32::INFINITY).is_none() {
                    leaks += 1;
                }
                if occluder(&scene, &ray, 6.0, None).is_none() {
                    leaks += 1;
                }
                if !naive.closest(origin, d) {
                    naive_leaks += 1;
                }
            }
        }
        eprintln!(
            "{name}: {rays} rays at shared edges/vertices: phongrt {leaks} leaks, obvhs Möller–Trumbore {naive_leaks} leaks"
        );
        assert_eq!(leaks, 0, "{name}: rays slipped through");
        total_rays += rays;
        total_naive_leaks += naive_leaks;
    }
    eprintln!(
        "total: {total_rays} rays (closest and any-hit each); naive leaks {total_naive_leaks}"
    );
    assert!(
        total_rays >= 1_000_000,
        "the issue asks for at least 1M rays"
    );
    assert!(
        total_naive_leaks > 0,
        "the naive test should leak somewhere on these rays"
    );
}

/// Rays per target vertex/edge point: about 1.1M rays in all (each traced as a closest hit and as a
/// shadow ray).
const RAYS_PER_TARGET: usize = 115;

/// `q` lies inside every face plane of a convex mesh, by a margin.
fn inside_convex(mesh: &TriMesh, offset: Vec3A, q: Vec3A) -> bool {
    mesh.triangles.iter().all(|t| {
        let [a, b, c] = t.map(|i| (mesh.positions[i as usize] - offset).as_dvec3());
        let n = (b - a).cross(c - a).normalize();
        ((q - offset).as_dvec3() - a).dot(n) < -1e-4
    })
}

/// Pitfall 5: duplicate triangles make PLOC build a chain (quadratic). phongrt drops exact duplicates.
#[test]
fn duplicate_triangles_build_fast() {
    let dir = temp_dir("dups");
    let one = quad(0.0, 1.0);
    let mut mesh = one.clone();
    for _ in 0..25_000 {
        let base = mesh.positions.len() as u32;
        mesh.positions.extend_from_slice(&one.positions);
        mesh.normals.extend_from_slice(&one.normals);
        mesh.triangles
            .extend(one.triangles.iter().map(|t| t.map(|i| i + base)));
        mesh.material_ids.extend_from_slice(&one.material_ids);
    }
    let t0 = Instant::now();
    let scene = mesh_scene(&dir, &mesh, "");
    let took = t0.elapsed();
    eprintln!("50,002 triangles, 50,000 duplicates: compiled in {took:?}");
    assert_eq!(scene.stats().duplicates_skipped, 50_000);
    assert_eq!(scene.triangle_count(), 2);
    assert!(took < Duration::from_secs(10), "build took {took:?}");
}

/// Degenerate input in an OBJ: zero-area and collinear triangles, duplicate vertices, zero-length and
/// NaN vertex normals. It loads, degenerate triangles are skipped and counted, and every pixel is finite.
#[test]
fn degenerate_obj_input() {
    let dir = temp_dir("degenerate");
    let obj = "\
v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nv 0 0 0\nv 0 0 0\nv 2 2 0\n\
vn 0 0 0\nvn nan nan nan\nvn 0 0 1\nvn 0 0 1\n\
f 1//1 2//2 3//3\nf 1//3 3//3 4//4\n\
f 5//3 6//3 1//3\nf 1//3 5//3 7//3\nf 2//3 2//3 3//3\n";
    std::fs::write(dir.join("d.obj"), obj).unwrap();
    let toml = "[image]\nwidth = 32\nheight = 32\n[camera]\neye = [0.1, 0.2, 4]\nlook_at = [0, 0, 0]\nfov_y = 50\n\
        [[light]]\nkind = \"point\"\nposition = [1, 2, 3]\n\
        [[object]]\nkind = \"mesh\"\nfile = \"d.obj\"\n";
    let scene = compile_in(&dir, toml);
    assert_eq!(
        scene.stats().degenerate_skipped,
        3,
        "two coincident-vertex and one collinear triangle"
    );
    assert_eq!(scene.triangle_count(), 2);
    let film = render_with(&scene, 2);
    assert_all_finite(&film);
    // The centre pixel sees the quad, shaded with the fallback normals (face normal +z).
    assert_eq!(film.pixel(16, 16)[3], 1.0);
}

/// Rays exactly parallel to a plane or lying in a triangle's plane: no hit, no NaN.
#[test]
fn rays_parallel_to_surfaces() {
    let dir = temp_dir("parallel");
    let scene = mesh_scene(
        &dir,
        &quad(0.0, 1.0),
        "[[object]]\nkind = \"plane\"\npoint = [0, 0, -1]\nnormal = [0, 0, 1]\n",
    );
    for o in [Vec3A::new(-2.0, 0.0, 0.0), Vec3A::new(-2.0, 0.5, -1.0)] {
        let ray = Ray {
            origin: o,
            dir: Vec3A::X,
        };
        assert!(
            closest(&scene, &ray, f32::INFINITY).is_none(),
            "in-plane ray from {o} hit something"
        );
        assert!(occluder(&scene, &ray, 10.0, None).is_none());
    }
}

/// Shadow rays at every scene scale and far from the origin: a sphere on a plane lit at grazing
/// angles. Every unambiguous pixel matches the f64 reference's lit/shadowed verdict: no acne (plane
/// pixels wrongly in shadow) and no leaks.
#[test]
fn no_acne_or_leaks_at_any_scale() {
    let base = |scale: f64, offset: DVec3, elevation_deg: f64| {
        let e = elevation_deg.to_radians();
        let mut light = RLight::new(RKind::Directional {
            direction: DVec3::new(-e.cos(), -e.sin(), -0.3 * e.cos()),
        });
        light.diffuse = DVec3::splat(1.0);
        light.specular = DVec3::ZERO;
        let m = RMat {
            ambient: DVec3::splat(0.1),
            diffuse: DVec3::splat(0.9),
            ..RMat::default()
        };
        RScene {
            width: 96,
            height: 64,
            eye: offset + DVec3::new(0.0, 2.0, 6.0) * scale,
            look_at: offset + DVec3::new(0.0, 0.3, 0.0) * scale,
            up: DVec3::Y,
            fov_y: Some(45.0),
            ortho_height: 0.0,
            global_ambient: DVec3::splat(1.0),
            blinn: true,
            local_viewer: true,
            two_sided: true,
            background: DVec3::ZERO,
            lights: vec![light],
            objects: vec![
                (
                    RShape::Plane {
                        point: offset,
                        normal: DVec3::Y,
                    },
                    m,
                ),
                (
                    RShape::Sphere {
                        center: offset + DVec3::new(0.5, 1.0, 0.0) * scale,
                        radius: scale,
                    },
                    m,
                ),
            ],
            margin: MARGIN,
            terminator_margin: None,
        }
    };
    let mut cases = Vec::new();
    for scale in [1e-3, 1.0, 1e3, 1e5] {
        cases.push((format!("scale {scale:e}"), scale, DVec3::ZERO, MARGIN));
    }
    // f32 positions at 1e5 have ulps of 0.008: the reference needs a margin of that order.
    cases.push((
        "unit scene translated by 1e5".into(),
        1.0,
        DVec3::new(1e5, 0.0, -1e5),
        0.05,
    ));
    for (name, scale, offset, margin) in cases {
        for elevation in [1.0, 2.0, 5.0] {
            let mut s = base(scale, offset, elevation);
            s.margin = margin;
            let film = render_with(&compile(&s.to_toml()), 2);
            assert_all_finite(&film);
            let (mut wrong_dark, mut wrong_lit, mut compared) = (0, 0, 0);
            for y in 0..s.height {
                for x in 0..s.width {
                    if let RPixel::Hit(want) = s.shade(x as f64 + 0.5, y as f64 + 0.5) {
                        compared += 1;
                        let got = film.rgb(x, y).x as f64;
                        let ambient = 0.1;
                        let want_lit = want.x > ambient + 1e-3;
                        let got_lit = got > ambient + 1e-3;
                        if want_lit && !got_lit {
                            wrong_dark += 1;
                        }
                        if !want_lit && got_lit {
                            wrong_lit += 1;
                        }
                    }
                }
            }
            eprintln!(
                "{name}, light {elevation}° above the horizon: {compared} pixels, {wrong_dark} wrongly shadowed, {wrong_lit} wrongly lit"
            );
            assert_eq!((wrong_dark, wrong_lit), (0, 0), "{name}, {elevation}°");
        }
    }
}
