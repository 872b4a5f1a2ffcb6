"""Shared helpers for the benchmarks: timing, peak memory, JSON output, growth fits."""

from __future__ import annotations

import json
import platform
import time
import tracemalloc
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def timed(fn, *args, repeat: int = 3, **kwargs):
    """Best wall time over ``repeat`` runs and the traced peak memory of one run (bytes)."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        best = min(best, time.perf_counter() - t0)
    tracemalloc.start()
    fn(*args, **kwargs)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return out, best, peak


def growth_exponent(x, y) -> float:
    """Least-squares slope of log y against log x."""
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)[0])


def write_results(name: str, data: dict) -> Path:
    from hexfem.files import write_json
    from pipeline.common import versions

    data = {"benchmark": name, "machine": platform.machine(), "versions": versions(), **data}
    path = RESULTS / f"{name}.json"
    write_json(path, data)
    print(json.dumps({k: v for k, v in data.items() if k not in ("rows", "versions")}, indent=1))
    print(f"-> {path}")
    return path
