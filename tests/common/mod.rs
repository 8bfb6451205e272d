//! Shared test helpers: an independent f64 reference of the scene format's camera, analytic shapes and
//! OpenGL lighting equation, written from the README's definitions (not from phongrt's code), and small
//! utilities to render TOML text with the library.

#![allow(dead_code)]

use glam::{DVec3, Vec3A};
use phongrt::description::SceneFile;
use phongrt::film::Film;
use phongrt::lights::Lighting;
use phongrt::lights::{Incident, Light};
use phongrt::material::Material;
use phongrt::render::{RenderOptions, render};
use phongrt::scene::Scene;
use phongrt::shading::{Terms, base_terms, eval_light};
use std::fmt::Write;
use std::path::Path;

/// Parses and compiles scene text (paths resolve against `dir`).
pub fn compile_in(dir: &Path, toml: &str) -> Scene {
    let file = SceneFile::parse(&dir.join("test.toml"), toml.to_string())
        .unwrap_or_else(|e| panic!("{e}\n{toml}"));
    Scene::compile(&file).unwrap_or_else(|e| panic!("{e}\n{toml}"))
}

pub fn compile(toml: &str) -> Scene {
    compile_in(Path::new("."), toml)
}

/// Renders with a given thread count.
pub fn render_with(scene: &Scene, threads: usize) -> Film {
    render(
        scene,
        &RenderOptions {
            threads: Some(threads),
            progress: false,
            ..Default::default()
        },
    )
    .unwrap()
    .0
}

/// phongrt's per-light evaluation summed into the equation at `p` with unit shading normal `n` and
/// unit viewer direction `v`, for tests that probe the equation at a point of their choosing (it
/// composes `shading::eval_light` and `shading::base_terms`, so it checks those, not the renderer).
///
/// `visibility(i, incident)` is asked for light `i` only where its diffuse or specular term can be
/// non-zero (spot·att > 0 and n·l > 0), so shadow rays are cast only where they matter; it returns
/// `V_i` ∈ [0, 1].
pub fn shade(
    lighting: &Lighting,
    lights: &[Light],
    m: &Material,
    p: Vec3A,
    n: Vec3A,
    v: Vec3A,
    mut visibility: impl FnMut(usize, &Incident) -> f32,
) -> Terms {
    let mut terms = base_terms(lighting, m);
    for (i, light) in lights.iter().enumerate() {
        let e = eval_light(lighting, light, m, p, n, v);
        terms.ambient += e.terms.ambient;
        if e.n_dot_l <= 0.0 || (e.terms.diffuse == Vec3A::ZERO && e.terms.specular == Vec3A::ZERO) {
            continue;
        }
        let vis = visibility(i, &e.incident);
        terms.diffuse += e.terms.diffuse * vis;
        terms.specular += e.terms.specular * vis;
    }
    terms
}

/// A fresh, empty folder under the system temp dir, removed when the test passes (kept for
/// inspection when it fails).
pub struct TestDir {
    pub path: std::path::PathBuf,
}

impl TestDir {
    pub fn new(name: &str) -> TestDir {
        use std::sync::atomic::{AtomicU32, Ordering};
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let safe = name.replace(|c: char| !c.is_ascii_alphanumeric() && c != '-', "_");
        let path =
            std::env::temp_dir().join(format!("phongrt-test-{}-{n}-{safe}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path)
            .unwrap_or_else(|e| panic!("cannot create {}: {e}", path.display()));
        TestDir { path }
    }

    pub fn join(&self, rel: &str) -> std::path::PathBuf {
        self.path.join(rel)
    }

    /// Writes a file (creating its folders) and returns its path.
    pub fn write(&self, rel: &str, contents: impl AsRef<[u8]>) -> std::path::PathBuf {
        let p = self.join(rel);
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent).unwrap();
        }
        std::fs::write(&p, contents)
            .unwrap_or_else(|e| panic!("cannot write {}: {e}", p.display()));
        p
    }

