"""The load set on the analysed mesh reuses the last shell solve's model (hexfem.fem.kept)."""

from __future__ import annotations

import numpy as np
import pytest

from hexfem.fem import Structure, parse_support
from hexfem.fem import kept
from hexfem.fem.analysis import analyze
from hexfem.fem.cases import structured_rectangle
from hexfem.fem.combinations import LoadSet, en1990
from hexfem.fem.loading import load_case
from hexfem.fem.multiload import solve_load_set, surface_of
from hexfem.materials import Material

E, RHO = 8e9, 550.0
L, B, T = 1.0, 0.2, 0.02


def _strip():
    mesh, _ = structured_rectangle(L, B, 10, 2)
    return mesh, Structure.panels(mesh, thickness=T, material=Material("ply0", E, 0.0, RHO, 12e6))


def _load_set():
    cases = [load_case("dead", ["self-weight"]), load_case("roof", ["imposed-surface:1000"])]
    return LoadSet(tuple(cases), en1990(cases))


def test_load_set_reuses_the_analysed_model_and_agrees_with_a_fresh_one():
    mesh, st = _strip()
    supports = [parse_support(mesh, "x=0:clamped")]
    ls = _load_set()
    an = analyze(st, supports, None, mesh_size=0.025, load_set=ls)
    assert an.load_set.solver["reused_model"] is True
    assert an.summary["load_set_solver"]["time_s"]["factorize"] == 0.0  # no second factorisation
    assert kept._SLOT is None  # nothing kept after the analysis
    # the independent result: the same load set on the same mesh, assembled and factorised afresh
    fresh = solve_load_set(st, supports, ls, surface=surface_of(an.result, st))
    assert fresh.solver["reused_model"] is False
    for name, res in fresh.results.items():
        d = an.result.point_data[f"displacement:{name}"]
        np.testing.assert_allclose(d, res.displacement, rtol=0, atol=1e-12 * np.abs(res.displacement).max())
    # and the dead load against beam statics: tip deflection q L^4 / (8 E I) of the cantilever
    # (SLS G = 1.0 dead; q = rho g t b per metre, I = b t^3 / 12; shear adds (L/t)^-2 ~ 4e-4)
    q = RHO * 9.81 * T * B
    tip = q * L**4 / (8 * E * B * T**3 / 12)
    w = np.abs(an.result.point_data["displacement:SLS G"][:, 2]).max()
    assert w == pytest.approx(tip, rel=0.01)


def test_a_different_support_or_mesh_is_not_reused():
    mesh, st = _strip()
    clamped = [parse_support(mesh, "x=0:clamped")]
    pinned = [parse_support(mesh, "x=0:pinned"), parse_support(mesh, "x=1:pinned")]
    ls = _load_set()
    from hexfem.fem.shell import solve_shell

    with kept.keep_last_model():
        res = solve_shell(st, clamped, ls.cases[0], mesh_size=0.025)
        assert kept._SLOT  # kept within the block
        other = solve_load_set(st, pinned, ls, surface=surface_of(res, st))
        assert other.solver["reused_model"] is False  # other supports: assembled afresh
        same = solve_load_set(st, clamped, ls, surface=surface_of(res, st))
        assert same.solver["reused_model"] is True
        assert not kept._SLOT  # taken once
        again = solve_load_set(st, clamped, ls, surface=surface_of(res, st))
        assert again.solver["reused_model"] is False
    np.testing.assert_allclose(same.results["ULS G"].displacement, again.results["ULS G"].displacement, rtol=0,
                               atol=1e-12 * np.abs(again.results["ULS G"].displacement).max())
    assert kept._SLOT is None
