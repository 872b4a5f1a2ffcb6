"""Fabrication geometry on a planar net: panels, walls, e_dev, pyramid joints, holes, bill.

Conventions (metres, radians; see :func:`fabricate`):

* Face normals ``n_f`` are the least-squares plane normals of the (planar) faces, oriented
  like their Newell normals (counter-clockwise side). Panels sit on the ``+n_f`` side of the
  net (the net is the panel's underside), their edges bevelled along the node axes into the
  wall planes; walls and joints hang on the ``-n`` side.
* ``n_avg(a,b)`` of an edge, ``n_avg(a,b,c)`` of a vertex and the deviation error
  ``e_dev(v_i) = max_j | h n_avg(a,b)_ij - h n_avg(a,b,c)_i |`` are defined in
  :mod:`hexfem.fabrication.normals`: the paper's measure of the mismatch between a planar wall
  (both ends moved along its edge normal) and walls that meet on the averaged vertex axis. It is
  reported whatever the construction.
* Node axes d_i (:mod:`hexfem.fabrication.axes`): ``axes="offset"`` (default) the exact axes of
  a torsion-free structure (walls planar and meeting on the axes), ``"average"`` the paper's
  ``n_avg(a,b,c)``.
* Wall plane of edge ij: the quad ``v_i, v_j, v_j - h d_j, v_i - h d_i`` (``wall_normal="vertex"``:
  walls meet on the axes; planar with the offset axes, twisted with the averaged ones) or with
  ``n_avg(a,b)`` at both ends (``"edge"``: planar walls that miss the axes). Non-planarity: the
  largest corner distance to the wall's least-squares plane; the cut part is the quad projected
  onto that plane. Axis gap: the largest distance of a cut part's corners at v_i from v_i's axis
  (:func:`hexfem.fabrication.panels.axis_gap`), checked against ``edev_limit``.
* Walls as built (:mod:`hexfem.fabrication.plies`): every panel box its own wall ply on each of
  its sides, on its side of the wall plane (two plies bolted face to face on an interior edge,
  one on the boundary), its outer face the plane's cut outline, its top bevelled into the
  panel's underside (the panel sits on its plies), its ends mitred at the box's corners.
* Joints (:mod:`hexfem.fabrication.joints`): a hollow pyramid at every vertex along its axis, with
  screw apertures next to the walls; holes (:mod:`hexfem.fabrication.holes`): bolts along the
  wall edges, pilot holes where the joint screws meet the walls; the panels screwed into their
  plies' tops beside the bolts (:mod:`hexfem.fabrication.panelscrews`).

The names of those modules that make up the result are re-exported here.
"""

from __future__ import annotations

import dataclasses
import logging
import time
import warnings
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from ..arrays import readonly as _readonly
from ..defaults import (EDEV_LIMIT_M, EDGE_DISTANCE_M, HOLE_DIAMETER_M, HOLES_PER_EDGE, JOINT_PROPORTION,
                        JOINT_THICKNESS_M, PANEL_THICKNESS_M, SCREW_DIAMETER_M, SCREWS_PER_WALL, WALL_HEIGHT_M,
                        WALL_THICKNESS_M)
from ..errors import GeometryWarning, InputError
from ..net.geometry import check_closed_surface
from .holes import Holes, drop_clashing, wall_bolt_holes
from .joints import Joints, build_joints, ply_of_screws, screw_positions
from ..materials import Material, as_material
from .axes import AXES, NodeAxes, node_axes
from .normals import AVERAGING, averaged_normals, deviation_error
from .panels import WALL_NORMALS, Panels, Walls, axis_gap, build_panels, build_walls, with_holes
from .cupoverlap import cup_ply_overlap
from .panelscrews import EMBEDMENT_DIAMETERS, panel_screw_holes, screws_in_ply
from .plies import WallPlies, build_plies, ply_holes
from ..net.polymesh import PolyMesh
from ..validation import caller_stacklevel, check_slenderness, check_span, choice, extent, positive_length

