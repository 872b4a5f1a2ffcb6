"""Singular points of the elastic solution: where they are and the discs excluded around them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ..problem import PART_PANEL, Loads, Structure, Support

__all__ = ["SingularSet", "singular_set", "wedge_exponent", "MILD"]

#: A singular point is mild when its exponent lambda (stress ~ r^(lambda - 1)) is at least
#: ``1 - MILD * tol``: the singular mode changes the stress by less than the tolerance between
#: r and 2 r ((1 - lambda) ln 2 < tol), so the rim of its disc needs no resolving of its own.
MILD = 1.0 / np.log(2.0)

#: Exponents of the kinds that are not wedges of one plate (see :func:`singular_set`).
_KIND_EXPONENT = {
    "point-support": 0.0,  # sigma ~ 1 / r (a point force in plane stress)
    "point-load": 0.0,
    "support-end": 0.5,  # an edge held up to a free edge: treated like a crack tip (strong)
    "wall-bottom": 0.5,  # free edges of three or more folded plates meeting: treated as strong
    "wall-end": 0.5,
}


def wedge_exponent(angle) -> np.ndarray:
    """Exponent lambda of the stress singularity sigma ~ r^(lambda - 1) at a free-free plate wedge.

    Williams (1952), "Stress singularities resulting from various boundary conditions in
    angular corners of plates in extension", J. Appl. Mech. 19: the smallest root in (0, 1) of
    sin(lambda alpha) + lambda sin(alpha) = 0 (the symmetric mode, always the smaller) for an
    opening alpha above pi; 1 (no singularity) for alpha <= pi. A 360-degree crack gives 0.5,
    a 270-degree corner 0.5445, a 240-degree notch 0.616, 200 degrees 0.819.

    The free-free wedge is used for every reflex corner, also where other parts join its
    edges along folds (they hold the edges: a held wedge has a larger lambda, so this is the
    conservative choice).
    """
    from scipy.optimize import brentq

    a = np.atleast_1d(np.asarray(angle, dtype=float))
    out = np.ones(len(a))
    for i, alpha in enumerate(a):
        if not alpha > np.pi * (1 + 1e-9):
            continue
        alpha = min(alpha, 2.0 * np.pi)
        f = lambda lam: np.sin(lam * alpha) + lam * np.sin(alpha)  # noqa: E731
        grid = np.linspace(1e-6, 1.0 - 1e-12, 65)
        val = f(grid)
        k = int(np.flatnonzero(np.sign(val[1:]) != np.sign(val[:-1]))[0])
        out[i] = brentq(f, grid[k], grid[k + 1], xtol=1e-14)
    return out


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
        walls along the boundary; or the top corner of a wall that stops short of its node
        axis, screwed joints, where its attachment to the panel ends) or 'point-load'.
    radius : float
        Radius in m of the disc excluded around every point from the stress quantity.
    exponents : (k,) float, optional
        Strength of every point: the exponent lambda of its stress field sigma ~ r^(lambda - 1)
        (0 at point forces, :func:`wedge_exponent` of the interior angle at corners, 1 where
        the stress stays bounded: a supported corner of at most 180 degrees). Default 0.5.
    """

    points: np.ndarray
    kinds: np.ndarray
    radius: float
    exponents: np.ndarray | None = None

    def __post_init__(self) -> None:
        lam = np.full(len(self.points), 0.5) if self.exponents is None else np.asarray(self.exponents, float)
        if lam.shape != (len(self.points),):
            raise InputError(f"SingularSet: {len(self.points)} points but {lam.size} exponents")
        object.__setattr__(self, "exponents", lam)

    def strong(self, tol: float) -> np.ndarray:
        """(k,) bool: points whose singular mode matters at the relative tolerance ``tol`` (see :data:`MILD`)."""
        return self.exponents < 1.0 - MILD * float(tol)

    def nearest(self, xyz) -> tuple[np.ndarray, np.ndarray]:
        """(n,) distance in m to the nearest singular point and its index (inf, -1 if none)."""
        xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
        if not len(self.points):
            return np.full(len(xyz), np.inf), np.full(len(xyz), -1)
        from scipy.spatial import cKDTree

        d, i = cKDTree(self.points).query(xyz)
        return d, i

    def distance(self, xyz) -> np.ndarray:
        """(n,) distance in m from every point to the nearest singular point (inf if none)."""
        return self.nearest(xyz)[0]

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
            "exponents": np.asarray(self.exponents).round(4).tolist(),
        }


