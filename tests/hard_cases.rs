//! The hard cases (numerically or geometrically awkward inputs) that tests/robustness.rs does not
//! already cover (see tests/HARD_CASES.md):
//! item 2's thin plates, item 4's degenerate geometry through the binary, item 5's light edge cases,
//! and item 6's f32-versus-f64 precision of the equation on the same hits. Every case prints its
//! figure, checks every pixel of every image it renders for NaN/infinity, and where a naive variant
//! exists, computes the naive figure and asserts that it is wrong.

mod common;

use common::*;
use glam::{DVec3, Vec3A};
use phongrt::description::{SceneFile, SpecularModel};
use phongrt::geometry::{Prim, SurfacePoint};
use phongrt::geometry::{Ray, SHADOW_END, intersect_plane, offset_ray_origin};
use phongrt::integrator::{RayCounts, shade_ray};
use phongrt::lights::Lighting;
use phongrt::lights::{Light, LightKind};
use phongrt::material::{Material, SpecularWeight};
use phongrt::scene::Scene;
use phongrt::shading::Terms;
use phongrt::shadows::shadow_query;
use std::path::Path;

// ---------------------------------------------------------------------------------------------
// Helpers.

/// The surface point seen through film position (fx, fy), with the two-sided flip the renderer
/// applies, and the viewer direction.
fn primary(scene: &Scene, fx: f32, fy: f32) -> Option<(Ray, Prim, SurfacePoint, Vec3A)> {
    let ray = scene.camera().ray(fx, fy);
    let hit = closest(&scene, &ray, f32::INFINITY)?;
    let mut sp = scene.surface(&ray, &hit);
    if scene.lighting().two_sided && sp.n_geom.dot(ray.dir) > 0.0 {
        sp.n_geom = -sp.n_geom;
        sp.n_shade = -sp.n_shade;
    }
    let v = if scene.lighting().local_viewer {
        -ray.dir
    } else {
        scene.camera().backward()
    };
    Some((ray, hit.prim, sp, v))
}

fn lighting(model: SpecularModel) -> Lighting {
    Lighting {
        global_ambient: Vec3A::splat(0.2),
        specular_model: model,
        local_viewer: true,
        two_sided: true,
    }
}

fn point_light(position: Vec3A, attenuation: [f32; 3]) -> Light {
    Light {
        kind: LightKind::Point { position },
        ambient: Vec3A::new(0.3, 0.2, 0.1),
        diffuse: Vec3A::ONE,
        specular: Vec3A::ONE,
        attenuation,
        range: None,
        shadows: false,
        exact: None,
    }
}

fn finite(t: &Terms) -> bool {
    t.emission.is_finite()
        && t.ambient.is_finite()
        && t.diffuse.is_finite()
        && t.specular.is_finite()
}

/// `x^e` the way a naive implementation writes it: exp(e·ln x).
fn naive_pow(x: f32, e: f32) -> f32 {
    (e * x.ln()).exp()
}

// ---------------------------------------------------------------------------------------------
// Item 5: light edge cases.

/// A point light lying exactly on a surface lights the scene around it: (a) a light on a wall (plane)
/// lights a sphere in front of it; (b) a light on a sphere lights a wall, and no segment from the
/// wall to the light passes through the sphere. The shadow segment ends 2⁻²¹·(d + |light|) short of
/// the light (`geometry::shadow_t_max`), so the surface the light lies on never shadows anything: the image equals
/// the one rendered with shadows off, pixel for pixel. A naive full-length segment finds that surface at
/// t ≈ d and darkens receiver pixels. The surface holding the light has n·l ≤ 0 everywhere (it is the
/// light's tangent plane): ambient only.
#[test]
fn point_light_lying_on_a_lit_surface() {
    let cases = [
        (
            "light on a wall, lighting a sphere",
            "eye = [-1.2, 0.3, 4]\nlook_at = [-0.6, 0, 0]",
            "position = [-2, 0.1, 0.2]",
            "[[object]]\nkind = \"plane\"\npoint = [-2, 0, 0]\nnormal = [1, 0, 0]\nmaterial = \"m\"\n\
             [[object]]\nkind = \"sphere\"\ncenter = [0, 0, 0]\nradius = 1\nmaterial = \"m\"\n",
            true,
        ),
        (
            "light on a sphere, lighting a wall",
            "eye = [-1, 0.5, 6]\nlook_at = [2, 0, 0]",
            "position = [1, 0, 0]",
            "[[object]]\nkind = \"plane\"\npoint = [3, 0, 0]\nnormal = [-1, 0, 0]\nmaterial = \"m\"\n\
             [[object]]\nkind = \"sphere\"\ncenter = [0, 0, 0]\nradius = 1\nmaterial = \"m\"\n",
            false,
        ),
    ];
    let mut total_naive = 0;
    for (name, camera, light, objects, sphere_receives) in cases {
        let toml = |shadows: bool| {
            format!(
                "[image]\nwidth = 64\nheight = 48\n[camera]\n{camera}\nfov_y = 50\n\
                 [[light]]\nkind = \"point\"\n{light}\nambient = [0.1, 0.1, 0.1]\nshadows = {shadows}\n\
                 [[material]]\nname = \"m\"\nambient = [0.3, 0.3, 0.3]\ndiffuse = [0.7, 0.6, 0.5]\nspecular = [0.5, 0.5, 0.5]\nshininess = 20\n\
                 {objects}"
            )
        };
        let scene = compile(&toml(true));
        let free = compile(&toml(false));
        let (film, film_free) = (render_with(&scene, 2), render_with(&free, 2));
        assert_all_finite(&film);
        assert_all_finite(&film_free);
        let light = scene.lights()[0].position().unwrap();
        let (mut lit_px, mut wrong, mut naive_wrong, mut holder_px) = (0, 0, 0, 0);
        for y in 0..48 {
            for x in 0..64 {
                let Some((_, prim, sp, _)) = primary(&scene, x as f32 + 0.5, y as f32 + 0.5) else {
                    continue;
                };
                let receiver = matches!(prim, Prim::Sphere { .. }) == sphere_receives;
                let inc = scene.lights()[0].illuminate64(sp.p.as_dvec3()).to_f32();
                if !receiver {
                    // The surface holding the light: ambient only, 0.3·0.2 + 0.3·0.1·att (att = 1).
                    holder_px += 1;
                    assert!(
                        sp.n_shade.dot(inc.l) <= 1e-6,
                        "{name}: holder lit at ({x},{y})"
                    );
                    let want = 0.3f64 * 0.2 + 0.3 * 0.1;
                    let got = film.pixel(x, y)[0] as f64;
                    assert!(
                        (got - want).abs() < 1e-4,
                        "{name}: holder pixel ({x},{y}) = {got}, want {want}"
                    );
                    continue;
                }
                if sp.n_shade.dot(inc.l) <= 0.0 {
                    continue;
                }
                lit_px += 1;
                if film.pixel(x, y) != film_free.pixel(x, y) {
                    wrong += 1;
                }
                // Naive: the same offset origin, but the segment runs the full distance.
                let o = offset_ray_origin(sp.p, sp.p_error, sp.n_geom, inc.l);
                let to = light - o;
                let ray = Ray {
                    origin: o,
                    dir: to / to.length(),
                };
                if occluder(&scene, &ray, to.length(), None).is_some() {
                    naive_wrong += 1;
                }
            }
        }
        eprintln!(
            "{name}: {lit_px} lit receiver pixels, {wrong} wrongly shadowed (segment to d - 2^-21 (d + |light|)); \
             naive full-length segment: {naive_wrong} wrongly shadowed; {holder_px} pixels of the holding surface, ambient only"
        );
        assert!(
            lit_px > 100 && holder_px > 100,
            "{name}: {lit_px} / {holder_px} pixels"
        );
        assert_eq!(wrong, 0, "{name}");
        total_naive += naive_wrong;
    }
    const { assert!(SHADOW_END > 0.0 && SHADOW_END < 1e-6) };
    assert!(
        total_naive > 0,
        "the naive segment no longer hits the holding surface; the case is not hard"
    );
}

