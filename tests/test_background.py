"""A report step in a forked child (pipeline.background): its result, its exception, its files."""

from __future__ import annotations

import os

import pytest

from hexfem.errors import InputError
from pipeline import background


def _write(path, text):
    path.write_text(text)
    return {"pid": os.getpid(), "size": path.stat().st_size}


def _fail(value):
    raise InputError(f"value={value!r} is not allowed; use a positive number")


@pytest.mark.parametrize("serial", [False, True])
def test_result_and_files_of_the_child(tmp_path, monkeypatch, serial):
    if serial:
        monkeypatch.setenv("HEXFEM_SERIAL", "1")
    job = background.start(_write, tmp_path / "a.txt", "hexagon")
    assert job.forked is (not serial)
    out = job.result()
    assert out["size"] == len("hexagon")
    assert (out["pid"] != os.getpid()) is (not serial)  # written by the child when forked
    assert (tmp_path / "a.txt").read_text() == "hexagon"
    assert job.result() is out  # asked again: the same result, no second run


@pytest.mark.parametrize("serial", [False, True])
def test_the_childs_exception_is_raised_in_the_parent(monkeypatch, serial):
    if serial:
        monkeypatch.setenv("HEXFEM_SERIAL", "1")
    job = background.start(_fail, -1)
    with pytest.raises(InputError, match=r"value=-1 is not allowed; use a positive number"):
        job.result()


def test_a_result_at_hand():
    assert background.done({"files": []}).result() == {"files": []}


def _sleep_then_write(path):
    import time

    time.sleep(30)
    path.write_text("late")


def test_a_cancelled_child_stops(tmp_path):
    job = background.start(_sleep_then_write, tmp_path / "late.txt")
    job.cancel()
    assert not (tmp_path / "late.txt").exists()
    assert job._proc is None or not job._proc.is_alive()


def _start_in_daemon(path, queue):
    job = background.start(_write, path, "in a worker")
    queue.put((job.forked, job.result()["pid"], os.getpid()))


def test_a_daemonic_worker_runs_the_step_in_place(tmp_path):
    # a sweep's variants run in daemonic worker processes, which may not have children
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    worker = ctx.Process(target=_start_in_daemon, args=(tmp_path / "w.txt", queue), daemon=True)
    worker.start()
    forked, writer, worker_pid = queue.get(timeout=60)
    worker.join(timeout=60)
    assert worker.exitcode == 0
    assert forked is False and writer == worker_pid
    assert (tmp_path / "w.txt").read_text() == "in a worker"
