"""The dask cluster: a quiet local one, or a running scheduler to connect to."""

from __future__ import annotations

import logging
import os

from hexfem.errors import InputError


def start_local_cluster(n_workers: int | None = None):
    """A quiet local dask cluster of ``n_workers`` processes (default: one per CPU).

    One thread per worker; no dashboard (its HTTP endpoint, which dask always starts, on a
    free local port). Returns ``(client, cluster)``; close both when done.
    """
    Client, LocalCluster = _distributed("Client", "LocalCluster")
    n_workers = n_workers or _cpus()
    # dask gives each worker one BLAS thread; Mesa's software renderer (the reports' figures)
    # gets the worker's share of the CPUs too, instead of one thread per CPU in every worker
    env = {"LP_NUM_THREADS": str(max(1, _cpus() // n_workers))}
    with _quiet_dask():
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR, env=env,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
        return Client(cluster), cluster


def _distributed(*names: str):
    """Names from dask.distributed, or one clear error when the ``sweep`` extra is missing."""
    try:
        import distributed
    except ImportError:
        raise InputError("hexfem sweep runs on dask.distributed, which is not installed: "
                         "pip install 'hexfem[sweep]' (make setup installs it), or pass "
                         "--serial") from None
    return tuple(getattr(distributed, n) for n in names)


def _connect(address: str):
    (Client,) = _distributed("Client")
    try:
        return Client(address)  # timeout: dask config distributed.comm.timeouts.connect
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"--scheduler {address}: cannot connect ({exc})") from None


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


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

