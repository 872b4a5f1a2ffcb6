"""Shop files of a fabrication: DXF cut sheets, STL joints, STEP and 3DM assemblies, bill of materials.

All shop files are in millimetres (DXF ``$INSUNITS`` = 4, STL by convention, STEP as its
header says); the JSON/CSV bill is in SI units.

* ``panels.dxf`` / ``walls.dxf``: every panel / wall ply outline (layer ``CUT``) in its own
  plane, its holes as circles (layer ``HOLES``) and its id as text (layer ``LABELS``:
  ``P<face>``, ``B<face>-S<side> W<edge> v<i>-v<j>``: the box, its side, the wall plane), laid
  out in rows of at most ``sheet_width``. A ply's cut outline is its outer face (the one that
  lies on the wall plane, against the neighbouring box's ply); its inner face, smaller by the
  bevelled top and the mitred ends (:mod:`hexfem.fabrication.plies`), is drawn in the same
  frame on layer ``BEVEL``, as is a panel's top outline (its edges bevelled along the node
  axes into the wall planes). Every wall plane has one ply per box: two on an interior edge.
* ``joints/joint_v<vertex>.stl``: one binary STL per joint with its screw apertures
  (24-gons joined by bores, triangulated here in numpy/scipy), its apex at the origin.
* ``walls.obj``: one quad per wall plane (face e = edge e), the cut outline on the wall's
  best-fit plane (where the two plies of an interior edge touch; a boundary ply's outer face)
  in the structure's 3D position, in metres like the net; corners v_i, v_j, bottom at v_j,
  bottom at v_i, four vertices per wall (not shared).
* ``assembly.step``: panels (bevelled slabs), wall plies (hexahedra, one per box edge) and
  joints, in place; volumes in the order joints (joint order), panels (face order), plies
  (half-edge order: ``WallPlies``); holes and apertures only with ``step_holes`` (the DXF
  sheets and STL files always have them).
* ``assembly.3dm``: the Rhino model in metres (:mod:`hexfem.fabrication.rhino`): panels, walls
  and joints as meshes on their layers with user text, the support points and the node axes.
* ``bom.json`` / ``bom.csv`` and ``parts.csv`` (one row per part).

The DXF sheets and the bill are written here, the STL files by :mod:`hexfem.fabrication.stl`, the
STEP assembly by :mod:`hexfem.fabrication.step` and the 3DM by :mod:`hexfem.fabrication.rhino`
(their writers are re-exported).
"""

from __future__ import annotations

import csv
import io
import json
import time
from pathlib import Path

import numpy as np

from ..errors import InputError
from .partmesh import joint_meshes
from .plies import ply_labels
from .stage import Fabrication, Holes, bill_of_materials
from ..files import to_jsonable
from .rhino import write_rhino
from .step import write_step
from .stl import joint_print_mesh, read_stl, write_joint_stls, write_stl
from ..units import MM

__all__ = [
    "write_dxf_sheets",
    "write_walls_obj",
    "write_stl",
    "read_stl",
    "joint_print_mesh",
    "write_joint_stls",
    "write_step",
    "write_rhino",
    "write_bom",
    "write_shop_files",
    "part_labels",
]


def part_labels(fab: Fabrication) -> dict[str, list[str]]:
    """Labels of every part by kind: ``P<face>``, ``B<face>-S<side> W<edge> v<i>-v<j>`` (wall plies), ``J v<vertex>``."""
    p = fab.parts
    return {
        "panel": [f"P{f}" for f in range(p.panels.count)],
        "wall": ply_labels(p.plies, p.walls.edges),
        "joint": [f"J v{v}" for v in p.joints.vertex.tolist()],
    }


# ============================================================================ DXF
def _layout(sizes: np.ndarray, *, sheet_width: float, gap: float) -> np.ndarray:
    """Shelf layout of (P, 2) bounding-box sizes -> (P, 2) lower-left offsets."""
    out = np.zeros_like(sizes)
    x = y = row_h = 0.0
    for i, (w, h) in enumerate(sizes):
        if x > 0 and x + w > sheet_width:
            x, y, row_h = 0.0, y + row_h + gap, 0.0
        out[i] = (x, y)
        x += w + gap
        row_h = max(row_h, h)
    return out


def _write_dxf(path: Path, outlines: list[np.ndarray], holes: Holes, labels: list[str], *, sheet_width, gap, text_height,
               bevels: list[np.ndarray] | None = None):
    import ezdxf

    doc = ezdxf.new("R2010", setup=True)
    doc.header["$INSUNITS"] = 4  # millimetres
    doc.header["$MEASUREMENT"] = 1
    for name, color in (("CUT", 7), ("HOLES", 1), ("LABELS", 3)) + ((("BEVEL", 5),) if bevels is not None else ()):
        doc.layers.add(name, color=color)
    msp = doc.modelspace()
    lo = np.array([o.min(axis=0) for o in outlines])
    hi = np.array([o.max(axis=0) for o in outlines])
    offs = _layout((hi - lo) * MM, sheet_width=sheet_width * MM, gap=gap * MM) - lo * MM
    groups = holes.grouped(len(outlines))
    for i, (outline, label) in enumerate(zip(outlines, labels)):
        pts = outline * MM + offs[i]
        msp.add_lwpolyline(pts.tolist(), close=True, dxfattribs={"layer": "CUT"})
        if bevels is not None:
            msp.add_lwpolyline((bevels[i] * MM + offs[i]).tolist(), close=True, dxfattribs={"layer": "BEVEL"})
        for h in groups[i]:
            c = holes.uv[h] * MM + offs[i]
            msp.add_circle(c.tolist(), radius=0.5 * holes.diameter[h] * MM, dxfattribs={"layer": "HOLES"})
        centre = pts.mean(axis=0)
        msp.add_text(label, height=text_height * MM, dxfattribs={"layer": "LABELS"}).set_placement(
            centre.tolist(), align=ezdxf.enums.TextEntityAlignment.MIDDLE_CENTER
        )
    doc.saveas(path)


def write_dxf_sheets(
    fab: Fabrication, directory: str | Path, *, sheet_width: float = 2.44, gap: float = 0.02, text_height: float = 0.015
) -> list[Path]:
    """Write ``panels.dxf`` and ``walls.dxf`` (one outline per wall ply; millimetres) into ``directory``.

    Parameters
    ----------
    sheet_width : float
        Row width of the layout [m] (a 2440 mm plywood sheet).
    gap : float
        Space between parts [m].
    text_height : float
        Label height [m].
    """
    directory = Path(directory)
    p = fab.parts
    pan, ply = p.panels, p.plies
    panel_outlines = [pan.outline(f) for f in range(pan.count)]
    labels = part_labels(fab)
    th = min(text_height, 0.3 * ply.height)
    out = []
    for name, outlines, holes, labels, bevels in (
        ("panels.dxf", panel_outlines, pan.holes, labels["panel"],
         [pan.top_uv[pan.offsets[f] : pan.offsets[f + 1]] for f in range(pan.count)]),
        ("walls.dxf", list(ply.uv), ply.holes, labels["wall"], list(ply.inner_uv)),
    ):
        path = directory / name
        _write_dxf(path, outlines, holes, labels, sheet_width=sheet_width, gap=gap, text_height=th, bevels=bevels)
        out.append(path)
    return out


# ============================================================================ walls.obj
def write_walls_obj(fab: Fabrication, path: str | Path) -> Path:
    """Write the wall planes as an OBJ of quads (metres, in place; see the module doc)."""
    path = Path(path)
    wal = fab.parts.walls
    pts = wal.mid_corners.reshape(-1, 3)
    faces = np.arange(pts.shape[0]).reshape(-1, 4) + 1
    lines = [f"# hexfem walls: {wal.count} wall planes (face e = edge e; the plies of the boxes touch on them), metres; "
             f"axes {fab.axes.method}, height {wal.height:g} m, thickness {wal.thickness:g} m"]
    lines += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in pts]
    lines += [f"f {a} {b} {c} {d}" for a, b, c, d in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


# ============================================================================ bill
_PART_FIELDS = ("part", "id", "label", "material", "thickness_m", "area_m2", "volume_m3", "mass_kg", "holes")


def _part_rows(fab: Fabrication) -> list[dict]:
    """One row per part (``_PART_FIELDS``) for parts.csv."""
    p = fab.parts
    rows = []
    names = part_labels(fab)
    for kind, part in (("panel", p.panels), ("wall", p.plies), ("joint", p.joints)):
        mat, labels = p.materials[kind], names[kind]
        nh = np.bincount((part.bores if kind == "joint" else part.holes).part, minlength=part.count)
        area = part.area if kind != "joint" else np.zeros(part.count)
        for i in range(part.count):
            rows.append(
                {
                    "part": kind,
                    "id": i,
                    "label": labels[i],
                    "material": mat.name,
                    "thickness_m": part.thickness,
                    "area_m2": float(area[i]),
                    "volume_m3": float(part.volume[i]),
                    "mass_kg": float(part.volume[i] * mat.density),
                    "holes": int(nh[i]),
                }
            )
    return rows


def write_bom(fab: Fabrication, directory: str | Path) -> list[Path]:
    """Write ``bom.json``, ``bom.csv`` (per part kind and per material) and ``parts.csv``."""
    directory = Path(directory)
    bom = bill_of_materials(fab)
    files = []
    path = directory / "bom.json"
    path.write_text(json.dumps(to_jsonable(bom), indent=1) + "\n")
    files.append(path)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["group", "name", "count", "material", "thickness_m", "density_kg_m3", "area_m2", "volume_m3", "mass_kg", "holes"])
    for r in bom["parts"]:
        w.writerow(["part", r["part"], r["count"], r["material"], r["thickness_m"], r["density_kg_m3"],
                    r["area_m2"], r["volume_m3"], r["mass_kg"], r["holes"]])
    for m in bom["materials"]:
        w.writerow(["material", m["material"], m["count"], m["material"], "", "", m["area_m2"], m["volume_m3"], m["mass_kg"], ""])
    w.writerow(["total", "all", sum(r["count"] for r in bom["parts"]), "", "", "", "", "", bom["total_mass_kg"], ""])
    path = directory / "bom.csv"
    path.write_text(buf.getvalue())
    files.append(path)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=_PART_FIELDS, lineterminator="\n")
    w.writeheader()
    w.writerows(_part_rows(fab))
    path = directory / "parts.csv"
    path.write_text(buf.getvalue())
    files.append(path)
    return files


