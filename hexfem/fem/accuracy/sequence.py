"""The sequence driver: meshes refined until the estimated errors meet the tolerance."""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ...defaults import ACCURACY_TOL
from ...errors import ConvergenceError, ConvergenceWarning, InputError
from ..problem import PART_PANEL, Loads, Structure, Support
from ..results import FemResult
from .choice import THEORETICAL_ORDER, ModelChoice, choose_model
from .gci import SAFETY, grid_convergence
from .measures import QUANTITIES, quantities, representative_size, rim_resolved
from .singular import SingularSet, singular_set
from ...validation import caller_stacklevel

__all__ = ["BALL_KINDS", "SEQUENCE_RATIO", "DEFAULT_TOL", "VERDICTS", "TargetedAnalysis", "targeted_analysis",
           "default_start_size", "solid_start_size", "sequence_estimates", "verdict"]

log = logging.getLogger("hexfem")

#: Singular points that get a ball whenever they are strong, whatever their stress: the
#: supports' (ends and corners of supported lines, point supports). They carry the reactions,
#: and their singular fields hold back the convergence of the whole displacement field.
#: Measured on the default pavilion's panel boxes (uniform h = 0.05 m background, 6 mm balls of
#: radius 2 R): balls at its 18 support points raise the compliance by 2.32 % (149k DOFs), at its
#: 216 axis bottoms by 1.66 % (853k DOFs; their balls reach the feet too), at its 36 re-entrant
#: corners by -0.07 %, at all 270 by 2.37 %: the "creep" of the boxes' largest displacement on
#: uniform meshes is the feet's singular field.
BALL_KINDS = ("support-end", "support-corner", "point-support")
#: Element size throughout the balls around the refined singular points on the first mesh of a
#: sequence, as a share of the excluded radius R (``rim`` of :func:`hexfem.fem.adapt.refinement_field`).
#: Measured on the default pavilion's boxes (tol 2 %, max_dofs 400k): R / 4 gave stresses
#: 247.7 / 228.1 / 217.2 kPa on three meshes (GCI 11 %), R / 8 227.3 / 221.7 / 217.0 kPa at the same
#: DOFs (89k / 158k / 299k; GCI 6.8 %): the rims' stress is nearer its limit from the first mesh on.
RIM_BALL = 0.125
#: Default refinement ratio of a mesh sequence.
SEQUENCE_RATIO = float(np.sqrt(2.0))
#: Relative error an analysis without a given mesh size is targeted at (``hexfem analyze``).
DEFAULT_TOL = ACCURACY_TOL
#: The verdicts of an accuracy-targeted analysis.
VERDICTS = ("met", "not met", "not estimable")
#: TetP2 on a thin plate (FEM-NOTES, quarter of a simply supported square, a/t = 100, one
#: layer): -2.7 % at an in-plane size of 6 t, -0.3 % at 3 t, -0.04 % at 1.6 t, an order of about
#: 3 in h: the error is taken as SOLID_ERROR_6T (h / 6 t)^3.
SOLID_ERROR_6T = 0.027


