"""viewer.html: its geometry and fields, and the page in a real browser (headless Chromium).

The browser tests fail (they do not skip) without Chromium: `.ci/run` installs it.
"""

from __future__ import annotations

import base64
import io
import json
import re

import numpy as np
import pytest

import hexfem as hx
from hexfem.errors import InputError
from hexfem.net.geometry import check_closed_surface
from hexfem.report.viewer import FIELD_KEYS, surface_triangles, write_viewer

from browser import MISSING, Browser, find_chromium

WIDTH, HEIGHT = 1000, 700


@pytest.fixture(scope="module")
def design():
    """A small form-found, planarized, fabricated and analysed net (4 panels, 18 joints)."""
    net = hx.hexagon_net(6, side=3.0)
    corners = np.unique(net.corner_vertices)
    form = hx.form_find(net.mesh, supports=corners, rise=0.75)
    flat = hx.planarize(form.mesh, fixed=corners)
    fab = hx.fabricate(flat.mesh, wall_height=0.1)
    structure = hx.Structure.panels(flat.mesh, thickness=0.012, material=hx.get_material("plywood"))
    support = hx.parse_support(flat.mesh, "corner-edges:clamped", corners=net.corner_vertices)
    an = hx.analyze(structure, [support], hx.Loads(), mesh_size=0.15)
    return fab, an.result


@pytest.fixture(scope="module")
def viewer(design, tmp_path_factory):
    fab, res = design
    supported = np.abs(res.reactions).sum(axis=1) > 0
    load = np.concatenate([res.points.mean(axis=0), res.applied])[None, :]
    path = tmp_path_factory.mktemp("viewer") / "viewer.html"
    info = write_viewer(path, fabrication=fab, result=res, supports=res.points[supported], loads=load,
                        title="small: 3D view")
    return path, info


def _data(path) -> dict:
    html = path.read_text(encoding="utf-8")
    blob = re.search(r'<script type="application/json" id="hexfem-data">(.*?)</script>', html, re.S).group(1)
    return json.loads(blob)


def _array(data: dict, name: str) -> np.ndarray:
    spec = data["arrays"][name]
    return np.frombuffer(base64.b64decode(spec["b64"]), dtype="<" + spec["dtype"])


def _trace(data: dict, name: str) -> int:
    return next(i for i, t in enumerate(data["traces"]) if t["name"].startswith(name))


# ---------------------------------------------------------------------- without a browser
def test_surface_of_shells_is_their_quads_split_in_two():
    pts = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0], [3, 0, 0], [3, 1, 0]], float)
    tri = surface_triangles({"quad": np.array([[0, 1, 2, 3]]), "triangle": np.array([[1, 4, 5]])})
    area = 0.5 * np.linalg.norm(np.cross(pts[tri[:, 1]] - pts[tri[:, 0]], pts[tri[:, 2]] - pts[tri[:, 0]]), axis=1)
    assert len(tri) == 3 and area.sum() == pytest.approx(2.5)


@pytest.mark.parametrize("kind", ["tetra", "tetra10", "wedge", "hexahedron"])
def test_surface_of_solids_is_their_closed_outward_boundary(kind):
    """A unit cube in cells of each kind: the boundary is closed, outward and holds volume 1."""
    c = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    if kind == "hexahedron":
        cells = np.array([[0, 1, 2, 3, 4, 5, 6, 7]])
    elif kind == "wedge":
        cells = np.array([[0, 1, 2, 4, 5, 6], [0, 2, 3, 4, 6, 7]])
    else:  # six positive tetrahedra around the diagonal 0-6
        cells = np.array([[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6]])
        if kind == "tetra10":  # midside nodes appended (unused by the surface)
            cells = np.hstack([cells, 8 + np.arange(6 * len(cells)).reshape(-1, 6)])
            c = np.vstack([c, np.zeros((6 * len(cells), 3))])
    tri = surface_triangles({kind: cells})
    check = check_closed_surface(c, tri)
    assert check["watertight"] and check["volume"] == pytest.approx(1.0)
    assert len(tri) == 12 and np.unique(tri).size == 8


