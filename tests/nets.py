"""Test nets with known geometry shared by the fabrication and shop-file tests and bench."""

from __future__ import annotations

import numpy as np

from hexfem.net.grid import hexagon_net
from hexfem.net.polymesh import PolyMesh


def tangent_net(n: int = 9, *, side: float = 6.0, radius: float = 5.0) -> tuple[PolyMesh, np.ndarray]:
    """A hexagon net with exactly planar faces whose planes are tangent to a sphere.

    Face f's plane touches the sphere at the radial projection t_f of the flat face centroid
    (so its normal is (t_f - centre) / R). Each vertex is the point nearest to the radial
    projection of its flat position that lies on the planes of all its faces
    (x = x0 + N^T (N N^T)^-1 (d - N x0)): the intersection of three planes inside, a line or
    a plane on the boundary.

    Returns
    -------
    mesh : PolyMesh
    normals : (F, 3)
        The face normals by construction.
    """
    mesh = hexagon_net(n, side=side).mesh
    centre = np.array([side / 2, side * np.sqrt(3) / 6, -radius])

    def radial(p):
        d = p - centre
        return centre + radius * d / np.linalg.norm(d, axis=-1, keepdims=True)

    touch = radial(mesh.face_centroids)
    normals = (touch - centre) / radius
    offsets = np.einsum("ij,ij->i", normals, touch)
    x0 = radial(mesh.vertices)
    vf = mesh.vertex_face.tocsr()
    out = np.empty_like(x0)
    for i in range(mesh.n_vertices):
        fs = vf.indices[vf.indptr[i] : vf.indptr[i + 1]]
        N, d = normals[fs], offsets[fs]
        out[i] = x0[i] + N.T @ np.linalg.solve(N @ N.T, d - N @ x0[i])
    return mesh.with_vertices(out), normals


def two_squares(a: float) -> PolyMesh:
    """Two square panels of side ``a`` in a row along x, in the z = 0 plane (vertices 0-2 at y = 0)."""
    v = np.array([[0, 0, 0], [a, 0, 0], [2 * a, 0, 0], [0, a, 0], [a, a, 0], [2 * a, a, 0]], float)
    return PolyMesh.from_faces(v, [[0, 1, 4, 3], [1, 2, 5, 4]])


def analyze_two_boxes(tmp_path, *extra: str, side: float, joint_kg: float) -> tuple[int, dict]:
    """``hexfem analyze --walls 0.1`` of two square panels of ``side`` in a row (clamped along x = 0,
    every joint ``joint_kg``): the exit code and results.json (``{}`` when none was written)."""
    import json
    import warnings

    from hexfem.net.io import write_obj
    from pipeline.cli import main

    path = tmp_path / "pair.obj"
    write_obj(path, two_squares(side))
    out = tmp_path / "res"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["analyze", str(path), "-o", str(out), "--walls", "0.1", "--supports", "x=0:clamped",
                   "--mesh-size", "0.05", "--joint-mass", str(joint_kg), *extra, "-q"])
    results = out / "results.json"
    return rc, (json.loads(results.read_text()) if results.is_file() else {})
