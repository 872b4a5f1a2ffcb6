"""Node axes: exact offset-mesh axes (planar walls that meet on them), the boundary solve, the
least-squares axes of high-valence vertices, the paper's averaged axes and their gap.

Expected values are computed here independently of the library: face planes from an SVD of
each face's corners, the interior axis by intersecting the three offset face planes (a 3x3
solve), wall planarity from an SVD of each wall's four corners, the boundary problem by
scipy's SLSQP. Tolerances: 1e-9 m for planarity and for lines meeting (the issue's target;
measured: 1e-15 m on exactly planar nets, up to 4e-11 m on planarized ones), 1e-12 rad for
the interior axes on exactly planar nets (measured 2e-14) and 1e-8 rad on planarized ones
(measured up to 1.2e-9: their faces are planar to ~3e-10 m, which limits how well the face
planes define the offset point).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from hexfem.errors import ConvergenceError, ConvergenceWarning, GeometryWarning, InputError
from hexfem.fabrication import averaged_normals, fabricate, node_axes
from hexfem.fem.cases import planar_dome
from hexfem.formfinding import form_find
from hexfem.net.grid import hexagon_net
from hexfem.net.polymesh import PolyMesh
from hexfem.planarization import planarize
from nets import tangent_net

H = 0.1


def random_planar_net(n: int = 9, *, seed: int = 0, tilt: float = 0.01) -> PolyMesh:
    """A hexagon net with exactly planar faces on random planes.

    Face f's plane is the sphere (R = 5 m) tangent plane at its radial centroid, tilted by a
    random vector of size ~``tilt``; every vertex is then placed on the planes of all its
    faces (intersection of three planes inside, nearest point on the line or plane of one or
    two planes on the boundary), as in :func:`nets.tangent_net`.
    """
    rng = np.random.default_rng(seed)
    mesh, normals = tangent_net(n)
    touch = mesh.face_centroids
    normals = normals + tilt * rng.standard_normal(normals.shape)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = np.einsum("ij,ij->i", normals, touch)
    vf = mesh.vertex_face.tocsr()
    out = mesh.vertices.copy()
    for i in range(mesh.n_vertices):
        fs = vf.indices[vf.indptr[i]: vf.indptr[i + 1]]
        N, d = normals[fs], offsets[fs]
        out[i] = out[i] + N.T @ np.linalg.solve(N @ N.T, d - N @ out[i])
    return mesh.with_vertices(out)


def _formfound(n: int, supports: str) -> PolyMesh:
    net = hexagon_net(n, side=6.0)
    corners = np.unique(net.corner_vertices)
    sup = corners if supports == "corners" else supports
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)  # non-convex panels between the legs
        form = form_find(net.mesh, supports=sup, rise=1.5)
        return planarize(form.mesh, fixed=corners).mesh


NETS = {
    "sphere R=5 n=9": lambda: tangent_net(9)[0],
    "sphere R=3 n=12": lambda: tangent_net(12, radius=3.0)[0],
    "planar dome n=12": lambda: planar_dome(12)[1],
    "form-found corners n=9": lambda: _formfound(9, "corners"),
    "form-found corners n=12": lambda: _formfound(12, "corners"),
    "form-found boundary n=9": lambda: _formfound(9, "boundary"),
    "random planar n=9": lambda: random_planar_net(9),
}
EXACT = {"sphere R=5 n=9", "sphere R=3 n=12", "planar dome n=12", "random planar n=9"}


@pytest.fixture(scope="module", params=sorted(NETS))
def built(request):
    mesh = NETS[request.param]()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)  # holes that do not fit
        fab = fabricate(mesh, wall_height=H)
    return request.param, mesh, fab


def face_planes(mesh):
    """Unit normals (Newell-oriented) and offsets of every face's least-squares plane (SVD)."""
    normals, offsets = [], []
    for face in mesh.faces:
        p = mesh.vertices[face]
        c = p.mean(axis=0)
        n = np.linalg.svd(p - c)[2][-1]
        newell = np.cross(p - c, np.roll(p, -1, axis=0) - c).sum(axis=0)
        n = n if n @ newell > 0 else -n
        normals.append(n)
        offsets.append(n @ c)
    return np.array(normals), np.array(offsets)


