"""The stage runner: a small graph of stages with an on-disk cache keyed by their inputs."""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import pickle
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import hexfem
from hexfem.files import atomic_path, to_jsonable

from .common import versions
from .scene import Scene

__all__ = ["Stage", "Run", "cached_stage", "environment", "run_stages", "stage_keys"]

log = logging.getLogger("hexfem")

#: Layout of a cache file: a header dict, then the stage's output (one pickle each).
CACHE_FORMAT = 2


@functools.lru_cache(maxsize=1)
def environment() -> dict[str, str]:
    """What a stage's result depends on besides its parameters: the code and its libraries.

    hexfem's version, a SHA-256 of its source files (an editable checkout changes code without
    changing the version) and the versions of the libraries it computes with (python, numpy,
    scipy, scikit-fem, gmsh, pypardiso, mkl, ...). Part of every cache key, and stored in every
    cache file, so that no result of another code or library version is ever reused.
    """
    root = Path(hexfem.__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        if path.is_file() and path.suffix in (".py", ".j2"):
            digest.update(path.relative_to(root).as_posix().encode() + b"\0")
            digest.update(path.read_bytes())
    return {**versions(), "hexfem_source_sha256": digest.hexdigest()}


@dataclass(frozen=True)
class Stage:
    """One node of the pipeline.

    Attributes
    ----------
    name : str
    deps : tuple of str
        Stages whose outputs this one takes.
    params : callable(Scene) -> dict
        The scene parameters this stage depends on (and only those: they key the cache).
    run : callable(params: dict, inputs: dict[str, Any]) -> Any
        The pure computation; its result is pickled into the cache.
    version : str
        The stage's own format; the code and library versions are keyed by
        :func:`environment`, so this needs no bump when the code changes.
    """

    name: str
    deps: tuple[str, ...]
    params: Callable[[Scene], dict]
    run: Callable[[dict, dict], Any]
    version: str = "1"


@dataclass
class Run:
    """Outputs of a pipeline run and how each stage was obtained."""

    outputs: dict[str, Any] = field(default_factory=dict)
    keys: dict[str, str] = field(default_factory=dict)
    cached: dict[str, bool] = field(default_factory=dict)
    times: dict[str, float] = field(default_factory=dict)
    #: Report steps started while later stages run (:mod:`pipeline.background` jobs), by name.
    started: dict[str, Any] = field(default_factory=dict)


def _key(stage: Stage, params: dict, dep_keys: list[str]) -> str:
    blob = json.dumps(
        {"stage": stage.name, "version": stage.version, "params": to_jsonable(params),
         "deps": dep_keys, "environment": environment()},
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def stage_keys(stages: list[Stage], scene: Scene) -> dict[str, str]:
    """Cache key of every stage for a scene, without running anything."""
    keys: dict[str, str] = {}
    for stage in stages:
        keys[stage.name] = _key(stage, stage.params(scene), [keys[d] for d in stage.deps])
    return keys


def cached_stage(stage: Stage, params: dict, inputs: dict, key: str,
                 cache_dir: Path | str | None) -> tuple[Any, bool, float]:
    """Load ``cache_dir/<name>-<key>.pkl`` or compute the stage and write it (atomically).

    Returns ``(output, cached, seconds)``. The file starts with a header (cache format, stage,
    key and :func:`environment`); an entry whose header differs (another hexfem or library
    version, a file copied from elsewhere) or that cannot be read is recomputed with a
    warning; an output that cannot be pickled runs uncached with a warning. Entries of other keys are
    kept, so that variants of a scene (a sweep) share what they have in common; concurrent
    writers of one key are safe (the same bytes land by an atomic rename).
    """
    t0 = time.perf_counter()
    path = Path(cache_dir) / f"{stage.name}-{key}.pkl" if cache_dir is not None else None
    header = {"format": CACHE_FORMAT, "stage": stage.name, "key": key, "environment": environment()}
    if path is not None and path.is_file():
        try:
            with path.open("rb") as fh:
                found = pickle.load(fh)
                if found == header:
                    return pickle.load(fh), True, time.perf_counter() - t0
        except Exception:  # an unreadable cache entry is recomputed
            found = None
        log.warning("%s: cache entry %s was written by another hexfem or library version "
                    "(or is unreadable); recomputing", stage.name, path.name)
        path.unlink(missing_ok=True)
    out = stage.run(params, inputs)
    elapsed = time.perf_counter() - t0
    if path is not None:
        try:
            blob = pickle.dumps(header, protocol=pickle.HIGHEST_PROTOCOL)
            blob += pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL)
        except (TypeError, pickle.PicklingError, AttributeError) as exc:
            log.warning("%s: output not cached (%s)", stage.name, exc)
        else:
            with atomic_path(path) as tmp:
                tmp.write_bytes(blob)
    return out, False, elapsed


def run_stages(
    stages: list[Stage],
    scene: Scene,
    *,
    cache_dir: Path | None,
    progress: Callable[[str], None] | None = None,
    after: Callable[[str, Run], None] | None = None,
) -> Run:
    """Run ``stages`` (in dependency order) for ``scene``, reusing cached outputs.

    A stage re-runs when its parameters, its version or any upstream key changed (see
    :func:`cached_stage`). ``after(name, run)`` is called when a stage is done (e.g. to start
    a report step whose inputs are there).
    """
    run = Run()
    keys = stage_keys(stages, scene)
    say = progress or log.info
    for i, stage in enumerate(stages, 1):
        key = keys[stage.name]
        run.keys[stage.name] = key
        path = cache_dir / f"{stage.name}-{key}.pkl" if cache_dir is not None else None
        if path is None or not path.is_file():
            say(f"[{i}/{len(stages)}] {stage.name} ...")
        out, cached, seconds = cached_stage(
            stage, stage.params(scene), {d: run.outputs[d] for d in stage.deps}, key, cache_dir
        )
        run.outputs[stage.name], run.cached[stage.name], run.times[stage.name] = out, cached, seconds
        say(f"[{i}/{len(stages)}] {stage.name}: " + ("cached" if cached else f"{seconds:.2f} s"))
        if after is not None:
            after(stage.name, run)
    return run
