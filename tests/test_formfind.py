"""Form finding validated against catenaries, parabolas, force density, symmetry and each other."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import brentq

from hexfem import ConvergenceError, InputError, PolyMesh, hexagon_net
from hexfem.errors import ConvergenceWarning, GeometryWarning
from hexfem.formfinding import form_find, lumped_masses, negative_modes, solve_equilibrium
from hexfem.formfinding.springs import (
    make_springs,
    spring_energy,
    springs_from_mesh,
    stiffness_matrix,
)


# ---------------------------------------------------------------------- chains
def chain(n, *, span=1.0, length=1.2, w=1.0, ea=1e4, rest=True):
    """n springs between supports at x = 0 and x = span; weight w per unstretched metre.

    Each spring is a bar of axial stiffness EA and unstretched length l = length / n:
    K = EA / l. The n - 1 inner particles each carry w l (the lumped weight).
    """
    ell = length / n
    pairs = np.column_stack([np.arange(n), np.arange(1, n + 1)])
    springs = make_springs(pairs, n_vertices=n + 1, stiffness=ea / ell,
                           rest_length=ell if rest else 0.0)
    x0 = np.zeros((n + 1, 3))
    x0[:, 0] = np.linspace(0.0, span, n + 1)
    loads = np.zeros((n + 1, 3))
    loads[1:-1, 2] = -w * ell
    return x0, springs, loads, [0, n]


def elastic_catenary(s, *, span=1.0, length=1.2, w=1.0, ea=1e4):
    """Irvine's elastic catenary between level supports, by unstretched arc length s.

    Irvine, Cable Structures (1981), ch. 1: with horizontal tension H and the vertical
    reaction V = w L0 / 2, T(s) = sqrt(H^2 + (V - w s)^2), dx/ds = H/T + H/EA and
    dz/ds = -(V - w s)/T - (V - w s)/EA; H from x(L0) = span.
    """
    v = w * length / 2

    def x_end(h):
        return h * length / ea + 2 * h / w * np.arcsinh(w * length / (2 * h)) - span

    h = brentq(x_end, 1e-8, 1e4, xtol=1e-15, rtol=1e-15)
    x = h * s / ea + h / w * (np.arcsinh(v / h) - np.arcsinh((v - w * s) / h))
    z = -(np.hypot(h, v) - np.hypot(h, v - w * s)) / w - (v * s - w * s**2 / 2) / ea
    return x, z


def discrete_chain_exact(n, *, span=1.0, length=1.2, w=1.0, ea=1e4):
    """The exact equilibrium of the lumped elastic chain (statics of a funicular polygon).

    Segment k carries the vertical force V_k = V_0 - k w l (V_0 = (n - 1) w l / 2 by
    symmetry) and the constant horizontal force H; its tension T_k = sqrt(H^2 + V_k^2)
    stretches it to l_k = l + T_k l / EA. H solves sum l_k H / T_k = span.
    """
    ell = length / n
    vk = (n - 1) * w * ell / 2 - np.arange(n) * w * ell

    def seg(h):
        t = np.hypot(h, vk)
        lk = ell + t * ell / ea
        return lk * h / t, -lk * vk / t

    h = brentq(lambda h: seg(h)[0].sum() - span, 1e-8, 1e4, xtol=1e-15, rtol=1e-15)
    dx, dz = seg(h)
    return np.concatenate([[0], np.cumsum(dx)]), np.concatenate([[0], np.cumsum(dz)])


def test_chain_equals_the_exact_funicular_polygon():
    x0, springs, loads, fixed = chain(16)
    eq = solve_equilibrium(x0, springs, loads, fixed)
    x, z = discrete_chain_exact(16)
    assert eq.converged and eq.residual_rel <= max(eq.tol, eq.residual_floor)
    np.testing.assert_allclose(eq.positions[:, 0], x, atol=1e-9)
    np.testing.assert_allclose(eq.positions[:, 2], z, atol=1e-9)
    np.testing.assert_allclose(eq.positions[:, 1], 0.0, atol=1e-12)


def test_chain_converges_to_the_catenary_at_second_order():
    """Lumping the weight at the particles is a second-order quadrature: error ~ n^-2."""
    ns = [8, 16, 32, 64]
    errors = []
    for n in ns:
        x0, springs, loads, fixed = chain(n)
        eq = solve_equilibrium(x0, springs, loads, fixed)
        xc, zc = elastic_catenary(np.arange(n + 1) * 1.2 / n)
        errors.append(np.hypot(eq.positions[:, 0] - xc, eq.positions[:, 2] - zc).max())
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((rates > 1.9) & (rates < 2.1)), rates
    assert errors[-1] < 5e-5  # 3.7e-5 m of a 1 m span with 64 particles


@pytest.mark.parametrize("n", [4, 16, 64])
def test_load_uniform_along_the_span_gives_the_parabola(n):
    """Linear springs (rest length 0) keep equal horizontal spacing S/n, so equal particle
    weights P are a load uniform along the span, w = P n / S; with H = K S / n the nodes lie
    on z = -w x (S - x) / (2 H) exactly, for every n."""
    span, k, p = 2.0, 50.0, 0.3
    pairs = np.column_stack([np.arange(n), np.arange(1, n + 1)])
    springs = make_springs(pairs, n_vertices=n + 1, stiffness=k, rest_length=0.0)
    x0 = np.zeros((n + 1, 3))
    x0[:, 0] = np.linspace(0, span, n + 1)
    x0[1:-1, 2] = 0.1  # any start: the problem is linear
    loads = np.zeros((n + 1, 3))
    loads[1:-1, 2] = -p
    eq = solve_equilibrium(x0, springs, loads, [0, n])
    x = eq.positions[:, 0]
    w, h = p * n / span, k * span / n
    np.testing.assert_allclose(x, np.linspace(0, span, n + 1), atol=1e-12)
    np.testing.assert_allclose(eq.positions[:, 2], -w * x * (span - x) / (2 * h), atol=1e-12)
    assert eq.iterations == 1


# ---------------------------------------------------------------------- force density
def force_density_solve(mesh, q, fixed, loads):
    """Schek's force density method: D = C^T Q C, D_ff x_f = p_f - D_fs x_s (per axis)."""
    c = mesh.incidence
    d = (c.T @ sp.diags(q) @ c).tocsr()
    free = np.setdiff1d(np.arange(mesh.n_vertices), fixed)
    x = mesh.vertices.copy()
    rhs = loads[free] - d[free][:, fixed] @ x[fixed]
    x[free] = spla.spsolve(d[free][:, free].tocsc(), rhs)
    return x


