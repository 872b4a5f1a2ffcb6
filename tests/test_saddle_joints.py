"""Joints at saddle vertices and at sharp panel corners, against hand-derived geometry.

The saddle vertex: three edges of length L at 120 deg in plan whose unit vectors rise +0.5, fall
-0.5 and rise +0.5 along the node axis z (u_k = (c cos a_k, c sin a_k, s_k), c = sqrt(1 - s_k^2));
the walls at it alternate up and down. The cup is the tetrahedron of apex O and base corners
p_k = lambda L u_k - D z: a tetrahedron is convex whatever its corners' heights, so the saddle
does not fold it. Its cavity (the three lateral faces moved inwards by t, the base plane kept)
has faces parallel to the cup's, so it is the cup scaled by 1 - t / delta about the point of the
base plane at the same distance delta from the three lateral planes; the three pyramids from that
point over the lateral faces fill the cup, V = delta (A_1 + A_2 + A_3) / 3. Hence

    V_shell = V (1 - (1 - t / delta)^3),   delta = 3 V / (A_1 + A_2 + A_3),

and no cavity is left at t >= delta. For the regular cup of tests/test_stl_joints.py this delta
is also where its inner apex (h = 2 t S / a below O) reaches the base plane z = -D:
t = a D / (2 S), an independent closed form.

A sharp corner: the last session's "saddle vertex 64" of the 1306-panel pavilion was a boundary
vertex whose exact node axis had not converged (69.6 deg from the averaged normal); along the
averaged normal its edges are flat and two of them 2.2 deg apart. Such a cup is a thin
tetrahedron whose cavity is empty at a 5 mm shell: the refusal names the thickest shell that fits
(delta) and the sharpest corner.
"""

from __future__ import annotations

import numpy as np
import pytest

from hexfem.errors import InputError
from hexfem.fabrication import joints as J
from hexfem.fabrication.holes import Holes
from hexfem.fabrication.stl import cup_print_mesh
from hexfem.net.geometry import check_closed_surface
from hexfem.net.polymesh import PolyMesh

L, LAM, D, T = 0.195, 0.4, 0.1, 0.005
Z = np.array([0.0, 0.0, 1.0])
SADDLE = (0.5, -0.5, 0.5)
ANGLES = (90.0, 210.0, 330.0)


def _units(slopes, angles_deg):
    a = np.radians(angles_deg)
    s = np.asarray(slopes, float)
    c = np.sqrt(1.0 - s**2)
    return np.column_stack([c * np.cos(a), c * np.sin(a), s])


def _net(u):
    """Three rhombi around vertex 0 along the unit edges u (vertex 0 the only interior vertex)."""
    v = np.vstack([[0, 0, 0], L * u, L * (u + np.roll(u, -1, axis=0))])
    return PolyMesh.from_faces(v, [[0, 1 + k, 4 + k, 1 + (k + 1) % 3] for k in range(3)])


def _hand_cup(u):
    """By hand: base corners, volume, lateral area and delta of the cup at vertex 0."""
    p = LAM * L * u - D * Z
    vol = abs(np.linalg.det(p)) / 6.0  # apex at the origin
    area = sum(0.5 * np.linalg.norm(np.cross(p[k], p[(k + 1) % 3])) for k in range(3))
    return p, vol, area, 3.0 * vol / area


def _centre_cup(u, thickness):
    """The code's cup at vertex 0 alone (the rhombi's outer vertices have cups of their own)."""
    net = _net(u)
    offs, eids, others, _ = J.vertex_edges(net)
    return J._pyramids(net, np.tile(Z, (net.n_vertices, 1)), np.array([0]), 3, 3, offs, eids, others,
                       proportion=LAM, depth=D, thickness=thickness)


def _shell(u, thickness):
    net = _net(u)
    n_vertex = np.tile(Z, (net.n_vertices, 1))
    verts, ksides, edge_of_side, out_points, face_data = J._shells(net, n_vertex, proportion=LAM, depth=D,
                                                                   thickness=thickness)
    return net, verts, ksides, edge_of_side, out_points, face_data, int(np.flatnonzero(verts == 0)[0])


def test_saddle_cup_corners_and_shell_volume_by_hand():
    """The code's cup at the saddle vertex: its outer corners are the hand's p_k (to 1e-15 m), and
    its closed shell's volume the homothety's V (1 - (1 - t / delta)^3) to 1e-12."""
    u = _units(SADDLE, ANGLES)
    p, vol, _, delta = _hand_cup(u)
    assert delta > T  # room inside: the saddle cup takes the default's 5 mm shell
    _, verts, ksides, _, out_points, _, j = _shell(u, T)
    apex, base = out_points[j, 0], out_points[j, 1:4]
    assert np.allclose(apex, 0.0, atol=1e-15)
    order = [int(np.argmin(np.linalg.norm(base - pk, axis=1))) for pk in p]
    assert sorted(order) == [0, 1, 2] and np.allclose(base[order], p, atol=1e-15)
    _, _, _, _, solid = J._triangles(ksides, out_points)
    assert solid[j] == pytest.approx(vol * (1 - (1 - T / delta) ** 3), rel=1e-12)


