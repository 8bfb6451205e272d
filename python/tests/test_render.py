"""The module's images against the command line's EXRs, bit for bit; overrides; BVH reuse; errors;
threads; Ctrl-C; memory and speed over 1,000 renders."""

import json
import os
import resource
import signal
import threading
import time

import numpy as np
import pytest

import phongrt
from conftest import bits, cli

LAYERS = ["depth", "normal", "diffuse", "specular", "light0", "light0.shadow", "light0.occluder",
          "light0.visibility", "object"]


def test_readme_command_prints_the_shape():
    img = phongrt.render("scenes/spot_30.toml", size=(64, 48))
    assert img.rgb.shape == (48, 64, 3)
    assert img.rgb.dtype == np.float32
    assert img.stats["width"] == 64 and img.stats["height"] == 48 and img.stats["samples"] == 4


def test_arrays_own_the_renderer_s_buffers():
    img = phongrt.render("scenes/shadows_cast_self.toml", size=(32, 24), aovs=["depth", "normal"])
    # rgba holds the film's buffer (numpy does not own it: a Rust container is its base); rgb and
    # alpha are views of it; the layers are views of one buffer.
    assert not img.rgba.flags["OWNDATA"] and img.rgba.base is not None
    assert np.shares_memory(img.rgb, img.rgba) and np.shares_memory(img.alpha, img.rgba)
    assert np.shares_memory(img.layers["depth"], img.layer_data)
    assert np.shares_memory(img.layers["normal"], img.layer_data)
    assert img.layers["depth"].shape == (24, 32) and img.layers["normal"].shape == (24, 32, 3)


def test_beauty_and_layers_equal_the_cli_exr_bit_for_bit(tmp_path):
    out = tmp_path / "cli.exr"
    cli("render", "scenes/shadows_cast_self.toml", "--size", "80x60", "--aov", ",".join(LAYERS),
        "-o", out)
    channels, header = phongrt.read_exr(out)
    img = phongrt.render("scenes/shadows_cast_self.toml", size=(80, 60), aovs=LAYERS)
    for i, c in enumerate("RGBA"):
        assert np.array_equal(bits(img.rgba[:, :, i]), bits(channels[c])), c
    # Every layer channel, in the file's names.
    assert sorted(img.channels) == sorted(k for k in channels if k not in "RGBA")
    for k, name in enumerate(img.channels):
        assert np.array_equal(bits(img.layer_data[:, :, k]), bits(channels[name])), name
    # The layers by name: normal.X/Y/Z, the shadow classes and occluders as integers.
    assert np.array_equal(bits(img.layers["normal"][:, :, 1]), bits(channels["normal.Y"]))
    assert np.array_equal(img.layers["depth"], channels["depth.Z"])
    shadow = img.layers["light0.shadow"]
    assert shadow.dtype == np.uint8 and np.array_equal(shadow, channels["light0.shadow"].astype(np.uint8))
    assert set(np.unique(shadow)) <= {0, 1, 2, 3} and {0, 1, 2} <= set(np.unique(shadow))
    occ = img.layers["light0.occluder"]
    assert occ.dtype == np.int32 and np.array_equal(occ, channels["light0.occluder"].astype(np.int32))
    # A pixel whose samples are mostly in a cast shadow names its occluder (the torus, object 2, or
    # the sphere, object 1); lit pixels with no cast sample name none.
    assert np.all(occ[shadow == 2] >= 0) and set(np.unique(occ[shadow == 2])) <= {1, 2}
    assert np.all(occ[(shadow == 0) & (img.layers["light0.visibility"] == 1)] == -1)
    obj = img.layers["object"]
    assert obj.dtype == np.int32 and {0, 1, 2} <= set(np.unique(obj)) <= {-1, 0, 1, 2}
    # The file write_exr writes is the command's, byte for byte.
    mine = tmp_path / "py.exr"
    img.write_exr(mine)
    assert mine.read_bytes() == out.read_bytes()
    assert header["phongrt.scene"] == "scenes/shadows_cast_self.toml"


def test_a_gltf_scene_equals_the_cli_exr_and_reuses_its_bvh(tmp_path):
    """A glTF file is a scene here too: the same file as the command's, and a camera override on a
    loaded glTF scene reuses its BVHs and equals a fresh render."""
    scene = "tests/data/gltf/scene.gltf"
    out = tmp_path / "cli.exr"
    cli("render", scene, "--size", "48x36", "--aov", "depth,normal", "-o", out)
    img = phongrt.render(scene, size=(48, 36), aovs=("depth", "normal"))
    mine = tmp_path / "py.exr"
    img.write_exr(mine)
    assert mine.read_bytes() == out.read_bytes()
    channels, header = phongrt.read_exr(out)
    assert np.array_equal(bits(img.rgba[:, :, 0]), bits(channels["R"]))
    assert header["phongrt.source"].endswith("scene.gltf")
    # Covered pixels exist, so the comparison says something.
    assert (img.rgba[:, :, 3] > 0).sum() > 100
    loaded = phongrt.Scene(scene)
    fresh = phongrt.render(scene, size=(48, 36), set={"camera.fov_y": 50})
    again = loaded.render(size=(48, 36), set={"camera.fov_y": 50})
    assert again.stats["bvh_reused"]
    assert np.array_equal(bits(again.rgba), bits(fresh.rgba))


