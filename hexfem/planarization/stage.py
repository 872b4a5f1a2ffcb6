"""The planarization stage: the closest mesh with planar faces (Poranne et al. 2013)."""

from __future__ import annotations

import logging
import threading
import time
import warnings
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import scipy.sparse as sp

from .. import linalg
from ..arrays import readonly as _ro
from ..errors import ConvergenceError, ConvergenceWarning, GeometryWarning, InputError, SingularSystemError
from ..net.polymesh import PolyMesh
from .convexity import FaceConvexity, face_convexity
from .local_global import _global_step, _plane_fit, local_global
from .problem import _check_fixed_coplanar, _prepare, _Problem
from .solver import Model, solve
from ..validation import caller_stacklevel

__all__ = [
    "Planarized",
    "FaceConvexity",
    "planarize",
    "face_convexity",
    "local_global",
    "DEFAULT_TOL",
]

log = logging.getLogger("hexfem")

#: Default planarity tolerance: largest corner-to-plane distance / mean edge length.
DEFAULT_TOL = 1e-9



# ====================================================================== result
@dataclass(frozen=True, eq=False)
class Planarized:
    """The planarized mesh Q and its diagnostics.

    Attributes
    ----------
    mesh : PolyMesh
        Q: the input faces on the new vertex positions (m).
    normals, offsets : (F, 3), (F,)
        The face planes ``n_j . x + d_j = 0`` found by the solver (|n_j| = 1, d_j in m).
    planarity_m, planarity : (F,)
        Per face: largest corner distance to its least-squares plane, in m and divided by
        the face's mean edge length (:meth:`PolyMesh.face_planarity`).
    closeness_m : (N,)
        |q_i - p_i| in m.
    input_planarity : (F,)
        Relative planarity of the input.
    objective : float
        sum_i w_i |q_i - p_i|^2 (+ fairness term) in m^2 (weights normalised to mean 1).
    stationarity : float
        Infinity norm of the gradient of the Lagrangian, in mean-edge units.
    iterations, warm_start_iterations : int
        Solver (inner Newton / Gauss-Newton) iterations and warm-start iterations.
    converged : bool
        ``planarity.max() <= tol`` and ``stationarity <= optimality_tol``.
    tol, optimality_tol : float
    fixed : (k,) int
        Fixed vertex ids (they are exactly at their input position).
    shape : FaceConvexity
        Convexity / self-intersection / degeneracy of the faces of Q.
    input_shape : FaceConvexity
        The same for the input mesh.
    timings : dict
        Wall-clock seconds: ``warm_start``, ``solve``, ``total``.
    history : list of dict
        Per iteration: ``stage`` ("start", "warm", "solve"), ``iteration``, ``planarity_max``,
        ``stationarity``, ``time_s`` since the start.
    solver : dict
        Solver counters: Newton and Gauss-Newton steps, multiplier updates, final penalty.
    """

    mesh: PolyMesh
    normals: np.ndarray
    offsets: np.ndarray
    planarity_m: np.ndarray
    planarity: np.ndarray
    closeness_m: np.ndarray
    input_planarity: np.ndarray
    objective: float
    stationarity: float
    iterations: int
    warm_start_iterations: int
    converged: bool
    tol: float
    optimality_tol: float
    fixed: np.ndarray
    shape: FaceConvexity
    input_shape: FaceConvexity
    timings: dict = field(default_factory=dict)
    history: list = field(default_factory=list)
    solver: dict = field(default_factory=dict)

    @property
    def vertices(self) -> np.ndarray:
        return self.mesh.vertices

    @property
    def n_faces(self) -> int:
        return int(self.planarity.size)

    @property
    def planarity_max(self) -> float:
        return float(self.planarity.max()) if self.planarity.size else 0.0

    @property
    def planarity_mean(self) -> float:
        return float(self.planarity.mean()) if self.planarity.size else 0.0

    @property
    def planarity_max_m(self) -> float:
        return float(self.planarity_m.max()) if self.planarity_m.size else 0.0

    @property
    def closeness_max_m(self) -> float:
        return float(self.closeness_m.max()) if self.closeness_m.size else 0.0

    @property
    def closeness_mean_m(self) -> float:
        return float(self.closeness_m.mean()) if self.closeness_m.size else 0.0

    def summary(self) -> dict:
        """Figures for the JSON summary (what ``hexfem planarize`` writes)."""
        s, s0 = self.shape, self.input_shape
        return {
            "planarity_max": self.planarity_max,
            "planarity_max_m": self.planarity_max_m,
            "planarity_mean": self.planarity_mean,
            "input_planarity_max": float(np.max(self.input_planarity, initial=0.0)),
            "input_planarity_mean": float(np.mean(self.input_planarity)) if self.n_faces else 0.0,
            "closeness_max_m": self.closeness_max_m,
            "closeness_mean_m": self.closeness_mean_m,
            "objective_m2": self.objective,
            "stationarity": self.stationarity,
            "iterations": self.iterations,
            "warm_start_iterations": self.warm_start_iterations,
            "converged": self.converged,
            "tol": self.tol,
            "optimality_tol": self.optimality_tol,
            "time_s": self.timings.get("total", 0.0),
            "timings_s": dict(self.timings),
            "fixed_vertices": self.fixed.tolist(),
            "nonconvex_faces": s.nonconvex_faces.tolist(),
            "nonconvex_count": int(s.nonconvex_faces.size),
            "self_intersecting_faces": s.self_intersecting_faces.tolist(),
            "self_intersecting_count": int(s.self_intersecting_faces.size),
            "degenerate_faces": s.degenerate_faces.tolist(),
            "input_nonconvex_faces": s0.nonconvex_faces.tolist(),
            "face_planarity": self.planarity.tolist(),
            "face_planarity_m": self.planarity_m.tolist(),
            "solver": dict(self.solver),
            "history": list(self.history),
        }



