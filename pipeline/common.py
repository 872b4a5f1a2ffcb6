"""What every subcommand shares: argument parsing with one-line errors, versions, outputs."""

from __future__ import annotations

import argparse
import json
import logging
import platform
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Callable, Iterable

from hexfem.errors import InputError
from hexfem.files import atomic_path, to_jsonable
from hexfem.net.io import format_obj
from hexfem.net.polymesh import PolyMesh

__all__ = [
    "ArgumentParser",
    "configure_output",
    "add_quiet",
    "add_input",
    "add_output",
    "add_options",
    "versions",
    "json_beside",
    "json_text",
    "require_output",
    "require_output_dir",
    "write_mesh_and_summary",
    "Timer",
    "positive_float",
    "nonnegative_float",
    "positive_int",
    "nonnegative_int",
]

log = logging.getLogger("hexfem")

_LIBRARIES = (
    "hexfem",
    "numpy",
    "scipy",
    "meshio",
    "scikit-fem",
    "gmsh",
    "pyvista",
    "vtk",
    "ezdxf",
    "mapbox-earcut",
    "rhino3dm",
    "plotly",
    "jinja2",
    "xhtml2pdf",
    "reportlab",
    "matplotlib",
    "pyamg",
    "pypardiso",
    "mkl",
)


class ArgumentParser(argparse.ArgumentParser):
    """argparse with a single-line error message and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def add_quiet(parser: argparse.ArgumentParser) -> None:
    """``-q/--quiet``: no progress output on stderr."""
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress output on stderr")


def add_input(parser: argparse.ArgumentParser, help: str) -> None:
    """The positional input mesh ``IN.obj`` (read it with :func:`hexfem.net.io.read_mesh`)."""
    parser.add_argument("input", metavar="IN.obj", help=help)


def add_output(parser: argparse.ArgumentParser, *, directory: bool = False) -> None:
    """The required ``-o/--output``: an OBJ file (JSON summary beside it) or a directory."""
    if directory:
        parser.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    else:
        parser.add_argument("-o", "--output", required=True, metavar="OUT.obj", help="output OBJ file")


def add_options(parser: argparse.ArgumentParser,
                rows: Iterable[tuple[str, Callable, object, str, str]]) -> None:
    """Add options from ``(flag, type, default, metavar, help)`` rows, in order.

    ``{default}`` in a help text is replaced by the default (``{default:g}`` for numbers).
    """
    for flag, kind, default, metavar, text in rows:
        parser.add_argument(flag, type=kind, default=default, metavar=metavar,
                            help=text.format(default=default))


def versions() -> dict[str, str]:
    """Installed versions of hexfem and the libraries it uses (absent ones omitted)."""
    out = {"python": platform.python_version()}
    for name in _LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def json_beside(path: Path) -> Path:
    """OUT.obj -> OUT.json."""
    return path.with_suffix(".json")


def json_text(summary: dict, *, indent: int | None = None) -> str:
    """The JSON text of a summary (numpy values converted), with a final newline."""
    return json.dumps(to_jsonable(summary), indent=indent) + "\n"


def require_output(path: str) -> Path:
    """Validate an output mesh path: an ``.obj`` file (its directory is created on write)."""
    p = Path(path)
    if p.exists() and p.is_dir():
        raise InputError(f"output {path!r} is a directory; give a file name such as net.obj")
    if p.suffix.lower() != ".obj":
        raise InputError(f"output {path!r} must end in .obj: the mesh is written as Wavefront "
                         "OBJ with polygon faces (the JSON summary goes beside it)")
    return p


def require_output_dir(path: str, *, contents: str | None = None) -> Path:
    """Validate an output directory path (created on write); ``contents`` names what goes in."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        where = f" for {contents}" if contents else ""
        raise InputError(f"output {path!r} is a file; give a directory{where}")
    return p


def write_mesh_and_summary(out: Path, mesh: PolyMesh, summary: dict, *, comment: str,
                           indent: int | None = None) -> None:
    """Write OUT.obj and OUT.json beside it, each atomically, with ``versions`` added last.

    Nothing is written when either text cannot be built.
    """
    data = {**summary, "versions": versions()}
    with atomic_path(out) as tmp_obj, atomic_path(json_beside(out)) as tmp_json:
        tmp_obj.write_text(format_obj(mesh, comment=comment))
        tmp_json.write_text(json_text(data, indent=indent))


def _typed(kind, check, what):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not check(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}")
        return value

    parse.__name__ = what
    return parse


positive_float = _typed(float, lambda x: x > 0 and x < float("inf"), "a positive finite number")
nonnegative_float = _typed(float, lambda x: x >= 0 and x < float("inf"), "a non-negative finite number")
positive_int = _typed(int, lambda x: x > 0, "a positive integer")
nonnegative_int = _typed(int, lambda x: x >= 0, "an integer >= 0")


class Timer:
    """Collect named wall-clock timings: ``with timer('solve'): ...``."""

    def __init__(self) -> None:
        self.times: dict[str, float] = {}

    def __call__(self, name: str):
        timer = self

        class _Ctx:
            def __enter__(self):
                self.t0 = time.perf_counter()

            def __exit__(self, *exc):
                timer.times[name] = timer.times.get(name, 0.0) + time.perf_counter() - self.t0
                return False

        return _Ctx()


class _Prefixed(logging.Formatter):
    """Every line of a record prefixed 'hexfem: ' (warnings 'hexfem: warning: ')."""

    def format(self, record: logging.LogRecord) -> str:
        text = super().format(record)
        lead = "hexfem: warning: " if record.levelno >= logging.WARNING else "hexfem: "
        return "\n".join(lead + line.removeprefix("warning: ") for line in text.splitlines() or [""])


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning as plain prefixed lines on stderr: no file path, no source line."""
    text = str(message).strip() or category.__name__
    print("\n".join(f"hexfem: warning: {ln}" for ln in text.splitlines()), file=file or sys.stderr)


def configure_output(quiet: bool) -> None:
    """Progress lines on stderr (INFO) unless quiet, warnings (from ``warnings`` or the log) as
    one ``hexfem: warning: ...`` line each; every line prefixed ``hexfem:``.

    The CLI calls it once; a sweep's worker processes call it at the start of each task (with
    ``quiet``: their progress would interleave with the sweep's).
    """
    logger = logging.getLogger("hexfem")
    logger.handlers.clear()
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_Prefixed("%(message)s"))
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.INFO)
    logger.propagate = False
    import warnings

    warnings.simplefilter("default")
    warnings.showwarning = _show_warning
