"""Symmetric sparse solves with their inertia: SuperLU as L D L^T, pardiso for large systems."""

from __future__ import annotations

import threading
import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["PARDISO_MIN_SIZE", "factor_solve", "linear_solve", "negative_eigenvalues", "pardiso"]

PARDISO_MIN_SIZE = 2000  # below this SuperLU is faster than pardiso's threads


class PardisoLDL:
    """pardiso's symmetric indefinite L D L^T, reusing the analysis while the pattern holds."""

    def __init__(self) -> None:
        import pypardiso

        self.solver = pypardiso.PyPardisoSolver(mtype=-2)
        self.pattern: tuple[np.ndarray, np.ndarray] | None = None

    def factor_solve(self, a: sp.csr_matrix, b: np.ndarray) -> tuple[np.ndarray, int]:
        upper = sp.triu(a, format="csr")
        upper.sort_indices()
        solver = self.solver
        solver.set_iparm(12, 0)  # CSR input
        same = (self.pattern is not None and np.array_equal(self.pattern[0], upper.indptr)
                and np.array_equal(self.pattern[1], upper.indices))
        zero = np.zeros((upper.shape[0], 1))
        if not same:
            solver.set_phase(11)  # ordering and symbolic factorisation
            solver._call_pardiso(upper, zero)
            self.pattern = (upper.indptr.copy(), upper.indices.copy())
        solver.set_phase(22)  # numerical factorisation
        solver._call_pardiso(upper, zero)
        negative = int(solver.iparm[22])
        solver.set_phase(33)
        x = solver._call_pardiso(upper, np.asfortranarray(b.reshape(-1, 1))).ravel()
        return x, negative


_PARDISO = threading.local()  # one pardiso instance per thread (it is not re-entrant)


def pardiso() -> PardisoLDL:
    """This thread's pardiso solver (created on first use; ImportError without pypardiso)."""
    solver = getattr(_PARDISO, "solver", None)
    if solver is None:
        solver = _PARDISO.solver = PardisoLDL()
    return solver


def _superlu_ldl(a: sp.spmatrix):
    """SuperLU with diagonal pivots and a symmetric ordering: L D L^T unless it interchanges."""
    return spla.splu(a.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options={"SymmetricMode": True})


def _inertia(lu) -> int:
    """Negative pivots of a SuperLU factorisation without interchanges (Sylvester), else -1."""
    return int(np.sum(lu.U.diagonal() < 0)) if np.array_equal(lu.perm_r, lu.perm_c) else -1


def factor_solve(a: sp.csr_matrix, b: np.ndarray) -> tuple[np.ndarray | None, int]:
    """Solve the symmetric system a x = b and count the negative eigenvalues of a.

    SuperLU with diagonal pivots and a symmetric ordering is an L D L^T factorisation, so
    the signs of diag(U) give the inertia (Sylvester); large systems use pardiso's
    symmetric indefinite LDL^T, which reports it. Returns (None, -1) when the matrix is
    singular or the solution inaccurate, and -1 for an unknown inertia.
    """
    x, neg = None, -1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if a.shape[0] >= PARDISO_MIN_SIZE:
            try:
                x, neg = pardiso().factor_solve(a, b)
            except Exception:  # not installed (non-x86), or pardiso failed: use SuperLU
                x, neg = None, -1
        if x is None:
            try:
                lu = _superlu_ldl(a)
                x = lu.solve(b)
                neg = _inertia(lu)
            except RuntimeError:  # exactly singular
                return None, -1
    if x is None or not np.all(np.isfinite(x)):
        return None, -1
    if np.linalg.norm(a @ x - b) > 1e-6 * np.linalg.norm(b):
        return None, -1
    return x, neg


def linear_solve(a: sp.csr_matrix, b: np.ndarray) -> np.ndarray | None:
    """Solve a x = b; None if singular or inaccurate."""
    return factor_solve(a, b)[0]


def negative_eigenvalues(h: sp.csr_matrix) -> int | None:
    """Number of negative eigenvalues of the symmetric matrix ``h`` from a factorisation.

    SuperLU with diagonal pivots (L D L^T, Sylvester's law on diag(U)) below
    :data:`PARDISO_MIN_SIZE` unknowns, pardiso's inertia above. Returns None when the matrix
    is singular, the pivots were interchanged, or pardiso is missing or fails.
    """
    if h.shape[0] < PARDISO_MIN_SIZE:
        try:
            neg = _inertia(_superlu_ldl(h))
            if neg >= 0:
                return neg
        except RuntimeError:  # singular
            pass
    else:
        try:
            return pardiso().factor_solve(h, np.ones(h.shape[0]))[1]
        except Exception:  # no pardiso: the caller falls back to eigenvalues
            pass
    return None
