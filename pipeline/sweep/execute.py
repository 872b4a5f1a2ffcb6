"""Running a sweep: every variant on dask (or in this process), shared stages once, resumable."""

from __future__ import annotations

import hashlib
import logging
import time
import uuid
from pathlib import Path
from typing import Any, Callable

from hexfem.errors import InputError

from ..runner import Stage, stage_keys
from .cluster import _connect, _cpus, _describe, _distributed, _quiet_dask, start_local_cluster
from .outputs import write_summary
from .spec import SweepSpec
from .tasks import (SweepResult, _failure, _record, _resumable, _stage_task, _task_key, _variant_task,
                    _write_failure)

log = logging.getLogger("hexfem")

#: Stages a sweep leaves out: the model comparison and the panels-alone comparison (a sweep
#: compares designs; each would add its runs to every variant).
SWEEP_SKIPS = ("compare", "panels")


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
    (wait,) = _distributed("wait")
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
        comparison and the panels-alone comparison, ``SWEEP_SKIPS``: a sweep compares designs,
        and the comparisons would add their runs, ~28 s and ~12 s on the pavilion, to every
        variant of a scene that asks for them).
    retry_failed : bool
        Re-run variants recorded as failed (finished variants are otherwise skipped).
    reports : bool
        Write each variant's report (figures, HTML, PDF) beside its metrics.
    """
    from ..stages import pipeline_stages

    t0 = time.perf_counter()
    say = progress or log.info
    out_dir = Path(out_dir).resolve()
    if cache_dir is True:
        cache_dir = out_dir / "cache"
    cache = str(Path(cache_dir).resolve()) if cache_dir else None
    stages = list(stages) if stages is not None else [s for s in pipeline_stages() if s.name not in SWEEP_SKIPS]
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

