"""Wall plies: the walls as built, one per box edge (two bolted face to face on every interior edge).

Every panel box (face f) has its own wall on each of its sides: the **ply** of half-edge m
(face f, corner k -> k + 1, net edge e). The wall *plane* of edge e
(:class:`hexfem.fabrication.panels.Walls`: the quad ``v_i, v_j, v_j - h a_j, v_i - h a_i`` on the
node axes, projected to its best-fit plane) is where the two plies of an interior edge touch;
each ply lies on its own box's side of it:

* **outer face**: the wall plane's cut outline itself (trimmed at the node axes, as the
  single wall was); both plies of an edge share it, so they touch on the plane without
  overlapping, and their bolt holes (centred on it, drilled along its normal) are coaxial;
* **inner face**: the outer face moved by the ply thickness t_w into the box;
* **top**: bevelled into the plane of its own panel's underside (the face plane), so the
  panel sits on the tops of its plies, touching them, without overlap;
* **ends**: mitred on the bisector plane of the box's corner (the two wall planes of the
  face's sides at that vertex, which meet on its node axis), so the plies of one box meet on
  that plane without overlap; the outer edge of each end stays on the axis. At a corner
  sharper than :data:`MITRE_MIN_DEG` (slivers, e.g. at the feet of a planarized net) a butt
  joint instead: the ply leaving the vertex (in the face's order) runs through to the other
  wall's plane, the arriving one stops on the first one's inner face (its outer face then
  ends short of the axis, by t_w / sin of the corner angle); where that eats the arriving ply
  (a sliver corner whose node axis leans far along the wall) the other one runs through, and
  where a ply still folds (both ways, or a mitre on a steeply leaning axis), both plies of each
  of its corners end square to their walls and overlap near the axis (``WallPlies.square``,
  counted in the fabrication's summary);
* **bottom**: square to the wall plane.

Each of the six faces is planar by construction: the ply is a hexahedron (a prismatoid between
its outer and inner faces, whose planes are parallel). Holes (``WallPlies.holes``): every bolt of
the wall plane goes through each ply of its edge (the same centre on the outer face, the same
axis); every pilot hole for a joint screw belongs to the ply on the side the screw comes from
(a boundary edge's only ply takes the screws from outside), centred where the screw axis meets
the outer face.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..net.geometry import ccw, frame_uv, inside_margin, shoelace, unit
from ..net.polymesh import PolyMesh
from .holes import Holes

#: Box corners (the angle between the two walls inside the box) of at least this angle [deg] are
#: mitred; sharper ones get a butt joint (a mitre there would eat the plies' inner faces).
MITRE_MIN_DEG = 30.0

__all__ = ["MITRE_MIN_DEG", "WallPlies", "build_plies", "ply_holes", "hexahedron_triangles", "ply_labels"]

#: Closed triangle mesh of a ply's 8 points (outer corners 0..3, inner corners 4..7, both in the
#: wall's corner order v_i, v_j, bottom at v_j, bottom at v_i), oriented for an outer outline
#: that runs counter-clockwise seen from the inner side; :func:`hexahedron_triangles` flips it.
_HEX = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7],
                 [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])


@dataclass(frozen=True, eq=False)
class WallPlies:
    """The wall parts: one ply per box edge (module docstring).

    Attributes
    ----------
    edge : (P,) int
        Net edge (wall plane) of every ply; ply m is half-edge m of the net.
    face : (P,) int
        The box (panel, face id) that owns it.
    side : (P,) int
        Its side in that box: the face's corner k -> k + 1.
    sign : (P,) float
        +1 / -1: the ply lies on the + / - side of its wall plane's normal.
    outer, inner : (P, 4, 3)
        Corners of the outer face (on the wall plane: ``Walls.mid_corners``) and of the inner
        face, both in the wall's corner order ``v_i, v_j, bottom at v_j, bottom at v_i``.
    uv, inner_uv : (P, 4, 2)
        The outer outline (the cut outline: ``Walls.uv``) and the inner face's, in the wall's
        frame (origin, x_axis, y_axis).
    normal : (P, 3)
        Unit normal of the outer face pointing into the ply (towards its box).
    origin, x_axis, y_axis : (P, 3)
        The wall plane's frame: point = origin + u x_axis + v y_axis (on the outer face).
    height, thickness : float
    area : (P,)
        Outer outline area [m²].
    solid_volume, volume : (P,)
        The hexahedron's volume, and net of holes [m³].
    holes : Holes
        ``part`` = ply; centres on the outer face.
    butt : (P, 2) bool
        The end at v_i / v_j is a butt joint (a sharp box corner), not a mitre.
    square : (P, 2) bool
        The end is square to the wall: a sharp corner where a butt joint would eat a ply; the
        two plies of that corner overlap near its axis (their overlap is billed twice).
    """

    edge: np.ndarray
    face: np.ndarray
    side: np.ndarray
    sign: np.ndarray
    outer: np.ndarray
    inner: np.ndarray
    uv: np.ndarray
    inner_uv: np.ndarray
    normal: np.ndarray
    origin: np.ndarray
    x_axis: np.ndarray
    y_axis: np.ndarray
    height: float
    thickness: float
    area: np.ndarray
    solid_volume: np.ndarray
    volume: np.ndarray
    holes: Holes
    butt: np.ndarray
    square: np.ndarray

    @property
    def count(self) -> int:
        """Number of plies (the wall parts)."""
        return int(self.edge.size)

    @property
    def points(self) -> np.ndarray:
        """(P, 8, 3) outer then inner corners."""
        return np.concatenate([self.outer, self.inner], axis=1)


def ply_labels(plies: WallPlies, edges: np.ndarray) -> list[str]:
    """``B<face>-S<side> W<edge> v<i>-v<j>``: the box, its side, the wall plane and its vertices."""
    return [f"B{f}-S{s} W{e} v{edges[e, 0]}-v{edges[e, 1]}"
            for f, s, e in zip(plies.face.tolist(), plies.side.tolist(), plies.edge.tolist())]


def hexahedron_triangles(points: np.ndarray) -> np.ndarray:
    """(P, 12, 3) outward triangles (local ids 0..7) of the (P, 8, 3) ply hexahedra."""
    tri = np.broadcast_to(_HEX, (len(points), 12, 3)).copy()
    flip = _signed_volume(points, tri) < 0
    tri[flip] = tri[flip][..., ::-1]
    return tri


def _signed_volume(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(P,) divergence-theorem volume of closed triangle meshes (P, T, 3) on (P, 8, 3) points."""
    a, b, c = (np.take_along_axis(points, tri[..., k, None], axis=1) for k in range(3))
    return np.einsum("ptj,ptj->p", a, np.cross(b, c)) / 6.0


