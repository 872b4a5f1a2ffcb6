"""Accuracy-targeted analysis of panel boxes (issue 18): which singular points get a ball, and
estimates checked against a finer reference on a small box structure built in the test.

The structure: a planar hexagon dome (``hexfem.fem.cases.planar_dome``: every hexagon exactly
planar), fabricated as panel boxes (walls hanging along the node axes), clamped along the
outlines of its three corner hexagons as the default pavilion is, under its self-weight.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from hexfem.errors import ConvergenceWarning, GeometryWarning
from hexfem.fem import Loads, parse_support
from hexfem.fem.accuracy import quantities, singular_set, targeted_analysis
from hexfem.fem.accuracy.sequence import BALL_KINDS
from hexfem.fem.meshing import mesh_parts
from hexfem.fem.shell import solve_shell
from hexfem.materials import Material

PLY = Material("plywood-test", 8.0e9, 0.3, 550.0, 12.0e6)


def dome_boxes(wall_plies: int):
    """Panel boxes of a 6-segment planar dome (4 hexagons: three feet and the crown) (1.2 m, rise 0.25 m, walls 50 mm, 10 mm plies)."""
    from hexfem.fabrication import fabricate
    from hexfem.fem.boxes import panel_boxes
    from hexfem.fem.cases import planar_dome

    net, mesh = planar_dome(6, side=1.2, rise=0.25)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)  # holes that do not fit the short walls
        fab = fabricate(mesh, panel_thickness=0.01, wall_height=0.05, wall_thickness=0.01, panel_material=PLY,
                        wall_material=PLY, joint_proportion=0.3)
    st = panel_boxes(fab, wall_plies=wall_plies).structure
    feet = parse_support(mesh, "corner-faces:clamped", corners=net.corner_vertices)
    return st, [feet], Loads()


@pytest.fixture(scope="module", params=[1, 2], ids=["one-ply", "two-ply"])
def targeted(request):
    st, sup, loads = dome_boxes(request.param)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        ta = targeted_analysis(st, sup, loads, model="shell", tol=0.02, max_dofs=60_000)
    return st, sup, loads, ta, request.param


def test_strong_support_points_are_resolved(targeted):
    # the clamped feet's singular points (ends and corners of the clamped outlines) carry the
    # reactions and hold back the displacement: every strong one is refined whatever its
    # stress, so that on the finest mesh the elements within the excluded radius R of it are
    # at most R / 2 (its rim resolved, RIM_RESOLVED of hexfem.fem.accuracy.measures)
    from hexfem.fem.adapt import stress_indicator

    st, sup, loads, ta, _ = targeted
    sing = ta.singular
    feet = sing.strong(ta.tols["max_von_mises"]) & np.isin(sing.kinds, BALL_KINDS)
    assert feet.sum() >= 3
    _, centre, size = stress_indicator(ta.result)
    for p in sing.points[feet]:
        near = np.linalg.norm(centre - p, axis=1) < sing.radius
        assert near.any()
        assert size[near].max() <= 0.5 * sing.radius, (p, size[near].max(), sing.radius)


def test_estimates_bound_the_error_against_a_finer_reference(targeted):
    # the reference: the sequence's own size field two levels beyond its finest mesh (4 times
    # the elements). Every estimate made must bound the true error of the finest mesh against
    # it (an estimate is an error bound with its safety factor); a quantity without an estimate
    # (differences not shrinking) must not be called met. The two-ply boxes (as fabricated, the
    # default) must give at least one estimate; the one-ply model of the same fabrication (walls
    # of one ply on interior edges, bevelled panels) diverges mildly on this dome (largest
    # displacement steps +0.14 %, +0.36 %; stress +1.3 %, +1.4 %) and must then say "not estimable".
    st, sup, loads, ta, plies = targeted
    assert ta.error_estimate()["meshes"] >= 3
    h, fld = ta.refined(2)
    ref = solve_shell(st, sup, loads, surface=mesh_parts(st.mesh, mesh_size=h, element="quad", size_field=fld,
                                                          structured=True))
    assert ref.dofs > 3 * ta.rows[-1]["dofs"]
    q = quantities(ref, ta.singular, tol=ta.tols["max_von_mises"])
    made = 0
    for name in ("max_displacement", "max_von_mises"):
        e = ta.estimates[name]
        true = abs(e.fine / q[name] - 1.0)
        if np.isfinite(e.gci):
            made += 1
            assert true <= e.gci, (name, true, e.gci)
        else:
            assert ta.verdict != "met"
    if plies == 2:
        assert made >= 1
    elif made == 0:
        assert ta.verdict == "not estimable"
