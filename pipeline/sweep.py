"""Design sweeps: variants of a scene run as one task graph, shared stages computed once."""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import logging
import math
import os
import re
import time
import uuid
import tomllib
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from hexfem.errors import ConvergenceError, InputError
from hexfem.files import atomic_dir, atomic_path, to_jsonable, write_json

from .runner import Run, Stage, cached_stage, stage_keys
from .scene import Scene, load_scene, scene_from_dict

__all__ = [
    "Variant",
    "SweepSpec",
    "SweepResult",
    "StageResult",
    "parse_values",
    "parse_assignment",
    "make_spec",
    "load_sweep",
    "variant_failures",
    "pareto_front",
    "run_sweep",
    "write_summary",
    "scene_toml",
    "start_local_cluster",
    "METRIC_COLUMNS",
]

log = logging.getLogger("hexfem")
TEMPLATE_DIR = Path(__file__).resolve().parent / "templates"

# Columns of the table, in this order; metrics the pipeline adds later are appended after them.
METRIC_COLUMNS = ("panels", "mass_kg", "max_utilisation", "max_deflection_m", "deflection_limit_m",
                  "deflection_ratio", "axis_gap_max_m", "e_dev_max_m", "planarity_max")
_SWEEP_KEYS = ("scene", "set", "vary", "variant")
_RANGE = re.compile(r"^\s*([^:,]+):([^:,]+):([^:,]+)\s*$")
_UNSAFE = re.compile(r"[^A-Za-z0-9.+-]+")
# Failures that would recur on a re-run; anything else (a worker that died) is retried.
_PERSISTENT = ("input", "convergence", "check", "error")


# ====================================================================== the sweep spec
@dataclass(frozen=True)
class Variant:
    """One point of the sweep: its id, the values it sets, and its scene (None if invalid)."""

    id: str
    overrides: dict
    scene: Scene | None
    error: str | None = None


@dataclass(frozen=True)
class SweepSpec:
    """The base scene, the varied parameters (table column order) and every variant."""

    base: Scene
    keys: tuple[str, ...]
    variants: tuple[Variant, ...]
    source: str | None = None


def _scalar(text: str) -> Any:
    text = text.strip()
    if not text:
        raise InputError("empty value in a list of values")
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word: a string


def parse_values(text: str) -> list:
    """``a,b,c`` (TOML values or bare words) or ``start:stop:count`` (evenly spaced).

    >>> parse_values("0.009:0.018:4")
    [0.009, 0.012, 0.015, 0.018]
    """
    m = _RANGE.match(text)
    if m:
        try:
            start, stop, count = float(m[1]), float(m[2]), int(m[3])
        except ValueError:
            raise InputError(f"range {text!r} must be START:STOP:COUNT with numbers and an "
                             "integer count") from None
        if count < 1 or not (math.isfinite(start) and math.isfinite(stop)):
            raise InputError(f"range {text!r}: COUNT must be >= 1 and the ends finite")
        return [float(f"{v:.12g}") for v in np.linspace(start, stop, count)]
    try:
        values = tomllib.loads(f"v = [{text}]")["v"]
    except tomllib.TOMLDecodeError:
        values = [_scalar(s) for s in text.split(",")]
    if not values:
        raise InputError(f"no values in {text!r}")
    return values


def _default(base: Scene, key: str) -> Any:
    data = base.to_dict()
    section, dot, name = key.partition(".")
    sections = [k for k, v in data.items() if isinstance(v, dict)]
    if not dot or section not in sections:
        raise InputError(f"{key!r} is not a scene parameter: use SECTION.KEY with SECTION one of "
                         f"{', '.join(sections)}")
    if name not in data[section]:
        raise InputError(f"unknown scene parameter {key!r}; [{section}] has "
                         f"{', '.join(data[section])}")
    return data[section][name]


def _coerce(key: str, values: list, default: Any) -> list:
    """Integral floats for integer parameters (ranges give floats), integers for float ones
    as floats; duplicates removed."""
    out, seen = [], set()
    for v in values:
        if isinstance(default, int) and not isinstance(default, bool) and isinstance(v, float):
            if not v.is_integer():
                raise InputError(f"{key} is an integer parameter; {v!r} is not an integer")
            v = int(v)
        elif isinstance(default, float) and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        tag = json.dumps(v, sort_keys=True, default=str)
        if tag not in seen:
            seen.add(tag)
            out.append(v)
    return out


def parse_assignment(text: str, *, many: bool = True) -> tuple[str, Any]:
    """``section.key=VALUES`` -> (key, list of values) or, with ``many=False``, one value."""
    key, eq, rest = text.partition("=")
    key = key.strip()
    if not eq or not key or not rest.strip():
        raise InputError(f"{text!r} must be SECTION.KEY=VALUE{'S' if many else ''}")
    return key, parse_values(rest) if many else _scalar(rest)


def _fmt_id_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "+".join(_fmt_id_value(x) for x in v)
    return _UNSAFE.sub("-", str(v)).strip("-") or "x"


def _variant_id(overrides: dict, short: dict, base_digest: str) -> str:
    blob = json.dumps({"base": base_digest, "set": overrides}, sort_keys=True, default=str)
    digest = hashlib.sha256(blob.encode()).hexdigest()[:8]
    readable = "_".join(f"{short[k]}={_fmt_id_value(v)}" for k, v in overrides.items())[:80]
    return f"{readable or 'base'}_{digest}"


def make_spec(base: Scene, *, vary: dict | None = None, variants: Sequence[dict] | None = None,
              fixed: dict | None = None, source: str | None = None) -> SweepSpec:
    """Variants = each explicit variant (or the base alone) x the Cartesian product of ``vary``.

    Parameters
    ----------
    base : Scene
    vary : dict of str -> list
        ``'section.key' -> values``; the product of all of them is taken.
    variants : list of dict
        Explicit variants ``{'section.key': value, ...}``.
    fixed : dict of str -> value
        Set on the base scene before anything varies (must be valid).
    """
    for key, value in (fixed or {}).items():
        _default(base, key)
        base = base.replace(key, value)
    vary = {k: _coerce(k, list(v), _default(base, k)) for k, v in (vary or {}).items()}
    for k, v in vary.items():
        if not v:
            raise InputError(f"{k}: no values to vary over")
    explicit = [{k: _coerce(k, [x], _default(base, k))[0] for k, x in v.items()}
                for v in (variants or [])] or [{}]
    keys: list[str] = []
    for ex in explicit:
        for k in ex:
            if k in vary:
                raise InputError(f"{k} is set both by a [[variant]] and by [vary] / --vary")
            if k not in keys:
                keys.append(k)
    keys += list(vary)
    names = [k.rpartition(".")[2] for k in keys]
    short = {k: (n if names.count(n) == 1 else k) for k, n in zip(keys, names)}
    out: dict[str, Variant] = {}
    for ex in explicit:
        for values in itertools.product(*vary.values()):
            over = {**ex, **dict(zip(vary, values))}
            over = {k: over[k] for k in keys if k in over}
            scene, error = base, None
            try:
                for k, v in over.items():
                    scene = scene.replace(k, v)
                data = scene.to_dict()  # the validated values (1 -> 1.0 for a float)
                over = {k: data[k.partition(".")[0]][k.partition(".")[2]] for k in over}
                if over:
                    desc = ", ".join(f"{k} = {v}" for k, v in over.items())
                    scene = scene_from_dict({**scene.to_dict(), "description":
                                             f"{base.description} [sweep variant: {desc}]".strip()},
                                            source=base.source)
            except InputError as exc:
                scene, error = None, str(exc)
            vid = _variant_id(over, short, base.digest)
            if vid not in out:  # else the same variant was listed twice
                out[vid] = Variant(vid, over, scene, error)
    return SweepSpec(base, tuple(keys), tuple(out.values()), source=source)


def _flatten(d: dict, prefix: str = "", *, ranges: bool = False) -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not (ranges and {"start", "stop", "count"} == set(v)):
            out.update(_flatten(v, key + ".", ranges=ranges))
        else:
            out[key] = v
    return out


def _file_vary(where: str, key: str, value: Any) -> list:
    if isinstance(value, dict):
        return parse_values(f"{value['start']}:{value['stop']}:{value['count']}")
    if isinstance(value, str) and _RANGE.match(value):
        return parse_values(value)
    if isinstance(value, list):
        return value
    raise InputError(f"{where}: [vary] {key} must be a list of values, \"START:STOP:COUNT\" or "
                     f"{{start, stop, count}}; got {value!r}")