def test_viewer_file_is_self_contained_with_every_field(viewer, design):
    path, info = viewer
    fab, res = design
    html = path.read_text(encoding="utf-8")
    assert "default-src 'none'" in html  # the page may request nothing
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)=", html, re.I)
    assert info["fields"] == list(FIELD_KEYS) and info["initial_field"] == "displacement"
    data = _data(path)
    # the analysed mesh's surface nodes and their displacement, as float32
    used = np.unique(surface_triangles(res.cells))
    fem = data["traces"][0]
    for i, c in enumerate("xyz"):
        assert np.array_equal(_array(data, fem[c]["$a"]), res.points[used, i].astype(np.float32))
        assert np.array_equal(_array(data, f"fem_u{c}"), res.displacement[used, i].astype(np.float32))
    # the fields in display units
    u = np.linalg.norm(res.displacement[used], axis=1) * 1e3
    assert np.allclose(_array(data, "fem_displacement"), u, rtol=1e-6)
    vm = np.maximum(res.point_data["von_mises_top_pa"], res.point_data["von_mises_bottom_pa"])[used] / 1e6
    assert np.allclose(_array(data, "fem_von_mises"), vm, rtol=1e-6)
    joint_e = _array(data, "joint_e_dev")
    assert joint_e.max() == pytest.approx(np.nanmax(fab.e_dev[fab.parts.joints.vertex]) * 1e3, rel=1e-6)
    # the default magnification draws the largest displacement as at most 5 % of the diagonal
    size = np.linalg.norm(np.ptp(np.vstack([res.points, fab.mesh.vertices]), axis=0))
    m = info["magnification"]
    assert 0.01 * size < m * res.max_displacement <= 0.05 * size * (1 + 1e-9)
    mantissa = m / 10.0 ** np.floor(np.log10(m))
    assert any(np.isclose(mantissa, k) for k in (1, 2, 5)) and data["magnification"] == m


def test_viewer_refuses_nothing_to_show_and_a_bad_magnification(design, tmp_path):
    fab, res = design
    with pytest.raises(InputError, match="needs a fabrication"):
        write_viewer(tmp_path / "v.html")
    with pytest.raises(InputError, match="magnification"):
        write_viewer(tmp_path / "v.html", result=res, magnification=-1.0)
    with pytest.raises(InputError, match="supports must be finite rows of 3"):
        write_viewer(tmp_path / "v.html", result=res, supports=np.zeros((2, 2)))
    with pytest.raises(InputError, match="loads must be finite rows of 6"):
        write_viewer(tmp_path / "v.html", result=res, loads=[[0, 0, 0, 0, 0, np.nan]])
    assert not (tmp_path / "v.html").exists()


def test_viewer_of_a_fabrication_or_an_analysis_alone(design, tmp_path):
    fab, res = design
    only_fab = write_viewer(tmp_path / "fab.html", fabrication=fab)
    assert only_fab["fields"] == ["parts", "e_dev", "panel_planarity", "wall_planarity"]
    assert only_fab["initial_field"] == "parts" and not _data(tmp_path / "fab.html")["deform"]
    only_fem = write_viewer(tmp_path / "fem.html", result=res)
    assert only_fem["fields"] == ["displacement", "von_mises", "utilisation"]
    assert [d["trace"] for d in _data(tmp_path / "fem.html")["deform"]] == [0]