@dataclass(frozen=True, eq=False)
class TargetedAnalysis:
    """An analysis refined until the estimated error of its quantities is below ``tol``.

    Attributes
    ----------
    result : FemResult
        The finest mesh of the sequence (the one the estimates refer to).
    estimates : dict[str, ConvergenceEstimate]
    rows : list of dict
        One per mesh: level, scale, mesh_size_m (background), h_m (representative), dofs,
        elements, mesh_s, assemble_s, solve_s, post_s, total_s, the quantities, equilibrium
        error and the solver's backward error.
    chosen : dict
        model, order, element, mesh_size_m, refinement, size field, reason.
    singular : SingularSet
    tol : float
        The displacement's tolerance (the ``tol`` asked for).
    tol_met : bool or None
        True: every wanted quantity's estimate is within its tolerance ("met"); False: an
        estimate exceeds it ("not met"); None: a wanted quantity has no estimate ("not
        estimable": one usable mesh, or differences that do not shrink).
    notes : tuple of str
    time_s : float
    pilot : dict
        The pilot solve's row (adaptive refinement only).
    size_field : SizeField or None
        The graded field at scale 1 (the sequence's level k uses ``size_field.scaled(r^-k)``).
    tols : dict
        Tolerance of every quantity ('max_displacement': ``tol``, 'max_von_mises':
        ``stress_tol``, which defaults to ``tol``).
    verdict : str
        One of :data:`VERDICTS`, see :func:`verdict`.
    reason : str
        Why, with the number of meshes and the kind of estimate (three-mesh GCI, or a two-mesh
        estimate with its safety factor 3).
    """

    result: FemResult
    estimates: dict
    rows: list
    chosen: dict
    singular: SingularSet
    tol: float
    tol_met: bool
    notes: tuple = ()
    time_s: float = 0.0
    pilot: dict = field(default_factory=dict)
    size_field: object = None
    tols: dict = field(default_factory=dict)
    verdict: str = "not estimable"
    reason: str = ""

    def refined(self, levels: int = 1):
        """The size field (or uniform size) of the mesh ``levels`` finer than the finest.

        Returns ``(mesh_size_m, size_field or None)`` for ``_solve``-style reruns (e.g. a
        reference solution one level beyond the sequence).
        """
        ratio = float(self.chosen["ratio"])
        k = len(self.rows) - 1 + int(levels)
        h = float(self.chosen["start_mesh_size_m"]) * ratio**-k
        fld = None if self.size_field is None else self.size_field.scaled(ratio**-k)
        return h, fld

    def error_estimate(self) -> dict:
        """JSON-ready error estimate (the ``error_estimate`` key of results.json)."""
        est = self.estimates

        def rel(name):
            e = est.get(name)
            return float(e.gci) if e is not None and np.isfinite(e.gci) else None

        out = {
            "tol": self.tol,
            "tols": {k: float(v) for k, v in self.tols.items()},
            "tol_met": self.tol_met,
            "verdict": self.verdict,
            "reason": self.reason,
            "meshes": len(self.rows),
            "displacement": rel("max_displacement"),
            "stress": rel("max_von_mises"),
            "method": "grid convergence index (Roache; Celik et al. 2008) of the finest mesh: "
                      "observed order and Richardson extrapolation from the last three meshes "
                      f"of a geometric sequence, safety factor {SAFETY}",
        }
        for name, unit in QUANTITIES.items():
            if name in est:
                out[f"{name}_rel"] = est[name].gci
                out.setdefault("estimate_kind", {})[name] = _estimate_kind(est[name])
        out["observed_order"] = {k: e.observed_order for k, e in est.items()}
        out["gci"] = {k: e.gci for k, e in est.items()}
        out["extrapolated"] = {f"{k}_{QUANTITIES[k]}": e.extrapolated for k, e in est.items()}
        out["fine"] = {f"{k}_{QUANTITIES[k]}": e.fine for k, e in est.items()}
        out["behaviour"] = {k: e.behaviour for k, e in est.items()}
        out["quantities"] = {k: e.to_dict() for k, e in est.items()}
        out["excluded"] = self.singular.summary()
        out["notes"] = list(self.notes)
        return out

    def summary(self) -> dict:
        return {"error_estimate": self.error_estimate(), "chosen": dict(self.chosen),
                "sequence": [dict(r) for r in self.rows], "time_s": self.time_s}


def default_start_size(structure: Structure) -> float:
    """Coarsest mesh of a sequence: a third of the mean part edge, at most an eighth of the size.

    (About five elements across a hexagonal panel: coarser pilots place the graded field
    poorly, measured on the pavilion.)
    """
    mesh = structure.mesh
    lo, hi = mesh.bounding_box
    return float(min(np.mean(mesh.edge_lengths) / 3.0, np.max(hi - lo) / 8.0))


def solid_start_size(structure: Structure, *, tol: float, ratio: float = SEQUENCE_RATIO) -> float:
    """Coarsest mesh of a solid (TetP2) sequence, from the tolerance and the thickness.

    The in-plane size predicted to meet ``tol`` on a thin plate is
    h_tol = 6 t (tol / SOLID_ERROR_6T)^(1/3) (:data:`SOLID_ERROR_6T`, t the thinnest part);
    the sequence starts ``ratio^2`` coarser, so that its third mesh is the predicted one, and
    never coarser than :func:`default_start_size`.
    """
    t = float(np.min(structure.thickness))
    h_tol = 6.0 * t * (float(tol) / SOLID_ERROR_6T) ** (1.0 / 3.0)
    return float(min(default_start_size(structure), h_tol * ratio**2))


