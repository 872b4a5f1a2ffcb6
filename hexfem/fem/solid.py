"""Solid model: plates as quadratic tetrahedra through the thickness (scikit-fem TetP2).

Supports act on the through-thickness line of nodes under every supported mid-surface point
(see :func:`solve_solid`); loads are self-weight, pressure on the top faces of panels and point
loads spread over the through-thickness line nearest to the given point.
"""

from __future__ import annotations

import logging
import time
from typing import Sequence

import numpy as np
import scipy.sparse as sp

from .. import linalg
from ..errors import InputError, SingularSystemError
from .lumped import line_mass_forces, line_mass_gravity
from .problem import PART_PANEL, Loads, Structure, Support
from .results import FemResult
from .solid_mesh import ThinSolidMesh, thin_solid_mesh
from .solve import MECHANISM_HINT

__all__ = [
    "solve_solid",
    "SolidNodes",
    "solid_nodes",
    "support_constraints",
    "tie_matrix",
    "assemble_elasticity",
    "InternalForces",
]

log = logging.getLogger("hexfem")

#: Directions of a fixed component closer than this (1 - cos^2) to the allowed through-thickness
#: directions count as lying in them (about 0.6 degrees).
_ALIGN_TOL = 1e-4


class SolidNodes:
    """Every finite-element node with its place in the plate.

    Attributes
    ----------
    points : (P, 3)
        Node coordinates (P1 vertices, then P2 edge nodes, in scikit-fem's DOF order).
    proj : (P, 3)
        The mid-surface point under the node (what support selectors are matched against).
    zeta : (P,)
        Through-thickness position, -1/2 bottom .. +1/2 top (0 on the mid-surface).
    normal : (P, 3)
        Unit direction of the through-thickness line of nodes the node lies on (the mid-surface
        normal inside a part, the mitre direction at a fold).
    mid_node : (P,)
        Mid-surface node under a vertex node; -1 for edge nodes.
    mid_pair : (P, 2)
        Mid-surface nodes under the two ends of an edge node ((m, m) for a vertex node).
    flat : (P, 3) bool
        Whether a part at the node's mid-surface node(s) lies in a plane x = c, y = c or
        z = c (its normal along that axis): a plane support through such a node holds that
        part's mid-surface, not a line across it (see :func:`support_constraints`).
    """

    def __init__(self, points, proj, zeta, normal, mid_node, mid_pair, flat=None):
        self.points, self.proj, self.zeta, self.normal = points, proj, zeta, normal
        self.mid_node, self.mid_pair = mid_node, mid_pair
        self.flat = np.zeros((len(points), 3), dtype=bool) if flat is None else flat


def solid_nodes(solid: ThinSolidMesh, mesh, sbasis) -> SolidNodes:
    """Node table for a scalar scikit-fem basis on the thin-solid mesh (P1 or P2)."""
    n_dofs = sbasis.N
    proj = np.zeros((n_dofs, 3))
    zeta = np.zeros(n_dofs)
    normal = np.zeros((n_dofs, 3))
    mid_node = np.full(n_dofs, -1, dtype=np.int64)
    vd = sbasis.nodal_dofs[0]
    mid_v = solid.node_mid
    proj[vd] = solid.mid.points[mid_v]
    zeta[vd] = solid.node_zeta
    line = solid.offset / np.linalg.norm(solid.offset, axis=1, keepdims=True)
    normal[vd] = line[mid_v]
    mid_node[vd] = mid_v
    mid_pair = np.zeros((n_dofs, 2), dtype=np.int64)
    mid_pair[vd] = mid_v[:, None]
    if sbasis.edge_dofs.size:
        ed = sbasis.edge_dofs[0]
        a, b = mesh.edges
        mid_pair[ed] = np.stack([mid_v[a], mid_v[b]], axis=1)
        proj[ed] = 0.5 * (solid.mid.points[mid_v[a]] + solid.mid.points[mid_v[b]])
        zeta[ed] = 0.5 * (solid.node_zeta[a] + solid.node_zeta[b])
        nn = line[mid_v[a]] + line[mid_v[b]]
        normal[ed] = nn / np.linalg.norm(nn, axis=1, keepdims=True)
    # the axis planes each mid-surface node's parts lie in (triangle normals = part normals)
    tri = solid.mid.triangles
    p = solid.mid.points[tri]
    tn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    tn /= np.linalg.norm(tn, axis=1, keepdims=True)
    aligned = 1.0 - tn**2 < _ALIGN_TOL  # (T, 3)
    flat_mid = np.zeros((len(solid.mid.points), 3), dtype=bool)
    np.logical_or.at(flat_mid, tri.ravel(), np.repeat(aligned, 3, axis=0))
    flat = np.zeros((n_dofs, 3), dtype=bool)
    flat[vd] = flat_mid[mid_v]
    if sbasis.edge_dofs.size:
        flat[ed] = flat_mid[mid_v[a]] | flat_mid[mid_v[b]]
    return SolidNodes(sbasis.doflocs.T.copy(), proj, zeta, normal, mid_node, mid_pair, flat)


# ----------------------------------------------------------------------------- junction ties
def _p2_values(lam: np.ndarray, order: int) -> np.ndarray:
    """(..., 10) TetP2 (or (..., 4) TetP1) shape values at barycentric coordinates (..., 4)."""
    if order == 1:
        return lam
    vert = lam * (2 * lam - 1)
    edge = np.stack([4 * lam[..., i] * lam[..., j] for i, j in _TET_EDGES], axis=-1)
    return np.concatenate([vert, edge], axis=-1)


#: The edges of a tetrahedron in scikit-fem's (VTK tetra10) order of the P2 edge nodes.
_TET_EDGES = ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))
#: The faces of a tetrahedron (each opposite the vertex missing from it).
_TET_FACES = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))


