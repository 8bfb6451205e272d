//! Light sources: the incident-light part of OpenGL's lighting equation, one `match` arm per kind.
//!
//! ```toml
//! [[light]]
//! kind = "spot"              # "directional" | "point" | "spot" | "headlight" (a point light at the eye)
//! position = [0, 4, 0]       # point, spot
//! direction = [0, -1, 0]     # directional: where the light travels; spot: the cone axis
//! ambient = [0, 0, 0]        # La, default 0
//! diffuse = [1, 1, 1]        # Ld, default 1
//! specular = [1, 1, 1]       # Ls, default 1
//! attenuation = [1, 0, 0]    # [constant, linear, quadratic]: att = 1/(c + l·d + q·d²); not for directional
//! spot_cutoff = 30           # degrees, (0, 90] or 180 (= no cone); spot only
//! spot_exponent = 5          # ≥ 0; spot only
//! shadows = true             # cast shadow rays for this light
//! ```
//!
//! For a point `p`, [`Light::illuminate64`] gives `l` (unit, from `p` toward the light), the distance,
//! `att = 1/(c + l·d + q·d²)` (1 for directional), and `spot = max(−l·s, 0)^e` inside the cone
//! (`−l·s ≥ cos cutoff`; the boundary counts as inside, as in GL), 0 outside, 1 without a cone.
//! Where the light sits exactly at `p` (d = 0), `l` is undefined and taken as zero, so only the
//! light's ambient term remains; if the denominator is 0 there as well, the light contributes nothing.
//!
//! All of it in f64, from the point's f64 position and the light's f64 geometry ([`Light::exact`]):
//! `l` is exact to f64 rounding even for a light a micrometre above a surface, the spot factor's
//! power does not amplify an f32 rounding of its cosine, and the cone test compares the f64 cosine
//! with the f64 cos cutoff (an f32 test moved a 0.1° cone's edge by 5 % of its radius).
//!
//! [`Light::compile`] checks a `[[light]]` table (which keys its kind takes, the ranges above) and
//! caches the derived values: unit vectors, `cos cutoff`.

use glam::{DVec3, Vec3A};

use crate::description::{
    Finite, LightDesc, LightKindDesc, SpecularModel, Vec3Desc, check_kind_keys, dvec3, vec3a,
};

/// Where a light is and how its intensity falls off; derived values (unit vectors, cosines) are cached.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    /// Light arriving along `-to_light` from infinitely far away.
    Directional { to_light: Vec3A },
    /// A point light; a headlight is compiled into one at the eye.
    Point { position: Vec3A },
    /// A point light with a cone around `axis` (unit, pointing from the light into the scene).
    Spot {
        position: Vec3A,
        axis: Vec3A,
        cos_cutoff: f32,
        exponent: f32,
        cone: bool,
        /// glTF's smooth falloff between an inner and the outer cone instead of GL's exponent.
        smooth: Option<SmoothCone>,
    },
}

/// glTF's spot falloff (`KHR_lights_punctual`): with cd = cos of the angle from the axis,
/// `scale = 1 / max(0.001, cos_inner − cos_outer)`, `offset = −cos_outer · scale`, the factor is
/// `clamp(cd · scale + offset, 0, 1)²`. In f64 (the constants of the spec's formula).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmoothCone {
    pub scale: f64,
    pub offset: f64,
}

impl SmoothCone {
    /// The cone between half angles `inner` and `outer` (radians).
    pub fn new(inner: f64, outer: f64) -> SmoothCone {
        let scale = 1.0 / (inner.cos() - outer.cos()).max(0.001);
        SmoothCone {
            scale,
            offset: -outer.cos() * scale,
        }
    }

    /// The factor at cd = cos(angle from the axis).
    #[inline]
    pub fn factor(&self, cd: f64) -> f64 {
        let s = (cd * self.scale + self.offset).clamp(0.0, 1.0);
        s * s
    }
}

/// A compiled light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    pub kind: LightKind,
    pub ambient: Vec3A,
    pub diffuse: Vec3A,
    pub specular: Vec3A,
    /// [constant, linear, quadratic]
    pub attenuation: [f32; 3],
    /// Point and spot lights: glTF's range window clamp(1 − (d/range)⁴, 0, 1)² on the attenuation.
    pub range: Option<f64>,
    pub shadows: bool,
    /// The position (point, spot) or unit direction toward the light (directional) and the unit
    /// cone axis (spot) in f64, in render coordinates; the f32 values in `kind` are their roundings.
    /// `None` (lights built by hand): the f32 values widened.
    pub exact: Option<LightExact>,
}

/// The f64 geometry of a light; see [`Light::exact`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LightExact {
    /// Point and spot: the position. Directional: the unit vector toward the light.
    pub position: DVec3,
    /// Spot: the unit cone axis.
    pub axis: DVec3,
    /// Spot: the cosine of the cutoff angle.
    pub cos_cutoff: f64,
}

