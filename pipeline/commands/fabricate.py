"""``hexfem fabricate``: fabrication geometry and shop files of a planar net."""

from __future__ import annotations

import argparse
import logging
import time
import warnings

from hexfem.defaults import (EDEV_LIMIT_M, EDGE_DISTANCE_M, HOLE_DIAMETER_M, HOLES_PER_EDGE, JOINT_PROPORTION,
                             JOINT_THICKNESS_M, PANEL_THICKNESS_M, SCREW_DIAMETER_M, SCREWS_PER_WALL,
                             WALL_HEIGHT_M, WALL_THICKNESS_M)
from hexfem.errors import ConvergenceWarning, GeometryWarning
from hexfem.files import atomic_dir
from hexfem.net.io import read_mesh

from ..common import (
    add_input,
    add_options,
    add_output,
    add_quiet,
    json_text,
    nonnegative_int,
    positive_float,
    require_output_dir,
    versions,
)

log = logging.getLogger("hexfem")

#: Dimensions and hole layout: (option, type, default, metavar, help).
_DIMENSIONS = (
    ("--panel-thickness", positive_float, PANEL_THICKNESS_M, "M", "panel thickness in m (default {default:g})"),
    ("--wall-height", positive_float, WALL_HEIGHT_M, "M",
     "wall height h in m; also the length used by e_dev (default {default:g})"),
    ("--wall-thickness", positive_float, WALL_THICKNESS_M, "M",
     "thickness of a wall ply in m (every box its own ply on each side; default {default:g})"),
    ("--joint-thickness", positive_float, JOINT_THICKNESS_M, "M",
     "shell thickness of the printed joints in m (default {default:g})"),
    ("--joint-proportion", positive_float, JOINT_PROPORTION, "F",
     "joint base corners at this fraction of each edge, (0, 0.5] (default {default:g})"),
    ("--joint-depth", positive_float, None, "M",
     "joint depth along the node axis in m (default: the wall height)"),
    ("--hole-diameter", positive_float, HOLE_DIAMETER_M, "M",
     "bolt hole diameter in m, panels and walls (default {default:g})"),
    ("--screw-diameter", positive_float, SCREW_DIAMETER_M, "M",
     "joint screw aperture / wall pilot hole diameter in m (default {default:g})"),
    ("--screws-per-wall", nonnegative_int, SCREWS_PER_WALL, "K",
     "joint screws from each face of a joint into each wall it meets, 1 to 3 (default {default})"),
    ("--edge-distance", positive_float, EDGE_DISTANCE_M, "M",
     "bolt hole distance from the panel edge / wall top in m (default {default:g})"),
    ("--holes-per-edge", nonnegative_int, HOLES_PER_EDGE, "K",
     "bolt holes per edge on every panel and wall (default {default})"),
    ("--edev-limit", positive_float, EDEV_LIMIT_M, "M",
     "limit of the axis gap (the fabrication check) and of the paper's e_dev in m (default {default:g})"),
)