def _p2_slopes(lam: np.ndarray, dlam: np.ndarray, d: np.ndarray, order: int) -> np.ndarray:
    """(..., 10) (or (..., 4)) directional derivatives grad N_k . d of the shape functions.

    ``lam`` (..., 4) barycentric coordinates, ``dlam`` (..., 4, 3) their gradients, ``d``
    (..., 3) the direction (not normalised).
    """
    s = np.einsum("...kj,...j->...k", dlam, d)  # grad lambda_k . d
    if order == 1:
        return s
    vert = (4 * lam - 1) * s
    edge = np.stack([4 * (lam[..., i] * s[..., j] + lam[..., j] * s[..., i]) for i, j in _TET_EDGES], axis=-1)
    return np.concatenate([vert, edge], axis=-1)


def _closest_in_triangle(x, a, b, c):
    """Closest points to ``x`` on the triangles (a, b, c) (Ericson, Real-Time Collision Detection 5.1.5)."""
    ab, ac, ap = b - a, c - a, x - a
    d1, d2 = np.einsum("...i,...i", ab, ap), np.einsum("...i,...i", ac, ap)
    bp = x - b
    d3, d4 = np.einsum("...i,...i", ab, bp), np.einsum("...i,...i", ac, bp)
    cp = x - c
    d5, d6 = np.einsum("...i,...i", ab, cp), np.einsum("...i,...i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        v_in, w_in = vb / den, vc / den
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    out = a + v_in[..., None] * ab + w_in[..., None] * ac  # inside the face
    cases = [  # (condition, point), the later ones overriding (Voronoi regions are disjoint)
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), b + t_bc[..., None] * (c - b)),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + t_ac[..., None] * ac),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + t_ab[..., None] * ab),
        ((d6 >= 0) & (d5 <= d6), c),
        ((d3 >= 0) & (d4 <= d3), b),
        ((d1 <= 0) & (d2 <= 0), a),
    ]
    for cond, pt in cases:
        out = np.where(cond[..., None], np.broadcast_to(pt, out.shape), out)
    return out


def _closest_in_tet(x, X, lam):
    """Closest points to ``x`` (..., 3) in the tetrahedra X (..., 4, 3); ``lam`` x's barycentric coordinates."""
    best = x.copy()
    dist = np.full(x.shape[:-1], np.inf)
    for f in _TET_FACES:
        q = _closest_in_triangle(x, X[..., f[0], :], X[..., f[1], :], X[..., f[2], :])
        dq = np.linalg.norm(q - x, axis=-1)
        better = dq < dist
        best = np.where(better[..., None], q, best)
        dist = np.where(better, dq, dist)
    inside = lam.min(axis=-1) >= 0
    return np.where(inside[..., None], x, best), np.where(inside, 0.0, dist)


#: A slave node farther than this fraction of its own part's thickness from the parts it is
#: tied to does not meet them: the tie is refused.
TIE_GAP_LIMIT = 1.0


