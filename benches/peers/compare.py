"""Whole-frame times of phongrt and Mitsuba 3 (llvm_ad_rgb, direct lighting) on the same scene.

Reads a phongrt bench scene (camera, one point light, diffuse materials, meshes with scale /
rotate / translate), builds the same scene for Mitsuba (perspective sensor, box-filtered hdrfilm,
smooth-shaded meshes, diffuse BSDFs, a point emitter of intensity pi * diffuse, the `direct`
integrator with one emitter sample and no BSDF sample), and alternates the two renderers: a Mitsuba
render (`mi.render` + `dr.eval`, after one untimed warm-up that includes its JIT) then a phongrt
process (its own `render N s` line, which excludes loading), N times per sample count. Prints
medians and the ratio phongrt / Mitsuba. Run through benches/peers/run.sh.

Cases (`--cases`), each against its Mitsuba counterpart:
  diffuse   the scene as it is, against Mitsuba's `diffuse` BSDFs;
  specular  the first material Blinn-Phong (ks 0.5, shininess 50, the light's specular colour its
            diffuse one), against `roughplastic` (GGX, alpha 0.1, diffuse_reflectance its kd) on the
            meshes of that material;
  layers    phongrt with `--aov depth,normal`, against Mitsuba's `aov` integrator
            (`dd.y:depth,nn:sh_normal`) around `direct`.
"""

import argparse
import gzip
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib

import drjit as dr
import mitsuba as mi
import numpy as np


# phongrt's arguments for each case (the same as benches/peers/cases.sh's).
CASE_ARGS = {
    "diffuse": [],
    "specular": ["--set", "material[0].specular=[0.5,0.5,0.5]", "--set", "material[0].shininess=50",
                 "--set", "light[0].specular=[19.0986,19.0986,19.0986]"],
    "layers": ["--aov", "depth,normal"],
}


def load_scene(path, spp, tmp, case="diffuse"):
    """The Mitsuba scene dict for the phongrt scene at `path`, rendering `spp` samples per pixel,
    for `case` (see the module's text)."""
    with open(path, "rb") as f:
        desc = tomllib.load(f)
    base = os.path.dirname(os.path.abspath(path))
    img, cam = desc["image"], desc["camera"]
    lights = desc.get("light", [])
    if len(lights) != 1 or lights[0]["kind"] != "point":
        sys.exit(f"{path}: the comparison needs exactly one point light")
    light = lights[0]
    if light.get("attenuation", [1, 0, 0]) != [0, 0, 1]:
        sys.exit(f"{path}: the comparison needs attenuation = [0, 0, 1] (physical 1/d^2 falloff)")
    materials = {m["name"]: m for m in desc.get("material", [])}
    scene = {
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0}
        if case != "layers"
        else {
            "type": "aov",
            "aovs": "dd.y:depth,nn:sh_normal",
            "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
        },
        "sensor": {
            "type": "perspective",
            "fov": cam["fov_y"],
            "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(
                origin=cam["eye"], target=cam["look_at"], up=cam.get("up", [0, 1, 0])
            ),
            "film": {
                "type": "hdrfilm",
                "width": img["width"],
                "height": img["height"],
                "rfilter": {"type": "box"},
                "pixel_format": "rgb",
            },
            "sampler": {"type": "independent", "sample_count": spp},
        },
        # OpenGL's diffuse term kd * Ld * cos / d^2 is a Lambertian BSDF (kd / pi) under a point
        # emitter of intensity pi * Ld.
        "light": {
            "type": "point",
            "position": light["position"],
            "intensity": {"type": "rgb", "value": [math.pi * c for c in light["diffuse"]]},
        },
    }
    for i, o in enumerate(desc.get("object", [])):
        if o["kind"] != "mesh":
            sys.exit(f"{path}: object[{i}]: only meshes are supported")
        obj = os.path.join(base, o["file"])
        if obj.endswith(".gz"):
            plain = os.path.join(tmp, f"object{i}.obj")
            with gzip.open(obj, "rb") as src, open(plain, "wb") as dst:
                dst.write(src.read())
            obj = plain
        s = o.get("scale", 1.0)
        s = [s, s, s] if isinstance(s, (int, float)) else s
        r = o.get("rotate", [0, 0, 0])
        xf = (
            mi.ScalarTransform4f()
            .translate(o.get("translate", [0, 0, 0]))
            .rotate([0, 0, 1], r[2])
            .rotate([0, 1, 0], r[1])
            .rotate([1, 0, 0], r[0])
            .scale(s)
        )
        kd = materials[o["material"]]["diffuse"] if "material" in o else [0.8, 0.8, 0.8]
        first = desc.get("material", [{}])[0].get("name")
        if case == "specular" and o.get("material") == first:
            bsdf = {"type": "roughplastic", "distribution": "ggx", "alpha": 0.1,
                    "diffuse_reflectance": {"type": "rgb", "value": kd}}
        else:
            bsdf = {"type": "diffuse", "reflectance": {"type": "rgb", "value": kd}}
        scene[f"object{i}"] = {
            "type": "obj",
            "filename": obj,
            "face_normals": False,
            "to_world": xf,
            "bsdf": bsdf,
        }
    return scene


