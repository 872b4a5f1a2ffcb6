"""The stage cache cannot go stale: keys and files carry the code and library versions."""

from __future__ import annotations

import logging
import pickle

import pytest

import hexfem
from pipeline import runner
from pipeline.runner import Stage, cached_stage, environment, stage_keys
from pipeline.scene import scene_from_dict

CALLS = []


def _stage() -> Stage:
    def run(params, inputs):
        CALLS.append(params)
        return {"value": params["n"] * 2}

    return Stage("double", (), lambda scene: {"n": scene.grid.n}, run)


def test_environment_names_the_code_and_its_libraries():
    env = environment()
    assert env["hexfem"] == hexfem.__version__
    for lib in ("python", "numpy", "scipy", "scikit-fem", "gmsh"):
        assert env[lib], lib
    assert len(env["hexfem_source_sha256"]) == 64


def test_a_library_upgrade_changes_every_key(monkeypatch):
    scene = scene_from_dict({"name": "k", "grid": {"n": 9}})
    before = stage_keys([_stage()], scene)
    monkeypatch.setattr(runner, "environment", lambda: {**environment(), "numpy": "99.0"})
    after = stage_keys([_stage()], scene)
    assert before["double"] != after["double"]


def test_an_entry_of_another_version_is_recomputed_with_a_warning(tmp_path, monkeypatch, caplog):
    stage, params = _stage(), {"n": 4}
    CALLS.clear()
    out, cached, _ = cached_stage(stage, params, {}, "k1", tmp_path)
    assert (out, cached, len(CALLS)) == ({"value": 8}, False, 1)
    out, cached, _ = cached_stage(stage, params, {}, "k1", tmp_path)
    assert (out, cached, len(CALLS)) == ({"value": 8}, True, 1)

    # the same file name read by another version of the code: refused, recomputed
    monkeypatch.setattr(runner, "environment", lambda: {**environment(), "hexfem": "0.0.0"})
    with caplog.at_level(logging.WARNING, logger="hexfem"):
        out, cached, _ = cached_stage(stage, params, {}, "k1", tmp_path)
    assert (out, cached, len(CALLS)) == ({"value": 8}, False, 2)
    assert "another hexfem or library version" in caplog.text


@pytest.mark.parametrize("content", [b"not a pickle", pickle.dumps({"value": -1})])
def test_unreadable_or_headerless_entries_are_recomputed(tmp_path, content):
    stage = _stage()
    (tmp_path / "double-k2.pkl").write_bytes(content)  # garbage, or the old headerless format
    out, cached, _ = cached_stage(stage, {"n": 5}, {}, "k2", tmp_path)
    assert (out, cached) == ({"value": 10}, False)
