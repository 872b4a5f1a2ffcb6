"""The Newton matrix of the augmented Lagrangian reduced to one kind of unknown.

The Hessian of ``L_A`` in (vertices q; planes p = (a_1, a_2, e) per face) is
``A = [[H_qq, H_qp], [H_pq, H_pp]]`` with ``H_pp`` block-diagonal (3 x 3 per face) and the
coupling ``H_pq`` one 3 x 3 block ``C_c`` per corner c = (vertex i, face j). Two Schur
complements solve it:

- :class:`PlaneElimination` (a fairness term couples the vertices): the planes are
  eliminated face by face, the factorised matrix is ``H_qq - H_qp H_pp^-1 H_pq`` over the
  free vertices (3 per vertex, the sparsity of the face-vertex graph);
- :class:`VertexElimination` (no fairness): ``H_qq`` is then 3 x 3 block-diagonal too
  (``2 w_i I + kappa sum_j n_j n_j^T``, positive definite for any multipliers), so the
  vertices are eliminated vertex by vertex and the factorised matrix is ``H_pp - H_pq H_qq^-1
  H_qp`` over the planes: 3 unknowns per face, coupled only to the faces sharing a vertex
  (on a hexagonal net 7 blocks a row against about 13 for the vertex system, and 3 F < 3 N
  unknowns), about ten times cheaper to factorise and to solve with.

Either way ``A`` is positive definite exactly when the factorised complement is (the
eliminated blocks are), so the factorisation's verdict decides between the Newton and the
Gauss-Newton matrix as before. The sparsity pattern is fixed per problem, so the
factorisation reuses its ordering (:class:`hexfem.linalg.AnalysisCache`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def _inverse3(a: np.ndarray) -> np.ndarray:
    """Inverses of a stack (n, 3, 3) of symmetric matrices by cofactors (no zero determinant)."""
    c00 = a[:, 1, 1] * a[:, 2, 2] - a[:, 1, 2] * a[:, 2, 1]
    c01 = a[:, 1, 2] * a[:, 2, 0] - a[:, 1, 0] * a[:, 2, 2]
    c02 = a[:, 1, 0] * a[:, 2, 1] - a[:, 1, 1] * a[:, 2, 0]
    c11 = a[:, 0, 0] * a[:, 2, 2] - a[:, 0, 2] * a[:, 2, 0]
    c12 = a[:, 0, 1] * a[:, 2, 0] - a[:, 0, 0] * a[:, 2, 1]
    c22 = a[:, 0, 0] * a[:, 1, 1] - a[:, 0, 1] * a[:, 1, 0]
    det = a[:, 0, 0] * c00 + a[:, 0, 1] * c01 + a[:, 0, 2] * c02
    out = np.stack([c00, c01, c02, c01, c11, c12, c02, c12, c22], axis=1) / det[:, None]
    return out.reshape(-1, 3, 3)


class _Pattern:
    """A fixed CSR pattern of an n x n matrix and where listed entries land in it."""

    def __init__(self, n: int, rows: list, cols: list):
        keys = np.concatenate(rows) * n + np.concatenate(cols)
        uniq, pos = np.unique(keys, return_inverse=True)
        self.n, self.nnz = n, uniq.size
        r = uniq // n
        self.indices = (uniq % n).astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(r, minlength=n))]).astype(np.int32)
        splits = np.cumsum([len(x) for x in rows])[:-1]
        self.pos = np.split(pos, splits)  # per listed piece
        upper = r <= self.indices
        self.upper = np.flatnonzero(upper)
        self.upper_indices = self.indices[upper]
        self.upper_indptr = np.concatenate(
            [[0], np.cumsum(np.bincount(r[upper], minlength=n))]).astype(np.int32)

    def add(self, data: np.ndarray, piece: int, values: np.ndarray) -> None:
        data += np.bincount(self.pos[piece], weights=values, minlength=self.nnz)

    def matrices(self, data: np.ndarray) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """The full and the upper-triangular CSR matrices with the given pattern values."""
        shape = (self.n, self.n)
        full = sp.csr_matrix((data, self.indices, self.indptr), shape=shape)
        upper = sp.csr_matrix((data[self.upper], self.upper_indices, self.upper_indptr),
                              shape=shape)
        return full, upper


class _System:
    """A factorised Newton matrix A of L_A in (vertices; planes), one kind eliminated.

    ``blocks`` per size group: ``(Hpp, B, a, nf)`` with ``Hpp`` (f, 3, 3) the plane block,
    ``B`` (f, 3, 3k) ``d^2 L_A / d plane d q`` of the face's corners, ``a`` (f, k, 3) the
    constraint derivatives by the plane unknowns, ``nf`` (f, 3) the normals. Applies
    ``A^-1``, the constraint Jacobian J and its transpose (the KKT step of :meth:`kkt`).
    """

    def __init__(self, model, blocks):
        self.model, self.blocks = model, blocks

    def solve(self, rq: np.ndarray, rp: list):  # pragma: no cover - abstract
        raise NotImplementedError

    def jac(self, xq: np.ndarray, xp: list) -> list:
        """Linearised change of every corner constraint, per group (f, k)."""
        return [np.einsum("fki,fi->fk", xq[g.verts], nf) + np.einsum("fka,fa->fk", a, x)
                for g, (_, _, a, nf), x in zip(self.model.groups, self.blocks, xp)]

    def jac_t(self, mu: list):
        """``J^T mu``: (N, 3) vertex part and per-group (f, 3) plane part."""
        m = self.model
        rq = np.zeros((m.N, 3))
        rp = []
        for g, (_, _, a, nf), u in zip(m.groups, self.blocks, mu):
            rq += m.scatter(g, u[:, :, None] * nf[:, None, :])
            rp.append(np.einsum("fk,fka->fa", u, a))
        return rq, rp

    def kkt(self, gf: np.ndarray, ev, step, kappa: float, *, rtol: float = 1e-2,
            max_cg: int = 12):
        """The Newton step of the KKT conditions, from the factorised L_A matrix A.

        The AL step solves ``A dx = -(g_f + J^T y)``; the KKT step ``W dx + J^T lam+ = -g_f``,
        ``J dx = -c`` (W = A - kappa J^T J) is ``dx = -A^-1 (g_f + J^T mu)`` with
        ``(J A^-1 J^T) mu = c - J A^-1 g_f`` and ``lam+ = mu - kappa c``. That system is solved
        by conjugate gradients from ``mu = y`` with the preconditioner kappa: ``kappa J A^-1
        J^T`` has its eigenvalues at 1 but for the few constraint combinations that J hardly
        determines (nearly dependent corners), the ones on which the multiplier iteration
        ``lam += kappa c`` crawls. Each CG step is one solve with the existing factorisation.

        Returns (xq, xp, lam+ per group, cg iterations), or None when a curvature is not
        positive or the residual is not below ``rtol`` of its start within ``max_cg``.
        """
        v0q, v0p = self.solve(gf, [np.zeros_like(x) for x in step[1]])
        if v0q is None:
            return None
        c = [item[1] for item in ev]
        mu = [item[2].copy() for item in ev]
        wq = -step[0] - v0q
        wp = [-x - v for x, v in zip(step[1], v0p)]
        r = [ci + jx for ci, jx in zip(c, self.jac(*step))]  # c + J dx_AL

        def dot(u, v):
            return float(sum(np.sum(a * b) for a, b in zip(u, v)))

        r0 = max(float(np.abs(x).max(initial=0.0)) for x in r)
        target = rtol * r0
        z = [kappa * x for x in r]
        pdir = [x.copy() for x in z]
        rz = dot(r, z)
        it = 0
        for it in range(1, max_cg + 1):
            aq, ap = self.solve(*self.jac_t(pdir))
            if aq is None:
                return None
            sp_ = self.jac(aq, ap)
            curv = dot(pdir, sp_)
            if not curv > 0:
                return None
            step_len = rz / curv
            mu = [u + step_len * v for u, v in zip(mu, pdir)]
            wq = wq + step_len * aq
            wp = [u + step_len * v for u, v in zip(wp, ap)]
            r = [u - step_len * v for u, v in zip(r, sp_)]
            if max(float(np.abs(x).max(initial=0.0)) for x in r) <= target:
                break
            if it == max_cg:
                return None  # not converged: the trial is given up
            z = [kappa * x for x in r]
            rz_new = dot(r, z)
            pdir = [u + (rz_new / rz) * v for u, v in zip(z, pdir)]
            rz = rz_new
        xq = -(v0q + wq)
        xp = [-(u + v) for u, v in zip(v0p, wp)]
        lam = [u - kappa * ci for u, ci in zip(mu, c)]
        return xq, xp, lam, it

    def planes(self, xp: list) -> np.ndarray:
        """Per-group plane parts -> (F, 3)."""
        out = np.zeros((self.model.F, 3))
        for g, x in zip(self.model.groups, xp):
            out[g.faces] = x
        return out


# ---------------------------------------------------------------------- planes eliminated
class PlaneElimination:
    """The vertex system ``H_qq - H_qp H_pp^-1 H_pq`` (any fairness)."""

    def __init__(self, model):
        nq, prob = model.nq, model.prob
        rows, cols = [np.arange(nq)], [np.arange(nq)]
        for g in model.groups:
            r = np.broadcast_to(g.dofs[:, :, None], (len(g.faces), 3 * g.k, 3 * g.k))
            c = np.broadcast_to(g.dofs[:, None, :], r.shape)
            g.keep = ((r >= 0) & (c >= 0)).reshape(-1)
            rows.append(r.reshape(-1)[g.keep])
            cols.append(c.reshape(-1)[g.keep])
        fair = None
        if prob.lap is not None:
            fi = np.flatnonzero(prob.free)
            fair = sp.coo_matrix(2 * prob.fairness * sp.kron(model.LtL[fi][:, fi], sp.identity(3)))
            rows.append(fair.row)
            cols.append(fair.col)
        self.pattern = pat = _Pattern(nq, rows, cols)
        self.base = np.zeros(pat.nnz)
        pat.add(self.base, 0, np.repeat(2 * prob.w[prob.free], 3))
        if fair is not None:
            pat.add(self.base, len(model.groups) + 1, fair.data)
        self.model = model

    def system(self, blocks, kappa: float, shift: float, factor):
        """Factorise; the :class:`_System`, or None unless A is positive definite."""
        m, pat = self.model, self.pattern
        data = self.base.copy()
        if shift:
            data[pat.pos[0]] += shift
        eliminated = []
        for i, (g, (Hpp, B, a, nf)) in enumerate(zip(m.groups, blocks)):
            try:
                np.linalg.cholesky(Hpp)
            except np.linalg.LinAlgError:
                return None
            Hinv = np.linalg.inv(Hpp)
            K = -np.matmul(B.transpose(0, 2, 1), np.matmul(Hinv, B))
            nn = kappa * nf[:, :, None] * nf[:, None, :]
            for j in range(g.k):
                K[:, 3 * j:3 * j + 3, 3 * j:3 * j + 3] += nn
            pat.add(data, i + 1, K.reshape(-1)[g.keep])
            eliminated.append(Hinv)
        solve_q = factor(*pat.matrices(data))
        if solve_q is None:
            return None
        return _VertexSystem(m, blocks, eliminated, solve_q)


class _VertexSystem(_System):
    def __init__(self, model, blocks, Hinv, solve_q):
        super().__init__(model, blocks)
        self.Hinv, self.solve_q = Hinv, solve_q

    def solve(self, rq: np.ndarray, rp: list):
        """``A [xq; xp] = [rq; rp]`` with rq (N, 3) (fixed rows ignored), rp per group (f, 3)."""
        m = self.model
        rhs = rq.copy()
        for g, Hinv, (_, B, _, _), r in zip(m.groups, self.Hinv, self.blocks, rp):
            rhs -= m.scatter(g, np.einsum("fpa,fp->fa", B, np.einsum("fpq,fq->fp", Hinv, r)))
        z = self.solve_q(m.free_part(rhs))
        if z is None or not np.all(np.isfinite(z)):
            return None, None
        xq = m.from_free(z)
        xp = []
        for g, Hinv, (_, B, _, _), r in zip(m.groups, self.Hinv, self.blocks, rp):
            dq = xq[g.verts].reshape(len(g.faces), -1)
            xp.append(np.einsum("fpq,fq->fp", Hinv, r - np.einsum("fpa,fa->fp", B, dq)))
        return xq, xp


# ---------------------------------------------------------------------- vertices eliminated
class VertexElimination:
    """The plane system ``H_pp - H_pq H_qq^-1 H_qp`` (no fairness: H_qq block-diagonal)."""

    def __init__(self, model):
        groups = model.groups
        self.model = model
        # every corner in group order: its vertex and face
        self.vert = np.concatenate([g.verts.reshape(-1) for g in groups])
        self.face = np.concatenate([np.repeat(g.faces, g.k) for g in groups])
        free = model.prob.free[self.vert]
        cf = np.flatnonzero(free)  # corners at free vertices, sorted by vertex
        cf = cf[np.argsort(self.vert[cf], kind="stable")]
        v = self.vert[cf]
        start = np.flatnonzero(np.r_[True, v[1:] != v[:-1]])
        deg = np.diff(np.r_[start, v.size])
        # corner pairs at one vertex, by degree: (vertices, r, s) -> corners r and s
        self.by_degree = [cf[start[deg == k][:, None] + np.arange(k)]
                          for k in np.unique(deg)]  # (vertices of degree k, k) corners
        self.first = np.concatenate([np.repeat(c[:, :, None], c.shape[1], axis=2).reshape(-1)
                                     for c in self.by_degree] or [np.zeros(0, np.int64)])
        self.second = np.concatenate([np.repeat(c[:, None, :], c.shape[1], axis=1).reshape(-1)
                                      for c in self.by_degree] or [np.zeros(0, np.int64)])
        self.free_corners = np.flatnonzero(free)
        three = np.arange(3)

        def block(fi, fj):  # rows and columns of the 3 x 3 blocks (fi, fj) of the plane system
            r = 3 * fi[:, None, None] + three[None, :, None]
            c = 3 * fj[:, None, None] + three[None, None, :]
            return np.broadcast_to(r, (fi.size, 3, 3)).reshape(-1), np.broadcast_to(
                c, (fi.size, 3, 3)).reshape(-1)

        faces = np.concatenate([g.faces for g in groups])  # group order, as the blocks come
        dr, dc = block(faces, faces)
        pr, pc = block(self.face[self.first], self.face[self.second])
        self.pattern = _Pattern(3 * model.F, [dr, pr], [dc, pc])
        # the pairs come as one (3k x 3k) product per vertex, entries in the order (vertex, r,
        # p, s, q); the pattern lists them as (vertex, r, s, p, q)
        pos, start, order = self.pattern.pos[1], 0, []
        for c in self.by_degree:
            nv, k = c.shape
            idx = start + np.arange(nv * k * k * 9).reshape(nv, k, k, 3, 3)
            order.append(idx.transpose(0, 1, 3, 2, 4).reshape(-1))
            start += idx.size
        self.positions = np.concatenate([self.pattern.pos[0]] + [pos[o] for o in order])
        self.degree_vertices = [self.vert[c[:, 0]] for c in self.by_degree]
        # the coupling Q = H_pq H_qq^-1 (3F x 3N, one 3 x 3 block C_c H_qq^-1 per free corner) in
        # CSR, its entries coming as (corner in by_degree order, plane unknown, coordinate)
        cq = np.concatenate([c.reshape(-1) for c in self.by_degree] or [np.zeros(0, np.int64)])
        rows = np.broadcast_to(3 * self.face[cq][:, None, None] + three[:, None], (cq.size, 3, 3))
        cols = np.broadcast_to(3 * self.vert[cq][:, None, None] + three, (cq.size, 3, 3))
        keys = rows.reshape(-1) * (3 * model.N) + cols.reshape(-1)
        self.q_order = np.argsort(keys, kind="stable")
        self.q_indices = cols.reshape(-1)[self.q_order].astype(np.int32)
        self.q_indptr = np.concatenate([[0], np.cumsum(np.bincount(
            rows.reshape(-1), minlength=3 * model.F))]).astype(np.int32)
        vf = self.vert[self.free_corners]
        self.hqq_index = (9 * vf[:, None] + np.arange(9)).reshape(-1)
        self.w2 = 2 * model.prob.w

    def system(self, blocks, kappa: float, shift: float, factor):
        """Factorise; the :class:`_System`, or None unless A is positive definite."""
        m, pat = self.model, self.pattern
        N = m.N
        # H_qq per vertex: (2 w + shift) I + kappa sum over its corners of n n^T
        nf_c = np.concatenate([np.repeat(nf, g.k, axis=0)
                               for g, (_, _, _, nf) in zip(m.groups, blocks)])[self.free_corners]
        nn = kappa * nf_c[:, :, None] * nf_c[:, None, :]
        Hqq = np.bincount(self.hqq_index, weights=nn.reshape(-1), minlength=9 * N).reshape(N, 3, 3)
        Hqq += (self.w2 + shift)[:, None, None] * np.eye(3)
        Hqq_inv = _inverse3(Hqq) * m.prob.free[:, None, None]
        # C per corner (3 plane unknowns x 3 coordinates), group order
        C = np.concatenate([B.reshape(len(g.faces), 3, g.k, 3).transpose(0, 2, 1, 3)
                            .reshape(-1, 3, 3) for g, (_, B, _, _) in zip(m.groups, blocks)])
        # -C_r H_qq^-1 C_s^T for every pair of corners (r, s) at one vertex: G (-H^-1) G^T with
        # G the vertex's corner blocks stacked (3k x 3), beside the faces' own blocks H_pp
        pieces, coupling = [np.concatenate([H for H, _, _, _ in blocks]).reshape(-1)], []
        for c, v in zip(self.by_degree, self.degree_vertices):
            nv, k = c.shape
            G = C[c].reshape(nv, 3 * k, 3)
            GH = np.matmul(G, -Hqq_inv[v])  # -C_c H_qq^-1 of the vertex's corners
            coupling.append(GH.reshape(-1))
            pieces.append(np.matmul(GH, G.transpose(0, 2, 1)).reshape(-1))
        data = np.bincount(self.positions, weights=np.concatenate(pieces), minlength=pat.nnz)
        solve_p = factor(*pat.matrices(data))
        if solve_p is None:
            return None
        Q = sp.csr_matrix((-np.concatenate(coupling)[self.q_order], self.q_indices, self.q_indptr),
                          shape=(3 * m.F, 3 * N))
        return _PlaneSystem(m, blocks, Q, Hqq_inv, solve_p)


class _PlaneSystem(_System):
    def __init__(self, model, blocks, Q, Hqq_inv, solve_p):
        super().__init__(model, blocks)
        self.Q, self.Hqq_inv, self.solve_p = Q, Hqq_inv, solve_p

    def solve(self, rq: np.ndarray, rp: list):
        """``A [xq; xp] = [rq; rp]`` with rq (N, 3) (fixed rows ignored), rp per group (f, 3):
        ``S xp = rp - Q rq`` with the plane system S and Q = H_pq H_qq^-1, then ``xq = H_qq^-1
        rq - Q^T xp``."""
        m = self.model
        z = self.solve_p(self.planes(rp).reshape(-1) - self.Q @ rq.reshape(-1))
        if z is None or not np.all(np.isfinite(z)):
            return None, None
        xq = np.einsum("iab,ib->ia", self.Hqq_inv, rq) - (self.Q.T @ z).reshape(-1, 3)
        xpf = z.reshape(m.F, 3)
        return xq, [xpf[g.faces] for g in m.groups]
