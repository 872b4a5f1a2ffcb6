"""``hexfem analyze``: FEM check of a planar-panel mesh (shell or solid model)."""

from __future__ import annotations

import argparse
import json
import logging
import re
from pathlib import Path

import numpy as np

from hexfem.errors import InputError
from hexfem.defaults import ACCURACY_TOL as DEFAULT_TOL
from hexfem.files import atomic_dir
from hexfem.net.io import read_mesh

from ..common import (
    add_input,
    add_output,
    add_quiet,
    json_text,
    nonnegative_float,
    positive_float,
    positive_int,
    require_output_dir,
    versions,
)

log = logging.getLogger("hexfem")

DEFAULT_SUPPORT = "corners:pinned"


def register(sub: argparse._SubParsersAction) -> None:
    from hexfem.materials import material_names
    from hexfem.net.selection import SELECTOR_HELP

    p = sub.add_parser(
        "analyze",
        help="FEM check of a planar-panel mesh under self-weight, pressure and point loads",
        description="Linear-elastic check of every face of IN as a plate of the given "
        "thickness (with --walls: of the panel boxes, panels, walls and joints): flat MITC4 "
        "shells (--model shell) or quadratic tetrahedra through the "
        "thickness (--model solid). Writes DIR/results.json (figures) and DIR/results.vtu "
        "(fields, for ParaView).",
    )
    add_input(p, "polygon mesh with planar faces (OBJ or any meshio format)")
    add_output(p, directory=True)
    p.add_argument("--thickness", type=positive_float, default=0.012, metavar="T",
                   help="panel thickness in m (default 0.012)")
    p.add_argument("--material", default="plywood", metavar="M",
                   help=f"material: {', '.join(material_names())} (default plywood)")
    p.add_argument("--E", dest="E", type=positive_float, metavar="PA", help="override Young's modulus in Pa")
    p.add_argument("--nu", type=float, metavar="NU", help="override Poisson ratio")
    p.add_argument("--density", type=positive_float, metavar="KG_M3", help="override density in kg/m^3")
    p.add_argument("--strength", type=positive_float, metavar="PA", help="override design strength in Pa")
    p.add_argument("--supports", action="append", metavar="SEL:DOFS",
                   help=f"support (repeatable): SEL is {SELECTOR_HELP}; DOFS is 'pinned' "
                   "(translations), 'clamped' (translations and rotations) or a list of "
                   f"ux,uy,uz,rx,ry,rz (default {DEFAULT_SUPPORT})")
    p.add_argument("--load", action="append", metavar="[NAME[ACTION]=]LOAD",
                   help="load (repeatable): 'self-weight', 'pressure:PA' (against the panel normal) or "
                   "'point:X,Y,Z,FX,FY,FZ' (N at the nearest node), summed into the analysed load "
                   "(default self-weight); or named load cases NAME=LOAD (loads of one name summed), "
                   "which also take 'imposed:PA' (on plan), 'imposed-surface:PA', 'snow:SK_PA' and "
                   "'wind:QP_PA,AZIMUTH_DEG[,CP_PRESSURE,CP_SUCTION]'; ACTION (permanent, imposed, snow, "
                   "wind) overrides the action read from the loads, e.g. 'crowd[imposed]=point:3,1.7,1.5,0,0,-1000'")
    p.add_argument("--combination", action="append", metavar="COMB",
                   help="with named load cases (repeatable): 'en1990' (the EN 1990 combinations of the "
                   "cases' actions, the default) or 'LIMIT:NAME=F*CASE+F*CASE' with LIMIT uls or sls")
    p.add_argument("--buckling", type=int, default=0, metavar="K",
                   help="linear buckling: the K smallest positive load factors of every ULS combination "
                   "(screened on a coarse mesh, the governing one on the analysed mesh); default 0: none")
    p.add_argument("--buckling-min-factor", type=positive_float, default=3.0, metavar="F",
                   help="smallest accepted buckling load factor (default 3)")
    p.add_argument("--walls", type=positive_float, metavar="H",
                   help="analyse the panel boxes: a wall of height H (m) on every edge along the node "
                   "axes and the joints' mass on the axes, built as `hexfem fabricate` builds them; "
                   "results.json gets 'joints', the check of every bolt and joint screw with the forces "
                   "through them (default: the panels alone)")
    p.add_argument("--wall-thickness", type=positive_float, metavar="T",
                   help="with --walls: wall thickness in m (default the panel thickness)")
    p.add_argument("--wall-plies", type=int, choices=(1, 2), default=None, metavar="N",
                   help="with --walls: 2 (default) as fabricated, each panel box its own wall, the two "
                   "plies of an interior edge one wall of twice the thickness (analysed mass = bill of "
                   "materials); 1 one wall of the wall thickness per edge (not the bill)")
    p.add_argument("--joint-mass", type=nonnegative_float, metavar="KG",
                   help="with --walls: mass in kg lumped on every joint's axis (default the bill's "
                   "printed joints, petg)")
    p.add_argument("--joints", choices=("screwed", "rigid"), default=None,
                   help="with --walls: 'screwed' (default) the printed joints as rigid bodies on the springs of "
                   "their fitted screws, every wall end its own nodes; 'rigid' the walls at a vertex share its axis")
    p.add_argument("--model", choices=("shell", "solid", "auto"), default=None,
                   help="FE model (default auto when accuracy-targeted: shell for thin panels, solid "
                   "where the thickness needs it; shell with --mesh-size alone)")
    p.add_argument("--mesh-size", type=positive_float, metavar="H",
                   help="element size in m: one mesh, no error estimate (error_estimate null in "
                   "results.json); with --tol the coarsest mesh of the sequence. Default: "
                   f"accuracy-targeted at --tol {DEFAULT_TOL:g}")
    p.add_argument("--tol", type=positive_float, metavar="E",
                   help="accuracy target: refine until the estimated relative discretisation error "
                   "of the largest displacement and von Mises stress outside the singular discs is "
                   f"below E (default {DEFAULT_TOL:g} unless --mesh-size is given); results.json gets "
                   "error_estimate (verdict met / not met / not estimable), chosen and sequence")
    p.add_argument("--stress-tol", type=positive_float, metavar="E",
                   help="with --tol: a separate target for the largest von Mises stress (default "
                   "the --tol value); stresses governed by a singular point nearby converge more "
                   "slowly than the displacement")
    p.add_argument("--refine", choices=("auto", "adaptive", "uniform"), default="auto",
                   help="with --tol: local refinement where the stress and its error are "
                   "(adaptive, the shell's default) or uniform meshes")
    p.add_argument("--max-dofs", type=positive_int, default=400_000, metavar="N",
                   help="with --tol: largest model solved (default 400000 DOFs)")
    p.add_argument("--singular-radius", type=positive_float, metavar="R",
                   help="with --tol: radius in m of the discs around point supports, support "
                   "ends, re-entrant corners and point loads left out of the largest stress "
                   "(default 3 thicknesses)")
    p.add_argument("--order", type=positive_int, default=2, metavar="P", help="solid element order 1 or 2 (default 2)")
    p.add_argument("--layers", type=positive_int, default=1, metavar="K",
                   help="solid element layers through the thickness (default 1; 2 for thick panels)")
    p.add_argument("--probe", action="append", metavar="X,Y,Z",
                   help="report the displacement at the mesh node nearest this point (repeatable)")
    p.add_argument("--span-limit", type=positive_float, default=250.0, metavar="R",
                   help="deflection limit span/R (default 250)")
    p.add_argument("--span", type=positive_float, metavar="L",
                   help="span in m (default twice the largest distance to a support)")
    p.add_argument("--solver", default="auto", choices=("auto", "pardiso", "splu", "cg-amg"),
                   help="linear solver of the shell model (default auto: pardiso if installed)")
    add_quiet(p)
    p.set_defaults(func=run)


