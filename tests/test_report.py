"""The report document read back as an engineer reads it: its order (summary, design, appendix),
the PDF's pages (no heading left at the foot of a page), units in every table, the masses
reconciled, the timings adding up to summary.json."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

SCENE = """
name = "doc"
description = "the report document test scene"
[grid]
n = 6
side = 3.0
[analysis]
mesh_size = 0.3
supports = ["corner-edges:clamped"]
tol = 0.1
buckling_modes = 1
[report]
image_size = [400, 300]
"""


def hexfem(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "pipeline", *args], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="module")
def doc(tmp_path_factory):
    root = tmp_path_factory.mktemp("doc")
    (root / "doc.toml").write_text(SCENE)
    out = root / "out"
    proc = hexfem("run", str(root / "doc.toml"), "-o", str(out))
    assert proc.returncode in (0, 1), proc.stderr
    return out, proc


class _Doc(HTMLParser):
    """Headings (tag, id, text) in document order, tables (caption, rows of (tag, text) cells),
    images, and in which part (summary / design / appendix) each of them is."""

    def __init__(self):
        super().__init__()
        self.headings, self.tables, self.images = [], [], []
        self.part, self._text, self._cell, self._caption = None, None, None, None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "div" and a.get("id", "").endswith("-part"):
            self.part = a["id"].removesuffix("-part")
        if tag in ("h1", "h2"):
            self._text = [tag, a.get("id", ""), ""]
        if tag == "p" and "caption" in (a.get("class") or "").split():
            self._caption = ""
        if tag == "table":
            self.tables.append({"caption": self._last_caption, "part": self.part, "rows": []})
        if tag == "tr":
            self.tables[-1]["rows"].append([])
        if tag in ("th", "td"):
            self._cell = [tag, ""]
        if tag == "img":
            self.images.append((self.part, a["src"]))

    _last_caption = ""

    def handle_endtag(self, tag):
        if tag in ("h1", "h2") and self._text:
            self.headings.append((self._text[0], self._text[1], self._text[2].strip(), self.part))
            self._text = None
        if tag == "p" and self._caption is not None:
            self._last_caption, self._caption = self._caption.strip(), None
        if tag in ("th", "td") and self._cell:
            self.tables[-1]["rows"][-1].append((self._cell[0], " ".join(self._cell[1].split())))
            self._cell = None
        if tag == "table":
            self._last_caption = ""

    def handle_data(self, data):
        for buf in (self._text, self._cell):
            if buf is not None:
                buf[-1] += data
        if self._caption is not None:
            self._caption += data


def parse(path: Path) -> _Doc:
    d = _Doc()
    d.feed(path.read_text())
    return d


def test_summary_first_design_next_verification_in_the_appendix(doc):
    out, _ = doc
    d = parse(out / "report.html")
    parts = [p for *_, p in d.headings]
    titles = [t for _, _, t, _ in d.headings]
    # the order of the parts: summary, design, appendix; each heading in one of them
    assert parts[:2] == [None, "summary"] and titles[1] == "Summary"
    seen = [p for i, p in enumerate(parts) if p and (i == 0 or parts[i - 1] != p)]
    assert seen == ["summary", "design", "appendix"]
    part_of = {t: p for _, _, t, p in d.headings}
    for t in ("Scene parameters", "Hexagon net", "Form finding", "Planarization", "Fabrication", "Masses",
              "Structural check (FEM)", "Reactions", "Buckling", "Walls: the panel boxes against the panels alone"):
        assert part_of[t] == "design", t
    for t in ("Accuracy: speed against error", "Timings", "Provenance"):
        assert part_of[t] == "appendix", t
    # the model comparison (not run here: analysis.compare_models) is verification material too
    from pipeline.reporting import APPENDIX_BUILDERS, _compare_section

    assert ("compare", _compare_section) in APPENDIX_BUILDERS
    assert titles[-1] == "Provenance"
    # the summary's three pictures: the structure, the deformed shape, the utilisation; shown
    # there and not again in the design part
    summary_imgs = [src for part, src in d.images if part == "summary"]
    assert summary_imgs == ["fig_structure.png", "fig_fem_displacement.png", "fig_fem_utilisation.png"]
    assert not set(summary_imgs) & {src for part, src in d.images if part != "summary"}
    # the view from below (where the walls are) in the design part
    assert ("design", "fig_fem_von_mises_below.png") in d.images


def _pdf_lines(path: Path) -> list[list[str]]:
    import pypdf

    return [[ln.strip() for ln in (page.extract_text() or "").splitlines() if ln.strip()]
            for page in pypdf.PdfReader(path).pages]


def test_pdf_keeps_headings_with_their_content(doc):
    out, _ = doc
    d = parse(out / "report.html")
    headings = {t for _, _, t, _ in d.headings} | {t["caption"] for t in d.tables if t["caption"]}
    pages = _pdf_lines(out / "report.pdf")
    assert len(pages) >= 4  # summary, design, appendix (each part starts a page)
    found = {ln for page in pages for ln in page} & headings
    # the check reads the headings back: most of them are lines of the extracted text
    # (long captions may wrap), so a heading at a page's foot would be seen
    assert len(found) >= 0.8 * len(headings), sorted(headings - found)
    for k, page in enumerate(pages[:-1]):
        assert page and page[-1] not in headings, f"page {k + 1} ends with the heading {page[-1]!r}"
    # the parts start pages of their own: the design and the appendix headings open a page
    firsts = [page[0] for page in pages if page]
    assert "Design" in firsts and "Appendix: verification" in firsts


def test_pdf_images_are_the_figures_stored_binary(doc):
    # every image of the PDF is Flate-compressed binary (no ASCII85 text layer: a fifth smaller)
    # and decodes to the pixels of one of the report's figures
    import pypdf
    from PIL import Image

    out, _ = doc
    figures = [np.asarray(Image.open(p).convert("RGB")) for p in sorted(out.glob("fig_*.png"))]
    reader = pypdf.PdfReader(out / "report.pdf")
    n = 0
    for page in reader.pages:
        for ref in (page["/Resources"].get("/XObject") or {}).values():
            obj = ref.get_object()
            if obj.get("/Subtype") == "/Image":
                assert "/ASCII85Decode" not in str(obj.get("/Filter"))
        for im in page.images:
            pixels = np.asarray(im.image.convert("RGB"))
            assert any(f.shape == pixels.shape and np.array_equal(f, pixels) for f in figures)
            n += 1
    assert n >= 3  # the summary's pictures at least


def test_pdf_writer_leaves_reportlab_as_it_found_it(tmp_path):
    from reportlab import rl_config

    from hexfem.report.document import ReportContent, write_report

    before = rl_config.useA85
    write_report(ReportContent(title="t", subtitle="s"), tmp_path)
    assert (tmp_path / "report.pdf").stat().st_size > 0 and rl_config.useA85 == before


_NUMBER = re.compile(r"[-+−]?\d[\d,]*(?:\.\d+)?(?:[eE][-+]?\d+)?")
_UNIT = re.compile(r"\[[^\]]+\]")


def _bare(cell: str) -> bool:
    """A cell of numbers only (no unit text beside them) that is not all integers (counts)."""
    nums = _NUMBER.findall(cell)
    rest = _NUMBER.sub("", cell)
    return bool(nums) and re.fullmatch(r"[\s/,;()±x×]*", rest) is not None and \
        any(re.search(r"[.eE]", n) for n in nums)


def unitless_cells(tables) -> list[str]:
    """Cells holding a non-integer number with no unit: neither in the cell, nor in its column's
    heading or its row's label (the first cell: '[unit]', '[-]' for ratios), nor in a 'unit'
    column."""
    bad = []
    for t in tables:
        rows = t["rows"]
        if not rows:
            continue
        header = [txt for tag, txt in rows[0]] if all(tag == "th" for tag, _ in rows[0]) and len(rows) > 1 \
            and not all(len(r) == 2 and r[0][0] == "th" and r[1][0] == "td" for r in rows) else None
        body = rows[1:] if header else rows
        unit_col = header.index("unit") if header and "unit" in header else None
        for r in body:
            for j, (tag, txt) in enumerate(r):
                if tag != "td" or not _bare(txt):
                    continue
                if header is not None:  # the unit in the column's heading, a unit column or the row's label
                    ok = bool(_UNIT.search(header[j])) or (unit_col is not None and r[unit_col][1] != "") \
                        or (j > 0 and bool(_UNIT.search(r[0][1])))
                else:  # a (label, value) row
                    ok = bool(_UNIT.search(r[0][1]))
                if not ok:
                    bad.append(f"{t['caption'] or '(table)'}: {header[j] if header else r[0][1]} = {txt}")
    return bad


def test_unitless_cells_are_found():
    # the rule itself: a bare decimal number needs a unit; counts, units in the cell, a unit in
    # the heading or a unit column pass
    tables = [{"caption": "c", "rows": [[("th", "a"), ("th", "b [mm]"), ("th", "unit")],
                                        [("td", "1.5"), ("td", "2.5"), ("td", "")],
                                        [("td", "12"), ("td", "3 m"), ("td", "m")],
                                        [("td", "mass [kg]"), ("td", "4.5"), ("td", "")]]},
              {"caption": "kv", "rows": [[("th", "span"), ("td", "6.5")], [("th", "mass [kg]"), ("td", "1.25")],
                                         [("th", "count"), ("td", "19 / 42")]]}]
    assert unitless_cells(tables) == ["c: a = 1.5", "kv: span = 6.5"]


def test_every_table_carries_units(doc):
    out, _ = doc
    d = parse(out / "report.html")
    assert len(d.tables) > 15
    assert unitless_cells(d.tables) == []
    # the scene's tables have a unit column: the side in m, n a count
    scene = [t for t in d.tables if t["caption"] == "[grid]"][0]["rows"]
    assert scene[0] == [("th", "parameter"), ("th", "value"), ("th", "unit"), ("th", "meaning")]
    assert {r[0][1]: r[2][1] for r in scene[1:]} == {"n": "-", "side": "m"}


def _table(d: _Doc, caption: str) -> list[list[str]]:
    (t,) = [t for t in d.tables if t["caption"] == caption]
    return [[txt for _, txt in r] for r in t["rows"]]


def _run(out: Path):
    from pipeline.runner import run_stages
    from pipeline.scene import load_scene
    from pipeline.stages import pipeline_stages

    scene = load_scene(out.parent / "doc.toml")
    run = run_stages(pipeline_stages(), scene, cache_dir=out / "cache", progress=lambda s: None)
    assert all(run.cached.values())  # the report's own run, read back from its cache
    return run


def test_masses_reconciled_in_one_table(doc):
    out, _ = doc
    run = _run(out)
    fab = run.outputs["fabricate"]
    p = fab.parts
    # the bill from the parts' own volumes (net of holes) and their materials' densities
    expect = {kind: float(np.sum(getattr(p, attr).volume)) * p.materials[key].density  # walls: the plies
              for kind, attr, key in (("panels", "panels", "panel"), ("walls", "plies", "wall"),
                                      ("joints", "joints", "joint"))}
    bill = sum(expect.values())
    rows = {r[0]: float(r[1].replace(",", "")) for r in _table(parse(out / "report.html"), "masses")[1:]}
    # printed to 4 significant digits: half a unit of the 4th digit, relative
    tol = 5e-4
    for kind in ("panels", "walls", "joints"):
        (label,) = [k for k in rows if k.startswith(f"bill: {kind} (")]
        assert rows[label] == pytest.approx(expect[kind], rel=tol), kind
    assert rows["bill of materials: total"] == pytest.approx(bill, rel=tol)
    assert sum(rows[k] for k in rows if k.startswith("bill: ")) == pytest.approx(rows["bill of materials: total"],
                                                                                 rel=tol)
    # the panel boxes are analysed with the bill's mass; their self-weight is that mass x g
    assert rows["analysed: the panel boxes"] == pytest.approx(bill, rel=tol)
    s = run.outputs["fem"].summary
    assert s["structure"]["self_weight_n"] == pytest.approx(bill * 9.81, rel=2e-3)
    # the panels alone carry the net's faces at the panel thickness, holes not deducted
    mesh = run.outputs["planarize"].mesh
    panels_alone = float(np.sum(mesh.face_areas)) * fab.parts.panels.thickness * p.materials["panel"].density
    assert rows["analysed: the panels alone (comparison)"] == pytest.approx(panels_alone, rel=tol)
    # form finding: the default areal density (12 mm x 550 kg/m³) on the flat net's area
    flat = run.outputs["grid"].mesh
    assert rows["form finding: particle masses"] == pytest.approx(float(np.sum(flat.face_areas)) * 0.012 * 550,
                                                                  rel=tol)


def test_timings_add_up_to_the_summary(doc):
    out, _ = doc
    summary = json.loads((out / "summary.json").read_text())
    rows = _table(parse(out / "report.html"), "wall time by stage")[1:]
    times = {r[0]: float(r[1]) for r in rows}
    assert times.pop("total") == float(f"{summary['time_s']:.1f}")
    # the rows (stages, the rest of the pipeline, the report) sum to the total, each rounded to 0.1 s
    assert sum(times.values()) == pytest.approx(summary["time_s"], abs=0.05 * len(times) + 1e-9)
    b = summary["time_breakdown_s"]
    assert b["stages"] + b["other"] + b["report"] == pytest.approx(summary["time_s"], rel=1e-12)
    assert b["stages"] == pytest.approx(sum(s["time_s"] for s in summary["stages"].values()), rel=1e-12)
    html = (out / "report.html").read_text()
    assert f"Total wall time {summary['time_s']:.1f} s" in html
    assert summary["document_time_s"] > 0


def test_progress_names_no_temporary_folder(doc):
    out, proc = doc
    lines = proc.stderr.splitlines()
    assert lines and all(ln.startswith("hexfem") for ln in lines), [ln for ln in lines if not ln.startswith("hexfem")]
    # atomic outputs are written in '.NAME.xxxx' folders beside their target: never printed
    assert not [ln for ln in lines if re.search(r"/\.[\w.-]+\.[a-z0-9_]{6,}/", ln)]
    assert "STEP:" in proc.stderr  # the line that used to print the temporary folder
