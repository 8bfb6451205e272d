//! Every notation of the lecture (docs/notation.md), one test each: a scene written in that notation's
//! symbols (each symbol's value placed in the scene key docs/notation.md maps it to) renders what a
//! float64 evaluation of the textbook formula, written in the same symbols, gives at every pixel.
//!
//! The geometry is evaluated here in f64 too: an orthographic camera looks down −z at a unit sphere,
//! so each pixel's point P, normal N and viewer V = (0, 0, 1) are closed forms. One convex object and
//! lights outside it: no cast shadows, only the self shadow every formula has through its clamped
//! cosine.

mod common;

use common::*;
use glam::DVec3;

const SIZE: u32 = 48;
/// World height of the orthographic view.
const VIEW: f64 = 2.6;

/// The shaded point of one pixel.
struct Point {
    p: DVec3,
    n: DVec3,
    v: DVec3,
}

/// The sphere point seen through pixel (x, y)'s centre, or `None` (a miss, or within 1e-4 of the
/// silhouette, where f32 and f64 may disagree about the hit).
fn point(x: u32, y: u32) -> Option<Point> {
    let nx = 2.0 * (x as f64 + 0.5) / SIZE as f64 - 1.0;
    let ny = 1.0 - 2.0 * (y as f64 + 0.5) / SIZE as f64;
    let (px, py) = (nx * VIEW / 2.0, ny * VIEW / 2.0);
    let r2 = px * px + py * py;
    if r2 > 1.0 - 1e-4 {
        return None;
    }
    let p = DVec3::new(px, py, (1.0 - r2).sqrt());
    Some(Point {
        p,
        n: p,
        v: DVec3::Z,
    })
}

/// The scene around the sphere: `[lighting]`, lights and the material's keys as given.
fn scene(lighting: &str, lights: &str, material: &str) -> String {
    format!(
        "[image]\nwidth = {SIZE}\nheight = {SIZE}\n\
         [camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nprojection = \"orthographic\"\nheight = {VIEW}\n\
         [lighting]\n{lighting}\n{lights}\n\
         [[material]]\nname = \"m\"\n{material}\n\
         [[object]]\nkind = \"sphere\"\ncenter = [0, 0, 0]\nradius = 1\nmaterial = \"m\"\n"
    )
}

fn v(d: DVec3) -> String {
    format!("[{:?}, {:?}, {:?}]", d.x, d.y, d.z)
}

/// Renders `toml` and compares every pixel on the sphere with `formula`, skipping pixels where some
/// light's n·l (for the lights in `to_lights`) is within 1e-4 of 0: there f32 and f64 may put the
/// terminator on different sides. Returns the largest relative error (floor 0.05, as tests/common).
fn check(
    name: &str,
    toml: &str,
    to_lights: &[DVec3],
    formula: impl Fn(&Point) -> DVec3,
    tol: f64,
) -> f64 {
    let film = render_with(&compile(toml), 2);
    let (mut compared, mut worst) = (0, 0.0f64);
    for y in 0..SIZE {
        for x in 0..SIZE {
            let Some(pt) = point(x, y) else { continue };
            if to_lights
                .iter()
                .any(|q| pt.n.dot((*q - pt.p).normalize()).abs() < 1e-4)
            {
                continue;
            }
            let want = formula(&pt);
            let got = film.rgb(x, y).as_dvec3();
            for c in 0..3 {
                let err = (got[c] - want[c]).abs() / want[c].abs().max(0.05);
                worst = worst.max(err);
                assert!(
                    err <= tol,
                    "{name}: pixel ({x},{y}) channel {c}: phongrt {} vs the textbook formula {} (rel err {err:.2e})",
                    got[c],
                    want[c]
                );
            }
            compared += 1;
        }
    }
    eprintln!("{name}: {compared} pixels, largest relative error {worst:.2e}");
    assert!(compared > 1000, "{name}: only {compared} pixels compared");
    worst
}

/// The lecture's r: l mirrored about n.
fn reflect(l: DVec3, n: DVec3) -> DVec3 {
    2.0 * n.dot(l) * n - l
}

/// `max(c, 0)^e`, the clamped cosine power every notation means.
fn pow0(c: f64, e: f64) -> f64 {
    c.max(0.0).powf(e)
}

