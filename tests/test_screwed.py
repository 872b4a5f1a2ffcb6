"""The screwed joint model (hexfem.fem.screwed) against hand calculations.

* Elastic screw group: a joint body on four screws in a stiff clamped plate carries its weight
  W at a lever e from the screws' centroid. With rigid plies and equal lateral springs each
  screw takes W / n plus the torsion M = e x W shared by r_i / sum r^2 (perpendicular to r_i):
  F_i = W / n + (M x r_i) / sum |r|^2 (a classic elastic bolt group, e.g. Blodgett, "Design of
  welded structures", 7.4; EN 1993-1-8 3.10 uses the same elastic distribution). The plate is
  2e5 times stiffer than the springs, so the plies' own motion is below 1e-4 of the springs'.
* The limit k -> infinity: two walls meeting at an axis, joined by a screwed joint body, tend to
  the walls joined rigidly on a shared axis as the springs stiffen (the difference falls with 1/k
  until it reaches what separates discrete screws from a continuous shared line).
* The screw forces converge under mesh refinement (the spring's ply side is interpolated in the
  element that contains it), and the joint body balances its weight through its springs to
  round-off.
* A joint held by fewer than three screws not on one line is refused, naming it.
"""

from __future__ import annotations

import numpy as np
import pytest

from hexfem.errors import InputError
from hexfem.fem.problem import PART_WALL, Loads, Structure, Support
from hexfem.fem.screwed import ScrewedJoints, slip_modulus
from hexfem.fem.shell import shell_operator, solve_shell
from hexfem.materials import Material
from hexfem.net.polymesh import PolyMesh

G = np.array([0.0, 0.0, -9.81])
CLAMP = (True,) * 6


def _joint(points, centre, mass, k, *, vertex=7, face=0, axis=(0.0, 1.0, 0.0), faces=None):
    points = np.asarray(points, float)
    n = len(points)
    return ScrewedJoints(
        vertex=np.array([vertex]), centre=np.asarray(centre, float).reshape(1, 3), mass_kg=np.array([float(mass)]),
        joint=np.zeros(n, np.int64), box=np.zeros(n, np.int64), edge=np.zeros(n, np.int64), point=points,
        axis=np.tile(np.asarray(axis, float), (n, 1)),
        faces=np.tile([face, -1], (n, 1)) if faces is None else np.asarray(faces, np.int64), k_lateral=k, k_axial=k)


def _plate(E, t, *, length=0.4, height=0.2, rho=1e-6):
    """A vertical plate in the xz-plane (normal y), x from 0 to ``length``, z from 0 to -height."""
    v = np.array([[0, 0, 0], [0, 0, -height], [length, 0, -height], [length, 0, 0]], float)
    mat = Material("m", E=E, nu=0.3, density=rho, strength=1e9)
    return PolyMesh.from_faces(v, [[0, 1, 2, 3]]), mat


def _clamp_x0(height=0.2):
    return Support(CLAMP, segments=np.array([[[0, 0, 0], [0, 0, -height]]], float))


SCREWS = [(0.25, 0.0, -0.05), (0.35, 0.0, -0.05), (0.25, 0.0, -0.15), (0.33, 0.0, -0.12)]


def _forces(structure, res):
    from hexfem.fem.multiload import surface_of

    op = shell_operator(structure, surface_of(res, structure))
    u = np.concatenate([res.displacement, res.point_data["rotation"]], axis=1).ravel()
    return op, op.springs.screw_forces(u, G)


def _solve(structure, support, h):
    return solve_shell(structure, [support], Loads(), mesh_size=h)


def test_slip_modulus_en1995_table_7_1():
    # rho_m = 550 kg/m3, d = 4 mm: 550^1.5 x 4 / 23 = 12898.6 x 4 / 23 = 2243.2 N/mm
    assert slip_modulus(550.0, 0.004) == pytest.approx(550.0 ** 1.5 * 4 / 23 * 1e3, rel=1e-12)
    assert slip_modulus(550.0, 0.004) == pytest.approx(2.2432e6, rel=1e-4)