def test_zero_rest_length_stretch_springs_are_the_force_density_method():
    mesh = hexagon_net(18).mesh
    rng = np.random.default_rng(3)
    q = rng.uniform(500.0, 2000.0, mesh.n_edges)  # a different K on every edge
    fixed = mesh.boundary_vertices
    masses = lumped_masses(mesh, areal_density_kg_m2=7.2)
    loads = np.zeros((mesh.n_vertices, 3))
    loads[:, 2] = -9.81 * masses
    loads[:, 0] = 0.1 * masses  # a sideways load too: all three axes are tested
    springs = make_springs(mesh.edges, n_vertices=mesh.n_vertices, stiffness=q, rest_length=0.0)
    eq = solve_equilibrium(mesh.vertices, springs, loads, fixed)
    ref = force_density_solve(mesh, q, fixed, loads)
    assert np.abs(eq.positions - ref).max() <= 1e-9 * 6.0

    # the same through form_find with one K for all edges, corners supported
    r = form_find(mesh, springs="stretch", rest_length_factor=0.0, stiffness=800.0)
    loads = np.zeros((mesh.n_vertices, 3))
    loads[:, 2] = -9.81 * r.masses
    ref = force_density_solve(mesh, np.full(mesh.n_edges, 800.0), r.supports, loads)
    assert np.abs(r.hanging - ref).max() <= 1e-9 * 6.0


# ---------------------------------------------------------------------- symmetry
def rotation_permutation(net, angle, mirror=False):
    v = net.mesh.vertices
    c = np.array([net.side / 2, net.side / (2 * np.sqrt(3)), 0.0])
    co, si = np.cos(angle), np.sin(angle)
    r = np.array([[co, -si, 0], [si, co, 0], [0, 0, 1]])
    if mirror:  # reflection in the vertical plane x = side / 2
        r = np.diag([-1.0, 1.0, 1.0])
    moved = (v - c) @ r.T + c
    d = np.linalg.norm(moved[:, None, :] - v[None, :, :], axis=2)
    assert d.min(axis=1).max() < 1e-9
    return r, c, d.argmin(axis=1)


