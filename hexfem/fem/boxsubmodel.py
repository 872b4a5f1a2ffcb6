"""Joint sub-model of panel boxes: the walls and panel pieces around one node axis as a solid, driven by the shell.

What it contains: the panels at the vertex cut by a circle of radius R about it (in each
panel's plane), the walls under the vertex's edges cut at R along the edge over their full
height, with the fabrication's bolt and pilot holes that lie clear of the cut; as a thin
solid of quadratic tetrahedra (one prism layer per thickness), the walls tied to the panels at
the T-junctions and to each other at the axis (:func:`hexfem.fem.solid.tie_matrix`, as the
global solid model of panel boxes ties them). The printed joint itself is not modelled (the
global model makes it rigid: here the walls meet on their common axis). Boundary: the global
shell's displacement and rotation on the cut (the panel arcs and the wall sections), the
region's own weight and loads inside. Stresses are read at least ``band`` (default two
thicknesses or two elements) from the cut, where the prescribed shell kinematics disturb the
solid (:mod:`hexfem.fem.submodel`).
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ..errors import InputError
from ..net.polymesh import PolyMesh
from .submodel import (HOLE_GRADING, JointSubmodel, _cut_equilibrium_error, _driven_by_shell, _holes_in, _mesh_pieces,
                       _nodal_von_mises, _region_system, corner_sector, segment_distance, submodel_sizes)

__all__ = ["box_joint_submodel", "box_holes"]

log = logging.getLogger("hexfem")


def box_holes(fab, boxes) -> dict:
    """The fabrication's panel and wall holes on the faces of the boxes' structure (centre, diameter, part, kind)."""
    nf = boxes.net.n_faces
    ph, wh = fab.parts.panels.holes, fab.parts.walls.holes
    face_of_edge = np.full(boxes.net.n_edges, -1, dtype=np.int64)
    we = np.asarray(boxes.wall_edge)
    face_of_edge[we[::-1]] = nf + np.arange(len(we))[::-1]  # a split wall: its first triangle
    return {"center": np.concatenate([ph.center, wh.center]), "diameter": np.concatenate([ph.diameter, wh.diameter]),
            "part": np.concatenate([ph.part, face_of_edge[wh.part]]),
            "kind": np.concatenate([ph.kind, wh.kind])}


def _pieces(boxes, v: int, R: float, arc_step: float):
    st = boxes.structure
    mesh, net = st.mesh, boxes.net
    nf = net.n_faces
    b = int(boxes.axis_bottom[v])
    if b < 0:
        raise InputError(f"the walls at vertex {v} do not meet on one axis; the box sub-model needs a shared axis")
    centre = mesh.vertices[v]
    verts = [centre, mesh.vertices[b]]
    lo, hi = mesh.bounding_box
    tol = 1e-9 * (float(np.max(hi - lo)) or 1.0)
    top = {}

    def top_point(w):
        if w not in top:
            d = mesh.vertices[w] - centre
            length = float(np.linalg.norm(d))
            if R > 0.8 * length:
                raise InputError(f"radius={R:.4g} m is too large for vertex {v}: its edge to vertex {w} is "
                                 f"{length:.4g} m long (use at most 0.8 of the shortest edge)")
            top[w] = len(verts)
            verts.append(centre + R * d / length)
        return top[w]

    polys, src, cuts = [], [], []
    n = mesh.face_normals
    for f in range(nf):
        loop = list(net.faces[f])  # the net's panel (the structure's may carry its walls' corners too)
        if v not in loop:
            continue
        i = loop.index(v)
        p1, p2 = top_point(loop[(i + 1) % len(loop)]), top_point(loop[i - 1])
        ids, seg = corner_sector(verts, centre, p1, p2, n[f], R, arc_step, face=f, vertex=v)
        polys.append(ids)
        src.append(f)
        cuts += seg
    screwed = getattr(boxes, "screwed", False)
    for k, e in enumerate(np.asarray(boxes.wall_edge)):
        f = nf + k
        loop = list(mesh.faces[f])
        if screwed:  # the walls stop short of the axis: the sub-model's wall is the fabrication's quad to it
            if v not in net.edges[e]:
                continue
            if len(loop) != 4:
                raise InputError(f"the wall of edge {e} at vertex {v} is twisted (meshed as two triangles); the box "
                                 "sub-model needs planar walls (exact node axes)")
            c = np.asarray(boxes.wall_corners[e], float)
            first = int(net.edges[e][0]) == v
            w = int(net.edges[e][1] if first else net.edges[e][0])
            b_at, bw_at = (c[3], c[2]) if first else (c[2], c[3])
            if np.linalg.norm(b_at - mesh.vertices[b]) > tol:
                raise InputError(f"the walls at vertex {v} do not meet on one axis; the box sub-model needs a shared axis")
            L = float(np.linalg.norm(mesh.vertices[w] - centre))
            pt = top_point(w)
            pb = len(verts)
            verts.append(mesh.vertices[b] + (R / L) * (bw_at - b_at))
            poly = [0, pt, pb, 1] if first else [pt, 0, 1, pb]  # v_i, v_j, bottom_j, bottom_i of the net edge
            i0 = mesh.vertices[net.edges[e][0]]
            i1 = mesh.vertices[net.edges[e][1]]
            # the structure's wall runs the other way round: keep its orientation
            same = np.linalg.norm(mesh.vertices[loop[0]] - i0) < np.linalg.norm(mesh.vertices[loop[0]] - i1)
            polys.append(poly if same else poly[::-1])
            src.append(f)
            cuts.append((verts[pt], verts[pb]))
            continue
        if v not in loop:
            continue
        # the wall's bottom at the axis: the shared one (rigid joints), or its own at the same place (screwed:
        # the sub-model joins the walls on the axis, a rigid junction)
        own = [q for q in loop if q != v and np.linalg.norm(mesh.vertices[q] - mesh.vertices[b]) <= tol]
        if len(loop) != 4 or not own:
            raise InputError(f"the wall of edge {e} at vertex {v} is twisted (meshed as two triangles); the box "
                             "sub-model needs planar walls (exact node axes)")
        bq = own[0]
        w = int(net.edges[e][1] if net.edges[e][0] == v else net.edges[e][0])
        bw = next(q for q in loop if q not in (v, bq, w))
        L = float(np.linalg.norm(mesh.vertices[w] - centre))
        pt = top_point(w)
        pb = len(verts)
        verts.append(mesh.vertices[b] + (R / L) * (mesh.vertices[bw] - mesh.vertices[b]))
        polys.append([{v: 0, bq: 1, w: pt, bw: pb}[q] for q in loop])
        src.append(f)
        cuts.append((verts[pt], verts[pb]))
    pieces = PolyMesh.from_faces(np.asarray(verts), polys)
    return pieces, np.asarray(src, dtype=np.int64), np.asarray(cuts), b


def _with_edge_pairs(mid, pieces: PolyMesh):
    """The mid-surface with its triangle sides on the pieces' edges named (for the junction split)."""
    from dataclasses import replace

    tri = mid.triangles
    sides = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    sides = np.unique(sides, axis=0)
    pa, pb = mid.points[sides[:, 0]], mid.points[sides[:, 1]]
    lo, hi = pieces.bounding_box
    tol = 1e-7 * float(np.max(hi - lo))
    pairs, owner = [], []
    for e, (i, j) in enumerate(pieces.edges):
        a, b = pieces.vertices[i], pieces.vertices[j]
        ab = b - a
        ll = float(ab @ ab)
        on = np.ones(len(sides), dtype=bool)
        for x in (pa, pb):
            s = np.clip((x - a) @ ab / ll, 0.0, 1.0)
            on &= np.linalg.norm(x - (a + s[:, None] * ab), axis=1) <= tol
        pairs.append(sides[on])
        owner.append(np.full(int(on.sum()), e, dtype=np.int64))
    return replace(mid, edge_pairs=np.concatenate(pairs), edge_of_pair=np.concatenate(owner))


