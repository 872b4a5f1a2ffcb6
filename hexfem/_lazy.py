"""Package attributes that import their module on first use (PEP 562).

Importing a package (``hexfem``, ``hexfem.net``) then costs nothing until one of its names is
used, so the command line starts fast and a stage loads only what it needs.
"""

from __future__ import annotations

import importlib
from typing import Callable, Mapping


def lazy_exports(package: str, exports: Mapping[str, str]) -> tuple[Callable, Callable]:
    """``__getattr__`` and ``__dir__`` for ``package`` serving ``exports`` (name -> submodule).

    The submodule is relative to ``package``; the value is cached in the package namespace.
    """
    namespace = importlib.import_module(package).__dict__

    def __getattr__(name: str):
        try:
            module = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(f".{module}", package), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(exports))

    return __getattr__, __dir__
