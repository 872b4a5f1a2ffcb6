"""Off-screen pyvista figures of nets and FEM fields (pyvista is imported lazily)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import InputError
from ..net.polymesh import PolyMesh

__all__ = ["View", "polydata", "femgrid", "render_mesh", "render_field", "image_stats"]

_BAR = {"color": "black", "vertical": False, "fmt": "%.3g", "position_x": 0.25, "position_y": 0.04,
        "width": 0.5, "height": 0.06, "title_font_size": 16, "label_font_size": 14}
_VTK_CELL = {"triangle": 5, "quad": 9, "triangle6": 22, "tetra": 10, "tetra10": 24, "wedge": 13}


@dataclass(frozen=True)
class View:
    """Camera setting: 'perspective' (from the south-east, above), 'below' (from the south-east,
    below: the walls under the panels), 'plan' (from +z) or 'elevation'."""

    kind: str = "perspective"
    size: tuple[int, int] = (1000, 750)

    def __post_init__(self) -> None:
        if self.kind not in ("perspective", "below", "plan", "elevation"):
            raise InputError(f"view must be perspective, below, plan or elevation, got {self.kind!r}")


def _pv():
    os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
    if not os.environ.get("DISPLAY"):
        # headless: render through EGL instead of trying (and warning about) an X server
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    pv.OFF_SCREEN = True
    return pv


def polydata(mesh: PolyMesh):
    """PolyMesh -> pyvista.PolyData with polygon faces."""
    pv = _pv()
    cells = np.insert(mesh.face_indices, mesh.face_offsets[:-1], mesh.face_sizes)
    return pv.PolyData(np.asarray(mesh.vertices, dtype=float), cells)


def femgrid(points: np.ndarray, cells: dict):
    """meshio-style cell blocks -> pyvista.UnstructuredGrid."""
    pv = _pv()
    conn, types = [], []
    for name, block in cells.items():
        block = np.asarray(block, dtype=np.int64)
        if name not in _VTK_CELL:
            raise InputError(f"cannot render cell type {name!r}")
        conn.append(np.column_stack([np.full(len(block), block.shape[1]), block]).ravel())
        types.append(np.full(len(block), _VTK_CELL[name], dtype=np.uint8))
    return pv.UnstructuredGrid(np.concatenate(conn), np.concatenate(types), np.asarray(points, float))


def _camera(plotter, view: View) -> None:
    if view.kind == "plan":
        plotter.view_xy()
        plotter.enable_parallel_projection()
    elif view.kind == "elevation":
        plotter.view_xz()
    elif view.kind == "below":
        plotter.view_isometric()
        plotter.camera.azimuth = 20
        plotter.camera.elevation = -60
    else:
        plotter.view_isometric()
        plotter.camera.azimuth = 20
        plotter.camera.elevation = 5
    plotter.reset_camera()
    plotter.camera.zoom(1.15)


def _finish(plotter, path: Path, title: str | None) -> Path:
    if title:
        plotter.add_text(title, position="upper_left", font_size=11, color="black")
    path.parent.mkdir(parents=True, exist_ok=True)
    from ..files import atomic_path

    with atomic_path(path) as tmp:
        png = tmp.with_suffix(".png")
        plotter.screenshot(str(png))
        plotter.close()
        os.replace(png, tmp)
    return path


def render_mesh(
    mesh: PolyMesh,
    path: str | os.PathLike,
    *,
    scalars: np.ndarray | None = None,
    label: str = "",
    title: str | None = None,
    view: View = View(),
    cmap: str = "viridis",
    clim: Sequence[float] | None = None,
    points: np.ndarray | None = None,
    point_color: str = "red",
    show_edges: bool = True,
    overlay: PolyMesh | None = None,
) -> Path:
    """Render a polygon mesh, optionally coloured by per-face (F,) or per-vertex (N,) values.

    ``points`` (k, 3) are drawn as spheres (supports); ``overlay`` as a wireframe (e.g. the
    mesh before a stage).
    """
    pv = _pv()
    grid = polydata(mesh)
    plotter = pv.Plotter(off_screen=True, window_size=list(view.size))
    plotter.set_background("white")
    kwargs = dict(show_edges=show_edges, edge_color="#333333", smooth_shading=False)
    if scalars is not None:
        scalars = np.asarray(scalars, dtype=float)
        if scalars.shape[0] == mesh.n_faces:
            grid.cell_data[label or "value"] = scalars
        elif scalars.shape[0] == mesh.n_vertices:
            grid.point_data[label or "value"] = scalars
        else:
            raise InputError(f"scalars must have one value per face or vertex, got {scalars.shape}")
        plotter.add_mesh(
            grid,
            scalars=label or "value",
            cmap=cmap,
            clim=clim,
            scalar_bar_args=_BAR | {"title": label},
            **kwargs,
        )
    else:
        plotter.add_mesh(grid, color="#d9b38c", **kwargs)
    if overlay is not None:
        plotter.add_mesh(polydata(overlay), style="wireframe", color="#888888", line_width=1)
    if points is not None and len(points):
        plotter.add_points(np.asarray(points, float), color=point_color, point_size=14,
                           render_points_as_spheres=True)
    _camera(plotter, view)
    return _finish(plotter, Path(path), title)


def render_field(
    points: np.ndarray,
    cells: dict,
    path: str | os.PathLike,
    *,
    scalars: np.ndarray,
    label: str,
    displacement: np.ndarray | None = None,
    scale: float | None = None,
    title: str | None = None,
    view: View = View(),
    cmap: str = "turbo",
    supports: np.ndarray | None = None,
    loads: np.ndarray | None = None,
    undeformed: bool = True,
    clim: Sequence[float] | None = None,
) -> Path:
    """Render a finite-element field on a (deformed) mesh.

    ``scalars`` per point (P,) or per cell; ``displacement`` (P, 3) warps the mesh by
    ``scale`` (default: the largest displacement drawn as 5 % of the model size).
    ``supports`` (k, 3) are drawn as cones, ``loads`` rows (x, y, z, fx, fy, fz) as arrows;
    ``clim`` (low, high) fixes the colour range (values beyond it take the end colours).
    """
    pv = _pv()
    grid = femgrid(points, cells)
    scalars = np.asarray(scalars, dtype=float)
    if scalars.shape[0] == grid.n_points:
        grid.point_data[label] = scalars
    elif scalars.shape[0] == grid.n_cells:
        grid.cell_data[label] = scalars
    else:
        raise InputError(f"scalars must have one value per node or cell, got {scalars.shape}")
    size = float(np.linalg.norm(np.ptp(points, axis=0))) or 1.0
    shown = grid
    if displacement is not None:
        umax = float(np.max(np.linalg.norm(displacement, axis=1)))
        if scale is None:
            scale = 0.05 * size / umax if umax > 0 else 1.0
        shown = grid.copy()
        shown.points = grid.points + scale * np.asarray(displacement, float)
        if title:
            title = f"{title} (deformation x{scale:.3g})"
    plotter = pv.Plotter(off_screen=True, window_size=list(view.size))
    plotter.set_background("white")
    if displacement is not None and undeformed:
        plotter.add_mesh(grid.extract_feature_edges(), color="#999999", line_width=1)
    plotter.add_mesh(
        shown,
        scalars=label,
        cmap=cmap,
        scalar_bar_args=_BAR | {"title": label},
        show_edges=False,
        clim=clim,
    )
    if supports is not None and len(supports):
        h = 0.03 * size
        for p in np.asarray(supports, float):
            plotter.add_mesh(pv.Cone(center=p - [0, 0, h / 2], direction=(0, 0, 1), height=h,
                                     radius=h / 2), color="black")
    if loads is not None and len(loads):
        loads = np.asarray(loads, float)
        f = np.linalg.norm(loads[:, 3:], axis=1)
        fmax = float(f.max()) or 1.0
        for row, fi in zip(loads, f):
            d = row[3:] / (fi or 1.0)
            length = 0.1 * size * (0.3 + 0.7 * fi / fmax)
            plotter.add_mesh(pv.Arrow(start=row[:3] - d * length, direction=d, scale=length),
                             color="red")
    _camera(plotter, view)
    return _finish(plotter, Path(path), title)


def image_stats(path: str | os.PathLike) -> dict:
    """Pixel statistics of a PNG: share of non-background pixels and distinct colours."""
    pv = _pv()
    img = pv.read(str(path))
    arr = np.asarray(img.point_data.active_scalars)
    rgb = arr[:, :3].astype(int)
    background = np.all(rgb >= 250, axis=1)
    return {
        "pixels": int(len(rgb)),
        "foreground_fraction": float(1.0 - background.mean()),
        "colours": int(len(np.unique(rgb[::7] // 8, axis=0))),
        "std": float(rgb.std()),
    }
