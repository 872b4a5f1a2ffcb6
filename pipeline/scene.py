"""Scenes: a typed, validated TOML description of one design, section by stage."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, get_origin, get_type_hints

from hexfem.defaults import (EDEV_LIMIT_M, HOLE_DIAMETER_M, JOINT_PROPORTION, JOINT_THICKNESS_M, PANEL_MATERIAL,
                             PANEL_THICKNESS_M, SCREW_DIAMETER_M, SCREWS_PER_WALL, SPRING_STIFFNESS_N_M,
                             WALL_HEIGHT_M, WALL_THICKNESS_M)
from hexfem.errors import InputError

__all__ = ["Scene", "load_scene", "scene_from_dict", "scene_load_set", "SCENES_DIR"]

SCENES_DIR = Path(__file__).resolve().parent / "scenes"


def _selector(value: str) -> None:
    from hexfem.net.selection import check_selector

    check_selector(value)


def _supports(value: list) -> None:
    from hexfem.fem.problem import check_support

    for spec in value:
        if not isinstance(spec, str):
            raise InputError(f"a support must be a string 'SEL:DOFS', got {spec!r}")
        check_support(spec)


def _loads(value: list) -> None:
    from hexfem.fem.problem import parse_loads

    if not all(isinstance(spec, str) for spec in value):
        raise InputError(f"loads must be strings, got {value!r}")
    parse_loads(value)


def _load_case_tables(value: list) -> None:
    from hexfem.fem.loading import load_case

    for i, t in enumerate(value):
        if not isinstance(t, dict):
            raise InputError(f"load_case {i + 1} must be a table with name and loads, got {t!r}")
        bad = sorted(set(t) - {"name", "loads", "action", "duration"})
        if bad or "name" not in t or "loads" not in t:
            raise InputError(f"load_case {t.get('name', i + 1)!r}: keys are name, loads (list of load specs), "
                             f"action, duration" + (f"; unknown: {bad[0]!r}" if bad else "; name and loads are needed"))
        if not isinstance(t["loads"], list):
            raise InputError(f"load_case {t['name']!r}: loads must be a list of load specs, got {t['loads']!r}")
        load_case(t["name"], t["loads"], action=t.get("action"), duration=t.get("duration"))


def _combination_tables(value: list) -> None:
    for i, t in enumerate(value):
        if not isinstance(t, dict):
            raise InputError(f"combination {i + 1} must be a table with name, limit_state and factors, got {t!r}")
        bad = sorted(set(t) - {"name", "limit_state", "factors"})
        if bad or not {"name", "limit_state", "factors"} <= set(t):
            raise InputError(f"combination {t.get('name', i + 1)!r}: keys are name, limit_state (uls or sls) and "
                             "factors (a table case = factor)" + (f"; unknown: {bad[0]!r}" if bad else ""))
        if not isinstance(t["factors"], dict):
            raise InputError(f"combination {t['name']!r}: factors must be a table case = factor, got {t['factors']!r}")
        from hexfem.fem.combinations import Combination

        Combination(t["name"], t["limit_state"], tuple(t["factors"].items()))


def _springs(value: list) -> None:
    from hexfem.formfinding.springs import SPRING_TYPES

    bad = [v for v in value if v not in SPRING_TYPES]
    if bad or not value:
        raise InputError(f"spring types must be a non-empty list of {', '.join(SPRING_TYPES)}, "
                         f"got {value!r}")


def _material(value: str) -> None:
    from hexfem.materials import material_names

    if value not in material_names():
        raise InputError(f"unknown material {value!r}; choose one of {', '.join(material_names())}")


def _image_size(value: list) -> None:
    if (len(value) != 2 or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
            or not all(64 <= v <= 8192 for v in value)):
        raise InputError(f"image size must be two whole numbers of pixels [width, height], each "
                         f"64 to 8192, got {value!r}")


def _f(default, doc, **check):
    kw = {"default_factory": (lambda d=default: list(d))} if isinstance(default, list) else {"default": default}
    return field(**kw, metadata={"doc": doc, **check})


@dataclass(frozen=True)
class GridSection:
    n: int = _f(9, "segments per triangle side (a multiple of 3)", lo=3, lo_open=False)
    side: float = _f(6.0, "triangle side length in m", lo=0.0, lo_open=True)


@dataclass(frozen=True)
class FormfindSection:
    supports: str = _f("corners", "supported vertices: corners, corner-faces, boundary or ids", check=_selector)
    rise: float = _f(1.5, "target height of the shell in m (0: use stiffness)", lo=0.0)
    stiffness: float = _f(SPRING_STIFFNESS_N_M, "stretch stiffness in N/m when rise = 0", lo=0.0, lo_open=True)
    method: str = _f("newton", "solver", choices=("newton", "dr", "rk4"))
    springs: list = _f(["stretch", "shear", "bend"], "spring types", check=_springs)
    rest_length_factor: float = _f(1.0, "rest length / initial length", lo=0.0)
    boundary_stiffness_factor: float = _f(1.0, "factor on the stretch springs along the boundary edges "
                                          "(edge cables/arches)", lo=0.0, lo_open=True)
    invert: bool = _f(True, "invert the hanging form into a compression shell")


@dataclass(frozen=True)
class PlanarizeSection:
    fixed: str = _f("corners", "vertices kept in place: none, boundary, corners, corner-faces or ids", check=_selector)
    tol: float = _f(1e-9, "planarity tolerance relative to the mean edge", lo=0.0, lo_open=True)
    max_iter: int = _f(200, "iteration limit", lo=1)
    fairness: float = _f(0.0, "weight of the umbrella-Laplacian fairness term: the lever against "
                         "non-convex panels, at the price of larger moves", lo=0.0)


@dataclass(frozen=True)
class FabricateSection:
    panel_thickness: float = _f(PANEL_THICKNESS_M, "panel thickness in m", lo=0.0, lo_open=True)
    panel_material: str = _f(PANEL_MATERIAL, "panel material name", check=_material)
    wall_height: float = _f(WALL_HEIGHT_M, "wall height in m", lo=0.0, lo_open=True)
    wall_thickness: float = _f(WALL_THICKNESS_M, "wall thickness in m", lo=0.0, lo_open=True)
    wall_material: str = _f("plywood", "wall material name", check=_material)
    joint_material: str = _f("petg", "material of the printed joints", check=_material)
    joint_proportion: float = _f(JOINT_PROPORTION, "fraction of each edge the printed joint covers from its vertex "
                                 "(the pyramid's base corners)", lo=0.0, lo_open=True, hi=0.5)
    joint_thickness: float = _f(JOINT_THICKNESS_M, "shell thickness of the printed joints in m", lo=0.0, lo_open=True)
    screw_diameter: float = _f(SCREW_DIAMETER_M, "joint screw aperture / wall pilot hole diameter in m; also the panel-to-ply screws", lo=0.0, lo_open=True)
    screws_per_wall: int = _f(SCREWS_PER_WALL, "joint screws from each face of a joint into each wall it meets (1 to 3)",
                              lo=1, hi=3)
    hole_diameter: float = _f(HOLE_DIAMETER_M, "bolt hole diameter in m (M6 clearance, ISO 273 coarse)", lo=0.0, lo_open=True)
    edev_limit: float = _f(EDEV_LIMIT_M, "allowed gap between a wall and its joint axis in m; the paper's e_dev "
                           "is shown against it too", lo=0.0, lo_open=True)
    axes: str = _f("offset", "node axes: offset (exact, planar walls that meet their joints) or average "
                   "(the paper's averaged normals)", choices=("offset", "average"))


@dataclass(frozen=True)
class AnalysisSection:
    model: str = _f("shell", "FEM model", choices=("shell", "solid", "auto"))
    mesh_size: float = _f(0.15, "target element size in m", lo=0.0, lo_open=True)
    supports: list = _f(["corners:pinned"], "supports SEL:DOFS", check=_supports)
    loads: list = _f(["self-weight"], "loads", check=_loads)
    span_limit_ratio: float = _f(250.0, "deflection limit span / ratio", lo=0.0, lo_open=True)
    joint_check: bool = _f(False, "model the most stressed joint region in detail (solid "
                           "sub-model with its bolt holes, driven by the global shell result)")
    tol: float = _f(0.0, "target relative discretisation error of the largest displacement and "
                    "stress, estimated from a mesh sequence (0: one analysis at mesh_size)", lo=0.0, hi=0.5)
    stress_tol: float = _f(0.0, "with tol: a separate target for the largest von Mises stress "
                           "(0: the same as tol)", lo=0.0, hi=0.5)
    compare_models: bool = _f(False, "with tol: run uniform shells and quadratic tetrahedra beside the "
                              "chosen sequence and report their speed against error")
    load_case: list = _f([], "load cases ([[analysis.load_case]]: name, loads, action, duration); none: "
                         "the loads above as one unfactored case", check=_load_case_tables)
    combination: list = _f([], "combinations ([[analysis.combination]]: name, limit_state, factors)",
                           check=_combination_tables)
    combinations: str = _f("en1990", "with load cases: 'en1990' adds the EN 1990 combinations of the cases' "
                           "actions to the given ones, 'given' uses the given ones only", choices=("en1990", "given"))
    gamma_g: float = _f(1.35, "partial factor of unfavourable permanent actions (EN 1990 A1.2(B))", lo=0.0)
    gamma_g_inf: float = _f(1.0, "partial factor of favourable permanent actions", lo=0.0)
    gamma_q: float = _f(1.5, "partial factor of variable actions", lo=0.0)
    psi0_imposed: float = _f(0.0, "combination factor psi_0 of imposed roof loads (category H)", lo=0.0, hi=1.0)
    psi0_snow: float = _f(0.5, "combination factor psi_0 of snow (sites up to 1000 m)", lo=0.0, hi=1.0)
    psi0_wind: float = _f(0.6, "combination factor psi_0 of wind", lo=0.0, hi=1.0)
    buckling_modes: int = _f(4, "linear buckling load factors per ULS combination (0: no buckling check)", lo=0)
    buckling_min_factor: float = _f(3.0, "smallest accepted linear buckling load factor of the ULS "
                                    "combinations", lo=0.0, lo_open=True)
    buckling_combinations: list = _f([], "ULS combinations whose buckling is analysed on the chosen mesh "
                                     "(empty: every one is screened on a coarse mesh, the governing one solved)")
    max_dofs: int = _f(400_000, "with tol: the largest model of the mesh sequence, in degrees of freedom",
                       lo=1000)
    walls: bool = _f(True, "analyse the panel boxes as built (panels, the walls and joints of [fabricate]); "
                     "false: the panels alone")
    wall_plies: int = _f(2, "with walls: plies of an interior wall, 2 (as fabricated: each box its own wall, "
                         "the two bolted face to face: 2 x wall_thickness; analysed mass = bill of materials) "
                         "or 1 (one wall of wall_thickness per edge: less than the bill)", choices=(1, 2))
    joints: str = _f("screwed", "with walls: the printed joints as built, 'screwed' (each wall end its own nodes, "
                     "each joint a rigid body on the springs of its fitted screws, EN 1995-1-1 slip moduli; the "
                     "joint check reads the springs' forces) or 'rigid' (the walls at a vertex share its axis)",
                     choices=("screwed", "rigid"))
    screw_slip_factor: float = _f(1.0, "with screwed joints: the screws' spring stiffness over EN 1995-1-1's "
                                  "K_u = 2/3 rho_m^1.5 d / 23 (an assumption for PETG on plywood)", lo=0.0,
                                  lo_open=True)
    compare_panels: bool = _f(True, "with walls: analyse the panels alone too and report both side by side")


@dataclass(frozen=True)
class ReportSection:
    pdf: bool = _f(True, "write report.pdf beside report.html")
    image_size: list = _f([1000, 750], "figure size in pixels", check=_image_size)


@dataclass(frozen=True)
class Scene:
    """A validated scene. ``source`` is the file it came from (None for a dict)."""

    name: str
    description: str = ""
    grid: GridSection = field(default_factory=GridSection)
    formfind: FormfindSection = field(default_factory=FormfindSection)
    planarize: PlanarizeSection = field(default_factory=PlanarizeSection)
    fabricate: FabricateSection = field(default_factory=FabricateSection)
    analysis: AnalysisSection = field(default_factory=AnalysisSection)
    report: ReportSection = field(default_factory=ReportSection)
    source: str | None = None

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("source")
        return d

    @property
    def digest(self) -> str:
        """SHA-256 of the scene's canonical JSON (what the report prints as its hash)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()

    def replace(self, dotted: str, value: Any) -> "Scene":
        """A copy with one parameter changed, e.g. ``replace('grid.n', 12)`` (validated)."""
        data = self.to_dict()
        section, _, key = dotted.partition(".")
        if key:
            if section not in data or not isinstance(data[section], dict):
                raise InputError(f"unknown scene section {section!r} in {dotted!r}")
            data[section][key] = value
        else:
            data[section] = value
        return scene_from_dict(data, source=self.source)


