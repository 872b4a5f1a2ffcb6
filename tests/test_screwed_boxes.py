"""Panel boxes with screwed joints (hexfem.fem.boxes joints='screwed') against statics.

The cantilever of tests/test_joints.py (two square boxes, box 0 clamped along x = 0, box 1 hanging
from it), now with every wall stopping a ply thickness short of the node axes and every joint a
rigid body on its fitted screws. The free body "box 1 and the joint bodies at its free corners
(vertices 2, 5)" is held by what crosses its cut: the line of edge 1-4 (the bolted wall pair and
the panels' edge beside it), and at vertices 1 and 4 the screws of box 1 into those joints and
the panel corners it shares there. These must balance its weight and the
weight's moment, from the geometry and densities alone (the test's own sums of part weights and
centroids; a joint's weight acts at the middle of its axis). Every joint body balances its weight
through its springs; the analysed mass is the bill's, the screws the fabrication's fitted ones.
"""

from __future__ import annotations

import numpy as np
import pytest
from nets import analyze_two_boxes, two_squares

from hexfem.fabrication import fabricate
from hexfem.fem.boxes import panel_boxes
from hexfem.fem.jointcheck import check_joints
from hexfem.fem.joints import box_cuts
from hexfem.fem.problem import Loads, parse_support
from hexfem.fem.shell import solve_shell

A = 0.6
JOINT_KG = 0.5


@pytest.fixture(scope="module")
def screwed():
    net = two_squares(A)
    with pytest.warns(Warning):  # pilot holes that do not fit the small joints
        fab = fabricate(net)
    boxes = panel_boxes(fab, joint_mass=JOINT_KG, joints="screwed")
    res = solve_shell(boxes.structure, [parse_support(net, "x=0:clamped")], Loads(), mesh_size=0.05)
    return fab, boxes, res


def _forces(boxes, res):
    cuts = box_cuts(boxes, res)
    return cuts.forces(res.displacement, res.point_data["rotation"], Loads(), res.reactions,
                       res.point_data["reaction_moment"])


def test_the_structure_has_its_own_axis_per_wall_end(screwed):
    fab, boxes, _ = screwed
    st, net = boxes.structure, boxes.net
    # the net's 6 vertices, every wall's own 2 top and 2 bottom corners, the 6 axis bottoms (no face's)
    assert st.mesh.n_vertices == net.n_vertices + 4 * net.n_edges + 6
    nf = net.n_faces
    walls = [set(int(q) for q in f) for f in st.mesh.faces[nf:]]
    assert all(not (a & b) for i, a in enumerate(walls) for b in walls[i + 1:])  # no wall shares a node
    assert all(not (w & set(range(net.n_vertices))) for w in walls)  # nor meets a vertex
    # every wall stops a ply thickness short of both axes: its top edge is the net edge less 2 t_w
    t_w = float(fab.parts.walls.thickness)
    tops = np.sort(st.mesh.edge_lengths[np.isin(st.mesh.edges, np.arange(net.n_vertices, net.n_vertices + 14)).all(1)])
    assert tops == pytest.approx(np.full(7, A - 2 * t_w), rel=1e-12)
    jb = st.joint_bodies
    assert jb.n_joints == 6 and jb.n_screws == int(fab.parts.joints.fitted_mask.sum())
    m = boxes.masses  # the bill's panels and walls, the joints at the mass given
    assert m["analysed"] == pytest.approx(m["bill_panels"] + m["bill_walls"] + 6 * JOINT_KG, rel=1e-9)
    assert st.mass_kg == pytest.approx(boxes.masses["analysed"], rel=1e-12)


def test_free_body_of_the_hanging_box(screwed):
    fab, boxes, res = screwed
    net, st = boxes.net, boxes.structure
    g = np.asarray(Loads().gravity, float)
    rho_p, rho_w = st.materials[0].density, st.materials[1].density
    t_p = float(fab.parts.panels.thickness)
    t_w = float(fab.parts.walls.thickness)
    h = float(fab.parts.walls.height)
    parts = [(A * A * t_p * rho_p, np.array([1.5 * A, 0.5 * A, 0.0]))]
    for (x0, y0), (x1, y1) in (((A, 0), (2 * A, 0)), ((2 * A, 0), (2 * A, A)), ((2 * A, A), (A, A)), ((A, A), (A, 0))):
        # each wall stops t_w short of both axes (screwed joints)
        parts.append(((A - 2 * t_w) * h * t_w * rho_w, np.array([(x0 + x1) / 2, (y0 + y1) / 2, -h / 2])))
    parts += [(JOINT_KG, np.array([2 * A, 0, -h / 2])), (JOINT_KG, np.array([2 * A, A, -h / 2]))]
    weight = sum(m for m, _ in parts) * g
    moment = sum(np.cross(x, m * g) for m, x in parts)

    cf = _forces(boxes, res)
    assert cf.screw_force is not None and cf.point_force is not None
    (li,) = np.flatnonzero(cf.edge == int(np.flatnonzero((np.sort(net.edges, 1) == [1, 4]).all(1))[0]))
    sign = 1.0 if cf.edge_boxes[li, 1] == 1 else -1.0
    f = sign * cf.edge_force[li]
    m = sign * (cf.edge_moment[li] + np.cross(cf.edge_centre[li], cf.edge_force[li]))
    for vert, box, force, mom in ((cf.pair_vertex, cf.pair_box, cf.pair_force, cf.pair_moment),
                                  (cf.point_vertex, cf.point_box, cf.point_force, cf.point_moment)):
        for k in np.flatnonzero((box == 1) & np.isin(vert, [1, 4])):
            f = f + force[k]
            m = m + mom[k] + np.cross(net.vertices[vert[k]], force[k])
    np.testing.assert_allclose(f, weight, rtol=0, atol=1e-9 * np.linalg.norm(weight))
    np.testing.assert_allclose(m, moment, rtol=0, atol=1e-9 * np.linalg.norm(moment))
    # the screws of box 1 into the joints at 1 and 4 carry part of it
    into = cf.pair_force[(cf.pair_box == 1) & np.isin(cf.pair_vertex, [1, 4])]
    assert np.linalg.norm(into.sum(axis=0)) > 0.01 * np.linalg.norm(weight)


