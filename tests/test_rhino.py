"""assembly.3dm re-read with rhino3dm, and the part meshes it is made of."""

from __future__ import annotations

import numpy as np
import pytest
import rhino3dm as r3

from hexfem.errors import InputError
from hexfem.fabrication import fabricate
from hexfem.fabrication.partmesh import part_meshes
from hexfem.fabrication.rhino import LAYERS, NOT_ANALYSED, write_rhino
from hexfem.net.geometry import check_closed_surface, triangulate_polygon
from hexfem.net.io import write_obj
from hexfem.net.selection import select_vertices
from nets import tangent_net


@pytest.fixture(scope="module")
def fab():
    return fabricate(tangent_net(6)[0])


def _signed_areas(uv, tri):
    a, b, c = uv[tri[:, 0]], uv[tri[:, 1]], uv[tri[:, 2]]
    return 0.5 * ((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])


@pytest.mark.parametrize("seed", range(5))
def test_ear_clipping_tiles_non_convex_polygons(seed):
    """Star-shaped polygons (every other corner pulled in): k - 2 triangles of the polygon's
    orientation that add up to its area."""
    rng = np.random.default_rng(seed)
    k = int(rng.integers(5, 13))
    t = np.sort(rng.uniform(0, 2 * np.pi, k))
    r = np.where(np.arange(k) % 2, 0.3, 1.0) * rng.uniform(0.8, 1.2, k)
    uv = np.column_stack([r * np.cos(t), r * np.sin(t)])
    area = 0.5 * np.sum(uv[:, 0] * np.roll(uv[:, 1], -1) - np.roll(uv[:, 0], -1) * uv[:, 1])
    for poly, sign in ((uv, 1.0), (uv[::-1], -1.0)):
        tri = triangulate_polygon(poly)
        a = _signed_areas(poly, tri)
        assert len(tri) == k - 2 and np.all(sign * a > 0)
        assert a.sum() == pytest.approx(sign * area, rel=1e-12)


def _area2d(uv):
    return 0.5 * abs(np.sum(uv[:, 0] * np.roll(uv[:, 1], -1) - np.roll(uv[:, 0], -1) * uv[:, 1]))


def test_part_meshes_are_closed_outward_and_hold_the_parts_volumes(fab):
    p = fab.parts
    meshes = part_meshes(fab)
    # a ply is a prismatoid between its parallel outer and inner faces: V = t/6 (A_o + A_i + 4 A_mid)
    # with the mid-depth section through the midpoints of its straight lateral edges
    def area(pts):
        return 0.5 * np.linalg.norm(np.cross(pts[:, 2] - pts[:, 0], pts[:, 3] - pts[:, 1]), axis=1)

    pl = p.plies
    ply_volume = pl.thickness / 6 * (area(pl.outer) + area(pl.inner) + 4 * area(0.5 * (pl.outer + pl.inner)))
    pan = p.panels
    panel_volume = np.array([
        pan.thickness / 6 * (_area2d(pan.uv[s]) + _area2d(pan.top_uv[s]) + 4 * _area2d(0.5 * (pan.uv[s] + pan.top_uv[s])))
        for s in (slice(pan.offsets[f], pan.offsets[f + 1]) for f in range(pan.count))])
    volume = {"panel": panel_volume, "wall": ply_volume, "joint": p.joints.solid_volume}
    for kind, pm in meshes.items():
        assert pm.count == {"panel": p.panels.count, "wall": fab.mesh.face_sizes.sum(), "joint": p.joints.count}[kind]
        for i in range(pm.count):
            check = check_closed_surface(*pm.mesh(i))
            assert check["watertight"], (kind, i, check)
            assert check["volume"] == pytest.approx(volume[kind][i], rel=1e-9), (kind, i)
    for j in range(p.joints.count):  # the print meshes, with their apertures
        assert check_closed_surface(*part_meshes(fab, joint_apertures=True)["joint"].mesh(j))["watertight"]


def _by_layer(model) -> dict[str, list]:
    names = {layer.Index: layer.Name for layer in model.Layers}
    out: dict[str, list] = {name: [] for name in names.values()}
    for obj in model.Objects:
        out[names[obj.Attributes.LayerIndex]].append(obj)
    return out


def _text(obj) -> dict[str, str]:
    return dict(obj.Attributes.GetUserStrings())


def _vertices(mesh) -> np.ndarray:
    return np.array([[q.X, q.Y, q.Z] for q in mesh.Vertices.ToPoint3dArray()])