def test_write_exr_is_the_cli_file_with_overrides(tmp_path):
    out = tmp_path / "cli.exr"
    cli("render", "scenes/spot_30.toml", "--size", "64x48", "--samples", "2", "--set",
        "light[0].spot_cutoff=15", "-o", out)
    img = phongrt.render("scenes/spot_30.toml", size=(64, 48), samples=2,
                         set={"light[0].spot_cutoff": 15})
    mine = tmp_path / "py.exr"
    img.write_exr(mine)
    assert mine.read_bytes() == out.read_bytes()
    assert img.header["phongrt.overrides"] == "image.width=64 image.height=48 image.samples=2 light[0].spot_cutoff=15"


def test_scene_overrides_reuse_the_bvh_and_equal_fresh_renders():
    scene = phongrt.Scene("scenes/shadows_cast_self.toml", size=(48, 36))
    assert scene.triangles > 0 and scene.build_time > 0
    first = scene.render()
    assert first.stats["bvh_reused"] is False and first.stats["build_time"] == scene.build_time
    second = scene.render()
    assert second.stats["bvh_reused"] is True and second.stats["build_time"] == 0.0
    assert np.array_equal(bits(second.rgba), bits(first.rgba))
    cases = [
        {"camera.eye": [1.0, 3.0, 9.0]},
        {"light[0].diffuse": [0.2, 0.9, 0.3]},
        {"material[0].diffuse": [0.1, 0.2, 0.9]},
        {"lighting.global_ambient": [0.3, 0.1, 0.1], "image.shading": "flat"},
    ]
    plain = scene.render(size=(40, 30), samples=2)
    for change in cases:
        again = scene.render(set=change, size=(40, 30), samples=2)
        assert again.stats["bvh_reused"] is True, change
        assert again.stats["build_time"] == 0.0
        fresh = phongrt.render("scenes/shadows_cast_self.toml", set=change, size=(40, 30), samples=2)
        assert fresh.stats["build_time"] > 0
        assert np.array_equal(bits(again.rgba), bits(fresh.rgba)), change
        assert not np.array_equal(again.rgba, plain.rgba), change
    # Moving an object is a new BVH, and still the fresh render's image.
    moved = scene.render(set={"object[2].translate": [0.5, 0.0, 0.0]})
    assert moved.stats["bvh_reused"] is False
    fresh = phongrt.render("scenes/shadows_cast_self.toml", size=(48, 36),
                           set={"object[2].translate": [0.5, 0.0, 0.0]})
    assert np.array_equal(bits(moved.rgba), bits(fresh.rgba))


def test_scene_from_toml_text_renders_as_the_file():
    text = open("scenes/spot_30.toml").read()
    a = phongrt.Scene(text).render(size=(32, 24))
    b = phongrt.render("scenes/spot_30.toml", size=(32, 24))
    assert np.array_equal(bits(a.rgba), bits(b.rgba))
    assert phongrt.Scene(text).path == "<string>"


def test_explain_is_the_cli_json():
    _, out, _ = cli("explain", "scenes/shadows_cast_self.toml", "--pixel", "500,250", "--json")
    scene = phongrt.Scene("scenes/shadows_cast_self.toml")
    got = scene.explain(500, 250)
    assert got == json.loads(out)
    assert got["lights"][0]["shadow"] == "cast" and got["lights"][0]["occluder"] == 2
    _, out, _ = cli("explain", "scenes/spot_30.toml", "--pixel", "10,20", "--json", "--size", "64x48",
                    "--set", "light[0].spot_cutoff=15")
    got = phongrt.Scene("scenes/spot_30.toml").explain(10, 20, size=(64, 48),
                                                       set="light[0].spot_cutoff=15")
    assert got == json.loads(out)


def cli_error(*args):
    code, _, err = cli(*args, check=False)
    assert code == 2
    return err.strip().removeprefix("phongrt: error: ")