SECTIONS = {f.name: f.type for f in fields(Scene)}


def _check_value(where: str, value: Any, typ: Any, meta: dict) -> Any:
    origin = get_origin(typ) or typ
    if origin is bool:
        if not isinstance(value, bool):
            raise InputError(f"{where} must be true or false, got {value!r}")
    elif origin is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{where} must be an integer, got {value!r}")
    elif origin is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{where} must be a number, got {value!r}")
        value = float(value)
        if value != value or value in (float("inf"), float("-inf")):
            raise InputError(f"{where} must be finite, got {value!r}")
    elif origin is str:
        if not isinstance(value, str):
            raise InputError(f"{where} must be a string, got {value!r}")
    elif origin is list:
        if not isinstance(value, list):
            raise InputError(f"{where} must be a list, got {value!r}")
    lo, hi, choices = meta.get("lo"), meta.get("hi"), meta.get("choices")
    if lo is not None and (value < lo or (meta.get("lo_open") and value == lo)):
        rel = ">" if meta.get("lo_open") else ">="
        raise InputError(f"{where} must be {rel} {lo}, got {value!r}")
    if hi is not None and value > hi:
        raise InputError(f"{where} must be <= {hi}, got {value!r}")
    if choices is not None and value not in choices:
        raise InputError(f"{where} must be one of {', '.join(map(str, choices))}; got {value!r}")
    if meta.get("check") is not None:
        try:
            meta["check"](value)
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
    return value


