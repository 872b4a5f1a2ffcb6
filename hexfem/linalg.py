"""Sparse symmetric direct solves for every stage: the one owner of MKL PARDISO (pypardiso).

A :class:`Factorization` factorises one sparse symmetric matrix once and solves any number
of right-hand sides on it, one vector or a block at a time: PARDISO (Intel MKL, through
pypardiso; Cholesky for a positive definite matrix, L D L^T with its inertia for an
indefinite one) or SuperLU with diagonal pivots and a symmetric ordering (an L D L^T unless
it interchanges rows), the fallback without pypardiso and the faster choice below
:data:`PARDISO_MIN_SIZE` unknowns. :func:`solve_refined` adds iterative refinement and the
normwise backward error, judged against one limit, :data:`BACKWARD_LIMIT`. A singular or
numerically singular system raises :class:`hexfem.errors.SingularSystemError`.

Locking rule
------------
Every factorisation has a PARDISO handle of its own, created fresh (``pt`` and ``iparm``
zeroed, so MKL starts from its defaults and no state of an earlier matrix carries over) and
released by :meth:`Factorization.close`; only the loaded library is shared (pypardiso's
constructor searches ``sys.prefix`` for mkl_rt, ~0.3 s, once per process). Every call into
PARDISO holds one process-wide lock, and nothing else does: any number of factorisations may
be open at once, in any thread, and their calls run one at a time. The rule assumes nothing
of MKL's thread safety across handles, and costs little: each call already uses all cores
through OpenMP (unless the factorisation asks for fewer, ``factorize(..., threads=k)``, set
for the calling thread around each of its calls: small systems on a loaded machine). The one way to keep state between factorisations is explicit: an
:class:`AnalysisCache` that its owner passes in, which keeps PARDISO's ordering and symbolic
analysis while the sparsity pattern holds (a Newton iteration).

Results of PARDISO's threaded factorisation are not bitwise reproducible from run to run
(MKL's OpenMP scheduling; measured: two outcomes for one matrix, also with fresh handles)
and depend on the OpenMP runtime loaded first (``import gmsh`` loads libgomp before MKL's
libiomp5); ``MKL_NUM_THREADS=1`` or ``MKL_CBWR=AUTO`` make them reproducible. A fresh handle
per factorisation cannot change that, it only rules out state carried in the handle.

This module imports no stage: it is the ground below formfinding, planarization and fem.
"""

from __future__ import annotations

import copy
import ctypes
import threading
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import InputError, SingularSystemError

__all__ = [
    "BACKWARD_LIMIT",
    "PARDISO_MIN_SIZE",
    "REFINEMENT_FLOOR",
    "REFINEMENT_STEPS",
    "STEP_RESIDUAL_LIMIT",
    "AnalysisCache",
    "Factorization",
    "Refined",
    "backward_ok",
    "factor_solve",
    "factorize",
    "linear_solve",
    "negative_eigenvalues",
    "pardiso_available",
    "solve_refined",
    "superlu_ldl",
]

#: Below this many unknowns SuperLU is faster than pardiso's threads (``method='auto'``).
PARDISO_MIN_SIZE = 2000
#: Largest normwise backward error |A x - b| / (|A| |x| + |b|) (infinity norms) accepted from
#: a direct solve; beyond it the system counts as singular to working precision. A stable
#: factorisation reaches about 1e-16 (measured over the FEM tests: shells <= 2.1e-16, solids
#: <= 4.6e-17, up to 130k unknowns), so the limit leaves six orders for size and pivot growth.
BACKWARD_LIMIT = 1e-10
#: :func:`factor_solve` (a Newton step of form finding) refuses a solution whose relative
#: residual |A x - b|_2 / |b|_2 exceeds this: the caller then shifts the matrix and retries.
#: It accepts a step, it does not judge singularity (that is :data:`BACKWARD_LIMIT`).
STEP_RESIDUAL_LIMIT = 1e-6
#: Iterative refinement: at most this many correction solves, ...
REFINEMENT_STEPS = 3
#: ... none once the relative residual |r| / |b| (infinity norms) is below this.
REFINEMENT_FLOOR = 1e-14