def _halfedge_prev(mesh: PolyMesh) -> np.ndarray:
    prev = np.empty_like(mesh.halfedge_next)
    prev[mesh.halfedge_next] = np.arange(prev.size)
    return prev


def build_plies(mesh: PolyMesh, walls: dict, face_normals: np.ndarray, *, thickness: float) -> dict:
    """The geometry of every ply, as the fields of :class:`WallPlies` but ``volume`` (net of holes) and ``holes``.

    Parameters
    ----------
    mesh : PolyMesh
    walls : dict
        The wall planes' arrays (``edges``, ``mid_corners``, ``uv``, ``normal``, ``origin``,
        ``x_axis``, ``y_axis``, ``height``) as :class:`hexfem.fabrication.Walls` names them.
    face_normals : (F, 3)
        Unit face normals (the panels' undersides are the face planes).
    thickness : float
        Ply thickness t_w [m].

    Raises
    ------
    InputError
        A ply whose inner face would fold over (the wall too short for its thickness and
        mitres).
    """
    he = mesh.halfedges
    e = mesh.halfedge_edge
    f = mesh.halfedge_face
    edges = walls["edges"]
    n_w = walls["normal"][e]
    corners = walls["mid_corners"][e]  # (P, 4, 3) outer face, the wall's corner order
    # the box's side of the wall plane: the face's interior, left of its counter-clockwise edge
    inward = np.cross(face_normals[f], mesh.vertices[he[:, 1]] - mesh.vertices[he[:, 0]])
    sign = np.where(np.einsum("ij,ij->i", inward, n_w) >= 0, 1.0, -1.0)
    w = sign[:, None] * n_w
    # the box's other wall at each end: its ply's inward normal and its wall plane's origin
    prev, nxt = _halfedge_prev(mesh), mesh.halfedge_next
    forward = he[:, 0] == edges[e, 0]  # the half-edge runs v_i -> v_j
    o_w = walls["origin"][e]
    x_top = unit(corners[:, 1] - corners[:, 0])
    x_bot = unit(corners[:, 2] - corners[:, 3])
    nf = face_normals[f]
    p_top = nf - np.einsum("ij,ij->i", nf, x_top)[:, None] * x_top
    p_bot = np.cross(x_bot, n_w)

    def end_plane(other, top, bottom, leaves, square):
        """(normal, offset) of the end plane at one end, and whether it is a butt joint."""
        w_o, o_o = w[other], o_w[other]
        line = unit(top - bottom)
        m = w - w_o  # the bisector of the two walls (a mitre)
        straight = (np.linalg.norm(m, axis=1) < 1e-9) | square  # walls in one plane (or a fallback): square
        m[straight] = x_top[straight]
        m = m - np.einsum("ij,ij->i", m, line)[:, None] * line
        d = np.einsum("ij,ij->i", m, top)
        # a corner sharper than MITRE_MIN_DEG: a butt joint, the ply leaving the vertex runs
        # through to the other wall's plane, the arriving one stops on the first's inner face
        butt = (np.einsum("ij,ij->i", w, w_o) < -np.cos(np.radians(MITRE_MIN_DEG))) & ~square
        d_butt = np.einsum("ij,ij->i", w_o, o_o) + np.where(leaves, 0.0, thickness)
        return np.where(butt[:, None], w_o, m), np.where(butt, d_butt, d), butt

    d_out = np.einsum("ij,ij->i", w, o_w)
    d_top = np.einsum("ij,ij->i", p_top, corners[:, 0])
    d_bot = np.einsum("ij,ij->i", p_bot, corners[:, 3])
    wall_corners = corners
    vi, vj = edges[e, 0], edges[e, 1]

    def solve(swap, square):
        """Corners with the butt roles swapped / square ends at the ((P, 2) masks) ends."""
        n_i, d_i, butt_i = end_plane(np.where(forward, prev, nxt), wall_corners[:, 0], wall_corners[:, 3],
                                     forward ^ swap[:, 0], square[:, 0])
        n_j, d_j, butt_j = end_plane(np.where(forward, nxt, prev), wall_corners[:, 1], wall_corners[:, 2],
                                     ~forward ^ swap[:, 1], square[:, 1])
        faces = np.empty((2, len(e), 4, 3))
        for side, dw in enumerate((d_out, d_out + thickness)):
            for c, (pn, pd, mn, md) in enumerate(((p_top, d_top, n_i, d_i), (p_top, d_top, n_j, d_j),
                                                   (p_bot, d_bot, n_j, d_j), (p_bot, d_bot, n_i, d_i))):
                # the corner: on the outer / inner plane, the top / bottom plane and the end plane
                a = np.stack([w, pn, mn], axis=1)
                faces[side, :, c] = np.linalg.solve(a, np.stack([dw, pd, md], axis=1)[..., None])[..., 0]
        outer, inner = faces
        offs = np.arange(len(e) + 1) * 4
        a_out = shoelace(frame_uv(outer, o_w[:, None], x_top[:, None], np.cross(n_w, x_top)[:, None]).reshape(-1, 2), offs)
        a_in = shoelace(frame_uv(inner, o_w[:, None], x_top[:, None], np.cross(n_w, x_top)[:, None]).reshape(-1, 2), offs)
        runs = np.min([np.einsum("ij,ij->i", q[:, 1] - q[:, 0], x_top) for q in (outer, inner)]
                      + [np.einsum("ij,ij->i", q[:, 2] - q[:, 3], x_bot) for q in (outer, inner)], axis=0)
        bad = (np.sign(a_in) != np.sign(a_out)) | (runs <= 0)
        return outer, inner, butt_i, butt_j, bad

    def corners_of(bad, at_i, at_j):
        """(P, 2) the ends at the box corners (face, vertex) where a failing ply has an end in the masks."""
        failed = {(int(f[k]), int(vi[k])) for k in np.flatnonzero(bad & at_i)}
        failed |= {(int(f[k]), int(vj[k])) for k in np.flatnonzero(bad & at_j)}
        return np.array([[(int(ff), int(a)) in failed, (int(ff), int(b)) in failed]
                         for ff, a, b in zip(f, vi, vj)], bool).reshape(-1, 2)

    none = np.zeros((len(e), 2), bool)
    corners, inner, butt_i, butt_j, bad = solve(none, none)
    # at a butt corner of a boundary wall and an interior one the boundary ply runs through to the
    # axis (the arriving ply ends t_w / sin(angle) short of it, at the feet's 10 deg corners 69 mm of
    # a 78 mm joint face): outside the structure only the joint's outer face reaches it, and its
    # screws need the ply where the joint is
    boundary = mesh.edge_face_count[e] == 1
    arriving = np.stack([butt_i & ~(forward ^ none[:, 0]), butt_j & ~(~forward ^ none[:, 1])], axis=1)
    first = corners_of(np.ones(len(e), bool) & boundary, arriving[:, 0], arriving[:, 1])
    running = corners_of(~boundary, ~arriving[:, 0] & butt_i, ~arriving[:, 1] & butt_j)
    swap = first & running
    if swap.any():
        corners, inner, butt_i, butt_j, bad = solve(swap, none)
    # a butt joint that eats a ply (a sliver corner whose axis leans far along the wall): the
    # other ply of the corner runs through instead; where that fails too, both end square
    # (overlapping each other near the axis)
    square = none
    if bad.any():
        swap = swap ^ corners_of(bad, butt_i, butt_j)
        corners, inner, butt_i, butt_j, bad = solve(swap, none)
    if bad.any():  # any end of a still folding ply: square (its corners' other plies too)
        square = corners_of(bad, True, True)
        if square.any():
            corners, inner, butt_i, butt_j, bad = solve(swap & ~square, square)
    origin, x, y = walls["origin"][e], walls["x_axis"][e], walls["y_axis"][e]
    uv = frame_uv(corners, origin[:, None, :], x[:, None, :], y[:, None, :])
    inner_uv = frame_uv(inner, origin[:, None, :], x[:, None, :], y[:, None, :])
    offs = np.arange(len(e) + 1) * 4
    a_out = shoelace(uv.reshape(-1, 2), offs)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"wall_thickness={thickness!r} m is too large for the wall of box {int(f[k])} on edge {int(e[k])} "
            f"(v{int(edges[e[k], 0])}-v{int(edges[e[k], 1])}): its inner face, mitred at the box's corners, "
            "folds over; use thinner walls")
    points = np.concatenate([corners, inner], axis=1)
    volume = np.abs(_signed_volume(points, hexahedron_triangles(points)))
    side = np.arange(len(e)) - mesh.face_offsets[f]
    return dict(
        edge=e.copy(), face=f.copy(), side=side, sign=sign, outer=corners, inner=inner, uv=uv, inner_uv=inner_uv,
        normal=w, origin=origin, x_axis=x, y_axis=y, height=float(walls["height"]), thickness=float(thickness),
        area=np.abs(a_out), solid_volume=volume, butt=np.stack([butt_i, butt_j], axis=1), square=square,
    )


