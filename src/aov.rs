//! Extra EXR layers (AOVs): a closed set, each with its channel names declared once.
//!
//! ```toml
//! [image]
//! aovs = ["diffuse", "specular", "depth", "light0", "light0.shadow"]   # or: --aov diffuse,depth
//! ```
//!
//! | name | channels | content |
//! |---|---|---|
//! | `emission` | `emission.R/G/B` | ke |
//! | `ambient` | `ambient.R/G/B` | ka·Lag + Σ spot·att·ka·La |
//! | `diffuse` | `diffuse.R/G/B` | Σ spot·att·V·kd·Ld·max(n·l, 0) |
//! | `specular` | `specular.R/G/B` | Σ spot·att·V·ks·Ls·S |
//! | `fog` | `fog.R/G/B` | (1 − f)·fog colour; the other radiance layers are multiplied by f |
//! | `normal` | `normal.X/Y/Z` | the normal the point was shaded with (a flat-shaded mesh's face normal, else the shading normal), world space, facing the viewer (mean over covered samples, renormalised) |
//! | `depth` | `depth.Z` | distance along the primary ray to the nearest sample's hit; 0 where nothing was hit |
//! | `position` | `position.X/Y/Z` | world position of that nearest hit; 0 where nothing was hit |
//! | `object` | `object.id` | index of the object at that nearest hit, −1 where nothing was hit |
//! | `primitive` | `primitive.id` | at that nearest hit: the triangle's index within its mesh, −1 for spheres, planes and where nothing was hit |
//! | `material` | `material.id` | the material index at that nearest hit (0 is GL's default), −1 where nothing was hit |
//! | `light<i>` | `light<i>.R/G/B` | light i's contribution: spot·att·(ka·La + V·(diffuse + specular)) |
//! | `light<i>.shadow` | `light<i>.shadow` | the class: 0 lit, 1 self, 2 cast, 3 none (majority of samples; ties go to the lower code; 3 where nothing was hit) |
//! | `light<i>.visibility` | `light<i>.visibility` | fraction of the pixel's covered samples that light i reaches (class lit) |
//! | `light<i>.occluder` | `light<i>.occluder` | index of the object casting the shadow (the most frequent among the cast samples), −1 where none |
//! | `light<i>.unshadowed` | `light<i>.unshadowed.R/G/B` | light i's contribution as if nothing blocked it: spot·att·(ka·La + diffuse + specular) |
//! | `light<i>.ambient` | `light<i>.ambient.R/G/B` | light i's ambient share spot·att·ka·La (what a blocked light still gives) |
//!
//! emission + ambient + diffuse + specular (+ fog) add up to the beauty image (R, G, B), pixel by pixel.
//! Geometric layers (normal, depth, position, shadow, visibility, occluder) are never fogged or
//! weighted like colour.
//!
//! Here too: the names parsed in one place ([`Aov::parse_list`]), where each layer's channels sit in a
//! pixel's interleaved layer samples ([`Layout`]), and a pixel's sums over its samples written out as
//! those channels ([`LayerSums`]).

use glam::{DVec3, Vec3A};

use crate::shading::Terms;
use crate::shadows::ShadowClass;

/// One requested layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Aov {
    Emission,
    Ambient,
    Diffuse,
    Specular,
    Fog,
    Normal,
    Depth,
    Position,
    Object,
    Primitive,
    Material,
    Light(u32),
    LightShadow(u32),
    LightVisibility(u32),
    LightOccluder(u32),
    LightUnshadowed(u32),
    LightAmbient(u32),
}

