"""Exception and warning types shared by every hexfem stage."""

from __future__ import annotations

__all__ = ["InputError", "SingularSystemError", "ConvergenceError", "ConvergenceWarning", "GeometryWarning"]


class InputError(ValueError):
    """A user-supplied value is invalid.

    The message names the argument, the value received and what is allowed; the command
    line prints it as one line and exits with status 2.
    """


class SingularSystemError(InputError):
    """A linear system is singular, or singular to working precision.

    Raised by every direct solve (:mod:`hexfem.linalg`): the factorisation failed, or the
    backward error of the solution exceeds :data:`hexfem.linalg.BACKWARD_LIMIT`. For a
    stiffness matrix the cause is the model: supports that leave a motion free (a
    mechanism), a part connected to nothing, or a stiffness contrast beyond double
    precision; the message names what to check. An InputError, so the command line exits
    with status 2.
    """


class ConvergenceError(RuntimeError):
    """An iterative solver stopped before reaching its tolerance."""


class ConvergenceWarning(RuntimeWarning):
    """An iterative solver stopped before reaching its tolerance (warn mode)."""


class GeometryWarning(UserWarning):
    """The geometry is valid but questionable (non-convex faces, degenerate panels...)."""
