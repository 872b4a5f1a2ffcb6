"""A report step run in a forked child process while the report goes on (the shop files beside the figures).

Writing the shop files (STEP, 3dm, STL, DXF: pure Python, one core) takes about as long as the
rest of the report (figures, viewer, PDF); on a machine with a second core the two overlap. The
child is forked (it shares the run's results copy-on-write, nothing is pickled on the way in) before
any figure is rendered, so it inherits no graphics context, and sends back what the step returned
or the exception it raised, which :meth:`Background.result` raises in the parent. Where ``fork`` is
not available, in a daemonic process (a sweep's worker may not have children) or when
``HEXFEM_SERIAL`` is set, the step runs in the parent when its result is asked for.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import traceback

__all__ = ["Background", "start", "done"]


class Background:
    """A call running in a forked child (or deferred to :meth:`result`)."""

    def __init__(self, fn, args: tuple) -> None:
        self._fn, self._args = fn, args
        self._proc = self._conn = None
        self._done = False
        self._value = None
        # a daemonic process (a sweep's worker) may not have children: there the step runs in place
        if ("fork" in mp.get_all_start_methods() and not os.environ.get("HEXFEM_SERIAL")
                and not mp.current_process().daemon):
            ctx = mp.get_context("fork")
            recv, send = ctx.Pipe(duplex=False)
            self._proc = ctx.Process(target=_child, args=(fn, args, send), daemon=True)
            self._proc.start()
            send.close()
            self._conn = recv

    @property
    def forked(self) -> bool:
        return self._proc is not None

    def result(self):
        """What the call returned; raises what it raised."""
        if self._done:
            return self._value
        if self._proc is None:
            self._value = self._fn(*self._args)
        else:
            try:
                ok, payload = self._conn.recv()
            except EOFError:
                ok, payload = False, RuntimeError(f"the background step {self._fn.__name__} ended without a result "
                                                  f"(exit code {self._proc.exitcode})")
            finally:
                self._conn.close()
                self._proc.join()
            if not ok:
                raise payload
            self._value = payload
        self._done = True
        return self._value

    def cancel(self) -> None:
        """Stop the child (its result is not wanted) and wait for it."""
        if self._proc is not None and not self._done:
            self._proc.terminate()
            self._proc.join()
            self._conn.close()
        self._done = True


def _child(fn, args, send) -> None:
    try:
        out = (True, fn(*args))
    except BaseException as exc:  # sent to the parent, which raises it
        try:
            import pickle

            pickle.dumps(exc)
            out = (False, exc)
        except Exception:
            out = (False, RuntimeError(f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
    try:
        send.send(out)
    finally:
        send.close()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)  # no atexit handlers or finalisers of the parent's state (temporary folders, caches)


class _Done:
    """A result at hand, with :class:`Background`'s ``result()``."""

    forked = False

    def __init__(self, value) -> None:
        self._value = value

    def result(self):
        return self._value

    def cancel(self) -> None:
        pass


def done(value) -> _Done:
    """A result already at hand, asked for like a started one."""
    return _Done(value)


def start(fn, *args) -> Background:
    """Start ``fn(*args)`` in a forked child; ``.result()`` joins it."""
    return Background(fn, args)
