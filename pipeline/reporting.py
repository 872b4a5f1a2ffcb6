"""From a pipeline run to the report: figures, checks, tables and provenance."""

from __future__ import annotations


import datetime as _dt
import json
import logging
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from hexfem.report.render import View, render_field, render_mesh
from hexfem.report.document import Check, Figure, ReportContent, Section, write_report
from hexfem.report.numbers import format_number as fmt

from hexfem.fem.design import SCREEN_SHIFT
from hexfem.fem.jointcheck import JointCheck

from .common import versions
from .reporting_joints import box_joint_checks, box_joint_metrics, box_joint_section
from .runner import Run
from .scene import Scene

__all__ = ["build_report", "Report", "report_timings", "mass_rows", "run_checks", "run_metrics"]

log = logging.getLogger("hexfem")


def _scene_unit(doc: str, value) -> str:
    """The unit of a scene parameter, read from its documentation ('... in m', 'in N/m'):
    '-' for other numbers (ratios, counts, tolerances), '' for words, switches and lists."""
    import re

    m = re.search(r"\bin (m|N/m|Pa|kg|kg/m²|kg/m2|s)\b", doc)
    if m:
        return m.group(1)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return "-"
    return ""


def _scene_section(scene: Scene, run: Run, out: Path, view_size) -> Section:
    """The scene's parameters, a table per TOML section with each value's unit and meaning."""
    from dataclasses import fields

    tables = []
    for sec in fields(scene):
        part = getattr(scene, sec.name)
        if not hasattr(part, "__dataclass_fields__"):
            continue
        rows = []
        for f in fields(part):
            value, doc = getattr(part, f.name), f.metadata.get("doc", "")
            rows.append((f.name, fmt(value), _scene_unit(doc, value), doc))
        tables.append((f"[{sec.name}]", ("parameter", "value", "unit", "meaning"), tuple(rows)))
    return Section("Scene parameters", text=scene.description, tables=tuple(tables))


def _grid_section(run: Run, out: Path, view_size) -> Section:
    net = run.outputs["grid"]
    mesh = net.mesh
    fig = "fig_grid_plan.png"
    render_mesh(mesh, out / fig, title=f"Hexagon net, n = {net.n}", view=View("plan", view_size),
                points=mesh.vertices[np.unique(net.corner_vertices)])
    rows = (
        ("subdivision n", fmt(net.n)),
        ("triangle side", f"{fmt(net.side)} m"),
        ("hexagon edge", f"{fmt(net.side / net.n)} m"),
        ("hexagons", fmt(mesh.n_faces)),
        ("vertices / edges", f"{fmt(mesh.n_vertices)} / {fmt(mesh.n_edges)}"),
        ("Euler characteristic", fmt(mesh.euler_characteristic)),
        ("hexagon graph edges", fmt(len(mesh.face_adjacency))),
    )
    return Section("Hexagon net", rows=rows, figures=(Figure(fig, "The net in plan; red: corner vertices"),))


def _formfind_section(run: Run, out: Path, view_size) -> Section:
    ff = run.outputs["formfind"]
    s = ff.summary()
    mesh = ff.mesh
    figs = []
    for kind in ("perspective", "elevation"):
        name = f"fig_formfind_{kind}.png"
        render_mesh(mesh, out / name, scalars=mesh.vertices[:, 2], label="height z [m]",
                    title="Form-found net", view=View(kind, view_size),
                    points=mesh.vertices[ff.supports])
        figs.append(Figure(name, f"Form-found compression net ({kind}); red: supports"))
    counts = ", ".join(f"{k} {v}" for k, v in s["spring_counts"].items())
    rows = (
        ("method", s["method"]),
        ("springs", counts),
        ("particles / supports", f"{s['n_particles']} / {s['n_supports']}"),
        ("rise (target)", f"{fmt(s['max_height_m'])} m ({fmt(s['rise_target_m'])} m)"),
        ("stiffness scale [-]", fmt(s["stiffness_scale"])),
        ("total mass / weight", f"{fmt(s['total_mass_kg'])} kg / {fmt(s['total_weight_n'])} N"),
        ("residual |R| / W [-]", fmt(s["residual_rel"])),
        ("iterations (all solves)", f"{s['iterations']} ({s['iterations_total']})"),
        ("reactions balance the weight: relative error [-]", fmt(s["equilibrium_error_rel"])),
        ("stable hanging equilibrium", fmt(s["stable"])),
        ("time", f"{fmt(s['time_s'])} s"),
    )
    return Section("Form finding", rows=rows, figures=tuple(figs),
                   text="Particle-spring net hung from its supports under its lumped self-weight, "
                   "relaxed to static equilibrium and inverted into a compression form.")


def _planarize_section(run: Run, out: Path, view_size) -> Section:
    pl = run.outputs["planarize"]
    before = run.outputs["formfind"].mesh
    _, rel_before = before.face_planarity()
    figs = []
    top = float(max(rel_before.max(), 1e-12))
    for name, mesh, values, what in (
        ("fig_planarity_before.png", before, rel_before, "before"),
        ("fig_planarity_after.png", pl.mesh, pl.planarity, "after"),
    ):
        render_mesh(mesh, out / name, scalars=values, label="planarity / mean edge",
                    title=f"Panel planarity {what} planarization", view=View("plan", view_size),
                    clim=(0.0, top))
        figs.append(Figure(name, f"Per-panel planarity {what} planarization (largest corner "
                           "distance to the panel's least-squares plane / mean edge), same scale"))
    shape = pl.shape
    nonconvex = int(np.sum(shape.nonconvex))
    bowties = int(np.sum(shape.self_intersecting))
    h = _mean_edge(pl)
    render_mesh(pl.mesh, out / "fig_closeness.png", scalars=pl.closeness_m / h,
                label="move / mean edge", title="How far planarization moved each vertex",
                view=View("plan", view_size), points=pl.mesh.vertices[pl.fixed])
    figs.append(Figure("fig_closeness.png", "|q - p| per vertex over the mean edge: how far the "
                       "planar panels lie from the form-found net; red: fixed vertices"))
    # 0 convex, 1 non-convex (a reflex corner), 2 self-intersecting
    kind = np.where(shape.self_intersecting, 2.0, np.where(shape.nonconvex, 1.0, 0.0))
    render_mesh(pl.mesh, out / "fig_convexity.png", scalars=kind, label="0 convex, 1 non-convex, 2 bow-tie",
                title=f"Panel shapes: {nonconvex} non-convex, {bowties} bow-ties", view=View("plan", view_size),
                clim=(0.0, 2.0), cmap="coolwarm")
    figs.append(Figure("fig_convexity.png", "Planarized panels by shape in their own plane: convex, "
                       "non-convex (a reflex corner: fabricable, but a notch in the panel) or "
                       "self-intersecting; the fairness weight of [planarize] is the lever"))
    rows = (
        ("panels", fmt(pl.mesh.n_faces)),
        ("planarity before: max / mean [-] (of the mean edge)", f"{fmt(rel_before.max())} / {fmt(rel_before.mean())}"),
        ("planarity after: max / mean [-] (of the mean edge)", f"{fmt(pl.planarity.max())} / {fmt(pl.planarity.mean())}"),
        ("planarity after: max [m]", fmt(pl.planarity_m.max())),
        ("closeness |q - p|: max / mean", f"{fmt(pl.closeness_m.max())} m / {fmt(pl.closeness_m.mean())} m"),
        ("closeness / mean edge: max / mean", f"{fmt(100 * pl.closeness_max_m / _mean_edge(pl))} % / "
         f"{fmt(100 * pl.closeness_mean_m / _mean_edge(pl))} % of {fmt(_mean_edge(pl))} m"),
        ("fixed vertices", fmt(len(pl.fixed))),
        ("iterations (warm start)", f"{pl.iterations} ({pl.warm_start_iterations})"),
        ("non-convex panels / bow-ties", f"{nonconvex} / {bowties}"),
        ("time", f"{fmt(sum(pl.timings.values()))} s" if pl.timings else "-"),
    )
    return Section("Planarization", rows=rows, figures=tuple(figs),
                   text="Constrained least squares (Poranne et al. 2013): the vertices move as "
                   "little as possible while every panel's corners lie on one plane.")


#: What the report's fabrication/ folder holds besides the shop files: the fabricate stage
#: key and what write_shop_files returned for it.
SHOP_MANIFEST = "manifest.json"


def _support_vertices(run: Run) -> dict[str, np.ndarray]:
    """The net vertices each of the analysis's supports holds (none without an analysis)."""
    an = run.outputs.get("fem")
    if an is None or "planarize" not in run.outputs:
        return {}
    from hexfem.fem import parse_support

    mesh = run.outputs["planarize"].mesh
    corners = run.outputs["grid"].corner_vertices if "grid" in run.outputs else None
    lo, hi = mesh.bounding_box
    tol = 1e-6 * (float(np.max(hi - lo)) or 1.0)
    out = {}
    for s in an.summary["supports"]:
        support = parse_support(mesh, s["label"], corners=corners)
        out[s["label"]] = np.flatnonzero(support.node_mask(mesh.vertices, tol=tol))
    return out


