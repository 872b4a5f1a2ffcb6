"""Defaults shared by the library, the command line and the scenes: one source of truth each.

Plain numbers and names only (no imports), so that every layer can read them cheaply.
"""

#: Panel thickness in m (12 mm plywood, the paper's panels).
PANEL_THICKNESS_M = 0.012
#: Panel material, a name of :data:`hexfem.materials.MATERIALS`.
PANEL_MATERIAL = "plywood"
#: Spring stiffness in N/m for form finding (with a target rise only the ratios between the
#: spring types matter: one factor scales them all to reach the rise).
SPRING_STIFFNESS_N_M = 1e4
#: Bolt hole diameter in m: the ISO 273 coarse clearance hole of an M6 bolt.
HOLE_DIAMETER_M = 0.007
#: Relative discretisation error an analysis is targeted at when no mesh size is given
#: (``hexfem analyze`` without --mesh-size, ``hexfem.fem.analyze`` without mesh_size).
ACCURACY_TOL = 0.02

# Fabrication (hexfem.fabricate, hexfem fabricate, the scenes' [fabricate] section).
#: Wall height h in m (the depth of a panel box; also the length e_dev is measured over).
WALL_HEIGHT_M = 0.10
#: Thickness of one wall ply in m (12 mm plywood).
WALL_THICKNESS_M = 0.012
#: Shell thickness of the printed joints in m.
JOINT_THICKNESS_M = 0.005
#: Fraction of each edge a printed joint covers from its vertex (its base corners).
JOINT_PROPORTION = 0.2
#: Joint screw aperture / wall pilot hole diameter in m; also the panel screws into the plies.
SCREW_DIAMETER_M = 0.004
#: Joint screws from each cup face into each wall it meets.
SCREWS_PER_WALL = 1
#: Bolt hole distance from the wall top in m.
EDGE_DISTANCE_M = 0.02
#: Bolt holes per edge on every wall (the panel screws go beside them: hexfem.fabrication.panelscrews).
HOLES_PER_EDGE = 2
#: Limit of the gap between a wall and its joint axis in m (the paper's 4 mm, also shown against e_dev).
EDEV_LIMIT_M = 0.004