/// A point light at distance 0 from the shaded point (the light lies on the plane, and the centre pixel
/// of an orthographic view hits it exactly). README "Defined limits": l is taken as zero, so only the
/// light's ambient term remains, and with attenuation [0, 0, 1] the denominator is 0 and the light
/// contributes nothing. Neighbouring pixels get ka·La/d² (huge near the light, finite), equal to f64.
/// Naive: l = 0/0 = NaN and att = 1/0 = ∞.
#[test]
fn light_at_distance_zero() {
    for (att, label) in [
        ([0.0, 0.0, 1.0], "[0, 0, 1]"),
        ([1.0, 0.0, 0.0], "[1, 0, 0]"),
    ] {
        let toml = format!(
            "[image]\nwidth = 33\nheight = 33\n[camera]\neye = [0, 5, 0]\nlook_at = [0, 0, 0]\nup = [0, 0, -1]\n\
             projection = \"orthographic\"\nheight = 0.033\n\
             [[light]]\nkind = \"point\"\nposition = [0, 0, 0]\nambient = [0.3, 0.2, 0.1]\nattenuation = [{}, {}, {}]\n\
             [[material]]\nname = \"m\"\nambient = [0.5, 0.5, 0.5]\nspecular = [1, 1, 1]\nshininess = 10\n\
             [[object]]\nkind = \"plane\"\npoint = [0, 0, 0]\nnormal = [0, 1, 0]\nmaterial = \"m\"\n",
            att[0], att[1], att[2]
        );
        let scene = compile(&toml);
        let film = render_with(&scene, 2);
        assert_all_finite(&film);
        let (_, _, sp, _) = primary(&scene, 16.5, 16.5).unwrap();
        assert_eq!(
            sp.p,
            Vec3A::ZERO,
            "the centre pixel must hit the light exactly"
        );
        let centre = film.rgb(16, 16);
        let want_centre = if att[0] == 0.0 {
            DVec3::splat(0.5 * 0.2)
        } else {
            DVec3::splat(0.5 * 0.2) + 0.5 * DVec3::new(0.3, 0.2, 0.1)
        };
        assert!(
            (centre.as_dvec3() - want_centre).abs().max_element() < 1e-7,
            "{label}: centre {centre} vs {want_centre}"
        );
        // Neighbours: ambient ka·La·att(d), n·l = 0 (the light is in the plane).
        let mut worst = 0.0f64;
        let mut brightest = 0.0f32;
        for y in 0..33 {
            for x in 0..33 {
                if (x, y) == (16, 16) {
                    continue;
                }
                let (_, _, sp, _) = primary(&scene, x as f32 + 0.5, y as f32 + 0.5).unwrap();
                let d = sp.p.as_dvec3().length();
                let a = 1.0 / (att[0] as f64 + att[2] as f64 * d * d);
                let want = 0.5 * 0.2 + 0.5 * 0.3 * a;
                let got = film.pixel(x, y)[0];
                brightest = brightest.max(got);
                worst = worst.max((got as f64 - want).abs() / want);
            }
        }
        // The same through the equation directly: p exactly at the light.
        let light = point_light(Vec3A::ZERO, att);
        let m = Material {
            specular: Vec3A::ONE,
            shininess: 10.0,
            ..Material::default()
        };
        let t = shade(
            &lighting(SpecularModel::Blinn),
            &[light],
            &m,
            Vec3A::ZERO,
            Vec3A::Y,
            Vec3A::Y,
            |_, _| 1.0,
        );
        assert!(finite(&t) && t.diffuse == Vec3A::ZERO && t.specular == Vec3A::ZERO);
        // Naive: l = (q − p)/|q − p| and 1/(c + l·d + q·d²) evaluated as written.
        let naive_l = (Vec3A::ZERO - Vec3A::ZERO) / (Vec3A::ZERO - Vec3A::ZERO).length();
        let naive_att = 1.0 / (att[0] + att[1] * 0.0 + att[2] * 0.0);
        eprintln!(
            "distance 0, attenuation {label}: centre {centre} (want {want_centre}); neighbours up to {brightest:.1}, \
             largest rel. error vs f64 {worst:.1e}; naive l = {naive_l}, naive att = {naive_att}"
        );
        assert!(worst < 1e-5, "{label}: neighbours off by {worst:e}");
        assert!(naive_l.is_nan());
        if att[0] == 0.0 {
            assert!(naive_att.is_infinite());
            assert!(
                brightest > 1e3,
                "the neighbours should be huge ({brightest})"
            );
        }
    }
}