def load_sweep(path: str | Path, *, vary: Sequence[str] = (), fixed: Sequence[str] = ()) -> SweepSpec:
    """A sweep from a scene file (+ ``--vary`` ranges) or a sweep TOML.

    A sweep TOML has ``scene = "file.toml"`` (relative to it, or a built-in name) or a
    ``[scene]`` table, an optional ``[set]`` table of fixed values, ``[vary]`` (key -> list,
    ``"start:stop:count"`` or ``{start, stop, count}``) and ``[[variant]]`` tables.
    ``vary`` / ``fixed`` are command-line ``KEY=VALUES`` / ``KEY=VALUE`` strings; a ``--vary``
    replaces the file's range for the same key.
    """
    p = Path(path)
    data = None
    if p.is_file():
        try:
            data = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"{p}: not valid TOML: {exc}") from None
    file_vary, file_fixed, explicit = {}, {}, []
    if data is not None and "name" not in data and any(k in data for k in _SWEEP_KEYS):
        unknown = sorted(set(data) - set(_SWEEP_KEYS))
        if unknown:
            raise InputError(f"{p}: unknown sweep key {unknown[0]!r}; allowed: {', '.join(_SWEEP_KEYS)}")
        scene = data.get("scene")
        if isinstance(scene, dict):
            base = scene_from_dict(scene, source=str(p))
        elif isinstance(scene, str):
            rel = p.parent / scene
            base = load_scene(rel if rel.is_file() else scene)
        else:
            raise InputError(f"{p}: a sweep file needs scene = \"SCENE.toml\" or a [scene] table")
        file_fixed = _flatten(data.get("set", {}))
        file_vary = {k: _file_vary(str(p), k, v)
                     for k, v in _flatten(data.get("vary", {}), ranges=True).items()}
        table = data.get("variant", [])
        if not isinstance(table, list) or not all(isinstance(t, dict) for t in table):
            raise InputError(f"{p}: variants must be [[variant]] tables")
        explicit = [_flatten(t) for t in table]
    else:
        base = load_scene(path)
    for text in fixed:
        k, v = parse_assignment(text, many=False)
        file_fixed[k] = v
    for text in vary:
        k, v = parse_assignment(text)
        file_vary[k] = v
    return make_spec(base, vary=file_vary, variants=explicit, fixed=file_fixed, source=str(p))


