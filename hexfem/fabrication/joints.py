"""Pyramid joints: hollow printed cups at the net's vertices, with their screw apertures.

Joint at v_i: a hollow pyramid ("cup") with apex v_i and base corners
``p_k = v_i + lambda v^k_ij - d a_i`` for the edges v^k_ij leaving v_i, with a_i the node axis
(:mod:`hexfem.fabrication.axes`; ordered around the axis; a vertex with two edges gets a
third, virtual direction opposite their bisector). The lateral edge v_i -> p_k lies in the
plane of the edge and the axis, which holds the wall of that edge when the wall is built on
the axes and is planar. The lateral faces (v_i, p_k, p_k+1) are offset inwards by the shell
thickness; the base stays open. Each lateral face carries one screw aperture next to each real wall it
meets, and that wall carries the matching pilot hole where the screw axis meets it
(:func:`hexfem.fabrication.holes.pilot_holes`).
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import GeometryWarning, InputError
from ..validation import caller_stacklevel
from ..net.geometry import plane_fit, triangle_margin, unit
from .holes import Holes, pilot_holes
from ..net.polymesh import PolyMesh

__all__ = ["Joints", "build_joints", "joint_clashes", "ply_of_screws", "screw_positions", "sharpest_corner_deg",
           "thickest_shell", "vertex_edges", "MAX_SCREWS_PER_WALL"]

#: Joint apertures sit at these fractions of the lateral edge from the apex, inset
#: ``screw_edge_distance`` into the face: the aperture next to the face's first lateral edge
#: at 0.5, the one next to its second at 0.7, so that the two screws that reach a wall from
#: the faces on either side of it land at different heights.
SCREW_POSITION = (0.5, 0.7)
#: Largest number of screws from one lateral face into each wall it meets.
MAX_SCREWS_PER_WALL = 3
#: Material kept between a screw's bore and the folds of its face (the outer and inner lateral
#: edges, where the face turns into its neighbours), in screw diameters. A bore tangent to a
#: fold leaves a knife edge of nothing: not printable, and its STL not closed.
FOLD_MATERIAL = 0.5
#: Largest angle [deg] between a screw set square to its wall and its face's normal (at 45 deg
#: its bore runs 1.4 t through the printed plate): beyond it the screw would run along the plate
#: (a slot, not a bore: at 87 deg a 5 mm shell would need a 100 mm long hole) and the aperture is
#: dropped instead.
MAX_SCREW_INCLINATION_DEG = 45.0


def screw_positions(screws_per_wall: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Fractions of the lateral edge (from the apex) of the apertures next to a face's first and
    second lateral edge: ``SCREW_POSITION`` for one screw per wall; for m screws, 2 m fractions
    evenly spaced from 0.5 - 0.2 (m - 1) to 0.7 + 0.05 (m - 1), taken alternately by the two
    sides (the screws reaching a wall from its two sides never land at the same height)."""
    if isinstance(screws_per_wall, bool) or not isinstance(screws_per_wall, (int, np.integer)) \
            or not 1 <= screws_per_wall <= MAX_SCREWS_PER_WALL:
        raise InputError(f"screws_per_wall={screws_per_wall!r} is not allowed; give an integer from 1 to "
                         f"{MAX_SCREWS_PER_WALL}")
    m = int(screws_per_wall)
    f = np.linspace(0.5 - 0.2 * (m - 1), 0.7 + 0.05 * (m - 1), 2 * m)
    return tuple(float(x) for x in f[0::2]), tuple(float(x) for x in f[1::2])