@pytest.mark.parametrize("supports", ["corners", "boundary"])
def test_threefold_and_mirror_symmetry_to_round_off(supports):
    net = hexagon_net(18)
    res = form_find(net.mesh, supports=supports)
    x = res.hanging
    for r, c, perm in (rotation_permutation(net, 2 * np.pi / 3),
                       rotation_permutation(net, 4 * np.pi / 3),
                       rotation_permutation(net, 0.0, mirror=True)):
        assert np.abs((x - c) @ r.T + c - x[perm]).max() < 1e-12 * net.side


# ---------------------------------------------------------------------- solvers
def test_three_solvers_agree():
    mesh = hexagon_net(9).mesh
    ref = form_find(mesh, method="newton", tol=1e-12)
    assert ref.residual_rel <= 1e-12 and ref.negative_modes == 0
    for method in ("dr", "rk4"):
        res = form_find(mesh, method=method, tol=1e-9)
        assert res.converged and res.residual_rel <= 1e-9
        # position error ~ residual / smallest stiffness: measured 2e-9 (dr), 4e-9 (rk4) m
        assert np.abs(res.hanging - ref.hanging).max() < 5e-8
        assert res.max_height_m == pytest.approx(ref.max_height_m, abs=5e-8)
    # physical dashpots and drag change the motion, not the equilibrium
    res = form_find(mesh, method="rk4", tol=1e-9, damping={"stretch": 50.0, "shear": 5.0, "bend": 0.0},
                    viscosity=20.0)
    assert np.abs(res.hanging - ref.hanging).max() < 5e-8


def test_stiffness_ratio_of_a_million_between_types():
    mesh = hexagon_net(9).mesh
    k = {"stretch": 1e7, "shear": 1e4, "bend": 10.0}
    ref = form_find(mesh, stiffness=k)
    assert ref.converged and ref.residual_rel <= 1e-10 and ref.negative_modes == 0
    for method in ("dr", "rk4"):
        res = form_find(mesh, stiffness=k, method=method, tol=1e-8)
        assert res.converged and np.all(np.isfinite(res.hanging))
        assert np.abs(res.hanging - ref.hanging).max() < 1e-6


def test_stiff_compressed_springs_newton_finds_a_minimum_dynamics_a_saddle():
    """Bend springs 1e6 x stiffer than stretch ones. Started flat and symmetric, DR stays in
    the symmetric subspace and stops on a saddle (the inertia count flags it); Newton's
    inertia-controlled shift follows the negative curvature to a stable minimum of lower
    potential energy."""
    mesh = hexagon_net(9).mesh
    k = {"stretch": 10.0, "shear": 1e4, "bend": 1e7}
    newton = form_find(mesh, stiffness=k)
    assert newton.converged and newton.negative_modes == 0
    with pytest.warns(GeometryWarning, match="unstable"):
        dr = form_find(mesh, stiffness=k, method="dr", tol=1e-7)
    assert dr.converged and dr.negative_modes > 0 and dr.summary()["stable"] is False
    loads = np.zeros((mesh.n_vertices, 3))
    loads[:, 2] = -9.81 * newton.masses

    def potential(x):
        return spring_energy(x, newton.springs) - np.sum(loads * x)

    assert potential(newton.hanging) < potential(dr.hanging)


def test_negative_modes_against_dense_eigenvalues():
    mesh = hexagon_net(9).mesh
    rng = np.random.default_rng(5)
    x = mesh.vertices + 0.05 * rng.standard_normal(mesh.vertices.shape)
    springs = springs_from_mesh(mesh, rest_length_factor=1.3)  # many springs in compression
    fixed = np.zeros(mesh.n_vertices, bool)
    fixed[mesh.boundary_vertices[::3]] = True
    dofs = (3 * np.flatnonzero(~fixed)[:, None] + np.arange(3)).ravel()
    h = stiffness_matrix(x, springs).toarray()[np.ix_(dofs, dofs)]
    expected = int(np.sum(np.linalg.eigvalsh(h) < 0))
    assert expected > 0
    assert negative_modes(springs, fixed, x) == expected


