//! Flat and Gouraud shading: the lighting equation evaluated before the pixels, once per face
//! (flat: at the centroid, with the face normal) or once per vertex (Gouraud: with the vertex normal),
//! as OpenGL's fixed-function pipeline does (before its clamp to [0, 1]).
//!
//! ```toml
//! [image]
//! shading = "gouraud"       # "flat" | "gouraud" | "phong" (default), for every mesh
//! [[object]]
//! kind = "mesh"
//! shading = "flat"          # per mesh; spheres and planes are always Phong-shaded
//! ```
//!
//! Each light's terms are stored apart and unshadowed ([`LightTerms`]), so that the pixel's own shadow
//! ray removes exactly that light's diffuse and specular share. With two-sided lighting both sides are
//! evaluated (the back with the negated normal), and the side the pixel sees picks one. A vertex shared
//! by triangles of different materials is evaluated once per material. The work runs in parallel, once
//! per render (in the render's thread pool), and is deterministic.

use glam::Vec3A;
use std::collections::HashMap;

use crate::material::ShadingMode;
use crate::scene::Scene;
use crate::shading::{self, LightTerms, eval_light};
use crate::util::parallel;

/// Per-face and per-vertex lighting, computed once per render.
#[derive(Debug, Default)]
pub struct VertexShading {
    lights: usize,
    sides: usize,
    /// Per triangle (BVH order): the slots of its three corners; all three equal for a flat face;
    /// `NONE` for Phong-shaded triangles.
    corners: Vec<[u32; 3]>,
    /// Slot-major: `terms[(slot·sides + side)·lights + light]`.
    terms: Vec<LightTerms>,
    /// Where each slot was evaluated, and with which normal (front side).
    points: Vec<(Vec3A, Vec3A)>,
}

const NONE: u32 = u32::MAX;

/// What a slot is evaluated at.
#[derive(Clone, Copy)]
struct Slot {
    p: Vec3A,
    n: Vec3A,
    material: u32,
}

impl VertexShading {
    /// Evaluates every flat face and Gouraud vertex of the scene (nothing when all meshes are Phong).
    pub fn build(scene: &Scene) -> VertexShading {
        let lights = scene.lights.len();
        let sides = if scene.lighting.two_sided { 2 } else { 1 };
        let n = scene.triangle_count();
        if !scene
            .object_shading
            .iter()
            .any(|&m| m != ShadingMode::Phong)
            || lights == 0
        {
            return VertexShading {
                lights,
                sides,
                ..Default::default()
            };
        }
        // 1. Slots: one per flat face, one per (vertex, material) of Gouraud meshes, in BVH order.
        let mut corners = vec![[NONE; 3]; n];
        let mut slots: Vec<Slot> = Vec::new();
        let mut vertex_slot: HashMap<(u32, u32), u32> = HashMap::new();
        for (i, c) in corners.iter_mut().enumerate() {
            let t = scene.triangle(i as u32);
            match scene.object_shading[t.object as usize] {
                ShadingMode::Phong => {}
                ShadingMode::Flat => {
                    let centroid = (t.positions[0] + t.positions[1] + t.positions[2]) / 3.0;
                    slots.push(Slot {
                        p: centroid,
                        n: t.n_face,
                        material: t.material,
                    });
                    *c = [slots.len() as u32 - 1; 3];
                }
                ShadingMode::Gouraud => {
                    for (slot, &vertex) in c.iter_mut().zip(&t.vertices) {
                        *slot = *vertex_slot.entry((vertex, t.material)).or_insert_with(|| {
                            let (p, n) = scene.vertex(vertex);
                            slots.push(Slot {
                                p,
                                n,
                                material: t.material,
                            });
                            slots.len() as u32 - 1
                        });
                    }
                }
            }
        }
        // 2. The equation at every slot, per light and side, in parallel.
        let mut terms = vec![LightTerms::default(); slots.len() * sides * lights];
        parallel::for_each_chunk(&mut terms, sides * lights, &slots, |out, s| {
            let m = &scene.materials[s.material as usize];
            let v = Self::viewer_at(scene, s.p);
            for side in 0..sides {
                let n = if side == 0 { s.n } else { -s.n };
                for (i, light) in scene.lights.iter().enumerate() {
                    out[side * lights + i] = eval_light(&scene.lighting, light, m, s.p, n, v).terms;
                }
            }
        });
        let points = slots.iter().map(|s| (s.p, s.n)).collect();
        VertexShading {
            lights,
            sides,
            corners,
            terms,
            points,
        }
    }

    /// The viewer direction a face or vertex is evaluated with: as in the per-pixel path, toward the
    /// eye from the slot's point `p`. The tables take their inputs in f32 (widened by `eval_light`),
    /// so only the f32 direction is used.
    pub fn viewer_at(scene: &Scene, p: Vec3A) -> Vec3A {
        let backward = scene.camera.backward();
        shading::viewer(&scene.lighting, &scene.camera, || {
            let v = (scene.camera.eye - p).normalize_or(backward);
            (v, v.as_dvec3())
        })
        .0
    }

    /// Where the three corners of triangle `index` were evaluated: (point, front normal) of each
    /// corner's slot (the same slot three times for a flat face); `None` for a Phong-shaded triangle.
    pub fn corners(&self, index: u32) -> Option<[(Vec3A, Vec3A); 3]> {
        let c = *self.corners.get(index as usize)?;
        (c[0] != NONE).then(|| c.map(|slot| self.points[slot as usize]))
    }

    /// Light `light`'s unshadowed terms at the three corners of triangle `index`, seen from `side`
    /// (as [`VertexShading::terms`] blends them); `index` must be covered.
    pub fn corner_terms(&self, index: u32, side: usize, light: usize) -> [LightTerms; 3] {
        let c = self.corners[index as usize];
        let side = side.min(self.sides - 1);
        c.map(|slot| self.terms[(slot as usize * self.sides + side) * self.lights + light])
    }

    /// Whether any triangle takes its lighting from here.
    pub fn any(&self) -> bool {
        !self.corners.is_empty()
    }

    /// Whether triangle `index` takes its lighting from here (flat or Gouraud).
    #[inline]
    pub fn covers(&self, index: u32) -> bool {
        self.corners
            .get(index as usize)
            .is_some_and(|c| c[0] != NONE)
    }

    /// Light `light`'s terms at barycentrics `b` of triangle `index`, seen from `side` (0 front,
    /// 1 back; 0 when lighting is one-sided). Flat faces return their one value exactly.
    #[inline]
    pub fn terms(&self, index: u32, b: [f32; 3], side: usize, light: usize) -> LightTerms {
        let c = self.corners[index as usize];
        let side = side.min(self.sides - 1);
        let at = |slot: u32| &self.terms[(slot as usize * self.sides + side) * self.lights + light];
        if c[0] == c[1] && c[1] == c[2] {
            *at(c[0])
        } else {
            LightTerms::blend([at(c[0]), at(c[1]), at(c[2])], b)
        }
    }

    /// Every evaluated slot: (position, front normal, per light front-side terms). For tests.
    pub fn slots(&self) -> impl Iterator<Item = (Vec3A, Vec3A, &[LightTerms])> {
        self.points.iter().enumerate().map(|(s, &(p, n))| {
            (
                p,
                n,
                &self.terms[s * self.sides * self.lights..(s * self.sides + 1) * self.lights],
            )
        })
    }
}