def register(sub: argparse._SubParsersAction) -> None:
    from hexfem.fabrication import AVERAGING, AXES, WALL_NORMALS
    from hexfem.materials import material_names
    from hexfem.net.selection import SELECTOR_HELP

    mats = ", ".join(material_names())
    p = sub.add_parser(
        "fabricate",
        help="panels, walls, joints, holes, axis-gap and e_dev checks and shop files (DXF, STL, "
        "STEP, 3DM, BOM)",
        description="Fabrication geometry of a planar net: panel boxes, each a panel with "
        "thickness and its own wall ply on every side, the plies of neighbouring boxes bolted "
        "face to face on the wall plane of their edge, hanging along the node axes (exact "
        "offset-mesh axes: planar walls meeting on them; or the paper's averaged normals), hollow pyramid joints along the axes with "
        "screw apertures, bolt holes; the axis gap and the paper's deviation error e_dev per "
        "vertex. Writes DIR/fabrication.json, panels.dxf, walls.dxf, walls.obj, joints/*.stl, "
        "assembly.step, bom.json, bom.csv and parts.csv (shop files in mm), walls.obj and "
        "assembly.3dm (Rhino) in m.",
    )
    add_input(p, "planar polygon net (OBJ or any meshio format)")
    add_output(p, directory=True)
    add_options(p, _DIMENSIONS)
    p.add_argument("--axes", choices=AXES, default="offset",
                   help="node axes: offset (exact axes of the offset mesh, planar walls that meet "
                   "their joints) or average (the paper's averaged normals n_avg(a,b,c)) "
                   "(default offset)")
    p.add_argument("--averaging", choices=AVERAGING, default="unit",
                   help="weights of the averaged normals (default unit)")
    p.add_argument("--wall-normal", choices=WALL_NORMALS, default="vertex",
                   help="wall ends along the node axis of each end or the edge normal "
                   "n_avg(a,b) (default vertex)")
    p.add_argument("--planarity-tol", type=positive_float, default=1e-3, metavar="M",
                   help="largest accepted face planarity in m (default 0.001)")
    p.add_argument("--allow-nonplanar", action="store_true",
                   help="warn instead of failing on faces beyond --planarity-tol")
    p.add_argument("--allow-unconverged", action="store_true",
                   help="warn instead of stopping (exit 1) when the boundary node axes do not converge")
    p.add_argument("--panel-material", default="plywood", metavar="NAME", help=f"{mats} (default plywood)")
    p.add_argument("--wall-material", default="plywood", metavar="NAME", help="(default plywood)")
    p.add_argument("--joint-material", default="petg", metavar="NAME", help="(default petg)")
    p.add_argument("--no-dxf", action="store_true", help="skip the DXF cut sheets")
    p.add_argument("--no-stl", action="store_true", help="skip the joint STL files")
    p.add_argument("--no-step", action="store_true", help="skip the STEP assembly")
    p.add_argument("--no-3dm", action="store_true", help="skip the Rhino assembly (assembly.3dm)")
    p.add_argument("--supports", default="none", metavar="SEL",
                   help=f"support points drawn in assembly.3dm: {SELECTOR_HELP} (default none)")
    p.add_argument("--step-holes", action="store_true",
                   help="cut the holes and joint apertures into the STEP too (about twice the time and "
                   "size; the DXF and STL files always have them)")
    p.add_argument("--edev-fail-exit", action="store_true",
                   help="exit with status 3 when the fabrication check fails: an axis gap above "
                   "--edev-limit (files are written)")
    add_quiet(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hexfem.fabrication import fabricate
    from hexfem.fabrication.shopfiles import write_shop_files
    from hexfem.net.selection import check_selector, select_vertices

    check_selector(args.supports, "--supports")
    out = require_output_dir(args.output)
    t0 = time.perf_counter()
    mesh = read_mesh(args.input)
    support_ids = select_vertices(mesh, args.supports)
    supports = {args.supports: support_ids} if support_ids.size else None
    caught: list[str] = []
    with warnings.catch_warnings(record=True) as wlist:
        warnings.simplefilter("always", GeometryWarning)
        warnings.simplefilter("always", ConvergenceWarning)
        fab = fabricate(
            mesh,
            panel_thickness=args.panel_thickness,
            wall_height=args.wall_height,
            wall_thickness=args.wall_thickness,
            joint_thickness=args.joint_thickness,
            joint_proportion=args.joint_proportion,
            joint_depth=args.joint_depth,
            hole_diameter=args.hole_diameter,
            screw_diameter=args.screw_diameter,
            screws_per_wall=args.screws_per_wall,
            edge_distance=args.edge_distance,
            holes_per_edge=args.holes_per_edge,
            edev_limit=args.edev_limit,
            axes=args.axes,
            averaging=args.averaging,
            wall_normal=args.wall_normal,
            planarity_tol=args.planarity_tol,
            on_nonplanar="warn" if args.allow_nonplanar else "error",
            on_unconverged="warn" if args.allow_unconverged else "error",
            panel_material=args.panel_material,
            wall_material=args.wall_material,
            joint_material=args.joint_material,
        )
    for w in wlist:
        caught.append(str(w.message))
        log.warning("%s", w.message)
    t_fab = time.perf_counter() - t0
    summary = fab.summary()
    with atomic_dir(out) as tmp:
        shop = write_shop_files(fab, tmp, dxf=not args.no_dxf, stl=not args.no_stl, step=not args.no_step,
                                rhino=not args.no_3dm, step_holes=args.step_holes, supports=supports)
        summary["files"] = shop["files"] + ["fabrication.json"]
        if "joint_checks" in shop:
            checks = shop["joint_checks"]
            summary["joint_stl_watertight"] = all(c["watertight"] for c in checks)
            summary["joint_stl_volume_m3"] = [c["volume"] for c in checks]
        if "joint_volumes_m3" in shop:
            summary["joint_occ_volume_m3"] = shop["joint_volumes_m3"]
        summary["input"] = str(args.input)
        summary["warnings"] = caught
        summary["timings_s"] = dict(summary["timings_s"], fabricate_s=t_fab, **shop["timings_s"],
                                    total_s=time.perf_counter() - t0)
        summary["versions"] = versions()
        (tmp / "fabrication.json").write_text(json_text(summary, indent=1))
    log.info(
        "fabricate: %d panels, %d wall plies on %d edges, %d joints, %.1f kg on %s axes; axis gap max %.2g mm "
        "(limit %.2f mm): %s; wall non-planarity max %.2g mm; the paper's e_dev max %.2f mm; written to %s",
        fab.parts.panels.count, fab.parts.plies.count, fab.parts.walls.count, fab.parts.joints.count,
        summary["total_mass_kg"],
        fab.axes.method, fab.axis_gap_max * 1e3, fab.edev_limit * 1e3, "pass" if fab.axis_pass else "FAIL",
        summary["wall_planarity_max_m"] * 1e3, fab.e_dev_max * 1e3, out,
    )
    if not fab.axis_pass:
        log.warning(
            "the walls miss their joints: axis gap %.2f mm at vertex %d exceeds the limit %.2f mm",
            fab.axis_gap_max * 1e3, fab.axis_gap_worst_vertex, fab.edev_limit * 1e3,
        )
        if args.edev_fail_exit:
            return 3
    return 0
