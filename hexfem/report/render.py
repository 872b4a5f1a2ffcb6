"""Off-screen pyvista figures of nets and FEM fields (pyvista is imported lazily)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import InputError
from ..net.polymesh import PolyMesh

__all__ = ["View", "polydata", "femgrid", "render_mesh", "render_field", "image_stats", "nice_length",
           "deformation_scale"]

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
    else:  # from the south-east, 20 degrees above the horizon: the rise and the legs show
        plotter.view_isometric()
        plotter.camera.azimuth = 20
        plotter.camera.elevation = -15
    plotter.reset_camera()
    plotter.camera.zoom(1.15)


def nice_length(x: float) -> float:
    """The largest of 1, 2, 5 x 10^k not above ``x`` (> 0): a scale bar's or a magnification's round value."""
    if not (np.isfinite(x) and x > 0):
        raise InputError(f"a round value needs a positive finite number, got {x!r}")
    k = np.floor(np.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * 10**k <= x * (1 + 1e-12):
            return float(m * 10**k)
    return float(10**k)  # pragma: no cover - x >= 10**k always


def _length_label(length: float) -> str:
    return f"{length:g} m" if length >= 1 else f"{length * 1e3:g} mm"


def _ground_and_scale(plotter, points: np.ndarray, view: View, *, ground: bool = True) -> None:
    """A ground (the plane z = lowest point: a grey band, its outline only in a view from
    below) and a scale bar, after the camera is set (they do not move it).

    The bar lies on the ground in front of the structure, across the line of sight, its length
    the round value (1, 2, 5 x 10^k m) nearest below a quarter of the plan size, labelled in m
    (mm below 1 m). In plan it runs below the drawing and no ground is drawn.
    """
    pv = _pv()
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = float(max(hi[0] - lo[0], hi[1] - lo[1])) or 1.0
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    if ground and view.kind != "plan":
        pad = 0.06 * span
        plane = pv.Plane(center=centre, direction=(0, 0, 1), i_size=hi[0] - lo[0] + 2 * pad,
                         j_size=hi[1] - lo[1] + 2 * pad)
        if view.kind != "below":
            plotter.add_mesh(plane, color="#b8b0a2", opacity=0.3, show_edges=False)
        plotter.add_mesh(plane.extract_feature_edges(), color="#6b6358", line_width=2)
    length = nice_length(0.25 * span)
    cam = plotter.camera
    sight = np.asarray(cam.focal_point, float) - np.asarray(cam.position, float)
    sight[2] = 0.0
    if view.kind == "plan" or np.linalg.norm(sight) < 1e-9 * span:
        across, toward = np.array([1.0, 0.0, 0.0]), np.array([0.0, -1.0, 0.0])
        z = hi[2]
    else:
        toward = -sight / np.linalg.norm(sight)  # horizontal, towards the viewer
        across = np.cross(toward, [0.0, 0.0, 1.0])
        across = -across / np.linalg.norm(across)
        z = lo[2]
    reach = 0.5 * float(np.hypot(hi[0] - lo[0], hi[1] - lo[1]))
    mid = np.array([centre[0], centre[1], z]) + toward * 1.05 * reach
    a, b = mid - across * length / 2, mid + across * length / 2
    tick = 0.02 * span
    up = np.array([0.0, 0.0, tick]) if view.kind != "plan" else toward * tick
    plotter.add_mesh(pv.Line(a, b), color="black", line_width=4)
    for end in (a, b):
        plotter.add_mesh(pv.Line(end - up, end + up), color="black", line_width=3)
    plotter.add_point_labels([mid + 2 * up], [_length_label(length)], font_size=14, text_color="black",
                             shape=None, show_points=False, always_visible=True)
    plotter.reset_camera_clipping_range()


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
    scale_bar: bool = True,
) -> Path:
    """Render a polygon mesh, optionally coloured by per-face (F,) or per-vertex (N,) values.

    ``points`` (k, 3) are drawn as spheres (supports); ``overlay`` as a wireframe (e.g. the
    mesh before a stage); ``scale_bar`` adds the ground (outside plan views) and a scale bar.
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
    if scale_bar:
        _ground_and_scale(plotter, np.asarray(mesh.vertices, float), view)
    return _finish(plotter, Path(path), title)


