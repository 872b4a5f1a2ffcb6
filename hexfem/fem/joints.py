"""The forces between panel boxes: through every bolted wall pair and every joint, from a shell solution.

The structure as built is a set of *boxes* (a panel with a wall on each of its edges):
neighbouring boxes are bolted wall to wall along their common edge, and at every vertex a
printed joint is screwed to the walls meeting there. The global model (:mod:`hexfem.fem.boxes`)
has one wall per edge, shared by the two boxes, and rigid joints (shared nodes on the axis).
The forces the connections carry are recovered from it by cutting it into free bodies:

* **Box b** = its panel's elements and, of every wall of its edges, the elements with weight
  1/2 where the wall is shared by two boxes (the two plies of a bolted pair move together in
  the model, so each carries half of the pair's stress resultants), 1 on the boundary. Its
  loads are its elements' consistent loads with the same weights.
* At a node n the force the rest of the structure exerts on box b is
  ``g_b(n) = sum_e w_b,e (K_e u_e - f_e)(n)`` (six components: force and moment); by the
  nodal equilibrium ``sum_b g_b(n) = p(n) + r(n)`` (point loads and joint weights lumped on
  n, support reactions). A support acts on the parts it holds: a reaction at a node is shared
  by the element corners there by their weights and counted in the boxes' ``g_b`` (so it
  enters a box, never a joint, directly).
* **Bolt line of an interior edge** (the wall's nodes off the node axes): the force on box A
  from box B is ``sum_n g_A(n)``, its moment about the bolt group's centre c
  ``sum_n (x_n - c) x g_A(n)[:3] + g_A(n)[3:]``; box B receives the opposite (less any point
  load on the line).
* **Joint at a vertex** (the nodes of its node axis, where its walls meet): box b passes
  ``-sum_n g_b(n)`` into the joint (moment about the vertex); the joint's free body balances
  these with the loads lumped on its nodes (its weight).

With **screwed joints** (``PanelBoxes.joints == 'screwed'``, :mod:`hexfem.fem.screwed`) the walls stop
short of the axes and each joint is a rigid body on its screws' springs: what a box passes into a
joint is the sum of its screws' spring forces (their moment about the vertex), each spring's force
acting on its box's ply at the nodes of the element holding it (a force on that box in the cuts);
a bolt line is then the wall's nodes and the panels' nodes beside it on the edge; the joint nodes
are the vertices alone, where the panels' corners meet (``point_*``: what each box passes there).

These are resultants over a whole cut (a bolt line, an axis), integrals of the stress field,
so they converge with the mesh although the stress at an axis bottom does not (a singular
point). The connections are checked in :mod:`hexfem.fem.connections`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .lumped import line_mass_gravity

__all__ = ["BoxCuts", "ConnectionForces", "box_cuts"]


@dataclass(frozen=True, eq=False)
class ConnectionForces:
    """The forces through the connections of one solution (N, N m, global axes).

    Attributes
    ----------
    edge : (L,) int
        The interior net edges (one bolt line each).
    edge_boxes : (L, 2) int
        Boxes A, B on either side (the net's faces).
    edge_centre : (L, 3)
        Centre of each bolt group (the mean of the wall's bolt holes, else the wall's centre).
    edge_force, edge_moment : (L, 3)
        On box A from box B across the bolt line (moment about ``edge_centre``).
    pair_vertex, pair_box : (K,) int
        Every (joint, box) pair: the net vertex and the box that meets its joint.
    pair_force, pair_moment : (K, 3)
        What the box passes into the joint (moment about the vertex).
    joint_vertex : (J,) int
        The net vertices with a joint (an axis with nodes).
    joint_external : (J, 6)
        Loads lumped on the joint's nodes (its weight, point loads), force and moment about
        the vertex.
    joint_reaction : (J, 6)
        Support reactions on the joint's nodes (force, moment about the vertex): they act on
        the boxes' parts held there, not through the joint.
    screw_force : (S,) optional
        Screwed joints: every screw's spring force on its ply (from the joint), N, in the order of
        ``structure.joint_bodies``; None for rigid joints.
    point_vertex, point_box, point_force, point_moment : optional
        Screwed joints: what each box passes through the vertex point it shares with the other
        boxes' panels and walls (force, moment about the vertex); None for rigid joints.
    diagnostics : dict
        'joint_statics_error' (largest |sum of the boxes' forces into a joint + its loads|
        over the joints, relative to the largest force through a joint),
        'edge_statics_error' (the same for action and reaction across the bolt lines),
        'nodes_on_joints', 'nodes_on_bolt_lines'.
    """

    edge: np.ndarray
    edge_boxes: np.ndarray
    edge_centre: np.ndarray
    edge_force: np.ndarray
    edge_moment: np.ndarray
    pair_vertex: np.ndarray
    pair_box: np.ndarray
    pair_force: np.ndarray
    pair_moment: np.ndarray
    joint_vertex: np.ndarray
    joint_external: np.ndarray
    joint_reaction: np.ndarray
    diagnostics: dict = field(default_factory=dict)
    screw_force: np.ndarray | None = None
    point_vertex: np.ndarray | None = None
    point_box: np.ndarray | None = None
    point_force: np.ndarray | None = None
    point_moment: np.ndarray | None = None

    def joint_resultants(self, vertex: int) -> dict:
        """Per box meeting the joint at ``vertex``: {'box', 'force_n', 'moment_nm'} (JSON-ready)."""
        sel = np.flatnonzero(self.pair_vertex == int(vertex))
        return [{"box": int(self.pair_box[k]), "force_n": self.pair_force[k].tolist(),
                 "moment_nm": self.pair_moment[k].tolist()} for k in sel]


class BoxCuts:
    """The free bodies of a panel-box model on one shell mesh: which element belongs to which box,
    which node to which bolt line or joint. Build with :func:`box_cuts`; :meth:`forces` per solution."""

    def __init__(self, boxes, surface, operator, *, bolt_centres: np.ndarray | None = None):
        net = boxes.net
        st = boxes.structure
        nf = net.n_faces
        self.boxes, self.surface, self.op = boxes, surface, operator
        conn = np.asarray(surface.elements)
        part = np.asarray(surface.part)
        nodes = np.asarray(surface.nodes, float)
        lo, hi = st.mesh.bounding_box
        tol = 1e-6 * (float(np.max(hi - lo)) or 1.0)
        ef = np.asarray(net.edge_faces)
        # ---- element -> (box, weight): panels whole, walls half to each of their two boxes
        is_wall = part >= nf
        edge_of_el = np.where(is_wall, np.asarray(boxes.wall_edge)[np.where(is_wall, part - nf, 0)], -1)
        box0 = np.where(is_wall, ef[np.maximum(edge_of_el, 0), 0], part)
        box1 = np.where(is_wall, ef[np.maximum(edge_of_el, 0), 1], -1)
        if np.any(is_wall & (box0 < 0)):  # boundary edges: the one face in column 1
            swap = is_wall & (box0 < 0)
            box0[swap], box1[swap] = box1[swap], -1
        w = np.where(box1 >= 0, 0.5, 1.0)
        self.el_box = np.stack([box0, box1], axis=1)  # (T, 2), -1 none
        self.el_w = np.stack([w, np.where(box1 >= 0, 0.5, 0.0)], axis=1)

        # ---- joint nodes: on the node axes (the wall ends' lines from the vertex down)
        walls_corners = _wall_corners(boxes)
        edges = np.asarray(net.edges)
        P = len(nodes)
        joint_of_node = np.full(P, -1, dtype=np.int64)
        vert_node = np.asarray(surface.vertex_node)[: net.n_vertices]
        wall_nodes = np.unique(conn[is_wall])
        self.screwed = bool(getattr(boxes, "screwed", False)) and operator.springs is not None
        for end, (top_k, bot_k) in enumerate(((0, 3), (1, 2)) if not self.screwed else ()):
            a, b = walls_corners[:, top_k], walls_corners[:, bot_k]
            v_of = edges[:, end]
            for e in range(len(edges)):
                x = nodes[wall_nodes]
                ab = b[e] - a[e]
                s = np.clip((x - a[e]) @ ab / float(ab @ ab), 0.0, 1.0)
                on = np.linalg.norm(x - (a[e] + s[:, None] * ab), axis=1) <= tol
                joint_of_node[wall_nodes[on]] = v_of[e]
        used = vert_node >= 0
        # the panels' corners (axis tops); with screwed joints only these: the point where a vertex's
        # panels and walls meet (the joint body is reached through its screws' springs)
        joint_of_node[vert_node[used]] = np.flatnonzero(used)
        self.joint_of_node = joint_of_node
        self.joint_vertex = np.unique(joint_of_node[joint_of_node >= 0])

        # ---- bolt-line nodes: a wall's nodes off the axes, on interior edges only
        line_of_node = np.full(P, -1, dtype=np.int64)
        interior = net.edge_face_count == 2
        wall_el = np.flatnonzero(is_wall & interior[np.maximum(edge_of_el, 0)])
        line_of_node[conn[wall_el].ravel()] = np.repeat(edge_of_el[wall_el], conn.shape[1])
        if self.screwed:  # the panels alone join across the edge next to each vertex (the walls stop short)
            self._panel_edge_nodes(line_of_node, conn, part, nodes, interior, tol)
        line_of_node[joint_of_node >= 0] = -1
        self.line_of_node = line_of_node
        self.edge = np.flatnonzero(interior)
        self.edge_boxes = ef[self.edge]
        if bolt_centres is None:
            bolt_centres = walls_corners.mean(axis=1)
        self.edge_centre = np.asarray(bolt_centres, float)[self.edge]
        self.nodes = nodes
        self.tol = tol

    def _panel_edge_nodes(self, line_of_node, conn, part, nodes, interior, tol) -> None:
        """Nodes of the panels on an interior net edge (off its wall) join that edge's line."""
        net = self.boxes.net
        nf = net.n_faces
        pan = np.unique(conn[part < nf])
        free = pan[line_of_node[pan] < 0]
        x = nodes[free]
        V = np.asarray(net.vertices, float)
        for e in np.flatnonzero(interior):
            a, b = V[net.edges[e, 0]], V[net.edges[e, 1]]
            ab = b - a
            s = np.clip((x - a) @ ab / float(ab @ ab), 0.0, 1.0)
            on = np.linalg.norm(x - (a + s[:, None] * ab), axis=1) <= tol
            line_of_node[free[on]] = e

    def forces(self, displacement: np.ndarray, rotation: np.ndarray, loads,
               reactions: np.ndarray | None = None, reaction_moments: np.ndarray | None = None) -> ConnectionForces:
        """The connection forces of one solution.

        Parameters
        ----------
        displacement, rotation : (P, 3)
            The shell solution on this mesh (m, rad).
        loads
            The loads it was solved for (``Loads``, ``LoadCase`` or ``FaceLoads``).
        reactions, reaction_moments : (P, 3), optional
            The support reactions (N, N m), for the joints' free bodies (default zero).
        """
        op, conn = self.op, np.asarray(self.surface.elements)
        P = len(self.nodes)
        u = np.concatenate([np.asarray(displacement, float), np.asarray(rotation, float)], axis=1)
        if u.shape != (P, 6):
            raise InputError(f"the solution has {len(u)} nodes; the mesh of the cuts has {P}")
        g = op.element_forces(u.ravel()).reshape(len(conn), 4, 6)
        fl = op.element_loads(loads)
        g[:, :, :3] -= fl
        nodal = op.load_vector(loads).reshape(P, 6)  # minus the elements' part: what is lumped on nodes
        for i in range(3):
            nodal[:, i] -= np.bincount(conn.ravel(), weights=fl[:, :, i].ravel(), minlength=P)
        r = np.zeros((P, 6))
        if reactions is not None:
            r[:, :3] = reactions
        if reaction_moments is not None:
            r[:, 3:] = reaction_moments

        # every element corner's share per box: rows (node, box, 6 components)
        node = np.repeat(conn, 2, axis=0).reshape(len(conn), 2, 4)  # (T, 2, 4)
        box = np.broadcast_to(self.el_box[:, :, None], node.shape)
        share = self.el_w[:, :, None, None] * g[:, None, :, :]  # (T, 2, 4, 6)
        wc = np.broadcast_to(self.el_w[:, :, None], node.shape)
        keep = (box >= 0).ravel()
        node, box, share = node.ravel()[keep], box.ravel()[keep], share.reshape(-1, 6)[keep]
        wc = wc.ravel()[keep]
        # a support acts on the parts it holds: its reaction at a node is shared by the element
        # corners there by their weights (on a joint's nodes it does not pass through the joint)
        wn = np.bincount(node, weights=wc, minlength=P)
        share = share - r[node] * (wc / wn[node])[:, None]
        springs = op.springs if self.screwed else None
        if springs is not None:
            # the screws act on the plies of their boxes: each spring's force (on the ply, from the joint)
            # is an external force on its box at the nodes of the element holding it; the joints' weight
            # is on their bodies, not on the shell's nodes
            gravity = line_mass_gravity(loads)
            screw_f = springs.screw_forces(u.ravel(), gravity)
            sn = springs.nodes
            sf = springs.shape[:, :, None] * screw_f[:, None, :]
            node = np.concatenate([node, sn.ravel()])
            box = np.concatenate([box, np.repeat(springs.joints.box, 4)])
            share = np.concatenate([share, np.concatenate([-sf.reshape(-1, 3), np.zeros((sf.size // 3, 3))], 1)])
            nodal[:, :3] -= springs.nodal_loads(gravity)
        x = self.nodes[node]

        # bolt lines: on box A (column 0 of edge_boxes) from box B
        line = self.line_of_node[node]
        row = np.full(self.boxes.net.n_edges, -1)
        row[self.edge] = np.arange(self.edge.size)
        on = line >= 0
        li = row[line[on]]
        side = (box[on] == self.edge_boxes[li, 1]).astype(np.int64)
        c = self.edge_centre[li]
        mom = np.cross(x[on] - c, share[on, :3]) + share[on, 3:]
        acc = np.zeros((self.edge.size, 2, 6))
        np.add.at(acc, (li, side), np.concatenate([share[on, :3], mom], axis=1))
        # nodal loads and reactions on the lines (action and reaction differ by them)
        lines_nodes = np.flatnonzero(self.line_of_node >= 0)
        ext_line = np.zeros((self.edge.size, 3))
        np.add.at(ext_line, row[self.line_of_node[lines_nodes]], nodal[lines_nodes, :3])

        # joints: per (vertex, box)
        jv = self.joint_of_node[node]
        onj = jv >= 0
        key = jv[onj] * (self.boxes.net.n_faces + 1) + box[onj]
        uk, inv = np.unique(key, return_inverse=True)
        centre = self.boxes.net.vertices[jv[onj]]
        mj = np.cross(x[onj] - centre, share[onj, :3]) + share[onj, 3:]
        pj = np.zeros((uk.size, 6))
        np.add.at(pj, inv, np.concatenate([share[onj, :3], mj], axis=1))
        pair_vertex, pair_box = np.divmod(uk, self.boxes.net.n_faces + 1)
        jrow = np.full(self.boxes.net.n_vertices, -1)
        jrow[self.joint_vertex] = np.arange(self.joint_vertex.size)
        jn = np.flatnonzero(self.joint_of_node >= 0)
        jc = self.boxes.net.vertices[self.joint_of_node[jn]]
        ext = np.zeros((self.joint_vertex.size, 6))
        rea = np.zeros((self.joint_vertex.size, 6))
        for arr, src in ((ext, nodal), (rea, r)):
            np.add.at(arr, jrow[self.joint_of_node[jn]],
                      np.concatenate([src[jn, :3], np.cross(self.nodes[jn] - jc, src[jn, :3]) + src[jn, 3:]], axis=1))
        # statics of every joint: what the boxes receive from it = its loads + its reaction
        into = np.zeros((self.joint_vertex.size, 6))
        np.add.at(into, jrow[pair_vertex], pj)
        scale_j = max(float(np.abs(pj[:, :3]).max(initial=0.0)), 1e-300)
        joint_err = float(np.abs(into[:, :3] - ext[:, :3]).max(initial=0.0)) / scale_j
        scale_e = max(float(np.abs(acc[:, :, :3]).max(initial=0.0)), 1e-300)
        edge_err = float(np.abs(acc[:, 0, :3] + acc[:, 1, :3] - ext_line).max(initial=0.0)) / scale_e
        extra = {}
        if springs is not None:
            # the vertex point (panels' and walls' corners): what each box passes through it
            extra = {"point_vertex": pair_vertex, "point_box": pair_box, "point_force": -pj[:, :3],
                     "point_moment": -pj[:, 3:], "screw_force": screw_f}
            pair_vertex, pair_box, pj, ext, joint_err = self._through_screws(springs, screw_f, gravity, ext)
        return ConnectionForces(
            edge=self.edge.copy(), edge_boxes=self.edge_boxes.copy(), edge_centre=self.edge_centre.copy(),
            edge_force=acc[:, 0, :3], edge_moment=acc[:, 0, 3:],
            pair_vertex=pair_vertex, pair_box=pair_box, pair_force=-pj[:, :3], pair_moment=-pj[:, 3:],
            joint_vertex=self.joint_vertex.copy(), joint_external=ext, joint_reaction=rea,
            diagnostics={"joint_statics_error": joint_err, "edge_statics_error": edge_err,
                         "nodes_on_joints": int(jn.size), "nodes_on_bolt_lines": int(lines_nodes.size),
                         "joints_model": "screwed" if springs is not None else "rigid"},
            **extra,
        )

    def _through_screws(self, springs, screw_f, gravity, ext_point):
        """Per (joint, box) what the box passes into the joint body through its screws (force, moment about
        the vertex), the bodies' loads (their weight, about the vertex) and the bodies' statics error
        (largest |sum of the springs' forces - weight| over the largest screw group's force)."""
        jb = springs.joints
        nb = self.boxes.net.n_faces + 1
        v = jb.vertex[jb.joint]
        key = v * nb + jb.box
        uk, inv = np.unique(key, return_inverse=True)
        centre = self.boxes.net.vertices[v]
        pj = np.zeros((uk.size, 6))  # on the box from the joint, as the cuts' shares
        np.add.at(pj, inv, np.concatenate([screw_f, np.cross(jb.point - centre, screw_f)], axis=1))
        pair_vertex, pair_box = np.divmod(uk, nb)
        w = springs.body_loads(gravity)
        ext = np.zeros((self.joint_vertex.size, 6))
        jrow = np.full(self.boxes.net.n_vertices, -1)
        jrow[self.joint_vertex] = np.arange(self.joint_vertex.size)
        r = jrow[jb.vertex]
        ext[r, :3] = w[:, :3]
        ext[r, 3:] = np.cross(jb.centre - self.boxes.net.vertices[jb.vertex], w[:, :3])
        total = np.zeros((jb.n_joints, 3))
        np.add.at(total, jb.joint, screw_f)
        scale = max(float(np.abs(pj[:, :3]).max(initial=0.0)), float(np.abs(w[:, :3]).max(initial=0.0)), 1e-300)
        err = float(np.abs(total - w[:, :3]).max(initial=0.0)) / scale
        return pair_vertex, pair_box, pj, ext, err


def _wall_corners(boxes) -> np.ndarray:
    """(E, 4, 3) the wall of every net edge: v_i, v_j and its two axis bottoms (the fabrication's quad)."""
    if getattr(boxes, "wall_corners", None) is not None:
        return np.asarray(boxes.wall_corners, float)
    st = boxes.structure
    nf = boxes.net.n_faces
    out = np.zeros((boxes.net.n_edges, 4, 3))
    edges = np.asarray(boxes.net.edges)
    verts = st.mesh.vertices
    for k, e in enumerate(np.asarray(boxes.wall_edge)):
        f = np.asarray(st.mesh.faces[nf + k])
        i, j = edges[e]
        out[e, 0], out[e, 1] = verts[i], verts[j]
        rest = [q for q in f if q not in (i, j)]
        # the face's bottom corners: the one next to i (in the quad i, j, bj, bi) and next to j
        for q in rest:
            d_i = np.linalg.norm(verts[q] - verts[i])
            d_j = np.linalg.norm(verts[q] - verts[j])
            out[e, 3 if d_i < d_j else 2] = verts[q]
    return out


def box_cuts(boxes, result, *, bolt_centres: np.ndarray | None = None) -> BoxCuts:
    """The free bodies of the panel boxes on the mesh of a shell result.

    Parameters
    ----------
    boxes : PanelBoxes
        The structure analysed (:func:`hexfem.fem.boxes.panel_boxes`).
    result : FemResult
        A shell result on its mesh (quads with their parts).
    bolt_centres : (E, 3), optional
        The point of every edge's bolt line the moments are taken about (default the wall's
        centre).
    """
    from .boxes import PanelBoxes
    from .multiload import surface_of
    from .shell import shell_operator

    if not isinstance(boxes, PanelBoxes):
        raise InputError(f"boxes must be the PanelBoxes of the analysis, got {type(boxes).__name__}")
    if "quad" not in result.cells:
        raise InputError(f"the connection forces need a shell result (quads), got {result.model!r}")
    surface = surface_of(result, boxes.structure)
    return BoxCuts(boxes, surface, shell_operator(boxes.structure, surface), bolt_centres=bolt_centres)
