"""Load cases and combinations: EN 1990 factors, linearity, one factorisation, totals of each load."""

from __future__ import annotations

import numpy as np
import pytest

from hexfem.errors import InputError
from hexfem.fem import Structure, parse_support
from hexfem.fem.cases import planar_dome
from hexfem.fem.combinations import Combination, LoadSet, en1990, parse_combination
from hexfem.fem.loading import load_case, snow_shape_coefficient
from hexfem.fem.meshing import mesh_parts
from hexfem.fem.multiload import solve_load_set
from hexfem.fem.shell import solve_shell
from hexfem.materials import get_material
from hexfem.net.polymesh import PolyMesh


def _cases():
    return [load_case("dead", ["self-weight"]), load_case("roof", ["imposed:400"]),
            load_case("snow", ["snow:800"]), load_case("wx", ["wind:500,0"]), load_case("wy", ["wind:500,90"])]


def test_en1990_set_by_hand():
    combos = {c.name: c for c in en1990(_cases())}
    # EN 1990 (6.10) with gamma_G 1.35, gamma_Q 1.5, psi_0 snow 0.5 / wind 0.6 (Table A1.1), roof
    # imposed loads alone (EN 1991-1-1 3.3.2), wind directions alternatives, G favourable for wind
    expect = {
        "ULS G": {"dead": 1.35},
        "ULS roof": {"dead": 1.35, "roof": 1.5},
        "ULS snow": {"dead": 1.35, "snow": 1.5},
        "ULS snow + wx": {"dead": 1.35, "snow": 1.5, "wx": 1.5 * 0.6},
        "ULS snow + wy": {"dead": 1.35, "snow": 1.5, "wy": 1.5 * 0.6},
        "ULS wx": {"dead": 1.35, "wx": 1.5},
        "ULS wx + snow": {"dead": 1.35, "wx": 1.5, "snow": 1.5 * 0.5},
        "ULS wx (G favourable)": {"dead": 1.0, "wx": 1.5},
        "ULS wy": {"dead": 1.35, "wy": 1.5},
        "ULS wy + snow": {"dead": 1.35, "wy": 1.5, "snow": 0.75},
        "ULS wy (G favourable)": {"dead": 1.0, "wy": 1.5},
        "SLS G": {"dead": 1.0},
        "SLS roof": {"dead": 1.0, "roof": 1.0},
        "SLS snow": {"dead": 1.0, "snow": 1.0},
        "SLS snow + wx": {"dead": 1.0, "snow": 1.0, "wx": 0.6},
        "SLS snow + wy": {"dead": 1.0, "snow": 1.0, "wy": 0.6},
        "SLS wx": {"dead": 1.0, "wx": 1.0},
        "SLS wx + snow": {"dead": 1.0, "wx": 1.0, "snow": 0.5},
        "SLS wy": {"dead": 1.0, "wy": 1.0},
        "SLS wy + snow": {"dead": 1.0, "wy": 1.0, "snow": 0.5},
    }
    assert set(combos) == set(expect)
    for name, factors in expect.items():
        assert dict(combos[name].factors) == pytest.approx(factors, rel=1e-15), name
        assert combos[name].limit_state == name[:3].lower()
    # the scene's own factors
    c = {x.name: x for x in en1990(_cases(), gamma_g=1.2, gamma_q=1.4, psi0={"wind": 0.5})}
    assert dict(c["ULS snow + wx"].factors) == pytest.approx({"dead": 1.2, "snow": 1.4, "wx": 0.7})


def test_parse_combination_and_bad_input():
    c = parse_combination("uls:my=1.35*dead+1.5*snow + wx")
    assert (c.name, c.limit_state, dict(c.factors)) == ("my", "uls", {"dead": 1.35, "snow": 1.5, "wx": 1.0})
    for bad in ("my=1.35*dead", "uls:=1*dead", "xls:a=1*dead", "uls:a=1.35*", "uls:a=x*dead", "uls:a=-1*dead"):
        with pytest.raises(InputError):
            parse_combination(bad)
    with pytest.raises(InputError, match="'nope'"):
        LoadSet(tuple(_cases()), (Combination("c", "uls", (("nope", 1.0),)),))
    with pytest.raises(InputError, match="wind:500"):
        load_case("w", ["wind:500"])
    with pytest.raises(InputError, match="action"):
        load_case("w", ["wind:500,0"], action="storm")


def test_shortest_duration_sets_the_combination():
    ls = LoadSet(tuple(_cases()), en1990(_cases()))
    assert ls.duration(ls.combination("ULS G")) == "permanent"
    assert ls.duration(ls.combination("ULS snow + wx")) == "short-term"


@pytest.fixture(scope="module")
def dome():
    net, mesh = planar_dome(9, rise=1.2)
    st = Structure.panels(mesh, thickness=0.012, material=get_material("plywood"))
    sup = [parse_support(mesh, "corner-edges:clamped", corners=net.corner_vertices)]
    surface = mesh_parts(mesh, mesh_size=0.15)
    return mesh, st, sup, surface


