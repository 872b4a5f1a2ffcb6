"""Design sweeps: spec parsing, the Pareto front, and sweeps on a local dask cluster against
the same variants run one by one (same numbers, shared stages once, failures recorded)."""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
import logging
import os
import pickle
import re
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from hexfem.errors import ConvergenceError, InputError
from pipeline.reporting import run_metrics
from pipeline.runner import Stage, run_stages, stage_keys
from pipeline.scene import scene_from_dict
from pipeline.stages import pipeline_stages
from pipeline.sweep import (
    load_sweep,
    make_spec,
    pareto_front,
    parse_values,
    run_sweep,
    scene_toml,
    start_local_cluster,
    variant_failures,
)

import cloudpickle  # noqa: E402  (a dependency of distributed: the sweep extra, which make setup installs)
import distributed  # noqa: E402,F401  (missing: the suite fails here, it does not skip)

# Functions of this module (the counting and failing stages) travel to the dask workers by
# value: the workers cannot import a test module.
cloudpickle.register_pickle_by_value(sys.modules[__name__])

TINY = {
    "name": "tiny",
    "description": "a tiny sweep scene",
    "grid": {"n": 6, "side": 3.0},
    # coarse nets fold sharply: a loose e_dev limit lets the tiny variants pass their checks
    "fabricate": {"edev_limit": 0.5},
    # the rigid joint model: the tiny nets' edges (34 mm at n = 9) are too short for the screwed
    # model's walls, which stop a ply short of each node axis (refused, tests/test_pipeline.py);
    # the sweep's machinery is what these tests check
    "analysis": {"mesh_size": 0.3, "joints": "rigid"},
    "report": {"pdf": False, "image_size": [300, 200]},
}
SAFE_ID = re.compile(r"^[A-Za-z0-9.+=_-]+$")


def _close(got, want, rel=1e-7) -> bool:
    """``got == want`` with every float compared to ``rel`` of the largest number in ``want`` (nested
    dicts and lists: a reaction component at round-off beside 500 N ones is compared at 500 N's scale)."""
    def numbers(x):
        if isinstance(x, dict):
            return [n for v in x.values() for n in numbers(v)]
        if isinstance(x, (list, tuple)):
            return [n for v in x for n in numbers(v)]
        return [abs(x)] if isinstance(x, float) else []

    scale = max(numbers(want), default=0.0)

    def same(g, w):
        if isinstance(w, dict):
            return isinstance(g, dict) and g.keys() == w.keys() and all(same(g[k], w[k]) for k in w)
        if isinstance(w, (list, tuple)):
            return isinstance(g, (list, tuple)) and len(g) == len(w) and all(same(a, b) for a, b in zip(g, w))
        if isinstance(w, float):
            return g == pytest.approx(w, rel=rel, abs=rel * scale)
        return g == w

    return same(got, want)


def tiny(**sections):
    data = json.loads(json.dumps(TINY))
    for k, v in sections.items():
        data.setdefault(k, {}).update(v)
    return scene_from_dict(data)


def hexfem(*args, cwd=None, env=None):
    return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True, text=True,
                          cwd=cwd, env={**os.environ, **(env or {})})


# ---------------------------------------------------------------------- stages for the tests
def _counted(run, log_file, name, params, inputs):
    with open(log_file, "a") as fh:  # one short appended line per computation
        fh.write(f"{name}\n")
    return run(params, inputs)


def counting(stages, log_file):
    """The same stages (same cache keys) writing a line to ``log_file`` each time one computes."""
    return [dataclasses.replace(s, run=functools.partial(_counted, s.run, str(log_file), s.name))
            for s in stages]


def _boom(params, inputs):
    if inputs["grid"].n == 9:
        raise ConvergenceError("boom: residual 3.2e-02 after 5 iterations (tolerance 1e-08)")
    return "fine"


def with_failing_stage(stages, log_file):
    boom = Stage("boom", ("grid",), lambda scene: {}, _boom)
    return counting(stages + [boom], log_file)


