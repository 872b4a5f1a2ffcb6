"""Invariants of the hexagon net on the subdivided triangle, against closed forms."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from hexfem import InputError, hexagon_net
from hexfem.net.io import read_mesh
from hexfem.net.selection import corner_vertices

NS = [3, 6, 9, 12, 30, 60, 90]


def expected_counts(n: int) -> tuple[int, int, int]:
    """(V, E, F) of the net on a triangle of n = 3k segments, derived by counting.

    Centres are the nodes with u - v = 0 (mod 3), 1 <= u, v and u + v <= n - 1. On row v
    (1 <= v <= n - 2) they are u = u0, u0 + 3, ... up to n - 1 - v, with u0 in {1, 2, 3}
    the first u = v (mod 3); summing floor((n - 1 - v - u0)/3) + 1 over the rows gives
    F = 3k(k - 1)/2 + 1 (1, 4, 10, 19, ...; checked by enumeration below).
    Every other lattice node is a hexagon corner except the class-0 nodes on the boundary
    (the centres of cut hexagons): k + 1 per side, the 3 corners shared, so 3k of them.
    With (n + 1)(n + 2)/2 lattice nodes, V = (n + 1)(n + 2)/2 - F - 3k = 3k(k + 1).
    Euler's formula for a disc, V - E + F = 1, gives E = V + F - 1.
    """
    k = n // 3
    faces = 3 * k * (k - 1) // 2 + 1
    vertices = 3 * k * (k + 1)
    return vertices, vertices + faces - 1, faces


def brute_force_faces(n: int) -> int:
    """Independent count of admissible centres by plain enumeration."""
    return sum(
        1
        for u in range(n + 1)
        for v in range(n + 1)
        if u >= 1 and v >= 1 and u + v <= n - 1 and (u - v) % 3 == 0
    )


@pytest.mark.parametrize("n", NS)
def test_counts_match_closed_form(n):
    mesh = hexagon_net(n).mesh
    v, e, f = expected_counts(n)
    assert f == brute_force_faces(n)
    assert (mesh.n_vertices, mesh.n_edges, mesh.n_faces) == (v, e, f)
    assert mesh.euler_characteristic == 1


@pytest.mark.parametrize("n", NS)
def test_regular_planar_hexagons(n):
    side = 6.0
    mesh = hexagon_net(n, side=side).mesh
    h = side / n
    assert mesh.is_uniform and mesh.faces_array.shape[1] == 6
    # every edge L/n; every vertex at distance h from its face centre (regular hexagon)
    np.testing.assert_allclose(mesh.edge_lengths, h, rtol=1e-12)
    c = np.repeat(mesh.face_centroids, 6, axis=0)
    np.testing.assert_allclose(np.linalg.norm(mesh.vertices[mesh.face_indices] - c, axis=1), h, rtol=1e-12)
    # area of a regular hexagon of edge h: 3 sqrt(3)/2 h^2
    np.testing.assert_allclose(mesh.face_areas, 1.5 * np.sqrt(3) * h * h, rtol=1e-12)
    # counter-clockwise from +z: every Newell normal is +z
    np.testing.assert_allclose(mesh.face_normals, np.tile([0, 0, 1.0], (mesh.n_faces, 1)), atol=1e-12)
    assert mesh.face_planarity()[0].max() == 0.0
    # inside the triangle: y >= 0, below both slanted sides
    x, y = mesh.vertices[:, 0], mesh.vertices[:, 1]
    s3 = np.sqrt(3)
    assert y.min() >= -1e-12 and np.all(y <= s3 * x + 1e-9) and np.all(y <= s3 * (side - x) + 1e-9)


@pytest.mark.parametrize("n", NS)
def test_topology(n):
    mesh = hexagon_net(n).mesh
    assert mesh.is_oriented  # each directed edge once
    assert mesh.is_manifold and set(np.unique(mesh.edge_face_count)) <= {1, 2}
    inner = np.setdiff1d(np.arange(mesh.n_vertices), mesh.boundary_vertices)
    assert np.all(mesh.vertex_valence[inner] == 3)
    assert set(np.unique(mesh.vertex_valence[mesh.boundary_vertices])) <= {2, 3}
    assert len(mesh.boundary_loops) == 1
    # hexagon graph: connected, degree <= 6, one edge per shared (interior) edge
    adj = mesh.face_adjacency
    assert len(adj) == int(np.sum(mesh.edge_face_count == 2))
    g = sp.coo_matrix((np.ones(len(adj)), (adj[:, 0], adj[:, 1])), shape=(mesh.n_faces,) * 2)
    ncomp, _ = connected_components(g, directed=False)
    assert ncomp == 1
    degree = np.bincount(adj.ravel(), minlength=mesh.n_faces)
    assert degree.max() <= 6
    if n >= 12:
        assert degree.max() == 6  # some hexagon is surrounded on all sides


@pytest.mark.parametrize("n", [6, 9, 30])
def test_threefold_symmetry_and_corners(n):
    net = hexagon_net(n, side=6.0)
    v = net.mesh.vertices[:, :2]
    centre = net.triangle_corners[:, :2].mean(axis=0)
    for angle in (2 * np.pi / 3, 4 * np.pi / 3):
        c, s = np.cos(angle), np.sin(angle)
        rot = (v - centre) @ np.array([[c, s], [-s, c]]) + centre
        d = np.linalg.norm(rot[:, None, :] - v[None, :, :], axis=2).min(axis=1)
        assert d.max() < 1e-9
    # mirror about the vertical line through C
    mirror = v.copy()
    mirror[:, 0] = 2 * centre[0] - mirror[:, 0]
    assert np.linalg.norm(mirror[:, None, :] - v[None, :, :], axis=2).min(axis=1).max() < 1e-9
    # corner vertices: the two vertices L/n from each triangle corner
    h = 6.0 / n
    for corner, ids in zip(net.triangle_corners, net.corner_vertices):
        np.testing.assert_allclose(np.linalg.norm(net.mesh.vertices[ids] - corner, axis=1), h)
    # the generic rule used for meshes read from files finds the same corners
    np.testing.assert_array_equal(corner_vertices(net.mesh), net.corner_vertices)


@pytest.mark.parametrize(
    "n, side, fragment",
    [
        (10, 6.0, "got 10"),
        (0, 6.0, "got 0"),
        (-3, 6.0, "got -3"),
        (4.5, 6.0, "got 4.5"),
        ("nine", 6.0, "'nine'"),
        (9, 0.0, "got 0.0"),
        (9, -1.0, "got -1.0"),
        (9, float("inf"), "got inf"),
        (9, float("nan"), "got nan"),
    ],
)
def test_bad_input_names_the_value(n, side, fragment):
    with pytest.raises(InputError, match="must be") as info:
        hexagon_net(n, side=side)
    assert fragment in str(info.value)


def run_cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "pipeline", *args], capture_output=True, text=True, cwd=cwd
    )


def test_cli_writes_obj_and_json(tmp_path):
    out = tmp_path / "net.obj"
    proc = run_cli("grid", "--n", "12", "--side", "6", "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.with_suffix(".json").read_text())
    v, e, f = expected_counts(12)
    assert data["counts"] == {"vertices": v, "edges": e, "faces": f}
    assert data["n"] == 12 and data["side_m"] == 6.0
    for key in ("faces", "hex_graph_edges", "boundary_vertices", "corner_vertices"):
        assert key in data
    mesh = read_mesh(out)  # the same net comes back from the file
    net = hexagon_net(12)
    np.testing.assert_allclose(mesh.vertices, net.mesh.vertices, atol=1e-15)
    np.testing.assert_array_equal(mesh.faces_array, net.mesh.faces_array)
    assert data["faces"] == net.mesh.faces_array.tolist()


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--n", "10"], "multiple of 3, got 10"),
        (["--n", "0"], "got 0"),
        (["--n", "2.5"], "got 2.5"),
        (["--n", "9", "--side", "-2"], "got -2"),
        (["--n", "9", "--side", "nan"], "got nan"),
    ],
)
def test_cli_bad_input_exit_2_without_output(tmp_path, args, fragment):
    out = tmp_path / "net.obj"
    proc = run_cli("grid", *args, "-o", str(out))
    assert proc.returncode == 2
    assert fragment in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []
