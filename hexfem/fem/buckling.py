"""Linear buckling of the flat-shell model: geometric stiffness and the smallest load factors.

The pre-buckling state is the linear solution u of a load combination; its membrane forces
N = (N_xx, N_yy, N_xy) (N/m, at the 2 x 2 Gauss points of every element, in the element's
plane) give the geometric stiffness

    K_G = sum_e int_e  sum_{c = x, y, z} grad(u_c)^T [[N_xx, N_xy], [N_xy, N_yy]] grad(u_c) dA,

the membrane-prestress term of all three displacement components, gradients taken in the
element plane (the standard flat-shell form: the w term is the plate's Kirchhoff/Mindlin
buckling operator, the in-plane terms matter where folded parts rotate). It is the same
scalar matrix for the three components, so it is invariant under the rotation to global axes.
Rotations carry no geometric stiffness. The load factors lambda solve

    (K + lambda K_G) phi = 0,

compression (N < 0) giving lambda > 0. They are found as the largest eigenvalues mu = 1/lambda
of K^-1 (-K_G) phi = mu phi, a shift-invert at sigma = 0 in scipy's generalised symmetric
Lanczos (``eigsh(-K_G, M=K, Minv=K^-1, which='LA')``): K is positive definite, K_G indefinite,
and every Lanczos step is one solve with the factorisation of K that the static solve already
made. ARPACK is asked for the 2k values of largest |mu| (the load factors of smallest
magnitude, either sign: they converge fast, away from the cluster mu ~ 0 of the rotations);
the positive ones are kept (negative lambda: buckling under the reversed load), and every
load factor not computed has |lambda| at least the largest computed (a lower bound when none
is positive). Each pair is checked by its residual |K phi + lambda K_G phi| / |K phi|.

With an estimate of lambda_1 (the screen's value on a coarser mesh, :mod:`hexfem.fem.design`),
the solve shifts to sigma below it: K + sigma K_G is factorised once more, and a Cholesky
factorisation that succeeds (no negative pivot) proves by Sylvester's law of inertia that no
load factor lies in (0, sigma) - the pencil K + lambda K_G is positive definite for
0 <= lambda < lambda_1. Lanczos on (K + sigma K_G)^-1 K (scipy's ``mode='buckling'``) then
finds the load factors nearest above sigma, which are the smallest positive ones, amplified
as lambda / (lambda - sigma): measured on the default pavilion's boxes (35k DOFs, near-double
lowest pair 263.5 / 266.9) 21 solves at sigma = 0.85 lambda_1 against 93 about 0. A shift at
or above lambda_1 is found by the factorisation (not positive definite) and halved, up to
:data:`SHIFT_TRIES` times, then the solve falls back to sigma = 0.

Cost. Every Lanczos step is one solve; none uses PARDISO's iterative refinement (MKL's default
of two steps per solve tripled its cost: 0.71 against 0.20 s CPU on the default pavilion's 331k
DOFs, the solution 2e-11 apart) - ARPACK asks for the eigenvalues to ``tol`` and every pair is
checked by its residual. The factorisations of K + sigma K_G of one mesh (every shift tried,
every combination, the certificates) may share one :class:`hexfem.linalg.AnalysisCache`
(``cache``): PARDISO orders and analyses their common pattern once, each later one is only
refactorised numerically (the analysis is 40 % of a factorisation's CPU time at 331k DOFs).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..errors import ConvergenceError, InputError

__all__ = ["BucklingResult", "geometric_stiffness", "linear_buckling", "certify_above", "RESIDUAL_LIMIT",
           "SHIFT_TRIES"]

log = logging.getLogger("hexfem")

#: Largest accepted relative residual |K phi + lambda K_G phi| / |K phi| of a buckling pair.
RESIDUAL_LIMIT = 1e-6
#: Shifts tried (each half the last) before a shifted solve falls back to sigma = 0.
SHIFT_TRIES = 3
#: Lanczos vectors of a shifted solve (at least 2k + 1): ARPACK's first pass costs that many solves.
SHIFTED_NCV = 10


@dataclass(frozen=True, eq=False)
class BucklingResult:
    """The smallest positive buckling load factors of one load combination.

    Attributes
    ----------
    name : str
        The combination.
    load_factors : (k,)
        Positive load factors, ascending: the combination times lambda_1 buckles.
    modes : (k, P, 3)
        Mode shapes (nodal translations), each scaled to a largest translation of 1.
    residuals : (k,)
        |K phi + lambda K_G phi| / |K phi| of every pair.
    converged : bool
    iterations : int
        Solves with the factorisation (Lanczos steps).
    time_s : float
    asked : int
        Modes asked for (fewer are returned when fewer load factors are positive).
    """

    name: str
    load_factors: np.ndarray
    modes: np.ndarray
    residuals: np.ndarray
    converged: bool
    iterations: int
    time_s: float
    asked: int = 0
    info: dict = field(default_factory=dict)
    #: (free DOFs, k) the eigenvectors on the free DOFs (rotations included): a start vector and a
    #: Rayleigh-quotient shift for another combination (:func:`linear_buckling` ``start_shift``).
    vectors: np.ndarray | None = field(default=None, repr=False)

    @property
    def governing(self) -> float:
        """lambda_1; without a positive load factor among those computed, the bound every
        load factor not computed exceeds (``info['lower_bound']``), inf when nothing is in
        compression."""
        if len(self.load_factors):
            return float(self.load_factors[0])
        return float(self.info.get("lower_bound", float("inf")))

    def to_dict(self) -> dict:
        return {
            "combination": self.name,
            "load_factors": [float(v) for v in self.load_factors],
            "residuals": [float(v) for v in self.residuals],
            "converged": bool(self.converged),
            "iterations": int(self.iterations),
            "modes_asked": int(self.asked),
            "time_s": float(self.time_s),
            "method": _method(self.info.get("shift")),
        } | dict(self.info)


def _method(shift) -> str:
    if shift:
        return (f"eigsh (ARPACK Lanczos), buckling mode, shift-invert at sigma = {shift:.6g} with a Cholesky "
                "factorisation of K + sigma K_G (positive definite: no load factor in (0, sigma))")
    return "eigsh (ARPACK Lanczos), generalised mode, shift-invert at 0 with the factorisation of K"


def _element_geometric(op, membrane: np.ndarray) -> np.ndarray:
    """(T, 4, 4) scalar geometric stiffness of every element from Gauss-point membrane forces."""
    from .shell import _GP, _jacobian, _shape

    T = len(op.conn)
    G = np.zeros((T, 4, 4))
    for g, (xi, eta) in enumerate(_GP):
        _, dnat = _shape(xi, eta)
        _, det, inv = _jacobian(op.xl, dnat)
        dxy = inv @ dnat  # (T, 2, 4)
        n = membrane[:, g]
        Nm = np.stack([np.stack([n[:, 0], n[:, 2]], -1), np.stack([n[:, 2], n[:, 1]], -1)], 1)  # (T, 2, 2)
        G += np.swapaxes(dxy, 1, 2) @ (Nm @ dxy) * det[:, None, None]
    return G


def geometric_stiffness(op, u: np.ndarray) -> sp.csr_matrix:
    """(6P, 6P) geometric stiffness K_G of the shell model ``op`` in the state ``u`` (see the module notes)."""
    membrane = op.surface_stresses(np.asarray(u, dtype=float))["membrane"]  # (T, 4, 3) N/m
    G = _element_geometric(op, membrane)
    conn = np.asarray(op.conn)
    T = len(conn)
    a = np.repeat(conn, 4, axis=1).reshape(T, 4, 4)
    b = np.tile(conn, (1, 4)).reshape(T, 4, 4)
    rows = np.concatenate([(6 * a + c).ravel() for c in range(3)])
    cols = np.concatenate([(6 * b + c).ravel() for c in range(3)])
    vals = np.tile(G.ravel(), 3)
    n = op.ndof
    return sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()


def linear_buckling(op, u: np.ndarray, free: np.ndarray, factor, *, k: int = 4, name: str = "",
                    tol: float = 1e-8, maxiter: int | None = None, shift: float | None = None,
                    v0: np.ndarray | None = None, start_shift: float | None = None,
                    K_free=None, cache=None) -> BucklingResult:
    """The ``k`` smallest positive buckling load factors of the state ``u``.

    Parameters
    ----------
    op : ShellOperator
        The assembled model (its K is the one ``factor`` factorised on ``free``).
    u : (6P,)
        Pre-buckling displacement (the linear solution of the combination).
    free : (6P,) bool
        Free degrees of freedom.
    factor : hexfem.fem.multiload.Factor
        The factorisation of K[free][:, free].
    k : int
        Load factors wanted.
    tol, maxiter
        ARPACK's relative accuracy of the eigenvalues and its iteration limit.
    shift : float, optional
        An estimate below lambda_1 (e.g. a share of a coarser mesh's lambda_1): the solve
        shifts there (module notes); None or 0: about 0 with ``factor``.
    v0 : (free DOFs,), optional
        Lanczos start vector (e.g. a coarser mesh's mode); default random (seed 0).
    start_shift : float, optional
        Without ``shift``, with ``v0`` (one vector or (free DOFs, m) candidates, e.g. other
        combinations' modes on the same mesh): start from the candidate of smallest positive
        Rayleigh quotient rho = v0^T K v0 / (-v0^T K_G v0), an upper bound of lambda_1 (the
        smallest positive load factor minimises the quotient), and shift to this share of rho;
        a share at or above lambda_1 / rho costs a refused factorisation and a halved shift,
        never a wrong factor. Nothing is shifted when no candidate is compressed
        (-v0^T K_G v0 <= 0).
    K_free : sparse, optional
        K[free][:, free] (CSR) when at hand (the caller factorised it), else taken from ``op``.
    cache : hexfem.linalg.AnalysisCache, optional
        For the factorisations of K + sigma K_G (module notes; the caller owns and closes it).

    Raises
    ------
    ConvergenceError
        When ARPACK does not converge, or a pair's residual exceeds :data:`RESIDUAL_LIMIT`.
    """
    from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigsh

    if isinstance(k, bool) or int(k) != k or k < 1:
        raise InputError(f"buckling modes k={k!r} must be a whole number >= 1")
    k = int(k)
    t0 = time.perf_counter()
    KG = geometric_stiffness(op, u)[free][:, free].tocsr()
    K = op.K[free][:, free].tocsr() if K_free is None else K_free
    n = K.shape[0]
    if k >= n - 1:
        raise InputError(f"buckling modes k={k} must be below the free degrees of freedom ({n})")
    gnorm = float(abs(KG).sum(axis=1).max()) if KG.nnz else 0.0
    if gnorm == 0.0:
        return BucklingResult(name, np.zeros(0), np.zeros((0, op.n_nodes, 3)), np.zeros(0), True, 0, 0.0, k,
                              {"note": "no membrane force: nothing can buckle"})
    started = v0 is not None
    rho = None
    if started and start_shift is not None and not shift:
        if not (np.isfinite(start_shift) and 0 < start_shift < 1):
            raise InputError(f"buckling start_shift={start_shift!r} must be a share in (0, 1) of the start vector's "
                             "Rayleigh quotient")
        v0, rho = _best_start(K, KG, np.asarray(v0, dtype=float).reshape(n, -1) if np.size(v0) % n == 0 else v0)
        if rho is not None:
            shift = start_shift * rho
    if v0 is None:
        v0 = np.random.default_rng(0).standard_normal(n)
    v0 = np.asarray(v0, dtype=float)
    if v0.shape != (n,) or not np.any(v0):
        raise InputError(f"buckling start vector of shape {v0.shape} must be a non-zero vector of the {n} free DOFs")
    if shift is not None and not (np.isfinite(shift) and shift >= 0):
        raise InputError(f"buckling shift={shift!r} must be a finite load factor >= 0 (an estimate below lambda_1)")
    if shift:
        shifted = _shifted(K, KG, factor, float(shift), k=k, name=name, tol=tol, maxiter=maxiter, v0=v0,
                           cache=cache)
        if shifted is not None:
            lam, phi, iterations, info = shifted
            if rho is not None:
                info["shift_from_rayleigh_quotient"] = rho
            return _finish(op, K, KG, free, lam, phi, iterations, t0, k, name, info)
    start = factor.solves
    Minv = LinearOperator((n, n), matvec=lambda b: factor.solve(b, refinement=0), dtype=float)
    A = -KG

    def run(which, m, limit):
        return eigsh(A, k=m, M=K, Minv=Minv, which=which, tol=tol, ncv=min(n, max(2 * m + 1, 20)),
                     maxiter=limit, v0=v0)

    # largest |mu|: the load factors of smallest magnitude, of either sign (well separated from
    # the cluster mu ~ 0 of the rotations); twice as many as wanted, the positive ones kept
    m = min(2 * k, n - 2)
    try:
        mu, phi = run("LM", m, maxiter or max(1000, n))
    except ArpackNoConvergence as exc:
        raise ConvergenceError(
            f"buckling of {name!r}: ARPACK did not converge ({len(exc.eigenvalues)} of {m} load factors "
            f"after {factor.solves - start} solves); ask for fewer modes") from None
    lam_all = 1.0 / mu
    negative = np.sort(lam_all[lam_all < 0])[::-1]  # nearest zero first
    bound = float(np.max(np.abs(lam_all)))  # every load factor not computed is at least this large
    notes = []
    if np.sum(mu > 0) < k:
        # parts in tension: the reversed load buckles first; ask for the largest mu (the smallest
        # positive load factors) directly, within a bounded number of restarts
        try:
            mu2, phi2 = run("LA", k, maxiter or 300)
        except ArpackNoConvergence as exc:
            mu2, phi2 = exc.eigenvalues, exc.eigenvectors
            notes.append(f"the search for positive load factors beyond the {m} smallest in magnitude stopped "
                         f"with {int(np.sum(mu2 > 0))} converged")
        for j in np.flatnonzero(mu2 > 0):
            if not np.any(np.isclose(mu, mu2[j], rtol=1e-6, atol=0)):
                mu = np.r_[mu, mu2[j]]
                phi = np.column_stack([phi, phi2[:, j]])
    iterations = factor.solves - start
    keep = np.flatnonzero(mu > 0)
    keep = keep[np.argsort(-mu[keep])][:k]
    mu, phi = mu[keep], phi[:, keep]
    lam = 1.0 / mu
    return _finish(op, K, KG, free, lam, phi, iterations, t0, k, name, {
        "positive_found": int(len(lam)), "free_dofs": int(n), "computed": int(m),
        "negative_load_factors": [float(v) for v in negative],
        "lower_bound": bound,
        "notes": notes,
    })


def _best_start(K, KG, V):
    """(v, rho): of the columns of V the one of smallest positive Rayleigh quotient
    rho = v^T K v / (-v^T K_G v) (an upper bound of lambda_1), or (V's first column, None) when
    none is compressed."""
    if V.ndim != 2 or V.shape[0] != K.shape[0]:
        return V, None  # the shape check of the start vector follows
    compression = -np.einsum("ij,ij->j", V, KG @ V)
    energy = np.einsum("ij,ij->j", V, K @ V)
    ok = compression > 0
    if not ok.any():
        return V[:, 0], None
    rho = np.where(ok, energy / np.where(ok, compression, 1.0), np.inf)
    j = int(np.argmin(rho))
    return V[:, j], float(rho[j])


def certify_above(op, u: np.ndarray, free: np.ndarray, factor, bound: float, *, k: int = 1,
                  name: str = "", K_free=None, cache=None) -> BucklingResult | None:
    """A result without load factors when no load factor of the state ``u`` lies in (0, bound], else None.

    K + bound K_G positive definite (its Cholesky factorisation succeeds with no negative
    pivot) makes K + lambda K_G = (1 - lambda / bound) K + (lambda / bound) (K + bound K_G)
    positive definite for every 0 <= lambda <= bound: nothing buckles there. One factorisation
    and no eigen-solve: a combination that cannot govern (another's lambda_1 = ``bound`` is
    below all of its own) is proven so without computing its factors; its result carries
    ``bound`` as ``lower_bound`` (``governing``). ``cache`` as for :func:`linear_buckling`.
    """
    from ..errors import SingularSystemError
    from .multiload import factorize

    t0 = time.perf_counter()
    KG = geometric_stiffness(op, u)[free][:, free].tocsr()
    K = op.K[free][:, free].tocsr() if K_free is None else K_free
    try:
        shifted = factorize((K + float(bound) * KG).tocsr(), solver=factor.name, cache=cache, threads=factor.threads)
    except SingularSystemError:
        return None
    negative = shifted.negative
    shifted.free()
    if negative != 0:
        return None
    elapsed = time.perf_counter() - t0
    log.info("buckling %s: no load factor up to %.4g (K + %.4g K_G positive definite, %.2f s)", name, bound, bound,
             elapsed)
    return BucklingResult(name, np.zeros(0), np.zeros((0, op.n_nodes, 3)), np.zeros(0), True, 0, elapsed, int(k), {
        "positive_found": 0, "free_dofs": int(K.shape[0]), "computed": 0, "negative_load_factors": [],
        "lower_bound": float(bound), "certified_above": float(bound),
        "notes": [f"not solved: K + {bound:.6g} K_G is positive definite, so every load factor exceeds {bound:.6g} "
                  "(the smallest of another combination)"],
    })


def _shifted(K, KG, factor, sigma, *, k, name, tol, maxiter, v0, cache=None):
    """(lambda, phi, solves, info) of the shift-invert solve at sigma below lambda_1, or None.

    None when no shift of the :data:`SHIFT_TRIES` tried (sigma, sigma / 2, ...) gives a
    positive definite K + sigma K_G with a known inertia (the caller then solves about 0).
    """
    from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigsh

    from ..errors import SingularSystemError
    from .multiload import factorize

    n = K.shape[0]
    tried = []
    for _ in range(SHIFT_TRIES):
        try:
            shifted = factorize((K + sigma * KG).tocsr(), solver=factor.name, cache=cache, refinement=0,
                                threads=factor.threads)
        except SingularSystemError:  # not positive definite: lambda_1 <= sigma
            shifted = None
        if shifted is not None and shifted.negative != 0:  # SuperLU: inertia counted (or unknown: -1)
            negative = shifted.negative
            shifted.free()
            shifted = None
            if negative < 0:
                tried.append(sigma)
                log.info("buckling %s: the inertia of K + %.4g K_G is unknown; solving about 0", name, sigma)
                return None
        if shifted is not None:
            break
        tried.append(sigma)
        sigma *= 0.5
    else:
        log.info("buckling %s: K + sigma K_G is not positive definite at sigma = %s; solving about 0", name,
                 ", ".join(f"{v:.4g}" for v in tried))
        return None
    try:
        op_inv = LinearOperator((n, n), matvec=shifted.solve, dtype=float)
        try:
            lam, phi = eigsh(K, k=k, M=-KG, sigma=sigma, mode="buckling", OPinv=op_inv, which="LM", tol=tol,
                             ncv=min(n, max(2 * k + 1, SHIFTED_NCV)), maxiter=maxiter or max(1000, n), v0=v0)
        except ArpackNoConvergence as exc:
            raise ConvergenceError(
                f"buckling of {name!r}: ARPACK did not converge about sigma = {sigma:.4g} "
                f"({len(exc.eigenvalues)} of {k} load factors after {shifted.solves} solves); ask for fewer modes"
            ) from None
        solves = shifted.solves
        time_factor = shifted.time_s
    finally:
        shifted.free()
    order = np.argsort(lam)
    lam, phi = lam[order], phi[:, order]
    if np.any(lam <= sigma):  # the certificate says there is none: the solve went wrong
        raise ConvergenceError(f"buckling of {name!r}: load factor {float(lam.min()):.6g} found below the shift "
                               f"{sigma:.6g}, where the positive definite K + sigma K_G admits none")
    info = {"positive_found": int(len(lam)), "free_dofs": int(n), "computed": int(k),
            "negative_load_factors": [],  # not sought: the shifted solve finds the smallest positive ones
            "lower_bound": float(lam.max()), "shift": sigma, "shifts_refused": tried,
            "shift_factorize_s": float(time_factor), "notes": []}
    return lam, phi, solves, info


def _finish(op, K, KG, free, lam, phi, iterations, t0, k, name, info) -> BucklingResult:
    """Residual check, mode shapes and the result of the load factors ``lam`` (ascending) and their vectors."""
    Kphi = K @ phi
    res = np.linalg.norm(Kphi + (KG @ phi) * lam[None, :], axis=0) / np.maximum(np.linalg.norm(Kphi, axis=0), 1e-300)
    elapsed = time.perf_counter() - t0
    if np.any(res > RESIDUAL_LIMIT) or not np.all(np.isfinite(lam)):
        raise ConvergenceError(
            f"buckling of {name!r}: a load factor's residual |K phi + lambda K_G phi| / |K phi| is "
            f"{float(res.max()):.3g} (limit {RESIDUAL_LIMIT:g})")
    full = np.zeros((op.ndof, len(lam)))
    full[free] = phi
    modes = full.reshape(op.n_nodes, 6, -1)[:, :3].transpose(2, 0, 1)
    mag = np.linalg.norm(modes, axis=2).max(axis=1)
    modes = modes / np.maximum(mag, 1e-300)[:, None, None]
    log.info("buckling %s: load factors %s (%d solves%s, %.2f s)", name,
             ", ".join(f"{v:.4g}" for v in lam), iterations,
             f" about {info['shift']:.4g}" if info.get("shift") else "", elapsed)
    return BucklingResult(name, lam, modes, res, True, iterations, elapsed, k, info, phi)