_LOCK = threading.RLock()  # held for every call into PARDISO (re-entrant: __del__ may release)
_LIBRARY: list = []  # [pypardiso solver whose loaded library every handle shares] or [None]


#: Where a pip-installed mkl puts its runtime, relative to ``sys.prefix`` (Linux, macOS, Windows).
_MKL_RT = ("lib/libmkl_rt.so*", "lib/libmkl_rt*.dylib", "Library/bin/mkl_rt*.dll")


def _point_pypardiso_at_mkl() -> None:
    """Name MKL's runtime in this environment to pypardiso (``PYPARDISO_MKL_RT``) when it is
    where a pip-installed mkl puts it and loads, unless the variable is set.

    Without it each pypardiso solver made (one at pypardiso's import, one here) searches every
    folder under ``sys.prefix``'s lib for it: 0.5 s idle, 1.8 s CPU at load 5, in every process.
    """
    import ctypes
    import glob
    import os
    import sys

    if os.environ.get("PYPARDISO_MKL_RT"):
        return
    for pattern in _MKL_RT:
        for path in sorted(glob.glob(os.path.join(sys.prefix, pattern)), key=len):
            try:
                ctypes.CDLL(path)
            except OSError:
                continue
            os.environ["PYPARDISO_MKL_RT"] = path
            return


def _library():
    """The loaded pypardiso/MKL library (a template solver), or None when unavailable."""
    with _LOCK:
        if not _LIBRARY:
            _point_pypardiso_at_mkl()
            try:
                import pypardiso

                _LIBRARY.append(pypardiso.PyPardisoSolver())
            except (ImportError, OSError):  # not installed (non-x86), or mkl_rt not found
                _LIBRARY.append(None)
        return _LIBRARY[0]


def pardiso_available() -> bool:
    """True when pypardiso is installed and MKL's library loads."""
    return _library() is not None


def _set_local_threads(threads: int) -> int:
    """MKL's thread count for calls from this thread (0: back to the global setting); the
    previous local setting. ``MKL_Set_Num_Threads_Local`` (the C entry; the lower-case one is
    the Fortran interface and takes a pointer)."""
    f = _library().libmkl.MKL_Set_Num_Threads_Local
    f.argtypes, f.restype = [ctypes.c_int], ctypes.c_int
    return int(f(int(threads)))


def superlu_ldl(a: sp.spmatrix):
    """SuperLU with diagonal pivots and a symmetric ordering: L D L^T unless it interchanges.

    Raises RuntimeError ('Factor is exactly singular') like ``scipy.sparse.linalg.splu``.
    """
    return spla.splu(sp.csc_matrix(a), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options={"SymmetricMode": True})


def _superlu_inertia(lu) -> int:
    """Negative pivots of a SuperLU factorisation without interchanges (Sylvester), else -1."""
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return -1
    d = lu.U.diagonal()
    return int(np.sum(d < 0)) if np.all(np.isfinite(d)) else -1


class _Handle:
    """One PARDISO instance (its own ``pt``, ``iparm``) on the shared library."""

    def __init__(self, mtype: int):
        lib = _library()
        if lib is None:
            raise InputError("method='pardiso' is not available (pypardiso or MKL's mkl_rt not found); "
                             "use 'auto' or 'splu'")
        self.solver = copy.copy(lib)  # shares the ctypes library, nothing else
        self.mtype = mtype
        self.pattern: tuple[np.ndarray, np.ndarray] | None = None  # of the analysed matrix
        self.refinement = 0  # iparm(8) as MKL's defaults set it at the analysis
        self.live = False  # PARDISO holds memory for this handle
        self._reset()

    def _reset(self) -> None:
        s = self.solver
        s.pt = np.zeros(64, dtype=s._pt_type[1])
        s.iparm = np.zeros(64, dtype=np.int32)  # iparm(1) = 0: MKL's defaults for mtype
        s.perm = np.zeros(0, dtype=np.int32)
        s.mtype = self.mtype
        s.msglvl = 0
        s.factorized_A = sp.csr_matrix((0, 0))
        self.pattern = None

    def call(self, phase: int, a: sp.csr_matrix, b: np.ndarray, threads: int | None = None) -> np.ndarray:
        with _LOCK:
            self.live = True
            self.solver.set_phase(phase)
            if threads is None:
                return self.solver._call_pardiso(a, b)
            previous = _set_local_threads(threads)
            try:
                return self.solver._call_pardiso(a, b)
            finally:
                _set_local_threads(previous)

    def same_pattern(self, upper: sp.csr_matrix) -> bool:
        return (self.pattern is not None and np.array_equal(self.pattern[0], upper.indptr)
                and np.array_equal(self.pattern[1], upper.indices))

    def release(self) -> None:
        """Free PARDISO's memory (phase -1) and start again from a fresh handle."""
        with _LOCK:
            try:
                if self.live:
                    self.solver.set_phase(-1)
                    self.solver._call_pardiso(sp.csr_matrix((0, 0)), np.zeros(0))
            finally:
                self.live = False
                self._reset()


