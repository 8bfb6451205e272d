//! The per-pixel path's lanes: batches of [`LANES`] hits in SoA, and the loops over them (normals,
//! point lights and their terms, shadow-ray set-up; the primary rays' are in `primary_lanes.rs`),
//! written operation for operation as the term functions and without branches so that they
//! vectorise, compiled for the baseline, AVX2 and AVX-512 ([`Wide`], chosen once per render). IEEE
//! operations give the same bits in every lane width, so every choice gives the term functions'
//! bits (tests/lanes.rs holds them to each other).

use glam::{DVec3, Vec3A};

use crate::geometry::shadow_t_max;
use crate::scene::{BlockMut, Rays};
use crate::shading::{saturate1, to_f32_saturated};
use crate::util::cpu::Kernel;

/// Hits shaded together; their lanes' arithmetic is written so that the compiler
/// vectorises it (the same IEEE operations in the same order as the one-hit code, so the same bits).
pub(super) const LANES: usize = 32;

/// Rows x, y, z of [`LANES`] values.
pub(super) type Lanes3 = [[f32; LANES]; 3];

#[inline(always)]
pub(super) fn lane3(v: &Lanes3, j: usize) -> Vec3A {
    Vec3A::new(v[0][j], v[1][j], v[2][j])
}

/// Sets every lane of `v` to `x` (in place: a returned 384-byte array is copied by `memcpy`).
#[inline(always)]
pub(super) fn fill3(v: &mut Lanes3, x: Vec3A) {
    for (row, x) in v.iter_mut().zip(x.to_array()) {
        row.fill(x);
    }
}

#[inline(always)]
pub(super) fn set_lane3(v: &mut Lanes3, j: usize, x: Vec3A) {
    v[0][j] = x.x;
    v[1][j] = x.y;
    v[2][j] = x.z;
}

/// Up to [`LANES`] triangle hits as `Scene::triangle_point` gives them, with their rays.
#[derive(Clone, Copy, Default)]
pub(super) struct SurfLanes {
    pub(super) p: Lanes3,
    pub(super) p_error: Lanes3,
    pub(super) n_sum: Lanes3,
    pub(super) n_face: Lanes3,
    pub(super) ray_dir: Lanes3,
}

/// The normals of a batch's lanes, as `Scene::surface` and two-sided lighting make them, and
/// where two-sided lighting turned them (`back`).
#[derive(Default)]
pub(super) struct NormalLanes {
    pub(super) n_shade: Lanes3,
    pub(super) n_geom: Lanes3,
    pub(super) back: [bool; LANES],
}

impl NormalLanes {
    pub(super) fn n_shade(&self, j: usize) -> Vec3A {
        lane3(&self.n_shade, j)
    }

    pub(super) fn n_geom(&self, j: usize) -> Vec3A {
        lane3(&self.n_geom, j)
    }
}

/// A light at a position (point or spot, without a range window), as the lanes read it.
#[derive(Clone, Copy, Debug)]
pub(super) struct PointLight {
    pub(super) position64: DVec3,
    /// The largest coordinate of `position64` (where `shadow_t_max` ends the segments).
    pub(super) scale64: f64,
    /// [constant, linear, quadratic] widened.
    pub(super) attenuation: [f64; 3],
    /// Attenuation [1, 0, 0]: the factor is 1 without arithmetic.
    pub(super) unattenuated: bool,
    /// The render casts shadow rays for this light.
    pub(super) shadows: bool,
    /// `Light::has_colour`.
    pub(super) colour: bool,
    pub(super) terminator_fix: bool,
    /// A spot with a cone: its factor is applied after the lanes ([`apply_spot`]).
    pub(super) cone: bool,
}

