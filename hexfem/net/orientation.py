"""Consistent face orientation: find faces whose winding disagrees with their neighbours', and fix it.

Loads and normals follow each face's winding (a pressure pushes against the face normal, walls
stand on the normals), so one reversed face silently changes a result. A manifold mesh is
consistently oriented when every interior edge is traversed in opposite directions by its two
faces; flipping faces to reach that is a parity problem on the face graph, solved along a
spanning tree of every connected component and then checked on every edge (a Moebius strip
fails that check: it has no consistent orientation).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .polymesh import PolyMesh

__all__ = ["orientation_flips", "orient_faces", "require_consistent_orientation"]


def _interior_pairs(mesh: PolyMesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Faces (a, b) of every interior edge and whether they traverse it the same way."""
    if not mesh.is_manifold:
        bad = int(np.flatnonzero(mesh.edge_face_count > 2)[0])
        raise InputError(f"edge {tuple(int(v) for v in mesh.edges[bad])} is shared by "
                         f"{int(mesh.edge_face_count[bad])} faces: the mesh is not manifold "
                         "(at most two faces per edge)")
    order = np.argsort(mesh.halfedge_edge, kind="stable")
    edge = mesh.halfedge_edge[order]
    two = np.flatnonzero(edge[1:] == edge[:-1])  # sorted: the two half-edges of an edge sit together
    h0, h1 = order[two], order[two + 1]
    same = mesh.halfedges[h0, 0] == mesh.halfedges[h1, 0]
    return mesh.halfedge_face[h0], mesh.halfedge_face[h1], same


def orientation_flips(mesh: PolyMesh) -> np.ndarray:
    """(F,) bool: the fewest faces to reverse for a consistent orientation, per component.

    Raises
    ------
    InputError
        The mesh is not manifold, or not orientable (the message names a face).
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    a, b, same = _interior_pairs(mesh)
    f = mesh.n_faces
    if not np.any(same):
        return np.zeros(f, dtype=bool)
    parity = sp.csr_matrix((np.r_[same, same].astype(np.int8) + 1, (np.r_[a, b], np.r_[b, a])),
                           shape=(f, f))  # stored as 1 (agree) or 2 (disagree): no explicit zeros
    n_comp, label = connected_components(parity, directed=False)
    flip = np.zeros(f, dtype=bool)
    for c in range(n_comp):
        root = int(np.flatnonzero(label == c)[0])
        order, pred = breadth_first_order(parity, root, directed=False)
        for face in order[1:]:
            p = pred[face]
            flip[face] = flip[p] ^ (parity[p, face] == 2)
        members = label == c
        if flip[members].sum() * 2 > members.sum():  # keep the majority's winding
            flip[members] = ~flip[members]
    broken = same != (flip[a] ^ flip[b])
    if np.any(broken):
        k = int(np.flatnonzero(broken)[0])
        raise InputError(f"faces {int(a[k])} and {int(b[k])} cannot be oriented consistently: "
                         "the mesh is not orientable (a Moebius-like strip)")
    return flip


def orient_faces(mesh: PolyMesh) -> tuple[PolyMesh, np.ndarray]:
    """The mesh with the faces of :func:`orientation_flips` reversed, and their ids."""
    flip = orientation_flips(mesh)
    ids = np.flatnonzero(flip)
    if not ids.size:
        return mesh, ids
    faces = [face[::-1] if flip[i] else face for i, face in enumerate(mesh.faces)]
    return PolyMesh.from_faces(mesh.vertices, faces), ids


def require_consistent_orientation(mesh: PolyMesh, what: str = "mesh", *,
                                   faces: np.ndarray | None = None) -> None:
    """InputError naming the faces whose winding disagrees with their neighbours'.

    ``faces`` restricts the check to a subset (ids of ``mesh``; e.g. the panels of a structure
    whose walls meet them at T-junctions); the message names faces by their ids in ``mesh``.
    """
    ids = np.arange(mesh.n_faces) if faces is None else np.asarray(faces, dtype=np.int64)
    sub = mesh if faces is None else PolyMesh.from_faces(mesh.vertices, [mesh.faces[i] for i in ids])
    bad = ids[orientation_flips(sub)]
    if bad.size:
        listed = ", ".join(map(str, bad[:8])) + (" ..." if bad.size > 8 else "")
        raise InputError(f"{what}: face{'s' if bad.size > 1 else ''} {listed} "
                         f"({bad.size} of {ids.size}) wound against their neighbours; "
                         "orient the faces consistently (hexfem.net.orient_faces does it)")
