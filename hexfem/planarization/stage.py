"""The planarization stage: the closest mesh with planar faces (Poranne et al. 2013)."""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..arrays import readonly as _ro
from ..errors import ConvergenceError, ConvergenceWarning, GeometryWarning, InputError
from ..net.polymesh import PolyMesh
from .convexity import FaceConvexity, face_convexity
from .local_global import _global_step, _plane_fit, local_global
from .problem import _check_fixed_coplanar, _prepare, _Problem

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

# Augmented Lagrangian parameters (scaled units: lengths in mean edges, weights of mean 1).
KAPPA0 = 1e3  # initial penalty
KAPPA_MAX = 1e6  # beyond it round-off in kappa * c (~1e-16 kappa) spoils the multipliers
KAPPA_GROWTH = 10.0  # penalty increase when |c| did not fall by DECREASE
DECREASE = 0.25
MAX_INNER = 50  # inner steps before an outer update is forced
C_FLOOR = 1e-12  # constraint violation (mean edges) treated as round-off
STALL = 40  # iterations without halving the stationarity (once planar) before giving up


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



# ====================================================================== constrained model
class _Model:
    """Objective, constraints and derivatives on x = (free q_i; per face n_j, e_j).

    Corner constraint: ``n_j . (q_i - r_j) + e_j = 0`` with r_j the face's fixed reference
    point (so that e_j stays O(1)); normalisation: ``(|n_j|^2 - 1) / 2 = 0``.
    """

    def __init__(self, prob: _Problem):
        mesh = prob.mesh
        self.prob = prob
        self.vi, self.fj = mesh.face_indices, mesh.halfedge_face
        self.N, self.F, self.M = mesh.n_vertices, mesh.n_faces, mesh.face_indices.size
        self.fid = -np.ones(self.N, dtype=np.int64)
        self.fid[prob.free] = np.arange(int(prob.free.sum()))
        self.nq = 3 * int(prob.free.sum())
        self.nx = self.nq + 4 * self.F
        self.nc = self.M + self.F
        self.cfree = prob.free[self.vi]
        self.qcol = (3 * self.fid[self.vi[self.cfree]])[:, None] + np.arange(3)  # (Mf, 3)
        self.ncol = (self.nq + 4 * np.arange(self.F))[:, None] + np.arange(3)  # (F, 3)
        self.ecol = self.nq + 4 * np.arange(self.F) + 3
        if prob.lap is not None:
            self.LtL = sp.csr_matrix(prob.lap.T @ prob.lap)
            fi = np.flatnonzero(prob.free)
            self.H_fair = 2 * prob.fairness * sp.kron(self.LtL[fi][:, fi], sp.identity(3))
        else:
            self.LtL = self.H_fair = None

    def split(self, x):
        q = self.prob.p.copy()
        q[self.prob.free] = x[: self.nq].reshape(-1, 3)
        planes = x[self.nq :].reshape(-1, 4)
        return q, planes[:, :3], planes[:, 3]

    def pack(self, q, n, e):
        return np.concatenate([q[self.prob.free].ravel(), np.column_stack([n, e]).ravel()])

    def objective(self, q) -> float:
        prob = self.prob
        dq = q - prob.p
        f = float(np.sum(prob.w * np.einsum("ij,ij->i", dq, dq)))
        if self.LtL is not None:
            lq = prob.lap @ q
            f += prob.fairness * float(np.sum(lq * lq))
        return f

    def gradient(self, q) -> np.ndarray:
        prob = self.prob
        g = 2 * prob.w[:, None] * (q - prob.p)
        if self.LtL is not None:
            g += 2 * prob.fairness * (self.LtL @ q)
        out = np.zeros(self.nx)
        out[: self.nq] = g[prob.free].ravel()
        return out

    def constraints(self, q, n, e) -> np.ndarray:
        rel = q[self.vi] - self.prob.ref[self.fj]
        corner = np.einsum("ij,ij->i", n[self.fj], rel) + e[self.fj]
        return np.concatenate([corner, 0.5 * (np.einsum("ij,ij->i", n, n) - 1.0)])

    def jacobian(self, q, n) -> sp.csr_matrix:
        M, F, fj, cf = self.M, self.F, self.fj, self.cfree
        rel = q[self.vi] - self.prob.ref[fj]
        m = np.arange(M)
        rows = np.concatenate(
            [np.repeat(m[cf], 3), np.repeat(m, 3), m, np.repeat(M + np.arange(F), 3)]
        )
        cols = np.concatenate(
            [self.qcol.ravel(), self.ncol[fj].ravel(), self.ecol[fj], self.ncol.ravel()]
        )
        vals = np.concatenate([n[fj[cf]].ravel(), rel.ravel(), np.ones(M), n.ravel()])
        return sp.csr_matrix((vals, (rows, cols)), shape=(self.nc, self.nx))

    def hessian(self, y, exact: bool, shift: float) -> sp.csr_matrix:
        """Hessian of f + y . c (exact) or of f alone (Gauss-Newton), plus ``shift * I``."""
        diag = np.full(self.nx, shift)
        diag[: self.nq] += np.repeat(2 * self.prob.w[self.prob.free], 3)
        if exact:
            diag[self.ncol.ravel()] += np.repeat(y[self.M :], 3)
        H = sp.diags(diag, format="csr")
        if self.H_fair is not None:
            H = H + sp.block_diag([self.H_fair, sp.csr_matrix((4 * self.F, 4 * self.F))])
        if exact:
            cf = self.cfree
            rows, cols = self.qcol.ravel(), self.ncol[self.fj[cf]].ravel()
            off = sp.csr_matrix((np.repeat(y[: self.M][cf], 3), (rows, cols)), shape=H.shape)
            H = H + off + off.T
        return sp.csr_matrix(H)