/// Simple 1: I = I_a + I_d + I_s = L_a k_a + L k_d cos θ + L k_s cos^α φ, one distant light L.
#[test]
fn simple_1() {
    let (l_a, k_a) = (DVec3::new(0.2, 0.25, 0.3), DVec3::new(0.5, 0.3, 0.2));
    let (l, k_d, k_s, alpha) = (
        DVec3::new(0.9, 0.8, 0.7),
        DVec3::new(0.6, 0.4, 0.2),
        DVec3::splat(0.5),
        12.0,
    );
    let to_light = DVec3::new(1.0, 1.5, 2.0).normalize();
    let toml = scene(
        &format!("global_ambient = {}\nspecular_model = \"phong\"", v(l_a)),
        &format!(
            "[[light]]\nkind = \"directional\"\ndirection = {}\ndiffuse = {}\nspecular = {}\n",
            v(-to_light),
            v(l),
            v(l)
        ),
        &format!(
            "ambient = {}\ndiffuse = {}\nspecular = {}\nshininess = {alpha:?}",
            v(k_a),
            v(k_d),
            v(k_s)
        ),
    );
    let far = to_light * 1e9;
    check(
        "simple 1",
        &toml,
        &[far],
        |pt| {
            let cos_theta = pt.n.dot(to_light);
            let cos_phi = reflect(to_light, pt.n).dot(pt.v);
            let (i_d, i_s) = if cos_theta > 0.0 {
                (l * k_d * cos_theta, l * k_s * pow0(cos_phi, alpha))
            } else {
                (DVec3::ZERO, DVec3::ZERO)
            };
            l_a * k_a + i_d + i_s
        },
        1e-5,
    );
}

/// Simple 2: the same with vectors, L_a k_a + L k_d (l·n) + L k_s (r·v)^α, a point light.
#[test]
fn simple_2() {
    let (l_a, k_a) = (DVec3::splat(0.1), DVec3::new(0.3, 0.6, 0.3));
    let (l, k_d, k_s, alpha) = (
        DVec3::ONE,
        DVec3::new(0.3, 0.6, 0.3),
        DVec3::splat(0.8),
        30.0,
    );
    let position = DVec3::new(-2.0, 2.5, 3.0);
    let toml = scene(
        &format!("global_ambient = {}\nspecular_model = \"phong\"", v(l_a)),
        &format!(
            "[[light]]\nkind = \"point\"\nposition = {}\ndiffuse = {}\nspecular = {}\n",
            v(position),
            v(l),
            v(l)
        ),
        &format!(
            "ambient = {}\ndiffuse = {}\nspecular = {}\nshininess = {alpha:?}",
            v(k_a),
            v(k_d),
            v(k_s)
        ),
    );
    check(
        "simple 2",
        &toml,
        &[position],
        |pt| {
            let lv = (position - pt.p).normalize();
            let ln = lv.dot(pt.n);
            if ln <= 0.0 {
                return l_a * k_a;
            }
            l_a * k_a + l * k_d * ln + l * k_s * pow0(reflect(lv, pt.n).dot(pt.v), alpha)
        },
        1e-5,
    );
}

/// Attenuation: L_a k_a + 1/(A + Bd + Cd²)·(L_d k_d cos θ + L_s k_s cos^a φ); L_a is not attenuated,
/// so it is the global ambient.
#[test]
fn attenuation_form() {
    let (l_a, k_a) = (DVec3::splat(0.15), DVec3::new(0.7, 0.5, 0.2));
    let (l_d, l_s) = (DVec3::new(3.0, 2.8, 2.5), DVec3::splat(2.0));
    let (k_d, k_s, a_exp) = (DVec3::new(0.7, 0.5, 0.2), DVec3::splat(0.4), 20.0);
    let (a, b, c) = (0.5, 0.3, 0.1);
    let position = DVec3::new(1.5, 1.0, 2.5);
    let toml = scene(
        &format!("global_ambient = {}\nspecular_model = \"phong\"", v(l_a)),
        &format!(
            "[[light]]\nkind = \"point\"\nposition = {}\ndiffuse = {}\nspecular = {}\nattenuation = [{a:?}, {b:?}, {c:?}]\n",
            v(position),
            v(l_d),
            v(l_s)
        ),
        &format!(
            "ambient = {}\ndiffuse = {}\nspecular = {}\nshininess = {a_exp:?}",
            v(k_a),
            v(k_d),
            v(k_s)
        ),
    );
    check(
        "attenuation",
        &toml,
        &[position],
        |pt| {
            let d = (position - pt.p).length();
            let l = (position - pt.p) / d;
            let cos_theta = pt.n.dot(l);
            if cos_theta <= 0.0 {
                return l_a * k_a;
            }
            let cos_phi = reflect(l, pt.n).dot(pt.v);
            let f_att = 1.0 / (a + b * d + c * d * d);
            l_a * k_a + f_att * (l_d * k_d * cos_theta + l_s * k_s * pow0(cos_phi, a_exp))
        },
        1e-5,
    );
}

