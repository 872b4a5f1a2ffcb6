"""Node axes: the boundary solve's time and accuracy on the pavilion's nets of growing size.

Nets: the default pavilion scene's planarized nets (corners, rise 1.5 m) for n = 12, 30, 90.
For each: vertex kinds, the boundary problem's size, Newton iterations, the time of
``node_axes`` and of its boundary solve, the accuracy reached (largest wall non-planarity and
axis gap of the built walls, in m) and, for n <= 30, scipy's SLSQP on the same problem
(the test suite's independent solver) as the reference: its time, the ratio of times and the
largest difference of the axes. The paper's e_dev and the largest angle between the axes and
the averaged normals are recorded too.

Run: ``.venv/bin/python bench/bench_axes.py`` (about a minute on 2 cores, most of it the
n = 90 form finding and planarization); ``--quick`` for n = 12 only.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from common import write_results  # noqa: E402
from test_axes import slsqp_boundary_axes  # noqa: E402  (the tests' independent solver)

from hexfem.errors import GeometryWarning  # noqa: E402
from hexfem.fabrication import averaged_normals, fabricate, node_axes  # noqa: E402
from pipeline.runner import run_stages  # noqa: E402
from pipeline.scene import load_scene  # noqa: E402
from pipeline.stages import pipeline_stages  # noqa: E402


def pavilion_net(n: int):
    scene = load_scene("pavilion").replace("grid.n", n)
    stages = [s for s in pipeline_stages() if s.name in ("grid", "formfind", "planarize")]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        return run_stages(stages, scene, cache_dir=None, progress=lambda s: None).outputs["planarize"].mesh


def row(n: int, reference: bool) -> dict:
    mesh = pavilion_net(n)
    nf = mesh.face_planes()[0]
    _, nv = averaged_normals(mesh, face_normals=nf)
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        ax = node_axes(mesh, face_normals=nf, n_vertex=nv)
        best = min(best, time.perf_counter() - t0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        # thin joints: the default 5 mm shell does not fit the n = 90 net's 67 mm edges
        fab = fabricate(mesh, joint_thickness=0.001)
    s = ax.boundary
    out = {
        "n": n, "faces": mesh.n_faces, "kinds": ax.counts(), "unknowns": s.unknowns,
        "conditions": s.conditions, "iterations": s.iterations, "residual": s.residual,
        "minimum": s.minimum, "node_axes_s": best, "boundary_solve_s": s.time_s,
        "wall_planarity_max_m": float(fab.parts.walls.planarity.max()),
        "axis_gap_max_m": fab.axis_gap_max, "e_dev_max_m": fab.e_dev_max,
        "angle_to_average_max_deg": float(np.degrees(np.nanmax(ax.angle_to_average))),
    }
    if reference:
        t0 = time.perf_counter()
        free, X, _ = slsqp_boundary_axes(mesh, fab)
        out["slsqp_s"] = time.perf_counter() - t0
        out["slsqp_over_newton"] = out["slsqp_s"] / s.time_s
        out["slsqp_axes_difference"] = float(np.abs(X - ax.directions[free]).max())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    rows = [row(n, reference=n <= 30) for n in ((12,) if args.quick else (12, 30, 90))]
    for r in rows:
        ref = (f", SLSQP {r['slsqp_s']:.2f} s ({r['slsqp_over_newton']:.0f}x), axes within "
               f"{r['slsqp_axes_difference']:.1e}") if "slsqp_s" in r else ""
        print(f"n={r['n']}: {r['unknowns']} unknowns / {r['conditions']} walls, {r['iterations']} iterations, "
              f"boundary solve {r['boundary_solve_s'] * 1e3:.0f} ms (node_axes {r['node_axes_s'] * 1e3:.0f} ms){ref}; "
              f"walls planar to {r['wall_planarity_max_m']:.1e} m, axis gap {r['axis_gap_max_m']:.1e} m, "
              f"e_dev {r['e_dev_max_m'] * 1e3:.2f} mm, axes within {r['angle_to_average_max_deg']:.1f} deg of n_avg")
    print(write_results("bench_axes", {"rows": rows}))


if __name__ == "__main__":
    main()
