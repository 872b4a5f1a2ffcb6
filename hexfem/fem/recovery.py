"""Nodal stress recovery by superconvergent patch recovery (Zienkiewicz & Zhu 1992), per part."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["patch_recovery"]


def patch_recovery(
    conn: np.ndarray,
    part: np.ndarray,
    frames: np.ndarray,
    nodes: np.ndarray,
    gauss_xyz: np.ndarray,
    values: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit a linear field to Gauss-point values around every node of every part.

    Each (part, node) pair gets the value at the node of the least-squares plane
    a0 + a1 x + a2 y (part-frame coordinates) through the Gauss-point values of its patch:
    the elements of that part around the node, and, for nodes on the part's boundary (free
    edges, supports, fold lines), the elements around those too, so that the fit spans two
    element rows and extrapolates the gradient to the edge instead of flattening it.

    Parameters
    ----------
    conn : (T, k) element nodes
    part : (T,) part of every element
    frames : (F, 3, 3) part frames (rows e1, e2, e3)
    nodes : (P, 3)
    gauss_xyz : (T, G, 3) Gauss points
    values : (T, G, c) values at the Gauss points (components in the part frame)

    Returns
    -------
    node : (K,) node of every (part, node) pair
    pair_part : (K,) its part
    recovered : (K, c)
    """
    values = np.asarray(values, dtype=float)
    op = _operator(conn, part, frames, nodes, gauss_xyz)
    T, G = values.shape[:2]
    out = op.fit @ values.reshape(T * G, -1)
    return op.node, op.part, out


class _Recovery:
    """The recovery of one mesh as a linear map: recovered (K, c) = fit (K, T G) @ Gauss values (T G, c).

    The least-squares plane through a patch is linear in the values it fits, so the pattern
    of the patches and their normal equations are the mesh's alone: formed once, they recover
    any number of fields (the load cases and combinations of one mesh) with one sparse product.
    """

    def __init__(self, conn, part, frames, nodes, gauss_xyz):
        T, k = conn.shape
        P = len(nodes)
        key = part[:, None].astype(np.int64) * P + conn
        uk, inv = np.unique(key.ravel(), return_inverse=True)
        inv = inv.reshape(T, k)
        K = len(uk)
        A = sp.csr_matrix((np.ones(T * k), (inv.ravel(), np.repeat(np.arange(T), k))), shape=(K, T))
        A.data[:] = 1.0
        # keys on a part boundary: ends of element edges that only one element of the part has
        a, b = inv.ravel(), np.roll(inv, -1, axis=1).ravel()
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        _, e_inv, e_cnt = np.unique(lo.astype(np.int64) * K + hi, return_inverse=True, return_counts=True)
        lone = e_cnt[e_inv.ravel()] == 1
        boundary = np.zeros(K, dtype=bool)
        boundary[lo[lone]] = True
        boundary[hi[lone]] = True
        A2 = A @ (A.T @ A)
        A2.data[:] = 1.0
        patch = sp.diags((~boundary).astype(float)) @ A + sp.diags(boundary.astype(float)) @ A2
        patch = patch.tocsr().tocoo()  # rows ascending: every key's pairs contiguous
        kk, tt = patch.row, patch.col

        pk = uk // P
        nk = uk % P
        key_xy = np.einsum("kij,kj->ki", frames[pk][:, :2], nodes[nk])  # (K, 2)
        g_xy = np.einsum("tij,tgj->tgi", frames[part][:, :2], gauss_xyz)  # (T, G, 2)
        # length scale per key: mean distance of its patch's Gauss points
        d = g_xy[tt] - key_xy[kk][:, None, :]  # (pairs, G, 2)
        G = d.shape[1]
        dist = np.linalg.norm(d, axis=2).mean(axis=1)
        scale = np.bincount(kk, weights=dist, minlength=K) / np.maximum(np.bincount(kk, minlength=K), 1)
        scale = np.where(scale > 0, scale, 1.0)
        p = np.concatenate([np.ones(d.shape[:2] + (1,)), d / scale[kk][:, None, None]], axis=2)  # (pairs, G, 3)
        pp = np.einsum("ngi,ngj->nij", p, p).reshape(len(kk), 9)
        M = _sum_rows(kk, K, pp).reshape(K, 3, 3)
        det = np.linalg.det(M)
        n_pts = np.bincount(kk, minlength=K) * G
        ok = det > 1e-10 * n_pts.astype(float) ** 3
        # the value at the key (the plane's a0) = first row of M^-1 times sum_g p_g v_g
        first = np.zeros((K, 3))
        if np.any(ok):
            first[ok] = np.linalg.inv(M[ok])[:, 0, :]
        if np.any(~ok):  # degenerate patch: the mean of its Gauss values
            first[~ok, 0] = 1.0 / M[~ok, 0, 0]
        w = np.einsum("ni,ngi->ng", first[kk], p)  # (pairs, G)
        cols = tt[:, None] * G + np.arange(G)
        self.fit = sp.csr_matrix((w.ravel(), (np.repeat(kk, G), cols.ravel())), shape=(K, T * G))
        self.node, self.part = nk, pk


_CACHE: list = []  # [(fingerprint, _Recovery)], the most recent meshes
_CACHE_SIZE = 2


def _operator(conn, part, frames, nodes, gauss_xyz) -> _Recovery:
    """The recovery of this mesh (formed, or kept from the last calls on the same arrays' values)."""
    from ..arrays import digest

    key = digest(conn, part, frames, nodes, gauss_xyz, size=16)
    for k, rec in _CACHE:
        if k == key:
            return rec
    rec = _Recovery(np.asarray(conn), np.asarray(part), np.asarray(frames), np.asarray(nodes), np.asarray(gauss_xyz))
    _CACHE.insert(0, (key, rec))
    del _CACHE[_CACHE_SIZE:]
    return rec


def _sum_rows(rows: np.ndarray, n: int, values: np.ndarray) -> np.ndarray:
    """(n, c) sums of the rows of ``values`` (m, c) that share their index in ``rows`` (m,).

    The patch pairs come from a CSR matrix (rows ascending, every key in its own patch), so
    the sums are contiguous runs (``np.add.reduceat``); any other order falls back to
    ``np.add.at``.
    """
    counts = np.bincount(rows, minlength=n)
    if rows.size and np.all(counts > 0) and np.all(np.diff(rows) >= 0):
        return np.add.reduceat(values, np.r_[0, np.cumsum(counts)[:-1]], axis=0)
    out = np.zeros((n, values.shape[1]))
    np.add.at(out, rows, values)
    return out