    pub fn mkdir(&self, rel: &str) -> std::path::PathBuf {
        let p = self.join(rel);
        std::fs::create_dir_all(&p).unwrap();
        p
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}

/// A fresh empty folder under the system temp dir.
pub fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("phongrt-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn assert_all_finite(film: &Film) {
    for (i, p) in film.rgba.iter().enumerate() {
        assert!(
            p.iter().all(|c| c.is_finite()),
            "pixel {i} is not finite: {p:?}"
        );
    }
}

#[derive(Clone, Copy, Debug)]
pub struct RMat {
    pub emission: DVec3,
    pub ambient: DVec3,
    pub diffuse: DVec3,
    pub specular: DVec3,
    pub shininess: f64,
    /// `specular_weight = "schlick"`: ks(θ) = ks + (1 − ks)(1 − cos θ)^5 with cos θ = n·l.
    pub schlick: bool,
}

impl RMat {
    /// The specular reflectance at incidence cosine `cos_theta` > 0.
    pub fn ks(&self, cos_theta: f64) -> DVec3 {
        if self.schlick {
            self.specular + (DVec3::ONE - self.specular) * (1.0 - cos_theta).powi(5)
        } else {
            self.specular
        }
    }
}

impl Default for RMat {
    fn default() -> Self {
        RMat {
            emission: DVec3::ZERO,
            ambient: DVec3::splat(0.2),
            diffuse: DVec3::splat(0.8),
            specular: DVec3::ZERO,
            shininess: 0.0,
            schlick: false,
        }
    }
}

#[derive(Clone, Copy, Debug)]
pub enum RKind {
    Directional {
        direction: DVec3,
    },
    Point {
        position: DVec3,
    },
    Spot {
        position: DVec3,
        direction: DVec3,
        cutoff_deg: f64,
        exponent: f64,
    },
    Headlight,
}

#[derive(Clone, Copy, Debug)]
pub struct RLight {
    pub kind: RKind,
    pub ambient: DVec3,
    pub diffuse: DVec3,
    pub specular: DVec3,
    pub attenuation: [f64; 3],
    pub shadows: bool,
}

impl RLight {
    pub fn new(kind: RKind) -> RLight {
        RLight {
            kind,
            ambient: DVec3::ZERO,
            diffuse: DVec3::ONE,
            specular: DVec3::ONE,
            attenuation: [1.0, 0.0, 0.0],
            shadows: true,
        }
    }
}

#[derive(Clone, Copy, Debug)]
pub enum RShape {
    Sphere { center: DVec3, radius: f64 },
    Plane { point: DVec3, normal: DVec3 },
}

/// A scene both as TOML for phongrt and as data for the f64 reference.
#[derive(Clone, Debug)]
pub struct RScene {
    pub width: u32,
    pub height: u32,
    pub eye: DVec3,
    pub look_at: DVec3,
    pub up: DVec3,
    /// Perspective fov_y in degrees, or None for orthographic with `ortho_height`.
    pub fov_y: Option<f64>,
    pub ortho_height: f64,
    pub global_ambient: DVec3,
    pub blinn: bool,
    pub local_viewer: bool,
    pub two_sided: bool,
    pub background: DVec3,
    pub lights: Vec<RLight>,
    pub objects: Vec<(RShape, RMat)>,
    /// Relative margin within which the reference calls a pixel ambiguous (see [`RPixel`]).
    pub margin: f64,
    /// The margin on |n·l| for the terminator, where not `margin` (a light grazing a surface on
    /// purpose has n·l far below 1e-4 everywhere).
    pub terminator_margin: Option<f64>,
}

fn v(d: DVec3) -> String {
    format!("[{:?}, {:?}, {:?}]", d.x, d.y, d.z)
}

/// Where the reference cannot decide a pixel robustly (a silhouette, a shadow edge, a terminator or a
/// cone edge within a small margin), it returns `Ambiguous`, and the test skips that pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RPixel {
    Miss,
    Hit(DVec3),
    Ambiguous,
}

/// The default for [`RScene::margin`].
pub const MARGIN: f64 = 1e-4;

