"""The structural check: run a model, judge deflection and stress, gather the figures."""

from __future__ import annotations

import logging
import time
from contextlib import nullcontext
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..validation import positive
from .problem import Loads, Structure, Support
from .design import BUCKLING_LIMIT
from .kept import keep_last_model
from .reactions import group_reactions, support_distance, support_groups
from .results import FemResult

__all__ = ["Analysis", "analyze", "MODELS", "support_distance", "result_reactions", "EQUILIBRIUM_LIMIT"]

log = logging.getLogger("hexfem")

MODELS = ("shell", "solid")
#: Largest accepted |reactions + applied| / |applied|.
EQUILIBRIUM_LIMIT = 1e-8


@dataclass(frozen=True, eq=False)
class Analysis:
    """A finished structural check.

    Attributes
    ----------
    result : FemResult
        Fields of the model that ran.
    summary : dict
        The figures of ``results.json`` (JSON-ready).
    targeted : TargetedAnalysis or None
        The mesh sequence behind an accuracy-targeted analysis (its size field, for a mesh
        beyond it), None for one analysis at a given mesh size.
    load_set : LoadSetResult or None
        Every combination solved on the analysed mesh (with ``load_set`` or buckling).
    """

    result: FemResult
    summary: dict = field(default_factory=dict)
    targeted: object = None
    load_set: object = None

    @property
    def ok(self) -> bool:
        """Deflection within the span limit, utilisation <= 1, buckling (when analysed) and equilibrium met."""
        s = self.summary
        return bool(s["deflection_ok"] and s["stress_ok"] and s["equilibrium_ok"] and s.get("buckling_ok", True))


def _run_model(model, structure, supports, loads, *, mesh_size, order, solver, layers=1):
    if model == "shell":
        from .shell import solve_shell

        return solve_shell(structure, supports, loads, mesh_size=mesh_size, solver=solver)
    try:
        from .solid import solve_solid
    except ImportError as exc:  # not built (or broken) yet
        raise InputError(f"model='solid' is unavailable in this installation ({exc}); use --model shell") from None
    return solve_solid(structure, supports, loads, mesh_size=mesh_size, order=order, layers=layers)


