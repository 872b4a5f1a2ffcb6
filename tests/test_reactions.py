"""Reactions per support group: statics of the feet, against equilibrium and symmetry."""

from __future__ import annotations

import numpy as np
import pytest

from hexfem.fem import Loads, Structure, parse_support
from hexfem.fem.analysis import analyze
from hexfem.fem.cases import planar_dome
from hexfem.fem.reactions import support_groups
from hexfem.materials import get_material
from hexfem.net.polymesh import PolyMesh


@pytest.fixture(scope="module")
def dome():
    net, mesh = planar_dome(9, rise=1.2)
    return net, mesh, Structure.panels(mesh, thickness=0.012, material=get_material("plywood"))


@pytest.mark.parametrize("spec, nodes_min", [("corner-edges:clamped", 3), ("corners:pinned", 2)])
def test_three_feet_of_a_symmetric_dome_carry_equal_shares(dome, spec, nodes_min):
    net, mesh, st = dome
    sup = [parse_support(mesh, spec, corners=net.corner_vertices)]
    an = analyze(st, sup, Loads(), mesh_size=0.12)
    rows = an.summary["reactions"]
    assert len(rows) == 3  # one group per foot, whichever way the feet are held
    assert all(r["nodes"] >= nodes_min for r in rows)
    # the weight from the geometry (area x thickness x density x g), shared by three-fold symmetry
    ply = get_material("plywood")
    weight = float(mesh.face_areas.sum()) * 0.012 * ply.density * 9.81
    F = np.array([r["force_n"] for r in rows])
    # equilibrium: the feet together carry the applied load to round-off
    np.testing.assert_allclose(F.sum(axis=0), [0.0, 0.0, weight], rtol=0, atol=1e-11 * weight)
    # symmetry (up to the asymmetry of the unstructured mesh): W / 3 each, equal thrusts
    np.testing.assert_allclose(F[:, 2], weight / 3, rtol=5e-4)
    h = np.array([r["horizontal_n"] for r in rows])
    np.testing.assert_allclose(h, h.mean(), rtol=1e-3)
    assert h.mean() > 0.1 * weight  # a shell on three feet pushes them apart
    # the reaction on the structure points inwards, towards the plan centre, 120 degrees apart
    centre = mesh.vertices[:, :2].mean(axis=0)
    for r in rows:
        out = np.asarray(r["centroid_m"][:2]) - centre
        cos = -np.dot(r["force_n"][:2], out) / (np.linalg.norm(r["force_n"][:2]) * np.linalg.norm(out))
        assert cos > 0.999
    ang = np.sort(np.degrees(np.arctan2(F[:, 1], F[:, 0])) % 360)
    np.testing.assert_allclose(np.diff(ang), 120.0, atol=0.1)
    assert all(r["clamped"] == (spec.endswith("clamped")) for r in rows)


def test_cantilever_root_carries_the_weight_and_its_moment():
    # a strip 2 m x 0.2 m clamped along x = 0 under self-weight: statics of the whole strip give
    # the root force W up and the root moment W L / 2 about -y (the load's moment is +W L/2 y)
    L, b, t = 2.0, 0.2, 0.02
    mesh = PolyMesh.from_faces(np.array([[0, 0, 0], [L, 0, 0], [L, b, 0], [0, b, 0.0]]), [[0, 1, 2, 3]])
    st = Structure.panels(mesh, thickness=t, material=get_material("steel"))
    an = analyze(st, [parse_support(mesh, "x=0:clamped")], Loads(), mesh_size=0.05)
    (row,) = an.summary["reactions"]
    W = L * b * t * get_material("steel").density * 9.81
    np.testing.assert_allclose(row["force_n"], [0, 0, W], atol=1e-10 * W)
    np.testing.assert_allclose(row["centroid_m"], [0, b / 2, 0], atol=1e-12)
    np.testing.assert_allclose(row["moment_nm"], [0, -W * L / 2, 0], atol=1e-9 * W * L)
    assert row["horizontal_n"] == pytest.approx(0.0, abs=1e-10 * W)


def test_groups_split_by_connectivity_not_by_support():
    # two separate points of one support are two groups; a node held by two supports is counted once
    x = np.arange(4.0)
    pts = np.r_[np.c_[x, 0 * x, 0 * x], np.c_[x, 0 * x + 1, 0 * x]]  # a strip of three quads
    cells = {"quad": np.array([[0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6]])}
    from hexfem.fem.problem import Support

    a = Support((True,) * 6, points=pts[[0, 3, 7]], label="ends")
    b = Support((True,) * 3 + (False,) * 3, points=pts[[0]], label="again")
    g = support_groups(pts, cells, [a, b])
    assert g.n_groups == 2 and g.labels == ("ends", "ends")
    np.testing.assert_array_equal(g.node_group, [0, -1, -1, 1, -1, -1, -1, 1])
    np.testing.assert_allclose(g.centroids, [[0, 0, 0], [3, 0.5, 0]])
