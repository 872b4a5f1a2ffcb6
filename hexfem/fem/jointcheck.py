"""The joint check of panel boxes: every bolt of every wall pair and every screw of every joint.

For each ULS combination the forces through the connections (:mod:`hexfem.fem.joints`) are
shared out to the bolts of each bolted wall pair and to the screws by which each box meets its
joint (:func:`hexfem.fem.connections.bolt_forces`, :func:`~hexfem.fem.connections.screw_forces`)
and checked against their design resistances (:mod:`hexfem.fem.connections`). A joint's
utilisation is the largest of its screws' and of the bolts nearest to it on its edges; the
check is the largest over all joints and combinations. With screwed joints (:mod:`hexfem.fem.screwed`)
every screw's force is its spring's force in the global solution, checked against the same PETG
bearing resistance; the bolt lines are cut as with rigid joints.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..materials import K_MOD_PLYWOOD
from .connections import (PLYWOOD_CONNECTION, BoltCapacity, JointCapacity, bolt_capacity, bolt_forces,
                          screw_forces)
from .joints import box_cuts
from .screwed import fitted_screws

__all__ = ["JointCheck", "check_joints", "check_analysis_joints", "analysis_solutions"]

log = logging.getLogger("hexfem")


@dataclass(frozen=True, eq=False)
class JointCheck:
    """The connections of panel boxes checked under a set of solutions.

    Attributes
    ----------
    utilisation : float
        The governing utilisation (bolts and screws, every combination).
    summary : dict
        JSON-ready (results.json ``joints``): 'method', 'capacities', 'by_combination',
        'governing' (combination, vertex, utilisation, what governs), 'joints' and 'edges'
        (forces, moments and utilisations under the governing combination).
    bolt_utilisation, joint_utilisation : dict
        By combination: (L,) per bolt line (largest over its bolts), (J,) per joint.
    submodel : JointSubmodel or dict or None
        The solid sub-model of the governing joint when one was run
        (:func:`hexfem.fem.boxsubmodel.box_joint_submodel`), or {'skipped': why}.
    """

    utilisation: float
    summary: dict = field(default_factory=dict)
    bolt_utilisation: dict = field(default_factory=dict)
    joint_utilisation: dict = field(default_factory=dict)
    submodel: object = None


def _k_mod(boxes, duration: str) -> float:
    from .design import _k_mod as panel_k_mod

    k = panel_k_mod(boxes.structure, duration)
    return K_MOD_PLYWOOD[2][duration] if k is None else k  # service class 2: a sheltered outdoor structure


def check_analysis_joints(fab, boxes, analysis, loads=None, *, property_class: str = "8.8") -> JointCheck:
    """:func:`check_joints` under every ULS combination of an :class:`~hexfem.fem.analysis.Analysis`
    (its load set), or under the loads it was solved for (``loads``) when it has none."""
    solutions, durations = analysis_solutions(analysis, boxes.structure, loads)
    return check_joints(fab, boxes, solutions, durations=durations, property_class=property_class)


def analysis_solutions(analysis, structure, loads=None) -> tuple[dict, dict]:
    """By ULS combination of an analysis: ((FemResult, loads), load duration); the analysed loads alone
    (name 'loads') when it has no load set."""
    multi = getattr(analysis, "load_set", None)
    if multi is not None:
        ls = multi.load_set
        combos = ls.of("uls") or ls.combinations
        return ({c.name: (multi.results[c.name], ls.resolve(c, structure)) for c in combos},
                {c.name: ls.duration(c) for c in combos})
    if loads is None:
        raise InputError("the joint check of an analysis without a load set needs the loads it was solved for")
    from .design import _as_case

    return {"loads": (analysis.result, loads)}, {"loads": _as_case(loads).duration}


def _geometry(fab, boxes):
    """Bolt rows of the interior edges and screws of every (joint, box) pair."""
    net = boxes.net
    walls = fab.parts.walls
    ef = np.asarray(net.edge_faces)
    interior = np.flatnonzero(net.edge_face_count == 2)
    wh = walls.holes
    is_bolt = wh.kind == "bolt"
    corners = np.asarray(walls.corners, float)
    centres = corners.mean(axis=1)
    rows = {}
    for e in interior:
        sel = is_bolt & (wh.part == e)
        pts = np.asarray(wh.center[sel], float)
        i, j = net.edges[e]
        along = net.vertices[j] - net.vertices[i]
        along /= np.linalg.norm(along)
        c = pts.mean(axis=0) if len(pts) else centres[e]
        centres[e] = c
        n = np.asarray(walls.normal[e], float)
        if (net.face_centroids[ef[e, 0]] - c) @ n < 0:
            n = -n
        z_hat = np.cross(n, along)
        top = 0.5 * (corners[e, 0] + corners[e, 1])
        bottom = 0.5 * (corners[e, 2] + corners[e, 3])
        rows[int(e)] = {"bolts": pts, "along": along, "toward_a": n,
                        "top_z": float((top - c) @ z_hat), "bottom_z": float((bottom - c) @ z_hat)}
    sc = fitted_screws(fab)
    joints = fab.parts.joints
    screws = {}
    for i in range(len(sc["joint"])):
        jj, s = int(sc["joint"][i]), int(sc["side"][i])
        k = int(joints.sides[jj])
        jp = joints.points[joints.point_offsets[jj]: joints.point_offsets[jj + 1]]
        face = np.array([jp[0], jp[1 + s], jp[1 + (s + 1) % k]])
        screws.setdefault((int(sc["vertex"][i]), int(sc["box"][i])), []).append((sc["aperture"][i], sc["axis"][i], s,
                                                                                  face))
    # per box at a joint: its joined screws, their mean axis and the face holding most of them (its outer triangle)
    out = {}
    for key, v in screws.items():
        faces = [x[2] for x in v]
        most = max(set(faces), key=faces.count)
        out[key] = (np.array([x[0] for x in v]), np.mean([x[1] for x in v], axis=0),
                    next(x[3] for x in v if x[2] == most))
    return rows, out, centres, sc["unjoined"]


def check_joints(fab, boxes, solutions: dict, *, durations: dict, property_class: str = "8.8") -> JointCheck:
    """Check every bolt and screw of the panel boxes under each solution.

    Parameters
    ----------
    fab : Fabrication
        The fabrication the boxes were built from (bolt holes, joints and their screws).
    boxes : PanelBoxes
    solutions : dict
        By combination name: (FemResult, loads) of a shell solution on one mesh and the loads
        it was solved for.
    durations : dict
        By combination name: its shortest load duration (EN 1995-1-1 3.1.3), for k_mod.
    property_class : str
        Bolt property class (EN 1993-1-8 Table 3.1).
    """
    t0 = time.perf_counter()
    if not solutions:
        raise InputError("the joint check needs at least one solution")
    rows, screws, centres, unjoined = _geometry(fab, boxes)
    first = next(iter(solutions.values()))[0]
    cuts = box_cuts(boxes, first, bolt_centres=centres)
    ply = float(fab.parts.walls.thickness)
    hole = float(np.max(fab.parts.walls.holes.diameter[fab.parts.walls.holes.kind == "bolt"], initial=0.0)
                 or fab.options.get("hole_diameter", 0.007))
    jcap = JointCapacity.of(float(fab.options.get("screw_diameter", 0.004)), float(fab.parts.joints.thickness))
    net = boxes.net
    jb = boxes.structure.joint_bodies
    by_pair = {}
    if jb is not None:
        for i, key in enumerate(zip(jb.vertex[jb.joint].tolist(), jb.box.tolist())):
            by_pair.setdefault(key, []).append(i)
        by_pair = {k: np.asarray(v, np.int64) for k, v in by_pair.items()}
    by_comb, bolt_u, joint_u, detail = {}, {}, {}, {}
    caps = {}
    for name, (res, loads) in solutions.items():
        k_mod = _k_mod(boxes, durations[name])
        cap: BoltCapacity = bolt_capacity(hole_diameter=hole, ply_thickness=ply, k_mod=k_mod,
                                          property_class=property_class)
        caps[name] = cap
        cf = cuts.forces(res.displacement, res.point_data["rotation"], loads, res.reactions,
                         res.point_data.get("reaction_moment"))
        edges_out, bu = [], np.zeros(len(cf.edge))
        nearest_u = {}
        for li, e in enumerate(cf.edge):
            g = rows[int(e)]
            if len(g["bolts"]) == 0:
                bu[li] = np.inf
                edges_out.append({"edge": int(e), "boxes": cf.edge_boxes[li].tolist(), "bolts": 0,
                                  "force_n": cf.edge_force[li].tolist(), "moment_nm": cf.edge_moment[li].tolist(),
                                  "utilisation": None, "note": "no bolts: the wall pair is not connected"})
                continue
            shear, tension = bolt_forces(cf.edge_force[li], cf.edge_moment[li], g["bolts"], along=g["along"],
                                         toward_a=g["toward_a"], top_z=g["top_z"], bottom_z=g["bottom_z"])
            u = cap.utilisation(shear, tension)
            bu[li] = float(u["bolt"].max())
            worst_check = max((k for k in u if k != "bolt"), key=lambda k: float(u[k].max()))
            F, M = cf.edge_force[li], cf.edge_moment[li]
            z_hat = np.cross(g["toward_a"], g["along"])
            local = lambda x: [float(x @ g["along"]), float(x @ z_hat), float(x @ g["toward_a"])]  # noqa: E731
            edges_out.append({
                "edge": int(e), "boxes": cf.edge_boxes[li].tolist(), "bolts": int(len(shear)),
                "force_n": F.tolist(), "moment_nm": M.tolist(),
                "force_local_n": local(F), "moment_local_nm": local(M),
                "bolt_shear_n": shear.tolist(), "bolt_tension_n": tension.tolist(),
                "utilisation": bu[li], "governing_check": worst_check})
            i, j = net.edges[e]
            for vtx in (i, j):
                near = int(np.argmin(np.linalg.norm(g["bolts"] - net.vertices[vtx], axis=1)))
                nearest_u[int(vtx)] = max(nearest_u.get(int(vtx), 0.0), float(u["bolt"][near]))
        # screws, per joint
        ju = {}
        joints_out = {}
        for k in range(len(cf.pair_vertex)):
            v, b = int(cf.pair_vertex[k]), int(cf.pair_box[k])
            rec = joints_out.setdefault(v, {"vertex": v, "boxes": [], "screw_utilisation": 0.0})
            entry = {"box": b, "force_n": cf.pair_force[k].tolist(), "moment_nm": cf.pair_moment[k].tolist()}
            group = screws.get((v, b))
            if cf.screw_force is not None:  # screwed joints: the springs' forces are the screws' forces
                sel = by_pair.get((v, b), np.zeros(0, np.int64))
                mag = np.linalg.norm(cf.screw_force[sel], axis=1)
                axial = np.abs(np.einsum("ij,ij->i", cf.screw_force[sel], jb.axis[sel]))
                su = float(mag.max(initial=0.0) / jcap.f_b_rd)
                entry |= {"screws": int(sel.size), "screw_force_n": mag.tolist(), "screw_axial_n": axial.tolist(),
                          "utilisation": su}
            elif group is None:
                entry["screws"] = 0
                entry["note"] = "no screw joins this box to the joint (none reaches a pilot hole in its walls)"
                su = 0.0 if np.linalg.norm(cf.pair_force[k]) == 0 else np.inf
            else:
                pts, axis, face = group
                f, contact = screw_forces(cf.pair_force[k], cf.pair_moment[k], pts, net.vertices[v], axis=axis,
                                          face=face)
                mag = np.linalg.norm(f, axis=1)
                su = float(mag.max() / jcap.f_b_rd)
                entry |= {"screws": int(len(pts)), "screw_force_n": mag.tolist(),
                          "moment_by_contact_nm": contact["moment_nm"], "contact_lever_m": contact["lever_m"],
                          "contact_tension_n": contact["tension_n"], "torsion_not_carried_nm": contact["torsion_nm"],
                          "utilisation": su}
            rec["boxes"].append(entry)
            rec["screw_utilisation"] = max(rec["screw_utilisation"], su)
        if cf.point_vertex is not None:  # what passes through the vertex point each box shares with the others
            for k in range(len(cf.point_vertex)):
                v = int(cf.point_vertex[k])
                if v in joints_out:
                    joints_out[v].setdefault("vertex_point", []).append(
                        {"box": int(cf.point_box[k]), "force_n": cf.point_force[k].tolist(),
                         "moment_nm": cf.point_moment[k].tolist()})
        for i_j, v in enumerate(cf.joint_vertex):
            v = int(v)
            if cf.screw_force is not None and v not in joints_out:
                continue  # screwed: a vertex without a joint body (no joint there)
            rec = joints_out.setdefault(v, {"vertex": v, "boxes": [], "screw_utilisation": 0.0})
            rec["external_n"] = cf.joint_external[i_j, :3].tolist()
            rec["reaction_n"] = cf.joint_reaction[i_j, :3].tolist()
            rec["bolt_utilisation"] = nearest_u.get(v, 0.0)
            rec["utilisation"] = max(rec["screw_utilisation"], rec["bolt_utilisation"])
            ju[v] = rec["utilisation"]
        bolt_u[name] = bu
        joint_u[name] = ju
        gv = max(ju, key=ju.get) if ju else None
        ge = int(cf.edge[int(np.argmax(bu))]) if bu.size else None
        by_comb[name] = {"k_mod": k_mod, "duration": durations[name],
                         "max_bolt_utilisation": float(bu.max(initial=0.0)),
                         "max_screw_utilisation": float(max((r["screw_utilisation"] for r in joints_out.values()),
                                                            default=0.0)),
                         "governing_edge": ge, "governing_vertex": gv,
                         "utilisation": float(max(ju.values(), default=0.0)),
                         **cf.diagnostics}
        detail[name] = (edges_out, [joints_out[v] for v in sorted(joints_out)])
    gname = max(by_comb, key=lambda n: by_comb[n]["utilisation"])
    g = by_comb[gname]
    jrec = next(r for r in detail[gname][1] if r["vertex"] == g["governing_vertex"]) if g["governing_vertex"] is not None else {}
    what = "bolts" if jrec.get("bolt_utilisation", 0.0) >= jrec.get("screw_utilisation", 0.0) else "screws"
    cap = caps[gname]
    screwed = jb is not None
    summary = {
        "joints_model": "screwed" if screwed else "rigid",
        "method": ("forces through every bolted wall pair from the global shell solution, cut into panel-box free "
                   "bodies (hexfem.fem.joints), bolts as an elastic group per wall pair (hexfem.fem.connections); "
                   "every screw's force the force of its spring in the global model, whose joints are rigid bodies "
                   "on their fitted screws (hexfem.fem.screwed), checked against the PETG bearing resistance"
                   if screwed else
                   "forces through every bolted wall pair and every joint from the global shell solution, cut into "
                   "panel-box free bodies (hexfem.fem.joints); bolts as an elastic group per wall pair, screws as "
                   "an elastic group per box at its joint (hexfem.fem.connections)"),
        "capacities": {"bolt": cap.to_dict(), "plywood": {"rho_k_kg_m3": PLYWOOD_CONNECTION.rho_k,
                                                         "f_c90_k_pa": PLYWOOD_CONNECTION.f_c90_k,
                                                         "source": PLYWOOD_CONNECTION.source,
                                                         "ply_thickness_m": ply},
                       "joint": jcap.to_dict(), "hole_diameter_m": hole},
        "screws_without_pilot": unjoined,
        "by_combination": by_comb,
        "governing": {"combination": gname, "vertex": g["governing_vertex"], "utilisation": g["utilisation"],
                      "governed_by": what, "edge": g["governing_edge"],
                      "max_bolt_utilisation": g["max_bolt_utilisation"],
                      "max_screw_utilisation": g["max_screw_utilisation"]},
        "joints": detail[gname][1],
        "edges": detail[gname][0],
        "time_s": time.perf_counter() - t0,
    }
    log.info("joint check: %d wall pairs, %d joints, %d combinations; governing %.3g at vertex %s (%s, %s)",
             len(rows), len(detail[gname][1]), len(solutions), g["utilisation"], g["governing_vertex"], what, gname)
    return JointCheck(utilisation=float(g["utilisation"]), summary=summary, bolt_utilisation=bolt_u,
                      joint_utilisation=joint_u)