impl Aov {
    /// Parses a layer name; `lights` is the scene's light count.
    pub fn parse(name: &str, lights: usize) -> Result<Aov, String> {
        let simple = match name {
            "emission" => Some(Aov::Emission),
            "ambient" => Some(Aov::Ambient),
            "diffuse" => Some(Aov::Diffuse),
            "specular" => Some(Aov::Specular),
            "fog" => Some(Aov::Fog),
            "normal" => Some(Aov::Normal),
            "depth" => Some(Aov::Depth),
            "position" => Some(Aov::Position),
            "object" => Some(Aov::Object),
            "primitive" => Some(Aov::Primitive),
            "material" => Some(Aov::Material),
            _ => None,
        };
        if let Some(a) = simple {
            return Ok(a);
        }
        let unknown = || {
            format!(
                "unknown layer '{name}'; known: emission, ambient, diffuse, specular, fog, normal, depth, position, \
                 object, primitive, material, light<i>, light<i>.shadow, light<i>.visibility, light<i>.occluder, \
                 light<i>.unshadowed, light<i>.ambient"
            )
        };
        let rest = name.strip_prefix("light").ok_or_else(unknown)?;
        let (index, suffix) = match rest.split_once('.') {
            Some((i, s)) => (i, Some(s)),
            None => (rest, None),
        };
        if index.is_empty()
            || !index.bytes().all(|b| b.is_ascii_digit())
            || (index.len() > 1 && index.starts_with('0'))
        {
            return Err(unknown());
        }
        let i: u32 = index.parse().map_err(|_| unknown())?;
        if i as usize >= lights {
            return Err(format!(
                "layer '{name}': the scene has {lights} light(s), numbered from 0"
            ));
        }
        match suffix {
            None => Ok(Aov::Light(i)),
            Some("shadow") => Ok(Aov::LightShadow(i)),
            Some("visibility") => Ok(Aov::LightVisibility(i)),
            Some("occluder") => Ok(Aov::LightOccluder(i)),
            Some("unshadowed") => Ok(Aov::LightUnshadowed(i)),
            Some("ambient") => Ok(Aov::LightAmbient(i)),
            Some(_) => Err(unknown()),
        }
    }

    /// The EXR channel names of this layer, in the order the render loop fills them.
    pub fn channels(&self) -> Vec<String> {
        let rgb = |layer: &str| {
            vec![
                format!("{layer}.R"),
                format!("{layer}.G"),
                format!("{layer}.B"),
            ]
        };
        let xyz = |layer: &str| {
            vec![
                format!("{layer}.X"),
                format!("{layer}.Y"),
                format!("{layer}.Z"),
            ]
        };
        match *self {
            Aov::Emission => rgb("emission"),
            Aov::Ambient => rgb("ambient"),
            Aov::Diffuse => rgb("diffuse"),
            Aov::Specular => rgb("specular"),
            Aov::Fog => rgb("fog"),
            Aov::Normal => xyz("normal"),
            Aov::Depth => vec!["depth.Z".into()],
            Aov::Position => xyz("position"),
            Aov::Object => vec!["object.id".into()],
            Aov::Primitive => vec!["primitive.id".into()],
            Aov::Material => vec!["material.id".into()],
            Aov::Light(i) => rgb(&format!("light{i}")),
            Aov::LightShadow(i) => vec![format!("light{i}.shadow")],
            Aov::LightVisibility(i) => vec![format!("light{i}.visibility")],
            Aov::LightOccluder(i) => vec![format!("light{i}.occluder")],
            Aov::LightUnshadowed(i) => rgb(&format!("light{i}.unshadowed")),
            Aov::LightAmbient(i) => rgb(&format!("light{i}.ambient")),
        }
    }

    /// The layer's name as `--aov` takes it (`normal`, `light1.shadow`).
    pub fn name(&self) -> String {
        match *self {
            Aov::Emission => "emission".into(),
            Aov::Ambient => "ambient".into(),
            Aov::Diffuse => "diffuse".into(),
            Aov::Specular => "specular".into(),
            Aov::Fog => "fog".into(),
            Aov::Normal => "normal".into(),
            Aov::Depth => "depth".into(),
            Aov::Position => "position".into(),
            Aov::Object => "object".into(),
            Aov::Primitive => "primitive".into(),
            Aov::Material => "material".into(),
            Aov::Light(i) => format!("light{i}"),
            Aov::LightShadow(i) => format!("light{i}.shadow"),
            Aov::LightVisibility(i) => format!("light{i}.visibility"),
            Aov::LightOccluder(i) => format!("light{i}.occluder"),
            Aov::LightUnshadowed(i) => format!("light{i}.unshadowed"),
            Aov::LightAmbient(i) => format!("light{i}.ambient"),
        }
    }

