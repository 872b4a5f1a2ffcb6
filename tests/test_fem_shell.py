"""Flat-shell model (MITC4 + QM6 + drilling) against closed-form plates, beams and invariants.

References
----------
[TW] S. Timoshenko, S. Woinowsky-Krieger, Theory of Plates and Shells, 2nd ed., 1959:
     simply supported square, uniform load q (Table 8, nu = 0.3): w_c = 0.00406 q a^4 / D,
     M_x = M_y = 0.0479 q a^2 at the centre (Navier series: 0.00406235, 0.047886);
     clamped square (Table 35): w_c = 0.00126 q a^4 / D, M_x = -0.0513 q a^2 at the middle of
     an edge. More digits for the clamped plate: 0.00126532 (Taylor & Govindjee 2004).
[M]  Mindlin plate, hard simple support, nu = 0.3, kappa = 5/6: the Navier solution adds the
     shear deflection M_c / (kappa G h) with M_c the centre value of the moment sum function
     (0.073671 q a^2): w_c = (0.00406235 + 0.021051 (h/a)^2) q a^4 / D (FEM-NOTES).
"""

from __future__ import annotations

import numpy as np
import pytest

from hexfem.errors import InputError
from hexfem.fem import Loads, Structure, parse_support
from hexfem.fem.cases import hard_ss, planar_dome, square, structured_square
from hexfem.fem.meshing import SurfaceMesh
from hexfem.fem.shell import mitc4_stiffness, solve_shell
from hexfem.materials import Material
from hexfem.net.polymesh import PolyMesh

NU = 0.3
MAT = Material("test", 200e9, NU, 7800.0, 250e6)
WC_SS = 0.00406235  # [TW] Navier series, q a^4 / D
MC_SS = 0.047886  # [TW] centre moment, q a^2
WC_CL = 0.00126532  # [TW], Taylor & Govindjee 2004
ME_CL = -0.0513  # [TW] edge-middle moment, q a^2


def centre_w(res, a=1.0):
    _, d = res.displacement_at([[a / 2, a / 2, 0.0]])
    return -d[0, 2]


def plate_d(t):
    return MAT.E * t**3 / (12 * (1 - NU**2))


def moment_x(res, xyz, t):
    """M_xx from the surface stresses at the node nearest xyz: (s_bottom - s_top) t^2 / 12."""
    i = int(np.argmin(np.linalg.norm(res.points - np.asarray(xyz), axis=1)))
    s_top = res.point_data["stress_top_pa"][i, 0]
    s_bot = res.point_data["stress_bottom_pa"][i, 0]
    return 0.5 * (s_bot - s_top) * t**2 / 6.0


@pytest.mark.parametrize("a_over_t", [100.0, 1000.0])
def test_simply_supported_square_plate_structured(a_over_t):
    # [TW]/[M]: hard SS square, uniform pressure. MITC4 on 16 x 16 quads: within 0.5 % of the
    # Mindlin value (which is Kirchhoff to 0.05 % here); centre moment within 1 %.
    a, t, q = 1.0, 1.0 / a_over_t, 1000.0
    mesh = square(a)
    st = Structure.panels(mesh, thickness=t, material=MAT)
    res = solve_shell(st, hard_ss(mesh, a), Loads(self_weight=False, pressure=q),
                      surface=structured_square(a, 16))
    ref = WC_SS + 0.021051 / a_over_t**2
    w = centre_w(res) * plate_d(t) / (q * a**4)
    assert w == pytest.approx(ref, rel=5e-3)
    assert moment_x(res, [a / 2, a / 2, 0], t) / (q * a**2) == pytest.approx(MC_SS, rel=1e-2)
    assert res.equilibrium_error <= 1e-8
    # the reactions carry the whole pressure load q a^2 (pointing up)
    assert res.reaction_total[2] == pytest.approx(q * a * a, rel=1e-8)