def plane_of(points):
    """Least-squares plane (unit normal, centroid) and the largest corner distance to it."""
    c = points.mean(axis=0)
    n = np.linalg.svd(points - c)[2][-1]
    return n, c, float(np.abs((points - c) @ n).max())


def test_every_wall_is_planar(built):
    name, mesh, fab = built
    w = fab.parts.walls
    flat = [plane_of(w.corners[e])[2] for e in range(w.count)]
    assert max(flat) <= 1e-9, name
    assert fab.summary()["wall_planarity_max_m"] <= 1e-9
    assert fab.axes.boundary.converged and fab.axes.boundary.unenforced.size == 0


def test_walls_at_a_vertex_meet_on_one_axis(built):
    # the cut parts' planes (SVD of the flat outlines in 3D) all contain one line through the
    # vertex, and every cut part's corners at the vertex lie on that line
    name, mesh, fab = built
    w = fab.parts.walls
    planes = [plane_of(w.mid_corners[e]) for e in range(w.count)]
    worst = 0.0
    for i in range(mesh.n_vertices):
        walls = [(e, 0 if w.edges[e, 0] == i else 1) for e in np.flatnonzero((w.edges == i).any(axis=1))]
        normals = np.array([planes[e][0] for e, _ in walls])
        line = np.linalg.svd(normals)[2][-1]  # the direction every wall plane contains
        assert np.abs(normals @ line).max() <= 1e-8, (name, i)  # 1e-9 m over a 0.1 m wall
        v = mesh.vertices[i]
        for e, s in walls:
            for c in ((0, 3) if s == 0 else (1, 2)):
                rel = w.mid_corners[e, c] - v
                worst = max(worst, float(np.linalg.norm(rel - (rel @ line) * line)))
    assert worst <= 1e-9, name
    assert fab.axis_gap_max <= 1e-9 and fab.axis_pass


def test_interior_axis_is_the_offset_mesh_axis(built):
    # offset the three face planes by delta along their normals; they meet in one point
    # x(delta), and the axis is the line of those points (independent 3x3 solves per vertex;
    # taken between delta = 0 and 0.1 m rather than from the vertex, which a planarized net
    # leaves up to ~1e-10 m off its face planes)
    name, mesh, fab = built
    normals, offsets = face_planes(mesh)
    vf = mesh.vertex_face.tocsr()
    interior = np.setdiff1d(np.flatnonzero(mesh.vertex_valence == 3), mesh.boundary_vertices)
    assert interior.size and np.all(fab.axes.kind[interior] == "interior")
    worst = 0.0
    for i in interior:
        fs = vf.indices[vf.indptr[i]: vf.indptr[i + 1]]
        x0, x1 = (np.linalg.solve(normals[fs], offsets[fs] + delta) for delta in (0.0, 0.1))
        assert np.linalg.norm(x0 - mesh.vertices[i]) < 1e-8
        axis = (x1 - x0) / np.linalg.norm(x1 - x0)
        worst = max(worst, float(np.linalg.norm(np.cross(axis, fab.axes.directions[i]))))
        assert axis @ fab.axes.directions[i] > 0  # towards the panels' side
    assert worst <= (1e-12 if name in EXACT else 1e-8), name


def test_wall_heights_h_and_2h_give_the_same_planes(built):
    name, mesh, fab = built
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        fab2 = fabricate(mesh, wall_height=2 * H, joint_depth=H)
    w1, w2 = fab.parts.walls, fab2.parts.walls
    for e in range(w1.count):
        n1, c1, _ = plane_of(w1.corners[e])
        n2, _, flat = plane_of(w2.corners[e])
        assert flat <= 1e-9
        assert np.linalg.norm(np.cross(n1, n2)) <= 1e-9, (name, e)
        assert np.abs((w2.corners[e] - c1) @ n1).max() <= 1e-9, (name, e)  # 2h corners on the h plane
    np.testing.assert_allclose(fab2.axes.directions, fab.axes.directions, atol=1e-15)


