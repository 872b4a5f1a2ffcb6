"""Form finding of the n = 90 net on its corners: Newton, DR and RK4 against one force-density solve.

The issue-20 row: the hexagon net n = 90 (side 6 m, 2790 particles), its six corner
vertices supported, stretch, shear and bend springs (1e4 N/m, rest length = initial
length), the default self-weight. Timed in this process, each as a ratio to one
force-density sparse solve of the same net (the linear system of its stretch springs with
q = K, analysis included): ``hexfem.linalg.linear_solve`` (PARDISO's L D L^T with MKL's two
refinement steps, the reference the issue measured) and, beside it, the same system by
PARDISO's Cholesky without refinement (the cheapest solve of it; ``*_cholesky`` ratios).
Wall time and this process's CPU time (all threads; steadier than wall time on a shared
machine). The solves and the Newtons are run ``--repeat`` times interleaved (so a change
of the machine's load touches all alike) and their medians kept:

* ``newton``: the default solver (vertical start, steps on reused Cholesky factors, local
  relaxation of the part that carries the residual, inertia-controlled shifts), to 1e-10;
* ``newton_global``: the same Newton with local relaxation turned off, to 1e-10;
* ``newton_plain``: Newton without the vertical start, the reused factors and local
  relaxation (every step a fresh factorisation: the method before them), to 1e-10;
* ``dr``: dynamic relaxation with kinetic damping (Barnes; what COMPAS's compas_dr does),
  to its default residual 1e-7 (one run);
* ``rk4``: the paper's explicit damped dynamics, to 1e-7 (one run, capped by
  ``--rk4-max-iter`` steps; its residual reached is recorded);
* ``compas_dr`` (with ``--compas-python PY``, an interpreter with compas_dr installed, or
  when compas_dr imports here): COMPAS's ``dr_numpy`` on the same springs and loads, to
  ``--compas-tol`` (default 1e-7 W; 1e-10 is Newton's), timed (wall and CPU) inside its own process
  (bench/compas_dr_run.py), stopped at ``--compas-cpu-limit`` CPU s or
  ``--compas-time-limit`` wall s; ``goal_met_compas_dr`` compares CPU times (see
  :func:`compas_goal`: a stopped run is a lower bound, flagged).

``newton_phases``: one more default Newton run with PARDISO's CPU time summed by phase and
system size, in force-density solves (the floor of k factorisations), and the rest.

Rows carry the iterations, factorisations of the whole tangent, local steps, the residual
reached, the largest distance to Newton's positions (corner nets have several stable
states, so DR may settle in another one: the distance and the negative modes show it).

``--scaling`` adds the older rows: boundary- and corner-supported nets for n = 9 .. 90,
every solver, ratios to RK4 of the same n.

Usage: python bench/bench_formfind.py [--repeat 3] [--n 90] [--rk4-max-iter 200000]
                                      [--skip-dynamic] [--compas-python PY [--compas-time-limit 600]
                                      [--compas-cpu-limit 200] [--compas-tol 1e-7]]
                                      [--scaling [--quick]]
"""

from __future__ import annotations

import argparse
import functools
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from common import growth_exponent, write_results  # noqa: E402

from hexfem import hexagon_net  # noqa: E402
from hexfem.formfinding import form_find, negative_modes  # noqa: E402
from hexfem.formfinding import equilibrium, solvers  # noqa: E402
from hexfem.formfinding.springs import spring_energy  # noqa: E402
from hexfem.linalg import factor_solve, linear_solve  # noqa: E402

METHODS = ("newton", "dr", "rk4")


def force_density_system(res):
    """The force-density system of the net of ``res``: stretch springs with q = K, supports out."""
    s = res.springs
    free = np.ones(s.n_vertices, bool)
    free[res.supports] = False
    stretch = s.kind == 0
    c = s.incidence[np.flatnonzero(stretch)]
    lap = (c.T @ sp.diags(s.stiffness[stretch]) @ c).tocsr()[free][:, free]
    return lap, -9.81 * res.masses[free]


def clock(fn):
    """(result, wall s, CPU s of this process over all its threads)."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def row(name, res, wall, cpu, fd_wall, fd_cpu, ref, fixed, loads, chol_wall, chol_cpu):
    stats = res.equilibrium.solver_stats
    x = res.hanging
    return {
        "solver": name,
        "method": res.method,
        "time_s": float(np.median(wall)),
        "times_s": wall,
        "cpu_s": float(np.median(cpu)),
        "cpu_times_s": cpu,
        "time_ratio_to_force_density_solve": float(np.median(wall)) / fd_wall,
        "cpu_ratio_to_force_density_solve": float(np.median(cpu)) / fd_cpu,
        "time_ratio_to_force_density_cholesky": float(np.median(wall)) / chol_wall,
        "cpu_ratio_to_force_density_cholesky": float(np.median(cpu)) / chol_cpu,
        "iterations": res.iterations,
        "factorizations": stats.get("factorizations"),
        "local_iterations": stats.get("local_iterations"),
        "local_factorizations": stats.get("local_factorizations"),
        "vertical_iterations": stats.get("vertical_iterations"),
        "vertical_factorizations": stats.get("vertical_factorizations"),
        "krylov_steps": stats.get("krylov_steps"),
        "krylov_iterations": stats.get("krylov_iterations"),
        "saddle_escapes": stats.get("escapes"),
        "tol": res.equilibrium.tol,
        "residual_rel": res.residual_rel,
        "converged": res.converged,
        "message": res.equilibrium.message,
        "max_distance_to_newton_m": float(np.abs(x - ref).max()),
        "potential_j": float(spring_energy(x, res.springs) - np.sum(loads * x)),
        "negative_modes": negative_modes(res.springs, fixed, x),
        "max_height_m": res.max_height_m,
    }


def compas_dr_row(res, start, fixed, loads, python: str | None, time_limit: float,
                  cpu_limit: float, tol: float) -> dict:
    """COMPAS's dr_numpy on the net of ``res`` from the positions ``start`` (the flat net, as
    every solver here starts) in its own interpreter (bench/compas_dr_run.py): its wall and
    CPU time inside that process, iterations, and the residual and distance measured here;
    run to the relative residual ``tol`` or stopped after ``time_limit`` wall s or
    ``cpu_limit`` CPU s (then its time is a lower bound and its residual is what it reached). Its residual history (|R_free| / W against
    step and CPU s) gives the rate of its last third (decades of residual per CPU second,
    a least-squares fit), and from it an *extrapolated* CPU time to 1e-10, flagged as such.
    ``{"measured": False, "reason": ...}`` without an interpreter that has compas_dr."""
    if python is None:
        if importlib.util.find_spec("compas_dr") is None:
            return {"solver": "compas_dr", "measured": False,
                    "reason": "compas_dr is not installed here; give --compas-python PY (an "
                              "interpreter with `pip install compas_dr`)"}
        python = sys.executable
    s = res.springs
    weight = res.total_weight_n
    with tempfile.TemporaryDirectory() as tmp:
        net, out = Path(tmp) / "net.npz", Path(tmp) / "out.npz"
        np.savez(net, vertices=start, pairs=s.pairs, stiffness=s.stiffness, rest_length=s.rest_length, loads=loads,
                 fixed=np.flatnonzero(fixed), tol=tol * weight, kmax=10_000_000, time_limit=time_limit,
                 cpu_limit=cpu_limit)
        subprocess.run([python, str(Path(__file__).resolve().parent / "compas_dr_run.py"), str(net), str(out)],
                       check=True)
        got = np.load(out)
        x, elapsed, cpu, its = got["positions"], float(got["time_s"]), float(got["cpu_s"]), int(got["iterations"])
        stopped, history = bool(got["stopped"]), got["history"]
    prob = solvers.Problem(s, loads, fixed, weight)
    rel = prob.rel(prob.forces(x))
    hist_rel = history[:, 1] / weight
    tail = history[len(history) * 2 // 3:]
    rate = None
    if len(tail) >= 3:  # decades of relative residual per CPU second over the last third
        rate = -float(np.polyfit(tail[:, 3], np.log10(tail[:, 1] / weight), 1)[0])
    extrapolated = cpu + (np.log10(rel) + 10.0) / rate if rate and rate > 0 and rel > 1e-10 else None
    # (to 1e-10, Newton's tolerance, whatever ``tol`` is: an extrapolation, never a measurement)
    return {"solver": "compas_dr", "measured": True, "python": python, "time_s": elapsed, "cpu_s": cpu,
            "iterations": its, "tol": tol, "residual_rel": rel,
            "stopped_at_limit": stopped, "time_limit_s": time_limit, "cpu_limit_s": cpu_limit,
            "converged": rel <= tol,
            "max_distance_to_newton_m": float(np.abs(x - res.hanging).max()),
            "negative_modes": negative_modes(s, fixed, x),
            "history_steps": history[:, 0].astype(int).tolist(), "history_residual_rel": hist_rel.tolist(),
            "history_time_s": history[:, 2].tolist(), "history_cpu_s": history[:, 3].tolist(),
            "last_third_decades_per_cpu_s": rate,
            "extrapolated_cpu_s_to_1e-10": extrapolated}


def compas_goal(compas: dict, newton_cpu: float) -> bool | None:
    """Whether Newton (to 1e-10) is >= 100x faster in CPU time than compas_dr (to its tol), from
    measured figures only: a converged run decides it; a run stopped at its limit before
    its tol gives a lower bound on the ratio, which proves the goal when >= 100 and decides
    nothing (None) below; None when compas_dr was not run."""
    if not compas["measured"]:
        return None
    ratio = compas["cpu_s"] / newton_cpu
    if compas["converged"] or ratio >= 100.0:
        return ratio >= 100.0
    return None


PHASES = {11: "analyses", 22: "factorizations", 33: "solves"}


def pardiso_phases(find, fd_cpu: float) -> dict:
    """One default Newton run with every PARDISO call's CPU time summed by phase (analysis,
    numerical factorisation, solve) and system size, in ms and in force-density solves
    (``fd_cpu``: its CPU time measured in this run), and the rest of Newton's CPU time (the
    assembly, force and potential evaluations, set-up). Done by wrapping
    ``hexfem.linalg._Handle.call`` in this script; the cost per call of each kind gives the
    floor of a Newton that needs k factorisations (k x the per-call figure)."""
    from hexfem import linalg

    acc: dict[tuple[int, int], list] = {}
    original = linalg._Handle.call

    def call(self, phase, a, b):
        c0 = time.process_time()
        out = original(self, phase, a, b)
        entry = acc.setdefault((int(phase), int(a.shape[0])), [0, 0.0])
        entry[0] += 1
        entry[1] += time.process_time() - c0
        return out

    linalg._Handle.call = call
    try:
        out, wall, cpu = clock(find)
    finally:
        linalg._Handle.call = original
    rows = [{"phase": PHASES.get(ph, str(ph)), "unknowns": n, "calls": c, "cpu_ms": 1e3 * t,
             "cpu_ms_per_call": 1e3 * t / c, "force_density_solves": t / fd_cpu,
             "force_density_solves_per_call": t / c / fd_cpu}
            for (ph, n), (c, t) in sorted(acc.items())]
    pardiso = sum(t for _, t in acc.values())
    for r in rows:
        print(f"  pardiso {r['phase']:14s} n={r['unknowns']:5d} x{r['calls']:3d} {r['cpu_ms']:7.1f} ms CPU "
              f"= {r['force_density_solves']:5.2f} force-density solves ({r['force_density_solves_per_call']:.2f} "
              f"per call)", flush=True)
    print(f"  pardiso {1e3 * pardiso:.0f} ms + the rest {1e3 * (cpu - pardiso):.0f} ms = {1e3 * cpu:.0f} ms CPU "
          f"({cpu / fd_cpu:.1f} force-density solves)", flush=True)
    return {"cpu_s": cpu, "time_s": wall, "pardiso_cpu_s": pardiso, "rest_cpu_s": cpu - pardiso,
            "pardiso_force_density_solves": pardiso / fd_cpu, "rest_force_density_solves": (cpu - pardiso) / fd_cpu,
            "solver_stats": dict(out.equilibrium.solver_stats), "calls": rows}


def plain_newton(find):
    """``find`` with Newton's vertical start, reused factors and local relaxation off."""
    saved = equilibrium.newton
    equilibrium.newton = functools.partial(solvers.newton, localize=False, reuse=False, vertical=False)
    try:
        return find(tol=1e-10)
    finally:
        equilibrium.newton = saved


