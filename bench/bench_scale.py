"""Accuracy-targeted analysis at real scale: the default scene at n = 36 and n = 90 through ``hexfem run``.

Issue 18's goal: the default scene (pipeline/scenes/pavilion.toml: panel boxes with two wall plies,
its own tolerances ``[analysis] tol = 0.02, stress_tol = 0.1``) at grid.n = 36 reaches
``accuracy_met = true`` within 300 s of ``hexfem run``; at n = 90 (1306 panels) with a tolerance
of 5 % within 15 min.

Each run writes the scene with ``grid.n`` (and the overrides below) into a fresh folder and runs
``python -m pipeline run SCENE -o DIR`` there as a child process (a fresh folder: its stage cache
starts empty, nothing is reused), then reads DIR/summary.json (time per stage, the report's
time, ``accuracy_met``, the estimates, DOFs) and the fem stage's cached result (the accuracy
sequence: meshes, DOFs, per-mesh mesh / assembly / solve / post seconds, the quantities, the
verdict). Recorded beside them: the load average before and after, the child's peak resident
memory and CPU seconds. ``--reference`` solves the sequence's own graded field one level beyond
its finest mesh (in this process, after the run) and gives the finest mesh's true error against
it next to the estimates: an honest estimate is at least the true error.

The scene file is not edited (its values are tuned for n = 24); overrides here are what the
larger n needs to get through fabrication (measured by running the stages up to fabrication):
- n = 36: ``fabricate.wall_height = 0.067`` (the 0.1 m walls at a mean edge of 0.13 m: 18 walls
  whose node axes cross within the wall height, bow-ties gmsh cannot mesh; 0.08 m has none;
  0.067 = 0.1 x 24 / 36 keeps the boxes' proportion to the edge) and
  ``fabricate.joint_thickness = 0.003`` (5 and 4 mm shells are too thick for the joint at
  vertex 28; 3 mm, about 5 mm x 24 / 36, fits).
- n = 90 with the default's details (``OVERRIDES[90]``: 27 mm walls, 2 mm shells, averaged axes)
  does not fabricate: the joints are refused (vertex 62 / 64), and the exact boundary axes do not
  converge (0.103 per metre after 50 iterations). Its own scene does:
  ``--scene pipeline/scenes/pavilion-90.toml`` runs a scene file as it is (its own ``grid.n``, no
  overrides): the span scaled with n, its form, walls and joints chosen by measurement (the
  file's comments), tolerances 5 %.

Writes bench/results/scale.json (runs of other n kept). Run:
``.venv/bin/python bench/bench_scale.py --n 36 --reference`` (12 minutes at a load average of 11 on
2 cores: the run 610 s, the reference 102 s);
``.venv/bin/python bench/bench_scale.py --scene pipeline/scenes/pavilion-90.toml`` (n = 90).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import re
import resource
import subprocess
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import RESULTS, write_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "pipeline" / "scenes" / "pavilion.toml"
#: The overrides each n needs (see the module docstring), as (section, key, TOML value).
OVERRIDES = {
    36: [("fabricate", "wall_height", "0.067"), ("fabricate", "joint_thickness", "0.003")],
    90: [("analysis", "tol", "0.05"), ("analysis", "stress_tol", "0.05"), ("fabricate", "axes", '"average"'),
         ("fabricate", "wall_height", "0.027"), ("fabricate", "joint_thickness", "0.002")],
}
#: Goals of issue 18 (seconds of ``hexfem run``).
GOAL_S = {36: 300.0, 90: 900.0}


def scene_text(n: int, overrides, base: Path = SCENE) -> str:
    """``base`` (pavilion.toml) with ``grid.n = n`` and ``overrides`` set (each key must exist in its section)."""
    want = {("grid", "n"): str(n)} | {(s, k): v for s, k, v in overrides}
    lines, section, done = [], None, set()
    for line in base.read_text().splitlines():
        m = re.match(r"\s*\[([^\]]+)\]\s*$", line)
        if m:
            section = m.group(1)
        m = re.match(r"(\s*)([A-Za-z_]+)\s*=", line)
        if m and (section, m.group(2)) in want:
            line = f"{m.group(1)}{m.group(2)} = {want[section, m.group(2)]}"
            done.add((section, m.group(2)))
        lines.append(line)
    missing = set(want) - done
    if missing:
        raise SystemExit(f"bench_scale: {sorted(missing)} not found in {base}")
    return "\n".join(lines) + "\n"


def scene_n(path: Path) -> int:
    """The scene file's ``grid.n``."""
    import tomllib

    return int(tomllib.loads(path.read_text())["grid"]["n"])


