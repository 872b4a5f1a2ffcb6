"""Binary STL files and the joints' print meshes with their screw apertures."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..errors import InputError
from .stage import Fabrication
from ..net.geometry import check_closed_surface
from ..units import MM

__all__ = ["write_stl", "read_stl", "joint_print_mesh", "write_joint_stls"]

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
    """Closed triangle mesh of joint ``j`` with its screw apertures, in metres.

    Every aperture is a ``segments``-gon on the outer and the inner lateral face joined by a
    strip (the bore) along the screw's axis: a circle of the screw's diameter about the axis,
    an ellipse on the faces where the screw is inclined to them. Each lateral face is triangulated by Delaunay of its three corners and
    its aperture polygons (the polygon edges are Delaunay edges since no other point lies
    near them), dropping the triangles inside an aperture; faces share only their corners, so
    the mesh is closed. Triangles are oriented outwards.
    """
    from scipy.spatial import Delaunay

    jo = fab.parts.joints
    pts, tri = jo.mesh(j)
    k = int(jo.sides[j])
    t_shell = jo.thickness
    A, P = pts[0], pts[1 : k + 1]
    h = jo.holes
    sel = np.flatnonzero(h.part == j)
    nl, face_of = jo.lateral_faces(j, h.center[sel])
    theta = 2 * np.pi * np.arange(segments) / segments
    points = [pts]
    n0 = len(pts)
    triangles = [tri[2 * k :]]  # the base ring from the closed cup (outer/inner laterals redone)
    for s in range(k):
        s1 = (s + 1) % k
        e1 = (P[s] - A) / np.linalg.norm(P[s] - A)
        e2 = np.cross(nl[s], e1)
        hs = sel[face_of == s]
        rings_o, rings_i = [], []
        for hh in hs:
            c, r, ax = h.center[hh], 0.5 * h.diameter[hh], h.axis[hh]
            # a circle about the axis (in e1's direction first), carried along the axis onto the
            # outer face, and t / cos further onto the inner face
            u1 = e1 - (e1 @ ax) * ax
            u1 /= np.linalg.norm(u1)
            u2 = np.cross(ax, u1)
            circle = r * (np.cos(theta)[:, None] * u1 + np.sin(theta)[:, None] * u2)
            ring = c + circle - np.outer(circle @ nl[s] / (ax @ nl[s]), ax)
            io = n0 + np.arange(segments)
            ii = io + segments
            points += [ring, ring + t_shell / -(ax @ nl[s]) * ax]
            n0 += 2 * segments
            rings_o.append(io)
            rings_i.append(ii)
            # bore: strip between the two polygons, normals towards the axis
            m1 = np.roll(np.arange(segments), -1)
            triangles.append(np.column_stack([io, io[m1], ii[m1]]))
            triangles.append(np.column_stack([io, ii[m1], ii]))
        allp = np.concatenate(points)
        for corners, rings, normal in (([0, 1 + s, 1 + s1], rings_o, nl[s]), ([k + 1, k + 2 + s, k + 2 + s1], rings_i, -nl[s])):
            ids = np.concatenate([np.array(corners)] + rings) if rings else np.array(corners)
            xy = np.column_stack([(allp[ids] - A) @ e1, (allp[ids] - A) @ e2])
            if len(ids) == 3:
                t = np.array([[0, 1, 2]])
            else:
                t = Delaunay(xy).simplices
                cen = xy[t].mean(axis=1)
                keep = np.ones(len(t), bool)
                # a triangle is inside a bore where its centroid is closer to the screw's axis than
                # the polygon's inner radius (the centroid put back into the face's plane)
                depth = 0.0 if normal is nl[s] else t_shell
                cen3 = A + cen[:, :1] * e1 + cen[:, 1:] * e2 - depth * nl[s]
                for hh in hs:
                    rel = cen3 - h.center[hh]
                    off = np.linalg.norm(rel - np.outer(rel @ h.axis[hh], h.axis[hh]), axis=1)
                    keep &= off > 0.5 * h.diameter[hh] * np.cos(np.pi / segments)
                t = t[keep]
            t = ids[t]
            nrm = np.cross(allp[t[:, 1]] - allp[t[:, 0]], allp[t[:, 2]] - allp[t[:, 0]])
            flip = nrm @ normal < 0
            t[flip] = t[flip][:, ::-1]
            triangles.append(t)
    allp = np.concatenate(points)
    out = np.concatenate(triangles)
    # the bores run counter-clockwise around the outward face normal, so they point into the
    # hole; should a face disagree anyway, re-orient from neighbour to neighbour
    he = np.concatenate([out[:, [0, 1]], out[:, [1, 2]], out[:, [2, 0]]])
    if np.unique(he, axis=0).shape[0] != he.shape[0]:
        out = _orient_consistently(out)
    return allp, out


def _orient_consistently(tri: np.ndarray) -> np.ndarray:
    """Flip triangles so that every edge is run once each way (breadth-first over neighbours)."""
    tri = tri.copy()
    n = len(tri)
    edges = {}
    for t in range(n):
        for a, b in ((0, 1), (1, 2), (2, 0)):
            key = tuple(sorted((int(tri[t, a]), int(tri[t, b]))))
            edges.setdefault(key, []).append(t)
    seen = np.zeros(n, bool)
    for seed in range(n):
        if seen[seed]:
            continue
        seen[seed] = True
        stack = [seed]
        while stack:
            t = stack.pop()
            for a, b in ((0, 1), (1, 2), (2, 0)):
                u, v = int(tri[t, a]), int(tri[t, b])
                for o in edges[tuple(sorted((u, v)))]:
                    if o == t or seen[o]:
                        continue
                    # o must run the edge v -> u
                    ro = [int(x) for x in tri[o]]
                    i = ro.index(u)
                    if ro[(i + 1) % 3] == v:
                        tri[o] = tri[o][::-1]
                    seen[o] = True
                    stack.append(o)
    return tri


def write_joint_stls(fab: Fabrication, directory: str | Path, *, apertures: bool = True,
                     segments: int = 24) -> tuple[list[Path], list[dict]]:
    """One binary STL per joint (millimetres, apex at the origin) in ``directory/joints``.

    Returns the paths and the watertightness check of every mesh (volume in m³).
    """
    jdir = Path(directory) / "joints"
    jdir.mkdir(parents=True, exist_ok=True)
    jo = fab.parts.joints
    files, checks = [], []
    for j in range(jo.count):
        if apertures:
            xyz, tri = joint_print_mesh(fab, j, segments=segments)
        else:
            xyz, tri = jo.mesh(j)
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

