"""Springs: topology counts by closed form, Hooke's law, and derivatives by finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from hexfem import InputError, PolyMesh, hexagon_net
from hexfem.formfinding.springs import (
    SPRING_TYPES,
    StiffnessAssembler,
    damping_forces,
    gershgorin_bound,
    make_springs,
    spring_energy,
    spring_forces,
    spring_tensions,
    springs_from_mesh,
    stiffness_matrix,
    topology_pairs,
)


def perturbed_net(n=9, amplitude=0.1, seed=0):
    mesh = hexagon_net(n).mesh
    rng = np.random.default_rng(seed)
    return mesh, mesh.vertices + amplitude * rng.standard_normal(mesh.vertices.shape)


@pytest.mark.parametrize("n", [3, 9, 30])
def test_hexagon_topology_counts_and_lengths(n):
    """Per hexagon: 6 short diagonals (length sqrt(3) h) and 3 long ones (2 h), none shared.

    A short diagonal (v_i, v_{i+2}) is the two-edge path through v_{i+1}; at a valence-3
    vertex two edges bound exactly one face, so no two hexagons share one; a long diagonal
    joins opposite corners and also lies in one hexagon. Regular hexagon of side h: short
    diagonal sqrt(3) h, long diagonal 2 h.
    """
    net = hexagon_net(n, side=6.0)
    mesh = net.mesh
    h = 6.0 / n
    topo = topology_pairs(mesh)
    assert len(topo["stretch"]) == mesh.n_edges
    assert len(topo["shear"]) == 6 * mesh.n_faces
    assert len(topo["bend"]) == 3 * mesh.n_faces
    x = mesh.vertices
    for name, expected in (("stretch", h), ("shear", np.sqrt(3) * h), ("bend", 2 * h)):
        p = topo[name]
        length = np.linalg.norm(x[p[:, 0]] - x[p[:, 1]], axis=1)
        np.testing.assert_allclose(length, expected, rtol=1e-12)
        assert np.all(p[:, 0] < p[:, 1])
    s = springs_from_mesh(mesh, kinds="stretch,bend")
    assert s.counts() == {"stretch": mesh.n_edges, "shear": 0, "bend": 3 * mesh.n_faces}


def test_quad_and_triangle_rules():
    """A 2x1 quad strip: 7 edges, 2 diagonals per quad, no bend; a triangle fan: no shear."""
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]], float)
    quads = PolyMesh.from_faces(v, [[0, 1, 4, 3], [1, 2, 5, 4]])
    t = topology_pairs(quads)
    assert len(t["stretch"]) == 7 and len(t["shear"]) == 4 and len(t["bend"]) == 0
    tris = PolyMesh.from_faces(v, [[0, 1, 4], [0, 4, 3]])
    t = topology_pairs(tris)
    assert len(t["shear"]) == 0 and len(t["bend"]) == 0


def test_rest_length_factor_and_per_type_values():
    mesh = hexagon_net(6).mesh
    s = springs_from_mesh(
        mesh,
        stiffness={"stretch": 3.0, "shear": 2.0, "bend": 1.0},
        rest_length_factor={"stretch": 0.0, "shear": 0.5, "bend": 1.5},
        damping=0.25,
    )
    length0 = np.linalg.norm(mesh.vertices[s.pairs[:, 0]] - mesh.vertices[s.pairs[:, 1]], axis=1)
    for code, (k, f) in enumerate([(3.0, 0.0), (2.0, 0.5), (1.0, 1.5)]):
        sel = s.kind == code
        assert np.all(s.stiffness[sel] == k)
        np.testing.assert_allclose(s.rest_length[sel], f * length0[sel], rtol=1e-15)
    assert np.all(s.damping == 0.25)
    with pytest.raises(InputError, match="stiffness"):
        springs_from_mesh(mesh, stiffness=-1.0)
    with pytest.raises(InputError, match="springs"):
        springs_from_mesh(mesh, kinds="stretch,twist")
    with pytest.raises(InputError, match="itself"):
        make_springs([[0, 0]], n_vertices=2, stiffness=1.0)


def test_hookes_law_one_spring():
    """F_1 = K (L - |x1 - x2|) (x1 - x2) / |x1 - x2|: K = 2, L = 1, |d| = 5 (3-4-0 triangle)."""
    s = make_springs([[0, 1]], n_vertices=2, stiffness=2.0, rest_length=1.0)
    x = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0]])
    f = spring_forces(x, s)
    np.testing.assert_allclose(f[0], 2.0 * (1.0 - 5.0) * np.array([3, 4, 0]) / 5.0, rtol=1e-15)
    np.testing.assert_allclose(f[1], -f[0], rtol=1e-15)
    assert spring_tensions(x, s)[0] == pytest.approx(8.0)
    assert spring_energy(x, s) == pytest.approx(0.5 * 2.0 * 16.0)
    # L = 0: linear spring, F = -K d (force density q = K)
    lin = make_springs([[0, 1]], n_vertices=2, stiffness=2.0, rest_length=0.0)
    np.testing.assert_allclose(spring_forces(x, lin)[0], -2.0 * x[0], rtol=1e-15)


def test_forces_are_minus_energy_gradient_and_balance():
    mesh, x = perturbed_net()
    s = springs_from_mesh(mesh, rest_length_factor={"stretch": 0.8, "shear": 1.2, "bend": 1.5},
                          stiffness={"stretch": 3.0, "shear": 2.0, "bend": 1.0})
    f = spring_forces(x, s)
    rng = np.random.default_rng(1)
    for _ in range(5):
        d = rng.standard_normal(x.shape)
        h = 1e-6
        de = (spring_energy(x + h * d, s) - spring_energy(x - h * d, s)) / (2 * h)
        assert de == pytest.approx(-np.sum(f * d), rel=1e-7)
    # internal forces: zero resultant and zero moment (Newton's third law, central forces)
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(x, f).sum(axis=0), 0.0, atol=1e-11)


def test_stiffness_matrix_is_the_force_jacobian():
    mesh, x = perturbed_net()
    s = springs_from_mesh(mesh, rest_length_factor={"stretch": 0.8, "shear": 1.2, "bend": 1.5})
    h_mat = stiffness_matrix(x, s)
    assert abs(h_mat - h_mat.T).max() == 0.0
    rng = np.random.default_rng(2)
    d = rng.standard_normal(x.shape)
    eps = 1e-6
    df = (spring_forces(x + eps * d, s) - spring_forces(x - eps * d, s)) / (2 * eps)
    np.testing.assert_allclose(h_mat @ d.ravel(), -df.ravel(), rtol=1e-6, atol=1e-6 * np.abs(df).max())
    # eliminated DOFs: the reduced matrix is the sub-matrix
    keep = np.arange(9, 3 * mesh.n_vertices, 2)
    red = StiffnessAssembler(s, keep)(x)
    assert abs(red - h_mat[keep][:, keep]).max() < 1e-12 * abs(h_mat).max()
    # the product without assembly: the derivative of the forces along a direction that
    # moves only the kept DOFs, by central differences
    p = np.zeros(3 * mesh.n_vertices)
    p[keep] = rng.standard_normal(keep.size)
    dfk = (spring_forces(x + eps * p.reshape(-1, 3), s) - spring_forces(x - eps * p.reshape(-1, 3), s)) / (2 * eps)
    hp = StiffnessAssembler(s, keep).product(x)(p[keep])
    np.testing.assert_allclose(hp, -dfk.ravel()[keep], rtol=1e-6, atol=1e-6 * np.abs(dfk).max())


def test_upper_triangle_and_shift_of_the_assembled_tangent():
    # what a symmetric factorisation reads: the upper triangle of H + shift I, taken here
    # from the whole matrix with scipy (an independent extraction), entry for entry
    import scipy.sparse as sp

    mesh, x = perturbed_net()
    s = springs_from_mesh(mesh, rest_length_factor=0.9)
    keep = np.arange(4, 3 * mesh.n_vertices)
    asm = StiffnessAssembler(s, keep)
    values = asm.values(x)
    h = stiffness_matrix(x, s)[keep][:, keep]
    for shift in (0.0, 37.5):
        want = sp.triu(h + shift * sp.identity(keep.size), format="csr")
        got = asm.upper(values, shift)
        rows = [got.indices[got.indptr[i]:got.indptr[i + 1]] for i in range(keep.size)]
        assert all(np.all(np.diff(c) > 0) for c in rows)  # sorted, as it says
        assert np.array_equal(got.indptr, want.indptr) and np.array_equal(got.indices, want.indices)
        assert np.abs(got.data - want.data).max() <= 1e-12 * abs(h).max()
        assert abs(asm.matrix(values, shift) - (h + shift * sp.identity(keep.size))).max() <= 1e-12 * abs(h).max()
    assert np.array_equal(asm.matrix(values).data, values)  # the shift did not leak into the values


def test_compressed_spring_eigenvalues_and_convexification():
    """Two free particles, one spring: eigenvalues 2K (axial), 2q, 2q (q = K(1 - L/l)), 0 x3."""
    k, rest, length = 5.0, 2.0, 1.0  # compressed: q = -5
    s = make_springs([[0, 1]], n_vertices=2, stiffness=k, rest_length=rest)
    x = np.array([[0.0, 0.0, 0.0], [length, 0.0, 0.0]])
    q = k * (1 - rest / length)
    w = np.linalg.eigvalsh(stiffness_matrix(x, s).toarray())
    np.testing.assert_allclose(np.sort(w), np.sort([2 * k, 2 * q, 2 * q, 0, 0, 0]), atol=1e-12)
    wc = np.linalg.eigvalsh(stiffness_matrix(x, s, convexify=True).toarray())
    np.testing.assert_allclose(np.sort(wc), [0, 0, 0, 0, 0, 2 * k], atol=1e-12)
    assert gershgorin_bound(x, s).max() >= np.abs(w).max()


def test_gershgorin_bound_on_a_net():
    mesh, x = perturbed_net()
    s = springs_from_mesh(mesh, rest_length_factor=1.3)
    w = np.linalg.eigvalsh(stiffness_matrix(x, s).toarray())
    assert np.abs(w).max() <= gershgorin_bound(x, s).max() * (1 + 1e-12)


def test_dashpots_act_on_the_stretch_rate_only():
    mesh, x = perturbed_net()
    s = springs_from_mesh(mesh, damping=3.0)
    omega = np.array([0.3, -0.2, 0.7])
    rigid = np.cross(omega, x) + np.array([1.0, 2.0, 3.0])  # rigid motion: no stretch rate
    np.testing.assert_allclose(damping_forces(x, rigid, s), 0.0, atol=1e-12)
    # one spring pulled apart at unit speed along its axis: force -c on the moving end
    one = make_springs([[0, 1]], n_vertices=2, stiffness=1.0, damping=3.0)
    xx = np.array([[1.0, 0, 0], [0.0, 0, 0]])
    v = np.array([[1.0, 0.5, 0], [0.0, 0, 0]])
    np.testing.assert_allclose(damping_forces(xx, v, one), [[-3.0, 0, 0], [3.0, 0, 0]], atol=1e-15)


def test_spring_types_constant():
    assert SPRING_TYPES == ("stretch", "shear", "bend")