def scene_toml(scene: Scene) -> str:
    """The scene as TOML that ``hexfem run`` reads back to the same scene."""

    def val(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return json.dumps(v)

    lines = []
    for k, v in scene.to_dict().items():
        if not isinstance(v, dict):
            lines.append(f"{k} = {val(v)}")
    for k, v in scene.to_dict().items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines.extend(f"{kk} = {val(vv)}" for kk, vv in v.items())
    return "\n".join(lines) + "\n"


# ====================================================================== checks, Pareto front
def variant_failures(scene: Scene, metrics: dict) -> list[str]:
    """Why a computed variant does not pass (empty: it passes).

    Utilisation above 1, deflection above its limit, an axis gap (walls missing their joints)
    above ``fabricate.edev_limit``, or ``metrics['passed']`` false; metrics that are None
    (stage not run) are not checked. The paper's e_dev is a figure of the variant, not a check.
    """
    out = []
    u = metrics.get("max_utilisation")
    if u is not None and not u <= 1.0:
        out.append(f"max utilisation {u:.3g} > 1")
    d, lim = metrics.get("max_deflection_m"), metrics.get("deflection_limit_m")
    if d is not None and lim is not None and not d <= lim:
        out.append(f"deflection {d * 1e3:.3g} mm > limit {lim * 1e3:.3g} mm")
    g = metrics.get("axis_gap_max_m")
    if g is not None and not g <= scene.fabricate.edev_limit:
        out.append(f"axis gap {g * 1e3:.3g} mm > limit {scene.fabricate.edev_limit * 1e3:.3g} mm")
    if metrics.get("passed") is False and not out:
        out.append("a report check failed")
    return out


def pareto_front(x: Sequence[float], y: Sequence[float]) -> np.ndarray:
    """Mask of the points not dominated when minimising both ``x`` and ``y`` (NaN: never)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    le = (x[None, :] <= x[:, None]) & (y[None, :] <= y[:, None])  # [i, j]: j at least as good
    lt = (x[None, :] < x[:, None]) | (y[None, :] < y[:, None])
    dominated = (le & lt & ok[None, :]).any(axis=1)
    return ok & ~dominated


# ====================================================================== tasks
@dataclass
class StageResult:
    """A stage's output in the sweep and how it was obtained."""

    output: Any
    cached: bool
    time_s: float
    pid: int


def _stage_task(stage: Stage, params: dict, key: str, cache_dir: str | None,
                *deps: StageResult) -> StageResult:
    """One (stage, key) task: through the same on-disk cache as ``run_stages``."""
    inputs = {d: r.output for d, r in zip(stage.deps, deps)}
    out, cached, seconds = cached_stage(stage, params, inputs, key, cache_dir)
    return StageResult(out, cached, seconds, os.getpid())


def _variant_task(scene: Scene, vid: str, overrides: dict, out_dir: str, names: list,
                  keys: dict, reports: bool, *results: StageResult) -> dict:
    """Metrics, checks and the report of one variant; writes variants/<id>/metrics.json last."""
    from .reporting import build_report, run_metrics

    run = Run()
    for name, res in zip(names, results):
        run.outputs[name], run.keys[name] = res.output, keys[name]
        run.cached[name], run.times[name] = res.cached, res.time_s
    stage_time = sum(run.times.values())
    metrics = dict(run_metrics(scene, run))
    d, lim = metrics.get("max_deflection_m"), metrics.get("deflection_limit_m")
    metrics.setdefault("deflection_ratio", d / lim if d is not None and lim else None)
    failures = variant_failures(scene, metrics)
    target = Path(out_dir) / "variants" / vid
    t0 = time.perf_counter()
    with atomic_dir(target) as tmp:
        written = build_report(scene, run, tmp, total_time=stage_time) if reports else {}
        (tmp / "scene.toml").write_text(scene_toml(scene))
    report_time = time.perf_counter() - t0
    record = _record(vid, overrides, scene, keys, status="failed" if failures else "ok",
                     kind="check" if failures else None, reason="; ".join(failures))
    record.update(
        metrics=metrics,
        time_s=stage_time + report_time,
        stage_time_s=stage_time,
        report_time_s=report_time,
        stages={n: {"key": keys[n], "cached": run.cached[n], "time_s": run.times[n],
                    "pid": r.pid} for n, r in zip(names, results)},
        files={k: f"variants/{vid}/{Path(v).name}" for k, v in written.items()},
    )
    write_json(target / "metrics.json", to_jsonable(record))
    return record


def _record(vid, overrides, scene, keys, *, status, kind=None, reason="") -> dict:
    return {"variant": vid, "status": status, "kind": kind, "reason": reason,
            "overrides": overrides, "scene_sha256": scene.digest if scene else None,
            "stage_keys": keys, "metrics": {}, "time_s": None, "files": {}}


def _failure(variant: Variant, keys: dict | None, exc: BaseException, tb=None) -> dict:
    if isinstance(exc, InputError):
        kind = "input"
    elif isinstance(exc, ConvergenceError):
        kind = "convergence"
    elif type(exc).__module__.startswith("distributed") or type(exc).__name__ == "CancelledError":
        kind = "worker"  # the cluster failed, not the variant: retried on resume
    else:
        kind = "error"
    text = (str(exc).strip().splitlines() or [""])[0][:300]
    reason = text if kind in ("input", "convergence") else f"{type(exc).__name__}: {text}"
    rec = _record(variant.id, variant.overrides, variant.scene, keys, status="failed",
                  kind=kind, reason=reason)
    if kind == "error":
        rec["traceback"] = "".join(traceback.format_exception(type(exc), exc, tb or exc.__traceback__))
    return rec


def _task_key(name: str, key: str, token: str) -> str:
    return f"hexfem-{name}-{key}-{token}"


# ====================================================================== running
@dataclass
class SweepResult:
    """Every variant's record (spec order), where they were written and how long it took."""

    spec: SweepSpec
    records: dict[str, dict]
    out_dir: Path
    time_s: float
    mode: str
    stage_tasks: int = 0
    stage_refs: int = 0
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def passed(self) -> list[dict]:
        return [r for r in self.records.values() if r["status"] == "ok"]

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.records.values() if r["status"] == "failed"]

    @property
    def best(self) -> dict | None:
        """The lightest passing variant (None without masses)."""
        ok = [r for r in self.passed if r["metrics"].get("mass_kg") is not None]
        return min(ok, key=lambda r: r["metrics"]["mass_kg"]) if ok else None


class _Progress:
    def __init__(self, total: int, say: Callable[[str], None]) -> None:
        self.total, self.say, self.last, self.t = total, say, None, 0.0

    def __call__(self, done: int, failed: int, running: int, force: bool = False) -> None:
        state = (done, failed, running)
        now = time.monotonic()
        changed = self.last is None or state[:2] != self.last[:2]
        if changed or force or (running != self.last[2] and now - self.t > 2) or now - self.t > 30:
            waiting = self.total - done - running
            self.say(f"sweep: {done}/{self.total} done ({failed} failed), {running} running, "
                     f"{waiting} waiting")
            self.last, self.t = state, now


