"""The report's joint check of panel boxes: one section (text, tables, a plan figure) and its check line."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hexfem.report.document import Check, Figure, Section
from hexfem.report.numbers import format_number as fmt

__all__ = ["box_joint_section", "box_joint_checks", "box_joint_metrics"]

_CHECK_NAMES = {
    "steel_shear": "bolt shear (EN 1993-1-8)", "steel_tension": "bolt tension (EN 1993-1-8)",
    "steel_combined": "bolt shear + tension (EN 1993-1-8)", "plywood_lateral": "plywood bearing (EN 1995-1-1 Johansen)",
    "plywood_axial": "washer bearing (EN 1995-1-1 8.5.2)", "plywood_combined": "plywood lateral + axial ((8.28))",
}


def _vec(x) -> str:
    return "(" + ", ".join(fmt(float(c)) for c in x) + ")"


def _norm(x) -> float:
    return float(np.linalg.norm(np.asarray(x, float)))


def box_joint_checks(jc) -> list[Check]:
    g = jc.summary["governing"]
    what = ("the bolts nearest to it" if g["governed_by"] == "bolts" else "the screws joining the boxes to it")
    return [Check("joints and bolted wall pairs: utilisation (bolts EN 1993-1-8 / EN 1995-1-1, PETG screws)",
                  fmt(jc.utilisation), "<= 1", bool(jc.utilisation <= 1.0),
                  f"joint at vertex {g['vertex']} under {g['combination']}, governed by {what}; largest bolt "
                  f"{fmt(g['max_bolt_utilisation'])}, largest screw {fmt(g['max_screw_utilisation'])}")]


def box_joint_metrics(jc) -> dict:
    g = jc.summary["governing"]
    return {"joint_utilisation": float(jc.utilisation), "joint_governing_vertex": g["vertex"],
            "joint_governing_combination": g["combination"]}


def _plan_figure(jc, net, path: Path) -> None:
    """Plan view: every bolted wall pair coloured by its bolts' utilisation, every joint by its own."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure as MplFigure

    s = jc.summary
    g = s["governing"]
    comb = g["combination"]
    bu = np.asarray(jc.bolt_utilisation[comb], float)
    ju = jc.joint_utilisation[comb]
    edges = [e["edge"] for e in s["edges"]]
    xy = np.asarray(net.vertices, float)[:, :2]
    vs = np.array(sorted(ju))
    jv = np.array([ju[v] for v in vs], float)
    finite = np.concatenate([bu[np.isfinite(bu)], jv[np.isfinite(jv)]])
    vmax = max(1.0, float(finite.max(initial=0.0)))  # a joint without a screw (inf) must not set the scale
    fig = MplFigure(figsize=(7.0, 6.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(111)
    ax.add_collection(LineCollection(xy[np.asarray(net.edges)[net.edge_face_count == 1]], colors="0.6",
                                     linewidths=1.0))
    lc = LineCollection(xy[np.asarray(net.edges)[edges]], cmap="viridis", linewidths=4.0)
    lc.set_array(np.minimum(bu, vmax))
    lc.set_clim(0.0, vmax)
    ax.add_collection(lc)
    ok = np.isfinite(jv)
    sc = ax.scatter(xy[vs[ok], 0], xy[vs[ok], 1], c=jv[ok], cmap="viridis", vmin=0.0, vmax=vmax, s=30,
                    edgecolors="k", linewidths=0.5, zorder=3)
    if not ok.all():
        ax.scatter(xy[vs[~ok], 0], xy[vs[~ok], 1], marker="x", c="r", s=40, linewidths=1.5, zorder=3,
                   label=f"{int((~ok).sum())} joints with a force but no screw to a box (utilisation inf)")
        ax.legend(loc="upper right", fontsize=8)
    if g["vertex"] is not None:
        ax.scatter(*xy[g["vertex"]], s=220, facecolors="none", edgecolors="r", linewidths=2.0, zorder=4)
    fig.colorbar(sc, ax=ax, label="utilisation")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{comb}: wall pairs (lines), joints (dots)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)


def box_joint_section(jc, net, out: Path, view_size=(800, 600)) -> Section:
    """The joint check of the panel boxes: method, capacities, the governing joint, the wall pairs."""
    s = jc.summary
    g = s["governing"]
    cap = s["capacities"]
    b, j, ply = cap["bolt"], cap["joint"], cap["plywood"]
    comb = g["combination"]
    name = "fig_joints_plan.png"
    _plan_figure(jc, net, out / name)
    text = (
        "What a joint carries, from the global shell solution: the model is cut into panel-box free bodies "
        "(each box its panel and half of each shared wall, since the two plies of a bolted wall pair move "
        "together in the model; a boundary wall whole). The force one box exerts on its neighbour across "
        "their bolt line (the wall's nodes off the node axes) and on each joint (the nodes of its axis) are "
        "the boxes' element forces K_e u_e less their loads, summed over the cut: resultants over whole cuts, "
        "which converge with the mesh although the stress at an axis bottom does not. Every joint's free body "
        f"balances to {fmt(s['by_combination'][comb]['joint_statics_error'])} (relative), every bolt line's "
        f"action and reaction to {fmt(s['by_combination'][comb]['edge_statics_error'])}. "
        f"Bolts: the walls of neighbouring boxes are two plies of {fmt(ply['ply_thickness_m'] * 1e3)} mm bolted "
        f"face to face, {b['size']} class {b['property_class']} in {fmt(cap['hole_diameter_m'] * 1e3)} mm holes "
        "(the fabrication's), one row along the top of each wall; the row's force and moment shared as an "
        "elastic bolt group (shear and torsion in the wall plane by the polar moment; the moment about the row "
        "by bolt tension and contact of the plies at the wall edge on the compressed side; friction not "
        "counted). Screws: each box meets its joint by the screws of the printed cup "
        f"({fmt(j['screw_diameter_m'] * 1e3)} mm screws in a {fmt(j['joint_thickness_m'] * 1e3)} mm PETG "
        "shell) whose pilot holes lie in its own wall plies (each screw placed to pass through its ply as "
        "built), a rigid elastic group over the axes it has a lever "
        "about; the moment about the line through its screws is checked as cup bearing (the face pressing at "
        "its far corner, the screws in tension; torsion about a single screw is not carried). "
        f"Screws without a pilot hole (not counted): {s.get('screws_without_pilot', 0)}. A joint's utilisation is the "
        "largest of its screws and of the bolts nearest to it on its edges; the check is the largest over "
        "all joints and ULS combinations. Not modelled: the joints' and bolts' flexibility (the global model "
        "joins everything rigidly, so the forces are shared as a rigid structure shares them), slip in the "
        "holes, the screws' embedment in the walls."
    )
    rows = (
        ("governing joint", f"vertex {g['vertex']} under {comb}: utilisation {fmt(g['utilisation'])}, governed by "
                            f"the {g['governed_by']}"),
        ("largest bolt / screw utilisation", f"{fmt(g['max_bolt_utilisation'])} (wall pair of edge {g['edge']}) / "
                                             f"{fmt(g['max_screw_utilisation'])}"),
        ("bolt, steel (EN 1993-1-8 Table 3.4, gamma_M2 = 1.25)",
         f"F_v,Rd {fmt(b['f_v_rd_n'])} N per shear plane, F_t,Rd {fmt(b['f_t_rd_n'])} N"),
        ("bolt in plywood (EN 1995-1-1 (8.6), (8.20), (8.30), gamma_M = 1.3)",
         f"F_v,Rd {fmt(b['f_lat_rd_n'])} N (mode {b['johansen_mode']}, k_mod {fmt(b['k_mod'])}, f_h,k "
         f"{fmt(b['f_h_k_pa'] / 1e6)} MPa), washer bearing F_ax,Rd {fmt(b['f_ax_rd_n'])} N (washers of 3 d, EN 1995-1-1 10.4.3)"),
        ("plywood values (assumptions)", ply["source"]),
        ("PETG around a screw (assumption)", f"F_b,Rd {fmt(j['f_b_rd_n'])} N = f_b,k / gamma_M x d x t; "
                                             f"{j['source']}"),
        ("time", f"{fmt(s['time_s'])} s"),
    )
    jrec = next((r for r in s["joints"] if r["vertex"] == g["vertex"]), None)
    tables = []
    if jrec is not None:
        jrows = tuple((str(e["box"]), _vec(e["force_n"]), fmt(_norm(e["force_n"])), _vec(e["moment_nm"]),
                       fmt(e.get("screws", 0)), ", ".join(fmt(f) for f in e.get("screw_force_n", [])) or "-",
                       fmt(e.get("moment_by_contact_nm", 0.0)), fmt(e.get("contact_tension_n", 0.0)),
                       fmt(e.get("utilisation", 0.0)))
                      for e in jrec["boxes"])
        tables.append((f"the governing joint (vertex {g['vertex']}, {comb}): what each box passes into it "
                       "(global axes; moment about the vertex)",
                       ("box", "force [N]", "|F| [N]", "moment [N m]", "screws", "screw forces [N]",
                        "moment by cup bearing [N m]", "its screw tension [N]", "utilisation"), jrows))
    worst = sorted((e for e in s["edges"] if e["utilisation"] is not None), key=lambda e: -e["utilisation"])[:8]
    erows = tuple((str(e["edge"]), f"{e['boxes'][0]} / {e['boxes'][1]}", _vec(e["force_local_n"]),
                   _vec(e["moment_local_nm"]), ", ".join(fmt(v) for v in e["bolt_shear_n"]),
                   ", ".join(fmt(v) for v in e["bolt_tension_n"]), fmt(e["utilisation"]),
                   _CHECK_NAMES[e["governing_check"]]) for e in worst)
    tables.append((f"the most utilised wall pairs under {comb}: force on box A from box B and moment about the "
                   "bolts' centre, in the wall's axes (along the edge, across it in the wall plane, normal "
                   "towards A)",
                   ("edge", "boxes A / B", "force [N]", "moment [N m]", "bolt shear [N]", "bolt tension [N]",
                    "utilisation", "governing check"), erows))
    crow = tuple((n, c["duration"], fmt(c["k_mod"]), fmt(c["max_bolt_utilisation"]),
                  fmt(c["max_screw_utilisation"]), str(c["governing_vertex"]))
                 for n, c in s["by_combination"].items())
    tables.append(("by ULS combination", ("combination", "load duration", "k_mod", "largest bolt",
                                          "largest screw", "governing joint"), crow))
    figures = [Figure(name, f"The connections in plan under {comb}: every bolted wall pair coloured by its most "
                            "utilised bolt, every joint by its utilisation; red ring: the governing joint. Colours "
                            "up to the largest utilisation (at least 1)")]
    sub = jc.submodel
    if isinstance(sub, dict):
        text += f" Sub-model of the governing joint: not possible ({sub['skipped']}); the check above does not rest on it."
    elif sub is not None:
        ss = sub.summary
        text += (f" Sub-model of the governing joint (vertex {ss['vertex']}, {comb}): {ss['kind']}. It contains "
                 f"{ss['contains']}. It shows the stress around the holes the global model does not mesh; the "
                 "check above does not rest on it (it checks every bolt and screw with the forces through them).")
        rows += (
            ("sub-model: DOFs / mesh size / cut radius / band left out",
             f"{fmt(ss['dofs'])} / {fmt(ss['mesh_size_m'] * 1e3)} mm / {fmt(ss['radius_m'] * 1e3)} mm / "
             f"{fmt(ss['band_m'] * 1e3)} mm"),
            ("sub-model: max von Mises away from the cut (panels / walls)",
             f"{fmt(ss['max_von_mises_by_kind_pa']['panel'] / 1e6)} / "
             f"{fmt(ss['max_von_mises_by_kind_pa']['wall'] / 1e6)} MPa; the global shell there "
             f"{fmt(ss['global_max_von_mises_pa'] / 1e6)} MPa (ratio {fmt(ss['stress_ratio_to_global'])})"),
            ("sub-model: largest at a hole / equilibrium error",
             f"{fmt(max(ss['max_von_mises_at_holes_pa'], default=0.0) / 1e6)} MPa / {fmt(ss['equilibrium_error'])}"),
        )
        from hexfem.report.render import View, render_field

        res = sub.result
        fig = "fig_joint_submodel.png"
        # coloured up to the largest stress of the part it checks (away from the cut); the band along
        # the cut, where the prescribed shell kinematics disturb the solid, saturates
        render_field(res.points, res.cells, out / fig, scalars=res.point_data["von_mises_pa"] / 1e6,
                     label="von Mises [MPa]", title=f"Joint sub-model at vertex {ss['vertex']}",
                     view=View("perspective", view_size), clim=(0.0, max(ss["max_von_mises_pa"] / 1e6, 1e-9)))
        figures.append(Figure(fig, f"von Mises stress in the sub-model of the governing joint ({ss['panels']} panel "
                                   f"pieces, {ss['walls']} wall pieces, {ss['holes']} holes); colours up to the "
                                   f"largest stress more than {fmt(ss['band_m'] * 1e3)} mm from the cut (the part "
                                   "it checks): the band along the cut saturates"))
    return Section("Joint check (connections)", text=text, rows=rows, tables=tuple(tables), figures=tuple(figures))