# ============================================================================ everything
def write_shop_files(
    fab: Fabrication,
    directory: str | Path,
    *,
    dxf: bool = True,
    stl: bool = True,
    step: bool = True,
    bom: bool = True,
    rhino: bool = True,
    obj: bool = True,
    step_holes: bool = False,
    joint_apertures: bool = True,
    supports: dict | None = None,
    utilisation: np.ndarray | None = None,
    wall_utilisation: np.ndarray | None = None,
) -> dict:
    """Write every shop file of ``fab`` into ``directory`` (which must exist).

    ``supports`` (label -> net vertex ids), ``utilisation`` (per panel, from a FEM check) and
    ``wall_utilisation`` (per wall, from a check of the panel boxes) go into ``assembly.3dm``
    (see :func:`hexfem.fabrication.rhino.write_rhino`).

    Returns
    -------
    dict
        ``files`` (paths relative to ``directory``), ``timings_s``, ``joint_checks`` (the
        watertightness of every joint STL mesh, volume in m³) and ``joint_volumes_m3`` (the
        OpenCASCADE volumes of the STEP's joint solids, with apertures if ``step_holes``).
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise InputError(f"output directory {str(directory)!r} does not exist")
    files: list[Path] = []
    timings: dict[str, float] = {}
    out: dict = {}
    if dxf:
        t0 = time.perf_counter()
        files += write_dxf_sheets(fab, directory)
        timings["dxf_s"] = time.perf_counter() - t0
    if obj:
        t0 = time.perf_counter()
        files.append(write_walls_obj(fab, directory / "walls.obj"))
        timings["obj_s"] = time.perf_counter() - t0
    if bom:
        t0 = time.perf_counter()
        files += write_bom(fab, directory)
        timings["bom_s"] = time.perf_counter() - t0
    # the joints' print meshes, built once for the STL files and the 3dm
    t0 = time.perf_counter()
    jmeshes = joint_meshes(fab, apertures=joint_apertures) if (stl or rhino) else None
    timings["joint_meshes_s"] = time.perf_counter() - t0
    if stl:
        t0 = time.perf_counter()
        stl_files, checks = write_joint_stls(fab, directory, meshes=jmeshes)
        files += stl_files
        out["joint_checks"] = checks
        timings["stl_s"] = time.perf_counter() - t0
    if step:
        t0 = time.perf_counter()
        step_out = write_step(fab, directory / "assembly.step", holes=step_holes)
        files.append(directory / "assembly.step")
        out["joint_volumes_m3"] = step_out["joint_volumes_m3"]
        timings.update(step_out["timings_s"])
        timings["step_s"] = time.perf_counter() - t0
    if rhino:
        t0 = time.perf_counter()
        write_rhino(fab, directory / "assembly.3dm", supports=supports, utilisation=utilisation,
                    wall_utilisation=wall_utilisation, joint_meshes=jmeshes)
        files.append(directory / "assembly.3dm")
        timings["rhino_s"] = time.perf_counter() - t0
    out["files"] = [str(f.relative_to(directory)) for f in files]
    out["timings_s"] = timings
    return out
