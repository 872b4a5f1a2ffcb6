"""The default pavilion's form: edge cables in form finding, feet as panels, the convexity lever.

Each result is checked against an independent computation: Schek's force density method solved
here, the feet counted on the grid's lattice, the closest planar mesh's optimality.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from hexfem import InputError, hexagon_net
from hexfem.fem.problem import parse_support
from hexfem.formfinding import form_find
from hexfem.net.selection import corner_face_vertices, select_vertices
from hexfem.planarization import planarize
from pipeline.scene import SCENES_DIR, load_scene
from pipeline.stages import pipeline_stages


def force_density(mesh, q, fixed, loads):
    """Schek (1974): D = C^T Q C, D_ff x_f = p_f - D_fs x_s, one solve per axis."""
    c = mesh.incidence
    d = (c.T @ sp.diags(q) @ c).tocsr()
    free = np.setdiff1d(np.arange(mesh.n_vertices), fixed)
    x = mesh.vertices.copy()
    x[free] = spla.spsolve(d[free][:, free].tocsc(), loads[free] - d[free][:, fixed] @ x[fixed])
    return x


def test_boundary_stiffness_factor_is_force_density_with_edge_cables():
    net = hexagon_net(12)
    mesh = net.mesh
    r = form_find(mesh, supports="corners", springs="stretch", rest_length_factor=0.0,
                  stiffness=800.0, boundary_stiffness_factor=2.25, invert=False)
    # independent: q = 800 N/m on interior edges, 2.25 x 800 on the edges of one face
    q = np.where(mesh.edge_face_count == 1, 2.25 * 800.0, 800.0)
    loads = np.zeros((mesh.n_vertices, 3))
    loads[:, 2] = -9.81 * r.masses
    ref = force_density(mesh, q, r.supports, loads)
    assert np.abs(r.hanging - ref).max() <= 1e-9 * 6.0  # round-off on a 6 m net
    assert r.summary()["parameters"]["boundary_stiffness_factor"] == 2.25
    # and the factor matters: the uniform-density net is another one (cm apart)
    plain = form_find(mesh, supports="corners", springs="stretch", rest_length_factor=0.0,
                      stiffness=800.0, invert=False)
    assert np.abs(plain.hanging - ref).max() > 0.01


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), "two"])
def test_boundary_stiffness_factor_must_be_positive(bad):
    with pytest.raises(InputError, match="boundary_stiffness_factor"):
        form_find(hexagon_net(6).mesh, boundary_stiffness_factor=bad)


def test_corner_faces_are_the_three_corner_hexagons():
    net = hexagon_net(24)
    ids = corner_face_vertices(net.mesh, net.corner_vertices)
    # on the lattice: the hexagons centred (1, 1), (n - 2, 1), (1, n - 2) (A, B, C)
    n, ring = 24, np.array([(0, -1), (1, -1), (1, 0), (0, 1), (-1, 1), (-1, 0)])
    uv = {tuple(p): i for i, p in enumerate(net.lattice)}
    expect = sorted(uv[tuple(c + d)] for c in [(1, 1), (n - 2, 1), (1, n - 2)] for d in ring)
    assert ids.tolist() == expect
    # the generic corner detection finds the same feet
    assert select_vertices(net.mesh, "corner-faces").tolist() == expect
    # the FEM holds them along the outline: 5 boundary edges per foot (the sixth is shared)
    sup = parse_support(net.mesh, "corner-faces:clamped", corners=net.corner_vertices)
    assert len(sup.segments) == 15 and len(sup.points) == 0
    lengths = np.linalg.norm(sup.segments[:, 1] - sup.segments[:, 0], axis=1)
    np.testing.assert_allclose(lengths, 6.0 / 24, rtol=1e-12)


def _form(fairness):
    net = hexagon_net(24)
    feet = corner_face_vertices(net.mesh, net.corner_vertices)
    ff = form_find(net.mesh, supports=feet, springs="stretch", rest_length_factor=0.0, rise=1.5,
                   boundary_stiffness_factor=2.25)
    return ff, feet, planarize(ff.mesh, fixed=feet, fairness=fairness)


def test_fairness_is_a_lever_against_non_convex_panels():
    ff, feet, plain = _form(0.0)
    _, _, fair = _form(1.0)
    for pl in (plain, fair):
        assert pl.converged and pl.planarity_max <= 1e-9
        # the feet stay exactly on the ground
        assert np.abs(pl.mesh.vertices[feet] - ff.mesh.vertices[feet]).max() == 0.0
    # the lever: fewer non-convex panels (measured 18 -> 12 on this net) ...
    assert fair.shape.nonconvex_faces.size < plain.shape.nonconvex_faces.size
    # ... at a price: without fairness the objective is the closest planar mesh
    # (sum |q - p|^2), so the fair mesh cannot be closer to the form than it
    closeness = lambda pl: float(np.sum((pl.mesh.vertices - ff.mesh.vertices) ** 2))  # noqa: E731
    assert plain.objective == pytest.approx(closeness(plain), rel=1e-9)
    assert closeness(fair) >= closeness(plain) * (1 - 1e-9)
    # the default pavilion's budget: no vertex moves by more than 5 % of the mean edge
    h = float(np.mean(ff.mesh.edge_lengths))
    assert fair.closeness_max_m <= 0.05 * h


def test_default_scene_keeps_planarization_within_five_percent_of_an_edge():
    scene = load_scene(SCENES_DIR / "pavilion.toml")
    assert scene.grid.n >= 24
    assert scene.analysis.supports == ["corner-faces:clamped"]
    assert not scene.analysis.compare_models and not scene.analysis.compare_panels
    study = load_scene(SCENES_DIR / "pavilion-study.toml")
    assert study.analysis.compare_models and study.analysis.compare_panels
    out = {}
    for stage in pipeline_stages()[:3]:  # grid, formfind, planarize as the pipeline runs them
        out[stage.name] = stage.run(stage.params(scene), out)
    pl, net = out["planarize"], out["grid"]
    assert net.mesh.n_faces >= 85
    h = float(np.mean(pl.mesh.edge_lengths))
    assert pl.converged and pl.planarity_max <= 1e-9 and pl.closeness_max_m <= 0.05 * h
    # the scene's fairness keeps every panel convex (measured: 0 of 85; fairness 0 leaves 18)
    assert pl.shape.nonconvex_faces.size == 0


@pytest.fixture(scope="module")
def default_stages():
    """The default scene's grid, form, planar mesh and fabrication (about 2 s)."""
    scene = load_scene(SCENES_DIR / "pavilion.toml")
    out = {}
    for stage in pipeline_stages()[:4]:  # grid, formfind, planarize, fabricate
        out[stage.name] = stage.run(stage.params(scene), out)
    return scene, out


