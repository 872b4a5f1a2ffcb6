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
nearest place where its circle lies inside the outer and the inner triangle with FOLD_MATERIAL
diameters of material to their edges (the folds) and e clears the
free base edge, and the screw meets its wall (the vertical plane of u_k and z) ahead of it, d/2
from the axis and above the wall's bottom z = -D; where the screw along the face normal cannot,
a screw square to the wall. The nearest place is found here by enumerating the candidates of a
2-D projection onto a polygon (the point itself, its projections onto each line, the lines'
intersections) point by point in the face's 2-D frame (the code does the same in 3-D, vectorised;
the half-planes here come from the hand geometry, not from the code). An upper bound of the largest screw:
the inner triangle shrunk by m d (a radius plus the material kept to a fold, m = 0.5 +
FOLD_MATERIAL) is a wedge whose tip lies at Y = 2 t D / a + m d / sin beta (beta its half apex
angle), which must stay e = 2.5 d above the base: d_max = (S - 2 t D / a) / (2.5 + m / sin beta);
the largest itself by bisection on the hand's polygon.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hexfem.errors import InputError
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
# a bore keeps J.FOLD_MATERIAL diameters of material to the folds: its centre m d from them
M_FOLD = 0.5 + J.FOLD_MATERIAL
D_MAX = (S - Y_APEX_IN) / (2.5 + M_FOLD / SIN_BETA)
ANGLES = np.radians([90.0, 210.0, 330.0])


def _hand_plies(net, t_w):
    """The wall plies of the three rhombi at the centre joint, by hand: wall k is the vertical plane
    of u_k and z; each box (face k, between u_k and u_k+1) has a ply on each of its two walls, on
    its side, t_w thick, from the panel's underside z = 0 to the wall's bottom z = -D. Its outer
    face runs from the axis; at the 120 deg box corner its end is mitred on the corner's bisector
    plane, so the inner face (t_w into the box) ends t_w / tan(60 deg) = t_w / sqrt(3) from the
    axis along u_k. Only the centre edges' plies (the joint's walls) are given."""
    z = np.array([0.0, 0.0, 1.0])
    edge, normal, outer, inner = [], [], [], []
    for k in range(3):
        uk = np.array([np.cos(ANGLES[k]), np.sin(ANGLES[k]), 0.0])
        e = int(np.flatnonzero(np.all(np.sort(net.edges, axis=1) == [0, 1 + k], axis=1))[0])
        for other in (k + 1, k - 1):  # the boxes on either side of wall k
            uo = np.array([np.cos(ANGLES[other % 3]), np.sin(ANGLES[other % 3]), 0.0])
            w = np.cross(z, uk)
            w = w if w @ uo > 0 else -w
            quad = np.array([[0, 0, 0], L * uk, L * uk - D * z, -D * z], float)
            set_back = np.array([t_w / np.sqrt(3), 0, 0, t_w / np.sqrt(3)])[:, None] * uk
            edge.append(e)
            normal.append(w)
            outer.append(quad)
            inner.append(quad + t_w * w + set_back)
    return {"edge": np.array(edge), "normal": np.array(normal), "outer": np.array(outer), "inner": np.array(inner)}


def _joint(screw_diameter: float, screws_per_wall: int = 1, at=(0.0, 0.0, 0.0), ply_thickness=None):
    """The code's apertures of the joint at the centre of three rhombi (only that joint is built),
    the net moved by ``at``; centres returned relative to the joint's apex. With ``ply_thickness``
    the screws must pass through the hand's plies (:func:`_hand_plies`)."""
    u = np.column_stack([np.cos(ANGLES), np.sin(ANGLES), np.zeros(3)])
    v = np.vstack([[0, 0, 0], L * u, L * (u + np.roll(u, -1, axis=0))]) + np.asarray(at)
    net = PolyMesh.from_faces(v, [[0, 1 + k, 4 + k, 1 + (k + 1) % 3] for k in range(3)])
    n_vertex = np.tile([0.0, 0.0, 1.0], (net.n_vertices, 1))
    offs, eids, others, _ = J.vertex_edges(net)
    g = np.array([0])
    eg, nl, apex, p, q_apex, q = J._pyramids(net, n_vertex, g, 3, 3, offs, eids, others,
                                             proportion=LAM, depth=D, thickness=T)
    plies = None
    if ply_thickness is not None:
        plies = _hand_plies(net, ply_thickness)
        plies["outer"] = plies["outer"] + np.asarray(at)
        plies["inner"] = plies["inner"] + np.asarray(at)
    holes, _, dropped = J._apertures([(np.array([0]), 3, nl, apex, p, q_apex, q, n_vertex[g])], eg, g,
                                     thickness=T, screw_diameter=screw_diameter,
                                     screw_edge_distance=2.5 * screw_diameter, screws_per_wall=screws_per_wall,
                                     depth=D, plies=plies)
    centres = np.concatenate([h.center for h in holes]) - np.asarray(at)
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


