"""Fabrication geometry: averaged normals, e_dev, walls, panels, joints, holes, bill, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from hexfem.errors import GeometryWarning, InputError
from hexfem.fabrication import averaged_normals, bill_of_materials, fabricate
from hexfem.net.geometry import check_closed_surface
from hexfem.net.grid import hexagon_net
from hexfem.materials import get_material
from nets import tangent_net


def edev_by_loops(mesh, face_normals, h):
    """e_dev from its definition, with plain loops (independent of the library's arrays)."""
    faces = [list(map(int, f)) for f in mesh.faces]
    vfaces = {i: [f for f, face in enumerate(faces) if i in face] for i in range(mesh.n_vertices)}
    out = np.full(mesh.n_vertices, np.nan)
    for f, face in enumerate(faces):
        for a, b in zip(face, face[1:] + face[:1]):
            edge_faces = [g for g in vfaces[a] if b in faces[g] and _adjacent(faces[g], a, b)]
            ne = sum(face_normals[g] for g in edge_faces)
            ne = ne / np.linalg.norm(ne)
            for v in (a, b):
                nv = sum(face_normals[g] for g in vfaces[v])
                nv = nv / np.linalg.norm(nv)
                d = float(np.linalg.norm(h * ne - h * nv))
                out[v] = d if np.isnan(out[v]) else max(out[v], d)
    return out


def _adjacent(face, a, b):
    k = len(face)
    i = face.index(a)
    return face[(i + 1) % k] == b or face[(i - 1) % k] == b


@pytest.fixture(scope="module")
def flat():
    net = hexagon_net(9, side=6.0)
    return net, fabricate(net.mesh)


@pytest.fixture(scope="module")
def sphere():
    mesh, normals = tangent_net(9)
    return mesh, normals, fabricate(mesh, wall_height=0.1)


def test_flat_net_normals_coincide_and_edev_is_zero(flat):
    net, fab = flat
    z = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(fab.face_normals, np.tile(z, (net.mesh.n_faces, 1)), atol=1e-14)
    np.testing.assert_allclose(fab.n_edge, np.tile(z, (net.mesh.n_edges, 1)), atol=1e-14)
    np.testing.assert_allclose(fab.n_vertex, np.tile(z, (net.mesh.n_vertices, 1)), atol=1e-14)
    assert fab.e_dev.shape == (net.mesh.n_vertices,)
    assert np.all(fab.e_dev == 0.0) and fab.e_dev_max == 0.0 and fab.edev_pass
    # walls are vertical rectangles L x h: area L h, zero non-planarity
    w = fab.parts.walls
    L = 6.0 / 9
    np.testing.assert_allclose(w.area, L * 0.1, rtol=1e-12)
    assert w.planarity.max() < 1e-12
    np.testing.assert_allclose(w.corners[:, 2, 2], -0.1, atol=1e-15)


def test_flat_panels_closed_form(flat):
    net, fab = flat
    p = fab.parts.panels
    a = 6.0 / 9
    # regular hexagon of side a: area 3 sqrt(3) / 2 a^2
    np.testing.assert_allclose(p.area, 1.5 * np.sqrt(3) * a * a, rtol=1e-12)
    np.testing.assert_allclose(p.top - p.bottom, np.tile([0, 0, 0.012], (p.bottom.shape[0], 1)), atol=1e-15)
    holes_area = np.pi * (0.0035**2) * 12  # 2 bolts x 6 edges per panel
    np.testing.assert_allclose(p.volume, (p.area - holes_area) * 0.012, rtol=1e-12)
    # bolt holes are edge_distance from their edge (distance to the nearest outline edge)
    uv = p.holes.uv
    for f in range(p.count):
        poly = p.outline(f)
        for c in uv[p.holes.part == f]:
            d = min(_seg_dist(c, poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly)))
            assert d == pytest.approx(0.02, abs=1e-12)


def _seg_dist(c, a, b):
    t = np.clip(np.dot(c - a, b - a) / np.dot(b - a, b - a), 0, 1)
    return float(np.linalg.norm(c - (a + t * (b - a))))


