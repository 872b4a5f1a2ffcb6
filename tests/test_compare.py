"""Speed against error of the models beside an accuracy-targeted sequence (hexfem.fem.compare)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from hexfem.errors import InputError
from hexfem.fem import Loads, Structure, parse_support
from hexfem.fem.accuracy import targeted_analysis
from hexfem.fem.cases import WC_CL, square
from hexfem.fem.compare import compare_models
from hexfem.materials import Material

NU = 0.3
MAT = Material("steel", 200e9, NU, 7800.0, 250e6)


@pytest.fixture(scope="module")
def comparison():
    a, t, q = 1.0, 0.01, 1000.0
    mesh = square(a)
    st = Structure.panels(mesh, thickness=t, material=MAT)
    sup = [parse_support(mesh, "boundary:clamped")]
    loads = Loads(self_weight=False, pressure=q)
    ta = targeted_analysis(st, sup, loads, tol=0.05)
    cmp = compare_models(st, sup, loads, ta, shell_sizes=(0.25, 0.125), solid_sizes=(0.25, 0.125))
    D = MAT.E * t**3 / (12 * (1 - NU**2))
    return ta, cmp, WC_CL * q * a**4 / D


def test_rows_hold_the_sequence_the_alternatives_and_the_chosen_mesh(comparison):
    ta, cmp, _ = comparison
    seq = [r for r in cmp.rows if r["in_sequence"]]
    assert [r["level"] for r in seq] == [r["level"] for r in ta.rows]
    assert [r["dofs"] for r in seq] == [r["dofs"] for r in ta.rows]
    alt = [r for r in cmp.rows if not r["in_sequence"]]
    assert [(r["series"], r["mesh_size_m"]) for r in alt] == [
        ("shell MITC4, uniform", 0.25), ("shell MITC4, uniform", 0.125),
        ("solid TetP2, uniform", 0.25), ("solid TetP2, uniform", 0.125)]
    last = ta.rows[-1]
    assert cmp.chosen["series"] == "chosen" and cmp.chosen["dofs"] == last["dofs"]
    assert cmp.chosen["max_von_mises_pa"] == last["max_von_mises_pa"]
    assert all(r["time_s"] > 0 and r["dofs"] > 0 for r in cmp.rows)


def test_errors_against_each_models_reference(comparison):
    # The shell's reference (the sequence one graded mesh further) against the closed forms
    # of the clamped square plate, [TW] Table 35 (nu = 0.3): centre deflection
    # 0.00126532 q a^4 / D (Taylor & Govindjee's digits) and edge-middle moment
    # M = 0.0513 q a^2, whose surface stress sigma = 6 M / t^2 (with sigma_y = nu sigma_x at
    # the clamped edge) has the von Mises value sigma sqrt(1 - nu + nu^2). Mindlin adds about
    # +0.2 % to the deflection at a/t = 100.
    _, cmp, w_ref = comparison
    a, t, q = 1.0, 0.01, 1000.0
    s_ref = 6 * 0.0513 * q * a**2 / t**2 * np.sqrt(1 - NU + NU**2)
    ref = cmp.references["shell"]
    d_ref = abs(ref["max_displacement_m"] / w_ref - 1)
    d_sig = abs(ref["max_von_mises_pa"] / s_ref - 1)
    assert d_ref < 5e-3 and d_sig < 1e-2  # measured 0.08 % and 0.25 %
    # every reported error is the error against the closed form, up to how far the model's
    # reference is from it (|e_ref - e_closed| <= (1 + e) d for e = |v / r - 1|, d = |r / c - 1|);
    # two TetP2 meshes cannot give a converged limit, so the solids use the shell's reference
    assert cmp.references["solid"] == cmp.references["shell"] and cmp.model_difference == {}
    for r in cmp.rows + [cmp.chosen]:
        e_w = abs(r["max_displacement_m"] / w_ref - 1)
        e_s = abs(r["max_von_mises_pa"] / s_ref - 1)
        assert abs(r["error_max_displacement"] - e_w) <= (1 + e_w) * d_ref + 1e-12, r["series"]
        assert abs(r["error_max_von_mises"] - e_s) <= (1 + e_s) * d_sig + 1e-12, r["series"]
        assert r["error"] == max(r["error_max_displacement"], r["error_max_von_mises"])
    # uniform refinement reduces both models' errors; the chosen mesh meets the sequence's
    # tolerance against the closed forms too
    for series in ("shell MITC4, uniform", "solid TetP2, uniform"):
        coarse, fine = [r for r in cmp.rows if r["series"] == series]
        assert fine["error"] < coarse["error"]
    assert abs(cmp.chosen["max_displacement_m"] / w_ref - 1) < 0.05
    assert abs(cmp.chosen["max_von_mises_pa"] / s_ref - 1) < 0.05


def test_front_over_the_alternatives_and_the_chosen_mesh(comparison):
    _, cmp, _ = comparison
    ranked = [r for r in cmp.rows if not r["in_sequence"]] + [cmp.chosen]
    t = np.array([r["time_s"] for r in ranked])
    e = np.array([r["error"] for r in ranked])
    for i, r in enumerate(ranked):
        beaten = np.any((t <= t[i]) & (e <= e[i]) & ((t < t[i]) | (e < e[i])))
        assert r["on_front"] == (not beaten)
    assert not any(r["on_front"] for r in cmp.rows if r["in_sequence"])
    d = cmp.to_dict()
    assert len(d["rows"]) == len(cmp.rows) and d["chosen"]["series"] == "chosen"


def test_needs_a_sequence():
    mesh = square()
    st = Structure.panels(mesh, thickness=0.01, material=MAT)
    with pytest.raises(InputError, match="sequence"):
        compare_models(st, [parse_support(mesh, "boundary:clamped")], Loads(), SimpleNamespace(rows=[]))
