"""The joints' print meshes with inclined screw bores: closed, consistently oriented, of the right volume.

The cup is the regular three-edge joint of tests/test_joint_apertures.py: three equal edges at
120 deg in z = 0, axis +z, apex O at the origin, base corners p_k = a u_k - D z (a = lambda L).
Its shell (outer pyramid minus inner pyramid, both on the base plane z = -D) in closed form:
the outer base is an equilateral triangle of circumradius a (area 3 sqrt(3) / 4 a^2), height D;
each lateral face's normal is n_f = (D b + a / 2 z) / S with S = sqrt(D^2 + a^2 / 4) (b the
face's in-plane bisector, b . u_k = 1/2), and the inner faces are the planes n_f . x = -t.
The inner apex lies on the axis where n_f . (-h z) = -t: h = 2 t S / a; the inner base corners
on the rays u_k in z = -D where rho D / (2 S) - a D / (2 S) = -t: rho = a - 2 t S / D. So
V_shell = sqrt(3) / 4 (a^2 D - rho^2 (D - h)).

A bore is a prism along the screw's axis whose section square to the axis is the regular
``segments``-gon inscribed in the screw's circle (area n / 2 r^2 sin(2 pi / n)); its generators
run between the two parallel face planes t apart, so for a screw at theta to the face normal
they are t / cos(theta) long and the prism removes n / 2 r^2 sin(2 pi / n) t / cos(theta) (the
cylinder's d^2 pi / 4 t / cos(theta) as n grows).
"""

from __future__ import annotations

import numpy as np
import pytest

from hexfem.fabrication import joints as J
from hexfem.fabrication.holes import Holes
from hexfem.fabrication.stl import cup_print_mesh
from hexfem.net.geometry import check_closed_surface
from hexfem.net.polymesh import PolyMesh

L, LAM, D, T = 0.195, 0.3, 0.1, 0.005
A_ = LAM * L
S = np.hypot(D, A_ / 2)
H_IN = 2 * T * S / A_
RHO = A_ - 2 * T * S / D
V_SHELL = np.sqrt(3) / 4 * (A_**2 * D - RHO**2 * (D - H_IN))
ANGLES = np.radians([90.0, 210.0, 330.0])
Z = np.array([0.0, 0.0, 1.0])


def _cup():
    """The code's shells of the three-rhombus net (joints at every vertex) and the row of the centre joint."""
    u = np.column_stack([np.cos(ANGLES), np.sin(ANGLES), np.zeros(3)])
    v = np.vstack([[0, 0, 0], L * u, L * (u + np.roll(u, -1, axis=0))])
    net = PolyMesh.from_faces(v, [[0, 1 + k, 4 + k, 1 + (k + 1) % 3] for k in range(3)])
    n_vertex = np.tile(Z, (net.n_vertices, 1))
    verts, ksides, edge_of_side, out_points, face_data = J._shells(net, n_vertex, proportion=LAM, depth=D,
                                                                   thickness=T)
    return verts, ksides, edge_of_side, out_points, face_data, int(np.flatnonzero(verts == 0)[0])


def _joints(holes: Holes) -> tuple[J.Joints, int]:
    verts, ksides, edge_of_side, out_points, _, j = _cup()
    points, point_offsets, triangles, tri_offsets, solid = J._triangles(ksides, out_points)
    jo = J.Joints(vertex=verts, sides=ksides, points=points, point_offsets=point_offsets, triangles=triangles,
                  tri_offsets=tri_offsets, edge_of_side=edge_of_side, thickness=T, proportion=LAM, depth=D,
                  volume=solid, solid_volume=solid, holes=holes)
    return jo, j


def _face_frame(k):
    """(e along the base edge, s down the centre line from the apex, n_f outward) of lateral face k."""
    uk = np.array([np.cos(ANGLES[k]), np.sin(ANGLES[k]), 0])
    uk1 = np.array([np.cos(ANGLES[(k + 1) % 3]), np.sin(ANGLES[(k + 1) % 3]), 0])
    b = (uk + uk1) / np.linalg.norm(uk + uk1)
    return (uk1 - uk) / np.sqrt(3), (A_ / 2 * b - D * Z) / S, (D * b + A_ / 2 * Z) / S


def _inclined_holes(j, theta_deg, d=0.004, lean_dirs=(0.0, 90.0)):
    """Two apertures on each lateral face at (X, Y) = (-+9 mm, 60 mm) of the face frame, their
    screws leaning theta from the inward normal towards the in-plane directions ``lean_dirs``
    (degrees from e)."""
    centres, axes = [], []
    th = np.radians(theta_deg)
    for k in range(3):
        e, s, n = _face_frame(k)
        for x, phi in zip((-0.009, 0.009), np.radians(lean_dirs)):
            centres.append(x * e + 0.060 * s)
            axes.append(-np.cos(th) * n + np.sin(th) * (np.cos(phi) * e + np.sin(phi) * s))
    c, a = np.array(centres), np.array(axes)
    h = len(c)
    return Holes.uniform(np.full(h, j), c, a, np.full((h, 2), np.nan), diameter=d, depth=T / np.cos(th),
                         kind="screw")