# ---------------------------------------------------------------------- plates
def _centre_w_ss(a_over_t, n):
    a, t, q = 1.0, 1.0 / a_over_t, 1000.0
    mesh = square(a)
    st = Structure.panels(mesh, thickness=t, material=MAT)
    res = solve_shell(st, hard_ss(mesh, a), Loads(self_weight=False, pressure=q),
                      surface=structured_square(a, n))
    return centre_w(res) * plate_d(t) / (q * a**4)


def test_observed_convergence_order_and_richardson():
    # Three structured meshes with ratio r = 2 (8, 16, 32 per side), a/t = 100:
    # p = ln((f3 - f2) / (f2 - f1)) / ln r (Roache; Celik et al. 2008). MITC4 displacements
    # converge at O(h^2); the Richardson extrapolate lands on the Mindlin value [M].
    f1, f2, f3 = (_centre_w_ss(100.0, n) for n in (8, 16, 32))
    p = np.log((f3 - f2) / (f2 - f1)) / np.log(0.5)
    assert 1.8 < p < 2.2
    extrap = f3 + (f3 - f2) / (2**p - 1)
    ref = WC_SS + 0.021051 / 100.0**2
    assert extrap == pytest.approx(ref, rel=2e-4)
    gci = 1.25 * abs((f3 - f2) / f3) / (2**p - 1)  # grid convergence index of the finest mesh
    assert gci < 5e-3


def test_thick_plate_matches_mindlin_not_kirchhoff():
    # a/t = 10: Mindlin [M] gives +5.2 % over Kirchhoff; the shell must follow Mindlin.
    w = _centre_w_ss(10.0, 32)
    mindlin = WC_SS + 0.021051 / 10.0**2
    assert w == pytest.approx(mindlin, rel=2e-3)
    assert w > 1.04 * WC_SS


@pytest.mark.parametrize("a_over_t", [100.0, 1000.0])
def test_clamped_square_plate_gmsh(a_over_t):
    # [TW] clamped square under uniform pressure, unstructured gmsh quads at h = a/32:
    # centre deflection within 1 %, edge-middle moment (the largest) within 2 %, centre
    # moment 0.0231 q a^2 within 2 %. a/t = 1000 shows no shear locking.
    a, t, q = 1.0, 1.0 / a_over_t, 1000.0
    mesh = square(a)
    st = Structure.panels(mesh, thickness=t, material=MAT)
    res = solve_shell(st, [parse_support(mesh, "boundary:clamped")],
                      Loads(self_weight=False, pressure=q), mesh_size=a / 32)
    w = centre_w(res) * plate_d(t) / (q * a**4)
    assert w == pytest.approx(WC_CL, rel=1e-2)
    assert moment_x(res, [0.0, a / 2, 0], t) / (q * a * a) == pytest.approx(ME_CL, rel=2e-2)
    assert moment_x(res, [a / 2, a / 2, 0], t) / (q * a * a) == pytest.approx(0.0231, rel=2e-2)
    assert res.equilibrium_error <= 1e-8
    # largest von Mises stress: at the edge middle, s = 6 |M| / t^2 with s_yy = nu s_xx
    s = 6 * abs(ME_CL) * q * a * a / t**2
    assert res.von_mises_max == pytest.approx(s * np.sqrt(1 - NU + NU**2), rel=3e-2)


def test_thin_ss_plate_no_locking_gmsh():
    # a/t = 1000 simply supported, unstructured gmsh quads at h = a/16: within 2 %.
    a, t, q = 1.0, 1e-3, 1.0
    mesh = square(a)
    st = Structure.panels(mesh, thickness=t, material=MAT)
    res = solve_shell(st, hard_ss(mesh, a), Loads(self_weight=False, pressure=q), mesh_size=a / 16)
    assert centre_w(res) * plate_d(t) / (q * a**4) == pytest.approx(WC_SS, rel=2e-2)