# ---------------------------------------------------------------------- in a browser
@pytest.fixture(scope="module")
def browser():
    if find_chromium() is None:
        pytest.fail(MISSING)
    with Browser(width=WIDTH, height=HEIGHT, timeout=120) as b:
        yield b


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _drawn(img: np.ndarray) -> tuple[float, int]:
    """Share of non-white pixels below the page's control bar, and their distinct colours."""
    plot = img[140:]
    ink = np.any(plot < 240, axis=2)
    colours = np.unique(plot[ink][::5] // 16, axis=0)
    return float(ink.mean()), len(colours)


def test_the_browser_checks_see_requests_and_errors(browser, tmp_path):
    """The recording works: a page that asks the network and logs an error is caught."""
    page = tmp_path / "bad.html"
    page.write_text('<!DOCTYPE html><img src="https://cdn.plot.ly/nothing.png">'
                    '<script>console.error("boom")</script>')
    browser.open(page.as_uri())
    assert any(u.startswith("https://cdn.plot.ly/") for u in browser.requests())
    assert any("boom" in e for e in browser.console_errors())


def test_viewer_loads_in_chromium_without_network_or_errors(browser, viewer, design):
    path, _ = viewer
    fab, res = design
    browser.open(path.as_uri())
    browser.wait_for("window.hexfemViewer && window.hexfemViewer.ready")
    shot = _pixels(browser.screenshot())
    assert shot.shape[:2] == (HEIGHT, WIDTH)
    ink, colours = _drawn(shot)
    assert ink > 0.05 and colours > 20, (ink, colours)
    errors = browser.console_errors()
    assert not errors, errors
    requests = browser.requests()
    assert path.as_uri() in requests  # the record sees the page's own load
    assert all(u.startswith("file://") for u in requests), requests

    # every field through the page's own menu: its colours, colour bar and text change
    data = _data(path)
    last = shot
    for f in data["fields"]:
        browser.evaluate(f"""(() => {{ const s = document.getElementById("field");
            s.value = {json.dumps(f["key"])}; s.dispatchEvent(new Event("change"));
            return hexfemViewer.pending.then(() => new Promise(r =>
                requestAnimationFrame(() => requestAnimationFrame(() => r(true))))); }})()""")
        img = _pixels(browser.screenshot())
        ink, colours = _drawn(img)
        assert ink > 0.05 and colours > 10, (f["key"], ink, colours)
        assert np.any(img != last, axis=2).mean() > 0.005, f["key"]
        last = img
        state = browser.evaluate("""({info: document.getElementById("info").textContent,
            bar: hexfemViewer.gd.layout.coloraxis.colorbar.title.text,
            shown: hexfemViewer.gd.layout.coloraxis.showscale})""")
        assert state["info"] == f["info"] and state["shown"] == f["showscale"]
        if f["showscale"]:
            assert state["bar"] == f["colorbar_title"]
    errors = browser.console_errors()
    assert not errors, errors
    assert all(u.startswith("file://") for u in browser.requests())


def test_deformed_shape_is_the_stated_magnification_times_the_displacement(browser, viewer, design):
    path, info = viewer
    fab, res = design
    browser.open(path.as_uri())
    browser.wait_for("window.hexfemViewer && window.hexfemViewer.ready")
    data = _data(path)
    used = np.unique(surface_triangles(res.cells))
    base, disp = res.points[used].astype(np.float32), res.displacement[used].astype(np.float32)
    from scipy.spatial import cKDTree

    joints = fab.parts.joints
    jpts = np.vstack([joints.mesh(j)[0] for j in range(joints.count)])
    near = disp[cKDTree(res.points[used]).query(jpts)[1]]
    fem, joint = 0, _trace(data, "joints")
    size = float(np.linalg.norm(np.ptp(res.points, axis=0)))

    def shown(trace):
        return np.array(browser.evaluate(
            f"['x', 'y', 'z'].map(c => Array.from(hexfemViewer.gd.data[{trace}][c]))")).T

    def expect(points, u, m):
        return (points.astype(np.float32).astype(float) + m * u.astype(float)).astype(np.float32)

    m = info["magnification"]
    assert browser.evaluate("document.getElementById('deformed').checked")
    assert float(browser.evaluate("document.getElementById('mag').value")) == m
    assert np.abs(shown(fem) - expect(base, disp, m)).max() <= 1e-6 * size
    assert np.abs(shown(joint) - expect(jpts, near, m)).max() <= 1e-6 * size
    # a new magnification typed into the page
    browser.evaluate("""(() => { const i = document.getElementById("mag"); i.value = "1000";
        i.dispatchEvent(new Event("change")); return hexfemViewer.pending.then(() => true); })()""")
    assert np.abs(shown(fem) - expect(base, disp, 1000.0)).max() <= 1e-6 * size
    # and the undeformed shape
    browser.evaluate("""(() => { const b = document.getElementById("deformed"); b.click();
        return hexfemViewer.pending.then(() => true); })()""")
    assert np.abs(shown(fem) - base).max() <= 1e-6 * size
    assert not browser.console_errors()