/// A plane point exactly on the spot cone boundary (−l·s == cos cutoff in f32) is inside, as in GL,
/// through the renderer's own shading of a ray that hits that point. A naive strict test (>) puts
/// it outside.
#[test]
fn spot_cone_boundary_pixel_is_inside() {
    let toml = "[image]\nwidth = 32\nheight = 32\n[camera]\neye = [0, 4, 3]\nlook_at = [0, 0, 0]\nfov_y = 60\n\
        [[light]]\nkind = \"spot\"\nposition = [0, 1, 0]\ndirection = [0, -1, 0]\nspot_cutoff = 45\nspot_exponent = 1\n\
        [[object]]\nkind = \"plane\"\npoint = [0, 0, 0]\nnormal = [0, 1, 0]\n";
    let scene = compile(toml);
    assert_all_finite(&render_with(&scene, 2));
    let LightKind::Spot {
        cos_cutoff,
        position,
        axis,
        ..
    } = scene.lights()[0].kind
    else {
        unreachable!()
    };
    // Walk x in ulp steps across the boundary near x = tan 45° = 1; with exponent 1, spot = cos itself.
    let mut x = 1.0f32;
    for _ in 0..2000 {
        x = x.next_down();
    }
    let (mut on_boundary, mut outside) = (None, None);
    for _ in 0..4000 {
        let p = Vec3A::new(x, 0.0, 0.0);
        let l = (position - p) / (position - p).length();
        let cos = -l.dot(axis);
        if cos == cos_cutoff && on_boundary.is_none() {
            on_boundary = Some(x);
        }
        if cos < cos_cutoff && outside.is_none() {
            outside = Some(x);
        }
        x = x.next_up();
    }
    let xb = on_boundary.expect("no f32 point with cos == cos_cutoff found");
    // Shade a ray straight down onto (xb, 0, 0): it lands exactly there.
    let ray = Ray {
        origin: Vec3A::new(xb, 3.0, 0.0),
        dir: -Vec3A::Y,
    };
    let (_, _, sp, _) = {
        let hit = closest(&scene, &ray, f32::INFINITY).unwrap();
        (ray, hit.prim, scene.surface(&ray, &hit), -ray.dir)
    };
    assert_eq!(sp.p, Vec3A::new(xb, 0.0, 0.0));
    let terms = shade_ray(&scene, &ray, &mut RayCounts::default()).unwrap();
    let spot = scene.lights()[0]
        .illuminate64(sp.p.as_dvec3())
        .to_f32()
        .spot;
    let naive_inside = -((position - sp.p) / (position - sp.p).length()).dot(axis) > cos_cutoff;
    let xo = outside.unwrap();
    let spot_out = scene.lights()[0]
        .illuminate64((Vec3A::new(xo, 0.0, 0.0)).as_dvec3())
        .to_f32()
        .spot;
    eprintln!(
        "spot cone boundary at x = {xb:?}: spot = {spot} (cos cutoff {cos_cutoff}), diffuse {}; naive strict test inside = {naive_inside}; \
         first point outside x = {xo:?}: spot = {spot_out}",
        terms.diffuse
    );
    // Inside, with the value cos¹ (evaluated in f64, so within an ulp of the f32 cosine).
    assert!((spot - cos_cutoff).abs() <= 1e-7, "{spot} vs {cos_cutoff}");
    assert!(terms.diffuse.x > 0.0);
    assert!(!naive_inside);
    assert_eq!(spot_out, 0.0);
}