/// Angel / OpenGL: L_e + L_ag k_a + (s·l)^c/(a + bd + cd²)·[L_a k_a + L_d k_d (l·n) + L_s k_s (r·v)^α]
/// with a spot light; s·l is the cosine between the spot axis s and the light-to-point direction.
#[test]
fn angel_opengl() {
    let (l_e, l_ag, k_a) = (
        DVec3::new(0.05, 0.0, 0.02),
        DVec3::splat(0.1),
        DVec3::new(0.4, 0.4, 0.6),
    );
    let (l_a, l_d, l_s) = (
        DVec3::new(0.3, 0.2, 0.1),
        DVec3::splat(2.5),
        DVec3::splat(2.0),
    );
    let (k_d, k_s, alpha) = (DVec3::new(0.4, 0.4, 0.6), DVec3::splat(0.6), 25.0);
    // The lecture writes c for the spot exponent and for the quadratic coefficient.
    let (spot_c, a, b, quad_c) = (4.0, 1.0, 0.1, 0.05);
    let position = DVec3::new(2.0, 2.0, 3.0);
    let s = (DVec3::new(0.3, 0.2, 0.0) - position).normalize();
    let toml = scene(
        &format!("global_ambient = {}\nspecular_model = \"phong\"", v(l_ag)),
        &format!(
            "[[light]]\nkind = \"spot\"\nposition = {}\ndirection = {}\nspot_cutoff = 90\nspot_exponent = {spot_c:?}\n\
             ambient = {}\ndiffuse = {}\nspecular = {}\nattenuation = [{a:?}, {b:?}, {quad_c:?}]\n",
            v(position),
            v(s),
            v(l_a),
            v(l_d),
            v(l_s)
        ),
        &format!(
            "emission = {}\nambient = {}\ndiffuse = {}\nspecular = {}\nshininess = {alpha:?}",
            v(l_e),
            v(k_a),
            v(k_d),
            v(k_s)
        ),
    );
    check(
        "Angel/OpenGL",
        &toml,
        &[position],
        |pt| {
            let d = (position - pt.p).length();
            let l = (position - pt.p) / d;
            let s_dot_l = s.dot(-l);
            let k = pow0(s_dot_l, spot_c) / (a + b * d + quad_c * d * d);
            let ln = l.dot(pt.n);
            let lit = if ln > 0.0 {
                l_d * k_d * ln + l_s * k_s * pow0(reflect(l, pt.n).dot(pt.v), alpha)
            } else {
                DVec3::ZERO
            };
            l_e + l_ag * k_a + k * (l_a * k_a + lit)
        },
        1e-5,
    );
}

/// The textbook "E" form: E = L_A M_A + (S·L)^m·[L_A M_A + L_D M_D (N·L) + L_S M_S (R·V)^n]/(A + Bd + Cd²):
/// one L_A both as the global ambient and as the light's ambient.
#[test]
fn e_form() {
    let l_big_a = DVec3::new(0.2, 0.2, 0.25);
    let (m_a, m_d, m_s) = (
        DVec3::new(0.6, 0.3, 0.3),
        DVec3::new(0.6, 0.3, 0.3),
        DVec3::splat(0.7),
    );
    let (l_d, l_s, n_exp, m_exp) = (DVec3::splat(1.8), DVec3::splat(1.5), 16.0, 2.0);
    let (a, b, c) = (1.0, 0.0, 0.08);
    let position = DVec3::new(-1.5, 2.5, 2.5);
    let s = (DVec3::ZERO - position).normalize();
    let toml = scene(
        &format!(
            "global_ambient = {}\nspecular_model = \"phong\"",
            v(l_big_a)
        ),
        &format!(
            "[[light]]\nkind = \"spot\"\nposition = {}\ndirection = {}\nspot_cutoff = 90\nspot_exponent = {m_exp:?}\n\
             ambient = {}\ndiffuse = {}\nspecular = {}\nattenuation = [{a:?}, {b:?}, {c:?}]\n",
            v(position),
            v(s),
            v(l_big_a),
            v(l_d),
            v(l_s)
        ),
        &format!(
            "ambient = {}\ndiffuse = {}\nspecular = {}\nshininess = {n_exp:?}",
            v(m_a),
            v(m_d),
            v(m_s)
        ),
    );
    check(
        "E form",
        &toml,
        &[position],
        |pt| {
            let d = (position - pt.p).length();
            let big_l = (position - pt.p) / d;
            let big_n = pt.n;
            let big_r = reflect(big_l, big_n);
            let n_dot_l = big_n.dot(big_l);
            let lit = if n_dot_l > 0.0 {
                l_d * m_d * n_dot_l + l_s * m_s * pow0(big_r.dot(pt.v), n_exp)
            } else {
                DVec3::ZERO
            };
            l_big_a * m_a
                + pow0(s.dot(-big_l), m_exp) * (l_big_a * m_a + lit) / (a + b * d + c * d * d)
        },
        1e-5,
    );
}