def test_the_paper_measure_stays_and_the_axes_differ_from_it(built):
    # e_dev is the paper's quantity (2-face against 3-face averaged normals), whatever the axes
    name, mesh, fab = built
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        paper = fabricate(mesh, wall_height=H, axes="average")
    np.testing.assert_array_equal(fab.e_dev, paper.e_dev)
    assert fab.summary()["e_dev_max_m"] == paper.e_dev_max
    # the angle to the averaged normals, from the directions themselves
    cos = np.einsum("ij,ij->i", fab.axes.directions, fab.n_vertex)
    np.testing.assert_allclose(np.cos(fab.axes.angle_to_average), cos, atol=1e-12)


# ---------------------------------------------------------------------- boundary solve
def slsqp_boundary_axes(mesh, fab):
    """The boundary problem solved by scipy's SLSQP (the library uses Newton on its KKT system)."""
    from scipy.optimize import minimize

    nf, _ = face_planes(mesh)
    ne, nv = averaged_normals(mesh, face_normals=nf)
    v, edges, ef = mesh.vertices, mesh.edges, mesh.edge_faces
    nfaces = np.bincount(mesh.face_indices, minlength=mesh.n_vertices)
    free = np.array([i for i in mesh.boundary_vertices if nfaces[i] <= 2])
    pos = -np.ones(mesh.n_vertices, int)
    pos[free] = np.arange(free.size)
    m_of = {}
    for k, (a, b) in enumerate(edges):
        if (ef[k] >= 0).all():
            m = np.cross(v[b] - v[a], nf[ef[k, 0]] + nf[ef[k, 1]])
            for x in (a, b):
                if pos[x] >= 0:
                    m_of[int(x)] = m / np.linalg.norm(m)
    lin = np.array([pos[i] for i in m_of]), np.array(list(m_of.values()))
    bw = edges[mesh.boundary_edge_mask]
    eh = (v[bw[:, 1]] - v[bw[:, 0]]) / np.linalg.norm(v[bw[:, 1]] - v[bw[:, 0]], axis=1)[:, None]
    target = nv[free]

    def cons(x):
        X = x.reshape(-1, 3)
        return np.concatenate([(X * X).sum(1) - 1, (lin[1] * X[lin[0]]).sum(1),
                               (eh * np.cross(X[pos[bw[:, 0]]], X[pos[bw[:, 1]]])).sum(1)])

    def jac(x):
        X = x.reshape(-1, 3)
        J = np.zeros((free.size + lin[0].size + len(bw), x.size))
        for k in range(free.size):
            J[k, 3 * k: 3 * k + 3] = 2 * X[k]
        for r, (p, m) in enumerate(zip(*lin)):
            J[free.size + r, 3 * p: 3 * p + 3] = m
        for r, (a, b) in enumerate(bw):
            row = free.size + lin[0].size + r
            J[row, 3 * pos[a]: 3 * pos[a] + 3] += np.cross(X[pos[b]], eh[r])
            J[row, 3 * pos[b]: 3 * pos[b] + 3] += np.cross(eh[r], X[pos[a]])
        return J

    res = minimize(lambda x: ((x - target.ravel()) ** 2).sum(), target.ravel(),
                   jac=lambda x: 2 * (x - target.ravel()), method="SLSQP",
                   constraints=[{"type": "eq", "fun": cons, "jac": jac}],
                   options={"ftol": 1e-14, "maxiter": 500})
    assert res.success, res.message
    assert np.abs(cons(res.x)).max() < 1e-10
    return free, res.x.reshape(-1, 3), res.fun