def test_corner_supported_nets_have_several_stable_states():
    """With corner supports the zigzag free edge next to each support can hang in two
    ways: Newton and DR reach different stable equilibria (both local minima), and each is
    a fixed point of the other solver. This is why the solver comparison at large n uses
    boundary supports, whose equilibrium is unique."""
    mesh = hexagon_net(30).mesh
    newton = form_find(mesh)
    dr = form_find(mesh, method="dr", tol=1e-9)
    assert newton.negative_modes == 0 and dr.negative_modes == 0
    assert np.abs(newton.hanging - dr.hanging).max() > 1e-2
    fixed = np.zeros(mesh.n_vertices, bool)
    fixed[dr.supports] = True
    loads = np.zeros((mesh.n_vertices, 3))
    loads[:, 2] = -9.81 * dr.masses
    polish = solve_equilibrium(dr.hanging, dr.springs, loads, fixed, predict=False,
                               reference_force=dr.total_weight_n)
    assert polish.iterations <= 3 and np.abs(polish.positions - dr.hanging).max() < 1e-7
    boundary = [form_find(mesh, supports="boundary", method=m, tol=1e-9) for m in ("newton", "dr")]
    assert np.abs(boundary[0].hanging - boundary[1].hanging).max() < 1e-7


def independent_residual(x, springs, loads, fixed):
    """Net force on every free particle, summed spring by spring with np.add.at.

    Hooke's law for a spring (i, j) of stiffness K and rest length L at length l: tension
    T = K (l - L), force T (x_j - x_i) / l on i and the opposite on j. Written here from
    the definition, not through the code's incidence matrices.
    """
    i, j = springs.pairs[:, 0], springs.pairs[:, 1]
    d = x[j] - x[i]
    length = np.sqrt((d ** 2).sum(axis=1))
    f = (springs.stiffness * (length - springs.rest_length) / length)[:, None] * d
    total = np.array(loads, dtype=float)
    np.add.at(total, i, f)
    np.add.at(total, j, -f)
    total[fixed] = 0.0
    return total


@pytest.mark.parametrize("n,supports", [(18, "corners"), (30, "corners"), (18, "boundary")])
def test_newton_reaches_equilibrium_by_independent_forces(n, supports):
    """The relative residual |R_free| / W <= 1e-10 (the tolerance asked for; the round-off
    floor of these nets is ~1e-14), with the forces summed independently of the code, and
    the reactions balance the weight to the same relative accuracy."""
    mesh = hexagon_net(n).mesh
    res = form_find(mesh, supports=supports, tol=1e-10)
    assert res.converged and res.negative_modes == 0
    loads = np.zeros((mesh.n_vertices, 3))
    loads[:, 2] = -9.81 * res.masses
    fixed = np.zeros(mesh.n_vertices, bool)
    fixed[res.supports] = True
    r = independent_residual(res.hanging, res.springs, loads, fixed)
    assert np.linalg.norm(r) / res.total_weight_n <= 1e-10
    reaction = -independent_residual(res.hanging, res.springs, loads, ~fixed)[fixed]
    assert np.abs(reaction.sum(axis=0) - [0, 0, res.total_weight_n]).max() <= 1e-10 * res.total_weight_n


def _corner_net_45():
    """The n = 45 corner net, its form found to 1e-12 (springs, masses), supports and loads."""
    mesh = hexagon_net(45).mesh
    ref = form_find(mesh, tol=1e-12, check_stability=False)
    fixed = np.zeros(mesh.n_vertices, bool)
    fixed[ref.supports] = True
    loads = np.zeros((mesh.n_vertices, 3))
    loads[:, 2] = -9.81 * ref.masses
    return mesh, ref, fixed, loads


