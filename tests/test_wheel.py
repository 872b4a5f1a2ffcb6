"""The library as a user installs it: a wheel (not an editable checkout) runs a scene end to end.

The wheel is built with ``pip wheel . --no-deps``, installed without ``-e`` into a fresh
virtual environment, and its ``hexfem`` console script runs a small scene from a folder
outside the checkout. The new environment borrows the test environment's third-party
packages through a ``.pth`` line (a plain path: the editable hook of the checkout is not
executed from there), so hexfem and pipeline can only come from the wheel.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

SCENE = """
name = "wheel"
description = "a small scene run from an installed wheel"
[grid]
n = 6
side = 3.0
[analysis]
mesh_size = 0.3
tol = 0
supports = ["corner-edges:clamped"]
[report]
image_size = [320, 240]
"""


#: The environment of every command: no PYTHONPATH, so nothing but the wheel provides hexfem.
ENV = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}


def _run(cmd, **kw):
    kw.setdefault("env", ENV)
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    assert proc.returncode == 0, f"{cmd}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    return proc


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    _run([sys.executable, "-m", "pip", "wheel", ROOT, "--no-deps", "--quiet", "-w", out])
    (path,) = out.glob("hexfem-*.whl")
    return path


def test_wheel_ships_everything_a_run_reads(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "hexfem/report/templates/report.html.j2" in names
    assert "pipeline/templates/sweep.html.j2" in names
    assert "pipeline/scenes/pavilion.toml" in names
    # one folder per stage
    for stage in ("net", "formfinding", "planarization", "fabrication", "fem", "report"):
        assert f"hexfem/{stage}/__init__.py" in names
    assert not any(n.startswith(("tests/", "bench/", "reports/")) for n in names)


@pytest.mark.slow
def test_installed_wheel_runs_a_scene_outside_the_checkout(wheel, tmp_path):
    venv = tmp_path / "venv"
    _run([sys._base_executable, "-m", "venv", "--without-pip", venv])
    python = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--quiet", "--no-deps",
          "--no-index", wheel])
    site = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"])
                .stdout.strip())
    (site / "zz_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")

    work = tmp_path / "elsewhere"
    work.mkdir()
    (work / "wheel.toml").write_text(SCENE)
    where = _run([python, "-c", "import hexfem, pipeline; print(hexfem.__file__); "
                  "print(pipeline.__file__)"], cwd=work).stdout.split()
    assert all(Path(p).is_relative_to(site) for p in where), where

    proc = subprocess.run([venv / "bin" / "hexfem", "run", "wheel.toml", "-o", "out", "--quiet"],
                          capture_output=True, text=True, cwd=work, env=ENV)
    assert proc.returncode in (0, 1), proc.stderr  # 1: an honest FAIL verdict, report written
    out = work / "out"
    for name in ("report.html", "report.pdf", "summary.json", "results.vtu"):
        assert (out / name).is_file(), name
    assert (out / "report.pdf").read_bytes().startswith(b"%PDF")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scene"] == "wheel"
