"""Mesh convergence of the panel-box joint sub-model: which size the default mesh should follow.

On the two-box cantilever of tests/test_joints.py (600 mm boxes, 12 mm panels and plies, the
shared wall a 24 mm ply pair, box 0 clamped along x = 0, self-weight; global shell at 50 mm)
the sub-model of the joint at vertex 1 (R = 300 mm) is solved at mesh sizes from 50 mm (the
default: min(3 t_max, R / 6)) down to ``--finest``, with the band along the cut held at the
default's 100 mm so that every run reads the same region, with and without the
fabrication's holes, and with the holes' mesh graded (``HOLE_GRADING``, 0.3, 1.0) or not.
Recorded: the region's largest von Mises stress (against the finest run of its series), the
largest at a hole (against the mean of the holed series' finest runs, which differ by a few
percent), DOFs, CPU time. The candidates for the default: 3 t_max (capped at R / 6:
50 mm), 3 t_min (36 mm), 2 t_min (24 mm).

Writes bench/results/submodel_mesh.json. Run: ``.venv/bin/python bench/study_submodel_mesh.py``
(about 8 CPU minutes).

``--pavilion``: instead, the default pavilion's governing joint (pipeline/scenes/pavilion.toml,
its joint check's governing vertex and combination) at the default mesh size h and
``--factors`` of it (default h, h/sqrt 2, h/2, h/(2 sqrt 2), h/4) with the band held at the
default's: the region's peak von Mises stress (all, panels, walls), the resultant force and
moment through the cut's wall sections and panel arcs (the reactions on the prescribed nodes;
moments about the vertex), their observed order and GCI from h, h/2, h/4. The stages come from
``--cache`` (default reports/pavilion/cache, a ``make report``'s; entries of another code
version are not reused: the stages are computed and cached there, about 6 CPU minutes). Writes
bench/results/submodel_mesh_pavilion.json (about 1 CPU minute from a warm cache).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import write_results  # noqa: E402


def cantilever():
    """The two-box cantilever of tests/test_joints.py: (fabrication, boxes, global shell result)."""
    from hexfem.fabrication import fabricate
    from hexfem.fem.boxes import panel_boxes
    from hexfem.fem.problem import Loads, parse_support
    from hexfem.fem.shell import solve_shell
    from hexfem.net.polymesh import PolyMesh

    a = 0.6
    v = np.array([[0, 0, 0], [a, 0, 0], [2 * a, 0, 0], [0, a, 0], [a, a, 0], [2 * a, a, 0]], float)
    net = PolyMesh.from_faces(v, [[0, 1, 4, 3], [1, 2, 5, 4]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pilot holes that do not fit the small joints
        fab = fabricate(net)
    boxes = panel_boxes(fab, joint_mass=0.5)
    res = solve_shell(boxes.structure, [parse_support(net, "x=0:clamped")], Loads(), mesh_size=0.05)
    return fab, boxes, res


def pavilion(cache: Path):
    """The default pavilion's boxes, governing vertex, its combination's shell result and loads, holes."""
    from hexfem.fem import parse_loads
    from hexfem.fem.boxes import panel_boxes
    from hexfem.fem.boxsubmodel import box_holes
    from hexfem.fem.jointcheck import analysis_solutions
    from pipeline import stages
    from pipeline.runner import run_stages
    from pipeline.scene import load_scene

    scene = load_scene(Path(__file__).resolve().parents[1] / "pipeline" / "scenes" / "pavilion.toml")
    wanted = ("grid", "formfind", "planarize", "fabricate", "fem", "joint")
    run = run_stages([s for s in stages.pipeline_stages() if s.name in wanted], scene, cache_dir=cache)
    p = stages._joint_params(scene)
    fab, an, jc = run.outputs["fabricate"], run.outputs["fem"], run.outputs["joint"]
    boxes = panel_boxes(fab, wall_plies=p["wall_plies"])
    loads = stages.analysed_loads(p, boxes.structure, parse_loads(p["loads"]))
    g = jc.summary["governing"]
    res, comb_loads = analysis_solutions(an, boxes.structure, loads)[0][g["combination"]]
    return boxes, g, res, comb_loads, box_holes(fab, boxes)


def cut_resultants(boxes, sub) -> dict:
    """Force [N] and moment about the vertex [N m] through the cut's wall sections and panel arcs."""
    r = sub.result
    node_part = np.full(len(r.points), -1)
    node_part[r.cells["tetra10"]] = r.cell_data["part"][:, None]
    kind = np.asarray(boxes.structure.kind)[node_part]
    out = {}
    for k, name in ((0, "panels"), (1, "walls")):
        sel = (r.point_data["prescribed"] > 0) & ((kind == 0) if k == 0 else (kind != 0))
        f = r.reactions[sel]
        m = np.cross(r.points[sel] - sub.centre, f)
        out[name] = {"force_n": float(np.linalg.norm(f.sum(axis=0))), "moment_nm": float(np.linalg.norm(m.sum(axis=0)))}
    return out


