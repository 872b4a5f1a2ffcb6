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
    # the panel screws (tests/test_panel_screws.py derives their places): one 4 mm hole per side,
    # at its middle, 6 mm (half the 12 mm ply) inside the outline
    holes_area = np.pi * (0.002**2) * 6
    np.testing.assert_allclose(p.volume, (p.area - holes_area) * 0.012, rtol=1e-12)
    uv = p.holes.uv
    for f in range(p.count):
        poly = p.outline(f)
        for c in uv[p.holes.part == f]:
            d = min(_seg_dist(c, poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly)))
            assert d == pytest.approx(0.006, abs=1e-12)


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
    vols = {"panel": p.panels.volume.sum(), "wall": p.plies.volume.sum(), "joint": p.joints.volume.sum()}
    for row in bom["parts"]:
        assert row["mass_kg"] == pytest.approx(vols[row["part"]] * dens[row["part"]], rel=1e-12)
    assert bom["total_mass_kg"] == pytest.approx(sum(vols[k] * dens[k] for k in vols), rel=1e-12)
    ply = [m for m in bom["materials"] if m["material"] == "plywood"][0]
    assert ply["count"] == mesh.n_faces + int(mesh.face_sizes.sum())  # panels + one wall ply per box side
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


# ------------------------------------------------------------------------------ wall plies
def _bowl(mesh):
    """The sphere net mirrored in z with its faces kept: a bowl, its folds valleys seen from the panels."""
    from hexfem.net.polymesh import PolyMesh

    return PolyMesh.from_faces(mesh.vertices * np.array([1.0, 1.0, -1.0]), list(mesh.faces))


@pytest.fixture(scope="module")
def bowl(sphere):
    mesh = _bowl(sphere[0])
    return mesh, fabricate(mesh, wall_height=0.1)


def _sides(mesh):
    """(face, side, a, b) of every box side by plain loops: side k of face f runs from corner k to k + 1."""
    return [(f, k, int(face[k]), int(face[(k + 1) % len(face)]))
            for f, face in enumerate(mesh.faces) for k in range(len(face))]


@pytest.mark.parametrize("which", ["sphere", "flat", "bowl"])
def test_one_wall_ply_per_box_side(which, sphere, flat, bowl):
    # the number of wall parts is an invariant of the net: sum of the faces' edge counts
    # = 2 x interior edges + boundary edges (each box its own wall on each of its sides)
    mesh, fab = {"sphere": sphere[::2], "flat": (flat[0].mesh, flat[1]), "bowl": bowl}[which]
    sides = _sides(mesh)
    uses: dict[tuple, list] = {}
    for f, k, a, b in sides:
        uses.setdefault(tuple(sorted((a, b))), []).append(f)
    interior = sum(len(v) == 2 for v in uses.values())
    boundary = sum(len(v) == 1 for v in uses.values())
    pl = fab.parts.plies
    assert pl.count == len(sides) == 2 * interior + boundary
    assert fab.summary()["counts"]["walls"] == pl.count and fab.summary()["counts"]["wall_planes"] == len(uses)
    assert bill_of_materials(fab)["parts"][1]["count"] == pl.count
    edges = fab.parts.walls.edges
    for m, (f, k, a, b) in enumerate(sides):
        assert (pl.face[m], pl.side[m]) == (f, k)
        assert tuple(edges[pl.edge[m]]) == tuple(sorted((a, b)))
    # an interior edge: its two boxes' plies, one on either side of the wall plane
    for e in np.flatnonzero(np.bincount(pl.edge) == 2):
        m = np.flatnonzero(pl.edge == e)
        assert set(pl.face[m]) == set(uses[tuple(edges[e])]) and pl.sign[m].sum() == 0


