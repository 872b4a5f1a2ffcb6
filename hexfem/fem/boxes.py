"""Panel boxes: the structure as built (panels, walls on the node axes, joints) as one Structure.

A :class:`~hexfem.fabrication.stage.Fabrication` becomes the structure the FEM analyses:

* **Panels**: every face of the net, thickness t_p, as in the panels-only model (the net is
  the panels' mid-surface).
* **Walls**: the quad ``v_i, v_j, v_j - h a_j, v_i - h a_i`` of every edge (the fabrication's
  wall planes ``walls.corners``, hanging along the node axes a). With ``wall_plies=2`` (the
  default: the structure as fabricated, :mod:`hexfem.fabrication.plies`) an interior wall is
  the two boxes' plies bolted face to face, one wall of 2 t_w on the plane where they touch,
  and a boundary wall one of t_w; with ``wall_plies=1`` every wall is one of t_w (half the
  fabricated interior walls: its mass is not the bill's).
  A wall that is not planar (averaged vertex normals make walls twist) is split along a
  diagonal into two planar triangles (a slight fold). Walls share their top edge with the
  panels (T-junctions inside, L-junctions on the boundary) and, at every vertex whose walls
  meet on one axis (rigid joints), the axis edge ``v_i, v_i - h a_i`` with each other: one
  conforming surface, no boolean operation.
* **Joints**, two models (``joints``):

  - ``'screwed'`` (default, the joints as built): every wall stops a ply thickness t_w short of
    each node axis (its fabrication quad moved t_w in along its edge; the plies' mitred ends stop
    short of the axis too), so no wall shares a node with another: each panel edge carries the
    wall's two top corners, the panels alone the t_w next to the vertex. The walls of a vertex
    meet through the panels and through the printed joint, a rigid body on the springs of its
    fitted screws carrying its weight (:mod:`hexfem.fem.screwed`, ``Structure.joint_bodies``).
    (Walls that kept the vertex as a shared point passed up to 190 N through it, a force that fell
    by 21 % and 12 % per mesh refinement: a point connection softens without end in a shell model.)
  - ``'rigid'``: the walls at a vertex share the nodes of its axis; the joints' mass is a line
    mass along the axis (``Structure.line_mass_kg``), part of the self-weight.

The masses are those of the bill of materials: the bolt and screw holes (not meshed) and the
plies' bevelled tops and mitred ends are smeared over their parts by a density factor net
volume / modelled volume per part kind, so that with ``wall_plies=2`` the analysed self-weight
equals the bill's total mass (with ``wall_plies=1`` the walls weigh one ply per edge: the
bill's walls less the second ply of every interior edge).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from ..arrays import readonly as _ro
from ..errors import InputError
from ..net.polymesh import PolyMesh
from ..validation import positive
from .problem import PART_PANEL, PART_WALL, Structure
from .screwed import SLIP_SOURCE, ScrewedJoints, fitted_screws, slip_modulus

__all__ = ["WALL_PLIES", "JOINT_MODELS", "PanelBoxes", "panel_boxes", "fabrication_walls", "wall_face_edges"]

log = logging.getLogger("hexfem")

#: Allowed plies of an interior wall: 2 (as fabricated: each panel box its own wall, the two
#: bolted face to face act as one of 2 t_w) or 1 (one wall of t_w per edge; not the bill).
WALL_PLIES = (1, 2)
#: How the printed joints are modelled: 'screwed' (rigid bodies on their screws' springs, every wall end
#: its own axis nodes) or 'rigid' (the walls at a vertex share the nodes of its axis).
JOINT_MODELS = ("screwed", "rigid")
#: A wall whose corners lie further than this share of its diagonal from its plane is split.
PLANAR_WALL = 1e-9


@dataclass(frozen=True, eq=False)
class PanelBoxes:
    """The panel boxes of a fabrication as one :class:`Structure`, with where everything came from.

    Attributes
    ----------
    structure : Structure
        Faces ``0 .. F-1`` the panels (the net's faces, in order), then the walls
        (kind PART_WALL); vertices ``0 .. N-1`` the net's, then the bottoms of the node axes.
    net : PolyMesh
        The panel net: supports and loads are given on it (its vertex ids and edges hold in
        the structure).
    wall_edge : (W,) int
        The net edge of every wall face (face ``F + w``).
    axis_bottom : (N,) int
        The structure vertex at the bottom of every net vertex's node axis, shared by its
        walls (rigid joints; screwed: the first wall's own bottom, at the same place); -1 where
        the walls do not meet on one axis (or a vertex has none).
    wall_thickness : (E,) float
        The modelled thickness of every edge's wall in m (plies x t_w).
    joint_mass_kg : (N,) float
        The mass of every vertex's joint (0 where no joint): along its axis (rigid) or on its body (screwed).
    masses : dict
        kg: 'panels', 'walls', 'joints', 'analysed' (their sum: the structure's mass) and
        'bill' (the fabrication's total), 'bill_panels', 'bill_walls', 'bill_joints'.
    diagnostics : dict
        'wall_plies', 'wall_parts' (the fabricated plies), 'walls_split' (twisted walls meshed as two triangles),
        'wall_planarity_max_m', 'axes_shared' / 'axes_open' (vertices whose walls do / do not
        meet on one axis), 'density_factor' per kind (net / gross volume: holes smeared),
        'joint_mass' ('bill' or the kg per joint given), 'modelled' and 'not_modelled'
        (sentences for the report).
    """

    structure: Structure
    net: PolyMesh
    wall_edge: np.ndarray
    axis_bottom: np.ndarray
    wall_thickness: np.ndarray
    joint_mass_kg: np.ndarray
    masses: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    joints: str = "rigid"
    wall_corners: np.ndarray | None = None

    @property
    def screwed(self) -> bool:
        """The joints are rigid bodies on their screws' springs (``structure.joint_bodies``)."""
        return self.joints == "screwed"

    def summary(self) -> dict:
        """JSON-ready figures (the ``boxes`` key of results.json)."""
        d = dict(self.diagnostics)
        if self.structure.joint_bodies is not None:
            d["joint_bodies"] = self.structure.joint_bodies.summary()
        return {
            "panels": int(self.net.n_faces),
            "walls": int(self.net.n_edges),
            "wall_faces": int(len(self.wall_edge)),
            "joints": int(np.count_nonzero(self.joint_mass_kg)),
            "wall_thickness_m": sorted({float(t) for t in np.round(self.wall_thickness, 12)}),
            "masses_kg": dict(self.masses),
            **d,
        }


def fabrication_walls(fab):
    """The fabrication's wall planes (``Fabrication.walls`` where it has them, else ``parts.walls``)."""
    walls = getattr(fab, "walls", None)
    return walls if walls is not None else fab.parts.walls


def _ply_volume_per_edge(fab, n_edges: int) -> tuple[np.ndarray, np.ndarray]:
    """(E,) the fabricated plies' volume (net of holes) and their count on every edge."""
    plies = fab.parts.plies
    edge = np.asarray(plies.edge, dtype=np.int64)
    return (np.bincount(edge, weights=np.asarray(plies.volume, float), minlength=n_edges),
            np.bincount(edge, minlength=n_edges))


def _twisted(walls) -> np.ndarray:
    """(E,) walls that are not planar (split into two triangles in the structure)."""
    corners = np.asarray(walls.corners, dtype=float)
    diag = np.linalg.norm(corners[:, 2] - corners[:, 0], axis=1)
    return np.asarray(walls.planarity, dtype=float) > PLANAR_WALL * diag


def wall_face_edges(walls) -> np.ndarray:
    """(W,) the net edge of every wall face of :func:`panel_boxes`, in the structure's order.

    Faces ``F + w`` of the boxes' structure are the walls in edge order, a twisted wall as
    two triangles (two consecutive faces of the same edge): per-face values of an analysis
    (e.g. utilisation) reach the fabrication's walls through this map.
    """
    return np.repeat(np.arange(len(walls.edges)), np.where(_twisted(walls), 2, 1))


def panel_boxes(fab, *, wall_plies: int = 2, joint_mass: float | None = None, joints: str = "screwed",
                slip_factor: float = 1.0) -> PanelBoxes:
    """The structure as built from a fabrication: panels, walls and joints (module docstring).

    Parameters
    ----------
    fab : hexfem.fabrication.Fabrication
        Its net (``fab.mesh``), panels, walls (``corners``, ``edges``, thickness, volume) and
        joints; materials from ``fab.parts.materials``.
    wall_plies : {2, 1}
        Plies of an interior wall (boundary walls have one): 2 (default), as fabricated: each
        box its own wall, the two bolted face to face modelled as one of 2 t_w (analysed mass
        = bill); 1, one wall of t_w per edge (the walls' mass one ply per edge: less than the
        bill's).
    joint_mass : float, optional
        Mass in kg of every joint (0: joints weightless); default the bill's (printed volume x
        density of each joint).
    joints : {'screwed', 'rigid'}
        'screwed' (default, the joints as built): every wall end has its own nodes on its node
        axis, and each printed joint is a rigid body on the springs of its fitted screws
        (:mod:`hexfem.fem.screwed`), carrying its weight; 'rigid': the walls at a vertex share
        the nodes of its axis and the joints' mass is a line mass along it.
    slip_factor : float
        The screwed joints' spring stiffness over EN 1995-1-1's K_u (an assumption for a PETG cup
        on plywood: 1 by default; e.g. 0.3 or 3 to see how the results depend on it).

    Returns
    -------
    PanelBoxes
    """
    if isinstance(wall_plies, bool) or wall_plies not in WALL_PLIES:
        raise InputError(f"wall_plies={wall_plies!r} is not allowed; use 2 (as fabricated: each panel box its "
                         "own wall, 2 x wall thickness inside) or 1 (one wall of the wall thickness per edge; "
                         "not the bill of materials)")
    if joints not in JOINT_MODELS:
        raise InputError(f"joints={joints!r} is not allowed; use 'screwed' (the printed joints as rigid bodies on "
                         "the springs of their screws) or 'rigid' (the walls share the nodes of the node axes)")
    slip_factor = positive("slip_factor", slip_factor, hint="give the springs' stiffness over EN 1995-1-1's K_u "
                           "(1: the code's value)", number_hint="give a positive number")
    if joint_mass is not None:
        try:
            joint_mass = float(joint_mass)
        except (TypeError, ValueError):
            raise InputError(f"joint_mass={joint_mass!r} must be a mass in kg") from None
        if not (np.isfinite(joint_mass) and joint_mass >= 0):
            raise InputError(f"joint_mass={joint_mass!r} is not allowed; give a mass >= 0 kg per joint")
    net: PolyMesh = fab.mesh
    walls = fabrication_walls(fab)
    parts = fab.parts
    mats = parts.materials
    nv, nf = net.n_vertices, net.n_faces
    edges = np.asarray(walls.edges, dtype=np.int64)
    corners = np.asarray(walls.corners, dtype=float)
    if edges.shape != (net.n_edges, 2) or not np.array_equal(np.sort(edges, axis=1), np.sort(net.edges, axis=1)):
        raise InputError("the fabrication's walls do not match the edges of its net")
    lo, hi = net.bounding_box
    size = float(np.max(hi - lo)) or 1.0
    tol = 1e-9 * size

    # ---- node axes: one bottom vertex per net vertex where its walls agree on it
    ends = np.concatenate([edges[:, 0], edges[:, 1]])  # wall end -> net vertex
    bottoms = np.concatenate([corners[:, 3], corners[:, 2]])  # its bottom corner
    ref = np.full((nv, 3), np.nan)
    ref[ends[::-1]] = bottoms[::-1]  # the first wall's bottom of each vertex
    spread = np.zeros(nv)
    np.maximum.at(spread, ends, np.linalg.norm(bottoms - ref[ends], axis=1))
    has = np.zeros(nv, dtype=bool)
    has[ends] = True
    shared = has & (spread <= tol)
    axis_bottom = np.full(nv, -1, dtype=np.int64)
    screwed = joints == "screwed"
    planarity = np.asarray(walls.planarity, dtype=float)
    twisted = _twisted(walls)
    if screwed:  # every wall its own ends, a ply thickness short of the axes (module docstring)
        vertices, faces, axis_bottom = _gapped_walls(net, edges, corners, twisted, shared, ref,
                                                     gap=float(walls.thickness))
    else:
        axis_bottom[shared] = nv + np.arange(int(shared.sum()))
        verts = [np.asarray(net.vertices, float), ref[shared]]
        n_next = nv + int(shared.sum())
        end_vertex = np.where(shared[ends], axis_bottom[ends], -1)
        open_ends = np.flatnonzero(end_vertex < 0)
        end_vertex[open_ends] = n_next + np.arange(open_ends.size)  # walls not on a shared axis
        verts.append(bottoms[open_ends])
        vertices = np.concatenate(verts)
        ne = len(edges)
        bot_i, bot_j = end_vertex[:ne], end_vertex[ne:]
        # ---- wall faces: planar quads, twisted walls as two triangles
        faces = [list(f) for f in net.faces]
        for e, (i, j) in enumerate(edges):
            if twisted[e]:
                faces += [[i, j, bot_j[e]], [i, bot_j[e], bot_i[e]]]
            else:
                faces.append([i, j, bot_j[e], bot_i[e]])
    wall_edge = wall_face_edges(walls)
    mesh = PolyMesh.from_faces(vertices, faces)
    ne = len(edges)

    # ---- thickness, plies, materials with the holes smeared
    interior = net.edge_face_count[np.asarray(_edge_index(net, edges))] == 2
    plies = np.where(interior, wall_plies, 1)
    t_p, t_w = float(parts.panels.thickness), float(walls.thickness)
    wall_t = plies * t_w
    thickness = np.concatenate([np.full(nf, t_p), wall_t[wall_edge]])
    kind = np.concatenate([np.full(nf, PART_PANEL), np.full(len(wall_edge), PART_WALL)])
    areas = mesh.face_areas
    gross_p = float(areas[:nf].sum() * t_p)
    gross_w = float((areas[nf:] * thickness[nf:]).sum())
    net_p = float(np.sum(parts.panels.volume))
    ply_vol, ply_count = _ply_volume_per_edge(fab, ne)
    e_idx = np.asarray(_edge_index(net, edges))
    net_w = float(np.sum(plies * ply_vol[e_idx] / np.maximum(ply_count[e_idx], 1)))
    factor = {"panel": net_p / gross_p, "wall": net_w / gross_w if gross_w > 0 else 1.0}
    panel_mat = _net_of_holes(mats["panel"], factor["panel"], "panels")
    wall_mat = _net_of_holes(mats["wall"], factor["wall"], "walls")
    material = np.concatenate([np.zeros(nf, dtype=np.int64), np.ones(len(wall_edge), dtype=np.int64)])

    # ---- joints: their mass along their axes (rigid) or on their bodies (screwed)
    joints_ = parts.joints
    jm = np.zeros(nv)
    if joint_mass is None:
        jm[np.asarray(joints_.vertex, dtype=np.int64)] = np.asarray(joints_.volume, float) * mats["joint"].density
    else:
        jm[np.asarray(joints_.vertex, dtype=np.int64)] = joint_mass
    seg, kg = [], []
    bodies = None
    if screwed:
        bodies = _joint_bodies(fab, net, np.asarray(joints_.vertex, dtype=np.int64), jm, ref, wall_edge, nf,
                               k_lateral=slip_factor * 2.0 / 3.0 * slip_modulus(mats["wall"].density,
                                                                               fab.options.get("screw_diameter", 0.004)),
                               slip_factor=slip_factor)
    for v in (np.flatnonzero(jm > 0) if not screwed else []):
        if axis_bottom[v] >= 0:
            seg.append([vertices[v], vertices[axis_bottom[v]]])
            kg.append(jm[v])
        else:  # walls not meeting on one axis: the mass shared by their ends at v
            mine = np.flatnonzero(ends == v)
            for k in mine:
                seg.append([vertices[v], vertices[end_vertex[k]]])
                kg.append(jm[v] / mine.size)
    structure = Structure(mesh, thickness, material, (panel_mat, wall_mat), kind,
                          line_mass_segments=np.asarray(seg, float).reshape(-1, 2, 3),
                          line_mass_kg=np.asarray(kg, float), joint_bodies=bodies)
    from ..fabrication import bill_of_materials

    bill = bill_of_materials(fab)
    by_part = {r["part"]: r["mass_kg"] for r in bill["parts"]}
    masses = {
        "panels": float(np.sum(areas[:nf] * thickness[:nf]) * panel_mat.density),
        "walls": float(np.sum(areas[nf:] * thickness[nf:]) * wall_mat.density),
        "joints": float(jm.sum()),
    }
    masses["analysed"] = masses["panels"] + masses["walls"] + masses["joints"]
    masses |= {"bill": float(bill["total_mass_kg"]), "bill_panels": by_part.get("panel", 0.0),
               "bill_walls": by_part.get("wall", 0.0), "bill_joints": by_part.get("joint", 0.0)}
    modelled = (
        f"The analysis models the panel boxes as built: {nf} panels ({_mm(t_p)} mm) and "
        f"{ne} walls ({_mm(walls.height)} mm high along the node axes, "
        + (f"{_mm(t_w)} mm, one ply per edge: half the fabricated interior walls" if wall_plies == 1 else
           f"{_mm(2 * t_w)} mm inside where two boxes' plies are bolted face to face, {_mm(t_w)} mm "
           "on the boundary, as fabricated")
        + "), meshed as one folded plate: panels and walls share the nodes of every edge"
        + ((f"; every wall stops {_mm(t_w)} mm (a ply thickness, as the mitred plies do) short of each node axis, so "
            "the walls of a vertex meet only through the panels and the printed joint: a rigid body held by the springs of "
            f"its {bodies.n_screws} fitted screws (lateral {bodies.k_lateral / 1e3:.3g} N/mm, EN 1995-1-1 K_u"
            + (f" x {slip_factor:g}" if slip_factor != 1 else "") + ", an assumption for PETG on plywood; axial "
            "the same, assumed), carrying its weight. The joints' mass "
            f"({masses['joints']:.3g} kg) is on their bodies; the holes' volume is smeared ") if screwed else
           (", the walls at a vertex those of its axis (the joints act as rigid). The joints' mass "
            f"({masses['joints']:.3g} kg) is spread along their axes; the holes' volume is smeared "))
        + f"over the parts, so the analysed mass is {masses['analysed']:.4g} kg "
        + ("(the bill of materials)." if wall_plies == 2 else
           f"(the bill's {masses['bill']:.4g} kg less the second ply of every interior edge).")
    )
    not_modelled = (
        ("Not modelled: the bolts (panels and walls act as glued along their edges), the joint cups' own "
         "deformation and stresses (rigid bodies), the screws' offset from the wall's mid-plane, the holes' stress "
         "concentrations (see the joint sub-model, whose joint is rigid), " if screwed else
         "Not modelled: the bolts and screws (panels, walls and joints act as glued along their "
         "edges), the joints' own stiffness and stresses, the holes' stress concentrations (see the "
         "joint sub-model), ")
        + "the panels' offset from the net by half their thickness (the section is "
        "modelled t_p / 2 shallower than built), the plies' bevelled tops and mitred ends (their mass "
        "is kept), a boundary ply's offset of t_w / 2 from its wall plane and any gap between walls "
        "that do not meet on one axis."
    )
    diagnostics = {
        "wall_plies": int(wall_plies),
        "joints_model": joints,
        "wall_parts": int(len(fab.parts.plies.edge)),
        "walls_split": int(twisted.sum()),
        "wall_planarity_max_m": float(planarity.max()) if planarity.size else 0.0,
        "axes_shared": int(shared.sum()),
        "axes_open": int((has & ~shared).sum()),
        "density_factor": factor,
        "joint_mass": "bill" if joint_mass is None else float(joint_mass),
        "modelled": modelled,
        "not_modelled": not_modelled,
    }
    if diagnostics["axes_open"]:
        log.warning("panel boxes: the walls of %d vertices do not meet on one axis; they share the "
                    "vertex only", diagnostics["axes_open"])
    log.info("panel boxes: %d panels, %d walls (%d split into triangles), %d shared axes; "
             "analysed mass %.4g kg (bill %.4g kg)", nf, ne, diagnostics["walls_split"],
             diagnostics["axes_shared"], masses["analysed"], masses["bill"])
    return PanelBoxes(
        structure=structure, net=net, wall_edge=_ro(wall_edge), axis_bottom=_ro(axis_bottom),
        wall_thickness=_ro(wall_t.astype(float)), joint_mass_kg=_ro(jm), masses=masses,
        diagnostics=diagnostics, joints=joints, wall_corners=_ro(_corners_by_net_edge(net, edges, corners)),
    )


def _corners_by_net_edge(net: PolyMesh, edges: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(E, 4, 3) the fabrication's wall quad of every net edge (i, j) as v_i, v_j, v_j - h a_j, v_i - h a_i."""
    out = np.asarray(corners, float)[np.argsort(_edge_index(net, edges))].copy()
    flip = np.asarray(net.edges)[:, 0] != np.asarray(edges)[np.argsort(_edge_index(net, edges)), 0]
    out[flip] = out[flip][:, [1, 0, 3, 2]]
    return out


def _gapped_walls(net, edges, corners, twisted, shared, ref, *, gap: float):
    """Vertices and faces of panel boxes whose walls stop ``gap`` short of every node axis (screwed joints).

    Every wall is its fabrication quad moved ``gap`` in from each end along its edge (its end lines parallel
    to the axes, so a planar wall stays planar); every panel edge gets the wall's two top corners, so the
    panel and the wall share the edge between them and the panels alone the ``gap`` next to each vertex.
    The axes' bottoms are kept as vertices no face uses (where the joint bodies sit and the box
    sub-model cuts). Returns (vertices, faces, axis_bottom).
    """
    V = np.asarray(net.vertices, float)
    nv, ne = len(V), len(edges)
    u = V[edges[:, 1]] - V[edges[:, 0]]
    length = np.linalg.norm(u, axis=1)
    short = np.flatnonzero(length <= 4.0 * gap)
    if short.size:
        e = int(short[0])
        raise InputError(f"edge {e} is {length[e]:.4g} m long: with screwed joints its wall stops {gap:.4g} m (a "
                         "ply thickness) short of each node axis and needs at least 4 of them; use joints = 'rigid' "
                         "or a form with longer edges")
    u /= length[:, None]
    top = np.stack([V[edges[:, 0]] + gap * u, V[edges[:, 1]] - gap * u], axis=1)  # (E, 2, 3)
    bot = np.stack([corners[:, 3] + gap * u, corners[:, 2] - gap * u], axis=1)
    top_id = nv + np.arange(2 * ne).reshape(ne, 2)
    bot_id = nv + 2 * ne + np.arange(2 * ne).reshape(ne, 2)
    axis_bottom = np.full(nv, -1, dtype=np.int64)
    axis_bottom[shared] = nv + 4 * ne + np.arange(int(shared.sum()))
    vertices = np.concatenate([V, top.reshape(-1, 3), bot.reshape(-1, 3), ref[shared]])
    lookup = {(int(a), int(b)): e for e, (a, b) in enumerate(edges)}
    faces = []
    for f in net.faces:
        loop = [int(x) for x in f]
        new = []
        for a, b in zip(loop, loop[1:] + loop[:1]):
            e = lookup.get((a, b))
            ea = 0 if e is not None else 1
            e = e if e is not None else lookup[(b, a)]
            new += [a, int(top_id[e, ea]), int(top_id[e, 1 - ea])]
        faces.append(new)
    for e in range(ne):
        t0, t1 = (int(x) for x in top_id[e])
        b0, b1 = (int(x) for x in bot_id[e])
        faces += [[t0, t1, b1], [t0, b1, b0]] if twisted[e] else [[t0, t1, b1, b0]]
    return vertices, faces, axis_bottom


def _joint_bodies(fab, net, joint_vertex, jm, axis_ref, wall_edge, nf, *, k_lateral, slip_factor):
    """The screwed joints: a body per joint (centre the middle of its axis, its mass) on its fitted screws."""
    sc = fitted_screws(fab)
    # the wall faces of every screw's edge: its first face, and the second triangle of a twisted wall
    w = len(wall_edge)
    first = np.full(net.n_edges, -1, dtype=np.int64)
    first[wall_edge[::-1]] = np.arange(w)[::-1]
    k0 = first[sc["edge"]]
    k1 = np.minimum(k0 + 1, w - 1)
    faces = np.stack([nf + k0, np.where((k1 != k0) & (wall_edge[k1] == sc["edge"]), nf + k1, -1)], axis=1)
    row = np.full(net.n_vertices, -1, dtype=np.int64)
    row[joint_vertex] = np.arange(len(joint_vertex))
    centre = np.asarray(net.vertices, float)[joint_vertex].copy()
    ok = np.all(np.isfinite(axis_ref[joint_vertex]), axis=1)
    centre[ok] = 0.5 * (centre[ok] + axis_ref[joint_vertex][ok])
    # the pilot holes lie on the fabrication's wall planes, which are the modelled walls
    return ScrewedJoints(
        vertex=joint_vertex, centre=centre, mass_kg=jm[joint_vertex], joint=row[sc["vertex"]], box=sc["box"],
        edge=sc["edge"], point=sc["pilot"], axis=sc["axis"], faces=faces, k_lateral=float(k_lateral),
        k_axial=float(k_lateral),
        diagnostics={"slip_factor": float(slip_factor), "axial_ratio": 1.0, "slip_source": SLIP_SOURCE,
                     "screws_unjoined": int(sc["unjoined"])})


def _mm(x: float) -> str:
    """A length in m as mm with three significant digits."""
    return f"{1e3 * float(x):.3g}"


def _edge_index(net: PolyMesh, edges: np.ndarray) -> np.ndarray:
    """Index in ``net.edges`` of every (i, j) row of ``edges`` (either direction)."""
    key = np.sort(net.edges, axis=1) @ np.array([net.n_vertices, 1])
    order = np.argsort(key)
    want = np.sort(edges, axis=1) @ np.array([net.n_vertices, 1])
    return order[np.searchsorted(key[order], want)]


def _net_of_holes(mat, factor: float, what: str):
    """``mat`` with its density times ``factor`` (the holes' volume smeared over the parts)."""
    if abs(factor - 1.0) <= 1e-15:
        return mat
    note = f"density x {factor:.6f}: the holes' volume smeared over the {what}"
    return mat.with_(density=mat.density * factor,
                     description=f"{mat.description}; {note}" if mat.description else note)
