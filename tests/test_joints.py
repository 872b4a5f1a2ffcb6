"""Joint forces of panel boxes against statics, bolt groups and connection capacities by hand.

Statics: a cantilever of two square boxes (box 0 clamped along x = 0, box 1 hanging from it by
their bolted wall pair and the two joints at its ends). The free body "box 1 and the two joints
at its free corners" is held only by what crosses the cut: the force on it across the bolt line
and from the two shared joints must balance its weight, and their moments its weight's moment,
both from the geometry and densities alone (the test's own sums of part weights and centroids).

Capacities by hand: EN 1993-1-8 Table 3.4 with Table 3.1 f_ub and the ISO 898-1 stress area of
M6 (20.1 mm2); EN 1995-1-1 (8.20) plywood embedment, (8.30) yield moment, and the Johansen
modes (8.6) written out for two equal plies (beta = 1, t1 = t2 = t), where they reduce to
(a) f t d, (c) f t d (sqrt 8 - 2) / 2, (d) = (e) 1.05 f t d / 3 (sqrt(4 + 12 M / (f d t^2)) - 1),
(f) 1.15 sqrt(2 M f d).
"""

from __future__ import annotations

import numpy as np
import pytest
from nets import analyze_two_boxes, two_squares

from hexfem.errors import InputError
from hexfem.fabrication import fabricate
from hexfem.fem.boxes import panel_boxes
from hexfem.fem.connections import (BOLT_SIZES, bolt_capacity, bolt_forces, bolt_size_for_hole,
                                    johansen_single_shear, plywood_embedment, screw_forces)
from hexfem.fem.jointcheck import check_joints
from hexfem.fem.joints import box_cuts
from hexfem.fem.problem import Loads, parse_support
from hexfem.fem.shell import solve_shell

A = 0.6  # panel side [m]
JOINT_KG = 0.5


@pytest.fixture(scope="module")
def cantilever():
    net = two_squares(A)
    with pytest.warns(Warning):  # pilot holes that do not fit the small joints
        fab = fabricate(net)
    boxes = panel_boxes(fab, joint_mass=JOINT_KG, joints="rigid")  # the screwed model: tests/test_screwed_boxes.py
    res = solve_shell(boxes.structure, [parse_support(net, "x=0:clamped")], Loads(), mesh_size=0.05)
    return fab, boxes, res


def _forces(boxes, res, loads=None):
    cuts = box_cuts(boxes, res)
    return cuts.forces(res.displacement, res.point_data["rotation"], loads or Loads(), res.reactions,
                       res.point_data["reaction_moment"])


def test_cut_forces_balance_the_weight_of_the_hanging_box(cantilever):
    fab, boxes, res = cantilever
    net, st = boxes.net, boxes.structure
    g = np.asarray(Loads().gravity, float)
    # box 1: its panel, its three boundary walls and half of the shared wall (two plies of t_w,
    # the default wall_plies = 2: box 1's own ply), plus the joints at its two free corners
    # (vertices 2 and 5)
    rho_p, rho_w = st.materials[0].density, st.materials[1].density
    t_p = float(fab.parts.panels.thickness)
    t_w = float(fab.parts.walls.thickness)
    h = float(fab.parts.walls.height)
    parts = [(A * A * t_p * rho_p, np.array([1.5 * A, 0.5 * A, 0.0]))]
    for (x0, y0), (x1, y1), share in (((A, 0), (2 * A, 0), 1.0), ((2 * A, 0), (2 * A, A), 1.0),
                                      ((2 * A, A), (A, A), 1.0), ((A, A), (A, 0), 1.0)):
        parts.append((share * A * h * t_w * rho_w, np.array([(x0 + x1) / 2, (y0 + y1) / 2, -h / 2])))
    parts += [(JOINT_KG, np.array([2 * A, 0, -h / 2])), (JOINT_KG, np.array([2 * A, A, -h / 2]))]
    mass = sum(m for m, _ in parts)
    weight = mass * g
    moment = sum(np.cross(x, m * g) for m, x in parts)

    cf = _forces(boxes, res)
    (li,) = np.flatnonzero(cf.edge == int(np.flatnonzero((np.sort(net.edges, 1) == [1, 4]).all(1))[0]))
    a_box, b_box = cf.edge_boxes[li]
    assert {a_box, b_box} == {0, 1}
    sign = 1.0 if b_box == 1 else -1.0  # the force on box 0 from box 1
    f_line = sign * cf.edge_force[li]
    m_line = sign * (cf.edge_moment[li] + np.cross(cf.edge_centre[li], cf.edge_force[li]))
    f_joints = np.zeros(3)
    m_joints = np.zeros(3)
    for k in np.flatnonzero((cf.pair_box == 1) & np.isin(cf.pair_vertex, [1, 4])):
        f_joints += cf.pair_force[k]
        m_joints += cf.pair_moment[k] + np.cross(net.vertices[cf.pair_vertex[k]], cf.pair_force[k])
    # the free body is held by -(what it passes on): passed on = its weight, to round-off
    np.testing.assert_allclose(f_line + f_joints, weight, rtol=0, atol=1e-9 * np.linalg.norm(weight))
    np.testing.assert_allclose(m_line + m_joints, moment, rtol=0, atol=1e-9 * np.linalg.norm(moment))
    # and the cut carries a real bending moment (about y: weight x lever ~ 0.3 m or more)
    assert abs(moment[1]) > 0.3 * A * np.linalg.norm(weight)