def issue_row(n: int, repeat: int, rk4_max_iter: int, dynamic: bool, compas_python: str | None,
              compas_limit: float, compas_cpu_limit: float, compas_tol: float) -> dict:
    """Newton (default, without local relaxation, plain) and the force-density solves,
    interleaved ``repeat`` times so that a change of the machine's load touches all alike;
    DR, RK4 and compas_dr once."""
    mesh = hexagon_net(n).mesh
    load_start = os.getloadavg()

    def find(**kwargs):
        return form_find(mesh, supports="corners", check_stability=False, **kwargs)

    def find_global():
        saved = solvers.LOCAL_FRACTION
        solvers.LOCAL_FRACTION = 0.0  # no part counts as local: Newton on the whole net throughout
        try:
            return find(tol=1e-10)
        finally:
            solvers.LOCAL_FRACTION = saved

    newton = find(tol=1e-10)  # loads MKL and warms every cache
    lap, rhs = force_density_system(newton)
    newtons = ("newton", "newton_global", "newton_plain")
    times = {k: ([], []) for k in ("fd", "chol") + newtons}
    results = {}

    def cholesky():
        return factor_solve(lap, rhs, definite_first=True, refinement=0)[0]

    for _ in range(repeat):
        for key, fn in (("fd", lambda: linear_solve(lap, rhs)), ("chol", cholesky),
                        ("newton", lambda: find(tol=1e-10)), ("newton_global", find_global),
                        ("newton_plain", lambda: plain_newton(find)), ("chol", cholesky),
                        ("fd", lambda: linear_solve(lap, rhs))):
            out, wall, cpu = clock(fn)
            times[key][0].append(wall)
            times[key][1].append(cpu)
            results[key] = out
    assert np.abs(results["chol"] - results["fd"]).max() <= 1e-9 * np.abs(results["fd"]).max()
    fd_wall, fd_cpu = float(np.median(times["fd"][0])), float(np.median(times["fd"][1]))
    chol_wall, chol_cpu = float(np.median(times["chol"][0])), float(np.median(times["chol"][1]))
    fixed = np.zeros(mesh.n_vertices, bool)
    fixed[newton.supports] = True
    loads = np.zeros((mesh.n_vertices, 3))
    loads[:, 2] = -9.81 * newton.masses
    ref = results["newton"].hanging
    rows = [row(k, results[k], *times[k], fd_wall, fd_cpu, ref, fixed, loads, chol_wall, chol_cpu)
            for k in newtons]
    if dynamic:
        for method, kwargs in (("dr", {}), ("rk4", {"max_iter": rk4_max_iter})):
            out, wall, cpu = clock(lambda: find(method=method, tol=1e-7, on_failure="warn", **kwargs))
            rows.append(row(method, out, [wall], [cpu], fd_wall, fd_cpu, ref, fixed, loads, chol_wall,
                            chol_cpu))
    by = {r["solver"]: r for r in rows}
    t_newton, c_newton = by["newton"]["time_s"], by["newton"]["cpu_s"]
    for r in rows:
        r["time_ratio_to_newton"] = r["time_s"] / t_newton
        r["cpu_ratio_to_newton"] = r["cpu_s"] / c_newton
        print(f"n={n} corners {r['solver']:13s} {r['time_s']:8.3f} s (CPU {r['cpu_s']:7.3f} s) = "
              f"{r['time_ratio_to_force_density_solve']:7.1f} x force density (CPU "
              f"{r['cpu_ratio_to_force_density_solve']:6.1f} x)  it={r['iterations']:6d} "
              f"fact={r['factorizations']} local={r['local_iterations']} res={r['residual_rel']:.1e} "
              f"|x - newton|={r['max_distance_to_newton_m']:.1e} m neg={r['negative_modes']}", flush=True)
    print(f"force density solve {fd_wall * 1e3:.1f} ms (CPU {fd_cpu * 1e3:.1f} ms); by Cholesky "
          f"{chol_wall * 1e3:.1f} ms (CPU {chol_cpu * 1e3:.1f} ms)", flush=True)
    print("where the default Newton's CPU time goes (one more run):", flush=True)
    phases = pardiso_phases(lambda: find(tol=1e-10), fd_cpu)
    compas = compas_dr_row(results["newton"], mesh.vertices, fixed, loads, compas_python, compas_limit,
                           compas_cpu_limit, compas_tol)
    if compas["measured"]:
        compas["time_ratio_to_newton"] = compas["time_s"] / t_newton
        compas["cpu_ratio_to_newton"] = compas["cpu_s"] / c_newton
        compas["time_ratio_to_force_density_solve"] = compas["time_s"] / fd_wall
        print(f"n={n} corners compas_dr     {compas['time_s']:8.3f} s (CPU {compas['cpu_s']:7.3f} s) = "
              f"{compas['time_ratio_to_newton']:.1f} x newton (CPU {compas['cpu_ratio_to_newton']:.1f} x) "
              f"{'(stopped at the limit) ' if compas['stopped_at_limit'] else ''}"
              f"it={compas['iterations']} res={compas['residual_rel']:.1e} "
              f"|x - newton|={compas['max_distance_to_newton_m']:.1e} m neg={compas['negative_modes']}", flush=True)
    else:
        print(f"compas_dr: not measured ({compas['reason']})", flush=True)
    lower_bound = bool(compas.get("stopped_at_limit")) and not compas.get("converged")
    return {
        "load_average_start": list(load_start), "load_average_end": list(os.getloadavg()),
        "mkl_num_threads": os.environ.get("MKL_NUM_THREADS", "default"),
        "n": n, "supports": "corners", "vertices": mesh.n_vertices, "springs": newton.springs.n_springs,
        "repeat": repeat,
        "force_density_solve_s": fd_wall, "force_density_times_s": times["fd"][0],
        "force_density_cpu_s": fd_cpu, "force_density_cpu_times_s": times["fd"][1],
        "force_density_cholesky_s": chol_wall, "force_density_cholesky_times_s": times["chol"][0],
        "force_density_cholesky_cpu_s": chol_cpu, "force_density_cholesky_cpu_times_s": times["chol"][1],
        "goal_ratio_to_force_density_solve": 20.0,
        # met only when both the wall and the CPU ratio are within it: under load the reference's wall
        # time grows more than Newton's (10x its idle time at load 7-11), so the wall ratio alone flatters
        "goal_met_force_density": (by["newton"]["time_ratio_to_force_density_solve"] <= 20.0
                                   and by["newton"]["cpu_ratio_to_force_density_solve"] <= 20.0),
        "newton_speedup_over_dr": by["dr"]["time_s"] / t_newton if "dr" in by else None,
        "newton_cpu_speedup_over_dr": by["dr"]["cpu_s"] / c_newton if "dr" in by else None,
        "goal_speedup_over_dr": 100.0,
        "goal_met_dr": (by["dr"]["time_s"] / t_newton >= 100.0) if "dr" in by else None,
        "newton_speedup_over_newton_global": by["newton_global"]["time_s"] / t_newton,
        "newton_speedup_over_newton_plain": by["newton_plain"]["time_s"] / t_newton,
        "newton_cpu_speedup_over_newton_plain": by["newton_plain"]["cpu_s"] / c_newton,
        "newton_phases": phases,
        "compas_dr": compas,
        "newton_speedup_over_compas_dr": compas["time_s"] / t_newton if compas["measured"] else None,
        "newton_cpu_speedup_over_compas_dr": compas["cpu_s"] / c_newton if compas["measured"] else None,
        "goal_met_compas_dr": compas_goal(compas, c_newton),
        "compas_dr_speedup_is_lower_bound": lower_bound,
        "compas_dr_previous_session_s": 24.0,
        "rows": rows,
    }


