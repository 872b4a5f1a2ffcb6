"""The screw apertures of a printed joint against a symmetric three-edge joint computed by hand.

The joint at a vertex with three equal edges at 120 deg in the plane z = 0 and its axis along
+z (apex O at the origin) is a regular pyramid: base corners p_k = a u_k - D z (a = lambda L).
In the plane of one lateral face take X along its base edge and Y down its centre line from
the apex (the slant height S = sqrt(D^2 + a^2/4)): the outer face is the triangle (0, 0),
(+-a sqrt(3)/2, S). The inner face (the face's plane offset by the shell thickness t) is
bounded by the lines where it meets its neighbours' offset planes: by symmetry the inner apex
lies on the axis at depth h = 2 t S / a, i.e. at Y = 2 t D / a, and the inner base corners in
the base plane on the rays u_k at radius rho = a - 2 t S / D, i.e. at X = -+rho sqrt(3)/2,
Y = (rho a / 4 + D^2) / S (derived in the test, independently of the code's 3-D solves).

The fitting rule (hexfem.fabrication.joints._apertures): an aperture of diameter d goes from its
design place (a fraction along its lateral edge, e = screw_edge_distance into the face) to the
nearest place where its circle lies inside the outer and the inner triangle and e clears the
free base edge. The nearest place is found here by enumerating the candidates of a 2-D
projection onto a polygon (the point itself, its projections onto each line, the lines'
intersections), not by the code's alternating projections. The largest screw that fits: the
inner triangle shrunk by d/2 is a wedge whose tip lies at Y = 2 t D / a + d / (2 sin beta)
(beta its half apex angle), which must stay e = 2.5 d above the base: d_max =
(S - 2 t D / a) / (2.5 + 1 / (2 sin beta)).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hexfem.fabrication import joints as J
from hexfem.net.polymesh import PolyMesh

L, LAM, D, T = 0.195, 0.3, 0.1, 0.005
A_ = LAM * L
S = np.hypot(D, A_ / 2)
Y_APEX_IN = 2 * T * D / A_
RHO = A_ - 2 * T * S / D
Y_BASE_IN = (RHO * A_ / 4 + D**2) / S
TAN_BETA = (RHO * np.sqrt(3) / 2) / (Y_BASE_IN - Y_APEX_IN)
SIN_BETA = TAN_BETA / np.hypot(1, TAN_BETA)
D_MAX = (S - Y_APEX_IN) / (2.5 + 1 / (2 * SIN_BETA))
ANGLES = np.radians([90.0, 210.0, 330.0])


def _joint(screw_diameter: float):
    """The code's apertures of the joint at the centre of three rhombi (only that joint is built)."""
    u = np.column_stack([np.cos(ANGLES), np.sin(ANGLES), np.zeros(3)])
    v = np.vstack([[0, 0, 0], L * u, L * (u + np.roll(u, -1, axis=0))])
    net = PolyMesh.from_faces(v, [[0, 1 + k, 4 + k, 1 + (k + 1) % 3] for k in range(3)])
    n_vertex = np.tile([0.0, 0.0, 1.0], (net.n_vertices, 1))
    offs, eids, others, _ = J.vertex_edges(net)
    g = np.array([0])
    eg, nl, apex, p, q_apex, q = J._pyramids(net, n_vertex, g, 3, 3, offs, eids, others,
                                             proportion=LAM, depth=D, thickness=T)
    holes, _, dropped = J._apertures([(np.array([0]), 3, nl, apex, p, q_apex, q)], eg, g, thickness=T,
                                     screw_diameter=screw_diameter, screw_edge_distance=2.5 * screw_diameter)
    centres = np.concatenate([h.center for h in holes])
    return centres, dropped


def _face_coordinates(c):
    """(X, Y) of points in the frame of the lateral face they lie on (X >= 0 side folded by symmetry)."""
    out = []
    for x in c:
        best = None
        for k in range(3):
            uk = np.array([np.cos(ANGLES[k]), np.sin(ANGLES[k]), 0])
            uk1 = np.array([np.cos(ANGLES[(k + 1) % 3]), np.sin(ANGLES[(k + 1) % 3]), 0])
            b = (uk + uk1) / np.linalg.norm(uk + uk1)
            s_hat = (A_ / 2 * b - D * np.array([0, 0, 1])) / S
            e_hat = (uk1 - uk) / np.sqrt(3)
            n_f = np.cross(e_hat, s_hat)
            off = abs(x @ n_f)  # distance from the face's plane
            if best is None or off < best[0]:
                best = (off, x @ e_hat, x @ s_hat)
        assert best[0] < 1e-12
        out.append(best[1:])
    return np.array(out)