/// One light at a batch's lanes: its unshadowed terms, what decides its class, and its shadow
/// rays (written into the tile's shadow [`Rays`](crate::scene::Rays)). Aligned to cache lines, as
/// are its rows, for the lanes' stores.
#[derive(Default)]
#[repr(align(64))]
pub(super) struct LightLanes {
    /// Point lights in lanes: spot·att (f64).
    pub(super) k: [f64; LANES],
    /// Point lights in lanes: (n·l · spot·att) rounded to f32, with n·l in f64.
    pub(super) diffuse_k: [f32; LANES],
    pub(super) n_dot_l64_positive: [bool; LANES],
    /// Point lights in lanes: the f64 unit vector toward the light and n·l, for the specular lobe.
    pub(super) l64: [[f64; LANES]; 3],
    pub(super) n_dot_l64: [f64; LANES],
    /// `shadows::classify`'s inputs: whether the light reaches the point, and n·l with the normal
    /// that decides "self".
    pub(super) reaches: [bool; LANES],
    pub(super) n_dot_l: [f32; LANES],
    /// A shadow ray is asked for (the light reaches the point and it does not face away).
    pub(super) ask: [bool; LANES],
    /// The shadow ray exists (the light does not sit on its origin); traced where asked for.
    pub(super) has_ray: [bool; LANES],
    /// Point lights in lanes: the shadow ray starts in the terminator band.
    pub(super) band: [bool; LANES],
    /// The unshadowed terms ka·La·(spot·att), kd·Ld·max(n·l, 0)·(spot·att) and the specular one
    /// (read only where `specular_on`; +0 where the light does not reach or the point faces away).
    pub(super) ambient: Lanes3,
    pub(super) diffuse: Lanes3,
    pub(super) specular: Lanes3,
    pub(super) specular_on: bool,
}

/// What a batch's pixel sums read besides its lights: emission and ambient (the global term, then
/// every light's added in light order), each hit's object, and with layers its point, shading
/// normal and viewer direction, with fog or layers its distance from the eye.
#[derive(Default)]
#[repr(align(64))]
pub(super) struct BatchTerms {
    pub(super) emission: Lanes3,
    pub(super) ambient: Lanes3,
    pub(super) object: [u32; LANES],
    /// With layers: the triangle within its mesh (−1 for spheres and planes) and the material,
    /// for the id layers.
    pub(super) primitive: [i32; LANES],
    pub(super) material: [u32; LANES],
    pub(super) p: Lanes3,
    /// The normal the point was shaded with (the face normal under flat shading): the `normal`
    /// layer; `n_shade` the shading normal, the illustration's shade.
    pub(super) n: Lanes3,
    pub(super) n_shade: Lanes3,
    pub(super) v: Lanes3,
    /// The distance from the eye (f64; only with fog or layers).
    pub(super) t: [f64; LANES],
}

/// A batch's material constants in lanes: for one light ka·La and kd·Ld.
#[derive(Default)]
#[repr(align(64))]
pub(super) struct MaterialLanes {
    pub(super) ka_la: Lanes3,
    pub(super) kd_ld: Lanes3,
}