def test_central_point_load_thin_plates():
    # [TW] square plates under a central concentrated load P (b/a = 1, a/t = 1000, Kirchhoff):
    # w = 0.01160 P a^2 / D simply supported, 0.00560 P a^2 / D clamped; 16 x 16 quads: 1 %.
    a, t, P = 1.0, 1e-3, 10.0
    mesh = square(a)
    st = Structure.panels(mesh, thickness=t, material=MAT)
    load = Loads(self_weight=False, point_loads=np.array([[a / 2, a / 2, 0.0, 0.0, 0.0, -P]]))
    for supports, ref in ((hard_ss(mesh, a), 0.01160), ([parse_support(mesh, "boundary:clamped")], 0.00560)):
        res = solve_shell(st, supports, load, surface=structured_square(a, 16))
        assert centre_w(res) * plate_d(t) / (P * a * a) == pytest.approx(ref, rel=1e-2)
        assert res.applied == pytest.approx([0, 0, -P])
        assert res.equilibrium_error <= 1e-8


# ---------------------------------------------------------------------- beams, folded plates
def rectangle(L, b):
    return PolyMesh.from_faces(np.array([[0, 0, 0], [L, 0, 0], [L, b, 0], [0, b, 0.0]]), [[0, 1, 2, 3]])


def test_cantilever_strip_self_weight_beam_theory():
    # Euler-Bernoulli cantilever under its weight q = rho g b t: w_tip = q L^4 / (8 E I),
    # root stress 6 M / (b t^2) with M = q L^2 / 2. nu = 0 makes the strip a beam exactly
    # (no anticlastic restraint at the root); shear deflection (t/L)^2 is negligible.
    L, b, t = 1.0, 0.1, 0.01
    mat = Material("nu0", 8e9, 0.0, 550.0, 12e6)
    mesh = rectangle(L, b)
    st = Structure.panels(mesh, thickness=t, material=mat)
    res = solve_shell(st, [parse_support(mesh, "x=0:clamped")], Loads(), mesh_size=0.025)
    q = mat.density * 9.81 * b * t
    w_ref = q * L**4 / (8 * mat.E * b * t**3 / 12)
    tip = -res.displacement[np.isclose(res.points[:, 0], L), 2]
    assert tip.mean() == pytest.approx(w_ref, rel=5e-3)
    assert res.von_mises_max == pytest.approx(6 * q * L**2 / 2 / (b * t**2), rel=3e-2)
    assert -res.applied[2] == pytest.approx(st.self_weight_n(), rel=1e-12)
    assert res.equilibrium_error <= 1e-8
    # nu = 0.3: between the free-anticlastic beam (E I) and the cylindrical plate (D b)
    st3 = Structure.panels(mesh, thickness=t, material=mat.with_(nu=0.3))
    res3 = solve_shell(st3, [parse_support(mesh, "x=0:clamped")], Loads(), mesh_size=0.025)
    tip3 = -res3.displacement[np.isclose(res3.points[:, 0], L), 2].mean()
    assert w_ref * (1 - 0.3**2) < tip3 < w_ref


def test_box_beam_folded_plate():
    # Four plates folded at 90 degrees into a square tube cantilever under self-weight
    # (mid-surface section b x b, wall t): Timoshenko beam w = q L^4 / (8 E I) + q L^2 / (2 G A_s),
    # I = 2 t b^3 / 12 + 2 (b t^3 / 12 + b t (b/2)^2), A_s = 2 b t (webs), nu = 0.
    # Exercises the 6-DOF rotation and the connection of parts along shared edges.
    L, b, t = 2.0, 0.1, 0.002
    mat = Material("alu0", 70e9, 0.0, 2700.0, 200e6)
    sec = [(0, 0), (b, 0), (b, b), (0, b)]
    V = np.array([[x, y, z] for x in (0.0, L) for (y, z) in sec], dtype=float)
    mesh = PolyMesh.from_faces(V, [[0, 4, 5, 1], [1, 5, 6, 2], [2, 6, 7, 3], [3, 7, 4, 0]])
    st = Structure.panels(mesh, thickness=t, material=mat)
    res = solve_shell(st, [parse_support(mesh, "x=0:clamped")], Loads(), mesh_size=0.025)
    I = 2 * t * b**3 / 12 + 2 * (b * t**3 / 12 + b * t * (b / 2) ** 2)
    q = mat.density * 9.81 * 4 * b * t
    w_ref = q * L**4 / (8 * mat.E * I) + q * L**2 / (2 * mat.shear_modulus * 2 * b * t)
    tip = -res.displacement[np.isclose(res.points[:, 0], L), 2]
    assert tip.mean() == pytest.approx(w_ref, rel=1e-2)
    assert np.ptp(tip) < 1e-2 * tip.mean()  # the section stays (nearly) rigid
    assert res.equilibrium_error <= 1e-8