def test_sphere_net_is_planar_and_edev_matches_independent_value(sphere):
    mesh, normals, fab = sphere
    assert mesh.face_planarity()[0].max() < 1e-12
    np.testing.assert_allclose(fab.face_normals, normals, atol=1e-12)
    expected = edev_by_loops(mesh, normals, 0.1)
    np.testing.assert_allclose(fab.e_dev, expected, rtol=1e-9, atol=1e-14)
    assert fab.e_dev_max == pytest.approx(np.nanmax(expected), rel=1e-12)
    assert fab.e_dev_max > 1e-3  # curved enough for the comparison to matter
    # the check passes exactly when the limit is at least the independent largest e_dev
    worst = float(np.nanmax(expected))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        assert fabricate(mesh, wall_height=0.1, edev_limit=1.001 * worst).edev_pass
        assert not fabricate(mesh, wall_height=0.1, edev_limit=0.999 * worst).edev_pass
    # e_dev scales linearly with the wall height
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)  # the deeper joints' pilots miss the low walls
        fab2 = fabricate(mesh, wall_height=0.05, joint_depth=0.1)
    np.testing.assert_allclose(fab2.e_dev, 0.5 * fab.e_dev, rtol=1e-12)


def test_edev_limit_and_averaging_options(sphere):
    mesh, normals, fab = sphere
    strict = fabricate(mesh, edev_limit=0.5 * fab.e_dev_max)
    loose = fabricate(mesh, edev_limit=2 * fab.e_dev_max)
    assert not strict.edev_pass and loose.edev_pass
    assert strict.summary()["e_dev_fail_vertices"].size > 0
    # angle weighting (corner angles from the vertices, computed here with loops)
    ne, nv = averaged_normals(mesh, averaging="angle")
    faces = [list(map(int, f)) for f in mesh.faces]
    i = int(np.flatnonzero(mesh.vertex_valence == 3)[0])
    acc = np.zeros(3)
    for f, face in enumerate(faces):
        if i in face:
            k = face.index(i)
            p, a, b = mesh.vertices[i], mesh.vertices[face[k - 1]], mesh.vertices[face[(k + 1) % len(face)]]
            ang = np.arccos(np.dot(a - p, b - p) / np.linalg.norm(a - p) / np.linalg.norm(b - p))
            acc += ang * normals[f]
    np.testing.assert_allclose(nv[i], acc / np.linalg.norm(acc), atol=1e-12)


def test_walls_on_averaged_normals_vs_edge_normals(sphere):
    # the paper's construction (axes="average"); the exact axes are tested in test_axes.py
    mesh, normals, _ = sphere
    fab = fabricate(mesh, axes="average")
    np.testing.assert_array_equal(fab.axes.directions, fab.n_vertex)
    w = fab.parts.walls
    e = mesh.edges
    # vertex mode: ends moved along n_avg(a,b,c) of each end vertex
    np.testing.assert_allclose(w.corners[:, 3], mesh.vertices[e[:, 0]] - 0.1 * fab.n_vertex[e[:, 0]], atol=1e-15)
    np.testing.assert_allclose(w.corners[:, 2], mesh.vertices[e[:, 1]] - 0.1 * fab.n_vertex[e[:, 1]], atol=1e-15)
    # non-planarity: largest corner distance to the least-squares plane, whose normal is the
    # covariance eigenvector of the smallest eigenvalue (eigh here, SVD in the library)
    for k in range(w.count):
        q = w.corners[k]
        c = q - q.mean(axis=0)
        _, vecs = np.linalg.eigh(c.T @ c)
        assert w.planarity[k] == pytest.approx(np.abs(c @ vecs[:, 0]).max(), rel=1e-6, abs=1e-15)
        # and at least the root-mean-square bound sigma_min / 2
        assert w.planarity[k] >= np.linalg.svd(c, compute_uv=False)[-1] / 2 - 1e-15
    assert w.planarity.max() > 1e-5
    assert fab.summary()["wall_planarity_max_m"] == pytest.approx(w.planarity.max())
    planar = fabricate(mesh, axes="average", wall_normal="edge").parts.walls
    assert planar.planarity.max() < 1e-12


