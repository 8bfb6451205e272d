"""Shared helpers: the command-line binary (PHONGRT_BIN, set by tests/python.rs), run from the
repository root like the tests themselves."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def phongrt_bin():
    exe = os.environ.get("PHONGRT_BIN")
    if exe:
        return exe
    built = ROOT / "target" / "release" / "phongrt"
    if built.exists():
        return str(built)
    pytest.skip("no phongrt binary (set PHONGRT_BIN)")


def cli(*args, check=True):
    """Runs `phongrt ARGS` from the repository root; returns (exit code, stdout, stderr)."""
    p = subprocess.run([phongrt_bin(), *map(str, args)], cwd=ROOT, capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"phongrt {' '.join(map(str, args))} failed ({p.returncode}):\n{p.stderr}")
    return p.returncode, p.stdout, p.stderr


@pytest.fixture(autouse=True)
def in_root(monkeypatch):
    monkeypatch.chdir(ROOT)


def bits(a):
    """The float32 array's bit patterns (so that -0.0, NaN and 0.0 compare as the file stores them)."""
    import numpy as np

    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)