# ---------------------------------------------------------------------- element invariants
def _rotation(seed=3):
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.diag(r)) * np.sign(np.linalg.det(q * np.sign(np.diag(r))))


def test_element_has_exactly_the_six_rigid_modes():
    # A distorted quad: K symmetric, positive semi-definite with exactly six zero
    # eigenvalues (no spurious zero-energy mode of the bending, membrane or drilling parts).
    from hexfem.fem.shell import _rotate
    from hexfem.fem.solve import rigid_body_modes

    xl = np.array([[[0.0, 0.0], [2.0, 0.3], [1.8, 1.5], [0.2, 1.0]]])
    K, _ = mitc4_stiffness(xl, E=1.0, nu=0.3, thickness=0.05)
    ev = np.linalg.eigvalsh(K[0])
    assert np.allclose(K[0], K[0].T, rtol=0, atol=1e-14 * np.abs(K).max())
    assert np.all(np.abs(ev[:6]) < 1e-12 * ev[-1]) and ev[6] > 1e-7 * ev[-1]
    # rotated into a general plane: the global rigid-body modes carry no force
    Q = _rotation()
    X = np.column_stack([xl[0], np.zeros(4)]) @ Q  # rows of Q: the element frame
    Kg = _rotate(K, Q[None])[0]
    assert np.abs(Kg @ rigid_body_modes(X, 6)).max() < 1e-13 * np.abs(Kg).max()


# MacNeal & Harder (1985) patch: the rectangle 0.24 x 0.12 split into five distorted quads.
_PATCH_XY = np.array([[0, 0], [0.24, 0], [0.24, 0.12], [0, 0.12],
                      [0.04, 0.02], [0.18, 0.03], [0.16, 0.08], [0.08, 0.08]])
_PATCH_EL = np.array([[0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7], [4, 5, 6, 7]])


def _patch_problem():
    from hexfem.fem.shell import shell_operator

    Q = _rotation()
    nodes = np.column_stack([_PATCH_XY, np.zeros(8)]) @ Q + np.array([1.0, -2.0, 0.5])
    outline = PolyMesh.from_faces(nodes[:4], [[0, 1, 2, 3]])
    st = Structure.panels(outline, thickness=0.001, material=MAT)
    surf = SurfaceMesh(nodes, _PATCH_EL, np.zeros(5, dtype=np.int64), "quad", np.arange(4), 0.1)
    return Q, st, shell_operator(st, surf)


@pytest.mark.parametrize("state", ["membrane", "bending"])
def test_patch_test_in_a_rotated_plane(state):
    # Exact linear (membrane) or constant-curvature Kirchhoff (bending) fields prescribed on
    # the outer nodes are reproduced exactly at the inner nodes, with constant stresses, in a
    # patch lying in a general plane (6-DOF rotation included).
    Q, st, op = _patch_problem()
    x, y = _PATCH_XY[:, 0], _PATCH_XY[:, 1]
    e = 1e-3
    loc = np.zeros((8, 6))  # u v w rx ry rz in the patch plane
    if state == "membrane":
        loc[:, 0] = e * (x + 0.5 * y)
        loc[:, 1] = e * (y + 0.5 * x)  # omega = 0: rz = 0
        sx = sy = MAT.E * e / (1 - NU)
        sxy = MAT.shear_modulus * e
        top = bot = (sx, sy, sxy)
    else:  # w = -e (x^2 + x y + y^2) / 2: curvatures k = (e, e, e) (beta = -grad w)
        loc[:, 2] = -0.5 * e * (x * x + x * y + y * y)
        loc[:, 3] = -e * (0.5 * x + y)  # rx = -beta_y = w_y
        loc[:, 4] = e * (x + 0.5 * y)  # ry = beta_x = -w_x
        z = 0.0005
        sx = sy = MAT.E * e * z / (1 - NU)
        sxy = MAT.shear_modulus * e * z
        top, bot = (sx, sy, sxy), (-sx, -sy, -sxy)
    exact = np.concatenate([loc[:, :3] @ Q, loc[:, 3:] @ Q], axis=1).ravel()
    outer = np.zeros((8, 6), dtype=bool)
    outer[:4] = True
    o, i = outer.ravel(), ~outer.ravel()
    from hexfem.fem.solve import solve_spd

    u = exact.copy()
    u[i] = solve_spd(op.K[i][:, i], -(op.K[i][:, o] @ exact[o])).x
    assert np.abs(u - exact).max() < 1e-9 * np.abs(exact).max()
    st_ = op.surface_stresses(u)
    from hexfem.fem.shell import _von_mises

    vm_exact = _von_mises(np.array(top))
    for side, ref in (("top", top), ("bottom", bot)):
        g = st_[f"{side}_gauss"]
        assert np.allclose(_von_mises(g), vm_exact, rtol=1e-8)
        assert np.allclose(g[..., 0] + g[..., 1], ref[0] + ref[1], rtol=1e-8)  # invariant trace