def _part_utilisation(run: Run) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Largest utilisation on every panel and every wall (None where not analysed): over the
    part's cells (the FEM cells' part is the structure's face) and their nodes, so that the
    largest over the parts is the analysis's. With load combinations, the envelope of the ULS
    combinations' design utilisation at the nodes (singular points included: the 3dm shows
    where a part is loaded, the report's check takes the converging value outside the
    singular discs). Walls: when the analysis is of the panel boxes (their faces follow the
    panels, in :func:`hexfem.fem.boxes.wall_face_edges` order)."""
    an, fab = run.outputs.get("fem"), run.outputs.get("fabricate")
    if an is None or fab is None:
        return None, None
    res = an.result
    cd = res.cell_data
    if "part" not in cd or "utilisation" not in cd:
        return None, None
    part = np.asarray(cd["part"], dtype=np.int64)
    cell = np.asarray(cd["utilisation"], float)
    n = fab.parts.panels.count
    if part.size == 0 or part.size != cell.size or part.min() < 0:
        return None, None
    uls = [name for name, c in an.summary.get("combinations", {}).items() if "check" in c]
    fields = [res.point_data[f"utilisation:{name}"] for name in uls
              if f"utilisation:{name}" in res.point_data]
    nodal = np.max(fields, axis=0) if fields else res.point_data.get("utilisation")
    if fields:
        cell = np.zeros_like(cell)
    if nodal is not None:
        at_nodes = np.concatenate([np.asarray(nodal)[np.asarray(b)].max(axis=1) for b in res.cells.values()])
        if at_nodes.size == cell.size:
            cell = np.maximum(cell, at_nodes)
    per_face = np.zeros(int(part.max()) + 1)
    np.maximum.at(per_face, part, cell)
    panels = np.zeros(n)
    panels[: min(n, per_face.size)] = per_face[:n]
    walls = None
    if "boxes" in an.summary:
        from hexfem.fem.boxes import wall_face_edges

        edge = wall_face_edges(fab.parts.walls)
        if per_face.size <= n + edge.size:
            faces = np.zeros(edge.size)
            faces[: per_face.size - n] = per_face[n:]
            walls = np.zeros(fab.parts.walls.count)
            np.maximum.at(walls, edge, faces)
    return panels, walls


def shop_files(run: Run, shop: Path) -> dict:
    """The shop files of the run's fabrication in ``shop``, written only when they changed.

    They are reused when the fabricate stage came from the cache and ``shop``'s manifest
    names its key, the analysis's key and supports (``assembly.3dm`` carries the panels'
    utilisation and the support points) and hexfem's version with every file present
    (writing the STEP and the STL prints takes seconds: 2 s on the pavilion, 14 s at
    n = 30); otherwise rewritten.
    """
    return start_shop_files(run, shop).result()


def start_shop_files(run: Run, shop: Path):
    """:func:`shop_files` started in a forked child (:mod:`pipeline.background`) when they must be
    written, so that the figures and the document are made meanwhile; ``.result()`` is its dict."""
    from .background import done, start

    old = _unchanged_shop_files(run, shop)
    return done(old) if old is not None else start(_write_shop_files, run, shop)


def _shop_stamp(run: Run, supports: dict) -> dict:
    import hexfem

    return {"fabricate_key": run.keys.get("fabricate", ""), "fem_key": run.keys.get("fem", ""),
            "supports": {k: v.tolist() for k, v in supports.items()}, "hexfem": hexfem.__version__}


def _unchanged_shop_files(run: Run, shop: Path) -> dict | None:
    """The manifest of ``shop`` when its files are this run's (see :func:`shop_files`), else None."""
    stamp = _shop_stamp(run, _support_vertices(run))
    manifest = shop / SHOP_MANIFEST
    if run.cached.get("fabricate") and manifest.is_file():
        try:
            old = json.loads(manifest.read_text())
            if all(old.get(k) == v for k, v in stamp.items()) and all((shop / f).is_file() for f in old["files"]):
                log.info("report: shop files unchanged (fabricate %s)", stamp["fabricate_key"])
                return old
        except (ValueError, KeyError, TypeError):
            pass  # unreadable manifest: write the files again
    return None


#: The stage after which the shop files have every input (the fabrication, the analysis's
#: supports and utilisation): :func:`start_report_steps` starts them then.
SHOP_FILES_AFTER = "fem"


def start_report_steps(stage: str, run: Run, out: Path, scene: Scene) -> None:
    """Start the report steps whose inputs are done when ``stage`` is (``run_stages(after=...)``):
    the shop files and the 3-D outputs, each in a forked child while the later stages and the
    figures are made."""
    if stage == SHOP_FILES_AFTER and "fabricate" in run.outputs and "shop files" not in run.started:
        run.started["shop files"] = start_shop_files(run, out / "fabrication")
    if stage == OUTPUTS_3D_AFTER and "3-D outputs" not in run.started:
        run.started["3-D outputs"] = start_outputs_3d(scene, run, out)


#: The stage after which the 3-D outputs (results.vtu of the analysis, viewer.html of the
#: fabrication and the analysis) have every input: :func:`start_report_steps` starts them then.
OUTPUTS_3D_AFTER = "fem"
VTU = "results.vtu"


def start_outputs_3d(scene: Scene, run: Run, out: Path):
    """:func:`write_outputs_3d` in a forked child (:mod:`pipeline.background`), beside the later
    stages and the figures (2.4 s CPU on the default pavilion: zlib, base64); ``.result()`` is its dict."""
    from .background import start

    return start(write_outputs_3d, scene, run, out)


def write_outputs_3d(scene: Scene, run: Run, out: Path) -> dict:
    """``results.vtu`` (every field of the analysis, for ParaView) and ``viewer.html`` in ``out``:
    {'vtu': path or None, 'viewer': :func:`write_run_viewer`'s dict or None}."""
    vtu = None
    if run.outputs.get("fem") is not None:
        vtu = out / VTU
        run.outputs["fem"].result.write_vtu(vtu)
    return {"vtu": vtu, "viewer": write_run_viewer(scene, run, out)}


def _write_shop_files(run: Run, shop: Path) -> dict:
    from hexfem.files import write_json
    from hexfem.fabrication.shopfiles import write_shop_files

    supports = _support_vertices(run)
    stamp = _shop_stamp(run, supports)
    manifest = shop / SHOP_MANIFEST
    shop.mkdir(exist_ok=True)
    panels, walls = _part_utilisation(run)
    written = write_shop_files(run.outputs["fabricate"], shop, supports=supports, utilisation=panels,
                               wall_utilisation=walls)
    write_json(manifest, stamp | written)
    return written


def _with_shop_files(sections: list[Section], files: dict) -> list[Section]:
    """The Fabrication section with the row of the shop files written (their kinds)."""
    row = ("shop files", ", ".join(sorted({Path(f).suffix for f in files.get("files", [])})))
    return [replace(s, rows=tuple(s.rows) + (row,)) if s.title == "Fabrication" else s for s in sections]


def _fabricate_section(run: Run, out: Path, view_size) -> Section:
    from hexfem.fabrication import bill_of_materials

    fab = run.outputs["fabricate"]
    figs = []
    name = "fig_edev.png"
    e_dev = np.nan_to_num(fab.e_dev) * 1e3
    render_mesh(fab.mesh, out / name, scalars=e_dev, label="e_dev [mm]", title="The paper's wall deviation e_dev",
                view=View("perspective", view_size), cmap="magma_r")
    figs.append(Figure(name, f"The paper's deviation e_dev per vertex: what walls on averaged normals would "
                             f"miss their joints by (limit {fmt(fab.edev_limit * 1e3)} mm)"))
    if fab.axes.method == "offset":
        name = "fig_axes.png"
        angle = np.degrees(np.nan_to_num(fab.axes.angle_to_average))
        render_mesh(fab.mesh, out / name, scalars=angle, label="angle [deg]", title="Node axes against n_avg(a,b,c)",
                    view=View("perspective", view_size), cmap="viridis")
        figs.append(Figure(name, "Angle between each exact node axis and the averaged vertex normal"))
    bom = bill_of_materials(fab)
    parts = tuple((r["part"], fmt(r["count"]), r["material"], fmt(r["thickness_m"] * 1e3),
                   fmt(r["area_m2"]), fmt(r["volume_m3"]), fmt(r["mass_kg"]), fmt(r["holes"]))
                  for r in bom["parts"])
    walls = fab.parts.walls
    ax = fab.axes.summary()
    solve = ax["boundary_solve"]
    kinds = ", ".join(f"{v} {k}" for k, v in ax["kinds"].items() if v)
    rows = (
        ("node axes", f"{fab.axes.method} ({kinds})"),
        ("axis gap max (walls to their joint axes)", f"{fmt(fab.axis_gap_max * 1e3)} mm at vertex "
                                                     f"{fab.axis_gap_worst_vertex}"),
        ("wall non-planarity max", f"{fmt(walls.planarity.max() * 1e3)} mm"),
        ("the paper's e_dev max", f"{fmt(fab.e_dev_max * 1e3)} mm at vertex {fab.worst_vertex}"),
        ("limit (axis gap; e_dev in the paper)", f"{fmt(fab.edev_limit * 1e3)} mm"),
        ("axes against the averaged normals", f"up to {fmt(ax['angle_to_average_max_deg'])}°"),
        ("boundary axes solve", f"{solve['unknowns']} unknowns, {solve['conditions']} walls, "
                                f"{solve['iterations']} iterations, residual {fmt(solve['residual'])}"
                                + ("" if solve["converged"] else ", NOT converged")),
        ("wall height / thickness", f"{fmt(walls.height)} m / {fmt(walls.thickness)} m"),
        ("total mass", f"{fmt(bom['total_mass_kg'])} kg"),
        ("joint cups inside the wall plies (a finding: another node shape needed)",
         f"{fab.cup_overlap.get('count', 0)} of {fab.parts.joints.count} joints, strips along the folds of median "
         f"{fmt(fab.cup_overlap.get('median_m', 0.0) * 1e3)} mm, widest {fmt(fab.cup_overlap.get('max_m', 0.0) * 1e3)} mm"),
        ("panel screws in their plies / plies without one",
         f"{int(np.sum(np.asarray(fab.panel_screws.get('margin_m', [])) >= 0))} of {fab.parts.panels.holes.count} / "
         f"{len(fab.panel_screws.get('unscrewed_plies', []))} of {fab.parts.plies.count}"),
        ("wall bolts / panel screws / joint screws",
         f"{bom['hardware']['wall_bolts']} / {bom['hardware']['panel_screws']} / {bom['hardware']['screws']}"),
    )  # + the shop files' row, when they are written (build_report: _with_shop_files)
    table = ("bill of materials", ("part", "count", "material", "thickness [mm]", "area [m²]",
                                   "volume [m³]", "mass [kg]", "holes"), parts)
    construction = (
        "the exact node axes of the offset mesh (Pottmann et al. 2007: torsion-free support "
        "structures), so that every wall is planar and the walls at a vertex meet on its axis"
        if fab.axes.method == "offset" else
        "the averaged vertex normals n_avg(a,b,c), as in the paper (walls may twist)")
    return Section("Fabrication", rows=rows, tables=(table,), figures=tuple(figs),
                   text="Panels with thickness, one wall per edge hung along " + construction + ", "
                   "pyramid joints along the axes, bolt and screw holes. The paper's e_dev compares "
                   "the 2-face and 3-face averaged normals: what walls on averaged normals would miss "
                   "their joints by. Cut sheets (DXF), the walls' mid-planes (walls.obj), joint prints "
                   "(STL), the assembly (STEP, and assembly.3dm for Rhino) and the bill of materials "
                   "are in fabrication/.")