def _margin(p, q):
    """Radius of the largest ball inside both convex hulls (a linear programme on their facets):
    > 0 the solids overlap, 0 they touch, < 0 they are apart."""
    from scipy.optimize import linprog
    from scipy.spatial import ConvexHull

    eq = np.concatenate([ConvexHull(p).equations, ConvexHull(q).equations])  # n . x + c <= 0, |n| = 1
    res = linprog([0, 0, 0, -1.0], A_ub=np.column_stack([eq[:, :3], np.ones(len(eq))]), b_ub=-eq[:, 3],
                  bounds=[(None, None)] * 3 + [(None, 1.0)])
    assert res.status == 0
    return -res.fun


@pytest.mark.parametrize("which", ["sphere", "bowl"])
def test_plies_touch_on_their_wall_plane_and_panels_sit_on_their_plies(which, sphere, bowl):
    # ridges (sphere) and valleys (bowl): the two plies of an interior edge are disjoint solids
    # touching on the wall plane (the largest ball inside both has radius 0: overlap volume 0,
    # separation 0); so are the plies of one box at a corner (their mitre), every panel and
    # every ply at its vertices (a panel on its plies' bevelled tops) and neighbouring panels
    # (their edges bevelled into the wall planes).
    mesh, fab = {"sphere": sphere[::2], "bowl": bowl}[which]
    pl, pan = fab.parts.plies, fab.parts.panels
    edges = fab.parts.walls.edges
    solids = [pl.points[m] for m in range(pl.count)]
    verts = [set(edges[e].tolist()) for e in pl.edge]
    for f in range(pan.count):
        s = slice(pan.offsets[f], pan.offsets[f + 1])
        solids.append(np.concatenate([pan.bottom[s], pan.top[s]]))
        verts.append(set(mesh.faces[f].tolist()))
    size = 1e-12 * 6.0
    n_pairs = 0
    for i in range(len(solids)):
        for j in range(i + 1, len(solids)):
            if not verts[i] & verts[j]:
                continue
            r = _margin(solids[i], solids[j])
            assert r <= size, (i, j, r)
            if j < pl.count and pl.edge[i] == pl.edge[j] or i >= pl.count and len(verts[i] & verts[j]) == 2:
                assert r >= -size  # touching: separation 0
            n_pairs += 1
    assert n_pairs > 2 * pl.count
    # the outer faces of an edge's two plies are its wall plane's cut outline; the tops lie in
    # the panel's underside (the face plane), the panel above it
    nf = fab.face_normals
    for m in range(pl.count):
        f = pl.face[m]
        v0 = mesh.vertices[mesh.faces[f][0]]
        if not pl.butt[m].any():
            np.testing.assert_allclose(pl.outer[m], fab.parts.walls.mid_corners[pl.edge[m]], atol=1e-12)
        top = np.concatenate([pl.outer[m, :2], pl.inner[m, :2]])
        np.testing.assert_allclose((top - v0) @ nf[f], 0.0, atol=1e-12)
        assert np.all((pl.points[m] - v0) @ nf[f] <= 1e-12)
        # the inner face is the outer one moved by the thickness into the box
        np.testing.assert_allclose((pl.inner[m] - pl.outer[m]) @ pl.normal[m], pl.thickness, rtol=1e-12)
    # a panel's side faces lie in its edges' wall planes, its top the thickness above its face
    w = fab.parts.walls
    edge_id = {tuple(ed): i for i, ed in enumerate(edges.tolist())}
    for f, face in enumerate(mesh.faces):
        s = slice(pan.offsets[f], pan.offsets[f + 1])
        b, t = pan.bottom[s], pan.top[s]
        np.testing.assert_allclose((t - b) @ nf[f], pan.thickness, rtol=1e-12)
        for k in range(len(face)):
            e = edge_id[tuple(sorted((int(face[k]), int(face[(k + 1) % len(face)]))))]
            quad = np.array([b[k], b[(k + 1) % len(face)], t[k], t[(k + 1) % len(face)]])
            np.testing.assert_allclose((quad - w.origin[e]) @ w.normal[e], 0.0, atol=1e-12)