def tie_matrix(solid: ThinSolidMesh, mesh, sbasis, nodes: SolidNodes, *, order: int, candidates: int = 48):
    """Scalar ties of the slave nodes at junctions.

    Every node of a slave copy's through-thickness line, and every edge node on its junction
    side face, follows the displacement of the master parts' solid: u_s = sum_k w_k u_k. The
    master element is the one of the master parts nearest to the node (the ``candidates``
    nearest by centroid, then by the exact distance from the node to each tetrahedron; of
    those the node touches, the one whose weights sum smallest in magnitude). A node inside
    it takes the element's shape functions at the node; a node outside it (half a wall's
    thickness beyond a panel's outline, or beside a short element at a mitre) the first-order
    extension from its closest point x_c in the element, u(x_c) + grad u(x_c) (x_s - x_c).
    Both reproduce every linear field, so rigid motions are tied exactly and the tie forces
    stay in force and moment balance; unlike the element's polynomial extrapolated to the
    node (which the choice by the smallest barycentric coordinate used before), the weights
    grow only linearly with the gap over the element's size, and the choice does not depend
    on the element's shape. A node farther from the master parts than ``TIE_GAP_LIMIT`` of its
    own part's thickness does not meet them: refused. Chains (a slave interpolated from nodes
    that are slaves themselves) are substituted through.

    Returns
    -------
    P : (P, P) csr
        u = P u with identity rows for free nodes and zero columns for slave nodes.
    slave : (P,) bool
    gap : float
        The largest distance in m from a slave node to the master solid it follows.
    """
    from scipy.spatial import cKDTree

    j = solid.junctions
    n = sbasis.N
    ma, mb = nodes.mid_pair[:, 0], nodes.mid_pair[:, 1]
    ep = solid.mid.edge_pairs
    n_mid = len(solid.mid.points)
    keys = np.sort(np.stack([ma, mb], axis=1), axis=1)
    key = keys[:, 0] * n_mid + keys[:, 1]
    on_cut = np.isin(key, ep[:, 0] * n_mid + ep[:, 1]) | (ma == mb)
    slave = j.slave[ma] & j.slave[mb] & on_cut
    ids = np.flatnonzero(slave)
    if ids.size == 0:
        return sp.identity(n, format="csr"), slave, 0.0
    allowed = (j.master_faces[ma[ids]] + j.master_faces[mb[ids]]).astype(bool).tocsr()
    p = mesh.p.T
    t = mesh.t.T
    centroid = p[t].mean(axis=1)
    xs = nodes.points[ids]
    # candidates among the master parts' own tetrahedra, grouped by the set of master parts
    groups: dict = {}
    for r in range(len(ids)):
        groups.setdefault(tuple(allowed.indices[allowed.indptr[r]:allowed.indptr[r + 1]]), []).append(r)
    k = min(candidates, len(t))
    cand = np.full((len(ids), k), -1, dtype=np.int64)
    for parts, rows in groups.items():
        own = np.flatnonzero(np.isin(solid.tet_part, parts))
        if own.size == 0:
            continue
        kk = min(k, own.size)
        _, c = cKDTree(centroid[own]).query(xs[rows], k=kk)
        c = own[np.asarray(c).reshape(len(rows), kk)]
        cand[np.asarray(rows)[:, None], np.arange(kk)] = c
        cand[rows, kk:] = c[:, :1]  # pad with the nearest
    if np.any(cand < 0):
        bad = ids[int(np.flatnonzero(np.any(cand < 0, axis=1))[0])]
        raise InputError(f"cannot tie the junction node at {nodes.points[bad].round(6).tolist()}: the parts it "
                         "meets have no elements; check that the parts share their edges")
    x = p[t[cand]]  # (s, k, 4, 3)
    A = (x[:, :, 1:] - x[:, :, :1]).transpose(0, 1, 3, 2)
    Ainv = np.linalg.inv(A)  # rows: grad lambda_1..3
    dlam = np.concatenate([-Ainv.sum(axis=2, keepdims=True), Ainv], axis=2)  # (s, k, 4, 3)
    xk = np.broadcast_to(xs[:, None, :], (len(ids), k, 3))
    l123 = np.einsum("skij,skj->ski", Ainv, xk - x[:, :, 0])
    lam = np.concatenate([1 - l123.sum(axis=-1, keepdims=True), l123], axis=-1)
    xc, dist = _closest_in_tet(xk, x, lam)
    lc = np.einsum("skij,skj->ski", Ainv, xc - x[:, :, 0])
    lam_c = np.clip(np.concatenate([1 - lc.sum(axis=-1, keepdims=True), lc], axis=-1), 0.0, 1.0)
    w = _p2_values(lam_c, order) + _p2_slopes(lam_c, dlam, xk - xc, order)  # (s, k, nb)
    # nearest first; of the elements touching the closest point (equal distances to round-off
    # of the node's thickness), the best conditioned weights
    thick = np.maximum(np.linalg.norm(solid.offset[ma[ids]], axis=1), np.linalg.norm(solid.offset[mb[ids]], axis=1))
    near = dist <= dist.min(axis=1, keepdims=True) + 1e-6 * thick[:, None]
    score = np.where(near, np.abs(w).sum(axis=-1), np.inf)
    best = np.argmin(score, axis=1)
    row = np.arange(len(ids))
    gap = dist[row, best]
    ratio = gap / thick
    if np.any(ratio > TIE_GAP_LIMIT):
        r = int(np.argmax(ratio))
        raise InputError(
            f"cannot tie the junction node at {nodes.points[ids[r]].round(6).tolist()} to the parts it meets: "
            f"it lies {gap[r] * 1e3:.3g} mm from them, more than its part's thickness {thick[r] * 1e3:.3g} mm; "
            "check that the parts share their edges")
    tet = cand[row, best]
    w = w[row, best]  # (s, nb)
    cols = sbasis.element_dofs[:, tet].T  # (s, nb)
    keep = np.flatnonzero(~slave)
    P = sp.csr_matrix(
        (np.concatenate([np.ones(keep.size), w.ravel()]),
         (np.concatenate([keep, np.repeat(ids, w.shape[1])]), np.concatenate([keep, cols.ravel()]))),
        shape=(n, n),
    )
    for _ in range(16):
        if P[:, ids].nnz == 0:
            break
        P = (P @ P).tocsr()
        P.eliminate_zeros()
    else:
        raise InputError("junction ties form a cycle; the parts at a junction cannot be ordered")
    return P, slave, float(gap.max())


# ----------------------------------------------------------------------------- supports
def _segment_tangents(support: Support, x: np.ndarray, tol: float) -> np.ndarray:
    """(k, 3, 3) sum of t t^T over the support's segments (and plane lines) passing x."""
    acc = np.zeros((len(x), 3, 3))
    for a, b in support.segments:
        ab = b - a
        length2 = float(ab @ ab)
        if length2 <= 0:
            continue
        t = np.clip((x - a) @ ab / length2, 0.0, 1.0)
        on = np.linalg.norm(x - (a + t[:, None] * ab), axis=1) <= tol
        u = ab / np.sqrt(length2)
        acc[on] += np.outer(u, u)
    return acc