def mass_rows(run: Run) -> list[dict]:
    """Every mass the report names, reconciled: what each counts and how they relate.

    Rows (dicts with 'item', 'mass_kg', 'counts'): the bill of materials by part kind and its
    total, the analysed structure (the panel boxes carry the bill; the panels alone the
    panels' mass), the panels-alone comparison when it ran, and the particle masses of form
    finding (the panels' areal density on the flat net, before the form rises). Without a
    fabrication (no bill) only the analysed and form-finding rows.
    """
    o = run.outputs
    rows = []
    if "fabricate" in o:
        from hexfem.fabrication import bill_of_materials

        bom = bill_of_materials(o["fabricate"])
        what = {"panel": "panels, outline area x thickness, net of the bolt holes",
                "wall": "walls, one per edge, net of the bolt holes",
                "joint": "printed joints, solid volume net of the screw apertures"}
        for r in bom["parts"]:
            rows.append({"item": f"bill: {r['part']}s ({r['count']})", "mass_kg": r["mass_kg"],
                         "counts": f"{what[r['part']]}; {fmt(r['volume_m3'])} m³ x "
                                   f"{fmt(r['density_kg_m3'])} kg/m³ ({r['material']})"})
        rows.append({"item": "bill of materials: total", "mass_kg": bom["total_mass_kg"],
                     "counts": "panels + walls + joints"})
    if "fem" in o:
        s = o["fem"].summary
        boxes = s.get("boxes")
        if boxes is not None:
            m = boxes["masses_kg"]
            rows.append({"item": "analysed: the panel boxes", "mass_kg": s["analysed_mass_kg"],
                         "counts": f"panels {fmt(m['panels'])} + walls {fmt(m['walls'])} + joints "
                                   f"{fmt(m['joints'])} kg: the bill, the holes' volume smeared over "
                                   "their parts and the joints' mass along their axes"
                                   + ("" if abs(m["analysed"] - m["bill"]) <= 1e-9 * m["bill"] else
                                      "; with one ply per edge (analysis.wall_plies = 1), less the second ply of every interior edge")})
        else:
            rows.append({"item": "analysed: the panels alone", "mass_kg": s["analysed_mass_kg"],
                         "counts": "the panels as plates of their thickness (analysis.walls = false: "
                                   "no walls, no joints, holes not deducted)"})
    if o.get("panels") is not None:
        rows.append({"item": "analysed: the panels alone (comparison)", "mass_kg":
                     o["panels"].summary["analysed_mass_kg"],
                     "counts": "the net's faces as plates of the panel thickness, holes not deducted: "
                               "the comparison without walls and joints"})
    if "formfind" in o:
        ff = o["formfind"]
        fs = ff.summary()
        rows.append({"item": "form finding: particle masses", "mass_kg": fs["total_mass_kg"],
                     "counts": "the panels' mass per area on the flat net, before the form rises "
                               "(sets the hanging form's shape only; walls and joints are not in it)"})
    return rows


def _mass_section(run: Run, out: Path, view_size) -> Section | None:
    """The masses of the report in one table: the bill, the analysed structure, form finding."""
    rows = mass_rows(run)
    if not rows:
        return None
    table = ("masses", ("item", "mass [kg]", "what it counts"),
             tuple((r["item"], fmt(r["mass_kg"]), r["counts"]) for r in rows))
    text = ("The bill of materials is what is built: panels + walls + joints. The panel boxes are analysed "
            "with exactly that mass (self-weight = mass x g); the panels alone, where analysed, carry only "
            "the panels, their bolt holes not deducted (a little above the bill's panels). Form finding "
            "hangs the flat net under the panels' areal density: the flat net is smaller than the "
            "curved one and has no walls or joints, so its mass is below the bill's panels; it shapes "
            "the form and is no load of the checks.")
    return Section("Masses", text=text, tables=(table,))


def _structure_figure(run: Run, out: Path, view_size) -> Figure:
    """The analysed structure in elevation on its ground, coloured by height, with its span
    and rise in the caption: the summary's first picture."""
    res = run.outputs["fem"].result
    name = "fig_structure.png"
    pts = res.points
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    render_field(pts, res.cells, out / name, scalars=(pts[:, 2] - lo[2]), label="height above the feet [m]",
                 title="The structure", view=View("perspective", view_size), cmap="viridis",
                 supports=pts[np.abs(res.reactions).sum(axis=1) > 0])
    return Figure(name, f"The analysed structure on its ground (grey band), coloured by height: "
                  f"{fmt(hi[0] - lo[0])} m x {fmt(hi[1] - lo[1])} m in plan, {fmt(hi[2] - lo[2])} m high; "
                  "black cones: supports; the bar: the scale")


