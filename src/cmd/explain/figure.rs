//! The figure of `phongrt explain --figure`: the 1-spp image with the vectors of the lecture's "Local
//! illumination – point P" figure drawn at the explained point (n, v, and per light l_i and h_i or
//! r_i), plus a side view in the plane of n and v, drawn with [`crate::util::plot`] into the image's sRGB
//! bytes.

use glam::Vec3A;

use crate::camera::Projection;
use crate::cmd::explain::Explanation;
use crate::description::SpecularModel;
use crate::film::{self, Film};
use crate::render::{RenderOptions, render};
use crate::scene::Scene;
use crate::util::plot::{self, Canvas, Fill, Rgb};

/// Film position (pixels from the top-left corner) of world point `q`, or `None` behind the eye.
fn project(scene: &Scene, q: Vec3A) -> Option<(f32, f32)> {
    let c = &scene.camera;
    let (w, h) = (c.width as f32, c.height as f32);
    let aspect = w / h;
    let d = q - c.eye;
    let (nx, ny) = match c.projection {
        Projection::Perspective { tan_half_fov } => {
            let z = d.dot(c.forward);
            if !(z > 1e-6) {
                return None;
            }
            (
                d.dot(c.right) / (z * tan_half_fov * aspect),
                d.dot(c.up) / (z * tan_half_fov),
            )
        }
        Projection::Orthographic { half_height } => (
            d.dot(c.right) / (half_height * aspect),
            d.dot(c.up) / half_height,
        ),
    };
    Some(((nx + 1.0) * 0.5 * w, (1.0 - ny) * 0.5 * h))
}

/// Draws the 1-spp image with n, v and, per light, l_i and h_i (or r_i) drawn and labelled at the
/// point, as 8-bit RGB bytes; returns (width, height, bytes).
pub fn figure(scene: &Scene, e: &Explanation) -> std::result::Result<(u32, u32, Vec<u8>), String> {
    let opts = RenderOptions {
        threads: None,
        ..Default::default()
    };
    let (film, _) = render(scene, &opts).map_err(|x| x.to_string())?;
    let (w, h) = (film.width, film.height);
    // Small images are enlarged (nearest neighbour) so that the labels stay readable.
    let k = (720 / w.max(1)).clamp(1, 4);
    let (fw, fh) = (w * k, h * k);
    let mut buf = upscale(&film, k);
    plot::draw_on(&mut buf, (fw, fh), |canvas| {
        draw_vectors(canvas, scene, e, k, (fw, fh))
    })?;
    Ok((fw, fh, buf))
}

/// The labels of the figure, the point's vectors and the side view, on the (enlarged) image.
fn draw_vectors(
    canvas: &Canvas,
    scene: &Scene,
    e: &Explanation,
    k: u32,
    (fw, fh): (u32, u32),
) -> std::result::Result<(), String> {
    let px = |q: (f32, f32)| ((q.0 * k as f32) as i32, (q.1 * k as f32) as i32);
    let Some(sf) = &e.surface else {
        let text = format!("pixel ({}, {}): background", e.x, e.y);
        return canvas.text(&text, (8, 8), FONT_SIZE, Rgb::WHITE);
    };
    let p = sf.point;
    let Some(p2) = project(scene, p) else {
        return Err("the point is behind the camera".into());
    };
    // Arrows about a sixth of the image height long, whatever the distance to the point.
    let length = match scene.camera.projection {
        Projection::Perspective { tan_half_fov } => {
            (p - scene.camera.eye).dot(scene.camera.forward) * tan_half_fov * 0.5
        }
        Projection::Orthographic { half_height } => half_height * 0.5,
    };
    let hr = match e.specular_model {
        SpecularModel::Blinn => "h",
        SpecularModel::Phong => "r",
    };
    let mut arrows: Vec<(Vec3A, String, Rgb)> = vec![(sf.normal, "n".into(), Rgb::WHITE)];
    let colours = [
        Rgb(255, 200, 40),
        Rgb(80, 220, 255),
        Rgb(255, 110, 200),
        Rgb(140, 255, 120),
    ];
    for l in &sf.lights {
        let c = colours[l.light as usize % colours.len()];
        arrows.push((l.l, format!("l{}", l.light), c));
        if l.n_dot_l > 0.0 {
            arrows.push((
                l.h_or_r.normalize_or_zero(),
                format!("{hr}{}", l.light),
                // The same hue, lighter.
                Rgb(
                    ((c.0 as u16 + 255) / 2) as u8,
                    ((c.1 as u16 + 255) / 2) as u8,
                    ((c.2 as u16 + 255) / 2) as u8,
                ),
            ));
        }
    }
    let a = px(p2);
    for (dir, label, c) in &arrows {
        let Some(q2) = project(scene, p + *dir * length) else {
            continue;
        };
        arrow(canvas, a, px(q2), *c, label)?;
    }
    // v points (almost) at the eye: drawn as "out of the picture", a dot in a circle.
    let vcol = Rgb::WHITE;
    canvas.circle(a, 9, Rgb::BLACK, Fill::Stroke(4))?;
    canvas.circle(a, 9, vcol, Fill::Stroke(2))?;
    canvas.circle(a, 2, vcol, Fill::Solid)?;
    canvas.text("v", (a.0 - 20, a.1 + 6), FONT_SIZE, vcol)?;
    canvas.text("P", (a.0 + 10, a.1 + 6), FONT_SIZE, vcol)?;
    // The lecture's figure: the same vectors in the plane of n and v, seen from the side, where
    // h (which the view above draws on l's line, since v points at the eye) stands apart.
    let side = (fw.min(fh) / 3) as i32;
    let (x0, y0) = (fw as i32 - side - 8, fh as i32 - side - 8);
    canvas.rectangle((x0, y0), (x0 + side, y0 + side), Rgb(20, 20, 28), 0.85)?;
    let n = sf.normal;
    let t = (sf.v - n * sf.v.dot(n))
        .try_normalize()
        .unwrap_or_else(|| n.any_orthonormal_vector());
    let o = (x0 + side / 2, y0 + side * 3 / 4);
    let r = side as f32 * 0.4;
    let flat = |d: Vec3A| (o.0 + (d.dot(t) * r) as i32, o.1 - (d.dot(n) * r) as i32);
    canvas.line(
        &[(x0 + 6, o.1), (x0 + side - 6, o.1)],
        Rgb(150, 150, 150),
        2,
    )?;
    for (dir, label, c) in &arrows {
        arrow(canvas, o, flat(*dir), *c, label)?;
    }
    arrow(canvas, o, flat(sf.v), Rgb::WHITE, "v")?;
    canvas.text(
        "side view (plane of n, v)",
        (x0 + 6, o.1 + 6),
        12.0,
        Rgb(200, 200, 200),
    )?;
    canvas.text(&title(e), (8, 6), FONT_SIZE, Rgb::WHITE)
}

