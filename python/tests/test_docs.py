"""Every ```python block of docs/python.md runs, in order, in one namespace, from a folder whose
scenes/ is the repository's; the test functions it defines run too."""

import os
import re

from conftest import ROOT


def test_every_python_example_in_docs_python_md_runs(tmp_path, monkeypatch, capsys):
    text = (ROOT / "docs" / "python.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 6
    os.symlink(ROOT / "scenes", tmp_path / "scenes")
    monkeypatch.chdir(tmp_path)
    ns = {"__name__": "docs_python"}
    for i, block in enumerate(blocks):
        exec(compile(block, f"docs/python.md block {i + 1}", "exec"), ns)
    tests = [f for name, f in ns.items() if name.startswith("test_") and callable(f)]
    assert tests, "the docs define a pytest-style check"
    for f in tests:
        f()
    out = capsys.readouterr().out
    # What the comments in the examples say they print.
    assert "scenes/point.toml None camera.fov_y" in out
    assert "[camera]: fov_y must be in (0, 180) degrees, got 500" in out
    assert (tmp_path / "spot.exr").is_file()
    assert (tmp_path / "lecture-out" / "summary.json").is_file()
    assert sorted(os.listdir(tmp_path / "sweep")) == ["frame-000", "frame-001", "frame-002"]
