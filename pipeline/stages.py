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
        areal_density_kg_m2=p["areal_density_kg_m2"],
        rise=p["rise"] if p["rise"] > 0 else None,
        method=p["method"],
        invert=p["invert"],
    )


def _selector(value: str, net) -> object:
    """The grid knows its own corners; other selectors go to hexfem as they are."""
    return np.unique(net.corner_vertices) if value == "corners" else value


# ---------------------------------------------------------------------- planarize
def _planarize(p: dict, inputs: dict):
    from hexfem.planarization import planarize

    net = inputs["grid"]
    return planarize(inputs["formfind"].mesh, fixed=_selector(p["fixed"], net), tol=p["tol"],
                     max_iter=p["max_iter"])


# ---------------------------------------------------------------------- fabricate
def _fabricate(p: dict, inputs: dict):
    from hexfem.fabrication import fabricate

    return fabricate(
        inputs["planarize"].mesh,
        panel_thickness=p["panel_thickness"],
        wall_height=p["wall_height"],
        wall_thickness=p["wall_thickness"],
        hole_diameter=p["hole_diameter"],
        edev_limit=p["edev_limit"],
        axes=p["axes"],
        panel_material=p["panel_material"],
        wall_material=p["wall_material"],
        joint_material=p["joint_material"],
    )


# ---------------------------------------------------------------------- fem
def _fem_params(scene: Scene) -> dict:
    # the global analysis's own parameters (the joint check and the model comparison are
    # stages of their own: asking for them does not re-run the analysis)
    p = dataclasses.asdict(scene.analysis)
    del p["joint_check"], p["compare_models"]
    p["panel_thickness"] = scene.fabricate.panel_thickness
    p["panel_material"] = scene.fabricate.panel_material
    return p


def fem_problem(p: dict, net, mesh):
    """Structure, supports and loads of the analysis stage (shared with the studies)."""
    from hexfem.fem import Structure, parse_loads, parse_support

    structure = Structure.panels(mesh, thickness=p["panel_thickness"],
                                 material=get_material(p["panel_material"]))
    supports = [parse_support(mesh, spec, corners=net.corner_vertices) for spec in p["supports"]]
    return structure, supports, parse_loads(p["loads"])


def fem_load_set(p: dict):
    """The scene's LoadSet (None without [[analysis.load_case]] tables: the loads as one case)."""
    from .scene import scene_load_set

    return scene_load_set(p)


def _fem(p: dict, inputs: dict):
    from hexfem.fem.analysis import analyze

    structure, supports, loads = fem_problem(p, inputs["grid"], inputs["planarize"].mesh)
    load_set = fem_load_set(p)
    common = dict(span_limit_ratio=p["span_limit_ratio"], load_set=load_set, buckling_modes=p["buckling_modes"],
                  buckling_combinations=p["buckling_combinations"] or None, buckling_limit=p["buckling_min_factor"])
    drive = None if load_set is not None else loads
    if p["tol"] > 0:  # accuracy-targeted: hexfem picks the model, order and mesh
        return analyze(structure, supports, drive, model=p["model"], tol=p["tol"],
                       stress_tol=p["stress_tol"] or None, **common)
    model = "shell" if p["model"] == "auto" else p["model"]
    return analyze(structure, supports, drive, model=model, mesh_size=p["mesh_size"], **common)


def analysed_loads(p: dict, structure, loads):
    """The loads the global analysis was graded for: the driver combination, or the scene's loads."""
    load_set = fem_load_set(p)
    if load_set is None:
        return loads
    from hexfem.fem.design import driver_combination

    return load_set.resolve(driver_combination(load_set, structure), structure)


# ---------------------------------------------------------------------- joint check
def _joint_params(scene: Scene) -> dict:
    return _fem_params(scene) | {"joint_check": scene.analysis.joint_check}


def _joint(p: dict, inputs: dict):
    """The detailed sub-model of the most stressed joint (None when the scene asks none)."""
    if not p["joint_check"]:
        return None
    from hexfem.fem.submodel import critical_joint, joint_submodel

    pl = inputs["planarize"]
    structure, _, loads = fem_problem(p, inputs["grid"], pl.mesh)
    loads = analysed_loads(p, structure, loads)  # the region carries what drove the global result
    result = inputs["fem"].result
    # the sub-model cuts the panels around the vertex: no panel may have a reflex corner there
    reflex_vertex = np.zeros(pl.mesh.n_vertices, dtype=bool)
    reflex_vertex[pl.mesh.face_indices[np.asarray(pl.shape.reflex, dtype=bool)]] = True
    try:
        vertex = critical_joint(structure, result, allowed=~reflex_vertex)
        return joint_submodel(structure, result, vertex, loads=loads,
                              holes=inputs["fabricate"].parts.panels.holes)
    except InputError as exc:  # no joint the sub-model can cut: the report says why
        log.warning("joint check not possible: %s", exc)
        return {"skipped": str(exc)}


# ---------------------------------------------------------------------- model comparison
def _compare_params(scene: Scene) -> dict:
    return _fem_params(scene) | {"compare_models": scene.analysis.compare_models}


def _compare(p: dict, inputs: dict):
    """Uniform shells and quadratic tetrahedra beside the chosen sequence (None unless asked)."""
    if not p["compare_models"]:
        return None
    from hexfem.fem.compare import compare_models

    structure, supports, loads = fem_problem(p, inputs["grid"], inputs["planarize"].mesh)
    loads = analysed_loads(p, structure, loads)
    return compare_models(structure, supports, loads, inputs["fem"].targeted, progress=log.info)


def pipeline_stages() -> list[Stage]:
    """The stages in dependency order."""
    return [
        Stage("grid", (), _section("grid"), _grid),
        Stage("formfind", ("grid",), _formfind_params, _formfind),
        Stage("planarize", ("grid", "formfind"), _section("planarize"), _planarize),
        Stage("fabricate", ("planarize",), _section("fabricate"), _fabricate),
        Stage("fem", ("grid", "planarize"), _fem_params, _fem),
        Stage("joint", ("grid", "planarize", "fabricate", "fem"), _joint_params, _joint),
        Stage("compare", ("grid", "planarize", "fem"), _compare_params, _compare),
    ]
