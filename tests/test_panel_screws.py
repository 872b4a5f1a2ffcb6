"""Panel-to-ply screws (hexfem.fabrication.panelscrews): positions derived by hand, the check that each meets its ply.

Flat net of regular hexagons, side a = 6 m / 9, defaults: 12 mm panels and plies (vertical, one
per box side), 4 mm screws, 2 wall bolts per edge at a/3 and 2a/3, joints reaching 0.2 a from each
vertex, end distance 2.5 d = 10 mm. Candidate places at a/6, a/2, 5a/6 (midway between the bolts
and the ends); a/6 = 111 mm and 5a/6 lie within the joints' reach plus the end distance
(0.2 a + 10 mm = 143 mm of each end), a/2 is 111 mm from each bolt: one screw per ply, at the
middle of its side, centred on the ply's 12 mm top: 6 mm inside the panel's outline.
"""

from __future__ import annotations

import csv
import warnings

import numpy as np
import pytest

from hexfem.errors import GeometryWarning
from hexfem.fabrication import bill_of_materials, fabricate
from hexfem.fabrication.holes import Holes
from hexfem.fabrication.panelscrews import EMBEDMENT_DIAMETERS, screws_in_ply
from hexfem.net.grid import hexagon_net
from nets import tangent_net

A = 6.0 / 9
T_W, D = 0.012, 0.004


