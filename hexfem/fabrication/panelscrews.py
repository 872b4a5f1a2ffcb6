"""Panel-to-ply screws: where each panel is screwed down into its plies' top edges, and the check that each meets its ply.

The detail (a fabricator's choice; the earlier M6 bolts 20 mm inside the panel's outline stood
8 mm beside the 12 mm plies, through nothing): each panel sits on the bevelled tops of its own
box's plies and is held by wood screws driven through a clearance hole in the panel into the
ply's narrow top face, centred on it, drilled square to the panel (the pilot into the ply drilled
on assembly through the panel's hole, so the plies' shop files carry no hole for them).

Where along a ply: midway between the wall-pair bolts of its edge and between the outer bolts
and the edge's ends (the bolts at k / (m + 1) of the edge, the screws at (k + 1/2) / (m + 1),
k = 0 .. m): a screw long enough to hold (pointside penetration ``embedment``, EN 1995-1-1
8.3.1.2 for screws d <= 6 mm, 8.7.1: at least 6 d) reaches below the bolts (``edge_distance``
under the top), so it must pass beside them, not over them; of those places, the ones outside
both joints' reach along the edge (the cups take ``joint_proportion`` of the edge from each
vertex, against the plies' inner faces) and at least ``end_distance`` inside the ply's top.

Across the ply the screw is centred: (t_w - d) / 2 of ply either side (4 mm for a 4 mm screw in a
12 mm ply). EN 1995-1-1 has no rule for fasteners in the narrow face of plywood (8.3.1.3 gives
3 d from an unloaded edge for nails through its face); the detail keeps the whole screw inside
the ply by at least its radius, pre-drilled, which :func:`screws_in_ply` checks.
"""

from __future__ import annotations

import numpy as np

from ..net.geometry import ccw, frame_uv, inside_margin, unit
from .holes import Holes

__all__ = ["EMBEDMENT_DIAMETERS", "panel_screw_holes", "screws_in_ply"]

#: Pointside penetration of a panel screw into its ply, in screw diameters (EN 1995-1-1
#: 8.3.1.2(3)'s minimum for nails other than smooth ones, which 8.7.1 applies to screws d <= 6 mm).
EMBEDMENT_DIAMETERS = 6.0


def _top_line(plies: dict):
    """(P, 3) ends of every ply's top mid-line (at v_i and v_j) and its unit direction."""
    a = 0.5 * (plies["outer"][:, 0] + plies["inner"][:, 0])
    b = 0.5 * (plies["outer"][:, 1] + plies["inner"][:, 1])
    return a, b, unit(b - a)


