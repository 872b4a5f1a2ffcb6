"""The hexagon net on an equilateral triangle subdivided into n segments per side."""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .polymesh import PolyMesh

__all__ = ["HexNet", "hexagon_net", "HEX_RING"]

#: Lattice offsets (du, dv) of the six corners of the hexagon around a centre (u, v),
#: counter-clockwise seen from +z.
HEX_RING = np.array([(0, -1), (1, -1), (1, 0), (0, 1), (-1, 1), (-1, 0)], dtype=np.int64)


@dataclass(frozen=True, eq=False)
class HexNet:
    """A hexagon net and the lattice it was built on.

    Attributes
    ----------
    mesh : PolyMesh
        Vertices (N, 3) in metres (z = 0) and hexagonal faces, counter-clockwise from +z.
    n : int
        Segments per triangle side.
    side : float
        Triangle side length L in metres.
    lattice : (N, 2) int array
        Lattice coordinates (u, v) of every vertex; position = A + u e1 + v e2 with
        e1 = (L/n, 0), e2 = (L/n)(1/2, sqrt(3)/2), A = (0, 0).
    centres : (F, 2) int array
        Lattice coordinates of every hexagon's centre.
    corner_vertices : (3, k) int array
        For each triangle corner A, B, C, the vertices nearest to it (k = 2: the net cuts
        every corner with one edge whose two ends are equally near).
    """

    mesh: PolyMesh
    n: int
    side: float
    lattice: np.ndarray
    centres: np.ndarray
    corner_vertices: np.ndarray

    @property
    def triangle_corners(self) -> np.ndarray:
        """(3, 3) coordinates of the triangle corners A, B, C."""
        return _lattice_to_xyz(np.array([(0, 0), (self.n, 0), (0, self.n)]), self.n, self.side)

    def summary(self) -> dict:
        """The JSON summary of the net (what ``hexfem grid`` writes beside the OBJ)."""
        mesh = self.mesh
        out = {"n": self.n, "side_m": self.side, "edge_length_m": self.side / self.n}
        out.update(mesh.summary())
        out.update(
            {
                "faces": mesh.faces_array.tolist(),
                "hex_graph_edges": mesh.face_adjacency.tolist(),
                "boundary_vertices": mesh.boundary_vertices.tolist(),
                "corner_vertices": self.corner_vertices.tolist(),
                "lattice_uv": self.lattice.tolist(),
                "face_centres_uv": self.centres.tolist(),
                "euler_characteristic": mesh.euler_characteristic,
            }
        )
        return out


def _lattice_to_xyz(uv: np.ndarray, n: int, side: float) -> np.ndarray:
    h = side / n
    u, v = uv[:, 0].astype(float), uv[:, 1].astype(float)
    return np.column_stack([h * (u + 0.5 * v), h * (np.sqrt(3.0) / 2.0) * v, np.zeros(len(u))])


def _check_n(n: object) -> int:
    if isinstance(n, bool) or not isinstance(n, numbers.Integral):
        if isinstance(n, float) and n.is_integer():
            n = int(n)
        else:
            raise InputError(f"n must be a positive integer multiple of 3, got {n!r}")
    n = int(n)
    if n <= 0 or n % 3:
        raise InputError(f"n must be a positive integer multiple of 3, got {n}")
    return n


def _check_side(side: object) -> float:
    try:
        value = float(side)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"side must be a positive finite length in metres, got {side!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise InputError(f"side must be a positive finite length in metres, got {side!r}")
    return value


def hexagon_net(n: int, *, side: float = 6.0) -> HexNet:
    """Build the hexagon net on an equilateral triangle.

    The triangle ABC (A at the origin, B on +x, C above) has each side split into ``n``
    segments, giving lattice nodes (u, v) with u, v >= 0 and u + v <= n. Hexagon centres are
    the nodes with u - v = 0 (mod 3) whose six neighbours lie in the triangle, i.e.
    1 <= u, 1 <= v, u + v <= n - 1; this class contains the triangle's corners, so the net
    has the triangle's full D3 symmetry. Removing the centres leaves the honeycomb.

    Parameters
    ----------
    n : int
        Segments per side, a positive multiple of 3.
    side : float, optional
        Side length L in metres (default 6 m). Hexagon edges are L / n long.

    Returns
    -------
    HexNet
    """
    n = _check_n(n)
    side = _check_side(side)
    u, v = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    is_centre = (u >= 1) & (v >= 1) & (u + v <= n - 1) & ((u - v) % 3 == 0)
    cu, cv = u[is_centre], v[is_centre]
    order = np.lexsort((cu, cv))  # rows of constant v, then u
    centres = np.column_stack([cu[order], cv[order]])

    ring = centres[:, None, :] + HEX_RING[None, :, :]  # (F, 6, 2)
    used = np.zeros((n + 1, n + 1), dtype=bool)
    used[ring[..., 0].ravel(), ring[..., 1].ravel()] = True
    vu, vv = np.nonzero(used)
    vorder = np.lexsort((vu, vv))
    lattice = np.column_stack([vu[vorder], vv[vorder]])
    vid = -np.ones((n + 1, n + 1), dtype=np.int64)
    vid[lattice[:, 0], lattice[:, 1]] = np.arange(len(lattice))
    faces = vid[ring[..., 0], ring[..., 1]]

    mesh = PolyMesh.from_faces(_lattice_to_xyz(lattice, n, side), faces)
    corners = np.array([(0, 0), (n, 0), (0, n)])
    # lattice metric: |du e1 + dv e2|^2 ∝ du^2 + du dv + dv^2
    du = lattice[None, :, 0] - corners[:, None, 0]
    dv = lattice[None, :, 1] - corners[:, None, 1]
    d2 = du * du + du * dv + dv * dv
    corner_vertices = np.array(
        [np.sort(np.flatnonzero(row == row.min())) for row in d2], dtype=np.int64
    )
    return HexNet(
        mesh=mesh,
        n=n,
        side=side,
        lattice=lattice,
        centres=centres,
        corner_vertices=corner_vertices,
    )