def same(a, b, where="output"):
    """Deep comparison of stage outputs; timing diagnostics differ between runs and are skipped.

    Floats to 1e-7 relative: a dask worker runs BLAS on one thread, this process on several,
    so sums may be taken in another order (and threaded PARDISO is not bitwise reproducible:
    the solvers' refinement counts are skipped). Quantities that are round-off by nature (a sum of
    reactions that should be 0, residuals, equilibrium errors) are compared to 1e-9 absolute
    (1 nN, 1 nm), which is far below any figure the report prints.
    """
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            if not re.search(r"time|timing|elapsed|duration", f.name):
                same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, np.ndarray):
        assert a.shape == b.shape and a.dtype == b.dtype, where
        if np.issubdtype(a.dtype, np.floating):
            np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-9, err_msg=where)
        else:
            np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        solver = re.search(r"solver'?\]?$", where) is not None
        for k in a:
            # a solver's refinement count is a diagnostic of its path: threaded PARDISO is not
            # bitwise reproducible, so one more refinement step may reach the same round-off
            if solver and k in ("iterations", "refinement_steps", "steps"):
                continue
            if not re.search(r"time|timing|elapsed|duration", str(k)):
                same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{where}[{i}]")
    elif isinstance(a, float):
        assert b == pytest.approx(a, rel=1e-7, abs=1e-9, nan_ok=True), where
    elif hasattr(a, "__dict__") and not callable(a):
        same(vars(a), vars(b), where)
    else:
        assert a == b, where


# ---------------------------------------------------------------------- the spec
def test_parse_values():
    # linspace, ends included: start + i (stop - start) / (count - 1)
    assert parse_values("0.009:0.018:4") == [0.009, 0.012, 0.015, 0.018]
    assert parse_values("1:2:1") == [1.0]
    assert parse_values("9,12,15") == [9, 12, 15]
    assert parse_values("newton, dr") == ["newton", "dr"]
    assert parse_values('"corners","boundary"') == ["corners", "boundary"]
    assert parse_values("true,false") == [True, False]
    assert parse_values('["stretch"], ["stretch", "bend"]') == [["stretch"], ["stretch", "bend"]]
    assert parse_values(".5,1e-3") == [0.5, 0.001]
    for bad in ("1:2:x", "1:2:0"):
        with pytest.raises(InputError, match="range"):
            parse_values(bad)


def test_product_ids_and_invalid_combinations():
    base = tiny()
    spec = make_spec(base, vary={"grid.n": [6, 9, 10, 9],
                                 "fabricate.panel_thickness": parse_values("0.009:0.018:4"),
                                 "formfind.rise": [1]})
    # Cartesian product in the order given, duplicates removed: 3 x 4 x 1
    assert len(spec.variants) == 12
    assert spec.keys == ("grid.n", "fabricate.panel_thickness", "formfind.rise")
    assert [v.overrides["grid.n"] for v in spec.variants[::4]] == [6, 9, 10]
    assert [v.overrides["fabricate.panel_thickness"] for v in spec.variants[:4]] == \
        [0.009, 0.012, 0.015, 0.018]
    ids = [v.id for v in spec.variants]
    assert len(set(ids)) == 12 and all(SAFE_ID.match(i) for i in ids)
    assert ids[0].startswith("n=6_panel_thickness=0.009_rise=1_")
    assert ids == [v.id for v in make_spec(base, vary={"grid.n": [6, 9, 10],
                   "fabricate.panel_thickness": [0.009, 0.012, 0.015, 0.018],
                   "formfind.rise": [1.0]}).variants]  # stable, 1 and 1.0 are one value
    good = spec.variants[0].scene
    assert good.grid.n == 6 and good.fabricate.panel_thickness == 0.009 and good.formfind.rise == 1.0
    assert isinstance(good.formfind.rise, float)
    bad = [v for v in spec.variants if v.overrides["grid.n"] == 10]
    assert len(bad) == 4 and all(v.scene is None and "multiple of 3" in v.error for v in bad)