def test_every_joint_balances_its_own_weight(cantilever):
    _, boxes, res = cantilever
    cf = _forces(boxes, res)
    assert cf.diagnostics["joint_statics_error"] < 1e-10
    assert cf.diagnostics["edge_statics_error"] < 1e-10
    g = np.asarray(Loads().gravity, float)
    for v in cf.joint_vertex:
        into = cf.pair_force[cf.pair_vertex == v].sum(axis=0)
        # what the boxes pass into a joint is held by its weight alone (the support acts on the
        # wall it holds, not through the joint)
        np.testing.assert_allclose(into, -JOINT_KG * g, atol=1e-9 * np.abs(cf.pair_force).max())


def test_bolt_group_by_hand():
    along, toward_a = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])  # z = toward_a x along = -e_z
    bolts = np.array([[-0.1, 0, 0], [0.1, 0, 0]])
    # a lap joint in shear along its row: F / n per bolt, no tension
    shear, tension = bolt_forces([300.0, 0, 0], [0, 0, 0], bolts, along=along, toward_a=toward_a,
                                 top_z=-0.02, bottom_z=0.08)
    np.testing.assert_allclose(shear, [150.0, 150.0], rtol=1e-14)
    np.testing.assert_allclose(tension, 0.0, atol=1e-12)
    # torsion in the plane M about the normal: M r / sum r^2 = M / (2 * 0.1) per bolt, across the row
    shear, _ = bolt_forces([0, 0, 0], [0, 12.0, 0], bolts, along=along, toward_a=toward_a, top_z=-0.02, bottom_z=0.08)
    np.testing.assert_allclose(shear, [60.0, 60.0], rtol=1e-14)
    # a pull (B pulling A: force on A towards B, -toward_a) shared equally
    _, tension = bolt_forces([0, -80.0, 0], [0, 0, 0], bolts, along=along, toward_a=toward_a, top_z=-0.02, bottom_z=0.08)
    np.testing.assert_allclose(tension, [40.0, 40.0], rtol=1e-14)
    # a moment about the row: the plies bear on the edge on its side, lever 0.08 m or 0.02 m
    # (z = -e_z: a moment +e_x about the row presses the edge at z > 0, the bottom at 0.08 m)
    _, tension = bolt_forces([0, 0, 0], [4.0, 0, 0], bolts, along=along, toward_a=toward_a, top_z=-0.02, bottom_z=0.08)
    np.testing.assert_allclose(tension, [4.0 / 0.08 / 2] * 2, rtol=1e-14)
    _, tension = bolt_forces([0, 0, 0], [-4.0, 0, 0], bolts, along=along, toward_a=toward_a, top_z=-0.02, bottom_z=0.08)
    np.testing.assert_allclose(tension, [4.0 / 0.02 / 2] * 2, rtol=1e-14)
    # a row a little off its line (a tapered wall): the lever shrinks by the offset, 1 mm here
    _, tension = bolt_forces([0, 0, 0], [4.0, 0, 0], [[-0.1, 0, 0.001], [0.1, 0, -0.001]], along=along,
                             toward_a=toward_a, top_z=-0.02, bottom_z=0.08)
    np.testing.assert_allclose(tension, [4.0 / 0.079 / 2] * 2, rtol=1e-12)
    with pytest.raises(InputError, match="one row"):
        bolt_forces([1, 0, 0], [0, 0, 0], [[0, 0, 0], [0.1, 0, 0.05]], along=along, toward_a=toward_a,
                    top_z=-0.02, bottom_z=0.08)