def pavilion_study(args) -> None:
    from hexfem.fem.accuracy import grid_convergence
    from hexfem.fem.boxsubmodel import box_joint_submodel

    boxes, g, res, loads, holes = pavilion(Path(args.cache))
    factors = [float(x) for x in args.factors.split(",")]
    rows, h0, band = [], None, None
    for fac in factors:
        t0 = time.process_time()
        kw = {} if h0 is None else {"mesh_size": h0 * fac, "band": band}
        j = box_joint_submodel(boxes, res, g["vertex"], loads=loads, holes=holes, **kw)
        s = j.summary
        if h0 is None:
            h0, band = s["mesh_size_m"], s["band_m"]
        at = s["max_von_mises_at_holes_pa"]
        rows.append({"factor": fac, "mesh_size_m": s["mesh_size_m"], "dofs": s["dofs"], "tied_nodes": s["tied_nodes"],
                     "holes": s["holes"], "max_von_mises_pa": s["max_von_mises_pa"],
                     "by_kind_pa": s["max_von_mises_by_kind_pa"], "max_at_holes_pa": max(at) if at else None,
                     "cut": cut_resultants(boxes, j), "equilibrium_error": s["equilibrium_error"],
                     "cpu_s": time.process_time() - t0, "load": os.getloadavg()[0]})
        print(rows[-1], flush=True)
    three = [r for r in rows if r["factor"] in (1.0, 0.5, 0.25)]
    conv = {}
    if len(three) == 3:
        hs = [r["mesh_size_m"] for r in three]
        quantities = {"max_von_mises_pa": [r["max_von_mises_pa"] for r in three],
                      "panel_max_von_mises_pa": [r["by_kind_pa"]["panel"] for r in three],
                      "wall_max_von_mises_pa": [r["by_kind_pa"]["wall"] for r in three]}
        for part in ("walls", "panels"):
            for q in ("force_n", "moment_nm"):
                quantities[f"{part}_{q}"] = [r["cut"][part][q] for r in three]
        for name, vals in quantities.items():
            e = grid_convergence(hs, vals, quantity=name, theoretical_order=2.0)
            conv[name] = {"values": vals, "spread": (max(vals) - min(vals)) / abs(vals[-1]),
                          **{k: v for k, v in e.to_dict().items() if k != "quantity"}}
    write_results("submodel_mesh_pavilion", {
        "what": "the default pavilion's governing box joint sub-model at h .. h/4, band held at the default's",
        "vertex": g["vertex"], "combination": g["combination"], "default_mesh_size_m": h0, "band_m": band,
        "rows": rows, "convergence_h_h2_h4": conv})