/// Bouknight: I = I_a k_a + k_d (N·L), per wavelength (RGB channel), a light of unit intensity.
#[test]
fn bouknight() {
    let (i_a, k_a, k_d) = (
        DVec3::new(0.3, 0.2, 0.1),
        DVec3::new(0.5, 0.6, 0.7),
        DVec3::new(0.7, 0.6, 0.2),
    );
    let big_l = DVec3::new(-1.0, 0.5, 1.0).normalize();
    let toml = scene(
        &format!("global_ambient = {}", v(i_a)),
        &format!(
            "[[light]]\nkind = \"directional\"\ndirection = {}\n",
            v(-big_l)
        ),
        &format!("ambient = {}\ndiffuse = {}", v(k_a), v(k_d)),
    );
    check(
        "Bouknight",
        &toml,
        &[big_l * 1e9],
        |pt| i_a * k_a + k_d * pt.n.dot(big_l).max(0.0),
        1e-5,
    );
}

/// Watt & Watt: I = I_a k_a + I_i [k_d cos θ + W(θ) (R·V)^n] with W(θ) = k_s and with Schlick's W(θ);
/// and I = I_a k_a + I_i [k_d (N·L) + k_s (N·H)^n] with H normalised (phongrt's Blinn), which
/// W&W's literal H = (L + V)/2 is not: that one differs, by the factor |H|^n.
#[test]
fn watt_and_watt() {
    let (i_a, k_a) = (DVec3::splat(0.1), DVec3::new(0.2, 0.3, 0.6));
    let (i_i, k_d, k_s, n_exp) = (
        DVec3::new(1.2, 1.1, 1.0),
        DVec3::new(0.2, 0.3, 0.6),
        DVec3::new(0.04, 0.1, 0.3),
        8.0,
    );
    let position = DVec3::new(3.0, 0.8, 1.0);
    let base = |model: &str, weight: &str| {
        scene(
            &format!("global_ambient = {}\nspecular_model = \"{model}\"", v(i_a)),
            &format!(
                "[[light]]\nkind = \"point\"\nposition = {}\ndiffuse = {}\nspecular = {}\n",
                v(position),
                v(i_i),
                v(i_i)
            ),
            &format!(
                "ambient = {}\ndiffuse = {}\nspecular = {}\nshininess = {n_exp:?}\nspecular_weight = \"{weight}\"",
                v(k_a),
                v(k_d),
                v(k_s)
            ),
        )
    };
    let geometry = |pt: &Point| {
        let big_l = (position - pt.p).normalize();
        (big_l, pt.n.dot(big_l))
    };
    for schlick in [false, true] {
        let w = |cos_theta: f64| {
            if schlick {
                k_s + (DVec3::ONE - k_s) * (1.0 - cos_theta).powi(5)
            } else {
                k_s
            }
        };
        check(
            if schlick {
                "W&W, W(θ) Schlick"
            } else {
                "W&W, W(θ) = k_s"
            },
            &base("phong", if schlick { "schlick" } else { "constant" }),
            &[position],
            |pt| {
                let (big_l, cos_theta) = geometry(pt);
                if cos_theta <= 0.0 {
                    return i_a * k_a;
                }
                let r_dot_v = reflect(big_l, pt.n).dot(pt.v);
                i_a * k_a + i_i * (k_d * cos_theta + w(cos_theta) * pow0(r_dot_v, n_exp))
            },
            1e-5,
        );
    }
    let half = |pt: &Point, normalise: bool| {
        let (big_l, cos_theta) = geometry(pt);
        if cos_theta <= 0.0 {
            return i_a * k_a;
        }
        let h = (big_l + pt.v) / 2.0;
        let h = if normalise { h.normalize() } else { h };
        i_a * k_a + i_i * (k_d * cos_theta + k_s * pow0(pt.n.dot(h), n_exp))
    };
    let toml = base("blinn", "constant");
    check(
        "W&W, H normalised",
        &toml,
        &[position],
        |pt| half(pt, true),
        1e-5,
    );
    // The literal (L + V)/2: (N·H)^n shrinks by |H|^n = cos^n(angle between L and V / 2).
    let film = render_with(&compile(&toml), 2);
    let mut largest = 0.0f64;
    for y in 0..SIZE {
        for x in 0..SIZE {
            if let Some(pt) = point(x, y) {
                let got = film.rgb(x, y).as_dvec3();
                largest = largest.max((got - half(&pt, false)).abs().max_element());
            }
        }
    }
    eprintln!("W&W, H = (L + V)/2 unnormalised: up to {largest:.3} away from phongrt");
    assert!(largest > 0.01, "the unnormalised H should differ visibly");
}