def analyze(
    structure: Structure,
    supports,
    loads: Loads | None,
    *,
    model: str = "shell",
    mesh_size: float | None = None,
    probes=(),
    span_limit_ratio: float = 250.0,
    span: float | None = None,
    order: int = 2,
    solver: str = "auto",
    tol: float | None = None,
    stress_tol: float | None = None,
    refine: str = "auto",
    max_dofs: int = 400_000,
    singular_radius: float | None = None,
    layers: int = 1,
    load_set=None,
    buckling_modes: int = 0,
    buckling_combinations=None,
    buckling_limit: float = BUCKLING_LIMIT,
) -> Analysis:
    """Linear static check of a structure of planar parts.

    Parameters
    ----------
    structure : Structure
    supports : sequence of Support
    loads : Loads, LoadCase or FaceLoads, or None
        The load the mesh is made for (the accuracy sequence's load). None with ``load_set``:
        its ULS combination of the largest resultant (:func:`hexfem.fem.design.driver_combination`).
    model : {'shell', 'solid', 'auto'}
        'shell': flat MITC4 shells in 6-DOF nodes (hexfem.fem.shell); 'solid': quadratic
        tetrahedra through the thickness (hexfem.fem.solid); 'auto' (with ``tol``): chosen
        by :func:`hexfem.fem.accuracy.choose_model`.
    mesh_size : float, optional
        Element size in m of one mesh, no error estimate (``error_estimate`` None in the
        summary); with ``tol`` the coarsest mesh of the sequence. Without either the analysis
        is accuracy-targeted at :data:`hexfem.fem.accuracy.sequence.DEFAULT_TOL` (2 %) with the
        model chosen for it.
    probes : (k, 3) array-like
        Points whose displacement (at the nearest mesh node) is reported.
    span_limit_ratio : float
        The deflection limit is span / ratio (250: the customary serviceability limit).
    span : float, optional
        Span in m; by default twice the largest distance from a node to the nearest support
        (the distance between supports for a plate or a beam on two supports, twice the length
        of a cantilever, as serviceability rules take it).
    order : int
        Element order of the solid model.
    layers : int
        Element layers through the thickness of the solid model (2 for span/thickness
        about 10: one P2 layer is about 1 % too stiff in transverse shear there).
    solver : str
        Linear solver of the shell model (see hexfem.fem.solve.solve_spd).
    tol : float, optional
        Accuracy-targeted analysis (:func:`hexfem.fem.accuracy.targeted_analysis`): meshes
        are refined until the estimated relative discretisation error of the largest
        displacement and the largest von Mises stress is below ``tol``; the summary then
        carries 'error_estimate', 'chosen', 'sequence' and 'pilot'.
    stress_tol : float, optional
        With ``tol``: a separate target for the largest von Mises stress (default ``tol``).
    refine, max_dofs, singular_radius
        Passed to :func:`hexfem.fem.accuracy.targeted_analysis` (with ``tol`` only);
        ``singular_radius`` is also the radius of the discs the stress check leaves out
        (default three thicknesses).
    load_set : LoadSet, optional
        Load cases and combinations (:mod:`hexfem.fem.combinations`), all solved on the analysed
        mesh with one factorisation (:func:`hexfem.fem.design.check_load_set`): the deflection is
        checked under the SLS combinations, stresses and buckling under the ULS ones; the
        summary gets 'load_set', 'combinations', 'deflection', 'stress_check' (and 'buckling').
    buckling_modes : int
        Linear buckling load factors per ULS combination (0: none; without ``load_set`` the
        analysed loads are the one combination).
    buckling_combinations : sequence of str, optional
        The ULS combinations whose buckling is analysed (default: screened, see
        :mod:`hexfem.fem.design`).
    buckling_limit : float
        Smallest accepted buckling load factor (default :data:`hexfem.fem.design.BUCKLING_LIMIT`).

    Returns
    -------
    Analysis
    """
    t_start = time.perf_counter()
    allowed = MODELS + ("auto",) if tol is not None or mesh_size is None else MODELS
    if model not in allowed:
        raise InputError(f"model={model!r} is not allowed; use one of {', '.join(allowed)}")
    if isinstance(layers, bool) or not isinstance(layers, int) or layers < 1:
        raise InputError(f"layers must be a positive integer, got {layers!r}")
    if tol is None and mesh_size is None:
        from .accuracy.sequence import DEFAULT_TOL

        tol = DEFAULT_TOL  # no mesh given: accuracy-targeted
        if model == "shell":
            model = "auto"
    ratio = _positive("span_limit_ratio", span_limit_ratio)
    supports = [supports] if isinstance(supports, Support) else list(supports)
    probes = np.asarray(probes, dtype=float).reshape(-1, 3) if len(probes) else np.zeros((0, 3))
    if not np.all(np.isfinite(probes)):
        raise InputError(f"probe points must be finite x,y,z in m, got {probes.tolist()}")
    if not supports:
        raise InputError("no supports given; a structure needs supports (e.g. 'corners:pinned')")
    if isinstance(buckling_modes, bool) or not isinstance(buckling_modes, (int, np.integer)) or buckling_modes < 0:
        raise InputError(f"buckling_modes={buckling_modes!r} must be a whole number >= 0")
    buckling_limit = _positive("buckling_limit", buckling_limit)
    analysed = "loads"
    if loads is None:
        if load_set is None:
            raise InputError("no loads given; give loads or a load_set")
        from .design import driver_combination

        driver = driver_combination(load_set, structure)
        loads = load_set.resolve(driver, structure)
        analysed = driver.name
    # with a load set the cases are solved on the analysed mesh: its model (assembly and factorisation)
    # is kept from the last solve for them (hexfem.fem.kept)
    with keep_last_model() if (load_set is not None or buckling_modes) else nullcontext():
        targeted = None
        if tol is None:
            res = _run_model(model, structure, supports, loads, mesh_size=mesh_size, order=order, solver=solver,
                             layers=layers)
        else:
            from .accuracy.sequence import targeted_analysis

            targeted = targeted_analysis(
                structure, supports, loads, tol=tol, stress_tol=stress_tol, model=model,
                order=order if model == "solid" else None, refine=refine, mesh_size=mesh_size,
                singular_radius=singular_radius, max_dofs=max_dofs, solver=solver,
            )
            res = targeted.result
            mesh_size = targeted.chosen["mesh_size_m"]

        dist = support_distance(res.points, supports)
        span_m = 2.0 * float(dist.max()) if span is None else _positive("span", span)
        limit = span_m / ratio
        defl = res.max_displacement
        vertical = float(np.max(np.abs(res.displacement[:, 2]))) if len(res.points) else 0.0
        at = int(np.argmax(np.linalg.norm(res.displacement, axis=1))) if len(res.points) else 0
        probe_rows = []
        if len(probes):
            nodes, disp = res.displacement_at(probes)
            for p, n, d in zip(probes, nodes, disp):
                probe_rows.append({
                    "point_m": p.tolist(),
                    "node_m": n.tolist(),
                    "distance_m": float(np.linalg.norm(n - p)),
                    "displacement_m": d.tolist(),
                    "displacement_magnitude_m": float(np.linalg.norm(d)),
                })
        summary = res.summary()
        summary["reactions"] = result_reactions(res, supports, structure.mesh)
        design, multi = _design(structure, supports, loads, res, targeted, load_set=load_set,
                                buckling_modes=buckling_modes, buckling_combinations=buckling_combinations,
                                buckling_limit=buckling_limit, singular_radius=singular_radius, limit=limit,
                                solver=solver)
    if design.pop("fields", None):
        res = design.pop("result")
    eq = summary["equilibrium_error"]
    timings = dict(summary["time_s"])
    timings["total"] = time.perf_counter() - t_start
    mesh = structure.mesh
    summary.update({
        "model_requested": model,
        "max_deflection_m": defl,
        "max_vertical_deflection_m": vertical,
        "max_deflection_at_m": res.points[at].tolist() if len(res.points) else None,
        "span_m": span_m,
        "span_limit_ratio": ratio,
        "deflection_limit_m": limit,
        "deflection_utilisation": defl / limit if limit > 0 else float("inf"),
        "deflection_ok": bool(defl <= limit),
        "equilibrium_ok": bool(eq <= EQUILIBRIUM_LIMIT),
        "equilibrium_limit": EQUILIBRIUM_LIMIT,
        "mesh_size_m": float(mesh_size),
        "probes": probe_rows,
        "time_s": timings,
        "structure": {
            "faces": mesh.n_faces,
            "vertices": mesh.n_vertices,
            "area_m2": float(mesh.face_areas.sum()),
            "mass_kg": structure.mass_kg,
            "lumped_mass_kg": structure.lumped_mass_kg,
            "self_weight_n": structure.self_weight_n(),
            "thickness_m": [float(structure.thickness.min()), float(structure.thickness.max())],
            "materials": [m.to_dict() if hasattr(m, "to_dict") else str(m) for m in structure.materials],
        },
        "loads": loads.describe(),
        "analysed_load": analysed,
        "supports": [{"label": s.label, "fixed": [bool(v) for v in s.fixed]} for s in supports],
    })
    summary.update(design)
    if "deflection" in design:  # the serviceability combinations govern the deflection check
        d = design["deflection"]
        summary.update({"max_deflection_m": d["max_deflection_m"], "deflection_combination": d["combination"],
                        "deflection_utilisation": d["max_deflection_m"] / limit if limit > 0 else float("inf"),
                        "deflection_ok": d["ok"]})
    summary["analysed_mass_kg"] = structure.mass_kg
    if targeted is not None:
        _kinds_outside_discs(summary["by_part_kind"], res, targeted.singular)
        summary.update(targeted.summary())
        summary["pilot"] = dict(targeted.pilot)
        summary["time_s"] = timings | {"sequence": targeted.time_s}
        summary["accuracy_met"] = targeted.tol_met
    else:  # one mesh: no estimate was made
        summary["error_estimate"] = None
        summary["accuracy_met"] = None
    if not summary["equilibrium_ok"]:
        log.warning("equilibrium error %.3g exceeds %.0e", eq, EQUILIBRIUM_LIMIT)
    log.info(
        "%s: max deflection %.4g m (limit span/%g = %.4g m), max von Mises %.4g MPa, "
        "utilisation %.3f outside the singular discs (peak %.3f inside), equilibrium error %.2g",
        res.model, summary["max_deflection_m"], ratio, limit, res.von_mises_max / 1e6, summary["max_utilisation"],
        summary["peak_utilisation_singular"], eq,
    )
    return Analysis(result=res, summary=summary, targeted=targeted, load_set=multi)


