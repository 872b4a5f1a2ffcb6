"""Where the joint cups overlap the wall plies: a counted fabrication finding (the node shape that avoids it is not built).

A cup's lateral edge (its fold) v_i -> p_s lies on the wall plane of edge e_s, and the box's ply
of that edge lies on the box's side of the plane, t_w thick. A lateral face of the cup leaves the
fold into the box at the dihedral angle psi to the wall plane, so its points at a distance rho
(in the face, square to the fold) lie rho sin psi from the plane: inside the ply while
rho sin psi < t_w. Along the whole fold (apex to base) the cup's face therefore runs inside the
ply over a strip of width min(t_w / sin psi, h), h the face's own height over the fold (the
outer surface; the shell's inner surface, the joint thickness further in, the same). Notching the
cup for the plies cuts it into one plate per box; notching the plies cuts each ply's end off
along the fold: a buildable node needs another shape (README, fabrication).
"""

from __future__ import annotations

import numpy as np

__all__ = ["cup_ply_overlap"]


def cup_ply_overlap(mesh, joints, plies, walls) -> dict:
    """Strip widths of every cup face inside the plies of its box at its two folds.

    Parameters
    ----------
    mesh : PolyMesh
        The net.
    joints : Joints
    plies : WallPlies or dict
        ``face``, ``edge`` of every ply, and ``thickness``.
    walls : Walls or dict
        ``normal`` of every wall plane (net edge).

    Returns
    -------
    dict
        ``width_m`` (J,) the widest strip of each joint (0: none), ``strips`` (S, 5) rows
        (joint, lateral face s, fold side 0 / 1 (lateral edge s / s + 1), ply, width [m]),
        ``count`` joints with a strip, ``max_m``, ``median_m`` over the strips.
    """
    get = (lambda o, k: o[k]) if isinstance(plies, dict) else getattr
    p_face, p_edge, t_w = np.asarray(get(plies, "face")), np.asarray(get(plies, "edge")), float(get(plies, "thickness"))
    w_normal = np.asarray(walls["normal"] if isinstance(walls, dict) else walls.normal)
    ply_of = {(int(f), int(e)): m for m, (f, e) in enumerate(zip(p_face, p_edge))}
    faces_of_vertex: dict = {}
    for f, face in enumerate(mesh.faces):
        for v in face:
            faces_of_vertex.setdefault(int(v), []).append(f)
    he_edge = mesh.halfedge_edge  # half-edge m is corner m of its face (face_offsets)
    face_edges = [set(he_edge[mesh.face_offsets[f]: mesh.face_offsets[f + 1]].tolist()) for f in range(mesh.n_faces)]
    rows = []
    width = np.zeros(joints.count)
    for j in range(joints.count):
        k = int(joints.sides[j])
        pts = joints.points[joints.point_offsets[j]: joints.point_offsets[j + 1]]
        apex, base = pts[0], pts[1: 1 + k]
        v = int(joints.vertex[j])
        for s in range(k):
            e0, e1 = int(joints.edge_of_side[j, s]), int(joints.edge_of_side[j, (s + 1) % k])
            box = _box_of(faces_of_vertex.get(v, []), face_edges, e0, e1)
            if box < 0:  # a face outside the structure (or beside a virtual side): no ply behind it
                continue
            a, b = base[s], base[(s + 1) % k]
            n = np.cross(a - apex, b - apex)
            n /= np.linalg.norm(n)
            for side, (e, fold_end, other) in enumerate(((e0, a, b), (e1, b, a))):
                m = ply_of.get((box, e))
                if e < 0 or m is None:
                    continue
                sin_psi = float(np.linalg.norm(np.cross(n, w_normal[e])))
                line = (fold_end - apex) / np.linalg.norm(fold_end - apex)
                rel = other - apex
                height = float(np.linalg.norm(rel - (rel @ line) * line))
                wd = height if sin_psi <= t_w / max(height, 1e-300) else t_w / sin_psi
                rows.append((j, s, side, m, wd))
                width[j] = max(width[j], wd)
    strips = np.array(rows, float).reshape(-1, 5)
    wd = strips[:, 4]
    return {"width_m": width, "strips": strips, "count": int(np.sum(width > 0)),
            "max_m": float(wd.max()) if wd.size else 0.0, "median_m": float(np.median(wd)) if wd.size else 0.0}


def _box_of(faces, face_edges, e0: int, e1: int) -> int:
    """The face at the vertex holding both edges (the box the cup face lies in), or -1."""
    if e0 < 0 or e1 < 0:
        return -1
    for f in faces:
        if e0 in face_edges[f] and e1 in face_edges[f]:
            return int(f)
    return -1
