"""Panel boxes: panels with walls as thin-walled beams against beam theory, shell and solid.

Beam references are derived here in the mid-line idealisation of thin-walled sections (every
plate represented by its mid-line, area = mid-line length x thickness): the section's own
centroid and second moment of area (steiner terms of the flange and the webs), Euler-Bernoulli
midspan deflection 5 q L^4 / (384 E I) of a simply supported beam under its uniform
self-weight q = rho g A, plus the web shear q L^2 / (8 G A_web) with A_web the webs' area
(Timoshenko & Gere, Mechanics of Materials, sec. 9.11 for the shear term).
"""

from __future__ import annotations

import numpy as np
import pytest

from hexfem.fem.problem import PART_PANEL, PART_WALL, Loads, Structure, parse_support
from hexfem.fem.shell import solve_shell
from hexfem.fem.solid import solve_solid
from hexfem.materials import Material
from hexfem.net.polymesh import PolyMesh

PLY = Material("plywood-test", 8.0e9, 0.3, 550.0, 12.0e6)
G_ACC = 9.81


def _section_box(length: float, width: float, depth: float) -> np.ndarray:
    y0, y1 = -width / 2, width / 2
    return np.array([[0, y0, 0], [length, y0, 0], [length, y1, 0], [0, y1, 0],
                     [0, y0, -depth], [length, y0, -depth], [length, y1, -depth], [0, y1, -depth]], float)


def tray(length: float, width: float, depth: float) -> tuple[PolyMesh, np.ndarray]:
    """A panel (z = 0) with a wall hanging from each of its four edges (walls meet at the corners)."""
    v = _section_box(length, width, depth)
    faces = [[0, 1, 2, 3], [0, 4, 5, 1], [2, 6, 7, 3], [1, 5, 6, 2], [3, 7, 4, 0]]
    return PolyMesh.from_faces(v, faces), np.array([PART_PANEL] + [PART_WALL] * 4)


def box_girder(length: float, width: float, depth: float) -> tuple[PolyMesh, np.ndarray]:
    """A panel, two walls along its long edges and a bottom plate joining the walls' bottoms."""
    v = _section_box(length, width, depth)
    faces = [[0, 1, 2, 3], [0, 4, 5, 1], [2, 6, 7, 3], [4, 7, 6, 5]]
    return PolyMesh.from_faces(v, faces), np.array([PART_PANEL, PART_WALL, PART_WALL, PART_WALL])


def simply_supported_ends(mesh: PolyMesh, length: float) -> list:
    """Both end sections held vertically and sideways (planes x = 0 and x = L), one point along x."""
    return [parse_support(mesh, s) for s in ("x=0:uy,uz", f"x={length}:uy,uz", "0:ux")]


def beam_deflection(q: float, length: float, inertia: float, web_area: float, mat: Material) -> float:
    """Midspan deflection of a simply supported beam under a uniform load q [N/m], with web shear."""
    return 5 * q * length**4 / (384 * mat.E * inertia) + q * length**2 / (8 * mat.shear_modulus * web_area)


L, B, H, T = 1.2, 0.16, 0.08, 0.01  # span, panel width, wall depth, thickness [m]


@pytest.fixture(scope="module", params=["shell", "solid"])
def tray_result(request):
    mesh, kind = tray(L, B, H)
    st = Structure(mesh, T, 0, (PLY,), kind)
    solve = solve_shell if request.param == "shell" else solve_solid
    return st, solve(st, simply_supported_ends(mesh, L), Loads(), mesh_size=0.03)


def test_tray_with_end_walls_is_a_simply_supported_channel(tray_result):
    # The end walls lie in the support planes x = 0 and x = L (the support holds them as
    # diaphragms) and are not part of the section: a channel of one flange b t and two webs
    # h t, centroid z_c below the flange (mid-line idealisation).
    st, res = tray_result
    a_f, a_w = B * T, H * T
    area = a_f + 2 * a_w
    zc = 2 * a_w * (-H / 2) / area
    inertia = B * T**3 / 12 + a_f * zc**2 + 2 * (T * H**3 / 12 + a_w * (H / 2 + zc) ** 2)
    ref = beam_deflection(PLY.density * G_ACC * area, L, inertia, 2 * a_w, PLY)
    # at midspan, on the two flange-web junctions (the flange's own plate bending between the
    # webs is not a beam quantity)
    _, d = res.displacement_at([[L / 2, -B / 2, 0.0], [L / 2, B / 2, 0.0]])
    # measured +0.60 % (shell), +0.78 % (solid, 23k DOFs); before the solid's plane supports
    # held the parts lying in the support plane as surfaces, the solid clamped the webs' ends
    # (-67 % on a 4 m tray)
    assert -d[:, 2] == pytest.approx(ref, rel=0.03)
    # all of the dead load: (panel + walls) volume x rho g, to round-off
    volume = T * (L * B + 2 * L * H + 2 * B * H)
    assert -res.applied[2] == pytest.approx(volume * PLY.density * G_ACC, rel=1e-12)
    assert res.equilibrium_error < 1e-10