# ====================================================================== linear algebra
def _factor_spd(A: sp.spmatrix):
    """SuperLU's L D L^T (``linalg.factorize(method='splu')``); None unless every pivot is
    positive (its pivots decide whether the exact Hessian is usable)."""
    if A.shape[0] == 0:
        return None
    try:
        factor = linalg.factorize(A, definite=False, method="splu")
    except SingularSystemError:  # exactly singular
        return None
    if factor.negative != 0:  # a negative or non-finite pivot, or rows interchanged
        return None
    return factor


_CACHE = threading.local()  # one PARDISO analysis cache per thread (a handle is not re-entrant)
PARDISO_MIN_SIZE = 2000  # below this SuperLU is faster than pardiso's threads
# One MKL thread: the systems are small (form-found n = 90: 3918 unknowns, 79k entries), where
# two threads cost more than they share (measured at load 4: factorisation 17 -> 10 ms, a solve
# 4.8 -> 0.75 ms); no refinement steps (a Newton step needs none; the residual is checked below).
PARDISO_THREADS = 1


def _factorize(full: sp.csr_matrix, upper: sp.csr_matrix, info: dict):
    """Factorise ``full`` if it is positive definite: a function solving ``full x = b``, or None.

    Large systems use PARDISO's Cholesky through :func:`hexfem.linalg.factorize`, keeping the
    ordering and symbolic analysis across the steps of a solve in a
    :class:`hexfem.linalg.AnalysisCache` (the pattern is fixed); small ones, or without
    pypardiso, :func:`_factor_spd`. A solution whose residual exceeds 1e-6 of the right-hand
    side counts as a failure.
    """
    info["factorizations"] += 1
    if full.shape[0] >= PARDISO_MIN_SIZE and linalg.pardiso_available():
        cache = getattr(_CACHE, "cache", None)
        if cache is None:
            cache = _CACHE.cache = linalg.AnalysisCache()
        try:
            factor = linalg.factorize(full, definite=True, method="pardiso", what="planarization Hessian",
                                      cache=cache, upper=upper, refinement=0, threads=PARDISO_THREADS)
        except SingularSystemError:  # not positive definite
            return None
    else:
        factor = _factor_spd(full)
        if factor is None:
            return None
    raw = factor.solve

    def solve(b: np.ndarray) -> np.ndarray | None:
        x = raw(b)
        ok = np.all(np.isfinite(x)) and np.linalg.norm(full @ x - b) <= 1e-6 * np.linalg.norm(b)
        return x if ok else None

    return solve


# ====================================================================== the stage
def _planarity(prob: _Problem, q: np.ndarray) -> np.ndarray:
    return prob.mesh.with_vertices(prob.to_metres(q)).face_planarity()[1]


