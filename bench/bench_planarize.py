"""Benchmark: planarization time against planarity reached, n = 9 ... 90.

For each net (a sphere cap and an elliptic dome lifted from hexagon_net(n): synclastic,
like form-found shells) it runs, in this process:

- ``planarize`` (augmented Lagrangian, Newton inner steps), recording planarity after every
  iteration: the time to reach 1e-6 and 1e-9 (relative to the mean edge) and the closeness;
- the plain local-global iteration (fit planes, then global least squares) of
  :func:`hexfem.planarization.local_global`, with a fixed planarity weight (kappa = 1e4) and
  with a growing one (kappa = 1, x1.5 per iteration): time to reach 1e-6 (None if never,
  within the iteration / time cap) and its closeness, as a ratio to planarize's optimum.

Two more sets of rows (issue 20), each against a reference run in this process:

- ``formfound``: the default form-found net (``form_find(hexagon_net(90).mesh)``: stretch,
  shear and bend springs at rest length, hung from its six corner vertices): planarize to
  1e-9 against 100 plain local-global iterations (kappa = 1e4, no callback) on the same net,
  with both objectives, the solver's counters (factorisations of the plane system, KKT steps,
  their conjugate-gradient solves), its time split (``timings_s``), wall and CPU times, their
  ratios to the reference, the goal (0.2) and the load average before and after the row;
- ``deep``: the deep corner-supported force-density nets (n = 30, 60; linear stretch springs,
  equal weights, 1.5 m rise on the 6 m triangle; free and with the six supports fixed), the
  former solver's hard cases: iterations, planarity, stationarity, time against the same
  local-global reference.

Writes bench/results/planarize.json. Default run: about two minutes on 2 cores.
Usage: python bench/bench_planarize.py [--n 9 18 36] [--cap-s 20] [--only formfound deep]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hexfem import GeometryWarning, hexagon_net  # noqa: E402
from hexfem.formfinding import form_find  # noqa: E402
from hexfem.planarization import local_global, planarize  # noqa: E402
from hexfem.planarization.stage import PARDISO_THREADS  # noqa: E402

TARGET = 1e-6
GOAL_RATIO = 0.2  # issue 20: planarize <= 0.2 x the time of 100 plain local-global iterations


def sphere_cap(n, radius=6.0):
    net = hexagon_net(n)
    v = net.mesh.vertices.copy()
    x, y = v[:, 0] - v[:, 0].mean(), v[:, 1] - v[:, 1].mean()
    v[:, 2] = np.sqrt(radius**2 - x**2 - y**2) - radius + 1.5
    return net.mesh.with_vertices(v)


def elliptic_dome(n):
    net = hexagon_net(n)
    v = net.mesh.vertices.copy()
    x, y = v[:, 0] - v[:, 0].mean(), v[:, 1] - v[:, 1].mean()
    v[:, 2] = 1.5 - 0.12 * x**2 - 0.05 * y**2
    return net.mesh.with_vertices(v)


def run_planarize(mesh):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        t0 = time.perf_counter()
        r = planarize(mesh, on_fail="warn")
        total = time.perf_counter() - t0

    def first(level):
        for h in r.history:
            if h["planarity_max"] <= level:
                return h["time_s"], h["iteration"]
        return None, None

    t6, k6 = first(TARGET)
    t9, k9 = first(1e-9)
    return {
        "time_s": total,
        "time_to_1e-6_s": t6,
        "iterations_to_1e-6": k6,
        "time_to_1e-9_s": t9,
        "iterations": r.iterations,
        "converged": r.converged,
        "planarity_max": r.planarity_max,
        "stationarity": r.stationarity,
        "closeness_max_m": r.closeness_max_m,
        "objective_m2": float(np.sum(r.closeness_m**2)),
        "solver": r.solver,
    }


def run_local_global(mesh, *, kappa, growth, cap_s, max_iter):
    t0 = time.perf_counter()
    state = {"t": None, "k": None, "obj": None, "planarity": None}

    def callback(k, q):
        pl = float(mesh.with_vertices(q).face_planarity()[1].max())
        state["planarity"] = pl
        if pl <= TARGET:
            obj = float(np.sum((q - mesh.vertices) ** 2))
            state.update(t=time.perf_counter() - t0, k=k, obj=obj)
            return True
        return time.perf_counter() - t0 > cap_s

    q, k = local_global(mesh, kappa=kappa, growth=growth, max_iter=max_iter, callback=callback)
    if state["obj"] is None:
        state["obj"] = float(np.sum((q - mesh.vertices) ** 2))
    return {
        "kappa": kappa,
        "growth": growth,
        "time_to_1e-6_s": state["t"],
        "iterations": k,
        "planarity_reached": state["planarity"],
        "time_s": time.perf_counter() - t0,
        "objective_m2": state["obj"],
    }


def _median_time(fn, repeat):
    """Median wall time, the wall and CPU (process) times of every run, the last result."""
    times, cpu, out = [], [], None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(times)), times, cpu, out


def against_local_global(mesh, *, fixed=None, repeat=3):
    """planarize to 1e-9 and 100 plain local-global iterations, medians, wall and CPU time.

    The CPU-time ratio is the figure on a shared machine: both run on one core (the plane
    system is factorised on one MKL thread), so another process's load slows the wall
    clock of either without changing its CPU time much."""
    load_start = list(os.getloadavg())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        t_al, times_al, cpu_al, r = _median_time(
            lambda: planarize(mesh, fixed=fixed, on_fail="warn"), repeat)
        t_lg, times_lg, cpu_lg, (q, k) = _median_time(
            lambda: local_global(mesh, fixed=fixed, kappa=1e4, max_iter=100), repeat)
    lg_planarity = float(mesh.with_vertices(q).face_planarity()[1].max())
    ratio_cpu = float(np.median(cpu_al)) / float(np.median(cpu_lg))
    return {
        "load_average_start": load_start,
        "load_average_end": list(os.getloadavg()),
        "faces": mesh.n_faces,
        "vertices": mesh.n_vertices,
        "fixed": 0 if fixed is None else int(len(fixed)),
        "input_planarity_max": float(mesh.face_planarity()[1].max()),
        "planarize": {
            "time_s": t_al, "times_s": times_al, "cpu_s": cpu_al, "iterations": r.iterations,
            "converged": r.converged, "planarity_max": r.planarity_max,
            "stationarity": r.stationarity, "objective_m2": float(np.sum(r.closeness_m**2)),
            "solver": r.solver, "timings_s": r.timings,
        },
        "local_global_100": {
            "time_s": t_lg, "times_s": times_lg, "cpu_s": cpu_lg, "iterations": k, "kappa": 1e4,
            "planarity_max": lg_planarity, "objective_m2": float(np.sum((q - mesh.vertices) ** 2)),
        },
        "time_ratio_to_local_global_100": t_al / t_lg,
        "cpu_ratio_to_local_global_100": ratio_cpu,
        "goal_ratio": GOAL_RATIO,
        "goal_met_cpu": bool(ratio_cpu <= GOAL_RATIO),
    }


def deep_net(n):
    """The deep corner-supported force-density net of issue 20 and its six supports."""
    ff = form_find(hexagon_net(n, side=6.0).mesh, supports="corners", springs="stretch",
                   rest_length_factor=0.0, rise=1.5, mass=1.0)
    return ff.mesh, ff.supports


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[9, 18, 36, 54, 72, 90])
    ap.add_argument("--cap-s", type=float, default=10.0, help="time cap per local-global run")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "planarize.json"))
    ap.add_argument("--only", nargs="+", choices=["domes", "formfound", "deep"],
                    default=["domes", "formfound", "deep"])
    ap.add_argument("--repeat", type=int, default=3, help="runs per timing (median)")
    args = ap.parse_args(argv)
    # first use of pardiso loads MKL (about a second): not part of any timing
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        planarize(elliptic_dome(54))
    extra = {}
    if "formfound" in args.only:
        mesh = form_find(hexagon_net(90).mesh).mesh
        row = against_local_global(mesh, repeat=args.repeat)
        extra["formfound"] = {"net": "form_find(hexagon_net(90).mesh)", "n": 90, **row}
        print(f"form-found n=90: planarize {row['planarize']['time_s']:.3f} s "
              f"({row['planarize']['iterations']} it, objective "
              f"{row['planarize']['objective_m2']:.4g} m2) vs local-global x100 "
              f"{row['local_global_100']['time_s']:.3f} s (planarity "
              f"{row['local_global_100']['planarity_max']:.2g}, objective "
              f"{row['local_global_100']['objective_m2']:.4g}): ratio "
              f"{row['time_ratio_to_local_global_100']:.2f} wall, "
              f"{row['cpu_ratio_to_local_global_100']:.2f} CPU (load "
              f"{row['load_average_start'][0]:.1f} -> {row['load_average_end'][0]:.1f})", flush=True)
    if "deep" in args.only:
        extra["deep"] = []
        for n in (30, 60):
            mesh, supports = deep_net(n)
            for fixed in (None, supports):
                row = against_local_global(mesh, fixed=fixed, repeat=args.repeat)
                extra["deep"].append({"n": n, **row})
                al = row["planarize"]
                print(f"deep n={n} fixed={row['fixed']}: converged {al['converged']} in "
                      f"{al['iterations']} it, planarity {al['planarity_max']:.2g}, "
                      f"stationarity {al['stationarity']:.2g}, {al['time_s']:.3f} s = "
                      f"{row['time_ratio_to_local_global_100']:.2f} wall / "
                      f"{row['cpu_ratio_to_local_global_100']:.2f} CPU x local-global x100",
                      flush=True)
    rows = []
    if "domes" not in args.only:
        args.n = []
    print(f"{'net':8s} {'n':>3s} {'faces':>5s} | {'AL t(1e-6)':>10s} {'t(1e-9)':>8s} {'it':>3s} | "
          f"{'LG fixed t(1e-6)':>16s} {'LG cont. t(1e-6)':>16s} {'obj ratio':>9s}")
    for name, make in (("sphere", sphere_cap), ("ellipse", elliptic_dome)):
        for n in args.n:
            mesh = make(n)
            al = run_planarize(mesh)
            lg_fixed = run_local_global(mesh, kappa=1e4, growth=1.0, cap_s=args.cap_s, max_iter=300)
            lg_cont = run_local_global(mesh, kappa=1.0, growth=1.5, cap_s=args.cap_s, max_iter=2000)
            for lg in (lg_fixed, lg_cont):
                lg["objective_ratio_to_planarize"] = lg["objective_m2"] / al["objective_m2"]
                t = lg["time_to_1e-6_s"]
                t_al = al["time_to_1e-6_s"]
                lg["time_ratio_to_planarize"] = t / t_al if t and t_al else None
            row = {
                "net": name, "n": n, "faces": mesh.n_faces, "vertices": mesh.n_vertices,
                "input_planarity_max": float(mesh.face_planarity()[1].max()),
                "planarize": al,
                "local_global_fixed": lg_fixed,
                "local_global_continuation": lg_cont,
            }
            rows.append(row)

            def fmt(t):
                return f"{t:.3f}" if t is not None else "never"

            print(f"{name:8s} {n:3d} {mesh.n_faces:5d} | {fmt(al['time_to_1e-6_s']):>10s} "
                  f"{fmt(al['time_to_1e-9_s']):>8s} {al['iterations']:3d} | "
                  f"{fmt(lg_fixed['time_to_1e-6_s']):>16s} {fmt(lg_cont['time_to_1e-6_s']):>16s} "
                  f"{lg_cont['objective_ratio_to_planarize']:9.3f}", flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "benchmark": "planarize",
        "target_planarity": TARGET,
        "machine": {"python": platform.python_version(), "processor": platform.machine(),
                    "cpus": os.cpu_count(), "load_average_at_end": list(os.getloadavg()),
                    "MKL_NUM_THREADS": os.environ.get("MKL_NUM_THREADS"),
                    "planarization_pardiso_threads": PARDISO_THREADS},
        "notes": "times in s; planarity relative to the face's mean edge; objective = "
                 "sum |q - p|^2; local-global 'fixed' has kappa = 1e4, 'continuation' kappa "
                 "= 1 growing x1.5 per iteration; None = target not reached within the cap",
        "rows": rows,
        **extra,
    }, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
