"""Reference problems: square plates and planar hexagon domes, with their closed-form values.

The validation problems the tests and benchmarks share, for users who want to check the FEM
themselves: the unit square panel and a structured quad mesh of it, hard simple supports,
a hexagon net lifted onto exactly planar faces (a discrete dome), walls hung under its edges,
and the closed-form plate values; structured rectangles and faceted cylinders for the buckling checks.

References
----------
[TW] S. Timoshenko, S. Woinowsky-Krieger, Theory of Plates and Shells, 2nd ed., 1959:
     simply supported square, uniform load q (sec. 30, Table 8, nu = 0.3):
     w_c = 0.00406 q a^4 / D, M_x = M_y = 0.0479 q a^2 at the centre (Navier series:
     0.00406235, 0.047886); clamped square (Table 35): w_c = 0.00126 q a^4 / D (0.00126532,
     Taylor & Govindjee 2004), M_x = -0.0513 q a^2 at the middle of an edge.
[M]  Mindlin plate, hard simple support: for simply supported polygonal plates
     w_M = w_K + M_K / (kappa G h) with the moment sum M = (Mx + My) / (1 + nu) (Wang, Reddy
     & Lee, Shear Deformable Beams and Plates, 2000, ch. 8); with nu = 0.3, kappa = 5/6:
     w_c = (0.00406235 + 0.021051 (h/a)^2) q a^4 / D (FEM-NOTES).
"""

from __future__ import annotations

import numpy as np

from ..net.polymesh import PolyMesh
from .meshing import SurfaceMesh
from .problem import PART_PANEL, PART_WALL, parse_support

WC_SS = 0.00406235  # [TW] SS square, centre deflection, q a^4 / D (nu = 0.3)
WC_SS_SHEAR = 0.021051  # [M] Mindlin term of the SS square, (h/a)^2 q a^4 / D (nu = 0.3)
MC_SS = 0.047886  # [TW] SS square, centre moment, q a^2 (nu = 0.3)
WC_CL = 0.00126532  # [TW] clamped square, centre deflection, q a^4 / D (Taylor & Govindjee)
ME_CL = -0.0513  # [TW] clamped square, edge-middle moment, q a^2

__all__ = [
    "MC_SS",
    "ME_CL",
    "WC_CL",
    "WC_SS",
    "WC_SS_SHEAR",
    "hard_ss",
    "navier_mindlin_ss",
    "faceted_cylinder",
    "planar_dome",
    "square",
    "structured_rectangle",
    "structured_square",
    "with_edge_walls",
]


def square(a: float = 1.0) -> PolyMesh:
    """The square [0, a]^2 at z = 0 as one face, normal +z."""
    return PolyMesh.from_faces(np.array([[0, 0, 0], [a, 0, 0], [a, a, 0], [0, a, 0.0]]), [[0, 1, 2, 3]])


