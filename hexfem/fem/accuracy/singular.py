"""Singular points of the elastic solution: where they are and the discs excluded around them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ..problem import PART_PANEL, Loads, Structure, Support

__all__ = ["SingularSet", "singular_set"]


@dataclass(frozen=True, eq=False)
class SingularSet:
    """Points where the elastic solution is singular, with what makes them so.

    Attributes
    ----------
    points : (k, 3)
    kinds : (k,) str
        'point-support', 'support-end' (a supported line meets a free edge), 'support-corner'
        (two supported edges meet at an angle), 're-entrant-corner' (of the panels' boundary),
        'reflex-corner' (a part's interior angle above 180 degrees, on the boundary or where
        folded parts join), 'wall-bottom' (the free bottom edges of three or more walls meet
        at a node axis), 'wall-end' (the bottoms of two walls meet at an axis: the ends of the
        walls along the boundary) or 'point-load'.
    radius : float
        Radius in m of the disc excluded around every point from the stress quantity.
    """

    points: np.ndarray
    kinds: np.ndarray
    radius: float

    def distance(self, xyz) -> np.ndarray:
        """(n,) distance in m from every point to the nearest singular point (inf if none)."""
        xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
        if not len(self.points):
            return np.full(len(xyz), np.inf)
        from scipy.spatial import cKDTree

        return cKDTree(self.points).query(xyz)[0]

    def summary(self) -> dict:
        kinds, counts = np.unique(self.kinds, return_counts=True) if len(self.kinds) else ([], [])
        return {
            "rule": "largest von Mises stress taken outside discs of radius_m around point "
                    "supports, ends of supported lines meeting a free edge, corners of "
                    "supported edges, re-entrant corners of the panels' boundary, reflex corners "
                    "of parts (interior angle above 180 degrees), the bottoms of the node axes "
                    "where walls' free edges meet, and point loads (the "
                    "stress is singular or concentrated there); sampled at the nodes outside "
                    "and where element edges cross the rims, which the graded mesh resolves "
                    "(rim_h_m of each mesh: elements crossing the rims)",
            "radius_m": float(self.radius),
            "count": int(len(self.points)),
            "kinds": {str(k): int(c) for k, c in zip(kinds, counts)},
            "points_m": np.asarray(self.points).round(6).tolist(),
        }


def _boundary_angles(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Boundary vertices and the sum of the corner angles of the faces at each."""
    idx = mesh.face_indices
    off = mesh.face_offsets
    sizes = np.diff(off)
    pos = np.arange(len(idx)) - np.repeat(off[:-1], sizes)
    start = np.repeat(off[:-1], sizes)
    nxt = idx[start + (pos + 1) % np.repeat(sizes, sizes)]
    prv = idx[start + (pos - 1) % np.repeat(sizes, sizes)]
    v = mesh.vertices
    a = v[nxt] - v[idx]
    b = v[prv] - v[idx]
    cos = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
    ang = np.arccos(np.clip(cos, -1.0, 1.0))
    total = np.bincount(idx, weights=ang, minlength=mesh.n_vertices)
    bv = np.asarray(mesh.boundary_vertices)
    return bv, total[bv]


def _reflex_corners(mesh, *, angle: float = 1e-3, fold: float = 1e-3) -> np.ndarray:
    """Vertices where a face has a reflex corner (interior angle above pi (1 + ``angle``)).

    The angle is measured in the face's own plane (:func:`hexfem.planarization.face_convexity`).
    A re-entrant corner of a plate is singular (Williams 1952: the stress grows like
    r^(lambda - 1), lambda < 1, at wedges of opening above pi), also where other plates join
    its edges along folds, which support those edges like a line support. Interior vertices
    whose faces all lie in one plane (fold angles below ``fold`` rad) are left out: there the
    material is continuous and the corner of a part's outline is not a corner of the plate.
    """
    from ...planarization.stage import face_convexity

    conv = face_convexity(mesh, angle_tol=float(np.sin(np.pi * angle)))
    corner_v = mesh.face_indices
    if not np.any(conv.reflex):
        return np.zeros(0, dtype=np.int64)
    corner_f = np.repeat(np.arange(mesh.n_faces), mesh.face_sizes)
    n = mesh.face_normals[corner_f]
    nv = mesh.n_vertices
    mean = np.stack([np.bincount(corner_v, weights=n[:, c], minlength=nv) for c in range(3)], axis=1)
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-300)
    dmin = np.full(nv, np.inf)
    np.minimum.at(dmin, corner_v, np.einsum("ij,ij->i", n, mean[corner_v]))
    flat = dmin > np.cos(fold)
    flat[np.asarray(mesh.boundary_vertices, dtype=np.int64)] = False
    v = np.unique(corner_v[conv.reflex])
    return v[~flat[v]]


def _panel_mesh(mesh, panel: np.ndarray):
    """The panels of a structure as a PolyMesh on the same vertices."""
    from ...net.polymesh import PolyMesh

    return PolyMesh.from_faces(mesh.vertices, [mesh.faces[f] for f in np.flatnonzero(panel)])