# ---------------------------------------------------------------------- scaling (older rows)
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
            "n": n, "supports": supports, "method": method, "vertices": mesh.n_vertices,
            "springs": res.springs.n_springs, "time_s": elapsed, "solve_s": res.timings["solve_s"],
            "iterations": res.iterations, "tol": res.equilibrium.tol,
            "residual_rel": res.residual_rel, "converged": res.converged,
            "position_error_m": float(np.abs(x - ref.hanging).max()),
            "max_height_m": res.max_height_m,
            "potential_j": float(spring_energy(x, res.springs) - np.sum(loads * x)),
            "negative_modes": negative_modes(res.springs, fixed, x),
        })
    rk4 = next(r for r in rows if r["method"] == "rk4")
    for r in rows:
        r["time_ratio_to_rk4"] = r["time_s"] / rk4["time_s"]
        r["speedup_over_rk4"] = rk4["time_s"] / r["time_s"]
        print(f"{r['supports']:8s} n={n:3d} {r['method']:6s} {r['time_s']:8.3f} s  "
              f"it={r['iterations']:6d}  res={r['residual_rel']:.2e}  "
              f"err={r['position_error_m']:.2e} m  x{r['speedup_over_rk4']:6.1f} vs rk4  "
              f"neg={r['negative_modes']}", flush=True)
    return rows