def _fem_section(run: Run, out: Path, view_size) -> Section:
    an = run.outputs["fem"]
    res, s = an.result, an.summary
    supported = np.abs(res.reactions).sum(axis=1) > 0
    figs = []
    pd = res.point_data
    d_name = s.get("deflection_combination")
    disp = pd.get(f"displacement:{d_name}", res.displacement) if d_name else res.displacement
    d_title = f"Deformed shape, {d_name}" if d_name else "Deformed shape"
    plots = [("fig_fem_displacement.png", np.linalg.norm(disp, axis=1) * 1e3, "displacement [mm]", d_title,
              "perspective", disp, None)]
    for key, label in (("von_mises_top_pa", "top"), ("von_mises_bottom_pa", "bottom"), ("von_mises_pa", "")):
        if key in pd:
            plots.append((f"fig_fem_{key}.png", pd[key] / 1e6, "von Mises [MPa]",
                          f"von Mises stress {label}, {s['analysed_load']}".strip(), "perspective", None, None))
    chk = s["stress_check"]
    u_name = chk.get("combination")
    util = pd.get(f"utilisation:{u_name}", pd.get("utilisation")) if u_name else pd.get("utilisation")
    if util is not None:
        # coloured up to the checked value: the singular peaks (not checked) saturate
        plots.append(("fig_fem_utilisation.png", util, "utilisation",
                      f"Design utilisation{', ' + u_name if u_name else ''}", "plan", None,
                      (0.0, max(float(chk["utilisation"]), 1e-12))))
    boxes = s.get("boxes")
    if boxes is not None:
        # the walls hang under the panels: seen from below, coloured by the larger face stress
        from hexfem.fem.adapt import von_mises_nodal

        plots.append(("fig_fem_von_mises_below.png", von_mises_nodal(res) / 1e6, "von Mises [MPa]",
                      "von Mises stress, panels and walls seen from below", "below", None,
                      (0.0, _stress_outside(s) / 1e6) if s.get("error_estimate") else None))
    # the resultant of the applied load, drawn at the structure's centroid
    load_arrow = np.concatenate([res.points.mean(axis=0), res.applied])[None, :]
    from hexfem.report.render import deformation_scale

    size = float(np.linalg.norm(np.ptp(res.points, axis=0)))
    figs.append(_structure_figure(run, out, view_size))
    for name, values, label, title, kind, warp, clim in plots:
        scale = deformation_scale(warp, size) if warp is not None else None
        render_field(res.points, res.cells, out / name, scalars=values, label=label, displacement=warp, title=title,
                     view=View(kind, view_size), supports=res.points[supported], loads=load_arrow, clim=clim,
                     scale=scale)
        note = (f"; colours up to the checked utilisation {fmt(chk['utilisation'])} (outside discs of "
                f"{fmt(chk['excluded_radius_m'] * 1e3)} mm around the singular points); the peak inside them "
                f"({fmt(s['peak_utilisation_singular'])}) saturates" if clim else "")
        if warp is not None:
            note += (f"; left the undeformed shape, right the deformed one with its displacements magnified "
                     f"{fmt(scale)} times (largest {fmt(float(np.max(np.linalg.norm(warp, axis=1))) * 1e3)} mm)")
        figs.append(Figure(name, f"{title}; black cones: supports; red arrow: resultant of the analysed "
                           f"load ({fmt(float(np.linalg.norm(res.applied)))} N); grey band: the ground; "
                           f"the bar: the scale{note}"))
    t = s["time_s"]
    comp = chk.get("components", {})
    structure_row = ("structure", "the panels alone (analysis.walls = false)") if boxes is None else (
        "structure", f"panel boxes: {boxes['panels']} panels, {boxes['walls']} walls "
        f"({fmt(1e3 * min(boxes['wall_thickness_m']))}"
        + (f" / {fmt(1e3 * max(boxes['wall_thickness_m']))}" if len(boxes["wall_thickness_m"]) > 1 else "")
        + f" mm; {boxes['walls_split']} twisted walls as two triangles), {boxes['joints']} joints")
    mass_rows = () if boxes is None else (
        ("analysed mass / bill of materials",
         f"{fmt(s['analysed_mass_kg'])} kg / {fmt(boxes['masses_kg']['bill'])} kg (panels "
         f"{fmt(boxes['masses_kg']['panels'])}, walls {fmt(boxes['masses_kg']['walls'])}, joints "
         f"{fmt(boxes['masses_kg']['joints'])} kg)"),)
    rows = [
        ("model", s["model"]),
        structure_row,
        *mass_rows,
        ("elements / DOFs", f"{fmt(s['elements'])} / {fmt(s['dofs'])}"),
        ("mesh size", f"{fmt(s['mesh_size_m'])} m"),
        ("analysed load (the mesh is graded for it)", s["analysed_load"]),
        ("self-weight", f"{fmt(s['structure']['self_weight_n'])} N ({fmt(s['structure']['mass_kg'])} kg)"),
        ("max displacement" + (f" ({d_name})" if d_name else ""), f"{fmt(s['max_deflection_m'] * 1e3)} mm"),
        ("deflection limit", f"span {fmt(s['span_m'])} m / {fmt(s['span_limit_ratio'])} = {fmt(s['deflection_limit_m'] * 1e3)} mm"),
        ("design utilisation" + (f" ({u_name})" if u_name else "") + ", outside the singular discs [-]",
         fmt(chk["utilisation"])),
    ]
    rows += [(f"  of which {_COMPONENT_NAMES[k]} [-]", fmt(v)) for k, v in comp.items()]
    rows += [
        ("singular peak utilisation (inside the discs; not checked, grows with refinement) [-]", fmt(s["peak_utilisation_singular"])),
        ("max von Mises, whole field (" + s["analysed_load"] + ")", f"{fmt(s['max_von_mises_pa'] / 1e6)} MPa"),
        ("reactions (sum)", ", ".join(fmt(v) for v in s["reaction_total_n"]) + " N"),
        ("applied load (sum)", ", ".join(fmt(v) for v in s["total_load_n"]) + " N"),
        ("equilibrium error (relative) [-]", fmt(s["equilibrium_error"])),
        ("solver", str(s["solver"].get("name", s["solver"]))),
        ("time (mesh / assemble / solve)", " / ".join(f"{t.get(k, 0.0):.2f}" for k in ("mesh", "assemble", "solve")) + " s"),
    ]
    vtu = VTU  # written beside the report (write_outputs_3d)
    extra = (" Every combination's displacement and utilisation ('displacement:NAME', 'utilisation:NAME') and the "
             "governing buckling modes ('buckling_mode_K:NAME') are fields of it." if "combinations" in s else "")
    boxes_text = (" " + boxes["modelled"] + " " + boxes["not_modelled"]) if boxes is not None else ""
    tables = ()
    kinds = s.get("by_part_kind") or {}
    if kinds:
        outside = any("max_von_mises_outside_discs_pa" in k for k in kinds.values())
        header = ("part kind", "elements", "max displacement [mm]", "max von Mises [MPa]") + (
            ("max von Mises clear of the discs [MPa]",) if outside else ()) + ("max utilisation [-]",)
        krows = tuple(
            (name, fmt(k["elements"]), fmt(k["max_displacement_m"] * 1e3), fmt(k["max_von_mises_pa"] / 1e6))
            + ((fmt(k["max_von_mises_outside_discs_pa"] / 1e6) if k.get("max_von_mises_outside_discs_pa") is not None
                else "-",) if outside else ())
            + (fmt(k["max_utilisation"]),)
            for name, k in kinds.items())
        tables = (("stresses by part kind (largest over the kind's elements; utilisation = von Mises / design "
                   "strength)", header, krows),)
    return Section("Structural check (FEM)", rows=tuple(rows), figures=tuple(figs), tables=tables,
                   text=f"Linear elastic analysis under {', '.join(s2['label'] for s2 in s['supports'])} supports; "
                   f"fields in {vtu} for ParaView (cell field part_kind: 0 panel, 1 wall).{extra}{boxes_text} The stress check takes the largest design utilisation "
                   "outside discs around the singular points (point supports, ends of supported lines, re-entrant "
                   "corners, point loads): there the elastic stress is unbounded and its peak grows with every "
                   "refinement, so it is shown, not checked; outside them the stress converges and the accuracy "
                   "section estimates its error.")


_COMPONENT_NAMES = {"utilisation_tension": "in-plane tension", "utilisation_compression": "in-plane compression",
                    "utilisation_shear": "panel shear", "utilisation_bending": "bending"}


def _reaction_rows(rows: list, combination: str | None = None) -> tuple:
    lead = (combination,) if combination is not None else ()
    return tuple(lead + (str(r["group"]), r["support"], ", ".join(fmt(c, 3) for c in r["centroid_m"]),
                         ", ".join(fmt(f, 4) for f in r["force_n"]), fmt(r["vertical_n"]), fmt(r["horizontal_n"]),
                         ", ".join(fmt(m, 3) for m in r["moment_nm"]) if r["clamped"] else "-")
                 for r in rows)


_REACTION_HEADER = ("foot", "support", "centre [m]", "force Fx, Fy, Fz [N]", "vertical (up) [N]",
                    "horizontal thrust [N]", "moment Mx, My, Mz [N m]")


def _reactions_section(run: Run, out: Path, view_size) -> Section | None:
    """Per-support reactions: what each foot's anchorage is designed for."""
    s = run.outputs["fem"].summary
    if not s.get("reactions"):
        return None
    combos = s.get("combinations")
    if combos:
        tables = []
        for ls in ("uls", "sls"):
            rows = sum((_reaction_rows(c["reactions"], n) for n, c in combos.items() if c["limit_state"] == ls), ())
            if rows:
                tables.append((f"{ls.upper()} combinations: reactions on the structure", ("combination",) + _REACTION_HEADER,
                               rows))
        eq = max(c["equilibrium_error"] for c in combos.values())
        up = [(n, r["group"]) for n, c in combos.items() for r in c["reactions"] if r["vertical_n"] < 0]
    else:
        tables = [("reactions of the analysed load on the structure", _REACTION_HEADER, _reaction_rows(s["reactions"]))]
        eq = s["equilibrium_error"]
        up = []
    text = ("The supported nodes are grouped into feet (nodes held by one support and connected along the "
            "mesh or the net's edges); each foot's reaction is the sum of its nodal reactions, with the "
            "moment about the foot's centre (where the support fixes rotations). Forces act on the structure: "
            "the anchorage resists the opposite; the horizontal thrust is |(Fx, Fy)|. They balance the "
            f"applied load of every combination (largest equilibrium error {fmt(eq)}).")
    if up:
        text += (" Uplift (a foot pulled up, negative vertical reaction) under " +
                 ", ".join(sorted({n for n, _ in up})) + ": the anchorage must resist tension.")
    return Section("Reactions", text=text, tables=tuple(tables))


def _assumptions_section(run: Run, out: Path, view_size) -> Section:
    """What the model is, what it leaves out, and the material values with their source."""
    an = run.outputs["fem"]
    s = an.summary
    st = s["structure"]
    mats = st["materials"]
    screwed = s.get("boxes", {}).get("joints_model") == "screwed"
    walls = ("panels only (walls and joints are not part of the analysed structure)" if "boxes" not in s else
             "the walls as plates on the node axes, each stopping a ply short of the axes, and the joints as rigid "
             "bodies with their mass on the springs of their fitted screws (EN 1995-1-1 slip moduli; the panel "
             "boxes, joints = 'screwed')" if screwed else
             "the walls as plates on the node axes and the joints as rigid nodes with their mass (the panel boxes, "
             "joints = 'rigid')")
    text = (
        "Modelled: every panel as a flat plate of its thickness (" + s["model"] + "), " + walls + "; panels "
        + ("joined rigidly along their shared edges (the bolts are taken as stiff enough to transmit moments and "
           "forces); linear" if screwed else
           "joined rigidly along their shared edges (the printed joints and bolts are taken as stiff enough to "
           "transmit moments and forces); linear")
        + " elastic, isotropic material (plywood's orthotropy is not "
        "modelled: its mean stiffness), small deflections; supports as given ("
        + ", ".join(x["label"] for x in s["supports"]) + "). "
        + ("Not modelled: the bolts' slip, the cups' own deformation, bolt holes (see the joint check), the grain "
           "directions " if screwed else "Not modelled: joint flexibility and slip, bolt holes (see the joint check), "
           "the grain directions ")
        + "(strengths: the lower of the two directions, principal stresses regardless of direction), creep "
        "(k_def: the deflection is instantaneous), geometric nonlinearity and imperfections (buckling is a "
        "linear bifurcation analysis, checked with a margin), dynamic effects. Stresses at singular points "
        "(supports' ends, re-entrant corners, point loads) are shown, not checked.")
    rows = []
    for m in mats:
        rows.append((m["name"], fmt(m["E_pa"] / 1e9) + " GPa", fmt(m["nu"]), fmt(m["density_kg_m3"]) + " kg/m³",
                     m["description"]))
    tables = [("materials (mean stiffness, density)", ("material", "E", "nu [-]", "density", "basis"), tuple(rows))]
    prow = []
    for m in mats:
        p = m.get("panel")
        if not p:
            prow.append((m["name"], "von Mises against " + fmt(m["strength_pa"] / 1e6) + " MPa", "-", "-", "-", "-", "-"))
            continue
        from hexfem.materials import K_MOD_PLYWOOD

        kmods = K_MOD_PLYWOOD[p["service_class"]]
        prow.append((m["name"], p["product"], " / ".join(fmt(p[f"f_{c}_k_pa"] / 1e6) for c in "mtcv") + " MPa",
                     fmt(p["gamma_m"]), str(p["service_class"]),
                     ", ".join(f"{k} {fmt(v)}" for k, v in kmods.items()), p["source"]))
    tables.append(("design strengths f_d = k_mod f_k / gamma_M (EN 1995-1-1)",
                   ("material", "product", "f_m,k / f_t,k / f_c,k / f_v,k", "gamma_M [-]", "service class", "k_mod by load duration",
                    "source"), tuple(prow)))
    return Section("Assumptions", text=text, tables=tuple(tables))