def box_joint_submodel(boxes, global_result, vertex: int, *, loads=None, holes=None, radius: float | None = None,
                       mesh_size: float | None = None, band: float | None = None,
                       arc_step_deg: float = 10.0, hole_grading: float = HOLE_GRADING) -> JointSubmodel:
    """Solve the displacement-driven solid sub-model of the walls and panels around one joint (module docstring).

    Parameters
    ----------
    boxes : PanelBoxes
        The structure of the global analysis.
    global_result : FemResult
        Its shell result: the cut's prescribed motion.
    vertex : int
        The net vertex whose node axis is the centre.
    loads : optional
        The loads the global result was solved for (``Loads``, ``LoadCase`` or ``FaceLoads``);
        default self-weight.
    holes : dict, optional
        Holes to model (:func:`box_holes`): centre, diameter, part (the structure's face).
    radius, mesh_size, band, arc_step_deg, hole_grading
        As for :func:`hexfem.fem.submodel.joint_submodel` (the radius also the length of the
        wall pieces along their edges).
    """
    from dataclasses import replace

    from skfem import Basis, ElementTetP2, MeshTet

    from .boxes import PanelBoxes
    from .problem import Loads
    from .results import FemResult
    from .solid import solid_nodes, tie_matrix
    from .solid_mesh import extrude_mid_surface, junction_edges, part_normals, split_junctions

    t_start = time.perf_counter()
    if not isinstance(boxes, PanelBoxes):
        raise InputError(f"boxes must be the PanelBoxes of the analysis, got {type(boxes).__name__}")
    st, net = boxes.structure, boxes.net
    if not (0 <= int(vertex) < net.n_vertices):
        raise InputError(f"vertex={vertex!r} is not a vertex of the net (0 .. {net.n_vertices - 1})")
    v = int(vertex)
    loads = Loads() if loads is None else loads
    at = np.any(net.edges == v, axis=1)
    shortest = float(np.min(net.edge_lengths[at]))
    R = 0.5 * shortest if radius is None else float(radius)
    if not (np.isfinite(R) and R > 0):
        raise InputError(f"radius={radius!r} must be a positive length in m")
    timings = {}
    t0 = time.perf_counter()
    pieces, src, cuts, b = _pieces(boxes, v, R, np.radians(arc_step_deg))
    thick = st.thickness[src]
    kind = st.kind[src]
    h, band, grading = submodel_sizes(thick, R, mesh_size=mesh_size, band=band, hole_grading=hole_grading)
    centre = st.mesh.vertices[v]
    hc, hr, hf = _holes_in(holes, pieces, src, st, centre, R, band)
    hole_kind = []
    if holes is not None and len(hc):
        allc = np.asarray(holes["center"], float)
        for c in hc:  # the kind of each modelled hole (its centre was moved onto the mid-plane)
            hole_kind.append(str(np.asarray(holes["kind"])[int(np.argmin(np.linalg.norm(allc - c, axis=1)))]))
    mid = _with_edge_pairs(_mesh_pieces(pieces, mesh_size=h, holes=(hc, hr, hf), hole_grading=grading), pieces)
    junctions = None
    if junction_edges(pieces, kind):
        mid, junctions = split_junctions(mid, pieces, kind)
    solid = extrude_mid_surface(mid, part_normals(pieces, kind), thick, layers=1)
    if junctions is not None:
        solid = replace(solid, junctions=junctions)
    tm = MeshTet(np.ascontiguousarray(solid.points.T), np.ascontiguousarray(solid.tets.T))
    sb = Basis(tm, ElementTetP2(), intorder=2)
    nodes = solid_nodes(solid, tm, sb)
    tie = None
    tied = np.zeros(sb.N, dtype=bool)
    if junctions is not None:
        P, tied, _ = tie_matrix(solid, tm, sb, nodes, order=2)
        tie = (P, tied)
    timings["mesh"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    K, f, lam, mu, mat = _region_system(loads, st, src, solid, tm, sb, thick)
    applied = f.sum(axis=0)
    timings["assemble"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    proj = nodes.proj
    on_cut, u, lin = _driven_by_shell(K, f, nodes, cuts, R, global_result, tie=tie, tied=tied)
    timings["solve"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    r = K @ u - f.ravel()
    if tie is not None:
        import scipy.sparse as sp

        r = sp.kron(tie[0], sp.identity(3), format="csr").T @ r  # tie forces passed on to their masters
    r = r.reshape(-1, 3)
    r[~(on_cut & ~tied)] = 0.0
    u3 = u.reshape(-1, 3)
    vm_c, vm_nodes = _nodal_von_mises(tm, sb, u3, lam, mu)
    timings["post"] = time.perf_counter() - t0

    axis = np.array([[centre, st.mesh.vertices[b]]])
    inner = segment_distance(proj, axis) <= R - band
    node_kind = np.full(sb.N, -1)
    node_kind[sb.element_dofs] = kind[solid.tet_part][None, :]  # element_dofs is (10, elements)
    from .adapt import von_mises_nodal

    gvm = von_mises_nodal(global_result)
    g_inner = segment_distance(np.asarray(global_result.points, float), axis) <= R - band
    sub_max = float(vm_nodes[inner].max()) if np.any(inner) else 0.0
    glob_max = float(gvm[g_inner].max()) if np.any(g_inner) else 0.0
    by_kind = {name: float(vm_nodes[inner & (node_kind == k)].max(initial=0.0)) for k, name in ((0, "panel"),
                                                                                              (1, "wall"))}
    hole_vm = []
    for c, rr in zip(hc, hr):
        near = np.linalg.norm(proj - c, axis=1) <= rr * 1.05
        hole_vm.append(float(vm_nodes[near].max()) if np.any(near) else 0.0)
    n_pan, n_wall = int(np.sum(kind == 0)), int(np.sum(kind != 0))
    kinds = {k: hole_kind.count(k) for k in sorted(set(hole_kind))}
    contains = (
        f"{n_pan} panel sectors (radius {R * 1e3:.0f} mm about the vertex) and {n_wall} wall pieces ({R * 1e3:.0f} "
        "mm along their edges, full height), "
        + (", ".join(f"{c} {k} hole{'s' if c != 1 else ''}" for k, c in kinds.items()) or "no hole")
        + " of the fabrication modelled (those clear of the cut band), walls tied to the panels at the "
        f"T-junctions and to each other at the axis ({int(tied.sum())} tied nodes); the printed joint itself is "
        + ("not modelled (the global model's joint is a rigid body on the screws' springs, its walls stopping a "
           "ply short of the axis; here the walls are the fabrication's quads joined on the axis, a rigid junction: "
           "stiffer there than the global model)"
           if getattr(boxes, "screwed", False) else
           "not modelled (rigid in the global model: the walls meet on their axis)")
        + "; boundary: the global shell's "
        "displacement and rotation on the cut (panel arcs, wall sections), the region's own loads inside (the "
        "joint's weight not applied)")
    res = FemResult(
        model="submodel-tetp2", points=nodes.points, cells={"tetra10": sb.element_dofs.T.copy()},
        displacement=u3, reactions=r, applied=applied, von_mises_max=sub_max,
        utilisation_max=float((vm_c.max(axis=1) / np.array([m.strength for m in st.materials])[mat]).max()),
        dofs=int(3 * sb.N), elements=int(tm.t.shape[1]),
        point_data={"von_mises_pa": vm_nodes, "prescribed": on_cut.astype(float), "zeta": nodes.zeta.copy(),
                    "checked": inner.astype(float)},
        cell_data={"von_mises_max_pa": vm_c.max(axis=1), "part": src[solid.tet_part]},
        timings=timings, solver=lin.to_dict())
    summary = {
        "kind": "displacement-driven solid sub-model of a panel-box joint (TetP2, one prism layer per thickness): "
                "the global shell's displacement and rotation prescribed on the cut, own loads inside",
        "contains": contains,
        "vertex": v, "centre_m": centre.tolist(), "radius_m": R, "band_m": band, "mesh_size_m": h,
        "hole_grading": grading,
        "faces": [int(x) for x in src], "panels": n_pan, "walls": n_wall,
        "holes": int(len(hc)), "holes_by_kind": kinds, "hole_diameters_m": (2 * hr).tolist(),
        "tied_nodes": int(tied.sum()), "dofs": res.dofs, "prescribed_nodes": int((on_cut & ~tied).sum()),
        "max_von_mises_pa": sub_max, "max_von_mises_by_kind_pa": by_kind,
        "global_max_von_mises_pa": glob_max,
        "stress_ratio_to_global": sub_max / glob_max if glob_max > 0 else None,
        "max_von_mises_at_holes_pa": hole_vm,
        "equilibrium_error": _cut_equilibrium_error(r, applied),
        "backward_error": lin.info.get("backward_error"),
        "time_s": dict(timings, total=time.perf_counter() - t_start),
    }
    log.info("box joint sub-model at vertex %d: R = %.3g m, %d DOFs, %d holes, %d tied nodes, max von Mises "
             "%.4g Pa (global %.4g Pa)", v, R, res.dofs, len(hc), int(tied.sum()), sub_max, glob_max)
    return JointSubmodel(vertex=v, centre=centre.copy(), radius=R, band=band, result=res, summary=summary)
