"""The scene -> report pipeline end to end: scenes, cache, report files, bad scenes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hexfem.errors import InputError
from hexfem.report.render import image_stats
from pipeline.runner import run_stages, stage_keys
from pipeline.scene import SCENES_DIR, load_scene, scene_from_dict
from pipeline.stages import pipeline_stages

SMALL = """
name = "small"
description = "a small test scene"
[grid]
n = 6
side = 3.0
[analysis]
mesh_size = 0.3
supports = ["corner-edges:clamped"]
span_limit_ratio = 1.0e6   # a deflection limit of 3 micrometres: the scene FAILs on purpose
tol = 0.1
joint_check = true
compare_models = true
[report]
image_size = [400, 300]
"""


def hexfem(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True,
                          text=True, cwd=cwd)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("run")
    scene = root / "small.toml"
    scene.write_text(SMALL)
    out = root / "out"
    proc = hexfem("run", str(scene), "-o", str(out))
    assert proc.returncode in (0, 1), proc.stderr
    return root, out, proc


def _verdict_exit(out: Path) -> int:
    """The exit status ``hexfem run`` owes its report: 0 when every check passed, else 1."""
    return 0 if json.loads((out / "summary.json").read_text())["metrics"]["passed"] else 1


def test_exit_status_follows_the_verdict(small_run):
    _, out, proc = small_run
    # on the exact node axes the walls meet their joints although the paper's e_dev is several
    # cm (4 panels, 1.5 m rise on 3 m); the small scene's deflection limit (span / 1e6) cannot be
    # met, so its run exits 1 after writing the whole report, naming that check
    summary = json.loads((out / "summary.json").read_text())
    m = summary["metrics"]
    assert m["axis_gap_max_m"] < 1e-9 and m["e_dev_max_m"] > 0.004 and not m["passed"]
    assert m["deflection_limit_m"] < 1e-5 < m["max_deflection_m"]  # span (~3 m) / 1e6
    assert proc.returncode == 1
    (verdict,) = [line for line in proc.stderr.splitlines() if "verdict FAIL" in line]
    assert "deflection" in verdict
    assert "axis gap" not in verdict and "joints and bolted wall pairs" not in verdict
    html = (out / "report.html").read_text()
    assert "walls meet their joints: axis gap" in html and "the paper&#39;s e_dev" in html
    assert (out / "report.html").is_file() and (out / "report.pdf").is_file()


def test_joint_check_of_the_panel_boxes(small_run):
    # the panel boxes' joints are checked bolt by bolt and screw by screw (no sub-model needed):
    # the check line, its section with the governing joint, a plan figure and the metrics
    _, out, _ = small_run
    m = json.loads((out / "summary.json").read_text())["metrics"]
    assert 0 < m["joint_utilisation"] < 1 and isinstance(m["joint_governing_vertex"], int)
    html = (out / "report.html").read_text()
    assert "joints and bolted wall pairs: utilisation" in html and "Joint check (connections)" in html
    assert f"the governing joint (vertex {m['joint_governing_vertex']}" in html
    assert "Not possible" not in html
    stats = image_stats(out / "fig_joints_plan.png")
    assert stats["foreground_fraction"] > 0.05 and stats["colours"] > 20


def test_builtin_scenes_validate():
    for path in SCENES_DIR.glob("*.toml"):
        scene = load_scene(path)
        assert scene.name == path.stem


def test_small_scene_end_to_end(small_run):
    _, out, proc = small_run
    html = (out / "report.html").read_text()
    for heading in ("Summary", "Scene parameters", "Hexagon net", "Form finding", "Planarization",
                    "Fabrication", "Structural check (FEM)", "Walls: the panel boxes against the panels alone",
                    "Accuracy: speed against error", "Models: speed against error", "Joint check (connections)",
                    "Timings", "Provenance"):
        assert f">{heading}</h2>" in html
    # the structure analysed is the panel boxes, with all of the bill of materials' mass
    assert "fig_fem_von_mises_below.png" in html and "stresses by part kind" in html
    # planarization's moves and the panels' shapes (issue 16), each drawn (checked below)
    assert "fig_closeness.png" in html and "fig_convexity.png" in html
    for src in [line.split('src="')[1].split('"')[0] for line in html.splitlines() if '<img src="' in line]:
        stats = image_stats(out / src)
        assert stats["foreground_fraction"] > 0.02 and stats["colours"] > 5, src
    # the interactive 3-D view beside the report, linked and embedded; the Rhino assembly
    assert (out / "viewer.html").stat().st_size > 1e6
    # the analysis's fields for ParaView (written beside the later stages, in a forked child): the
    # vertical reactions carry the analysed mass's weight (the scene's self-weight, g = 9.81 m/s^2)
    import meshio

    vtu = meshio.read(out / "results.vtu")
    mass = json.loads((out / "summary.json").read_text())["metrics"]["analysed_mass_kg"]
    assert float(vtu.point_data["reaction"][:, 2].sum()) == pytest.approx(mass * 9.81, rel=1e-9)
    assert {"displacement", "utilisation"} <= set(vtu.point_data)
    assert '<a href="viewer.html">' in html and '<iframe src="viewer.html"' in html
    import rhino3dm

    model = rhino3dm.File3dm.Read(str(out / "fabrication" / "assembly.3dm"))
    layer = {lay.Index: lay.Name for lay in model.Layers}
    text = [(layer[o.Attributes.LayerIndex], dict(o.Attributes.GetUserStrings())) for o in model.Objects]
    panel_util = [float(t["utilisation"]) for name, t in text if name == "panels"]
    fem = json.loads((out / "summary.json").read_text())["metrics"]
    # the panels carry the envelope of the ULS design utilisation, singular points included;
    # with the panel boxes the whole field's peak may lie in a wall, so the panels' largest is
    # at most the analysis's singular peak (the check itself takes the value outside the discs)
    # (the 3dm user strings carry 9 significant digits: rounding moves them by up to 5e-9 relative)
    assert 0 < max(panel_util) <= fem["peak_utilisation_singular"] * (1 + 5e-9)
    assert fem["max_utilisation"] <= fem["peak_utilisation_singular"]
    # the walls are analysed too (panel boxes): each carries its own utilisation, and the
    # largest over the panels and the walls is the whole field's peak
    wall_util = [float(t["utilisation"]) for name, t in text if name == "walls"]
    assert len(wall_util) > 0 and min(wall_util) > 0
    assert max(panel_util + wall_util) == pytest.approx(fem["peak_utilisation_singular"], rel=1e-8)  # 9 digits
    # corner-edges: the two ends of the short edge at each of the three corners
    assert [t["support"] for name, t in text if name == "supports"] == ["corner-edges:clamped"] * 6
    import pypdf

    pdf = pypdf.PdfReader(out / "report.pdf")
    assert len(pdf.pages) >= 1
    assert "Summary" in pdf.pages[0].extract_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scene"] == "small" and len(summary["scene_sha256"]) == 64
    # how far planarization moved the form, against the planarized net's own mean edge
    m = summary["metrics"]
    assert 0 < m["closeness_mean_m"] <= m["closeness_max_m"] < m["mean_edge_m"]
    assert summary["metrics"]["analysed_mass_kg"] == pytest.approx(summary["metrics"]["mass_kg"], rel=1e-12)
    assert "[1/" in proc.stderr  # progress lines


def test_second_run_uses_the_cache(small_run):
    root, out, _ = small_run
    shop = out / "fabrication"
    manifest = json.loads((shop / "manifest.json").read_text())
    assert manifest["files"] and all((shop / f).is_file() for f in manifest["files"])
    mtimes = {f: (shop / f).stat().st_mtime_ns for f in manifest["files"]}
    proc = hexfem("run", str(root / "small.toml"), "-o", str(out))
    assert proc.returncode == _verdict_exit(out), proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert all(stage["cached"] for stage in summary["stages"].values())
    # the shop files of an unchanged fabrication are not written again
    assert {f: (shop / f).stat().st_mtime_ns for f in manifest["files"]} == mtimes
    assert "shop files unchanged" in proc.stderr
    # a missing file, or --no-cache, writes them again
    step = next(f for f in manifest["files"] if f.endswith(".step"))
    (shop / step).unlink()
    proc = hexfem("run", str(root / "small.toml"), "-o", str(out))
    assert proc.returncode == _verdict_exit(out), proc.stderr
    assert (shop / step).is_file() and "shop files unchanged" not in proc.stderr


def test_cache_key_changes_only_downstream():
    scene = scene_from_dict({"name": "a", "grid": {"n": 9}})
    stages = pipeline_stages()
    base = stage_keys(stages, scene)
    changed = stage_keys(stages, scene.replace("grid.n", 12))
    assert base["grid"] != changed["grid"]
    # a parameter no stage of the list reads keeps every key
    same = stage_keys(stages, scene.replace("report.pdf", False))
    assert same == base


def test_wall_height_reruns_fabrication_onwards_only():
    scene = scene_from_dict({"name": "a", "grid": {"n": 9}})
    stages = pipeline_stages()
    base = stage_keys(stages, scene)
    changed = stage_keys(stages, scene.replace("fabricate.wall_height", 0.2))
    differs = {name for name in base if base[name] != changed[name]}
    # the analysis of the panel boxes (and the studies of it) depends on the walls; the panels
    # alone beside them do not
    assert differs == {"fabricate", "fem", "joint", "compare"}
    # with analysis.walls = false the panels alone: only the fabrication and the joint
    # sub-model (it models the bolt holes) depend on the walls
    bare = scene.replace("analysis.walls", False)
    base, changed = stage_keys(stages, bare), stage_keys(stages, bare.replace("fabricate.wall_height", 0.2))
    assert {name for name in base if base[name] != changed[name]} == {"fabricate", "joint"}
    # the node axes the walls stand on: the fabrication and everything built on the walls
    paper = stage_keys(stages, scene.replace("fabricate.axes", "average"))
    assert {name for name in paper if paper[name] != stage_keys(stages, scene)[name]} == {
        "fabricate", "fem", "joint", "compare"}
    paper_bare = stage_keys(stages, bare.replace("fabricate.axes", "average"))
    assert {name for name in base if base[name] != paper_bare[name]} == {"fabricate", "joint"}
    # the panel thickness changes the self-weight: form finding onwards, not the grid
    thicker = stage_keys(stages, scene.replace("fabricate.panel_thickness", 0.018))
    assert base["grid"] == thicker["grid"]
    assert {"formfind", "planarize", "fabricate", "fem"} <= {n for n in base if base[n] != thicker[n]}


def test_joint_check_and_model_comparison_do_not_rerun_the_analysis():
    scene = scene_from_dict({"name": "a", "grid": {"n": 9}, "analysis": {"tol": 0.05}})
    stages = pipeline_stages()
    base = stage_keys(stages, scene)
    for key, value, stage in (("analysis.joint_check", True, "joint"), ("analysis.compare_models", True, "compare"),
                              ("analysis.compare_panels", False, "panels")):
        changed = stage_keys(stages, scene.replace(key, value))
        assert {name for name in base if base[name] != changed[name]} == {stage}


def test_the_fem_stage_takes_the_fabrication_just_made(monkeypatch):
    # the FEM stage's panel boxes come from the same fabricate() call as the fabricate stage: made
    # once in a process for one set of [fabricate] parameters and one net, again for others
    import hexfem.fabrication as fabrication
    from pipeline import stages as S

    calls = []
    real = fabrication.fabricate
    monkeypatch.setattr(fabrication, "fabricate", lambda *a, **k: calls.append(k) or real(*a, **k))
    monkeypatch.setattr(S, "_LAST_FABRICATION", [])
    # rigid joints: the screwed default refuses this small net's joints (a joint on two screws)
    scene = scene_from_dict({"name": "a", "grid": {"n": 6, "side": 3.0}, "analysis": {"joints": "rigid"}})
    by = {s.name: s for s in pipeline_stages()}
    out = {}
    for name in ("grid", "formfind", "planarize", "fabricate"):
        out[name] = by[name].run(by[name].params(scene), {d: out[d] for d in by[name].deps})
    mesh = out["planarize"].mesh
    boxes = S.fem_boxes(by["fem"].params(scene), mesh)
    assert len(calls) == 1
    lower = S.fem_boxes(by["fem"].params(scene.replace("fabricate.wall_height", 0.05)), mesh)
    assert len(calls) == 2 and calls[1]["wall_height"] == 0.05
    assert lower.structure.mass_kg < boxes.structure.mass_kg  # lower walls
    moved = mesh.with_vertices(mesh.vertices + [0.0, 0.0, 0.01])
    S.fem_boxes(by["fem"].params(scene), moved)
    assert len(calls) == 3


def test_run_stages_in_memory():
    # the rigid joint model: the default (screwed) refuses this net's joints (next test)
    scene = scene_from_dict({"name": "a", "grid": {"n": 9}, "analysis": {"joints": "rigid"}})
    run = run_stages(pipeline_stages(), scene, cache_dir=None, progress=lambda s: None)
    assert run.outputs["grid"].mesh.n_faces == 10


def test_screwed_joints_refuse_a_net_they_cannot_model(tmp_path):
    # n = 9 on the default 6 m side: the default scene's joints leave some vertex with fewer than
    # three fitted screws not on one line, or edges too short for walls stopping a ply short of
    # both axes; either way the screwed model (the default) refuses it with one message naming
    # the vertex or edge and the way out, exit 2 and no report
    (tmp_path / "a.toml").write_text('name = "a"\n[grid]\nn = 9\n')
    proc = subprocess.run([sys.executable, "-m", "pipeline", "run", str(tmp_path / "a.toml"), "-o",
                           str(tmp_path / "out")], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert "joints = 'rigid'" in proc.stderr and ("vertex" in proc.stderr or "edge" in proc.stderr)
    assert not (tmp_path / "out" / "report.html").exists()


@pytest.mark.parametrize(
    "text, fragment",
    [
        ('name = "x"\n[grid]\nn = 10\n', "grid.n must be a multiple of 3, got 10"),
        ('name = "x"\n[grid]\nsides = 3\n', "unknown key grid.sides"),
        ('name = "x"\n[grid]\nn = "nine"\n', "grid.n must be an integer, got 'nine'"),
        ('name = "x"\n[grid]\nside = -1.0\n', "grid.side must be > 0.0, got -1.0"),
        ('name = "x"\n[formfind]\nmethod = "euler"\n', "formfind.method must be one of"),
        ('name = "x"\n[colour]\n', "unknown section or key 'colour'"),
        ('[grid]\nn = 9\n', "name must be"),
        ('name = "x"\n[grid\n', "not valid TOML"),
        ('name = "x"\n[analysis]\nstress_tol = 0.1\n', "analysis.stress_tol = 0.1 needs analysis.tol > 0"),
        ('name = "x"\n[analysis]\ncompare_models = true\n', "analysis.compare_models needs analysis.tol > 0"),
        ('name = "x"\n[analysis]\ntol = 0.02\nstress_tol = 0.9\n', "analysis.stress_tol must be <= 0.5"),
        ('name = "x"\n[analysis]\nsupports = ["corner-edgez:clamped"]\n',
         "selector 'corner-edgez' is not one of"),
        ('name = "x"\n[analysis]\nsupports = ["corners:hinged"]\n',
         "support components 'hinged' must be 'pinned', 'clamped'"),
        ('name = "x"\n[analysis]\nloads = ["gravity:-5x"]\n', "load 'gravity:-5x' must be"),
        ('name = "x"\n[report]\nimage_size = ["big"]\n', "report.image_size: image size must be two"),
        ('name = "x"\n[fabricate]\npanel_material = "oak"\n', "unknown material 'oak'"),
        ('name = "x"\n[fabricate]\naxes = "exact"\n', "fabricate.axes must be one of offset, average"),
        ('name = "x"\n[formfind]\nsprings = ["stretch", "torsion"]\n', "spring types must be"),
        ('name = "x"\n[planarize]\nfixed = "corner"\n', "planarize.fixed: vertex selector 'corner'"),
    ],
)
def test_bad_scene_clear_error(tmp_path, text, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_scene(path)
    assert fragment in str(info.value)
    proc = hexfem("run", str(path), "-o", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert fragment in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


def test_missing_scene_file(tmp_path):
    proc = hexfem("run", str(tmp_path / "nope.toml"))
    assert proc.returncode == 2 and "does not exist" in proc.stderr
    assert not Path(tmp_path / "reports").exists()


def test_a_missing_path_never_falls_back_to_a_builtin_scene(tmp_path):
    # the built-in pavilion exists, but a path to a missing pavilion.toml is an error
    for missing in (tmp_path / "nosuch" / "pavilion.toml", Path("pavilion.toml")):
        with pytest.raises(InputError, match="does not exist"):
            load_scene(missing)
    proc = hexfem("run", str(tmp_path / "nosuch" / "pavilion.toml"), cwd=tmp_path)
    assert proc.returncode == 2 and "does not exist" in proc.stderr and "pavilion" in proc.stderr
    assert not (tmp_path / "reports").exists()
    # a bare name is a built-in scene
    assert load_scene("pavilion").source == str(SCENES_DIR / "pavilion.toml")