def _lines(d):
    """The fitting half-planes n . x >= b of the face frame for an aperture of diameter d."""
    r = d / 2
    h = np.sqrt(3) / 2
    pts = {"O": (0, 0), "P-": (-A_ * h, S), "P+": (A_ * h, S), "Q0": (0, Y_APEX_IN),
           "Q-": (-RHO * h, Y_BASE_IN), "Q+": (RHO * h, Y_BASE_IN)}
    out = []
    for a, b, inside, margin in (("O", "P-", "P+", r), ("O", "P+", "P-", r), ("P-", "P+", "O", 2.5 * d),
                                 ("Q0", "Q-", "Q+", r), ("Q0", "Q+", "Q-", r), ("Q-", "Q+", "Q0", r)):
        pa, pb, pi = (np.array(pts[x], float) for x in (a, b, inside))
        t = (pb - pa) / np.linalg.norm(pb - pa)
        n = np.array([-t[1], t[0]])
        n = n if n @ (pi - pa) > 0 else -n
        out.append((n, n @ pa + margin))
    return out


def _nearest_by_hand(x0, lines):
    feasible = lambda x: all(n @ x >= b - 1e-12 for n, b in lines)  # noqa: E731
    cands = [x0] + [x0 + (b - n @ x0) * n for n, b in lines]
    for (n1, b1), (n2, b2) in itertools.combinations(lines, 2):
        m = np.array([n1, n2])
        if abs(np.linalg.det(m)) > 1e-12:
            cands.append(np.linalg.solve(m, [b1, b2]))
    ok = [c for c in cands if feasible(c)]
    return min(ok, key=lambda c: np.linalg.norm(c - x0)) if ok else None


def _design(fraction, d):
    """Design place of an aperture next to the lateral edge O -> P- at ``fraction``, 2.5 d into the face."""
    edge = np.array([-A_ * np.sqrt(3) / 2, S])
    inward = np.array([edge[1], -edge[0]]) / np.linalg.norm(edge)
    return fraction * edge + 2.5 * d * inward


def test_the_hand_geometry_is_the_codes_pyramid():
    # the outer and inner triangles by hand against the code's own 3-D solves: the inner apex's depth
    u = np.column_stack([np.cos(ANGLES), np.sin(ANGLES), np.zeros(3)])
    v = np.vstack([[0, 0, 0], L * u, L * (u + np.roll(u, -1, axis=0))])
    net = PolyMesh.from_faces(v, [[0, 1 + k, 4 + k, 1 + (k + 1) % 3] for k in range(3)])
    offs, eids, others, _ = J.vertex_edges(net)
    _, _, apex, p, q_apex, q = J._pyramids(net, np.tile([0.0, 0, 1], (net.n_vertices, 1)), np.array([0]), 3, 3,
                                           offs, eids, others, proportion=LAM, depth=D, thickness=T)
    assert q_apex[0] == pytest.approx([0, 0, -2 * T * S / A_], abs=1e-12)
    assert np.sort(np.linalg.norm(q[0, :, :2], axis=1)) == pytest.approx([RHO] * 3, rel=1e-12)


@pytest.mark.parametrize("d", [0.003, 0.004, 0.006])
def test_apertures_go_to_the_nearest_place_that_fits(d):
    """Each aperture's centre equals the hand's nearest fitting place to its design place (1e-7 m:
    the alternating projections' convergence)."""
    centres, dropped = _joint(d)
    expected = []
    for fraction in J.SCREW_POSITION:
        x = _nearest_by_hand(_design(fraction, d), _lines(d))
        expected.append([abs(x[0]), x[1]])
    got = _face_coordinates(centres)
    got[:, 0] = np.abs(got[:, 0])
    assert dropped == 0 and len(got) == 6
    for e in expected:  # three faces alike
        assert np.sum(np.all(np.abs(got - e) < 1e-7, axis=1)) == 3, (got, e)
    # the two apertures of a face are two diameters apart (a diameter of material between them)
    a, b = (np.array([-expected[0][0], expected[0][1]]), np.array([expected[1][0], expected[1][1]]))
    assert np.linalg.norm(a - b) >= 2 * d


def test_smaller_screws_never_lose_apertures():
    """The fault of the old rule: 3 mm screws lost more apertures than 4 mm ones. Kept apertures
    cannot grow with the diameter (every half-plane moves inwards as d grows)."""
    kept = [6 - _joint(d)[1] for d in (0.002, 0.003, 0.004, 0.006, 0.008, 0.012)]
    assert kept == sorted(kept, reverse=True) and kept[0] == 6


def test_largest_screw_that_fits():
    """Just below d_max the apertures next to the first edge of each face fit (the region is a thin
    wedge tip, too small for the second one two diameters away); just above, none."""
    assert 0.02 < D_MAX < 0.03  # 23.9 mm for this joint: a face of 58.5 mm x 104 mm
    assert _joint(1.03 * D_MAX)[1] == 6
    centres, dropped = _joint(0.97 * D_MAX)
    assert dropped == 3 and len(centres) == 3
    x = _nearest_by_hand(_design(J.SCREW_POSITION[0], 0.97 * D_MAX), _lines(0.97 * D_MAX))
    got = _face_coordinates(centres)
    assert np.abs(got[:, 0]) == pytest.approx([abs(x[0])] * 3, abs=1e-6)
    assert got[:, 1] == pytest.approx([x[1]] * 3, abs=1e-6)
