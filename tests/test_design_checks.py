"""Design stress checks: plywood bending and in-plane stresses against EN 1995 design values, on the
quantity outside the singular discs; the checks of analyze() under a load set."""

from __future__ import annotations

import numpy as np
import pytest

from hexfem.fem import Loads, Structure, parse_support
from hexfem.fem.analysis import analyze
from hexfem.fem.cases import MC_SS, hard_ss, square, structured_rectangle, structured_square
from hexfem.fem.combinations import LoadSet, en1990, parse_combination
from hexfem.fem.loading import load_case
from hexfem.fem.multiload import solve_load_set
from hexfem.materials import Material, PanelStrengths, get_material

# EN 1995-1-1: gamma_M = 1.2 for plywood (Table 2.3); k_mod of plywood in service classes 1 and 2
# (Table 3.1): permanent 0.60, short-term 0.90
GAMMA_M, K_PERM, K_SHORT = 1.2, 0.60, 0.90
F_M, F_T, F_C, F_V = 10e6, 9e6, 9e6, 3e6  # the plywood's declared characteristic values


def test_plywood_design_values_by_hand():
    ply = get_material("plywood")
    p = ply.panel
    assert (p.f_m_k, p.f_t_k, p.f_c_k, p.f_v_k, p.gamma_m) == (F_M, F_T, F_C, F_V, GAMMA_M)
    d = p.design("short-term")
    assert d["f_m_d"] == pytest.approx(K_SHORT * F_M / GAMMA_M) and d["f_v_d"] == pytest.approx(K_SHORT * F_V / GAMMA_M)
    assert p.design("permanent")["f_t_d"] == pytest.approx(K_PERM * F_T / GAMMA_M)
    assert "EN 636" in p.product and "EN 1995-1-1" in p.source


def _strip(nu=0.0):
    L, b, t = 1.0, 0.2, 0.02
    panel = PanelStrengths(F_M, F_T, F_C, F_V, gamma_m=GAMMA_M, service_class=1, product="test", source="test")
    mat = Material("ply0", 8e9, nu, 550.0, 12e6, panel=panel)
    mesh, surf = structured_rectangle(L, b, 40, 8)
    return L, b, t, mesh, surf, Structure.panels(mesh, thickness=t, material=mat)


@pytest.mark.parametrize("axial", [+1.0, -1.0])
def test_cantilever_root_against_beam_statics_and_the_interaction(axial):
    # clamped at x = 0; at the tip an axial force P (tension or compression) and a transverse F:
    # at the root N = P / b, M = F L / b per unit width -> sigma_N = P / (b t), sigma_M = 6 F L / (b t^2)
    L, b, t, mesh, surf, st = _strip()
    P, F = 20e3, 30.0
    y = np.linspace(0, b, 9)
    w = np.full(9, 1 / 8)
    w[[0, -1]] /= 2
    specs = [f"point:{L},{float(yy)!r},0,{float(axial * P * wi)!r},0,{float(-F * wi)!r}" for yy, wi in zip(y, w)]
    ls = LoadSet((load_case("p", specs, action="permanent"),), (parse_combination("uls:c=1*p"),))
    an = analyze(st, [parse_support(mesh, "x=0:clamped")], None, mesh_size=0.025, load_set=ls,
                 singular_radius=0.03)
    sigma_n = P / (b * t)
    sigma_m = 6 * F * L / (b * t**2)
    f_t, f_c, f_m = (K_PERM * f / GAMMA_M for f in (F_T, F_C, F_M))  # permanent: the case's duration
    chk = an.summary["combinations"]["c"]["check"]
    comp = chk["components"]
    # outside the discs around the root's two corners (support ends): the middle of the root
    assert chk["stresses_pa"]["bending_stress_pa"] == pytest.approx(sigma_m, rel=0.01)
    key = "inplane_tension_pa" if axial > 0 else "inplane_compression_pa"
    assert chk["stresses_pa"][key] == pytest.approx(sigma_n, rel=0.01)
    assert comp["utilisation_bending"] == pytest.approx(sigma_m / f_m, rel=0.01)
    # panel shear: the largest in-plane shear of a uniaxial state, sigma / 2
    assert comp["utilisation_shear"] == pytest.approx(sigma_n / 2 / (K_PERM * F_V / GAMMA_M), rel=0.01)
    # EN 1995-1-1 (6.17) in tension, (6.19) in compression (k_m = 1), or the panel shear of a
    # grain direction at 45 degrees to the force (the grain is not modelled) where it is larger
    inter = sigma_n / f_t + sigma_m / f_m if axial > 0 else (sigma_n / f_c) ** 2 + sigma_m / f_m
    expect = max(inter, sigma_n / 2 / (K_PERM * F_V / GAMMA_M))
    assert chk["utilisation"] == pytest.approx(expect, rel=0.01)
    assert an.summary["max_utilisation"] == chk["utilisation"]
    # the corners of the clamped root are singular: the peak there is reported, not checked
    assert chk["singular_peak"] >= chk["utilisation"]


