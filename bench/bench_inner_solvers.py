"""The inner linear solver of form finding and planarization: PARDISO against CHOLMOD.

Issue 20 asks whether another sparse Cholesky (CHOLMOD, through scikit-sparse) would bring
the two ratio goals within reach. This script records the symmetric systems that the two
stages factorise on their benchmark nets (form finding: ``form_find`` of the n = 90 net on
its six corners to 1e-10, as bench/bench_formfind.py; planarization: the form-found n = 90
net to 1e-9, as bench/bench_planarize.py) and replays each sequence in this process with:

* ``pardiso``: what hexfem uses, :func:`hexfem.linalg.factorize` with an
  :class:`~hexfem.linalg.AnalysisCache` (analysis once per sparsity pattern, a numerical
  Cholesky per matrix, no refinement), on one MKL thread and on MKL's default threads;
* ``cholmod_supernodal`` / ``cholmod_simplicial``: scikit-sparse's ``analyze`` once per
  pattern (AMD ordering) and ``cholesky_inplace`` per matrix (supernodal L L^T, which
  refuses an indefinite matrix; simplicial L D L^T, judged positive definite by D > 0).

Every matrix is factorised and solved against its right-hand side (form finding: the
captured residual; planarization: the solves per factorisation the solver made, on a fixed
vector), the largest relative residual of the solutions recorded (the stages accept
<= ``hexfem.linalg.STEP_RESIDUAL_LIMIT``) and the verdicts (positive definite or not)
compared with PARDISO's. Times are
medians of ``--repeat`` interleaved replays, wall and CPU, each as a ratio to the stage's
own reference measured in this process: one force-density solve of the n = 90 net
(``hexfem.linalg.linear_solve``) and 100 plain local-global iterations of the form-found net.

CHOLMOD needs scikit-sparse built against SuiteSparse: 0.5.0 needs SuiteSparse 7 (Debian
bookworm ships 5.12: it does not compile), 0.4.16 builds against libsuitesparse-dev 5.12
(``pip install scikit-sparse==0.4.16``); Debian's CHOLMOD calls the reference BLAS unless an
optimised one is installed (libopenblas0-pthread). Without it the CHOLMOD rows say why they
are missing and the PARDISO rows are still measured.

Writes bench/results/inner_solvers.json.
Usage: python bench/bench_inner_solvers.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from bench_formfind import force_density_system  # noqa: E402
from common import write_results  # noqa: E402

from hexfem import GeometryWarning, hexagon_net  # noqa: E402
from hexfem import linalg  # noqa: E402
from hexfem.formfinding import form_find, solvers  # noqa: E402
from hexfem.planarization import local_global, planarize, stage  # noqa: E402

RESIDUAL = linalg.STEP_RESIDUAL_LIMIT  # the stages' own acceptance of a solution (relative residual)


def capture_formfind():
    """The systems Newton factorises on the n = 90 corner net: [(matrix, rhs)], and the net."""
    mesh = hexagon_net(90).mesh
    seen = []
    original = solvers.factor_solve

    def record(a, b, **kwargs):
        seen.append((sp.csr_matrix(a, copy=True), np.array(b, dtype=float)))
        return original(a, b, **kwargs)

    solvers.factor_solve = record
    try:
        res = form_find(mesh, supports="corners", check_stability=False, tol=1e-10)
    finally:
        solvers.factor_solve = original
    return seen, res


def capture_planarize(mesh):
    """The plane systems planarize factorises on ``mesh``: [(matrix, rhs)] and the solves made."""
    seen = []
    solves = [0]
    original = stage._factorize

    def record(full, upper, info):
        seen.append((sp.csr_matrix(full, copy=True), None))
        solve = original(full, upper, info)
        if solve is None:
            return None

        def counted(b):
            solves[0] += 1
            return solve(b)

        return counted

    stage._factorize = record
    try:
        r = planarize(mesh, on_fail="warn")
    finally:
        stage._factorize = original
    rng = np.random.default_rng(0)
    rhs = rng.standard_normal(seen[0][0].shape[0])
    return [(a, rhs) for a, _ in seen], solves[0], r


def _residual(a, x, b) -> float:
    """Relative residual |a x - b| / |b| (infinite for a non-finite x)."""
    if not np.all(np.isfinite(x)):
        return np.inf
    return float(np.linalg.norm(a @ x - b) / np.linalg.norm(b))


def replay_pardiso(systems, solves_each, threads):
    """Factorise and solve every system in order; per system the relative residual of its
    solution, or None when the Cholesky refused it (not positive definite)."""
    verdicts = []
    with linalg.AnalysisCache() as cache:
        for a, b in systems:
            try:
                f = linalg.factorize(a, definite=True, method="pardiso", cache=cache, refinement=0,
                                     threads=threads)
            except linalg.SingularSystemError:
                verdicts.append(None)
                continue
            x = None
            for _ in range(solves_each):
                x = f.solve(b)
            verdicts.append(_residual(a, x, b))
    return verdicts


def cholmod_module():
    """scikit-sparse's cholmod module with the 0.4 API, or (None, the reason)."""
    try:
        from sksparse import cholmod
    except ImportError as exc:
        return None, f"scikit-sparse is not installed ({exc}); see this script's docstring"
    if not hasattr(cholmod, "analyze"):
        return None, "this scikit-sparse has no cholmod.analyze (the 0.4 API this script uses)"
    return cholmod, None


