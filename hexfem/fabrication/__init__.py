"""Fabrication: node axes (axes), averaged normals and e_dev (normals), panels and wall planes
(panels), the wall plies built on them (plies),
pyramid joints, holes, the stage ``fabricate`` (stage), the parts' meshes (partmesh) and the shop
files (DXF, STL, STEP, 3DM, walls.obj, BOM: shopfiles, stl, step, rhino)."""

from .axes import AXES, BoundarySolve, NodeAxes, node_axes
from .stage import (
    AVERAGING,
    WALL_NORMALS,
    Fabrication,
    Holes,
    Joints,
    Panels,
    Parts,
    Walls,
    WallPlies,
    averaged_normals,
    bill_of_materials,
    deviation_error,
    fabricate,
)

__all__ = ["AVERAGING", "AXES", "WALL_NORMALS", "BoundarySolve", "Fabrication", "Holes", "Joints", "NodeAxes",
           "Panels", "Parts", "WallPlies", "Walls", "averaged_normals", "bill_of_materials", "deviation_error", "fabricate",
           "node_axes"]
