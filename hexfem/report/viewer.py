"""Interactive 3-D view of a design: one self-contained HTML file with plotly.js inlined.

The file works from ``file://`` with no server and loads nothing from the network (its
Content-Security-Policy forbids every request; scripts and styles are inline). It shows

* the analysed mesh of the FEM result (its surface: shells as they are, solids by their
  boundary faces) with the nodal fields: displacement magnitude [mm], von Mises stress
  [MPa] (shells: the larger of the top and bottom surface), utilisation;
* the fabricated parts in place (:mod:`hexfem.fabrication.partmesh`: panels, walls, joints),
  with e_dev [mm] (per vertex on the panel corners and the joints, per wall end on the
  walls), the panel planarity and the wall planarity [mm];
* the net's edges, the node axes (each vertex along ``-h d_i``, the fabrication's axis), the supports
  (markers) and the loads (arrows);
* the deformed shape as a toggle: points moved by magnification x displacement (the parts by
  the displacement of their nearest analysed node), the magnification stated and editable.

Field and shape switch in the page (``window.hexfemViewer.setField(key)``,
``.setDeformed(bool)``, ``.setMagnification(x)``); ``window.hexfemViewer.ready`` is true once
the first frame is drawn. Arrays travel as base64 little-endian typed arrays (float32
coordinates and fields, uint16/uint32 indices).
"""

from __future__ import annotations

import base64
import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..files import atomic_path
from .document import TEMPLATE_DIR

if TYPE_CHECKING:
    from ..fabrication.stage import Fabrication
    from ..fem.results import FemResult

__all__ = ["write_viewer", "surface_triangles", "FIELD_KEYS"]

#: The fields a viewer can offer, in menu order (those without data are left out).
FIELD_KEYS = ("parts", "displacement", "von_mises", "utilisation", "e_dev", "panel_planarity",
              "wall_planarity")

_COLOURS = {"fem": "#d9b38c", "panel": "#d9b38c", "wall": "#a87d56", "joint": "#e07b39"}
_LIGHT = {"ambient": 0.55, "diffuse": 0.7, "specular": 0.05, "roughness": 0.8}
_SCALES = {"fem": "Turbo", "e_dev": "Magma_r", "planarity": "Viridis"}

# the faces of the solid cells, outward for positively oriented cells (corner nodes only)
_CELL_FACES = {
    "tetra": [(0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2)],
    "wedge": [(0, 2, 1), (3, 4, 5), (0, 1, 4, 3), (1, 2, 5, 4), (2, 0, 3, 5)],
    "hexahedron": [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)],
}
_SOLID_CORNERS = {"tetra": ("tetra", 4), "tetra10": ("tetra", 4), "wedge": ("wedge", 6),
                  "wedge15": ("wedge", 6), "hexahedron": ("hexahedron", 8), "hexahedron20": ("hexahedron", 8)}
_SURFACE_CORNERS = {"triangle": 3, "triangle6": 3, "quad": 4, "quad8": 4, "quad9": 4}


def surface_triangles(cells: dict) -> np.ndarray:
    """(T, 3) triangles of the surface of meshio-style cell blocks.

    Surface cells (triangles, quads and their quadratic forms, by their corners) as they are;
    solid cells (tetrahedra, wedges, hexahedra) by the faces that belong to one cell only.
    Quadrilaterals are split along their 0-2 diagonal.
    """
    polys: list[np.ndarray] = []
    solid: dict[int, list[np.ndarray]] = {3: [], 4: []}
    for name, block in cells.items():
        block = np.asarray(block, dtype=np.int64)
        if name in _SURFACE_CORNERS:
            polys.append(block[:, : _SURFACE_CORNERS[name]])
        elif name in _SOLID_CORNERS:
            kind, nc = _SOLID_CORNERS[name]
            for face in _CELL_FACES[kind]:
                solid[len(face)].append(block[:, :nc][:, list(face)])
        else:
            raise InputError(f"cannot show cell type {name!r} in the viewer")
    for faces in solid.values():
        if faces:
            f = np.concatenate(faces)
            _, first, counts = np.unique(np.sort(f, axis=1), axis=0, return_index=True, return_counts=True)
            polys.append(f[first[counts == 1]])
    tris = []
    for p in polys:
        if p.shape[1] == 3:
            tris.append(p)
        elif len(p):
            tris += [p[:, [0, 1, 2]], p[:, [0, 2, 3]]]
    return np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)


