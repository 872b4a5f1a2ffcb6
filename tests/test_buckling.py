"""Linear buckling of the shell against closed forms: Euler strip, SS plate (k = 4), cylinder.

References: [TG] S. Timoshenko, J. Gere, Theory of Elastic Stability, 2nd ed., 1961 -
sec. 2.1 (the clamped-free column, P = pi^2 E I / (4 L^2)), sec. 9.2 (the simply supported
plate under uniform compression, sigma = k pi^2 D / (b^2 t), k = (m b/a + a/(m b))^2, 4 for
the square), sec. 11.4 (the cylinder in axial compression, sigma_cl = E t / (R sqrt(3 (1 - nu^2))),
the value EN 1993-1-6 Annex D.1.2.1 takes for medium-length cylinders, C_x = 1).
"""

from __future__ import annotations

import numpy as np
import pytest

from hexfem import linalg
from hexfem.fem import Structure, parse_support
from hexfem.fem.cases import faceted_cylinder, square, structured_rectangle, structured_square
from hexfem.fem.combinations import Combination, LoadSet
from hexfem.fem.loading import load_case
from hexfem.fem.multiload import solve_load_set
from hexfem.materials import Material


def _edge_load(points, weights, force):
    """Point-load specs: ``force`` (3,) shared over ``points`` with consistent weights."""
    return ["point:" + ",".join(repr(float(v)) for v in (*p, *(w * np.asarray(force))))
            for p, w in zip(points, weights)]


def _one(specs, name="c"):
    return LoadSet((load_case("p", specs),), (Combination(name, "uls", (("p", 1.0),)),))


def _trapezoid(n):
    w = np.full(n + 1, 1.0 / n)
    w[[0, -1]] *= 0.5
    return w


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_euler_column_as_a_clamped_free_plate_strip(sign):
    # nu = 0: the strip is a beam of E I = E b t^3 / 12 (no anticlastic stiffening);
    # shear flexibility lowers P by P / (kappa G A) ~ 5e-5 here, well inside the tolerance
    E, t, L, b = 10e9, 0.01, 1.0, 0.1
    mesh, surf = structured_rectangle(L, b, 40, 4)
    st = Structure.panels(mesh, thickness=t, material=Material("nu0", E, 0.0, 500.0, 1e7))
    y = np.linspace(0, b, 5)
    specs = _edge_load(np.c_[np.full(5, L), y, np.zeros(5)], _trapezoid(4), (-sign, 0.0, 0.0))  # 1 N
    out = solve_load_set(st, [parse_support(mesh, "x=0:clamped")], _one(specs), surface=surf, buckling_modes=3)
    bk = out.buckling["c"]
    P_cr = np.pi**2 * E * (b * t**3 / 12) / (4 * L**2)
    if sign < 0:  # in tension nothing buckles: the load factors are those of the reversed load
        assert len(bk.load_factors) == 0
        np.testing.assert_allclose(bk.info["negative_load_factors"][:3], [-P_cr, -9 * P_cr, -25 * P_cr], rtol=0.03)
        assert bk.governing >= 25 * P_cr * 0.97  # a bound: no positive factor below the ones computed
        return
    assert bk.load_factors[0] == pytest.approx(P_cr, rel=0.01)
    # the higher modes of the cantilever: (2n - 1)^2 P_cr
    np.testing.assert_allclose(bk.load_factors[1:] / P_cr, [9.0, 25.0], rtol=0.03)
    assert bk.converged and bk.residuals.max() < 1e-6
    # the mode is a bending of the strip: its largest translation is the tip's, out of plane
    mode = bk.modes[0]
    tip = np.argmax(np.linalg.norm(mode, axis=1))
    assert surf.nodes[tip, 0] == pytest.approx(L) and abs(mode[tip, 2]) == pytest.approx(1.0)


