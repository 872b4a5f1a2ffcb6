"""Vectorised geometry helpers: unit vectors, batch plane fits, 2-D frames and margins, closed meshes."""

from __future__ import annotations

import numpy as np

__all__ = [
    "unit",
    "plane_fit",
    "frame_uv",
    "shoelace",
    "segment_distance",
    "inside_margin",
    "ccw",
    "triangle_margin",
    "check_closed_surface",
    "triangulate_polygon",
]


def unit(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` (..., d) scaled to unit length; zero rows stay zero."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, v / n, 0.0)


def plane_fit(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batch least-squares planes of (B, k, 3) points -> (normals (B,3), distances (B,k))."""
    c = points.mean(axis=1, keepdims=True)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    n = vt[:, -1, :]
    dist = np.einsum("bkj,bj->bk", points - c, n)
    return n, dist


def frame_uv(points: np.ndarray, origin: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(..., 2) coordinates of ``points`` in the frame ``origin + u x + v y`` (x, y orthonormal)."""
    d = points - origin
    return np.stack([np.einsum("...j,...j->...", d, x), np.einsum("...j,...j->...", d, y)], axis=-1)


def shoelace(uv: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Signed areas of the 2-D polygons ``uv[offsets[i]:offsets[i+1]]`` (> 0 counter-clockwise)."""
    nxt = np.arange(uv.shape[0]) + 1
    nxt[offsets[1:] - 1] = offsets[:-1]
    cross = uv[:, 0] * uv[nxt, 1] - uv[nxt, 0] * uv[:, 1]
    return 0.5 * np.add.reduceat(cross, offsets[:-1])


def segment_distance(pt: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points (..., d) to segments a-b (..., d)."""
    ab = b - a
    t = np.clip(np.einsum("...j,...j->...", pt - a, ab) / np.maximum(np.einsum("...j,...j->...", ab, ab), 1e-300), 0, 1)
    return np.linalg.norm(pt - (a + t[..., None] * ab), axis=-1)


def inside_margin(pt: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Signed margin of 2-D points (H, 2) inside convex-or-not polygons (H, k, 2) (CCW).

    Positive: inside, value = distance to the nearest edge; negative: outside.
    """
    a = poly
    b = np.roll(poly, -1, axis=1)
    d = segment_distance(pt[:, None, :], a, b).min(axis=1)
    # winding via crossing number
    ay, by = a[..., 1], b[..., 1]
    py = pt[:, None, 1]
    px = pt[:, None, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        xint = a[..., 0] + (py - ay) * (b[..., 0] - a[..., 0]) / (by - ay)
    crosses = ((ay > py) != (by > py)) & (px < xint)
    inside = (crosses.sum(axis=1) % 2) == 1
    return np.where(inside, d, -d)


def ccw(polys: np.ndarray) -> np.ndarray:
    """Copy of the 2-D polygons (..., k, 2) with the clockwise ones reversed."""
    a = polys[..., 0] * np.roll(polys[..., 1], -1, axis=-1) - np.roll(polys[..., 0], -1, axis=-1) * polys[..., 1]
    cw = a.sum(axis=-1) < 0
    out = polys.copy()
    out[cw] = out[cw][:, ::-1]
    return out


def triangle_margin(pt: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Signed distance of points (..., 3) to the edges of triangles (..., 3, 3) in their planes."""
    a, b, c = tri[..., 0, :], tri[..., 1, :], tri[..., 2, :]
    out = np.full(pt.shape[:-1], np.inf)
    for p0, p1, p2 in ((a, b, c), (b, c, a), (c, a, b)):
        e = unit(p1 - p0)
        inward = p2 - p0
        inward = unit(inward - np.einsum("...j,...j->...", inward, e)[..., None] * e)
        out = np.minimum(out, np.einsum("...j,...j->...", pt - p0, inward))
    return out


def check_closed_surface(points: np.ndarray, triangles: np.ndarray) -> dict:
    """Watertightness of a triangle mesh.

    Returns a dict with ``closed`` (every undirected edge in exactly two triangles),
    ``oriented`` (every directed edge exactly once, so neighbours agree), ``volume`` (signed,
    by the divergence theorem; > 0 for outward normals) and ``watertight`` (all three).
    """
    t = np.asarray(triangles, np.int64)
    he = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    und = np.sort(he, axis=1)
    _, counts = np.unique(und, axis=0, return_counts=True)
    closed = bool(counts.size and np.all(counts == 2))
    _, dcounts = np.unique(he, axis=0, return_counts=True)
    oriented = bool(dcounts.size and np.all(dcounts == 1))
    p = np.asarray(points, float)
    vol = float(np.einsum("ij,ij->i", p[t[:, 0]], np.cross(p[t[:, 1]], p[t[:, 2]])).sum() / 6.0)
    degenerate = int(
        (np.linalg.norm(np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]]), axis=1) == 0).sum()
    )
    return {
        "closed": closed,
        "oriented": oriented,
        "volume": vol,
        "degenerate_triangles": degenerate,
        "watertight": closed and oriented and vol > 0,
    }


def triangulate_polygon(uv: np.ndarray) -> np.ndarray:
    """Triangles (k - 2, 3) of a simple 2-D polygon (k, 2) by ear clipping, convex or not.

    The triangles index ``uv`` and run the polygon's way round (counter-clockwise for a
    counter-clockwise polygon). A polygon without an ear (self-intersecting, or degenerate to
    rounding) is finished as a fan, so that k - 2 triangles always come back.
    """
    uv = np.asarray(uv, dtype=float)
    k = len(uv)
    if uv.ndim != 2 or uv.shape[1] != 2 or k < 3:
        raise ValueError(f"uv must be (k >= 3, 2), got {uv.shape}")
    area2 = float(np.sum(uv[:, 0] * np.roll(uv[:, 1], -1) - np.roll(uv[:, 0], -1) * uv[:, 1]))
    sign = 1.0 if area2 >= 0 else -1.0
    tol = 1e-12 * max(abs(area2), 1e-300)
    pts = [tuple(p) for p in uv.tolist()]

    def cross(a, b, c):
        return sign * ((pts[b][0] - pts[a][0]) * (pts[c][1] - pts[a][1])
                       - (pts[b][1] - pts[a][1]) * (pts[c][0] - pts[a][0]))

    ring = list(range(k))
    out = []
    while len(ring) > 3:
        m = len(ring)
        for s in range(m):
            a, b, c = ring[s - 1], ring[s], ring[(s + 1) % m]
            if cross(a, b, c) <= tol:
                continue  # reflex or flat corner: not an ear
            if any(cross(a, b, q) >= -tol and cross(b, c, q) >= -tol and cross(c, a, q) >= -tol
                   for q in ring if q not in (a, b, c)):
                continue  # another corner inside (or on) the ear
            out.append((a, b, c))
            del ring[s]
            break
        else:  # no ear: finish as a fan
            out += [(ring[0], ring[i], ring[i + 1]) for i in range(1, len(ring) - 1)]
            ring = ring[:0]
            break
    if len(ring) == 3:
        out.append(tuple(ring))
    return np.asarray(out, dtype=np.int64).reshape(-1, 3)