__all__ = [
    "AVERAGING",
    "AXES",
    "WALL_NORMALS",
    "NodeAxes",
    "Holes",
    "Panels",
    "Walls",
    "WallPlies",
    "Joints",
    "Parts",
    "Fabrication",
    "averaged_normals",
    "deviation_error",
    "fabricate",
    "check_closed_surface",
    "bill_of_materials",
]

log = logging.getLogger("hexfem")


@dataclass(frozen=True, eq=False)
class Parts:
    """Panels, walls and joints with their materials.

    ``walls`` are the wall planes (one per net edge: the FEM's walls, the bolt lines) and
    ``plies`` the wall parts built and billed (one per box edge).
    """

    panels: Panels
    walls: Walls
    plies: WallPlies
    joints: Joints
    materials: Mapping[str, Material]


@dataclass(frozen=True, eq=False)
class Fabrication:
    """Result of :func:`fabricate`: parts plus the deviation and planarity diagnostics.

    Attributes
    ----------
    mesh : PolyMesh
        The input net.
    parts : Parts
    face_normals : (F, 3)
    n_edge : (E, 3)
        ``n_avg(a,b)`` per edge.
    n_vertex : (N, 3)
        ``n_avg(a,b,c)`` per vertex.
    axes : NodeAxes
        The node axes the walls and joints are built on.
    e_dev_edge : (E, 2)
        The paper's deviation at both ends of every edge [m] (whatever the construction).
    e_dev : (N,)
        Deviation per vertex (max over its edges) [m]; NaN for unused vertices.
    e_dev_max : float
    edev_limit : float
        The limit of e_dev and of the axis gap [m].
    edev_pass : bool
        ``e_dev_max <= edev_limit``: the paper's construction would meet the limit.
    axis_gap_edge : (E, 2)
        How far each wall's cut part misses the joint axis at both ends [m].
    axis_gap : (N,)
        Largest over the walls at each vertex [m]; NaN for vertices in no edge.
    axis_gap_max : float
    axis_pass : bool
        ``axis_gap_max <= edev_limit``: the walls meet their joints (the fabrication check).
    face_planarity : (F,)
        Input face planarity [m] (largest corner distance to the least-squares plane).
    options : Mapping
        The parameters used.
    dropped_holes : Mapping
        Holes left out because they would not fit their part, per kind.
    panel_screws : Mapping
        The panel screws' check (:mod:`hexfem.fabrication.panelscrews`): ``ply`` (H,) the ply of
        each of ``parts.panels.holes``, ``margin_m`` (H,) how far it stays inside that ply over
        its embedment (negative: it leaves it), ``embedment_m``, ``unscrewed_plies`` the plies
        holding none.
    cup_overlap : Mapping
        Where the joint cups run inside the wall plies along their folds
        (:func:`hexfem.fabrication.cupoverlap.cup_ply_overlap`): ``width_m`` (J,) the widest strip
        per joint, ``strips``, ``count``, ``max_m``, ``median_m``. A finding, not fixed.
    timings : Mapping
        Seconds per step.
    """

    mesh: PolyMesh
    parts: Parts
    face_normals: np.ndarray
    n_edge: np.ndarray
    n_vertex: np.ndarray
    axes: NodeAxes
    e_dev_edge: np.ndarray
    e_dev: np.ndarray
    e_dev_max: float
    edev_limit: float
    edev_pass: bool
    axis_gap_edge: np.ndarray
    axis_gap: np.ndarray
    axis_gap_max: float
    axis_pass: bool
    face_planarity: np.ndarray
    options: Mapping
    dropped_holes: Mapping = field(default_factory=dict)
    panel_screws: Mapping = field(default_factory=dict)
    cup_overlap: Mapping = field(default_factory=dict)
    timings: Mapping = field(default_factory=dict)

    @property
    def worst_vertex(self) -> int:
        """Vertex of the largest e_dev (-1 when there is none)."""
        return int(np.nanargmax(self.e_dev)) if np.any(np.isfinite(self.e_dev)) else -1

    @property
    def axis_gap_worst_vertex(self) -> int:
        """Vertex of the largest axis gap (-1 when there is none)."""
        return int(np.nanargmax(self.axis_gap)) if np.any(np.isfinite(self.axis_gap)) else -1

    def summary(self) -> dict:
        """JSON-ready figures (what ``hexfem fabricate`` writes to fabrication.json)."""
        p = self.parts
        wp = p.walls.planarity
        bom = bill_of_materials(self)
        return {
            "e_dev_max_m": self.e_dev_max,
            "e_dev_m": self.e_dev,
            "e_dev_worst_vertex": self.worst_vertex,
            "e_dev_mean_m": float(np.nanmean(self.e_dev)) if np.any(np.isfinite(self.e_dev)) else 0.0,
            "edev_limit_m": self.edev_limit,
            "edev_pass": self.edev_pass,
            "e_dev_fail_vertices": np.flatnonzero(np.nan_to_num(self.e_dev) > self.edev_limit),
            "axes": self.axes.method,
            "axis_gap_max_m": self.axis_gap_max,
            "axis_gap_m": self.axis_gap,
            "axis_gap_worst_vertex": self.axis_gap_worst_vertex,
            "axis_gap_pass": self.axis_pass,
            "axis_gap_fail_vertices": np.flatnonzero(np.nan_to_num(self.axis_gap) > self.edev_limit),
            "axis_kind": self.axes.kind,
            "axes_summary": self.axes.summary(),
            "wall_planarity_max_m": float(wp.max()) if wp.size else 0.0,
            "wall_planarity_m": wp,
            "wall_planarity_worst_edge": int(np.argmax(wp)) if wp.size else -1,
            "face_planarity_max_m": float(self.face_planarity.max()) if self.face_planarity.size else 0.0,
            "counts": {
                "vertices": self.mesh.n_vertices,
                "edges": self.mesh.n_edges,
                "faces": self.mesh.n_faces,
                "panels": p.panels.count,
                "walls": p.plies.count,
                "wall_planes": p.walls.count,
                "wall_butt_ends": int(p.plies.butt.sum()),
                "wall_square_ends": int(p.plies.square.sum()),
                "joints": p.joints.count,
                "panel_holes": p.panels.holes.count,
                "panel_screws_in_ply": int(np.sum(np.asarray(self.panel_screws.get("margin_m", [])) >= 0)),
                "panel_screws_missing_ply": int(np.sum(np.asarray(self.panel_screws.get("margin_m", [])) < 0)),
                "plies_without_panel_screw": int(len(self.panel_screws.get("unscrewed_plies", []))),
                "joints_overlapping_plies": int(self.cup_overlap.get("count", 0)),
                "wall_holes": p.plies.holes.count,
                "joint_apertures": p.joints.holes.count,
                "joint_screws_fitted": p.joints.bores.count,
                "joint_apertures_unfitted": p.joints.holes.count - p.joints.bores.count,
                "joint_clashes": 0 if p.joints.clashes is None else len(p.joints.clashes),
                "holes_dropped": dict(self.dropped_holes),
            },
            "unfitted_apertures": p.joints.unfitted(),
            "cup_ply_overlap": {"joints": int(self.cup_overlap.get("count", 0)), "of": p.joints.count,
                                "max_m": self.cup_overlap.get("max_m", 0.0),
                                "median_m": self.cup_overlap.get("median_m", 0.0),
                                "width_m_per_joint": np.asarray(self.cup_overlap.get("width_m", np.zeros(0)))},
            "bill_of_materials": bom,
            "total_mass_kg": bom["total_mass_kg"],
            "options": dict(self.options),
            "timings_s": dict(self.timings),
        }