class _OverBudget(Exception):
    """A mesh has more DOFs than the budget (raised before anything is assembled)."""

    def __init__(self, dofs: int):
        super().__init__(dofs)
        self.dofs = int(dofs)


def solid_dofs(n_nodes: int, n_edges: int, *, layers: int = 1, order: int = 2) -> int:
    """DOFs of the thin solid extruded from a mid-surface of ``n_nodes`` nodes and ``n_edges`` edges.

    Each layer of prisms is split into three tetrahedra: vertices (L + 1) n, edges (2 L + 1) E
    in the surfaces and diagonals of the side faces plus L n through the thickness; P2 has a
    node at every vertex and edge, P1 at the vertices; three DOFs per node.
    """
    L = int(layers)
    vertices = (L + 1) * int(n_nodes)
    edges = (2 * L + 1) * int(n_edges) + L * int(n_nodes)
    return 3 * (vertices + (edges if order == 2 else 0))


def _mesh(choice: ModelChoice, structure, *, h, size_field, max_dofs, layers: int = 1):
    """The mesh of one level and its DOFs; :class:`_OverBudget` when it exceeds ``max_dofs``."""
    t0 = time.perf_counter()
    if choice.model == "shell":
        from ..meshing import mesh_parts

        # the pilot (no field) meshed unstructured, as the graded field was tuned on; the
        # graded meshes grid the faces the field leaves alone as structured patches
        surface = mesh_parts(structure.mesh, mesh_size=h, element="quad", size_field=size_field,
                             structured=size_field is not None)
        dofs = 6 * surface.n_nodes
    else:
        from ..solid_mesh import mesh_mid_surface

        mid = mesh_mid_surface(structure.mesh, mesh_size=h)
        tri = np.asarray(mid.triangles)
        e = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
        surface = None
        dofs = solid_dofs(len(mid.points), len(np.unique(e, axis=0)), layers=layers, order=choice.order)
    if dofs > max_dofs:
        raise _OverBudget(dofs)
    return surface, dofs, time.perf_counter() - t0


def within_budget(choice: ModelChoice, structure, *, h, size_field=None, max_dofs, layers: int = 1):
    """(fits, DOFs) of the mesh a model would solve at ``h`` (and ``size_field``), counted before assembly."""
    try:
        return True, _mesh(choice, structure, h=h, size_field=size_field, max_dofs=max_dofs, layers=layers)[1]
    except _OverBudget as over:
        return False, over.dofs


def _solve(choice: ModelChoice, structure, supports, loads, *, h, size_field, solver, max_dofs=None, meshed=None):
    if meshed is None:
        meshed = _mesh(choice, structure, h=h, size_field=size_field, max_dofs=np.inf if max_dofs is None else max_dofs)
    surface, _, t_mesh = meshed
    if choice.model == "shell":
        from ..shell import solve_shell

        res = solve_shell(structure, supports, loads, surface=surface, solver=solver)
        res.timings["mesh"] = t_mesh  # gmsh and the size field
        return res
    from ..solid import solve_solid

    return solve_solid(structure, supports, loads, mesh_size=h, order=choice.order)


def _row(level, scale, h, res, structure, q, t_total):
    t = res.timings
    return {
        "level": level,
        "scale": scale,
        "mesh_size_m": h,
        "h_m": representative_size(res, structure),
        "dofs": int(res.dofs),
        "elements": int(res.elements),
        "mesh_s": float(t.get("mesh", 0.0)),
        "assemble_s": float(t.get("assemble", 0.0)),
        "solve_s": float(t.get("solve", 0.0)),
        "post_s": float(t.get("post", 0.0)),
        "total_s": float(t_total),
        "max_displacement_m": q["max_displacement"],
        "max_von_mises_pa": q["max_von_mises"],
        "max_von_mises_all_pa": q["max_von_mises_all"],
        "max_von_mises_at_m": q["max_von_mises_at"],
        "rim_h_m": q["rim_h"],
        "equilibrium_error": float(res.equilibrium_error),
        "backward_error": float(res.solver.get("backward_error", np.nan)),
    }


