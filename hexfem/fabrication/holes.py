"""Holes in the fabricated parts: wall bolts, wall pilot holes for the joint screws (panel screws: :mod:`.panelscrews`)."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..net.geometry import ccw, frame_uv, inside_margin, unit
from ..net.polymesh import PolyMesh

__all__ = ["Holes", "wall_bolt_holes", "pilot_holes", "drop_clashing"]


@dataclass(frozen=True, eq=False)
class Holes:
    """Holes of one kind of part.

    Attributes
    ----------
    part : (H,) int
        Index of the part (face id for panels, edge id for walls, joint index for joints).
    center : (H, 3)
        Centre on the part's reference surface [m].
    axis : (H, 3)
        Unit drilling direction (pilot holes: the joint screw's axis).
    uv : (H, 2)
        Centre in the part's 2-D frame (panels and walls; NaN for joints) [m].
    diameter : (H,)
        [m].
    depth : (H,)
        Material thickness drilled through [m].
    kind : (H,) str
        ``"bolt"`` (panel/wall bolts), ``"screw"`` (joint apertures), ``"pilot"`` (wall
        holes for the joint screws).
    fits : (H,) bool
        The hole keeps at least its radius from the part's outline (holes that do not are
        left out by :func:`hexfem.fabrication.fabricate` and counted in
        ``Fabrication.dropped_holes``).
    """

    part: np.ndarray
    center: np.ndarray
    axis: np.ndarray
    uv: np.ndarray
    diameter: np.ndarray
    depth: np.ndarray
    kind: np.ndarray
    fits: np.ndarray

    @property
    def count(self) -> int:
        """Number of holes."""
        return int(self.part.size)

    @property
    def removed_volume(self) -> np.ndarray:
        """(H,) material volume removed by each hole (cylinder through the part) [m³]."""
        return np.pi * (0.5 * self.diameter) ** 2 * self.depth

    def grouped(self, count: int) -> list[np.ndarray]:
        """Indices of the holes of each part ``0 .. count-1`` (in their order here)."""
        order = np.argsort(self.part, kind="stable")
        starts = np.searchsorted(self.part[order], np.arange(count + 1))
        return [order[starts[i] : starts[i + 1]] for i in range(count)]

    def subset(self, keep: np.ndarray) -> "Holes":
        """The holes selected by the mask or index array ``keep``."""
        return Holes(*(getattr(self, f)[keep] for f in _FIELDS))

    @staticmethod
    def uniform(part, center, axis, uv, *, diameter: float, depth: float, kind: str,
                fits: np.ndarray | None = None) -> "Holes":
        """Holes of one diameter, depth and kind (``fits`` default: all True)."""
        h = part.size
        return Holes(
            part=part, center=center, axis=axis, uv=uv, diameter=np.full(h, diameter),
            depth=np.full(h, depth), kind=np.full(h, kind),
            fits=np.ones(h, bool) if fits is None else fits,
        )

    @staticmethod
    def concat(parts: list["Holes"]) -> "Holes":
        """All holes of ``parts`` in order (the empty ones skipped)."""
        parts = [p for p in parts if p.count] or parts[:1]
        return Holes(*(np.concatenate([getattr(p, f) for p in parts]) for f in _FIELDS))

    @staticmethod
    def empty() -> "Holes":
        """No holes."""
        z = np.zeros(0)
        return Holes(
            np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 2)),
            z, z, np.zeros(0, "<U5"), np.zeros(0, bool),
        )


_FIELDS = tuple(f.name for f in fields(Holes))


def _fractions(m: int) -> np.ndarray:
    """``m`` evenly spaced positions inside (0, 1): 1/(m+1) ... m/(m+1)."""
    return (np.arange(m) + 1.0) / (m + 1.0)


def wall_bolt_holes(walls: dict, *, hole_diameter, edge_distance, holes_per_edge) -> Holes:
    """Bolt holes along every wall's top edge, ``edge_distance`` below it.

    ``walls`` holds the wall arrays (``edges``, ``uv``, ``origin``, ``x_axis``, ``y_axis``,
    ``normal``, ``thickness``) as :class:`hexfem.fabrication.Walls` names them.
    """
    m = holes_per_edge
    if m == 0:
        return Holes.empty()
    ne = walls["edges"].shape[0]
    s = _fractions(m)
    uv = walls["uv"]
    top_a, top_b = uv[:, 0], uv[:, 1]
    bot_a, bot_b = uv[:, 3], uv[:, 2]
    top = top_a[:, None] + s[None, :, None] * (top_b - top_a)[:, None]
    bot = bot_a[:, None] + s[None, :, None] * (bot_b - bot_a)[:, None]
    down = unit(bot - top)
    c_uv = (top + edge_distance * down).reshape(-1, 2)
    part = np.repeat(np.arange(ne), m)
    o, x, y = walls["origin"][part], walls["x_axis"][part], walls["y_axis"][part]
    center = o + c_uv[:, :1] * x + c_uv[:, 1:] * y
    return Holes.uniform(part, center, walls["normal"][part], c_uv, diameter=hole_diameter,
                         depth=walls["thickness"], kind="bolt")


def pilot_holes(walls: dict, screws: list[tuple], *, screw_diameter: float) -> tuple[Holes, np.ndarray, int]:
    """Pilot holes where the joint screw axes meet the walls.

    The axis is met with the plane through the wall's end at the joint's vertex spanned by
    the edge and the end's direction (it holds the joint's lateral edge exactly); the point
    is mapped into the wall's cut outline by its best-fit plane.

    Parameters
    ----------
    walls : dict
        Wall arrays as in :func:`wall_bolt_holes`, plus ``corners``.
    screws : list of (edge ids, centres (S, 3), axes (S, 3), vertex ids) tuples
        The joint apertures next to real walls.

    Returns
    -------
    holes : Holes
    source : (P,) int
        The screw of each pilot hole (index into the screws of ``screws`` in order).
    dropped : int
        Screws whose pilot misses the wall or comes closer to its outline than its radius.
    """
    r = 0.5 * screw_diameter
    e_all = np.concatenate([w[0] for w in screws])
    c_all = np.concatenate([w[1] for w in screws])
    a_all = np.concatenate([w[2] for w in screws])
    v_all = np.concatenate([w[3] for w in screws])
    corners = walls["corners"][e_all]
    at_first = walls["edges"][e_all, 0] == v_all
    top = np.where(at_first[:, None], corners[:, 0], corners[:, 1])
    bottom = np.where(at_first[:, None], corners[:, 3], corners[:, 2])
    along = np.where(at_first[:, None], corners[:, 1] - corners[:, 0], corners[:, 0] - corners[:, 1])
    wn = unit(np.cross(along, top - bottom))
    den = np.einsum("ij,ij->i", wn, a_all)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.einsum("ij,ij->i", wn, top - c_all) / den
    hit = (np.abs(den) > 1e-9) & (s > 0)
    e_h = e_all[hit]
    center = c_all[hit] + s[hit, None] * a_all[hit]
    wo = walls["origin"][e_h]
    wn = walls["normal"][e_h]
    center = center - np.einsum("ij,ij->i", center - wo, wn)[:, None] * wn  # onto the cut part
    uvp = frame_uv(center, wo, walls["x_axis"][e_h], walls["y_axis"][e_h])
    margin = inside_margin(uvp, ccw(walls["uv"][e_h]))
    ok = margin >= r
    # drilled along the screw (the ply it enters: :func:`hexfem.fabrication.plies.ply_holes`)
    pilots = Holes.uniform(e_h[ok], center[ok], a_all[hit][ok], uvp[ok], diameter=screw_diameter,
                           depth=walls["thickness"], kind="pilot")
    return pilots, np.flatnonzero(hit)[ok], int(e_all.size - ok.sum())


def drop_clashing(new: Holes, fixed: Holes, new_layer: np.ndarray | None = None) -> tuple[Holes, np.ndarray]:
    """Drop holes of ``new`` too close to other holes on the same part.

    A hole of ``new`` goes when it lies closer than one diameter (edge to edge) to an
    earlier hole of ``new`` or to any hole of ``fixed``. With ``new_layer`` ((H,) ints: the ply of
    each new hole on a wall plane), two new holes clash only in the same layer (screws into the
    two plies of an edge never meet), the fixed ones (bolts through every ply) with every layer.
    Returns the kept holes and the (H,) mask of ``new`` kept.
    """
    if new.count == 0:
        return new, np.zeros(0, bool)
    allh = Holes.concat([fixed, new])
    n_fixed = fixed.count
    layer = np.concatenate([np.full(n_fixed, -1), np.zeros(new.count, np.int64) if new_layer is None
                            else np.asarray(new_layer, np.int64)])
    order = np.lexsort((np.arange(allh.count), allh.part))
    part, c, d, layer = allh.part[order], allh.center[order], allh.diameter[order], layer[order]
    is_new = order >= n_fixed
    drop = np.zeros(allh.count, bool)
    max_per = int(np.bincount(part).max())
    for o in range(1, max_per):
        a, b = np.arange(allh.count - o), np.arange(o, allh.count)
        same = (part[a] == part[b]) & ((layer[a] == layer[b]) | ~is_new[a] | ~is_new[b])
        gap = np.linalg.norm(c[a] - c[b], axis=1) - 0.5 * (d[a] + d[b])
        clash = same & (gap < np.minimum(d[a], d[b])) & ~drop[a]
        # drop the later new hole of each clashing pair (a fixed hole is never dropped)
        victim = np.where(is_new[b], b, np.where(is_new[a], a, -1))
        drop[victim[clash & (victim >= 0)]] = True
    keep_sorted = ~drop & is_new
    keep = np.zeros(new.count, bool)
    keep[order[keep_sorted] - n_fixed] = True
    return new.subset(keep), keep
