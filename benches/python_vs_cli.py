"""The Python module against the command on a 1080p bench scene, side by side in one run:
alternating runs, the same threads, medians. Usage (from the repository root, with the module
installed and target/release/phongrt built):

    python benches/python_vs_cli.py [--scene scenes/bench/bunny-plane.toml] [--runs 7] [--threads 2]

Prints, per side: the render loop's time (the command's `render` figure; `stats["render_time"]`),
the whole call (Python: `Scene.render`, render plus handing the buffers to numpy; the command:
load, build, render and write in one process) and their ratios; then what `Scene.render` with only
a camera change costs against the first load and build.
"""

import argparse
import re
import statistics
import subprocess
import tempfile
import time

import phongrt

ap = argparse.ArgumentParser()
ap.add_argument("--scene", default="scenes/bench/bunny-plane.toml")
ap.add_argument("--runs", type=int, default=7)
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--bin", default="target/release/phongrt")
a = ap.parse_args()

tmp = tempfile.mkdtemp()
cli_render, cli_wall, py_render, py_call, py_oneshot = [], [], [], [], []
scene = phongrt.Scene(a.scene)
scene.render(threads=a.threads)  # warm-up
for i in range(a.runs):
    t0 = time.perf_counter()
    p = subprocess.run([a.bin, "render", a.scene, "--threads", str(a.threads), "-o", f"{tmp}/cli.exr"],
                       capture_output=True, text=True, check=True)
    cli_wall.append(time.perf_counter() - t0)
    cli_render.append(float(re.search(r"render ([0-9.]+) s", p.stderr).group(1)))
    t0 = time.perf_counter()
    img = scene.render(threads=a.threads)
    py_call.append(time.perf_counter() - t0)
    py_render.append(img.stats["render_time"])
    t0 = time.perf_counter()
    img = phongrt.render(a.scene, threads=a.threads)
    img.write_exr(f"{tmp}/py.exr")
    py_oneshot.append(time.perf_counter() - t0)
    del img

m = statistics.median
print(f"{a.scene}, {a.threads} threads, medians of {a.runs} alternating runs")
pairs = sorted(p / c for p, c in zip(py_render, cli_render))
print(f"render loop:  CLI {m(cli_render):.3f} s  Python {m(py_render):.3f} s  ratio {m(py_render) / m(cli_render):.3f}"
      f"  (run by run: median {m(pairs):.3f}, range {pairs[0]:.3f}-{pairs[-1]:.3f})")
print(f"Scene.render (render + numpy handover) {m(py_call):.3f} s  / CLI render {m(cli_render):.3f} s  ratio {m(py_call) / m(cli_render):.3f}")
print(f"whole job (load, build, render, write EXR): CLI process {m(cli_wall):.3f} s  Python phongrt.render+write_exr {m(py_oneshot):.3f} s  ratio {m(py_oneshot) / m(cli_wall):.3f}")

t0 = time.perf_counter()
s = phongrt.Scene(a.scene)
first = time.perf_counter() - t0
t0 = time.perf_counter()
img = s.render(set={"camera.eye": [0.3, 1.0, 3.1]}, threads=a.threads, samples=1)
cam = time.perf_counter() - t0
st = img.stats
print(f"Scene(...): {first:.3f} s (load {s.load_time:.3f} s, build {s.build_time:.3f} s)")
print(f"Scene.render(set camera.eye): {cam:.3f} s (compile {st['load_time']:.4f} s, build {st['build_time']:.4f} s, "
      f"render {st['render_time']:.3f} s, BVH reused: {st['bvh_reused']})")