/// spot_exponent 0: spot = 1 everywhere inside the cone, also where −l·s = 0 (a 90° cone's rim,
/// 0⁰ = 1); naive exp(e·ln x) gives NaN there. spot_exponent 128: cos¹²⁸ matches f64 inside a 30° cone
/// (down to ~1e-8 at the rim), no underflow to NaN.
#[test]
fn spot_exponent_0_and_128() {
    let spot = |cutoff: f32, exponent: f32| Light {
        kind: LightKind::Spot {
            position: Vec3A::ZERO,
            axis: -Vec3A::Y,
            cos_cutoff: cutoff.to_radians().cos(),
            exponent,
            cone: true,
            smooth: None,
        },
        ..point_light(Vec3A::ZERO, [1.0, 0.0, 0.0])
    };
    // Exponent 0 on a 90° cone: the rim (l ⟂ s) is inside (cos 90° rounds to −4.4e-8 < 0) and gets 0⁰ = 1.
    let rim = spot(90.0, 0.0)
        .illuminate64((Vec3A::new(2.0, 0.0, 0.0)).as_dvec3())
        .to_f32()
        .spot;
    let naive_rim = naive_pow(0.0f32.max(0.0), 0.0);
    let mut e0_not_one = 0;
    for i in 0..=900 {
        let a = (i as f64 * 0.1).to_radians();
        let p = Vec3A::new(a.sin() as f32, -a.cos() as f32, 0.0) * 3.0;
        if spot(90.0, 0.0).illuminate64(p.as_dvec3()).to_f32().spot != 1.0 {
            e0_not_one += 1;
        }
    }
    eprintln!(
        "spot_exponent 0: rim spot = {rim}, points in (0°, 90°] with spot != 1: {e0_not_one}; naive exp(0·ln 0) = {naive_rim}"
    );
    assert_eq!(rim, 1.0);
    assert_eq!(e0_not_one, 0);
    assert!(naive_rim.is_nan());
    // Exponent 128 inside a 30° cone against f64.
    let (mut worst, mut naive_worst) = (0.0f64, 0.0f64);
    let mut smallest = 1.0f32;
    for i in 0..3000 {
        let a = (i as f64 * 0.01).to_radians();
        let p = Vec3A::new(a.sin() as f32, -a.cos() as f32, 0.3) * 2.5;
        let s = spot(30.0, 128.0).illuminate64(p.as_dvec3()).to_f32().spot;
        assert!(s.is_finite() && s >= 0.0);
        let pd = p.as_dvec3();
        let want = (-(-pd).normalize().dot(DVec3::NEG_Y)).powf(128.0);
        let cut = (30.0f32.to_radians().cos()) as f64;
        let cos = (-pd).normalize().dot(DVec3::Y);
        if (cos - cut).abs() < 1e-6 {
            continue; // f32 and f64 may decide the rim differently
        }
        if cos < cut {
            assert_eq!(s, 0.0);
            continue;
        }
        smallest = smallest.min(s);
        worst = worst.max((s as f64 - want).abs() / want);
        // Naive: the cosine and its power in f32.
        let l = (-p).normalize();
        let naive = (-l.dot(-Vec3A::Y)).max(0.0).powf(128.0);
        naive_worst = naive_worst.max((naive as f64 - want).abs() / want);
    }
    eprintln!(
        "spot_exponent 128: smallest inside value {smallest:e}, largest rel. error vs f64 {worst:.1e}; naive f32 cos^128: {naive_worst:.1e}"
    );
    assert!(smallest > 0.0 && smallest < 1e-7);
    assert!(worst < 1e-6, "cos^128 off by {worst:e}");
    assert!(
        naive_worst > 5.0 * worst,
        "naive f32 cos^128 is as good ({naive_worst:e})"
    );
    // And rendered images with both exponents are finite everywhere.
    for e in [0, 128] {
        let toml = format!(
            "[image]\nwidth = 48\nheight = 32\n[camera]\neye = [0, 4, 5]\nlook_at = [0, 0, 0]\nfov_y = 50\n\
             [[light]]\nkind = \"spot\"\nposition = [0, 3, 0]\ndirection = [0, -1, 0]\nspot_cutoff = 90\nspot_exponent = {e}\n\
             [[object]]\nkind = \"plane\"\npoint = [0, 0, 0]\nnormal = [0, 1, 0]\n\
             [[object]]\nkind = \"sphere\"\ncenter = [0, 0.5, 0]\nradius = 0.5\n"
        );
        assert_all_finite(&render_with(&compile(&toml), 2));
    }
}

/// Shininess 0: S = 0⁰ = 1 wherever n·l > 0, even where r·v < 0 or n·h = 0 (naive exp(α·ln x) gives
/// NaN, a naive `cos > 0` guard gives 0); S = 0 where n·l ≤ 0. Shininess 10000: no NaN, S ≤ 1, and
/// subnormal results stay ≥ 0.
#[test]
fn shininess_0_and_10000() {
    let m = |shininess: f32| Material {
        ambient: Vec3A::ZERO,
        diffuse: Vec3A::ZERO,
        specular: Vec3A::ONE,
        shininess,
        ..Material::default()
    };
    let n = Vec3A::Y;
    let dir_light = |l: Vec3A| Light {
        kind: LightKind::Directional {
            to_light: l.normalize(),
        },
        ..point_light(Vec3A::ZERO, [1.0, 0.0, 0.0])
    };
    // Phong: l at 45°, v on the same side, so r points away from v: r·v < 0.
    let l = Vec3A::new(1.0, 1.0, 0.0).normalize();
    let v = Vec3A::new(1.0, 0.2, 0.0).normalize();
    let rv = (n * (2.0 * n.dot(l)) - l).dot(v);
    let phong = shade(
        &lighting(SpecularModel::Phong),
        &[dir_light(l)],
        &m(0.0),
        Vec3A::ZERO,
        n,
        v,
        |_, _| 1.0,
    );
    // Blinn with n·h = 0 exactly: v = (−0.6, −0.8, 0) against l = (0.6, 0.8, 0)... h = 0; use l + v ⟂ n.
    let l2 = Vec3A::new(0.6, 0.8, 0.0);
    let v2 = Vec3A::new(0.6, -0.8, 0.0);
    let blinn = shade(
        &lighting(SpecularModel::Blinn),
        &[dir_light(l2)],
        &m(0.0),
        Vec3A::ZERO,
        n,
        v2,
        |_, _| 1.0,
    );
    let facing_away = shade(
        &lighting(SpecularModel::Blinn),
        &[dir_light(-l)],
        &m(0.0),
        Vec3A::ZERO,
        n,
        v,
        |_, _| 1.0,
    );
    let naive = naive_pow(rv.max(0.0), 0.0);
    let guarded = if rv > 0.0 { rv.powf(0.0) } else { 0.0 };
    eprintln!(
        "shininess 0: Phong r·v = {rv:.3} → S = {}, Blinn n·h = 0 → S = {}, n·l < 0 → S = {}; naive exp(0·ln 0) = {naive}, naive guard = {guarded}",
        phong.specular.x, blinn.specular.x, facing_away.specular.x
    );
    assert!(rv < 0.0);
    assert_eq!(phong.specular, Vec3A::ONE);
    assert_eq!(blinn.specular, Vec3A::ONE);
    assert_eq!(facing_away.specular, Vec3A::ZERO);
    assert!(naive.is_nan());
    assert_eq!(guarded, 0.0);
    // Shininess 10000 over many directions: finite, in [0, 1].
    let (mut max_s, mut min_pos, mut subnormal) = (0.0f32, 1.0f32, 0);
    for model in [SpecularModel::Blinn, SpecularModel::Phong] {
        for i in 0..200 {
            for j in 0..50 {
                let a = i as f32 * 0.0045; // up to ~0.9 rad from the normal
                let b = j as f32 * 0.02 - 0.5; // n·h from 1 down to cos 0.25 (S down to subnormal and 0)
                let l = Vec3A::new(a.sin(), a.cos(), 0.0);
                let v = Vec3A::new(-(a + b).sin(), (a + b).cos(), 0.0001 * j as f32).normalize();
                let t = shade(
                    &lighting(model),
                    &[dir_light(l)],
                    &m(10_000.0),
                    Vec3A::ZERO,
                    n,
                    v,
                    |_, _| 1.0,
                );
                let s = t.specular.x;
                assert!(s.is_finite() && s >= 0.0, "S = {s}");
                max_s = max_s.max(s);
                if s > 0.0 {
                    min_pos = min_pos.min(s);
                    if s < f32::MIN_POSITIVE {
                        subnormal += 1;
                    }
                }
            }
        }
    }
    eprintln!(
        "shininess 10000: largest S {max_s}, smallest positive S {min_pos:e}, {subnormal} subnormal values, no NaN"
    );
    assert!(max_s <= 1.0 + 1e-6, "S = {max_s} > 1");
    assert!(
        subnormal > 0,
        "the sweep does not reach the underflow range"
    );
    // A rendered sphere at shininess 0 and 10000: every pixel finite.
    for shininess in [0, 10000] {
        for model in ["blinn", "phong"] {
            let toml = format!(
                "[image]\nwidth = 48\nheight = 32\n[camera]\neye = [0, 0, 4]\nlook_at = [0, 0, 0]\nfov_y = 40\n\
                 [lighting]\nspecular_model = \"{model}\"\n\
                 [[light]]\nkind = \"point\"\nposition = [2, 2, 3]\n\
                 [[material]]\nname = \"m\"\nspecular = [1, 1, 1]\nshininess = {shininess}\n\
                 [[object]]\nkind = \"sphere\"\ncenter = [0, 0, 0]\nradius = 1\nmaterial = \"m\"\n"
            );
            assert_all_finite(&render_with(&compile(&toml), 2));
        }
    }
}