def main(argv=None) -> None:
    from hexfem.fem.boxsubmodel import box_holes, box_joint_submodel
    from hexfem.fem.submodel import HOLE_GRADING

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="0.05,0.036,0.024,0.018,0.012,0.009", help="mesh sizes [m], comma-separated")
    ap.add_argument("--finest", type=float, default=0.006, help="the reference run's mesh size [m]")
    ap.add_argument("--pavilion", action="store_true", help="the default pavilion's governing joint instead")
    ap.add_argument("--factors", default="1,0.7071,0.5,0.3536,0.25", help="--pavilion: mesh sizes as factors of h")
    ap.add_argument("--cache", default=str(Path(__file__).resolve().parents[1] / "reports" / "pavilion" / "cache"),
                    help="--pavilion: the stage cache of a run of the default scene")
    args = ap.parse_args(argv)
    if args.pavilion:
        return pavilion_study(args)
    sizes = [float(x) for x in args.sizes.split(",")] + [args.finest]
    fab, boxes, res = cantilever()
    holes = box_holes(fab, boxes)
    default = box_joint_submodel(boxes, res, 1)
    band = default.band
    series = {"no holes": (None, HOLE_GRADING), f"holes, graded {HOLE_GRADING}": (holes, HOLE_GRADING),
              "holes, graded 0.3": (holes, 0.3), "holes, graded 1.0": (holes, 1.0), "holes, not graded": (holes, 0.0)}
    rows, summary, finest_at_holes = [], {}, []
    for name, (hl, grading) in series.items():
        if name == "holes, graded 0.3" and HOLE_GRADING == 0.3:
            continue
        runs = []
        for h in sizes:
            t0 = time.process_time()
            j = box_joint_submodel(boxes, res, 1, mesh_size=h, band=band, holes=hl, hole_grading=grading)
            s = j.summary
            at = s["max_von_mises_at_holes_pa"]
            runs.append({"series": name, "mesh_size_m": h, "band_m": band, "dofs": s["dofs"], "holes": s["holes"],
                         "max_von_mises_pa": s["max_von_mises_pa"], "max_at_holes_pa": max(at) if at else None,
                         "by_kind_pa": s["max_von_mises_by_kind_pa"], "cpu_s": time.process_time() - t0})
            print(runs[-1], flush=True)
        ref = runs[-1]
        for r in runs:
            r["error_max"] = r["max_von_mises_pa"] / ref["max_von_mises_pa"] - 1
        if ref["max_at_holes_pa"]:
            finest_at_holes.append(ref["max_at_holes_pa"])
        summary[name] = {"reference_mesh_size_m": ref["mesh_size_m"], "reference_dofs": ref["dofs"],
                         "largest_error_max": max(abs(r["error_max"]) for r in runs[:-1]),
                         "default_dofs": runs[0]["dofs"], "default_cpu_s": runs[0]["cpu_s"]}
        rows += runs
    # the hole's peak on the finest meshes differs between the series by a few percent (its nodal
    # value depends on the local mesh at the 16-segment rim): the reference is their mean
    ref_holes = float(np.mean(finest_at_holes))
    for r in rows:
        r["error_at_holes"] = r["max_at_holes_pa"] / ref_holes - 1 if r["max_at_holes_pa"] else None
    for name in summary:
        errs = [r["error_at_holes"] for r in rows if r["series"] == name and r["mesh_size_m"] != args.finest
                and r["error_at_holes"] is not None]
        summary[name]["largest_error_at_holes"] = max(map(abs, errs)) if errs else None
    spread = (max(finest_at_holes) - min(finest_at_holes)) / ref_holes
    write_results("submodel_mesh", {
        "what": "box joint sub-model at vertex 1 of the two-box cantilever, band fixed at the default's",
        "default_mesh_size_m": default.summary["mesh_size_m"], "band_m": band, "hole_grading": HOLE_GRADING,
        "reference_at_holes_pa": ref_holes, "finest_at_holes_spread": spread,
        "load": os.getloadavg()[0], "summary": summary, "rows": rows})


if __name__ == "__main__":
    main()