def test_simply_supported_square_plate_under_edge_compression():
    E, nu, t, a = 10e9, 0.3, 0.01, 1.0
    mesh = square(a)
    st = Structure.panels(mesh, thickness=t, material=Material("m", E, nu, 500.0, 1e7))
    # w = 0 on every edge (hard support), u = 0 along x = 0 against the load, v held at two
    # corners of y = 0 only: a uniform pre-buckling state N_x = -1 N/m, N_y = N_xy = 0
    sup = [parse_support(mesh, s) for s in ("x=0:uz,rx,ux", f"x={a}:uz,rx", "y=0:uz,ry", f"y={a}:uz,ry",
                                            "0:uy", "1:uy")]
    n = 16
    y = np.linspace(0, a, n + 1)
    specs = _edge_load(np.c_[np.full(n + 1, a), y, np.zeros(n + 1)], _trapezoid(n) * a, (-1.0, 0.0, 0.0))
    out = solve_load_set(st, sup, _one(specs), surface=structured_square(a, n), buckling_modes=3)
    bk = out.buckling["c"]
    D = E * t**3 / (12 * (1 - nu**2))
    N_cr = 4 * np.pi**2 * D / a**2  # sigma_cr t with k = 4
    assert bk.load_factors[0] == pytest.approx(N_cr, rel=0.02)
    # the next modes, (m, n) = (2, 1) and (3, 1): N = pi^2 D (m^2 + n^2)^2 / (m^2 a^2) ([TG] 9.2),
    # k = 6.25 and 100/9 (the coarse mesh resolves three half-waves less well)
    assert bk.load_factors[1] / N_cr == pytest.approx(6.25 / 4, rel=0.03)
    assert bk.load_factors[2] / N_cr == pytest.approx(100 / 9 / 4, rel=0.06)
    # the pre-buckling state is the uniform one the closed form assumes
    res = out.results["c"]
    assert res.equilibrium_error < 1e-10


def test_cylinder_in_axial_compression_reaches_the_classical_value():
    # nu = 0 keeps the pre-buckling state membrane (no Poisson bulge at the held ends); the
    # length is four half-waves of the axisymmetric mode, pi sqrt(R t) / (3 (1 - nu^2))^(1/4),
    # so the SS-ended cylinder has the classical value as its lowest (medium length, L / sqrt(R t)
    # = 9.5). A quarter with symmetry planes x = 0 and y = 0.
    E, nu, t, R = 10e9, 0.0, 0.01, 1.0
    L = 4 * np.pi * np.sqrt(R * t) / (3 * (1 - nu**2)) ** 0.25
    facets = 48
    mesh, surf = faceted_cylinder(R, L, facets, 32)
    st = Structure.panels(mesh, thickness=t, material=Material("nu0", E, nu, 500.0, 1e7))
    top = np.flatnonzero(np.isclose(surf.nodes[:, 2], L))
    top = top[np.argsort(np.arctan2(surf.nodes[top, 1], surf.nodes[top, 0]))]
    chord = 2 * R * np.sin(np.pi / 4 / facets)
    sigma0 = 1e6  # Pa in the facets: node forces sigma0 t x (its share of the chords)
    specs = _edge_load(surf.nodes[top], _trapezoid(facets) * facets * chord * t * sigma0, (0.0, 0.0, -1.0))
    sup = [parse_support(mesh, s) for s in ("x=0:ux,ry,rz", "y=0:uy,rx,rz", "z=0:ux,uy,uz", f"z={float(L)!r}:ux,uy")]
    out = solve_load_set(st, sup, _one(specs), surface=surf, buckling_modes=2)
    bk = out.buckling["c"]
    sigma_cl = E * t / (R * np.sqrt(3 * (1 - nu**2)))
    assert bk.load_factors[0] * sigma0 == pytest.approx(sigma_cl, rel=0.02)
    assert bk.load_factors[0] * sigma0 >= sigma_cl * 0.999  # discretisation errors stiffen it