def panel_screw_holes(panels, plies: dict, wall_bolts: Holes, walls: dict, *, screw_diameter: float, embedment: float,
                      end_distance: float, joint_proportion: float, bolts_per_edge: int) -> tuple[Holes, np.ndarray]:
    """The panel screws (module docstring): their holes in the panels and the ply each goes into.

    Parameters
    ----------
    panels : Panels
        The panels (frames, normals, thickness).
    plies : dict
        :func:`hexfem.fabrication.plies.build_plies`'s arrays.
    wall_bolts : Holes
        The wall planes' bolts (``part`` = edge).
    walls : dict
        The wall planes' arrays (``origin``, ``x_axis``: the along-edge coordinate u).
    screw_diameter, embedment, end_distance : float
        [m].
    joint_proportion : float
        The joints' reach along each edge from its vertex (fraction of the edge).
    bolts_per_edge : int
        Wall-pair bolts per edge (``holes_per_edge``).

    Returns
    -------
    holes : Holes
        ``part`` = panel (face), centre on the panel's underside (the face plane) where the
        screw's axis enters the ply, axis -normal, kind ``"screw"``: drilled square to the
        panel, the axis crosses the ply's mid-plane half the embedment down (a ply that leans
        by theta against the panel's normal keeps t_w / 2 - embedment tan(theta) / 2 - d / 2
        of ply beside the screw, not t_w / 2 - embedment tan(theta) - d / 2 from its top).
    ply : (H,) int
        The ply of every screw.
    """
    m = int(bolts_per_edge)
    d = float(screw_diameter)
    e = plies["edge"]
    f = plies["face"]
    a, b, t = _top_line(plies)
    o, x = walls["origin"][e], walls["x_axis"][e]
    ua, ub = np.einsum("ij,ij->i", a - o, x), np.einsum("ij,ij->i", b - o, x)  # the mid-line's ends along the edge
    corners = walls["mid_corners"][e]
    u0, u1 = np.einsum("ij,ij->i", corners[:, 0] - o, x), np.einsum("ij,ij->i", corners[:, 1] - o, x)
    length = u1 - u0
    s = (np.arange(m + 1) + 0.5) / (m + 1)
    u = u0[:, None] + s[None, :] * length[:, None]  # (P, m + 1)
    reach = joint_proportion * length[:, None]
    ok = (u >= u0[:, None] + reach + end_distance) & (u <= u1[:, None] - reach - end_distance)
    ok &= (u >= ua[:, None] + end_distance) & (u <= ub[:, None] - end_distance)
    # beside every bolt of the edge: one screw diameter of wood between the holes along the edge
    bu = np.einsum("ij,ij->i", wall_bolts.center - walls["origin"][wall_bolts.part], walls["x_axis"][wall_bolts.part])
    for k in range(wall_bolts.count):
        near = e == wall_bolts.part[k]
        gap = np.abs(u[near] - bu[k]) - 0.5 * (wall_bolts.diameter[k] + d)
        ok[near] &= gap >= d
    ply, col = np.nonzero(ok)
    # the point of the mid-line at u (the line is not parallel to x only where a mitre tilts it: it is)
    lam = (u[ply, col] - ua[ply]) / np.einsum("ij,ij->i", t[ply], x[ply])
    mid = a[ply] + lam[:, None] * t[ply]  # on the ply's top mid-line
    face = f[ply]
    axis = -panels.normal[face]
    w = plies["normal"][ply]
    across = unit(np.cross(panels.normal[face], t[ply]))  # in the panel's underside, across the ply's top
    shift = 0.5 * embedment * np.einsum("ij,ij->i", w, axis) / np.einsum("ij,ij->i", w, across)
    center = mid - shift[:, None] * across
    uv = frame_uv(center, panels.origin[face], panels.x_axis[face], panels.y_axis[face])
    holes = Holes.uniform(face, center, axis, uv, diameter=d, depth=panels.thickness, kind="screw")
    return holes, ply


def screws_in_ply(holes: Holes, ply: np.ndarray, plies: dict, *, embedment: float) -> np.ndarray:
    """(H,) margin [m] by which each panel screw stays inside its ply (negative: it misses).

    The screw's embedded length is the segment from its centre (on the ply's top, the panel's
    underside) ``embedment`` along its axis; the ply is a hexahedron with parallel outer and
    inner faces, so the segment lies inside it when both ends do. The margin is the smaller of
    the ends' distances inside the outer / inner faces and inside the ply's outline at
    mid-thickness (its mitred or butt ends, its bottom), less the screw's radius.
    """
    w = plies["normal"][ply]
    t = float(plies["thickness"])
    r = 0.5 * holes.diameter
    outer0 = plies["outer"][ply, 0]
    mid = 0.5 * (plies["outer"][ply] + plies["inner"][ply])  # (H, 4, 3) the mid-thickness outline
    o, x, y = plies["origin"][ply], plies["x_axis"][ply], plies["y_axis"][ply]
    poly = ccw(frame_uv(mid, o[:, None], x[:, None], y[:, None]))
    a, b, line = (q[ply] for q in _top_line(plies))
    start, end = holes.center, holes.center + embedment * holes.axis
    margin = np.full(holes.count, np.inf)
    for p in (start, end):
        s = np.einsum("ij,ij->i", p - outer0, w)  # depth into the ply from its outer face
        margin = np.minimum(margin, np.minimum(s, t - s))
    # the entry point lies on the ply's top edge: inside its ends; the tip inside the outline
    along = np.einsum("ij,ij->i", start - a, line)
    margin = np.minimum(margin, np.minimum(along, np.einsum("ij,ij->i", b - a, line) - along))
    margin = np.minimum(margin, inside_margin(frame_uv(end, o, x, y), poly))
    return margin - r