class AnalysisCache:
    """Keeps PARDISO's ordering and symbolic analysis between factorisations of one pattern.

    For a sequence of matrices with one sparsity pattern (the tangent stiffness of a Newton
    iteration): pass it as ``factorize(..., cache=c)``; a matrix of the same pattern and kind
    is only refactorised numerically, any other starts from a fresh handle. One handle is
    kept per kind (Cholesky and L D L^T), so a caller that tries a Cholesky first and falls
    back to L D L^T keeps both analyses. A factorisation made through the cache is valid
    until the next one made through it. Owned by one caller, which closes it (or uses
    ``with``); SuperLU factorisations ignore it.
    """

    def __init__(self) -> None:
        self._handles: dict[int, _Handle] = {}
        self._current: Factorization | None = None

    def _take(self, mtype: int, upper: sp.csr_matrix) -> tuple[_Handle, bool]:
        if self._current is not None:
            self._current._detach()
            self._current = None
        h = self._handles.get(mtype)
        if h is not None and h.same_pattern(upper):
            return h, True
        if h is None:
            h = self._handles[mtype] = _Handle(mtype)
        else:
            h.release()
        return h, False

    def close(self) -> None:
        if self._current is not None:
            self._current._detach()
            self._current = None
        handles, self._handles = self._handles, {}
        for h in handles.values():
            h.release()

    def __enter__(self) -> AnalysisCache:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass


class Factorization:
    """A factorisation of one sparse symmetric matrix: :meth:`solve` any number of times.

    Made by :func:`factorize`. Attributes: ``method`` ('pardiso' or 'splu'), ``n``,
    ``definite`` (factorised as positive definite: PARDISO's Cholesky) and ``negative``, the
    number of negative eigenvalues (pivots) by Sylvester's law, -1 when unknown (SuperLU
    interchanged rows, or a pivot is not finite). Close it to free PARDISO's memory (``with``
    does); a closed factorisation refuses to solve.
    """

    def __init__(self, a: sp.spmatrix, *, definite: bool, method: str, what: str,
                 cache: AnalysisCache | None, upper: sp.csr_matrix | None = None,
                 refinement: int | None = None, threads: int | None = None):
        self.n = int(a.shape[0])
        self._threads = threads
        self.definite = bool(definite)
        self.method = method
        self.what = what
        self.negative = -1
        self._lu = None
        self._handle: _Handle | None = None
        self._owned = cache is None
        self._refinement = refinement
        if method == "splu":
            try:
                self._lu = superlu_ldl(a)
            except RuntimeError as exc:  # "Factor is exactly singular"
                raise SingularSystemError(f"the {what} is singular ({exc})") from None
            self.negative = _superlu_inertia(self._lu)
            return
        if upper is None:
            upper = sp.triu(a, format="csr")
        if upper.dtype != np.float64:
            upper = upper.astype(np.float64)
        upper.sort_indices()  # a no-op on an upper triangle that says its indices are sorted
        if not np.diff(upper.indptr).all():  # PARDISO would crash on an empty row
            raise SingularSystemError(
                f"the {what} is singular ({int(np.sum(np.diff(upper.indptr) == 0))} empty rows)")
        self._upper = upper
        mtype = 2 if definite else -2  # real symmetric: positive definite / indefinite
        if cache is None:
            handle, analysed = _Handle(mtype), False
        else:
            handle, analysed = cache._take(mtype, upper)
        from pypardiso.pardiso_wrapper import PyPardisoError

        zero = np.zeros((self.n, 1))
        try:
            if not analysed:
                handle.call(11, upper, zero, threads)  # ordering and symbolic factorisation
                handle.pattern = (upper.indptr.copy(), upper.indices.copy())
                handle.refinement = int(handle.solver.iparm[7])  # iparm(8): MKL's default steps
            handle.call(22, upper, zero, threads)  # numerical factorisation
        except PyPardisoError as exc:  # -4: zero pivot (singular, or not positive definite)
            if cache is None or handle.pattern is None:
                handle.release()
            # else a cached analysis stays valid for the next matrix of its pattern (measured:
            # a positive definite matrix factorised after a failed Cholesky solves to 4e-16)
            kind = "singular or not positive definite" if definite else "singular"
            raise SingularSystemError(f"the {what} is {kind} (pardiso: {exc})") from None
        self._handle = handle
        self.negative = int(handle.solver.iparm[22])  # iparm(23): negative eigenvalues
        if cache is not None:
            cache._current = self

    @property
    def closed(self) -> bool:
        return self._lu is None and self._handle is None

    def solve(self, b: np.ndarray, *, refinement: int | None = None) -> np.ndarray:
        """x with A x = b for b of shape (n,) or a block (n, k); the same shape as b.

        ``refinement``: PARDISO's iterative refinement steps for this solve (None: the
        factorisation's setting, see :func:`factorize`); SuperLU ignores it.
        """
        b = np.asarray(b, dtype=np.float64)
        if b.shape[:1] != (self.n,) or b.ndim > 2:
            raise ValueError(f"right-hand side of shape {b.shape} for a matrix of size {self.n}")
        if self._lu is not None:
            return self._lu.solve(b)
        if self._handle is None:
            raise RuntimeError(f"this factorisation of the {self.what} is closed (or superseded through its cache)")
        if refinement is None:
            refinement = self._refinement
        iparm = self._handle.solver.iparm
        iparm[7] = self._handle.refinement if refinement is None else refinement
        x = self._handle.call(33, self._upper, np.asfortranarray(b), self._threads)
        return np.asarray(x, dtype=np.float64).reshape(b.shape)

    def _detach(self) -> None:  # the cache's handle moves on to the next matrix
        self._handle = None

    def close(self) -> None:
        """Free the factors (PARDISO's memory; a cached analysis stays with its cache)."""
        self._lu = None
        handle, self._handle = self._handle, None
        if handle is not None and self._owned:
            handle.release()

    def __enter__(self) -> Factorization:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass


def factorize(a: sp.spmatrix, *, definite: bool = True, method: str = "auto",
              what: str = "matrix", cache: AnalysisCache | None = None,
              upper: sp.csr_matrix | None = None, refinement: int | None = None,
              threads: int | None = None) -> Factorization:
    """Factorise the sparse symmetric matrix ``a`` (both triangles given).

    Parameters
    ----------
    definite : bool
        ``a`` is positive definite: PARDISO's Cholesky (mtype 2), which fails on a zero or
        negative pivot; else its Bunch-Kaufman L D L^T (mtype -2), which reports the inertia.
        SuperLU is the same L D L^T either way.
    method : {'auto', 'pardiso', 'splu'}
        'auto': PARDISO from :data:`PARDISO_MIN_SIZE` unknowns on when available, else SuperLU.
    what : str
        Names the matrix in error messages ('stiffness matrix').
    cache : AnalysisCache, optional
        Keeps PARDISO's analysis for the next matrix of the same pattern.
    upper : csr_matrix, optional
        ``a``'s upper triangle (diagonal included, indices sorted) when the caller has it:
        PARDISO then factorises it without copying it out of ``a``.
    refinement : int, optional
        PARDISO's iterative refinement steps in each solve (its ``iparm(8)``; MKL's default,
        2, when None; 0: only where pivots were perturbed). A Newton step needs none; the
        FEM keeps the default.
    threads : int, optional
        MKL threads for this factorisation's PARDISO calls (analysis, factorisation and every
        solve), set for the calling thread around each call and restored after it; None: MKL's
        own setting (all cores unless ``MKL_NUM_THREADS`` says otherwise). One thread suits
        small systems on a loaded machine (planarization's plane system, ~4k unknowns: a solve
        1.3 -> 0.6 ms, measured idle). SuperLU ignores it.

    Raises
    ------
    SingularSystemError
        When the factorisation fails: singular (or, with ``definite``, not positive definite).
    """
    if method not in ("auto", "pardiso", "splu"):
        raise InputError(f"method={method!r} is not allowed; use 'auto', 'pardiso' or 'splu'")
    a = sp.csr_matrix(a)
    if a.shape[0] != a.shape[1]:
        raise ValueError(f"a square matrix is needed, got shape {a.shape}")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, (int, np.integer))
                                or threads < 1):
        raise InputError(f"threads={threads!r} is not allowed; give a positive integer or None")
    if method == "auto":
        method = "pardiso" if a.shape[0] >= PARDISO_MIN_SIZE and pardiso_available() else "splu"
    return Factorization(a, definite=definite, method=method, what=what, cache=cache, upper=upper,
                         refinement=refinement, threads=None if threads is None else int(threads))


def backward_ok(backward_error: float) -> bool:
    """A backward error that a solution of a non-singular system reaches."""
    return bool(np.isfinite(backward_error) and backward_error <= BACKWARD_LIMIT)


@dataclass(frozen=True, eq=False)
class Refined:
    """Result of :func:`solve_refined`.

    ``r`` is the residual b - A x of ``x`` (as the ``residual`` function computed it);
    ``relative_residual`` |r| / |b| and ``backward_error`` |r| / (|A| |x| + |b|) in infinity
    norms; ``steps`` correction solves made, ``accepted`` of them kept.
    """

    x: np.ndarray
    r: np.ndarray
    relative_residual: float
    backward_error: float
    steps: int
    accepted: int


def solve_refined(factor: Factorization, a: sp.spmatrix, b: np.ndarray, *, residual=None,
                  steps: int = REFINEMENT_STEPS, check: bool = True, hint: str = "") -> Refined:
    """Solve a x = b on ``factor`` with iterative refinement and a backward-error check.

    ``residual(x)`` returns b - a x evaluated accurately (default: with ``a``): e.g. element
    by element in difference form, where ``a @ x`` in floating point would lose about
    eps |a| |x|, far more than the loads. A correction ``x + solve(r)`` is kept when it
    lowers |r|; refinement goes on while each step at least halves it, for at most ``steps``
    steps and not below :data:`REFINEMENT_FLOOR`.

    Raises
    ------
    SingularSystemError
        With ``check``, when the backward error is not finite or exceeds
        :data:`BACKWARD_LIMIT` (``hint`` is appended to the message: what to check).
    """
    b = np.asarray(b, dtype=np.float64)
    binf = float(np.abs(b).max()) if b.size else 0.0
    if binf == 0.0:
        return Refined(np.zeros_like(b), np.zeros_like(b), 0.0, 0.0, 0, 0)
    norm_a = float(abs(a).sum(axis=1).max())

    def measure(x):
        with np.errstate(all="ignore"):
            r = b - a @ x if residual is None else residual(x)
            xinf = float(np.abs(x).max())
            rinf = float(np.abs(r).max())
        if not (np.isfinite(xinf) and np.isfinite(rinf)):
            return r, np.inf, np.inf
        return r, rinf / binf, rinf / (norm_a * xinf + binf)

    x = factor.solve(b)
    r, res, back = measure(x)
    done = kept = 0
    while np.isfinite(res) and res > REFINEMENT_FLOOR and done < steps:
        x2 = x + factor.solve(r)
        r2, res2, back2 = measure(x2)
        done += 1
        better, halved = res2 < res, res2 < 0.5 * res
        if better:
            x, r, res, back = x2, r2, res2, back2
            kept += 1
        if not halved:
            break
    if check and not backward_ok(back):
        raise SingularSystemError(
            f"the {factor.what} is singular to working precision ({factor.method}: backward error "
            f"{back:.3g}, limit {BACKWARD_LIMIT:g}, relative residual {res:.3g})" + (f": {hint}" if hint else "")
        )
    return Refined(x, r, float(res), float(back), done, kept)