def test_screw_group_by_hand():
    screws = np.array([[0.0, 0, -0.05], [0.1, 0, -0.05]])
    # the face the screws pass through: the plane y = 0, screws along +y; its corners
    face = np.array([[0.05, 0, 0.0], [-0.05, 0, -0.12], [0.15, 0, -0.12]])
    axis = [0, 1.0, 0]
    f, contact = screw_forces([0, 0, -20.0], [0, 0, 0], screws, screws.mean(axis=0), axis=axis, face=face)
    np.testing.assert_allclose(f, [[0, 0, -10.0], [0, 0, -10.0]], atol=1e-12)
    assert contact["moment_nm"] == 0.0
    # a moment about the line through the two screws (x at z = -0.05) goes to cup bearing: the face
    # presses at its far corner on the shorter side (the corner at z = 0, 0.05 m away; the others
    # lie 0.07 m below) and the screws pull: 3 N m / 0.05 m = 60 N, 30 N each along their axis
    f, contact = screw_forces([0, 0, 0], [3.0, 0, 0], screws, screws.mean(axis=0), axis=axis, face=face)
    assert contact["lever_m"] == pytest.approx(0.05, rel=1e-12)
    assert contact["tension_n"] == pytest.approx(60.0, rel=1e-12)
    np.testing.assert_allclose(np.abs(f), [[0, 30.0, 0], [0, 30.0, 0]], atol=1e-12)
    # one across it: a couple of forces M / (0.1 m) = 20 N, nothing left to bearing
    f, contact = screw_forces([0, 0, 0], [0, 2.0, 0], screws, screws.mean(axis=0), axis=axis, face=face)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), [20.0, 20.0], rtol=1e-12)
    assert contact["moment_nm"] == 0.0
    # three screws almost on a line (0.01 mm off it): the old least-squares group took the moment about
    # the line with a 0.01 mm lever (forces of 1e5 N); its lever is under 1 % of the group's, so it goes
    # to bearing like two screws' (3 N m over 0.05 m, 20 N per screw)
    three = np.array([[0.0, 0, -0.05], [0.05, 0, -0.05 + 1e-5], [0.1, 0, -0.05]])
    f, contact = screw_forces([0, 0, 0], [3.0, 0, 0], three, three.mean(axis=0), axis=axis, face=face)
    assert contact["tension_n"] == pytest.approx(3.0 / (0.05 - 1e-5 / 3), rel=1e-6)
    assert np.abs(f).max() == pytest.approx(contact["tension_n"] / 3, rel=1e-3)
    # one screw: a moment about its own axis is torsion nothing resists
    f, contact = screw_forces([0, 0, 0], [0, 0.5, 0], screws[:1], screws[0], axis=axis, face=face)
    assert np.all(np.isinf(f)) and contact["torsion_nm"] == pytest.approx(0.5)
    # four screws on a square of side 0.1 m take a moment about its normal as the classic bolt group:
    # M r / sum r^2 = 1 N m x 0.0707 / (4 x 0.005) = 3.54 N each
    sq = np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0, -0.1], [0, 0, -0.1]], float)
    f, contact = screw_forces([0, 0, 0], [0, 1.0, 0], sq, sq.mean(axis=0), axis=axis, face=face)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0 * np.sqrt(0.005) / (4 * 0.005), rtol=1e-12)


def test_en1993_bolt_resistances_by_hand():
    assert bolt_size_for_hole(0.007) == "M6"  # ISO 273 fine clearance of M6 6.4 mm, M8 8.4 mm
    cap = bolt_capacity(hole_diameter=0.007, ply_thickness=0.012, k_mod=0.9)
    # M6 8.8: alpha_v 0.6, f_ub 800 MPa, A_s 20.1 mm2, gamma_M2 1.25
    assert cap.f_v_rd == pytest.approx(0.6 * 800 * 20.1 / 1.25, rel=1e-12)  # 7718.4 N
    assert cap.f_t_rd == pytest.approx(0.9 * 800 * 20.1 / 1.25, rel=1e-12)  # 11577.6 N
    cap109 = bolt_capacity(hole_diameter=0.007, ply_thickness=0.012, k_mod=0.9, property_class="10.9")
    assert cap109.f_v_rd == pytest.approx(8040.0, rel=1e-12)  # 0.5 x 1000 x 20.1 / 1.25
    with pytest.raises(InputError, match="property class"):
        bolt_capacity(hole_diameter=0.007, ply_thickness=0.012, k_mod=0.9, property_class="12.9")
    with pytest.raises(InputError, match="too small"):
        bolt_size_for_hole(0.004)


