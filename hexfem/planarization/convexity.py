"""Face shapes in their own planes: convex, non-convex, self-intersecting, degenerate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..arrays import readonly as _ro
from ..errors import InputError
from ..net.polymesh import PolyMesh

__all__ = ["FaceConvexity", "face_convexity"]


@dataclass(frozen=True, eq=False)
class FaceConvexity:
    """Shape of every face measured in its own least-squares plane.

    Attributes
    ----------
    convex : (F,) bool
        Simple (winding 1, no crossing edges) with no reflex corner.
    self_intersecting : (F,) bool
        Two non-adjacent edges cross or touch ("bow-tie").
    degenerate : (F,) bool
        Collapsed: the unsigned areas of the triangles from the centroid to each edge sum to
        less than ``area_tol`` times the squared mean edge length (a bow-tie is not).
    reflex : (M,) bool
        Per corner (face order): the polygon turns clockwise there (seen from the normal).
    reflex_count : (F,) int
    winding : (F,) int
        Total turning / 2 pi (1 for a simple polygon oriented like its normal).
    signed_area : (F,) float
        Shoelace area in m^2 in the face's plane (positive for counter-clockwise).
    """

    convex: np.ndarray
    self_intersecting: np.ndarray
    degenerate: np.ndarray
    reflex: np.ndarray
    reflex_count: np.ndarray
    winding: np.ndarray
    signed_area: np.ndarray

    @property
    def nonconvex(self) -> np.ndarray:
        """(F,) bool: not convex and not degenerate (includes self-intersecting faces)."""
        return ~self.convex & ~self.degenerate

    @property
    def nonconvex_faces(self) -> np.ndarray:
        return np.flatnonzero(self.nonconvex)

    @property
    def self_intersecting_faces(self) -> np.ndarray:
        return np.flatnonzero(self.self_intersecting & ~self.degenerate)

    @property
    def degenerate_faces(self) -> np.ndarray:
        return np.flatnonzero(self.degenerate)


def _plane_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane of each (unit or zero) normal."""
    n = normals.copy()
    bad = np.linalg.norm(n, axis=1) < 0.5
    n[bad] = (0.0, 0.0, 1.0)
    helper = np.where(np.abs(n[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(n, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(n, u)


def face_convexity(
    mesh: PolyMesh, *, angle_tol: float = 1e-8, area_tol: float = 1e-8
) -> FaceConvexity:
    """Detect non-convex, self-intersecting and degenerate faces in each face's own plane.

    Each face is projected onto its least-squares plane (normal oriented like the Newell
    normal) and examined as a 2D polygon: the sine of the turn at every corner, the total
    turning (winding number) and a crossing test between every pair of non-adjacent edges.

    Parameters
    ----------
    mesh : PolyMesh
    angle_tol : float, optional
        A corner is reflex when the sine of its turn is below ``-angle_tol``; orientation
        tests in the crossing check use the same relative tolerance.
    area_tol : float, optional
        A face is degenerate when the unsigned areas of its centroid-edge triangles sum to
        less than ``area_tol * mean_edge**2``.

    Returns
    -------
    FaceConvexity
    """
    if not (np.isfinite(angle_tol) and angle_tol >= 0):
        raise InputError(f"angle_tol must be a non-negative number, got {angle_tol!r}")
    if not (np.isfinite(area_tol) and area_tol >= 0):
        raise InputError(f"area_tol must be a non-negative number, got {area_tol!r}")
    F, M = mesh.n_faces, mesh.face_indices.size
    normals, _, _ = mesh.face_planes()
    u_axis, v_axis = _plane_basis(normals)
    h = mesh.face_mean_edge_lengths
    scale = np.where(h > 0, h, 1.0)
    reflex = np.zeros(M, dtype=bool)
    crossing = np.zeros(F, dtype=bool)
    winding = np.zeros(F, dtype=np.int64)
    area = np.zeros(F)
    fan_abs = np.zeros(F)  # sum of unsigned areas of the triangles (centroid, a, a + 1)
    for k in np.unique(mesh.face_sizes):
        sel = np.flatnonzero(mesh.face_sizes == k)
        corner = mesh.face_offsets[sel][:, None] + np.arange(k)  # (f, k)
        pts = mesh.vertices[mesh.face_indices[corner]] - mesh.face_centroids[sel][:, None, :]
        xy = np.stack(
            [np.einsum("fkc,fc->fk", pts, u_axis[sel]), np.einsum("fkc,fc->fk", pts, v_axis[sel])],
            axis=-1,
        ) / scale[sel][:, None, None]  # (f, k, 2) in mean-edge units
        e = np.roll(xy, -1, axis=1) - xy  # edge a: corner a -> a + 1
        e_prev = np.roll(e, 1, axis=1)  # edge arriving at corner a
        cross = e_prev[..., 0] * e[..., 1] - e_prev[..., 1] * e[..., 0]
        dot = np.einsum("fkc,fkc->fk", e_prev, e)
        lengths = np.linalg.norm(e, axis=-1) * np.linalg.norm(e_prev, axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            sine = np.where(lengths > 0, cross / np.where(lengths > 0, lengths, 1.0), 0.0)
        reflex[corner] = sine < -angle_tol
        turning = np.arctan2(cross, dot).sum(axis=1)
        winding[sel] = np.rint(turning / (2 * np.pi)).astype(np.int64)
        nxt = np.roll(xy, -1, axis=1)
        fan = xy[..., 0] * nxt[..., 1] - xy[..., 1] * nxt[..., 0]
        area[sel] = 0.5 * fan.sum(axis=1)
        fan_abs[sel] = 0.5 * np.abs(fan).sum(axis=1)
        # crossing test for every non-adjacent edge pair (a, b), b in a+2 .. a+k-2
        pairs = [(a, b) for a in range(k) for b in range(a + 2, k) if not (a == 0 and b == k - 1)]
        if pairs:
            a_i, b_i = np.array(pairs).T
            A, B = xy[:, a_i], xy[:, (a_i + 1) % k]
            C, D = xy[:, b_i], xy[:, (b_i + 1) % k]

            def orient(P, Q, R):
                o = (Q[..., 0] - P[..., 0]) * (R[..., 1] - P[..., 1]) - (
                    Q[..., 1] - P[..., 1]
                ) * (R[..., 0] - P[..., 0])
                return np.where(np.abs(o) <= angle_tol, 0.0, np.sign(o))

            o1, o2, o3, o4 = orient(A, B, C), orient(A, B, D), orient(C, D, A), orient(C, D, B)
            hit = (o1 * o2 <= 0) & (o3 * o4 <= 0)
            collinear = (o1 == 0) & (o2 == 0) & (o3 == 0) & (o4 == 0)
            if np.any(collinear):  # 1D overlap along the common line
                d = B - A
                t = lambda P: np.einsum("fpc,fpc->fp", P - A, d)  # noqa: E731
                lo = np.minimum(t(C), t(D))
                hi = np.maximum(t(C), t(D))
                dd = np.einsum("fpc,fpc->fp", d, d)
                overlap = (hi >= -angle_tol * dd) & (lo <= dd * (1 + angle_tol))
                hit = np.where(collinear, overlap, hit)
            crossing[sel] = np.any(hit, axis=1)
    degenerate = fan_abs <= area_tol
    reflex_count = (np.add.reduceat(reflex.astype(np.int64), mesh.face_offsets[:-1]) if F
                    else np.zeros(0, dtype=np.int64))
    convex = (winding == 1) & (reflex_count == 0) & ~crossing & ~degenerate
    return FaceConvexity(
        convex=_ro(convex), self_intersecting=_ro(crossing), degenerate=_ro(degenerate),
        reflex=_ro(reflex), reflex_count=_ro(reflex_count), winding=_ro(winding),
        signed_area=_ro(area * scale**2),
    )
