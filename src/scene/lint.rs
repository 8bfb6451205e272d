//! Warnings for scenes that are legal but probably not what their author meant: no lights, or a
//! requested layer that this scene can only fill with zeros (or −1). They never stop a render.
//!
//! ```text
//! phongrt: warning: scene.toml: the scene has no [[light]]: only emission and global ambient light it
//! phongrt: warning: scene.toml: layer `fog` is requested but the scene has no [fog]: it will be all zero
//! ```

use glam::Vec3A;

use crate::aov::Aov;
use crate::scene::Scene;

/// The warnings for rendering `scene` with the extra layers `aovs` (the scene's own and `--aov`).
pub fn warnings(scene: &Scene, aovs: &[Aov]) -> Vec<String> {
    let mut out = Vec::new();
    if scene.lights.is_empty() {
        out.push(
            "the scene has no [[light]]: only emission and global ambient light it".to_string(),
        );
    }
    let any_material = |f: fn(&crate::material::Material) -> Vec3A| {
        scene.materials.iter().any(|m| f(m) != Vec3A::ZERO)
    };
    let any_light =
        |f: fn(&crate::lights::Light) -> Vec3A| scene.lights.iter().any(|l| f(l) != Vec3A::ZERO);
    let mut layers: Vec<Aov> = scene.image.aovs.iter().chain(aovs).copied().collect();
    layers.sort();
    layers.dedup();
    for layer in layers {
        let why = match layer {
            Aov::Fog if scene.fog.is_none() => Some("the scene has no [fog]".to_string()),
            Aov::Emission if !any_material(|m| m.emission) => {
                Some("no material has emission".to_string())
            }
            Aov::Specular if !any_material(|m| m.specular) => {
                Some("no material has a specular colour".to_string())
            }
            Aov::Specular if !any_light(|l| l.specular) => {
                Some("no light has a specular colour".to_string())
            }
            Aov::LightOccluder(i) if !scene.lights[i as usize].shadows => {
                Some(format!("light {i} has shadows = false (no shadow is cast)"))
            }
            _ => None,
        };
        if let Some(why) = why {
            let fill = if matches!(layer, Aov::LightOccluder(_)) {
                "−1"
            } else {
                "zero"
            };
            let name = layer.channels()[0]
                .split('.')
                .next()
                .unwrap_or_default()
                .to_string();
            let name = match layer {
                Aov::LightOccluder(i) => format!("light{i}.occluder"),
                _ => name,
            };
            out.push(format!(
                "layer `{name}` is requested but {why}: it will be all {fill}"
            ));
        }
    }
    out
}
