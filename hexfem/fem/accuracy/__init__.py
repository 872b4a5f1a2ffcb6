"""Accuracy-targeted analysis (the former module, now :mod:`hexfem.fem.accuracy.sequence`)."""

from .sequence import *  # noqa: F401,F403
from .sequence import __all__, default_start_size  # noqa: F401