class _Arrays:
    """The typed arrays of a viewer, base64-encoded; traces refer to them by name."""

    _CODES = {"<f4": "f4", "<u2": "u2", "<u4": "u4"}

    def __init__(self) -> None:
        self.specs: dict[str, dict] = {}

    def add(self, name: str, values, dtype: str = "<f4") -> dict:
        a = np.ascontiguousarray(np.asarray(values).ravel(), dtype=np.dtype(dtype))
        self.specs[name] = {"dtype": self._CODES[dtype], "b64": base64.b64encode(a.tobytes()).decode("ascii")}
        return {"$a": name}

    def xyz(self, name: str, points: np.ndarray) -> dict:
        p = np.asarray(points, dtype=float)
        return {c: self.add(f"{name}_{c}", p[:, i]) for i, c in enumerate("xyz")}

    def index(self, name: str, triangles: np.ndarray, n_points: int) -> dict:
        dtype = "<u2" if n_points < 2**16 else "<u4"
        t = np.asarray(triangles)
        return {c: self.add(f"{name}_{c}", t[:, i], dtype) for i, c in enumerate("ijk")}


def _nice(x: float) -> float:
    """The largest of 1, 2, 5 x 10^k not above ``x`` (a magnification that reads well)."""
    if not (x > 0 and math.isfinite(x)):
        return 1.0
    e = math.floor(math.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * 10.0**e <= x * (1 + 1e-12):
            return m * 10.0**e
    return 10.0**e


def _segments(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Polyline points a0, b0, NaN, a1, b1, NaN, ... of the segments a-b (plotly breaks at NaN)."""
    out = np.full((len(a), 3, 3), np.nan)
    out[:, 0], out[:, 1] = a, b
    return out.reshape(-1, 3)


def _cone(tip: np.ndarray, direction: np.ndarray, length: float, radius: float, n: int = 12):
    """Points (n + 2, 3) and outward triangles (2n, 3) of a cone with its apex at ``tip``."""
    d = direction / np.linalg.norm(direction)
    e1 = np.cross(d, [1.0, 0, 0] if abs(d[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    t = 2 * np.pi * np.arange(n) / n
    base = tip - length * d
    ring = base + radius * (np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2)
    pts = np.vstack([ring, tip, base])
    i = np.arange(n)
    j = (i + 1) % n
    tris = np.concatenate([np.stack([i, j, np.full(n, n)], 1), np.stack([j, i, np.full(n, n + 1)], 1)])
    return pts, tris


def _range(values: np.ndarray) -> tuple[float, float]:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if not v.size:
        return 0.0, 1.0
    lo, hi = float(v.min()), float(v.max())
    if hi <= lo:
        hi = lo + (abs(lo) * 1e-6 or 1e-12)
    return lo, hi


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def _validated(trace: dict) -> dict:
    """Check the trace's own attributes (arrays aside) with plotly.py's validators."""
    import plotly.graph_objects as go

    plain = {k: v for k, v in trace.items() if not (isinstance(v, dict) and "$a" in v) and k != "type"}
    {"mesh3d": go.Mesh3d, "scatter3d": go.Scatter3d}[trace["type"]](**plain)
    return trace


_SHOWN, _HIDDEN = {"visible": True}, {"visible": False}


class _Build:
    """The traces, arrays, fields and deformable traces of one viewer, added part by part."""

    def __init__(self) -> None:
        self.arrays = _Arrays()
        self.traces: list[dict] = []
        self.deform: list[dict] = []
        self.fields: dict[str, dict] = {}
        self.fem_idx: int | None = None
        self.tree = self.disp = None
        self.n_points = self.n_tris = 0

    def add(self, trace: dict) -> int:
        self.traces.append(_validated(trace))
        return len(self.traces) - 1

    def deformable(self, indices, name: str, points: np.ndarray, u: np.ndarray | None = None) -> None:
        """The traces ``indices`` (sharing the arrays ``name``) follow the displacement ``u``
        (default: that of the nearest analysed node of every point)."""
        if self.tree is None:
            return
        if u is None:
            u = np.zeros_like(points)
            ok = np.all(np.isfinite(points), axis=1)
            if ok.any():
                u[ok] = self.disp[self.tree.query(points[ok])[1]]
        uref = {f"u{c}": self.arrays.add(f"{name}_u{c}", u[:, i])["$a"] for i, c in enumerate("xyz")}
        self.deform.extend({"trace": idx, **{c: f"{name}_{c}" for c in "xyz"}, **uref} for idx in indices)

    def field(self, key: str, label: str, short: str, scale: str | None, info: str, traces: dict,
              values: np.ndarray | None = None) -> None:
        lo, hi = _range(values) if values is not None else (0.0, 1.0)
        self.fields[key] = {"label": label, "short": short, "scale": scale, "cmin": min(lo, 0.0), "cmax": hi,
                            "info": info, "traces": traces}

    # ------------------------------------------------------------------ analysed mesh
    def fem(self, result) -> None:
        tri = surface_triangles(result.cells)
        used, local = np.unique(tri, return_inverse=True)
        local = local.reshape(-1, 3)
        pts = np.asarray(result.points, float)[used]
        self.disp = np.asarray(result.displacement, float)[used]
        from scipy.spatial import cKDTree

        self.tree = cKDTree(pts)
        a = self.arrays
        idx = self.fem_idx = self.add({
            "type": "mesh3d", "name": "analysed mesh (FEM)", **a.xyz("fem", pts), **a.index("fem", local, len(pts)),
            "color": _COLOURS["fem"], "coloraxis": "coloraxis", "flatshading": False, "lighting": _LIGHT,
            "showlegend": True,
        })
        self.deformable((idx,), "fem", pts, self.disp)
        self.n_points += len(pts)
        self.n_tris += len(local)
        pd = result.point_data
        u = np.linalg.norm(self.disp, axis=1) * 1e3
        rows = [("displacement", "displacement |u| [mm]", "|u| [mm]", u, f"largest |u| {_fmt(u.max())} mm")]
        vm = None
        if "von_mises_top_pa" in pd and "von_mises_bottom_pa" in pd:
            vm = np.maximum(pd["von_mises_top_pa"], pd["von_mises_bottom_pa"])[used] / 1e6
            what = "von Mises stress [MPa], larger of top and bottom surface"
        elif "von_mises_pa" in pd:
            vm, what = np.asarray(pd["von_mises_pa"])[used] / 1e6, "von Mises stress [MPa]"
        if vm is not None:
            rows.append(("von_mises", what, "von Mises [MPa]", vm,
                         f"largest nodal value {_fmt(vm.max())} MPa; the analysis's maximum "
                         f"(Gauss points included) {_fmt(result.von_mises_max / 1e6)} MPa"))
        if "utilisation" in pd:
            ut = np.asarray(pd["utilisation"])[used]
            rows.append(("utilisation", "utilisation (stress / design strength)", "utilisation", ut,
                         f"largest nodal value {_fmt(ut.max())}; the analysis's maximum "
                         f"(Gauss points included) {_fmt(result.utilisation_max)}; limit 1"))
        for key, label, short, values, info in rows:
            on = {"visible": True, "intensity": a.add(f"fem_{key}", values)["$a"],
                  "hovertemplate": f"%{{intensity:.4g}}<extra>{short}</extra>"}
            self.field(key, label, short, _SCALES["fem"], info, {idx: on}, values)

    # ------------------------------------------------------------------ fabricated parts
    def parts(self, fab) -> None:
        """Panels, walls, joints, each kind twice on the same arrays: in its material's colour
        and coloured by a field (plotly cannot drop a mesh's intensity once it has one)."""
        from ..fabrication.partmesh import part_meshes
        from ..fabrication.shopfiles import part_labels

        a = self.arrays
        meshes = part_meshes(fab)
        labels = part_labels(fab)
        names = {"panel": "panels", "wall": "walls", "joint": "joints"}
        idx: dict[str, tuple[int, int]] = {}
        for kind, pm in meshes.items():
            if not pm.count:
                continue
            text = np.asarray(labels[kind], dtype=object)[pm.part_of_point].tolist()
            geometry = {"type": "mesh3d", "name": f"{names[kind]} ({pm.count})", **a.xyz(kind, pm.points),
                        **a.index(kind, pm.triangles, len(pm.points)), "flatshading": True,
                        "lighting": _LIGHT, "text": text, "legendgroup": kind, "showlegend": True}
            plain = self.add(geometry | {"color": _COLOURS[kind], "hovertemplate": "%{text}<extra></extra>"})
            coloured = self.add(geometry | {"coloraxis": "coloraxis", "visible": False})
            idx[kind] = (plain, coloured)
            self.deformable((plain, coloured), kind, pm.points)
            self.n_points += len(pm.points)
            self.n_tris += len(pm.triangles)

        # per point of each kind: e_dev and the planarities [mm]
        p = fab.parts
        ev = np.nan_to_num(np.asarray(fab.e_dev, float)) * 1e3
        values: dict[str, dict[str, np.ndarray]] = {"e_dev": {}, "panel_planarity": {}, "wall_planarity": {}}
        if "panel" in idx:
            fi, offs = fab.mesh.face_indices, p.panels.offsets
            values["e_dev"]["panel"] = np.concatenate([np.tile(ev[fi[offs[f]:offs[f + 1]]], 2) for f in range(p.panels.count)])
            values["panel_planarity"]["panel"] = np.asarray(fab.face_planarity)[meshes["panel"].part_of_point] * 1e3
        if "wall" in idx:
            ends = np.nan_to_num(np.asarray(fab.e_dev_edge, float)) * 1e3  # (E, 2): at v_i, v_j
            plane = np.asarray(p.plies.edge)  # the wall plane of every ply
            values["e_dev"]["wall"] = np.tile(ends[plane][:, [0, 1, 1, 0]], 2).ravel()  # corners v_i, v_j, v_j', v_i'
            values["wall_planarity"]["wall"] = np.asarray(p.walls.planarity)[plane[meshes["wall"].part_of_point]] * 1e3
        if "joint" in idx:
            values["e_dev"]["joint"] = ev[p.joints.vertex][meshes["joint"].part_of_point]
        wall_pl = float(np.max(p.walls.planarity)) * 1e3 if p.walls.count else 0.0
        about = {
            "e_dev": ("e_dev [mm]", "e_dev [mm]", "e_dev",
                      f"largest e_dev {_fmt(fab.e_dev_max * 1e3)} mm at vertex {fab.worst_vertex} "
                      f"(limit {_fmt(fab.edev_limit * 1e3)} mm); walls: e_dev at each end"),
            "panel_planarity": ("panel planarity [mm]", "planarity [mm]", "planarity",
                                "largest corner distance of a panel to its plane "
                                f"{_fmt(float(np.max(fab.face_planarity)) * 1e3)} mm"),
            "wall_planarity": ("wall planarity [mm]", "planarity [mm]", "planarity",
                               f"largest corner distance of a wall's hanging quad to its plane {_fmt(wall_pl)} mm "
                               "(the twist the flat cut part takes up)"),
        }
        for key, by_kind in values.items():
            if not by_kind:
                continue
            label, short, scale, info = about[key]
            tr = {}
            for kind, (plain, coloured) in idx.items():
                if kind in by_kind:
                    tr[plain] = _HIDDEN
                    tr[coloured] = {"visible": True, "intensity": a.add(f"{kind}_{key}", by_kind[kind])["$a"],
                                    "hovertemplate": f"%{{text}}<br>%{{intensity:.4g}} mm<extra>{short}</extra>"}
                else:
                    tr[plain], tr[coloured] = _SHOWN, _HIDDEN
            if self.fem_idx is not None:
                tr[self.fem_idx] = _HIDDEN
            self.field(key, label, short, _SCALES[scale], info, tr, np.concatenate(list(by_kind.values())))
        # with a FEM field on, the panels give way to the analysed mesh (their mid-surfaces)
        for key in ("displacement", "von_mises", "utilisation"):
            if key in self.fields:
                for kind, (plain, coloured) in idx.items():
                    self.fields[key]["traces"][plain] = _HIDDEN if kind == "panel" else _SHOWN
                    self.fields[key]["traces"][coloured] = _HIDDEN
        tr = {}
        for plain, coloured in idx.values():
            tr[plain], tr[coloured] = _SHOWN, _HIDDEN
        if self.fem_idx is not None:
            tr[self.fem_idx] = _HIDDEN
        self.field("parts", "parts (materials)", "", None, "panels, walls and joints in their materials' colours", tr)

        v = np.asarray(fab.mesh.vertices, float)
        e = fab.mesh.edges
        for key, name, a0, b0, colour, width, visible in (
            ("net_edges", "net edges", v[e[:, 0]], v[e[:, 1]], "#222222", 2, True),
            ("node_axes", "node axes", v, v - p.walls.height * np.asarray(fab.axes.directions, float), "#1f5fbf", 3, "legendonly"),
        ):
            pts = _segments(a0, b0)
            i = self.add({"type": "scatter3d", "mode": "lines", "name": name, **a.xyz(key, pts),
                          "line": {"color": colour, "width": width}, "connectgaps": False, "hoverinfo": "skip",
                          "visible": visible})
            self.deformable((i,), key, pts)

    # ------------------------------------------------------------------ supports and loads
    def supports(self, points: np.ndarray) -> None:
        self.add({"type": "scatter3d", "mode": "markers", "name": f"supports ({len(points)} points)",
                  **self.arrays.xyz("supports", points), "marker": {"symbol": "diamond", "size": 4, "color": "black"},
                  "hovertemplate": "support<extra></extra>"})

    def loads(self, rows: np.ndarray, size: float) -> None:
        f = np.linalg.norm(rows[:, 3:], axis=1)
        fmax = float(f.max())
        if fmax <= 0:
            return
        tails, tips, heads, tris, text = [], [], [], [], []
        for row, fi in zip(rows, f):
            if fi <= 0:
                continue
            d = row[3:] / fi
            length = 0.1 * size * (0.3 + 0.7 * fi / fmax)
            tails.append(row[:3] - d * length)
            tips.append(row[:3] - d * 0.25 * length)
            cp, ct = _cone(row[:3], d, 0.25 * length, 0.07 * length)
            tris.append(ct + sum(len(q) for q in heads))
            heads.append(cp)
            text += [f"load {_fmt(fi)} N"] * len(cp)
        a = self.arrays
        self.add({"type": "scatter3d", "mode": "lines", "name": f"loads (largest {_fmt(fmax)} N)",
                  **a.xyz("load_shaft", _segments(np.array(tails), np.array(tips))),
                  "line": {"color": "#d62728", "width": 6}, "connectgaps": False, "hoverinfo": "skip",
                  "legendgroup": "loads"})
        hp = np.vstack(heads)
        self.add({"type": "mesh3d", "name": "load arrow heads", **a.xyz("load_head", hp),
                  **a.index("load_head", np.vstack(tris), len(hp)), "color": "#d62728", "flatshading": True,
                  "text": text, "hovertemplate": "%{text}<extra></extra>", "legendgroup": "loads",
                  "showlegend": False})


def _rows(name: str, value, width: int) -> np.ndarray | None:
    """``value`` as (k, width) finite floats, or None (InputError naming ``name`` otherwise)."""
    if value is None:
        return None
    a = np.asarray(value, dtype=float)
    if a.size == 0:
        return None
    if a.ndim == 1 and a.size == width:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != width or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be finite rows of {width} numbers, got an array of shape {np.shape(value)}")
    return a


def write_viewer(
    path: str | os.PathLike,
    *,
    fabrication: "Fabrication | None" = None,
    result: "FemResult | None" = None,
    supports: np.ndarray | None = None,
    loads: np.ndarray | None = None,
    magnification: float | None = None,
    title: str = "hexfem: 3D view",
) -> dict:
    """Write the interactive 3-D view to ``path`` (atomically).

    Parameters
    ----------
    fabrication : Fabrication, optional
        Panels, walls, joints, e_dev and planarity; its net's edges and node axes.
    result : FemResult, optional
        The analysed mesh and its nodal fields (at least one of the two is needed).
    supports : (k, 3), optional
        Supported points, drawn as markers.
    loads : (m, 6), optional
        Rows (x, y, z, fx, fy, fz) [m, N]: arrows ending at (x, y, z), lengths growing with
        the force, labelled with it.
    magnification : float, optional
        Displacement scale of the deformed shape; default the largest displacement drawn as
        5 % of the model's diagonal, rounded down to 1, 2 or 5 x 10^k.
    title : str

    Returns
    -------
    dict
        ``path``, ``size_bytes``, ``fields`` (keys offered), ``magnification``,
        ``points`` and ``triangles`` drawn, ``initial_field``.
    """
    import jinja2
    import plotly
    import plotly.graph_objects as go
    from plotly import colors
    from plotly.offline import get_plotlyjs

    if fabrication is None and result is None:
        raise InputError("write_viewer needs a fabrication, a FEM result or both")
    if magnification is not None and not (
        isinstance(magnification, (int, float)) and math.isfinite(magnification) and magnification >= 0
    ):
        raise InputError(f"magnification must be a number >= 0, got {magnification!r}")
    supports, loads = _rows("supports", supports, 3), _rows("loads", loads, 6)

    b = _Build()
    if result is not None:
        b.fem(result)
    if fabrication is not None:
        b.parts(fabrication)
    every = [np.asarray(x.points if x is result else x.mesh.vertices, float)
             for x in (result, fabrication) if x is not None]
    size = float(np.linalg.norm(np.ptp(np.vstack(every), axis=0))) or 1.0
    if supports is not None:
        b.supports(supports)
    if loads is not None:
        b.loads(loads, size)

    umax = float(np.max(np.linalg.norm(b.disp, axis=1))) if b.disp is not None and len(b.disp) else 0.0
    if magnification is None:
        magnification = _nice(0.05 * size / umax) if umax > 0 else 1.0
    fields = [{"key": key, "label": fd["label"], "info": fd["info"],
               "colorscale": colors.get_colorscale(fd["scale"]) if fd["scale"] else None,
               "cmin": fd["cmin"], "cmax": fd["cmax"], "showscale": fd["scale"] is not None,
               "colorbar_title": fd["short"],
               "traces": [{"trace": int(i), **t} for i, t in fd["traces"].items()]}
              for key in FIELD_KEYS if (fd := b.fields.get(key)) is not None]
    initial = "displacement" if "displacement" in b.fields else "parts"
    layout = {
        "margin": {"l": 0, "r": 0, "t": 0, "b": 0}, "paper_bgcolor": "white", "uirevision": "keep",
        "scene": {"aspectmode": "data", "xaxis": {"title": {"text": "x [m]"}}, "yaxis": {"title": {"text": "y [m]"}},
                  "zaxis": {"title": {"text": "z [m]"}}, "camera": {"eye": {"x": 1.25, "y": -1.45, "z": 0.8}}},
        "coloraxis": {"colorscale": colors.get_colorscale("Turbo"),
                      "colorbar": {"len": 0.6, "thickness": 18, "exponentformat": "power"}},
        "legend": {"x": 0.0, "y": 1.0, "bgcolor": "rgba(255,255,255,0.75)"},
        "font": {"family": "Helvetica, Arial, sans-serif", "size": 12},
    }
    go.Layout(**layout)  # validated
    deformed = b.tree is not None
    data = {"arrays": b.arrays.specs, "traces": b.traces, "layout": layout, "fields": fields, "deform": b.deform,
            "magnification": magnification, "initial": {"field": initial, "deformed": deformed},
            "has_displacement": deformed}
    blob = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")
    js = get_plotlyjs()
    if "</script" in js.lower() or "<!--" in js:
        raise RuntimeError("the plotly.js bundle cannot be inlined in a <script> element as it is")
    note = (("Panels, walls and joints as fabricated" if fabrication is not None else "The analysed mesh")
            + ("; FEM fields on the analysed mesh" if result is not None else "")
            + (". Deformed shape: the analysed mesh moved by the magnification times its displacement"
               + (", the parts, edges and axes by the displacement of their nearest analysed node"
                  if fabrication is not None else "") if deformed else "")
            + ". Drag to rotate, scroll to zoom; click a legend entry to hide it.")
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATE_DIR)), autoescape=True)
    html = env.get_template("viewer.html.j2").render(
        title=title, note=note, plotly_js=js, data=blob, plotly_version=plotly.__version__)
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(html, encoding="utf-8")
    return {"path": path, "size_bytes": path.stat().st_size, "fields": [f["key"] for f in fields],
            "magnification": magnification, "points": b.n_points, "triangles": b.n_tris, "initial_field": initial}