/// [`Incident`] in f64.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Incident64 {
    pub l: DVec3,
    pub distance: f64,
    pub attenuation: f64,
    pub spot: f64,
}

impl Incident64 {
    /// The f32 values (for shadow rays and classification).
    #[inline]
    pub fn to_f32(&self) -> Incident {
        Incident {
            l: self.l.as_vec3a(),
            distance: self.distance as f32,
            // Saturated: a finite factor stays finite.
            attenuation: self.attenuation.min(f32::MAX as f64) as f32,
            spot: self.spot as f32,
        }
    }
}

/// What a light delivers to one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Incident {
    /// Unit vector from the point toward the light (zero where the light sits on the point).
    pub l: Vec3A,
    /// Distance to the light; `f32::INFINITY` for directional lights.
    pub distance: f32,
    /// 1/(c + l·d + q·d²); 1 for directional lights.
    pub attenuation: f32,
    /// The spotlight factor; 1 outside spots.
    pub spot: f32,
}

impl Light {
    /// The incident light at `p64`, in f64.
    #[inline]
    pub fn illuminate64(&self, p64: DVec3) -> Incident64 {
        // The f64 position (or direction) by reference: this runs per light per hit.
        let exact_position = |f: Vec3A| match &self.exact {
            Some(e) => e.position,
            None => f.as_dvec3(),
        };
        let (position, exponent) = match self.source() {
            Ok(s) => s,
            Err(to_light) => {
                return Incident64 {
                    l: exact_position(to_light),
                    distance: f64::INFINITY,
                    attenuation: 1.0,
                    spot: 1.0,
                };
            }
        };
        let v = exact_position(position) - p64;
        let d = v.length();
        let (l, d) = if d > 0.0 {
            (v * (1.0 / d), d)
        } else {
            (DVec3::ZERO, 0.0)
        };
        Incident64 {
            l,
            distance: d,
            attenuation: self.attenuate64(d),
            spot: self.spot64(exponent, l),
        }
    }

    /// [`Light::illuminate64`]'s spot factor for `l`, the f64 unit vector toward the light, and
    /// `exponent` its spot exponent ([`Light::source`]): 1 without a cone, 0 outside it (decided
    /// in f64 from `l`; the boundary counts as inside, as in GL), else GL's `max(−l·s, 0)^e` or
    /// glTF's smooth falloff, in f64.
    #[inline]
    pub fn spot64(&self, exponent: f32, l: DVec3) -> f64 {
        match self.kind {
            LightKind::Spot { cone: true, .. } => {
                let cos = -l.dot(self.exact_axis());
                if !(cos >= self.exact_cos_cutoff()) {
                    0.0
                } else {
                    match self.smooth() {
                        Some(c) => c.factor(cos),
                        None => cos.max(0.0).powf(exponent as f64),
                    }
                }
            }
            _ => 1.0,
        }
    }

    /// The spot exponent (0 for lights other than spots).
    #[inline]
    pub fn spot_exponent(&self) -> f32 {
        match self.kind {
            LightKind::Spot { exponent, .. } => exponent,
            _ => 0.0,
        }
    }

    /// Where the light is: `Ok((position, spot exponent))` for point and spot lights (the exponent
    /// of a point light is 0 and unused), `Err(to_light)` for directional ones.
    #[inline]
    fn source(&self) -> Result<(Vec3A, f32), Vec3A> {
        match self.kind {
            LightKind::Directional { to_light } => Err(to_light),
            LightKind::Point { position } => Ok((position, 0.0)),
            LightKind::Spot {
                position, exponent, ..
            } => Ok((position, exponent)),
        }
    }

    /// The smooth cone of a glTF spot.
    #[inline]
    fn smooth(&self) -> Option<SmoothCone> {
        match self.kind {
            LightKind::Spot { smooth, .. } => smooth,
            _ => None,
        }
    }

    /// glTF's range window at distance `d`: clamp(1 − (d/range)⁴, 0, 1)², 1 without a range.
    #[inline]
    pub fn window(&self, d: f64) -> f64 {
        match self.range {
            None => 1.0,
            Some(r) => {
                let x = d / r;
                let x2 = x * x;
                let w = (1.0 - x2 * x2).clamp(0.0, 1.0);
                w * w
            }
        }
    }

    /// The spot axis widened to f64.
    #[inline]
    fn axis64(&self) -> DVec3 {
        match self.kind {
            LightKind::Spot { axis, .. } => axis.as_dvec3(),
            _ => DVec3::ZERO,
        }
    }

    /// The exact f64 spot axis ([`Light::exact`]), or the f32 one widened.
    #[inline]
    fn exact_axis(&self) -> DVec3 {
        match &self.exact {
            Some(e) => e.axis,
            None => self.axis64(),
        }
    }

