"""``hexfem grid``: the hexagon net on a subdivided equilateral triangle."""

from __future__ import annotations

import argparse
import logging
import time

from hexfem.net.grid import hexagon_net

from ..common import add_output, add_quiet, require_output, write_mesh_and_summary

log = logging.getLogger("hexfem")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "grid",
        help="hexagon net on a subdivided equilateral triangle",
        description="Write the hexagon net as OBJ (polygon faces) and OUT.json beside it "
        "(face map, hexagon graph, boundary and corner vertices).",
    )
    p.add_argument("--n", required=True, type=str, metavar="N",
                   help="segments per triangle side, a positive multiple of 3")
    p.add_argument("--side", default="6.0", type=str, metavar="L",
                   help="triangle side length in metres (default 6)")
    add_output(p)
    add_quiet(p)
    p.set_defaults(func=run)


def _parse_n(text: str) -> object:
    try:
        return int(text)
    except ValueError:
        try:
            return float(text)
        except ValueError:
            return text


def run(args: argparse.Namespace) -> int:
    out = require_output(args.output)
    t0 = time.perf_counter()
    net = hexagon_net(_parse_n(args.n), side=_parse_n(args.side))
    elapsed = time.perf_counter() - t0
    summary = net.summary()
    summary["time_s"] = elapsed
    write_mesh_and_summary(out, net.mesh, summary, comment=f"hexfem grid n={net.n} side={net.side} m")
    c = summary["counts"]
    log.info(
        "grid n=%d: %d hexagons, %d vertices, %d edges -> %s",
        net.n, c["faces"], c["vertices"], c["edges"], out,
    )
    return 0