def _material(args):
    from hexfem.materials import get_material

    mat = get_material(args.material)
    changes = {k: getattr(args, k) for k in ("E", "nu", "density", "strength") if getattr(args, k) is not None}
    if changes:
        mat = mat.with_(name=f"{mat.name}-custom", description=f"{mat.name} with {changes}", **changes)
    return mat


_NAMED = re.compile(r"^\s*([A-Za-z0-9_.\-]+)\s*(?:\[\s*([a-z]+)\s*\])?\s*=(.*)$")


def _load_options(load_specs, combination_specs):
    """(analysed Loads or None, LoadSet or None) from the --load and --combination values."""
    from hexfem.fem import parse_loads
    from hexfem.fem.combinations import LoadSet, en1990, parse_combination
    from hexfem.fem.loading import load_case

    specs = list(load_specs or [])
    named = [(_NAMED.match(s), s) for s in specs]
    if not any(m for m, _ in named):
        if combination_specs:
            raise InputError("--combination needs named load cases: --load NAME=LOAD (e.g. --load dead=self-weight)")
        return parse_loads(specs), None
    plain = [s for m, s in named if not m]
    if plain:
        raise InputError(f"--load {plain[0]!r} has no case name; with named load cases every --load is NAME=LOAD")
    groups: dict = {}
    for m, s in named:
        name, action, spec = m.group(1), m.group(2), m.group(3).strip()
        g = groups.setdefault(name, {"loads": [], "action": None})
        g["loads"].append(spec)
        if action:
            if g["action"] not in (None, action):
                raise InputError(f"--load {s!r}: case {name!r} was given action {g['action']!r} already")
            g["action"] = action
    cases = tuple(load_case(n, g["loads"], action=g["action"]) for n, g in groups.items())
    combos, auto = [], False
    for c in combination_specs or ["en1990"]:
        if c.strip().lower() == "en1990":
            auto = True
        else:
            combos.append(parse_combination(c))
    return None, LoadSet(cases, (en1990(cases) if auto else ()) + tuple(combos))


