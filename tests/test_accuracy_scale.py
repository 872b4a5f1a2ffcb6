"""Accuracy at scale and by default: singular strengths, verdicts, DOF budgets, the default
``hexfem analyze`` against closed forms, the solid's first mesh, honest estimates against finer
references (issue 18).

References
----------
[W]  M. L. Williams, "Stress singularities resulting from various boundary conditions in angular
     corners of plates in extension", J. Appl. Mech. 19 (1952) 526-528: free-free wedge,
     sin(lambda alpha) + lambda sin(alpha) = 0; lambda = 0.5 at a crack (360 degrees) and
     0.5445 at 270 degrees (the values every fracture text tabulates).
[TW] Timoshenko & Woinowsky-Krieger, Theory of Plates and Shells (1959), sec. 30: Navier's
     double sine series of the simply supported rectangle under uniform load.
[M]  R. D. Mindlin (1951): the shear-deformable plate; for simple support w_M = w_K + M / (kappa G t)
     per Fourier term (kappa = 5/6).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hexfem.errors import ConvergenceWarning, InputError
from hexfem.fem import Loads, Structure, parse_support
from hexfem.fem.accuracy import grid_convergence, quantities, singular_set, targeted_analysis
from hexfem.fem.accuracy.sequence import solid_dofs, verdict
from hexfem.fem.accuracy.singular import wedge_exponent
from hexfem.materials import get_material
from hexfem.net.polymesh import PolyMesh

STEEL = get_material("steel")
ROOT = Path(__file__).resolve().parents[1]


def navier_ss_centre(a: float, t: float, q: float, E: float, nu: float, *, kappa: float = 5 / 6,
                     terms: int = 199) -> float:
    """Centre deflection in m of a simply supported square a x a of thickness t under q ([TW], [M]).

    Each odd (m, n) term of the load q_mn = 16 q / (pi^2 m n) gives the Kirchhoff deflection
    q_mn / (D k^4) plus Mindlin's shear part q_mn / (kappa G t k^2), k^2 = pi^2 (m^2 + n^2) / a^2.
    """
    m = np.arange(1, terms + 1, 2, dtype=float)[:, None]
    n = m.T
    D = E * t**3 / (12 * (1 - nu**2))
    G = E / (2 * (1 + nu))
    k2 = np.pi**2 * (m**2 + n**2) / a**2
    qmn = 16 * q / (np.pi**2 * m * n)
    sign = np.sin(m * np.pi / 2) * np.sin(n * np.pi / 2)
    return float((sign * qmn * (1 / (D * k2**2) + 1 / (kappa * G * t * k2))).sum())


# ---------------------------------------------------------------------- singular strengths
def test_wedge_exponents_are_williams_roots():
    # [W]: the crack and the 270-degree corner; no singularity up to 180 degrees
    lam = wedge_exponent(np.radians([360.0, 270.0, 180.0, 120.0]))
    assert lam[0] == pytest.approx(0.5, abs=1e-9)
    assert lam[1] == pytest.approx(0.5445, abs=5e-5)
    assert lam[2:].tolist() == [1.0, 1.0]
    # every root satisfies the characteristic equation, and grows as the notch closes
    alpha = np.radians(np.linspace(190, 350, 9))
    lam = wedge_exponent(alpha)
    assert np.all(np.abs(np.sin(lam * alpha) + lam * np.sin(alpha)) < 1e-12)
    assert np.all(np.diff(lam) < 0) and np.all((lam > 0.5) & (lam < 1))


def test_a_free_notch_is_strong_and_a_simply_supported_corner_mild():
    # The L-shaped part clamped along x = 0: its 270-degree free corner is strong at any
    # tolerance (lambda 0.5445: the stress changes by (1 - lambda) ln 2 = 32 % from r to 2 r);
    # the simply supported square's 90-degree corners are mild (Kirchhoff: w ~ r^2 sin 2 theta
    # near a corner, a constant twist: lambda = pi / alpha - 1 = 1).
    L = PolyMesh.from_faces(np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0.0]]),
                            [[0, 1, 2, 3, 4, 5]])
    s = singular_set(Structure.panels(L, thickness=0.01, material=STEEL), [parse_support(L, "x=0:clamped")], Loads())
    at = np.all(np.isclose(s.points, [1, 1, 0]), axis=1)
    assert s.exponents[at] == pytest.approx(0.5445, abs=5e-5) and s.strong(0.02)[at].all()
    sq = PolyMesh.from_faces(np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0.0]]), [[0, 1, 2, 3]])
    s = singular_set(Structure.panels(sq, thickness=0.01, material=STEEL), [parse_support(sq, "boundary:pinned")],
                     Loads())
    assert s.kinds.tolist() == ["support-corner"] * 4
    assert s.exponents.tolist() == [1.0] * 4 and not s.strong(0.02).any()
    # a point force is the strongest (sigma ~ 1 / r)
    s = singular_set(Structure.panels(sq, thickness=0.01, material=STEEL), [parse_support(sq, "boundary:pinned")],
                     Loads(point_loads=[[1.0, 1.0, 0.0, 0.0, 0.0, -1.0]]))
    assert s.exponents[s.kinds == "point-load"].tolist() == [0.0]


# ---------------------------------------------------------------------- verdicts
def test_verdicts_met_not_met_and_not_estimable():
    tols = {"max_displacement": 0.02, "max_von_mises": 0.02}
    conv = grid_convergence([0.4, 0.2, 0.1], [1.0 - 0.01 * 16, 1.0 - 0.01 * 4, 1.0 - 0.01], theoretical_order=2.0)
    two = grid_convergence([0.2, 0.1], [0.999, 0.9995], theoretical_order=2.0)
    one = grid_convergence([0.1], [1.0])
    div = grid_convergence([0.4, 0.2, 0.1], [1.0, 1.1, 1.3], theoretical_order=2.0)
    # three meshes, f = 1 - h^2: GCI 1.25 * 0.03 / 0.99 / 3 = 1.26 % <= 2 %
    v, met, reason = verdict({"max_displacement": conv, "max_von_mises": conv}, tols, tols)
    assert (v, met) == ("met", True) and "3-mesh GCI, safety factor 1.25" in reason
    # two meshes: Roache's safety factor 3, labelled, and it can be met
    v, met, reason = verdict({"max_displacement": two, "max_von_mises": two}, tols, tols)
    assert (v, met) == ("met", True) and "two-mesh estimate, safety factor 3" in reason
    v, met, reason = verdict({"max_displacement": conv, "max_von_mises": one}, tols, tols)
    assert (v, met) == ("not estimable", None) and "one usable mesh" in reason
    v, met, reason = verdict({"max_displacement": conv, "max_von_mises": div}, tols, tols)
    assert (v, met) == ("not estimable", None) and "not shrinking" in reason
    v, met, _ = verdict({"max_displacement": conv, "max_von_mises": conv}, tols | {"max_von_mises": 0.01}, tols)
    assert (v, met) == ("not met", False)


# ---------------------------------------------------------------------- the default analyze
def _square_obj(tmp_path, a=2.0):
    p = tmp_path / "plate.obj"
    p.write_text(f"v 0 0 0\nv {a} 0 0\nv {a} {a} 0\nv 0 {a} 0\nf 1 2 3 4\n")
    return p


def _analyze(*args):
    return subprocess.run([sys.executable, "-m", "pipeline", "analyze", *map(str, args)], capture_output=True,
                          text=True, cwd=ROOT)


def test_default_analyze_is_accuracy_targeted_at_two_percent(tmp_path):
    # The plate: simply supported 2 m square of 10 mm steel under 1 kPa. At the old
    # default mesh (a quarter of the edge) it came out 9 % low; by default now the analysis is
    # targeted at 2 %: the deflection is within 2 % of Navier's series with Mindlin's shear term
    # (computed here), and its estimate is honest (the true error is below it). The largest
    # stress outside the corner discs is not verified within the default six meshes, and must
    # say so: it sits at the rims of the soft simple support's corners and keeps moving with the
    # mesh (13.08 / 13.48 / 13.49 / 13.93 / 13.78 MPa at 18k / 36k / 68k / 149k / 271k DOFs,
    # measured with max_levels = 9), so the former "met" at 18k DOFs with a last-step GCI of
    # 0.79 % was not honest (3 % below the next meshes); the data range (observed orders above
    # the element's, Eca & Hoekstra 2014) now bounds it: "not met", naming the stress.
    obj = _square_obj(tmp_path)
    r = _analyze(obj, "-o", tmp_path / "out", "--thickness", 0.01, "--material", "steel",
                 "--supports", "boundary:pinned", "--load", "pressure:1000")
    assert r.returncode == 0, r.stderr
    d = json.loads((tmp_path / "out" / "results.json").read_text())
    e = d["error_estimate"]
    assert e["tol"] == 0.02 and e["meshes"] == len(d["sequence"]) >= 3
    w = navier_ss_centre(2.0, 0.01, 1000.0, STEEL.E, STEEL.nu)
    err = abs(d["max_deflection_m"] / w - 1)
    assert err <= 0.02
    assert e["displacement"] <= 0.02
    # (plus the soft support's own difference from [M]'s hard one: the pinned edges' boundary
    # layer, which the finer meshes of the continued sequence resolve: their deflection creeps
    # from 0.017 % to 0.28 % above the hard value between 18k and 271k DOFs, measured)
    assert err <= e["displacement"] + 0.003
    vm = [row["max_von_mises_pa"] for row in d["sequence"]]
    assert e["stress"] >= 1.25 * (max(vm[-3:]) - min(vm[-3:])) / vm[-1] - 1e-12 or e["stress"] > 0.02
    assert e["verdict"] == "met" if e["stress"] <= 0.02 else (e["verdict"] == "not met" and d["accuracy_met"] is False
                                                             and "max_von_mises" in e["reason"])
    assert ("accuracy met" if e["verdict"] == "met" else "accuracy not met") in r.stderr


def test_an_explicit_mesh_size_is_one_mesh_without_an_estimate(tmp_path):
    obj = _square_obj(tmp_path)
    r = _analyze(obj, "-o", tmp_path / "out", "--thickness", 0.01, "--material", "steel",
                 "--supports", "boundary:pinned", "--load", "pressure:1000", "--mesh-size", 0.5)
    assert r.returncode == 0, r.stderr
    d = json.loads((tmp_path / "out" / "results.json").read_text())
    assert d["error_estimate"] is None and d["accuracy_met"] is None and "sequence" not in d
    lines = [x for x in r.stderr.splitlines() if "no error estimate was made" in x]
    assert len(lines) == 1 and "--mesh-size 0.5" in lines[0]
    # and the default it replaced was far off (the issue: 9 % low at h = a / 4)
    w = navier_ss_centre(2.0, 0.01, 1000.0, STEEL.E, STEEL.nu)
    assert abs(d["max_deflection_m"] / w - 1) > 0.02


# ---------------------------------------------------------------------- budgets and the solid
def test_max_dofs_is_a_budget_for_every_mesh():
    # No mesh of the sequence (pilot and adaptive passes included) is solved above max_dofs:
    # meshes are counted before assembly; a first mesh too fine for three meshes is coarsened.
    sq = PolyMesh.from_faces(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]), [[0, 1, 2, 3]])
    st = Structure.panels(sq, thickness=0.01, material=STEEL)
    sup = [parse_support(sq, "boundary:clamped")]
    with pytest.warns(ConvergenceWarning):
        ta = targeted_analysis(st, sup, Loads(self_weight=False, pressure=1000.0), tol=1e-5, model="shell",
                               mesh_size=0.02, max_dofs=20_000)
    dofs = [r["dofs"] for r in ta.rows] + [ta.pilot["dofs"]]
    assert max(dofs) <= 20_000
    assert any("coarsened" in n for n in ta.notes)
    assert ta.verdict == "not met" and "raise max_dofs" in ta.notes[-1]
    with pytest.raises(InputError, match="max_dofs"):
        targeted_analysis(st, sup, Loads(), tol=0.02, max_dofs=0)


def test_solid_dof_count_predicted_before_assembly():
    # the thin solid's DOFs from its mid-surface (vertices and edges of the prisms split into
    # three tetrahedra) equal what the solid model assembles
    from hexfem.fem.solid import solve_solid
    from hexfem.fem.solid_mesh import mesh_mid_surface

    sq = PolyMesh.from_faces(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]), [[0, 1, 2, 3]])
    st = Structure.panels(sq, thickness=0.02, material=STEEL)
    mid = mesh_mid_surface(sq, mesh_size=0.2)
    tri = np.asarray(mid.triangles)
    edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1), axis=0)
    res = solve_solid(st, [parse_support(sq, "boundary:pinned")], Loads(), mesh_size=0.2)
    assert solid_dofs(len(mid.points), len(edges)) == res.dofs


def test_the_solid_starts_from_the_tolerance_and_the_thickness():
    # A 1 m simply supported square, 10 mm (a/t = 100), as TetP2 solids at 2 %: the first mesh is
    # sized from the tolerance and the thickness (it used to be the finest that fitted, 3 t, and
    # stop after one mesh); the sequence reaches the tolerance within a few 10^4 DOFs and the
    # deflection is within 2 % of Navier-Mindlin (hard support: the solid's pinned edge).
    sq = PolyMesh.from_faces(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]), [[0, 1, 2, 3]])
    st = Structure.panels(sq, thickness=0.01, material=STEEL)
    ta = targeted_analysis(st, [parse_support(sq, "boundary:pinned")], Loads(self_weight=False, pressure=1000.0),
                           tol=0.02, model="solid", quantities_wanted=("max_displacement",))
    assert ta.chosen["element"] == "solid-tetp2"
    assert ta.rows[0]["dofs"] < 20_000 and ta.rows[-1]["dofs"] < 150_000
    assert ta.verdict == "met" and len(ta.rows) >= 3
    w = navier_ss_centre(1.0, 0.01, 1000.0, STEEL.E, STEEL.nu)
    err = abs(ta.result.max_displacement / w - 1)
    assert err <= 0.02


# ---------------------------------------------------------------------- honest against a finer reference
def test_l_shaped_panel_estimate_against_a_finer_reference():
    # The L-shaped panel clamped along x = 0 under 1 kPa: its 270-degree free corner is strong
    # and hot (the largest stress outside its disc lies on the rim next to it). The targeted
    # analysis at 2 % meets the tolerance; the graded sequence continued two levels further (four
    # times the elements) is the reference: the chosen mesh's errors against it are within the
    # tolerance and within the estimates (plus the reference's own estimated error).
    from hexfem.fem.accuracy.sequence import _solve

    L = PolyMesh.from_faces(np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0.0]]),
                            [[0, 1, 2, 3, 4, 5]])
    st = Structure.panels(L, thickness=0.01, material=STEEL)
    sup = [parse_support(L, "x=0:clamped")]
    load = Loads(self_weight=False, pressure=1000.0)
    ta = targeted_analysis(st, sup, load, tol=0.02)
    assert ta.verdict == "met", ta.notes
    assert ta.pilot["balls"] >= 1
    h, fld = ta.refined(2)
    from hexfem.fem.accuracy.choice import choose_model

    ref = _solve(choose_model(st, tol=0.02, model="shell"), st, sup, load, h=h, size_field=fld, solver="auto")
    q = quantities(ref, ta.singular, tol=0.02)
    for name, key in (("max_displacement", "max_displacement"), ("max_von_mises", "max_von_mises")):
        e = ta.estimates[name]
        err = abs(e.fine / q[key] - 1)
        assert err <= 0.02, (name, err)
        # the reference is r^2 finer: its own error about gci / r^(2 p) <= gci / 4
        assert err <= 1.25 * e.gci + 1e-4, (name, err, e.gci)


def test_the_model_comparison_keeps_to_the_budget():
    # the model comparison solved 504k and 557k DOFs against a 400k budget (the issue): now every
    # run is counted before assembly and left out above max_dofs, the reference included
    from hexfem.fem.compare import compare_models

    sq = PolyMesh.from_faces(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]), [[0, 1, 2, 3]])
    st = Structure.panels(sq, thickness=0.02, material=STEEL)
    sup = [parse_support(sq, "boundary:clamped")]
    load = Loads(self_weight=False, pressure=1000.0)
    ta = targeted_analysis(st, sup, load, tol=0.05, passes=1)
    budget = int(1.2 * ta.rows[-1]["dofs"])
    lines = []
    cmp = compare_models(st, sup, load, ta, shell_sizes=[0.2, 0.05, 0.01], solid_sizes=[0.2, 0.02],
                         progress=lines.append, max_dofs=budget)
    assert max(r["dofs"] for r in cmp.rows) <= budget
    assert sum("left out" in x for x in lines) >= 2  # the 1 cm shell and the 2 cm solid
    assert any("reference = the chosen mesh" in x or "reference one graded" in x for x in lines)


def test_round_off_in_the_geometry_moves_the_estimates_within_their_bounds():
    # The issue: two scenes 1.25e-7 m apart in geometry gave stress GCI 3.3 % ("not met") and
    # 1.5 % ("met"). gmsh's unstructured meshes are not continuous in the geometry (here the
    # first mesh has 1710 against 1842 DOFs), so the estimates of two such scenes scatter; what
    # must hold is that they agree within their own bounds: the L-shaped panel and the same panel
    # with every vertex moved by up to 1.25e-7 m give the same verdict, and their finest values
    # differ by less than the sum of their estimates (measured: displacement 0.07 % apart against
    # estimates 0.71 % and 0.40 %; stress 0.22 % against 0.73 % and 0.20 %). The fields change
    # continuously with the pilot's values (hotness ramps, lukewarm balls), so the scatter comes
    # from the mesh generator alone. A scene whose estimate sits at its tolerance can still
    # fall either side of it: the verdict is as sharp as the estimate, not sharper.
    L0 = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0.0]])
    rng = np.random.default_rng(7)
    out = []
    for verts in (L0, L0 + rng.uniform(-1.25e-7, 1.25e-7, L0.shape) * [1, 1, 0]):
        L = PolyMesh.from_faces(verts, [[0, 1, 2, 3, 4, 5]])
        st = Structure.panels(L, thickness=0.01, material=STEEL)
        out.append(targeted_analysis(st, [parse_support(L, "x=0:clamped")], Loads(self_weight=False, pressure=1000.0),
                                     tol=0.02))
    a, b = out
    assert a.verdict == b.verdict == "met"
    for name in ("max_displacement", "max_von_mises"):
        ea, eb = a.estimates[name], b.estimates[name]
        assert abs(ea.fine / eb.fine - 1) <= ea.gci + eb.gci, name
