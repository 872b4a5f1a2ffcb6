"""Surface meshes of panel boxes and plates: conformity, structured patches, refinement of the walls.

Invariants checked on the mesh itself (no FEM): a conforming folded-plate mesh has no hanging
node (no node inside another element's edge), and every part edge (a panel-wall T-junction,
a node axis shared by the walls at a vertex) carries the same nodes seen from each face that
shares it. Structured (transfinite) faces are checked against the grid they must be: a wall of
height H meshed at size h has at least H / h rows of quads over its height, so each mesh of a
sequence refines the walls too.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from hexfem.fem.adapt import SizeField
from hexfem.fem.meshing import mesh_parts
from hexfem.fem.problem import PART_WALL
from hexfem.materials import Material

PLY = Material("plywood-test", 8.0e9, 0.3, 550.0, 12.0e6)


@pytest.fixture(scope="module")
def boxes():
    from hexfem.errors import GeometryWarning
    from hexfem.fabrication import fabricate
    from hexfem.fem.boxes import panel_boxes
    from hexfem.fem.cases import planar_dome

    _, mesh = planar_dome(6, side=2.0, rise=0.4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        fab = fabricate(mesh, panel_thickness=0.01, wall_height=0.06, wall_thickness=0.01,
                        panel_material=PLY, wall_material=PLY)
    return panel_boxes(fab)


def _element_edges(sm):
    e = np.asarray(sm.elements)
    k = e.shape[1]
    pairs = np.stack([e, np.roll(e, -1, axis=1)], axis=2).reshape(-1, 2)
    return np.sort(pairs, axis=1), np.repeat(np.asarray(sm.part), k)


def _hanging_nodes(sm) -> int:
    """Nodes lying strictly inside an element edge (distance to the edge < 1e-9 of its length)."""
    from scipy.spatial import cKDTree

    pairs, _ = _element_edges(sm)
    pairs = np.unique(pairs, axis=0)
    x = np.asarray(sm.nodes)
    a, b = x[pairs[:, 0]], x[pairs[:, 1]]
    mid, half = 0.5 * (a + b), 0.5 * np.linalg.norm(b - a, axis=1)
    tree = cKDTree(x)
    bad = 0
    for i, near in enumerate(tree.query_ball_point(mid, half * (1 - 1e-9))):
        for j in near:
            if j in pairs[i]:
                continue
            t = np.dot(x[j] - a[i], b[i] - a[i]) / np.dot(b[i] - a[i], b[i] - a[i])
            if np.linalg.norm(a[i] + t * (b[i] - a[i]) - x[j]) <= 1e-9 * 2 * half[i]:
                bad += 1
    return bad


def _nodes_on_part_edges(st, sm):
    """Per structure edge, per face using it: the set of mesh nodes of that face's elements on it."""
    m = st.mesh
    x = np.asarray(sm.nodes)
    conn, part = np.asarray(sm.elements), np.asarray(sm.part)
    face_of_he = np.repeat(np.arange(m.n_faces), m.face_sizes)
    out = {}
    for e, (i, j) in enumerate(m.edges):
        a, b = m.vertices[i], m.vertices[j]
        ab = b - a
        t = (x - a) @ ab / (ab @ ab)
        on = (t > -1e-9) & (t < 1 + 1e-9) & (np.linalg.norm(a + np.clip(t, 0, 1)[:, None] * ab - x, axis=1)
                                             <= 1e-9 * np.linalg.norm(ab))
        sets = {}
        for f in face_of_he[m.halfedge_edge == e]:
            nodes = np.unique(conn[part == f])
            sets[int(f)] = frozenset(int(n) for n in nodes[on[nodes]])
        out[e] = sets
    return out