def _probes(specs) -> np.ndarray:
    rows = []
    for spec in specs or ():
        try:
            row = [float(v) for v in spec.split(",")]
            if len(row) != 3 or not np.all(np.isfinite(row)):
                raise ValueError
        except ValueError:
            raise InputError(f"--probe {spec!r} must be X,Y,Z in metres (three finite numbers)") from None
        rows.append(row)
    return np.array(rows, dtype=float).reshape(-1, 3)


def _known_corners(path: Path, n_vertices: int):
    """Corner vertices recorded by `hexfem grid` in IN.json, when present and matching."""
    js = path.with_suffix(".json")
    if not js.is_file():
        return None
    try:
        data = json.loads(js.read_text())
        corners = np.asarray(data["corner_vertices"], dtype=np.int64)
    except (ValueError, KeyError, TypeError):
        return None
    if corners.size == 0 or corners.min() < 0 or corners.max() >= n_vertices:
        return None
    return corners


def _panel_boxes(mesh, args, material):
    """The panel boxes of the input net, fabricated as `hexfem fabricate` does (one code path)."""
    from hexfem.fabrication import fabricate
    from hexfem.fem.boxes import panel_boxes

    fab = fabricate(mesh, panel_thickness=args.thickness, wall_height=args.walls,
                    wall_thickness=args.wall_thickness or args.thickness,
                    panel_material=material, wall_material=material)
    return fab, panel_boxes(fab, wall_plies=args.wall_plies or 2, joint_mass=args.joint_mass,
                            joints=args.joints or "screwed")


def _joint_check(fab, boxes, result, loads) -> dict:
    """The panel boxes' joint check (every bolt and screw), or why it was not run (solid models)."""
    if "quad" not in result.result.cells:
        return {"skipped": "the joint check reads the forces through the connections from a shell solution "
                           f"(--model shell); this analysis ran {result.result.model!r}"}
    from hexfem.fem.jointcheck import check_analysis_joints

    jc = check_analysis_joints(fab, boxes, result, loads)
    g = jc.summary["governing"]
    log.info("joints: utilisation %.3f at vertex %s under %s (governed by the %s)", jc.utilisation, g["vertex"],
             g["combination"], g["governed_by"])
    return jc.summary