    /// The f64 cosine of a spot's cutoff ([`Light::exact`]), or the f32 one widened.
    #[inline]
    fn exact_cos_cutoff(&self) -> f64 {
        match (&self.exact, self.kind) {
            (Some(e), _) => e.cos_cutoff,
            (None, LightKind::Spot { cos_cutoff, .. }) => cos_cutoff as f64,
            (None, _) => -1.0,
        }
    }

    /// Whether the light sends anything to a point where its factor spot·att is `spot_att`: the
    /// factor is non-zero and the light has a diffuse or a specular colour. Where it does not, the
    /// light leaves at most its ambient term, and no shadow ray is cast.
    #[inline]
    pub fn reaches(&self, spot_att: f64) -> bool {
        spot_att != 0.0 && (self.diffuse != Vec3A::ZERO || self.specular != Vec3A::ZERO)
    }

    /// 1/(c + l·d + q·d²) in f64 (with glTF's range window), or 0 where the denominator is 0 (only
    /// possible at d = 0 with c = 0).
    #[inline]
    fn attenuate64(&self, d: f64) -> f64 {
        let [c, l, q] = self.attenuation;
        if self.range.is_some() {
            let denom = c as f64 + d * (l as f64 + d * q as f64);
            return if denom > 0.0 {
                self.window(d) / denom
            } else {
                0.0
            };
        }
        if c == 1.0 && l == 0.0 && q == 0.0 {
            return 1.0;
        }
        let denom = c as f64 + d * (l as f64 + d * q as f64);
        if denom > 0.0 { 1.0 / denom } else { 0.0 }
    }

    /// A light that shines from a position without a cone (a point light, or a spot with cutoff
    /// 180): its f32 and f64 positions. For these [`Light::illuminate64`] is the direction and
    /// distance to that position with spot factor 1, so a batch of points can be lit without the
    /// per-kind `match`.
    #[inline]
    pub fn point_source(&self) -> Option<(Vec3A, DVec3)> {
        if self.range.is_some() {
            return None;
        }
        let position = match self.kind {
            LightKind::Directional { .. } => return None,
            LightKind::Spot { cone: true, .. } => return None,
            LightKind::Point { position } | LightKind::Spot { position, .. } => position,
        };
        let exact = match &self.exact {
            Some(e) => e.position,
            None => position.as_dvec3(),
        };
        Some((position, exact))
    }

    /// Whether the light has a diffuse or a specular colour (the light-only half of
    /// [`Light::reaches`]).
    #[inline]
    pub fn has_colour(&self) -> bool {
        self.diffuse != Vec3A::ZERO || self.specular != Vec3A::ZERO
    }

    /// The position in f64 (render coordinates) for lights that have one: where shadow rays aim.
    #[inline]
    pub fn position64(&self) -> Option<DVec3> {
        let p = self.position()?;
        Some(match &self.exact {
            Some(e) => e.position,
            None => p.as_dvec3(),
        })
    }

    /// World position for lights that have one.
    pub fn position(&self) -> Option<Vec3A> {
        match self.kind {
            LightKind::Directional { .. } => None,
            LightKind::Point { position } | LightKind::Spot { position, .. } => Some(position),
        }
    }
}

// From the description: which keys each kind takes, the checks, and the values cached for the equation.
impl Light {
    /// The light of a `[[light]]` table, in world coordinates; a headlight is a point light at `eye`.
    /// Errors name the key at fault.
    pub fn compile(desc: &LightDesc, eye: DVec3) -> Result<Light, String> {
        let kind_name = match desc.kind {
            LightKindDesc::Directional => "directional",
            LightKindDesc::Point => "point",
            LightKindDesc::Spot => "spot",
            LightKindDesc::Headlight => "headlight",
        };
        let allowed: &[&str] = match desc.kind {
            LightKindDesc::Directional => &["direction"],
            LightKindDesc::Point => &["position", "attenuation", "range"],
            LightKindDesc::Spot => &[
                "position",
                "direction",
                "attenuation",
                "spot_cutoff",
                "spot_exponent",
                "spot_inner_cutoff",
                "range",
            ],
            LightKindDesc::Headlight => &["attenuation"],
        };
        let present = [
            ("position", desc.position.is_some()),
            ("direction", desc.direction.is_some()),
            ("attenuation", desc.attenuation.is_some()),
            ("spot_cutoff", desc.spot_cutoff.is_some()),
            ("spot_exponent", desc.spot_exponent.is_some()),
            ("spot_inner_cutoff", desc.spot_inner_cutoff.is_some()),
            ("range", desc.range.is_some()),
        ];
        check_kind_keys(&present, allowed, kind_name)?;
        let need = |v: Option<Vec3Desc>, key: &str| {
            v.map(dvec3)
                .ok_or_else(|| format!("kind = \"{kind_name}\" needs `{key}`"))
        };
        let unit = |v: DVec3, key: &str| {
            v.try_normalize()
                .filter(|u| u.as_vec3a().try_normalize().is_some())
                .ok_or_else(|| format!("`{key}` must not be zero-length"))
        };
        let attenuation = match desc.attenuation {
            None => [1.0, 0.0, 0.0],
            Some(a) => {
                let a = [a[0].f32(), a[1].f32(), a[2].f32()];
                if a.iter().any(|&x| x < 0.0) || a.iter().all(|&x| x == 0.0) {
                    return Err(format!(
                        "attenuation [constant, linear, quadratic] must be ≥ 0 and not all 0, got {a:?}"
                    ));
                }
                a
            }
        };
        let range = match desc.range {
            None => None,
            Some(Finite(r)) if r > 0.0 => Some(r),
            Some(Finite(r)) => return Err(format!("range must be > 0, got {r}")),
        };
        let (kind, exact) = match desc.kind {
            LightKindDesc::Directional => {
                let to_light = -unit(need(desc.direction, "direction")?, "direction")?;
                (
                    LightKind::Directional {
                        to_light: to_light.as_vec3a(),
                    },
                    LightExact {
                        position: to_light,
                        ..LightExact::default()
                    },
                )
            }
            LightKindDesc::Point | LightKindDesc::Headlight => {
                let position = match desc.kind {
                    LightKindDesc::Point => need(desc.position, "position")?,
                    _ => eye,
                };
                (
                    LightKind::Point {
                        position: position.as_vec3a(),
                    },
                    LightExact {
                        position,
                        ..LightExact::default()
                    },
                )
            }
            LightKindDesc::Spot => {
                let cutoff_deg = desc.spot_cutoff.unwrap_or(Finite(180.0)).0;
                if !((cutoff_deg > 0.0 && cutoff_deg <= 90.0) || cutoff_deg == 180.0) {
                    return Err(format!(
                        "spot_cutoff must be in (0, 90] degrees or exactly 180, got {cutoff_deg}"
                    ));
                }
                let exponent = desc.spot_exponent.unwrap_or(Finite(0.0)).f32();
                if exponent < 0.0 {
                    return Err(format!("spot_exponent must be ≥ 0, got {exponent}"));
                }
                let smooth = match desc.spot_inner_cutoff {
                    None => None,
                    Some(Finite(inner)) => {
                        if desc.spot_exponent.is_some() {
                            return Err("spot_inner_cutoff (glTF's smooth falloff) and spot_exponent (GL's) exclude each other".into());
                        }
                        if cutoff_deg == 180.0 || !(inner >= 0.0 && inner < cutoff_deg) {
                            return Err(format!(
                                "spot_inner_cutoff must be in [0, spot_cutoff) degrees with spot_cutoff ≤ 90, got {inner} with spot_cutoff {cutoff_deg}"
                            ));
                        }
                        Some(SmoothCone::new(inner.to_radians(), cutoff_deg.to_radians()))
                    }
                };
                let position = need(desc.position, "position")?;
                let axis = unit(need(desc.direction, "direction")?, "direction")?;
                (
                    LightKind::Spot {
                        position: position.as_vec3a(),
                        axis: axis.as_vec3a(),
                        cos_cutoff: cutoff_deg.to_radians().cos() as f32,
                        exponent,
                        cone: cutoff_deg != 180.0,
                        smooth,
                    },
                    LightExact {
                        position,
                        axis,
                        cos_cutoff: cutoff_deg.to_radians().cos(),
                    },
                )
            }
        };
        Ok(Light {
            kind,
            ambient: desc.ambient.map(vec3a).unwrap_or(Vec3A::ZERO),
            diffuse: desc.diffuse.map(vec3a).unwrap_or(Vec3A::ONE),
            specular: desc.specular.map(vec3a).unwrap_or(Vec3A::ONE),
            attenuation,
            range,
            shadows: desc.shadows.unwrap_or(true),
            exact: Some(exact),
        })
    }

    /// Moves the light into render coordinates: its f64 position by `-origin`, then the f32 one
    /// rounded from it. Directions do not move.
    pub fn rebase(&mut self, origin: DVec3) {
        let Some(exact) = &mut self.exact else {
            return;
        };
        match &mut self.kind {
            LightKind::Directional { .. } => {}
            LightKind::Point { position } | LightKind::Spot { position, .. } => {
                exact.position -= origin;
                *position = exact.position.as_vec3a();
            }
        }
    }
}

/// Scene-wide lighting settings from `[lighting]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lighting {
    pub global_ambient: Vec3A,
    pub specular_model: SpecularModel,
    pub local_viewer: bool,
    pub two_sided: bool,
}
