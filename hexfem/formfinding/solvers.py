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
    the potential, its vertical coordinates then settled alone (a third of the unknowns).
    When nearly all of the residual sits on a small part of the net (the nearly unstable
    free edges of a corner-supported net) that part is relaxed alone first (nonlinear
    elimination), and a saddle point that the shifted steps cannot leave is left along the
    direction of negative curvature. While the tangent stays positive definite a step is
    first tried on the factors of an earlier one (preconditioned conjugate gradients), and
    a positive definite tangent is factorised by Cholesky rather than L D L^T.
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
from contextlib import nullcontext
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..linalg import AnalysisCache, factor_solve
from .springs import (
    SpringSet,
    _geometry,
    StiffnessAssembler,
    damping_forces,
    gershgorin_bound,
    spring_energy,
    spring_forces,
    spring_forces_energy,
)

__all__ = ["FLOOR_CAP", "STEP_REFINEMENT", "SHIFT_START", "SHIFT_GROWTH", "SHIFT_DECAY", "SADDLE_STREAK", "Problem", "predictor", "settle_vertically",
           "line_search", "newton", "dynamic_relaxation", "rk4"]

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
    axes : sequence of int
        The coordinates of the free particles that are unknowns (default all three; the
        others are held where they are).
    """

    def __init__(self, springs: SpringSet, loads: np.ndarray, fixed: np.ndarray, reference: float,
                 axes=(0, 1, 2)):
        self.springs = springs
        self.loads = loads
        self.fixed = fixed
        self.free = ~fixed
        self.axes = tuple(int(a) for a in axes)
        self.dofs = (3 * np.flatnonzero(self.free)[:, None] + np.array(self.axes)).ravel()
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

    def state(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        """:meth:`forces` and :meth:`potential` at ``x`` from one pass over the springs."""
        f, energy = spring_forces_energy(x, self.springs)
        f += self.loads
        f[self.fixed] = 0.0
        return f, energy - float(np.sum(self.loads[self.free] * x[self.free]))

    def potential(self, x: np.ndarray) -> float:
        """Total potential: spring energy minus the work of the loads on the free particles."""
        return spring_energy(x, self.springs) - float(np.sum(self.loads[self.free] * x[self.free]))

    def potential_noise(self, x: np.ndarray) -> float:
        """A bound on the round-off of :meth:`potential` at ``x`` in J.

        Each spring's energy K (l - L)^2 / 2 moves by its tension K (l - L) times the
        rounding of its length l (about eps l, l computed from coordinates known to
        eps |x|), and the work of the loads by eps |P . x|: the sum, with the terms' own
        relative rounding ``POTENTIAL_ROUNDING`` (|E| + |P . x|) beside it. On a stiff
        net of tiny strains the first term dominates: on a 2 km net at a rise of 1.5 m
        (strains ~1e-5, K ~ 1e11 N/m) it is ~3e-4 J against a Newton step's true change
        of 1.6e-10 J, so the potential cannot judge such a step and |R| must.
        """
        s = self.springs
        _, length = _geometry(x, s)
        tension = np.abs(s.stiffness * (length - s.rest_length))
        mag = np.abs(x).max(axis=1)
        reach = np.maximum(length, np.maximum(mag[s.pairs[:, 0]], mag[s.pairs[:, 1]]))
        work = float(np.abs(self.loads * x).sum())
        energy = spring_energy(x, s)
        eps = np.finfo(float).eps
        return float(eps * np.sum(tension * reach) + eps * work
                     + POTENTIAL_ROUNDING * (abs(energy) + work))

    def held_except(self, region: np.ndarray) -> "Problem":
        """The same problem with every particle outside ``region`` (V,) held where it is."""
        return Problem(self.springs, self.loads, self.fixed | ~region, self.reference, self.axes)

    def along(self, axes) -> "Problem":
        """The same problem with only the coordinates ``axes`` of the free particles unknown."""
        return Problem(self.springs, self.loads, self.fixed, self.reference, axes)

    @cached_property
    def tangent_springs(self) -> SpringSet:
        """The springs with a free end: the only ones in the tangent over the free particles."""
        s = self.springs
        touch = self.free[s.pairs[:, 0]] | self.free[s.pairs[:, 1]]
        if np.all(touch):
            return s
        return SpringSet(s.pairs[touch], s.stiffness[touch], s.rest_length[touch],
                         s.damping[touch], s.kind[touch], s.n_vertices)

    @cached_property
    def neighbours(self) -> sp.csr_matrix:
        """(V, V) adjacency of the particles through springs with K > 0 (both directions)."""
        s = self.springs
        p = s.pairs[s.active()]
        nv = s.n_vertices
        ones = np.ones(2 * len(p))
        return sp.csr_matrix((ones, (np.concatenate([p[:, 0], p[:, 1]]),
                                     np.concatenate([p[:, 1], p[:, 0]]))), shape=(nv, nv))


def predictor(prob: Problem, x: np.ndarray, cache: AnalysisCache | None = None) -> np.ndarray:
    """A start for Newton: the force-density sag shape, scaled to minimise the potential.

    The vertical displacement of the linear (zero rest length, q = K) net under the loads
    gives the shape; its amplitude ``a >= 0`` minimises the true potential along that ray
    (bracketing and bisection on its derivative ``-R . phi``). This skips the slow start of
    Newton from a flat net whose springs are at rest length (no out-of-plane stiffness).
    ``cache`` keeps PARDISO's analysis of the Laplacian's pattern: the pattern of the
    vertical tangent too (:func:`settle_vertically`).
    """
    s = prob.springs
    act = s.active()
    free = prob.free
    c = s.incidence[np.flatnonzero(act)]
    lap = (c.T @ sp.diags(s.stiffness[act]) @ c).tocsr()[free][:, free]
    dz = factor_solve(lap, prob.loads[free, 2], cache=cache, definite_first=True,
                      refinement=STEP_REFINEMENT)[0]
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


#: The vertical start (see :func:`settle_vertically`): Newton on the vertical coordinates
#: alone until their residual is this fraction of the in-plane residual, in at most this
#: many steps.
VERTICAL_TARGET = 0.05
VERTICAL_MAX_ITER = 8


def settle_vertically(prob: Problem, x: np.ndarray, stats: dict,
                      cache: AnalysisCache | None = None) -> np.ndarray:
    """Newton on the vertical coordinates of the free particles, the in-plane ones held.

    After the force-density sag the net is far from equilibrium mostly along the loads: the
    sag's shape is the linear net's, not the stretched membrane's. The vertical coordinates
    alone are one third of the unknowns with a ninth of the tangent's entries (a
    factorisation of a few force-density solves' cost), and settling them first takes the
    whole-net Newton past its slow, damped first steps (measured on the n = 90 corner net:
    4 vertical steps instead of 2 whole-net steps with step lengths 1/256 and 1/16). They
    are settled until their residual is :data:`VERTICAL_TARGET` of the in-plane one (what
    the whole-net steps must remove anyway). ``cache``: as in :func:`newton`. Returns the
    positions (``x`` itself when the problem is not one of all three coordinates, or no step
    lowers the potential).
    """
    if prob.axes != (0, 1, 2):
        return x
    f = prob.forces(x)[prob.free]
    inplane = prob.rel(f[:, :2])
    vertical = prob.along((2,))
    inner = {"factorizations": 0, "local_iterations": 0, "local_factorizations": 0, "escapes": 0}
    xv, _, it, _, _, _ = newton(vertical, x, VERTICAL_TARGET * inplane, VERTICAL_MAX_ITER, False,
                                localize=False, stats=inner, cache=cache)
    stats["vertical_iterations"] = stats.get("vertical_iterations", 0) + it
    stats["vertical_factorizations"] = stats.get("vertical_factorizations", 0) + inner["factorizations"]
    return xv if prob.potential(xv) <= prob.potential(x) else x


#: The relative rounding allowed to the potential's own sum (terms of both signs added).
POTENTIAL_ROUNDING = 1e-13


def line_search(prob: Problem, x, pot, r, direction, max_halvings: int):
    """Backtracking on the potential (or on |R| once its change is below the potential's
    round-off, :meth:`Problem.potential_noise`, computed only when the potential alone does
    not accept the step)."""
    dofs = prob.dofs
    slope = float(r @ direction)
    noise = None
    rnorm = float(np.linalg.norm(r))
    alpha = 1.0
    for _ in range(max_halvings + 1):
        xt = x.copy()
        xt.reshape(-1)[dofs] += alpha * direction
        ft, pt = prob.state(xt)
        rt = ft.ravel()[dofs]
        if np.isfinite(pt) and np.all(np.isfinite(rt)):
            if pt - pot <= -1e-4 * alpha * slope:
                return alpha, xt, pt, rt
            if noise is None:
                noise = prob.potential_noise(x)
            if pt - pot <= noise and np.linalg.norm(rt) < rnorm:
                return alpha, xt, pt, rt
        alpha *= 0.5
    return 0.0, x, pot, r


#: Shift search: the first shift tried once the unshifted tangent is indefinite (relative
#: to its mean diagonal), the growth factor between tries, and the factor by which the
#: shift of the last step shrinks for the next one.
SHIFT_START = 1e-6
SHIFT_GROWTH = 10.0
SHIFT_DECAY = 8.0
#: Iterations in a row on which the tangent stays indefinite below the shift in use before
#: Newton steps along the direction of negative curvature (a saddle point holds it).
SADDLE_STREAK = 3
#: Local relaxation (see :func:`_relax_locally`): the share of |R|^2 whose particles are
#: relaxed alone, the rings of neighbours added around them, the largest part of the free
#: particles that counts as local, the residual aimed at (a fraction of the residual
#: outside the part) and the step cap of the local solve.
LOCAL_SHARE = 0.999
LOCAL_RINGS = 2
LOCAL_FRACTION = 0.5
LOCAL_TARGET = 0.3
LOCAL_MAX_ITER = 50
#: Local relaxation only while the shift in use is below this (relative): not on the way
#: through indefinite tangents.
LOCAL_SHIFT = 1e-6


#: PARDISO's own iterative refinement steps in a Newton step's solve: none (a step need not
#: be exact; :func:`hexfem.linalg.factor_solve` still refuses a step whose residual exceeds
#: its limit, and the line search judges the step).
STEP_REFINEMENT = 0


def _shifted_step(asm: StiffnessAssembler, x: np.ndarray, r: np.ndarray, mu: float, cache,
                  stats: dict, memo: dict | None = None):
    """The step of ``(H + s d I) dx = R`` with the smallest shift s that leaves it positive
    definite, starting the search from ``mu / SHIFT_DECAY`` (d: H's mean diagonal).

    Returns ``(dx, s, indefinite_below, d, h, factors)``; ``indefinite_below`` says that a
    smaller shift (or none) was tried and found indefinite; ``dx`` is None when no shift up
    to 1e14 gives a descent step; ``factors`` is the open factorisation of H itself when it
    was positive definite without a shift (the caller closes it), else None.
    ``stats['factorizations']`` counts the factorisations.

    Each try first attempts a Cholesky when the last matrix factorised (``memo['definite']``,
    kept by the caller between steps) was positive definite, and goes straight to L D L^T
    (which counts the negative eigenvalues) when it was not: the inertia, and so the shift
    found, are the same either way.
    """
    memo = {} if memo is None else memo
    values = asm.values(x)
    h = asm.matrix(values)
    d = float(np.mean(np.abs(h.diagonal()))) or 1.0
    shift = mu / SHIFT_DECAY if mu > 1e-9 else 0.0
    below = False
    while True:
        a = asm.matrix(values, shift * d) if shift else h
        dx, neg, factors = factor_solve(a, r, cache=cache, definite_first=memo.get("definite", True),
                                        refinement=STEP_REFINEMENT, upper=asm.upper(values, shift * d),
                                        keep=True)
        memo["definite"] = neg == 0
        stats["factorizations"] += 1
        if dx is not None and neg == 0 and r @ dx > 0:
            if shift:
                factors.close()
                factors = None
            return dx, shift, below, d, h, factors
        if factors is not None:
            factors.close()
        if dx is not None and neg < 0 and r @ dx > 0 and shift > 0:
            return dx, shift, below, d, h, None  # inertia unknown: accept a shifted descent direction
        below = below or neg > 0
        shift = max(SHIFT_GROWTH * shift, SHIFT_START)
        if shift > 1e14:
            return None, shift, below, d, h, None


#: Steps on an earlier factorisation (a modified Newton with an inexact inner solve): once
#: the relative residual is below KRYLOV_BELOW (near the solution, where the tangent changes
#: little from step to step) and while the last tangent factorised was positive definite
#: without a shift, the next step solves the current tangent by conjugate gradients
#: preconditioned with those factors, to a relative residual of at most KRYLOV_TOL (tighter
#: as Newton converges: the relative residual of the net, square-rooted) in at most
#: KRYLOV_MAX_ITER iterations (each one pair of triangular solves, a sixth to a tenth of a
#: factorisation). A step that needs more, meets non-positive curvature or is not taken in
#: full by the line search sends Newton back to a fresh factorisation. Measured on the
#: n = 90 corner net (CPU time, interleaved, 4 runs each): without the gate 44x the
#: force-density solve (most attempts far from the solution fail), gated at 1e-2 31x,
#: without reuse 35x.
KRYLOV_TOL = 1e-2
KRYLOV_MAX_ITER = 10
KRYLOV_BELOW = 1e-2


def _krylov_step(h, r: np.ndarray, factors, rtol: float, max_iter: int):
    """Preconditioned CG on ``h dx = r`` with an older factorisation as the preconditioner
    (``h``: the product ``p -> h p``).

    Returns ``(dx, iterations)``; dx is None when a search direction of non-positive
    curvature appears (h is not positive definite along it) or ``|h dx - r| <= rtol |r|``
    is not reached within ``max_iter`` iterations, or from the third iteration on the
    residual lags behind the geometric decrease that would reach it (``rtol^(k/max_iter)``
    after k iterations): the factors no longer fit, and a fresh factorisation is cheaper.
    """
    dx = np.zeros_like(r)
    res = r.copy()
    goal = rtol * float(np.linalg.norm(r))
    z = factors.solve(res)
    p = z.copy()
    rz = float(res @ z)
    for k in range(1, max_iter + 1):
        hp = h(p)
        curvature = float(p @ hp)
        if not curvature > 0:
            return None, k
        step = rz / curvature
        dx += step * p
        res -= step * hp
        norm = float(np.linalg.norm(res))
        if norm <= goal:
            return dx, k
        if k >= 3 and norm > goal / rtol * rtol ** (k / max_iter):
            return None, k
        z = factors.solve(res)
        rz_next = float(res @ z)
        p = z + (rz_next / rz) * p
        rz = rz_next
    return None, max_iter


def _local_region(prob: Problem, r: np.ndarray) -> np.ndarray | None:
    """(V,) mask of the free particles that carry the residual, or None when they are many.

    The fewest particles holding :data:`LOCAL_SHARE` of ``|R|^2``, grown by
    :data:`LOCAL_RINGS` rings of spring neighbours; None when that is more than
    :data:`LOCAL_FRACTION` of the free particles.
    """
    free = prob.free
    f2 = np.zeros(free.size)
    f2[free] = np.einsum("ij,ij->i", r.reshape(-1, 3), r.reshape(-1, 3))
    total = float(f2.sum())
    if not total > 0:
        return None
    order = np.argsort(f2)[::-1]
    k = int(np.searchsorted(np.cumsum(f2[order]), LOCAL_SHARE * total)) + 1
    region = np.zeros(free.size, dtype=bool)
    region[order[:k]] = True
    for _ in range(LOCAL_RINGS):
        region |= (prob.neighbours @ region.astype(np.float64)) > 0
    region &= free
    n = int(region.sum())
    return region if 0 < n <= LOCAL_FRACTION * int(free.sum()) else None


def _relax_locally(prob: Problem, x, r, tol: float, stats: dict):
    """Newton on the particles that carry the residual, all others held (nonlinear elimination).

    Where the residual lives in a small part of the net (the free edges of a corner-supported
    net, whose compressed springs make them nearly unstable) the global Newton iteration
    converges slowly and needs shifts; relaxing that part alone first is cheap (a small
    factorisation per step). The part is relaxed until its own residual is a fraction
    :data:`LOCAL_TARGET` of the residual outside it. Returns ``x`` (unchanged when the
    residual is spread over the net).
    """
    region = _local_region(prob, r)
    if region is None:
        return x
    sub = prob.held_except(region)
    outside = np.sqrt(max(np.sum(r * r) - np.sum(sub.forces(x) ** 2), 0.0)) / prob.reference
    inner = {"factorizations": 0, "local_iterations": 0, "escapes": 0}
    xl, _, it, _, _, _ = newton(sub, x, max(LOCAL_TARGET * outside, 0.1 * tol), LOCAL_MAX_ITER,
                                False, localize=False, stats=inner)
    stats["local_iterations"] += it
    stats["local_factorizations"] += inner["factorizations"]
    stats["escapes"] += inner["escapes"]
    return xl if prob.potential(xl) <= prob.potential(x) else x


def _negative_curvature(h: sp.csr_matrix, bound: float) -> tuple[np.ndarray, float] | None:
    """Unit eigenvector and eigenvalue of the most negative eigenvalue of ``h``.

    ``bound > 0`` with ``h + bound I`` positive definite: every eigenvalue exceeds -bound,
    so the one nearest -bound is the smallest (shift-invert Lanczos about -bound; dense
    below 1500 unknowns). None when it is not negative or Lanczos fails.
    """
    try:
        if h.shape[0] <= 1500:
            w, v = np.linalg.eigh(h.toarray())
            lam, vec = float(w[0]), v[:, 0]
        else:
            w, v = spla.eigsh(h.tocsc(), k=1, sigma=-bound, which="LM", tol=1e-6)
            lam, vec = float(w[0]), v[:, 0]
    except Exception:  # Lanczos did not converge, or the shifted matrix is singular
        return None
    return (vec / np.linalg.norm(vec), lam) if lam < 0 else None


def _escape(prob: Problem, x, pot, r, h, bound: float, length: float):
    """Step along the direction of negative curvature of H from a point near a saddle.

    The direction is signed to descend (R . v >= 0) and its length doubled from ``length``
    while the potential keeps falling (the quadratic model is unbounded below along it).
    Returns ``(x, pot, r)``, unchanged when no step lowers the potential.
    """
    found = _negative_curvature(h, bound)
    if found is None:
        return x, pot, r
    v, _ = found
    if r @ v < 0:
        v = -v
    best = (pot, x, r)
    step = max(length, 1e-9)
    for _ in range(40):
        xt = x.copy()
        xt.reshape(-1)[prob.dofs] += step * v
        pt = prob.potential(xt)
        if not (np.isfinite(pt) and pt < best[0]):
            break
        best = (pt, xt, prob.forces(xt).ravel()[prob.dofs])
        step *= 2.0
    return best[1], best[0], best[2]


def newton(prob: Problem, x: np.ndarray, tol: float, max_iter: int, predict: bool, *,
           localize: bool = True, reuse: bool = True, vertical: bool = True,
           stats: dict | None = None, cache: AnalysisCache | None = None):
    """Newton on the potential with an inertia-controlled shift, a line search and local
    relaxation of the part of the net that carries the residual.

    Each step solves (H + mu I) dx = R with the smallest shift mu >= 0 that makes the matrix
    positive definite, which the inertia of its L D L^T factors shows: the search starts
    from the last shift divided by :data:`SHIFT_DECAY` (or none) and grows by
    :data:`SHIFT_GROWTH` from :data:`SHIFT_START`. Where H is positive definite this is
    Newton's method (quadratic convergence); where compressed springs make it indefinite,
    or a flat net makes it singular, the step is a descent direction that still uses the
    negative curvature (a Levenberg-Marquardt / trust-region step).

    Before an unshifted step, when nearly all of the residual sits on a small part of the
    net, that part is relaxed alone first (:func:`_relax_locally`); every step and every
    local relaxation lowers the potential, so the iteration still descends to a minimum.

    A shifted step cannot leave a saddle point whose negative mode the residual does not
    excite (a symmetric net converging in its symmetric subspace): it would crawl towards
    the saddle, linearly and then stall at round-off. When H stays indefinite below the
    shift in use for :data:`SADDLE_STREAK` iterations in a row, the next step goes along
    the eigenvector of H's most negative eigenvalue instead, as far as the potential falls.

    With ``predict`` the start is the force-density sag (:func:`predictor`) and, with
    ``vertical``, its vertical coordinates settled alone (:func:`settle_vertically`). With
    ``reuse``, while the last tangent factorised was positive definite without a shift, a
    step is first tried by conjugate gradients on the current tangent preconditioned with
    those factors (:func:`_krylov_step`: a modified Newton step with an inexact inner
    solve); it is kept when it converges and the potential falls with the full step, and
    any doubt (negative curvature, slow convergence, a shortened step) sends the iteration
    back to a fresh factorisation with its shift search, so the safeguards above stay as
    they are.

    Returns ``(x, rel, iterations, history, message, stats)`` (the iterations count the
    vertical start's steps too); ``stats`` counts the
    factorisations of the whole tangent, the local steps and their factorisations, the
    escapes from saddles, the steps on reused factors and their CG iterations, and the
    vertical start's steps and factorisations. ``cache`` keeps PARDISO's analysis of the
    tangent's pattern (default: one of its own for this call); the start's force-density
    Laplacian and vertical tangent share one pattern, so they share a cache.
    """
    if stats is None:
        stats = {"factorizations": 0, "local_iterations": 0, "local_factorizations": 0,
                 "escapes": 0, "krylov_steps": 0, "krylov_iterations": 0, "vertical_iterations": 0,
                 "vertical_factorizations": 0}
    asm = StiffnessAssembler(prob.tangent_springs, prob.dofs)
    if predict and prob.rel(prob.forces(x)) > tol:
        with AnalysisCache() as start:
            x = predictor(prob, x, start)
            if vertical:
                x = settle_vertically(prob, x, stats, start)
    dofs = prob.dofs
    f, pot = prob.state(x)
    r = f.ravel()[dofs]
    rel = prob.rel(r)
    hist = [rel]
    mu = 0.0  # last shift used, relative to the mean diagonal of H
    streak = 0  # iterations in a row with H indefinite below the shift in use
    it = 0
    message = "max_iter reached"

    def done(rel):  # the floor is below FLOOR_CAP: not needed (nor computed) above it
        return rel <= tol or (rel <= FLOOR_CAP and rel <= prob.floor(x))

    memo = {"definite": True}  # the last tangent factorised was positive definite
    factors = None  # of the last tangent, when positive definite without a shift
    with AnalysisCache() if cache is None else nullcontext(cache) as cache:  # H's analysis, kept
        while it < max_iter:
            if done(rel):
                message = "converged" if rel <= tol else "converged to the round-off floor"
                break
            if reuse and factors is not None and mu == 0.0 and rel <= KRYLOV_BELOW:
                dx, k = _krylov_step(asm.product(x), r, factors, min(KRYLOV_TOL, np.sqrt(rel)),
                                     KRYLOV_MAX_ITER)
                stats["krylov_iterations"] = stats.get("krylov_iterations", 0) + k
                if dx is not None:
                    alpha, xt, pt, rt = line_search(prob, x, pot, r, dx, 0)
                    if alpha == 1.0:
                        it += 1
                        stats["krylov_steps"] = stats.get("krylov_steps", 0) + 1
                        x, pot, r = xt, pt, rt
                        rel = prob.rel(r)
                        hist.append(rel)
                        continue
            if factors is not None:
                factors.close()
                factors = None
            if localize and mu <= LOCAL_SHIFT:
                xl = _relax_locally(prob, x, r, tol, stats)
                if xl is not x:
                    x = xl
                    f, pot = prob.state(x)
                    r = f.ravel()[dofs]
                    rel = prob.rel(r)
                    if done(rel):
                        continue
            it += 1
            dx, shift, below, scale, h, factors = _shifted_step(asm, x, r, mu, cache, stats, memo)
            if dx is None:
                message = "no descent step found (the stiffness is singular)"
                break
            streak = streak + 1 if below and shift > 0 else 0
            if streak >= SADDLE_STREAK:
                streak = 0
                xe, pe, re = _escape(prob, x, pot, r, h, shift * scale, float(np.linalg.norm(dx)))
                if pe < pot:
                    stats["escapes"] += 1
                    x, pot, r = xe, pe, re
                    rel = prob.rel(r)
                    hist.append(rel)
                    mu = shift
                    continue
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
            if done(rel):
                message = "converged" if rel <= tol else "converged to the round-off floor"
        if factors is not None:
            factors.close()
    return x, rel, it + stats.get("vertical_iterations", 0), np.array(hist), message, stats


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