def support_constraints(
    supports: Sequence[Support], nodes: SolidNodes, *, tol: float
) -> tuple[np.ndarray, np.ndarray]:
    """Constrained directions of every node.

    Returns
    -------
    node : (c,) int
        Node of every constraint (a node may appear up to 3 times).
    direction : (c, 3)
        Unit direction d of the constraint d . u = 0.

    Notes
    -----
    A support selects the nodes whose mid-surface point ``proj`` it holds (the whole
    through-thickness line under a supported point or segment). Then:

    * translations only ("pinned" and subsets): the mid-surface nodes of the line get every
      fixed component; the other nodes of the line get the fixed components that do not
      restrain the rotation of the line about the support: the component along the line
      (the normal inside a part, the mitre direction at a fold), and along a
      supported segment or plane also the tangential one ("hard" simple support: the line may
      rotate about the segment only). A pinned point is a hinge, a pinned edge a hinge line.
      Where a part lies in a supported plane (an end wall in x = 0), the support holds its
      mid-surface, as in the shell model, and the lines through it, including the mitred
      lines of the folds to the parts that cross the plane, keep the component along the
      line only: their other nodes lie up to t / 2 off the plane, and fixing the tangential
      component there would clamp the crossing parts' ends in their own plane (a deep wall's
      slope held over its thickness: a simply supported box beam with end walls came out
      three times too stiff).
    * any rotation fixed: every node of the line gets every fixed translation. 'clamped'
      (all six) fixes the whole line; a symmetry plane x = c of a plate is 'ux,ry,rz'. A fixed
      rotation is restrained only through the fixed translations (the solid has no
      rotational unknowns): 'uz,rx,ry' on a horizontal plate does not clamp it.
    """
    eye = np.eye(3)
    node_list, dir_list = [], []
    for s in supports:
        fixed = tuple(bool(f) for f in s.fixed)
        trans, rot = np.array(fixed[:3]), any(fixed[3:])
        if not trans.any():
            continue
        idx = np.flatnonzero(s.node_mask(nodes.proj, tol=tol))
        if idx.size == 0:
            continue
        v_dirs = eye[trans]
        mid = np.abs(nodes.zeta[idx]) < 1e-9
        if rot:
            full = np.ones(idx.size, dtype=bool)
        else:
            full = mid
        # nodes with every fixed component
        k = np.flatnonzero(full)
        node_list.append(np.repeat(idx[k], len(v_dirs)))
        dir_list.append(np.tile(v_dirs, (k.size, 1)))
        k = np.flatnonzero(~full)
        if k.size:
            ids = idx[k]
            n = nodes.normal[ids]
            w = n[:, :, None] * n[:, None, :]
            w += _segment_tangents(s, nodes.proj[ids], tol)
            for axis, _ in s.planes:
                line = np.cross(n, eye[axis])
                norm = np.linalg.norm(line, axis=1)
                ok = (norm > 1e-6) & ~nodes.flat[ids, axis]
                line[ok] /= norm[ok, None]
                line[~ok] = 0.0
                w += line[:, :, None] * line[:, None, :]
            # orthogonal projector onto span W, then the part of V inside W
            lam, q = np.linalg.eigh(w)
            q = q * (lam > 1e-9 * np.maximum(lam[:, -1:], 1e-300))[:, None, :]
            pw = q @ q.transpose(0, 2, 1)
            pv = np.diag(trans.astype(float))
            s_mat = pv @ pw @ pv
            lam, q = np.linalg.eigh(s_mat)
            take = lam > 1.0 - _ALIGN_TOL
            r, c = np.nonzero(take)
            node_list.append(ids[r])
            dir_list.append(q[r, :, c])
    if not node_list:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    return np.concatenate(node_list), np.concatenate(dir_list)


def _constraint_frames(n_nodes: int, node: np.ndarray, direction: np.ndarray):
    """Merge constraints per node into (fixed dofs, local frames of oblique nodes)."""
    acc = np.zeros((n_nodes, 3, 3))
    np.add.at(acc, node, direction[:, :, None] * direction[:, None, :])
    held = np.unique(node)
    lam, q = np.linalg.eigh(acc[held])
    lam, q = lam[:, ::-1], q[:, :, ::-1]  # descending
    rank = (lam > 1e-8 * lam[:, :1]).sum(axis=1)
    basis = q * (np.arange(3)[None, :] < rank[:, None])[:, None, :]
    proj = basis @ basis.transpose(0, 2, 1)
    diag = np.einsum("kii->ki", proj)
    axis_aligned = np.all(np.abs(proj - np.eye(3) * diag[:, None, :]) < 1e-12, axis=(1, 2)) & np.all(
        (np.abs(diag) < 1e-12) | (np.abs(diag - 1) < 1e-12), axis=1
    )
    fixed = []
    a = held[axis_aligned]
    comp = diag[axis_aligned] > 0.5
    r, c = np.nonzero(comp)
    fixed.append(3 * a[r] + c)
    obl = ~axis_aligned
    b = held[obl]
    frames = q[obl].transpose(0, 2, 1)  # rows: local axes, constrained ones first
    r_obl = rank[obl]
    rr, cc = np.nonzero(np.arange(3)[None, :] < r_obl[:, None])
    fixed.append(3 * b[rr] + cc)
    return np.sort(np.concatenate(fixed)), b, frames


def _rigid_rank(points: np.ndarray, node: np.ndarray, direction: np.ndarray) -> int:
    """Rank (of 6) of the rigid-body motions the constraints prevent."""
    if node.size == 0:
        return 0
    x = points[node]
    rows = np.hstack([direction, np.cross(x - x.mean(axis=0), direction)])
    scale = np.ptp(x, axis=0).max() if len(x) > 1 else 1.0
    rows[:, 3:] /= max(scale, 1e-300)
    sv = np.linalg.svd(rows, compute_uv=False)
    return int((sv > 1e-9 * sv[0]).sum())


# ----------------------------------------------------------------------------- solver
#: ``solver['name']`` of a solid result, per linalg method.
_SOLVER_NAMES = {"pardiso": "pypardiso (MKL PARDISO, Cholesky)", "splu": "scipy SuperLU"}


def _solve_spd(a: sp.csr_matrix, b: np.ndarray, residual=None, *,
               steps: int = linalg.REFINEMENT_STEPS) -> tuple[np.ndarray, dict]:
    """Direct solve of a symmetric positive definite system, refined and checked.

    ``residual(x)`` returns b - A x evaluated accurately (default: with ``a``). For a thin
    solid, ``a @ x`` in floating point loses about eps |A| |x|, far more than the loads at
    the nodes; the model passes an element-level residual in difference form instead, and up
    to ``steps`` rounds of iterative refinement drive that residual down. The pass/fail test
    is the normwise backward error against ``linalg.BACKWARD_LIMIT``
    (:func:`hexfem.linalg.solve_refined`); pardiso when installed, else SuperLU.

    Raises
    ------
    SingularSystemError
        When the factorisation fails or the backward error exceeds the limit.
    """
    method = "pardiso" if linalg.pardiso_available() else "splu"
    try:
        factor = linalg.factorize(a, definite=True, method=method, what="stiffness matrix")
    except SingularSystemError as exc:
        raise SingularSystemError(f"{exc}: {MECHANISM_HINT}") from None
    with factor:
        ref = linalg.solve_refined(factor, a, b, residual=residual, steps=steps, hint=MECHANISM_HINT)
    rel = float(np.linalg.norm(ref.r) / max(float(np.linalg.norm(b)), 1e-300))
    info = {"name": _SOLVER_NAMES[method], "relative_residual": rel,
            "backward_error": ref.backward_error, "refinement_steps": ref.accepted}
    return ref.x, info