def fem_result(out: Path):
    """The fem stage's Analysis from the run's cache (header first, then the output)."""
    path, = sorted((out / "cache").glob("fem-*.pkl"))
    with path.open("rb") as fh:
        pickle.load(fh)
        return pickle.load(fh)


def run_scene(n: int, work: Path, base: Path | None = None) -> dict:
    """``hexfem run`` of the default scene at n (with :data:`OVERRIDES`), or of the scene file
    ``base`` as it is (its own n), into a fresh folder; its figures."""
    work.mkdir(parents=True, exist_ok=True)
    overrides = OVERRIDES.get(n, []) if base is None else []
    scene = work / f"pavilion_n{n}.toml"
    scene.write_text(scene_text(n, overrides, SCENE if base is None else base))
    out = work / f"run_n{n}"
    if out.exists():
        raise SystemExit(f"bench_scale: {out} exists; give a fresh --work folder")
    load_before = os.getloadavg()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", "pipeline", "run", str(scene), "-o", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    row = {
        "n": n, "scene": (SCENE if base is None else base).name,
        "overrides": {f"{s}.{k}": json.loads(v) for s, k, v in overrides},
        "exit_status": proc.returncode, "wall_s": wall, "goal_s": GOAL_S.get(n),
        "load_before": list(load_before), "load_after": list(os.getloadavg()),
        # the largest child so far (one run per n: run n alone for its own peak), CPU of this child only
        "peak_rss_gib": usage.ru_maxrss / 2**20,
        "child_cpu_s": usage.ru_utime + usage.ru_stime - before.ru_utime - before.ru_stime,
        "stderr_tail": proc.stderr.strip().splitlines()[-3:],
    }
    if not (out / "summary.json").is_file():
        row["failed"] = row["stderr_tail"][-1] if row["stderr_tail"] else "no summary.json"
        return row
    s = json.loads((out / "summary.json").read_text())
    m = s["metrics"]
    row |= {
        "panels": m.get("panels"), "time_s": s["time_s"], "time_breakdown_s": s["time_breakdown_s"],
        "stages_s": {k: v["time_s"] for k, v in s["stages"].items()},
        "accuracy_met": m.get("accuracy_met"), "error_estimate": m.get("error_estimate"), "dofs": m.get("dofs"),
        "passed": m.get("passed"),
    }
    row["within_goal"] = bool(row["accuracy_met"] is True and row["time_s"] <= GOAL_S.get(n, float("inf")))
    an = fem_result(out)
    ta = an.targeted
    est = ta.error_estimate()
    keys = ("level", "dofs", "h_m", "mesh_s", "assemble_s", "solve_s", "post_s", "total_s",
            "max_displacement_m", "max_von_mises_pa", "rim_h_m")
    row["accuracy"] = {
        "verdict": ta.verdict, "reason": ta.reason, "tols": est["tols"],
        "estimate": {"displacement": est["displacement"], "stress": est["stress"]},
        "estimate_kind": est.get("estimate_kind"), "fine": est["fine"], "notes": est["notes"],
        "singular_points": int(len(ta.singular.points)), "balls": int(ta.pilot.get("balls", 0)),
        "pilot": {k: ta.pilot.get(k) for k in ("dofs", "mesh_s", "assemble_s", "solve_s", "post_s", "total_s")},
        "pass_2_dofs": ta.pilot.get("pass_2", {}).get("dofs"),
        "sequence_s": ta.time_s, "meshes": [{k: r[k] for k in keys} for r in ta.rows],
        "fem_time_s": an.summary.get("time_s"),
    }
    row["_work"] = str(out)
    return row