def test_local_relaxation_reaches_the_same_equilibrium_as_plain_newton():
    """With corner supports the net has several stable states (see below). Relaxing the
    free edges alone first must not send Newton to another one: the result equals that of
    Newton on the whole net throughout (localize=False), both at residual 1e-12, both
    stable; positions differ by ~ residual / smallest stiffness (measured 8e-15 m). At
    n = 45 the free edges carry nearly all of the residual after the first steps (at
    n <= 30 two rings of them are most of the net, and nothing is relaxed alone)."""
    from hexfem.formfinding.solvers import Problem, newton

    mesh, ref, fixed, loads = _corner_net_45()
    out = {}
    for local in (True, False):
        prob = Problem(ref.springs, loads, fixed, ref.total_weight_n)
        x, rel, it, hist, msg, stats = newton(prob, mesh.vertices.copy(), 1e-12, 200, True,
                                              localize=local)
        assert rel <= 1e-12 and negative_modes(ref.springs, fixed, x) == 0
        out[local] = (x, stats)
    assert np.abs(out[True][0] - out[False][0]).max() < 1e-9
    assert out[True][1]["local_iterations"] > 0 and out[False][1]["local_iterations"] == 0
    assert out[True][1]["factorizations"] < out[False][1]["factorizations"]


def test_shortcuts_reach_the_same_equilibrium_as_plain_newton():
    """The vertical start, the steps on reused factors (conjugate gradients preconditioned
    by an earlier Cholesky) and local relaxation, all on, against Newton with none of them
    (each step a fresh factorisation: the method before them), both to residual 1e-12 on
    the n = 45 corner net, which has several stable states. Both must be stable and the
    same: two points whose residuals are below r differ by at most 2 r / lambda_min, with
    lambda_min the smallest eigenvalue of the tangent (computed here by Lanczos)."""
    from hexfem.formfinding.solvers import Problem, newton

    mesh, ref, fixed, loads = _corner_net_45()
    out = {}
    for on in (True, False):
        prob = Problem(ref.springs, loads, fixed, ref.total_weight_n)
        x, rel, it, hist, msg, stats = newton(prob, mesh.vertices.copy(), 1e-12, 200, True,
                                              localize=on, reuse=on, vertical=on)
        r = independent_residual(x, ref.springs, loads, fixed)
        assert np.linalg.norm(r) / ref.total_weight_n <= 1e-12
        assert negative_modes(ref.springs, fixed, x) == 0
        out[on] = (x, stats)
    dofs = (3 * np.flatnonzero(~fixed)[:, None] + np.arange(3)).ravel()
    h = stiffness_matrix(out[False][0], ref.springs)[dofs][:, dofs]
    lam = spla.eigsh(h.tocsc(), k=1, sigma=0.0, which="LM")[0][0]
    assert lam > 0
    bound = 2 * 1e-12 * ref.total_weight_n / lam
    assert np.abs(out[True][0] - out[False][0]).max() <= bound
    fast, plain = out[True][1], out[False][1]
    assert fast["krylov_steps"] > 0 and fast["vertical_iterations"] > 0
    assert plain["krylov_steps"] == 0 and plain["vertical_iterations"] == 0
    assert fast["factorizations"] < plain["factorizations"]


def test_krylov_step_on_reused_factors():
    """Conjugate gradients on h dx = r preconditioned by the factors of another matrix:
    within rtol of r by the residual computed here; None on a matrix of negative curvature
    (-h: p^T (-h) p < 0 for every p) and when the factors do not fit (too few iterations)."""
    from hexfem.formfinding.solvers import _krylov_step
    from hexfem.linalg import factorize

    n = 400
    lap = sp.diags([-np.ones(n - 1), 2.0 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1], format="csr")
    rng = np.random.default_rng(3)
    # the "current" tangent: lap plus a diagonal below a sixth of lap's smallest eigenvalue
    # 2 - 2 cos(pi / (n + 1)) = 6.1e-5, so lap^-1 h has its eigenvalues in [1, 1.17]
    h = (lap + sp.diags(1e-5 * rng.random(n))).tocsr()
    r = rng.standard_normal(n)
    with factorize(lap) as old:
        dx, k = _krylov_step(lambda p: h @ p, r, old, 1e-8, 50)
        assert dx is not None and np.linalg.norm(h @ dx - r) <= 1e-8 * np.linalg.norm(r) and k < 50
        assert _krylov_step(lambda p: -(h @ p), r, old, 1e-8, 50) == (None, 1)
    with factorize(sp.identity(n, format="csr")) as poor:  # plain CG on a condition number ~ 1e4
        dx, k = _krylov_step(lambda p: h @ p, r, poor, 1e-8, 10)
        assert dx is None