# ------------------------------------------------------------------ form finding's entry points
def factor_solve(a: sp.spmatrix, b: np.ndarray, *, cache: AnalysisCache | None = None,
                 definite_first: bool = False, refinement: int | None = None,
                 upper: sp.csr_matrix | None = None, keep: bool = False):
    """Solve the symmetric (possibly indefinite) a x = b and count a's negative eigenvalues.

    L D L^T by ``method='auto'`` (SuperLU below :data:`PARDISO_MIN_SIZE` unknowns, PARDISO
    above, SuperLU when PARDISO is missing or fails); ``cache`` keeps PARDISO's analysis for
    the next call with the same pattern. Returns (None, -1) when the matrix is singular or
    the relative residual exceeds :data:`STEP_RESIDUAL_LIMIT`, and -1 for an unknown inertia.

    With ``definite_first`` PARDISO tries a Cholesky first (about 0.7x the time of its
    L D L^T, and a solve without pivots): when it succeeds the matrix is positive definite
    and 0 negative eigenvalues are returned; when it meets a non-positive pivot the L D L^T
    follows, so the answer is the same as without it. ``refinement`` and ``upper`` (a's
    upper triangle, indices sorted) are passed to :func:`factorize`.

    With ``keep`` the factorisation that solved comes back as a third value (None with the
    solution None), open for more solves (a preconditioner); the caller closes it, and one
    made through ``cache`` lasts until the cache's next factorisation.
    """
    a = sp.csr_matrix(a)
    b = np.asarray(b, dtype=np.float64)
    x, neg, kept = None, -1, None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if a.shape[0] >= PARDISO_MIN_SIZE and pardiso_available():
            for definite in (True, False) if definite_first else (False,):
                try:
                    f = factorize(a, definite=definite, method="pardiso", cache=cache, upper=upper,
                                  refinement=refinement)
                except Exception:  # not positive definite (Cholesky), or pardiso failed: SuperLU
                    continue
                try:
                    x, neg, kept = f.solve(b), (0 if definite else f.negative), f
                    break
                except Exception:
                    f.close()
                    x, neg = None, -1
        if x is None:
            try:
                kept = factorize(a, definite=False, method="splu")
                x, neg = kept.solve(b), kept.negative
            except SingularSystemError:
                kept = None
    good = x is not None and bool(np.all(np.isfinite(x))) and (
        np.linalg.norm(a @ x - b) <= STEP_RESIDUAL_LIMIT * np.linalg.norm(b))
    if kept is not None and not (keep and good):
        kept.close()
    if not good:
        return (None, -1, None) if keep else (None, -1)
    return (x, neg, kept) if keep else (x, neg)


def linear_solve(a: sp.spmatrix, b: np.ndarray) -> np.ndarray | None:
    """Solve a x = b; None if singular or inaccurate (see :func:`factor_solve`)."""
    return factor_solve(a, b)[0]


def negative_eigenvalues(h: sp.spmatrix) -> int | None:
    """Number of negative eigenvalues of the symmetric matrix ``h`` from a factorisation.

    SuperLU's L D L^T (Sylvester's law on its pivots) below :data:`PARDISO_MIN_SIZE`
    unknowns, PARDISO's inertia above. Returns None when the matrix is singular, the pivots
    were interchanged, or PARDISO is missing or fails.
    """
    if h.shape[0] < PARDISO_MIN_SIZE:
        try:
            with factorize(h, definite=False, method="splu") as f:
                neg = f.negative
        except SingularSystemError:
            return None
        return neg if neg >= 0 else None
    try:
        with factorize(h, definite=False, method="pardiso") as f:
            return f.negative
    except Exception:  # singular, no pardiso, or pardiso failed: the caller falls back
        return None