def _frame(k=0):
    """Unit vectors (e_hat along the base edge, s_hat down the centre line, n_f out) of face k."""
    uk = np.array([np.cos(ANGLES[k]), np.sin(ANGLES[k]), 0])
    uk1 = np.array([np.cos(ANGLES[(k + 1) % 3]), np.sin(ANGLES[(k + 1) % 3]), 0])
    b = (uk + uk1) / np.linalg.norm(uk + uk1)
    s_hat = (A_ / 2 * b - D * np.array([0, 0, 1])) / S
    e_hat = (uk1 - uk) / np.sqrt(3)
    n_f = (D * b + A_ / 2 * np.array([0, 0, 1])) / S
    return uk, e_hat, s_hat, n_f


def _screw_lines(d, square=False, ply_thickness=None):
    """Half-planes n . x >= b of the face frame (X, Y) where an aperture of diameter d fits, for a
    screw along -n_f (the face normal) or, ``square``, square to the wall of u_k (along -w, w = z x
    u_k towards the face's side): its circle on the outer face inside the outer triangle (m d from
    the lateral edges, 2.5 d from the base); where it leaves the plate (c + t / cos * axis) inside
    the inner triangle by m d; its hit on the wall's plane (hit = c + s axis, s = -(w . c) / (w .
    axis)) ahead of it (s >= 0), d/2 from the axis (u_k . hit) and above the wall's bottom z = -D.
    Every condition is affine in (X, Y): its half-plane from three evaluations. With
    ``ply_thickness`` t_w the screw meets the hand's ply (:func:`_hand_plies`) instead of the wall
    plane's outline: its hits on the outer face (w . x = 0) and on the inner face (w . x = t_w) each
    d/2 inside their outlines, 0 <= -z . hit - d/2 (below the panel's underside), above the
    bottom, and from the axis: u_k . hit >= d/2 on the outer face, t_w / sqrt(3) + d/2 on the
    mitred inner face."""
    uk, e_hat, s_hat, n_f = _frame()
    z = np.array([0, 0, 1.0])
    w = np.cross(z, uk)
    w = w if w @ (e_hat * 0.01 + s_hat * 0.05) > 0 else -w  # towards the face
    axis = -w if square else -n_f
    cos = -axis @ n_f
    h = np.sqrt(3) / 2
    FOLD = M_FOLD * d
    corners = {"O": (0, 0), "P-": (-A_ * h, S), "P+": (A_ * h, S), "Q0": (0, Y_APEX_IN),
               "Q-": (-RHO * h, Y_BASE_IN), "Q+": (RHO * h, Y_BASE_IN)}

    def inside(pt, a, b, c, margin):
        pa, pb, pc = (np.array(corners[x], float) for x in (a, b, c))
        t = (pb - pa) / np.linalg.norm(pb - pa)
        n = np.array([-t[1], t[0]])
        n = n if n @ (pc - pa) > 0 else -n
        return n @ (pt - pa) - margin

    def conditions(X, Y):
        c = X * e_hat + Y * s_hat
        out2 = np.array([X, Y])
        ex = c + T / cos * axis
        in2 = np.array([ex @ e_hat, ex @ s_hat])
        s = -(w @ c) / (w @ axis)
        hit = c + s * axis
        if ply_thickness is not None:
            hit_in = c + (ply_thickness - w @ c) / (w @ axis) * axis
            return np.array([
                inside(out2, "O", "P-", "P+", FOLD), inside(out2, "O", "P+", "P-", FOLD),
                inside(out2, "P-", "P+", "O", 2.5 * d), inside(in2, "Q0", "Q-", "Q+", FOLD),
                inside(in2, "Q0", "Q+", "Q-", FOLD), inside(in2, "Q-", "Q+", "Q0", FOLD), s,
                uk @ hit - d / 2, z @ hit - (d / 2 - D), -z @ hit - d / 2, L - d / 2 - uk @ hit,
                uk @ hit_in - ply_thickness / np.sqrt(3) - d / 2, z @ hit_in - (d / 2 - D), -z @ hit_in - d / 2,
                L - d / 2 - uk @ hit_in])
        return np.array([inside(out2, "O", "P-", "P+", FOLD), inside(out2, "O", "P+", "P-", FOLD),
                         inside(out2, "P-", "P+", "O", 2.5 * d), inside(in2, "Q0", "Q-", "Q+", FOLD),
                         inside(in2, "Q0", "Q+", "Q-", FOLD), inside(in2, "Q-", "Q+", "Q0", FOLD),
                         s, uk @ hit - d / 2, z @ hit - (d / 2 - D)])

    f0 = conditions(0, 0)
    fx, fy = (conditions(0.01, 0) - f0) / 0.01, (conditions(0, 0.01) - f0) / 0.01
    out = []
    for i in range(len(f0)):
        n = np.array([fx[i], fy[i]])
        out.append((n / np.linalg.norm(n), -f0[i] / np.linalg.norm(n)))
    return out


