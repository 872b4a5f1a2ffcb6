"""Figure helpers: the support cones drawn as one mesh stand where the supports are."""

from __future__ import annotations

import numpy as np


def test_support_cones_one_mesh_apex_on_every_point():
    import pyvista as pv

    from hexfem.report.render import _cones

    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, (7, 3))
    h = 0.05
    cones = _cones(pts, h)
    one = pv.Cone(center=(0, 0, -h / 2), direction=(0, 0, 1), height=h, radius=h / 2).triangulate()
    assert cones.n_cells == 7 * one.n_cells and cones.n_points == 7 * one.n_points
    P = np.asarray(cones.points).reshape(7, one.n_points, 3)
    for p, c in zip(pts, P):
        # apex (the highest point) on the support, base a disc of radius h/2 at h below it
        np.testing.assert_allclose(c[np.argmax(c[:, 2])], p, atol=1e-6)
        np.testing.assert_allclose(c[:, 2].min(), p[2] - h, atol=1e-6)
        np.testing.assert_allclose(np.linalg.norm(c[:, :2] - p[:2], axis=1).max(), h / 2, rtol=1e-5)