def test_newton_steps_off_a_saddle_its_residual_cannot_leave():
    """One particle between supports at (+-1, 0, 0) on two springs of rest length 1.5
    (K = 1 N/m), no load, started on the axis at x = 0.3. The axis is invariant: the
    residual has no y or z part, and the axis point x = 0 is a saddle (both springs
    compressed: transverse stiffness 2 K (1 - 1.5) < 0). The minima are the circle x = 0,
    y^2 + z^2 = 1.5^2 - 1 (both springs at rest length); Newton must reach it."""
    pairs = np.array([[0, 1], [1, 2]])
    springs = make_springs(pairs, n_vertices=3, stiffness=1.0, rest_length=1.5)
    x0 = np.array([[-1.0, 0, 0], [0.3, 0, 0], [1.0, 0, 0]])
    eq = solve_equilibrium(x0, springs, np.zeros((3, 3)), [0, 2], tol=1e-10)
    p = eq.positions[1]
    assert eq.converged and eq.solver_stats["escapes"] >= 1
    assert abs(p[0]) < 1e-9
    assert np.hypot(p[1], p[2]) == pytest.approx(np.sqrt(1.5**2 - 1.0), abs=1e-9)


def test_n90_newton():
    """The issue-20 net (n = 90 on its corners): converged, stable, and the same equilibrium
    as Newton without its shortcuts (vertical start, reused factors, local relaxation): both
    at residual r = 1e-10 W differ by at most 2 r / lambda_min, lambda_min = 0.75 N/m
    measured by Lanczos on this tangent (W = 976 N): 2.6e-7 m."""
    from hexfem.formfinding.solvers import Problem, newton

    mesh = hexagon_net(90).mesh
    res = form_find(mesh)
    assert res.converged and res.residual_rel <= 1e-10 and res.negative_modes == 0
    assert np.all(np.isfinite(res.mesh.vertices))
    assert res.summary()["equilibrium_error_rel"] < 1e-9
    fixed = np.zeros(mesh.n_vertices, bool)
    fixed[res.supports] = True
    loads = np.zeros((mesh.n_vertices, 3))
    loads[:, 2] = -9.81 * res.masses
    r = independent_residual(res.hanging, res.springs, loads, fixed)
    assert np.linalg.norm(r) / res.total_weight_n <= 1e-10
    prob = Problem(res.springs, loads, fixed, res.total_weight_n)
    x, rel, *_ = newton(prob, mesh.vertices.copy(), 1e-10, 200, True, localize=False, reuse=False,
                        vertical=False)
    assert rel <= 1e-10
    assert np.abs(x - res.hanging).max() <= 2 * 1e-10 * res.total_weight_n / 0.75


# ---------------------------------------------------------------------- rise, inversion, masses
def test_target_rise():
    mesh = hexagon_net(9).mesh
    res = form_find(mesh, rise=1.5)
    assert res.converged and abs(res.max_height_m - 1.5) <= 1.5e-6
    assert res.mesh.vertices[:, 2].max() == pytest.approx(1.5, rel=1e-6)
    # linear springs: the sag is exactly proportional to load / K, so scale = h(1) / H
    lin = form_find(mesh, rest_length_factor=0.0, supports="boundary")
    fit = form_find(mesh, rest_length_factor=0.0, supports="boundary", rise=0.75)
    assert fit.stiffness_scale == pytest.approx(lin.max_height_m / 0.75, rel=1e-9)


def _exact_potential_change(x, dx, springs, loads, fixed):
    """E(x + dx) - E(x) of the total potential, summed spring by spring in difference form
    (no cancellation): K ((l' - L)^2 - (l - L)^2) / 2 = K (l' - l) (l' + l - 2 L) / 2 with
    l' - l = (2 d . e + e . e) / (l' + l), d = x_i - x_j and e = dx_i - dx_j; minus the
    loads' work P . dx on the free particles."""
    i, j = springs.pairs[:, 0], springs.pairs[:, 1]
    d, e = x[i] - x[j], dx[i] - dx[j]
    length = np.sqrt((d ** 2).sum(axis=1))
    moved = np.sqrt(((d + e) ** 2).sum(axis=1))
    dl = (2 * (d * e).sum(axis=1) + (e * e).sum(axis=1)) / (moved + length)
    k, rest = springs.stiffness, springs.rest_length
    return float(np.sum(0.5 * k * dl * (moved + length - 2 * rest)) - np.sum(loads[~fixed] * dx[~fixed]))