def test_elastic_screw_group_by_hand():
    mesh, mat = _plate(2e11, 0.02)
    k, mass = 1e3, 2.0
    centre = np.array([0.15, 0.0, -0.02])  # the weight's line of action, off the screws
    jb = _joint(SCREWS, centre, mass, k)
    st = Structure(mesh, 0.02, 0, (mat,), PART_WALL, joint_bodies=jb)
    res = _solve(st, _clamp_x0(), 0.02)
    _, F = _forces(st, res)
    # by hand: the group's centroid, W / n and the torsion M = (c - centroid) x W by r / sum r^2
    x = np.asarray(SCREWS)
    c0 = x.mean(axis=0)
    W = mass * G
    M = np.cross(centre - c0, W)
    r = x - c0
    expected = W / len(x) + np.cross(M, r) / np.sum(r * r)
    assert abs(M[1]) > 0.5 * np.linalg.norm(W) * 0.1  # a real torsion (lever ~0.17 m)
    np.testing.assert_allclose(F, expected, rtol=0, atol=1e-3 * np.linalg.norm(W) / len(x))
    # the body balances its weight through its springs to round-off
    np.testing.assert_allclose(F.sum(axis=0), W, rtol=0, atol=1e-12 * np.linalg.norm(W))
    # and the support carries the plate's and the joint's weight
    total = st.self_weight_n(9.81)
    np.testing.assert_allclose(res.reactions.sum(axis=0), [0, 0, total], rtol=0, atol=1e-9 * total)


def test_screw_forces_converge_with_the_mesh():
    # plywood-like plate and code-like springs: the plate's flexibility shares the load unevenly.
    # A spring on a point of a sheet sees a ply compliance growing like ln(1/h) / (2 pi E t) (a point
    # force in plane stress), 1.1e-9 m/N per halving against the spring's 1 / k = 6.7e-7 m/N: the
    # screw forces may change by ~0.2 % of their spread per halving, then settle as the mesh resolves
    # the plate between the screws.
    mesh, mat = _plate(8e9, 0.012, rho=550.0)
    jb = _joint(SCREWS, (0.3, 0.0, -0.1), 5.0, 1.5e6)
    st = Structure(mesh, 0.012, 0, (mat,), PART_WALL, joint_bodies=jb)
    F = [_forces(st, _solve(st, _clamp_x0(), h))[1] for h in (0.04, 0.02, 0.01, 0.005)]
    scale = np.abs(F[-1]).max()
    change = [np.abs(b - a).max() / scale for a, b in zip(F[:-1], F[1:])]
    assert max(change) < 2e-3
    assert change[-1] < 0.2 * change[0]  # settling
    assert np.ptp(np.linalg.norm(F[-1], axis=1)) > 0.05 * scale  # and the shares are uneven (not W / n)


def _two_walls(joints, k=None, h=0.02):
    """Two walls meeting at the axis x = y = 0 (z from 0 to -0.1): wall A along -x (clamped at x = -0.4),
    wall B along +y, loaded by its own weight. 'rigid': the walls share the axis; 'screwed': every wall
    its own axis (the top vertex shared), joined by a joint body on three screws per wall."""
    H, L = 0.1, 0.4
    top, bot = [0, 0, 0], [0, 0, -H]
    a = [[-L, 0, 0], [-L, 0, -H]]
    b = [[0, L, 0], [0, L, -H]]
    if joints == "rigid":
        v = np.array([top, bot, *a, *b], float)
        faces = [[0, 2, 3, 1], [0, 1, 5, 4]]
    else:
        v = np.array([top, bot, *a, *b, bot], float)
        faces = [[0, 2, 3, 1], [0, 6, 5, 4]]
    mesh = PolyMesh.from_faces(v, faces)
    mat = Material("ply", E=8e9, nu=0.3, density=550.0, strength=1e9)
    jb = None
    if joints == "screwed":
        za = [-0.02, -0.05, -0.08]
        pa = [(-0.02, 0.0, z) for z in za]
        pb = [(0.0, 0.02, z) for z in za]
        jb = ScrewedJoints(vertex=np.array([0]), centre=np.array([[0.0, 0.0, -0.05]]), mass_kg=np.array([0.0]),
                           joint=np.zeros(6, np.int64), box=np.array([0, 0, 0, 1, 1, 1]), edge=np.zeros(6, np.int64),
                           point=np.array(pa + pb, float),
                           axis=np.array([(0, 1.0, 0)] * 3 + [(1.0, 0, 0)] * 3),
                           faces=np.array([[0, -1]] * 3 + [[1, -1]] * 3), k_lateral=k, k_axial=k)
    st = Structure(mesh, 0.012, 0, (mat,), PART_WALL, joint_bodies=jb)
    sup = Support(CLAMP, segments=np.array([a], float))
    res = solve_shell(st, [sup], Loads(), mesh_size=h)
    tip = np.argmin(np.linalg.norm(res.points - np.array([0, L, -H]), axis=1))
    return float(res.displacement[tip, 2])