/// The figure's title: the pixel, what it shows, its value, and each light's shadow class (with the
/// occluder of a cast shadow), so that a figure cut out of the output still says what it shows.
pub fn title(e: &Explanation) -> String {
    let Some(sf) = &e.surface else {
        return format!("pixel ({}, {}): background", e.x, e.y);
    };
    let name = e
        .names
        .as_ref()
        .and_then(|n| n.object(sf.object))
        .unwrap_or(sf.object_kind);
    let mut t = format!(
        "pixel ({}, {}): object {} ({name}), rgb = ({:.3}, {:.3}, {:.3})",
        e.x, e.y, sf.object, e.rgb.x, e.rgb.y, e.rgb.z
    );
    for l in &sf.lights {
        t += &format!(", light {}: {}", l.light, super::shadow_name(l.shadow));
        if let Some(o) = l.occluder {
            t += &format!(" (by object {o})");
        }
    }
    t
}

/// The size of the figure's labels.
const FONT_SIZE: f64 = 16.0;

/// An arrow from `a` to `b` with a black outline and its label beyond the tip.
fn arrow(
    canvas: &Canvas,
    a: (i32, i32),
    b: (i32, i32),
    c: Rgb,
    label: &str,
) -> std::result::Result<(), String> {
    let (dx, dy) = ((b.0 - a.0) as f32, (b.1 - a.1) as f32);
    let len = (dx * dx + dy * dy).sqrt();
    canvas.line(&[a, b], Rgb::BLACK, 6)?;
    canvas.line(&[a, b], c, 3)?;
    if len > 4.0 {
        // The arrow head: two strokes back from the tip at ±24°.
        let (ux, uy) = (dx / len, dy / len);
        let head = 12.0f32.min(len * 0.4);
        for s in [0.42f32, -0.42] {
            let (cs, sn) = (s.cos(), s.sin());
            let hx = -(ux * cs - uy * sn) * head;
            let hy = -(ux * sn + uy * cs) * head;
            canvas.line(&[b, (b.0 + hx as i32, b.1 + hy as i32)], c, 3)?;
        }
    }
    let (tx, ty) = if len > 1.0 {
        (
            b.0 + (dx / len * 10.0) as i32 - 5,
            b.1 + (dy / len * 10.0) as i32 - 9,
        )
    } else {
        (b.0 + 8, b.1 - 9)
    };
    canvas.text(label, (tx + 1, ty + 1), FONT_SIZE, Rgb::BLACK)?;
    canvas.text(label, (tx, ty), FONT_SIZE, c)
}

/// The film as sRGB8 bytes, each pixel repeated k×k times.
fn upscale(film: &Film, k: u32) -> Vec<u8> {
    let (w, h) = (film.width, film.height);
    let mut out = Vec::with_capacity((w * k * h * k * 3) as usize);
    for y in 0..h * k {
        for x in 0..w * k {
            let p = film.pixel(x / k, y / k);
            out.extend([p[0], p[1], p[2]].map(film::srgb8));
        }
    }
    out
}
