"""``hexfem planarize``: move the vertices as little as possible so that every panel is planar."""

from __future__ import annotations

import argparse
import logging
import warnings
from pathlib import Path

import numpy as np

from hexfem.errors import GeometryWarning, InputError
from hexfem.net.io import read_mesh
from hexfem.planarization import DEFAULT_TOL, planarize
from hexfem.net.selection import SELECTOR_HELP

from ..common import (
    add_input,
    add_output,
    add_quiet,
    nonnegative_float,
    positive_float,
    positive_int,
    require_output,
    write_mesh_and_summary,
)

log = logging.getLogger("hexfem")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "planarize",
        help="closest mesh with planar faces (Poranne et al. 2013)",
        description="Minimise sum_i w_i |q_i - p_i|^2 subject to n_j . q_i + d_j = 0 for every "
        "corner (i, j), |n_j| = 1 (augmented Lagrangian, Newton inner steps). Writes OUT.obj "
        "and OUT.json (planarity, closeness, iterations, convergence, non-convex faces).",
    )
    add_input(p, "control mesh P (OBJ or any format meshio reads)")
    add_output(p)
    p.add_argument("--fixed", default="none", metavar="SEL",
                   help=f"vertices that must not move: {SELECTOR_HELP} (default none)")
    p.add_argument("--tol", type=positive_float, default=DEFAULT_TOL, metavar="T",
                   help="planarity tolerance: largest corner distance to the face's "
                   f"least-squares plane / mean edge length (default {DEFAULT_TOL:g})")
    p.add_argument("--optimality-tol", type=positive_float, default=1e-8, metavar="T",
                   help="tolerance on the Lagrangian gradient in mean-edge units (default 1e-8)")
    p.add_argument("--max-iter", type=positive_int, default=200, metavar="K",
                   help="iteration limit (default 200)")
    p.add_argument("--fairness", type=nonnegative_float, default=0.0, metavar="W",
                   help="weight of the umbrella-Laplacian fairness term (default 0)")
    p.add_argument("--weights", default=None, metavar="FILE",
                   help="text file with one positive closeness weight per vertex (default all 1)")
    p.add_argument("--on-fail", choices=("raise", "warn"), default="raise",
                   help="without convergence: exit 1 writing nothing (raise, default), or "
                   "write the result with converged=false (warn)")
    add_quiet(p)
    p.set_defaults(func=run)


def _read_weights(path: str, n: int) -> np.ndarray:
    try:
        w = np.loadtxt(path, dtype=float, ndmin=1)
    except (OSError, ValueError) as exc:
        raise InputError(f"--weights {path!r} is not a readable list of numbers: {exc}") from None
    if w.size != n:
        raise InputError(f"--weights {path!r} has {w.size} values; the mesh has {n} vertices")
    return w.ravel()


def run(args: argparse.Namespace) -> int:
    out = require_output(args.output)
    mesh = read_mesh(args.input)
    weights = _read_weights(args.weights, mesh.n_vertices) if args.weights else None
    caught: list = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", GeometryWarning)
            result = planarize(
                mesh,
                fixed=args.fixed,
                weights=weights,
                fairness=args.fairness,
                tol=args.tol,
                optimality_tol=args.optimality_tol,
                max_iter=args.max_iter,
                on_fail=args.on_fail,
            )
    finally:
        for w in caught:  # re-issue (also before a ConvergenceError), printed by the CLI
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    summary = {
        "input": str(Path(args.input)),
        "output": str(out),
        "options": {
            "fixed": args.fixed,
            "tol": args.tol,
            "optimality_tol": args.optimality_tol,
            "max_iter": args.max_iter,
            "fairness": args.fairness,
            "weights": args.weights,
        },
        "counts": mesh.summary()["counts"],
        "warnings": [str(w.message) for w in caught],
    }
    summary.update(result.summary())
    comment = (
        f"hexfem planarize {Path(args.input).name}: planarity max {result.planarity_max:.3g} "
        f"of the mean edge, closeness max {result.closeness_max_m:.3g} m"
    )
    write_mesh_and_summary(out, result.mesh, summary, comment=comment)
    log.info(
        "planarize: %d faces, planarity %.3g -> %.3g (relative), closeness max %.3g m, "
        "%d non-convex -> %s",
        mesh.n_faces, summary["input_planarity_max"], result.planarity_max,
        result.closeness_max_m, summary["nonconvex_count"], out,
    )
    return 0
