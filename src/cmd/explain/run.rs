//! The `phongrt explain` command: loads the scene, explains the pixel, prints the text or JSON and
//! writes the figure.

use std::path::Path;

use super::figure;
use super::{compile_one_sample, explain, json, light_kinds, parse_pixel, text};
use crate::description::SceneFile;
use crate::error::{Error, Result};
use crate::film;

/// `phongrt explain`: loads, explains, prints (text or JSON) and optionally writes the figure.
pub fn run(
    scene_path: &Path,
    overrides: &crate::description::Overrides,
    pixel: &str,
    as_json: bool,
    figure_path: Option<&Path>,
) -> Result<()> {
    let (x, y) = parse_pixel(pixel).map_err(Error::Usage)?;
    if let Some(p) = figure_path {
        crate::util::outputs::check_output(p, "png")?;
    }
    let file = SceneFile::load_with(scene_path, overrides)?;
    let kinds = light_kinds(&file);
    let scene = compile_one_sample(file)?;
    let e = explain(&scene, &kinds, x, y)?;
    let staged = match figure_path {
        Some(p) => {
            let (w, h, bytes) = figure::figure(&scene, &e).map_err(|m| Error::input(p, m))?;
            Some(film::stage_png_rgb8(p, w, h, &bytes)?)
        }
        None => None,
    };
    if let Some(s) = staged {
        s.commit()?;
    }
    if as_json {
        crate::util::ui::print_out(&json(&e))
    } else {
        crate::util::ui::print_out(&text(&e, scene_path))
    }
}
