"""hexfem: planar-hexagon double-curvature structures from a triangle to a FEM-checked design.

The stages, each a pure function returning a frozen result with its diagnostics::

    net = hexagon_net(12, side=6.0)                          # grid
    form = form_find(net.mesh, supports="corners", rise=1.5)  # particle-spring form finding
    flat = planarize(form.mesh, fixed="corners")             # planar panels
    fab = fabricate(flat.mesh, wall_height=0.1)              # walls, e_dev, joints, holes
    check = analyze(Structure.panels(flat.mesh, thickness=0.012, material=get_material("plywood")),
                    [parse_support(flat.mesh, "corner-edges:clamped")], Loads(), tol=0.02)

One subpackage per stage, imports pointing down the pipeline: ``net`` (meshes, the hexagon
grid, selectors, mesh files) <- ``formfinding`` <- ``planarization`` <- ``fabrication`` <-
``fem`` <- ``report``. Beside them the shared ground: ``errors``, ``validation``, ``arrays``,
``files`` (atomic output, JSON), ``linalg`` (the sparse direct solver), ``gmsh_session``,
``pareto``, ``units`` and ``materials``.
"""

from ._lazy import lazy_exports
from .errors import ConvergenceError, ConvergenceWarning, GeometryWarning, InputError, SingularSystemError

# The stages (and the mesh types, which need scipy.sparse) load on first use, so that
# importing one module of hexfem (or starting the command line) does not import every stage.
__getattr__, __dir__ = lazy_exports(__name__, {
    "HexNet": "net.grid",
    "hexagon_net": "net.grid",
    "PolyMesh": "net.polymesh",
    "read_mesh": "net.io",
    "Fabrication": "fabrication.stage",
    "fabricate": "fabrication.stage",
    "FormFound": "formfinding.stage",
    "form_find": "formfinding.stage",
    "Planarized": "planarization.stage",
    "planarize": "planarization.stage",
    "Material": "materials",
    "get_material": "materials",
    "Loads": "fem.problem",
    "Structure": "fem.problem",
    "Support": "fem.problem",
    "parse_loads": "fem.problem",
    "parse_support": "fem.problem",
    "Analysis": "fem.analysis",
    "analyze": "fem.analysis",
    "PanelBoxes": "fem.boxes",
    "panel_boxes": "fem.boxes",
})

__version__ = "0.1.0"

__all__ = [
    "Analysis",
    "ConvergenceError",
    "ConvergenceWarning",
    "Fabrication",
    "FormFound",
    "GeometryWarning",
    "HexNet",
    "InputError",
    "Loads",
    "Material",
    "PanelBoxes",
    "Planarized",
    "PolyMesh",
    "SingularSystemError",
    "Structure",
    "Support",
    "analyze",
    "fabricate",
    "form_find",
    "get_material",
    "hexagon_net",
    "panel_boxes",
    "parse_loads",
    "parse_support",
    "planarize",
    "read_mesh",
    "__version__",
]
