"""Model and element choice: the flat shell or quadratic tetrahedra, and the elements' orders."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ..problem import Structure

__all__ = ["THEORETICAL_ORDER", "SHELL_MODEL_ERROR", "ModelChoice", "part_widths", "choose_model"]

#: Theoretical orders (h^p) of the quantities per element.
THEORETICAL_ORDER = {
    ("shell", 1): {"max_displacement": 2.0, "max_von_mises": 2.0},
    ("solid", 2): {"max_displacement": 3.0, "max_von_mises": 2.0},
    ("solid", 1): {"max_displacement": 2.0, "max_von_mises": 1.0},
}
#: A shell is accurate while (t / w)^2 (the Reissner-Mindlin / 3-D difference) is below the
#: tolerance, w the width of the part (4 area / perimeter) and t its thickness.
SHELL_MODEL_ERROR = "(thickness / width)^2"


@dataclass(frozen=True)
class ModelChoice:
    """The model, element order and the reason for them."""

    model: str
    order: int
    element: str
    reason: str
    shell_model_error: float
    slenderness_min: float

    def to_dict(self) -> dict:
        return {
            "model": self.model, "order": self.order, "element": self.element, "reason": self.reason,
            "shell_model_error": self.shell_model_error, "slenderness_min": self.slenderness_min,
        }


def part_widths(structure: Structure) -> np.ndarray:
    """(F,) width of every part, 4 area / perimeter (a square's side, a hexagon's width)."""
    mesh = structure.mesh
    f = np.repeat(np.arange(mesh.n_faces), mesh.face_sizes)
    he = mesh.halfedges
    length = np.linalg.norm(mesh.vertices[he[:, 1]] - mesh.vertices[he[:, 0]], axis=1)
    perim = np.bincount(mesh.halfedge_face, weights=length, minlength=mesh.n_faces)
    del f
    return 4.0 * mesh.face_areas / np.maximum(perim, 1e-300)


def choose_model(structure: Structure, *, tol: float, model: str = "auto", order: int | None = None) -> ModelChoice:
    """Shell for thin parts, solid (TetP2) where the thickness makes plate theory too rough.

    The flat shell (Reissner-Mindlin) differs from 3-D elasticity by about (t / w)^2 of the
    thickest part relative to its width (the size of the thickness terms the theory
    neglects); the shell is chosen while that is below ``tol``, the solid otherwise. Linear
    tetrahedra are never chosen (they lock in bending, -33 % at a/t = 10, and
    volumetrically as nu -> 0.5); the flat shell has order 1 (bilinear MITC4).
    """
    if model not in ("auto", "shell", "solid"):
        raise InputError(f"model={model!r} is not allowed; use 'auto', 'shell' or 'solid'")
    w = part_widths(structure)
    slender = w / structure.thickness
    err = float(np.max((structure.thickness / w) ** 2))
    smin = float(slender.min())
    if model == "auto":
        if err <= tol:
            model, reason = "shell", (f"thin parts: width/thickness >= {smin:.3g}, shell model error "
                                      f"{SHELL_MODEL_ERROR} = {err:.2g} <= tol {tol:g}")
        else:
            model, reason = "solid", (f"thick parts: shell model error {SHELL_MODEL_ERROR} = {err:.2g} "
                                      f"> tol {tol:g} (width/thickness down to {smin:.3g})")
    else:
        reason = f"model {model!r} requested (shell model error {SHELL_MODEL_ERROR} = {err:.2g})"
    if model == "shell":
        if order not in (None, 1):
            raise InputError(f"order={order!r} is not available for the shell (MITC4 is bilinear: order 1)")
        return ModelChoice("shell", 1, "shell-mitc4", reason, err, smin)
    if order not in (None, 2):
        raise InputError(
            f"order={order!r}: accuracy-targeted solids use quadratic tetrahedra (order 2); linear "
            "ones lock in bending and as nu -> 0.5"
        )
    return ModelChoice("solid", 2, "solid-tetp2", reason, err, smin)