# ---------------------------------------------------------------------- loads, supports
def test_pressure_acts_against_the_panel_normal():
    # The same plate with its face reversed (normal -z) deflects upwards by the same amount
    # (to the difference between the two gmsh meshes).
    a, t, q = 1.0, 0.01, 1000.0
    up = square(a)
    down = PolyMesh.from_faces(up.vertices, [[0, 3, 2, 1]])
    w = []
    for mesh in (up, down):
        st = Structure.panels(mesh, thickness=t, material=MAT)
        res = solve_shell(st, [parse_support(mesh, "boundary:clamped")],
                          Loads(self_weight=False, pressure=q), mesh_size=0.125)
        w.append(-centre_w(res))
        assert res.applied == pytest.approx([0, 0, (-1 if mesh is up else 1) * q * a * a])
    assert w[0] < 0 and w[1] == pytest.approx(-w[0], rel=2e-3)


def test_walls_carry_no_pressure_but_their_weight():
    from hexfem.fem.problem import PART_PANEL, PART_WALL

    # a panel (z = 0) with a vertical wall along its edge y = 0, hanging from a clamped x = 0
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, -0.2], [1, 0, -0.2]], float)
    mesh = PolyMesh.from_faces(V, [[0, 1, 2, 3], [0, 4, 5, 1]])
    t = np.array([0.01, 0.02])
    st = Structure(mesh, t, 0, (MAT,), np.array([PART_PANEL, PART_WALL]))
    q = 500.0
    res = solve_shell(st, [parse_support(mesh, "x=0:clamped")], Loads(pressure=q), mesh_size=0.1)
    weight = MAT.density * 9.81 * (1.0 * 0.01 + 0.2 * 0.02)
    assert res.applied == pytest.approx([0, 0, -weight - q * 1.0], rel=1e-12)
    assert res.equilibrium_error <= 1e-8
    assert res.cell_data["thickness_m"].max() == 0.02


def test_t_junction_of_two_panels_and_a_wall():
    # Two panels meeting at a ridge and a wall hanging under the ridge: three parts share one
    # edge (and its nodes). Clamped along the far edges; self-weight in equilibrium, and the
    # symmetric structure deflects symmetrically.
    V = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0.2], [1, 1, 0.2], [2, 0, 0], [2, 1, 0], [1, 0, -0.1], [1, 1, -0.1]], float)
    mesh = PolyMesh.from_faces(V, [[0, 2, 3, 1], [2, 4, 5, 3], [2, 3, 7, 6]])
    assert mesh.edge_face_count.max() == 3
    from hexfem.fem.problem import PART_PANEL, PART_WALL

    st = Structure(mesh, 0.01, 0, (MAT,), np.array([PART_PANEL, PART_PANEL, PART_WALL]))
    sup = [parse_support(mesh, "x=0:clamped"), parse_support(mesh, "x=2:clamped")]
    res = solve_shell(st, sup, Loads(), mesh_size=0.1)
    assert res.equilibrium_error <= 1e-8
    assert -res.applied[2] == pytest.approx(st.self_weight_n(), rel=1e-12)
    left = res.reactions[np.isclose(res.points[:, 0], 0.0), 2].sum()
    right = res.reactions[np.isclose(res.points[:, 0], 2.0), 2].sum()
    assert left == pytest.approx(right, rel=1e-2) and left == pytest.approx(st.self_weight_n() / 2, rel=1e-2)


