"""Patch recovery (Zienkiewicz & Zhu 1992) reproduces a linear field exactly, on any mesh it is given.

A least-squares plane through values sampled from a plane is that plane, whatever the
patch: the recovered value at every (part, node) must be the field at the node, in that
part's frame, to round-off. Shared by every recovery of a mesh (its linear map is formed
once and kept), so the tests also alternate meshes and move nodes.
"""

from __future__ import annotations

import numpy as np

from hexfem.fem.cases import planar_dome
from hexfem.fem.meshing import mesh_parts, part_frames
from hexfem.fem.recovery import patch_recovery

_GP = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) / np.sqrt(3.0)


def _gauss(nodes, conn):
    """(T, 4, 3) the 2 x 2 Gauss points of bilinear quads."""
    X = nodes[conn]
    xi, eta = _GP[:, 0], _GP[:, 1]
    N = 0.25 * np.stack([(1 - xi) * (1 - eta), (1 + xi) * (1 - eta), (1 + xi) * (1 + eta), (1 - xi) * (1 + eta)], 1)
    return np.einsum("ga,tai->tgi", N, X)


def _field(coef, frames, part, xyz):
    """Per part a linear field c0 + c1 x + c2 y of its own frame's in-plane coordinates, 2 components."""
    xy = np.einsum("...ij,...j->...i", frames[part][..., :2, :], xyz)
    c = coef[part]  # (..., 3, 2)
    return c[..., 0, :] + xy[..., :1] * c[..., 1, :] + xy[..., 1:2] * c[..., 2, :]


def _check(mesh, surf, coef):
    frames = part_frames(mesh)
    conn, part = np.asarray(surf.elements), np.asarray(surf.part)
    g = _gauss(surf.nodes, conn)
    values = _field(coef, frames, np.broadcast_to(part[:, None], g.shape[:2]), g)
    node, pk, rec = patch_recovery(conn, part, frames, surf.nodes, g, values)
    expected = _field(coef, frames, pk, surf.nodes[node])
    scale = np.abs(values).max()
    np.testing.assert_allclose(rec, expected, rtol=0, atol=1e-10 * scale)
    # every (part, node) of the mesh is there once
    assert len(node) == len(np.unique(part[:, None] * len(surf.nodes) + conn))


def test_linear_fields_recovered_exactly_on_alternating_meshes():
    _, dome = planar_dome(6)
    rng = np.random.default_rng(1)
    coarse = mesh_parts(dome, mesh_size=0.4, element="quad")
    fine = mesh_parts(dome, mesh_size=0.25, element="quad")
    for surf in (coarse, fine, coarse, fine):  # each mesh's kept map, and a new field each time
        _check(dome, surf, rng.standard_normal((dome.n_faces, 3, 2)))


def test_moved_nodes_get_their_own_recovery():
    import dataclasses

    _, dome = planar_dome(6)
    surf = mesh_parts(dome, mesh_size=0.4, element="quad")
    coef = np.random.default_rng(2).standard_normal((dome.n_faces, 3, 2))
    _check(dome, surf, coef)
    # the same connectivity, every node moved at random by up to 4 mm (a non-affine move: a
    # kept map of the first mesh would not reproduce the field on it); the field is taken in
    # the part frames, so nodes may leave their planes
    moved = surf.nodes + np.random.default_rng(3).uniform(-0.004, 0.004, surf.nodes.shape)
    _check(dome, dataclasses.replace(surf, nodes=moved), coef)