def _resumable(out_dir: Path, v: Variant, keys: dict, retry_failed: bool,
               reports: bool) -> dict | None:
    path = out_dir / "variants" / v.id / "metrics.json"
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if rec.get("scene_sha256") != v.scene.digest or rec.get("stage_keys") != keys:
        return None  # the scene or a stage's code changed since
    if rec.get("status") == "failed" and (retry_failed or rec.get("kind") not in _PERSISTENT):
        return None
    if reports and rec.get("kind") in (None, "check") and "html" not in rec.get("files", {}):
        return None  # finished without its report, which is now wanted
    return {**rec, "resumed": True}


def _run_serial(todo, stages, cache_dir, out_dir, reports, on_done) -> None:
    memo: dict = {}
    uses: dict = {}
    for v, keys in todo:
        for st in stages:
            uses[(st.name, keys[st.name])] = uses.get((st.name, keys[st.name]), 0) + 1
    for i, (v, keys) in enumerate(todo):
        try:
            results = []
            for st in stages:
                tk = (st.name, keys[st.name])
                if tk not in memo:
                    try:
                        deps = [memo[(d, keys[d])] for d in st.deps]
                        memo[tk] = _stage_task(st, st.params(v.scene), keys[st.name], cache_dir, *deps)
                    except Exception as exc:
                        memo[tk] = exc
                if isinstance(memo[tk], Exception):
                    raise memo[tk]
                results.append(memo[tk])
            rec = _variant_task(v.scene, v.id, v.overrides, str(out_dir), [s.name for s in stages],
                                keys, reports, *results)
        except Exception as exc:
            rec = _failure(v, keys, exc)
        finally:
            for st in stages:  # free outputs no later variant needs
                tk = (st.name, keys[st.name])
                uses[tk] -= 1
                if not uses[tk]:
                    memo.pop(tk, None)
        on_done(v, rec, int(i + 1 < len(todo)))  # the next one starts


def _run_dask(client, todo, stages, cache_dir, out_dir, reports, on_done) -> int:
    """Submit one task per distinct (stage, key) and one per variant; collect as they finish."""
    from distributed import wait

    # one token per sweep: a cluster still holding an earlier sweep's results under the same
    # task keys would otherwise hand them back (flagged as computed then, not loaded now)
    token = hashlib.sha256(f"{cache_dir or out_dir}-{uuid.uuid4()}".encode()).hexdigest()[:8]
    futures: dict[str, Any] = {}
    finals: dict[str, tuple] = {}
    names = [s.name for s in stages]
    for i, (v, keys) in enumerate(todo):
        prio = 2 * (len(todo) - i)  # depth first: finish early variants first
        own = set()
        for st in stages:
            tk = _task_key(st.name, keys[st.name], token)
            own.add(tk)
            if tk not in futures:
                deps = [futures[_task_key(d, keys[d], token)] for d in st.deps]
                futures[tk] = client.submit(_stage_task, st, st.params(v.scene), keys[st.name],
                                            cache_dir, *deps, key=tk, pure=False, priority=prio)
        fut = client.submit(_variant_task, v.scene, v.id, v.overrides, str(out_dir), names, keys, reports,
                            *[futures[_task_key(n, keys[n], token)] for n in names],
                            key=f"hexfem-variant-{v.id}-{token}", pure=False, priority=prio + 1)
        own.add(fut.key)
        finals[v.id] = (v, keys, fut, own)
    n_tasks = len(futures)
    futures.clear()  # the scheduler keeps what the variant tasks still need
    pending = dict(finals)

    def running() -> int:  # variants with a task on a worker now
        busy = {k for keys_ in client.processing().values() for k in keys_}
        return sum(1 for *_, own in pending.values() if own & busy)

    try:
        while pending:
            try:  # wake on the first variant to finish, or after a second to count the running
                wait([f for _, _, f, _ in pending.values()], timeout=1.0,
                     return_when="FIRST_COMPLETED")
            except TimeoutError:
                pass
            finished = [vid for vid, (_, _, f, _) in pending.items() if f.done()]
            for vid in finished:
                v, keys, f, _ = pending.pop(vid)
                if f.status == "finished":
                    rec = f.result()
                else:
                    try:
                        exc = f.exception()
                        tb = f.traceback()
                    except Exception as err:  # cancelled
                        exc, tb = err, None
                    rec = _failure(v, keys, exc, tb)
                f.release()
                on_done(v, rec, running() if pending else 0)
            if not finished:
                on_done(None, None, running())
    except BaseException:
        client.cancel([f for _, _, f, _ in pending.values()])
        raise
    return n_tasks


