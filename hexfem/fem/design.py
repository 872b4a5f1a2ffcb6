"""The checks an engineer signs, per combination: deflection (SLS), stress and buckling (ULS), reactions.

:func:`check_load_set` runs a :class:`~hexfem.fem.combinations.LoadSet` on the analysed mesh
(:mod:`hexfem.fem.multiload`: one factorisation), groups the reactions per foot, checks the
design stresses on the quantity that converges (:mod:`hexfem.fem.checks`) and the linear
buckling load factors (:mod:`hexfem.fem.buckling`). With several ULS combinations and a large
mesh, every ULS combination is first screened on a coarse uniform mesh (one mode) and
only the governing one (and any within 10 % of it) is solved on the analysed mesh, shifted to
:data:`SCREEN_SHIFT` of its screened load factor and started from its screened mode (a
Cholesky factorisation of K + sigma K_G certifies that no load factor lies below the shift).
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ..errors import InputError
from .checks import design_check, design_fields
from .combinations import Combination, LoadSet
from .loading import LoadCase, from_loads
from .problem import Loads
from .reactions import group_reactions, support_groups

__all__ = ["BUCKLING_LIMIT", "SCREEN_MARGIN", "SCREEN_SHIFT", "SCREEN_CHAIN", "check_load_set", "single_load_set", "driver_combination",
           "design_fields_of"]

log = logging.getLogger("hexfem")

#: Default smallest accepted linear buckling load factor of a ULS combination: a linear
#: bifurcation analysis of a shell ignores imperfections and nonlinearity, which lower the real
#: buckling load of doubly curved compression shells to a fraction of the linear one (knock-down
#: factors of 0.2 ... 0.5 are usual for imperfection-sensitive shells, EN 1993-1-6 Annex D); a
#: factor of 3 on the design loads is the screening limit below which a geometrically nonlinear
#: analysis with imperfections is needed.
BUCKLING_LIMIT = 3.0
#: Combinations whose screened load factor is within this share of the smallest are solved on
#: the analysed mesh too.
SCREEN_MARGIN = 0.10
#: The analysed mesh's buckling solve shifts to this share of the screen's lambda_1 (and starts
#: from the screen's mode): the screen's coarser mesh is stiffer, so its lambda_1 lies above the
#: analysed mesh's by the discretisation error - measured on the default pavilion's boxes
#: (screen 37k, analysed 297k DOFs): 256.2 -> 251.5, 237.0 -> 211.9, 247.7 -> 221.1 (ratios
#: 0.98, 0.89, 0.89). A shift above lambda_1 costs one refused factorisation, never a wrong
#: factor (:mod:`hexfem.fem.buckling`: the shifted matrix must be positive definite).
SCREEN_SHIFT = 0.8
#: The screen solves its first ULS combination about 0 and each next one shifted to this share of
#: the smallest Rayleigh quotient under it of the modes found before (an upper bound of its
#: lambda_1), started from that mode (:func:`hexfem.fem.multiload.solve_load_set`
#: ``buckling_chain``): the same load factors in fewer solves. On the default pavilion's screen
#: (37k DOFs) the quotient of a neighbouring combination's mode lay 0.13-0.27 % above lambda_1
#: (wind270 G favourable from wind270: 290.906 / 290.518), of a distant one 80 % above (wind90
#: from ULS G: 583.7 / 324.8; 0.9 of it was refused once and halved).
SCREEN_CHAIN = 0.9


def _as_case(loads, name: str = "loads") -> LoadCase:
    if isinstance(loads, LoadCase):
        return loads
    if isinstance(loads, Loads):
        return from_loads(loads, name)
    raise InputError(f"loads of type {type(loads).__name__} cannot be checked on their own; give Loads, a "
                     "LoadCase or a load_set")


def single_load_set(loads, name: str = "loads") -> LoadSet:
    """The analysed :class:`~hexfem.fem.problem.Loads` (or LoadCase) as a set of one case and one ULS combination."""
    case = _as_case(loads, name)
    return LoadSet((case,), (Combination(case.name, "uls", ((case.name, 1.0),), "the analysed loads, unfactored"),))


def driver_combination(load_set: LoadSet, structure) -> Combination:
    """The ULS combination with the largest resultant (what the accuracy sequence is graded for)."""
    uls = load_set.of("uls") or load_set.combinations
    totals = [np.linalg.norm(load_set.resolve(c, structure).total(structure)) for c in uls]
    return uls[int(np.argmax(totals))]


def _k_mod(structure, duration):
    for m in structure.materials:
        if getattr(m, "panel", None) is not None:
            return m.panel.k_mod(duration)
    return None


def design_fields_of(structure, result, loads) -> dict:
    """Design-check fields of a single shell result (its model re-assembled, not re-solved)."""
    from .multiload import surface_of
    from .shell import shell_operator

    op = shell_operator(structure, surface_of(result, structure))
    u = np.concatenate([result.displacement, result.point_data["rotation"]], axis=1).ravel()
    return design_fields(op, op.surface_stresses(u), duration=_as_case(loads).duration)


def _screen(structure, supports, load_set, *, mesh_size):
    from .meshing import mesh_parts
    from .multiload import solve_load_set

    surface = mesh_parts(structure.mesh, mesh_size=mesh_size)
    out = solve_load_set(structure, supports, load_set, surface=surface, buckling_modes=1,
                         buckling_chain=SCREEN_CHAIN)
    # a shift and a start for the analysed mesh where a positive load factor was found
    estimates = {n: (SCREEN_SHIFT * b.governing, surface.nodes, b.modes[0])
                 for n, b in out.buckling.items() if len(b.load_factors)}
    return {n: b.governing for n, b in out.buckling.items()}, int(6 * surface.n_nodes), estimates


def check_load_set(
    structure,
    supports,
    load_set: LoadSet,
    result,
    *,
    singular,
    span_limit: float,
    buckling_modes: int = 0,
    buckling_combinations=None,
    buckling_limit: float = BUCKLING_LIMIT,
    solver: str = "auto",
    screen_mesh_size: float | None = None,
) -> tuple[dict, dict, object]:
    """Every combination of ``load_set`` on the mesh of ``result``, and the checks.

    Parameters
    ----------
    structure, supports
    load_set : LoadSet
    result : FemResult
        A shell result: its mesh is used (e.g. the chosen mesh of an accuracy sequence).
    singular : SingularSet
        The singular points and radius the stress check leaves out (point loads of every case
        are added).
    span_limit : float
        Deflection limit in m.
    buckling_modes : int
        Load factors per ULS combination (0: no buckling analysis).
    buckling_combinations : sequence of str, optional
        ULS combinations to analyse on the mesh; default: screened (module notes).
    buckling_limit : float
        Smallest accepted load factor.
    screen_mesh_size : float, optional
        Element size of the screening mesh (default: a third of the mean part edge).

    Returns
    -------
    summary : dict
        JSON-ready: 'load_set', 'combinations' (per combination: limit state, formula, duration,
        k_mod, total load, deflection, reactions per foot, the design check of ULS ones),
        'governing', 'deflection', 'stress_check', 'buckling', 'load_set_solver'.
    point_data : dict
        Fields for results.vtu: every combination's displacement and utilisation, the buckling
        modes of the governing combination.
    LoadSetResult
    """
    from .accuracy.sequence import default_start_size
    from .accuracy.singular import SingularSet
    from .multiload import solve_load_set, surface_of

    if not result.model.startswith("shell"):
        raise InputError(f"load combinations and buckling need the shell model (the analysis ran {result.model!r}); "
                         "use model 'shell'")
    t0 = time.perf_counter()
    uls = [c.name for c in load_set.of("uls")]
    screen, screen_dofs, estimates = {}, 0, None
    chosen = []
    if buckling_modes:
        if buckling_combinations is not None:
            chosen = list(buckling_combinations)
        elif len(uls) > 1:
            h = screen_mesh_size or default_start_size(structure)
            screen, screen_dofs, estimates = _screen(structure, supports, load_set, mesh_size=h)
            if screen_dofs * 4 >= result.dofs:  # the screen is no cheaper: every ULS combination
                chosen = list(uls)
            else:
                low = min(screen.values())
                chosen = [n for n in uls if screen[n] <= low * (1 + SCREEN_MARGIN)]
        else:
            chosen = list(uls)
    multi = solve_load_set(structure, supports, load_set, surface=surface_of(result, structure),
                           solver=solver if solver in ("pardiso", "splu") else "auto",
                           buckling_modes=int(buckling_modes), buckling_combinations=chosen if buckling_modes else None,
                           buckling_estimates=estimates)
    groups = support_groups(result.points, result.cells, supports, mesh=structure.mesh)
    pts = load_set.point_loads()
    if len(pts):
        P = np.concatenate([singular.points, pts[:, :3]])
        K = np.concatenate([singular.kinds, np.full(len(pts), "point-load")])
        singular = SingularSet(P, K, singular.radius)
    combos = {}
    fields = {}
    for comb in load_set.combinations:
        res = multi.results[comb.name]
        duration = load_set.duration(comb)
        row = comb.to_dict() | {
            "duration": duration,
            "k_mod": _k_mod(structure, duration),
            "total_load_n": np.asarray(res.applied, float).tolist(),
            "max_displacement_m": res.max_displacement,
            "max_vertical_deflection_m": float(np.abs(res.displacement[:, 2]).max()),
            "equilibrium_error": res.equilibrium_error,
            "reactions": group_reactions(groups, res.points, res.reactions, res.point_data.get("reaction_moment")),
        }
        if comb.limit_state == "uls":
            row["check"] = design_check(res, singular)
        combos[comb.name] = row
        fields[f"displacement:{comb.name}"] = res.displacement
        fields[f"utilisation:{comb.name}"] = res.point_data["utilisation"]
    sls = [n for n, r in combos.items() if r["limit_state"] == "sls"]
    defl_from = sls or list(combos)
    d_name = max(defl_from, key=lambda n: combos[n]["max_displacement_m"])
    deflection = {"combination": d_name, "limit_state": combos[d_name]["limit_state"],
                  "max_deflection_m": combos[d_name]["max_displacement_m"], "limit_m": span_limit,
                  "ok": bool(combos[d_name]["max_displacement_m"] <= span_limit)}
    checked = [n for n in combos if "check" in combos[n]]
    s_name = max(checked, key=lambda n: combos[n]["check"]["utilisation"])
    c = combos[s_name]["check"]
    stress = {"combination": s_name, "utilisation": c["utilisation"], "at_m": c["at_m"],
              "components": c["components"], "stresses_pa": c["stresses_pa"],
              "singular_peak": max(combos[n]["check"]["singular_peak"] for n in checked),
              "excluded_radius_m": c["excluded_radius_m"], "ok": bool(c["utilisation"] <= 1.0)}
    summary = {
        "load_set": load_set.describe(),
        "combinations": combos,
        "deflection": deflection,
        "stress_check": stress,
        "load_set_solver": dict(multi.solver) | {"time_s": dict(multi.timings)},
    }
    if buckling_modes:
        by = {n: b.to_dict() for n, b in multi.buckling.items()}
        # the smallest factor; on a tie a solved combination before one only proven above it
        gov = min(multi.buckling, key=lambda n: (multi.buckling[n].governing, not len(multi.buckling[n].load_factors)))
        b = multi.buckling[gov]
        summary["buckling"] = {
            "combination": gov,
            "load_factors": [float(v) for v in b.load_factors],
            "governing_factor": b.governing,
            "limit": float(buckling_limit),
            "ok": bool(b.governing >= buckling_limit),
            "by_combination": by,
            "screen": {"load_factors": screen, "dofs": screen_dofs, "margin": SCREEN_MARGIN} if screen else None,
            "material_stiffness": "mean (E_mean); with the design stiffness E_mean / gamma_M the factors "
                                  "divide by gamma_M",
        }
        for k, mode in enumerate(b.modes):
            fields[f"buckling_mode_{k + 1}:{gov}"] = mode
        for comb in combos:
            if comb in by:
                combos[comb]["buckling_load_factors"] = by[comb]["load_factors"]
    summary["checks_time_s"] = time.perf_counter() - t0
    return summary, fields, multi