# ----------------------------------------------------------------------------- assembly
def assemble_elasticity(sbasis, lam: np.ndarray, mu: np.ndarray, *, chunk: int = 8192) -> sp.csr_matrix:
    """Isotropic elasticity stiffness for the vector field (dofs 3 i + c of scalar node i).

    Element blocks K_ij = lam g_i g_j^T + mu g_j g_i^T + mu (g_i . g_j) I integrated with the
    basis' quadrature (vectorised over elements), summed as 3 x 3 blocks into a BSR matrix.
    ``lam``, ``mu`` : (E,) Lame parameters per element in Pa.
    """
    n_el, nb = sbasis.element_dofs.shape[1], sbasis.Nbfun
    n = sbasis.N
    dofs = sbasis.element_dofs.T.astype(np.int64)
    key = np.repeat(dofs, nb, axis=1).ravel() * n + np.tile(dofs, (1, nb)).ravel()
    ukey, inv = np.unique(key, return_inverse=True)
    blocks = np.empty((n_el, nb, nb, 3, 3))
    dx = sbasis.dx
    eye = np.eye(3)
    for s in range(0, n_el, chunk):
        e = slice(s, min(s + chunk, n_el))
        g = _gradients_chunk(sbasis, e)
        w = dx[e]
        k, q = g.shape[0], g.shape[1]
        gf = g.reshape(k, q, nb * 3)
        o = np.matmul(gf.transpose(0, 2, 1) * w[:, None, :], gf).reshape(k, nb, 3, nb, 3)
        lap = np.einsum("eq,eqia,eqja->eij", w, g, g)
        b = lam[e, None, None, None, None] * o + mu[e, None, None, None, None] * o.transpose(0, 1, 4, 3, 2)
        b = b.transpose(0, 1, 3, 2, 4)
        b += (mu[e, None, None] * lap)[:, :, :, None, None] * eye
        blocks[e] = b
    blocks = blocks.reshape(-1, 9)
    data = np.empty((ukey.size, 9))
    for c in range(9):
        data[:, c] = np.bincount(inv, weights=blocks[:, c], minlength=ukey.size)
    rows, cols = ukey // n, ukey % n
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))])
    return sp.bsr_matrix((data.reshape(-1, 3, 3), cols, indptr), shape=(3 * n, 3 * n)).tocsr()


def _gradients_chunk(sbasis, e: slice) -> np.ndarray:
    g = np.stack([sbasis.basis[i][0].grad[:, e] for i in range(sbasis.Nbfun)])  # (nb, 3, k, q)
    return g.transpose(2, 3, 0, 1)


def _assemble_scalar_load(sbasis, density: np.ndarray) -> np.ndarray:
    """(N,) integral of density x phi_i over the elements; ``density`` (E,)."""
    phi = np.stack([np.asarray(sbasis.basis[i][0]) for i in range(sbasis.Nbfun)])  # (nb, E, q)
    fe = np.einsum("ieq,eq->ie", phi, sbasis.dx) * density[None, :]
    return np.bincount(sbasis.element_dofs.ravel(), weights=fe.ravel(), minlength=sbasis.N)



class InternalForces:
    """Nodal internal forces g(u) = K u evaluated element by element in difference form.

    Displacement gradients use u_i - u_0 of every element (exact since the shape-function
    gradients sum to zero), and the last node's force is minus the sum of the others, so a
    rigid translation gives exactly zero and the forces of every element are self-balanced.
    Rounding then scales with the strains, not with |K| |u| as in ``K @ u``.
    """

    def __init__(self, sbasis, lam: np.ndarray, mu: np.ndarray, *, chunk: int = 8192):
        self.sbasis, self.lam, self.mu, self.chunk = sbasis, lam, mu, chunk

    def __call__(self, u3: np.ndarray) -> np.ndarray:
        sb = self.sbasis
        n_el = sb.element_dofs.shape[1]
        dofs = sb.element_dofs.T
        out = np.zeros((sb.N, 3))
        for s in range(0, n_el, self.chunk):
            e = slice(s, min(s + self.chunk, n_el))
            g = _gradients_chunk(sb, e)  # (k, q, nb, 3)
            ue = u3[dofs[e]]  # (k, nb, 3)
            du = ue - ue[:, :1]
            gu = np.einsum("kic,kqij->kqcj", du, g)  # d u_c / d x_j
            eps = 0.5 * (gu + gu.transpose(0, 1, 3, 2))
            tr = np.einsum("kqii->kq", eps)
            sig = 2 * self.mu[e, None, None, None] * eps
            sig += (self.lam[e, None] * tr)[:, :, None, None] * np.eye(3)
            sig *= sb.dx[e][:, :, None, None]
            fe = np.einsum("kqcj,kqij->kic", sig, g)  # (k, nb, 3)
            fe[:, -1] = -fe[:, :-1].sum(axis=1)
            for c in range(3):
                out[:, c] += np.bincount(dofs[e].ravel(), weights=fe[:, :, c].ravel(), minlength=sb.N)
        return out

# ----------------------------------------------------------------------------- main
def _von_mises(s: np.ndarray) -> np.ndarray:
    """von Mises stress of (..., 3, 3) tensors."""
    d = s[..., 0, 0] - s[..., 1, 1], s[..., 1, 1] - s[..., 2, 2], s[..., 2, 2] - s[..., 0, 0]
    shear = s[..., 0, 1] ** 2 + s[..., 1, 2] ** 2 + s[..., 0, 2] ** 2
    return np.sqrt(0.5 * (d[0] ** 2 + d[1] ** 2 + d[2] ** 2) + 3.0 * shear)