def _design(structure, supports, loads, res, targeted, *, load_set, buckling_modes, buckling_combinations,
            buckling_limit, singular_radius, limit, solver) -> tuple[dict, object]:
    """The design checks: of a load set (with its combinations), or of the one analysed load."""
    import dataclasses

    from .accuracy.singular import singular_set
    from .checks import design_check
    from .design import check_load_set, design_fields_of, single_load_set

    if targeted is not None:
        singular = targeted.singular
    else:
        singular = singular_set(structure, supports, loads, radius=singular_radius)
    out: dict = {}
    multi = None
    if load_set is not None or buckling_modes:
        ls = load_set if load_set is not None else single_load_set(loads)
        summary, fields, multi = check_load_set(
            structure, supports, ls, res, singular=singular, span_limit=limit, buckling_modes=buckling_modes,
            buckling_combinations=buckling_combinations, buckling_limit=buckling_limit, solver=solver)
        out.update(summary)
        if load_set is None:  # the analysed loads are not a serviceability combination of their own
            out.pop("deflection")
        res = dataclasses.replace(res, point_data=res.point_data | fields)
        out["fields"], out["result"] = True, res
        check = summary["stress_check"]
        out["buckling_ok"] = summary["buckling"]["ok"] if "buckling" in summary else True
    else:
        if res.model.startswith("shell"):
            res.point_data.update(design_fields_of(structure, res, loads))
        c = design_check(res, singular) if "utilisation_bending" in res.point_data else _von_mises_check(res, singular)
        check = {"combination": None, **c, "ok": bool(c["utilisation"] <= 1.0)}
        out["stress_check"] = check
    out["peak_utilisation_singular"] = float(check.get("singular_peak", res.utilisation_max))
    out["max_utilisation"] = float(check["utilisation"])
    out["stress_ok"] = bool(check["utilisation"] <= 1.0)
    return out, multi