@pytest.mark.parametrize("name", ["form-found corners n=9", "sphere R=5 n=9"])
def test_boundary_axes_match_an_independent_slsqp_solve(name):
    mesh = NETS[name]()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        fab = fabricate(mesh, wall_height=H)
    free, X, fun = slsqp_boundary_axes(mesh, fab)
    d = fab.axes.directions[free]
    ours = float(((d - fab.n_vertex[free]) ** 2).sum())
    assert ours == pytest.approx(fun, rel=1e-8, abs=1e-14)
    np.testing.assert_allclose(d, X, atol=1e-6)
    s = fab.axes.boundary
    kinds = fab.axes.counts()
    assert s.unknowns == kinds["two-face"] + 2 * kinds["one-face"]
    assert s.conditions == int(mesh.boundary_edge_mask.sum())
    assert s.converged and s.minimum and s.residual <= 1e-12 and s.iterations <= 10


def test_the_minimum_check_reads_the_reduced_hessian():
    # H = diag(1, -1) is indefinite; on the tangent space of J = [0 1] (the x axis) it is +1
    # (a minimum), on that of J = [1 0] (the y axis) it is -1 (a saddle)
    import scipy.sparse as sp

    from hexfem.fabrication.axes import _is_minimum

    H = sp.diags([1.0, -1.0])
    assert _is_minimum(H, sp.csr_matrix([[0.0, 1.0]])) is True
    assert _is_minimum(H, sp.csr_matrix([[1.0, 0.0]])) is False
    assert _is_minimum(sp.diags([2.0, 3.0]), sp.csr_matrix([[1.0, 1.0]])) is True


def test_the_default_pavilion_counts():
    # the figures for the n = 12 net: 18 two-face and 24 one-face vertices, 42
    # boundary walls: 66 unknowns, 42 conditions (counts of the grid, independent of the form)
    mesh = NETS["form-found corners n=12"]()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        fab = fabricate(mesh, wall_height=H)
    counts = fab.axes.counts()
    assert (counts["interior"], counts["two-face"], counts["one-face"]) == (18, 18, 24)
    assert (fab.axes.boundary.unknowns, fab.axes.boundary.conditions) == (66, 42)


def test_an_unconverged_boundary_solve_fails_loudly_or_warns():
    mesh = NETS["form-found corners n=9"]()
    nf = mesh.face_planes()[0]
    _, nv = averaged_normals(mesh, face_normals=nf)
    with pytest.raises(ConvergenceError, match="boundary node axes"):
        node_axes(mesh, face_normals=nf, n_vertex=nv, max_iter=1)
    with pytest.warns(ConvergenceWarning, match="boundary node axes"):
        ax = node_axes(mesh, face_normals=nf, n_vertex=nv, max_iter=1, on_unconverged="warn")
    assert not ax.boundary.converged and ax.boundary.iterations == 1
    np.testing.assert_allclose(np.linalg.norm(ax.directions, axis=1), 1.0, atol=1e-12)


# ---------------------------------------------------------------------- other vertices
def test_flat_net_axes_are_the_normal():
    net = hexagon_net(9)
    fab = fabricate(net.mesh)
    np.testing.assert_allclose(fab.axes.directions, np.tile([0.0, 0.0, 1.0], (net.mesh.n_vertices, 1)), atol=1e-15)
    assert fab.axis_gap_max < 1e-15 and fab.axes.boundary.converged
    # nearly flat (a 10 km sphere: neighbouring normals 7e-5 rad apart, where the offset
    # planes' intersection is ill-conditioned): the bisector-plane formulation stays exact
    mesh = tangent_net(9, radius=1e4)[0]
    fab = fabricate(mesh)
    w = fab.parts.walls
    assert max(plane_of(w.corners[e])[2] for e in range(w.count)) <= 1e-12
    assert fab.axis_gap_max <= 1e-12 and fab.axes.boundary.converged


