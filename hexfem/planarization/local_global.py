"""Plain local-global planarization (plane fit, then global least squares), the reference."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..net.polymesh import PolyMesh
from .problem import _Problem, _prepare

__all__ = ["local_global"]


def _plane_fit(prob: _Problem, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares plane (n, d) of every face of the scaled vertices q."""
    normals, offsets, _ = prob.mesh.with_vertices(q).face_planes()
    bad = ~(np.linalg.norm(normals, axis=1) > 0.5)
    normals[bad] = (0.0, 0.0, 1.0)
    offsets[bad] = -prob.ref[bad, 2]
    return normals, offsets


def _global_step(prob: _Problem, q, normals, offsets, kappa: float) -> np.ndarray:
    """min sum w |q - p|^2 + kappa sum_corners (n_j . q_i + d_j)^2 with the planes held."""
    mesh, free = prob.mesh, prob.free
    vi, fj = mesh.face_indices, mesh.halfedge_face
    n_c = normals[fj]
    A = np.zeros((mesh.n_vertices, 3, 3))
    np.add.at(A, vi, kappa * n_c[:, :, None] * n_c[:, None, :])
    A += prob.w[:, None, None] * np.eye(3)
    b = prob.w[:, None] * prob.p
    np.add.at(b, vi, -kappa * offsets[fj][:, None] * n_c)
    out = q.copy()
    if prob.lap is None:
        out[free] = np.linalg.solve(A[free], b[free][..., None])[..., 0]
        return out
    fi = np.flatnonzero(free)
    LtL = sp.csr_matrix(prob.lap.T @ prob.lap)
    K = sp.block_diag(list(A[fi]), format="csr") + prob.fairness * sp.kron(
        LtL[fi][:, fi], sp.identity(3), format="csr"
    )
    rhs = b[fi] - prob.fairness * (LtL[fi][:, ~free] @ q[~free])
    out[fi] = spla.spsolve(sp.csc_matrix(K), rhs.ravel()).reshape(-1, 3)
    return out


def local_global(
    mesh: PolyMesh,
    *,
    fixed: str | Sequence[int] | np.ndarray | None = None,
    weights: np.ndarray | None = None,
    kappa: float = 1.0,
    growth: float = 1.0,
    max_iter: int = 100,
    callback=None,
) -> tuple[np.ndarray, int]:
    """Plain local-global planarization: fit planes, then global least squares, repeated.

    The local step fits every face's least-squares plane; the global step minimises
    ``sum_i w_i |q_i - p_i|^2 + kappa * sum_corners (n_j . q_i + d_j)^2`` with the planes
    held (a 3x3 solve per vertex). ``kappa`` is multiplied by ``growth`` every iteration.
    This is the reference the benchmark compares :func:`planarize` with.

    Parameters
    ----------
    callback : callable, optional
        ``callback(k, vertices_m) -> bool`` after iteration k; True stops.

    Returns
    -------
    vertices : (N, 3) float
        In metres.
    iterations : int
    """
    prob = _prepare(mesh, fixed, weights, 0.0)
    q, k = prob.p.copy(), 0
    for k in range(1, max_iter + 1):
        normals, offsets = _plane_fit(prob, q)
        q = _global_step(prob, q, normals, offsets, kappa * growth ** (k - 1))
        if callback is not None and callback(k, prob.to_metres(q)):
            break
    return prob.to_metres(q), k
