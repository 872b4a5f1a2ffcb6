"""Spring sets from a net's topology, and their forces, energy and stiffness matrix (vectorised).

A spring ``s`` joins particles ``i = pairs[s, 0]`` and ``j = pairs[s, 1]`` with stiffness
``K`` (N/m), rest length ``L`` (m) and dashpot coefficient ``c`` (N s/m). With
``d = x_i - x_j`` and ``l = |d|`` the force on ``i`` is Hooke's law

    F_i = K (L - l) d / l = -q d,   q = K (1 - L / l)   (the force density, N/m),

and ``F_j = -F_i``. With ``L = 0`` the spring is linear (``q = K``): the force density
method. The energy is ``K (l - L)^2 / 2``; its Hessian block is
``q (I - u u^T) + K u u^T`` with ``u = d / l``.

Topology rule for a face with k corners ``v_0 .. v_{k-1}`` (a hexagon: k = 6):

* stretch: every edge ``(v_i, v_{i+1})``;
* shear: the short diagonals ``(v_i, v_{i+2})`` (k >= 4) that are not edges;
* bend: the long diagonals ``(v_i, v_{i+3})`` (k >= 6; for a hexagon the three pairs of
  opposite corners), which are not edges or shear springs. They are the "second
  consecutive connection" across the face: a spring over three edges that resists folding
  the panel, as the bend springs over two edges of a quad grid do.

Triangles and quads therefore get no bend springs; a pair is kept once, in the first set
(stretch, shear, bend) that has it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property
from typing import Iterable, Mapping

import numpy as np
import scipy.sparse as sp

from ..arrays import readonly as _readonly
from ..errors import InputError
from ..net.polymesh import PolyMesh

__all__ = [
    "SPRING_TYPES",
    "SpringSet",
    "topology_pairs",
    "springs_from_mesh",
    "make_springs",
    "spring_lengths",
    "spring_tensions",
    "spring_forces",
    "spring_energy",
    "spring_forces_energy",
    "damping_forces",
    "stiffness_matrix",
    "StiffnessAssembler",
    "gershgorin_bound",
    "per_type",
]

#: Spring types, in the order of their integer codes in :attr:`SpringSet.kind`.
SPRING_TYPES = ("stretch", "shear", "bend")


@dataclass(frozen=True, eq=False)
class SpringSet:
    """Springs between particles, one row per spring.

    Attributes
    ----------
    pairs : (S, 2) int array
        Particle ids of each spring's ends (distinct).
    stiffness : (S,) float array
        K in N/m (>= 0).
    rest_length : (S,) float array
        L in m (>= 0; 0 makes the spring linear).
    damping : (S,) float array
        Dashpot coefficient c in N s/m (>= 0), acting on the relative speed along the spring.
    kind : (S,) int array
        Index into :data:`SPRING_TYPES`.
    n_vertices : int
        Number of particles V the ids refer to.
    """

    pairs: np.ndarray
    stiffness: np.ndarray
    rest_length: np.ndarray
    damping: np.ndarray
    kind: np.ndarray
    n_vertices: int

    def __post_init__(self) -> None:
        pairs = np.asarray(self.pairs, dtype=np.int64).reshape(-1, 2)
        s = pairs.shape[0]
        nv = int(self.n_vertices)
        if s and (pairs.min() < 0 or pairs.max() >= nv):
            raise InputError(f"spring ends must be particle ids in [0, {nv - 1}]")
        if np.any(pairs[:, 0] == pairs[:, 1]):
            bad = int(np.argmax(pairs[:, 0] == pairs[:, 1]))
            raise InputError(f"spring {bad} joins particle {pairs[bad, 0]} to itself")
        fields = {}
        for name in ("stiffness", "rest_length", "damping"):
            a = np.broadcast_to(np.asarray(getattr(self, name), dtype=np.float64), (s,))
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                bad = int(np.argmax(~np.isfinite(a) | (a < 0)))
                raise InputError(f"spring {name} must be finite and >= 0, got {a[bad]!r} at spring {bad}")
            fields[name] = _readonly(a.copy())
        kind = np.broadcast_to(np.asarray(self.kind, dtype=np.int8), (s,))
        if s and (kind.min() < 0 or kind.max() >= len(SPRING_TYPES)):
            raise InputError(f"spring kind codes must lie in 0 .. {len(SPRING_TYPES) - 1}")
        object.__setattr__(self, "pairs", _readonly(pairs))
        object.__setattr__(self, "kind", _readonly(kind.copy()))
        object.__setattr__(self, "n_vertices", nv)
        for name, a in fields.items():
            object.__setattr__(self, name, a)

    @property
    def n_springs(self) -> int:
        return int(self.pairs.shape[0])

    def counts(self) -> dict[str, int]:
        """Number of springs of each type."""
        c = np.bincount(self.kind, minlength=len(SPRING_TYPES))
        return {name: int(c[k]) for k, name in enumerate(SPRING_TYPES)}

    @cached_property
    def incidence(self) -> sp.csr_matrix:
        """(S, V) signed incidence: +1 at ``pairs[:, 0]``, -1 at ``pairs[:, 1]``."""
        s = self.n_springs
        rows = np.repeat(np.arange(s), 2)
        data = np.tile([1.0, -1.0], s)
        return sp.csr_matrix((data, (rows, self.pairs.ravel())), shape=(s, self.n_vertices))

    @cached_property
    def incidence_t(self) -> sp.csr_matrix:
        """(V, S) transpose of :attr:`incidence` (kept for fast force sums)."""
        return self.incidence.T.tocsr()

    def scaled(self, factor: float) -> "SpringSet":
        """The same springs with every stiffness multiplied by ``factor``."""
        return replace(self, stiffness=self.stiffness * float(factor))

    def active(self) -> np.ndarray:
        """(S,) True for springs with K > 0."""
        return self.stiffness > 0


# ---------------------------------------------------------------------- topology
def _unique_pairs(p: np.ndarray) -> np.ndarray:
    """Distinct unordered pairs, each as (low, high), sorted (one integer key per pair)."""
    if p.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    p = np.sort(np.asarray(p, dtype=np.int64), axis=1)
    p = p[p[:, 0] != p[:, 1]]
    n = int(p.max()) + 1 if p.size else 1
    key = np.unique(p[:, 0] * n + p[:, 1])
    return np.column_stack([key // n, key % n])


def _face_pairs(mesh: PolyMesh, step: int, min_size: int) -> np.ndarray:
    """Pairs (v_i, v_{i+step}) of every face with at least ``min_size`` corners."""
    sizes = mesh.face_sizes
    pos = np.arange(mesh.face_indices.size)
    start = np.repeat(mesh.face_offsets[:-1], sizes)
    k = np.repeat(sizes, sizes)
    keep = k >= min_size
    other = start + (pos - start + step) % k
    return np.column_stack([mesh.face_indices[pos[keep]], mesh.face_indices[other[keep]]])


def _remove(p: np.ndarray, taken: np.ndarray, n: int) -> np.ndarray:
    if p.size == 0 or taken.size == 0:
        return p
    keys = p[:, 0] * n + p[:, 1]
    return p[~np.isin(keys, taken[:, 0] * n + taken[:, 1])]


def topology_pairs(mesh: PolyMesh, kinds: Iterable[str] = SPRING_TYPES) -> dict[str, np.ndarray]:
    """Spring end pairs of each requested type from the mesh's faces (see module notes).

    Returns
    -------
    dict
        ``{type: (S_type, 2) int array}`` with ``pairs[:, 0] < pairs[:, 1]``, sorted.
    """
    kinds = _check_kinds(kinds)
    n = mesh.n_vertices
    stretch = mesh.edges.astype(np.int64)
    shear = _remove(_unique_pairs(_face_pairs(mesh, 2, 4)), stretch, n)
    bend = _unique_pairs(_face_pairs(mesh, 3, 6))
    bend = _remove(_remove(bend, stretch, n), shear, n)
    every = {"stretch": stretch, "shear": shear, "bend": bend}
    return {k: every[k] for k in kinds}


def _check_kinds(kinds: Iterable[str] | str) -> tuple[str, ...]:
    if isinstance(kinds, str):
        kinds = [t for t in kinds.replace(" ", "").split(",") if t]
    kinds = tuple(str(k).strip().lower() for k in kinds)
    bad = [k for k in kinds if k not in SPRING_TYPES]
    if bad or not kinds:
        raise InputError(
            f"springs must be a non-empty comma-separated subset of {','.join(SPRING_TYPES)}, "
            f"got {','.join(kinds) if kinds else 'nothing'!r}"
        )
    return tuple(k for k in SPRING_TYPES if k in kinds)


def per_type(
    value: float | Mapping[str, float], name: str, *, default: float | None = None
) -> dict[str, float]:
    """Expand a scalar or a ``{type: value}`` mapping into a value for every spring type.

    Types missing from a mapping take ``default`` (an error when it is None).
    """
    if isinstance(value, Mapping):
        bad = [k for k in value if k not in SPRING_TYPES]
        if bad:
            raise InputError(f"{name}: unknown spring type {bad[0]!r}; use {', '.join(SPRING_TYPES)}")
        out = {}
        for k in SPRING_TYPES:
            if k in value:
                out[k] = value[k]
            elif default is not None:
                out[k] = default
            else:
                raise InputError(f"{name}: no value for spring type {k!r}")
    else:
        out = {k: value for k in SPRING_TYPES}
    for k, v in out.items():
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise InputError(f"{name} for {k} springs must be a number, got {v!r}") from None
        if not np.isfinite(f) or f < 0:
            raise InputError(f"{name} for {k} springs must be finite and >= 0, got {v!r}")
        out[k] = f
    return out


def springs_from_mesh(
    mesh: PolyMesh,
    *,
    kinds: Iterable[str] | str = SPRING_TYPES,
    stiffness: float | Mapping[str, float] = 1e4,
    rest_length_factor: float | Mapping[str, float] = 1.0,
    damping: float | Mapping[str, float] = 0.0,
    positions: np.ndarray | None = None,
) -> SpringSet:
    """Build the stretch / shear / bend springs of a polygon net.

    Parameters
    ----------
    mesh : PolyMesh
    kinds : iterable of str or str
        Spring types to create, a subset of :data:`SPRING_TYPES` (or ``"stretch,bend"``).
    stiffness, rest_length_factor, damping : float or {type: float}
        Per-type K (N/m), rest length as a factor of the initial length (0 allowed: linear
        springs), and dashpot coefficient (N s/m).
    positions : (V, 3) array, optional
        Geometry that defines the initial lengths (default: the mesh's vertices).
    """
    kinds = _check_kinds(kinds)
    k = per_type(stiffness, "stiffness")
    f = per_type(rest_length_factor, "rest_length_factor")
    c = per_type(damping, "damping")
    x = mesh.vertices if positions is None else np.asarray(positions, dtype=np.float64)
    topo = topology_pairs(mesh, kinds)
    pairs = np.concatenate([topo[t] for t in kinds]).reshape(-1, 2)
    code = np.concatenate([np.full(len(topo[t]), SPRING_TYPES.index(t), np.int8) for t in kinds])
    length0 = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)

    def by_code(values):
        return np.array([values[t] for t in SPRING_TYPES])[code]

    return SpringSet(
        pairs=pairs,
        stiffness=by_code(k),
        rest_length=length0 * by_code(f),
        damping=by_code(c),
        kind=code,
        n_vertices=mesh.n_vertices,
    )


def make_springs(
    pairs: np.ndarray,
    *,
    n_vertices: int,
    stiffness: float | np.ndarray,
    rest_length: float | np.ndarray = 0.0,
    damping: float | np.ndarray = 0.0,
    kind: int | np.ndarray = 0,
) -> SpringSet:
    """Springs from explicit (S, 2) pairs; scalars broadcast over the springs (chains, tests)."""
    return SpringSet(pairs, stiffness, rest_length, damping, kind, n_vertices)


# ---------------------------------------------------------------------- kinematics
def _geometry(x: np.ndarray, springs: SpringSet):
    d = springs.incidence @ x  # (S, 3): x_i - x_j
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    return d, length


def _force_density(length: np.ndarray, springs: SpringSet) -> np.ndarray:
    """q = K (1 - L / l); where l = 0 and L > 0 the direction is undefined and q = 0."""
    k, rest = springs.stiffness, springs.rest_length
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(length > 0, rest / length, np.where(rest > 0, np.inf, 0.0))
    q = k * (1.0 - ratio)
    return np.where(np.isfinite(q), q, 0.0)


def spring_lengths(x: np.ndarray, springs: SpringSet) -> np.ndarray:
    """(S,) current lengths |x_i - x_j| in m."""
    return _geometry(np.asarray(x, dtype=np.float64), springs)[1]


def spring_tensions(x: np.ndarray, springs: SpringSet) -> np.ndarray:
    """(S,) axial forces K (l - L) in N, positive in tension."""
    length = spring_lengths(x, springs)
    return springs.stiffness * (length - springs.rest_length)


def spring_forces(x: np.ndarray, springs: SpringSet) -> np.ndarray:
    """(V, 3) resultant spring force on every particle in N (Hooke's law)."""
    x = np.asarray(x, dtype=np.float64)
    d, length = _geometry(x, springs)
    q = _force_density(length, springs)
    return -(springs.incidence_t @ (q[:, None] * d))


def spring_energy(x: np.ndarray, springs: SpringSet) -> float:
    """Elastic energy sum K (l - L)^2 / 2 in J."""
    length = spring_lengths(x, springs)
    return float(0.5 * np.sum(springs.stiffness * (length - springs.rest_length) ** 2))


def spring_forces_energy(x: np.ndarray, springs: SpringSet) -> tuple[np.ndarray, float]:
    """:func:`spring_forces` and :func:`spring_energy` at ``x`` from one pass over the springs."""
    x = np.asarray(x, dtype=np.float64)
    d, length = _geometry(x, springs)
    q = _force_density(length, springs)
    energy = float(0.5 * np.sum(springs.stiffness * (length - springs.rest_length) ** 2))
    return -(springs.incidence_t @ (q[:, None] * d)), energy


def damping_forces(x: np.ndarray, v: np.ndarray, springs: SpringSet) -> np.ndarray:
    """(V, 3) dashpot forces -c ((v_i - v_j) . u) u on i (and the opposite on j), in N."""
    if not np.any(springs.damping):
        return np.zeros_like(np.asarray(x, dtype=np.float64))
    d, length = _geometry(np.asarray(x, dtype=np.float64), springs)
    dv = springs.incidence @ np.asarray(v, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        coef = np.where(length > 0, springs.damping * np.einsum("ij,ij->i", dv, d) / length**2, 0.0)
    return -(springs.incidence_t @ (coef[:, None] * d))


# ---------------------------------------------------------------------- stiffness
def _tangent_terms(x: np.ndarray, springs: SpringSet, convexify: bool):
    """Per spring: the unit direction u (S, 3), q and K - q of its Hessian block q I + (K - q) u u^T."""
    d, length = _geometry(x, springs)
    q = _force_density(length, springs)
    k = springs.stiffness
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(length[:, None] > 0, d / length[:, None], 0.0)
    # a spring of zero length has no direction: use K I (regularised), as for L = 0
    q = np.where(length > 0, q, k)
    if convexify:
        q = np.maximum(q, 0.0)
    return u, q, k - q


def _blocks(x: np.ndarray, springs: SpringSet, convexify: bool) -> np.ndarray:
    """(S, 3, 3) Hessian blocks q (I - u u^T) + K u u^T of the spring energies."""
    u, q, kq = _tangent_terms(x, springs, convexify)
    b = kq[:, None, None] * (u[:, :, None] * u[:, None, :])
    diag = np.arange(3)
    b[:, diag, diag] += q[:, None]
    return b


#: The six distinct components (a, b), a <= b, of a symmetric 3x3 block, and the distinct
#: component of each of the nine entries a * 3 + b.
_PAIRS = np.array([(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)])
_SYMMETRIC = np.array([0, 1, 2, 1, 3, 4, 2, 4, 5])


class StiffnessAssembler:
    """Assemble the tangent stiffness H = -dF/dx of a spring set quickly, many times.

    The sparsity pattern is found once at the level of particles: every spring adds its
    3x3 block to the blocks (i,i) and (j,j) and its negative to (i,j) and (j,i). A sparse
    (blocks x springs) matrix of signs sums the spring blocks into the distinct particle
    blocks, and a fixed permutation lays their entries out in CSR order, so each call is
    one block evaluation, one sparse product and one gather. Degrees of freedom not in
    ``dofs`` (supports) are eliminated.

    Parameters
    ----------
    springs : SpringSet
    dofs : (D,) int array, optional
        Global DOF ids ``3 * vertex + axis`` to keep, in the order of the reduced matrix
        (default: all 3V).
    """

    def __init__(self, springs: SpringSet, dofs: np.ndarray | None = None) -> None:
        self.springs = springs
        nv = springs.n_vertices
        ndof = 3 * nv
        dofs = np.arange(ndof) if dofs is None else np.asarray(dofs, dtype=np.int64)
        local = -np.ones(ndof, dtype=np.int64)
        local[dofs] = np.arange(dofs.size)
        self.size = int(dofs.size)
        self._dofs = dofs
        ns = springs.n_springs
        i, j = springs.pairs[:, 0], springs.pairs[:, 1]
        # particle blocks (i,i), (j,j) get +b, (i,j), (j,i) get -b
        bi = np.concatenate([i, j, i, j])
        bj = np.concatenate([i, j, j, i])
        sign = np.concatenate([np.ones(2 * ns), -np.ones(2 * ns)])
        ukey, inv = np.unique(bi * nv + bj, return_inverse=True)
        self._sum = sp.csr_matrix((sign, (inv.ravel(), np.tile(np.arange(ns), 4))),
                                  shape=(ukey.size, ns))
        vi, vj = ukey // nv, ukey % nv
        a = np.arange(3)
        rows = local[3 * vi[:, None, None] + a[None, :, None]]  # (B, 3, 1)
        cols = local[3 * vj[:, None, None] + a[None, None, :]]  # (B, 1, 3)
        rows, cols = np.broadcast_arrays(rows, cols)
        mask = (rows >= 0) & (cols >= 0)
        keep = np.flatnonzero(mask.ravel())
        order = sp.coo_matrix((np.arange(1, keep.size + 1, dtype=np.float64),
                               (rows.ravel()[keep], cols.ravel()[keep])),
                              shape=(self.size, self.size)).tocsr()
        order.sort_indices()
        entry = keep[order.data.astype(np.int64) - 1]  # CSR slot -> block entry (block, a, b)
        # a spring's block is symmetric: only the distinct components (a <= b) that some kept
        # entry reads are evaluated and summed (one, zz, for the vertical coordinates alone)
        sym = _SYMMETRIC[entry % 9]
        self._components = np.flatnonzero(np.bincount(sym, minlength=6))
        where = np.full(6, -1)
        where[self._components] = np.arange(self._components.size)
        self._gather = (entry // 9) * self._components.size + where[sym]
        self._indices = order.indices.astype(np.int32)
        self._indptr = order.indptr.astype(np.int32)
        row_of = np.repeat(np.arange(self.size), np.diff(self._indptr))
        self._diagonal = np.flatnonzero(self._indices == row_of)
        upper = self._indices >= row_of
        self._upper = np.flatnonzero(upper)  # CSR slots of the upper triangle, in CSR order
        self._upper_indices = self._indices[self._upper]
        self._upper_indptr = np.concatenate([[0], np.cumsum(np.bincount(row_of[upper], minlength=self.size))]
                                            ).astype(np.int32)
        self._upper_diagonal = np.flatnonzero(self._upper_indices == row_of[self._upper])
        self.nnz = int(keep.size)

    def values(self, x: np.ndarray, *, convexify: bool = False) -> np.ndarray:
        """The CSR values of the tangent at positions ``x`` (V, 3), for :meth:`matrix` and :meth:`upper`."""
        u, q, kq = _tangent_terms(np.asarray(x, dtype=np.float64), self.springs, convexify)
        a, b = _PAIRS[self._components].T
        c = kq[:, None] * u[:, a] * u[:, b]
        c[:, a == b] += q[:, None]
        return (self._sum @ c).ravel()[self._gather]

    def matrix(self, values: np.ndarray, shift: float = 0.0) -> sp.csr_matrix:
        """The (D, D) matrix of :meth:`values` plus ``shift`` I."""
        data = values.copy()
        if shift:
            data[self._diagonal] += shift
        return sp.csr_matrix((data, self._indices, self._indptr), shape=(self.size, self.size))

    def upper(self, values: np.ndarray, shift: float = 0.0) -> sp.csr_matrix:
        """The upper triangle (diagonal included, indices sorted) of :meth:`matrix`: what a
        symmetric factorisation reads, without copying it out of the whole matrix."""
        data = values[self._upper]
        if shift:
            data[self._upper_diagonal] += shift
        m = sp.csr_matrix((data, self._upper_indices, self._upper_indptr), shape=(self.size, self.size))
        m.has_sorted_indices = True
        return m

    def product(self, x: np.ndarray):
        """``p -> H p`` for the tangent at ``x`` without assembling it (spring by spring:
        ``q dp + (K - q) u (u . dp)`` on each spring's end difference dp)."""
        s = self.springs
        u, q, kq = _tangent_terms(np.asarray(x, dtype=np.float64), s, False)
        dofs = self._dofs
        full = np.zeros(3 * s.n_vertices)

        def apply(p: np.ndarray) -> np.ndarray:
            full[dofs] = p
            dp = s.incidence @ full.reshape(-1, 3)
            f = q[:, None] * dp + (kq * np.einsum("ij,ij->i", u, dp))[:, None] * u
            return (s.incidence_t @ f).ravel()[dofs]

        return apply

    def __call__(self, x: np.ndarray, *, convexify: bool = False, shift: float = 0.0) -> sp.csr_matrix:
        """The (D, D) tangent stiffness at positions ``x`` (V, 3), plus ``shift`` I.

        ``convexify=True`` drops the negative part of the geometric term (q < 0, springs in
        compression), which makes the matrix positive semi-definite.
        """
        return self.matrix(self.values(x, convexify=convexify), shift)


def stiffness_matrix(x: np.ndarray, springs: SpringSet, *, convexify: bool = False) -> sp.csr_matrix:
    """(3V, 3V) tangent stiffness H = -dF/dx (the Hessian of the spring energy), symmetric.

    DOF ``3 * v + a`` is axis ``a`` of particle ``v``. The Jacobian of the spring forces is
    ``-H``. See :class:`StiffnessAssembler` for repeated assembly and eliminated supports.
    """
    return StiffnessAssembler(springs)(x, convexify=convexify)


def gershgorin_bound(x: np.ndarray, springs: SpringSet) -> np.ndarray:
    """(V,) per-particle Gershgorin bound on the tangent stiffness (N/m).

    The largest absolute row sum of the particle's three rows of H: every eigenvalue of H
    restricted to any set of particles is at most the largest of these. Used for stable
    time steps (RK4) and fictitious masses (dynamic relaxation).
    """
    b = np.abs(_blocks(np.asarray(x, dtype=np.float64), springs, False)).sum(axis=2)  # (S, 3)
    absinc = abs(springs.incidence_t)
    return 2.0 * np.max(absinc @ b, axis=1)
