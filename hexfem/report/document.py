"""Engineering report: one content model rendered to HTML (jinja2) and PDF (xhtml2pdf).

The document reads in three parts: the summary (verdict, the governing checks, the key
pictures), the design sections, and an appendix with the verification material (mesh
sequences, error estimates, model comparisons, timings, provenance). In the PDF every heading
and table caption stays on the page of what follows it and every figure stays whole with its
caption (CSS ``break-after: avoid`` / ``break-inside: avoid``, which xhtml2pdf honours).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError
from ..files import atomic_path

__all__ = ["Check", "Figure", "Section", "ReportContent", "write_report", "TEMPLATE_DIR"]

#: The report templates, shipped as package data of hexfem.report.
TEMPLATE_DIR = Path(__file__).resolve().parent / "templates"


@dataclass(frozen=True)
class Check:
    """One pass/fail line of the summary: value against a limit, with the unit of both where
    the value text does not carry it ('-' for ratios and other pure numbers)."""

    name: str
    value: str
    limit: str
    passed: bool
    note: str = ""
    unit: str = ""


@dataclass(frozen=True)
class Figure:
    """An image file (relative to the report's folder) with its caption."""

    path: str
    caption: str


@dataclass(frozen=True)
class Section:
    """A titled part of the report: text, a key/value table, further tables, figures."""

    title: str
    text: str = ""
    rows: tuple = ()  # (label, value) pairs
    tables: tuple = ()  # (caption, header tuple, rows tuple of tuples)
    figures: tuple = ()  # Figure


@dataclass(frozen=True)
class ReportContent:
    """Everything the document shows, in its order.

    ``checks`` and ``key_figures`` make the summary, ``sections`` the design part,
    ``appendix`` (sections) and ``provenance`` ((label, value) pairs) the appendix.
    """

    title: str
    subtitle: str
    checks: tuple = ()
    sections: tuple = ()
    provenance: tuple = ()  # (label, value) pairs
    notes: tuple = field(default_factory=tuple)
    viewer: str = ""  # the interactive 3-D view (a file relative to the report's folder), if any
    key_figures: tuple = ()  # Figure: the pictures of the summary
    appendix: tuple = ()  # Section: the verification material

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def failed(self) -> tuple:
        """The checks that fail (they govern the verdict)."""
        return tuple(c for c in self.checks if not c.passed)

    def figures(self) -> tuple:
        """Every figure of the document: the summary's, the sections' and the appendix's."""
        return self.key_figures + tuple(f for sec in self.sections + self.appendix for f in sec.figures)


def _env(template_dir: Path):
    import jinja2

    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(template_dir)),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        trim_blocks=True,
        lstrip_blocks=True,
    )


def render_html(content: ReportContent, *, template_dir: Path = TEMPLATE_DIR, for_pdf: bool = False) -> str:
    """The report as an HTML string (``for_pdf`` selects the print stylesheet)."""
    return _env(template_dir).get_template("report.html.j2").render(
        report=content, for_pdf=for_pdf
    )


def write_report(
    content: ReportContent, out_dir: str | os.PathLike, *,
    template_dir: str | os.PathLike = TEMPLATE_DIR, pdf: bool = True,
) -> dict[str, Path]:
    """Write ``report.html`` (and ``report.pdf``) into ``out_dir``, each atomically.

    Figures are referenced by paths relative to ``out_dir`` and must already be there.
    """
    out_dir, template_dir = Path(out_dir), Path(template_dir)
    if not (template_dir / "report.html.j2").is_file():
        raise InputError(f"report template {template_dir / 'report.html.j2'} not found")
    for fig in content.figures():
        if not (out_dir / fig.path).is_file():
            raise InputError(f"figure {fig.path!r} ({fig.caption[:60]!r}) is missing")
    if content.viewer and not (out_dir / content.viewer).is_file():
        raise InputError(f"3-D view {content.viewer!r} is missing")
    written = {}
    html = out_dir / "report.html"
    with atomic_path(html) as tmp:
        tmp.write_text(render_html(content, template_dir=template_dir))
    written["html"] = html
    if pdf:
        target = out_dir / "report.pdf"
        with atomic_path(target) as tmp:
            _write_pdf(render_html(content, template_dir=template_dir, for_pdf=True), tmp, out_dir)
        written["pdf"] = target
    return written


def _write_pdf(source: str, path: Path, out_dir: Path) -> None:
    """The PDF of the print HTML ``source`` at ``path`` (figures relative to ``out_dir``).

    Images are stored Flate-compressed without reportlab's ASCII85 text encoding (its
    ``useA85``, on by default and pure Python): the same pixels and page contents, a fifth
    smaller (1.29 -> 1.05 MB for the default pavilion) and 0.9 of its 4.2 s CPU less to write.
    """
    from reportlab import rl_config
    from xhtml2pdf import pisa

    def link(uri, rel):  # figures relative to the report folder
        p = Path(uri)
        return str(p if p.is_absolute() else (out_dir / p).resolve())

    a85, rl_config.useA85 = rl_config.useA85, 0
    try:
        with path.open("wb") as fh:
            # ``path`` makes the report folder the document's base: relative figure paths
            # resolve there, and xhtml2pdf's resource policy lets the document read it
            status = pisa.CreatePDF(source, dest=fh, link_callback=link, encoding="utf-8",
                                    path=str(out_dir.resolve() / "report.html"))
    finally:
        rl_config.useA85 = a85
    if status.err:  # raised inside the caller's atomic block: nothing half-written is left
        raise RuntimeError(f"PDF generation failed with {status.err} errors")