def test_positive_factor_found_when_the_reversed_load_buckles_first():
    # SS square, N_x = -lambda (compression) with N_y = +10 lambda (tension): the reversed load
    # (N_y compressive) buckles at a small negative lambda, the load itself only in many half-waves.
    # [TG] 9.2 with both forces: D pi^2 (m^2 + n^2)^2 = lambda (m^2 - T n^2) (a = b = 1), so the
    # smallest positive lambda is at m = 5, n = 1: D pi^2 26^2 / 15, and lambda = -4 D pi^2 / 9 < 0
    E, nu, t, a, T = 10e9, 0.3, 0.01, 1.0, 10.0
    mesh = square(a)
    st = Structure.panels(mesh, thickness=t, material=Material("m", E, nu, 500.0, 1e7))
    sup = [parse_support(mesh, s) for s in ("x=0:uz,rx,ux", f"x={a}:uz,rx", "y=0:uz,ry,uy", f"y={a}:uz,ry")]
    n = 30
    s = np.linspace(0, a, n + 1)
    w = _trapezoid(n) * a
    specs = (_edge_load(np.c_[np.full(n + 1, a), s, np.zeros(n + 1)], w, (-1.0, 0.0, 0.0))
             + _edge_load(np.c_[s, np.full(n + 1, a), np.zeros(n + 1)], w, (0.0, T, 0.0)))
    out = solve_load_set(st, sup, _one(specs), surface=structured_square(a, n), buckling_modes=1)
    bk = out.buckling["c"]
    D = E * t**3 / (12 * (1 - nu**2))
    assert bk.info["negative_load_factors"][0] == pytest.approx(-4 * np.pi**2 * D / 9, rel=0.02)
    assert bk.load_factors[0] == pytest.approx(np.pi**2 * D * 26**2 / 15, rel=0.05)


def _ss_square(n=16):
    """The SS square of [TG] 9.2 under N_x = -1 N/m: its model, supports, load set and N_cr."""
    E, nu, t, a = 10e9, 0.3, 0.01, 1.0
    mesh = square(a)
    st = Structure.panels(mesh, thickness=t, material=Material("m", E, nu, 500.0, 1e7))
    sup = [parse_support(mesh, s) for s in ("x=0:uz,rx,ux", f"x={a}:uz,rx", "y=0:uz,ry", f"y={a}:uz,ry",
                                            "0:uy", "1:uy")]
    y = np.linspace(0, a, n + 1)
    specs = _edge_load(np.c_[np.full(n + 1, a), y, np.zeros(n + 1)], _trapezoid(n) * a, (-1.0, 0.0, 0.0))
    D = E * t**3 / (12 * (1 - nu**2))
    return st, sup, _one(specs), structured_square(a, n), 4 * np.pi**2 * D / a**2


@pytest.mark.parametrize("solver", ["pardiso", "splu"])
@pytest.mark.parametrize("share", [0.8, 1.5, 3.0, 10.0])
def test_shifted_solve_finds_the_same_load_factors(solver, share):
    # sigma below lambda_1 (0.8): the shifted solve; above it (1.5: refused once, then 0.75;
    # 3.0: refused at 3 and 1.5, then 0.75; 10: refused SHIFT_TRIES times, then about 0) - the same three
    # smallest positive factors either way, those of [TG] 9.2 (k = 4, 6.25, 100/9)
    from hexfem.fem.buckling import SHIFT_TRIES

    st, sup, ls, surf, N_cr = _ss_square()
    plain = solve_load_set(st, sup, ls, surface=surf, buckling_modes=3, solver=solver).buckling["c"]
    mode = plain.modes[0]
    shifted = solve_load_set(st, sup, ls, surface=surf, buckling_modes=3, solver=solver,
                             buckling_estimates={"c": (share * N_cr, surf.nodes, mode)}).buckling["c"]
    np.testing.assert_allclose(shifted.load_factors, plain.load_factors, rtol=1e-7)
    np.testing.assert_allclose(shifted.load_factors / N_cr, [1.0, 6.25 / 4, 100 / 9 / 4], rtol=0.06)
    assert shifted.residuals.max() < 1e-6
    # the same mode (up to sign), scaled to a largest translation of 1
    assert min(np.abs(shifted.modes[0] - mode).max(), np.abs(shifted.modes[0] + mode).max()) < 1e-5
    halvings = int(np.ceil(np.log2(share * N_cr / plain.load_factors[0]))) if share > 1 else 0
    if halvings < SHIFT_TRIES:
        assert shifted.info["shift"] == pytest.approx(share * N_cr * 0.5**halvings)
        assert shifted.info["shift"] < shifted.load_factors[0]
        assert len(shifted.info["shifts_refused"]) == halvings
        assert "shift-invert at sigma" in shifted.to_dict()["method"]
    else:  # every shift refused: solved about 0
        assert "shift" not in shifted.info
        assert "about 0" not in shifted.to_dict()["method"] and "at 0" in shifted.to_dict()["method"]