def planarize(
    mesh: PolyMesh,
    *,
    fixed: str | Sequence[int] | np.ndarray | None = None,
    weights: np.ndarray | None = None,
    fairness: float = 0.0,
    tol: float = DEFAULT_TOL,
    optimality_tol: float = 1e-8,
    max_iter: int = 200,
    warm_start_iter: int = 0,
    warm_start_kappa: float = 10.0,
    on_fail: str = "raise",
    check_shape: bool = True,
) -> Planarized:
    """Move the vertices as little as possible so that every face is planar.

    Solves ``min sum_i w_i |q_i - p_i|^2 + fairness * sum_interior |(L q)_i|^2`` subject
    to ``n_j . q_i + d_j = 0`` for every corner (i, j) of every face j and ``|n_j| = 1``,
    over the vertices q and the face planes (n_j, d_j) (Poranne et al. 2013), with an
    augmented Lagrangian method whose inner steps are Newton steps on the sparse system
    (planes eliminated face by face) while the Hessian is positive definite, and
    Gauss-Newton steps otherwise. Fixed vertices are eliminated from the unknowns.

    Parameters
    ----------
    mesh : PolyMesh
        Control mesh P (m); faces of any size.
    fixed : str or sequence of int, optional
        Vertices that stay exactly in place: a selector (``'none'``, ``'boundary'``,
        ``'corners'``, ``'0,5,9'``, ``'x=0'``) or vertex ids.
    weights : (N,) float, optional
        Positive closeness weight of every vertex (normalised to mean 1); default all 1.
    fairness : float, optional
        Weight of the umbrella-Laplacian fairness term on interior vertices (default 0).
    tol : float, optional
        Planarity tolerance: the largest corner distance to the face's least-squares plane
        divided by the face's mean edge length (default 1e-9).
    optimality_tol : float, optional
        Tolerance on the gradient of the Lagrangian, in mean-edge units (default 1e-8).
    max_iter : int, optional
        Limit on the inner (Newton / Gauss-Newton) iterations (default 200).
    warm_start_iter : int, optional
        Local-global iterations (plane fit, global least squares) run first (default 0:
        the augmented Lagrangian method does not need them).
    warm_start_kappa : float, optional
        Planarity weight of the warm start's global step (default 10).
    on_fail : {'raise', 'warn'}
        Raise :class:`ConvergenceError` or warn :class:`ConvergenceWarning` when the
        tolerances are not met within ``max_iter``.
    check_shape : bool, optional
        Warn (:class:`GeometryWarning`) about non-convex, self-intersecting and degenerate
        faces of the result (default True).

    Returns
    -------
    Planarized
    """
    if not isinstance(mesh, PolyMesh):
        raise InputError(f"mesh must be a PolyMesh, got {type(mesh).__name__}")
    for name, value in (("tol", tol), ("optimality_tol", optimality_tol),
                        ("warm_start_kappa", warm_start_kappa)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not (
            np.isfinite(value) and value > 0
        ):
            raise InputError(f"{name} must be a positive finite number, got {value!r}")
    for name, value, low in (("max_iter", max_iter, 1), ("warm_start_iter", warm_start_iter, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise InputError(f"{name} must be an integer >= {low}, got {value!r}")
    if on_fail not in ("raise", "warn"):
        raise InputError(f"on_fail must be 'raise' or 'warn', got {on_fail!r}")

    t_start = time.perf_counter()
    prob = _prepare(mesh, fixed, weights, fairness)
    _check_fixed_coplanar(mesh, prob.free, tol)
    _, input_rel = mesh.face_planarity()
    pl0 = float(input_rel.max()) if input_rel.size else 0.0
    history: list[dict] = []

    def record(stage, k, pl, st):
        history.append({"stage": stage, "iteration": k, "planarity_max": float(pl),
                        "stationarity": float(st), "time_s": time.perf_counter() - t_start})

    record("start", 0, pl0, np.nan)
    q = prob.p.copy()
    warm_done = iterations = 0
    stationarity, solver_info = 0.0, {}
    t_warm = t_solve = 0.0
    if pl0 <= tol and prob.lap is None:
        # P is feasible with objective 0: the global minimum. Return it untouched.
        normals, offsets, _ = mesh.face_planes()
    else:
        t0 = time.perf_counter()
        for warm_done in range(1, warm_start_iter + 1):
            q = _global_step(prob, q, *_plane_fit(prob, q), warm_start_kappa)
            record("warm", warm_done, _planarity(prob, q).max(), np.nan)
        t_warm = time.perf_counter() - t0
        t0 = time.perf_counter()
        model = Model(prob)
        n, off = _plane_fit(prob, q)
        e = off + np.einsum("ij,ij->i", n, prob.ref)

        def monitor(k, d, pl, st):
            record("solve", k, pl, st)

        info = {"factorizations": 0}

        def factorize(full, upper):  # the solver's protocol
            return _factorize(full, upper, info)

        d, n, e, _, iterations, stationarity, _, solver_info = solve(
            model, q - prob.p, n, e, tol=tol, optimality_tol=optimality_tol,
            max_iter=max_iter, monitor=monitor, factor=factorize,
        )
        solver_info["factorizations"] = info["factorizations"]
        t_solve = time.perf_counter() - t0
        q = prob.p + d
        normals = n
        # n.(q - r) + e = 0 in scaled units  ->  n.x + d = 0 in metres, x = centre + h q
        offsets = prob.h * e - np.einsum("ij,ij->i", normals, prob.to_metres(prob.ref))

    qm = prob.to_metres(q) if iterations else mesh.vertices.copy()
    qm[~prob.free] = mesh.vertices[~prob.free]  # bit-exact, not round-tripped via scaling
    out = mesh.with_vertices(qm)
    absolute, relative = out.face_planarity()
    closeness = np.linalg.norm(qm - mesh.vertices, axis=1)
    objective = float(np.sum(prob.w * closeness**2))
    if prob.lap is not None:
        lq = prob.lap @ qm
        objective += prob.fairness * float(np.sum(lq * lq))
    planarity_max = float(relative.max()) if relative.size else 0.0
    converged = planarity_max <= tol and (iterations == 0 or stationarity <= optimality_tol)
    shape = face_convexity(out)
    input_shape = face_convexity(mesh)
    result = Planarized(
        mesh=out, normals=_ro(normals), offsets=_ro(offsets), planarity_m=absolute,
        planarity=relative, closeness_m=_ro(closeness), input_planarity=input_rel,
        objective=objective, stationarity=stationarity, iterations=iterations,
        warm_start_iterations=warm_done, converged=bool(converged), tol=float(tol),
        optimality_tol=float(optimality_tol), fixed=np.flatnonzero(~prob.free),
        shape=shape, input_shape=input_shape,
        timings={"warm_start": t_warm, "solve": t_solve, "total": time.perf_counter() - t_start},
        history=history, solver=solver_info,
    )
    log.info(
        "planarize: planarity %.3g -> %.3g of the mean edge in %d iterations, closeness max "
        "%.3g m, %.2f s", pl0, planarity_max, iterations, result.closeness_max_m,
        result.timings["total"],
    )
    if check_shape:
        _warn_shape(shape, input_shape)
    if not converged:
        msg = (
            f"planarity {planarity_max:.3g} (tol {tol:g}), stationarity {stationarity:.3g} "
            f"(tol {optimality_tol:g}) after {iterations} iterations; raise max_iter or tol"
        )
        if on_fail == "raise":
            raise ConvergenceError(msg)
        warnings.warn(msg, ConvergenceWarning, stacklevel=caller_stacklevel())
    return result


def _ids(a: np.ndarray, limit: int = 8) -> str:
    s = ", ".join(str(int(i)) for i in a[:limit])
    return s + (", ..." if a.size > limit else "")


def _warn_shape(shape: FaceConvexity, input_shape: FaceConvexity) -> None:
    bad = shape.nonconvex_faces
    if bad.size:
        cross = shape.self_intersecting_faces
        new = np.setdiff1d(bad, input_shape.nonconvex_faces)
        warnings.warn(
            f"{bad.size} planarized face(s) are non-convex ({_ids(bad)}); {cross.size} of them "
            f"self-intersect (bow-ties: {_ids(cross) or 'none'}); {new.size} became so in "
            "planarization. Convex planar hexagons cannot exist on saddle-shaped (negatively "
            "curved) regions: change the form there, raise the fairness weight (it straightens "
            "dented boundary panels at the price of larger moves), or accept these panels",
            GeometryWarning,
            stacklevel=caller_stacklevel(),
        )
    deg = shape.degenerate_faces
    if deg.size:
        warnings.warn(
            f"{deg.size} face(s) have (near) zero area ({_ids(deg)}); their planes are "
            "ill-defined",
            GeometryWarning,
            stacklevel=caller_stacklevel(),
        )