def _loads_section(run: Run, out: Path, view_size) -> Section | None:
    s = run.outputs["fem"].summary
    if "load_set" not in s:
        return None
    multi = run.outputs["fem"].load_set
    cases = s["load_set"]["cases"]
    crow = tuple((c["name"], c["action"], c["duration"], "; ".join(c["loads"]),
                  ", ".join(fmt(v) for v in multi.case_totals[c["name"]]))
                 for c in cases)
    combos = s["combinations"]
    rows = tuple((n, c["limit_state"].upper(), c["formula"], c["rule"], c["duration"],
                  fmt(c["k_mod"]) if c["k_mod"] is not None else "-",
                  ", ".join(fmt(v) for v in c["total_load_n"]), fmt(c["max_displacement_m"] * 1e3),
                  fmt(c["check"]["utilisation"]) if "check" in c else "-",
                  fmt(c["buckling_load_factors"][0]) if c.get("buckling_load_factors") else "-")
                 for n, c in combos.items())
    sol = s["load_set_solver"]
    text = ("Every load case is one right-hand side of one factorisation of the stiffness of the analysed mesh "
            f"({sol['factorizations']} factorisation, {sol['rhs']} cases, backward error {fmt(sol['backward_error'])}); "
            "a combination is the factored sum of its cases (linear analysis), so it costs no further solve. "
            "Deflections are checked under the SLS combinations, stresses and buckling under the ULS ones; k_mod "
            "follows the shortest load duration in a combination (EN 1995-1-1 3.1.3). Wind acts as a net "
            "pressure per panel from a simplified coefficient map (windward +0.8 q_p·cos, elsewhere -0.5 q_p; "
            "hexfem.fem.loading), snow on plan with mu1 by the panel slope (EN 1991-1-3 Table 5.2).")
    return Section("Load cases and combinations", text=text, tables=(
        ("load cases", ("case", "action", "load duration", "loads", "resultant Fx, Fy, Fz [N]"), crow),
        ("combinations", ("combination", "limit state", "factors", "rule", "duration", "k_mod [-]", "total load [N]",
                          "max displacement [mm]", "utilisation (ULS) [-]", "buckling lambda1 [-]"), rows)))


def _buckling_section(run: Run, out: Path, view_size) -> Section | None:
    an = run.outputs["fem"]
    s = an.summary
    b = s.get("buckling")
    if not b:
        return None
    res = an.result
    figs = []
    gov = b["combination"]
    for k, lam in enumerate(b["load_factors"]):
        key = f"buckling_mode_{k + 1}:{gov}"
        if key not in res.point_data:
            continue
        mode = res.point_data[key]
        name = f"fig_buckling_mode_{k + 1}.png"
        render_field(res.points, res.cells, out / name, scalars=np.linalg.norm(mode, axis=1), label="mode shape, normalised [-]",
                     displacement=mode, undeformed=False, title=f"Buckling mode {k + 1}, {gov}: load factor {fmt(lam)}",
                     view=View("perspective", view_size))
        figs.append(Figure(name, f"Buckling mode {k + 1} of {gov} (load factor {fmt(lam)}); scaled to a largest "
                           "translation of 1, drawn at the round magnification that keeps it within 5 % of the structure's size "
                           "(stated in the title); grey band: the ground; the bar: the scale"))
    rows = tuple((n, ", ".join(fmt(v) for v in d["load_factors"]) or f"none below {fmt(d.get('lower_bound', np.inf))}",
                  fmt(b["screen"]["load_factors"].get(n)) if b.get("screen") else "-", str(d["iterations"]),
                  fmt(max(d["residuals"])) if d["residuals"] else "-")
                 for n, d in b["by_combination"].items())
    tables = [("load factors on the analysed mesh", ("combination", "load factors lambda [-]", "screen lambda1 (coarse mesh) [-]",
                                                     "solves", "largest residual (relative) [-]"), rows)]
    if b.get("screen"):
        sc = b["screen"]
        tables.append((f"screen: every ULS combination on a coarse uniform mesh ({fmt(sc['dofs'])} DOFs, SuperLU)",
                       ("combination", "lambda1 [-]"), tuple((n, fmt(v)) for n, v in sc["load_factors"].items())))
    text = ("Linear buckling: (K + lambda K_G) phi = 0 with K_G from the membrane forces of the combination's linear "
            "solution; the smallest positive lambda by a shift-invert Lanczos solve (scipy eigsh), each pair checked by "
            "its residual: about 0 with the static factorisation, or - after a screen - about a shift sigma of "
            f"{fmt(100 * SCREEN_SHIFT)} % of the screened lambda1, where a Cholesky factorisation of K + sigma K_G "
            "succeeding proves (Sylvester's law of inertia) that no load factor lies in (0, sigma). "
            f"The check asks lambda1 >= {fmt(b['limit'])}: a linear bifurcation analysis ignores imperfections and "
            "nonlinearity, which bring the real buckling load of doubly curved compression shells down to a "
            "fraction of the linear one (knock-down factors of 0.2 ... 0.5 are usual for imperfection-sensitive "
            "shells); below it a geometrically nonlinear analysis with imperfections is needed. The factors use "
            "the mean stiffness E_mean; with the design stiffness E_mean / gamma_M they are divided by gamma_M = 1.2."
            + (" Every ULS combination was screened on a coarse mesh and those within "
               f"{fmt(100 * b['screen']['margin'])} % of the smallest were solved on the analysed mesh."
               if b.get("screen") else ""))
    return Section("Buckling", text=text, tables=tuple(tables), figures=tuple(figs))

def _stress_outside(s: dict) -> float:
    """The largest stress outside the excluded discs (accuracy-targeted), else the largest."""
    est = s.get("error_estimate")
    if est is not None and est.get("fine", {}).get("max_von_mises_pa") is not None:
        return float(est["fine"]["max_von_mises_pa"])
    return float(s["max_von_mises_pa"])


def _panels_section(run: Run, out: Path, view_size) -> Section | None:
    """The panels alone beside the panel boxes: what the walls do."""
    bare = run.outputs.get("panels")
    if bare is None:
        return None
    boxes = run.outputs["fem"]
    a, b = bare.summary, boxes.summary
    res = bare.result
    name = "fig_panels_displacement.png"
    supported = np.abs(res.reactions).sum(axis=1) > 0
    render_field(res.points, res.cells, out / name, scalars=np.linalg.norm(res.displacement, axis=1) * 1e3,
                 label="displacement [mm]", displacement=res.displacement, title="The panels alone: deformed shape",
                 view=View("perspective", view_size), supports=res.points[supported])
    targeted = bool(a.get("error_estimate") and b.get("error_estimate"))

    def both(fn):
        return fn(a), fn(b)

    rows = [
        ("analysed mass [kg]", *both(lambda x: fmt(x["analysed_mass_kg"]))),
        ("max displacement [mm]", *both(lambda x: fmt(x["max_deflection_m"] * 1e3))),
        ("deflection / limit [-]", *both(lambda x: fmt(x["deflection_utilisation"]))),
        ("max von Mises [MPa]", *both(lambda x: fmt(x["max_von_mises_pa"] / 1e6))),
    ]
    if targeted:
        rows.append(("max von Mises outside the discs [MPa]", *both(lambda x: fmt(_stress_outside(x) / 1e6))))
    rows += [
        ("max utilisation [-]", *both(lambda x: fmt(x["max_utilisation"]))),
        ("model / DOFs", *both(lambda x: f"{x['model']} / {fmt(x['dofs'])}")),
        ("analysis time [s]", *both(lambda x: fmt(x["time_s"]["total"]))),
    ]
    if targeted:
        rows.append(("estimated error: displacement / stress", *both(
            lambda x: f"{fmt(100 * x['error_estimate']['max_displacement_rel'])} % / "
                      f"{fmt(100 * x['error_estimate']['max_von_mises_rel'])} %")))
    ratio_u = b["max_deflection_m"] / a["max_deflection_m"] if a["max_deflection_m"] > 0 else float("nan")
    ratio_s = _stress_outside(b) / _stress_outside(a) if _stress_outside(a) > 0 else float("nan")
    text = (f"The same analysis (supports, loads, accuracy target) of the panels alone, joined rigidly along "
            f"their edges, and of the panel boxes as built. The walls carry {fmt(b['analysed_mass_kg'] - a['analysed_mass_kg'])} kg "
            f"more dead load (walls and joints) and make the structure a folded plate: the largest displacement is "
            f"{fmt(ratio_u)} times, the largest stress{' outside the discs' if targeted else ''} {fmt(ratio_s)} "
            "times the panels' own.")
    return Section("Walls: the panel boxes against the panels alone", text=text,
                   tables=(("panels alone and panel boxes", ("quantity", "panels alone", "panel boxes"),
                            tuple(rows)),),
                   figures=(Figure(name, "The panels alone under the same supports and loads (compare the "
                                   "deformed shape of the panel boxes above)"),))


