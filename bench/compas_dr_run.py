"""Run COMPAS's compas_dr (dr_numpy) on a spring net saved by bench_formfind.py; time it.

Run with an interpreter that has compas_dr installed (it need not have hexfem):

    python bench/compas_dr_run.py NET.npz OUT.npz

NET.npz holds ``vertices`` (V, 3), ``pairs`` (S, 2), ``stiffness`` K (S,) in N/m,
``rest_length`` L (S,) in m, ``loads`` (V, 3) in N, ``fixed`` (k,) ids, ``tol`` (the absolute
residual |R_free|_2 in N to stop at), ``kmax`` and ``time_limit`` (s: the run is stopped
there, from its callback, and says so). compas_dr models each edge as a bar of
axial stiffness EA = E pi r^2 over its initial length linit, force EA (l - linit) / linit:
with linit = L, r = 1 and E = K L / pi that is the spring K (l - L). Its stopping tests are
tol1 on |R_free|_2 and tol2 on the step; tol2 is set to 0 so only the residual stops it.
OUT.npz gets the positions, the iterations, the wall time of dr_numpy alone and whether
the time limit stopped it; a line on stderr every 2000 iterations shows the residual.
"""

import sys
import time

import numpy as np
from compas_dr.numdata import InputData
from compas_dr.solvers import dr_numpy


def main(src: str, dst: str) -> None:
    net = np.load(src)
    stiffness, rest = net["stiffness"], net["rest_length"]
    s = len(stiffness)
    data = InputData(
        vertices=net["vertices"].tolist(), edges=[tuple(p) for p in net["pairs"].tolist()],
        fixed=net["fixed"].tolist(), loads=net["loads"].tolist(), qpre=[0.0] * s,
        fpre=[0.0] * s, lpre=[0.0] * s, linit=rest.tolist(),
        E=(stiffness * rest / np.pi).tolist(), radius=[1.0] * s,
    )
    steps = []
    limit = float(net["time_limit"])
    t0 = time.perf_counter()

    def callback(k, x, crit1, crit2, args):
        steps.append(k)
        if k % 2000 == 0:
            print(f"compas_dr: step {k}, |R| {crit1:.3g} N, {time.perf_counter() - t0:.1f} s",
                  file=sys.stderr, flush=True)
        if time.perf_counter() - t0 > limit:
            raise TimeoutError

    stopped = False
    try:
        x = dr_numpy(data, kmax=int(net["kmax"]), tol1=float(net["tol"]), tol2=0.0,
                     callback=callback).xyz
    except TimeoutError:
        stopped, x = True, data.vertices  # dr_numpy moves the input's array in place
    elapsed = time.perf_counter() - t0
    np.savez(dst, positions=np.asarray(x, dtype=np.float64), iterations=len(steps),
             time_s=elapsed, stopped=stopped)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
