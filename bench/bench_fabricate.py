"""Fabrication speed against accuracy on nets of growing size.

Nets: exactly planar "tangent-plane" hexagon nets on a sphere (R = 5 m over a 6 m triangle;
every face plane touches the sphere, every vertex lies on the planes of all its faces), for
n = 9, 18, 30. For each: counts, the time of the geometry stage (``fabricate``) and of every
shop file (DXF, joint STL, STEP without and with holes), and the accuracy reached:

* e_dev against an independent loop implementation of its definition (max abs difference);
* joint STL volumes against the analytic cup volume minus the 24-gon apertures;
* OpenCASCADE volumes of the holed STEP solids (joints, wall plies) against the library's volumes
  net of holes.

Times are also given as ratios to the n = 9 run in the same process.

Run: ``.venv/bin/python bench/bench_fabricate.py`` (about a minute on 2 cores);
``--quick`` for n = 9 only.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from common import write_results  # noqa: E402
from nets import tangent_net  # noqa: E402  (the sphere net the fabrication tests use)

from hexfem.errors import GeometryWarning  # noqa: E402
from hexfem.fabrication import fabricate  # noqa: E402
from hexfem.fabrication.shopfiles import write_bom, write_dxf_sheets, write_joint_stls, write_step  # noqa: E402


def edev_loops(mesh, normals, h):
    faces = [list(map(int, f)) for f in mesh.faces]
    vfaces: dict[int, list[int]] = {}
    for f, face in enumerate(faces):
        for v in face:
            vfaces.setdefault(v, []).append(f)
    efaces: dict[tuple, list[int]] = {}
    for f, face in enumerate(faces):
        for a, b in zip(face, face[1:] + face[:1]):
            efaces.setdefault(tuple(sorted((a, b))), []).append(f)
    out = np.full(mesh.n_vertices, np.nan)
    for (a, b), fs in efaces.items():
        ne = sum(normals[g] for g in fs)
        ne /= np.linalg.norm(ne)
        for v in (a, b):
            nv = sum(normals[g] for g in vfaces[v])
            nv /= np.linalg.norm(nv)
            d = h * np.linalg.norm(ne - nv)
            out[v] = d if np.isnan(out[v]) else max(out[v], d)
    return out


def run_one(n: int) -> dict:
    mesh, normals = tangent_net(n)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always", GeometryWarning)
        t0 = time.perf_counter()
        fab = fabricate(mesh)
        t_fab = time.perf_counter() - t0
    row = {
        "n": n,
        "panels": fab.parts.panels.count,
        "walls": fab.parts.plies.count,
        "wall_planes": fab.parts.walls.count,
        "joints": fab.parts.joints.count,
        "e_dev_max_m": fab.e_dev_max,
        "wall_planarity_max_m": float(fab.parts.walls.planarity.max()),
        "holes_dropped": dict(fab.dropped_holes),
        "warnings": [str(x.message) for x in w],
        "fabricate_s": t_fab,
    }
    row["e_dev_error_m"] = float(np.nanmax(np.abs(fab.e_dev - edev_loops(mesh, normals, 0.1))))
    j = fab.parts.joints
    k = 24 / (2 * np.pi) * np.sin(2 * np.pi / 24)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        t0 = time.perf_counter()
        write_dxf_sheets(fab, d)
        row["dxf_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        write_bom(fab, d)
        row["bom_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        _, checks = write_joint_stls(fab, d)
        row["stl_s"] = time.perf_counter() - t0
        n_ap = np.bincount(j.holes.part, minlength=j.count)
        expect = j.solid_volume - k * n_ap * np.pi * (0.5 * j.holes.diameter[0]) ** 2 * j.thickness if j.holes.count else j.solid_volume
        vol = np.array([c["volume"] for c in checks])
        row["stl_watertight"] = all(c["watertight"] for c in checks)
        row["stl_volume_rel_error"] = float(np.max(np.abs(vol / expect - 1)))
        t0 = time.perf_counter()
        write_step(fab, d / "plain.step", holes=False)
        row["step_s"] = time.perf_counter() - t0
        row["step_mb"] = (d / "plain.step").stat().st_size / 1e6
        t0 = time.perf_counter()
        out = write_step(fab, d / "holes.step", holes=True)
        row["step_holes_s"] = time.perf_counter() - t0
        row["step_holes_mb"] = (d / "holes.step").stat().st_size / 1e6
        row["occ_joint_volume_rel_error"] = float(np.max(np.abs(out["joint_volumes_m3"] / j.volume - 1)))
        row["occ_ply_volume_rel_error"] = float(np.max(np.abs(out["ply_volumes_m3"] / fab.parts.plies.volume - 1)))
    row["total_default_s"] = row["fabricate_s"] + row["dxf_s"] + row["bom_s"] + row["stl_s"] + row["step_s"]
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="n = 9 only")
    args = ap.parse_args()
    sizes = (9,) if args.quick else (9, 18, 30)
    rows = []
    for n in sizes:
        r = run_one(n)
        rows.append(r)
        print(
            f"n={n:3d}: {r['panels']:4d} panels {r['walls']:4d} walls {r['joints']:4d} joints | "
            f"fabricate {r['fabricate_s'] * 1e3:7.1f} ms, dxf {r['dxf_s']:.2f} s, stl {r['stl_s']:.2f} s, "
            f"step {r['step_s']:.2f} s ({r['step_mb']:.1f} MB), step+holes {r['step_holes_s']:.2f} s | "
            f"e_dev err {r['e_dev_error_m']:.1e} m, STL vol err {r['stl_volume_rel_error']:.1e}, "
            f"OCC vol err joints {r['occ_joint_volume_rel_error']:.1e}, plies {r['occ_ply_volume_rel_error']:.1e}"
        )
    ref = rows[0]
    for r in rows:
        r["ratios_to_n9"] = {
            k: r[k] / ref[k] for k in ("fabricate_s", "dxf_s", "stl_s", "step_s", "step_holes_s", "total_default_s")
        }
    write_results("fabricate", {"nets": "tangent-plane sphere nets, R = 5 m, side 6 m", "runs": rows})


if __name__ == "__main__":
    main()
