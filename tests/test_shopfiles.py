"""Shop files: DXF, STL and STEP open again with their readers and hold the expected parts;
the bill matches volume x density; the ``hexfem fabricate`` command."""

from __future__ import annotations

import csv
import json
import warnings

import numpy as np
import pytest

from hexfem.errors import GeometryWarning
from hexfem.fabrication import fabricate
from hexfem.net.geometry import check_closed_surface
from hexfem.net.grid import hexagon_net
from hexfem.net.io import write_obj
from hexfem.fabrication.shopfiles import read_stl, write_shop_files
from nets import tangent_net

MM = 1000.0


@pytest.fixture(scope="module")
def shop(tmp_path_factory):
    d = tmp_path_factory.mktemp("shop")
    fab = fabricate(tangent_net(6)[0])
    out = write_shop_files(fab, d, step_holes=True)
    return fab, d, out


def test_files_listed(shop):
    fab, d, out = shop
    names = set(out["files"])
    for f in ("panels.dxf", "walls.dxf", "walls.obj", "assembly.step", "bom.json", "bom.csv", "parts.csv"):
        assert f in names and (d / f).stat().st_size > 0
    stls = sorted(n for n in names if n.startswith("joints/"))
    assert len(stls) == fab.parts.joints.count


def test_dxf_reopens_with_every_part_hole_and_label(shop):
    import ezdxf

    fab, d, _ = shop
    p = fab.parts
    # one wall ply per box side (face f, corner k -> k + 1): 2 per interior edge, 1 per boundary edge
    edge_id = {tuple(ed): i for i, ed in enumerate(p.walls.edges.tolist())}
    ply_labels = set()
    for f, face in enumerate(fab.mesh.faces):
        for k in range(len(face)):
            a, b = sorted((int(face[k]), int(face[(k + 1) % len(face)])))
            ply_labels.add(f"B{f}-S{k} W{edge_id[(a, b)]} v{a}-v{b}")
    n_plies = 2 * int((fab.mesh.edge_face_count == 2).sum()) + int((fab.mesh.edge_face_count == 1).sum())
    assert len(ply_labels) == n_plies == p.plies.count
    for name, part, labels in (
        ("panels.dxf", p.panels, {f"P{f}" for f in range(p.panels.count)}),
        ("walls.dxf", p.plies, ply_labels),
    ):
        doc = ezdxf.readfile(d / name)
        assert doc.header["$INSUNITS"] == 4
        msp = doc.modelspace()
        polys = msp.query('LWPOLYLINE[layer=="CUT"]')
        assert len(polys) == len(labels) and all(pl.closed for pl in polys)
        # each part's other face (a ply's inner face, a panel's top: bevels and mitres) beside its cut outline
        bevels = msp.query('LWPOLYLINE[layer=="BEVEL"]')
        assert len(bevels) == len(labels) and all(pl.closed for pl in bevels)
        circles = msp.query("CIRCLE")
        assert len(circles) == part.holes.count
        np.testing.assert_allclose(
            sorted(c.dxf.radius for c in circles), sorted(0.5 * part.holes.diameter * MM), rtol=1e-12
        )
        assert {t.dxf.text for t in msp.query("TEXT")} == labels
        # outline areas (shoelace in mm^2) are the parts' areas
        areas = []
        for pl in polys:
            xy = np.array([(x, y) for x, y, *_ in pl.get_points()])
            areas.append(0.5 * abs(np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1])))
        np.testing.assert_allclose(sorted(areas), sorted(part.area * MM**2), rtol=1e-9)
        # every hole lies inside some outline
        for c in circles:
            x, y = c.dxf.center.x, c.dxf.center.y
            assert any(_inside(x, y, np.array([(a, b) for a, b, *_ in pl.get_points()])) for pl in polys)


def _inside(x, y, poly):
    a, b = poly, np.roll(poly, -1, axis=0)
    cross = ((a[:, 1] > y) != (b[:, 1] > y)) & (x < a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1] + 1e-300))
    return bool(cross.sum() % 2)