# ============================================================================ bill
def bill_of_materials(fab: Fabrication) -> dict:
    """Counts, areas, volumes and masses per part kind and per material.

    Masses are volume (net of holes) times the material's density; the walls are the plies
    (one per box edge). Hardware: ``panel_screws`` through the panels into their plies' tops, ``wall_bolts`` through the
    plies of interior edges (one bolt through both plies of each hole pair), ``screws`` the fitted
    joint screws (``Joints.fitted``: an aperture whose pilot hole is left out is neither printed
    nor billed); a joint's ``holes`` are its printed bores.
    """
    p = fab.parts
    rows = []
    for kind, part, mat_key in (
        ("panel", p.panels, "panel"),
        ("wall", p.plies, "wall"),
        ("joint", p.joints, "joint"),
    ):
        mat = p.materials[mat_key]
        area = float(part.area.sum()) if kind != "joint" else 0.0
        volume = float(part.volume.sum())
        thickness = part.thickness
        rows.append(
            {
                "part": kind,
                "count": part.count,
                "material": mat.name,
                "thickness_m": thickness,
                "density_kg_m3": mat.density,
                "area_m2": area,
                "volume_m3": volume,
                "mass_kg": volume * mat.density,
                "holes": (part.bores if kind == "joint" else part.holes).count,
            }
        )
    by_material: dict[str, dict] = {}
    for r in rows:
        m = by_material.setdefault(
            r["material"], {"material": r["material"], "count": 0, "area_m2": 0.0, "volume_m3": 0.0, "mass_kg": 0.0}
        )
        m["count"] += r["count"]
        m["area_m2"] += r["area_m2"]
        m["volume_m3"] += r["volume_m3"]
        m["mass_kg"] += r["mass_kg"]
    hw = {
        "panel_screws": int((p.panels.holes.kind == "screw").sum()),
        "wall_bolts": int(((p.walls.holes.kind == "bolt")
                           & (fab.mesh.edge_face_count[p.walls.holes.part] == 2)).sum()),
        "screws": int((p.joints.bores.kind == "screw").sum()),  # the fitted joint screws (Joints.fitted)
        "bolt_diameter_m": fab.options.get("hole_diameter"),
        "screw_diameter_m": fab.options.get("screw_diameter"),
    }
    return {
        "parts": rows,
        "materials": list(by_material.values()),
        "hardware": hw,
        "total_mass_kg": float(sum(r["mass_kg"] for r in rows)),
    }


