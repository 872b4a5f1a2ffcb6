"""The last shell model solved, kept for more load cases on the same mesh (one assembly, one factorisation).

An accuracy-targeted analysis solves its driving load on a sequence of meshes and chooses the
finest; the load set (:func:`hexfem.fem.multiload.solve_load_set`) then solves every load case on
that chosen mesh. Within :func:`keep_last_model`, :func:`hexfem.fem.shell.solve_shell` keeps its
assembled operator, its support mask and the open factorisation of K (freeing the model it kept
before), and the load set takes them (:func:`take`) when its mesh, structure, supports, element
options and solver are the same, instead of assembling and factorising K again. Outside the block
nothing is kept; at its end a model not taken is freed.
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np

from ..arrays import digest

__all__ = ["keep_last_model", "offer", "take", "surface_key"]

_SLOT: list | None = None  # within keep_last_model(): [] or [(key, op, fixed, factor, solver)]


def surface_key(surface) -> bytes:
    """A digest of a quad mesh's nodes, elements and parts (equal digests: the same mesh)."""
    return digest(np.asarray(surface.nodes, np.float64), np.asarray(surface.elements, np.int64),
                  np.asarray(surface.part, np.int64))


def _key(structure, surface, shear_factor, drilling) -> tuple:
    return id(structure), surface_key(surface), float(shear_factor), float(drilling)


def _clear() -> None:
    while _SLOT:
        _SLOT.pop()[3].close()


@contextmanager
def keep_last_model():
    """Within the block the last shell model solved is kept for :func:`take`; freed at its end."""
    global _SLOT
    outer = _SLOT
    _SLOT = []
    try:
        yield
    finally:
        _clear()
        _SLOT = outer


def keeping() -> bool:
    """True within :func:`keep_last_model`."""
    return _SLOT is not None


def offer(structure, surface, fixed: np.ndarray, op, factor, *, solver: str) -> bool:
    """Keep ``op`` with its support mask and open factorisation of K[free][:, free] (True), or
    close ``factor`` (False: outside :func:`keep_last_model`). The model kept before is freed."""
    if _SLOT is None:
        factor.close()
        return False
    _clear()
    _SLOT.append((_key(structure, surface, op.shear_factor, op.drilling), op, np.array(fixed, bool), factor, solver))
    return True


def take(structure, surface, fixed: np.ndarray, *, shear_factor: float, drilling: float, solver: str):
    """``(op, factorisation)`` of the kept model when it is of this mesh, structure, support mask,
    element options and solver ('auto' takes any), else None. Taken, it is no longer kept: the
    caller closes the factorisation."""
    if not _SLOT:
        return None
    key, op, kept_fixed, factor, kept_solver = _SLOT[0]
    if key != _key(structure, surface, shear_factor, drilling) or solver not in ("auto", kept_solver):
        return None
    if kept_fixed.shape != np.shape(fixed) or not np.array_equal(kept_fixed, fixed):
        return None
    _SLOT.pop()
    return op, factor