def quad_net(k: int = 4) -> PolyMesh:
    """A k x k grid of quads on the translational surface z = 0.3 x^2 + 0.2 (y - 1)^3 (every quad
    is a parallelogram's lift z = f(x) + g(y): exactly planar)."""
    x = np.linspace(0.0, 2.0, k + 1)
    X, Y = np.meshgrid(x, x, indexing="ij")
    Z = 0.3 * X**2 + 0.2 * (Y - 1) ** 3
    v = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    idx = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    faces = [[idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]] for i in range(k) for j in range(k)]
    return PolyMesh.from_faces(v, faces)


def test_high_valence_vertices_get_the_least_squares_axis_and_report_the_gap():
    # a translational surface has planar quads; its valence-4 vertices have no exact axis.
    # Expected: the unit d minimising sum_e (m_e . d)^2 over the 4 bisector-plane normals
    # m_e (unit(e x (n_a + n_b)), computed here) is the smallest eigenvector of sum m m^T
    mesh = quad_net()
    assert mesh.face_planarity()[0].max() < 1e-12
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        fab = fabricate(mesh, wall_height=H, holes_per_edge=0)
    nf, _ = face_planes(mesh)
    inner = np.setdiff1d(np.arange(mesh.n_vertices), mesh.boundary_vertices)
    assert np.all(fab.axes.kind[inner] == "high-valence")
    v, ef = mesh.vertices, mesh.edge_faces
    for i in inner:
        M = np.zeros((3, 3))
        for k in np.flatnonzero((mesh.edges == i).any(axis=1)):
            a, b = mesh.edges[k]
            m = np.cross(v[b] - v[a], nf[ef[k, 0]] + nf[ef[k, 1]])
            m /= np.linalg.norm(m)
            M += np.outer(m, m)
        w, vecs = np.linalg.eigh(M)
        assert np.linalg.norm(np.cross(vecs[:, 0], fab.axes.directions[i])) < 1e-10
        assert fab.axes.bisector_residual[i] > 1e-6  # no exact axis: walls twist ...
    assert fab.axis_gap[inner].min() > 1e-7  # ... and miss the axes by a gap that is reported
    assert fab.summary()["axis_gap_max_m"] == pytest.approx(np.nanmax(fab.axis_gap))


def test_an_over_determined_boundary_leaves_one_wall_per_run_out():
    # a triangulated grid on z = 0.2 x^2 + 0.1 y^2 + 0.05 x y (triangles are planar; diagonals
    # (i, j)-(i+1, j+1)): every boundary vertex but the corners lies in three triangles (its
    # axis fixed by its two interior walls); corners (0, 0) and (k, k) lie in two (one free
    # angle, between two fixed axes: two walls, one angle), (k, 0) and (0, k) in one (two
    # angles, two walls). Expected: the walls between two fixed axes and one wall at each
    # two-face corner are left out; every other boundary wall is planar
    k = 4
    x = np.linspace(0.0, 2.0, k + 1)
    X, Y = np.meshgrid(x, x, indexing="ij")
    v = np.column_stack([X.ravel(), Y.ravel(), (0.2 * X**2 + 0.1 * Y**2 + 0.05 * X * Y).ravel()])
    idx = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    faces = [f for i in range(k) for j in range(k)
             for f in ([idx[i, j], idx[i + 1, j], idx[i + 1, j + 1]], [idx[i, j], idx[i + 1, j + 1], idx[i, j + 1]])]
    mesh = PolyMesh.from_faces(v, faces)
    nf = mesh.face_planes()[0]
    _, nv = averaged_normals(mesh, face_normals=nf)
    ax = node_axes(mesh, face_normals=nf, n_vertex=nv)
    nfaces = np.bincount(np.concatenate(faces), minlength=mesh.n_vertices)
    assert sorted(np.flatnonzero(nfaces[mesh.boundary_vertices] < 3)) == sorted(
        np.flatnonzero(np.isin(mesh.boundary_vertices, [idx[0, 0], idx[k, k], idx[k, 0], idx[0, k]])))
    bnd = np.flatnonzero(mesh.boundary_edge_mask)
    both_fixed = {int(e) for e in bnd if (nfaces[mesh.edges[e]] >= 3).all()}
    out = set(ax.boundary.unenforced.tolist())
    assert both_fixed <= out
    rest = out - both_fixed
    assert len(rest) == 2 and {int(idx[0, 0]), int(idx[k, k])} == {
        int(i) for e in rest for i in mesh.edges[e] if nfaces[i] == 2}
    assert ax.boundary.converged
    d = ax.directions
    for e in set(bnd.tolist()) - out:
        a, b = mesh.edges[e]
        t = (v[b] - v[a]) / np.linalg.norm(v[b] - v[a])
        assert abs(np.dot(t, np.cross(d[a], d[b]))) <= 1e-12