def test_non_planar_faces_are_refused():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.2], [0, 1, 0.0]])
    mesh = PolyMesh.from_faces(V, [[0, 1, 2, 3]])
    st = Structure.panels(mesh, thickness=0.01, material=MAT)
    with pytest.raises(InputError, match="face 0 is not planar"):
        solve_shell(st, [parse_support(mesh, "boundary:clamped")], Loads(), mesh_size=0.25)


def test_rigid_rotation_of_the_whole_problem_changes_nothing():
    # A clamped plate under pressure and self-weight, rotated with its loads into a general
    # orientation (same structured mesh): the same displacement field rotated, the same
    # stresses (frame invariance of the 6-DOF model).
    a, t, q = 1.0, 0.01, 1000.0
    Q = _rotation(7)
    base = square(a)
    surf = structured_square(a, 8)
    out = []
    for R in (np.eye(3), Q):
        mesh = base.with_vertices(base.vertices @ R)
        s = SurfaceMesh(surf.nodes @ R, surf.elements, surf.part, "quad", surf.vertex_node, surf.mesh_size)
        st = Structure.panels(mesh, thickness=t, material=MAT)
        g = np.array([0.3, -0.2, -9.81]) @ R
        res = solve_shell(st, [parse_support(mesh, "boundary:clamped")],
                          Loads(gravity=g, pressure=q), surface=s)
        out.append(res)
    assert np.allclose(out[1].displacement, out[0].displacement @ Q, rtol=0,
                       atol=1e-9 * out[0].max_displacement)
    assert out[1].von_mises_max == pytest.approx(out[0].von_mises_max, rel=1e-9)
    assert out[1].applied == pytest.approx(out[0].applied @ Q, rel=1e-12)


def test_mechanisms_are_reported_as_input_errors():
    mesh = square()
    st = Structure.panels(mesh, thickness=0.01, material=MAT)
    loads = Loads(self_weight=False, pressure=1.0)
    with pytest.raises(InputError, match="rigid-body motion"):
        solve_shell(st, [parse_support(mesh, "0:pinned")], loads, mesh_size=0.25)
    # uz on the boundary leaves the in-plane motions (ux, uy, rz) free
    with pytest.raises(InputError, match="3 rigid-body motions"):
        solve_shell(st, [parse_support(mesh, "boundary:uz")], loads, mesh_size=0.25)
    # pinned along one line: free to rotate about it
    with pytest.raises(InputError, match="1 rigid-body motion"):
        solve_shell(st, [parse_support(mesh, "x=0:pinned")], loads, mesh_size=0.25)
    with pytest.raises(InputError, match="no supports"):
        solve_shell(st, [], loads, mesh_size=0.25)


# ---------------------------------------------------------------------- the pavilion