def test_plate_bending_stress_against_timoshenko_and_no_membrane():
    # SS square under uniform pressure: the centre moment 0.0479 q a^2 ([TW] Table 8), so the
    # bending stress 6 M / t^2; a flat plate under pressure carries no membrane force
    a, t, q = 1.0, 0.01, 1000.0
    mesh = square(a)
    mat = get_material("plywood")
    st = Structure.panels(mesh, thickness=t, material=mat)
    ls = LoadSet((load_case("q", [f"pressure:{q}"]),), (parse_combination("uls:c=1*q"),))
    out = solve_load_set(st, hard_ss(mesh, a), ls, surface=structured_square(a, 16))
    pd = out.results["c"].point_data
    centre = int(np.argmin(np.linalg.norm(out.results["c"].points - [a / 2, a / 2, 0], axis=1)))
    assert pd["bending_stress_pa"][centre] == pytest.approx(6 * MC_SS * q * a**2 / t**2, rel=0.02)
    assert pd["inplane_tension_pa"].max() < 1e-6 * pd["bending_stress_pa"].max()
    # the short-term design bending strength (the case is 'imposed' by default: short-term)
    assert pd["utilisation_bending"][centre] == pytest.approx(
        pd["bending_stress_pa"][centre] / (K_SHORT * F_M / GAMMA_M), rel=1e-12)


def test_isotropic_parts_keep_the_von_mises_check():
    L, b, t, mesh, surf, _ = _strip()
    steel = get_material("steel")
    st = Structure.panels(mesh, thickness=t, material=steel)
    an = analyze(st, [parse_support(mesh, "x=0:clamped")], Loads(), mesh_size=0.05, singular_radius=0.03)
    chk = an.summary["stress_check"]
    assert chk["components"]["utilisation_bending"] == 0.0  # no panel strengths: von Mises only
    vm = np.maximum(an.result.point_data["von_mises_top_pa"], an.result.point_data["von_mises_bottom_pa"])
    assert chk["singular_peak"] == pytest.approx(vm.max() / steel.strength, rel=0.05)


def test_analyze_checks_sls_deflection_and_uls_stress(tmp_path):
    # the deflection limit is checked under the SLS combinations, the stress under the ULS ones
    L, b, t, mesh, surf, st = _strip()
    cases = [load_case("dead", ["self-weight"]), load_case("roof", ["imposed-surface:1000"])]
    ls = LoadSet(tuple(cases), en1990(cases))
    an = analyze(st, [parse_support(mesh, "x=0:clamped")], None, mesh_size=0.05, load_set=ls, span_limit_ratio=250)
    s = an.summary
    combos = s["combinations"]
    assert s["deflection_combination"] == "SLS roof"  # the largest of the SLS ones
    assert s["max_deflection_m"] == pytest.approx(combos["SLS roof"]["max_displacement_m"])
    assert s["stress_check"]["combination"] == "ULS roof"
    # linearity across combinations: ULS roof = 1.35 dead + 1.5 roof, SLS roof = dead + roof
    d_uls = an.result.point_data["displacement:ULS roof"]
    d_g = an.result.point_data["displacement:ULS G"] / 1.35
    d_sls = an.result.point_data["displacement:SLS roof"]
    np.testing.assert_allclose(d_uls, 1.35 * d_g + 1.5 * (d_sls - d_g), atol=1e-9 * np.abs(d_uls).max())
    # the feet: one root, carrying each combination's total
    for name, c in combos.items():
        (r,) = c["reactions"]
        np.testing.assert_allclose(r["force_n"], -np.asarray(c["total_load_n"]), atol=1e-9 * np.abs(c["total_load_n"]).max())
