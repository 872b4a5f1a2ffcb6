"""From a pipeline run to the report: figures, checks, tables and provenance."""

from __future__ import annotations


import datetime as _dt
import json
import logging
from pathlib import Path

import numpy as np

from hexfem.report.render import View, render_field, render_mesh
from hexfem.report.document import Check, Figure, ReportContent, Section, write_report
from hexfem.report.numbers import format_number as fmt

from .common import versions
from .runner import Run
from .scene import Scene

__all__ = ["build_report"]

log = logging.getLogger("hexfem")


def _scene_section(scene: Scene) -> Section:
    tables = []
    for name, value in scene.to_dict().items():
        if isinstance(value, dict):
            rows = tuple((k, fmt(v)) for k, v in value.items())
            tables.append((f"[{name}]", ("parameter", "value"), rows))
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
        ("stiffness scale", fmt(s["stiffness_scale"])),
        ("total mass / weight", f"{fmt(s['total_mass_kg'])} kg / {fmt(s['total_weight_n'])} N"),
        ("residual |R| / W", fmt(s["residual_rel"])),
        ("iterations (all solves)", f"{s['iterations']} ({s['iterations_total']})"),
        ("reactions balance the weight", fmt(s["equilibrium_error_rel"])),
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
    rows = (
        ("panels", fmt(pl.mesh.n_faces)),
        ("planarity before: max / mean", f"{fmt(rel_before.max())} / {fmt(rel_before.mean())}"),
        ("planarity after: max / mean", f"{fmt(pl.planarity.max())} / {fmt(pl.planarity.mean())}"),
        ("planarity after: max [m]", fmt(pl.planarity_m.max())),
        ("closeness |q - p|: max / mean", f"{fmt(pl.closeness_m.max())} m / {fmt(pl.closeness_m.mean())} m"),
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


def shop_files(run: Run, shop: Path) -> dict:
    """The shop files of the run's fabrication in ``shop``, written only when they changed.

    They are reused when the fabricate stage came from the cache and ``shop``'s manifest
    names its key and hexfem's version with every file present (writing the STEP and the
    STL prints takes seconds: 2 s on the pavilion, 14 s at n = 30); otherwise rewritten.
    """
    import hexfem
    from hexfem.files import write_json
    from hexfem.fabrication.shopfiles import write_shop_files

    stamp = {"fabricate_key": run.keys.get("fabricate", ""), "hexfem": hexfem.__version__}
    manifest = shop / SHOP_MANIFEST
    if run.cached.get("fabricate") and manifest.is_file():
        try:
            old = json.loads(manifest.read_text())
            if all(old.get(k) == v for k, v in stamp.items()) and all((shop / f).is_file() for f in old["files"]):
                log.info("report: shop files unchanged (fabricate %s)", stamp["fabricate_key"])
                return old
        except (ValueError, KeyError, TypeError):
            pass  # unreadable manifest: write the files again
    shop.mkdir(exist_ok=True)
    written = write_shop_files(run.outputs["fabricate"], shop)
    write_json(manifest, stamp | written)
    return written


def _fabricate_section(run: Run, out: Path, view_size) -> Section:
    from hexfem.fabrication import bill_of_materials

    fab = run.outputs["fabricate"]
    files = shop_files(run, out / "fabrication")
    figs = []
    name = "fig_edev.png"
    e_dev = np.nan_to_num(fab.e_dev) * 1e3
    render_mesh(fab.mesh, out / name, scalars=e_dev, label="e_dev [mm]", title="Wall deviation e_dev",
                view=View("perspective", view_size), cmap="magma_r")
    figs.append(Figure(name, f"Deviation e_dev per vertex (limit {fmt(fab.edev_limit * 1e3)} mm)"))
    bom = bill_of_materials(fab)
    parts = tuple((r["part"], fmt(r["count"]), r["material"], fmt(r["thickness_m"] * 1e3),
                   fmt(r["area_m2"]), fmt(r["volume_m3"]), fmt(r["mass_kg"]), fmt(r["holes"]))
                  for r in bom["parts"])
    walls = fab.parts.walls
    rows = (
        ("e_dev max", f"{fmt(fab.e_dev_max * 1e3)} mm at vertex {fab.worst_vertex}"),
        ("e_dev limit", f"{fmt(fab.edev_limit * 1e3)} mm"),
        ("wall height / thickness", f"{fmt(walls.height)} m / {fmt(walls.thickness)} m"),
        ("wall non-planarity max", f"{fmt(walls.planarity.max() * 1e3)} mm"),
        ("total mass", f"{fmt(bom['total_mass_kg'])} kg"),
        ("bolts / screws", f"{bom['hardware']['bolts']} / {bom['hardware']['screws']}"),
        ("shop files", ", ".join(sorted({Path(f).suffix for f in files.get("files", [])}))),
    )
    table = ("bill of materials", ("part", "count", "material", "thickness [mm]", "area [m²]",
                                   "volume [m³]", "mass [kg]", "holes"), parts)
    return Section("Fabrication", rows=rows, tables=(table,), figures=tuple(figs),
                   text="Panels with thickness, one wall per edge hung along the averaged vertex "
                   "normals, pyramid joints at the vertices, bolt and screw holes. Cut sheets (DXF), "
                   "joint prints (STL), the assembly (STEP) and the bill of materials are in "
                   "fabrication/.")


def _fem_section(run: Run, out: Path, view_size) -> Section:
    an = run.outputs["fem"]
    res, s = an.result, an.summary
    supported = np.abs(res.reactions).sum(axis=1) > 0
    figs = []
    u = np.linalg.norm(res.displacement, axis=1)
    plots = [("fig_fem_displacement.png", u * 1e3, "displacement [mm]", "Deformed shape", "perspective", True)]
    for key, label in (("von_mises_top_pa", "top"), ("von_mises_bottom_pa", "bottom"), ("von_mises_pa", "")):
        if key in res.point_data:
            plots.append((f"fig_fem_{key}.png", res.point_data[key] / 1e6, "von Mises [MPa]",
                          f"von Mises stress {label}".strip(), "perspective", False))
    if "utilisation" in res.point_data:
        plots.append(("fig_fem_utilisation.png", res.point_data["utilisation"], "utilisation",
                      "Utilisation (stress / design strength)", "plan", False))
    boxes = s.get("boxes")
    if boxes is not None:
        # the walls hang under the panels: seen from below, coloured by the larger face stress
        from hexfem.fem.adapt import von_mises_nodal

        plots.append(("fig_fem_von_mises_below.png", von_mises_nodal(res) / 1e6, "von Mises [MPa]",
                      "von Mises stress, panels and walls seen from below", "below", False))
    # the colour range of the stress maps: up to the largest stress outside the discs around
    # singular points where the analysis excludes them (the peaks there would darken the rest)
    stress_clim = (0.0, _stress_outside(s) / 1e6) if "error_estimate" in s else None
    # the resultant of the applied load, drawn at the structure's centroid
    load_arrow = np.concatenate([res.points.mean(axis=0), res.applied])[None, :]
    for name, values, label, title, kind, warp in plots:
        clim = stress_clim if "MPa" in label else None
        render_field(res.points, res.cells, out / name, scalars=values, label=label,
                     displacement=res.displacement if warp else None, title=title,
                     view=View(kind, view_size), supports=res.points[supported], loads=load_arrow, clim=clim)
        figs.append(Figure(name, f"{title}; black cones: supports; red arrow: resultant of the "
                           f"applied load ({fmt(float(np.linalg.norm(res.applied)))} N)"
                           + ("; colours up to the largest stress outside the excluded discs "
                              f"({fmt(clim[1])} MPa; the peaks at singular points are above it)" if clim else "")))
    t = s["time_s"]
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
    rows = (
        ("model", s["model"]),
        structure_row,
        *mass_rows,
        ("elements / DOFs", f"{fmt(s['elements'])} / {fmt(s['dofs'])}"),
        ("mesh size", f"{fmt(s['mesh_size_m'])} m"),
        ("self-weight", f"{fmt(s['structure']['self_weight_n'])} N ({fmt(s['structure']['mass_kg'])} kg)"),
        ("max displacement", f"{fmt(s['max_deflection_m'] * 1e3)} mm"),
        ("deflection limit", f"span {fmt(s['span_m'])} m / {fmt(s['span_limit_ratio'])} = {fmt(s['deflection_limit_m'] * 1e3)} mm"),
        ("max von Mises", f"{fmt(s['max_von_mises_pa'] / 1e6)} MPa"),
        ("max utilisation", fmt(s["max_utilisation"])),
        ("reactions (sum)", ", ".join(fmt(v) for v in s["reaction_total_n"]) + " N"),
        ("applied load (sum)", ", ".join(fmt(v) for v in s["total_load_n"]) + " N"),
        ("equilibrium error", fmt(s["equilibrium_error"])),
        ("solver", str(s["solver"].get("name", s["solver"]))),
        ("time (mesh / assemble / solve)", " / ".join(f"{t.get(k, 0.0):.2f}" for k in ("mesh", "assemble", "solve")) + " s"),
    )
    vtu = "results.vtu"
    res.write_vtu(out / vtu)
    text = (f"Linear elastic analysis under {', '.join(s2['label'] for s2 in s['supports'])} supports "
            f"and self-weight; fields in {vtu} for ParaView (cell field part_kind: 0 panel, 1 wall).")
    if boxes is not None:
        text += " " + boxes["modelled"] + " " + boxes["not_modelled"]
    tables = ()
    kinds = s.get("by_part_kind") or {}
    if kinds:
        outside = any("max_von_mises_outside_discs_pa" in k for k in kinds.values())
        header = ("part kind", "elements", "max displacement [mm]", "max von Mises [MPa]") + (
            ("max von Mises clear of the discs [MPa]",) if outside else ()) + ("max utilisation",)
        krows = tuple(
            (name, fmt(k["elements"]), fmt(k["max_displacement_m"] * 1e3), fmt(k["max_von_mises_pa"] / 1e6))
            + ((fmt(k["max_von_mises_outside_discs_pa"] / 1e6) if k.get("max_von_mises_outside_discs_pa") is not None
                else "-",) if outside else ())
            + (fmt(k["max_utilisation"]),)
            for name, k in kinds.items())
        tables = (("stresses by part kind (largest over the kind's elements; utilisation = von Mises / design "
                   "strength)", header, krows),)
    return Section("Structural check (FEM)", rows=rows, figures=tuple(figs), tables=tables, text=text)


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
    targeted = "error_estimate" in a and "error_estimate" in b

    def both(fn):
        return fn(a), fn(b)

    rows = [
        ("analysed mass [kg]", *both(lambda x: fmt(x["analysed_mass_kg"]))),
        ("max displacement [mm]", *both(lambda x: fmt(x["max_deflection_m"] * 1e3))),
        ("deflection / limit", *both(lambda x: fmt(x["deflection_utilisation"]))),
        ("max von Mises [MPa]", *both(lambda x: fmt(x["max_von_mises_pa"] / 1e6))),
    ]
    if targeted:
        rows.append(("max von Mises outside the discs [MPa]", *both(lambda x: fmt(_stress_outside(x) / 1e6))))
    rows += [
        ("max utilisation", *both(lambda x: fmt(x["max_utilisation"]))),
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
                      fmt(v["extrapolated"]), f"{fmt(100 * v['gci'])} %", v["behaviour"])
                     for name, v in q.items())
    tables = (("mesh sequence", header, rows),
              ("error estimate (grid convergence index of the finest mesh)",
               ("quantity", "meshes", "safety factor", "observed order", "theoretical order",
                "extrapolated (SI)", "GCI", "behaviour"),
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
            + f"The chosen mesh is {'on' if c['on_front'] else 'not on'} the front.")
    return Section("Models: speed against error", text=text, tables=(("runs", header, rows),),
                   figures=(Figure("fig_models.png", "Error against wall time and DOFs for each model; "
                                   "star: the chosen mesh"),))


def _joint_section(run: Run, out: Path, view_size) -> Section | None:
    """The detailed sub-model of the most stressed joint region."""
    joint = run.outputs["joint"]
    if joint is None:
        return None
    if isinstance(joint, dict):
        return Section("Joint check (sub-model)", text=f"Not possible: {joint['skipped']}.")
    res, s = joint.result, joint.summary
    name = "fig_joint_von_mises.png"
    render_field(res.points, res.cells, out / name, scalars=res.point_data["von_mises_pa"] / 1e6,
                 label="von Mises [MPa]", title=f"Joint sub-model at vertex {s['vertex']}",
                 view=View("perspective", view_size))
    rows = (
        ("vertex / centre", f"{s['vertex']} at ({', '.join(fmt(c) for c in s['centre_m'])}) m"),
        ("cut radius / band left out", f"{fmt(s['radius_m'])} m / {fmt(s['band_m'])} m"),
        ("panels / bolt holes modelled", f"{len(s['faces'])} / {s['holes']}"),
        ("DOFs / mesh size", f"{fmt(s['dofs'])} / {fmt(s['mesh_size_m'])} m"),
        ("max von Mises: sub-model / global shell", f"{fmt(s['max_von_mises_pa'] / 1e6)} / "
         f"{fmt(s['global_max_von_mises_pa'] / 1e6)} MPa (ratio {fmt(s['stress_ratio_to_global'])})"),
        ("equilibrium error", fmt(s["equilibrium_error"])),
        ("time", f"{fmt(s['time_s']['total'])} s"),
    )
    return Section("Joint check (sub-model)", rows=rows, figures=(Figure(name, "von Mises stress in the "
                   "joint region, bolt holes included"),), text=s["kind"] + ". The global check does not "
                   "mesh the bolt holes; this sub-model resolves them at the most stressed joint whose "
                   "panels it can cut.")


# ---------------------------------------------------------------------- checks
def _grid_checks(run: Run) -> list[Check]:
    mesh = run.outputs["grid"].mesh
    chi = mesh.euler_characteristic
    return [Check("net topology: disc (Euler characteristic 1)", fmt(chi), "1", chi == 1)]


def _formfind_checks(run: Run) -> list[Check]:
    ff = run.outputs["formfind"]
    return [Check("form finding converged", fmt(ff.residual_rel), f"<= {fmt(ff.equilibrium.tol)}",
                  bool(ff.converged), f"{ff.method}, {ff.iterations_total} iterations")]


def _planarize_checks(run: Run) -> list[Check]:
    pl = run.outputs["planarize"]
    nonconvex = int(np.sum(pl.shape.nonconvex))
    bowties = int(np.sum(pl.shape.self_intersecting))
    return [
        Check("panels planar", fmt(pl.planarity.max()), f"<= {fmt(pl.tol)} (relative)", bool(pl.converged)),
        Check("no self-intersecting panel (bow-tie)", fmt(bowties), "0", bowties == 0,
              f"{nonconvex} non-convex panels (fabricable, but check them)" if nonconvex else ""),
    ]


def _fabricate_checks(run: Run) -> list[Check]:
    fab = run.outputs["fabricate"]
    return [Check("wall deviation e_dev", f"{fmt(fab.e_dev_max * 1e3)} mm",
                  f"<= {fmt(fab.edev_limit * 1e3)} mm", bool(fab.edev_pass),
                  "the joints must absorb this gap")]


def _fem_checks(run: Run) -> list[Check]:
    s = run.outputs["fem"].summary
    out = [
        Check("deflection", f"{fmt(s['max_deflection_m'] * 1e3)} mm",
              f"<= {fmt(s['deflection_limit_m'] * 1e3)} mm (span/{fmt(s['span_limit_ratio'])})",
              bool(s["deflection_ok"])),
        Check("stress utilisation", fmt(s["max_utilisation"]), "<= 1", bool(s["stress_ok"]),
              f"max von Mises {fmt(s['max_von_mises_pa'] / 1e6)} MPa"),
        Check("equilibrium: reactions balance the load", fmt(s["equilibrium_error"]),
              f"<= {fmt(s['equilibrium_limit'])}", bool(s["equilibrium_ok"])),
    ]
    if "error_estimate" in s:
        est, chosen = s["error_estimate"], s["chosen"]
        tols = est["tols"]
        q = est["quantities"]
        out.append(Check(
            "discretisation error estimate (GCI)",
            ", ".join(f"{_SHORT[k]} {fmt(100 * v['gci'])} %" for k, v in q.items()),
            ", ".join(f"{_SHORT[k]} <= {fmt(100 * tols[k])} %" for k in q),
            bool(est["tol_met"]), f"{chosen['model']}, {fmt(chosen['dofs'])} DOFs"))
    return out


def _joint_checks(run: Run) -> list[Check]:
    joint = run.outputs["joint"]
    if joint is None:
        return []
    if isinstance(joint, dict):
        return [Check("joint region utilisation (sub-model, holes)", "-", "<= 1", False,
                      f"not checked: {joint['skipped']}")]
    s = joint.summary
    strength = run.outputs["fem"].summary["structure"]["materials"][0]["strength_pa"]
    util = s["max_von_mises_pa"] / strength
    return [Check("joint region utilisation (sub-model, holes)", fmt(util), "<= 1", bool(util <= 1.0),
                  f"vertex {s['vertex']}, {fmt(s['max_von_mises_pa'] / 1e6)} MPa")]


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


SECTION_BUILDERS = (
    ("grid", _grid_section),
    ("formfind", _formfind_section),
    ("planarize", _planarize_section),
    ("fabricate", _fabricate_section),
    ("fem", _fem_section),
    ("panels", _panels_section),
    ("fem", _accuracy_section),
    ("compare", _compare_section),
    ("joint", _joint_section),
)


def build_report(scene: Scene, run: Run, out: Path, *, total_time: float) -> dict[str, Path]:
    """Render the figures, assemble the content and write report.html / report.pdf."""
    view_size = tuple(scene.report.image_size)
    checks = run_checks(run)
    sections = [_scene_section(scene)]
    for stage, builder in SECTION_BUILDERS:
        if stage in run.outputs:
            log.info("report: %s section", stage)
            section = builder(run, out, view_size)
            if section is not None:
                sections.append(section)
    timing_rows = tuple(
        (name, f"{t:.2f}", "cached" if run.cached.get(name) else "computed", run.keys[name])
        for name, t in run.times.items()
    )
    sections.append(Section("Timings", tables=(("stages", ("stage", "time [s]", "source", "cache key"), timing_rows),),
                            text=f"Total wall time {total_time:.1f} s."))
    prov = [("scene", scene.source or scene.name), ("scene hash (sha256)", scene.digest),
            ("date", _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"))]
    prov += [(f"version: {k}", v) for k, v in versions().items()]
    content = ReportContent(
        title=f"hexfem engineering report: {scene.name}",
        subtitle=scene.description,
        checks=tuple(checks),
        sections=tuple(sections),
        provenance=tuple(prov),
    )
    return write_report(content, out, pdf=scene.report.pdf)





def run_metrics(scene: Scene, run: Run) -> dict:
    """The figures a designer compares variants by (None where a stage did not run).

    Keys: panels, rise_m, mass_kg (bill of materials, or the analysed panels without
    fabrication), analysed_mass_kg (what the analysis carries: the panel boxes' mass, or the
    panels' alone with analysis.walls = false), max_utilisation, max_deflection_m,
    deflection_limit_m, e_dev_max_m, planarity_max, passed (every check of the report).
    """
    out: dict = dict.fromkeys(("panels", "rise_m", "mass_kg", "analysed_mass_kg", "max_utilisation",
                               "max_deflection_m", "deflection_limit_m", "e_dev_max_m", "planarity_max"))
    o = run.outputs
    if "grid" in o:
        out["panels"] = int(o["grid"].mesh.n_faces)
    if "formfind" in o:
        out["rise_m"] = float(o["formfind"].max_height_m)
    if "planarize" in o:
        out["planarity_max"] = float(o["planarize"].planarity.max())
    if "fem" in o:
        s = o["fem"].summary
        out["mass_kg"] = float(s["structure"]["mass_kg"])
        out["analysed_mass_kg"] = float(s["structure"]["mass_kg"])
        out["max_utilisation"] = float(s["max_utilisation"])
        out["max_deflection_m"] = float(s["max_deflection_m"])
        out["deflection_limit_m"] = float(s["deflection_limit_m"])
    if "fabricate" in o:
        from hexfem.fabrication import bill_of_materials

        out["e_dev_max_m"] = float(o["fabricate"].e_dev_max)
        out["mass_kg"] = float(bill_of_materials(o["fabricate"])["total_mass_kg"])
    out["passed"] = all(c.passed for c in run_checks(run))
    return out