def test_en1995_bearing_by_hand():
    d, t, rho_k = 0.006, 0.012, 460.0
    f_h = 0.11 * (1 - 0.01 * 6) * rho_k * 1e6  # (8.20), 47.564 MPa
    assert plywood_embedment(d, rho_k) == pytest.approx(f_h, rel=1e-12)
    m_y = 0.3 * 800 * 6**2.6 * 1e-3  # (8.30) in N m
    hand = {
        "a": f_h * t * d,
        "c": f_h * t * d * (np.sqrt(8) - 2) / 2,
        "d": 1.05 * f_h * t * d / 3 * (np.sqrt(4 + 12 * m_y / (f_h * d * t**2)) - 1),
        "f": 1.15 * np.sqrt(2 * m_y * f_h * d),
    }
    modes = johansen_single_shear(f_h, f_h, t, t, d, m_y)
    for k, val in hand.items():
        assert modes[k] == pytest.approx(val, rel=1e-12), k
    assert modes["b"] == pytest.approx(hand["a"], rel=1e-12)
    assert modes["e"] == pytest.approx(hand["d"], rel=1e-12)
    cap = bolt_capacity(hole_diameter=0.007, ply_thickness=t, k_mod=0.9)
    assert cap.mode == "c"
    assert cap.f_lat_rd == pytest.approx(0.9 * hand["c"] / 1.3, rel=1e-12)  # ~982 N
    washer = np.pi / 4 * (0.018**2 - 0.007**2)  # EN 1995-1-1 10.4.3(2): washers of 3 d = 18 mm for M6
    assert cap.f_ax_rd == pytest.approx(0.9 * 3 * 2.5e6 * washer / 1.3, rel=1e-12)
    # a lap joint of two plies with 2 bolts in shear: 1.2 kN along the row is 600 N per bolt
    shear, tension = bolt_forces([1200.0, 0, 0], [0, 0, 0], [[-0.1, 0, 0], [0.1, 0, 0]], along=[1.0, 0, 0],
                                 toward_a=[0, 1.0, 0], top_z=-0.02, bottom_z=0.08)
    u = cap.utilisation(shear, tension)
    np.testing.assert_allclose(u["plywood_lateral"], 600.0 / (0.9 * hand["c"] / 1.3), rtol=1e-12)
    np.testing.assert_allclose(u["bolt"], u["plywood_lateral"], rtol=1e-12)  # plywood governs, not steel


def test_joint_check_of_the_cantilever(cantilever):
    fab, boxes, res = cantilever
    jc = check_joints(fab, boxes, {"dead": (res, Loads())}, durations={"dead": "permanent"})
    s = jc.summary
    g = s["governing"]
    assert g["combination"] == "dead"
    assert g["vertex"] in (1, 4)  # the joints of the cut, not the clamped or the free ones
    assert 0 < jc.utilisation == g["utilisation"]
    (edge,) = s["edges"]
    # the cut's moment about the row (weight x lever) pulls the bolts: tension governs the bolts
    assert min(edge["bolt_tension_n"]) > 10 * max(edge["bolt_shear_n"])
    assert s["capacities"]["bolt"]["size"] == "M6"
    assert s["by_combination"]["dead"]["k_mod"] == 0.6


def test_cli_analyze_walls_checks_the_joints(tmp_path):
    rc, res = analyze_two_boxes(tmp_path, "--joints", "rigid", side=A, joint_kg=JOINT_KG)
    assert rc == 0
    joints = res["joints"]
    assert joints["joints_model"] == "rigid"
    g = joints["governing"]
    assert g["vertex"] in (1, 4) and 0 < g["utilisation"]
    assert joints["by_combination"][g["combination"]]["joint_statics_error"] < 1e-10
    # the joint at a free corner (vertex 2) passes on its own weight only
    (rec,) = [r for r in joints["joints"] if r["vertex"] == 2]
    (box,) = rec["boxes"]
    np.testing.assert_allclose(box["force_n"], -JOINT_KG * np.asarray(Loads().gravity), atol=1e-9)