/// n·l exactly 0: a directional light travelling parallel to a plane. The plane gets exactly its
/// ambient terms (no diffuse, no specular, no shadow ray); a naive shadow ray from a point on the
/// plane along l computes t = 0/0 = NaN against the plane.
#[test]
fn n_dot_l_exactly_zero() {
    let toml = "[image]\nwidth = 48\nheight = 32\n[camera]\neye = [0, 3, 4]\nlook_at = [0, 0, 0]\nfov_y = 50\n\
        [[light]]\nkind = \"directional\"\ndirection = [1, 0, 0]\nambient = [0.25, 0.5, 0.75]\n\
        [[material]]\nname = \"m\"\nambient = [0.4, 0.4, 0.4]\nspecular = [1, 1, 1]\nshininess = 5\n\
        [[object]]\nkind = \"plane\"\npoint = [0, 0, 0]\nnormal = [0, 1, 0]\nmaterial = \"m\"\n";
    let scene = compile(toml);
    let film = render_with(&scene, 2);
    assert_all_finite(&film);
    let want = DVec3::splat(0.4 * 0.2) + 0.4 * DVec3::new(0.25, 0.5, 0.75);
    let (mut plane_px, mut worst) = (0, 0.0f64);
    let mut counts = RayCounts::default();
    for y in 0..32 {
        for x in 0..48 {
            let ray = scene.camera().ray(x as f32 + 0.5, y as f32 + 0.5);
            let Some(t) = shade_ray(&scene, &ray, &mut counts) else {
                continue;
            };
            plane_px += 1;
            assert_eq!((t.diffuse, t.specular), (Vec3A::ZERO, Vec3A::ZERO));
            worst = worst.max((film.rgb(x, y).as_dvec3() - want).abs().max_element() / want.x);
        }
    }
    let l = Vec3A::X;
    let naive_t = Vec3A::Y.dot(Vec3A::ZERO - Vec3A::new(0.5, 0.0, 0.5)) / Vec3A::Y.dot(l);
    let robust = intersect_plane(
        &Ray {
            origin: Vec3A::new(0.5, 0.0, 0.5),
            dir: l,
        },
        Vec3A::ZERO,
        Vec3A::Y,
        f32::INFINITY,
    );
    eprintln!(
        "n·l = 0: {plane_px} plane pixels ambient only (largest rel. error {worst:.1e}), {} shadow rays cast; naive plane t = {naive_t}, phongrt: {robust:?}",
        counts.shadow
    );
    assert!(plane_px > 500 && worst < 1e-6);
    assert_eq!(counts.shadow, 0);
    assert!(naive_t.is_nan());
    assert_eq!(robust, None);
}

// ---------------------------------------------------------------------------------------------
// Item 2: light leaking through thin geometry.