def _place_by_hand(x0, d, ply_thickness=None):
    """The hand's nearest fitting place: with the screw along the face normal, else square to the wall."""
    x = _nearest_by_hand(x0, _screw_lines(d, ply_thickness=ply_thickness))
    return x if x is not None else _nearest_by_hand(x0, _screw_lines(d, square=True, ply_thickness=ply_thickness))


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
        x = _place_by_hand(_design(fraction, d), d)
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


def _largest_by_hand(square):
    """The largest d whose fitting polygon (the hand's) is not empty, by bisection to 1e-9 m."""
    lo, hi = 1e-4, 0.05
    while hi - lo > 1e-9:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _nearest_by_hand(_design(0.5, mid), _screw_lines(mid, square)) is not None else (lo, mid)
    return lo


def test_largest_screw_that_fits():
    """The largest screw by hand (the fitting polygon of a face emptied by bisection on d), along the
    face normal and square to the wall; the inner triangle's wedge tip alone bounds both (D_MAX).
    Just below the limit the apertures next to the first edge of each face fit (the region is too
    small for a second one two diameters away), just above none; between the two limits only the
    screw square to the wall fits."""
    # the screw square to the wall is inclined to the face by the angle between the face's normal
    # n_f and the wall's normal w = z x u_k: 33.8 deg here, within the 45 deg a screw may lean
    uk, _, _, n_f = _frame()
    lean = np.degrees(np.arccos(abs(np.cross([0.0, 0.0, 1.0], uk) @ n_f)))
    assert 30.0 < lean < J.MAX_SCREW_INCLINATION_DEG
    d_normal, d_square = _largest_by_hand(False), _largest_by_hand(True)
    assert 0.015 < d_normal < d_square < D_MAX < 0.03  # 19.2, 20.2 and 23.9 mm for a 58.5 mm x 104 mm face
    assert _joint(1.02 * d_square)[1] == 6
    for d, square in ((0.98 * d_normal, False), (0.5 * (d_normal + d_square), True)):
        centres, dropped = _joint(d)
        assert dropped == 3 and len(centres) == 3
        x = _nearest_by_hand(_design(J.SCREW_POSITION[0], d), _screw_lines(d, square))
        got = _face_coordinates(centres)
        assert np.abs(got[:, 0]) == pytest.approx([abs(x[0])] * 3, abs=1e-6)
        assert got[:, 1] == pytest.approx([x[1]] * 3, abs=1e-6)


