"""Lumped line masses (joints on their node axes) as nodal forces of the self-weight."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["line_mass_weights", "line_mass_forces", "line_mass_gravity"]


def line_mass_gravity(loads) -> np.ndarray:
    """(3,) the acceleration the structure's line masses (joints) carry under ``loads``.

    Gravity for loads with the self-weight (:class:`~hexfem.fem.problem.Loads`,
    :class:`~hexfem.fem.loading.LoadCase`), the factored sum of the cases' gravities for a
    resolved combination (:class:`~hexfem.fem.loading.FaceLoads` ``line_gravity``), else zero.
    """
    g = getattr(loads, "line_gravity", None)
    if g is not None:
        return np.asarray(g, dtype=float)
    if getattr(loads, "self_weight", False):
        return np.asarray(loads.gravity, dtype=float)
    return np.zeros(3)


def line_mass_weights(points: np.ndarray, segments: np.ndarray, *, tol: float) -> list:
    """Per segment, the nodes on it and the share of its mass each carries.

    The mass of a segment is spread uniformly along it: the nodes within ``tol`` of the
    segment, sorted along it, carry the half-lengths of their neighbouring intervals (the
    consistent load of a uniform line load on linear elements), so the shares sum to one.

    Parameters
    ----------
    points : (P, 3)
        Candidate nodes in m.
    segments : (k, 2, 3)
    tol : float
        Distance in m within which a node lies on a segment.

    Returns
    -------
    list of (ids (n,), shares (n,))
    """
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=float)
    segments = np.asarray(segments, dtype=float).reshape(-1, 2, 3)
    # Candidates by a KD-tree: a node within tol of a segment lies within half its length + tol
    # of its midpoint (a superset, so the exact test below decides as before, at a fraction of the cost).
    mid = 0.5 * (segments[:, 0] + segments[:, 1])
    reach = 0.5 * np.linalg.norm(segments[:, 1] - segments[:, 0], axis=1) + tol
    near = cKDTree(points).query_ball_point(mid, reach * (1 + 1e-12)) if len(segments) else []
    out = []
    for (a, b), cand in zip(segments, near):
        cand = np.asarray(cand, dtype=np.int64)
        ab = b - a
        length2 = float(ab @ ab)
        t = (points[cand] - a) @ ab / length2
        on = (t >= -tol / np.sqrt(length2)) & (t <= 1 + tol / np.sqrt(length2))
        on &= np.linalg.norm(points[cand] - (a + np.clip(t, 0, 1)[:, None] * ab), axis=1) <= tol
        ids, ts = cand[on], np.clip(t[on], 0.0, 1.0)
        if ids.size < 2:
            raise InputError(
                f"the lumped mass on the line {a.round(6).tolist()} - {b.round(6).tolist()} m meets "
                f"{ids.size} node(s) of the mesh; it must run along element edges"
            )
        order = np.lexsort((ids, ts))  # along the segment (ties by node id, as the full scan gave)
        ids, ts = ids[order], ts[order]
        if ts[0] > 1e-6 or ts[-1] < 1 - 1e-6:
            raise InputError(
                f"the lumped mass on the line {a.round(6).tolist()} - {b.round(6).tolist()} m does not "
                "end at nodes of the mesh; it must run along element edges"
            )
        gaps = np.diff(ts)
        share = np.zeros(ids.size)
        share[:-1] += gaps / 2
        share[1:] += gaps / 2
        out.append((ids, share / share.sum()))
    return out


def line_mass_forces(points: np.ndarray, segments: np.ndarray, kg: np.ndarray, gravity, *,
                     tol: float, weights: list | None = None) -> np.ndarray:
    """(P, 3) nodal forces in N of masses ``kg`` (k,) spread along ``segments`` under ``gravity``.

    ``weights``: :func:`line_mass_weights` of these points and segments when already at hand
    (a model solving several load cases finds them once).
    """
    f = np.zeros((len(points), 3))
    g = np.asarray(gravity, dtype=float)
    if weights is None:
        weights = line_mass_weights(points, segments, tol=tol)
    for (ids, share), m in zip(weights, np.asarray(kg, float)):
        np.add.at(f, ids, (m * share)[:, None] * g[None, :])
    return f
