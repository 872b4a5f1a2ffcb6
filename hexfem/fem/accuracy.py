"""Accuracy-targeted analysis: mesh sequences, observed order, Richardson, GCI, model choice.

The discretisation error of a quantity f is estimated from three meshes of sizes
h1 < h2 < h3 (Celik et al. 2008, "Procedure for estimation and reporting of uncertainty due
to discretization in CFD applications", J. Fluids Eng. 130; Roache 1998):

* r21 = h2 / h1, r32 = h3 / h2, e21 = f2 - f1, e32 = f3 - f2, s = sign(e32 / e21);
* observed order p from the fixed point of
  p = |ln|e32 / e21| + q(p)| / ln r21, q(p) = ln((r21^p - s) / (r32^p - s)) (for a constant
  ratio r: p = ln((f3 - f2) / (f2 - f1)) / ln r);
* Richardson extrapolation f_ext = (r21^p f1 - f2) / (r21^p - 1);
* grid convergence index of the fine mesh GCI = 1.25 |e21 / f1| / (r21^p - 1), the error
  estimate reported.

The order used in the extrapolation and the GCI is the observed one, but never above the
element's theoretical order (a conservative choice: a larger p would shrink the estimate).
Oscillating sequences (s < 0) get the half-range of the three values times a safety factor
3 instead. Representative mesh sizes are h = sqrt(area / elements), so that the ratio is
measured on the meshes gmsh produced, not taken from the sizes asked for.

The quantities are the largest displacement magnitude and the largest von Mises stress; the
stress is taken outside discs of radius R (default 3 plate thicknesses) around the points
where the elastic solution is singular: point supports, the ends of supported lines where a
free edge begins, corners of supported edges (concentrated corner reactions), re-entrant
corners of the boundary, reflex corners of the parts (interior angle above 180 degrees, also
at interior vertices where other parts join them along folds: Williams 1952, a plate wedge
of opening above pi is singular) and point loads. There the stress of a
plate grows without bound as the mesh is refined (a point force in plane stress gives
sigma ~ 1/r; Reissner-Mindlin plates under a point force also have an unbounded
displacement, ~ log(1/r)), so no mesh sequence converges to a value; the estimate then
measures the rest of the structure, and the report states the excluded discs. Within a few
thicknesses of a point force plate theory does not hold anyway.

Outside the discs the singular field still decays from the rim, so the largest stress
outside them usually lies on a rim: the quantity is the stress at the distance R from the
singular point, which converges (stresses at a fixed distance from a singularity converge at
the rate the mesh resolves that distance: interior estimates, Nitsche & Schatz 1974), but
only on meshes whose elements at the rim are small against R, so that the nodal values next
to the rim are not recovered from patches that reach the singular point. On the pavilion
(R = 36 mm at the 240-degree notches of its free edges) rim elements of 0.9, 0.5, 0.4 and
<= 0.3 R gave 3.54, 3.40, 3.37 and 3.23-3.26 MPa. The graded field therefore refines a ball
of radius 1.25 R around every singular point to R / 4 on the first mesh
(:func:`hexfem.fem.adapt.refinement_field`, ``rim``), every mesh reports the size of the
elements crossing the rims where the stress is high (``rim_h_m``), and the stress estimate
uses only the meshes with ``rim_h_m`` <= R / 2 (:func:`rim_resolved`), with a note naming
the others.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConvergenceError, ConvergenceWarning, InputError
from .problem import Loads, Structure, Support
from .results import FemResult

__all__ = [
    "SAFETY",
    "QUANTITIES",
    "ConvergenceEstimate",
    "grid_convergence",
    "SingularSet",
    "singular_set",
    "quantities",
    "ModelChoice",
    "choose_model",
    "TargetedAnalysis",
    "targeted_analysis",
    "representative_size",
    "condition_estimate",
    "rim_resolved",
    "sequence_estimates",
]

log = logging.getLogger("hexfem")

#: Safety factor of the grid convergence index with three meshes (Roache; Celik 2008).
SAFETY = 1.25
#: Safety factor with two meshes or an oscillating sequence (Roache).
SAFETY_TWO = 3.0
#: The quantities that matter, with the unit suffix of their JSON keys.
QUANTITIES = {"max_displacement": "m", "max_von_mises": "pa"}
#: Rims of excluded discs count in ``rim_h`` where their stress is within this share of the
#: largest stress outside the discs (the rims on which the largest stress may lie).
RIM_HOT = 0.3
#: A mesh resolves the rims when ``rim_h`` is at most this share of the radius: only then is
#: the stress on a rim converged (see :func:`hexfem.fem.adapt.refinement_field`, ``rim``).
RIM_RESOLVED = 0.5
#: Default refinement ratio of a mesh sequence.
SEQUENCE_RATIO = float(np.sqrt(2.0))
#: Theoretical orders (h^p) of the quantities per element.
THEORETICAL_ORDER = {
    ("shell", 1): {"max_displacement": 2.0, "max_von_mises": 2.0},
    ("solid", 2): {"max_displacement": 3.0, "max_von_mises": 2.0},
    ("solid", 1): {"max_displacement": 2.0, "max_von_mises": 1.0},
}
#: A shell is accurate while (t / w)^2 (the Reissner-Mindlin / 3-D difference) is below the
#: tolerance, w the width of the part (4 area / perimeter) and t its thickness.
SHELL_MODEL_ERROR = "(thickness / width)^2"


# ============================================================================ estimates
@dataclass(frozen=True, eq=False)
class ConvergenceEstimate:
    """Discretisation error of one quantity from a mesh sequence.

    Attributes
    ----------
    quantity : str
    h : tuple of float
        Representative sizes of the meshes used, coarse to fine (m).
    values : tuple of float
        The quantity on those meshes.
    ratios : tuple of float
        (r32, r21): coarse/middle and middle/fine size ratios (Celik's numbering: 1 = fine).
    observed_order : float or None
        p from the three finest meshes (None with fewer than three or when the differences
        vanish or oscillate).
    theoretical_order : float or None
    order_used : float or None
        The order in the extrapolation and the GCI.
    extrapolated : float or None
        Richardson extrapolation.
    gci : float
        Grid convergence index of the finest mesh (relative): the error estimate.
    behaviour : str
        'monotone', 'oscillatory', 'divergent' (differences growing: p <= 0), 'converged'
        (differences at round-off) or 'single' (one mesh: no estimate, gci = inf).
    safety : float
    """

    quantity: str
    h: tuple
    values: tuple
    ratios: tuple
    observed_order: float | None
    theoretical_order: float | None
    order_used: float | None
    extrapolated: float | None
    gci: float
    behaviour: str
    safety: float

    @property
    def fine(self) -> float:
        return float(self.values[-1])

    @property
    def relative_change(self) -> float:
        """|f_fine - f_previous| / |f_fine| (0 with one mesh)."""
        if len(self.values) < 2 or self.values[-1] == 0:
            return 0.0
        return abs(self.values[-1] - self.values[-2]) / abs(self.values[-1])

    def to_dict(self) -> dict:
        return {
            "quantity": self.quantity,
            "h_m": list(self.h),
            "values": list(self.values),
            "ratios": list(self.ratios),
            "observed_order": self.observed_order,
            "theoretical_order": self.theoretical_order,
            "order_used": self.order_used,
            "extrapolated": self.extrapolated,
            "gci": self.gci,
            "relative_change": self.relative_change,
            "behaviour": self.behaviour,
            "safety_factor": self.safety,
        }


def _celik_order(e21, e32, r21, r32, *, iterations: int = 100) -> float:
    """Fixed point of Celik's observed-order equation (s > 0 assumed by the caller)."""
    s = np.sign(e32 / e21)
    ratio = abs(e32 / e21)
    p = abs(np.log(ratio)) / np.log(r21)  # constant-ratio start
    for _ in range(iterations):
        with np.errstate(all="ignore"):
            q = np.log((r21**p - s) / (r32**p - s))
            p_new = abs(np.log(ratio) + q) / np.log(r21)
        if not np.isfinite(p_new):
            break
        if abs(p_new - p) < 1e-10 * max(1.0, abs(p)):
            p = p_new
            break
        p = p_new
    return float(p)


def grid_convergence(
    h,
    values,
    *,
    quantity: str = "",
    theoretical_order: float | None = None,
    safety: float = SAFETY,
    roundoff: float = 1e-10,
) -> ConvergenceEstimate:
    """Observed order, Richardson extrapolation and GCI from a mesh sequence.

    Parameters
    ----------
    h : sequence of float
        Representative mesh sizes (any order); the three finest are used.
    values : sequence of float
        The quantity on those meshes.
    theoretical_order : float, optional
        Upper bound of the order used (and the order with two meshes).
    safety : float
        GCI safety factor with three meshes (1.25).
    roundoff : float
        Relative differences below this count as converged.
    """
    h = np.asarray(h, dtype=float).ravel()
    f = np.asarray(values, dtype=float).ravel()
    if len(h) != len(f) or len(h) == 0:
        raise InputError(f"grid_convergence needs as many sizes as values, got {len(h)} and {len(f)}")
    if not (np.all(np.isfinite(h)) and np.all(h > 0) and np.all(np.isfinite(f))):
        raise InputError("grid_convergence needs positive finite sizes and finite values")
    order = np.argsort(-h)  # coarse to fine
    h, f = h[order], f[order]
    pth = None if theoretical_order is None else float(theoretical_order)
    if len(h) == 1:
        return ConvergenceEstimate(quantity, (float(h[0]),), (float(f[0]),), (), None, pth, None, None,
                                   float("inf"), "single", safety)
    scale = max(abs(f[-1]), 1e-300)
    if len(h) == 2:
        r = h[0] / h[1]
        e = f[1] - f[0]
        p = pth if pth is not None else 1.0
        if abs(e) <= roundoff * scale:
            return ConvergenceEstimate(quantity, tuple(h), tuple(f), (float(r),), None, pth, p, float(f[1]),
                                       0.0, "converged", SAFETY_TWO)
        gci = SAFETY_TWO * abs(e / scale) / (r**p - 1)
        return ConvergenceEstimate(quantity, tuple(h), tuple(f), (float(r),), None, pth, p,
                                   float(f[1] + (f[1] - f[0]) / (r**p - 1)), float(gci), "monotone", SAFETY_TWO)
    h3, h2, h1 = h[-3:]
    f3, f2, f1 = f[-3:]
    r21, r32 = h2 / h1, h3 / h2
    if r21 <= 1.0 + 1e-9 or r32 <= 1.0 + 1e-9:
        raise InputError(f"grid_convergence needs distinct mesh sizes, got {h[-3:].tolist()}")
    e21, e32 = f1 - f2, f2 - f3
    hh, ff = tuple(float(x) for x in h), tuple(float(x) for x in f)
    rr = (float(r32), float(r21))
    if abs(e21) <= roundoff * scale and abs(e32) <= roundoff * scale:
        return ConvergenceEstimate(quantity, hh, ff, rr, None, pth, None, float(f1), 0.0, "converged", safety)
    if abs(e21) <= roundoff * scale:
        # the last step changed nothing: converged at the fine mesh to round-off
        return ConvergenceEstimate(quantity, hh, ff, rr, None, pth, None, float(f1),
                                   float(abs(e21) / scale), "converged", safety)
    if e32 == 0.0 or np.sign(e32 / e21) < 0:
        # oscillatory: half the range of the three values, safety factor 3 (Roache)
        gci = SAFETY_TWO * 0.5 * (max(f1, f2, f3) - min(f1, f2, f3)) / scale
        return ConvergenceEstimate(quantity, hh, ff, rr, None, pth, None, None, float(gci), "oscillatory", SAFETY_TWO)
    if abs(e21) >= abs(e32):
        # differences not shrinking: a divergent (or stagnating) sequence, p <= 0
        p_neg = float(np.log(abs(e32 / e21)) / np.log(r21))
        return ConvergenceEstimate(quantity, hh, ff, rr, p_neg, pth, None, None, float("inf"), "divergent", safety)
    p_obs = _celik_order(e21, e32, r21, r32)
    p_used = p_obs if pth is None else min(p_obs, pth)
    fac = r21**p_used - 1.0
    ext = (r21**p_used * f1 - f2) / fac
    gci = safety * abs(e21 / scale) / fac
    return ConvergenceEstimate(quantity, hh, ff, rr, float(p_obs), pth, float(p_used), float(ext), float(gci),
                               "monotone", safety)


def representative_size(result: FemResult, structure: Structure) -> float:
    """sqrt(area / elements) in m (Celik's representative mesh size for surface meshes).

    Solid elements are counted per through-thickness column, so that the size is comparable
    with the shell's and scales like the in-plane element size.
    """
    area = float(structure.mesh.face_areas.sum())
    n = result.elements
    layers = int(result.solver.get("layers", 1)) if result.model.startswith("solid") else 1
    if result.model.startswith("solid"):
        n = n / (3.0 * layers)  # three tetrahedra per prism and layer
    return float(np.sqrt(area / max(n, 1)))


def condition_estimate(K) -> dict:
    """Conditioning of a sparse SPD stiffness: 1-norm condition estimate and pivot ratio.

    cond_1(K) = |K|_1 |K^-1|_1 with |K^-1|_1 from Hager-Higham's estimator (scipy's
    ``onenormest``) on solves with a SuperLU factorisation; the pivot ratio is
    max |u_ii| / min |u_ii| of its diagonal (symmetric mode: the Cholesky pivots squared).
    For moderate sizes (a few 10^4 DOFs): it factorises K once more.

    Returns
    -------
    dict
        'condition_1norm', 'pivot_ratio', 'n', and 'digits_lost' (log10 of the condition).
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import LinearOperator, onenormest

    from ..linalg import superlu_ldl

    K = sp.csc_matrix(K)
    n = K.shape[0]
    lu = superlu_ldl(K)
    inv = LinearOperator((n, n), matvec=lu.solve, rmatvec=lambda b: lu.solve(b, trans="T"), dtype=float)
    norm = float(abs(K).sum(axis=0).max())
    cond = norm * float(onenormest(inv))
    d = np.abs(lu.U.diagonal())
    return {"condition_1norm": cond, "pivot_ratio": float(d.max() / d.min()), "n": int(n),
            "digits_lost": float(np.log10(cond))}


# ============================================================================ quantities
@dataclass(frozen=True, eq=False)
class SingularSet:
    """Points where the elastic solution is singular, with what makes them so.

    Attributes
    ----------
    points : (k, 3)
    kinds : (k,) str
        'point-support', 'support-end' (a supported line meets a free edge), 'support-corner'
        (two supported edges meet at an angle), 're-entrant-corner' (of the boundary),
        'reflex-corner' (a part's interior angle above 180 degrees, on the boundary or where
        folded parts join) or 'point-load'.
    radius : float
        Radius in m of the disc excluded around every point from the stress quantity.
    """

    points: np.ndarray
    kinds: np.ndarray
    radius: float

    def distance(self, xyz) -> np.ndarray:
        """(n,) distance in m from every point to the nearest singular point (inf if none)."""
        xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
        if not len(self.points):
            return np.full(len(xyz), np.inf)
        from scipy.spatial import cKDTree

        return cKDTree(self.points).query(xyz)[0]

    def summary(self) -> dict:
        kinds, counts = np.unique(self.kinds, return_counts=True) if len(self.kinds) else ([], [])
        return {
            "rule": "largest von Mises stress taken outside discs of radius_m around point "
                    "supports, ends of supported lines meeting a free edge, corners of "
                    "supported edges, re-entrant boundary corners, reflex corners of parts "
                    "(interior angle above 180 degrees) and point loads (the "
                    "stress is singular or concentrated there); sampled at the nodes outside "
                    "and where element edges cross the rims, which the graded mesh resolves "
                    "(rim_h_m of each mesh: elements crossing the rims)",
            "radius_m": float(self.radius),
            "count": int(len(self.points)),
            "kinds": {str(k): int(c) for k, c in zip(kinds, counts)},
            "points_m": np.asarray(self.points).round(6).tolist(),
        }


def _boundary_angles(mesh) -> tuple[np.ndarray, np.ndarray]:
    """Boundary vertices and the sum of the corner angles of the faces at each."""
    idx = mesh.face_indices
    off = mesh.face_offsets
    sizes = np.diff(off)
    pos = np.arange(len(idx)) - np.repeat(off[:-1], sizes)
    start = np.repeat(off[:-1], sizes)
    nxt = idx[start + (pos + 1) % np.repeat(sizes, sizes)]
    prv = idx[start + (pos - 1) % np.repeat(sizes, sizes)]
    v = mesh.vertices
    a = v[nxt] - v[idx]
    b = v[prv] - v[idx]
    cos = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
    ang = np.arccos(np.clip(cos, -1.0, 1.0))
    total = np.bincount(idx, weights=ang, minlength=mesh.n_vertices)
    bv = np.asarray(mesh.boundary_vertices)
    return bv, total[bv]


def _reflex_corners(mesh, *, angle: float = 1e-3, fold: float = 1e-3) -> np.ndarray:
    """Vertices where a face has a reflex corner (interior angle above pi (1 + ``angle``)).

    The angle is measured in the face's own plane (:func:`hexfem.planarization.face_convexity`).
    A re-entrant corner of a plate is singular (Williams 1952: the stress grows like
    r^(lambda - 1), lambda < 1, at wedges of opening above pi), also where other plates join
    its edges along folds, which support those edges like a line support. Interior vertices
    whose faces all lie in one plane (fold angles below ``fold`` rad) are left out: there the
    material is continuous and the corner of a part's outline is not a corner of the plate.
    """
    from ..planarization.stage import face_convexity

    conv = face_convexity(mesh, angle_tol=float(np.sin(np.pi * angle)))
    corner_v = mesh.face_indices
    if not np.any(conv.reflex):
        return np.zeros(0, dtype=np.int64)
    corner_f = np.repeat(np.arange(mesh.n_faces), mesh.face_sizes)
    n = mesh.face_normals[corner_f]
    nv = mesh.n_vertices
    mean = np.stack([np.bincount(corner_v, weights=n[:, c], minlength=nv) for c in range(3)], axis=1)
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-300)
    dmin = np.full(nv, np.inf)
    np.minimum.at(dmin, corner_v, np.einsum("ij,ij->i", n, mean[corner_v]))
    flat = dmin > np.cos(fold)
    flat[np.asarray(mesh.boundary_vertices, dtype=np.int64)] = False
    v = np.unique(corner_v[conv.reflex])
    return v[~flat[v]]


def singular_set(structure: Structure, supports, loads: Loads, *, radius: float | None = None) -> SingularSet:
    """The points of ``structure`` where stresses are singular (see the module notes).

    Parameters
    ----------
    radius : float, optional
        Excluded radius in m (default three times the largest thickness).
    """
    supports = [supports] if isinstance(supports, Support) else list(supports)
    mesh = structure.mesh
    lo, hi = mesh.bounding_box
    size = float(np.max(hi - lo)) or 1.0
    tol = 1e-6 * size
    r = 3.0 * float(np.max(structure.thickness)) if radius is None else float(radius)
    if not (np.isfinite(r) and r >= 0):
        raise InputError(f"singular_radius={radius!r} must be a non-negative length in m")
    pts, kinds = [], []
    seg_ends = []
    for s in supports:
        if len(s.points):
            pts.append(np.asarray(s.points, float))
            kinds += ["point-support"] * len(s.points)
        if len(s.segments):
            seg_ends.append(np.asarray(s.segments, float).reshape(-1, 3))
    # boundary edges held by a support (both ends and the middle held)
    e = mesh.edges[mesh.boundary_edge_mask]
    a, b = mesh.vertices[e[:, 0]], mesh.vertices[e[:, 1]]
    held = np.zeros(len(e), dtype=bool)
    for s in supports:
        if not any(s.fixed[:3]):
            continue
        held |= s.node_mask(a, tol=tol) & s.node_mask(b, tol=tol) & s.node_mask(0.5 * (a + b), tol=tol)
    if len(e):
        nv = mesh.n_vertices
        n_held = np.bincount(e[held].ravel(), minlength=nv)
        n_free = np.bincount(e[~held].ravel(), minlength=nv)
        ends = np.flatnonzero((n_held > 0) & (n_free > 0))
        if ends.size:
            pts.append(mesh.vertices[ends])
            kinds += ["support-end"] * len(ends)
        # corners of a supported boundary (two held edges meeting at an angle): a simply
        # supported plate's corner carries a concentrated reaction (Kirchhoff's 2 M_xy),
        # spread by shear deformation over a few thicknesses
        he = e[held]
        if len(he):
            d = mesh.vertices[he[:, 1]] - mesh.vertices[he[:, 0]]
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            corner = np.flatnonzero(n_held == 2)
            if corner.size:
                # the two held edges of each such vertex: directions pointing away from it
                rows = np.concatenate([he[:, 0], he[:, 1]])
                dirs = np.concatenate([d, -d])
                order = np.argsort(rows, kind="stable")
                rows, dirs = rows[order], dirs[order]
                start = np.searchsorted(rows, corner)
                cos = np.einsum("ij,ij->i", dirs[start], dirs[start + 1])
                bent = corner[cos > -1.0 + 1e-6]
                if bent.size:
                    pts.append(mesh.vertices[bent])
                    kinds += ["support-corner"] * len(bent)
    if seg_ends:
        # segment ends met by one segment only (lines across a part or along its edge)
        ends = np.concatenate(seg_ends)
        key = np.round(ends / tol).astype(np.int64)
        _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        lone = ends[cnt[inv.ravel()] == 1]
        if len(lone):
            pts.append(lone)
            kinds += ["support-end"] * len(lone)
    bv, angle = _boundary_angles(mesh)
    re = bv[angle > np.pi * (1 + 1e-3)]
    if re.size:
        pts.append(mesh.vertices[re])
        kinds += ["re-entrant-corner"] * len(re)
    rc = _reflex_corners(mesh)
    if rc.size:
        pts.append(mesh.vertices[rc])
        kinds += ["reflex-corner"] * len(rc)
    if len(loads.point_loads):
        pts.append(np.asarray(loads.point_loads, float)[:, :3])
        kinds += ["point-load"] * len(loads.point_loads)
    if pts:
        P = np.concatenate(pts)
        K = np.array(kinds)
        key = np.round(P / tol).astype(np.int64)
        _, first = np.unique(key, axis=0, return_index=True)
        first = np.sort(first)
        P, K = P[first], K[first]
    else:
        P, K = np.zeros((0, 3)), np.zeros(0, dtype="<U17")
    return SingularSet(P, K, r)


def quantities(result: FemResult, singular: SingularSet) -> dict:
    """The quantities that matter on one result.

    Returns
    -------
    dict
        'max_displacement' (m, over every node), 'max_von_mises' (Pa, nodal recovered
        stress outside the excluded discs, and on their rims: interpolated linearly where
        element edges cross them), 'max_von_mises_all' (Pa, every node) and
        'max_von_mises_at' (m, where the largest stress outside the discs is) and 'rim_h'
        (m, the largest size of the elements crossing a disc's rim whose stress is within
        ``RIM_HOT`` of the largest, 0 if none: the rims are resolved when it is at most
        ``RIM_RESOLVED`` times the radius).
    """
    from .adapt import _corner_cells, stress_indicator, von_mises_nodal

    vm = von_mises_nodal(result)
    pts = np.asarray(result.points)
    R = singular.radius
    d = singular.distance(pts)
    outside = d > R
    if not np.any(outside):
        raise InputError(
            f"every node lies within singular_radius={R:.3g} m of a singular point; "
            "give a smaller singular_radius"
        )
    i = int(np.argmax(np.where(outside, vm, -np.inf)))
    best, at = float(vm[i]), pts[i]
    rim_h = 0.0
    if len(singular.points) and R > 0:
        # the largest stress often lies on a disc's rim: sample the nodal field where element
        # edges cross the rim, so that the value does not hang on how near a node happens to be
        c = _corner_cells(result)
        k = c.shape[1]
        pairs = [(a, b) for a in range(k) for b in range(a + 1, k)] if k == 4 and "tetra" in next(iter(result.cells)) \
            else [(a, (a + 1) % k) for a in range(k)]
        e = np.concatenate([c[:, [a, b]] for a, b in pairs])
        da, db = d[e[:, 0]], d[e[:, 1]]
        cross = (np.minimum(da, db) < R) & (np.maximum(da, db) >= R)
        if np.any(cross):
            e, da, db = e[cross], da[cross], db[cross]
            w = (R - da) / (db - da)
            v = vm[e[:, 0]] + w * (vm[e[:, 1]] - vm[e[:, 0]])
            j = int(np.argmax(v))
            if v[j] > best:
                best = float(v[j])
                at = pts[e[j, 0]] + w[j] * (pts[e[j, 1]] - pts[e[j, 0]])
        # the rims that matter: crossed by elements whose stress reaches within RIM_HOT of the
        # largest (rims in low-stress regions, e.g. a clamped plate's corners, need no resolving)
        dc = d[c]
        crossing = (dc.min(axis=1) < R) & (dc.max(axis=1) >= R) & (vm[c].max(axis=1) >= (1.0 - RIM_HOT) * best)
        if np.any(crossing):
            rim_h = float(stress_indicator(result)[2][crossing].max())
    return {
        "max_displacement": result.max_displacement,
        "max_von_mises": best,
        "max_von_mises_all": float(vm.max()),
        "max_von_mises_at": np.asarray(at).tolist(),
        "rim_h": rim_h,
    }


# ============================================================================ model choice
@dataclass(frozen=True)
class ModelChoice:
    """The model, element order and the reason for them."""

    model: str
    order: int
    element: str
    reason: str
    shell_model_error: float
    slenderness_min: float

    def to_dict(self) -> dict:
        return {
            "model": self.model, "order": self.order, "element": self.element, "reason": self.reason,
            "shell_model_error": self.shell_model_error, "slenderness_min": self.slenderness_min,
        }


def part_widths(structure: Structure) -> np.ndarray:
    """(F,) width of every part, 4 area / perimeter (a square's side, a hexagon's width)."""
    mesh = structure.mesh
    f = np.repeat(np.arange(mesh.n_faces), mesh.face_sizes)
    he = mesh.halfedges
    length = np.linalg.norm(mesh.vertices[he[:, 1]] - mesh.vertices[he[:, 0]], axis=1)
    perim = np.bincount(mesh.halfedge_face, weights=length, minlength=mesh.n_faces)
    del f
    return 4.0 * mesh.face_areas / np.maximum(perim, 1e-300)


def choose_model(structure: Structure, *, tol: float, model: str = "auto", order: int | None = None) -> ModelChoice:
    """Shell for thin parts, solid (TetP2) where the thickness makes plate theory too rough.

    The flat shell (Reissner-Mindlin) differs from 3-D elasticity by about (t / w)^2 of the
    thickest part relative to its width (the size of the thickness terms the theory
    neglects); the shell is chosen while that is below ``tol``, the solid otherwise. Linear
    tetrahedra are never chosen (they lock in bending, -33 % at a/t = 10, and
    volumetrically as nu -> 0.5); the flat shell has order 1 (bilinear MITC4).
    """
    if model not in ("auto", "shell", "solid"):
        raise InputError(f"model={model!r} is not allowed; use 'auto', 'shell' or 'solid'")
    w = part_widths(structure)
    slender = w / structure.thickness
    err = float(np.max((structure.thickness / w) ** 2))
    smin = float(slender.min())
    if model == "auto":
        if err <= tol:
            model, reason = "shell", (f"thin parts: width/thickness >= {smin:.3g}, shell model error "
                                      f"{SHELL_MODEL_ERROR} = {err:.2g} <= tol {tol:g}")
        else:
            model, reason = "solid", (f"thick parts: shell model error {SHELL_MODEL_ERROR} = {err:.2g} "
                                      f"> tol {tol:g} (width/thickness down to {smin:.3g})")
    else:
        reason = f"model {model!r} requested (shell model error {SHELL_MODEL_ERROR} = {err:.2g})"
    if model == "shell":
        if order not in (None, 1):
            raise InputError(f"order={order!r} is not available for the shell (MITC4 is bilinear: order 1)")
        return ModelChoice("shell", 1, "shell-mitc4", reason, err, smin)
    if order not in (None, 2):
        raise InputError(
            f"order={order!r}: accuracy-targeted solids use quadratic tetrahedra (order 2); linear "
            "ones lock in bending and as nu -> 0.5"
        )
    return ModelChoice("solid", 2, "solid-tetp2", reason, err, smin)


# ============================================================================ targeted analysis
@dataclass(frozen=True, eq=False)
class TargetedAnalysis:
    """An analysis refined until the estimated error of its quantities is below ``tol``.

    Attributes
    ----------
    result : FemResult
        The finest mesh of the sequence (the one the estimates refer to).
    estimates : dict[str, ConvergenceEstimate]
    rows : list of dict
        One per mesh: level, scale, mesh_size_m (background), h_m (representative), dofs,
        elements, mesh_s, assemble_s, solve_s, post_s, total_s, the quantities, equilibrium
        error and the solver's backward error.
    chosen : dict
        model, order, element, mesh_size_m, refinement, size field, reason.
    singular : SingularSet
    tol : float
        The displacement's tolerance (the ``tol`` asked for).
    tol_met : bool
        Every wanted quantity's estimate is within its tolerance.
    notes : tuple of str
    time_s : float
    pilot : dict
        The pilot solve's row (adaptive refinement only).
    size_field : SizeField or None
        The graded field at scale 1 (the sequence's level k uses ``size_field.scaled(r^-k)``).
    tols : dict
        Tolerance of every quantity ('max_displacement': ``tol``, 'max_von_mises':
        ``stress_tol``, which defaults to ``tol``).
    """

    result: FemResult
    estimates: dict
    rows: list
    chosen: dict
    singular: SingularSet
    tol: float
    tol_met: bool
    notes: tuple = ()
    time_s: float = 0.0
    pilot: dict = field(default_factory=dict)
    size_field: object = None
    tols: dict = field(default_factory=dict)

    def refined(self, levels: int = 1):
        """The size field (or uniform size) of the mesh ``levels`` finer than the finest.

        Returns ``(mesh_size_m, size_field or None)`` for ``_solve``-style reruns (e.g. a
        reference solution one level beyond the sequence).
        """
        ratio = float(self.chosen["ratio"])
        k = len(self.rows) - 1 + int(levels)
        h = float(self.chosen["start_mesh_size_m"]) * ratio**-k
        fld = None if self.size_field is None else self.size_field.scaled(ratio**-k)
        return h, fld

    def error_estimate(self) -> dict:
        """JSON-ready error estimate (the ``error_estimate`` key of results.json)."""
        est = self.estimates
        out = {
            "tol": self.tol,
            "tols": {k: float(v) for k, v in self.tols.items()},
            "tol_met": self.tol_met,
            "method": "grid convergence index (Roache; Celik et al. 2008) of the finest mesh: "
                      "observed order and Richardson extrapolation from the last three meshes "
                      f"of a geometric sequence, safety factor {SAFETY}",
        }
        for name, unit in QUANTITIES.items():
            if name in est:
                out[f"{name}_rel"] = est[name].gci
        out["observed_order"] = {k: e.observed_order for k, e in est.items()}
        out["gci"] = {k: e.gci for k, e in est.items()}
        out["extrapolated"] = {f"{k}_{QUANTITIES[k]}": e.extrapolated for k, e in est.items()}
        out["fine"] = {f"{k}_{QUANTITIES[k]}": e.fine for k, e in est.items()}
        out["behaviour"] = {k: e.behaviour for k, e in est.items()}
        out["quantities"] = {k: e.to_dict() for k, e in est.items()}
        out["excluded"] = self.singular.summary()
        out["notes"] = list(self.notes)
        return out

    def summary(self) -> dict:
        return {"error_estimate": self.error_estimate(), "chosen": dict(self.chosen),
                "sequence": [dict(r) for r in self.rows], "time_s": self.time_s}


def default_start_size(structure: Structure) -> float:
    """Coarsest mesh of a sequence: a third of the mean part edge, at most an eighth of the size.

    (About five elements across a hexagonal panel: coarser pilots place the graded field
    poorly, measured on the pavilion.)
    """
    mesh = structure.mesh
    lo, hi = mesh.bounding_box
    return float(min(np.mean(mesh.edge_lengths) / 3.0, np.max(hi - lo) / 8.0))


def _solve(choice: ModelChoice, structure, supports, loads, *, h, size_field, solver):
    if choice.model == "shell":
        from .meshing import mesh_parts
        from .shell import solve_shell

        t0 = time.perf_counter()
        surface = mesh_parts(structure.mesh, mesh_size=h, element="quad", size_field=size_field)
        t_mesh = time.perf_counter() - t0
        res = solve_shell(structure, supports, loads, surface=surface, solver=solver)
        res.timings["mesh"] = t_mesh  # gmsh and the size field
        return res
    from .solid import solve_solid

    return solve_solid(structure, supports, loads, mesh_size=h, order=choice.order)


def _row(level, scale, h, res, structure, q, t_total):
    t = res.timings
    return {
        "level": level,
        "scale": scale,
        "mesh_size_m": h,
        "h_m": representative_size(res, structure),
        "dofs": int(res.dofs),
        "elements": int(res.elements),
        "mesh_s": float(t.get("mesh", 0.0)),
        "assemble_s": float(t.get("assemble", 0.0)),
        "solve_s": float(t.get("solve", 0.0)),
        "post_s": float(t.get("post", 0.0)),
        "total_s": float(t_total),
        "max_displacement_m": q["max_displacement"],
        "max_von_mises_pa": q["max_von_mises"],
        "max_von_mises_all_pa": q["max_von_mises_all"],
        "max_von_mises_at_m": q["max_von_mises_at"],
        "rim_h_m": q["rim_h"],
        "equilibrium_error": float(res.equilibrium_error),
        "backward_error": float(res.solver.get("backward_error", np.nan)),
    }


def rim_resolved(rows, singular: SingularSet) -> list:
    """The rows whose elements across the rims of the excluded discs are at most R / 2.

    Only on those is the stress on a rim converged (``RIM_RESOLVED``; see the module notes);
    every row counts when nothing is excluded.
    """
    R = singular.radius
    if not (len(singular.points) and R > 0):
        return list(rows)
    return [r for r in rows if r["rim_h_m"] <= RIM_RESOLVED * R * (1.0 + 1e-9)]


def sequence_estimates(rows, theoretical: dict, singular: SingularSet) -> dict:
    """Grid convergence of every quantity; the stress from the rim-resolved meshes only.

    Meshes with coarser rims sample the rim from nodal values recovered next to the singular
    point: measured on the pavilion, a sequence with rim elements of 1.4 R, 0.8 R and 0.4 R
    gave GCI 2.55 % (observed order 2.1) on a value 4-6 % above the limit of sequences whose
    rims are all resolved.
    """
    out = {}
    for name, unit in QUANTITIES.items():
        use = list(rows)
        if name == "max_von_mises":
            use = rim_resolved(rows, singular) or use[-1:]  # none resolved: no estimate yet
        out[name] = grid_convergence([r["h_m"] for r in use], [r[f"{name}_{unit}"] for r in use],
                                     quantity=name, theoretical_order=theoretical[name])
    return out


def _relative_tol(name: str, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}={value!r} is not a number; give a relative error such as 0.01") from None
    if not (np.isfinite(value) and 0 < value < 1):
        raise InputError(f"{name}={value!r} is not allowed; give a relative error between 0 and 1 (e.g. 0.01)")
    return value


def targeted_analysis(
    structure: Structure,
    supports,
    loads: Loads,
    *,
    tol: float,
    stress_tol: float | None = None,
    model: str = "auto",
    order: int | None = None,
    refine: str = "auto",
    mesh_size: float | None = None,
    ratio: float = SEQUENCE_RATIO,
    singular_radius: float | None = None,
    quantities_wanted=tuple(QUANTITIES),
    max_dofs: int = 400_000,
    max_levels: int = 6,
    solver: str = "auto",
    on_fail: str = "warn",
) -> TargetedAnalysis:
    """Refine a mesh sequence until the estimated errors of the quantities are below ``tol``.

    Parameters
    ----------
    structure, supports, loads
        The problem (see :mod:`hexfem.fem.problem`).
    tol : float
        Relative error wanted on the largest displacement and (unless ``stress_tol`` is
        given) the largest von Mises stress outside the discs around singular points, e.g. 0.01.
    stress_tol : float, optional
        Relative error wanted on that stress when it differs from the displacement's: where
        the largest stress is governed by a singular point nearby (it lies on a rim, see the
        module notes) it converges more slowly than the displacement, and engineering checks
        usually accept a looser target for it than for the deflection.
    model : {'auto', 'shell', 'solid'}
        'auto' picks with :func:`choose_model`.
    refine : {'auto', 'adaptive', 'uniform'}
        'adaptive' (the shell's default): a pilot solve at ``mesh_size`` places a graded size
        field where the largest stress and its error are (:mod:`hexfem.fem.adapt`), and the
        sequence scales that field by 1/ratio per level. 'uniform': uniform meshes of size
        ``mesh_size / ratio^k`` (the solid's only option).
    mesh_size : float, optional
        Size of the coarsest mesh in m (default :func:`default_start_size`).
    ratio : float
        Refinement ratio between successive meshes (1.3 ... 4; Celik 2008 asks at least 1.3).
        The default sqrt(2) doubles the elements per level: the three meshes of an estimate
        (the observed order, and a check that the sequence is monotone) span a factor 4 in
        elements instead of 16 with ratio 2, so the finest mesh a DOF budget allows can be
        the third of a sequence.
    singular_radius : float, optional
        Radius of the discs excluded from the stress (default three thicknesses).
    quantities_wanted : sequence of str
        Which of 'max_displacement', 'max_von_mises' must meet ``tol``.
    max_dofs : int
        No mesh with more degrees of freedom is solved (the next level is predicted from
        the last one, ratio^2 more DOFs).
    max_levels : int
        Largest number of meshes in the sequence.
    on_fail : {'warn', 'raise'}
        When ``tol`` is not reached within the limits: a ConvergenceWarning (and
        ``tol_met`` False) or a ConvergenceError.

    Returns
    -------
    TargetedAnalysis
    """
    t_start = time.perf_counter()
    tol = _relative_tol("tol", tol)
    stress_tol = tol if stress_tol is None else _relative_tol("stress_tol", stress_tol)
    tols = {"max_displacement": tol, "max_von_mises": stress_tol}
    if refine not in ("auto", "adaptive", "uniform"):
        raise InputError(f"refine={refine!r} is not allowed; use 'auto', 'adaptive' or 'uniform'")
    if on_fail not in ("warn", "raise"):
        raise InputError(f"on_fail={on_fail!r} is not allowed; use 'warn' or 'raise'")
    ratio = float(ratio)
    if not (np.isfinite(ratio) and 1.3 <= ratio <= 4.0):
        raise InputError(f"ratio={ratio!r} is not allowed; use a refinement ratio between 1.3 and 4")
    wanted = tuple(quantities_wanted)
    bad = [q for q in wanted if q not in QUANTITIES]
    if bad or not wanted:
        raise InputError(f"quantities {bad or wanted!r} are not allowed; use {', '.join(QUANTITIES)}")
    supports = [supports] if isinstance(supports, Support) else list(supports)
    if not supports:
        raise InputError("no supports given; a structure needs supports (e.g. 'corners:pinned')")
    choice = choose_model(structure, tol=min(tols[q] for q in wanted), model=model, order=order)
    h0 = default_start_size(structure) if mesh_size is None else float(mesh_size)
    if not (np.isfinite(h0) and h0 > 0):
        raise InputError(f"mesh_size={mesh_size!r} must be a positive length in m")
    if choice.model == "solid":
        # thin solids need an in-plane size of a few thicknesses (FEM-NOTES: TetP2)
        h0 = min(h0, 3.0 * float(np.min(structure.thickness)))
    if refine == "auto":
        refine = "adaptive" if choice.model == "shell" and "max_von_mises" in wanted else "uniform"
    if refine == "adaptive" and choice.model != "shell":
        raise InputError("refine='adaptive' needs the shell model (the solid mesher is uniform); use 'uniform'")
    singular = singular_set(structure, supports, loads, radius=singular_radius)
    notes = []
    if np.any(singular.kinds == "point-support"):
        notes.append(
            "point supports are singular: the stress grows without bound at them (and the "
            "Reissner-Mindlin displacement like log(1/r)), so the largest displacement creeps up "
            "with refinement instead of converging; clamped supports along lines (e.g. "
            "'corner-edges:clamped') make both quantities well posed"
        )
    pinned_lines = [s for s in supports if (len(s.segments) or s.planes) and not any(s.fixed[3:])]
    if pinned_lines and np.any(singular.kinds == "support-end"):
        notes.append(
            f"pinned line supports ({', '.join(s.label or 'lines' for s in pinned_lines)}) that end at a free "
            "edge carry a concentrated reaction at each end (about 6 % of a corner's load on the "
            "pavilion, not shrinking with the mesh), which makes the displacement creep like "
            "log(1/h) as at a point support; clamp them (':clamped') for a converging displacement"
        )
    th = THEORETICAL_ORDER[(choice.model, choice.order)]

    rows, results, pilot = [], [], {}
    field_ref = None
    if refine == "adaptive":
        from .adapt import refinement_field

        t0 = time.perf_counter()
        res = _solve(choice, structure, supports, loads, h=h0, size_field=None, solver=solver)
        q = quantities(res, singular)
        pilot = _row(-1, None, h0, res, structure, q, time.perf_counter() - t0)
        field_ref = refinement_field(
            res, tol=stress_tol, stress=q["max_von_mises"], singular_points=singular.points,
            radius=singular.radius, h_max=h0, ahead=ratio**2,
        )
        log.info("accuracy: pilot h = %.4g m, %d DOFs; size field %s", h0, res.dofs, field_ref.summary())
    estimates: dict = {}
    tol_met = False
    level = 0
    stop_reason = ""
    while True:
        s = ratio**-level
        h = h0 * s
        fld = field_ref.scaled(s) if field_ref is not None else None
        t0 = time.perf_counter()
        res = _solve(choice, structure, supports, loads, h=h, size_field=fld, solver=solver)
        q = quantities(res, singular)
        rows.append(_row(level, s, h, res, structure, q, time.perf_counter() - t0))
        results.append(res)
        estimates = sequence_estimates(rows, th, singular)
        log.info(
            "accuracy: level %d h = %.4g m, %d DOFs: max |u| %.5g m (GCI %.2g), max VM %.5g Pa (GCI %.2g)",
            level, h, res.dofs, q["max_displacement"], estimates["max_displacement"].gci,
            q["max_von_mises"], estimates["max_von_mises"].gci,
        )
        if len(rows) >= 3 and all(estimates[n].gci <= tols[n] for n in wanted):
            tol_met = True
            break
        if len(rows) >= max_levels:
            stop_reason = f"max_levels={max_levels} meshes solved"
            break
        if res.dofs * ratio**2 > max_dofs:
            stop_reason = f"the next mesh would exceed max_dofs={max_dofs} (about {int(res.dofs * ratio**2)} DOFs)"
            break
        level += 1
    result = results[-1]
    for name, e in estimates.items():
        if e.behaviour == "divergent":
            notes.append(
                f"{name}: the differences between successive meshes do not shrink "
                f"({', '.join(f'{100 * abs(b - a) / abs(b):.2g} %' for a, b in zip(e.values[:-1], e.values[1:]))}): "
                "it grows without bound as the mesh is refined, as at point supports (and at the "
                "ends of pinned line supports, which carry concentrated reactions); no tolerance "
                "can be met for it - clamp the supports or give them a length"
            )
        elif e.observed_order is not None and e.theoretical_order and e.observed_order < 0.5 * e.theoretical_order:
            notes.append(
                f"{name}: observed order {e.observed_order:.2g} is well below the element's "
                f"{e.theoretical_order:g}: a singular point controls the convergence; the estimate "
                "assumes the observed order persists on finer meshes"
            )
    resolved = {r["level"] for r in rim_resolved(rows, singular)}
    left_out = [r["level"] for r in rows if r["level"] not in resolved]
    if left_out:
        notes.append(
            f"max_von_mises: {'meshes' if len(left_out) > 1 else 'mesh'} {', '.join(map(str, left_out))} left "
            f"out of the stress estimate: {'their' if len(left_out) > 1 else 'its'} elements across the rims "
            f"of the excluded discs (radius "
            f"{singular.radius:.3g} m) are larger than half the radius, so the rim, where the largest stress "
            "outside the discs usually lies, is sampled from the singular field inside; refine the "
            "singular points further (a smaller mesh_size) or give a larger singular_radius"
        )
    if not tol_met:
        worst = ", ".join(f"{n} {estimates[n].gci:.3g} (tol {tols[n]:g})" for n in wanted)
        msg = (f"tolerance not reached: estimated errors {worst} "
               f"after {len(rows)} meshes ({stop_reason}); raise max_dofs, loosen tol or support along "
               "clamped lines instead of points")
        notes.append(msg)
        if on_fail == "raise":
            raise ConvergenceError(msg)
        warnings.warn(msg, ConvergenceWarning, stacklevel=2)
    chosen = choice.to_dict() | {
        "mesh_size_m": rows[-1]["mesh_size_m"],
        "h_m": rows[-1]["h_m"],
        "dofs": rows[-1]["dofs"],
        "refinement": refine,
        "ratio": ratio,
        "start_mesh_size_m": h0,
    }
    if field_ref is not None:
        chosen["size_field"] = field_ref.scaled(ratio**-(len(rows) - 1)).summary()
    elapsed = time.perf_counter() - t_start
    return TargetedAnalysis(
        result=result, estimates=estimates, rows=rows, chosen=chosen, singular=singular, tol=tol, tols=tols,
        tol_met=tol_met, notes=tuple(notes), time_s=elapsed, pilot=pilot, size_field=field_ref,
    )