/// Two parallel plates 1e-4 apart at unit scale, lit from above. The camera sits in the gap, so the
/// lower half of the image sees the lower plate's top face: every such pixel is in the upper plate's
/// shadow (ambient only). Count the pixels that are lit anyway (leaks): target 0. A naive fixed
/// shadow-ray offset of 1e-3 starts above the upper plate and leaks everywhere. Both as analytic planes
/// and as triangle meshes.
#[test]
fn parallel_plates_1e_4_apart_do_not_leak() {
    let dir = temp_dir("plates");
    let quad = |y: f32| {
        format!("v -50 {y} -50\nv 50 {y} -50\nv 50 {y} 50\nv -50 {y} 50\nf 1 2 3\nf 1 3 4\n")
    };
    std::fs::write(dir.join("lower.obj"), quad(1.0)).unwrap();
    std::fs::write(dir.join("upper.obj"), quad(1.0001)).unwrap();
    let planes = "[[object]]\nkind = \"plane\"\npoint = [0, 1, 0]\nnormal = [0, 1, 0]\nmaterial = \"m\"\n\
                  [[object]]\nkind = \"plane\"\npoint = [0, 1.0001, 0]\nnormal = [0, 1, 0]\nmaterial = \"m\"\n";
    let meshes = "[[object]]\nkind = \"mesh\"\nfile = \"lower.obj\"\nmaterial = \"m\"\n\
                  [[object]]\nkind = \"mesh\"\nfile = \"upper.obj\"\nmaterial = \"m\"\n";
    let mut total_leaks = 0;
    for (name, objects) in [("planes", planes), ("meshes", meshes)] {
        for (elevation, light_dir) in [
            (90, "[0, -1, 0]"),
            (30, "[0.866, -0.5, 0.1]"),
            (5, "[-0.996, -0.0872, 0.02]"),
        ] {
            let toml = format!(
                "[image]\nwidth = 64\nheight = 48\n[camera]\neye = [0, 1.00005, 0]\nlook_at = [1, 1.00005, 0.3]\nfov_y = 2\n\
                 [[light]]\nkind = \"directional\"\ndirection = {light_dir}\n\
                 [[material]]\nname = \"m\"\nambient = [0.1, 0.1, 0.1]\ndiffuse = [0.9, 0.9, 0.9]\n{objects}"
            );
            let scene = compile_in(&dir, &toml);
            let film = render_with(&scene, 2);
            assert_all_finite(&film);
            let (mut lower_px, mut leaks, mut naive_leaks) = (0, 0, 0);
            for y in 0..48 {
                for x in 0..64 {
                    let Some((_, _, sp, _)) = primary(&scene, x as f32 + 0.5, y as f32 + 0.5)
                    else {
                        continue;
                    };
                    if sp.n_shade.y <= 0.0 {
                        continue; // the upper plate's underside
                    }
                    lower_px += 1;
                    // Ambient only: 0.1·0.2 = 0.02.
                    if film.pixel(x, y)[0] > 0.02 + 1e-4 {
                        leaks += 1;
                    }
                    let l = scene.lights()[0].illuminate64(sp.p.as_dvec3()).to_f32().l;
                    let naive = Ray {
                        origin: sp.p + sp.n_geom * 1e-3,
                        dir: l,
                    };
                    if occluder(&scene, &naive, f32::INFINITY, None).is_none() {
                        naive_leaks += 1;
                    }
                }
            }
            eprintln!(
                "plates 1e-4 apart ({name}), light {elevation}° above: {lower_px} lower-plate pixels, {leaks} leaks; naive offset 1e-3: {naive_leaks} leaks"
            );
            assert!(lower_px > 1000);
            assert!(naive_leaks > 0);
            total_leaks += leaks;
        }
    }
    assert_eq!(total_leaks, 0);
}

// ---------------------------------------------------------------------------------------------
// Item 4: degenerate geometry, through the binary.