def _line_weights(nodes: SolidNodes, ids: np.ndarray) -> np.ndarray:
    """Consistent weights (sum 1) of a unit line load along the thickness at nodes ``ids``."""
    z = nodes.zeta[ids]
    order = np.argsort(z)
    zs = z[order]
    w = np.zeros(len(ids))
    if len(zs) == 1:
        w[:] = 1.0
        return w
    if len(zs) % 2 == 1 and len(zs) >= 3 and np.allclose(zs[1::2], 0.5 * (zs[:-1:2] + zs[2::2])):
        # quadratic elements: Simpson's rule per layer
        h = zs[2::2] - zs[:-1:2]
        ws = np.zeros(len(zs))
        ws[:-1:2] += h / 6
        ws[2::2] += h / 6
        ws[1::2] += 4 * h / 6
    else:
        h = np.diff(zs)
        ws = np.zeros(len(zs))
        ws[:-1] += h / 2
        ws[1:] += h / 2
    w[order] = ws / ws.sum()
    return w


def _lumped_forces(structure: Structure, nodes: SolidNodes, gravity, *, tol: float) -> np.ndarray:
    """(P, 3) weight of the lumped line masses on the nodes of the mid-surface along each line.

    The lines (node axes) run along edges of the mid-surface; the nodes at the mid-surface
    (zeta = 0: the middle nodes of the through-thickness lines and the quadratic nodes between
    them) that lie on a line carry its mass, one node per point where junction copies of a
    point coincide (the ties pass a slave copy's share to its masters anyway).
    """
    mid = np.flatnonzero(np.abs(nodes.zeta) < 1e-9)
    key = np.round(nodes.points[mid] / tol).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    ids = mid[np.sort(first)]
    f = np.zeros((len(nodes.points), 3))
    f[ids] = line_mass_forces(nodes.points[ids], structure.line_mass_segments, structure.line_mass_kg,
                              gravity, tol=tol)
    return f


def _as_supports(supports) -> list:
    if isinstance(supports, Support):
        return [supports]
    out = list(supports or ())
    for s in out:
        if not isinstance(s, Support):
            raise InputError(f"supports must be Support objects, got {type(s).__name__}")
    return out