def scaling(quick: bool, tol: float) -> dict:
    ns = [9, 18, 30] if quick else [9, 18, 30, 45, 60, 90]
    rows = []
    for n in ns:
        rows += run_case(n, "boundary", tol)
    for n in [n for n in ns if n <= 45]:
        rows += run_case(n, "corners", tol)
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
    return {"tol": {"newton": 1e-10, "dr": tol, "rk4": tol}, "summary": summary, "rows": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=90, help="net size of the issue row (default 90)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per median (default 3)")
    parser.add_argument("--rk4-max-iter", type=int, default=200_000, help="RK4 step cap (default 200000)")
    parser.add_argument("--skip-dynamic", action="store_true", help="Newton and force density only")
    parser.add_argument("--compas-python", default=None,
                        help="an interpreter with compas_dr installed, to time COMPAS's DR on the net")
    parser.add_argument("--compas-time-limit", type=float, default=600.0,
                        help="stop compas_dr after this many wall seconds (default 600)")
    parser.add_argument("--compas-cpu-limit", type=float, default=200.0,
                        help="stop compas_dr after this many CPU seconds of its process (default 200)")
    parser.add_argument("--compas-tol", type=float, default=1e-7,
                        help="relative residual compas_dr runs to (default 1e-7; Newton's is 1e-10)")
    parser.add_argument("--scaling", action="store_true", help="also the rows against n (slow)")
    parser.add_argument("--quick", action="store_true", help="scaling rows for n = 9, 18, 30 only")
    parser.add_argument("--tol", type=float, default=1e-8, help="dr / rk4 tolerance of the scaling rows")
    args = parser.parse_args()
    t0 = time.perf_counter()
    data = {
        "description": "form finding of the corner-supported hexagon net: newton, newton without local "
                       "relaxation, newton without its shortcuts, dr, rk4 and compas_dr, each as a ratio "
                       "to one force-density solve of the same net in the same process",
        "issue_row": issue_row(args.n, args.repeat, args.rk4_max_iter, not args.skip_dynamic,
                               args.compas_python, args.compas_time_limit, args.compas_cpu_limit, args.compas_tol),
    }
    if args.scaling:
        data["scaling"] = scaling(args.quick, args.tol)
    data["bench_time_s"] = time.perf_counter() - t0
    write_results("formfind", data)


if __name__ == "__main__":
    main()