def test_3dm_reread_has_every_part_on_its_layer_with_user_text(fab, tmp_path):
    p = fab.parts
    corners = select_vertices(fab.mesh, "corners")
    util = np.linspace(0.1, 0.9, p.panels.count)
    wall_util = np.linspace(0.05, 0.5, p.walls.count)
    info = write_rhino(fab, tmp_path / "assembly.3dm", supports={"corners:pinned": corners}, utilisation=util,
                       wall_utilisation=wall_util)
    model = r3.File3dm.Read(str(tmp_path / "assembly.3dm"))
    assert model is not None and model.Settings.ModelUnitSystem == r3.UnitSystem.Meters
    assert model.ArchiveVersion == 70 and model.Settings.ModelAbsoluteTolerance == 1e-4
    layers = _by_layer(model)
    assert list(layers) == list(LAYERS)
    counts = {"panels": p.panels.count, "walls": int(fab.mesh.face_sizes.sum()), "joints": p.joints.count,
              "supports": corners.size, "node axes": fab.mesh.n_vertices}
    assert {k: len(v) for k, v in layers.items()} == counts == info["objects"]

    meshes = part_meshes(fab, joint_apertures=True)
    e_dev = fab.e_dev
    for f, obj in enumerate(layers["panels"]):
        text = _text(obj)
        assert text["id"] == obj.Attributes.Name == f"P{f}" and text["kind"] == "panel" and text["index"] == str(f)
        s = slice(p.panels.offsets[f], p.panels.offsets[f + 1])
        # the panel's vertices are the input panel's corners, bit for bit (double precision)
        assert np.array_equal(_vertices(obj.Geometry), np.vstack([p.panels.bottom[s], p.panels.top[s]]))
        assert len(obj.Geometry.Faces) == len(meshes["panel"].mesh(f)[1])
        assert float(text["thickness_m"]) == p.panels.thickness and text["material"] == "plywood"
        corners_f = fab.mesh.face_indices[s]
        assert float(text["e_dev_m"]) == pytest.approx(e_dev[corners_f].max(), rel=1e-8)
        assert float(text["utilisation"]) == pytest.approx(util[f], rel=1e-8)
        assert float(text["planarity_m"]) == pytest.approx(fab.face_planarity[f], rel=1e-8, abs=1e-15)
    # one wall ply per box side, in face-corner order: box f's side k runs from corner k to k + 1
    edge_id = {tuple(ed): i for i, ed in enumerate(p.walls.edges.tolist())}
    sides = [(f, k, edge_id[tuple(sorted((int(face[k]), int(face[(k + 1) % len(face)]))))])
             for f, face in enumerate(fab.mesh.faces) for k in range(len(face))]
    for m, obj in enumerate(layers["walls"]):
        text = _text(obj)
        f, k, e = sides[m]
        a, b = p.walls.edges[e]
        assert text["id"] == f"B{f}-S{k} W{e} v{a}-v{b}" and text["kind"] == "wall" and text["vertices"] == f"{a},{b}"
        assert (text["box"], text["side"], text["edge"], text["index"]) == (str(f), str(k), str(e), str(m))
        assert np.array_equal(_vertices(obj.Geometry), meshes["wall"].mesh(m)[0])
        ends = [float(x) for x in text["e_dev_ends_m"].split(",")]
        assert ends == pytest.approx(fab.e_dev_edge[e], rel=1e-8)
        assert float(text["utilisation"]) == pytest.approx(wall_util[e], rel=1e-8)
        assert float(text["thickness_m"]) == p.walls.thickness
    for j, obj in enumerate(layers["joints"]):
        text = _text(obj)
        v = p.joints.vertex[j]
        assert text["id"] == f"J v{v}" and text["vertex"] == str(v) and text["material"] == "petg"
        assert np.array_equal(_vertices(obj.Geometry), meshes["joint"].mesh(j)[0])
        assert float(text["e_dev_m"]) == pytest.approx(e_dev[v], rel=1e-8)
    for obj, v in zip(layers["supports"], corners):
        text = _text(obj)
        q = obj.Geometry.Location
        assert text["kind"] == "support" and text["support"] == "corners:pinned" and text["vertex"] == str(v)
        assert np.array_equal([q.X, q.Y, q.Z], fab.mesh.vertices[v])
    # each axis runs from its vertex to where the walls' lower corners at that vertex sit
    # (corners v_i, v_j, v_j - h a_j, v_i - h a_i of every wall of edge (i, j))
    bottom = {}
    for (i, j), c in zip(p.walls.edges, p.walls.corners):
        bottom.setdefault(int(i), c[3])
        bottom.setdefault(int(j), c[2])
    for v, obj in enumerate(layers["node axes"]):
        line = obj.Geometry.Line
        a = np.array([line.From.X, line.From.Y, line.From.Z])
        b = np.array([line.To.X, line.To.Y, line.To.Z])
        assert _text(obj)["vertex"] == str(v)
        assert np.allclose(a, fab.mesh.vertices[v], atol=1e-12)
        assert np.allclose(b, bottom[v], atol=1e-12)


def test_without_analysis_the_panels_say_not_analysed(fab, tmp_path):
    write_rhino(fab, tmp_path / "a.3dm")
    layers = _by_layer(r3.File3dm.Read(str(tmp_path / "a.3dm")))
    assert {_text(o)["utilisation"] for o in layers["panels"]} == {NOT_ANALYSED}
    assert {_text(o)["utilisation"] for o in layers["walls"]} == {NOT_ANALYSED}  # panels-only analyses
    assert {_text(o)["utilisation"] for o in layers["joints"]} == {NOT_ANALYSED}
    assert layers["supports"] == []
    with pytest.raises(InputError, match=r"wall_utilisation must have one value per wall plane \(%d\)" % fab.parts.walls.count):
        write_rhino(fab, tmp_path / "b.3dm", wall_utilisation=np.ones(fab.parts.walls.count + 1))


def test_cli_fabricate_writes_the_3dm_with_its_supports(tmp_path):
    from pipeline.cli import main

    mesh, _ = tangent_net(6)
    obj = tmp_path / "net.obj"
    write_obj(obj, mesh)
    assert main(["fabricate", str(obj), "-o", str(tmp_path / "fab"), "-q", "--supports", "boundary",
                 "--no-step", "--no-stl"]) == 0
    layers = _by_layer(r3.File3dm.Read(str(tmp_path / "fab" / "assembly.3dm")))
    assert len(layers["supports"]) == mesh.boundary_vertices.size
    assert main(["fabricate", str(obj), "-o", str(tmp_path / "no3dm"), "-q", "--no-3dm", "--no-step", "--no-stl"]) == 0
    assert not (tmp_path / "no3dm" / "assembly.3dm").exists()
