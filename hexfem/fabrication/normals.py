"""Averaged edge and vertex normals of a planar net and the wall deviation error e_dev.

``n_avg(a,b)`` of an edge is the normalised average of the normals of the faces that share
the edge (one face on the boundary); ``n_avg(a,b,c)`` of a vertex is the normalised average
of the normals of all faces at the vertex. Averaging: ``"unit"`` (plain mean of unit
normals), ``"area"`` (area-weighted) or ``"angle"`` (vertex average weighted by the corner
angle; edge average as ``"unit"``). For every edge ij and each end v_i,
``d_ij(v_i) = | h n_avg(a,b)_ij - h n_avg(a,b,c)_i |`` and ``e_dev(v_i) = max_j d_ij(v_i)``.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..net.geometry import unit
from ..net.polymesh import PolyMesh
from ..validation import choice, positive_length

__all__ = ["AVERAGING", "averaged_normals", "deviation_error"]

AVERAGING = ("unit", "area", "angle")


def _corner_angles(mesh: PolyMesh) -> np.ndarray:
    """(M,) interior angle at every face corner (position m of face_indices)."""
    nxt = mesh.halfedge_next
    prv = np.empty_like(nxt)
    prv[nxt] = np.arange(nxt.size)
    v = mesh.vertices
    p = v[mesh.face_indices]
    a = unit(v[mesh.face_indices[nxt]] - p)
    b = unit(v[mesh.face_indices[prv]] - p)
    return np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0))


def averaged_normals(
    mesh: PolyMesh, *, averaging: str = "unit", face_normals: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The averaged normals of every edge and vertex.

    Parameters
    ----------
    mesh : PolyMesh
    averaging : {"unit", "area", "angle"}
        Weights of the face normals (see the module docstring).
    face_normals : (F, 3), optional
        Unit face normals; default: the least-squares plane normals.

    Returns
    -------
    n_edge : (E, 3)
        ``n_avg(a,b)`` of every edge (rows of ``mesh.edges``).
    n_vertex : (N, 3)
        ``n_avg(a,b,c)`` of every vertex (zero rows for vertices in no face).
    """
    averaging = choice("averaging", averaging, AVERAGING)
    nf = mesh.face_planes()[0] if face_normals is None else np.asarray(face_normals, float)
    w_face = mesh.face_areas if averaging == "area" else np.ones(mesh.n_faces)
    # edges: faces of each half-edge's edge
    sums_e = np.zeros((mesh.n_edges, 3))
    np.add.at(sums_e, mesh.halfedge_edge, (w_face[:, None] * nf)[mesh.halfedge_face])
    if averaging == "angle":
        w_corner = _corner_angles(mesh)
    else:
        w_corner = w_face[mesh.halfedge_face]
    sums_v = np.zeros((mesh.n_vertices, 3))
    np.add.at(sums_v, mesh.face_indices, w_corner[:, None] * nf[mesh.halfedge_face])
    used = np.zeros(mesh.n_vertices, bool)
    used[mesh.face_indices] = True
    for what, s, mask in (("edge", sums_e, np.ones(len(sums_e), bool)), ("vertex", sums_v, used)):
        norm = np.linalg.norm(s, axis=1)
        bad = mask & (norm < 1e-9)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"the averaged normal of {what} {i} vanishes (its faces fold back onto each other)")
    return unit(sums_e), unit(sums_v)


def deviation_error(
    mesh: PolyMesh, n_edge: np.ndarray, n_vertex: np.ndarray, *, wall_height: float
) -> tuple[np.ndarray, np.ndarray]:
    """e_dev per edge end and per vertex.

    Returns
    -------
    per_end : (E, 2)
        ``h |n_edge[e] - n_vertex[edges[e, s]]|`` for both ends s of every edge.
    per_vertex : (N,)
        Largest ``per_end`` over the edges at each vertex; NaN for vertices in no edge.
    """
    h = positive_length("wall_height", wall_height)
    e = mesh.edges
    per_end = h * np.linalg.norm(n_edge[:, None, :] - n_vertex[e], axis=2)
    per_vertex = np.full(mesh.n_vertices, -np.inf)
    np.maximum.at(per_vertex, e[:, 0], per_end[:, 0])
    np.maximum.at(per_vertex, e[:, 1], per_end[:, 1])
    per_vertex[~np.isfinite(per_vertex)] = np.nan
    return per_end, per_vertex
