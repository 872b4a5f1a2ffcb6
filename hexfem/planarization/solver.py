"""The closest planar mesh by an augmented Lagrangian method on vertices and face planes.

Unknowns: the displacements ``d_i = q_i - p_i`` of the free vertices and one plane per face,
a unit normal ``n_j`` and an offset ``e_j`` about the face's reference point ``r_j`` (all in
scaled units: lengths in mean edges). Corner constraints ``c_ij = n_j . (p_i - r_j + d_i) +
e_j = 0``; ``p_i - r_j`` is formed once, so ``c`` carries round-off of the size of the face,
not of the whole mesh, and the penalty ``kappa`` can multiply it without spoiling the
multipliers.

Each Newton step moves a normal in its tangent plane, ``n + a_1 t_1 + a_2 t_2``, and is
retracted onto the unit sphere (normal and offset divided by the new length): the step then
never leaves ``|n| = 1``, which a linearised normalisation constraint does by the square of
the rotation. A face's plane unknowns ``(a_1, a_2, e)`` touch only its own corners and,
without fairness, a vertex's displacement touches only its own corners too, so the Newton
system is reduced to one kind of unknown (:mod:`hexfem.planarization.elimination`): to the
planes (3 F unknowns, vertices eliminated vertex by vertex) without fairness, to the free
vertices (planes eliminated face by face) with it; either is assembled into a fixed pattern
so the factorisation can reuse its ordering.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp

from .convexity import _plane_basis
from .elimination import PlaneElimination, VertexElimination, _System
from .problem import _Problem

log = logging.getLogger("hexfem")

# Augmented Lagrangian parameters (scaled units: lengths in mean edges, weights of mean 1).
KAPPA0 = 1e3  # initial penalty
KAPPA_MAX = 1e6  # beyond it round-off in kappa * c spoils the multipliers
KAPPA_GROWTH = 10.0  # penalty increase when |c| did not fall by DECREASE
DECREASE = 0.25
MAX_INNER = 50  # inner steps before an outer update is forced
C_FLOOR = 1e-12  # constraint violation (mean edges) treated as round-off
# CG iterations of a KKT trial; a trial not converged by then is rejected (the accepted ones
# took at most 11 on the form-found n = 90 net, the rejected ones ran to 20 and were wasted)
KKT_MAX_CG = 12
STALL = 40  # iterations without halving the stationarity (once planar) before giving up


class _Group:
    """The faces of one size k: their corners, vertices and places in the vertex system."""

    def __init__(self, mesh, prob: _Problem, k: int, dof: np.ndarray):
        self.k = k
        self.faces = np.flatnonzero(mesh.face_sizes == k)
        self.corners = mesh.face_offsets[self.faces][:, None] + np.arange(k)  # (f, k)
        self.verts = mesh.face_indices[self.corners]  # (f, k)
        self.P = prob.p[self.verts] - prob.ref[self.faces][:, None, :]  # (f, k, 3) exact offsets
        self.dofs = dof[self.verts].reshape(len(self.faces), 3 * k)  # -1: fixed
        self.flat = (3 * self.verts[..., None] + np.arange(3)).reshape(-1)  # into (N, 3).ravel()


class Model:
    """Objective, corner constraints and the vertex-plane Newton system of one problem.

    Parameters
    ----------
    prob : _Problem
        The problem in scaled units (see :mod:`hexfem.planarization.problem`).
    """

    def __init__(self, prob: _Problem):
        mesh = prob.mesh
        self.prob = prob
        self.N, self.F, self.M = mesh.n_vertices, mesh.n_faces, mesh.face_indices.size
        free = prob.free
        self.free_flat = np.repeat(free, 3)
        dof = -np.ones((self.N, 3), dtype=np.int64)
        dof[free] = np.arange(3 * int(free.sum())).reshape(-1, 3)
        self.nq = 3 * int(free.sum())
        self.groups = [_Group(mesh, prob, int(k), dof) for k in np.unique(mesh.face_sizes)]
        self.LtL = None if prob.lap is None else sp.csr_matrix(prob.lap.T @ prob.lap)
        # no fairness: the vertex block is 3 x 3 block-diagonal, the smaller system is the planes'
        self.elimination = (VertexElimination(self) if prob.lap is None
                            else PlaneElimination(self))

    # ------------------------------------------------------------------ unknowns
    def free_part(self, a: np.ndarray) -> np.ndarray:
        """(N, 3) -> the free entries, flat."""
        return a.reshape(-1)[self.free_flat]

    def from_free(self, z: np.ndarray) -> np.ndarray:
        """Flat free entries -> (N, 3) with zeros at fixed vertices."""
        out = np.zeros(3 * self.N)
        out[self.free_flat] = z
        return out.reshape(-1, 3)

    def objective(self, d: np.ndarray) -> float:
        """sum_i w_i |d_i|^2 (+ fairness |L q|^2) in scaled units."""
        prob = self.prob
        f = float(np.einsum("i,ij,ij->", prob.w, d, d))
        if self.LtL is not None:
            lq = prob.lap @ (prob.p + d)
            f += prob.fairness * float(np.sum(lq * lq))
        return f

    def objective_gradient(self, d: np.ndarray) -> np.ndarray:
        """(N, 3) gradient of :meth:`objective`."""
        prob = self.prob
        g = 2 * prob.w[:, None] * d
        if self.LtL is not None:
            g += 2 * prob.fairness * (self.LtL @ (prob.p + d))
        return g

    def scatter(self, g: _Group, values: np.ndarray) -> np.ndarray:
        """Sum per-corner 3-vectors (f, k, 3) onto their vertices: (N, 3)."""
        return np.bincount(g.flat, weights=values.reshape(-1), minlength=3 * self.N).reshape(-1, 3)

    # ------------------------------------------------------------------ constraints
    def evaluate(self, d, n, e, lam, kappa):
        """Per size group: corner offsets U, constraints c, first-order multipliers y; and L_A.

        ``L_A = f + lam . c + kappa / 2 |c|^2``; ``y = lam + kappa c``.
        """
        value = self.objective(d)
        out = []
        for g in self.groups:
            U = g.P + d[g.verts]
            c = np.einsum("fki,fi->fk", U, n[g.faces]) + e[g.faces][:, None]
            L = lam[g.corners]
            value += float(np.sum(L * c) + 0.5 * kappa * np.sum(c * c))
            out.append((U, c, L + kappa * c))
        return out, value

    def violation(self, ev) -> float:
        """Largest |c| (mean edges)."""
        return max((float(np.abs(c).max(initial=0.0)) for _, c, _ in ev), default=0.0)

    def lagrangian_gradient(self, d, n, ev, which: int) -> float:
        """Infinity norm of the gradient of f + m . c with m the multipliers ``ev[.][which]``.

        ``which = 2`` takes y (the inner gradient of L_A); the normal components are taken in
        the tangent plane (the normalisation's own multiplier removes the radial one).
        """
        gq = self.objective_gradient(d)
        worst = 0.0
        for g, item in zip(self.groups, ev):
            U, m = item[0], item[which]
            nf = n[g.faces]
            gq += self.scatter(g, m[:, :, None] * nf[:, None, :])
            gn = np.einsum("fk,fki->fi", m, U)
            gn -= np.einsum("fi,fi->f", gn, nf)[:, None] * nf
            worst = max(worst, float(np.abs(gn).max(initial=0.0)),
                        float(np.abs(m.sum(axis=1)).max(initial=0.0)))
        return max(worst, float(np.abs(self.free_part(gq)).max(initial=0.0)))

    def stationarity(self, d, n, e, lam) -> float:
        """Infinity norm of the gradient of the Lagrangian f + lam . c (mean-edge units)."""
        ev, _ = self.evaluate(d, n, e, lam, 0.0)
        return self.lagrangian_gradient(d, n, [(U, c, L) for U, c, L in ev], 2)

    # ------------------------------------------------------------------ Newton step
    def step(self, d, n, ev, kappa: float, exact: bool, shift: float, factor):
        """Newton (``exact``) or Gauss-Newton step of L_A, reduced by ``self.elimination``.

        The Hessian of L_A in (d; a_1, a_2, e per face) is ``[[H_qq, H_qp], [H_pq, H_pp]]``
        with block-diagonal H_pp (3 x 3 per face), and H_qq block-diagonal (3 x 3 per vertex)
        without fairness; one block is eliminated (see :mod:`.elimination`). The exact Hessian adds
        the multiplier terms ``y_i [t_1 t_2 0]`` (vertex-normal coupling) and the curvature of
        the retraction ``-sum y c`` on the normal block; Gauss-Newton drops both. ``shift`` is
        added to the whole diagonal.

        Returns
        -------
        (dz, dplane, basis, slope, system) or None
            Free displacement step, (F, 3) plane step (a_1, a_2, de), the tangent bases, the
            directional derivative of L_A and the factorised :class:`_System`; None unless
            the Hessian is positive definite.
        """
        t1, t2 = _plane_basis(n)
        T = np.stack([t1, t2], axis=1)  # (F, 2, 3) rows t1, t2
        gq = self.objective_gradient(d)
        blocks, gp = [], []
        for g, (U, c, y) in zip(self.groups, ev):
            f, k = len(g.faces), g.k
            nf, Tf = n[g.faces], T[g.faces]
            gq += self.scatter(g, y[:, :, None] * nf[:, None, :])
            a = np.ones((f, k, 3))
            a[:, :, :2] = np.matmul(U, Tf.transpose(0, 2, 1))  # (t_1, t_2) . U, and 1 for e
            gp.append(np.matmul(y[:, None, :], a)[:, 0])
            Hpp = kappa * np.matmul(a.transpose(0, 2, 1), a)
            if exact:
                Hpp[:, :2, :2] -= np.einsum("fk,fk->f", y, c)[:, None, None] * np.eye(2)
            if shift:
                Hpp += shift * np.eye(3)
            # B[f, p, i, :] = d^2 L_A / d plane_p d q_i
            B = kappa * a.transpose(0, 2, 1)[:, :, :, None] * nf[:, None, None, :]
            if exact:
                B[:, :2] += y[:, None, :, None] * Tf[:, :, None, :]
            blocks.append((Hpp, B.reshape(f, 3, 3 * k), a, nf))
        system = self.elimination.system(blocks, kappa, shift, factor)
        if system is None:
            return None
        xq, xp = system.solve(-gq, [-x for x in gp])
        if xq is None:
            return None
        dz = self.free_part(xq)
        slope = float(self.free_part(gq) @ dz) + sum(float(np.sum(u * v)) for u, v in zip(gp, xp))
        system.step = (xq, xp)
        return dz, system.planes(xp), (t1, t2), slope, system

    @staticmethod
    def retract(n, e, dplane, basis, alpha: float):
        """Planes after the step alpha: ``n + alpha (a_1 t_1 + a_2 t_2)`` and ``e + alpha de``,
        both divided by the new normal's length."""
        t1, t2 = basis
        m = n + alpha * (dplane[:, :1] * t1 + dplane[:, 1:2] * t2)
        s = np.linalg.norm(m, axis=1)
        return m / s[:, None], (e + alpha * dplane[:, 2]) / s

    # ------------------------------------------------------------------ planarity
    def planarity(self, d: np.ndarray) -> np.ndarray:
        """(F,) planarity of q = p + d: largest corner distance to the face's least-squares
        plane over its mean edge (as :meth:`PolyMesh.face_planarity`, without a new mesh)."""
        q = self.prob.p + d
        out = np.zeros(self.F)
        for g in self.groups:
            pts = q[g.verts]
            edge = np.linalg.norm(np.roll(pts, -1, axis=1) - pts, axis=2).mean(axis=1)
            pts = pts - pts.mean(axis=1, keepdims=True)
            _, vec = np.linalg.eigh(np.matmul(pts.transpose(0, 2, 1), pts))  # 3 x 3 scatter
            dist = np.abs(np.einsum("fki,fi->fk", pts, vec[:, :, 0])).max(axis=1)
            out[g.faces] = np.where(edge > 0, dist / np.where(edge > 0, edge, 1.0), 0.0)
        return out


def solve(model: Model, d, n, e, *, tol, optimality_tol, max_iter, monitor, factor):
    """Augmented Lagrangian method with Newton / Gauss-Newton inner steps.

    For fixed multipliers lam and penalty kappa, ``L_A = f + lam . c + kappa/2 |c|^2`` is
    decreased by damped Newton steps: with the exact Hessian of L_A while it is positive
    definite (quadratic convergence near a minimum), else with its Gauss-Newton part
    (positive definite), and an Armijo line search on L_A along the retracted step. When the
    inner gradient is small the multipliers are updated (lam += kappa c) if the constraint
    violation fell by a factor 4, otherwise kappa grows tenfold (Bertsekas 1982; Nocedal &
    Wright 2006, Alg. 17.4). The method needs no constraint qualification; the corner
    constraints lack one on nearly flat meshes.

    Parameters
    ----------
    model : Model
    d, n, e : arrays
        Start: displacements (N, 3), unit normals (F, 3), offsets (F,).
    tol, optimality_tol : float
        Planarity (relative to each face's mean edge) and Lagrangian-gradient tolerances.
    max_iter : int
    monitor : callable
        ``monitor(k, d, planarity, stationarity)`` after every iteration.
    factor : callable
        ``factor(full, upper) -> solve`` with ``solve(b) -> x`` for ``full x = b`` (``upper``
        is its upper triangle), or None unless the matrix is positive definite.

    Returns
    -------
    d, n, e, lam, iterations, stationarity, planarity, info
    """
    lam = np.zeros(model.M)
    kappa, c_target = KAPPA0, np.inf
    info = {"newton_steps": 0, "gauss_newton_steps": 0, "multiplier_updates": 0,
            "penalty_increases": 0, "backtracks": 0}
    stationarity, planarity, iterations, inner_steps = np.inf, np.inf, 0, 0
    skip = skip_next = 0  # after a failed Newton attempt, skip 1, 3, 7... attempts
    best = (np.inf, 0)  # best stationarity so far and its iteration

    ev, la = model.evaluate(d, n, e, lam, kappa)
    kkt_ok = False
    kkt_skip = kkt_skip_next = 0  # after a rejected KKT trial, skip 1, 3, 7... (reset by outer updates)
    for iterations in range(1, max_iter + 1):
        damping = 1e-10 * kappa
        res, exact = None, skip == 0
        if exact:  # Newton step if the exact Hessian of L_A is positive definite
            res = model.step(d, n, ev, kappa, True, damping, factor)
            exact = res is not None
            skip = skip_next = 0 if exact else 2 * skip_next + 1
        else:
            skip -= 1
        while res is None and damping < 1e6:  # Gauss-Newton: positive definite but for round-off
            res = model.step(d, n, ev, kappa, False, damping, factor)
            damping = max(1e-8, 100 * damping)
        if res is None:
            log.warning("planarize: no usable step at iteration %d", iterations)
            break
        dz, dplane, basis, slope, system = res
        if kkt_ok and kkt_skip > 0:
            kkt_skip -= 1
        elif kkt_ok:
            trial = _try_kkt(model, system, d, n, e, ev, basis, kappa, stationarity)
            kkt_skip = kkt_skip_next = 0 if trial is not None else 2 * kkt_skip_next + 1
            if trial is not None:
                d, n, e, lam_new, cg = trial
                for g, u in zip(model.groups, lam_new):
                    lam[g.corners] = u
                info["kkt_steps"] = info.get("kkt_steps", 0) + 1
                info["cg_iterations"] = info.get("cg_iterations", 0) + cg
                info["newton_steps"] += 1
                ev, la = model.evaluate(d, n, e, lam, kappa)
                inner_steps = 0
                c_target = DECREASE * model.violation(ev)
                stationarity = model.stationarity(d, n, e, lam)
                planarity = float(model.planarity(d).max(initial=0.0))
                monitor(iterations, d, planarity, stationarity)
                log.debug("planarize %d: planarity %.3g stationarity %.3g kkt step (%d cg) kappa "
                          "%.0e", iterations, planarity, stationarity, cg, kappa)
                if planarity <= tol and stationarity <= optimality_tol:
                    break
                continue
        alpha = 1.0
        while True:  # Armijo backtracking on L_A
            dt = d + alpha * model.from_free(dz)
            nt, et = model.retract(n, e, dplane, basis, alpha)
            evt, lat = model.evaluate(dt, nt, et, lam, kappa)
            if lat <= la + 1e-4 * alpha * slope or alpha < 1e-8:
                break
            if abs(slope) <= 1e-13 * max(1.0, abs(la)):
                alpha = 1.0  # the decrease is below the round-off of L_A: take the full step
                dt = d + model.from_free(dz)
                nt, et = model.retract(n, e, dplane, basis, 1.0)
                evt, lat = model.evaluate(dt, nt, et, lam, kappa)
                break
            alpha *= 0.5
            info["backtracks"] += 1
        d, n, e, ev, la = dt, nt, et, evt, lat
        info["newton_steps" if exact else "gauss_newton_steps"] += 1
        inner_steps += 1
        # -------------------------------------------- outer update of lam or kappa
        inner = model.lagrangian_gradient(d, n, ev, 2)
        c_inf = model.violation(ev)
        kkt_ok = alpha == 1.0
        if (inner <= max(0.5 * optimality_tol, 0.1 * kappa * c_inf) or alpha < 1e-8
                or inner_steps >= MAX_INNER):
            if c_inf > c_target and c_inf > C_FLOOR and kappa < KAPPA_MAX:
                kappa = min(KAPPA_MAX, kappa * KAPPA_GROWTH)
                info["penalty_increases"] += 1
            else:
                for g, (_, _, y) in zip(model.groups, ev):
                    lam[g.corners] = y
                c_target = DECREASE * c_inf
                info["multiplier_updates"] += 1
            inner_steps = 0
            skip = skip_next = kkt_skip = kkt_skip_next = 0
            ev, la = model.evaluate(d, n, e, lam, kappa)
        stationarity = model.stationarity(d, n, e, lam)
        planarity = float(model.planarity(d).max(initial=0.0))
        monitor(iterations, d, planarity, stationarity)
        log.debug("planarize %d: planarity %.3g stationarity %.3g inner %.3g step %.3g "
                  "kappa %.0e %s", iterations, planarity, stationarity, inner, alpha, kappa,
                  "newton" if exact else "gauss-newton")
        if planarity <= tol and stationarity <= optimality_tol:
            break
        if stationarity < 0.5 * best[0]:
            best = (stationarity, iterations)
        elif planarity <= tol and iterations - best[1] >= STALL:
            info["stalled"] = True  # planar, but the gradient stopped falling: round-off floor
            break
    info["kappa"] = kappa
    return d, n, e, lam, iterations, stationarity, planarity, info


def _try_kkt(model: Model, system: _System, d, n, e, ev, basis, kappa, stationarity):
    """A KKT (SQP) step from the AL factorisation, kept if it halves both the constraint
    violation and the Lagrangian gradient; else None (the caller takes the AL step)."""
    gf = model.objective_gradient(d)
    out = system.kkt(gf, ev, system.step, kappa, max_cg=KKT_MAX_CG)
    if out is None:
        return None
    xq, xp, lam_new, cg = out
    dt = d + xq * model.free_flat.reshape(-1, 3)
    nt, et = model.retract(n, e, system.planes(xp), basis, 1.0)
    lam_full = np.zeros(model.M)
    for g, u in zip(model.groups, lam_new):
        lam_full[g.corners] = u
    evt, _ = model.evaluate(dt, nt, et, lam_full, 0.0)
    c_now, c_new = model.violation(ev), model.violation(evt)
    st_new = model.stationarity(dt, nt, et, lam_full)
    log.debug("   kkt trial: cg %d  violation %.3g -> %.3g  stationarity %.3g -> %.3g", cg,
              c_now, c_new, stationarity, st_new)
    if not (c_new <= 0.5 * c_now or c_new <= C_FLOOR):
        return None
    if not (st_new <= 0.5 * stationarity):
        return None
    return dt, nt, et, lam_new, cg