impl RScene {
    pub fn to_toml(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "[image]\nwidth = {}\nheight = {}\nbackground = {}\n",
            self.width,
            self.height,
            v(self.background)
        );
        let _ = writeln!(
            s,
            "[camera]\neye = {}\nlook_at = {}\nup = {}",
            v(self.eye),
            v(self.look_at),
            v(self.up)
        );
        match self.fov_y {
            Some(f) => {
                let _ = writeln!(s, "fov_y = {f:?}\n");
            }
            None => {
                let _ = writeln!(
                    s,
                    "projection = \"orthographic\"\nheight = {:?}\n",
                    self.ortho_height
                );
            }
        }
        let _ = writeln!(
            s,
            "[lighting]\nglobal_ambient = {}\nspecular_model = \"{}\"\nlocal_viewer = {}\ntwo_sided = {}\n",
            v(self.global_ambient),
            if self.blinn { "blinn" } else { "phong" },
            self.local_viewer,
            self.two_sided
        );
        for l in &self.lights {
            s.push_str("[[light]]\n");
            match l.kind {
                RKind::Directional { direction } => {
                    let _ = writeln!(s, "kind = \"directional\"\ndirection = {}", v(direction));
                }
                RKind::Point { position } => {
                    let _ = writeln!(s, "kind = \"point\"\nposition = {}", v(position));
                }
                RKind::Spot {
                    position,
                    direction,
                    cutoff_deg,
                    exponent,
                } => {
                    let _ = writeln!(
                        s,
                        "kind = \"spot\"\nposition = {}\ndirection = {}\nspot_cutoff = {cutoff_deg:?}\nspot_exponent = {exponent:?}",
                        v(position),
                        v(direction)
                    );
                }
                RKind::Headlight => s.push_str("kind = \"headlight\"\n"),
            }
            let _ = writeln!(
                s,
                "ambient = {}\ndiffuse = {}\nspecular = {}\nshadows = {}",
                v(l.ambient),
                v(l.diffuse),
                v(l.specular),
                l.shadows
            );
            if !matches!(l.kind, RKind::Directional { .. }) {
                let a = l.attenuation;
                let _ = writeln!(s, "attenuation = [{:?}, {:?}, {:?}]", a[0], a[1], a[2]);
            }
            s.push('\n');
        }
        for (i, (shape, m)) in self.objects.iter().enumerate() {
            let _ = writeln!(
                s,
                "[[material]]\nname = \"m{i}\"\nemission = {}\nambient = {}\ndiffuse = {}\nspecular = {}\nshininess = {:?}\nspecular_weight = \"{}\"\n",
                v(m.emission),
                v(m.ambient),
                v(m.diffuse),
                v(m.specular),
                m.shininess,
                if m.schlick { "schlick" } else { "constant" }
            );
            match shape {
                RShape::Sphere { center, radius } => {
                    let _ = writeln!(
                        s,
                        "[[object]]\nkind = \"sphere\"\ncenter = {}\nradius = {radius:?}\nmaterial = \"m{i}\"\n",
                        v(*center)
                    );
                }
                RShape::Plane { point, normal } => {
                    let _ = writeln!(
                        s,
                        "[[object]]\nkind = \"plane\"\npoint = {}\nnormal = {}\nmaterial = \"m{i}\"\n",
                        v(*point),
                        v(*normal)
                    );
                }
            }
        }
        s
    }

    fn frame(&self) -> (DVec3, DVec3, DVec3) {
        let f = (self.look_at - self.eye).normalize();
        let r = f.cross(self.up).normalize();
        (f, r, r.cross(f))
    }

    /// The primary ray through film position (fx, fy) pixels from the top-left corner.
    pub fn ray(&self, fx: f64, fy: f64) -> (DVec3, DVec3) {
        let (f, r, u) = self.frame();
        let aspect = self.width as f64 / self.height as f64;
        let nx = 2.0 * fx / self.width as f64 - 1.0;
        let ny = 1.0 - 2.0 * fy / self.height as f64;
        match self.fov_y {
            Some(fov) => {
                let t = (fov.to_radians() / 2.0).tan();
                (
                    self.eye,
                    (f + r * (nx * t * aspect) + u * (ny * t)).normalize(),
                )
            }
            None => {
                let hh = self.ortho_height / 2.0;
                (self.eye + r * (nx * hh * aspect) + u * (ny * hh), f)
            }
        }
    }

    /// Nearest hit in (t_min, t_max): (t, object index, ambiguous?).
    /// Object `skip` is left out (a shadow ray's own surface: spheres and planes cannot shadow
    /// themselves where n·l > 0, and leaving them out needs no distance threshold that would depend
    /// on where the scene sits).
    fn nearest(
        &self,
        o: DVec3,
        d: DVec3,
        t_min: f64,
        t_max: f64,
        skip: Option<usize>,
    ) -> (Option<(f64, usize)>, bool) {
        let margin = self.margin;
        let mut best: Option<(f64, usize)> = None;
        let mut ambiguous = false;
        let mut ts: Vec<f64> = Vec::new();
        for (i, (shape, _)) in self.objects.iter().enumerate() {
            if skip == Some(i) {
                continue;
            }
            match *shape {
                RShape::Sphere { center, radius } => {
                    let f = o - center;
                    let b = f.dot(d);
                    let closest = (f - b * d).length();
                    if (closest - radius).abs() < margin * radius {
                        ambiguous = true; // grazing the silhouette
                    }
                    let disc = radius * radius - closest * closest;
                    if disc < 0.0 {
                        continue;
                    }
                    for t in [-b - disc.sqrt(), -b + disc.sqrt()] {
                        if (t - t_min).abs() < margin * t.abs()
                            || (t - t_max).abs() < margin * t.abs()
                        {
                            ambiguous = true;
                        }
                        if t > t_min && t < t_max {
                            ts.push(t);
                            if best.is_none_or(|(bt, _)| t < bt) {
                                best = Some((t, i));
                            }
                            break;
                        }
                    }
                }
                RShape::Plane { point, normal } => {
                    let n = normal.normalize();
                    let den = n.dot(d);
                    if den.abs() < 1e-12 {
                        continue;
                    }
                    let t = n.dot(point - o) / den;
                    if (t - t_max).abs() < margin * t.abs() {
                        ambiguous = true;
                    }
                    if t > t_min && t < t_max {
                        ts.push(t);
                        if best.is_none_or(|(bt, _)| t < bt) {
                            best = Some((t, i));
                        }
                    }
                }
            }
        }
        // Two surfaces at almost the same depth.
        if let Some((bt, _)) = best
            && ts
                .iter()
                .filter(|&&t| (t - bt).abs() < margin * bt.abs())
                .count()
                > 1
        {
            ambiguous = true;
        }
        (best, ambiguous)
    }

    /// The distance from the camera (the eye, or the film plane of an orthographic camera) to the
    /// nearest surface through film position (fx, fy), if any (what fog is a function of).
    pub fn hit_distance(&self, fx: f64, fy: f64) -> Option<f64> {
        let (o, d) = self.ray(fx, fy);
        self.nearest(o, d, 0.0, f64::INFINITY, None)
            .0
            .map(|(t, _)| t)
    }

    /// The reference value of the pixel whose single sample goes through film position (fx, fy).
    pub fn shade(&self, fx: f64, fy: f64) -> RPixel {
        let (o, d) = self.ray(fx, fy);
        let (hit, amb) = self.nearest(o, d, 0.0, f64::INFINITY, None);
        if amb {
            return RPixel::Ambiguous;
        }
        let Some((t, i)) = hit else {
            return RPixel::Miss;
        };
        let p = o + d * t;
        let (shape, m) = &self.objects[i];
        let mut n = match *shape {
            RShape::Sphere { center, .. } => (p - center).normalize(),
            RShape::Plane { normal, .. } => normal.normalize(),
        };
        if self.two_sided && n.dot(d) > 0.0 {
            n = -n;
        }
        let view = if self.local_viewer {
            -d
        } else {
            -self.frame().0
        };
        // I = ke + ka·Lag + Σ spot·att·[ka·La + V·(kd·Ld·max(n·l,0) + ks·Ls·S)]
        let mut c = m.emission + m.ambient * self.global_ambient;
        for light in &self.lights {
            let (l, dist, position) = match light.kind {
                RKind::Directional { direction } => (-direction.normalize(), f64::INFINITY, None),
                RKind::Point { position } | RKind::Spot { position, .. } => (
                    (position - p).normalize(),
                    (position - p).length(),
                    Some(position),
                ),
                RKind::Headlight => (
                    (self.eye - p).normalize(),
                    (self.eye - p).length(),
                    Some(self.eye),
                ),
            };
            let att = if position.is_some() {
                let [a, b, q] = light.attenuation;
                1.0 / (a + b * dist + q * dist * dist)
            } else {
                1.0
            };
            let spot = match light.kind {
                RKind::Spot {
                    direction,
                    cutoff_deg,
                    exponent,
                    ..
                } => {
                    let cos = (-l).dot(direction.normalize());
                    let cos_cut = cutoff_deg.to_radians().cos();
                    // Within `margin` of the cutoff angle, relative (a 0.1° cone is 1.5e-6 wide
                    // in its cosine).
                    let angle = cos.clamp(-1.0, 1.0).acos();
                    if (angle - cutoff_deg.to_radians()).abs()
                        < self.margin * cutoff_deg.to_radians()
                    {
                        return RPixel::Ambiguous;
                    }
                    if cos >= cos_cut {
                        cos.max(0.0).powf(exponent)
                    } else {
                        0.0
                    }
                }
                _ => 1.0,
            };
            c += m.ambient * light.ambient * (spot * att);
            let ndl = n.dot(l);
            if ndl.abs() < self.terminator_margin.unwrap_or(self.margin) {
                return RPixel::Ambiguous; // the terminator
            }
            if ndl <= 0.0 || spot == 0.0 {
                continue;
            }
            if light.shadows {
                let (blocker, amb) = self.nearest(p, l, 0.0, dist, Some(i));
                if amb {
                    return RPixel::Ambiguous;
                }
                if blocker.is_some() {
                    continue;
                }
            }
            let s = if self.blinn {
                n.dot((l + view).normalize()).max(0.0).powf(m.shininess)
            } else {
                (2.0 * ndl * n - l).dot(view).max(0.0).powf(m.shininess)
            };
            c += (m.diffuse * light.diffuse * ndl + m.ks(ndl) * light.specular * s) * (spot * att);
        }
        RPixel::Hit(c)
    }
}