def test_walls_obj_holds_every_wall_in_place(shop):
    # read back with meshio (an independent reader): one planar quad per wall, its top edge on
    # the net's edge, its bottom corners h below along the node axes, the quads at a vertex
    # meeting in one bottom point (exact axes: walls planar and on the axes)
    import meshio

    fab, d, _ = shop
    m = meshio.read(d / "walls.obj")
    quads = m.cells_dict["quad"]
    mesh, h = fab.mesh, fab.parts.walls.height
    assert quads.shape == (mesh.n_edges, 4)
    pts = m.points[quads]  # (E, 4, 3)
    c = pts - pts.mean(axis=1, keepdims=True)
    assert max(np.linalg.svd(q, compute_uv=False)[-1] for q in c) < 1e-9
    v = mesh.vertices[mesh.edges]
    np.testing.assert_allclose(pts[:, :2], v, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pts[:, 3] - pts[:, 0], axis=1), h, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pts[:, 2] - pts[:, 1], axis=1), h, rtol=1e-12)
    bottom = {}
    for e, (a, b) in enumerate(mesh.edges):
        for vid, p in ((a, pts[e, 3]), (b, pts[e, 2])):
            bottom.setdefault(int(vid), []).append(p)
    spread = max(np.ptp(np.array(ps), axis=0).max() for ps in bottom.values())
    assert spread < 1e-12


def test_joint_stl_reopen_watertight_with_expected_volume(shop):
    import meshio

    fab, d, out = shop
    j = fab.parts.joints
    # the OCC solids (apertures cut exactly) have the analytic volume: cup - pi r^2 t per aperture
    np.testing.assert_allclose(out["joint_volumes_m3"], j.volume, rtol=1e-9)
    for i in range(j.count):
        path = d / "joints" / f"joint_v{int(j.vertex[i]):04d}.stl"
        m = meshio.read(path)  # an independent STL reader
        pts, tri = m.points, m.cells_dict["triangle"]
        chk = check_closed_surface(pts, tri)
        assert chk["closed"] and chk["oriented"] and chk["volume"] > 0, (i, chk)
        # polygonal circles (24 segments) remove a little less than the exact cylinders:
        # (24 / 2 pi) sin(2 pi / 24) = 0.98862 of each aperture's volume
        k = 24 / (2 * np.pi) * np.sin(2 * np.pi / 24)
        n_ap = int((j.bores.part == i).sum())  # the printed bores (the fitted screws)
        expect = j.solid_volume[i] - k * n_ap * np.pi * 0.002**2 * 0.005
        assert chk["volume"] / MM**3 == pytest.approx(expect, rel=1e-5)  # float32 STL
        assert out["joint_checks"][i]["watertight"]
        assert out["joint_checks"][i]["volume"] == pytest.approx(expect, rel=1e-9)
        p2, t2 = read_stl(path)
        assert t2.shape == tri.shape


def test_step_reopens_with_every_part(shop):
    from hexfem.gmsh_session import gmsh_session

    fab, d, _ = shop
    p = fab.parts
    with gmsh_session() as gmsh:
        tags = gmsh.model.occ.importShapes(str(d / "assembly.step"))
        gmsh.model.occ.synchronize()
        vols = [t for dim, t in tags if dim == 3]
        assert len(vols) == p.panels.count + p.plies.count + p.joints.count
        masses = np.array([gmsh.model.occ.getMass(3, v) for v in vols]) / MM**3
    # OpenCASCADE's volumes of the holed solids are the library's volumes net of holes
    # (cylinders perpendicular through flat parts: exactly pi r^2 t each)
    expect = np.concatenate([p.joints.volume, p.panels.volume, p.plies.volume])
    np.testing.assert_allclose(masses, expect, rtol=1e-7)


def test_bom_files_match_volume_times_density(shop):
    fab, d, _ = shop
    bom = json.loads((d / "bom.json").read_text())
    dens = {m["name"]: m["density_kg_m3"] for m in fab.options["materials"].values()}
    vols = {"panel": fab.parts.panels.volume.sum(), "wall": fab.parts.plies.volume.sum(),
            "joint": fab.parts.joints.volume.sum()}
    for row in bom["parts"]:
        assert row["mass_kg"] == pytest.approx(vols[row["part"]] * dens[row["material"]], rel=1e-12)
    rows = list(csv.DictReader((d / "bom.csv").open()))
    parts = {r["name"]: r for r in rows if r["group"] == "part"}
    for row in bom["parts"]:
        assert float(parts[row["part"]]["mass_kg"]) == pytest.approx(row["mass_kg"], rel=1e-12)
    total = [r for r in rows if r["group"] == "total"][0]
    assert float(total["mass_kg"]) == pytest.approx(bom["total_mass_kg"], rel=1e-12)
    per_part = list(csv.DictReader((d / "parts.csv").open()))
    assert len(per_part) == fab.parts.panels.count + fab.parts.plies.count + fab.parts.joints.count
    assert sum(float(r["mass_kg"]) for r in per_part) == pytest.approx(bom["total_mass_kg"], rel=1e-9)


