"""gmsh's global state, held inside a context manager (gmsh is imported lazily)."""

from __future__ import annotations

import contextlib
import threading
from typing import Iterator

__all__ = ["gmsh_session"]

_LOCK = threading.Lock()


@contextlib.contextmanager
def gmsh_session(*, verbosity: int = 0, threads: int = 1) -> Iterator[object]:
    """Initialise gmsh, yield the ``gmsh`` module, and always finalise it.

    gmsh keeps one global model per process, so sessions are serialised by a lock.
    ``verbosity`` is gmsh's General.Verbosity (0 silent .. 5 debug).
    """
    import gmsh

    with _LOCK:
        gmsh.initialize(interruptible=False)
        try:
            gmsh.option.setNumber("General.Terminal", 1 if verbosity else 0)
            gmsh.option.setNumber("General.Verbosity", verbosity)
            gmsh.option.setNumber("General.NumThreads", threads)
            gmsh.model.add("hexfem")
            yield gmsh
        finally:
            gmsh.finalize()