/// Compares every unambiguous pixel of a one-sample render with the reference; returns
/// (pixels compared, pixels total, largest relative error).
pub fn compare_with_reference(scene: &RScene, film: &Film, rel_tol: f64) -> (usize, usize, f64) {
    let mut compared = 0;
    let mut worst = 0.0f64;
    for y in 0..scene.height {
        for x in 0..scene.width {
            let got = film.pixel(x, y);
            match scene.shade(x as f64 + 0.5, y as f64 + 0.5) {
                RPixel::Ambiguous => continue,
                RPixel::Miss => {
                    assert_eq!(got[3], 0.0, "pixel ({x},{y}) should be background");
                    for (g, b) in got.iter().zip(scene.background.to_array()) {
                        assert_eq!(*g as f64, b as f32 as f64, "background at ({x},{y})");
                    }
                }
                RPixel::Hit(want) => {
                    assert_eq!(got[3], 1.0, "pixel ({x},{y}) should be covered");
                    for c in 0..3 {
                        // Relative error, with a floor: hit points near silhouettes carry f32 ray error of ~1e-6.
                        let err = (got[c] as f64 - want[c]).abs() / want[c].abs().max(0.05);
                        worst = worst.max(err);
                        assert!(
                            err <= rel_tol,
                            "pixel ({x},{y}) channel {c}: phongrt {} vs f64 reference {} (rel err {err:.2e})",
                            got[c],
                            want[c]
                        );
                    }
                }
            }
            compared += 1;
        }
    }
    (compared, (scene.width * scene.height) as usize, worst)
}