def replay_cholmod(systems, solves_each, mode, cholmod):
    verdicts = []
    factor, pattern = None, None
    for a, b in systems:
        csc = sp.csc_matrix(a)
        key = (csc.indptr.tobytes(), csc.indices.tobytes())
        if factor is None or key != pattern:
            factor, pattern = cholmod.analyze(csc, mode=mode, ordering_method="amd"), key
        try:
            factor.cholesky_inplace(csc)
        except cholmod.CholmodNotPositiveDefiniteError:
            verdicts.append(None)
            continue
        if mode == "simplicial" and not np.all(factor.D() > 0):  # L D L^T: D decides
            verdicts.append(None)
            continue
        x = None
        for _ in range(solves_each):
            x = factor(b)
        verdicts.append(_residual(a, x, b))
    return verdicts


def clock(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def blas_loaded() -> list[str]:
    """The BLAS libraries mapped into this process (which one CHOLMOD calls)."""
    try:
        with open("/proc/self/maps") as fh:
            names = {line.split()[-1] for line in fh if "blas" in line.lower() or "mkl_rt" in line}
    except OSError:
        return []
    return sorted(os.path.basename(n) for n in names if n.startswith("/"))


def run(name, systems, solves_each, reference, repeat, cholmod, reason):
    """The replays of one stage, interleaved, as medians and ratios to ``reference`` (a
    zero-argument callable: the stage's reference work)."""
    solvers_ = {"pardiso_1_thread": lambda: replay_pardiso(systems, solves_each, 1),
                "pardiso_default_threads": lambda: replay_pardiso(systems, solves_each, None)}
    if cholmod is not None:
        for mode in ("supernodal", "simplicial"):
            solvers_[f"cholmod_{mode}"] = (lambda m: lambda: replay_cholmod(systems, solves_each, m, cholmod))(mode)
    times = {k: ([], []) for k in ["reference", *solvers_]}
    verdicts = {}
    for _ in range(repeat):
        for key, fn in [("reference", reference), *solvers_.items()]:
            out, wall, cpu = clock(fn)
            times[key][0].append(wall)
            times[key][1].append(cpu)
            if key != "reference":
                verdicts[key] = out
    ref_wall, ref_cpu = (float(np.median(t)) for t in times["reference"])
    base = [x is None for x in verdicts["pardiso_1_thread"]]
    rows = []
    for key in solvers_:
        wall, cpu = (float(np.median(t)) for t in times[key])
        v = verdicts[key]
        solved = [x for x in v if x is not None]
        rows.append({"solver": key, "time_s": wall, "cpu_s": cpu, "times_s": times[key][0],
                     "cpu_times_s": times[key][1],
                     "time_ratio_to_reference": wall / ref_wall, "cpu_ratio_to_reference": cpu / ref_cpu,
                     "cpu_ratio_to_pardiso_1_thread": cpu / float(np.median(times["pardiso_1_thread"][1])),
                     "positive_definite": len(solved), "refused": len(v) - len(solved),
                     "max_relative_residual": max(solved, default=None),
                     "accepted": sum(x <= RESIDUAL for x in solved),
                     "same_verdicts_as_pardiso": [x is None for x in v] == base})
        print(f"{name:12s} {key:24s} {wall * 1e3:8.1f} ms (CPU {cpu * 1e3:7.1f} ms) = "
              f"{wall / ref_wall:6.2f} x reference (CPU {cpu / ref_cpu:5.2f} x); "
              f"positive definite {rows[-1]['positive_definite']} (residual <= "
              f"{rows[-1]['max_relative_residual']:.1e}), refused {rows[-1]['refused']}", flush=True)
    sizes = sorted({a.shape[0] for a, _ in systems})
    return {"systems": len(systems), "unknowns": sizes, "solves_per_factorization": solves_each,
            "reference_s": ref_wall, "reference_cpu_s": ref_cpu,
            "reference_times_s": times["reference"][0], "reference_cpu_times_s": times["reference"][1],
            "cholmod_missing": reason, "rows": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="interleaved replays per median (default 3)")
    args = ap.parse_args(argv)
    cholmod, reason = cholmod_module()
    load_start = list(os.getloadavg())
    systems, res = capture_formfind()
    lap, rhs = force_density_system(res)
    linalg.linear_solve(lap, rhs)  # loads MKL
    form = run("formfinding", systems, 1, lambda: linalg.linear_solve(lap, rhs), args.repeat, cholmod, reason)
    form["reference"] = "one force-density solve of the n = 90 net (hexfem.linalg.linear_solve)"
    form["newton_solver_stats"] = dict(res.equilibrium.solver_stats)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        mesh = form_find(hexagon_net(90).mesh).mesh
        plane, solves, r = capture_planarize(mesh)
    each = max(1, round(solves / max(1, len(plane))))
    plan = run("planarize", plane, each, lambda: local_global(mesh, kappa=1e4, max_iter=100), args.repeat,
               cholmod, reason)
    plan["reference"] = "100 plain local-global iterations of the form-found n = 90 net"
    plan["planarize_iterations"] = r.iterations
    plan["planarize_solves"] = solves
    write_results("inner_solvers", {
        "description": "the systems form finding and planarization factorise, replayed by PARDISO and "
                       "CHOLMOD in one process, as ratios to each stage's reference",
        "load_average_start": load_start, "load_average_end": list(os.getloadavg()),
        "blas_libraries": blas_loaded(),
        "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default"),
        "residual_limit": RESIDUAL,
        "scikit_sparse": None if cholmod is None else getattr(sys.modules.get("sksparse"), "__version__", "unknown"),
        "formfinding": form, "planarization": plan,
    })
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
