"""Thin-solid meshes of planar parts: gmsh mid-surface triangles, extruded into tetrahedra."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..net.polymesh import PolyMesh
from ..gmsh_session import gmsh_session

__all__ = [
    "MidSurface",
    "Junctions",
    "ThinSolidMesh",
    "mesh_mid_surface",
    "part_signs",
    "part_normals",
    "junction_edges",
    "split_junctions",
    "extrude_mid_surface",
    "thin_solid_mesh",
]

log = logging.getLogger("hexfem")


@dataclass(frozen=True, eq=False)
class MidSurface:
    """A conforming triangle mesh of the mid-surfaces of planar parts.

    Attributes
    ----------
    points : (N, 3)
        Node coordinates in m.
    triangles : (T, 3)
        Node ids, counter-clockwise about the normal of the part they belong to.
    part : (T,)
        Face of the source PolyMesh that every triangle lies in.
    vertex_node : (V,)
        Node id of every PolyMesh vertex (-1 for vertices used by no face).
    edge_pairs : (k, 2)
        Sorted node pairs of the triangle sides that lie on PolyMesh edges.
    edge_of_pair : (k,)
        The PolyMesh edge of each of those pairs.
    """

    points: np.ndarray
    triangles: np.ndarray
    part: np.ndarray
    vertex_node: np.ndarray
    edge_pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    edge_of_pair: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


@dataclass(frozen=True, eq=False)
class Junctions:
    """Where the mid-surface was split at edges joining three or more parts.

    At such an edge two parts (the master pair: panels first, then the most nearly coplanar)
    keep sharing nodes and are mitred; every other part gets its own copies of the nodes and
    is tied to the solid of the parts it meets (see :mod:`hexfem.fem.solid`).

    Attributes
    ----------
    origin : (N,)
        Node of the unsplit mid-surface that every node copies.
    slave : (N,) bool
        Copies that follow another copy of the same point (not its root copy).
    master_faces : (N, F) sparse bool
        For a slave copy, the faces of the root copy it is tied to.
    master_pair : dict
        PolyMesh edge -> (face, face) kept together at every junction edge (None: no pair).
    """

    origin: np.ndarray
    slave: np.ndarray
    master_faces: sp.csr_matrix
    master_pair: dict


@dataclass(frozen=True, eq=False)
class ThinSolidMesh:
    """Linear tetrahedra filling the plates, ``layers`` prisms through every thickness.

    Node ``k * N + i`` is mid-surface node ``i`` moved by ``(k / layers - 1/2) * offset[i]``.

    Attributes
    ----------
    mid : MidSurface
    layers : int
    points : ((layers + 1) N, 3)
    tets : (3 T layers, 4)
        Positively oriented.
    tet_part, tet_column, tet_layer : (3 T layers,)
        Source face, mid-surface triangle and layer of every tetrahedron.
    node_mid : ((layers + 1) N,)
        Mid-surface node under every node.
    node_zeta : ((layers + 1) N,)
        Position through the thickness, -1/2 (bottom) .. +1/2 (top).
    normals : (N, 3)
        Unit nodal normals of the mid-surface (averaged over the parts at a node).
    junctions : Junctions or None
        Set when the mid-surface was split at edges joining three or more parts.
    offset : (N, 3)
        Full-thickness offset vector of every mid-surface node: ``t n`` inside a part; at a
        fold, the mitre vector that keeps the distance to both parts' faces at t / 2.
    """

    mid: MidSurface
    layers: int
    points: np.ndarray
    tets: np.ndarray
    tet_part: np.ndarray
    tet_column: np.ndarray
    tet_layer: np.ndarray
    node_mid: np.ndarray
    node_zeta: np.ndarray
    normals: np.ndarray
    offset: np.ndarray
    junctions: "Junctions | None" = None


def gmsh_triangles(gmsh, faces, *, where: str | None = None):
    """The nodes and the triangles of surfaces ``f + 1`` for ``f`` in ``faces`` of a meshed model.

    Returns ``(points (N, 3), index (max tag + 1,) gmsh node tag -> row of points, triangles,
    part)``: per face, its (T_f, 3) triangles as rows of points and (T_f,) the face. Raises
    InputError naming ``where`` (default "on face f") for any other element type.
    """
    tags, coords, _ = gmsh.model.mesh.getNodes()
    tags = np.asarray(tags, dtype=np.int64)
    index = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    index[tags] = np.arange(tags.size)
    points = np.asarray(coords, dtype=float).reshape(-1, 3)
    tris, part = [], []
    for f in faces:
        types, _, nodes = gmsh.model.mesh.getElements(2, int(f) + 1)
        for t, n in zip(types, nodes):
            if t != 2:
                raise InputError(f"gmsh returned element type {t} {where or f'on face {f}'}; expected triangles")
            tri = index[np.asarray(n, dtype=np.int64).reshape(-1, 3)]
            tris.append(tri)
            part.append(np.full(len(tri), f, dtype=np.int64))
    return points, index, tris, part


def mesh_mid_surface(mesh: PolyMesh, *, mesh_size: float, faces: np.ndarray | None = None) -> MidSurface:
    """Triangulate planar faces with gmsh; faces sharing an edge share its nodes.

    Parameters
    ----------
    mesh : PolyMesh
        Planar polygons.
    mesh_size : float
        Target triangle edge length in m.
    faces : (k,) int, optional
        The faces to mesh (default all).
    """
    if not np.isfinite(mesh_size) or mesh_size <= 0:
        raise InputError(f"mesh_size must be a positive length in m, got {mesh_size!r}")
    faces = np.arange(mesh.n_faces) if faces is None else np.asarray(faces, dtype=np.int64)
    he = mesh.halfedges
    he_face = mesh.halfedge_face
    he_edge = mesh.halfedge_edge
    keep = np.isin(he_face, faces)
    used_edges = np.unique(he_edge[keep])
    used_vertices = np.unique(mesh.edges[used_edges])
    extent = float(np.ptp(mesh.vertices[used_vertices], axis=0).max()) if used_vertices.size else 0.0
    if extent / mesh_size > 1e4:
        raise InputError(
            f"mesh_size={mesh_size!r} m is too small for a structure {extent:.4g} m across "
            "(more than 10^4 elements per side)"
        )
    with gmsh_session() as gmsh:
        geo = gmsh.model.geo
        for v in used_vertices:
            x, y, z = mesh.vertices[v]
            geo.addPoint(float(x), float(y), float(z), mesh_size, int(v) + 1)
        for e in used_edges:
            a, b = mesh.edges[e]
            geo.addLine(int(a) + 1, int(b) + 1, int(e) + 1)
        start = mesh.edges[he_edge, 0] == he[:, 0]
        signed = np.where(start, he_edge + 1, -(he_edge + 1))
        for f in faces:
            lo, hi = mesh.face_offsets[f], mesh.face_offsets[f + 1]
            loop = geo.addCurveLoop([int(s) for s in signed[lo:hi]], int(f) + 1)
            geo.addPlaneSurface([loop], int(f) + 1)
        geo.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", mesh_size)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 1)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        gmsh.model.mesh.generate(2)
        points, index, tris, part = gmsh_triangles(gmsh, faces)
        vertex_node = np.full(mesh.n_vertices, -1, dtype=np.int64)
        for v in used_vertices:
            n = gmsh.model.mesh.getNodes(0, int(v) + 1)[0]
            vertex_node[v] = index[int(n[0])]
        pairs, pair_edge = [], []
        for e in used_edges:
            n, c, _ = gmsh.model.mesh.getNodes(1, int(e) + 1, includeBoundary=True)
            ids = index[np.asarray(n, dtype=np.int64)]
            a, b = mesh.vertices[mesh.edges[e]]
            t = (np.asarray(c, float).reshape(-1, 3) - a) @ (b - a)
            ids = ids[np.argsort(t)]
            pairs.append(np.sort(np.stack([ids[:-1], ids[1:]], axis=1), axis=1))
            pair_edge.append(np.full(len(ids) - 1, e, dtype=np.int64))
    triangles = np.concatenate(tris) if tris else np.zeros((0, 3), dtype=np.int64)
    part = np.concatenate(part) if part else np.zeros(0, dtype=np.int64)
    # drop unused nodes, orient every triangle along its part's normal
    used = np.unique(triangles)
    renum = np.full(len(points), -1, dtype=np.int64)
    renum[used] = np.arange(used.size)
    points, triangles = points[used], renum[triangles]
    vertex_node = np.where(vertex_node >= 0, renum[np.maximum(vertex_node, 0)], -1)
    edge_pairs = np.sort(renum[np.concatenate(pairs)], axis=1) if pairs else np.zeros((0, 2), dtype=np.int64)
    edge_of_pair = np.concatenate(pair_edge) if pair_edge else np.zeros(0, dtype=np.int64)
    p = points[triangles]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    flip = np.einsum("ij,ij->i", n, mesh.face_normals[part]) < 0
    triangles[flip] = triangles[flip][:, [0, 2, 1]]
    log.info("mid-surface: %d nodes, %d triangles on %d faces", len(points), len(triangles), len(faces))
    return MidSurface(points, triangles, part, vertex_node, edge_pairs, edge_of_pair)


def _edge_incidence(mesh: PolyMesh):
    """Half-edges sorted by edge: (edge, face, +1 if the half-edge runs like the edge)."""
    he = mesh.halfedges
    e = mesh.halfedge_edge
    direction = np.where(mesh.edges[e, 0] == he[:, 0], 1, -1)
    order = np.argsort(e, kind="stable")
    return e[order], mesh.halfedge_face[order], direction[order]


def part_signs(mesh: PolyMesh, kind: np.ndarray) -> np.ndarray:
    """(F,) +1 / -1: the orientation of every part for the extrusion.

    Panels keep theirs (pressure acts against it). A wall's thickness is symmetric about its
    face, so it is turned to run against the first panel it shares an edge with, as in an
    oriented surface; parts oriented alike across an edge are mitred correctly (the mitre
    joins the outer corner of the fold to the inner one).
    """
    kind = np.asarray(kind)
    sign = np.ones(mesh.n_faces)
    e, f, d = _edge_incidence(mesh)
    same = np.flatnonzero(e[1:] == e[:-1])
    i, j = np.concatenate([same, same + 1]), np.concatenate([same + 1, same])
    wp = (kind[f[i]] != 0) & (kind[f[j]] == 0)
    i, j = i[wp], j[wp]
    if i.size:
        wall, first = np.unique(f[i], return_index=True)
        sign[wall] = np.where(d[i[first]] == d[j[first]], -1.0, 1.0)
    return sign


def part_normals(mesh: PolyMesh, kind: np.ndarray) -> np.ndarray:
    """(F, 3) face normals times :func:`part_signs`."""
    return mesh.face_normals * part_signs(mesh, kind)[:, None]


def junction_edges(mesh: PolyMesh, kind: np.ndarray) -> dict:
    """Edges where the parts do not all share nodes: edge -> master pair (or None).

    Two parts are mitred together at an edge only when they are of the same kind (panel-panel
    or wall-wall) and oriented alike across it (the edge runs opposite ways in them, after
    :func:`part_signs`). Panels and walls are always tied, never mitred: a mitred 90 degree
    corner adds a block of material the mid-surface model (and the shell) does not have
    (a walled tray came out 1.3 % and a walled dome 8 % stiffer than with ties, which match
    the shell model). An edge of three or more faces keeps one such pair, with the most
    panels, then the largest n_a . n_b; other edges keep none. Unlike-oriented panels are an
    input error.
    """
    kind = np.asarray(kind)
    sign = part_signs(mesh, kind)
    nf = mesh.face_normals * sign[:, None]
    e, f, d = _edge_incidence(mesh)
    d = d * sign[f]
    first = np.flatnonzero(np.r_[True, e[1:] != e[:-1]])
    size = np.diff(np.r_[first, len(e)])
    out = {}
    two = first[size == 2]
    mixed = two[kind[f[two]] != kind[f[two + 1]]]
    for k in mixed:  # panel-wall: always tied
        out[int(e[k])] = None
    two = two[kind[f[two]] == kind[f[two + 1]]]
    bad = two[d[two] == d[two + 1]]
    for k in bad:
        a, b = int(f[k]), int(f[k + 1])
        if kind[a] == 0 and kind[b] == 0:
            raise InputError(
                f"panels {a} and {b} are oriented against each other across edge "
                f"{mesh.edges[e[k]].tolist()}; orient the faces consistently (pressure acts "
                "against the panel normal)"
            )
        out[int(e[k])] = None
    for k in first[size > 2]:
        faces, dirs = f[k : k + size[first == k][0]], d[k : k + size[first == k][0]]
        best, key = None, None
        for i in range(len(faces)):
            for j in range(i + 1, len(faces)):
                a, b = int(faces[i]), int(faces[j])
                if dirs[i] == dirs[j] or kind[a] != kind[b]:
                    continue
                kk = (int(kind[a] == 0) + int(kind[b] == 0), float(nf[a] @ nf[b]), -a, -b)
                if key is None or kk > key:
                    best, key = (a, b), kk
        out[int(e[k])] = best
    return out


def split_junctions(mid: MidSurface, mesh: PolyMesh, kind: np.ndarray) -> tuple[MidSurface, Junctions]:
    """Duplicate mid-surface nodes so that only the master pair stays joined at junctions.

    Triangle corners are joined through every triangle side shared by two triangles of
    joined parts (inside a face, at a two-part fold, or the master pair of a junction); each
    connected set of corners becomes one node. The copy of a point holding the most panels
    (then the most parts) is its root; the others are slaves.
    """
    kind = np.asarray(kind)
    pairs = junction_edges(mesh, kind)
    tri = mid.triangles
    n_tri, n_nodes = len(tri), len(mid.points)
    t_idx = np.repeat(np.arange(n_tri), 3)
    k_idx = np.tile(np.arange(3), n_tri)
    a = tri[t_idx, k_idx]
    b = tri[t_idx, (k_idx + 1) % 3]
    key = np.minimum(a, b) * n_nodes + np.maximum(a, b)
    # PolyMesh edge of every triangle side (-1 inside a face)
    pkey = mid.edge_pairs[:, 0] * n_nodes + mid.edge_pairs[:, 1]
    porder = np.argsort(pkey)
    pos = np.clip(np.searchsorted(pkey[porder], key), 0, max(len(pkey) - 1, 0))
    on_edge = (len(pkey) > 0) & (pkey[porder][pos] == key) if len(pkey) else np.zeros(len(key), bool)
    pedge = np.where(on_edge, mid.edge_of_pair[porder][pos] if len(pkey) else -1, -1)
    part = mid.part[t_idx]
    # a side takes part in the joins unless it lies on a junction edge outside its master pair
    keep = np.ones(len(key), dtype=bool)
    for e, pair in pairs.items():
        sel = pedge == e
        keep[sel] = False if pair is None else (part[sel] == pair[0]) | (part[sel] == pair[1])
    order = np.argsort(key, kind="stable")
    order = order[keep[order]]
    ks = key[order]
    first = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    size = np.diff(np.r_[first, len(ks)])
    if np.any(size > 2):
        raise InputError("a mid-surface edge is shared by more than two joined triangles; check the faces")
    two = first[size == 2]
    s1, s2 = order[two], order[two + 1]
    # corner ids 3 t + k; match the corners at the same node
    c1a, c1b = 3 * t_idx[s1] + k_idx[s1], 3 * t_idx[s1] + (k_idx[s1] + 1) % 3
    c2a, c2b = 3 * t_idx[s2] + k_idx[s2], 3 * t_idx[s2] + (k_idx[s2] + 1) % 3
    same = a[s1] == a[s2]
    rows = np.concatenate([c1a, c1b])
    cols = np.concatenate([np.where(same, c2a, c2b), np.where(same, c2b, c2a)])
    graph = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(3 * n_tri, 3 * n_tri))
    from scipy.sparse.csgraph import connected_components

    _, label = connected_components(graph, directed=False)
    node_of_corner = tri.ravel()
    # a copy whose parts cannot be mitred (joined round a vertex through other parts) keeps
    # its panels; its walls get a copy each and are tied
    nf = part_normals(mesh, kind)
    corner_part = np.repeat(mid.part, 3)
    n_lab = label.max() + 1
    cp = np.unique(np.stack([label, corner_part], axis=1), axis=0)
    nsum = np.zeros((n_lab, 3))
    np.add.at(nsum, cp[:, 0], nf[cp[:, 1]])
    cnt = np.bincount(cp[:, 0], minlength=n_lab)
    bad = np.linalg.norm(nsum, axis=1) < 0.55 * cnt
    detach = bad[label] & (kind[corner_part] != 0)
    if detach.any():
        label = np.unique(
            np.where(detach, label * (mesh.n_faces + 1) + corner_part + 1, label * (mesh.n_faces + 1)),
            return_inverse=True,
        )[1]
    # one new node per (label); labels never mix nodes since joins match equal nodes
    uniq, new_of_corner = np.unique(label, return_inverse=True)
    n_new = uniq.size
    origin = np.zeros(n_new, dtype=np.int64)
    origin[new_of_corner] = node_of_corner
    new_tri = new_of_corner.reshape(-1, 3)
    # faces of every copy, root copy per original node
    cp = np.unique(np.stack([new_tri.ravel(), np.repeat(mid.part, 3)], axis=1), axis=0)
    n_faces_of = np.bincount(cp[:, 0], minlength=n_new)
    n_panels_of = np.bincount(cp[:, 0], weights=(kind[cp[:, 1]] == 0).astype(float), minlength=n_new)
    score = n_panels_of * 1e6 + n_faces_of * 1e3 - np.arange(n_new) * 1e-6
    by_origin = np.lexsort((-score, origin))
    is_root = np.zeros(n_new, dtype=bool)
    is_root[by_origin[np.r_[True, origin[by_origin][1:] != origin[by_origin][:-1]]]] = True
    root_of_origin = np.zeros(n_nodes, dtype=np.int64)
    root_of_origin[origin[is_root]] = np.flatnonzero(is_root)
    faces_of = sp.csr_matrix((np.ones(len(cp), dtype=bool), (cp[:, 0], cp[:, 1])), shape=(n_new, mesh.n_faces))
    slave = ~is_root
    pick = sp.csr_matrix(
        (np.ones(int(slave.sum()), dtype=bool), (np.flatnonzero(slave), root_of_origin[origin[slave]])),
        shape=(n_new, n_new),
    )
    master_faces = (pick @ faces_of).astype(bool).tocsr()
    # triangle sides on PolyMesh edges, renumbered
    on = pedge >= 0
    na, nb = new_of_corner[3 * t_idx[on] + k_idx[on]], new_of_corner[3 * t_idx[on] + (k_idx[on] + 1) % 3]
    ep = np.sort(np.stack([na, nb], axis=1), axis=1)
    ep, first_idx = np.unique(ep, axis=0, return_index=True)
    split = MidSurface(
        points=mid.points[origin],
        triangles=new_tri,
        part=mid.part,
        vertex_node=np.where(mid.vertex_node >= 0, root_of_origin[np.maximum(mid.vertex_node, 0)], -1),
        edge_pairs=ep,
        edge_of_pair=pedge[on][first_idx],
    )
    log.info("mid-surface split at %d junction edges: %d slave node copies", len(pairs), int(slave.sum()))
    return split, Junctions(origin=origin, slave=slave, master_faces=master_faces, master_pair=pairs)


#: Singular values of a node's part normals below this fraction of the largest count as
#: coplanar parts (folds under about 28 degrees): their offsets use mean normal and thickness.
_MITRE_RCOND = 0.25


def _nodal_offsets(mid: MidSurface, normals: np.ndarray, thickness: np.ndarray):
    """Unit nodal normals and full-thickness mitre offsets of the mid-surface nodes.

    The half offset d of a node solves n_f . d = t_f / 2 for the parts f at the node in the
    least-squares, minimum-norm sense, with singular values under ``_MITRE_RCOND`` of the
    largest dropped: inside a part d = t n / 2; at a fold of two parts d reaches both offset
    faces exactly (any thicknesses); nearly coplanar parts share the mean.
    """
    n_nodes = len(mid.points)
    pairs = np.unique(np.stack([mid.triangles.ravel(), np.repeat(mid.part, 3)], axis=1), axis=0)
    node, part = pairs[:, 0], pairs[:, 1]
    count = np.bincount(node, minlength=n_nodes)
    nsum = np.zeros((n_nodes, 3))
    np.add.at(nsum, node, normals[part])
    norm = np.linalg.norm(nsum, axis=1)
    cos = norm / np.maximum(count, 1)
    if np.any(cos < 0.5):
        bad = int(np.argmin(cos))
        raise InputError(
            f"the parts meeting at {mid.points[bad].round(6).tolist()} fold by more than 120 "
            "degrees or have opposed normals; orient the faces consistently"
        )
    unit = nsum / norm[:, None]
    # padded (node, k, 3) systems, one row per part at the node
    kmax = int(count.max())
    slot = np.arange(len(node)) - np.searchsorted(node, node)
    A = np.zeros((n_nodes, kmax, 3))
    rhs = np.zeros((n_nodes, kmax))
    A[node, slot] = normals[part]
    rhs[node, slot] = 0.5 * thickness[part]
    u, sv, vt = np.linalg.svd(A, full_matrices=False)
    keep = sv > _MITRE_RCOND * sv[:, :1]
    inv = np.where(keep, 1.0 / np.where(keep, sv, 1.0), 0.0)
    half = np.einsum("nji,nj,nkj,nk->ni", vt, inv, u, rhs)
    return unit, 2.0 * half


def extrude_mid_surface(
    mid: MidSurface, face_normals: np.ndarray, thickness: np.ndarray, *, layers: int = 1
) -> ThinSolidMesh:
    """Extrude mid-surface triangles through the thickness into prisms split into 3 tets.

    Nodes move along the averaged nodal normal by -t/2 .. +t/2 (mitred at folds). Every
    prism is split with the rule "the diagonal of a side quad joins the bottom of its
    lower-numbered node to the top of the higher-numbered one", which neighbouring prisms
    share, so the tetrahedral mesh is conforming.
    """
    if int(layers) != layers or layers < 1:
        raise InputError(f"layers must be a positive integer, got {layers!r}")
    layers = int(layers)
    n_nodes = len(mid.points)
    normals, offset = _nodal_offsets(mid, face_normals, thickness)
    zeta = np.arange(layers + 1) / layers - 0.5
    points = (mid.points[None, :, :] + zeta[:, None, None] * offset[None, :, :]).reshape(-1, 3)
    tri = np.sort(mid.triangles, axis=1)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    blocks, layer_ids = [], []
    for k in range(layers):
        lo, hi = k * n_nodes, (k + 1) * n_nodes
        t1 = np.stack([a + lo, b + lo, c + lo, c + hi], axis=1)
        t2 = np.stack([a + lo, b + lo, b + hi, c + hi], axis=1)
        t3 = np.stack([a + lo, a + hi, b + hi, c + hi], axis=1)
        blocks.append(np.stack([t1, t2, t3], axis=1).reshape(-1, 4))
        layer_ids.append(np.full(3 * len(tri), k, dtype=np.int64))
    tets = np.concatenate(blocks)
    column = np.tile(np.repeat(np.arange(len(tri)), 3), layers)
    p = points[tets]
    vol = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])
    if np.any(np.abs(vol) <= 1e-14 * np.abs(vol).max()):
        raise InputError("degenerate tetrahedra in the thin-solid mesh; check thickness and mesh_size")
    neg = vol < 0
    tets[neg] = tets[neg][:, [0, 2, 1, 3]]
    node_mid = np.tile(np.arange(n_nodes), layers + 1)
    node_zeta = np.repeat(zeta, n_nodes)
    return ThinSolidMesh(
        mid=mid,
        layers=layers,
        points=points,
        tets=tets,
        tet_part=mid.part[column],
        tet_column=column,
        tet_layer=np.concatenate(layer_ids),
        node_mid=node_mid,
        node_zeta=node_zeta,
        normals=normals,
        offset=offset,
    )


def thin_solid_mesh(
    mesh: PolyMesh,
    thickness: np.ndarray,
    *,
    mesh_size: float,
    layers: int = 1,
    faces: np.ndarray | None = None,
    kind: np.ndarray | None = None,
) -> ThinSolidMesh:
    """Mesh planar faces of given thickness (F,) as a tetrahedral thin solid.

    Conforming wherever at most two faces meet at an edge with compatible normals; at the
    :func:`junction_edges` (three or more faces, or opposed normals) the mid-surface is split
    (:func:`split_junctions`; ``kind`` (F,) ranks panels (0) first) and the result carries
    the :class:`Junctions` the solver ties together.
    """
    mid = mesh_mid_surface(mesh, mesh_size=mesh_size, faces=faces)
    junctions = None
    kind = np.zeros(mesh.n_faces, dtype=np.int64) if kind is None else np.asarray(kind)
    if junction_edges(mesh, kind):
        mid, junctions = split_junctions(mid, mesh, kind)
    solid = extrude_mid_surface(mid, part_normals(mesh, kind), np.asarray(thickness, float), layers=layers)
    if junctions is not None:
        from dataclasses import replace

        solid = replace(solid, junctions=junctions)
    return solid
