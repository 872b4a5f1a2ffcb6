"""The design checks on one mesh of the default pavilion: buckling and recovery, before and after.

On the panel boxes of the default scene (pipeline/scenes/pavilion.toml: grid, form finding,
planarization and fabrication as the pipeline runs them), with every load case and EN 1990
combination of the scene, this measures in one process the two changes of the FEM stage's
check phase against the code they replaced:

- buckling on the analysed mesh: the governing ULS combination of the coarse screen (every ULS
  combination, SuperLU, the default screen mesh) solved on a finer mesh about 0 with the static
  factorisation (before) and shifted to ``SCREEN_SHIFT`` x the screen's lambda_1, started from
  the screen's mode (after): solves, seconds, and the difference of the load factors;
- the load set's post-processing: every combination's stresses, recovery and design fields
  formed one by one, the recovery's map formed again every time (before), against
  :func:`hexfem.fem.multiload.solve_load_set`'s cases-once post (after): seconds and the largest
  difference of the utilisation fields.

Writes bench/results/checks.json. Run: ``.venv/bin/python bench/bench_checks.py`` (``--h`` the
analysed mesh's element size in m, default 0.045).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import write_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def default_problem():
    """Structure (panel boxes), supports and load set of the default scene, as the pipeline builds them."""
    from pipeline import stages as S
    from pipeline.scene import load_scene

    scene = load_scene(ROOT / "pipeline" / "scenes" / "pavilion.toml")
    by_name = {s.name: s for s in S.pipeline_stages()}
    inputs = {}
    for name in ("grid", "formfind", "planarize"):
        inputs[name] = by_name[name].run(by_name[name].params(scene), inputs)
    p = S._fem_params(scene)
    structure, supports, _ = S.fem_problem(p, inputs["grid"], inputs["planarize"].mesh)
    return structure, supports, S.fem_load_set(p)


def _post_before(op, U, load_set):
    """The post-processing as it was: every combination's stresses and a recovery formed afresh."""
    from hexfem.fem import recovery
    from hexfem.fem.checks import design_fields
    from hexfem.fem.shell import _assemble_result
    from hexfem.fem.solve import LinearSolve

    A = load_set.matrix()
    out = {}
    for j, comb in enumerate(load_set.combinations):
        u = U @ A[:, j]
        st = op.surface_stresses(u)
        recovery._CACHE.clear()
        lin = LinearSolve(u, "pardiso", 0.0, 0, True, 0.0)
        res = _assemble_result(op, st, u.reshape(-1, 6), np.zeros((op.n_nodes, 6)), np.zeros(3), lin, {},
                               time.perf_counter())
        if comb.limit_state == "uls":
            recovery._CACHE.clear()
            res.point_data.update(design_fields(op, st, duration=load_set.duration(comb)))
        out[comb.name] = res.point_data["utilisation"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--h", type=float, default=0.045, help="element size of the analysed mesh in m")
    args = ap.parse_args(argv)
    from hexfem.fem.accuracy.sequence import default_start_size
    from hexfem.fem.buckling import linear_buckling
    from hexfem.fem.design import SCREEN_SHIFT
    from hexfem.fem.meshing import mesh_parts
    from hexfem.fem.multiload import _start_vector, factorize, solve_load_set
    from hexfem.fem.shell import shell_operator, support_mask

    load_before = os.getloadavg()
    structure, supports, load_set = default_problem()
    h_screen = default_start_size(structure)
    t0 = time.perf_counter()
    screen_surface = mesh_parts(structure.mesh, mesh_size=h_screen)
    screen = solve_load_set(structure, supports, load_set, surface=screen_surface, solver="splu", buckling_modes=1)
    t_screen = time.perf_counter() - t0
    gov = min(screen.buckling, key=lambda n: screen.buckling[n].governing)
    lam_screen = screen.buckling[gov].governing

    surface = mesh_parts(structure.mesh, mesh_size=args.h, element="quad", structured=True)
    op = shell_operator(structure, surface)
    lo, hi = structure.mesh.bounding_box
    free = ~support_mask(surface.nodes, supports, scale=float(np.max(hi - lo))).ravel()
    K = op.K[free][:, free].tocsr()
    factor = factorize(K)
    F = np.column_stack([op.load_vector(c) for c in load_set.cases])
    U = np.zeros((op.ndof, len(load_set.cases)))
    U[free] = factor.solve(F[free])
    names = [c.name for c in load_set.combinations]
    u = U @ load_set.matrix()[:, names.index(gov)]
    t0 = time.perf_counter()
    before = linear_buckling(op, u, free, factor, k=1, name=gov)
    t_before = time.perf_counter() - t0
    v0 = _start_vector(surface.nodes, screen_surface.nodes, screen.buckling[gov].modes[0], free)
    t0 = time.perf_counter()
    after = linear_buckling(op, u, free, factor, k=1, name=gov, shift=SCREEN_SHIFT * lam_screen, v0=v0)
    t_after = time.perf_counter() - t0
    factor.free()

    t0 = time.perf_counter()
    old = _post_before(op, U, load_set)
    t_post_before = time.perf_counter() - t0
    new = solve_load_set(structure, supports, load_set, surface=surface)
    t_post_after = new.timings["post"]
    diff = max(float(np.abs(new.results[n].point_data["utilisation"] - old[n]).max()) for n in old)
    scale = max(float(np.abs(old[n]).max()) for n in old)

    write_results("checks", {
        "mesh_size_m": args.h,
        "dofs": int(op.ndof),
        "screen": {"mesh_size_m": h_screen, "dofs": int(6 * screen_surface.n_nodes), "time_s": t_screen,
                   "load_factors": {n: b.governing for n, b in screen.buckling.items()}, "governing": gov},
        "buckling": {
            "combination": gov,
            "before": {"load_factor": before.governing, "solves": before.iterations, "time_s": t_before,
                       "method": before.to_dict()["method"]},
            "after": {"load_factor": after.governing, "solves": after.iterations, "time_s": t_after,
                      "shift": after.info.get("shift"), "shifts_refused": after.info.get("shifts_refused"),
                      "shift_factorize_s": after.info.get("shift_factorize_s"), "method": after.to_dict()["method"]},
            "speedup": t_before / t_after,
            "relative_difference": abs(after.governing - before.governing) / before.governing,
        },
        "post": {"combinations": len(names), "before_s": t_post_before, "after_s": t_post_after,
                 "speedup": t_post_before / t_post_after, "utilisation_max_difference": diff,
                 "utilisation_scale": scale},
        "load_average": {"before": list(load_before), "after": list(os.getloadavg()), "cores": os.cpu_count()},
    })
    return 0


if __name__ == "__main__":
    sys.exit(main())
