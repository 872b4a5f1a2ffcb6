"""Tidy terminal output: library warnings as one prefixed line (also inside a sweep's dask
workers), every line prefixed, no temporary folder named; the sweep's Pareto plots labelled."""

from __future__ import annotations

import io
import logging
import os
import re
import subprocess
import sys
import warnings

import pytest


def hexfem(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, "PYTHONWARNINGS": "default"})


def _untidy(stderr: str) -> list[str]:
    """Lines of stderr that are not a prefixed hexfem line, or that name a source file."""
    return [ln for ln in stderr.splitlines()
            if not ln.startswith("hexfem") or re.search(r"\.py[:\"]|Traceback|^\s", ln)]


def test_a_library_warning_is_one_prefixed_line(tmp_path):
    # a net drawn as if in millimetres (2 km across): form finding warns through `warnings`
    assert hexfem("grid", "--n", "3", "--side", "2000", "-o", "big.obj", cwd=tmp_path).returncode == 0
    proc = hexfem("formfind", "big.obj", "-o", "form.obj", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert _untidy(proc.stderr) == []
    (warned,) = [ln for ln in lines if "warning" in ln]
    assert re.fullmatch(r"hexfem: warning: the net spans 1333 m: hexfem works in metres; .*scaled by 0\.001 first",
                        warned), warned


def test_warning_lines_prefix_every_line():
    from pipeline.common import _Prefixed, _show_warning

    buf = io.StringIO()
    _show_warning(UserWarning("first\nsecond"), UserWarning, "/some/where/module.py", 12, file=buf)
    assert buf.getvalue().splitlines() == ["hexfem: warning: first", "hexfem: warning: second"]
    record = logging.LogRecord("hexfem", logging.WARNING, __file__, 1, "warning: a\nb", None, None)
    assert _Prefixed("%(message)s").format(record).splitlines() == ["hexfem: warning: a", "hexfem: warning: b"]
    info = logging.LogRecord("hexfem", logging.INFO, __file__, 1, "progress", None, None)
    assert _Prefixed("%(message)s").format(info) == "hexfem: progress"


SWEEP_SCENE = """
name = "wide"
[grid]
n = 6
side = 2000.0
[formfind]
springs = ["stretch"]     # force densities: a linear form finding that always reaches its rise
rest_length_factor = 0.0
[fabricate]
edev_limit = 0.5
[analysis]
mesh_size = 0.3
[report]
pdf = false
"""


def test_warnings_inside_sweep_workers_are_one_line(tmp_path):
    pytest.importorskip("distributed", reason="the sweep extra (make setup installs it)")
    (tmp_path / "wide.toml").write_text(SWEEP_SCENE)
    # one variant on a one-worker local cluster: its form finding warns (2 km) in the worker and
    # its fabrication then refuses a 1 km joint shell; the failure is recorded, not a dask traceback
    # (the variant once relied on a rise the solver could not reach: a solver's limit, not a contract)
    proc = hexfem("sweep", "wide.toml", "--vary", "fabricate.joint_thickness=1000.0", "--local", "--workers", "1",
                  "--no-reports", "--no-cache", "-o", "out", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert _untidy(proc.stderr) == []
    assert any(re.fullmatch(r"hexfem: warning: the net spans 1667 m: .*", ln) for ln in proc.stderr.splitlines())
    assert "failed (input): joint_thickness=1000.0 m is too large for the joint" in proc.stderr
    assert "distributed" not in proc.stderr


def test_fabricate_names_its_final_folder(tmp_path):
    assert hexfem("grid", "--n", "6", "--side", "3", "-o", "net.obj", cwd=tmp_path).returncode == 0
    proc = hexfem("fabricate", "net.obj", "-o", "fab", "--no-3dm", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert _untidy(proc.stderr) == []
    # the atomic output is written in a temporary '.fab.XXXX' folder beside fab/: never printed
    assert ".fab." not in proc.stderr
    assert "STEP:" in proc.stderr and proc.stderr.rstrip().splitlines()[-1].endswith("written to fab")


def test_pareto_points_are_labelled():
    from pipeline.sweep.outputs import pareto_figure, point_label

    rows = [
        {"variant": "n=9_rise=1.2_ab12cd34", "mass_kg": 90.0, "axis_gap_max_m": 1e-3, "status": "ok",
         "pareto_axis_gap": True},
        {"variant": "n=12_rise=1.2_0f0f0f0f", "mass_kg": 120.0, "axis_gap_max_m": 2e-3, "status": "ok",
         "pareto_axis_gap": False},
        {"variant": "n=15_rise=1.5_12345678", "mass_kg": 150.0, "axis_gap_max_m": 5e-3, "status": "failed",
         "pareto_axis_gap": False},
        {"variant": "n=18_rise=1.5_87654321", "mass_kg": None, "axis_gap_max_m": None, "status": "failed",
         "pareto_axis_gap": False},
    ]
    fig = pareto_figure(rows, "axis_gap_max_m", "pareto_axis_gap", 0.004, "mass against the axis gap")
    (ax,) = fig.axes
    labels = {t.get_text(): (t.xy, t.get_fontweight()) for t in ax.texts}
    # every point with figures labelled by its varied values, at the point, in mm; the front in bold
    assert labels == {"n=9_rise=1.2": ((90.0, 1.0), "bold"), "n=12_rise=1.2": ((120.0, 2.0), "normal"),
                      "n=15_rise=1.5": ((150.0, 5.0), "normal")}
    assert ax.get_xlabel() == "mass [kg]"
    assert ax.get_ylabel() == "largest axis gap (walls to joint axes) [mm]"
    fig.canvas.draw()
    assert ax.yaxis.get_offset_text().get_text() == ""  # no '1e-3' multiplier on the axis
    assert point_label("plain") == "plain"
    assert pareto_figure(rows[3:], "axis_gap_max_m", "pareto_axis_gap", None, "") is None


def test_plots_refuse_raw_key_names():
    from hexfem.errors import InputError
    from hexfem.report.plots import axis_label

    assert axis_label("max_von_mises_pa") == ("largest von Mises stress [MPa]", 1e-6)
    with pytest.raises(InputError, match="no axis title for 'max_whatever'"):
        axis_label("max_whatever")