def solve_solid(
    structure: Structure,
    supports: Support | Sequence[Support],
    loads: Loads,
    *,
    mesh_size: float,
    layers: int = 1,
    order: int = 2,
    tol: float | None = None,
) -> FemResult:
    """Linear static analysis of planar parts as a thin solid of quadratic tetrahedra.

    Every face of ``structure.mesh`` is meshed as a plate of its thickness: gmsh triangles on
    the mid-surface (parts sharing an edge share nodes), extruded along the nodal normals to
    -t/2 .. +t/2 (mitred at folds) in ``layers`` prisms, each split into three tetrahedra;
    scikit-fem quadratic tetrahedra (``order=2``, 4-point quadrature) or linear ones
    (``order=1``; they lock on thin plates, for comparison only). Where three or more parts
    meet at an edge (a wall under two panels) or a wall is oriented against the panel it
    hangs from, two parts stay joined and the others are tied to them (:func:`tie_matrix`).

    Parameters
    ----------
    structure : Structure
        Panels and walls. Panels must be oriented consistently; walls may face either way.
    supports : Support or sequence of Support
        See :func:`support_constraints` for how a selector acts through the thickness.
    loads : Loads
        Self-weight (density x gravity per element, and the structure's lumped line masses
        on the mid-surface nodes along their lines), pressure on the top (+normal) face of
        every panel acting against the normal, point loads spread over the through-thickness
        line of the mid-surface node nearest the given point (consistent weights).
    mesh_size : float
        Target in-plane element size in m (keep it at 3 thicknesses or less on thin plates).
    layers : int
        Prism layers through the thickness.
    order : int
        2 (TetP2, default) or 1 (TetP1).
    tol : float, optional
        Distance in m within which a node's mid-surface point counts as supported
        (default 1e-6 of the structure size).

    Returns
    -------
    FemResult
        model 'solid-tetp2' (or 'solid-tetp1'); ``cells`` {'tetra10': ...} (or 'tetra');
        displacement and support reactions at every node; point_data 'von_mises_pa'
        (nodal average), 'utilisation'; cell_data 'von_mises_pa' (centroid),
        'von_mises_max_pa' (largest at the element's corners), 'von_mises_top_pa' /
        'von_mises_bottom_pa' (largest at the top / bottom corners of the element's column of
        prisms: the extreme fibres), 'utilisation' (corner maximum / strength), 'part',
        'kind' and 'part_kind' (0 panel, 1 wall), 'thickness_m', 'layer'. ``von_mises_max``
        and ``utilisation_max`` are the largest corner values. solver: name, relative_residual, backward_error,
        refinement_steps, element, layers, constrained_dofs, oblique_nodes, tied_nodes.
    """
    from skfem import Basis, ElementTetP1, ElementTetP2, FacetBasis, LinearForm, MeshTet

    if not isinstance(structure, Structure):
        raise InputError(f"structure must be a Structure, got {type(structure).__name__}")
    if not (isinstance(loads, Loads) or (hasattr(loads, "face_traction") and hasattr(loads, "point_loads"))):
        raise InputError(f"loads must be a Loads, a LoadCase or FaceLoads, got {type(loads).__name__}")
    if order not in (1, 2):
        raise InputError(f"order must be 1 or 2, got {order!r}")
    try:
        mesh_size = float(mesh_size)
    except (TypeError, ValueError):
        raise InputError(f"mesh_size must be a length in m, got {mesh_size!r}") from None
    if not np.isfinite(mesh_size) or mesh_size <= 0:
        raise InputError(f"mesh_size must be a positive length in m, got {mesh_size!r}")
    supports = _as_supports(supports)
    pm = structure.mesh
    lo, hi = pm.bounding_box
    size = float(np.max(hi - lo)) or 1.0
    tol = 1e-6 * size if tol is None else float(tol)
    if not np.isfinite(tol) or tol < 0:
        raise InputError(f"tol must be a non-negative length in m, got {tol!r}")
    timings: dict = {}

    # ------------------------------------------------------------------ mesh
    t0 = time.perf_counter()
    solid = thin_solid_mesh(pm, structure.thickness, mesh_size=mesh_size, layers=layers, kind=structure.kind)
    mesh = MeshTet(np.ascontiguousarray(solid.points.T), np.ascontiguousarray(solid.tets.T))
    elem = ElementTetP2() if order == 2 else ElementTetP1()
    intorder = 2
    sbasis = Basis(mesh, elem, intorder=intorder)
    nodes = solid_nodes(solid, mesh, sbasis)
    if solid.junctions is not None:
        P_tie, tied, tie_gap = tie_matrix(solid, mesh, sbasis, nodes, order=order)
    else:
        P_tie, tied, tie_gap = None, np.zeros(sbasis.N, dtype=bool), 0.0
    timings["mesh"] = time.perf_counter() - t0
    n_el, n_nodes = mesh.t.shape[1], sbasis.N
    ndof = 3 * n_nodes
    log.info("solid: %d tetrahedra, %d nodes, %d dofs", n_el, n_nodes, ndof)

    # ------------------------------------------------------------------ assemble
    t0 = time.perf_counter()
    mats = structure.materials
    mat = structure.material[solid.tet_part]
    E = np.array([m.E for m in mats], float)[mat]
    nu = np.array([m.nu for m in mats], float)[mat]
    rho = np.array([m.density for m in mats], float)[mat]
    strength = np.array([m.strength for m in mats], float)[mat]
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    K = assemble_elasticity(sbasis, lam, mu)

    f = np.zeros((n_nodes, 3))
    if not isinstance(loads, Loads):
        # part tractions (hexfem.fem.loading) spread through the thickness as body forces
        # (exact for self-weight; surface loads act on the mid-surface, as the shell applies them)
        body = np.asarray(loads.face_traction(structure), float) / structure.thickness[:, None]
        for c in range(3):
            f[:, c] += _assemble_scalar_load(sbasis, body[solid.tet_part, c])
    elif loads.self_weight:
        f += _assemble_scalar_load(sbasis, rho)[:, None] * np.asarray(loads.gravity, float)[None, :]
    if isinstance(loads, Loads) and loads.pressure != 0.0:
        top_facets = _top_panel_facets(mesh, solid, structure)
        if top_facets.size:
            fb = FacetBasis(mesh, elem, facets=top_facets, intorder=intorder)
            p = float(loads.pressure)
            for c in range(3):
                f[:, c] += LinearForm(lambda v, w, c=c: -p * w.n[c] * v).assemble(fb)
    if len(loads.point_loads):
        from .meshing import point_load_nodes

        near = point_load_nodes(solid.mid.points, solid.mid.triangles, loads.point_loads[:, :3])
        for k, m_node in enumerate(near):
            d = np.linalg.norm(nodes.proj - solid.mid.points[m_node], axis=1)
            ids = np.flatnonzero(d <= 1e-9 * size)
            f[ids] += _line_weights(nodes, ids)[:, None] * loads.point_loads[k, 3:][None, :]
    if structure.joint_bodies is not None:
        raise InputError("the solid model has no screwed joints: analyse panel boxes with joints = 'rigid' "
                         "for a solid model, or use the shell model")
    if len(structure.line_mass_kg) and np.any(line_mass_gravity(loads)):
        f += _lumped_forces(structure, nodes, line_mass_gravity(loads), tol=1e-6 * size)
    f = f.ravel()
    applied = f.reshape(-1, 3).sum(axis=0)
    timings["assemble"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ constraints + solve
    t0 = time.perf_counter()
    c_node, c_dir = support_constraints(supports, nodes, tol=tol)
    c_node, c_dir = c_node[~tied[c_node]], c_dir[~tied[c_node]]  # tied nodes follow their masters
    rank = _rigid_rank(nodes.points, c_node, c_dir)
    if rank < 6:
        raise InputError(
            f"supports {[s.label for s in supports]!r} restrain only {rank} of the 6 rigid-body "
            "motions of the structure; support more points or components"
        )
    fixed, obl_nodes, frames = _constraint_frames(n_nodes, c_node, c_dir)
    T, R = None, None
    if P_tie is not None:
        T = sp.kron(P_tie, sp.identity(3), format="csr")
    if obl_nodes.size:
        # u = T u~ with the local frames (rows) of oblique nodes: u_i = R_i^T u~_i
        keep = np.ones(ndof, dtype=bool)
        keep[(3 * obl_nodes[:, None] + np.arange(3)).ravel()] = False
        ii = np.flatnonzero(keep)
        a_idx, b_idx = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        rows = (3 * obl_nodes[:, None, None] + a_idx).ravel()
        cols = (3 * obl_nodes[:, None, None] + b_idx).ravel()
        vals = frames.transpose(0, 2, 1).ravel()  # T[3i+a, 3i+b] = R_i[b, a]
        R = sp.csr_matrix(
            (np.concatenate([np.ones(ii.size), vals]), (np.concatenate([ii, rows]), np.concatenate([ii, cols]))),
            shape=(ndof, ndof),
        )
        T = R if T is None else (T @ R).tocsr()
    if T is not None:
        Kt = (T.T @ K @ T).tocsr()
        ft = T.T @ f
    else:
        Kt, ft = K, f
    free = np.ones(ndof, dtype=bool)
    free[fixed] = False
    free[np.repeat(tied, 3)] = False
    Kff = Kt[free][:, free]
    internal = InternalForces(sbasis, lam, mu)

    def to_global(x: np.ndarray) -> np.ndarray:
        ut = np.zeros(ndof)
        ut[free] = x
        return T @ ut if T is not None else ut

    def residual(x: np.ndarray) -> np.ndarray:
        r = f - internal(to_global(x).reshape(-1, 3)).ravel()
        return (T.T @ r if T is not None else r)[free]

    x, info = _solve_spd(Kff.tocsr(), ft[free], residual)
    u = to_global(x)
    timings["solve"] = time.perf_counter() - t0

    # ------------------------------------------------------------------ post
    t0 = time.perf_counter()
    # support reactions: the residual in the reduced unknowns at the fixed ones (tie forces
    # are internal), turned back into global components
    r_red = internal(u.reshape(-1, 3)).ravel() - f
    if T is not None:
        r_red = T.T @ r_red
    held = np.zeros(ndof, dtype=bool)
    held[fixed] = True
    r_red = np.where(held, r_red, 0.0)
    reactions = (R @ r_red if R is not None else r_red).reshape(-1, 3)
    u3 = u.reshape(-1, 3)
    corners = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    cb = Basis(mesh, elem, quadrature=(corners, np.full(4, 1.0 / 24)))
    grads = np.stack([cb.basis[i][0].grad for i in range(cb.Nbfun)])  # (nb, 3, E, 4 corners)
    ue = u3[cb.element_dofs]  # (nb, E, 3)
    gu = np.einsum("iec,ijeq->eqcj", ue, grads)  # (E, corner, component, d/dx_j)
    eps = 0.5 * (gu + gu.transpose(0, 1, 3, 2))
    tr = np.einsum("eqii->eq", eps)
    sig = 2 * mu[:, None, None, None] * eps + (lam[:, None] * tr)[:, :, None, None] * np.eye(3)
    vm_corner = _von_mises(sig)
    vm_centroid = _von_mises(sig.mean(axis=1))
    vm_el = vm_corner.max(axis=1)
    util = vm_el / strength
    # nodal averages of the stress tensor at the vertices
    nv = mesh.p.shape[1]
    acc = np.zeros((nv, 3, 3))
    np.add.at(acc, mesh.t.T, sig)
    cnt = np.bincount(mesh.t.ravel(), minlength=nv)
    s_nodal = acc / cnt[:, None, None]
    vm_vertex = _von_mises(s_nodal)
    vm_points = np.zeros(n_nodes)
    vm_points[sbasis.nodal_dofs[0]] = vm_vertex
    if sbasis.edge_dofs.size:
        ea, eb = mesh.edges
        vm_points[sbasis.edge_dofs[0]] = _von_mises(0.5 * (s_nodal[ea] + s_nodal[eb]))
    # nodal utilisation: averaged stress over the weakest material at the node
    s_vertex = np.full(nv, np.inf)
    np.minimum.at(s_vertex, mesh.t.T, strength[:, None])
    s_points = np.zeros(n_nodes)
    s_points[sbasis.nodal_dofs[0]] = s_vertex
    if sbasis.edge_dofs.size:
        s_points[sbasis.edge_dofs[0]] = np.minimum(s_vertex[ea], s_vertex[eb])
    n_mid = len(solid.mid.points)
    tri = solid.mid.triangles
    top = vm_vertex[tri + solid.layers * n_mid].max(axis=1)
    bottom = vm_vertex[tri].max(axis=1)
    cells = sbasis.element_dofs.T.copy()
    timings["post"] = time.perf_counter() - t0
    info.update(
        {
            "element": "tetp2" if order == 2 else "tetp1",
            "intorder": intorder,
            "layers": solid.layers,
            "mesh_size_m": mesh_size,
            "constrained_dofs": int(fixed.size),
            "oblique_nodes": int(obl_nodes.size),
            "tied_nodes": int(tied.sum()),
            "tie_max_gap_m": float(tie_gap),
            "mid_surface_nodes": int(n_mid),
        }
    )
    log.info(
        "solid: max |u| %.4g m, max von Mises %.4g Pa, backward error %.2g",
        float(np.linalg.norm(u3, axis=1).max()), float(vm_el.max()), info["backward_error"],
    )
    return FemResult(
        model="solid-tetp2" if order == 2 else "solid-tetp1",
        points=nodes.points,
        cells={("tetra10" if order == 2 else "tetra"): cells},
        displacement=u3,
        reactions=reactions,
        applied=applied,
        von_mises_max=float(vm_el.max()) if n_el else 0.0,
        utilisation_max=float(util.max()) if n_el else 0.0,
        dofs=int(ndof),
        elements=int(n_el),
        point_data={"von_mises_pa": vm_points, "utilisation": vm_points / s_points},
        cell_data={
            "von_mises_pa": vm_centroid,
            "von_mises_max_pa": vm_el,
            "von_mises_top_pa": top[solid.tet_column],
            "von_mises_bottom_pa": bottom[solid.tet_column],
            "utilisation": util,
            "part": solid.tet_part,
            "kind": structure.kind[solid.tet_part],
            "part_kind": structure.kind[solid.tet_part],
            "thickness_m": structure.thickness[solid.tet_part],
            "layer": solid.tet_layer,
        },
        timings=timings,
        solver=info,
    )


def _top_panel_facets(mesh, solid: ThinSolidMesh, structure: Structure) -> np.ndarray:
    """Boundary facets on the top (+normal) face of panels."""
    bf = mesh.boundary_facets()
    top_level = solid.node_zeta[mesh.facets[:, bf]] > 0.5 - 1e-12
    on_top = top_level.all(axis=0)
    el = mesh.f2t[0, bf]
    panel = structure.kind[solid.tet_part[el]] == PART_PANEL
    return bf[on_top & panel]