def test_bolt_holes_through_both_plies_are_coaxial_and_pilots_enter_from_their_screw(sphere):
    mesh, _, fab = sphere
    pl, w, jo = fab.parts.plies, fab.parts.walls, fab.parts.joints
    h = pl.holes
    bolts = h.kind == "bolt"
    n_edge_bolts = np.bincount(w.holes.part[w.holes.kind == "bolt"], minlength=w.count)
    # every bolt of the wall plane passes through every ply of its edge
    assert bolts.sum() == int((n_edge_bolts * np.bincount(pl.edge, minlength=w.count)).sum())
    for e in np.flatnonzero(np.bincount(pl.edge) == 2):
        m1, m2 = np.flatnonzero(pl.edge == e)
        b1 = np.flatnonzero(bolts & (h.part == m1))
        b2 = np.flatnonzero(bolts & (h.part == m2))
        assert len(b1) == len(b2) == n_edge_bolts[e] > 0
        for k in b1:
            # the hole pair on one line: parallel axes and the other's centre on this one's axis
            d = h.center[b2] - h.center[k]
            dist = np.linalg.norm(d - (d @ h.axis[k])[:, None] * h.axis[k], axis=1)
            assert dist.min() < 1e-12
            assert abs(abs(h.axis[b2[np.argmin(dist)]] @ h.axis[k]) - 1) < 1e-12
            assert abs(abs(h.axis[k] @ w.normal[e]) - 1) < 1e-12  # square to the wall plane
    # a pilot belongs to the ply on the side its screw comes from (the screw's aperture centre)
    pil = np.flatnonzero(h.kind == "pilot")
    assert pil.size == jo.holes.count
    for k in pil:
        m = h.part[k]
        j = np.argmin(np.linalg.norm(np.cross(h.center[k] - jo.holes.center, jo.holes.axis), axis=1))
        side = np.sign((jo.holes.center[j] - h.center[k]) @ w.normal[pl.edge[m]])
        if np.bincount(pl.edge)[pl.edge[m]] == 2:
            assert side == pl.sign[m]


def test_bill_masses_from_the_part_outlines(sphere):
    # each ply is a prismatoid between its parallel outer and inner faces (planes t_w apart):
    # V = t/6 (A_outer + A_inner + 4 A_mid), A_mid the section through the midpoints of its
    # straight lateral edges; less pi (d/2)^2 t per hole (drilled square to the faces);
    # areas by the shoelace formula of the outlines in the parts' 2-D frames
    mesh, _, fab = sphere
    pl = fab.parts.plies

    def shoelace(uv):
        return 0.5 * np.abs(np.sum(uv[..., 0] * np.roll(uv[..., 1], -1, axis=-1)
                                   - np.roll(uv[..., 0], -1, axis=-1) * uv[..., 1], axis=-1))

    t = fab.options["wall_thickness"]
    v = t / 6 * (shoelace(pl.uv) + shoelace(pl.inner_uv) + 4 * shoelace(0.5 * (pl.uv + pl.inner_uv)))
    holes = np.bincount(pl.holes.part, weights=np.pi * (0.5 * pl.holes.diameter) ** 2 * t, minlength=pl.count)
    rho = get_material("plywood").density
    row = [r for r in bill_of_materials(fab)["parts"] if r["part"] == "wall"][0]
    assert row["mass_kg"] == pytest.approx(float(np.sum(v - holes)) * rho, rel=1e-12)
    assert row["area_m2"] == pytest.approx(float(shoelace(pl.uv).sum()), rel=1e-12)
    # the mitres and bevels take 1-2 % off the plain outline x thickness
    plain = float(np.sum(shoelace(pl.uv) * t - holes)) * rho
    assert 0.97 * plain < row["mass_kg"] < plain
    # panels: the same prismatoid between the cut outline and the bevelled top outline
    pan = fab.parts.panels
    tp = fab.options["panel_thickness"]
    v = 0.0
    for f in range(pan.count):
        s = slice(pan.offsets[f], pan.offsets[f + 1])
        b, top = pan.uv[s], pan.top_uv[s]
        v += tp / 6 * (shoelace(b) + shoelace(top) + 4 * shoelace(0.5 * (b + top)))
    v -= float(np.sum(np.pi * (0.5 * pan.holes.diameter) ** 2 * tp))
    row = [r for r in bill_of_materials(fab)["parts"] if r["part"] == "panel"][0]
    assert row["mass_kg"] == pytest.approx(v * rho, rel=1e-12)