def _build_section(name: str, cls: type, data: Any, origin: str) -> Any:
    if not isinstance(data, dict):
        raise InputError(f"{origin}: [{name}] must be a table, got {data!r}")
    hints = get_type_hints(cls)
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise InputError(
            f"{origin}: unknown key {name}.{unknown[0]}; allowed: {', '.join(sorted(known))}"
        )
    values = {
        key: _check_value(f"{origin}: {name}.{key}", value, hints[key], dict(known[key].metadata))
        for key, value in data.items()
    }
    return cls(**values)


def scene_from_dict(data: dict, *, source: str | None = None) -> Scene:
    """Validate a scene given as a dict (the parsed TOML)."""
    origin = source or "scene"
    if not isinstance(data, dict):
        raise InputError(f"{origin}: a scene must be a table")
    unknown = sorted(set(data) - set(SECTIONS) - {"source"})
    if unknown:
        raise InputError(
            f"{origin}: unknown section or key {unknown[0]!r}; allowed: "
            f"{', '.join(k for k in SECTIONS if k != 'source')}"
        )
    name = data.get("name")
    if not isinstance(name, str) or not name or any(c in name for c in "/\\ "):
        raise InputError(f"{origin}: name must be a non-empty word without spaces or slashes, got {name!r}")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise InputError(f"{origin}: description must be a string, got {desc!r}")
    hints = get_type_hints(Scene)
    sections = {
        key: _build_section(key, hints[key], data[key], origin)
        for key in SECTIONS
        if key not in ("name", "description", "source") and key in data
    }
    scene = Scene(name=name, description=desc, source=source, **sections)
    if scene.grid.n % 3:
        raise InputError(f"{origin}: grid.n must be a multiple of 3, got {scene.grid.n}")
    if scene.analysis.compare_models and scene.analysis.tol == 0:
        raise InputError(f"{origin}: analysis.compare_models needs analysis.tol > 0 (the accuracy-targeted "
                         "sequence the models are compared with); set analysis.tol or remove compare_models")
    if scene.analysis.combination and not scene.analysis.load_case:
        raise InputError(f"{origin}: analysis.combination needs [[analysis.load_case]] tables (the cases it combines)")
    if scene.analysis.load_case:
        try:
            ls = scene_load_set(scene.analysis)
        except InputError as exc:
            raise InputError(f"{origin}: {exc}") from None
        bad = [n for n in scene.analysis.buckling_combinations if n not in {c.name for c in ls.of("uls")}]
        if bad:
            raise InputError(f"{origin}: analysis.buckling_combinations names {bad[0]!r}, not a ULS combination; "
                             f"ULS: {', '.join(c.name for c in ls.of('uls'))}")
    elif scene.analysis.buckling_combinations:
        raise InputError(f"{origin}: analysis.buckling_combinations needs [[analysis.load_case]] tables")
    if scene.analysis.stress_tol > 0 and scene.analysis.tol == 0:
        raise InputError(f"{origin}: analysis.stress_tol = {scene.analysis.stress_tol} needs analysis.tol > 0 "
                         "(an accuracy-targeted analysis); set analysis.tol or remove stress_tol")
    return scene


