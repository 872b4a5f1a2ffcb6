"""Fabrication: node axes and e_dev (normals), panels and walls, pyramid joints, holes, the
stage ``fabricate`` (stage) and the shop files (DXF, STL, STEP, BOM: shopfiles, stl, step)."""

from .stage import (
    AVERAGING,
    WALL_NORMALS,
    Fabrication,
    Holes,
    Joints,
    Panels,
    Parts,
    Walls,
    averaged_normals,
    bill_of_materials,
    deviation_error,
    fabricate,
)

__all__ = ["AVERAGING", "WALL_NORMALS", "Fabrication", "Holes", "Joints", "Panels", "Parts", "Walls",
           "averaged_normals", "bill_of_materials", "deviation_error", "fabricate"]