@dataclass(frozen=True, eq=False)
class Joints:
    """Pyramid joints as closed triangle meshes, one per vertex with two or more edges.

    Attributes
    ----------
    vertex : (J,) int
        The net vertex of each joint.
    sides : (J,) int
        Number of lateral faces k (valence, or 3 for a valence-2 vertex).
    points : (P, 3)
        Joint j uses ``points[point_offsets[j]:point_offsets[j+1]]`` = apex v_i, outer base
        p_0..p_k-1, inner apex, inner base q_0..q_k-1.
    point_offsets : (J + 1,)
    triangles : (T, 3)
        Global indices into ``points``, outward oriented; joint j owns
        ``triangles[tri_offsets[j]:tri_offsets[j+1]]``.
    tri_offsets : (J + 1,)
    edge_of_side : (J, kmax) int
        Net edge id along lateral edge v_i -> p_s (-1: virtual, or padding beyond k).
    thickness, proportion, depth : float
    volume : (J,)
        Volume net of the screw apertures [m³].
    solid_volume : (J,)
        Volume of the closed mesh (no apertures) [m³].
    holes : Holes
        The screw apertures placed (``kind="screw"``).
    fitted : (S,) bool, optional
        Per aperture of ``holes``: its screw is fitted, i.e. it reaches a pilot hole in its wall
        ply (set by :func:`hexfem.fabrication.fabricate` from the pilots it keeps: a pilot left
        out because it clashes with another hole of its ply, or does not fit the ply, leaves its
        aperture unfitted). None: all fitted. Only fitted apertures are printed (:attr:`bores`),
        billed and checked; ``volume`` is net of the bores.
    clashes : (C, 4)
        The pairs of joints at the two ends of an edge whose cups overlap: edge, the two
        vertices, the radius of the largest ball inside both outer pyramids [m]
        (:func:`joint_clashes`).
    """

    vertex: np.ndarray
    sides: np.ndarray
    points: np.ndarray
    point_offsets: np.ndarray
    triangles: np.ndarray
    tri_offsets: np.ndarray
    edge_of_side: np.ndarray
    thickness: float
    proportion: float
    depth: float
    volume: np.ndarray
    solid_volume: np.ndarray
    holes: Holes
    clashes: np.ndarray = None  # (C, 4): edge, vertex, vertex, penetration [m] (:func:`joint_clashes`)
    fitted: np.ndarray = None  # (S,) bool per aperture: its screw reaches a pilot hole (None: all)

    @property
    def fitted_mask(self) -> np.ndarray:
        """(S,) bool: ``fitted``, all True when it is not set."""
        return np.ones(self.holes.count, bool) if self.fitted is None else np.asarray(self.fitted, bool)

    @property
    def bores(self) -> Holes:
        """The apertures printed: those whose screw is fitted (``fitted``)."""
        return self.holes if self.fitted is None else self.holes.subset(self.fitted_mask)

    def unfitted(self) -> list[dict]:
        """Where the apertures that reach no pilot hole are: joint, its vertex, the lateral face
        (0-based, face s spans the joint's lateral edges s and s+1) and the centre [m]."""
        out = []
        h = self.holes
        for i in np.flatnonzero(~self.fitted_mask):
            j = int(h.part[i])
            _, face = self.lateral_faces(j, h.center[i : i + 1])
            out.append({"joint": j, "vertex": int(self.vertex[j]), "face": int(face[0]),
                        "center_m": h.center[i].tolist()})
        return out

    @property
    def count(self) -> int:
        """Number of joints."""
        return int(self.vertex.size)

    def lateral_faces(self, j: int, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Outward unit normals (k, 3) of joint ``j``'s lateral faces, and for each of the
        (S, 3) ``points`` the lateral face whose plane is nearest (the one that holds it)."""
        pts = self.points[self.point_offsets[j] : self.point_offsets[j + 1]]
        k = int(self.sides[j])
        apex, base = pts[0], pts[1 : k + 1]
        nl = np.cross(base - apex, np.roll(base, -1, axis=0) - apex)
        nl /= np.linalg.norm(nl, axis=1, keepdims=True)
        face_of = np.argmin(np.abs((points - apex) @ nl.T), axis=1) if len(points) else np.zeros(0, np.intp)
        return nl, face_of

    def mesh(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """(points (p, 3), triangles (t, 3) with local ids) of joint ``j``."""
        p0, p1 = self.point_offsets[j], self.point_offsets[j + 1]
        t = self.triangles[self.tri_offsets[j] : self.tri_offsets[j + 1]] - p0
        return self.points[p0:p1], t


def _pyramid_planes(joints: "Joints", j: int) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals (k + 1, 3) and offsets of the planes bounding joint j's outer pyramid
    (its lateral faces, then its base): the pyramid is {x : n . x <= b}."""
    pts = joints.points[joints.point_offsets[j]: joints.point_offsets[j + 1]]
    k = int(joints.sides[j])
    apex, base = pts[0], pts[1: k + 1]
    nl, _ = joints.lateral_faces(j, np.zeros((0, 3)))
    nb = np.cross(base[1] - base[0], base[2] - base[0])
    nb /= np.linalg.norm(nb)
    nb *= np.sign(nb @ (base[0] - apex))
    normals = np.vstack([nl, nb])
    return normals, np.concatenate([nl @ apex, [nb @ base[0]]])


def joint_clashes(joints: "Joints", mesh: PolyMesh, *, tol: float = 1e-9) -> np.ndarray:
    """The joints at the two ends of an edge whose cups overlap (C, 4): edge, vertex, vertex, and
    the radius of the largest ball inside both outer pyramids [m] (a linear programme: max r with
    n . x + r <= b for every bounding plane of both), for the pairs where it exceeds ``tol``. At a
    steeply leaning node axis the cup's base corner moves d (a . u) along its edge, so cups can
    meet even below joint_proportion 0.5."""
    from scipy.optimize import linprog

    row = -np.ones(mesh.n_vertices, np.int64)
    row[joints.vertex] = np.arange(joints.count)
    planes = {}
    out = []
    for e, (a, b) in enumerate(np.asarray(mesh.edges)):
        ja, jb = row[a], row[b]
        if ja < 0 or jb < 0:
            continue
        for j in (ja, jb):
            if j not in planes:
                planes[j] = _pyramid_planes(joints, int(j))
        n = np.vstack([planes[ja][0], planes[jb][0]])
        rhs = np.concatenate([planes[ja][1], planes[jb][1]])
        res = linprog([0, 0, 0, -1], A_ub=np.column_stack([n, np.ones(len(n))]), b_ub=rhs,
                      bounds=[(None, None)] * 3 + [(0, None)], method="highs")
        if res.status == 0 and -res.fun > tol:
            out.append((e, a, b, -res.fun))
    return np.array(out, float).reshape(-1, 4)


def vertex_edges(mesh: PolyMesh):
    """Per vertex: the edges leaving it, as a CSR structure (offsets, edge ids, other ends)."""
    e = mesh.edges
    ends = np.concatenate([e[:, 0], e[:, 1]])
    other = np.concatenate([e[:, 1], e[:, 0]])
    eid = np.concatenate([np.arange(len(e)), np.arange(len(e))])
    order = np.argsort(ends, kind="stable")
    counts = np.bincount(ends, minlength=mesh.n_vertices)
    offs = np.concatenate([[0], np.cumsum(counts)])
    return offs, eid[order], other[order], counts


def _pyramids(mesh: PolyMesh, n_vertex, g, k: int, real: int, offs, eids, others, *,
              proportion, depth, thickness):
    """Outer and inner shells of the joints at the vertices ``g`` (``real`` edges, ``k`` sides).

    Returns
    -------
    eg : (G, k) int
        Net edge along each lateral edge (-1: virtual).
    nl : (G, k, 3)
        Outward normals of the lateral faces.
    apex, p, q_apex, q : (G, 3), (G, k, 3), (G, 3), (G, k, 3)
        Outer apex and base corners, inner apex and base corners.
    """
    v = mesh.vertices
    n = n_vertex[g]
    idx = offs[g][:, None] + np.arange(real)
    eg = eids[idx]
    vec = v[others[idx]] - v[g][:, None, :]
    if real == 2:
        u = unit(vec)
        b = -(u[:, 0] + u[:, 1])
        b -= np.einsum("ij,ij->i", b, n)[:, None] * n
        tiny = np.linalg.norm(b, axis=1) < 1e-6
        if np.any(tiny):
            alt = np.cross(n[tiny], u[tiny, 0])
            fc = mesh.face_centroids[np.asarray(mesh.vertex_face[g[tiny]].argmax(axis=1)).ravel()]
            s = np.sign(np.einsum("ij,ij->i", alt, fc - v[g[tiny]]))
            b[tiny] = -np.where(s == 0, 1, s)[:, None] * alt
        length = np.linalg.norm(vec, axis=2).mean(axis=1)
        vec = np.concatenate([vec, (unit(b) * length[:, None])[:, None, :]], axis=1)
        eg = np.concatenate([eg, -np.ones((len(g), 1), np.int64)], axis=1)
    # order around n (counter-clockwise seen from +n)
    ref = unit(vec[:, 0] - np.einsum("ij,ij->i", vec[:, 0], n)[:, None] * n)
    ref2 = np.cross(n, ref)
    ang = np.arctan2(np.einsum("gkj,gj->gk", vec, ref2), np.einsum("gkj,gj->gk", vec, ref))
    order = np.argsort(ang, axis=1)
    vec = np.take_along_axis(vec, order[..., None], axis=1)
    eg = np.take_along_axis(eg, order, axis=1)
    apex = v[g]
    p = apex[:, None, :] + proportion * vec - depth * n[:, None, :]
    if k > 3:  # project onto the least-squares base plane
        nb, dist = plane_fit(p)
        p = p - dist[..., None] * nb[:, None, :]
    # lateral faces (apex, p_s, p_s+1); CCW order seen from +n with apex above gives outward normals
    cen = (apex + p.mean(axis=1)) / 2.0
    for attempt in (0, 1):
        ps, ps1 = p, np.roll(p, -1, axis=1)
        nl = unit(np.cross(ps - apex[:, None], ps1 - apex[:, None]))
        facec = (apex[:, None] + ps + ps1) / 3.0
        wrong = np.einsum("gkj,gkj->gk", nl, facec - cen[:, None]) < 0
        rev = wrong.all(axis=1)
        if attempt or not np.any(rev):
            break
        p[rev] = p[rev][:, ::-1]
        eg[rev] = eg[rev][:, ::-1]
    if np.any(wrong.any(axis=1) & ~wrong.all(axis=1)):
        j = int(g[np.flatnonzero(wrong.any(axis=1) & ~wrong.all(axis=1))[0]])
        raise InputError(f"the joint pyramid at vertex {j} is not convex (edges fold over); check the net")
    nbase = unit(np.cross(p[:, 2] - p[:, 0], p[:, 1] - p[:, 0]))
    nbase *= np.sign(np.einsum("ij,ij->i", nbase, p[:, 0] - apex))[:, None]
    # inner apex: offset lateral planes  nl . x = nl . apex - t
    rhs = np.einsum("gkj,gj->gk", nl, apex) - thickness
    if k == 3:
        q_apex = np.linalg.solve(nl, rhs[..., None])[..., 0]
    else:
        q_apex = np.linalg.lstsq(nl[0], rhs[0], rcond=None)[0][None] if len(g) == 1 else np.stack(
            [np.linalg.lstsq(nl[i], rhs[i], rcond=None)[0] for i in range(len(g))]
        )
    # inner base corner s: planes of faces s-1 and s (offset) and the base plane
    nprev = np.roll(nl, 1, axis=1)
    rprev = np.roll(rhs, 1, axis=1)
    A = np.stack([nprev, nl, np.broadcast_to(nbase[:, None, :], nl.shape)], axis=2)  # (G,k,3,3)
    bvec = np.stack([rprev, rhs, np.broadcast_to(np.einsum("ij,ij->i", nbase, p[:, 0])[:, None], rhs.shape)], axis=2)
    q = np.linalg.solve(A, bvec[..., None])[..., 0]
    # validity: inner apex strictly inside the outer pyramid, above the base plane
    height_inner = np.einsum("ij,ij->i", nbase, p[:, 0] - q_apex)
    inner_lat = unit(np.cross(q - q_apex[:, None], np.roll(q, -1, axis=1) - q_apex[:, None]))
    bad = (height_inner <= 0) | (np.einsum("gkj,gkj->gk", inner_lat, nl) <= 0.5).any(axis=1)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        j = int(g[i])
        fits = f"at most {thickest_shell(apex[i:i + 1], p[i:i + 1])[0] * 1e3:.3g} mm fits there, " if k == 3 else ""
        raise InputError(
            f"joint_thickness={thickness!r} m is too large for the joint at vertex {j} (and {int(bad.sum()) - 1} "
            f"more joints with {real} edges): the inward offset of its cup's faces leaves no room inside ({fits}its "
            f"sharpest panel corner is {sharpest_corner_deg(vec[i:i + 1, eg[i] >= 0], n[i:i + 1])[0]:.3g} deg); "
            "use a thinner shell, a larger joint proportion/depth, or a form without such sharp corners"
        )
    return eg, nl, apex, p, q_apex, q


def thickest_shell(apex: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(G,) the thickest shell [m] a three-sided cup (apex (G, 3), base corners (G, 3, 3)) can
    take with room left inside: 3 V / (A_1 + A_2 + A_3), V the tetrahedron's volume and A_s its
    lateral faces' areas.

    The cavity's faces are parallel to the cup's, so it is the cup scaled about the point O of
    the base plane equidistant (delta) from the three lateral planes, by 1 - t / delta; the three
    pyramids from O over the lateral faces fill the cup, V = delta (A_1 + A_2 + A_3) / 3. The
    cavity is empty at t >= delta."""
    a = p - apex[:, None, :]
    vol = np.abs(np.einsum("gj,gj->g", a[:, 0], np.cross(a[:, 1], a[:, 2]))) / 6.0
    area = 0.5 * np.linalg.norm(np.cross(a, np.roll(a, -1, axis=1)), axis=-1).sum(axis=1)
    return 3.0 * vol / area


def sharpest_corner_deg(vec: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(G,) the smallest angle [deg] between two of the edges (G, m, 3) leaving a vertex, seen
    along its node axis (G, 3): the sharpest panel corner at it (m >= 2)."""
    flat = vec - np.einsum("gkj,gj->gk", vec, axis)[..., None] * axis[:, None, :]
    u = unit(flat)
    cos = np.einsum("gaj,gbj->gab", u, u)
    m = vec.shape[1]
    cos[:, np.arange(m), np.arange(m)] = -1.0
    return np.degrees(np.arccos(np.clip(cos.max(axis=(1, 2)), -1.0, 1.0)))


def _shells(mesh: PolyMesh, n_vertex, *, proportion, depth, thickness):
    """The joints' shells at every vertex with two or more edges.

    Returns the joint vertices, their side counts, the net edge of each lateral edge
    ((J, kmax), -1 for none), the shell points per joint ((J, 2 kmax + 2, 3): apex, outer
    base, inner apex, inner base) and per group of equal shape
    ``(rows, k, nl, apex, p, q_apex, q, axis)`` for the apertures.
    """
    offs, eids, others, valence = vertex_edges(mesh)
    verts = np.flatnonzero(valence >= 2)
    if verts.size == 0:
        raise InputError("the net has no vertex with two or more edges; no joints can be built")
    ksides = np.where(valence[verts] == 2, 3, valence[verts])
    kmax = int(ksides.max())
    groups = []
    for k in np.unique(ksides):
        sel = verts[ksides == k]
        for real in ([2, 3] if k == 3 else [k]):
            g = sel[valence[sel] == real]
            if g.size:
                groups.append((int(k), int(real), g))
    out_points = np.zeros((len(verts), 2 * kmax + 2, 3))
    edge_of_side = -np.ones((len(verts), kmax), np.int64)
    row_of = -np.ones(mesh.n_vertices, np.int64)
    row_of[verts] = np.arange(len(verts))
    face_data = []  # per group: (rows, k, outer normals (G,k,3), apex, p, q_apex, q, axes (G,3))
    for k, real, g in groups:
        eg, nl, apex, p, q_apex, q = _pyramids(mesh, n_vertex, g, k, real, offs, eids, others,
                                               proportion=proportion, depth=depth, thickness=thickness)
        rows = row_of[g]
        out_points[rows, 0] = apex
        out_points[rows, 1 : k + 1] = p
        out_points[rows, k + 1] = q_apex
        out_points[rows, k + 2 : 2 * k + 2] = q
        edge_of_side[rows, :k] = eg
        face_data.append((rows, k, nl, apex, p, q_apex, q, n_vertex[g]))
    return verts, ksides, edge_of_side, out_points, face_data


def _triangles(ksides: np.ndarray, out_points: np.ndarray):
    """Closed outward triangle meshes of the shells: points, point offsets, triangles,
    triangle offsets and the enclosed volume of each joint."""
    point_counts = 2 * ksides + 2
    point_offsets = np.concatenate([[0], np.cumsum(point_counts)])
    tri_counts = 4 * ksides
    tri_offsets = np.concatenate([[0], np.cumsum(tri_counts)])
    points = np.zeros((point_offsets[-1], 3))
    triangles = np.zeros((tri_offsets[-1], 3), np.int64)
    for k in np.unique(ksides):
        rows = np.flatnonzero(ksides == k)
        s = np.arange(k)
        s1 = (s + 1) % k
        P = 1 + s
        P1 = 1 + s1
        Q = k + 2 + s
        Q1 = k + 2 + s1
        A0, QA = 0, k + 1
        tmpl = np.concatenate(
            [
                np.column_stack([np.full(k, A0), P, P1]),  # outer lateral
                np.column_stack([np.full(k, QA), Q1, Q]),  # inner lateral (reversed)
                np.column_stack([P1, P, Q]),  # base ring
                np.column_stack([P1, Q, Q1]),
            ]
        )
        local = out_points[rows, : 2 * k + 2]
        pi = point_offsets[rows][:, None] + np.arange(2 * k + 2)
        points[pi.ravel()] = local.reshape(-1, 3)
        ti = tri_offsets[rows][:, None] + np.arange(4 * k)
        triangles[ti.ravel()] = (tmpl[None] + point_offsets[rows][:, None, None]).reshape(-1, 3)
    t = triangles
    tv = np.einsum("ij,ij->i", points[t[:, 0]], np.cross(points[t[:, 1]], points[t[:, 2]])) / 6.0
    solid_volume = np.add.reduceat(tv, tri_offsets[:-1])
    return points, point_offsets, triangles, tri_offsets, solid_volume


def _in_plane_normal(a, b, toward):
    """Unit normal of the line a -> b in the plane of (a, b, toward), pointing to ``toward``."""
    e = unit(b - a)
    n = toward - a
    return unit(n - np.einsum("...j,...j->...", n, e)[..., None] * e)


def _nearest_feasible(x0, normals, offsets, plane_normal):
    """The point nearest to x0 (..., 3) of the half-planes n_i . x >= b_i in x0's plane (normal
    ``plane_normal`` (..., 3); n_i (..., m, 3) unit vectors in it or zero, offsets (..., m)), and its
    smallest slack (< 0: the half-planes have no common point; x0 is then returned).

    Exact: the nearest point of a convex polygon is x0 itself, its projection onto one side's line
    or the meeting point of two (the candidates are checked and the nearest feasible one kept).
    """
    shape = x0.shape[:-1]
    m = normals.shape[-2]
    x = x0.reshape(-1, 3)
    nn, bb = normals.reshape(-1, m, 3), offsets.reshape(-1, m)
    pn = np.broadcast_to(plane_normal, x0.shape).reshape(-1, 3)
    cands = [x[:, None, :], x[:, None, :] + (bb - np.einsum("pmj,pj->pm", nn, x))[..., None] * nn]
    i, j = np.triu_indices(m, 1)
    A = np.stack([nn[:, i], nn[:, j], np.broadcast_to(pn[:, None, :], nn[:, i].shape)], axis=-2)  # (P, q, 3, 3)
    rhs = np.stack([bb[:, i], bb[:, j], np.broadcast_to(np.einsum("pj,pj->p", pn, x)[:, None], bb[:, i].shape)], -1)
    det = np.linalg.det(A)
    ok = np.abs(det) > 1e-9
    A = np.where(ok[..., None, None], A, np.eye(3))
    meet = np.linalg.solve(A, rhs[..., None])[..., 0]
    cands.append(np.where(ok[..., None], meet, np.nan))
    c = np.concatenate(cands, axis=1)  # (P, C, 3)
    slack = (np.einsum("pmj,pcj->pcm", nn, c) - bb[:, None, :]).min(axis=-1)
    tol = 1e-12 * max(1.0, float(np.nanmax(np.abs(x), initial=1.0)))
    feasible = np.nan_to_num(slack, nan=-np.inf) >= -tol
    dist = np.where(feasible, np.linalg.norm(c - x[:, None, :], axis=-1), np.inf)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(x))
    found = np.isfinite(dist[rows, best])
    out = np.where(found[:, None], c[rows, best], x)
    out_slack = np.where(found, np.maximum(slack[rows, best], 0.0),
                         np.nan_to_num(slack, nan=-np.inf).max(axis=1).clip(max=-tol * 2))
    return out.reshape(*shape, 3), out_slack.reshape(shape)


def _reach_wall(apex, pe, a, nl, n_axis, depth, r):
    """Half-planes (normals (..., 3, 3), offsets (..., 3)) of the outer face's plane where a screw
    along ``a`` from the point meets the wall of the lateral edge apex -> pe inside its outline.

    The wall's plane holds the lateral edge and the node axis: its end at this joint is the axis
    through the apex, its bottom the line through ``apex - depth n`` along the net edge (where
    the lateral edge ends, ``pe = apex + lambda (edge) - depth n``). The screw meets the plane
    at ``hit(c) = c + s(c) a`` (s affine in c), so each condition is affine in c: s >= 0 (the
    screw runs towards the wall), hit at least r from the wall's end and from its bottom. Normals
    are taken in the face's plane (normal ``nl``) and scaled to unit length.
    """
    wn = unit(np.cross(pe - apex, n_axis))
    wa = np.einsum("...j,...j->...", wn, a)
    u_w = pe - apex
    u_w = unit(u_w - np.einsum("...j,...j->...", u_w, n_axis)[..., None] * n_axis)  # from the end, along the wall
    e_hat = unit(pe - apex + depth * n_axis)  # the net edge
    m_b = unit(n_axis - np.einsum("...j,...j->...", n_axis, e_hat)[..., None] * e_hat)  # up from the bottom
    with np.errstate(divide="ignore", invalid="ignore"):
        # s(c) = wn . (apex - c) / wa;  u_w . (hit - apex) >= r;  m_b . (hit - apex + depth n) >= r
        g_s = -wn / wa[..., None]
        g_end = u_w - wn * (np.einsum("...j,...j->...", u_w, a) / wa)[..., None]
        g_bot = m_b - wn * (np.einsum("...j,...j->...", m_b, a) / wa)[..., None]
    gs = np.stack([g_s, g_end, g_bot], axis=-2)
    rhs = np.stack([np.zeros(wa.shape), np.full(wa.shape, r),
                    r - depth * np.einsum("...j,...j->...", m_b, n_axis)], axis=-1)
    gs = gs - np.einsum("...mj,...j->...m", gs, nl)[..., None] * nl[..., None, :]
    norm = np.linalg.norm(gs, axis=-1)
    ok = np.isfinite(norm) & (norm > 1e-12)
    unit_g = np.where(ok[..., None], gs / np.where(ok, norm, 1.0)[..., None], 0.0)
    offs = np.einsum("...mj,...j->...m", unit_g, apex) + rhs / np.where(ok, norm, 1.0)
    # a wall parallel to the screw (wa = 0) is never met: the half-plane 0 . x >= 1, empty
    return unit_g, np.where(ok, offs, 1.0)


def _reach_ply(apex, a, nl, outer, inner, w, r):
    """Half-planes (normals (..., 10, 3), offsets (..., 10)) of the outer face's plane where a screw
    along ``a`` from the point passes through a wall ply as built: it meets the ply's outer face
    (corners ``outer`` (..., 4, 3), on the wall plane) and its inner face (``inner``, the outer one
    moved by t_w along ``w``, the unit normal into the ply) ahead of it, each hit a radius ``r``
    inside that face's outline (mitred or butt-jointed ends, bevelled top: the ply's own corners).

    A plane (point o, normal n) is met at ``hit(c) = c + s(c) a`` with s(c) = n . (o - c) / (n . a),
    affine in c, so s >= 0 and ``m . (hit - q) >= r`` for each outline edge (point q, inward unit
    normal m in the face) are half-planes in c; taken in the face's plane (normal ``nl``) and scaled
    to unit length. A ply parallel to the screw is never met (an empty half-plane)."""
    wa = np.einsum("...j,...j->...", w, a)
    g_all, b_all = [], []
    with np.errstate(divide="ignore", invalid="ignore"):
        for quad in (outer, inner):
            o = quad[..., 0, :]
            wo = np.einsum("...j,...j->...", w, o)
            if quad is outer:  # the screw runs towards the wall plane: s >= 0
                g_all.append(-w / wa[..., None])
                b_all.append(-wo / wa)
            centre = quad.mean(axis=-2)
            for k in range(4):
                q0, q1 = quad[..., k, :], quad[..., (k + 1) % 4, :]
                m = _in_plane_normal(q0, q1, centre)
                ma = np.einsum("...j,...j->...", m, a)
                g_all.append(m - w * (ma / wa)[..., None])
                b_all.append(np.einsum("...j,...j->...", m, q0) + r - ma * wo / wa)
    gs, bs = np.stack(g_all, axis=-2), np.stack(b_all, axis=-1)
    rel = bs - np.einsum("...mj,...j->...m", gs, apex)  # g . (c - apex) >= rel: c - apex lies in the face
    gs = gs - np.einsum("...mj,...j->...m", gs, nl)[..., None] * nl[..., None, :]
    norm = np.linalg.norm(gs, axis=-1)
    ok = np.isfinite(norm) & np.isfinite(rel) & (norm > 1e-12)
    unit_g = np.where(ok[..., None], gs / np.where(ok, norm, 1.0)[..., None], 0.0)
    offs = np.einsum("...mj,...j->...m", unit_g, apex) + np.where(ok, rel, 0.0) / np.where(ok, norm, 1.0)
    # a condition without a gradient holds everywhere or nowhere: 0 . x >= -1 or >= 1
    flat = np.where(np.isfinite(rel) & (rel <= 0), -1.0, 1.0)
    return unit_g, np.where(ok, offs, flat)


def _lines(lines):
    """Half-planes n . x >= b from (a, b, inside, margin) lines: a radius ``margin`` inside a -> b."""
    normals = np.stack([_in_plane_normal(a, b, c) for a, b, c, _ in lines], axis=-2)
    offsets = np.stack([np.einsum("...j,...j->...", n, a) + m
                        for (a, _, _, m), n in zip(lines, np.moveaxis(normals, -2, 0))], axis=-1)
    return normals, offsets


def _place(design, a, outer, inner, *, apex, pe, nl, n_axis, thickness, depth, r, extra=None, ply=None):
    """The nearest place to ``design`` where an aperture along ``a`` fits (its centre on the outer
    face), its smallest slack (>= 0: it fits) and the hole's length through the face; ``extra``:
    more half-planes (normals (..., m, 3), offsets (..., m)); ``ply``: (outer corners, inner
    corners, normal into the ply) of the ply the screw goes into (:func:`_reach_ply`), else the
    wall plane's outline (:func:`_reach_wall`)."""
    cos = np.einsum("...j,...j->...", a, -nl)  # the screw must enter the cup through the face
    through = thickness / np.where(cos > 1e-6, cos, 1.0)
    exit_shift = -through[..., None] * a  # the inner triangle moved back onto the outer face's plane
    n_out, b_out = _lines(outer)
    n_in, b_in = _lines([(p + exit_shift, q + exit_shift, i + exit_shift, m) for p, q, i, m in inner])
    # the pilot hole keeps its radius from the wall's outline, checked again in the wall (hence the 1e-6)
    if ply is None:
        n_w, b_w = _reach_wall(apex, pe, a, nl, n_axis, depth, r * (1 + 1e-6))
    else:
        n_w, b_w = _reach_ply(apex, a, nl, *ply, r * (1 + 1e-6))
    normals, offsets = [n_out, n_in, n_w], [b_out, b_in, b_w]
    if extra is not None:
        normals.append(extra[0])
        offsets.append(extra[1])
    c, slack = _nearest_feasible(design, np.concatenate(normals, axis=-2), np.concatenate(offsets, axis=-1), nl)
    return c, np.where(cos > 1e-6, slack, -np.inf), through


def ply_of_screws(plies: dict, edges: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The ply of each edge in ``edges`` (any shape, -1: none) that a screw from ``points`` (same
    shape + (3,)) meets: the ply of the box on the points' side of the wall plane (an interior
    edge has one on each side), the edge's only ply on the boundary (a screw from outside the
    structure goes into the boundary box's ply). -1 where the edge is -1."""
    edge, normal, outer = plies["edge"], plies["normal"], plies["outer"]
    n_edges = int(max(edge.max(initial=-1), edges.max(initial=-1))) + 1
    first = np.full(n_edges, -1)
    first[edge[::-1]] = np.arange(edge.size)[::-1]
    second = np.full(n_edges, -1)
    second[edge] = np.arange(edge.size)
    e = np.where(edges >= 0, edges, 0)
    a, b = first[e], second[e]
    side = np.einsum("...j,...j->...", normal[a], points - outer[a, 0])  # > 0: on ply a's side
    out = np.where((a != b) & (side < 0), b, a)
    return np.where(edges >= 0, out, -1)


def _apertures(face_data, edge_of_side, verts, *, thickness, screw_diameter, screw_edge_distance,
               screws_per_wall=1, depth, plies=None):
    """Screw apertures on each lateral face next to each real wall it meets (``screws_per_wall``
    next to each, at :func:`screw_positions`).

    The printed face is the flat plate of thickness t between the lateral face's outer
    triangle and its inner (offset) triangle. An aperture is a hole of the screw's diameter
    through that plate, along the face normal. Its design place is at a fraction of its lateral
    edge (:func:`screw_positions`), ``screw_edge_distance`` into the face; it goes to the
    nearest place where it fits:

    * its circle inside the outer triangle and, where the screw leaves the plate, inside the
      inner triangle, with :data:`FOLD_MATERIAL` diameters of material to the lateral edges (the
      folds where the face continues into its neighbours: at a sharp fold the inner lateral edge
      lies well inside the outer one, and between them the shell is a solid wedge, not the
      face's plate) and to the inner base edge;
    * ``screw_edge_distance`` of material towards the free base edge;
    * its screw meets the wall of its lateral edge inside the cup, a radius from the wall's end
      on the node axis and from the cup's base (:func:`_reach_wall`; the wall's own outline is
      checked again by its pilot hole);
    * a diameter of material from the face's apertures placed before it (centres two diameters
      apart: it is placed beyond the half-plane two diameters from each, on its side).

    With ``plies`` (:func:`hexfem.fabrication.plies.build_plies`'s arrays) the screw must pass
    through the ply it fastens (:func:`ply_of_screws`) as built, instead of the wall plane's
    outline: its hits on the ply's outer and inner faces a radius inside their outlines
    (:func:`_reach_ply`; mitred and butt-jointed ends, the bevelled top), so that its pilot hole
    fits the ply by construction.

    Where no place on the face lets a screw along the face normal reach its wall (a face nearly
    square to its wall: a panel corner of a few degrees), the screw is set square to the wall
    instead, through the face at an angle (its hole is then longer than t), under the same
    rules, if that angle is at most :data:`MAX_SCREW_INCLINATION_DEG`. An aperture is dropped
    only when neither fits.

    Returns the apertures (Holes per group and side), the screws for the pilot holes
    ``(edge ids, centres, axes, vertex ids)`` and the number of apertures that do not fit.
    """
    holes = []
    wall_pilots = []
    dropped = 0
    r = 0.5 * screw_diameter
    for rows, k, nl, apex, p, q_apex, q, n_axis in face_data:
        eg = edge_of_side[rows, :k]
        apex_b = np.broadcast_to(apex[:, None], p.shape)
        q_apex_b = np.broadcast_to(q_apex[:, None], q.shape)
        n_b = np.broadcast_to(n_axis[:, None], p.shape)
        kept = []  # (centres, kept) of the face's apertures placed so far
        positions = screw_positions(screws_per_wall)
        # face s spans lateral edges s and s+1; holes next to edge s (side 0) and s+1 (side 1)
        for side, fraction in [(side, f) for i in range(screws_per_wall) for side in (0, 1)
                               for f in (positions[side][i],)]:
            es = eg if side == 0 else np.roll(eg, -1, axis=1)  # lateral edge index s or s+1
            pe = p if side == 0 else np.roll(p, -1, axis=1)
            other = np.roll(p, -1, axis=1) if side == 0 else p
            qe = q if side == 0 else np.roll(q, -1, axis=1)
            qo = np.roll(q, -1, axis=1) if side == 0 else q
            w = _in_plane_normal(apex_b, pe, other)  # into the outer face from its lateral edge
            design = apex_b + fraction * (pe - apex_b) + screw_edge_distance * w
            fold = r + FOLD_MATERIAL * screw_diameter  # centre to fold: a radius, then the material
            outer = [(apex_b, pe, other, fold), (apex_b, other, pe, fold), (pe, other, apex_b, screw_edge_distance)]
            inner = [(q_apex_b, qe, qo, fold), (q_apex_b, qo, qe, fold), (qe, qo, q_apex_b, fold)]
            geo = dict(apex=apex_b, pe=pe, nl=nl, n_axis=n_b, thickness=thickness, depth=depth, r=r)
            if plies is not None:
                pid = ply_of_screws(plies, es, design)
                pk = np.where(pid >= 0, pid, 0)
                geo["ply"] = (plies["outer"][pk], plies["inner"][pk], plies["normal"][pk])
            tol = -1e-9 * screw_diameter
            wn = unit(np.cross(pe - apex_b, n_b))
            square = -np.sign(np.einsum("gkj,gkj->gk", wn, design - apex_b))[..., None] * wn

            def placed(extra=None):
                """Along the face normal, else square to the wall (from the face's side of it)."""
                c, slack, through = _place(design, -nl, outer, inner, extra=extra, **geo)
                axis = -nl
                if np.any(slack < tol):
                    c2, slack2, through2 = _place(design, square, outer, inner, extra=extra, **geo)
                    drivable = np.einsum("gkj,gkj->gk", square, -nl) >= np.cos(np.radians(MAX_SCREW_INCLINATION_DEG))
                    use = (slack < tol) & (slack2 >= tol) & drivable
                    c, slack, through = (np.where(use[..., None], c2, c), np.where(use, slack2, slack),
                                         np.where(use, through2, through))
                    axis = np.where(use[..., None], square, axis)
                return c, slack, through, axis

            c, slack, through, axis = placed()
            clash = np.zeros(slack.shape, bool)
            for c_prev, kept_prev in kept:
                clash |= kept_prev & (np.linalg.norm(c - c_prev, axis=-1) < 4.0 * r)
            if np.any(clash & (slack >= tol)) and kept:
                # a diameter of material from the apertures already kept: the half-plane beyond each,
                # two diameters from its centre on the side of this one's place (or design place)
                away = []
                for c_prev, kept_prev in kept:
                    u = c - c_prev
                    u = np.where((np.linalg.norm(u, axis=-1) > 1e-9 * screw_diameter)[..., None], u, design - c_prev)
                    u = unit(u - np.einsum("gkj,gkj->gk", u, nl)[..., None] * nl)
                    # where the earlier one was not kept: a half-plane a metre behind the design place
                    away.append((u, np.where(kept_prev, np.einsum("gkj,gkj->gk", u, c_prev) + 4.0 * r,
                                             np.einsum("gkj,gkj->gk", u, design) - 1.0)))
                extra = (np.stack([u for u, _ in away], axis=-2), np.stack([b for _, b in away], axis=-1))
                c2, slack2, through2, axis2 = placed(extra)
                redo = clash & (slack2 >= tol)
                c = np.where(redo[..., None], c2, c)
                slack, through = np.where(redo, slack2, slack), np.where(redo, through2, through)
                axis = np.where(redo[..., None], axis2, axis)
            fits = slack >= tol
            for c_prev, kept_prev in kept:  # a diameter of material between two apertures
                fits &= ~(kept_prev & (np.linalg.norm(c - c_prev, axis=-1) < 4.0 * r * (1 - 1e-9)))
            kept.append((c, (es >= 0) & fits))
            dropped += int(((es >= 0) & ~fits).sum())
            real = (es >= 0) & fits
            jj = np.broadcast_to(rows[:, None], es.shape)[real]
            holes.append(Holes.uniform(jj, c[real], axis[real], np.full((int(real.sum()), 2), np.nan),
                                       diameter=screw_diameter, depth=through[real], kind="screw",
                                       fits=fits[real]))
            wall_pilots.append((es[real], c[real], axis[real], np.broadcast_to(verts[rows][:, None], es.shape)[real]))
    return holes, wall_pilots, dropped


def build_joints(mesh: PolyMesh, n_vertex: np.ndarray, walls: dict, *, proportion, depth, thickness,
                 screw_diameter, screw_edge_distance, screws_per_wall=1,
                 plies: dict | None = None) -> tuple[Joints, Holes, np.ndarray, int, int]:
    """The joints at every vertex with two or more edges and the walls' pilot holes.

    Parameters
    ----------
    mesh : PolyMesh
    n_vertex : (N, 3)
        Unit node axes the joints are built along (``NodeAxes.directions``).
    walls : dict
        Wall arrays (see :func:`hexfem.fabrication.holes.pilot_holes`).
    proportion, depth, thickness, screw_diameter, screw_edge_distance : float
        lambda, d, shell thickness, aperture diameter and inset [m].
    screws_per_wall : int
        Apertures of each lateral face next to each real wall it meets (1 to
        ``MAX_SCREWS_PER_WALL``).
    plies : dict, optional
        The wall plies as built (:func:`hexfem.fabrication.plies.build_plies`): each screw is
        placed to pass through its own ply (:func:`_apertures`); without them, through the wall
        plane's outline.

    Returns
    -------
    joints : Joints
    pilots : Holes
        Wall pilot holes.
    pilot_aperture : (P,) int
        The aperture (index into ``joints.holes``) whose screw each pilot hole takes.
    dropped_screws, dropped_pilots : int
        Apertures and pilot holes left out because they do not fit.
    """
    verts, ksides, edge_of_side, out_points, face_data = _shells(
        mesh, n_vertex, proportion=proportion, depth=depth, thickness=thickness)
    points, point_offsets, triangles, tri_offsets, solid_volume = _triangles(ksides, out_points)
    holes, screws, dropped = _apertures(face_data, edge_of_side, verts, thickness=thickness,
                                        screw_diameter=screw_diameter,
                                        screw_edge_distance=screw_edge_distance, screws_per_wall=screws_per_wall,
                                        depth=depth, plies=plies)
    jholes = Holes.concat(holes)
    hole_vol = np.bincount(jholes.part, weights=jholes.removed_volume, minlength=len(verts))
    joints = Joints(
        vertex=verts, sides=ksides, points=points, point_offsets=point_offsets, triangles=triangles,
        tri_offsets=tri_offsets, edge_of_side=edge_of_side, thickness=thickness, proportion=proportion,
        depth=depth, volume=solid_volume - hole_vol, solid_volume=solid_volume, holes=jholes,
    )
    joints = dataclasses.replace(joints, clashes=joint_clashes(joints, mesh))
    if len(joints.clashes):
        worst = joints.clashes[int(np.argmax(joints.clashes[:, 3]))]
        warnings.warn(
            f"the joints at both ends of {len(joints.clashes)} edges overlap (their cups meet inside the walls; "
            f"deepest on edge {int(worst[0])}, v{int(worst[1])}-v{int(worst[2])}: a {worst[3] * 1e3:.3g} mm ball fits in "
            f"both): a smaller joint_proportion={proportion!r} or joint depth, or less steeply leaning node axes",
            GeometryWarning, stacklevel=caller_stacklevel())
    pilots, pilot_aperture, dropped_pilots = pilot_holes(walls, screws, screw_diameter=screw_diameter)
    return joints, pilots, pilot_aperture, dropped, dropped_pilots
