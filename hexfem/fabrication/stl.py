"""Binary STL files and the joints' print meshes with their screw apertures."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..errors import InputError
from .joints import Joints
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .partmesh import PartMeshes
from .stage import Fabrication
from ..net.geometry import check_closed_surface
from ..units import MM

__all__ = ["write_stl", "read_stl", "joint_print_mesh", "cup_print_mesh", "write_joint_stls"]

log = logging.getLogger("hexfem")

_STL_DTYPE = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])


def write_stl(path: str | Path, points: np.ndarray, triangles: np.ndarray, *, name: str = "hexfem") -> None:
    """Write a binary STL of a triangle mesh (coordinates written as given)."""
    p = np.asarray(points, float)
    t = np.asarray(triangles, np.int64)
    tri = p[t]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(ln > 0, n / np.where(ln > 0, ln, 1), 0)
    rec = np.zeros(len(t), _STL_DTYPE)
    rec["normal"] = n
    rec["v"] = tri
    header = f"binary STL {name} (mm) written by hexfem".encode()[:80].ljust(80, b" ")
    with open(path, "wb") as fh:
        fh.write(header)
        fh.write(np.uint32(len(t)).tobytes())
        fh.write(rec.tobytes())


def read_stl(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a binary STL -> (unique points (P, 3), triangles (T, 3))."""
    data = Path(path).read_bytes()
    if len(data) < 84:
        raise InputError(f"{path}: too short for a binary STL")
    count = int(np.frombuffer(data[80:84], "<u4")[0])
    if len(data) != 84 + count * _STL_DTYPE.itemsize:
        raise InputError(f"{path}: size does not match its {count} triangles")
    rec = np.frombuffer(data[84:], _STL_DTYPE)
    v = rec["v"].reshape(-1, 3).astype(float)
    pts, inv = np.unique(v, axis=0, return_inverse=True)
    return pts, inv.reshape(-1, 3)