def test_default_scene_fabricates_its_joints(default_stages):
    # the default design must be buildable as drawn: every joint's shell fits its vertex (a
    # fairness that moved the short boundary edges once left no room at joint_proportion 0.2)
    scene, out = default_stages
    fab = out["fabricate"]
    assert fab.options["joint_proportion"] == scene.fabricate.joint_proportion
    # one joint per vertex of the net, each on its node axis
    np.testing.assert_array_equal(np.sort(fab.parts.joints.vertex), np.arange(out["grid"].mesh.n_vertices))


@pytest.mark.parametrize("bad", [0.0, 0.6])
def test_joint_proportion_scene_key_is_checked(bad):
    from pipeline.scene import scene_from_dict

    with pytest.raises(InputError, match="joint_proportion"):
        scene_from_dict({"name": "x", "fabricate": {"joint_proportion": bad}})


def test_default_scene_bores_keep_material_to_the_folds_and_print_closed(default_stages):
    """Every joint screw aperture of the default pavilion keeps FOLD_MATERIAL diameters of material
    to the edges of its face's outer and inner triangles (measured here from the joint's corner
    points), no screw leans more than MAX_SCREW_INCLINATION_DEG from its face's normal, and every
    joint's print mesh with its bores is a closed surface. Apertures once moved onto the inner
    triangle's edge (tangent bores: no material) or leant 87 deg: 189 of 216 STLs were open."""
    from hexfem.fabrication.joints import FOLD_MATERIAL, MAX_SCREW_INCLINATION_DEG
    from hexfem.fabrication.stl import check_closed_surface, joint_print_mesh

    fab = default_stages[1]["fabricate"]
    jo, h = fab.parts.joints, fab.parts.joints.holes
    worst, open_meshes = np.inf, []
    for j in range(jo.count):
        pts, _ = jo.mesh(j)
        k = int(jo.sides[j])
        sel = np.flatnonzero(h.part == j)
        nl, face_of = jo.lateral_faces(j, h.center[sel])
        for hh, s in zip(sel, face_of):
            lean = -(h.axis[hh] @ nl[s])  # cosine of the screw's angle to the face normal
            assert lean >= np.cos(np.radians(MAX_SCREW_INCLINATION_DEG)) - 1e-12
            exit_ = h.center[hh] + jo.thickness / lean * h.axis[hh]  # where the screw leaves the plate
            for tri, c in ((pts[[0, 1 + s, 1 + (s + 1) % k]], h.center[hh]),
                           (pts[[k + 1, k + 2 + s, k + 2 + (s + 1) % k]], exit_)):
                for a in range(3):
                    p, q, o = tri[a], tri[(a + 1) % 3], tri[(a + 2) % 3]
                    w = np.cross(nl[s], q - p)
                    w /= np.linalg.norm(w) * np.sign((o - p) @ w)
                    worst = min(worst, ((c - p) @ w - 0.5 * h.diameter[hh]) / h.diameter[hh])
        if not check_closed_surface(*joint_print_mesh(fab, j))["watertight"]:
            open_meshes.append(int(jo.vertex[j]))
    assert h.count > 1000 and open_meshes == []
    assert worst >= FOLD_MATERIAL - 1e-9


def test_default_scene_prints_a_bore_for_every_fitted_screw_only(default_stages):
    """The default pavilion leaves some pilot holes out (within a diameter of another hole of
    their ply); a joint's print mesh has a bore for each screw that has its pilot hole, and no
    other. Each pilot hole in the plies is drilled on the axis of the screw it takes (distance
    0 up to round-off); the screws so found are the fitted ones, one per pilot. The print mesh
    is a closed surface of genus b with b through-bores: Euler characteristic V - E + F = 2 - 2b."""
    from hexfem.fabrication import bill_of_materials
    from hexfem.fabrication.stl import joint_print_mesh

    fab = default_stages[1]["fabricate"]
    jo, h = fab.parts.joints, fab.parts.joints.holes
    ph = fab.parts.plies.holes
    pc = ph.center[ph.kind == "pilot"]
    screw, dist = [], []
    for chunk in np.array_split(pc, max(1, len(pc) // 256)):
        rel = chunk[:, None, :] - h.center[None, :, :]  # (p, S, 3)
        off = np.linalg.norm(rel - np.einsum("psj,sj->ps", rel, h.axis)[..., None] * h.axis[None], axis=-1)
        screw.append(np.argmin(off, axis=1))
        dist.append(off.min(axis=1))
    screw = np.concatenate(screw)
    assert np.concatenate(dist).max() < 1e-9  # each pilot on its screw's axis
    assert np.unique(screw).size == len(pc)  # one screw per pilot
    fitted = np.zeros(h.count, bool)
    fitted[screw] = True
    assert 0 < (~fitted).sum() < 0.1 * h.count  # the scene does leave some out (114 of 2982 measured)
    want = np.bincount(h.part[fitted], minlength=jo.count)
    for j in range(jo.count):
        pts, tri = joint_print_mesh(fab, j)
        edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1), axis=0)
        chi = np.unique(tri).size - len(edges) + len(tri)
        assert 2 - chi == 2 * want[j], (j, chi, want[j])
    assert bill_of_materials(fab)["hardware"]["screws"] == int(fitted.sum())
    assert fab.summary()["counts"]["joint_apertures_unfitted"] == int((~fitted).sum())