@pytest.mark.parametrize("model", ["shell", "solid"])
def test_box_girder_against_beam_theory(model):
    # closed box: two flanges b t at z = 0 and z = -h, two webs h t; centroid at -h/2
    mesh, kind = box_girder(L, B, H)
    st = Structure(mesh, T, 0, (PLY,), kind)
    solve = solve_shell if model == "shell" else solve_solid
    res = solve(st, simply_supported_ends(mesh, L), Loads(), mesh_size=0.03)
    a_f, a_w = B * T, H * T
    inertia = 2 * (B * T**3 / 12 + a_f * (H / 2) ** 2) + 2 * T * H**3 / 12
    area = 2 * a_f + 2 * a_w
    ref = beam_deflection(PLY.density * G_ACC * area, L, inertia, 2 * a_w, PLY)
    _, d = res.displacement_at([[L / 2, -B / 2, 0.0], [L / 2, B / 2, 0.0]])
    assert -d[:, 2] == pytest.approx(ref, rel=0.03)  # measured +1.6 % (shell), +1.0 % (solid)
    assert -res.applied[2] == pytest.approx(area * L * PLY.density * G_ACC, rel=1e-12)
    assert res.equilibrium_error < 1e-10


# ------------------------------------------------------------------ panel boxes of a fabrication
def _fabrication(wall_height=0.06, t=0.01):
    import warnings

    from hexfem.errors import GeometryWarning
    from hexfem.fabrication import fabricate
    from hexfem.fem.cases import planar_dome

    net, mesh = planar_dome(6, side=2.0, rise=0.4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)  # pilot holes that do not fit the short walls
        fab = fabricate(mesh, panel_thickness=t, wall_height=wall_height, wall_thickness=t, panel_material=PLY,
                        wall_material=PLY)
    return net, fab


@pytest.fixture(scope="module")
def dome_boxes():
    from hexfem.fem.boxes import panel_boxes

    net, fab = _fabrication()
    return net, fab, panel_boxes(fab, joints="rigid")  # shared axes, line masses: the rigid model


def test_boxes_share_edges_and_axes(dome_boxes):
    net, fab, bx = dome_boxes
    st, m = bx.structure, fab.mesh
    nf = m.n_faces
    assert np.array_equal(st.mesh.vertices[: m.n_vertices], m.vertices)  # selectors on the net hold
    assert [list(f) for f in st.mesh.faces[:nf]] == [list(f) for f in m.faces]
    assert np.all(st.kind[:nf] == PART_PANEL) and np.all(st.kind[nf:] == PART_WALL)
    # every net edge: its panels and exactly one wall (a T-junction inside, an L on the boundary)
    count = {tuple(sorted(e)): 0 for e in st.mesh.edges.tolist()}
    for f in st.mesh.faces:
        f = [int(i) for i in f]
        for a, b in zip(f, f[1:] + f[:1]):
            count[tuple(sorted((a, b)))] += 1
    for e, k in zip(m.edges.tolist(), m.edge_face_count):
        assert count[tuple(sorted(e))] == k + 1
    # every vertex's axis (vertex -> its bottom) is one edge shared by all of its walls
    valence = np.bincount(m.edges.ravel(), minlength=m.n_vertices)
    assert np.all(bx.axis_bottom >= m.n_vertices)
    for v in range(m.n_vertices):
        assert count[tuple(sorted((v, int(bx.axis_bottom[v]))))] == valence[v]
    # the axis bottoms are the fabrication's wall corners v - h a
    w = fab.parts.walls
    np.testing.assert_allclose(st.mesh.vertices[bx.axis_bottom[w.edges[:, 0]]], w.corners[:, 3], atol=1e-12)
    # twisted walls (averaged normals) are split into two planar triangles, planar ones kept
    assert bx.diagnostics["walls_split"] == int(np.sum(w.planarity > 1e-9 * np.linalg.norm(
        w.corners[:, 2] - w.corners[:, 0], axis=1)))
    assert st.mesh.n_faces == nf + m.n_edges + bx.diagnostics["walls_split"]