def test_two_screws_per_wall():
    """screws_per_wall = 2: four apertures per face at the fractions 0.3, 0.45, 0.6, 0.75 of the
    lateral edges (alternately next to the first and the second), each at the hand's nearest place."""
    first, second = J.screw_positions(2)
    assert first == pytest.approx((0.3, 0.6)) and second == pytest.approx((0.45, 0.75))
    d = 0.004
    centres, dropped = _joint(d, screws_per_wall=2)
    assert dropped == 0 and len(centres) == 12
    got = _face_coordinates(centres)
    got[:, 0] = np.abs(got[:, 0])
    for fraction in (0.3, 0.45, 0.6, 0.75):
        x = _place_by_hand(_design(fraction, d), d)
        assert np.sum(np.all(np.abs(got - [abs(x[0]), x[1]]) < 1e-7, axis=1)) == 3, (fraction, got, x)
    with pytest.raises(InputError, match="screws_per_wall=4"):
        J.screw_positions(4)


@pytest.mark.parametrize("bad", [0, 4, 1.5])
def test_screws_per_wall_is_checked(bad):
    from pipeline.scene import scene_from_dict

    with pytest.raises(InputError, match="screws_per_wall"):
        scene_from_dict({"name": "x", "fabricate": {"screws_per_wall": bad}})


@pytest.mark.parametrize("d", [0.004, 0.012, 0.016, 0.018])
@pytest.mark.parametrize("at", [(5.0, 3.0, 1.5), (-5.0, -3.0, -1.5)])
def test_placement_does_not_depend_on_where_the_joint_stands(d, at):
    """The same joint metres away (the default pavilion's coordinates) gets the same apertures: the
    placement's half-planes are relative to the face. (An absolute offset once dropped apertures on
    the default pavilion whose earlier neighbour on the face had not been kept; this symmetric joint
    does not reach that branch, so the invariance is checked, not that fault.)"""
    here, dropped_here = _joint(d, screws_per_wall=2)
    there, dropped_there = _joint(d, screws_per_wall=2, at=at)
    assert dropped_here == dropped_there and here.shape == there.shape
    np.testing.assert_allclose(here, there, atol=1e-9)



@pytest.mark.parametrize("t_w", [0.012, 0.04, 0.15])
def test_screws_pass_through_their_mitred_plies(t_w):
    """With the plies as built, each screw goes to the hand's nearest place where it passes through
    its own box's ply: both its hits (outer and inner face) a radius inside that face's outline, the
    inner face's end mitred t_w / sqrt(3) from the axis (1e-7 m). In this regular joint a screw
    along the face normal runs parallel to the mitre plane (n_f lies in the plane of the bisector
    and z; u_k . n_f / w . n_f = cos 60 / sin 60 = 1 / sqrt(3)), so the inner hit is exactly as far
    inside the mitred end as the outer one is inside the axis; what a thick ply changes is the
    inner hit's height: through 150 mm of ply it would leave the ply's bottom, and the apertures
    move (the condition binds; at 12 and 40 mm they stay at the wall-plane rule's places)."""
    d = 0.004
    centres, dropped = _joint(d, screws_per_wall=2, ply_thickness=t_w)
    got = _face_coordinates(centres)
    got[:, 0] = np.abs(got[:, 0])
    fractions = sorted(J.screw_positions(2)[0] + J.screw_positions(2)[1])
    expected = [_place_by_hand(_design(f, d), d, ply_thickness=t_w) for f in fractions]
    assert dropped == 0 and len(got) == 12
    for x in expected:
        assert np.sum(np.all(np.abs(got - [abs(x[0]), x[1]]) < 1e-7, axis=1)) == 3, (got, x)
    plain = [_place_by_hand(_design(f, d), d) for f in fractions]
    moved = [np.linalg.norm(x - y) > 1e-4 for x, y in zip(expected, plain)]
    assert any(moved) == (t_w > 0.1)