def test_pavilion_dome_self_weight():
    # hexagon_net(12) dome, 12 mm plywood, self-weight, the three corners pinned.
    from hexfem.materials import get_material

    net, mesh = planar_dome(12, rise=1.0)
    assert mesh.face_planarity()[0].max() < 1e-12
    ply = get_material("plywood")
    st = Structure.panels(mesh, thickness=0.012, material=ply)
    sup = parse_support(mesh, "corners:pinned", corners=net.corner_vertices)
    coarse = solve_shell(st, [sup], Loads(), mesh_size=0.1)
    fine = solve_shell(st, [sup], Loads(), mesh_size=0.05)
    for res in (coarse, fine):
        assert -res.applied[2] == pytest.approx(st.self_weight_n(), rel=1e-12)
        assert res.equilibrium_error <= 1e-8
        # the reactions balance the weight and carry no net horizontal force
        assert abs(res.reaction_total[0]) + abs(res.reaction_total[1]) < 1e-8 * st.self_weight_n()
    # displacements converge (1 % between h and h/2); D3 symmetry: the three corner groups
    # carry a third of the weight each (to the mesh's asymmetry)
    assert fine.max_displacement == pytest.approx(coarse.max_displacement, rel=1e-2)
    fixed = sup.node_mask(fine.points, tol=1e-9)
    corners = mesh.vertices[net.corner_vertices.ravel()].reshape(3, -1, 3).mean(axis=1)
    which = np.argmin(np.linalg.norm(fine.points[fixed][:, None, :] - corners[None], axis=2), axis=1)
    share = np.bincount(which, weights=fine.reactions[fixed, 2], minlength=3)
    assert share == pytest.approx(np.full(3, st.self_weight_n() / 3), rel=1e-2)


# ---------------------------------------------------------------------- meshing
@pytest.mark.parametrize("element, order", [("quad", 1), ("triangle", 1), ("triangle", 2)])
def test_gmsh_mesh_is_conforming_and_covers_every_part(element, order):
    # Every element edge is shared by two elements, except on the net's boundary (one) --
    # so parts meeting along an edge share their nodes; element areas add up to each face's
    # area; every net vertex is a node; elements are counter-clockwise about the part normal.
    from hexfem.fem.meshing import mesh_parts, part_frames

    _, mesh = planar_dome(9, rise=1.0)
    sm = mesh_parts(mesh, mesh_size=0.2, element=element, order=order)
    k = {"quad": 4, "triangle": 3, "triangle6": 3}[sm.cell_type]
    corners = sm.elements[:, :k]
    e = np.sort(np.stack([corners, np.roll(corners, -1, axis=1)], -1).reshape(-1, 2), axis=1)
    _, count = np.unique(e, axis=0, return_counts=True)
    assert set(count.tolist()) <= {1, 2}
    n_boundary_segments = int(np.sum(count == 1))
    # boundary element edges lie on the net's boundary edges
    b = mesh.vertices[mesh.edges[mesh.boundary_edge_mask]]
    ue, cnt = np.unique(e, axis=0, return_counts=True)
    mids = sm.nodes[ue[cnt == 1]].mean(axis=1)
    ab = b[:, 1] - b[:, 0]
    t = np.clip(np.einsum("mij,ij->mi", mids[:, None, :] - b[None, :, 0], ab) / np.sum(ab * ab, 1), 0, 1)
    d = np.linalg.norm(mids[:, None, :] - (b[None, :, 0] + t[..., None] * ab[None]), axis=2).min(axis=1)
    assert n_boundary_segments > 0 and d.max() < 1e-9
    # areas per part (corner polygon area; exact for straight-sided faces)
    p = sm.nodes[corners]
    c = p.mean(axis=1, keepdims=True)
    va = 0.5 * np.cross(p - c, np.roll(p, -1, axis=1) - c).sum(axis=1)
    normals = part_frames(mesh)[sm.part, 2]
    assert np.all(np.einsum("ij,ij->i", va, normals) > 0)
    area = np.bincount(sm.part, weights=np.linalg.norm(va, axis=1), minlength=mesh.n_faces)
    assert area == pytest.approx(mesh.face_areas, rel=1e-12)
    assert np.allclose(sm.nodes[sm.vertex_node], mesh.vertices, rtol=0, atol=1e-12)
    if order == 2:  # mid-edge nodes at the middle of the straight edges
        mid = sm.nodes[sm.elements[:, 3:]]
        ends = 0.5 * (p + np.roll(p, -1, axis=1))
        assert np.abs(mid - ends).max() < 1e-9


def test_mesh_size_is_validated():
    from hexfem.fem.meshing import mesh_parts

    for bad in (0.0, -1.0, float("nan"), "big"):
        with pytest.raises(InputError, match="mesh_size"):
            mesh_parts(square(), mesh_size=bad)
    with pytest.raises(InputError, match="element"):
        mesh_parts(square(), mesh_size=0.1, element="hex")