def reference(row: dict, scene_file: Path) -> dict:
    """The finest mesh against the sequence's graded field one level beyond it (solved here)."""
    from pipeline.runner import run_stages
    from pipeline.scene import load_scene
    from pipeline.stages import _fem_params, _problem, analysed_loads, pipeline_stages

    from hexfem.fem.accuracy import quantities
    from hexfem.fem.accuracy.choice import choose_model
    from hexfem.fem.accuracy.sequence import _solve

    scene = load_scene(scene_file)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = run_stages([s for s in pipeline_stages() if s.name in ("grid", "formfind", "planarize")], scene,
                         cache_dir=None, progress=lambda msg: None)
        p = _fem_params(scene)
        _, st, sup, loads = _problem(p, run.outputs["grid"], run.outputs["planarize"].mesh)
        drive = analysed_loads(p, st, loads)
    ta = fem_result(Path(row["_work"])).targeted
    h, fld = ta.refined(1)
    t0 = time.perf_counter()
    ref = _solve(choose_model(st, tol=p["tol"], model="shell"), st, sup, drive, h=h, size_field=fld, solver="auto")
    q = quantities(ref, ta.singular, tol=ta.tols["max_von_mises"])
    out = {"dofs": int(ref.dofs), "time_s": time.perf_counter() - t0,
           "max_displacement_m": q["max_displacement"], "max_von_mises_pa": q["max_von_mises"]}
    for name, unit, short in (("max_displacement", "m", "displacement"), ("max_von_mises", "pa", "stress")):
        fine = ta.estimates[name].fine
        out[f"true_error_{short}"] = abs(fine / q[name] - 1.0)
        out[f"estimate_{short}"] = float(ta.estimates[name].gci)
        out[f"honest_{short}"] = bool(out[f"true_error_{short}"] <= ta.estimates[name].gci)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="36", help="grid.n values of the default scene, comma separated (default 36; "
                                             "90 stops at fabrication: use --scene pipeline/scenes/pavilion-90.toml)")
    ap.add_argument("--reference", action="store_true", help="also the finest mesh against one graded level further")
    ap.add_argument("--work", default="/tmp/bench_scale", help="folder for the scenes and runs (must be fresh per n)")
    ap.add_argument("--scene", type=Path, help="a scene file run as it is (its own grid.n; --n ignored), e.g. "
                                               "pipeline/scenes/pavilion-90.toml, instead of the default scene at --n")
    args = ap.parse_args(argv)
    if args.scene is not None and not args.scene.is_file():
        ap.error(f"--scene {str(args.scene)!r} is not a file")
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / "scale.json"
    old = {r["n"]: r for r in (json.loads(path.read_text()).get("runs", []) if path.is_file() else [])}
    work = Path(args.work)
    ns = [int(x) for x in args.n.split(",")] if args.scene is None else [scene_n(args.scene)]
    for n in ns:
        print(f"pavilion at n = {n} (load {os.getloadavg()[0]:.1f})", flush=True)
        row = run_scene(n, work, args.scene)
        if args.reference and "accuracy" in row:
            row["reference"] = reference(row, work / f"pavilion_n{n}.toml")
        row.pop("_work", None)
        old[n] = row
        write_results("scale", {"runs": [old[k] for k in sorted(old)],
                                "machine_note": "2 cores shared with other helpers; load averages recorded"})


if __name__ == "__main__":
    main()
