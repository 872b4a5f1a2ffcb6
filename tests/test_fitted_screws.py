"""The joints' printed bores, the bill and the shop files agree on the screws actually fitted:
an aperture whose pilot hole is left out (it clashes with another hole of its ply) is not
printed, billed or checked, and is reported."""

from __future__ import annotations

import csv
import json
import warnings

import numpy as np
import pytest

from hexfem.errors import GeometryWarning
from hexfem.fabrication import fabricate
from hexfem.fabrication import stl as stl_module
from hexfem.fabrication.shopfiles import read_stl, write_shop_files
from hexfem.net.grid import hexagon_net


def _bores_of_closed_surface(points, triangles) -> int:
    """Through-bores b of a closed, connected triangle surface from its Euler characteristic.

    The joint cup without apertures is a thick shell: one closed surface of genus 0 (a
    sphere, chi = 2). Every through-bore adds a handle, so a closed orientable surface with b
    bores has genus b and chi = V - E + F = 2 - 2b: b = (2 - chi) / 2."""
    t = np.asarray(triangles, np.int64)
    edges = np.unique(np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1), axis=0)
    used = np.unique(t)
    chi = used.size - len(edges) + len(t)
    assert (2 - chi) % 2 == 0, chi
    return (2 - chi) // 2


def _pilot_points_on_flat_walls(mesh, joints):
    """Where each aperture's screw meets the wall plane of its joint's edges, on a flat net
    (z = 0, vertical node axes): the walls are the vertical planes through the edges, the
    screw enters the nearest one ahead of it whose edge ends at the joint's vertex.

    Returns (edge, point) per aperture."""
    h = joints.holes
    v = mesh.vertices
    edge = np.full(h.count, -1)
    point = np.full((h.count, 3), np.nan)
    for i in range(h.count):
        vtx = int(joints.vertex[h.part[i]])
        best = np.inf
        for e, (a, b) in enumerate(mesh.edges):
            if vtx not in (a, b):
                continue
            t = v[b] - v[a]
            n = np.array([-t[1], t[0], 0.0]) / np.linalg.norm(t[:2])  # horizontal normal of the vertical plane
            den = h.axis[i] @ n
            if abs(den) < 1e-12:
                continue
            s = ((v[a] - h.center[i]) @ n) / den
            p = h.center[i] + s * h.axis[i]
            along = (p - v[a]) @ t / (t @ t)
            if 0 < s < best and 0 <= along <= 1:
                best, edge[i], point[i] = s, e, p
    return edge, point


