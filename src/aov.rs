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
//! | `normal` | `normal.X/Y/Z` | the shading normal, world space, facing the viewer (mean over covered samples, renormalised) |
//! | `depth` | `depth.Z` | distance along the primary ray to the nearest sample's hit; 0 where nothing was hit |
//! | `position` | `position.X/Y/Z` | world position of that nearest hit; 0 where nothing was hit |
//! | `light<i>` | `light<i>.R/G/B` | light i's contribution: spot·att·(ka·La + V·(diffuse + specular)) |
//! | `light<i>.shadow` | `light<i>.shadow` | the class: 0 lit, 1 self, 2 cast, 3 none (majority of samples; ties go to the lower code; 3 where nothing was hit) |
//! | `light<i>.visibility` | `light<i>.visibility` | fraction of the pixel's covered samples that light i reaches (class lit) |
//! | `light<i>.occluder` | `light<i>.occluder` | index of the object casting the shadow (the most frequent among the cast samples), −1 where none |
//!
//! emission + ambient + diffuse + specular (+ fog) add up to the beauty image (R, G, B), pixel by pixel.
//! Geometric layers (normal, depth, position, shadow, visibility, occluder) are never fogged or
//! weighted like colour.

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
    Light(u32),
    LightShadow(u32),
    LightVisibility(u32),
    LightOccluder(u32),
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
            _ => None,
        };
        if let Some(a) = simple {
            return Ok(a);
        }
        let unknown = || {
            format!(
                "unknown layer '{name}'; known: emission, ambient, diffuse, specular, fog, normal, depth, position, \
                 light<i>, light<i>.shadow, light<i>.visibility, light<i>.occluder"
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
            Aov::Light(i) => rgb(&format!("light{i}")),
            Aov::LightShadow(i) => vec![format!("light{i}.shadow")],
            Aov::LightVisibility(i) => vec![format!("light{i}.visibility")],
            Aov::LightOccluder(i) => vec![format!("light{i}.occluder")],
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