def test_totals_of_each_load_from_the_geometry(dome):
    mesh, st, sup, surface = dome
    plan = float(mesh.face_vector_areas[:, 2].sum())  # every panel faces up: the plan area
    weight = float(mesh.face_areas.sum()) * 0.012 * get_material("plywood").density * 9.81
    slope = np.degrees(np.arccos(mesh.face_normals[:, 2]))
    mu = snow_shape_coefficient(slope)
    assert slope.max() < 60
    snow_total = 800 * float((mu * mesh.face_vector_areas[:, 2]).sum())
    np.testing.assert_allclose(load_case("g", ["self-weight"]).total(st), [0, 0, -weight], atol=1e-9)
    np.testing.assert_allclose(load_case("q", ["imposed:400"]).total(st), [0, 0, -400 * plan], rtol=1e-12)
    np.testing.assert_allclose(load_case("s", ["snow:800"]).total(st), [0, 0, -snow_total], rtol=1e-12, atol=1e-9)
    # EN 1991-1-3 Table 5.2 by hand
    np.testing.assert_allclose(snow_shape_coefficient([0, 30, 45, 60, 75]), [0.8, 0.8, 0.4, 0.0, 0.0])
    # a horizontal plate: the crown of the wind map, suction 0.5 q_p everywhere, lifting the plate
    flat = PolyMesh.from_faces(np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0.0]]), [[0, 1, 2, 3]])
    sf = Structure.panels(flat, thickness=0.01, material=get_material("plywood"))
    np.testing.assert_allclose(load_case("w", ["wind:600,30"]).total(sf), [0, 0, 0.5 * 600 * 2.0], atol=1e-9)
    # a vertical wall facing -x with the wind blowing towards +x: pressure 0.8 q_p pushes it along +x
    wall = PolyMesh.from_faces(np.array([[0, 0, 0], [0, 0, 1], [0, 2, 1], [0, 2, 0.0]]), [[0, 1, 2, 3]])
    sw = Structure.panels(wall, thickness=0.01, material=get_material("plywood"))
    assert sw.mesh.face_normals[0, 0] == pytest.approx(-1.0)
    np.testing.assert_allclose(load_case("w", ["wind:600,0"]).total(sw), [0.8 * 600 * 2.0, 0, 0], atol=1e-9)


def test_combinations_are_factored_sums_on_one_factorisation(dome, monkeypatch):
    mesh, st, sup, surface = dome
    x, y, z = mesh.vertices[np.argmax(mesh.vertices[:, 2])]
    cases = [load_case("dead", ["self-weight"]), load_case("roof", ["imposed:400"]),
             load_case("snow", ["snow:800", f"point:{x},{y},{z},0,0,-200"], action="snow"), load_case("wx", ["wind:500,0"])]
    combos = en1990(cases) + (parse_combination("sls:mixed=0.3*dead+2*wx+0.7*snow"),)
    ls = LoadSet(tuple(cases), combos)
    assert len(combos) > 2 * len(cases)
    import hexfem.linalg as linalg

    counts = {"factor": 0, "rhs": 0}
    orig = linalg.factorize

    class Counted:  # the factorisation, counting its right-hand sides
        def __init__(self, inner):
            self.inner = inner

        def solve(self, b, *, refinement=None):
            counts["rhs"] += 1 if np.ndim(b) == 1 else np.shape(b)[1]
            return self.inner.solve(b, refinement=refinement)

        def close(self):
            self.inner.close()

    def counted(*args, **kw):
        counts["factor"] += 1
        return Counted(orig(*args, **kw))

    monkeypatch.setattr(linalg, "factorize", counted)
    out = solve_load_set(st, sup, ls, surface=surface)
    assert counts["factor"] == 1  # one factorisation for every case and combination
    # one solve per case, plus at most three refinement steps per case
    assert len(cases) <= counts["rhs"] <= 4 * len(cases)
    assert out.solver["factorizations"] == 1 and out.solver["rhs"] == len(cases)
    monkeypatch.undo()
    for comb in (ls.combination("ULS snow + wx"), ls.combination("mixed"), ls.combination("SLS roof")):
        # the combination solved alone, by the ordinary path (its own assembly and factorisation)
        ref = solve_shell(st, sup, ls.resolve(comb, st), surface=surface)
        got = out.results[comb.name]
        scale = np.abs(ref.displacement).max()
        np.testing.assert_allclose(got.displacement, ref.displacement, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(got.reactions, ref.reactions, rtol=0, atol=1e-9 * np.abs(ref.reactions).max())
        # the feet balance the factored applied load to round-off
        total = sum(f * c.total(st) for c in cases for f in [comb.factor_of(c.name)])
        np.testing.assert_allclose(got.applied, total, rtol=1e-12, atol=1e-9)
        assert got.equilibrium_error < 1e-10