#: The timed phases of a solve, reported apart in the accuracy tables.
_PHASE_HEADER = "mesh / assembly / solve [s]"


def _phases(row: dict) -> str:
    return " / ".join(f"{row[f'{k}_s']:.2f}" for k in ("mesh", "assemble", "solve"))


def _in_units(quantity: str, value: float) -> str:
    """An accuracy quantity's value with its unit: displacements in mm, stresses in MPa ('-'
    where there is none, e.g. no extrapolation)."""
    if value is None or not np.isfinite(value):
        return "-"
    if quantity.endswith("displacement"):
        return f"{fmt(value * 1e3)} mm"
    if quantity.endswith("von_mises"):
        return f"{fmt(value / 1e6)} MPa"
    return fmt(value)


#: Short names of the accuracy quantities in the summary table.
_SHORT = {"max_displacement": "displacement", "max_von_mises": "stress"}


def _accuracy_section(run: Run, out: Path, view_size) -> Section | None:
    """Speed against error of the mesh sequence behind an accuracy-targeted analysis."""
    s = run.outputs["fem"].summary
    if "sequence" not in s:
        return None
    from hexfem.report.plots import plot_sequence, plot_speed_error

    est, chosen, seq = s["error_estimate"], s["chosen"], s["sequence"]
    figs, plot_rows = [], []
    series = f"{chosen['model']} ({chosen['element']}, {chosen['refinement']})"
    for key, unit in (("max_displacement", "m"), ("max_von_mises", "pa")):
        ref = est["extrapolated"].get(f"{key}_{unit}")
        if ref is None or not np.isfinite(ref) or ref == 0:
            continue
        for r in seq:
            plot_rows.append({"series": f"{key.replace('_', ' ')}: {series}", "time_s": r["total_s"],
                              "dofs": r["dofs"], "error": abs(r[f"{key}_{unit}"] / ref - 1.0)})
    if plot_rows:
        last = plot_rows[len(seq) - 1]
        plot_speed_error(plot_rows, out / "fig_speed_error.png", tol=est["tol"],
                         chosen={"time_s": last["time_s"], "dofs": last["dofs"], "error": last["error"],
                                 "label": "chosen (finest mesh)"},
                         title="Error (against the Richardson extrapolation) against time and DOFs",
                         error_label="relative error")
        figs.append(Figure("fig_speed_error.png", "Speed against error of the mesh sequence; "
                           "star: the mesh the report uses"))
    plot_sequence(seq, out / "fig_sequence.png", title="Quantities against mesh size",
                  extrapolated=est["extrapolated"],
                  bands={f"{k}_{u}": est["gci"].get(k) for k, u in (("max_displacement", "m"),
                                                                   ("max_von_mises", "pa"))})
    figs.append(Figure("fig_sequence.png", "Largest displacement and von Mises stress against the "
                       "representative mesh size; dashed: Richardson extrapolation; band: the finest "
                       "value ± its error estimate (GCI)"))
    header = ("mesh", "h [m]", "DOFs", "max displacement [mm]", "max von Mises [MPa]", "rim elements [mm]",
              _PHASE_HEADER, "total [s]")
    rows = tuple((str(r["level"]), fmt(r["h_m"]), fmt(r["dofs"]), fmt(r["max_displacement_m"] * 1e3),
                  fmt(r["max_von_mises_pa"] / 1e6), fmt(r["rim_h_m"] * 1e3), _phases(r), fmt(r["total_s"]))
                 for r in seq)
    q = est["quantities"]
    est_rows = tuple((name.replace("_", " "), str(len(v["values"])), fmt(v["safety_factor"]),
                      fmt(v["observed_order"]), fmt(v["theoretical_order"]),
                      _in_units(name, v["extrapolated"]), f"{fmt(100 * v['gci'])} %", v["behaviour"])
                     for name, v in q.items())
    tables = (("mesh sequence", header, rows),
              ("error estimate (grid convergence index of the finest mesh)",
               ("quantity", "meshes", "safety factor [-]", "observed order [-]", "theoretical order [-]",
                "extrapolated", "GCI", "behaviour"),
               est_rows))
    excl = est.get("excluded", {})
    tols = est["tols"]
    text = (f"The model was chosen for the scene's tolerances ({fmt(tols['max_displacement'])} on the "
            f"largest displacement, {fmt(tols['max_von_mises'])} on the largest stress): {chosen['reason']}. "
            f"A geometric sequence of meshes (ratio {fmt(chosen['ratio'])}, {chosen['refinement']} "
            "refinement where the stress and its error are) gives the observed order, the Richardson "
            "extrapolation and the grid convergence index (Roache; Celik et al. 2008) of each quantity. "
            + (f"Stresses within {fmt(excl.get('radius_m', 0))} m of singular points (point supports, "
               "re-entrant corners) are excluded from the stress quantity. " if excl else "")
            + (f"Accuracy met: {est['reason']}. " if est.get("verdict") == "met" else "")
            + " ".join(est.get("notes", [])))
    return Section("Accuracy: speed against error", text=text, tables=tables, figures=tuple(figs))


def _compare_section(run: Run, out: Path, view_size) -> Section | None:
    """The alternative models beside the chosen sequence: error against time, plot and table."""
    cmp = run.outputs.get("compare")
    if cmp is None:
        return None
    from hexfem.report.plots import plot_speed_error

    c = cmp.chosen
    plot_speed_error(cmp.rows, out / "fig_models.png", tol=run.outputs["fem"].summary["error_estimate"]["tol"],
                     chosen={"time_s": c["time_s"], "dofs": c["dofs"], "error": c["error"], "label": "chosen"},
                     title="Models: error of the largest displacement and stress against time",
                     error_label="relative error (larger of the two)")
    header = ("model", "mesh size [m]", "DOFs", _PHASE_HEADER, "total [s]", "error: displacement", "error: stress",
              "on the front")
    rows = tuple((r["series"] + (f" (mesh {r['level']})" if r["in_sequence"] else ""), fmt(r["mesh_size_m"]),
                  fmt(r["dofs"]), _phases(r), fmt(r["time_s"]), f"{fmt(100 * r['error_max_displacement'])} %",
                  f"{fmt(100 * r['error_max_von_mises'])} %",
                  "-" if r["in_sequence"] else ("yes" if r["on_front"] else "no"))
                 for r in cmp.rows + [c])
    diff = cmp.model_difference
    rigid_note = (" The uniform shells and tetrahedra analyse the boxes with rigid joints (the solid model has no "
                  "screwed joints), the chosen sequence the screwed ones: their difference includes the joints'."
                  if run.outputs["fem"].summary.get("boxes", {}).get("joints_model") == "screwed" else "")
    text = ("Uniform flat shells (MITC4) and quadratic tetrahedra (TetP2, one layer through the thickness) "
            "on the same problem beside the chosen graded shell sequence. Each model's error is taken against "
            "its own limit, the discretisation error a tolerance controls (the shell's: the chosen sequence "
            "continued one graded mesh further; the solid's: the extrapolation of its meshes where they "
            "converge). The front of error against time is taken over the alternatives and the "
            "chosen mesh; the coarser meshes of the chosen sequence are listed, not ranked (their errors are "
            "known only once the finer ones are solved). "
            + "".join(f"The solid's limit of the {_SHORT[k.rsplit('_', 1)[0]]} differs from the shell's by "
                      f"{fmt(100 * v)} % (the model error). " for k, v in diff.items())
            + "".join(f"The solid's {_SHORT[k.rsplit('_', 1)[0]]} does not converge on its meshes: its errors are "
                      "taken against the shell's limit. " for k in cmp.references.get("solid", {}) if k not in diff)
            + f"The chosen mesh is {'on' if c['on_front'] else 'not on'} the front." + rigid_note)
    return Section("Models: speed against error", text=text, tables=(("runs", header, rows),),
                   figures=(Figure("fig_models.png", "Error against wall time and DOFs for each model; "
                                   "star: the chosen mesh"),))


