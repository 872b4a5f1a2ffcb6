"""Array helpers shared by the frozen result types."""

from __future__ import annotations

import numpy as np

__all__ = ["digest", "readonly"]


def digest(*arrays, size: int = 20) -> bytes:
    """A BLAKE2b digest of the arrays' dtypes, shapes and values (equal digests: equal arrays)."""
    import hashlib

    h = hashlib.blake2b(digest_size=size)
    for arr in arrays:
        a = np.ascontiguousarray(arr)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.data)
    return h.digest()


def readonly(a: np.ndarray) -> np.ndarray:
    """A contiguous, read-only array (results are immutable)."""
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a
