"""``hexfem run``: the whole pipeline for one scene, cached stage by stage, and its report."""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
import time
from pathlib import Path

from hexfem.errors import InputError
from hexfem.files import to_jsonable, write_json

from ..common import add_quiet, versions
from ..reporting import build_report, run_checks, run_metrics, start_report_steps
from ..runner import run_stages
from ..scene import load_scene
from ..stages import pipeline_stages

log = logging.getLogger("hexfem")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run a scene end to end and write its report",
        description="Run grid -> formfind -> planarize -> fabricate -> FEM -> render -> report "
        "for a scene (TOML). Stage outputs are cached in DIR/cache and reused when their "
        "inputs did not change. Exit status 0 when every check of the report passes, 1 when "
        "the report's verdict is FAIL (the report is written whole), 2 on bad input.",
    )
    p.add_argument("scene", metavar="SCENE.toml", help="scene file (or the name of a built-in scene)")
    p.add_argument("-o", "--output", metavar="DIR", help="output folder (default reports/<scene>)")
    p.add_argument("--no-cache", action="store_true", help="recompute every stage")
    add_quiet(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    scene = load_scene(args.scene)
    out = Path(args.output) if args.output else Path("reports") / scene.name
    fresh = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    seen = []  # the run, for the report steps started while it ran

    def after(name, run):
        seen[:] = [run]
        start_report_steps(name, run, out, scene)

    try:
        result = run_stages(pipeline_stages(), scene,
                            cache_dir=None if args.no_cache else out / "cache", after=after)
    except InputError:  # bad input found by a stage: leave no folder this run made
        for job in (seen[0].started.values() if seen else ()):
            job.cancel()
        if fresh:
            shutil.rmtree(out, ignore_errors=True)
        raise
    report = build_report(scene, result, out, pipeline_time=time.perf_counter() - t0)
    written, timings = report.files, report.timings
    summary = {
        "scene": scene.name,
        "scene_sha256": scene.digest,
        "stages": {name: {"time_s": result.times[name], "cached": result.cached[name],
                          "key": result.keys[name]} for name in result.times},
        "metrics": run_metrics(scene, result),
        # the total the report prints (stages + rest of the pipeline + report); the document's
        # writing follows it
        "time_s": timings["total"],
        "time_breakdown_s": {k: timings[k] for k in ("stages", "other", "report")},
        "document_time_s": timings["document"],
        "files": {k: str(v) for k, v in written.items()},
        "versions": versions(),
    }
    write_json(out / "summary.json", to_jsonable(summary))
    log.info("report: %s", ", ".join(str(p) for p in written.values()))
    if not summary["metrics"]["passed"]:
        failed = [c.name for c in run_checks(result) if not c.passed]
        print(f"hexfem run: verdict FAIL ({', '.join(failed)}); the whole report is written",
              file=sys.stderr)
        return 1
    return 0