def test_shift_must_be_a_load_factor():
    from hexfem.errors import InputError

    st, sup, ls, surf, N_cr = _ss_square(8)
    with pytest.raises(InputError, match="shift=-1.0 must be a finite load factor >= 0"):
        solve_load_set(st, sup, ls, surface=surf, buckling_modes=1, buckling_estimates={"c": (-1.0, None, None)})


@pytest.mark.parametrize("right_order", [True, False])
def test_a_combination_proven_above_the_lowest_is_not_solved(right_order):
    # c2 is half of c1: by linearity lambda(c2) = 2 lambda(c1) exactly. Estimates in the right
    # order: c1 solved, c2 proven above lambda(c1) by one factorisation (no factors, the bound
    # kept); in the wrong order c2 is solved first, c1's test fails (it does buckle below) and
    # c1 is solved too, its shift refused twice on the way
    st, sup, ls1, surf, N_cr = _ss_square()
    case = ls1.cases[0]
    ls = LoadSet((case,), (Combination("c1", "uls", (("p", 1.0),)), Combination("c2", "uls", (("p", 0.5),))))
    est = {"c1": (0.8 * N_cr, None, None), "c2": (1.6 * N_cr, None, None)} if right_order else \
        {"c1": (2.4 * N_cr, None, None), "c2": (0.8 * N_cr, None, None)}
    out = solve_load_set(st, sup, ls, surface=surf, buckling_modes=1, buckling_estimates=est).buckling
    lam1 = out["c1"].load_factors[0]
    assert lam1 == pytest.approx(N_cr, rel=0.02)  # [TG] 9.2, k = 4
    if right_order:
        assert len(out["c2"].load_factors) == 0
        assert out["c2"].governing == pytest.approx(lam1, rel=1e-12)
        assert out["c2"].info["certified_above"] == pytest.approx(lam1, rel=1e-12)
    else:
        assert out["c2"].load_factors[0] == pytest.approx(2 * lam1, rel=1e-8)
        assert len(out["c1"].info["shifts_refused"]) == 2