# ------------------------------------------------------------------------------ command
def _cli(argv):
    from pipeline.cli import main

    return main(argv)


def test_cli_fabricate_writes_summary(tmp_path):
    mesh, _ = tangent_net(6)
    obj = tmp_path / "net.obj"
    write_obj(obj, mesh)
    out = tmp_path / "fab"
    assert _cli(["fabricate", str(obj), "-o", str(out), "-q", "--wall-height", "0.08", "--edev-limit", "0.02"]) == 0
    s = json.loads((out / "fabrication.json").read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)  # the CLI logs the same warnings
        ref = fabricate(mesh, wall_height=0.08, edev_limit=0.02)
    assert s["e_dev_max_m"] == pytest.approx(ref.e_dev_max, rel=1e-12)
    assert len(s["e_dev_m"]) == mesh.n_vertices
    np.testing.assert_allclose(s["e_dev_m"], ref.e_dev, rtol=1e-12)
    assert s["edev_pass"] is True and s["wall_planarity_max_m"] == pytest.approx(ref.parts.walls.planarity.max())
    assert s["counts"]["joints"] == mesh.n_vertices and s["joint_stl_watertight"] is True
    assert s["total_mass_kg"] > 0
    for f in s["files"]:
        assert (out / f).is_file()
    assert not list(tmp_path.glob(".fab*"))  # no temporary directory left behind
    # the exact axes: the walls meet their joints; the keys per vertex in input order
    assert s["axes"] == "offset" and s["axis_gap_pass"] is True and s["axis_gap_max_m"] < 1e-9
    assert len(s["axis_gap_m"]) == mesh.n_vertices and s["wall_planarity_max_m"] < 1e-9
    assert s["axes_summary"]["boundary_solve"]["converged"] is True


def test_cli_paper_axes_and_the_fabrication_check_exit(tmp_path):
    # --axes average: the paper's construction, whose twisted walls miss the joint axes by
    # more than a tight limit (exit 3 with --edev-fail-exit); the offset axes pass it
    mesh, _ = tangent_net(6)
    obj = tmp_path / "net.obj"
    write_obj(obj, mesh)
    args = ["fabricate", str(obj), "-q", "--no-step", "--no-stl", "--edev-fail-exit", "--edev-limit", "0.0005"]
    assert _cli([*args, "-o", str(tmp_path / "avg"), "--axes", "average"]) == 3
    s = json.loads((tmp_path / "avg" / "fabrication.json").read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GeometryWarning)
        ref = fabricate(mesh, axes="average", edev_limit=0.0005)
    assert s["axes"] == "average" and s["axis_gap_pass"] is False
    np.testing.assert_allclose(s["axis_gap_m"], ref.axis_gap, rtol=1e-12)
    assert s["axis_gap_max_m"] > 0.0005 and s["wall_planarity_max_m"] > 1e-4
    assert _cli([*args, "-o", str(tmp_path / "off")]) == 0
    s2 = json.loads((tmp_path / "off" / "fabrication.json").read_text())
    assert s2["axis_gap_pass"] is True and s2["e_dev_max_m"] == s["e_dev_max_m"]


def test_cli_bad_input(tmp_path, capsys):
    net = hexagon_net(6)
    v = net.mesh.vertices.copy()
    corner = int(np.flatnonzero(net.mesh.vertex_valence == 2)[0])
    (face,) = [f for f, fa in enumerate(net.mesh.faces) if corner in fa]
    v[corner, 2] += 0.05
    obj = tmp_path / "bent.obj"
    write_obj(obj, net.mesh.with_vertices(v))
    out = tmp_path / "fab"
    assert _cli(["fabricate", str(obj), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"face {face} " in err[0] and "planar" in err[0]
    assert not out.exists()
    with pytest.raises(SystemExit) as e:
        _cli(["fabricate", str(obj), "-o", str(out), "--panel-thickness", "0"])
    assert e.value.code == 2
    assert "--panel-thickness" in capsys.readouterr().err
    flat = tmp_path / "flat.obj"
    write_obj(flat, net.mesh)
    assert _cli(["fabricate", str(flat), "-o", str(out), "-q", "--joint-thickness", "0.5"]) == 2
    assert "joint_thickness" in capsys.readouterr().err
