"""Equilibrium solvers over the free particles: Newton with an inertia shift, DR and RK4.

All three find the static equilibrium ``F_springs(x) + P = 0`` at the free particles and
return ``(x, residual_rel, iterations, history, message)``; :func:`hexfem.formfinding.equilibrium.
solve_equilibrium` validates the inputs, picks one and wraps the result.

``newton``
    Minimises the total potential ``E_springs(x) - P . x`` by Newton's method on the sparse
    tangent stiffness H (supports eliminated), with a backtracking line search. Where H is
    indefinite (springs in compression: the geometric term ``K (1 - L/l)`` is negative) or
    singular (a flat net whose springs are at rest length has no out-of-plane stiffness),
    the step solves ``(H + mu I) dx = R`` with the smallest shift that makes the matrix
    positive definite, read off the inertia of its L D L^T factors (Levenberg-Marquardt /
    trust-region style). The step keeps the negative curvature, so Newton leaves saddle
    points that the dynamic solvers can stop on; where H is positive definite mu = 0 and
    convergence is quadratic. The start is the force-density sag shape scaled to minimise
    the potential.
``dynamic_relaxation`` (method ``dr``)
    Dynamic relaxation with kinetic damping (Barnes): leapfrog steps with fictitious masses
    from the Gershgorin bound of the stiffness (dt = 1), velocities reset at every peak of
    the kinetic energy.
``rk4``
    Explicit time integration of the damped particle dynamics with the classical
    Runge-Kutta scheme (Kilian and Ochsendorf 2005): the real masses, spring dashpots and a
    viscous drag; the time step is kept below the stability limit from the Gershgorin bound.
    Without a given viscosity the drag is ``2 omega_1 m``, critical for the slowest mode,
    whose frequency is tracked from the Rayleigh quotient of the velocity.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import scipy.sparse as sp

from ..linalg import AnalysisCache, factor_solve, linear_solve
from .springs import (
    SpringSet,
    StiffnessAssembler,
    damping_forces,
    gershgorin_bound,
    spring_energy,
    spring_forces,
)

__all__ = ["FLOOR_CAP", "Problem", "predictor", "line_search", "newton", "dynamic_relaxation", "rk4"]

log = logging.getLogger("hexfem")

#: A tolerance below the round-off floor is raised to the floor, but never above this.
FLOOR_CAP = 1e-6


class Problem:
    """Shared state of one equilibrium solve over the free particles.

    Parameters
    ----------
    springs : SpringSet
    loads : (V, 3) array
        External forces in N.
    fixed : (V,) bool array
        Supported particles.
    reference : float
        Divisor of the residual in N (the total weight).
    """

    def __init__(self, springs: SpringSet, loads: np.ndarray, fixed: np.ndarray, reference: float):
        self.springs = springs
        self.loads = loads
        self.fixed = fixed
        self.free = ~fixed
        self.dofs = (3 * np.flatnonzero(self.free)[:, None] + np.arange(3)).ravel()
        self.reference = reference

    def forces(self, x: np.ndarray) -> np.ndarray:
        """(V, 3) net static force, zero at supports."""
        f = spring_forces(x, self.springs) + self.loads
        f[self.fixed] = 0.0
        return f

    def rel(self, f: np.ndarray) -> float:
        """Relative residual of the forces ``f``: ``|f|_2 / reference``."""
        return float(np.linalg.norm(f) / self.reference)

    def floor(self, x: np.ndarray) -> float:
        """Relative residual that round-off alone leaves: positions are known to eps |x|.

        Each spring's force is uncertain by ``eps K max(|x_i|, |x_j|)``; summed in quadrature
        per particle and over the free particles, divided by the reference force.
        """
        s = self.springs
        mag = np.abs(x).max(axis=1)
        m = np.maximum(mag[s.pairs[:, 0]], mag[s.pairs[:, 1]])
        a2 = abs(s.incidence_t) @ (s.stiffness * m) ** 2
        return float(np.finfo(float).eps * np.sqrt(a2[self.free].sum()) / self.reference)

    def potential(self, x: np.ndarray) -> float:
        """Total potential: spring energy minus the work of the loads on the free particles."""
        return spring_energy(x, self.springs) - float(np.sum(self.loads[self.free] * x[self.free]))


def predictor(prob: Problem, x: np.ndarray) -> np.ndarray:
    """A start for Newton: the force-density sag shape, scaled to minimise the potential.

    The vertical displacement of the linear (zero rest length, q = K) net under the loads
    gives the shape; its amplitude ``a >= 0`` minimises the true potential along that ray
    (bracketing and bisection on its derivative ``-R . phi``). This skips the slow start of
    Newton from a flat net whose springs are at rest length (no out-of-plane stiffness).
    """
    s = prob.springs
    act = s.active()
    free = prob.free
    c = s.incidence[np.flatnonzero(act)]
    lap = (c.T @ sp.diags(s.stiffness[act]) @ c).tocsr()[free][:, free]
    dz = linear_solve(lap, prob.loads[free, 2])
    if dz is None or not np.any(dz):
        return x
    phi = np.zeros_like(x)
    phi[free, 2] = dz

    def slope(a):
        return -float(np.sum(prob.forces(x + a * phi) * phi))

    if slope(0.0) >= 0:
        return x
    lo, hi = 0.0, 1.0
    for _ in range(60):
        if slope(hi) > 0:
            break
        lo, hi = hi, 2.0 * hi
    else:
        return x
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if slope(mid) > 0:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-3 * hi:
            break
    a = 0.5 * (lo + hi)
    trial = x + a * phi
    return trial if prob.potential(trial) < prob.potential(x) else x


def line_search(prob: Problem, x, pot, r, direction, max_halvings: int):
    """Backtracking on the potential (or on |R| once its change is below round-off)."""
    dofs = prob.dofs
    slope = float(r @ direction)
    noise = 1e-13 * (abs(pot) + spring_energy(x, prob.springs) + float(np.abs(prob.loads * x).sum()))
    rnorm = float(np.linalg.norm(r))
    alpha = 1.0
    for _ in range(max_halvings + 1):
        xt = x.copy()
        xt.reshape(-1)[dofs] += alpha * direction
        ft = prob.forces(xt)
        pt = prob.potential(xt)
        rt = ft.ravel()[dofs]
        if np.isfinite(pt) and np.all(np.isfinite(rt)):
            if pt - pot <= -1e-4 * alpha * slope:
                return alpha, xt, pt, rt
            if pt - pot <= noise and np.linalg.norm(rt) < rnorm:
                return alpha, xt, pt, rt
        alpha *= 0.5
    return 0.0, x, pot, r


def newton(prob: Problem, x: np.ndarray, tol: float, max_iter: int, predict: bool):
    """Newton on the potential with an inertia-controlled shift and a line search.

    Each step solves (H + mu I) dx = R with the smallest shift mu >= 0 (tried 0, else
    growing by 8 from the last one used) that makes the matrix positive definite, which the
    inertia of its L D L^T factors shows. Where H is positive definite this is Newton's
    method (quadratic convergence); where compressed springs make it indefinite, or a flat
    net makes it singular, the step is a descent direction that still uses the negative
    curvature (a Levenberg-Marquardt / trust-region step).
    """
    asm = StiffnessAssembler(prob.springs, prob.dofs)
    if predict and prob.rel(prob.forces(x)) > tol:
        x = predictor(prob, x)
    dofs = prob.dofs
    pot = prob.potential(x)
    r = prob.forces(x).ravel()[dofs]
    rel = prob.rel(r)
    hist = [rel]
    mu = 0.0  # last shift used, relative to the mean diagonal of H
    it = 0
    message = "max_iter reached"
    eye = sp.identity(asm.size, format="csr")
    with AnalysisCache() as cache:  # pardiso's analysis of H's pattern, kept between steps
        while it < max_iter:
            if rel <= max(tol, min(prob.floor(x), FLOOR_CAP)):
                message = "converged" if rel <= tol else "converged to the round-off floor"
                break
            it += 1
            h = asm(x)
            scale = float(np.mean(np.abs(h.diagonal()))) or 1.0
            shift = mu / 8.0 if mu > 1e-9 else 0.0
            dx = None
            while True:
                dx, neg = factor_solve(h + (shift * scale) * eye if shift else h, r, cache=cache)
                if dx is not None and neg == 0 and r @ dx > 0:
                    break
                if dx is not None and neg < 0 and r @ dx > 0 and shift > 0:
                    break  # inertia unknown: accept a shifted descent direction
                shift = max(8.0 * shift, 1e-8)
                if shift > 1e14:
                    dx = None
                    break
            if dx is None:
                message = "no descent step found (the stiffness is singular)"
                break
            alpha, xt, pt, rt = line_search(prob, x, pot, r, dx, 30)
            mu = shift
            if alpha == 0.0:
                mu = max(8.0 * shift, 1e-6)  # a longer shift shortens the step next time
                hist.append(rel)
                continue
            if alpha < 1.0 and shift > 0:
                mu = shift / alpha
            x, pot, r = xt, pt, rt
            rel = prob.rel(r)
            hist.append(rel)
        else:
            if rel <= max(tol, min(prob.floor(x), FLOOR_CAP)):
                message = "converged" if rel <= tol else "converged to the round-off floor"
    return x, rel, it, np.array(hist), message


def _stall_check(rel: float, rel0: float) -> bool:
    return not np.isfinite(rel) or rel > 1e8 * max(rel0, 1.0)


class _Progress:
    """A log line every few seconds for the long explicit solvers."""

    def __init__(self, name: str, every_s: float = 3.0) -> None:
        self.name, self.every, self.last = name, every_s, time.perf_counter()

    def __call__(self, it: int, rel: float) -> None:
        now = time.perf_counter()
        if now - self.last >= self.every:
            self.last = now
            log.info("%s: step %d, residual %.3g", self.name, it, rel)


def dynamic_relaxation(prob: Problem, x: np.ndarray, tol: float, max_iter: int):
    """Leapfrog with fictitious masses M = H_bound / 2 (dt = 1) and kinetic damping.

    At a kinetic-energy peak (KE falls) the positions step back half a step to it
    (Barnes' correction ``x - v_{t-1/2} / 2``), the velocities are zeroed and the masses are
    recomputed from the current stiffness bound.
    """
    free = prob.free
    f = prob.forces(x)
    rel = rel0 = prob.rel(f)
    hist = [rel]
    sample = max(1, max_iter // 2000)

    def masses(x):
        m = 0.5 * gershgorin_bound(x, prob.springs)
        m[~free] = 1.0
        floor = 1e-12 * (m[free].max() if np.any(free) else 1.0)
        return np.maximum(m, floor)[:, None]

    m = masses(x)
    v = 0.5 * f / m  # half step from rest (dt = 1)
    v_prev = np.zeros_like(v)  # the velocity of the last step (a peak steps back by half of it)
    ke_prev = 0.0
    it = 0
    message = "max_iter reached"
    best = (rel, x.copy())
    progress = _Progress("dr")
    while it < max_iter:
        if rel <= tol:
            message = "converged"
            break
        it += 1
        if it % 256 == 0:
            progress(it, rel)
        ke = float(np.sum(m * v * v))
        if ke < ke_prev:
            # kinetic energy peak passed: step back to it, stop, refresh the masses
            x = x - 0.5 * v_prev
            v = np.zeros_like(v)
            m = masses(x)
            f = prob.forces(x)
            v = 0.5 * f / m
            ke_prev = 0.0
            rel = prob.rel(f)
            if rel < best[0]:
                best = (rel, x.copy())
            continue
        ke_prev = ke
        x = x + v
        f = prob.forces(x)
        rel = prob.rel(f)
        if _stall_check(rel, rel0):
            message = "diverged"
            rel, x = best
            break
        if rel < best[0]:
            best = (rel, x.copy())
        v_prev = v
        v = v + f / m
        if it % sample == 0:
            hist.append(rel)
    hist.append(rel)
    return x, rel, it, np.array(hist), message


def rk4(prob: Problem, x: np.ndarray, tol: float, max_iter: int, masses: np.ndarray,
         viscosity: float | None, dt_user: float | None):
    """Classical RK4 on m a = F_springs + F_dashpots + P - nu v, from rest.

    dt = 2 / (omega_max + d_max) with omega_max^2 = max(H_bound / m) and d_max the largest
    damping rate: inside RK4's stability region (|lambda dt| <= 2 < 2.78). Every 50 steps
    the step and, without a given viscosity, nu = 2 omega_1 m are refreshed, omega_1 being
    the Rayleigh quotient of the velocity (the slowest modes dominate it as the fast ones
    decay).
    """
    springs = prob.springs
    free = prob.free
    m = np.where(free, masses, 1.0)[:, None]
    has_dash = bool(np.any(springs.damping))
    dash_bound = 2.0 * np.asarray(abs(springs.incidence_t) @ springs.damping).ravel()
    span = float(np.ptp(x, axis=0).max()) or 1.0
    v = np.zeros_like(x)

    def accel(x, v, nu):
        fs = prob.forces(x)
        fa = fs - nu * v
        if has_dash:
            fa = fa + damping_forces(x, v, springs)
        fa[~free] = 0.0
        return fa / m, fs

    def omega1(x, direction):
        """Rayleigh quotient sqrt(d^T H d / d^T M d) by central differences of the forces."""
        dn = np.abs(direction).max()
        if dn == 0:
            return 0.0
        eps = 1e-6 * span / dn
        hd = (prob.forces(x - eps * direction) - prob.forces(x + eps * direction)) / (2 * eps)
        num = float(np.sum(direction * hd))
        den = float(np.sum(m * direction * direction))
        return float(np.sqrt(num / den)) if num > 0 and den > 0 else 0.0

    auto = viscosity is None
    w1 = omega1(x, np.where(free[:, None], prob.loads, 0.0)) if auto else 0.0

    def settings(x, w1):
        nu = 2.0 * w1 * m if auto else np.full_like(m, float(viscosity))
        wmax = float(np.sqrt(np.max((gershgorin_bound(x, springs) / m[:, 0])[free])))
        dmax = float(np.max(((nu[:, 0] + dash_bound) / m[:, 0])[free]))
        dt = dt_user if dt_user is not None else 2.0 / (wmax + dmax)
        return nu, dt, wmax

    nu, dt, wmax = settings(x, w1)
    update = 50
    f = prob.forces(x)
    rel = rel0 = prob.rel(f)
    hist = [rel]
    sample = max(1, max_iter // 2000)
    it = 0
    message = "max_iter reached"
    best = (rel, x.copy())
    progress = _Progress("rk4")
    while it < max_iter:
        if rel <= tol:
            message = "converged"
            break
        it += 1
        if it % 64 == 0:
            progress(it, rel)
        a1, fs = accel(x, v, nu)
        if it > 1:
            rel = prob.rel(fs)
            if rel < best[0]:
                best = (rel, x.copy())
            if rel <= tol:
                message = "converged"
                it -= 1
                break
            if _stall_check(rel, rel0):
                message = f"diverged (time step {dt:.3g} s; stable estimate {2.0 / wmax:.3g} s)"
                rel, x = best
                break
        a2, _ = accel(x + 0.5 * dt * v, v + 0.5 * dt * a1, nu)
        v2 = v + 0.5 * dt * a1
        a3, _ = accel(x + 0.5 * dt * v2, v + 0.5 * dt * a2, nu)
        v3 = v + 0.5 * dt * a2
        a4, _ = accel(x + dt * v3, v + dt * a3, nu)
        v4 = v + dt * a3
        x = x + dt / 6.0 * (v + 2 * v2 + 2 * v3 + v4)
        v = v + dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        if it % sample == 0:
            hist.append(rel)
        if it % update == 0:
            if auto:
                w = omega1(x, v)
                if w > 0:
                    w1 = w
            nu, dt, wmax = settings(x, w1)
    if message == "max_iter reached":
        rel = prob.rel(prob.forces(x))
        if rel <= tol:
            message = "converged"
    hist.append(rel)
    return x, rel, it, np.array(hist), message