/// Defines the `Wide` method `$name(self, args)` that runs `$f(args)` (an `#[inline(always)]`
/// function) compiled for the instruction set `self`: the baseline, or inside a function compiled
/// for AVX2 or AVX-512, so that `$f` inlined into it uses those instructions. The crate's one
/// generator of per-instruction-set copies of the integrator's lanes.
macro_rules! wide_fn {
    ($(#[$doc:meta])* $name:ident => $f:ident($($a:ident: $t:ty),* $(,)?)) => {
        $(#[$doc])*
        #[inline]
        pub(super) fn $name(self, $($a: $t),*) {
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2")]
            fn avx2($($a: $t),*) {
                $f($($a),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,avx512f,avx512bw,avx512vl,avx512dq")]
            fn avx512($($a: $t),*) {
                $f($($a),*)
            }
            match self {
                Wide::Base => $f($($a),*),
                // SAFETY: a `Wide::Avx2` or `Wide::Avx512` comes only from `Wide::for_kernel` of
                // a `Kernel` that `util::cpu` found this CPU able to run (AVX2; AVX-512F/BW/VL/DQ).
                #[cfg(target_arch = "x86_64")]
                Wide::Avx2 => unsafe { avx2($($a),*) },
                #[cfg(target_arch = "x86_64")]
                Wide::Avx512 => unsafe { avx512($($a),*) },
            }
        }
    };
}
pub(super) use wide_fn;

/// The instruction set the lanes are compiled for, chosen once per render to match the scene's ray
/// kernel ([`Wide::for_kernel`] of `Scene::kernel`; so `PHONGRT_KERNEL` and `Scene::set_kernel` pick both). Every choice
/// gives the same bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Wide {
    /// The target's baseline (SSE2 on x86_64; plain Rust elsewhere).
    Base,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Wide {
    pub(super) fn name(self) -> &'static str {
        match self {
            Wide::Base => "base",
            #[cfg(target_arch = "x86_64")]
            Wide::Avx2 => "avx2",
            #[cfg(target_arch = "x86_64")]
            Wide::Avx512 => "avx512",
        }
    }

    /// The sets this CPU can run, narrowest first (from the one CPU probe, [`Kernel::available_all`]).
    pub(super) fn available() -> Vec<Wide> {
        let mut v: Vec<Wide> = Kernel::available_all()
            .into_iter()
            .map(Wide::for_kernel)
            .collect();
        v.dedup();
        v
    }

    /// The set that matches the ray kernel `kernel` (the scene's, see `Scene::kernel`): the
    /// baseline for portable and SSE2, AVX2 for AVX2, AVX-512 for AVX-512.
    pub(super) fn for_kernel(kernel: Kernel) -> Wide {
        match kernel {
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => Wide::Avx2,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => Wide::Avx512,
            _ => Wide::Base,
        }
    }

    wide_fn!(
        /// [`point_terms`] compiled for this instruction set.
        point_terms => point_terms(m: &MaterialLanes, out: &mut LightLanes, ambient: &mut Lanes3)
    );

    wide_fn!(
        /// [`normal_lanes`] compiled for this instruction set.
        normal_lanes => normal_lanes(s: &SurfLanes, two_sided: bool, normals: &mut NormalLanes)
    );

    wide_fn!(
        /// [`point_light_lanes`] compiled for this instruction set.
        point_light_lanes => point_light_lanes(
            s: &SurfLanes,
            normals: &NormalLanes,
            pl: &PointLight,
            object: &[u32; LANES],
            out: &mut LightLanes,
            rays: BlockMut<'_>,
        )
    );
}

/// One point light's terms at every lane from its [`point_light_lanes`] values, as `eval_light64`
/// (without the specular lobe) makes them: ka·La·(spot·att) added to `ambient`, and the diffuse term
/// kd·Ld·(n·l · spot·att) into `out.ambient` and `out.diffuse`, each +0 where spot·att is 0 (the
/// diffuse also where n·l ≤ 0).
#[inline(always)]
pub(super) fn point_terms(m: &MaterialLanes, out: &mut LightLanes, ambient: &mut Lanes3) {
    for (c, ambient) in ambient.iter_mut().enumerate() {
        for (j, sum) in ambient.iter_mut().enumerate() {
            let on = out.k[j] != 0.0;
            // Saturated as `eval_light64` saturates them.
            let a = if on {
                saturate1(m.ka_la[c][j] * to_f32_saturated(out.k[j]))
            } else {
                0.0
            };
            *sum = saturate1(*sum + a);
            out.ambient[c][j] = a;
            let lit = on && out.n_dot_l64_positive[j];
            out.diffuse[c][j] = if lit {
                saturate1(m.kd_ld[c][j] * out.diffuse_k[j])
            } else {
                0.0
            };
        }
    }
}

/// `offset_ray_origin`'s rounding of one coordinate: `x.next_up()` where `o > 0`, `x.next_down()`
/// where `o < 0`, else `x` (o zero or NaN), as integer operations and one select so that it
/// vectorises: the same results for every input. Away from zero the bits step up by one, toward
/// zero down by one (o's sign bit, xor x's, says which); from ±0 to the smallest subnormal of o's
/// sign; NaN stays, and so does the infinity in the step's direction (stepping it would give a
/// NaN pattern, which no other finite or infinite x can reach).
#[inline(always)]
pub(super) fn next_float(x: f32, o: f32) -> f32 {
    let bits = x.to_bits();
    let o_bits = o.to_bits();
    // +1 where x and o have the same sign bit, else -1.
    let delta = ((((bits ^ o_bits) as i32) >> 31) | 1) as u32;
    let stepped = if bits & 0x7fff_ffff == 0 {
        (o_bits & 0x8000_0000) | 1
    } else {
        bits.wrapping_add(delta)
    };
    // `o.abs() > 0.0`: o neither zero nor NaN.
    let keep = !(o.abs() > 0.0) || x.is_nan() || f32::from_bits(stepped).is_nan();
    if keep { x } else { f32::from_bits(stepped) }
}

/// The normals of `Scene::surface` at a batch's triangle hits, turned toward the viewer as
/// two-sided lighting turns them (the geometric normal decides), written operation for operation
/// as there (glam's dot products are `(x·x' + y·y') + z·z'`), without branches, so that the loop
/// vectorises.
#[inline(always)]
pub(super) fn normal_lanes(s: &SurfLanes, two_sided: bool, normals: &mut NormalLanes) {
    for j in 0..LANES {
        let [sx, sy, sz] = [s.n_sum[0][j], s.n_sum[1][j], s.n_sum[2][j]];
        let [fx, fy, fz] = [s.n_face[0][j], s.n_face[1][j], s.n_face[2][j]];
        // `try_normalize().unwrap_or(n_face)`.
        let rcp = 1.0 / (sx * sx + sy * sy + sz * sz).sqrt();
        let ok = rcp.is_finite() && rcp > 0.0;
        let [nx, ny, nz] = if ok {
            [sx * rcp, sy * rcp, sz * rcp]
        } else {
            [fx, fy, fz]
        };
        // The geometric normal on the shading normal's side.
        let [gx, gy, gz] = if fx * nx + fy * ny + fz * nz < 0.0 {
            [-fx, -fy, -fz]
        } else {
            [fx, fy, fz]
        };
        // Two-sided lighting: both toward the viewer (the geometric normal decides).
        let [dx, dy, dz] = [s.ray_dir[0][j], s.ray_dir[1][j], s.ray_dir[2][j]];
        let back = two_sided && gx * dx + gy * dy + gz * dz > 0.0;
        let flip = |v: f32| if back { -v } else { v };
        normals.back[j] = back;
        [
            normals.n_shade[0][j],
            normals.n_shade[1][j],
            normals.n_shade[2][j],
        ] = [flip(nx), flip(ny), flip(nz)];
        [
            normals.n_geom[0][j],
            normals.n_geom[1][j],
            normals.n_geom[2][j],
        ] = [flip(gx), flip(gy), flip(gz)];
    }
}

/// A spot's cone at the first `n` lanes of [`point_light_lanes`]' values: its factor
/// (`spot(j)`, `Light::spot64`) times the attenuation, and what follows from spot·att (the
/// diffuse factor, the reach, whether a shadow ray is asked for), as `eval_light64` combines them.
#[inline(always)]
pub(super) fn apply_spot(
    pl: &PointLight,
    out: &mut LightLanes,
    n: usize,
    spot: impl Fn(usize) -> f64,
) {
    for j in 0..n {
        let k = spot(j) * out.k[j];
        out.k[j] = k;
        out.diffuse_k[j] = to_f32_saturated(out.n_dot_l64[j] * k);
        let reach = k != 0.0 && pl.colour;
        out.reaches[j] = reach;
        out.ask[j] = pl.shadows && reach && !(out.n_dot_l[j] <= 0.0);
    }
}

/// One light without a cone at every lane of a batch of triangle hits: what `Light::illuminate64`,
/// `eval_light64` (without the specular lobe), `shadows::classify`'s test and `shadow_query`
/// compute, written operation for operation as there, without branches, so that the loop
/// vectorises; the shadow rays into `rays`.
#[inline(always)]
pub(super) fn point_light_lanes(
    s: &SurfLanes,
    normals: &NormalLanes,
    pl: &PointLight,
    object: &[u32; LANES],
    out: &mut LightLanes,
    rays: BlockMut<'_>,
) {
    // The rows as separate references (each a parameter of its own, so known not to overlap):
    // stores through rows reached from one struct would otherwise need run-time overlap checks
    // before the loop vectorises.
    let LightLanes {
        k,
        diffuse_k,
        n_dot_l64_positive,
        l64: [l0, l1, l2],
        n_dot_l64,
        reaches,
        n_dot_l,
        ask,
        has_ray,
        band,
        ..
    } = out;
    let BlockMut {
        origin: [o0, o1, o2],
        dir: [d0, d1, d2],
        t_max,
        exits_of,
    } = rays;
    point_light_rows(
        s,
        normals,
        pl,
        k,
        diffuse_k,
        n_dot_l64_positive,
        l0,
        l1,
        l2,
        n_dot_l64,
        ask,
        has_ray,
        band,
        o0,
        o1,
        o2,
        d0,
        d1,
        d2,
        t_max,
    );
    // `classify`'s inputs, in a loop of their own (in the one above they stop it vectorising): the
    // reach, and the f32 cosine of the rounded l.
    for j in 0..LANES {
        reaches[j] = k[j] != 0.0 && pl.colour;
        let [lx, ly, lz] = [l0[j] as f32, l1[j] as f32, l2[j] as f32];
        let n = &normals.n_shade;
        n_dot_l[j] = n[0][j] * lx + n[1][j] * ly + n[2][j] * lz;
    }
    // Apart from the loop above: its rows of five element sizes are as many as it vectorises with.
    for j in 0..LANES {
        exits_of[j] = if band[j] { object[j] } else { Rays::NO_OBJECT };
    }
}

/// [`point_light_lanes`] with every row it writes a parameter of its own.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn point_light_rows(
    s: &SurfLanes,
    normals: &NormalLanes,
    pl: &PointLight,
    k: &mut [f64; LANES],
    diffuse_k: &mut [f32; LANES],
    n_dot_l64_positive: &mut [bool; LANES],
    l0: &mut [f64; LANES],
    l1: &mut [f64; LANES],
    l2: &mut [f64; LANES],
    cos64: &mut [f64; LANES],
    ask: &mut [bool; LANES],
    has_ray: &mut [bool; LANES],
    band: &mut [bool; LANES],
    o0: &mut [f32; LANES],
    o1: &mut [f32; LANES],
    o2: &mut [f32; LANES],
    d0: &mut [f32; LANES],
    d1: &mut [f32; LANES],
    d2: &mut [f32; LANES],
    t_max: &mut [f32; LANES],
) {
    let [c, lin, q] = pl.attenuation;
    for j in 0..LANES {
        let [px, py, pz] = [s.p[0][j], s.p[1][j], s.p[2][j]];
        // `illuminate64`: toward the light in f64 from the f64 point.
        let vx = pl.position64.x - px as f64;
        let vy = pl.position64.y - py as f64;
        let vz = pl.position64.z - pz as f64;
        let d = (vx * vx + vy * vy + vz * vz).sqrt();
        let inv = 1.0 / d;
        let [lx, ly, lz, d] = if d > 0.0 {
            [vx * inv, vy * inv, vz * inv, d]
        } else {
            [0.0; 4]
        };
        let denom = c + d * (lin + d * q);
        let att = if pl.unattenuated {
            1.0
        } else if denom > 0.0 {
            1.0 / denom
        } else {
            0.0
        };
        let kj = 1.0 * att;
        // `eval_light64`: n·l in f64 with the widened shading normal.
        let [nx, ny, nz] = [
            normals.n_shade[0][j],
            normals.n_shade[1][j],
            normals.n_shade[2][j],
        ];
        let n_dot_l64 = nx as f64 * lx + ny as f64 * ly + nz as f64 * lz;
        k[j] = kj;
        [l0[j], l1[j], l2[j]] = [lx, ly, lz];
        cos64[j] = n_dot_l64;
        diffuse_k[j] = to_f32_saturated(n_dot_l64 * kj);
        n_dot_l64_positive[j] = n_dot_l64 > 0.0;
        // `classify`'s inputs and test with the f32 cosine of the rounded l.
        let [lx, ly, lz] = [lx as f32, ly as f32, lz as f32];
        let cos = nx * lx + ny * ly + nz * lz;
        ask[j] = pl.shadows && kj != 0.0 && pl.colour && !(cos <= 0.0);
        // `shadow_query`: the band test, `offset_ray_origin`, then `shadow_ray`'s segment.
        let [gx, gy, gz] = [
            normals.n_geom[0][j],
            normals.n_geom[1][j],
            normals.n_geom[2][j],
        ];
        let g_dot_l = gx * lx + gy * ly + gz * lz;
        band[j] = pl.terminator_fix && g_dot_l <= 0.0;
        let [ex, ey, ez] = [s.p_error[0][j], s.p_error[1][j], s.p_error[2][j]];
        let off = gx.abs() * ex + gy.abs() * ey + gz.abs() * ez;
        // `l·n_geom` is `n_geom·l`: the same products, summed in the same order.
        let side = |v: f32| if g_dot_l < 0.0 { -(v * off) } else { v * off };
        let [ox, oy, oz] = [side(gx), side(gy), side(gz)];
        let [ax, ay, az] = [
            next_float(px + ox, ox),
            next_float(py + oy, oy),
            next_float(pz + oz, oz),
        ];
        // Toward the f64 light, ending `shadow_t_max` short of it.
        let [tx, ty, tz] = [
            pl.position64.x - ax as f64,
            pl.position64.y - ay as f64,
            pl.position64.z - az as f64,
        ];
        let dist = (tx * tx + ty * ty + tz * tz).sqrt();
        let end = shadow_t_max(dist, pl.scale64);
        has_ray[j] = end > 0.0;
        [o0[j], o1[j], o2[j]] = [ax, ay, az];
        [d0[j], d1[j], d2[j]] = [(tx / dist) as f32, (ty / dist) as f32, (tz / dist) as f32];
        t_max[j] = end as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::next_float;

    /// The select form agrees with `offset_ray_origin`'s rounding by the standard library on every
    /// kind of float, for offsets of both signs, both zeros and NaN: zeros of both signs,
    /// subnormals, the largest finite values, infinities, NaNs, and a sweep of bit patterns.
    #[test]
    fn next_float_matches_std() {
        let special = [
            0.0f32,
            -0.0,
            f32::from_bits(1),
            f32::from_bits(0x8000_0001),
            f32::MIN_POSITIVE,
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
            f32::from_bits(0x7f80_0001),
            f32::from_bits(0xff80_0001),
            1.0,
            -1.0,
        ];
        let offsets = [
            1e-3f32,
            -1e-3,
            0.0,
            -0.0,
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::from_bits(1),
            f32::from_bits(0x8000_0001),
        ];
        let reference = |x: f32, o: f32| {
            if o > 0.0 {
                x.next_up()
            } else if o < 0.0 {
                x.next_down()
            } else {
                x
            }
        };
        let sweep = (0..=u32::MAX).step_by(4099).map(f32::from_bits);
        for x in special.into_iter().chain(sweep) {
            for o in offsets {
                assert_eq!(
                    next_float(x, o).to_bits(),
                    reference(x, o).to_bits(),
                    "next_float({x:e}, {o:e})"
                );
            }
        }
    }
}
