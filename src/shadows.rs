//! The shadow classification of one light at one shaded point, written once, and the shadow ray
//! ([`shadow_query`]) whose verdict tells "cast" from "lit".
//!
//! | class | code | meaning |
//! |---|---|---|
//! | `Lit`  | 0 | the light reaches the point |
//! | `SelfShadow` | 1 | the surface faces away from the light: `n·l ≤ 0` ("selvskygge", attached shadow) |
//! | `Cast` | 2 | the surface faces the light but another surface blocks it ("slagskygge") |
//! | `None` | 3 | the light sends nothing here: outside the spot cone, attenuated to 0, or no diffuse and no specular colour |
//!
//! `n` is the normal the shading method lights the point with: the interpolated vertex normal for
//! Phong and Gouraud shading, the face normal for flat shading. It, not the facet's geometric normal,
//! decides "self": on a smooth low-poly mesh the two disagree in a band along the terminator, and
//! letting the facet decide would draw the facets' staircase into the self-shadow boundary, while the
//! image (which is lit with `n`) shows a smooth one. Shadow rays from that band start behind their own
//! facet; see [`shadow_query`] for how they avoid counting the object's own far side as a cast
//! shadow.
//!
//! `--illustrate shadows` ([`Illustrate`]) paints these classes instead of radiance.

use glam::DVec3;

use crate::geometry::shadow_ray;
use crate::geometry::{Prim, ShadowQuery, SurfacePoint};
use crate::lights::Incident;

/// The class of one light at one point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ShadowClass {
    Lit = 0,
    SelfShadow = 1,
    Cast = 2,
    None = 3,
}

impl ShadowClass {
    /// The number written to `light<i>.shadow`.
    pub fn code(self) -> f32 {
        self as u8 as f32
    }

    pub const ALL: [ShadowClass; 4] = [
        ShadowClass::Lit,
        ShadowClass::SelfShadow,
        ShadowClass::Cast,
        ShadowClass::None,
    ];
}

/// Classifies from the light's reach (`spot·att` and whether the light has any diffuse or specular
/// colour), the cosine `n·l`, and, only asked when the first two allow light, the shadow ray.
#[inline]
pub fn classify(reaches: bool, n_dot_l: f32, blocked: impl FnOnce() -> bool) -> ShadowClass {
    if !reaches {
        ShadowClass::None
    } else if n_dot_l <= 0.0 {
        ShadowClass::SelfShadow
    } else if blocked() {
        ShadowClass::Cast
    } else {
        ShadowClass::Lit
    }
}

/// `--illustrate shadows`: the RGB channels show each pixel's shadow class for one light (or for all
/// lights combined) in fixed colours, modulated by the facing ratio |n·v| so shapes stay readable.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Illustrate {
    /// `None`: combine all lights (lit if any light reaches the point, else cast if any light is
    /// blocked, else self if any faces away, else none).
    pub light: Option<u32>,
}

/// The illustration colours (linear RGB), by [`ShadowClass`] code: lit, self, cast, none.
pub const ILLUSTRATION_COLOURS: [[f32; 3]; 4] = [
    [1.0, 0.82, 0.35],  // lit: warm yellow
    [0.22, 0.38, 0.85], // self shadow: blue
    [0.62, 0.08, 0.22], // cast shadow: crimson
    [0.35, 0.35, 0.35], // none: grey
];

impl Illustrate {
    /// The class shown at a sample where light `i` (of `lights`) has class `class(i)`.
    #[inline]
    pub fn class_at(&self, lights: usize, class: impl Fn(usize) -> ShadowClass) -> ShadowClass {
        match self.light {
            Some(i) => class(i as usize),
            None => [ShadowClass::Lit, ShadowClass::Cast, ShadowClass::SelfShadow]
                .into_iter()
                .find(|c| (0..lights).any(|i| class(i) == *c))
                .unwrap_or(ShadowClass::None),
        }
    }
}

/// The shadow ray from `sp` toward a light ([`shadow_ray`](crate::geometry::shadow_ray)), with the object whose exits it ignores;
/// `None` where the light sits on the point (no ray, not blocked).
///
/// The ray starts at `sp.p` moved off the surface to the light's side of the geometric normal. In the
/// terminator band of a smooth mesh (the shading normal faces the light, the facet does not) that side
/// is behind the facet, inside the object; there the object's own facets count only where the ray
/// enters it, not where it leaves, so a convex object never shadows itself while a torus still shadows
/// its own far side (`Scene::occluded`). `terminator_fix` is the scene's switch
/// (`Scene::terminator_fix`; off only in tests that show the band).
pub fn shadow_query(
    terminator_fix: bool,
    sp: &SurfacePoint,
    light_position: Option<DVec3>,
    inc: &Incident,
) -> Option<ShadowQuery> {
    // A sphere or a plane is convex: the ray leaving it never meets it again where it starts, so
    // the scene leaves that out of the test (a sphere seen from inside still shadows itself at its
    // far side), whatever the rounding of the point.
    let exits_of = match sp.prim {
        Prim::Triangle { .. } => {
            (terminator_fix && sp.n_geom.dot(inc.l) <= 0.0).then_some(sp.object)
        }
        Prim::Sphere { .. } | Prim::Plane { .. } => Some(sp.object),
    };
    let (ray, t_max) = shadow_ray(sp.p, sp.p_error, sp.n_geom, inc.l, light_position)?;
    Some(ShadowQuery {
        ray,
        t_max,
        exits_of,
    })
}