@pytest.fixture(scope="module")
def hexagon(tmp_path_factory):
    """One flat hexagon (every edge on the boundary: one wall ply each), two screws per wall,
    one bolt per edge: at every joint two screws enter the same ply about 1 cm apart."""
    net = hexagon_net(3, side=1.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fab = fabricate(net.mesh, holes_per_edge=1, screws_per_wall=2)
    d = tmp_path_factory.mktemp("fitted")
    out = write_shop_files(fab, d, step=False, dxf=False, obj=False)
    return net.mesh, fab, d, out, caught


def test_a_pilot_clash_leaves_one_aperture_per_joint_unprinted_and_unbilled(hexagon):
    mesh, fab, d, out, caught = hexagon
    jo = fab.parts.joints
    dia = float(fab.options["screw_diameter"])
    # the clash, derived: two pilots in one ply clash when their edge-to-edge gap is below a
    # diameter (the drill rule: centres closer than 2 d); on this net each boundary edge has its
    # one ply, so pilots on one edge share it. The bolt sits at the edge's middle, 0.1 m and more
    # from every pilot (the joints reach proportion 0.2 of the 1/3 m edges), so it clashes with none.
    edge, point = _pilot_points_on_flat_walls(mesh, jo)
    assert np.all(edge >= 0)
    mid = 0.5 * (mesh.vertices[mesh.edges[:, 0]] + mesh.vertices[mesh.edges[:, 1]])
    assert np.min(np.linalg.norm(point[:, :2] - mid[edge, :2], axis=1)) > 0.1
    pairs = [(a, b) for a in range(jo.holes.count) for b in range(a + 1, jo.holes.count)
             if edge[a] == edge[b] and np.linalg.norm(point[a] - point[b]) < 2 * dia]
    # each joint: exactly one clashing pair, between its own two screws, and the pairs disjoint,
    # so the rule drops exactly one pilot of each: one aperture per joint reaches no pilot
    owners = sorted(int(jo.holes.part[a]) for a, b in pairs)
    assert owners == list(range(jo.count))
    assert all(jo.holes.part[a] == jo.holes.part[b] for a, b in pairs)
    assert len({i for p in pairs for i in p}) == 2 * len(pairs)
    expected = np.bincount(jo.holes.part, minlength=jo.count) - 1  # apertures placed, less the clash
    assert np.all(expected >= 1)
    # the printed joints: each STL a closed surface with exactly one bore fewer than its apertures
    for j in range(jo.count):
        pts, tri = read_stl(d / "joints" / f"joint_v{int(jo.vertex[j]):04d}.stl")
        assert out["joint_checks"][j]["watertight"]
        assert _bores_of_closed_surface(pts, tri) == expected[j], j
    # the unfitted aperture of each joint is one of its clashing pair
    unfitted = np.flatnonzero(~jo.fitted)
    assert unfitted.size == len(pairs) and all(jo.fitted[a] != jo.fitted[b] for a, b in pairs)
    # the bill, parts.csv and the summary count the fitted screws
    bom = json.loads((d / "bom.json").read_text())
    assert bom["hardware"]["screws"] == int(expected.sum())
    rows = [r for r in csv.DictReader((d / "parts.csv").open()) if r["part"] == "joint"]
    assert [int(r["holes"]) for r in rows] == expected.tolist()
    s = fab.summary()
    assert s["counts"]["joint_screws_fitted"] == int(expected.sum())
    assert s["counts"]["joint_apertures_unfitted"] == jo.count
    where = s["unfitted_apertures"]
    assert sorted(u["joint"] for u in where) == list(range(jo.count))
    for u, i in zip(where, unfitted):
        assert u["vertex"] == int(jo.vertex[jo.holes.part[i]])
        np.testing.assert_allclose(u["center_m"], jo.holes.center[i])
    # warned about once
    msgs = [str(w.message) for w in caught if issubclass(w.category, GeometryWarning)
            and "reach no pilot hole" in str(w.message)]
    assert len(msgs) == 1 and msgs[0].startswith(f"{jo.count} of {jo.holes.count} joint screw apertures")


def test_joint_volume_is_net_of_the_printed_bores_only(hexagon):
    """Each bore removes pi r^2 * (its plate crossing) from the cup; the unfitted ones remove nothing."""
    _, fab, _, _, _ = hexagon
    jo = fab.parts.joints
    h = jo.holes
    removed = np.pi * (0.5 * h.diameter) ** 2 * h.depth * jo.fitted
    np.testing.assert_allclose(jo.volume, jo.solid_volume - np.bincount(h.part, weights=removed,
                                                                        minlength=jo.count), rtol=1e-12)
    assert np.all(jo.volume > jo.solid_volume - np.bincount(h.part, weights=np.pi * (0.5 * h.diameter) ** 2 * h.depth,
                                                            minlength=jo.count))


def test_shop_files_build_each_joint_print_mesh_once(hexagon, tmp_path, monkeypatch):
    _, fab, _, _, _ = hexagon
    calls = []
    original = stl_module.joint_print_mesh

    def counted(f, j, **kw):
        calls.append(j)
        return original(f, j, **kw)

    monkeypatch.setattr(stl_module, "joint_print_mesh", counted)
    out = write_shop_files(fab, tmp_path, step=False, dxf=False, obj=False, bom=False)
    assert sorted(calls) == list(range(fab.parts.joints.count))  # for the STL files and the 3dm together
    assert "assembly.3dm" in out["files"] and len([f for f in out["files"] if f.startswith("joints/")]) == len(calls)