def _cones(points: np.ndarray, h: float):
    """One PolyData of a cone (height h, apex up) standing with its apex on every point."""
    pv = _pv()
    base = pv.Cone(center=(0.0, 0.0, -h / 2), direction=(0, 0, 1), height=h, radius=h / 2).triangulate()
    tri = np.asarray(base.faces).reshape(-1, 4)[:, 1:]
    P = np.asarray(base.points)
    pts = (points[:, None, :] + P[None]).reshape(-1, 3)
    faces = (tri[None] + (np.arange(len(points)) * len(P))[:, None, None]).reshape(-1, 3)
    return pv.PolyData(pts, np.column_stack([np.full(len(faces), 3), faces]).ravel())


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
    scale_bar: bool = True,
) -> Path:
    """Render a finite-element field on a (deformed) mesh.

    ``scalars`` per point (P,) or per cell; ``displacement`` (P, 3) warps the mesh by
    ``scale`` (default: the round magnification, 1, 2 or 5 x 10^k, that draws the largest
    displacement at no more than 5 % of the model size); with ``undeformed`` the undeformed
    shape is drawn beside the deformed one (two panels of one image, the same camera) and the
    magnification is stated in the title. ``supports`` (k, 3) are drawn as cones, ``loads``
    rows (x, y, z, fx, fy, fz) as arrows; ``clim`` (low, high) fixes the colour range (values
    beyond it take the end colours); ``scale_bar`` adds the ground and a scale bar.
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
    points = np.asarray(points, float)
    size = float(np.linalg.norm(np.ptp(points, axis=0))) or 1.0
    shown = grid
    if displacement is not None:
        scale = deformation_scale(displacement, size) if scale is None else float(scale)
        shown = grid.copy()
        shown.points = grid.points + scale * np.asarray(displacement, float)
        if title:
            title = f"{title} (deformation x{scale:g})"
    beside = displacement is not None and undeformed
    width, height = view.size
    plotter = pv.Plotter(off_screen=True, window_size=[2 * width, height] if beside else [width, height],
                         shape=(1, 2) if beside else (1, 1), border=False)
    plotter.set_background("white")

    cones = _cones(np.asarray(supports, float), 0.03 * size) if supports is not None and len(supports) else None

    def decorate():
        if cones is not None:  # one mesh of all the cones: one actor, not one per supported node
            plotter.add_mesh(cones, color="black")

    if beside:
        plotter.subplot(0, 0)
        plotter.add_mesh(grid, color="#c8c8c8", show_edges=False)
        plotter.add_mesh(grid.extract_feature_edges(), color="#777777", line_width=1)
        decorate()
        plotter.add_text("undeformed", position="upper_left", font_size=11, color="black")
        _camera(plotter, view)
        if scale_bar:
            _ground_and_scale(plotter, points, view)
        plotter.subplot(0, 1)
    plotter.add_mesh(
        shown,
        scalars=label,
        cmap=cmap,
        scalar_bar_args=_BAR | {"title": label},
        show_edges=False,
        clim=clim,
    )
    decorate()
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
    if scale_bar:
        _ground_and_scale(plotter, points, view)
    if beside:  # the deformed shape seen as the undeformed one: one camera for both
        plotter.renderers[1].camera = plotter.renderers[0].camera
    return _finish(plotter, Path(path), title)


def deformation_scale(displacement: np.ndarray, size: float) -> float:
    """The magnification of a deformed-shape figure: the round value (1, 2, 5 x 10^k) that
    draws the largest displacement at no more than 5 % of ``size`` (1 without displacement)."""
    umax = float(np.max(np.linalg.norm(np.asarray(displacement, float), axis=1)))
    return nice_length(0.05 * size / umax) if umax > 0 else 1.0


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