def _reaction_mass(structure, net, mesh_size=0.08):
    res = solve_shell(structure, [parse_support(structure.mesh, "corners:pinned", corners=net.corner_vertices)],
                      Loads(), mesh_size=mesh_size)
    assert res.equilibrium_error < 1e-10
    return res.reaction_total[2] / G_ACC, res


def test_analysed_mass_is_the_bill_of_materials(dome_boxes):
    # the reactions of the solved model carry all of the dead load: panels and walls (holes
    # smeared) and the joints spread along their axes, equal to the bill's total to round-off
    from hexfem.fabrication import bill_of_materials

    net, fab, bx = dome_boxes
    bill = bill_of_materials(fab)["total_mass_kg"]
    mass, _ = _reaction_mass(bx.structure, net)
    assert mass == pytest.approx(bill, rel=1e-12)
    assert bx.masses["analysed"] == pytest.approx(bill, rel=1e-12) and bx.structure.mass_kg == pytest.approx(bill, rel=1e-12)


def test_one_ply_drops_the_second_ply_of_every_interior_edge_and_joint_mass_overrides():
    # default: two plies (2 t_w) inside, one (t_w) on the boundary, as fabricated: analysed = bill;
    # wall_plies=1: one wall of t_w per edge, i.e. the bill less one of the two plies of every
    # interior edge (their mean volume, net of holes, summed here from the parts)
    from hexfem.fabrication import bill_of_materials
    from hexfem.fem.boxes import panel_boxes

    net, fab = _fabrication()
    bill = bill_of_materials(fab)
    pl = fab.parts.plies
    interior = fab.mesh.edge_face_count == 2
    bx = panel_boxes(fab)
    assert bx.diagnostics["wall_plies"] == 2 and bx.diagnostics["wall_parts"] == int(fab.mesh.face_sizes.sum())
    assert set(np.round(bx.wall_thickness[interior], 9)) == {0.02} and set(np.round(bx.wall_thickness[~interior], 9)) == {0.01}
    mass, _ = _reaction_mass(bx.structure, net)
    assert mass == pytest.approx(bill["total_mass_kg"], rel=1e-12)
    second = sum(0.5 * float(pl.volume[pl.edge == e].sum()) for e in np.flatnonzero(interior)) * PLY.density
    bx = panel_boxes(fab, wall_plies=1)
    mass, _ = _reaction_mass(bx.structure, net)
    assert mass == pytest.approx(bill["total_mass_kg"] - second, rel=1e-12)
    assert set(np.round(bx.wall_thickness, 9)) == {0.01} and "less the second ply" in bx.diagnostics["modelled"]
    # 0.5 kg per joint instead of the printed ones
    bx = panel_boxes(fab, joint_mass=0.5)
    joints = next(r for r in bill["parts"] if r["part"] == "joint")
    mass, _ = _reaction_mass(bx.structure, net)
    assert mass == pytest.approx(bill["total_mass_kg"] - joints["mass_kg"] + 0.5 * joints["count"], rel=1e-12)