def structured_square(a: float, n: int) -> SurfaceMesh:
    """n x n structured quads on [0, a]^2 (one part), corners as vertex nodes."""
    x = np.linspace(0.0, a, n + 1)
    X, Y = np.meshgrid(x, x, indexing="ij")
    nodes = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    conn = np.column_stack(
        [idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
    )
    corners = np.array([idx[0, 0], idx[-1, 0], idx[-1, -1], idx[0, -1]])
    return SurfaceMesh(nodes, conn, np.zeros(len(conn), dtype=np.int64), "quad", corners, a / n)


def structured_rectangle(a: float, b: float, nx: int, ny: int) -> tuple[PolyMesh, SurfaceMesh]:
    """The rectangle [0, a] x [0, b] at z = 0 as one face, and nx x ny structured quads of it."""
    x = np.linspace(0.0, a, nx + 1)
    y = np.linspace(0.0, b, ny + 1)
    X, Y = np.meshgrid(x, y, indexing="ij")
    nodes = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange(X.size).reshape(nx + 1, ny + 1)
    conn = np.column_stack(
        [idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
    )
    corners = np.array([idx[0, 0], idx[-1, 0], idx[-1, -1], idx[0, -1]])
    mesh = PolyMesh.from_faces(nodes[corners], [[0, 1, 2, 3]])
    return mesh, SurfaceMesh(nodes, conn, np.zeros(len(conn), dtype=np.int64), "quad", corners, min(a / nx, b / ny))


def faceted_cylinder(radius: float, length: float, facets: int, nz: int,
                     angle: float = np.pi / 2) -> tuple[PolyMesh, SurfaceMesh]:
    """A cylinder segment about the z axis of ``facets`` planar strips, each nz quads long.

    The strips span the angle 0 ... ``angle`` from +x towards +y (a quarter by default: with
    symmetry planes x = 0 and y = 0 a whole cylinder), their corners on the circle, normals
    outwards; the structured mesh's nodes on the strip edges are shared.
    """
    th = np.linspace(0.0, angle, facets + 1)
    z = np.linspace(0.0, length, nz + 1)
    TH, Z = np.meshgrid(th, z, indexing="ij")
    nodes = np.column_stack([radius * np.cos(TH).ravel(), radius * np.sin(TH).ravel(), Z.ravel()])
    idx = np.arange(TH.size).reshape(facets + 1, nz + 1)
    conn = np.column_stack([idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()])
    part = np.repeat(np.arange(facets), nz)
    vid = np.r_[idx[:, 0], idx[:, -1]]
    faces = [[j, facets + 1 + j, facets + 2 + j, j + 1] for j in range(facets)]
    mesh = PolyMesh.from_faces(nodes[vid], faces)
    return mesh, SurfaceMesh(nodes, conn, part, "quad", vid, length / nz)


def hard_ss(mesh, a: float = 1.0) -> list:
    """Hard simple support of the square [0, a]^2 for the shell model.

    w = 0 and the tangential rotation fixed on every edge, and two in-plane point restraints
    (vertices 0 and 1) against the membrane rigid motions (no in-plane load, so they carry
    nothing).
    """
    return [parse_support(mesh, s) for s in
            ("x=0:uz,rx", f"x={a}:uz,rx", "y=0:uz,ry", f"y={a}:uz,ry", "0:ux,uy", "1:uy")]


def navier_mindlin_ss(h_over_a: float, nu: float = 0.3, kappa: float = 5 / 6, terms: int = 201) -> float:
    """Centre deflection of a simply supported square under uniform load, in q a^4 / D.

    Kirchhoff part: Navier series ([TW] sec. 30: 0.00406 q a^4 / D). Mindlin part ([M]):
    w_M = w_K + M_K / (kappa G h) with M_K(centre) from its series. With nu = 0.3 this is
    0.00406235 + 0.021051 (h/a)^2.
    """
    m = np.arange(1, terms + 1, 2)[:, None].astype(float)
    n = m.T
    s = np.sin(m * np.pi / 2) * np.sin(n * np.pi / 2)
    w_k = (16 / np.pi**6 * s / (m * n * (m**2 + n**2) ** 2)).sum()
    moment_sum = (16 / np.pi**4 * s / (m * n * (m**2 + n**2))).sum()  # in q a^2
    # M / (kappa G h) in units of q a^4 / D: D / (kappa G h a^2) = h^2 / (6 (1 - nu) kappa a^2)
    return float(w_k + moment_sum * h_over_a**2 / (6 * (1 - nu) * kappa))


def planar_dome(n: int = 12, side: float = 6.0, rise: float = 1.5):
    """hexagon_net(n) lifted onto the tangent planes of a paraboloid at the hexagon centres.

    The paraboloid is z = rise - k |p - o|^2 (o the triangle's centroid, z = 0 at its
    corners). A hexagon vertex is equidistant from the centres of its hexagons (it is their
    Voronoi vertex), and the tangent plane at c is z = rise - k (|p - o|^2 - |p - c|^2), so
    every incident plane gives the vertex the same height: every hexagon is exactly planar
    (a discrete dome, no planarization needed). Returns ``(net, mesh)``.
    """
    from ..net.grid import hexagon_net

    net = hexagon_net(n, side=side)
    m = net.mesh
    h = side / n
    c = np.column_stack([h * (net.centres[:, 0] + 0.5 * net.centres[:, 1]),
                         h * np.sqrt(3) / 2 * net.centres[:, 1]])
    o = np.array([side / 2, side * np.sqrt(3) / 6])
    k = rise / (side / np.sqrt(3)) ** 2
    f = np.repeat(np.arange(m.n_faces), m.face_sizes)
    p = m.vertices[m.face_indices, :2]
    z = np.zeros(m.n_vertices)
    z[m.face_indices] = rise - k * (np.sum((p - o) ** 2, 1) - np.sum((p - c[f]) ** 2, 1))
    v = m.vertices.copy()
    v[:, 2] = z
    return net, m.with_vertices(v)


def with_edge_walls(mesh: PolyMesh, height: float):
    """A planar wall under every edge, hung along the edge-averaged normal (ends not joined).

    Returns ``(mesh, kind)``: the panels followed by one wall per edge, and the part of each
    face (PART_PANEL or PART_WALL).
    """
    nv, ne = mesh.n_vertices, mesh.n_edges
    ef = mesh.edge_faces
    n = mesh.face_normals[ef[:, 0]] + np.where(ef[:, 1:] >= 0, mesh.face_normals[np.maximum(ef[:, 1], 0)], 0.0)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    a, b = mesh.edges.T
    v = np.vstack([mesh.vertices, mesh.vertices[a] - height * n, mesh.vertices[b] - height * n])
    faces = [list(f) for f in mesh.faces] + [[a[e], b[e], nv + ne + e, nv + e] for e in range(ne)]
    kind = np.r_[np.full(mesh.n_faces, PART_PANEL), np.full(ne, PART_WALL)]
    return PolyMesh.from_faces(v, faces), kind