@pytest.mark.parametrize("vary, fragment", [
    ({"grid.m": [6]}, "unknown scene parameter 'grid.m'; [grid] has n, side"),
    ({"colour.n": [6]}, "use SECTION.KEY with SECTION one of grid"),
    ({"grid.n": parse_values("6:12:5")}, "grid.n is an integer parameter; 7.5 is not an integer"),
    # millimetres typed with their unit: a word, not a number (exit 2, not a variant failure)
    ({"fabricate.panel_thickness": parse_values("12mm")},
     "fabricate.panel_thickness is a number (SI units: metres, newtons); '12mm' is not"),
    ({"formfind.invert": parse_values("1")}, "formfind.invert is true or false; 1 is not"),
])
def test_bad_keys_are_input_errors(vary, fragment):
    with pytest.raises(InputError) as info:
        make_spec(tiny(), vary=vary)
    assert fragment in str(info.value)


def test_sweep_file_and_scene_toml_round_trip(tmp_path):
    (tmp_path / "tiny.toml").write_text(scene_toml(tiny()))
    (tmp_path / "sweep.toml").write_text(
        'scene = "tiny.toml"\n'
        '[set]\nreport.image_size = [320, 240]\n'
        '[vary]\ngrid.n = [6, 9]\n"fabricate.panel_thickness" = {start = 0.01, stop = 0.02, count = 3}\n'
        '[[variant]]\nformfind.rise = 1.0\n[[variant]]\nformfind.rise = 2.0\nformfind.method = "dr"\n')
    spec = load_sweep(tmp_path / "sweep.toml")
    assert len(spec.variants) == 2 * 2 * 3
    assert spec.keys == ("formfind.rise", "formfind.method", "grid.n", "fabricate.panel_thickness")
    assert all(v.scene.report.image_size == [320, 240] for v in spec.variants)
    assert {v.scene.formfind.method for v in spec.variants if v.scene.formfind.rise == 2.0} == {"dr"}
    # --vary replaces the file's range for that key; --set overrides [set]
    spec = load_sweep(tmp_path / "sweep.toml", vary=["grid.n=12"], fixed=["report.pdf=true"])
    assert len(spec.variants) == 2 * 1 * 3 and all(v.scene.report.pdf for v in spec.variants)
    with pytest.raises(InputError, match="both by a"):
        load_sweep(tmp_path / "sweep.toml", vary=["formfind.rise=1,2"])
    # a variant's scene.toml reads back to the same scene
    from pipeline.scene import load_scene

    v = spec.variants[-1]
    (tmp_path / "v.toml").write_text(scene_toml(v.scene))
    assert load_scene(tmp_path / "v.toml").digest == v.scene.digest


def test_pareto_front_and_checks():
    # by construction: (3, 4) is dominated by (2, 3); (5, 5) by everything; the two (2, 3)
    # do not dominate each other; NaN is never on the front
    x = [1, 2, 3, 4, 2, 5, np.nan]
    y = [5, 3, 4, 1, 3, 5, 0]
    assert pareto_front(x, y).tolist() == [True, True, False, True, True, False, False]
    scene = tiny(fabricate={"edev_limit": 0.004})
    assert variant_failures(scene, {"max_utilisation": None, "mass_kg": None}) == []
    assert variant_failures(scene, {"max_utilisation": 1.0}) == []
    assert variant_failures(scene, {"max_utilisation": 1.25}) == ["max utilisation 1.25 > 1"]
    assert variant_failures(scene, {"max_deflection_m": 0.03, "deflection_limit_m": 0.024}) == \
        ["deflection 30 mm > limit 24 mm"]
    # the walls missing their joints fail a variant; the paper's e_dev alone does not
    assert variant_failures(scene, {"axis_gap_max_m": 0.005}) == ["axis gap 5 mm > limit 4 mm"]
    assert variant_failures(scene, {"axis_gap_max_m": 1e-13, "e_dev_max_m": 0.005}) == []
    assert variant_failures(scene, {"passed": False}) == ["a report check failed"]


