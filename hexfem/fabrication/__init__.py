"""Fabrication: node axes and e_dev (normals), panels and walls, pyramid joints, holes, the
stage ``fabricate`` (stage), the parts' meshes (partmesh) and the shop files (DXF, STL, STEP,
3DM, BOM: shopfiles, stl, step, rhino)."""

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
