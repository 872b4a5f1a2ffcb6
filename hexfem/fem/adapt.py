"""Local mesh refinement: graded size fields and a stress-error indicator that drives them.

A :class:`SizeField` is the graded field ``h(x) = min(h_max, min_i (h_i + g |x - x_i|))`` of a
few seeds ``x_i`` with sizes ``h_i``: the element size grows by at most the gradation ``g``
per unit length away from every seed. ``field.scaled(s)`` is the same field times ``s``
everywhere, so that a geometric mesh sequence (``s = 1, 1/r, 1/r^2, ...``) stays
self-similar, as Richardson extrapolation needs.

:func:`refinement_field` places the seeds where the largest von Mises stress is decided: in
elements whose stress is within ``hot`` of the largest (outside the region excluded around
singular points) and whose indicator of the stress error is above the share of the
tolerance, and in a ball around every singular point, sized so that the rim of its
excluded disc is resolved from the coarsest mesh of the sequence on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["SizeField", "stress_indicator", "refinement_field", "von_mises_nodal", "hotness"]

_CHUNK = 4096


@dataclass(frozen=True, eq=False)
class SizeField:
    """Graded element-size field from seeds (callable on (k, 3) points, sizes in m).

    Attributes
    ----------
    seeds : (k, 3)
        Seed points in m.
    sizes : (k,)
        Element size at each seed in m.
    gradation : float
        Largest growth of the size per unit distance (0.25: neighbouring elements differ
        by about 25 %).
    h_max : float
        Size away from the seeds in m.
    exponents : (k,), optional
        How fast each seed's size shrinks in :meth:`scaled` (default 1 for every seed).
    radii : (k,), optional
        Radius in m of a ball around each seed with its size throughout (default 0: a point
        seed); the size grows by the gradation from the ball's surface. :meth:`scaled` keeps
        the radii (a ball around a singular point is a physical region, the disc excluded
        from the stress and its rim).
    """

    seeds: np.ndarray
    sizes: np.ndarray
    gradation: float
    h_max: float
    exponents: np.ndarray | None = None
    radii: np.ndarray | None = None

    def __post_init__(self) -> None:
        seeds = np.asarray(self.seeds, dtype=float).reshape(-1, 3)
        sizes = np.asarray(self.sizes, dtype=float).reshape(-1)
        if len(seeds) != len(sizes):
            raise InputError(f"SizeField: {len(seeds)} seeds but {len(sizes)} sizes")
        ex = np.ones(len(sizes)) if self.exponents is None else np.asarray(self.exponents, float).reshape(-1)
        if len(ex) != len(sizes) or not np.all(ex >= 1):
            raise InputError("SizeField exponents must be one number >= 1 per seed")
        rad = np.zeros(len(sizes)) if self.radii is None else np.asarray(self.radii, float).reshape(-1)
        if len(rad) != len(sizes) or not (np.all(np.isfinite(rad)) and np.all(rad >= 0)):
            raise InputError("SizeField radii must be one non-negative length in m per seed")
        if not (np.all(np.isfinite(sizes)) and np.all(sizes > 0)):
            raise InputError("SizeField sizes must be positive lengths in m")
        if not (np.isfinite(self.h_max) and self.h_max > 0):
            raise InputError(f"SizeField h_max={self.h_max!r} must be a positive length in m")
        if not (np.isfinite(self.gradation) and self.gradation > 0):
            raise InputError(f"SizeField gradation={self.gradation!r} must be positive")
        keep = sizes < self.h_max
        object.__setattr__(self, "seeds", seeds[keep])
        object.__setattr__(self, "sizes", sizes[keep])
        object.__setattr__(self, "exponents", ex[keep])
        object.__setattr__(self, "radii", rad[keep])

    @property
    def h_min(self) -> float:
        """Smallest size of the field in m."""
        return float(min(self.h_max, self.sizes.min())) if self.sizes.size else float(self.h_max)

    def __call__(self, xyz) -> np.ndarray:
        xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
        out = np.full(len(xyz), float(self.h_max))
        if not self.sizes.size:
            return out
        for s in range(0, len(xyz), _CHUNK):
            p = xyz[s : s + _CHUNK]
            d = np.sqrt(((p[:, None, :] - self.seeds[None, :, :]) ** 2).sum(-1)) - self.radii
            out[s : s + _CHUNK] = np.minimum(out[s : s + _CHUNK],
                                             (self.sizes + self.gradation * np.maximum(d, 0.0)).min(axis=1))
        return out

    def face_bound(self, centre, radius) -> np.ndarray:
        """(F,) lower bound of the field inside balls (centre (F, 3), radius (F,))."""
        centre = np.asarray(centre, dtype=float).reshape(-1, 3)
        radius = np.asarray(radius, dtype=float).reshape(-1)
        if not self.sizes.size:
            return np.full(len(centre), float(self.h_max))
        d = np.sqrt(((centre[:, None, :] - self.seeds[None, :, :]) ** 2).sum(-1)) - radius[:, None] - self.radii
        return np.minimum(self.h_max, (self.sizes + self.gradation * np.maximum(d, 0.0)).min(axis=1))

    def local_evaluators(self, centre, radius) -> list:
        """Exact evaluators of the field inside balls: one ``f(x, y, z) -> size`` per ball.

        Each keeps only the seeds that can give the minimum somewhere in its ball (a seed whose
        smallest value in the ball, ``h_i + g max(d - rho - r_i, 0)``, is not below the field's
        largest value in it, the ball's upper bound ``min(h_max, min_j (h_j + g max(d_j + rho -
        r_j, 0)))``, never does) and evaluates them in plain Python: gmsh's size callback asks
        for one point at a time, where numpy's per-call overhead (about 0.2 ms with 50 seeds,
        0.3 ms with 600, measured under load 5) made the callback most of a mesh's time. Within
        its ball an evaluator returns the same value as :meth:`__call__` (the same minimum over
        fewer terms).
        """
        import math

        centre = np.asarray(centre, dtype=float).reshape(-1, 3)
        radius = np.asarray(radius, dtype=float).reshape(-1)
        g, h_max = float(self.gradation), float(self.h_max)
        out = []
        for s in range(0, len(centre), 256):
            c, rho = centre[s : s + 256], radius[s : s + 256, None]
            d = np.sqrt(((c[:, None, :] - self.seeds[None, :, :]) ** 2).sum(-1)) - self.radii
            upper = np.minimum(h_max, (self.sizes + g * np.maximum(d + rho, 0.0)).min(axis=1, initial=np.inf))
            lower = self.sizes + g * np.maximum(d - rho, 0.0)
            for f in range(len(c)):
                keep = np.flatnonzero(lower[f] < upper[f])
                terms = tuple(zip(*(self.seeds[keep].T.tolist()), self.sizes[keep].tolist(),
                                  self.radii[keep].tolist()))
                out.append(_evaluator(terms, g, h_max, math.sqrt))
        return out

    def scaled(self, s: float) -> "SizeField":
        """The field refined by ``s`` (< 1): seed sizes times s^exponent, the rest times s.

        With every exponent 1 this is the field times ``s`` everywhere (a self-similar
        sequence). Seeds at singular points get exponent 2: their sizes shrink as s^2, so
        that the error of the singular field around them (which converges at a lower order
        in h) keeps pace with the rest of the mesh.
        """
        s = float(s)
        return SizeField(self.seeds, self.sizes * s**self.exponents, self.gradation * s, self.h_max * s,
                         self.exponents, self.radii)

    def union(self, other: "SizeField") -> "SizeField":
        """The finer of two fields everywhere (their seeds together; same gradation and h_max)."""
        if not (np.isclose(other.gradation, self.gradation) and np.isclose(other.h_max, self.h_max)):
            raise InputError("SizeField.union needs fields of the same gradation and h_max")
        return SizeField(np.concatenate([self.seeds, other.seeds]), np.concatenate([self.sizes, other.sizes]),
                         self.gradation, self.h_max, np.concatenate([self.exponents, other.exponents]),
                         np.concatenate([self.radii, other.radii]))

    def summary(self) -> dict:
        return {
            "seeds": int(len(self.sizes)),
            "h_max_m": float(self.h_max),
            "h_min_m": self.h_min,
            "gradation": float(self.gradation),
        }


def _evaluator(terms: tuple, g: float, h_max: float, sqrt):
    """``f(x, y, z)``: ``min(h_max, min (h_i + g max(|x - x_i| - r_i, 0)))`` over ``terms`` (x_i, y_i, z_i, h_i, r_i)."""

    def size(x, y, z):
        best = h_max
        for sx, sy, sz, hi, ri in terms:
            d = sqrt((x - sx) ** 2 + (y - sy) ** 2 + (z - sz) ** 2) - ri
            v = hi + g * d if d > 0.0 else hi
            if v < best:
                best = v
        return best

    return size


def hotness(ratio, *, hot: float = 0.3, ramp: float = 0.1) -> np.ndarray:
    """0 where ``ratio`` (a value over the largest) is below 1 - hot - ramp, 1 from 1 - hot, linear between."""
    return np.clip((np.asarray(ratio, dtype=float) - (1.0 - hot - ramp)) / ramp, 0.0, 1.0)


def von_mises_nodal(result) -> np.ndarray:
    """(P,) nodal von Mises stress in Pa of a FemResult (shell: larger of top and bottom)."""
    pd = result.point_data
    if "von_mises_top_pa" in pd and "von_mises_bottom_pa" in pd:
        return np.maximum(np.asarray(pd["von_mises_top_pa"]), np.asarray(pd["von_mises_bottom_pa"]))
    if "von_mises_pa" in pd:
        return np.asarray(pd["von_mises_pa"], dtype=float)
    raise InputError(f"result of model {result.model!r} carries no nodal von Mises stress")


def _corner_cells(result) -> np.ndarray:
    (kind, conn), = list(result.cells.items())[:1]
    k = {"quad": 4, "triangle": 3, "triangle6": 3, "tetra": 4, "tetra10": 4}.get(kind)
    if k is None:
        raise InputError(f"cannot estimate stress errors on {kind!r} cells")
    return np.asarray(conn)[:, :k]


def stress_indicator(result) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Element indicator of the von Mises stress error, with element centres and sizes.

    The indicator of an element is the range of the recovered nodal von Mises stress over
    its corners (each surface of a shell apart): about h |grad sigma|, the stress error of an
    element of order one, the quantity a Zienkiewicz-Zhu estimator measures as the distance
    between the element's stress and the recovered one.

    Returns
    -------
    eta : (T,) Pa
    centre : (T, 3) m
    size : (T,) m
        Square root of the element's area (shells) or cube root of its volume (solids).
    """
    conn = _corner_cells(result)
    pts = np.asarray(result.points)
    X = pts[conn]
    centre = X.mean(axis=1)
    pd = result.point_data
    if "von_mises_top_pa" in pd:
        fields = [np.asarray(pd["von_mises_top_pa"]), np.asarray(pd["von_mises_bottom_pa"])]
    else:
        fields = [von_mises_nodal(result)]
    eta = np.zeros(len(conn))
    for f in fields:
        v = f[conn]
        eta = np.maximum(eta, v.max(axis=1) - v.min(axis=1))
    if conn.shape[1] == 4 and "tetra" in next(iter(result.cells)):
        vol = np.abs(np.einsum("ij,ij->i", np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), X[:, 3] - X[:, 0])) / 6
        size = np.cbrt(vol)
    else:
        d1 = X[:, 2] - X[:, 0]
        d2 = X[:, -1] - X[:, 1] if conn.shape[1] == 4 else X[:, 1] - X[:, 0]
        area = 0.5 * np.linalg.norm(np.cross(d1, d2), axis=1)
        size = np.sqrt(area)
    return eta, centre, size