def ply_holes(plies: dict, wall_holes: Holes) -> tuple[Holes, np.ndarray]:
    """The plies' holes from the wall planes' (module docstring).

    A wall-plane hole any of whose ply copies comes closer to its ply's outline than its radius
    (a ply shortened at a butt joint) is left out of every ply.

    Parameters
    ----------
    plies : dict
        :func:`build_plies`'s arrays (``edge``, ``sign``, ``normal``, ``thickness``).
    wall_holes : Holes
        Holes on the wall planes (``part`` = edge): bolts, and pilots whose ``axis`` is the
        joint screw's direction.

    Returns
    -------
    holes : Holes
        ``part`` = ply.
    keep : (H,) bool
        The wall-plane holes that fit every ply of their edge.
    """
    edge, sign = plies["edge"], plies["sign"]
    n_edges = int(max(edge.max(initial=-1), wall_holes.part.max(initial=-1))) + 1
    order = np.lexsort((sign, edge))  # per edge: the - ply first
    count = np.bincount(edge, minlength=n_edges)
    first = np.full(n_edges, -1)
    first[edge[order[::-1]]] = order[::-1]
    last = np.full(n_edges, -1)
    last[edge[order]] = order
    bolts = np.flatnonzero(wall_holes.kind == "bolt")
    pilots = np.flatnonzero(wall_holes.kind == "pilot")
    # bolts: through every ply of their edge
    b_edge = wall_holes.part[bolts]
    reps = count[b_edge]
    b_src = np.repeat(bolts, reps)
    b_ply = np.where(np.arange(b_src.size) - np.repeat(np.cumsum(reps) - reps, reps) == 0,
                     first[np.repeat(b_edge, reps)], last[np.repeat(b_edge, reps)])
    # pilots: the ply on the side the screw comes from (the only ply of a boundary edge)
    p_edge = wall_holes.part[pilots]
    n_plane = plies["normal"][first[p_edge]] * sign[first[p_edge], None]  # the wall plane's normal
    from_side = -np.sign(np.einsum("ij,ij->i", wall_holes.axis[pilots], n_plane))
    p_ply = np.where((count[p_edge] == 2) & (from_side > 0), last[p_edge], first[p_edge])
    src = np.concatenate([b_src, pilots])
    ply = np.concatenate([b_ply, p_ply]).astype(np.int64)
    axis = np.concatenate([plies["normal"][b_ply], wall_holes.axis[pilots]])
    h = wall_holes.subset(src)
    fits = inside_margin(h.uv, ccw(plies["uv"][ply])) >= 0.5 * h.diameter
    keep = np.ones(wall_holes.count, bool)
    keep[src[~fits]] = False
    sel = keep[src]
    holes = Holes(part=ply[sel], center=h.center[sel], axis=axis[sel], uv=h.uv[sel], diameter=h.diameter[sel],
                  depth=np.full(int(sel.sum()), float(plies["thickness"])), kind=h.kind[sel], fits=h.fits[sel])
    return holes, keep