@pytest.fixture(scope="module")
def flat():
    net = hexagon_net(9, side=6.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        return fabricate(net.mesh)


def _plies_dict(pl):
    return {"normal": pl.normal, "thickness": pl.thickness, "outer": pl.outer, "inner": pl.inner,
            "origin": pl.origin, "x_axis": pl.x_axis, "y_axis": pl.y_axis}


def test_one_screw_per_ply_at_the_middle_of_each_side_6_mm_inside(flat):
    p, pl = flat.parts.panels, flat.parts.plies
    h = p.holes
    ply = flat.panel_screws["ply"]
    assert h.count == pl.count == 6 * p.count and np.array_equal(np.sort(ply), np.arange(pl.count))
    assert np.all(h.kind == "screw") and np.allclose(h.diameter, D) and np.allclose(h.axis, [0, 0, -1])
    for k in range(h.count):
        m = ply[k]
        assert pl.face[m] == h.part[k]  # into its own box's ply
        i, j = flat.mesh.edges[pl.edge[m]]
        vi, vj = flat.mesh.vertices[i], flat.mesh.vertices[j]
        mid = 0.5 * (vi + vj)
        inward = np.cross([0, 0, 1.0], vj - vi) / A * np.sign(pl.normal[m] @ np.cross([0, 0, 1.0], vj - vi))
        assert np.allclose(h.center[k], mid + 0.5 * T_W * inward, atol=1e-12)
    # the panels' volume net of six 4 mm holes through 12 mm
    np.testing.assert_allclose(p.volume, (1.5 * np.sqrt(3) * A * A - 6 * np.pi * (D / 2) ** 2) * 0.012, rtol=1e-12)


def test_every_screw_meets_its_ply_with_4_mm_either_side(flat):
    m = flat.panel_screws["margin_m"]
    # vertical plies, the screw square to the panel: (12 - 4) / 2 mm of ply either side all the way down
    np.testing.assert_allclose(m, (T_W - D) / 2, atol=1e-12)
    c = flat.summary()["counts"]
    assert c["panel_screws_in_ply"] == flat.parts.panels.holes.count and c["panel_screws_missing_ply"] == 0
    assert c["plies_without_panel_screw"] == 0
    assert bill_of_materials(flat)["hardware"]["panel_screws"] == 6 * flat.parts.panels.count


def test_the_old_bolt_placement_misses_the_ply(flat):
    # the M6 bolts 20 mm inside the outline stood 8 mm beyond the 12 mm ply's inner face:
    # margin -(20 - 12) mm - 3.5 mm; a screw 6 mm inside: +4 mm
    pl = flat.parts.plies
    m = 0
    i, j = flat.mesh.edges[pl.edge[m]]
    vi, vj = flat.mesh.vertices[i], flat.mesh.vertices[j]
    inward = pl.normal[m]
    mid = 0.5 * (vi + vj)
    centers = np.array([mid + 0.020 * inward, mid + 0.006 * inward])
    holes = Holes(part=np.full(2, pl.face[m]), center=centers, axis=np.tile([0, 0, -1.0], (2, 1)),
                  uv=np.zeros((2, 2)), diameter=np.array([0.007, D]), depth=np.full(2, 0.012),
                  kind=np.array(["bolt", "screw"]), fits=np.ones(2, bool))
    margin = screws_in_ply(holes, np.array([m, m]), _plies_dict(pl), embedment=0.024)
    np.testing.assert_allclose(margin, [-(0.020 - T_W) - 0.0035, (T_W - D) / 2], atol=1e-12)


def test_leaning_plies_keep_half_the_drift_beside_the_screw():
    # on a spherical cap the plies lean against their panels' normals by theta: the screw, square
    # to the panel, crosses the ply's mid-plane half its embedment l down, so its ends lie
    # (l / 2) |w . a| from that plane: margin t_w / 2 - (l / 2) |w . a| - d / 2 (less where an end of
    # the ply is nearer)
    mesh, _ = tangent_net(9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        fab = fabricate(mesh, wall_height=0.1)
    h, pl = fab.parts.panels.holes, fab.parts.plies
    ply = fab.panel_screws["ply"]
    ell = EMBEDMENT_DIAMETERS * D
    lean = np.abs(np.einsum("ij,ij->i", pl.normal[ply], h.axis))
    assert lean.max() > 0.01  # the plies do lean
    hand = T_W / 2 - 0.5 * ell * lean - D / 2
    m = fab.panel_screws["margin_m"]
    assert np.all(m <= hand + 1e-12)
    assert np.mean(np.isclose(m, hand, atol=1e-9)) > 0.9
    assert fab.summary()["counts"]["panel_screws_missing_ply"] == int(np.sum(m < 0))


def test_shop_files_carry_the_screws(flat, tmp_path):
    from hexfem.fabrication.shopfiles import write_shop_files

    write_shop_files(flat, tmp_path, stl=False, step=False, rhino=False, obj=False)
    rows = list(csv.DictReader(open(tmp_path / "parts.csv")))
    panel_rows = [r for r in rows if r["part"] == "panel"]
    assert len(panel_rows) == flat.parts.panels.count and all(int(r["holes"]) == 6 for r in panel_rows)
    import ezdxf

    circles = ezdxf.readfile(tmp_path / "panels.dxf").modelspace().query("CIRCLE")
    assert len(circles) == flat.parts.panels.holes.count
    assert all(c.dxf.radius == pytest.approx(D / 2 * 1000, rel=1e-12) for c in circles)


def test_cup_strips_inside_the_plies_match_points_sampled_in_the_ply_solids(flat):
    # independent of the closed form t_w / sin psi: sample each cup face of a few joints, keep the
    # points inside the ply behind it (the ply's 8 corners' convex hull), and take the largest
    # distance of those from the fold
    from scipy.spatial import Delaunay

    ov = flat.cup_overlap
    jo, pl = flat.parts.joints, flat.parts.plies
    assert ov["count"] == jo.count  # every cup meets plies on a flat net
    g = np.linspace(0, 1, 161)
    uu, vv = np.meshgrid(g, g)
    keep = uu + vv <= 1
    uu, vv = uu[keep], vv[keep]
    rows = ov["strips"]
    for row in rows[:: max(1, len(rows) // 12)]:
        j, s, side, m, width = int(row[0]), int(row[1]), int(row[2]), int(row[3]), row[4]
        k = int(jo.sides[j])
        pts = jo.points[jo.point_offsets[j]: jo.point_offsets[j + 1]]
        apex, a, b = pts[0], pts[1 + s], pts[1 + (s + 1) % k]
        fold, other = (a, b) if side == 0 else (b, a)
        x = apex + uu[:, None] * (fold - apex) + vv[:, None] * (other - apex)
        inside = Delaunay(np.concatenate([pl.outer[m], pl.inner[m]])).find_simplex(x) >= 0
        line = (fold - apex) / np.linalg.norm(fold - apex)
        rel = x[inside] - apex
        rho = np.linalg.norm(rel - (rel @ line)[:, None] * line, axis=1)
        step = np.linalg.norm(other - apex) / 160
        assert rho.max() == pytest.approx(width, abs=1.5 * step)
    # the summary carries it
    s = flat.summary()
    assert s["counts"]["joints_overlapping_plies"] == jo.count and s["cup_ply_overlap"]["max_m"] == ov["max_m"]