def test_the_connection_forces_converge_with_the_mesh(cantilever):
    # the share of the cut's forces between the bolt line and the joints is a resultant over a
    # cut through a singular field (the axis): it converges, at first order (measured 223.3,
    # 236.0, 242.5, 245.7 N across the plies at h = 0.1, 0.05, 0.025, 0.0125 m). Three meshes
    # of ratio 2 give the observed order p = ln((f2 - f1) / (f3 - f2)) / ln 2.
    fab, boxes, _ = cantilever
    net = boxes.net
    util, across = [], []
    for h in (0.1, 0.05, 0.025):
        res = solve_shell(boxes.structure, [parse_support(net, "x=0:clamped")], Loads(), mesh_size=h)
        jc = check_joints(fab, boxes, {"dead": (res, Loads())}, durations={"dead": "permanent"})
        util.append(jc.utilisation)
        across.append(jc.summary["edges"][0]["force_local_n"][2])
    order = [np.log((f[1] - f[0]) / (f[2] - f[1])) / np.log(2.0) for f in (util, across)]
    # the force across the plies at first order; the governing utilisation (since washers of 3 d, a
    # screw group's: 0.491, 0.510, 0.515, p = 1.8) at least at first order
    assert 0.7 < order[1] < 1.5, across
    assert order[0] > 0.7, util
    # Richardson's estimate of the finest mesh's error (order 1): under 3 % here
    assert abs(util[2] - util[1]) / abs(util[2]) < 0.03


# ---------------------------------------------------------------------- the box sub-model
def test_box_submodel_moves_rigidly_with_a_rigid_global_motion(cantilever):
    # a rigid translation and small rotation of the global shell prescribed on the cut, no load:
    # the solid of walls and panels (tied at the T-junctions and the axis, with its holes) must
    # follow it exactly and carry no stress (E theta ~ 2 MPa is the scale of a wrong tie)
    import dataclasses

    from hexfem.fem.boxsubmodel import box_holes, box_joint_submodel

    fab, boxes, res = cantilever
    t0, th = np.array([1e-3, -2e-3, 5e-4]), np.array([2e-4, -1e-4, 3e-4])
    X = res.points
    rigid = dataclasses.replace(res, displacement=t0 + np.cross(th, X),
                                point_data={**res.point_data, "rotation": np.broadcast_to(th, X.shape).copy()})
    j = box_joint_submodel(boxes, rigid, 1, loads=Loads(self_weight=False), holes=box_holes(fab, boxes))
    s = j.summary
    assert s["panels"] == 2 and s["walls"] == 3 and s["holes"] > 0 and s["tied_nodes"] > 0
    P = j.result.points
    np.testing.assert_allclose(j.result.displacement, t0 + np.cross(th, P), rtol=0, atol=1e-12)
    assert j.result.point_data["von_mises_pa"].max() < 1e-6 * boxes.structure.materials[0].E * np.linalg.norm(th)


def test_box_submodel_without_holes_agrees_with_the_shell(cantilever):
    # the joint of the cut under self-weight, no holes: the solid's largest von Mises stress away
    # from the cut within 5 % of the global shell's in the same region (measured -1.9 %: the
    # shell-solid gap on boxes, 1.4 % on the pavilion), its cut reactions balance its weight
    from hexfem.fem.boxsubmodel import box_joint_submodel

    # The sub-model's mesh at 3 panel thicknesses (36 mm): its default, 3 x the thickest part,
    # follows the 24 mm ply pair of the shared wall (two plies by default) and is capped at
    # R / 6 = 50 mm (the ratios 1.14 there and 1.04 / 0.97 / 0.99 at 36 / 24 / 12 mm measured once
    # compare regions of different size, the band moving with h: bench/study_submodel_mesh.py holds
    # the band and finds the largest stress within 1.2 % at every size without holes)
    fab, boxes, res = cantilever
    j = box_joint_submodel(boxes, res, 1, mesh_size=3 * float(fab.parts.panels.thickness))
    s = j.summary
    assert s["holes"] == 0
    assert s["stress_ratio_to_global"] == pytest.approx(1.0, abs=0.05)
    assert s["equilibrium_error"] < 1e-9
    with pytest.raises(InputError, match="too large"):
        box_joint_submodel(boxes, res, 1, radius=0.55)


