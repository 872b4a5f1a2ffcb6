"""Reactions per support: the supported nodes split into groups (one per foot), their resultants."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..errors import InputError
from .problem import Support

__all__ = ["SupportGroups", "support_distance", "support_groups", "group_reactions"]


@dataclass(frozen=True, eq=False)
class SupportGroups:
    """The supported nodes of a mesh, split into groups: one group per foot.

    A group is a set of nodes held by one :class:`Support` that are connected through element
    edges (the nodes along a supported line) or through edges of the structure's polygon mesh
    (e.g. the two corner vertices of one foot held as points). A node held by several supports
    belongs to the nearest, the first of them on a tie.

    Attributes
    ----------
    node_group : (P,) int
        Group of every node, -1 where no support holds it.
    support : (G,) int
        Index of the Support (in the list given) of every group.
    labels : tuple of str
        The Support's label of every group.
    centroids : (G, 3)
        Mean position of every group's nodes in m (the point moments are taken about).
    rotations_fixed : (G,) bool
        The group's support fixes at least one rotation (clamped): it carries a moment.
    """

    node_group: np.ndarray
    support: np.ndarray
    labels: tuple
    centroids: np.ndarray
    rotations_fixed: np.ndarray

    @property
    def n_groups(self) -> int:
        return int(len(self.support))

    def counts(self) -> np.ndarray:
        """(G,) nodes per group."""
        return np.bincount(self.node_group[self.node_group >= 0], minlength=self.n_groups)


def support_distance(points: np.ndarray, supports) -> np.ndarray:
    """(P,) distance in m from every point to the nearest supported point, line or plane."""
    points = np.asarray(points, dtype=float)
    d = np.full(len(points), np.inf)
    for s in supports:
        if len(s.points):
            from scipy.spatial import cKDTree

            d = np.minimum(d, cKDTree(s.points).query(points)[0])
        for a, b in s.segments:
            ab = b - a
            t = np.clip((points - a) @ ab / max(float(ab @ ab), 1e-300), 0.0, 1.0)
            d = np.minimum(d, np.linalg.norm(points - (a + t[:, None] * ab), axis=1))
        for axis, value in s.planes:
            d = np.minimum(d, np.abs(points[:, axis] - value))
    return d


def support_groups(points: np.ndarray, cells: dict, supports, *, mesh=None, held=None) -> SupportGroups:
    """Split the supported nodes into groups (feet).

    Parameters
    ----------
    points : (P, 3)
        Node coordinates of the analysed mesh in m.
    cells : dict
        meshio cell blocks of the analysed mesh ({'quad': (T, 4)}, {'tetra10': (T, 10)}, ...).
    supports : sequence of Support
    mesh : PolyMesh, optional
        The structure's polygon mesh: supported nodes at its vertices joined by one of its
        edges belong to one group (the corner vertices of a foot held as points).
    held : (P,) bool, optional
        The supported nodes (default: the nodes within 1e-6 of the structure's size of a
        support; a solid model holds whole through-thickness lines: pass the nodes that
        carry a reaction). Each belongs to its nearest support.

    Returns
    -------
    SupportGroups
        Groups ordered by support, then by centroid (x, then y, then z).
    """
    points = np.asarray(points, dtype=float)
    supports = [supports] if isinstance(supports, Support) else list(supports)
    if not supports:
        raise InputError("no supports given: there are no reactions to group")
    lo, hi = points.min(axis=0), points.max(axis=0)
    scale = float(np.max(hi - lo)) or 1.0
    tol = 1e-6 * scale
    P = len(points)
    D = np.stack([support_distance(points, [s]) for s in supports])
    held_mask = D.min(axis=0) <= tol if held is None else np.asarray(held, dtype=bool)
    owner = np.where(held_mask, np.argmin(D, axis=0), -1).astype(np.int64)
    if not np.any(owner >= 0):
        raise InputError("no node of the mesh is supported: there are no reactions to group")
    pairs = []
    for kind, conn in cells.items():
        conn = np.asarray(conn)
        k = {"quad": 4, "triangle": 3, "triangle6": 3, "tetra": 4, "tetra10": 4}.get(kind, conn.shape[1])
        corner = conn[:, :k]
        if kind.startswith("tetra"):
            pairs += [corner[:, [a, b]] for a in range(4) for b in range(a + 1, 4)]
            if conn.shape[1] == 10:  # mid-edge nodes join their corners
                mids = ((0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3))
                pairs += [conn[:, [4 + j, a]] for j, (a, _) in enumerate(mids)]
        else:
            pairs += [corner[:, [a, (a + 1) % k]] for a in range(k)]
            if kind == "triangle6":
                pairs += [conn[:, [3 + a, a]] for a in range(3)]
    if mesh is not None and mesh.n_edges:
        from scipy.spatial import cKDTree

        d, near = cKDTree(points).query(mesh.vertices)
        e = near[mesh.edges]
        ok = (d[mesh.edges[:, 0]] <= tol) & (d[mesh.edges[:, 1]] <= tol)
        pairs.append(e[ok])
    E = np.concatenate(pairs) if pairs else np.zeros((0, 2), dtype=np.int64)
    same = (owner[E[:, 0]] >= 0) & (owner[E[:, 0]] == owner[E[:, 1]])
    E = E[same]
    adj = sp.coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(P, P))
    _, comp = connected_components(adj, directed=False)
    held = np.flatnonzero(owner >= 0)
    keys = np.unique(comp[held])
    rows = []
    for c in keys:
        ids = held[comp[held] == c]
        cen = points[ids].mean(axis=0)
        rows.append((int(owner[ids[0]]), *np.round(cen / tol).astype(np.int64).tolist(), c, cen))
    rows.sort(key=lambda r: r[:4])
    node_group = np.full(P, -1, dtype=np.int64)
    for g, r in enumerate(rows):
        node_group[held[comp[held] == r[4]]] = g
    sup = np.array([r[0] for r in rows], dtype=np.int64)
    return SupportGroups(
        node_group=node_group,
        support=sup,
        labels=tuple(supports[i].label for i in sup),
        centroids=np.array([r[5] for r in rows]).reshape(-1, 3),
        rotations_fixed=np.array([any(supports[i].fixed[3:]) for i in sup], dtype=bool),
    )


def group_reactions(groups: SupportGroups, points: np.ndarray, forces: np.ndarray,
                    moments: np.ndarray | None = None) -> list:
    """Resultant force and moment of every support group.

    Parameters
    ----------
    groups : SupportGroups
    points : (P, 3)
    forces : (P, 3)
        Nodal reaction forces in N (what the supports exert on the structure; zero at free
        nodes), e.g. ``FemResult.reactions``.
    moments : (P, 3), optional
        Nodal reaction moments in N m (shells: ``point_data['reaction_moment']``).

    Returns
    -------
    list of dict
        One per group: 'group', 'support' (label), 'nodes', 'centroid_m', 'force_n' (on the
        structure), 'moment_nm' (about the centroid: the nodal forces' lever arms plus the
        nodal moments), 'vertical_n' (force z, positive up), 'horizontal_n' (|force x, y|:
        the horizontal thrust the anchorage resists), 'clamped' (the support fixes rotations).
    """
    points = np.asarray(points, dtype=float)
    forces = np.asarray(forces, dtype=float)
    g = groups.node_group
    G = groups.n_groups
    held = g >= 0
    F = np.zeros((G, 3))
    M = np.zeros((G, 3))
    np.add.at(F, g[held], forces[held])
    arm = points[held] - groups.centroids[g[held]]
    np.add.at(M, g[held], np.cross(arm, forces[held]))
    if moments is not None:
        np.add.at(M, g[held], np.asarray(moments, dtype=float)[held])
    counts = groups.counts()
    out = []
    for i in range(G):
        out.append({
            "group": i,
            "support": groups.labels[i],
            "nodes": int(counts[i]),
            "centroid_m": groups.centroids[i].tolist(),
            "force_n": F[i].tolist(),
            "moment_nm": M[i].tolist(),
            "vertical_n": float(F[i, 2]),
            "horizontal_n": float(np.hypot(F[i, 0], F[i, 1])),
            "clamped": bool(groups.rotations_fixed[i]),
        })
    return out