def test_joints_are_watertight_with_closed_form_volume(sphere):
    mesh, normals, fab = sphere
    j = fab.parts.joints
    assert j.count == mesh.n_vertices
    assert set(j.sides.tolist()) == {3}
    for i in range(j.count):
        pts, tri = j.mesh(i)
        chk = check_closed_surface(pts, tri)
        assert chk["closed"] and chk["oriented"] and chk["watertight"] and chk["degenerate_triangles"] == 0
        # cup = outer pyramid - inner pyramid, V = base area x height / 3 (base: triangle)
        apex, base, qa, qb = pts[0], pts[1:4], pts[4], pts[5:8]
        v = _pyramid(apex, base) - _pyramid(qa, qb)
        assert chk["volume"] == pytest.approx(v, rel=1e-9)
        assert j.solid_volume[i] == pytest.approx(v, rel=1e-9)
        # base corners at the proportion of each real edge, depth d below along the node axis
        vi = int(j.vertex[i])
        n = fab.axes.directions[vi]
        for s in range(3):
            e = j.edge_of_side[i, s]
            if e < 0:
                continue
            other = mesh.edges[e][mesh.edges[e] != vi][0]
            expect = mesh.vertices[vi] + 0.2 * (mesh.vertices[other] - mesh.vertices[vi]) - 0.1 * n
            np.testing.assert_allclose(pts[1 + s], expect, atol=1e-12)
        # the inner surface is offset by the shell thickness from every outer lateral face
        for s in range(3):
            nl = np.cross(base[s] - apex, base[(s + 1) % 3] - apex)
            nl /= np.linalg.norm(nl)
            assert np.dot(nl, apex - qa) == pytest.approx(0.005, rel=1e-9)
    hole_vol = np.bincount(j.holes.part, weights=np.pi * 0.002**2 * 0.005 * np.ones(j.holes.count), minlength=j.count)
    np.testing.assert_allclose(j.volume, j.solid_volume - hole_vol, rtol=1e-12)


def _pyramid(apex, base):
    n = np.cross(base[1] - base[0], base[2] - base[0])
    area = 0.5 * np.linalg.norm(n)
    h = abs(np.dot(n / np.linalg.norm(n), apex - base[0]))
    return area * h / 3.0


def test_joint_apertures_and_wall_pilots(sphere):
    mesh, normals, fab = sphere
    j, w = fab.parts.joints, fab.parts.walls
    h = j.holes
    # one aperture per real wall on each of the two lateral faces beside it
    real = (j.edge_of_side >= 0).sum()
    assert h.count == 2 * real and not any(fab.dropped_holes.values())
    pil = w.holes.kind == "pilot"
    assert pil.sum() == h.count
    # every pilot lies on its wall's plane and inside its outline
    c = w.holes.center[pil]
    e = w.holes.part[pil]
    np.testing.assert_allclose(np.einsum("ij,ij->i", c - w.origin[e], w.normal[e]), 0.0, atol=1e-12)
    # each screw aperture is on its lateral face (apex, p_s, p_s+1)
    for k in range(0, h.count, 7):
        pts, _ = j.mesh(h.part[k])
        d = [abs(np.dot(_n(pts[0], pts[1 + s], pts[1 + (s + 1) % 3]), h.center[k] - pts[0])) for s in range(3)]
        assert min(d) < 1e-12


def _n(a, b, c):
    n = np.cross(b - a, c - a)
    return n / np.linalg.norm(n)


def test_valence_two_vertices_get_virtual_side(flat):
    net, fab = flat
    j = fab.parts.joints
    v2 = net.mesh.vertex_valence[j.vertex] == 2
    assert v2.any()
    assert np.all((j.edge_of_side[v2] < 0).sum(axis=1) == 1)
    for i in np.flatnonzero(v2)[:3]:
        assert check_closed_surface(*j.mesh(i))["watertight"]


