"""phongrt.batch on a dask.distributed LocalCluster writes what `phongrt batch` writes: the same
files under the same names, the same EXR bytes, the same summary (but for the timings), and each
resumes the other's output folder."""

import csv
import json
import shutil
from pathlib import Path

import pytest

import phongrt.batch
from conftest import ROOT, cli

distributed = pytest.importorskip("distributed")

TIMINGS = ("seconds", "mrays_per_s")


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def folder_of_scenes(tmp: Path) -> Path:
    figs = tmp / "figs"
    (figs / "ch2").mkdir(parents=True)
    for name in ["spot_30", "fog_exp", "headlight"]:
        shutil.copy(ROOT / "scenes" / f"{name}.toml", figs / f"{name}.toml")
    shutil.copy(ROOT / "scenes" / "point.toml", figs / "ch2" / "point.toml")
    # A broken scene fails alone, in both.
    bad = (ROOT / "scenes" / "spot_30.toml").read_text().replace("spot_cutoff = 30", "spot_cutoff = 120")
    (figs / "ch2" / "bad.toml").write_text(bad)
    return figs


def files(d: Path):
    return sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file())


def summary_without_timings(d: Path, name="summary.json"):
    s = json.loads((d / name).read_text())
    for item in s["items"]:
        for k in TIMINGS:
            item.pop(k, None)
    return s


def csv_without_timings(d: Path):
    rows = list(csv.DictReader((d / "summary.csv").open()))
    for r in rows:
        for k in TIMINGS:
            r.pop(k)
    return rows


def assert_same_outputs(a: Path, b: Path):
    assert files(a) == files(b)
    for f in files(a):
        if f.endswith(".exr"):
            assert (a / f).read_bytes() == (b / f).read_bytes(), f
    assert summary_without_timings(a) == summary_without_timings(b)
    assert csv_without_timings(a) == csv_without_timings(b)


def test_a_folder_on_dask_is_phongrt_batch(client, tmp_path):
    figs = folder_of_scenes(tmp_path)
    on_dask, by_cli = tmp_path / "dask", tmp_path / "cli"
    summary = phongrt.batch.run_on_dask(client, [figs], on_dask, size=(32, 24))
    assert summary["counts"]["rendered"] == 4 and summary["counts"]["failed"] == 1
    bad = [i for i in summary["items"] if i["status"] == "failed"]
    assert bad[0]["output"] == "ch2/bad.exr" and "spot_cutoff" in bad[0]["error"]
    code, _, _ = cli("batch", figs, "-o", by_cli, "--size", "32x24", check=False)
    assert code == 1
    assert "ch2/point.exr" in files(on_dask)
    assert_same_outputs(on_dask, by_cli)

    # Each resumes the other's folder: every finished item is skipped.
    code, _, _ = cli("batch", figs, "-o", on_dask, "--size", "32x24", "--skip-existing", check=False)
    again = json.loads((on_dask / "summary.json").read_text())
    assert again["counts"]["skipped"] == 4 and again["counts"]["failed"] == 1
    resumed = phongrt.batch.run_on_dask(client, [figs], by_cli, size=(32, 24), skip_existing=True)
    assert resumed["counts"]["skipped"] == 4
    # A changed scene is rendered again by either.
    (figs / "spot_30.toml").write_text((figs / "spot_30.toml").read_text() + "\n# changed\n")
    resumed = phongrt.batch.run_on_dask(client, [figs], by_cli, size=(32, 24), skip_existing=True)
    assert resumed["counts"]["skipped"] == 3 and resumed["counts"]["rendered"] == 1


def test_a_camera_sweep_on_dask_is_one_batch_per_frame(client, tmp_path):
    eyes = [[-2.0, 2.6, 6.5], [0.0, 2.6, 6.5], [2.0, 2.6, 6.5]]
    frames = [{"camera.eye": e} for e in eyes]
    out = tmp_path / "sweep"
    summaries = phongrt.batch.sweep_on_dask(client, "scenes/spot_30.toml", out, frames, size=(32, 24))
    assert [s["counts"]["rendered"] for s in summaries] == [1, 1, 1]
    assert files(out) == sorted(f"frame-00{k}/{f}" for k in range(3)
                                for f in ["spot_30.exr", "summary.csv", "summary.json"])
    for k, eye in enumerate(eyes):
        by_cli = tmp_path / f"cli-{k}"
        cli("batch", "scenes/spot_30.toml", "-o", by_cli, "--size", "32x24",
            "--set", f"camera.eye=[{eye[0]}, {eye[1]}, {eye[2]}]")
        assert_same_outputs(out / phongrt.batch.frame_name(k), by_cli)
    a, b = (out / "frame-000" / "spot_30.exr").read_bytes(), (out / "frame-002" / "spot_30.exr").read_bytes()
    assert a != b
