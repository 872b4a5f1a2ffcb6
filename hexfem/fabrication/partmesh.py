"""Closed triangle meshes of the parts in place: panels and walls as prisms, joints as printed.

* Panel f: its corners on the face plane (``Panels.bottom``) then the same corners moved by the
  thickness (``Panels.top``); the outline is ear-clipped in the panel's own frame (non-convex
  panels included), the sides are two triangles per edge.
* Wall ply m (:mod:`hexfem.fabrication.plies`): the hexahedron of its outer face (on the wall
  plane, the corners v_i, v_j, bottom at v_j, bottom at v_i) then its inner face (the same
  order), as :mod:`hexfem.fabrication.step` builds it.
* Joint j: the closed hollow pyramid (``Joints.mesh``), or with ``joint_apertures`` the
  print mesh with its screw apertures (:func:`hexfem.fabrication.stl.joint_print_mesh`).

Every mesh is closed with outward normals (:func:`hexfem.net.geometry.check_closed_surface`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..net.geometry import triangulate_polygon
from .panels import Panels
from .plies import WallPlies, hexahedron_triangles
from .stage import Fabrication

__all__ = ["PartMeshes", "panel_meshes", "wall_meshes", "joint_meshes", "part_meshes"]


@dataclass(frozen=True, eq=False)
class PartMeshes:
    """Triangle meshes of the parts of one kind, stacked.

    Attributes
    ----------
    kind : str
        ``"panel"``, ``"wall"`` or ``"joint"``.
    points : (P, 3)
        [m]; part i owns ``points[point_offsets[i]:point_offsets[i+1]]``.
    triangles : (T, 3)
        Global indices into ``points``, outward; part i owns ``triangles[tri_offsets[i]:tri_offsets[i+1]]``.
    point_offsets, tri_offsets : (n + 1,)
    """

    kind: str
    points: np.ndarray
    triangles: np.ndarray
    point_offsets: np.ndarray
    tri_offsets: np.ndarray

    @property
    def count(self) -> int:
        """Number of parts."""
        return int(self.point_offsets.size - 1)

    def mesh(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(points (p, 3), triangles (t, 3) with local ids) of part ``i``."""
        p0, p1 = self.point_offsets[i], self.point_offsets[i + 1]
        return self.points[p0:p1], self.triangles[self.tri_offsets[i] : self.tri_offsets[i + 1]] - p0

    @property
    def part_of_point(self) -> np.ndarray:
        """(P,) the part of every point."""
        return np.repeat(np.arange(self.count), np.diff(self.point_offsets))


def _stack(kind: str, meshes: list[tuple[np.ndarray, np.ndarray]]) -> PartMeshes:
    npts = np.array([len(p) for p, _ in meshes], dtype=np.int64)
    ntri = np.array([len(t) for _, t in meshes], dtype=np.int64)
    poff = np.concatenate([[0], np.cumsum(npts)])
    toff = np.concatenate([[0], np.cumsum(ntri)])
    if not meshes:
        return PartMeshes(kind, np.zeros((0, 3)), np.zeros((0, 3), np.int64), poff, toff)
    points = np.concatenate([p for p, _ in meshes])
    triangles = np.concatenate([t + o for (_, t), o in zip(meshes, poff[:-1])]).astype(np.int64)
    return PartMeshes(kind, points, triangles, poff, toff)


def _prism_triangles(ring: np.ndarray, k: int) -> np.ndarray:
    """Triangles of a prism over a k-gon whose cap triangulation ``ring`` (k-2, 3) runs
    counter-clockwise seen from the top: points 0..k-1 bottom, k..2k-1 top."""
    i = np.arange(k)
    j = (i + 1) % k
    sides = np.concatenate([np.stack([i, j, j + k], 1), np.stack([i, j + k, i + k], 1)])
    return np.concatenate([ring[:, ::-1], ring + k, sides])


def panel_meshes(panels: Panels) -> PartMeshes:
    """Panels as prisms: points ``bottom`` corners then ``top`` corners of each panel."""
    out = []
    for f in range(panels.count):
        s = slice(panels.offsets[f], panels.offsets[f + 1])
        uv = panels.uv[s]
        ring = triangulate_polygon(uv)
        # the frame's y = n x x: counter-clockwise in uv is counter-clockwise seen from +n (the top)
        area2 = np.sum(uv[:, 0] * np.roll(uv[:, 1], -1) - np.roll(uv[:, 0], -1) * uv[:, 1])
        if area2 < 0:
            ring = ring[:, ::-1]
        out.append((np.concatenate([panels.bottom[s], panels.top[s]]), _prism_triangles(ring, len(uv))))
    return _stack("panel", out)


def wall_meshes(plies: WallPlies) -> PartMeshes:
    """The wall plies as closed hexahedra in place: outer corners, then inner corners."""
    points = plies.points
    tri = hexahedron_triangles(points)
    return _stack("wall", [(points[m], tri[m]) for m in range(plies.count)])


def joint_meshes(fab: Fabrication, *, apertures: bool = False, segments: int = 24) -> PartMeshes:
    """Joints as closed triangle meshes, with their printed bores (``segments``-gons) when ``apertures``."""
    jo = fab.parts.joints
    if apertures:
        from . import stl

        return _stack("joint", [stl.joint_print_mesh(fab, j, segments=segments) for j in range(jo.count)])
    return _stack("joint", [jo.mesh(j) for j in range(jo.count)])


def part_meshes(fab: Fabrication, *, joint_apertures: bool = False,
                joints: PartMeshes | None = None) -> dict[str, PartMeshes]:
    """``{"panel": ..., "wall": ..., "joint": ...}`` meshes of every part of ``fab`` (``joints``:
    the joints' meshes already built, e.g. the STL print meshes, used as given)."""
    p = fab.parts
    return {
        "panel": panel_meshes(p.panels),
        "wall": wall_meshes(p.plies),
        "joint": joint_meshes(fab, apertures=joint_apertures) if joints is None else joints,
    }
