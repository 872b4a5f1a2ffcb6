"""The pipeline's stages: each maps its part of a scene onto one pure hexfem stage function."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from hexfem.errors import InputError
from hexfem.net.grid import hexagon_net
from hexfem.materials import get_material

from .runner import Stage
from .scene import Scene

__all__ = ["pipeline_stages", "fem_problem", "fem_load_set", "analysed_loads"]

log = logging.getLogger("hexfem")


def _section(name: str):
    def params(scene: Scene) -> dict:
        return dataclasses.asdict(getattr(scene, name))

    return params


# ---------------------------------------------------------------------- grid
def _grid(p: dict, inputs: dict):
    return hexagon_net(p["n"], side=p["side"])


# ---------------------------------------------------------------------- formfind
def _formfind_params(scene: Scene) -> dict:
    p = dataclasses.asdict(scene.formfind)
    fab = scene.fabricate
    # lumped self-weight of the panels: area x thickness x density
    p["areal_density_kg_m2"] = fab.panel_thickness * get_material(fab.panel_material).density
    return p


def _formfind(p: dict, inputs: dict):
    from hexfem.formfinding import form_find

    net = inputs["grid"]
    return form_find(
        net.mesh,
        supports=_selector(p["supports"], net),
        springs=p["springs"],
        stiffness=p["stiffness"],
        rest_length_factor=p["rest_length_factor"],
        boundary_stiffness_factor=p["boundary_stiffness_factor"],
        areal_density_kg_m2=p["areal_density_kg_m2"],
        rise=p["rise"] if p["rise"] > 0 else None,
        method=p["method"],
        invert=p["invert"],
    )


def _selector(value: str, net) -> object:
    """The grid knows its own corners; other selectors go to hexfem as they are."""
    if value == "corners":
        return np.unique(net.corner_vertices)
    if value == "corner-faces":
        from hexfem.net.selection import corner_face_vertices

        return corner_face_vertices(net.mesh, net.corner_vertices)
    return value


# ---------------------------------------------------------------------- planarize
def _planarize(p: dict, inputs: dict):
    from hexfem.planarization import planarize

    net = inputs["grid"]
    return planarize(inputs["formfind"].mesh, fixed=_selector(p["fixed"], net), tol=p["tol"],
                     max_iter=p["max_iter"], fairness=p["fairness"])


# ---------------------------------------------------------------------- fabricate
def _fabricate(p: dict, inputs: dict):
    return _fabrication(p, inputs["planarize"].mesh)


#: The last fabrication made in this process, with the digest of its parameters and net: the FEM
#: stage of panel boxes builds them from the same fabricate() call the fabricate stage has just
#: made, and takes that one (5 s CPU on the default pavilion) instead of making it again.
_LAST_FABRICATION: list = []  # [(digest, Fabrication)]


def _fabrication(p: dict, mesh):
    """The fabrication of a planarized net from the scene's [fabricate] parameters (the last one
    made in this process when its parameters and net are these)."""
    import json

    from hexfem.arrays import digest
    from hexfem.files import to_jsonable

    key = digest(np.frombuffer(json.dumps(to_jsonable(p), sort_keys=True).encode(), np.uint8),
                 mesh.vertices, mesh.face_offsets, mesh.face_indices)
    if _LAST_FABRICATION and _LAST_FABRICATION[0][0] == key:
        return _LAST_FABRICATION[0][1]
    fab = _fabricate_net(p, mesh)
    _LAST_FABRICATION[:] = [(key, fab)]
    return fab


def _fabricate_net(p: dict, mesh):
    from hexfem.fabrication import fabricate

    return fabricate(
        mesh,
        panel_thickness=p["panel_thickness"],
        wall_height=p["wall_height"],
        wall_thickness=p["wall_thickness"],
        hole_diameter=p["hole_diameter"],
        joint_proportion=p["joint_proportion"],
        joint_thickness=p["joint_thickness"],
        screw_diameter=p["screw_diameter"],
        screws_per_wall=p["screws_per_wall"],
        edev_limit=p["edev_limit"],
        axes=p["axes"],
        panel_material=p["panel_material"],
        wall_material=p["wall_material"],
        joint_material=p["joint_material"],
    )


# ---------------------------------------------------------------------- fem
def _fem_params(scene: Scene) -> dict:
    # the global analysis's own parameters (the joint check, the model comparison and the
    # panels-alone comparison are stages of their own: asking for them does not re-run it)
    p = dataclasses.asdict(scene.analysis)
    del p["joint_check"], p["compare_models"], p["compare_panels"]
    p["panel_thickness"] = scene.fabricate.panel_thickness
    p["panel_material"] = scene.fabricate.panel_material
    if scene.analysis.walls:
        # the boxes are fabricated by the same fabricate() call as the fabricate stage
        p["fabricate"] = dataclasses.asdict(scene.fabricate)
    else:
        del p["wall_plies"], p["joints"], p["screw_slip_factor"]
    return p


def fem_boxes(p: dict, mesh):
    """The panel boxes of the analysis (None for the panels alone)."""
    if not p["walls"]:
        return None
    from hexfem.fem.boxes import panel_boxes

    return panel_boxes(_fabrication(p["fabricate"], mesh), wall_plies=p["wall_plies"], joints=p["joints"],
                       slip_factor=p["screw_slip_factor"])


def fem_problem(p: dict, net, mesh):
    """Structure, supports and loads of the analysis stage (shared with the studies).

    With ``walls`` the structure is the panel boxes of the scene's fabrication; supports are
    given on the net either way (its vertices, corners and edges are the structure's).
    """
    return _problem(p, net, mesh)[1:]


def _problem(p: dict, net, mesh):
    from hexfem.fem import Structure, parse_loads, parse_support

    boxes = fem_boxes(p, mesh)
    if boxes is not None:
        structure = boxes.structure
    else:
        structure = Structure.panels(mesh, thickness=p["panel_thickness"],
                                     material=get_material(p["panel_material"]))
    supports = [parse_support(mesh, spec, corners=net.corner_vertices) for spec in p["supports"]]
    return boxes, structure, supports, parse_loads(p["loads"])


def fem_load_set(p: dict):
    """The scene's LoadSet (None without [[analysis.load_case]] tables: the loads as one case)."""
    from .scene import scene_load_set

    return scene_load_set(p)


def _fem(p: dict, inputs: dict):
    from hexfem.fem.analysis import analyze

    boxes, structure, supports, loads = _problem(p, inputs["grid"], inputs["planarize"].mesh)
    load_set = fem_load_set(p)
    common = dict(span_limit_ratio=p["span_limit_ratio"], load_set=load_set, buckling_modes=p["buckling_modes"],
                  buckling_combinations=p["buckling_combinations"] or None, buckling_limit=p["buckling_min_factor"])
    drive = None if load_set is not None else loads
    if p["tol"] > 0:  # accuracy-targeted: hexfem picks the model, order and mesh
        an = analyze(structure, supports, drive, model=p["model"], tol=p["tol"],
                     stress_tol=p["stress_tol"] or None, max_dofs=p["max_dofs"], **common)
    else:
        model = "shell" if p["model"] == "auto" else p["model"]
        an = analyze(structure, supports, drive, model=model, mesh_size=p["mesh_size"], **common)
    if boxes is not None:
        an.summary["boxes"] = boxes.summary()
    return an


def analysed_loads(p: dict, structure, loads):
    """The loads the global analysis was graded for: the driver combination, or the scene's loads."""
    load_set = fem_load_set(p)
    if load_set is None:
        return loads
    from hexfem.fem.design import driver_combination

    return load_set.resolve(driver_combination(load_set, structure), structure)


# ---------------------------------------------------------------------- panels alone
def _panels_params(scene: Scene) -> dict:
    if not (scene.analysis.walls and scene.analysis.compare_panels):
        return {"compare_panels": False}
    return _fem_params(scene.replace("analysis.walls", False)) | {"compare_panels": True}


def _panels(p: dict, inputs: dict):
    """The panels alone under the same analysis, beside the panel boxes (None unless asked)."""
    if not p["compare_panels"]:
        return None
    return _fem({k: v for k, v in p.items() if k != "compare_panels"}, inputs)


# ---------------------------------------------------------------------- joint check
def _joint_params(scene: Scene) -> dict:
    return _fem_params(scene) | {"joint_check": scene.analysis.joint_check}


def _joint(p: dict, inputs: dict):
    """The joint check (None when the scene asks none).

    Panel boxes: every bolt of every wall pair and every screw of every joint under each ULS
    combination, from the forces through the connections (:mod:`hexfem.fem.jointcheck`).
    Panels alone: the solid sub-model of the most stressed vertex region.
    """
    if not p["joint_check"]:
        return None
    if p["walls"]:
        return _box_joints(p, inputs)
    from hexfem.fem.submodel import critical_joint, joint_submodel

    pl = inputs["planarize"]
    structure, _, loads = fem_problem(p, inputs["grid"], pl.mesh)
    loads = analysed_loads(p, structure, loads)  # the region carries what drove the global result
    result = inputs["fem"].result
    # the sub-model cuts the panels around the vertex: no panel may have a reflex corner there
    reflex_vertex = np.zeros(structure.mesh.n_vertices, dtype=bool)
    reflex_vertex[pl.mesh.face_indices[np.asarray(pl.shape.reflex, dtype=bool)]] = True
    try:
        vertex = critical_joint(structure, result, allowed=~reflex_vertex)
        return joint_submodel(structure, result, vertex, loads=loads,
                              holes=inputs["fabricate"].parts.panels.holes)
    except InputError as exc:  # no joint the sub-model can cut: the report says why
        log.warning("joint check not possible: %s", exc)
        return {"skipped": str(exc)}


def _box_joints(p: dict, inputs: dict):
    from hexfem.fem.boxes import panel_boxes
    from hexfem.fem.jointcheck import check_analysis_joints

    an = inputs["fem"]
    if "quad" not in an.result.cells:
        raise InputError("the joint check of panel boxes reads the forces through the connections from a shell "
                         f"solution; analysis.model = {p['model']!r} gave {an.result.model!r} (use 'shell')")
    fab = inputs["fabricate"]  # the fabrication the analysed boxes were built from (same parameters)
    from hexfem.fem import parse_loads

    boxes = panel_boxes(fab, wall_plies=p["wall_plies"], joints=p["joints"], slip_factor=p["screw_slip_factor"])
    loads = analysed_loads(p, boxes.structure, parse_loads(p["loads"]))
    try:
        jc = check_analysis_joints(fab, boxes, an, loads)
    except InputError as exc:  # a geometry the check cannot take (the report FAILs it, naming why)
        log.warning("joint check not possible: %s", exc)
        return {"skipped": str(exc)}
    # the governing joint in detail: the solid sub-model of its walls and panels with their holes
    from hexfem.fem.boxsubmodel import box_holes, box_joint_submodel
    from hexfem.fem.jointcheck import analysis_solutions

    g = jc.summary["governing"]
    res, comb_loads = analysis_solutions(an, boxes.structure, loads)[0][g["combination"]]
    try:
        sub = box_joint_submodel(boxes, res, g["vertex"], loads=comb_loads, holes=box_holes(fab, boxes))
    except InputError as exc:  # e.g. a twisted wall or a reflex panel corner there: the report says why
        log.warning("joint sub-model not possible: %s", exc)
        sub = {"skipped": str(exc)}
    return dataclasses.replace(jc, submodel=sub)


# ---------------------------------------------------------------------- model comparison
def _compare_params(scene: Scene) -> dict:
    return _fem_params(scene) | {"compare_models": scene.analysis.compare_models}


def _compare(p: dict, inputs: dict):
    """Uniform shells and quadratic tetrahedra beside the chosen sequence (None unless asked)."""
    if not p["compare_models"]:
        return None
    from hexfem.fem.compare import compare_models

    if p.get("walls") and p.get("joints") == "screwed":
        # the solid model has no screwed joints: the study compares the models on the rigid-joint boxes
        p = dict(p, joints="rigid")
    structure, supports, loads = fem_problem(p, inputs["grid"], inputs["planarize"].mesh)
    loads = analysed_loads(p, structure, loads)
    return compare_models(structure, supports, loads, inputs["fem"].targeted, progress=log.info,
                          max_dofs=p["max_dofs"])


def pipeline_stages() -> list[Stage]:
    """The stages in dependency order."""
    return [
        Stage("grid", (), _section("grid"), _grid),
        Stage("formfind", ("grid",), _formfind_params, _formfind),
        Stage("planarize", ("grid", "formfind"), _section("planarize"), _planarize),
        Stage("fabricate", ("planarize",), _section("fabricate"), _fabricate),
        Stage("fem", ("grid", "planarize"), _fem_params, _fem),
        Stage("panels", ("grid", "planarize"), _panels_params, _panels),
        Stage("joint", ("grid", "planarize", "fabricate", "fem"), _joint_params, _joint),
        Stage("compare", ("grid", "planarize", "fem"), _compare_params, _compare),
    ]
