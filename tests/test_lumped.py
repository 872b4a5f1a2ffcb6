"""Line masses spread to the nodes on a line (hexfem.fem.lumped), derived by hand."""

import numpy as np
import pytest

from hexfem.errors import InputError
from hexfem.fem.lumped import line_mass_forces, line_mass_weights


def _line_nodes():
    # A 2 m segment from a = (1, 2, 0) along (3, 4, 0) / 5 with nodes at arc lengths 0, 0.5, 0.8, 2
    # (shuffled), and distractors: a node 1.5e-6 m off the line (tol 1e-6), one 1e-3 m beyond its end
    # and one at 5e-7 m off the line (on it, within tol).
    a = np.array([1.0, 2.0, 0.0])
    d = np.array([0.6, 0.8, 0.0])
    n = np.array([-0.8, 0.6, 0.0])
    s = np.array([0.8, 2.0, 0.0, 0.5])
    on = a + s[:, None] * d
    extra = np.array([a + 1.2 * d + 1.5e-6 * n, a + 2.001 * d, a + 1.4 * d + 5e-7 * np.array([0, 0, 1.0])])
    pts = np.vstack([extra[:2], on[:2], extra[2:], on[2:]])
    return a, a + 2.0 * d, pts


def test_shares_are_the_half_intervals():
    a, b, pts = _line_nodes()
    (ids, share), = line_mass_weights(pts, np.array([[a, b]]), tol=1e-6)
    # along the line: s = 0 (index 5), 0.5 (6), 0.8 (2), 1.4 (4, within tol), 2.0 (3)
    assert ids.tolist() == [5, 6, 2, 4, 3]
    # each node carries half of each neighbouring interval, over the 2 m length
    expected = np.array([0.25, 0.25 + 0.15, 0.15 + 0.3, 0.3 + 0.3, 0.3]) / 2.0
    assert share == pytest.approx(expected, abs=1e-6)  # the 5e-7 m offset node: s within 1e-6


def test_forces_sum_to_the_weight_and_many_segments():
    a, b, pts = _line_nodes()
    g = np.array([0.0, 0.0, -9.81])
    f = line_mass_forces(pts, np.array([[a, b], [b, a]]), np.array([3.0, 1.0]), g, tol=1e-6)
    assert f.sum(axis=0) == pytest.approx(4.0 * g, rel=1e-12)
    assert np.all(f[[0, 1]] == 0.0)  # the distractors carry nothing


def test_a_line_off_the_nodes_is_refused():
    a, b, pts = _line_nodes()
    with pytest.raises(InputError, match="does not end at nodes"):
        line_mass_weights(pts, np.array([[a, a + 0.5 * (b - a) * 1.3]]), tol=1e-6)
    with pytest.raises(InputError, match="meets 0 node"):
        line_mass_weights(pts, np.array([[a + [0, 0, 1], b + [0, 0, 1]]]), tol=1e-6)
