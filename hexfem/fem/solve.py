"""Stiffness solves: solver choice, mechanism and amplification checks over hexfem.linalg.

The factorisation, iterative refinement and backward-error limit are
:mod:`hexfem.linalg`'s (the one owner of pardiso); this module adds what is particular to a
stiffness matrix: rigid-body modes, the checks that name a mechanism or a stiffness contrast,
and the iterative cg-amg solver.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .. import linalg
from ..errors import ConvergenceError, InputError, SingularSystemError

__all__ = ["LinearSolve", "solve_spd", "available_solvers", "check_rigid_modes", "rigid_body_modes",
           "MECHANISM_HINT"]

log = logging.getLogger("hexfem")

#: What a singular stiffness matrix means and what to do, closing every such message.
MECHANISM_HINT = ("the supports leave the structure free to move (a mechanism) or some part is not "
                  "connected to a support; add supports or fix more components")
#: Amplification |K~| |x~| / |f~| of the Jacobi-scaled system (K~ = D^-1 K D^-1, x~ = D x,
#: f~ = D^-1 f, D = diag(K)^1/2) beyond which the system counts as singular: the solution
#: would carry fewer than about two correct digits in double precision. The scaling takes
#: out stiffness contrasts between parts (the unscaled |K| |x| / |f| grows with the contrast:
#: on a cantilever of two parts, 1.1e13 / 1.1e15 at contrasts of 1e6 / 1e8 with a stiff root,
#: whose scaled value stays 3.7e6), so that only a (near) mechanism reaches it.
AMPLIFICATION_LIMIT = 1e14
#: A factorisation failure names the stiffness contrast when diag(K) spans more than this
#: (an ordinary shell spans 1e6 ... 1e8 between rotations and translations; a 1e6 contrast
#: between parts about 1e12; pardiso fails near 1e17).
DIAGONAL_SPREAD_NOTE = 1e13


@dataclass(frozen=True, eq=False)
class LinearSolve:
    """Solution of K x = f with its diagnostics.

    Attributes
    ----------
    x : (n,)
    solver : str
        'pardiso', 'splu', 'cg-amg' (pyamg-preconditioned conjugate gradients).
    residual : float
        |K x - f| / |f| (infinity norms) after the solve and refinement. For thin shells this
        is dominated by rounding in K x (large shear terms cancel); ``info['backward_error']``
        |K x - f| / (|K| |x| + |f|) is the measure of the solve's accuracy.
    iterations : int
        Refinement steps (direct) or CG iterations.
    converged : bool
    time_s : float
    """

    x: np.ndarray
    solver: str
    residual: float
    iterations: int
    converged: bool
    time_s: float
    info: dict = field(default_factory=dict)
    #: The factorisation of K, open, when the solve was asked to keep it (``solve_spd(keep=True)``);
    #: its owner closes it.
    factor: object = field(default=None, repr=False)

    def to_dict(self) -> dict:
        out = {
            "name": self.solver,
            "residual": self.residual,
            "iterations": self.iterations,
            "converged": self.converged,
            "time_s": self.time_s,
        }
        out.update(self.info)
        return out


def available_solvers() -> tuple[str, ...]:
    """Solvers usable here, fastest direct one first."""
    out = ["pardiso"] if linalg.pardiso_available() else []
    out.append("splu")
    try:
        import pyamg  # noqa: F401

        out.append("cg-amg")
    except ImportError:
        pass
    return tuple(out)


def solve_spd(
    K: sp.spmatrix,
    f: np.ndarray,
    *,
    solver: str = "auto",
    near_nullspace: np.ndarray | None = None,
    rtol: float = 1e-10,
    maxiter: int = 2000,
    residual=None,
    keep: bool = False,
) -> LinearSolve:
    """Solve K x = f for a sparse symmetric positive-definite K.

    Parameters
    ----------
    K : (n, n) sparse
    f : (n,)
    solver : {'auto', 'pardiso', 'splu', 'cg-amg'}
        'auto' takes pardiso (Intel MKL, through pypardiso) when installed, else SuperLU.
        'cg-amg' is conjugate gradients preconditioned by pyamg smoothed aggregation
        (``near_nullspace``: rigid-body modes of the free DOFs), for very large models; it is
        not robust for thin shells and raises ConvergenceError when it stalls.
    rtol : float
        Relative residual target of 'cg-amg'.
    residual : callable, optional
        ``residual(x) -> f - K x`` computed more accurately than the sparse product (e.g.
        element by element with the rigid-body part of every element's displacement taken
        out, so that large stiffness terms do not cancel); used by the iterative refinement
        of the direct solvers.
    keep : bool
        Direct solvers: return the factorisation of K open in ``LinearSolve.factor`` (for more
        right-hand sides; the caller closes it), else it is freed.

    Raises
    ------
    SingularSystemError
        When the system is singular (a mechanism: the supports leave a motion free), or
        singular to working precision (backward error above ``linalg.BACKWARD_LIMIT``, or a
        Jacobi-scaled amplification above :data:`AMPLIFICATION_LIMIT`). An InputError.
    ConvergenceError
        When 'cg-amg' does not reach ``rtol`` in ``maxiter`` iterations.
    """
    names = available_solvers()
    choice = names[0] if solver == "auto" else solver
    if choice not in names:
        raise InputError(f"solver={solver!r} is not available; use 'auto' or one of {', '.join(names)}")
    K = sp.csr_matrix(K)
    f = np.asarray(f, dtype=float)
    n = K.shape[0]
    if n == 0:
        return LinearSolve(np.zeros(0), choice, 0.0, 0, True, 0.0)
    fnorm = float(np.linalg.norm(f))
    if fnorm == 0.0:
        return LinearSolve(np.zeros(n), choice, 0.0, 0, True, 0.0)
    t0 = time.perf_counter()
    info: dict = {}
    if choice == "cg-amg":
        x, iters, converged = _cg_amg(K, f, near_nullspace, rtol, maxiter)
        res = float(np.linalg.norm(K @ x - f) / fnorm)
        dt = time.perf_counter() - t0
        if not converged or not np.all(np.isfinite(x)):
            raise ConvergenceError(
                f"pyamg-preconditioned CG stopped at relative residual {res:.3g} after {iters} "
                f"iterations (target {rtol:g}); use solver='auto' (a direct solver)"
            )
        return LinearSolve(x, choice, res, iters, True, dt, info)

    diag = np.asarray(K.diagonal(), dtype=float)
    if not np.all(diag > 0):
        raise SingularSystemError(
            f"the stiffness matrix has {int(np.sum(~(diag > 0)))} degrees of freedom without stiffness: "
            "the supports leave the structure free to move (a mechanism) or some part is not "
            "connected; add supports or fix more components"
        )
    dsc = np.sqrt(diag)
    try:
        # no PARDISO refinement (MKL's default two steps, with the sparse product's residual): the
        # refinement below corrects with ``residual``, accurate where the product is not; measured on
        # the default pavilion's 331k DOFs: the same two steps, relative residual 8.2e-12 against
        # 1.0e-11, the solution 4e-13 apart, 8.2 against 11.4 s CPU
        factor = linalg.factorize(K, definite=True, method=choice, what="stiffness matrix", refinement=0)
    except SingularSystemError as exc:
        msg = f"{exc}; the supports leave the structure free to move (a mechanism)"
        spread = float(diag.max() / diag.min())
        if spread > DIAGONAL_SPREAD_NOTE:
            msg += (
                f"; or: the diagonal of the stiffness matrix spans a factor {spread:.2g}, a "
                "stiffness contrast between parts beyond what a double-precision factorisation "
                "resolves; reduce the contrast (e.g. model the stiff part as a support)"
            )
        raise SingularSystemError(msg) from None
    try:  # iterative refinement with the factorisation at hand (cheap)
        ref = linalg.solve_refined(factor, K, f, residual=residual, check=False)
    except BaseException:
        factor.close()
        raise
    if not keep:
        factor.close()
    x, res, back, steps = ref.x, ref.relative_residual, ref.backward_error, ref.steps
    dt = time.perf_counter() - t0
    absK = abs(K)
    knorm = float(absK.sum(axis=1).max())
    finf = float(np.abs(f).max())
    if np.all(np.isfinite(x)):
        amplification = knorm * float(np.abs(x).max()) / finf
        # row sums of |D^-1 K D^-1| without forming it: (|K| D^-1 1) / D
        scaled = (float((absK @ (1.0 / dsc) / dsc).max()) * float(np.abs(dsc * x).max())
                  / max(float(np.abs(f / dsc).max()), 1e-300))
    else:
        amplification = scaled = np.inf
    info = {"backward_error": back, "amplification": amplification, "amplification_scaled": scaled}
    if not linalg.backward_ok(back) or scaled > AMPLIFICATION_LIMIT:
        factor.close()
        raise SingularSystemError(
            f"the stiffness matrix is singular to working precision ({choice}: Jacobi-scaled "
            f"|K| |x| / |f| = {scaled:.3g}, backward error {back:.3g}): {MECHANISM_HINT}"
        )
    return LinearSolve(x, choice, res, steps, True, dt, info, factor if keep else None)


def _cg_amg(K, f, B, rtol, maxiter):
    import pyamg
    from scipy.sparse.linalg import cg

    ml = pyamg.smoothed_aggregation_solver(K, B=B, symmetry="hermitian", max_coarse=500)
    M = ml.aspreconditioner(cycle="V")
    count = [0]

    def cb(_):
        count[0] += 1

    x, code = cg(K, f, rtol=rtol, atol=0.0, maxiter=maxiter, M=M, callback=cb)
    return x, count[0], code == 0


def rigid_body_modes(nodes: np.ndarray, ndof: int) -> np.ndarray:
    """(P * ndof, 6) rigid-body modes (3 translations, 3 rotations about the centroid).

    ``ndof`` is 6 (shell: u and rotation per node) or 3 (solid: u only). Rotation modes are
    scaled by the size of the node cloud so that the columns have comparable norms.
    """
    nodes = np.asarray(nodes, dtype=float)
    p = len(nodes)
    c = nodes.mean(axis=0) if p else np.zeros(3)
    size = float(np.max(np.ptp(nodes, axis=0))) if p else 1.0
    size = size or 1.0
    r = (nodes - c) / size
    modes = np.zeros((p, ndof, 6))
    for i in range(3):
        modes[:, i, i] = 1.0
        axis = np.zeros(3)
        axis[i] = 1.0
        modes[:, :3, 3 + i] = np.cross(axis, r)
        if ndof == 6:
            modes[:, 3 + i, 3 + i] = 1.0 / size
    return modes.reshape(p * ndof, 6)


def check_rigid_modes(
    nodes: np.ndarray,
    elements: np.ndarray,
    fixed: np.ndarray,
    *,
    labels: tuple[str, ...] = ("ux", "uy", "uz", "rx", "ry", "rz"),
) -> None:
    """Raise InputError when the supports leave a rigid-body motion of some connected part free.

    Parameters
    ----------
    nodes : (P, 3)
    elements : (T, k) node ids
    fixed : (P, ndof) bool
        Fixed components per node.
    """
    p, ndof = fixed.shape
    k = elements.shape[1]
    rows = np.repeat(elements[:, 0], k)
    cols = elements.ravel()
    adj = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(p, p))
    n_comp, comp = connected_components(adj, directed=False)
    for c in range(n_comp):
        ids = np.flatnonzero(comp == c)
        modes = rigid_body_modes(nodes[ids], ndof).reshape(len(ids), ndof, 6)
        sel = modes[fixed[ids]]
        sv = np.linalg.svd(sel, compute_uv=False) if len(sel) else np.zeros(0)
        rank = int(np.sum(sv > 1e-8 * (sv[0] if sv.size else 1.0)))
        if rank < 6:
            where = nodes[ids].mean(axis=0)
            free = 6 - rank
            msg = (
                f"the supports leave {free} rigid-body motion{'s' if free > 1 else ''} free"
                + (f" of the part around ({where[0]:.3g}, {where[1]:.3g}, {where[2]:.3g}) m"
                   if n_comp > 1 else "")
                + f" ({int(fixed[ids].sum())} fixed components on {int(fixed[ids].any(1).sum())} "
                f"nodes): the structure is a mechanism; support more points or fix more of "
                f"{','.join(labels[:ndof])}"
            )
            raise InputError(msg)