def run(args: argparse.Namespace) -> int:
    from hexfem.fem import Structure, parse_support
    from hexfem.fem.analysis import analyze

    out = require_output_dir(args.output, contents="results.json and results.vtu")
    src = Path(args.input)
    mesh = read_mesh(src)
    material = _material(args)
    boxes = fab = None
    if args.walls is None:
        extra = [f for f, v in (("--wall-thickness", args.wall_thickness), ("--wall-plies", args.wall_plies),
                                ("--joint-mass", args.joint_mass), ("--joints", args.joints)) if v is not None]
        if extra:
            raise InputError(f"{extra[0]} needs --walls H (the wall height of the panel boxes)")
        structure = Structure.panels(mesh, thickness=args.thickness, material=material)
    else:
        fab, boxes = _panel_boxes(mesh, args, material)
        structure = boxes.structure
    corners = _known_corners(src, mesh.n_vertices)
    specs = args.supports or [DEFAULT_SUPPORT]
    supports = [parse_support(mesh, s, corners=corners) for s in specs]
    loads, load_set = _load_options(args.load, args.combination)
    if args.buckling < 0:
        raise InputError(f"--buckling {args.buckling} is not allowed; give a number of load factors >= 0")
    probes = _probes(args.probe)
    if args.tol is None and args.mesh_size is None:
        args.tol = DEFAULT_TOL  # accurate by default
    model = args.model or ("auto" if args.tol is not None else "shell")
    if model == "auto" and args.tol is None:
        raise InputError("--model auto needs an accuracy target to choose the model for: give --tol "
                         "or leave out --mesh-size")
    if args.tol is not None and not args.tol < 1:
        raise InputError(f"--tol {args.tol!r} is not allowed; give a relative error below 1 (e.g. 0.01)")
    if args.stress_tol is not None and (args.tol is None or not args.stress_tol < 1):
        raise InputError(f"--stress-tol {args.stress_tol!r} is not allowed; give it with --tol, as a "
                         "relative error below 1 (e.g. 0.05)")
    h = args.mesh_size  # with --tol None: the sequence's default start
    if model == "solid" and args.order not in (1, 2):
        raise InputError(f"--order {args.order} is not allowed; use 1 or 2")
    if model == "solid" and args.tol is not None and args.order != 2:
        raise InputError(f"--order {args.order} is not allowed with --tol; accuracy-targeted solids use order 2")
    log.info("analyze %s: %d faces%s, %s model, %s, %s %.4g m", src, mesh.n_faces,
             f" + {mesh.n_edges} walls {args.walls:g} m" if boxes is not None else "", model,
             f"tol {args.tol:g}" if args.tol is not None else f"h = {h:.4g} m", material.name, args.thickness)
    result = analyze(
        structure, supports, loads, model=model, mesh_size=h, probes=probes,
        span_limit_ratio=args.span_limit, span=args.span, order=args.order, layers=args.layers,
        solver=args.solver,
        tol=args.tol, stress_tol=args.stress_tol, refine=args.refine, max_dofs=args.max_dofs,
        singular_radius=args.singular_radius, load_set=load_set, buckling_modes=args.buckling,
        buckling_limit=args.buckling_min_factor,
    )
    summary = dict(result.summary)
    summary["input"] = str(src)
    if boxes is not None:
        summary["boxes"] = boxes.summary()
        summary["joints"] = _joint_check(fab, boxes, result, loads)
    summary["options"] = {
        "thickness_m": args.thickness, "material": material.to_dict(), "supports": specs,
        "walls_m": args.walls, "wall_thickness_m": args.wall_thickness, "wall_plies": args.wall_plies,
        "joint_mass_kg": args.joint_mass, "joints": args.joints,
        "loads": args.load or ["self-weight"], "model": model, "mesh_size_m": h,
        "order": args.order, "layers": args.layers, "span_limit_ratio": args.span_limit, "span_m": args.span,
        "solver": args.solver, "tol": args.tol, "stress_tol": args.stress_tol, "refine": args.refine,
        "max_dofs": args.max_dofs,
        "singular_radius_m": args.singular_radius,
        "combinations": args.combination, "buckling": args.buckling, "buckling_min_factor": args.buckling_min_factor,
    }
    summary["versions"] = versions()
    with atomic_dir(out) as tmp:
        result.result.write_vtu(tmp / "results.vtu")
        (tmp / "results.json").write_text(json_text(summary, indent=1))
    s = result.summary
    e = s.get("error_estimate")
    if e:
        log.info("accuracy %s: %s; %s at h = %.4g m, %d DOFs", e["verdict"], e["reason"],
                 s["chosen"]["element"], s["chosen"]["mesh_size_m"], s["chosen"]["dofs"])
    else:
        log.info("accuracy: no error estimate was made (one mesh at --mesh-size %g m); leave out "
                 "--mesh-size for an accuracy-targeted analysis", h)
    log.info(
        "%s: %d DOFs, %.4g kg; max deflection %.3g mm (%s span/%g), utilisation %.3f outside the singular "
        "discs, equilibrium %.1e -> %s",
        s["model"], s["dofs"], s["analysed_mass_kg"], 1e3 * s["max_deflection_m"],
        "within" if s["deflection_ok"] else "EXCEEDS",
        s["span_limit_ratio"], s["max_utilisation"], s["equilibrium_error"], out,
    )
    if "buckling" in s:
        b = s["buckling"]
        log.info("buckling: load factor %.4g under %s (limit %g) -> %s", b["governing_factor"], b["combination"],
                 b["limit"], "ok" if b["ok"] else "FAILS")
    return 0