def _joint_section(run: Run, out: Path, view_size) -> Section | None:
    """The detailed sub-model of the most stressed joint region."""
    joint = run.outputs["joint"]
    if joint is None:
        return None
    if isinstance(joint, JointCheck):  # panel boxes: every bolt and screw
        return box_joint_section(joint, run.outputs["planarize"].mesh, out, view_size)
    if isinstance(joint, dict):
        return Section("Joint check (sub-model)", text=f"Not possible: {joint['skipped']}.")
    res, s = joint.result, joint.summary
    name = "fig_joint_von_mises.png"
    # coloured up to the largest stress of the part the check covers (inside the band along the
    # cut, where the prescribed shell displacements disturb the solid): the band saturates
    render_field(res.points, res.cells, out / name, scalars=res.point_data["von_mises_pa"] / 1e6,
                 label="von Mises [MPa]", title=f"Joint sub-model at vertex {s['vertex']}",
                 view=View("perspective", view_size), clim=(0.0, max(s["max_von_mises_pa"] / 1e6, 1e-9)))
    holes = (f"{s['holes']} bolt hole{'s' if s['holes'] != 1 else ''} modelled" if s["holes"]
             else "no bolt hole modelled (none fits inside the region)")
    rows = (
        ("vertex / centre", f"{s['vertex']} at ({', '.join(fmt(c) for c in s['centre_m'])}) m"),
        ("cut radius / band left out", f"{fmt(s['radius_m'])} m / {fmt(s['band_m'])} m"),
        ("panels / bolt holes modelled", f"{len(s['faces'])} / {s['holes']}"),
        ("DOFs / mesh size", f"{fmt(s['dofs'])} / {fmt(s['mesh_size_m'])} m"),
        ("max von Mises: sub-model / global shell", f"{fmt(s['max_von_mises_pa'] / 1e6)} / "
         f"{fmt(s['global_max_von_mises_pa'] / 1e6)} MPa (ratio {fmt(s['stress_ratio_to_global'])})"),
        ("equilibrium error (relative) [-]", fmt(s["equilibrium_error"])),
        ("time", f"{fmt(s['time_s']['total'])} s"),
    )
    return Section("Joint check (sub-model)", rows=rows, figures=(Figure(name, f"von Mises stress in the "
                   f"joint region ({len(s['faces'])} panels, {holes}); colours up to the largest stress inside "
                   f"the {fmt(s['band_m'] * 1e3)} mm band along the cut, which the check leaves out and which "
                   "saturates"),), text=s["kind"] + ". The global check does not "
                   f"mesh the bolt holes; this sub-model cuts {len(s['faces'])} panels around the vertex the global "
                   f"shell stresses most (of those whose panels it can cut), {holes}.")


# ---------------------------------------------------------------------- checks
def _grid_checks(run: Run) -> list[Check]:
    mesh = run.outputs["grid"].mesh
    chi = mesh.euler_characteristic
    return [Check("net topology: disc (Euler characteristic 1)", fmt(chi), "1", chi == 1, unit="-")]


def _formfind_checks(run: Run) -> list[Check]:
    ff = run.outputs["formfind"]
    return [Check("form finding converged", fmt(ff.residual_rel), f"<= {fmt(ff.equilibrium.tol)}",
                  bool(ff.converged), f"{ff.method}, {ff.iterations_total} iterations; residual |R| / W", unit="-")]


def _planarize_checks(run: Run) -> list[Check]:
    pl = run.outputs["planarize"]
    nonconvex = int(np.sum(pl.shape.nonconvex))
    bowties = int(np.sum(pl.shape.self_intersecting))
    return [
        Check("panels planar", fmt(pl.planarity.max()), f"<= {fmt(pl.tol)}", bool(pl.converged),
              "largest corner distance to the panel's plane / mean edge", unit="-"),
        Check("no self-intersecting panel (bow-tie)", fmt(bowties), "0", bowties == 0, unit="panels", note=
              f"{nonconvex} non-convex panels (fabricable, but check them)" if nonconvex else ""),
    ]


def _fabricate_checks(run: Run) -> list[Check]:
    fab = run.outputs["fabricate"]
    note = (f"{fab.axes.method} axes, worst vertex {fab.axis_gap_worst_vertex}; the paper's e_dev "
            f"(2-face against 3-face averaged normals) {fmt(fab.e_dev_max * 1e3)} mm, "
            f"{'within' if fab.edev_pass else 'above'} the limit")
    return [Check("walls meet their joints: axis gap", f"{fmt(fab.axis_gap_max * 1e3)} mm",
                  f"<= {fmt(fab.edev_limit * 1e3)} mm", bool(fab.axis_pass), note)]


def _fem_checks(run: Run) -> list[Check]:
    s = run.outputs["fem"].summary
    chk = s["stress_check"]
    d_name, u_name = s.get("deflection_combination"), chk.get("combination")
    combos = s.get("combinations") or {}
    eq = max([s["equilibrium_error"]] + [c["equilibrium_error"] for c in combos.values()])
    comp = chk.get("components") or {}
    worst = max(comp, key=comp.get) if comp else None
    out = [
        Check("deflection" + (f" ({d_name})" if d_name else ""), f"{fmt(s['max_deflection_m'] * 1e3)} mm",
              f"<= {fmt(s['deflection_limit_m'] * 1e3)} mm (span/{fmt(s['span_limit_ratio'])})",
              bool(s["deflection_ok"])),
        Check("stress utilisation outside the singular discs" + (f" ({u_name})" if u_name else ""),
              fmt(s["max_utilisation"]), "<= 1", bool(s["stress_ok"]),
              (f"largest single component: {_COMPONENT_NAMES[worst]} {fmt(comp[worst])}; " if worst else "")
              + f"singular peak {fmt(s['peak_utilisation_singular'])} inside discs of "
              f"{fmt(chk['excluded_radius_m'] * 1e3)} mm (not checked: it grows with refinement)", unit="-"),
    ]
    if "buckling" in s:
        b = s["buckling"]
        bound = not b["load_factors"]
        out.append(Check(f"buckling load factor ({b['combination']})",
                         ("> " if bound else "") + fmt(b["governing_factor"]), f">= {fmt(b['limit'])}", bool(b["ok"]),
                         "linear bifurcation, mean stiffness" + ("; no positive factor found below it" if bound else ""),
                         unit="-"))
    out.append(Check("equilibrium: reactions balance the load" + (" (every combination)" if combos else ""), fmt(eq),
                     f"<= {fmt(s['equilibrium_limit'])}", bool(eq <= s["equilibrium_limit"]),
                     "|sum of reactions + load| / |load|", unit="-"))
    if s.get("error_estimate"):
        est, chosen = s["error_estimate"], s["chosen"]
        tols = est["tols"]
        q = est["quantities"]
        kinds = est.get("estimate_kind", {})
        out.append(Check(
            "discretisation error estimate",
            f"{est.get('verdict', 'met' if est['tol_met'] else 'not met')}: "
            + ", ".join(f"{_SHORT[k]} {fmt(100 * v['gci'])} %" for k, v in q.items()),
            ", ".join(f"{_SHORT[k]} <= {fmt(100 * tols[k])} %" for k in q),
            est["tol_met"] is True,
            f"{est.get('meshes', len(s.get('sequence', [])))} meshes ("
            + "; ".join(f"{_SHORT[k]}: {v}" for k, v in kinds.items())
            + f"), {chosen['model']}, {fmt(chosen['dofs'])} DOFs"))
    return out


def _joint_checks(run: Run) -> list[Check]:
    joint = run.outputs["joint"]
    if joint is None:
        return []
    if isinstance(joint, JointCheck):
        return box_joint_checks(joint)
    if isinstance(joint, dict):
        return [Check("joint region utilisation (sub-model, holes)", "-", "<= 1", False,
                      f"not checked: {joint['skipped']}", unit="-")]
    s = joint.summary
    strength = run.outputs["fem"].summary["structure"]["materials"][0]["strength_pa"]
    util = s["max_von_mises_pa"] / strength
    return [Check("joint region utilisation (sub-model, holes)", fmt(util), "<= 1", bool(util <= 1.0),
                  f"vertex {s['vertex']}, {fmt(s['max_von_mises_pa'] / 1e6)} MPa", unit="-")]


CHECKS = (
    ("grid", _grid_checks),
    ("formfind", _formfind_checks),
    ("planarize", _planarize_checks),
    ("fabricate", _fabricate_checks),
    ("fem", _fem_checks),
    ("joint", _joint_checks),
)


def run_checks(run: Run) -> list[Check]:
    """Every pass/fail check of the stages that ran (what the report's summary lists)."""
    return [c for stage, fn in CHECKS if stage in run.outputs for c in fn(run)]


#: The design part of the document, in order: (stage that must have run, section builder).
SECTION_BUILDERS = (
    ("grid", _grid_section),
    ("formfind", _formfind_section),
    ("planarize", _planarize_section),
    ("fabricate", _fabricate_section),
    ("formfind", _mass_section),
    ("fem", _assumptions_section),
    ("fem", _loads_section),
    ("fem", _fem_section),
    ("fem", _reactions_section),
    ("fem", _buckling_section),
    ("panels", _panels_section),
    ("joint", _joint_section),
)

#: The appendix (verification material), in order; the timings and the provenance follow.
APPENDIX_BUILDERS = (
    ("fem", _accuracy_section),
    ("compare", _compare_section),
)

#: The summary's pictures, in order, where the run drew them: the structure, the deformed
#: shape of the deflection check, the utilisation of the stress check. They appear in the
#: summary and not again in their sections.
KEY_FIGURES = ("fig_structure.png", "fig_fem_displacement.png", "fig_fem_utilisation.png")


VIEWER = "viewer.html"


def write_run_viewer(scene: Scene, run: Run, out: Path) -> dict | None:
    """``viewer.html`` in ``out``: the interactive 3-D view of the run (None without fabrication or FEM)."""
    from hexfem.report.viewer import write_viewer

    fab, an = run.outputs.get("fabricate"), run.outputs.get("fem")
    if fab is None and an is None:
        return None
    res = an.result if an is not None else None
    supports = loads = None
    if res is not None:  # as the FEM figures draw them: the nodes with a reaction, the load's resultant
        supports = res.points[np.abs(res.reactions).sum(axis=1) > 0]
        loads = np.concatenate([res.points.mean(axis=0), res.applied])[None, :]
    info = write_viewer(out / VIEWER, fabrication=fab, result=res, supports=supports, loads=loads,
                        title=f"{scene.name}: 3D view")
    log.info("report: %s (%.1f MB)", VIEWER, info["size_bytes"] / 1e6)
    return info


