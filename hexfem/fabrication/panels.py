"""Panels with thickness on the face planes and the wall planes hanging from the edges."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..net.geometry import frame_uv, plane_fit, shoelace, unit
from .holes import Holes
from ..net.polymesh import PolyMesh

__all__ = ["WALL_NORMALS", "Panels", "Walls", "build_panels", "with_holes", "build_walls", "axis_gap"]

#: How wall ends move: along the end vertex's node axis, or along the edge normal at both ends.
WALL_NORMALS = ("vertex", "edge")


@dataclass(frozen=True, eq=False)
class Panels:
    """Planar panels with thickness, one per face.

    A panel's underside is its face (the net face, on the face plane); its top lies the
    thickness above, and its edges are bevelled into the wall planes: each top corner is where
    the corner's node axis meets the top plane, so that on the exact (offset) axes every side
    face lies in its edge's wall plane and neighbouring panels touch on it (on other axes the
    sides follow the axes, twisted like the walls).

    Attributes
    ----------
    offsets : (F + 1,) int
        Panel f has corners ``offsets[f]:offsets[f+1]`` of ``bottom``, ``top``, ``uv`` and ``top_uv``.
    bottom, top : (M, 3)
        Corners on the face's plane (the cut outline) and on the top plane along the node axes.
    uv, top_uv : (M, 2)
        Bottom outline (the cut outline) and top outline (the bevels) in the panel's own frame
        (origin at the centroid).
    normal, origin, x_axis, y_axis : (F, 3)
        Panel plane and frame: point = origin + u x_axis + v y_axis.
    thickness : float
    area, volume : (F,)
        Outline area [m²] and volume net of holes [m³] (a prismatoid between the bottom and top
        outlines).
    holes : Holes
    """

    offsets: np.ndarray
    bottom: np.ndarray
    top: np.ndarray
    uv: np.ndarray
    top_uv: np.ndarray
    normal: np.ndarray
    origin: np.ndarray
    x_axis: np.ndarray
    y_axis: np.ndarray
    thickness: float
    area: np.ndarray
    volume: np.ndarray
    holes: Holes

    @property
    def count(self) -> int:
        """Number of panels."""
        return int(self.offsets.size - 1)

    def outline(self, f: int) -> np.ndarray:
        """(k, 2) outline of panel ``f`` in its frame."""
        return self.uv[self.offsets[f] : self.offsets[f + 1]]


@dataclass(frozen=True, eq=False)
class Walls:
    """The wall planes, one per net edge: quads hanging from the edges along the node axes.

    Where two panel boxes meet, their two wall plies (:class:`hexfem.fabrication.plies.WallPlies`,
    the parts built and billed) touch on this plane, one on either side; on the boundary the
    one ply's outer face lies on it. The FEM's walls are these quads (their mid-surfaces).

    Attributes
    ----------
    edges : (E, 2)
        Vertex ids (rows of ``mesh.edges``).
    corners : (E, 4, 3)
        ``v_i, v_j, v_j - h d_j, v_i - h d_i`` (d: the node axes, or the edge normal at both
        ends with ``wall_normal="edge"``).
    uv : (E, 4, 2)
        Corners projected to the wall's least-squares plane, in its frame (origin v_i,
        x along the edge, y towards the panel side).
    normal, origin, x_axis, y_axis : (E, 3)
    planarity : (E,)
        Largest corner distance to the least-squares plane [m].
    mid_corners : (E, 4, 3)
        The cut part's corners in 3D: ``corners`` projected onto the least-squares plane (the
        wall's mid-plane; what walls.obj and the STEP assembly hold).
    height, thickness : float
        Wall height and the thickness of one ply [m].
    area : (E,)
        Area of the cut outline [m²].
    holes : Holes
        On the plane (``part`` = edge): the bolt rows (each bolt through every ply of its
        edge) and the pilot holes of the joint screws (``axis`` the screw's).
    """

    edges: np.ndarray
    corners: np.ndarray
    uv: np.ndarray
    normal: np.ndarray
    origin: np.ndarray
    x_axis: np.ndarray
    y_axis: np.ndarray
    planarity: np.ndarray
    mid_corners: np.ndarray
    height: float
    thickness: float
    area: np.ndarray
    holes: Holes

    @property
    def count(self) -> int:
        """Number of wall planes (net edges)."""
        return int(self.edges.shape[0])


def build_panels(mesh: PolyMesh, nf: np.ndarray, dist: np.ndarray, axes: np.ndarray, *, thickness) -> Panels:
    """Panels on the face planes, without holes (:func:`with_holes` adds the screws').

    Parameters
    ----------
    mesh : PolyMesh
    nf : (F, 3)
        Unit face normals (the panels sit on their + side).
    dist : (M,)
        Corner distances to the face planes (``mesh.face_planes()[2]``); the corners are
        projected onto the planes.
    axes : (N, 3)
        Unit node axes (pointing to the panels' side); the top corners lie on them.
    thickness : float
        [m].
    """
    sizes = mesh.face_sizes
    fid = mesh.halfedge_face
    corner_n = nf[fid]
    bottom = mesh.vertices[mesh.face_indices] - dist[:, None] * corner_n
    origin = np.add.reduceat(bottom, mesh.face_offsets[:-1]) / sizes[:, None]
    first = bottom[mesh.face_offsets[:-1]]
    x = first - origin
    x = unit(x - np.einsum("ij,ij->i", x, nf)[:, None] * nf)
    y = np.cross(nf, x)
    uv = frame_uv(bottom, origin[fid], x[fid], y[fid])
    area = shoelace(uv, mesh.face_offsets)
    if np.any(area <= 0):
        f = int(np.argmin(area))
        raise InputError(f"face {f} has a degenerate or self-overlapping outline (area {area[f]:.3g} m^2)")
    d = axes[mesh.face_indices]
    rise = np.einsum("ij,ij->i", d, corner_n)
    if np.any(rise < 0.1):
        m = int(np.argmin(rise))
        raise InputError(f"the node axis at vertex {int(mesh.face_indices[m])} is {np.degrees(np.arccos(np.clip(rise[m], -1, 1))):.3g} "
                         f"degrees from the normal of face {int(fid[m])}; a panel cannot be bevelled along it "
                         "(at most 84 degrees)")
    top = bottom + (thickness / rise)[:, None] * d
    top_uv = frame_uv(top - thickness * corner_n, origin[fid], x[fid], y[fid])
    # a prismatoid between parallel outlines: V = t/6 (A_bottom + A_top + 4 A_mid)
    a_top = shoelace(top_uv, mesh.face_offsets)
    a_mid = shoelace(0.5 * (uv + top_uv), mesh.face_offsets)
    volume = (area + a_top + 4 * a_mid) * thickness / 6
    return Panels(
        offsets=mesh.face_offsets, bottom=bottom, top=top, uv=uv, top_uv=top_uv, normal=nf, origin=origin,
        x_axis=x, y_axis=y, thickness=thickness, area=area, volume=volume, holes=Holes.empty(),
    )


def with_holes(panels: Panels, holes: Holes) -> Panels:
    """``panels`` with ``holes`` (``part`` = face, drilled through the thickness), volume net of them."""
    from dataclasses import replace

    removed = np.bincount(holes.part, weights=holes.removed_volume, minlength=panels.count)
    return replace(panels, holes=holes, volume=panels.volume - removed)


def build_walls(mesh: PolyMesh, n_edge: np.ndarray, axes: np.ndarray, *, height, thickness,
                wall_normal) -> dict:
    """Wall-plane geometry of every edge, as the fields of :class:`Walls` but ``holes``.

    Parameters
    ----------
    mesh : PolyMesh
    n_edge : (E, 3)
        Averaged edge normals (they give the panel side).
    axes : (N, 3)
        Unit node axes (:func:`hexfem.fabrication.axes.node_axes`).
    height, thickness : float
        [m].
    wall_normal : {"vertex", "edge"}
        The ends move along the axis of each end, or along n_edge at both.
    """
    e = mesh.edges
    v = mesh.vertices
    va, vb = v[e[:, 0]], v[e[:, 1]]
    if wall_normal == "vertex":
        na, nb = axes[e[:, 0]], axes[e[:, 1]]
    else:
        na = nb = n_edge
    corners = np.stack([va, vb, vb - height * nb, va - height * na], axis=1)
    normal, dist = plane_fit(corners)
    x = unit(vb - va)
    # orient so that y = normal x x points to the panel side (+n_edge)
    flip = np.einsum("ij,ij->i", np.cross(normal, x), n_edge) < 0
    normal[flip] *= -1
    x = unit(x - np.einsum("ij,ij->i", x, normal)[:, None] * normal)
    y = np.cross(normal, x)
    projected = corners - dist[..., None] * normal[:, None, :]
    origin = projected[:, 0, :]
    uv = frame_uv(projected, origin[:, None, :], x[:, None, :], y[:, None, :])
    offs = np.arange(e.shape[0] + 1) * 4
    area = np.abs(shoelace(uv.reshape(-1, 2), offs))
    planarity = np.abs(dist).max(axis=1)
    return dict(
        edges=e, corners=corners, uv=uv, normal=normal, origin=origin, x_axis=x, y_axis=y,
        planarity=planarity, mid_corners=projected, height=height, thickness=thickness, area=area,
    )


def axis_gap(mesh: PolyMesh, mid_corners: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How far the walls' cut parts miss the joint axes.

    For every wall and each end v_i: the largest distance of the cut part's two corners at
    that end (top and bottom, ``mid_corners``) from the axis line ``v_i + t d_i``.

    Returns
    -------
    per_end : (E, 2)
        [m] at ``edges[:, 0]`` and ``edges[:, 1]``.
    per_vertex : (N,)
        Largest over the walls at each vertex [m]; NaN for vertices in no edge.
    """
    e = mesh.edges
    v = mesh.vertices
    per_end = np.zeros((e.shape[0], 2))
    for s, corner_ids in ((0, (0, 3)), (1, (1, 2))):
        vi, di = v[e[:, s]], axes[e[:, s]]
        for c in corner_ids:
            rel = mid_corners[:, c] - vi
            off = rel - np.einsum("ij,ij->i", rel, di)[:, None] * di
            per_end[:, s] = np.maximum(per_end[:, s], np.linalg.norm(off, axis=1))
    per_vertex = np.full(mesh.n_vertices, -np.inf)
    np.maximum.at(per_vertex, e[:, 0], per_end[:, 0])
    np.maximum.at(per_vertex, e[:, 1], per_end[:, 1])
    per_vertex[~np.isfinite(per_vertex)] = np.nan
    return per_end, per_vertex
