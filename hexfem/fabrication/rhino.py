"""Rhino assembly ``assembly.3dm``: the parts as meshes on named layers, each with user text.

Written with rhino3dm (McNeel's OpenNURBS, the library Rhino itself reads and writes 3DM
with), as a version-7 archive in metres (model units metres, absolute tolerance 0.1 mm).

Layers and objects (one object per part, named by its label):

* ``panels``: one closed mesh per panel (:func:`hexfem.fabrication.partmesh.panel_meshes`:
  the corners on the face plane, then the same corners moved by the thickness);
* ``walls``: one closed mesh per wall ply (:mod:`hexfem.fabrication.plies`: each panel box its
  own wall on each of its sides, two plies face to face on an interior edge), in place;
* ``joints``: one closed mesh per joint, with its screw apertures (the STL print mesh in place);
* ``supports``: a point at every net vertex a support holds;
* ``node axes``: a line per vertex from v_i along ``-h d_i``, the fabrication's node axis (h the wall height),
  the axis the walls and the joint meet on.

Mesh vertices are stored in double precision. Every object carries attribute user text
(Rhino: Properties > Attribute User Text), all values strings, lengths in metres:

=================  =====================================================================
key                value
=================  =====================================================================
``id``             the part's label: ``P<face>``, ``B<face>-S<side> W<edge> v<i>-v<j>``
                   (wall plies), ``J v<vertex>``, ``S v<vertex>``, ``A v<vertex>``
``kind``           ``panel``, ``wall``, ``joint``, ``support`` or ``node_axis``
``index``          face, ply, joint or vertex index (0-based, hexfem's order)
``box``, ``side``  wall plies: the panel box (face) that owns it, its side in that face
``edge``           wall plies: the net edge (wall plane) it lies on
``material``       material name (parts)
``thickness_m``    panel / wall / joint shell thickness (parts)
``e_dev_m``        panel: largest e_dev of its corners; wall: larger of its two ends
                   (``e_dev_ends_m`` "a,b" at v_i, v_j); joint, support, axis: e_dev of the vertex
``utilisation``    panels and walls: the largest stress / design strength on the part from
                   the FEM check (walls when the analysis is of the panel boxes: a ply
                   takes its wall plane's);
                   ``not analysed`` where no analysis covers the part (joints: always)
``planarity_m``    panel: corner distance to its plane; wall ply: of its wall plane's hanging quad
``vertex``         joints, supports, node axes: the net vertex; walls: ``vertices`` "i,j"
``support``        supports: the support's label (e.g. ``corner-edges:clamped``)
=================  =====================================================================
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import InputError
from ..files import atomic_path
from .partmesh import PartMeshes, part_meshes
from .stage import Fabrication

__all__ = ["write_rhino", "LAYERS", "NOT_ANALYSED"]

#: Layer names and colours (RGBA).
LAYERS = {
    "panels": (217, 179, 140, 255),
    "walls": (168, 125, 86, 255),
    "joints": (224, 123, 57, 255),
    "supports": (0, 0, 0, 255),
    "node axes": (31, 95, 191, 255),
}

#: The ``utilisation`` of a part no analysis covers.
NOT_ANALYSED = "not analysed"


def _num(x: float) -> str:
    return format(float(x), ".9g")


def _per_part(name: str, values, count: int, what: str):
    """``values`` as (count,) floats, or None; an InputError naming ``name`` otherwise."""
    if values is None:
        return None
    values = np.asarray(values, float).ravel()
    if values.shape != (count,):
        raise InputError(f"{name} must have one value per {what} ({count}), got {values.shape}")
    return values


def write_rhino(
    fab: Fabrication,
    path: str | os.PathLike,
    *,
    supports: Mapping[str, np.ndarray] | None = None,
    utilisation: np.ndarray | None = None,
    wall_utilisation: np.ndarray | None = None,
    joint_apertures: bool = True,
    joint_meshes: "PartMeshes | None" = None,
) -> dict:
    """Write ``fab`` as a Rhino 3DM assembly to ``path`` (atomically).

    Parameters
    ----------
    fab : Fabrication
    supports : mapping of str to int arrays, optional
        Support label -> the net vertices it holds (drawn on the ``supports`` layer).
    utilisation : (F,), optional
        Largest utilisation of every panel (face order) from a FEM check.
    wall_utilisation : (E,), optional
        Largest utilisation of every wall plane (edge order of ``fab.parts.walls``) from a FEM
        check of the panel boxes (:func:`hexfem.fem.boxes.panel_boxes`), given to both plies of
        an edge; None: walls not analysed.
    joint_apertures : bool
        Joints with their printed bores (the STL print meshes) or as closed pyramids.
    joint_meshes : PartMeshes, optional
        The joints' meshes already built (:func:`hexfem.fabrication.partmesh.joint_meshes`):
        used instead of building them again (``joint_apertures`` is then not consulted).

    Returns
    -------
    dict
        ``path``, ``objects`` (count per layer), ``size_bytes``.
    """
    import rhino3dm as r3

    from .shopfiles import part_labels

    p = fab.parts
    mesh = fab.mesh
    utilisation = _per_part("utilisation", utilisation, p.panels.count, "panel")
    wall_utilisation = _per_part("wall_utilisation", wall_utilisation, p.walls.count, "wall plane")
    supports = dict(supports or {})
    for label, ids in supports.items():
        ids = np.asarray(ids, dtype=np.int64).ravel()
        if ids.size and (ids.min() < 0 or ids.max() >= mesh.n_vertices):
            raise InputError(f"support {label!r}: vertex ids must lie in [0, {mesh.n_vertices}), got {ids.min()}..{ids.max()}")
        supports[label] = ids

    model = r3.File3dm()
    model.Settings.ModelUnitSystem = r3.UnitSystem.Meters
    model.Settings.ModelAbsoluteTolerance = 1e-4
    model.Settings.ModelAngleToleranceDegrees = 1.0
    layer = {name: model.Layers.AddLayer(name, colour) for name, colour in LAYERS.items()}

    def attributes(layer_name: str, text: dict) -> "r3.ObjectAttributes":
        a = r3.ObjectAttributes()
        a.LayerIndex = layer[layer_name]
        a.Name = text["id"]
        for k, v in text.items():
            a.SetUserString(k, v)
        return a

    def add_mesh(points: np.ndarray, triangles: np.ndarray, attrs) -> None:
        m = r3.Mesh()
        m.Vertices.UseDoublePrecisionVertices = True
        for x, y, z in points.tolist():
            m.Vertices.AddPoint3d(x, y, z)  # double precision (Add stores floats)
        for a, b, c in triangles.tolist():
            m.Faces.AddFace(a, b, c)
        m.Normals.ComputeNormals()
        model.Objects.AddMesh(m, attrs)

    e_dev = np.nan_to_num(np.asarray(fab.e_dev, float))
    ends = np.nan_to_num(np.asarray(fab.e_dev_edge, float))
    labels = part_labels(fab)
    meshes = part_meshes(fab, joint_apertures=joint_apertures, joints=joint_meshes)
    mats = p.materials
    fi = mesh.face_indices
    for f in range(p.panels.count):
        corners = fi[p.panels.offsets[f] : p.panels.offsets[f + 1]]
        text = {"id": labels["panel"][f], "kind": "panel", "index": str(f), "material": mats["panel"].name,
                "thickness_m": _num(p.panels.thickness), "e_dev_m": _num(e_dev[corners].max()),
                "utilisation": _num(utilisation[f]) if utilisation is not None else NOT_ANALYSED,
                "planarity_m": _num(fab.face_planarity[f])}
        add_mesh(*meshes["panel"].mesh(f), attributes("panels", text))
    ply = p.plies
    for m, (e, f, s) in enumerate(zip(ply.edge.tolist(), ply.face.tolist(), ply.side.tolist())):
        a, b = p.walls.edges[e].tolist()
        text = {"id": labels["wall"][m], "kind": "wall", "index": str(m), "box": str(f), "side": str(s),
                "edge": str(e), "material": mats["wall"].name,
                "thickness_m": _num(ply.thickness), "e_dev_m": _num(ends[e].max()),
                "e_dev_ends_m": f"{_num(ends[e, 0])},{_num(ends[e, 1])}",
                "utilisation": _num(wall_utilisation[e]) if wall_utilisation is not None else NOT_ANALYSED,
                "planarity_m": _num(p.walls.planarity[e]), "vertices": f"{a},{b}"}
        add_mesh(*meshes["wall"].mesh(m), attributes("walls", text))
    for j, v in enumerate(p.joints.vertex.tolist()):
        text = {"id": labels["joint"][j], "kind": "joint", "index": str(j), "material": mats["joint"].name,
                "thickness_m": _num(p.joints.thickness), "e_dev_m": _num(e_dev[v]), "utilisation": NOT_ANALYSED,
                "vertex": str(v)}
        add_mesh(*meshes["joint"].mesh(j), attributes("joints", text))
    vertices = np.asarray(mesh.vertices, float)
    n_support = 0
    for label, ids in supports.items():
        for v in ids.tolist():
            text = {"id": f"S v{v}", "kind": "support", "index": str(v), "vertex": str(v), "support": label,
                    "e_dev_m": _num(e_dev[v])}
            model.Objects.AddPoint(r3.Point3d(*vertices[v].tolist()), attributes("supports", text))
            n_support += 1
    h = p.walls.height
    used = np.unique(fi)
    for v in used.tolist():
        a, b = vertices[v], vertices[v] - h * np.asarray(fab.axes.directions[v], float)
        text = {"id": f"A v{v}", "kind": "node_axis", "index": str(v), "vertex": str(v), "e_dev_m": _num(e_dev[v]),
                "axis_gap_m": _num(fab.axis_gap[v]), "axes": fab.axes.method, "length_m": _num(h)}
        model.Objects.AddLine(r3.Point3d(*a.tolist()), r3.Point3d(*b.tolist()), attributes("node axes", text))
    path = Path(path)
    with atomic_path(path) as tmp:
        if not model.Write(str(tmp), 7):
            raise RuntimeError(f"rhino3dm could not write {path}")
    return {
        "path": path,
        "objects": {"panels": p.panels.count, "walls": p.plies.count, "joints": p.joints.count,
                    "supports": n_support, "node axes": int(used.size)},
        "size_bytes": path.stat().st_size,
    }
