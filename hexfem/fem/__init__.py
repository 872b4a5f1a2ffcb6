"""Finite-element check: gmsh meshing, shell and solid models in scikit-fem, results."""

from .combinations import Combination, LoadSet, en1990, parse_combination
from .loading import LoadCase, load_case
from .problem import DOF_NAMES, GRAVITY, Loads, Structure, Support, parse_loads, parse_support
from .results import FemResult

__all__ = [
    "Combination",
    "LoadCase",
    "LoadSet",
    "en1990",
    "load_case",
    "parse_combination",
    "DOF_NAMES",
    "GRAVITY",
    "FemResult",
    "Loads",
    "Structure",
    "Support",
    "parse_loads",
    "parse_support",
]
