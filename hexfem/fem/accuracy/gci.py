"""Grid convergence of a mesh sequence: observed order, Richardson extrapolation, GCI."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InputError

__all__ = ["SAFETY", "SAFETY_TWO", "SUPER_ORDER", "ConvergenceEstimate", "grid_convergence"]

#: Safety factor of the grid convergence index with three meshes (Roache; Celik 2008).
SAFETY = 1.25
#: Safety factor with two meshes or an oscillating sequence (Roache).
SAFETY_TWO = 3.0
#: An observed order this many times the theoretical one (or more) bounds the GCI below by the
#: data range (Eca & Hoekstra 2014), in proportion from the theoretical order on.
SUPER_ORDER = 1.5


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
    if pth is not None and p_obs > pth:
        # an observed order above the theoretical one: the last difference is smaller than the
        # asymptotic range explains (a maximum that moves between near-equal places, noise of the
        # recovered stress), so it cannot carry the estimate alone. Eca & Hoekstra (2014, J.
        # Comput. Phys. 262, 104-130) bound the error then by the data range, 1.25 Delta_M (the
        # largest difference between the meshes used); here phased in between p_th and
        # SUPER_ORDER p_th, so that the estimate stays continuous in the values. Measured on the
        # default scene at n = 36: stresses 473.7 / 464.4 / 464.2 kPa (the largest moving from one
        # foot to another and back), p_obs 10, GCI 0.10 % against a true error of 1.2 % (596k-DOF
        # reference); with the data range 2.6 %.
        w = min(1.0, (p_obs - pth) / ((SUPER_ORDER - 1.0) * pth))
        gci = max(gci, w * safety * (max(f1, f2, f3) - min(f1, f2, f3)) / scale)
    return ConvergenceEstimate(quantity, hh, ff, rr, float(p_obs), pth, float(p_used), float(ext), float(gci),
                               "monotone", safety)