def sequence_estimates(rows, theoretical: dict, singular: SingularSet) -> dict:
    """Grid convergence of every quantity; the stress from the rim-resolved meshes only.

    Meshes with coarser rims sample the rim from nodal values recovered next to the singular
    point: measured on the pavilion, a sequence with rim elements of 1.4 R, 0.8 R and 0.4 R
    gave GCI 2.55 % (observed order 2.1) on a value 4-6 % above the limit of sequences whose
    rims are all resolved.
    """
    out = {}
    for name, unit in QUANTITIES.items():
        use = list(rows)
        if name == "max_von_mises":
            use = rim_resolved(rows, singular) or use[-1:]  # none resolved: no estimate yet
        out[name] = grid_convergence([r["h_m"] for r in use], [r[f"{name}_{unit}"] for r in use],
                                     quantity=name, theoretical_order=theoretical[name])
    return out


def _balls(res: FemResult, singular: SingularSet, q: dict, *, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """The singular points whose discs the graded field resolves with a ball (strong and hot), and their weights.

    Strong: the singular mode matters at the tolerance (:meth:`SingularSet.strong`: a
    240-degree free notch, lambda 0.62, is strong; a simply supported 90-degree plate corner,
    lambda 1, is not). Hot: the pilot's nodal stress within 1.25 R reaches ``1 - RIM_HOT`` of
    the largest stress outside the discs (only hot rims can decide the stress quantity, and
    only they count in ``rim_h``). The supports' points (:data:`BALL_KINDS`) always: their
    singular fields, not the points near the largest displacement, hold back the convergence
    of the displacement (balls at the pavilion's axis bottoms near its largest displacement, the
    former rule, refined 132 points and left the feet coarse). The other discs stay excluded without a ball of their
    own, so the cost follows what the quantities need, not the number of corners (the n = 36
    pavilion has 345 singular points). A rim that heats up on finer meshes shows as an
    unresolved rim (``rim_h``), which leaves those meshes out of the stress estimate rather than
    letting it pass unchecked.
    """
    from ..adapt import hotness, von_mises_nodal
    from .measures import RIM_HOT

    from scipy.spatial import cKDTree

    strong = singular.strong(tol)
    pts = singular.points[strong]
    if not len(pts):
        return pts, np.zeros(0)
    vm = von_mises_nodal(res)
    tree = cKDTree(np.asarray(res.points))
    near = tree.query_ball_point(pts, 1.25 * singular.radius + 1e-12)
    peak = np.array([vm[i].max() if len(i) else 0.0 for i in near])
    # hot from 1 - RIM_HOT of the largest, lukewarm (a ball between) down to 0.1 below it; the
    # supports' points always
    w = np.maximum(hotness(peak / max(q["max_von_mises"], 1e-300), hot=RIM_HOT),
                   np.isin(singular.kinds[strong], BALL_KINDS).astype(float))
    return pts[w > 0], w[w > 0]


def _estimate_kind(e) -> str:
    """How an estimate was made, for its label."""
    n = len(e.values)
    if e.behaviour == "single":
        return "none (one usable mesh)"
    if e.behaviour == "divergent":
        return f"none (differences not shrinking over {n} meshes)"
    if n == 2:
        return f"two-mesh estimate, safety factor {e.safety:g}"
    if e.behaviour == "oscillatory":
        return f"{n}-mesh oscillatory range, safety factor {e.safety:g}"
    return f"{n}-mesh GCI, safety factor {e.safety:g}"


def verdict(estimates: dict, tols: dict, wanted) -> tuple[str, bool | None, str]:
    """'met', 'not met' or 'not estimable', the ``tol_met`` value (True, False, None) and the reason.

    Not estimable: a wanted quantity has no estimate (one usable mesh, or differences between
    meshes that do not shrink). Not met: an estimate exceeds its tolerance. Met: every
    estimate is within its tolerance, a two-mesh estimate included (its safety factor 3 is
    Roache's for two meshes).
    """
    parts, none, over = [], [], []
    for n in wanted:
        e = estimates[n]
        kind = _estimate_kind(e)
        if not np.isfinite(e.gci) or e.behaviour in ("single", "divergent"):
            none.append(n)
            parts.append(f"{n}: {kind}")
            continue
        if e.gci > tols[n]:
            over.append(n)
        parts.append(f"{n} {100 * e.gci:.2g} % {'>' if e.gci > tols[n] else '<='} {100 * tols[n]:g} % ({kind})")
    text = "; ".join(parts)
    if over:
        return "not met", False, text
    if none:
        return "not estimable", None, text
    return "met", True, text


def _relative_tol(name: str, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}={value!r} is not a number; give a relative error such as 0.01") from None
    if not (np.isfinite(value) and 0 < value < 1):
        raise InputError(f"{name}={value!r} is not allowed; give a relative error between 0 and 1 (e.g. 0.01)")
    return value


def targeted_analysis(
    structure: Structure,
    supports,
    loads: Loads,
    *,
    tol: float,
    stress_tol: float | None = None,
    model: str = "auto",
    order: int | None = None,
    refine: str = "auto",
    mesh_size: float | None = None,
    ratio: float = SEQUENCE_RATIO,
    singular_radius: float | None = None,
    quantities_wanted=tuple(QUANTITIES),
    max_dofs: int = 400_000,
    max_levels: int = 6,
    passes: int = 2,
    solver: str = "auto",
    on_fail: str = "warn",
) -> TargetedAnalysis:
    """Refine a mesh sequence until the estimated errors of the quantities are below ``tol``.

    Parameters
    ----------
    structure, supports, loads
        The problem (see :mod:`hexfem.fem.problem`).
    tol : float
        Relative error wanted on the largest displacement and (unless ``stress_tol`` is
        given) the largest von Mises stress outside the discs around singular points, e.g. 0.01.
    stress_tol : float, optional
        Relative error wanted on that stress when it differs from the displacement's: where
        the largest stress is governed by a singular point nearby (it lies on a rim, see the
        notes of :mod:`hexfem.fem.accuracy`) it converges more slowly than the displacement, and
        engineering checks usually accept a looser target for it than for the deflection.
    model : {'auto', 'shell', 'solid'}
        'auto' picks with :func:`choose_model`.
    refine : {'auto', 'adaptive', 'uniform'}
        'adaptive' (the shell's default): a pilot solve at ``mesh_size`` places a graded size
        field where the largest stress and its error are (:mod:`hexfem.fem.adapt`), and the
        sequence scales that field by 1/ratio per level. 'uniform': uniform meshes of size
        ``mesh_size / ratio^k`` (the solid's only option).
    mesh_size : float, optional
        Size of the coarsest mesh in m (default :func:`default_start_size`; solids
        :func:`solid_start_size`, from the tolerance and the thickness). The first mesh is
        coarsened (its size and its graded field scaled up together) when three meshes of the
        sequence would not fit within ``max_dofs``.
    ratio : float
        Refinement ratio between successive meshes (1.3 ... 4; Celik 2008 asks at least 1.3).
        The default sqrt(2) doubles the elements per level: the three meshes of an estimate
        (the observed order, and a check that the sequence is monotone) span a factor 4 in
        elements instead of 16 with ratio 2, so the finest mesh a DOF budget allows can be
        the third of a sequence.
    singular_radius : float, optional
        Radius of the discs excluded from the stress (default three thicknesses).
    quantities_wanted : sequence of str
        Which of 'max_displacement', 'max_von_mises' must meet ``tol``.
    max_dofs : int
        No mesh with more degrees of freedom is solved: every mesh is counted after meshing and
        before assembly (the solid's from its mid-surface), and the sequence stops when the
        next level, predicted ratio^2 larger than the last, would exceed it.
    max_levels : int
        Largest number of meshes in the sequence.
    passes : int
        Adaptive passes before the sequence (adaptive refinement): the uniform pilot places the
        graded field, and each further pass solves on it and adds the seeds its indicator asks
        for (features smaller than the pilot's elements: plate boundary layers a few
        thicknesses wide, rims that heat up once resolved). 1: the pilot alone.
    on_fail : {'warn', 'raise'}
        When the verdict is not 'met' (:func:`verdict`): a ConvergenceWarning (``tol_met``
        False when not met, None when not estimable) or a ConvergenceError.

    Returns
    -------
    TargetedAnalysis
    """
    t_start = time.perf_counter()
    tol = _relative_tol("tol", tol)
    stress_tol = tol if stress_tol is None else _relative_tol("stress_tol", stress_tol)
    tols = {"max_displacement": tol, "max_von_mises": stress_tol}
    if refine not in ("auto", "adaptive", "uniform"):
        raise InputError(f"refine={refine!r} is not allowed; use 'auto', 'adaptive' or 'uniform'")
    if on_fail not in ("warn", "raise"):
        raise InputError(f"on_fail={on_fail!r} is not allowed; use 'warn' or 'raise'")
    ratio = float(ratio)
    if not (np.isfinite(ratio) and 1.3 <= ratio <= 4.0):
        raise InputError(f"ratio={ratio!r} is not allowed; use a refinement ratio between 1.3 and 4")
    wanted = tuple(quantities_wanted)
    bad = [q for q in wanted if q not in QUANTITIES]
    if bad or not wanted:
        raise InputError(f"quantities {bad or wanted!r} are not allowed; use {', '.join(QUANTITIES)}")
    supports = [supports] if isinstance(supports, Support) else list(supports)
    if not supports:
        raise InputError("no supports given; a structure needs supports (e.g. 'corners:pinned')")
    choice = choose_model(structure, tol=min(tols[q] for q in wanted), model=model, order=order)
    if mesh_size is not None:
        h0 = float(mesh_size)
    elif choice.model == "solid":
        h0 = solid_start_size(structure, tol=min(tols[q] for q in wanted), ratio=ratio)
    else:
        h0 = default_start_size(structure)
    if not (np.isfinite(h0) and h0 > 0):
        raise InputError(f"mesh_size={mesh_size!r} must be a positive length in m")
    max_dofs = int(max_dofs)
    if max_dofs < 1:
        raise InputError(f"max_dofs={max_dofs!r} must be a positive number of degrees of freedom")
    if refine == "auto":
        refine = "adaptive" if choice.model == "shell" and "max_von_mises" in wanted else "uniform"
    if refine == "adaptive" and choice.model != "shell":
        raise InputError("refine='adaptive' needs the shell model (the solid mesher is uniform); use 'uniform'")
    singular = singular_set(structure, supports, loads, radius=singular_radius)
    notes = []
    point_supports = bool(np.any(singular.kinds == "point-support"))
    if point_supports:
        notes.append(
            "point supports are singular: the stress grows without bound at them (and the "
            "Reissner-Mindlin displacement like log(1/r)), so the largest displacement creeps up "
            "with refinement instead of converging; clamped supports along lines (e.g. "
            "'corner-edges:clamped') make both quantities well posed"
        )
    pinned_lines = [s for s in supports if (len(s.segments) or s.planes) and not any(s.fixed[3:])]
    if pinned_lines and np.any(singular.kinds == "support-end"):
        notes.append(
            f"pinned line supports ({', '.join(s.label or 'lines' for s in pinned_lines)}) that end at a free "
            "edge carry a concentrated reaction at each end (about 6 % of a corner's load on the "
            "pavilion, not shrinking with the mesh), which makes the displacement creep like "
            "log(1/h) as at a point support; clamp them (':clamped') for a converging displacement"
        )
    th = dict(THEORETICAL_ORDER[(choice.model, choice.order)])
    lam = singular.exponents[singular.strong(tol)]
    if lam.size and 2.0 * lam.min() < th["max_displacement"]:
        # a singular point of strength lambda pollutes the displacement everywhere: its error
        # converges like h^(2 lambda) on meshes scaled uniformly (the balls shrink with the rest),
        # so the order the estimate may assume is at most 2 lambda (not below 1: point forces, whose
        # displacement does not converge at all, are flagged as divergent instead)
        th["max_displacement"] = max(1.0, 2.0 * float(lam.min()))
        notes.append(f"max_displacement: order capped at {th['max_displacement']:.3g} (2 lambda of the strongest "
                     f"singular point, lambda = {lam.min():.3g}; the element's order is "
                     f"{THEORETICAL_ORDER[(choice.model, choice.order)]['max_displacement']:g})")

    def fit(make, what, dofs_at_1=None):
        """Mesh with ``make(scale)``; coarsen (scale > 1) until three levels fit within max_dofs.

        ``dofs_at_1``: the DOFs of ``make(1)`` when already counted (not meshed again).
        """
        scale, meshed = 1.0, None
        for _ in range(4):
            if dofs_at_1 is not None and scale == 1.0:
                dofs = int(dofs_at_1)
            else:
                try:
                    meshed = _mesh(choice, structure, **make(scale), max_dofs=max_dofs)
                    dofs = meshed[1]
                except _OverBudget as over:
                    meshed, dofs = None, over.dofs
            need = dofs * ratio**4 / max_dofs  # the third mesh of the sequence
            if need <= 1.0:
                break
            scale *= 1.05 * float(np.sqrt(need))
            meshed = None
        if scale > 1.0:
            notes.append(f"{what} coarsened {scale:.3g} times so that three meshes of the sequence fit "
                         f"within max_dofs={max_dofs}")
        return scale, meshed

    rows, results, pilot = [], [], {}
    field_ref = None
    if refine == "adaptive":
        from ..adapt import refinement_field

        t0 = time.perf_counter()
        try:
            res = _solve(choice, structure, supports, loads, h=h0, size_field=None, solver=solver, max_dofs=max_dofs)
        except _OverBudget as over:
            raise InputError(f"the pilot mesh (h = {h0:.3g} m) has {over.dofs} DOFs, above max_dofs={max_dofs}; "
                             "give a larger mesh_size or max_dofs") from None
        q = quantities(res, singular, tol=stress_tol)
        pilot = _row(-1, None, h0, res, structure, q, time.perf_counter() - t0)
        balls, weights = _balls(res, singular, q, tol=stress_tol)
        field_ref = refinement_field(
            res, tol=stress_tol, stress=q["max_von_mises"], singular_points=balls, singular_weights=weights,
            radius=singular.radius, h_max=h0, ahead=ratio**2, rim=RIM_BALL,
        )
        pilot["balls"] = int(len(balls))
        log.info("accuracy: pilot h = %.4g m, %d DOFs; %d of %d singular points refined (strong and hot); "
                 "size field %s", h0, res.dofs, len(balls), len(singular.points), field_ref.summary())
        skipped_dofs = None
        for k in range(1, int(passes)):
            # the indicator again on the graded mesh: features smaller than the uniform pilot's
            # elements (boundary layers, rims that heat up) get their seeds; the sequence then
            # scales the union of the fields, so that it stays self-similar
            try:
                meshed = _mesh(choice, structure, h=h0, size_field=field_ref, max_dofs=max_dofs / ratio**4)
            except _OverBudget as over:
                skipped_dofs = over.dofs  # the graded field's first mesh, counted: fit() needs no mesh again
                notes.append(f"adaptive pass {k + 1} skipped: its mesh would leave no room for three meshes "
                             f"within max_dofs={max_dofs}")
                break
            t0 = time.perf_counter()
            res = _solve(choice, structure, supports, loads, h=h0, size_field=field_ref, solver=solver,
                         meshed=meshed)
            q = quantities(res, singular, tol=stress_tol)
            pilot[f"pass_{k + 1}"] = _row(-1, None, h0, res, structure, q, time.perf_counter() - t0)
            more, weights = _balls(res, singular, q, tol=stress_tol)
            field_ref = field_ref.union(refinement_field(
                res, tol=stress_tol, stress=q["max_von_mises"], singular_points=more, singular_weights=weights,
                radius=singular.radius, h_max=h0, ahead=ratio**2, rim=RIM_BALL,
            ))
            pilot["balls"] = int(len(np.unique(np.concatenate([balls, more]).round(9), axis=0)))
            log.info("accuracy: adaptive pass %d, %d DOFs: size field %s", k + 1, res.dofs, field_ref.summary())
        s0, first = fit(lambda c: {"h": h0 * c, "size_field": field_ref.scaled(c)}, "the graded first mesh",
                        dofs_at_1=skipped_dofs)
    else:
        s0, first = fit(lambda c: {"h": h0 * c, "size_field": None}, "the first mesh")
    estimates: dict = {}
    level = 0
    stop_reason = ""
    by_budget = False
    while True:
        s = s0 * ratio**-level
        h = h0 * s
        fld = field_ref.scaled(s) if field_ref is not None else None
        t0 = time.perf_counter()
        try:
            res = _solve(choice, structure, supports, loads, h=h, size_field=fld, solver=solver, max_dofs=max_dofs,
                         meshed=first if level == 0 else None)
        except _OverBudget as over:
            stop_reason = f"mesh {level} would have {over.dofs} DOFs, above max_dofs={max_dofs}"
            by_budget = True
            if not rows:
                raise InputError(f"the first mesh (h = {h:.3g} m) has {over.dofs} DOFs, above "
                                 f"max_dofs={max_dofs}; give a larger mesh_size or max_dofs") from None
            break
        q = quantities(res, singular, tol=stress_tol)
        rows.append(_row(level, s, h, res, structure, q, time.perf_counter() - t0))
        results.append(res)
        estimates = sequence_estimates(rows, th, singular)
        log.info(
            "accuracy: level %d h = %.4g m, %d DOFs: max |u| %.5g m (GCI %.2g), max VM %.5g Pa (GCI %.2g)",
            level, h, res.dofs, q["max_displacement"], estimates["max_displacement"].gci,
            q["max_von_mises"], estimates["max_von_mises"].gci,
        )
        if len(rows) >= 3 and all(estimates[n].gci <= tols[n] for n in wanted):
            break
        if len(rows) >= max_levels:
            stop_reason = f"max_levels={max_levels} meshes solved"
            break
        if res.dofs * ratio**2 > max_dofs:
            stop_reason = f"the next mesh would exceed max_dofs={max_dofs} (about {int(res.dofs * ratio**2)} DOFs)"
            by_budget = True
            break
        level += 1
    result = results[-1]
    for name, e in estimates.items():
        if e.behaviour == "divergent":
            notes.append(
                f"{name}: the differences between successive meshes do not shrink "
                f"({', '.join(f'{100 * abs(b - a) / abs(b):.2g} %' for a, b in zip(e.values[:-1], e.values[1:]))}): "
                "either it grows without bound as the mesh is refined (point supports, the ends of "
                "pinned line supports, which carry concentrated reactions) or a part keeps its "
                "elements across the meshes (thin walls meshed with the same rows over their height); "
                "no estimate can be made from these meshes"
                + (" - clamp the supports or give them a length" if point_supports or pinned_lines else "")
            )
        elif e.observed_order is not None and e.theoretical_order and e.observed_order < 0.5 * e.theoretical_order:
            notes.append(
                f"{name}: observed order {e.observed_order:.2g} is well below the element's "
                f"{e.theoretical_order:g}: a singular point controls the convergence; the estimate "
                "assumes the observed order persists on finer meshes"
            )
    resolved = {r["level"] for r in rim_resolved(rows, singular)}
    left_out = [r["level"] for r in rows if r["level"] not in resolved]
    if left_out:
        notes.append(
            f"max_von_mises: {'meshes' if len(left_out) > 1 else 'mesh'} {', '.join(map(str, left_out))} left "
            f"out of the stress estimate: {'their' if len(left_out) > 1 else 'its'} elements across the rims "
            f"of the excluded discs (radius "
            f"{singular.radius:.3g} m) are larger than half the radius, so the rim, where the largest stress "
            "outside the discs usually lies, is sampled from the singular field inside; refine the "
            "singular points further (a smaller mesh_size) or give a larger singular_radius"
        )
    verdict_, tol_met, reason = verdict(estimates, tols, wanted)
    reason = f"{len(rows)} meshes: {reason}"
    if verdict_ != "met":
        advice = []
        if by_budget:
            advice.append("raise max_dofs")
        elif stop_reason.startswith("max_levels"):
            advice.append("raise max_levels")
        advice.append("loosen the tolerance" if verdict_ == "not met" else "allow more meshes")
        if point_supports or pinned_lines:
            advice.append("support along clamped lines instead of points or pinned lines")
        msg = (f"accuracy {verdict_}: {reason}"
               + (f" (stopped: {stop_reason})" if stop_reason else "") + f"; {' or '.join(advice)}")
        notes.append(msg)
        if on_fail == "raise":
            raise ConvergenceError(msg)
        warnings.warn(msg, ConvergenceWarning, stacklevel=caller_stacklevel())
    chosen = choice.to_dict() | {
        "mesh_size_m": rows[-1]["mesh_size_m"],
        "h_m": rows[-1]["h_m"],
        "dofs": rows[-1]["dofs"],
        "refinement": refine,
        "ratio": ratio,
        "start_mesh_size_m": h0 * s0,
        "start_scale": s0,
    }
    if field_ref is not None:
        chosen["size_field"] = field_ref.scaled(s0 * ratio**-(len(rows) - 1)).summary()
    elapsed = time.perf_counter() - t_start
    return TargetedAnalysis(
        result=result, estimates=estimates, rows=rows, chosen=chosen, singular=singular, tol=tol, tols=tols,
        tol_met=tol_met, notes=tuple(notes), time_s=elapsed, pilot=pilot,
        size_field=None if field_ref is None else field_ref.scaled(s0), verdict=verdict_, reason=reason,
    )