def start_local_cluster(n_workers: int | None = None):
    """A quiet local dask cluster of ``n_workers`` processes (default: one per CPU).

    One thread per worker; no dashboard (its HTTP endpoint, which dask always starts, on a
    free local port). Returns ``(client, cluster)``; close both when done.
    """
    from distributed import Client, LocalCluster

    n_workers = n_workers or _cpus()
    # dask gives each worker one BLAS thread; Mesa's software renderer (the reports' figures)
    # gets the worker's share of the CPUs too, instead of one thread per CPU in every worker
    env = {"LP_NUM_THREADS": str(max(1, _cpus() // n_workers))}
    with _quiet_dask():
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR, env=env,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
        return Client(cluster), cluster


def _connect(address: str):
    from distributed import Client

    try:
        return Client(address)  # timeout: dask config distributed.comm.timeouts.connect
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"--scheduler {address}: cannot connect ({exc})") from None


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _write_failure(out_dir: Path, rec: dict) -> None:
    if rec["status"] == "failed" and rec["kind"] in _PERSISTENT and rec["kind"] != "check":
        write_json(out_dir / "variants" / rec["variant"] / "metrics.json", to_jsonable(rec))


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    *,
    client=None,
    scheduler: str | None = None,
    serial: bool = False,
    n_workers: int | None = None,
    cache_dir: str | Path | None | bool = True,
    stages: list[Stage] | None = None,
    retry_failed: bool = False,
    reports: bool = True,
    progress: Callable[[str], None] | None = None,
) -> SweepResult:
    """Run every variant of ``spec``; write the table, plots and HTML summary into ``out_dir``.

    Parameters
    ----------
    client : distributed.Client, optional
        Use this client (and its cluster) as it is.
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://host:8786``) to connect to.
    serial : bool
        Run in this process, one variant after another, without dask.
    n_workers : int, optional
        Workers of the local cluster (default: the CPUs of this machine, at most one per
        variant). Used when neither ``client``, ``scheduler`` nor ``serial`` is given.
    cache_dir : path, True or None
        Stage cache shared with ``hexfem run`` (True: ``out_dir/cache``; None: no cache).
    stages : list of Stage, optional
        The pipeline, in dependency order (default ``pipeline_stages()`` without the model
        comparison: a sweep compares designs, and the comparison would add its runs, ~28 s on
        the pavilion, to every variant of a scene that asks for it).
    retry_failed : bool
        Re-run variants recorded as failed (finished variants are otherwise skipped).
    reports : bool
        Write each variant's report (figures, HTML, PDF) beside its metrics.
    """
    from .stages import pipeline_stages

    t0 = time.perf_counter()
    say = progress or log.info
    out_dir = Path(out_dir).resolve()
    if cache_dir is True:
        cache_dir = out_dir / "cache"
    cache = str(Path(cache_dir).resolve()) if cache_dir else None
    stages = list(stages) if stages is not None else [s for s in pipeline_stages() if s.name != "compare"]
    records: dict[str, dict] = {}
    todo = []
    for v in spec.variants:
        if v.scene is None:
            records[v.id] = _failure(v, None, InputError(v.error))
            say(f"sweep: {v.id} is not a valid scene: {v.error}")
            continue
        keys = stage_keys(stages, v.scene)
        rec = _resumable(out_dir, v, keys, retry_failed, reports)
        if rec is not None:
            records[v.id] = rec
        else:
            todo.append((v, keys))
    resumed = sum(1 for r in records.values() if r.get("resumed"))
    old_failures = sum(1 for r in records.values() if r.get("resumed") and r["status"] == "failed")
    say(f"sweep: {len(spec.variants)} variants ({resumed} finished before, "
        f"{len(spec.variants) - len(todo) - resumed} invalid, {len(todo)} to run)"
        + (f"; {old_failures} recorded as failed are kept (--retry-failed runs them again)"
           if old_failures else ""))
    total = len(spec.variants)
    bar = _Progress(total, say)
    counts = {"done": total - len(todo), "failed": sum(r["status"] == "failed" for r in records.values())}

    def on_done(v, rec, running):
        if v is not None:
            records[v.id] = rec
            _write_failure(out_dir, rec)
            counts["done"] += 1
            counts["failed"] += rec["status"] == "failed"
            if rec["status"] == "failed":
                say(f"sweep: {v.id} failed ({rec['kind']}): {rec['reason']}")
        bar(counts["done"], counts["failed"], running)

    mode = "serial (this process)" if todo else "nothing to run (every variant finished before)"
    n_tasks = 0
    refs = len(todo) * len(stages)
    own_client = cluster = None
    if todo and not serial and client is None:  # connect first: no output if this fails
        with _quiet_dask():
            if scheduler:
                client = own_client = _connect(scheduler)
            else:
                own_client, cluster = start_local_cluster(max(1, min(n_workers or _cpus(), len(todo))))
                client = own_client
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        for rec in records.values():
            if not rec.get("resumed"):
                _write_failure(out_dir, rec)
        if todo and serial:
            n_tasks = len({(s.name, k[s.name]) for _, k in todo for s in stages})
            _run_serial(todo, stages, cache, out_dir, reports, on_done)
        elif todo:
            mode = _describe(client)
            say(f"sweep: running on {mode}")
            with _quiet_dask():
                n_tasks = _run_dask(client, todo, stages, cache, out_dir, reports, on_done)
    finally:
        if own_client is not None:
            with _quiet_dask():
                own_client.close()
                if cluster is not None:
                    cluster.close()
        for v, keys in todo:  # interrupted: variants a worker finished but not yet reported
            if v.id not in records:
                rec = _resumable(out_dir, v, keys, False, False)
                records[v.id] = ({k: x for k, x in rec.items() if k != "resumed"} if rec else
                                 _record(v.id, v.overrides, v.scene, keys, status="pending"))
        result = SweepResult(spec, {v.id: records[v.id] for v in spec.variants}, out_dir,
                             time.perf_counter() - t0, mode, n_tasks, refs)
        result.files = write_summary(result)
    say(f"sweep: {len(result.passed)} passed, {len(result.failed)} failed in {result.time_s:.1f} s "
        f"({n_tasks} stage tasks for {refs} variant stages) -> {result.files['html']}")
    return result


def _describe(client) -> str:
    try:
        info = client.scheduler_info()
        workers = info.get("workers", {})
        threads = sum(w.get("nthreads", 1) for w in workers.values())
        return f"dask scheduler {info.get('address', '?')} ({len(workers)} workers, {threads} threads)"
    except Exception:
        return "dask"


class _quiet_dask:
    """dask's own loggers at ERROR while the sweep runs."""

    NAMES = ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.worker",
             "distributed.core", "distributed.comm", "tornado", "asyncio")

    def __enter__(self):
        self.levels = {n: logging.getLogger(n).level for n in self.NAMES}
        for n in self.NAMES:
            logging.getLogger(n).setLevel(logging.ERROR)

    def __exit__(self, *exc):
        for n, lvl in self.levels.items():
            logging.getLogger(n).setLevel(lvl)
        return False