@pytest.mark.parametrize("graded", [False, True], ids=["uniform", "graded"])
def test_boxes_mesh_is_conforming_at_t_junctions_and_axes(boxes, graded):
    st = boxes.structure
    h = 0.05
    fld = None
    if graded:
        # a refined ball at one axis bottom (a wall-bottom singular point) and one panel corner
        v = int(boxes.axis_bottom[boxes.axis_bottom >= 0][0])
        fld = SizeField(st.mesh.vertices[[v, 0]], [0.004, 0.01], 0.3, h, radii=[0.02, 0.0])
    sm = mesh_parts(st.mesh, mesh_size=h, element="quad", size_field=fld)
    assert sm.cell_type == "quad"
    assert _hanging_nodes(sm) == 0
    for e, sets in _nodes_on_part_edges(st, sm).items():
        # every face sharing a part edge sees the same nodes on it, at least its two ends
        assert len(set(sets.values())) == 1, f"edge {e}: faces disagree on its nodes"
        assert len(next(iter(sets.values()))) >= 2
    # walls are gridded structured where the field leaves them alone, and only there
    walls = np.flatnonzero(st.kind == PART_WALL)
    assert sm.structured is not None and sm.structured[walls].sum() > 0
    if not graded:
        assert np.all(sm.structured[walls])  # planar quads, axes of one length: every wall
    else:
        assert not np.all(sm.structured[walls])


def _wall_rows(st, sm, wall: int) -> int:
    """Rows of elements over a wall's height: its elements / the segments of its top edge."""
    m = st.mesh
    top = m.face_indices[m.face_offsets[wall]: m.face_offsets[wall] + 2]
    a, b = m.vertices[top[0]], m.vertices[top[1]]
    x = np.asarray(sm.nodes)
    ab = b - a
    t = (x - a) @ ab / (ab @ ab)
    on = (t > -1e-9) & (t < 1 + 1e-9) & (np.linalg.norm(a + np.clip(t, 0, 1)[:, None] * ab - x, axis=1) < 1e-9)
    nodes = np.unique(np.asarray(sm.elements)[np.asarray(sm.part) == wall])
    n_top = int(on[nodes].sum()) - 1
    n_el = int(np.sum(np.asarray(sm.part) == wall))
    assert n_el % n_top == 0  # a grid: whole rows
    return n_el // n_top


def test_walls_are_refined_on_every_mesh_of_a_sequence(boxes):
    # a sequence of ratio sqrt(2): every mesh resolves the wall height H at its own size
    # (rows >= H / h), the rows never drop, and the finest mesh has more rows than the coarsest
    st = boxes.structure
    height = 0.06
    walls = np.flatnonzero(st.kind == PART_WALL)[:6]
    rows = []
    for k in range(5):
        h = 0.08 / np.sqrt(2.0) ** k
        sm = mesh_parts(st.mesh, mesh_size=h, element="quad")
        assert np.all(sm.structured[walls])
        r = [_wall_rows(st, sm, w) for w in walls]
        assert min(r) >= height / h - 1e-9
        rows.append(r)
    rows = np.array(rows)
    assert np.all(np.diff(rows, axis=0) >= 0)
    assert np.all(rows[-1] > rows[0])


def test_square_plate_is_a_structured_grid_of_squares():
    # a square of side a at mesh size h = a / n (n even): n x n squares of side h exactly
    from hexfem.fem.cases import square

    a, n = 2.0, 40
    sm = mesh_parts(square(a), mesh_size=a / n)
    assert sm.structured.tolist() == [True]
    assert sm.n_elements == n * n and sm.n_nodes == (n + 1) ** 2
    x = np.asarray(sm.nodes)[np.asarray(sm.elements)]
    side = np.linalg.norm(np.roll(x, -1, axis=1) - x, axis=2)
    np.testing.assert_allclose(side, a / n, rtol=1e-9)
    diag = np.linalg.norm(x[:, 2] - x[:, 0], axis=1)
    np.testing.assert_allclose(diag, np.sqrt(2) * a / n, rtol=1e-9)  # squares, not rhombi
    # counter-clockwise seen from the part normal (+z)
    c = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    assert np.all(c[:, 2] > 0)


