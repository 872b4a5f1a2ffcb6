"""`make report` of the default pavilion from scratch with a warm venv: where the time goes.

Runs ``python -m pipeline run SCENE -o TMP`` (what ``make report`` runs, into a fresh
folder so that no stage comes from a cache) and reads its summary.json: the wall time of every
stage, the report (figures, viewer, shop files, HTML and PDF: the total less the stages), the
verdict and the failed checks. Beside it, in the same process and just before, a reference run
of a small scene (n = 6, 3 m, panels alone, tol 10 %: the tests' scene without its studies), so
that the default's time is also given as a ratio to it (the machine is shared; the ratio is the
figure that travels). The goal of issue 16: the default within 90 s on this 2-core machine.

Also read from the run's cache (a fresh folder: nothing comes from it, every stage writes it):
where the FEM stage's time goes - the accuracy sequence per mesh (meshing, assembly, solve,
post), the load set on the analysed mesh (assembly, factorisation, solves, buckling, post), the
buckling screen and every buckling solve (solves, shift, seconds) - and the load average of the
machine before and after (it is shared: the ratio to the reference is the figure that travels,
``ratio_to_goal`` the wall time over the 90 s goal on this machine as it was).

Every run's CPU time (user + system of ``hexfem run`` and its children: the forked shop files and
MKL's threads) beside its wall time: on a shared machine the CPU seconds move far less with the
load than the wall (``ratio_to_reference_cpu``). And what the run computed, to compare codes by:
the utilisation, deflection and buckling factors of the analysis and the SHA-256 of every
fabrication file (the manifest, which names the code's cache keys, left out).

``--against DIR`` runs the same scene with the checkout in DIR as well (its ``pipeline`` and
``hexfem`` on PYTHONPATH, e.g. a worktree of main), alternating with this one in every repeat,
and writes the medians of both, their wall and CPU ratios and whether the results agree (to
``RESULT_RTOL``) and the fabrication files are the same bytes.

Writes bench/results/report.json. Run: ``.venv/bin/python bench/bench_report.py``
(``--scene`` another scene, ``--repeat`` K runs of each, alternating; ``--against DIR``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pickle
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import write_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GOAL_S = 90.0
#: Relative difference up to which two codes' results count as the same (round-off of the
#: threaded factorisations and refinement: 1e-11 ... 1e-13 measured).
RESULT_RTOL = 1e-8

REFERENCE = """
name = "reference"
description = "bench reference: a small scene, panels alone"
[grid]
n = 6
side = 3.0
[analysis]
mesh_size = 0.3
supports = ["corner-edges:clamped"]
tol = 0.1
walls = false
buckling_modes = 0
[report]
image_size = [400, 300]
"""


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_scene(scene: Path, out: Path, root: Path = ROOT) -> dict:
    """One ``hexfem run`` of the checkout ``root`` into ``out``: wall and CPU time, stage times,
    report time, verdict, results."""
    env = dict(os.environ, PYTHONPATH=str(root))
    c0, t0 = _children_cpu(), time.perf_counter()
    # a fresh output folder: no stage comes from its cache, and the FEM stage's output lands there
    proc = subprocess.run([sys.executable, "-m", "pipeline", "run", str(scene), "-o", str(out), "--quiet"],
                          capture_output=True, text=True, cwd=root, env=env)
    wall = time.perf_counter() - t0
    cpu = _children_cpu() - c0
    if proc.returncode not in (0, 1):  # 1: a FAIL verdict, the report is written whole
        raise SystemExit(f"{scene}: exit {proc.returncode}\n{proc.stderr}")
    summary = json.loads((out / "summary.json").read_text())
    stages = {k: v["time_s"] for k, v in summary["stages"].items()}
    metrics = summary["metrics"]
    # "hexfem run: verdict FAIL (check, check); the whole report is written"
    failed = [_top_level(line.split("verdict FAIL (", 1)[1].rsplit("); the whole report", 1)[0])
              for line in proc.stderr.splitlines() if "verdict FAIL (" in line]
    fem = fem_breakdown(out)
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "pipeline_s": summary["time_s"],
        "stages_s": stages,
        "report_s": summary["time_s"] - sum(stages.values()),
        "startup_s": wall - summary["time_s"],
        "passed": bool(metrics["passed"]),
        "failed_checks": failed[0] if failed else [],
        "metrics": {k: metrics[k] for k in ("closeness_max_m", "closeness_mean_m", "mean_edge_m")
                    if k in metrics},
        "fem": fem,
        "results": {"max_utilisation": metrics.get("max_utilisation"),
                    "max_deflection_m": metrics.get("max_deflection_m"),
                    "buckling": (fem or {}).get("load_factors"), "buckling_screen": (fem or {}).get("buckling_screen")},
        "fabrication_sha256": _digests(out / "fabrication"),
    }


def _digests(folder: Path) -> dict:
    """SHA-256 of every file under ``folder`` but the manifest (it names the code's cache keys)."""
    if not folder.is_dir():
        return {}
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != "manifest.json"}


