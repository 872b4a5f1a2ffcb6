"""Planarization of deep corner-supported force-density nets (issue 20, the hard cases).

The nets: hexagon_net(n) of a 6 m triangle hung from its six corner vertices by linear
stretch springs (rest length 0: the force-density method) under equal particle weights,
scaled to a 1.5 m rise. They are full of sliver panels near the supports (at n = 60, 237 of
571 faces are less than a tenth as wide as they are long) whose planes the solver must turn
far; the former solver stalled on them (planarity 5e-5 / 4e-4 after its 200 iterations).

Closest, not just planar: the first-order (KKT) conditions are checked with multipliers
found independently by least squares, and at n = 30 the Hessian of the Lagrangian, written
out here, is positive definite on the null space of the constraint Jacobian (a minimum, not
a saddle).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from hexfem import GeometryWarning, hexagon_net
from hexfem.formfinding import form_find
from hexfem.planarization import planarize


@pytest.fixture(scope="module")
def nets():
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        for n in (30, 60):
            ff = form_find(hexagon_net(n, side=6.0).mesh, supports="corners", springs="stretch",
                           rest_length_factor=0.0, rise=1.5, mass=1.0)
            out[n] = (ff.mesh, ff.supports)
    return out


def _kkt(mesh, r, free):
    """Variables z = (free q, n_j, d_j); constraints n_j . q_i + d_j (corners), |n_j|^2 - 1.

    Returns the gradient of f, the sparse Jacobian and the multipliers by least squares.
    """
    p, F, vi, fj = mesh.vertices, mesh.n_faces, mesh.face_indices, mesh.halfedge_face
    q, nrm, off = r.vertices, r.normals, r.offsets
    V, M = mesh.n_vertices, vi.size
    col = -np.ones(V, dtype=int)
    col[free] = np.arange(int(free.sum()))
    nq = 3 * int(free.sum())
    ok = free[vi]
    rows, cols, vals = [], [], []
    for a in range(3):
        rows += [np.flatnonzero(ok), np.arange(M), M + np.arange(F)]
        cols += [3 * col[vi[ok]] + a, nq + 3 * fj + a, nq + 3 * np.arange(F) + a]
        vals += [nrm[fj[ok], a], q[vi, a], 2 * nrm[:, a]]
    rows.append(np.arange(M))
    cols.append(nq + 3 * F + fj)
    vals.append(np.ones(M))
    J = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(M + F, nq + 4 * F))
    g = np.zeros(nq + 4 * F)
    g[:nq] = (2 * (q - p))[free].ravel()
    lam = spla.spsolve(sp.csc_matrix(J @ J.T), -(J @ g))  # least squares: normal equations
    # the constraints hold at the result
    c = np.concatenate([np.einsum("ij,ij->i", nrm[fj], q[vi]) + off[fj],
                        np.einsum("ij,ij->i", nrm, nrm) - 1])
    return g, J, lam, c, nq


@pytest.mark.parametrize("n, fixed", [(30, None), (30, "corners"), (60, None), (60, "corners")],
                         ids=["n30-free", "n30-corners", "n60-free", "n60-corners"])
def test_deep_force_density_nets_converge_to_the_closest_planar_mesh(nets, n, fixed):
    mesh, supports = nets[n]
    fixed = supports if fixed else None  # the six corner vertices the net hangs from
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)  # anticlastic rims: non-convex panels
        r = planarize(mesh, fixed=fixed)  # default tol 1e-9 and iteration limit; raises if not
    assert r.converged and r.planarity_max <= 1e-9
    assert r.input_planarity.max() > 1e-2
    free = np.ones(mesh.n_vertices, bool)
    free[r.fixed] = False
    if fixed is not None:
        assert r.fixed.size == 6
        np.testing.assert_array_equal(r.vertices[r.fixed], mesh.vertices[r.fixed])
    g, J, lam, c, nq = _kkt(mesh, r, free)
    h = float(np.mean(mesh.edge_lengths))
    assert np.abs(c).max() < 1e-9 * h
    # first order: grad f + J^T lam = 0 for the least-squares multipliers (relative to |grad f|)
    assert np.abs(g + J.T @ lam).max() < 1e-6 * np.abs(g).max()
    if n != 30:
        return
    # second order: the Hessian of the Lagrangian on the null space of J is positive definite
    F, vi, fj, M = mesh.n_faces, mesh.face_indices, mesh.halfedge_face, mesh.face_indices.size
    col = -np.ones(mesh.n_vertices, dtype=int)
    col[free] = np.arange(int(free.sum()))
    W = np.zeros((J.shape[1], J.shape[1]))
    W[np.arange(nq), np.arange(nq)] = 2.0
    ok = free[vi]
    for a in range(3):  # d^2 (lam_ij n_j . q_i) / dq_i dn_j = lam_ij
        i, j = 3 * col[vi[ok]] + a, nq + 3 * fj[ok] + a
        np.add.at(W, (i, j), lam[:M][ok])
        np.add.at(W, (j, i), lam[:M][ok])
        k = nq + 3 * np.arange(F) + a  # lam_j (|n_j|^2 - 1)
        W[k, k] += 2 * lam[M:]
    _, s, vt = np.linalg.svd(J.toarray())
    Z = vt[np.sum(s > 1e-10 * s[0]):].T
    assert np.linalg.eigvalsh(Z.T @ W @ Z).min() > 1e-6