def test_a_stiff_net_reaches_its_rise_at_the_round_off_floor():
    """A net 2 km across (a net drawn in millimetres) at rises of 1.0 and 1.5 m: strains of
    ~1e-5 under stiffnesses of ~1e11 N/m. Both reach the rise and an equilibrium at or below
    the round-off floor they report, the residual summed spring by spring here. (Before:
    rise 1.5 m was refused at 5.1e-9 while 1.0 m was accepted: the line search judged steps
    of 3e-9 m by the potential, whose round-off (3e-4 J here) is a million times the step's
    true change, so Newton crawled above the floor.) The potential's change along such a
    step, summed exactly in difference form, lies within the solver's round-off bound of
    the potential, and the true change is far below it."""
    from hexfem.formfinding.solvers import Problem

    mesh = hexagon_net(6, side=2000.0).mesh
    for rise in (1.0, 1.5):
        with pytest.warns(GeometryWarning, match="spans"):
            res = form_find(mesh, rise=rise, check_stability=False)
        eq = res.equilibrium
        assert res.converged and abs(res.max_height_m / rise - 1) <= 1e-3
        loads = np.zeros((mesh.n_vertices, 3))
        loads[:, 2] = -9.81 * res.masses
        fixed = np.zeros(mesh.n_vertices, bool)
        fixed[res.supports] = True
        r = independent_residual(res.hanging, res.springs, loads, fixed)
        assert np.linalg.norm(r) / res.total_weight_n <= max(eq.tol, eq.residual_floor)
        assert eq.residual_floor < 1e-6  # a floor, not a loose tolerance
    prob = Problem(res.springs, loads, fixed, res.total_weight_n)
    x = res.hanging
    free = np.repeat(~fixed, 3)
    h = stiffness_matrix(x, res.springs).toarray()[np.ix_(free, free)]
    dx = np.zeros_like(x)
    dx[~fixed] = np.linalg.solve(h, r[~fixed].ravel()).reshape(-1, 3)  # the Newton step
    noise = prob.potential_noise(x)
    exact = [_exact_potential_change(x, t * dx, res.springs, loads, fixed) for t in (0.25, 0.5, 1.0)]
    errors = [abs(prob.potential(x + t * dx) - prob.potential(x) - e) for t, e in zip((0.25, 0.5, 1.0), exact)]
    assert max(errors) <= noise
    assert max(np.abs(exact)) < 1e-3 * noise  # the potential cannot judge the step: |R| must
    # the relative rounding of the potential's sum alone (the old bound) is exceeded
    assert max(errors) > 1e-13 * (abs(prob.potential(x)) + np.abs(loads * x).sum())


def test_inversion_puts_supports_at_zero():
    mesh = hexagon_net(9).mesh
    inv = form_find(mesh)
    hang = form_find(mesh, invert=False)
    np.testing.assert_allclose(inv.mesh.vertices[:, 2], -hang.mesh.vertices[:, 2], atol=1e-15)
    np.testing.assert_allclose(hang.mesh.vertices, hang.hanging)
    np.testing.assert_allclose(inv.mesh.vertices[inv.supports, 2], 0.0, atol=1e-15)
    assert inv.mesh.vertices[:, 2].max() == pytest.approx(inv.max_height_m, rel=1e-15)
    assert inv.mesh.vertices[:, 2].min() >= -1e-12  # the whole shell stands above its supports


def test_lumped_and_uniform_masses_and_reactions():
    net = hexagon_net(9, side=6.0)
    h = 6.0 / 9
    res = form_find(net.mesh, areal_density_kg_m2=7.2)
    hex_area = 3 * np.sqrt(3) / 2 * h**2  # regular hexagon of side h
    assert res.masses.sum() == pytest.approx(7.2 * net.mesh.n_faces * hex_area, rel=1e-12)
    np.testing.assert_allclose(res.reactions.sum(axis=0), [0, 0, res.total_weight_n],
                               atol=1e-9 * res.total_weight_n)
    uni = form_find(net.mesh, mass=2.0)
    assert uni.total_weight_n == pytest.approx(2.0 * 9.81 * net.mesh.n_vertices)


