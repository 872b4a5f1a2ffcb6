"""Run COMPAS's compas_dr (dr_numpy) on a spring net saved by bench_formfind.py; time it.

Run with an interpreter that has compas_dr installed (it need not have hexfem):

    python bench/compas_dr_run.py NET.npz OUT.npz

NET.npz holds ``vertices`` (V, 3), ``pairs`` (S, 2), ``stiffness`` K (S,) in N/m,
``rest_length`` L (S,) in m, ``loads`` (V, 3) in N, ``fixed`` (k,) ids, ``tol`` (the absolute
residual |R_free|_2 in N to stop at), ``kmax``, ``time_limit`` (wall s) and ``cpu_limit``
(CPU s of this process): the run is stopped at the first limit reached, from its
callback, and says so. compas_dr models each edge as a bar of axial stiffness
EA = E A over its initial length linit, force EA (l - linit) / linit, with its own
A = 3.14159 r^2 (not pi r^2): with linit = L, r = 1 and E = K L / 3.14159 that is the
spring K (l - L) exactly (E = K L / pi would make every spring 8.4e-7 too soft, a
residual floor of about that size against the true springs). Its stopping tests are
tol1 on |R_free|_2 and tol2 on the step; tol2 is set to 0 so only the residual stops it.
OUT.npz gets the positions, the iterations, the wall and CPU time of dr_numpy alone,
whether a limit stopped it, and its history (step, |R_free|_2 in N, wall s, CPU s) every
``HISTORY_EVERY`` steps; a line on stderr every 2000 steps shows the residual.
"""

import sys
import time

import numpy as np
from compas_dr.numdata import InputData
from compas_dr.solvers import dr_numpy

#: compas_dr's cross-section area of a bar of radius r is this times r^2 (its own constant).
COMPAS_PI = 3.14159
HISTORY_EVERY = 50


def main(src: str, dst: str) -> None:
    net = np.load(src)
    stiffness, rest = net["stiffness"], net["rest_length"]
    s = len(stiffness)
    data = InputData(
        vertices=net["vertices"].tolist(), edges=[tuple(p) for p in net["pairs"].tolist()],
        fixed=net["fixed"].tolist(), loads=net["loads"].tolist(), qpre=[0.0] * s,
        fpre=[0.0] * s, lpre=[0.0] * s, linit=rest.tolist(),
        E=(stiffness * rest / COMPAS_PI).tolist(), radius=[1.0] * s,
    )
    steps = []
    history = []
    limit, cpu_limit = float(net["time_limit"]), float(net["cpu_limit"])
    t0, c0 = time.perf_counter(), time.process_time()

    def callback(k, x, crit1, crit2, args):
        steps.append(k)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if k % HISTORY_EVERY == 0:
            history.append((k, crit1, wall, cpu))
        if k % 2000 == 0:
            print(f"compas_dr: step {k}, |R| {crit1:.3g} N, {wall:.1f} s wall, {cpu:.1f} s CPU",
                  file=sys.stderr, flush=True)
        if wall > limit or cpu > cpu_limit:
            history.append((k, crit1, wall, cpu))
            raise TimeoutError

    stopped = False
    try:
        x = dr_numpy(data, kmax=int(net["kmax"]), tol1=float(net["tol"]), tol2=0.0,
                     callback=callback).xyz
    except TimeoutError:
        stopped, x = True, data.vertices  # dr_numpy moves the input's array in place
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    np.savez(dst, positions=np.asarray(x, dtype=np.float64), iterations=len(steps),
             time_s=elapsed, cpu_s=cpu, stopped=stopped, history=np.asarray(history, dtype=np.float64))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