def _with_fitted(joints: Joints, pilot_aperture: np.ndarray) -> Joints:
    """``joints`` with ``fitted`` (the apertures whose screw keeps a pilot hole: ``pilot_aperture``,
    the aperture of every pilot in the plies) and ``volume`` net of the printed bores only;
    the apertures left without a pilot are warned about once."""
    fitted = np.zeros(joints.holes.count, bool)
    fitted[pilot_aperture] = True
    bores = joints.holes.subset(fitted)
    volume = joints.solid_volume - np.bincount(bores.part, weights=bores.removed_volume, minlength=joints.count)
    joints = dataclasses.replace(joints, fitted=_readonly(fitted), volume=volume)
    if not fitted.all():
        first = joints.unfitted()[0]
        warnings.warn(
            f"{int((~fitted).sum())} of {fitted.size} joint screw apertures reach no pilot hole (their pilot is left "
            f"out: within a diameter of another hole of its ply, a wall bolt or another screw's pilot, or outside the "
            f"ply), e.g. joint {first['joint']} (vertex {first['vertex']}) face {first['face']}: they are not printed, "
            f"billed or checked (all listed in the fabrication summary's unfitted_apertures)", GeometryWarning, stacklevel=caller_stacklevel())
    return joints


def fabricate(
    mesh: PolyMesh,
    *,
    panel_thickness: float = PANEL_THICKNESS_M,
    wall_height: float = WALL_HEIGHT_M,
    wall_thickness: float = WALL_THICKNESS_M,
    joint_thickness: float = JOINT_THICKNESS_M,
    joint_proportion: float = JOINT_PROPORTION,
    joint_depth: float | None = None,
    hole_diameter: float = HOLE_DIAMETER_M,
    screw_diameter: float = SCREW_DIAMETER_M,
    edge_distance: float = EDGE_DISTANCE_M,
    screw_edge_distance: float | None = None,
    screws_per_wall: int = SCREWS_PER_WALL,
    holes_per_edge: int = HOLES_PER_EDGE,
    edev_limit: float = EDEV_LIMIT_M,
    axes: str = "offset",
    averaging: str = "unit",
    wall_normal: str = "vertex",
    planarity_tol: float = 1e-3,
    on_nonplanar: str = "error",
    on_unconverged: str = "error",
    panel_material: "Material | str" = "plywood",
    wall_material: "Material | str" = "plywood",
    joint_material: "Material | str" = "petg",
) -> Fabrication:
    """Fabrication geometry of a planar polygon net.

    Parameters
    ----------
    mesh : PolyMesh
        Planar net (every face planar within ``planarity_tol``), consistently oriented.
    panel_thickness : float
        Panel material thickness along the face normal [m] (12 mm plywood).
    wall_height : float
        Wall height h [m]; also the length of the vectors compared by e_dev (0.1 m).
    wall_thickness : float
        [m].
    joint_thickness : float
        Shell thickness of the printed pyramid joints [m].
    joint_proportion : float
        lambda in (0, 0.5]: the joint's base corners lie at this fraction of each edge.
    joint_depth : float, optional
        d: depth of the joint's base below the vertex along its axis [m]; default
        ``wall_height``.
    hole_diameter, screw_diameter : float
        Wall bolt holes, and joint screw apertures / wall pilot holes / panel screw holes [m].
    edge_distance : float
        Distance of bolt holes from the wall's top edge [m].
    screw_edge_distance : float, optional
        Distance of joint apertures from the joint's lateral edge [m]; default
        ``2.5 * screw_diameter``.
    screws_per_wall : int
        Screws from each lateral face of a joint into each wall it meets (1 to 3; 2 gives every
        box a joint screw group that is not on one line).
    holes_per_edge : int
        Bolt holes per edge on each wall (0 for none); the panel screws go midway beside them.
    edev_limit : float
        Limit of the axis gap (the fabrication check) and of the paper's e_dev [m] (4 mm).
    axes : {"offset", "average"}
        Node axes: exact offset-mesh axes (planar walls meeting on them), or the paper's
        averaged normals n_avg(a,b,c) (:mod:`hexfem.fabrication.axes`).
    averaging : {"unit", "area", "angle"}
    wall_normal : {"vertex", "edge"}
        Wall ends moved along the axis of the end vertex, or along n_avg(a,b) of the edge.
    planarity_tol : float
        Largest accepted corner distance of a face to its plane [m].
    on_nonplanar : {"error", "warn"}
        What a face beyond ``planarity_tol`` causes (panels are projected onto their planes).
    on_unconverged : {"error", "warn"}
        What a boundary-axis solve that does not converge causes (ConvergenceError, or a
        ConvergenceWarning and its best iterate).
    panel_material, wall_material, joint_material : Material or str

    Returns
    -------
    Fabrication

    Raises
    ------
    InputError
        Non-positive dimensions, unknown options, non-planar faces (``on_nonplanar="error"``),
        joints whose shell thickness does not fit.
    ConvergenceError
        The boundary axes did not converge (``on_unconverged="error"``).
    """
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    if not isinstance(mesh, PolyMesh):
        raise InputError(f"mesh must be a PolyMesh, got {type(mesh).__name__}")
    panel_thickness = positive_length("panel_thickness", panel_thickness)
    span = extent(mesh.vertices)
    check_span(span, "the net")
    check_slenderness(span, panel_thickness, "panel_thickness")
    wall_height = positive_length("wall_height", wall_height)
    wall_thickness = positive_length("wall_thickness", wall_thickness)
    joint_thickness = positive_length("joint_thickness", joint_thickness)
    joint_proportion = positive_length("joint_proportion", joint_proportion, "(fraction of the edge)")
    if joint_proportion > 0.5:
        raise InputError(f"joint_proportion={joint_proportion!r} is not allowed; give a fraction in (0, 0.5]")
    joint_depth = wall_height if joint_depth is None else positive_length("joint_depth", joint_depth)
    hole_diameter = positive_length("hole_diameter", hole_diameter)
    screw_diameter = positive_length("screw_diameter", screw_diameter)
    edge_distance = positive_length("edge_distance", edge_distance)
    screw_edge_distance = (
        2.5 * screw_diameter if screw_edge_distance is None else positive_length("screw_edge_distance", screw_edge_distance)
    )
    edev_limit = positive_length("edev_limit", edev_limit)
    planarity_tol = positive_length("planarity_tol", planarity_tol)
    if isinstance(holes_per_edge, bool) or not isinstance(holes_per_edge, (int, np.integer)) or holes_per_edge < 0:
        raise InputError(f"holes_per_edge={holes_per_edge!r} is not allowed; give an integer >= 0")
    holes_per_edge = int(holes_per_edge)
    screw_positions(screws_per_wall)  # refuses a count outside 1..MAX_SCREWS_PER_WALL
    screws_per_wall = int(screws_per_wall)
    axes = choice("axes", axes, AXES)
    averaging = choice("averaging", averaging, AVERAGING)
    wall_normal = choice("wall_normal", wall_normal, WALL_NORMALS)
    on_nonplanar = choice("on_nonplanar", on_nonplanar, ("error", "warn"))
    on_unconverged = choice("on_unconverged", on_unconverged, ("error", "warn"))
    if edge_distance <= 0.5 * hole_diameter:
        raise InputError(
            f"edge_distance={edge_distance!r} m is not allowed; it must exceed the hole radius {0.5 * hole_diameter} m"
        )
    if edge_distance >= wall_height and holes_per_edge:
        raise InputError(
            f"edge_distance={edge_distance!r} m is not allowed; it must be smaller than wall_height={wall_height} m"
        )
    mats = {}
    for key, value in (("panel", panel_material), ("wall", wall_material), ("joint", joint_material)):
        try:
            mats[key] = as_material(value)
        except InputError as exc:
            raise InputError(f"{key}_material: {exc}") from None
    materials = dict(mats)  # plain dicts: results must pickle (the stage cache)
    if mesh.n_faces == 0:
        raise InputError("the net has no faces")
    if not mesh.is_manifold:
        raise InputError("the net is not manifold: an edge is shared by more than two faces")
    if not mesh.is_oriented:
        raise InputError("the net is not consistently oriented: neighbouring faces run an edge the same way")

    t0 = time.perf_counter()
    nf, _, dist = mesh.face_planes()
    planarity = np.maximum.reduceat(np.abs(dist), mesh.face_offsets[:-1])
    worst = int(np.argmax(planarity))
    if planarity[worst] > planarity_tol:
        n_bad = int((planarity > planarity_tol).sum())
        msg = (
            f"the net is not planar: face {worst} is {planarity[worst] * 1e3:.3g} mm off its plane "
            f"(planarity_tol={planarity_tol * 1e3:.3g} mm; {n_bad} face(s) exceed it); planarize it first"
        )
        if on_nonplanar == "error":
            raise InputError(msg)
        warnings.warn(msg + "; panels are projected onto their planes", GeometryWarning, stacklevel=caller_stacklevel())
    n_edge, n_vertex = averaged_normals(mesh, averaging=averaging, face_normals=nf)
    per_end, per_vertex = deviation_error(mesh, n_edge, n_vertex, wall_height=wall_height)
    e_dev_max = float(np.nanmax(per_vertex)) if np.any(np.isfinite(per_vertex)) else 0.0
    timings["normals_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    node = node_axes(mesh, method=axes, face_normals=nf, n_vertex=n_vertex, on_unconverged=on_unconverged)
    timings["axes_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    panels = build_panels(mesh, nf, dist, node.directions, thickness=panel_thickness)
    timings["panels_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    walls = build_walls(mesh, n_edge, node.directions, height=wall_height, thickness=wall_thickness,
                        wall_normal=wall_normal)
    gap_end, gap = axis_gap(mesh, walls["mid_corners"], node.directions)
    gap_max = float(np.nanmax(gap)) if np.any(np.isfinite(gap)) else 0.0
    bolts = wall_bolt_holes(walls, hole_diameter=hole_diameter, edge_distance=edge_distance, holes_per_edge=holes_per_edge)
    timings["walls_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    plies = build_plies(mesh, walls, nf, thickness=wall_thickness)
    joints, pilots, pilot_aperture, drop_joint, drop_pilot = build_joints(
        mesh, node.directions, walls, proportion=joint_proportion, depth=joint_depth, thickness=joint_thickness,
        screw_diameter=screw_diameter, screw_edge_distance=screw_edge_distance, screws_per_wall=screws_per_wall,
        plies=plies,
    )
    timings["joints_s"] = time.perf_counter() - t0
    # a pilot belongs to the ply its screw comes from: pilots of the two plies of an edge never clash
    pilot_ply = ply_of_screws(plies, pilots.part, pilots.center - wall_thickness * pilots.axis)
    pilots, kept = drop_clashing(pilots, bolts, pilot_ply)
    pilot_aperture = pilot_aperture[kept]
    drop_pilot += int((~kept).sum())
    wall_holes = Holes.concat([bolts, pilots])
    if plies["square"].any():
        k = int(np.flatnonzero(plies["square"].any(axis=1))[0])
        warnings.warn(
            f"{int(plies['square'].sum())} wall ply ends are square, overlapping the other ply of their box "
            f"corner near the axis (e.g. box {int(plies['face'][k])} on edge {int(plies['edge'][k])}): a mitre "
            f"or butt joint would fold the ply there (a sharp corner, a steeply leaning axis or "
            f"wall_thickness={wall_thickness!r} m too thick for the wall)",
            GeometryWarning, stacklevel=caller_stacklevel(),
        )
    p_holes, keep = ply_holes(plies, wall_holes)
    drop_pilot += int((~keep & (wall_holes.kind == "pilot")).sum())
    drop_wall_bolt = int((~keep & (wall_holes.kind == "bolt")).sum())
    joints = _with_fitted(joints, pilot_aperture[keep[wall_holes.kind == "pilot"]])
    wall_holes = wall_holes.subset(keep)
    walls_obj = Walls(**walls, holes=wall_holes)
    # the panels screwed down into their plies' tops, beside the wall-pair bolts (hexfem.fabrication.panelscrews)
    screws, screw_ply = panel_screw_holes(panels, plies, bolts, walls, screw_diameter=screw_diameter,
                                          embedment=EMBEDMENT_DIAMETERS * screw_diameter, end_distance=screw_edge_distance, joint_proportion=joint_proportion,
                                          bolts_per_edge=holes_per_edge)
    screw_margin = screws_in_ply(screws, screw_ply, plies, embedment=EMBEDMENT_DIAMETERS * screw_diameter)
    panels = with_holes(panels, screws)
    unscrewed = np.setdiff1d(np.arange(len(plies["edge"])), screw_ply)
    missing = np.flatnonzero(screw_margin < 0)
    if missing.size or unscrewed.size:
        k = int(missing[0]) if missing.size else -1
        warnings.warn(
            (f"{missing.size} of {screws.count} panel screws leave their ply (e.g. panel {int(screws.part[k])}: "
             f"{-screw_margin[k] * 1e3:.2g} mm beyond it over its {EMBEDMENT_DIAMETERS * screw_diameter * 1e3:.3g} mm "
             "embedment)" if missing.size else f"all {screws.count} panel screws stay inside their ply")
            + (f"; {unscrewed.size} of {len(plies['edge'])} plies hold no panel screw (no place beside their edge's "
               f"bolts, outside the joints' reach and {screw_edge_distance * 1e3:.3g} mm inside the ply's ends: a "
               "shorter joint_proportion or fewer holes_per_edge)" if unscrewed.size else ""),
            GeometryWarning, stacklevel=caller_stacklevel())
    p_hole_vol = np.bincount(p_holes.part, weights=p_holes.removed_volume, minlength=len(plies["edge"]))
    plies_obj = WallPlies(**plies, volume=plies["solid_volume"] - p_hole_vol, holes=p_holes)
    dropped = {"joint_screws": drop_joint, "wall_pilots": drop_pilot,
               "wall_bolts": drop_wall_bolt}
    if any(dropped.values()):
        warnings.warn(
            "holes left out because they do not fit their part (closer to the outline than their "
            "radius): " + ", ".join(f"{v} {k}" for k, v in dropped.items() if v)
            + "; reduce edge_distance/screw_edge_distance or the diameters, or enlarge the joints",
            GeometryWarning,
            stacklevel=caller_stacklevel(),
        )
    parts = Parts(panels=panels, walls=walls_obj, plies=plies_obj, joints=joints, materials=materials)
    overlap = cup_ply_overlap(mesh, joints, plies, walls)
    if overlap["count"]:
        jw = int(np.argmax(overlap["width_m"]))
        warnings.warn(
            f"the joint cups of {overlap['count']} of {joints.count} joints run inside their wall plies along their "
            f"folds (strips of median {overlap['median_m'] * 1e3:.3g} mm, widest {overlap['max_m'] * 1e3:.3g} mm at "
            f"joint {jw} (vertex {int(joints.vertex[jw])})): the cup and the plies cannot both be built as drawn; "
            "a node of another shape is needed (listed in the fabrication summary's cup_ply_overlap)",
            GeometryWarning, stacklevel=caller_stacklevel())
    options = {
        "panel_thickness": panel_thickness,
        "wall_height": wall_height,
        "wall_thickness": wall_thickness,
        "joint_thickness": joint_thickness,
        "joint_proportion": joint_proportion,
        "joint_depth": joint_depth,
        "hole_diameter": hole_diameter,
        "screw_diameter": screw_diameter,
        "edge_distance": edge_distance,
        "screw_edge_distance": screw_edge_distance,
        "screws_per_wall": screws_per_wall,
        "holes_per_edge": holes_per_edge,
        "edev_limit": edev_limit,
        "axes": axes,
        "averaging": averaging,
        "wall_normal": wall_normal,
        "planarity_tol": planarity_tol,
        "on_nonplanar": on_nonplanar,
        "on_unconverged": on_unconverged,
        "materials": {k: m.to_dict() for k, m in materials.items()},
    }
    timings["total_s"] = time.perf_counter() - t_start
    fab = Fabrication(
        mesh=mesh,
        parts=parts,
        face_normals=_readonly(nf),
        n_edge=_readonly(n_edge),
        n_vertex=_readonly(n_vertex),
        axes=node,
        e_dev_edge=_readonly(per_end),
        e_dev=_readonly(per_vertex),
        e_dev_max=e_dev_max,
        edev_limit=edev_limit,
        edev_pass=bool(e_dev_max <= edev_limit),
        axis_gap_edge=_readonly(gap_end),
        axis_gap=_readonly(gap),
        axis_gap_max=gap_max,
        axis_pass=bool(gap_max <= edev_limit),
        face_planarity=_readonly(planarity),
        options=dict(options),
        dropped_holes=dict(dropped),
        cup_overlap=dict(overlap),
        panel_screws={"ply": _readonly(screw_ply), "margin_m": _readonly(screw_margin),
                      "embedment_m": EMBEDMENT_DIAMETERS * screw_diameter, "unscrewed_plies": _readonly(unscrewed)},
        timings=dict(timings),
    )
    log.info(
        "fabricate: %d panels, %d wall plies on %d edges, %d joints on %s axes; axis gap max %.3g mm "
        "(limit %.3g mm: %s); wall planarity max %.3g mm; the paper's e_dev max %.3g mm",
        panels.count, plies_obj.count, walls_obj.count, joints.count, axes, gap_max * 1e3, edev_limit * 1e3,
        "pass" if fab.axis_pass else "FAIL", float(walls_obj.planarity.max()) * 1e3, e_dev_max * 1e3,
    )
    return fab
