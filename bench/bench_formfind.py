"""Form-finding solvers against n: wall time and the residual and position error reached.

For each n the hexagon net (side 6 m, default springs: stretch, shear and bend at 1e4 N/m,
rest length = initial length, 7.2 kg/m^2 self-weight) is hung and relaxed by Newton,
dynamic relaxation and RK4. Ratios are to the RK4 run of the same n, in the same process.
The position error is the largest distance to a Newton solution at tol 1e-12.

Two support cases:
* ``boundary`` (the solver comparison): the equilibrium is unique, so every solver must
  reach the same state; the position error measures the solver.
* ``corners`` (the default pavilion, n <= 45 by default): the free zigzag edges next to the
  supports can hang in more than one stable way, and the dynamic solvers may settle in a
  different local minimum than Newton; the rows show it through the position difference,
  the potential energy and the stability (negative stiffness modes) of each state.

A last row (issue 20): Newton on the n = 90 net on its six corner vertices (stretch, shear
and bend springs, rest-length factor 1, residual 1e-10) against one force-density sparse
solve of the same net (the linear system of its stretch springs with q = K), both timed in
this process (medians of three).

Usage: python bench/bench_formfind.py [--quick] [--tol 1e-8] [--only-fd]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from common import growth_exponent, write_results  # noqa: E402

from hexfem import hexagon_net  # noqa: E402
from hexfem.formfinding import form_find, negative_modes  # noqa: E402
from hexfem.formfinding.springs import spring_energy  # noqa: E402

METHODS = ("newton", "dr", "rk4")


def run_case(n: int, supports: str, tol: float) -> list[dict]:
    mesh = hexagon_net(n).mesh
    ref = form_find(mesh, supports=supports, tol=1e-12, check_stability=False)
    fixed = np.zeros(mesh.n_vertices, bool)
    fixed[ref.supports] = True
    loads = np.zeros((mesh.n_vertices, 3))
    loads[:, 2] = -9.81 * ref.masses
    rows = []
    for method in METHODS:
        t0 = time.perf_counter()
        res = form_find(mesh, supports=supports, method=method,
                        tol=1e-10 if method == "newton" else tol, check_stability=False,
                        on_failure="warn")
        elapsed = time.perf_counter() - t0
        x = res.hanging
        rows.append({
            "n": n,
            "supports": supports,
            "method": method,
            "vertices": mesh.n_vertices,
            "springs": res.springs.n_springs,
            "time_s": elapsed,
            "solve_s": res.timings["solve_s"],
            "iterations": res.iterations,
            "tol": res.equilibrium.tol,
            "residual_rel": res.residual_rel,
            "converged": res.converged,
            "position_error_m": float(np.abs(x - ref.hanging).max()),
            "max_height_m": res.max_height_m,
            "potential_j": float(spring_energy(x, res.springs) - np.sum(loads * x)),
            "negative_modes": negative_modes(res.springs, fixed, x),
        })
    rk4 = next(r for r in rows if r["method"] == "rk4")
    for r in rows:
        r["time_ratio_to_rk4"] = r["time_s"] / rk4["time_s"]
        r["speedup_over_rk4"] = rk4["time_s"] / r["time_s"]
        r["iteration_ratio_to_rk4"] = r["iterations"] / max(rk4["iterations"], 1)
        r["residual_ratio_to_rk4"] = r["residual_rel"] / rk4["residual_rel"]
    for r in rows:
        print(f"{r['supports']:8s} n={n:3d} {r['method']:6s} {r['time_s']:8.3f} s  "
              f"it={r['iterations']:6d}  res={r['residual_rel']:.2e}  "
              f"err={r['position_error_m']:.2e} m  x{r['speedup_over_rk4']:6.1f} vs rk4  "
              f"neg={r['negative_modes']}", flush=True)
    return rows


def newton_against_force_density(n: int = 90, repeat: int = 3) -> dict:
    """Newton form finding of the corner-supported net against one force-density solve."""
    from hexfem.linalg import linear_solve

    mesh = hexagon_net(n).mesh
    times, res = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = form_find(mesh, supports="corners", tol=1e-10, check_stability=False)
        times.append(time.perf_counter() - t0)
    s = res.springs
    free = np.ones(mesh.n_vertices, bool)
    free[res.supports] = False
    c = s.incidence[np.flatnonzero(s.kind == 0)]
    lap = (c.T @ sp.diags(s.stiffness[s.kind == 0]) @ c).tocsr()[free][:, free]
    rhs = -9.81 * res.masses[free]
    fd = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        linear_solve(lap, rhs)
        fd.append(time.perf_counter() - t0)
    t_newton, t_fd = float(np.median(times)), float(np.median(fd))
    row = {
        "n": n, "supports": "corners", "vertices": mesh.n_vertices, "springs": s.n_springs,
        "newton_time_s": t_newton, "newton_times_s": times, "iterations": res.iterations,
        "residual_rel": res.residual_rel, "converged": res.converged,
        "force_density_solve_s": t_fd, "force_density_times_s": fd,
        "time_ratio_to_force_density_solve": t_newton / t_fd,
    }
    print(f"corners n={n} newton {t_newton:.3f} s ({res.iterations} it, residual "
          f"{res.residual_rel:.1e}) = {t_newton / t_fd:.0f} x one force-density solve "
          f"({t_fd * 1e3:.1f} ms)", flush=True)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="n = 9, 18, 30 only")
    parser.add_argument("--tol", type=float, default=1e-8, help="tolerance of dr and rk4 (default 1e-8)")
    parser.add_argument("--only-fd", action="store_true", help="only the row against force density")
    args = parser.parse_args()
    fd_row = newton_against_force_density()
    if args.only_fd:
        write_results("formfind_vs_force_density", {"rows": [fd_row]})
        return
    ns = [9, 18, 30] if args.quick else [9, 18, 30, 45, 60, 90]
    corner_ns = [n for n in ns if n <= 45]
    t0 = time.perf_counter()
    rows = []
    for n in ns:
        rows += run_case(n, "boundary", args.tol)
    for n in corner_ns:
        rows += run_case(n, "corners", args.tol)
    summary = {}
    for method in METHODS:
        sel = [r for r in rows if r["method"] == method and r["supports"] == "boundary"]
        big = [r for r in sel if r["n"] >= 30]
        summary[method] = {
            "time_growth_exponent_vs_vertices": growth_exponent(
                [r["vertices"] for r in big], [r["time_s"] for r in big]) if len(big) > 1 else None,
            "speedup_over_rk4_by_n": {str(r["n"]): r["speedup_over_rk4"] for r in sel},
            "max_position_error_m": max(r["position_error_m"] for r in sel),
            "all_converged": all(r["converged"] for r in sel),
        }
    corners = [r for r in rows if r["supports"] == "corners"]
    write_results(
        "formfind",
        {
            "description": "time, residual and position error of newton / dr / rk4 against n; "
                           "ratios to rk4 of the same n",
            "tol": {"newton": 1e-10, "dr": args.tol, "rk4": args.tol},
            "summary": summary,
            "corners_max_position_difference_m": max((r["position_error_m"] for r in corners), default=None),
            "corners_all_stable": all(r["negative_modes"] == 0 for r in corners),
            "bench_time_s": time.perf_counter() - t0,
            "newton_vs_force_density": fd_row,
            "rows": rows,
        },
    )


if __name__ == "__main__":
    main()