/// An OBJ with two good triangles (with zero-length and NaN vertex normals), two zero-area triangles
/// (repeated index, duplicate vertex positions), a collinear one, one whose area underflows to 0 in
/// f32 (edges of 1e-30), and an exact duplicate. `phongrt render` loads it, its stats line reports "4 degenerate, 1
/// duplicate skipped", and every channel of the EXR is finite. A naive face normal of a collinear
/// triangle is NaN.
#[test]
fn degenerate_triangles_counted_in_the_stats_line() {
    let dir = temp_dir("degenerate-bin");
    let obj = "\
v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n\
v 0.5 0.5 0.5\nv 0.5 0.5 0.5\nv 0 0 0.5\nv 0.25 0.25 0.5\nv 0.75 0.75 0.5\n\
v 0 0 1\nv 1e-30 0 1\nv 0 1e-30 1\n\
vn 0 0 0\nvn nan nan nan\nvn 0 0 1\n\
f 1//1 2//2 3//3\nf 1//3 3//3 4//1\n\
f 5//3 5//3 7//3\nf 5//3 6//3 7//3\nf 7//3 8//3 9//3\nf 10//3 11//3 12//3\n\
f 3//3 1//3 2//3\n";
    std::fs::write(dir.join("d.obj"), obj).unwrap();
    std::fs::write(
        dir.join("d.toml"),
        "[image]\nwidth = 40\nheight = 30\n[camera]\neye = [0.1, 0.2, 4]\nlook_at = [0, 0, 0]\nfov_y = 50\n\
         [[light]]\nkind = \"point\"\nposition = [1, 2, 3]\n\
         [[material]]\nname = \"m\"\nspecular = [1, 1, 1]\nshininess = 30\n\
         [[object]]\nkind = \"mesh\"\nfile = \"d.obj\"\nmaterial = \"m\"\n\
         [[object]]\nkind = \"plane\"\npoint = [0, 0, -1]\nnormal = [0, 0, 1]\n",
    )
    .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(["render", "d.toml", "-o", "d.exr"])
        .current_dir(&dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let line = stderr
        .lines()
        .find(|l| l.starts_with("phongrt: "))
        .unwrap_or_default();
    eprintln!("stats line: {line}");
    assert!(
        line.contains("2 triangles (4 degenerate, 1 duplicate skipped)"),
        "{line}"
    );
    let exr = phongrt::film::read_exr(&dir.join("d.exr")).unwrap();
    let mut values = 0;
    for (name, v) in &exr.channels {
        assert!(
            v.iter().all(|x| x.is_finite()),
            "channel {name} has NaN/inf"
        );
        values += v.len();
    }
    // The centre sees the quad.
    let a = exr.channel("A").unwrap();
    assert_eq!(a[15 * 40 + 20], 1.0);
    let naive_n = (Vec3A::new(0.25, 0.25, 0.5) - Vec3A::new(0.0, 0.0, 0.5))
        .cross(Vec3A::new(0.75, 0.75, 0.5) - Vec3A::new(0.0, 0.0, 0.5))
        .normalize();
    eprintln!(
        "{values} EXR values, all finite; naive face normal of the collinear triangle: {naive_n}"
    );
    assert!(naive_n.is_nan());
}

/// Rays lying exactly in a triangle's plane (a camera column edge-on to a quad): phongrt's watertight
/// test calls them misses; no pixel is NaN. obvhs's own Möller–Trumbore test on the same rays is
/// reported for comparison.
#[test]
fn rays_in_a_triangle_plane_from_the_camera() {
    let dir = temp_dir("edge-on");
    std::fs::write(
        dir.join("q.obj"),
        "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3\nf 1 3 4\n",
    )
    .unwrap();
    // Camera in the plane z = 0 looking along +x; the centre column's rays have dir.z == 0 exactly.
    let toml = "[image]\nwidth = 33\nheight = 33\n[camera]\neye = [-3, 0, 0]\nlook_at = [0, 0, 0]\nfov_y = 60\n\
        [[light]]\nkind = \"point\"\nposition = [-2, 1, 0]\n\
        [[object]]\nkind = \"mesh\"\nfile = \"q.obj\"\n";
    let scene = compile_in(&dir, toml);
    let film = render_with(&scene, 2);
    assert_all_finite(&film);
    let mut in_plane = 0;
    let mut naive_hits = 0;
    let tri = obvhs::triangle::Triangle {
        v0: Vec3A::new(-1.0, -1.0, 0.0),
        v1: Vec3A::new(1.0, -1.0, 0.0),
        v2: Vec3A::new(1.0, 1.0, 0.0),
    };
    for y in 0..33 {
        let ray = scene.camera().ray(16.5, y as f32 + 0.5);
        assert_eq!(ray.dir.z, 0.0);
        in_plane += 1;
        assert!(closest(&scene, &ray, f32::INFINITY).is_none());
        assert_eq!(film.pixel(16, y)[3], 0.0);
        let t = tri.intersect(&obvhs::ray::Ray::new(
            ray.origin,
            ray.dir,
            0.0,
            f32::INFINITY,
        ));
        if t.is_finite() {
            naive_hits += 1;
        }
    }
    eprintln!(
        "{in_plane} in-plane rays: phongrt 0 hits, 0 NaN pixels; obvhs Möller–Trumbore: {naive_hits} finite hits"
    );
}

// ---------------------------------------------------------------------------------------------
// Item 6: precision of the equation, the same hits in f32 and f64.

/// The lighting equation in f64, written from the README, for widened f32 inputs: point p, unit
/// shading normal n, viewer v, and the shadow verdicts V the f32 path found. Returns None where a
/// discrete decision (inside the cone, n·l > 0) comes out differently in f64 than in f32.
#[allow(clippy::too_many_arguments)]
fn equation_f64(
    scene: &Scene,
    m: &Material,
    p: DVec3,
    n: DVec3,
    v: DVec3,
    vis: &[f32],
    p32: Vec3A,
    n32: Vec3A,
) -> Option<DVec3> {
    let w = |x: Vec3A| x.as_dvec3();
    // Unit vectors in f64: an f32 unit vector's length is off by up to an ulp, which cos^α would
    // amplify α-fold in the reference itself.
    let (n, v) = (n.normalize(), v.normalize());
    let blinn = scene.lighting().specular_model == SpecularModel::Blinn;
    let mut c = w(m.emission) + w(m.ambient) * w(scene.lighting().global_ambient);
    for (i, light) in scene.lights().iter().enumerate() {
        let inc32 = light.illuminate64(p32.as_dvec3()).to_f32();
        let (l, att, spot) = match light.kind {
            LightKind::Directional { to_light } => (w(to_light).normalize(), 1.0, 1.0),
            LightKind::Point { position } | LightKind::Spot { position, .. } => {
                let to = w(position) - p;
                let d = to.length();
                let l = if d > 0.0 { to / d } else { DVec3::ZERO };
                let [a, b, q] = light.attenuation.map(|x| x as f64);
                let den = a + b * d + q * d * d;
                let att = if den > 0.0 { 1.0 / den } else { 0.0 };
                let spot = match light.kind {
                    LightKind::Spot {
                        axis,
                        cos_cutoff,
                        exponent,
                        cone: true,
                        ..
                    } => {
                        let cos = -l.dot(w(axis).normalize());
                        if cos >= cos_cutoff as f64 {
                            cos.max(0.0).powf(exponent as f64)
                        } else {
                            0.0
                        }
                    }
                    _ => 1.0,
                };
                (l, att, spot)
            }
        };
        if (spot > 0.0) != (inc32.spot > 0.0) {
            return None;
        }
        let k = spot * att;
        if k == 0.0 {
            continue;
        }
        c += w(m.ambient) * w(light.ambient) * k;
        let ndl = n.dot(l);
        if (ndl > 0.0) != (n32.dot(inc32.l) > 0.0) {
            return None;
        }
        if ndl <= 0.0 {
            continue;
        }
        let kv = k * vis[i] as f64;
        let cos = if blinn {
            n.dot((l + v).normalize())
        } else {
            (2.0 * ndl * n - l).dot(v)
        };
        let s = cos.max(0.0).powf(m.shininess as f64);
        // k_s, or W(θ) = ks + (1 − ks)(1 − n·l)^5 with specular_weight = "schlick".
        let ks = match m.specular_weight {
            SpecularWeight::Constant => w(m.specular),
            SpecularWeight::Schlick => {
                w(m.specular) + (DVec3::ONE - w(m.specular)) * (1.0 - ndl).powi(5)
            }
        };
        c += (w(m.diffuse) * w(light.diffuse) * ndl + ks * w(light.specular) * s) * kv;
    }
    Some(c)
}

/// Largest relative error of phongrt's f32 equation against f64 on the same hits, over the pixel
/// centres of a scene, where the f64 value is above 1e-3; (pixels compared, pixels skipped, worst,
/// where).
fn precision(scene: &Scene) -> (usize, usize, f64, String) {
    let (mut compared, mut skipped, mut worst, mut at) = (0, 0, 0.0f64, String::new());
    for y in 0..scene.image().height {
        for x in 0..scene.image().width {
            let Some((_, _, sp, v)) = primary(scene, x as f32 + 0.5, y as f32 + 0.5) else {
                continue;
            };
            let m = &scene.materials()[sp.material as usize];
            let mut vis = vec![1.0f32; scene.lights().len()];
            let terms = shade(
                scene.lighting(),
                scene.lights(),
                m,
                sp.p,
                sp.n_shade,
                v,
                |i, inc| {
                    let lv = if !scene.lights()[i].shadows
                        || shadow_occluder(
                            &scene,
                            shadow_query(
                                scene.terminator_fix(),
                                &sp,
                                scene.lights()[i].position64(),
                                inc,
                            ),
                        )
                        .is_none()
                    {
                        1.0
                    } else {
                        0.0
                    };
                    vis[i] = lv;
                    lv
                },
            );
            let got = terms.total().as_dvec3();
            assert!(got.is_finite());
            let Some(want) = equation_f64(
                scene,
                m,
                sp.p.as_dvec3(),
                sp.n_shade.as_dvec3(),
                v.as_dvec3(),
                &vis,
                sp.p,
                sp.n_shade,
            ) else {
                skipped += 1;
                continue;
            };
            compared += 1;
            for c in 0..3 {
                if want[c].abs() > 1e-3 {
                    let e = (got[c] - want[c]).abs() / want[c].abs();
                    if e > worst {
                        worst = e;
                        at = format!(
                            "pixel ({x},{y}) channel {c}: f32 {} vs f64 {} (terms {terms:?})",
                            got[c], want[c]
                        );
                    }
                }
            }
        }
    }
    (compared, skipped, worst, at)
}

fn small(path: &Path) -> Scene {
    let mut file = SceneFile::load(path).unwrap();
    file.desc.image.width = 64;
    file.desc.image.height = 48;
    file.desc.image.samples = 1;
    Scene::compile(&file).unwrap()
}

/// Hard cases for the precision check: extreme shininess with both models, a sharp spot, a light
/// almost touching a surface with 1/d² attenuation, a light on a wall.
fn hard_precision_scenes() -> Vec<(&'static str, String)> {
    let base = |lighting: &str, light: &str, material: &str| {
        format!(
            "[image]\nwidth = 64\nheight = 48\n[camera]\neye = [0.3, 1.5, 4]\nlook_at = [0, 0.5, 0]\nfov_y = 45\n\
             [lighting]\n{lighting}\n[[light]]\n{light}\n[[material]]\nname = \"m\"\n{material}\n\
             [[object]]\nkind = \"plane\"\npoint = [0, 0, 0]\nnormal = [0, 1, 0]\nmaterial = \"m\"\n\
             [[object]]\nkind = \"sphere\"\ncenter = [0, 0.8, 0]\nradius = 0.8\nmaterial = \"m\"\n"
        )
    };
    let shiny = "diffuse = [0.2, 0.3, 0.4]\nspecular = [1, 1, 1]\nshininess = 10000";
    vec![
        (
            "shininess 10000 blinn",
            base("", "kind = \"point\"\nposition = [1, 3, 3]", shiny),
        ),
        (
            "shininess 10000 phong",
            base(
                "specular_model = \"phong\"",
                "kind = \"point\"\nposition = [1, 3, 3]",
                shiny,
            ),
        ),
        (
            "shininess 0",
            base(
                "",
                "kind = \"point\"\nposition = [1, 3, 3]",
                "specular = [0.5, 0.5, 0.5]\nshininess = 0",
            ),
        ),
        (
            "spot exponent 128",
            base(
                "",
                "kind = \"spot\"\nposition = [0, 3, 1]\ndirection = [0, -1, -0.3]\nspot_cutoff = 30\nspot_exponent = 128",
                "specular = [0.5, 0.5, 0.5]\nshininess = 40",
            ),
        ),
        (
            "light 1e-2 above the plane, 1/d²",
            base(
                "",
                "kind = \"point\"\nposition = [0.9, 0.01, 0.9]\nattenuation = [0, 0, 1]\nambient = [0.1, 0.1, 0.1]",
                "specular = [0.5, 0.5, 0.5]\nshininess = 40",
            ),
        ),
        (
            "infinite viewer, directional",
            base(
                "local_viewer = false",
                "kind = \"directional\"\ndirection = [-1, -1, -0.5]",
                "specular = [0.8, 0.8, 0.8]\nshininess = 128",
            ),
        ),
    ]
}

/// Precision of the equation: the f32 image against f64 evaluation of the same hits (same points,
/// normals, viewer directions and shadow verdicts), over the bundled scenes at 64×48 and the hard cases.
#[test]
fn precision_of_the_equation_f32_vs_f64() {
    let mut rows = Vec::new();
    let scenes_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut names: Vec<_> = std::fs::read_dir(&scenes_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    names.sort();
    for p in &names {
        let scene = small(p);
        assert_all_finite(&render_with(&scene, 2));
        rows.push((
            p.file_name().unwrap().to_string_lossy().into_owned(),
            precision(&scene),
        ));
    }
    for (name, toml) in hard_precision_scenes() {
        let scene = compile(&toml);
        assert_all_finite(&render_with(&scene, 2));
        rows.push((name.to_string(), precision(&scene)));
    }
    let mut overall = 0.0f64;
    for (name, (compared, skipped, worst, at)) in &rows {
        eprintln!(
            "precision {name}: {compared} hits, {skipped} skipped (f32/f64 decide a cone or n·l differently), largest rel. error {worst:.2e}  [{at}]"
        );
        overall = overall.max(*worst);
    }
    eprintln!("precision: largest relative error over all scenes {overall:.2e} (target 1e-5)");
    // Blinn's and Phong's cosine and its power are evaluated in f64 (shading.rs): in f32, cos^α
    // amplified the cosine's rounding (≈ 6e-8) α-fold, 7.4e-5 at α = 10000.
    for (name, (_, _, worst, _)) in &rows {
        let tol = 1e-5;
        assert!(*worst <= tol, "{name}: {worst:e}");
    }
}