def _factor_spd(A: sp.spmatrix):
    """Symmetric LU without pivoting (LDL^T); None unless every pivot is positive."""
    if A.shape[0] == 0:
        return None
    try:
        lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError:  # exactly singular
        return None
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return None
    d = lu.U.diagonal()
    return lu if bool(np.all(np.isfinite(d)) and np.all(d > 0)) else None


def _solve_spd(A: sp.csr_matrix, rhs: np.ndarray, info: dict) -> np.ndarray | None:
    """Solve A x = rhs if A is positive definite (all LDL^T pivots positive), else None."""
    info["factorizations"] += 1
    lu = _factor_spd(A)
    if lu is None:
        return None
    x = lu.solve(rhs)
    return x if np.all(np.isfinite(x)) else None


def _auglag(model: _Model, x, *, tol, optimality_tol, max_iter, monitor):
    """Augmented Lagrangian method with Newton / Gauss-Newton inner steps.

    For fixed multipliers lam and penalty kappa, ``L_A = f + lam . c + kappa/2 |c|^2`` is
    decreased by damped Newton steps: with the exact Hessian of L_A while it is positive
    definite (quadratic convergence near a minimum), else with its Gauss-Newton part
    ``H_f + kappa J^T J`` (positive definite), and an Armijo line search on L_A. When the
    inner gradient is small the multipliers are updated (lam += kappa c) if the constraint
    violation fell by a factor 4, otherwise kappa grows tenfold (Bertsekas 1982; Nocedal &
    Wright 2006, Alg. 17.4). The method needs no constraint qualification; the corner
    constraints lack one on nearly flat meshes.
    """
    lam = np.zeros(model.nc)
    kappa, c_target = KAPPA0, np.inf
    info = {"newton_steps": 0, "gauss_newton_steps": 0, "multiplier_updates": 0,
            "penalty_increases": 0, "backtracks": 0, "factorizations": 0}
    stationarity, iterations, inner_steps = np.inf, 0, 0
    skip = skip_next = 0  # after a failed Newton attempt, skip 1, 3, 7... attempts
    best = (np.inf, 0)  # best stationarity so far and its iteration

    def evaluate(xv):
        q, n, e = model.split(xv)
        c = model.constraints(q, n, e)
        return q, n, c, model.objective(q) + float(lam @ c) + 0.5 * kappa * float(c @ c)

    q, n, c, la = evaluate(x)
    for iterations in range(1, max_iter + 1):
        J = model.jacobian(q, n)
        y = lam + kappa * c
        grad = model.gradient(q) + J.T @ y
        JtJ = kappa * sp.csr_matrix(J.T @ J)
        damping = 1e-10 * kappa
        dx, exact = None, skip == 0
        if exact:  # Newton step if the exact Hessian of L_A is positive definite
            dx = _solve_spd(model.hessian(y, True, damping) + JtJ, -grad, info)
            exact = dx is not None
            skip = skip_next = 0 if exact else 2 * skip_next + 1
        else:
            skip -= 1
        while dx is None and damping < 1e6:  # Gauss-Newton: positive definite but for round-off
            dx = _solve_spd(model.hessian(y, False, damping) + JtJ, -grad, info)
            damping = max(1e-8, 100 * damping)
        if dx is None or not np.all(np.isfinite(grad)):
            log.warning("planarize: no usable step at iteration %d", iterations)
            break
        slope = float(grad @ dx)
        alpha = 1.0
        while True:  # Armijo backtracking on L_A
            xt = x + alpha * dx
            qt, nt, ct, lat = evaluate(xt)
            if lat <= la + 1e-4 * alpha * slope or alpha < 1e-8:
                break
            if abs(slope) <= 1e-13 * max(1.0, abs(la)):
                xt = x + dx  # the decrease is below the round-off of L_A: take the full step
                qt, nt, ct, lat = evaluate(xt)
                alpha = 1.0
                break
            alpha *= 0.5
            info["backtracks"] += 1
        x, q, n, c, la = xt, qt, nt, ct, lat
        info["newton_steps" if exact else "gauss_newton_steps"] += 1
        inner_steps += 1
        # -------------------------------------------- outer update of lam or kappa
        J = model.jacobian(q, n)
        g = model.gradient(q)
        inner = float(np.max(np.abs(g + J.T @ (lam + kappa * c)), initial=0.0))
        c_inf = float(np.max(np.abs(c), initial=0.0))
        if (inner <= max(0.5 * optimality_tol, 0.1 * kappa * c_inf) or alpha < 1e-8
                or inner_steps >= MAX_INNER):
            if c_inf > c_target and c_inf > C_FLOOR and kappa < KAPPA_MAX:
                kappa = min(KAPPA_MAX, kappa * KAPPA_GROWTH)
                info["penalty_increases"] += 1
            else:
                lam = lam + kappa * c
                c_target = DECREASE * c_inf
                info["multiplier_updates"] += 1
            inner_steps = 0
            skip = skip_next = 0
            q, n, c, la = evaluate(x)
        stationarity = float(np.max(np.abs(g + J.T @ lam), initial=0.0))
        pl = monitor(iterations, x, stationarity)
        log.debug("planarize %d: planarity %.3g stationarity %.3g inner %.3g step %.3g "
                  "kappa %.0e %s", iterations, pl, stationarity, inner, alpha, kappa,
                  "newton" if exact else "gauss-newton")
        if pl <= tol and stationarity <= optimality_tol:
            break
        if stationarity < 0.5 * best[0]:
            best = (stationarity, iterations)
        elif pl <= tol and iterations - best[1] >= STALL:
            info["stalled"] = True  # planar, but the gradient stopped falling: round-off floor
            break
    info["kappa"] = kappa
    return x, lam, iterations, stationarity, info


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
    model = _Model(prob)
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
        n, d = _plane_fit(prob, q)
        x = model.pack(q, n, d + np.einsum("ij,ij->i", n, prob.ref))

        def monitor(k, xk, st):
            pl = float(_planarity(prob, model.split(xk)[0]).max())
            record("solve", k, pl, st)
            return pl

        x, _, iterations, stationarity, solver_info = _auglag(
            model, x, tol=tol, optimality_tol=optimality_tol, max_iter=max_iter, monitor=monitor
        )
        t_solve = time.perf_counter() - t0
        q, n, e = model.split(x)
        norm = np.linalg.norm(n, axis=1)
        norm = np.where(norm > 0, norm, 1.0)
        normals = n / norm[:, None]
        # n.(q - r) + e = 0 in scaled units  ->  n.x + d = 0 in metres, x = centre + h q
        offsets = prob.h * e / norm - np.einsum("ij,ij->i", normals, prob.to_metres(prob.ref))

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
        warnings.warn(msg, ConvergenceWarning, stacklevel=2)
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
            "curved) regions: change the form there, or accept these panels",
            GeometryWarning,
            stacklevel=3,
        )
    deg = shape.degenerate_faces
    if deg.size:
        warnings.warn(
            f"{deg.size} face(s) have (near) zero area ({_ids(deg)}); their planes are "
            "ill-defined",
            GeometryWarning,
            stacklevel=3,
        )