    /// Parses a list of names (from `[image] aovs` and `--aov a,b`), dropping repeats, in a fixed order.
    pub fn parse_list<'a>(
        names: impl IntoIterator<Item = &'a str>,
        lights: usize,
    ) -> Result<Vec<Aov>, String> {
        let mut out = Vec::new();
        for n in names {
            for part in n.split(',').map(str::trim).filter(|p| !p.is_empty()) {
                out.push(Aov::parse(part, lights)?);
            }
        }
        out.sort();
        out.dedup();
        Ok(out)
    }
}

/// Where each requested layer's channels sit in a pixel's interleaved layer samples.
#[derive(Clone, Debug, Default)]
pub struct Layout {
    pub aovs: Vec<(Aov, usize)>,
    pub names: Vec<String>,
    pub channels: usize,
    /// Some layer needs per-light results.
    pub per_light: bool,
}

impl Layout {
    pub fn new(aovs: &[Aov]) -> Layout {
        let mut l = Layout::default();
        for &a in aovs {
            l.aovs.push((a, l.channels));
            let names = a.channels();
            l.channels += names.len();
            l.names.extend(names);
            l.per_light |= matches!(
                a,
                Aov::Light(_)
                    | Aov::LightShadow(_)
                    | Aov::LightVisibility(_)
                    | Aov::LightOccluder(_)
                    | Aov::LightUnshadowed(_)
                    | Aov::LightAmbient(_)
            );
        }
        l
    }
}

/// What a sample hit, for the id layers: the object, the triangle within its mesh (−1 for spheres
/// and planes), the material.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HitIds {
    pub object: u32,
    pub primitive: i32,
    pub material: u32,
}

/// One pixel's layer values summed over its samples, in sample order, then written out by
/// [`LayerSums::write`]. Colour sums are fogged (each sample's terms times its fog factor f).
pub struct LayerSums {
    terms: Terms,
    fog: Vec3A,
    normal: Vec3A,
    /// (t, p, ids) of the nearest hit.
    nearest: Option<(f32, Vec3A, HitIds)>,
    /// Per light: samples per shadow class, the fogged contribution (as rendered, as if unshadowed,
    /// and its ambient share), the cast samples' occluders.
    class_counts: Vec<[u32; 4]>,
    contributions: Vec<Vec3A>,
    unshadowed: Vec<Vec3A>,
    ambients: Vec<Vec3A>,
    occluders: Vec<Vec<u32>>,
}

impl LayerSums {
    pub fn new(lights: usize) -> LayerSums {
        LayerSums {
            terms: Terms::default(),
            fog: Vec3A::ZERO,
            normal: Vec3A::ZERO,
            nearest: None,
            class_counts: vec![[0; 4]; lights],
            contributions: vec![Vec3A::ZERO; lights],
            unshadowed: vec![Vec3A::ZERO; lights],
            ambients: vec![Vec3A::ZERO; lights],
            occluders: vec![Vec::new(); lights],
        }
    }

    /// Empties the sums for the next pixel.
    #[inline]
    pub fn clear(&mut self) {
        self.terms = Terms::default();
        self.fog = Vec3A::ZERO;
        self.normal = Vec3A::ZERO;
        self.nearest = None;
        for i in 0..self.class_counts.len() {
            self.class_counts[i] = [0; 4];
            self.contributions[i] = Vec3A::ZERO;
            self.unshadowed[i] = Vec3A::ZERO;
            self.ambients[i] = Vec3A::ZERO;
            self.occluders[i].clear();
        }
    }

    /// A sample that hit nothing: the background's share `emission` (fogged) and the fog's `fog`.
    #[inline]
    pub fn add_miss(&mut self, emission: Vec3A, fog: Vec3A) {
        self.terms.emission += emission;
        self.fog += fog;
    }