def test_bow_tie_faces_are_refused_by_name():
    # a wall whose node axes cross within its height is a bow-tie: gmsh leaves it (and other
    # faces) without elements instead of saying so; mesh_parts must refuse it naming the face
    from hexfem.errors import InputError
    from hexfem.net.polymesh import PolyMesh

    v = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [3, 0, 0], [2, 0, 0], [3, 1, 0], [2, 1, 0]])
    ok = PolyMesh.from_faces(v[:4], [[0, 1, 2, 3]])
    assert mesh_parts(ok, mesh_size=0.25).n_elements == 16
    mesh = PolyMesh.from_faces(v, [[0, 1, 2, 3], [4, 5, 6, 7]])  # face 1: (3,0) (2,0) (3,1) (2,1) crosses itself
    with pytest.raises(InputError, match=r"self-intersect.*faces 1\)"):
        mesh_parts(mesh, mesh_size=0.25)


def test_structured_quads_rules():
    # non-convex, non-quad and refined faces stay unstructured; a free side takes its
    # opposite's count only when uniform and about as long
    from hexfem.fem.patches import structured_quads
    from hexfem.net.polymesh import PolyMesh

    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],  # unit square
                  [2, 0, 0], [3, 0, 0], [2.2, 0.2, 0], [2, 1, 0],  # a dart (reflex corner at 6)
                  [4, 0, 0], [5, 0, 0], [4.5, 1, 0]], float)  # a triangle
    mesh = PolyMesh.from_faces(v, [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10]])
    counts = np.full(mesh.n_edges, 4)
    e = {tuple(sorted(p)): k for k, p in enumerate(mesh.edges.tolist())}
    counts[e[(2, 3)]] = 6  # the square's top side differs from its bottom: both free, one is matched
    s, c = structured_quads(mesh, counts, np.ones(mesh.n_edges, bool))
    assert s.tolist() == [True, False, False]
    assert c[e[(0, 1)]] == c[e[(2, 3)]]
    s, _ = structured_quads(mesh, counts, np.ones(mesh.n_edges, bool), refined=np.array([True, False, False]))
    assert not s[0]
    graded = np.ones(mesh.n_edges, bool)
    graded[e[(2, 3)]] = False  # a graded side is never recounted
    graded[e[(0, 1)]] = False
    s, _ = structured_quads(mesh, counts, graded)
    assert not s[0]


@pytest.mark.parametrize("structured", [True, False], ids=["congruent", "distinct"])
def test_shell_assembly_equals_an_element_by_element_sum(structured):
    # the global stiffness equals the plain sum of every element's own rotated matrix
    # T^T K T (scipy COO: duplicates summed), whether congruent elements of a structured grid share
    # one matrix or every element forms its own (a tilted square, so the frames rotate)
    import scipy.sparse as sp

    from hexfem.fem.problem import Structure
    from hexfem.fem.shell import mitc4_stiffness, shell_operator
    from hexfem.net.polymesh import PolyMesh

    c, s_ = np.cos(0.3), np.sin(0.3)
    v = np.array([[0, 0, 0], [1, 0, 0], [1, c, s_], [0, c, s_]], float)
    mesh = PolyMesh.from_faces(v, [[0, 1, 2, 3]])
    st = Structure.panels(mesh, thickness=0.01, material=PLY)
    sm = mesh_parts(mesh, mesh_size=1 / 12, structured=structured)
    op = shell_operator(st, sm)
    if structured:
        assert op.element_matrices_formed <= 8 < sm.n_elements  # one per congruent class
    else:
        assert op.element_matrices_formed == sm.n_elements
    K, _ = mitc4_stiffness(op.xl, E=PLY.E, nu=PLY.nu, thickness=0.01)
    T = np.zeros(K.shape)  # diag(R, ..., R) over the 8 translation / rotation triples
    for b in range(8):
        T[:, 3 * b : 3 * b + 3, 3 * b : 3 * b + 3] = op.R
    Kg = np.swapaxes(T, 1, 2) @ K @ T
    dofs = (6 * np.asarray(sm.elements)[:, :, None] + np.arange(6)).reshape(-1, 24)
    rows = np.repeat(dofs, 24, axis=1).ravel()
    cols = np.tile(dofs, (1, 24)).ravel()
    ref = sp.coo_matrix((Kg.ravel(), (rows, cols)), shape=op.K.shape).tocsr()
    # congruent: corners equal to 1e-9 of the element (gmsh's round-off is ~1e-11 of it)
    assert abs(op.K - ref).max() <= (1e-8 if structured else 1e-12) * abs(ref).max()