# ====================================================================== the summary
def _rows(result: SweepResult) -> tuple[list[str], list[dict]]:
    extra = []
    for rec in result.records.values():
        for k in rec.get("metrics", {}):
            if k not in METRIC_COLUMNS and k not in extra and k != "passed":
                extra.append(k)
    metric_cols = list(METRIC_COLUMNS) + extra
    recs = list(result.records.values())
    passing = [r["status"] == "ok" for r in recs]  # the front of the designs that pass

    def col(name):
        return [r.get("metrics", {}).get(name) if ok else None for r, ok in zip(recs, passing)]

    mass = np.array([np.nan if m is None else m for m in col("mass_kg")], float)
    fronts = {}
    for name, ykey in (("pareto_utilisation", "max_utilisation"), ("pareto_e_dev", "e_dev_max_m")):
        y = np.array([np.nan if m is None else m for m in col(ykey)], float)
        fronts[name] = pareto_front(mass, y) if len(recs) else np.zeros(0, bool)
    rows = []
    for i, r in enumerate(recs):
        row = {"variant": r["variant"], "status": r["status"], "reason": r.get("reason", "")}
        row.update({k: r["overrides"].get(k) for k in result.spec.keys})
        row.update({k: r.get("metrics", {}).get(k) for k in metric_cols})
        row.update({k: bool(v[i]) for k, v in fronts.items()})
        row["time_s"] = r.get("time_s")
        row["report"] = r.get("files", {}).get("html", "")
        rows.append(row)
    return list(rows[0]) if rows else [], rows


def _csv_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, list):
        return " ".join(map(str, v))
    return str(v)