def joint_print_mesh(fab: Fabrication, j: int, *, segments: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Closed triangle mesh of the fabricated joint ``j`` with its screw apertures, in metres
    (:func:`cup_print_mesh` of ``fab.parts.joints``)."""
    return cup_print_mesh(fab.parts.joints, j, segments=segments)


def cup_print_mesh(joints: Joints, j: int, *, segments: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Closed, outward-oriented triangle mesh of joint ``j``'s cup with its screw apertures [m].

    Every fitted aperture (``Joints.bores``: its screw reaches a pilot hole) is a ``segments``-gon on the outer and the inner lateral face joined by a
    strip (the bore) along the screw's axis: a circle of the screw's diameter about the axis,
    an ellipse on the faces where the screw is inclined to them (up to
    :data:`hexfem.fabrication.joints.MAX_SCREW_INCLINATION_DEG`). Each lateral face, outer
    and inner, is triangulated as a polygon with holes (its triangle, its apertures' polygons)
    by ear clipping (mapbox earcut), which uses the given vertices only: every polygon edge
    is a mesh edge, so the faces meet the bores and their neighbours edge to edge and the
    mesh is closed whatever the ellipses' shape. Bores run so that each of their edges is
    traversed opposite to the face's, so the orientation is consistent by construction.
    """
    import mapbox_earcut

    pts, tri = joints.mesh(j)
    k = int(joints.sides[j])
    t_shell = joints.thickness
    A, P = pts[0], pts[1 : k + 1]
    h = joints.bores  # the fitted apertures (Joints.fitted)
    sel = np.flatnonzero(h.part == j)
    nl, face_of = joints.lateral_faces(j, h.center[sel])
    theta = 2 * np.pi * np.arange(segments) / segments
    nxt = np.roll(np.arange(segments), -1)
    points = [pts]
    n0 = len(pts)
    triangles = [tri[2 * k :]]  # the base ring from the closed cup (outer/inner laterals redone)
    for s in range(k):
        s1 = (s + 1) % k
        e1 = (P[s] - A) / np.linalg.norm(P[s] - A)
        e2 = np.cross(nl[s], e1)  # (e1, e2, nl) right-handed: counter-clockwise in (e1, e2) is outward
        rings_o, rings_i = [], []
        for hh in sel[face_of == s]:
            c, r, ax = h.center[hh], 0.5 * h.diameter[hh], h.axis[hh]
            # a circle about the axis (in e1's direction first), carried along the axis onto the
            # outer face, and t / cos further onto the inner face
            u1 = e1 - (e1 @ ax) * ax
            u1 /= np.linalg.norm(u1)
            circle = r * (np.cos(theta)[:, None] * u1 + np.sin(theta)[:, None] * np.cross(ax, u1))
            ring = c + circle - np.outer(circle @ nl[s] / (ax @ nl[s]), ax)
            io = n0 + np.arange(segments)
            ii = io + segments
            points += [ring, ring + t_shell / -(ax @ nl[s]) * ax]
            n0 += 2 * segments
            rings_o.append(io)
            rings_i.append(ii)
            # the rings run counter-clockwise about the axis, i.e. clockwise seen from outside
            # (ax . nl < 0): the outer face runs io[i] -> io[i+1], the inner face (seen from
            # inside) ii[i+1] -> ii[i]; the bore runs both the other way
            triangles.append(np.column_stack([io[nxt], io, ii]))
            triangles.append(np.column_stack([io[nxt], ii, ii[nxt]]))
        allp = np.concatenate(points)
        for corners, rings, outward in (([0, 1 + s, 1 + s1], rings_o, 1.0),
                                        ([k + 1, k + 2 + s, k + 2 + s1], rings_i, -1.0)):
            ids = np.concatenate([np.array(corners)] + rings)
            xy = np.column_stack([(allp[ids] - A) @ e1, (allp[ids] - A) @ e2])
            ends = np.cumsum([3] + [len(r) for r in rings]).astype(np.uint32)
            t = mapbox_earcut.triangulate_float64(xy, ends).astype(np.int64).reshape(-1, 3)
            u, v = xy[t[:, 1]] - xy[t[:, 0]], xy[t[:, 2]] - xy[t[:, 0]]
            ccw = (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]) * outward > 0
            t = np.where(ccw[:, None], t, t[:, ::-1])
            triangles.append(ids[t])
    return np.concatenate(points), np.concatenate(triangles)


def write_joint_stls(fab: Fabrication, directory: str | Path, *, apertures: bool = True,
                     segments: int = 24, meshes: "PartMeshes | None" = None) -> tuple[list[Path], list[dict]]:
    """One binary STL per joint (millimetres, apex at the origin) in ``directory/joints``.

    ``meshes``: the joints' meshes already built
    (:func:`hexfem.fabrication.partmesh.joint_meshes` with ``apertures``), else built here.
    Returns the paths and the watertightness check of every mesh (volume in m³).
    """
    from .partmesh import joint_meshes

    jdir = Path(directory) / "joints"
    jdir.mkdir(parents=True, exist_ok=True)
    jo = fab.parts.joints
    if meshes is None:
        meshes = joint_meshes(fab, apertures=apertures, segments=segments)
    elif meshes.count != jo.count:
        raise InputError(f"meshes holds {meshes.count} parts; the fabrication has {jo.count} joints")
    files, checks = [], []
    for j in range(jo.count):
        xyz, tri = meshes.mesh(j)
        chk = check_closed_surface(xyz, tri)
        if chk["volume"] < 0:
            tri = tri[:, ::-1]
            chk = check_closed_surface(xyz, tri)
        chk["vertex"] = int(jo.vertex[j])
        checks.append(chk)
        path = jdir / f"joint_v{int(jo.vertex[j]):04d}.stl"
        write_stl(path, (xyz - xyz[0]) * MM, tri, name=f"joint at vertex {int(jo.vertex[j])}")
        files.append(path)
    bad = [c["vertex"] for c in checks if not c["watertight"]]
    if bad:
        log.warning("joint STL not watertight at vertices %s", bad[:10])
    return files, checks