/// Reports a skipped test where a person sees it: straight to the process's stderr, which the test
/// harness does not capture (an `eprintln!` would vanish behind the harness's `ok`).
#[allow(dead_code)]
pub fn skip(test: &str, reason: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "SKIPPED {test}: {reason}");
}

/// Waits until process `pid` catches `signal` (its bit in SigCgt of /proc/PID/status), or has exited.
pub fn wait_until_catching(pid: u32, signal: i32) {
    let t0 = std::time::Instant::now();
    while t0.elapsed() < std::time::Duration::from_secs(20) {
        let Ok(status) = std::fs::read_to_string(format!("/proc/{pid}/status")) else {
            return;
        };
        let caught = status
            .lines()
            .find_map(|l| l.strip_prefix("SigCgt:"))
            .and_then(|h| u64::from_str_radix(h.trim(), 16).ok())
            .unwrap_or(0);
        if caught & (1 << (signal - 1)) != 0 || status.contains("State:\tZ") {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
}

/// A small deterministic generator (SplitMix64), so that every run tests the same values; each test
/// file adds the draws it needs in its own `impl Rng`.
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// The closest hit along `ray` in `(0, t_max)`: [`Scene::intersect`] on a one-ray set.
pub fn closest(
    scene: &Scene,
    ray: &phongrt::geometry::Ray,
    t_max: f32,
) -> Option<phongrt::geometry::Hit> {
    let mut hits = phongrt::scene::Hits::default();
    let one = phongrt::scene::Rays::one(ray, t_max, None);
    scene.intersect(&one, &mut hits, &mut Default::default());
    hits.get(0)
}

/// The object blocking `ray` in `(0, t_max)` (ignoring where it leaves object `exits_of`):
/// [`Scene::occluded`] on a one-ray set.
pub fn occluder(
    scene: &Scene,
    ray: &phongrt::geometry::Ray,
    t_max: f32,
    exits_of: Option<u32>,
) -> Option<u32> {
    let mut out = [None];
    let one = phongrt::scene::Rays::one(ray, t_max, exits_of);
    scene.occluded(&one, &[0], &mut out, &mut Default::default());
    out[0]
}

/// [`occluder`] of a shadow query (`None`: no ray, not blocked).
pub fn shadow_occluder(
    scene: &Scene,
    query: Option<phongrt::geometry::ShadowQuery>,
) -> Option<u32> {
    query.and_then(|q| occluder(scene, &q.ray, q.t_max, q.exits_of))
}