def _same(a, b) -> bool:
    """Results equal to RESULT_RTOL (nested dicts and lists of numbers)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return abs(a - b) <= RESULT_RTOL * max(abs(a), abs(b))
    return a == b


def _top_level(names: str) -> list[str]:
    """'a, b (c, d)' -> ['a', 'b (c, d)']: the check names of the verdict line (commas inside brackets kept)."""
    out, depth, cur = [], 0, ""
    for ch in names:
        depth += (ch == "(") - (ch == ")")
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    return out + [cur.strip()] if cur.strip() else out


def fem_breakdown(out: Path) -> dict | None:
    """Where the FEM stage's time went, from its cached Analysis (None without one)."""
    files = sorted((out / "cache").glob("fem-*.pkl"))
    if not files:
        return None
    with files[0].open("rb") as fh:
        pickle.load(fh)  # the header
        an = pickle.load(fh)
    s = an.summary
    keys = ("dofs", "mesh_s", "assemble_s", "solve_s", "post_s", "total_s")
    seq = [{k: r[k] for k in keys if k in r} for r in s.get("sequence", [])]
    pilot = s.get("pilot") or {}
    pilots = [{k: pilot[k] for k in keys if k in pilot}] + [
        {k: v[k] for k in keys if k in v} for n, v in pilot.items() if n.startswith("pass_")]
    b = s.get("buckling") or {}
    return {
        "time_s": s.get("time_s"),
        "pilot": pilots if pilot else [],
        "sequence": seq,
        "checks_s": s.get("checks_time_s"),
        "load_set_s": (s.get("load_set_solver") or {}).get("time_s"),
        "load_set_dofs": (s.get("load_set_solver") or {}).get("free_dofs"),
        # the load set on the accuracy sequence's chosen mesh took its operator and factorisation
        "load_set_reused_model": (s.get("load_set_solver") or {}).get("reused_model"),
        "buckling_screen": (b.get("screen") or {}),
        "buckling": {n: {"load_factors": d["load_factors"], "solves": d["iterations"], "time_s": d["time_s"],
                         "shift": d.get("shift"), "shifts_refused": d.get("shifts_refused", [])}
                     for n, d in (b.get("by_combination") or {}).items()},
        "load_factors": {n: d["load_factors"] for n, d in (b.get("by_combination") or {}).items()},
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(ROOT / "pipeline" / "scenes" / "pavilion.toml"))
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--against", metavar="DIR", help="another checkout to run the scene with as well, alternating")
    args = ap.parse_args(argv)
    other = Path(args.against).resolve() if args.against else None
    if other is not None and not (other / "pipeline" / "__main__.py").is_file():
        raise SystemExit(f"--against {args.against}: no checkout of hexfem there (pipeline/__main__.py missing)")
    scene = Path(args.scene).resolve()
    runs, refs, others = [], [], []
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ref_scene = tmp / "reference.toml"
        ref_scene.write_text(REFERENCE)
        for k in range(args.repeat):
            refs.append(run_scene(ref_scene, tmp / f"ref{k}"))
            # this code and the other in turn, the other first every second repeat
            order = [("this", ROOT), ("other", other)] if other is not None else [("this", ROOT)]
            for which, root in (order if k % 2 == 0 else order[::-1]):
                row = run_scene(scene, tmp / f"{which}{k}", root) | {"load_average": list(os.getloadavg())}
                (runs if which == "this" else others).append(row)
            line = f"run {k + 1}: {runs[-1]['wall_s']:.1f} s, {runs[-1]['cpu_s']:.1f} s CPU"
            if others:
                line += f" (against: {others[-1]['wall_s']:.1f} s, {others[-1]['cpu_s']:.1f} s CPU)"
            print(line + f"; reference {refs[-1]['wall_s']:.1f} s, {refs[-1]['cpu_s']:.1f} s CPU", file=sys.stderr)
    wall = statistics.median(r["wall_s"] for r in runs)
    cpu = statistics.median(r["cpu_s"] for r in runs)
    ref = statistics.median(r["wall_s"] for r in refs)
    ref_cpu = statistics.median(r["cpu_s"] for r in refs)
    last = runs[-1]
    against = None
    if others:
        o_wall = statistics.median(r["wall_s"] for r in others)
        o_cpu = statistics.median(r["cpu_s"] for r in others)
        commit = subprocess.run(["git", "-C", str(other), "log", "-1", "--format=%h %s"], capture_output=True,
                                text=True).stdout.strip()
        against = {"checkout": str(other), "commit": commit, "wall_s": o_wall, "cpu_s": o_cpu,
                   "ratio_wall": wall / o_wall, "ratio_cpu": cpu / o_cpu,
                   "ratio_to_reference": o_wall / ref, "ratio_to_reference_cpu": o_cpu / ref_cpu,
                   "same_results": all(_same(r["results"], o["results"]) for r, o in zip(runs, others)),
                   "same_fabrication_files": all(r["fabrication_sha256"] == o["fabrication_sha256"]
                                                 for r, o in zip(runs, others)),
                   "results": others[-1]["results"]}
    write_results("report", {
        "scene": str(scene.relative_to(ROOT)) if scene.is_relative_to(ROOT) else str(scene),
        "goal_s": GOAL_S,
        "wall_s": wall,
        "within_goal": wall <= GOAL_S,
        "ratio_to_goal": wall / GOAL_S,
        "load_average": {"before": list(load_before), "after": list(os.getloadavg()), "cores": os.cpu_count()},
        "cpu_s": cpu,
        "reference_wall_s": ref,
        "reference_cpu_s": ref_cpu,
        "ratio_to_reference": wall / ref,
        "ratio_to_reference_cpu": cpu / ref_cpu,
        "results": last["results"],
        "against": against,
        "stages_s": last["stages_s"],
        "fem": last["fem"],
        "report_s": last["report_s"],
        "startup_s": last["startup_s"],
        "passed": last["passed"],
        "failed_checks": last["failed_checks"],
        "metrics": last["metrics"],
        "rows": {"runs": runs, "references": refs, "against": others},
    })
    return 0


if __name__ == "__main__":
    sys.exit(main())