# ---------------------------------------------------------------------- bad input, failures
def test_mechanisms_are_input_errors():
    mesh = hexagon_net(9).mesh
    with pytest.raises(InputError, match="supports"):
        form_find(mesh, supports="none")
    with pytest.raises(InputError, match="turn about the vertical"):
        form_find(mesh, supports="3")
    with pytest.raises(InputError, match="no support"):
        form_find(mesh, springs="bend")  # bend springs alone leave the net in pieces
    # two supports on one vertical line
    v = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0.5], [1, 1, 0.5]], float)
    tower = PolyMesh.from_faces(v, [[0, 2, 1], [1, 2, 3]])
    with pytest.raises(InputError, match="vertical"):
        form_find(tower, supports="0,1")
    with pytest.raises(InputError, match="method"):
        form_find(mesh, method="euler")
    with pytest.raises(InputError, match="rise"):
        form_find(mesh, rise=-1.0)


def test_non_convergence_is_loud_and_never_nan():
    mesh = hexagon_net(9).mesh
    with pytest.raises(ConvergenceError, match="dr"):
        form_find(mesh, method="dr", max_iter=5)
    with pytest.warns(ConvergenceWarning):
        res = form_find(mesh, method="rk4", dt=1.0, on_failure="warn")  # far too large a step
    assert not res.converged and np.all(np.isfinite(res.hanging))
    assert "diverged" in res.equilibrium.message
    for density in (None, 7.2):  # the default 6.6 kg/m^2 and 7.2
        with pytest.raises(InputError, match="cannot be reached"):
            # slack net: sags ~2 m at least. At 6.6 kg/m^2 one solve on the way converges
            # towards a saddle in the net's symmetric subspace; Newton must step off it
            # (negative curvature) rather than stall at a residual of 6.5e-10
            form_find(mesh, rest_length_factor=1.5, rise=0.05, areal_density_kg_m2=density)


# ---------------------------------------------------------------------- command line
def test_cli_writes_obj_and_json(tmp_path):
    from hexfem.net.io import read_mesh, write_obj
    from pipeline.cli import main

    net = hexagon_net(9)
    src = tmp_path / "net.obj"
    write_obj(src, net.mesh)
    out = tmp_path / "shell.obj"
    rc = main(["formfind", str(src), "-o", str(out), "--supports", "corners", "--rise", "1.5",
               "--springs", "stretch,shear,bend", "--rest-length-factor", "1", "-q"])
    assert rc == 0
    data = json.loads(out.with_suffix(".json").read_text())
    for key in ("residual_rel", "iterations", "converged", "method", "time_s", "max_height_m",
                "spring_counts"):
        assert key in data
    assert data["converged"] and data["method"] == "newton"
    assert data["max_height_m"] == pytest.approx(1.5, rel=1e-6)
    assert data["spring_counts"] == {"stretch": net.mesh.n_edges, "shear": 6 * net.mesh.n_faces,
                                     "bend": 3 * net.mesh.n_faces}
    shell = read_mesh(out)
    assert shell.vertices[:, 2].max() == pytest.approx(1.5, rel=1e-6)
    # per-type values and the hanging form
    out2 = tmp_path / "hang.obj"
    rc = main(["formfind", str(src), "-o", str(out2), "--stiffness", "stretch=1e5,shear=1e3,bend=10",
               "--mass", "1.5", "--method", "dr", "--no-invert", "--tol", "1e-8", "-q"])
    assert rc == 0
    assert read_mesh(out2).vertices[:, 2].max() <= 1e-12
    # bad input: exit 2, nothing written
    out3 = tmp_path / "bad.obj"
    assert main(["formfind", str(src), "-o", str(out3), "--supports", "7", "-q"]) == 2
    assert main(["formfind", str(src), "-o", str(out3), "--stiffness", "twist=3", "-q"]) == 2
    assert not out3.exists() and not out3.with_suffix(".json").exists()
    # not converged: exit 1, nothing written
    assert main(["formfind", str(src), "-o", str(out3), "--method", "rk4", "--max-iter", "5", "-q"]) == 1
    assert not out3.exists()