def test_average_axes_gap_is_the_edge_normal_offset():
    # the paper's axes with planar walls on the edge normals (wall_normal="edge"): a wall's
    # bottom corner v_i - h n_e lies h |n_e x n_v| from the axis v_i + t n_v (loops here)
    mesh, normals = tangent_net(9)
    fab = fabricate(mesh, wall_height=H, axes="average", wall_normal="edge")
    faces = [list(map(int, f)) for f in mesh.faces]
    expected = np.zeros(mesh.n_vertices)
    for k, (a, b) in enumerate(mesh.edges):
        fs = [f for f, face in enumerate(faces) if a in face and b in face]
        ne = sum(normals[f] for f in fs)
        ne /= np.linalg.norm(ne)
        for i in (a, b):
            nv = sum(normals[f] for f, face in enumerate(faces) if i in face)
            nv /= np.linalg.norm(nv)
            expected[i] = max(expected[i], H * np.linalg.norm(np.cross(ne, nv)))
    np.testing.assert_allclose(fab.axis_gap, expected, rtol=1e-9, atol=1e-14)
    assert fab.axis_pass == (expected.max() <= fab.edev_limit)
    # and the paper's e_dev (chords between the unit vectors) bounds it from above
    assert np.all(fab.axis_gap <= fab.e_dev + 1e-15)


def spike(height: float) -> PolyMesh:
    """Three planar quads around vertex 0, the tip of a three-sided cone of slope ``height``."""
    dirs = [np.array([np.cos(t), np.sin(t), -height]) for t in 2 * np.pi * np.arange(3) / 3]
    v = [np.zeros(3)] + dirs + [dirs[k] + dirs[(k + 1) % 3] for k in range(3)]
    faces = [[0, 1 + k, 4 + k, 1 + (k + 1) % 3] for k in range(3)]
    return PolyMesh.from_faces(np.array(v), faces)


def test_long_axes_are_warned_about_by_vertex():
    # at the tip of a steep cone the panels are steep: the axis (vertical, by symmetry) makes
    # arccos(1 / sqrt(1 + height^2 / ...)) with them; height 3: cos = 0.164 < 0.5
    mesh = spike(3.0)
    nf = mesh.face_planes()[0]
    _, nv = averaged_normals(mesh, face_normals=nf)
    with pytest.warns(GeometryWarning, match="long node axes: at vertex 0 "):
        ax = node_axes(mesh, face_normals=nf, n_vertex=nv)
    np.testing.assert_allclose(ax.directions[0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(ax.cos_min[0], (nf @ [0, 0, 1]).min(), rtol=1e-12)
    assert 0 in ax.long_vertices.tolist()
    with warnings.catch_warnings():
        warnings.simplefilter("error", GeometryWarning)
        node_axes(spike(0.3), face_normals=spike(0.3).face_planes()[0],
                  n_vertex=averaged_normals(spike(0.3))[1])  # a flat cone: no warning


def test_bad_axes_option_is_named():
    with pytest.raises(InputError, match="axes"):
        fabricate(hexagon_net(3).mesh, axes="exact")
    with pytest.raises(InputError, match="on_unconverged"):
        fabricate(hexagon_net(3).mesh, on_unconverged="ignore")