def test_errors_carry_file_line_and_key():
    with pytest.raises(phongrt.SceneError) as e:
        phongrt.render("scenes/point.toml", set="camera.fov_y=500")
    assert isinstance(e.value, ValueError)
    assert e.value.file == "scenes/point.toml" and e.value.key == "camera.fov_y"
    assert e.value.line is None
    assert str(e.value) == cli_error("render", "scenes/point.toml", "--set", "camera.fov_y=500",
                                     "-o", "bad.exr")
    with pytest.raises(phongrt.SceneError) as e:
        phongrt.render("scenes/point.toml", set={"material[0].shinyness": 3})
    assert e.value.key == "material[0].shinyness" and "did you mean `shininess`?" in str(e.value)
    # A bad value in the file: its line and key.
    text = open("scenes/spot_30.toml").read().replace("spot_cutoff = 30", "spot_cutoff = 120")
    line = text.splitlines().index("spot_cutoff = 120") + 1
    with pytest.raises(phongrt.SceneError) as e:
        phongrt.Scene(text)
    assert (e.value.file, e.value.line, e.value.key) == ("<string>", line, "light[0].spot_cutoff")
    text = open("scenes/spot_30.toml").read().replace("fov_y = 38", "fov_y = [38]")
    line = text.splitlines().index("fov_y = [38]") + 1
    with pytest.raises(phongrt.SceneError) as e:
        phongrt.Scene(text)
    assert (e.value.line, e.value.key) == (line, "camera.fov_y")
    # An override that a Scene's render adds is checked like the file.
    scene = phongrt.Scene("scenes/point.toml")
    with pytest.raises(phongrt.SceneError) as e:
        scene.render(set={"image.samples": 0})
    assert e.value.key == "image.samples"


def test_io_failures_are_oserror(tmp_path):
    with pytest.raises(FileNotFoundError):
        phongrt.render("scenes/no_such_scene.toml")
    img = phongrt.render("scenes/point.toml", size=(8, 6))
    with pytest.raises(OSError):
        img.write_exr(tmp_path / "no" / "such" / "folder" / "x.exr")
    with pytest.raises(ValueError):
        phongrt.render("scenes/point.toml", size=(8, 6), threads=0)
    with pytest.raises(ValueError):
        phongrt.render("scenes/point.toml", size=(8, 6), aovs=["light7"])


def test_threads_give_the_same_image_and_two_renders_run_at_once():
    scene = phongrt.Scene("scenes/shadows_cast_self.toml", size=(96, 72))
    one = scene.render(threads=1)
    two = scene.render(threads=2)
    assert np.array_equal(bits(one.rgba), bits(two.rgba))
    other = phongrt.Scene("scenes/spot_30.toml", size=(96, 72))
    ref_other = other.render(threads=1, samples=16)
    ref_one = scene.render(threads=2, samples=16)
    results = {}
    ticks = []

    def job(name, s):
        results[name] = s.render(threads=1, samples=16)

    def ticker(stop):
        while not stop.is_set():
            ticks.append(1)
            time.sleep(0.001)

    stop = threading.Event()
    t = threading.Thread(target=ticker, args=(stop,))
    t.start()
    workers = [threading.Thread(target=job, args=("a", scene)), threading.Thread(target=job, args=("b", other))]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    stop.set()
    t.join()
    assert np.array_equal(bits(results["a"].rgba), bits(ref_one.rgba))
    assert np.array_equal(bits(results["b"].rgba), bits(ref_other.rgba))
    # Python ran while the renders did (the GIL was released).
    assert len(ticks) > 5


def test_ctrl_c_stops_a_render_promptly():
    scene = phongrt.Scene("scenes/bench/bunny-plane.toml")
    t0 = time.perf_counter()
    full = scene.render(size=(320, 180), samples=1, threads=1)
    per_row_band = (time.perf_counter() - t0) / (180 / 8)
    sent = []

    def interrupt():
        sent.append(time.perf_counter())
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Timer(0.3, interrupt)
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        scene.render(samples=64, threads=1)  # 1920x1080 at 64 spp: far longer than 0.3 s
    stopped = time.perf_counter() - sent[0]
    timer.join()
    assert stopped < 0.5 + 20 * per_row_band, stopped
    # The scene is still usable and gives the same image.
    again = scene.render(size=(320, 180), samples=1, threads=1)
    assert np.array_equal(bits(again.rgba), bits(full.rgba))


def rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def test_a_thousand_renders_neither_leak_nor_slow_down():
    # Every other render loads the scene anew; the others re-render one loaded Scene with a new
    # camera each time (recompiled against its BVHs); every fourth asks for layers.
    scene = phongrt.Scene("scenes/spot_30.toml", size=(16, 12), samples=1)
    times = []
    for i in range(1000):
        t0 = time.perf_counter()
        aovs = ["depth", "light0.shadow"] if i % 4 < 2 else ()
        if i % 2:
            img = scene.render(threads=1, aovs=aovs, set={"camera.eye": [i / 1000, 2.6, 6.5]})
        else:
            img = phongrt.render("scenes/spot_30.toml", size=(16, 12), samples=1, threads=1, aovs=aovs)
        times.append(time.perf_counter() - t0)
        assert img.rgb.shape == (12, 16, 3)
        if i == 49:
            start_rss = rss_mb()
    del img
    grown = rss_mb() - start_rss
    assert grown <= 20, f"RSS grew by {grown:.1f} MB over 950 renders"
    # Per render at the end against the start: the fastest of 100 renders (other processes on a
    # shared machine slow whole stretches of renders, never the fastest one) and the 10th percentile.
    first, last = times[50:150], times[-100:]
    assert min(last) <= 1.5 * min(first), (min(first), min(last))
    assert np.percentile(last, 10) <= 2 * np.percentile(first, 10), (first, last)