def test_plies_too_thick_for_their_mitres_end_square_with_a_warning(sphere):
    # mitred at a 120 degree box corner, a ply's inner face is 2 t / sqrt(3) shorter than its
    # outer one: on the shortest edge (0.55 m) it vanishes at t = 0.55 sqrt(3) / 2 = 0.48 m; such
    # plies end square (overlapping their neighbours near the axes), counted and warned about
    mesh = sphere[0]
    assert mesh.edge_lengths.min() * np.sqrt(3) / 2 < 0.5
    with pytest.warns(GeometryWarning, match=r"wall ply ends are square.*wall_thickness=0.5 m"):
        fab = fabricate(mesh, wall_height=0.1, wall_thickness=0.5)
    assert fab.summary()["counts"]["wall_square_ends"] == int(fab.parts.plies.square.sum()) > 0
    # no ply folds: its inner outline runs the way its outer one does, with a positive area
    pl = fab.parts.plies

    def signed(uv):
        return 0.5 * np.sum(uv[..., 0] * np.roll(uv[..., 1], -1, axis=-1) - np.roll(uv[..., 0], -1, axis=-1) * uv[..., 1], axis=-1)

    assert np.all(signed(pl.uv) * signed(pl.inner_uv) > 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", GeometryWarning)
        # the cups' overlap with the plies is flagged on every net (hexfem.fabrication.cupoverlap)
        warnings.filterwarnings("ignore", "the joint cups of", GeometryWarning)
        assert fabricate(mesh, wall_height=0.1).summary()["counts"]["wall_square_ends"] == 0


def test_sharp_box_corners_get_butt_joints():
    # a flat net (vertical walls): a square beside a quad with a 20 degree corner at vertex 4.
    # Mitred, that corner would take t cot(10 deg) = 5.7 t off both plies' inner faces; below
    # MITRE_MIN_DEG the ply leaving vertex 4 (4 -> 5) runs through to the other wall's plane
    # and the arriving one (1 -> 4) stops on its inner face: its outer top edge ends t / sin 20
    # short of the vertex. The 90 degree corners stay mitred: the inner face t cot 45 = t
    # shorter at each end.
    from hexfem.fabrication.plies import MITRE_MIN_DEG
    from hexfem.net.polymesh import PolyMesh

    a = np.radians(20.0)
    assert np.degrees(a) < MITRE_MIN_DEG < 90
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2.5, 0, 0],
                  [2.5 - 1.2 * np.cos(a), 1.2 * np.sin(a), 0]], float)
    mesh = PolyMesh.from_faces(v, [[0, 1, 2, 3], [1, 4, 5, 2]])
    t = 0.012
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        fab = fabricate(mesh, wall_height=0.1, wall_thickness=t)
    pl = fab.parts.plies
    ends = [tuple(fab.parts.walls.edges[e]) for e in pl.edge]
    arriving = ends.index((1, 4))
    through = [m for m in range(pl.count) if ends[m] == (4, 5)][0]
    assert pl.butt[arriving, 1] and pl.butt[through, 0] and pl.butt.sum() == 2
    np.testing.assert_allclose(pl.outer[arriving, 1], [2.5 - t / np.sin(a), 0, 0], atol=1e-12)
    np.testing.assert_allclose(pl.outer[through, 0], v[4], atol=1e-12)
    # the square's corners: mitred, the inner top edge t shorter at both ends
    sq = [m for m in range(pl.count) if pl.face[m] == 0]
    for m in sq:
        outer = np.linalg.norm(pl.outer[m, 1] - pl.outer[m, 0])
        inner = np.linalg.norm(pl.inner[m, 1] - pl.inner[m, 0])
        assert inner == pytest.approx(outer - 2 * t, abs=1e-12)
    # no two parts overlap
    solids = [pl.points[m] for m in range(pl.count)]
    pan = fab.parts.panels
    solids += [np.concatenate([pan.bottom[pan.offsets[f]:pan.offsets[f + 1]],
                               pan.top[pan.offsets[f]:pan.offsets[f + 1]]]) for f in range(pan.count)]
    for i in range(len(solids)):
        for j in range(i + 1, len(solids)):
            assert _margin(solids[i], solids[j]) <= 1e-12


