"""The planarization problem in scaled units: input, weights, fixed vertices, fairness."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..net.polymesh import PolyMesh
from ..net.selection import select_vertices

DEGENERATE_AREA = 1e-8  # face area / (mean edge)^2 below which a face has no plane


@dataclass
class _Problem:
    """The problem in scaled coordinates x_scaled = (x - centre) / h (h: mean edge length)."""

    mesh: PolyMesh
    centre: np.ndarray
    h: float
    p: np.ndarray  # (N, 3) scaled input
    w: np.ndarray  # (N,) closeness weights, mean 1
    free: np.ndarray  # (N,) bool
    fairness: float
    lap: sp.csr_matrix | None  # umbrella Laplacian rows of the interior vertices
    ref: np.ndarray  # (F, 3) scaled reference point of each face (its input centroid)

    def to_metres(self, q: np.ndarray) -> np.ndarray:
        return self.centre + self.h * q


def _prepare(mesh: PolyMesh, fixed, weights, fairness) -> _Problem:
    used = np.unique(mesh.face_indices)
    h = float(np.mean(mesh.edge_lengths)) if mesh.n_edges else 0.0
    if not h > 0:
        raise InputError("the mesh has only zero-length edges; there is nothing to planarize")
    if not mesh.is_manifold:
        bad = int(np.flatnonzero(mesh.edge_face_count > 2)[0])
        raise InputError(f"edge {tuple(int(v) for v in mesh.edges[bad])} is shared by "
                         f"{int(mesh.edge_face_count[bad])} faces: planarization needs a manifold "
                         "mesh (at most two faces per edge)")
    # a face whose area is round-off against its edges has no plane to fit
    flat = mesh.face_areas < DEGENERATE_AREA * mesh.face_mean_edge_lengths ** 2
    if np.any(flat):
        k = int(np.argmax(flat))
        raise InputError(f"face {k} is degenerate: area {mesh.face_areas[k]:.3g} m² against edges "
                         f"of {mesh.face_mean_edge_lengths[k]:.3g} m (its corners are collinear "
                         "or coincide); remove or repair it")
    centre = mesh.vertices[used].mean(axis=0)
    N = mesh.n_vertices
    if weights is None:
        w = np.ones(N)
    else:
        w = np.asarray(weights, dtype=float).ravel()
        if w.shape != (N,):
            raise InputError(f"weights must have one value per vertex ({N}), got shape {w.shape}")
        bad = np.flatnonzero(~(np.isfinite(w) & (w > 0)))
        if bad.size:
            raise InputError(
                f"weights must be positive and finite; vertex {int(bad[0])} has {w[bad[0]]!r} "
                "(give vertices that may move freely a small positive weight)"
            )
        w = w / w.mean()
    try:
        fairness = float(fairness)
    except (TypeError, ValueError):
        raise InputError(f"fairness must be a non-negative number, got {fairness!r}") from None
    if not (np.isfinite(fairness) and fairness >= 0):
        raise InputError(f"fairness must be a non-negative number, got {fairness!r}")
    free = np.ones(N, dtype=bool)
    if fixed is not None:
        free[select_vertices(mesh, fixed)] = False
    lap = None
    if fairness > 0:
        adj = sp.csr_matrix(abs(mesh.incidence.T @ mesh.incidence))
        adj.setdiag(0)
        adj.eliminate_zeros()
        deg = np.asarray(adj.sum(axis=1)).ravel()
        inv = np.divide(1.0, deg, out=np.zeros(N), where=deg > 0)
        inner = np.setdiff1d(used, mesh.boundary_vertices)
        lap = sp.csr_matrix((sp.identity(N, format="csr") - sp.diags(inv) @ adj)[inner])
    p = (mesh.vertices - centre) / h
    ref = mesh.face_reduce(p[mesh.face_indices]) / mesh.face_sizes[:, None]
    return _Problem(mesh, centre, h, p, w, free, fairness, lap, ref)


def _check_fixed_coplanar(mesh: PolyMesh, free: np.ndarray, tol: float) -> None:
    """Raise when the fixed vertices of some face already rule out a planar face."""
    fixed = (~free[mesh.face_indices]).astype(float)
    count = mesh.face_reduce(fixed)
    if not np.any(count >= 4):
        return
    x = mesh.vertices[mesh.face_indices] * fixed[:, None]
    mean = mesh.face_reduce(x) / np.maximum(count, 1)[:, None]
    d = (mesh.vertices[mesh.face_indices] - mean[mesh.halfedge_face]) * fixed[:, None]
    scatter = mesh.face_reduce(d[:, :, None] * d[:, None, :])
    _, vec = np.linalg.eigh(scatter)
    normal = vec[:, :, 0]
    dist = np.abs(np.einsum("ij,ij->i", d, normal[mesh.halfedge_face])) * fixed
    worst = np.maximum.reduceat(dist, mesh.face_offsets[:-1]) / mesh.face_mean_edge_lengths
    bad = np.flatnonzero((count >= 4) & (worst > tol))
    if bad.size:
        j = int(bad[np.argmax(worst[bad])])
        ids = mesh.faces[j][~free[mesh.faces[j]]]
        raise InputError(
            f"fixed vertices {ids.tolist()} of face {j} are not coplanar ({worst[j]:.3g} of the "
            f"mean edge off their plane > tol {tol:g}; {bad.size} such face(s)); no planar face "
            "keeps them all: fix fewer vertices"
        )