@dataclass(frozen=True)
class Report:
    """What :func:`build_report` wrote and the time it accounts for.

    ``timings`` (s): 'stages' (their sum), 'other' (the rest of the pipeline before the
    report: scene, cache keys and lookups), 'report' (figures, shop files, the 3-D view),
    'total' (their sum: the total the report prints and summary.json's ``time_s``) and
    'document' (writing report.html / report.pdf, after the total was printed).
    """

    files: dict
    timings: dict


def report_timings(run: Run, *, pipeline_time: float, report_time: float) -> dict:
    """The timing rows of a run: stages, the rest of the pipeline, the report, their total (s)."""
    stages = float(sum(run.times.values()))
    other = max(float(pipeline_time) - stages, 0.0)
    return {"stages": stages, "other": other, "report": float(report_time),
            "total": stages + other + float(report_time)}


def _timings_section(run: Run, timings: dict) -> Section:
    rows = [(name, f"{t:.1f}", "cached" if run.cached.get(name) else "computed", run.keys[name])
            for name, t in run.times.items()]
    rows += [("rest of the pipeline (scene, cache keys and lookups)", f"{timings['other']:.1f}", "-", "-"),
             ("report (figures, shop files, 3D view)", f"{timings['report']:.1f}", "-", "-"),
             ("total", f"{timings['total']:.1f}", "-", "-")]
    return Section("Timings", tables=(("wall time by stage", ("stage", "time [s]", "source", "cache key"),
                                       tuple(rows)),),
                   text=f"Total wall time {timings['total']:.1f} s: the rows above, summed before rounding "
                   "(summary.json's time_s). Writing this document (HTML and PDF) comes after it and is "
                   "summary.json's document_time_s.")


def _provenance(scene: Scene) -> list:
    prov = [("scene", scene.source or scene.name), ("scene hash (sha256)", scene.digest),
            ("date", _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"))]
    v = versions()
    if "hexfem" in v:
        prov.append(("hexfem", v.pop("hexfem")))
    prov.append(("library versions", ", ".join(f"{k} {val}" for k, val in v.items())))
    return prov


def _build(builders, run: Run, out: Path, view_size) -> list[Section]:
    sections = []
    for stage, builder in builders:
        if stage in run.outputs:
            log.info("report: %s section", builder.__name__.strip("_").removesuffix("_section"))
            section = builder(run, out, view_size)
            if section is not None:
                sections.append(section)
    return sections


def _take_key_figures(sections: list[Section]) -> tuple[list[Section], tuple]:
    """The summary's figures (KEY_FIGURES, where drawn), taken out of their sections."""
    found = {f.path: f for sec in sections for f in sec.figures if f.path in KEY_FIGURES}
    rest = [replace(sec, figures=tuple(f for f in sec.figures if f.path not in found)) for sec in sections]
    return rest, tuple(found[p] for p in KEY_FIGURES if p in found)


def build_report(scene: Scene, run: Run, out: Path, *, pipeline_time: float) -> Report:
    """Render the figures, assemble the content and write report.html / report.pdf (and viewer.html).

    ``pipeline_time`` is the wall time in s from the start of the run to this call (stages
    and the rest); the report adds its own and prints the total.
    """
    t0 = time.perf_counter()
    view_size = tuple(scene.report.image_size)
    # the shop files are written beside the later stages and the figures (a forked child), started
    # when their inputs were done (start_report_steps) or now, before anything is rendered
    shop = run.started.pop("shop files", None)
    if shop is None and "fabricate" in run.outputs:
        shop = start_shop_files(run, out / "fabrication")
    views = run.started.pop("3-D outputs", None) or start_outputs_3d(scene, run, out)
    checks = run_checks(run)
    design = [_scene_section(scene, run, out, view_size)] + _build(SECTION_BUILDERS, run, out, view_size)
    design, key_figures = _take_key_figures(design)
    appendix = _build(APPENDIX_BUILDERS, run, out, view_size)
    viewer = views.result()["viewer"]
    if shop is not None:
        design = _with_shop_files(design, shop.result())
    timings = report_timings(run, pipeline_time=pipeline_time, report_time=time.perf_counter() - t0)
    appendix.append(_timings_section(run, timings))
    content = ReportContent(
        title=f"hexfem engineering report: {scene.name}",
        subtitle=scene.description,
        checks=tuple(checks),
        sections=tuple(design),
        appendix=tuple(appendix),
        key_figures=key_figures,
        provenance=tuple(_provenance(scene)),
        viewer=VIEWER if viewer else "",
    )
    t1 = time.perf_counter()
    written = write_report(content, out, pdf=scene.report.pdf)
    timings["document"] = time.perf_counter() - t1
    if viewer:
        written["viewer"] = viewer["path"]
    return Report(files=written, timings=timings)


def _mean_edge(pl) -> float:
    """Mean edge length in m of the planarized net (the scale closeness is read against)."""
    return float(pl.mesh.edge_lengths.mean())


def run_metrics(scene: Scene, run: Run) -> dict:
    """The figures a designer compares variants by (None where a stage did not run).

    Keys: panels, rise_m, mass_kg (bill of materials, or the analysed panels without
    fabrication), analysed_mass_kg (what the analysis carries: the panel boxes' mass, or the
    panels' alone with analysis.walls = false), max_utilisation (the checked value, outside the
    singular discs), peak_utilisation_singular (the whole-field peak inside them, not a check),
    max_deflection_m, deflection_limit_m, axis_gap_max_m, e_dev_max_m (the paper's measure),
    planarity_max, closeness_max_m / closeness_mean_m (how far planarization moved the
    form-found vertices) with mean_edge_m (the planarized net's mean edge, to read them
    against), reactions_n (by combination, or the analysed load: the force on the structure of
    every support group, N), buckling_factor (the smallest linear buckling load factor of the
    ULS combinations) and buckling_combination, joint_utilisation (the panel boxes' joint check:
    the governing bolt or screw over every joint and ULS combination) with
    joint_governing_vertex / joint_governing_combination, accuracy_met (true / false / null: the
    discretisation-error verdict met / not met / not estimable or not estimated),
    error_estimate ({displacement, stress} relative, null without a sequence), dofs (of the
    analysed mesh), passed (every check of the report).
    """
    out: dict = dict.fromkeys(("panels", "rise_m", "mass_kg", "analysed_mass_kg", "max_utilisation",
                               "max_deflection_m", "deflection_limit_m", "axis_gap_max_m", "e_dev_max_m",
                               "planarity_max", "reactions_n", "buckling_factor", "buckling_combination",
                               "accuracy_met", "error_estimate", "dofs"))
    o = run.outputs
    if "grid" in o:
        out["panels"] = int(o["grid"].mesh.n_faces)
    if "formfind" in o:
        out["rise_m"] = float(o["formfind"].max_height_m)
    if "planarize" in o:
        pl = o["planarize"]
        out["planarity_max"] = float(pl.planarity.max())
        # how far planarization moved the form-found net (the paper: planar hexagons "closely
        # mirroring physics-generated mesh surfaces")
        out["closeness_max_m"] = float(pl.closeness_max_m)
        out["closeness_mean_m"] = float(pl.closeness_mean_m)
        out["mean_edge_m"] = _mean_edge(pl)
    if "fem" in o:
        s = o["fem"].summary
        out["mass_kg"] = float(s["structure"]["mass_kg"])
        out["analysed_mass_kg"] = float(s["structure"]["mass_kg"])
        out["max_utilisation"] = float(s["max_utilisation"])
        # the whole-field peak, inside the singular discs: labelled, never the check
        out["peak_utilisation_singular"] = float(s["peak_utilisation_singular"])
        out["max_deflection_m"] = float(s["max_deflection_m"])
        out["deflection_limit_m"] = float(s["deflection_limit_m"])
        est = s.get("error_estimate")
        out["accuracy_met"] = s.get("accuracy_met", est["tol_met"] if est else None)
        out["error_estimate"] = ({"displacement": est.get("displacement"), "stress": est.get("stress")}
                                 if est else None)
        out["dofs"] = int(s["dofs"])
        if s.get("combinations"):
            out["reactions_n"] = {n: [list(map(float, r["force_n"])) for r in c["reactions"]]
                                  for n, c in s["combinations"].items()}
        else:
            out["reactions_n"] = {s.get("analysed_load", "loads"): [list(map(float, r["force_n"]))
                                                                    for r in s.get("reactions", [])]}
        if "buckling" in s:
            out["buckling_factor"] = float(s["buckling"]["governing_factor"])
            out["buckling_combination"] = s["buckling"]["combination"]
    if "fabricate" in o:
        from hexfem.fabrication import bill_of_materials

        out["e_dev_max_m"] = float(o["fabricate"].e_dev_max)
        out["axis_gap_max_m"] = float(o["fabricate"].axis_gap_max)
        out["mass_kg"] = float(bill_of_materials(o["fabricate"])["total_mass_kg"])
    if isinstance(o.get("joint"), JointCheck):
        out |= box_joint_metrics(o["joint"])
    out["passed"] = all(c.passed for c in run_checks(run))
    return out
