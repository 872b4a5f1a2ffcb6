"""Many load cases on one shell model: one assembly, one factorisation, one solve per case.

A combination is a linear sum of cases, so its displacements, reactions and stresses are the
factored sums of the cases' (to round-off): every case is one right-hand side of the same
factorisation, and a combination costs no solve at all. Linear buckling
(:mod:`hexfem.fem.buckling`) reuses the same factorisation.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import SingularSystemError, InputError
from .checks import design_fields
from .combinations import LoadSet
from .meshing import SurfaceMesh
from .problem import Structure, Support
from .results import FemResult
from ..linalg import BACKWARD_LIMIT, AnalysisCache
from .solve import LinearSolve, available_solvers, check_rigid_modes
from . import kept

__all__ = ["Factor", "factorize", "LoadSetResult", "solve_load_set", "surface_of", "BUCKLING_ONE_THREAD"]

log = logging.getLogger("hexfem")

#: Below this many free DOFs the factorisations of a load set with a buckling analysis (which
#: solves with them a few hundred times) run on one thread: between the Lanczos steps MKL's
#: threads wait for each other, which a shared machine pays for. Measured on the default
#: pavilion's buckling screen (5 ULS combinations, 7 factorisations, 115 solves; load 8 on the 2
#: cores): 37k DOFs 13.8 s CPU (28 s wall) on one thread against 20.7 s (43 s) on both and 18.4 s
#: (37 s) for SuperLU; 23k DOFs 9.2 s against SuperLU's 11.8 s (its solves 29 against 23 ms, its
#: factorisations 0.5 against 0.15 s). An earlier measurement that preferred SuperLU below this
#: size (15k DOFs: 7-13 ms against 58-78 ms a solve) timed PARDISO's solves with MKL's two steps
#: of iterative refinement, which the Lanczos steps no longer take (:mod:`hexfem.fem.buckling`).
BUCKLING_ONE_THREAD = 50_000


class Factor:
    """A kept factorisation of a sparse SPD matrix: many solves, freed once.

    The one place hexfem.fem keeps a factorisation for many right-hand sides (load cases,
    the eigen-solver's steps). It wraps :mod:`hexfem.fem.solve`'s factorisations as they are
    (pardiso through pypardiso, else SuperLU).

    Attributes
    ----------
    name : str
        'pardiso' or 'splu'.
    solves : int
        Right-hand sides solved so far (a block of k counts k).
    time_s : float
        Seconds spent factorising.
    threads : int or None
        MKL threads of its PARDISO calls (None: MKL's setting); factorisations made for it (the
        buckling's shifted matrices) take the same.
    """

    def __init__(self, K, *, solver: str = "auto", cache=None, refinement: int | None = None,
                 threads: int | None = None) -> None:
        from .. import linalg

        names = available_solvers()
        choice = names[0] if solver == "auto" else solver
        if choice not in ("pardiso", "splu") or choice not in names:
            direct = [n for n in names if n in ("pardiso", "splu")]
            raise InputError(f"solver={solver!r} is not allowed for load sets and buckling; use 'auto' or "
                             f"one of {', '.join(direct)} (a direct solver: the factorisation is reused)")
        diag = np.asarray(K.diagonal(), dtype=float)
        if not np.all(diag > 0):
            raise InputError(
                f"the stiffness matrix has {int(np.sum(~(diag > 0)))} degrees of freedom without stiffness: "
                "the supports leave the structure free to move (a mechanism)")
        t0 = time.perf_counter()
        self._factor = linalg.factorize(K, definite=True, method=choice, what="stiffness matrix", cache=cache,
                                        refinement=refinement, threads=threads)
        self.time_s = time.perf_counter() - t0
        self.name = choice
        self.n = K.shape[0]
        self.solves = 0
        self.threads = threads

    @classmethod
    def adopt(cls, factorization, *, name: str) -> "Factor":
        """A Factor of a factorisation made elsewhere (:mod:`hexfem.fem.kept`: the last shell solve's), now owned."""
        self = cls.__new__(cls)
        self._factor = factorization
        self.time_s = 0.0
        self.name = name
        self.n = int(factorization.n)
        self.solves = 0
        self.threads = None
        return self

    @property
    def negative(self) -> int:
        """Negative pivots of the factorisation (0 for a positive definite K, -1 when unknown)."""
        return int(self._factor.negative)

    def solve(self, b: np.ndarray, *, refinement: int | None = None) -> np.ndarray:
        """K^-1 b for b of shape (n,) or (n, k) (``refinement``: PARDISO's refinement steps of this
        solve, None: the factorisation's; see :meth:`hexfem.linalg.Factorization.solve`)."""
        b = np.asarray(b, dtype=float)
        k = 1 if b.ndim == 1 else b.shape[1]
        self.solves += k
        return np.asarray(self._factor.solve(b, refinement=refinement), dtype=float).reshape(b.shape)

    def free(self) -> None:
        self._factor.close()


def factorize(K, *, solver: str = "auto", cache=None, refinement: int | None = None,
              threads: int | None = None) -> Factor:
    """Factorise K once for many solves (see :class:`Factor`; ``cache``, ``refinement`` and
    ``threads`` as for :func:`hexfem.linalg.factorize`)."""
    return Factor(K, solver=solver, cache=cache, refinement=refinement, threads=threads)


def surface_of(result: FemResult, structure: Structure) -> SurfaceMesh:
    """The quad surface mesh a shell result was computed on (nodes, elements, parts)."""
    if "quad" not in result.cells or "part" not in result.cell_data:
        raise InputError(f"load sets need a shell result (quad cells with their parts), got {result.model!r}")
    from scipy.spatial import cKDTree

    nodes = np.asarray(result.points, dtype=float)
    mesh = structure.mesh
    used = np.unique(mesh.face_indices)
    vertex_node = np.full(mesh.n_vertices, -1, dtype=np.int64)
    vertex_node[used] = cKDTree(nodes).query(mesh.vertices[used])[1]
    h = float(np.sqrt(structure.mesh.face_areas.sum() / max(len(result.cells["quad"]), 1)))
    return SurfaceMesh(nodes, np.asarray(result.cells["quad"]), np.asarray(result.cell_data["part"]), "quad",
                       vertex_node, h)


def _start_vector(nodes: np.ndarray, points: np.ndarray, mode: np.ndarray, free: np.ndarray) -> np.ndarray | None:
    """A mode of another mesh (translations at ``points``) on ``nodes``' free DOFs, from the nearest point."""
    from scipy.spatial import cKDTree

    near = cKDTree(np.asarray(points, float)).query(nodes)[1]
    v = np.zeros((len(nodes), 6))
    v[:, :3] = np.asarray(mode, float)[near]
    v = v.ravel()[free]
    return v if np.any(v) else None


@dataclass(frozen=True, eq=False)
class LoadSetResult:
    """Every combination of a load set solved on one mesh.

    Attributes
    ----------
    load_set : LoadSet
    results : dict[str, FemResult]
        One per combination (displacement, reactions, stresses), by name.
    case_totals : dict[str, (3,)]
        The applied resultant of every case in N (from the geometry).
    solver : dict
        'name', 'factorizations' (1), 'rhs' (cases solved), 'solves' (right-hand sides including
        refinement steps), 'backward_error' (worst over the cases), per-case 'residuals'.
    timings : dict
        'assemble', 'factorize', 'solve', 'post' in s.
    buckling : dict[str, BucklingResult]
        By ULS combination, when asked for.
    """

    load_set: LoadSet
    results: dict
    case_totals: dict
    solver: dict
    timings: dict
    buckling: dict = field(default_factory=dict)


def _refine(factor: Factor, F: np.ndarray, X: np.ndarray, residual, knorm: float) -> tuple:
    """Iterative refinement of every column, as hexfem.fem.solve.solve_spd does for one."""
    res, back, steps = [], [], []
    for j in range(F.shape[1]):
        f = F[:, j]
        finf = float(np.abs(f).max())
        if finf == 0.0:
            X[:, j] = 0.0
            res.append(0.0)
            back.append(0.0)
            steps.append(0)
            continue

        def measure(x):
            r = residual(x, f)
            rinf = float(np.abs(r).max())
            return r, rinf / finf, rinf / (knorm * float(np.abs(x).max()) + finf)

        x = X[:, j]
        r, rel, bk = measure(x)
        k = 0
        while np.isfinite(rel) and rel > 1e-14 and k < 3:
            x2 = x + factor.solve(r)
            r2, rel2, bk2 = measure(x2)
            k += 1
            if rel2 < rel:
                better = rel2 < 0.5 * rel
                x, r, rel, bk = x2, r2, rel2, bk2
                if not better:
                    break
            else:
                break
        X[:, j] = x
        res.append(rel)
        back.append(bk)
        steps.append(k)
    return X, res, back, steps


def solve_load_set(
    structure: Structure,
    supports,
    load_set: LoadSet,
    *,
    surface: SurfaceMesh,
    solver: str = "auto",
    buckling_modes: int = 0,
    buckling_combinations=None,
    buckling_estimates: dict | None = None,
    buckling_chain: float | None = None,
    shear_factor: float = 5.0 / 6.0,
    drilling: float = 1e-2,
) -> LoadSetResult:
    """Solve every case of ``load_set`` on one factorisation and form its combinations.

    Parameters
    ----------
    structure, supports
        As for :func:`hexfem.fem.shell.solve_shell`.
    load_set : LoadSet
    surface : SurfaceMesh
        The quad mesh (e.g. :func:`surface_of` the chosen mesh of an accuracy sequence).
    solver : {'auto', 'pardiso', 'splu'}
        A direct solver (its factorisation is kept for every case and the buckling steps);
        'auto': pardiso where available (on one thread below :data:`BUCKLING_ONE_THREAD` free
        DOFs with buckling), else SuperLU.
    buckling_modes : int
        Smallest positive buckling load factors to find per ULS combination (0: none).
    buckling_combinations : sequence of str, optional
        Which ULS combinations to run the buckling analysis for (default: every one).
    buckling_estimates : dict, optional
        By combination, ``(shift, points, mode)``: a load factor below lambda_1 to shift the
        solve to and a mode of another mesh ((k, 3) points, (k, 3) translations; or None) to
        start Lanczos from, taken at the nearest point (:func:`hexfem.fem.buckling.linear_buckling`).
        With estimates the combinations are solved lowest estimate first, and each later one
        is first tested for a load factor below the smallest found so far
        (:func:`hexfem.fem.buckling.certify_above`: one factorisation); when it has none it is
        not solved (its result has no load factors and that bound as ``lower_bound``).
    buckling_chain : float, optional
        Without an estimate for a combination: start it from the mode found on this mesh (of the
        combinations before it) of smallest Rayleigh quotient under it, an upper bound of its
        lambda_1, and shift to this share of that quotient (:func:`hexfem.fem.buckling.linear_buckling`
        ``start_shift``): the same load factors in fewer solves than about 0.

    Returns
    -------
    LoadSetResult
    """
    from .shell import _assemble_result, _check_planar, shell_operator, support_mask

    if not isinstance(load_set, LoadSet):
        raise InputError(f"load_set must be a LoadSet (see hexfem.fem.combinations), got {type(load_set).__name__}")
    if isinstance(buckling_modes, bool) or not isinstance(buckling_modes, (int, np.integer)) or buckling_modes < 0:
        raise InputError(f"buckling_modes={buckling_modes!r} must be a whole number >= 0")
    supports = [supports] if isinstance(supports, Support) else list(supports)
    if not supports:
        raise InputError("no supports given; a structure needs supports (e.g. 'corners:pinned')")
    _check_planar(structure.mesh)
    timings: dict = {}
    nodes = np.asarray(surface.nodes)
    lo, hi = structure.mesh.bounding_box
    scale = float(np.max(hi - lo)) or 1.0
    fixed = support_mask(nodes, supports, scale=scale)
    check_rigid_modes(nodes, surface.elements, fixed)
    free = ~fixed.ravel()
    threads = 1 if buckling_modes and int(free.sum()) < BUCKLING_ONE_THREAD else None
    t0 = time.perf_counter()
    # the model the last shell solve of this mesh kept (the accuracy sequence's chosen mesh), else a new one
    taken = kept.take(structure, surface, fixed, shear_factor=shear_factor, drilling=drilling, solver=solver)
    if taken is None:
        op = shell_operator(structure, surface, shear_factor=shear_factor, drilling=drilling)
    else:
        op = taken[0]
    cases = load_set.cases
    F = np.column_stack([op.load_vector(c) for c in cases])  # (ndof, cases)
    timings["assemble"] = time.perf_counter() - t0
    Kff = op.K[free][:, free].tocsr()
    if taken is None:
        factor = factorize(Kff, solver=solver, threads=threads, refinement=0)  # refined below, as solve_spd does
    else:
        factor = Factor.adopt(taken[1], name=taken[1].method)
    timings["factorize"] = factor.time_s
    try:
        t0 = time.perf_counter()
        Ff = F[free]
        X = factor.solve(Ff)
        knorm = float(abs(Kff).sum(axis=1).max())

        def residual(x, f):
            full = np.zeros(op.ndof)
            full[free] = x
            return f - op.internal_force(full)[free]

        X, rel, back, steps = _refine(factor, Ff, X, residual, knorm)
        timings["solve"] = time.perf_counter() - t0
        worst = max(back) if back else 0.0
        if not np.isfinite(worst) or worst > BACKWARD_LIMIT:
            raise SingularSystemError(
                f"the stiffness matrix is singular to working precision ({factor.name}: backward error "
                f"{worst:.3g} of a load case): the supports leave the structure free to move (a mechanism)")
        U = np.zeros((op.ndof, len(cases)))
        U[free] = X
        # reactions of every case (element by element: accurate for thin shells)
        R = np.column_stack([op.internal_force(U[:, j]) - F[:, j] for j in range(len(cases))])
        R[free] = 0.0
        totals = {c.name: op.applied_total(c) for c in cases}
        buckling = {}
        if buckling_modes:
            from .buckling import certify_above, linear_buckling

            uls = [c.name for c in load_set.of("uls")]
            wanted = uls if buckling_combinations is None else list(buckling_combinations)
            bad = [n for n in wanted if n not in uls]
            if bad:
                raise InputError(f"buckling combination {bad[0]!r} is not a ULS combination; ULS: {', '.join(uls)}")
            A = load_set.matrix()
            names = [c.name for c in load_set.combinations]
            tb = time.perf_counter()
            with AnalysisCache() as shifts:  # every K + sigma K_G of this mesh: one PARDISO analysis
                lowest = None  # the smallest load factor solved so far
                previous = []  # the modes found (free DOFs): the next one's start candidates with buckling_chain
                if buckling_estimates:  # the lowest estimate first: the others may be proven above it
                    wanted = sorted(wanted, key=lambda n: buckling_estimates[n][0] if n in buckling_estimates else np.inf)
                for name in wanted:
                    u = U @ A[:, names.index(name)]
                    if buckling_estimates and lowest is not None:
                        proven = certify_above(op, u, free, factor, lowest, k=int(buckling_modes), name=name,
                                               K_free=Kff, cache=shifts)
                        if proven is not None:
                            buckling[name] = proven
                            continue
                    shift, v0, share = None, None, None
                    if buckling_estimates and name in buckling_estimates:
                        shift, points, mode = buckling_estimates[name]
                        if mode is not None:
                            v0 = _start_vector(nodes, points, mode, free)
                    elif buckling_chain and previous:
                        v0, share = np.column_stack(previous), float(buckling_chain)
                    buckling[name] = linear_buckling(op, u, free, factor, k=int(buckling_modes), name=name, shift=shift,
                                                     v0=v0, start_shift=share, K_free=Kff, cache=shifts)
                    if len(buckling[name].load_factors):
                        lowest = min(lowest or np.inf, float(buckling[name].load_factors[0]))
                        previous.append(buckling[name].vectors[:, 0])
            timings["buckling"] = time.perf_counter() - tb
        solves = factor.solves
    finally:
        factor.free()
    t0 = time.perf_counter()
    A = load_set.matrix()
    # stresses are linear in u: every case's once, each combination their factored sum
    per_case = [op.surface_stresses(U[:, j]) for j in range(len(cases))]
    stacked = {key: np.stack([st[key] for st in per_case]) for key in per_case[0]} if per_case else {}
    results = {}
    info = {"name": factor.name, "factorizations": 1, "rhs": len(cases), "solves": solves,
            "backward_error": worst, "residuals": dict(zip(load_set.case_names, map(float, rel))),
            "refinement_steps": dict(zip(load_set.case_names, map(int, steps))), "free_dofs": int(free.sum()),
            "reused_model": taken is not None}
    for j, comb in enumerate(load_set.combinations):
        a = A[:, j]
        u = U @ a
        r = (R @ a).reshape(-1, 6)
        applied = sum(a[i] * totals[c.name] for i, c in enumerate(cases))
        lin = LinearSolve(u[free], factor.name, float(max(rel)), int(max(steps)), True, timings["solve"],
                          {"backward_error": worst})
        st = {key: np.tensordot(a, v, axes=1) for key, v in stacked.items()}
        res = _assemble_result(op, st, u.reshape(-1, 6), r, np.asarray(applied, float), lin,
                               {"assemble": timings["assemble"], "solve": timings["solve"]}, time.perf_counter())
        for key in ("stress_top_pa", "stress_bottom_pa", "principal_top_pa", "principal_bottom_pa"):
            res.point_data.pop(key, None)  # kept lean: one result per combination
        if comb.limit_state == "uls":  # the design check's fields (EN 1995 panel checks), k_mod of the
            # shortest load duration
            res.point_data.update(design_fields(op, st, duration=load_set.duration(comb)))
        res.solver.update(info)
        results[comb.name] = res
    timings["post"] = time.perf_counter() - t0
    log.info("load set: %d cases, %d combinations on %d DOFs: one factorisation (%.2f s), %d solves (%.2f s)",
             len(cases), len(results), op.ndof, timings["factorize"], solves, timings["solve"])
    return LoadSetResult(load_set=load_set, results=results, case_totals={k: v.tolist() for k, v in totals.items()},
                         solver=info, timings=timings, buckling=buckling)