def test_joint_mass_lies_on_the_axis_nodes(dome_boxes):
    # the difference of the load vectors with and without the joints' mass: the weight of each
    # joint, on the nodes of its axis only, summing to m g per axis
    from dataclasses import replace

    from hexfem.fem.meshing import mesh_parts
    from hexfem.fem.shell import shell_operator

    net, fab, bx = dome_boxes
    st = bx.structure
    bare = replace(st, line_mass_segments=np.zeros((0, 2, 3)), line_mass_kg=np.zeros(0))
    surface = mesh_parts(st.mesh, mesh_size=0.02, element="quad")
    df = (shell_operator(st, surface).load_vector(Loads()) - shell_operator(bare, surface).load_vector(Loads()))
    df = df.reshape(-1, 6)
    assert np.allclose(df[:, [0, 1, 3, 4, 5]], 0.0)
    top, bottom = st.mesh.vertices[: net.mesh.n_vertices], st.mesh.vertices[bx.axis_bottom]
    x = surface.nodes
    for v in range(net.mesh.n_vertices):
        a, b = top[v], bottom[v]
        s = np.clip((x - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
        on = np.linalg.norm(x - a - s[:, None] * (b - a), axis=1) < 1e-9
        assert on.sum() >= 3  # the axis is meshed (0.06 m at 0.02 m)
        assert df[on, 2].sum() == pytest.approx(-bx.joint_mass_kg[v] * G_ACC, rel=1e-12)
        assert np.all(df[on, 2] < 0)
    assert -df[:, 2].sum() == pytest.approx(bx.masses["joints"] * G_ACC, rel=1e-12)


def test_shell_and_solid_agree_on_boxes(dome_boxes):
    # within the shell's own model error (t / w)^2 of the thickest part (hexfem.fem.accuracy)
    from hexfem.fem.accuracy.choice import choose_model

    net, fab, bx = dome_boxes
    st = bx.structure
    sup = [parse_support(fab.mesh, "corner-edges:clamped", corners=net.corner_vertices)]
    shell = solve_shell(st, sup, Loads(), mesh_size=0.03)
    solid = solve_solid(st, sup, Loads(), mesh_size=0.03)
    err = choose_model(st, tol=0.02).shell_model_error
    # measured: solid / shell - 1 = -1.4 % on walls along the exact node axes (-1.7 % on the
    # averaged axes, twisted walls split in two). The shell's model-error estimate (t / w)^2
    # gives 1.0 % here: it does not bound the gap on boxes (noted in issue 14/18), so the two
    # models are held to 2 %, the accuracy target of the default scene.
    assert err > 0
    assert abs(solid.max_displacement / shell.max_displacement - 1) < 0.02
    # all the dead load in both: the solid's mitred folds of three walls at an axis add
    # a few parts per million of volume (measured +2.8e-6)
    assert solid.applied[2] == pytest.approx(-st.self_weight_n(), rel=1e-5)
    assert solid.equilibrium_error < 1e-8 and shell.equilibrium_error < 1e-10
    # the per part kind figures cover every element and give the model's largest values
    for res in (shell, solid):
        kinds = res.by_part_kind()
        assert set(kinds) == {"panel", "wall"}
        assert sum(k["elements"] for k in kinds.values()) == res.elements
        assert max(k["max_von_mises_pa"] for k in kinds.values()) == pytest.approx(res.von_mises_max, rel=1e-12)
        assert max(k["max_displacement_m"] for k in kinds.values()) == pytest.approx(res.max_displacement, rel=1e-12)
        assert max(k["max_utilisation"] for k in kinds.values()) == pytest.approx(res.utilisation_max, rel=1e-12)


def test_cli_analyze_walls(tmp_path):
    # `hexfem analyze --walls H` fabricates the boxes as `hexfem fabricate` does and reports
    # the analysed mass (the bill's), per part kind figures and the part kind of every cell
    import json
    import warnings

    import meshio

    from hexfem.errors import GeometryWarning
    from hexfem.fabrication import bill_of_materials, fabricate
    from hexfem.fem.cases import planar_dome
    from hexfem.materials import get_material
    from hexfem.net.io import write_obj
    from pipeline.cli import main

    net, mesh = planar_dome(6, side=2.0, rise=0.4)
    path = tmp_path / "dome.obj"
    write_obj(path, mesh)
    path.with_suffix(".json").write_text(json.dumps({"corner_vertices": net.corner_vertices.tolist()}))
    out = tmp_path / "res"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        rc = main(["analyze", str(path), "-o", str(out), "--walls", "0.06", "--wall-thickness", "0.01",
                   "--supports", "corner-edges:clamped", "--mesh-size", "0.08", "-q"])
        ply = get_material("plywood")
        fab = fabricate(mesh, wall_height=0.06, wall_thickness=0.01, panel_material=ply, wall_material=ply)
    assert rc == 0
    data = json.loads((out / "results.json").read_text())
    bill = bill_of_materials(fab)["total_mass_kg"]
    assert data["analysed_mass_kg"] == pytest.approx(bill, rel=1e-12)
    assert data["reaction_total_n"][2] == pytest.approx(bill * G_ACC, rel=1e-10)
    assert set(data["by_part_kind"]) == {"panel", "wall"}
    assert data["boxes"]["walls"] == mesh.n_edges and data["boxes"]["masses_kg"]["bill"] == pytest.approx(bill)
    cells = meshio.read(out / "results.vtu").cell_data["part_kind"][0]
    assert set(np.unique(cells)) == {PART_PANEL, PART_WALL}


@pytest.mark.parametrize("argv, message", [
    (["--wall-thickness", "0.01"], "--wall-thickness needs --walls"),
    (["--joint-mass", "1"], "--joint-mass needs --walls"),
    (["--walls", "0"], "--walls"),
    (["--walls", "0.1", "--wall-plies", "3"], "--wall-plies"),
])
def test_cli_analyze_walls_bad_input(tmp_path, capsys, argv, message):
    from hexfem.fem.cases import planar_dome
    from hexfem.net.io import write_obj
    from pipeline.cli import main

    path = tmp_path / "dome.obj"
    write_obj(path, planar_dome(6, side=2.0, rise=0.4)[1])
    try:
        rc = main(["analyze", str(path), "-o", str(tmp_path / "o"), *argv])
    except SystemExit as exc:  # argparse's own checks
        rc = int(exc.code)
    err = capsys.readouterr().err
    assert rc == 2 and message in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_singular_points_of_panel_boxes():
    # a flat hexagon net (vertical walls 0.05 m under every edge): the panels' own singular
    # points are kept (their re-entrant boundary corners: boundary vertices of two hexagons),
    # and every axis bottom is added: 'wall-bottom' where three walls' free edges meet (valence
    # 3), 'wall-end' where the two boundary walls do (valence 2), at v - h (0, 0, 1)
    import warnings

    from hexfem.errors import GeometryWarning
    from hexfem.fabrication import fabricate
    from hexfem.fem.accuracy.singular import singular_set
    from hexfem.fem.boxes import panel_boxes
    from hexfem.net.grid import hexagon_net

    net = hexagon_net(6, side=3.0)
    m = net.mesh
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        fab = fabricate(m, panel_thickness=0.01, wall_height=0.05, wall_thickness=0.01, panel_material=PLY,
                        wall_material=PLY)
    st = panel_boxes(fab, joints="rigid").structure
    lines = parse_support(m, "corner-edges:clamped", corners=net.corner_vertices)
    s = singular_set(st, [lines], Loads())
    faces_at = np.bincount(m.face_indices, minlength=m.n_vertices)
    two = np.intersect1d(m.boundary_vertices, np.flatnonzero(faces_at == 2))
    assert np.allclose(np.sort(s.points[s.kinds == "re-entrant-corner"], axis=0), np.sort(m.vertices[two], axis=0))
    assert (s.kinds == "support-end").sum() == 6
    valence = m.vertex_valence
    for kind, v in (("wall-bottom", valence == 3), ("wall-end", valence == 2)):
        want = m.vertices[v] - [0.0, 0.0, 0.05]
        assert np.allclose(np.sort(s.points[s.kinds == kind], axis=0), np.sort(want, axis=0), atol=1e-12)
    assert len(s.kinds) == len(two) + 6 + m.n_vertices  # nothing else (a flat net has no reflex corner)


def test_load_combinations_carry_the_joints_mass(dome_boxes):
    # The joints' mass is lumped on their axes, outside the plates' tractions: a combination of
    # factored cases must carry it too. EN 1990 (6.10): 1.35 x dead + 1.5 x an imposed case;
    # the reactions of the combination equal 1.35 x the bill's weight + 1.5 x the imposed load.
    from hexfem.fabrication import bill_of_materials
    from hexfem.fem.combinations import Combination, LoadSet
    from hexfem.fem.loading import load_case
    from hexfem.fem.multiload import solve_load_set

    net, fab, bx = dome_boxes
    bill = bill_of_materials(fab)["total_mass_kg"]
    st = bx.structure
    dead, roof = load_case("dead", ["self-weight"]), load_case("roof", ["imposed:400"])
    comb = Combination("ULS", "uls", (("dead", 1.35), ("roof", 1.5)))
    ls = LoadSet((dead, roof), (comb,))
    sup = [parse_support(st.mesh, "corners:pinned", corners=net.corner_vertices)]
    from hexfem.fem.meshing import mesh_parts

    out = solve_load_set(st, sup, ls, surface=mesh_parts(st.mesh, mesh_size=0.08))
    res = out.results["ULS"]
    # the imposed load: 400 N per m^2 of plan over the panels (the walls add no plan area)
    panels = st.kind == PART_PANEL
    plan = float(np.abs(st.mesh.face_vector_areas[panels, 2]).sum())
    expected = 1.35 * bill * G_ACC + 1.5 * 400.0 * plan
    assert res.reaction_total[2] == pytest.approx(expected, rel=1e-9)
    assert ls.resolve(comb, st).total(st)[2] == pytest.approx(-expected, rel=1e-12)