@pytest.mark.skipif(not linalg.pardiso_available(), reason="pypardiso not installed")
def test_shifted_factorisations_share_one_analysis_and_lanczos_solves_are_unrefined(monkeypatch):
    # c2 = 0.5 c1 (lambda(c2) = 2 lambda(c1) by linearity). About 0 (no estimate): the Lanczos
    # steps (and the load cases, refined by the load set itself) solve with K's factorisation
    # without PARDISO's refinement. With estimates: c1 shifted below lambda_1 ([TG] 9.2, k = 4), c2 proven
    # above it by one factorisation - K + sigma K_G and K + lambda_1 K_G share the pattern, so
    # PARDISO analyses it once (twice in all, with K's: three without the cache) and factorises
    # three times, and the shifted Lanczos steps are unrefined too
    st, sup, ls1, surf, N_cr = _ss_square()
    case = ls1.cases[0]
    ls = LoadSet((case,), (Combination("c1", "uls", (("p", 1.0),)), Combination("c2", "uls", (("p", 0.5),))))
    calls = []
    call = linalg._Handle.call

    def spy(self, phase, a, b, threads=None):
        calls.append((id(self), phase, int(self.solver.iparm[7])))
        return call(self, phase, a, b, threads)

    monkeypatch.setattr(linalg._Handle, "call", spy)
    plain = solve_load_set(st, sup, ls, surface=surf, buckling_modes=1, solver="pardiso").buckling
    handles = {h for h, _, _ in calls}
    assert len(handles) == 1 and [p for _, p, _ in calls].count(11) == 1  # K's alone
    steps = [r for _, p, r in calls if p == 33]
    assert set(steps) == {0} and len(steps) > plain["c1"].iterations + plain["c2"].iterations
    lam1 = plain["c1"].load_factors[0]
    assert lam1 == pytest.approx(N_cr, rel=0.02)
    calls.clear()
    est = {"c1": (0.8 * N_cr, None, None), "c2": (1.6 * N_cr, None, None)}
    out = solve_load_set(st, sup, ls, surface=surf, buckling_modes=1, solver="pardiso", buckling_estimates=est).buckling
    phases = [p for _, p, _ in calls]
    assert phases.count(11) == 2 and phases.count(22) == 3
    k_handle = calls[0][0]
    shifted = [r for h, p, r in calls if p == 33 and h != k_handle]
    assert len(shifted) == out["c1"].iterations and set(shifted) == {0}
    assert out["c1"].load_factors[0] == pytest.approx(lam1, rel=1e-8)
    assert len(out["c2"].load_factors) == 0 and out["c2"].info["certified_above"] == pytest.approx(lam1, rel=1e-8)


def test_chained_shift_from_another_combinations_mode():
    # c2 = 0.5 c1 and c3 = 2 c1: by linearity lambda(c2) = 2 lambda(c1), lambda(c3) = lambda(c1) / 2,
    # and c1's mode is theirs, so its Rayleigh quotient under c2 / c3 is their lambda_1 exactly
    # (to the solve's accuracy): each is shifted to 0.9 of it, started from that mode, and finds
    # the load factors the solve about 0 finds, in no more solves; [TG] 9.2 (k = 4) for c1
    st, sup, ls1, surf, N_cr = _ss_square()
    case = ls1.cases[0]
    ls = LoadSet((case,), tuple(Combination(n, "uls", (("p", a),)) for n, a in (("c1", 1.0), ("c2", 0.5), ("c3", 2.0))))
    plain = solve_load_set(st, sup, ls, surface=surf, buckling_modes=1).buckling
    chained = solve_load_set(st, sup, ls, surface=surf, buckling_modes=1, buckling_chain=0.9).buckling
    lam1 = plain["c1"].load_factors[0]
    assert lam1 == pytest.approx(N_cr, rel=0.02)
    for name, ratio in (("c1", 1.0), ("c2", 2.0), ("c3", 0.5)):
        np.testing.assert_allclose(chained[name].load_factors, plain[name].load_factors, rtol=1e-8)
        assert chained[name].load_factors[0] == pytest.approx(ratio * lam1, rel=1e-8)
    assert "shift" not in chained["c1"].info  # the first: about 0
    for name, ratio in (("c2", 2.0), ("c3", 0.5)):
        assert chained[name].info["shift_from_rayleigh_quotient"] == pytest.approx(ratio * lam1, rel=1e-6)
        assert chained[name].info["shift"] == pytest.approx(0.9 * ratio * lam1, rel=1e-6)
        assert chained[name].iterations <= plain[name].iterations  # 21 each here (ncv); fewer at scale (bench)
    from hexfem.errors import InputError

    with pytest.raises(InputError, match="start_shift=1.5 must be a share in"):
        solve_load_set(st, sup, ls, surface=surf, buckling_modes=1, buckling_chain=1.5)