def refinement_field(
    result,
    *,
    tol: float,
    stress: float,
    singular_points: np.ndarray,
    radius: float,
    h_max: float,
    ahead: float = 4.0,
    order: float = 2.0,
    hot: float = 0.3,
    rho_min: float = 1.0 / 32.0,
    gradation: float = 0.4,
    singular_exponent: float = 1.0,
    rim: float = 0.25,
    ramp: float = 0.1,
    singular_weights=None,
) -> SizeField:
    """A size field from a pilot solve: fine where the largest stress and its error are.

    Parameters
    ----------
    result : FemResult
        The pilot solve (a uniform mesh of size about ``h_max``).
    tol : float
        Relative error wanted on the largest von Mises stress.
    stress : float
        The largest von Mises stress outside the excluded discs on the pilot, in Pa.
    singular_points : (k, 3)
        Points whose disc of ``radius`` is excluded from the stress quantity.
    radius : float
        Radius of the excluded discs in m.
    h_max : float
        Background size of the field in m (the pilot's size).
    ahead : float
        The field is made for the mesh ``ahead`` times finer (r^2 for the third mesh of a
        sequence of ratio r): its sizes are ``ahead`` times the sizes predicted to meet
        ``tol``, so that the last mesh of the sequence is the one predicted to meet it.
    order : float
        Assumed convergence order of the recovered stress (2: patch-recovered stresses of
        bilinear elements converge at about h^2, measured on the clamped plate; the discs
        around singular points are excluded, and their rims are resolved, see ``rim``).
    hot : float
        Elements count fully when their stress (plus its error) is above ``(1 - hot) * stress``,
        not at all below ``(1 - hot - ramp) * stress``, in proportion between (:func:`hotness`).
    ramp : float
        Width of that transition (relative to ``stress``).
    singular_weights : (k,), optional
        How much each singular point counts (0..1, default 1): its ball's size is
        ``h_max^(1 - w) (rim radius)^w``.
    rho_min : float
        Smallest size relative to the pilot element in one step.
    gradation : float
        See :class:`SizeField`.
    singular_exponent : float
        Exponent of the seeds at singular points (see :meth:`SizeField.scaled`).
    rim : float
        Element size, as a fraction of ``radius``, throughout a ball of radius
        ``(1 + rim) * radius`` around every singular point on the first mesh of the sequence
        (scale 1; mesh k has ``rim * radius / ratio^k``), growing by the gradation outside it.
        The largest stress outside the discs usually lies on a rim (the singular field decays
        away from the point); stresses at a fixed distance from a singularity converge once
        the mesh resolves that distance (interior estimates, Nitsche & Schatz 1974), and the
        nodal values next to the rim must not be recovered from patches that reach the
        singular point. Measured on the pavilion (R = 36 mm at the 240-degree notches of its
        free edges): rim elements of 0.9 R / 0.5 R / 0.4 R / <= 0.3 R gave 3.54 / 3.40 /
        3.37 / 3.23-3.26 MPa, so only rims of about R / 3 or finer are converged; a point
        seed (size growing by the gradation from the point) cannot give better than
        ``gradation * radius`` at the rim, the ball can (about 150 elements per ball at 0.25).
    """
    if not (np.isfinite(tol) and tol > 0):
        raise InputError(f"tol={tol!r} must be a positive relative error")
    eta, centre, size = stress_indicator(result)
    conn = _corner_cells(result)
    vm = von_mises_nodal(result)
    vm_el = vm[conn].max(axis=1)
    singular_points = np.asarray(singular_points, dtype=float).reshape(-1, 3)
    if len(singular_points):
        from scipy.spatial import cKDTree

        tree = cKDTree(singular_points)
        dist = tree.query(centre)[0]
    else:
        dist = np.full(len(centre), np.inf)
    # how much an element counts: 0 below (1 - hot - ramp) of the stress, 1 from (1 - hot) on,
    # linear between, so that the field (and the meshes) change continuously with the pilot's
    # values: a threshold would switch seeds on and off under a round-off change of the geometry
    w = hotness((vm_el + eta) / max(stress, 1e-300), hot=hot, ramp=ramp) * ((dist + size > radius) & (eta > 0))
    rho = ahead * (tol * stress / np.where(eta > 0, eta, np.inf)) ** (1.0 / order)
    rho_eff = 1.0 - w * (1.0 - np.clip(rho, rho_min, 1.0))
    want = rho_eff < 1.0
    seeds = [centre[want]]
    sizes = [size[want] * rho_eff[want]]
    if len(singular_points):
        # every singular point: its disc and rim resolved on every mesh of the sequence
        # (rim * radius throughout the ball on the first), and the singular field around it
        # (u ~ r^lambda, lambda < 1) is what holds back the convergence of the displacement
        # too (measured on the pavilion: refining the re-entrant corners of its free edges
        # moves the largest displacement by 0.7 %, the background by 0.06 %)
        r_eff = max(radius, 1e-3 * h_max)
        wb = np.ones(len(singular_points)) if singular_weights is None else np.asarray(singular_weights, float)
        # a lukewarm point (weight between 0 and 1) gets a ball between the background and the rim size
        seeds.append(singular_points)
        sizes.append(h_max ** (1.0 - wb) * min(h_max, rim * r_eff) ** wb)
    exponents = np.concatenate([np.ones(len(seeds[0]))] + [np.full(len(x), singular_exponent) for x in seeds[1:]])
    radii = np.concatenate([np.zeros(len(seeds[0]))] + [np.full(len(x), (1.0 + rim) * radius) for x in seeds[1:]])
    seeds = np.concatenate(seeds)
    sizes = np.concatenate(sizes)
    return SizeField(seeds, sizes, gradation, h_max, exponents, radii)