@pytest.mark.parametrize("slopes", [SADDLE, (0.7, -0.7, 0.7), (0.5, -0.5, 0.0)])
def test_a_cup_has_room_up_to_delta_and_none_beyond(slopes):
    """Built at 0.999 delta (hand's delta), refused at 1.001 delta by a message naming the
    thickness, the vertex and the thickest shell that fits there (delta, to its 3 digits)."""
    u = _units(slopes, ANGLES)
    _, _, _, delta = _hand_cup(u)
    _centre_cup(u, 0.999 * delta)
    with pytest.raises(InputError, match=r"too large for the joint at vertex 0 ") as exc:
        _centre_cup(u, 1.001 * delta)
    assert f"at most {delta * 1e3:.3g} mm fits there" in str(exc.value)


def test_thickest_shell_of_the_regular_cup_is_where_its_inner_apex_reaches_the_base():
    """The regular cup (level edges at 120 deg): delta = a D / (2 S), S = sqrt(D^2 + a^2 / 4)."""
    u = _units((0.0, 0.0, 0.0), ANGLES)
    a = LAM * L
    p = LAM * L * u - D * Z
    assert J.thickest_shell(np.zeros((1, 3)), p[None])[0] == pytest.approx(a * D / (2 * np.hypot(D, a / 2)),
                                                                           rel=1e-12)


def test_sharp_corner_is_refused_naming_its_corner_and_the_shell_that_fits():
    """Level edges at 0, 2.2 and 181.1 deg in plan (the pavilion's v64 along its averaged normal):
    5 mm leaves no room (the hand's delta is below it); the message gives delta and the 2.2 deg."""
    u = _units((0.0, 0.0, 0.0), (90.0, 92.2, 271.1))
    _, _, _, delta = _hand_cup(u)
    assert delta < T
    with pytest.raises(InputError) as exc:
        _centre_cup(u, T)
    msg = str(exc.value)
    assert f"at most {delta * 1e3:.3g} mm fits there" in msg and "sharpest panel corner is 2.2 deg" in msg
    assert J.sharpest_corner_deg(u[None], Z[None])[0] == pytest.approx(2.2, abs=1e-9)


def test_saddle_cup_prints_closed_with_its_apertures():
    """The code's apertures on the saddle cup (screws into the three real walls): its print mesh
    is closed and consistently oriented, has one handle per bore (Euler characteristic
    chi = 2 - 2 b) and the shell's hand volume less the bores' prisms (n / 2 r^2 sin(2 pi / n)
    t / cos(theta) each, theta the screw's lean from its face's normal) to 1e-9."""
    u = _units(SADDLE, ANGLES)
    _, vol, _, delta = _hand_cup(u)
    net, verts, ksides, edge_of_side, out_points, face_data, j = _shell(u, T)
    rows, k, nl, apex, p, q_apex, q, n_axis = next(f for f in face_data if j in f[0])
    i = int(np.flatnonzero(rows == j)[0])
    one = [(rows[i : i + 1], k, nl[i : i + 1], apex[i : i + 1], p[i : i + 1], q_apex[i : i + 1], q[i : i + 1],
            n_axis[i : i + 1])]
    d = 0.004
    holes, _, _ = J._apertures(one, edge_of_side, verts, thickness=T, screw_diameter=d, screw_edge_distance=0.01,
                               depth=D)
    holes = Holes.concat(holes)
    assert holes.count >= 3  # at least one screw into each of the three walls
    points, po, tri, to, solid = J._triangles(ksides, out_points)
    jo = J.Joints(vertex=verts, sides=ksides, points=points, point_offsets=po, triangles=tri, tri_offsets=to,
                  edge_of_side=edge_of_side, thickness=T, proportion=LAM, depth=D, volume=solid,
                  solid_volume=solid, holes=holes)
    pts, tri_j = cup_print_mesh(jo, j)
    chk = check_closed_surface(pts, tri_j)
    assert chk["watertight"] and chk["degenerate_triangles"] == 0
    edges = np.unique(np.sort(np.concatenate([tri_j[:, [0, 1]], tri_j[:, [1, 2]], tri_j[:, [2, 0]]]), axis=1), axis=0)
    chi = np.unique(tri_j).size - len(edges) + len(tri_j)
    assert chi == 2 - 2 * holes.count
    nlj, face_of = jo.lateral_faces(j, holes.center)
    cos = -np.einsum("ij,ij->i", holes.axis, nlj[face_of])
    n = 24
    bores = (n / 2 * (d / 2) ** 2 * np.sin(2 * np.pi / n) * T / cos).sum()
    assert chk["volume"] == pytest.approx(vol * (1 - (1 - T / delta) ** 3) - bores, rel=1e-9)