def _sharp_corner_beside_a_box(t=0.012):
    """The 20 degree corner of test_sharp_box_corners_get_butt_joints with a third box across its
    edge 4-5: at vertex 4 the corner of box 1 is between the boundary edge 1-4 and the interior
    edge 4-5 (box 2, a near-square quad, across it)."""
    from hexfem.net.polymesh import PolyMesh

    a = np.radians(20.0)
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2.5, 0, 0],
                  [2.5 - 1.2 * np.cos(a), 1.2 * np.sin(a), 0], [2.8, 0.9, 0],
                  [2.5 - 1.2 * np.cos(a), 1.2 * np.sin(a) + 0.9, 0]], float)
    mesh = PolyMesh.from_faces(v, [[0, 1, 2, 3], [1, 4, 5, 2], [5, 4, 6, 7]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        fab = fabricate(mesh, wall_height=0.1, wall_thickness=t, joint_proportion=0.4)
    return a, v, mesh, fab


def test_at_a_sharp_corner_the_boundary_ply_runs_through():
    """At a butt corner of a boundary wall and an interior one, the boundary ply runs through to
    the axis (only the joint's outer face reaches it, from outside) and the interior ply stops on
    its inner face: its outer face ends t / sin 20 deg short of the vertex along 4 -> 5 (by hand)."""
    t = 0.012
    a, v, mesh, fab = _sharp_corner_beside_a_box(t)
    pl = fab.parts.plies
    ends = [tuple(fab.parts.walls.edges[e]) for e in pl.edge]
    boundary = [m for m in range(pl.count) if ends[m] == (1, 4)][0]
    interior = [m for m in range(pl.count) if set(ends[m]) == {4, 5} and pl.face[m] == 1][0]
    np.testing.assert_allclose(pl.outer[boundary, 1], v[4], atol=1e-12)
    end = 0 if ends[interior][0] == 4 else 1
    np.testing.assert_allclose(pl.outer[interior, end], v[4] + t / np.sin(a) * (v[5] - v[4]) / 1.2, atol=1e-12)
    assert pl.butt[boundary, 1] and pl.butt[interior, end]


def test_every_pilot_passes_through_its_ply_as_built(sphere):
    """Each screw's line meets the ply holding its pilot on both faces a radius inside their
    outlines (the ply's own corners: mitres, butt ends, bevelled top), measured here from the
    corners (line-plane intersections, distances to the outline's edges in 3-D); on the sharp
    corner net and on the sphere net. The wall-plane rule before it left screws whose line leaves
    the ply (through a mitred end on the inner face): checked by building the joints without the
    plies, which fails the same measurement on the sharp corner net."""
    from hexfem.fabrication import stage

    def worst(fab):
        pl, jo = fab.parts.plies, fab.parts.joints
        h = pl.holes
        r = 0.5 * float(np.max(jo.holes.diameter))
        out = np.inf
        for k in np.flatnonzero(h.kind == "pilot"):
            m = h.part[k]
            for quad in (pl.outer[m], pl.inner[m]):
                n = pl.normal[m]
                hit = h.center[k] + ((quad[0] - h.center[k]) @ n) / (h.axis[k] @ n) * h.axis[k]
                c = quad.mean(axis=0)
                for i in range(4):
                    p, q = quad[i], quad[(i + 1) % 4]
                    e = (q - p) / np.linalg.norm(q - p)
                    inward = (c - p) - ((c - p) @ e) * e
                    out = min(out, float((hit - p) @ (inward / np.linalg.norm(inward))) - r)
        return out

    _, _, _, sharp = _sharp_corner_beside_a_box()
    assert worst(sharp) >= -1e-9 and worst(sphere[2]) >= -1e-9
    original = stage.build_joints
    try:
        stage.build_joints = lambda *a, **kw: original(*a, **{**kw, "plies": None})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", GeometryWarning)
            old = _sharp_corner_beside_a_box()[3]
    finally:
        stage.build_joints = original
    assert worst(old) < -1e-4


def test_screws_from_outside_join_the_box_of_the_boundary_wall_they_enter(sphere):
    """At a two-face boundary vertex the joint's third face lies outside the structure: its screws
    go into the boundary walls' only plies, so they join those walls' boxes (the joint check used
    to give them to the boxes holding both of the face's walls: none). Each such screw's pilot
    lies on the plane of one boundary wall, the box is that edge's only face."""
    from hexfem.fem.boxes import panel_boxes
    from hexfem.fem.jointcheck import _geometry

    mesh, _, fab = sphere
    boxes = panel_boxes(fab, wall_plies=2)
    _, screws, _, _ = _geometry(fab, boxes)
    jo, w = fab.parts.joints, fab.parts.walls
    ef, count = np.asarray(mesh.edge_faces), mesh.edge_face_count
    outside = 0
    for (v, b), (pts, _, _) in screws.items():
        jj = int(np.flatnonzero(jo.vertex == v)[0])
        k = int(jo.sides[jj])
        _, face_of = jo.lateral_faces(jj, pts)
        for x, s in zip(pts, face_of):
            e1, e2 = jo.edge_of_side[jj, s], jo.edge_of_side[jj, (s + 1) % k]
            if min(e1, e2) < 0 or count[e1] != 1 or count[e2] != 1:
                continue  # a face inside a box (or beside a virtual side)
            outside += 1
            near = min((e1, e2), key=lambda e: abs((x - w.corners[e, 0]) @ w.normal[e]))
            assert b == max(ef[near])  # the boundary edge's only face (the other entry is -1)
    assert outside > 0


def test_joints_meeting_on_an_edge_are_found(sphere):
    """On a flat net of squares every node axis is +z, so the two cups of an edge of length L reach
    lambda L along it from each end and at most touch (lambda <= 1/2): none is reported even at
    1/2. On a net tangent to a sphere of radius R the axes converge, each base corner d L / (2 R)
    further along its edge (depth d = 0.1 m; the offset axes are close to radial, not exactly):
    at lambda = 1/2 the cups of most interior edges overlap, at 0.3 (well below 1/2 - d / (2 R))
    none do; the overlaps come with one GeometryWarning."""
    from hexfem.net.polymesh import PolyMesh

    v = np.array([[x, y, 0.0] for y in range(3) for x in range(3)])
    faces = [[3 * j + i, 3 * j + i + 1, 3 * j + i + 4, 3 * j + i + 3] for j in range(2) for i in range(2)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        warnings.filterwarnings("error", message=".*joints at both ends", category=GeometryWarning)
        flat = fabricate(PolyMesh.from_faces(v, faces), wall_height=0.1, joint_proportion=0.5, holes_per_edge=0)
        low = fabricate(sphere[0], wall_height=0.1, joint_proportion=0.3)
    assert len(flat.parts.joints.clashes) == 0 and len(low.parts.joints.clashes) == 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        with pytest.warns(GeometryWarning, match="joints at both ends of .* edges overlap"):
            high = fabricate(sphere[0], wall_height=0.1, joint_proportion=0.5)
    c = high.parts.joints.clashes
    interior = np.flatnonzero(sphere[0].edge_face_count == 2)
    assert np.isin(interior, c[:, 0].astype(int)).mean() >= 0.75
    assert np.all(c[:, 3] > 0)