def _boundary_angles(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Boundary vertices and the sum of the corner angles of the faces at each."""
    ang = _corner_angles(mesh)
    total = np.bincount(mesh.face_indices, weights=ang, minlength=mesh.n_vertices)
    bv = np.asarray(mesh.boundary_vertices)
    return bv, total[bv]


def _corner_angles(mesh) -> np.ndarray:
    """(corners,) unsigned angle in [0, pi] between the two edges of every face corner."""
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
    return np.arccos(np.clip(cos, -1.0, 1.0))


def _reflex_corners(mesh, *, angle: float = 1e-3, fold: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Vertices where a face has a reflex corner (interior angle above pi (1 + ``angle``)), and that angle.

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
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    corner_f = np.repeat(np.arange(mesh.n_faces), mesh.face_sizes)
    n = mesh.face_normals[corner_f]
    nv = mesh.n_vertices
    mean = np.stack([np.bincount(corner_v, weights=n[:, c], minlength=nv) for c in range(3)], axis=1)
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-300)
    dmin = np.full(nv, np.inf)
    np.minimum.at(dmin, corner_v, np.einsum("ij,ij->i", n, mean[corner_v]))
    flat = dmin > np.cos(fold)
    flat[np.asarray(mesh.boundary_vertices, dtype=np.int64)] = False
    interior = np.zeros(nv)
    np.maximum.at(interior, corner_v[conv.reflex], 2.0 * np.pi - _corner_angles(mesh)[conv.reflex])
    v = np.unique(corner_v[conv.reflex])
    v = v[~flat[v]]
    return v, interior[v]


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


def _free_wall_tops(mesh, wall: np.ndarray) -> np.ndarray:
    """Vertices where a wall's top edge, shared with a panel, ends at a free end edge of the wall
    (the walls of screwed panel boxes stop short of the node axes: the end of a line attachment)."""
    on_panel = np.zeros(mesh.n_vertices, dtype=bool)
    on_panel[np.concatenate([mesh.faces[f] for f in np.flatnonzero(~wall)])] = True
    free = mesh.boundary_edge_mask & (np.bincount(mesh.halfedge_edge, weights=wall[mesh.halfedge_face],
                                                  minlength=mesh.n_edges) > 0)
    ends = np.unique(mesh.edges[free].ravel())
    return ends[on_panel[ends]]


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
    pts, kinds, lams = [], [], []

    def add(points, kind, lam=None):
        points = np.asarray(points, float).reshape(-1, 3)
        pts.append(points)
        kinds.extend([kind] * len(points))
        lams.append(np.full(len(points), _KIND_EXPONENT[kind]) if lam is None else np.asarray(lam, float))

    seg_ends = []
    for s in supports:
        if len(s.points):
            add(s.points, "point-support")
        if len(s.segments):
            seg_ends.append(np.asarray(s.segments, float).reshape(-1, 3))
    # boundary edges held by a support (both ends and the middle held)
    e = mesh.edges[mesh.boundary_edge_mask]
    a, b = mesh.vertices[e[:, 0]], mesh.vertices[e[:, 1]]
    held = np.zeros(len(e), dtype=bool)
    pinned = np.zeros(len(e), dtype=bool)  # held by a support that leaves the rotations free
    for s in supports:
        if not any(s.fixed[:3]):
            continue
        on = s.node_mask(a, tol=tol) & s.node_mask(b, tol=tol) & s.node_mask(0.5 * (a + b), tol=tol)
        held |= on
        if not all(s.fixed[3:]):
            pinned |= on
    bv, angle = _boundary_angles(mesh)
    boundary_angle = np.zeros(mesh.n_vertices)
    boundary_angle[bv] = angle
    if len(e):
        nv = mesh.n_vertices
        n_held = np.bincount(e[held].ravel(), minlength=nv)
        n_free = np.bincount(e[~held].ravel(), minlength=nv)
        n_pinned = np.bincount(e[pinned].ravel(), minlength=nv)
        ends = np.flatnonzero((n_held > 0) & (n_free > 0))
        if ends.size:
            add(mesh.vertices[ends], "support-end")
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
                    # simply supported wedge of opening alpha (Kirchhoff, Williams 1952): below
                    # 180 degrees the harmonic mode w ~ r^(pi/alpha) sin(pi theta/alpha) leads,
                    # moments ~ r^(pi/alpha - 2), lambda = pi/alpha - 1 (bounded at 90 degrees,
                    # singular at obtuse corners, as in skew plates); above 180 degrees it has
                    # infinite energy and w ~ r^(1 + pi/alpha) leads, moments ~ r^(pi/alpha - 1),
                    # lambda = pi/alpha (270 degrees: r^(-1/3)). A clamped wedge of at most 180
                    # degrees is not singular; above, it is taken as strong (0.5)
                    alpha = np.maximum(boundary_angle[bent], 1e-12)
                    lam_ss = np.where(alpha <= np.pi, np.clip(np.pi / alpha - 1.0, 0.0, 1.0), np.pi / alpha)
                    lam_cl = np.where(alpha <= np.pi * (1 + 1e-9), 1.0, 0.5)
                    add(mesh.vertices[bent], "support-corner", np.where(n_pinned[bent] > 0, lam_ss, lam_cl))
    if seg_ends:
        # segment ends met by one segment only (lines across a part or along its edge)
        ends = np.concatenate(seg_ends)
        key = np.round(ends / tol).astype(np.int64)
        _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        lone = ends[cnt[inv.ravel()] == 1]
        if len(lone):
            add(lone, "support-end")
    sel = angle > np.pi * (1 + 1e-3)
    if np.any(sel):
        add(mesh.vertices[bv[sel]], "re-entrant-corner", wedge_exponent(angle[sel]))
    rc, interior = _reflex_corners(mesh)
    if rc.size:
        add(mesh.vertices[rc], "reflex-corner", wedge_exponent(interior))
    if walls.any():
        bottom, n_walls = _axis_bottoms(full, walls)
        for kind, sel in (("wall-bottom", n_walls >= 3), ("wall-end", n_walls == 2)):
            if np.any(sel):
                add(full.vertices[bottom[sel]], kind)
        free_tops = _free_wall_tops(full, walls)
        if free_tops.size:  # walls stopping short of the axes (screwed joints): their line attachment ends there
            add(full.vertices[free_tops], "wall-end")
    if len(loads.point_loads):
        add(np.asarray(loads.point_loads, float)[:, :3], "point-load")
    if pts:
        P = np.concatenate(pts)
        K = np.array(kinds)
        L = np.concatenate(lams)
        key = np.round(P / tol).astype(np.int64)
        _, inv = np.unique(key, axis=0, return_inverse=True)
        inv = inv.ravel()
        # one point per location, with the strongest of the reasons found there
        strongest = np.full(inv.max() + 1, np.inf)
        np.minimum.at(strongest, inv, L)
        _, first = np.unique(key, axis=0, return_index=True)
        first = np.sort(first)
        P, K, L = P[first], K[first], strongest[inv[first]]
    else:
        P, K, L = np.zeros((0, 3)), np.zeros(0, dtype="<U17"), np.zeros(0)
    return SingularSet(P, K, r, L)