# ---------------------------------------------------------------------- on a local cluster
@pytest.fixture(scope="module")
def client():
    c, cluster = start_local_cluster(2)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def four(client, tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep4")
    spec = make_spec(tiny(), vary={"grid.n": [6, 9], "formfind.rise": [1.0, 1.5]})
    log_file = root / "computed.log"
    # reports are checked in test_command_line (they cost more than the tiny stages)
    result = run_sweep(spec, root / "out", client=client, reports=False,
                       stages=counting(pipeline_stages(), log_file), progress=lambda s: None)
    return spec, result, log_file


def test_sweep_gives_the_numbers_of_single_runs(four):
    spec, result, _ = four
    assert len(result.records) == 4 and len(result.passed) == 4, result.failed
    out = result.out_dir
    stages = pipeline_stages()
    for v in spec.variants:
        rec = result.records[v.id]
        alone = run_stages(stages, v.scene, cache_dir=None, progress=lambda s: None)
        expected = run_metrics(v.scene, alone)
        for k, value in expected.items():
            # numbers to 1e-7 relative at any depth (the reactions are nested lists): a worker
            # process may run the sparse solver on another thread count, which moves round-off
            assert _close(rec["metrics"][k], value), (v.id, k, rec["metrics"][k], value)
        assert rec["stage_keys"] == stage_keys(stages, v.scene) == alone.keys
        for name, key in alone.keys.items():
            with (out / "cache" / f"{name}-{key}.pkl").open("rb") as fh:
                header = pickle.load(fh)  # the cache file: header, then the stage's output
                assert (header["stage"], header["key"]) == (name, key)
                same(pickle.load(fh), alone.outputs[name], f"{v.id}:{name}")
    with (out / "sweep.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["variant"] for r in rows] == [v.id for v in spec.variants]
    assert {"mass_kg", "max_utilisation", "max_deflection_m", "deflection_limit_m", "e_dev_max_m",
            "planarity_max", "panels", "time_s", "grid.n", "formfind.rise"} <= set(rows[0])
    # hexagons of the net: 3 k (k - 1) / 2 + 1 with k = n / 3 (closed form, see test_grid)
    assert [int(r["panels"]) for r in rows] == [3 * k * (k - 1) // 2 + 1 for k in (2, 2, 3, 3)]


def test_shared_stages_are_computed_once(four):
    spec, result, log_file = four
    stages = pipeline_stages()
    keys = [stage_keys(stages, v.scene) for v in spec.variants]
    distinct = {s.name: len({k[s.name] for k in keys}) for s in stages}
    assert distinct["grid"] == 2  # formfind.rise does not change the grid: shared by 2 variants
    assert Counter(log_file.read_text().split()) == distinct
    assert result.stage_tasks == sum(distinct.values()) < result.stage_refs == 4 * len(stages)
    assert len(list((result.out_dir / "cache").glob("*.pkl"))) == sum(distinct.values())


def test_resume_skips_finished_variants(four, client):
    spec, result, log_file = four
    before = log_file.read_text()
    again = run_sweep(spec, result.out_dir, client=client, reports=False,
                      stages=counting(pipeline_stages(), log_file), progress=lambda s: None)
    assert all(r.get("resumed") for r in again.records.values()) and again.stage_tasks == 0
    # an interrupted sweep: one variant without metrics.json is run again, from the cache
    lost = spec.variants[2].id
    (result.out_dir / "variants" / lost / "metrics.json").unlink()
    again = run_sweep(spec, result.out_dir, client=client, reports=False,
                      stages=counting(pipeline_stages(), log_file), progress=lambda s: None)
    assert [vid for vid, r in again.records.items() if not r.get("resumed")] == [lost]
    assert all(s["cached"] for s in again.records[lost]["stages"].values())
    assert again.records[lost]["metrics"] == result.records[lost]["metrics"]
    assert log_file.read_text() == before  # nothing recomputed


def warm_cache(four, folder: Path) -> Path:
    """A copy of the 4-variant sweep's stage cache (saves recomputing what it computed)."""
    shutil.copytree(four[1].out_dir / "cache", folder / "cache")
    return folder / "cache"


def test_failing_variants_are_recorded_not_fatal(client, four, tmp_path):
    spec = make_spec(tiny(), vary={"grid.n": [6, 9, 10], "formfind.rise": [1.0, 1.5]})
    warm_cache(four, tmp_path / "out")
    log_file = tmp_path / "computed.log"
    stages = with_failing_stage(pipeline_stages(), log_file)
    said = []
    result = run_sweep(spec, tmp_path / "out", client=client, stages=stages, progress=said.append,
                       reports=False)
    status = {v.overrides["grid.n"]: result.records[v.id] for v in spec.variants}
    assert status[6]["status"] == "ok"
    assert status[9]["status"] == "failed" and status[9]["kind"] == "convergence"
    assert status[9]["reason"].startswith("boom: residual")
    assert status[10]["status"] == "failed" and status[10]["kind"] == "input"
    assert "grid.n must be a multiple of 3, got 10" in status[10]["reason"]
    assert len(result.passed) == 2 and len(result.failed) == 4
    # the failing stage is shared by the two n = 9 variants: it ran once
    assert Counter(log_file.read_text().split())["boom"] == 2  # n = 6 and n = 9
    assert any("failed (convergence): boom" in s for s in said)
    assert any(s.startswith("sweep: 6/6 done (4 failed)") for s in said)
    with (tmp_path / "out" / "sweep.csv").open() as fh:
        rows = {r["variant"]: r for r in csv.DictReader(fh)}
    assert rows[status[9]["variant"]]["reason"].startswith("boom")
    # recorded failures are finished variants; --retry-failed runs them again
    again = run_sweep(spec, tmp_path / "out", client=client, stages=stages, progress=lambda s: None,
                      reports=False)
    assert again.stage_tasks == 0
    again = run_sweep(spec, tmp_path / "out", client=client, stages=stages, progress=lambda s: None,
                      retry_failed=True, reports=False)
    assert sorted(r["variant"] for r in again.records.values() if not r.get("resumed")) == \
        sorted(v.id for v in spec.variants if v.overrides["grid.n"] != 6)


def test_utilisation_above_one_fails_and_pareto_plots(four, tmp_path, monkeypatch):
    # serial (in this process), so that a stand-in for the FEM metrics can be patched in:
    # mass = panels kg, utilisation = panels / 5 -> n = 6 (4 panels) passes, n = 9 (10) fails;
    # the three variants as an explicit list
    import pipeline.reporting as reporting

    real = reporting.run_metrics

    def metrics(scene, run):
        m = real(scene, run)
        m.update(mass_kg=float(m["panels"]), max_utilisation=m["panels"] / 5,
                 axis_gap_max_m=0.001 * scene.formfind.rise)
        return m

    monkeypatch.setattr(reporting, "run_metrics", metrics)
    spec = make_spec(tiny(), variants=[{"grid.n": 6, "formfind.rise": 1.0},
                                       {"grid.n": 6, "formfind.rise": 1.5},
                                       {"grid.n": 9, "formfind.rise": 1.0}])
    warm_cache(four, tmp_path)
    result = run_sweep(spec, tmp_path, serial=True, progress=lambda s: None, reports=False)
    by = {(v.overrides["grid.n"], v.overrides["formfind.rise"]): result.records[v.id]
          for v in spec.variants}
    assert by[6, 1.0]["status"] == by[6, 1.5]["status"] == "ok"
    assert by[9, 1.0]["kind"] == "check" and by[9, 1.0]["reason"] == "max utilisation 2 > 1"
    assert result.best["variant"] == by[6, 1.0]["variant"]
    summary = json.loads((tmp_path / "sweep.json").read_text())
    # mass against utilisation: (4, 0.8) twice, (10, 2) -> the n = 6 pair is the front;
    # against the axis gap: (4, 0.001) dominates (4, 0.0015) and (10, 0.001)
    assert sorted(summary["pareto_utilisation"]) == sorted([by[6, 1.0]["variant"], by[6, 1.5]["variant"]])
    assert summary["pareto_axis_gap"] == [by[6, 1.0]["variant"]]
    from hexfem.report.render import image_stats

    for png in ("pareto_mass_utilisation.png", "pareto_mass_axis_gap.png"):
        assert image_stats(tmp_path / png)["colours"] > 5


def test_command_line(client, four, tmp_path):
    (tmp_path / "tiny.toml").write_text(scene_toml(tiny()))
    (tmp_path / "sweep.toml").write_text('scene = "tiny.toml"\n[vary]\n"formfind.rise" = [1.0, 1.5]\n')
    cache = warm_cache(four, tmp_path / "shared")
    address = client.scheduler.address
    proc = hexfem("sweep", "sweep.toml", "--scheduler", address, "-o", "out", "--cache-dir", str(cache),
                  cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert summary["stages_computed"] == 0 and not (tmp_path / "out" / "cache").exists()
    html = (tmp_path / "out" / "sweep.html").read_text()
    for row in summary["rows"]:
        assert f'href="{row["report"]}"' in html
        report = tmp_path / "out" / row["report"]
        assert report.is_file() and "Scene parameters" in report.read_text()
        assert (report.parent / "metrics.json").is_file() and (report.parent / "scene.toml").is_file()
    assert "sweep: 2/2 done (0 failed)" in proc.stderr and "Traceback" not in proc.stderr
    assert len(list(csv.DictReader((tmp_path / "out" / "sweep.csv").open()))) == 2

def test_command_line_errors(tmp_path, capsys, monkeypatch):
    # in this process (cli.main), to save three interpreter start-ups
    import dask

    from pipeline.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text(scene_toml(tiny()))

    def hexfem_here(*args):
        try:
            code = main(list(args))
        finally:
            logging.getLogger("hexfem").handlers.clear()  # it wrote to the captured stderr
        return code, capsys.readouterr().err

    # no variant passes: exit 1, the reason on stderr; a bad key: exit 2, one line, no output
    code, err = hexfem_here("sweep", "tiny.toml", "--vary", "grid.n=10", "--serial", "-o", "bad")
    assert code == 1 and "grid.n must be a multiple of 3" in err
    code, err = hexfem_here("sweep", "tiny.toml", "--vary", "grid.m=6", "-o", "bad2")
    assert code == 2 and "unknown scene parameter 'grid.m'" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "bad2").exists()
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code, err = hexfem_here("sweep", "tiny.toml", "--scheduler", "tcp://127.0.0.1:9", "-o", "bad3")
    assert code == 2 and "cannot connect" in err and not (tmp_path / "bad3").exists()
    code, err = hexfem_here("sweep", "tiny.toml", "--vary", "fabricate.panel_thickness=12mm",
                            "-o", "bad4")
    assert code == 2 and "'12mm' is not" in err and not (tmp_path / "bad4").exists()


def test_a_sweep_without_distributed_says_what_to_install(monkeypatch):
    from pipeline.sweep.cluster import start_local_cluster

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(InputError, match=r"pip install 'hexfem\[sweep\]'.*--serial"):
        start_local_cluster(1)


def test_interrupted_sweep_writes_what_it_has_and_resumes(four, tmp_path):
    spec = make_spec(tiny(), vary={"formfind.rise": [1.0, 1.5]})
    warm_cache(four, tmp_path)

    def stop_after_first(line):
        if line.startswith("sweep: 1/2 done"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, tmp_path, serial=True, progress=stop_after_first, reports=False)
    with (tmp_path / "sweep.csv").open() as fh:
        assert [r["status"] for r in csv.DictReader(fh)] == ["ok", "pending"]
    again = run_sweep(spec, tmp_path, serial=True, progress=lambda s: None, reports=False)
    first, second = (again.records[v.id] for v in spec.variants)
    assert first.get("resumed") and not second.get("resumed") and second["status"] == "ok"
    assert not (tmp_path / "variants" / first["variant"] / "report.html").exists()