def test_stiff_springs_tend_to_the_rigid_joint():
    rigid = _two_walls("rigid")
    ks = (1e5, 1e6, 1e7, 1e9, 1e11)
    w = [_two_walls("screwed", k) for k in ks]
    diff = np.abs(np.array(w) - rigid) / abs(rigid)
    # softer springs: more deflection than the rigid joint, falling with k
    assert all(x < y for y, x in zip(w[:-1], w[1:])) or all(abs(x) < abs(y) for y, x in zip(w[:-1], w[1:]))
    assert abs(w[0]) > abs(rigid)
    # the spring part of the difference falls with 1/k: from 1e5 to 1e6 by close to 10
    gap = np.abs(np.diff(w))
    assert gap[1] < 0.2 * gap[0]
    # and the limit: three screws per wall on 80 mm of a 100 mm axis against the continuous shared axis
    assert diff[-1] < 0.05
    assert abs(w[-1] - w[-2]) < 1e-3 * abs(rigid)


def test_a_joint_on_too_few_screws_is_refused():
    with pytest.raises(InputError, match="vertex 7 is held by 2 fitted screw"):
        _joint(SCREWS[:2], (0.3, 0, -0.1), 1.0, 1e6)
    with pytest.raises(InputError, match="vertex 7 is held by 3 fitted screw.*on one line"):
        _joint([(0.1, 0, -0.05), (0.2, 0, -0.05), (0.3, 0, -0.05)], (0.3, 0, -0.1), 1.0, 1e6)
    with pytest.raises(InputError, match="held by 0 fitted screw"):
        ScrewedJoints(vertex=np.array([7, 8]), centre=np.zeros((2, 3)), mass_kg=np.ones(2),
                      joint=np.zeros(3, np.int64), box=np.zeros(3, np.int64), edge=np.zeros(3, np.int64),
                      point=np.array(SCREWS[:3], float), axis=np.tile([0, 1.0, 0], (3, 1)),
                      faces=np.tile([0, -1], (3, 1)), k_lateral=1e6, k_axial=1e6)
    with pytest.raises(InputError, match="stiffnesses must be positive"):
        _joint(SCREWS, (0.3, 0, -0.1), 1.0, 0.0)
    _joint(SCREWS[:3], (0.3, 0, -0.1), 1.0, 1e6)  # three not on one line: a body held in all six DOFs


def test_a_pilot_beyond_its_wall_acts_at_the_walls_nearest_point():
    # the plate ends at x = 0.4; a pilot at x = 0.41 (10 mm beyond its end) is held at the nearest
    # point of the plate's elements, 10 mm away, and the others inside it at 0 (mesh-independent)
    from hexfem.fem.meshing import mesh_parts

    mesh, mat = _plate(2e11, 0.02)
    pts = [*SCREWS[:3], (0.41, 0.0, -0.1)]
    st = Structure(mesh, 0.02, 0, (mat,), PART_WALL, joint_bodies=_joint(pts, (0.3, 0, -0.1), 1.0, 1e6))
    for h in (0.05, 0.013):
        op = shell_operator(st, mesh_parts(st.mesh, mesh_size=h))
        np.testing.assert_allclose(op.springs.outside_m, [0, 0, 0, 0.01], atol=1e-9)