def test_every_joint_body_balances_its_weight(screwed):
    _, boxes, res = screwed
    cf = _forces(boxes, res)
    assert cf.diagnostics["joint_statics_error"] < 1e-10
    assert cf.diagnostics["edge_statics_error"] < 1e-10
    g = np.asarray(Loads().gravity, float)
    jb = boxes.structure.joint_bodies
    for j, v in enumerate(jb.vertex):
        np.testing.assert_allclose(cf.screw_force[jb.joint == j].sum(axis=0), JOINT_KG * g,
                                   atol=1e-10 * np.abs(cf.screw_force).max())
        # what the boxes pass into the joint through their screws: the weight held, -m g
        np.testing.assert_allclose(cf.pair_force[cf.pair_vertex == v].sum(axis=0), -JOINT_KG * g,
                                   atol=1e-10 * np.abs(cf.screw_force).max())


def test_joint_check_reads_the_springs(screwed):
    fab, boxes, res = screwed
    jc = check_joints(fab, boxes, {"g": (res, Loads())}, durations={"g": "permanent"})
    assert jc.summary["joints_model"] == "screwed"
    cf = _forces(boxes, res)
    from hexfem.fem.connections import JointCapacity

    cap = JointCapacity.of(float(fab.options["screw_diameter"]), float(fab.parts.joints.thickness))
    # the screws' utilisation is the largest spring force over the PETG bearing resistance d t f_b,k / gamma
    expected = np.linalg.norm(cf.screw_force, axis=1).max() / cap.f_b_rd
    assert jc.summary["by_combination"]["g"]["max_screw_utilisation"] == pytest.approx(expected, rel=1e-12)
    assert np.isfinite(jc.utilisation)
    rec = jc.summary["joints"][0]
    assert "vertex_point" in rec and all(b["screws"] > 0 for b in rec["boxes"])


def test_rigid_and_screwed_carry_the_same_weight(screwed):
    fab, boxes, res = screwed
    rigid = panel_boxes(fab, joint_mass=JOINT_KG, joints="rigid")
    r2 = solve_shell(rigid.structure, [parse_support(boxes.net, "x=0:clamped")], Loads(), mesh_size=0.05)
    total = boxes.structure.self_weight_n(9.81)
    np.testing.assert_allclose(res.reactions.sum(axis=0), r2.reactions.sum(axis=0), rtol=0, atol=1e-9 * total)
    # the screwed joint is softer: the free end deflects more
    tip = lambda r: np.abs(r.displacement[:, 2]).max()  # noqa: E731
    assert tip(res) > tip(r2)


def test_the_box_submodel_runs_on_the_screwed_model(screwed):
    from hexfem.fem.boxsubmodel import box_joint_submodel

    _, boxes, res = screwed
    sub = box_joint_submodel(boxes, res, 1, mesh_size=0.012)
    assert "rigid junction" in sub.summary["contains"]
    assert sub.summary["equilibrium_error"] < 1e-6


def test_the_walls_free_top_corners_are_singular_points(screwed):
    # a wall stopping short of its axis: its attachment to the panel ends at its top corner, t_w from
    # the vertex along the edge (a clamped-free corner: Williams 1952). 7 walls: 14 such points.
    from hexfem.fem.accuracy.singular import singular_set

    fab, boxes, _ = screwed
    net = boxes.net
    t_w = float(fab.parts.walls.thickness)
    s = singular_set(boxes.structure, [parse_support(net, "x=0:clamped")], Loads())
    got = np.sort(s.points[s.kinds == "wall-end"], axis=0)
    V = net.vertices
    want = []
    for i, j in net.edges:
        u = (V[j] - V[i]) / np.linalg.norm(V[j] - V[i])
        want += [V[i] + t_w * u, V[j] - t_w * u]
    want = np.sort(np.asarray(want), axis=0)
    assert len(got) == 14
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_cli_analyze_walls_screwed_by_default(tmp_path):
    from pipeline.cli import main

    rc, res = analyze_two_boxes(tmp_path, side=A, joint_kg=JOINT_KG)
    assert rc == 0
    joints = res["joints"]
    assert joints["joints_model"] == "screwed"
    g = joints["governing"]
    assert joints["by_combination"][g["combination"]]["joint_statics_error"] < 1e-10
    # the joint at a free corner (vertex 2) hangs on box 1's screws: they pass on its weight
    (rec,) = [r for r in joints["joints"] if r["vertex"] == 2]
    (box,) = rec["boxes"]
    np.testing.assert_allclose(box["force_n"], -JOINT_KG * np.asarray(Loads().gravity), atol=1e-9)
    # bad input: one clear line, exit 2
    assert main(["analyze", str(tmp_path / "pair.obj"), "-o", str(tmp_path / "r2"), "--joints", "rigid", "-q"]) == 2
