"""gmsh surface meshing of planar polygon parts into one conforming quad or triangle mesh."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from ..arrays import readonly as _ro
from ..errors import InputError
from ..net.polymesh import PolyMesh
from ..validation import positive
from ..gmsh_session import gmsh_session

__all__ = ["SurfaceMesh", "mesh_parts", "part_frames", "point_load_nodes"]

log = logging.getLogger("hexfem")

# gmsh element type ids
_GMSH_TYPES = {"triangle": 2, "quad": 3, "triangle6": 9, "quad9": 10}


@dataclass(frozen=True, eq=False)
class SurfaceMesh:
    """A conforming surface mesh of the faces of a PolyMesh.

    Attributes
    ----------
    nodes : (P, 3)
        Node coordinates in m. Every PolyMesh vertex used by a face is a node.
    elements : (T, k)
        Node ids per element, counter-clockwise seen from the part normal
        (k = 4 quads, 3 triangles, 6 quadratic triangles in meshio/gmsh order).
    part : (T,)
        The face of the PolyMesh each element lies in.
    cell_type : str
        meshio cell type: 'quad', 'triangle' or 'triangle6'.
    vertex_node : (N,)
        The node of each PolyMesh vertex (-1 for vertices no face uses).
    mesh_size : float
        Target element size in m.
    time_s : float
        Wall-clock seconds spent in gmsh.
    structured : (F,) bool, optional
        Faces gridded as transfinite quads (:mod:`hexfem.fem.patches`); None when not recorded.
    """

    nodes: np.ndarray
    elements: np.ndarray
    part: np.ndarray
    cell_type: str
    vertex_node: np.ndarray
    mesh_size: float
    time_s: float = 0.0
    structured: np.ndarray | None = None

    @property
    def n_nodes(self) -> int:
        return int(len(self.nodes))

    @property
    def n_elements(self) -> int:
        return int(len(self.elements))


def part_frames(mesh: PolyMesh) -> np.ndarray:
    """(F, 3, 3) orthonormal frame of every face: rows e1, e2, e3 (e3 = unit face normal).

    e1 is the projection onto the face plane of the global axis least aligned with the
    normal (x for a horizontal panel, so that its local axes are x, y, z).
    """
    n = np.asarray(mesh.face_normals, dtype=float)
    bad = np.linalg.norm(n, axis=1) < 0.5
    if np.any(bad):
        raise InputError(f"face {int(np.argmax(bad))} is degenerate (zero area); cannot mesh it")
    axis = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    e1 = axis - np.sum(axis * n, axis=1, keepdims=True) * n
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(n, e1)
    return np.stack([e1, e2, n], axis=1)


def mesh_parts(
    mesh: PolyMesh,
    *,
    mesh_size: float,
    element: str = "quad",
    order: int = 1,
    verbosity: int = 0,
    size_field=None,
    structured: bool = True,
) -> SurfaceMesh:
    """Mesh every planar face of ``mesh`` with gmsh into one conforming surface mesh.

    Faces become plane surfaces bounded by lines shared between the faces that share a
    PolyMesh edge, so parts meeting along an edge (panels, walls) share their nodes there.

    Parameters
    ----------
    mesh : PolyMesh
        Planar polygons (not necessarily convex; holes are not supported).
    mesh_size : float
        Target element edge length in m.
    element : {'quad', 'triangle'}
        'quad': Frontal-Delaunay triangles recombined into quadrilaterals (blossom
        full-quad, every element a quad); 'triangle': Frontal-Delaunay triangles.
    order : {1, 2}
        Element order (2 only for triangles: 6-node triangles).
    size_field : callable, optional
        Local element size: ``size_field(xyz)`` maps (k, 3) points to (k,) sizes in m
        (e.g. :class:`hexfem.fem.adapt.SizeField`); the size used is the smaller of it and
        ``mesh_size``. Polygon edges get node counts from the integral of 1 / size along them
        (split where the size turns, each piece graded by a geometric progression);
        inside the faces gmsh follows the field through its size callback. An optional method
        ``size_field.face_bound(centre, radius)`` (a lower bound of the size within a ball)
        lets faces the field does not refine skip the callback. None: uniform ``mesh_size``.

    structured : bool
        Quads: grid the convex quadrilateral faces whose opposite sides get equal segment
        counts (and that the field does not refine inside) as transfinite quads
        (:func:`hexfem.fem.patches.structured_quads`): a rectangular plate, the walls of panel
        boxes between axes of equal counts. Their rows follow the counts of their sides, which
        stay shared with the faces around them. False: every face unstructured.

    Returns
    -------
    SurfaceMesh
    """
    h = _check_size(mesh_size)
    if element not in ("quad", "triangle"):
        raise InputError(f"element={element!r} is not allowed; use 'quad' or 'triangle'")
    if order not in (1, 2) or (element == "quad" and order != 1):
        raise InputError(f"order={order!r} is not allowed; use 1 (quad, triangle) or 2 (triangle)")
    if mesh.n_faces == 0:
        raise InputError("the mesh has no faces to analyse")
    lo, hi = mesh.bounding_box
    if h > 10 * float(np.max(hi - lo)):
        raise InputError(f"mesh_size={h!r} m is larger than the structure ({float(np.max(hi - lo)):.4g} m)")
    cell_type = {("quad", 1): "quad", ("triangle", 1): "triangle", ("triangle", 2): "triangle6"}[
        (element, order)
    ]
    t0 = time.perf_counter()
    _check_simple(mesh)
    used = np.unique(mesh.face_indices)
    edges = mesh.edges
    he = mesh.halfedges
    hee = mesh.halfedge_edge
    signed = np.where(edges[hee, 0] == he[:, 0], 1, -1) * (hee + 1)

    refined = None if size_field is None else _refined_faces(mesh, size_field, h)
    if size_field is not None:
        # each edge in pieces over which the size is monotone, each graded by a progression
        pieces = _graded_segments(mesh, size_field, h, even=element == "quad")
        nseg = np.array([sum(n for _, n, _ in p) for p in pieces], dtype=np.int64)
        uniform = np.array([len(p) == 1 and p[0][2] == 1.0 for p in pieces])
    else:
        # blossom full-quad needs an even number of segments on every curve of an
        # unstructured surface: every edge gets an even number of segments of length <= h
        # (a length within round-off of a multiple of the size keeps that multiple: equal edges
        # such as the 0.1 m axes of panel boxes get equal counts, as structured walls need)
        half = np.maximum(1, np.ceil(mesh.edge_lengths / (2 * h) - 1e-9)).astype(np.int64)
        nseg = 2 * half if element == "quad" else np.maximum(1, np.ceil(mesh.edge_lengths / h - 1e-9)).astype(np.int64)
        uniform = np.ones(len(edges), dtype=bool)
    gridded = np.zeros(mesh.n_faces, dtype=bool)
    if structured and element == "quad":
        from .patches import structured_quads

        gridded, matched = structured_quads(mesh, nseg, uniform, refined)
        if size_field is not None:
            for e in np.flatnonzero(matched != nseg):
                pieces[e] = [(0.0, int(matched[e]), 1.0)]
        nseg = matched

    with gmsh_session(verbosity=verbosity) as gmsh:
        geo = gmsh.model.geo
        for i in used:
            x, y, z = mesh.vertices[i]
            geo.addPoint(float(x), float(y), float(z), h, int(i) + 1)
        if size_field is not None:
            a_pt, b_pt = mesh.vertices[edges[:, 0]], mesh.vertices[edges[:, 1]]
            point_tag, line_tag = mesh.n_vertices, 0
            curves = []
            for e, plist in enumerate(pieces):
                ends = [int(edges[e, 0]) + 1]
                for t, _, _ in plist[1:]:
                    point_tag += 1
                    x, y, z = a_pt[e] + t * (b_pt[e] - a_pt[e])
                    geo.addPoint(float(x), float(y), float(z), h, point_tag)
                    ends.append(point_tag)
                ends.append(int(edges[e, 1]) + 1)
                tags = []
                for k, (_, ns, q) in enumerate(plist):
                    line_tag += 1
                    geo.addLine(ends[k], ends[k + 1], line_tag)
                    geo.mesh.setTransfiniteCurve(line_tag, int(ns) + 1, "Progression", float(q))
                    tags.append(line_tag)
                curves.append(tags)
        else:
            for e, (a, b) in enumerate(edges):
                geo.addLine(int(a) + 1, int(b) + 1, e + 1)
            curves = [[e + 1] for e in range(len(edges))]
            if element == "quad":
                for e, ns in enumerate(nseg):
                    geo.mesh.setTransfiniteCurve(e + 1, int(ns) + 1)
        for f in range(mesh.n_faces):
            loop = []
            for sg in signed[mesh.face_offsets[f] : mesh.face_offsets[f + 1]]:
                tags = curves[abs(int(sg)) - 1]
                loop += tags if sg > 0 else [-t for t in reversed(tags)]
            geo.addCurveLoop(loop, f + 1)
            geo.addPlaneSurface([f + 1], f + 1)
            if gridded[f]:
                corners = mesh.face_indices[mesh.face_offsets[f] : mesh.face_offsets[f + 1]]
                geo.mesh.setTransfiniteSurface(f + 1, "Left", [int(v) + 1 for v in corners])
                geo.mesh.setRecombine(2, f + 1)
        geo.synchronize()
        opt = gmsh.option.setNumber
        opt("Mesh.MeshSizeMax", h)
        opt("Mesh.MeshSizeFromCurvature", 0)
        opt("Mesh.Algorithm", 6)  # Frontal-Delaunay
        if element == "quad":
            opt("Mesh.RecombineAll", 1)
            opt("Mesh.RecombinationAlgorithm", 3)  # blossom full-quad
        opt("Mesh.ElementOrder", order)
        opt("Mesh.SecondOrderLinear", 1)  # mid-edge nodes on the straight edges
        if size_field is not None:
            gmsh.model.mesh.setSizeCallback(_size_callback(mesh, size_field, h, refined))
        try:
            gmsh.model.mesh.generate(2)
        except Exception as exc:  # gmsh raises bare Exception
            raise InputError(f"gmsh could not mesh the parts with mesh_size={h} m: {exc}") from None
        tags, coords, _ = gmsh.model.mesh.getNodes()
        coords = coords.reshape(-1, 3)
        # the node of every polygon corner by its gmsh point (corners may coincide: the screwed
        # joints' wall ends have one axis each, at the same place)
        point_node = np.array([gmsh.model.mesh.getNodes(0, int(i) + 1)[0][0] for i in used], dtype=np.int64)
        want = _GMSH_TYPES[cell_type]
        k = {"quad": 4, "triangle": 3, "triangle6": 6}[cell_type]
        blocks, parts = [], []
        for f in range(mesh.n_faces):
            types, _, enodes = gmsh.model.mesh.getElements(2, f + 1)
            for typ, nodes in zip(types, enodes):
                if typ != want:
                    name = gmsh.model.mesh.getElementProperties(typ)[0]
                    raise InputError(f"gmsh produced {name!r} elements on face {f}; expected {cell_type}")
                conn = np.asarray(nodes, dtype=np.int64).reshape(-1, k)
                blocks.append(conn)
                parts.append(np.full(len(conn), f, dtype=np.int64))
            if len(types) == 0:
                raise InputError(f"gmsh produced no elements on face {f} (degenerate or self-intersecting?)")
    conn = np.concatenate(blocks)
    part = np.concatenate(parts)
    # compact node numbering over the nodes elements use
    lookup = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    lookup[tags.astype(np.int64)] = np.arange(len(tags))
    conn = lookup[conn]
    used_nodes, conn = np.unique(conn.ravel(), return_inverse=True)
    conn = conn.reshape(-1, k)
    nodes = coords[used_nodes]
    # PolyMesh vertex -> node: gmsh point i+1 carries exactly the vertex coordinates
    vertex_node = np.full(mesh.n_vertices, -1, dtype=np.int64)
    idx = np.searchsorted(used_nodes, lookup[point_node])
    vertex_node[used] = idx
    d = np.linalg.norm(nodes[idx] - mesh.vertices[used], axis=1)
    scale = float(np.max(hi - lo)) or 1.0
    if np.any(d > 1e-9 * scale):
        raise InputError("gmsh moved a polygon corner; the faces may be non-planar or overlapping")
    conn = _orient(nodes, conn, part, part_frames(mesh), cell_type)
    elapsed = time.perf_counter() - t0
    log.info("meshed %d faces (%d structured): %d %s elements, %d nodes (h = %.3g m, %.2f s)",
             mesh.n_faces, int(gridded.sum()), len(conn), cell_type, len(nodes), h, elapsed)
    return SurfaceMesh(
        nodes=_ro(nodes), elements=_ro(conn), part=_ro(part), cell_type=cell_type,
        vertex_node=_ro(vertex_node), mesh_size=h, time_s=elapsed, structured=_ro(gridded),
    )


def _graded_segments(mesh: PolyMesh, size_field, h: float, *, even: bool, samples: int = 33) -> list:
    """Pieces of every edge with their segment counts and progression ratios.

    The size along each edge is sampled; the edge is split where the sampled size turns
    markedly (:func:`_turns`: an edge between two refined corners, or with a seed beside its
    middle), so that a geometric progression over each piece follows it (a single
    progression over an edge refined at both ends spaced it uniformly at its mean size, 7.7
    times the size asked at the ends on the unit square with 5 mm seeds at two corners); the
    progression starts at the size asked at the piece's fine end (:func:`_progression`).
    Each piece gets the segments of the integral of 1 / size over it (an even number when
    ``even``: blossom full-quad needs an even count on every surface's boundary).

    Returns
    -------
    list
        Per edge, a list of ``(t_start, segments, ratio)`` for its pieces in order along the
        edge (``t_start`` in [0, 1) from its first vertex; ratio 1: uniform spacing).
    """
    a = mesh.vertices[mesh.edges[:, 0]]
    b = mesh.vertices[mesh.edges[:, 1]]
    s = np.linspace(0.0, 1.0, samples)
    pts = a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]
    size = np.minimum(np.asarray(size_field(pts.reshape(-1, 3)), dtype=float).reshape(len(a), samples), h)
    if not np.all(np.isfinite(size)) or np.any(size <= 0):
        raise InputError("size_field returned a size that is not a positive number")
    length = mesh.edge_lengths
    out = []
    for e in range(len(a)):
        z = size[e]
        cuts = sorted(_turns(z, 0, samples - 1))
        bounds = [0, *cuts, samples - 1]
        pieces = []
        for i0, i1 in zip(bounds[:-1], bounds[1:]):
            inv = 1.0 / z[i0 : i1 + 1]
            count = length[e] * np.sum(0.5 * (inv[1:] + inv[:-1])) / (samples - 1)
            n = max(1, int(np.ceil(count - 1e-9)))
            if even:
                n = 2 * max(1, int(np.ceil(n / 2)))
            piece = length[e] * (s[i1] - s[i0])
            if even:
                # blossom full-quad meshes every curve with half its nodes (ratio q^2) and then
                # splits each segment in two: the first half-count segment is twice the size
                q = np.sqrt(_progression(piece, n // 2, 2.0 * min(z[i0], z[i1])))
            else:
                q = _progression(piece, n, min(z[i0], z[i1]))
            pieces.append((float(s[i0]), n, q if z[i1] >= z[i0] else 1.0 / q))
        out.append(pieces)
    return out


def _progression(length: float, n: int, small: float) -> float:
    """Ratio q >= 1 of n segments over ``length`` whose smallest (first) one is ``small``.

    Solves small (q^n - 1) / (q - 1) = length by bisection, so that the fine end of a piece
    gets the size asked there exactly and the rounding of the segment count goes to the
    coarse end; 1 (uniform, finer than asked) when n segments of ``small`` already exceed it.
    """
    target = length / small
    if n < 2 or target <= n:
        return 1.0
    lo, hi = 1.0, target ** (1.0 / (n - 1))
    for _ in range(60):
        q = 0.5 * (lo + hi)
        if (q**n - 1.0) / (q - 1.0) < target:
            lo = q
        else:
            hi = q
    return 0.5 * (lo + hi)


def _turns(z: np.ndarray, i0: int, i1: int, *, grow: float = 1.25) -> list:
    """Sample indices in (i0, i1) where the sampled size ``z`` turns markedly.

    Split at the largest interior size when it exceeds both ends by ``grow`` (an edge refined
    at both ends), else at the smallest when both ends exceed it by ``grow`` (a seed beside the
    middle), and recurse; milder wiggles (seeds spread along the edge) are left to the
    progression.
    """
    if i1 - i0 < 2:
        return []
    inner = z[i0 + 1 : i1]
    j = int(np.argmax(inner))
    run = np.flatnonzero(inner[j:] < inner[j] * (1 - 1e-9))
    j += (run[0] if run.size else len(inner) - j) // 2  # the middle of a plateau (the size cap)
    if inner[j] <= grow * max(z[i0], z[i1]):
        j = int(np.argmin(inner))
        if inner[j] * grow >= min(z[i0], z[i1]):
            return []
    k = i0 + 1 + j
    return [*_turns(z, i0, k, grow=grow), k, *_turns(z, k, i1, grow=grow)]


def _refined_faces(mesh: PolyMesh, size_field, h: float) -> np.ndarray:
    """(F,) faces where ``size_field`` may ask for less than ``h`` (all without ``face_bound``)."""
    bound = getattr(size_field, "face_bound", None)
    if bound is None:
        return np.ones(mesh.n_faces, dtype=bool)
    c, r = _face_balls(mesh)
    return np.asarray(bound(c, r), dtype=float) < h


def _size_callback(mesh: PolyMesh, size_field, h: float, refined_faces: np.ndarray):
    """gmsh size callback: the field inside faces it refines, gmsh's own size elsewhere.

    With ``size_field.local_evaluators`` (:meth:`hexfem.fem.adapt.SizeField.local_evaluators`)
    each refined face evaluates only the seeds that can matter inside it, in plain Python; the
    whole field otherwise (and for points gmsh asks about on curves and corners).
    """
    refined = [True] + [bool(v) for v in refined_faces]
    point = np.zeros((1, 3))
    local = [None] * (mesh.n_faces + 1)
    make = getattr(size_field, "local_evaluators", None)
    faces = np.flatnonzero(refined_faces)
    if make is not None and faces.size:
        c, r = _face_balls(mesh)
        for f, ev in zip(faces, make(c[faces], r[faces] * (1.0 + 1e-9) + 1e-12)):
            local[f + 1] = ev
    n_faces = mesh.n_faces

    def callback(dim, tag, x, y, z, lc):
        # lc: what gmsh would use (h, or finer near finely divided edges)
        if dim == 2 and 0 < tag <= n_faces:
            if not refined[tag]:
                return lc
            ev = local[tag]
            if ev is not None:
                v = ev(x, y, z)
                return v if v < lc and v < h else min(lc, h)
        point[0] = (x, y, z)
        return float(min(lc, h, size_field(point)[0]))

    return callback


def _face_balls(mesh: PolyMesh) -> tuple[np.ndarray, np.ndarray]:
    """(F, 3) centroids and (F,) largest corner distance of the faces: a ball holding each face."""
    c = mesh.face_centroids
    f = np.repeat(np.arange(mesh.n_faces), mesh.face_sizes)
    r = np.zeros(mesh.n_faces)
    np.maximum.at(r, f, np.linalg.norm(mesh.vertices[mesh.face_indices] - c[f], axis=1))
    return c, r


def _orient(nodes, conn, part, frames, cell_type):
    """Flip elements whose corner order is clockwise seen from their part normal."""
    c = nodes[conn[:, :3]]
    n = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    flip = np.einsum("ij,ij->i", n, frames[part, 2]) < 0
    if np.any(flip):
        conn = conn.copy()
        if cell_type == "quad":
            conn[flip] = conn[flip][:, [0, 3, 2, 1]]
        elif cell_type == "triangle":
            conn[flip] = conn[flip][:, [0, 2, 1]]
        else:  # triangle6: corners 0 1 2, mid-edges 01 12 20
            conn[flip] = conn[flip][:, [0, 2, 1, 5, 4, 3]]
    return conn


def _check_simple(mesh: PolyMesh) -> None:
    """Refuse faces whose edges cross in their own plane (bow-ties): gmsh cannot mesh them.

    gmsh does not say so: it reports intersections in the 1D mesh, retries, and leaves that
    face and others empty (measured on the pavilion at n = 36 with 0.1 m walls: 18 walls whose
    two node axes cross within the wall height, 54 surfaces without elements).
    """
    from ..planarization.convexity import face_convexity

    bad = face_convexity(mesh).self_intersecting_faces
    if bad.size:
        ids = ", ".join(map(str, bad[:8])) + (", ..." if bad.size > 8 else "")
        raise InputError(
            f"{bad.size} face(s) self-intersect in their own plane (two of their edges cross: "
            f"faces {ids}); gmsh cannot mesh a bow-tie. For panel boxes these are walls whose node "
            "axes cross within the wall height (short edges under steep axes): give a lower "
            "wall_height or change the form there"
        )


def _check_size(value) -> float:
    return positive("mesh_size", value, hint="give a positive element size in m",
                    number_hint="give an element size in m")


def point_load_nodes(nodes: np.ndarray, corners: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(k,) the node each point load acts on: the nearest, if it lies within one element.

    ``corners`` (T, c) are the corner nodes of the mesh's elements, in order around each
    element (quads or triangles; no mid-side nodes). A point farther from its
    nearest node than the longest element side at that node is not on the structure: that
    is an error naming the point and the distance, never a load moved to the nearest node.
    """
    from scipy.spatial import cKDTree

    points = np.asarray(points, float).reshape(-1, 3)
    dist, near = cKDTree(nodes).query(points)
    corners = np.asarray(corners)
    side = np.linalg.norm(nodes[corners] - nodes[np.roll(corners, -1, axis=1)], axis=2)
    reach = np.zeros(len(nodes))
    np.maximum.at(reach, corners.ravel(), np.repeat(side.max(axis=1), corners.shape[1]))
    far = np.flatnonzero(dist > reach[near] * (1 + 1e-9))
    if far.size:
        k = far[0]
        raise InputError(
            f"point load {k} at {tuple(np.round(points[k], 4))} m is {dist[k]:.4g} m from the "
            f"structure's nearest node (elements there are {reach[near[k]]:.3g} m): "
            "put point loads on the structure"
        )
    return near
