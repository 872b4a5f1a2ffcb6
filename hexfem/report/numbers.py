"""Values as text for tables and CSV: one formatter, its few differences as parameters."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["format_number"]


def format_number(value: Any, digits: int | None = 4, *, none: str = "None", true: str = "yes",
                  false: str = "no", sep: str = ", ") -> str:
    """``value`` as text for a table (``digits`` significant digits) or a CSV (``digits=None``).

    Parameters
    ----------
    value : Any
        Checked in this order: None -> ``none``; a bool (also ``numpy.bool_``) -> ``true`` or
        ``false``; an integer (also numpy's) -> with thousands separators (``12,345``), plain
        with ``digits=None``; a float (also numpy's) -> ``format(value, f".{digits}g")``, its
        ``repr`` (every digit, ``nan``, ``inf``) with ``digits=None``; a list -> its items'
        ``str`` joined by ``sep``; anything else -> ``str(value)``.
    digits : int or None
        Significant digits of floats; None: full precision and integers without separators.
    none, true, false, sep : str
        Text of None, of True and False, and between the items of a list.

    >>> format_number(12345), format_number(0.000123456), format_number(True)
    ('12,345', '0.0001235', 'yes')
    >>> format_number(0.1 + 0.2, None), format_number(12345, None), format_number(None, None, none="")
    ('0.30000000000000004', '12345', '')
    """
    if value is None:
        return none
    if isinstance(value, (bool, np.bool_)):
        return true if value else false
    if isinstance(value, (int, np.integer)):
        return f"{int(value):,}" if digits is not None else str(int(value))
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.{digits}g}" if digits is not None else repr(float(value))
    if isinstance(value, list):
        return sep.join(map(str, value))
    return str(value)