def scene_load_set(analysis):
    """The LoadSet of an analysis section (or its dict) with load cases; None without them."""
    from hexfem.fem.combinations import Combination, LoadSet, en1990
    from hexfem.fem.loading import load_case

    a = analysis if isinstance(analysis, dict) else dataclasses.asdict(analysis)
    if not a["load_case"]:
        return None
    cases = tuple(load_case(t["name"], t["loads"], action=t.get("action"), duration=t.get("duration"))
                  for t in a["load_case"])
    given = tuple(Combination(t["name"], t["limit_state"], tuple(t["factors"].items())) for t in a["combination"])
    combos = given
    if a["combinations"] == "en1990":
        combos = en1990(cases, gamma_g=a["gamma_g"], gamma_g_inf=a["gamma_g_inf"], gamma_q=a["gamma_q"],
                        psi0={"imposed": a["psi0_imposed"], "snow": a["psi0_snow"], "wind": a["psi0_wind"]}) + given
    return LoadSet(cases, combos)


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene TOML file, or a built-in scene given by its bare name.

    A bare name (no folder, no suffix, e.g. ``pavilion``) that is not a file names a scene of
    ``pipeline/scenes``; anything else must be an existing file: a missing path is an error,
    never a fallback to the built-in scene of the same name.
    """
    path = Path(path)
    if not path.is_file():
        builtin = SCENES_DIR / f"{path.name}.toml"
        if path.name == str(path) and not path.suffix and builtin.is_file():
            path = builtin
        else:
            names = ", ".join(sorted(p.stem for p in SCENES_DIR.glob("*.toml")))
            raise InputError(f"scene file {str(path)!r} does not exist "
                             f"(built-in scenes, by bare name: {names})")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    return scene_from_dict(data, source=str(path))