def _pareto_plot(rows: list[dict], ykey: str, ylabel: str, front: str, limit, path: Path,
                 title: str, scale: float = 1.0) -> bool:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    pts = [(r["mass_kg"], r[ykey] * scale, r["status"] == "ok", r[front], r["variant"]) for r in rows
           if r.get("mass_kg") is not None and r.get(ykey) is not None]
    if not pts:
        return False
    fig = Figure(figsize=(6.4, 4.4), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ok = [p for p in pts if p[2]]
    bad = [p for p in pts if not p[2]]
    if ok:
        ax.scatter([p[0] for p in ok], [p[1] for p in ok], c="tab:blue", s=28, label="passes")
    if bad:
        ax.scatter([p[0] for p in bad], [p[1] for p in bad], c="tab:red", marker="x", s=36,
                   label="fails a check")
    if len(rows) > len(pts):  # failed with an error or not run
        ax.plot([], [], " ", label=f"{len(rows) - len(pts)} variants without figures")
    fr = sorted((p for p in pts if p[3]), key=lambda p: p[0])
    if fr:
        ax.step([p[0] for p in fr], [p[1] for p in fr], where="post", c="k", lw=1.2,
                label="Pareto front (passing)")
        for p in fr:
            ax.annotate(p[4].rsplit("_", 1)[0], (p[0], p[1]), fontsize=6, xytext=(3, 3),
                        textcoords="offset points")
    if limit is not None:
        ax.axhline(limit * scale, c="tab:red", ls="--", lw=0.8, label="limit")
    ax.set_xlabel("mass [kg]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return True


def write_summary(result: SweepResult) -> dict[str, Path]:
    """``sweep.csv``, ``sweep.json``, the Pareto plots and ``sweep.html`` in the sweep folder."""
    import jinja2

    out = result.out_dir
    columns, rows = _rows(result)
    files = {"csv": out / "sweep.csv", "json": out / "sweep.json", "html": out / "sweep.html"}
    with atomic_path(files["csv"]) as tmp, tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for row in rows:
            w.writerow([_csv_value(row[c]) for c in columns])
    limits = {r.scene.fabricate.edev_limit for r in result.spec.variants if r.scene}
    plots = []
    for name, ykey, label, front, limit, scale in (
        ("pareto_mass_utilisation.png", "max_utilisation", "largest utilisation [-]",
         "pareto_utilisation", 1.0, 1.0),
        ("pareto_mass_e_dev.png", "e_dev_max_m", "largest wall deviation e_dev [mm]",
         "pareto_e_dev", limits.pop() if len(limits) == 1 else None, 1e3),
    ):
        if _pareto_plot(rows, ykey, label, front, limit, out / name, f"mass against {label}", scale):
            files[name.removesuffix(".png")] = out / name
            plots.append((name, f"Mass against {label}; black: the Pareto front of the passing "
                                "variants (lower left is better); red crosses fail a check"))
    best = result.best
    stage_info: dict = {}
    for rec in result.records.values():
        if rec.get("resumed"):
            continue
        for name, s in rec.get("stages", {}).items():
            stage_info.setdefault(f"{name}-{s['key']}", s)
    summary = {
        "scene": result.spec.base.name,
        "source": result.spec.source,
        "scene_sha256": result.spec.base.digest,
        "varied": list(result.spec.keys),
        "mode": result.mode,
        "time_s": result.time_s,
        "variants": len(rows),
        "passed": len(result.passed),
        "failed": len(result.failed),
        "pending": sum(r["status"] == "pending" for r in result.records.values()),
        "resumed": sum(bool(r.get("resumed")) for r in result.records.values()),
        "stage_tasks": result.stage_tasks,
        "variant_stages": result.stage_refs,
        "stages_computed": sum(not s["cached"] for s in stage_info.values()),
        "best": best["variant"] if best else None,
        "pareto_utilisation": [r["variant"] for r in rows if r["pareto_utilisation"]],
        "pareto_e_dev": [r["variant"] for r in rows if r["pareto_e_dev"]],
        "rows": rows,
        "records": list(result.records.values()),
        "files": {k: v.name for k, v in files.items()},
    }
    from .common import versions

    summary["versions"] = versions()
    write_json(files["json"], to_jsonable(summary))
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATE_DIR),
                             autoescape=jinja2.select_autoescape(["html", "j2"]))
    env.filters["num"] = _fmt
    html = env.get_template("sweep.html.j2").render(
        s=summary, columns=columns, rows=rows, varied=list(result.spec.keys),
        metric_columns=[c for c in columns if c not in ("variant", "status", "reason", "report",
                                                         "pareto_utilisation", "pareto_e_dev")
                        and c not in result.spec.keys],
        plots=plots, best=best,
    )
    with atomic_path(files["html"]) as tmp:
        tmp.write_text(html)
    return files


def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else ""
    if isinstance(v, int):
        return f"{v:,}"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return ", ".join(map(str, v))
    return str(v)