def _axis_bottoms(mesh, wall: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boundary vertices where walls' bottoms meet at an axis, and how many walls meet there.

    An axis is an interior edge of the structure held by walls only; its end on the boundary
    (the walls' free bottom edges) is the point. The walls meeting there are counted by the
    boundary edges at the point (each wall's bottom edge ends there): two on the boundary,
    three or more inside.
    """
    panel_sides = np.bincount(mesh.halfedge_edge, weights=~wall[mesh.halfedge_face], minlength=mesh.n_edges)
    only_walls = (panel_sides == 0) & (mesh.edge_face_count >= 2)
    boundary = mesh.boundary_edge_mask
    on_boundary = np.zeros(mesh.n_vertices, dtype=bool)
    on_boundary[mesh.edges[boundary].ravel()] = True
    axis = only_walls & ~boundary
    ends = mesh.edges[axis]
    bottom = np.unique(ends[on_boundary[ends]])
    n_walls = np.bincount(mesh.edges[boundary].ravel(), minlength=mesh.n_vertices)[bottom]
    return bottom, n_walls


def singular_set(structure: Structure, supports, loads: Loads, *, radius: float | None = None) -> SingularSet:
    """The points of ``structure`` where stresses are singular (see :mod:`hexfem.fem.accuracy`).

    Parameters
    ----------
    radius : float, optional
        Excluded radius in m (default three times the largest thickness).
    """
    supports = [supports] if isinstance(supports, Support) else list(supports)
    full = structure.mesh
    walls = np.asarray(structure.kind) != PART_PANEL
    # the boundary rules are the panels' (with walls the boxes' free edges are the walls'
    # bottoms: their corners are the axis bottoms below); the walls add their own points
    mesh = _panel_mesh(full, ~walls) if walls.any() else full
    lo, hi = full.bounding_box
    size = float(np.max(hi - lo)) or 1.0
    tol = 1e-6 * size
    r = 3.0 * float(np.max(structure.thickness)) if radius is None else float(radius)
    if not (np.isfinite(r) and r >= 0):
        raise InputError(f"singular_radius={radius!r} must be a non-negative length in m")
    pts, kinds = [], []
    seg_ends = []
    for s in supports:
        if len(s.points):
            pts.append(np.asarray(s.points, float))
            kinds += ["point-support"] * len(s.points)
        if len(s.segments):
            seg_ends.append(np.asarray(s.segments, float).reshape(-1, 3))
    # boundary edges held by a support (both ends and the middle held)
    e = mesh.edges[mesh.boundary_edge_mask]
    a, b = mesh.vertices[e[:, 0]], mesh.vertices[e[:, 1]]
    held = np.zeros(len(e), dtype=bool)
    for s in supports:
        if not any(s.fixed[:3]):
            continue
        held |= s.node_mask(a, tol=tol) & s.node_mask(b, tol=tol) & s.node_mask(0.5 * (a + b), tol=tol)
    if len(e):
        nv = mesh.n_vertices
        n_held = np.bincount(e[held].ravel(), minlength=nv)
        n_free = np.bincount(e[~held].ravel(), minlength=nv)
        ends = np.flatnonzero((n_held > 0) & (n_free > 0))
        if ends.size:
            pts.append(mesh.vertices[ends])
            kinds += ["support-end"] * len(ends)
        # corners of a supported boundary (two held edges meeting at an angle): a simply
        # supported plate's corner carries a concentrated reaction (Kirchhoff's 2 M_xy),
        # spread by shear deformation over a few thicknesses
        he = e[held]
        if len(he):
            d = mesh.vertices[he[:, 1]] - mesh.vertices[he[:, 0]]
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            corner = np.flatnonzero(n_held == 2)
            if corner.size:
                # the two held edges of each such vertex: directions pointing away from it
                rows = np.concatenate([he[:, 0], he[:, 1]])
                dirs = np.concatenate([d, -d])
                order = np.argsort(rows, kind="stable")
                rows, dirs = rows[order], dirs[order]
                start = np.searchsorted(rows, corner)
                cos = np.einsum("ij,ij->i", dirs[start], dirs[start + 1])
                bent = corner[cos > -1.0 + 1e-6]
                if bent.size:
                    pts.append(mesh.vertices[bent])
                    kinds += ["support-corner"] * len(bent)
    if seg_ends:
        # segment ends met by one segment only (lines across a part or along its edge)
        ends = np.concatenate(seg_ends)
        key = np.round(ends / tol).astype(np.int64)
        _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        lone = ends[cnt[inv.ravel()] == 1]
        if len(lone):
            pts.append(lone)
            kinds += ["support-end"] * len(lone)
    bv, angle = _boundary_angles(mesh)
    re = bv[angle > np.pi * (1 + 1e-3)]
    if re.size:
        pts.append(mesh.vertices[re])
        kinds += ["re-entrant-corner"] * len(re)
    rc = _reflex_corners(mesh)
    if rc.size:
        pts.append(mesh.vertices[rc])
        kinds += ["reflex-corner"] * len(rc)
    if walls.any():
        bottom, n_walls = _axis_bottoms(full, walls)
        for kind, sel in (("wall-bottom", n_walls >= 3), ("wall-end", n_walls == 2)):
            if np.any(sel):
                pts.append(full.vertices[bottom[sel]])
                kinds += [kind] * int(sel.sum())
    if len(loads.point_loads):
        pts.append(np.asarray(loads.point_loads, float)[:, :3])
        kinds += ["point-load"] * len(loads.point_loads)
    if pts:
        P = np.concatenate(pts)
        K = np.array(kinds)
        key = np.round(P / tol).astype(np.int64)
        _, first = np.unique(key, axis=0, return_index=True)
        first = np.sort(first)
        P, K = P[first], K[first]
    else:
        P, K = np.zeros((0, 3)), np.zeros(0, dtype="<U17")
    return SingularSet(P, K, r)