def test_bill_masses_are_volume_times_density(sphere):
    mesh, normals, fab = sphere
    bom = bill_of_materials(fab)
    p = fab.parts
    dens = {"panel": get_material("plywood").density, "wall": get_material("plywood").density,
            "joint": get_material("petg").density}
    vols = {"panel": p.panels.volume.sum(), "wall": p.walls.volume.sum(), "joint": p.joints.volume.sum()}
    for row in bom["parts"]:
        assert row["mass_kg"] == pytest.approx(vols[row["part"]] * dens[row["part"]], rel=1e-12)
    assert bom["total_mass_kg"] == pytest.approx(sum(vols[k] * dens[k] for k in vols), rel=1e-12)
    ply = [m for m in bom["materials"] if m["material"] == "plywood"][0]
    assert ply["count"] == mesh.n_faces + mesh.n_edges
    s = fab.summary()
    assert s["counts"]["joints"] == mesh.n_vertices and s["total_mass_kg"] == bom["total_mass_kg"]


def test_nonplanar_net_names_worst_face():
    net = hexagon_net(9)
    v = net.mesh.vertices.copy()
    corner = int(np.flatnonzero(net.mesh.vertex_valence == 2)[0])
    (face,) = [f for f, fa in enumerate(net.mesh.faces) if corner in fa]
    v[corner, 2] += 0.01
    bad = net.mesh.with_vertices(v)
    with pytest.raises(InputError, match=rf"face {face} "):
        fabricate(bad)
    with pytest.warns(GeometryWarning, match=rf"face {face} "):
        fab = fabricate(bad, on_nonplanar="warn")
    assert fab.face_planarity.argmax() == face
    fabricate(bad, planarity_tol=0.02)  # within a looser tolerance: no error


@pytest.mark.parametrize(
    "kw",
    [
        {"panel_thickness": 0.0},
        {"wall_height": -0.1},
        {"wall_thickness": float("nan")},
        {"hole_diameter": -1},
        {"edev_limit": 0},
        {"joint_thickness": "thick"},
        {"joint_proportion": 0.7},
        {"holes_per_edge": -1},
        {"averaging": "median"},
        {"wall_normal": "face"},
        {"panel_material": "balsa"},
    ],
)
def test_bad_options_raise_input_error(kw):
    net = hexagon_net(3)
    name = next(iter(kw))
    with pytest.raises(InputError, match=name):
        fabricate(net.mesh, **kw)


def test_joint_thickness_too_large_is_named():
    net = hexagon_net(9)
    with pytest.raises(InputError, match="joint_thickness"):
        fabricate(net.mesh, joint_thickness=0.2)


def test_holes_that_do_not_fit_are_dropped_with_warning():
    net = hexagon_net(9)
    with pytest.warns(GeometryWarning, match="joint_screws"):
        # 0.3 m of material to the free base edge: more than any lateral face is high (an aperture
        # that cannot fit is dropped; one that fits elsewhere on its face is moved there)
        fab = fabricate(net.mesh, screw_edge_distance=0.3)
    assert fab.dropped_holes["joint_screws"] == 180
    assert fab.parts.joints.holes.count + fab.dropped_holes["joint_screws"] == 180


def test_flat_net_pilots_lie_on_screw_axes(flat):
    # planar walls: every pilot hole is exactly where a joint screw's axis meets its wall
    net, fab = flat
    j, w = fab.parts.joints, fab.parts.walls
    pil = np.flatnonzero(w.holes.kind == "pilot")
    assert pil.size == j.holes.count
    for k in pil:
        c = w.holes.center[k]
        d = np.linalg.norm(np.cross(c - j.holes.center, j.holes.axis), axis=1)
        assert d.min() < 1e-12
        e = w.holes.part[k]
        assert abs(np.dot(c - w.origin[e], w.normal[e])) < 1e-12
        # at least one diameter of wood to the wall's outline
        u, v = w.holes.uv[k]
        L = net.side / net.n
        assert 0.004 <= u <= L - 0.004 and -0.1 + 0.004 <= v <= -0.004
