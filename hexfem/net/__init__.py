"""The net: PolyMesh (vertices + polygon faces), the triangle grid's hexagon net, vertex
selectors and mesh files (OBJ, any meshio format)."""

from .._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {
    "PolyMesh": "polymesh",
    "HexNet": "grid",
    "hexagon_net": "grid",
    "select_vertices": "selection",
    "corner_vertices": "selection",
    "SELECTOR_HELP": "selection",
    "read_mesh": "io",
    "write_obj": "io",
    "orient_faces": "orientation",
})

__all__ = ["PolyMesh", "HexNet", "hexagon_net", "select_vertices", "corner_vertices",
           "SELECTOR_HELP", "read_mesh", "write_obj", "orient_faces"]