def _edge_uses(tri):
    he = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    _, undirected = np.unique(np.sort(he, axis=1), axis=0, return_counts=True)
    _, directed = np.unique(he, axis=0, return_counts=True)
    return undirected, directed


def _bore_volume(d, theta, n):
    return n / 2 * (d / 2) ** 2 * np.sin(2 * np.pi / n) * T / np.cos(theta)


def test_shell_volume_by_hand_is_the_codes_cup():
    """The closed form above against the code's closed cup (no apertures) by the divergence theorem."""
    verts, ksides, _, out_points, _, j = _cup()
    points, po, tri, to, solid = J._triangles(ksides, out_points)
    assert solid[j] == pytest.approx(V_SHELL, rel=1e-12)


@pytest.mark.parametrize("theta", [0.0, 20.0, 33.8, 45.0])
@pytest.mark.parametrize("lean_dirs", [(0.0, 90.0), (180.0, 270.0), (45.0, 225.0)])
def test_inclined_bores_print_closed_with_the_prismatoid_volume(theta, lean_dirs):
    """Every edge in exactly two triangles and run once each way (consistent orientation), the
    enclosed volume positive (outward) and equal to the shell minus the six inclined bores to 1e-12
    (float64); the circle's d^2 pi / 4 t / cos(theta) approached by a 360-gon within its polygon
    deficit 1 - sin(x) / x <= x^2 / 6, x = 2 pi / n."""
    _, _, _, _, _, j = _cup()
    holes = _inclined_holes(j, theta, lean_dirs=lean_dirs)
    jo, j = _joints(holes)
    pts, tri = cup_print_mesh(jo, j)
    undirected, directed = _edge_uses(tri)
    assert np.all(undirected == 2) and np.all(directed == 1)
    chk = check_closed_surface(pts, tri)
    assert chk["watertight"] and chk["degenerate_triangles"] == 0
    th = np.radians(theta)
    assert chk["volume"] == pytest.approx(V_SHELL - 6 * _bore_volume(0.004, th, 24), rel=1e-12)
    n = 360
    fine = check_closed_surface(*cup_print_mesh(jo, j, segments=n))
    assert fine["watertight"]
    bores = 6 * np.pi * 0.004**2 / 4 * T / np.cos(th)  # the cylinders; the inscribed n-gons remove less
    assert 0 <= fine["volume"] - (V_SHELL - bores) <= bores * (2 * np.pi / n) ** 2 / 6


def test_the_hand_joints_screws_square_to_the_wall_print_closed():
    """The hand joint of tests/test_joint_apertures.py with a screw between the largest along the
    face normal and the largest square to the wall (16.1 mm): the code sets one aperture per face
    square to the wall, 33.8 deg to the face normal. Its print mesh (Delaunay of the corners and
    polygons before: 24 open edges) is closed with the shell minus three inclined bores."""
    verts, ksides, edge_of_side, out_points, face_data, j = _cup()
    rows, k, nl, apex, p, q_apex, q, n_axis = next(f for f in face_data if j in f[0])
    i = int(np.flatnonzero(rows == j)[0])
    one = [(rows[i : i + 1], k, nl[i : i + 1], apex[i : i + 1], p[i : i + 1], q_apex[i : i + 1], q[i : i + 1],
            n_axis[i : i + 1])]
    d = 0.01606
    holes, _, dropped = J._apertures(one, edge_of_side, verts, thickness=T, screw_diameter=d,
                                     screw_edge_distance=2.5 * d, depth=D)
    holes = Holes.concat(holes)
    jo, j = _joints(holes)
    nlj, face_of = jo.lateral_faces(j, holes.center)
    lean = np.degrees(np.arccos(-np.einsum("ij,ij->i", holes.axis, nlj[face_of])))
    assert dropped == 3 and holes.count == 3 and lean == pytest.approx([33.78] * 3, abs=0.01)
    pts, tri = cup_print_mesh(jo, j)
    undirected, directed = _edge_uses(tri)
    assert np.all(undirected == 2) and np.all(directed == 1)
    chk = check_closed_surface(pts, tri)
    assert chk["watertight"]
    assert chk["volume"] == pytest.approx(V_SHELL - 3 * _bore_volume(d, np.radians(lean[0]), 24), rel=1e-9)