    /// A sample that hit `ids` at distance `t`, point `p` with normal `n`: its unfogged `terms`, fog
    /// factor `f` and fog share `fog`.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub fn add_hit(
        &mut self,
        terms: &Terms,
        f: f32,
        fog: Vec3A,
        t: f32,
        p: Vec3A,
        n: Vec3A,
        ids: HitIds,
    ) {
        self.terms.emission += terms.emission * f;
        self.terms.ambient += terms.ambient * f;
        self.terms.diffuse += terms.diffuse * f;
        self.terms.specular += terms.specular * f;
        self.fog += fog;
        self.normal += n;
        if self.nearest.is_none_or(|(t_near, _, _)| t < t_near) {
            self.nearest = Some((t, p, ids));
        }
    }

    /// Light `i` at a sample that hit: its class, fogged contribution (as rendered, as if
    /// unshadowed, its ambient share) and occluder.
    #[inline]
    pub fn add_light(
        &mut self,
        i: usize,
        class: ShadowClass,
        [contribution, unshadowed, ambient]: [Vec3A; 3],
        occluder: Option<u32>,
    ) {
        self.class_counts[i][class as usize] += 1;
        self.contributions[i] += contribution;
        self.unshadowed[i] += unshadowed;
        self.ambients[i] += ambient;
        if let Some(o) = occluder {
            self.occluders[i].push(o);
        }
    }

    /// The layers of `layout` into `out`: colour sums times `inv` (1/samples), `covered` of the
    /// samples hit, positions moved back to world coordinates by `origin`.
    pub fn write(
        &mut self,
        layout: &Layout,
        out: &mut [f32],
        inv: f32,
        covered: u32,
        origin: DVec3,
    ) {
        let put3 = |out: &mut [f32], at: usize, v: Vec3A| {
            out[at..at + 3].copy_from_slice(&[v.x, v.y, v.z])
        };
        for &(aov, at) in &layout.aovs {
            match aov {
                Aov::Emission => put3(out, at, self.terms.emission * inv),
                Aov::Ambient => put3(out, at, self.terms.ambient * inv),
                Aov::Diffuse => put3(out, at, self.terms.diffuse * inv),
                Aov::Specular => put3(out, at, self.terms.specular * inv),
                Aov::Fog => put3(out, at, self.fog * inv),
                Aov::Normal => put3(out, at, self.normal.normalize_or_zero()),
                Aov::Depth => out[at] = self.nearest.map_or(0.0, |(t, _, _)| t),
                Aov::Position => put3(
                    out,
                    at,
                    self.nearest
                        .map_or(Vec3A::ZERO, |(_, p, _)| (p.as_dvec3() + origin).as_vec3a()),
                ),
                Aov::Object => out[at] = self.nearest.map_or(-1.0, |(_, _, h)| h.object as f32),
                Aov::Primitive => {
                    out[at] = self.nearest.map_or(-1.0, |(_, _, h)| h.primitive as f32)
                }
                Aov::Material => out[at] = self.nearest.map_or(-1.0, |(_, _, h)| h.material as f32),
                Aov::Light(i) => put3(out, at, self.contributions[i as usize] * inv),
                Aov::LightShadow(i) => {
                    out[at] = if covered == 0 {
                        ShadowClass::None.code()
                    } else {
                        majority(&self.class_counts[i as usize]).code()
                    }
                }
                Aov::LightVisibility(i) => {
                    out[at] = if covered == 0 {
                        0.0
                    } else {
                        self.class_counts[i as usize][0] as f32 / covered as f32
                    }
                }
                Aov::LightOccluder(i) => {
                    out[at] =
                        most_frequent(&mut self.occluders[i as usize]).map_or(-1.0, |o| o as f32)
                }
                Aov::LightUnshadowed(i) => put3(out, at, self.unshadowed[i as usize] * inv),
                Aov::LightAmbient(i) => put3(out, at, self.ambients[i as usize] * inv),
            }
        }
    }
}

/// The class with the most samples; ties go to the lower code.
fn majority(counts: &[u32; 4]) -> ShadowClass {
    let mut best = 0;
    for c in 1..4 {
        if counts[c] > counts[best] {
            best = c;
        }
    }
    ShadowClass::ALL[best]
}

/// The most frequent value (ties: the smallest), or `None` for an empty list.
fn most_frequent(v: &mut [u32]) -> Option<u32> {
    v.sort_unstable();
    let mut best: Option<(u32, usize)> = None;
    for run in v.chunk_by(|a, b| a == b) {
        if best.is_none_or(|(_, n)| run.len() > n) {
            best = Some((run[0], run.len()));
        }
    }
    best.map(|(x, _)| x)
}
