"""hexfem: planar-hexagon double-curvature structures from a triangle to a FEM-checked design.

The stages, each a pure function returning a frozen result with its diagnostics::

    net = hexagon_net(12, side=6.0)                          # grid
    form = form_find(net.mesh, supports="corners", rise=1.5)  # particle-spring form finding
    flat = planarize(form.mesh, fixed="corners")             # planar panels
    fab = fabricate(flat.mesh, wall_height=0.1)              # walls, e_dev, joints, holes
    check = analyze(Structure.panels(flat.mesh, thickness=0.012, material=get_material("plywood")),
                    [parse_support(flat.mesh, "corner-edges:clamped")], Loads(), tol=0.02)
"""

from .errors import ConvergenceError, ConvergenceWarning, GeometryWarning, InputError

# The stages (and the mesh types, which need scipy.sparse) load on first use, so that
# importing one module of hexfem (or starting the command line) does not import every stage.
_LAZY = {
    "HexNet": "grid",
    "hexagon_net": "grid",
    "PolyMesh": "polymesh",
    "Fabrication": "fabricate",
    "fabricate": "fabricate",
    "FormFound": "formfind",
    "form_find": "formfind",
    "Planarized": "planarize",
    "planarize": "planarize",
    "Material": "materials",
    "get_material": "materials",
    "Loads": "fem",
    "Structure": "fem",
    "Support": "fem",
    "parse_loads": "fem",
    "parse_support": "fem",
    "Analysis": "fem.analysis",
    "analyze": "fem.analysis",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'hexfem' has no attribute {name!r}")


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
    "Planarized",
    "PolyMesh",
    "Structure",
    "Support",
    "analyze",
    "fabricate",
    "form_find",
    "get_material",
    "hexagon_net",
    "parse_loads",
    "parse_support",
    "planarize",
    "__version__",
]