def phongrt_toml(path, spp, tmp):
    """A copy of the scene with `samples = spp` and absolute mesh paths."""
    base = os.path.dirname(os.path.abspath(path))
    text = open(path).read()
    text = re.sub(r"(?m)^samples\s*=.*$", f"samples = {spp}", text)
    text = re.sub(
        r'(?m)^(file\s*=\s*")([^"/][^"]*)"',
        lambda m: m.group(1) + os.path.join(base, m.group(2)) + '"',
        text,
    )
    out = os.path.join(tmp, f"phongrt-{spp}.toml")
    with open(out, "w") as f:
        f.write(text)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--phongrt", required=True)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--spp", type=int, nargs="+", default=[1, 16])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--cases", nargs="+", default=["diffuse"], choices=sorted(CASE_ARGS))
    args = ap.parse_args()
    mi.set_variant("llvm_ad_rgb")
    dr.set_thread_count(args.threads)
    rows = []
    for path, case in [(p, c) for p in args.scenes for c in args.cases]:
        for spp in args.spp:
            with tempfile.TemporaryDirectory() as tmp:
                scene = mi.load_dict(load_scene(path, spp, tmp, case))
                toml = phongrt_toml(path, spp, tmp)
                dr.eval(mi.render(scene, spp=spp))  # warm-up: JIT compilation
                mts, pts = [], []
                for _ in range(args.runs):
                    t0 = time.perf_counter()
                    img = mi.render(scene, spp=spp)
                    dr.eval(img)
                    dr.sync_thread()
                    mts.append(time.perf_counter() - t0)
                    out = subprocess.run(
                        [args.phongrt, "render", toml, "-o", os.path.join(tmp, "p.exr"),
                         "--threads", str(args.threads)] + CASE_ARGS[case],
                        capture_output=True, text=True, check=True,
                    )
                    m = re.search(r"render ([0-9.]+) s", out.stderr + out.stdout)
                    pts.append(float(m.group(1)))
                mt, pt = statistics.median(mts), statistics.median(pts)
                name = os.path.splitext(os.path.basename(path))[0]
                name = name if case == "diffuse" else f"{name} {case}"
                rows.append((name, spp, pt, mt))
                # The same picture? Mean RGB of both images (they differ only by sampling noise).
                mean_m = np.array(img)[..., :3].mean(axis=(0, 1))
                exr = np.array(mi.Bitmap(os.path.join(tmp, "p.exr")))
                mean_p = exr[..., :3].mean(axis=(0, 1))
                print(f"{name} {spp} spp: phongrt {pt:.3f} s {['%.3f' % x for x in pts]}, "
                      f"Mitsuba {mt:.3f} s {['%.3f' % x for x in mts]}; mean RGB phongrt "
                      f"{np.round(mean_p, 4)}, Mitsuba {np.round(mean_m, 4)}", flush=True)
    print(f"\n{args.threads} threads, medians of {args.runs} alternating runs (whole frame, no loading)")
    print("| scene | spp | phongrt | Mitsuba 3 llvm | phongrt / Mitsuba |")
    print("|---|---|---|---|---|")
    for name, spp, pt, mt in rows:
        print(f"| {name} | {spp} | {pt:.3f} s | {mt:.3f} s | {pt / mt:.2f} |")


if __name__ == "__main__":
    main()
