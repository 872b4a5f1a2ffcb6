"""Design sweeps: variants of a scene run as one task graph, shared stages computed once."""

from .spec import *  # noqa: F403  (the module is split by job in the next commit)
from .spec import __all__  # noqa: F401