/// The GL manual: E = M_e + S_A M_A + Σ (S·L)^m [L_A M_A + L_C M_D (N·L) + L_C M_S (N·H)^s]/(k0 + k1 d + k2 d²),
/// two lights (a spot and a point), H = normalize(L + V).
#[test]
fn gl_manual() {
    let (m_e, s_a) = (DVec3::new(0.0, 0.03, 0.05), DVec3::splat(0.2));
    let (m_a, m_d, m_s, s_exp) = (
        DVec3::new(0.3, 0.5, 0.3),
        DVec3::new(0.3, 0.5, 0.3),
        DVec3::splat(0.6),
        40.0,
    );
    // (position, spot axis and exponent m or none, L_A, L_C, [k0, k1, k2])
    type GlLight = (DVec3, Option<(DVec3, f64)>, DVec3, DVec3, [f64; 3]);
    let lights: [GlLight; 2] = [
        (
            DVec3::new(2.0, 3.0, 2.0),
            Some(((DVec3::ZERO - DVec3::new(2.0, 3.0, 2.0)).normalize(), 6.0)),
            DVec3::splat(0.1),
            DVec3::new(2.0, 1.8, 1.6),
            [1.0, 0.05, 0.05],
        ),
        (
            DVec3::new(-3.0, -0.5, 1.5),
            None,
            DVec3::ZERO,
            DVec3::new(0.3, 0.4, 0.9),
            [0.8, 0.0, 0.02],
        ),
    ];
    let mut light_keys = String::new();
    for (pos, spot, l_a, l_c, k) in &lights {
        match spot {
            Some((s, m)) => light_keys.push_str(&format!(
                "[[light]]\nkind = \"spot\"\nposition = {}\ndirection = {}\nspot_cutoff = 90\nspot_exponent = {m:?}\n",
                v(*pos),
                v(*s)
            )),
            None => light_keys.push_str(&format!("[[light]]\nkind = \"point\"\nposition = {}\n", v(*pos))),
        }
        light_keys.push_str(&format!(
            "ambient = {}\ndiffuse = {}\nspecular = {}\nattenuation = [{:?}, {:?}, {:?}]\n\n",
            v(*l_a),
            v(*l_c),
            v(*l_c),
            k[0],
            k[1],
            k[2]
        ));
    }
    let toml = scene(
        &format!("global_ambient = {}\nspecular_model = \"blinn\"", v(s_a)),
        &light_keys,
        &format!(
            "emission = {}\nambient = {}\ndiffuse = {}\nspecular = {}\nshininess = {s_exp:?}",
            v(m_e),
            v(m_a),
            v(m_d),
            v(m_s)
        ),
    );
    let positions: Vec<DVec3> = lights.iter().map(|l| l.0).collect();
    check(
        "GL manual",
        &toml,
        &positions,
        |pt| {
            let mut e = m_e + s_a * m_a;
            for (pos, spot, l_a, l_c, k) in &lights {
                let d = (*pos - pt.p).length();
                let big_l = (*pos - pt.p) / d;
                let spot_factor = spot.map_or(1.0, |(s, m)| pow0(s.dot(-big_l), m));
                let n_dot_l = pt.n.dot(big_l);
                let lit = if n_dot_l > 0.0 {
                    let big_h = (big_l + pt.v).normalize();
                    *l_c * m_d * n_dot_l + *l_c * m_s * pow0(pt.n.dot(big_h), s_exp)
                } else {
                    DVec3::ZERO
                };
                e += spot_factor * (*l_a * m_a + lit) / (k[0] + k[1] * d + k[2] * d * d);
            }
            e
        },
        1e-5,
    );
}
