"""The Pareto front of cost against error: the points no other point beats in both."""

from __future__ import annotations

import numpy as np

from .errors import InputError

__all__ = ["pareto_front"]


def pareto_front(cost, error) -> np.ndarray:
    """(n,) bool: the points no other point beats in both ``cost`` and ``error``.

    A point is on the front when every other point is slower or less accurate (ties count
    as not beaten).
    """
    c = np.asarray(cost, dtype=float).ravel()
    e = np.asarray(error, dtype=float).ravel()
    if c.shape != e.shape:
        raise InputError(f"pareto_front needs as many costs as errors, got {c.size} and {e.size}")
    ok = np.isfinite(c) & np.isfinite(e)
    # [i, j]: point j is at least as good as i in both, and better in one
    le = (c[None, :] <= c[:, None]) & (e[None, :] <= e[:, None])
    lt = (c[None, :] < c[:, None]) | (e[None, :] < e[:, None])
    return ok & ~(le & lt & ok[None, :]).any(axis=1)
