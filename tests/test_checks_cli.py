"""`hexfem analyze` with load cases, combinations and buckling; the scene keys; bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hexfem.errors import InputError
from cli_runner import run_cli
from pipeline.scene import scene_from_dict, scene_load_set


def test_cli_load_cases_combinations_and_buckling(dome_obj, tmp_path):
    path, _, mesh = dome_obj
    out = tmp_path / "res"
    rc = run_cli(["analyze", str(path), "-o", str(out), "--supports", "corner-edges:clamped", "--mesh-size", "0.15",
                  "--load", "dead=self-weight", "--load", "snow=snow:200", "--combination", "en1990",
                  "--combination", "uls:mine=1.1*dead+1.2*snow", "--buckling", "2", "-q"])
    assert rc in (0,)
    d = json.loads((out / "results.json").read_text())
    names = set(d["combinations"])
    assert {"ULS G", "ULS snow", "SLS snow", "SLS G", "mine"} == names
    assert d["combinations"]["mine"]["factors"] == {"dead": 1.1, "snow": 1.2}
    # the resultants follow from the cases' totals (self-weight and snow on plan, by hand)
    from hexfem.fem.loading import snow_shape_coefficient
    from hexfem.materials import get_material

    weight = float(mesh.face_areas.sum()) * 0.012 * get_material("plywood").density * 9.81
    slope = np.degrees(np.arccos(mesh.face_normals[:, 2]))
    snow = 200 * float((snow_shape_coefficient(slope) * mesh.face_vector_areas[:, 2]).sum())
    np.testing.assert_allclose(d["combinations"]["mine"]["total_load_n"], [0, 0, -(1.1 * weight + 1.2 * snow)], rtol=1e-10)
    for c in d["combinations"].values():
        F = np.array([r["force_n"] for r in c["reactions"]])
        np.testing.assert_allclose(F.sum(axis=0), -np.asarray(c["total_load_n"]), atol=1e-8 * np.abs(F).max())
    b = d["buckling"]
    assert b["combination"] in {"ULS G", "ULS snow", "mine"} and len(b["load_factors"]) == 2
    solved = [v["load_factors"][0] for v in b["by_combination"].values() if v["load_factors"]]
    assert b["governing_factor"] == min(solved)
    # a combination not solved was proven (one factorisation) to buckle only above the governing factor
    for v in b["by_combination"].values():
        if not v["load_factors"]:
            assert v["certified_above"] >= b["governing_factor"] and v["iterations"] == 0
    assert d["deflection"]["combination"].startswith("SLS") and d["stress_check"]["utilisation"] == d["max_utilisation"]
    import meshio

    vtu = meshio.read(out / "results.vtu")
    assert f"buckling_mode_1:{b['combination']}" in vtu.point_data
    assert "displacement:SLS snow" in vtu.point_data


@pytest.mark.parametrize("args, words", [
    (["--load", "dead=self-weight", "--combination", "uls:x=1*nope"], "'nope'"),
    (["--load", "w=wind:500"], "wind:500"),
    (["--combination", "en1990"], "named load cases"),
    (["--load", "dead=self-weight", "--load", "pressure:5"], "pressure:5"),
    (["--load", "dead=self-weight", "--buckling", "-1"], "--buckling -1"),
    (["--load", "dead[storm]=self-weight"], "storm"),
])
def test_cli_bad_load_input_exits_2_with_one_line(dome_obj, tmp_path, capsys, args, words):
    path, _, _ = dome_obj
    rc = run_cli(["analyze", str(path), "-o", str(tmp_path / "o"), "--mesh-size", "0.3"] + args)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and words in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


def _scene(**analysis):
    return {"name": "s", "analysis": analysis}


def test_scene_load_cases_and_combinations():
    sc = scene_from_dict(_scene(load_case=[{"name": "dead", "loads": ["self-weight"]},
                                           {"name": "w", "loads": ["wind:400,0"]}],
                                combination=[{"name": "c", "limit_state": "uls", "factors": {"dead": 1.2, "w": 1.4}}],
                                gamma_q=1.4, psi0_wind=0.5))
    ls = scene_load_set(sc.analysis)
    combos = {c.name: dict(c.factors) for c in ls.combinations}
    assert combos["ULS w"] == {"dead": 1.35, "w": 1.4} and combos["c"] == {"dead": 1.2, "w": 1.4}
    only = scene_from_dict(_scene(load_case=[{"name": "dead", "loads": ["self-weight"]}], combinations="given",
                                  combination=[{"name": "c", "limit_state": "sls", "factors": {"dead": 1.0}}]))
    assert [c.name for c in scene_load_set(only.analysis).combinations] == ["c"]
    for bad, words in (
        (dict(load_case=[{"name": "dead", "loads": ["self-weight"], "colour": "red"}]), "colour"),
        (dict(load_case=[{"name": "dead", "loads": ["self-weight"]}],
              combination=[{"name": "c", "limit_state": "uls", "factors": {"live": 1.5}}]), "'live'"),
        (dict(combination=[{"name": "c", "limit_state": "uls", "factors": {"dead": 1.5}}]), "load_case"),
        (dict(load_case=[{"name": "dead", "loads": ["self-weight"]}], buckling_combinations=["ULS x"]), "ULS x"),
        (dict(load_case=[{"name": "dead", "loads": ["snow:-5"]}]), "snow:-5"),
        (dict(buckling_min_factor=0.0), "buckling_min_factor"),
    ):
        with pytest.raises(InputError, match=words):
            scene_from_dict(_scene(**bad))
