"""Junction ties of the thin-solid model (hexfem.fem.solid.tie_matrix) on a hand-built L-junction.

A panel (0.2 m x 0.2 m, 12 mm, in z = 0) with a wall (0.1 m high, 24 mm, in y = 0) hanging
from its edge y = 0. Panel and wall are tied, not mitred: the wall's nodes along the edge
follow the panel's solid. The wall's top through-thickness line runs along y from -12 mm to
+12 mm at z = 0: its outer node lies 12 mm outside the panel's outline (the panel's solid is
0 <= y <= 0.2, |z| <= 6 mm). At a 5 mm mesh that is about 2.4 heights of the panel's edge
elements: the earlier rule (the master element with the largest smallest barycentric
coordinate among the 48 nearest centroids, refused below -1.5) refused this tie
("cannot tie the junction node"), as it refused the pavilion's joint sub-models at h/2 and h/4.
"""

from __future__ import annotations

import numpy as np
import pytest

from hexfem.errors import InputError
from hexfem.fem import solid as solid_mod
from hexfem.fem.solid import solid_nodes, tie_matrix
from hexfem.fem.solid_mesh import thin_solid_mesh
from hexfem.net.polymesh import PolyMesh

T_PANEL, T_WALL, A, H = 0.012, 0.024, 0.2, 0.1


def l_junction(mesh_size: float, order: int = 2):
    from skfem import Basis, ElementTetP1, ElementTetP2, MeshTet

    v = np.array([[0, 0, 0], [A, 0, 0], [A, A, 0], [0, A, 0], [A, 0, -H], [0, 0, -H]], float)
    net = PolyMesh.from_faces(v, [[0, 1, 2, 3], [1, 0, 5, 4]])
    kind = np.array([0, 1])
    solid = thin_solid_mesh(net, np.array([T_PANEL, T_WALL]), mesh_size=mesh_size, kind=kind)
    tm = MeshTet(np.ascontiguousarray(solid.points.T), np.ascontiguousarray(solid.tets.T))
    sb = Basis(tm, ElementTetP2() if order == 2 else ElementTetP1(), intorder=2)
    nodes = solid_nodes(solid, tm, sb)
    return solid, tm, sb, nodes


@pytest.fixture(scope="module")
def fine():
    solid, tm, sb, nodes = l_junction(0.005)
    P, slave, gap = tie_matrix(solid, tm, sb, nodes, order=2)
    return solid, tm, sb, nodes, P, slave, gap


def test_fine_mesh_ties_the_overhanging_wall_line(fine):
    solid, tm, sb, nodes, P, slave, gap = fine
    x = nodes.points[slave]
    # every tied node is a wall node on the edge line y = 0, z = 0 plane of the panel ...
    assert np.all(np.abs(x[:, 2]) <= 1e-9) and np.all(np.abs(x[:, 1]) <= T_WALL / 2 + 1e-9)
    # ... the top line of the wall: y = -12, 0, +12 mm along the whole edge
    assert np.allclose(np.unique(np.round(x[:, 1], 9)), [-T_WALL / 2, 0.0, T_WALL / 2])
    # the largest gap is the outer node's distance from the panel's solid (y >= 0): 12 mm
    assert gap == pytest.approx(T_WALL / 2, rel=1e-9)
    # tied rows only read free nodes, and each row's weights sum to one (constants tied exactly)
    assert P[:, slave].nnz == 0
    assert np.allclose(np.asarray(P.sum(axis=1)).ravel(), 1.0, atol=1e-12)


def test_ties_reproduce_linear_fields_and_balance_moments(fine):
    solid, tm, sb, nodes, P, slave, gap = fine
    x = nodes.points
    rng = np.random.default_rng(3)
    a, B = rng.normal(size=3), rng.normal(size=(3, 3))
    u = a + x @ B.T  # any linear field (a rigid motion is one), componentwise
    assert np.allclose(P @ u, u, atol=1e-12 * np.abs(u).max())
    # a force f on a tied node passes to the master nodes as P^T f: the same resultant and the
    # same moment about the origin (virtual work of the rigid motions, which the tie keeps)
    s = int(np.flatnonzero(slave & (x[:, 1] < -T_WALL / 2 + 1e-9))[0])
    f = np.array([3.0, -2.0, 5.0])
    w = P[s].toarray().ravel()
    F = w[:, None] * f[None, :]
    assert np.allclose(F.sum(axis=0), f, atol=1e-12)
    assert np.allclose(np.cross(x, F).sum(axis=0), np.cross(x[s], f), atol=1e-12)


def test_inside_nodes_interpolate_quadratics_outside_extend_to_first_order(fine):
    solid, tm, sb, nodes, P, slave, gap = fine
    y = nodes.points[:, 1]
    u = (y - 0.05) ** 2  # quadratic across the panel's width
    tied = P @ u
    inner = slave & (y > T_WALL / 2 - 1e-9)  # inside the panel's solid: its P2 interpolation, exact
    assert np.allclose(tied[inner], u[inner], atol=1e-13)
    outer = slave & (y < -T_WALL / 2 + 1e-9)
    # outside: u(x_c) + u'(x_c) (y - y_c) from the closest point y_c = 0 of the panel:
    # 0.05^2 + 2 (0 - 0.05) (-0.012) = 0.0025 + 0.0012 (the quadratic's own value 0.062^2 = 0.003844)
    assert np.allclose(tied[outer], 0.0025 + 0.0012, atol=1e-13)


def test_coarse_and_fine_meshes_tie_the_same_gap():
    for h in (0.04, 0.02, 0.01):
        _, _, _, gap = (lambda s, m, b, n: (None, None, None, tie_matrix(s, m, b, n, order=2)[2]))(*l_junction(h))
        assert gap == pytest.approx(T_WALL / 2, rel=1e-9)


def test_linear_elements_tie_too():
    solid, tm, sb, nodes = l_junction(0.01, order=1)
    P, slave, gap = tie_matrix(solid, tm, sb, nodes, order=1)
    u = nodes.points @ np.array([1.0, -2.0, 0.5]) + 0.3
    assert np.allclose(P @ u, u, atol=1e-12) and gap == pytest.approx(T_WALL / 2, rel=1e-9)


def test_a_node_beyond_its_thickness_is_refused(monkeypatch):
    # with the limit at 0.4 of the wall's 24 mm (9.6 mm), the 12 mm overhang no longer meets the panel
    monkeypatch.setattr(solid_mod, "TIE_GAP_LIMIT", 0.4)
    solid, tm, sb, nodes = l_junction(0.02)
    with pytest.raises(InputError, match=r"lies 12 mm from them, more than its part's thickness 24 mm"):
        tie_matrix(solid, tm, sb, nodes, order=2)