def _von_mises_check(res, singular) -> dict:
    """Von Mises utilisation outside the singular discs (models without panel fields: solids)."""
    from .accuracy.measures import max_outside

    u = np.asarray(res.point_data["utilisation"], float)
    val, at, _ = max_outside(res, singular, u)
    peak = int(np.argmax(u))
    return {"utilisation": float(val), "at_m": np.asarray(at).tolist(), "components": {}, "stresses_pa": {},
            "singular_peak": float(u[peak]), "singular_peak_at_m": np.asarray(res.points[peak]).tolist(),
            "excluded_radius_m": float(singular.radius), "excluded_points": int(len(singular.points))}


def result_reactions(res: FemResult, supports, mesh=None) -> list:
    """Resultant reaction of every support group (foot) of a result (see :mod:`hexfem.fem.reactions`)."""
    held = None if res.model.startswith("shell") else np.abs(res.reactions).sum(axis=1) > 0
    groups = support_groups(res.points, res.cells, supports, mesh=mesh, held=held)
    return group_reactions(groups, res.points, res.reactions, res.point_data.get("reaction_moment"))


def _kinds_outside_discs(by_kind: dict, res: FemResult, singular) -> None:
    """Add to every part kind its largest von Mises stress in the elements clear of the discs.

    The elements of the kind whose nodes all lie outside the discs excluded around singular
    points, each with its own part's values ('von_mises_max_pa'; a node where a panel meets a
    wall carries both parts' stresses).
    """
    from .results import PART_KIND_NAMES

    kind = res.cell_data.get("part_kind")
    vm = res.cell_data.get("von_mises_max_pa")
    if kind is None or vm is None or not by_kind:
        return
    outside = singular.distance(res.points) > singular.radius
    conn = np.concatenate([np.asarray(c).reshape(len(c), -1) for c in res.cells.values()])
    clear = outside[conn].all(axis=1)
    for k, name in enumerate(PART_KIND_NAMES):
        if name in by_kind:
            sel = clear & (np.asarray(kind) == k)
            by_kind[name]["max_von_mises_outside_discs_pa"] = float(np.max(vm[sel])) if sel.any() else None


def _positive(name, value) -> float:
    return positive(name, value, hint="give a positive number")
