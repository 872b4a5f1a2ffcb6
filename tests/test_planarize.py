"""Validation of the planarization stage (hexfem.planarization, ``hexfem planarize``).

Reference results: closed forms (single faces: projection onto the weighted least-squares
plane; paraboloid lifts of circles are planar), an independent constrained solve with
scipy.optimize (SLSQP on the same variables and exact constraints), brute-force polygon
tests, and invariants (fixed vertices bit-exact, planarity to round-off).
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from scipy.optimize import minimize

from hexfem import GeometryWarning, PolyMesh, hexagon_net
from hexfem.formfinding import form_find
from hexfem.errors import ConvergenceError, ConvergenceWarning, InputError
from hexfem.net.io import read_obj, write_obj
from hexfem.planarization import face_convexity, local_global, planarize
from pipeline.cli import main


# ---------------------------------------------------------------------- test geometry
def _xy(n, side=6.0):
    net = hexagon_net(n, side=side)
    v = net.mesh.vertices.copy()
    return net.mesh, v, v[:, 0] - v[:, 0].mean(), v[:, 1] - v[:, 1].mean()


def sphere_cap(n, radius=6.0):
    """Synclastic net: the flat net lifted vertically onto a sphere (form-found-like)."""
    mesh, v, x, y = _xy(n)
    v[:, 2] = np.sqrt(radius**2 - x**2 - y**2) - radius + 1.5
    return mesh.with_vertices(v)


def elliptic_dome(n, a=0.12, b=0.05):
    """Synclastic net with unequal principal curvatures: z = 1.5 - a x^2 - b y^2."""
    mesh, v, x, y = _xy(n)
    v[:, 2] = 1.5 - a * x**2 - b * y**2
    return mesh.with_vertices(v)


def saddle(n, c=0.03):
    """Anticlastic net z = c (x^2 - y^2): convex planar hexagons cannot exist on it."""
    mesh, v, x, y = _xy(n)
    v[:, 2] = c * (x**2 - y**2)
    return mesh.with_vertices(v)


def pinned_bubble(n, h=0.5, side=6.0):
    """Bubble 27 h l1 l2 l3 (barycentrics) with the boundary held at z = 0 (supports)."""
    mesh, v, _, _ = _xy(n, side)
    l3 = v[:, 1] / (side * np.sqrt(3) / 2)
    l2 = (v[:, 0] - v[:, 1] / np.sqrt(3)) / side
    v[:, 2] = 27 * h * (1 - l2 - l3) * l2 * l3
    v[mesh.boundary_vertices, 2] = 0.0
    return mesh.with_vertices(v)


def mixed_polygons(mesh):
    """Split hexagons into triangle + pentagon and quad + quad: faces of 3, 4, 5 and 6."""
    faces = []
    for j, f in enumerate(mesh.faces):
        f = list(f)
        if j % 4 == 1:
            faces += [f[0:3], [f[0]] + f[2:]]
        elif j % 4 == 2:
            faces += [f[0:4], [f[0]] + f[3:]]
        else:
            faces.append(f)
    return PolyMesh.from_faces(mesh.vertices, faces)


def quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        return fn(*args, **kwargs)


def rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    return q * np.sign(np.linalg.det(q))


# ---------------------------------------------------------------------- independent solve
def scipy_planarize(mesh, fixed=(), weights=None):
    """SLSQP on min sum w |q - p|^2 s.t. n_j . q_i + d_j = 0, |n_j|^2 = 1 (dense, small)."""
    p, V, F = mesh.vertices, mesh.n_vertices, mesh.n_faces
    w = np.ones(V) if weights is None else np.asarray(weights, float)
    free = np.ones(V, bool)
    free[list(fixed)] = False
    nf, vi, fj, M = int(free.sum()), mesh.face_indices, mesh.halfedge_face, mesh.face_indices.size
    fid = -np.ones(V, int)
    fid[free] = np.arange(nf)

    def unpack(z):
        q = p.copy()
        q[free] = z[: 3 * nf].reshape(-1, 3)
        return q, z[3 * nf : 3 * nf + 3 * F].reshape(-1, 3), z[3 * nf + 3 * F :]

    def fun(z):
        return float(np.sum(w * ((unpack(z)[0] - p) ** 2).sum(axis=1)))

    def grad(z):
        g = np.zeros_like(z)
        g[: 3 * nf] = (2 * w[:, None] * (unpack(z)[0] - p))[free].ravel()
        return g

    def cons(z):
        q, n, d = unpack(z)
        return np.concatenate([np.einsum("ij,ij->i", n[fj], q[vi]) + d[fj], (n * n).sum(1) - 1])

    def cjac(z):
        q, n, _ = unpack(z)
        out = np.zeros((M + F, z.size))
        rows, ok = np.arange(M), free[vi]
        for a in range(3):
            out[rows[ok], 3 * fid[vi[ok]] + a] = n[fj[ok], a]
            out[rows, 3 * nf + 3 * fj + a] = q[vi, a]
            out[M + np.arange(F), 3 * nf + 3 * np.arange(F) + a] = 2 * n[:, a]
        out[rows, 3 * nf + 3 * F + fj] = 1.0
        return out

    n0, d0, _ = mesh.face_planes()
    z0 = np.concatenate([p[free].ravel(), n0.ravel(), d0])
    res = minimize(fun, z0, jac=grad, method="SLSQP",
                   constraints=[{"type": "eq", "fun": cons, "jac": cjac}],
                   options={"ftol": 1e-13, "maxiter": 300})
    assert res.success, res.message
    assert np.abs(cons(res.x)).max() < 1e-9
    q = unpack(res.x)[0]
    return q, float(np.sum(w * ((q - p) ** 2).sum(axis=1)))


# ====================================================================== closed forms
def test_planar_input_comes_back_unchanged():
    # Lifting onto a paraboloid of revolution maps every circle onto a plane
    # (|x|^2 = 2 c.x - |c|^2 + r^2 on a circle), and every hexagon of the regular net is
    # inscribed in a circle, so this dome has exactly planar faces; rotate it arbitrarily.
    mesh, v, x, y = _xy(18)
    v[:, 2] = 1.5 - 0.1 * (x**2 + y**2)
    v = v @ rotation(3).T + [2.0, -1.0, 0.5]
    mesh = mesh.with_vertices(v)
    assert mesh.face_planarity()[1].max() < 1e-13
    r = planarize(mesh)
    assert r.converged and r.iterations == 0
    np.testing.assert_array_equal(r.vertices, mesh.vertices)
    assert r.closeness_max_m == 0.0
    # the planes returned are those of the faces
    dist = np.einsum("ij,ij->i", r.normals[mesh.halfedge_face], v[mesh.face_indices])
    assert np.abs(dist + r.offsets[mesh.halfedge_face]).max() < 1e-12


@pytest.mark.parametrize("weighted", [False, True])
def test_separate_faces_project_onto_their_weighted_least_squares_planes(weighted):
    # Faces sharing no vertex are independent problems. For one face, min sum w_i |q_i-p_i|^2
    # with all q_i on one plane = min over planes of sum w_i dist(p_i, plane)^2: the plane
    # through the weighted centroid normal to the smallest eigenvector of the weighted
    # scatter, with the optimum equal to its smallest eigenvalue, and q_i the projections.
    rng = np.random.default_rng(7)
    verts, faces, k0 = [], [], 0
    for j, k in enumerate((3, 4, 5, 6, 6, 7)):
        t = np.sort(rng.uniform(0, 2 * np.pi, k))
        pts = np.column_stack([np.cos(t), np.sin(t), 0.15 * rng.standard_normal(k)])
        verts.append(pts @ rotation(j).T + 3.0 * j)
        faces.append(list(range(k0, k0 + k)))
        k0 += k
    p = np.vstack(verts)
    mesh = PolyMesh.from_faces(p, faces)
    w = rng.uniform(0.2, 5.0, len(p)) if weighted else np.ones(len(p))
    r = quiet(planarize, mesh, weights=w if weighted else None, tol=1e-12)
    assert r.converged
    wn = w / w.mean()  # the solver normalises weights to mean 1
    expected_obj = 0.0
    for f in faces:
        pts, ww = p[f], wn[f]
        c = (ww[:, None] * pts).sum(0) / ww.sum()
        scatter = ((pts - c).T * ww) @ (pts - c)
        val, vec = np.linalg.eigh(scatter)
        nrm = vec[:, 0]
        proj = pts - np.outer((pts - c) @ nrm, nrm)
        np.testing.assert_allclose(r.vertices[f], proj, atol=1e-9)
        expected_obj += val[0]
    assert r.objective == pytest.approx(expected_obj, rel=1e-9)
    assert r.planarity_max < 1e-12


def test_three_fixed_vertices_determine_the_plane_of_a_quad():
    # With three vertices fixed, the plane is theirs and the fourth vertex moves to its
    # orthogonal projection onto it.
    p = np.array([[0.0, 0, 0], [1, 0, 0.1], [1.2, 1, 0.4], [0, 1, -0.05]])
    r = planarize(PolyMesh.from_faces(p, [[0, 1, 2, 3]]), fixed=[0, 1, 3])
    nrm = np.cross(p[1] - p[0], p[3] - p[0])
    nrm /= np.linalg.norm(nrm)
    np.testing.assert_allclose(r.vertices[2], p[2] - ((p[2] - p[0]) @ nrm) * nrm, atol=1e-12)
    np.testing.assert_array_equal(r.vertices[[0, 1, 3]], p[[0, 1, 3]])


# ====================================================================== independent solve
@pytest.mark.parametrize(
    "make, fixed, weighted",
    [(lambda: elliptic_dome(9), (), False), (lambda: saddle(9), "corners", True),
     (lambda: form_find(hexagon_net(9).mesh).mesh, (), False)],
    ids=["dome-free", "saddle-corners-weighted", "form-found-free"],
)
def test_matches_an_independent_scipy_solve(make, fixed, weighted):
    mesh = make()
    from hexfem.net.selection import select_vertices

    ids = select_vertices(mesh, fixed) if fixed else np.zeros(0, int)
    w = np.random.default_rng(1).uniform(0.5, 2.0, mesh.n_vertices) if weighted else None
    r = quiet(planarize, mesh, fixed=fixed or None, weights=w, tol=1e-12)
    q_ref, obj_ref = scipy_planarize(mesh, fixed=ids, weights=w)
    ww = np.ones(mesh.n_vertices) if w is None else w
    # measured: objectives 3e-11 / 2e-12 / 2e-12 apart (the form-found net: planarize's 1.8e-12
    # lower), vertices 2e-8 / 2e-7 / 5e-8 of the mean edge (SLSQP
    # stops on its ftol = 1e-13 where the objective is flat, so positions agree less closely)
    assert float(np.sum(ww * r.closeness_m**2)) == pytest.approx(obj_ref, rel=1e-9)
    np.testing.assert_allclose(r.vertices, q_ref, atol=2e-6 * float(mesh.edge_lengths.mean()))
    assert r.planarity_max < 1e-12


# ====================================================================== form-found-like nets
@pytest.mark.parametrize("make", [lambda: sphere_cap(30), lambda: elliptic_dome(30)],
                         ids=["sphere-cap", "elliptic-dome"])
def test_synclastic_nets_become_planar_convex_panels(make):
    mesh = make()
    with warnings.catch_warnings():
        warnings.simplefilter("error", GeometryWarning)  # no non-convex face on a dome
        r = planarize(mesh)
    assert r.converged
    assert r.planarity_max < 1e-9  # relative to each face's mean edge
    assert r.input_planarity.max() > 1e-3
    assert r.shape.convex.all()
    # closeness figures are those of the vertices
    d = np.linalg.norm(r.vertices - mesh.vertices, axis=1)
    assert r.closeness_max_m == pytest.approx(d.max())
    assert r.closeness_mean_m == pytest.approx(d.mean())


def test_result_is_a_local_minimum_not_a_saddle():
    # Second-order sufficient condition, computed independently of the solver: Lagrange
    # multipliers by least squares from grad f + J^T lam = 0, Hessian of the Lagrangian by
    # central differences of its gradient, projected on the null space of J: it must be
    # positive definite (a Newton iteration on the KKT system alone can end on saddles).
    mesh = elliptic_dome(12)
    r = planarize(mesh, tol=1e-12)
    p, F, vi, fj = mesh.vertices, mesh.n_faces, mesh.face_indices, mesh.halfedge_face
    z0 = np.concatenate([r.vertices.ravel(), r.normals.ravel(), r.offsets])
    V3 = p.size

    def grad_f(z):
        g = np.zeros_like(z)
        g[:V3] = 2 * (z[:V3] - p.ravel())
        return g

    def jac(z):
        q, n = z[:V3].reshape(-1, 3), z[V3 : V3 + 3 * F].reshape(-1, 3)
        out = np.zeros((vi.size + F, z.size))
        rows = np.arange(vi.size)
        for a in range(3):
            out[rows, 3 * vi + a] = n[fj, a]
            out[rows, V3 + 3 * fj + a] = q[vi, a]
            out[vi.size + np.arange(F), V3 + 3 * np.arange(F) + a] = 2 * n[:, a]
        out[rows, V3 + 3 * F + fj] = 1.0
        return out

    J = jac(z0)
    lam = np.linalg.lstsq(J.T, -grad_f(z0), rcond=None)[0]
    assert np.abs(grad_f(z0) + J.T @ lam).max() < 1e-8  # first-order (KKT) condition
    eps = 1e-6
    H = np.empty((z0.size, z0.size))
    for k in range(z0.size):
        dz = np.zeros_like(z0)
        dz[k] = eps
        plus = grad_f(z0 + dz) + jac(z0 + dz).T @ lam
        minus = grad_f(z0 - dz) + jac(z0 - dz).T @ lam
        H[:, k] = (plus - minus) / (2 * eps)
    _, s, vt = np.linalg.svd(J)
    Z = vt[np.sum(s > 1e-9 * s[0]) :].T
    assert np.linalg.eigvalsh(Z.T @ (0.5 * (H + H.T)) @ Z).min() > 1e-6


def test_fixed_supports_do_not_move():
    mesh = pinned_bubble(18)
    r = quiet(planarize, mesh, fixed="boundary")
    b = mesh.boundary_vertices
    np.testing.assert_array_equal(r.vertices[b], mesh.vertices[b])  # bit-exact
    assert r.converged and r.planarity_max < 1e-9
    assert r.closeness_m[b].max() == 0.0 and r.closeness_max_m > 0


def test_fixed_vertices_off_their_plane_are_refused():
    with pytest.raises(InputError, match="not coplanar"):
        planarize(sphere_cap(9), fixed="boundary")


def test_fairness_lowers_the_laplacian_energy():
    mesh = sphere_cap(18)
    plain = planarize(mesh)
    fair = planarize(mesh, fairness=1.0)
    assert fair.converged and fair.planarity_max < 1e-9

    def energy(r):
        from hexfem.planarization.stage import _prepare

        lap = _prepare(mesh, None, None, 1.0).lap
        return float(np.sum((lap @ r.vertices) ** 2)), float(np.sum(r.closeness_m**2))

    e_fair, c_fair = energy(fair)
    e_plain, c_plain = energy(plain)
    # each result is optimal for its own objective: fair trades closeness for smoothness
    assert e_fair < e_plain and c_fair > c_plain
    assert c_fair + e_fair <= c_plain + e_plain + 1e-12


# ====================================================================== hard cases
def test_nearly_flat_input():
    mesh = hexagon_net(18).mesh
    v = mesh.vertices.copy()
    v[:, 2] = 1e-7 * np.random.default_rng(2).standard_normal(len(v))
    r = planarize(mesh.with_vertices(v))
    assert r.converged and r.planarity_max < 1e-9
    assert r.closeness_max_m < 1e-6  # moves are of the size of the noise


def test_strongly_curved_input():
    # sphere of radius 3.5 m over a 6 m triangle (circumradius 3.46 m): nearly a hemisphere
    mesh = sphere_cap(18, radius=3.5)
    r = planarize(mesh)
    assert r.input_planarity.max() > 0.03
    assert r.converged and r.planarity_max < 1e-9 and r.shape.convex.all()


def test_mixed_polygons_and_a_degenerate_face():
    mesh = mixed_polygons(sphere_cap(12))
    assert set(np.unique(mesh.face_sizes)) == {3, 4, 5, 6}
    r = planarize(mesh)
    assert r.converged and r.planarity_max < 1e-9
    # one triangle made a sliver of zero area: it has no plane (any plane through a line),
    # and no panel can be cut from it, so it is refused by name instead of planarized
    tri = int(np.flatnonzero(mesh.face_sizes == 3)[0])
    f = mesh.faces[tri]
    v = mesh.vertices.copy()
    v[f[1]] = 0.5 * (v[f[0]] + v[f[2]])
    with pytest.raises(InputError, match=f"face {tri} is degenerate: area .* collinear"):
        planarize(mesh.with_vertices(v), fixed=list(f))


@pytest.mark.parametrize("exact", [False, True], ids=["gauss-newton", "newton"])
def test_vertex_and_plane_elimination_give_the_same_newton_step(exact):
    # Without fairness the Newton matrix is factorised over the planes (vertices eliminated);
    # eliminating the planes instead (the fairness path) is an independent reduction of the
    # same block system: both steps must agree to round-off. Dense solves, mixed polygons,
    # fixed vertices, non-zero multipliers.
    from hexfem.planarization.elimination import PlaneElimination
    from hexfem.planarization.local_global import _plane_fit
    from hexfem.planarization.solver import Model
    from hexfem.planarization.stage import _prepare

    mesh = mixed_polygons(sphere_cap(6))
    prob = _prepare(mesh, "corners", None, 0.0)
    model = Model(prob)
    rng = np.random.default_rng(3)
    d = 0.01 * rng.standard_normal((mesh.n_vertices, 3)) * prob.free[:, None]
    n, off = _plane_fit(prob, prob.p + d)
    e = off + np.einsum("ij,ij->i", n, prob.ref) + 1e-3 * rng.standard_normal(mesh.n_faces)
    lam = 0.1 * rng.standard_normal(model.M)
    kappa = 1e3
    ev, _ = model.evaluate(d, n, e, lam, kappa)

    def dense(full, upper):
        a = full.toarray()
        return lambda b: np.linalg.solve(a, b)

    steps = []
    for elim in (model.elimination, PlaneElimination(model)):
        model.elimination = elim
        res = model.step(d, n, ev, kappa, exact, 1e-9, dense)
        assert res is not None
        steps.append(res)
    assert type(steps[0][4]).__name__ == "_PlaneSystem"
    assert type(steps[1][4]).__name__ == "_VertexSystem"
    scale = np.abs(steps[1][0]).max()
    np.testing.assert_allclose(steps[0][0], steps[1][0], atol=1e-9 * scale)
    np.testing.assert_allclose(steps[0][1], steps[1][1], atol=1e-9 * np.abs(steps[1][1]).max())
    assert steps[0][3] == pytest.approx(steps[1][3], rel=1e-9)


@pytest.mark.slow
def test_n90_dome():
    mesh = sphere_cap(90)
    r = planarize(mesh)
    assert mesh.n_faces > 1000 and r.converged and r.planarity_max < 1e-9
    assert r.shape.convex.all()


# ====================================================================== bow-ties
def _brute_force_simple_convex(poly2d):
    """(simple, convex) of a 2D polygon by loops over corners and edge pairs."""
    k = len(poly2d)

    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    simple = True
    for i in range(k):
        for j in range(i + 2, k):
            if i == 0 and j == k - 1:
                continue
            a, b, c, d = poly2d[i], poly2d[(i + 1) % k], poly2d[j], poly2d[(j + 1) % k]
            if orient(a, b, c) * orient(a, b, d) < 0 and orient(c, d, a) * orient(c, d, b) < 0:
                simple = False
    area = sum(orient((0, 0), poly2d[i], poly2d[(i + 1) % k]) for i in range(k))
    turns = [orient(poly2d[i - 1], poly2d[i], poly2d[(i + 1) % k]) for i in range(k)]
    convex = simple and all(t * np.sign(area) > 0 for t in turns)
    return simple, convex


def test_face_convexity_on_known_polygons():
    shapes = {
        "hexagon": [(1, 0), (0.5, 0.87), (-0.5, 0.87), (-1, 0), (-0.5, -0.87), (0.5, -0.87)],
        "arrow": [(0, 0), (2, 0), (2, 2), (1, 0.5), (0, 2), (-0.5, 1)],
        "bowtie": [(0, 0), (1, 1), (1, 0), (0, 1)],
        "pentagram": [(np.cos(a), np.sin(a)) for a in np.pi / 2 + 4 * np.pi / 5 * np.arange(5)],
        "sliver": [(0, 0), (1, 0), (2, 1e-12)],
    }
    pts, faces = [], []
    for s in shapes.values():
        faces.append(list(range(len(pts), len(pts) + len(s))))
        pts += [(x, y, 0.0) for x, y in s]
    mesh = PolyMesh.from_faces(np.array(pts) @ rotation(5).T, faces)
    fc = face_convexity(mesh)
    names = list(shapes)
    assert fc.convex.tolist() == [True, False, False, False, False]
    assert fc.self_intersecting.tolist() == [False, False, True, True, False]
    assert fc.degenerate.tolist() == [False, False, False, False, True]
    assert fc.reflex_count[names.index("arrow")] == 1
    assert abs(fc.winding[names.index("pentagram")]) == 2
    hx = np.array(shapes["hexagon"])
    shoelace = 0.5 * np.sum(hx[:, 0] * np.roll(hx[:, 1], -1) - hx[:, 1] * np.roll(hx[:, 0], -1))
    assert fc.signed_area[0] == pytest.approx(shoelace, rel=1e-12)


def test_saddle_gives_non_convex_panels_and_a_warning():
    mesh = saddle(18, c=0.05)
    with pytest.warns(GeometryWarning, match="saddle-shaped"):
        r = planarize(mesh)
    assert r.converged and r.planarity_max < 1e-9
    bad = r.shape.nonconvex_faces
    assert bad.size > 0
    # independent check of every face of Q in its own plane
    normals, _, _ = r.mesh.face_planes()
    for j, f in enumerate(r.mesh.faces):
        nrm = normals[j]
        u = np.cross(nrm, [1.0, 0, 0] if abs(nrm[0]) < 0.9 else [0, 1.0, 0])
        u /= np.linalg.norm(u)
        vv = np.cross(nrm, u)
        c = r.vertices[f].mean(0)
        xy = [((x - c) @ u, (x - c) @ vv) for x in r.vertices[f]]
        simple, convex = _brute_force_simple_convex(xy)
        assert convex == bool(r.shape.convex[j]), j
        assert (not simple) == bool(r.shape.self_intersecting[j]), j
    assert r.summary()["nonconvex_faces"] == bad.tolist()


# ====================================================================== reference method
def test_local_global_keeps_a_planar_mesh_and_reduces_planarity():
    mesh = sphere_cap(18)
    start = mesh.face_planarity()[1].max()
    q, k = local_global(mesh, kappa=1.0, growth=1.5, max_iter=40)
    assert k == 40
    assert mesh.with_vertices(q).face_planarity()[1].max() < 0.1 * start
    flat = hexagon_net(9).mesh
    q, _ = local_global(flat, max_iter=3)
    np.testing.assert_allclose(q, flat.vertices, atol=1e-13)


# ====================================================================== errors
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"tol": 0.0}, "tol"),
        ({"tol": float("nan")}, "tol"),
        ({"max_iter": 0}, "max_iter"),
        ({"weights": np.ones(3)}, "one value per vertex"),
        ({"weights": -np.ones(36)}, "positive"),
        ({"fairness": -1.0}, "fairness"),
        ({"on_fail": "ignore"}, "on_fail"),
        ({"fixed": "9999"}, "out of range"),
    ],
)
def test_bad_arguments_are_named(kwargs, match):
    mesh = sphere_cap(9)  # 36 vertices
    with pytest.raises(InputError, match=match):
        planarize(mesh, **kwargs)


def test_non_convergence_raises_or_warns():
    mesh = sphere_cap(12)
    with pytest.raises(ConvergenceError, match="after 1 iterations"):
        planarize(mesh, max_iter=1)
    with pytest.warns(ConvergenceWarning):
        r = planarize(mesh, max_iter=1, on_fail="warn")
    assert not r.converged and np.all(np.isfinite(r.vertices))


# ====================================================================== command line
def test_cli_writes_obj_and_json(tmp_path, capsys):
    src = tmp_path / "net.obj"
    write_obj(src, pinned_bubble(12))
    out = tmp_path / "flat" / "out.obj"
    argv = ["planarize", str(src), "-o", str(out), "--fixed", "boundary", "--tol", "1e-10", "-q"]
    assert main(argv) == 0
    data = json.loads(out.with_suffix(".json").read_text())
    for key in ("planarity_max", "planarity_max_m", "planarity_mean", "closeness_max_m",
                "closeness_mean_m", "iterations", "converged", "time_s", "nonconvex_faces"):
        assert key in data, key
    q = read_obj(out)
    p = read_obj(src)
    assert data["converged"] is True
    assert q.face_planarity()[1].max() == pytest.approx(data["planarity_max"], abs=1e-15)
    assert data["planarity_max"] <= 1e-10
    np.testing.assert_array_equal(q.vertices[p.boundary_vertices], p.vertices[p.boundary_vertices])
    moved = np.linalg.norm(q.vertices - p.vertices, axis=1)
    assert data["closeness_max_m"] == pytest.approx(moved.max())


def test_cli_errors(tmp_path, capsys):
    src = tmp_path / "net.obj"
    write_obj(src, sphere_cap(9))
    out = tmp_path / "out.obj"
    assert main(["planarize", str(src), "-o", str(out), "--fixed", "1,2,x"]) == 2
    assert main(["planarize", str(src), "-o", str(out), "--fixed", "boundary"]) == 2
    assert main(["planarize", str(tmp_path / "missing.obj"), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "vertex selector '1,2,x'" in err and "not coplanar" in err and "does not exist" in err
    assert main(["planarize", str(src), "-o", str(out), "--max-iter", "1"]) == 1
    assert not out.exists() and not out.with_suffix(".json").exists()
    with pytest.raises(SystemExit) as exc:
        main(["planarize", str(src), "-o", str(out), "--tol", "-1"])
    assert exc.value.code == 2
