"""Accuracy-targeted analysis: GCI arithmetic, singular points, size fields, model choice,
tolerance-driven sequences against closed forms, the --tol CLI and the speed/error plots.

References
----------
[C]  I. B. Celik et al., "Procedure for estimation and reporting of uncertainty due to
     discretization in CFD applications", J. Fluids Eng. 130 (2008) 078001: observed order
     p = |ln|e32/e21| + q(p)| / ln r21, q(p) = ln((r21^p - s)/(r32^p - s)), Richardson
     f_ext = (r21^p f1 - f2)/(r21^p - 1), GCI_fine = 1.25 |(f1 - f2)/f1| / (r21^p - 1).
[TW] Timoshenko & Woinowsky-Krieger, Theory of Plates and Shells (1959): clamped square
     under uniform load, w_c = 0.00126 q a^4 / D (0.00126532, Taylor & Govindjee 2004),
     edge-middle moment -0.0513 q a^2 (Table 35); central point load on a SS square,
     M ~ (P / 4 pi) (1 + nu) ln(1/r): the moment under a point load is unbounded (sec. 35).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from hexfem.errors import ConvergenceError, ConvergenceWarning, InputError
from hexfem.fem import Loads, Structure, parse_support
from hexfem.fem.accuracy import (
    rim_resolved,
    sequence_estimates,
    choose_model,
    grid_convergence,
    quantities,
    singular_set,
    targeted_analysis,
)
from hexfem.fem.accuracy.gci import SUPER_ORDER
from hexfem.fem.adapt import SizeField
from hexfem.fem.cases import planar_dome, square, structured_square
from hexfem.fem.meshing import mesh_parts
from hexfem.fem.shell import solve_shell
from hexfem.materials import Material
from hexfem.pareto import pareto_front
from hexfem.report.plots import plot_sequence, plot_speed_error

NU = 0.3
MAT = Material("test", 200e9, NU, 7800.0, 250e6)
WC_CL = 0.00126532  # [TW] clamped square, q a^4 / D
ME_CL = 0.0513  # [TW] clamped square, |M| at the edge middle, q a^2


# ---------------------------------------------------------------------- GCI arithmetic
@pytest.mark.parametrize("h", [(0.4, 0.2, 0.1), (0.3, 0.2, 0.13), (0.1, 0.4, 0.2)])
def test_exact_power_law_recovered(h):
    # f = 2 + 0.5 h^1.7 exactly: Celik's fixed point [C] gives p = 1.7 for any ratios (the
    # sizes may come in any order), Richardson gives 2 and the GCI is 1.25 |e21 / f1| / (r^p - 1).
    f = [2.0 + 0.5 * x**1.7 for x in h]
    e = grid_convergence(h, f, theoretical_order=2.0)
    hs = sorted(h)
    assert e.behaviour == "monotone"
    assert e.observed_order == pytest.approx(1.7, rel=1e-8)
    assert e.order_used == pytest.approx(1.7, rel=1e-8)
    assert e.extrapolated == pytest.approx(2.0, rel=1e-10)
    f1, f2 = 2 + 0.5 * hs[0] ** 1.7, 2 + 0.5 * hs[1] ** 1.7
    r21 = hs[1] / hs[0]
    assert e.gci == pytest.approx(1.25 * abs((f1 - f2) / f1) / (r21**1.7 - 1), rel=1e-8)
    # the GCI bounds the true error |f1 - 2| / f1 here (safety 1.25 over the exact estimate)
    assert e.gci == pytest.approx(1.25 * abs(f1 - 2) / f1, rel=1e-8)


def test_order_capped_at_the_theoretical_one():
    # f = 1 + h^3 with an element of theoretical order 2: the GCI uses p = 2 (larger, safe)
    h = (0.4, 0.2, 0.1)
    e = grid_convergence(h, [1 + x**3 for x in h], theoretical_order=2.0)
    assert e.observed_order == pytest.approx(3.0, rel=1e-8)
    assert e.order_used == 2.0
    assert e.gci > 1.25 * (0.1**3) / (1 + 0.1**3)
    # p_obs = 3 >= SUPER_ORDER x 2: the data range bounds it below (Eca & Hoekstra 2014:
    # U = max(1.25 delta_RE, 1.25 Delta_M) for orders above the theoretical one)
    assert e.gci == pytest.approx(1.25 * (0.4**3 - 0.1**3) / (1 + 0.1**3), rel=1e-12)
    # halfway (p_obs = 2.5, i.e. p_th x (1 + (SUPER_ORDER - 1) / 2)) the range counts half
    half = grid_convergence(h, [1 + x**2.5 for x in h], theoretical_order=2.0)
    assert half.observed_order == pytest.approx(2.5, rel=1e-8)
    assert half.gci == pytest.approx(0.5 * 1.25 * (0.4**2.5 - 0.1**2.5) / (1 + 0.1**2.5), rel=1e-8)


def test_a_last_step_that_collapses_is_bounded_by_the_data_range():
    # The default scene at n = 36 (bench/bench_scale.py --reference): the largest stress outside
    # the discs on three graded meshes (h = sqrt(area / elements)) moved from one foot to another
    # and back, 473.65 / 464.40 / 464.18 kPa, while the sequence's own field one level finer
    # (596k DOFs) gives 458.64 kPa: the finest mesh is 1.2 % off. The observed order (about 10)
    # is far above the element's 2, and the GCI from the last step alone (1.25 |e21| / (r^2 - 1))
    # is 0.06 %: not a bound. With the data range it must bound the true error.
    h = [0.022221, 0.015402, 0.012256]
    f = [473651.5, 464395.3, 464176.4]
    ref = 458642.1
    true = abs(f[-1] / ref - 1)
    e = grid_convergence(h, f, theoretical_order=2.0)
    last_step = 1.25 * abs(f[2] - f[1]) / f[2] / ((h[1] / h[2]) ** 2 - 1)
    assert last_step < 0.1 * true  # the failure the data range mends
    assert e.observed_order > 2 * SUPER_ORDER
    assert e.gci == pytest.approx(1.25 * (f[0] - f[2]) / f[2], rel=1e-12)
    assert e.gci >= true


def test_oscillating_diverging_converged_and_short_sequences():
    osc = grid_convergence([0.4, 0.2, 0.1], [1.0, 1.1, 1.05])
    assert osc.behaviour == "oscillatory" and osc.extrapolated is None
    # Roache: half the range, safety factor 3
    assert osc.gci == pytest.approx(3 * 0.5 * 0.1 / 1.05)
    div = grid_convergence([0.4, 0.2, 0.1], [1.0, 1.01, 1.03])
    assert div.behaviour == "divergent" and div.gci == np.inf and div.observed_order < 0
    # constant differences (a log(1/h) creep): divergent too, p = 0
    creep = grid_convergence([0.4, 0.2, 0.1], [1.0, 1.01, 1.02])
    assert creep.behaviour == "divergent" and creep.observed_order == pytest.approx(0.0, abs=1e-9)
    flat = grid_convergence([0.4, 0.2, 0.1], [1.0, 1.0, 1.0])
    assert flat.behaviour == "converged" and flat.gci == 0.0
    two = grid_convergence([0.2, 0.1], [1.04, 1.01], theoretical_order=2)
    assert two.safety == 3.0 and two.gci == pytest.approx(3 * 0.03 / 1.01 / 3)
    one = grid_convergence([0.1], [1.0])
    assert one.behaviour == "single" and one.gci == np.inf
    with pytest.raises(InputError, match="distinct"):
        grid_convergence([0.1, 0.1, 0.05], [1, 2, 3])
    with pytest.raises(InputError, match="as many"):
        grid_convergence([0.1, 0.05], [1.0])


def test_gci_bounds_the_true_error_of_mitc4_on_the_clamped_plate():
    # Three structured meshes 8, 16, 32 per side of the clamped square: the GCI of the finest
    # mesh must cover its true error against [TW] (Kirchhoff; a/t = 1000 so that the
    # Mindlin shear term, +0.2 % at a/t = 100, is negligible) without overstating it by more
    # than the safety factor and the order cap allow.
    a, t, q = 1.0, 0.001, 1000.0
    mesh = square(a)
    st = Structure.panels(mesh, thickness=t, material=MAT)
    D = MAT.E * t**3 / (12 * (1 - NU**2))
    w, h = [], []
    for n in (8, 16, 32):
        res = solve_shell(st, [parse_support(mesh, "boundary:clamped")], Loads(self_weight=False, pressure=q),
                          surface=structured_square(a, n))
        w.append(-res.displacement_at([[a / 2, a / 2, 0]])[1][0, 2] * D / (q * a**4))
        h.append(a / n)
    e = grid_convergence(h, w, theoretical_order=2.0)
    true = abs(w[-1] / WC_CL - 1)
    assert e.behaviour == "monotone"
    assert 1.7 < e.observed_order < 2.3
    assert e.gci >= true - 2e-5  # + the reference's last digit
    assert e.gci < 5 * true
    assert e.extrapolated == pytest.approx(WC_CL, rel=2e-4)


# ---------------------------------------------------------------------- singular points
def test_singular_points_of_a_hexagon_net():
    # hexagon_net(6): the re-entrant corners are exactly the boundary vertices shared by two
    # hexagons (2 x 120 degrees = 240 degrees of material); point supports are singular;
    # pinned line supports end where the free edge begins.
    from hexfem.net.grid import hexagon_net

    net = hexagon_net(6, side=3.0)
    m = net.mesh
    st = Structure.panels(m, thickness=0.01, material=MAT)
    faces_at = np.bincount(m.face_indices, minlength=m.n_vertices)
    two = np.intersect1d(m.boundary_vertices, np.flatnonzero(faces_at == 2))
    pts = parse_support(m, "corners:pinned", corners=net.corner_vertices)
    s = singular_set(st, [pts], Loads())
    re = s.points[s.kinds == "re-entrant-corner"]
    assert len(re) == len(two)
    assert np.allclose(np.sort(re, axis=0), np.sort(m.vertices[two], axis=0))
    assert (s.kinds == "point-support").sum() == len(np.unique(net.corner_vertices))
    assert s.radius == pytest.approx(0.03)  # three thicknesses
    lines = parse_support(m, "corner-edges:clamped", corners=net.corner_vertices)
    s2 = singular_set(st, [lines], Loads(), radius=0.05)
    ends = s2.points[s2.kinds == "support-end"]
    assert len(ends) == 2 * 3 and s2.radius == 0.05  # both ends of the three corner edges
    assert not np.any(s2.kinds == "point-support")


def test_singular_points_of_a_plate():
    mesh = square()
    st = Structure.panels(mesh, thickness=0.01, material=MAT)
    load = Loads(self_weight=False, point_loads=np.array([[0.5, 0.5, 0, 0, 0, -1.0]]))
    # every edge supported: no support end, no re-entrant corner; the four corners of the
    # supported boundary (Kirchhoff's concentrated corner reactions) and the point load
    s = singular_set(st, [parse_support(mesh, "boundary:pinned")], load)
    assert sorted(s.kinds.tolist()) == ["point-load"] + ["support-corner"] * 4
    assert np.allclose(np.sort(s.points[s.kinds == "support-corner"], axis=0), np.sort(mesh.vertices, axis=0))
    # one supported edge (a plane): its two ends meet free edges
    s = singular_set(st, [parse_support(mesh, "x=0:clamped")], Loads())
    assert sorted(map(tuple, s.points.round(9))) == [(0.0, 0.0, 0.0), (0.0, 1.0, 0.0)]
    assert set(s.kinds) == {"support-end"}
    with pytest.raises(InputError, match="singular_radius"):
        singular_set(st, [parse_support(mesh, "x=0:clamped")], Loads(), radius=-1.0)


def test_stress_under_a_point_load_is_unbounded_but_excluded_stress_converges():
    # [TW] sec. 35: the moment under a point load grows like ln(1/r). On meshes h and h/2 the
    # largest von Mises stress grows by about (1 + nu) ln 2 / (4 pi) P / (t^2/6) per halving
    # (a fixed increment, no convergence), while the stress outside the excluded disc
    # (radius 0.2 a) converges to the clamped edge-middle value [TW Table 40: M = -0.1257 P,
    # sigma_yy = nu sigma_xx there].
    a, t, P = 1.0, 0.01, 1000.0
    mesh = square(a)
    st = Structure.panels(mesh, thickness=t, material=MAT)
    load = Loads(self_weight=False, point_loads=np.array([[a / 2, a / 2, 0, 0, 0, -P]]))
    sup = [parse_support(mesh, "boundary:clamped")]
    s = singular_set(st, sup, load, radius=0.2)
    q = [quantities(solve_shell(st, sup, load, surface=structured_square(a, n)), s) for n in (16, 32, 64)]
    step = (1 + NU) * np.log(2) / (4 * np.pi) * P * 6 / t**2  # Kirchhoff increment per halving
    inc = [q[i + 1]["max_von_mises_all"] - q[i]["max_von_mises_all"] for i in range(2)]
    assert inc[1] > 0.5 * step and inc[1] > 0.8 * inc[0]  # not shrinking: unbounded
    far = [x["max_von_mises"] for x in q]
    assert abs(far[2] / far[1] - 1) < 0.5 * abs(far[1] / far[0] - 1)  # converging
    assert far[2] == pytest.approx(6 * 0.1257 * P / t**2 * np.sqrt(1 - NU + NU**2), rel=0.015)
    assert all(np.linalg.norm(np.array(x["max_von_mises_at"]) - [0.5, 0.5, 0]) > 0.2 for x in q)


# ---------------------------------------------------------------------- size fields
def test_size_field_is_graded_scales_and_bounds():
    rng = np.random.default_rng(3)
    f = SizeField(rng.random((20, 3)), 0.01 + 0.05 * rng.random(20), 0.3, 0.2)
    x, y = rng.random((500, 3)), rng.random((500, 3))
    hx, hy = f(x), f(y)
    assert np.all(np.abs(hx - hy) <= 0.3 * np.linalg.norm(x - y, axis=1) + 1e-12)  # Lipschitz g
    assert np.all(hx <= 0.2) and np.all(hx >= f.h_min)
    assert np.allclose(f.scaled(0.25)(x), 0.25 * hx)  # a self-similar sequence
    c, r = rng.random((30, 3)), 0.2 * rng.random(30)
    lb = f.face_bound(c, r)
    d = rng.normal(size=(30, 50, 3))
    d *= (r[:, None] * rng.random((30, 50)) / np.linalg.norm(d, axis=2))[..., None]
    inside = f((c[:, None, :] + d).reshape(-1, 3)).reshape(30, 50)
    assert np.all(inside >= lb[:, None] - 1e-12)
    with pytest.raises(InputError, match="positive"):
        SizeField(np.zeros((1, 3)), [0.0], 0.3, 0.1)


def test_size_field_local_evaluators_agree_with_the_field_in_their_balls():
    # The pruned per-face evaluators gmsh's callback uses must give the field's own value
    # (a minimum over fewer seeds: the pruning may drop only seeds that never win in the ball);
    # balls and points drawn at random, ball seeds with radii among point seeds.
    rng = np.random.default_rng(7)
    f = SizeField(rng.random((300, 3)), 0.002 + 0.03 * rng.random(300), 0.4, 0.05,
                  radii=np.where(rng.random(300) < 0.2, 0.02 * rng.random(300), 0.0))
    c, r = rng.random((40, 3)), 0.15 * rng.random(40)
    evs = f.local_evaluators(c, r)
    d = rng.normal(size=(40, 60, 3))
    d *= (r[:, None] * rng.random((40, 60)) / np.linalg.norm(d, axis=2))[..., None]
    pts = c[:, None, :] + d
    want = f(pts.reshape(-1, 3)).reshape(40, 60)
    got = np.array([[ev(*p) for p in ps] for ev, ps in zip(evs, pts)])
    assert np.abs(got - want).max() <= 1e-15
    assert np.any(want < f.h_max)  # the balls do see seeds
    assert SizeField(np.zeros((0, 3)), [], 0.4, 0.05).local_evaluators(c[:1], r[:1])[0](0.0, 0.0, 0.0) == 0.05


def test_graded_quad_mesh_follows_the_size_field():
    # a seed at one corner of the unit square: elements near it are small, far ones at the
    # background size; every element is a quad; the mesh still covers the square exactly.
    mesh = square()
    f = SizeField(np.array([[0.0, 0.0, 0.0]]), [0.01], 0.3, 0.1)
    sm = mesh_parts(mesh, mesh_size=0.1, size_field=f)
    X = sm.nodes[sm.elements]
    area = 0.5 * np.linalg.norm(np.cross(X[:, 2] - X[:, 0], X[:, 3] - X[:, 1]), axis=1)
    assert area.sum() == pytest.approx(1.0, rel=1e-12)
    assert sm.cell_type == "quad"
    c = X.mean(axis=1)
    want = f(c)
    size = np.sqrt(area)
    near = np.linalg.norm(c, axis=1) < 0.1
    assert near.sum() >= 10
    assert np.all(size[near] < 2.0 * want[near])
    far = np.linalg.norm(c, axis=1) > 0.6
    assert np.median(size[far]) == pytest.approx(0.1, rel=0.35)
    uniform = mesh_parts(mesh, mesh_size=0.1)
    assert sm.n_elements > uniform.n_elements


def test_ball_seeds_hold_their_size_and_scale_self_similarly():
    # A ball seed keeps its size throughout radius r and grows by the gradation g outside:
    # h(d) = h0 + g max(0, d - r); scaled(s) multiplies sizes and gradation by s and keeps r
    # (the ball is a physical region: a disc excluded from the stress and its rim).
    f = SizeField(np.zeros((1, 3)), [0.01], 0.4, 0.2, radii=[0.05])
    d = np.array([0.0, 0.02, 0.05, 0.1, 0.2, 1.0])
    pts = np.stack([d, 0 * d, 0 * d], axis=1)
    assert f(pts) == pytest.approx(np.minimum(0.2, 0.01 + 0.4 * np.maximum(0.0, d - 0.05)))
    assert f.scaled(0.5)(pts) == pytest.approx(0.5 * f(pts))
    assert f.scaled(0.5).radii == pytest.approx([0.05])
    lb = f.face_bound(np.array([[0.1, 0.0, 0.0]]), np.array([0.03]))
    assert lb[0] == pytest.approx(0.01 + 0.4 * (0.1 - 0.03 - 0.05))
    with pytest.raises(InputError, match="radii"):
        SizeField(np.zeros((1, 3)), [0.01], 0.4, 0.2, radii=[-1.0])


def test_edges_refined_at_both_ends_are_graded_towards_both():
    # Seeds at both ends of the square's bottom edge: one geometric progression cannot refine
    # towards both ends (it spaced such an edge uniformly at its mean size: 38 mm against the
    # 5 mm asked at the ends); the edge is split where the size turns and each piece graded
    # from the size asked at its fine end, so the end segments are the field's size there.
    mesh = square()
    f = SizeField(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), [0.005, 0.005], 0.3, 0.1)
    sm = mesh_parts(mesh, mesh_size=0.1, size_field=f)
    nodes = sm.nodes
    x = np.sort(nodes[np.abs(nodes[:, 1]) < 1e-12, 0])
    seg = np.diff(x)
    assert x[0] == 0.0 and x[-1] == pytest.approx(1.0)
    assert seg[0] == pytest.approx(0.005, rel=1e-6) and seg[-1] == pytest.approx(0.005, rel=1e-6)
    assert seg.max() > 5 * seg[0]  # and coarse in the middle
    assert len(seg) % 2 == 0  # an even count per piece keeps blossom full-quad possible
    assert sm.cell_type == "quad"


# ---------------------------------------------------------------------- model choice
def test_model_choice_by_thickness():
    mesh = square()
    thin = Structure.panels(mesh, thickness=0.01, material=MAT)
    thick = Structure.panels(mesh, thickness=0.2, material=MAT)
    c = choose_model(thin, tol=0.01)
    assert (c.model, c.order, c.element) == ("shell", 1, "shell-mitc4")
    assert c.shell_model_error == pytest.approx(1e-4)  # (t / a)^2
    c = choose_model(thick, tol=0.01)
    assert (c.model, c.order) == ("solid", 2) and "thick" in c.reason
    assert choose_model(thick, tol=0.05).model == "shell"
    with pytest.raises(InputError, match="lock"):
        choose_model(thin, tol=0.01, model="solid", order=1)
    with pytest.raises(InputError, match="order 1"):
        choose_model(thin, tol=0.01, model="shell", order=2)


# ---------------------------------------------------------------------- targeted analysis
@pytest.fixture(scope="module")
def clamped_targeted():
    a, t, q = 1.0, 0.01, 1000.0
    mesh = square(a)
    st = Structure.panels(mesh, thickness=t, material=MAT)
    sup = [parse_support(mesh, "boundary:clamped")]
    ta = targeted_analysis(st, sup, Loads(self_weight=False, pressure=q), tol=0.02)
    return ta, st, sup


def test_targeted_clamped_plate_meets_tol_against_closed_forms(clamped_targeted):
    # [TW] clamped square, a/t = 100: the finest mesh's deflection and largest von Mises
    # stress (edge middle, 6 |M| / t^2 sqrt(1 - nu + nu^2) with sigma_yy = nu sigma_xx) are
    # within the tolerance of the closed forms, and within the reported estimate (plus the
    # 3-digit reference's uncertainty, 0.5 % for the moment).
    ta, st, _ = clamped_targeted
    a, t, q = 1.0, 0.01, 1000.0
    D = MAT.E * t**3 / (12 * (1 - NU**2))
    w_ref = WC_CL * q * a**4 / D
    s_ref = 6 * ME_CL * q * a**2 / t**2 * np.sqrt(1 - NU + NU**2)
    assert ta.tol_met and len(ta.rows) >= 3
    est = ta.estimates
    w_err = abs(ta.result.max_displacement / w_ref - 1)
    s_err = abs(ta.rows[-1]["max_von_mises_pa"] / s_ref - 1)
    assert w_err < 0.02 and s_err < 0.02
    # Mindlin's shear deflection adds about 0.021051 (t/a)^2 q a^4 / D (the simply supported
    # plate's shear term, navier_mindlin_ss; for the clamped plate an approximation): +0.166 %
    # of [TW]'s Kirchhoff value at a/t = 100; measured +0.165 % with an estimate of 0.04 %
    w_mindlin = (WC_CL + 0.021051 * (t / a) ** 2) * q * a**4 / D
    assert abs(ta.result.max_displacement / w_mindlin - 1) <= est["max_displacement"].gci + 5e-4
    assert s_err <= est["max_von_mises"].gci + 5e-3
    # the estimate is not wildly pessimistic either
    assert est["max_displacement"].gci < 0.02 and est["max_von_mises"].gci < 0.02
    assert ta.chosen["model"] == "shell" and ta.chosen["refinement"] == "adaptive"
    # rows carry the timings and the quantities of every mesh; sizes shrink by the ratio
    r = ta.rows
    for k in ("dofs", "mesh_s", "assemble_s", "solve_s", "total_s", "max_displacement_m", "max_von_mises_pa"):
        assert all(k in row for row in r)
    ratio = ta.chosen["ratio"]
    assert ratio == pytest.approx(np.sqrt(2.0))
    assert [row["mesh_size_m"] for row in r] == pytest.approx([0.125 * ratio**-i for i in range(len(r))])
    # about ratio^2 = 2 times the elements per level (1.5 ... 3: gmsh's meshes differ)
    assert all(1.5 * r[i]["dofs"] < r[i + 1]["dofs"] < 3 * r[i]["dofs"] for i in range(len(r) - 1))
    # JSON-ready summary with the documented keys
    s = json.loads(json.dumps(ta.summary()))
    e = s["error_estimate"]
    for k in ("max_displacement_rel", "max_von_mises_rel", "observed_order", "gci", "extrapolated", "excluded"):
        assert k in e
    assert s["chosen"]["mesh_size_m"] == r[-1]["mesh_size_m"]


def test_adaptive_refines_where_the_stress_is(clamped_targeted):
    # The clamped plate's largest stresses are at the middles of the edges: the graded field
    # puts its fine seeds (below half the background size) near the edges, and asks for
    # smaller elements at the edge middles than at the centre (where the field has the
    # background size).
    ta, st, _ = clamped_targeted
    fld = ta.size_field
    assert fld is not None and len(fld.seeds)
    x, y = fld.seeds[:, 0], fld.seeds[:, 1]
    d_edge = np.minimum(np.minimum(x, 1 - x), np.minimum(y, 1 - y))
    fine = fld.sizes < 0.5 * fld.h_max
    assert np.any(fine) and np.all(d_edge[fine] < 0.3)
    mids = np.array([[0.5, 0, 0], [1, 0.5, 0], [0.5, 1, 0], [0, 0.5, 0]])
    assert fld(mids).mean() < 0.95 * fld.h_max
    assert fld([[0.5, 0.5, 0.0]])[0] == fld.h_max
    res = ta.result
    X = res.points[res.cells["quad"]]
    c = X.mean(axis=1)
    area = 0.5 * np.linalg.norm(np.cross(X[:, 2] - X[:, 0], X[:, 3] - X[:, 1]), axis=1)
    centre = np.linalg.norm(c - [0.5, 0.5, 0.0], axis=1) < 0.1
    h_final = ta.chosen["mesh_size_m"]
    # (gmsh interpolates the sizes of the boundary points across a face, and the seeds at the
    # edge middles, where the second adaptive pass asks for elements of a few thicknesses,
    # reach the centre of this one-face plate that way: measured 0.27 h there; 0.52 h with one
    # pass and balls at the clamped corners, which are mild and get none now)
    assert 0.2 * h_final < np.sqrt(area[centre]).mean() < 1.25 * h_final


def _clamped_plate(t=0.01):
    """The unit square of thickness t, clamped on its boundary, under 1 kPa."""
    mesh = square()
    st = Structure.panels(mesh, thickness=t, material=MAT)
    return st, [parse_support(mesh, "boundary:clamped")], Loads(self_weight=False, pressure=1000.0)


def test_targeted_failure_modes_and_input_errors():
    st, sup, load = _clamped_plate()
    # (tol below the shell's model error (t/a)^2 = 1e-4 would pick the solid: ask for the shell)
    # the verdict names the quantities, their estimates against the tolerance, how many meshes
    # and what kind of estimate; the advice fits the scene (stopped by the budget: raise it;
    # clamped line supports: no advice to clamp them)
    with pytest.raises(ConvergenceError, match=r"accuracy not met: 3 meshes: max_displacement .* > 0.0001 % "
                                               r"\(3-mesh GCI, safety factor 1.25\)"):
        targeted_analysis(st, sup, load, tol=1e-6, model="shell", max_dofs=3000, on_fail="raise")
    with pytest.warns(ConvergenceWarning, match="not met") as rec:
        ta = targeted_analysis(st, sup, load, tol=1e-6, model="shell", max_dofs=3000, refine="uniform")
    msg = str(rec[0].message)
    assert "raise max_dofs" in msg and "clamped" not in msg
    assert ta.tol_met is False and ta.verdict == "not met" and ta.notes
    assert ta.error_estimate()["verdict"] == "not met" and ta.error_estimate()["meshes"] == len(ta.rows)
    for kw, word in (({"tol": 0.0}, "tol"), ({"tol": 1.5}, "tol"), ({"tol": "x"}, "tol"),
                     ({"tol": 0.01, "stress_tol": 0.0}, "stress_tol"), ({"tol": 0.01, "stress_tol": "x"}, "stress_tol"),
                     ({"tol": 0.01, "ratio": 1.1}, "ratio"), ({"tol": 0.01, "refine": "magic"}, "refine"),
                     ({"tol": 0.01, "model": "solid", "refine": "adaptive"}, "adaptive"),
                     ({"tol": 0.01, "quantities_wanted": ("mass",)}, "quantities"),
                     ({"tol": 0.01, "on_fail": "ignore"}, "on_fail")):
        with pytest.raises(InputError, match=word):
            targeted_analysis(st, sup, load, **kw)
    with pytest.raises(InputError, match="no supports"):
        targeted_analysis(st, [], load, tol=0.01)


def test_stress_tol_is_a_separate_target():
    # The clamped plate's displacement meets a 5 % target on uniform meshes, while a
    # stress target of 1e-6 cannot be met within 40k DOFs: the failure names the stress and
    # its own tolerance, and the estimate records both tolerances.
    st, sup, load = _clamped_plate()
    with pytest.warns(ConvergenceWarning, match=r"max_von_mises \S+ % > 0.0001 %"):
        ta = targeted_analysis(st, sup, load, tol=0.05, stress_tol=1e-6, model="shell", refine="uniform",
                               max_dofs=40_000)
    assert len(ta.rows) >= 3
    assert not ta.tol_met
    assert ta.estimates["max_displacement"].gci <= 0.05 and ta.estimates["max_von_mises"].gci > 1e-6
    assert ta.error_estimate()["tols"] == {"max_displacement": 0.05, "max_von_mises": 1e-6}
    # the default: the stress shares the displacement's tolerance
    both = targeted_analysis(st, sup, load, tol=0.05, model="shell")
    assert both.tol_met and both.tols == {"max_displacement": 0.05, "max_von_mises": 0.05}


def test_point_supports_make_the_displacement_diverge_clearly():
    # A plate held at four points (Reissner-Mindlin: the displacement next to a point force
    # grows like log(1/r)): the displacement creeps by a constant step per halving, the
    # estimate says 'divergent' with an explanation, and the excluded stress still converges.
    mesh = square()
    st = Structure.panels(mesh, thickness=0.02, material=MAT)
    sup = [parse_support(mesh, "0,1,2,3:pinned"), parse_support(mesh, "0:ux,uy"), parse_support(mesh, "1:uy")]
    with pytest.warns(ConvergenceWarning):
        ta = targeted_analysis(st, sup, Loads(self_weight=False, pressure=1000.0), tol=1e-4, model="shell",
                               max_dofs=40_000, refine="uniform", mesh_size=0.1)
    e = ta.estimates["max_displacement"]
    v = np.array(e.values)
    steps = np.diff(v)
    assert np.all(steps > 0) and steps[-1] > 0.5 * steps[-2]  # no geometric decay
    assert any("point supports" in n for n in ta.notes)


def test_global_check_meshes_the_panels_without_holes(clamped_targeted):
    # Only what the scene needs: the global model meshes the panel outlines (fastener holes
    # of a few mm are below its resolution and left to a joint sub-model): element areas
    # add up to the outline area exactly.
    ta, st, _ = clamped_targeted
    res = ta.result
    X = res.points[res.cells["quad"]]
    area = 0.5 * np.linalg.norm(np.cross(X[:, 2] - X[:, 0], X[:, 3] - X[:, 1]), axis=1)
    assert area.sum() == pytest.approx(st.mesh.face_areas.sum(), rel=1e-12)


# ---------------------------------------------------------------------- CLI and plots
def test_cli_tol_writes_the_estimate(tmp_path, capsys):
    from hexfem.net.io import write_obj
    from pipeline.cli import main

    obj = tmp_path / "plate.obj"
    write_obj(obj, square())
    out = tmp_path / "res"
    rc = main(["analyze", str(obj), "-o", str(out), "--thickness", "0.01", "--supports", "boundary:clamped",
               "--load", "pressure:1000", "--tol", "0.05", "--quiet"])
    assert rc == 0
    d = json.loads((out / "results.json").read_text())
    e = d["error_estimate"]
    assert e["tol"] == 0.05 and e["tol_met"] is True
    assert e["max_displacement_rel"] <= 0.05 and e["max_von_mises_rel"] <= 0.05
    assert set(e["observed_order"]) == {"max_displacement", "max_von_mises"}
    assert d["chosen"]["model"] == "shell" and d["chosen"]["mesh_size_m"] == d["mesh_size_m"]
    assert len(d["sequence"]) >= 3 and d["sequence"][-1]["dofs"] == d["dofs"]
    assert d["options"]["tol"] == 0.05
    assert e["tols"] == {"max_displacement": 0.05, "max_von_mises": 0.05}
    capsys.readouterr()
    for argv, word in ((["--model", "auto", "--mesh-size", "0.2"], "--tol"), (["--tol", "1.5"], "below 1"),
                       (["--mesh-size", "0.2", "--stress-tol", "0.1"], "--stress-tol"),
                       (["--tol", "0.05", "--stress-tol", "2"], "--stress-tol"),
                       (["--tol", "0.01", "--model", "solid", "--order", "1"], "order 2"),
                       (["--tol", "-1"], "--tol")):
        try:
            rc = main(["analyze", str(obj), "-o", str(tmp_path / "bad"), *argv])
        except SystemExit as exc:  # argparse
            rc = exc.code
        assert rc == 2
        assert not (tmp_path / "bad").exists()
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and word in err[0]


def test_pareto_front_and_plots(tmp_path):
    cost = [1, 2, 3, 4, 2.5]
    err = [0.5, 0.1, 0.2, 0.01, 0.1]
    # (3, 0.2) is beaten by (2, 0.1); (2.5, 0.1) by (2, 0.1)
    assert pareto_front(cost, err).tolist() == [True, True, False, True, False]
    rows = [{"series": s, "time_s": c, "dofs": 100 * c, "error": e}
            for s, c, e in zip("aabbb", cost, err)]
    p = plot_speed_error(rows, tmp_path / "se.png", chosen={"time_s": 2, "dofs": 200, "error": 0.1}, tol=0.05,
                         title="t")
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    p2 = plot_sequence([{"h_m": 0.1, "max_displacement_m": 1.0, "max_von_mises_pa": 2.0},
                        {"h_m": 0.05, "max_displacement_m": 1.1, "max_von_mises_pa": 2.1}], tmp_path / "seq.png",
                       extrapolated={"max_displacement_m": 1.12})
    assert p2.read_bytes()[:4] == b"\x89PNG"
    # the error band: the finest value +- 5 % shaded (tab:blue at alpha 0.12 over white)
    p3 = plot_sequence([{"h_m": 0.1, "max_displacement_m": 1.0, "max_von_mises_pa": 2.0},
                        {"h_m": 0.05, "max_displacement_m": 1.1, "max_von_mises_pa": 2.1}], tmp_path / "band.png",
                       bands={"max_von_mises_pa": 0.05, "max_displacement_m": float("inf")})
    from PIL import Image

    def shaded(path):
        a = np.asarray(Image.open(path).convert("RGB"), dtype=float)
        return int((np.abs(a - [226, 236, 245]).max(axis=2) < 8).sum())

    assert shaded(p3) > 20_000 and shaded(p2) < 1_000  # (the line's anti-aliasing: ~150)
    with pytest.raises(InputError, match="error"):
        plot_speed_error([{"series": "a", "time_s": 1, "dofs": 1}], tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


# ---------------------------------------------------------------------- joint sub-model
def _flat_net_and_field(eps, nu, *, thickness):
    """A flat hexagon_net(9), one of its joints, and a global 'shell' result carrying the
    uniaxial stress field u = (eps x, -nu eps y, 0), theta = 0 (sigma_xx = E eps)."""
    from hexfem.fem.results import FemResult
    from hexfem.net.grid import hexagon_net

    net = hexagon_net(9, side=4.5)
    m = net.mesh
    count = np.bincount(m.face_indices, minlength=m.n_vertices)
    v = int(np.flatnonzero(count == 3)[0])
    mat = Material("steel", 200e9, nu, 7800.0, 250e6)
    st = Structure.panels(m, thickness=thickness, material=mat)
    sm = mesh_parts(m, mesh_size=0.1)
    x = sm.nodes
    u = np.column_stack([eps * x[:, 0], -nu * eps * x[:, 1], np.zeros(len(x))])
    vm = np.full(len(x), mat.E * eps)
    res = FemResult("shell-mitc4", x, {"quad": sm.elements}, u, np.zeros_like(u), np.zeros(3), mat.E * eps, 0.0,
                    6 * len(x), len(sm.elements),
                    point_data={"rotation": np.zeros_like(u), "von_mises_top_pa": vm, "von_mises_bottom_pa": vm})
    return m, st, v, res, mat


def _face_containing(m, v, xy):
    from matplotlib.path import Path

    return next(f for f in range(m.n_faces)
                if v in m.faces[f] and Path(m.vertices[m.faces[f]][:, :2]).contains_point(xy))


def test_joint_submodel_reproduces_a_uniform_membrane_state():
    # Patch test of the displacement-driven sub-model: the global field is uniaxial stress
    # sigma = E eps; TetP2 represents it exactly, so away from the cut (where the shell
    # kinematics pin the through-thickness contraction) the solid's von Mises stress is
    # E eps to 0.5 %, and the cut reactions balance.
    from hexfem.fem.submodel import joint_submodel

    eps = 1e-4
    m, st, v, res, mat = _flat_net_and_field(eps, 0.3, thickness=0.01)
    j = joint_submodel(st, res, v, loads=Loads(self_weight=False))
    vm = j.result.point_data["von_mises_pa"]
    d = np.linalg.norm(j.result.points - m.vertices[v], axis=1)
    inner = d <= j.radius - j.band
    assert np.all(np.abs(vm[inner] / (mat.E * eps) - 1) < 5e-3)
    assert j.summary["equilibrium_error"] < 1e-9
    assert j.summary["holes"] == 0 and j.radius == pytest.approx(0.25)
    # the prescribed motion is the global field on the cut, through the whole thickness
    cut = j.result.point_data["prescribed"] > 0
    x = j.result.points[cut]
    assert np.allclose(j.result.displacement[cut, 0], eps * x[:, 0], atol=1e-12)
    for kw, word in (({"radius": 0.45}, "too large"), ({"holes": {"center": [[0, 0, 0]]}}, "holes must have"),
                     ({"band": 1.0}, "band"), ({"radius": -1.0}, "radius")):
        with pytest.raises(InputError, match=word):
            joint_submodel(st, res, v, loads=Loads(self_weight=False), **kw)
    with pytest.raises(InputError, match="vertex"):
        joint_submodel(st, res, m.n_vertices)


def test_joint_submodel_with_a_bolt_hole_kirsch():
    # Only what the scene needs: the joint check models the bolt hole the global check leaves
    # out. A thin plate (t = 2 mm, hole d = 20 mm, 0.12 m from the cut) under uniaxial
    # stress: Kirsch's sigma_theta = 3 sigma at the hole edge (infinite plate; the cut at
    # 6 radii perturbs it by about (r/R)^2 ~ 3 %), within 6 %; the hole removes its area.
    from hexfem.fem.submodel import joint_submodel

    eps = 1e-4
    m, st, v, res, mat = _flat_net_and_field(eps, 0.3, thickness=0.002)
    c = m.vertices[v] + np.array([0.09, 0.03, 0.0])
    holes = {"center": c[None, :], "diameter": np.array([0.02]), "part": np.array([_face_containing(m, v, c[:2])])}
    j = joint_submodel(st, res, v, loads=Loads(self_weight=False), holes=holes, mesh_size=0.02)
    assert j.summary["holes"] == 1
    scf = j.summary["max_von_mises_at_holes_pa"][0] / (mat.E * eps)
    assert scf == pytest.approx(3.0, rel=0.06)
    assert j.summary["max_von_mises_pa"] == pytest.approx(j.summary["max_von_mises_at_holes_pa"][0])
    # mid-surface area of the pieces: the sectors minus the hole
    tets = j.result.cells["tetra10"][:, :4]
    P = j.result.points
    vol = np.abs(np.einsum("ij,ij->i", np.cross(P[tets[:, 1]] - P[tets[:, 0]], P[tets[:, 2]] - P[tets[:, 0]]),
                           P[tets[:, 3]] - P[tets[:, 0]])).sum() / 6
    sectors = np.pi * j.radius**2  # three 120-degree sectors make the disc (polygonal arcs: -0.34 %)
    assert vol == pytest.approx((sectors - np.pi * 0.01**2) * 0.002, rel=5e-3)
    # a hole outside the region or in the band along the cut is left out (with a count)
    far = {"center": (m.vertices[v] + [0.24, 0.0, 0.0])[None], "diameter": [0.02], "part": holes["part"]}
    j2 = joint_submodel(st, res, v, loads=Loads(self_weight=False), holes=far, mesh_size=0.05)
    assert j2.summary["holes"] == 0


def test_joint_submodel_of_a_dome_joint_matches_the_shell():
    # The critical joint of a small pavilion dome (the interior vertex with the largest shell
    # stress): the sub-model driven by the shell carries its own weight to the cut in
    # equilibrium, and its mid-surface displacement inside agrees with the shell's to 1 % of
    # the largest (the same structure, refined locally in 3-D).
    from hexfem.fem.submodel import critical_joint, joint_submodel, shell_field_at
    from hexfem.materials import get_material

    net, mesh = planar_dome(9, side=4.5, rise=0.8)
    st = Structure.panels(mesh, thickness=0.012, material=get_material("plywood"))
    sup = [parse_support(mesh, "corner-edges:clamped", corners=net.corner_vertices)]
    g = solve_shell(st, sup, Loads(), mesh_size=0.05)
    v = critical_joint(st, g)
    assert np.bincount(mesh.face_indices)[v] == 3
    j = joint_submodel(st, g, v)
    assert j.summary["equilibrium_error"] < 1e-9
    res = j.result
    d = np.linalg.norm(res.points - mesh.vertices[v], axis=1)
    # mid-surface nodes (the midpoints of the through-thickness edges) away from the cut
    sel = np.flatnonzero((d < j.radius - j.band) & (np.abs(res.point_data["zeta"]) < 1e-12))
    assert sel.size > 50
    u_shell, _ = shell_field_at(g, res.points[sel])
    scale = np.linalg.norm(u_shell, axis=1).max()
    assert np.all(np.linalg.norm(res.displacement[sel] - u_shell, axis=1) < 0.01 * scale)
    # no holes here: the sub-model is the shell's own structure in 3-D, so its largest stress
    # agrees with the shell's in the same region to the two meshes' discretisation (measured
    # +2.8 %; a wrong cut, load or material would be off by tens of percent)
    assert j.summary["stress_ratio_to_global"] == pytest.approx(1.0, abs=0.10)
    assert j.summary["dofs"] < 60_000


def test_pinned_line_supports_carry_concentrated_end_reactions():
    # Why the notes ask to clamp line supports: on a dome standing on its three corner edges,
    # the end node of a pinned edge carries about 6 % of the corner's reaction on every mesh
    # (a concentrated force, as at a point support), while a clamped edge's end share keeps
    # shrinking with the mesh (an integrable singularity).
    net, mesh = planar_dome(6, rise=1.5)
    st = Structure.panels(mesh, thickness=0.012, material=MAT)
    share = {}
    for dofs in ("pinned", "clamped"):
        sup = parse_support(mesh, f"corner-edges:{dofs}", corners=net.corner_vertices)
        a, b = sup.segments[0]
        for h in (0.05, 0.025):
            res = solve_shell(st, [sup], Loads(), mesh_size=h)
            on = np.flatnonzero(np.linalg.norm(np.cross(res.points - a, b - a), axis=1) < 1e-9)
            on = on[np.argsort((res.points[on] - a) @ (b - a))]
            R = np.linalg.norm(res.reactions[on], axis=1)
            share[dofs, h] = R[0] / np.linalg.norm(res.reactions[on].sum(axis=0))
    assert share["pinned", 0.05] > 0.05 and share["pinned", 0.025] > 0.05
    assert share["pinned", 0.025] > 0.85 * share["pinned", 0.05]
    assert share["clamped", 0.025] < 0.85 * share["clamped", 0.05]
    s = singular_set(st, [parse_support(mesh, "corner-edges:pinned", corners=net.corner_vertices)], Loads())
    assert (s.kinds == "support-end").sum() == 6


def test_excluded_stress_is_sampled_on_the_rim():
    # A radial field sigma = 1/r around a point load at the centre of the unit square,
    # excluded radius R = 0.1: the largest stress outside the disc is 1/R = 10, on its rim.
    # The quantity takes the nodal field where element edges cross the rim (the finite
    # element interpolant there): on 16 x 16 quads (h = 0.0625, the nearest nodes outside at
    # r = 0.125 carry only 8) linear interpolation of the convex 1/r overestimates it by
    # 12 % (conservative), on 64 x 64 by under 2 %.
    from hexfem.fem.results import FemResult

    mesh = square()
    st = Structure.panels(mesh, thickness=0.01, material=MAT)
    s = singular_set(st, [parse_support(mesh, "boundary:clamped")],
                     Loads(point_loads=np.array([[0.5, 0.5, 0, 0, 0, -1.0]])), radius=0.1)
    out = {}
    for n in (16, 64):
        sm = structured_square(1.0, n)
        r = np.linalg.norm(sm.nodes - [0.5, 0.5, 0.0], axis=1)
        vm = 1.0 / np.maximum(r, 1e-3)
        res = FemResult("shell-mitc4", sm.nodes, {"quad": sm.elements}, np.zeros((len(r), 3)),
                        np.zeros((len(r), 3)), np.zeros(3), float(vm.max()), 0.0, 0, 0,
                        point_data={"von_mises_top_pa": vm, "von_mises_bottom_pa": 0.5 * vm})
        out[n] = quantities(res, s)
        assert np.linalg.norm(np.array(out[n]["max_von_mises_at"]) - [0.5, 0.5, 0]) == pytest.approx(0.1)
        assert out[n]["max_von_mises_all"] == pytest.approx(1000.0)
    assert 10.0 <= out[16]["max_von_mises"] <= 11.3
    assert out[64]["max_von_mises"] == pytest.approx(10.0, rel=0.02)


# ---------------------------------------------------------------------- reflex corners
# The L-shaped part [0, 2]^2 minus [1, 2]^2: interior angle 270 degrees at (1, 1).
L_VERTS = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0.0]])


def _l_with_notch_filled(lift):
    # the notch filled by two triangles meeting at (2, 2, lift): (1, 1) becomes an interior
    # vertex; lift 0 makes one flat plate (no corner there), lift > 0 folds the triangles
    from hexfem.net.polymesh import PolyMesh

    v = np.vstack([L_VERTS, [[2, 2, lift]]])
    return PolyMesh.from_faces(v, [[0, 1, 2, 3, 4, 5], [3, 2, 6], [3, 6, 4]])


def test_reflex_corners_are_singular_points():
    # Williams (1952): a plate wedge of opening above pi has singular stresses, r^(lambda - 1)
    # with lambda < 1, also when its edges are held by other plates along folds. The reflex
    # corner of the L-shaped part is a singular point whether it lies on the boundary (one
    # part) or is an interior vertex where folded parts join it; where the joining parts are
    # coplanar the material is continuous and the vertex is not singular.
    from hexfem.net.polymesh import PolyMesh

    one = PolyMesh.from_faces(L_VERTS, [[0, 1, 2, 3, 4, 5]])
    st = Structure.panels(one, thickness=0.01, material=MAT)
    s = singular_set(st, [parse_support(one, "x=0:clamped")], Loads())
    # (the boundary-angle test sums unsigned corner angles, 90 degrees here: only the
    # in-plane reflex test sees this corner)
    assert s.kinds[np.all(np.isclose(s.points, [1, 1, 0]), axis=1)].tolist() == ["reflex-corner"]
    folded = _l_with_notch_filled(0.3)
    st = Structure.panels(folded, thickness=0.01, material=MAT)
    s = singular_set(st, [parse_support(folded, "x=0:clamped")], Loads())
    at = np.all(np.isclose(s.points, [1, 1, 0]), axis=1)
    assert 3 not in folded.boundary_vertices and s.kinds[at].tolist() == ["reflex-corner"]
    assert (s.kinds == "reflex-corner").sum() == 1
    assert "reflex-corner" in s.summary()["kinds"]
    flat = _l_with_notch_filled(0.0)
    st = Structure.panels(flat, thickness=0.01, material=MAT)
    s = singular_set(st, [parse_support(flat, "x=0:clamped")], Loads())
    assert not np.any(np.all(np.isclose(s.points, [1, 1, 0]), axis=1))
    # convex planar hexagons: no reflex corner
    net, dome = planar_dome(6)
    s = singular_set(Structure.panels(dome, thickness=0.01, material=MAT),
                     [parse_support(dome, "corner-edges:clamped", corners=net.corner_vertices)], Loads())
    assert not np.any(s.kinds == "reflex-corner")


def _l_surface(n):
    # structured quads of size 1/n on the L-shaped part (the square [0, 2]^2 minus a quadrant)
    from hexfem.fem.meshing import SurfaceMesh

    sq = structured_square(2.0, 2 * n)
    c = sq.nodes[sq.elements].mean(axis=1)
    el = sq.elements[~((c[:, 0] > 1) & (c[:, 1] > 1))]
    used = np.unique(el)
    new = np.full(len(sq.nodes), -1)
    new[used] = np.arange(len(used))
    nodes = sq.nodes[used]
    vn = np.array([np.flatnonzero(np.all(np.isclose(nodes, v), axis=1))[0] for v in L_VERTS])
    return SurfaceMesh(nodes, new[el], np.zeros(len(el), dtype=np.int64), "quad", vn, 1.0 / n)


def test_l_plate_stress_converges_outside_the_reflex_corner_only():
    # Simply supported L-shaped plate under uniform pressure, meshes h = 1/8, 1/16, 1/32.
    # Williams (1952): at the 270-degree corner of simply supported edges the moments grow
    # like r^(pi/alpha - 1) = r^(-1/3), so the largest stress on a mesh grows without bound
    # (at least 2^(1/3) = 1.26 per halving; measured 2.07 and 1.75 with the Reissner-Mindlin
    # boundary layer), while outside the disc of radius 0.25 it converges: GCI 2.4 % measured,
    # asserted below 4 %.
    from hexfem.net.polymesh import PolyMesh

    one = PolyMesh.from_faces(L_VERTS, [[0, 1, 2, 3, 4, 5]])
    st = Structure.panels(one, thickness=0.01, material=MAT)
    sup = [parse_support(one, "boundary:pinned")]
    load = Loads(self_weight=False, pressure=1000.0)
    s = singular_set(st, sup, load, radius=0.25)
    assert np.any(np.all(np.isclose(s.points, [1, 1, 0]), axis=1))
    q = [quantities(solve_shell(st, sup, load, surface=_l_surface(n)), s) for n in (8, 16, 32)]
    every = [x["max_von_mises_all"] for x in q]
    assert every[1] / every[0] > 1.26 and every[2] / every[1] > 1.26
    e = grid_convergence([1 / 8, 1 / 16, 1 / 32], [x["max_von_mises"] for x in q], theoretical_order=2.0)
    assert e.behaviour == "monotone" and e.gci < 0.04
    assert all(np.linalg.norm(np.array(x["max_von_mises_at"]) - [1, 1, 0]) >= 0.25 - 1e-9 for x in q)


def test_rim_stress_converges_once_the_coarsest_mesh_resolves_the_rim():
    # The largest stress outside small discs (R = 1/16) around the singular points of the
    # simply supported L-plate (its reflex corner and the corners of its supported edges)
    # lies on a rim: the stress at a fixed distance from a
    # singularity, which converges once the mesh resolves that distance (interior estimates,
    # Nitsche & Schatz 1974). Meshes h = 1/8, 1/16, 1/32, 1/64 have elements of 2, 1, 1/2,
    # 1/4 R across the rim (rim_h, the structured size 1/n): the estimate from the three
    # coarsest (whose coarsest does not resolve the rim) is far from converged (GCI 29 %
    # measured), on the three finest (every rim element <= R) the differences shrink 17-fold
    # (monotone; the first of them, with rim elements of R, is still 22 % off: an observed
    # order of 4 above the element's 2, so its GCI is the data range, 28 %, see
    # test_a_last_step_that_collapses_is_bounded_by_the_data_range).
    from hexfem.fem.accuracy import SingularSet
    from hexfem.net.polymesh import PolyMesh

    one = PolyMesh.from_faces(L_VERTS, [[0, 1, 2, 3, 4, 5]])
    st = Structure.panels(one, thickness=0.01, material=MAT)
    sup = [parse_support(one, "boundary:pinned")]
    load = Loads(self_weight=False, pressure=1000.0)
    s0 = singular_set(st, sup, load)
    R = 1.0 / 16.0
    s = SingularSet(s0.points, s0.kinds, R)
    ns = (8, 16, 32, 64)
    q = [quantities(solve_shell(st, sup, load, surface=_l_surface(n)), s) for n in ns]
    assert [x["rim_h"] for x in q] == pytest.approx([1.0 / n for n in ns], rel=1e-9)
    # on a rim where the mesh resolves it (to 2 %: the rim point is interpolated linearly on
    # an edge, a chord of the circle), at the nearest node 2 R out on the coarsest mesh
    assert all(s.distance(x["max_von_mises_at"])[0] == pytest.approx(R, rel=0.02) for x in q[1:])
    assert s.distance(q[0]["max_von_mises_at"])[0] == pytest.approx(2 * R)
    h = [1.0 / n for n in ns]
    v = [x["max_von_mises"] for x in q]
    coarse = grid_convergence(h[:3], v[:3], theoretical_order=2.0)
    fine = grid_convergence(h[1:], v[1:], theoretical_order=2.0)
    assert coarse.gci > 0.1
    assert fine.behaviour == "monotone" and abs(v[3] - v[2]) < 0.1 * abs(v[2] - v[1])
    assert fine.gci == pytest.approx(1.25 * (max(v[1:]) - min(v[1:])) / v[3], rel=1e-12)
    # a targeted sequence estimates the stress from the rim-resolved meshes only (rim_h <= R/2:
    # the two finest here; two meshes: safety factor 3), the displacement from every mesh
    rows = [{"level": k, "h_m": hk, "rim_h_m": x["rim_h"], "max_displacement_m": 1.0 + hk**2,
             "max_von_mises_pa": x["max_von_mises"]} for k, (hk, x) in enumerate(zip(h, q))]
    assert [r["level"] for r in rim_resolved(rows, s)] == [2, 3]
    est = sequence_estimates(rows, {"max_displacement": 2.0, "max_von_mises": 2.0}, s)
    assert est["max_von_mises"].values == pytest.approx(v[2:])
    two = grid_convergence(h[2:], v[2:], theoretical_order=2.0)
    assert est["max_von_mises"].gci == pytest.approx(two.gci, rel=1e-12) and two.safety == 3.0
    assert len(est["max_displacement"].values) == 4
    # no mesh resolves the rims yet: no stress estimate (a single mesh, infinite GCI)
    none = sequence_estimates(rows[:1], {"max_displacement": 2.0, "max_von_mises": 2.0}, s)
    assert none["max_von_mises"].behaviour == "single" and none["max_von_mises"].gci == float("inf")
    assert abs(v[3] / v[2] - 1) < 0.2 * abs(v[2] / v[1] - 1)


def test_size_field_resolves_the_rims_from_the_first_mesh():
    # refinement_field (rim = 1/4): throughout a ball of 1.25 R around every singular point
    # the field asks for elements of R / 4 on the first mesh (scale 1) and R / (4 r^k) on
    # mesh k (its rim and the patches next to it resolved), and no finer (the disc's interior
    # is excluded from the stress); outside the ball the size grows by the gradation.
    from hexfem.fem.adapt import refinement_field

    mesh = square()
    st = Structure.panels(mesh, thickness=0.01, material=MAT)
    sup = [parse_support(mesh, "x=0:clamped")]
    load = Loads(self_weight=False, pressure=1000.0)
    s = singular_set(st, sup, load, radius=0.05)
    res = solve_shell(st, sup, load, mesh_size=0.125)
    q = quantities(res, s)
    f = refinement_field(res, tol=0.02, stress=q["max_von_mises"], singular_points=s.points, radius=s.radius,
                         h_max=0.125, gradation=0.4)
    ang = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang), 0 * ang], axis=1) * s.radius
    for k in range(3):
        fk = f.scaled(2.0**-k)
        for p in s.points:
            for rho in (0.0, 0.5, 1.0, 1.25):
                assert np.all(fk(p + rho * ring) <= 0.25 * s.radius * 2.0**-k * (1 + 1e-9))
            assert np.all(fk(p + 1.5 * ring) <= (0.25 + 0.4 * 0.25) * s.radius * 2.0**-k * (1 + 1e-9))
    assert f(s.points).min() == pytest.approx(0.25 * s.radius)