def test_submodel_sizes_default_and_checks():
    # the defaults of both sub-models from one rule: h = min(3 t_max, R / 6), band max(2 t_max, 2 h),
    # at the cantilever's joint (12 mm panels and plies, the 24 mm ply pair, R = 300 mm) h is the
    # R / 6 cap and the band two elements; with 5 mm parts 3 t and 2 t; given values are checked
    from hexfem.fem.submodel import HOLE_GRADING, submodel_sizes

    assert submodel_sizes([0.012, 0.012, 0.024], 0.3) == pytest.approx((0.05, 0.1, HOLE_GRADING))
    assert submodel_sizes([0.005], 0.3) == pytest.approx((0.015, 0.03, HOLE_GRADING))
    assert submodel_sizes([0.005], 0.3, mesh_size=0.01, band=0.0, hole_grading=0) == (0.01, 0.0, 0.0)
    for kw, word in (({"mesh_size": -0.01}, "mesh_size=-0.01"), ({"mesh_size": float("nan")}, "mesh_size=nan"),
                     ({"band": 0.3}, "band=0.3 must be between 0 and the radius 0.3"),
                     ({"hole_grading": -1.0}, "hole_grading=-1.0")):
        with pytest.raises(InputError, match=word):
            submodel_sizes([0.005], 0.3, **kw)


def test_box_submodel_stresses_by_kind_are_read_on_their_own_parts(cantilever):
    # the largest stress per kind against the nodes of that kind's tetrahedra, taken from the
    # result's own cells (E, 10) and their parts: a node numbering read across the element
    # layout (10, E) once mixed the two (panels 418 kPa where their own nodes carry 106 kPa)
    from hexfem.fem.boxsubmodel import box_joint_submodel

    fab, boxes, res = cantilever
    j = box_joint_submodel(boxes, res, 1)
    r = j.result
    kind = boxes.structure.kind[r.cell_data["part"]]
    checked = r.point_data["checked"] > 0
    for k, name in ((0, "panel"), (1, "wall")):
        own = np.zeros(len(r.points), bool)
        own[r.cells["tetra10"][kind == k].ravel()] = True
        assert j.summary["max_von_mises_by_kind_pa"][name] == r.point_data["von_mises_pa"][own & checked].max()
    # the panels are the 12 mm slab at the top (z >= -6 mm), the walls below it
    top = r.points[:, 2] >= -0.5 * float(fab.parts.panels.thickness) - 1e-9
    own_panel = np.zeros(len(r.points), bool)
    own_panel[r.cells["tetra10"][kind == 0].ravel()] = True
    assert np.all(top[own_panel])


def test_box_submodel_default_mesh_against_a_finer_one(cantilever):
    # the default sub-model (50 mm: min(3 t_max, R / 6), the holes' mesh graded) against one at a
    # quarter of its mesh size reading the same region (the default's band): the region's largest
    # stress, here at a pilot hole 9 mm above the wall's free bottom edge, within 4 %: the graded
    # series from 50 to 9 mm lies within 2.2 % of the mean of four 6 mm runs, which themselves
    # spread 2.3 % (bench/study_submodel_mesh.py, band fixed). Measured here +1.3 %; without the
    # grading -5.3 % (this test fails with hole_grading=0)
    from hexfem.fem.boxsubmodel import box_holes, box_joint_submodel

    fab, boxes, res = cantilever
    holes = box_holes(fab, boxes)
    coarse = box_joint_submodel(boxes, res, 1, holes=holes)
    fine = box_joint_submodel(boxes, res, 1, holes=holes, mesh_size=coarse.summary["mesh_size_m"] / 4,
                              band=coarse.band)
    c, f = coarse.summary, fine.summary
    assert c["holes"] == f["holes"] > 0 and f["dofs"] > 1.5 * c["dofs"]
    assert c["max_von_mises_pa"] == pytest.approx(f["max_von_mises_pa"], rel=0.04)
    assert max(c["max_von_mises_at_holes_pa"]) == pytest.approx(max(f["max_von_mises_at_holes_pa"]), rel=0.04)
